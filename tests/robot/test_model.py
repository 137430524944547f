"""The URDF against the reference table: structure, masses, symmetry, an independent parser."""

import numpy as np
import pybullet as pb
import pytest

from comanwalk.robot import model, urdfgen


@pytest.fixture(scope="module")
def robot():
    cid = pb.connect(pb.DIRECT)
    body = pb.loadURDF(
        str(model.URDF_PATH), flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid
    )
    yield cid, body
    pb.disconnect(cid)


def test_committed_urdfs_match_the_generator():
    for staff in (False, True):
        assert model.urdf_path(staff).read_text() == urdfgen.build_urdf(staff)


def test_floating_base_and_15_revolute_joints_in_order(robot):
    cid, body = robot
    assert pb.getNumJoints(body, physicsClientId=cid) == 15
    names = []
    for j in range(15):
        info = pb.getJointInfo(body, j, physicsClientId=cid)
        assert info[2] == pb.JOINT_REVOLUTE
        names.append(info[1].decode())
        assert info[6] == 0.0 and info[7] == 0.0  # no URDF damping or friction
    assert tuple(names) == model.JOINT_NAMES
    assert pb.getBodyInfo(body, physicsClientId=cid)[0].decode() == "Waist"
    # A free base: it falls under gravity (a fixed base would not move).
    pb.setGravity(0, 0, -9.81, physicsClientId=cid)
    z0 = pb.getBasePositionAndOrientation(body, physicsClientId=cid)[0][2]
    for _ in range(100):
        pb.stepSimulation(physicsClientId=cid)
    z1 = pb.getBasePositionAndOrientation(body, physicsClientId=cid)[0][2]
    assert z0 - z1 == pytest.approx(0.5 * 9.81 * (100 / 240) ** 2, rel=0.05)


def test_masses_match_the_table(robot):
    cid, body = robot
    table = model.reference_table()
    by_name = {lk["name"]: lk["mass_kg"] for lk in table["links"]}
    masses = [pb.getDynamicsInfo(body, -1, physicsClientId=cid)[0]] + [
        pb.getDynamicsInfo(body, j, physicsClientId=cid)[0] for j in range(15)
    ]
    for name, m in zip(model.LINK_NAMES, masses, strict=True):
        if name == "DWYTorso":  # torso with the locked arms, no camera staff
            expected = table["upper_body_lumped"]["DWYTorso_plus_arms"]["mass_kg"]
        elif name == "Waist":  # with the 0.01 kg IMU
            expected = by_name[name] + 0.01
        else:
            expected = by_name[name]
        assert m == pytest.approx(expected, rel=0.01), name
    assert sum(masses) == pytest.approx(table["totals"]["mass_total_without_xtion_kg"], rel=0.01)
    assert model.total_mass_kg(True) == pytest.approx(table["totals"]["mass_total_kg"], rel=0.01)


def test_left_right_mirror_symmetry():
    lks = {lk.name: lk for lk in model.links()}
    flip = np.diag([1.0, -1.0, 1.0])
    for name, lk in lks.items():
        if not name.startswith("L"):
            continue
        rk = lks["R" + name[1:]]
        assert lk.mass_kg == pytest.approx(rk.mass_kg)
        np.testing.assert_allclose(lk.com_m, flip @ rk.com_m, atol=1e-8)
        np.testing.assert_allclose(lk.origin_m, flip @ rk.origin_m, atol=1e-8)
        np.testing.assert_allclose(lk.inertia_kgm2, flip @ rk.inertia_kgm2 @ flip, atol=1e-8)
        np.testing.assert_allclose(lk.axis, rk.axis)  # same axes on both sides (not mirrored)
    # Mirrored HipLat limits, because the axes are not mirrored.
    assert lks["LThighUpLeg"].limits_rad == pytest.approx(
        (-lks["RThighUpLeg"].limits_rad[1], -lks["RThighUpLeg"].limits_rad[0])
    )


def test_independent_parser_reads_the_same_model():
    yourdfpy = pytest.importorskip("yourdfpy")
    urdf = yourdfpy.URDF.load(str(model.URDF_PATH), load_meshes=False, build_scene_graph=True)
    assert tuple(urdf.actuated_joint_names) == model.JOINT_NAMES
    assert urdf.base_link == "Waist"
    total = sum(link.inertial.mass for link in urdf.robot.links)
    assert total == pytest.approx(model.total_mass_kg(), rel=1e-6)
    # Forward kinematics agree: the right ankle at a bent-knee configuration.
    q = np.zeros(15)
    q[model.JOINT_INDEX["RHipSag"]] = -0.3
    q[model.JOINT_INDEX["RKneeSag"]] = 0.6
    q[model.JOINT_INDEX["RAnkSag"]] = -0.3
    urdf.update_cfg(q)
    t = urdf.get_transform("RFoot", "Waist")
    from comanwalk.robot.kinematics import forward_kinematics

    fr = forward_kinematics(np.zeros((1, 3)), np.eye(3)[None], q[None])
    np.testing.assert_allclose(t[:3, 3], fr.pos[0, model.LINK_NAMES.index("RFoot")], atol=1e-9)


def test_sole_corners_and_hip_width():
    c = model.SOLE_CORNERS_M
    assert np.ptp(c[:, 0]) == pytest.approx(0.20) and np.ptp(c[:, 1]) == pytest.approx(0.10)
    assert np.all(c[:, 2] == -model.ANKLE_HEIGHT_M)
    assert model.HIP_CENTER_M["L"][1] - model.HIP_CENTER_M["R"][1] == pytest.approx(0.1452)
    assert set(model.SERIES_ELASTIC_JOINTS) == {
        "WaistSag",
        "WaistYaw",
        "RHipSag",
        "LHipSag",
        "RKneeSag",
        "LKneeSag",
        "RAnkSag",
        "LAnkSag",
    }
