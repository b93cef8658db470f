import numpy as np
import pytest

from hoijax.body.skeleton import fitted_skeleton
from hoijax.data import humanml3d as H
from hoijax.data.clip import from_arrays, kinematics


def _walking_clip(T=40):
    t = np.arange(T) / 30.0
    yaw = 0.8 * t  # turning while moving
    root_quat = np.stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)], -1)
    root_pos = np.stack([np.cos(yaw), np.sin(yaw), 0.93 + 0.03 * np.sin(6 * t)], -1)
    dof = np.zeros((T, 153))
    dof[:, 3 * 0 + 1] = 0.4 * np.sin(6 * t)  # L_Hip_y swings
    dof[:, 3 * 4 + 1] = -0.4 * np.sin(6 * t)  # R_Hip_y
    return from_arrays("walk", 30.0, root_pos, root_quat, dof)


def test_encode_decode_round_trip():
    kin = kinematics(_walking_clip(), fitted_skeleton().offsets)
    P = H.to_yup(kin.body_pos.astype(np.float64))
    feats = H.encode(P)
    assert feats.shape == (39, 263)
    dec = H.decode_positions(feats)
    # the canonical input: floor at 0, frame-0 root over the origin facing +z
    canon = P.copy()
    canon[..., 1] -= canon[..., 1].min()
    canon -= canon[:1, :1] * np.array([1.0, 0.0, 1.0])
    canon = canon @ H._yrot(np.array(-H._heading(canon[:1])[0])).T
    np.testing.assert_allclose(dec, canon[:-1], atol=1e-5)


def test_static_pose_features_are_hand_computable():
    kin = kinematics(from_arrays("s", 30.0, np.tile([0, 0, 0.93], (3, 1)), np.tile([1.0, 0, 0, 0], (3, 1)),
                                 np.zeros((3, 153))), fitted_skeleton().offsets)
    f = H.encode(H.to_yup(kin.body_pos.astype(np.float64)))
    np.testing.assert_allclose(f[:, :3], 0.0, atol=1e-9)  # no turning, no root motion
    np.testing.assert_allclose(f[:, 193:259], 0.0, atol=1e-9)  # zero joint velocities
    np.testing.assert_array_equal(f[:, 259:], 1.0)  # both feet in contact
    with pytest.raises(ValueError, match="expected 263 features"):
        H.decode_positions(np.zeros((2, 262)))
