import jax.numpy as jp
import numpy as np

from hoijax.body import rotations as rot

EY = np.array([0.0, 1.0, 0.0])


def _about_y(deg):
    return rot.quat_to_mat(rot.quat_from_axis_angle(EY, np.deg2rad(deg)))


def test_numpy_in_numpy_out_and_jax_in_jax_out():
    q = rot.quat_from_axis_angle(EY, np.float64(0.3))
    assert type(q) is np.ndarray and q.dtype == np.float64
    qj = rot.quat_from_axis_angle(jp.asarray(EY, jp.float32), jp.float32(0.3))
    assert not isinstance(qj, np.ndarray) and qj.dtype == jp.float32
    np.testing.assert_allclose(np.asarray(qj), q, atol=1e-7)


def test_nearest_triple_takes_the_other_branch_and_2pi_wraps():
    a = rot.mat_to_xyz_hinges(_about_y(100.0))
    np.testing.assert_allclose(np.abs(a), [np.pi, np.deg2rad(80.0), np.pi], atol=1e-9)  # the |b| <= 90 branch
    near = rot.nearest_xyz_hinges(a, np.array([0.0, np.deg2rad(95.0), 2 * np.pi]))
    np.testing.assert_allclose(near, [0.0, np.deg2rad(100.0), 2 * np.pi], atol=1e-9)
    R = rot.quat_to_mat(rot.xyz_hinges_to_quat(near))
    np.testing.assert_allclose(R, _about_y(100.0), atol=1e-9)


def test_a_knee_bending_past_90_degrees_keeps_continuous_hinges():
    deg = np.linspace(0.0, 170.0, 18)
    R = _about_y(deg)  # (18, 3, 3)
    principal = rot.mat_to_xyz_hinges(R)
    assert np.abs(np.diff(principal[:, 0])).max() > 3.0  # x jumps by pi at 90 deg without the fix
    c = rot.continuous_xyz_hinges(principal)
    np.testing.assert_allclose(c, np.stack([0 * deg, np.deg2rad(deg), 0 * deg], -1), atol=1e-9)
    np.testing.assert_allclose(rot.quat_to_mat(rot.xyz_hinges_to_quat(c)), R, atol=1e-9)
    cj = rot.continuous_xyz_hinges(jp.asarray(principal, jp.float32))  # the lax.scan path
    np.testing.assert_allclose(np.asarray(cj), c, atol=1e-5)
    # frame 0 follows `start`: the other branch of the same rotations, per joint (T, 2 joints, 3)
    two = np.stack([principal, principal], 1)
    start = np.array([[np.pi, np.pi, np.pi], [0.0, 0.0, 0.0]])
    c2 = rot.continuous_xyz_hinges(two, start=start)
    np.testing.assert_allclose(c2[:, 1], c, atol=1e-9)
    np.testing.assert_allclose(np.abs(c2[0, 0]), [np.pi, np.pi, np.pi], atol=1e-9)
    np.testing.assert_allclose(rot.quat_to_mat(rot.xyz_hinges_to_quat(c2[:, 0])), R, atol=1e-9)


def test_no_branch_change_far_from_gimbal_lock():
    # b = 30 deg and a 2.5 rad step in x and z: the other triple, (a + pi, 150 deg, c + pi), is nearer the
    # frame before, but b is 60 deg from gimbal lock, so the clip stays on its branch
    a0 = np.array([0.0, np.deg2rad(30.0), 0.0])
    a1 = np.array([2.5, np.deg2rad(30.0), 2.5])
    assert abs(rot.nearest_xyz_hinges(a1, a0)[1] - np.deg2rad(150.0)) < 1e-9
    np.testing.assert_allclose(rot.continuous_xyz_hinges(np.stack([a0, a1])), np.stack([a0, a1]), atol=1e-12)
