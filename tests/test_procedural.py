"""Procedural HOI priors (draft): format, onset and contact geometry as measured today."""

import numpy as np
import pytest

from hoijax.assets.objects import load_object
from hoijax.body.skeleton import fitted_skeleton
from hoijax.data import hoi_prior as H
from hoijax.data.clip import kinematics
from hoijax.data.procedural import CATEGORY, procedural_prior


def _hand_distances(clip, obj, skel):
    kin = kinematics(clip, skel.offsets)
    surf = H.object_points_world(obj.surface_points, np.asarray(clip.object_pos), np.asarray(clip.object_quat))
    hc = H.stored_hand_contact(clip)
    out = []
    for si, s in enumerate("LR"):
        if s in CATEGORY[clip.name.removeprefix("procedural_")].hands:
            w = kin.body_pos[:, H.HAND_IDS[s]]
            d = np.linalg.norm(w[:, :, None] - surf[:, None], axis=-1).min(-1).min(-1)
            out.append(d[hc[:, si]])
    return np.concatenate(out)


@pytest.mark.parametrize("category,median_cm", [("clothesstand_left", 3.0), ("largetable_carry", 4.5)])
def test_procedural_prior_reaches_and_lifts(category, median_cm):
    skel = fitted_skeleton()
    obj = load_object(CATEGORY[category].object_name, procedural=True)
    clip = procedural_prior(category, skel, obj.extents)
    assert clip.num_frames == 120 and clip.has_object and clip.text
    surf = H.object_points_world(obj.surface_points, np.asarray(clip.object_pos), np.asarray(clip.object_quat))
    assert surf[..., 2].min() >= -1e-6  # never below the floor
    assert np.asarray(clip.object_pos)[-1, 2] > np.asarray(clip.object_pos)[0, 2]  # lifted
    assert H.interaction_onset(H.stored_hand_contact(clip), clip.fps) == 28 + 45
    d = _hand_distances(clip, obj, skel)
    assert np.median(d) < median_cm / 100.0


def test_unknown_category_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown interaction category 'sofa'"):
        procedural_prior("sofa", fitted_skeleton(), np.ones(3))
