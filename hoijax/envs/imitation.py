"""Motion imitation tasks on the MJX core: the full-body (PHC-role) expert's env, reference-state init.

`ImitationEnv` tracks clips of a `MotionLibrary`: reset draws (clip, start time) and puts the humanoid in
the reference state there (RSI: pose and velocities); each step reads the reference at the new time and
scores the simulated bodies with the pure observation / reward / termination functions of
`observations`, `rewards`, `terminations`. The full-body expert acts on the 63 body hinges only; the
fingers are held at a relaxed pose (their PD targets fixed), so it may train on the rigid-hands model
and run unchanged on the 153-DoF one.
"""

from __future__ import annotations

import abc
import copy
import dataclasses

import jax
import jax.numpy as jp
import numpy as np

from hoijax.body import names
from hoijax.data.library import MotionLibrary, reference_at, sample_start
from hoijax.data.retarget import relaxed_hand_dof
from hoijax.envs import observations as O
from hoijax.envs import rewards as R
from hoijax.envs import terminations as TM
from hoijax.envs.core import (
    EnvConfig,
    HumanoidEnv,
    StartNoise,
    State,
    actuator_maps,
    humanoid_reference_qpos_qvel,
    perturb_start,
)

ACTION_MODES = ("absolute", "residual")


@dataclasses.dataclass(frozen=True)
class ActionConfig:
    """How a normalised action a in [-1, 1] becomes PD targets.

    "absolute" (PHC, InterMimic): offset + scale * a per hinge, the middle and half-width of its range.
    "residual": the reference's next pose, plus (kd/kp) times its joint velocity when `lead` (joint damping
    alone makes a PD joint lag a target moving at v by v kd/kp: 0.1 s for every joint here), plus
    residual_scale * a (rad). A fresh policy then starts by tracking the reference instead of pulling every
    hinge to the middle of its range: on the DeepMimic clips (MuJoCo C, 2026-12-15) that ends an episode
    after 2 control steps, PD tracking of the reference after 0.07-0.47 s and the led targets after 0.17-0.6 s.
    """

    mode: str = "absolute"
    residual_scale: float = 1.0  # rad per unit action
    lead: bool = True
    # rad: the lead is clipped to this. Near the gimbal lock of a joint's three hinges their speeds spike while
    # the rotation itself does not (dance_a's right shoulder: 178 rad/s against 11 rad/s), and an unclipped
    # lead would put the target 18 rad away
    max_lead: float = 1.0

    def __post_init__(self):
        if self.mode not in ACTION_MODES:
            raise ValueError(f"action mode {self.mode!r}; expected one of {ACTION_MODES}")


@dataclasses.dataclass(frozen=True)
class ImitationConfig:
    env: EnvConfig = EnvConfig(object_name=None)
    obs: O.FullBodyObsConfig = O.FullBodyObsConfig()
    reward: R.FullBodyRewardConfig = R.FullBodyRewardConfig()
    termination: TM.FullBodyTerminationConfig = TM.FullBodyTerminationConfig()
    min_remaining_s: float = 0.5  # RSI never starts closer than this to a clip's end
    # share of RSI starts at a clip's first frame: uniform times rarely draw it, and it is where the
    # evaluation and the composer's plans start every clip
    first_frame_prob: float = 0.0
    start_noise: StartNoise = StartNoise()  # on RSI starts in training only (`reset`; not `reset_at`)
    action: ActionConfig = ActionConfig()


class ClipTrackingEnv(HumanoidEnv, abc.ABC):
    """What both imitation tasks share: a motion library passed as data, the reference clock, and reset
    by reference-state initialisation at a random (clip, time) through the task's `reset_at`."""

    lib: MotionLibrary

    # -- the library as data (passed to jitted code as an argument, not baked in as a constant) ---------
    def data(self) -> MotionLibrary:
        return self.lib

    def bind(self, lib: MotionLibrary):
        new = copy.copy(self)
        new.lib = lib
        return new

    def _time(self, info) -> jax.Array:
        return info["t0"] + info["step"].astype(jp.float32) * self.dt

    def time_bin(self, info) -> jax.Array:
        """The library's start bin (MotionLibrary.start_bin_s) of the reference clock now: PPO counts steps
        and failures per (clip, bin) by it, for train.sampling.start_weights."""
        return self.lib.time_bin(self._time(info))

    def truncation(self, data, info) -> jax.Array:
        return self._time(info) >= self.lib.duration(info["clip"])  # the clip ran out: no failure

    def reset(self, rng: jax.Array) -> State:
        """Reference state initialisation at a random (clip, time), with the config's StartNoise."""
        k_start, k_next, k_noise = jax.random.split(rng, 3)
        clip, t0 = sample_start(self.lib, k_start, self.cfg.min_remaining_s, self.cfg.first_frame_prob)
        return self.reset_at(clip, t0, k_next, None if self.cfg.start_noise.off else k_noise)

    def start_qpos_qvel(self, ref: dict, noise_key: jax.Array | None):
        """qpos/qvel of a start at reference state `ref`, plus StartNoise when a key is given."""
        qpos, qvel = self.reference_qpos_qvel(ref)
        if noise_key is None:
            return qpos, qvel
        return perturb_start(qpos, qvel, noise_key, self.cfg.start_noise, self._qdof, self._vdof)

    def _init_reference_targets(self, action: ActionConfig) -> None:
        """Per-actuator lead kd/kp (joint damping over the position gain) for `reference_targets`."""
        m = self.mj_model
        lead = m.dof_damping[self._vdof] / m.actuator_gainprm[:, 0] if action.lead else np.zeros(m.nu)
        self._lead = jp.asarray(lead, jp.float32)

    def reference_targets(self, info) -> jax.Array:
        """(nu,) PD targets of the reference's next pose, led by kd/kp times its joint velocity (ActionConfig)."""
        ref = reference_at(self.lib, info["clip"], self._time(info) + self.dt)
        m = self.cfg.action.max_lead
        return ref["dof"][self._act_dof] + jp.clip(self._lead * ref["dof_vel"][self._act_dof], -m, m)

    def _residual_targets(self, action, info) -> tuple[jax.Array, jax.Array]:
        """(reference_targets (nu,), residual_scale * clipped action) of the residual mode."""
        if info is None:
            raise ValueError("residual actions need the step's info (the reference clock)")
        return self.reference_targets(info), self.cfg.action.residual_scale * jp.clip(action, -1.0, 1.0)

    @abc.abstractmethod
    def reset_at(self, clip: jax.Array, t0: jax.Array, k_next: jax.Array,
                 noise_key: jax.Array | None = None) -> State:
        """The task's reference state of `clip` at t0 (each task defines what it puts in the scene); with
        `noise_key`, perturbed by the config's StartNoise (`start_qpos_qvel`)."""


class ImitationEnv(ClipTrackingEnv):
    """Full-body imitation of a motion library (PHC's task); actions: 63 normalised body PD targets."""

    def __init__(self, lib: MotionLibrary, config: ImitationConfig = ImitationConfig(), mj_model=None):
        super().__init__(config.env, mj_model)
        if abs(lib.fps - 1.0 / self.dt) > 1e-3:
            raise ValueError(f"motion library is at {lib.fps} fps, the env's control rate is {1 / self.dt:.1f} Hz")
        self.lib = lib
        self.cfg = config
        m = self.mj_model
        # actuators of the body hinges (the rest are finger hinges, held at the relaxed hand pose)
        self._act_dof, self._qdof, self._vdof = actuator_maps(m)  # actuator -> 153-vector index, qpos, qvel
        body = set(names.BODY_DOF)
        self._body_act = np.array([a for a, d in enumerate(self._act_dof) if d in body])
        hands = relaxed_hand_dof()  # (90,) in names.FINGER_DOF order
        finger_target = dict(zip(names.FINGER_DOF, hands, strict=True))
        ctrl0 = np.zeros(m.nu, np.float32)
        for a, d in enumerate(self._act_dof):
            ctrl0[a] = finger_target.get(d, 0.0)
        self._ctrl_base = jp.asarray(ctrl0)
        self._rootid = np.asarray(m.body_rootid)
        self._init_reference_targets(config.action)

    # -- sizes ----------------------------------------------------------------------------------
    @property
    def action_size(self) -> int:
        return len(self._body_act)

    # -- actions ---------------------------------------------------------------------------------
    def pd_targets(self, action: jax.Array, info: dict | None = None) -> jax.Array:
        """63 normalised body targets -> all actuators' PD targets (fingers at the relaxed pose)."""
        if self.cfg.action.mode == "residual":
            ref, delta = self._residual_targets(action, info)
            return self._ctrl_base.at[self._body_act].set(ref[self._body_act] + delta)
        off, scale = self._act_offset[self._body_act], self._act_scale[self._body_act]
        return self._ctrl_base.at[self._body_act].set(off + scale * jp.clip(action, -1.0, 1.0))

    # -- reference ---------------------------------------------------------------------------------
    def _sim_bodies(self, data):
        return O.body_state(self._rootid, data, self.body_ids)

    def observation(self, data, info) -> jax.Array:
        p, q, v, w = self._sim_bodies(data)
        steps = np.arange(1, self.cfg.obs.num_frames + 1)
        ref = self._lifted(O.reference_frames(self.lib, info["clip"], self._time(info), steps, self.dt), info)
        return O.full_body_obs(p, q, v, w, ref, self.cfg.obs)

    def _lifted(self, ref: dict, info) -> dict:
        """The reference shifted up by the episode's StartNoise.reference_lift draw (none outside training)."""
        dz = info.get("ref_lift", 0.0)
        return ref | {k: ref[k].at[..., 2].add(dz) for k in ("root_pos", "body_pos")}

    def reward_terms(self, data, action, info) -> dict[str, jax.Array]:
        p, q, v, w = self._sim_bodies(data)
        ref = self._lifted(reference_at(self.lib, info["clip"], self._time(info)), info)
        # the whole PD torque, as PHC's power term takes it: the spring kp (target - q) is the actuator's, the
        # damper -kd qdot sits on the joint (docs/HUMANOID.md), so it is in qfrc_passive
        torque = data.qfrc_actuator[self._vdof] + data.qfrc_passive[self._vdof]
        qvel = data.qvel[self._vdof]
        r, terms = R.full_body_reward(p, q, v, w, ref, torque, qvel, info["step"], self.cfg.reward)
        return {"imitation": r - terms["power"], "power": terms["power"]}  # the core sums these

    def termination(self, data, info) -> jax.Array:
        p = self._sim_bodies(data)[0]
        ref = self._lifted(reference_at(self.lib, info["clip"], self._time(info)), info)
        far = TM.full_body_termination(p, ref["body_pos"], self.cfg.termination)
        return far | (p[0, 2] < self.config.min_root_height)

    # -- API ---------------------------------------------------------------------------------------
    def reference_qpos_qvel(self, ref: dict):
        """MuJoCo qpos/qvel of a reference state (free-joint angular velocity in the body frame)."""
        maps = (self._act_dof, self._qdof, self._vdof)
        return humanoid_reference_qpos_qvel(self.init_qpos, self.mj_model.nv, maps, ref)

    def reset_at(self, clip: jax.Array, t0: jax.Array, k_next: jax.Array,
                 noise_key: jax.Array | None = None) -> State:
        """The reference state of clip `clip` at time t0 (s) (evaluation starts clips at t0 = 0, no noise)."""

        clip, t0 = jp.asarray(clip, jp.int32), jp.asarray(t0, jp.float32)
        ref = reference_at(self.lib, clip, t0)
        qpos, qvel = self.start_qpos_qvel(ref, noise_key)
        ctrl = self._ctrl_base.at[self._body_act].set(ref["dof"][self._act_dof][self._body_act])
        data = self.make_data().replace(qpos=qpos, qvel=qvel, ctrl=ctrl)
        data, contacts = self.forward(data)
        lift = jp.zeros(()) if noise_key is None else (
            self.cfg.start_noise.reference_lift * jax.random.normal(jax.random.fold_in(noise_key, 1), ()))
        info = {"rng": k_next, "step": jp.zeros((), jp.int32), "clip": clip, "t0": t0,
                "contacts": contacts, "nan": jp.zeros((), bool),
                "truncated": jp.zeros((), bool), "ref_lift": lift}
        terms = self.reward_terms(data, jp.zeros(self.action_size), info)
        metrics = {f"reward/{k}": jp.zeros(()) for k in terms}
        return State(data, self.observation(data, info), jp.zeros(()), jp.zeros(()), metrics, info)
