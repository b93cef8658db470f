"""PPO (Schulman et al. 2017) for hoijax's policies: jitted rollouts of a vmapped env, GAE, clipped surrogate.

A small fork of brax's PPO rather than brax itself, for three reasons: the policies here are hoijax's own
pytrees (experts.policy, and later the composer whose "action" is a function of two frozen experts), the
env resets by reference-state initialisation on every episode end (a fresh clip and start time, not a
stored first state), and the whole training state must checkpoint and resume mid-run (train/checkpoint).

Settings follow rl_games as PHC/InterMimic use it where they matter: gamma 0.99, lambda 0.95, horizon 32,
clip 0.2, Adam at 2e-5 (or rl_games' KL-adaptive rate, `PPOConfig.kl_threshold`), fixed exploration std,
observation normalisation (updated from each rollout; the first update fits it alone), large minibatches,
normalised advantages, the bounds loss on the action mean (coefficient 10, soft bound 1), gradient clipping
(per network, so the value error does not shrink the policy's step). An episode that ends without failing
(the env's `info["truncated"]`: the time limit, or the reference clip ran out) is bootstrapped, since nothing
in the observation announces the end: that step's reward becomes r + gamma V(s_t), the value of the state the
action was taken in, as rl_games' value bootstrap on time-outs does (`PPOConfig.truncation_value`). Failures
(terminations) end with value 0. Bootstrapping from V(s'), the state the clip ended in, diverged: s' is never
a training sample (the env resets), so its value is extrapolated, and each rollout fed that extrapolation
back into the states before it. Session 30 measured V(s') = 113 at the end of the DeepMimic jump, above the
1 / (1 - gamma) = 100 that rewards of at most 1 allow, and 580 after 925 more updates; the full-body run's
mean value rose 8.5 -> 62 over 1,800 updates and its value loss 2.5 -> 550 (docs/EXPERTS.md).
Any env with `reset(key) -> State`, `step(State, action) -> State` (State with obs, reward, done,
metrics) and `observation_size` / `action_size` works (a toy env tests the algorithm). An env that holds
large arrays (a motion library) exposes them as `env.data()` and `env.bind(data) -> env`: they are then
passed to the jitted update as an argument instead of being baked into the program as constants.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp
import numpy as np
import optax
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from hoijax.envs.core import select_envs, take_envs
from hoijax.experts.policy import (
    MLP,
    MCPConfig,
    Normalizer,
    PolicyConfig,
    apply_policy,
    init_any,
    normalize,
    update_normalizer,
)


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    num_envs: int = 4096
    horizon: int = 32
    num_epochs: int = 5
    num_minibatches: int = 4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    value_coef: float = 1.0
    entropy_coef: float = 0.0  # the std is fixed: no entropy bonus
    learning_rate: float = 2e-5  # PHC's and InterMimic's rl_games rate
    # updates that only fit the observation normaliser (policy, value and Adam state left as they were):
    # the first rollout is otherwise normalised by the initial statistics (mean 0, var 1), and the first
    # gradient steps on raw observations moved the mean action by ~0.3 (KL ~1e3 at log-std -2.9, H100 run)
    normalizer_warmup: int = 1
    # the update count before which the policy and the observation normaliser are held (the value learns):
    # a run started from a shipped policy without its value net first fits a value to that policy
    # (train.expert.init_from), and the policy it acts with stays the one that was shipped and evaluated
    policy_frozen_until: int = 0
    max_grad_norm: float = 1.0  # clips the policy's and the value's gradient each to this global norm
    bounds_loss_coef: float = 10.0  # rl_games' bound loss (PHC, InterMimic): sum of relu(|mu| - 1)^2
    bootstrap_truncation: bool = True  # r + gamma V on truncated steps (module docstring)
    # which V: "state", V(s_t) of the step's own observation (rl_games); "next", V(s') of the observation the
    # episode ended in (hoijax before session 30; it diverged, module docstring)
    truncation_value: str = "state"
    value_hidden: tuple[int, ...] = (1024, 512)
    reward_scale: float = 1.0
    # envs that end take a fresh start state from a pool of this many, drawn once per rollout (0: a fresh
    # reset of every env at every step, of which only the ended ones are kept). A reset costs a physics
    # forward; with done fractions of a few percent the pool does ~horizon x fewer of them.
    reset_pool: int = 0
    # rl_games' adaptive schedule (its default "legacy" form): after each minibatch the rate is divided by
    # 1.5 when that minibatch's KL (of the Gaussians, as rl_games' policy_kl) exceeds 2 kl_threshold,
    # multiplied by 1.5 below kl_threshold / 2, and kept within lr_bounds. None: a constant rate (PHC,
    # InterMimic). The KL a fixed-std policy takes per update depends on the batch size as well as the rate
    # (docs/EXPERTS.md), so no one constant fits both a 64-env CPU run and a 4096-env GPU run.
    kl_threshold: float | None = None
    lr_bounds: tuple[float, float] = (1e-7, 1e-3)


@struct.dataclass
class PPOState:
    policy: dict
    value: dict
    norm: Normalizer
    opt_state: optax.OptState
    env_state: object  # the batched env State
    key: jax.Array
    updates: jax.Array  # number of PPO updates done
    # control steps simulated (all envs). float32, not int32 (which wraps at 2**31, 16k updates of 4096 x 32):
    # sums of a batch of 2**k * odd steps stay exact up to 2**(24 + k), 2**41 for 4096 envs x 32 steps
    env_steps: jax.Array


def _value_net(cfg: PPOConfig) -> MLP:
    return MLP(tuple(cfg.value_hidden), 1, "relu")


def init_value(key, cfg: PPOConfig, obs_size: int) -> dict:
    """Fresh parameters of the value MLP (widths cfg.value_hidden, ReLU) for observations of obs_size."""
    return _value_net(cfg).init(key, jp.zeros((1, obs_size)))["params"]


def gaussian_kl(mu0, log_std0, mu1, log_std1):
    """KL(N(mu0, std0) || N(mu1, std1)) of diagonal Gaussians, summed over the action's last axis."""
    var0, var1 = jp.exp(2 * log_std0), jp.exp(2 * log_std1)
    return jp.sum(log_std1 - log_std0 + (var0 + (mu0 - mu1) ** 2) / (2 * var1) - 0.5, -1)


def _log_prob(a, mu, log_std):
    return jp.sum(-0.5 * ((a - mu) / jp.exp(log_std)) ** 2 - log_std - 0.5 * jp.log(2 * jp.pi), -1)


def clip_each_by_global_norm(max_norm: float) -> optax.GradientTransformation:
    """Clip every element of a tuple of gradient trees (policy, value) to `max_norm` on its own."""
    inner = optax.clip_by_global_norm(max_norm)

    def update(updates, state, params=None):
        return tuple(inner.update(u, inner.init(u))[0] for u in updates), state

    return optax.GradientTransformation(lambda params: optax.EmptyState(), update)


MATMUL_PRECISIONS = ("default", "tensorfloat32", "float32", "highest")


def set_matmul_precision(name: str) -> None:
    """Set JAX's default float32 matmul precision for the whole process ("default" leaves JAX's own).

    JAX computes float32 dots in TF32 on recent NVIDIA GPUs unless told otherwise; MuJoCo C, where the
    experts are evaluated, computes in float64. "highest" asks for true float32 on the GPU too. What it
    costs and whether it changes training are unmeasured (experiments/bench_env.py --matmul-precision).
    """
    if name not in MATMUL_PRECISIONS:
        raise ValueError(f"matmul precision {name!r}; expected one of {list(MATMUL_PRECISIONS)}")
    jax.config.update("jax_default_matmul_precision", None if name == "default" else name)


def adaptive_learning_rate(lr, kl, threshold: float, bounds: tuple[float, float]):
    """rl_games' AdaptiveScheduler: lr / 1.5 if kl > 2 threshold, lr x 1.5 if kl < threshold / 2, clipped."""
    lr = jp.where(kl > 2.0 * threshold, lr / 1.5, jp.where(kl < 0.5 * threshold, lr * 1.5, lr))
    return jp.clip(lr, bounds[0], bounds[1])


def learning_rate_of(opt_state) -> jax.Array | None:
    """The adaptive rate held in a PPO optimizer state (None for a constant rate)."""
    inner = opt_state[1]
    return inner.hyperparams["learning_rate"] if hasattr(inner, "hyperparams") else None


def _with_learning_rate(opt_state, lr):
    inner = opt_state[1]
    return (opt_state[0], inner._replace(hyperparams={**inner.hyperparams, "learning_rate": lr}))


def bounds_loss(mu: jax.Array, soft_bound: float = 1.0) -> jax.Array:
    """rl_games' bound loss: mean over samples of sum_j (relu(mu_j - b)^2 + relu(-b - mu_j)^2). The env clips
    actions to [-1, 1], so a mean beyond the bound gets no signal from the reward and may drift."""
    high, low = jp.maximum(mu - soft_bound, 0.0), jp.minimum(mu + soft_bound, 0.0)
    return jp.mean(jp.sum(high ** 2 + low ** 2, -1))


def truncation_bootstrap(reward, truncated, value, gamma: float):
    """r + gamma V where the episode was truncated (not failed), else r (V: PPOConfig.truncation_value's)."""
    return reward + gamma * jp.where(truncated, value, 0.0)


def _truncated(state):
    info = getattr(state, "info", None)
    return info.get("truncated") if isinstance(info, dict) else None


def gae(rewards, values, dones, last_value, gamma: float, lam: float):
    """Generalised advantage estimates (Schulman et al. 2016) over a (H, N) rollout; returns (adv, returns)."""

    def back(carry, x):
        adv_next, v_next = carry
        r, v, d = x
        nonterminal = 1.0 - d
        delta = r + gamma * v_next * nonterminal - v
        adv = delta + gamma * lam * nonterminal * adv_next
        return (adv, v), adv

    _, adv = jax.lax.scan(back, (jp.zeros_like(last_value), last_value), (rewards, values, dones), reverse=True)
    return adv, adv + values


def env_mesh(devices=None) -> Mesh:
    """A 1-D mesh ('envs') over the given (default: all, across processes) devices."""
    return Mesh(np.asarray(jax.devices() if devices is None else devices), ("envs",))


def agreed(flag: bool) -> bool:
    """Process 0's `flag` on every process. A multi-process run that stopped on each process's own clock or
    STOP file would leave the others waiting in the next update's collectives."""
    if jax.process_count() == 1:
        return bool(flag)
    from jax.experimental import multihost_utils

    return bool(multihost_utils.broadcast_one_to_all(np.asarray(flag, np.int32)))


def make_ppo(env, policy_cfg: PolicyConfig | MCPConfig, cfg: PPOConfig = PPOConfig(), mesh: Mesh | None = None,
             num_clips: int = 0, time_bins: int = 1):
    """(init(key) -> PPOState, update(PPOState[, data]) -> (PPOState, metrics)); update is jitted.

    With a `mesh`, the env batch (and every per-env array of the rollout) is split over its devices and
    the parameters are replicated; XLA inserts the gradient all-reduce, so one update is the same
    computation as on one device for the same total batch and seed (up to float summation order).
    A bindable env (`env.data()`, `env.bind(data)`) takes new data of the same shapes at every update
    without recompiling (train.sampling changes the library's clip weights so). With `num_clips`, the
    metrics also hold (num_clips,) counts over the rollout, by the env's `info["clip"]`: `clip_steps`
    (control steps played) and `clip_failures` (episodes ended by a termination, not a truncation).
    With `time_bins` > 1 they also hold `cell_steps` and `cell_failures`, (num_clips * time_bins,) counts by
    clip and by the env's `time_bin(info)` of the step (a failure counts in the bin it happened in).
    """
    if policy_cfg.obs_size != env.observation_size or policy_cfg.action_size != env.action_size:
        raise ValueError(f"policy sizes ({policy_cfg.obs_size}, {policy_cfg.action_size}) do not match the env's "
                         f"({env.observation_size}, {env.action_size})")
    if cfg.truncation_value not in ("state", "next"):
        raise ValueError(f"truncation_value {cfg.truncation_value!r}; expected 'state' or 'next'")
    value_net = _value_net(cfg)
    if cfg.kl_threshold is None:  # the optimizer state keeps the layout of runs saved before the schedule
        adam = optax.adam(cfg.learning_rate)
    else:  # the rate lives in the optimizer state, so it is checkpointed and resumed with it
        if not 0 < cfg.lr_bounds[0] <= cfg.learning_rate <= cfg.lr_bounds[1]:
            raise ValueError(f"learning_rate {cfg.learning_rate} is outside lr_bounds {cfg.lr_bounds}")
        adam = optax.inject_hyperparams(optax.adam)(learning_rate=cfg.learning_rate)
    opt = optax.chain(clip_each_by_global_norm(cfg.max_grad_norm), adam)
    bindable = hasattr(env, "bind") and hasattr(env, "data")
    if mesh is not None and cfg.num_envs % mesh.size:
        raise ValueError(f"num_envs {cfg.num_envs} is not divisible by the {mesh.size} devices of the mesh")

    def shard_envs(tree):
        """Constrain leading-axis-num_envs arrays to be split over the mesh (no-op without one)."""
        if mesh is None:
            return tree
        split = NamedSharding(mesh, PartitionSpec("envs"))
        return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, split)
                            if getattr(x, "ndim", 0) and x.shape[0] == cfg.num_envs else x, tree)

    def shard_rows(tree):
        """Split every leaf's first axis (the samples of a minibatch) over the mesh (no-op without one):
        otherwise each device would compute the whole minibatch's gradient."""
        if mesh is None:
            return tree
        split = NamedSharding(mesh, PartitionSpec("envs"))
        return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, split), tree)
    data0 = env.data() if bindable else None
    batch = cfg.num_envs * cfg.horizon
    if batch % cfg.num_minibatches:
        raise ValueError(f"num_envs x horizon = {batch} is not divisible by num_minibatches {cfg.num_minibatches}")
    if mesh is not None and (batch // cfg.num_minibatches) % mesh.size:
        raise ValueError(f"a minibatch of {batch // cfg.num_minibatches} samples does not split over the "
                         f"{mesh.size} devices of the mesh")

    def init(key) -> PPOState:
        k_pol, k_val, k_env, k_run = jax.random.split(key, 4)
        policy, norm = init_any(k_pol, policy_cfg)
        value = init_value(k_val, cfg, policy_cfg.obs_size)
        def reset_all(keys, data):
            return shard_envs(jax.vmap((env.bind(data) if bindable else env).reset)(keys))

        reset_all = jax.jit(reset_all)
        env_state = reset_all(jax.random.split(k_env, cfg.num_envs), data0)
        return PPOState(policy, value, norm, opt.init((policy, value)), env_state, k_run, jp.zeros((), jp.int32),
                        jp.zeros((), jp.float32))

    def value_fn(value, norm, obs):
        return value_net.apply({"params": value}, normalize(norm, obs))[..., 0]

    def rollout(s: PPOState, e):
        reset, step = jax.vmap(e.reset), jax.vmap(e.step)
        key, pool = s.key, None
        if cfg.reset_pool:
            key, k_pool = jax.random.split(key)
            pool = reset(jax.random.split(k_pool, cfg.reset_pool))

        def fresh_states(k):
            if pool is None:
                return reset(jax.random.split(k, cfg.num_envs))
            pick = jax.random.randint(k, (cfg.num_envs,), 0, cfg.reset_pool)
            return take_envs(pool, pick)

        def one(carry, _):
            env_state, key = carry
            key, k_act, k_reset = jax.random.split(key, 3)
            obs = env_state.obs
            a, ex = apply_policy(s.policy, s.norm, obs, False, k_act, policy_cfg)
            v = value_fn(s.value, s.norm, obs)
            nxt = step(env_state, ex.get("env_action", a))  # an MCP composite's RL action is its weights
            reward = nxt.reward * cfg.reward_scale
            truncated = _truncated(nxt) if cfg.bootstrap_truncation else None
            if truncated is not None:  # "next": V of the state the episode ended in, before the reset replaces it
                boot = v if cfg.truncation_value == "state" else value_fn(s.value, s.norm, nxt.obs)
                reward = truncation_bootstrap(reward, truncated, boot, cfg.gamma)
            fresh = fresh_states(k_reset)
            done = nxt.done > 0
            env_next = shard_envs(select_envs(done, fresh, nxt))
            out = {"obs": obs, "action": a, "log_prob": ex["log_prob"], "mu": ex["mu"], "value": v,
                   "reward": reward, "done": nxt.done, "episode_reward": nxt.reward}
            if num_clips:
                failed = (done & ~nxt.info["truncated"]).astype(jp.float32)
                cell = nxt.info["clip"] * time_bins
                if time_bins > 1:
                    cell = cell + jax.vmap(e.time_bin)(nxt.info)
                count = lambda w: jp.zeros(num_clips * time_bins, jp.float32).at[cell].add(w)  # noqa: E731
                out["cell_steps"], out["cell_failures"] = count(jp.ones_like(failed)), count(failed)
            return (env_next, key), out

        (env_state, key), traj = jax.lax.scan(one, (s.env_state, key), None, length=cfg.horizon)
        return env_state, key, traj

    def loss_fn(params, norm, mb, old_log_std):
        policy, value = params
        _, ex = apply_policy(policy, norm, mb["obs"], True, None, policy_cfg)
        logp = _log_prob(mb["action"], ex["mu"], ex["log_std"])
        ratio = jp.exp(logp - mb["log_prob"])
        adv = mb["adv"]
        surrogate = jp.minimum(ratio * adv, jp.clip(ratio, 1 - cfg.clip_eps, 1 + cfg.clip_eps) * adv)
        v = value_fn(value, norm, mb["obs"])
        v_loss = jp.mean((v - mb["ret"]) ** 2)
        entropy = jp.mean(jp.sum(ex["log_std"] + 0.5 * jp.log(2 * jp.pi * jp.e), -1))
        b_loss = bounds_loss(ex["mu"])
        loss = (-jp.mean(surrogate) + cfg.value_coef * v_loss - cfg.entropy_coef * entropy
                + cfg.bounds_loss_coef * b_loss)
        return loss, {"policy_loss": -jp.mean(surrogate), "value_loss": v_loss, "bounds_loss": b_loss,
                      "clip_frac": jp.mean(jp.abs(ratio - 1) > cfg.clip_eps),
                      "approx_kl": jp.mean(mb["log_prob"] - logp),
                      "kl": jp.mean(gaussian_kl(mb["mu"], old_log_std, ex["mu"], ex["log_std"]))}

    @jax.jit
    def _update(s: PPOState, data):
        env_state, key, traj = rollout(s, env.bind(data) if bindable else env)
        last_v = value_fn(s.value, s.norm, env_state.obs)
        adv, ret = gae(traj["reward"], traj["value"], traj["done"], last_v, cfg.gamma, cfg.gae_lambda)
        norm = update_normalizer(s.norm, traj["obs"])  # used from the next rollout on
        flat = {k: traj[k].reshape((batch,) + traj[k].shape[2:]) for k in ("obs", "action", "log_prob", "mu")}
        old_log_std = apply_policy(s.policy, s.norm, flat["obs"][:1], True, None, policy_cfg)[1]["log_std"][0]
        flat["adv"] = ((adv - adv.mean()) / (adv.std() + 1e-8)).reshape(batch)
        flat["ret"] = ret.reshape(batch)

        def epoch(carry, k):
            params, opt_state = carry
            perm = jax.random.permutation(k, batch).reshape(cfg.num_minibatches, -1)

            def minibatch(c, idx):
                params, opt_state = c
                mb = shard_rows(jax.tree.map(lambda x: x[idx], flat))
                # the rollout's normaliser: the stored log-probs were computed with it
                (_, info), grads = jax.value_and_grad(loss_fn, has_aux=True)(params, s.norm, mb, old_log_std)
                upd, opt_state = opt.update(grads, opt_state, params)
                if cfg.kl_threshold is not None:  # the rate for the next minibatch, from this one's KL
                    lr = adaptive_learning_rate(learning_rate_of(opt_state), info["kl"], cfg.kl_threshold,
                                                cfg.lr_bounds)
                    opt_state = _with_learning_rate(opt_state, lr)
                return (optax.apply_updates(params, upd), opt_state), info

            return jax.lax.scan(minibatch, (params, opt_state), perm)

        key, k_ep = jax.random.split(key)
        (params, opt_state), infos = jax.lax.scan(epoch, ((s.policy, s.value), s.opt_state),
                                                  jax.random.split(k_ep, cfg.num_epochs))
        live = s.updates >= cfg.normalizer_warmup
        keep = lambda new, old: jax.tree.map(lambda n, o: jp.where(live, n, o), new, old)
        params, opt_state = keep(params, (s.policy, s.value)), keep(opt_state, s.opt_state)
        held = s.updates < cfg.policy_frozen_until
        hold = lambda new, old: jax.tree.map(lambda n, o: jp.where(held, o, n), new, old)
        params, norm = (hold(params[0], s.policy), params[1]), hold(norm, s.norm)
        metrics = {k: jp.mean(v) for k, v in infos.items()}
        # the KL of the first minibatch, before any step, is the rollout's policy against the learner's on the same
        # samples (0 up to rounding: anything more is a mismatch); that of the last is how far the update went
        metrics.update(kl_start=infos["kl"][0, 0], kl_end=infos["kl"][-1, -1])
        metrics.update(reward=jp.mean(traj["episode_reward"]), done_frac=jp.mean(traj["done"]),
                       value=jp.mean(traj["value"]))
        if cfg.kl_threshold is not None:
            metrics["learning_rate"] = learning_rate_of(opt_state)
        if num_clips:
            steps, fails = traj["cell_steps"].sum(0), traj["cell_failures"].sum(0)
            by_clip = lambda c: c.reshape(num_clips, time_bins).sum(1)  # noqa: E731
            metrics.update(clip_steps=by_clip(steps), clip_failures=by_clip(fails))
            if time_bins > 1:
                metrics.update(cell_steps=steps, cell_failures=fails)
        new = PPOState(params[0], params[1], norm, opt_state, env_state, key, s.updates + 1,
                       s.env_steps + batch)
        return new, metrics

    def update(s: PPOState, data=None):
        return _update(s, data0 if data is None else data)

    return init, update
