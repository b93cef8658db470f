import numpy as np

from hoijax.body import rotations as rot
from hoijax.data.clip import from_arrays
from hoijax.data.smplx_params import arrays_to_params, load_smplx_params, params_to_arrays, save_smplx_params


def _random_clip(T=7, seed=0):
    rng = np.random.default_rng(seed)
    # a smooth motion (hinges drift <= 0.1 rad a frame, |y hinge| <= 1.46 < pi/2): the loader keeps each
    # frame on the triple that continues the one before, here the |b| <= pi/2 one throughout
    dof = rng.uniform(-1.0, 1.0, (1, 153)) + rng.uniform(-0.1, 0.1, (1, 153)) * np.arange(T)[:, None]
    q = rng.normal(size=(T, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.sign(q[:, :1])
    return from_arrays("r", 30.0, rng.normal(size=(T, 3)), q, dof)


def test_smplx_round_trip_on_known_poses(tmp_path):
    clip = _random_clip()
    path = tmp_path / "clip.npz"
    save_smplx_params(path, clip, betas=np.linspace(-1, 1, 10))
    back = load_smplx_params(path)
    np.testing.assert_allclose(np.asarray(back.dof), np.asarray(clip.dof), atol=1e-5)
    np.testing.assert_allclose(np.asarray(back.root_pos), np.asarray(clip.root_pos), atol=1e-5)
    dots = np.abs(np.sum(np.asarray(back.root_quat) * np.asarray(clip.root_quat), -1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-5)
    assert back.fps == 30.0


def test_smplx_axes_hand_computed():
    """A left-knee flexion about SMPL-X's +x (the body's left axis) is a rotation about our +y."""
    poses = np.zeros((1, 165))
    poses[0, 3 * 4 + 0] = 0.5  # joint 4 = left_knee, axis-angle along x
    a = params_to_arrays(poses, np.zeros((1, 3)), np.zeros(10))
    from hoijax.body import names

    k = names.JOINT_BODIES.index("L_Knee")
    np.testing.assert_allclose(a["dof"][0, 3 * k:3 * k + 3], [0.0, 0.5, 0.0], atol=1e-6)
    # identity global orient: our root is P^T, so our forward axis (x) lands on SMPL-X's z
    R = np.asarray(rot.quat_to_mat(a["root_quat"][0]))
    np.testing.assert_allclose(R @ np.array([1.0, 0, 0]), [0, 0, 1], atol=1e-6)
    p = arrays_to_params(a["root_pos"], a["root_quat"], a["dof"])
    np.testing.assert_allclose(p["poses"], poses, atol=1e-6)


def test_smplx_knee_flexion_past_90_degrees_stays_on_one_hinge_branch():
    from hoijax.body import names

    flex = np.linspace(0.0, 2.5, 11)  # rad; passes 90 deg at frame 7
    poses = np.zeros((11, 165))
    poses[:, 3 * 4 + 0] = flex  # left_knee about SMPL-X's x = our y
    a = params_to_arrays(poses, np.zeros((11, 3)), np.zeros(10))
    k = names.JOINT_BODIES.index("L_Knee")
    np.testing.assert_allclose(a["dof"][:, 3 * k:3 * k + 3], np.stack([0 * flex, flex, 0 * flex], -1), atol=1e-6)
