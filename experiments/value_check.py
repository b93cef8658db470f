"""Does a shipped full-body expert's value net agree with the returns it earns? One deterministic rollout per clip
from frame 0 (MJX's Warp or JAX physics, on any platform), V along it against the discounted return, bootstrapped
where the clip ran out as PPO does. Session 30 found the V(s') truncation bootstrap diverging with it: V = 580
where the DeepMimic jump ends, against the 1 / (1 - gamma) = 100 that rewards of at most 1 allow.

    HOIJAX_DATA=../shared/data python experiments/value_check.py --checkpoint data/checkpoints/expert_full_body \
        --corpus .devcarry/planner/corpus.npz --clips deepmimic_jump,sub2_largetable_000
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def discounted_returns(rewards: np.ndarray, end_value: float, gamma: float) -> np.ndarray:
    """(T,) returns G_t = r_t + gamma G_{t+1}, with G_T = end_value after the last reward."""
    out, acc = np.zeros(len(rewards)), float(end_value)
    for t in range(len(rewards) - 1, -1, -1):
        acc = float(rewards[t]) + gamma * acc
        out[t] = acc
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", type=Path, required=True,
                   help="a shipped full-body expert folder (with its value net)")
    p.add_argument("--corpus", type=Path, required=True, help="planner corpus pack")
    p.add_argument("--clips", required=True, help="comma-separated clip names of the corpus")
    p.add_argument("--impl", choices=["warp", "jax"], default="warp",
                   help="MJX physics (warp: also fine on a CPU)")
    p.add_argument("--gamma", type=float, default=0.99)
    a = p.parse_args(argv)

    import jax
    import jax.numpy as jp

    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.library import build_library
    from hoijax.experts.policy import MLP, env_action, normalize
    from hoijax.experts.shipped import load_expert, load_value
    from hoijax.train.expert import clips_from_corpus, make_env

    names = a.clips.split(",")
    clips = [c for c in clips_from_corpus(a.corpus, split=None) if c.name in names]
    missing = sorted(set(names) - {c.name for c in clips})
    if missing:
        raise SystemExit(f"clips {missing} are not in {a.corpus}")
    pcfg, policy, norm, manifest = load_expert(a.checkpoint)
    value = load_value(a.checkpoint)
    if value is None:
        raise SystemExit(f"{a.checkpoint} holds no value net")
    net = MLP(tuple(value[0]), 1, "relu")
    v_of = lambda obs: net.apply({"params": value[1]}, normalize(norm, obs))[..., 0]
    lib = build_library(clips, fitted_skeleton().offsets)
    n = len(clips)
    nworld = n if a.impl == "warp" else 1
    env = make_env(lib, "rigid", manifest.get("action", "absolute"), 0.0, None, a.impl, nworld)
    horizon = int(np.max(np.asarray(lib.length)))

    @jax.jit
    def rollout():
        s = jax.vmap(lambda c: env.reset_at(c, 0.0, jax.random.PRNGKey(0)))(jp.arange(n))

        def step(s, _):
            act = env_action(policy, norm, s.obs, pcfg)
            nxt = jax.vmap(env.step)(s, act)
            return nxt, (v_of(s.obs), nxt.reward, nxt.done, nxt.info["truncated"], v_of(nxt.obs))

        return jax.lax.scan(step, s, None, length=horizon)[1]

    v, r, done, truncated, v_next = (np.asarray(x) for x in rollout())
    for i, clip in enumerate(clips):
        end = int(np.argmax(done[:, i] > 0)) if (done[:, i] > 0).any() else horizon - 1
        cut = bool(truncated[end, i])
        g = discounted_returns(r[: end + 1, i], v_next[end, i] if cut else 0.0, a.gamma)
        g0 = discounted_returns(r[: end + 1, i], 0.0, a.gamma)
        row = {"clip": clip.name, "steps": end + 1, "truncated": cut, "mean_reward": float(r[: end + 1, i].mean()),
               "V_s0": float(v[0, i]), "return_s0": float(g[0]), "return_s0_no_bootstrap": float(g0[0]),
               "mean_V": float(v[: end + 1, i].mean()), "mean_return": float(g.mean()),
               "V_end_state": float(v_next[end, i]), "V_last_state": float(v[end, i]),
               "bound": 1.0 / (1.0 - a.gamma)}
        print(json.dumps({k: round(x, 3) if isinstance(x, float) else x for k, x in row.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
