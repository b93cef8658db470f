"""Rotation helpers in JAX. Quaternions are w-first (MuJoCo's order) everywhere inside hoijax.

All functions broadcast over leading axes.
"""

from __future__ import annotations

import jax.numpy as jp


def quat_mul(a, b):
    """Hamilton product a * b."""
    aw, ax, ay, az = jp.moveaxis(a, -1, 0)
    bw, bx, by, bz = jp.moveaxis(b, -1, 0)
    return jp.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def quat_conj(q):
    return q * jp.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def quat_normalize(q, eps: float = 1e-12):
    return q / jp.maximum(jp.linalg.norm(q, axis=-1, keepdims=True), eps)


def quat_rotate(q, v):
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * jp.cross(u, v)
    return v + w * t + jp.cross(u, t)


def quat_from_axis_angle(axis, angle):
    half = 0.5 * angle[..., None]
    return jp.concatenate([jp.cos(half), jp.sin(half) * axis], axis=-1)


def quat_to_mat(q):
    """(..., 4) -> (..., 3, 3)."""
    w, x, y, z = jp.moveaxis(q, -1, 0)
    return jp.stack([
        jp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        jp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        jp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=-2)


def xyz_hinges_to_quat(angles):
    """Three hinges x, y, z applied in sequence (R = Rx Ry Rz): (..., 3) -> (..., 4)."""
    ex, ey, ez = jp.eye(3, dtype=angles.dtype)
    qx = quat_from_axis_angle(ex, angles[..., 0])
    qy = quat_from_axis_angle(ey, angles[..., 1])
    qz = quat_from_axis_angle(ez, angles[..., 2])
    return quat_mul(quat_mul(qx, qy), qz)


def xyzw_to_wxyz(q):
    """File-boundary conversion (OMOMO/IsaacGym order) -> hoijax order."""
    return jp.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def wxyz_to_xyzw(q):
    return jp.concatenate([q[..., 1:], q[..., :1]], axis=-1)
