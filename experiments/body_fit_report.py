"""How well a body replays the OMOMO_retarget_all clips: fitted vs neutral vs the reference humanoid.

    python experiments/body_fit_report.py [--clips sub2_largetable_000 ...]

Per body: joint positions from our FK vs MuJoCo's kinematics of the reference XML driven by the same
angles (median error per body). Hand contact: in frames where a hand body's contact flag is set,
the distance of the nearest flagged hand body to the object's mesh surface (median, share < 3 cm), over
all of them and over the `lifted` ones (object more than 0.2 m above its lowest height in the clip), where
the hands alone must hold the object up.
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jp
import numpy as np
import trimesh

from hoijax.assets.reference import data_root, reference_body_positions
from hoijax.body import names, skeleton
from hoijax.body.fk import forward_kinematics
from hoijax.data.omomo import load_bundle
from hoijax.eval.hand_contact import HAND_IDS, hand_surface_distance

LIFT_M = 0.2  # a frame is `lifted` when the object is this far above its lowest height in the clip


def reference_positions(c: dict) -> np.ndarray:
    return reference_body_positions(c["root_pos"], c["root_quat"], c["dof"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--clips", nargs="+", default=[f"sub2_largetable_00{i}" for i in range(6)])
    a = p.parse_args()
    clips = load_bundle(names=a.clips)
    obj = a.clips[0].split("_")[1]
    mesh = trimesh.load(data_root() / "objects" / obj / f"{obj}.obj", force="mesh", process=False)
    fk = jax.jit(forward_kinematics)
    refs = {k: reference_positions(c) for k, c in clips.items()}
    bodies = {"reference": None, "fitted": skeleton.fitted_skeleton(), "neutral": skeleton.neutral_skeleton()}
    for label, skel in bodies.items():
        errs, dists, lifted = [], [], []
        for k, c in clips.items():
            if skel is None:
                P = refs[k]
            else:
                P = np.asarray(fk(skel.offsets, jp.asarray(c["root_pos"], jp.float32),
                                  jp.asarray(c["root_quat"], jp.float32),
                                  jp.asarray(c["dof"], jp.float32))[0], np.float64)
            errs.append(np.linalg.norm(P - refs[k], axis=-1))
            dists.append(hand_surface_distance(P, c["body_contact"], c["object_pos"], c["object_quat"], mesh))
            z = np.asarray(c["object_pos"])[:, 2]
            flagged = np.asarray(c["body_contact"])[:, HAND_IDS].any(1)  # the frames hand_surface_distance keeps
            lifted.append((z > z.min() + LIFT_M)[flagged])
        e, d, up = np.concatenate(errs), np.concatenate(dists), np.concatenate(lifted)
        med = np.median(e, axis=0)
        print(json.dumps({
            "body": label, "clips": len(clips), "contact_frames": int(len(d)),
            "worst_body_median_err_cm": round(100 * float(med.max()), 2),
            "worst_body": names.BODY_NAMES[int(med.argmax())],
            "mean_body_median_err_cm": round(100 * float(med.mean()), 2),
            "hand_contact_median_cm": round(100 * float(np.median(d)), 2),
            "hand_contact_within_3cm_pct": round(100 * float((d < 0.03).mean()), 1),
            "lifted_contact_frames": int(up.sum()),
            "lifted_hand_contact_median_cm": round(100 * float(np.median(d[up])), 2) if up.any() else None,
            "lifted_hand_contact_within_3cm_pct":
                round(100 * float((d[up] < 0.03).mean()), 1) if up.any() else None}))


if __name__ == "__main__":
    main()
