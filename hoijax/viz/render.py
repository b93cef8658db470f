"""Offscreen rendering (MuJoCo's Renderer; headless via MUJOCO_GL=egl) of clips on our humanoid.

`render_strip` draws a row of frames; with `source` joint positions it draws a side-by-side strip:
the source skeleton as spheres and sticks (top) above the retargeted body (bottom).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

STICKS = [("Pelvis", "L_Hip"), ("L_Hip", "L_Knee"), ("L_Knee", "L_Ankle"), ("L_Ankle", "L_Toe"),
          ("Pelvis", "R_Hip"), ("R_Hip", "R_Knee"), ("R_Knee", "R_Ankle"), ("R_Ankle", "R_Toe"),
          ("Pelvis", "Chest"), ("Chest", "Neck"), ("Neck", "Head"), ("Chest", "L_Thorax"),
          ("L_Thorax", "L_Shoulder"), ("L_Shoulder", "L_Elbow"), ("L_Elbow", "L_Wrist"), ("Chest", "R_Thorax"),
          ("R_Thorax", "R_Shoulder"), ("R_Shoulder", "R_Elbow"), ("R_Elbow", "R_Wrist")]


def _camera(lookat, distance=3.2, azimuth=90.0, elevation=-12.0) -> mujoco.MjvCamera:
    cam = mujoco.MjvCamera()
    cam.lookat[:] = lookat
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    return cam


def _add_sphere(scene, pos, r, rgba):
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([r, 0, 0]), np.asarray(pos, np.float64),
                        np.eye(3).reshape(-1), np.asarray(rgba, np.float32))
    scene.ngeom += 1


def _add_stick(scene, a, b, r, rgba):
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).reshape(-1),
                        np.asarray(rgba, np.float32))
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, r, np.asarray(a, np.float64), np.asarray(b, np.float64))
    scene.ngeom += 1


def render_frames(m: mujoco.MjModel, qpos: np.ndarray, size=(320, 400), source: np.ndarray | None = None,
                  source_mask: np.ndarray | None = None, offset=(0.0, 1.2, 0.0)) -> np.ndarray:
    """(N, H, W, 3) images of qpos frames; with source (N, 52, 3), source joints drawn beside the body."""
    from hoijax.body import names

    h, w = size[1], size[0]
    renderer = mujoco.Renderer(m, height=h, width=w)
    d = mujoco.MjData(m)
    out = []
    for k in range(len(qpos)):
        d.qpos[:] = qpos[k]
        mujoco.mj_forward(m, d)
        look = d.qpos[:3].copy()
        look[2] = 0.9
        if source is not None:
            look = look + 0.5 * np.asarray(offset)
        renderer.update_scene(d, _camera(look, distance=3.6 if source is not None else 3.0))
        if source is not None:
            sp = source[k] + np.asarray(offset)
            mask = np.ones(52, bool) if source_mask is None else source_mask
            for i in np.nonzero(mask)[0]:
                _add_sphere(renderer.scene, sp[i], 0.03, (0.9, 0.2, 0.2, 1))
            for a, b in STICKS:
                ia, ib = names.BODY_INDEX[a], names.BODY_INDEX[b]
                if mask[ia] and mask[ib]:
                    _add_stick(renderer.scene, sp[ia], sp[ib], 0.015, (0.9, 0.4, 0.3, 1))
        out.append(renderer.render().copy())
    renderer.close()
    return np.stack(out)


def save_strip(images: np.ndarray, path: str) -> None:
    """Concatenate images side by side into one PNG (written atomically)."""
    import imageio.v3 as iio

    strip = np.concatenate(list(images), axis=1)
    tmp = f"{path}.tmp.png"
    iio.imwrite(tmp, strip)
    os.replace(tmp, path)
