"""experiments/gpu_session.sh packs a run's newest consistent checkpoint into $OUT (no GPU needed)."""

import os
import subprocess
import tarfile
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "experiments" / "gpu_session.sh"


def _run_dir(root: Path) -> Path:
    run = root / "runs" / "expert_full"
    run.mkdir(parents=True)
    (run / "weights.g3-0.msgpack").write_bytes(os.urandom(40_000))
    (run / "weights.g4-0.msgpack").write_bytes(b"the next save, not finished: its index is not written yet")
    (run / "config.json").write_text("{}")
    (run / "log.jsonl").write_text('{"update": 1}\n')
    (run / "clip_sampling.json").write_text('{"hazard": [0.1]}')  # failure-sampling hazards
    (run / "ppo.g3-0.msgpack").write_bytes(b"optimizer state: not packed")
    (run / "weights.index.json").write_text('{"shards": ["weights.g3-0.msgpack"], "generation": 3, "meta": {}}')
    return run


def _pack(root: Path, **env) -> subprocess.CompletedProcess:
    out = root / "out"
    out.mkdir(exist_ok=True)
    return subprocess.run(["bash", str(SCRIPT), "wait", "0"], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "HOIJAX_RUNS": str(root / "runs"), "OUT": str(out),
                               "RUNS": "expert_full", **env})


def _unpacked(root: Path) -> dict[str, bytes]:
    pieces = sorted((root / "out").glob("weights.tar.*"))
    if not pieces:
        return {}
    whole = root / "whole.tar"
    whole.write_bytes(b"".join(p.read_bytes() for p in pieces))
    with tarfile.open(whole) as t:
        return {m.name: t.extractfile(m).read() for m in t.getmembers() if m.isfile()}


def test_pack_returns_the_weights_checkpoint(tmp_path):
    run = _run_dir(tmp_path)
    r = _pack(tmp_path)
    assert r.returncode == 0, r.stderr
    got = _unpacked(tmp_path)
    assert got["expert_full/weights.g3-0.msgpack"] == (run / "weights.g3-0.msgpack").read_bytes()
    assert {"expert_full/weights.index.json", "expert_full/config.json", "expert_full/log.jsonl",
            "expert_full/clip_sampling.json"} <= set(got)
    assert "expert_full/weights.g4-0.msgpack" not in got  # a shard no index names yet
    assert "expert_full/ppo.g3-0.msgpack" not in got  # the optimizer state stays on the device
    assert (tmp_path / "out" / "logs.tgz").exists()


def test_pack_skips_a_checkpoint_whose_shard_is_gone(tmp_path):
    """A shard the index names that is missing (a newer save removed it mid-copy) is no checkpoint."""
    run = _run_dir(tmp_path)
    (run / "weights.g3-0.msgpack").unlink()
    r = _pack(tmp_path, SNAP_TRIES="1")
    assert r.returncode == 0, r.stderr
    assert "no consistent checkpoint" in r.stdout and _unpacked(tmp_path) == {}


def test_halt_stops_a_trainer_and_clears_its_stop_file(tmp_path):
    """`halt RUN` touches RUN/STOP, waits until the trainer (found by its --run-dir) has exited, then
    removes STOP so a later `start` resumes it; the calling shell survives (no self-matching pkill)."""
    import sys
    import time

    run = tmp_path / "runs" / "planner"
    run.mkdir(parents=True)
    trainer = subprocess.Popen([sys.executable, "-c",
                                "import pathlib, sys, time\n"
                                "d = pathlib.Path(sys.argv[2])\n"
                                "while not (d / 'STOP').exists(): time.sleep(0.1)\n"
                                "time.sleep(0.5); (d / 'saved').write_text('step 9')\n",
                                "--run-dir", str(run), "--minutes", "60"])
    time.sleep(0.5)
    assert trainer.poll() is None
    r = subprocess.run(["bash", str(SCRIPT), "halt", "planner"], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "HOIJAX_RUNS": str(tmp_path / "runs"), "OUT": str(tmp_path / "out")})
    assert r.returncode == 0, r.stderr
    assert "halted: planner" in r.stdout
    assert trainer.poll() == 0 and (run / "saved").read_text() == "step 9"  # returned after it saved + exited
    assert not (run / "STOP").exists()


def test_pack_keeps_within_what_a_call_returns(tmp_path):
    """Runs are packed in the order given while their snapshots fit PACK_MAX_MB; the rest are named, not cut off
    (session 34: three runs' 75 MB lost the last piece of the third)."""
    for name in ("hoi_a", "hoi_b", "expert_full"):
        run = tmp_path / "runs" / name
        run.mkdir(parents=True)
        (run / "weights.g1-0.msgpack").write_bytes(os.urandom(1_500_000))  # 1.4 MiB: counted as 2
        index = '{"shards": ["weights.g1-0.msgpack"], "generation": 1, "meta": {}}'
        (run / "weights.index.json").write_text(index)
    r = _pack(tmp_path, RUNS="hoi_a hoi_b expert_full", PACK_MAX_MB="4")
    assert r.returncode == 0, r.stderr
    assert {n.split("/")[0] for n in _unpacked(tmp_path)} == {"hoi_a", "hoi_b"}
    assert "expert_full: not packed" in r.stdout


def test_an_ab_arm_shares_its_objects_pack_and_adds_its_own_options(tmp_path):
    """RUNS hoi_<object>.<tag>: the arm trains on hoi_<object>'s pack plus HOI_ARGS_<tag>; the plain run not."""
    (tmp_path / ".devcarry" / "expert").mkdir(parents=True)
    (tmp_path / ".devcarry" / "expert" / "hoi_smallbox.npz").write_bytes(b"")
    r = subprocess.run(["bash", str(SCRIPT), "plan"], capture_output=True, text=True, timeout=60, cwd=tmp_path,
                       env={**os.environ, "HOIJAX_RUNS": str(tmp_path / "runs"), "OUT": str(tmp_path / "out"),
                            "RUNS": "hoi_smallbox hoi_smallbox.ts hoi_smallbox.a-b hoi_largetable",
                            "HOI_ARGS_ts": "--time-sampling 0.5"})
    assert r.returncode == 0, r.stderr
    lines = {ln.split(": ", 1)[0]: ln.split(": ", 1)[1] for ln in r.stdout.splitlines() if ": " in ln}
    plain, arm = lines["hoi_smallbox"].split(), lines["hoi_smallbox.ts"].split()
    for cmd, run in ((plain, "hoi_smallbox"), (arm, "hoi_smallbox.ts")):
        assert cmd[cmd.index("--object") + 1] == "smallbox"
        assert cmd[cmd.index("--pack") + 1] == ".devcarry/expert/hoi_smallbox.npz"
        assert cmd[cmd.index("--run-dir") + 1] == str(tmp_path / "runs" / run)
    assert arm[-2:] == ["--time-sampling", "0.5"] and "--time-sampling" not in plain
    assert lines["hoi_largetable"].startswith("no .devcarry/expert/hoi_largetable.npz carried")  # not launched
    assert lines["hoi_smallbox.a-b"].startswith("arm tag 'a-b' must be")
