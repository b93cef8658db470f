"""Hand-object contact distance: how far the flagged hand bodies are from the object's surface.

For each frame where any hand body (wrist or finger) carries a contact flag, the distance from the
nearest flagged hand body's position to the object's mesh surface (object posed per frame).
"""

from __future__ import annotations

import numpy as np
import trimesh

from hoijax.body import names

HAND_IDS = np.array([names.BODY_INDEX[b] for b in names.HAND_BODIES["L"] + names.HAND_BODIES["R"]])


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def hand_surface_distance(body_pos: np.ndarray, body_contact: np.ndarray, object_pos: np.ndarray,
                          object_quat: np.ndarray, mesh: trimesh.Trimesh) -> np.ndarray:
    """Per contact frame, distance (m) of the nearest flagged hand body to the mesh surface.

    body_pos (T, 52, 3); body_contact (T, 52) bool; object_pos (T, 3); object_quat (T, 4) w-first.
    """
    R = _quat_to_mat(np.asarray(object_quat, np.float64))
    frames, pts, owner = [], [], []
    for t in range(len(body_pos)):
        ids = HAND_IDS[body_contact[t, HAND_IDS]]
        if ids.size:
            local = (body_pos[t, ids] - object_pos[t]) @ R[t]  # world -> object frame
            pts.append(local)
            owner.append(np.full(len(ids), len(frames)))
            frames.append(t)
    if not frames:
        return np.zeros(0)
    _, dist, _ = trimesh.proximity.closest_point(mesh, np.concatenate(pts))
    out = np.full(len(frames), np.inf)
    np.minimum.at(out, np.concatenate(owner), dist)
    return out
