"""Text encoder (hoijax.planning.text): all-MiniLM-L6-v2 in Flax vs sentence-transformers; cache; prompt table."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pytest

from hoijax.planning import text

FIXTURE = Path(__file__).parent / "fixtures" / "minilm_reference.json"
TOL = 1e-4  # max abs, per the issue; measured ~3e-7 against the live model on CPU


@pytest.fixture(scope="module")
def encoder():
    return text.load_text_encoder()


@pytest.fixture(scope="module")
def reference():
    return json.loads(FIXTURE.read_text())


@pytest.fixture(scope="module")
def ours(encoder, reference):
    return text.encode(encoder, reference["prompts"])


@pytest.fixture(scope="module")
def sentence_model():
    os.environ["HF_HUB_OFFLINE"] = "1"  # the local package folder only, never the hub
    st = pytest.importorskip("sentence_transformers")
    return st.SentenceTransformer(str(text.package_model_dir()), device="cpu")


# --- prompt table ---


def test_style_prompts_follow_the_paper():
    assert text.style_prompt("jump_forward", "largetable_carry") == \
        "a person jumps forward while carrying a large object"  # the paper's example pair
    assert text.style_prompt("run_forward") == "a person runs straight"
    assert text.style_prompt("dance", "clothesstand_left") == \
        "a person dances while carrying a long object with his left hand"
    table = text.default_prompts()
    assert len(table) == 24 and len(set(table.values())) == 24
    assert {s for s, _ in table} == set(text.STYLES)
    assert {c for _, c in table} == set(text.CATEGORIES) | {None}
    for (s, c), p in table.items():
        assert p.startswith(text.STYLE_TEXT[s]) and (c is None) == ("while" not in p)


def test_categories_match_the_procedural_priors():
    from hoijax.data import procedural

    assert text.CATEGORIES == procedural.CATEGORIES


def test_prompt_table_errors():
    with pytest.raises(ValueError, match="unknown motion style 'moonwalk'"):
        text.style_prompt("moonwalk")
    with pytest.raises(ValueError, match="unknown interaction category 'largebox'"):
        text.style_prompt("dance", "largebox")
    with pytest.raises(ValueError, match="unknown motion style"):
        text.style_prompt("Dance", "smallbox")


# --- tokenizer ---


def test_token_ids_match_fixture(encoder, reference):
    ids = text.token_ids(encoder, reference["prompts"])
    assert ids == reference["input_ids"]
    long = max(ids, key=len)
    assert len(long) == 256 == reference["max_seq_length"] and long[0] == 101 and long[-1] == 102
    assert ids[reference["prompts"].index("")] == [101, 102]
    with pytest.raises(TypeError, match="list of strings"):
        text.token_ids(encoder, "a person dances")


def test_token_ids_match_transformers(encoder, reference, sentence_model):
    prompts = reference["prompts"]
    feats = sentence_model.preprocess(prompts)
    mask = feats["attention_mask"].numpy()
    st_ids = [row[m > 0].tolist() for row, m in zip(feats["input_ids"].numpy(), mask, strict=True)]
    assert text.token_ids(encoder, prompts) == st_ids
    from transformers import AutoTokenizer

    hf = AutoTokenizer.from_pretrained(str(text.package_model_dir()))
    assert text.token_ids(encoder, prompts) == hf(prompts, truncation=True, max_length=256)["input_ids"]


# --- embeddings ---


def test_pooling_and_normalisation_by_hand():
    tokens = np.array([[[2.0, 4.0], [4.0, 4.0], [100.0, -100.0]],
                       [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]], np.float32)  # row 0: last token is padding
    mask = np.array([[1, 1, 0], [0, 0, 0]])
    got = np.asarray(text.mean_pool_normalize(tokens, mask))
    # row 0: mean (3, 4) over the 2 real tokens, norm 5; row 1: nothing attended -> zeros, not NaN
    np.testing.assert_allclose(got, [[0.6, 0.8], [0.0, 0.0]], atol=1e-7)


def test_embeddings_match_fixture(ours, reference):
    ref = np.asarray(reference["embeddings"], np.float32)
    assert ours.shape == ref.shape == (len(reference["prompts"]), text.EMBED_DIM) and ours.dtype == np.float32
    err = np.abs(ours - ref).max()
    print(f"max abs diff vs committed sentence-transformers fixture: {err:.2e}")
    assert err < TOL
    np.testing.assert_allclose(np.linalg.norm(ours, axis=1), 1.0, atol=1e-6)
    # different prompts give different directions; the style-only and category prompts differ too
    cos = ours @ ours.T
    assert cos[~np.eye(len(cos), dtype=bool)].max() < 0.99


def test_embeddings_match_sentence_transformers(ours, reference, sentence_model):
    ref = sentence_model.encode(reference["prompts"], batch_size=8, convert_to_numpy=True)
    err = np.abs(ours - ref).max()
    print(f"max abs diff vs live SentenceTransformer: {err:.2e}")
    assert err < TOL


def test_embedding_is_independent_of_batch_and_bucket(encoder, ours, reference):
    prompts = reference["prompts"]
    k = prompts.index("jump")
    alone = text.encode(encoder, ["jump"])  # a batch of one, padded with empty rows
    np.testing.assert_allclose(alone[0], ours[k], atol=1e-6)
    assert text.encode(encoder, []).shape == (0, text.EMBED_DIM)
    assert text.bucket_length(encoder, 3) == 32 and text.bucket_length(encoder, 33) == 64
    with pytest.raises(ValueError, match="257 tokens exceed the largest length bucket 256"):
        text.bucket_length(encoder, 257)


def test_weight_mapping_errors(encoder):
    from safetensors.numpy import load_file

    tensors = load_file(str(text.package_model_dir() / "model.safetensors"))
    missing = {k: v for k, v in tensors.items() if k != "encoder.layer.5.output.dense.bias"}
    with pytest.raises(KeyError, match="encoder.layer.5.output.dense.bias"):
        text.params_from_tensors(missing, encoder.bert)
    with pytest.raises(ValueError, match="not used by the encoder: \\['encoder.layer.6"):
        text.params_from_tensors({**tensors, "encoder.layer.6.output.dense.bias": tensors["pooler.dense.bias"]},
                                 encoder.bert)
    wrong = {**tensors, "encoder.layer.0.intermediate.dense.bias": np.zeros(7, np.float32)}
    with pytest.raises(ValueError, match="do not match"):
        text.params_from_tensors(wrong, encoder.bert)
    with pytest.raises(ValueError, match="max_seq_length 300 exceeds the largest bucket 256"):
        text.load_text_encoder(text.TextConfig(max_seq_length=300))


# --- cache ---


def _no_encode(*_):
    raise AssertionError("encode called for a cached prompt")


def test_cache_returns_identical_vectors(encoder, ours, reference, tmp_path, monkeypatch):
    prompts = reference["prompts"]
    a, b = prompts[0], prompts[1]
    cache = text.EmbeddingCache(encoder, tmp_path)
    first = cache([a, b, a])
    np.testing.assert_array_equal(first[0], first[2])
    np.testing.assert_allclose(first[:2], ours[:2], atol=1e-6)
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == sorted(f"{text.cache_key(encoder, p)}.npy" for p in (a, b))  # no temp files left
    monkeypatch.setattr(text, "encode", _no_encode)
    again = cache([b, a])  # from memory
    np.testing.assert_array_equal(again, first[[1, 0]])
    again[0] = 0.0  # callers get copies
    np.testing.assert_array_equal(cache([b])[0], first[1])
    fresh = text.EmbeddingCache(encoder, tmp_path)([a, b])  # from disk, bitwise equal
    np.testing.assert_array_equal(fresh, first[:2])
    # the disk file really is what is read: a planted vector comes back
    planted = np.full(text.EMBED_DIM, 0.5, np.float32)
    np.save(tmp_path / f"{text.cache_key(encoder, 'planted')}.npy", planted)
    np.testing.assert_array_equal(text.EmbeddingCache(encoder, tmp_path)(["planted"])[0], planted)
    with pytest.raises(TypeError, match="list of strings"):
        cache("a person dances")


def test_cache_key_covers_weights_truncation_and_prompt(encoder):
    k = text.cache_key(encoder, "a person dances")
    assert k != text.cache_key(encoder, "a person dances ")
    assert k != text.cache_key(dataclasses.replace(encoder, weights_sha256="0" * 64), "a person dances")
    cfg = dataclasses.replace(encoder.config, max_seq_length=128)
    assert k != text.cache_key(dataclasses.replace(encoder, config=cfg), "a person dances")


def test_cache_writes_atomically(encoder, tmp_path, monkeypatch):
    prompt = "a person does a high kick"
    path = tmp_path / f"{text.cache_key(encoder, prompt)}.npy"

    def crash(src, dst):
        raise OSError("disk full")

    import hoijax.atomic

    monkeypatch.setattr(hoijax.atomic.os, "replace", crash)
    with pytest.raises(OSError, match="disk full"):
        text.EmbeddingCache(encoder, tmp_path)([prompt])
    assert list(tmp_path.iterdir()) == []  # neither a partial file nor a stray temp file
    monkeypatch.undo()
    path.write_bytes(b"\x93NUMPY truncated")  # a torn file from elsewhere is recomputed and replaced
    v = text.EmbeddingCache(encoder, tmp_path)([prompt])[0]
    np.testing.assert_array_equal(np.load(path), v)
    np.testing.assert_allclose(v, text.encode(encoder, [prompt])[0], atol=1e-6)
