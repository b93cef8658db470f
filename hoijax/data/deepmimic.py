"""DeepMimic humanoid3d clips (JSON `Frames`, Y-up, 15 joints) -> hoijax MotionClips.

Row: duration, root pos (3), root quat (w, x, y, z), chest, neck, right hip (quats), right knee
(angle), right ankle, right shoulder (quats), right elbow (angle), then the left leg and arm alike.
DeepMimic's axes are x forward, y up, z right; hoijax's are x forward, y left, z up.
Chest rotation is spread evenly over Torso/Spine/Chest, knee and elbow hinges map onto their lateral
axis, the arms' rest pose (hanging down) is aligned to our T-pose, hands take the relaxed mean pose.
Looping clips (`"Loop": "wrap"`) can be chained, carrying root displacement and heading. A wrap clip's last
frame should repeat its first; DeepMimic's run misses by up to 0.38 rad in a hinge (R_Shoulder_z), which a
chain turns into a pose jump of twice a normal frame's at every seam. `close_loop` (opt-in: `loop_blend`)
ramps that gap out over the cycle's last frames; it moves standing feet where a cycle ends in stance (jump).
humanoid3d has one foot box and no toe joint, and its own feet sink up to 6.8 cm at heel strike (run);
`retarget.floor_feet` bends our toe and lifts the leg (two-bone IK, foot orientation kept) so no sole goes
below z = 0, and lowers slow feet floating up to 5-10 cm (the take-off crouch) onto the floor.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hoijax.assets.reference import data_root
from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.data import retarget
from hoijax.data.clip import MotionClip, from_arrays, resample, yaw_translate
from hoijax.data.retarget import TOE_BEND_DEG, _align, _axis_rot, _hinges_near, floor_feet  # noqa: F401 (moved)

M = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # DeepMimic (x fwd, y up, z right) -> ours
DM_LEG_LENGTH = 0.25 * (1.686184 + 1.639480)  # hip-knee + knee-ankle of humanoid.urdf (scale 0.25), m
TEXTS = {"run": "a person runs forward", "walk": "a person walks forward", "jump": "a person jumps forward",
         "kick": "a person does a high kick", "spinkick": "a person does a spinning kick",
         "dance_a": "a person dances", "dance_b": "a person dances energetically",
         "backflip": "a person does a backflip", "cartwheel": "a person does a cartwheel",
         "punch": "a person punches", "roll": "a person rolls on the ground", "spin": "a person spins around",
         "crawl": "a person crawls", "getup_facedown": "a person gets up from lying face down",
         "getup_faceup": "a person gets up from lying on the back"}
_LAYOUT = [("chest", 4), ("neck", 4), ("r_hip", 4), ("r_knee", 1), ("r_ankle", 4), ("r_shoulder", 4),
           ("r_elbow", 1), ("l_hip", 4), ("l_knee", 1), ("l_ankle", 4), ("l_shoulder", 4), ("l_elbow", 1)]


def deepmimic_dir(root: Path | None = None) -> Path:
    cand = (root or data_root()) / "deepmimic"
    if cand.exists():
        return cand
    try:
        import pybullet_data

        return Path(pybullet_data.getDataPath()) / "data" / "motions"
    except ImportError as e:
        raise FileNotFoundError(f"DeepMimic clips not found at {cand}: put humanoid3d_*.txt there "
                                "(or pip install pybullet)") from e


def _conv(R: np.ndarray) -> np.ndarray:
    return M @ R @ M.T


def _qmat(q: np.ndarray) -> np.ndarray:
    return _conv(np.asarray(rot.quat_to_mat(np.asarray(q / np.linalg.norm(q, axis=-1, keepdims=True)))))


def _hinge_z(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(angle.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return _conv(R)


def leg_length(offsets) -> float:
    """Hip-knee + knee-ankle length of our left leg (m)."""
    off = np.asarray(offsets)
    knee, ankle = off[names.BODY_INDEX["L_Knee"]], off[names.BODY_INDEX["L_Ankle"]]
    return float(np.linalg.norm(knee) + np.linalg.norm(ankle))


def parse_frames(frames: np.ndarray, leg_length: float) -> dict[str, np.ndarray]:
    """DeepMimic rows (T, 44) -> root_pos, root_quat (w-first, ours) and dof (T, 153)."""
    T = len(frames)
    root_pos = frames[:, 1:4] @ M.T * (leg_length / DM_LEG_LENGTH)
    R_root = _qmat(frames[:, 4:8])
    col, parts = 8, {}
    for key, width in _LAYOUT:
        v = frames[:, col:col + width]
        parts[key] = _hinge_z(v[:, 0]) if width == 1 else _qmat(v)
        col += width
    third = retarget.fractional_rotation(parts["chest"], 1.0 / 3.0)
    local = {"Torso": third, "Spine": third, "Chest": third, "Neck": parts["neck"]}
    for s, p in (("L", "l_"), ("R", "r_")):
        A = retarget.ARMS_DOWN[s]
        for ours, theirs in (("Hip", "hip"), ("Knee", "knee"), ("Ankle", "ankle")):
            local[f"{s}_{ours}"] = parts[p + theirs]
        # thorax stays at rest, so the shoulder's parent frame is the chest's: G_sh = G_chest L_dm A
        local[f"{s}_Shoulder"] = parts[p + "shoulder"] @ A
        local[f"{s}_Elbow"] = A.T @ parts[p + "elbow"] @ A
    G = retarget.globals_from_locals(R_root, local, T)
    dof = retarget.set_relaxed_hands(retarget.dof_from_globals(G))
    return {"root_pos": root_pos, "root_quat": np.asarray(rot.mat_to_quat(np.asarray(R_root))), "dof": dof}


def _yaw(q: np.ndarray) -> np.ndarray:
    """Heading (rad about z) of (..., 4) wxyz quaternions."""
    w, x, y, z = (q[..., i] for i in range(4))
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y ** 2 + z ** 2))


def close_loop(clip: MotionClip, frames: int = 6) -> MotionClip:
    """A wrap clip whose last frame repeats its first: the gap (hinge angles, root height, root tilt; the
    heading change and planar travel of a cycle stay) is added to the last `frames` frames with weights
    1/frames ... 1, the rest is left as it was."""
    T = clip.num_frames
    if not 1 <= frames < T:
        raise ValueError(f"close_loop frames must be in [1, {T - 1}] for a {T}-frame clip, got {frames}")
    w = np.zeros(T, np.float64)
    w[T - frames:] = np.arange(1, frames + 1) / frames
    dof = np.asarray(clip.dof, np.float64)
    dof = dof + w[:, None] * rot.wrap_angle(dof[0] - dof[-1])[None]
    pos = np.asarray(clip.root_pos, np.float64).copy()
    pos[:, 2] += w * (pos[0, 2] - pos[-1, 2])
    q = np.asarray(clip.root_quat, np.float64)
    dyaw = _yaw(q[-1]) - _yaw(q[0])
    target = np.asarray(rot.quat_mul(np.array([np.cos(dyaw / 2), 0, 0, np.sin(dyaw / 2)]), q[0]))
    gap = np.asarray(rot.quat_to_axis_angle(rot.quat_mul(target, rot.quat_conj(q[-1]))))  # world frame
    q = np.asarray(rot.quat_mul(rot.axis_angle_to_quat(w[:, None] * gap[None]), q))
    return clip.replace(root_pos=pos.astype(np.float32), root_quat=q.astype(np.float32),
                        dof=dof.astype(np.float32))


def chain_cycles(clip: MotionClip, cycles: int) -> MotionClip:
    """Repeat a looping clip, each cycle starting where the last ended (planar position and heading)."""
    if cycles <= 1:
        return clip
    dyaw = _yaw(np.asarray(clip.root_quat)[-1]) - _yaw(np.asarray(clip.root_quat)[0])
    planar = np.array([1.0, 1.0, 0.0], np.float32)
    parts = [clip]
    for _ in range(cycles - 1):
        cur = parts[-1]
        # rotate the cycle about its own start by the per-cycle heading change, start it at cur's end
        start, end = np.asarray(cur.root_pos)[0] * planar, np.asarray(cur.root_pos)[-1] * planar
        nxt = yaw_translate(cur.replace(root_pos=np.asarray(cur.root_pos) - start), dyaw)
        parts.append(nxt.replace(root_pos=np.asarray(nxt.root_pos) + end))

    def cat(field):  # drop each later cycle's first frame: it repeats the previous cycle's last
        arrs = [np.asarray(getattr(p, field)) for p in parts]
        return np.concatenate([arrs[0]] + [a[1:] for a in arrs[1:]], 0)

    return clip.replace(**{f: cat(f) for f in ("root_pos", "root_quat", "dof", "body_contact", "object_contact")})


def load_deepmimic(name: str, offsets, table_geoms, root: Path | None = None, cycles: int = 1,
                   fps: float = 30.0, floor: bool = True, loop_blend: int = 0) -> MotionClip:
    """humanoid3d_<name>.txt as a clip on our body, resampled to fps, settled on the floor (`retarget.settle`).
    A wrap clip chained to `cycles` is first closed over its last `loop_blend` source frames (0: not; the
    corpus does not, docs/EXPERTS.md says why)."""
    path = deepmimic_dir(root) / f"humanoid3d_{name}.txt"
    if not path.exists():
        raise FileNotFoundError(f"DeepMimic clip {path} not found")
    doc = json.loads(path.read_text())
    frames = np.asarray(doc["Frames"], np.float64)
    if frames.ndim != 2 or frames.shape[1] != 44:
        raise ValueError(f"{path}: expected (T, 44) frames, got {frames.shape}")
    leg = leg_length(offsets)
    p = parse_frames(frames, leg)
    src_fps = 1.0 / float(np.median(frames[:-1, 0])) if len(frames) > 1 else 30.0
    clip = from_arrays(f"deepmimic_{name}", src_fps, p["root_pos"], p["root_quat"], p["dof"],
                       text=TEXTS.get(name, f"a person does {name.replace('_', ' ')}"))
    if doc.get("Loop") == "wrap" and cycles > 1:
        clip = chain_cycles(close_loop(clip, loop_blend) if loop_blend else clip, cycles)
    return retarget.settle(resample(clip, fps), offsets, table_geoms, floor)
