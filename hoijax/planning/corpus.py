"""The planner's training corpus: every available motion clip as features + text, cached on disk.

Sources (whatever the data root holds): DeepMimic humanoid3d clips, Bandai-Namco BVH (text from
content + style), CMU/SFU jumps and dances (text from index.json), OMOMO_retarget_all body motion with
its annotations (the object is ignored), and the procedural HOI priors of the five categories (always:
they need no data). Every clip is mirrored (left/right words in the text swapped). Speed changes are
applied on the fly by the sampler (train.py), not stored.

The corpus is a flat frame array with clip starts, so the sampler can crop windows in jit:
    feats (N, NFEATS) float32, clip_start (C,), clip_len (C,), text_id (C,), texts (U,), source (C,)
Each retargeted clip is cached by source file + loader version under data/cache/planner/clips/, so an
interrupted build resumes; the corpus file is written atomically.
"""

from __future__ import annotations

import hashlib
import json
import re
import time
from pathlib import Path

import jax
import jax.numpy as jp
import numpy as np

from hoijax.assets.reference import data_root
from hoijax.atomic import savez
from hoijax.body.fk import forward_kinematics
from hoijax.body.skeleton import fitted_skeleton, load_table
from hoijax.data import retarget
from hoijax.data.clip import MotionClip, mirror
from hoijax.data.procedural import PRIOR_VERSION
from hoijax.planning import representation as rep

# 8: hovering stretches lowered onto the floor (retarget.ground_hover); a loader clip's mirror settled on the floor
#    on its own (retarget.settle: the fitted body is not symmetric)
# 7: OMOMO retargeted clips begin where the body has landed (data/omomo.py landing_row), not 4-14 cm in the air
# 6: floor_feet picks the toe bend over the whole clip (Viterbi, retarget._smooth_toe_choice), not frame by frame
# 5: OMOMO's dof columns read as per-joint rotation vectors and turned into hinge triples (data/omomo.py);
#    4 was the close_loop trial of session 18 (docs/EXPERTS.md), never the default
# 3: joints resampled as rotations (slerp), not as hinge angles
# 2: BVH and DeepMimic feet floored (retarget.floor_feet), new procedural priors
LOADER_VERSION = "8"
# sources whose loaders end with retarget.settle (floor=True)
SETTLED = ("deepmimic", "bandai", "bandai2", "cmu")
CACHE = Path(__file__).resolve().parents[2] / "data" / "cache" / "planner"


def body_key(table: dict | None = None) -> str:
    """A short hash of the body table (skeleton and collision primitives): retargeting reads both (the soles
    put clips on the floor), so a cached clip of another body is stale."""
    return hashlib.sha1(json.dumps(table or load_table(), sort_keys=True).encode()).hexdigest()[:8]


BODY_KEY = body_key()
# the default corpus file; a new loader, prior version or body rebuilds it
CORPUS = CACHE / f"corpus_v{LOADER_VERSION}_prior{PRIOR_VERSION}_body{BODY_KEY}.npz"
FPS = 30.0


def cmu_text(entry: dict) -> str:
    """A sentence from a CMU/SFU index.json entry (category + description keywords)."""
    d = entry.get("description", "").lower()
    cat = entry.get("category", "")
    if cat == "jump" or "jump" in d or "hop" in d:
        if "rope" in d:
            return "a person jumps rope"
        if "side" in d and "skip" in d:
            return "a person skips sideways"
        if "hop" in d and "jump" not in d:
            return "a person hops on one foot"
        if "down" in d:
            return "a person climbs up and jumps down"
        return "a person jumps forward" if "forward" in d else "a person jumps with both feet"
    if "cartwheel" in d:
        return "a person does a cartwheel"
    if cat == "dance" or "dance" in d:
        if "pirouette" in d:
            return "a person dances and spins"
        return "a person dances with big leaps" if "grand" in d else "a person dances with leaps"
    return "a person moves"


def swap_sides(text: str) -> str:
    """'left' <-> 'right' in a sentence (for mirrored clips)."""
    return re.sub(r"\b(left|right)\b", lambda m: "right" if m.group(1) == "left" else "left", text)


@jax.jit
def _features(offsets, root_pos, root_quat, dof):
    P, _ = forward_kinematics(offsets, root_pos, root_quat, dof)
    return rep.encode(root_pos, root_quat, dof, rep.foot_contacts(P, FPS), FPS)


def _clip_arrays(clip: MotionClip, offsets, bucket: int = 256) -> np.ndarray:
    """(T, NFEATS) features of a 30 fps clip; padded to a bucket of frames so jit compiles rarely."""
    if abs(clip.fps - FPS) > 1e-6:
        raise ValueError(f"clip {clip.name} is at {clip.fps} fps, the corpus needs {FPS}")
    T = clip.num_frames
    n = int(np.ceil(T / bucket) * bucket)
    pad = lambda a: jp.asarray(np.concatenate([np.asarray(a), np.repeat(np.asarray(a)[-1:], n - T, 0)], 0))
    f = _features(jp.asarray(offsets, jp.float32), pad(clip.root_pos), pad(clip.root_quat), pad(clip.dof))
    f = np.array(f)[:T]
    f[-1, rep.ROOT_VEL] = f[-2, rep.ROOT_VEL]  # the last frame repeats the one before (as encode does)
    f[-1, rep.YAW_RATE] = f[-2, rep.YAW_RATE]
    return f


def _cached(key: str, build) -> dict | None:
    path = CACHE / "clips" / f"{hashlib.sha1((LOADER_VERSION + BODY_KEY + key).encode()).hexdigest()[:16]}.npz"
    if path.exists():
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    out = build()
    if out is None:
        return None
    savez(path, **out)
    return out


def source_clips(root: Path | None = None, log=print) -> list[dict]:
    """[{name, source, text, feats (T, NFEATS)}] for every available clip and its mirror."""
    root = root or data_root()
    skel, geoms = fitted_skeleton(), load_table()["geoms"]
    offsets = skel.offsets
    todo: list[tuple[str, str, object]] = []  # (key, source, loader -> MotionClip)

    dm = root / "deepmimic"
    if dm.exists():
        from hoijax.data.deepmimic import load_deepmimic

        for p in sorted(dm.glob("humanoid3d_*.txt")):
            name = p.stem.removeprefix("humanoid3d_")
            todo.append((f"dm:{name}:{p.stat().st_size}", "deepmimic",
                         lambda n=name: load_deepmimic(n, offsets, geoms, cycles=3)))
    from hoijax.data.mocap import bandai_text, load_bvh_clip

    for src in ("bandai", "bandai2"):
        for p in sorted((root / src).glob("*.bvh")) if (root / src).exists() else []:
            todo.append((f"{src}:{p.name}:{p.stat().st_size}", src,
                         lambda p=p: load_bvh_clip(p, offsets, geoms, text=bandai_text(p))[0]))
    cmu = root / "cmu"
    if cmu.exists():
        index = json.loads((cmu / "index.json").read_text()) if (cmu / "index.json").exists() else {}
        for p in sorted(cmu.glob("*.bvh")):
            text = cmu_text(index.get(p.name, {}))
            todo.append((f"cmu:{p.name}:{p.stat().st_size}", "cmu",
                         lambda p=p, t=text: load_bvh_clip(p, offsets, geoms, text=t)[0]))
    try:
        from hoijax.data.omomo import clip_names, load_clips

        for n in clip_names(root):
            todo.append((f"omomo:{n}", "omomo", lambda n=n: load_clips([n], root)[0]))
    except FileNotFoundError:
        pass
    from hoijax.assets.objects import load_object
    from hoijax.data.procedural import CATEGORIES, CATEGORY, procedural_prior

    for c in CATEGORIES:
        todo.append((f"procedural:{c}:v{PRIOR_VERSION}", "procedural", lambda c=c: procedural_prior(
            c, skel, load_object(CATEGORY[c].object_name, procedural=True).extents)))

    out = []
    for i, (key, source, load) in enumerate(todo):
        t0 = time.perf_counter()

        def build(load=load, source=source):
            clip = load()
            if clip.num_frames < 8:
                return None
            m = mirror(clip)
            if source in SETTLED:  # the loader settled the clip on the floor; its mirror needs it too
                m = retarget.settle(m, offsets, geoms)
            return {"feats": _clip_arrays(clip, offsets), "feats_mirror": _clip_arrays(m, offsets),
                    "text": np.array(clip.text or "a person moves"), "name": np.array(clip.name)}

        try:
            d = _cached(key, build)
        except Exception as e:  # a clip that fails to load is reported and skipped, never silently
            log(f"[corpus] skip {key}: {type(e).__name__}: {e}")
            continue
        if d is None:
            continue
        text = str(d["text"])
        out.append({"name": str(d["name"]), "source": source, "text": text, "feats": d["feats"]})
        out.append({"name": str(d["name"]) + "_mirror", "source": source, "text": swap_sides(text),
                    "feats": d["feats_mirror"]})
        log(f"[corpus] {i + 1}/{len(todo)} {key} {len(d['feats'])} frames {time.perf_counter() - t0:.1f}s")
    return out


def write_corpus(clips: list[dict], path: Path, log=print) -> Path:
    """[{name, source, text, feats}] -> the corpus .npz (see the module docstring), written atomically."""
    if not clips:
        raise RuntimeError("no clips for the planner corpus")
    texts = sorted({c["text"] for c in clips})
    lens = np.array([len(c["feats"]) for c in clips], np.int32)
    savez(path, feats=np.concatenate([c["feats"] for c in clips]).astype(np.float32),
                  clip_start=np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int32), clip_len=lens,
                  text_id=np.array([texts.index(c["text"]) for c in clips], np.int32), texts=np.array(texts),
                  names=np.array([c["name"] for c in clips]), source=np.array([c["source"] for c in clips]))
    log(f"[corpus] {len(clips)} clips, {int(lens.sum())} frames ({lens.sum() / FPS / 60:.1f} min), "
        f"{len(texts)} texts -> {path}")
    return path


def clip_entries(clip: MotionClip, source: str, offsets) -> list[dict]:
    """A clip and its mirror as corpus entries."""
    text = clip.text or "a person moves"
    return [{"name": clip.name, "source": source, "text": text, "feats": _clip_arrays(clip, offsets)},
            {"name": clip.name + "_mirror", "source": source, "text": swap_sides(text),
             "feats": _clip_arrays(mirror(clip), offsets)}]


def build_corpus(path: Path | None = None, root: Path | None = None, log=print) -> Path:
    """Every available source clip (and mirror) in one corpus file; returns its path."""
    return write_corpus(source_clips(root, log), path or CORPUS, log)


if __name__ == "__main__":
    build_corpus()
