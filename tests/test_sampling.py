"""Failure-weighted clip sampling (train.sampling) against hand computations."""

import numpy as np
import pytest
from toy_envs import TwoClips

from hoijax.train.sampling import failure_weights, load_hazard, save_sampling, update_hazard


def test_hazard_is_an_ema_of_failures_per_step_and_keeps_unplayed_clips():
    h = update_hazard(None, [2, 0, 0], [10, 0, 5], decay=0.5)
    assert h[0] == pytest.approx(0.2) and np.isnan(h[1]) and h[2] == 0.0
    h = update_hazard(h, [0, 3, 5], [10, 6, 0], decay=0.5)
    # clip 0: 0.5 * 0.2 + 0.5 * 0; clip 1: first measurement 0.5; clip 2: not played, kept
    np.testing.assert_allclose(h, [0.1, 0.5, 0.0])
    with pytest.raises(ValueError, match="decay must be in"):
        update_hazard(h, [0, 0, 0], [1, 1, 1], decay=1.0)


def test_failure_weights_mix_the_base_with_the_hazard():
    w = failure_weights([1, 1, 2], np.array([0.1, np.nan, 0.3]), mix=0.5)
    # the clip without an estimate counts as the mean (0.2): hazard share [1/6, 1/3, 1/2]
    np.testing.assert_allclose(w, 0.5 * np.array([0.25, 0.25, 0.5]) + 0.5 * np.array([1 / 6, 1 / 3, 1 / 2]))
    assert w.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(failure_weights([1, 3], None, 0.5), [0.25, 0.75])
    np.testing.assert_allclose(failure_weights([1, 3], np.zeros(2), 0.5), [0.25, 0.75])  # nothing fails
    np.testing.assert_allclose(failure_weights([1, 1], np.array([0.0, 0.2]), 1.0), [0.0, 1.0])
    with pytest.raises(ValueError, match="mix must be in"):
        failure_weights([1, 1], None, 1.5)


def test_sampling_file_round_trip(tmp_path):
    f = tmp_path / "clip_sampling.json"
    save_sampling(f, ["a", "b"], np.array([0.1, np.nan]), np.array([0.7, 0.3]))
    h = load_hazard(f, ["b", "a"])
    assert np.isnan(h[0]) and h[1] == pytest.approx(0.1)
    assert load_hazard(f, ["a", "c"]) is None and load_hazard(tmp_path / "none.json", ["a"]) is None
    assert not list(tmp_path.glob("*.tmp"))


def _two_clip_run(**run):
    """TwoClips ('a' never fails, 'b' fails every step) on 8-frame clips, and a tiny failure-sampling run."""
    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.clip import from_arrays
    from hoijax.data.library import build_library, sample_start
    from hoijax.train.expert import ExpertRunConfig
    from hoijax.train.ppo import PPOConfig

    T = 8
    clip = lambda n: from_arrays(n, 30.0, np.zeros((T, 3)), np.tile([1.0, 0, 0, 0], (T, 1)), np.zeros((T, 153)))
    env = TwoClips(build_library([clip("a"), clip("b")], fitted_skeleton().offsets),
                   lambda lib, key: sample_start(lib, key)[0])
    ppo = PPOConfig(num_envs=16, horizon=8, num_epochs=1, num_minibatches=2, value_hidden=(4,))
    return env, ExpertRunConfig(ppo=ppo, hidden=(4,), failure_sampling=0.8, ckpt_every=100, **run)


def test_the_trainer_draws_failing_clips_more_and_resumes_their_rates(tmp_path):
    import json

    from hoijax.train.expert import SAMPLING_FILE, train_expert

    env, cfg = _two_clip_run()
    train_expert(tmp_path, env, ["a", "b"], cfg, "toy", updates=3, minutes=None, log=lambda m: None)
    rows = {n: r for n, r in json.loads((tmp_path / SAMPLING_FILE).read_text()).items()}
    # hazard per step: 'a' never fails, 'b' fails every step; weight b = 0.2 * 0.5 + 0.8 * 1
    assert rows["a"]["hazard"] == 0.0 and rows["b"]["hazard"] == 1.0
    assert rows["b"]["weight"] == pytest.approx(0.9) and rows["a"]["weight"] == pytest.approx(0.1)
    log = [json.loads(x) for x in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert log[0]["clip_weight_max"] == pytest.approx(0.5) and log[1]["clip_weight_max"] == pytest.approx(0.9)
    assert "clip_steps" not in log[0]
    # a resumed run starts from the saved rates, not from the library's uniform weights
    train_expert(tmp_path, env, ["a", "b"], cfg, "toy", updates=4, minutes=None, log=lambda m: None)
    log = [json.loads(x) for x in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [r["update"] for r in log] == [1, 2, 3, 4] and log[3]["clip_weight_max"] == pytest.approx(0.9)
    # a run resumed at its ceiling trains nothing and says why (it used to exit silently)
    said = []
    train_expert(tmp_path, env, ["a", "b"], cfg, "toy", updates=4, minutes=None, log=said.append)
    assert len((tmp_path / "log.jsonl").read_text().splitlines()) == 4
    assert any("at or past the ceiling updates=4" in m for m in said)


def test_the_trainer_keeps_numbered_weights_that_export_like_a_run(tmp_path):
    import json

    from hoijax.experts.shipped import export_expert
    from hoijax.train.expert import SAMPLING_FILE, train_expert

    env, cfg = _two_clip_run(keep_every=2)
    train_expert(tmp_path, env, ["a", "b"], cfg, "full_body", updates=5, minutes=None, log=lambda m: None)
    kept = sorted(p.name for p in (tmp_path / "kept").iterdir())
    assert kept == ["update_0000002", "update_0000004"]
    k2 = tmp_path / "kept" / "update_0000002"
    assert json.loads((k2 / "weights.index.json").read_text())["meta"]["updates"] == 2
    assert [json.loads(x)["update"] for x in (k2 / "log.jsonl").read_text().splitlines()] == [1, 2]
    assert json.loads((k2 / SAMPLING_FILE).read_text())["b"]["hazard"] == 1.0
    export_expert(k2, tmp_path / "ship", "test card")
    assert json.loads((tmp_path / "ship" / "manifest.json").read_text())["ppo_updates"] == 2


def test_group_weights_share_the_draws_equally_among_name_parts():
    from hoijax.train.expert import group_weights

    names = ["deepmimic_run", "deepmimic_run_mirror", "cmu_jump_a", "sub2_largetable_000", "sub2_largetable_001",
             "sub2_largetable_002"]
    w = group_weights(names, ("deepmimic_run", "jump", "largetable", "kick"))  # "kick" matches nothing
    np.testing.assert_allclose(w, [1 / 6, 1 / 6, 1 / 3, 1 / 9, 1 / 9, 1 / 9])
    # a clip counts for the first part it contains: "deepmimic_jump" is in "jump", not a new group
    np.testing.assert_allclose(group_weights(["deepmimic_jump", "cmu_jump"], ("jump", "deepmimic")), [0.5, 0.5])
    with pytest.raises(ValueError, match="'walk' contains none of"):
        group_weights(["walk"], ("run",))
