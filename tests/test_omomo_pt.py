"""OMOMO per-clip torch files (InterMimic's `sub2_largetable_000.pt`) against the .npz bundle loader."""

import sys

import numpy as np
import pytest

from hoijax.data import omomo

torch = pytest.importorskip("torch")
CLIP = "sub2_largetable_000"
FIELDS = ("root_pos", "root_quat", "dof", "object_pos", "object_quat", "body_contact", "object_contact")


@pytest.fixture(scope="module")
def raw(data_root):
    with np.load(data_root / omomo.RETARGET_BUNDLE) as d:
        return d[CLIP]


def _save(path, obj):
    torch.save(obj, path)
    return path


def _assert_same_clip(a, b):
    for f in FIELDS:
        np.testing.assert_array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)), err_msg=f)
    assert (a.name, a.fps, a.text, a.object_name) == (b.name, b.fps, b.text, b.object_name)


def test_pt_clip_equals_bundle_clip(raw, tmp_path):
    ref = omomo.load_clips([CLIP])[0]
    assert omomo.is_placeholder_row(raw[0])  # the retargeted set's row 0, kept in its .pt files too
    c = omomo.load_pt_clip(_save(tmp_path / f"{CLIP}.pt", torch.from_numpy(raw)))
    _assert_same_clip(c, ref)
    landed = omomo.landing_row(raw[1:, 162:318].reshape(-1, 52, 3))
    # dropped: row 0 (all-zero quaternions) and the fall onto the floor
    assert landed > 0 and c.num_frames == len(raw) - 1 - landed
    assert c.object_name == "largetable" and c.text != ""
    # a dict holding the tensor reads the same
    d = omomo.load_pt_clip(_save(tmp_path / f"{CLIP}.pt", {"hoi_data": torch.from_numpy(raw), "fps": 30}))
    _assert_same_clip(d, ref)


def test_drop_first_is_automatic_and_overridable(raw, tmp_path):
    f = _save(tmp_path / f"{CLIP}.pt", torch.from_numpy(raw[1:]))  # a source-set clip: no placeholder
    assert omomo.load_pt_clip(f).num_frames == len(raw) - 1  # kept whole: a real row 0, so no landing cut
    assert omomo.load_pt_clip(f, drop_first=True, land=False).num_frames == len(raw) - 2
    with pytest.raises(ValueError, match=rf"clip {CLIP}: root quaternion not unit \(\|q\|=0.0000\) in row 0"):
        omomo.load_pt_clip(_save(tmp_path / f"{CLIP}.pt", torch.from_numpy(raw)), drop_first=False)


def test_bad_rows_name_clip_and_row(raw, tmp_path):
    nan = raw.copy()
    nan[7, 200] = np.nan
    with pytest.raises(ValueError, match=rf"^clip {CLIP}: non-finite values in row 7$"):
        omomo.load_pt_clip(_save(tmp_path / f"{CLIP}.pt", torch.from_numpy(nan)))
    off = raw.copy()
    off[3, 321:325] *= 1.1
    with pytest.raises(ValueError, match=rf"^clip {CLIP}: object quaternion not unit \(\|q\|=1.1000\) in row 3$"):
        omomo.load_pt_clip(_save(tmp_path / f"{CLIP}.pt", torch.from_numpy(off)))
    with pytest.raises(ValueError, match=r"expected \(T, 591\) rows, got \(10, 590\)"):
        omomo.load_pt_clip(_save(tmp_path / "sub2_x_000.pt", torch.zeros(10, 590)))
    with pytest.raises(ValueError, match="expected one .* tensor in the dict, found 2"):
        t = torch.from_numpy(raw)
        omomo.load_pt_clip(_save(tmp_path / "two.pt", {"a": t, "b": t}))


def test_pt_dir_sorted_subject_filter_and_texts(raw, tmp_path, data_root):
    with np.load(data_root / omomo.RETARGET_BUNDLE) as d:
        names = sorted(d.files)[:2]
        for k in names:
            _save(tmp_path / f"{k}.pt", torch.from_numpy(d[k]))
    _save(tmp_path / "sub99_largetable_000.pt", torch.from_numpy(raw))
    clips = omomo.load_pt_dir(tmp_path, subjects=("sub2",))
    assert [c.name for c in clips] == names
    for c, ref in zip(clips, omomo.load_clips(names), strict=True):
        _assert_same_clip(c, ref)
    assert len(omomo.load_pt_dir(tmp_path)) == 3
    with pytest.raises(FileNotFoundError, match="no OMOMO .pt clips"):
        omomo.load_pt_dir(tmp_path, subjects=("sub5",))


def test_missing_torch_says_how_to_fix(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "torch", None)  # import torch -> ImportError
    with pytest.raises(ImportError, match=r"pip install torch \(or use the .npz bundle\)"):
        omomo.read_pt_rows(tmp_path / "x.pt")
