"""Procedural HOI priors: format, onset, and the issue's contact goal on every category.

Goal, over the stored hand-contact frames: the contacting hand's nearest hand body is within 2 cm of the
object's mesh surface at the median, 3 cm at p95 and 5 cm at most; no hand body deeper than 2 cm inside;
the object never below the floor; its pose in each holding wrist's frame constant within 5 mm / 3 deg
from the lift's start; joint angles inside their ranges.
"""

import functools

import jax.numpy as jp
import numpy as np
import pytest
import trimesh

from hoijax.assets.objects import load_object
from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.skeleton import fitted_skeleton
from hoijax.data import hoi_prior as H
from hoijax.data.clip import kinematics
from hoijax.data.procedural import (
    CATEGORIES,
    CATEGORY,
    REACH,
    SQUAT_BACK,
    SQUAT_HEIGHT,
    SQUAT_LEAN,
    STAND_HEIGHT,
    body_clearance,
    crouch_plan,
    object_geometry,
    procedural_prior,
)


@functools.cache
def _built(category, procedural=True):
    skel = fitted_skeleton()
    obj = load_object(CATEGORY[category].object_name, procedural=procedural)
    return skel, obj, procedural_prior(category, skel, obj.extents, obj=None if procedural else obj)


def _contact_geometry(clip, obj, skel):
    """Per contact frame and hand: nearest hand-body distance to the mesh (m); min signed distance (m)."""
    kin = kinematics(clip, skel.offsets)
    R = np.asarray(rot.quat_to_mat(jp.asarray(clip.object_quat)), np.float64)
    pos = np.asarray(clip.object_pos, np.float64)
    geom = object_geometry(clip.object_name, obj.extents, obj)
    hc = H.stored_hand_contact(clip)
    dist, sd = [], []
    for si, s in enumerate("LR"):
        fr = np.nonzero(hc[:, si])[0]
        if len(fr):
            local = np.einsum("tji,tnj->tni", R[fr], kin.body_pos[fr][:, H.HAND_IDS[s]] - pos[fr, None])
            _, d, _ = trimesh.proximity.closest_point(obj.render_mesh, local.reshape(-1, 3))
            dist.append(d.reshape(len(fr), -1).min(-1))
            sd.append(geom.sdf((local.reshape(-1, 3) - geom.c0) @ geom.R0.T).min())
    return np.concatenate(dist), min(sd), kin, R, pos


def _check_goal(category, procedural):
    skel, obj, clip = _built(category, procedural)
    d, min_sd, kin, R, pos = _contact_geometry(clip, obj, skel)
    assert np.median(d) <= 0.02 and np.percentile(d, 95) <= 0.03 and d.max() <= 0.05, (category, d.max())
    assert min_sd > -0.02, (category, min_sd)
    verts = H.object_points_world(np.asarray(obj.render_mesh.vertices), pos, np.asarray(clip.object_quat))
    assert verts[..., 2].min() >= -1e-4  # never below the floor
    held = np.arange(clip.num_frames) >= 30  # from the lift's start to the end
    for s in CATEGORY[category].hands:
        wid = names.BODY_INDEX[f"{s}_Wrist"]
        Rw = np.asarray(rot.quat_to_mat(jp.asarray(kin.body_quat[held, wid])), np.float64)
        rel_R = np.einsum("tji,tjk->tik", Rw, R[held])
        rel_t = np.einsum("tji,tj->ti", Rw, pos[held] - kin.body_pos[held, wid])
        assert np.linalg.norm(rel_t - rel_t[0], axis=-1).max() < 5e-3, category
        cos = np.clip((np.einsum("tij,ij->t", rel_R, rel_R[0]) - 1) / 2, -1, 1)
        assert np.rad2deg(np.arccos(cos)).max() < 3.0, category
    rng = np.deg2rad(np.array([names.joint_range_deg(b)[a] for b in names.JOINT_BODIES for a in range(3)]))
    dof = np.asarray(clip.dof)
    assert ((dof >= rng[:, 0] - 1e-4) & (dof <= rng[:, 1] + 1e-4)).all()
    return clip


@pytest.mark.parametrize("category", CATEGORIES)
def test_procedural_prior_meets_the_contact_goal(category):
    clip = _check_goal(category, procedural=True)
    assert clip.num_frames == 120 and clip.has_object and clip.text
    assert np.asarray(clip.object_pos)[-1, 2] > np.asarray(clip.object_pos)[0, 2] + 0.1  # lifted
    assert H.interaction_onset(H.stored_hand_contact(clip), clip.fps) == 28 + 45  # first contact + 1.5 s
    hc = H.stored_hand_contact(clip)
    assert [bool(hc[:, i].any()) for i in range(2)] == [s in CATEGORY[category].hands for s in "LR"]


def test_procedural_prior_crouches_for_the_box_and_stands_to_hold_it():
    _, _, clip = _built("smallbox", True)
    z = np.asarray(clip.root_pos)[:, 2]
    assert abs(z[0] - STAND_HEIGHT) < 0.02  # starts standing
    assert z[20:30].max() < 0.5  # squats to reach the box's sides (grasp 16 cm above the floor)
    assert z[-1] > 0.85  # and stands up to hold it


@pytest.mark.parametrize("category", CATEGORIES)
def test_procedural_prior_keeps_the_body_out_of_the_object(category):
    """No non-hand body's collision geom more than 2 cm inside the object on any frame (the hands' own bound);
    the table carry's first grip, 12 cm further back, put the hips 67 mm inside it, the box's mid-face grip a
    forearm 51 mm, the upright overhead lift the chest and head 133-150 mm (prior version 5)."""
    skel, obj, clip = _built(category, True)
    clearance = body_clearance(clip, skel, object_geometry(clip.object_name, obj.extents))
    assert clearance.shape == (clip.num_frames, len(names.BODY_NAMES) - 32)
    assert clearance.min() > -0.02, (category, clearance.min())


def test_overhead_prior_turns_the_table_upside_down_over_the_head():
    """As in OMOMO's overhead clips (sub2_largetable_016: up axis -0.97, 0.03 m from the pelvis, 2.0 m high):
    the table ends upside down, centred over the standing body, its top above the head."""
    skel, obj, clip = _built("largetable_overhead", True)
    R = np.asarray(rot.quat_to_mat(jp.asarray(clip.object_quat)), np.float64)
    up = np.einsum("ij,j->i", R[-1] @ R[0].T, [0.0, 0, 1])  # the table's frame-0 up axis at the end
    assert up[2] < -0.99
    pos, root = np.asarray(clip.object_pos)[-1], np.asarray(clip.root_pos)[-1]
    assert np.linalg.norm(pos[:2] - root[:2]) < 0.1 and abs(root[2] - STAND_HEIGHT) < 0.02
    head = kinematics(clip, skel.offsets).body_pos[-1, names.BODY_INDEX["Head"]]
    verts = H.object_points_world(np.asarray(obj.render_mesh.vertices), np.asarray(clip.object_pos)[-1:],
                                  np.asarray(clip.object_quat)[-1:])[0]
    assert verts[:, 2].min() > head[2] + 0.1  # the top's underside clears the head's centre by 10 cm


def _real(name):
    return load_object(name).source != "procedural"


@pytest.mark.parametrize("category", ["largetable_carry", "smallbox", "clothesstand_left"])
def test_procedural_prior_on_the_real_mesh(category):
    if not _real(CATEGORY[category].object_name):
        pytest.skip("real OMOMO mesh absent")
    _check_goal(category, procedural=False)


def _shoulders(skel, s, depth):
    """The crouch model's shoulder, recomputed: pelvis down and back, trunk pitched forward about it."""
    rest = skel.rest_positions
    o = rest[names.BODY_INDEX[f"{s}_Shoulder"]] - rest[0]
    a = SQUAT_LEAN * depth
    pelvis = np.array([-SQUAT_BACK * depth, 0.0, STAND_HEIGHT - (STAND_HEIGHT - SQUAT_HEIGHT) * depth])
    Ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    return pelvis + Ry @ o


def test_crouch_plan_is_the_shallowest_crouch_within_reach():
    skel = fitted_skeleton()
    rest = skel.rest_positions
    arm = sum(np.linalg.norm(rest[names.BODY_INDEX[f"L_{b}"]] - rest[names.BODY_INDEX[f"L_{a}"]])
              for a, b in (("Shoulder", "Elbow"), ("Elbow", "Wrist")))
    sh = _shoulders(skel, "L", 0.0)
    T = 40
    z = np.linspace(sh[2] - 0.3, 0.3, T)  # the hand goes down in front of the body
    wrist = np.stack([np.full(T, sh[0] + 0.3), np.full(T, sh[1]), z], -1)
    plan = crouch_plan(skel, {"L": wrist}, np.ones(T), lead=0, width=0)
    assert plan.depth[0] == 0.0  # 0.3 m down and forward: within reach standing (REACH * arm > 0.42 m)
    assert np.all(np.diff(plan.depth) >= 0) and 0.2 < plan.depth[-1] <= 1.0
    for t in range(T):
        d = plan.depth[t]
        assert np.linalg.norm(_shoulders(skel, "L", d) - wrist[t]) <= REACH * arm + 1e-9
        if d > 0:  # one grid step (1/50) shallower is out of reach
            assert np.linalg.norm(_shoulders(skel, "L", d - 0.02) - wrist[t]) > REACH * arm
    np.testing.assert_allclose(plan.pelvis_pos[:, 2], STAND_HEIGHT - (STAND_HEIGHT - SQUAT_HEIGHT) * plan.depth)
    idle = crouch_plan(skel, {"L": wrist}, np.zeros(T))
    assert np.all(idle.depth == 0.0)  # hanging hands (not active): no crouch


def test_unknown_category_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown interaction category 'sofa'"):
        procedural_prior("sofa", fitted_skeleton(), np.ones(3))
