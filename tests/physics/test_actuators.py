"""Eq. (1): one series-elastic joint's free two-inertia response, in numpy and in PyBullet."""

import numpy as np
import pybullet as pb
import pytest

from comanwalk.physics.actuators import (
    TORQUE_DRIVE,
    ActuatorConfig,
    SeriesElasticActuators,
    two_inertia_mode,
)

LINK_INERTIA = 0.05  # [kg m^2] about the joint axis
CFG = ActuatorConfig(  # eq. (1) alone: the torque drive with no servo (no back-EMF)
    drive="torque",
    kp_nm_per_rad=0.0,
    kd_nms_per_rad=0.0,
    ki_nm_per_rad_s=0.0,
    motor_damping_nms_per_rad=0.0,
    servo="paper",
    spring_damping_nms_per_rad=1.0,
)
DT = 2.5e-4


def _frequency_and_damping(t, x):
    """Frequency [Hz] from zero crossings, damping ratio from the logarithmic decrement of peaks."""
    s = np.sign(x)
    cross = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    tc = t[cross] - x[cross] * (t[cross + 1] - t[cross]) / (x[cross + 1] - x[cross])
    period = np.mean(np.diff(tc))
    peaks = [np.max(x[a:b]) for a, b in zip(cross[:-1], cross[1:], strict=True)]
    delta = np.mean(np.diff(np.log(peaks))) * -1
    zeta = delta / np.sqrt(4 * np.pi**2 + delta**2)
    return 1.0 / period, zeta


def _one_sea():
    act = SeriesElasticActuators(CFG, DT, series_elastic=np.array([True]))
    act.reset(np.zeros(1))
    act.s[0] = 0.05  # motor displaced, link at rest
    return act


def test_free_response_in_numpy_matches_the_two_inertia_model():
    f_exp, zeta_exp = two_inertia_mode(400.0, 1.0, CFG.motor_inertia_kgm2, LINK_INERTIA)
    act = _one_sea()
    q = dq = 0.0
    rel = []
    for _ in range(8000):
        tau = act.step(np.array([q]), np.array([dq]), np.zeros(1), np.zeros(1), np.zeros(1))[0]
        dq += DT * tau / LINK_INERTIA
        q += DT * dq
        rel.append(act.qm[0] - q)
    f, zeta = _frequency_and_damping(np.arange(len(rel)) * DT, np.array(rel))
    assert f == pytest.approx(f_exp, rel=0.02)
    assert zeta == pytest.approx(zeta_exp, rel=0.10)


def test_free_response_in_pybullet_matches_the_two_inertia_model():
    i = LINK_INERTIA
    urdf = f"""<robot name="one_joint">
  <link name="base"><inertial><mass value="1"/>
    <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <link name="arm"><inertial><origin xyz="0 0 0"/><mass value="1"/>
    <inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/></inertial></link>
  <joint name="j" type="continuous"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <dynamics damping="0" friction="0"/></joint>
</robot>"""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "one.urdf"
        path.write_text(urdf)
        cid = pb.connect(pb.DIRECT)
        try:
            pb.setGravity(0, 0, 0, physicsClientId=cid)
            pb.setTimeStep(DT, physicsClientId=cid)
            body = pb.loadURDF(
                str(path),
                useFixedBase=True,
                flags=pb.URDF_USE_INERTIA_FROM_FILE,
                physicsClientId=cid,
            )
            pb.changeDynamics(
                body, 0, linearDamping=0, angularDamping=0, jointDamping=0, physicsClientId=cid
            )
            pb.setJointMotorControl2(body, 0, pb.VELOCITY_CONTROL, force=0, physicsClientId=cid)
            act = _one_sea()
            rel = []
            for _ in range(8000):
                q, dq = pb.getJointState(body, 0, physicsClientId=cid)[:2]
                tau = act.step(np.array([q]), np.array([dq]), np.zeros(1), np.zeros(1), np.zeros(1))
                pb.setJointMotorControl2(
                    body, 0, pb.TORQUE_CONTROL, force=float(tau[0]), physicsClientId=cid
                )
                pb.stepSimulation(physicsClientId=cid)
                rel.append(act.qm[0] - q)
        finally:
            pb.disconnect(cid)
    f_exp, zeta_exp = two_inertia_mode(400.0, 1.0, CFG.motor_inertia_kgm2, LINK_INERTIA)
    f, zeta = _frequency_and_damping(np.arange(len(rel)) * DT, np.array(rel))
    assert f == pytest.approx(f_exp, rel=0.02)
    assert zeta == pytest.approx(zeta_exp, rel=0.10)


def test_pid_tracks_a_step_and_saturates():
    cfg = ActuatorConfig(servo="paper", **TORQUE_DRIVE)  # the torque drive's 50 N·m limit
    act = SeriesElasticActuators(cfg, DT, series_elastic=np.array([True]))
    act.reset(np.zeros(1))
    q = dq = 0.0
    for _ in range(int(3.0 / DT)):
        tau = act.step(np.array([q]), np.array([dq]), np.array([0.2]), np.zeros(1), np.zeros(1))[0]
        dq += DT * tau / 0.05
        q += DT * dq
        assert abs(act.tau_m[0]) <= cfg.torque_limit_nm
    assert q == pytest.approx(0.2, abs=2e-3)
    # A 1 rad error demands Kp*1 = 1000 N m: the motor torque saturates at the limit.
    act.reset(np.zeros(1))
    act.step(np.zeros(1), np.zeros(1), np.array([1.0]), np.zeros(1), np.zeros(1))
    assert act.tau_m[0] == pytest.approx(cfg.torque_limit_nm)


def test_feedforward_predeflects_the_motor():
    cfg = ActuatorConfig(servo="compensated")
    act = SeriesElasticActuators(cfg, DT, series_elastic=np.array([True]))
    act.reset(np.array([0.3]), np.array([8.0]))
    assert act.qm[0] - 0.3 == pytest.approx(8.0 / cfg.spring_stiffness_nm_per_rad)
    # At rest on its reference the spring already carries the feed-forward torque.
    tau = act.step(np.array([0.3]), np.zeros(1), np.array([0.3]), np.zeros(1), np.array([8.0]))
    assert tau[0] == pytest.approx(8.0)


def test_bad_actuator_config_names_the_field():
    with pytest.raises(ValueError, match="motor_inertia_kgm2"):
        ActuatorConfig(motor_inertia_kgm2=0.0)


def test_link_damping_gain_damps_the_link_mode():
    """K_l (link-side velocity gain) adds damping to the link's oscillation on its spring:
    with the motor servoed (K_p = 1000, K_d = 150), a leg-like link inertia of 0.3 kg m^2
    displaced by 0.05 rad keeps 11 % of its amplitude in the second second without K_l and
    6 % with K_l = 20 N m s/rad (measured)."""

    def decay(kl):
        cfg = ActuatorConfig(servo="paper", ki_nm_per_rad_s=0.0, link_damping_nms_per_rad=kl)
        act = SeriesElasticActuators(cfg, DT, series_elastic=np.array([True]))
        act.reset(np.zeros(1))
        q, dq = 0.05, 0.0
        qs = []
        for _ in range(8000):
            tau = act.step(np.array([q]), np.array([dq]), np.zeros(1), np.zeros(1), np.zeros(1))[0]
            dq += DT * tau / 0.3
            q += DT * dq
            qs.append(abs(q))
        qs = np.array(qs)
        return qs[4000:].max() / qs[:4000].max()

    assert decay(20.0) < 0.6 * decay(0.0)
