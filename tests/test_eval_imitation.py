"""eval-expert's metrics in MuJoCo C: PD tracking holds a standing clip and fails a physically impossible one."""

import numpy as np
import pytest

from hoijax.assets.scene import SceneConfig, build_model
from hoijax.body.skeleton import fitted_skeleton
from hoijax.data.clip import from_arrays
from hoijax.envs.core import standing_height
from hoijax.eval.imitation import evaluate_clip, joint_errors, pd_tracking, summarize


@pytest.fixture(scope="module")
def model():
    return build_model(None)


def _clip(name, root_z):
    T = len(root_z)
    root = np.stack([np.zeros(T), np.zeros(T), root_z], -1)
    return from_arrays(name, 30.0, root, np.tile([1.0, 0, 0, 0], (T, 1)), np.zeros((T, 153)))


def test_joint_errors_global_and_root_relative_by_hand():
    ref = np.array([[0.0, 0, 1], [1.0, 0, 1], [0.0, 1, 1]])
    glob, local = joint_errors(ref + [0.03, 0.04, 0.0], ref)  # a rigid shift is all drift
    assert glob == pytest.approx(0.05) and local == pytest.approx(0.0, abs=1e-12)
    bent = ref.copy()
    bent[1] = [0.0, 0, 2]  # one joint off by sqrt(2), root in place: both see it, over 3 joints
    glob, local = joint_errors(bent, ref)
    assert glob == pytest.approx(np.sqrt(2) / 3) and local == pytest.approx(np.sqrt(2) / 3)
    glob, local = joint_errors(np.stack([bent + [0.0, 0, 0.3], ref]), np.stack([ref, ref]))  # batched
    assert local == pytest.approx([np.sqrt(2) / 3, 0.0])
    assert glob[0] == pytest.approx((0.3 + np.linalg.norm([1, 0, 1.3]) + 0.3) / 3)  # root, bent, shifted


def test_pd_tracking_holds_a_standing_pose(model):
    h = standing_height(model) + 0.002
    trace = []
    r = evaluate_clip(model, _clip("stand", np.full(60, h)), fitted_skeleton().offsets, pd_tracking,
                      SceneConfig().n_substeps, trace=trace)
    assert r.success and r.duration_s == pytest.approx(59 / 30) and r.mpjpe_mm < 30.0
    assert len(trace) == 59 and "object_pos" not in trace[0]  # no object: body terms only
    assert 1000.0 * np.mean([t["body_err_mean_m"] for t in trace]) == pytest.approx(r.mpjpe_mm)
    assert 0.0 <= r.mpjpe_local_mm < 30.0 and r.failure == ""


def test_pd_tracking_cannot_fly(model):
    h = standing_height(model) + 0.002
    fly = _clip("fly", h + np.linspace(0.0, 1.5, 60))  # the root rises 1.5 m in 2 s with no support
    r = evaluate_clip(model, fly, fitted_skeleton().offsets, pd_tracking, SceneConfig().n_substeps)
    assert not r.success and r.duration_s < 0.6 and r.failure == "body"  # 0.25 m behind after ~0.3 s
    s = summarize([r, r])
    assert s["success_rate"] == 0.0 and s["clips"] == 2 and s["failures"] == {"body": 2}


def test_failure_names_the_criterion_that_ended_the_clip(model):
    """A standing clip judged with a root-height bound above the standing pelvis fails at once on it."""
    from hoijax.eval.imitation import SuccessRule

    h = standing_height(model) + 0.002
    r = evaluate_clip(model, _clip("stand", np.full(20, h)), fitted_skeleton().offsets, pd_tracking,
                      SceneConfig().n_substeps, rule=SuccessRule("mean", 0.5, min_root_height=h + 0.5))
    assert not r.success and r.failure == "root_height" and r.duration_s == 0.0


def test_object_rule_on_a_real_hoi_clip(data_root):
    """The object starts at its reference pose; an object the controller cannot hold fails the HOI rule."""
    from hoijax.assets.objects import load_object
    from hoijax.data import omomo
    from hoijax.data.clip import crop
    from hoijax.eval.imitation import HOI_RULE, SuccessRule, object_reference_state

    # frames 57-147: 60-150 before the loader's landing cut
    clip = crop(omomo.load_clips(["sub2_largetable_000"], root=data_root)[0], 57, 147)
    m = build_model("largetable")
    pts = load_object("largetable", data_root).surface_points
    import mujoco

    d = mujoco.MjData(m)
    object_reference_state(m, d, clip, 0)
    oid = m.body("object").id
    np.testing.assert_allclose(d.xpos[oid], np.asarray(clip.object_pos[0]), atol=1e-6)
    # PD tracking of the body only: the table is carried at first, then falls or lags past 0.3 m
    trace = []
    r = evaluate_clip(m, clip, fitted_skeleton().offsets, pd_tracking, SceneConfig().n_substeps,
                      rule=HOI_RULE, object_points=pts, trace=trace)
    assert 0.0 < r.duration_s < 89 / 30 and not r.success and r.failure in ("body", "object")
    # the trace: every step played and the failing one, judged as the rule judged them
    assert [t["frame"] for t in trace] == list(range(1, round(r.duration_s * 30) + 2))
    worst = {"object": "object_err_m", "body": "body_err_mean_m"}[r.failure]
    bound = {"object": HOI_RULE.max_object_error, "body": HOI_RULE.max_body_error}[r.failure]
    assert trace[-1][worst] > bound and all(t[worst] <= bound for t in trace[:-1])
    # the reference holds the table in both hands at frame 57: both push on it when the clip begins
    f = trace[0]["contact_force_N"]
    assert f["L_hand"] > 10.0 and f["R_hand"] > 10.0 and min(f.values()) >= 0.0
    np.testing.assert_allclose(trace[0]["object_pos_ref"], np.asarray(clip.object_pos[1]), atol=1e-4)
    # an object bound of 0.1 mm: the first step moves the table further than that, the body stays within 5 m
    tight = evaluate_clip(m, clip, fitted_skeleton().offsets, pd_tracking, SceneConfig().n_substeps,
                          rule=SuccessRule("mean", 5.0, 0.0, 1e-4), object_points=pts)
    assert tight.failure == "object" and tight.duration_s == 0.0
    with pytest.raises(ValueError, match="judges the object"):
        evaluate_clip(build_model(None), clip, fitted_skeleton().offsets, pd_tracking, SceneConfig().n_substeps,
                      rule=HOI_RULE, object_points=pts)


def test_policy_controller_sees_what_the_mjx_env_sees():
    """The MuJoCo C observation (same pure functions, MjData fields) equals the MJX env's at one state."""
    import jax
    import mujoco

    from hoijax.data.library import build_library
    from hoijax.envs.imitation import ImitationEnv
    from hoijax.eval.imitation import mj_view, policy_controller
    from hoijax.experts.policy import PolicyConfig, init_policy

    T = 40
    t = np.arange(T) / 30.0
    root = np.stack([0.8 * t, 0 * t, 0.93 + 0.02 * np.sin(4 * t)], -1)
    dof = np.zeros((T, 153), np.float32)
    from hoijax.body import names

    dof[:, names.BODY_DOF] = 0.2 * np.sin(3 * t[:, None] + np.arange(63)[None])
    clip = from_arrays("wave", 30.0, root, np.tile([1.0, 0, 0, 0], (T, 1)), dof)
    env = ImitationEnv(build_library([clip], fitted_skeleton().offsets))
    s = jax.jit(env.reset)(jax.random.PRNGKey(1))
    m = env.mj_model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = np.asarray(s.data.qpos), np.asarray(s.data.qvel)
    mujoco.mj_forward(m, d)
    obs_c = jax.jit(env.observation)(mj_view(d), s.info)
    np.testing.assert_allclose(np.asarray(obs_c), np.asarray(s.obs), atol=2e-4)
    # a (random) policy plays through evaluate_clip and gives PD targets inside the joint ranges
    pcfg = PolicyConfig(obs_size=env.observation_size, action_size=env.action_size, hidden=(32,))
    policy, norm = init_policy(jax.random.PRNGKey(0), pcfg)
    act = policy_controller(env, pcfg, policy, norm)(m, clip)
    ctrl = act(0, d)
    lo, hi = m.actuator_ctrlrange.T if m.actuator_ctrlrange.any() else m.jnt_range[m.actuator_trnid[:, 0]].T
    assert ctrl.shape == (m.nu,) and np.all(ctrl >= lo - 1e-5) and np.all(ctrl <= hi + 1e-5)
    r = evaluate_clip(m, clip, fitted_skeleton().offsets, policy_controller(env, pcfg, policy, norm),
                      SceneConfig().n_substeps)
    assert r.frames == T and np.isfinite(r.duration_s)


def test_evaluation_starts_where_training_resets():
    """eval-expert's MuJoCo C start state at frame n (reference_state) is the env's reference state
    initialisation at time n / fps (reference_qpos_qvel): the same qpos and qvel, first and last frames too."""
    import jax.numpy as jp
    import mujoco

    from hoijax.body import names
    from hoijax.body import rotations as rot
    from hoijax.data.clip import kinematics
    from hoijax.data.library import build_library, reference_at
    from hoijax.envs.imitation import ImitationEnv
    from hoijax.eval.imitation import reference_state

    T = 30
    t = np.arange(T) / 30.0
    root = np.stack([1.5 * t, 0.3 * t**2, 0.9 + 0.05 * np.sin(5 * t)], -1)
    tilt = rot.axis_angle_to_quat(np.array([0.3, 0.0, 0.0]))  # tilted and turning: body != world spin
    quat = np.stack([rot.quat_mul(rot.axis_angle_to_quat(np.array([0.0, 0.0, 0.8 * s])), tilt) for s in t])
    dof = np.zeros((T, 153), np.float32)
    dof[:, names.BODY_DOF] = 0.3 * np.sin(4 * t[:, None] + np.arange(63)[None])
    clip = from_arrays("turn", 30.0, root, quat, dof)
    offsets = fitted_skeleton().offsets
    lib = build_library([clip], offsets)
    env = ImitationEnv(lib)
    m = env.mj_model
    d = mujoco.MjData(m)
    kin = kinematics(clip, offsets)
    for n in (0, 7, T - 1):
        reference_state(m, d, clip, kin, n)
        qpos, qvel = env.reference_qpos_qvel(reference_at(lib, jp.int32(0), jp.float32(n / clip.fps)))
        np.testing.assert_allclose(np.asarray(qpos), d.qpos, atol=1e-4, err_msg=f"qpos at frame {n}")
        np.testing.assert_allclose(np.asarray(qvel), d.qvel, atol=1e-3, err_msg=f"qvel at frame {n}")
    assert np.abs(d.qvel[3:6]).max() > 0.5 and np.abs(d.qvel[:3]).max() > 1.0  # the test moves and turns the root


def test_mjx_evaluation_agrees_with_mujoco_c(model):
    """evaluate_mjx (all clips at once, MJX) gives the verdicts and durations of evaluate_clip (MuJoCo C).
    Rigid hands: on XLA:CPU (jax 0.10.2, 2 cores) a vmapped batch of two 153-DoF models deadlocks."""
    from hoijax.data.library import build_library
    from hoijax.eval.imitation import evaluate_mjx, mjx_pd_act
    from hoijax.train.expert import make_env

    h = standing_height(model) + 0.002
    clips = [_clip("stand", np.full(24, h)), _clip("fly", h + np.linspace(0.0, 0.6, 24))]
    env = make_env(build_library(clips, fitted_skeleton().offsets), hands="rigid")
    got = evaluate_mjx(env, mjx_pd_act)
    want = [evaluate_clip(env.mj_model, c, fitted_skeleton().offsets, pd_tracking, env.n_substeps) for c in clips]
    assert [r.clip for r in got] == ["stand", "fly"]
    assert [r.success for r in got] == [r.success for r in want] == [True, False]
    assert [r.failure for r in got] == [r.failure for r in want] == ["", "body"]
    assert abs(got[1].duration_s - want[1].duration_s) <= 2 / 30  # the same failure frame, give or take
    assert abs(got[0].mpjpe_mm - want[0].mpjpe_mm) < 5.0
    assert abs(got[0].mpjpe_local_mm - want[0].mpjpe_local_mm) < 5.0 and np.isfinite(got[1].mpjpe_local_mm)


def test_start_crops_spaces_starts_evenly_and_keeps_a_second_to_track():
    from hoijax.eval.imitation import start_crops

    T = 91  # 3 s at 30 fps: starts in [0, 60]
    c = from_arrays("c", 30.0, np.stack([np.arange(T), np.zeros(T), np.ones(T)], -1).astype(np.float32),
                    np.tile([1.0, 0, 0, 0], (T, 1)), np.zeros((T, 153)))
    crops = start_crops([c], 4)
    assert [k.name for k in crops] == ["c@0", "c@20", "c@40", "c@60"]
    assert [k.num_frames for k in crops] == [91, 71, 51, 31]
    assert [float(k.root_pos[0, 0]) for k in crops] == [0.0, 20.0, 40.0, 60.0]
    assert start_crops([c], 1) == [c]
    short = from_arrays("s", 30.0, np.zeros((20, 3)), np.tile([1.0, 0, 0, 0], (20, 1)), np.zeros((20, 153)))
    assert [k.name for k in start_crops([short], 3)] == ["s@0"]  # under a second: frame 0 only
    with pytest.raises(ValueError, match="starts must be >= 1, got 0"):
        start_crops([c], 0)


def test_successes_by_start_index_count_each_clips_kth_start():
    """Two clips from 3 starts each, one of them shorter (2 crops): index k is each clip's k-th earliest frame."""
    from hoijax.eval.imitation import ClipResult, successes_by_start

    r = lambda name, ok: ClipResult(name, ok, 10.0, 1.0, 30, 5.0)  # noqa: E731
    res = [r("a@60", True), r("a@0", False), r("a@30", True), r("b_x@0", True), r("b_x@14", False)]
    assert successes_by_start(res) == [[1, 2], [1, 2], [1, 1]]
    assert summarize(res)["successes_by_start"] == [[1, 2], [1, 2], [1, 1]]
    assert successes_by_start([r("a@0", True), r("whole_clip", True)]) is None  # not all start crops
    assert "successes_by_start" not in summarize([r("whole_clip", False)])

