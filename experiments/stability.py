"""Physics stability of the scene variants (hoijax.assets.scene.scene_variants) in MuJoCo C (the same model
MJX steps), e.g. the benchmark's cheaper levers against the default:

    python experiments/stability.py --variant capped capped_60hz capped_60hz_arm05 rigid_hands_capped_60hz_it2

For each variant: (1) how long a PD statue (rest-pose targets, reference gains) stays upright
(pelvis above 0.8 m, up to 10 s); (2) random PD targets (uniform action noise, 10 s, fingers
included): the largest joint speed seen and whether anything diverged (MuJoCo's bad-acceleration warning);
(3) MuJoCo C cost; (4) with --corpus, PD tracking of corpus clips (--clips, --starts; PHC's 0.25 m rule, no
object): what a lever does to tracking itself.
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np

from hoijax.assets.scene import SceneConfig, scene_variants
from hoijax.envs.core import EnvConfig, HumanoidEnv, mujoco_step


def run(cfg: SceneConfig, object_name: str | None = "largetable", seconds: float = 10.0, seed: int = 0) -> dict:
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
        # MuJoCo C resets the state on a bad acceleration (and warns), so finite velocities prove nothing
        if not np.isfinite(d.qvel).all() or d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
            diverged = True
            break
        max_qvel = max(max_qvel, float(np.abs(d.qvel).max()))
    wall = time.perf_counter() - t0
    return {"sim_hz": round(1 / cfg.sim_dt), "iterations": cfg.iterations, "hands": cfg.humanoid.hands,
            "armature_body": cfg.humanoid.armature_body, "object": object_name, "statue_upright_s": upright,
            "random_max_qvel": round(max_qvel, 2), "random_diverged": diverged,
            "mujoco_c_ctrl_steps_per_s": round(n_ctrl / wall, 1)}


def pd_tracking_of(cfg: SceneConfig, clips) -> dict:
    """PD tracking of the reference's next pose (hoijax.eval.imitation) in the variant's model, no object."""
    from hoijax.assets.scene import build_model
    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.eval.imitation import evaluate_clip, pd_tracking, summarize

    m = build_model(None, cfg)
    res = summarize([evaluate_clip(m, c, fitted_skeleton().offsets, pd_tracking, cfg.n_substeps) for c in clips])
    return {f"pd_{k}": (round(v, 3) if isinstance(v, float) else v) for k, v in res.items() if k != "per_clip"}


def main() -> None:
    variants = scene_variants()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--variant", nargs="+", default=["capped_60hz", "capped"], choices=sorted(variants))
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--corpus", default=None, help="planner corpus pack: also measure PD tracking of its clips")
    p.add_argument("--clips", nargs="+", default=["deepmimic_run", "deepmimic_run_mirror", "deepmimic_jump",
                                                  "deepmimic_jump_mirror"])
    p.add_argument("--starts", type=int, default=5)
    a = p.parse_args()
    clips = None
    if a.corpus:
        from hoijax.eval.imitation import start_crops
        from hoijax.train.expert import clips_from_corpus

        clips = [c for c in clips_from_corpus(a.corpus, split=None) if c.name in a.clips]
        if len(clips) != len(a.clips):
            raise SystemExit(f"--clips: not all of {a.clips} are in {a.corpus}")
        clips = start_crops(clips, a.starts)
    for v in a.variant:
        row = {"variant": v, **run(variants[v], seconds=a.seconds)}
        if clips:
            row |= pd_tracking_of(variants[v], clips)
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
