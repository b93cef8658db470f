"""Motion library for jit: clips padded and stacked (clips x T_max), queried at any time.

`reference_at(lib, clip_id, t)` interpolates root and body poses (lerp / normalised lerp), hinge angles,
velocities, the object pose and contacts (nearest frame) at time t seconds; it is pure and vmaps over
(clip_id, t). `sample_start` draws (clip, start time) for reference state initialisation: the clip by
`weight`, the time uniformly, or, with `start_weight` set, first a bin of `start_bin_s` seconds by that
clip's row of bin probabilities and then a time within the bin (train.sampling.start_weights).
"""

from __future__ import annotations

import jax
import jax.numpy as jp
import numpy as np
from flax import struct

from hoijax.body import rotations as rot
from hoijax.data.clip import MotionClip, kinematics


@struct.dataclass
class MotionLibrary:
    root_pos: jax.Array  # (N, T, 3)
    root_quat: jax.Array  # (N, T, 4)
    dof: jax.Array  # (N, T, 153)
    dof_vel: jax.Array  # (N, T, 153)
    body_pos: jax.Array  # (N, T, 52, 3)
    body_quat: jax.Array  # (N, T, 52, 4)
    body_vel: jax.Array  # (N, T, 52, 3)
    body_angvel: jax.Array  # (N, T, 52, 3)
    object_pos: jax.Array  # (N, T, 3) zeros for clips without an object
    object_quat: jax.Array  # (N, T, 4)
    object_vel: jax.Array  # (N, T, 3)
    body_contact: jax.Array  # (N, T, 52) bool
    object_contact: jax.Array  # (N, T) bool
    has_object: jax.Array  # (N,) bool
    length: jax.Array  # (N,) frames
    weight: jax.Array  # (N,) sampling weight
    fps: float = struct.field(pytree_node=False, default=30.0)
    names: tuple[str, ...] = struct.field(pytree_node=False, default=())
    # (N, B) probabilities of a start's time bin (B bins of start_bin_s) within each clip; None: uniform times
    start_weight: jax.Array | None = None
    start_bin_s: float = struct.field(pytree_node=False, default=0.5)

    @property
    def num_clips(self) -> int:
        return len(self.names)

    def duration(self, clip_id) -> jax.Array:
        return (self.length[clip_id] - 1) / self.fps

    @property
    def num_start_bins(self) -> int:
        """Start-time bins per clip (static: the columns of `start_weight`; 1 without it)."""
        return 1 if self.start_weight is None else self.start_weight.shape[-1]

    def time_bin(self, t) -> jax.Array:
        """The start bin (int32) that holds time t (s), clamped to the bins there are."""
        return jp.clip(jp.floor(t / self.start_bin_s), 0, self.num_start_bins - 1).astype(jp.int32)


def build_library(clips: list[MotionClip], offsets, weights=None) -> MotionLibrary:
    """Stack clips (all at one fps) into padded arrays; padding repeats each clip's last frame."""
    if not clips:
        raise ValueError("build_library needs at least one clip")
    w = np.ones(len(clips)) if weights is None else np.asarray(weights, np.float64)
    if w.shape != (len(clips),) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError(f"clip weights {w.tolist()}: need {len(clips)} finite values >= 0 with a positive sum")
    fps = {c.fps for c in clips}
    if len(fps) != 1:
        raise ValueError(f"clips have different fps {sorted(fps)}: resample them first")
    T = max(c.num_frames for c in clips)
    pad = lambda a: np.concatenate([a, np.repeat(a[-1:], T - len(a), 0)], 0)
    cols: dict[str, list[np.ndarray]] = {k: [] for k in MotionLibrary.__dataclass_fields__
                                         if k not in ("fps", "names", "length", "weight", "has_object",
                                                       "start_weight", "start_bin_s")}
    for c in clips:
        kin = kinematics(c, offsets)
        dof = np.unwrap(np.asarray(c.dof), axis=0)
        op = np.zeros((c.num_frames, 3), np.float32) if c.object_pos is None else np.asarray(c.object_pos)
        oq = (np.tile([1.0, 0, 0, 0], (c.num_frames, 1)) if c.object_quat is None else np.asarray(c.object_quat))
        g = lambda a, c=c: np.gradient(a, 1.0 / c.fps, axis=0) if c.num_frames > 1 else np.zeros_like(a)
        vals = dict(root_pos=np.asarray(c.root_pos), root_quat=np.asarray(c.root_quat), dof=dof, dof_vel=g(dof),
                    body_pos=kin.body_pos, body_quat=kin.body_quat, body_vel=kin.body_vel,
                    body_angvel=kin.body_angvel, object_pos=op, object_quat=oq, object_vel=g(op),
                    body_contact=np.asarray(c.body_contact), object_contact=np.asarray(c.object_contact))
        for k, v in vals.items():
            cols[k].append(pad(v))
    stacked = {k: jp.asarray(np.stack(v)) for k, v in cols.items()}
    return MotionLibrary(**stacked, has_object=jp.asarray([c.has_object for c in clips]),
                         length=jp.asarray([c.num_frames for c in clips], jp.int32),
                         weight=jp.asarray(w / w.sum(), jp.float32), fps=clips[0].fps,
                         names=tuple(c.name for c in clips))


def _nlerp(q0, q1, w):
    dot = jp.sum(q0 * q1, -1, keepdims=True)
    q1 = jp.where(dot < 0, -q1, q1)
    return rot.quat_normalize((1 - w) * q0 + w * q1)  # close to slerp for the small angles between frames


def reference_at(lib: MotionLibrary, clip_id, t) -> dict[str, jax.Array]:
    """The reference state of clip `clip_id` at time t (s), clamped to the clip's end."""
    f = jp.clip(t * lib.fps, 0.0, (lib.length[clip_id] - 1).astype(jp.float32))
    i0 = jp.floor(f).astype(jp.int32)
    i1 = jp.minimum(i0 + 1, lib.length[clip_id] - 1)
    w = f - i0
    near = jp.where(w < 0.5, i0, i1)
    lerp = lambda a: (1 - w) * a[clip_id, i0] + w * a[clip_id, i1]
    slerp = lambda q: _nlerp(q[clip_id, i0], q[clip_id, i1], w)
    return {
        "root_pos": lerp(lib.root_pos), "root_quat": slerp(lib.root_quat), "dof": lerp(lib.dof),
        "dof_vel": lerp(lib.dof_vel), "body_pos": lerp(lib.body_pos), "body_quat": slerp(lib.body_quat),
        "body_vel": lerp(lib.body_vel), "body_angvel": lerp(lib.body_angvel),
        "object_pos": lerp(lib.object_pos), "object_quat": slerp(lib.object_quat),
        "object_vel": lerp(lib.object_vel), "body_contact": lib.body_contact[clip_id, near],
        "object_contact": lib.object_contact[clip_id, near], "has_object": lib.has_object[clip_id],
    }


def uniform_start_weight(lib: MotionLibrary, bin_s: float, min_remaining: float = 0.0) -> np.ndarray:
    """(N, B) start-bin probabilities, uniform over each clip's bins that a start can fall in (those that begin
    before the clip's end less `min_remaining`), with B bins of `bin_s` seconds covering the longest clip."""
    if not bin_s > 0:
        raise ValueError(f"start bin width must be > 0 s, got {bin_s}")
    span = np.maximum((np.asarray(lib.length) - 1) / lib.fps - min_remaining, 0.0)
    n_bins = max(int(np.ceil(float(np.max((np.asarray(lib.length) - 1) / lib.fps)) / bin_s)), 1)
    valid = (np.arange(n_bins)[None] * bin_s < span[:, None]) | (np.arange(n_bins)[None] == 0)
    return valid / valid.sum(1, keepdims=True)


def sample_start(lib: MotionLibrary, key: jax.Array, min_remaining: float = 0.0, first_frame: float = 0.0):
    """(clip_id, start time) for reference state initialisation: clip by weight, time uniform, or the clip's
    first frame with probability `first_frame` (where an evaluation and a plan start every clip)."""
    k1, k2, k3 = jax.random.split(key, 3)
    clip_id = jax.random.choice(k1, lib.num_clips, p=lib.weight)
    span = jp.maximum(lib.duration(clip_id) - min_remaining, 0.0)
    if lib.start_weight is None:
        t0 = jax.random.uniform(k2, ()) * span
    else:  # a bin by the clip's row, then uniform within it, kept inside the span
        kb, ku = jax.random.split(k2)
        b = jax.random.categorical(kb, jp.log(jp.maximum(lib.start_weight[clip_id], 1e-30)))
        t0 = jp.minimum((b + jax.random.uniform(ku, ())) * lib.start_bin_s, span)
    return clip_id, jp.where(jax.random.uniform(k3, ()) < first_frame, 0.0, t0)
