"""HOI imitation on the MJX core: the HOI (InterMimic-role) expert's env, humanoid + one object.

`HOIImitationEnv` tracks clips of a `MotionLibrary` whose clips all hold the scene's object (OMOMO clips of
one object, procedural priors of its categories). Reset puts the humanoid *and the object* in the reference
state at a random (clip, time) (RSI); each step scores the state with InterMimic's pure observation
(`observations.hoi_obs`, 3198 values), multiplicative reward (`rewards.hoi_reward`) and terminations
(`terminations.hoi_termination`). Actions are all 153 PD targets, fingers included.

Contact flags of the simulated bodies are contacts *with the object* (`contacts.body_contacts`'s
`object_flags`), which is what the clips' labels record; a foot on the floor is not an object contact.
`info` carries what InterMimic keeps between steps: the previous step's joint and object velocities
(energy terms) and the per-hand count of consecutive missed reference contacts (termination).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp
import numpy as np

from hoijax.assets.objects import farthest_points
from hoijax.assets.scene import OBJECT_BODY
from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.data.library import MotionLibrary
from hoijax.envs import observations as O
from hoijax.envs import rewards as R
from hoijax.envs import terminations as TM
from hoijax.envs.core import EnvConfig, StartNoise, State, actuator_maps, humanoid_reference_qpos_qvel
from hoijax.envs.imitation import ActionConfig, ClipTrackingEnv


@dataclasses.dataclass(frozen=True)
class HOIConfig:
    env: EnvConfig = EnvConfig(object_name="largetable")
    obs: O.HOIObsConfig = O.HOIObsConfig()
    reward: R.HOIRewardConfig = R.HOIRewardConfig()
    termination: TM.HOITerminationConfig = TM.HOITerminationConfig()
    min_remaining_s: float = 0.5  # RSI never starts closer than this to a clip's end
    # share of RSI starts at a clip's first frame: uniform times rarely draw it, and it is where the
    # evaluation and the composer's plans start every clip
    first_frame_prob: float = 0.0
    start_noise: StartNoise = StartNoise()  # on RSI starts in training only (`reset`; not `reset_at`)
    num_points: int = 256  # object surface samples used by the interaction terms (farthest-point subset)
    action: ActionConfig = ActionConfig()


class HOIImitationEnv(ClipTrackingEnv):
    """InterMimic's task: imitate a human-object clip with the body, the fingers and the object."""

    def __init__(self, lib: MotionLibrary, config: HOIConfig = HOIConfig(), object_points=None, mj_model=None):
        if config.env.object_name is None:
            raise ValueError("HOIImitationEnv needs a scene object: HOIConfig.env.object_name is None")
        if config.env.scene.humanoid.hands != "articulated":
            raise ValueError(f"the HOI expert drives the fingers: hands={config.env.scene.humanoid.hands!r}, "
                             "expected 'articulated'")
        if config.start_noise.reference_lift:
            raise ValueError(f"StartNoise.reference_lift = {config.start_noise.reference_lift}: the HOI env does "
                             "not shift its reference (the object's would have to move with it)")
        super().__init__(config.env, mj_model)
        if abs(lib.fps - 1.0 / self.dt) > 1e-3:
            raise ValueError(f"motion library is at {lib.fps} fps, the env's control rate is {1 / self.dt:.1f} Hz")
        if not bool(np.all(np.asarray(lib.has_object))):
            missing = [n for n, h in zip(lib.names, np.asarray(lib.has_object), strict=False) if not h]
            raise ValueError(f"every HOI clip needs an object trajectory; these have none: {missing[:5]}")
        self.lib = lib
        self.cfg = config
        m = self.mj_model
        if object_points is None:
            from hoijax.assets.objects import load_object

            object_points = load_object(config.env.object_name).surface_points
        self.object_points = jp.asarray(farthest_points(object_points, config.num_points), jp.float32)
        self._act_dof, self._qdof, self._vdof = actuator_maps(m)  # actuator -> 153-vector index, qpos, qvel
        self._rootid = np.asarray(m.body_rootid)
        self._init_reference_targets(config.action)
        self._obj_id = m.body(OBJECT_BODY).id
        jnt = m.body(OBJECT_BODY).jntadr[0]
        self._obj_qpos, self._obj_qvel = int(m.jnt_qposadr[jnt]), int(m.jnt_dofadr[jnt])

    # -- reading the simulation --------------------------------------------------------------------------
    def sim_state(self, data, info) -> dict[str, jax.Array]:
        """The simulated quantities the HOI observation, reward and termination read."""
        p, q, v, w = O.body_state(self._rootid, data, self.body_ids)
        op, oq, ov, ow = (x[0] for x in O.body_state(self._rootid, data, np.array([self._obj_id])))
        dof_vel = jp.zeros(names.NUM_DOF).at[self._act_dof].set(data.qvel[self._vdof])
        c = info["contacts"]
        return {"body_pos": p, "body_quat": q, "body_vel": v, "body_angvel": w, "body_contact": c["object_flags"],
                "contact_force": c["body_force"], "dof_vel": dof_vel,
                "object_pos": op, "object_quat": oq, "object_vel": ov, "object_angvel": ow}

    @staticmethod
    def _carried(sim: dict) -> dict[str, jax.Array]:
        return {k: sim[k] for k in ("dof_vel", "object_vel", "object_angvel")}

    def _reference(self, info) -> dict:
        return O.reference_frames(self.lib, info["clip"], self._time(info), np.zeros(1), self.dt)

    # -- pure hooks ---------------------------------------------------------------------------------------
    def pd_targets(self, action: jax.Array, info: dict | None = None) -> jax.Array:
        """153 normalised targets (body and fingers) -> PD targets, absolute or residual (ActionConfig)."""
        if self.cfg.action.mode == "residual":
            ref, delta = self._residual_targets(action, info)
            return ref + delta
        return super().pd_targets(action, info)

    def observation(self, data, info) -> jax.Array:
        steps = np.asarray(self.cfg.obs.future_steps)
        ref = O.reference_frames(self.lib, info["clip"], self._time(info), steps, self.dt)
        return O.hoi_obs(self.sim_state(data, info), ref, self.object_points, self.cfg.obs)

    def reward_terms(self, data, action, info) -> dict[str, jax.Array]:
        ref = jax.tree_util.tree_map(lambda x: x[0], self._reference(info))
        r, terms = R.hoi_reward(self.sim_state(data, info), info["prev"], ref, self.object_points,
                                info["step"], self.cfg.reward)
        return {"imitation": r}

    def before_scoring(self, data, info) -> dict:
        ref = jax.tree_util.tree_map(lambda x: x[0], self._reference(info))
        sim = self.sim_state(data, info)
        done, counter, _ = TM.hoi_termination(sim, ref, self.object_points, info["contact_miss"],
                                                self.cfg.termination)
        return {**info, "contact_miss": counter, "hoi_done": done}

    def after_scoring(self, data, info) -> dict:
        return {**info, "prev": self._carried(self.sim_state(data, info))}

    def termination(self, data, info) -> jax.Array:
        return info["hoi_done"]

    # -- API ------------------------------------------------------------------------------------------------
    def reference_qpos_qvel(self, ref: dict):
        """MuJoCo qpos/qvel of a reference state, humanoid and object (free-joint angular velocities are
        in the body frame)."""
        maps = (self._act_dof, self._qdof, self._vdof)
        qpos, qvel = humanoid_reference_qpos_qvel(self.init_qpos, self.mj_model.nv, maps, ref)
        qpos = qpos.at[self._obj_qpos:self._obj_qpos + 3].set(ref["object_pos"])
        qpos = qpos.at[self._obj_qpos + 3:self._obj_qpos + 7].set(ref["object_quat"])
        ow_local = rot.quat_rotate(rot.quat_conj(ref["object_quat"]), ref["object_angvel"])
        qvel = qvel.at[self._obj_qvel:self._obj_qvel + 3].set(ref["object_vel"])
        qvel = qvel.at[self._obj_qvel + 3:self._obj_qvel + 6].set(ow_local)
        return qpos, qvel

    def reset_at(self, clip: jax.Array, t0: jax.Array, k_next: jax.Array,
                 noise_key: jax.Array | None = None) -> State:
        """The reference state of clip `clip` at time t0 (s), body and object (StartNoise on the body's
        hinges and root with `noise_key`; the object starts exactly at its reference)."""

        clip, t0 = jp.asarray(clip, jp.int32), jp.asarray(t0, jp.float32)
        info = {"rng": k_next, "step": jp.zeros((), jp.int32), "clip": clip, "t0": t0}
        ref = jax.tree_util.tree_map(lambda x: x[0], self._reference(info))
        qpos, qvel = self.start_qpos_qvel(ref, noise_key)
        ctrl = ref["dof"][self._act_dof]
        data = self.make_data().replace(qpos=qpos, qvel=qvel, ctrl=ctrl)
        data, contacts = self.forward(data)
        info |= {"contacts": contacts, "nan": jp.zeros((), bool),
                 "truncated": jp.zeros((), bool), "contact_miss": jp.zeros(2, jp.int32),
                 "hoi_done": jp.zeros((), bool)}
        info["prev"] = self._carried(self.sim_state(data, info))
        terms = self.reward_terms(data, jp.zeros(self.action_size), info)
        metrics = {f"reward/{k}": jp.zeros(()) for k in terms}
        return State(data, self.observation(data, info), jp.zeros(()), jp.zeros(()), metrics, info)
