"""Stance feet that slide along the floor in the full-body references, and what removing the slide does.

A foot whose lowest sole point is on the floor (within `--contact` m) in two frames in a row carries weight; if
that point moves along the floor meanwhile, the body would have to skate, which no friction of the simulated
floor allows. This lists, per clip, the frames where a stance foot's contact point slides faster than 1 m/s,
next to the expert's result on the clip (eval-expert --json), and with `--unslide` plays the expert in MuJoCo C
on the clips with the slide taken out of the root (`unslide`: each frame, the whole body moves back by the mean
slide of its stance feet), against the clips as they are:

    python experiments/stance_slip.py --corpus .devcarry/planner/corpus.npz --eval E.json [--unslide] [--json F]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hoijax.atomic import write_bytes
from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.skeleton import fitted_skeleton, load_table
from hoijax.data import retarget
from hoijax.data.clip import kinematics
from hoijax.train.expert import clips_from_corpus, clips_named

SIDES = ("L", "R")
FAST = 1.0  # m/s: a slide no stance foot makes


def contact_slides(clip, offsets, table_geoms, contact: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """(T-1, 2, 2) horizontal displacement of each foot's lowest sole point from frame t to t+1 (L, R), and
    (T-1, 2) whether that point is within `contact` m of the floor in both frames."""
    kin = kinematics(clip, offsets)
    P, Q = np.asarray(kin.body_pos, np.float64), np.asarray(kin.body_quat, np.float64)
    soles = retarget.sole_points(table_geoms)
    disp, on = [], []
    for side in SIDES:
        pts = []
        for b, local in soles.items():
            if names.BODY_NAMES[b].startswith(side):
                R = np.asarray(rot.quat_to_mat(Q[:, b]))
                pts.append(P[:, b, None, :] + np.einsum("tij,pj->tpi", R, local))
        C = np.concatenate(pts, 1)  # (T, 8, 3): the corners of the foot's two boxes
        k = C[:-1, :, 2].argmin(-1)
        t = np.arange(len(k))
        a, b = C[t, k], C[t + 1, k]  # the same corner in both frames
        disp.append((b - a)[:, :2])
        on.append((a[:, 2] <= contact) & (b[:, 2] <= contact))
    return np.stack(disp, 1), np.stack(on, 1)


def unslide(clip, offsets, table_geoms, contact: float = 0.01):
    """The clip with its stance feet's slide taken out of the root: each frame the body moves back by the mean
    horizontal slide of the feet on the floor (none when neither is), accumulated over the clip."""
    disp, on = contact_slides(clip, offsets, table_geoms, contact)
    n = on.sum(1, keepdims=True)
    step = -np.where(n > 0, (disp * on[..., None]).sum(1) / np.maximum(n, 1), 0.0)  # (T-1, 2)
    shift = np.concatenate([np.zeros((1, 2)), np.cumsum(step, 0)])
    pos = np.asarray(clip.root_pos, np.float64).copy()
    pos[:, :2] += shift
    return clip.replace(root_pos=pos.astype(np.float32))


def slip_frames(clip, offsets, table_geoms, contact: float = 0.01) -> np.ndarray:
    """Frames t where a stance foot's contact point slides faster than FAST m/s between t and t+1."""
    disp, on = contact_slides(clip, offsets, table_geoms, contact)
    fast = (np.linalg.norm(disp, axis=-1) * clip.fps > FAST) & on
    return np.nonzero(fast.any(1))[0]


def play(clips, checkpoint: Path | None) -> dict:
    """The full-body expert on `clips` in MuJoCo C (rigid hands, PHC rule): name -> (success, seconds)."""
    from hoijax.data.library import build_library
    from hoijax.eval.imitation import evaluate_clip, policy_controller
    from hoijax.experts.shipped import default_checkpoint, load_expert
    from hoijax.train.expert import make_env

    offsets = fitted_skeleton().offsets
    pcfg, policy, norm, manifest = load_expert(checkpoint or default_checkpoint("full_body", None))
    env = make_env(build_library(clips[:1], offsets), "rigid", manifest.get("action", "absolute"))
    ctl = policy_controller(env, pcfg, policy, norm)
    out = {}
    for c in clips:
        r = evaluate_clip(env.mj_model, c, offsets, ctl, env.n_substeps)
        out[c.name] = (bool(r.success), round(float(r.duration_s), 3))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--corpus", type=Path, required=True)
    ap.add_argument("--eval", type=Path, default=None, help="eval-expert --json output on the same clips")
    ap.add_argument("--include", default="", help="name parts, as train_expert.py --clips")
    ap.add_argument("--contact", type=float, default=0.01, help="a sole point this close to the floor stands (m)")
    ap.add_argument("--unslide", action="store_true", help="play the expert with and without the slide")
    ap.add_argument("--checkpoint", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    offsets, table = fitted_skeleton().offsets, load_table()
    ev = {c["clip"]: c for c in json.loads(args.eval.read_text())["per_clip"]} if args.eval else {}
    clips = clips_named(clips_from_corpus(args.corpus), args.include)
    if ev:
        clips = [c for c in clips if c.name in ev]
    report = {}
    for c in clips:
        f = slip_frames(c, offsets, table["geoms"], args.contact)
        e = ev.get(c.name)
        report[c.name] = {"frames": c.num_frames, "slip_frames": int(len(f)), "first_slips": f[:8].tolist(),
                          **({"success": e["success"], "duration_s": e["duration_s"]} if e else {})}
    if args.unslide:
        fixed = [unslide(c, offsets, table["geoms"], args.contact) for c in clips]
        before, after = play(clips, args.checkpoint), play(fixed, args.checkpoint)
        for c in clips:
            report[c.name] |= {"as_is": before[c.name], "unslid": after[c.name]}
    for n, r in sorted(report.items(), key=lambda kv: -kv[1]["slip_frames"] / kv[1]["frames"]):
        print(n, json.dumps(r))
    if ev:
        share = lambda ok: np.mean([r["slip_frames"] / r["frames"] for r in report.values() if r["success"] == ok])
        print(f"slipping share of frames: clips it completes {share(True):.3f}, clips it fails {share(False):.3f}")
    if args.unslide:
        for k in ("as_is", "unslid"):
            print(k, sum(r[k][0] for r in report.values()), "/", len(report))
    if args.json:
        write_bytes(args.json, json.dumps(report, indent=1).encode())


if __name__ == "__main__":
    main()
