"""hoijax command line: `hoijax describe [--object NAME] [--json]`."""

from __future__ import annotations

import argparse
import json
import sys


def scene_facts(object_name: str | None, hands: str = "articulated") -> dict:
    """Facts of the compiled scene (humanoid + floor [+ object])."""
    import dataclasses

    import numpy as np

    from hoijax.assets.humanoid import HumanoidConfig
    from hoijax.assets.objects import load_object
    from hoijax.assets.scene import OBJECT_BODY, SceneConfig, build_model

    cfg = dataclasses.replace(SceneConfig(), humanoid=HumanoidConfig(hands=hands))
    obj = load_object(object_name, caps=cfg.hull_caps) if object_name else None
    m = build_model(object_name, cfg, obj)
    humanoid_bodies = [m.body(i).name for i in range(1, m.nbody) if m.body(i).name != OBJECT_BODY]
    facts = {
        "nbody": int(m.nbody), "njnt": int(m.njnt), "nq": int(m.nq), "nv": int(m.nv), "nu": int(m.nu),
        "actuators": int(m.nu), "ngeom": int(m.ngeom),
        "humanoid_mass_kg": round(float(m.body_subtreemass[m.body("Pelvis").id]), 3),
        "total_mass_kg": round(float(m.body_mass.sum()), 3),
        "body_names": humanoid_bodies,
        "timestep_s": float(m.opt.timestep), "control_dt_s": cfg.ctrl_dt, "substeps": cfg.n_substeps,
        "solver": cfg.solver, "iterations": cfg.iterations, "ls_iterations": cfg.ls_iterations,
        "integrator": "implicitfast", "max_contact_points": cfg.max_contact_points,
        "max_geom_pairs": cfg.max_geom_pairs,
    }
    if obj is not None:
        facts["object"] = {
            "name": obj.name, "source": obj.source, "hulls": len(obj.hulls),
            "vertices_per_hull": [int(len(h)) for h in obj.hulls],
            "mass_kg": round(float(m.body(OBJECT_BODY).mass[0]), 3),
            "extents_m": np.round(obj.extents, 3).tolist(),
            "surface_points": int(len(obj.surface_points)),
        }
    return facts


def _describe(args) -> int:
    facts = scene_facts(None if args.object in (None, "none") else args.object, args.hands)
    if args.json:
        print(json.dumps(facts, indent=1))
        return 0
    for k, v in facts.items():
        if k == "body_names":
            print(f"{k}: {len(v)}: {' '.join(v)}")
        elif isinstance(v, dict):
            print(f"{k}:")
            for kk, vv in v.items():
                print(f"  {kk}: {vv}")
        else:
            print(f"{k}: {v}")
    return 0


def _sources() -> dict[str, list[str]]:
    """Clip names per available source under the data root."""
    from hoijax.assets.reference import data_root

    root = data_root()
    out: dict[str, list[str]] = {}
    try:
        from hoijax.data.omomo import clip_names

        out["omomo"] = clip_names()
    except FileNotFoundError:
        pass
    dm = root / "deepmimic"
    if dm.exists():
        out["deepmimic"] = sorted(p.stem.replace("humanoid3d_", "deepmimic_") for p in dm.glob("humanoid3d_*.txt"))
    for src in ("bandai", "bandai2", "cmu"):
        d = root / src
        if d.exists():
            out[src] = sorted(p.stem for p in d.glob("*.bvh"))
    return out


def _eval_clips(args) -> list:
    """eval-expert's clips: from a clip pack (--pack), a corpus pack's split (--corpus), or by name."""
    if args.pack and args.corpus:
        raise ValueError("give --pack or --corpus, not both")
    if args.pack or args.corpus:
        if args.pack:
            from hoijax.data.clip import load_clip_pack

            clips = load_clip_pack(args.pack)
        else:
            from hoijax.train.expert import clips_from_corpus

            clips = clips_from_corpus(args.corpus, split=args.split)
        if args.clips:
            missing = sorted(set(args.clips) - {c.name for c in clips})
            if missing:
                raise ValueError(f"clips {missing} are not in {args.pack or args.corpus}")
            clips = [c for c in clips if c.name in set(args.clips)]
        if args.include:  # the name parts of train_expert.py --clips
            from hoijax.train.expert import clips_named

            clips = clips_named(clips, args.include)
            if not clips:
                raise ValueError(f"no clip of {args.pack or args.corpus} matches --include {args.include}")
        return clips
    if args.include or args.trained_clips:
        raise ValueError("--include and --trained-clips select from --pack or --corpus clips; give one")
    if not args.clips:
        raise ValueError("name --clips, or take them from --pack or --corpus")
    return [load_named_clip(n) for n in args.clips]


def _trained_clips(clips: list, manifest: dict, path) -> list:
    """eval-expert --trained-clips: the clips among these that the checkpoint trained on (manifest `clips`)."""
    trained = set(manifest.get("clips", []))
    kept = [c for c in clips if c.name in trained]
    if not kept:
        raise ValueError(f"none of the selected clips is among the {len(trained)} that {path} trained on")
    return kept


def load_named_clip(name: str):
    """A clip by name from any source (OMOMO name, deepmimic_<motion>, or a BVH stem)."""
    from hoijax.assets.reference import data_root
    from hoijax.body.skeleton import fitted_skeleton, load_table

    skel, geoms = fitted_skeleton(), load_table()["geoms"]
    sources = _sources()
    if name in sources.get("omomo", []):
        from hoijax.data.omomo import load_clips

        return load_clips([name])[0]
    if name in sources.get("deepmimic", []):
        from hoijax.data.deepmimic import load_deepmimic

        return load_deepmimic(name.removeprefix("deepmimic_"), skel.offsets, geoms)
    for src in ("bandai", "bandai2", "cmu"):
        if name in sources.get(src, []):
            from hoijax.data.mocap import bandai_text, load_bvh_clip

            path = data_root() / src / f"{name}.bvh"
            return load_bvh_clip(path, skel.offsets, geoms, text=bandai_text(path))[0]
    raise ValueError(f"unknown clip {name!r}: `hoijax data list` shows the available ones")


def _data(args) -> int:
    if args.action == "list":
        for src, clips in _sources().items():
            print(f"{src} ({len(clips)}): {' '.join(clips)}")
        return 0
    if not args.name:
        raise ValueError("hoijax data show needs a clip NAME")
    from hoijax.data.hoi_prior import contact_summary

    clip = load_named_clip(args.name)
    facts = {"name": clip.name, **contact_summary(clip), "duration_s": round(clip.duration, 3)}
    print(json.dumps(facts, indent=1) if args.json else "\n".join(f"{k}: {v}" for k, v in facts.items()))
    return 0


def _render(args) -> int:
    import numpy as np

    from hoijax.assets.scene import build_model
    from hoijax.viz.render import render_frames, save_strip

    clip = load_named_clip(args.clip)
    idx = np.linspace(0, clip.num_frames - 1, args.frames).astype(int)
    m = build_model(None)
    q = np.concatenate([np.asarray(clip.root_pos), np.asarray(clip.root_quat), np.asarray(clip.dof)], 1)[idx]
    out = args.out or f"runs/render/{clip.name}.png"
    import os

    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    source, mask = None, None
    if args.source:
        source, mask = _source_joints(clip, idx)
    imgs = render_frames(m, q, size=(args.width, args.height), source=source, source_mask=mask,
                         offset=(1.0, 0.0, 0.0))  # beside the body in the camera plane
    save_strip(imgs, out)
    print(out)
    return 0


def _source_joints(clip, idx):
    """The BVH source's scaled joint positions at frames idx, placed like the retargeted clip."""
    import numpy as np

    from hoijax.assets.reference import data_root
    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.clip import kinematics
    from hoijax.data.mocap import bvh_targets

    path = next((data_root() / s / f"{clip.name}.bvh" for s in ("bandai", "bandai2", "cmu")
                 if (data_root() / s / f"{clip.name}.bvh").exists()), None)
    if path is None:
        raise ValueError(f"--source needs a BVH clip; {clip.name} is not one")
    targets, mask, fps, _ = bvh_targets(path, fitted_skeleton().offsets)
    t = np.clip(np.round(idx * fps / clip.fps).astype(int), 0, len(targets) - 1)
    src = targets[t]
    kin = kinematics(clip, fitted_skeleton().offsets)
    return src + (kin.body_pos[idx, 0] - src[:, 0])[:, None], mask


def _plan(args) -> int:
    from pathlib import Path

    from hoijax.planning.runner import PlanRequest, run_plans

    req = PlanRequest(style=args.style, obj=args.obj, n=args.n, seed=args.seed,
                      respace=None if args.respace == 0 else args.respace, guidance=args.guidance,
                      inpaint_space=args.inpaint_space, inpaint_from_t=args.inpaint_from_t,
                      hold_from_t=args.hold_from_t, baseline=args.baseline,
                      out=Path(args.out) if args.out else None,
                      checkpoint=Path(args.checkpoint) if args.checkpoint else PlanRequest().checkpoint,
                      render=not args.no_render, prefer_real=not args.procedural)
    run_plans(req)
    return 0


def _eval_expert(args) -> int:
    if args.expert not in ("pd", "full_body", "hoi"):
        raise ValueError(f"unknown expert {args.expert!r}; expected pd, full_body or hoi")
    if args.expert == "pd" and args.checkpoint:
        raise ValueError(f"--checkpoint {args.checkpoint} needs --expert full_body or hoi (pd has no weights)")
    if args.trace and args.backend != "c":
        raise ValueError(f"--trace {args.trace} needs --backend c (got {args.backend})")
    if args.repeats < 1:
        raise ValueError(f"--repeats {args.repeats}: expected 1 or more")
    if args.repeats > 1 and not args.repeat_lift > 0:
        raise ValueError(f"--repeat-lift {args.repeat_lift}: expected a positive lift (metres) for --repeats")
    if args.trained_clips and args.expert == "pd":
        raise ValueError("--trained-clips needs --expert full_body or hoi (pd has no checkpoint)")
    import dataclasses
    from pathlib import Path

    import numpy as np

    from hoijax.assets.humanoid import HumanoidConfig
    from hoijax.assets.scene import SceneConfig, build_model
    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.eval.imitation import (
        FULL_BODY_RULES,
        HOI_RULE,
        ClipResult,
        evaluate_clip,
        pd_tracking,
        repeat_band,
        start_crops,
        summarize,
    )

    clips = _eval_clips(args)
    offsets = fitted_skeleton().offsets
    info: dict = {"expert": args.expert, "hands": args.hands, "backend": args.backend, "starts": args.starts,
                  "reference_lift": args.reference_lift}
    obj = args.object or next((c.object_name for c in clips if c.object_name), None)
    if args.expert == "hoi" and obj is None:
        raise ValueError("--expert hoi needs clips with an object (or --object)")
    if args.rule != "phc" and (args.expert == "hoi" or obj is not None):
        raise ValueError(f"--rule {args.rule} judges body-only play; clips with an object use the HOI rule")
    body_rule = FULL_BODY_RULES[args.rule]
    policy, action = None, "absolute"
    if args.expert != "pd":
        from hoijax.experts.shipped import default_checkpoint, load_expert

        if args.checkpoint:
            path = Path(args.checkpoint)  # load_expert names a folder without policy.msgpack
        else:
            try:
                path = default_checkpoint(args.expert, obj)
            except FileNotFoundError as e:
                raise ValueError(f"{e}; --expert pd evaluates PD tracking of the reference") from None
        pcfg, policy, norm, manifest = load_expert(path)
        action = manifest.get("action", "absolute")
        info |= {"checkpoint": str(path), "ppo_updates": manifest["ppo_updates"],
                 "env_steps": manifest["env_steps"], "action": action}
        if args.trained_clips:
            clips = _trained_clips(clips, manifest, path)
    from hoijax.data.clip import lift

    base = start_crops(clips, args.starts)
    lifts = [args.reference_lift + k * args.repeat_lift for k in range(args.repeats)]

    def player():
        """play(clips, traces) -> (results, rule) for this expert and backend. The MuJoCo C model and controller
        are built once; a batched env (MJX, Warp) holds its clips, so it is built for each play."""
        if args.expert == "pd" and args.backend == "c" and obj is None:
            scene = dataclasses.replace(SceneConfig(), humanoid=HumanoidConfig(hands=args.hands))
            m = build_model(None, scene)
            return lambda clips, traces: ([evaluate_clip(m, c, offsets, pd_tracking, scene.n_substeps,
                                                         rule=body_rule, trace=t)
                                           for c, t in zip(clips, traces, strict=True)], body_rule)
        from hoijax.data.library import build_library
        from hoijax.eval.imitation import evaluate_mjx, mjx_pd_act, mjx_policy_act, policy_controller
        from hoijax.train.expert import make_env, make_hoi_env

        batched = args.backend in ("mjx", "warp")  # every run at once, vmapped

        def make(clips):
            lib = build_library(clips if batched else clips[:1], offsets)
            impl = ("warp", len(clips)) if args.backend == "warp" else ("jax", 1)
            if args.expert == "hoi" or (args.expert == "pd" and obj is not None):
                info["hands"] = "articulated"  # the HOI scene's
                env = make_hoi_env(lib, obj, action, 0.0, None, *impl)
                return env, HOI_RULE, np.asarray(env.object_points)
            return make_env(lib, args.hands, action, 0.0, None, *impl), body_rule, None

        if batched:
            act = mjx_pd_act if policy is None else mjx_policy_act(pcfg, policy, norm)

            def play_batched(clips, traces):
                env, rule, pts = make(clips)
                return evaluate_mjx(env, act, rule, pts), rule

            return play_batched
        env, rule, pts = make(base)
        ctl = pd_tracking if policy is None else policy_controller(env, pcfg, policy, norm)
        return lambda clips, traces: ([evaluate_clip(env.mj_model, c, offsets, ctl, env.n_substeps, rule=rule,
                                                     object_points=pts, trace=t)
                                       for c, t in zip(clips, traces, strict=True)], rule)

    play = player()
    traces = [[] if args.trace else None for _ in base]  # only the first play is traced
    plays = [play([lift(c, dz) for c in base] if dz else base, traces if k == 0 else [None] * len(base))
             for k, dz in enumerate(lifts)]
    (results, rule), clips = plays[0], base
    info["rule"] = "intermimic+object" if rule is HOI_RULE else args.rule
    if args.trace:
        _write_trace(Path(args.trace), [(c.name, t) for c, t in zip(clips, traces, strict=True)])
    rows = []
    for r in results:
        rows.append(dataclasses.asdict(r))
        if not args.json:
            print(f"{r.clip}: success {r.success}, MPJPE {r.mpjpe_mm:.1f} mm "
                  f"(root-relative {r.mpjpe_local_mm:.1f}), tracked {r.duration_s:.2f} s"
                  + (f", failed on {r.failure}" if r.failure else ""))
    summary = summarize([ClipResult(**row) for row in rows])
    if args.repeats > 1:
        summary |= repeat_band(lifts, [r for r, _ in plays])
        for row, frac in zip(rows, summary.pop("success_fraction"), strict=True):
            row["success_fraction"] = frac
    print(json.dumps({**info, **summary, "per_clip": rows}, indent=1) if args.json else json.dumps(summary))
    return 0


def _write_trace(path, traces) -> None:
    """eval-expert --trace: one JSON line per control step, {"clip": name, ...}; written whole, then renamed."""
    import os
    import tempfile

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".part")
    try:
        with os.fdopen(fd, "w") as f:
            for name, records in traces:
                for rec in records:
                    f.write(json.dumps({"clip": name, **rec}) + "\n")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would outlive the rename
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _import_mjx_quietly() -> None:
    """mujoco.mjx prints its failed optional imports (warp) on stdout, which would break `--json` output;
    import it once with that silenced (the commands import it anyway)."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        import mujoco.mjx  # noqa: F401


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="hoijax", description="Dynamic human-object interaction in JAX/MJX.")
    sub = p.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("describe", help="print the compiled scene's facts")
    d.add_argument("--object", default="largetable",
                   help="smallbox, clothesstand, largetable, largebox or none (default largetable)")
    d.add_argument("--hands", default="articulated", choices=["articulated", "rigid"])
    d.add_argument("--json", action="store_true", help="machine-readable output")
    d.set_defaults(func=_describe)
    dd = sub.add_parser("data", help="list clips or show one clip's facts")
    dd.add_argument("action", choices=["list", "show"])
    dd.add_argument("name", nargs="?", help="clip name (for show)")
    dd.add_argument("--json", action="store_true")
    dd.set_defaults(func=_data)
    r = sub.add_parser("render", help="render a clip on the humanoid to a PNG strip")
    r.add_argument("clip", help="clip name (see `hoijax data list`)")
    r.add_argument("--frames", type=int, default=6)
    r.add_argument("--width", type=int, default=240)
    r.add_argument("--height", type=int, default=320)
    r.add_argument("--out", default=None, help="PNG path (default runs/render/<clip>.png)")
    r.add_argument("--source", action="store_true", help="draw the BVH source skeleton beside the body")
    r.set_defaults(func=_render)
    pl = sub.add_parser("plan", help="sample HOI plans (Sec. 3.1) for a style and an object/category")
    pl.add_argument("--style", default="jump", help="run, jump, highkick or dance")
    pl.add_argument("--obj", default="largetable",
                    help="largetable, smallbox, clothesstand, or a category (largetable_overhead, ...)")
    pl.add_argument("-n", "--n", type=int, default=8, help="number of plans")
    pl.add_argument("--seed", type=int, default=0)
    pl.add_argument("--respace", type=int, default=50, help="sampling steps (0: the full 1000-step chain)")
    pl.add_argument("--guidance", type=float, default=2.5)
    pl.add_argument("--inpaint-space", default="x0", choices=["x0", "xt"])
    pl.add_argument("--inpaint-from-t", type=int, default=1000,
                    help="apply eq. (1) at the denoising steps with t below this (1000: every step, the paper's)")
    pl.add_argument("--hold-from-t", type=int, default=None,
                    help="hold J_int from the onset only at steps with t below this; the prefix keeps "
                         "--inpaint-from-t (default: the same step)")
    pl.add_argument("--baseline", action="store_true", help="the MDM baseline: no inpainting, no object")
    pl.add_argument("--procedural", action="store_true", help="use the procedural prior even if OMOMO is present")
    pl.add_argument("--checkpoint", default=None, help="planner checkpoint folder (default: the shipped one)")
    pl.add_argument("--out", default=None, help="output folder (default runs/plans/<style>_<category>)")
    pl.add_argument("--no-render", action="store_true")
    pl.set_defaults(func=_plan)
    ev = sub.add_parser("eval-expert", help="imitation metrics of an expert on clips (MuJoCo C or MJX)")
    ev.add_argument("--expert", default="pd",
                    help="pd (PD tracking of the reference; clips with an object play in its scene, judged by "
                         "the HOI rule), full_body or hoi")
    ev.add_argument("--clips", nargs="+", default=None,
                    help="clip names (see `hoijax data list`); with --pack/--corpus, a selection of theirs")
    ev.add_argument("--pack", default=None, help="take the clips from a clip pack (train_expert.py pack-hoi)")
    ev.add_argument("--corpus", default=None, help="take the clips from a planner corpus pack's dynamic clips")
    ev.add_argument("--split", default="train", choices=["train", "holdout"], help="the --corpus split")
    ev.add_argument("--include", default=None, metavar="PARTS",
                    help="with --pack/--corpus: only clips whose name contains one of these comma-separated parts "
                         "(as train_expert.py --clips)")
    ev.add_argument("--trained-clips", action="store_true",
                    help="with --pack/--corpus: only the clips the checkpoint trained on (its manifest's clips)")
    ev.add_argument("--hands", default="articulated", choices=["articulated", "rigid"])
    ev.add_argument("--checkpoint", default=None,
                    help="expert folder (default: data/checkpoints/expert_full_body[_cpu] or "
                         "expert_hoi_<object>[_cpu])")
    ev.add_argument("--object", default=None, help="the HOI expert's object (default: the clips')")
    ev.add_argument("--backend", default="c", choices=["c", "mjx", "warp"],
                    help="c: MuJoCo C, clip by clip (CPU); mjx: all clips at once in MJX (GPU); warp: the same in "
                         "MJX's MuJoCo Warp physics (warp-lang; sparse Jacobian)")
    ev.add_argument("--starts", type=int, default=1,
                    help="play each clip from this many evenly spaced frames (1: frame 0 only, PHC's protocol)")
    ev.add_argument("--reference-lift", type=float, default=0.0, metavar="M",
                    help="shift every clip (body, object and start state) up by M metres: how much a reference "
                         "off the floor costs (a plan's never sits exactly on it)")
    ev.add_argument("--repeats", type=int, default=1, metavar="K",
                    help="play everything K times, the k-th with every clip lifted k x --repeat-lift more: the "
                         "success rate's spread under sub-millimetre changes (headline and --trace: the first)")
    ev.add_argument("--repeat-lift", type=float, default=1e-4, metavar="M",
                    help="the extra lift of each --repeats repeat (default 1e-4 m: 0.1 mm)")
    ev.add_argument("--rule", default="phc", choices=["phc", "uhc"],
                    help="body-only success: phc (default, issue 5's): no tracked body ever more than 0.25 m from "
                         "the reference (PHC's termination); uhc: the mean body error never over 0.5 m (the "
                         "criterion UHC's and PHC's papers report)")
    ev.add_argument("--json", action="store_true")
    ev.add_argument("--trace", default=None, metavar="FILE.jsonl",
                    help="with --backend c: write one JSON line per control step of every clip (body errors, the "
                         "worst body; with an object its error, position and the contact forces on it by hand)")
    ev.set_defaults(func=_eval_expert)
    args = p.parse_args(argv)
    _import_mjx_quietly()
    from hoijax.compile_cache import enable_compilation_cache

    enable_compilation_cache()
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError, KeyError) as e:
        print(f"hoijax {args.cmd}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
