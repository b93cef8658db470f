"""Expert rewards and terminations on hand-made states: exact term values, thresholds, counter, NaN."""

from __future__ import annotations

import jax
import jax.numpy as jp
import numpy as np
import pytest

from hoijax.body import names
from hoijax.envs import rewards as R
from hoijax.envs import terminations as T

BP = jp.asarray(np.random.default_rng(0).normal(size=(52, 3)) * 0.3 + [0, 0, 1.0], jp.float32)
ID = jp.tile(jp.array([1.0, 0, 0, 0]), (52, 1))
PTS = jp.asarray(np.random.default_rng(1).normal(size=(32, 3)) * 0.2, jp.float32)
_fb = jax.jit(R.full_body_reward, static_argnames="cfg")
_hoi = jax.jit(R.hoi_reward, static_argnames="cfg")
_hoi_done = jax.jit(T.hoi_termination, static_argnames="cfg")


def _sim(**kw):
    s = dict(body_pos=BP, body_quat=ID, body_vel=jp.zeros((52, 3)), body_angvel=jp.zeros((52, 3)),
             body_contact=jp.zeros(52, bool), contact_force=jp.zeros(52), dof_vel=jp.zeros(153),
             object_pos=jp.array([0.5, 0.0, 0.9]), object_quat=jp.array([1.0, 0, 0, 0]),
             object_vel=jp.zeros(3), object_angvel=jp.zeros(3))
    return s | kw


PREV = dict(dof_vel=jp.zeros(153), object_vel=jp.zeros(3), object_angvel=jp.zeros(3))


def _full(sim, ref, tau=None, qd=None, step=None):
    tau = jp.zeros(63) if tau is None else tau
    qd = jp.zeros(63) if qd is None else qd
    return _fb(sim["body_pos"], sim["body_quat"], sim["body_vel"], sim["body_angvel"], ref, tau, qd, step)


def test_full_body_reward_is_one_at_reference():
    r, info = _full(_sim(), _sim())
    assert float(r) == pytest.approx(1.0, abs=1e-6)
    assert set(info) == {"pos", "rot", "vel", "ang_vel", "power"}


def test_full_body_terms_hand_computed():
    ref = _sim()
    # every body shifted 0.1 m on each axis: PHC's mean over bodies and xyz of dp^2 = 0.01
    r, info = _full(_sim(body_pos=BP + 0.1), ref)
    assert float(info["pos"]) == pytest.approx(np.exp(-100 * 0.01), rel=1e-4)
    assert float(r) == pytest.approx(0.5 * np.exp(-1.0) + 0.5, rel=1e-4)
    # every body yawed 0.1 rad: exp(-10 * 0.1^2)
    q = jp.tile(jp.array([np.cos(0.05), 0, 0, np.sin(0.05)], jp.float32), (52, 1))
    _, info = _full(_sim(body_quat=q), ref)
    assert float(info["rot"]) == pytest.approx(np.exp(-0.1), rel=1e-4)
    # 1 m/s error on x of every body: mean over xyz = 1/3
    _, info = _full(_sim(body_vel=jp.zeros((52, 3)).at[:, 0].set(1.0),
                         body_angvel=jp.zeros((52, 3)).at[:, 2].set(2.0)), ref)
    assert float(info["vel"]) == pytest.approx(np.exp(-0.1 / 3), rel=1e-5)
    assert float(info["ang_vel"]) == pytest.approx(np.exp(-0.1 * 4 / 3), rel=1e-5)
    # finger errors are not tracked by the full-body expert
    fingers = np.array([names.BODY_INDEX[b] for b in names.FINGER_BODIES])
    r, _ = _full(_sim(body_pos=BP.at[fingers].add(0.5)), ref)
    assert float(r) == pytest.approx(1.0, abs=1e-6)


def test_full_body_power_penalty():
    tau, qd = jp.full(63, 2.0), jp.full(63, -3.0)
    _, info = _full(_sim(), _sim(), tau, qd)
    assert float(info["power"]) == pytest.approx(-5e-4 * 6.0 * 63, rel=1e-6)
    assert float(_full(_sim(), _sim(), tau, qd, step=3)[1]["power"]) == 0.0  # PHC: off while progress <= 3
    assert float(_full(_sim(), _sim(), tau, qd, step=4)[1]["power"]) < 0.0
    # the sum is floored at 0 (a negative step reward would make falling early pay); the term is kept
    big = _full(_sim(), _sim(), 100.0 * tau, qd, step=4)
    assert float(big[0]) == 0.0 and float(big[1]["power"]) == pytest.approx(-5e-4 * 600.0 * 63, rel=1e-6)


def _ref_hoi(**kw):
    return {k: v for k, v in _sim(**kw).items() if k not in ("contact_force", "dof_vel")}


def test_hoi_reward_is_one_at_reference():
    left = np.array([names.BODY_INDEX[b] for b in names.HAND_BODIES["L"]])
    c = jp.zeros(52, bool).at[left].set(True)
    r, info = _hoi(_sim(body_contact=c), PREV, _ref_hoi(body_contact=c), PTS)
    assert float(r) == pytest.approx(1.0, abs=1e-5)
    for k in ("r_body", "r_object", "r_interaction", "r_contact", "rp", "rr", "rop", "ror", "rcg_hand_l"):
        assert float(info[k]) == pytest.approx(1.0, abs=1e-5), k


def test_hoi_terms_hand_computed():
    far = jp.array([20.0, 0.0, 0.9])  # object far away: body weights exp(-5 d) vanish but feet keep 1
    ref = _ref_hoi(object_pos=far)
    _, info = _hoi(_sim(object_pos=far, body_pos=BP + jp.array([0.1, 0, 0])), PREV, ref, PTS)
    assert float(info["rp"]) == pytest.approx(np.exp(-30 * 4 * 0.01 / 21), rel=1e-4)
    assert float(info["body_error"]) == pytest.approx(0.1, rel=1e-4)
    # object shifted 0.1 m in x: exp(-5 * 0.01 / 3) on position, surface points off by 0.1 m
    _, info = _hoi(_sim(object_pos=jp.array([0.6, 0.0, 0.9])), PREV, _ref_hoi(), PTS)
    assert float(info["rop"]) == pytest.approx(np.exp(-5 * 0.01 / 3), rel=1e-5)
    assert float(info["object_error"]) == pytest.approx(0.1, rel=1e-4)
    assert float(info["r_interaction"]) < 1.0
    # object velocity error 1 m/s on z: exp(-0.1 / 3)
    v = jp.array([0, 0, 1.0])
    _, info = _hoi(_sim(object_vel=v), PREV | {"object_vel": v}, _ref_hoi(), PTS)
    assert float(info["ropv"]) == pytest.approx(np.exp(-0.1 / 3), rel=1e-5)
    # hand contact (InterMimic): 0.5 (1 + exp(-5 e)) once the reference hand touches, e = the share of the
    # hand's 16 bodies the simulation has not touching
    left = np.array([names.BODY_INDEX[b] for b in names.HAND_BODIES["L"]])
    assert len(left) == 16
    two = jp.zeros(52, bool).at[left[[3, 6]]].set(True)
    _, info = _hoi(_sim(), PREV, _ref_hoi(body_contact=two), PTS)
    assert float(info["rcg_hand_l"]) == pytest.approx(0.5 * (1 + np.exp(-5)), rel=1e-6)
    assert float(info["rcg_hand_r"]) == 1.0  # the reference right hand touches nothing
    _, info = _hoi(_sim(body_contact=two.at[left[3]].set(False)), PREV, _ref_hoi(body_contact=two), PTS)
    assert float(info["rcg_hand_l"]) == pytest.approx(0.5 * (1 + np.exp(-5 * 15 / 16)), rel=1e-6)
    five = jp.zeros(52, bool).at[left[:5]].set(True)  # graded: more touching bodies, more reward
    _, info5 = _hoi(_sim(body_contact=five), PREV, _ref_hoi(body_contact=two), PTS)
    assert float(info5["rcg_hand_l"]) == pytest.approx(0.5 * (1 + np.exp(-5 * 11 / 16)), rel=1e-6)
    _, info = _hoi(_sim(body_contact=jp.zeros(52, bool).at[left].set(True)), PREV, _ref_hoi(body_contact=two), PTS)
    assert float(info["rcg_hand_l"]) == 1.0
    # joint acceleration 30 rad/s^2 on every dof: exp(-2e-5 * 900), off for the first 2 steps
    sim = _sim(dof_vel=jp.ones(153))
    assert float(_hoi(sim, PREV, _ref_hoi(), PTS)[1]["energy"]) == pytest.approx(np.exp(-2e-5 * 900), rel=1e-5)
    assert float(_hoi(sim, PREV, _ref_hoi(), PTS, step=2)[1]["energy"]) == 1.0
    # contact energy exp(-1e-9 (sum F)^2)
    _, info = _hoi(_sim(contact_force=jp.full(52, 100.0)), PREV, _ref_hoi(), PTS)
    assert float(info["contact_energy"]) == pytest.approx(np.exp(-1e-9 * 5200.0 ** 2), rel=1e-5)


def test_full_body_termination_threshold():
    ref = BP
    at = BP.at[5].add(jp.array([0.25, 0.0, 0.0]))
    assert not bool(T.full_body_termination(at, ref))
    assert bool(T.full_body_termination(BP.at[5].add(jp.array([0.2502, 0.0, 0.0])), ref))
    fingers = np.array([names.BODY_INDEX[b] for b in names.FINGER_BODIES])
    assert not bool(T.full_body_termination(BP.at[fingers].add(1.0), ref))  # untracked
    assert bool(T.full_body_termination(BP.at[0, 0].set(jp.nan), ref))


def test_hoi_termination_thresholds():
    c0 = jp.zeros(2, jp.int32)
    base = BP.at[0, 2].set(1.0)
    key = np.array([names.BODY_INDEX[b] for b in names.BODY_JOINTS])

    def done(sim, ref=None):
        d, _, info = _hoi_done(sim, ref or _ref_hoi(body_pos=base), PTS, c0)
        return bool(d), {k: bool(v) for k, v in info.items()}

    assert done(_sim(body_pos=base)) == (False, dict(fallen=False, body_error=False, object_error=False,
                                                     contact=False, nan=False))
    assert not done(_sim(body_pos=base.at[0, 2].set(0.3)))[1]["fallen"]
    assert done(_sim(body_pos=base.at[0, 2].set(0.299)))[1]["fallen"]
    assert not done(_sim(body_pos=base.at[key, 0].add(0.5)))[1]["body_error"]
    assert done(_sim(body_pos=base.at[key, 0].add(0.502)))[1]["body_error"]
    assert not done(_sim(body_pos=base, object_pos=jp.array([1.0, 0.0, 0.9])))[1]["object_error"]
    assert done(_sim(body_pos=base, object_pos=jp.array([1.002, 0.0, 0.9])))[1]["object_error"]
    assert done(_sim(body_pos=base, object_quat=jp.array([jp.nan, 0, 0, 0])))[1]["nan"]


def test_contact_miss_counter():
    counter = jp.zeros(2, jp.int32)
    miss = jp.array([True, False])
    for i in range(1, 11):
        counter, done = T.contact_miss_counter(counter, miss)
        assert counter.tolist() == [i, 0] and not bool(done)
    counter, done = T.contact_miss_counter(counter, miss)  # 11th consecutive miss: more than 10
    assert bool(done)
    counter, done = T.contact_miss_counter(counter, jp.array([False, True]))  # a match resets the count
    assert counter.tolist() == [0, 1] and not bool(done)


def test_hand_contact_mismatch():
    left = np.array([names.BODY_INDEX[b] for b in names.HAND_BODIES["L"]])
    ref = jp.zeros(52, bool).at[left].set(True)
    np.testing.assert_array_equal(T.hand_contact_mismatch(jp.zeros(52, bool), ref), [True, False])
    one_finger = jp.zeros(52, bool).at[names.BODY_INDEX["L_Index3"]].set(True)
    np.testing.assert_array_equal(T.hand_contact_mismatch(one_finger, ref), [False, False])
    # labels (-1 = must not touch) are not a reference contact
    np.testing.assert_array_equal(T.hand_contact_mismatch(jp.zeros(52, bool), -jp.ones(52)), [False, False])


def test_non_finite():
    assert not bool(T.non_finite({"a": jp.ones(3)}, jp.zeros(2, jp.int32)))
    assert bool(T.non_finite({"a": jp.ones(3), "b": jp.array([jp.inf])}))
