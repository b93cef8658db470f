"""Contact extraction from MJX data: per-body flags and normal forces, hand-object contact.

A contact counts as active when its distance is below zero (penetration) or it carries force.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp
import mujoco
import numpy as np

from hoijax.assets.scene import OBJECT_BODY
from hoijax.body import names


@dataclasses.dataclass(frozen=True)
class ContactIndex:
    """Static lookup tables resolved once from the MjModel."""

    geom_body: np.ndarray  # (ngeom,) index into names.BODY_NAMES, -1 floor/world, -2 object
    hand_mask: np.ndarray  # (52,) bool: wrist + finger bodies
    nbody: int = names.NUM_BODIES

    @staticmethod
    def from_model(m: mujoco.MjModel) -> ContactIndex:
        if m.opt.cone != mujoco.mjtCone.mjCONE_PYRAMIDAL:  # contact_normal_forces reads pyramid edge rows
            raise ValueError(f"contact forces are read for pyramidal friction cones; the model's cone is "
                             f"{mujoco.mjtCone(m.opt.cone).name}")
        hum = {m.body(n).id: i for i, n in enumerate(names.BODY_NAMES)}
        obj = m.body(OBJECT_BODY).id if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY) >= 0 else -99
        gb = np.array([hum.get(int(b), -2 if int(b) == obj else -1) for b in m.geom_bodyid])
        hands = set(names.HAND_BODIES["L"] + names.HAND_BODIES["R"])
        return ContactIndex(gb, np.array([n in hands for n in names.BODY_NAMES]))


def _contact(d):
    return d._impl.contact


def contact_normal_forces(d) -> jax.Array:
    """(ncon,) normal force per contact row (pyramidal cone: sum of the pyramid edge forces)."""
    c = _contact(d)
    efc = d._impl.efc_force
    if c.dist.shape[0] == 0:
        return jp.zeros((0,))
    n_edges = 2 * (c.dim - 1)  # condim 3 -> 4 rows
    max_rows = int(np.max(np.asarray(n_edges))) if np.asarray(n_edges).size else 0
    rows = c.efc_address[:, None] + jp.arange(max_rows)[None]
    valid = (c.efc_address[:, None] >= 0) & (jp.arange(max_rows)[None] < n_edges[:, None])
    f = jp.where(valid, efc[jp.clip(rows, 0, efc.shape[0] - 1)], 0.0)
    return f.sum(-1)


def body_contacts(idx: ContactIndex, d) -> dict[str, jax.Array]:
    """Per-body contact flags (52,) and normal force (52,), and hand-object contact flags.

    Returns dict with: body_flags (any contact), body_force, object_flags (52,) bool (contact with the
    object: the meaning of the HOI clips' contact labels), object_contact (bool: any humanoid-object
    contact), hand_object (2,) bool for left/right hand, object_floor (bool).
    """
    c = _contact(d)
    if c.dist.shape[0] == 0:
        z = jp.zeros(idx.nbody)
        return dict(body_flags=z > 0, body_force=z, object_flags=z > 0, object_contact=jp.array(False),
                    hand_object=jp.zeros(2, bool), object_floor=jp.array(False))
    return summarise_contacts(idx, c.geom, c.dist, contact_normal_forces(d))


def warp_body_contacts(idx: ContactIndex, d) -> dict[str, jax.Array]:
    """`body_contacts` of one env of MuJoCo Warp data. Warp keeps one contact list for the whole batch, so an
    env finds its own contacts through its constraint rows: each contact row's efc_id is its contact's index."""
    w = d._impl
    rows = jp.arange(w.efc__type.shape[-1])
    kinds = jp.array([int(mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS),
                      int(mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL)])
    valid = (rows < w.nefc) & jp.isin(w.efc__type, kinds)
    cid = jp.where(valid, w.efc__id, 0)
    return summarise_contacts(idx, w.contact__geom[cid], w.contact__dist[cid], jp.where(valid, w.efc__force, 0.0),
                              valid)


def summarise_contacts(idx: ContactIndex, geom, dist, force, valid=None) -> dict[str, jax.Array]:
    """`body_contacts` of a list of contacts: geom pairs (n, 2), distance (n,), normal force (n,), and which
    rows are real (`valid`; padded rows of a fixed-size list are not)."""
    active = (dist < 0.0) | (force > 1e-6)
    if valid is not None:
        active = active & valid
    gb = jp.asarray(idx.geom_body)[jp.clip(geom, 0, len(idx.geom_body) - 1)]  # (n, 2)
    seg = lambda v, b: jax.ops.segment_sum(v, jp.where(b >= 0, b, idx.nbody), idx.nbody + 1)[:-1]
    flags = (seg(active.astype(jp.float32), gb[:, 0]) + seg(active.astype(jp.float32), gb[:, 1])) > 0
    bforce = seg(force * active, gb[:, 0]) + seg(force * active, gb[:, 1])
    is_obj = (gb == -2)
    hum_obj = active & (is_obj[:, 0] | is_obj[:, 1]) & ((gb[:, 0] >= 0) | (gb[:, 1] >= 0))
    hum_body = jp.where(gb[:, 0] >= 0, gb[:, 0], gb[:, 1])
    obj_flags = seg(hum_obj.astype(jp.float32), jp.where(hum_obj, hum_body, -1)) > 0
    left = jp.isin(hum_body, jp.array([names.BODY_INDEX[b] for b in names.HAND_BODIES["L"]]))
    right = jp.isin(hum_body, jp.array([names.BODY_INDEX[b] for b in names.HAND_BODIES["R"]]))
    obj_floor = active & (is_obj[:, 0] | is_obj[:, 1]) & ((gb[:, 0] == -1) | (gb[:, 1] == -1))
    return dict(body_flags=flags, body_force=bforce, object_flags=obj_flags, object_contact=hum_obj.any(),
                hand_object=jp.stack([(hum_obj & left).any(), (hum_obj & right).any()]),
                object_floor=obj_floor.any())


def mujoco_body_contacts(idx: ContactIndex, m: mujoco.MjModel, d: mujoco.MjData) -> dict[str, np.ndarray]:
    """`body_contacts` from plain MuJoCo (C) data: the same dict, as numpy arrays."""
    flags, force, obj_flags = np.zeros(idx.nbody, bool), np.zeros(idx.nbody), np.zeros(idx.nbody, bool)
    hand_object, object_floor = np.zeros(2, bool), False
    left = {names.BODY_INDEX[b] for b in names.HAND_BODIES["L"]}
    right = {names.BODY_INDEX[b] for b in names.HAND_BODIES["R"]}
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, f6)
        if not (c.dist < 0.0 or f6[0] > 1e-6):
            continue
        b1, b2 = idx.geom_body[c.geom1], idx.geom_body[c.geom2]
        for b in (b1, b2):
            if b >= 0:
                flags[b] = True
                force[b] += f6[0]
        if -2 in (b1, b2):
            other = b2 if b1 == -2 else b1
            if other >= 0:
                obj_flags[other] = True
                hand_object[0] |= other in left
                hand_object[1] |= other in right
            elif other == -1:
                object_floor = True
    return dict(body_flags=flags, body_force=force, object_flags=obj_flags, object_contact=bool(obj_flags.any()),
                hand_object=hand_object, object_floor=object_floor)
