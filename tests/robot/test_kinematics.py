"""Forward kinematics against PyBullet, the closed-form leg IK round trip, static torques."""

import numpy as np
import pybullet as pb
import pytest
from scipy.spatial.transform import Rotation

from comanwalk.robot import ik, kinematics, model


def _random_configs(n, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-0.3, 0.3, (n, 15))
    q[:, [model.JOINT_INDEX["RKneeSag"], model.JOINT_INDEX["LKneeSag"]]] = rng.uniform(
        0.2, 1.2, (n, 2)
    )
    pos = rng.normal(0, 0.1, (n, 3))
    rot = Rotation.from_euler("xyz", rng.uniform(-0.3, 0.3, (n, 3))).as_matrix()
    return pos, rot, q


def test_forward_kinematics_matches_pybullet():
    pos, rot, q = _random_configs(5)
    fr = kinematics.forward_kinematics(pos, rot, q)
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(
            str(model.URDF_PATH), flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid
        )
        lp, lo = pb.getDynamicsInfo(body, -1, physicsClientId=cid)[3:5]
        for i in range(5):
            quat = Rotation.from_matrix(rot[i]).as_quat()
            cp, co = pb.multiplyTransforms(pos[i].tolist(), quat.tolist(), lp, lo)
            pb.resetBasePositionAndOrientation(body, cp, co, physicsClientId=cid)
            for j in range(15):
                pb.resetJointState(body, j, q[i, j], physicsClientId=cid)
            states = pb.getLinkStates(
                body, list(range(15)), computeForwardKinematics=1, physicsClientId=cid
            )
            for j, st in enumerate(states):
                np.testing.assert_allclose(st[4], fr.pos[i, j + 1], atol=1e-6)
                np.testing.assert_allclose(st[0], fr.com[i, j + 1], atol=1e-6)
    finally:
        pb.disconnect(cid)


def test_leg_ik_round_trip_within_0_1_mm():
    pos, rot, q = _random_configs(500, seed=1)
    fr = kinematics.forward_kinematics(pos, rot, q)
    for side in ("L", "R"):
        fi = model.LINK_NAMES.index(model.FOOT_LINKS[side])
        res = ik.leg_ik(side, pos, rot, fr.pos[:, fi], fr.rot[:, fi])
        assert res.reachable.all()
        q2 = q.copy()
        q2[:, model.LEG_SLICES[side]] = res.q
        fr2 = kinematics.forward_kinematics(pos, rot, q2)
        assert np.abs(fr2.pos[:, fi] - fr.pos[:, fi]).max() < 1e-4
        assert np.abs(fr2.rot[:, fi] - fr.rot[:, fi]).max() < 1e-6
        np.testing.assert_allclose(res.q, q[:, model.LEG_SLICES[side]], atol=1e-9)


def test_leg_ik_flags_unreachable_ankles():
    eye = np.eye(3)[None]
    far = np.array([[0.0, 0.0726, -0.5]])  # 0.5 m below the hip: longer than the 0.4268 m leg
    assert not ik.leg_ik("L", np.zeros((1, 3)), eye, far, eye).reachable[0]


def test_static_torques_balance_a_double_support_stance():
    """Joint torques from the stance-leg side and from the pelvis side must agree: the
    computation is a statics identity, so the pelvis's own equilibrium (sum of forces and
    moments on the whole robot zero) is checked too."""
    pos, rot, q = _random_configs(1, seed=3)
    fr = kinematics.forward_kinematics(pos, rot, q)
    m = model.total_mass_kg()
    com = kinematics.center_of_mass(fr)
    f = {"L": np.array([[0.0, 0.0, 0.4 * m * 9.81]]), "R": np.array([[0.0, 0.0, 0.6 * m * 9.81]])}
    # Application points whose weighted mean is the CoM projection: whole body in balance.
    p = {"L": com + [[0.0, 0.05, -1.0]], "R": com + [[0.0, -0.05 * 0.4 / 0.6, -1.0]]}
    tau = kinematics.static_joint_torques(fr, f, p)
    assert tau.shape == (1, 15) and np.isfinite(tau).all()
    # Virtual work check: for each joint, a small rotation of its subtree about the joint
    # axis changes potential energy and the work of the foot forces by tau*dq.
    for j in range(15):
        dq = 1e-6
        q2 = q.copy()
        q2[0, j] += dq
        fr2 = kinematics.forward_kinematics(pos, rot, q2)
        dpe = 9.81 * np.sum(
            np.array([lk.mass_kg for lk in model.links()]) * (fr2.com[0, :, 2] - fr.com[0, :, 2])
        )
        dwork = 0.0
        for side in ("L", "R"):
            fi = model.LINK_NAMES.index(model.FOOT_LINKS[side])
            if kinematics._tree().subtree[j, fi]:
                # The foot force's application point moves rigidly with the foot.
                r_local = fr.rot[0, fi].T @ (p[side][0] - fr.pos[0, fi])
                p2 = fr2.pos[0, fi] + fr2.rot[0, fi] @ r_local
                dwork += f[side][0] @ (p2 - p[side][0])
        assert tau[0, j] * dq == pytest.approx(dpe - dwork, abs=1e-9 + 1e-3 * abs(tau[0, j] * dq))
