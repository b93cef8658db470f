"""Expert policies and rl_games checkpoint import: synthetic state dicts vs a hand-written numpy forward."""

from __future__ import annotations

import jax
import jax.numpy as jp
import numpy as np
import pytest

from hoijax.experts import convert as C
from hoijax.experts import policy as P

OBS, ACT, HID = 7, 3, (16, 8)
RNG = np.random.default_rng(0)


def _linear(i, o):
    return RNG.normal(size=(o, i)).astype(np.float32) * 0.5, RNG.normal(size=(o,)).astype(np.float32) * 0.1


def _sd_of(layers, prefix, step=2):
    return {f"{prefix}.{step * j}.{t}": x for j, wb in enumerate(layers)
            for t, x in zip(("weight", "bias"), wb, strict=True)}


def _np_act(name, x):
    return {"relu": np.maximum(x, 0), "silu": x / (1 + np.exp(-x))}[name]


def _np_mlp(layers, x, act, final_act=False):
    for j, (w, b) in enumerate(layers):
        x = x @ w.T + b
        if j < len(layers) - 1 or final_act:
            x = _np_act(act, x)
    return x


def _np_norm(mean, var, x):
    return np.clip((x - mean) / np.sqrt(var + 1e-5), -5, 5)


def _actor_sd(prefix="a2c_network.actor_mlp"):
    layers = [_linear(OBS, HID[0]), _linear(HID[0], HID[1]), _linear(HID[1], ACT)]
    sd = {}
    for j, (w, b) in enumerate(layers[:-1]):  # Linear at 0, 2 (activations at 1, 3)
        sd[f"{prefix}.{2 * j}.weight"], sd[f"{prefix}.{2 * j}.bias"] = w, b
    sd["a2c_network.mu.weight"], sd["a2c_network.mu.bias"] = layers[-1]
    return sd, layers


def _rms(size):
    return {"running_mean": RNG.normal(size=size), "running_var": RNG.uniform(0.5, 2.0, size=size),
            "count": np.array(1234.0)}


def test_normalizer_update_and_clip():
    n = P.update_normalizer(P.init_normalizer(1), jp.array([[1.0], [3.0]]))
    # from (mean 0, var 1, count 1) with batch mean 2, unbiased var 2, n 2: mean 4/3, var (1 + 4 + 8/3) / 3
    assert float(n.mean[0]) == pytest.approx(4 / 3) and float(n.var[0]) == pytest.approx(23 / 9)
    assert float(n.count) == 3.0
    y = P.normalize(P.init_normalizer(2), jp.array([100.0, -0.5]))
    np.testing.assert_allclose(y, [5.0, -0.5 / np.sqrt(1 + 1e-5)], rtol=1e-6)
    with pytest.raises(ValueError, match="observation size"):
        P.normalize(P.init_normalizer(3), jp.ones(4))


def test_intermimic_layout_matches_numpy(tmp_path):
    torch = pytest.importorskip("torch")
    sd, layers = _actor_sd()
    sd |= {"a2c_network.sigma": np.full(ACT, -2.9, np.float32),
           "a2c_network.critic_mlp.0.weight": np.ones((4, OBS)),
           "a2c_network.value.weight": np.ones((1, 4)), "value_mean_std.running_mean": np.zeros(1)}
    rms = _rms(OBS)
    sd |= {f"running_mean_std.{k}": v for k, v in rms.items()}
    path = tmp_path / "intermimic.pth"
    torch.save({"model": {k: torch.as_tensor(v) for k, v in sd.items()}, "epoch": 3}, path)
    params, norm = C.convert_actor(C.load_torch_checkpoint(path))
    obs = RNG.normal(size=(5, OBS)).astype(np.float32) * 3
    a, extras = P.apply_policy(params, norm, jp.asarray(obs), True, jax.random.PRNGKey(0))
    expect = _np_mlp(layers, _np_norm(rms["running_mean"], rms["running_var"], obs), "relu")
    np.testing.assert_allclose(a, expect, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(extras["log_std"], -2.9)
    assert float(norm.count) == 1234.0


def test_phc_mcp_layout_matches_numpy():
    n_prim = 3
    comp = [_linear(OBS, HID[0]), _linear(HID[0], HID[1]), _linear(HID[1], n_prim)]
    comp_sd = _sd_of(comp, "a2c_network.composer")
    unused, _ = _actor_sd()  # AMPMCPBuilder also builds (unused) actor_mlp / mu
    comp_sd |= unused | {"a2c_network.sigma": np.full(n_prim, -2.9, np.float32),
                         "a2c_network._disc_mlp.0.weight": np.ones((2, 2))}
    comp_rms, prim_rms = _rms(OBS), _rms(OBS)
    prims = [[_linear(OBS, HID[0]), _linear(HID[0], HID[1]), _linear(HID[1], ACT)] for _ in range(n_prim)]
    pnn_sd = {k: v for p, pr in enumerate(prims) for k, v in _sd_of(pr, f"a2c_network.pnn.actors.{p}").items()}
    params, norm = C.convert_mcp({"model": comp_sd, "running_mean_std": comp_rms},
                                 {"model": pnn_sd, "running_mean_std": prim_rms})
    cfg = P.MCPConfig(obs_size=OBS, action_size=ACT, num_primitives=n_prim, hidden=HID)
    obs = RNG.normal(size=(4, OBS)).astype(np.float32)
    w_out, extras = P.apply_mcp(params, norm, jp.asarray(obs), True, jax.random.PRNGKey(0), cfg)
    a = extras["env_action"]
    w = _np_mlp(comp, _np_norm(comp_rms["running_mean"], comp_rms["running_var"], obs), "silu", final_act=True)
    xp = _np_norm(prim_rms["running_mean"], prim_rms["running_var"], obs)
    expect = sum(w[:, i:i + 1] * _np_mlp(prims[i], xp, "silu") for i in range(n_prim))
    np.testing.assert_allclose(w_out, w, rtol=1e-4, atol=1e-5)  # the RL action: the weights (their mean)
    np.testing.assert_allclose(a, expect, rtol=1e-4, atol=1e-5)
    # the same primitives as separate actor checkpoints
    actor_cks = []
    for pr in prims:
        sd = _sd_of(pr[:-1], "a2c_network.actor_mlp")
        sd |= {"a2c_network.mu.weight": pr[-1][0], "a2c_network.mu.bias": pr[-1][1]}
        actor_cks.append({"model": sd, "running_mean_std": prim_rms})
    params2, _ = C.convert_mcp({"model": comp_sd, "running_mean_std": comp_rms}, actor_cks)
    np.testing.assert_allclose(P.env_action(params2, norm, jp.asarray(obs), cfg), a, rtol=1e-6)


def test_convert_errors():
    sd, _ = _actor_sd()
    sd |= {"a2c_network.sigma": np.zeros(ACT, np.float32)}
    sd |= {f"running_mean_std.{k}": v for k, v in _rms(OBS).items()}
    C.convert_actor({"model": sd})
    with pytest.raises(ValueError, match="unknown checkpoint key 'a2c_network.extra.weight'"):
        C.convert_actor({"model": sd | {"a2c_network.extra.weight": np.zeros(2)}})
    with pytest.raises(ValueError, match="missing checkpoint key 'a2c_network.mu.bias'"):
        C.convert_actor({"model": {k: v for k, v in sd.items() if k != "a2c_network.mu.bias"}})
    with pytest.raises(ValueError, match="input 5 != previous output 16"):
        C.convert_actor({"model": sd | {"a2c_network.actor_mlp.2.weight": np.zeros((HID[1], 5), np.float32)}})
    with pytest.raises(ValueError, match="sigma shape"):
        C.convert_actor({"model": sd | {"a2c_network.sigma": np.zeros(ACT + 1)}})
    with pytest.raises(ValueError, match="observation size"):
        C.convert_actor({"model": sd | {"running_mean_std.running_mean": np.zeros(OBS + 1)}})
    with pytest.raises(ValueError, match="no running_mean_std"):
        C.convert_actor({"model": {k: v for k, v in sd.items() if not k.startswith("running_mean_std")}})
    with pytest.raises(ValueError, match="only Linear"):
        C.convert_actor({"model": sd | {"a2c_network.actor_mlp.1.weight": np.zeros(HID[0]),
                                        "a2c_network.actor_mlp.1.bias": np.zeros(HID[0])}})
    with pytest.raises(ValueError, match="lateral"):
        w, b = _linear(OBS, 2)
        comp = {"model": {"a2c_network.composer.0.weight": w, "a2c_network.composer.0.bias": b}}
        C.convert_mcp(comp, {"model": {"a2c_network.pnn.u.0.0.0.weight": np.zeros((2, 2))}})
    with pytest.raises(ValueError, match="composer outputs 2 weights but 1 primitives"):
        C.convert_mcp(comp, [{"model": sd}])


def test_policy_init_sample_and_fixed_std():
    cfg = P.PolicyConfig(obs_size=OBS, action_size=ACT, hidden=HID, activation="silu")
    params, norm = P.init_policy(jax.random.PRNGKey(0), cfg)
    assert params["mlp"]["hidden_0"]["kernel"].shape == (OBS, HID[0])
    assert params["mlp"]["mu"]["bias"].shape == (ACT,)
    obs = jp.ones((2, OBS))
    a, ex = P.apply_policy(params, norm, obs, False, jax.random.PRNGKey(1), cfg)
    std = np.exp(-2.9)
    z = (np.asarray(a) - np.asarray(ex["mu"])) / std
    expect = (-0.5 * z ** 2 - (-2.9) - 0.5 * np.log(2 * np.pi)).sum(-1)
    np.testing.assert_allclose(ex["log_prob"], expect, rtol=1e-5)
    logp = lambda p: P.apply_policy(p, norm, obs, False, jax.random.PRNGKey(1), cfg)[1]["log_prob"].sum()
    g = jax.grad(logp)(params)
    assert float(jp.abs(g["log_std"]).max()) == 0.0  # fixed std: not trained
    learn = P.PolicyConfig(obs_size=OBS, action_size=ACT, hidden=HID, learn_std=True, log_std_bounds=(-1.0, 0.0))
    _, ex = P.apply_policy(params, norm, obs, True, None, learn)
    np.testing.assert_allclose(ex["log_std"], -1.0)  # -2.9 clipped into the bounds
    assert P.PHC_PRIMITIVE.hidden == (2048, 1536, 1024, 1024, 512, 512) and P.INTERMIMIC.obs_size == 3198
    with pytest.raises(ValueError, match="activation"):
        P.PolicyConfig(activation="gelu")
