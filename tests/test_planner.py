"""The planner end to end on a tiny model: corpus -> training (resumable) -> export -> plan (eq. 1-3)."""

import dataclasses
import json
import shutil

import jax
import jax.numpy as jp
import numpy as np
import pytest

from hoijax.assets.objects import load_object
from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.fk import forward_kinematics
from hoijax.body.skeleton import fitted_skeleton
from hoijax.data.procedural import procedural_prior
from hoijax.planning import corpus as C
from hoijax.planning import representation as rep
from hoijax.planning import train as TR
from hoijax.planning.denoiser import DenoiserConfig
from hoijax.planning.plan import SamplingConfig, make_planner, prepare_prior

TINY = TR.PlannerConfig(denoiser=DenoiserConfig(nfeats=rep.NFEATS, latent_dim=32, num_layers=1, num_heads=2,
                                                ff_size=64, text_dim=8),
                        window=64, batch_size=4, warmup_steps=2, constraint_prob=0.5)  # both window kinds


def fake_embed(texts):
    """Deterministic 8-dim 'sentence embeddings' (the real MiniLM is tested in test_text.py)."""
    return np.stack([np.random.default_rng(abs(hash(t)) % 2**32).normal(size=8) for t in texts]).astype(np.float32)


@pytest.fixture(scope="module")
def prior_clip():
    skel = fitted_skeleton()
    obj = load_object("smallbox", procedural=True)
    return procedural_prior("smallbox", skel, obj.extents), obj, skel


@pytest.fixture(scope="module")
def corpus_path(tmp_path_factory, prior_clip):
    clip, _, skel = prior_clip
    path = tmp_path_factory.mktemp("corpus") / "corpus.npz"
    return C.write_corpus(C.clip_entries(clip, "procedural", skel.offsets), path, log=lambda *_: None)


def test_corpus_cache_keys_carry_the_body():
    """A clip retargeted onto another body (skeleton or collision primitives) is another cache entry."""
    from hoijax.body.skeleton import load_table

    table = load_table()
    moved = json.loads(json.dumps(table))
    moved["geoms"][names.BODY_INDEX["L_Ankle"]]["pos"][0] += 0.01  # the left foot box 1 cm forward
    assert C.body_key(table) == C.BODY_KEY != C.body_key(moved)
    assert f"_body{C.BODY_KEY}" in C.CORPUS.name


def test_corpus_entries_and_mirror_text(corpus_path):
    with np.load(corpus_path) as z:
        assert z["feats"].shape[1] == rep.NFEATS and list(z["clip_len"]) == [120, 120]
        assert list(z["names"]) == ["procedural_smallbox", "procedural_smallbox_mirror"]
    assert C.swap_sides("lifts with the left hand, then right") == "lifts with the right hand, then left"
    assert C.cmu_text({"description": "SFU 0005: jump rope", "category": "jump"}) == "a person jumps rope"


def test_window_sampler_speed_and_mask(corpus_path):
    corpus, norm, _ = TR.load_corpus(corpus_path, fake_embed)
    n = {k: jp.asarray(v) for k, v in norm.items()}
    f, mask, text = TR.sample_windows(corpus, n, jax.random.PRNGKey(0), 8, 200, (2.0, 2.0))
    assert f.shape == (8, 200, rep.NFEATS) and text.shape == (8, 8)
    # 120 frames read at speed 2 fill 60 window frames; the rest is padding
    np.testing.assert_array_equal(np.asarray(mask).sum(1), 60)
    raw = np.asarray(f) * norm["std"] + norm["mean"]
    with np.load(corpus_path) as z:
        src = z["feats"][:120] if np.allclose(text[0], fake_embed([str(z["texts"][z["text_id"][0]])])[0]) \
            else z["feats"][120:]
    np.testing.assert_allclose(raw[0, :60, rep.ROOT_VEL], 2.0 * src[0:120:2, rep.ROOT_VEL], atol=1e-4)
    np.testing.assert_allclose(raw[0, :60, rep.JOINT_ROT], src[0:120:2, rep.JOINT_ROT], atol=1e-4)


def test_a_resumed_run_normalises_its_data_with_its_own_normaliser(corpus_path, tmp_path, monkeypatch):
    """Resuming (or fine-tuning) on a rebuilt corpus: the data are normalised with the checkpoint's normaliser,
    which its weights learnt, not with the new corpus's statistics."""
    own = {"mean": np.full(rep.NFEATS, 0.5, np.float32), "std": np.full(rep.NFEATS, 2.0, np.float32)}
    corpus, norm, _ = TR.load_corpus(corpus_path, fake_embed, own)
    with np.load(corpus_path) as z:
        raw = z["feats"].astype(np.float32)
    np.testing.assert_allclose(np.asarray(corpus.feats), (raw - 0.5) / 2.0, atol=1e-6)
    assert np.array_equal(norm["std"], own["std"])
    run = tmp_path / "run"
    TR.train(run, corpus_path, fake_embed, TINY, steps=1, log_every=1, ckpt_every=1, log=lambda *_: None)
    saved = TR.restore_state(run, TR.init_state(TINY, jax.random.PRNGKey(0)))[1]
    seen = []
    real = TR.load_corpus
    monkeypatch.setattr(TR, "load_corpus", lambda p, e, n=None: seen.append(n) or real(p, e, n))
    TR.train(run, corpus_path, fake_embed, TINY, steps=2, log_every=1, ckpt_every=1, log=lambda *_: None)
    np.testing.assert_array_equal(seen[0]["mean"], saved["mean"])


def test_constrained_window_is_eq1_with_a_crossfade():
    from hoijax.planning.inpaint import J_INT_FEATURES
    T, n, blend = 20, 5, 4
    x = jp.full((T, rep.NFEATS), 2.0)
    prefix = jp.arange(T, dtype=jp.float32)[:, None] * jp.ones((1, rep.NFEATS))
    out = np.asarray(TR.constrained_window(x, prefix, n, blend))
    other = np.setdiff1d(np.arange(rep.NFEATS), np.r_[J_INT_FEATURES, np.arange(rep.NFEATS)[rep.FOOT_CONTACT]])
    np.testing.assert_array_equal(out[:n], np.asarray(prefix)[:n])  # before the onset: the prefix, every column
    np.testing.assert_array_equal(out[n:, J_INT_FEATURES], 5.0)  # J_int held at prefix[n_onset]
    np.testing.assert_allclose(out[n, other], 0.8 * n + 0.2 * 2.0)  # alpha = 1/5 at the onset
    np.testing.assert_allclose(out[n + 2, other], 0.4 * (n + 2) + 0.6 * 2.0)
    np.testing.assert_array_equal(out[n + blend:, other], 2.0)  # the window's own motion after the blend
    feet = out[:, rep.FOOT_CONTACT][:, 0]
    np.testing.assert_array_equal(feet[n:n + 4], [5.0, 6.0, 2.0, 2.0])  # contacts switch at alpha 0.5


def test_constrained_training_windows(corpus_path):
    from hoijax.planning.inpaint import J_INT_FEATURES
    corpus, norm, _ = TR.load_corpus(corpus_path, fake_embed)
    n = {k: jp.asarray(v) for k, v in norm.items()}
    x0, mask, _ = TR.sample_windows(corpus, n, jax.random.PRNGKey(0), 8, 100, (1.0, 1.0))
    key = jax.random.PRNGKey(1)
    off = TR.constrain_windows(corpus, n, key, x0, mask, dataclasses.replace(TINY, constraint_prob=0.0))
    np.testing.assert_array_equal(np.asarray(off), np.asarray(x0))
    on = np.asarray(TR.constrain_windows(corpus, n, key, x0, mask, TINY))
    cfg1 = dataclasses.replace(TINY, constraint_prob=1.0, constraint_onset=(0.2, 0.2))
    all_on = np.asarray(TR.constrain_windows(corpus, n, key, x0, mask, cfg1))
    assert 0 < np.mean(np.any(on != np.asarray(x0), axis=(1, 2))) < 1  # about half the windows (p = 0.5)
    # every window: J_int constant from the onset (frame 20) on, inside the mask; the padding stays zero
    m = np.asarray(mask)
    for b in range(8):
        valid = np.flatnonzero(m[b])
        held = all_on[b][valid[valid >= 20]][:, J_INT_FEATURES]
        np.testing.assert_allclose(held, np.broadcast_to(held[:1], held.shape), atol=1e-6)
        np.testing.assert_array_equal(all_on[b][~m[b]], 0.0)
    # a config written before constrained training existed reads back as unconstrained
    d = TR.config_dict(TINY)
    del d["constraint_prob"], d["constraint_onset"], d["constraint_blend"]
    assert TR.config_from_dict(d).constraint_prob == 0.0


def test_a_stop_file_ends_training_at_the_next_step_with_a_checkpoint(tmp_path, corpus_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "STOP").touch()
    s, _ = TR.train(run, corpus_path, fake_embed, TINY, steps=4, log_every=2, ckpt_every=2, log=lambda *_: None)
    assert int(s.step) == 1 and not (run / "STOP").exists()
    restored, _ = TR.restore_state(run, TR.init_state(TINY, jax.random.PRNGKey(1)))
    assert int(restored.step) == 1


def test_run_wall_time_adds_resumed_segments():
    rows = [{"wall_s": 10.0}, {"wall_s": 20.0}, {"wall_s": 5.0}, {"wall_s": 7.5}, {"wall_s": 3.0}]
    assert TR.run_wall_s(rows) == 20.0 + 7.5 + 3.0 and TR.run_wall_s([]) == 0.0


def test_ema_decay_warms_up():
    # (1 + t) / (10 + t): 0.1 at step 0, 0.5 at step 8, capped by the configured decay from step 8991 on
    got = [float(TR.ema_decay(0.999, t)) for t in (0, 8, 90, 8991, 20000)]
    np.testing.assert_allclose(got, [0.1, 0.5, 0.91, 0.999, 0.999], rtol=1e-6)
    # after 800 steps the initial weights keep prod(decay) of the average: ~1e-21 with warm-up, 0.45 without
    kept = np.prod([float(TR.ema_decay(0.999, t)) for t in range(800)])
    assert kept < 1e-10 and 0.999 ** 800 > 0.4


def test_training_resumes_exactly_and_exports(tmp_path, corpus_path):
    straight, resumed = tmp_path / "a", tmp_path / "b"
    quiet = lambda *_: None
    s_a, _ = TR.train(straight, corpus_path, fake_embed, TINY, steps=4, log_every=2, ckpt_every=2, log=quiet)
    TR.train(resumed, corpus_path, fake_embed, TINY, steps=2, log_every=2, ckpt_every=2, log=quiet)
    s_b, _ = TR.train(resumed, corpus_path, fake_embed, TINY, steps=4, log_every=2, ckpt_every=2, log=quiet)
    assert int(s_a.step) == int(s_b.step) == 4
    for a, b in zip(jax.tree.leaves(s_a.params), jax.tree.leaves(s_b.params), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    assert [r["step"] for r in TR.read_log(resumed)] == [2, 4]
    out = TR.export_checkpoint(resumed, tmp_path / "ckpt", card="cpu (test)")
    cfg, params, norm = TR.load_planner(out)
    assert cfg == TINY and (out / "loss.png").exists() and (out / "manifest.json").exists()
    for a, b in zip(jax.tree.leaves(params), jax.tree.leaves(s_b.ema), strict=True):  # stored as float16
        assert a.dtype == np.float32
        np.testing.assert_array_equal(a, np.asarray(b).astype(np.float16).astype(np.float32))
    full = TR.export_checkpoint(resumed, tmp_path / "ckpt32", card="cpu (test)", store_dtype="float32")
    for a, b in zip(jax.tree.leaves(TR.load_planner(full)[1]), jax.tree.leaves(s_b.ema), strict=True):
        np.testing.assert_array_equal(a, b)
    # a run brought back without its optimizer moments (weights.* only) restores params and EMA exactly
    light = tmp_path / "c"
    light.mkdir()
    for f in resumed.glob("weights*"):
        shutil.copy(f, light / f.name)
    fresh = TR.init_state(TINY, jax.random.PRNGKey(7))
    s_c, _ = TR.restore_state(light, fresh)
    assert int(s_c.step) == 4
    for a, b in zip(jax.tree.leaves((s_c.params, s_c.ema)), jax.tree.leaves((s_b.params, s_b.ema)), strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(jax.tree.leaves(s_c.opt_state), jax.tree.leaves(fresh.opt_state), strict=True):
        np.testing.assert_array_equal(a, b)
    # fine-tuning from the shipped checkpoint: its weights (params and EMA), step and normaliser
    cfg_ft = TR.start_from_checkpoint(tmp_path / "ft", out, constraint_prob=0.25)
    assert cfg_ft.constraint_prob == 0.25 and cfg_ft.denoiser == TINY.denoiser
    s_ft, norm_ft = TR.restore_state(tmp_path / "ft", TR.init_state(cfg_ft, jax.random.PRNGKey(3)))
    assert int(s_ft.step) == 4
    for a, b in zip(jax.tree.leaves((s_ft.params, s_ft.ema)), jax.tree.leaves((params, params)), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(norm_ft["std"], norm["std"])
    # ... and with the per-frame condition switched on: the shipped weights plus a zero frame_cond
    cfg_fc = TR.start_from_checkpoint(tmp_path / "fc", out, cond_every_frame=True)
    assert cfg_fc.denoiser == dataclasses.replace(TINY.denoiser, cond_every_frame=True)
    s_fc, _ = TR.restore_state(tmp_path / "fc", TR.init_state(cfg_fc, jax.random.PRNGKey(3)))
    assert not np.any(s_fc.params["frame_cond"]["kernel"])
    for name in params:
        for a, b in zip(jax.tree.leaves(s_fc.ema[name]), jax.tree.leaves(params[name]), strict=True):
            np.testing.assert_array_equal(a, b)
    s_fc, _ = TR.train(tmp_path / "fc", corpus_path, fake_embed, cfg_fc, steps=6, log_every=2, log=quiet)
    assert np.any(s_fc.params["frame_cond"]["kernel"])  # it trains
    with pytest.raises(ValueError, match="frame_cond"):  # and a model with it cannot drop it silently
        TR.start_from_checkpoint(tmp_path / "fc2", TR.export_checkpoint(tmp_path / "fc", tmp_path / "fcx", "cpu"),
                                 cond_every_frame=False)


def test_plan_obeys_inpainting_and_carries_the_object(tmp_path, corpus_path, prior_clip):
    clip, obj, skel = prior_clip
    state, norm = TR.train(tmp_path / "run", corpus_path, fake_embed, TINY, steps=2, log=lambda *_: None)
    W = TINY.window
    prior = prepare_prior(clip, skel.offsets, obj.surface_points, W, hands="LR", lead_s=0.1)
    n_onset = int(prior.n_onset)
    assert 0 < n_onset < W
    plan_fn = make_planner(TINY, norm, skel.offsets, SamplingConfig(respace=4))
    text = jp.asarray(fake_embed(["a person jumps forward while carrying a small object"])[0])
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    plans = jax.vmap(plan_fn, (None, None, None, 0))(state.ema, prior, text, keys)
    p0 = jax.tree.map(lambda a: a[0], plans)
    dof, ref = np.asarray(p0.dof), np.asarray(prior.dof)
    # eq. (1): the whole body before the onset, J_int held at the onset pose after it; fingers held too
    np.testing.assert_allclose(dof[:n_onset], ref[:n_onset], atol=1e-6)
    held = list(names.dof_indices(names.J_INT)) + list(names.FINGER_DOF)
    np.testing.assert_allclose(dof[n_onset:, held], np.repeat(ref[n_onset:n_onset + 1, held], W - n_onset, 0),
                               atol=1e-6)
    free = [i for i in names.BODY_DOF if i not in held]
    assert np.abs(dof[n_onset + 1:, free] - ref[n_onset + 1:, free]).max() > 1e-3  # the rest is generated
    # eq. (3): after the onset the anchors stay fixed in the wrist frame
    pos, quat = forward_kinematics(jp.asarray(skel.offsets), p0.root_pos, p0.root_quat, p0.dof)
    wl = names.BODY_INDEX["L_Wrist"]
    R_o, R_w = rot.quat_to_mat(p0.object_quat), rot.quat_to_mat(quat[:, wl])
    a = np.asarray(prior.anchors[prior.anchor_hand == 0][0])
    in_hand = np.einsum("tji,tj->ti", np.asarray(R_w), np.einsum("tij,j->ti", np.asarray(R_o), a)
                        + np.asarray(p0.object_pos) - np.asarray(pos[:, wl]))
    assert np.abs(in_hand[n_onset:] - in_hand[n_onset]).max() < 5e-3
    np.testing.assert_allclose(p0.object_pos[:n_onset], prior.object_pos[:n_onset])
    assert bool(np.asarray(p0.hand_contact)[n_onset:].all())
    assert p0.foot_contact.dtype == jp.bool_ and p0.foot_contact.shape == (W, 4)  # labels, not denoised values
    # a fixed key gives an identical plan; different keys differ
    again = jax.vmap(plan_fn, (None, None, None, 0))(state.ema, prior, text,
                                                     jax.random.split(jax.random.PRNGKey(0), 2))
    np.testing.assert_array_equal(again.dof, plans.dof)
    assert np.abs(np.asarray(plans.dof[1] - plans.dof[0])).max() > 1e-3
    # the MDM baseline: same model, nothing inpainted, no object
    base = make_planner(TINY, norm, skel.offsets, SamplingConfig(respace=4, inpaint=False))(
        state.ema, prior, text, jax.random.PRNGKey(1))
    assert np.abs(np.asarray(base.dof)[:n_onset] - ref[:n_onset]).max() > 1e-2 and int(base.n_onset) == -1
    # eq. (1) only at the last step (t = 0 < 1): the prior still holds exactly, the free joints differ
    late = jax.vmap(make_planner(TINY, norm, skel.offsets, SamplingConfig(respace=4, inpaint_from_t=1)),
                    (None, None, None, 0))(state.ema, prior, text, keys)
    late0 = np.asarray(late.dof)[0]
    np.testing.assert_allclose(late0[:n_onset], ref[:n_onset], atol=1e-6)
    np.testing.assert_allclose(late0[n_onset:][:, held],
                               np.repeat(ref[n_onset:n_onset + 1, held], W - n_onset, 0), atol=1e-6)
    assert np.abs((late0 - dof)[n_onset + 1:][:, free]).max() > 1e-3
    # x_t-space (RePaint) inpainting: the same guarantees, and another chain than x0-space editing's
    xt0 = np.asarray(make_planner(TINY, norm, skel.offsets, SamplingConfig(respace=4, inpaint_space="xt"))(
        state.ema, prior, text, keys[0]).dof)
    np.testing.assert_allclose(xt0[:n_onset], ref[:n_onset], atol=1e-6)
    np.testing.assert_allclose(xt0[n_onset:][:, held], np.repeat(ref[n_onset:n_onset + 1, held], W - n_onset, 0),
                               atol=1e-6)
    assert np.abs((xt0 - dof)[n_onset + 1:][:, free]).max() > 1e-3
    with pytest.raises(ValueError, match="inpaint_space"):
        make_planner(TINY, norm, skel.offsets, SamplingConfig(inpaint_space="x1"))
    # the J_int hold only at the last step, the prefix at every step: the decoded plan still holds both exactly
    # (eq. 1 on the hinges after decoding), and the chain differs from the paper's in the free joints
    hold_late = np.asarray(make_planner(TINY, norm, skel.offsets, SamplingConfig(respace=4, hold_from_t=1))(
        state.ema, prior, text, keys[0]).dof)
    np.testing.assert_allclose(hold_late[:n_onset], ref[:n_onset], atol=1e-6)
    np.testing.assert_allclose(hold_late[n_onset:][:, held],
                               np.repeat(ref[n_onset:n_onset + 1, held], W - n_onset, 0), atol=1e-6)
    assert np.abs((hold_late - dof)[n_onset + 1:][:, free]).max() > 1e-3
    with pytest.raises(ValueError, match="inpaint_from_t"):
        make_planner(TINY, norm, skel.offsets, SamplingConfig(inpaint_from_t=0))
    with pytest.raises(ValueError, match="hold_from_t"):
        make_planner(TINY, norm, skel.offsets, SamplingConfig(hold_from_t=1001))
