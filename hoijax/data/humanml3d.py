"""HumanML3D's 263-dim motion features (MDM's input format) from our 22 body joints, and back.

Per frame (T - 1 frames from T, since velocities look one frame ahead), in HumanML3D's Y-up frame:
root angular velocity about y (1), root planar velocity in the heading frame (2), root height (1),
joint positions 1..21 relative to the root in the heading frame (63), local joint rotations as 6D
(21 x 6 = 126), joint velocities in the heading frame (22 x 3 = 66), foot contacts (4).
`encode` first canonicalises like HumanML3D's preprocessing: frame 0 faces +z with its root over the
origin. `decode_positions` integrates the root and returns joint positions (HumanML3D's
recover_from_ric), so decode(encode(P)) equals the canonicalised P.
"""

from __future__ import annotations

import numpy as np

from hoijax.body import names

# The 22 SMPL(-X) body joints in SMPL order, as hoijax bodies.
JOINTS = ("Pelvis", "L_Hip", "R_Hip", "Torso", "L_Knee", "R_Knee", "Spine", "L_Ankle", "R_Ankle", "Chest",
          "L_Toe", "R_Toe", "Neck", "L_Thorax", "R_Thorax", "Head", "L_Shoulder", "R_Shoulder", "L_Elbow",
          "R_Elbow", "L_Wrist", "R_Wrist")
JOINT_IDS = np.array([names.BODY_INDEX[b] for b in JOINTS])
P = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # SMPL (Y-up) -> hoijax (Z-up)
FEET_L, FEET_R = (7, 10), (8, 11)
FEATURE_DIM = 263


def _yrot(angle: np.ndarray) -> np.ndarray:
    """(T,) -> (T, 3, 3) rotations about +y."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(angle.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 2], R[..., 1, 1], R[..., 2, 0], R[..., 2, 2] = c, s, 1.0, -s, c
    return R


def _heading(pos: np.ndarray) -> np.ndarray:
    """(T,) yaw about +y of the facing direction (from hips and shoulders), Y-up positions (T, 22, 3)."""
    across = (pos[:, 2] - pos[:, 1]) + (pos[:, 17] - pos[:, 16])  # right minus left
    fwd = np.cross(np.array([0.0, 1.0, 0.0]), across)
    return np.arctan2(fwd[:, 0], fwd[:, 2])  # 0 when facing +z


def to_yup(body_pos: np.ndarray) -> np.ndarray:
    """Our (T, 52, 3) body positions -> HumanML3D's 22 joints, Y-up."""
    return body_pos[:, JOINT_IDS] @ P  # v_smpl = P^T v_ours, row-vector form


def encode(joints_yup: np.ndarray, local_rot6d: np.ndarray | None = None, contact_thresh: float = 0.002):
    """(T, 22, 3) Y-up joint positions [+ (T, 21, 6) local rotations] -> (T - 1, 263) features."""
    pos = np.array(joints_yup, np.float64)
    T = len(pos)
    if T < 2:
        raise ValueError(f"HumanML3D features need at least 2 frames, got {T}")
    pos[..., 1] -= pos[..., 1].min()  # floor at y = 0
    pos -= pos[:1, :1] * np.array([1.0, 0.0, 1.0])
    pos = pos @ _yrot(np.array(-_heading(pos[:1])[0])).T  # face +z at frame 0
    yaw = _heading(pos)
    R = _yrot(-yaw)  # world -> heading frame
    root = pos[:, 0]
    vel_root = np.einsum("tij,tj->ti", R[:-1], root[1:] - root[:-1])
    dyaw = np.angle(np.exp(1j * (yaw[1:] - yaw[:-1])))
    ric = np.einsum("tij,tkj->tki", R, pos[:, 1:] - root[:, None] * np.array([1.0, 0.0, 1.0]))
    local_vel = np.einsum("tij,tkj->tki", R[:-1], pos[1:] - pos[:-1])
    rot6d = np.zeros((T, 21, 6)) if local_rot6d is None else np.asarray(local_rot6d)
    fc = []
    for ids in (FEET_L, FEET_R):
        v2 = np.sum((pos[1:, list(ids)] - pos[:-1, list(ids)]) ** 2, -1)
        fc.append((v2 < contact_thresh).astype(np.float64))
    feats = np.concatenate([dyaw[:, None], vel_root[:, [0, 2]], root[:-1, 1:2], ric[:-1].reshape(T - 1, -1),
                            rot6d[:-1].reshape(T - 1, -1), local_vel.reshape(T - 1, -1), fc[0], fc[1]], -1)
    assert feats.shape[1] == FEATURE_DIM
    return feats


def decode_positions(feats: np.ndarray) -> np.ndarray:
    """(T', 263) -> (T', 22, 3) Y-up joint positions (root integrated from frame 0 at the origin)."""
    feats = np.asarray(feats, np.float64)
    if feats.shape[-1] != FEATURE_DIM:
        raise ValueError(f"expected {FEATURE_DIM} features, got {feats.shape[-1]}")
    dyaw = feats[:, 0]
    yaw = np.concatenate([[0.0], np.cumsum(dyaw[:-1])])
    Rinv = _yrot(yaw)  # heading frame -> world
    vel = np.zeros((len(feats), 3))
    vel[:, [0, 2]] = feats[:, 1:3]
    step = np.einsum("tij,tj->ti", Rinv, vel)
    root = np.zeros((len(feats), 3))
    root[1:] = np.cumsum(step[:-1], 0)
    root[:, 1] = feats[:, 3]
    ric = feats[:, 4:67].reshape(-1, 21, 3)
    joints = np.einsum("tij,tkj->tki", Rinv, ric) + root[:, None] * np.array([1.0, 0.0, 1.0])
    return np.concatenate([root[:, None], joints], 1)
