"""Do inpainted plans hold still because the planner memorised its priors? Plan from procedural priors the
corpus does not hold (the object scaled, the reach/lift/hold timing changed) and compare with the corpus's own.

    python experiments/unseen_prior.py --checkpoint data/checkpoints/planner --scale 0.8 --timing 0.7 0.8 2.5

The corpus (hoijax.planning.corpus) holds each category's procedural prior at scale 1 and the default timing
(reach 1 s, lift 1 s, hold 2 s), mirrors included. Prints one JSON line per (prior, style, category): the style
signature (speed, pelvis range, top foot) and skate / Jitter_pos from the onset on, mean over --n plans.
A planner that returns a memorised prior moves on the seen prior and not on an unseen one; one that freezes
under any held-arm prior moves on neither.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", type=Path, default=None)
    p.add_argument("--categories", nargs="+", default=["smallbox", "largetable_overhead"])
    p.add_argument("--styles", nargs="+", default=["run_forward", "jump_forward", "high_kick", "dance"])
    p.add_argument("--scale", type=float, default=0.8, help="object extents x this for the unseen prior")
    p.add_argument("--timing", type=float, nargs=3, default=[0.7, 0.8, 2.5], metavar=("REACH", "LIFT", "HOLD"),
                   help="seconds of reach, lift and hold of the unseen prior")
    p.add_argument("--lead-s", type=float, default=1.0,
                   help="seconds of the prior kept before its first contact (prepare_prior's lead_s)")
    p.add_argument("--n", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    if a.scale <= 0 or min(a.timing) <= 0 or a.n < 1 or a.lead_s < 0:
        raise SystemExit(f"--scale {a.scale}, --timing {a.timing}, --n {a.n} must be positive, "
                         f"--lead-s {a.lead_s} not negative")

    import jax
    import jax.numpy as jp

    from hoijax.assets.objects import load_object
    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.procedural import CATEGORY, procedural_prior
    from hoijax.eval.plan_metrics import plan_metrics
    from hoijax.planning.plan import SamplingConfig, make_planner, prepare_prior
    from hoijax.planning.runner import DEFAULT_CHECKPOINT, plan_clip
    from hoijax.planning.text import EmbeddingCache, load_text_encoder, style_prompt
    from hoijax.planning.train import load_planner

    cfg, params, norm = load_planner(a.checkpoint or DEFAULT_CHECKPOINT)
    skel = fitted_skeleton()
    encode = EmbeddingCache(load_text_encoder())
    plan_fn = jax.jit(jax.vmap(make_planner(cfg, norm, skel.offsets, SamplingConfig(50, 2.5, "x0")),
                               (None, None, None, 0)))
    keys = jax.random.split(jax.random.PRNGKey(a.seed), a.n)
    cols = ("Speed_mps", "Pelvis_dz_cm", "Foot_max_cm", "Skate_mm", "Jitter_pos")
    for category in a.categories:
        cat = CATEGORY[category]
        obj = load_object(cat.object_name, procedural=True)
        reach, lift, hold = a.timing
        priors = {"seen (corpus)": procedural_prior(category, skel, obj.extents, obj=obj),
                  f"unseen (x{a.scale}, {reach}/{lift}/{hold} s)": procedural_prior(
                      category, skel, obj.extents * a.scale, reach_s=reach, lift_s=lift, hold_s=hold)}
        for label, clip in priors.items():
            # the unseen prior's object is the scaled procedural shape; its anchors come from that shape
            surface = obj.surface_points * (a.scale if label.startswith("unseen") else 1.0)
            prior = prepare_prior(clip, skel.offsets, surface, cfg.window, hands=cat.hands, lead_s=a.lead_s)
            for style in a.styles:
                text = style_prompt(style, category)
                plans = plan_fn(params, prior, jp.asarray(encode([text])[0]), keys)
                rows = []
                for i in range(a.n):
                    pl = jax.tree.map(lambda x, i=i: np.asarray(x[i]), plans)
                    mclip = plan_clip(pl, f"plan_{i}", text, cat.object_name)
                    rows.append(plan_metrics(mclip, skel.offsets, surface, int(pl.n_onset), hands=cat.hands))
                print(json.dumps({"category": category, "prior": label, "lead_s": a.lead_s,
                                  "n_onset": int(prior.n_onset), "style": style,
                                  **{c: round(float(np.mean([r[c] for r in rows])), 2) for c in cols}}),
                      flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
