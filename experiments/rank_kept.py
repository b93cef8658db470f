"""Rank a run's kept snapshots (train_expert.py --keep-every) by eval-expert on the clips it trained on.

Each new full-body checkpoint of sessions 43-45 also lost a training clip the one before completed, and the
held-out run swings from one to the next (docs/EXPERTS.md, session 45), so a session that brings back several
snapshots (gpu_session.sh with KEPT=N) can ship the best of them rather than whichever came last. Each
snapshot, and the run's newest weights, is exported into <snapshot>/export (the shipped layout) and evaluated
there; the table is sorted by successes, then MPJPE:

    python experiments/rank_kept.py --run-dir runs/s46/expert_full --corpus .devcarry/planner/corpus.npz \
        --card "NVIDIA H100 (MuJoCo Warp)" [--json ranked.json] [-- more eval-expert options, e.g. --backend warp]

The ranking uses the training clips; judge the chosen one on the held-out split too before shipping it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from hoijax.atomic import write_bytes
from hoijax.experts.shipped import export_expert

EVAL_FILE = "eval_trained_clips.json"


def _updates(d: Path) -> int:
    return int(json.loads((d / "weights.index.json").read_text())["meta"]["updates"])


def snapshots(run_dir: Path) -> list[Path]:
    """The run's finished kept snapshots, oldest first, then the run dir itself (its newest weights) unless the
    last snapshot already is that update."""
    kept = sorted(d for d in (run_dir / "kept").glob("update_*") if d.is_dir() and not d.name.endswith(".tmp"))
    if not (run_dir / "weights.index.json").exists() or (kept and _updates(kept[-1]) == _updates(run_dir)):
        return kept
    return [*kept, run_dir]


def rank(results: list[dict]) -> list[dict]:
    """Most clips completed first; ties go to the lower MPJPE."""
    return sorted(results, key=lambda r: (-round(r["success_rate"] * r["clips"]), r["mpjpe_mm"]))


def evaluate(snap: Path, source: list[str], card: str, extra: list[str]) -> dict:
    """Export `snap` into snap/export (once) and evaluate it there on the clips of `source` (eval-expert's --corpus
    or --pack) that it trained on; the eval is cached in snap/EVAL_FILE."""
    cached = snap / EVAL_FILE
    if cached.exists():
        return json.loads(cached.read_text())
    out = snap / "export"
    if not (out / "manifest.json").exists():
        export_expert(snap, out, card)
    cmd = [sys.executable, "-m", "hoijax.cli", "eval-expert", "--expert", "full_body", "--backend", "c",
           "--hands", "rigid", *source, "--trained-clips", "--json", "--checkpoint", str(out),
           *extra]
    r = subprocess.run(cmd, check=True, capture_output=True, text=True)
    result = json.loads(r.stdout)
    write_bytes(cached, json.dumps(result).encode())
    return result


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run-dir", type=Path, required=True)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--corpus", type=Path, help="the clips: a planner corpus pack (its training split)")
    src.add_argument("--pack", type=Path, help="the clips: a clip pack")
    p.add_argument("--card", required=True, help="the machine that trained the run (export's --card)")
    p.add_argument("--json", type=Path, default=None, help="write the ranked table here")
    p.add_argument("extra", nargs="*", help="more eval-expert options, after --")
    a = p.parse_args(argv)
    source = ["--corpus", str(a.corpus)] if a.corpus else ["--pack", str(a.pack)]
    snaps = snapshots(a.run_dir)
    if not snaps:
        raise SystemExit(f"{a.run_dir}: no kept snapshots and no weights checkpoint")
    rows = []
    for snap in snaps:
        res = evaluate(snap, source, a.card, a.extra)
        rows.append({"snapshot": str(snap), "ppo_updates": res["ppo_updates"], "clips": res["clips"],
                     "success_rate": res["success_rate"], "mpjpe_mm": res["mpjpe_mm"],
                     "failed": sorted(c["clip"] for c in res["per_clip"] if not c["success"])})
        print(f"update {res['ppo_updates']:>7}: {round(res['success_rate'] * res['clips'])} / {res['clips']}, "
              f"{res['mpjpe_mm']:.1f} mm", flush=True)
    ranked = rank(rows)
    print(f"best: update {ranked[0]['ppo_updates']} ({ranked[0]['snapshot']}/export)")
    if a.json:
        write_bytes(a.json, json.dumps(ranked, indent=1).encode())
    return 0


if __name__ == "__main__":
    sys.exit(main())
