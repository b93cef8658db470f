"""experiments/rank_kept.py: a run's kept snapshots are exported, played in MuJoCo C and ranked by what they
complete (a working policy above a broken copy of it), and the evaluations are cached per snapshot."""

import importlib.util
import json
from pathlib import Path

import jax
import jax.numpy as jp
import numpy as np

from hoijax.experts.shipped import CHECKPOINTS, load_expert
from hoijax.train import checkpoint

SCRIPT = Path(__file__).resolve().parents[1] / "experiments" / "rank_kept.py"
spec = importlib.util.spec_from_file_location("rank_kept", SCRIPT)
rank_kept = importlib.util.module_from_spec(spec)
spec.loader.exec_module(rank_kept)


def _stand_pack(path: Path, T: int = 30) -> Path:
    from hoijax.assets.scene import build_model
    from hoijax.data.clip import from_arrays, save_clip_pack
    from hoijax.envs.core import standing_height

    h = standing_height(build_model(None)) + 0.002
    save_clip_pack(path, [from_arrays("stand", 30.0, np.stack([np.zeros(T), np.zeros(T), np.full(T, h)], -1),
                                      np.tile([1.0, 0, 0, 0], (T, 1)), np.zeros((T, 153)))])
    return path


def _keep(run: Path, updates: int, policy, norm, manifest) -> None:
    meta = {"expert": "full_body", "policy": manifest["policy"], "clips": ["stand"],
            "config": {"action": manifest["action"], "hands": "rigid"}}
    d = run / "kept" / f"update_{updates:07d}"
    checkpoint.save(d, "weights", {"policy": policy, "value": {}, "norm": norm, "key": jax.random.PRNGKey(0),
                                   "updates": jp.asarray(updates), "env_steps": jp.asarray(updates * 64)}, meta)
    (d / "log.jsonl").write_text(json.dumps({"update": updates, "env_steps": updates * 64, "reward": 0.5,
                                             "done_frac": 0.0, "steps_per_s": 64.0}) + "\n")


def test_ranked_best_first_and_cached(tmp_path, capsys):
    _, policy, norm, manifest = load_expert(CHECKPOINTS / "expert_full_body_primitive0")
    broken = jax.tree.map(lambda w: w + 3.0 * jp.sign(w), policy)  # every weight pushed 3 off: flails and falls
    run = tmp_path / "run"
    _keep(run, 1, broken, norm, manifest)
    _keep(run, 2, policy, norm, manifest)
    (run / "kept" / "update_0000003.tmp").mkdir()  # a snapshot still being written is no snapshot
    assert [p.name for p in rank_kept.snapshots(run)] == ["update_0000001", "update_0000002"]
    pack = _stand_pack(tmp_path / "pack.npz")
    out = tmp_path / "ranked.json"
    assert rank_kept.main(["--run-dir", str(run), "--pack", str(pack), "--card", "cpu (test)",
                           "--json", str(out)]) == 0
    ranked = json.loads(out.read_text())
    assert [r["ppo_updates"] for r in ranked] == [2, 1]
    assert ranked[0]["success_rate"] == 1.0 and ranked[1]["success_rate"] == 0.0
    assert ranked[1]["failed"] == ["stand"]
    assert "best: update 2" in capsys.readouterr().out
    cached = run / "kept" / "update_0000001" / rank_kept.EVAL_FILE
    assert json.loads(cached.read_text())["ppo_updates"] == 1
    cached.write_text(json.dumps({**json.loads(cached.read_text()), "success_rate": 1.0, "mpjpe_mm": 0.0}))
    assert rank_kept.main(["--run-dir", str(run), "--pack", str(pack), "--card", "cpu (test)"]) == 0
    assert "best: update 1" in capsys.readouterr().out  # read back from the cache, not played again


def test_rank_orders_by_clips_completed_then_error():
    rows = [{"clips": 86, "success_rate": 64 / 86, "mpjpe_mm": 41.0}, {"clips": 86, "success_rate": 65 / 86,
            "mpjpe_mm": 45.0}, {"clips": 86, "success_rate": 64 / 86, "mpjpe_mm": 40.0}]
    assert [r["mpjpe_mm"] for r in rank_kept.rank(rows)] == [45.0, 40.0, 41.0]


def test_the_newest_weights_count_once(tmp_path):
    """The run dir's own weights join the snapshots unless the last kept snapshot is that very update."""
    index = lambda d, n: (d.mkdir(parents=True, exist_ok=True),  # noqa: E731
                          (d / "weights.index.json").write_text(json.dumps({"meta": {"updates": n}})))
    index(tmp_path / "kept" / "update_0000300", 300)
    index(tmp_path, 300)
    assert [p.name for p in rank_kept.snapshots(tmp_path)] == ["update_0000300"]
    index(tmp_path, 310)
    assert rank_kept.snapshots(tmp_path)[-1] == tmp_path
