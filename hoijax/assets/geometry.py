"""Collision primitives fitted to mannequin-x's convex body parts (one primitive per body).

Shapes follow the reference humanoid's choice per body (boxes for feet and palms, a sphere for the
head, capsules elsewhere); sizes come from the mannequin's hulls for the fitted betas:
capsules by PCA of the hull vertices (finger segments: along their bones, `fit_bone_capsule`), boxes as
the axis-aligned extent (body frames are world-aligned at rest, so a foot box's bottom face is the sole;
a toe box starts at its joint). `mirror_average` makes each left/right pair mirror images.
"""

from __future__ import annotations

import numpy as np

from hoijax.body import names
from hoijax.body.skeleton import MANNEQUIN_NAMES, smplx_to_zup

BOX_BODIES = ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe", "L_Wrist", "R_Wrist")
SPHERE_BODIES = ("Head",)


def mannequin_parts(betas: np.ndarray) -> dict[str, np.ndarray]:
    """Rest-pose hull vertices per hoijax body, Z-up, relative to that body's mannequin joint."""
    from mannequin import Mannequin

    m = Mannequin("convex", lod=1, shape=np.asarray(betas, np.float32), flat_hand_mean=True)
    pose = m.rest_pose()
    verts = smplx_to_zup(np.asarray(m.vertices(pose), np.float64))
    joints = smplx_to_zup(np.asarray(m.joint_transforms(pose))[:, :3, 3].astype(np.float64))
    from mannequin import _io

    w = _io.load(lod=1, kind="convex")
    mnames = list(m.joint_names)
    parts: dict[str, list[np.ndarray]] = {}
    for link, joint in enumerate(w.link_joint_indices):
        s, c = w.link_vertex_starts[link], w.link_vertex_counts[link]
        parts.setdefault(mnames[joint], []).append(verts[s:s + c] - joints[joint])
    out = {}
    for body in names.BODY_NAMES:
        key = MANNEQUIN_NAMES.get(body, body)
        if key not in parts:
            raise ValueError(f"mannequin-x has no convex part for body {body!r}")
        out[body] = np.concatenate(parts[key])
    return out


def fit_capsule(v: np.ndarray, q: float = 50.0) -> tuple[np.ndarray, np.ndarray, float]:
    """Capsule (from, to, radius) covering points v (N, 3): PCA axis, radius = q-th pct distance."""
    c = v.mean(0)
    _, _, vt = np.linalg.svd(v - c, full_matrices=False)
    axis = vt[0]
    t = (v - c) @ axis
    perp = np.linalg.norm((v - c) - t[:, None] * axis, axis=-1)
    r = float(np.percentile(perp, q))
    lo, hi = np.percentile(t, 1) + r, np.percentile(t, 99) - r
    if hi < lo:  # roundish part: degenerate segment at the middle
        lo = hi = 0.5 * (lo + hi)
    return c + lo * axis, c + hi * axis, r


def fit_box(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box (center, half sizes) of points v."""
    lo, hi = np.percentile(v, 0.5, axis=0), np.percentile(v, 99.5, axis=0)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def fit_sphere(v: np.ndarray, q: float = 90.0) -> tuple[np.ndarray, float]:
    c = v.mean(0)
    return c, float(np.percentile(np.linalg.norm(v - c, axis=-1), q))


def fit_bone_capsule(v: np.ndarray, bone: np.ndarray, child: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """Capsule (from, to, radius) of a finger segment on its bone. The radius is the segment's own (PCA of
    its points v); the segment runs along `bone` from the body's joint: over the middle of the bone to
    the child joint, its ends 0.6 r short of the joints (`child`), or for a tip, along the previous bone's
    direction from 0.6 r past the joint over the tip part's own length."""
    a, b, r = fit_capsule(v)
    u = np.asarray(bone, np.float64)
    length = float(np.linalg.norm(u))
    u = u / length
    if child:
        h = max(0.5 * length - 0.6 * r, 0.0)
        return (0.5 * length - h) * u, (0.5 * length + h) * u, r
    return 0.6 * r * u, (0.6 * r + float(np.linalg.norm(b - a))) * u, r


def fit_primitives(betas: np.ndarray, shift: np.ndarray | None = None,
                   box_z: dict[str, tuple[float, float]] | None = None,
                   offsets: np.ndarray | None = None) -> list[dict]:
    """One primitive per body, in the body frame.

    shift: (52, 3) moves each part (mannequin joint -> our joint: mannequin joint minus ours). box_z:
    body -> (z_min, z_max) to impose on a box (the sole and palm planes the reference's motion data were
    recorded with). offsets: (52, 3) the skeleton's bones; given, a finger segment's capsule lies on its bone
    (`fit_bone_capsule`). mannequin-x's hand is flat where the skeleton's rest fingers curl (its bones, the
    reference's, bend the middle and distal segments down by up to 70 deg), so capsules fitted to the parts lay
    up to 85 deg across their bones and 10-25 mm off them.
    """
    children = {i: [j for j, p in enumerate(names.PARENTS) if p == i] for i in range(len(names.BODY_NAMES))}
    parts = mannequin_parts(betas)
    out = []
    for i, body in enumerate(names.BODY_NAMES):
        v = parts[body] + (0.0 if shift is None else shift[i])
        if body in BOX_BODIES:
            c, h = fit_box(v)
            if box_z and body in box_z:
                lo, hi = box_z[body]
                c[2], h[2] = 0.5 * (lo + hi), 0.5 * (hi - lo)
            if body.endswith("_Toe"):  # the toes start at their joint: mannequin-x's toe part reaches 47 mm
                lo, hi = max(c[0] - h[0], 0.0), c[0] + h[0]  # behind it, under the foot's box
                c[0], h[0] = 0.5 * (lo + hi), 0.5 * (hi - lo)
            out.append({"type": "box", "pos": c.round(5).tolist(), "size": h.round(5).tolist()})
        elif body in SPHERE_BODIES:
            c, r = fit_sphere(v)
            out.append({"type": "sphere", "pos": c.round(5).tolist(), "size": [round(r, 5)]})
        elif offsets is not None and body in names.FINGER_BODIES:
            kid = children[i]
            a, b, r = fit_bone_capsule(v, offsets[kid[0]] if kid else offsets[i], bool(kid))
            out.append({"type": "capsule", "fromto": np.concatenate([a, b]).round(5).tolist(),
                        "size": [round(r, 5)]})
        else:
            a, b, r = fit_capsule(v)
            out.append({"type": "capsule", "fromto": np.concatenate([a, b]).round(5).tolist(),
                        "size": [round(r, 5)]})
    return out


def mirror_average(prims: list[dict]) -> list[dict]:
    """Each left/right pair of primitives replaced by the mean of the left one and the right one mirrored
    across y (body frames are world-aligned at rest, y to the left): the pair becomes mirror images."""
    m = np.array([1.0, -1.0, 1.0])
    out = [dict(g) for g in prims]
    for i, body in enumerate(names.BODY_NAMES):
        if not body.startswith("L_"):
            continue
        j = names.BODY_INDEX["R_" + body[2:]]
        a, b = prims[i], prims[j]
        size = np.round(0.5 * (np.asarray(a["size"]) + np.asarray(b["size"])), 5).tolist()
        if a["type"] == "capsule":
            pa, pb = np.reshape(a["fromto"], (2, 3)), np.reshape(b["fromto"], (2, 3)) * m
            if np.abs(pa - pb[::-1]).max() < np.abs(pa - pb).max():
                pb = pb[::-1]
            avg = 0.5 * (pa + pb)
            out[i] = {"type": "capsule", "fromto": avg.ravel().round(5).tolist(), "size": size}
            out[j] = {"type": "capsule", "fromto": (avg * m).ravel().round(5).tolist(), "size": size}
        else:
            avg = 0.5 * (np.asarray(a["pos"]) + np.asarray(b["pos"]) * m)
            out[i] = {"type": a["type"], "pos": avg.round(5).tolist(), "size": size}
            out[j] = {"type": a["type"], "pos": (avg * m).round(5).tolist(), "size": size}
    return out


def primitive_volume(g: dict) -> float:
    """Volume (m^3) of a primitive record."""
    if g["type"] == "box":
        return float(8.0 * np.prod(g["size"]))
    if g["type"] == "sphere":
        return float(4.0 / 3.0 * np.pi * g["size"][0] ** 3)
    r = g["size"][0]
    a, b = np.array(g["fromto"][:3]), np.array(g["fromto"][3:])
    return float(np.pi * r * r * np.linalg.norm(b - a) + 4.0 / 3.0 * np.pi * r ** 3)
