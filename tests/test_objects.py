import numpy as np
import pytest

from hoijax.assets.objects import OBJECT_NAMES, HullCaps, load_object
from hoijax.assets.scene import build_model


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_procedural_objects_have_real_dimensions(name):
    o = load_object(name, procedural=True)
    expected = {"smallbox": (0.38, 0.42, 0.23), "largebox": (0.47, 0.46, 0.41),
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


def test_unknown_object_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown object 'chair'"):
        load_object("chair")
