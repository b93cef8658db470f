import jax
import jax.numpy as jp
import mujoco
import numpy as np

from hoijax.assets.scene import build_model
from hoijax.body import names
from hoijax.body.fk import forward_kinematics, skeleton_fk
from hoijax.body.skeleton import fitted_skeleton


def test_fk_matches_mujoco_on_random_poses():
    m = build_model(None)
    d = mujoco.MjData(m)
    ids = [m.body(n).id for n in names.BODY_NAMES]
    fk = jax.jit(jax.vmap(skeleton_fk(fitted_skeleton())))
    rng = np.random.default_rng(0)
    B = 8
    q = rng.normal(size=(B, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    root = rng.normal(size=(B, 3))
    dof = rng.uniform(-np.pi, np.pi, size=(B, 153))
    P, Q = fk(jp.asarray(root, jp.float32), jp.asarray(q, jp.float32), jp.asarray(dof, jp.float32))
    for b in range(B):
        d.qpos[:3], d.qpos[3:7], d.qpos[7:] = root[b], q[b], dof[b]
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(np.asarray(P[b]), d.xpos[ids], atol=1e-5)
        dots = np.abs((np.asarray(Q[b]) * d.xquat[ids]).sum(-1))
        np.testing.assert_allclose(dots, 1.0, atol=1e-5)


def test_fk_hand_computed_case():
    """Rotating L_Hip's z hinge by 90 deg swings the knee's offset (x, y) -> (-y, x)."""
    off = np.asarray(fitted_skeleton().offsets)
    dof = jp.zeros(153).at[names.DOF_NAMES.index("L_Hip_z")].set(jp.pi / 2)
    P, _ = forward_kinematics(off, jp.zeros(3), jp.array([1.0, 0, 0, 0]), dof)
    hip, knee = off[names.BODY_INDEX["L_Hip"]], off[names.BODY_INDEX["L_Knee"]]
    expect = hip + np.array([-knee[1], knee[0], knee[2]])
    np.testing.assert_allclose(np.asarray(P[names.BODY_INDEX["L_Knee"]]), expect, atol=1e-6)
