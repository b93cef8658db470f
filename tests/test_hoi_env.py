"""The HOI imitation env on a real OMOMO clip: RSI puts body and object in the reference state, the
InterMimic observation has its 3198 values, the body/object/interaction rewards are 1 there, and the
state carried in info (previous velocities, contact-miss counter) follows the definitions."""

import jax
import jax.numpy as jp
import numpy as np
import pytest

from hoijax.assets.objects import farthest_points
from hoijax.body.skeleton import fitted_skeleton
from hoijax.data.clip import crop
from hoijax.data.library import build_library, reference_at
from hoijax.envs import rewards as R
from hoijax.envs import terminations as TM
from hoijax.envs.hoi import HOIConfig, HOIImitationEnv
from hoijax.envs.observations import obs_size


def test_farthest_points_spreads_and_keeps_small_sets():
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.normal(size=(200, 3)) * 0.01, [[1.0, 0, 0], [-1.0, 0, 0]]])
    sub = farthest_points(pts, 4)
    assert sub.shape == (4, 3)
    assert {1.0, -1.0} <= set(np.round(sub[:, 0], 3))  # both outliers are picked
    assert farthest_points(pts[:3], 8).shape == (3, 3)


def test_hoi_env_on_a_real_clip(data_root):
    from hoijax.data import omomo

    clip = crop(omomo.load_clips(["sub2_largetable_000"], root=data_root)[0], 0, 90)
    lib = build_library([clip], fitted_skeleton().offsets)
    env = HOIImitationEnv(lib, HOIConfig())
    assert env.action_size == 153 and env.object_points.shape == (256, 3)
    s = jax.jit(env.reset)(jax.random.PRNGKey(3))
    assert s.obs.shape == (obs_size(env.cfg.obs),) == (3198,)
    assert bool(jp.all(jp.isfinite(s.obs)))

    ref = reference_at(lib, s.info["clip"], s.info["t0"])
    sim = env.sim_state(s.data, s.info)
    np.testing.assert_allclose(np.asarray(sim["body_pos"]), np.asarray(ref["body_pos"]), atol=2e-3)
    np.testing.assert_allclose(np.asarray(sim["object_pos"]), np.asarray(ref["object_pos"]), atol=1e-5)
    np.testing.assert_allclose(np.abs(np.asarray(sim["object_quat"]) @ np.asarray(ref["object_quat"])), 1.0,
                               atol=1e-5)
    ref1 = jax.tree_util.tree_map(lambda x: x[0], env._reference(s.info))
    _, terms = R.hoi_reward(sim, s.info["prev"], ref1, env.object_points, s.info["step"], env.cfg.reward)
    for k in ("r_body", "r_object", "r_interaction"):
        assert float(terms[k]) > 0.97, (k, float(terms[k]))
    assert float(terms["object_error"]) < 1e-4
    assert not bool(s.info["hoi_done"]) and s.info["contact_miss"].tolist() == [0, 0]

    # one step tracking the reference: carried velocities are the new state's, the miss counter follows
    # the mismatch of the new state's contacts
    nxt = reference_at(lib, s.info["clip"], s.info["t0"] + env.dt)
    a = (nxt["dof"][env._act_dof] - env._act_offset) / env._act_scale
    s1 = jax.jit(env.step)(s, a)
    sim1 = env.sim_state(s1.data, s1.info)
    np.testing.assert_array_equal(np.asarray(s1.info["prev"]["dof_vel"]), np.asarray(sim1["dof_vel"]))
    miss = TM.hand_contact_mismatch(sim1["body_contact"], reference_at(lib, s.info["clip"], s.info["t0"] + env.dt)
                                    ["body_contact"])
    assert s1.info["contact_miss"].tolist() == np.asarray(miss, np.int32).tolist()
    assert 0.0 < float(s1.reward) <= 1.0 and float(s1.done) == 0.0
    # an object that leaves its reference by more than 0.5 m ends the episode (InterMimic)
    far = {**sim1, "object_pos": sim1["object_pos"] + jp.array([0.0, 0.0, 1.0])}
    done, _, why = TM.hoi_termination(far, ref, env.object_points, s1.info["contact_miss"], env.cfg.termination)
    assert bool(done) and bool(why["object_error"])

    # residual actions (ActionConfig): all 153 targets, fingers too, are the led reference plus 1 rad x a
    import dataclasses

    from hoijax.envs.imitation import ActionConfig

    res = HOIImitationEnv(lib, dataclasses.replace(env.cfg, action=ActionConfig(mode="residual")),
                          env.object_points, env.mj_model)
    lead = nxt["dof"][env._act_dof] + 0.1 * nxt["dof_vel"][env._act_dof]
    a = jp.linspace(-0.5, 0.5, 153)
    np.testing.assert_allclose(np.asarray(res.pd_targets(a, s.info)), np.asarray(lead + a), atol=1e-5)
    np.testing.assert_allclose(np.asarray(env.pd_targets(a, s.info)),  # absolute: the reference is ignored
                               np.asarray(env._act_offset + env._act_scale * a), atol=1e-6)

    with pytest.raises(ValueError, match="hands='rigid'"):
        from hoijax.assets.humanoid import HumanoidConfig
        from hoijax.assets.scene import SceneConfig
        from hoijax.envs.core import EnvConfig

        HOIImitationEnv(lib, HOIConfig(env=EnvConfig(scene=SceneConfig(humanoid=HumanoidConfig(hands="rigid")))))


def test_hoi_clips_split_and_fallback(data_root, tmp_path):
    """The HOI expert's clips: OMOMO clips of the object split by crc32, procedural priors without data."""
    from hoijax.train.expert import hoi_clips

    train = [c.name for c in hoi_clips("largetable", root=data_root, procedural=False)]
    held = [c.name for c in hoi_clips("largetable", root=data_root, split="holdout")]
    assert held == ["sub2_largetable_018"] and len(train) == 16 and "sub2_largetable_018" not in train
    assert all(n.startswith("sub2_largetable_") for n in train)
    bare = hoi_clips("largetable", root=tmp_path)  # no OMOMO bundle there: the two priors of the object
    assert [c.name for c in bare] == ["procedural_largetable_carry", "procedural_largetable_overhead"]
    assert all(c.has_object and c.object_name == "largetable" for c in bare)
