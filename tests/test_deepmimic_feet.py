"""DeepMimic feet on the floor: floor_feet's toe bend and leg lift, on hand-built poses and the real run."""

import jax.numpy as jp
import numpy as np
import pytest

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.skeleton import fitted_skeleton, load_table
from hoijax.data import retarget
from hoijax.data.clip import from_arrays
from hoijax.data.deepmimic import _align, _axis_rot, _hinges_near, floor_feet, load_deepmimic

LEG = {s: list(names.dof_indices([f"{s}_Hip", f"{s}_Knee", f"{s}_Ankle"])) for s in "LR"}
TOE_Y = {s: 3 * names.JOINT_BODIES.index(f"{s}_Toe") + 1 for s in "LR"}


@pytest.fixture(scope="module")
def body():
    return fitted_skeleton().offsets, load_table()["geoms"]


_lowest = retarget.clip_sole_heights


def _standing(off, geoms, dof1, dz=0.0):
    """2 frames: rest pose with soles on z = 0, then `dof1` with the root raised by dz."""
    eye = np.array([[1.0, 0, 0, 0]] * 2)
    c = from_arrays("t", 30.0, np.zeros((2, 3)), eye, np.zeros((2, 153)))
    h = -float(_lowest(c, off, geoms)[1][0])
    return from_arrays("t", 30.0, np.array([[0, 0, h], [0, 0, h + dz]]), eye, np.stack([np.zeros(153), dof1]))


def test_rotation_helpers():
    ex, ey, ez = np.eye(3)
    np.testing.assert_allclose(_axis_rot(ez, np.array(np.pi / 2)) @ ex, ey, atol=1e-12)
    R = _align(np.array([0.0, 0, -2]), np.array([1.0, 0, -1]))  # 45 deg about +y
    np.testing.assert_allclose(R @ np.array([0.0, 0, -1]), np.array([1.0, 0, -1]) / np.sqrt(2), atol=1e-12)
    np.testing.assert_allclose(R @ ey, ey, atol=1e-12)
    # the decomposition picked is the one nearest the reference, 2 pi wraps included
    ang = np.array([0.3, 2.0, -0.4])  # |y| > 90 deg: mat_to_xyz_hinges alone returns the other triple
    M = np.asarray(rot.quat_to_mat(rot.xyz_hinges_to_quat(jp.asarray(ang))), np.float64)
    np.testing.assert_allclose(_hinges_near(M, ang + 0.01), ang, atol=1e-5)
    np.testing.assert_allclose(_hinges_near(M, ang + [2 * np.pi, 0, 0]), ang + [2 * np.pi, 0, 0], atol=1e-5)


def test_sunk_feet_are_lifted_by_the_knee_with_the_foot_orientation_kept(body):
    off, geoms = body
    c = _standing(off, geoms, np.zeros(153), dz=-0.05)  # frame 1: whole body 5 cm into the floor
    out = floor_feet(c, off, geoms)
    k0, z0 = _lowest(c, off, geoms)
    k1, z1 = _lowest(out, off, geoms)
    assert z0[1] == pytest.approx(-0.05, abs=1e-4)
    assert z1[1] == pytest.approx(0.0, abs=2e-4) and z1[0] == pytest.approx(0.0, abs=2e-4)
    np.testing.assert_array_equal(np.asarray(out.root_pos), np.asarray(c.root_pos))
    for s in "LR":
        a = names.BODY_INDEX[f"{s}_Ankle"]
        lift = -float(_lowest(c, off, geoms, s)[1][1])  # each foot rises by its own depth (4.5 / 5.0 cm)
        assert 0.04 < lift <= 0.0501
        np.testing.assert_allclose(k1.body_pos[1, a] - k0.body_pos[1, a], [0, 0, lift], atol=3e-4)
        np.testing.assert_allclose(np.abs(np.sum(k1.body_quat[1, a] * k0.body_quat[1, a])), 1.0, atol=1e-5)
        assert out.dof[1, 3 * names.JOINT_BODIES.index(f"{s}_Knee") + 1] > np.deg2rad(10)  # flexes, not hyper
    np.testing.assert_array_equal(np.asarray(out.dof)[0], 0.0)  # frame 0 needed nothing


def test_plantarflexed_foot_bends_the_toe_only(body):
    off, geoms = body
    dof = np.zeros(153)
    dof[3 * names.JOINT_BODIES.index("L_Ankle") + 1] = np.deg2rad(30.0)  # +y: toes down, heel up
    c = _standing(off, geoms, dof)
    kin, _ = _lowest(c, off, geoms)
    a = names.BODY_INDEX["L_Ankle"]
    soles = retarget.sole_points(geoms)
    R = np.asarray(rot.quat_to_mat(jp.asarray(kin.body_quat[1, a])))
    ankle_box = (kin.body_pos[1, a] + soles[a] @ R.T)[:, 2].min()
    c = c.replace(root_pos=np.asarray(c.root_pos) + [0, 0, 0.005 - ankle_box] * np.array([[0], [1]]))
    z_before = _lowest(c, off, geoms)[1]
    assert z_before[1] < -0.01  # the rigid toe box pokes through the floor, the ankle box is 5 mm above
    out = floor_feet(c, off, geoms)
    z = _lowest(out, off, geoms)[1]
    toe = float(out.dof[1, TOE_Y["L"]])
    assert 0.0 <= z[1] <= 0.003  # just onto the floor (0.5 deg grid)
    assert np.deg2rad(-60) <= toe < np.deg2rad(-5)  # dorsiflexion (-y), within the bend limit
    legs = LEG["L"] + LEG["R"]
    np.testing.assert_array_equal(np.asarray(out.dof)[:, legs], np.asarray(c.dof)[:, legs])
    changed = np.nonzero(np.asarray(out.dof) != np.asarray(c.dof))
    assert set(zip(*changed, strict=True)) <= {(0, TOE_Y["L"]), (1, TOE_Y["L"])}
    # frame 0 needed nothing: its toe only ramps in, TOE_STEP short of frame 1's bend
    assert float(out.dof[0, TOE_Y["L"]]) == pytest.approx(min(0.0, toe + retarget.TOE_STEP), abs=np.deg2rad(0.5))


def test_toe_choice_stays_on_one_branch():
    """Hand-computed Viterbi case: frames 1-2 need a toe bend, either branch (-1 or +1 rad) clears the floor
    and each frame prefers another by 1-2 mm. Alone per frame the choice flips -1 -> +1; charged 0.02 m per rad
    of edit change (beyond 20 deg a frame) it holds -1 (cost 1 mm + 2 x 0.02 x (1 - 0.349) = 27 mm, against
    2 mm + 2 x 13 mm for +1 and 59 mm for the flip)."""
    edit = np.broadcast_to([0.0, -1.0, 1.0], (4, 3))  # candidate 0 keeps the source's toe
    cost = np.array([[0, 0.1, 0.1], [0.05, 0, 0.002], [0.05, 0.001, 0], [0, 0.1, 0.1]])
    np.testing.assert_array_equal(retarget._smooth_toe_choice(cost, edit, 0.0, 0.0), [0, 1, 2, 0])
    np.testing.assert_array_equal(retarget._smooth_toe_choice(cost, edit, 0.02, np.deg2rad(20)), [0, 1, 1, 0])
    # at 1 m per rad the bend (2 m in and out) costs 20x the lift it saves (0.1 m): the leg lifts instead
    np.testing.assert_array_equal(retarget._smooth_toe_choice(cost, edit, 1.0, 0.0), [0, 0, 0, 0])


def test_deepmimic_run_soles_stay_on_the_floor(body, data_root):
    off, geoms = body
    raw = load_deepmimic("run", off, geoms, floor=False)
    c = load_deepmimic("run", off, geoms)
    _, z_raw = _lowest(raw, off, geoms)
    kin, z = _lowest(c, off, geoms)
    st = retarget.stance_frames(kin.body_pos, c.fps)
    assert z_raw.min() < -0.05  # the source's heel strike sinks the foot (-9.2 cm on our body)
    assert z.min() >= -0.02 and st.sum() >= 3
    assert abs(float(np.median(z[st]))) <= 0.02
    # only leg and toe hinges change; the root and every other joint are the source's
    np.testing.assert_array_equal(np.asarray(c.root_pos), np.asarray(raw.root_pos))
    keep = np.setdiff1d(np.arange(153), LEG["L"] + LEG["R"] + list(TOE_Y.values()))
    np.testing.assert_array_equal(np.asarray(c.dof)[:, keep], np.asarray(raw.dof)[:, keep])
