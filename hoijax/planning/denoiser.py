"""MDM's "trans_enc" denoiser (Tevet et al. 2023) in Flax linen: (x_t, t, text embedding) -> predicted x0.

The paper's M_theta (Sec. 3.1, eq. 2). Same structure as MDM so its weights map one to one
(`mdm_import`): frames -> Linear(nfeats, D); condition token = MLP(pe[t]) + Linear(text_dim, D)(text),
with the text zeroed where `cond_drop` is set (MDM's mask_cond, for classifier-free guidance); the
token is prepended to the frames, the sinusoidal encoding is added to every token (cond token at
position 0) and dropped out; a PyTorch-style post-norm TransformerEncoder (self-attn -> dropout ->
add -> LayerNorm -> Linear, exact-erf GELU, dropout, Linear -> dropout -> add -> LayerNorm, eps 1e-5,
no final norm) runs over T + 1 tokens; the first token is dropped and Linear(D, nfeats) gives x0.
Optionally (`cond_every_frame`, not MDM's) the condition is also projected onto every frame token.
Padded frames (`mask` False) are never attended to (MDM's src_key_padding_mask); their own outputs
are still computed, as in PyTorch. Arrays are (batch, time, features); dropout draws from the
'dropout' rng collection and is off when `deterministic`.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import flax.linen as nn
import jax
import jax.numpy as jp
import numpy as np

ACTIVATIONS = {
    "gelu": lambda x: jax.nn.gelu(x, approximate=False),  # torch's F.gelu: exact erf, not tanh
    "relu": jax.nn.relu,
}


@dataclasses.dataclass(frozen=True)
class DenoiserConfig:
    """MDM's sizes (latent 512, 8 layers, 4 heads, FF 1024, dropout 0.1); text_dim 384 for all-MiniLM-L6-v2."""

    nfeats: int  # per-frame feature size (263 for HumanML3D)
    latent_dim: int = 512
    num_layers: int = 8
    num_heads: int = 4
    ff_size: int = 1024
    dropout: float = 0.1
    text_dim: int = 384  # MDM's CLIP ViT-B/32 text embedding is 512
    activation: str = "gelu"  # "gelu" (exact erf) or "relu", as torch's TransformerEncoderLayer
    max_len: int = 5000  # positional table length: frames + 1 and diffusion steps must stay below it
    # Not in MDM: also add Linear(D, D)(condition token) to every frame token, so the text reaches each
    # frame directly instead of only through attention to token 0. Zero-initialised, so switching it on
    # for a trained MDM-layout model starts from that model's function (train.start_from_checkpoint).
    cond_every_frame: bool = False

    def __post_init__(self):
        for name in ("nfeats", "latent_dim", "num_layers", "num_heads", "ff_size", "text_dim", "max_len"):
            if getattr(self, name) < 1:
                raise ValueError(f"DenoiserConfig.{name} must be positive, got {getattr(self, name)}")
        if self.latent_dim % 2:
            raise ValueError(f"DenoiserConfig.latent_dim must be even (sin/cos pairs), got {self.latent_dim}")
        if self.latent_dim % self.num_heads:
            raise ValueError(f"latent_dim {self.latent_dim} is not divisible by num_heads {self.num_heads}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"DenoiserConfig.dropout must be in [0, 1), got {self.dropout}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"DenoiserConfig.activation {self.activation!r} is not one of {sorted(ACTIVATIONS)}")


def sinusoidal(positions: jax.Array, dim: int) -> jax.Array:
    """MDM's PositionalEncoding rows pe[p]: (...,) ints -> (..., dim), pe[p, 2i] = sin(p w_i), pe[p, 2i+1] = cos.

    w_i = exp(-2i log(10000) / dim), in float32 as MDM's table; computed on the fly instead of a
    (max_len, dim) constant.
    """
    freq = np.exp(np.arange(0, dim, 2, dtype=np.float32) * np.float32(-math.log(10000.0) / dim))
    angle = jp.asarray(positions, jp.float32)[..., None] * jp.asarray(freq, jp.float32)
    return jp.stack([jp.sin(angle), jp.cos(angle)], axis=-1).reshape(*angle.shape[:-1], dim)


def sample_cond_drop(key: jax.Array, batch: int, prob: float = 0.1) -> jax.Array:
    """(batch,) bool, True with probability `prob`: MDM's training-time condition masking (cond_mask_prob 0.1)."""
    return jax.random.bernoulli(key, prob, (batch,))


class SelfAttention(nn.Module):
    """torch.nn.MultiheadAttention (packed q/k/v in_proj, dropout on the attention weights), batch-first."""

    num_heads: int
    dropout: float

    @nn.compact
    def __call__(self, x: jax.Array, key_mask: jax.Array | None, deterministic: bool) -> jax.Array:
        B, S, D = x.shape
        hd = D // self.num_heads
        qkv = nn.Dense(3 * D, kernel_init=nn.initializers.xavier_uniform(), name="in_proj")(x)
        q, k, v = (a.reshape(B, S, self.num_heads, hd) for a in jp.split(qkv, 3, axis=-1))
        logits = jp.einsum("bqhd,bkhd->bhqk", q / math.sqrt(hd), k)
        if key_mask is not None:  # (B, S) True = may be attended to
            logits = jp.where(key_mask[:, None, None, :], logits, jp.finfo(logits.dtype).min)
        weights = jax.nn.softmax(logits, axis=-1)
        weights = nn.Dropout(self.dropout)(weights, deterministic=deterministic)
        out = jp.einsum("bhqk,bkhd->bqhd", weights, v).reshape(B, S, D)
        return nn.Dense(D, name="out_proj")(out)


class EncoderLayer(nn.Module):
    """torch.nn.TransformerEncoderLayer with norm_first=False (post-norm), layer_norm_eps 1e-5."""

    num_heads: int
    ff_size: int
    dropout: float
    activation: str

    @nn.compact
    def __call__(self, x: jax.Array, key_mask: jax.Array | None, deterministic: bool) -> jax.Array:
        drop = lambda h: nn.Dropout(self.dropout)(h, deterministic=deterministic)
        norm = lambda name: nn.LayerNorm(epsilon=1e-5, use_fast_variance=False, name=name)
        h = SelfAttention(self.num_heads, self.dropout, name="self_attn")(x, key_mask, deterministic)
        x = norm("norm1")(x + drop(h))
        h = nn.Dense(self.ff_size, name="linear1")(x)
        h = nn.Dense(x.shape[-1], name="linear2")(drop(ACTIVATIONS[self.activation](h)))
        return norm("norm2")(x + drop(h))


class TimestepEmbedder(nn.Module):
    """MDM's TimestepEmbedder: pe[t] -> Linear(D, D) -> SiLU -> Linear(D, D)."""

    latent_dim: int

    @nn.compact
    def __call__(self, t: jax.Array) -> jax.Array:
        h = nn.Dense(self.latent_dim, name="linear_0")(sinusoidal(t, self.latent_dim))
        return nn.Dense(self.latent_dim, name="linear_1")(nn.silu(h))


class Denoiser(nn.Module):
    """Predicted x0 (B, T, nfeats) from x_t (B, T, nfeats), steps t (B,), text (B, text_dim) (Sec. 3.1, eq. 2)."""

    cfg: DenoiserConfig

    @nn.compact
    def __call__(self, x_t: jax.Array, t: jax.Array, text: jax.Array, cond_drop: jax.Array | None = None,
                 mask: jax.Array | None = None, *, deterministic: bool = True) -> jax.Array:
        """cond_drop (B,) bool zeroes the text (CFG); mask (B, T) bool, True = real frame, False = padding."""
        cfg = self.cfg
        B, T, F = x_t.shape
        if F != cfg.nfeats:
            raise ValueError(f"x_t has {F} features per frame, the denoiser expects nfeats={cfg.nfeats}")
        if T + 1 > cfg.max_len:
            raise ValueError(f"{T} frames + 1 condition token exceed max_len={cfg.max_len}")
        if text.shape != (B, cfg.text_dim):
            raise ValueError(f"text embedding has shape {text.shape}, expected ({B}, {cfg.text_dim})")
        if jp.shape(t) != (B,):
            raise ValueError(f"timesteps t have shape {jp.shape(t)}, expected ({B},)")
        if cond_drop is not None:  # MDM's mask_cond: the embedding is zeroed before embed_text (its bias stays)
            text = jp.where(jp.asarray(cond_drop, bool)[:, None], 0.0, text)
        emb = TimestepEmbedder(cfg.latent_dim, name="embed_timestep")(t) + nn.Dense(
            cfg.latent_dim, name="embed_text")(text)
        h = nn.Dense(cfg.latent_dim, name="input_proj")(x_t)
        if cfg.cond_every_frame:
            h = h + nn.Dense(cfg.latent_dim, kernel_init=nn.initializers.zeros, name="frame_cond")(emb)[:, None]
        seq = jp.concatenate([emb[:, None], h], axis=1)  # (B, T + 1, D), cond token first
        seq = seq + sinusoidal(jp.arange(T + 1), cfg.latent_dim)
        seq = nn.Dropout(cfg.dropout)(seq, deterministic=deterministic)
        key_mask = None
        if mask is not None:
            if mask.shape != (B, T):
                raise ValueError(f"frame mask has shape {mask.shape}, expected ({B}, {T})")
            key_mask = jp.concatenate([jp.ones((B, 1), bool), jp.asarray(mask, bool)], axis=1)
        for i in range(cfg.num_layers):
            seq = EncoderLayer(cfg.num_heads, cfg.ff_size, cfg.dropout, cfg.activation, name=f"layers_{i}")(
                seq, key_mask, deterministic)
        return nn.Dense(cfg.nfeats, name="output_proj")(seq[:, 1:])


def init_params(key: jax.Array, cfg: DenoiserConfig, num_frames: int = 2) -> dict:
    """Fresh parameters (the tree does not depend on num_frames)."""
    return _init(key, cfg, num_frames)


@functools.partial(jax.jit, static_argnums=(1, 2))
def _init(key: jax.Array, cfg: DenoiserConfig, num_frames: int) -> dict:
    x = jp.zeros((1, num_frames, cfg.nfeats))
    return Denoiser(cfg).init(key, x, jp.zeros((1,), jp.int32), jp.zeros((1, cfg.text_dim)))["params"]


def param_count(params_or_cfg) -> int:
    """Number of scalars in a parameter tree, or in a config's tree (via eval_shape, nothing computed)."""
    if isinstance(params_or_cfg, DenoiserConfig):
        params_or_cfg = jax.eval_shape(_init, jax.random.key(0), params_or_cfg, 2)
    return int(sum(math.prod(np.shape(a)) for a in jax.tree.leaves(params_or_cfg)))
