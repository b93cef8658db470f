"""experiments/train_planner.py pack --clips: a corpus cut to some clips keeps their frames and texts aligned."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).parents[1] / "experiments" / "train_planner.py"
spec = importlib.util.spec_from_file_location("train_planner", SCRIPT)
train_planner = importlib.util.module_from_spec(spec)
spec.loader.exec_module(train_planner)


def test_keep_clips_cuts_frames_and_renumbers_texts():
    # three clips of 2, 3 and 1 frames (frame values = clip index), texts 2, 0, 2
    d = {"feats": np.array([[0.0], [0], [1], [1], [1], [2]], np.float16),
         "clip_start": np.array([0, 2, 5], np.int32), "clip_len": np.array([2, 3, 1], np.int32),
         "text_id": np.array([2, 0, 2], np.int32), "texts": np.array(["walk", "jump", "run"]),
         "names": np.array(["deepmimic_run", "cmu_jump", "deepmimic_run_mirror"]),
         "source": np.array(["deepmimic", "cmu", "deepmimic"]), "text_emb": np.zeros((3, 4), np.float32)}
    got = train_planner.keep_clips(d, ["run"])
    assert list(got["names"]) == ["deepmimic_run", "deepmimic_run_mirror"]
    np.testing.assert_array_equal(got["feats"][:, 0], [0, 0, 2])
    np.testing.assert_array_equal(got["clip_start"], [0, 2])
    np.testing.assert_array_equal(got["clip_len"], [2, 1])
    assert list(got["texts"]) == ["run"] and list(got["text_id"]) == [0, 0]
    assert "text_emb" not in got  # pack embeds the kept texts again
    both = train_planner.keep_clips(d, ["jump", "mirror"])
    assert list(both["texts"][both["text_id"]]) == ["walk", "run"]
    with pytest.raises(ValueError, match="kick"):
        train_planner.keep_clips(d, ["kick"])
