"""experiments/stance_slip.py on hand-built clips: a standing body dragged along the floor slides, one that walks
in place or hops does not; `unslide` takes the drag out of the root and leaves a clip without it alone."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from hoijax.body.skeleton import fitted_skeleton, load_table
from hoijax.data import retarget
from hoijax.data.clip import from_arrays, kinematics

SCRIPT = Path(__file__).parents[1] / "experiments" / "stance_slip.py"
spec = importlib.util.spec_from_file_location("stance_slip", SCRIPT)
stance_slip = importlib.util.module_from_spec(spec)
spec.loader.exec_module(stance_slip)

T, FPS = 20, 30.0


@pytest.fixture(scope="module")
def body():
    return fitted_skeleton().offsets, load_table()["geoms"]


def _standing(off, geoms, x, lift=None):
    """The rest pose with its soles on z = 0, the root at x (T,) along the floor, raised by lift (T,)."""
    eye = np.tile([1.0, 0, 0, 0], (T, 1))
    c = from_arrays("s", FPS, np.zeros((T, 3)), eye, np.zeros((T, 153)))
    kin = kinematics(c, off)
    h = -float(retarget.lowest_point_height(np.asarray(kin.body_pos, np.float64), kin.body_quat, geoms)[0])
    z = h + (np.zeros(T) if lift is None else lift)
    return from_arrays("s", FPS, np.stack([x, np.zeros(T), z], 1), eye, np.zeros((T, 153)))


def test_a_dragged_body_slides_with_both_feet_and_unslide_stops_it(body):
    off, geoms = body
    x = 1.5 * np.arange(T) / FPS  # 1.5 m/s along x, feet flat on the floor
    clip = _standing(off, geoms, x)
    disp, on = stance_slip.contact_slides(clip, off, geoms)
    assert on.all()
    np.testing.assert_allclose(disp[..., 0], 1.5 / FPS, atol=1e-5)
    np.testing.assert_allclose(disp[..., 1], 0.0, atol=1e-6)
    assert len(stance_slip.slip_frames(clip, off, geoms)) == T - 1  # 1.5 m/s > FAST on every frame pair
    fixed = stance_slip.unslide(clip, off, geoms)
    np.testing.assert_allclose(np.asarray(fixed.root_pos)[:, 0], 0.0, atol=1e-5)  # back where it started
    np.testing.assert_allclose(np.asarray(fixed.root_pos)[:, 2], np.asarray(clip.root_pos)[:, 2])
    assert len(stance_slip.slip_frames(fixed, off, geoms)) == 0


def test_a_slow_drag_and_a_hop_are_no_slip_and_a_flight_moves_nothing(body):
    off, geoms = body
    slow = _standing(off, geoms, 0.5 * np.arange(T) / FPS)  # 0.5 m/s: below FAST
    assert len(stance_slip.slip_frames(slow, off, geoms)) == 0
    lift = np.where((np.arange(T) >= 5) & (np.arange(T) < 15), 0.1, 0.0)
    hop = _standing(off, geoms, 3.0 * np.arange(T) / FPS, lift)  # travels fast, but only while in the air
    x = 3.0 * np.arange(T) / FPS
    disp, on = stance_slip.contact_slides(hop, off, geoms)
    assert not on[4:15].any() and on[:4].all() and on[15:].all()
    fixed = stance_slip.unslide(hop, off, geoms)
    dx = np.diff(np.asarray(fixed.root_pos)[:, 0])
    np.testing.assert_allclose(dx[4:15], np.diff(x)[4:15], atol=1e-5)  # the flight keeps its travel
    np.testing.assert_allclose(dx[:4], 0.0, atol=1e-5)
    np.testing.assert_allclose(dx[15:], 0.0, atol=1e-5)
