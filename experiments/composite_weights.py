"""Which primitive an MCP composite's composer picks, clip by clip, on the reference motion itself.

For every clip, the humanoid is put in the reference state of every `--every`-th frame (MuJoCo C, rigid hands)
and the composer's deterministic weights are read from the observation there; the table gives each clip's mean
weight per primitive. With `--eval` (eval-expert --json of the plain expert on the same clips) the clips it fails
are marked, so one can see whether the composer leans on primitive 1 (trained on those) where it should:

    python experiments/composite_weights.py --checkpoint runs/X/export --corpus .devcarry/planner/corpus.npz \
        [--include dance,kick] [--eval E.json] [--json F]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hoijax.atomic import write_bytes


def reference_weights(checkpoint: Path, clips, every: int = 5) -> dict[str, np.ndarray]:
    """name -> (P,) mean composer weights over the clip's reference states (every `every`-th frame)."""
    import jax
    import mujoco

    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.clip import kinematics
    from hoijax.data.library import build_library
    from hoijax.eval.imitation import mj_step_info, mj_view, reference_state
    from hoijax.experts.policy import MCPConfig, apply_policy
    from hoijax.experts.shipped import load_expert
    from hoijax.train.expert import make_env

    pcfg, policy, norm, manifest = load_expert(checkpoint)
    if not isinstance(pcfg, MCPConfig):
        raise ValueError(f"{checkpoint} holds a plain policy, not an MCP composite (no composer weights to read)")
    offsets = fitted_skeleton().offsets
    env = make_env(build_library(clips[:1], offsets), "rigid", manifest.get("action", "absolute"))

    @jax.jit
    def weights(lib, view, info):
        return apply_policy(policy, norm, env.bind(lib).observation(view, info), True, None, pcfg)[0]

    m = env.mj_model
    d = mujoco.MjData(m)
    out = {}
    for clip in clips:
        lib, kin = build_library([clip], offsets), kinematics(clip, offsets)
        ws = []
        for n in range(0, clip.num_frames - 1, every):
            reference_state(m, d, clip, kin, n)
            ws.append(np.asarray(weights(lib, mj_view(d), mj_step_info(env, m, d, n))))
        out[clip.name] = np.mean(ws, 0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", type=Path, required=True, help="an exported MCP composite")
    ap.add_argument("--corpus", type=Path, required=True)
    ap.add_argument("--include", default="", help="name parts, as train_expert.py --clips (default: all)")
    ap.add_argument("--every", type=int, default=5, help="read the weights at every this-many-th frame")
    ap.add_argument("--eval", type=Path, default=None,
                    help="eval-expert --json of the plain expert: marks its failures")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    if args.every < 1:
        ap.error(f"--every {args.every}: must be at least 1")
    from hoijax.train.expert import clips_from_corpus, clips_named

    clips = clips_named(clips_from_corpus(args.corpus), args.include)
    failed = ({c["clip"] for c in json.loads(args.eval.read_text())["per_clip"] if not c["success"]}
              if args.eval else set())
    got = reference_weights(args.checkpoint, clips, args.every)
    for name, w in got.items():
        print(f"{name:45s} {' '.join(f'{x:6.3f}' for x in w)}{'  (plain expert fails)' if name in failed else ''}")
    if failed:
        for label, group in (("fails", [w for n, w in got.items() if n in failed]),
                             ("completes", [w for n, w in got.items() if n not in failed])):
            if group:
                print(f"mean over the clips the plain expert {label} ({len(group)}): "
                      f"{' '.join(f'{x:.3f}' for x in np.mean(group, 0))}")
    if args.json:
        write_bytes(args.json, json.dumps({n: w.tolist() for n, w in got.items()}, indent=1).encode())


if __name__ == "__main__":
    main()
