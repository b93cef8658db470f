"""Loaders on real files: DeepMimic, BVH (Bandai-Namco, CMU, SFU, iClone CC), with retarget checks."""

from pathlib import Path

import numpy as np
import pytest

from hoijax.body import names
from hoijax.body.skeleton import fitted_skeleton, load_table
from hoijax.data import retarget
from hoijax.data.bvh import joint_positions, read_bvh
from hoijax.data.deepmimic import load_deepmimic
from hoijax.data.mocap import bandai_text, load_bvh_clip


@pytest.fixture(scope="module")
def body():
    return fitted_skeleton().offsets, load_table()["geoms"]


def test_bvh_reader_composes_offsets_and_channels(tmp_path):
    # two joints: root translated by channels, child offset 10 along x, rotated 90 deg about Z
    text = """HIERARCHY
ROOT A
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT B
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
1 2 3 0 0 0 0 0 0
1 2 3 90 0 0 0 0 0
"""
    f = tmp_path / "t.bvh"
    f.write_text(text)
    b = read_bvh(f)
    assert b.names == ("A", "B") and b.fps == 2.0 and 1 in b.end_sites
    P, R = joint_positions(b)
    np.testing.assert_allclose(P[0, 1], [11, 2, 3], atol=1e-9)
    np.testing.assert_allclose(P[1, 1], [1, 12, 3], atol=1e-9)  # root turned 90 deg about z


def test_bvh_rotation_axes_follow_the_right_hand_rule():
    from hoijax.data.bvh import _axis_rot

    ex, ey, ez = np.eye(3)
    np.testing.assert_allclose(_axis_rot("X", np.array(90.0)) @ ey, ez, atol=1e-12)
    np.testing.assert_allclose(_axis_rot("Y", np.array(90.0)) @ ez, ex, atol=1e-12)
    np.testing.assert_allclose(_axis_rot("Z", np.array(90.0)) @ ex, ey, atol=1e-12)


def test_deepmimic_run_retargets_onto_our_body(body, data_root):
    off, geoms = body
    c = load_deepmimic("run", off, geoms, cycles=3)
    assert c.fps == 30.0 and c.dof.shape == (c.num_frames, 153)
    rep = retarget.quality_report(c, off, geoms)
    assert rep["root_flips"] == 0 and rep["dof_outside_range_frac"] == 0.0 and rep["hinge_jumps"] == 0
    assert rep["stance_sole_within_2cm_pct"] >= 80.0
    travelled = float(c.root_pos[-1, 0] - c.root_pos[0, 0])
    assert 6.5 < travelled < 9.5  # 3 cycles of about 2.85 m scaled to our legs, running along +x
    fingers = np.asarray(c.dof)[:, list(names.FINGER_DOF)]
    np.testing.assert_allclose(fingers, np.broadcast_to(retarget.relaxed_hand_dof(), fingers.shape), atol=1e-6)


def test_close_loop_ramps_the_wrap_gap_out_over_the_last_frames():
    from hoijax.body import rotations as rot
    from hoijax.data.clip import from_arrays
    from hoijax.data.deepmimic import close_loop

    T, n = 10, 4
    dof = np.zeros((T, 153), np.float32)
    dof[:, 5] = np.linspace(0.0, 0.9, T)  # ends 0.9 rad from its start
    dof[:, 7] = 3.0
    dof[-1, 7] = -3.1  # a gap across the +-pi wrap: 0.18 rad, not 6.1
    yaw = lambda a: np.array([np.cos(a / 2), 0, 0, np.sin(a / 2)])
    tilt = np.asarray(rot.quat_from_axis_angle(np.array([1.0, 0, 0]), np.array(0.2)))
    quat = np.tile(yaw(0.0), (T, 1))
    quat[-1] = np.asarray(rot.quat_mul(yaw(0.3), tilt))  # heading +0.3 (kept) and a 0.2 rad roll (closed)
    pos = np.stack([np.linspace(0, 1, T), np.zeros(T), np.full(T, 0.9)], 1)
    pos[-1, 2] = 0.8
    c = close_loop(from_arrays("toy", 30.0, pos, quat, dof), frames=n)
    d = np.asarray(c.dof)
    np.testing.assert_allclose(d[:T - n], dof[:T - n], atol=1e-7)  # frames before the ramp are untouched
    np.testing.assert_allclose(d[T - n:, 5], dof[T - n:, 5] - 0.9 * np.arange(1, n + 1) / n, atol=1e-6)
    assert rot.wrap_angle(d[-1, 7] - d[0, 7]) == pytest.approx(0.0, abs=1e-5)
    assert abs(d[-2, 7] - d[-3, 7]) < 0.1  # ramped by the wrapped gap
    np.testing.assert_allclose(c.root_pos[-1], [1.0, 0.0, 0.9], atol=1e-6)  # height closed, travel kept
    np.testing.assert_allclose(abs(np.dot(c.root_quat[-1], yaw(0.3))), 1.0, atol=1e-6)  # heading kept, tilt gone
    with pytest.raises(ValueError, match="frames must be in"):
        close_loop(c, frames=T)


def test_deepmimic_run_chains_without_a_jump_at_its_seams(body, data_root):
    off, geoms = body
    steps = lambda c: np.abs(np.diff(np.unwrap(np.asarray(c.dof), axis=0), axis=0)).max(1)
    raw, closed = (steps(load_deepmimic("run", off, geoms, cycles=3, loop_blend=b)) for b in (0, 6))
    # a cycle is 24 frames: seams after frames 24 and 48; the raw loop misses its start by 0.38 rad
    assert raw[24] > 0.7 and raw[48] > 0.7
    assert closed[24] < 0.45 and closed[48] < 0.45 and closed.max() < 0.6  # the rest is the source's own


@pytest.mark.parametrize("name", ["crawl", "roll"])
def test_deepmimic_knees_past_90_degrees_keep_one_hinge_branch(name, body, data_root):
    # both bend knees and hips past 90 deg; before hinge continuity they had 4 and 9 frames of such jumps
    off, geoms = body
    assert retarget.quality_report(load_deepmimic(name, off, geoms), off, geoms)["hinge_jumps"] == 0


@pytest.mark.parametrize("rel", ["bandai/dataset-1_run_normal_001.bvh", "bandai2/dataset-2_run_active_001.bvh",
                                 "cmu/cmu_131_03_hop.bvh", "cmu/sfu_0005_2FeetJump001.bvh",
                                 "cmu/cmu_01_01_forward_jumps.bvh"])
def test_bvh_clips_retarget_by_ik(rel, body, data_root):
    off, geoms = body
    path = data_root / rel
    c, rep = load_bvh_clip(path, off, geoms, text=bandai_text(path), max_seconds=4)
    assert rep["ik_joint_err_mean_cm"] < 6.0  # fixed bone lengths: proportions differ per source
    q = retarget.quality_report(c, off, geoms)
    assert q["dof_outside_range_frac"] == 0.0 and q["hinge_jumps"] == 0
    assert q["stance_sole_within_2cm_pct"] >= 60.0
    assert abs(q["stance_sole_median_cm"]) <= 2.0


def test_bandai_text_from_labels():
    assert bandai_text(Path("dataset-1_run_happy_001.bvh")) == "a person runs happily"
    assert bandai_text(Path("dataset-2_run_elderly_003.bvh")) == "a person runs like an elderly person"
