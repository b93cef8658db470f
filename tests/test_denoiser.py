"""MDM-style denoiser: shapes, condition dropping, padding masks, dropout, parameter count, encoding."""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jp
import numpy as np
import pytest

from hoijax.planning.denoiser import Denoiser, DenoiserConfig, init_params, param_count, sinusoidal

CFG = DenoiserConfig(nfeats=7, latent_dim=32, num_layers=2, num_heads=4, ff_size=64, text_dim=12)
B, T = 3, 6


@functools.partial(jax.jit, static_argnames=("cfg", "deterministic"))
def _apply(params, x, t, text, cond_drop, mask, rng, cfg=CFG, deterministic=True):
    return Denoiser(cfg).apply({"params": params}, x, t, text, cond_drop, mask, deterministic=deterministic,
                               rngs={"dropout": rng})


@pytest.fixture(scope="module")
def setup():
    k = jax.random.split(jax.random.key(0), 4)
    params = init_params(k[0], CFG)
    x = jax.random.normal(k[1], (B, T, CFG.nfeats))
    text = jax.random.normal(k[2], (B, CFG.text_dim))
    t = jp.array([0, 17, 999])
    return params, x, t, text, k[3]


def test_shapes_and_errors(setup):
    params, x, t, text, rng = setup
    out = _apply(params, x, t, text, jp.zeros(B, bool), jp.ones((B, T), bool), rng)
    assert out.shape == (B, T, CFG.nfeats) and out.dtype == jp.float32
    assert np.all(np.isfinite(out))
    # No mask and no cond_drop is the same as an all-True mask and all-False cond_drop.
    plain = _apply(params, x, t, text, None, None, rng)
    np.testing.assert_allclose(plain, out, atol=1e-6)
    with pytest.raises(ValueError, match="nfeats=7"):
        Denoiser(CFG).apply({"params": params}, x[..., :5], t, text)
    with pytest.raises(ValueError, match="max_len=6"):
        Denoiser(DenoiserConfig(nfeats=7, latent_dim=32, num_layers=1, text_dim=12, max_len=6)).init(
            rng, x, t, text)
    with pytest.raises(ValueError, match="not divisible"):
        DenoiserConfig(nfeats=7, latent_dim=30, num_heads=4)


def test_cond_drop_removes_text(setup):
    params, x, t, text, rng = setup
    drop = jp.array([True, False, True])
    other = text + 5.0
    a = _apply(params, x, t, text, drop, None, rng)
    b = _apply(params, x, t, other, drop, None, rng)
    z = _apply(params, x, t, jp.zeros_like(text), jp.zeros(B, bool), None, rng)
    np.testing.assert_allclose(a[0], b[0], atol=1e-6)  # dropped rows ignore the text ...
    np.testing.assert_allclose(a[2], b[2], atol=1e-6)
    np.testing.assert_allclose(a[0], z[0], atol=1e-6)  # ... exactly as a zero embedding (MDM's mask_cond)
    assert np.abs(a[1] - b[1]).max() > 1e-3  # the kept row still depends on it


def test_cond_every_frame_starts_as_the_plain_model_and_then_feeds_each_frame(setup):
    params, x, t, text, rng = setup
    cfg = dataclasses.replace(CFG, cond_every_frame=True)
    fresh = init_params(rng, cfg)
    assert set(fresh) - set(params) == {"frame_cond"}
    assert not np.any(fresh["frame_cond"]["kernel"]) and not np.any(fresh["frame_cond"]["bias"])
    both = {**fresh, **params}  # a plain model's weights + the zero-initialised projection
    np.testing.assert_allclose(_apply(both, x, t, text, None, None, rng, cfg=cfg),
                               _apply(params, x, t, text, None, None, rng), atol=1e-6)
    # once the projection is non-zero, the text's effect on x0 changes (it now also enters every frame)
    w = jax.random.normal(rng, fresh["frame_cond"]["kernel"].shape) / math.sqrt(CFG.latent_dim)
    fed = {**both, "frame_cond": {"kernel": w, "bias": fresh["frame_cond"]["bias"]}}
    other = text + 5.0
    delta = lambda p, c: np.abs(_apply(p, x, t, text, None, None, rng, cfg=c)
                                - _apply(p, x, t, other, None, None, rng, cfg=c)).mean()
    assert not np.allclose(delta(fed, cfg), delta(params, CFG), atol=1e-4)
    # the projection sees the condition token, so dropping the text drops it from every frame as well
    drop = jp.ones(B, bool)
    np.testing.assert_allclose(_apply(fed, x, t, text, drop, None, rng, cfg=cfg),
                               _apply(fed, x, t, other, drop, None, rng, cfg=cfg), atol=1e-6)


def test_padded_frames_do_not_leak(setup):
    params, x, t, text, rng = setup
    mask = jp.array([[True] * T, [True] * 4 + [False] * 2, [True] * 2 + [False] * 4])
    x2 = jp.where(mask[..., None], x, x + 3.0 * jax.random.normal(rng, x.shape))  # change padded frames only
    a = _apply(params, x, t, text, None, mask, rng)
    b = _apply(params, x2, t, text, None, mask, rng)
    m = np.asarray(mask)
    np.testing.assert_allclose(np.asarray(a)[m], np.asarray(b)[m], atol=1e-5)
    # Without the mask the same change does reach the real frames of rows 1 and 2.
    c = _apply(params, x, t, text, None, None, rng)
    d = _apply(params, x2, t, text, None, None, rng)
    assert np.abs(np.asarray(c)[1, :4] - np.asarray(d)[1, :4]).max() > 1e-3


def test_dropout_only_when_not_deterministic(setup):
    params, x, t, text, rng = setup
    r1, r2 = jax.random.split(rng)
    det1 = _apply(params, x, t, text, None, None, r1)
    det2 = _apply(params, x, t, text, None, None, r2)
    np.testing.assert_array_equal(det1, det2)
    tr1 = _apply(params, x, t, text, None, None, r1, deterministic=False)
    tr1b = _apply(params, x, t, text, None, None, r1, deterministic=False)
    tr2 = _apply(params, x, t, text, None, None, r2, deterministic=False)
    np.testing.assert_array_equal(tr1, tr1b)  # explicit keys: reproducible
    assert np.abs(tr1 - tr2).max() > 1e-3 and np.abs(tr1 - det1).max() > 1e-3
    # With dropout 0 the training path equals the deterministic one.
    cfg0 = dataclasses.replace(CFG, dropout=0.0)
    np.testing.assert_allclose(_apply(params, x, t, text, None, None, r1, cfg=cfg0, deterministic=False),
                               det1, atol=1e-6)


def test_param_count_mdm_default_by_hand():
    D, F, L, nf, txt = 512, 1024, 8, 263, 384
    lin = lambda i, o: i * o + o
    layer = lin(D, 3 * D) + lin(D, D) + lin(D, F) + lin(F, D) + 4 * D  # attn in/out, FF, 2 LayerNorms
    by_hand = lin(nf, D) + 2 * lin(D, D) + lin(txt, D) + L * layer + lin(D, nf)
    assert layer == 2_102_784 and by_hand == 17_814_791
    assert param_count(DenoiserConfig(nfeats=nf)) == by_hand
    assert param_count(init_params(jax.random.key(1), CFG)) == param_count(CFG)


def test_sinusoidal_matches_mdm_table():
    d = 8
    pe = np.asarray(sinusoidal(jp.array([0, 1, 3]), d))
    w = [10000.0 ** (-i / d) for i in (0, 2, 4, 6)]  # MDM: exp(arange(0, d, 2) * -log(10000) / d)
    assert pe.shape == (3, d)
    np.testing.assert_allclose(pe[0], [0, 1] * 4, atol=1e-7)  # sin(0), cos(0) interleaved
    np.testing.assert_allclose(pe[2, 0::2], [math.sin(3 * wi) for wi in w], atol=1e-6)
    np.testing.assert_allclose(pe[2, 1::2], [math.cos(3 * wi) for wi in w], atol=1e-6)
    np.testing.assert_allclose(pe[1, :2], [0.8414709848, 0.5403023059], atol=1e-7)
