import numpy as np
import pytest

from hoijax.assets.objects import OBJECT_NAMES, HullCaps, load_object
from hoijax.assets.scene import build_model


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_procedural_objects_have_real_dimensions(name):
    o = load_object(name, procedural=True)
    expected = {"smallbox": (0.237, 0.352, 0.146), "largebox": (0.47, 0.46, 0.41),
                "largetable": (0.56, 0.56, 0.46), "clothesstand": (0.5, 0.5, 1.5)}[name]
    np.testing.assert_allclose(o.extents, expected, atol=1e-3)
    assert o.source == "procedural"
    assert len(o.surface_points) >= 256


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_hull_caps_hold_for_every_object(name, data_root):
    caps = HullCaps()
    for procedural in (True, False):
        o = load_object(name, procedural=procedural, caps=caps)
        assert 1 <= len(o.hulls) <= caps.max_hulls
        assert all(4 <= len(h) <= caps.max_vertices for h in o.hulls)
        m = build_model(name, obj=o)  # MuJoCo accepts every hull as a convex mesh
        assert m.nmesh == len(o.hulls)
        assert (m.mesh_vertnum <= caps.max_vertices).all()


def test_real_mesh_hulls_cover_the_mesh(data_root, monkeypatch):
    o = load_object("largetable")
    assert o.source.startswith("mesh:")
    v = np.concatenate(o.hulls)
    lo, hi = o.render_mesh.bounds
    np.testing.assert_allclose(v.min(0), lo, atol=0.02)
    np.testing.assert_allclose(v.max(0), hi, atol=0.02)
    import coacd

    def no_decomposition(*_, **__):
        raise AssertionError("CoACD ran again: the on-disk cache was not used")

    monkeypatch.setattr(coacd, "run_coacd", no_decomposition)
    again = load_object("largetable")  # from the on-disk cache
    assert all(np.array_equal(a, b) for a, b in zip(o.hulls, again.hulls, strict=True))


def test_smallbox_proxy_is_the_box_its_sample_points_lie_on(data_root):
    """smallbox ships surface points only; they lie oblique in their frame, so its box must be oriented (the
    axis-aligned one over them had 3x the volume: the clips' fingers up to 10 cm inside it)."""
    import trimesh

    o = load_object("smallbox", data_root)
    assert o.source.startswith("oriented box") and len(o.hulls) == 1 and len(o.hulls[0]) == 8
    gap = np.abs(trimesh.proximity.signed_distance(o.render_mesh, o.surface_points))
    assert np.median(gap) < 0.005 and gap.max() < 0.015, (np.median(gap), gap.max())
    assert 0.0115 < o.render_mesh.volume < 0.0125  # 0.146 x 0.237 x 0.352 m


def test_box_axes_recover_a_rotated_box():
    import trimesh

    from hoijax.assets.objects import box_axes
    from hoijax.body import rotations as rot

    ext = np.array([0.1, 0.2, 0.3])
    pts, _ = trimesh.sample.sample_surface(trimesh.creation.box(extents=ext), 3000, seed=0)
    R_true = np.asarray(rot.quat_to_mat(np.array([0.9, 0.2, -0.3, 0.25]) / np.linalg.norm([0.9, 0.2, -0.3, 0.25])))
    centre = np.array([0.05, -0.02, 0.3])
    R, c, e = box_axes(pts @ R_true.T + centre)
    np.testing.assert_allclose(e, ext, atol=1e-6)
    np.testing.assert_allclose(c, centre, atol=1e-6)
    np.testing.assert_allclose(np.abs(R @ R_true), np.eye(3), atol=1e-6)  # axes up to sign, shortest first
    assert np.linalg.det(R) > 0


def test_unknown_object_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown object 'chair'"):
        load_object("chair")
