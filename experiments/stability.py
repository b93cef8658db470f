"""Physics stability at 60 vs 120 Hz in MuJoCo C (the same model MJX steps).

    python experiments/stability.py

For each physics rate: (1) how long a PD statue (rest-pose targets, reference gains) stays upright
(pelvis above 0.8 m, up to 10 s); (2) random PD targets (uniform action noise, 10 s, fingers
included): the largest joint speed seen and whether anything diverged; (3) MuJoCo C cost.
"""

from __future__ import annotations

import dataclasses
import json
import time

import mujoco
import numpy as np

from hoijax.assets.scene import SceneConfig
from hoijax.envs.core import EnvConfig, HumanoidEnv, mujoco_step


def run(sim_hz: int, object_name: str | None = "largetable", seconds: float = 10.0, seed: int = 0) -> dict:
    cfg = dataclasses.replace(SceneConfig(), sim_dt=1.0 / sim_hz)
    env = HumanoidEnv(EnvConfig(object_name=object_name, scene=cfg))
    m = env.mj_model
    n_ctrl = int(seconds * 30)
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(env.init_qpos)
    rest = np.asarray(env.pd_targets(np.zeros(m.nu)))
    upright = seconds
    for k in range(n_ctrl):
        mujoco_step(m, d, rest, env.n_substeps)
        if d.xpos[1, 2] < 0.8:
            upright = k / 30
            break
    rng = np.random.default_rng(seed)
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(env.init_qpos)
    max_qvel, diverged = 0.0, False
    t0 = time.perf_counter()
    for _ in range(n_ctrl):
        a = rng.uniform(-1, 1, m.nu) * 0.3
        mujoco_step(m, d, np.asarray(env.pd_targets(a)), env.n_substeps)
        if not np.isfinite(d.qvel).all():
            diverged = True
            break
        max_qvel = max(max_qvel, float(np.abs(d.qvel).max()))
    wall = time.perf_counter() - t0
    return {"sim_hz": sim_hz, "object": object_name, "statue_upright_s": upright,
            "random_max_qvel": round(max_qvel, 2), "random_diverged": diverged,
            "mujoco_c_ctrl_steps_per_s": round(n_ctrl / wall, 1)}


if __name__ == "__main__":
    for hz in (60, 120):
        print(json.dumps(run(hz)), flush=True)
