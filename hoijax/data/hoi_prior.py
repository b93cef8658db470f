"""HOI priors, the planning stage's input: hand contact, interaction onset, J_int, contact anchors.

n_onset = first hand-contact frame + 1.5 s (the paper's choice, configurable). Anchors are P object
surface points nearest the hands at n_onset, in the object frame (the paper's A_ref).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.data.clip import MotionClip, kinematics

HAND_IDS = {s: np.array([names.BODY_INDEX[b] for b in names.HAND_BODIES[s]]) for s in "LR"}
J_INT_IDS = np.array([names.BODY_INDEX[b] for b in names.J_INT])


@dataclasses.dataclass(frozen=True)
class PriorConfig:
    onset_delay_s: float = 1.5  # n_onset = first hand contact + this
    contact_threshold: float = 0.03  # m: hand body within this of the object surface counts as contact
    num_anchors: int = 16  # P anchor points per hand


def object_points_world(points_obj: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """(P, 3) object-frame points -> (T, P, 3) world, for poses (T, 3), (T, 4 w-first)."""
    R = np.asarray(rot.quat_to_mat(np.asarray(quat)))
    return np.einsum("tij,pj->tpi", R, points_obj) + pos[:, None]


def geometric_hand_contact(body_pos: np.ndarray, surface_world: np.ndarray, threshold: float) -> np.ndarray:
    """(T, 2) bool: any left / right hand body within threshold of the object's surface points."""
    out = []
    for s in "LR":
        hp = body_pos[:, HAND_IDS[s]]  # (T, H, 3)
        d = np.linalg.norm(hp[:, :, None] - surface_world[:, None], axis=-1).min(-1)  # (T, H)
        out.append((d < threshold).any(-1))
    return np.stack(out, -1)


def stored_hand_contact(clip: MotionClip) -> np.ndarray:
    """(T, 2) bool from the clip's per-body flags."""
    bc = np.asarray(clip.body_contact)
    return np.stack([bc[:, HAND_IDS[s]].any(-1) for s in "LR"], -1)


def interaction_onset(hand_contact: np.ndarray, fps: float, cfg: PriorConfig = PriorConfig()) -> int:
    """n_onset: first frame with any hand contact, plus the onset delay (clamped to the clip)."""
    any_c = hand_contact.any(-1)
    if not any_c.any():
        raise ValueError("clip has no hand contact: no interaction onset")
    first = int(np.argmax(any_c))
    return int(min(first + round(cfg.onset_delay_s * fps), len(any_c) - 1))


def contact_anchors(clip: MotionClip, offsets, surface_obj: np.ndarray, n_onset: int,
                    hands: str = "LR", cfg: PriorConfig = PriorConfig()) -> dict[str, np.ndarray]:
    """Per hand, the P object-frame surface points nearest that hand's bodies at n_onset."""
    if not clip.has_object:
        raise ValueError(f"clip {clip.name} has no object: no anchors")
    kin = kinematics(clip, offsets)
    R = np.asarray(rot.quat_to_mat(np.asarray(clip.object_quat[n_onset])))
    surf_w = surface_obj @ R.T + np.asarray(clip.object_pos[n_onset])
    out = {}
    for s in hands:
        hp = kin.body_pos[n_onset, HAND_IDS[s]]
        d = np.linalg.norm(surf_w[:, None] - hp[None], axis=-1).min(-1)
        out[s] = surface_obj[np.argsort(d)[: cfg.num_anchors]]
    return out


def contact_summary(clip: MotionClip, cfg: PriorConfig = PriorConfig()) -> dict:
    hc = stored_hand_contact(clip)
    summary = {"frames": clip.num_frames, "fps": clip.fps, "text": clip.text, "object": clip.object_name,
               "left_hand_contact_frames": int(hc[:, 0].sum()), "right_hand_contact_frames": int(hc[:, 1].sum()),
               "object_contact_frames": int(np.asarray(clip.object_contact).sum())}
    try:
        summary["n_onset"] = interaction_onset(hc, clip.fps, cfg)
    except ValueError:
        summary["n_onset"] = None
    return summary
