"""The MJX environment core: State pytree, PD-target actions, physics substeps, NaN guard.

An env is unbatched (`reset(rng) -> State`, `step(state, action) -> State`); batch it with
jax.vmap at the edge. Tasks (imitation, composer) subclass `HumanoidEnv` and override the pure
hooks `observation`, `reward_terms` and `termination` (and `before_scoring` / `after_scoring` for state
they carry in `info` between steps); the core's own task is "stay upright". Physics goes through
`forward` and `simulate`: MJX, or MuJoCo C on the CPU for an env made by `on_host` (envs/host.py).
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import jax
import jax.numpy as jp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from hoijax.assets.humanoid import actuated_bodies
from hoijax.assets.scene import OBJECT_BODY, SceneConfig, build_model
from hoijax.body import names
from hoijax.envs.contacts import ContactIndex, body_contacts, warp_body_contacts


@struct.dataclass
class State:
    """Environment state (mujoco_playground's six fields)."""

    data: mjx.Data
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    metrics: dict[str, jax.Array]
    info: dict[str, Any]


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    object_name: str | None = "largetable"
    scene: SceneConfig = SceneConfig()
    episode_length: int = 300  # control steps (10 s at 30 Hz), the paper's episode
    min_root_height: float = 0.3  # m: below this the humanoid has fallen
    max_qvel: float = 1e3  # divergence guard: |qvel| above this counts as blown up
    object_pos: tuple[float, float, float] = (0.8, 0.0, 0.0)  # object placed in front, on the floor
    # MJX implementation: "jax" (MJX's own) or "warp" (MuJoCo Warp kernels called from JAX; CUDA GPUs, and
    # CPU for tests; needs warp-lang and a sparse Jacobian, docs/BENCHMARKS.md)
    impl: str = "jax"
    # warp: the envs stepped together. Warp keeps one contact list for all of them, sized nworld x the scene's
    # max_contact_points; more envs than this drop contacts (with Warp's overflow warning)
    nworld: int = 1
    # warp: constraint rows per env (None: 8 x max_contact_points + nu; Warp does not cap the contacts as MJX's
    # JAX impl does, and a 60 Hz batch of 8192 under random actions reached 509 rows in one env)
    njmax: int | None = None

    def __post_init__(self):
        if self.impl not in ("jax", "warp"):
            raise ValueError(f"EnvConfig.impl = {self.impl!r}; expected 'jax' or 'warp'")
        if self.nworld < 1:
            raise ValueError(f"EnvConfig.nworld = {self.nworld!r}; expected >= 1")
        if self.impl == "warp" and self.scene.jacobian != "sparse":
            raise ValueError(f"EnvConfig.impl = 'warp' needs SceneConfig.jacobian = 'sparse' (MuJoCo Warp has no "
                             f"dense Jacobian above nv 60), got {self.scene.jacobian!r}")


@dataclasses.dataclass(frozen=True)
class StartNoise:
    """Gaussian noise on a reference-state start (standard deviations): the policy then learns to recover
    from states slightly off its reference instead of only those it was started in. 0 everywhere: exact RSI.
    """

    angle: float = 0.0  # rad, on every actuated hinge's angle
    angle_vel: float = 0.0  # rad/s, on every actuated hinge's velocity
    root_vel: float = 0.0  # m/s, on the root's linear velocity
    # m: the whole reference is shifted up or down by one draw per episode (the start state is not): a
    # planned motion's feet are never exactly on the floor, and a reference 8 mm higher costs the CPU expert
    # 4 of its 17 / 20 completions (docs/EXPERTS.md). Full-body env only.
    reference_lift: float = 0.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not v >= 0.0:
                raise ValueError(f"StartNoise.{f.name} = {v!r}; expected a standard deviation >= 0")

    @property
    def off(self) -> bool:
        return all(getattr(self, f.name) == 0.0 for f in dataclasses.fields(self))


def perturb_start(qpos: jax.Array, qvel: jax.Array, key: jax.Array, noise: StartNoise, qdof, vdof):
    """qpos/qvel with StartNoise added: hinge angles at qpos[qdof], hinge velocities at qvel[vdof], root
    linear velocity at qvel[:3] (the free joint's first three velocity entries)."""
    ka, kv, kr = jax.random.split(key, 3)
    qdof, vdof = np.asarray(qdof), np.asarray(vdof)
    qpos = qpos.at[qdof].add(noise.angle * jax.random.normal(ka, (len(qdof),)))
    qvel = qvel.at[vdof].add(noise.angle_vel * jax.random.normal(kv, (len(vdof),)))
    return qpos, qvel.at[:3].add(noise.root_vel * jax.random.normal(kr, (3,)))


def pd_action_map(m: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """PD target = offset + scale * action (PHC): offset = range midpoint, scale = half range."""
    rng = m.actuator_trnid[:, 0]
    lo, hi = m.jnt_range[rng, 0], m.jnt_range[rng, 1]
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def actuator_maps(m: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per actuator: its index in the 153-vector (names.DOF_NAMES), its joint's qpos and qvel address."""
    dof_name = {n: i for i, n in enumerate(names.DOF_NAMES)}
    joints = [m.joint(int(j)) for j in m.actuator_trnid[:, 0]]
    return (np.array([dof_name[j.name] for j in joints]), np.array([m.jnt_qposadr[j.id] for j in joints]),
            np.array([m.jnt_dofadr[j.id] for j in joints]))


def humanoid_reference_qpos_qvel(init_qpos, nv: int, maps, ref: dict):
    """qpos/qvel (humanoid part; the rest from init_qpos, zero velocity) of a reference state: root pose,
    hinge angles and velocities (free-joint angular velocity in the body frame, MuJoCo's convention)."""
    from hoijax.body import rotations as rot

    act_dof, qdof, vdof = maps
    qpos = init_qpos.at[:3].set(ref["root_pos"]).at[3:7].set(ref["root_quat"])
    qpos = qpos.at[qdof].set(ref["dof"][act_dof])
    w_local = rot.quat_rotate(rot.quat_conj(ref["root_quat"]), ref["body_angvel"][0])
    qvel = jp.zeros(nv).at[:3].set(ref["body_vel"][0]).at[3:6].set(w_local)
    return qpos, qvel.at[vdof].set(ref["dof_vel"][act_dof])


def standing_height(m: mujoco.MjModel) -> float:
    """Pelvis height that puts the lowest humanoid geom point on z = 0 in the rest pose."""
    d = mujoco.MjData(m)
    d.qpos[2] = 0.0
    mujoco.mj_forward(m, d)
    lowest = 0.0
    for g in range(m.ngeom):
        b = m.geom_bodyid[g]
        if b == 0 or m.body(b).name == OBJECT_BODY:
            continue
        lowest = min(lowest, _geom_bottom(m, d, g))
    return -lowest


def _geom_bottom(m, d, g) -> float:
    t, size, pos, mat = m.geom_type[g], m.geom_size[g], d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return float(pos[2] - np.abs(mat[2]) @ size)
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return float(pos[2] - abs(mat[2, 2]) * size[1] - size[0])
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return float(pos[2] - size[0])
    if t == mujoco.mjtGeom.mjGEOM_MESH:
        return float(pos[2] - m.geom_rbound[g])
    return float(pos[2])


def object_floor_height(m: mujoco.MjModel) -> float:
    """Object-body height that rests its lowest hull vertex on z = 0 (identity orientation)."""
    lowest = np.inf
    for mid in range(m.nmesh):
        v0, nv = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
        verts = m.mesh_vert[v0:v0 + nv]
        g = int(np.nonzero((m.geom_type == mujoco.mjtGeom.mjGEOM_MESH) & (m.geom_dataid == mid))[0][0])
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, m.geom_quat[g])
        lowest = min(lowest, float((verts @ mat.reshape(3, 3).T + m.geom_pos[g])[:, 2].min()))
    return -lowest


def put_mjx_model(m: mujoco.MjModel, impl: str = "jax") -> mjx.Model:
    """The MJX model of m; warp: without Warp's per-step print when the solver uses all its iterations (MJX's
    JAX solver stops there silently, and so does MuJoCo C)."""
    if impl == "jax":
        return mjx.put_model(m)
    import warp
    from mujoco.mjx.third_party.mujoco_warp._src.types import OverflowType

    # no banner, and no line per kernel module loaded (on stdout, they would break `--json` output)
    warp.config.quiet, warp.config.log_level = True, max(warp.config.log_level, warp.LOG_WARNING)
    mx = mjx.put_model(m, impl="warp")
    quiet = int(mx.opt._impl.warn_overflow) & ~int(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS)
    return mx.replace(opt=mx.opt.replace(_impl=mx.opt._impl.replace(warn_overflow=quiet)))


class HumanoidEnv:
    """Humanoid (+ one free object) in MJX; actions are normalised PD targets in [-1, 1]."""

    def __init__(self, config: EnvConfig | None = None, mj_model: mujoco.MjModel | None = None):
        self.config = config or EnvConfig()
        self.mj_model = mj_model or build_model(self.config.object_name, self.config.scene)
        self.mjx_model = put_mjx_model(self.mj_model, self.config.impl)
        self.n_substeps = self.config.scene.n_substeps
        m = self.mj_model
        self.has_object = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY) >= 0
        off, scale = pd_action_map(m)
        self._act_offset, self._act_scale = jp.asarray(off), jp.asarray(scale)
        self.contact_index = ContactIndex.from_model(m)
        self.body_ids = np.array([m.body(n).id for n in names.BODY_NAMES])
        self.actuated = actuated_bodies(self.config.scene.humanoid)
        q0 = np.zeros(m.nq)
        q0[2] = standing_height(m) + 0.002
        q0[3] = 1.0
        if self.has_object:
            adr = m.jnt_qposadr[m.body(OBJECT_BODY).jntadr[0]]
            q0[adr:adr + 3] = np.asarray(self.config.object_pos) + [0, 0, object_floor_height(m)]
            q0[adr + 3] = 1.0
        self.init_qpos = jp.asarray(q0)
        self.host = None  # a HostPhysics when stepped by MuJoCo C (`on_host`), else MJX

    def on_host(self, threads: int | None = None):
        """A copy of this env whose physics runs in MuJoCo C on the CPU (envs.host); the rest stays JAX."""
        from hoijax.envs.host import HostPhysics

        new = copy.copy(self)
        new.host = HostPhysics(self.mj_model, self.n_substeps, self.contact_index, threads)
        return new

    def make_data(self) -> mjx.Data:
        """Fresh MJX data of this env's model and implementation (warp: with its contact and row buffers)."""
        if self.config.impl == "jax":
            return mjx.make_data(self.mjx_model)
        cap = self.config.scene.max_contact_points if self.config.scene.max_contact_points > 0 else 128
        njmax = self.config.njmax or 8 * cap + self.mj_model.nu
        return mjx.make_data(self.mj_model, impl="warp", naconmax=self.config.nworld * cap, njmax=njmax)

    def _contacts(self, data: mjx.Data) -> dict[str, jax.Array]:
        if self.config.impl == "warp":
            return warp_body_contacts(self.contact_index, data)
        return body_contacts(self.contact_index, data)

    # -- sizes -----------------------------------------------------------------------------
    @property
    def action_size(self) -> int:
        return self.mj_model.nu

    @property
    def observation_size(self) -> int:
        return int(jax.eval_shape(self.reset, jax.random.PRNGKey(0)).obs.shape[-1])

    @property
    def dt(self) -> float:
        return self.config.scene.ctrl_dt

    # -- pure hooks --------------------------------------------------------------------------
    def observation(self, data: mjx.Data, info: dict) -> jax.Array:
        """Self state: root height, body positions/velocities relative to the root (heading-free)."""
        xpos = data.xpos[self.body_ids]
        root = xpos[0]
        rel = (xpos - root).reshape(-1)
        return jp.concatenate([root[2:3], rel, data.qvel[:6], data.qpos[7:7 + self.action_size]])

    def reward_terms(self, data: mjx.Data, action: jax.Array, info: dict) -> dict[str, jax.Array]:
        return {"alive": jp.ones(()), "power": -jp.mean(jp.abs(data.qfrc_actuator * data.qvel)) * 1e-4}

    def termination(self, data: mjx.Data, info: dict) -> jax.Array:
        """A failure: the episode ends and its value is 0 from here."""
        return data.xpos[self.body_ids[0], 2] < self.config.min_root_height

    def truncation(self, data: mjx.Data, info: dict) -> jax.Array:
        """An end that is no failure (besides the episode length: e.g. the reference clip ran out). PPO
        bootstraps the value through it, since nothing in the state announces it."""
        return jp.zeros((), bool)

    def before_scoring(self, data: mjx.Data, info: dict) -> dict:
        """Per-step bookkeeping the reward and termination read (e.g. a contact-miss counter)."""
        return info

    def after_scoring(self, data: mjx.Data, info: dict) -> dict:
        """Bookkeeping for the next step once this one is scored (e.g. velocities for finite differences)."""
        return info

    # -- API -----------------------------------------------------------------------------------
    def pd_targets(self, action: jax.Array, info: dict | None = None) -> jax.Array:
        """Normalised action -> PD targets: offset + scale * a per hinge (tasks may use the step's info)."""
        return self._act_offset + self._act_scale * jp.clip(action, -1.0, 1.0)

    def forward(self, data: mjx.Data) -> tuple[mjx.Data, dict]:
        """The quantities derived from data's state (kinematics, forces) and its contacts (body_contacts)."""
        if self.host is not None:
            return self.host.forward(data)
        data = mjx.forward(self.mjx_model, data)
        return data, self._contacts(data)

    def simulate(self, data: mjx.Data, ctrl: jax.Array) -> tuple[mjx.Data, dict]:
        """One control step of physics at PD targets ctrl, and the contacts it ends with."""
        if self.host is not None:
            return self.host.simulate(data, ctrl)
        data = self.physics_step(data, ctrl)
        return data, self._contacts(data)

    def reset(self, rng: jax.Array) -> State:
        data = self.make_data().replace(qpos=self.init_qpos, ctrl=self.pd_targets(jp.zeros(self.action_size)))
        data, contacts = self.forward(data)
        info = {"rng": rng, "step": jp.zeros((), jp.int32), "contacts": contacts,
                "nan": jp.zeros((), bool), "truncated": jp.zeros((), bool)}
        terms = self.reward_terms(data, jp.zeros(self.action_size), info)
        metrics = {f"reward/{k}": jp.zeros(()) for k in terms}
        return State(data, self.observation(data, info), jp.zeros(()), jp.zeros(()), metrics, info)

    def physics_step(self, data: mjx.Data, ctrl: jax.Array) -> mjx.Data:
        """n_substeps MJX steps at fixed PD targets."""
        data = data.replace(ctrl=ctrl)

        def body(d, _):
            return mjx.step(self.mjx_model, d), None

        data, _ = jax.lax.scan(body, data, None, length=self.n_substeps)
        return data

    def step(self, state: State, action: jax.Array) -> State:
        data, contacts = self.simulate(state.data, self.pd_targets(action, state.info))
        bad = ~(jp.isfinite(data.qpos).all() & jp.isfinite(data.qvel).all()) | (
            jp.abs(data.qvel).max() > self.config.max_qvel)
        # NaN guard: keep the last data (zeroing whatever in it is non-finite) and end the episode. Data.where
        # merges per env (MuJoCo Warp's contact list is shared by the batch and must not be merged leaf by leaf)
        old = jax.tree_util.tree_map(
            lambda x: jp.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0) if jp.issubdtype(x.dtype, jp.floating)
            else x, state.data)
        data = data.where(bad, old)
        info = {**state.info, "step": state.info["step"] + 1,
                "contacts": jax.tree_util.tree_map(lambda new, old: jp.where(bad, old, new), contacts,
                                                   state.info["contacts"]), "nan": bad}
        info = self.before_scoring(data, info)
        terms = self.reward_terms(data, action, info)
        reward = sum(terms.values())
        failed = self.termination(data, info) | bad
        truncated = ~failed & (self.truncation(data, info) | (info["step"] >= self.config.episode_length))
        metrics = {f"reward/{k}": v for k, v in terms.items()}
        info = {**self.after_scoring(data, info), "truncated": truncated}
        return state.replace(data=data, obs=self.observation(data, info),
                             reward=jp.where(bad, 0.0, reward), done=(failed | truncated).astype(jp.float32),
                             metrics=metrics, info=info)


def _batch_wide(path, tree) -> bool:
    """Whether the leaf at `path` of a batched State is MuJoCo Warp's batch-wide data (the contact list that all
    envs of the batch share) rather than a per-env array."""
    from mujoco.mjx._src.types import Impl, tree_path_to_attr_str
    from mujoco.mjx.warp import types as warp_types

    data = getattr(tree, "data", None)
    if getattr(data, "impl", None) != Impl.WARP or not path or getattr(path[0], "name", None) != "data":
        return False
    return not warp_types._BATCH_DIM["Data"].get(tree_path_to_attr_str(path[1:]), True)


def select_envs(done: jax.Array, new: State, old: State) -> State:
    """Per env of a batch (leading axis): `new` where done, else `old` (PPO's reset of ended episodes). Warp's
    batch-wide contact list stays old's: the next physics step rebuilds it."""
    def pick(path, n, o):
        if _batch_wide(path, old):
            return o
        return jp.where(done.reshape(done.shape + (1,) * (o.ndim - 1)), n, o)

    return jax.tree_util.tree_map_with_path(pick, new, old)


def take_envs(states: State, idx: jax.Array) -> State:
    """The envs `idx` of a batched State (e.g. start states drawn from a pool), Warp's batch-wide data as is."""
    return jax.tree_util.tree_map_with_path(lambda path, x: x if _batch_wide(path, states) else x[idx], states)


def mujoco_step(m: mujoco.MjModel, d: mujoco.MjData, ctrl: np.ndarray, n_substeps: int) -> None:
    """The same control step in plain MuJoCo (C), for fast CPU evaluation."""
    d.ctrl[:] = ctrl
    mujoco.mj_step(m, d, nstep=n_substeps)
