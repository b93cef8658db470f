"""Retargeting quality per source (one or more clips each) and side-by-side PNG strips.

    python experiments/retarget_report.py [--render]

Prints one JSON line per clip: IK joint error (BVH sources), stance-frame sole height, root flips,
angles outside range. With --render, writes runs/retarget/<clip>.png via `hoijax render`.
"""

from __future__ import annotations

import argparse
import json

from hoijax.assets.reference import data_root
from hoijax.body.skeleton import fitted_skeleton, load_table
from hoijax.data import retarget
from hoijax.data.deepmimic import load_deepmimic
from hoijax.data.mocap import bandai_text, load_bvh_clip

BVH = ["bandai/dataset-1_run_normal_001", "bandai/dataset-1_kick_normal_001",
       "bandai/dataset-1_dance-short_normal_001", "bandai2/dataset-2_run_active_001", "cmu/cmu_131_03_hop",
       "cmu/cmu_05_17_dance_grand_jete",
       "cmu/sfu_0005_2FeetJump001", "cmu/cmu_01_01_forward_jumps"]
DEEPMIMIC = [("run", 3), ("jump", 2), ("walk", 2), ("kick", 1), ("spinkick", 1), ("dance_a", 1)]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--render", action="store_true")
    a = p.parse_args()
    skel, geoms = fitted_skeleton(), load_table()["geoms"]
    for name, cycles in DEEPMIMIC:
        c = load_deepmimic(name, skel.offsets, geoms, cycles=cycles)
        print(json.dumps({"source": "deepmimic", **retarget.quality_report(c, skel.offsets, geoms)}), flush=True)
    for rel in BVH:
        path = data_root() / f"{rel}.bvh"
        c, rep = load_bvh_clip(path, skel.offsets, geoms, text=bandai_text(path), max_seconds=10)
        q = retarget.quality_report(c, skel.offsets, geoms)
        print(json.dumps({"source": rel.split("/")[0], **rep, **q}), flush=True)
    if a.render:
        from hoijax.cli import main as cli

        cli(["render", "deepmimic_jump", "--out", "runs/retarget/deepmimic_jump.png"])
        for rel in ("bandai/dataset-1_run_normal_001", "bandai2/dataset-2_run_active_001", "cmu/cmu_131_03_hop",
                    "cmu/sfu_0005_2FeetJump001", "cmu/cmu_01_01_forward_jumps"):
            stem = rel.split("/")[1]
            cli(["render", stem, "--source", "--width", "300", "--out", f"runs/retarget/{stem}.png"])


if __name__ == "__main__":
    main()
