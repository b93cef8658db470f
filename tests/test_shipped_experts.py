"""Shipped expert checkpoints: a PPO run's weights export to policy + manifest + curve and load back equal;
a layout change is refused; every checkpoint under data/checkpoints loads and acts."""

import json

import jax
import jax.numpy as jp
import numpy as np
import pytest

from hoijax.experts.policy import PolicyConfig, apply_policy, env_action, init_policy
from hoijax.experts.shipped import CHECKPOINTS, LAYOUT, export_expert, load_expert
from hoijax.train import checkpoint


def test_export_and_load_round_trip(tmp_path):
    pcfg = PolicyConfig(obs_size=7, action_size=3, hidden=(16, 8), activation="silu")
    policy, norm = init_policy(jax.random.PRNGKey(0), pcfg)
    norm = norm.replace(mean=jp.arange(7.0), var=jp.full(7, 4.0), count=jp.asarray(99.0))
    run = tmp_path / "run"
    meta = {"expert": "hoi_smallbox", "policy": {**pcfg.__dict__}, "clips": ["a", "b"], "config": {}}
    checkpoint.save(run, "weights", {"policy": policy, "value": {}, "norm": norm, "key": jax.random.PRNGKey(1),
                                     "updates": jp.asarray(3), "env_steps": jp.asarray(3 * 256)}, meta)
    rows = [{"update": i + 1, "env_steps": 256 * (i + 1), "reward": 0.1 * i, "done_frac": 0.05,
             "steps_per_s": 512.0} for i in range(3)]
    (run / "log.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    out = export_expert(run, tmp_path / "ckpt", card="cpu (test)", metrics={"success_rate": 0.0})
    cfg2, policy2, norm2, manifest = load_expert(out)
    assert cfg2 == pcfg and manifest["trained"] and manifest["ppo_updates"] == 3 and manifest["env_steps"] == 768
    assert manifest["layout"] == LAYOUT["hoi"] and manifest["clips"] == ["a", "b"]
    assert manifest["train_wall_s"] == pytest.approx(1.5)
    assert (out / "curve.png").stat().st_size > 1000
    # stored as float16, read back as float32: equal to the float16 rounding of the trained weights
    assert manifest["stored_dtype"] == "float16"
    for a, b in zip(jax.tree.leaves(policy), jax.tree.leaves(policy2), strict=True):
        assert b.dtype == np.float32
        np.testing.assert_array_equal(np.asarray(a).astype(np.float16).astype(np.float32), b)
    np.testing.assert_array_equal(norm2.mean, np.arange(7.0))
    obs = jp.ones(7)
    a1, _ = apply_policy(policy, norm, obs, True, jax.random.PRNGKey(0), pcfg)
    a2, _ = apply_policy(policy2, norm2, obs, True, jax.random.PRNGKey(0), cfg2)
    np.testing.assert_allclose(a1, a2, atol=2e-3)
    full = export_expert(run, tmp_path / "ckpt32", card="cpu (test)", store_dtype="float32")
    for a, b in zip(jax.tree.leaves(policy), jax.tree.leaves(load_expert(full)[1]), strict=True):
        np.testing.assert_array_equal(a, b)
    size = lambda d: (d / "policy.msgpack").stat().st_size
    n = sum(np.size(a) for a in jax.tree.leaves(policy))
    assert abs(size(full) - size(out) - 2 * n) <= 16  # 2 bytes less a weight (msgpack headers aside)
    # a checkpoint of another observation layout is refused by name
    m = json.loads((out / "manifest.json").read_text())
    m["layout"]["obs"] = "intermimic-3198/0"
    (out / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match="intermimic-3198/0"):
        load_expert(out)


SHIPPED = sorted(p for p in CHECKPOINTS.glob("expert_*") if (p / "policy.msgpack").exists())


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_expert_loads_and_acts(path):
    pcfg, policy, norm, manifest = load_expert(path)
    assert manifest["trained"] and manifest["ppo_updates"] > 0, "an untrained checkpoint must not be shipped"
    a = env_action(policy, norm, jp.zeros(pcfg.obs_size), pcfg)  # an MCP composite's too
    assert a.shape == (pcfg.action_size,) and bool(jp.all(jp.isfinite(a)))


# the standalone experts; a primitive (expert_full_body_primitive<i>) is trained for an MCP composite on the clips
# the others fail, and forgets the rest (docs/EXPERTS.md, session 46)
FULL_BODY = [p for p in SHIPPED if p.name.startswith("expert_full_body") and "_primitive" not in p.name]


@pytest.mark.parametrize("path", FULL_BODY, ids=[p.name for p in FULL_BODY])
def test_shipped_full_body_expert_completes_the_deepmimic_jump(path, data_root, capsys):
    """What the manifests report (docs/EXPERTS.md): in MuJoCo C each shipped full-body expert plays the
    DeepMimic jump from frame 0 to its end, where PD tracking of the same clip falls early."""
    from hoijax.cli import main

    def run(*args):
        assert main(["eval-expert", *args, "--hands", "rigid", "--clips", "deepmimic_jump", "--json"]) == 0
        return json.loads(capsys.readouterr().out)

    got = run("--expert", "full_body", "--checkpoint", str(path))  # the clip: 52 frames, 1.73 s
    assert got["success_rate"] == 1.0 and got["mean_duration_s"] > 1.7 and got["mpjpe_mm"] < 80.0
    pd = run("--expert", "pd")
    assert pd["success_rate"] == 0.0 and pd["mean_duration_s"] < 0.6 * got["mean_duration_s"]


def test_a_resumed_run_carries_the_learning_curve_on(tmp_path):
    """history.json: a run started from a shipped checkpoint adds its points to that checkpoint's history, and
    exporting it into the very folder it started from adds nothing twice."""
    from hoijax.experts.shipped import HISTORY_FILE, history_points

    pcfg = PolicyConfig(obs_size=5, action_size=2, hidden=(8,), activation="silu")
    policy, norm = init_policy(jax.random.PRNGKey(0), pcfg)

    def run(name, first, n, init_from=None):
        d = tmp_path / name
        meta = {"expert": "full_body", "policy": {**pcfg.__dict__}, "clips": ["a"], "config": {},
                "init_from": init_from}
        last = first + n - 1
        checkpoint.save(d, "weights", {"policy": policy, "value": {}, "norm": norm, "key": jax.random.PRNGKey(1),
                                       "updates": jp.asarray(last), "env_steps": jp.asarray(100 * last)}, meta)
        rows = [{"update": u, "env_steps": 100 * u, "reward": float(u), "done_frac": 0.5, "steps_per_s": 100.0}
                for u in range(first, last + 1)]
        (d / "log.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
        return d

    ship = export_expert(run("a", 1, 25), tmp_path / "ship", card="cpu (test)")
    points = lambda d: json.loads((d / HISTORY_FILE).read_text())["points"]  # noqa: E731
    assert [(p["update"], p["reward"]) for p in points(ship)] == [(10, 5.5), (20, 15.5), (25, 23.0)]
    b = run("b", 26, 12, init_from={"path": str(ship), "env_steps": 2500, "ppo_updates": 25})
    elsewhere = export_expert(b, tmp_path / "elsewhere", card="cpu (test)")
    want = [10, 20, 25, 35, 37]
    assert [p["update"] for p in points(elsewhere)] == want
    export_expert(b, ship, card="cpu (test)")  # into the folder it started from: the same history, once
    assert [p["update"] for p in points(ship)] == want
    assert points(ship)[-1] == {"update": 37, "env_steps": 3700, "reward": 36.5, "done_frac": 0.5}
    assert history_points([{"update": 1, "env_steps": 10}]) == [{"update": 1, "env_steps": 10}]
