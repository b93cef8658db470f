"""experiments/gpu_session.sh packs a run's newest consistent checkpoint into $OUT (no GPU needed)."""

import os
import shutil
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


def _script(cwd: Path, root: Path, *args, **env) -> subprocess.CompletedProcess:
    cwd.mkdir(parents=True, exist_ok=True)
    return subprocess.run(["bash", str(SCRIPT), *args], capture_output=True, text=True, timeout=120, cwd=cwd,
                          env={**os.environ, "HOIJAX_RUNS": str(root / "runs"), "OUT": str(root / "out"),
                               "HOIJAX_PIECES": str(root / "device"), "HOIJAX_JAX_CACHE": str(cwd / "jaxcache"),
                               "WARP_CACHE_PATH": str(cwd / "warpcache"), "CACHE_PIECE": "4000",
                               "HOIJAX_SITE": str(root / "site"), **env})


def _wheel(folder: Path, name: str, version: str) -> Path:
    """A minimal real wheel of one empty package `name` (what pip needs: METADATA, WHEEL, RECORD)."""
    import zipfile

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}-{version}-py3-none-any.whl"
    info = f"{name}-{version}.dist-info"
    files = {f"{name}/__init__.py": "",
             f"{info}/METADATA": f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n",
             f"{info}/WHEEL": "Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: true\nTag: py3-none-any\n"}
    files[f"{info}/RECORD"] = "".join(f"{k},,\n" for k in files) + f"{info}/RECORD,,\n"
    with zipfile.ZipFile(path, "w") as z:
        for k, v in files.items():
            z.writestr(k, v)
    return path


def test_the_wheels_come_in_two_calls_and_install_once_both_have_come(tmp_path):
    """make gpu-wheels puts MuJoCo's wheel in .whl_mujoco (the tree and all wheels pass a call's 64 MiB): a
    warp-part call with it alone installs nothing, the next with .whl installs both; start without them refuses."""
    device = tmp_path / "device_tree"
    _wheel(device / ".whl_mujoco", "mujoco", "3.17.0")
    r = _script(device, tmp_path, "warp-part")
    assert r.returncode == 0, r.stdout + r.stderr
    assert not (tmp_path / "site" / "mujoco").exists()
    shutil.rmtree(device / ".whl_mujoco")
    _wheel(device / ".whl", "brax", "0.14.2")
    r = _script(device, tmp_path, "warp-part")
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "site" / "mujoco" / "__init__.py").exists() and (tmp_path / "site" / "brax").exists()
    bare = tmp_path / "bare"
    r = _script(bare, bare, "start", "10", RUNS="expert_full")
    assert r.returncode == 1 and "carry .whl_mujoco and .whl" in r.stdout


def test_compile_caches_come_back_in_pieces_and_install_once_all_have_come(tmp_path):
    """caches-out on one machine, caches-in here (one folder), one piece per warp-part call on a fresh one: the
    caches appear only when the last piece has come, byte for byte."""
    made = tmp_path / "made"
    files = {"jaxcache/jit_step-abc": os.urandom(9000), "warpcache/wp_kernels_1/k.cubin": os.urandom(5000)}
    for rel, data in files.items():
        (made / rel).parent.mkdir(parents=True, exist_ok=True)
        (made / rel).write_bytes(data)
    r = _script(made, tmp_path, "caches-out")
    assert r.returncode == 0, r.stdout + r.stderr
    assert len(list((tmp_path / "out").glob("caches.part.*"))) >= 2  # xz cannot shrink random bytes below 4000

    here = tmp_path / "here"
    r = _script(here, tmp_path, "caches-in", str(tmp_path / "out"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert [p.name for p in (here / ".devcarry").glob("cache_part*")] == ["cache_part1"]  # one path to carry
    folder = here / ".devcarry" / "cache_part1"
    parts = sorted(folder.glob("caches.part.*"))
    assert [p.name for p in parts] == sorted(p.name for p in (tmp_path / "out").glob("caches.part.*"))

    device = tmp_path / "device_tree"
    for i, part in enumerate(parts):  # a full tree leaves room for one piece a call: the pieces may come apart
        shutil.rmtree(device / ".devcarry", ignore_errors=True)
        (device / ".devcarry" / "cache_part1").mkdir(parents=True)
        for f in (part, folder / "caches.sha256"):
            shutil.copy(f, device / ".devcarry" / "cache_part1")
        assert not (device / "warpcache").exists()  # nothing unpacked before the last piece
        r = _script(device, tmp_path, "warp-part")
        assert r.returncode == 0, r.stdout + r.stderr
        assert ("compile caches installed" in r.stdout) == (i == len(parts) - 1)
    for rel, data in files.items():
        assert (device / rel).read_bytes() == data


def test_caches_in_refuses_pieces_that_do_not_match_their_checksum(tmp_path):
    made = tmp_path / "made"
    (made / "jaxcache").mkdir(parents=True)
    (made / "jaxcache" / "entry").write_bytes(os.urandom(6000))
    assert _script(made, tmp_path, "caches-out").returncode == 0
    piece = sorted((tmp_path / "out").glob("caches.part.*"))[0]
    piece.write_bytes(b"x" + piece.read_bytes()[1:])
    r = _script(tmp_path / "here", tmp_path, "caches-in", str(tmp_path / "out"))
    assert r.returncode != 0
    assert "do not match caches.sha256" in r.stdout
    assert not (tmp_path / "here" / ".devcarry").exists()


def test_caches_out_without_a_cache_says_so(tmp_path):
    r = _script(tmp_path / "bare", tmp_path, "caches-out")
    assert r.returncode != 0 and "nothing to bring back" in r.stdout


def test_the_last_call_brings_the_weights_and_with_caches_1_the_compile_caches(tmp_path):
    """CACHES=1 on a packing call: the run's weights and the caches' pieces both come back (a later session
    carries the pieces, so its first trainer loads Warp's kernels instead of building them); without it only
    the weights."""
    run = _run_dir(tmp_path)
    dev = tmp_path / "dev"
    (dev / "warpcache" / "wp_kernels_1").mkdir(parents=True)
    (dev / "warpcache" / "wp_kernels_1" / "k.cubin").write_bytes(os.urandom(3000))
    r = _script(dev, tmp_path, "wait", "0", RUNS="expert_full")
    assert r.returncode == 0, r.stdout + r.stderr
    assert not list((tmp_path / "out").glob("caches.part.*"))
    r = _script(dev, tmp_path, "wait", "0", RUNS="expert_full", CACHES="1")
    assert r.returncode == 0, r.stdout + r.stderr
    assert _unpacked(tmp_path)["expert_full/weights.g3-0.msgpack"] == (run / "weights.g3-0.msgpack").read_bytes()
    assert list((tmp_path / "out").glob("caches.part.*")) and (tmp_path / "out" / "caches.sha256").exists()


def test_a_wait_past_the_call_limit_is_refused_before_anything_runs(tmp_path):
    """`stop 735` once ran into the 600-s call limit and came back with nothing: such SECS are refused."""
    _run_dir(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    env = {**os.environ, "HOIJAX_RUNS": str(tmp_path / "runs"), "OUT": str(out), "RUNS": "expert_full"}
    for argv in (["stop", "735", "expert_full"], ["wait", "580"], ["start", "x"]):
        r = subprocess.run(["bash", str(SCRIPT), *argv], capture_output=True, text=True, timeout=60, env=env)
        assert r.returncode == 2, (argv, r.stdout, r.stderr)
        assert argv[1] in r.stdout
    assert not (tmp_path / "runs" / "expert_full" / "STOP").exists() and not list(out.iterdir())
    r = subprocess.run(["bash", str(SCRIPT), "wait", "0"], capture_output=True, text=True, timeout=120,
                       env={**env, "CALL_LIMIT": "600"})
    assert r.returncode == 0 and list(out.glob("weights.tar.*"))


def test_kept_snapshots_come_back_with_kept_n(tmp_path):
    """KEPT=2 packs the two newest finished kept snapshots (not one still being written), and none without it."""
    run = _run_dir(tmp_path)
    for n in (100, 200, 300):
        d = run / "kept" / f"update_{n:07d}"
        d.mkdir(parents=True)
        (d / "weights.index.json").write_text(f'{{"updates": {n}}}')
    (run / "kept" / "update_0000400.tmp").mkdir()
    assert _pack(tmp_path).returncode == 0
    assert not any(name.startswith("expert_full/kept/") for name in _unpacked(tmp_path))
    r = _pack(tmp_path, KEPT="2")
    assert r.returncode == 0, r.stderr
    got = _unpacked(tmp_path)
    kept = sorted({name.split("/")[2] for name in got if name.startswith("expert_full/kept/")})
    assert kept == ["update_0000200", "update_0000300"]
    assert got["expert_full/kept/update_0000300/weights.index.json"] == b'{"updates": 300}'
    assert "expert_full/weights.index.json" in got


def test_full_primitives_makes_the_full_body_run_a_composite(tmp_path):
    """FULL_PRIMITIVES: the composer's options after the run's own (argparse keeps the last --hidden, --lr), and
    FULL_ARGS after those; without it the run is the plain expert's."""
    def plan(**env):
        r = subprocess.run(["bash", str(SCRIPT), "plan"], capture_output=True, text=True, timeout=60, cwd=tmp_path,
                           env={**os.environ, "HOIJAX_RUNS": str(tmp_path / "runs"), "RUNS": "expert_full", **env})
        assert r.returncode == 0, r.stderr
        return next(ln for ln in r.stdout.splitlines() if ln.startswith("expert_full: ")).split()

    cmd = plan(FULL_PRIMITIVES="p0,p1", FULL_ARGS="--keep-every 300")
    i = cmd.index("--primitives")
    assert cmd[i:i + 8] == ["--primitives", "p0,p1", "--hidden", "512,256", "--lr", "2e-5",
                            "--kl-threshold", "0.01"]
    assert cmd[-2:] == ["--keep-every", "300"]
    assert "--primitives" not in plan() and plan()[plan().index("--hidden") + 1] == "512,512,256"
    # from a shipped composite (expert_full_body since session 47) the composer's rate and KL threshold come last;
    # a FULL_ARGS --init-from (a new primitive, from another) keeps the plain expert's
    ship = tmp_path / "data" / "checkpoints" / "expert_full_body"
    ship.mkdir(parents=True)
    (ship / "manifest.json").write_text('{"policy": {"num_primitives": 2}}')
    cmd = plan()
    assert cmd[cmd.index("--init-from") + 1] == "data/checkpoints/expert_full_body"
    assert cmd[-4:] == ["--lr", "2e-5", "--kl-threshold", "0.01"]
    cmd = plan(FULL_ARGS="--init-from data/checkpoints/expert_full_body_primitive1")
    assert cmd[-2:] == ["--init-from", "data/checkpoints/expert_full_body_primitive1"] and "2e-5" not in cmd
    (ship / "manifest.json").write_text('{"policy": {"hidden": [512, 512, 256]}}')
    assert "2e-5" not in plan()


def _aside_repo(tmp_path, folders: dict[str, bytes]):
    """A git checkout holding data/checkpoints/<name>/policy.msgpack for each folder, with checkpoints_aside.sh;
    returns (repo, the aside folder, run(*args) of the script)."""
    repo = tmp_path / "repo"
    (repo / "experiments").mkdir(parents=True)
    shutil.copy(SCRIPT.parent / "checkpoints_aside.sh", repo / "experiments")
    for n, b in folders.items():
        (repo / "data" / "checkpoints" / n).mkdir(parents=True)
        (repo / "data" / "checkpoints" / n / "policy.msgpack").write_bytes(b)
    for a in (["init", "-q"], ["add", "-A"]):
        subprocess.run(["git", "-C", str(repo), *a], capture_output=True, text=True, check=True)
    aside = tmp_path / "aside"
    run = lambda *a: subprocess.run(["bash", str(repo / "experiments" / "checkpoints_aside.sh"), *a],  # noqa: E731
                                    capture_output=True, text=True, env={**os.environ, "HOIJAX_ASIDE": str(aside)})
    return repo, aside, run


def test_checkpoints_aside_moves_them_out_of_the_carried_tree_and_back_unchanged(tmp_path):
    """checkpoints_aside.sh out: the tracked tree a device call carries loses the checkpoints; back: they return
    byte for byte; neither step overwrites anything."""
    weights = os.urandom(50_000)
    repo, aside, run = _aside_repo(tmp_path, {"expert": weights})
    ck = repo / "data" / "checkpoints" / "expert"
    r = run("out")
    assert r.returncode == 0, r.stdout + r.stderr
    assert not (repo / "data" / "checkpoints").exists() and (aside / "expert" / "policy.msgpack").exists()
    assert "aside:" in run("status").stdout
    assert run("out").returncode == 1  # nothing left to move, and the aside copy is not touched
    ck.mkdir(parents=True)  # e.g. restored by git meanwhile: the aside copy does not overwrite it
    r = run("back")
    assert r.returncode == 1 and "not overwriting" in r.stdout and (aside / "expert" / "policy.msgpack").exists()
    ck.rmdir()
    (repo / "data" / "checkpoints").rmdir()
    r = run("back")
    assert r.returncode == 0 and "unchanged" in r.stdout, r.stdout + r.stderr
    assert (ck / "policy.msgpack").read_bytes() == weights and not aside.exists()
    assert run("back").returncode == 1
    assert run("sideways").returncode == 2


def test_checkpoints_aside_keeps_the_named_folders_in_place(tmp_path):
    """checkpoints_aside.sh out NAME...: only the other folders leave the tree; back merges them in again."""
    blobs = {n: os.urandom(1000 + i) for i, n in enumerate(["expert_full_body", "expert_full_body_primitive0",
                                                            "expert_hoi_largetable", "planner"])}
    repo, aside, run = _aside_repo(tmp_path, blobs)
    root = repo / "data" / "checkpoints"
    r = run("out", "expert_full_body", "expert_full_bod")
    assert r.returncode == 2 and "no checkpoint folder 'expert_full_bod'" in r.stdout and not aside.exists()
    r = run("out", "expert_full_body", "expert_full_body_primitive0")
    assert r.returncode == 0, r.stdout + r.stderr
    assert sorted(p.name for p in root.iterdir()) == ["expert_full_body", "expert_full_body_primitive0"]
    assert sorted(p.name for p in aside.iterdir()) == ["expert_hoi_largetable", "planner"]
    assert "partly aside: 2 folder(s)" in run("status").stdout
    r = run("back")
    assert r.returncode == 0 and "unchanged" in r.stdout, r.stdout + r.stderr
    assert {n: (root / n / "policy.msgpack").read_bytes() for n in blobs} == blobs and not aside.exists()
    assert "in place" in run("status").stdout


def test_a_resume_point_carried_in_a_setup_call_seeds_the_run_at_start(tmp_path):
    """carry_plan.py may put .devcarry/resume/<run> in a setup call: warp-part keeps it outside the synced tree,
    and a later `start`, whose tree no longer holds it, still begins the run from it."""
    device = tmp_path / "device_tree"
    _wheel(device / ".whl_mujoco", "mujoco", "3.17.0")
    _wheel(device / ".whl", "brax", "0.14.2")
    resume = device / ".devcarry" / "resume" / "expert_full"
    resume.mkdir(parents=True)
    (resume / "weights.index.json").write_text('{"shards": ["weights.g7-0.msgpack"], "generation": 7, "meta": {}}')
    (resume / "weights.g7-0.msgpack").write_bytes(os.urandom(3000))
    r = _script(device, tmp_path, "warp-part")
    assert r.returncode == 0 and "for start" in r.stdout, r.stdout + r.stderr
    saved = (resume / "weights.g7-0.msgpack").read_bytes()
    shutil.rmtree(device / ".devcarry")
    assert not (tmp_path / "runs" / "expert_full").exists()
    r = _script(device, tmp_path, "start", "0", RUNS="expert_full")
    assert "resumes from" in r.stdout, r.stdout + r.stderr
    assert (tmp_path / "runs" / "expert_full" / "weights.g7-0.msgpack").read_bytes() == saved


def test_start_refuses_a_fresh_run_while_the_checkpoints_are_set_aside(tmp_path):
    """A run that does not resume starts from data/checkpoints: a `start` call whose tree lacks them (left aside
    after the setup calls) says so at once instead of launching a trainer that dies unseen."""
    device = tmp_path / "device_tree"
    _wheel(device / ".whl_mujoco", "mujoco", "3.17.0")
    _wheel(device / ".whl", "brax", "0.14.2")
    r = _script(device, tmp_path, "start", "0", RUNS="expert_full")
    assert r.returncode == 1 and "checkpoints_aside.sh back" in r.stdout, r.stdout + r.stderr
    assert "launched" not in r.stdout
    (device / "data" / "checkpoints").mkdir(parents=True)
    r = _script(device, tmp_path, "start", "0", RUNS="expert_full")
    assert "checkpoints_aside.sh back" not in r.stdout
