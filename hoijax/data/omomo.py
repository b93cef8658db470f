"""OMOMO clips in InterMimic's 591-column format (30 fps, Z-up).

Columns: 0:3 root pos, 3:7 root quat (x, y, z, w), 9:162 153 dof (rotation vectors, below), 162:318 body positions,
318:321 object pos, 321:325 object quat (x, y, z, w), 330 object-contact flag, 331:383 per-body
contact flags, 383:591 body quats. Quaternions are converted to w-first here, at the file boundary.

The 153 "hinge" columns are not hinge angles: each joint's three are the rotation vector (exponential map)
of its local rotation, the dof convention of IsaacGym humanoids (ASE's `_local_rotation_to_dof`, which
InterMimic inherits). hoijax's joints are three hinges applied in sequence (R = Rx Ry Rz), so the loader
turns each rotation vector into that hinge triple (`rotvec_to_xyz_hinges`). Read as hinge angles, they
put the wrists 7-9 cm and the fingers 5-15 cm from the file's own body positions (columns 162:318) and so
off the object they hold; converted, forward kinematics gives those positions back to float precision.
`OMOMO_retarget_all` has a placeholder row 0 in every clip (root and object quaternions all zero): dropped.
Its next rows are the retarget settling onto the floor: in all 51 clips the lowest body starts 4-14 cm up (median
8 cm) and lands 1-8 rows later (2-4 in 47 clips), the root 2-18 cm lower by then (median 8 cm), while the source
set `OMOMO_all` starts on the floor. No body standing on the floor can track that start, so the loader drops
those rows too (`landing_row`): a retargeted clip begins where its body has landed.
InterMimic also ships each clip as its own torch file (`sub2_largetable_000.pt`, the same (T, 591) tensor);
its loader drops row 0 of the retargeted set (`startk=1`) and keeps it for the source set.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hoijax.assets.reference import data_root

FPS = 30.0
RETARGET_BUNDLE = Path("omomo") / "OMOMO_retarget_all.npz"


def _wxyz(q: np.ndarray) -> np.ndarray:
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def rotvec_to_xyz_hinges(rotvec: np.ndarray) -> np.ndarray:
    """(T, 153) per-joint rotation vectors -> the (T, 153) hinge angles of the same local rotations
    (R = Rx Ry Rz per joint), each frame on the branch that continues the frame before."""
    from hoijax.body import rotations as rot

    T = rotvec.shape[0]
    rv = np.asarray(rotvec, np.float64).reshape(T, -1, 3)
    hinges = rot.mat_to_xyz_hinges(rot.quat_to_mat(rot.axis_angle_to_quat(rv)))
    return rot.continuous_xyz_hinges(hinges, start=np.zeros_like(hinges[0])).reshape(T, -1)


LANDING_TOL = 0.02  # m above the clip's floor level (the median of its lowest body) that counts as landed
LANDING_SEARCH = 15  # rows (0.5 s) searched for the landing; a clip not landed by then is kept whole


def landing_row(body_pos: np.ndarray, tol: float = LANDING_TOL, search: int = LANDING_SEARCH) -> int:
    """The first row whose lowest body is within `tol` of the clip's floor level (the median over rows of the
    lowest body's height): the rows before are the retargeted set's fall onto the floor. 0 when the clip
    starts landed or does not land within `search` rows."""
    lowest = np.asarray(body_pos)[..., 2].min(-1)
    hits = np.nonzero(lowest[:search] <= np.median(lowest) + tol)[0]
    return int(hits[0]) if hits.size else 0


def parse_rows(name: str, rows: np.ndarray, drop_first: bool = True,
               land: bool | None = None) -> dict[str, np.ndarray]:
    """One clip's (T, 591) rows -> named arrays; checks every row kept (finite, unit quaternions).
    `dof` are hoijax hinge angles; `dof_rotvec` the file's per-joint rotation vectors. `land` (default: as
    `drop_first`, i.e. for the retargeted set) also drops the rows before `landing_row`."""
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
    if drop_first if land is None else land:
        rows = rows[landing_row(rows[:, 162:318].reshape(len(rows), 52, 3)):]
    return {
        "root_pos": rows[:, 0:3], "root_quat": _wxyz(rows[:, 3:7]), "dof": rotvec_to_xyz_hinges(rows[:, 9:162]),
        "dof_rotvec": rows[:, 9:162],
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


def load_bundle(path: Path | None = None, names: list[str] | None = None, drop_first: bool = True,
                land: bool | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Clips of an OMOMO .npz bundle by name (all, or those in `names`); `drop_first`, `land`: see `parse_rows`."""
    path = path or bundle_path()
    with np.load(path) as d:
        keys = sorted(d.files) if names is None else list(names)
        missing = [k for k in keys if k not in d.files]
        if missing:
            raise KeyError(f"{path} has no clip(s) {missing}")
        return {k: parse_rows(k, d[k], drop_first, land) for k in keys}


TEXTS_JSON = Path("omomo") / "omomo_text_annotations.json"


def load_texts(root: Path | None = None) -> dict[str, str]:
    """{clip name: sentence} from omomo_text_annotations.json ({} when absent)."""
    import json

    path = (root or data_root()) / TEXTS_JSON
    return json.loads(path.read_text()) if path.exists() else {}


def _to_clip(name: str, p: dict[str, np.ndarray], texts: dict[str, str]):
    """Parsed arrays -> MotionClip (object name from `sub<k>_<object>_<take>`, text joined by clip name)."""
    from hoijax.data.clip import from_arrays

    return from_arrays(name, FPS, p["root_pos"], p["root_quat"], p["dof"], text=texts.get(name, ""),
                       object_name=name.split("_")[1], object_pos=p["object_pos"], object_quat=p["object_quat"],
                       body_contact=p["body_contact"], object_contact=p["object_contact"])


def load_clips(names: list[str] | None = None, root: Path | None = None):
    """OMOMO_retarget_all clips as MotionClips (object name from the clip name, text joined)."""
    parsed = load_bundle(bundle_path(root), names)
    texts = load_texts(root)
    return [_to_clip(k, p, texts) for k, p in parsed.items()]


def clip_names(root: Path | None = None) -> list[str]:
    with np.load(bundle_path(root)) as d:
        return sorted(d.files)


# ---------------------------------------------------------------------------------------------
# Per-clip torch files (InterMimic's `<subject>_<object>_<take>.pt`: a (T, 591) tensor)


def is_placeholder_row(row: np.ndarray) -> bool:
    """True for the retargeted set's row 0: root and object quaternions all zero."""
    return bool(np.all(row[3:7] == 0) and np.all(row[321:325] == 0))


def read_pt_rows(path: Path) -> np.ndarray:
    """(T, 591) float rows of one .pt file: a tensor, or a dict holding exactly one (T, 591) tensor."""
    try:
        import torch
    except ImportError as e:
        raise ImportError(f"reading {path} needs torch: pip install torch (or use the .npz bundle)") from e
    obj = torch.load(Path(path), map_location="cpu", weights_only=True)
    if isinstance(obj, dict):
        hits = [k for k, v in obj.items() if torch.is_tensor(v) and v.ndim == 2 and v.shape[-1] == 591]
        if len(hits) != 1:
            raise ValueError(f"{path}: expected one (T, 591) tensor in the dict, found {len(hits)} "
                             f"(keys {sorted(map(str, obj))})")
        obj = obj[hits[0]]
    if not torch.is_tensor(obj):
        raise ValueError(f"{path}: expected a (T, 591) tensor, got {type(obj).__name__}")
    return obj.detach().cpu().numpy()


def load_pt_clip(path: Path, drop_first: bool | None = None, texts: dict[str, str] | None = None,
                 land: bool | None = None):
    """One InterMimic per-clip .pt as a MotionClip (same checks as the bundles).

    drop_first: None drops row 0 only where it is the retargeted set's placeholder; True/False force it.
    land: as `parse_rows` (default: with drop_first, the rows before the body lands go too).
    texts: {clip name: sentence}; defaults to load_texts() (the clip name is the file stem).
    """
    path = Path(path)
    rows = read_pt_rows(path)
    if drop_first is None:
        drop_first = rows.ndim == 2 and rows.shape[1] == 591 and len(rows) > 0 and is_placeholder_row(rows[0])
    p = parse_rows(path.stem, rows, drop_first, land)
    return _to_clip(path.stem, p, load_texts() if texts is None else texts)


def load_pt_dir(directory: Path, drop_first: bool | None = None, subjects: tuple[str, ...] | None = None,
                texts: dict[str, str] | None = None):
    """All `*.pt` clips of a directory (sorted by name; `subjects` keeps e.g. ("sub2",) only)."""
    directory = Path(directory)
    files = sorted(f for f in directory.glob("*.pt") if subjects is None or f.stem.split("_")[0] in subjects)
    if not files:
        which = f" for subjects {list(subjects)}" if subjects else ""
        raise FileNotFoundError(f"no OMOMO .pt clips in {directory}{which}")
    texts = load_texts() if texts is None else texts
    return [load_pt_clip(f, drop_first, texts) for f in files]
