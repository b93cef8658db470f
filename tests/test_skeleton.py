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
