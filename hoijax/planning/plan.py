"""The planning stage's pure entry point (Sec. 3.1): prompt + HOI prior clip -> Plan.

`make_planner(...)` returns a jitted `plan(params, prior, text_emb, key) -> Plan`, vmappable over a batch
of priors/prompts/keys. Inside: respaced (or full) DDPM with classifier-free guidance, the eq. (1-2)
inpainting after every denoising step (x0 space by default, x_t space as an option), decoding to the
humanoid's 153 dof (fingers from the prior, held at their onset pose), eq. (1) again on the exact hinge
angles, FK, and the eq. (3) object trajectory from the planned wrists. `inpaint=False` gives the MDM
baseline (same model, no prior, no object).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp
import numpy as np
from flax import struct

from hoijax.body import names
from hoijax.body.fk import forward_kinematics
from hoijax.data.clip import MotionClip, resample
from hoijax.data.hoi_prior import PriorConfig, contact_anchors, interaction_onset, stored_hand_contact
from hoijax.planning import diffusion as D
from hoijax.planning import inpaint as I
from hoijax.planning import representation as rep
from hoijax.planning.denoiser import Denoiser
from hoijax.planning.object_traj import WRIST_IDS, object_trajectory, stack_anchors
from hoijax.planning.train import PlannerConfig

HAND_BODY_IDS = {s: np.array([names.BODY_INDEX[b] for b in names.HAND_BODIES[s]]) for s in "LR"}


@struct.dataclass
class Prior:
    """One HOI prior clip prepared for planning: arrays padded to the plan's window."""
    feats: jax.Array  # (W, NFEATS) raw (unnormalised) features of the prior
    root_pos: jax.Array  # (W, 3)
    root_quat: jax.Array  # (W, 4)
    dof: jax.Array  # (W, 153)
    object_pos: jax.Array  # (W, 3)
    object_quat: jax.Array  # (W, 4)
    hand_contact: jax.Array  # (W, 2) bool, stored flags of the prior (left, right)
    anchors: jax.Array  # (P, 3) object frame
    anchor_hand: jax.Array  # (P,) 0 = left, 1 = right
    n_onset: jax.Array  # () int32


@struct.dataclass
class Plan:
    """A planned HOI motion at 30 fps: human reference + object pose + contact labels + onset."""
    root_pos: jax.Array  # (W, 3)
    root_quat: jax.Array  # (W, 4)
    dof: jax.Array  # (W, 153)
    object_pos: jax.Array  # (W, 3)
    object_quat: jax.Array  # (W, 4)
    foot_contact: jax.Array  # (W, 4) bool: planned contact labels of L_Ankle, L_Toe, R_Ankle, R_Toe
    hand_contact: jax.Array  # (W, 2) bool
    n_onset: jax.Array  # ()


def prepare_prior(clip: MotionClip, offsets, surface_obj: np.ndarray, window: int, hands: str = "LR",
                  lead_s: float = 1.0, cfg: PriorConfig | None = None) -> Prior:
    """A clip with an object -> Prior: 30 fps, cropped to start `lead_s` before the first hand contact,
    padded (last frame repeated) or cut to `window` frames; n_onset and contact anchors of `hands`."""
    cfg = cfg or PriorConfig()
    if not clip.has_object:
        raise ValueError(f"HOI prior clip {clip.name} has no object")
    if abs(clip.fps - 30.0) > 1e-6:
        clip = resample(clip, 30.0)
    hc = stored_hand_contact(clip)
    first = int(np.argmax(hc.any(-1))) if hc.any() else None
    if first is None:
        raise ValueError(f"HOI prior clip {clip.name} has no hand contact")
    start = max(0, first - int(round(lead_s * 30)))
    arr = lambda a: np.asarray(a)[start: start + window]
    clip = clip.replace(root_pos=arr(clip.root_pos), root_quat=arr(clip.root_quat), dof=arr(clip.dof),
                        object_pos=arr(clip.object_pos), object_quat=arr(clip.object_quat),
                        body_contact=arr(clip.body_contact), object_contact=arr(clip.object_contact))
    n_onset = interaction_onset(stored_hand_contact(clip), 30.0, cfg)
    anchors, ids = stack_anchors(contact_anchors(clip, offsets, surface_obj, n_onset, hands, cfg))
    T = clip.num_frames
    pad = lambda a: jp.asarray(np.concatenate([np.asarray(a), np.repeat(np.asarray(a)[-1:], window - T, 0)], 0))
    root_pos, root_quat, dof = pad(clip.root_pos), pad(clip.root_quat), pad(clip.dof)
    feats = _prior_features(jp.asarray(offsets, jp.float32), root_pos, root_quat, dof)
    return Prior(feats, root_pos, root_quat, dof, pad(clip.object_pos), pad(clip.object_quat),
                 pad(stored_hand_contact(clip)), jp.asarray(anchors), jp.asarray(ids),
                 jp.asarray(n_onset, jp.int32))


@jax.jit
def _prior_features(offsets, root_pos, root_quat, dof):
    P, _ = forward_kinematics(offsets, root_pos, root_quat, dof)
    return rep.encode(root_pos, root_quat, dof, rep.foot_contacts(P, 30.0), 30.0)


@dataclasses.dataclass(frozen=True)
class SamplingConfig:
    respace: int | None = 50  # None: the full 1000-step chain
    guidance: float = 2.5
    inpaint_space: str = "x0"  # "x0" (MDM's editing) or "xt" (the known part re-noised to x_t, RePaint-style)
    inpaint: bool = True  # False: the MDM baseline (no prior, no object)
    # eq. (1) acts at the steps with t < inpaint_from_t; the default (every step) is the paper's. Lower values
    # let the text set the free joints' motion at the noisiest steps before the prior constrains the plan.
    inpaint_from_t: int = 1000
    # the J_int hold of eq. (1) at the steps with t < hold_from_t, the prefix still at t < inpaint_from_t;
    # None: the same step as the prefix. Separating them shows which half of the constraint sets the motion.
    hold_from_t: int | None = None


def make_planner(cfg: PlannerConfig, norm: dict, offsets, sampling: SamplingConfig = SamplingConfig()):
    """plan(params, prior, text_emb, key) -> Plan, jitted; vmap it for a batch of plans."""
    if not 1 <= sampling.inpaint_from_t <= cfg.diffusion.num_steps:
        raise ValueError(f"inpaint_from_t must be in [1, {cfg.diffusion.num_steps}], "
                         f"got {sampling.inpaint_from_t}")
    hold_from_t = sampling.inpaint_from_t if sampling.hold_from_t is None else sampling.hold_from_t
    if not 1 <= hold_from_t <= cfg.diffusion.num_steps:
        raise ValueError(f"hold_from_t must be in [1, {cfg.diffusion.num_steps}], got {hold_from_t}")
    if sampling.inpaint_space not in ("x0", "xt"):
        raise ValueError(f"inpaint_space must be 'x0' or 'xt', got {sampling.inpaint_space!r}")
    model = Denoiser(cfg.denoiser)
    sched = D.make_schedule(cfg.diffusion, sampling.respace)
    mean, std = jp.asarray(norm["mean"]), jp.asarray(norm["std"])
    offsets = jp.asarray(offsets, jp.float32)
    W = cfg.window

    def plan(params, prior: Prior, text_emb, key) -> Plan:
        k_s, k_n = jax.random.split(key)
        ref = (prior.feats - mean) / std

        def denoise(x, t, drop):
            text = jp.broadcast_to(text_emb, (x.shape[0],) + text_emb.shape[-1:])
            return model.apply({"params": params}, x, t, text, drop)

        x0_fn = D.guided(denoise, sampling.guidance)
        project = replace = None
        parts = lambda k: (sched.timesteps[k] < sampling.inpaint_from_t, sched.timesteps[k] < hold_from_t)
        if sampling.inpaint and sampling.inpaint_space == "x0":
            def project(x0, x_t, k):
                return I.inpaint_features(x0[0], ref, prior.n_onset, *parts(k))[None]
        elif sampling.inpaint:
            def replace(x_prev, k):  # x_t space (RePaint): the known part of x_{k-1} is the prior noised to k-1
                noise = jax.random.normal(jax.random.fold_in(k_n, k), ref.shape)
                known = jp.where(k > 0, D.q_sample(sched, ref, jp.maximum(k - 1, 0), noise), ref)
                return I.inpaint_features(x_prev[0], known, prior.n_onset, *parts(k))[None]
        feats = D.sample(x0_fn, sched, (1, W, rep.NFEATS), k_s, project, replace_prev=replace)[0] * std + mean
        yaw0 = rep.heading(prior.root_quat[0])
        root_pos, root_quat, body_dof, foot = rep.decode(feats, 30.0, prior.root_pos[0], yaw0)
        foot = foot > 0.5  # the denoised 0/1 channels come back continuous: the plan's labels are booleans
        if not sampling.inpaint:
            dof = rep.full_dof(body_dof, prior.dof[0][np.array(names.FINGER_DOF)][None].repeat(W, 0))
            none = jp.zeros((W, 3)), jp.tile(jp.array([1.0, 0, 0, 0]), (W, 1))
            return Plan(root_pos, root_quat, dof, *none, foot, jp.zeros((W, 2), bool), jp.asarray(-1))
        n = jp.arange(W)
        held = I.inpainting_target(prior.dof, prior.n_onset)  # fingers: the prior's, held from the onset
        dof = rep.full_dof(body_dof, held[:, np.array(names.FINGER_DOF)])
        dof = I.inpaint_dof(dof, prior.dof, prior.n_onset)  # eq. (1) on the exact hinge angles
        before = (n < prior.n_onset)[:, None]
        root_pos = jp.where(before, prior.root_pos, root_pos)
        root_quat = jp.where(before, prior.root_quat, root_quat)
        pos, quat = forward_kinematics(offsets, root_pos, root_quat, dof)
        ref_pos, ref_quat = forward_kinematics(offsets, prior.root_pos, prior.root_quat, prior.dof)
        w = np.array([WRIST_IDS["L"], WRIST_IDS["R"]])
        obj_pos, obj_quat = object_trajectory(prior.anchors, prior.anchor_hand, prior.object_pos,
                                              prior.object_quat, ref_pos[:, w], ref_quat[:, w], pos[:, w],
                                              quat[:, w], prior.n_onset)
        holding = jp.stack([jp.any(prior.anchor_hand == 0), jp.any(prior.anchor_hand == 1)])
        hand_contact = jp.where(before, prior.hand_contact, holding[None])
        return Plan(root_pos, root_quat, dof, obj_pos, obj_quat, foot, hand_contact, prior.n_onset)

    return jax.jit(plan)
