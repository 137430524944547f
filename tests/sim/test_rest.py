"""The end hold waits for the robot to come to rest (sim.rest_wait_max_s, sim.rest_speed_mps):
the rest check's rule, a trial still moving at the plan's end that waits and ends at rest, one
already at rest that does not wait, and the stores of before (no wait) unchanged."""

import math

import pytest

from comanwalk.config import Config, with_settings
from comanwalk.runs.trial import plan_for, run_trial
from comanwalk.sim.config import SimConfig
from comanwalk.sim.schedule import RestCheck, make_schedule


def _check(rest_mps=0.01, window=400, k_rest0=1000, k_end=1800):
    class Sched:
        pass

    sched = Sched()
    sched.k_rest0, sched.rest_window, sched.k_plan_end = k_rest0, window, k_end
    return RestCheck(sched, SimConfig(timestep_s=0.00025, rest_speed_mps=rest_mps))  # 0.1 s


def test_the_rest_check_ends_after_two_slow_windows_from_the_plans_end_on():
    """Windows of 0.1 s: 2 mm per window is 20 mm/s (moving), 0.5 mm is 5 mm/s (at rest).
    Two slow windows before the plan's end do not end the trial; at the plan's end two slow
    windows in a row do, one fast window resets the count."""
    rc = _check()
    xs = [0.0, 0.0005, 0.001]  # samples at 1000, 1400, 1800 = the plan's end
    assert [rc.sample(1000 + 400 * i, (x, 0.0)) for i, x in enumerate(xs)] == [False, False, True]
    assert rc.speed_mps == pytest.approx(0.005) and rc.at_rest and rc.probe_k == 1800
    rc = _check()
    xs = [0.0, 0.002, 0.0025, 0.0045, 0.005, 0.0055]  # fast, slow, fast, slow, slow
    got = [rc.sample(1000 + 400 * i, (x, 0.0)) for i, x in enumerate(xs)]
    assert got == [False, False, False, False, False, True]
    assert rc.below == 2 and rc.probe_k == 3000
    assert _check().due(1400) and not _check().due(1401) and not _check().due(600)


@pytest.mark.slow
def test_a_trial_still_moving_at_the_plans_end_waits_until_it_is_at_rest():
    """10 cm steps at 0.15 m/s on the default servo end the 1 s end hold with the CoM still
    drifting (measured 24 mm/s over the last 0.1 s); the wait holds the last reference until
    two windows in a row are below 10 mm/s (measured: 1.0 s more, 5.2 mm/s at the end). A
    gait already at rest at the plan's end ends there (4 cm steps, compensated servo with the
    dynamic feed-forward: 6.3 mm/s at the plan's end)."""
    moving = run_trial(0.10, 0.06, 0.15, with_settings(Config(), ["sim.rest_wait_max_s=0"]))
    waited = run_trial(0.10, 0.06, 0.15, Config())
    assert not moving["fell"] and not waited["fell"]
    assert moving["end_speed_mps"] > Config().sim.rest_speed_mps
    assert waited["end_speed_mps"] < Config().sim.rest_speed_mps
    extra = waited["sim_time_s"] - moving["sim_time_s"]
    assert 0.2 - 1e-9 <= extra <= Config().sim.rest_wait_max_s + 1e-9
    # The walking-window speed does not see the wait; the hold figure does.
    assert waited["speed_mps"] == moving["speed_mps"]
    assert waited["speed_hold_mps"] != moving["speed_hold_mps"]
    still = [
        run_trial(0.04, 0.06, 0.05, with_settings(Config(), s))
        for s in (
            ["sim.actuators.servo=compensated", "gait.feedforward=dynamic"],
            [
                "sim.actuators.servo=compensated",
                "gait.feedforward=dynamic",
                "sim.rest_wait_max_s=0",
            ],
        )
    ]
    assert still[0]["sim_time_s"] == still[1]["sim_time_s"]
    assert still[0]["end_speed_mps"] < Config().sim.rest_speed_mps


def test_the_schedule_reserves_the_wait_and_holds_the_last_reference():
    cfg = Config()
    traj = plan_for(0.05, 0.06, 0.05, cfg).trajectory
    sched = make_schedule(traj, cfg.sim, compensated=False)
    wait = int(round(cfg.sim.rest_wait_max_s / cfg.sim.timestep_s))
    assert sched.n_total == sched.k_plan_end + wait
    assert sched.k_rest0 == sched.k_plan_end - 2 * sched.rest_window
    assert (sched.q_ref[sched.k_plan_end :] == traj.q_ref[-1]).all()
    none = make_schedule(traj, SimConfig(rest_wait_max_s=0.0), compensated=False)
    assert none.n_total == none.k_plan_end == sched.k_plan_end
    assert math.isclose(sched.rest_window * cfg.sim.timestep_s, 0.1)
