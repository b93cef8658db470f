import xml.etree.ElementTree as ET

import numpy as np

from hoijax.body import names


def test_counts():
    assert names.NUM_BODIES == 52 and names.NUM_DOF == 153
    assert len(names.BODY_DOF) == 63 and len(names.FINGER_DOF) == 90
    assert sorted(names.BODY_DOF + names.FINGER_DOF) == list(range(153))
    assert len(set(names.SMPLX_NAMES.values())) == 52


def test_order_and_parents_match_reference_xml(data_root):
    from hoijax.assets.reference import reference_xml_path

    root = ET.parse(reference_xml_path()).getroot()
    order, parent = [], {}

    def walk(b, p):
        order.append(b.get("name"))
        parent[b.get("name")] = p
        for c in b.findall("body"):
            walk(c, b.get("name"))

    walk(root.find("worldbody").find("body"), None)
    assert tuple(order) == names.BODY_NAMES
    for i, n in enumerate(names.BODY_NAMES):
        p = names.PARENTS[i]
        assert parent[n] == (None if p < 0 else names.BODY_NAMES[p])
    hinges = [j.get("name") for j in root.iter("joint") if j.get("type") == "hinge"]
    assert tuple(hinges) == names.DOF_NAMES


def test_gains_and_ranges_match_reference(reference):
    kp = np.array([names.pd_gains(b)[0] for b in names.JOINT_BODIES for _ in range(3)])
    kd = np.array([names.pd_gains(b)[1] for b in names.JOINT_BODIES for _ in range(3)])
    rng = np.array([names.joint_range_deg(b)[a] for b in names.JOINT_BODIES for a in range(3)])
    np.testing.assert_allclose(kp, reference.kp)
    np.testing.assert_allclose(kd, reference.kd)
    np.testing.assert_allclose(rng, reference.ranges_deg)


def test_paper_rom_table_cases():
    # paper supp. RoM table (right hand): Thumb1 +-55.625 on all axes; Index3 x in [-5.625, 90]
    assert names.joint_range_deg("R_Thumb1") == ((-55.625, 55.625),) * 3
    assert names.joint_range_deg("R_Index3")[0] == (-5.625, 90.0)
    assert names.joint_range_deg("L_Index3")[0] == (-90.0, 5.625)  # mirrored on the left
    assert names.joint_range_deg("R_Middle1")[1] == (-5.625, 5.625)
    assert names.joint_range_deg("L_Knee") == ((-180.0, 180.0),) * 3
