"""Interaction-consistent inpainting (eq. 1-2): the HOI prior overwrites the plan where it must.

For n < n_onset every joint (and the root) takes q_ref[n]; for n >= n_onset the interaction joints J_int
(collar/thorax, shoulder, elbow, wrist) hold q_ref[n_onset]; everything else keeps the denoised value.
One operator serves features (during sampling) and the 153-dof vector (after decoding): both are
`where(mask, target, x)` with the target read from frame min(n, n_onset) of the prior.
n_onset may be traced, so plans with different onsets vmap together.
"""

from __future__ import annotations

import jax
import jax.numpy as jp
import numpy as np

from hoijax.body import names
from hoijax.planning import representation as rep

J_INT_FEATURES = rep.joint_feature_columns(names.J_INT)  # (48,) feature columns of J_int
J_INT_DOF = np.array(names.dof_indices(names.J_INT))  # (24,) hinge indices of J_int


def inpainting_mask(num_frames: int, width: int, n_onset, int_columns) -> jax.Array:
    """(T, width) bool, eq. (2): all columns before n_onset, only `int_columns` from n_onset on."""
    n = jp.arange(num_frames)[:, None]
    is_int = jp.zeros(width, bool).at[jp.asarray(int_columns, jp.int32)].set(True)[None]
    return (n < n_onset) | ((n >= n_onset) & is_int)


def inpainting_target(q_ref, n_onset) -> jax.Array:
    """(T, width) target of eq. (1): q_ref[n] before n_onset, q_ref[n_onset] from then on."""
    idx = jp.minimum(jp.arange(q_ref.shape[0]), n_onset)
    return q_ref[idx]


def inpaint(x, q_ref, n_onset, int_columns, prefix=True, held=True) -> jax.Array:
    """Eq. (1): x with the prior's values written where the eq. (2) mask is set. x, q_ref: (T, width).

    prefix / held (bools, may be traced) switch eq. (2)'s two parts: the whole body before n_onset, and J_int
    held from n_onset on. Both on (the default) is eq. (1); a sampler may impose them from different steps.
    """
    n = jp.arange(x.shape[0])[:, None]
    mask = inpainting_mask(x.shape[0], x.shape[-1], n_onset, int_columns)
    mask = mask & jp.where(n < n_onset, jp.asarray(prefix), jp.asarray(held))
    return jp.where(mask, inpainting_target(q_ref, n_onset), x)


def inpaint_features(x, q_ref, n_onset, prefix=True, held=True):
    """Eq. (1) on planner features (T, NFEATS); J_int = the 6D rotations of the 8 interaction joints."""
    return inpaint(x, q_ref, n_onset, J_INT_FEATURES, prefix, held)


def inpaint_dof(dof, dof_ref, n_onset):
    """Eq. (1) on the humanoid's (T, 153) hinge vector: exact prior angles for J_int after the onset."""
    return inpaint(dof, dof_ref, n_onset, J_INT_DOF)
