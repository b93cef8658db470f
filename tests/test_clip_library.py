import jax
import jax.numpy as jp
import numpy as np
import pytest

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.skeleton import fitted_skeleton
from hoijax.data import clip as C
from hoijax.data.library import build_library, reference_at, sample_start


def _toy(T=31, fps=30.0, with_object=True):
    t = np.arange(T) / fps
    yaw = 0.5 * t
    root_quat = np.stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)], -1)
    root_pos = np.stack([t, 0.2 * t, 0.9 + 0 * t], -1)
    dof = np.zeros((T, 153))
    dof[:, names.DOF_NAMES.index("L_Knee_y")] = t
    bc = np.zeros((T, 52), bool)
    bc[10:, names.BODY_INDEX["L_Wrist"]] = True
    kw = {}
    if with_object:
        kw = dict(object_pos=root_pos + [0.5, 0, 0], object_quat=root_quat, object_name="smallbox")
    return C.from_arrays("toy", fps, root_pos, root_quat, dof, body_contact=bc, object_contact=bc.any(1), **kw)


def test_from_arrays_rejects_bad_shapes():
    with pytest.raises(ValueError, match="clip x: dof has shape"):
        C.from_arrays("x", 30, np.zeros((5, 3)), np.zeros((5, 4)), np.zeros((5, 152)))
    ok = (np.zeros((5, 3)), np.zeros((5, 4)), np.zeros((5, 153)))
    with pytest.raises(ValueError, match="object_pos and object_quat come together"):
        C.from_arrays("x", 30, *ok, object_pos=np.zeros((5, 3)))
    with pytest.raises(ValueError, match=r"body_contact has shape \(5, 51\)"):
        C.from_arrays("x", 30, *ok, body_contact=np.zeros((5, 51), bool))
    with pytest.raises(ValueError, match="object_quat has shape"):
        C.from_arrays("x", 30, *ok, object_pos=np.zeros((5, 3)), object_quat=np.zeros((4, 4)))


def test_build_library_rejects_bad_weights():
    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.library import build_library

    with pytest.raises(ValueError, match=r"clip weights \[0.0\]"):
        build_library([_toy()], fitted_skeleton().offsets, weights=[0.0])


def test_resample_interpolates_positions_and_rotations():
    c = _toy()
    r = C.resample(c, 60.0)
    assert r.num_frames == 61 and abs(r.duration - c.duration) < 1e-6
    mid = (np.asarray(c.root_pos)[0] + np.asarray(c.root_pos)[1]) / 2
    np.testing.assert_allclose(np.asarray(r.root_pos)[1], mid, atol=1e-6)
    yaw_mid = 0.5 * (0.5 / 30.0)  # yaw rate 0.5 rad/s, half a 30 fps frame
    np.testing.assert_allclose(np.asarray(r.root_quat)[1], [np.cos(yaw_mid / 2), 0, 0, np.sin(yaw_mid / 2)],
                               atol=1e-6)
    k = names.DOF_NAMES.index("L_Knee_y")
    np.testing.assert_allclose(np.asarray(r.dof)[:, k], np.arange(61) / 60.0, atol=1e-6)


def test_resample_interpolates_joints_as_rotations_across_a_hinge_branch_jump():
    # a knee bending about y from 80 to 100 deg passes the XYZ hinges' gimbal lock: the second frame's
    # hinges are (pi, 80 deg, pi); a lerp of angles would give (pi/2, 80, pi/2) in between, far from Ry(90)
    from hoijax.body import rotations as rot
    k = names.DOF_NAMES.index("L_Knee_x")
    R1 = rot.quat_to_mat(rot.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), np.deg2rad(100.0)))
    dof = np.zeros((2, 153))
    dof[0, k:k + 3] = [0.0, np.deg2rad(80.0), 0.0]
    dof[1, k:k + 3] = rot.mat_to_xyz_hinges(R1)
    assert abs(dof[1, k]) > 3.0  # the branch jump this test is about
    c = C.from_arrays("knee", 15.0, np.zeros((2, 3)) + [0, 0, 0.9], np.tile([1.0, 0, 0, 0], (2, 1)), dof)
    r = C.resample(c, 30.0)
    assert r.num_frames == 3
    mid = rot.quat_to_mat(rot.xyz_hinges_to_quat(np.asarray(r.dof, np.float64)[1, k:k + 3]))
    want = rot.quat_to_mat(rot.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), np.deg2rad(90.0)))
    np.testing.assert_allclose(mid, want, atol=1e-5)
    # and the hinges stay on the first frame's branch: a continuous knee, (0, 80 -> 90 -> 100 deg, 0)
    np.testing.assert_allclose(np.asarray(r.dof)[:, k:k + 3], np.deg2rad([[0, 80, 0], [0, 90, 0], [0, 100, 0]]),
                               atol=1e-5)


def test_crop_and_bounds():
    c = _toy()
    assert C.crop(c, 5, 15).num_frames == 10
    with pytest.raises(ValueError, match="outside its 31 frames"):
        C.crop(c, 5, 40)


def test_mirror_is_an_involution_and_reflects_body_positions():
    c = _toy()
    m = C.mirror(c)
    mm = C.mirror(m)
    np.testing.assert_allclose(np.asarray(mm.dof), np.asarray(c.dof))
    np.testing.assert_allclose(np.asarray(mm.root_quat), np.asarray(c.root_quat))
    assert np.asarray(m.body_contact)[15, names.BODY_INDEX["R_Wrist"]]
    # with a symmetric skeleton, mirrored FK = reflected FK with left/right swapped
    off = np.asarray(fitted_skeleton().offsets).copy()
    for i, n in enumerate(names.BODY_NAMES):
        if n.startswith("L_"):
            j = names.BODY_INDEX["R_" + n[2:]]
            avg = 0.5 * (off[i] + off[j] * [1, -1, 1])
            off[i], off[j] = avg, avg * [1, -1, 1]
        elif not n.startswith("R_"):
            off[i, 1] = 0.0
    k, km = C.kinematics(c, off), C.kinematics(m, off)
    swap = C._MIRROR_BODY
    np.testing.assert_allclose(km.body_pos, (k.body_pos * [1, -1, 1])[:, swap], atol=1e-5)


def test_yaw_translate_moves_body_and_object_rigidly():
    c = _toy()
    y = C.yaw_translate(c, np.pi / 2, (1.0, 2.0))
    np.testing.assert_allclose(np.asarray(y.root_pos)[-1, :2], [-0.2 + 1.0, 1.0 + 2.0], atol=1e-5)
    d0 = np.asarray(c.object_pos) - np.asarray(c.root_pos)
    d1 = np.asarray(y.object_pos) - np.asarray(y.root_pos)
    # the object keeps its place and orientation relative to the body: turned 90 deg about z with it
    np.testing.assert_allclose(d1, np.stack([-d0[:, 1], d0[:, 0], d0[:, 2]], 1), atol=1e-5)
    rel = lambda c: np.asarray(rot.quat_mul(rot.quat_conj(jp.asarray(c.root_quat)), jp.asarray(c.object_quat)))
    r0, r1 = rel(c), rel(y)
    np.testing.assert_allclose(np.abs(np.sum(r0 * r1, -1)), 1.0, atol=1e-5)  # the same rotation (q or -q)


def test_library_reference_at_interpolates_and_pads():
    off = fitted_skeleton().offsets
    a, b = _toy(31), C.crop(_toy(31, with_object=False), 0, 11)
    lib = build_library([a, b], off)
    assert lib.root_pos.shape == (2, 31, 3) and lib.length.tolist() == [31, 11]
    ref = jax.jit(reference_at)(lib, 0, 0.5 / 30.0)  # halfway between frames 0 and 1
    np.testing.assert_allclose(np.asarray(ref["root_pos"]), [0.5 / 30, 0.1 / 30, 0.9], atol=1e-6)
    k = names.DOF_NAMES.index("L_Knee_y")
    np.testing.assert_allclose(float(ref["dof_vel"][k]), 1.0, atol=1e-4)  # knee angle = t
    np.testing.assert_allclose(np.asarray(ref["body_vel"][0]), [1.0, 0.2, 0.0], atol=1e-4)
    late = reference_at(lib, 1, 5.0)  # clamped to the short clip's last frame
    np.testing.assert_allclose(np.asarray(late["root_pos"]), np.asarray(b.root_pos)[-1], atol=1e-6)
    assert not bool(late["has_object"]) and bool(reference_at(lib, 0, 1.0)["object_contact"])
    batched = jax.vmap(reference_at, in_axes=(None, 0, 0))(lib, jp.array([0, 1]), jp.array([0.1, 0.2]))
    assert batched["body_pos"].shape == (2, 52, 3)


def test_sample_start_respects_weights_and_duration():
    off = fitted_skeleton().offsets
    lib = build_library([_toy(31), _toy(61)], off, weights=[0.0, 1.0])
    ids, ts = jax.vmap(lambda k: sample_start(lib, k, 0.5))(jax.random.split(jax.random.PRNGKey(0), 64))
    assert (np.asarray(ids) == 1).all()
    assert (np.asarray(ts) >= 0).all() and (np.asarray(ts) <= 2.0 - 0.5 + 1e-6).all()
    assert (np.asarray(ts) > 0).all()  # uniform times never land on frame 0 exactly


def test_sample_start_draws_the_first_frame_at_its_share():
    lib = build_library([_toy(31), _toy(61)], fitted_skeleton().offsets)
    keys = jax.random.split(jax.random.PRNGKey(1), 2000)
    _, ts = jax.vmap(lambda k: sample_start(lib, k, 0.5, 0.25))(keys)
    at_zero = np.asarray(ts) == 0.0
    assert 0.21 < at_zero.mean() < 0.29  # 0.25 +- 4.5 sigma of 2000 draws
    assert np.asarray(ts)[~at_zero].std() > 0.2  # the rest stay spread over the clip
    _, all_first = jax.vmap(lambda k: sample_start(lib, k, 0.5, 1.0))(keys[:16])
    assert (np.asarray(all_first) == 0.0).all()


def test_expert_clips_leave_out_a_clip_that_starts_on_scenery(tmp_path):
    # two 40-frame clips of a body walking at 1 m/s: one on the floor, one whose pelvis starts 0.7 m higher (a box)
    # and comes down over 10 frames, as CMU 01_14 "climbs up and jumps down" does
    from hoijax.planning.corpus import clip_entries, write_corpus
    from hoijax.train.expert import clips_from_corpus, starts_raised

    T, off = 40, fitted_skeleton().offsets
    t = np.arange(T) / 30.0
    flat = np.stack([t, np.zeros(T), np.full(T, 0.95)], -1)
    raised = flat.copy()
    raised[:10, 2] += np.linspace(0.7, 0.0, 10)
    quat, dof = np.tile([1.0, 0, 0, 0], (T, 1)), np.zeros((T, 153))
    entries = [e for name, p in (("cmu_walk_flat", flat), ("cmu_walk_raised", raised))
               for e in clip_entries(C.from_arrays(name, 30.0, p, quat, dof, text="a person walks"), "cmu", off)]
    path = write_corpus(entries, tmp_path / "corpus.npz", log=lambda *_: None)
    got = [c.name for c in clips_from_corpus(path, split=None)]
    assert got == ["cmu_walk_flat", "cmu_walk_flat_mirror"]
    assert starts_raised(raised[:, 2]) and not starts_raised(flat[:, 2])
    assert not starts_raised(np.r_[0.95 + 0.29, np.full(9, 0.95)])  # within the 0.3 m tolerance


def test_clips_named_selects_by_name_parts():
    from types import SimpleNamespace

    from hoijax.train.expert import clips_named

    names = ("deepmimic_kick", "deepmimic_kick_mirror", "deepmimic_run", "cmu_hop")
    clips = [SimpleNamespace(name=n) for n in names]
    assert [c.name for c in clips_named(clips, "kick,hop")] == [names[0], names[1], names[3]]
    assert [c.name for c in clips_named(clips, ["run"])] == ["deepmimic_run"]
    assert clips_named(clips, "") == clips and clips_named(clips, "walk") == []
