"""Train (or resume) the planner's denoiser; optionally export the shippable checkpoint.

    # on this machine: build the corpus and a training pack with its sentence embeddings
    python experiments/train_planner.py pack --out .devcarry/planner/corpus.npz
    # the full-body expert's clips alone (gpu_session.sh FULL_CORPUS: 5.9 MiB where the whole pack is 17 MiB)
    python experiments/train_planner.py pack --corpus .devcarry/planner/corpus.npz \
        --out .devcarry/planner_full/corpus.npz \
        --clips deepmimic_run,deepmimic_jump,kick,dance,jump,dataset-1_run,largetable
    # anywhere (GPU: JAX_PLATFORMS=cuda), resumable: run again with the same --run-dir to continue
    python experiments/train_planner.py train --corpus .devcarry/planner/corpus.npz --run-dir runs/planner \
        --minutes 8 --steps 200000
    python experiments/train_planner.py export --run-dir runs/planner --out data/checkpoints/planner --card "H100"
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np


def _card() -> str:
    import subprocess

    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True,
                             text=True, timeout=20).stdout.strip()
        return out or f"cpu ({os.cpu_count()} cores)"
    except (OSError, subprocess.SubprocessError):
        return f"cpu ({os.cpu_count()} cores)"


def keep_clips(d: dict, parts: list[str]) -> dict:
    """The corpus arrays `d` cut to the clips whose names contain one of `parts`, texts renumbered."""
    keep = [i for i, n in enumerate(map(str, d["names"])) if any(p in n for p in parts)]
    if not keep:
        raise ValueError(f"no corpus clip name contains any of {parts}")
    lens = d["clip_len"][keep]
    texts = sorted(set(d["text_id"][keep].tolist()))
    out = {k: v for k, v in d.items() if k != "text_emb"}
    frames = [d["feats"][d["clip_start"][i]:d["clip_start"][i] + d["clip_len"][i]] for i in keep]
    out.update(feats=np.concatenate(frames),
               clip_start=np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(d["clip_start"].dtype), clip_len=lens,
               text_id=np.searchsorted(texts, d["text_id"][keep]).astype(d["text_id"].dtype),
               texts=d["texts"][texts], names=d["names"][keep], source=d["source"][keep])
    return out


def pack(out: Path, corpus: Path | None, clips: list[str] | None = None) -> None:
    from hoijax.atomic import savez
    from hoijax.planning.corpus import CORPUS, build_corpus
    from hoijax.planning.text import EmbeddingCache, load_text_encoder

    path = corpus or CORPUS
    if not path.exists():
        build_corpus(path)
    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    if clips:
        d = keep_clips(d, clips)
    d["text_emb"] = EmbeddingCache(load_text_encoder())(list(map(str, d["texts"]))).astype(np.float32)
    d["feats"] = d["feats"].astype(np.float16)  # halves the pack (GPU carry limit); load_corpus casts back
    savez(out, **d)
    n_clips, n_frames = len(d["clip_len"]), int(d["clip_len"].sum())
    print(f"packed {n_clips} clips, {n_frames} frames, {len(d['texts'])} texts -> {out} "
          f"({out.stat().st_size / 2**20:.1f} MiB)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("pack")
    a.add_argument("--out", type=Path, required=True)
    a.add_argument("--corpus", type=Path, default=None, help="a corpus or pack to read (default: built)")
    a.add_argument("--clips", default=None,
                   help="comma-separated name parts: pack only the clips whose names contain one (e.g. the "
                        "full-body run's FULL_CLIPS, for gpu_session.sh's FULL_CORPUS)")
    t = sub.add_parser("train")
    t.add_argument("--corpus", type=Path, required=True)
    t.add_argument("--run-dir", type=Path, required=True)
    t.add_argument("--steps", type=int, default=200_000)
    t.add_argument("--minutes", type=float, default=None)
    t.add_argument("--batch", type=int, default=None)
    t.add_argument("--ckpt-every", type=int, default=2000)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--size", choices=["default", "small"], default="default",
                   help="small: latent 128, 3 layers, ff 512 (a CPU-trainable planner)")
    t.add_argument("--constraint-prob", type=float, default=None,
                   help="share of windows trained under the sampling constraint (PlannerConfig.constraint_prob)")
    t.add_argument("--cond-every-frame", action="store_true", default=None,
                   help="also add the condition token to every frame token (DenoiserConfig.cond_every_frame)")
    t.add_argument("--init-from", type=Path, default=None,
                   help="start a new run from a shipped planner checkpoint (its size, weights and normaliser)")
    e = sub.add_parser("export")
    e.add_argument("--run-dir", type=Path, required=True)
    e.add_argument("--out", type=Path, required=True)
    e.add_argument("--card", default=None)
    args = p.parse_args(argv)
    if args.cmd == "pack":
        pack(args.out, args.corpus, args.clips.split(",") if args.clips else None)
        return 0
    import dataclasses

    from hoijax.compile_cache import enable_compilation_cache
    from hoijax.planning import train as TR

    enable_compilation_cache()

    if args.cmd == "train":
        cfg = TR.PlannerConfig()
        if args.size == "small":
            cfg = dataclasses.replace(cfg, denoiser=dataclasses.replace(cfg.denoiser, latent_dim=128, num_layers=3,
                                                                        ff_size=512), batch_size=32)
        if args.batch:
            cfg = dataclasses.replace(cfg, batch_size=args.batch)
        if args.constraint_prob is not None:
            cfg = dataclasses.replace(cfg, constraint_prob=args.constraint_prob)
        if args.cond_every_frame:
            cfg = dataclasses.replace(cfg, denoiser=dataclasses.replace(cfg.denoiser, cond_every_frame=True))
        if (args.run_dir / "config.json").exists():  # a resumed run keeps its own config
            import json

            cfg = TR.config_from_dict(json.loads((args.run_dir / "config.json").read_text()))
        elif args.init_from:
            cfg = TR.start_from_checkpoint(args.run_dir, args.init_from, args.seed, args.constraint_prob,
                                          args.cond_every_frame)
        TR.train(args.run_dir, args.corpus, None, cfg, steps=args.steps, minutes=args.minutes, seed=args.seed,
                 ckpt_every=args.ckpt_every, log=lambda m: print(m, flush=True))
        return 0
    TR.export_checkpoint(args.run_dir, args.out, args.card or _card())
    print(f"exported {args.run_dir} -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
