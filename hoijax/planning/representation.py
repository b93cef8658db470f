"""The planner's motion features: root trajectory, 21 body-joint rotations (6D) and foot contacts.

Per frame (NFEATS = 140), in the canonical frame of the window (frame 0 at the origin, heading +x):

    [0]        root height z (m)
    [1:3]      root planar velocity in the current heading frame (m/s)
    [3]        heading (yaw) rate (rad/s)
    [4:10]     root rotation with its heading removed, 6D (first two matrix columns, Zhou et al. 2019)
    [10:136]   the 21 body joints' local rotations, 6D, in names.BODY_JOINTS order
    [136:140]  foot contacts (L_Ankle, L_Toe, R_Ankle, R_Toe) in {0, 1}

Velocities are forward differences (the last frame repeats the one before), so decoding integrates
them exactly back to the encoded trajectory. The features carry every body joint's rotation, so the
inpainting of eq. (1) acts on joint poses q; fingers are not in the features and come from the HOI prior.
Pure jax.numpy: jit/vmap over windows.
"""

from __future__ import annotations

import jax
import jax.numpy as jp
import numpy as np

from hoijax.body import names
from hoijax.body import rotations as rot

BODY_JOINT_IDS = np.array([names.JOINT_BODIES.index(b) for b in names.BODY_JOINTS])  # (21,) joint index
FOOT_IDS = np.array([names.BODY_INDEX[b] for b in names.FOOT_BODIES])  # (4,) body index
ROOT_HEIGHT = slice(0, 1)
ROOT_VEL = slice(1, 3)
YAW_RATE = slice(3, 4)
ROOT_ROT = slice(4, 10)
JOINT_ROT = slice(10, 10 + 6 * len(names.BODY_JOINTS))
FOOT_CONTACT = slice(JOINT_ROT.stop, JOINT_ROT.stop + 4)
NFEATS = FOOT_CONTACT.stop  # 140
# foot contact: body origin below these heights (ankle, toe) and slower than FOOT_SPEED
FOOT_HEIGHT = np.array([0.12, 0.06, 0.12, 0.06])
FOOT_SPEED = 0.5  # m/s


def joint_feature_columns(bodies) -> np.ndarray:
    """Feature columns holding the 6D rotations of the given body joints (e.g. names.J_INT)."""
    cols = []
    for b in bodies:
        k = names.BODY_JOINTS.index(b)
        cols += list(range(JOINT_ROT.start + 6 * k, JOINT_ROT.start + 6 * k + 6))
    return np.array(cols, np.int32)


def mat_to_6d(R):
    """(..., 3, 3) -> (..., 6): the first two columns, column-major."""
    return jp.concatenate([R[..., :, 0], R[..., :, 1]], axis=-1)


def sixd_to_mat(d6):
    """(..., 6) -> (..., 3, 3) by Gram-Schmidt (any 6-vector of two independent columns)."""
    a, b = d6[..., :3], d6[..., 3:]
    x = a / jp.maximum(jp.linalg.norm(a, axis=-1, keepdims=True), 1e-8)
    b = b - jp.sum(x * b, -1, keepdims=True) * x
    y = b / jp.maximum(jp.linalg.norm(b, axis=-1, keepdims=True), 1e-8)
    return jp.stack([x, y, jp.cross(x, y)], axis=-1)


def heading(root_quat):
    """Yaw (rad) of the body's forward axis (+x of the pelvis frame) projected on the ground."""
    f = rot.quat_rotate(root_quat, jp.broadcast_to(jp.array([1.0, 0.0, 0.0], root_quat.dtype),
                                                   root_quat.shape[:-1] + (3,)))
    return jp.arctan2(f[..., 1], f[..., 0])


def yaw_matrix(yaw):
    c, s = jp.cos(yaw), jp.sin(yaw)
    z, o = jp.zeros_like(yaw), jp.ones_like(yaw)
    return jp.stack([jp.stack([c, -s, z], -1), jp.stack([s, c, z], -1), jp.stack([z, z, o], -1)], -2)


def _forward_diff(x, fps):
    d = (x[1:] - x[:-1]) * fps
    return jp.concatenate([d, d[-1:]], axis=0)


def foot_contacts(body_pos, fps: float):
    """(T, 52, 3) body positions -> (T, 4) contact labels of the foot bodies (low and slow)."""
    p = body_pos[:, FOOT_IDS]
    speed = jp.linalg.norm(jp.gradient(p, 1.0 / fps, axis=0), axis=-1) if p.shape[0] > 1 else jp.zeros(p.shape[:2])
    return ((p[..., 2] < FOOT_HEIGHT) & (speed < FOOT_SPEED)).astype(p.dtype)


def encode(root_pos, root_quat, dof, contacts, fps: float):
    """One window (T, ...) -> (T, NFEATS) features, canonical in yaw and planar position at frame 0."""
    yaw = heading(root_quat)
    yaw_rate = rot.wrap_angle(_forward_diff(yaw, 1.0)) * fps
    vel_world = _forward_diff(root_pos[:, :2], fps)
    c, s = jp.cos(yaw), jp.sin(yaw)
    vx, vy = vel_world[:, 0], vel_world[:, 1]
    vel_local = jp.stack([c * vx + s * vy, -s * vx + c * vy], -1)
    R_root = rot.quat_to_mat(root_quat)
    R_tilt = jp.swapaxes(yaw_matrix(yaw), -1, -2) @ R_root
    hinges = dof.reshape(dof.shape[0], -1, 3)[:, BODY_JOINT_IDS]
    R_joint = rot.quat_to_mat(rot.xyz_hinges_to_quat(hinges))
    return jp.concatenate([root_pos[:, 2:3], vel_local, yaw_rate[:, None], mat_to_6d(R_tilt),
                           mat_to_6d(R_joint).reshape(dof.shape[0], -1), contacts], axis=-1)


def decode(feats, fps: float, start_pos=None, start_yaw=0.0):
    """(T, NFEATS) -> root_pos (T, 3), root_quat (T, 4), body dof (T, 63), foot contacts (T, 4).

    The root is integrated from `start_pos` (xy; default the origin) and `start_yaw`.
    """
    T = feats.shape[0]
    yaw_rate, vel = feats[:, YAW_RATE.start], feats[:, ROOT_VEL]
    yaw = start_yaw + jp.concatenate([jp.zeros(1, feats.dtype), jp.cumsum(yaw_rate[:-1]) / fps])
    c, s = jp.cos(yaw), jp.sin(yaw)
    vw = jp.stack([c * vel[:, 0] - s * vel[:, 1], s * vel[:, 0] + c * vel[:, 1]], -1)
    xy0 = jp.zeros(2, feats.dtype) if start_pos is None else jp.asarray(start_pos, feats.dtype)[:2]
    xy = xy0 + jp.concatenate([jp.zeros((1, 2), feats.dtype), jp.cumsum(vw[:-1], 0) / fps])
    root_pos = jp.concatenate([xy, feats[:, ROOT_HEIGHT]], -1)
    R_root = yaw_matrix(yaw) @ sixd_to_mat(feats[:, ROOT_ROT])
    R_joint = sixd_to_mat(feats[:, JOINT_ROT].reshape(T, -1, 6))
    body_dof = rot.continuous_xyz_hinges(rot.mat_to_xyz_hinges(R_joint)).reshape(T, -1)
    return root_pos, rot.mat_to_quat(R_root), body_dof, feats[:, FOOT_CONTACT]


def canonicalize(root_pos, root_quat):
    """Move a window so frame 0 is at the planar origin facing +x; returns the new root and (xy0, yaw0)."""
    yaw0 = heading(root_quat[0])
    xy0 = root_pos[0, :2]
    Rz = yaw_matrix(-yaw0)
    pos = jp.concatenate([root_pos[:, :2] - xy0, root_pos[:, 2:]], -1) @ Rz.T
    q_yaw = jp.array([1.0, 0.0, 0.0, 0.0], root_quat.dtype) * jp.cos(-yaw0 / 2)
    q_yaw = q_yaw.at[3].set(jp.sin(-yaw0 / 2))
    return pos, rot.quat_mul(jp.broadcast_to(q_yaw, root_quat.shape), root_quat), (xy0, yaw0)


def full_dof(body_dof, hand_dof):
    """Scatter (T, 63) body hinges and (T, 90) finger hinges into the (T, 153) humanoid vector."""
    out = jp.zeros(body_dof.shape[:-1] + (names.NUM_DOF,), body_dof.dtype)
    return out.at[..., np.array(names.BODY_DOF)].set(body_dof).at[..., np.array(names.FINGER_DOF)].set(hand_dof)


encode_batch = jax.vmap(encode, in_axes=(0, 0, 0, 0, None))
