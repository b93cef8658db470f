"""MuJoCo C physics behind a `jax.pure_callback`: the same env, stepped by the CPU engine instead of MJX.

MJX on a CPU runs about 100x slower than MuJoCo C, so without an accelerator the envs' physics is
handed to MuJoCo C while everything else (reference, observation, reward, termination, PPO) stays jitted
JAX. `HostPhysics.simulate` and `.forward` have the signatures of `HumanoidEnv.simulate` / `.forward`:
the env's state stays an `mjx.Data` pytree, and only the state (qpos, qvel, qacc_warmstart, time, ctrl) is
read from it, so a step is a pure function of its input: the same input gives the same output, whichever
thread ran it. The callback writes back the fields the tasks read (`LIVE_FIELDS`) and the first
MAX_CONTACTS contacts, which `contacts.summarise_contacts` turns into the flags of `body_contacts`; every
other derived field of the returned Data is left as it came. A batch (the callback under `vmap`,
vmap_method "broadcast_all") is split over a thread pool; MuJoCo's Python bindings release the GIL inside
mj_step, so threads run in parallel.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jp
import mujoco
import numpy as np

from hoijax.envs.contacts import ContactIndex, summarise_contacts

LIVE_FIELDS = ("qpos", "qvel", "qacc_warmstart", "time", "qacc", "xpos", "xquat", "cvel", "subtree_com",
               "qfrc_actuator", "qfrc_passive")
MAX_CONTACTS = 128  # per env: the callback returns a fixed-size contact list (rows past ncon are padding)


class HostPhysics:
    """A pool of MjData for one MjModel; `simulate` / `forward` are jittable (pure callbacks)."""

    def __init__(self, m: mujoco.MjModel, n_substeps: int, contact_index: ContactIndex,
                 threads: int | None = None, max_contacts: int = MAX_CONTACTS):
        self.m, self.n_substeps, self.idx, self.max_contacts = m, int(n_substeps), contact_index, max_contacts
        self.threads = int(threads or os.cpu_count() or 1)
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        self._datas: list[mujoco.MjData] = []
        # XLA may run two independent callbacks of one program at once (a reset and a step): they share the pool
        self._lock = threading.Lock()

    def __getstate__(self):  # copy.copy of an env shares this object; pickling it is refused
        raise TypeError("HostPhysics holds MuJoCo data and threads; it is not picklable")

    # -- host side ---------------------------------------------------------------------------------------
    def _run(self, nstep: int, qpos, qvel, warm, time, ctrl):
        with self._lock:
            return self._run_locked(nstep, qpos, qvel, warm, time, ctrl)

    def _run_locked(self, nstep: int, qpos, qvel, warm, time, ctrl):
        qpos, qvel, warm, time, ctrl = (np.asarray(a, np.float64) for a in (qpos, qvel, warm, time, ctrl))
        single = qpos.ndim == 1
        if single:
            qpos, qvel, warm, time, ctrl = qpos[None], qvel[None], warm[None], time[None], ctrl[None]
        b, m, k = qpos.shape[0], self.m, self.max_contacts
        while len(self._datas) < b:
            self._datas.append(mujoco.MjData(m))
        out = {f: np.zeros((b,) + np.shape(getattr(self._datas[0], f)), np.float32) for f in LIVE_FIELDS}
        geom, dist, force = np.full((b, k, 2), -1, np.int32), np.zeros((b, k), np.float32), np.zeros((b, k))
        ncon = np.zeros(b, np.int32)

        def one(i):
            d = self._datas[i]
            d.qpos[:], d.qvel[:], d.qacc_warmstart[:], d.ctrl[:] = qpos[i], qvel[i], warm[i], ctrl[i]
            d.time = time[i]
            if nstep:
                mujoco.mj_step(m, d, nstep=nstep)
            else:
                mujoco.mj_forward(m, d)
            for f in LIVE_FIELDS:
                out[f][i] = getattr(d, f)
            n = ncon[i] = min(d.ncon, k)
            if n:
                c = d.contact
                geom[i, :n], dist[i, :n] = c.geom[:n], c.dist[:n]
                # pyramidal cone (ContactIndex refuses others): the 2 (dim - 1) edge rows sum to the normal force
                edges = 2 * (c.dim[:n] - 1)
                rows = c.efc_address[:n, None] + np.arange(max(int(edges.max()), 1))
                ok = (c.efc_address[:n, None] >= 0) & (np.arange(rows.shape[1]) < edges[:, None])
                force[i, :n] = np.where(ok, d.efc_force[np.clip(rows, 0, max(d.nefc - 1, 0))], 0.0).sum(-1) \
                    if d.nefc else 0.0

        chunks = np.array_split(np.arange(b), min(self.threads, b))
        if self._pool is None or len(chunks) == 1:
            for i in range(b):
                one(i)
        else:
            list(self._pool.map(lambda ids: [one(i) for i in ids], chunks))
        res = [out[f] for f in LIVE_FIELDS] + [geom, dist, force, ncon]
        return tuple(r[0] for r in res) if single else tuple(res)

    # -- jittable side --------------------------------------------------------------------------------------
    def _call(self, data, ctrl, nstep: int):
        live = [jax.ShapeDtypeStruct(getattr(data, f).shape, getattr(data, f).dtype) for f in LIVE_FIELDS]
        k = self.max_contacts
        shapes = live + [jax.ShapeDtypeStruct((k, 2), jp.int32), jax.ShapeDtypeStruct((k,), jp.float32),
                         jax.ShapeDtypeStruct((k,), jp.float32), jax.ShapeDtypeStruct((), jp.int32)]
        res = jax.pure_callback(lambda *a: self._run(nstep, *a), shapes, data.qpos, data.qvel, data.qacc_warmstart,
                                data.time, ctrl, vmap_method="broadcast_all")
        n = len(LIVE_FIELDS)
        new = data.replace(ctrl=ctrl, **dict(zip(LIVE_FIELDS, res[:n], strict=True)))
        geom, dist, force, ncon = res[n:]
        return new, summarise_contacts(self.idx, geom, dist, force, jp.arange(k) < ncon)

    def simulate(self, data, ctrl):
        """n_substeps of MuJoCo C at fixed PD targets `ctrl` -> (Data, contacts), as HumanoidEnv.simulate."""
        return self._call(data, ctrl, self.n_substeps)

    def forward(self, data):
        """mj_forward of data's state -> (Data, contacts), as HumanoidEnv.forward."""
        return self._call(data, data.ctrl, 0)
