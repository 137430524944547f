"""The servos of eq. (1): the paper's motor-position PID and the compensated extension (the
link-position servo has its own tests, test_link_servo.py)."""

import numpy as np
import pytest

from comanwalk import config as cfgmod
from comanwalk.physics.actuators import (
    SERVOS,
    TORQUE_DRIVE,
    ActuatorConfig,
    SeriesElasticActuators,
)
from comanwalk.runs.trial import run_standing
from comanwalk.tools.bench_servo import choose_ki

DT = 2.5e-4


def test_the_paper_servo_tracks_q_ref_on_the_motors_exactly():
    """q_m,ref = q_ref bit for bit and the feed-forward torque enters nowhere."""
    rng = np.random.default_rng(3)
    q_ref = rng.normal(size=(50, 15))
    dq_ref = rng.normal(size=(50, 15))
    tau_ff = rng.normal(scale=20.0, size=(50, 15))
    act = SeriesElasticActuators(ActuatorConfig(servo="paper"), DT)
    assert np.array_equal(act.motor_reference(q_ref, tau_ff), q_ref)
    u = act.servo_input(q_ref, dq_ref, tau_ff, 100.0 * tau_ff)
    assert np.array_equal(u, act.servo_input(q_ref, dq_ref, np.zeros_like(tau_ff)))
    cfg = act.cfg
    assert np.array_equal(
        u, (cfg.kd_nms_per_rad + act.link_damping) * dq_ref + cfg.kp_nm_per_rad * q_ref
    )
    act.reset(q_ref[0], tau_ff[0])
    assert np.array_equal(act.qm, q_ref[0])  # the motors start on the links, no pre-deflection


def test_the_default_servo_is_the_papers_and_an_unknown_one_is_refused():
    assert cfgmod.Config().sim.actuators.servo == "paper"
    assert SERVOS == ("paper", "compensated", "link")
    with pytest.raises(ValueError, match="servo must be one of paper, compensated, link"):
        ActuatorConfig(servo="magic")


def test_an_old_store_setting_maps_to_a_servo():
    for old, new in ((True, "compensated"), (False, "paper")):
        cfg = cfgmod.from_dict({"sim": {"actuators": {"gravity_feedforward": old}}})
        assert cfg.sim.actuators.servo == new


def _ramp(dtau_given: bool, r=20.0, t_end=2.0):
    """One series-elastic joint, link held at q = 0, a ramp τ_ff = r t [N·m]; returns the
    motor's lag behind its reference e = q_m,ref − q_m [rad] and the D term [N·m] at t_end."""
    cfg = ActuatorConfig(servo="compensated", **{**TORQUE_DRIVE, "ki_nm_per_rad_s": 0.0})
    act = SeriesElasticActuators(cfg, DT, series_elastic=np.array([True]))
    act.reset(np.zeros(1), np.zeros(1))
    zero = np.zeros(1)
    n = int(round(t_end / DT))
    for k in range(n):
        tau_ff = np.array([r * k * DT])
        act.step(zero, zero, zero, zero, tau_ff, np.array([r]) if dtau_given else None)
    tau_ff = r * n * DT  # the state after step n − 1 is the motor's at t = n dt
    e = tau_ff / cfg.spring_stiffness_nm_per_rad - act.qm[0]
    dq_mref = r / cfg.spring_stiffness_nm_per_rad if dtau_given else 0.0
    return e, cfg.kd_nms_per_rad * (dq_mref - act.dqm[0]), cfg


def test_the_compensated_d_term_tracks_the_rate_of_the_predeflection():
    """Steady ramp, analytic: q̇_m = r/K_s, and the motor equation
    (B_m + B_s) r/K_s − K_s e = K_p e − K_d (q̇_m,ref − r/K_s) gives
    e = (B_m + B_s) r / (K_s (K_p + K_s)) when q̇_m,ref includes τ̇_ff/K_s (D term 0), and
    e = (B_m + B_s + K_d) r / (K_s (K_p + K_s)) without it (the D term holds back K_d r/K_s).
    With K_s = 400, K_p = 1000, K_d = 150, B_m = 0.2, B_s = 0.5 and r = 20 N·m/s:
    2.5e-5 rad against 5.4e-3 rad."""
    r = 20.0
    e, d_term, cfg = _ramp(True, r)
    ks, kp = cfg.spring_stiffness_nm_per_rad, cfg.kp_nm_per_rad
    friction = cfg.motor_damping_nms_per_rad + cfg.spring_damping_nms_per_rad
    assert e == pytest.approx(friction * r / (ks * (kp + ks)), rel=0.02)
    assert abs(d_term) < 1e-3  # [N·m], against K_d r / K_s = 7.5 N·m without the fix
    e_old, d_old, _ = _ramp(False, r)
    assert e_old == pytest.approx((friction + cfg.kd_nms_per_rad) * r / (ks * (kp + ks)), rel=0.02)
    assert d_old == pytest.approx(-cfg.kd_nms_per_rad * r / ks, rel=0.02)


@pytest.mark.parametrize(
    ("servo", "drive", "max_tilt_rad"),
    [
        ("paper", "torque", 0.035),
        ("paper", "voltage", 0.035),
        ("compensated", "torque", 1e-4),
        ("compensated", "voltage", 1e-4),
    ],
)
def test_standing_five_seconds_with_each_servo(servo, drive, max_tilt_rad):
    """The initial posture held for 5 s (measured: paper servo, K_i = 1000, largest trunk
    tilt 0.025 rad with either drive — the springs sag under the robot's weight and the
    trunk pitches until they carry it; compensated servo 6e-6 rad with the torque drive and
    8e-6 rad with the voltage drive — the springs are pre-deflected). The bounds are those
    values with a margin of 40 % (paper) and the compensated servo's settling tolerance
    (1e-4 rad)."""
    cfg = cfgmod.with_settings(
        cfgmod.with_servo(cfgmod.Config(), servo), [f"sim.actuators.drive={drive}"]
    )
    rec = run_standing(5.0, cfg)
    assert rec["status"] == "ok" and not rec["fell"]
    assert rec["max_trunk_tilt_rad"] < max_tilt_rad
    assert rec["outcome"] == "stand"


def test_the_ki_rule_takes_the_largest_gain_that_stands_and_tracks_better():
    def row(ki, drift, osc, motor):
        return {
            "ki_nm_per_rad_s": ki,
            "standing": {"fell": False, "pitch_drift_mrad": drift, "pitch_oscillation_mrad": osc},
            "walk_motor_error_mrad": motor,
        }

    rows = [row(0.0, 2.0, 0.5, 6.0), row(300.0, 1.0, 0.5, 5.0), row(1000.0, 2.0, 0.8, 4.0)]
    assert choose_ki(rows) == 1000.0
    rows.append(row(3000.0, 9.0, 5.0, 3.0))  # oscillates standing: refused
    assert choose_ki(rows) == 1000.0
    assert choose_ki([row(0.0, 2.0, 0.5, 6.0), row(300.0, 1.0, 0.5, 5.7)]) == 0.0  # < 10 %
