"""Resumable checkpoints of any pytree, as msgpack shards of at most `shard_bytes` each.

A GPU call returns at most 8 files of 16 MiB, so a training state is written as shards
(`<name>.g<generation>-<k>.msgpack`, leaves keyed by their tree path) plus `<name>.index.json`, which is
written last and names the shards: a checkpoint exists once its index does. Every file is written
atomically, and a save never overwrites a shard that an index names: it writes the next generation's
shards, then the index, then removes the previous generation's. So a save killed half-way leaves the
previous checkpoint whole, and a copy of the index plus the shards it names is always one checkpoint.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jp
import numpy as np
from flax import serialization

from hoijax.atomic import write_bytes

SHARD_BYTES = 15 * 2**20


def _leaves(tree) -> dict[str, np.ndarray]:
    out = {}
    for path, leaf in jax.tree_util.tree_leaves_with_path(tree):
        if isinstance(leaf, jax.Array) and not leaf.is_fully_addressable:  # replicated over processes
            leaf = leaf.addressable_data(0)
        a = np.asarray(jax.random.key_data(leaf)) if jp.issubdtype(jp.asarray(leaf).dtype, jax.dtypes.prng_key) \
            else np.asarray(leaf)
        out[jax.tree_util.keystr(path)] = a
    return out


def save(run_dir: str | Path, name: str, tree, meta: dict | None = None,
         shard_bytes: int = SHARD_BYTES) -> list[Path]:
    """Write `tree` as shards + index under run_dir; returns the files written."""
    run_dir = Path(run_dir)
    shards: list[dict] = [{}]
    size = 0
    for k, a in _leaves(tree).items():
        if size + a.nbytes > shard_bytes and shards[-1]:
            shards.append({})
            size = 0
        shards[-1][k] = a
        size += a.nbytes
    old = _read_index(run_dir, name)
    gen = int(old.get("generation", 0)) + 1 if old else 0
    files = []
    for i, sh in enumerate(shards):
        files.append(write_bytes(run_dir / f"{name}.g{gen}-{i}.msgpack", serialization.msgpack_serialize(sh)))
    index = {"shards": [f.name for f in files], "generation": gen, "meta": meta or {}}
    files.append(write_bytes(run_dir / f"{name}.index.json", json.dumps(index, indent=1).encode()))
    for f in set(old.get("shards", []) if old else []) - set(index["shards"]):
        (run_dir / f).unlink(missing_ok=True)
    return files


def _read_index(run_dir: Path, name: str) -> dict | None:
    path = Path(run_dir) / f"{name}.index.json"
    return json.loads(path.read_text()) if path.exists() else None


def meta_of(run_dir: str | Path, name: str) -> dict | None:
    """The `meta` a checkpoint was saved with (None when there is none)."""
    index = _read_index(Path(run_dir), name)
    return None if index is None else index["meta"]


def newest(run_dir: str | Path, names: tuple[str, ...], progress: str) -> str | None:
    """Of the checkpoints `names` (most complete first, e.g. ("ppo", "weights")) that exist in run_dir, the
    first, unless a later one is further on (a larger meta[progress]: say, weights brought back from
    another machine into a folder that still holds an older full state). None when none exists."""
    found = [(n, meta_of(run_dir, n)) for n in names]
    found = [(n, m.get(progress, -1)) for n, m in found if m is not None]
    if not found:
        return None
    best = max(p for _, p in found)
    return next(n for n, p in found if p == best)


def exists(run_dir: str | Path, name: str) -> bool:
    return (Path(run_dir) / f"{name}.index.json").exists()


def restore(run_dir: str | Path, name: str, template) -> tuple[object, dict]:
    """(tree shaped like template, meta) from a checkpoint written by `save`."""
    run_dir = Path(run_dir)
    index = _read_index(run_dir, name)
    if index is None:
        raise FileNotFoundError(f"no checkpoint {name!r} in {run_dir} (no {name}.index.json)")
    flat: dict[str, np.ndarray] = {}
    for f in index["shards"]:
        flat.update(serialization.msgpack_restore((run_dir / f).read_bytes()))
    paths, treedef = jax.tree_util.tree_flatten_with_path(template)
    leaves = []
    for path, leaf in paths:
        k = jax.tree_util.keystr(path)
        if k not in flat:
            raise KeyError(f"checkpoint {run_dir / name} lacks {k}")
        leaf = jp.asarray(leaf) if not jp.issubdtype(jp.asarray(leaf).dtype, jax.dtypes.prng_key) else leaf
        if jp.issubdtype(leaf.dtype, jax.dtypes.prng_key):
            leaves.append(jax.random.wrap_key_data(jp.asarray(flat[k])))
        else:
            if tuple(flat[k].shape) != tuple(leaf.shape):
                raise ValueError(f"checkpoint {name}: {k} has shape {flat[k].shape}, expected {leaf.shape}")
            leaves.append(jp.asarray(flat[k], leaf.dtype))
    return jax.tree_util.tree_unflatten(treedef, leaves), index["meta"]


STOP_FILE = "STOP"


def stop_requested(run_dir: str | Path) -> bool:
    """True once `<run_dir>/STOP` exists (then removed): a trainer saves and returns at its next step, so a
    run on a lent machine can be ended on time from outside (`touch runs/x/STOP`)."""
    path = Path(run_dir) / STOP_FILE
    if not path.exists():
        return False
    path.unlink(missing_ok=True)
    return True


def cast_floats(tree, dtype):
    """Every floating leaf of `tree` (a state dict of arrays) as numpy `dtype`; other leaves unchanged.

    Shipped inference weights are stored as float16 (half the bytes: every GPU call carries the tracked
    tree, and a call carries at most 64 MiB in all) and read back as float32."""
    return jax.tree.map(lambda a: np.asarray(a, dtype) if np.issubdtype(np.asarray(a).dtype, np.floating)
                        else a, tree)
