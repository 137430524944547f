"""The voltage drive of COMAN's BLDC motors (comanwalk.physics.actuators, "Drive"): the
winding current against the RL circuit's analytic response, a held motor's stall torque
against the torque drive's, a free motor's no-load speed against the back-EMF, and the
saturations."""

import math

import numpy as np
import pytest

from comanwalk.physics.actuators import ActuatorConfig, SeriesElasticActuators
from comanwalk.robot import model

DT = 0.00025
R, L = model.MOTOR_RESISTANCE_OHM, model.MOTOR_INDUCTANCE_H
RHO_KT = model.GEAR_RATIO * model.MOTOR_TORQUE_CONSTANT_NM_PER_A  # 4.1 N·m/A
KB_RHO = model.GEAR_RATIO * model.MOTOR_BACK_EMF_V_PER_RAD_S  # 4.1 V·s/rad


def _drive(**kw) -> SeriesElasticActuators:
    act = SeriesElasticActuators(ActuatorConfig(drive="voltage", **kw), DT)
    act.reset(np.zeros(act.n))
    return act


@pytest.mark.parametrize("speed_rad_s", [0.0, 1.5, -3.0])
def test_the_winding_current_is_the_rl_circuits_step_response(speed_rad_s):
    """A held demand of 30 N·m (u = 30 R / (ρ K_t) = 4.86 V) at a held motor speed:
    i(t) = i∞ (1 − e^(−t R / L)), i∞ = (u − K_b ρ q̇_m) / R, at every step to 1e-12."""
    act = _drive()
    demand = np.full(act.n, 30.0)
    dqm = np.full(act.n, speed_rad_s)
    u = 30.0 * R / RHO_KT
    i_inf = (u - KB_RHO * speed_rad_s) / R
    for k in range(1, 25):  # 6 ms, twelve electrical time constants
        tau = act.drive_voltage(demand, dqm)
        want = i_inf * (1.0 - math.exp(-k * DT * R / L))
        assert act.current == pytest.approx(np.full(act.n, want), rel=1e-12, abs=1e-12)
        assert tau == pytest.approx(RHO_KT * act.current, rel=1e-15)
    assert act.current[0] == pytest.approx(i_inf, rel=1e-5)  # settled: τ = demand at rest
    if speed_rad_s == 0.0:
        assert tau[0] == pytest.approx(30.0, rel=1e-5)


def test_the_voltage_and_the_current_saturate():
    """A demand of 1000 N·m asks for 162 V: the supply gives 40 V, whose stall current
    (60.2 A) is above the 50 A limit, so the current stops at 50 A and the torque at
    ρ K_t · 50 A = 205 N·m; a 40 V drive against 12 rad/s of back-EMF (49.2 V) pushes
    current backwards."""
    act = _drive()
    for _ in range(40):
        tau = act.drive_voltage(np.full(act.n, 1000.0), np.zeros(act.n))
    assert act.current == pytest.approx(np.full(act.n, 50.0))
    assert tau == pytest.approx(np.full(act.n, 205.0))
    assert act.limit == pytest.approx(205.0)
    act = _drive()
    for _ in range(40):
        act.drive_voltage(np.full(act.n, 1000.0), np.full(act.n, 12.0))
    assert act.current[0] == pytest.approx((40.0 - KB_RHO * 12.0) / R, rel=1e-6)  # −13.9 A


def _hold(cfg: ActuatorConfig, q_ref: float, seconds: float = 2.0) -> SeriesElasticActuators:
    """One motor against its spring with the link held at 0 (a blocked joint), tracking q_ref
    on every joint: 2 s of the motor's own dynamics (eq. 1, motor side)."""
    act = SeriesElasticActuators(cfg, DT)
    act.reset(np.zeros(act.n))
    y = np.zeros(2 * act.n)
    u = act.servo_input(np.full(act.n, q_ref), np.zeros(act.n), np.zeros(act.n))
    for _ in range(int(seconds / DT)):
        act.step_link(y, u)
    return act


def test_a_held_motor_settles_where_the_torque_drive_does():
    """Against a blocked link the motor settles where K_p (q_ref − q_m) = K_s (q_m − q):
    q_m = K_p q_ref / (K_p + K_s), with either drive (the voltage gains are the torque
    gains × R / (ρ K_t), so the stall stiffness is the same), and there the current carries
    the spring torque, i = K_s q_m / (ρ K_t)."""
    q_ref = 0.01
    for drive in ("torque", "voltage"):
        cfg = ActuatorConfig(drive=drive, ki_nm_per_rad_s=0.0)
        act = _hold(cfg, q_ref, seconds=4.0)
        k = act.k
        want = cfg.kp_nm_per_rad * q_ref / (cfg.kp_nm_per_rad + k)
        assert act.qm == pytest.approx(want, rel=1e-9)
        assert np.abs(act.dqm).max() < 1e-12
        if drive == "voltage":
            assert act.current == pytest.approx(k * act.qm / RHO_KT, rel=1e-9)


def test_the_back_emf_alone_damps_a_held_motor():
    """Without a D term the torque-driven motor rings on its spring (damped only by B_m =
    0.2 N·m·s/rad: ζ ≈ 0.007), while the voltage drive's back-EMF (ρ² K_t K_b / R =
    25.3 N·m·s/rad) damps it: settled to 1e-6 within 0.5 s."""
    rates = {}
    for drive in ("torque", "voltage"):
        cfg = ActuatorConfig(drive=drive, ki_nm_per_rad_s=0.0, kd_nms_per_rad=0.0)
        rates[drive] = np.abs(_hold(cfg, 0.01, seconds=0.5).dqm[1])
    assert RHO_KT * KB_RHO / R == pytest.approx(25.3, abs=0.05)
    assert rates["voltage"] < 1e-6
    assert rates["torque"] > 1e-3


def test_a_free_motor_runs_at_its_no_load_speed():
    """With (almost) no spring and the voltage saturated at 40 V, the motor speed settles
    where the back-EMF and the friction take the supply: ω = u ρ K_t / (ρ² K_t K_b + R B_m)
    = 9.68 rad/s at the joint. The torque drive has no such ceiling."""
    cfg = ActuatorConfig(
        drive="voltage",
        spring_stiffness_nm_per_rad=1e-9,
        drive_stiffness_nm_per_rad=1e-9,
        spring_damping_nms_per_rad=0.0,
        drive_damping_nms_per_rad=0.0,
        ki_nm_per_rad_s=0.0,
        kd_nms_per_rad=0.0,
    )
    act = _hold(cfg, 1e4, seconds=0.5)  # the PID demands far more than 40 V
    bm = cfg.motor_damping_nms_per_rad
    omega = 40.0 * RHO_KT / (RHO_KT * KB_RHO + R * bm)
    assert omega == pytest.approx(9.68, abs=0.01)
    assert act.dqm == pytest.approx(np.full(act.n, omega), rel=1e-6)
    torque = SeriesElasticActuators(ActuatorConfig(**{**cfg.__dict__, "drive": "torque"}), DT)
    torque.reset(np.zeros(torque.n))
    y = np.zeros(2 * torque.n)
    u = torque.servo_input(np.full(torque.n, 1e4), np.zeros(torque.n), np.zeros(torque.n))
    for _ in range(2000):
        torque.step_link(y, u)
    assert torque.dqm.min() > 5 * omega  # 50 N·m against 0.2 N·m·s/rad of friction


def test_an_unknown_drive_is_refused():
    from comanwalk.errors import ConfigError

    with pytest.raises(ConfigError, match="sim.actuators.drive must be one of torque, voltage"):
        ActuatorConfig(drive="current")
    with pytest.raises(ConfigError, match="current_limit_a"):
        ActuatorConfig(current_limit_a=0.0)
