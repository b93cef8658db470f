"""The benchmark's physics levers (assets.scene.scene_variants) and the stability check that judges them."""

import importlib.util
from pathlib import Path

import pytest

from hoijax.assets.scene import SceneConfig, scene_variants

SCRIPT = Path(__file__).resolve().parents[1] / "experiments" / "stability.py"
spec = importlib.util.spec_from_file_location("stability", SCRIPT)
stability = importlib.util.module_from_spec(spec)
spec.loader.exec_module(stability)


def test_every_variant_is_a_valid_scene_config():
    v = scene_variants()
    assert v["capped"] == SceneConfig()  # the default scene is the "capped" row of docs/BENCHMARKS.md
    for name, cfg in v.items():
        assert cfg.n_substeps in (2, 4), name
        assert ("rigid" in name) == (cfg.humanoid.hands == "rigid"), name
        assert ("60hz" in name) == (cfg.n_substeps == 2), name
        assert ("sparse" in name) == (cfg.jacobian == "sparse"), name  # MuJoCo Warp's variants
    assert v["rigid_hands_capped_60hz_arm10"].humanoid.armature_body == pytest.approx(0.1)


def test_stability_check_catches_a_diverging_physics_that_mujoco_resets():
    # 60 Hz with 2 Newton iterations diverges under random PD targets (MuJoCo warns and resets the state,
    # so its velocities stay finite); the default 120 Hz physics stays bounded (docs/BENCHMARKS.md)
    v = scene_variants()
    bad = stability.run(v["rigid_hands_capped_60hz_it2"], object_name=None, seconds=4.0)
    good = stability.run(v["rigid_hands_capped"], object_name=None, seconds=4.0)
    assert bad["random_diverged"] and bad["statue_upright_s"] < 2.0
    assert not good["random_diverged"] and good["statue_upright_s"] == 4.0 and good["random_max_qvel"] < 100
