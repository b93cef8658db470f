"""Forward kinematics of the 52-body humanoid in JAX: root pose + 153 hinge angles -> body poses.

Pure and jittable; batch with jax.vmap or pass leading axes (they broadcast).
"""

from __future__ import annotations

import jax.numpy as jp
import numpy as np

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.skeleton import Skeleton


def forward_kinematics(offsets, root_pos, root_quat, dof):
    """Body positions (..., 52, 3) and world quaternions (..., 52, 4, w-first).

    offsets: (52, 3) rest offsets of each body in its parent's frame (Skeleton.offsets).
    root_pos: (..., 3) pelvis position; root_quat: (..., 4) pelvis orientation (w-first);
    dof: (..., 153) hinge angles in names.DOF_NAMES order.
    """
    offsets = jp.asarray(offsets, dtype=root_pos.dtype)
    local = rot.xyz_hinges_to_quat(dof.reshape(*dof.shape[:-1], names.NUM_BODIES - 1, 3))
    pos, quat = [root_pos], [root_quat]
    for i in range(1, names.NUM_BODIES):
        p = names.PARENTS[i]
        pos.append(pos[p] + rot.quat_rotate(quat[p], jp.broadcast_to(offsets[i], pos[p].shape)))
        quat.append(rot.quat_mul(quat[p], local[..., i - 1, :]))
    return jp.stack(pos, axis=-2), jp.stack(quat, axis=-2)


def skeleton_fk(skel: Skeleton):
    """forward_kinematics bound to a skeleton's offsets: fk(root_pos, root_quat, dof)."""
    offsets = np.asarray(skel.offsets)

    def fk(root_pos, root_quat, dof):
        return forward_kinematics(offsets, root_pos, root_quat, dof)

    return fk
