"""Shipped expert checkpoints: export a PPO run to `data/checkpoints/<name>/`, load it back.

A checkpoint folder holds `policy.msgpack` (policy params, observation normaliser, PolicyConfig and, from
session 17 on, the value net and its widths, so that training can go on from it: train.expert.init_from) and
`manifest.json` (expert kind, observation/action layout versions, training clips, PPO updates and
env steps, metrics, date, card; `trained` says whether PPO ran at all), `curve.png` (the learning
curve of the run) and `history.json` (that curve's points: a run resumed from a shipped checkpoint, session after
session, carries the history on, so the curve covers every session since the history began). `load_expert`
refuses a folder whose layout versions differ from this code's.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import jax
import numpy as np
from flax import serialization

from hoijax.atomic import write_bytes
from hoijax.experts.policy import MCPConfig, Normalizer, PolicyConfig, config_from_dict, init_any

#: Bump when an observation or action layout changes: old checkpoints then fail to load, loudly.
LAYOUT = {"full_body": {"obs": "phc-v6-heading-22bodies/1", "action": "63-body-pd-targets/1"},
          "hoi": {"obs": "intermimic-3198/1", "action": "153-pd-targets/1"}}
CHECKPOINTS = Path(__file__).resolve().parents[2] / "data" / "checkpoints"


def expert_family(kind: str) -> str:
    """'full_body' or 'hoi' from a run's expert kind ('full_body', 'hoi_largetable', ...)."""
    fam = "hoi" if kind.startswith("hoi") else kind
    if fam not in LAYOUT:
        raise ValueError(f"unknown expert kind {kind!r}; expected full_body or hoi_<object>")
    return fam


def plot_curve(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    x = [r["env_steps"] / 1e6 for r in rows]
    for key, a in (("reward", ax[0]), ("done_frac", ax[1])):
        ys = [r.get(key, np.nan) for r in rows]
        a.plot(x, ys, lw=1)
        a.set_xlabel("env steps (M)")
        a.set_ylabel(key)
        a.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_bytes(path, buf.getvalue())


HISTORY_FILE = "history.json"  # the learning curve of the whole run, across the sessions that resumed it
HISTORY_BIN = 10  # PPO updates per history point


def history_points(rows: list[dict], every: int = HISTORY_BIN) -> list[dict]:
    """A run log's curve points: reward and done_frac averaged over each `every` updates, at the bin's last
    update and env-step count."""
    rows = [r for r in rows if "update" in r and "env_steps" in r]
    out = []
    for i in range(0, len(rows), every):
        b = rows[i:i + every]
        out.append({"update": int(b[-1]["update"]), "env_steps": int(b[-1]["env_steps"]),
                    **{k: round(float(np.mean([r[k] for r in b if k in r])), 6)
                       for k in ("reward", "done_frac") if any(k in r for r in b)}})
    return out


def prior_history(start: dict) -> list[dict]:
    """The history of the shipped checkpoint a run started from (manifest `init_from`), up to the step count
    the run took over at; so exporting into that same folder again adds nothing twice."""
    path = Path(start["path"]) / HISTORY_FILE if start.get("path") else None
    if path is None or not path.exists():
        return []
    steps = int(start.get("env_steps") or 0)
    return [h for h in json.loads(path.read_text())["points"] if h["env_steps"] <= steps]


def _with_rate(rows: list[dict], start_steps: int = 0) -> list[dict]:
    """Log rows with the env steps each update simulated (the difference of the running count, which
    stood at start_steps before the first row: a run started from a shipped checkpoint counts on from it)."""
    out, prev = [], start_steps
    for r in rows:
        n = r["env_steps"] - prev
        prev = r["env_steps"]
        if n > 0 and r.get("steps_per_s", 0) > 0:
            out.append({**r, "env_steps_per_update": n})
    return out


def export_expert(run_dir: Path, out_dir: Path, card: str, metrics: dict | None = None,
                  store_dtype: str = "float16", primitive_dirs: list[Path] | None = None) -> Path:
    """Write the shippable policy of a run (its `weights` or `ppo` checkpoint; MLP weights stored as
    `store_dtype`, the normaliser as float32) with manifest and curve. An MCP composite's primitives are stored
    in it, or, given `primitive_dirs` (their shipped folders, checked to hold the run's very primitives), named
    by relative path and sha256 instead (`primitive_refs`), so the repository holds no weights twice."""
    from hoijax.train import checkpoint

    run_dir, out_dir = Path(run_dir), Path(out_dir)
    name = "weights" if checkpoint.exists(run_dir, "weights") else "ppo"
    if not checkpoint.exists(run_dir, name):
        raise FileNotFoundError(f"{run_dir} holds no expert checkpoint (weights.index.json or ppo.index.json)")
    meta = json.loads((run_dir / f"{name}.index.json").read_text())["meta"]
    pcfg = config_from_dict(meta["policy"])
    policy, norm = init_any(jax.random.PRNGKey(0), pcfg)
    value_hidden = meta.get("config", {}).get("ppo", {}).get("value_hidden")
    template = {"policy": policy, "norm": norm, "updates": np.zeros((), np.int32),
                "env_steps": np.zeros((), np.float32)}
    if value_hidden is not None:
        template["value"] = _value_template(value_hidden, pcfg.obs_size)
    tree, _ = checkpoint.restore(run_dir, name, template)
    kind = meta["expert"]
    rows = [json.loads(x) for x in (run_dir / "log.jsonl").read_text().splitlines() if x.strip()] \
        if (run_dir / "log.jsonl").exists() else []
    policy_sd = serialization.to_state_dict(jax.device_get(tree["policy"]))
    # an MCP composite's primitive normalisers stay float32 like the policy's own (a variance 1e-6: 0 in float16)
    prim_norm = policy_sd.pop("primitive_norm", None)
    blob = {"norm": {k: np.asarray(getattr(tree["norm"], k)) for k in ("mean", "var", "count")},
            "config": json.dumps(dataclasses.asdict(pcfg))}
    refs = None
    if primitive_dirs is not None:
        refs = primitive_refs(policy_sd, prim_norm, pcfg, [Path(d) for d in primitive_dirs], out_dir,
                              np.dtype(store_dtype))
        policy_sd.pop("primitives")
    elif prim_norm is not None:
        blob["primitive_norm"] = checkpoint.cast_floats(prim_norm, np.float32)
    blob["policy"] = checkpoint.cast_floats(policy_sd, np.dtype(store_dtype))
    if value_hidden is not None:
        blob["value"] = checkpoint.cast_floats(serialization.to_state_dict(jax.device_get(tree["value"])),
                                               np.dtype(store_dtype))
        blob["value_hidden"] = json.dumps(list(value_hidden))
    write_bytes(out_dir / "policy.msgpack", serialization.msgpack_serialize(blob))
    updates, env_steps = int(tree["updates"]), int(tree["env_steps"])
    start = meta.get("init_from") or {}  # the shipped run this one started from: its steps and wall time
    history = prior_history(start) + history_points(rows)  # read before this export writes its own history
    if rows:
        title = f"{kind}: {updates} PPO updates, {env_steps / 1e6:.1f} M steps ({card})"
        plot_curve(history, out_dir / "curve.png", title)
        write_bytes(out_dir / HISTORY_FILE, json.dumps({"bin_updates": HISTORY_BIN, "points": history}).encode())
    rated = _with_rate(rows, int(start.get("env_steps") or 0))
    wall = sum(r["env_steps_per_update"] / r["steps_per_s"] for r in rated)
    wall += float(start.get("train_wall_s") or 0.0)
    # a run that started from a shipped policy and held it (PPOConfig.policy_frozen_until) while its value fitted
    frozen = int(meta.get("config", {}).get("ppo", {}).get("policy_frozen_until", 0))
    warmup = int(meta.get("config", {}).get("value_warmup", 0))
    policy_updates = updates if updates > frozen else max(frozen - warmup, 0)
    manifest = {"expert": kind, "layout": LAYOUT[expert_family(kind)], "policy": dataclasses.asdict(pcfg),
                "trained": updates > 0, "ppo_updates": updates, "env_steps": env_steps,
                "policy_updates": policy_updates,  # the update the policy last changed at (< ppo_updates: held)
                "train_wall_s": round(float(wall), 1),
                "clips": meta.get("clips", []), "run_config": meta.get("config", {}),
                "init_from": meta.get("init_from"),
                # an MCP composite's frozen primitives: where they came from and what they cost
                **({"primitives": meta["primitives"]} if meta.get("primitives") else {}),
                **({"primitive_refs": refs} if refs is not None else {}),
                "metrics": metrics or {}, "date": time.strftime("%Y-%m-%d"), "card": card,
                "stored_dtype": str(np.dtype(store_dtype)),
                "action": meta.get("config", {}).get("action", "absolute")}
    if (run_dir / "clip_sampling.json").exists():  # a failure-sampling run's per-clip hazards, to go on from
        write_bytes(out_dir / "clip_sampling.json", (run_dir / "clip_sampling.json").read_bytes())
    write_bytes(out_dir / "manifest.json", json.dumps(manifest, indent=1).encode())
    return out_dir


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def primitive_refs(policy_sd: dict, prim_norm: dict | None, pcfg, dirs: list[Path], out_dir: Path,
                   store_dtype) -> list[dict]:
    """[{path (relative to out_dir), sha256 of its policy.msgpack}] of the shipped primitive folders `dirs`,
    after checking that they hold the composite's primitives, in order, as stored (`store_dtype`)."""
    import os

    if not isinstance(pcfg, MCPConfig):
        raise ValueError("primitive folders were given, but the run's policy is not an MCP composite")
    if len(dirs) != pcfg.num_primitives:
        raise ValueError(f"{len(dirs)} primitive folders for a composite of {pcfg.num_primitives} primitives")
    refs = []
    for i, d in enumerate(dirs):
        _, params, norm, _ = load_expert(d)
        want = jax.tree.map(lambda x: np.asarray(x)[i], policy_sd["primitives"])  # noqa: B023
        got = serialization.to_state_dict(params["mlp"])
        same = jax.tree.map(lambda a, b: np.array_equal(np.asarray(a, store_dtype), np.asarray(b, store_dtype)),
                            want, got)
        norm_same = prim_norm is None or all(np.array_equal(np.asarray(prim_norm[k])[i], np.asarray(
            getattr(norm, k), np.float32)) for k in ("mean", "var"))
        if not all(jax.tree.leaves(same)) or not norm_same:
            raise ValueError(f"primitive {i}: {d} does not hold the composite's primitive {i}")
        refs.append({"path": os.path.relpath(Path(d).resolve(), Path(out_dir).resolve()),
                     "sha256": _sha256(Path(d) / "policy.msgpack")})
    return refs


def stack_primitives(loaded: list[tuple]) -> tuple[dict, Normalizer]:
    """(MLP params, normaliser) of shipped primitives (`load_expert` results) stacked on a leading (P,) axis, as
    an MCP composite holds them (float32; each primitive keeps its own normaliser)."""
    from hoijax.experts.policy import stack_normalizers

    mlp = jax.tree.map(lambda *xs: np.stack([np.asarray(x, np.float32) for x in xs]),
                       *[got[1]["mlp"] for got in loaded])
    return mlp, stack_normalizers([got[2] for got in loaded])


def _referenced_primitives(path: Path, refs: list[dict]) -> tuple[dict, dict]:
    """(primitives' stacked MLP params, their stacked normaliser) as state dicts, from the folders a composite
    names (`primitive_refs`), each checked against its recorded sha256."""
    loaded = []
    for r in refs:
        d = (path / r["path"]).resolve()
        if not (d / "policy.msgpack").exists():
            raise FileNotFoundError(f"{path}: its primitive {r['path']} ({d}) is missing")
        if _sha256(d / "policy.msgpack") != r["sha256"]:
            raise ValueError(f"{path}: its primitive {d} differs from the one it was trained with (sha256)")
        loaded.append(load_expert(d))
    mlp, norm = stack_primitives(loaded)
    return serialization.to_state_dict(mlp), serialization.to_state_dict(norm)


def _value_template(value_hidden, obs_size: int) -> dict:
    from hoijax.train.ppo import PPOConfig, init_value

    return init_value(jax.random.PRNGKey(0), PPOConfig(value_hidden=tuple(value_hidden)), obs_size)


def default_checkpoint(expert: str, object_name: str | None = None, root: Path | None = None) -> Path:
    """The shipped folder of an expert: `expert_<name>` (a GPU run) if present, else `expert_<name>_cpu`."""
    if expert not in LAYOUT:
        raise ValueError(f"unknown expert {expert!r}; expected full_body or hoi")
    if expert == "hoi" and not object_name:
        raise ValueError("the hoi expert's default checkpoint needs an object name")
    root = CHECKPOINTS if root is None else Path(root)
    name = "expert_full_body" if expert == "full_body" else f"expert_hoi_{object_name}"
    for path in (root / name, root / f"{name}_cpu"):
        if (path / "policy.msgpack").exists():
            return path
    raise FileNotFoundError(f"no trained {expert!r} expert is shipped yet "
                            f"({root}/{name}[_cpu] has no policy.msgpack)")


def load_value(path: Path) -> tuple[tuple[int, ...], dict] | None:
    """(widths, params) of the value net a shipped checkpoint holds (float32), or None for one exported
    without it (before session 17)."""
    from hoijax.train.checkpoint import cast_floats

    blob = serialization.msgpack_restore((Path(path) / "policy.msgpack").read_bytes())
    if "value" not in blob:
        return None
    widths = tuple(json.loads(blob["value_hidden"]))
    obs_size = json.loads(blob["config"])["obs_size"]
    template = _value_template(widths, obs_size)
    return widths, serialization.from_state_dict(template, cast_floats(blob["value"], np.float32))


def load_expert(path: Path) -> tuple[PolicyConfig | MCPConfig, dict, Normalizer, dict]:
    """(policy config, policy params, normaliser, manifest) of a shipped checkpoint folder: a Gaussian MLP
    (PolicyConfig) or an MCP composite of frozen primitives (MCPConfig; its env action: policy.env_action)."""
    path = Path(path)
    if not (path / "policy.msgpack").exists():
        raise FileNotFoundError(f"no expert checkpoint at {path} (policy.msgpack missing)")
    manifest = json.loads((path / "manifest.json").read_text())
    fam = expert_family(manifest["expert"])
    if manifest["layout"] != LAYOUT[fam]:
        raise ValueError(f"{path}: layout {manifest['layout']} differs from this code's {LAYOUT[fam]}")
    blob = serialization.msgpack_restore((path / "policy.msgpack").read_bytes())
    pcfg = config_from_dict(json.loads(blob["config"]))
    template, _ = init_any(jax.random.PRNGKey(0), pcfg)
    from hoijax.train.checkpoint import cast_floats

    policy_sd = cast_floats(blob["policy"], np.float32)
    if "primitive_refs" in manifest:  # a composite that names its primitives' folders (export's primitive_dirs)
        refs = manifest["primitive_refs"]
        policy_sd["primitives"], policy_sd["primitive_norm"] = _referenced_primitives(path, refs)
    elif "primitive_norm" in blob:
        policy_sd["primitive_norm"] = blob["primitive_norm"]
    policy = serialization.from_state_dict(template, policy_sd)
    n = blob["norm"]
    return pcfg, policy, Normalizer(np.asarray(n["mean"]), np.asarray(n["var"]), np.asarray(n["count"])), manifest
