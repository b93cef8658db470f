"""OMOMO_retarget_all clips replayed on hoijax's body vs MuJoCo's kinematics of the reference XML."""

import jax
import jax.numpy as jp
import numpy as np
import pytest
import trimesh

from hoijax.assets.reference import reference_body_positions
from hoijax.body import skeleton
from hoijax.body.fk import forward_kinematics
from hoijax.data.omomo import load_bundle
from hoijax.eval.hand_contact import hand_surface_distance

CLIPS = [f"sub2_largetable_00{i}" for i in range(6)]


@pytest.fixture(scope="module")
def clips(data_root):
    return load_bundle(names=CLIPS)


def _reference_positions(c):
    return reference_body_positions(c["root_pos"], c["root_quat"], c["dof"])


@pytest.fixture(scope="module")
def ours(clips):
    """The fitted body's FK of every clip, in one jitted call over all frames (one compile, not one per length)."""
    cat = {k: np.concatenate([c[k] for c in clips.values()]) for k in ("root_pos", "root_quat", "dof")}
    P, _ = jax.jit(forward_kinematics)(skeleton.fitted_skeleton().offsets,
                                       *(jp.asarray(cat[k], jp.float32) for k in ("root_pos", "root_quat", "dof")))
    split = np.cumsum([len(c["dof"]) for c in clips.values()])[:-1]
    return dict(zip(clips, np.split(np.asarray(P, np.float64), split), strict=True))


def test_fitted_body_matches_reference_kinematics(clips, ours):
    err = np.concatenate([np.linalg.norm(ours[n] - _reference_positions(c), axis=-1) for n, c in clips.items()])
    assert np.median(err, axis=0).max() < 0.01  # every one of the 52 bodies within 1 cm median


def test_hand_contact_distance_on_fitted_body(clips, ours, data_root):
    mesh = trimesh.load(data_root / "objects/largetable/largetable.obj", force="mesh", process=False)
    d = np.concatenate([hand_surface_distance(ours[n], c["body_contact"], c["object_pos"],
                                              c["object_quat"], mesh) for n, c in clips.items()])
    assert len(d) > 500
    # the hand bodies flagged in contact touch the mesh (0.6 mm median); read as hinge angles, the file's
    # rotation vectors put them 7.2 mm away in the median and 29 % of them more than 3 cm away
    assert np.median(d) <= 0.003
    assert (d < 0.03).mean() >= 0.98


def test_fitted_body_reproduces_the_files_body_positions(clips, ours):
    """FK of the loaded hinge angles gives the file's stored body positions (columns 162:318) back."""
    err = np.concatenate([np.linalg.norm(ours[n] - c["body_pos_stored"], axis=-1) for n, c in clips.items()])
    assert err.max() < 1e-3  # float32 FK; the rotation vectors read as hinges miss by up to 0.69 m


def test_rotvec_to_xyz_hinges_by_hand():
    """A rotation of pi/2 about z is the hinge triple (0, 0, pi/2); a general rotation vector round-trips."""
    from hoijax.body import rotations as rot
    from hoijax.data.omomo import rotvec_to_xyz_hinges

    rv = np.zeros((2, 153))
    rv[0, 2] = np.pi / 2
    rv[1, 3:6] = [0.7, -0.4, 1.1]
    h = rotvec_to_xyz_hinges(rv)
    np.testing.assert_allclose(h[0, :3], [0.0, 0.0, np.pi / 2], atol=1e-12)
    q = np.asarray(rot.xyz_hinges_to_quat(h[1, 3:6]))
    want = np.asarray(rot.axis_angle_to_quat(rv[1, 3:6]))
    assert abs(abs(q @ want) - 1.0) < 1e-12  # the same rotation (q and -q alike)
    assert np.abs(h[1, 3:6] - rv[1, 3:6]).max() > 0.05  # and not the rotation vector itself


def test_loader_drops_placeholder_row_and_flags_bad_rows(data_root):
    raw = np.load(data_root / "omomo/OMOMO_retarget_all.npz")["sub2_largetable_000"]
    assert np.all(raw[0, 321:325] == 0)  # the placeholder row
    c = load_bundle(names=["sub2_largetable_000"], land=False)["sub2_largetable_000"]
    assert len(c["dof"]) == len(raw) - 1
    np.testing.assert_array_equal(c["root_pos"], raw[1:, 0:3])
    from hoijax.data.omomo import parse_rows

    bad = raw.copy()
    bad[5, 100] = np.nan
    with pytest.raises(ValueError, match="clip x: non-finite values in row 5"):
        parse_rows("x", bad)


def test_landing_row_by_hand():
    """A body 9, 5 and 2.5 cm above its floor level for three rows, then on it: landed at row 3 (2 cm tolerance);
    one that starts on the floor, or never comes within the tolerance in the rows searched, is kept whole."""
    from hoijax.data.omomo import landing_row

    lowest = np.array([0.09, 0.05, 0.025, 0.01, 0.0, 0.005] + [0.002] * 10)
    body = np.zeros((len(lowest), 52, 3))
    body[:, :, 2] = lowest[:, None] + np.linspace(0.0, 1.5, 52)  # the other bodies higher up
    assert landing_row(body) == 3
    assert landing_row(body[3:]) == 0
    assert landing_row(body, search=3) == 0


def test_retargeted_clips_begin_landed(data_root):
    """The retargeted set's first rows fall onto the floor (lowest body 4-14 cm up); the loader starts each clip
    where its body has landed: every clip's first frame has its lowest body within 2 cm of its floor level, the
    rows it drops are the file's rows 1..k (nothing else moves), and the source set is kept whole."""
    from hoijax.data.omomo import LANDING_TOL

    path = data_root / "omomo/OMOMO_retarget_all.npz"
    with np.load(path) as z:
        names = sorted(z.files)
        raw = {n: z[n] for n in names}
    landed = load_bundle(path)
    dropped = []
    for n in names:
        c, r = landed[n], raw[n]
        floor = np.median(r[1:, 162:318].reshape(-1, 52, 3)[..., 2].min(-1))  # the clip's floor level
        assert c["body_pos_stored"][0, :, 2].min() <= floor + LANDING_TOL, n
        k = len(r) - 1 - len(c["root_pos"])
        np.testing.assert_array_equal(c["root_pos"], r[1 + k:, 0:3], err_msg=n)
        dropped.append(k)
        if k:  # what was dropped was in the air
            assert r[1:1 + k, 162:318].reshape(k, 52, 3)[..., 2].min() > floor + LANDING_TOL, n
    assert len(dropped) == 51 and min(dropped) >= 1 and max(dropped) <= 8 and np.median(dropped) == 3
    src = data_root / "omomo/OMOMO_all.npz"
    if src.exists():
        with np.load(src) as z:
            n = sorted(z.files)[0]
            assert len(load_bundle(src, [n], drop_first=False)[n]["root_pos"]) == len(z[n])
