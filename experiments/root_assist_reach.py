"""Which clips the humanoid's joints can follow at all: led PD tracking with the root held on the reference.

Every control step puts the free root joint (pose and velocity) on the reference, then steps MuJoCo C with the
residual action's a = 0 targets (the next pose plus the kd/kp lead, clipped at `ActionConfig.max_lead`).
Balance is then no one's job, so a clip that still loses a body by more than PHC's 0.25 m is out of reach of any
full-body policy at that torque limit (`HumanoidConfig.torque_limit_scale`): the joints cannot move fast enough.
It is the ceiling the expert's success rate is judged against (docs/EXPERTS.md, session 41):

    python experiments/root_assist_reach.py --corpus .devcarry/planner/corpus.npz \
        --include deepmimic_run,deepmimic_jump,kick,dance,jump,dataset-1_run,largetable --scales 1,3
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import mujoco
import numpy as np

from hoijax.assets.humanoid import HumanoidConfig
from hoijax.assets.scene import SceneConfig, build_model
from hoijax.atomic import write_bytes
from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.skeleton import fitted_skeleton
from hoijax.data.clip import MotionClip, kinematics
from hoijax.envs.core import actuator_maps
from hoijax.envs.imitation import ActionConfig
from hoijax.eval.imitation import TRACKED, reference_state
from hoijax.train.expert import clips_from_corpus, clips_named


def root_assisted_worst(m: mujoco.MjModel, clip: MotionClip, offsets, n_substeps: int,
                        max_lead: float = ActionConfig().max_lead):
    """Per control step, the largest tracked-body distance (m) to the reference under root-assisted led PD."""
    act_dof, _, vadr = actuator_maps(m)
    kd_over_kp = m.dof_damping[vadr] / m.actuator_gainprm[:, 0]
    kin = kinematics(clip, offsets)
    dof = np.unwrap(np.asarray(clip.dof), axis=0)  # as the motion library: no 2 pi jump in a target
    vel = np.gradient(dof, 1.0 / clip.fps, axis=0)
    bodies = np.array([m.body(b).id for b in names.BODY_NAMES])[TRACKED]
    d = mujoco.MjData(m)
    reference_state(m, d, clip, kin, 0)
    worst = np.zeros(clip.num_frames - 1)
    for n in range(clip.num_frames - 1):
        q = np.asarray(clip.root_quat[n])
        d.qpos[:3], d.qpos[3:7] = clip.root_pos[n], q
        d.qvel[:3] = kin.body_vel[n, 0]
        d.qvel[3:6] = np.asarray(rot.quat_rotate(rot.quat_conj(q), kin.body_angvel[n, 0]))  # body frame
        d.ctrl[:] = dof[n + 1, act_dof] + np.clip(kd_over_kp * vel[n + 1, act_dof], -max_lead, max_lead)
        mujoco.mj_step(m, d, nstep=n_substeps)
        worst[n] = np.linalg.norm(d.xpos[bodies] - kin.body_pos[n + 1, TRACKED], axis=-1).max()
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--corpus", type=Path, required=True)
    ap.add_argument("--split", default="train")
    ap.add_argument("--include", default="", help="name parts, as train_expert.py --clips")
    ap.add_argument("--scales", default="1", help="torque limit scales, comma-separated")
    ap.add_argument("--bound", type=float, default=0.25, help="m: PHC's any-body rule")
    ap.add_argument("--json", type=Path, default=None, help="write per-clip peaks here")
    args = ap.parse_args()
    clips = clips_named(clips_from_corpus(args.corpus, split=args.split), args.include)
    offsets = fitted_skeleton().offsets
    peaks: dict[str, dict[str, float]] = {c.name: {} for c in clips}
    for scale in (float(s) for s in args.scales.split(",")):
        body = HumanoidConfig(hands="rigid", torque_limit_scale=scale)
        scene = dataclasses.replace(SceneConfig(), humanoid=body)
        m = build_model(None, scene)
        for c in clips:
            peaks[c.name][f"{scale:g}"] = float(root_assisted_worst(m, c, offsets, scene.n_substeps).max())
        key = f"{scale:g}"
        out = [f"{n} ({p[key]:.2f} m)" for n, p in peaks.items() if p[key] > args.bound]
        print(f"torque limit x{key}: {len(clips) - len(out)} / {len(clips)} clips within {args.bound} m; "
              f"out of reach: {', '.join(out) or 'none'}")
    if args.json:
        write_bytes(args.json, json.dumps(peaks, indent=1).encode())


if __name__ == "__main__":
    main()
