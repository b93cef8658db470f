import numpy as np
import pytest

from hoijax.body import names
from hoijax.body.skeleton import fitted_skeleton
from hoijax.data import hoi_prior as H
from hoijax.data.clip import from_arrays


def test_onset_is_first_hand_contact_plus_delay():
    hc = np.zeros((200, 2), bool)
    hc[40:, 1] = True
    assert H.interaction_onset(hc, 30.0) == 40 + 45
    assert H.interaction_onset(hc, 30.0, H.PriorConfig(onset_delay_s=0.5)) == 55
    hc2 = np.zeros((60, 2), bool)
    hc2[50:, 0] = True
    assert H.interaction_onset(hc2, 30.0) == 59  # clamped to the clip
    with pytest.raises(ValueError, match="no hand contact"):
        H.interaction_onset(np.zeros((10, 2), bool), 30.0)


def test_j_int_is_collar_shoulder_elbow_wrist():
    assert [names.BODY_NAMES[i] for i in H.J_INT_IDS] == [
        "L_Thorax", "L_Shoulder", "L_Elbow", "L_Wrist", "R_Thorax", "R_Shoulder", "R_Elbow", "R_Wrist"]


def test_anchors_are_the_points_nearest_the_hand():
    off = fitted_skeleton().offsets
    T = 5
    root = np.tile([0.0, 0.0, 0.94], (T, 1))
    quat = np.tile([1.0, 0, 0, 0], (T, 1))
    clip = from_arrays("t", 30.0, root, quat, np.zeros((T, 153)), object_pos=np.zeros((T, 3)),
                       object_quat=quat, object_name="box")
    from hoijax.data.clip import kinematics

    wrist = kinematics(clip, off).body_pos[2, names.BODY_INDEX["L_Wrist"]]
    pts = np.random.default_rng(0).uniform(-1, 1, (500, 3)) + wrist
    near = wrist + np.array([0.01, 0.0, 0.0])
    pts[123] = near
    a = H.contact_anchors(clip, off, pts, n_onset=2, hands="L", cfg=H.PriorConfig(num_anchors=4))
    assert a["L"].shape == (4, 3)
    assert any(np.allclose(p, near) for p in a["L"])


def test_real_omomo_clip_has_onset_and_geometric_contact(data_root):
    from hoijax.data.clip import kinematics
    from hoijax.data.omomo import load_clips

    clip = load_clips(["sub2_largetable_000"])[0]
    summary = H.contact_summary(clip)
    assert summary["object"] == "largetable" and summary["n_onset"] is not None
    pts = np.load(data_root / "objects/largetable/sample_points.npy")
    kin = kinematics(clip, fitted_skeleton().offsets)
    surf = H.object_points_world(pts, np.asarray(clip.object_pos), np.asarray(clip.object_quat))
    geo = H.geometric_hand_contact(kin.body_pos, surf, 0.05)
    stored = H.stored_hand_contact(clip)
    both = stored.any(-1)
    assert (geo.any(-1)[both]).mean() > 0.6  # flagged contact frames are geometrically near too


#: metres the object must be lifted above its rest height by the onset: the category is a carry, not a push
LIFT_AT_ONSET = {"smallbox": 0.5, "clothesstand_left": 0.15, "clothesstand_right": 0.15, "largetable_carry": 0.4,
                 "largetable_overhead": 1.2}


@pytest.mark.parametrize("prefer_real", [True, False])
def test_every_category_prior_holds_its_object_up_at_the_onset(request, prefer_real):
    if prefer_real:
        request.getfixturevalue("data_root")  # the real priors need ../shared (skips without it)
    from hoijax.data.procedural import CATEGORY
    from hoijax.planning.plan import prepare_prior
    from hoijax.planning.runner import REAL_PRIOR, prior_clip

    offsets = fitted_skeleton().offsets
    for category, lift in LIFT_AT_ONSET.items():
        clip, obj, source = prior_clip(category, prefer_real)
        real = prefer_real and category in REAL_PRIOR
        assert source == (f"omomo:{REAL_PRIOR[category]}" if real else f"procedural:{category}")
        prior = prepare_prior(clip, offsets, obj.surface_points, 300, hands=CATEGORY[category].hands)
        z = np.asarray(prior.object_pos)[:, 2]
        assert z[int(prior.n_onset)] - z[0] > lift, (category, source, z[0], z[int(prior.n_onset)])


def test_a_missing_real_prior_clip_warns_and_falls_back(data_root, monkeypatch):
    from hoijax.planning import runner

    monkeypatch.setitem(runner.REAL_PRIOR, "smallbox", "sub99_smallbox_404")
    with pytest.warns(UserWarning, match="sub99_smallbox_404"):
        _, _, source = runner.prior_clip("smallbox")
    assert source == "procedural:smallbox"
