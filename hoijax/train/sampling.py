"""Which clips reference state initialisation starts from: more often the ones the policy fails on.

PHC trains its primitives with hard negative mining: motions the policy fails are sampled more. Here the
failure rate of each clip comes for free from training itself (PPO counts, per clip, the control steps
played and the episodes that ended in a termination rather than at the clip's end: `make_ppo(...,
num_clips=N)`), so no separate evaluation pass is needed. Per clip we keep an exponential moving average
of its hazard, failures per control step, and draw clips from

    w = (1 - mix) * base + mix * hazard / sum(hazard),

with `base` the library's own weights, so every clip keeps at least (1 - mix) of its share.

Within a clip, start times can follow failures too (InterMimic draws its start frames with weights that
grow where its rollouts score low): PPO then counts per (clip, time bin), the hazard is kept per cell, and
a start's bin is drawn from `start_weights`, where a failure in bin b also raises the bins before it
(by gamma^k for bin b - k), so that starts come shortly before the hard moment, not only inside it.

These are plain numpy functions the trainer calls between updates; the library's `weight` and
`start_weight` arrays are data to the jitted update, so changing them does not recompile.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np


def update_hazard(hazard: np.ndarray | None, failures: np.ndarray, steps: np.ndarray,
                  decay: float) -> np.ndarray:
    """EMA of failures per control step, per clip; clips not played this update keep their estimate.
    The first estimate of a clip is its first measurement (no bias towards 0)."""
    failures, steps = np.asarray(failures, np.float64), np.asarray(steps, np.float64)
    if failures.shape != steps.shape or failures.ndim != 1:
        raise ValueError(f"failures {failures.shape} and steps {steps.shape} must be equal 1-d shapes")
    if not 0.0 <= decay < 1.0:
        raise ValueError(f"decay must be in [0, 1), got {decay}")
    now = np.divide(failures, steps, out=np.zeros_like(failures), where=steps > 0)
    if hazard is None:
        return np.where(steps > 0, now, np.nan)
    old = np.asarray(hazard, np.float64)
    mixed = np.where(np.isnan(old), now, decay * old + (1.0 - decay) * now)
    return np.where(steps > 0, mixed, old)


def failure_weights(base: np.ndarray, hazard: np.ndarray | None, mix: float) -> np.ndarray:
    """Clip sampling probabilities: (1 - mix) base + mix hazard / sum(hazard) (module docstring).
    Clips with no estimate yet count as the mean of the others; with no failure anywhere, `base`."""
    if not 0.0 <= mix <= 1.0:
        raise ValueError(f"failure sampling mix must be in [0, 1], got {mix}")
    base = np.asarray(base, np.float64) / np.sum(base)
    if hazard is None or np.all(np.isnan(hazard)):
        return base
    h = np.asarray(hazard, np.float64)
    h = np.where(np.isnan(h), np.nanmean(h), h)
    if h.sum() <= 0.0:
        return base
    return (1.0 - mix) * base + mix * h / h.sum()


def start_weights(uniform: np.ndarray, cell_hazard: np.ndarray | None, mix: float, gamma: float = 0.5,
                  reach: int = 2) -> np.ndarray:
    """(N, B) start-bin probabilities: (1 - mix) `uniform` + mix s / sum(s) per clip, s_b = sum over k = 0..reach
    of gamma^k h_(b+k) on the bins `uniform` allows (module docstring). A clip with no failure (or no estimate)
    keeps `uniform`."""
    if not 0.0 <= mix <= 1.0:
        raise ValueError(f"start-time sampling mix must be in [0, 1], got {mix}")
    uniform = np.asarray(uniform, np.float64)
    if cell_hazard is None:
        return uniform
    h = np.nan_to_num(np.asarray(cell_hazard, np.float64).reshape(uniform.shape), nan=0.0)
    s = np.zeros_like(h)
    for k in range(reach + 1):
        s[:, : h.shape[1] - k] += gamma**k * h[:, k:]
    s = np.where(uniform > 0, s, 0.0)
    total = s.sum(1, keepdims=True)
    mined = np.divide(s, total, out=uniform.copy(), where=total > 0)
    return (1.0 - mix) * uniform + mix * mined


def save_sampling(path: Path, clip_names: list[str], hazard: np.ndarray | None, weights: np.ndarray,
                  cell_hazard: np.ndarray | None = None) -> None:
    """The per-clip hazard and weights (and, with start-time sampling, each clip's per-bin hazard) as JSON
    (temp file, then rename), for resuming and for reading."""
    path = Path(path)
    h = np.full(len(clip_names), np.nan) if hazard is None else np.asarray(hazard, np.float64)
    rows = {n: {"hazard": None if np.isnan(hz) else float(hz), "weight": float(w)}
            for n, hz, w in zip(clip_names, h, weights, strict=True)}
    if cell_hazard is not None:
        cells = np.asarray(cell_hazard, np.float64).reshape(len(clip_names), -1)
        for n, row in zip(clip_names, cells, strict=True):
            rows[n]["bin_hazard"] = [None if np.isnan(x) else float(x) for x in row]
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(rows, indent=1))
    os.replace(tmp, path)


def load_hazard(path: Path, clip_names: list[str]) -> np.ndarray | None:
    """The saved hazard in `clip_names` order; None without a file or when it lacks one of the clips (clips it
    holds beyond them, e.g. one the loader has since left out, are dropped)."""
    path = Path(path)
    if not path.exists():
        return None
    rows = json.loads(path.read_text())
    if not set(clip_names) <= set(rows):
        return None
    return np.array([np.nan if rows[n]["hazard"] is None else rows[n]["hazard"] for n in clip_names])


def load_cell_hazard(path: Path, clip_names: list[str], time_bins: int) -> np.ndarray | None:
    """The saved per-bin hazards, (N * time_bins,) in `clip_names` order; None without them, or when the
    file lacks one of the clips or holds another number of bins."""
    path = Path(path)
    if not path.exists():
        return None
    rows = json.loads(path.read_text())
    if not set(clip_names) <= set(rows) or any(len(rows[n].get("bin_hazard", [])) != time_bins
                                               for n in clip_names):
        return None
    return np.array([np.nan if x is None else x for n in clip_names for x in rows[n]["bin_hazard"]])
