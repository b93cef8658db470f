"""Failure-weighted clip sampling (train.sampling) against hand computations."""

import numpy as np
import pytest
from toy_envs import TimedClips, TwoClips

from hoijax.train.sampling import (
    failure_weights,
    load_cell_hazard,
    load_hazard,
    save_sampling,
    start_weights,
    update_hazard,
)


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
    np.testing.assert_allclose(load_hazard(f, ["a"]), [0.1])  # a clip since left out ("b") is dropped
    assert not list(tmp_path.glob("*.tmp"))


def _still_clip(name, T):
    """A T-frame 30 fps clip that stands still at the origin (the sampling tests need only its length)."""
    from hoijax.data.clip import from_arrays

    return from_arrays(name, 30.0, np.zeros((T, 3)), np.tile([1.0, 0, 0, 0], (T, 1)), np.zeros((T, 153)))


def _two_clip_run(**run):
    """TwoClips ('a' never fails, 'b' fails every step) on 8-frame clips, and a tiny failure-sampling run."""
    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.library import build_library, sample_start
    from hoijax.train.expert import ExpertRunConfig
    from hoijax.train.ppo import PPOConfig

    env = TwoClips(build_library([_still_clip("a", 8), _still_clip("b", 8)], fitted_skeleton().offsets),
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


def test_start_weights_raise_the_failing_bin_and_the_bins_before_it():
    uniform = np.array([[0.25, 0.25, 0.25, 0.25], [0.5, 0.5, 0.0, 0.0]])
    h = np.array([[0.0, 0.0, 0.4, 0.0], [np.nan, np.nan, 0.3, 0.0]])  # clip 1 may not start in bins 2, 3
    w = start_weights(uniform, h, mix=0.5, gamma=0.5, reach=2)
    # clip 0: s = [0.25, 0.5, 1, 0] * 0.4 -> shares [1/7, 2/7, 4/7, 0]; clip 1: s = [0.25, 0.5] * 0.3 -> [1/3, 2/3]
    np.testing.assert_allclose(w[0], 0.5 * 0.25 + 0.5 * np.array([1 / 7, 2 / 7, 4 / 7, 0]))
    np.testing.assert_allclose(w[1], 0.5 * np.array([0.5, 0.5, 0, 0]) + 0.5 * np.array([1 / 3, 2 / 3, 0, 0]))
    np.testing.assert_allclose(w.sum(1), 1.0)
    np.testing.assert_allclose(start_weights(uniform, np.zeros((2, 4)), 0.9), uniform)  # nothing fails
    np.testing.assert_allclose(start_weights(uniform, None, 0.9), uniform)
    with pytest.raises(ValueError, match="mix must be in"):
        start_weights(uniform, h, -0.1)


def test_sample_start_draws_times_inside_the_bins_it_weights():
    import jax

    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.library import build_library, sample_start, uniform_start_weight

    lib = build_library([_still_clip("long", 61), _still_clip("short", 16)], fitted_skeleton().offsets)  # 2, 0.5 s
    u = uniform_start_weight(lib, 0.5, min_remaining=0.2)
    # 4 bins of 0.5 s cover 2 s; 'long' may start before 1.8 s (bins 0-3), 'short' before 0.3 s (bin 0)
    np.testing.assert_allclose(u, [[0.25] * 4, [1.0, 0, 0, 0]])
    only_bin_2 = lib.replace(start_weight=jax.numpy.asarray([[0, 0, 1.0, 0], [1.0, 0, 0, 0]]), start_bin_s=0.5)
    assert only_bin_2.num_start_bins == 4 and lib.num_start_bins == 1
    ids, ts = jax.vmap(lambda k: sample_start(only_bin_2, k, 0.2))(jax.random.split(jax.random.PRNGKey(0), 256))
    ids, ts = np.asarray(ids), np.asarray(ts)
    assert (ids == 0).any() and (ids == 1).any()
    assert np.all((ts[ids == 0] >= 1.0) & (ts[ids == 0] < 1.5))
    assert np.all(ts[ids == 1] <= 0.3 + 1e-6)
    np.testing.assert_array_equal(np.asarray(only_bin_2.time_bin(jax.numpy.asarray([0.0, 0.49, 0.5, 1.7, 9.0]))),
                                  [0, 0, 1, 3, 3])


def test_ppo_counts_steps_and_failures_per_clip_and_time_bin():
    import jax
    import jax.numpy as jp

    from hoijax.experts.policy import PolicyConfig
    from hoijax.train.ppo import PPOConfig, make_ppo

    lib = _timed_library()
    # every start at t0 = 0 in clip 1: it fails at its 6th step (0.2 s), in bin 0 of 0.25 s; the clock of a
    # step is the one after it, so its 6 steps fall at 1/30 ... 6/30 s, all in bin 0
    draw = lambda d, k: (jp.int32(1), jp.float32(0.0))  # noqa: E731
    env = TimedClips(lib.replace(start_weight=jp.full((2, 4), 0.25), start_bin_s=0.25), draw)
    pcfg = PolicyConfig(obs_size=2, action_size=1, hidden=(4,), activation="tanh", log_std_init=-1.0)
    cfg = PPOConfig(num_envs=4, horizon=12, num_epochs=1, num_minibatches=2, value_hidden=(4,))
    init, update = make_ppo(env, pcfg, cfg, num_clips=2, time_bins=4)
    _, m = update(init(jax.random.PRNGKey(0)))
    steps, fails = np.asarray(m["cell_steps"]).reshape(2, 4), np.asarray(m["cell_failures"]).reshape(2, 4)
    np.testing.assert_array_equal(steps, [[0, 0, 0, 0], [48, 0, 0, 0]])
    np.testing.assert_array_equal(fails, [[0, 0, 0, 0], [8, 0, 0, 0]])  # two 6-step episodes per env
    np.testing.assert_array_equal(np.asarray(m["clip_steps"]), [0, 48])
    np.testing.assert_array_equal(np.asarray(m["clip_failures"]), [0, 8])


def _timed_library():
    from hoijax.body.skeleton import fitted_skeleton
    from hoijax.data.library import build_library

    return build_library([_still_clip("a", 31), _still_clip("b", 31)], fitted_skeleton().offsets)  # 1.0 s each


def test_the_trainer_starts_more_often_before_where_a_clip_fails_and_resumes_it(tmp_path):
    import json

    from hoijax.data.library import sample_start
    from hoijax.train.expert import SAMPLING_FILE, ExpertRunConfig, train_expert
    from hoijax.train.ppo import PPOConfig

    # 'b' fails where its clock passes 0.6 s (bin 2 of 0.25 s) when it starts before; 'a' never fails
    env = TimedClips(_timed_library(), lambda lib, key: sample_start(lib, key), fail_at=0.6)
    ppo = PPOConfig(num_envs=16, horizon=8, num_epochs=1, num_minibatches=2, value_hidden=(4,))
    cfg = ExpertRunConfig(ppo=ppo, hidden=(4,), time_sampling=0.8, time_bin_s=0.25, ckpt_every=100)
    train_expert(tmp_path, env, ["a", "b"], cfg, "toy", updates=3, minutes=None, log=lambda m: None)
    rows = json.loads((tmp_path / SAMPLING_FILE).read_text())
    hb = np.array([np.nan if x is None else x for x in rows["b"]["bin_hazard"]])
    assert len(hb) == 4 and hb[2] > 0 and np.nansum(hb[[0, 1, 3]]) == 0  # b's failures are all in bin 2
    assert np.nansum(rows["a"]["bin_hazard"]) == 0
    assert rows["a"]["weight"] == pytest.approx(0.5)  # --failure-sampling 0: clips stay at their weights
    w = start_weights(np.full((2, 4), 0.25), np.stack([np.zeros(4), hb]), 0.8)
    assert w[1].argmax() == 2 and w[1, 1] > w[1, 0] > w[1, 3]  # the failing bin, then the bins before it
    cells = load_cell_hazard(tmp_path / SAMPLING_FILE, ["a", "b"], 4)
    np.testing.assert_array_equal(np.isnan(cells[4:]), np.isnan(hb))
    assert load_cell_hazard(tmp_path / SAMPLING_FILE, ["a", "b"], 5) is None
    np.testing.assert_array_equal(np.isnan(load_cell_hazard(tmp_path / SAMPLING_FILE, ["b"], 4)), np.isnan(hb))
    assert load_cell_hazard(tmp_path / SAMPLING_FILE, ["b", "c"], 4) is None
    train_expert(tmp_path, env, ["a", "b"], cfg, "toy", updates=4, minutes=None, log=lambda m: None)
    log = [json.loads(x) for x in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [r["update"] for r in log] == [1, 2, 3, 4] and "cell_steps" not in log[-1]
    # update 1 starts uniformly (4 bins); from update 2 on 'b' draws bin 2 at 0.2 * 0.25 + 0.8 * 4 / 7
    assert log[0]["start_weight_max"] == pytest.approx(0.25)
    assert log[1]["start_weight_max"] == pytest.approx(0.05 + 0.8 * 4 / 7, rel=1e-6)
    assert log[3]["start_weight_max"] == pytest.approx(0.05 + 0.8 * 4 / 7, rel=1e-6)  # resumed, not uniform
