"""Forward kinematics of the 52-body humanoid in JAX: root pose + 153 hinge angles -> body poses.

Pure and jitted (it inlines into callers' jits); batch with jax.vmap or pass leading axes (they broadcast).
"""

from __future__ import annotations

import jax
import jax.numpy as jp
import numpy as np

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.skeleton import Skeleton


def _levels() -> list[tuple[np.ndarray, np.ndarray]]:
    """(bodies, their parents) per tree depth 1..10: FK runs one batched step per depth, not one per body."""
    depth = [0] * names.NUM_BODIES
    for i in range(1, names.NUM_BODIES):
        depth[i] = depth[names.PARENTS[i]] + 1
    out = []
    for d in range(1, max(depth) + 1):
        idx = np.array([i for i in range(names.NUM_BODIES) if depth[i] == d])
        out.append((idx, np.array([names.PARENTS[i] for i in idx])))
    return out


LEVELS = _levels()


@jax.jit  # eager callers (data packing, metrics) get one compiled kernel, not hundreds of op-by-op dispatches
def forward_kinematics(offsets, root_pos, root_quat, dof):
    """Body positions (..., 52, 3) and world quaternions (..., 52, 4, w-first).

    offsets: (52, 3) rest offsets of each body in its parent's frame (Skeleton.offsets).
    root_pos: (..., 3) pelvis position; root_quat: (..., 4) pelvis orientation (w-first);
    dof: (..., 153) hinge angles in names.DOF_NAMES order.
    """
    offsets = jp.asarray(offsets, dtype=root_pos.dtype)
    batch = jp.broadcast_shapes(root_pos.shape[:-1], root_quat.shape[:-1], dof.shape[:-1])
    local = rot.xyz_hinges_to_quat(dof.reshape(*dof.shape[:-1], names.NUM_BODIES - 1, 3))
    local = jp.broadcast_to(local, (*batch, names.NUM_BODIES - 1, 4))
    pos = jp.zeros((*batch, names.NUM_BODIES, 3), root_pos.dtype).at[..., 0, :].set(root_pos)
    quat = jp.zeros((*batch, names.NUM_BODIES, 4), root_pos.dtype).at[..., 0, :].set(root_quat)
    for idx, par in LEVELS:
        pq = quat[..., par, :]
        step = rot.quat_rotate(pq, jp.broadcast_to(offsets[idx], pq[..., :3].shape))
        pos = pos.at[..., idx, :].set(pos[..., par, :] + step)
        quat = quat.at[..., idx, :].set(rot.quat_mul(pq, local[..., idx - 1, :]))
    return pos, quat


def skeleton_fk(skel: Skeleton):
    """forward_kinematics bound to a skeleton's offsets: fk(root_pos, root_quat, dof)."""
    offsets = np.asarray(skel.offsets)

    def fk(root_pos, root_quat, dof):
        return forward_kinematics(offsets, root_pos, root_quat, dof)

    return fk


def _ancestry() -> np.ndarray:
    """(52, 51) mask: body b descends from (or is) the child body of joint k."""
    anc = np.zeros((names.NUM_BODIES, names.NUM_BODIES - 1), bool)
    for b in range(names.NUM_BODIES):
        j = b
        while j > 0:
            anc[b, j - 1] = True
            j = names.PARENTS[j]
    return anc


ANCESTRY = _ancestry()


def position_jacobian(offsets, root_pos, root_quat, dof):
    """Analytic d(body positions)/d(root translation, root rotation (world), 153 hinges).

    Returns positions (52, 3) and J (52, 3, 6 + 153). Hinge k of body j turns about its world axis
    a_k (the parent's frame rotated by the hinges before it), so d p_b / d theta_k = a_k x (p_b - p_j)
    for every body b below j; the root rotation acts as omega x (p_b - p_root).
    """
    pos, quat = forward_kinematics(offsets, root_pos, root_quat, dof)
    ang = dof.reshape(names.NUM_BODIES - 1, 3)
    par_q = quat[np.array(names.PARENTS[1:])]  # (51, 4)
    ex, ey, ez = jp.eye(3, dtype=dof.dtype)
    qx = rot.quat_from_axis_angle(ex, ang[:, 0])
    qxy = rot.quat_mul(qx, rot.quat_from_axis_angle(ey, ang[:, 1]))
    axes = jp.stack([rot.quat_rotate(par_q, jp.broadcast_to(ex, par_q[:, 1:].shape)),
                     rot.quat_rotate(rot.quat_mul(par_q, qx), jp.broadcast_to(ey, par_q[:, 1:].shape)),
                     rot.quat_rotate(rot.quat_mul(par_q, qxy), jp.broadcast_to(ez, par_q[:, 1:].shape))], 1)
    joint_pos = pos[1:]  # hinge k of joint j sits at body j's origin
    lever = pos[:, None, :] - joint_pos[None]  # (52, 51, 3)
    Jh = jp.cross(axes[None], lever[:, :, None, :])  # (52, 51, 3 hinges, 3)
    Jh = Jh * jp.asarray(ANCESTRY, dof.dtype)[:, :, None, None]
    Jh = jp.moveaxis(Jh.reshape(names.NUM_BODIES, 153, 3), 1, 2)  # (52, 3, 153)
    eye = jp.broadcast_to(jp.eye(3, dtype=dof.dtype), (names.NUM_BODIES, 3, 3))
    lev_root = pos - pos[0]
    Jr = _cross_matrix(lev_root)
    return pos, jp.concatenate([eye, Jr, Jh], axis=-1)


def _cross_matrix(v):
    """d(omega x v)/d omega = -[v]_x, per row of v (N, 3) -> (N, 3, 3)."""
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    o = jp.zeros_like(x)
    return -jp.stack([jp.stack([o, -z, y], -1), jp.stack([z, o, -x], -1), jp.stack([-y, x, o], -1)], -2)
