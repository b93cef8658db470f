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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="hoijax", description="Dynamic human-object interaction in JAX/MJX.")
    sub = p.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("describe", help="print the compiled scene's facts")
    d.add_argument("--object", default="largetable",
                   help="smallbox, clothesstand, largetable, largebox or none (default largetable)")
    d.add_argument("--hands", default="articulated", choices=["articulated", "rigid"])
    d.add_argument("--json", action="store_true", help="machine-readable output")
    d.set_defaults(func=_describe)
    args = p.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError, KeyError) as e:
        print(f"hoijax {args.cmd}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
