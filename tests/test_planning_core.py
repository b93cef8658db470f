"""Planner building blocks on hand-made cases: features, eq. (1-2) inpainting, eq. (3) Kabsch, diffusion."""

import jax
import jax.numpy as jp
import numpy as np
import pytest

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.rigid import kabsch
from hoijax.planning import diffusion as D
from hoijax.planning import inpaint as I
from hoijax.planning import representation as rep
from hoijax.planning.object_traj import object_trajectory


def _random_motion(key, T=40):
    k1, k2, k3 = jax.random.split(key, 3)
    t = jp.arange(T) / 30.0
    yaw = 0.7 + 0.8 * t
    root_pos = jp.stack([jp.cos(t), jp.sin(2 * t), 0.9 + 0.05 * jp.sin(5 * t)], -1)
    tilt = rot.quat_from_axis_angle(jp.array([1.0, 0.0, 0.0]), 0.2 * jp.sin(3 * t))
    q_yaw = rot.quat_from_axis_angle(jp.array([0.0, 0.0, 1.0]), yaw)
    root_quat = rot.quat_mul(q_yaw, tilt)
    dof = 0.6 * jax.random.uniform(k1, (1, 153), minval=-1, maxval=1) + 0.3 * jp.sin(
        3 * t[:, None] + jax.random.uniform(k2, (153,)) * 6)
    contacts = (jax.random.uniform(k3, (T, 4)) > 0.5).astype(jp.float32)
    return root_pos, root_quat, dof, contacts


def test_features_round_trip_in_the_canonical_frame():
    root_pos, root_quat, dof, contacts = _random_motion(jax.random.PRNGKey(0))
    f = rep.encode(root_pos, root_quat, dof, contacts, 30.0)
    assert f.shape == (40, rep.NFEATS) and rep.NFEATS == 140
    yaw0 = rep.heading(root_quat[0])
    p, q, body_dof, c = rep.decode(f, 30.0, start_pos=root_pos[0], start_yaw=yaw0)
    np.testing.assert_allclose(p, root_pos, atol=1e-4)
    np.testing.assert_allclose(np.abs(np.sum(np.asarray(q) * np.asarray(root_quat), -1)), 1.0, atol=1e-5)
    R_in = rot.quat_to_mat(rot.xyz_hinges_to_quat(dof.reshape(40, 51, 3)[:, rep.BODY_JOINT_IDS]))
    R_out = rot.quat_to_mat(rot.xyz_hinges_to_quat(body_dof.reshape(40, 21, 3)))
    np.testing.assert_allclose(R_out, R_in, atol=1e-5)
    np.testing.assert_array_equal(c, contacts)
    # canonical: features do not depend on where the window starts or which way it faces
    cp, cq, _ = rep.canonicalize(root_pos, root_quat)
    f2 = rep.encode(cp, cq, dof, contacts, 30.0)
    np.testing.assert_allclose(f2, f, atol=1e-4)  # float32 yaw differences x fps
    np.testing.assert_allclose(rep.heading(cq[0]), 0.0, atol=1e-6)


def test_decode_keeps_a_knee_past_90_degrees_on_one_hinge_branch():
    T = 12
    deg = jp.linspace(60.0, 140.0, T)
    dof = jp.zeros((T, 153)).at[:, names.DOF_NAMES.index("L_Knee_y")].set(jp.deg2rad(deg))
    root_pos = jp.tile(jp.array([0.0, 0.0, 0.9]), (T, 1))
    f = rep.encode(root_pos, jp.tile(jp.array([1.0, 0, 0, 0]), (T, 1)), dof, jp.zeros((T, 4)), 30.0)
    body_dof = np.asarray(rep.decode(f, 30.0)[2]).reshape(T, 21, 3)
    knee = body_dof[:, list(names.BODY_JOINTS).index("L_Knee")]
    np.testing.assert_allclose(np.rad2deg(knee), np.stack([0 * deg, deg, 0 * deg], -1), atol=1e-3)


def test_sixd_gram_schmidt_and_foot_contacts():
    R = rot.quat_to_mat(rot.quat_normalize(jp.array([0.3, -0.5, 0.2, 0.8])))
    np.testing.assert_allclose(rep.sixd_to_mat(rep.mat_to_6d(R)), R, atol=1e-6)
    np.testing.assert_allclose(rep.sixd_to_mat(jp.array([2.0, 0, 0, 1.0, 3.0, 0])), np.eye(3), atol=1e-6)
    body = np.zeros((5, 52, 3), np.float32)
    body[:, rep.FOOT_IDS, 2] = [0.08, 0.03, 0.3, 0.03]  # right ankle lifted
    body[:, rep.FOOT_IDS[1], 0] = np.arange(5) * 0.1  # left toe sliding at 3 m/s
    c = np.asarray(rep.foot_contacts(jp.asarray(body), 30.0))
    np.testing.assert_array_equal(c[2], [1, 0, 0, 1])


def test_inpainting_masks_and_operator_eq_1_2():
    T, W, onset = 6, 5, 3
    m = np.asarray(I.inpainting_mask(T, W, onset, [1, 3]))
    expected = np.zeros((T, W), bool)
    expected[:3] = True
    expected[3:, [1, 3]] = True
    np.testing.assert_array_equal(m, expected)
    q_ref = np.arange(T * W, dtype=np.float32).reshape(T, W)
    x = -np.ones((T, W), np.float32)
    out = np.asarray(I.inpaint(jp.asarray(x), jp.asarray(q_ref), onset, jp.array([1, 3])))
    np.testing.assert_array_equal(out[:3], q_ref[:3])  # whole body before the onset
    np.testing.assert_array_equal(out[3:, [1, 3]], np.repeat(q_ref[3:4, [1, 3]], 3, 0))  # held at onset
    np.testing.assert_array_equal(out[3:, [0, 2, 4]], -1)  # free joints keep the denoised value
    # onsets vmap (traced), and J_int columns are exactly the 8 arm joints' 6D blocks / 24 hinges
    outs = jax.vmap(lambda n: I.inpaint(jp.asarray(x), jp.asarray(q_ref), n, jp.array([1])))(jp.array([0, 6]))
    np.testing.assert_array_equal(outs[1], q_ref)
    assert len(I.J_INT_FEATURES) == 48 and len(I.J_INT_DOF) == 24
    assert {names.DOF_NAMES[i].rsplit("_", 1)[0] for i in I.J_INT_DOF} == set(names.J_INT)


def test_inpainting_halves_switch_separately():
    """prefix / held switch eq. (2)'s two parts: the whole body before the onset, J_int held after it."""
    T, W, onset = 6, 5, 3
    q_ref = jp.asarray(np.arange(T * W, dtype=np.float32).reshape(T, W))
    x = -jp.ones((T, W))
    cols = jp.array([1, 3])
    prefix_only = np.asarray(I.inpaint(x, q_ref, onset, cols, prefix=True, held=False))
    np.testing.assert_array_equal(prefix_only[:3], np.asarray(q_ref)[:3])
    np.testing.assert_array_equal(prefix_only[3:], -1)  # J_int after the onset is free
    held_only = np.asarray(I.inpaint(x, q_ref, onset, cols, prefix=False, held=True))
    np.testing.assert_array_equal(held_only[:3], -1)  # the prefix is free
    np.testing.assert_array_equal(held_only[3:, [1, 3]], np.repeat(np.asarray(q_ref)[3:4, [1, 3]], 3, 0))
    np.testing.assert_array_equal(held_only[3:, [0, 2, 4]], -1)
    np.testing.assert_array_equal(np.asarray(I.inpaint(x, q_ref, onset, cols, False, False)), -1)
    # traced switches (the sampler's per-step flags) give the same as Python bools
    f = jax.jit(lambda p, h: I.inpaint(x, q_ref, onset, cols, p, h))
    np.testing.assert_array_equal(np.asarray(f(True, False)), prefix_only)
    np.testing.assert_array_equal(np.asarray(f(True, True)), np.asarray(I.inpaint(x, q_ref, onset, cols)))


def test_kabsch_recovers_a_rigid_transform_and_handles_reflections_and_collinear_points():
    key = jax.random.PRNGKey(3)
    src = jax.random.normal(key, (12, 3))
    R = rot.quat_to_mat(rot.quat_normalize(jp.array([0.2, 0.9, -0.3, 0.4])))
    t = jp.array([0.5, -1.0, 2.0])
    R_hat, t_hat = kabsch(src, src @ R.T + t)
    np.testing.assert_allclose(R_hat, R, atol=1e-5)
    np.testing.assert_allclose(t_hat, t, atol=1e-5)
    mirrored = src * jp.array([1.0, 1.0, -1.0])  # best fit to a reflection is still a rotation
    R_m, _ = kabsch(src, mirrored)
    np.testing.assert_allclose(jp.linalg.det(R_m), 1.0, atol=1e-5)
    line = jp.outer(jp.linspace(-1, 1, 5), jp.array([1.0, 0, 0]))  # rotation about the line is free
    R_l, _ = kabsch(line, line @ R.T, prior=R, prior_weight=1e-6)
    np.testing.assert_allclose(R_l, R, atol=1e-4)


def test_object_trajectory_follows_rigidly_moving_hands_eq_3():
    T, onset = 20, 5
    key = jax.random.PRNGKey(7)
    anchors = 0.1 * jax.random.normal(key, (16, 3))
    hand_id = jp.array([0] * 8 + [1] * 8)
    t = jp.arange(T) / 30.0
    # world motion M(n) applied to the whole hands+object system after the onset
    ang = jp.where(jp.arange(T) >= onset, 1.5 * (t - t[onset]), 0.0)
    Mq = rot.quat_from_axis_angle(jp.array([0.3, 0.4, 0.866]) / jp.linalg.norm(jp.array([0.3, 0.4, 0.866])), ang)
    Mt = jp.stack([ang, 0.5 * ang, 0.2 * ang], -1)
    obj_q0, obj_p0 = rot.quat_normalize(jp.array([0.9, 0.1, 0.2, 0.3])), jp.array([0.4, 0.0, 1.0])
    hand_q0 = rot.quat_normalize(jp.array([[0.5, 0.5, 0.5, 0.5], [0.7, -0.1, 0.0, 0.7]]))
    hand_p0 = jp.array([[0.4, 0.2, 1.0], [0.4, -0.2, 1.0]])
    move_p = lambda p: rot.quat_rotate(Mq[:, None], jp.broadcast_to(p, (T,) + p.shape)) + Mt[:, None]
    move_q = lambda q: rot.quat_mul(Mq[:, None], jp.broadcast_to(q, (T,) + q.shape))
    hand_pos, hand_quat = move_p(hand_p0), move_q(hand_q0)
    obj_pos_true, obj_quat_true = move_p(obj_p0[None])[:, 0], move_q(obj_q0[None])[:, 0]
    # the prior: object static at its onset pose (it only defines the hand-object relation at onset)
    ref_p, ref_q = jp.broadcast_to(obj_p0, (T, 3)), jp.broadcast_to(obj_q0, (T, 4))
    pos, quat = jax.jit(object_trajectory)(anchors, hand_id, ref_p, ref_q, hand_pos, hand_quat,
                                           hand_pos, hand_quat, onset)
    np.testing.assert_allclose(pos, obj_pos_true, atol=1e-5)
    np.testing.assert_allclose(jp.abs(jp.sum(quat * obj_quat_true, -1)), 1.0, atol=1e-5)
    np.testing.assert_allclose(pos[:onset], ref_p[:onset])


def test_cosine_schedule_and_respacing():
    full = D.make_schedule(D.DiffusionConfig())
    ab = np.asarray(full.alphas_cumprod)
    assert ab.shape == (1000,) and np.all(np.diff(ab) < 0) and ab[0] > 0.9999 and ab[-1] < 1e-4
    f = lambda t: np.cos((t / 1000 + 0.008) / 1.008 * np.pi / 2) ** 2
    np.testing.assert_allclose(ab[499], f(500) / f(0), rtol=1e-4)
    r = D.make_schedule(D.DiffusionConfig(), respace=50)
    assert r.timesteps.shape == (50,) and int(r.timesteps[0]) == 0 and int(r.timesteps[-1]) == 999
    np.testing.assert_allclose(r.alphas_cumprod, ab[np.asarray(r.timesteps)], rtol=1e-6)
    np.testing.assert_allclose(np.cumprod(1 - np.asarray(r.betas)), r.alphas_cumprod, rtol=1e-4, atol=1e-8)
    with pytest.raises(ValueError, match="unknown diffusion schedule 'sigmoid'"):
        D.make_schedule(D.DiffusionConfig(schedule="sigmoid"))


def test_sampler_with_an_oracle_denoiser_returns_the_data_and_is_deterministic():
    target = jp.linspace(-1, 1, 24).reshape(1, 8, 3)
    oracle = lambda x_t, t, drop: jp.broadcast_to(target, x_t.shape)  # knows x0 exactly
    sched = D.make_schedule(D.DiffusionConfig(), respace=20)
    x0_fn = D.guided(oracle, 2.5)
    run = jax.jit(lambda k: D.sample(x0_fn, sched, (2, 8, 3), k))
    out = run(jax.random.PRNGKey(0))
    np.testing.assert_allclose(out, jp.broadcast_to(target, (2, 8, 3)), atol=1e-5)
    np.testing.assert_array_equal(run(jax.random.PRNGKey(0)), out)
    # guidance: uncond + s (cond - uncond)
    toy = lambda x_t, t, drop: jp.where(drop[:, None, None], 1.0, 2.0) * jp.ones_like(x_t)
    np.testing.assert_allclose(D.guided(toy, 2.5)(jp.zeros((1, 2, 3)), jp.zeros(1, jp.int32)), 3.5)
    # the projection hook: an inpainted column comes out exactly as the prior says
    proj = lambda x0, x_t, k: x0.at[:, :, 0].set(7.0)
    out = D.sample(D.guided(lambda x, t, d: jp.zeros_like(x), 1.0), sched, (1, 8, 3), jax.random.PRNGKey(1), proj)
    np.testing.assert_allclose(out[..., 0], 7.0, atol=1e-5)
