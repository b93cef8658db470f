"""PPO on a toy reaching task (the algorithm, fast) and GAE against a hand computation."""

import dataclasses
import json

import jax
import jax.numpy as jp
import numpy as np
import pytest
from flax import struct
from toy_envs import ToyStateInfo, TwoClips

from hoijax.experts.policy import PolicyConfig
from hoijax.train.ppo import PPOConfig, adaptive_learning_rate, gae, gaussian_kl, make_ppo


@struct.dataclass
class ToyState:
    x: jax.Array
    goal: jax.Array
    t: jax.Array
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    metrics: dict


class Reach2D:
    """A point moves by 0.1 a per step towards a random goal; reward -|x - goal|; 16-step episodes."""
    observation_size, action_size = 4, 2

    def reset(self, key):
        k1, k2 = jax.random.split(key)
        x, g = jax.random.uniform(k1, (2,), minval=-1, maxval=1), jax.random.uniform(k2, (2,), minval=-1, maxval=1)
        return ToyState(x, g, jp.zeros((), jp.int32), jp.concatenate([x, g]), jp.zeros(()), jp.zeros(()), {})

    def step(self, s, a):
        x = s.x + 0.1 * jp.clip(a, -1, 1)
        t = s.t + 1
        return s.replace(x=x, t=t, obs=jp.concatenate([x, s.goal]), reward=-jp.linalg.norm(x - s.goal),
                         done=(t >= 16).astype(jp.float32))


class Endless:
    """Reward 1 every step from one observation; no failure, only a time limit of 4 steps (truncation). The
    step that ends an episode observes `end_obs`, a state no training sample has (the env resets after it),
    as the state a reference clip ends in."""
    observation_size, action_size = 2, 1

    def __init__(self, end_obs=(1.0, 1.0)):
        self.end_obs = jp.asarray(end_obs, jp.float32)

    def reset(self, key):
        return ToyStateInfo(jp.zeros((), jp.int32), jp.ones(2), jp.zeros(()), jp.zeros(()), {},
                            {"truncated": jp.zeros((), bool)})

    def step(self, s, a):
        t = s.t + 1
        end = t >= 4
        return s.replace(t=t, obs=jp.where(end, self.end_obs, jp.ones(2)), reward=jp.ones(()),
                         done=end.astype(jp.float32), info={"truncated": end})


def _value_after_training(bootstrap: bool, truncation_value: str = "state", end_obs=(1.0, 1.0)) -> float:
    pcfg = PolicyConfig(obs_size=2, action_size=1, hidden=(4,), activation="tanh", log_std_init=-1.0)
    cfg = PPOConfig(num_envs=8, horizon=8, num_epochs=4, num_minibatches=2, learning_rate=3e-2, gamma=0.9,
                    value_hidden=(8,), bootstrap_truncation=bootstrap, normalizer_warmup=0,
                    truncation_value=truncation_value)
    init, update = make_ppo(Endless(end_obs), pcfg, cfg)
    s = init(jax.random.PRNGKey(0))
    for _ in range(150):
        s, m = update(s)
    return float(m["value"])


def test_truncated_episodes_are_bootstrapped():
    """The same observation every step, reward 1, episodes cut at 4 steps by a time limit: with the
    bootstrap the value is the endless return 1 / (1 - gamma) = 10; treating the cut as terminal it would
    be the mean 4-step return (1 + 1.9 + 2.71 + 3.44) / 4 = 2.26."""
    assert abs(_value_after_training(True) - 10.0) < 1.5
    assert abs(_value_after_training(False) - 2.26) < 0.5


def test_truncation_bootstraps_from_the_state_the_action_was_taken_in():
    """The episode ends in an observation (3, -2) that no update fits. rl_games' bootstrap, V(s_t), still
    gives the endless return 10; bootstrapping from V(s') takes the value net's extrapolation to (3, -2)
    into every target, and lands elsewhere."""
    far = (3.0, -2.0)
    assert abs(_value_after_training(True, "state", far) - 10.0) < 1.5
    assert abs(_value_after_training(True, "next", far) - 10.0) > 3.0
    with pytest.raises(ValueError, match="truncation_value 'last'"):
        make_ppo(Endless(), PolicyConfig(obs_size=2, action_size=1, hidden=(4,)),
                 PPOConfig(num_envs=2, horizon=2, truncation_value="last"))


def test_truncation_bootstrap_and_bounds_loss_by_hand():
    from hoijax.train.ppo import bounds_loss, truncation_bootstrap

    r = truncation_bootstrap(jp.array([1.0, 1.0]), jp.array([True, False]), jp.array([5.0, jp.nan]), 0.9)
    np.testing.assert_allclose(r, [1.0 + 0.9 * 5.0, 1.0])  # a NaN value where not truncated does not leak
    mu = jp.array([[0.5, 1.5, -3.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(bounds_loss(mu), (0.5 ** 2 + 2.0 ** 2 + 0.0) / 2)


def test_policy_and_value_gradients_are_clipped_each_on_their_own():
    from hoijax.train.ppo import clip_each_by_global_norm

    t = clip_each_by_global_norm(1.0)
    g = ({"w": jp.array([30.0, 40.0])}, {"v": jp.array([0.3, 0.4])})  # norms 50 and 0.5
    out, _ = t.update(g, t.init(g))
    np.testing.assert_allclose(out[0]["w"], [0.6, 0.8], rtol=1e-6)  # scaled to norm 1
    np.testing.assert_allclose(out[1]["v"], [0.3, 0.4], rtol=1e-6)  # left alone: under the bound


def test_gae_by_hand():
    r = jp.array([[1.0], [0.0], [2.0]])
    v = jp.array([[0.5], [0.2], [0.1]])
    d = jp.array([[0.0], [1.0], [0.0]])
    adv, ret = gae(r, v, d, jp.array([0.3]), 0.9, 0.8)
    a2 = 2.0 + 0.9 * 0.3 - 0.1
    a1 = 0.0 - 0.2  # terminal: no bootstrap
    a0 = (1.0 + 0.9 * 0.2 - 0.5) + 0.9 * 0.8 * a1
    np.testing.assert_allclose(adv[:, 0], [a0, a1, a2], rtol=1e-6)
    # the value targets are the lambda-returns, by hand: the terminal step's is its reward
    np.testing.assert_allclose(ret[:, 0], [a0 + 0.5, 0.0, 2.0 + 0.9 * 0.3], rtol=1e-6)


def test_ppo_learns_to_reach():
    env = Reach2D()
    pcfg = PolicyConfig(obs_size=4, action_size=2, hidden=(32, 32), activation="tanh", log_std_init=-1.0)
    cfg = PPOConfig(num_envs=64, horizon=16, num_epochs=4, num_minibatches=4, learning_rate=3e-3,
                    value_hidden=(32,))
    init, update = make_ppo(env, pcfg, cfg)
    s = init(jax.random.PRNGKey(0))
    rewards = []
    for _ in range(40):
        s, m = update(s)
        rewards.append(float(m["reward"]))
    assert int(s.updates) == 40 and int(s.env_steps) == 40 * 64 * 16
    far, _ = update(s.replace(env_steps=jp.asarray(2.0 ** 31, jp.float32)))  # where an int32 count wraps
    assert int(far.env_steps) == 2 ** 31 + 64 * 16
    assert np.mean(rewards[-5:]) > np.mean(rewards[:5]) + 0.25, rewards  # it learned to move to the goal
    # same key -> same training
    s2 = init(jax.random.PRNGKey(0))
    s2, _ = update(s2)
    s1 = init(jax.random.PRNGKey(0))
    s1, _ = update(s1)
    for a, b in zip(jax.tree.leaves(s1.policy), jax.tree.leaves(s2.policy), strict=True):
        np.testing.assert_array_equal(a, b)
    # an update returns the types it was given (shape, dtype, weak type): the second call does not retrace
    aval = lambda t: [(x.shape, x.dtype, getattr(x, "weak_type", False)) for x in jax.tree.leaves(t)]
    s0 = init(jax.random.PRNGKey(0))
    assert aval(update(s0)[0]) == aval(s0)


def test_two_devices_match_one():
    """The env batch split over 2 (forced CPU) devices gives the single-device result (issue: multi-GPU), for a
    Gaussian MLP and for an MCP composite."""
    import json
    import os
    import subprocess
    import sys

    script = os.path.join(os.path.dirname(__file__), "multidevice_ppo.py")
    out = subprocess.run([sys.executable, script], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["shards"] == [1, 2]  # the batch really was split
    # hidden activations of the compiled update, per device: one device holds the rollout's 8 envs and the
    # minibatches' 16 samples; of two devices each holds 8 samples of a minibatch (and 4 envs), none all 16
    assert res["hidden_rows"] == [[8, 16], [8]], res["hidden_rows"]
    assert res["max_param_diff"] < 1e-5 and abs(res["reward"][0] - res["reward"][1]) < 1e-5
    # PHC+'s composite trains the same way: its composer's update on 2 devices is the one on 1
    assert res["mcp_shards"] == 2 and res["mcp_max_param_diff"] < 1e-5 < res["mcp_moved"], res
    assert abs(res["mcp_reward"][0] - res["mcp_reward"][1]) < 1e-5


def test_two_processes_match_one():
    """jax.distributed on localhost: 2 processes x 1 CPU device == 1 process x 2 devices (same batch, seed)."""
    import json
    import os
    import socket
    import subprocess
    import sys

    script = os.path.join(os.path.dirname(__file__), "multiprocess_ppo.py")
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = str(sock.getsockname()[1])
    env = {k: v for k, v in os.environ.items() if k != "JAX_PLATFORMS"}
    workers = [subprocess.Popen([sys.executable, script, "worker", port, str(i)], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=env) for i in range(2)]
    single = subprocess.run([sys.executable, script, "single"], capture_output=True, text=True, timeout=600,
                            env=env)
    outs = [w.communicate(timeout=600) for w in workers]
    assert single.returncode == 0, single.stderr[-2000:]
    ref = json.loads(single.stdout.strip().splitlines()[-1])
    for w, (out, err) in zip(workers, outs, strict=True):
        assert w.returncode == 0, err[-2000:]
        res = json.loads(out.strip().splitlines()[-1])
        assert res["shards"] == 2 and res["stop"] is True  # process 0's stop decision reached both
        np.testing.assert_allclose(res["params"], ref["params"], atol=1e-5)
        assert abs(res["sum"] - ref["sum"]) < 1e-3 and abs(res["reward"] - ref["reward"]) < 1e-5


def test_stored_log_probs_match_the_loss_when_nothing_changes():
    """lr 0: the loss recomputes exactly the rollout's log-probs (ratio 1, no clipping, KL 0)."""
    env = Reach2D()
    pcfg = PolicyConfig(obs_size=4, action_size=2, hidden=(8,), activation="tanh", log_std_init=-2.9)
    cfg = PPOConfig(num_envs=8, horizon=4, num_epochs=2, num_minibatches=2, learning_rate=0.0, value_hidden=(8,))
    init, update = make_ppo(env, pcfg, cfg)
    s, m = update(init(jax.random.PRNGKey(2)))
    assert abs(float(m["approx_kl"])) < 1e-5 and float(m["clip_frac"]) == 0.0 and abs(float(m["kl"])) < 1e-6


def test_update_logs_the_kl_before_its_first_step_and_after_its_last():
    """kl_start (first minibatch, before any step) is the rollout's policy against the learner's: 0 while the two
    agree; kl_end (last minibatch) is the update's drift, above the mean over its minibatches as the KL grows."""
    pcfg = PolicyConfig(obs_size=4, action_size=2, hidden=(8,), activation="tanh", log_std_init=-1.0)
    cfg = PPOConfig(num_envs=8, horizon=8, num_epochs=2, num_minibatches=4, learning_rate=3e-2, value_hidden=(8,),
                    normalizer_warmup=0)
    init, update = make_ppo(Reach2D(), pcfg, cfg)
    _, m = update(init(jax.random.PRNGKey(4)))
    assert abs(float(m["kl_start"])) < 1e-7
    assert float(m["kl_end"]) > float(m["kl"]) > 1e-4


def test_first_update_fits_only_the_normalizer():
    """Update 1 (normalizer_warmup 1) leaves policy, value and Adam state as they were; update 2 moves them."""
    env = Reach2D()
    pcfg = PolicyConfig(obs_size=4, action_size=2, hidden=(8,), activation="tanh", log_std_init=-1.0)
    cfg = PPOConfig(num_envs=8, horizon=4, num_epochs=1, num_minibatches=1, learning_rate=1e-2, value_hidden=(8,))
    init, update = make_ppo(env, pcfg, cfg)
    s0 = init(jax.random.PRNGKey(3))
    s1, _ = update(s0)
    leaves = jax.tree.leaves
    same = lambda a, b: all(np.array_equal(x, y) for x, y in zip(leaves(a), leaves(b), strict=True))
    assert same(s1.policy, s0.policy) and same(s1.value, s0.value) and same(s1.opt_state, s0.opt_state)
    assert float(s1.norm.count) == 1 + 8 * 4 and not np.allclose(s1.norm.mean, 0)  # the statistics were fitted
    s2, _ = update(s1)
    assert not same(s2.policy, s1.policy) and not same(s2.value, s1.value)


def test_reset_pool_draws_start_states_from_one_batch_per_rollout():
    """With `reset_pool` k, every episode that starts within a rollout starts from one of k states drawn
    at its beginning (Reach2D's goals are random per reset); without it each reset is fresh."""
    pcfg = PolicyConfig(obs_size=4, action_size=2, hidden=(8,), activation="tanh")
    goals = {}
    for pool in (0, 2):
        cfg = PPOConfig(num_envs=16, horizon=40, num_epochs=1, num_minibatches=1, value_hidden=(8,),
                        reset_pool=pool, normalizer_warmup=0)
        init, update = make_ppo(Reach2D(), pcfg, cfg)
        s, _ = update(init(jax.random.PRNGKey(0)))  # episodes of 16 steps: every env restarts twice
        goals[pool] = np.unique(np.round(np.asarray(s.env_state.goal), 5), axis=0)
    assert len(goals[2]) <= 2 and len(goals[0]) == 16


def test_gaussian_kl_and_the_adaptive_rate_by_hand():
    """KL of diagonal Gaussians against closed forms; rl_games' adaptive rule at its three branches and bounds."""
    z = jp.zeros(2)
    # equal std 0.5, mean shifted by 0.1 on one axis: 0.1^2 / (2 * 0.25) = 0.02
    assert abs(float(gaussian_kl(z, jp.log(0.5) + z, jp.array([0.1, 0.0]), jp.log(0.5) + z)) - 0.02) < 1e-6
    # N(0, 1) || N(0, 2) per axis: log 2 + 1 / 8 - 1 / 2
    assert abs(float(gaussian_kl(z[:1], z[:1], z[:1], jp.log(2.0) + z[:1])) - (np.log(2) - 0.375)) < 1e-6
    rule = lambda lr, kl: float(adaptive_learning_rate(jp.float32(lr), jp.float32(kl), 0.01, (1e-6, 1e-3)))
    np.testing.assert_allclose([rule(1e-4, 0.05), rule(1e-4, 0.001), rule(1e-4, 0.01), rule(1e-4, 0.02)],
                               [1e-4 / 1.5, 1.5e-4, 1e-4, 1e-4], rtol=1e-6)
    np.testing.assert_allclose([rule(9e-4, 0.0), rule(1.2e-6, 1.0)], [1e-3, 1e-6], rtol=1e-6)


def test_adaptive_rate_follows_the_kl_of_each_minibatch():
    """kl_threshold set: a tiny rate (KL ~ 0) grows by 1.5 at each of the 8 minibatch steps of an update,
    a huge one (KL >> threshold) shrinks; the rate is reported, and a bad start rate is refused."""
    env = Reach2D()
    pcfg = PolicyConfig(obs_size=4, action_size=2, hidden=(8,), activation="tanh", log_std_init=-1.0)
    rates = {}
    for lr in (1e-6, 1.0):
        cfg = PPOConfig(num_envs=8, horizon=8, num_epochs=2, num_minibatches=4, learning_rate=lr,
                        value_hidden=(8,), normalizer_warmup=0, kl_threshold=0.008, lr_bounds=(1e-7, 1.0))
        init, update = make_ppo(env, pcfg, cfg)
        _, m = update(init(jax.random.PRNGKey(0)))
        rates[lr] = float(m["learning_rate"])
    np.testing.assert_allclose(rates[1e-6], 1e-6 * 1.5 ** 8, rtol=1e-5)
    assert rates[1.0] < 1.0 / 1.5
    bad = PPOConfig(num_envs=8, horizon=8, learning_rate=1e-2, kl_threshold=0.008, lr_bounds=(1e-7, 1e-3))
    with pytest.raises(ValueError, match="learning_rate 0.01 is outside lr_bounds"):
        make_ppo(env, pcfg, bad)


def test_a_constant_rate_run_resumes_under_the_adaptive_rate_from_its_weights(tmp_path):
    """A run saved with a constant rate, resumed with kl_threshold set: the optimizer layouts differ, so the
    policy comes back from `weights` and Adam starts afresh at the configured rate; the same layout resumes all."""
    from hoijax.train.expert import resume_state, save_run
    from hoijax.train.ppo import learning_rate_of

    env = Reach2D()
    pcfg = PolicyConfig(obs_size=4, action_size=2, hidden=(8,), activation="tanh", log_std_init=-1.0)
    const = PPOConfig(num_envs=8, horizon=4, num_epochs=1, num_minibatches=1, learning_rate=1e-3,
                      value_hidden=(8,), normalizer_warmup=0)
    init, update = make_ppo(env, pcfg, const)
    s, _ = update(init(jax.random.PRNGKey(0)))
    save_run(tmp_path, s, {})
    lines = []
    init_a, _ = make_ppo(env, pcfg, dataclasses.replace(const, learning_rate=2e-4, kl_threshold=0.01))
    r = resume_state(tmp_path, init_a(jax.random.PRNGKey(1)), lines.append)
    assert int(r.updates) == 1 and "resuming from the weights" in lines[0]
    np.testing.assert_array_equal(jax.tree.leaves(r.policy)[0], jax.tree.leaves(s.policy)[0])
    assert abs(float(learning_rate_of(r.opt_state)) - 2e-4) < 1e-9
    same = resume_state(tmp_path, init(jax.random.PRNGKey(1)), lines.append)
    assert "at update 1" in lines[-1] and learning_rate_of(same.opt_state) is None
    np.testing.assert_array_equal(jax.tree.leaves(same.opt_state)[-1], jax.tree.leaves(s.opt_state)[-1])


def test_clip_counts_and_new_library_weights_take_effect_without_a_new_env():
    pcfg = PolicyConfig(obs_size=2, action_size=1, hidden=(4,), activation="tanh", log_std_init=-1.0)
    cfg = PPOConfig(num_envs=16, horizon=8, num_epochs=1, num_minibatches=2, value_hidden=(4,))
    draw = lambda d, k: jax.random.choice(k, 2, p=d["weight"])  # noqa: E731
    env = TwoClips({"weight": jp.asarray([0.5, 0.5], jp.float32)}, draw)
    init, update = make_ppo(env, pcfg, cfg, num_clips=2)
    s, m = update(init(jax.random.PRNGKey(0)))
    steps, fails = np.asarray(m["clip_steps"]), np.asarray(m["clip_failures"])
    assert steps.sum() == 16 * 8 and steps.min() > 0
    assert fails[0] == 0 and fails[1] == steps[1]  # truncations are not failures; every clip-1 step fails
    only_0 = {"weight": jp.asarray([1.0, 0.0], jp.float32)}
    s, m = update(s, only_0)  # envs in clip 1 play one more step, then restart in clip 0
    assert np.asarray(m["clip_steps"])[1] <= 16
    s, m = update(s, only_0)
    assert np.asarray(m["clip_steps"]).tolist() == [128, 0]
    s, m = update(s)  # back to the env's own data
    assert np.asarray(m["clip_steps"])[1] > 0


def test_policy_frozen_until_holds_the_policy_while_the_value_learns():
    """policy_frozen_until 3: updates 1-3 (s.updates 0-2) move the value only, not the policy or the
    observation normaliser (what the policy acts with); the next one moves both."""
    pcfg = PolicyConfig(obs_size=4, action_size=2, hidden=(8,), activation="tanh", log_std_init=-1.0)
    cfg = PPOConfig(num_envs=8, horizon=4, num_epochs=1, num_minibatches=1, learning_rate=1e-2, value_hidden=(8,),
                    normalizer_warmup=0, policy_frozen_until=3)
    init, update = make_ppo(Reach2D(), pcfg, cfg)
    s = init(jax.random.PRNGKey(4))
    leaves = jax.tree.leaves
    same = lambda a, b: all(np.array_equal(x, y) for x, y in zip(leaves(a), leaves(b), strict=True))
    p0, n0 = s.policy, s.norm
    for _ in range(3):
        v_before = s.value
        s, _ = update(s)
        assert same(p0, s.policy) and same(n0, s.norm)
        assert not same(v_before, s.value)
    s, _ = update(s)
    assert not same(p0, s.policy) and not same(n0, s.norm)


def test_a_run_starts_from_a_shipped_checkpoint(tmp_path):
    """export_expert keeps the value net and the failure-sampling hazards; init_from puts policy, value,
    normaliser and counters back (float16-rounded); an export without a value net holds the policy for
    value_warmup updates past its count, and a resumed run keeps that hold."""
    from hoijax.experts.shipped import export_expert
    from hoijax.train.expert import ExpertRunConfig, _start_config, init_from, save_run

    env = Reach2D()
    pcfg = PolicyConfig(obs_size=4, action_size=2, hidden=(8,), activation="tanh", log_std_init=-1.0)
    cfg = PPOConfig(num_envs=8, horizon=4, num_epochs=1, num_minibatches=1, learning_rate=1e-2, value_hidden=(8,),
                    normalizer_warmup=0)
    init, update = make_ppo(env, pcfg, cfg)
    s = init(jax.random.PRNGKey(0))
    for _ in range(2):
        s, _ = update(s)
    run_cfg = ExpertRunConfig(ppo=cfg, hidden=(8,), value_warmup=5)
    meta = {"expert": "full_body", "policy": dataclasses.asdict(pcfg),
            "config": json.loads(json.dumps(dataclasses.asdict(run_cfg)))}
    save_run(tmp_path / "run", s, meta)
    (tmp_path / "run" / "clip_sampling.json").write_text('{"a": 1}')
    out = export_expert(tmp_path / "run", tmp_path / "ship", card="cpu (test)")
    assert (out / "clip_sampling.json").read_text() == '{"a": 1}'
    f16 = lambda t: [np.asarray(x).astype(np.float16).astype(np.float32) for x in jax.tree.leaves(t)]
    lines = []
    r, fits = init_from(init(jax.random.PRNGKey(1)), out, pcfg, (8,), lines.append)
    assert fits and int(r.updates) == 2 and int(r.env_steps) == 2 * 32 and "with its value net" in lines[0]
    for want, got in ((s.policy, r.policy), (s.value, r.value)):
        for a, b in zip(f16(want), jax.tree.leaves(got), strict=True):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(r.norm.mean, s.norm.mean, rtol=1e-6)
    assert _start_config(run_cfg, tmp_path / "fresh", out).ppo.policy_frozen_until == 0
    refit = dataclasses.replace(run_cfg, refit_value=True)  # the shipped value net kept, refitted 5 updates
    assert _start_config(refit, tmp_path / "fresh", out, lines.append).ppo.policy_frozen_until == 2 + 5
    assert "its value net refits" in lines[-1]
    # value widths that differ from the shipped net's: a fresh value net, the policy held 5 updates
    wide = dataclasses.replace(run_cfg, ppo=dataclasses.replace(cfg, value_hidden=(16,)))
    assert _start_config(wide, tmp_path / "fresh", out, lines.append).ppo.policy_frozen_until == 2 + 5
    init_w, _ = make_ppo(env, pcfg, wide.ppo)
    _, fits = init_from(init_w(jax.random.PRNGKey(1)), out, pcfg, (16,), lines.append)
    assert not fits and "a fresh value net" in lines[-1]
    held = _start_config(wide, tmp_path / "fresh", out)
    meta_held = {**meta, "config": json.loads(json.dumps(dataclasses.asdict(held)))}
    save_run(tmp_path / "resumed", s, meta_held)
    assert _start_config(wide, tmp_path / "resumed", None).ppo.policy_frozen_until == 7
    # an export of a run held until 6 after a 5-update warm-up: its policy is that of update 6 - 5 = 1
    held8 = dataclasses.replace(run_cfg, ppo=dataclasses.replace(cfg, policy_frozen_until=6))
    save_run(tmp_path / "held8", s, {**meta, "config": json.loads(json.dumps(dataclasses.asdict(held8))),
                                     "init_from": {"ppo_updates": 0, "env_steps": 640, "train_wall_s": 100.0}})
    # its log counts on from the start's 640 steps: two updates of 32 steps at 16 steps/s, 2 s each
    rows = [{"update": i, "env_steps": 640 + 32 * i, "steps_per_s": 16.0} for i in (1, 2)]
    (tmp_path / "held8" / "log.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    m2 = json.loads((export_expert(tmp_path / "held8", tmp_path / "ship2", card="cpu (test)")
                     / "manifest.json").read_text())
    assert m2["policy_updates"] == 1 and m2["train_wall_s"] == pytest.approx(104.0)
    assert json.loads((out / "manifest.json").read_text())["policy_updates"] == 2
    other = PolicyConfig(obs_size=4, action_size=2, hidden=(16,), activation="tanh")
    with pytest.raises(ValueError, match="hidden \\[8\\]"):
        init_from(r, out, other, (8,))


def test_set_matmul_precision_sets_jax_config_and_refuses_unknown_names():
    from hoijax.train.ppo import set_matmul_precision

    before = jax.config.jax_default_matmul_precision
    try:
        set_matmul_precision("highest")
        assert jax.config.jax_default_matmul_precision == "highest"
        set_matmul_precision("default")  # JAX's own choice (TF32 on recent NVIDIA GPUs)
        assert jax.config.jax_default_matmul_precision is None
        with pytest.raises(ValueError, match="'tf16'"):
            set_matmul_precision("tf16")
    finally:
        jax.config.update("jax_default_matmul_precision", before)


def test_value_check_returns_by_hand():
    """experiments/value_check.py's returns: G_t = r_t + gamma G_{t+1} from the bootstrap value after the end."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "experiments" / "value_check.py"
    spec = importlib.util.spec_from_file_location("value_check", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    # G_2 = 3 + 0.5 * 8 = 7, G_1 = 0 + 0.5 * 7 = 3.5, G_0 = 1 + 0.5 * 3.5 = 2.75
    np.testing.assert_allclose(mod.discounted_returns(np.array([1.0, 0.0, 3.0]), 8.0, 0.5), [2.75, 3.5, 7.0])
