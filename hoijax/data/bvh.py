"""A generic BVH reader: hierarchy, any channel order, per-joint position channels, world joint positions.

`read_bvh(path)` parses the file; `joint_positions(bvh)` composes OFFSETs and channels through the
hierarchy as BVH defines (a joint with position channels uses them in place of its OFFSET) and
returns world positions (T, J, 3) in the file's units and axes. Conversion to hoijax (metres, Z-up)
and the mapping onto our bodies live in `hoijax.data.mocap`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np


@dataclasses.dataclass(frozen=True)
class BVH:
    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray  # (J, 3)
    channels: tuple[tuple[str, ...], ...]  # per joint, e.g. ("Xposition", ..., "Zrotation", ...)
    motion: np.ndarray  # (T, C)
    frame_time: float
    end_sites: dict[int, np.ndarray]  # joint index -> End Site offset

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def num_frames(self) -> int:
        return int(self.motion.shape[0])


def read_bvh(path: str | Path) -> BVH:
    path = Path(path)
    tokens = path.read_text(errors="replace").split()
    names, parents, offsets, channels, end_sites = [], [], [], [], {}
    stack: list[int] = []
    i = 0
    pending_end = False
    while i < len(tokens):
        tok = tokens[i]
        if tok in ("ROOT", "JOINT"):
            names.append(tokens[i + 1])
            parents.append(stack[-1] if stack else -1)
            offsets.append(np.zeros(3))
            channels.append(())
            i += 2
        elif tok == "End":
            pending_end = True
            i += 2
        elif tok == "{":
            stack.append(-2 if pending_end else len(names) - 1)
            i += 1
        elif tok == "}":
            stack.pop()
            pending_end = False
            i += 1
        elif tok == "OFFSET":
            v = np.array([float(x) for x in tokens[i + 1:i + 4]])
            if pending_end:
                end_sites[[s for s in stack if s >= 0][-1]] = v
            else:
                offsets[-1] = v
            i += 4
        elif tok == "CHANNELS":
            n = int(tokens[i + 1])
            channels[-1] = tuple(tokens[i + 2:i + 2 + n])
            i += 2 + n
        elif tok == "MOTION":
            break
        else:
            i += 1
    if not names:
        raise ValueError(f"{path}: no HIERARCHY joints found")
    try:
        nframes = int(tokens[tokens.index("Frames:", i) + 1])
        ft_at = tokens.index("Time:", i)
        frame_time = float(tokens[ft_at + 1])
    except ValueError as e:
        raise ValueError(f"{path}: MOTION section lacks 'Frames:' or 'Frame Time:'") from e
    ncols = sum(len(c) for c in channels)
    data = np.array(tokens[ft_at + 2:ft_at + 2 + nframes * ncols], np.float64)
    if data.size != nframes * ncols:
        raise ValueError(f"{path}: expected {nframes} x {ncols} motion values, found {data.size}")
    return BVH(tuple(names), tuple(parents), np.array(offsets), tuple(channels),
               data.reshape(nframes, ncols), frame_time, end_sites)


def _axis_rot(axis: str, deg: np.ndarray) -> np.ndarray:
    t = np.deg2rad(deg)
    c, s = np.cos(t), np.sin(t)
    R = np.zeros(t.shape + (3, 3))
    a = "XYZ".index(axis)
    b, d = (a + 1) % 3, (a + 2) % 3  # cyclic order keeps the right-hand rule for Y as well
    R[..., a, a] = 1.0
    R[..., b, b], R[..., d, d] = c, c
    R[..., b, d], R[..., d, b] = -s, s
    return R


def local_transforms(bvh: BVH) -> tuple[np.ndarray, np.ndarray]:
    """Per joint local rotation (T, J, 3, 3) (channels in file order, intrinsic) and translation (T, J, 3)."""
    T, J = bvh.num_frames, len(bvh.names)
    R = np.broadcast_to(np.eye(3), (T, J, 3, 3)).copy()
    t = np.broadcast_to(bvh.offsets, (T, J, 3)).copy()
    col = 0
    for j, chans in enumerate(bvh.channels):
        pos = np.zeros((T, 3))
        has_pos = False
        for ch in chans:
            v = bvh.motion[:, col]
            col += 1
            if ch.endswith("position"):
                pos[:, "XYZ".index(ch[0].upper())] = v
                has_pos = True
            elif ch.endswith("rotation"):
                R[:, j] = R[:, j] @ _axis_rot(ch[0].upper(), v)
            else:
                raise ValueError(f"unknown BVH channel {ch!r} on joint {bvh.names[j]}")
        if has_pos:
            t[:, j] = pos  # position channels replace the OFFSET (BVH convention)
    return R, t


def joint_positions(bvh: BVH) -> tuple[np.ndarray, np.ndarray]:
    """World joint positions (T, J, 3) and rotations (T, J, 3, 3), in the file's units and axes."""
    R, t = local_transforms(bvh)
    T, J = R.shape[:2]
    GR = np.zeros_like(R)
    GP = np.zeros((T, J, 3))
    for j, p in enumerate(bvh.parents):
        if p < 0:
            GR[:, j], GP[:, j] = R[:, j], t[:, j]
        else:
            GR[:, j] = GR[:, p] @ R[:, j]
            GP[:, j] = GP[:, p] + np.einsum("tij,tj->ti", GR[:, p], t[:, j])
    return GP, GR
