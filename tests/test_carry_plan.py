"""experiments/carry_plan.py: setup pieces packed into the fewest device calls within the carry limits."""

import importlib.util
import json
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).parents[1] / "experiments" / "carry_plan.py"
spec = importlib.util.spec_from_file_location("carry_plan", SCRIPT)
carry_plan = importlib.util.module_from_spec(spec)
spec.loader.exec_module(carry_plan)


def test_pieces_fill_calls_within_room_and_path_count():
    # twelve 7-MB pieces, a 10-MB cache folder, 8- and 6-MB wheel sets, a 6-MB resume point beside a 1.4-MB tree:
    # 120 MB over calls of 65.7 MB and 8 paths must take 2 calls; beside a 55-MB tree, one or two per call
    sizes = {f"w{i}": 7_000_000 for i in range(1, 13)} | {"cache": 10_400_000, "whl_mujoco": 8_400_000,
                                                            "whl": 6_200_000, "resume": 5_800_000}
    calls = carry_plan.plan_calls(sizes, room=65_700_000)
    assert len(calls) == 2 and sorted(p for c in calls for p in c) == sorted(sizes)
    for c in calls:
        assert len(c) <= 8 and sum(sizes[p] for p in c) <= 65_700_000
        ws = [p for p in c if p.startswith("w") and p[1:].isdigit()]
        assert ws == sorted(ws, key=lambda p: int(p[1:]))  # a call keeps the given order
    assert len(carry_plan.plan_calls(sizes, room=12_000_000)) == 15  # only whl + resume pair up (12.0 MB)


def test_a_piece_larger_than_a_call_is_refused_by_name():
    with pytest.raises(ValueError, match="big.*does not fit"):
        carry_plan.plan_calls({"small": 10, "big": 100}, room=50)


def test_the_tree_counts_tracked_and_untracked_files_but_not_ignored_ones(tmp_path):
    git = lambda *a: subprocess.run(["git", "-C", str(tmp_path), *a], check=True, capture_output=True)
    git("init", "-q")
    (tmp_path / ".gitignore").write_text("ignored/\n")
    (tmp_path / "tracked.bin").write_bytes(b"t" * 1000)
    git("add", "tracked.bin", ".gitignore")
    (tmp_path / "untracked.bin").write_bytes(b"u" * 300)
    (tmp_path / "ignored").mkdir()
    (tmp_path / "ignored" / "big.bin").write_bytes(b"i" * 5000)
    assert carry_plan.tree_bytes(tmp_path) == 1000 + 300 + len("ignored/\n")


def test_cli_prints_one_carry_list_per_call(tmp_path, capsys):
    subprocess.run(["git", "-C", str(tmp_path), "init", "-q"], check=True)
    for i in (1, 2, 10):
        (tmp_path / ".devcarry" / f"warp_part{i}").mkdir(parents=True)
        (tmp_path / ".devcarry" / f"warp_part{i}" / "part").write_bytes(b"x" * 400)
    (tmp_path / ".gitignore").write_text(".devcarry/\n")
    carry_plan.main(["--repo", str(tmp_path), "--pieces", ".devcarry/warp_part*", "--limit-mib", "0.001",
                     "--json"])
    calls = json.loads(capsys.readouterr().out)
    # 1048 bytes a call less the 11-byte tree: two 400-byte pieces each, in natural order
    assert calls == [[".devcarry/warp_part1", ".devcarry/warp_part2"], [".devcarry/warp_part10"]]
