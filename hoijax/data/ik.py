"""Damped least-squares IK on hoijax's FK: fit root pose + 63 body hinges to target joint positions.

Frames are solved in sequence (lax.scan), each warm-started from the previous solution, with a
damping toward that solution: joint positions cannot see a limb's twist about its own axis, and the
damping keeps such unobserved rotations temporally coherent instead of letting them flip.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jp
import numpy as np

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.fk import forward_kinematics, position_jacobian

BODY_DOF = np.array(names.BODY_DOF)


def kabsch(src: jax.Array, dst: jax.Array, w: jax.Array | None = None):
    """Rotation R and translation t minimising sum w |R src + t - dst|^2 (reflection-safe)."""
    w = jp.ones(src.shape[0]) if w is None else w
    ws = w / jp.sum(w)
    cs, cd = ws @ src, ws @ dst
    H = ((src - cs) * ws[:, None]).T @ (dst - cd)
    U, _, Vt = jp.linalg.svd(H)
    d = jp.sign(jp.linalg.det(Vt.T @ U.T))
    D = jp.diag(jp.array([1.0, 1.0, 1.0]).at[2].set(d))
    R = Vt.T @ D @ U.T
    return R, cd - R @ cs


@functools.partial(jax.jit, static_argnames=("iters_first", "iters"))
def solve_sequence(offsets, targets, mask, fingers, init_root_quat, iters_first: int = 40, iters: int = 8,
                   damping: float = 1e-2, smooth: float = 3e-2, prior: float = 1e-3):
    """Fit (T, 52, 3) targets (mask (52,) selects bodies used) -> root_pos, root_quat, dof (T, 153)."""
    offsets = jp.asarray(offsets, jp.float32)
    w = mask.astype(jp.float32)

    cols = np.concatenate([np.arange(6), 6 + BODY_DOF])
    finger_idx = np.array(names.FINGER_DOF)
    reg = jp.concatenate([jp.zeros(6), jp.full(63, smooth + prior)])

    def lm(state, target, prev, n):
        """n Gauss-Newton steps with Levenberg damping, on the analytic position Jacobian."""

        def body(carry, _):
            p, q = carry
            dof = jp.zeros(153).at[BODY_DOF].set(p[6:]).at[finger_idx].set(fingers)
            pos, J = position_jacobian(offsets, p[:3], q, dof)
            J = J[:, :, cols] * w[:, None, None]
            r = (pos - target) * w[:, None]
            Jf, rf = J.reshape(-1, 69), r.reshape(-1)
            g = Jf.T @ rf + jp.concatenate([jp.zeros(6), smooth * (p[6:] - prev) + prior * p[6:]])
            H = Jf.T @ Jf + jp.diag(reg) + damping * jp.eye(69)
            step = -jp.linalg.solve(H, g)
            q = rot.quat_normalize(rot.quat_mul(rot.axis_angle_to_quat(step[3:6]), q))
            p = jp.concatenate([p[:3] + step[:3], jp.zeros(3), p[6:] + step[6:]])
            return (p, q), jp.sum(rf ** 2)

        (p, q), _ = jax.lax.scan(body, state, None, length=n)
        return p, q

    # frame 0 from the rest pose with the root placed on the target pelvis
    p0 = jp.concatenate([targets[0, 0], jp.zeros(3), jp.zeros(63)])
    p0, q0 = lm((p0, init_root_quat), targets[0], jp.zeros(63), iters_first)

    def frame(carry, target):
        p, q = carry
        p = p.at[:3].set(target[0])
        p, q = lm((p, q), target, p[6:], iters)
        return (p, q), (p, q)

    _, (ps, qs) = jax.lax.scan(frame, (p0, q0), targets)
    dof = jp.zeros((targets.shape[0], 153)).at[:, BODY_DOF].set(ps[:, 6:])
    dof = dof.at[:, np.array(names.FINGER_DOF)].set(fingers)
    pos = jax.vmap(lambda rp, rq, d: forward_kinematics(offsets, rp, rq, d)[0])(ps[:, :3], qs, dof)
    err = jp.linalg.norm(pos - targets, axis=-1)
    per_frame = jp.sum(err * w, -1) / jp.sum(w)
    return ps[:, :3], qs, dof, per_frame
