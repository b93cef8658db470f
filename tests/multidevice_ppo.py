"""Run by tests/test_ppo.py in a subprocess with 2 forced host devices: 1 device vs 2, same batch and seed."""

import json
import os
import sys

if "--xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2 " + os.environ.get("XLA_FLAGS", "")

import jax  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from test_ppo import Reach2D  # noqa: E402

from hoijax.experts.policy import MCPConfig, PolicyConfig  # noqa: E402
from hoijax.train.ppo import PPOConfig, env_mesh, make_ppo  # noqa: E402

# PHC+'s composite: the composer trains over 2 primitives (random here: init_mcp), as train_expert.py --primitives
MCP = MCPConfig(obs_size=4, action_size=2, num_primitives=2, hidden=(16,), activation="tanh",
                ending_activation=False, log_std_init=-1.0, primitive_hidden=(12,))
CFG = PPOConfig(num_envs=8, horizon=4, num_epochs=2, num_minibatches=2, learning_rate=1e-3, value_hidden=(16,))


def run(mesh, pcfg=None):
    pcfg = pcfg or PolicyConfig(obs_size=4, action_size=2, hidden=(16,), activation="tanh", log_std_init=-1.0)
    init, update = make_ppo(Reach2D(), pcfg, CFG, mesh)
    s = init(jax.random.PRNGKey(1))
    # per-device shapes of the compiled update: a minibatch holds 16 samples, hidden layers are 16 wide
    hlo = jax.jit(update).lower(s).compile().as_text()
    rows = sorted({n for n in (8, 16) if f"f32[{n},16]" in hlo})
    for _ in range(3):
        s, m = update(s)
    shards = len(s.env_state.obs.sharding.device_set)
    local = lambda x: np.asarray(x.addressable_data(0))  # replicated: every process holds the whole value
    flat = np.concatenate([np.ravel(local(x)) for x in jax.tree.leaves(s.policy)])
    return flat, float(local(m["reward"])), shards, rows


if __name__ == "__main__":
    assert jax.device_count() == 2, jax.devices()
    p1, r1, n1, rows1 = run(None)
    p2, r2, n2, rows2 = run(env_mesh())
    c1, q1, _, _ = run(None, MCP)
    c2, q2, m2, _ = run(env_mesh(), MCP)
    c0 = np.concatenate([np.ravel(x) for x in jax.tree.leaves(make_ppo(Reach2D(), MCP, CFG)[0](
        jax.random.PRNGKey(1)).policy)])
    print(json.dumps({"max_param_diff": float(np.abs(p1 - p2).max()), "reward": [r1, r2], "shards": [n1, n2],
                      "hidden_rows": [rows1, rows2], "mcp_max_param_diff": float(np.abs(c1 - c2).max()),
                      "mcp_reward": [q1, q2], "mcp_shards": m2,
                      "mcp_moved": float(np.abs(c1 - c0).max())}))
