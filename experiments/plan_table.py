"""Planning metrics (the paper's Table 1 columns) over the 4 styles x 5 interaction categories, plus the MDM
baseline (same model, no inpainting, no object) per style, from one planner checkpoint.

    python experiments/plan_table.py --checkpoint data/checkpoints/planner --n 8 --out runs/plan_table

Writes <out>/<style>_<category>[_mdm]/ (plans, metrics.json; see `hoijax plan`), <out>/table.json and
prints a markdown table of per-cell means. The MDM baseline has no object, so only its body metrics
(skate, float, jitter) are computed, on the plan's body alone.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

STYLES = ["run", "jump", "highkick", "dance"]
CATEGORIES = ["smallbox", "clothesstand_left", "clothesstand_right", "largetable_carry", "largetable_overhead"]
HOI_COLS = ["C_pct", "C_cons_cm", "Pene_obj_cm"]
BODY_COLS = ["Skate_mm", "Float_mm", "Jitter_pos"]
SIG_COLS = ["Speed_mps", "Pelvis_dz_cm", "Foot_max_cm"]  # plan_metrics.style_signature: does the style show?


def baseline_body_metrics(folder: Path, n_onset: int) -> list[dict]:
    """Skate / float / jitter of the MDM baseline's plans from frame n_onset on (the onset of the prior our
    plans of that style used), via plan_metrics with a stand-in object 100 m away (object columns dropped)."""
    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.clip import from_arrays
    from hoijax.eval.plan_metrics import plan_metrics

    offsets = fitted_skeleton().offsets
    far = np.zeros((1, 3), np.float32)
    rows = []
    for f in sorted(folder.glob("plan_*.npz")):
        with np.load(f) as z:
            T = len(z["root_pos"])
            clip = from_arrays(f.stem, 30.0, z["root_pos"], z["root_quat"], z["dof"], object_name="none",
                               object_pos=np.tile([100.0, 0.0, 0.0], (T, 1)),
                               object_quat=np.tile([1.0, 0, 0, 0], (T, 1)))
            m = plan_metrics(clip, offsets, far, n_onset, hands="LR")
        rows.append({"plan": f.stem, **{c: m[c] for c in BODY_COLS + SIG_COLS}})
    return rows


STYLE_CLIPS = {"run": "run", "jump": "jump", "highkick": "kick", "dance": "dance"}  # corpus name substrings


def mocap_signature(clips: list, style: str) -> dict:
    """The style signature of the corpus's own mocap of a style (whole clips, no object; `clips` from
    train.expert.clips_from_corpus): what the style's plans should look like after the onset."""
    import jax.numpy as jp

    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.clip import kinematics
    from hoijax.eval.plan_metrics import style_signature
    offsets = fitted_skeleton().offsets
    clips = [c for c in clips if STYLE_CLIPS[style] in c.name.lower()]
    sigs = [{k: float(v) for k, v in style_signature(jp.asarray(kinematics(c, offsets).body_pos, jp.float32),
                                                       c.fps).items()} for c in clips]
    return {"clips": len(clips), **{c: float(np.mean([g[c] for g in sigs])) for c in SIG_COLS}}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", type=Path, default=None)
    p.add_argument("--n", type=int, default=8)
    p.add_argument("--respace", type=int, default=50)
    p.add_argument("--out", type=Path, default=Path("runs/plan_table"))
    p.add_argument("--inpaint-from-t", type=int, default=1000,
                   help="eq. (1) acts at steps with t below this (1000: every step, the paper's)")
    p.add_argument("--hold-from-t", type=int, default=None,
                   help="the J_int hold of eq. (1) at steps with t below this; the prefix keeps --inpaint-from-t")
    p.add_argument("--styles", nargs="+", default=STYLES)
    p.add_argument("--categories", nargs="+", default=CATEGORIES)
    p.add_argument("--corpus", type=Path, default=None,
                   help="planner corpus pack: adds each style's mocap signature as a reference row")
    a = p.parse_args(argv)
    from hoijax.atomic import write_bytes
    from hoijax.planning.runner import DEFAULT_CHECKPOINT, PlanRequest, run_plans

    ckpt = a.checkpoint or DEFAULT_CHECKPOINT
    if a.corpus is not None:
        from hoijax.train.expert import clips_from_corpus

        mocap = clips_from_corpus(a.corpus)
    else:
        mocap = None
    table = []
    a.out.mkdir(parents=True, exist_ok=True)

    def save():  # after every cell, so a stopped run keeps what it measured
        write_bytes(a.out / "table.json", json.dumps({"checkpoint": str(ckpt), "n": a.n, "respace": a.respace,
                                                      "rows": table}, indent=1).encode())
    for style in a.styles:
        for cat in a.categories:
            out = run_plans(PlanRequest(style=style, obj=cat, n=a.n, respace=a.respace, checkpoint=ckpt,
                                        inpaint_from_t=a.inpaint_from_t, hold_from_t=a.hold_from_t,
                                        out=a.out / f"{style}_{cat}",
                                        render=cat == a.categories[0]))
            m = json.loads((out / "metrics.json").read_text())
            table.append({"style": style, "category": cat, "prior": m["prior"],
                          **{c: float(np.mean([r[c] for r in m["plans"]]))
                             for c in HOI_COLS + BODY_COLS + SIG_COLS}})
            save()
        out = run_plans(PlanRequest(style=style, obj=a.categories[0], n=a.n, respace=a.respace, checkpoint=ckpt,
                                    out=a.out / f"{style}_mdm", baseline=True, render=False))
        with np.load(a.out / f"{style}_{a.categories[0]}" / "plan_00.npz") as z:
            onset = int(z["n_onset"])
        rows = baseline_body_metrics(out, onset)
        table.append({"style": style, "category": "MDM baseline", "prior": "none",
                      **{c: float(np.mean([r[c] for r in rows])) for c in BODY_COLS + SIG_COLS}})
        if mocap is not None:
            ref = mocap_signature(mocap, style)
            table.append({"style": style, "category": f"mocap ({ref.pop('clips')} clips)", "prior": "-", **ref})
        save()
    cols = HOI_COLS + BODY_COLS + SIG_COLS
    print("| style | category | prior | " + " | ".join(cols) + " |")
    print("| --- | --- | --- | " + " | ".join("---" for _ in cols) + " |")
    for r in table:
        print(f"| {r['style']} | {r['category']} | {r['prior']} | "
              + " | ".join(f"{r[c]:.2f}" if c in r else "-" for c in cols) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
