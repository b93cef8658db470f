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


def mat_to_xyz_hinges(R):
    """Exact inverse of xyz_hinges_to_quat for matrices: R = Rx(a) Ry(b) Rz(c) -> (a, b, c).

    b in [-pi/2, pi/2]; at gimbal lock (|b| = pi/2) a carries the whole remaining rotation.
    """
    a = jp.arctan2(-R[..., 1, 2], R[..., 2, 2])
    b = jp.arctan2(R[..., 0, 2], jp.sqrt(R[..., 1, 2] ** 2 + R[..., 2, 2] ** 2))
    c = jp.arctan2(-R[..., 0, 1], R[..., 0, 0])
    return jp.stack([a, b, c], axis=-1)


def mat_to_quat(R):
    """(..., 3, 3) -> (..., 4) w-first, w >= 0 (Shepperd's method, branch-free)."""
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    cands = jp.stack([
        jp.stack([1 + tr, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                  R[..., 1, 0] - R[..., 0, 1]], -1),
        jp.stack([R[..., 2, 1] - R[..., 1, 2], 1 + m00 - m11 - m22, R[..., 0, 1] + R[..., 1, 0],
                  R[..., 0, 2] + R[..., 2, 0]], -1),
        jp.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0], 1 - m00 + m11 - m22,
                  R[..., 1, 2] + R[..., 2, 1]], -1),
        jp.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1],
                  1 - m00 - m11 + m22], -1),
    ], axis=-2)
    pick = jp.argmax(jp.stack([tr, m00, m11, m22], -1), axis=-1)
    q = jp.take_along_axis(cands, pick[..., None, None], axis=-2)[..., 0, :]
    q = quat_normalize(q)
    return q * jp.where(q[..., :1] < 0, -1.0, 1.0)


def quat_to_axis_angle(q):
    """(..., 4) -> (..., 3) rotation vector."""
    q = q * jp.where(q[..., :1] < 0, -1.0, 1.0)
    s = jp.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * jp.arctan2(s, q[..., :1])
    return q[..., 1:] * jp.where(s > 1e-9, angle / jp.maximum(s, 1e-12), 2.0)


def axis_angle_to_quat(v):
    """Rotation vector -> quaternion; differentiable at zero (Taylor branch, double-where)."""
    sq = jp.sum(v * v, axis=-1, keepdims=True)
    small = sq < 1e-12
    angle = jp.sqrt(jp.where(small, 1.0, sq))
    half = 0.5 * angle
    scale = jp.where(small, 0.5 - sq / 48.0, jp.sin(half) / angle)
    w = jp.where(small, 1.0 - sq / 8.0, jp.cos(half))
    return jp.concatenate([w, v * scale], axis=-1)
