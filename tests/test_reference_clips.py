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
    assert np.median(d) <= 0.015
    assert (d < 0.03).mean() >= 0.65


def test_loader_drops_placeholder_row_and_flags_bad_rows(data_root):
    raw = np.load(data_root / "omomo/OMOMO_retarget_all.npz")["sub2_largetable_000"]
    assert np.all(raw[0, 321:325] == 0)  # the placeholder row
    c = load_bundle(names=["sub2_largetable_000"])["sub2_largetable_000"]
    assert len(c["dof"]) == len(raw) - 1
    from hoijax.data.omomo import parse_rows

    bad = raw.copy()
    bad[5, 100] = np.nan
    with pytest.raises(ValueError, match="clip x: non-finite values in row 5"):
        parse_rows("x", bad)
