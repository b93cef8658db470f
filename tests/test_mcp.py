"""PHC+'s composite of frozen primitives (experts.policy.MCPConfig) trained by PPO: the composer alone learns."""

import dataclasses
import json

import jax
import jax.numpy as jp
import numpy as np
import pytest
from test_ppo import Reach2D

from hoijax.experts.policy import MCPConfig, PolicyConfig, apply_policy, env_action
from hoijax.train.ppo import PPOConfig, make_ppo

PRIM = PolicyConfig(obs_size=4, action_size=2, hidden=(32, 32), activation="tanh", log_std_init=-1.0)
PPO = PPOConfig(num_envs=64, horizon=16, num_epochs=4, num_minibatches=4, learning_rate=3e-3, value_hidden=(32,))


def _ship(tmp_path, name: str, s, pcfg=PRIM, cfg=PPO, extra_meta=None):
    """save_run + export_expert of a toy PPO state, as a shipped full-body checkpoint folder."""
    from hoijax.experts.shipped import export_expert
    from hoijax.train.expert import ExpertRunConfig, save_run

    run_cfg = ExpertRunConfig(ppo=cfg, hidden=tuple(getattr(pcfg, "hidden", ())))
    meta = {"expert": "full_body", "policy": dataclasses.asdict(pcfg),
            "config": json.loads(json.dumps(dataclasses.asdict(run_cfg))), **(extra_meta or {})}
    save_run(tmp_path / f"run_{name}", s, meta)
    return export_expert(tmp_path / f"run_{name}", tmp_path / name, card="cpu (test)")


@pytest.fixture(scope="module")
def primitives(tmp_path_factory):
    """Two shipped toy primitives: `good` trained 40 PPO updates to reach its goal, `bad` untrained."""
    tmp = tmp_path_factory.mktemp("prims")
    init, update = make_ppo(Reach2D(), PRIM, PPO)
    s = init(jax.random.PRNGKey(0))
    for _ in range(40):
        s, m = update(s)
    good = _ship(tmp, "good", s)
    bad = _ship(tmp, "bad", init(jax.random.PRNGKey(7)))
    return tmp, good, bad, float(m["reward"])


def _composite(good, bad, lead: int, *more):
    from hoijax.train.expert import ExpertRunConfig, composite_config, init_composite

    run = ExpertRunConfig(ppo=PPO, hidden=(16,), primitives=tuple(map(str, (good, bad, *more))),
                          composer_log_std=-1.0)
    mcfg = composite_config(Reach2D(), run)
    init, update = make_ppo(Reach2D(), mcfg, PPO)
    lines = []
    s, fits = init_composite(init(jax.random.PRNGKey(1)), run.primitives, good, PPO.value_hidden, lead,
                             lines.append)
    return mcfg, s, update, fits, lines


def test_a_new_composite_acts_as_its_lead_primitive(primitives):
    """Composer bias one-hot on the lead, kernel zero: the composite's env action is that primitive's mean (each
    primitive with its own normaliser); the RL action is the weights."""
    from hoijax.experts.shipped import load_expert

    _, good, bad, _ = primitives
    obs = jax.random.normal(jax.random.PRNGKey(3), (5, 4))
    for lead, path in ((0, good), (1, bad)):
        mcfg, s, _, fits, lines = _composite(good, bad, lead)
        assert mcfg.num_primitives == 2 and mcfg.primitive_hidden == (32, 32) and not mcfg.ending_activation
        assert fits and "the value net of" in lines[0]
        pcfg, p, n, _ = load_expert(path)
        want = apply_policy(p, n, obs, True, None, pcfg)[0]
        np.testing.assert_allclose(env_action(s.policy, s.norm, obs, mcfg), want, rtol=1e-6, atol=1e-7)
        w, ex = apply_policy(s.policy, s.norm, obs, True, None, mcfg)
        np.testing.assert_array_equal(w, np.eye(2)[lead][None].repeat(5, 0))
        assert ex["primitive_actions"].shape == (2, 5, 2)


def test_ppo_trains_the_composer_alone_and_it_learns_to_switch_primitive(primitives):
    """Led by an untrained primitive, the composite first does as badly as it; PPO on the weights moves it to
    the trained one (the reward rises to near that primitive's), and the primitives stay bit for bit as shipped.
    Three primitives, so the RL action (3 weights) cannot pass for the env's (2)."""
    _, good, bad, good_reward = primitives
    mcfg, s, update, _, _ = _composite(good, bad, 1, bad)
    prims0 = jax.tree.map(np.asarray, (s.policy["primitives"], s.policy["primitive_norm"]))
    comp0 = jax.tree.map(np.asarray, s.policy["composer"])
    rewards = []
    for _ in range(100):
        s, m = update(s)
        rewards.append(float(m["reward"]))
    for a, b in zip(jax.tree.leaves(prims0), jax.tree.leaves((s.policy["primitives"], s.policy["primitive_norm"])),
                    strict=True):
        np.testing.assert_array_equal(a, b)
    comp = jax.tree.leaves(s.policy["composer"])
    assert any(not np.array_equal(a, b) for a, b in zip(jax.tree.leaves(comp0), comp, strict=True))
    first, last = np.mean(rewards[:3]), np.mean(rewards[-5:])
    assert last > first + 0.3 and last > good_reward - 0.1, (first, last, good_reward)
    w = apply_policy(s.policy, s.norm, jax.random.normal(jax.random.PRNGKey(4), (64, 4)), True, None, mcfg)[0]
    # the weight moved to the trained one; the two copies of the untrained one act as one weight, their sum
    assert w.shape == (64, 3) and float(jp.mean(w[:, 0])) > 0.6 > 0.4 > abs(float(jp.mean(w[:, 1] + w[:, 2]))), \
        w.mean(0)


def test_a_shipped_composite_loads_and_a_run_goes_on_from_it(primitives):
    """Export keeps the primitives (their normalisers float32) and their record; load_expert gives back the
    MCPConfig and the same env action; a run started from the shipped composite takes its config."""
    from hoijax.experts.shipped import load_expert
    from hoijax.train.expert import ExpertRunConfig, init_from, run_policy_config

    tmp, good, bad, _ = primitives
    mcfg, s, update, _, _ = _composite(good, bad, lead=0)
    s, _ = update(s)
    record = [{"path": str(good), "ppo_updates": 40}, {"path": str(bad), "ppo_updates": 0}]
    out = _ship(tmp, "composite", s, mcfg, extra_meta={"primitives": record})
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["primitives"] == record and manifest["policy"]["num_primitives"] == 2
    got, p, n, _ = load_expert(out)
    assert got == mcfg and p["primitive_norm"].mean.dtype == np.float32
    obs = jax.random.normal(jax.random.PRNGKey(5), (3, 4))
    np.testing.assert_allclose(env_action(p, n, obs, got), env_action(s.policy, s.norm, obs, mcfg), atol=2e-3)
    np.testing.assert_array_equal(p["primitive_norm"].var, np.asarray(s.policy["primitive_norm"].var))
    assert run_policy_config(Reach2D(), ExpertRunConfig(hidden=(8,)), tmp / "fresh", out) == mcfg
    init, _ = make_ppo(Reach2D(), mcfg, PPO)
    r, fits = init_from(init(jax.random.PRNGKey(2)), out, mcfg, PPO.value_hidden, lambda m: None)
    assert fits and int(r.updates) == 1
    with pytest.raises(ValueError, match="differs from this run's"):
        init_from(r, out, dataclasses.replace(mcfg, hidden=(8,)), PPO.value_hidden)
    with pytest.raises(ValueError, match="a primitive must be a Gaussian MLP"):
        from hoijax.train.expert import composite_config

        composite_config(Reach2D(), ExpertRunConfig(hidden=(16,), primitives=(str(out),)))


def test_a_composite_exported_by_reference_loads_its_primitives_from_their_folders(primitives):
    """export_expert(primitive_dirs=...) stores no primitive weights: it names the folders (relative path, sha256),
    and load_expert reads them back to the same env action; a folder that is not the composite's primitive, a
    changed primitive file and a missing one are refused."""
    import shutil

    from hoijax.experts.shipped import export_expert, load_expert

    tmp, good, bad, _ = primitives
    mcfg, s, update, _, _ = _composite(good, bad, lead=0)
    s, _ = update(s)
    embedded = _ship(tmp, "composite_embedded", s, mcfg)
    run = tmp / "run_composite_embedded"
    with pytest.raises(ValueError, match="does not hold the composite's primitive 0"):
        export_expert(run, tmp / "composite_wrong", "cpu (test)", primitive_dirs=[bad, good])
    with pytest.raises(ValueError, match="1 primitive folders for a composite of 2"):
        export_expert(run, tmp / "composite_wrong", "cpu (test)", primitive_dirs=[good])
    out = export_expert(run, tmp / "ref" / "composite", "cpu (test)", primitive_dirs=[good, bad])
    manifest = json.loads((out / "manifest.json").read_text())
    assert [r["path"] for r in manifest["primitive_refs"]] == ["../../good", "../../bad"]
    assert (out / "policy.msgpack").stat().st_size < 0.5 * (embedded / "policy.msgpack").stat().st_size
    obs = jax.random.normal(jax.random.PRNGKey(8), (3, 4))
    want = env_action(*load_expert(embedded)[1:3], obs, mcfg)
    got_cfg, p, n, _ = load_expert(out)
    np.testing.assert_array_equal(env_action(p, n, obs, got_cfg), want)
    moved = tmp / "moved"  # a copy whose first primitive is another policy under the same name
    shutil.copytree(tmp / "ref", moved / "ref")
    shutil.copytree(bad, moved / "good")
    with pytest.raises(ValueError, match="differs from the one it was trained with"):
        load_expert(moved / "ref" / "composite")
    shutil.rmtree(moved / "good")
    shutil.copytree(good, moved / "good")  # the right first primitive, and no second one
    with pytest.raises(FileNotFoundError, match="its primitive ../../bad"):
        load_expert(moved / "ref" / "composite")


def test_a_composite_grows_by_a_primitive_and_first_acts_as_before(primitives):
    """PHC's progressive step: a composite of (good, bad, new) started from the shipped (good, bad) composite keeps
    its composer, normaliser, value net and counters, gives the new primitive weight 0, so it acts exactly as the
    shipped one; one whose first primitives are not the shipped composite's is refused."""
    from hoijax.experts.shipped import load_expert
    from hoijax.train.expert import ExpertRunConfig, composite_config, init_composite, is_composite

    tmp, good, bad, _ = primitives
    mcfg, s, update, _, _ = _composite(good, bad, lead=1)
    for _ in range(3):
        s, _ = update(s)
    two = _ship(tmp, "composite_two", s, mcfg)
    new = _ship(tmp, "new", make_ppo(Reach2D(), PRIM, PPO)[0](jax.random.PRNGKey(11)))
    assert is_composite(two) and not is_composite(good) and not is_composite(None)
    run = ExpertRunConfig(ppo=PPO, hidden=(16,), primitives=tuple(map(str, (good, bad, new))),
                          composer_log_std=-1.0)
    cfg3 = composite_config(Reach2D(), run)
    init3, update3 = make_ppo(Reach2D(), cfg3, PPO)
    lines = []
    g, fits = init_composite(init3(jax.random.PRNGKey(1)), run.primitives, two, PPO.value_hidden, log=lines.append)
    assert fits and "grown from the composite" in lines[0] and int(g.updates) == 3
    c2, p2, n2, _ = load_expert(two)
    obs = jax.random.normal(jax.random.PRNGKey(6), (7, 4))
    w2 = apply_policy(p2, n2, obs, True, None, c2)[0]
    w3 = apply_policy(g.policy, g.norm, obs, True, None, cfg3)[0]
    np.testing.assert_allclose(w3[:, :2], w2, atol=1e-6)
    np.testing.assert_array_equal(w3[:, 2], 0.0)
    np.testing.assert_allclose(env_action(g.policy, g.norm, obs, cfg3), env_action(p2, n2, obs, c2), atol=1e-6)
    g, m = update3(g)  # and it trains on
    assert int(g.updates) == 4 and np.isfinite(float(m["reward"]))
    swapped = dataclasses.replace(run, primitives=tuple(map(str, (bad, good, new))))
    with pytest.raises(ValueError, match="are not the first 2"):
        init_composite(init3(jax.random.PRNGKey(1)), swapped.primitives, two, PPO.value_hidden)
    with pytest.raises(ValueError, match="grows only into more than 2"):
        init_composite(s, (str(good), str(bad)), two, PPO.value_hidden)


def test_mcp_config_refuses_no_primitives():
    with pytest.raises(ValueError, match="num_primitives 0"):
        MCPConfig(num_primitives=0)


def test_composite_weights_reads_the_composer_on_the_reference(tmp_path, data_root):
    """experiments/composite_weights.py on the shipped full-body primitives, composed one-hot on each in turn:
    the composer's weights read on the DeepMimic jump's reference states are that one-hot (its kernel is zero)."""
    import importlib.util

    from hoijax.cli import load_named_clip
    from hoijax.experts.policy import init_mcp
    from hoijax.experts.shipped import CHECKPOINTS, load_expert
    from hoijax.train.expert import init_composite
    from hoijax.train.ppo import PPOState, init_value

    prims = (CHECKPOINTS / "expert_full_body_primitive0", CHECKPOINTS / "expert_full_body_primitive1")
    p0 = load_expert(prims[0])[0]
    mcfg = MCPConfig(obs_size=p0.obs_size, action_size=p0.action_size, num_primitives=2, hidden=(8,),
                     activation=p0.activation, ending_activation=False, primitive_hidden=tuple(p0.hidden))
    cfg = dataclasses.replace(PPO, value_hidden=(8,))
    spec = importlib.util.spec_from_file_location("composite_weights", "experiments/composite_weights.py")
    cw = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cw)
    clip = load_named_clip("deepmimic_jump")
    for lead in (0, 1):
        policy, norm = init_mcp(jax.random.PRNGKey(0), mcfg)
        s = PPOState(policy, init_value(jax.random.PRNGKey(1), cfg, mcfg.obs_size), norm, None, None,
                     jax.random.PRNGKey(2), jp.zeros((), jp.int32), jp.zeros((), jp.float32))
        s, fits = init_composite(s, prims, None, cfg.value_hidden, lead, lambda m: None)
        out = _ship(tmp_path, f"lead{lead}", s, mcfg, cfg)
        w = cw.reference_weights(out, [clip], every=20)["deepmimic_jump"]
        np.testing.assert_allclose(w, np.eye(2)[lead], atol=1e-3)
    with pytest.raises(ValueError, match="not an MCP composite"):
        cw.reference_weights(prims[0], [clip])
