"""Rotation helpers. Quaternions are w-first (MuJoCo's order) everywhere inside hoijax.

All functions broadcast over leading axes. They run in JAX, except when every argument is a NumPy
array or scalar: then in NumPy, so host-side data code (clip loading, packing) compiles no per-shape
XLA kernels for them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def _xp(*arrays):
    """NumPy when every argument is a NumPy array or a Python/NumPy scalar, else jax.numpy."""
    return np if all(isinstance(a, (np.ndarray, np.generic, float, int)) for a in arrays) else jnp


def quat_mul(a, b):
    """Hamilton product a * b."""
    xp = _xp(a, b)
    aw, ax, ay, az = xp.moveaxis(a, -1, 0)
    bw, bx, by, bz = xp.moveaxis(b, -1, 0)
    return xp.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def quat_conj(q):
    xp = _xp(q)
    return q * xp.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def quat_normalize(q, eps: float = 1e-12):
    xp = _xp(q)
    return q / xp.maximum(xp.linalg.norm(q, axis=-1, keepdims=True), eps)


def quat_rotate(q, v):
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    xp = _xp(q, v)
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * xp.cross(u, v)
    return v + w * t + xp.cross(u, t)


def quat_from_axis_angle(axis, angle):
    xp = _xp(axis, angle)
    half = 0.5 * angle[..., None]
    return xp.concatenate([xp.cos(half), xp.sin(half) * axis], axis=-1)


def quat_to_mat(q):
    """(..., 4) -> (..., 3, 3)."""
    xp = _xp(q)
    w, x, y, z = xp.moveaxis(q, -1, 0)
    return xp.stack([
        xp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        xp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        xp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=-2)


def xyz_hinges_to_quat(angles):
    """Three hinges x, y, z applied in sequence (R = Rx Ry Rz): (..., 3) -> (..., 4)."""
    xp = _xp(angles)
    ex, ey, ez = xp.eye(3, dtype=angles.dtype)
    qx = quat_from_axis_angle(ex, angles[..., 0])
    qy = quat_from_axis_angle(ey, angles[..., 1])
    qz = quat_from_axis_angle(ez, angles[..., 2])
    return quat_mul(quat_mul(qx, qy), qz)


def xyzw_to_wxyz(q):
    """File-boundary conversion (OMOMO/IsaacGym order) -> hoijax order."""
    xp = _xp(q)
    return xp.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def wxyz_to_xyzw(q):
    xp = _xp(q)
    return xp.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def mat_to_xyz_hinges(R):
    """Exact inverse of xyz_hinges_to_quat for matrices: R = Rx(a) Ry(b) Rz(c) -> (a, b, c).

    b in [-pi/2, pi/2]; at gimbal lock (|b| = pi/2) a carries the whole remaining rotation.
    """
    xp = _xp(R)
    a = xp.arctan2(-R[..., 1, 2], R[..., 2, 2])
    b = xp.arctan2(R[..., 0, 2], xp.sqrt(R[..., 1, 2] ** 2 + R[..., 2, 2] ** 2))
    c = xp.arctan2(-R[..., 0, 1], R[..., 0, 0])
    return xp.stack([a, b, c], axis=-1)


def wrap_angle(a):
    """Angles to [-pi, pi) (NumPy or JAX)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


# a hinge triple may change branch only while its y hinge is within 45 deg of gimbal lock (|b| = 90 deg)
BRANCH_SWITCH_SIN = float(np.sin(np.deg2rad(45.0)))


def _xyz_candidates(angles, ref):
    """The two XYZ triples of the rotation `angles` (..., 3), each angle within pi of `ref`: (2, ..., 3)."""
    xp = _xp(angles, ref)
    flip = xp.stack([angles[..., 0] + np.pi, np.pi - angles[..., 1], angles[..., 2] + np.pi], -1)
    return ref + wrap_angle(xp.stack([angles, flip]) - ref)


def nearest_xyz_hinges(angles, ref):
    """Of the XYZ triples of the rotation `angles` (..., 3), the one nearest `ref` (each angle within pi of it).

    Every rotation has two triples, (a, b, c) and (a + pi, pi - b, c + pi), each up to 2 pi per angle.
    `mat_to_xyz_hinges` returns the one with |b| <= pi/2.
    """
    xp = _xp(angles, ref)
    cand = _xyz_candidates(angles, ref)
    d = ((cand - ref) ** 2).sum(-1)
    return xp.where((d[1] < d[0])[..., None], cand[1], cand[0])


def _continue_xyz_hinges(angles, prev):
    """The triple of `angles` that continues `prev`: the nearest one near gimbal lock, else prev's branch."""
    xp = _xp(angles, prev)
    cand = _xyz_candidates(angles, prev)
    d = ((cand - prev) ** 2).sum(-1)
    second_on_prev_branch = xp.cos(cand[1][..., 1]) * xp.cos(prev[..., 1]) > 0
    near_lock = xp.abs(xp.sin(angles[..., 1])) >= BRANCH_SWITCH_SIN  # the same for both triples
    take_second = xp.where(near_lock, d[1] < d[0], second_on_prev_branch)
    return xp.where(take_second[..., None], cand[1], cand[0])


def continuous_xyz_hinges(angles, start=None):
    """(T, ..., 3) XYZ hinge triples -> the same rotations, each frame continuing the frame before.

    A joint bending past 90 deg about y otherwise jumps by pi in x and z from one frame to the next
    (`mat_to_xyz_hinges` keeps |b| <= pi/2), and PD targets must not. A triple changes branch only
    where the nearer one says so while |b| is within 45 deg of 90 deg, so a large step far from gimbal
    lock (noise, a low frame rate) does not move a clip onto the other branch. Frame 0 takes the triple
    nearest `start` (default: frame 0 as given). Angles come back wrapped to [-pi, pi), the joints'
    +-180 deg range, so a hinge crossing 180 deg still wraps by 2 pi.
    """
    xp = _xp(angles)
    first = angles[0] if start is None else nearest_xyz_hinges(angles[0], start)
    if xp is np:
        out = np.empty_like(angles)
        out[0] = prev = first
        for t in range(1, angles.shape[0]):
            out[t] = prev = _continue_xyz_hinges(angles[t], prev)
        return wrap_angle(out)

    def step(prev, a):
        nxt = _continue_xyz_hinges(a, prev)
        return nxt, nxt

    first = jnp.asarray(first, angles.dtype)
    rest = jax.lax.scan(step, first, angles[1:])[1]
    return wrap_angle(jnp.concatenate([first[None], rest], 0))


def mat_to_quat(R):
    """(..., 3, 3) -> (..., 4) w-first, w >= 0 (Shepperd's method, branch-free)."""
    xp = _xp(R)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    cands = xp.stack([
        xp.stack([1 + tr, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                  R[..., 1, 0] - R[..., 0, 1]], -1),
        xp.stack([R[..., 2, 1] - R[..., 1, 2], 1 + m00 - m11 - m22, R[..., 0, 1] + R[..., 1, 0],
                  R[..., 0, 2] + R[..., 2, 0]], -1),
        xp.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0], 1 - m00 + m11 - m22,
                  R[..., 1, 2] + R[..., 2, 1]], -1),
        xp.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1],
                  1 - m00 - m11 + m22], -1),
    ], axis=-2)
    pick = xp.argmax(xp.stack([tr, m00, m11, m22], -1), axis=-1)
    q = xp.take_along_axis(cands, pick[..., None, None], axis=-2)[..., 0, :]
    q = quat_normalize(q)
    return q * xp.where(q[..., :1] < 0, -1.0, 1.0)


def quat_to_axis_angle(q):
    """(..., 4) -> (..., 3) rotation vector."""
    xp = _xp(q)
    q = q * xp.where(q[..., :1] < 0, -1.0, 1.0)
    s = xp.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * xp.arctan2(s, q[..., :1])
    return q[..., 1:] * xp.where(s > 1e-9, angle / xp.maximum(s, 1e-12), 2.0)


def axis_angle_to_quat(v):
    """Rotation vector -> quaternion; differentiable at zero (Taylor branch, double-where)."""
    xp = _xp(v)
    sq = xp.sum(v * v, axis=-1, keepdims=True)
    small = sq < 1e-12
    angle = xp.sqrt(xp.where(small, 1.0, sq))
    half = 0.5 * angle
    scale = xp.where(small, 0.5 - sq / 48.0, xp.sin(half) / angle)
    w = xp.where(small, 1.0 - sq / 8.0, xp.cos(half))
    return xp.concatenate([w, v * scale], axis=-1)
