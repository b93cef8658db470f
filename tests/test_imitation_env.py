"""The full-body imitation env: reference-state init reproduces the reference; the reward is 1 there."""

import jax
import jax.numpy as jp
import numpy as np
import pytest

from hoijax.body import names
from hoijax.body.skeleton import fitted_skeleton
from hoijax.data.clip import from_arrays
from hoijax.data.library import build_library, reference_at
from hoijax.envs.imitation import ImitationEnv
from hoijax.envs.observations import obs_size


@pytest.fixture(scope="module")
def env_and_lib():
    T = 60
    t = np.arange(T) / 30.0
    root_pos = np.stack([1.0 * t, 0.1 * np.sin(t), 0.95 + 0.02 * np.sin(4 * t)], -1)
    yaw = 0.3 * t
    root_quat = np.stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)], -1)
    dof = np.zeros((T, 153), np.float32)
    body = np.array(names.BODY_DOF)
    dof[:, body] = 0.2 * np.sin(2 * t[:, None] + np.arange(63)[None] * 0.7)
    clip = from_arrays("synthetic_walk", 30.0, root_pos, root_quat, dof, text="a person walks")
    lib = build_library([clip], fitted_skeleton().offsets)
    return ImitationEnv(lib), lib


def test_reset_starts_in_the_weighted_time_bin_and_reports_it(env_and_lib):
    """With start-bin weights bound (train --time-sampling) a reset starts in the bin they pick, and the env
    reports the reference clock's bin, as PPO counts it."""
    env, lib = env_and_lib
    timed = env.bind(lib.replace(start_weight=jp.asarray([[0.0, 0.0, 1.0, 0.0]]), start_bin_s=0.5))  # 1.0-1.5 s
    s = jax.jit(timed.reset)(jax.random.PRNGKey(5))
    t0 = float(s.info["t0"])
    assert 1.0 <= t0 < 1.5 and int(timed.time_bin(s.info)) == 2
    assert int(timed.time_bin({**s.info, "step": jp.int32(30)})) == 3  # one second later, clamped to the last


def test_reference_state_init_matches_the_reference(env_and_lib):
    env, lib = env_and_lib
    assert env.action_size == 63 and env.mj_model.nu == 153
    s = jax.jit(env.reset)(jax.random.PRNGKey(3))
    ref = reference_at(lib, s.info["clip"], s.info["t0"])
    xpos = np.asarray(s.data.xpos[env.body_ids])
    np.testing.assert_allclose(xpos, np.asarray(ref["body_pos"]), atol=2e-3)  # MuJoCo kinematics == our FK
    assert s.obs.shape == (obs_size(env.cfg.obs),)
    terms = env.reward_terms(s.data, jp.zeros(63), s.info)
    assert float(terms["imitation"]) > 0.95  # pose and velocities agree with the reference
    assert not bool(env.termination(s.data, s.info)) and not bool(env.truncation(s.data, s.info))
    # StartNoise.reference_lift: the episode's reference is shifted up by info["ref_lift"], in the reward,
    # the termination (0.25 m) and the observation alike
    lifted = s.info | {"ref_lift": jp.asarray(0.3)}
    assert bool(env.termination(s.data, lifted))
    assert float(env.reward_terms(s.data, jp.zeros(63), lifted)["imitation"]) < 0.6
    small = s.info | {"ref_lift": jp.asarray(0.01)}
    assert not bool(env.termination(s.data, small))
    assert not np.allclose(np.asarray(env.observation(s.data, small)), np.asarray(s.obs), atol=1e-4)
    np.testing.assert_allclose(np.asarray(env.observation(s.data, s.info | {"ref_lift": jp.zeros(())})),
                               np.asarray(s.obs), atol=1e-6)
    # the clip running out truncates the episode (PPO bootstraps through it); it is no failure
    e = jax.jit(env.reset_at)(0, lib.duration(0), jax.random.PRNGKey(4))  # at the clip's last frame
    assert bool(env.truncation(e.data, e.info)) and not bool(env.termination(e.data, e.info))
    # fingers rest at the relaxed hand pose; body targets start at the reference pose
    ctrl = np.asarray(s.data.ctrl)
    np.testing.assert_allclose(ctrl[env._body_act], np.asarray(ref["dof"])[env._act_dof[env._body_act]], atol=1e-6)
    # a bad library rate is a clear error
    with pytest.raises(ValueError, match="motion library is at 60.0 fps"):
        ImitationEnv(lib.replace(fps=60.0), env.cfg, env.mj_model)


def test_start_noise_perturbs_training_starts_only(env_and_lib, monkeypatch):
    """StartNoise: hinge angles, hinge velocities and root velocity get Gaussian noise of the given std on
    `reset` (training); `reset_at` without a key (evaluation) and the root pose stay exact."""
    import dataclasses

    from hoijax.envs.core import StartNoise

    env, lib = env_and_lib
    noise = StartNoise(angle=0.05, angle_vel=0.5, root_vel=0.2, reference_lift=0.01)
    noisy = ImitationEnv(lib, dataclasses.replace(env.cfg, start_noise=noise), env.mj_model)
    ref = reference_at(lib, jp.asarray(0, jp.int32), jp.asarray(0.7, jp.float32))
    q0, v0 = (np.asarray(x) for x in env.reference_qpos_qvel(ref))
    q, v = (np.asarray(x) for x in jax.jit(noisy.start_qpos_qvel)(ref, jax.random.PRNGKey(0)))
    dq, dv = q[noisy._qdof] - q0[noisy._qdof], v[noisy._vdof] - v0[noisy._vdof]
    n = len(dq)  # 153 hinges: the sample std is within 4.5 / sqrt(2 n) of the asked std
    for got, want in ((dq, 0.05), (dv, 0.5)):
        assert abs(got.std() / want - 1) < 4.5 / np.sqrt(2 * n) and abs(got.mean()) < 4.5 * want / np.sqrt(n)
    np.testing.assert_array_equal(q[:7], q0[:7])  # root pose exact
    assert 0 < np.abs(v[:3] - v0[:3]).max() < 5 * 0.2 and np.array_equal(v[3:6], v0[3:6])
    q_none, v_none = (np.asarray(x) for x in noisy.start_qpos_qvel(ref, None))
    np.testing.assert_array_equal(q_none, q0)
    np.testing.assert_array_equal(v_none, v0)
    # `reset` hands a noise key to `reset_at` only when the config has noise
    seen = {}
    for e, name in ((noisy, "noisy"), (env, "exact")):
        monkeypatch.setattr(e, "reset_at", lambda c, t0, k, nk, name=name: seen.__setitem__(name, nk))
        e.reset(jax.random.PRNGKey(1))
    assert seen["noisy"] is not None and seen["exact"] is None
    monkeypatch.undo()
    lift_only = ImitationEnv(lib, dataclasses.replace(env.cfg, start_noise=StartNoise(reference_lift=0.01)),
                             env.mj_model)
    monkeypatch.setattr(lift_only, "reset_at", lambda c, t0, k, nk: seen.__setitem__("lift", nk))
    lift_only.reset(jax.random.PRNGKey(1))
    assert seen["lift"] is not None  # a reference lift alone also makes `reset` draw noise
    with pytest.raises(ValueError, match="StartNoise.angle = -0.1"):
        StartNoise(angle=-0.1)


def test_residual_actions_start_from_the_led_reference(env_and_lib):
    """ActionConfig 'residual': a = 0 gives the reference's next pose led by kd/kp x its joint velocity."""
    import dataclasses
    import types

    from hoijax.envs.imitation import ActionConfig
    from hoijax.eval.imitation import mjx_pd_act

    env, lib = env_and_lib
    cfg = dataclasses.replace(env.cfg, action=ActionConfig(mode="residual", residual_scale=0.5))
    res = ImitationEnv(lib, cfg, env.mj_model)
    # the targets read only the reference clock in info (an eager reset would run MJX op by op: minutes on CPU)
    info = {"clip": jp.asarray(0, jp.int32), "t0": jp.asarray(0.5, jp.float32), "step": jp.asarray(3, jp.int32)}
    s = types.SimpleNamespace(info=info)
    ref = reference_at(lib, s.info["clip"], 0.5 + 4 / 30.0)
    m = env.mj_model
    kd_over_kp = m.dof_damping[res._vdof] / m.actuator_gainprm[:, 0]
    np.testing.assert_allclose(kd_over_kp, 0.1, rtol=1e-6)  # the reference humanoid's gains: kd = kp / 10
    want = np.asarray(ref["dof"])[res._act_dof] + 0.1 * np.asarray(ref["dof_vel"])[res._act_dof]
    body = res._body_act
    got = np.asarray(res.pd_targets(jp.zeros(63), s.info))
    np.testing.assert_allclose(got[body], want[body], atol=1e-5)
    np.testing.assert_allclose(np.delete(got, body), np.delete(np.asarray(res._ctrl_base), body))  # fingers
    a = jp.linspace(-2.0, 2.0, 63)  # clipped to [-1, 1], then 0.5 rad per unit
    np.testing.assert_allclose(np.asarray(res.pd_targets(a, s.info))[body] - got[body],
                               0.5 * np.clip(np.asarray(a), -1, 1), atol=1e-5)
    # the PD-tracking baseline's action still targets the reference's next pose exactly
    np.testing.assert_allclose(np.asarray(res.pd_targets(mjx_pd_act(res, s), s.info))[body],
                               np.asarray(ref["dof"])[res._act_dof][body], atol=1e-5)
    # the lead is clipped to max_lead (here 1 mrad: the synthetic clip's joints move at up to 0.4 rad/s)
    tight = dataclasses.replace(cfg, action=ActionConfig(mode="residual", residual_scale=0.5, max_lead=1e-3))
    lead = np.asarray(ImitationEnv(lib, tight, env.mj_model).pd_targets(jp.zeros(63), s.info))[body] \
        - np.asarray(ref["dof"])[res._act_dof][body]
    assert np.abs(lead).max() == pytest.approx(1e-3, rel=1e-3)
    np.testing.assert_allclose(lead, np.clip(want[body] - np.asarray(ref["dof"])[res._act_dof][body], -1e-3, 1e-3),
                               atol=1e-6)
    # the absolute mode ignores the reference: a = 0 is the middle of every hinge's range
    np.testing.assert_allclose(np.asarray(env.pd_targets(jp.zeros(63), s.info))[body],
                               np.asarray(env._act_offset)[body])
    with pytest.raises(ValueError, match="residual actions need the step's info"):
        res.pd_targets(jp.zeros(63))
    with pytest.raises(ValueError, match="action mode 'relative'"):
        ActionConfig(mode="relative")
