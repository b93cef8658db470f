"""BVH feet on the floor: lowering slow floating feet (hand-built poses), real Bandai and iClone CC clips."""

import jax.numpy as jp
import numpy as np
import pytest

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.skeleton import fitted_skeleton, load_table
from hoijax.data import retarget
from hoijax.data.clip import from_arrays, kinematics
from hoijax.data.mocap import bandai_text, load_bvh_clip

LEG = {s: list(names.dof_indices([f"{s}_Hip", f"{s}_Knee", f"{s}_Ankle"])) for s in "LR"}
TOE_Y = {s: 3 * names.JOINT_BODIES.index(f"{s}_Toe") + 1 for s in "LR"}
KNEE_Y = {s: 3 * names.JOINT_BODIES.index(f"{s}_Knee") + 1 for s in "LR"}


@pytest.fixture(scope="module")
def body():
    return fitted_skeleton().offsets, load_table()["geoms"]


_foot_z = retarget.clip_sole_heights


def _crouch(off, geoms, height, vx=0.0, T=5):
    """T frames of a knees-bent pose, its lowest sole at `height` (m), the root moving along x at vx m/s."""
    dof = np.zeros(153)
    for s in "LR":
        dof[3 * names.JOINT_BODIES.index(f"{s}_Hip") + 1] = -0.4
        dof[KNEE_Y[s]] = 0.8
        dof[3 * names.JOINT_BODIES.index(f"{s}_Ankle") + 1] = -0.4
    eye, dofs = np.array([[1.0, 0, 0, 0]] * T), np.tile(dof, (T, 1))
    c = from_arrays("t", 30.0, np.zeros((T, 3)), eye, dofs)
    z0 = float(_foot_z(c, off, geoms)[1][0])
    pos = np.stack([vx * np.arange(T) / 30.0, np.zeros(T), np.full(T, height - z0)], 1)
    return from_arrays("t", 30.0, pos, eye, dofs)


def test_slow_floating_feet_are_lowered_with_the_foot_orientation_kept(body):
    off, geoms = body
    c = _crouch(off, geoms, 0.03)  # standing still, soles 3 cm above the floor (a retargeting float)
    out = retarget.floor_feet(c, off, geoms)
    k0, k1 = kinematics(c, off), kinematics(out, off)
    np.testing.assert_array_equal(np.asarray(out.root_pos), np.asarray(c.root_pos))
    for s in "LR":
        a = names.BODY_INDEX[f"{s}_Ankle"]
        z0, z1 = _foot_z(c, off, geoms, s)[1], _foot_z(out, off, geoms, s)[1]
        assert 0.029 < z0[0] < 0.031 + 0.02  # this foot floats (the other may float a bit more)
        np.testing.assert_allclose(z1, 0.0, atol=2e-4)  # onto the floor
        # the ankle drops straight down by the foot's own float, its world rotation unchanged
        np.testing.assert_allclose(k1.body_pos[:, a] - k0.body_pos[:, a], np.outer(-z0, [0, 0, 1]), atol=3e-4)
        np.testing.assert_allclose(np.abs(np.sum(k1.body_quat[:, a] * k0.body_quat[:, a], -1)), 1.0, atol=1e-5)
        assert np.all(out.dof[:, KNEE_Y[s]] < c.dof[:, KNEE_Y[s]] - np.deg2rad(3))  # the knee extends
    keep = np.setdiff1d(np.arange(153), LEG["L"] + LEG["R"])
    np.testing.assert_array_equal(np.asarray(out.dof)[:, keep], np.asarray(c.dof)[:, keep])


def test_lowering_tapers_off_for_high_or_fast_feet(body):
    off, geoms = body
    drop = retarget.FLOAT_DROP
    # float 1.5 float_drop: half of it is lowered (taper from float_drop to 2 float_drop)
    c = _crouch(off, geoms, 1.5 * drop)
    z0, z1 = _foot_z(c, off, geoms, "L")[1], _foot_z(retarget.floor_feet(c, off, geoms), off, geoms, "L")[1]
    w = (2 * drop - z0) / drop
    np.testing.assert_allclose(z1, z0 * (1 - w), atol=3e-4)
    assert 0.3 < w[0] < 0.5
    # jump apex (above 2 float_drop) and a swing foot (1 m/s > 1.5 x 0.3 m/s): untouched
    for c in (_crouch(off, geoms, 2.2 * drop), _crouch(off, geoms, 0.03, vx=1.0)):
        out = retarget.floor_feet(c, off, geoms)
        np.testing.assert_array_equal(np.asarray(out.dof), np.asarray(c.dof))
    # the left foot floats 4 mm (within FLOAT_TOL): its leg stays; the right one floats 9.2 mm, in the ramp
    # from FLOAT_TOL to 2 FLOAT_TOL, and comes down by (z - tol) / tol of it
    tol = retarget.FLOAT_TOL
    c = _crouch(off, geoms, 0.8 * tol)
    out = retarget.floor_feet(c, off, geoms)
    np.testing.assert_array_equal(np.asarray(out.dof)[:, LEG["L"]], np.asarray(c.dof)[:, LEG["L"]])
    zr = _foot_z(c, off, geoms, "R")[1]
    assert tol < zr[0] < 2 * tol
    np.testing.assert_allclose(_foot_z(out, off, geoms, "R")[1], zr * (1 - (zr - tol) / tol), atol=2e-4)
    # float_drop=0: lift only
    c = _crouch(off, geoms, 0.03)
    np.testing.assert_array_equal(np.asarray(retarget.floor_feet(c, off, geoms, float_drop=0.0).dof),
                                  np.asarray(c.dof))


def test_floor_feet_is_still_importable_from_deepmimic():
    from hoijax.data import deepmimic

    assert deepmimic.floor_feet is retarget.floor_feet


@pytest.mark.parametrize("rel", ["bandai/dataset-1_kick_normal_001.bvh", "cmu/cmu_01_01_forward_jumps.bvh"])
def test_bvh_soles_stay_on_the_floor(rel, body, data_root):
    """Bandai 1 kick (sinks 4.5 cm raw) and the iClone CC forward jumps: 4 s each, one 128-frame IK bucket."""
    off, geoms = body
    path = data_root / rel
    if not path.exists():
        pytest.skip(f"{path} not found")
    raw, rep = load_bvh_clip(path, off, geoms, text=bandai_text(path), max_seconds=4, floor=False)
    assert rep["frames"] <= 128
    c = retarget.floor_feet(raw, off, geoms)  # what load_bvh_clip(floor=True) returns, without a second IK
    _, z_raw = _foot_z(raw, off, geoms)
    kin, z = _foot_z(c, off, geoms)
    st = retarget.stance_frames(kin.body_pos, c.fps)
    within = lambda zz: float(np.mean(np.abs(zz[st]) <= 0.02))
    assert z_raw.min() < -0.01  # the IK fit puts a sole corner through the floor (geometry v1: 1.5 cm)
    assert z.min() >= -0.02 and z.min() >= -2e-3 and st.sum() >= 30
    assert abs(float(np.median(z[st]))) <= 0.02
    assert within(z) >= max(within(z_raw), 0.95)
    np.testing.assert_array_equal(np.asarray(c.root_pos), np.asarray(raw.root_pos))
    keep = np.setdiff1d(np.arange(153), LEG["L"] + LEG["R"] + list(TOE_Y.values()))
    np.testing.assert_array_equal(np.asarray(c.dof)[:, keep], np.asarray(raw.dof)[:, keep])
    G = np.asarray(rot.quat_to_mat(jp.asarray(kin.body_quat[:, names.BODY_INDEX["L_Ankle"]])))
    assert np.all(np.isfinite(G))
