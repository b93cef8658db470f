"""Procedural HOI priors for the paper's five interaction categories, built by IK on our body.

A standing body reaches for grasp frames on the object's surface, places its palms flat on them
(palm centre, palm normal against the surface normal, fingers along a chosen tangent: one 6D wrist
target per hand, backed out along the normal where a curved hand would dip into the surface), closes
each finger until it touches the surface, lifts the object to the category's height and holds it.
The body follows a planned crouch (crouch_plan: the shallowest pelvis-down-and-back, trunk-forward
posture that brings each shoulder within reach of its wrist target, feet fixed, so knees and hips
bend), and whole-body damped least squares (ik.solve_pose_sequence) solves every frame with the wrist
targets weighted hardest. From the grasp on the object is the driver: its lift path is planned and
the wrist targets are fixed in its frame, so the solved wrists keep their relative pose; the object
pose is then read back from the solved wrists. Real meshes are first brought to an upright, centred
canonical frame (the OMOMO meshes are stored tilted); the clip's object pose is that of the mesh's
own frame, as for real OMOMO clips.

Measured 2026-12-15, 2-core CPU (fitted skeleton, 30 fps, 120 frames): over the stored hand-contact frames, the
contacting hand's nearest hand body to the object's mesh surface (cm: median / p95 / max), the
minimum signed distance of any hand body (cm, negative inside), the worst drift of the object's pose
in a holding wrist's frame from the lift's start (mm / deg), and the worst wrist IK residual while
held (mm):

    category             procedural objects                    real OMOMO meshes (smallbox: box proxy)
    clothesstand_left    0.18/0.18/0.18 sd -0.25 0.01/0.07 0.02    0.52/0.52/0.52 sd -0.51 0.01/0.10 0.02
    clothesstand_right   0.20/0.20/0.20 sd -0.17 0.01/0.05 0.02    0.16/0.16/0.30 sd -1.60 0.01/0.10 0.02
    smallbox             0.13/0.13/0.13 sd -0.40 0.01/0.05 0.04    0.13/0.13/0.13 sd -0.40 0.01/0.06 0.04
    largetable_carry     0.07/0.14/0.14 sd -0.84 0.01/0.09 0.02    0.19/0.19/0.19 sd -0.40 0.01/0.09 0.02
    largetable_overhead  0.29/0.35/0.35 sd -0.82 0.02/0.10 0.03    0.40/0.40/0.40 sd -0.40 0.01/0.10 0.03

The largetable_carry and smallbox rows are of the first prior version (the table gripped 12 cm behind its top's
centre, the box mid-face, and the box then 0.38 x 0.42 x 0.23 m, the axis-aligned box over its sample points);
versions 2-4 grip near the near edges, version 4 the box at its true 0.24 x 0.35 x 0.15 m, and meet the same goals
(tests/test_procedural.py), with no body more than 1 cm inside the object (`body_clearance`).

Pelvis height at the grasp (m): smallbox 0.42 (full squat, grasp 16 cm above the floor), table 0.52-0.54,
clothes stand 0.86-0.94; while holding, 0.89-0.94. The clip takes about 5-8 s to build once the IK is
compiled (about 40 s, once per process).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jp
import numpy as np
import trimesh

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.fk import forward_kinematics
from hoijax.body.skeleton import Skeleton
from hoijax.data import retarget
from hoijax.data.clip import MotionClip, from_arrays
from hoijax.data.ik import solve_pose_sequence

# the priors' geometry; caches of built priors (planning/corpus.py) carry it. 2: the carry grips the table near
# its near corners; 3: the box near its near edges (body_clearance); 4: the box at its true size, 0.24 x 0.35 x
# 0.15 m (the oriented box over its sample points; it was their axis-aligned box, 0.38 x 0.42 x 0.23); 5: the
# box gripped 1.5 cm further back (geometry version 2's forearms); 6: the overhead lift turns the table upside down
# (OMOMO's overhead clips), gripped 0.5 m in front
PRIOR_VERSION = "6"
CATEGORIES = ("smallbox", "clothesstand_left", "clothesstand_right", "largetable_carry", "largetable_overhead")


@dataclasses.dataclass(frozen=True)
class Category:
    object_name: str
    hands: str  # "LR", "L" or "R"
    hold_height: float  # m, height of the grasp points' centre once lifted
    hold_forward: float  # m, in front of the pelvis
    text: str
    fingers: str = "forward"  # finger direction on a flat grasp face: "forward" (+x), "up" (+z) or "forward_down"
    grasp_x: float = 0.0  # m, the two-hand grasp points' offset along the object's x (negative: toward the body)
    rest_forward: float | None = None  # m, the grasp centre in front of the pelvis at rest (None: hold_forward)
    flip_deg: float = 0.0  # the lift turns the object this far about the grasp line, its top toward the body


CATEGORY = {
    # the palms 3.3 cm from the box's near edges: on geometry version 2 (docs/HUMANOID.md) both forearms went 21 mm
    # into it at 5 cm (-0.07), 9 mm at -0.085 (version 1, the 0.38 m deep axis-aligned box: grasp_x 0, mid-face,
    # put the right forearm 51 mm inside it)
    "smallbox": Category("smallbox", "LR", 1.05, 0.38, "a person picks up a small box and holds it",
                         fingers="forward_down", grasp_x=-0.085),
    "clothesstand_left": Category("clothesstand", "L", 1.15, 0.35,
                                  "a person lifts a clothes stand with the left hand"),
    "clothesstand_right": Category("clothesstand", "R", 1.15, 0.35,
                                   "a person lifts a clothes stand with the right hand"),
    # the grip 4 cm from the table's near corners: further back the forearms lay along the top's side edge
    # (at grasp_x -0.12 the hips met the table in the crouch, 67 mm deep, the forearm when held; body_clearance)
    "largetable_carry": Category("largetable", "LR", 1.0, 0.32, "a person carries a large table at hip height",
                                 grasp_x=-0.24),
    # as in OMOMO's overhead clips (sub2_largetable_007/008/016-018): the side edges gripped 0.5 m in front of the
    # pelvis, the table turned upside down over the lift (its top toward the body), held centred over the head;
    # upright, it rose through the chest and head (-133 mm, docs/DATA.md)
    "largetable_overhead": Category("largetable", "LR", 1.85, 0.08, "a person lifts a large table over the head",
                                    fingers="forward_down", grasp_x=-0.07, rest_forward=0.5, flip_deg=180.0),
}

PALM_GAP = 0.020  # m: the palm's contact plane lies this far below the wrist origin (wrist frame -z)
FINGER_CLEARANCE = 0.008  # m: a closing finger stops when its joint centres come this close to the surface
SEAT_TOLERANCE = 0.004  # m: a grasping hand's joint centres may sit at most this deep in the surface
STAND_HEIGHT = 0.94  # m, pelvis height of the standing body
BOX_GRASP_HEIGHT = 0.7  # of the box's side face, from its bottom
SQUAT_HEIGHT = 0.40  # m, pelvis height of the deepest planned crouch
SQUAT_BACK = 0.20  # m, the pelvis sits back this far in the deepest crouch (weight over the feet)
SQUAT_PELVIS_PITCH = 0.7  # rad, forward pelvis tilt in the deepest crouch
SQUAT_LEAN = 1.25  # rad, forward trunk (chest) lean in the deepest crouch
REACH = 0.88  # shoulder-to-wrist distance the crouch plan allows, as a fraction of the arm's length
WRIST_W, WRIST_ROT_W = 30.0, 10.0  # IK weights: per m of wrist position, per rad of wrist rotation
FOOT_W, PELVIS_W, PELVIS_ROT_W, CHEST_ROT_W = 30.0, 3.0, 2.0, 1.0
IK_ITERS = 24  # Gauss-Newton steps per frame
IK_DAMPING = 1e-3  # Levenberg damping: steadies the steps near a stretched arm


# ------------------------------------------------------------------------------------------------
# Object geometry in its canonical frame (upright, centred on its bounding box, resting floor at -h/2)


@dataclasses.dataclass(frozen=True)
class ObjectGeometry:
    mesh: trimesh.Trimesh  # canonical frame
    hull_planes: tuple[np.ndarray, ...]  # per convex part (F, 4): n . p - b <= 0 inside
    R0: np.ndarray  # canonical = R0 @ (mesh point - c0)
    c0: np.ndarray

    def sdf(self, p: np.ndarray) -> np.ndarray:
        """Signed distance (m, negative inside) of canonical points (..., 3): exact magnitude, hull sign."""
        flat = np.asarray(p, np.float64).reshape(-1, 3)
        _, dist, _ = trimesh.proximity.closest_point(self.mesh, flat)
        inside = np.zeros(len(flat), bool)
        for pl in self.hull_planes:
            inside |= (flat @ pl[:, :3].T - pl[:, 3]).max(-1) < 0.0
        return np.where(inside, -dist, dist).reshape(np.shape(p)[:-1])


def _planes(vertices: np.ndarray) -> np.ndarray:
    h = trimesh.convex.convex_hull(vertices)
    n = np.asarray(h.face_normals)
    return np.concatenate([n, np.sum(n * h.vertices[h.faces[:, 0]], -1, keepdims=True)], -1)


def _upright_rotation(name: str, mesh: trimesh.Trimesh) -> np.ndarray:
    """Rotation taking the stored mesh upright (z up). OMOMO's table is stored y-up; the clothes stand's
    pole lies tilted, so its axis is fitted (PCA on the pole's middle part, base end down); the small box lies
    oblique in its frame: its shortest axis goes up (as it rests in the OMOMO clips), its longest across (y)."""
    if name == "largetable":
        return np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # y up -> z up
    if name == "smallbox":
        from hoijax.assets.objects import box_axes

        return box_axes(mesh.vertices)[0][[1, 2, 0]]  # rows: the middle, longest, shortest axis
    if name != "clothesstand":
        return np.eye(3)
    pts, _ = trimesh.sample.sample_surface(mesh, 20000, seed=0)
    c = pts.mean(0)
    axis = np.linalg.svd(pts - c, full_matrices=False)[2][0]
    s = (pts - c) @ axis
    mid = (s > np.quantile(s, 0.3)) & (s < np.quantile(s, 0.7))
    c = pts[mid].mean(0)
    axis = np.linalg.svd(pts[mid] - c, full_matrices=False)[2][0]
    s = (pts - c) @ axis
    spread = lambda m: np.linalg.norm((pts[m] - c) - np.outer(s[m], axis), axis=-1).mean()
    if spread(s > np.quantile(s, 0.9)) > spread(s < np.quantile(s, 0.1)):
        axis = -axis  # the wider end (the base) goes down
    v = np.cross(axis, [0.0, 0.0, 1.0])
    sn, cs = np.linalg.norm(v), float(axis[2])
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K * ((1 - cs) / max(sn ** 2, 1e-12))


def object_geometry(object_name: str, extents: np.ndarray, obj=None) -> ObjectGeometry:
    """Canonical geometry of an ObjectAsset `obj`, or of the procedural shape scaled to `extents`."""
    if obj is None or obj.source == "procedural" or obj.render_mesh is None:
        from hoijax.assets.objects import procedural_parts

        parts = procedural_parts(object_name)
        mesh = trimesh.util.concatenate(parts)
        scale = np.asarray(extents, np.float64) / mesh.extents
        hulls = [np.asarray(p.vertices) * scale for p in parts]
        mesh = trimesh.Trimesh(np.asarray(mesh.vertices) * scale, mesh.faces, process=False)
        return ObjectGeometry(mesh, tuple(_planes(h) for h in hulls), np.eye(3), np.zeros(3))
    mesh = obj.render_mesh
    R0 = _upright_rotation(object_name, mesh)
    v = np.asarray(mesh.vertices) @ R0.T
    c0 = R0.T @ (0.5 * (v.min(0) + v.max(0)))
    canon = trimesh.Trimesh((np.asarray(mesh.vertices) - c0) @ R0.T, mesh.faces, process=False)
    hulls = [(np.asarray(h) - c0) @ R0.T for h in obj.hulls]
    return ObjectGeometry(canon, tuple(_planes(h) for h in hulls), R0, c0)


@dataclasses.dataclass(frozen=True)
class GraspFrame:
    point: np.ndarray  # (3,) on the surface, canonical frame
    normal: np.ndarray  # (3,) outward surface normal
    fingers: np.ndarray  # (3,) tangent the fingers point along


def grasp_frames(cat: Category, geom: ObjectGeometry) -> dict[str, GraspFrame]:
    """Per hand, the palm's contact frame on the object: the middle of the side faces (+-y) for the box,
    the top's side edges for the table, the pole's upper half (hand beside it) for the clothes stand."""
    pts, _ = trimesh.sample.sample_surface(geom.mesh, 30000, seed=0)
    lo, hi = geom.mesh.bounds
    ex, ez = np.array([1.0, 0, 0]), np.array([0, 0, 1.0])
    out = {}
    if cat.hands == "LR":
        for s, sign in (("L", 1.0), ("R", -1.0)):
            y = hi[1] if s == "L" else lo[1]
            face = pts[np.abs(pts[:, 1] - y) < 0.004]
            if cat.object_name == "largetable":  # the top's edge: the face's points within 10 cm of the top
                face = face[face[:, 2] > hi[2] - 0.10]
                face = face[np.abs(face[:, 0] - cat.grasp_x) < 0.12]
                z = 0.5 * (face[:, 2].min() + hi[2])
            else:  # the upper part of the side face: less of a crouch to reach it
                z = face[:, 2].min() + BOX_GRASP_HEIGHT * (face[:, 2].max() - face[:, 2].min())
            n = np.array([0.0, sign, 0.0])
            u = {"forward": ex, "up": ez, "forward_down": (ex - ez) / np.sqrt(2.0)}[cat.fingers]
            out[s] = GraspFrame(np.array([cat.grasp_x, y, z]), n, u)
        return out
    s = cat.hands
    sign = 1.0 if s == "L" else -1.0
    z = 0.25 * (hi[2] - lo[2]) / 2.0
    ring = pts[np.abs(pts[:, 2] - z) < 0.01]
    centre = np.median(ring, 0)
    radius = float(np.median(np.linalg.norm((ring - centre)[:, :2], axis=-1)))
    n = np.array([0.0, sign, 0.0])
    return {s: GraspFrame(np.array([centre[0], centre[1] + sign * radius, z]), n, ex)}


# ------------------------------------------------------------------------------------------------
# The hand: palm frame in the wrist frame, finger closure


def _hand_rest(skel: Skeleton, finger_dof: np.ndarray):
    """Hand body positions / quaternions in the wrist frame (body pose zero: frames world-aligned)."""
    n = finger_dof.shape[0]
    dof = np.zeros((n, 153), np.float32)
    dof[:, np.array(names.FINGER_DOF)] = finger_dof
    P, Q = forward_kinematics(jp.asarray(skel.offsets, jp.float32), jp.zeros((n, 3)),
                              jp.tile(jp.array([1.0, 0, 0, 0]), (n, 1)), jp.asarray(dof))
    return np.asarray(P), np.asarray(Q)


def palm_frame(skel: Skeleton, side: str, along: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    """(palm contact point (3,), basis (3, 3) columns [out of the palm, along the fingers, across])
    in the wrist frame: the palm plane PALM_GAP below the wrist, `along` of the way to the knuckles."""
    rest = skel.rest_positions
    w = rest[names.BODY_INDEX[f"{side}_Wrist"]]
    knuckles = np.array([rest[names.BODY_INDEX[f"{side}_{f}1"]] - w for f in ("Index", "Middle", "Ring", "Pinky")])
    fwd = np.array([0.0, 1.0 if side == "L" else -1.0, 0.0])
    out = np.array([0.0, 0.0, -1.0])
    point = np.array([knuckles[:, 0].mean(), along * knuckles[:, 1].mean(), -PALM_GAP])
    return point, np.stack([out, fwd, np.cross(out, fwd)], -1)


def wrist_target(frame: GraspFrame, skel: Skeleton, side: str, along: float = 0.6):
    """Wrist rotation (3, 3) and position (3,), canonical frame, that lay the palm on the grasp frame."""
    p, B = palm_frame(skel, side, along)
    want = np.stack([-frame.normal, frame.fingers, np.cross(-frame.normal, frame.fingers)], -1)
    R = want @ B.T
    return R, frame.point - R @ p


_FINGERS = ("Index", "Middle", "Pinky", "Ring", "Thumb")


def _finger_path(side: str, finger: str, s: np.ndarray) -> np.ndarray:
    """(S, 9) hinge angles of one finger's three bodies along its closure path, s in [0, 1] open -> closed."""
    curl = 1.0 if side == "R" else -1.0
    relaxed = retarget.relaxed_hand_dof()
    k0 = names.FINGER_BODIES.index(f"{side}_{finger}1")
    base = relaxed[3 * k0: 3 * k0 + 9].copy()
    if finger == "Thumb":
        open_x, shut_x = np.array([0.0, 0.0, 0.0]), np.array([0.5, 0.1, 1.0])
    else:
        open_x, shut_x = np.array([-0.3, -0.9, -0.09]), np.array([0.95, 0.95, 1.3])
    out = np.repeat(base[None], len(s), 0)
    out[:, 0::3] = curl * (open_x + s[:, None] * (shut_x - open_x))
    lo, hi = retarget.finger_ranges_rad()
    return np.clip(out, lo[3 * k0: 3 * k0 + 9], hi[3 * k0: 3 * k0 + 9])


def close_fingers(skel: Skeleton, geom: ObjectGeometry, side: str, R: np.ndarray, t: np.ndarray,
                  steps: int = 21) -> np.ndarray:
    """(90,) finger angles for a hand whose wrist sits at (R, t): each finger closes from open until one of
    its joint centres or its tip comes within FINGER_CLEARANCE of the surface (kept open if none fits)."""
    s = np.linspace(0.0, 1.0, steps)
    fingers = retarget.relaxed_hand_dof().copy()
    cands = []
    for f in _FINGERS:
        k0 = names.FINGER_BODIES.index(f"{side}_{f}1")
        d = np.repeat(fingers[None], steps, 0)
        d[:, 3 * k0: 3 * k0 + 9] = _finger_path(side, f, s)
        cands.append(d)
    P, Q = _hand_rest(skel, np.concatenate(cands))
    P = P - P[:, names.BODY_INDEX[f"{side}_Wrist"]][:, None]
    for i, f in enumerate(_FINGERS):
        ids = [names.BODY_INDEX[f"{side}_{f}{k}"] for k in (2, 3)]
        b3 = ids[1]
        tip_local = skel.offsets[b3] * (0.018 / np.linalg.norm(skel.offsets[b3]))
        Pi, Qi = P[i * steps:(i + 1) * steps], Q[i * steps:(i + 1) * steps]
        tip = Pi[:, b3] + np.asarray(rot.quat_rotate(np.asarray(Qi[:, b3]), np.asarray(tip_local)))
        pts = np.concatenate([Pi[:, ids], tip[:, None]], 1) @ R.T + t  # (S, 3, 3) canonical
        clear = geom.sdf(pts).min(-1)
        ok = clear >= FINGER_CLEARANCE
        j = (int(np.argmin(ok)) - 1 if not ok.all() else steps - 1) if ok[0] else int(np.argmax(clear))
        k0 = names.FINGER_BODIES.index(f"{side}_{f}1")
        fingers[3 * k0: 3 * k0 + 9] = cands[i][j, 3 * k0: 3 * k0 + 9]
    return fingers


def hand_clearance(skel: Skeleton, geom: ObjectGeometry, side: str, R: np.ndarray, t: np.ndarray,
                   fingers: np.ndarray) -> float:
    """Smallest signed distance (m, negative inside) of the hand's joint centres to the surface, wrist at R, t."""
    P, _ = _hand_rest(skel, fingers[None])
    ids = [names.BODY_INDEX[b] for b in names.HAND_BODIES[side]]
    local = P[0, ids] - P[0, names.BODY_INDEX[f"{side}_Wrist"]]
    return float(geom.sdf(local @ R.T + t).min())


def body_clearance(clip: MotionClip, skel: Skeleton, geom: ObjectGeometry, samples: int = 5) -> np.ndarray:
    """(T, B) smallest signed distance (m, negative inside) of each non-hand body's collision geom (the shipped
    skeleton table's capsules, boxes and spheres: `samples` axis points less the radius, a box's centre and
    corners) to the object; B = the 20 body links of names.BODY_NAMES outside HAND_BODIES, in that order."""
    from hoijax.body.skeleton import load_table
    from hoijax.data.clip import kinematics

    hands = set(names.HAND_BODIES["L"]) | set(names.HAND_BODIES["R"])
    bodies = [i for i, b in enumerate(names.BODY_NAMES) if b not in hands]
    geoms = load_table()["geoms"]
    kin = kinematics(clip, skel.offsets)
    pts, radius = [], []  # per body: (S, 3) local points and the radius they stand for
    for i in bodies:
        g = geoms[i]
        if g["type"] == "capsule":
            a, b = np.asarray(g["fromto"][:3]), np.asarray(g["fromto"][3:])
            pts.append(a + np.linspace(0.0, 1.0, samples)[:, None] * (b - a))
            radius.append(g["size"][0])
        elif g["type"] == "box":
            corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float64)
            pts.append(np.concatenate([np.asarray(g["pos"])[None], g["pos"] + corners * np.asarray(g["size"])]))
            radius.append(0.0)
        else:
            pts.append(np.asarray(g["pos"], np.float64)[None])
            radius.append(g["size"][0])
    Rb = np.asarray(rot.quat_to_mat(jp.asarray(kin.body_quat[:, bodies])), np.float64)  # (T, B, 3, 3)
    Ro = np.asarray(rot.quat_to_mat(jp.asarray(clip.object_quat)), np.float64)  # (T, 3, 3)
    pos = np.asarray(clip.object_pos, np.float64)
    out = np.zeros((clip.num_frames, len(bodies)))
    for k, (p, r) in enumerate(zip(pts, radius, strict=True)):
        world = np.einsum("tij,sj->tsi", Rb[:, k], p) + kin.body_pos[:, bodies[k], None]
        local = np.einsum("tji,tsj->tsi", Ro, world - pos[:, None])  # object's own (mesh) frame
        out[:, k] = geom.sdf((local - geom.c0) @ geom.R0.T).min(-1) - r
    return out


# ------------------------------------------------------------------------------------------------
# The clip


def _smooth(a):
    a = np.clip(a, 0.0, 1.0)
    return a * a * (3 - 2 * a)


def _mat_to_quat(R) -> np.ndarray:
    return np.asarray(rot.mat_to_quat(np.asarray(R, np.float32)), np.float64)


def _quat_to_mat(q) -> np.ndarray:
    return np.asarray(rot.quat_to_mat(np.asarray(q, np.float32)), np.float64)


def _slerp(q0, q1, a):
    if np.dot(q0, q1) < 0:
        q1 = -q1
    th = np.arccos(np.clip(np.dot(q0, q1), -1, 1))
    if th < 1e-6:
        return q0
    return (np.sin((1 - a) * th) * q0 + np.sin(a * th) * q1) / np.sin(th)


def _nominal_pose() -> np.ndarray:
    """(63,) body hinges of the standing prior: arms hanging, elbows and knees slightly bent."""
    dof = np.zeros(153)
    for b, axis, v in (("L_Shoulder", 0, -1.3), ("R_Shoulder", 0, 1.3), ("L_Elbow", 2, 0.3), ("R_Elbow", 2, -0.3),
                       ("L_Knee", 1, 0.15), ("R_Knee", 1, 0.15), ("L_Hip", 1, -0.1), ("R_Hip", 1, -0.1)):
        dof[3 * names.JOINT_BODIES.index(b) + axis] = v
    return dof[list(names.BODY_DOF)]


def _nominal_weights() -> np.ndarray:
    w = np.zeros(153)
    for b in names.BODY_JOINTS:
        part = b.partition("_")[2] or b
        w[list(names.dof_indices([b]))] = {"Torso": 0.03, "Spine": 0.03, "Chest": 0.03, "Neck": 0.1,
                                           "Head": 0.1, "Hip": 0.01, "Knee": 0.005, "Ankle": 0.01,
                                           "Toe": 0.1, "Thorax": 0.02, "Shoulder": 0.002, "Elbow": 0.002,
                                           "Wrist": 0.002}[part]
    return w[list(names.BODY_DOF)]


@dataclasses.dataclass(frozen=True)
class Crouch:
    depth: np.ndarray  # (T,) in [0, 1]: 0 standing, 1 the deepest crouch
    pelvis_pos: np.ndarray  # (T, 3)
    pelvis_quat: np.ndarray  # (T, 4)
    chest_quat: np.ndarray  # (T, 4)


def _pitch_quat(a) -> np.ndarray:
    a = np.asarray(a, np.float64)
    return np.stack([np.cos(a / 2), np.zeros_like(a), np.sin(a / 2), np.zeros_like(a)], -1)


def crouch_plan(skel: Skeleton, wrists: dict[str, np.ndarray], active: np.ndarray, lead: int = 2,
                width: int = 3) -> Crouch:
    """The shallowest crouch per frame (pelvis down and back, pelvis and trunk pitched forward, all in
    proportion to one depth) that brings each shoulder within REACH of its wrist target (T, 3), scaled by
    `active` (T,) in [0, 1] (0 while the hands hang), held `lead` frames ahead and smoothed, so the body
    is down before the hands need it."""
    rest = skel.rest_positions
    c = np.linspace(0.0, 1.0, 51)
    pelvis = np.stack([-SQUAT_BACK * c, 0 * c, STAND_HEIGHT - (STAND_HEIGHT - SQUAT_HEIGHT) * c], -1)
    lean = SQUAT_LEAN * c
    need = np.zeros(len(next(iter(wrists.values()))))
    for s, target in wrists.items():
        sh = rest[names.BODY_INDEX[f"{s}_Shoulder"]] - rest[0]
        el, wr = (rest[names.BODY_INDEX[f"{s}_{b}"]] for b in ("Elbow", "Wrist"))
        arm = np.linalg.norm(el - rest[names.BODY_INDEX[f"{s}_Shoulder"]]) + np.linalg.norm(wr - el)
        shoulder = pelvis + np.stack([np.sin(lean) * sh[2] + np.cos(lean) * sh[0], np.full_like(c, sh[1]),
                                      np.cos(lean) * sh[2] - np.sin(lean) * sh[0]], -1)  # (C, 3)
        dist = np.linalg.norm(shoulder[None] - target[:, None], axis=-1)  # (T, C)
        ok = dist <= REACH * arm
        # out of reach at every depth: the depth that comes nearest (deepest for a low target, standing for one
        # overhead, where a crouch only takes the shoulder further away)
        need = np.maximum(need, np.where(ok.any(-1), c[np.argmax(ok, -1)], c[np.argmin(dist, -1)]))
    need = need * active
    T = len(need)
    ahead = np.array([need[max(0, t - width): t + lead + 1].max() for t in range(T)])
    depth = np.array([ahead[max(0, t - width): t + width + 1].mean() for t in range(T)])
    depth = np.maximum(depth, need)
    pos = np.stack([-SQUAT_BACK * depth, 0 * depth, STAND_HEIGHT - (STAND_HEIGHT - SQUAT_HEIGHT) * depth], -1)
    return Crouch(depth, pos, _pitch_quat(SQUAT_PELVIS_PITCH * depth), _pitch_quat(SQUAT_LEAN * depth))


def procedural_prior(category: str, skel: Skeleton, extents: np.ndarray, fps: float = 30.0,
                     reach_s: float = 1.0, lift_s: float = 1.0, hold_s: float = 2.0, obj=None) -> MotionClip:
    """A prior clip for `category`: stand, reach, grasp, lift, hold (object pose and contacts included).

    obj: the ObjectAsset to build on (its real mesh when it has one); None builds on the procedural shape
    of the category's object scaled to `extents`. The object pose is that of the asset's own frame.
    """
    if category not in CATEGORY:
        raise ValueError(f"unknown interaction category {category!r}; expected one of {CATEGORIES}")
    cat = CATEGORY[category]
    geom = object_geometry(cat.object_name, extents, obj)
    frames = grasp_frames(cat, geom)
    n_reach, n_lift, n_hold = int(reach_s * fps), int(lift_s * fps), int(hold_s * fps)
    T = n_reach + n_lift + n_hold
    n_touch = n_reach - 4  # the palms arrive; fingers close over the last frames of the reach
    n_first = n_reach - 2  # first contact frame
    lo, hi = geom.mesh.bounds
    # object (canonical frame): on the floor in front, grasp centre at rest_forward; lifted to hold_height at
    # hold_forward
    centre = np.mean([f.point for f in frames.values()], 0)
    side_y = 0.0 if cat.hands == "LR" else (0.12 if cat.hands == "L" else -0.12)
    rest_forward = cat.hold_forward if cat.rest_forward is None else cat.rest_forward
    grip_rest = np.array([rest_forward, side_y, centre[2] - lo[2]])  # the grasp centre on the floor, then held
    grip_hold = np.array([cat.hold_forward, side_y, cat.hold_height])
    a = (np.arange(T) - n_reach) / max(n_lift, 1)
    if cat.flip_deg:  # up in front while it turns, back over the head in the second part (OMOMO's overhead clips)
        ax, az = _smooth((a - 0.4) / 0.6), _smooth(a)
    else:
        ax = az = _smooth(a)
    grip = grip_rest + np.stack([ax, ax, az], -1) * (grip_hold - grip_rest)
    # the object's canonical frame turned about the grasp line (y) by -flip (its top toward the body, legs
    # forward, then up): canonical point X -> obj_rot (X - centre) + grip
    turn = -np.deg2rad(cat.flip_deg) * _smooth(a)
    obj_rot = retarget._axis_rot(np.broadcast_to([0.0, 1.0, 0.0], turn.shape + (3,)), turn)
    obj_plan = grip - np.einsum("tij,j->ti", obj_rot, centre)
    obj_rest = obj_plan[0]
    # wrist targets: hanging hands -> pre-grasp (6 cm off the surface) -> palm on the grasp frame -> follow
    rest_w = _hand_rest_world(skel)
    pts_body, pts_target, pts_w, rot_body, rot_target, rot_w = [], [], [], [], [], []
    finger_track = np.repeat(retarget.relaxed_hand_dof()[None], T, 0)
    grasp = {}
    for s, f in frames.items():
        R, t = wrist_target(f, skel, s, 0.6 if cat.hands == "LR" else 0.85)
        closed = close_fingers(skel, geom, s, R, t)
        sink = -hand_clearance(skel, geom, s, R, t, closed)
        if sink > SEAT_TOLERANCE:  # a curved hand (thumb, pinky) dips below the palm plane: back it out
            t = t + (sink - SEAT_TOLERANCE) * f.normal
            closed = close_fingers(skel, geom, s, R, t)
        grasp[s] = (R, t)
        k = np.array([3 * j + a for j, b in enumerate(names.FINGER_BODIES) if b.startswith(s + "_")
                      for a in range(3)])
        opened_full = retarget.relaxed_hand_dof().copy()
        for fg in _FINGERS:
            k0 = names.FINGER_BODIES.index(f"{s}_{fg}1")
            opened_full[3 * k0: 3 * k0 + 9] = _finger_path(s, fg, np.zeros(1))[0]
        c = _smooth((np.arange(T) - n_touch) / max(n_reach - n_touch, 1))[:, None]
        relax_to_open = _smooth(np.arange(T) / max(n_touch - 8, 1))[:, None]
        pre = (1 - relax_to_open) * retarget.relaxed_hand_dof() + relax_to_open * opened_full
        track = (1 - c) * pre + c * closed
        finger_track[:, k] = track[:, k]
        wid = names.BODY_INDEX[f"{s}_Wrist"]
        q_grasp = _mat_to_quat(R)
        q_rest = rest_w[s][1]
        tgt_p, tgt_q = np.zeros((T, 3)), np.zeros((T, 4))
        for i in range(T):
            if i < n_touch - 8:
                b = _smooth(i / max(n_touch - 8, 1))
                pre_p = t + 0.06 * f.normal + obj_rest
                tgt_p[i] = (1 - b) * rest_w[s][0] + b * pre_p
                tgt_q[i] = _slerp(q_rest, q_grasp, b)
            elif i < n_touch:
                b = _smooth((i - (n_touch - 8)) / 8.0)
                tgt_p[i] = obj_rot[i] @ (t + (1 - b) * 0.06 * f.normal) + obj_plan[i]
                tgt_q[i] = _mat_to_quat(obj_rot[i] @ R)
            else:
                tgt_p[i] = obj_rot[i] @ t + obj_plan[i]
                tgt_q[i] = _mat_to_quat(obj_rot[i] @ R)
        pts_body.append(wid)
        pts_target.append(tgt_p)
        pts_w.append(np.full(T, WRIST_W))
        rot_body.append(wid)
        rot_target.append(tgt_q)
        rot_w.append(np.full(T, WRIST_ROT_W))
    for s in "LR":  # a free hand keeps hanging (same problem shape for every category: one compile)
        if s not in frames:
            pts_body.append(names.BODY_INDEX[f"{s}_Wrist"])
            pts_target.append(np.tile(rest_w[s][0], (T, 1)))
            pts_w.append(np.full(T, 0.3))
            rot_body.append(names.BODY_INDEX[f"{s}_Wrist"])
            rot_target.append(np.tile(rest_w[s][1], (T, 1)))
            rot_w.append(np.full(T, 0.1))
    # feet planted at the standing pose
    rest = skel.rest_positions + [0.0, 0.0, STAND_HEIGHT]
    for b in names.FOOT_BODIES:
        pts_body.append(names.BODY_INDEX[b])
        pts_target.append(np.tile(rest[names.BODY_INDEX[b]], (T, 1)))
        pts_w.append(np.full(T, FOOT_W))
    # the planned crouch: pelvis path and trunk lean that bring the shoulders within reach of the wrists
    active = _smooth(np.arange(T) / max(n_touch - 8, 1))
    crouch = crouch_plan(skel, {s: pts_target[i] for i, s in enumerate(frames)}, active)
    pts_body.append(0)
    pts_target.append(crouch.pelvis_pos)
    pts_w.append(np.full(T, PELVIS_W))
    for b, q, w in (("L_Ankle", None, FOOT_W), ("R_Ankle", None, FOOT_W),
                    ("Pelvis", crouch.pelvis_quat, PELVIS_ROT_W), ("Chest", crouch.chest_quat, CHEST_ROT_W)):
        rot_body.append(names.BODY_INDEX[b])
        rot_target.append(np.tile([1.0, 0, 0, 0], (T, 1)) if q is None else q)
        rot_w.append(np.full(T, w))
    rp, rq, dof, ep, eq = solve_pose_sequence(
        jp.asarray(skel.offsets, jp.float32), np.array(pts_body), jp.zeros((len(pts_body), 3)),
        jp.asarray(np.stack(pts_target, 1), jp.float32), jp.asarray(np.stack(pts_w, 1), jp.float32),
        np.array(rot_body), jp.asarray(np.stack(rot_target, 1), jp.float32),
        jp.asarray(np.stack(rot_w, 1), jp.float32), jp.asarray(finger_track[:, :], jp.float32),
        jp.asarray(_nominal_pose(), jp.float32), jp.asarray(_nominal_weights(), jp.float32),
        jp.array([0.0, 0.0, STAND_HEIGHT]), jp.array([1.0, 0.0, 0.0, 0.0]), iters=IK_ITERS, damping=IK_DAMPING)
    rp, rq = np.asarray(rp, np.float64), np.asarray(rq, np.float64)
    dof = np.angle(np.exp(1j * np.asarray(dof, np.float64)))  # hinge angles into (-pi, pi]
    # object pose (canonical frame) read back from the solved wrists once held
    P, Q = forward_kinematics(jp.asarray(skel.offsets, jp.float32), jp.asarray(rp, jp.float32),
                                       jp.asarray(rq, jp.float32), jp.asarray(dof, jp.float32))
    P, Q = np.asarray(P, np.float64), np.asarray(Q, np.float64)
    obj_R = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
    obj_t = obj_plan.copy()
    held = np.arange(T) >= n_reach
    for i in np.nonzero(held)[0]:
        Rs, ts = [], []
        for s, (R, t) in grasp.items():
            wid = names.BODY_INDEX[f"{s}_Wrist"]
            Rw = _quat_to_mat(Q[i, wid])
            Ro = Rw @ R.T
            Rs.append(Ro)
            ts.append(P[i, wid] - Ro @ t)
        U, _, Vt = np.linalg.svd(np.sum(Rs, 0))
        obj_R[i] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
        obj_t[i] = np.mean(ts, 0)
    # never below the floor
    low = np.einsum("tij,pj->tpi", obj_R, np.asarray(geom.mesh.vertices))[..., 2].min(-1) + obj_t[:, 2]
    obj_t[:, 2] += np.maximum(0.0, -low)
    # mesh-frame pose: world = obj_R (R0 (p - c0)) + obj_t
    mesh_R = obj_R @ geom.R0
    object_pos = obj_t - np.einsum("tij,j->ti", mesh_R, geom.c0)
    object_quat = _mat_to_quat(mesh_R)
    # contact flags: the wrist and every hand body within 2.5 cm of the surface once grasped
    contact = np.zeros((T, 52), bool)
    touching = np.arange(T) >= n_first
    for s in frames:
        ids = [names.BODY_INDEX[b] for b in names.HAND_BODIES[s]]
        local = np.einsum("ji,nj->ni", obj_R[-1], P[-1, ids] - obj_t[-1])
        near = geom.sdf(local) < 0.025
        near[0] = True
        for b, on in zip(ids, near, strict=True):
            contact[touching, b] = on
    return from_arrays(f"procedural_{category}", fps, rp, rq, dof, text=cat.text, object_name=cat.object_name,
                       object_pos=object_pos, object_quat=object_quat, body_contact=contact,
                       object_contact=contact.any(1))


def _hand_rest_world(skel: Skeleton) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Wrist position and quaternion of the standing body with hanging arms (the nominal pose)."""
    dof = np.zeros(153)
    dof[list(names.BODY_DOF)] = _nominal_pose()
    dof[list(names.FINGER_DOF)] = retarget.relaxed_hand_dof()
    P, Q = forward_kinematics(jp.asarray(skel.offsets, jp.float32), jp.array([0.0, 0.0, STAND_HEIGHT]),
                              jp.array([1.0, 0.0, 0.0, 0.0]), jp.asarray(dof, jp.float32))
    return {s: (np.asarray(P[names.BODY_INDEX[f"{s}_Wrist"]], np.float64),
                np.asarray(Q[names.BODY_INDEX[f"{s}_Wrist"]], np.float64)) for s in "LR"}
