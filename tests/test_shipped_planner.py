"""The shipped planner checkpoint: its manifest says what trained it, and it denoises real motion far better
than its own initialisation does, so what ships has learned from the corpus."""

import json

import jax
import jax.numpy as jp
import numpy as np

from hoijax.body.skeleton import fitted_skeleton
from hoijax.data.deepmimic import load_deepmimic
from hoijax.planning import corpus as C
from hoijax.planning import diffusion as D
from hoijax.planning import train as TR
from hoijax.planning.denoiser import Denoiser
from hoijax.planning.runner import DEFAULT_CHECKPOINT


def test_shipped_planner_is_trained(data_root):
    from hoijax.body.skeleton import load_table

    cfg, params, norm = TR.load_planner(DEFAULT_CHECKPOINT)
    manifest = json.loads((DEFAULT_CHECKPOINT / "manifest.json").read_text())
    assert manifest["steps"] >= 1000 and manifest["card"] and manifest["date"]
    assert (DEFAULT_CHECKPOINT / "loss.png").exists()
    skel = fitted_skeleton()
    clip = load_deepmimic("run", skel.offsets, load_table()["geoms"])  # a corpus clip: DeepMimic run
    feats = C.clip_entries(clip, "deepmimic", skel.offsets)[0]["feats"][:120].astype(np.float32)
    x0 = jp.asarray((feats - norm["mean"]) / norm["std"])[None]
    sched = D.make_schedule(cfg.diffusion)
    model = Denoiser(cfg.denoiser)
    untrained = TR.init_state(cfg, jax.random.PRNGKey(0)).params
    text = jp.zeros((1, cfg.denoiser.text_dim))
    for k in (100, 400):  # chain indices: light and heavy noise, unconditional (CFG-dropped text)
        noise = jax.random.normal(jax.random.PRNGKey(k), x0.shape)
        x_t = D.q_sample(sched, x0, jp.array([k]), noise)
        t = sched.timesteps[jp.array([k])]
        err = {name: float(jp.mean((model.apply({"params": p}, x_t, t, text, jp.array([True])) - x0) ** 2))
               for name, p in (("trained", params), ("init", untrained))}
        assert err["trained"] < 0.5 * err["init"], (k, err)
