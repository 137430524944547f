"""The start from rest (sim.start = "rest"): every joint starts at its servo's static
equilibrium under its load, for every servo and drive, the Waist placed so that the feet keep
their planned places, and a robot that starts there does not ring through the settle, where
one started on undeflected springs does."""

import itertools

import numpy as np
import pytest

from comanwalk.config import Config, with_overrides
from comanwalk.physics.actuators import DRIVES, SERVOS, ActuatorConfig, SeriesElasticActuators
from comanwalk.robot import model
from comanwalk.robot.kinematics import base_pose_for_feet, forward_kinematics
from comanwalk.runs.trial import standing_for
from comanwalk.sim.world import get_world

DT = 1.0 / 3000.0


@pytest.mark.parametrize("servo, drive, ki", list(itertools.product(SERVOS, DRIVES, (0.0, 800.0))))
def test_the_rest_state_is_an_equilibrium_of_every_servo_and_drive(servo, drive, ki):
    """Held at the link angles it returns, with the reference held, the actuators' springs
    give the load on the first step and on the 300th, and the motors do not move: the state is
    the servo's equilibrium, not merely a deflected spring."""
    rng = np.random.default_rng(3)
    cfg = ActuatorConfig(servo=servo, drive=drive, ki_nm_per_rad_s=ki)
    act = SeriesElasticActuators(cfg, DT)
    q_ref = rng.uniform(-0.5, 0.5, act.n)
    load = rng.uniform(-20.0, 20.0, act.n)  # [N·m], within every drive's limit
    ff = load * 0.9  # a planned feed-forward that is not quite the load (compensated servo)
    q = act.reset_at_rest(q_ref, load, ff)
    qm0, cur0 = act.qm.copy(), act.current.copy()
    y = np.concatenate([q, np.zeros(act.n)])
    u = act.servo_input(q_ref, np.zeros(act.n), ff)
    qm_ref = act.motor_reference(q_ref, ff)
    for k in range(300):
        tau_s = act.step_link(y, u, qm_ref)
        if k == 0:
            np.testing.assert_allclose(tau_s, load, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(tau_s, load, rtol=1e-8, atol=1e-8)
    assert np.abs(act.qm - qm0).max() < 1e-10
    assert np.abs(act.dqm).max() < 1e-8
    if drive == "voltage":
        np.testing.assert_allclose(act.current, cur0, rtol=1e-9, atol=1e-9)


def test_the_paper_servo_rests_with_the_links_sagged_by_the_load_over_both_stiffnesses():
    """Paper servo without integral: q = q_ref − τ (1/K_p + 1/K), the motor τ/K_p short of its
    reference; with the integral the motor is on its reference and only the spring sags."""
    act = SeriesElasticActuators(ActuatorConfig(ki_nm_per_rad_s=0.0), DT)
    load = np.full(act.n, 10.0)
    q = act.reset_at_rest(np.zeros(act.n), load)
    kp = act.cfg.kp_nm_per_rad
    np.testing.assert_allclose(q, -load * (1 / kp + 1 / act.k), rtol=1e-12)
    np.testing.assert_allclose(act.qm, -load / kp, rtol=1e-12)
    act = SeriesElasticActuators(ActuatorConfig(ki_nm_per_rad_s=500.0), DT)
    q = act.reset_at_rest(np.zeros(act.n), load)
    np.testing.assert_allclose(act.qm, 0.0, atol=1e-15)
    np.testing.assert_allclose(q, -load / act.k, rtol=1e-12)


def test_the_waist_is_placed_so_that_the_feet_keep_their_poses():
    """A symmetric sag of both legs' pitch joints (hip, knee, ankle) changes the Waist pose and
    leaves both feet's world poses as they were (to 1e-12); no change leaves the Waist alone."""
    q0 = np.zeros(model.N_JOINTS)
    for side in ("L", "R"):
        for j, a in (("HipSag", -0.3), ("KneeSag", 0.8), ("AnkSag", -0.5)):
            q0[model.JOINT_NAMES.index(side + j)] = a
    q1 = q0.copy()
    for side in ("L", "R"):
        for j, d in (("HipSag", 0.004), ("KneeSag", -0.02), ("AnkSag", 0.011)):
            q1[model.JOINT_NAMES.index(side + j)] += d
    p0, r0 = np.array([0.1, -0.02, 0.5]), np.eye(3)
    p1, r1 = base_pose_for_feet(p0, r0, q0, q1)
    feet = [model.LINK_NAMES.index(model.FOOT_LINKS[s]) for s in ("L", "R")]
    a, b = forward_kinematics(p0, r0, q0), forward_kinematics(p1, r1, q1)
    for f in feet:
        np.testing.assert_allclose(b.pos[0, f], a.pos[0, f], atol=1e-12)
        np.testing.assert_allclose(b.rot[0, f], a.rot[0, f], atol=1e-12)
    assert np.abs(p1 - p0).max() > 1e-3  # the Waist did move
    same_p, same_r = base_pose_for_feet(p0, r0, q0, q0)
    np.testing.assert_allclose(same_p, p0, atol=1e-15)
    np.testing.assert_allclose(same_r, r0, atol=1e-15)


def _pitch_trace(start: str, servo: str = "paper"):
    cfg = with_overrides(Config(), {"sim": {"start": start, "actuators": {"servo": servo}}})
    res = get_world().run(standing_for(2.0, cfg), cfg.sim, traces=True)
    t, pitch = res.traces["t"], np.degrees(res.traces["base_rpy"][:, 1])
    com = res.traces["com"]
    return res, t, pitch, com


@pytest.mark.parametrize("servo", ["paper", "link"])
def test_a_robot_started_at_rest_stands_still_where_one_on_undeflected_springs_rings(servo):
    """Standing 2 s: from rest the pelvis pitch stays within 0.05° of where it starts and
    the CoM moves less than 0.5 mm; from undeflected springs (the start before) the pitch
    swings over more than 0.3° (paper servo: 1.5°) and is still moving after the 0.3 s
    settle, swinging about the pitch the rest start holds (its mean over 0.5–2 s within 0.1°
    of it): the same equilibrium."""
    rest, t, pitch, com = _pitch_trace("rest", servo)
    ref, t2, pitch2, com2 = _pitch_trace("reference", servo)
    assert not rest.fell and not ref.fell
    assert np.ptp(pitch) < 0.05
    assert np.abs(com[:, :2] - com[0, :2]).max() < 5e-4
    assert np.ptp(pitch2) > 0.3
    late = t2 >= 0.5
    assert abs(pitch2[late].mean() - pitch[-1]) < 0.1
    i = np.searchsorted(t2, 0.3)
    speed_ref = np.hypot(*(com2[i + 10, :2] - com2[i - 10, :2])) / (t2[i + 10] - t2[i - 10])
    speed_rest = np.hypot(*(com[i + 10, :2] - com[i - 10, :2])) / (t[i + 10] - t[i - 10])
    assert speed_rest < 1e-3 < speed_ref
