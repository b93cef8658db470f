"""Planning metrics of the paper's Table 1 (supp. C.3) on a plan: C%, C_cons, Pene_obj, Skate, Float, Jitter_pos.

Each metric is one pure jax.numpy kernel over the (T, ...) arrays of one clip (jittable; `jax.vmap` them for
a batch), with an optional `valid` (T,) frame mask so padded segments give exact values. `plan_metrics`
gathers their inputs from a `MotionClip` (FK with the given skeleton offsets, object surface points posed per
frame, foot-sole corners) on the segment from `n_onset` on: the paper evaluates "only motion segments starting
at the onset of object contact" (supp. C.3). It pads the segment to a length bucket, so plans of many lengths
share a few compiled programs.

Units follow the paper's table: C% in % (Table 1 prints it as the fraction C%/100), C_cons in cm (Ours_P's
0.906 for wrist-inpainted plans only reads as cm), Pene_obj in cm, Skate and Float in mm, Jitter_pos in m/s^3.
The floor is the plane z = floor_z (Z-up, metres).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jp
import numpy as np

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.fk import forward_kinematics

HAND_IDS = {s: np.array([names.BODY_INDEX[b] for b in names.HAND_BODIES[s]]) for s in "LR"}
WRIST_IDS = {s: names.BODY_INDEX[f"{s}_Wrist"] for s in "LR"}
#: The 22 SMPL body joints (pelvis + 21, no fingers), the joint set MDM-style motion metrics use.
SMPL22_IDS = np.array([names.BODY_INDEX[b] for b in ("Pelvis", *names.BODY_JOINTS)])


@dataclasses.dataclass(frozen=True)
class PlanMetricsConfig:
    # Contact (C%, and which hands C_cons uses). "geometry": a hand body (wrist or finger origin) within
    # contact_threshold of the nearest object surface point; "flags": the clip's stored per-body hand flags.
    # 5 cm is OMOMO's hand-joint-to-object-vertex threshold (Li et al. 2023, evaluation_metrics.py).
    contact_source: str = "geometry"
    contact_threshold: float = 0.05  # m
    # Skate: a sole corner within this height of the floor in two adjacent frames is on the ground.
    foot_contact_height: float = 0.02  # m
    # Float: a lowest point below this height counts as touching the floor (PhysDiff/UHC's 5 mm tolerance).
    float_tolerance: float = 0.005  # m
    # Float points: "body" = the 52 body origins and the 16 sole corners; "joints" = the body origins only
    # (the paper's literal "lowest body joint").
    float_points: str = "body"
    jitter_bodies: tuple[int, ...] = tuple(int(i) for i in SMPL22_IDS)
    floor_z: float = 0.0  # m


# ---------------------------------------------------------------------------------------------------------
# Geometry helpers


def points_to_world(points_obj, pos, quat):
    """(P, 3) body-frame points -> (T, P, 3) world, for poses pos (T, 3), quat (T, 4, w-first)."""
    R = rot.quat_to_mat(jp.asarray(quat))
    return jp.einsum("tij,pj->tpi", R, jp.asarray(points_obj, R.dtype)) + jp.asarray(pos)[:, None]


def points_in_frame(points_world, frame_pos, frame_quat):
    """(T, P, 3) world points -> the frame (T, 3), (T, 4 w-first) it moves with: R^T (p - o)."""
    R = rot.quat_to_mat(jp.asarray(frame_quat))
    return jp.einsum("tji,tpj->tpi", R, jp.asarray(points_world) - jp.asarray(frame_pos)[:, None])


def sole_corners_world(body_pos, body_quat, soles: dict[int, np.ndarray]):
    """(T, K, 3) world positions of the foot-sole corners (retarget.sole_points) of all foot bodies."""
    return jp.concatenate([points_to_world(pts, body_pos[:, b], body_quat[:, b]) for b, pts in soles.items()], 1)


def _mask(valid, T: int):
    return jp.ones(T, bool) if valid is None else jp.asarray(valid, bool)


def _masked_mean(x, w):
    """Mean of x (T,) over the frames where w (T,) is True; 0 when none are."""
    n = w.sum()
    return jp.where(n > 0, jp.sum(jp.where(w, x, 0.0)) / jp.maximum(n, 1), 0.0)


# ---------------------------------------------------------------------------------------------------------
# Kernels: one metric each. valid (T,) bool marks the frames that count (None: all).


def hand_object_contact(hand_pos, surface_world, threshold: float):
    """(T,) bool: any of the hand's bodies (T, H, 3) within threshold (m) of a surface point (T, P, 3).

    OMOMO's contact test (Li et al. 2023): hand joint to nearest object vertex below 5 cm.
    """
    d = jp.linalg.norm(hand_pos[:, :, None] - surface_world[:, None], axis=-1)  # (T, H, P)
    return d.min(axis=(1, 2)) < threshold


def contact_percentage(contact, valid=None):
    """C% (%, supp. C.3): percentage of frames with hand-object contact; contact (T,) bool."""
    return 100.0 * _masked_mean(jp.asarray(contact, jp.float32), _mask(valid, len(contact)))


def contact_consistency(surface_obj, object_pos, object_quat, hand_pos, hand_quat, valid=None):
    """C_cons (cm, supp. C.3): std over time of the object's points expressed in the hand frame.

    surface_obj (P, 3) object-frame points; object and hand poses (T, 3), (T, 4 w-first). Per point, the
    std is the 3-D one, sqrt(mean_t |x_t - mean_t x|^2) (ddof 0); the value is its mean over the points.
    An object rigidly held gives 0, one translating by A sin(w t) in the hand frame gives A / sqrt(2).
    """
    x = points_in_frame(points_to_world(surface_obj, object_pos, object_quat), hand_pos, hand_quat)
    w = _mask(valid, x.shape[0]).astype(x.dtype)[:, None, None]
    n = jp.maximum(w.sum(), 1.0)
    dev = x - jp.sum(w * x, 0, keepdims=True) / n
    return 100.0 * jp.mean(jp.sqrt(jp.sum(w * dev * dev, (0, 2)) / n))


def object_floor_penetration(surface_world, floor_z: float = 0.0, valid=None):
    """Pene_obj (cm, supp. C.3): depth of the object's lowest point below the floor, mean over frames.

    surface_world (T, P, 3). Frames above the floor count 0, as PhysDiff's Penetrate (Yuan et al. 2023)
    averages its per-frame depth of the lowest point below the ground over all frames.
    """
    depth = jp.maximum(floor_z - surface_world[..., 2].min(-1), 0.0)
    return 100.0 * _masked_mean(depth, _mask(valid, len(depth)))


def foot_skate(contact_points, height: float = 0.02, floor_z: float = 0.0, valid=None):
    """Skate (mm, supp. C.3): mean horizontal displacement per frame of foot points on the ground.

    contact_points (T, K, 3), e.g. the sole corners. As PhysDiff (Yuan et al. 2023): points that touch the
    ground (within `height` m of the floor) in two adjacent frames, and their horizontal displacement
    between them; the mean runs over those (point, frame pair) contacts only ("during contact"), 0 if none.
    A foot sliding at v m/s on the ground at f fps gives 1000 v / f.
    """
    v = _mask(valid, contact_points.shape[0])
    on = (contact_points[..., 2] - floor_z <= height) & v[:, None]  # (T, K)
    both = (on[1:] & on[:-1]).reshape(-1)
    disp = jp.linalg.norm(contact_points[1:, :, :2] - contact_points[:-1, :, :2], axis=-1).reshape(-1)
    return 1000.0 * _masked_mean(disp, both)


def body_float(body_points, tolerance: float = 0.005, floor_z: float = 0.0, valid=None):
    """Float (mm, supp. C.3): height of the body's lowest point above the floor, mean over frames.

    body_points (T, K, 3). As PhysDiff (Yuan et al. 2023): per frame the distance from the ground to the
    lowest body point above it, 0 when it is within `tolerance` m of the floor or below it (penetration,
    not floating), averaged over all frames.
    """
    h = body_points[..., 2].min(-1) - floor_z
    return 1000.0 * _masked_mean(jp.where(h > tolerance, h, 0.0), _mask(valid, len(h)))


def jitter_pos(joint_pos, fps: float, valid=None):
    """Jitter_pos (m/s^3, supp. C.3): mean norm of the third time derivative of joint positions.

    joint_pos (T, J, 3) with T >= 4; the derivative is the third forward difference times fps^3 (exact for
    cubics: z = c t^3 gives 6 c), its norm averaged over the T - 3 frames (those whose 4 frames are all
    valid) and the J joints.
    """
    v = _mask(valid, joint_pos.shape[0])
    d3 = joint_pos[3:] - 3.0 * joint_pos[2:-1] + 3.0 * joint_pos[1:-2] - joint_pos[:-3]
    w = v[3:] & v[2:-1] & v[1:-2] & v[:-3]
    return _masked_mean(jp.linalg.norm(d3, axis=-1).mean(-1), w) * fps**3


# ---------------------------------------------------------------------------------------------------------
# On a clip


FOOT_IDS = np.array([names.BODY_INDEX[b] for b in ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe")])


def style_signature(body_pos, fps: float, valid=None, floor_z: float = 0.0):
    """What a dynamic style does to the body (not a Table 1 column; it shows whether plans follow the text):
    mean planar pelvis speed (m/s; running is fast), pelvis height range (cm; jumping moves it) and the
    highest ankle/toe above the floor (cm; a high kick lifts one), over the valid frames of (T, 52, 3)."""
    T = body_pos.shape[0]
    w = _mask(valid, T)
    pelvis = body_pos[:, 0]
    step = jp.linalg.norm(pelvis[1:, :2] - pelvis[:-1, :2], axis=-1) * fps
    z = pelvis[:, 2]
    big = jp.float32(1e6)
    feet = jp.max(body_pos[:, FOOT_IDS, 2], -1) - floor_z
    return {"Speed_mps": _masked_mean(step, w[1:] & w[:-1]),
            "Pelvis_dz_cm": 100 * (jp.max(jp.where(w, z, -big)) - jp.min(jp.where(w, z, big))),
            "Foot_max_cm": 100 * jp.max(jp.where(w, feet, -big))}


def contacting_hands(hand_contact: np.ndarray) -> str:
    """The hands C_cons is measured in: each hand in contact on at least half of the segment's frames,
    else the one in contact on more frames (left on a tie)."""
    frac = np.asarray(hand_contact, np.float64).mean(0)
    chosen = "".join(s for s, f in zip("LR", frac, strict=True) if f >= 0.5)
    return chosen or "LR"[int(np.argmax(frac))]


@functools.partial(jax.jit, static_argnames=("jitter_ids",))
def _segment_metrics(body_pos, body_quat, obj_pos, obj_quat, surface_obj, soles, valid, fps, tol,
                     jitter_ids: tuple[int, ...]):
    """All metrics of one (padded) segment: both hands' geometric contact (T, 2) and C_cons (2,), Float on
    both point sets; the choices (contact source, hands, float points) are made by the caller."""
    surface_world = points_to_world(surface_obj, obj_pos, obj_quat)
    corners = sole_corners_world(body_pos, body_quat, soles)
    hc = jp.stack([hand_object_contact(body_pos[:, HAND_IDS[s]], surface_world, tol["contact"]) for s in "LR"], -1)
    cons = jp.stack([contact_consistency(surface_obj, obj_pos, obj_quat, body_pos[:, WRIST_IDS[s]],
                                         body_quat[:, WRIST_IDS[s]], valid) for s in "LR"])
    flt = lambda pts: body_float(pts, tol["float"], tol["floor"], valid)
    return {
        "hand_contact": hc,
        "C_cons_cm": cons,
        "Pene_obj_cm": object_floor_penetration(surface_world, tol["floor"], valid),
        "Skate_mm": foot_skate(corners, tol["foot"], tol["floor"], valid),
        "Float_mm_body": flt(jp.concatenate([body_pos, corners], 1)),
        "Float_mm_joints": flt(body_pos),
        "Jitter_pos": jitter_pos(body_pos[:, np.asarray(jitter_ids)], fps, valid),
    }


def plan_metrics(clip, offsets, surface_obj, n_onset: int, *, hands: str | None = None,
                 soles: dict[int, np.ndarray] | None = None, cfg: PlanMetricsConfig = PlanMetricsConfig(),
                 bucket: int = 32) -> dict:
    """Table 1's planning metrics (supp. C.3) of one plan on its frames [n_onset, T).

    clip: MotionClip with an object pose; offsets (52, 3) skeleton offsets (skeleton.fitted_skeleton());
    surface_obj (P, 3) object-frame surface points (ObjectAsset.surface_points); soles: foot-sole corners per
    foot body (retarget.sole_points of the skeleton table's geoms, loaded when None).
    hands: "L", "R" or "LR", the hand(s) whose wrist body frame C_cons uses (the clothesstand-left/right
    categories are one-handed, the others two-handed; the per-hand values are averaged); None picks the
    contacting hands (`contacting_hands`). The segment is padded (last frame repeated, masked out) to a
    multiple of `bucket` frames, so one compiled program serves every length in a bucket.
    Returns C_pct (%), C_frac (the fraction Table 1 prints), C_cons_cm, Pene_obj_cm, Skate_mm, Float_mm,
    Jitter_pos (m/s^3), the style_signature (Speed_mps, Pelvis_dz_cm, Foot_max_cm), and the frames and hands
    used.
    """
    if not clip.has_object:
        raise ValueError(f"clip {clip.name}: no object pose, planning metrics need one")
    T = clip.num_frames
    if not 0 <= n_onset <= T - 4:
        raise ValueError(f"clip {clip.name}: n_onset {n_onset} leaves fewer than 4 of its {T} frames")
    surface_obj = np.asarray(surface_obj, np.float32)
    if surface_obj.ndim != 2 or surface_obj.shape[1] != 3 or len(surface_obj) == 0:
        raise ValueError(f"surface_obj has shape {surface_obj.shape}, expected (P, 3)")
    if hands is not None and hands not in ("L", "R", "LR"):
        raise ValueError(f"hands {hands!r}; expected 'L', 'R', 'LR' or None")
    if cfg.contact_source not in ("geometry", "flags"):
        raise ValueError(f"contact_source {cfg.contact_source!r}; expected 'geometry' or 'flags'")
    if cfg.float_points not in ("body", "joints"):
        raise ValueError(f"float_points {cfg.float_points!r}; expected 'body' or 'joints'")
    if soles is None:
        from hoijax.body.skeleton import load_table
        from hoijax.data.retarget import sole_points

        soles = sole_points(load_table()["geoms"])

    n = T - n_onset
    pad = -n % bucket
    seg = lambda a: jp.asarray(np.concatenate([np.asarray(a)[n_onset:], np.repeat(np.asarray(a)[-1:], pad, 0)]),
                               jp.float32)
    tol = {k: jp.float32(v) for k, v in (("contact", cfg.contact_threshold), ("foot", cfg.foot_contact_height),
                                          ("float", cfg.float_tolerance), ("floor", cfg.floor_z))}
    # FK runs op by op: as one XLA:CPU program its unrolled 52-body chain takes 7-20 s to compile, op by op
    # about 2 s once per bucket length and then ~0.1 s a call.
    body_pos, body_quat = forward_kinematics(jp.asarray(offsets, jp.float32), seg(clip.root_pos),
                                             seg(clip.root_quat), seg(clip.dof))
    soles = {b: jp.asarray(p, jp.float32) for b, p in soles.items()}
    out = _segment_metrics(body_pos, body_quat, seg(clip.object_pos), seg(clip.object_quat),
                           jp.asarray(surface_obj), soles, jp.arange(n + pad) < n, jp.float32(clip.fps), tol,
                           tuple(int(i) for i in cfg.jitter_bodies))
    out = jax.device_get(out)
    sig = jax.device_get(style_signature(body_pos, jp.float32(clip.fps), jp.arange(n + pad) < n, cfg.floor_z))
    if cfg.contact_source == "flags":
        bc = np.asarray(clip.body_contact)[n_onset:]
        hc = np.stack([bc[:, HAND_IDS[s]].any(-1) for s in "LR"], -1)
    else:
        hc = out["hand_contact"][:n]
    hands = contacting_hands(hc) if hands is None else hands
    c_pct = 100.0 * float(hc.any(-1).mean())  # contact_percentage, on the host
    return {
        "C_pct": c_pct,
        "C_frac": c_pct / 100.0,
        "C_cons_cm": float(np.mean([out["C_cons_cm"]["LR".index(s)] for s in hands])),
        "Pene_obj_cm": float(out["Pene_obj_cm"]),
        "Skate_mm": float(out["Skate_mm"]),
        "Float_mm": float(out[f"Float_mm_{cfg.float_points}"]),
        "Jitter_pos": float(out["Jitter_pos"]),
        **{k: float(v) for k, v in sig.items()},
        "frames": n,
        "hands": hands,
    }
