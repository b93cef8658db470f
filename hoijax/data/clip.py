"""`MotionClip`: the one motion type every hoijax stage reads (a pytree of per-frame arrays).

Stored: root position (T, 3), root quaternion (T, 4, w-first), the 153 hinge angles in the
humanoid's order, optional object pose, per-body contact flags (T, 52) and the object-contact flag.
Body positions/rotations and velocities are derived (FK, finite differences), never stored twice.
Helpers are pure numpy/JAX functions returning new clips.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp
import numpy as np
from flax import struct

from hoijax.body import names
from hoijax.body import rotations as rot
from hoijax.body.fk import forward_kinematics


@struct.dataclass
class MotionClip:
    root_pos: jax.Array  # (T, 3)
    root_quat: jax.Array  # (T, 4) w-first
    dof: jax.Array  # (T, 153)
    body_contact: jax.Array  # (T, 52) bool
    object_contact: jax.Array  # (T,) bool
    object_pos: jax.Array | None = None  # (T, 3)
    object_quat: jax.Array | None = None  # (T, 4) w-first
    fps: float = struct.field(pytree_node=False, default=30.0)
    name: str = struct.field(pytree_node=False, default="")
    text: str = struct.field(pytree_node=False, default="")
    object_name: str | None = struct.field(pytree_node=False, default=None)

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])

    @property
    def duration(self) -> float:
        return (self.num_frames - 1) / self.fps

    @property
    def has_object(self) -> bool:
        return self.object_pos is not None


def from_arrays(name: str, fps: float, root_pos, root_quat, dof, *, text: str = "", object_name=None,
                object_pos=None, object_quat=None, body_contact=None, object_contact=None) -> MotionClip:
    """Build a clip, filling absent contacts with False; validates shapes with a one-line error."""
    T = len(root_pos)
    if (object_pos is None) != (object_quat is None):
        raise ValueError(f"clip {name}: object_pos and object_quat come together (one of them is None)")
    for label, arr, shape in (("root_pos", root_pos, (T, 3)), ("root_quat", root_quat, (T, 4)),
                              ("dof", dof, (T, 153)), ("object_pos", object_pos, (T, 3)),
                              ("object_quat", object_quat, (T, 4)), ("body_contact", body_contact, (T, 52)),
                              ("object_contact", object_contact, (T,))):
        if arr is not None and np.shape(arr) != shape:
            raise ValueError(f"clip {name}: {label} has shape {np.shape(arr)}, expected {shape}")
    bc = np.zeros((T, 52), bool) if body_contact is None else np.asarray(body_contact, bool)
    oc = np.zeros(T, bool) if object_contact is None else np.asarray(object_contact, bool)
    f = lambda a: None if a is None else np.asarray(a, np.float32)
    return MotionClip(f(root_pos), f(root_quat), f(dof), bc, oc, f(object_pos), f(object_quat),
                      float(fps), name, text, object_name)


def _slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    dot = np.sum(q0 * q1, -1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot).clip(-1.0, 1.0)
    theta = np.arccos(dot)
    s = np.sin(theta)
    small = s < 1e-6
    a = np.where(small, 1 - w, np.sin((1 - w) * theta) / np.where(small, 1, s))
    b = np.where(small, w, np.sin(w * theta) / np.where(small, 1, s))
    q = a * q0 + b * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def resample(clip: MotionClip, fps: float) -> MotionClip:
    """Resample to `fps`: lerp for positions, slerp for the root, the object and every joint's rotation.

    Joints are interpolated as rotations, not as hinge angles: near the XYZ hinges' gimbal lock the
    decomposition jumps between branches (a, b, c) and (a + pi, pi - b, c + pi) from one frame to the
    next, and a lerp across that jump gives a pose neither frame has. The hinges then continue from
    frame to frame (`continuous_xyz_hinges`), starting on the clip's own first-frame triple.
    """
    T = clip.num_frames
    n = int(np.floor(clip.duration * fps + 1e-6)) + 1
    src = np.arange(n) * clip.fps / fps
    i0 = np.clip(np.floor(src).astype(int), 0, T - 1)
    i1 = np.clip(i0 + 1, 0, T - 1)
    w = (src - i0)[:, None]
    lerp = lambda a: None if a is None else (1 - w) * np.asarray(a)[i0] + w * np.asarray(a)[i1]
    slerp = lambda q: None if q is None else _slerp(np.asarray(q)[i0], np.asarray(q)[i1], w)
    joint_quat = rot.xyz_hinges_to_quat(np.asarray(clip.dof, np.float64).reshape(T, -1, 3))  # (T, 51, 4)
    dof = rot.mat_to_xyz_hinges(rot.quat_to_mat(_slerp(joint_quat[i0], joint_quat[i1], w[:, :, None])))
    dof = rot.continuous_xyz_hinges(dof, start=np.asarray(clip.dof, np.float64)[0].reshape(-1, 3))
    nearest = np.where(w[:, 0] < 0.5, i0, i1)
    return clip.replace(
        root_pos=lerp(clip.root_pos).astype(np.float32), root_quat=slerp(clip.root_quat).astype(np.float32),
        dof=dof.reshape(n, -1).astype(np.float32),
        object_pos=None if clip.object_pos is None else lerp(clip.object_pos).astype(np.float32),
        object_quat=None if clip.object_quat is None else slerp(clip.object_quat).astype(np.float32),
        body_contact=np.asarray(clip.body_contact)[nearest],
        object_contact=np.asarray(clip.object_contact)[nearest], fps=float(fps))


def crop(clip: MotionClip, start: int, stop: int | None = None) -> MotionClip:
    """Frames [start, stop)."""
    stop = clip.num_frames if stop is None else stop
    if not 0 <= start < stop <= clip.num_frames:
        raise ValueError(f"clip {clip.name}: crop [{start}, {stop}) outside its {clip.num_frames} frames")
    return jax.tree_util.tree_map(lambda a: a[start:stop], clip)


# Left/right swap of the 51 joint bodies (and 52 bodies) for mirroring.
_MIRROR_BODY = np.array([names.BODY_INDEX[n.replace("L_", "#").replace("R_", "L_").replace("#", "R_")]
                         for n in names.BODY_NAMES])
_MIRROR_JOINT = _MIRROR_BODY[1:] - 1
_MIRROR_SIGN = np.array([-1.0, 1.0, -1.0], np.float32)  # S Rx(a) Ry(b) Rz(c) S with S = diag(1, -1, 1)


def mirror(clip: MotionClip) -> MotionClip:
    """Reflect through the x-z plane (y -> -y): swap left/right, flip the x and z hinge angles.

    The object pose is reflected the same way, which is exact for objects symmetric about their own
    y = 0 plane (boxes, tables); an asymmetric object would also need its mesh mirrored.
    """
    flip_p = lambda p: None if p is None else np.asarray(p) * np.array([1, -1, 1], np.float32)
    flip_q = lambda q: None if q is None else np.asarray(q) * np.array([1, -1, 1, -1], np.float32)
    dof = np.asarray(clip.dof).reshape(-1, 51, 3)[:, _MIRROR_JOINT] * _MIRROR_SIGN
    return clip.replace(root_pos=flip_p(clip.root_pos), root_quat=flip_q(clip.root_quat),
                        dof=dof.reshape(-1, 153), object_pos=flip_p(clip.object_pos),
                        object_quat=flip_q(clip.object_quat),
                        body_contact=np.asarray(clip.body_contact)[:, _MIRROR_BODY],
                        name=clip.name + "_mirror")


def yaw_translate(clip: MotionClip, yaw: float, offset_xy=(0.0, 0.0)) -> MotionClip:
    """Rotate the whole clip (body and object) about the world z axis, then shift it in the plane."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], np.float32)
    qz = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)], np.float32)
    shift = np.array([offset_xy[0], offset_xy[1], 0.0], np.float32)
    tp = lambda p: None if p is None else np.asarray(p) @ R.T + shift
    tq = lambda q: None if q is None else np.asarray(rot.quat_mul(np.asarray(qz), np.asarray(q)))
    return clip.replace(root_pos=tp(clip.root_pos), root_quat=tq(clip.root_quat),
                        object_pos=tp(clip.object_pos), object_quat=tq(clip.object_quat))


def lift(clip: MotionClip, dz: float) -> MotionClip:
    """The whole clip (body and object) shifted up by dz metres (down for dz < 0)."""
    up = lambda p: None if p is None else np.asarray(p) + np.array([0.0, 0.0, dz], np.float32)
    return clip.replace(root_pos=up(clip.root_pos), object_pos=up(clip.object_pos))


def random_yaw_translate(clip: MotionClip, key: jax.Array, max_shift: float = 1.0) -> MotionClip:
    k1, k2 = jax.random.split(key)
    yaw = float(jax.random.uniform(k1, (), minval=-np.pi, maxval=np.pi))
    xy = np.asarray(jax.random.uniform(k2, (2,), minval=-max_shift, maxval=max_shift))
    return yaw_translate(clip, yaw, xy)


@dataclasses.dataclass(frozen=True)
class ClipKinematics:
    body_pos: np.ndarray  # (T, 52, 3)
    body_quat: np.ndarray  # (T, 52, 4)
    body_vel: np.ndarray  # (T, 52, 3) central differences
    body_angvel: np.ndarray  # (T, 52, 3) world frame


_FK_BUCKET = 128


def kinematics(clip: MotionClip, offsets) -> ClipKinematics:
    """Body poses by FK and their velocities by finite differences."""
    T = clip.num_frames
    n = int(np.ceil(T / _FK_BUCKET) * _FK_BUCKET)  # pad to a bucket: one FK compile per bucket, not per length
    pad = lambda a: jp.asarray(np.concatenate([np.asarray(a, np.float32),
                                               np.repeat(np.asarray(a, np.float32)[-1:], n - T, 0)], 0))
    P, Q = forward_kinematics(jp.asarray(offsets, jp.float32), pad(clip.root_pos), pad(clip.root_quat),
                              pad(clip.dof))
    P, Q = np.asarray(P)[:T], np.asarray(Q)[:T]
    vel = np.gradient(P, 1.0 / clip.fps, axis=0) if clip.num_frames > 1 else np.zeros_like(P)
    return ClipKinematics(P, Q, vel, angular_velocity(Q, clip.fps))


def angular_velocity(q: np.ndarray, fps: float) -> np.ndarray:
    """World angular velocity (T, ..., 3) of a quaternion track, by differences of neighbours."""
    if q.shape[0] < 2:
        return np.zeros(q.shape[:-1] + (3,), q.dtype)
    qn = np.concatenate([q[1:], q[-1:]], 0)
    qp = np.concatenate([q[:1], q[:-1]], 0)
    dt = np.full((q.shape[0],) + (1,) * (q.ndim - 1), 2.0 / fps)
    dt[0] = dt[-1] = 1.0 / fps
    dq = np.asarray(rot.quat_mul(np.asarray(qn), rot.quat_conj(np.asarray(qp))))
    dq = dq * np.sign(dq[..., :1] + 1e-12)
    axis_angle = 2.0 * dq[..., 1:] * (np.arccos(np.clip(dq[..., :1], -1, 1)) /
                                      np.maximum(np.sqrt(1 - np.clip(dq[..., :1] ** 2, 0, 1)), 1e-8))
    return axis_angle / dt


# -- packs: many clips in one .npz (a GPU run carries one file instead of the raw data) -----------------
_PACK_FIELDS = ("root_pos", "root_quat", "dof", "body_contact", "object_contact", "object_pos", "object_quat")


def save_clip_pack(path, clips: list[MotionClip]) -> None:
    """Write clips (frames concatenated, starts and lengths stored) to one .npz, atomically."""
    from hoijax.atomic import savez

    if not clips:
        raise ValueError("save_clip_pack needs at least one clip")
    fps = {c.fps for c in clips}
    if len(fps) != 1:
        raise ValueError(f"clips have different fps {sorted(fps)}: resample them first")
    cols = {k: [] for k in _PACK_FIELDS}
    for c in clips:
        T = c.num_frames
        cols["object_pos"].append(np.zeros((T, 3), np.float32) if c.object_pos is None else c.object_pos)
        cols["object_quat"].append(np.tile(np.float32([1, 0, 0, 0]), (T, 1)) if c.object_quat is None
                                   else c.object_quat)
        for k in _PACK_FIELDS[:5]:
            cols[k].append(np.asarray(getattr(c, k)))
    length = np.array([c.num_frames for c in clips])
    savez(path, **{k: np.concatenate(v) for k, v in cols.items()}, length=length,
          start=np.concatenate([[0], np.cumsum(length)[:-1]]), fps=np.float32(clips[0].fps),
          names=np.array([c.name for c in clips]), texts=np.array([c.text for c in clips]),
          object_names=np.array([c.object_name or "" for c in clips]),
          has_object=np.array([c.has_object for c in clips]))


def load_clip_pack(path) -> list[MotionClip]:
    """The clips of a pack written by save_clip_pack."""
    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    clips = []
    for i, name in enumerate(map(str, d["names"])):
        s, n = int(d["start"][i]), int(d["length"][i])
        cut = {k: d[k][s:s + n] for k in _PACK_FIELDS}
        has = bool(d["has_object"][i])
        clips.append(from_arrays(name, float(d["fps"]), cut["root_pos"], cut["root_quat"], cut["dof"],
                                 text=str(d["texts"][i]), object_name=str(d["object_names"][i]) or None,
                                 object_pos=cut["object_pos"] if has else None,
                                 object_quat=cut["object_quat"] if has else None,
                                 body_contact=cut["body_contact"], object_contact=cut["object_contact"]))
    return clips
