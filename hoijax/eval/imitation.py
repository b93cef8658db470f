"""Imitation metrics of a controller on clips, in MuJoCo C on the CPU (issue 5's eval-expert).

Each clip is played from its first frame (reference state: pose and velocities) for its whole length
(`start_crops`: from several frames);
the controller gives PD targets every control step. Per clip: success (the clip completes without any
tracked body more than 0.25 m from the reference, PHC's termination), mean per-joint position error
(MPJPE, mm, over the 22 body bodies, frames before termination), the same error with both poses taken
relative to their root (PHC's local MPJPE, which leaves out global drift), the duration tracked (s) and,
for a failed clip, the criterion that ended it (`FAILURES`).

`pd_tracking` is the controller that needs no training: the PD target is the reference's next pose.
It is the floor every trained expert must beat: gravity and contacts break open-loop tracking within
a second or two on dynamic clips.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import NamedTuple

import mujoco
import numpy as np

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.data.clip import MotionClip, crop, kinematics
from hoijax.envs.core import actuator_maps

TRACKED = np.array([names.BODY_INDEX[b] for b in ("Pelvis", *names.BODY_JOINTS)])
# the criterion that ended a failed clip, checked in this order ("" when it completed): a non-finite state,
# the body error past the rule's bound, the root below its height, the object past its bound
FAILURES = ("nonfinite", "body", "root_height", "object")


@dataclasses.dataclass(frozen=True)
class ClipResult:
    clip: str
    success: bool
    mpjpe_mm: float
    duration_s: float
    frames: int
    mpjpe_local_mm: float = float("nan")  # root-relative (PHC's E_mpjpe); global drift left out
    failure: str = ""  # which of FAILURES ended the clip; "" when it completed


def joint_errors(sim_pos, ref_pos):
    """Mean per-joint position error of one frame, global and root-relative (PHC's E_g-mpjpe and
    E_mpjpe), over the last-but-one axis; joint 0 is the root. Works on numpy and jax arrays."""
    glob = (((sim_pos - ref_pos) ** 2).sum(-1) ** 0.5).mean(-1)
    rel = (sim_pos - sim_pos[..., :1, :]) - (ref_pos - ref_pos[..., :1, :])
    return glob, ((rel ** 2).sum(-1) ** 0.5).mean(-1)


def reference_state(m: mujoco.MjModel, d: mujoco.MjData, clip: MotionClip, kin, n: int) -> None:
    """Put d in the clip's frame n: root pose, hinge angles, root and hinge velocities."""
    act_dof, qadr, vadr = actuator_maps(m)
    d.qpos[:3], d.qpos[3:7] = clip.root_pos[n], clip.root_quat[n]
    d.qpos[qadr] = np.asarray(clip.dof)[n, act_dof]
    dof_vel = np.gradient(np.unwrap(np.asarray(clip.dof), axis=0), 1.0 / clip.fps, axis=0)
    d.qvel[:] = 0.0
    d.qvel[:3] = kin.body_vel[n, 0]
    d.qvel[3:6] = np.asarray(rot.quat_rotate(rot.quat_conj(np.asarray(clip.root_quat[n])), kin.body_angvel[n, 0]))
    d.qvel[vadr] = dof_vel[n, act_dof]
    mujoco.mj_forward(m, d)


def pd_tracking(m: mujoco.MjModel, clip: MotionClip) -> Callable[[int, mujoco.MjData], np.ndarray]:
    """Controller: PD targets = the reference's hinge angles at the next frame (no learning)."""
    act_dof, _, _ = actuator_maps(m)
    dof = np.asarray(clip.dof)
    return lambda n, d: dof[min(n + 1, len(dof) - 1), act_dof]


@dataclasses.dataclass(frozen=True)
class SuccessRule:
    """When a clip counts as failed: PHC's rule (any tracked body > 0.25 m) for the full-body expert;
    InterMimic's terminations (mean body error > 0.5 m, root below 0.3 m) plus the object more than 0.3 m
    (mean over its surface points) from its reference for the HOI expert."""

    body_reduce: str = "max"  # "max" (PHC) or "mean" (InterMimic) over the tracked bodies
    max_body_error: float = 0.25
    min_root_height: float = 0.0
    max_object_error: float | None = None  # m; None: the object is not judged

    def __post_init__(self):
        if self.body_reduce not in ("max", "mean"):
            raise ValueError(f"SuccessRule.body_reduce {self.body_reduce!r}; expected 'max' or 'mean'")


PHC_RULE = SuccessRule()
UHC_RULE = SuccessRule("mean", 0.5)  # the success criterion UHC's and PHC's papers report (mean body error)
HOI_RULE = SuccessRule("mean", 0.5, 0.3, 0.3)
FULL_BODY_RULES = {"phc": PHC_RULE, "uhc": UHC_RULE}  # eval-expert --rule


def _object_joint(m: mujoco.MjModel):
    from hoijax.assets.scene import OBJECT_BODY

    if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY) < 0:
        return None
    b = m.body(OBJECT_BODY)
    return b.id, int(m.jnt_qposadr[b.jntadr[0]]), int(m.jnt_dofadr[b.jntadr[0]])


def object_reference_state(m: mujoco.MjModel, d: mujoco.MjData, clip: MotionClip, n: int) -> None:
    """Put the scene object at the clip's object pose of frame n (velocities by finite differences)."""
    _, qadr, vadr = _object_joint(m)
    pos, quat = np.asarray(clip.object_pos), np.asarray(clip.object_quat)
    d.qpos[qadr:qadr + 3], d.qpos[qadr + 3:qadr + 7] = pos[n], quat[n]
    n1 = min(n + 1, clip.num_frames - 1)
    n0 = n1 - 1 if n1 > 0 else 0
    d.qvel[vadr:vadr + 3] = (pos[n1] - pos[n0]) * clip.fps
    dq = rot.quat_mul(quat[n1], rot.quat_conj(quat[n0]))
    w = np.asarray(rot.quat_to_axis_angle(dq)) * clip.fps
    d.qvel[vadr + 3:vadr + 6] = np.asarray(rot.quat_rotate(rot.quat_conj(quat[n]), w))
    mujoco.mj_forward(m, d)


def hand_body_sides(m: mujoco.MjModel) -> dict[int, str]:
    """Model body id -> "L_hand" / "R_hand" for every hand body (wrist and fingers) the model has."""
    return {m.body(b).id: f"{side}_hand" for side, bodies in names.HAND_BODIES.items() for b in bodies
            if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) >= 0}


def object_contact_forces(m: mujoco.MjModel, d: mujoco.MjData, object_body: int,
                          hand: dict[int, str] | None = None) -> dict[str, float]:
    """Normal force (N) on the object body from each side of its contacts, summed: the left hand (wrist and
    fingers), the right hand, the rest of the humanoid and the world (floor). `hand`: `hand_body_sides(m)`,
    computed once by a caller that asks every step."""
    hand = hand_body_sides(m) if hand is None else hand
    out = {"L_hand": 0.0, "R_hand": 0.0, "body": 0.0, "world": 0.0}
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
        if object_body not in (b1, b2):
            continue
        other = b2 if b1 == object_body else b1
        mujoco.mj_contactForce(m, d, i, f6)
        key = "world" if other == 0 else hand.get(other, "body")
        out[key] += abs(float(f6[0]))
    return out


def evaluate_clip(m: mujoco.MjModel, clip: MotionClip, offsets, controller, n_substeps: int,
                  max_distance: float = 0.25, rule: SuccessRule | None = None, object_points=None,
                  trace: list | None = None) -> ClipResult:
    """Play `clip` under `controller(m, clip) -> act(n, d)` in MuJoCo C; see the module docstring.
    With an object in the model and the clip, the object starts at its reference pose too; `rule`
    (default PHC's with `max_distance`) says when the clip has failed. A `trace` list gets one record per
    control step played, the failing one included: the body errors and the worst body; with an object, its
    surface error, position against the reference's and the contact forces on it (`object_contact_forces`)."""
    rule = rule or dataclasses.replace(PHC_RULE, max_body_error=max_distance)
    kin = kinematics(clip, offsets)
    d = mujoco.MjData(m)
    reference_state(m, d, clip, kin, 0)
    obj = _object_joint(m) if clip.has_object else None
    if obj is not None:
        object_reference_state(m, d, clip, 0)
    if rule.max_object_error is not None and (obj is None or object_points is None):
        raise ValueError(f"clip {clip.name}: the rule judges the object, but the model or clip has none "
                         "(or no object_points were given)")
    act = controller(m, clip)
    body_ids = np.array([m.body(b).id for b in names.BODY_NAMES])
    errs, local_errs, n_done = [], [], 0
    pts = None if object_points is None else np.asarray(object_points)
    failure = ""
    hands = hand_body_sides(m) if trace is not None and obj is not None else None
    for n in range(clip.num_frames - 1):
        d.ctrl[:] = act(n, d)
        mujoco.mj_step(m, d, nstep=n_substeps)
        dist = np.linalg.norm(d.xpos[body_ids][TRACKED] - kin.body_pos[n + 1, TRACKED], axis=-1)
        body_err = dist.max() if rule.body_reduce == "max" else dist.mean()
        o_err = 0.0
        if rule.max_object_error is not None:
            R_sim = d.xmat[obj[0]].reshape(3, 3)
            R_ref = np.asarray(rot.quat_to_mat(np.asarray(clip.object_quat[n + 1])))
            o_err = np.linalg.norm(pts @ R_sim.T + d.xpos[obj[0]] - (pts @ R_ref.T + clip.object_pos[n + 1]),
                                   axis=-1).mean()
        checks = (not (np.all(np.isfinite(dist)) and np.isfinite(o_err)), body_err > rule.max_body_error,
                  d.xpos[body_ids[0], 2] < rule.min_root_height,
                  rule.max_object_error is not None and o_err > rule.max_object_error)
        if trace is not None:
            rec = {"frame": n + 1, "body_err_mean_m": float(dist.mean()), "body_err_max_m": float(dist.max()),
                   "worst_body": names.BODY_NAMES[int(TRACKED[int(np.argmax(dist))])],
                   "root_z_m": float(d.xpos[body_ids[0], 2])}
            if obj is not None:
                forces = object_contact_forces(m, d, obj[0], hands)
                rec |= {"object_pos": d.xpos[obj[0]].round(4).tolist(),
                        "object_pos_ref": np.asarray(clip.object_pos[n + 1]).round(4).tolist(),
                        "contact_force_N": {k: round(v, 2) for k, v in forces.items()}}
                if rule.max_object_error is not None:
                    rec["object_err_m"] = float(o_err)
            trace.append(rec)
        if any(checks):
            failure = FAILURES[checks.index(True)]
            break
        errs.append(dist.mean())
        local_errs.append(joint_errors(d.xpos[body_ids][TRACKED], kin.body_pos[n + 1, TRACKED])[1])
        n_done = n + 1
    ok = n_done == clip.num_frames - 1
    mm = (lambda e: 1000.0 * float(np.mean(e)) if e else float("nan"))
    return ClipResult(clip.name, ok, mm(errs), n_done / clip.fps, clip.num_frames, mm(local_errs), failure)


class _MjView(NamedTuple):
    """The MjData fields the envs' observation functions read, as a pytree a jitted function takes."""

    xpos: np.ndarray
    xquat: np.ndarray
    cvel: np.ndarray
    subtree_com: np.ndarray
    qvel: np.ndarray


def mj_view(d: mujoco.MjData) -> _MjView:
    return _MjView(d.xpos.copy(), d.xquat.copy(), d.cvel.copy(), d.subtree_com.copy(), d.qvel.copy())


def mj_step_info(env, m: mujoco.MjModel, d: mujoco.MjData, n: int) -> dict:
    """The env's per-step info of a one-clip library at control step n, for the MuJoCo C state d: what its
    `observation` reads besides the state (the clock and the body contacts)."""
    import jax.numpy as jp

    from hoijax.envs.contacts import mujoco_body_contacts

    c = mujoco_body_contacts(env.contact_index, m, d)
    return {"clip": jp.zeros((), jp.int32), "t0": jp.zeros(()), "step": jp.asarray(n, jp.int32),
            "contacts": {k: jp.asarray(v) for k, v in c.items()}}


def policy_controller(env, pcfg, policy, norm):
    """Controller for `evaluate_clip`: the expert's deterministic action from the env's own observation
    of the MuJoCo C state (the same pure functions as in MJX training), mapped to PD targets by the env.
    Play it on `env.mj_model`."""
    import jax

    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.library import build_library
    from hoijax.experts.policy import env_action

    @jax.jit
    def act_fn(lib, view, info):
        obs = env.bind(lib).observation(view, info)
        return env.bind(lib).pd_targets(env_action(policy, norm, obs, pcfg), info)

    def controller(m, clip):
        lib = build_library([clip], fitted_skeleton().offsets)

        def act(n, d):
            return np.asarray(act_fn(lib, mj_view(d), mj_step_info(env, m, d, n)))

        return act

    return controller


def evaluate_mjx(env, act, rule: SuccessRule = PHC_RULE, object_points=None) -> list[ClipResult]:
    """Every clip of `env.lib` at once in MJX (vmapped over clips, one jitted scan), each from its first
    frame for its whole length, judged by `rule` like `evaluate_clip`. act(env, state) -> normalised
    action (e.g. `mjx_policy_act`, `mjx_pd_act`)."""
    import jax
    import jax.numpy as jp

    from hoijax.data.library import reference_at
    from hoijax.envs.observations import body_state, object_points_world

    lib = env.lib
    n_clips, horizon = lib.num_clips, int(np.max(np.asarray(lib.length))) - 1
    tracked = jp.asarray(TRACKED)
    pts = None if object_points is None else jp.asarray(object_points, jp.float32)
    if rule.max_object_error is not None and (pts is None or not env.has_object):
        raise ValueError("the rule judges the object, but the env has none (or no object_points were given)")

    @jax.jit
    def run(lib):
        e = env.bind(lib)
        s0 = jax.vmap(lambda c: e.reset_at(c, 0.0, jax.random.PRNGKey(0)))(jp.arange(n_clips))

        def one(s, alive, n):
            ref = reference_at(lib, s.info["clip"], (n + 1) / lib.fps)
            p = body_state(e.mj_model.body_rootid, s.data, e.body_ids)[0]
            dist = jp.linalg.norm(p[tracked] - ref["body_pos"][tracked], axis=-1)
            body_err = dist.max() if rule.body_reduce == "max" else dist.mean()
            o_err, o_bad = jp.zeros(()), jp.zeros((), bool)
            if rule.max_object_error is not None:
                oid = e.mj_model.body("object").id
                sim = object_points_world(pts, s.data.xpos[oid], s.data.xquat[oid])
                want = object_points_world(pts, ref["object_pos"], ref["object_quat"])
                o_err = jp.linalg.norm(sim - want, axis=-1).mean()
                o_bad = o_err > rule.max_object_error
            checks = jp.stack([~(jp.all(jp.isfinite(dist)) & jp.isfinite(o_err)), body_err > rule.max_body_error,
                               p[0, 2] < rule.min_root_height, o_bad])
            bad = checks.any()
            live = alive & ~bad & (n + 1 < lib.length[s.info["clip"]])
            cause = jp.where(alive & bad, jp.argmax(checks) + 1, 0)  # 1 + index into FAILURES; 0: none now
            local = joint_errors(p[tracked], ref["body_pos"][tracked])[1]
            return live, jp.where(live, dist.mean(), 0.0), jp.where(live, local, 0.0), cause

        def body(carry, n):
            s, alive, err, local, frames, cause = carry
            s = jax.vmap(e.step)(s, jax.vmap(lambda st: act(e, st))(s))
            live, d, d_local, c = jax.vmap(one, in_axes=(0, 0, None))(s, alive, n)
            return (s, live, err + d, local + d_local, frames + live, jp.where(cause == 0, c, cause)), None

        z = jp.zeros(n_clips)
        init = (s0, jp.ones(n_clips, bool), z, z, z, jp.zeros(n_clips, jp.int32))
        (_, _, err, local, frames, cause), _ = jax.lax.scan(body, init, jp.arange(horizon))
        return err, local, frames, cause

    err, local, frames, cause = (np.asarray(x) for x in run(lib))
    length = np.asarray(lib.length)
    mm = (lambda e, i: 1000.0 * float(e[i] / frames[i]) if frames[i] > 0 else float("nan"))
    return [ClipResult(lib.names[i] if lib.names else str(i), bool(frames[i] == length[i] - 1),
                       mm(err, i), float(frames[i]) / lib.fps, int(length[i]), mm(local, i),
                       FAILURES[cause[i] - 1] if cause[i] > 0 else "")
            for i in range(n_clips)]


def mjx_policy_act(pcfg, policy, norm):
    """act(env, state) for `evaluate_mjx`: the expert's deterministic action on the state's observation."""
    from hoijax.experts.policy import env_action

    return lambda env, s: env_action(policy, norm, s.obs, pcfg)


def mjx_pd_act(env, s):
    """act(env, state) for `evaluate_mjx`: PD targets at the reference's next pose (as `pd_tracking`)."""
    from hoijax.data.library import reference_at

    ref = reference_at(env.lib, s.info["clip"], s.info["t0"] + (s.info["step"] + 1) / env.lib.fps)
    if env.cfg.action.mode == "residual":
        a = (ref["dof"][env._act_dof] - env.reference_targets(s.info)) / env.cfg.action.residual_scale
    else:
        a = (ref["dof"][env._act_dof] - env._act_offset) / env._act_scale
    return a[env._body_act] if env.action_size != a.shape[0] else a


def start_crops(clips: list[MotionClip], starts: int, min_remaining_s: float = 1.0) -> list[MotionClip]:
    """Each clip from `starts` evenly spaced frames (0 first), leaving at least `min_remaining_s` to track;
    each crop is named "<clip>@<frame>". One start per clip is PHC's protocol (from frame 0); several
    average over where a deterministic policy happens to fail, so checkpoints compare with less noise."""
    if starts < 1:
        raise ValueError(f"starts must be >= 1, got {starts}")
    if starts == 1:
        return list(clips)
    out = []
    for c in clips:
        last = max(c.num_frames - 1 - int(round(min_remaining_s * c.fps)), 0)
        for s in sorted({int(x) for x in np.linspace(0, last, starts).round()}):
            out.append(dataclasses.replace(crop(c, s), name=f"{c.name}@{s}"))
    return out


def successes_by_start(results: list[ClipResult]) -> list[list[int]] | None:
    """[successes, starts] for each start index of `start_crops` ("<clip>@<frame>": a clip's k-th earliest
    frame is index k), or None when the results are not start crops: where in the clips an expert fails."""
    by_clip: dict[str, list[tuple[int, bool]]] = {}
    for r in results:
        clip, at, frame = r.clip.rpartition("@")
        if not at or not frame.isdigit():
            return None
        by_clip.setdefault(clip, []).append((int(frame), r.success))
    out: list[list[int]] = []
    for starts in by_clip.values():
        for k, (_, ok) in enumerate(sorted(starts)):
            if k == len(out):
                out.append([0, 0])
            out[k][0] += int(ok)
            out[k][1] += 1
    return out


def repeat_band(lifts: list[float], runs: list[list[ClipResult]]) -> dict:
    """The spread of a set of results under repeats (eval-expert --repeats; runs[k][i]: clip i in repeat k, played
    with every clip lifted lifts[k]): each repeat's success rate and MPJPE, the rates' range and mean, and per clip
    the share of repeats it completed."""
    names = [r.clip for r in runs[0]]
    if len(lifts) != len(runs) or any([r.clip for r in rs] != names for rs in runs):
        raise ValueError("repeat_band: every repeat must play the same clips in the same order, one per lift")
    rates = [float(np.mean([r.success for r in rs])) for rs in runs]
    return {"repeats": [{"reference_lift": round(float(dz), 9), "success_rate": rate,
                         "mpjpe_mm": float(np.nanmean([r.mpjpe_mm for r in rs]))}
                        for dz, rate, rs in zip(lifts, rates, runs, strict=True)],
            "success_rate_range": [min(rates), max(rates)], "success_rate_mean": float(np.mean(rates)),
            "success_fraction": [float(np.mean([rs[i].success for rs in runs])) for i in range(len(names))]}


def summarize(results: list[ClipResult]) -> dict:
    """The headline figures of a set of clip results, with how many failed by each criterion (and, for
    start crops, the successes by start index)."""
    out = {"clips": len(results), "success_rate": float(np.mean([r.success for r in results])),
           "mpjpe_mm": float(np.nanmean([r.mpjpe_mm for r in results])),
           "mpjpe_local_mm": float(np.nanmean([r.mpjpe_local_mm for r in results])),
           "mean_duration_s": float(np.mean([r.duration_s for r in results])),
           "failures": {f: n for f in FAILURES if (n := sum(r.failure == f for r in results))}}
    if (by_start := successes_by_start(results)) is not None:
        out["successes_by_start"] = by_start
    return out
