"""How much the planner's text steers its x0 prediction, with and without an HOI prior in x_t.

    python experiments/text_sensitivity.py --checkpoint data/checkpoints/planner --category largetable_overhead

For each noise level t, x_t is either the prior's features noised to t ("prefix": what inpainting shows
the model) or noise alone ("noise"). The denoiser's conditional x0 is computed for a run and a dance
prompt (with the category's phrase, and the style alone); printed: the mean |x0(run) - x0(dance)| over
the frames from the onset on and the columns outside J_int (normalised units), and the mean forward
root velocity (m/s) each prompt predicts. A planner whose text steers its plans shows a difference that
stays large at small t; one that reads the style only from x_t shows it only at the noisiest steps.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jp
import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", type=Path, default=None)
    p.add_argument("--category", default="largetable_overhead")
    p.add_argument("--t", type=int, nargs="+", default=[50, 200, 500, 800])
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.procedural import CATEGORY
    from hoijax.planning import diffusion as D
    from hoijax.planning import inpaint as I
    from hoijax.planning import representation as rep
    from hoijax.planning import train as TR
    from hoijax.planning.denoiser import Denoiser
    from hoijax.planning.plan import prepare_prior
    from hoijax.planning.runner import DEFAULT_CHECKPOINT, prior_clip
    from hoijax.planning.text import EmbeddingCache, load_text_encoder, style_prompt

    cfg, params, norm = TR.load_planner(a.checkpoint or DEFAULT_CHECKPOINT)
    clip, obj, source = prior_clip(a.category, True)
    prior = prepare_prior(clip, fitted_skeleton().offsets, obj.surface_points, cfg.window,
                          hands=CATEGORY[a.category].hands)
    prompts = [style_prompt("run_forward", a.category), style_prompt("dance", a.category),
               style_prompt("run_forward"), style_prompt("dance")]
    emb = jp.asarray(EmbeddingCache(load_text_encoder())(prompts))
    model, sched = Denoiser(cfg.denoiser), D.make_schedule(cfg.diffusion)
    x0 = jax.jit(lambda x, t, e: model.apply({"params": params}, x[None], t[None], e[None], jp.zeros(1, bool))[0])
    ref = (prior.feats - norm["mean"]) / norm["std"]
    n0, free = int(prior.n_onset), np.setdiff1d(np.arange(rep.NFEATS), I.J_INT_FEATURES)
    vel = lambda o: float(np.mean(o[n0:, rep.ROOT_VEL.start]) * norm["std"][rep.ROOT_VEL.start]
                          + norm["mean"][rep.ROOT_VEL.start])
    rows = []
    for t in a.t:
        noise = jax.random.normal(jax.random.PRNGKey(a.seed), ref.shape)
        k = jp.asarray(t)
        for name, x in (("prefix", D.q_sample(sched, ref, k, noise)),
                        ("noise", noise * jp.sqrt(1 - sched.alphas_cumprod[t]))):
            outs = [np.asarray(x0(x, k, emb[i])) for i in range(4)]
            diff = lambda i, j, o=outs: float(np.abs(o[i] - o[j])[n0:][:, free].mean())
            rows.append({"t": t, "x_t": name, "diff_hoi_prompts": round(diff(0, 1), 4),
                         "diff_style_prompts": round(diff(2, 3), 4),
                         "fwd_vel_mps": [round(vel(o), 2) for o in outs]})
            print(json.dumps(rows[-1]))
    print(f"prior {source}, onset {n0}; prompts {prompts}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
