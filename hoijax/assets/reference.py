"""Facts read off InterMimic's SMPL-X humanoid XML (a user-supplied reference, never committed).

Only numbers are taken from it: rest offsets, hinge ranges, PD gains and body masses. hoijax builds its
own model in code (`hoijax.assets.humanoid`); this reader is used to fit the shipped skeleton table and
by tests that compare the two.
"""

from __future__ import annotations

import dataclasses
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from hoijax.body import names

REFERENCE_XML = Path("reference") / "intermimic_smplx_omomo.xml"


def data_root() -> Path:
    """The data root: $HOIJAX_DATA, else `data/external` in the repository, else ../shared/data."""
    env = os.environ.get("HOIJAX_DATA")
    if env:
        return Path(env)
    repo = Path(__file__).resolve().parents[2]
    for cand in (repo / "data" / "external", repo.parent / "shared" / "data"):
        if cand.exists():
            return cand
    return repo / "data" / "external"


def reference_xml_path(root: Path | None = None) -> Path:
    path = (root or data_root()) / REFERENCE_XML
    if not path.exists():
        raise FileNotFoundError(
            f"reference humanoid not found at {path}: put intermimic_smplx_omomo.xml under "
            "$HOIJAX_DATA/reference/ (or set HOIJAX_DATA to the shared data folder)")
    return path


@dataclasses.dataclass(frozen=True)
class ReferenceFacts:
    offsets: np.ndarray  # (52, 3) body position in its parent's frame, m
    ranges_deg: np.ndarray  # (153, 2)
    kp: np.ndarray  # (153,)
    kd: np.ndarray  # (153,)
    armature: np.ndarray  # (153,)
    body_mass: np.ndarray  # (52,) kg, as MuJoCo compiles the reference

    @property
    def rest_positions(self) -> np.ndarray:
        """(52, 3) rest joint positions with the pelvis at the origin."""
        return offsets_to_positions(self.offsets)


def offsets_to_positions(offsets: np.ndarray) -> np.ndarray:
    pos = np.zeros_like(offsets)
    for i, p in enumerate(names.PARENTS):
        pos[i] = offsets[i] if p < 0 else pos[p] + offsets[i]
    return pos


def read_reference(path: Path | None = None) -> ReferenceFacts:
    """Parse the reference XML's bodies and joints in hoijax's order."""
    path = path or reference_xml_path()
    root = ET.parse(path).getroot()
    bodies = {b.get("name"): b for b in root.iter("body")}
    missing = [n for n in names.BODY_NAMES if n not in bodies]
    if missing:
        raise ValueError(f"reference XML {path} lacks bodies {missing}")
    offsets = np.array([[float(v) for v in bodies[n].get("pos").split()] for n in names.BODY_NAMES])
    offsets[0] = 0.0
    joints = {j.get("name"): j for j in root.iter("joint")}
    rng, kp, kd, arm = [], [], [], []
    for dof in names.DOF_NAMES:
        j = joints[dof]
        rng.append([float(v) for v in j.get("range").split()])
        kp.append(float(j.get("stiffness")))
        kd.append(float(j.get("damping")))
        arm.append(float(j.get("armature")))
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(path))
    mass = np.array([model.body(n).mass[0] for n in names.BODY_NAMES])
    return ReferenceFacts(offsets, np.array(rng), np.array(kp), np.array(kd), np.array(arm), mass)


def reference_body_positions(root_pos: np.ndarray, root_quat: np.ndarray, dof: np.ndarray,
                             path: Path | None = None) -> np.ndarray:
    """(T, 52, 3) body positions by MuJoCo's kinematics of the reference XML driven by the angles."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(path or reference_xml_path()))
    d = mujoco.MjData(m)
    ids = [m.body(n).id for n in names.BODY_NAMES]
    out = np.zeros((len(dof), 52, 3))
    for t in range(len(out)):
        d.qpos[:3], d.qpos[3:7], d.qpos[7:] = root_pos[t], root_quat[t], dof[t]
        mujoco.mj_kinematics(m, d)
        out[t] = d.xpos[ids]
    return out
