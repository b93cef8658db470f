"""OMOMO clips in InterMimic's 591-column format (30 fps, Z-up).

Columns: 0:3 root pos, 3:7 root quat (x, y, z, w), 9:162 153 hinge angles, 162:318 body positions,
318:321 object pos, 321:325 object quat (x, y, z, w), 330 object-contact flag, 331:383 per-body
contact flags, 383:591 body quats. Quaternions are converted to w-first here, at the file boundary.
`OMOMO_retarget_all` has a placeholder row 0 in every clip (object quaternion all zero): dropped.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hoijax.assets.reference import data_root

FPS = 30.0
RETARGET_BUNDLE = Path("omomo") / "OMOMO_retarget_all.npz"


def _wxyz(q: np.ndarray) -> np.ndarray:
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def parse_rows(name: str, rows: np.ndarray, drop_first: bool = True) -> dict[str, np.ndarray]:
    """One clip's (T, 591) rows -> named arrays; checks every row kept (finite, unit quaternions)."""
    if rows.ndim != 2 or rows.shape[1] != 591:
        raise ValueError(f"clip {name}: expected (T, 591) rows, got {rows.shape}")
    if drop_first:
        rows = rows[1:]
    rows = rows.astype(np.float64)
    bad = np.nonzero(~np.isfinite(rows).all(1))[0]
    if bad.size:
        raise ValueError(f"clip {name}: non-finite values in row {int(bad[0]) + drop_first}")
    for label, sl in (("root", slice(3, 7)), ("object", slice(321, 325))):
        n = np.linalg.norm(rows[:, sl], axis=1)
        off = np.nonzero(np.abs(n - 1.0) > 1e-3)[0]
        if off.size:
            raise ValueError(f"clip {name}: {label} quaternion not unit (|q|={n[off[0]]:.4f}) in row "
                             f"{int(off[0]) + drop_first}")
    return {
        "root_pos": rows[:, 0:3], "root_quat": _wxyz(rows[:, 3:7]), "dof": rows[:, 9:162],
        "body_pos_stored": rows[:, 162:318].reshape(-1, 52, 3),
        "object_pos": rows[:, 318:321], "object_quat": _wxyz(rows[:, 321:325]),
        "object_contact": rows[:, 330] > 0.5, "body_contact": rows[:, 331:383] > 0.5,
    }


def bundle_path(root: Path | None = None) -> Path:
    path = (root or data_root()) / RETARGET_BUNDLE
    if not path.exists():
        raise FileNotFoundError(f"OMOMO bundle not found at {path}: put OMOMO_retarget_all.npz under "
                                "$HOIJAX_DATA/omomo/")
    return path


def load_bundle(path: Path | None = None, names: list[str] | None = None,
                drop_first: bool = True) -> dict[str, dict[str, np.ndarray]]:
    """Clips of an OMOMO .npz bundle by name (all, or those in `names`)."""
    path = path or bundle_path()
    with np.load(path) as d:
        keys = sorted(d.files) if names is None else list(names)
        missing = [k for k in keys if k not in d.files]
        if missing:
            raise KeyError(f"{path} has no clip(s) {missing}")
        return {k: parse_rows(k, d[k], drop_first) for k in keys}


TEXTS_JSON = Path("omomo") / "omomo_text_annotations.json"


def load_texts(root: Path | None = None) -> dict[str, str]:
    """{clip name: sentence} from omomo_text_annotations.json ({} when absent)."""
    import json

    path = (root or data_root()) / TEXTS_JSON
    return json.loads(path.read_text()) if path.exists() else {}


def load_clips(names: list[str] | None = None, root: Path | None = None):
    """OMOMO_retarget_all clips as MotionClips (object name from the clip name, text joined)."""
    from hoijax.data.clip import from_arrays

    parsed = load_bundle(bundle_path(root), names)
    texts = load_texts(root)
    return [from_arrays(k, FPS, p["root_pos"], p["root_quat"], p["dof"], text=texts.get(k, ""),
                        object_name=k.split("_")[1], object_pos=p["object_pos"], object_quat=p["object_quat"],
                        body_contact=p["body_contact"], object_contact=p["object_contact"])
            for k, p in parsed.items()]


def clip_names(root: Path | None = None) -> list[str]:
    with np.load(bundle_path(root)) as d:
        return sorted(d.files)
