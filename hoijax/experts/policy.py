"""Expert policies: Flax MLPs with a Gaussian head and an rl_games-style running observation normaliser.

Sizes follow the paper's supplementary hyper-parameter table: PHC+ primitives and composer [2048, 1536,
1024, 1024, 512, 512] with SiLU (PHC im_mcp_big.yaml), InterMimic [1024, 1024, 512] + linear with ReLU
(InterMimic train/rlg/omomo.yaml); both keep a fixed log-std of -2.9 (sigma_init const -2.9, fixed_sigma,
learn_sigma False). Parameters are plain dicts:

    policy: {"mlp": {"hidden_0": {"kernel", "bias"}, ..., "mu": {...}}, "log_std": (A,)}
    mcp:    {"primitives": {"hidden_0": ... stacked on a leading (P,) axis}, "composer": {...},
             "log_std": (P,), "primitive_norm": Normalizer with (P, obs) statistics}
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jp
from flax import struct

ACTIVATIONS = {"relu": nn.relu, "silu": nn.silu, "elu": nn.elu, "tanh": jp.tanh, "none": lambda x: x}


# -- observation normaliser ------------------------------------------------------------------------------------
@struct.dataclass
class Normalizer:
    """rl_games RunningMeanStd: y = clip((x - mean) / sqrt(var + eps), -clip, clip)."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array
    epsilon: float = struct.field(pytree_node=False, default=1e-5)
    clip: float = struct.field(pytree_node=False, default=5.0)


def init_normalizer(size: int) -> Normalizer:
    """rl_games' initial statistics: mean 0, var 1, count 1."""
    return Normalizer(jp.zeros(size), jp.ones(size), jp.ones(()))


def normalize(norm: Normalizer, obs):
    if obs.shape[-1] != norm.mean.shape[-1]:
        raise ValueError(f"observation size {obs.shape[-1]} != normaliser size {norm.mean.shape[-1]}")
    return jp.clip((obs - norm.mean) / jp.sqrt(norm.var + norm.epsilon), -norm.clip, norm.clip)


def update_normalizer(norm: Normalizer, batch) -> Normalizer:
    """Chan et al.'s parallel mean/var merge with the batch's unbiased variance (rl_games' update)."""
    x = batch.reshape(-1, batch.shape[-1])
    n = x.shape[0]
    b_mean, b_var = jp.mean(x, 0), jp.var(x, 0, ddof=1)
    tot = norm.count + n
    delta = b_mean - norm.mean
    m2 = norm.var * norm.count + b_var * n + delta ** 2 * norm.count * n / tot
    return norm.replace(mean=norm.mean + delta * n / tot, var=m2 / tot, count=tot)


# -- networks --------------------------------------------------------------------------------------------------
class MLP(nn.Module):
    """Dense layers `hidden_i` with an activation after each, then a linear `mu` (optionally activated)."""

    hidden: Sequence[int]
    out: int
    activation: str = "relu"
    final_activation: bool = False

    @nn.compact
    def __call__(self, x):
        act = ACTIVATIONS[self.activation]
        for i, h in enumerate(self.hidden):
            x = act(nn.Dense(h, name=f"hidden_{i}")(x))
        x = nn.Dense(self.out, name="mu")(x)
        return act(x) if self.final_activation else x


@dataclasses.dataclass(frozen=True)
class PolicyConfig:
    obs_size: int = 3198
    action_size: int = 153
    hidden: tuple[int, ...] = (1024, 1024, 512)  # InterMimic
    activation: str = "relu"
    log_std_init: float = -2.9  # rl_games const_initializer val (PHC and InterMimic)
    learn_std: bool = False  # False: fixed exploration std (fixed_sigma, learn_sigma False)
    log_std_bounds: tuple[float, float] = (-5.0, 0.5)  # learned log-std is clipped into these

    def __post_init__(self):
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {self.activation!r}; choose from {sorted(ACTIVATIONS)}")


PHC_PRIMITIVE = PolicyConfig(obs_size=574, action_size=69, hidden=(2048, 1536, 1024, 1024, 512, 512),
                             activation="silu")
INTERMIMIC = PolicyConfig()


def _net(cfg: PolicyConfig) -> MLP:
    return MLP(tuple(cfg.hidden), cfg.action_size, cfg.activation)


def _net_from_params(mlp: dict, activation: str, final_activation: bool = False) -> MLP:
    n = len([k for k in mlp if k.startswith("hidden_")])
    hidden = tuple(int(mlp[f"hidden_{i}"]["bias"].shape[-1]) for i in range(n))
    return MLP(hidden, int(mlp["mu"]["bias"].shape[-1]), activation, final_activation)


def init_policy(key, cfg: PolicyConfig = INTERMIMIC) -> tuple[dict, Normalizer]:
    """Fresh (params, normaliser) for a Gaussian MLP policy."""
    mlp = _net(cfg).init(key, jp.zeros((1, cfg.obs_size)))["params"]
    # a strong float32: a weak-typed leaf here comes back strong from the first update and retraces it
    log_std = jp.full((cfg.action_size,), cfg.log_std_init, jp.float32)
    return {"mlp": mlp, "log_std": log_std}, init_normalizer(cfg.obs_size)


def _log_std(log_std, cfg: PolicyConfig):
    return jp.clip(log_std, *cfg.log_std_bounds) if cfg.learn_std else jax.lax.stop_gradient(log_std)


def _gaussian(mu, log_std, deterministic: bool, key):
    std = jp.exp(log_std)
    if deterministic:
        a = mu
    else:
        a = mu + std * jax.random.normal(key, mu.shape, mu.dtype)
    logp = jp.sum(-0.5 * ((a - mu) / std) ** 2 - log_std - 0.5 * jp.log(2 * jp.pi), -1)
    return a, logp


def apply_policy(params: dict, norm: Normalizer, obs, deterministic: bool, key, cfg: PolicyConfig = INTERMIMIC):
    """(action, extras{mu, log_std, log_prob}) of the Gaussian MLP policy; layer sizes come from params. With an
    MCPConfig, `apply_mcp`'s (weights, extras with the env's action in extras["env_action"])."""
    if isinstance(cfg, MCPConfig):
        return apply_mcp(params, norm, obs, deterministic, key, cfg)
    mu = _net_from_params(params["mlp"], cfg.activation).apply({"params": params["mlp"]}, normalize(norm, obs))
    log_std = jp.broadcast_to(_log_std(params["log_std"], cfg), mu.shape)
    a, logp = _gaussian(mu, log_std, deterministic, key)
    return a, {"mu": mu, "log_std": log_std, "log_prob": logp}


# -- PHC+ multiplicative composition of primitives (MCP) ---------------------------------------------------
@dataclasses.dataclass(frozen=True)
class MCPConfig:
    """PHC+'s composite policy: a composer MLP (`hidden`) whose RL action is one weight per primitive, and
    frozen primitives (`primitive_hidden`; None: the composer's widths, as PHC+) whose actions it sums."""
    obs_size: int = 574
    action_size: int = 69  # the primitives' (the env's) action
    num_primitives: int = 3
    hidden: tuple[int, ...] = (2048, 1536, 1024, 1024, 512, 512)
    activation: str = "silu"
    ending_activation: bool = True  # PHC im_mcp_big: ending_act true, has_softmax false
    softmax: bool = False
    log_std_init: float = -2.9  # on the composer's weights (the RL action of PHC+'s composer)
    primitive_hidden: tuple[int, ...] | None = None

    def __post_init__(self):
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {self.activation!r}; choose from {sorted(ACTIVATIONS)}")
        if self.num_primitives < 1:
            raise ValueError(f"num_primitives {self.num_primitives}: an MCP policy needs at least one primitive")


def stack_normalizers(norms: Sequence[Normalizer]) -> Normalizer:
    """One Normalizer whose statistics have a leading (P,) axis: each primitive keeps the one it trained with."""
    return jax.tree.map(lambda *xs: jp.stack([jp.asarray(x, jp.float32) for x in xs]), *norms)


def init_mcp(key, cfg: MCPConfig = MCPConfig()) -> tuple[dict, Normalizer]:
    kp, kc = jax.random.split(key)
    prim = MLP(cfg.primitive_hidden or cfg.hidden, cfg.action_size, cfg.activation)
    x = jp.zeros((1, cfg.obs_size))
    prims = jax.vmap(lambda k: prim.init(k, x)["params"])(jax.random.split(kp, cfg.num_primitives))
    comp = MLP(cfg.hidden, cfg.num_primitives, cfg.activation, cfg.ending_activation).init(kc, x)["params"]
    log_std = jp.full((cfg.num_primitives,), cfg.log_std_init, jp.float32)
    prim_norm = stack_normalizers([init_normalizer(cfg.obs_size)] * cfg.num_primitives)
    return ({"primitives": prims, "composer": comp, "log_std": log_std, "primitive_norm": prim_norm},
            init_normalizer(cfg.obs_size))


def apply_mcp(params: dict, norm: Normalizer, obs, deterministic: bool, key, cfg: MCPConfig = MCPConfig()):
    """PHC+'s composite: (weights w, extras); w ~ N(composer(obs), std) is the RL action and the env's action is
    extras["env_action"] = sum_i w_i prim_i(obs). The primitives (each with its own normaliser) are frozen: no
    gradient reaches them, so PPO on this policy trains the composer alone."""
    comp = _net_from_params(params["composer"], cfg.activation, cfg.ending_activation)
    w_mu = comp.apply({"params": params["composer"]}, normalize(norm, obs))
    if cfg.softmax:
        w_mu = jax.nn.softmax(w_mu, -1)
    log_std = jp.broadcast_to(jax.lax.stop_gradient(params["log_std"]), w_mu.shape)
    w, logp = _gaussian(w_mu, log_std, deterministic, key)
    prims, prim_norm = jax.lax.stop_gradient((params["primitives"], params["primitive_norm"]))
    prim = _net_from_params(jax.tree_util.tree_map(lambda a: a[0], prims), cfg.activation)
    a_all = jax.vmap(lambda p, n: prim.apply({"params": p}, normalize(n, obs)))(prims, prim_norm)  # (P, ..., A)
    action = jp.einsum("...p,p...a->...a", w, a_all)
    return w, {"mu": w_mu, "log_std": log_std, "log_prob": logp, "env_action": action, "primitive_actions": a_all}


# -- either kind -------------------------------------------------------------------------------------------------
def init_any(key, cfg: PolicyConfig | MCPConfig) -> tuple[dict, Normalizer]:
    """Fresh (params, normaliser) of a Gaussian MLP policy or an MCP composite."""
    return init_mcp(key, cfg) if isinstance(cfg, MCPConfig) else init_policy(key, cfg)


def env_action(params: dict, norm: Normalizer, obs, cfg: PolicyConfig | MCPConfig):
    """The deterministic action an env steps with: the policy mean, or an MCP composite's sum of primitives."""
    a, ex = apply_policy(params, norm, obs, True, jax.random.PRNGKey(0), cfg)
    return ex.get("env_action", a)


def config_from_dict(d: dict) -> PolicyConfig | MCPConfig:
    """A policy config back from `dataclasses.asdict` (JSON lists become tuples); MCP by its num_primitives."""
    d = dict(d)
    for k in ("hidden", "log_std_bounds", "primitive_hidden"):
        if d.get(k) is not None:
            d[k] = tuple(d[k])
    return MCPConfig(**d) if "num_primitives" in d else PolicyConfig(**d)
