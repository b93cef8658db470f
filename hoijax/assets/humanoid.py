"""The 153-DoF SMPL-X humanoid, built in code with MjSpec from the shipped skeleton table.

Bodies and hinges follow InterMimic's order (so OMOMO's 153-vectors apply verbatim); every joint is
three hinges x, y, z (R = Rx Ry Rz) in a frame aligned with the world at rest; position actuators
give the PD targets with per-group gains (kp on the actuator, kd as joint damping) and torque limits.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import mujoco
import numpy as np

from hoijax.assets.geometry import primitive_volume
from hoijax.body import names
from hoijax.body.skeleton import Skeleton, fitted_skeleton, load_table, neutral_skeleton

# Collision bits: humanoid geoms never collide with each other (contype & conaffinity both
# mismatch), but collide with the floor and with objects; objects collide with the floor.
HUMANOID_CONTYPE, HUMANOID_CONAFFINITY = 1, 2
FLOOR_CONTYPE, FLOOR_CONAFFINITY = 2, 1
OBJECT_CONTYPE, OBJECT_CONAFFINITY = 2, 3


@dataclasses.dataclass(frozen=True)
class HumanoidConfig:
    skeleton: Literal["fitted", "neutral"] = "fitted"
    hands: Literal["articulated", "rigid"] = "articulated"  # rigid: fingers welded, nu = 63
    armature_body: float = 0.02  # kg m^2, as the reference
    armature_finger: float = 0.02
    torque_limit_scale: float = 1.0  # torque limit = scale * kp * 1 rad (the reference sets none)
    friction: float = 1.0

    def __post_init__(self):
        if self.skeleton not in ("fitted", "neutral"):
            raise ValueError(f"HumanoidConfig.skeleton {self.skeleton!r}; expected 'fitted' or 'neutral'")
        if self.hands not in ("articulated", "rigid"):
            raise ValueError(f"HumanoidConfig.hands {self.hands!r}; expected 'articulated' or 'rigid'")


def _skeleton(cfg: HumanoidConfig) -> Skeleton:
    return fitted_skeleton() if cfg.skeleton == "fitted" else neutral_skeleton()


def actuated_bodies(cfg: HumanoidConfig) -> tuple[str, ...]:
    return names.JOINT_BODIES if cfg.hands == "articulated" else names.BODY_JOINTS


def add_humanoid(spec: mujoco.MjSpec, cfg: HumanoidConfig = HumanoidConfig(),
                 root_height: float = 0.95) -> None:
    """Add the humanoid (free root 'Pelvis') to spec's worldbody."""
    skel = _skeleton(cfg)
    table = load_table()
    geoms, masses = table["geoms"], np.array(table["body_mass"])
    offsets = skel.offsets
    articulated = set(actuated_bodies(cfg))
    bodies: list[mujoco.MjsBody] = []
    for i, name in enumerate(names.BODY_NAMES):
        parent = names.PARENTS[i]
        if parent < 0:
            b = spec.worldbody.add_body(name=name, pos=[0, 0, root_height])
            b.add_freejoint(name="Pelvis")
        else:
            b = bodies[parent].add_body(name=name, pos=offsets[i].tolist())
            if name in articulated:
                kp, kd = names.pd_gains(name)
                finger = name in names.FINGER_BODIES
                # Body hinges keep their +-180 deg range (it scales the PD action) but carry no limit
                # constraint, which could never bind and would add 63 constraint rows; finger ranges bind.
                limited = mujoco.mjtLimited.mjLIMITED_TRUE if finger else mujoco.mjtLimited.mjLIMITED_FALSE
                for axis, (lo, hi) in zip(names.HINGE_AXES, names.joint_range_deg(name), strict=True):
                    b.add_joint(name=f"{name}_{axis}", type=mujoco.mjtJoint.mjJNT_HINGE,
                                axis=[float(axis == "x"), float(axis == "y"), float(axis == "z")],
                                range=[np.deg2rad(lo), np.deg2rad(hi)], limited=limited,
                                armature=cfg.armature_finger if finger else cfg.armature_body,
                                damping=kd)
        g = geoms[i]
        vol = primitive_volume(g)
        kw = dict(name=name, contype=HUMANOID_CONTYPE, conaffinity=HUMANOID_CONAFFINITY,
                  density=float(masses[i] / vol), friction=[cfg.friction, 0.005, 0.0001],
                  condim=3)
        if g["type"] == "capsule":
            b.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=g["fromto"], size=[g["size"][0], 0, 0], **kw)
        elif g["type"] == "box":
            b.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=g["pos"], size=g["size"], **kw)
        else:
            b.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=g["pos"], size=[g["size"][0], 0, 0], **kw)
        bodies.append(b)
    for name in names.JOINT_BODIES:
        if name not in articulated:
            continue
        kp, kd = names.pd_gains(name)
        lim = cfg.torque_limit_scale * kp
        for axis in names.HINGE_AXES:
            a = spec.add_actuator(name=f"{name}_{axis}", target=f"{name}_{axis}",
                                  trntype=mujoco.mjtTrn.mjTRN_JOINT)
            # PD = position actuator (kp, clipped to the torque limit) + joint damping kd. The damping
            # lives on the joint, not in the actuator's kv: implicitfast then integrates it implicitly
            # even when the actuator saturates (a clipped kv term made the 153-DoF body explode).
            a.set_to_position(kp=kp, kv=0.0)
            a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            a.forcerange = [-lim, lim]
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
