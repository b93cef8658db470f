"""Physics behaviour in MuJoCo C and MJX (CPU): PD standing, object drop, NaN guard."""

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import pytest

from hoijax.assets.objects import load_object
from hoijax.assets.scene import SceneConfig, build_model
from hoijax.envs.core import EnvConfig, HumanoidEnv, mujoco_step, object_floor_height


def test_pd_statue_stands_2s_in_mujoco_c():
    env_cfg = EnvConfig(object_name=None)
    m = build_model(None, env_cfg.scene)
    d = mujoco.MjData(m)
    env = HumanoidEnv(env_cfg, mj_model=m)  # only its init pose and action map are used here
    d.qpos[:] = np.asarray(env.init_qpos)
    ctrl = np.asarray(env.pd_targets(jp.zeros(m.nu)))
    for _ in range(60):  # 2 s at 30 Hz control
        mujoco_step(m, d, ctrl, env.n_substeps)
    assert d.xpos[m.body("Pelvis").id, 2] > 0.8
    assert np.isfinite(d.qvel).all() and np.abs(d.qvel).max() < 5.0


def test_pd_statue_stands_2s_in_mjx(table_env):
    env, reset, step = table_env
    s = reset(jax.random.PRNGKey(0))
    zero = jp.zeros(env.action_size)
    for _ in range(60):
        s = step(s, zero)
    pelvis = float(s.data.xpos[env.body_ids[0], 2])
    assert pelvis > 0.8, pelvis
    assert float(s.done) == 0.0
    flags = np.asarray(s.info["contacts"]["body_flags"])
    feet = [env.body_ids.tolist().index(env.mj_model.body(n).id) for n in ("L_Ankle", "R_Ankle")]
    assert flags[feet].all()  # standing on its feet
    assert not flags[0]  # the pelvis is not on the floor


def test_box_dropped_comes_to_rest_in_mujoco_c():
    cfg = SceneConfig()
    obj = load_object("smallbox", procedural=True)
    m = build_model("smallbox", cfg, obj)
    d = mujoco.MjData(m)
    adr = m.jnt_qposadr[m.body("object").jntadr[0]]
    d.qpos[2] = 5.0  # humanoid out of the way (it falls, far from the box)
    d.qpos[0] = 3.0
    d.qpos[3] = 1.0
    rest_z = object_floor_height(m)
    d.qpos[adr:adr + 7] = [0, 0, rest_z + 0.5, 1, 0, 0, 0]
    for _ in range(int(2.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    z = d.qpos[adr + 2]
    assert abs(z - rest_z) < 0.005, (z, rest_z)  # on the floor: neither sinking nor hovering
    vadr = m.jnt_dofadr[m.body("object").jntadr[0]]
    assert np.abs(d.qvel[vadr:vadr + 6]).max() < 1e-2  # at rest, no explosion


def test_object_dropped_comes_to_rest_in_mjx(table_env):
    env, reset, step = table_env
    s = reset(jax.random.PRNGKey(0))
    m = env.mj_model
    adr = m.jnt_qposadr[m.body("object").jntadr[0]]
    rest_z = float(env.init_qpos[adr + 2])
    qpos = s.data.qpos.at[adr + 2].add(0.3)
    s = s.replace(data=s.data.replace(qpos=qpos))
    zero = jp.zeros(env.action_size)
    for _ in range(45):  # 1.5 s
        s = step(s, zero)
    z = float(s.data.qpos[adr + 2])
    assert abs(z - rest_z) < 0.01, (z, rest_z)
    vadr = m.jnt_dofadr[m.body("object").jntadr[0]]
    assert float(jp.abs(s.data.qvel[vadr:vadr + 6]).max()) < 0.05
    assert bool(s.info["contacts"]["object_floor"])


def test_nan_guard_marks_done_and_keeps_finite_state(table_env):
    env, reset, step = table_env
    s = reset(jax.random.PRNGKey(0))
    s = step(s, jp.zeros(env.action_size))
    poisoned = s.replace(data=s.data.replace(qvel=s.data.qvel.at[10].set(jp.nan)))
    out = step(poisoned, jp.zeros(env.action_size))
    assert float(out.done) == 1.0 and bool(out.info["nan"])
    assert bool(jp.isfinite(out.data.qvel).all()) and bool(jp.isfinite(out.data.qpos).all())
    assert np.isfinite(np.asarray(out.obs)).all() and float(out.reward) == 0.0
    np.testing.assert_array_equal(np.asarray(out.data.qpos), np.asarray(poisoned.data.qpos))
    healthy = step(s, jp.zeros(env.action_size))
    assert float(healthy.done) == 0.0 and not bool(healthy.info["nan"])


def test_contact_forces_need_pyramidal_cones():
    """contacts.contact_normal_forces sums pyramid edge rows: an elliptic-cone model is refused, not misread."""
    from hoijax.envs.contacts import ContactIndex

    spec = mujoco.MjSpec()
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    with pytest.raises(ValueError, match="pyramidal friction cones; the model's cone is mjCONE_ELLIPTIC"):
        ContactIndex.from_model(spec.compile())
