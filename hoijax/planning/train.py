"""Training the planner's denoiser on the corpus: jitted AdamW updates, EMA, resumable checkpoints.

The corpus (corpus.py) is uploaded once as a flat frame array; each step crops B windows in jit:
a clip drawn with per-source weights, a random start, a random speed factor s (frames read at
start + s k with linear interpolation, velocities scaled by s), padded to `window` frames with a mask.
Features are normalised per column by the corpus mean/std (stored with the checkpoint).

A run lives in one directory: `state.*.msgpack` shards + `state.index.json` (params, EMA, optimizer
moments, step, PRNG key, normaliser; train/checkpoint, written every `ckpt_every` steps and at the end,
each file under 16 MiB so it can come back from a GPU call), `weights.*` (the same less the optimizer
moments: half the bytes; a run resumes from it with a fresh optimizer) and `log.jsonl` (loss per
`log_every` steps), so it stops at any moment and continues later, on another machine.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import time
from pathlib import Path

import jax
import jax.numpy as jp
import numpy as np
import optax
from flax import serialization, struct

from hoijax.atomic import write_bytes
from hoijax.planning import diffusion as D
from hoijax.planning import representation as rep
from hoijax.planning.denoiser import Denoiser, DenoiserConfig, init_params
from hoijax.planning.inpaint import J_INT_FEATURES, inpaint
from hoijax.train import checkpoint

# Sources weighted per clip; the dynamic styles matter most to this planner, OMOMO's long slow clips least.
SOURCE_WEIGHT = {"deepmimic": 3.0, "bandai": 1.0, "bandai2": 1.0, "cmu": 2.0, "omomo": 0.5, "procedural": 2.0}
# Sources whose clips serve as the interaction prefix of constrained windows (constrain_windows).
PREFIX_SOURCES = ("omomo", "procedural")


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """Sizes chosen for ~20 min of motion (Sec. 3.1; MDM's are latent 512, 8 layers, ff 1024)."""
    denoiser: DenoiserConfig = DenoiserConfig(nfeats=rep.NFEATS, latent_dim=256, num_layers=4, num_heads=4,
                                              ff_size=1024, dropout=0.1, text_dim=384)
    diffusion: D.DiffusionConfig = D.DiffusionConfig()
    window: int = 300  # frames (10 s at 30 fps, the paper's episode)
    batch_size: int = 64
    learning_rate: float = 2e-4
    warmup_steps: int = 500
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    ema_decay: float = 0.999
    speed_range: tuple[float, float] = (0.8, 1.25)
    fps: float = 30.0
    # Training under the sampling constraint (constrain_windows): this fraction of windows gets an HOI
    # prefix and held interaction joints, onset drawn as a fraction of the window, body crossfaded over
    # `constraint_blend` frames. 0 (plain windows, as MDM) is the default: at 0.5 a 2400-step CPU A/B lowered
    # the text's effect on inpainted plans (docs/PLANNING.md).
    constraint_prob: float = 0.0
    constraint_onset: tuple[float, float] = (0.1, 0.5)
    constraint_blend: int = 8


@struct.dataclass
class Corpus:
    feats: jax.Array  # (N, NFEATS) normalised
    clip_start: jax.Array  # (C,)
    clip_len: jax.Array  # (C,)
    text_emb: jax.Array  # (C, text_dim) the clip's sentence embedding
    weight: jax.Array  # (C,) sampling probability
    prefix_weight: jax.Array  # (C,) sampling probability as an interaction prefix (PREFIX_SOURCES)


@struct.dataclass
class TrainState:
    params: dict
    ema: dict
    opt_state: optax.OptState
    step: jax.Array
    key: jax.Array


def normalizer(feats: np.ndarray) -> dict[str, np.ndarray]:
    """Per-column mean/std; std floored so constant columns (e.g. a never-moving channel) stay finite."""
    mean, std = feats.mean(0), feats.std(0)
    return {"mean": mean.astype(np.float32), "std": np.maximum(std, 1e-2).astype(np.float32)}


def load_corpus(path: Path, text_embed, norm: dict | None = None) -> tuple[Corpus, dict[str, np.ndarray], dict]:
    """Corpus file -> device Corpus (normalised), the normaliser, and a summary for the manifest. `norm`: the
    normaliser to use (a resumed or fine-tuned run keeps its own); default, the corpus's own statistics."""
    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    d["feats"] = d["feats"].astype(np.float32)
    if norm is None:
        norm = normalizer(d["feats"])
    norm = {k: np.asarray(norm[k], np.float32) for k in ("mean", "std")}
    if text_embed is None:  # a training pack carries its sentence embeddings (no text encoder needed)
        if "text_emb" not in d:
            raise ValueError(f"{path} has no text_emb: pass a text encoder or build it with pack_corpus")
        emb = d["text_emb"].astype(np.float32)
    else:
        emb = np.asarray(text_embed(list(map(str, d["texts"]))), np.float32)
    w = np.array([SOURCE_WEIGHT.get(str(s), 1.0) for s in d["source"]]) * np.sqrt(d["clip_len"])
    pw = np.isin(d["source"].astype(str), PREFIX_SOURCES).astype(np.float64)
    pw = pw if pw.any() else np.ones_like(pw)  # no HOI clip: any clip's arms can be the held pose
    corpus = Corpus(jp.asarray((d["feats"] - norm["mean"]) / norm["std"]), jp.asarray(d["clip_start"]),
                    jp.asarray(d["clip_len"]), jp.asarray(emb[d["text_id"]]), jp.asarray(w / w.sum(), jp.float32),
                    jp.asarray(pw / pw.sum(), jp.float32))
    summary = {"clips": int(len(d["clip_len"])), "frames": int(d["clip_len"].sum()),
               "minutes": round(float(d["clip_len"].sum()) / 30.0 / 60.0, 1), "texts": int(len(d["texts"])),
               "sources": {str(s): int((d["source"] == s).sum()) for s in np.unique(d["source"])}}
    return corpus, norm, summary


def _crop(corpus: Corpus, norm: dict, key, clip, window: int, speed_range):
    """Windows of the given clips: features (B, window, NFEATS), the clip's last frame repeated past its
    end, and the mask of frames inside the clip (B, window)."""
    batch = clip.shape[0]
    k_s, k_v = jax.random.split(key)
    speed = jax.random.uniform(k_v, (batch,), minval=speed_range[0], maxval=speed_range[1])
    length = corpus.clip_len[clip]
    span = jp.maximum((length - 1) - speed * (window - 1), 0.0)
    start = jax.random.uniform(k_s, (batch,)) * span
    pos = start[:, None] + speed[:, None] * jp.arange(window)[None]  # fractional frame within the clip
    mask = pos <= (length[:, None] - 1)
    pos = jp.minimum(pos, length[:, None] - 1.0)
    i0 = jp.floor(pos).astype(jp.int32)
    i1 = jp.minimum(i0 + 1, length[:, None] - 1)
    w = (pos - i0)[..., None]
    base = corpus.clip_start[clip][:, None]
    f = (1 - w) * corpus.feats[base + i0] + w * corpus.feats[base + i1]
    # velocities scale with the speed factor; normalised: x' = (s (x std + mean) - mean) / std
    cols = np.r_[rep.ROOT_VEL, rep.YAW_RATE]
    s = speed[:, None, None]
    f = f.at[..., cols].set(f[..., cols] * s + (s - 1) * (norm["mean"][cols] / norm["std"][cols]))
    near = jp.where(w[..., 0] < 0.5, i0, i1)
    contact_cols = np.r_[rep.FOOT_CONTACT]
    f = f.at[..., contact_cols].set(corpus.feats[base + near][..., contact_cols])
    return f, mask


def sample_windows(corpus: Corpus, norm: dict, key, batch: int, window: int, speed_range):
    """B windows (B, window, NFEATS), masks (B, window), text embeddings (B, text_dim)."""
    k_c, k_w = jax.random.split(key)
    clip = jax.random.choice(k_c, corpus.weight.shape[0], (batch,), p=corpus.weight)
    f, mask = _crop(corpus, norm, k_w, clip, window, speed_range)
    return jp.where(mask[..., None], f, 0.0), mask, corpus.text_emb[clip]


def constrained_window(x, prefix, n_onset, blend: int):
    """One window under eq. (1) with `prefix` (T, F) as the HOI prior: its frames before n_onset, the
    interaction joints held at prefix[n_onset] from then on, the rest crossfading from the prefix into the
    window's own motion x (T, F) over `blend` frames (foot contacts switch at the middle)."""
    n = jp.arange(x.shape[0])[:, None]
    alpha = jp.clip((n - n_onset + 1) / (blend + 1), 0.0, 1.0)
    out = (1 - alpha) * prefix + alpha * x
    out = out.at[:, rep.FOOT_CONTACT].set(jp.where(alpha < 0.5, prefix, x)[:, rep.FOOT_CONTACT])
    return inpaint(out, prefix, n_onset, J_INT_FEATURES)  # before n_onset: the prefix; J_int held after


def constrain_windows(corpus: Corpus, norm: dict, key, x0, mask, cfg: PlannerConfig):
    """Training under the sampling constraint: `cfg.constraint_prob` of the windows become
    constrained_window's of themselves and an HOI-source prefix, so the model learns to follow the text
    after an onset with the arms held, the situation prior blending (Sec. 3.1) samples in. The text stays
    the window's own; the mask is unchanged (the prefix fills no padding)."""
    batch, window = x0.shape[:2]
    k_use, k_c, k_w, k_n = jax.random.split(key, 4)
    use = jax.random.uniform(k_use, (batch,)) < cfg.constraint_prob
    clip = jax.random.choice(k_c, corpus.prefix_weight.shape[0], (batch,), p=corpus.prefix_weight)
    prefix, _ = _crop(corpus, norm, k_w, clip, window, cfg.speed_range)
    lo, hi = cfg.constraint_onset
    n_onset = jp.floor(jax.random.uniform(k_n, (batch,), minval=lo, maxval=hi) * window).astype(jp.int32)
    out = jax.vmap(constrained_window, (0, 0, 0, None))(x0, prefix, n_onset, cfg.constraint_blend)
    return jp.where(use[:, None, None] & mask[..., None], out, x0)


def make_optimizer(cfg: PlannerConfig) -> optax.GradientTransformation:
    lr = optax.join_schedules([optax.linear_schedule(0.0, cfg.learning_rate, cfg.warmup_steps),
                               optax.constant_schedule(cfg.learning_rate)], [cfg.warmup_steps])
    return optax.chain(optax.clip_by_global_norm(cfg.grad_clip),
                       optax.adamw(lr, weight_decay=cfg.weight_decay))


def init_state(cfg: PlannerConfig, key) -> TrainState:
    k_p, k_run = jax.random.split(key)
    params = init_params(k_p, cfg.denoiser)
    return TrainState(params, params, make_optimizer(cfg).init(params), jp.zeros((), jp.int32), k_run)


def ema_decay(decay: float, step) -> jax.Array:
    """EMA decay with warm-up, min(decay, (1 + t) / (10 + t)): a constant 0.999 would still hold 45% of the
    random initial weights after 800 steps, so a short run's exported EMA would be mostly noise."""
    t = jp.asarray(step, jp.float32)
    return jp.minimum(jp.float32(decay), (1.0 + t) / (10.0 + t))


@functools.lru_cache(maxsize=8)
def _update_fn(cfg: PlannerConfig):
    """The jitted update for a config (cached, so resumed runs in one process compile once)."""
    model = Denoiser(cfg.denoiser)
    sched = D.make_schedule(cfg.diffusion)
    opt = make_optimizer(cfg)

    def loss_fn(params, x0, mask, text, key):
        def apply(x_t, t, drop, k):
            return model.apply({"params": params}, x_t, t, text, drop, mask, deterministic=False,
                               rngs={"dropout": k})

        return D.training_loss(apply, sched, x0, mask, key, cfg.diffusion.cond_drop_prob)

    @jax.jit
    def update(state: TrainState, corpus: Corpus, norm: dict):
        key, k_batch, k_con, k_loss = jax.random.split(state.key, 4)
        x0, mask, text = sample_windows(corpus, norm, k_batch, cfg.batch_size, cfg.window, cfg.speed_range)
        if cfg.constraint_prob > 0:
            x0 = constrain_windows(corpus, norm, k_con, x0, mask, cfg)
        (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params, x0, mask, text, k_loss)
        updates, opt_state = opt.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        decay = ema_decay(cfg.ema_decay, state.step)
        ema = jax.tree.map(lambda e, p: decay * e + (1 - decay) * p, state.ema, params)
        metrics = {"loss": loss, "grad_norm": optax.tree.norm(grads), "frames": jp.sum(mask)}
        return TrainState(params, ema, opt_state, state.step + 1, key), metrics

    return update


def make_update(cfg: PlannerConfig, corpus: Corpus, norm: dict):
    """`update(state) -> (state, metrics)`: sample windows, one AdamW step, EMA (jitted)."""
    fn = _update_fn(cfg)
    norm_j = {k: jp.asarray(v, jp.float32) for k, v in norm.items()}
    return lambda state: fn(state, corpus, norm_j)


def save_state(run_dir: Path, state: TrainState, norm: dict, cfg: PlannerConfig,
               corpus: dict | None = None) -> None:
    """The resumable state (train/checkpoint shards, each under 16 MiB) + config.json; also `weights`, the
    same less the optimizer (half the bytes: what a GPU call brings back)."""
    state = jax.device_get(state)
    meta = {"corpus": corpus or {}, "step": int(state.step)}
    checkpoint.save(run_dir, "state", {"state": state, "norm": norm}, meta)
    checkpoint.save(run_dir, "weights", {"weights": _weights(state), "norm": norm}, meta)
    write_bytes(Path(run_dir) / "config.json", json.dumps(config_dict(cfg), indent=1).encode())


def restore_state(run_dir: Path, template: TrainState) -> tuple[TrainState, dict] | None:
    """(state, normaliser) from run_dir, or None when it holds no state. A run whose `weights` are newer than
    its `state` (or that holds only `weights`) resumes with the template's (fresh) optimizer state."""
    nfeats = template.params["input_proj"]["kernel"].shape[0]
    norm0 = {"mean": np.zeros(nfeats, np.float32), "std": np.zeros(nfeats, np.float32)}
    source = checkpoint.newest(run_dir, ("state", "weights"), "step")
    if source == "state":
        tree, _ = checkpoint.restore(run_dir, "state", {"state": template, "norm": norm0})
        state = tree["state"]
    elif source == "weights":
        tree, _ = checkpoint.restore(run_dir, "weights", {"weights": _weights(template), "norm": norm0})
        state = template.replace(**tree["weights"])
    else:
        return None
    return state, {k: np.asarray(v) for k, v in tree["norm"].items()}


def _weights(state: TrainState) -> dict:
    return {"params": state.params, "ema": state.ema, "step": state.step, "key": state.key}


def config_dict(cfg: PlannerConfig) -> dict:
    return dataclasses.asdict(cfg)


def config_from_dict(d: dict) -> PlannerConfig:
    d = dict(d)
    d["denoiser"] = DenoiserConfig(**d["denoiser"])
    d["diffusion"] = D.DiffusionConfig(**d["diffusion"])
    d["speed_range"] = tuple(d["speed_range"])
    if "constraint_prob" not in d:  # written before constrained training existed: it trained without it
        d["constraint_prob"] = 0.0
    d["constraint_onset"] = tuple(d.get("constraint_onset", PlannerConfig.constraint_onset))
    return PlannerConfig(**d)


def start_from_checkpoint(run_dir: Path, ckpt_dir: Path, seed: int = 0, constraint_prob: float | None = None,
                          cond_every_frame: bool | None = None) -> PlannerConfig:
    """A new run in run_dir that starts from a shipped planner (fine-tuning): its config (with
    `constraint_prob` / `cond_every_frame` if given), EMA weights as params and EMA, normaliser and step count;
    a fresh optimizer (so the learning-rate warm-up runs again). Parameters the checkpoint lacks (the
    zero-initialised `frame_cond` when `cond_every_frame` is switched on) start fresh. Returns the run's config."""
    cfg, params, norm = load_planner(ckpt_dir)
    if constraint_prob is not None:
        cfg = dataclasses.replace(cfg, constraint_prob=constraint_prob)
    if cond_every_frame is not None:
        den = dataclasses.replace(cfg.denoiser, cond_every_frame=cond_every_frame)
        cfg = dataclasses.replace(cfg, denoiser=den)
    state = init_state(cfg, jax.random.PRNGKey(seed))
    extra = sorted(set(params) - set(state.params))
    if extra:
        raise ValueError(f"checkpoint {ckpt_dir} has parameters {extra} that the config "
                         f"(cond_every_frame={cfg.denoiser.cond_every_frame}) does not use")
    params = {**state.params, **params}
    manifest = json.loads((Path(ckpt_dir) / "manifest.json").read_text())
    # the fresh optimizer state of init_state already fits: same tree, and AdamW's moments start at zero
    state = state.replace(params=params, ema=params, step=jp.asarray(int(manifest.get("steps", 0)), jp.int32))
    save_state(Path(run_dir), state, norm, cfg, {**manifest.get("data", {}), "init_from": str(ckpt_dir)})
    return cfg


def train(run_dir: Path, corpus_path: Path, text_embed, cfg: PlannerConfig = PlannerConfig(), steps: int = 1000,
          minutes: float | None = None, seed: int = 0, log_every: int = 50, ckpt_every: int = 1000, log=print):
    """Train until `steps` total steps (or `minutes` of wall time); resumes from run_dir when it has a state."""
    run_dir = Path(run_dir)
    state = init_state(cfg, jax.random.PRNGKey(seed))
    restored = restore_state(run_dir, state)
    saved_norm = None
    if restored is not None:
        state, saved_norm = restored
        log(f"[planner] resumed {run_dir} at step {int(state.step)}")
    # a resumed (or fine-tuned) run keeps its own normaliser, and its data are normalised with it too: a
    # rebuilt corpus has other statistics, and the checkpoint's weights only fit the normaliser they learnt
    corpus, norm, summary = load_corpus(corpus_path, text_embed, saved_norm)
    update = make_update(cfg, corpus, norm)
    run_dir.mkdir(parents=True, exist_ok=True)
    t0, last = time.perf_counter(), time.perf_counter()
    last_step = int(state.step)
    logf = open(run_dir / "log.jsonl", "a")
    try:
        while int(state.step) < steps:
            state, m = update(state)
            step = int(state.step)
            if step % log_every == 0 or step == steps:
                m = {k: float(v) for k, v in jax.device_get(m).items()}
                now = time.perf_counter()  # the steps since the last row: fewer than log_every after a resume
                row = {"step": step, **m, "steps_per_s": round((step - last_step) / (now - last), 2),
                       "wall_s": round(now - t0, 1)}
                last, last_step = now, step
                logf.write(json.dumps(row) + "\n")
                logf.flush()
                log(f"[planner] {json.dumps(row)}")
            if step % ckpt_every == 0:
                save_state(run_dir, state, norm, cfg, summary)
            if minutes is not None and time.perf_counter() - t0 > 60 * minutes:
                log(f"[planner] time budget reached at step {step}")
                break
            if checkpoint.stop_requested(run_dir):
                log(f"[planner] {run_dir / 'STOP'} found: stopping at step {step}")
                break
    finally:
        logf.close()
        save_state(run_dir, state, norm, cfg, summary)
    return state, norm


def run_wall_s(rows: list[dict]) -> float:
    """Training wall time over every segment of a resumed run (`wall_s` restarts at each resume)."""
    total, last = 0.0, 0.0
    for r in rows:
        w = float(r.get("wall_s", 0.0))
        if w < last:
            total += last
        last = w
    return total + last


def read_log(run_dir: Path) -> list[dict]:
    path = Path(run_dir) / "log.jsonl"
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []
    dedup = {r["step"]: r for r in rows}  # a resumed run may re-log steps after its last checkpoint
    return [dedup[k] for k in sorted(dedup)]


def plot_loss(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot([r["step"] for r in rows], [r["loss"] for r in rows], lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("x0 MSE (normalised features)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)


def export_checkpoint(run_dir: Path, out_dir: Path, card: str, extra: dict | None = None,
                      store_dtype: str = "float16") -> Path:
    """The shippable planner: EMA params (stored as `store_dtype`) + normaliser + config (`planner.msgpack`),
    manifest, loss curve."""
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    cfg = config_from_dict(json.loads((run_dir / "config.json").read_text()))
    restored = restore_state(run_dir, init_state(cfg, jax.random.PRNGKey(0)))
    if restored is None:
        raise FileNotFoundError(f"{run_dir} has no saved state (state.index.json or weights.index.json) to export")
    state, norm = restored
    params = checkpoint.cast_floats(serialization.to_state_dict(jax.device_get(state.ema)), np.dtype(store_dtype))
    blob = {"params": params, "norm": {k: np.asarray(v) for k, v in norm.items()},
            "config": json.dumps(config_dict(cfg))}
    write_bytes(out_dir / "planner.msgpack", serialization.msgpack_serialize(blob))
    rows = read_log(run_dir)
    plot_loss(rows, out_dir / "loss.png", f"planner denoiser, {int(state.step)} steps ({card})")
    index = next(p for p in (run_dir / "state.index.json", run_dir / "weights.index.json") if p.exists())
    corpus = json.loads(index.read_text())["meta"].get("corpus", {})
    manifest = {"model": "MDM-style trans_enc denoiser (hoijax.planning.denoiser), EMA weights",
                "steps": int(state.step), "params": int(sum(np.size(a) for a in jax.tree.leaves(state.ema))),
                "final_loss_mean_last_10": float(np.mean([r["loss"] for r in rows[-10:]])) if rows else None,
                "wall_s": round(run_wall_s(rows), 1), "card": card,
                "date": time.strftime("%Y-%m-%d"), "data": corpus, "config": config_dict(cfg),
                "stored_dtype": str(np.dtype(store_dtype)), **(extra or {})}
    write_bytes(out_dir / "manifest.json", json.dumps(manifest, indent=1).encode())
    return out_dir


def load_planner(ckpt_dir: Path) -> tuple[PlannerConfig, dict, dict]:
    """(config, params, normaliser) of a shipped planner checkpoint directory."""
    path = Path(ckpt_dir) / "planner.msgpack"
    if not path.exists():
        raise FileNotFoundError(f"no planner checkpoint at {path}: train and export one with "
                                "experiments/train_planner.py (docs/PLANNING.md)")
    blob = serialization.msgpack_restore(path.read_bytes())
    cfg = config_from_dict(json.loads(blob["config"]))
    template = init_params(jax.random.PRNGKey(0), cfg.denoiser)
    params = serialization.from_state_dict(template, checkpoint.cast_floats(blob["params"], np.float32))
    return cfg, params, {k: np.asarray(v) for k, v in blob["norm"].items()}
