"""Sharded pytree checkpoints: round trip, shard sizes, keys, shape errors, index written last."""

import jax
import jax.numpy as jp
import numpy as np
import pytest

from hoijax.train import checkpoint


def test_sharded_round_trip(tmp_path):
    tree = {"a": jp.arange(100, dtype=jp.float32), "b": {"c": jp.ones((30, 2)), "n": jp.asarray(7, jp.int32)},
            "key": jax.random.PRNGKey(3), "typed": jax.random.key(5)}
    files = checkpoint.save(tmp_path, "s", tree, {"note": "x"}, shard_bytes=256)
    assert files[-1].name == "s.index.json" and len(files) >= 4  # 400 B + 240 B + ... over 256-B shards
    assert all(f.stat().st_size < 2048 for f in files)
    template = jax.tree.map(jp.zeros_like, {**tree, "typed": jax.random.key(0)})
    out, meta = checkpoint.restore(tmp_path, "s", template)
    assert meta == {"note": "x"} and checkpoint.exists(tmp_path, "s")
    np.testing.assert_array_equal(out["a"], tree["a"])
    np.testing.assert_array_equal(out["b"]["c"], tree["b"]["c"])
    assert int(out["b"]["n"]) == 7 and out["b"]["n"].dtype == jp.int32
    np.testing.assert_array_equal(jax.random.key_data(out["typed"]), jax.random.key_data(tree["typed"]))
    np.testing.assert_array_equal(out["key"], tree["key"])
    with pytest.raises(ValueError, match=r"\['a'\] has shape \(100,\), expected \(3,\)"):
        checkpoint.restore(tmp_path, "s", {**tree, "a": jp.zeros(3)})
    with pytest.raises(KeyError, match="lacks"):
        checkpoint.restore(tmp_path, "s", {**tree, "extra": jp.zeros(1)})


def test_a_save_never_overwrites_the_shards_an_index_names(tmp_path):
    """Each save writes a new generation of shards, then the index, then removes the old ones; a save that
    dies before its index leaves the previous checkpoint whole."""
    first = {"a": jp.arange(64, dtype=jp.float32), "b": jp.ones(64)}
    checkpoint.save(tmp_path, "s", first, {"updates": 1}, shard_bytes=256)
    names1 = sorted(p.name for p in tmp_path.glob("s.*.msgpack"))
    second = {"a": first["a"] + 1, "b": first["b"] * 2}
    checkpoint.save(tmp_path, "s", second, {"updates": 2}, shard_bytes=256)
    names2 = sorted(p.name for p in tmp_path.glob("s.*.msgpack"))
    assert len(names1) == len(names2) == 2 and not set(names1) & set(names2)  # the old generation is gone
    out, meta = checkpoint.restore(tmp_path, "s", first)
    assert meta == {"updates": 2} and float(out["a"][0]) == 1.0
    # a third save killed after its first shard: the stray shard is ignored, the second checkpoint restores
    (tmp_path / "s.g2-0.msgpack").write_bytes(b"half a shard")
    out, _ = checkpoint.restore(tmp_path, "s", first)
    np.testing.assert_array_equal(out["b"], second["b"])
    with pytest.raises(FileNotFoundError, match="no checkpoint 't'"):
        checkpoint.restore(tmp_path, "t", first)


def test_newest_prefers_the_fuller_checkpoint_unless_another_is_further_on(tmp_path):
    tree = {"a": jp.zeros(3)}
    assert checkpoint.newest(tmp_path, ("ppo", "weights"), "updates") is None
    checkpoint.save(tmp_path, "weights", tree, {"updates": 5})
    assert checkpoint.newest(tmp_path, ("ppo", "weights"), "updates") == "weights"
    checkpoint.save(tmp_path, "ppo", tree, {"updates": 5})
    assert checkpoint.newest(tmp_path, ("ppo", "weights"), "updates") == "ppo"  # a tie: the fuller one
    checkpoint.save(tmp_path, "weights", tree, {"updates": 9})  # brought back from a longer run elsewhere
    assert checkpoint.newest(tmp_path, ("ppo", "weights"), "updates") == "weights"
    checkpoint.save(tmp_path, "ppo", tree, {})  # written before checkpoints recorded their progress
    assert checkpoint.newest(tmp_path, ("ppo", "weights"), "updates") == "weights"
