"""BVH mocap (Bandai-Namco, CMU, SFU, iClone CC) -> hoijax MotionClips by IK on joint positions.

Each skeleton has a name table onto our bodies. Source joint positions are rotated to Z-up (the up
axis is detected from the head-above-feet direction), scaled so the source's leg length equals
ours, and fitted by damped least-squares IK (`hoijax.data.ik`). This works for skeletons whose bone
frames are not world-aligned (Bandai's, iClone's), where an Euler transfer would need per-bone
rest-frame tables. Fingers take the relaxed mean hand, thorax/toes follow the fit. The IK fits joint
positions, not sole corners, so sources' feet dip up to 6 cm below the floor: `retarget.floor_feet` bends
the toe and lifts the leg after ground alignment.
"""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jp
import numpy as np

from hoijax.assets.reference import data_root
from hoijax.body import names
from hoijax.data import retarget
from hoijax.data.bvh import joint_positions, read_bvh
from hoijax.data.clip import MotionClip, from_arrays, resample
from hoijax.data.deepmimic import leg_length
from hoijax.data.ik import kabsch, solve_sequence

SIDE = {"L": ("L", "Left", "l"), "R": ("R", "Right", "r")}


def _limbs(fmt) -> dict[str, str]:
    out = {}
    for s in "LR":
        for ours, theirs in fmt(s).items():
            out[f"{s}_{ours}"] = theirs
    return out


#: Skeleton name tables: hoijax body -> source joint.
SKELETONS: dict[str, dict[str, str]] = {
    "bandai": {"Pelvis": "Hips", "Chest": "Chest", "Neck": "Neck", "Head": "Head", **_limbs(lambda s: {
        "Thorax": f"Shoulder_{s}", "Shoulder": f"UpperArm_{s}", "Elbow": f"LowerArm_{s}", "Wrist": f"Hand_{s}",
        "Hip": f"UpperLeg_{s}", "Knee": f"LowerLeg_{s}", "Ankle": f"Foot_{s}", "Toe": f"Toes_{s}"})},
    "cmu": {"Pelvis": "Hips", "Chest": "Chest2", "Neck": "Neck", "Head": "Head", **_limbs(lambda s: {
        "Thorax": f"{SIDE[s][1]}Collar", "Shoulder": f"{SIDE[s][1]}Shoulder", "Elbow": f"{SIDE[s][1]}Elbow",
        "Wrist": f"{SIDE[s][1]}Wrist", "Hip": f"{SIDE[s][1]}Hip", "Knee": f"{SIDE[s][1]}Knee",
        "Ankle": f"{SIDE[s][1]}Ankle", "Toe": f"{SIDE[s][1]}Toe"})},
    "sfu": {"Pelvis": "Hips", "Chest": "Spine1", "Neck": "Neck", "Head": "Head", **_limbs(lambda s: {
        "Thorax": f"{SIDE[s][1]}Shoulder", "Shoulder": f"{SIDE[s][1]}Arm", "Elbow": f"{SIDE[s][1]}ForeArm",
        "Wrist": f"{SIDE[s][1]}Hand", "Hip": f"{SIDE[s][1]}UpLeg", "Knee": f"{SIDE[s][1]}Leg",
        "Ankle": f"{SIDE[s][1]}Foot", "Toe": f"{SIDE[s][1]}ToeBase"})},
    "cc": {"Pelvis": "CC_Base_Hip", "Chest": "CC_Base_Spine02", "Neck": "CC_Base_NeckTwist01",
           "Head": "CC_Base_Head", **_limbs(lambda s: {
               "Thorax": f"CC_Base_{s}_Clavicle", "Shoulder": f"CC_Base_{s}_Upperarm",
               "Elbow": f"CC_Base_{s}_Forearm", "Wrist": f"CC_Base_{s}_Hand", "Hip": f"CC_Base_{s}_Thigh",
               "Knee": f"CC_Base_{s}_Calf", "Ankle": f"CC_Base_{s}_Foot", "Toe": f"CC_Base_{s}_ToeBase"})},
}


def detect_skeleton(joint_names) -> str:
    jn = set(joint_names)
    for key in ("cc", "bandai", "cmu", "sfu"):
        if set(SKELETONS[key].values()) <= jn:
            return key
    raise ValueError(f"unknown BVH skeleton (first joints {list(joint_names)[:6]}): add a name table to "
                     "hoijax.data.mocap.SKELETONS")


def _to_zup(P: np.ndarray, idx: dict[str, int]) -> np.ndarray:
    """Rotate positions so the head is above the feet along +z (right-handed)."""
    up = np.mean(P[:, idx["Head"]] - 0.5 * (P[:, idx["L_Ankle"]] + P[:, idx["R_Ankle"]]), 0)
    a = int(np.argmax(np.abs(up)))
    sign = np.sign(up[a])
    # proper rotation taking axis a (with its sign) to +z
    R = {0: np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]]), 1: np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]),
         2: np.eye(3)}[a].astype(np.float64)
    if sign < 0:
        R = np.diag([1.0, -1.0, -1.0]) @ R
    return P @ R.T


def bvh_targets(path, offsets) -> tuple[np.ndarray, np.ndarray, float, str]:
    """(T, 52, 3) targets in metres Z-up on our leg length, mask (52,), fps, skeleton key."""
    bvh = read_bvh(path)
    key = detect_skeleton(bvh.names)
    table = SKELETONS[key]
    P, _ = joint_positions(bvh)
    src = {ours: bvh.names.index(theirs) for ours, theirs in table.items()}
    Pm = np.stack([P[:, src[b]] for b in table], 1)
    local = {b: i for i, b in enumerate(table)}
    Pm = _to_zup(Pm, local)
    leg = lambda X, s: (np.linalg.norm(X[..., local[f"{s}_Hip"], :] - X[..., local[f"{s}_Knee"], :], axis=-1)
                        + np.linalg.norm(X[..., local[f"{s}_Knee"], :] - X[..., local[f"{s}_Ankle"], :], axis=-1))
    src_leg = float(np.median(0.5 * (leg(Pm, "L") + leg(Pm, "R"))))
    Pm = Pm * (leg_length(offsets) / src_leg)
    targets = np.zeros((len(Pm), 52, 3))
    mask = np.zeros(52, bool)
    for b, i in local.items():
        targets[:, names.BODY_INDEX[b]] = Pm[:, i]
        mask[names.BODY_INDEX[b]] = True
    return targets, mask, bvh.fps, key


def _root_init(targets: np.ndarray, mask: np.ndarray, offsets) -> np.ndarray:
    """Root orientation of frame 0 by Kabsch of rest-pose hips/chest onto the targets."""
    from hoijax.body.skeleton import Skeleton

    rest = Skeleton(np.asarray(offsets), np.zeros(10)).rest_positions
    keys = ("Pelvis", "L_Hip", "R_Hip", "Chest", "L_Shoulder", "R_Shoulder")
    ids = [names.BODY_INDEX[b] for b in keys if mask[names.BODY_INDEX[b]]]
    R, _ = kabsch(jp.asarray(rest[ids]), jp.asarray(targets[0, ids] - targets[0, 0]))
    from hoijax.body import rotations as rot

    return np.asarray(rot.mat_to_quat(R))


def load_bvh_clip(path, offsets, table_geoms, text: str = "", fps: float = 30.0,
                  max_seconds: float | None = None, floor: bool = True) -> tuple[MotionClip, dict]:
    """A BVH file as a clip on our body (IK fit) at fps, settled on the floor (`retarget.settle`), + a report."""
    path = Path(path)
    targets, mask, src_fps, key = bvh_targets(path, offsets)
    step = max(1, int(round(src_fps / fps)))  # decimate to about fps before IK, resample exactly after
    targets = targets[::step]
    if max_seconds is not None:
        targets = targets[: int(max_seconds * src_fps / step) + 1]
    fingers = jp.asarray(retarget.relaxed_hand_dof(), jp.float32)
    q0 = _root_init(targets, mask, offsets)
    n = len(targets)
    bucket = int(np.ceil(n / 128) * 128)  # one compiled solver per 128-frame bucket
    padded = np.concatenate([targets, np.repeat(targets[-1:], bucket - n, 0)], 0)
    rp, rq, dof, err = solve_sequence(jp.asarray(offsets, jp.float32), jp.asarray(padded, jp.float32),
                                      jp.asarray(mask), fingers, jp.asarray(q0, jp.float32))
    rp, rq, dof, err = (np.asarray(a)[:n] for a in (rp, rq, dof, err))
    dof = np.angle(np.exp(1j * dof))
    clip = from_arrays(path.stem, src_fps / step, np.asarray(rp), np.asarray(rq), dof, text=text)
    clip = retarget.settle(resample(clip, fps), offsets, table_geoms, floor)
    err = np.asarray(err)
    return clip, {"clip": path.stem, "skeleton": key, "frames": clip.num_frames,
                  "ik_joint_err_mean_cm": round(100 * float(err.mean()), 2),
                  "ik_joint_err_p95_cm": round(100 * float(np.percentile(err, 95)), 2)}


def bandai_text(path: Path) -> str:
    """'a person runs happily' from a Bandai-Namco clip's content and style labels."""
    parts = path.stem.split("_")
    if len(parts) < 3 or not parts[0].startswith("dataset-"):
        return ""
    content, style = parts[1], parts[2]
    verb = {"run": "runs", "dash": "dashes", "kick": "kicks", "punch": "punches", "slash": "slashes",
            "dance-short": "dances", "walk": "walks"}.get(content, f"does {content}")
    adverb = {"normal": "", "happy": " happily", "sad": " sadly", "angry": " angrily", "proud": " proudly",
              "not-confident": " without confidence", "masculinity": " in a masculine way",
              "masculine": " in a masculine way", "feminine": " in a feminine way", "childish": " childishly",
              "old": " like an old person", "elderly": " like an elderly person", "tired": " tiredly",
              "exhausted": " exhaustedly", "active": " actively", "youthful": " youthfully",
              "musical": " musically", "giant": " like a giant", "chimpira": " like a thug",
              }.get(style, f" {style}")
    return f"a person {verb}{adverb}"


def mocap_dir(source: str, root: Path | None = None) -> Path:
    d = (root or data_root()) / source
    if not d.exists():
        raise FileNotFoundError(f"mocap folder {d} not found: put the {source} BVH files under "
                                f"$HOIJAX_DATA/{source}/")
    return d
