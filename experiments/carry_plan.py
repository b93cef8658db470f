"""Which paths each lent-GPU setup call carries: the fewest calls within the device tool's limits.

A `run` call carries the working tree (tracked and untracked-not-ignored files) plus at most 8 named paths, 64 MiB
in all. This packs the pieces a session's setup needs (by default the MuJoCo Warp pieces, the compile caches, both
wheel sets and any `.devcarry/resume/<run>`) into as few calls as fit beside the tree as it is now, and prints each
call's `carry` list (session 48: with the checkpoints set aside, `experiments/checkpoints_aside.sh out`, two calls
carry what took sixteen):

    python experiments/carry_plan.py [--extra .devcarry/resume/expert_full] [--json]
"""

from __future__ import annotations

import argparse
import glob
import json
import subprocess
from pathlib import Path

LIMIT_BYTES = 64 * 2**20  # the device tool's carry limit, the tree included
MAX_PATHS = 8  # paths one call may name in `carry`
DEFAULT_PIECES = (".devcarry/warp_part*", ".devcarry/cache_part*", ".whl_mujoco", ".whl", ".devcarry/resume/*")


def path_bytes(p: Path) -> int:
    """Bytes under p (a file or a folder), as the carry counts them."""
    if p.is_file():
        return p.stat().st_size
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())


def tree_bytes(repo: Path) -> int:
    """Bytes of what every call carries anyway: tracked files present on disk and untracked files not ignored."""
    out = subprocess.run(["git", "-C", str(repo), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                         capture_output=True, check=True).stdout
    files = {repo / f for f in out.decode().split("\0") if f}
    return sum(f.stat().st_size for f in files if f.is_file())


def plan_calls(sizes: dict[str, int], room: int, max_paths: int = MAX_PATHS) -> list[list[str]]:
    """Pack {path: bytes} into calls of at most `room` bytes and `max_paths` paths: first fit, largest first.
    Within a call the paths keep the order given (warp_part1 before warp_part2)."""
    too_big = [p for p, b in sizes.items() if b > room]
    if too_big:
        raise ValueError(f"{too_big[0]} ({sizes[too_big[0]] / 1e6:.1f} MB) does not fit beside the tree "
                         f"({room / 1e6:.1f} MB left a call); set the checkpoints aside or cut it smaller")
    calls: list[list[str]] = []
    used: list[int] = []
    for p in sorted(sizes, key=lambda q: -sizes[q]):
        for i, call in enumerate(calls):
            if used[i] + sizes[p] <= room and len(call) < max_paths:
                call.append(p)
                used[i] += sizes[p]
                break
        else:
            calls.append([p])
            used.append(sizes[p])
    order = {p: i for i, p in enumerate(sizes)}
    return [sorted(c, key=order.__getitem__) for c in calls]


def _natural(p: str):
    """warp_part2 before warp_part10."""
    head = p.rstrip("0123456789")
    tail = p[len(head):]
    return (head, int(tail) if tail else -1)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repo", type=Path, default=Path(__file__).resolve().parents[1])
    ap.add_argument("--pieces", nargs="*", default=list(DEFAULT_PIECES), help="globs, relative to the repo")
    ap.add_argument("--extra", nargs="*", default=[], help="more paths to carry in the setup calls")
    ap.add_argument("--limit-mib", type=float, default=LIMIT_BYTES / 2**20)
    ap.add_argument("--json", action="store_true", help="print the calls as one JSON list of carry lists")
    a = ap.parse_args(argv)
    repo = a.repo
    paths = [p for g in a.pieces for p in sorted(glob.glob(g, root_dir=repo), key=_natural)] + list(a.extra)
    missing = [p for p in paths if not (repo / p).exists()]
    if missing:
        raise SystemExit(f"carry_plan: no such path: {missing[0]}")
    sizes = {p: path_bytes(repo / p) for p in dict.fromkeys(paths)}
    tree = tree_bytes(repo)
    room = int(a.limit_mib * 2**20) - tree
    try:
        calls = plan_calls(sizes, room)
    except ValueError as e:
        raise SystemExit(f"carry_plan: {e}") from None
    if a.json:
        print(json.dumps(calls))
        return
    print(f"tree {tree / 1e6:.1f} MB; {room / 1e6:.1f} MB left a call; {len(calls)} call(s):")
    for c in calls:
        print(f"  {sum(sizes[p] for p in c) / 1e6:5.1f} MB  {json.dumps(c)}")


if __name__ == "__main__":
    main()
