"""It must walk: gaits at 0.05 m/s that take their 4 steps cleanly, and one that must fall.

Criteria (issue "Gait generator", "It must walk"): not fallen; |V - V_d| <= 20 % of V_d;
each swing foot carries no load over the central 60 % of its swing (a real step, not a
shuffle); each foothold within 1 cm of the plan; pelvis lateral drift from its planned path
<= 2 cm and yaw <= 0.05 rad (bounds chosen as a quarter of the 0.0726 m half hip width and
about 3 degrees: a robot outside them is visibly not walking straight).
Measured with this code (0.05 m/s): 8 cm / 0.04 m: V = 0.0497, foothold 4.9 mm;
10 cm / 0.06 m: V = 0.0495, 3.6 mm; 12 cm / 0.06 m: V = 0.0501, 2.3 mm.
"""

import pytest

from comanwalk import gait, sim

V_D = 0.05
WALKING = [(0.08, 0.04), (0.10, 0.06), (0.12, 0.06)]


def _run(step, sway):
    return sim.simulate(gait.plan(step, sway, V_D).trajectory, sim.SimConfig())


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
    The end-of-trial balance check must call it a fall."""
    r = _run(0.008923, 0.095827)
    assert r.fell
    assert "not balanced at the end" in r.fall_reason


@pytest.mark.slow
def test_pushes_on_the_pelvis():
    """A 40 N, 0.1 s lateral push at t = 5 s (mid-walk) is absorbed by the 10 cm / 6 cm gait;
    150 N for 0.1 s topples it (measured: no fall / trunk tilted past 0.6 rad)."""
    from dataclasses import replace

    traj = gait.plan(0.10, 0.06, V_D).trajectory
    small = sim.simulate(traj, replace(sim.SimConfig(), pushes=((5.0, 0.0, 40.0, 0.0, 0.1),)))
    big = sim.simulate(traj, replace(sim.SimConfig(), pushes=((5.0, 0.0, 150.0, 0.0, 0.1),)))
    assert not small.fell
    assert big.fell and big.fall_time_s > 5.0 + sim.SimConfig().settle_s
    with pytest.raises(ValueError, match="pushes"):
        sim.SimConfig(pushes=((1.0, 0.0, 1.0, 0.0, 0.0),))
