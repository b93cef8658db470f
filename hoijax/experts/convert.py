"""Converters from rl_games `.pth` checkpoints (PHC, InterMimic) to hoijax's expert pytrees (policy.py).

Key layouts read (torch Linear weights are (out, in); Flax kernels are (in, out)):
- actor: `model` state dict with `a2c_network.actor_mlp.{i}.weight|bias` (Linear layers at the Sequential
  indices, activations between), `a2c_network.mu.weight|bias`, `a2c_network.sigma` (fixed log-std) and the
  normaliser `running_mean_std.running_mean|running_var|count`, either inside `model` (rl_games) or as a
  top-level `running_mean_std` dict (PHC's agents). Critic, value and AMP-discriminator keys are ignored.
- PHC+ (MCP): the composer checkpoint's `a2c_network.composer.{i}.*` MLP (outputs one weight per primitive)
  and its normaliser; the primitives either as one PNN checkpoint (`a2c_network.pnn.actors.{p}.{i}.*`, last
  Linear the action head, no lateral `pnn.u.*` connections) or as a list of actor checkpoints
  (`actor_mlp` + `mu` each), with the primitives' own normaliser.
"""

from __future__ import annotations

import re
from pathlib import Path

import jax.numpy as jp
import numpy as np

from hoijax.experts.policy import Normalizer, stack_normalizers

IGNORED_PREFIXES = ("a2c_network.critic_mlp.", "a2c_network.value.", "a2c_network.critic_cnn.",
                    "a2c_network.actor_cnn.", "value_mean_std.", "a2c_network._disc_", "a2c_network.disc_")
_RMS = "running_mean_std."


def load_torch_checkpoint(path: str | Path) -> dict:
    """Read a `.pth` on CPU into nested dicts of numpy arrays (torch is needed only here)."""
    import torch

    ck = torch.load(str(path), map_location="cpu", weights_only=False)
    return _to_numpy(ck)


def _to_numpy(x):
    if isinstance(x, dict):
        return {k: _to_numpy(v) for k, v in x.items()}
    if hasattr(x, "detach"):
        return x.detach().cpu().numpy()
    return x


def _model(ck: dict) -> dict:
    sd = ck.get("model", ck) if isinstance(ck, dict) else None
    if not isinstance(sd, dict):
        raise ValueError(f"checkpoint must be a dict with a 'model' state dict, got {type(ck).__name__}")
    return {k: np.asarray(v) for k, v in sd.items() if not isinstance(v, dict)}


def _normalizer(ck: dict, sd: dict, size: int) -> Normalizer:
    if any(k.startswith(_RMS) for k in sd):
        stats = {k[len(_RMS):]: sd[k] for k in sd if k.startswith(_RMS)}
    elif isinstance(ck.get("running_mean_std"), dict):
        stats = {k: np.asarray(v) for k, v in ck["running_mean_std"].items()}
    else:
        raise ValueError("checkpoint has no running_mean_std (model keys or top-level dict)")
    for k in ("running_mean", "running_var", "count"):
        if k not in stats:
            raise ValueError(f"running_mean_std lacks '{k}' (has {sorted(stats)})")
    mean, var = stats["running_mean"], stats["running_var"]
    if mean.shape != (size,) or var.shape != (size,):
        raise ValueError(f"running_mean_std shapes {mean.shape}/{var.shape} != observation size ({size},)")
    return Normalizer(jp.asarray(mean, jp.float32), jp.asarray(var, jp.float32),
                      jp.asarray(np.reshape(stats["count"], ()), jp.float32))


def _linear_stack(sd: dict, prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """The Linear layers under `prefix.{i}` in index order, shape-checked as a chain."""
    pat = re.compile(re.escape(prefix) + r"\.(\d+)\.(weight|bias)$")
    idx: dict[int, dict[str, np.ndarray]] = {}
    for k, v in sd.items():
        m = pat.match(k)
        if m:
            idx.setdefault(int(m.group(1)), {})[m.group(2)] = v
    if not idx:
        raise ValueError(f"no layers '{prefix}.{{i}}.weight' in the state dict")
    layers = []
    for i in sorted(idx):
        wb = idx[i]
        if set(wb) != {"weight", "bias"}:
            raise ValueError(f"'{prefix}.{i}' has {sorted(wb)}, needs weight and bias")
        if wb["weight"].ndim != 2:
            raise ValueError(f"'{prefix}.{i}.weight' has shape {wb['weight'].shape}: only Linear layers "
                             "are supported (no layer/batch norm)")
        layers.append((wb["weight"], wb["bias"]))
    return layers


def _check_chain(layers, name: str, in_size: int | None = None):
    prev = in_size
    for j, (w, b) in enumerate(layers):
        if b.shape != (w.shape[0],):
            raise ValueError(f"{name} layer {j}: bias {b.shape} does not match weight {w.shape}")
        if prev is not None and w.shape[1] != prev:
            raise ValueError(f"{name} layer {j}: input {w.shape[1]} != previous output {prev}")
        prev = w.shape[0]


def _dense(w, b) -> dict:
    return {"kernel": jp.asarray(w.T, jp.float32), "bias": jp.asarray(b, jp.float32)}


def _mlp(layers) -> dict:
    out = {f"hidden_{j}": _dense(w, b) for j, (w, b) in enumerate(layers[:-1])}
    out["mu"] = _dense(*layers[-1])
    return out


def _check_known(sd: dict, used_prefixes: tuple[str, ...]):
    for k in sd:
        if not (k.startswith(used_prefixes) or k.startswith(IGNORED_PREFIXES) or k.startswith(_RMS)):
            raise ValueError(f"unknown checkpoint key '{k}'")


def convert_actor(ck: dict) -> tuple[dict, Normalizer]:
    """rl_games actor (actor_mlp + mu + sigma + running_mean_std) -> (policy params, normaliser)."""
    sd = _model(ck)
    _check_known(sd, ("a2c_network.actor_mlp.", "a2c_network.mu.", "a2c_network.sigma"))
    for k in ("a2c_network.mu.weight", "a2c_network.mu.bias", "a2c_network.sigma"):
        if k not in sd:
            raise ValueError(f"missing checkpoint key '{k}'")
    mu = (sd["a2c_network.mu.weight"], sd["a2c_network.mu.bias"])
    layers = _linear_stack(sd, "a2c_network.actor_mlp") + [mu]
    _check_chain(layers, "actor")
    sigma = sd["a2c_network.sigma"]
    if sigma.shape != (layers[-1][0].shape[0],):
        raise ValueError(f"a2c_network.sigma shape {sigma.shape} != action size ({layers[-1][0].shape[0]},)")
    params = {"mlp": _mlp(layers), "log_std": jp.asarray(sigma, jp.float32)}
    return params, _normalizer(ck, sd, layers[0][0].shape[1])


def _pnn_primitives(ck: dict) -> list[list]:
    sd = _model(ck)
    if any(k.startswith("a2c_network.pnn.u.") for k in sd):
        raise ValueError("PNN lateral connections (a2c_network.pnn.u.*) are not supported")
    _check_known(sd, ("a2c_network.pnn.actors.", "a2c_network.actor_mlp.", "a2c_network.mu.", "a2c_network.sigma"))
    cols = sorted({int(m.group(1)) for k in sd if (m := re.match(r"a2c_network\.pnn\.actors\.(\d+)\.", k))})
    if not cols:
        raise ValueError("no 'a2c_network.pnn.actors.{p}' keys in the primitives checkpoint")
    return [_linear_stack(sd, f"a2c_network.pnn.actors.{p}") for p in cols]


def convert_mcp(composer_ck: dict, primitives_ck: dict | list[dict]) -> tuple[dict, Normalizer]:
    """PHC+ composer + primitives (one PNN checkpoint or a list of actor checkpoints) -> (mcp params, norm)."""
    sd = _model(composer_ck)
    _check_known(sd, ("a2c_network.composer.", "a2c_network.actor_mlp.", "a2c_network.mu.", "a2c_network.sigma"))
    comp = _linear_stack(sd, "a2c_network.composer")
    _check_chain(comp, "composer")
    obs_size, n_prim = comp[0][0].shape[1], comp[-1][0].shape[0]
    if isinstance(primitives_ck, list | tuple):
        prims, norm_src = [], primitives_ck[0]
        for j, p in enumerate(primitives_ck):
            psd = _model(p)
            _check_known(psd, ("a2c_network.actor_mlp.", "a2c_network.mu.", "a2c_network.sigma"))
            if "a2c_network.mu.weight" not in psd:
                raise ValueError(f"primitive {j}: missing checkpoint key 'a2c_network.mu.weight'")
            prims.append(_linear_stack(psd, "a2c_network.actor_mlp")
                         + [(psd["a2c_network.mu.weight"], psd["a2c_network.mu.bias"])])
    else:
        prims, norm_src = _pnn_primitives(primitives_ck), primitives_ck
    if len(prims) != n_prim:
        raise ValueError(f"composer outputs {n_prim} weights but {len(prims)} primitives were given")
    shapes = [[w.shape for w, _ in p] for p in prims]
    for j, p in enumerate(prims):
        _check_chain(p, f"primitive {j}", obs_size)
        if shapes[j] != shapes[0]:
            raise ValueError(f"primitive {j} layer shapes {shapes[j]} differ from primitive 0's {shapes[0]}")
    stacked = [(np.stack([p[i][0] for p in prims]), np.stack([p[i][1] for p in prims]))
               for i in range(len(prims[0]))]
    prim_tree = {f"hidden_{j}": {"kernel": jp.asarray(np.swapaxes(w, 1, 2), jp.float32),
                                 "bias": jp.asarray(b, jp.float32)} for j, (w, b) in enumerate(stacked[:-1])}
    w, b = stacked[-1]
    prim_tree["mu"] = {"kernel": jp.asarray(np.swapaxes(w, 1, 2), jp.float32), "bias": jp.asarray(b, jp.float32)}
    sigma = sd.get("a2c_network.sigma", np.full((n_prim,), -2.9, np.float32))
    if sigma.shape != (n_prim,):
        raise ValueError(f"composer a2c_network.sigma shape {sigma.shape} != ({n_prim},)")
    params = {"primitives": prim_tree, "composer": _mlp(comp), "log_std": jp.asarray(sigma, jp.float32),
              # PHC+'s primitives share the first checkpoint's normaliser; ours keep one each (policy.apply_mcp)
              "primitive_norm": stack_normalizers([_normalizer(norm_src, _model(norm_src), obs_size)] * n_prim)}
    return params, _normalizer(composer_ck, sd, obs_size)
