"""`hoijax plan` / `make plan`: N plans for a style x interaction category, written as .npz + .mcap + PNG.

The HOI prior is a real OMOMO clip when the data root has one and `REAL_PRIOR` names one for the category
(largetable carry and overhead), else the procedural prior of the category (the embedded default).
The N plans are one vmapped call of the jitted planner; each gets the planning metrics of Table 1.
"""

from __future__ import annotations

import dataclasses
import json
import time
import warnings
from pathlib import Path

import jax
import jax.numpy as jp
import numpy as np

from hoijax.atomic import savez, write_bytes
from hoijax.data.procedural import CATEGORIES, CATEGORY
from hoijax.planning.text import STYLES, style_prompt

DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[2] / "data" / "checkpoints" / "planner"
#: `OBJ=` values of the Makefile -> interaction category
OBJECT_CATEGORY = {"largetable": "largetable_carry", "smallbox": "smallbox", "clothesstand": "clothesstand_right",
                   **{c: c for c in CATEGORIES}}
#: categories with a real OMOMO prior in OMOMO_retarget_all (the clip chosen when the data root has it): clips
#: whose object is held up at the onset (carry: 1.0 m, overhead: 1.9 m). OMOMO's smallbox clips only push the
#: box along the floor, and sub2_largetable_000-002 pull the table, so those categories use other priors.
REAL_PRIOR = {"largetable_carry": "sub2_largetable_003", "largetable_overhead": "sub2_largetable_007"}


#: `STYLE=` values of the Makefile -> prompt-table style
STYLE_ALIASES = {"run": "run_forward", "jump": "jump_forward", "kick": "high_kick", "highkick": "high_kick",
                 **{s: s for s in STYLES}}


def resolve_style(style: str) -> str:
    if style not in STYLE_ALIASES:
        raise ValueError(f"unknown style {style!r}; expected one of {sorted(STYLE_ALIASES)}")
    return STYLE_ALIASES[style]


def resolve_category(obj: str) -> str:
    if obj not in OBJECT_CATEGORY:
        raise ValueError(f"unknown object/category {obj!r}; expected one of {sorted(OBJECT_CATEGORY)}")
    return OBJECT_CATEGORY[obj]


def prior_clip(category: str, prefer_real: bool = True):
    """(clip, object asset, source) of the HOI prior for `category`."""
    from hoijax.assets.objects import load_object
    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.procedural import procedural_prior

    cat = CATEGORY[category]
    if prefer_real and category in REAL_PRIOR:
        try:
            from hoijax.data.omomo import clip_names, load_clips

            if REAL_PRIOR[category] in clip_names():
                obj = load_object(cat.object_name)
                if obj.source != "procedural":
                    return load_clips([REAL_PRIOR[category]])[0], obj, f"omomo:{REAL_PRIOR[category]}"
            else:  # a data root without the named clip: say so rather than change the prior silently
                warnings.warn(f"OMOMO clip {REAL_PRIOR[category]!r} not in the data root; "
                              f"{category} uses its procedural prior", stacklevel=2)
        except FileNotFoundError:
            pass
    obj = load_object(cat.object_name, procedural=True)
    return procedural_prior(category, fitted_skeleton(), obj.extents, obj=obj), obj, f"procedural:{category}"


def plan_clip(plan, name: str, text: str, object_name: str):
    """One Plan (numpy leaves) as a MotionClip (hand contact flags on the hand bodies)."""
    from hoijax.data.clip import from_arrays
    from hoijax.planning.plan import HAND_BODY_IDS

    T = plan.root_pos.shape[0]
    bc = np.zeros((T, 52), bool)
    for i, s in enumerate("LR"):
        bc[:, HAND_BODY_IDS[s]] = np.asarray(plan.hand_contact)[:, i:i + 1]
    return from_arrays(name, 30.0, plan.root_pos, plan.root_quat, plan.dof, text=text, object_name=object_name,
                       object_pos=plan.object_pos, object_quat=plan.object_quat, body_contact=bc,
                       object_contact=np.asarray(plan.hand_contact).any(-1))


@dataclasses.dataclass(frozen=True)
class PlanRequest:
    style: str = "jump"
    obj: str = "largetable"
    n: int = 8
    seed: int = 0
    respace: int | None = 50
    guidance: float = 2.5
    inpaint_space: str = "x0"
    inpaint_from_t: int = 1000  # SamplingConfig.inpaint_from_t
    hold_from_t: int | None = None  # SamplingConfig.hold_from_t (None: as inpaint_from_t)
    baseline: bool = False  # the MDM baseline: no inpainting, no object
    out: Path | None = None
    checkpoint: Path = DEFAULT_CHECKPOINT
    render: bool = True
    prefer_real: bool = True


def run_plans(req: PlanRequest, log=print) -> Path:
    """Sample req.n plans and write them (npz, mcap, preview PNG) plus metrics.json; returns the folder."""
    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.clip import kinematics
    from hoijax.eval.plan_metrics import plan_metrics
    from hoijax.planning.plan import SamplingConfig, make_planner, prepare_prior
    from hoijax.planning.text import EmbeddingCache, load_text_encoder
    from hoijax.planning.train import load_planner
    from hoijax.viz.mcap_log import write_motion_mcap

    style = resolve_style(req.style)
    if req.n < 1:
        raise ValueError(f"N must be >= 1, got {req.n}")
    category = resolve_category(req.obj)
    cat = CATEGORY[category]
    cfg, params, norm = load_planner(req.checkpoint)
    skel = fitted_skeleton()
    clip, obj, source = prior_clip(category, req.prefer_real)
    prior = prepare_prior(clip, skel.offsets, obj.surface_points, cfg.window, hands=cat.hands)
    text = style_prompt(style, None if req.baseline else category)
    emb = jp.asarray(EmbeddingCache(load_text_encoder())([text])[0])
    sampling = SamplingConfig(req.respace, req.guidance, req.inpaint_space, inpaint=not req.baseline,
                              inpaint_from_t=req.inpaint_from_t, hold_from_t=req.hold_from_t)
    plan_fn = jax.vmap(make_planner(cfg, norm, skel.offsets, sampling), (None, None, None, 0))
    keys = jax.random.split(jax.random.PRNGKey(req.seed), req.n)
    t0 = time.perf_counter()
    plans = jax.block_until_ready(plan_fn(params, prior, emb, keys))
    sample_s = time.perf_counter() - t0
    out = req.out or Path("runs/plans") / f"{style}_{category}{'_mdm' if req.baseline else ''}"
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for i in range(req.n):
        p = jax.tree.map(lambda a, i=i: np.asarray(a[i]), plans)
        name = f"plan_{i:02d}"
        savez(out / f"{name}.npz", root_pos=p.root_pos, root_quat=p.root_quat, dof=p.dof, object_pos=p.object_pos,
               object_quat=p.object_quat, hand_contact=p.hand_contact, foot_contact=p.foot_contact,
               n_onset=p.n_onset, fps=np.float32(30.0), text=np.array(text), category=np.array(category),
               object_name=np.array(cat.object_name), prior=np.array(source), seed=np.int64(req.seed))
        mclip = plan_clip(p, name, text, cat.object_name)
        kin = kinematics(mclip, skel.offsets)
        write_motion_mcap(out / f"{name}.mcap", 30.0, kin.body_pos, kin.body_quat,
                          None if req.baseline else p.object_pos, None if req.baseline else p.object_quat,
                          p.hand_contact, p.foot_contact, int(p.n_onset))
        row = {"plan": name}
        if not req.baseline:
            row.update(plan_metrics(mclip, skel.offsets, obj.surface_points, int(p.n_onset), hands=cat.hands))
        rows.append(row)
        if req.render and i == 0:
            _preview(out / f"{name}.png", mclip, None if req.baseline else obj)
    summary = {"style": style, "category": category, "text": text, "prior": source, "n": req.n,
               "seed": req.seed, "respace": req.respace, "guidance": req.guidance, "baseline": req.baseline,
               "inpaint_space": req.inpaint_space, "inpaint_from_t": req.inpaint_from_t,
               "hold_from_t": req.inpaint_from_t if req.hold_from_t is None else req.hold_from_t,
               "sample_s_incl_compile": round(sample_s, 2),
               "backend": jax.default_backend(), "checkpoint": str(req.checkpoint), "plans": rows}
    write_bytes(out / "metrics.json", json.dumps(summary, indent=1, default=float).encode())
    log(f"{req.n} plans ({text!r}, prior {source}) -> {out}")
    return out


def _preview(path: Path, clip, obj, frames: int = 8) -> None:
    """A PNG strip of `frames` evenly spaced frames of the plan (with its object)."""
    from hoijax.assets.scene import build_model
    from hoijax.viz.render import render_frames, save_strip

    m = build_model(None if obj is None else obj.name, obj=obj)
    idx = np.linspace(0, clip.num_frames - 1, frames).astype(int)
    q = [np.asarray(clip.root_pos), np.asarray(clip.root_quat), np.asarray(clip.dof)]
    if obj is not None:
        q += [np.asarray(clip.object_pos), np.asarray(clip.object_quat)]
    qpos = np.concatenate(q, 1)[idx]
    if qpos.shape[1] != m.nq:
        raise ValueError(f"preview: qpos has {qpos.shape[1]} entries, the model {m.nq}")
    save_strip(render_frames(m, qpos, size=(240, 320)), str(path))
