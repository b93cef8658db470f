import numpy as np

from hoijax.body import skeleton


def test_fit_recovers_known_betas():
    """A target made by mannequin-x itself from known betas is fitted back (no corrections)."""
    betas = np.array([0.5, -0.3, 0.2, 0.0, 0.1, -0.2, 0.0, 0.05, 0.0, 0.0])
    target = skeleton.mannequin_rest_joints(betas)
    s = skeleton.fit_skeleton(target, ridge=1e-9, tol=1e-4)
    np.testing.assert_allclose(s.betas, betas, atol=1e-3)
    assert s.corrected == ()
    np.testing.assert_allclose(s.rest_positions, target - target[0], atol=1e-4)


def test_per_bone_correction_reaches_target():
    target = skeleton.mannequin_rest_joints(np.zeros(10)).copy()
    from hoijax.body import names

    moved = [names.BODY_INDEX[b] for b in names.HAND_BODIES["L"]]  # L_Wrist and its fingers
    target[moved] += [0.0, 0.03, 0.0]  # 3 cm outward: no betas can do that to one hand
    s = skeleton.fit_skeleton(target, ridge=1e-3, tol=0.004)
    assert "L_Wrist" in s.corrected
    assert np.abs(s.rest_positions - (target - target[0])).max() < 0.01


def test_shipped_table_matches_reference(reference):
    fitted = skeleton.fitted_skeleton()
    err = np.linalg.norm(fitted.rest_positions - reference.rest_positions, axis=1)
    assert err.max() < 1e-3
    neutral = skeleton.neutral_skeleton()
    nerr = np.linalg.norm(neutral.rest_positions - reference.rest_positions, axis=1)
    assert 0.01 < nerr.mean() < 0.04  # the mannequin's neutral body is ~2.5 cm away per joint
    assert np.abs(fitted.betas).max() < 3.0  # regularised: no extreme coefficients


def test_table_has_masses_and_geoms():
    doc = skeleton.load_table()
    assert len(doc["geoms"]) == 52 and len(doc["body_mass"]) == 52
    assert abs(sum(doc["body_mass"]) - 74.07) < 0.1


def _mirror_mismatch(a: dict, b: dict) -> float:
    """Worst coordinate gap (m) between left geom a and right geom b mirrored across y (capsule ends either
    way round)."""
    m = np.array([1.0, -1.0, 1.0])
    if a["type"] == "capsule":
        pa, pb = np.reshape(a["fromto"], (2, 3)), np.reshape(b["fromto"], (2, 3)) * m
        return float(min(np.abs(pa - pb).max(), np.abs(pa - pb[::-1]).max()))
    return float(np.abs(np.asarray(a["pos"]) - np.asarray(b["pos"]) * m).max())


def test_mirror_mismatch_of_a_hand_made_pair():
    cap = {"type": "capsule", "fromto": [0.0, 0.1, 0.0, 0.0, 0.3, 0.02]}
    assert _mirror_mismatch(cap, {"type": "capsule", "fromto": [0.0, -0.3, 0.02, 0.0, -0.1, 0.0]}) == 0.0
    assert abs(_mirror_mismatch({"type": "box", "pos": [0.05, 0.06, 0.0]},
                                {"type": "box", "pos": [0.05, -0.01, 0.0]}) - 0.05) < 1e-12


def test_collision_geoms_are_mirror_symmetric():
    """Each left body's collision primitive is its right twin's mirror image within 1 cm (the reference XML's
    are: worst 7.7 mm, the elbow). Until session 33 the left forearm capsule sat 89 mm and the left foot box
    43 mm off the mirrored right ones (the parts were shifted the wrong way onto the joints)."""
    from hoijax.body import names

    g = skeleton.load_table()["geoms"]
    worst = {n: _mirror_mismatch(g[i], g[names.BODY_INDEX["R_" + n[2:]]])
             for i, n in enumerate(names.BODY_NAMES) if n.startswith("L_")}
    assert max(worst.values()) < 0.01, sorted(worst.items(), key=lambda kv: -kv[1])[:3]


def test_fit_bone_capsule_by_hand():
    """A 30 mm bone along +y; the part a 5 mm-radius cylinder of points along x (PCA would lay it across)."""
    from hoijax.assets.geometry import fit_bone_capsule

    t = np.linspace(-0.01, 0.01, 21)
    ang = np.arange(8) * np.pi / 4
    ring = np.stack([np.zeros(8), 0.005 * np.cos(ang), 0.005 * np.sin(ang)], 1)
    v = (t[:, None, None] * np.array([1.0, 0, 0]) + ring[None]).reshape(-1, 3)
    a, b, r = fit_bone_capsule(v, np.array([0.0, 0.03, 0.0]), child=True)
    assert abs(r - 0.005) < 1e-3
    np.testing.assert_allclose(a, [0, 0.6 * r, 0], atol=1e-9)  # 0.6 r past the joint
    np.testing.assert_allclose(b, [0, 0.03 - 0.6 * r, 0], atol=1e-9)  # 0.6 r short of the child joint
    a, b, r = fit_bone_capsule(v, np.array([0.0, 0.0, -0.02]), child=False)  # a tip: along the bone, own length
    np.testing.assert_allclose(a, [0, 0, -0.6 * r], atol=1e-9)
    assert abs(np.linalg.norm(b - a) - (np.percentile(t, 99) - np.percentile(t, 1) - 2 * r)) < 1e-3


def test_mirror_average_by_hand():
    from hoijax.assets.geometry import mirror_average
    from hoijax.body import names

    prims = [{"type": "sphere", "pos": [0.0, 0.0, 0.0], "size": [0.1]} for _ in names.BODY_NAMES]
    li, ri = names.BODY_INDEX["L_Elbow"], names.BODY_INDEX["R_Elbow"]
    prims[li] = {"type": "capsule", "fromto": [0.0, 0.1, 0.0, 0.0, 0.3, 0.0], "size": [0.04]}
    prims[ri] = {"type": "capsule", "fromto": [0.0, -0.3, 0.02, 0.0, -0.1, 0.0], "size": [0.02]}  # ends reversed
    out = mirror_average(prims)
    np.testing.assert_allclose(out[li]["fromto"], [0.0, 0.1, 0.0, 0.0, 0.3, 0.01])
    np.testing.assert_allclose(out[ri]["fromto"], [0.0, -0.1, 0.0, 0.0, -0.3, 0.01])
    assert out[li]["size"] == out[ri]["size"] == [0.03]
    assert out[0] == prims[0]  # a body without a twin is kept
