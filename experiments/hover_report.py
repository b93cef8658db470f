"""Airborne stretches of a corpus's dynamic clips against free fall: which ones hover (docs/DATA.md, session 42).

For every clip, the stretches with nothing on the floor (`retarget.airborne_runs`), their length, height and the
RMS distance of the centre of mass from its best free-fall parabola (`retarget.free_fall_residual`); a stretch over
`retarget.HOVER_RESIDUAL` inside the clip is one `retarget.ground_hover` lowers. On a corpus of loader version 8
or later none should be left but OMOMO's (not settled):

    python experiments/hover_report.py --corpus .devcarry/planner/corpus.npz [--include kick,dance] [--json F]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hoijax.atomic import write_bytes
from hoijax.body.skeleton import fitted_skeleton, load_table
from hoijax.data import retarget
from hoijax.data.clip import kinematics
from hoijax.train.expert import clips_from_corpus, clips_named


def airborne_stretches(clip, offsets, table) -> list[dict]:
    """A record per airborne stretch of `clip` (HOVER_MIN_FRAMES or longer): frames, seconds, height, residual."""
    kin = kinematics(clip, offsets)
    P = np.asarray(kin.body_pos, np.float64)
    z = retarget.lowest_point_height(P, kin.body_quat, table["geoms"])
    com = retarget.com_height(P, kin.body_quat, table["geoms"], table["body_mass"])
    out = []
    for a, b in retarget.airborne_runs(z):
        if b - a < retarget.HOVER_MIN_FRAMES:
            continue
        res = retarget.free_fall_residual(com, clip.fps, a, b)
        at_end = a == 0 or b == clip.num_frames
        out.append({"frames": [a, b], "seconds": round((b - a) / clip.fps, 3),
                    "height_m": round(float(z[a:b].max()), 3), "free_fall_residual_m": round(res, 4),
                    "at_clip_end": at_end, "hovers": bool(res > retarget.HOVER_RESIDUAL and not at_end)})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--corpus", type=Path, required=True)
    ap.add_argument("--split", default="train")
    ap.add_argument("--include", default="", help="name parts, as train_expert.py --clips")
    ap.add_argument("--json", type=Path, default=None, help="write every clip's stretches here")
    args = ap.parse_args()
    clips = clips_named(clips_from_corpus(args.corpus, split=args.split), args.include)
    offsets, table = fitted_skeleton().offsets, load_table()
    report = {c.name: airborne_stretches(c, offsets, table) for c in clips}
    flights = [s for ss in report.values() for s in ss if not s["hovers"] and not s["at_clip_end"]]
    hovers = {n: [s for s in ss if s["hovers"]] for n, ss in report.items()}
    for n, ss in hovers.items():
        for s in ss:
            print(f"{n}: frames {s['frames'][0]}-{s['frames'][1]} ({s['seconds']} s), up to "
                  f"{100 * s['height_m']:.0f} cm, free-fall residual {100 * s['free_fall_residual_m']:.1f} cm")
    worst = max((s["free_fall_residual_m"] for s in flights), default=0.0)
    n_hover, n_clips = sum(map(len, hovers.values())), sum(map(bool, hovers.values()))
    print(f"{len(clips)} clips: {n_hover} hovering stretches in {n_clips} clips; {len(flights)} flights, the "
          f"worst {100 * worst:.1f} cm from free fall")
    if args.json:
        write_bytes(args.json, json.dumps(report, indent=1).encode())


if __name__ == "__main__":
    main()
