"""MJX's MuJoCo Warp physics (EnvConfig.impl = "warp") on the CPU: it steps like MuJoCo C, each env finds its own
contacts in the contact list the batch shares, and PPO's batch operations (select_envs, take_envs) and the NaN
guard leave that shared list alone."""

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import pytest

from hoijax.assets.scene import scene_variants
from hoijax.envs.contacts import mujoco_body_contacts
from hoijax.envs.core import EnvConfig, HumanoidEnv, mujoco_step, select_envs, take_envs

B = 2  # envs stepped together


@pytest.fixture(scope="module")
def warp_env():
    cfg = EnvConfig(object_name="largetable", scene=scene_variants()["capped_sparse"], impl="warp", nworld=B)
    return HumanoidEnv(cfg)


@pytest.fixture(scope="module")
def batch(warp_env):
    """B envs at the rest pose; env 1's table starts 10 cm up (it falls for 0.14 s)."""
    env = warp_env
    s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), B))
    adr = env.mj_model.jnt_qposadr[env.mj_model.body("object").jntadr[0]]
    qpos = s.data.qpos.at[1, adr + 2].add(0.10)
    return s.replace(data=s.data.replace(qpos=qpos))


@pytest.fixture(scope="module")
def step(warp_env):
    return jax.jit(jax.vmap(warp_env.step))


def test_warp_steps_like_mujoco_c_and_reads_each_envs_own_contacts(warp_env, batch, step):
    env, m = warp_env, warp_env.mj_model
    zero = jp.zeros((B, env.action_size))
    s = batch
    for _ in range(3):
        s = step(s, zero)
    ctrl = np.asarray(env.pd_targets(jp.zeros(env.action_size)))
    for b in range(B):
        d = mujoco.MjData(m)
        d.qpos[:] = np.asarray(batch.data.qpos[b])
        mujoco.mj_forward(m, d)
        for _ in range(3):
            mujoco_step(m, d, ctrl, env.n_substeps)
        np.testing.assert_allclose(np.asarray(s.data.qpos[b]), d.qpos, atol=2e-3, err_msg=f"env {b}")
        want = mujoco_body_contacts(env.contact_index, m, d)
        got = jax.tree.map(lambda x, b=b: np.asarray(x[b]), s.info["contacts"])
        np.testing.assert_array_equal(got["body_flags"], want["body_flags"], err_msg=f"env {b}")
        assert got["body_flags"].any() and got["object_floor"] == want["object_floor"] == (b == 0)
        # the humanoid's weight (about 74 kg) rests on its feet in both
        assert got["body_force"].sum() == pytest.approx(want["body_force"].sum(), rel=0.1)


def test_batch_ops_keep_warps_shared_contact_list(warp_env, batch, step):
    s = step(batch, jp.zeros((B, warp_env.action_size)))
    merged = select_envs(jp.array([True, False]), batch, s)
    np.testing.assert_array_equal(merged.data.qpos[0], batch.data.qpos[0])
    np.testing.assert_array_equal(merged.data.qpos[1], s.data.qpos[1])
    # the shared contact list (one list for all envs, no env axis) is the stepped batch's, untouched
    np.testing.assert_array_equal(merged.data._impl.contact__geom, s.data._impl.contact__geom)
    assert merged.data._impl.contact__dist.shape == s.data._impl.contact__dist.shape
    picked = take_envs(s, jp.array([1, 1]))
    np.testing.assert_array_equal(picked.data.qpos[0], s.data.qpos[1])
    assert picked.data._impl.contact__dist.shape == s.data._impl.contact__dist.shape
    nxt = step(merged, jp.zeros((B, warp_env.action_size)))  # the merged batch still steps
    assert np.isfinite(np.asarray(nxt.data.qpos)).all() and not np.asarray(nxt.done).any()


def test_warp_nan_guard_ends_only_the_bad_env(warp_env, batch, step):
    bad = batch.replace(data=batch.data.replace(qvel=batch.data.qvel.at[1, 10].set(jp.nan)))
    s = step(bad, jp.zeros((B, warp_env.action_size)))
    np.testing.assert_array_equal(np.asarray(s.done), [0.0, 1.0])
    assert np.isfinite(np.asarray(s.data.qpos)).all() and np.isfinite(np.asarray(s.data.qvel)).all()


def test_warp_config_is_checked():
    with pytest.raises(ValueError, match="sparse"):
        EnvConfig(impl="warp", scene=scene_variants()["capped"])
    with pytest.raises(ValueError, match="impl"):
        EnvConfig(impl="cuda")
    with pytest.raises(ValueError, match="nworld"):
        EnvConfig(impl="warp", scene=scene_variants()["capped_sparse"], nworld=0)
