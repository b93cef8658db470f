"""Rewards of the two imitation experts: pure functions returning (reward, info) with every term in info.

Full-body (PHC, `compute_imitation_reward` + the power reward of `HumanoidIm._compute_reward`):
    r = 0.5 exp(-100 e_p) + 0.3 exp(-10 e_r) + 0.1 exp(-0.1 e_v) + 0.1 exp(-0.1 e_w) - c_P sum_dof |tau qdot|
with e_p, e_v, e_w the mean over bodies *and* xyz components of the squared world-frame error, e_r the mean
over bodies of the squared rotation angle, c_P = 5e-4 (PHC's power_coefficient default), the power term
off for the first 3 steps as in PHC, and the sum floored at 0 (FullBodyRewardConfig.nonnegative: ours).

HOI (InterMimic, `InterMimic._compute_reward`), multiplicative r = r_body r_object r_interaction r_contact
with the weights of its omomo_train.yaml `rewardWeights`:
- r_body = exp(-30 e_p) exp(-2.5 e_r) exp(-0 e_pv) exp(-0 e_rv) exp(-2e-5 mean(qddot^2)); e_p weights each
  key body's squared error by w = exp(-5 d_ref) (d_ref its distance to the reference object; ankles and
  toes weight 1), e_r averages rotation angles weighted by 1 - w.
- r_object = exp(-5 e_op) exp(-0.1 e_or) exp(-0.1 e_opv) exp(-0 e_orv) exp(-2e-5 mean(a^2)) exp(-2e-5
  mean(alpha^2)); object position/rotation are compared in each state's own heading frame.
- r_interaction = exp(-5 * 0.5 sum_ij (w1_ij + w2_ij) |g_ij - g_ref_ij|^2), g_ij = key body i - surface
  point j, w = 1 / max(|g|^2, 0.01) normalised over all pairs.
- r_contact = r_hand_L r_hand_R exp(-5 e_other) exp(-3 e_all) exp(-1e-9 (sum |F|)^2), r_hand =
  0.5 (1 + exp(-5 e_hand)) when the reference hand touches (e_hand: the share of that hand's 16 bodies
  not touching the object in the simulation), else 1.
Accelerations are finite differences at the data rate (30 Hz) and are off for the first 2 steps.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jp
import numpy as np

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.envs.observations import (
    BODY_BODIES,
    KEY_BODIES,
    _ids,
    contact_labels,
    heading_quat_inv,
    nearest_point_vectors,
    object_points_world,
)


def quat_angle(q):
    """Rotation angle in [0, pi] of (..., 4) quaternions."""
    return 2.0 * jp.arctan2(jp.linalg.norm(q[..., 1:], axis=-1), jp.abs(q[..., 0]))


@dataclasses.dataclass(frozen=True)
class FullBodyRewardConfig:
    bodies: tuple[str, ...] = BODY_BODIES
    w_pos: float = 0.5
    w_rot: float = 0.3
    w_vel: float = 0.1
    w_ang_vel: float = 0.1
    k_pos: float = 100.0
    k_rot: float = 10.0
    k_vel: float = 0.1
    k_ang_vel: float = 0.1
    power_coefficient: float = 5e-4  # PHC env_im: power_reward True, power_coefficient 0.0005
    power_delay: int = 3  # steps: PHC zeroes the power term while progress <= 3
    # the step's reward is floored at 0 (legged_gym's only_positive_rewards): with failure terminations a
    # negative reward makes ending the episode early pay. Measured (MuJoCo C, DeepMimic run and jump, PD
    # tracking of the reference from RSI): the power term reaches -0.7 to -1.0 per step as the body falls,
    # more than the imitation terms (0.2-0.6), so an untrained policy is paid for falling fast.
    nonnegative: bool = True


def full_body_reward(body_pos, body_quat, body_vel, body_angvel, ref: dict, joint_torque, joint_vel, step=None,
                     cfg: FullBodyRewardConfig = FullBodyRewardConfig()):
    """PHC imitation reward minus its power penalty; sim (..., 52, 3|4), ref one frame (..., 52, 3|4)."""
    idx = np.asarray(_ids(cfg.bodies))
    p, q, v, w = (a[..., idx, :] for a in (body_pos, body_quat, body_vel, body_angvel))
    rp, rq, rv, rw = (ref[k][..., idx, :] for k in ("body_pos", "body_quat", "body_vel", "body_angvel"))
    e = lambda a, b: jp.mean((a - b) ** 2, axis=(-2, -1))
    r_pos = jp.exp(-cfg.k_pos * e(rp, p))
    r_rot = jp.exp(-cfg.k_rot * jp.mean(quat_angle(rot.quat_mul(rq, rot.quat_conj(q))) ** 2, -1))
    r_vel = jp.exp(-cfg.k_vel * e(rv, v))
    r_ang = jp.exp(-cfg.k_ang_vel * e(rw, w))
    power = jp.sum(jp.abs(joint_torque * joint_vel), -1)
    on = 1.0 if step is None else (jp.asarray(step) > cfg.power_delay).astype(power.dtype)
    r_power = -cfg.power_coefficient * power * on
    reward = cfg.w_pos * r_pos + cfg.w_rot * r_rot + cfg.w_vel * r_vel + cfg.w_ang_vel * r_ang + r_power
    if cfg.nonnegative:
        reward = jp.maximum(reward, 0.0)
    return reward, {"pos": r_pos, "rot": r_rot, "vel": r_vel, "ang_vel": r_ang, "power": r_power}


@dataclasses.dataclass(frozen=True)
class HOIRewardConfig:
    """InterMimic's rewardWeights (omomo_train.yaml): p r pv rv / op or opv orv / ig / cg_* / eg1-3."""

    p: float = 30.0
    r: float = 2.5
    pv: float = 0.0
    rv: float = 0.0
    op: float = 5.0
    or_: float = 0.1
    opv: float = 0.1
    orv: float = 0.0
    ig: float = 5.0
    cg_hand: float = 5.0
    cg_other: float = 5.0
    cg_all: float = 3.0
    eg1: float = 2e-5
    eg2: float = 2e-5
    eg3: float = 1e-9
    proximity_decay: float = 5.0  # 1/m: body weight exp(-k d) by distance to the object
    contact_threshold: float = 0.1
    fps: float = 30.0  # finite-difference rate of the energy terms (InterMimic's fps_data)
    energy_delay: int = 2  # steps: accelerations count only once progress > 2
    key_bodies: tuple[str, ...] = KEY_BODIES


def _heading_local(pos, root_pos, root_quat):
    """InterMimic's object position in a state's heading frame: horizontal offset from the root, absolute z."""
    rel = jp.concatenate([pos[..., :2] - root_pos[..., :2], pos[..., 2:]], -1)
    return rot.quat_rotate(heading_quat_inv(root_quat), rel)


def hoi_reward(sim: dict, prev: dict, ref: dict, object_points, step=None,
               cfg: HOIRewardConfig = HOIRewardConfig()):
    """InterMimic's multiplicative HOI reward r_body * r_object * r_interaction * r_contact.

    sim: body_pos/quat/vel/angvel (..., 52, 3|4), body_contact (..., 52), contact_force (..., 52) force
    magnitudes, dof_vel (..., 153), object_pos/quat/vel/angvel; prev: the previous step's dof_vel,
    object_vel, object_angvel; ref: one reference frame (reference_at keys, object_angvel optional);
    object_points: (N, 3) object-frame surface samples. Returns (reward, info of every term and error).
    """
    key = np.asarray(_ids(cfg.key_bodies))
    on = 1.0 if step is None else (jp.asarray(step) > cfg.energy_delay).astype(jp.float32)
    # -- body ---------------------------------------------------------------------------------------------
    pts = object_points_world(object_points, sim["object_pos"], sim["object_quat"])
    ref_pts = object_points_world(object_points, ref["object_pos"], ref["object_quat"])
    ref_d = jp.linalg.norm(nearest_point_vectors(ref["body_pos"], ref_pts), axis=-1)  # (..., 52)
    w_h = jp.exp(-cfg.proximity_decay * ref_d)
    feet = np.array([names.BODY_INDEX[b] for b in names.FOOT_BODIES])
    w_hp = w_h.at[..., feet].set(1.0)
    dp = ref["body_pos"][..., key, :] - sim["body_pos"][..., key, :]
    e_p = jp.mean(jp.sum(dp ** 2, -1) * w_hp[..., key], -1)
    angle = quat_angle(rot.quat_mul(rot.quat_conj(ref["body_quat"]), sim["body_quat"]))
    e_r = jp.mean(angle * (1.0 - w_h), -1)
    e_pv = jp.mean((ref["body_vel"] - sim["body_vel"]) ** 2, axis=(-2, -1))
    e_rv = jp.mean((ref["body_angvel"] - sim["body_angvel"]) ** 2, axis=(-2, -1))
    qdd = (sim["dof_vel"] - prev["dof_vel"]) * cfg.fps * on
    terms = {"rp": jp.exp(-cfg.p * e_p), "rr": jp.exp(-cfg.r * e_r), "rpv": jp.exp(-cfg.pv * e_pv),
             "rrv": jp.exp(-cfg.rv * e_rv), "energy": jp.exp(-cfg.eg1 * jp.mean(qdd ** 2, -1))}
    r_body = terms["rp"] * terms["rr"] * terms["rpv"] * terms["rrv"] * terms["energy"]
    # -- object -------------------------------------------------------------------------------------------
    root_q, ref_root_q = sim["body_quat"][..., 0, :], ref["body_quat"][..., 0, :]
    lp = _heading_local(sim["object_pos"], sim["body_pos"][..., 0, :], root_q)
    ref_lp = _heading_local(ref["object_pos"], ref["body_pos"][..., 0, :], ref_root_q)
    lq = rot.quat_mul(heading_quat_inv(root_q), sim["object_quat"])
    ref_lq = rot.quat_mul(heading_quat_inv(ref_root_q), ref["object_quat"])
    ref_ow = ref.get("object_angvel", jp.zeros_like(sim["object_angvel"]))
    acc = (sim["object_vel"] - prev["object_vel"]) * cfg.fps * on
    alpha = (sim["object_angvel"] - prev["object_angvel"]) * cfg.fps * on
    terms |= {"rop": jp.exp(-cfg.op * jp.mean((ref_lp - lp) ** 2, -1)),
              "ror": jp.exp(-cfg.or_ * quat_angle(rot.quat_mul(rot.quat_conj(ref_lq), lq))),
              "ropv": jp.exp(-cfg.opv * jp.mean((ref["object_vel"] - sim["object_vel"]) ** 2, -1)),
              "rorv": jp.exp(-cfg.orv * jp.mean((ref_ow - sim["object_angvel"]) ** 2, -1)),
              "object_energy": jp.exp(-cfg.eg2 * jp.mean(acc ** 2, -1))
              * jp.exp(-cfg.eg2 * jp.mean(alpha ** 2, -1))}
    r_object = terms["rop"] * terms["ror"] * terms["ropv"] * terms["rorv"] * terms["object_energy"]
    # -- interaction graph ------------------------------------------------------------------------------
    g = sim["body_pos"][..., key, None, :] - pts[..., None, :, :]
    g_ref = ref["body_pos"][..., key, None, :] - ref_pts[..., None, :, :]
    inv = lambda x: 1.0 / jp.maximum(jp.sum(x ** 2, -1), 0.01)
    norm = lambda x: x / jp.sum(x, axis=(-2, -1), keepdims=True)
    e_ig = jp.sum(jp.sum((g - g_ref) ** 2, -1) * (norm(inv(g)) + norm(inv(g_ref))), axis=(-2, -1))
    r_interaction = jp.exp(-cfg.ig * 0.5 * e_ig)
    # -- contact ------------------------------------------------------------------------------------------
    th = cfg.contact_threshold
    c = sim["body_contact"].astype(jp.float32)
    rc = contact_labels(ref["body_contact"])
    hand_r = []
    for side in "LR":
        h = np.array(_ids(names.HAND_BODIES[side]))
        ref_any = jp.any(rc[..., h] > th, -1).astype(jp.float32)
        # InterMimic's compute_cg_reward (its current form): once the reference hand touches, every body of
        # the simulated hand is asked to; e_hand is the share of the hand's bodies that do not
        e_hand = ref_any * jp.mean(jp.abs(c[..., h] - ref_any[..., None]), -1)
        hand_r.append(0.5 * (1.0 + jp.exp(-cfg.cg_hand * e_hand)) * ref_any + (1.0 - ref_any))
    other = np.array([i for i in range(names.NUM_BODIES)
                      if names.BODY_NAMES[i] not in names.HAND_BODIES["L"] + names.HAND_BODIES["R"]])
    e_other = jp.mean(jp.abs(c[..., other] - rc[..., other]) * (rc[..., other] > th), -1)
    no_contact = (c < th).astype(jp.float32)
    e_all = jp.mean(jp.abs(no_contact + rc) * (rc < -th), -1)
    f_sum = jp.sum(jp.abs(sim["contact_force"]), -1)
    terms |= {"rcg_hand_l": hand_r[0], "rcg_hand_r": hand_r[1], "rcg_other": jp.exp(-cfg.cg_other * e_other),
              "rcg_all": jp.exp(-cfg.cg_all * e_all), "contact_energy": jp.exp(-cfg.eg3 * f_sum ** 2)}
    r_contact = (terms["rcg_hand_l"] * terms["rcg_hand_r"] * terms["rcg_other"] * terms["rcg_all"]
                 * terms["contact_energy"])
    reward = r_body * r_object * r_interaction * r_contact
    info = {"r_body": r_body, "r_object": r_object, "r_interaction": r_interaction, "r_contact": r_contact,
            **terms, "body_error": jp.mean(jp.linalg.norm(dp, axis=-1), -1),
            "object_error": jp.mean(jp.linalg.norm(pts - ref_pts, axis=-1), -1)}
    return reward, info
