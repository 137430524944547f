"""It must walk: gaits at 0.05 m/s that take their 4 steps cleanly, and one that must fall.

Criteria (issue "Gait generator", "It must walk"): not fallen; |V - V_d| <= 20 % of V_d;
each swing foot carries no load over the central 60 % of its swing (a real step, not a
shuffle); each foothold within 1 cm of the plan; pelvis lateral drift from its planned path
<= 2 cm and yaw <= 0.05 rad (bounds chosen as a quarter of the 0.0726 m half hip width and
about 3 degrees: a robot outside them is visibly not walking straight).
These gaits walk with the **compensated** servo (an extension, README "The servo"), which
holds the links on their references; with the paper's servo the springs sag and the same
gaits fall or drag a foot (docs/reproduction.md), so the walking mechanics below are checked
with the compensated servo (COMPENSATED), and the paper servo's own walking gaits at the end.
Measured with this code (0.05 m/s, compensated servo, K_i = 1000): 4 cm / 0.05 m:
V = 0.0514, foothold 6.9 mm; 10 cm / 0.06 m: V = 0.0497, 2.7 mm; 12 cm / 0.06 m: V = 0.0504,
8.2 mm. (8 cm / 0.04 m, which walked before the D-term fix and K_i, now lands 17 mm off:
a creep.)
"""

from dataclasses import replace

import pytest

from comanwalk.gait import planner as gait
from comanwalk.outcome.criteria import outcome_of
from comanwalk.physics.actuators import TORQUE_DRIVE, ActuatorConfig
from comanwalk.sim import world as sim
from comanwalk.sim.config import SimConfig

V_D = 0.05
WALKING = [(0.04, 0.05), (0.10, 0.06), (0.12, 0.06)]
COMPENSATED = SimConfig(actuators=ActuatorConfig(servo="compensated", **TORQUE_DRIVE))


def _run(step, sway, cfg=COMPENSATED):
    return sim.simulate(gait.plan(step, sway, V_D).trajectory, cfg)


@pytest.mark.slow
@pytest.mark.parametrize("step,sway", WALKING)
def test_gait_walks_its_four_steps(step, sway):
    r = _run(step, sway)
    assert r.status == "ok" and not r.fell, r.fall_reason
    assert abs(r.speed_mps - V_D) <= 0.2 * V_D
    assert r.max_swing_load_n < 1.0  # newtons on the swing foot mid-swing
    assert r.foothold_error_m <= 0.01
    assert r.max_lateral_drift_m <= 0.02
    assert r.max_yaw_rad <= 0.05
    # The CoM really travelled the planned (N - 1/2) L.
    assert r.distance_m == pytest.approx(3.5 * step, rel=0.2)


@pytest.mark.slow
def test_zero_sway_falls():
    """Sway 0: the ZMP reference never reaches the stance foot (its inner edge is 2.26 cm
    from the mid-line), so the robot must topple sideways when it lifts a foot."""
    r = _run(0.10, 0.0)
    assert r.fell
    assert r.fall_time_s < 6.0


@pytest.mark.slow
def test_a_trial_that_ends_leaning_out_of_its_support_is_a_fall():
    """Found in a reproduction run: 0.89 cm steps with 9.6 cm sway end with the trunk at
    0.45 rad and the CoM 22 cm behind the feet, no threshold crossed yet when the plan ends.
    The end-of-trial balance check must call it a fall (checked at the plan's end, as that
    run did: without the wait for rest)."""
    r = _run(0.008923, 0.095827, replace(COMPENSATED, rest_wait_max_s=0.0))
    assert r.fell
    assert "not balanced at the end" in r.fall_reason


@pytest.mark.slow
def test_pushes_on_the_pelvis():
    """A 40 N, 0.1 s lateral push at t = 5 s (mid-walk) is absorbed by the 10 cm / 6 cm gait;
    150 N for 0.1 s topples it (measured: no fall / trunk tilted past 0.6 rad)."""
    traj = gait.plan(0.10, 0.06, V_D).trajectory
    small = sim.simulate(traj, replace(COMPENSATED, pushes=((5.0, 0.0, 40.0, 0.0, 0.1),)))
    big = sim.simulate(traj, replace(COMPENSATED, pushes=((5.0, 0.0, 150.0, 0.0, 0.1),)))
    assert not small.fell
    assert big.fell and big.fall_time_s > 5.0 + SimConfig().settle_s
    with pytest.raises(ValueError, match="pushes"):
        SimConfig(pushes=((1.0, 0.0, 1.0, 0.0, 0.0),))


#: The paper's servo on the torque drive (an extension now; the setup of the committed runs).
PAPER_TORQUE = SimConfig(
    actuators=ActuatorConfig(servo="paper", **TORQUE_DRIVE),
    speed_measure="hold",
    rest_wait_max_s=0.0,
)


@pytest.mark.slow
@pytest.mark.parametrize("sway", [0.03, 0.05])
def test_the_paper_servo_on_the_torque_drive_walks_one_centimetre_steps(sway):
    """With the paper's servo on the torque drive 1 cm steps at 0.05 m/s walk: every
    foothold within 1 cm, swing feet off the ground for all but a few percent of mid-swing
    (measured: foothold 7.1 / 7.7 mm, contact 3.8 / 3.5 %, V = 0.041 / 0.039 m/s for sway
    3 / 5 cm), while the compensated servo's 10 cm / 6 cm walk falls."""
    r = _run(0.01, sway, PAPER_TORQUE)
    assert r.status == "ok" and not r.fell, r.fall_reason
    assert outcome_of({**r.to_dict(), "step_size_m": 0.01}) == "walk"
    assert r.foothold_error_m <= 0.01 and r.swing_contact_fraction < 0.1
    assert 0.6 * V_D < r.speed_mps < 1.2 * V_D
    assert _run(0.10, 0.06, PAPER_TORQUE).fell


@pytest.mark.slow
@pytest.mark.parametrize(("sway", "min_contact"), [(0.03, 0.9), (0.05, 0.3)])
def test_on_the_voltage_drive_one_centimetre_steps_stand_but_drag_their_feet(sway, min_contact):
    """The default, faithful servo (voltage drive, D on the measured motor rate): the
    back-EMF's 25 N·m·s/rad and a D term that brakes every commanded motion slow the swing
    (its 0.13 s against a motor lag of ~0.1 s), so 1 cm steps stay up but the swing foot
    keeps touching the ground: a shuffle (measured: swing contact 100 % / 45 % of mid-swing
    for sway 3 / 5 cm, V = 0.035 / 0.036 m/s); 10 cm / 6 cm still falls."""
    r = _run(0.01, sway, SimConfig())
    assert r.status == "ok" and not r.fell, r.fall_reason
    assert outcome_of({**r.to_dict(), "step_size_m": 0.01}) == "shuffle"
    assert r.swing_contact_fraction > min_contact
    assert 0.5 * V_D < r.speed_mps < 1.0 * V_D
    assert _run(0.10, 0.06, SimConfig()).fell
