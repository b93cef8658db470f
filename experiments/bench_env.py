"""Control steps per second of the MJX env (humanoid + object, random actions) per batch size.

    python experiments/bench_env.py --platform cpu --batch 1 4
    python experiments/bench_env.py --platform gpu --batch 1024 4096 8192 --variant base capped 60hz
    python experiments/bench_env.py --platform gpu --batch 8192 --variant capped_sparse --impl warp jax

Each variant is a named SceneConfig change (VARIANTS below). A jitted lax.scan of `--steps` control
steps is compiled and run twice (warm-up, retrace check) before timing `--repeats` runs. Prints one
JSON line per (variant, batch) and appends it to --out.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import subprocess
import time


def _card() -> str:
    try:
        return subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"],
                              capture_output=True, text=True, timeout=20).stdout.strip() or platform.processor()
    except (OSError, subprocess.SubprocessError):
        return f"cpu ({os.cpu_count()} cores)"


def bench(variant: str, cfg, batch: int, steps: int, repeats: int, object_name: str | None,
          impl: str = "jax") -> dict:
    import jax
    import jax.numpy as jp

    from hoijax.envs.core import EnvConfig, HumanoidEnv

    env = HumanoidEnv(EnvConfig(object_name=object_name, scene=cfg, impl=impl, nworld=batch))
    reset = jax.jit(jax.vmap(env.reset))

    @jax.jit
    def rollout(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (batch, env.action_size), minval=-1.0, maxval=1.0) * 0.3
            return jax.vmap(env.step)(s, a), ()

        s, _ = jax.lax.scan(body, state, jax.random.split(key, steps))
        return s

    t0 = time.perf_counter()
    state = reset(jax.random.split(jax.random.PRNGKey(0), batch))
    state = jax.block_until_ready(rollout(state, jax.random.PRNGKey(1)))
    compile_s = time.perf_counter() - t0
    state = jax.block_until_ready(rollout(state, jax.random.PRNGKey(2)))  # second call: no retrace
    times = []
    for r in range(repeats):
        t = time.perf_counter()
        state = jax.block_until_ready(rollout(state, jax.random.PRNGKey(3 + r)))
        times.append(time.perf_counter() - t)
    best = min(times)
    d = env.mjx_model
    return {
        "variant": variant, "batch": batch, "steps": steps, "object": object_name,
        "ctrl_steps_per_s": round(batch * steps / best, 1),
        "phys_steps_per_s": round(batch * steps * env.n_substeps / best, 1),
        "compile_s": round(compile_s, 1), "sim_hz": round(1 / cfg.sim_dt), "solver": cfg.solver,
        "iterations": cfg.iterations, "ls_iterations": cfg.ls_iterations, "jacobian": cfg.jacobian,
        "max_geom_pairs": cfg.max_geom_pairs, "max_contact_points": cfg.max_contact_points,
        "hands": cfg.humanoid.hands, "nv": int(d.nv), "nu": int(d.nu),
        **_rows(state.data, impl), "impl": impl,
        "done_frac": float(jp.mean(state.done)), "card": _card(), "jax": jax.__version__,
        "backend": jax.default_backend(), "date": time.strftime("%Y-%m-%d"),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),  # e.g. --xla_gpu_triton_gemm_any=true changes the row
        # float32 matmuls: None is JAX's default (TF32 on recent NVIDIA GPUs), "highest" true float32
        "matmul_precision": jax.config.jax_default_matmul_precision,
    }


def _rows(d, impl: str) -> dict:
    """Contact and constraint rows: MJX's JAX impl pads both to fixed sizes; Warp fills only what it finds
    (shared contact list; per-env rows, reported as the batch mean and max)."""
    import numpy as np

    if impl == "jax":
        return {"ncon_rows": int(d._impl.contact.dist.shape[-1]), "nefc": int(d._impl.efc_J.shape[-2])}
    nefc = np.asarray(d._impl.nefc)
    return {"ncon_rows": int(np.asarray(d._impl.nacon).max()), "nefc": round(float(nefc.mean()), 1),
            "nefc_max": int(nefc.max()), "njmax": int(d._impl.efc__force.shape[-1])}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--platform", default=None, help="cpu or gpu (default: JAX's default)")
    p.add_argument("--batch", type=int, nargs="+", default=[1, 4])
    p.add_argument("--variant", nargs="+", default=["capped"])
    p.add_argument("--steps", type=int, default=None, help="control steps per timed rollout")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--object", default="largetable", help="object name or 'none'")
    p.add_argument("--out", default=None, help="append JSON lines here")
    p.add_argument("--impl", nargs="+", default=["jax"], choices=["jax", "warp"],
                   help="MJX implementation(s); warp needs warp-lang and a variant with a sparse Jacobian")
    p.add_argument("--matmul-precision", default="default",
                   help="float32 matmul precision: default (JAX's: TF32 on recent NVIDIA GPUs) or highest "
                        "(true float32; train_expert.py --matmul-precision, train.ppo.set_matmul_precision)")
    a = p.parse_args()
    if a.platform:
        os.environ["JAX_PLATFORMS"] = "cuda" if a.platform == "gpu" else a.platform
    if a.platform == "cpu":  # XLA:CPU's Eigen pool deadlocks on vmapped MJX steps (2 cores, jax 0.10.2)
        os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
    from hoijax.train.ppo import set_matmul_precision  # imports jax: after the env above

    try:
        set_matmul_precision(a.matmul_precision)
    except ValueError as e:
        p.error(f"--matmul-precision: {e}")
    from hoijax.assets.scene import scene_variants

    variants = scene_variants()
    unknown = [v for v in a.variant if v not in variants]
    if unknown:
        raise SystemExit(f"unknown variant(s) {unknown}; known: {sorted(variants)}")
    steps = a.steps or (8 if a.platform == "cpu" else 32)
    obj = None if a.object == "none" else a.object
    for impl, v, b in itertools.product(a.impl, a.variant, a.batch):
        row = bench(v, variants[v], b, steps, a.repeats, obj, impl)
        print(json.dumps(row), flush=True)
        if a.out:
            with open(a.out, "a") as f:
                f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
