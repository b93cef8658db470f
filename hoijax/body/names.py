"""Names, topology and per-joint facts of the 52-body SMPL-X humanoid (InterMimic's body order).

Every index used elsewhere in hoijax is derived here once; nothing downstream hard-codes an id.
Facts (order, hinge axes, ranges, PD gains) agree with InterMimic's SMPL-X humanoid
(`intermimic_smplx_omomo.xml`) and the paper's supplementary range-of-motion table.
"""

from __future__ import annotations

_FINGERS = ("Index", "Middle", "Pinky", "Ring", "Thumb")


def _arm(side: str) -> list[str]:
    names = [f"{side}_Thorax", f"{side}_Shoulder", f"{side}_Elbow", f"{side}_Wrist"]
    names += [f"{side}_{f}{k}" for f in _FINGERS for k in (1, 2, 3)]
    return names


def _leg(side: str) -> list[str]:
    return [f"{side}_Hip", f"{side}_Knee", f"{side}_Ankle", f"{side}_Toe"]


#: The 52 bodies in simulation order (depth-first, as InterMimic's XML).
BODY_NAMES: tuple[str, ...] = tuple(
    ["Pelvis", *_leg("L"), *_leg("R"), "Torso", "Spine", "Chest", "Neck", "Head", *_arm("L"), *_arm("R")]
)
NUM_BODIES = len(BODY_NAMES)  # 52
BODY_INDEX = {n: i for i, n in enumerate(BODY_NAMES)}


def _parent_name(name: str) -> str | None:
    if name == "Pelvis":
        return None
    side, _, part = name.partition("_")
    chain = {
        "Hip": "Pelvis", "Torso": "Pelvis", "Spine": "Torso", "Chest": "Spine", "Neck": "Chest",
        "Head": "Neck",
    }
    if name in chain:
        return chain[name]
    if part in ("Knee", "Ankle", "Toe", "Hip"):
        prev = {"Hip": None, "Knee": "Hip", "Ankle": "Knee", "Toe": "Ankle"}[part]
        return "Pelvis" if prev is None else f"{side}_{prev}"
    if part == "Thorax":
        return "Chest"
    if part in ("Shoulder", "Elbow", "Wrist"):
        return f"{side}_" + {"Shoulder": "Thorax", "Elbow": "Shoulder", "Wrist": "Elbow"}[part]
    finger, k = part[:-1], int(part[-1])
    return f"{side}_Wrist" if k == 1 else f"{side}_{finger}{k - 1}"


#: Parent body index per body (-1 for the root).
PARENTS: tuple[int, ...] = tuple(
    -1 if (p := _parent_name(n)) is None else BODY_INDEX[p] for n in BODY_NAMES
)

#: hoijax body name -> SMPL-X joint name (SMPL-X's own 55-joint naming).
SMPLX_NAMES: dict[str, str] = {
    "Pelvis": "pelvis", "Torso": "spine1", "Spine": "spine2", "Chest": "spine3", "Neck": "neck",
    "Head": "head",
    **{f"{s}_{p}": f"{side}_{q}" for s, side in (("L", "left"), ("R", "right")) for p, q in (
        ("Hip", "hip"), ("Knee", "knee"), ("Ankle", "ankle"), ("Toe", "foot"), ("Thorax", "collar"),
        ("Shoulder", "shoulder"), ("Elbow", "elbow"), ("Wrist", "wrist"))},
    **{f"{s}_{f}{k}": f"{side}_{f.lower()}{k}" for s, side in (("L", "left"), ("R", "right"))
       for f in _FINGERS for k in (1, 2, 3)},
}

#: Actuated joints: every body but the root, 3 hinges each (x, y, z in the parent-aligned frame).
JOINT_BODIES: tuple[str, ...] = BODY_NAMES[1:]  # 51
HINGE_AXES = ("x", "y", "z")
DOF_NAMES: tuple[str, ...] = tuple(f"{b}_{a}" for b in JOINT_BODIES for a in HINGE_AXES)  # 153
NUM_DOF = len(DOF_NAMES)

FINGER_BODIES: tuple[str, ...] = tuple(n for n in BODY_NAMES if any(f in n for f in _FINGERS))
BODY_JOINTS: tuple[str, ...] = tuple(n for n in JOINT_BODIES if n not in FINGER_BODIES)  # 21
HAND_BODIES = {"L": ("L_Wrist", *[n for n in FINGER_BODIES if n.startswith("L_")]),
               "R": ("R_Wrist", *[n for n in FINGER_BODIES if n.startswith("R_")])}
FOOT_BODIES = ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe")
#: The paper's interaction joints J_int: collar (thorax), shoulder, elbow, wrist of both arms.
J_INT: tuple[str, ...] = tuple(f"{s}_{p}" for s in "LR" for p in ("Thorax", "Shoulder", "Elbow", "Wrist"))


def dof_indices(bodies) -> tuple[int, ...]:
    """Indices into the 153-vector of the hinges of the given bodies."""
    out = []
    for b in bodies:
        j = JOINT_BODIES.index(b)
        out += [3 * j, 3 * j + 1, 3 * j + 2]
    return tuple(out)


BODY_DOF = dof_indices(BODY_JOINTS)  # 63
FINGER_DOF = dof_indices(FINGER_BODIES)  # 90


# PD gains per joint group (stiffness N m/rad, damping N m s/rad), as in PHC/SMPLSim and the
# reference XML's joint stiffness/damping (verified by tests/test_humanoid.py).
def pd_gains(body: str) -> tuple[float, float]:
    """(kp, kd) of a joint body."""
    part = body.partition("_")[2] or body
    if part in ("Hip", "Knee", "Ankle"):
        return 800.0, 80.0
    if part == "Toe":
        return 500.0, 50.0
    if body in ("Torso", "Spine", "Chest"):
        return 1000.0, 100.0
    if body in ("Neck", "Head") or part in ("Thorax", "Shoulder", "Elbow"):
        return 500.0, 50.0
    if part == "Wrist":
        return 300.0, 30.0
    return 100.0, 10.0  # fingers


def joint_range_deg(body: str) -> tuple[tuple[float, float], ...]:
    """Range (deg) of the x, y, z hinges of a joint body (paper supp. RoM table; left mirrored)."""
    if body not in FINGER_BODIES:
        return ((-180.0, 180.0),) * 3
    side, part = body.split("_")
    finger, k = part[:-1], int(part[-1])
    wide, tight = (-55.625, 55.625), (-5.625, 5.625)
    curl = (-5.625, 90.0) if side == "R" else (-90.0, 5.625)
    if finger == "Thumb":
        return {1: (wide, wide, wide), 2: (tight, tight, tight), 3: (curl, tight, tight)}[k]
    return (curl, tight, tight) if k == 3 else (wide, tight, tight)
