"""MuJoCo C physics behind a pure callback (envs.host) gives the MJX env's states, observations and contacts."""

import jax
import jax.numpy as jp
import numpy as np


def test_host_physics_matches_mjx(table_env):
    env, reset, step = table_env
    host = env.on_host(threads=1)
    h_reset, h_step = jax.jit(host.reset), jax.jit(host.step)
    key, a = jax.random.PRNGKey(0), jp.zeros(env.action_size)
    s, h = reset(key), h_reset(key)
    for i in range(3):
        np.testing.assert_allclose(h.obs, s.obs, atol=2e-3, err_msg=f"step {i}")
        np.testing.assert_allclose(h.data.xpos, s.data.xpos, atol=2e-3, err_msg=f"step {i}")
        np.testing.assert_allclose(h.reward, s.reward, atol=1e-3)
        # (not at the reset: the table's legs rest exactly on the floor there, and C finds distance -0.0,
        # MJX +1e-4; once the table carries its weight both agree)
        for k in ("body_flags", "object_flags", "hand_object", "object_floor") if i else ():
            np.testing.assert_array_equal(h.info["contacts"][k], s.info["contacts"][k], err_msg=f"{k} step {i}")
        np.testing.assert_allclose(h.info["contacts"]["body_force"], s.info["contacts"]["body_force"], atol=2.0)
        s, h = step(s, a), h_step(h, a)
    c = h.info["contacts"]
    feet = [env.body_ids.tolist().index(env.mj_model.body(n).id) for n in ("L_Ankle", "R_Ankle")]
    assert bool(c["object_floor"]) and np.asarray(c["body_flags"])[feet].all()  # the table and the feet stand
    assert float(np.asarray(c["body_force"])[feet].sum()) > 300.0  # the feet carry most of the body's weight


def test_host_physics_is_a_pure_function_of_the_state(table_env):
    """A batch stepped on 2 threads equals the same states stepped one by one (each MjData is set from the
    input state, warm start included)."""
    env = table_env[0]
    one, two = env.on_host(threads=1), env.on_host(threads=2)
    keys = jax.random.split(jax.random.PRNGKey(1), 4)
    s = jax.jit(jax.vmap(one.reset))(keys)
    a = 0.3 * jax.random.normal(jax.random.PRNGKey(2), (4, env.action_size))
    batched = jax.jit(jax.vmap(two.step))(s, a)
    again = jax.jit(jax.vmap(two.step))(s, a)
    single = [jax.jit(one.step)(jax.tree.map(lambda x, i=i: x[i], s), a[i]) for i in range(4)]
    for i in range(4):
        np.testing.assert_array_equal(batched.data.qpos[i], single[i].data.qpos)
        np.testing.assert_array_equal(batched.obs[i], single[i].obs)
    np.testing.assert_array_equal(batched.data.qvel, again.data.qvel)
    assert float(jp.abs(batched.data.qpos - s.data.qpos).max()) > 1e-4  # it moved
