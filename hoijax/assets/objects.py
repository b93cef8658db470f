"""Interaction objects: real OMOMO meshes when present, procedural trimesh shapes otherwise.

Real meshes are split into convex hulls by CoACD (hull count and vertices per hull capped so MJX's
convex collision stays affordable) and the decomposition is cached on disk, keyed by a hash of the
mesh and the parameters. Procedural shapes are built from convex parts directly. Every object keeps
surface sample points (object frame) for rewards and metrics.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import trimesh

from hoijax.assets.reference import data_root
from hoijax.atomic import savez

OBJECT_NAMES = ("smallbox", "clothesstand", "largetable", "largebox")
DENSITY = 200.0  # kg/m^3, paper supp. simulation table
FRICTION = 1.0  # paper supp. simulation table (ground friction)
CACHE_DIR = Path(__file__).resolve().parents[2] / "data" / "cache" / "coacd"


@dataclasses.dataclass(frozen=True)
class HullCaps:
    max_hulls: int = 8
    max_vertices: int = 32


@dataclasses.dataclass(frozen=True)
class ObjectAsset:
    name: str
    hulls: tuple[np.ndarray, ...]  # vertices (V_i, 3) per convex hull, object frame, m
    surface_points: np.ndarray  # (P, 3) object frame
    source: str  # where the geometry came from
    render_mesh: trimesh.Trimesh | None = None

    @property
    def extents(self) -> np.ndarray:
        v = np.concatenate(self.hulls)
        return v.max(0) - v.min(0)


def farthest_points(points: np.ndarray, n: int) -> np.ndarray:
    """A deterministic farthest-point subset of n points, in their original order (all when fewer)."""
    v = np.asarray(points, np.float64)
    if len(v) <= n:
        return v
    keep = [int(np.argmax(np.linalg.norm(v - v.mean(0), axis=1)))]
    d = np.linalg.norm(v - v[keep[0]], axis=1)
    while len(keep) < n:
        keep.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(v - v[keep[-1]], axis=1))
    return v[np.sort(keep)]


def _hull(mesh: trimesh.Trimesh, max_vertices: int) -> np.ndarray:
    """Convex hull vertices, simplified to at most max_vertices by farthest-point selection."""
    return farthest_points(mesh.convex_hull.vertices, max_vertices)


def _cylinder(radius, height, center, sections=12) -> trimesh.Trimesh:
    c = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    c.apply_translation(center)
    return c


def _box(extents, center) -> trimesh.Trimesh:
    b = trimesh.creation.box(extents=extents)
    b.apply_translation(center)
    return b


def box_axes(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The minimum-volume oriented box over points: (R, centre, extents), R's rows its axes (object frame),
    sorted by extent, longest last, and right-handed."""
    T, ext = trimesh.bounds.oriented_bounds(np.asarray(points, np.float64))
    R, centre = T[:3, :3], -T[:3, :3].T @ T[:3, 3]  # T maps object-frame points into the box's frame
    order = np.argsort(ext)
    R, ext = R[order], np.asarray(ext)[order]
    if np.linalg.det(R) < 0:
        R[0] = -R[0]
    return R, centre, ext


def oriented_box(points: np.ndarray) -> trimesh.Trimesh:
    """The minimum-volume oriented box over points, as a mesh in their frame."""
    R, centre, ext = box_axes(points)
    b = trimesh.creation.box(extents=ext)
    b.apply_transform(np.block([[R.T, centre[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
    return b


def procedural_parts(name: str) -> list[trimesh.Trimesh]:
    """Convex parts of a procedural object at the real object's dimensions (Z-up object frame)."""
    if name == "smallbox":
        return [_box((0.237, 0.352, 0.146), (0, 0, 0))]  # the oriented box over its sample points
    if name == "largebox":
        return [_box((0.47, 0.46, 0.41), (0, 0, 0))]
    if name == "largetable":  # 0.56 x 0.56 top, 0.46 m tall, origin at the centre of its bounds
        h, top, leg = 0.46, 0.03, 0.04
        parts = [_box((0.56, 0.56, top), (0, 0, h / 2 - top / 2))]
        for sx in (-1, 1):
            for sy in (-1, 1):
                parts.append(_box((leg, leg, h - top), (sx * 0.24, sy * 0.24, -top / 2)))
        return parts
    if name == "clothesstand":  # weighted base, 1.5 m pole, a crossbar with hooks
        h = 1.5
        return [_cylinder(0.25, 0.04, (0, 0, -h / 2 + 0.02), sections=16),
                _cylinder(0.015, h - 0.04, (0, 0, 0.02)),
                _box((0.04, 0.45, 0.03), (0, 0, h / 2 - 0.08))]
    raise ValueError(f"unknown object {name!r}; expected one of {OBJECT_NAMES}")


def _coacd(mesh: trimesh.Trimesh, caps: HullCaps) -> list[np.ndarray]:
    """CoACD decomposition, cached on disk by mesh hash and caps."""
    key = hashlib.sha256()
    key.update(np.ascontiguousarray(mesh.vertices, np.float64).tobytes())
    key.update(np.ascontiguousarray(mesh.faces, np.int64).tobytes())
    key.update(f"{caps.max_hulls}-{caps.max_vertices}-coacd1.0.14".encode())
    path = CACHE_DIR / f"{key.hexdigest()[:24]}.npz"
    if path.exists():
        d = np.load(path)
        return [d[k] for k in sorted(d.files, key=lambda s: int(s[1:]))]
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), threshold=0.05,
                            max_convex_hull=caps.max_hulls, decimate=True,
                            max_ch_vertex=caps.max_vertices, seed=0)
    hulls = [_hull(trimesh.Trimesh(v, f), caps.max_vertices) for v, f in parts]
    savez(path, **{f"h{i}": h for i, h in enumerate(hulls)})  # a unique temp file: parallel writers are safe
    return hulls


def load_object(name: str, root: Path | None = None, caps: HullCaps = HullCaps(),
                procedural: bool = False) -> ObjectAsset:
    """The object `name`: its real mesh under root/objects when present, else procedural."""
    if name not in OBJECT_NAMES:
        raise ValueError(f"unknown object {name!r}; expected one of {OBJECT_NAMES}")
    folder = (root or data_root()) / "objects" / name
    mesh_path, pts_path = folder / f"{name}.obj", folder / "sample_points.npy"
    if not procedural and mesh_path.exists():
        mesh = trimesh.load(mesh_path, force="mesh", process=False)
        hulls = _coacd(mesh, caps)
        pts = np.load(pts_path) if pts_path.exists() else _sample(mesh)
        return ObjectAsset(name, tuple(hulls), np.asarray(pts, np.float64), f"mesh:{mesh_path}", mesh)
    if not procedural and pts_path.exists():
        # smallbox ships sample points but no mesh: the oriented box over them. Its faces lie oblique to the
        # points' frame: the axis-aligned box over them (0.38 x 0.42 x 0.23 m, 3x the volume of 0.15 x 0.24 x
        # 0.35) put the clips' fingers up to 10 cm inside it and its floor face 3 cm under the floor
        pts = np.load(pts_path).astype(np.float64)
        box = oriented_box(pts)
        return ObjectAsset(name, (np.asarray(box.vertices),), pts, f"oriented box over {pts_path}", box)
    parts = procedural_parts(name)
    hulls = tuple(_hull(p, caps.max_vertices) for p in parts)
    mesh = trimesh.util.concatenate(parts)
    return ObjectAsset(name, hulls, _sample(mesh), "procedural", mesh)


def _sample(mesh: trimesh.Trimesh, n: int = 512) -> np.ndarray:
    pts, _ = trimesh.sample.sample_surface_even(mesh, n, seed=0)
    return np.asarray(pts, np.float64)
