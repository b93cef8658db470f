"""Scene builder: humanoid + at most one free object + floor -> MjModel (and its MJX model)."""

from __future__ import annotations

import dataclasses
from typing import Literal

import mujoco
import numpy as np

from hoijax.assets import humanoid as hum
from hoijax.assets.objects import DENSITY, FRICTION, HullCaps, ObjectAsset, load_object

OBJECT_BODY = "object"


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """Physics settings (defaults chosen by experiments/bench_env.py, see docs/BENCHMARKS.md)."""

    sim_dt: float = 1.0 / 120.0  # paper: 120 Hz physics
    ctrl_dt: float = 1.0 / 30.0  # paper: 30 Hz control
    solver: Literal["newton", "cg", "pgs"] = "newton"
    iterations: int = 4
    ls_iterations: int = 8
    jacobian: Literal["dense", "sparse", "auto"] = "dense"
    cone: Literal["pyramidal", "elliptic"] = "pyramidal"
    max_contact_points: int = 64  # MJX: keep the deepest N contacts per condim (-1: all)
    max_geom_pairs: int = 16  # MJX: broad-phase cap of geom pairs per collision function (-1: all)
    humanoid: hum.HumanoidConfig = hum.HumanoidConfig()
    hull_caps: HullCaps = HullCaps()

    @property
    def n_substeps(self) -> int:
        n = round(self.ctrl_dt / self.sim_dt)
        if abs(n * self.sim_dt - self.ctrl_dt) > 1e-9:
            raise ValueError(f"ctrl_dt {self.ctrl_dt} is not a multiple of sim_dt {self.sim_dt}")
        return n


def scene_variants() -> dict[str, SceneConfig]:
    """The physics levers that experiments/bench_env.py and experiments/stability.py measure, by name
    (docs/BENCHMARKS.md): contact caps, solver iterations, physics rate, armature, rigid hands."""
    base = dataclasses.replace(SceneConfig(), max_geom_pairs=-1, max_contact_points=-1)
    cap = dict(max_geom_pairs=16, max_contact_points=64)  # SceneConfig's defaults
    it2 = dict(iterations=2, ls_iterations=4)
    rigid, arm05, arm10 = (hum.HumanoidConfig(hands="rigid"), hum.HumanoidConfig(armature_body=0.05),
                           hum.HumanoidConfig(armature_body=0.1))
    return {
        "base": base,  # 120 Hz, Newton 4/8, dense, all contact candidates
        "capped": dataclasses.replace(base, **cap),
        "capped_it2": dataclasses.replace(base, **it2, **cap),
        "capped_60hz": dataclasses.replace(base, sim_dt=1 / 60, **cap),
        "capped_60hz_it2": dataclasses.replace(base, sim_dt=1 / 60, **it2, **cap),
        # 60 Hz holds a PD statue with armature 0.05 on the body hinges, but random PD targets still diverge;
        # 0.1 (with 4 solver iterations) passes both (experiments/stability.py, docs/BENCHMARKS.md)
        "capped_60hz_arm05": dataclasses.replace(base, sim_dt=1 / 60, humanoid=arm05, **cap),
        "capped_60hz_arm10": dataclasses.replace(base, sim_dt=1 / 60, humanoid=arm10, **cap),
        "capped_cg": dataclasses.replace(base, solver="cg", **cap),
        "capped_sparse": dataclasses.replace(base, jacobian="sparse", **cap),
        # MuJoCo Warp (EnvConfig.impl = "warp") steps sparse Jacobians only at these sizes
        "capped_sparse_60hz_arm10": dataclasses.replace(base, jacobian="sparse", sim_dt=1 / 60, humanoid=arm10,
                                                        **cap),
        "rigid_hands_capped_sparse": dataclasses.replace(base, jacobian="sparse", humanoid=rigid, **cap),
        "capped_c32": dataclasses.replace(base, max_geom_pairs=16, max_contact_points=32),
        "rigid_hands_capped": dataclasses.replace(base, humanoid=rigid, **cap),
        "rigid_hands_capped_60hz_it2": dataclasses.replace(base, sim_dt=1 / 60, humanoid=rigid, **it2, **cap),
        "rigid_hands_capped_it2": dataclasses.replace(base, humanoid=rigid, **it2, **cap),
        "rigid_hands_capped_60hz_arm10": dataclasses.replace(
            base, sim_dt=1 / 60, humanoid=dataclasses.replace(rigid, armature_body=0.1), **cap),
    }


def _options(spec: mujoco.MjSpec, cfg: SceneConfig) -> None:
    o = spec.option
    o.timestep = cfg.sim_dt
    o.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    o.solver = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG,
                "pgs": mujoco.mjtSolver.mjSOL_PGS}[cfg.solver]
    o.iterations, o.ls_iterations = cfg.iterations, cfg.ls_iterations
    o.jacobian = {"dense": mujoco.mjtJacobian.mjJAC_DENSE, "sparse": mujoco.mjtJacobian.mjJAC_SPARSE,
                  "auto": mujoco.mjtJacobian.mjJAC_AUTO}[cfg.jacobian]
    o.cone = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
              "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}[cfg.cone]
    o.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    for key in ("max_contact_points", "max_geom_pairs"):
        val = getattr(cfg, key)
        if val > -1:
            spec.add_numeric(name=key, data=[float(val)])


def add_object(spec: mujoco.MjSpec, obj: ObjectAsset, pos=(1.0, 0.0, 0.5)) -> None:
    """A free body 'object' made of the asset's convex hulls (density 200 kg/m^3)."""
    body = spec.worldbody.add_body(name=OBJECT_BODY, pos=list(pos))
    body.add_freejoint(name=OBJECT_BODY)
    for i, hull in enumerate(obj.hulls):
        mname = f"{obj.name}_hull{i}"
        spec.add_mesh(name=mname, uservert=np.asarray(hull, np.float64).reshape(-1).tolist())
        body.add_geom(name=f"{OBJECT_BODY}_hull{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mname,
                      density=DENSITY, friction=[FRICTION, 0.005, 0.0001],
                      contype=hum.OBJECT_CONTYPE, conaffinity=hum.OBJECT_CONAFFINITY, condim=3,
                      rgba=[0.55, 0.45, 0.35, 1])


def build_spec(object_name: str | None = None, cfg: SceneConfig = SceneConfig(),
               obj: ObjectAsset | None = None) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.compiler.degree = False  # every angle in hoijax is in radians
    spec.modelname = "hoijax_scene" if object_name is None else f"hoijax_{object_name}"
    _options(spec, cfg)
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 720
    spec.worldbody.add_light(pos=[0, 0, 4], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[50, 50, 0.1],
                            contype=hum.FLOOR_CONTYPE, conaffinity=hum.FLOOR_CONAFFINITY,
                            friction=[FRICTION, 0.005, 0.0001], condim=3, rgba=[0.8, 0.85, 0.8, 1])
    hum.add_humanoid(spec, cfg.humanoid)
    if object_name is not None:
        add_object(spec, obj or load_object(object_name, caps=cfg.hull_caps))
    return spec


def build_model(object_name: str | None = None, cfg: SceneConfig = SceneConfig(),
                obj: ObjectAsset | None = None) -> mujoco.MjModel:
    """Compile the scene (humanoid + floor [+ object])."""
    return build_spec(object_name, cfg, obj).compile()
