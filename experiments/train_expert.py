"""Train (or resume) an expert with PPO (see hoijax/train/expert.py).

Full-body expert (PHC role), on the corpus pack:
    python experiments/train_expert.py --corpus .devcarry/planner/corpus.npz --run-dir runs/expert_full \
        --envs 4096 --minutes 8          # GPU (JAX_PLATFORMS=cuda); run again with the same --run-dir to resume
HOI expert (InterMimic role), one object; write its clip pack where the data is, then train anywhere:
    python experiments/train_expert.py pack-hoi --object largetable --out .devcarry/expert/hoi_largetable.npz
    python experiments/train_expert.py --expert hoi --object largetable \
        --pack .devcarry/expert/hoi_largetable.npz --run-dir runs/expert_hoi_largetable --envs 4096 --minutes 8
CPU training (no accelerator): MuJoCo C steps the envs, the rest stays jitted JAX:
    python experiments/train_expert.py --corpus .devcarry/planner/corpus.npz --run-dir runs/expert_full_cpu \
        --physics host --envs 64 --reset-pool 64 --clips deepmimic_run,deepmimic_jump --action residual
Ship a run (policy, manifest, learning curve; --metrics: eval-expert --json output to record):
    python experiments/train_expert.py export --run-dir runs/expert_full_cpu \
        --out data/checkpoints/expert_full_body_cpu --card "2-core CPU, MuJoCo C" --metrics eval.json
CPU smoke: add --envs 2 --horizon 4 --updates 1 (--envs 1 for the HOI expert: on XLA:CPU, jax 0.10.2, a
vmapped batch of two or more 153-DoF models deadlocks; the rigid-hands model does not).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path


def _pack_hoi(argv) -> int:
    p = argparse.ArgumentParser(prog="train_expert.py pack-hoi")
    p.add_argument("--object", required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--split", default="train", choices=["train", "holdout"])
    a = p.parse_args(argv)
    from hoijax.data.clip import save_clip_pack
    from hoijax.train.expert import hoi_clips

    clips = hoi_clips(a.object, split=a.split)
    save_clip_pack(a.out, clips)
    print(f"{a.out}: {len(clips)} clips, {sum(c.num_frames for c in clips)} frames: {[c.name for c in clips]}")
    return 0


def _export(argv) -> int:
    p = argparse.ArgumentParser(prog="train_expert.py export")
    p.add_argument("--run-dir", type=Path, required=True)
    p.add_argument("--out", type=Path, required=True, help="e.g. data/checkpoints/expert_full_body")
    p.add_argument("--card", required=True, help="the machine that trained it, e.g. '2-core CPU (MuJoCo C)'")
    p.add_argument("--metrics", type=Path, default=None, help="a JSON file of eval-expert results to record")
    p.add_argument("--primitive-dirs", default=None,
                   help="a composite's shipped primitive folders, comma-separated, in order: the export names "
                        "them (relative path, sha256) instead of storing their weights again")
    a = p.parse_args(argv)
    import json

    from hoijax.experts.shipped import export_expert

    metrics = json.loads(a.metrics.read_text()) if a.metrics else None
    dirs = [Path(d) for d in a.primitive_dirs.split(",")] if a.primitive_dirs else None
    print(export_expert(a.run_dir, a.out, a.card, metrics, primitive_dirs=dirs))
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "pack-hoi":
        return _pack_hoi(argv[1:])
    if argv and argv[0] == "export":
        return _export(argv[1:])
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--expert", choices=["full_body", "hoi"], default="full_body")
    p.add_argument("--corpus", type=Path, default=None, help="planner corpus pack (full_body)")
    p.add_argument("--pack", type=Path, default=None, help="HOI clip pack from `pack-hoi` (hoi)")
    p.add_argument("--object", default="largetable", help="the HOI expert's object (hoi)")
    p.add_argument("--run-dir", type=Path, required=True)
    p.add_argument("--envs", type=int, default=4096)
    p.add_argument("--horizon", type=int, default=32)
    p.add_argument("--minibatches", type=int, default=4)
    p.add_argument("--updates", type=int, default=None,
                   help="a ceiling on the run's update count (a run from --init-from starts at that "
                        "checkpoint's; default: none, --minutes or a STOP file in the run dir ends a segment)")
    p.add_argument("--minutes", type=float, default=None)
    p.add_argument("--lr", type=float, default=None, help="Adam learning rate (default PPOConfig's, 2e-5)")
    p.add_argument("--hands", choices=["rigid", "articulated"], default=None,
                   help="default: rigid for full_body, articulated for hoi")
    p.add_argument("--ckpt-every", type=int, default=20)
    p.add_argument("--action", choices=["absolute", "residual"], default="absolute",
                   help="PD targets: offset + scale * a (PHC/InterMimic) or the led reference + a")
    p.add_argument("--physics", choices=["mjx", "warp", "host"], default="mjx",
                   help="mjx: MJX's JAX physics; warp: MJX's MuJoCo Warp physics (warp-lang; the fastest on a "
                        "GPU, docs/BENCHMARKS.md); host: MuJoCo C on the CPU behind a callback (no accelerator)")
    p.add_argument("--threads", type=int, default=None, help="host physics worker threads (default: all cores)")
    p.add_argument("--reset-pool", type=int, default=0, help="start states drawn once per rollout (0: every step)")
    p.add_argument("--kl-threshold", type=float, default=None,
                   help="rl_games' KL-adaptive learning rate around this KL (default: the constant --lr)")
    p.add_argument("--failure-sampling", type=float, default=0.0,
                   help="share of clip draws by per-clip failure rate (PHC's hard negative mining; 0: off)")
    p.add_argument("--time-sampling", type=float, default=0.0,
                   help="share of each clip's start times drawn by its per-bin failure rates (0: uniform times)")
    p.add_argument("--time-bin", type=float, default=0.5, help="start-time bin width (s) of --time-sampling")
    p.add_argument("--init-from", type=Path, default=None,
                   help="a shipped checkpoint folder to start a run dir without a checkpoint from")
    p.add_argument("--value-warmup", type=int, default=50,
                   help="updates that fit only the value net when --init-from holds none of these widths")
    p.add_argument("--refit-value", action="store_true",
                   help="hold the policy --value-warmup updates after --init-from even when its value net fits, "
                        "which then refits (after a change of its targets, e.g. --truncation-value)")
    p.add_argument("--truncation-value", choices=["state", "next"], default="state",
                   help="the V a truncated episode is bootstrapped from: state, V(s_t) (rl_games); next, V(s') "
                        "(before session 30; it diverged, hoijax/train/ppo.py)")
    p.add_argument("--first-frame", type=float, default=0.0,
                   help="share of starts at a clip's first frame (the rest: uniform in time; 0: all uniform)")
    p.add_argument("--start-noise", default="0,0,0", metavar="ANGLE,ANGLE_VEL,ROOT_VEL",
                   help="std of Gaussian noise on training starts: hinge angles (rad), hinge velocities "
                        "(rad/s), root velocity (m/s) (StartNoise)")
    p.add_argument("--reference-lift", type=float, default=0.0, metavar="M",
                   help="std (m) of a per-episode vertical shift of the reference in training "
                        "(StartNoise.reference_lift; full body only)")
    p.add_argument("--keep-every", type=int, default=0,
                   help="also keep the weights every N updates in <run-dir>/kept/update_<N>/ (0: off)")
    p.add_argument("--matmul-precision", default="default",
                   help="float32 matmul precision on a GPU: JAX's default (TF32 on recent NVIDIA cards) or "
                        "highest (true float32; its cost is unmeasured); no effect on the CPU")
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--hidden", default="1024,1024,512", help="policy MLP widths")
    p.add_argument("--value-hidden", default="1024,512", help="value MLP widths")
    p.add_argument("--primitives", default=None,
                   help="comma-separated shipped full-body checkpoints: train PHC+'s composer over them, frozen "
                        "(--hidden is then the composer's widths; a new run dir starts one-hot on the first)")
    p.add_argument("--composer-log-std", type=float, default=-1.6,
                   help="the composer's exploration log-std, on the primitives' weights")
    p.add_argument("--balance-clips", action="store_true",
                   help="each --clips name part gets an equal share of the clip draws (before failure sampling)")
    p.add_argument("--clips", default=None,
                   help="comma-separated name parts: train on the matching corpus clips only (full body)")
    p.add_argument("--coordinator", default=None, help="host:port of process 0 (multi-process / multi-host runs)")
    p.add_argument("--num-processes", type=int, default=1)
    p.add_argument("--process-id", type=int, default=0)
    a = p.parse_args(argv)
    if a.expert == "full_body" and a.corpus is None:
        p.error("--expert full_body needs --corpus")
    if a.expert == "hoi" and a.pack is None:
        p.error("--expert hoi needs --pack (write one with `pack-hoi`)")
    if a.balance_clips and not a.clips:
        p.error("--balance-clips shares the draws among the --clips name parts: give --clips")
    if a.primitives and a.expert != "full_body":
        p.error(f"--primitives {a.primitives!r}: a composite of primitives is a full-body expert")
    if a.expert == "hoi" and a.clips:
        p.error(f"--clips {a.clips!r} selects full-body corpus clips; an HOI run trains on its whole --pack")
    if a.lr is not None and a.lr <= 0:
        p.error(f"--lr {a.lr}: the learning rate must be positive")
    from hoijax.train.ppo import set_matmul_precision

    try:
        set_matmul_precision(a.matmul_precision)  # before anything compiles
    except ValueError as e:
        p.error(f"--matmul-precision: {e}")
    from hoijax.compile_cache import enable_compilation_cache

    enable_compilation_cache()  # a resumed run loads its compiled step instead of compiling it again
    if a.coordinator:
        import jax

        jax.distributed.initialize(coordinator_address=a.coordinator, num_processes=a.num_processes,
                                   process_id=a.process_id)
    from hoijax.envs.core import StartNoise
    from hoijax.train.expert import ExpertRunConfig, train_full_body, train_hoi
    from hoijax.train.ppo import PPOConfig

    widths = lambda v: tuple(int(x) for x in v.split(","))

    def start_noise() -> StartNoise:  # --start-noise and --reference-lift
        parts = a.start_noise.split(",")
        if len(parts) != 3:
            p.error(f"--start-noise {a.start_noise!r}: expected three numbers ANGLE,ANGLE_VEL,ROOT_VEL")
        try:
            return StartNoise(*(float(x) for x in parts), reference_lift=a.reference_lift)
        except ValueError as e:
            p.error(f"--start-noise / --reference-lift: {e}")

    ppo = dataclasses.replace(PPOConfig(), num_envs=a.envs, horizon=a.horizon, num_minibatches=a.minibatches,
                              num_epochs=a.epochs, reset_pool=a.reset_pool, value_hidden=widths(a.value_hidden),
                              kl_threshold=a.kl_threshold, truncation_value=a.truncation_value,
                              **({"learning_rate": a.lr} if a.lr is not None else {}))
    hands = a.hands or ("rigid" if a.expert == "full_body" else "articulated")
    cfg = ExpertRunConfig(hands=hands, ppo=ppo, ckpt_every=a.ckpt_every, action=a.action, physics=a.physics,
                          threads=a.threads, hidden=widths(a.hidden), failure_sampling=a.failure_sampling,
                          time_sampling=a.time_sampling, time_bin_s=a.time_bin,
                          value_warmup=a.value_warmup, refit_value=a.refit_value, first_frame_prob=a.first_frame,
                          keep_every=a.keep_every,
                          primitives=tuple(x for x in (a.primitives or "").split(",") if x),
                          composer_log_std=a.composer_log_std,
                          start_noise=start_noise())
    include = tuple(a.clips.split(",")) if a.clips else None
    log = lambda m: print(m, flush=True)
    if a.expert == "full_body":
        train_full_body(a.run_dir, a.corpus, cfg, updates=a.updates, minutes=a.minutes, log=log, include=include,
                        init=a.init_from, balance=a.balance_clips)
    else:
        train_hoi(a.run_dir, a.pack, a.object, cfg, updates=a.updates, minutes=a.minutes, log=log,
                  init=a.init_from)
    return 0


if __name__ == "__main__":
    sys.exit(main())
