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
