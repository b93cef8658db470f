"""Planning metrics (supp. C.3) on synthetic motions of hand-computed value."""

from __future__ import annotations

import jax
import jax.numpy as jp
import numpy as np
import pytest

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.fk import forward_kinematics
from hoijax.body.skeleton import fitted_skeleton
from hoijax.data.clip import from_arrays
from hoijax.eval import plan_metrics as pm

FPS = 30.0
ID_Q = np.array([1.0, 0.0, 0.0, 0.0])


def _random_quats(rng, T):
    q = rng.normal(size=(T, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _axis_quat(axis, angle):
    return np.asarray(rot.quat_from_axis_angle(jp.asarray(axis, jp.float32), jp.asarray(angle, jp.float32)))


def _box_corners(half):
    return np.array([[sx * half, sy * half, sz * half] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])


# --- C% -----------------------------------------------------------------------------------------------


def test_contact_percentage_counts_frames_within_threshold():
    T, k = 20, 7
    surface = np.zeros((T, 1, 3))
    hand = np.zeros((T, 2, 3))
    hand[:, 0, 0] = 0.2  # first body always 20 cm away
    hand[:, 1, 0] = np.where(np.arange(T) < k, 0.049, 0.051)  # second within 5 cm for k frames
    c = jax.jit(pm.hand_object_contact)(jp.asarray(hand), jp.asarray(surface), 0.05)
    assert np.asarray(c).sum() == k
    assert float(pm.contact_percentage(c)) == pytest.approx(100.0 * k / T)


# --- C_cons ---------------------------------------------------------------------------------------------


def test_cons_translation_oscillation_in_hand_frame():
    """Object swinging by A sin(2 pi n / N) along a hand axis over whole periods: std = A / sqrt(2)."""
    rng = np.random.default_rng(0)
    T, N, A = 40, 8, 0.03
    hand_pos, hand_q = rng.normal(size=(T, 3)), _random_quats(rng, T)
    local = np.array([0.05, 0.0, 0.02]) + np.outer(A * np.sin(2 * np.pi * np.arange(T) / N), [0.0, 1.0, 0.0])
    obj_pos = hand_pos + np.asarray(rot.quat_rotate(jp.asarray(hand_q), jp.asarray(local)))
    pts = rng.normal(size=(30, 3)) * 0.1
    c = jax.jit(pm.contact_consistency)(pts, obj_pos, hand_q, hand_pos, hand_q)
    assert float(c) == pytest.approx(100 * A / np.sqrt(2), rel=1e-3)


def test_cons_rotation_oscillation_in_hand_frame():
    """Object turning +-theta about the hand's z axis: a point at radius r from it has std r sin(theta)."""
    rng = np.random.default_rng(1)
    T, theta = 10, 0.3
    hand_pos, hand_q = rng.normal(size=(T, 3)), _random_quats(rng, T)
    rel_q = _axis_quat([0.0, 0.0, 1.0], np.where(np.arange(T) % 2 == 0, theta, -theta))
    obj_q = np.asarray(rot.quat_mul(jp.asarray(hand_q), jp.asarray(rel_q)))
    pts = rng.normal(size=(25, 3)) * 0.2
    c = jax.jit(pm.contact_consistency)(pts, hand_pos, obj_q, hand_pos, hand_q)
    expect = 100 * np.sin(theta) * np.linalg.norm(pts[:, :2], axis=-1).mean()
    assert float(c) == pytest.approx(expect, rel=1e-3)


# --- Pene_obj --------------------------------------------------------------------------------------------


def test_object_floor_penetration_depth():
    T, half, d = 6, 0.1, 0.03
    corners = _box_corners(half)
    pene = jax.jit(pm.object_floor_penetration)
    pos = np.tile([0.3, -0.2, half - d], (T, 1))
    q = np.tile(ID_Q, (T, 1))
    world = pm.points_to_world(corners, pos, q)
    assert float(pene(world)) == pytest.approx(100 * d, rel=1e-4)
    pos_half = pos.copy()
    pos_half[T // 2:, 2] = half + 0.05  # lifted clear of the floor for half the frames
    world = pm.points_to_world(corners, pos_half, q)
    assert float(pene(world)) == pytest.approx(100 * d / 2, rel=1e-4)
    # tilted 45 deg about x: the lowest edge sits half * sqrt(2) below the centre
    q45 = np.tile(_axis_quat([1.0, 0.0, 0.0], np.pi / 4), (T, 1))
    world = pm.points_to_world(corners, np.tile([0, 0, 0.1], (T, 1)), q45)
    assert float(pene(world)) == pytest.approx(100 * (half * np.sqrt(2) - 0.1), rel=1e-3)


# --- Skate ----------------------------------------------------------------------------------------------


def test_skate_sliding_foot_and_contact_rules():
    T, v = 30, 0.3  # m/s
    t = np.arange(T) / FPS
    base = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.05, 0.005], [0.1, 0.05, 0.01]])
    direction = np.array([0.6, 0.8, 0.0])
    pts = base[None] + (v * t)[:, None, None] * direction
    assert float(pm.foot_skate(pts)) == pytest.approx(1000 * v / FPS, rel=1e-4)  # 10 mm per frame
    lifted = pts.copy()
    lifted[T // 2:, :, 2] += 0.1  # swing phase: only the stance frames count
    assert float(pm.foot_skate(lifted)) == pytest.approx(1000 * v / FPS, rel=1e-4)
    flicker = pts.copy()
    flicker[1::2, :, 2] += 0.1  # never on the ground in two adjacent frames
    assert float(pm.foot_skate(flicker)) == 0.0
    static = np.broadcast_to(base, (T, 4, 3))
    assert float(pm.foot_skate(static)) == 0.0
    assert float(jax.jit(pm.foot_skate)(jp.asarray(pts))) == pytest.approx(1000 * v / FPS, rel=1e-4)


# --- Float ----------------------------------------------------------------------------------------------


def test_float_lowest_point_height():
    T = 8
    body = np.zeros((T, 3, 3))
    body[..., 2] = [0.07, 0.4, 1.2]
    flt = jax.jit(pm.body_float)
    assert float(flt(body)) == pytest.approx(70.0, rel=1e-4)
    body[T // 2:, 0, 2] = 0.0  # standing on the floor for half the frames
    assert float(flt(body)) == pytest.approx(35.0, rel=1e-4)
    body[:, 0, 2] = 0.003  # within the 5 mm tolerance
    assert float(flt(body)) == 0.0
    body[:, 0, 2] = -0.02  # below the floor: penetration, not float
    assert float(flt(body)) == 0.0


# --- Jitter ---------------------------------------------------------------------------------------------


def test_jitter_of_cubic_is_six_c():
    T, c = 31, 2.0
    t = np.arange(T) / FPS - 0.5
    pos = np.zeros((T, 5, 3))
    pos[..., 2] = (c * t**3)[:, None]
    pos[..., 0] = (0.7 * t**2 - 0.3 * t)[:, None]  # quadratic: no third derivative
    assert float(jax.jit(pm.jitter_pos)(jp.asarray(pos, jp.float32), FPS)) == pytest.approx(6 * c, rel=1e-2)
    assert float(jax.jit(pm.jitter_pos)(jp.asarray(pos[..., :2] * 0 + 1.0), FPS)) == 0.0


def test_style_signature_of_a_hop_forward():
    """Pelvis moving 2 m/s forward, rising 30 cm in a parabola; one toe lifted to 0.9 m on one frame."""
    T = 31
    t = np.arange(T) / FPS
    pos = np.zeros((T, 52, 3))
    pos[:, :, 0] = (2.0 * t)[:, None]
    pos[:, 0, 2] = 0.9 + 1.2 * t * (1.0 - t)  # apex +0.3 m at t = 0.5 s
    pos[10, names.BODY_INDEX["R_Toe"], 2] = 0.9
    sig = jax.jit(pm.style_signature)(jp.asarray(pos, jp.float32), FPS)
    assert float(sig["Speed_mps"]) == pytest.approx(2.0, rel=1e-4)
    assert float(sig["Pelvis_dz_cm"]) == pytest.approx(30.0, abs=0.05)
    assert float(sig["Foot_max_cm"]) == pytest.approx(90.0, abs=1e-3)
    # frames masked out do not count: without frame 10 the feet stay on the floor
    valid = np.arange(T) != 10
    assert float(pm.style_signature(jp.asarray(pos, jp.float32), FPS, valid)["Foot_max_cm"]) == pytest.approx(0.0)


def test_masked_frames_do_not_count():
    """Padding a segment with arbitrary frames and masking them out leaves every kernel's value unchanged."""
    rng = np.random.default_rng(3)
    T, pad = 12, 5
    pts = rng.normal(size=(T, 6, 3)) * 0.05
    hand_p, hand_q, obj_q = rng.normal(size=(T, 3)), _random_quats(rng, T), _random_quats(rng, T)
    junk = lambda a: np.concatenate([a, 10.0 * rng.normal(size=(pad,) + a.shape[1:])])
    valid = np.arange(T + pad) < T
    kernels = {"skate": lambda p, v: pm.foot_skate(p, 0.05, 0.0, v),
               "float": lambda p, v: pm.body_float(p, 0.0, -1.0, v),
               "pene": lambda p, v: pm.object_floor_penetration(p, 0.0, v),
               "jitter": lambda p, v: pm.jitter_pos(p, FPS, v)}
    for name, k in kernels.items():
        k = jax.jit(k)
        assert float(k(junk(pts), valid)) == pytest.approx(float(k(pts, None)), rel=1e-5), name
    cc = jax.jit(pm.contact_consistency)
    cons = cc(pts[0], hand_p, obj_q, hand_p, hand_q)
    cons_pad = cc(pts[0], junk(hand_p), junk(obj_q), junk(hand_p), junk(hand_q), valid)
    assert float(cons_pad) == pytest.approx(float(cons), rel=1e-4)
    contact = np.r_[np.ones(3, bool), np.zeros(9, bool), np.ones(pad, bool)]
    assert float(pm.contact_percentage(contact, valid)) == 25.0


# --- plan_metrics on FK-built clips ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def offsets():
    return fitted_skeleton().offsets


def _fk(offsets, root_pos, root_quat, dof):
    P, Q = forward_kinematics(jp.asarray(offsets, jp.float32), jp.asarray(root_pos, jp.float32),
                              jp.asarray(root_quat, jp.float32), jp.asarray(dof, jp.float32))
    return np.asarray(P), np.asarray(Q)


def _wrist_pose(offsets, root_pos, root_quat, dof):
    P, Q = _fk(offsets, root_pos, root_quat, dof)
    w = names.BODY_INDEX["R_Wrist"]
    return P[:, w], Q[:, w]


def test_plan_metrics_rigid_hold_from_onset(offsets):
    """Object glued to the right wrist from n_onset, far away before: C% = 100, C_cons = 0 on the segment."""
    rng = np.random.default_rng(2)
    T, n0 = 32, 9  # 32 frames: the FK op shapes plan_metrics' bucket uses, compiled once
    t = np.arange(T) / FPS
    root_pos = np.stack([0.5 * t, 0.1 * t, 1.0 + 0.02 * np.sin(t)], -1)
    root_quat = _axis_quat([0.0, 0.0, 1.0], 0.8 * t)
    dof = 0.3 * np.sin(t[:, None] * 3 + rng.uniform(0, 6, 153))
    wp, wq = _wrist_pose(offsets, root_pos, root_quat, dof)
    off_p, off_q = np.array([0.0, -0.04, 0.0]), _axis_quat([1.0, 0.0, 0.0], 0.4)
    obj_pos = wp + np.array(rot.quat_rotate(jp.asarray(wq), jp.asarray(np.broadcast_to(off_p, (T, 3)))))
    obj_quat = np.array(rot.quat_mul(jp.asarray(wq), jp.asarray(np.broadcast_to(off_q, (T, 4)))))
    obj_pos[:n0] = [3.0, 3.0, 0.5]  # resting far from the hand before the onset
    obj_quat[:n0] = ID_Q
    clip = from_arrays("hold", FPS, root_pos, root_quat, dof, object_pos=obj_pos, object_quat=obj_quat)
    surface = _box_corners(0.02)
    m = pm.plan_metrics(clip, offsets, surface, n0, hands="R")
    assert m["frames"] == T - n0 and m["hands"] == "R"
    assert m["C_pct"] == 100.0 and m["C_frac"] == 1.0
    assert m["C_cons_cm"] < 1e-3
    assert m["Pene_obj_cm"] == 0.0
    whole = pm.plan_metrics(clip, offsets, surface, 0)
    assert whole["C_pct"] == pytest.approx(100.0 * (T - n0) / T)
    assert whole["hands"] == "R" and whole["C_cons_cm"] > 10.0  # the object jumps metres in the hand frame


def test_plan_metrics_sliding_tpose_skate_float_jitter(offsets):
    """T-pose body gliding at v with its soles on the floor: Skate = 1000 v / fps, Float = 0, Jitter = 0;
    lifting it by 5 cm gives Float = 50 mm exactly and no skate."""
    from hoijax.body.skeleton import load_table
    from hoijax.data.retarget import lowest_sole_height, sole_points

    T, v = 32, 0.45
    soles = sole_points(load_table()["geoms"])
    t = np.arange(T) / FPS
    P, Q = _fk(offsets, np.zeros((T, 3)), np.tile(ID_Q, (T, 1)), np.zeros((T, 153)))  # same shapes: no recompile
    low = min(float(lowest_sole_height(P, Q, soles)[0]), float(P[0, :, 2].min()))
    root_pos = np.stack([v * t, np.zeros(T), np.full(T, -low)], -1)
    root_quat, dof = np.tile(ID_Q, (T, 1)), np.zeros((T, 153))
    obj_pos, obj_quat = np.tile([1.0, 0.0, 0.3], (T, 1)), np.tile(ID_Q, (T, 1))
    bc = np.zeros((T, 52), bool)
    bc[:3, pm.HAND_IDS["L"][0]] = True  # flags: left hand in contact on 3 of the segment's 30 frames
    clip = from_arrays("glide", FPS, root_pos, root_quat, dof, object_pos=obj_pos, object_quat=obj_quat,
                       body_contact=np.roll(bc, 2, 0))
    cfg = pm.PlanMetricsConfig(contact_source="flags")
    m = pm.plan_metrics(clip, offsets, _box_corners(0.1), 2, soles=soles, cfg=cfg)
    assert m["Skate_mm"] == pytest.approx(1000 * v / FPS, rel=1e-3)
    assert m["Float_mm"] == 0.0 and m["Jitter_pos"] < 1.0
    assert m["C_pct"] == pytest.approx(10.0) and m["hands"] == "L"
    up = clip.replace(root_pos=np.asarray(clip.root_pos) + np.float32([0, 0, 0.05]))
    m = pm.plan_metrics(up, offsets, _box_corners(0.1), 2, soles=soles, cfg=cfg)
    assert m["Float_mm"] == pytest.approx(50.0, abs=0.01) and m["Skate_mm"] == 0.0


def test_contacting_hands_rule():
    hc = np.zeros((10, 2), bool)
    hc[:6, 0], hc[:2, 1] = True, True
    assert pm.contacting_hands(hc) == "L"
    hc[:, 1] = True
    assert pm.contacting_hands(hc) == "LR"
    hc[:, :] = False
    hc[:3, 1] = True
    assert pm.contacting_hands(hc) == "R"


def test_plan_metrics_rejects_bad_inputs(offsets):
    T = 6
    clip = from_arrays("c", FPS, np.zeros((T, 3)), np.tile(ID_Q, (T, 1)), np.zeros((T, 153)),
                       object_pos=np.zeros((T, 3)), object_quat=np.tile(ID_Q, (T, 1)))
    with pytest.raises(ValueError, match="n_onset 3"):
        pm.plan_metrics(clip, offsets, _box_corners(0.1), 3)
    with pytest.raises(ValueError, match=r"shape \(8,\)"):
        pm.plan_metrics(clip, offsets, np.zeros(8), 0)
    with pytest.raises(ValueError, match="hands 'X'"):
        pm.plan_metrics(clip, offsets, _box_corners(0.1), 0, hands="X")
    with pytest.raises(ValueError, match="no object"):
        pm.plan_metrics(clip.replace(object_pos=None, object_quat=None), offsets, _box_corners(0.1), 0)
