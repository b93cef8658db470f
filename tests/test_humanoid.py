import dataclasses

import mujoco
import numpy as np
import pytest

from hoijax.assets import humanoid as hum
from hoijax.assets.scene import SceneConfig, build_model
from hoijax.body import names


def test_model_facts():
    m = build_model(None)
    assert (m.nu, m.nv, m.nq) == (153, 159, 160)
    assert [m.body(i).name for i in range(1, m.nbody)] == list(names.BODY_NAMES)
    assert [m.actuator(i).name for i in range(m.nu)] == list(names.DOF_NAMES)
    assert abs(m.body_subtreemass[1] - 74.07) < 0.1
    mo = build_model("smallbox")
    assert (mo.nu, mo.nv) == (153, 165)


def test_masses_follow_reference_distribution(reference):
    m = build_model(None)
    mass = np.array([m.body(n).mass[0] for n in names.BODY_NAMES])
    np.testing.assert_allclose(mass, reference.body_mass, rtol=1e-4, atol=1e-5)  # table: 1e-5 kg


def test_actuators_are_pd_with_reference_gains(reference):
    m = build_model(None)
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], reference.kp)
    np.testing.assert_allclose(-m.actuator_biasprm[:, 1], reference.kp)
    np.testing.assert_allclose(m.actuator_biasprm[:, 2], 0.0)  # damping sits on the joint
    np.testing.assert_allclose(m.dof_damping[6:], reference.kd)
    assert (m.actuator_forcerange[:, 1] > 0).all()
    ranges = np.rad2deg(m.jnt_range[1:])
    np.testing.assert_allclose(ranges, reference.ranges_deg, atol=1e-4)
    finger = np.isin(np.arange(153), names.FINGER_DOF)
    assert m.jnt_limited[1:][finger].all() and not m.jnt_limited[1:][~finger].any()


def test_no_self_collision_but_floor_and_object():
    m = build_model("largetable")
    ct, ca, body = m.geom_contype, m.geom_conaffinity, m.geom_bodyid
    obj = m.body("object").id
    collide = lambda a, b: bool((ct[a] & ca[b]) | (ct[b] & ca[a]))
    hum_geoms = [g for g in range(m.ngeom) if body[g] not in (0, obj)]
    obj_geoms = [g for g in range(m.ngeom) if body[g] == obj]
    floor = m.geom("floor").id
    assert not any(collide(a, b) for a in hum_geoms for b in hum_geoms if a < b)
    assert all(collide(a, floor) for a in hum_geoms)
    assert all(collide(a, o) for a in hum_geoms for o in obj_geoms)
    assert all(collide(o, floor) for o in obj_geoms)


def test_rigid_hands_variant():
    cfg = dataclasses.replace(SceneConfig(), humanoid=hum.HumanoidConfig(hands="rigid"))
    m = build_model(None, cfg)
    assert (m.nu, m.nv, m.nbody) == (63, 69, 53)
    assert [m.actuator(i).name for i in range(m.nu)] == [names.DOF_NAMES[i] for i in names.BODY_DOF]


def test_integrator_and_timing():
    m = build_model(None)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.timestep == 1 / 120 and SceneConfig().n_substeps == 4  # the paper's 120 Hz physics, 30 Hz control
    with pytest.raises(ValueError, match="not a multiple of sim_dt"):
        _ = SceneConfig(ctrl_dt=0.03).n_substeps
