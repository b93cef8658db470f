"""Hovering references (retarget.ground_hover): a stretch off the floor whose centre of mass does not fall is
lowered onto it; real flights, stretches at a clip's ends and the joints stay. Hand-built clips, DeepMimic kick."""

import numpy as np
import pytest

from hoijax.body.skeleton import fitted_skeleton, load_table
from hoijax.data import retarget
from hoijax.data.clip import from_arrays, kinematics, mirror
from hoijax.data.deepmimic import load_deepmimic

T = 40


@pytest.fixture(scope="module")
def body():
    t = load_table()
    return fitted_skeleton().offsets, t["geoms"], t["body_mass"]


def _lowest(clip, off, geoms):
    kin = kinematics(clip, off)
    return retarget.lowest_point_height(np.asarray(kin.body_pos, np.float64), kin.body_quat, geoms)


def _standing(off, geoms, lift):
    """T frames of the rest pose, soles on z = 0, the whole body raised by lift (T,) m."""
    eye = np.tile([1.0, 0, 0, 0], (T, 1))
    c = from_arrays("stand", 30.0, np.zeros((T, 3)), eye, np.zeros((T, 153)))
    h = -float(_lowest(c, off, geoms)[0])
    return from_arrays("stand", 30.0, np.stack([np.zeros(T), np.zeros(T), h + lift], 1), eye, np.zeros((T, 153)))


def _bump(a, b, height):
    """0 outside [a, b), a half sine of `height` m inside: a slow rise and fall, nothing like free fall."""
    out = np.zeros(T)
    out[a:b] = height * np.sin(np.pi * (np.arange(a, b) - a + 1) / (b - a + 1))
    return out


def test_lowest_point_and_centre_of_mass_against_hand_values(body):
    off, geoms, mass = body
    c = _standing(off, geoms, np.linspace(0.0, 0.39, T))  # raised 1 cm more each frame
    z = _lowest(c, off, geoms)
    np.testing.assert_allclose(z, np.linspace(0.0, 0.39, T), atol=1e-5)
    kin = kinematics(c, off)
    com = retarget.com_height(np.asarray(kin.body_pos, np.float64), kin.body_quat, geoms, mass)
    np.testing.assert_allclose(np.diff(com), 0.01, atol=1e-5)  # a rigid lift moves the centre of mass as much
    assert 0.8 < com[0] < 1.1  # a standing adult's centre of mass is about 0.55 of the height


def test_airborne_runs_split_at_a_stance_that_stops_short_of_the_floor():
    z = np.array([0, 0, 0.05, 0.1, 0.05, 0.012, 0.05, 0.1, 0.05, 0, 0.003, 0.04, 0.04])
    assert retarget.airborne_runs(z) == [(2, 5), (6, 9), (11, 13)]  # 0.012 m is a dip, 0.003 m is on the floor
    assert retarget.airborne_runs(z, near=0.0) == [(2, 9), (11, 13)]


def test_free_fall_residual_is_zero_for_a_parabola_and_large_for_a_hover():
    t = np.arange(T) / 30.0
    fall = 1.0 + 2.0 * t - 0.5 * retarget.GRAVITY * t ** 2
    assert retarget.free_fall_residual(fall, 30.0, 5, 30) == pytest.approx(0.0, abs=1e-9)
    # held still for a second: the best free-fall parabola through 27 frames misses it by centimetres
    assert retarget.free_fall_residual(np.ones(T), 30.0, 5, 30) > 0.05


def test_a_hover_is_lowered_onto_the_floor_and_nothing_else_moves(body):
    off, geoms, mass = body
    c = _standing(off, geoms, _bump(10, 30, 0.08))
    runs, _ = retarget.hover_runs(c, off, geoms, mass)
    assert [(a, b) for a, b, _ in runs] == [(10, 30)] and runs[0][2] > retarget.HOVER_RESIDUAL
    out = retarget.ground_hover(c, off, geoms, mass)
    np.testing.assert_allclose(_lowest(out, off, geoms), 0.0, atol=1e-5)
    np.testing.assert_array_equal(np.asarray(out.dof), np.asarray(c.dof))
    np.testing.assert_array_equal(np.asarray(out.root_pos)[:, :2], np.asarray(c.root_pos)[:, :2])


def test_a_free_fall_flight_and_a_stretch_at_the_clip_start_stay(body):
    off, geoms, mass = body
    t, g = np.arange(1, 17) / 30.0, retarget.GRAVITY
    hop = np.zeros(T)
    hop[10:26] = 0.5 * g * (16 / 30.0) * t - 0.5 * g * t ** 2  # leaves the floor after frame 9, lands at 25
    assert hop.max() > 0.3  # a 0.53 s jump, 35 cm high (g T^2 / 8)
    flight = _standing(off, geoms, hop)
    np.testing.assert_array_equal(np.asarray(retarget.ground_hover(flight, off, geoms, mass).root_pos),
                                  np.asarray(flight.root_pos))
    start = np.zeros(T)
    start[:20] = 0.3  # standing on a 30 cm box, then on the floor: scenery the clip does not hold
    boxed = _standing(off, geoms, start)
    np.testing.assert_array_equal(np.asarray(retarget.ground_hover(boxed, off, geoms, mass).root_pos),
                                  np.asarray(boxed.root_pos))


def test_ground_hover_refuses_a_clip_with_an_object(body):
    off, geoms, mass = body
    c = _standing(off, geoms, np.zeros(T))
    c = c.replace(object_name="smallbox", object_pos=np.zeros((T, 3), np.float32),
                  object_quat=np.tile(np.float32([1, 0, 0, 0]), (T, 1)))
    with pytest.raises(ValueError, match="stand has an object"):
        retarget.ground_hover(c, off, geoms, mass)


def test_deepmimic_kick_stands_on_the_floor_and_the_jump_keeps_its_flights(body, data_root):
    off, geoms, mass = body
    raw = load_deepmimic("kick", off, geoms, floor=False)
    kick = load_deepmimic("kick", off, geoms)
    assert retarget.hover_runs(raw, off, geoms, mass)[0]  # the source stands 11 cm up on a bent knee
    assert not retarget.hover_runs(kick, off, geoms, mass)[0]
    z, z_raw = _lowest(kick, off, geoms), _lowest(raw, off, geoms)
    assert z_raw[15:35].max() > 0.08 and np.abs(z[19:34]).max() < 1e-3 and z[15:35].max() < 0.03
    jump = load_deepmimic("jump", off, geoms)
    assert _lowest(jump, off, geoms).max() > 0.15  # the flights stay in the air


def test_settle_puts_a_mirrored_clip_back_on_the_floor(body, data_root):
    off, geoms, _ = body
    walk = load_deepmimic("walk", off, geoms)
    m = mirror(walk)
    assert _lowest(walk, off, geoms).min() > -1e-3
    assert _lowest(m, off, geoms).min() < -4e-3  # our left leg is 7 mm longer: the mirror sinks
    assert _lowest(retarget.settle(m, off, geoms), off, geoms).min() > -1e-3
