"""Toy environments shared by the PPO and clip-sampling tests (no physics)."""

import jax
import jax.numpy as jp
from flax import struct


@struct.dataclass
class ToyStateInfo:
    t: jax.Array
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    metrics: dict
    info: dict


class TwoClips:
    """Clip 0 plays 4 steps and is truncated; clip 1 fails at its first step. Starts draw a clip by
    `draw(data, key)` from the env's data (bindable: `data()`, `bind(data)`)."""
    observation_size, action_size = 2, 1

    def __init__(self, data, draw):
        self._data, self._draw = data, draw

    def data(self):
        return self._data

    @property
    def lib(self):  # the trainer reads the motion library here
        return self._data

    def bind(self, data):
        return TwoClips(data, self._draw)

    def reset(self, key):
        return ToyStateInfo(jp.zeros((), jp.int32), jp.ones(2), jp.zeros(()), jp.zeros(()), {},
                            {"clip": self._draw(self._data, key), "truncated": jp.zeros((), bool)})

    def step(self, s, a):
        t = s.t + 1
        fail, trunc = s.info["clip"] == 1, (s.info["clip"] == 0) & (t >= 4)
        return s.replace(t=t, done=(fail | trunc).astype(jp.float32), info={**s.info, "truncated": trunc})


class TimedClips(TwoClips):
    """TwoClips on a reference clock: a start (clip, t0) comes from `draw(data, key)`, the clock advances
    `dt` a step, clip 0 is truncated at its end (`data.duration`) and clip 1 fails at the step its clock
    passes `fail_at` (s); a clip-1 start after that point plays to the end. `time_bin(info)` is the
    library's bin of the clock, as ClipTrackingEnv's."""

    def __init__(self, data, draw, dt=1 / 30, fail_at=0.2):
        super().__init__(data, draw)
        self.dt, self.fail_at = dt, fail_at

    def bind(self, data):
        return TimedClips(data, self._draw, self.dt, self.fail_at)

    def time_bin(self, info):
        return self._data.time_bin(info["t0"] + info["step"] * self.dt)

    def reset(self, key):
        clip, t0 = self._draw(self._data, key)
        return ToyStateInfo(jp.zeros((), jp.int32), jp.ones(2), jp.zeros(()), jp.zeros(()), {},
                            {"clip": clip, "t0": t0, "step": jp.zeros((), jp.int32),
                             "truncated": jp.zeros((), bool)})

    def step(self, s, a):
        step = s.info["step"] + 1
        now = s.info["t0"] + step * self.dt
        fail = (s.info["clip"] == 1) & (now >= self.fail_at) & (now - self.dt < self.fail_at)
        trunc = ~fail & (now >= self._data.duration(s.info["clip"]))
        return s.replace(t=s.t + 1, done=(fail | trunc).astype(jp.float32),
                         info={**s.info, "step": step, "truncated": trunc})
