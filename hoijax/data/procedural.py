"""Procedural HOI priors for the paper's five interaction categories, built by IK on our body.

A standing body reaches for grasp points on the object (damped least-squares IK on our FK, legs and
trunk held at the standing pose), closes its fingers, lifts the object to the category's height and
holds it; after the grasp the object rigidly follows the hands. The clips use the MotionClip format
(hand contact flags included), so they feed the same onset/anchor code as real OMOMO clips.

Status (2026-12-15, procedural objects): the nearest hand body is, in contact frames, at a median
of 1.8-2.0 cm from the surface for the clothes stand, 2.8 cm for the small box (but up to 49 cm
while its hands lag during the lift), 3.4 cm for the table carry and 6.5 cm for the overhead lift.
The 2 cm goal is not met yet: the wrist targets use a fixed palm offset rather than the palm's real
pose, and nothing yet orients the hands.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jp
import numpy as np

from hoijax.body import names
from hoijax.body.skeleton import Skeleton
from hoijax.data import retarget
from hoijax.data.clip import MotionClip, from_arrays
from hoijax.data.ik import solve_sequence

CATEGORIES = ("smallbox", "clothesstand_left", "clothesstand_right", "largetable_carry", "largetable_overhead")


@dataclasses.dataclass(frozen=True)
class Category:
    object_name: str
    hands: str  # "LR", "L" or "R"
    hold_height: float  # m, height of the grasp points' centre once lifted
    hold_forward: float  # m, in front of the pelvis
    text: str


CATEGORY = {
    "smallbox": Category("smallbox", "LR", 1.05, 0.38, "a person picks up a small box and holds it"),
    "clothesstand_left": Category("clothesstand", "L", 1.15, 0.35,
                                  "a person lifts a clothes stand with the left hand"),
    "clothesstand_right": Category("clothesstand", "R", 1.15, 0.35,
                                   "a person lifts a clothes stand with the right hand"),
    "largetable_carry": Category("largetable", "LR", 0.85, 0.40, "a person carries a large table at hip height"),
    "largetable_overhead": Category("largetable", "LR", 1.85, 0.10, "a person lifts a large table over the head"),
}


def grasp_points(extents: np.ndarray, hands: str, object_name: str = "") -> dict[str, np.ndarray]:
    """Grasp points in the object frame (Z-up, centred): the middle of the side faces (+-y); a table's
    top edge; for one hand, a point on the pole's upper half on that side."""
    half = 0.5 * np.asarray(extents)
    if hands == "LR":
        z = half[2] - 0.015 if object_name == "largetable" else 0.0  # the table's sides are open
        return {"L": np.array([0.0, half[1], z]), "R": np.array([0.0, -half[1], z])}
    s = 1.0 if hands == "L" else -1.0
    return {hands: np.array([0.0, 0.0, 0.25 * half[2]]) + [0.0, s * 0.02, 0.0]}


def closed_hand_dof(closure: float) -> np.ndarray:
    """(90,) finger angles between the relaxed hand (0) and a grip (1): curl the x hinges."""
    lo, hi = retarget.finger_ranges_rad()
    relaxed = retarget.relaxed_hand_dof()
    grip = relaxed.copy()
    for k, b in enumerate(names.FINGER_BODIES):
        i = 3 * k
        side = 1.0 if b.startswith("R_") else -1.0  # curl is +x on the right hand, -x on the left
        grip[i] = np.clip(side * np.deg2rad(50.0 if "Thumb" not in b else 20.0), lo[i], hi[i])
    return relaxed + closure * (grip - relaxed)


def procedural_prior(category: str, skel: Skeleton, extents: np.ndarray, fps: float = 30.0,
                     reach_s: float = 1.0, lift_s: float = 1.0, hold_s: float = 2.0) -> MotionClip:
    """A prior clip for `category`: stand, reach, grasp, lift, hold (object pose and contacts included)."""
    if category not in CATEGORY:
        raise ValueError(f"unknown interaction category {category!r}; expected one of {CATEGORIES}")
    cat = CATEGORY[category]
    ext = np.asarray(extents, np.float64)
    rest = skel.rest_positions
    stand_h = 0.94
    root = np.array([0.0, 0.0, stand_h])
    n_reach, n_lift, n_hold = int(reach_s * fps), int(lift_s * fps), int(hold_s * fps)
    T = n_reach + n_lift + n_hold
    grasp_obj = grasp_points(ext, cat.hands, cat.object_name)
    # object: on the floor in front before the lift, its grasp centre carried to the hold point after
    centre = np.mean(list(grasp_obj.values()), 0)
    obj_rest = np.array([cat.hold_forward, 0.0, 0.5 * ext[2]])  # on the floor in front, until the lift
    obj_hold = np.array([cat.hold_forward, 0.0, cat.hold_height]) - centre
    obj_pos = np.tile(obj_rest, (T, 1))
    for t in range(n_reach, T):
        a = min(1.0, (t - n_reach) / max(n_lift, 1))
        a = 0.5 - 0.5 * np.cos(np.pi * a)
        obj_pos[t] = (1 - a) * obj_rest + a * obj_hold
    obj_quat = np.tile([1.0, 0.0, 0.0, 0.0], (T, 1))
    # targets: legs and trunk at the standing pose, wrists at the grasp points (palm side slightly out)
    targets = np.broadcast_to(rest + root, (T, 52, 3)).copy()
    mask = np.zeros(52, bool)
    hold_ids = [names.BODY_INDEX[b] for b in ("Pelvis", "L_Hip", "R_Hip", "L_Knee", "R_Knee", "L_Ankle",
                                              "R_Ankle", "L_Toe", "R_Toe", "Chest", "Head")]
    mask[hold_ids] = True
    wrist_rest = {s: rest[names.BODY_INDEX[f"{s}_Wrist"]] + root for s in "LR"}
    for s, g in grasp_obj.items():
        wid = names.BODY_INDEX[f"{s}_Wrist"]
        mask[wid] = True
        palm = np.array([0.0, 0.06 if s == "L" else -0.06, 0.0])  # wrist sits a palm's length outside
        for t in range(T):
            goal = obj_pos[t] + g + palm
            a = min(1.0, t / max(n_reach - 1, 1))
            a = 0.5 - 0.5 * np.cos(np.pi * a)
            targets[t, wid] = (1 - a) * wrist_rest[s] + a * goal if t < n_reach else goal
    fingers = jp.asarray(retarget.relaxed_hand_dof(), jp.float32)
    q0 = jp.asarray([1.0, 0.0, 0.0, 0.0], jp.float32)
    rp, rq, dof, _ = solve_sequence(jp.asarray(skel.offsets, jp.float32), jp.asarray(targets, jp.float32),
                                    jp.asarray(mask), fingers, q0)
    dof = np.array(dof)
    closure = np.clip((np.arange(T) - (n_reach - 8)) / 8.0, 0.0, 1.0)
    dof[:, list(names.FINGER_DOF)] = closure[:, None] * closed_hand_dof(1.0) + (1 - closure[:, None]) * \
        retarget.relaxed_hand_dof()
    contact = np.zeros((T, 52), bool)
    touching = np.arange(T) >= n_reach - 2
    for s in grasp_obj:
        contact[touching, names.BODY_INDEX[f"{s}_Wrist"]] = True
        for b in names.HAND_BODIES[s][1:]:
            contact[touching, names.BODY_INDEX[b]] = b.endswith("3")  # fingertips
    return from_arrays(f"procedural_{category}", fps, np.asarray(rp), np.asarray(rq), dof, text=cat.text,
                       object_name=cat.object_name, object_pos=obj_pos, object_quat=obj_quat,
                       body_contact=contact, object_contact=contact.any(1))
