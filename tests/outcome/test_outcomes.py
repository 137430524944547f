"""One outcome per trial (comanwalk.outcome.criteria) and its criteria in row and table form,
the swing contact measures and the walking-phase energy of a simulated trial."""

import math

import numpy as np
import pytest
from support import compensated_on_the_torque_drive, trial_row

from comanwalk import config as cfgmod
from comanwalk.errors import UsageError
from comanwalk.outcome.criteria import (
    CRITERIA,
    OUTCOMES,
    SHUFFLE_CONTACT_FRACTION,
    describe,
    is_stable,
    is_walk_step,
    outcome_of,
    outcomes,
    passes,
    passes_mask,
    stable_mask,
    step_tolerance_m,
    walking_mask,
)
from comanwalk.runs.columns import to_frame
from comanwalk.runs.trial import run_trial
from comanwalk.sim.measures import swing_contact
from comanwalk.sim.schedule import swing_windows

NAN = math.nan


def _row(**kw):
    row = {
        "status": "ok",
        "fell": False,
        "foothold_error_m": 0.004,
        "max_swing_load_n": 0.0,
        "swing_contact_fraction": 0.0,
    }
    row.update(kw)
    return row


@pytest.mark.parametrize(
    ("row", "expected"),
    [
        (_row(status="infeasible", fell=True), "infeasible"),
        (_row(status="timeout", fell=True), "timeout"),
        (_row(fell=True), "fall"),
        (_row(), "walk"),
        # one toe strike: 300 N for a few steps, 8 % of the mid-swing, is still a walk
        (_row(max_swing_load_n=300.0, swing_contact_fraction=0.08), "walk"),
        (_row(swing_contact_fraction=SHUFFLE_CONTACT_FRACTION + 0.01), "shuffle"),
        (_row(foothold_error_m=0.02), "creep"),
        (_row(foothold_error_m=NAN), "creep"),  # a missing foothold is not a walk
        (_row(foothold_error_m=NAN, max_swing_load_n=NAN, swing_contact_fraction=NAN), "stand"),
        # an older store: no contact fraction, the 1 N rule of its time
        (_row(swing_contact_fraction=NAN, max_swing_load_n=5.0), "shuffle"),
        (_row(swing_contact_fraction=NAN, max_swing_load_n=0.5), "walk"),
        # schema 5: the step's own error against max(1 cm, 20 % of L), the planted foot's slide
        (
            _row(
                step_size_m=0.09, step_error_m=0.017, planted_slide_m=0.002, foothold_error_m=0.05
            ),
            "walk",
        ),
        (_row(step_size_m=0.09, step_error_m=0.019, planted_slide_m=0.002), "creep"),
        (_row(step_size_m=0.03, step_error_m=0.0099, planted_slide_m=0.002), "walk"),
        (_row(step_size_m=0.03, step_error_m=0.011, planted_slide_m=0.002), "creep"),
        (_row(step_size_m=0.09, step_error_m=0.005, planted_slide_m=0.012), "creep"),
        (_row(step_size_m=0.09, step_error_m=0.005, planted_slide_m=NAN), "creep"),
    ],
)
def test_outcome_of_a_row(row, expected):
    assert outcome_of(row) == expected and expected in OUTCOMES


def test_swing_contact_measures_each_swing_middle():
    """Two swings of 1 s at 1 kHz: the left foot touches in 30 of the 600 mid-swing steps
    (5 %) with 200 N, the right one is down for 300 steps (50 %) with 40 N."""
    dt = 1e-3
    step_of = lambda t: int(round(t / dt))  # noqa: E731
    log = np.zeros((3000, 2))
    log[500:530, 0] = 200.0  # left swing 0.1–1.1 s, middle 0.3–0.9 s
    log[1500:1800, 1] = 40.0  # right swing 1.1–2.1 s, middle 1.3–1.9 s
    swings = (("L", 0.1, 1.1), ("R", 1.1, 2.1))
    windows = swing_windows(swings, step_of)
    assert windows == [(0, 300, 900), (1, 1300, 1900)]  # steps of 0.3–0.9 s, 1.3–1.9 s
    frac, load = swing_contact(log, windows, 3000)
    assert frac == pytest.approx(0.5) and load == pytest.approx(40.0 * 300 / 600)
    frac, load = swing_contact(log, swing_windows(swings[:1], step_of), 3000)
    assert frac == pytest.approx(0.05) and load == pytest.approx(200.0 * 30 / 600)
    frac, _ = swing_contact(log, windows, 1000)  # a fall at 1 s: the first swing only
    assert frac == pytest.approx(0.05)
    assert math.isnan(swing_contact(log, [], 3000)[0])


def test_a_walking_trial_logs_its_walking_phase_energy_and_outcome():
    """0.05 m/s, 10 cm steps, 6 cm sway with the compensated servo (a walk): the walking
    phase excludes the 1 s start hold, the 1 s end hold and the 0.3 s settle, so its energy
    is a part of the whole trial's, and its CoM travel is the plan's 4 steps' worth."""
    cfg = compensated_on_the_torque_drive(cfgmod.Config())  # 10 cm / 6 cm walks
    rec = run_trial(0.10, 0.06, 0.05, cfg)
    assert rec["outcome"] == outcome_of(rec) == "walk"
    assert 0.0 < rec["energy_walk_j"] < rec["energy_j"]
    assert 0.25 < rec["distance_walk_m"] <= rec["distance_m"] + 0.05
    m_g = rec["energy_walk_j"] / (rec["cost_of_transport_walk"] * rec["distance_walk_m"])
    assert m_g == pytest.approx(31.46 * 9.81, rel=0.01)  # E / (m g d) with COMAN's mass
    assert 0.0 <= rec["swing_contact_fraction"] <= SHUFFLE_CONTACT_FRACTION


def test_the_store_fills_a_missing_outcome_and_outcomes_reads_it():
    rows = [trial_row(1), trial_row(2, status="infeasible", fell=True)]
    df = to_frame(rows)
    assert list(df["outcome"]) == ["walk", "infeasible"]
    assert list(outcomes(df)) == ["walk", "infeasible"]


def test_row_and_table_forms_of_the_criteria_agree():
    rows = [
        trial_row(1),
        trial_row(2, foothold_error_m=0.03),
        trial_row(3, swing_contact_fraction=0.5),
        trial_row(4, fell=True, fall_reason="trunk tilted"),
        trial_row(5, status="infeasible", fell=True, error="too far"),
        trial_row(6, status="timeout", fell=True),
    ]
    df = to_frame(rows)
    for criterion in CRITERIA:
        assert passes_mask(df, criterion).tolist() == [passes(r, criterion) for r in rows]
    stable = [True, True, True, False, False, False]
    assert stable_mask(df).tolist() == [is_stable(r) for r in rows] == stable
    assert walking_mask(df).tolist() == [passes(r, "walking") for r in rows]
    assert walking_mask(df).tolist() == [True, False, False, False, False, False]
    assert [describe(r) for r in rows] == [
        "walks",
        "creeps (foothold 30 mm)",
        "shuffles (swing foot down 50% of mid-swing)",
        "falls (trunk tilted)",
        "infeasible (too far)",
        "timeout",
    ]
    for bad in (lambda: passes(rows[0], "upright"), lambda: passes_mask(df, "upright")):
        with pytest.raises(UsageError, match="^criterion must be one of stable, walking"):
            bad()


def test_the_step_tolerance_scales_with_the_step_and_describe_says_what_failed():
    assert step_tolerance_m(0.02) == 0.01 and step_tolerance_m(0.05) == pytest.approx(0.01)
    assert step_tolerance_m(0.10) == pytest.approx(0.02)
    row = _row(step_size_m=0.09, step_error_m=0.03, planted_slide_m=0.015)
    assert describe(row) == "creeps (step off by 30 mm > 18 mm, planted foot slid 15 mm)"
    assert is_walk_step(row, floor_m=0.04, slide_m=0.02)  # under looser thresholds
    assert describe(_row(foothold_error_m=0.014)) == "creeps (foothold 14 mm)"  # an older row


@pytest.mark.slow
def test_the_step_error_and_the_planted_slide_are_what_the_feet_did():
    """A walk (10 cm steps, compensated servo on the torque drive) traced at every step: the
    step error recomputed from the traced ankle positions at the checks (the landed foot
    relative to the stance foot, against the plan's) and the planted slide recomputed from the
    anchors (walk start, each landing's check) to each lift-off and to the end are the logged
    values, bit for bit; the walk's steps miss by less than the tolerance and its feet stay
    put, while the accumulated foothold error is larger than every step's own."""
    from comanwalk.runs.trial import plan_for
    from comanwalk.sim.schedule import make_schedule
    from comanwalk.sim.world import get_world

    cfg = compensated_on_the_torque_drive(cfgmod.Config())
    cfg = cfgmod.with_overrides(cfg, {"sim": {"trace_every": 1}})
    traj = plan_for(0.10, 0.06, 0.05, cfg).trajectory
    res = get_world().run(traj, cfg.sim, traces=True)
    sched = make_schedule(traj, cfg.sim, cfg.sim.actuators.compensated)
    feet = res.traces["foot_pos"]  # (N, 2, 3) or (N, 6)
    feet = np.asarray(feet).reshape(len(feet), 2, 3)
    step_err, anchors, slide = 0.0, [feet[sched.k_walk, 0, :2], feet[sched.k_walk, 1, :2]], 0.0
    events = [(k, 0, f, None) for k, f in sched.lifts] + [
        (c[0], 1, 0 if c[1] == "L" else 1, c) for c in sched.checks
    ]
    for k, kind, f, c in sorted(events):
        pos = feet[k, f, :2]
        if kind == 0:
            if anchors[f] is not None:
                slide = max(slide, math.hypot(*(pos - anchors[f])))
            anchors[f] = None
        else:
            other = feet[k, 1 - f, :2]
            ex = (pos[0] - other[0]) - (c[2] - c[4])
            ey = (pos[1] - other[1]) - (c[3] - c[5])
            step_err = max(step_err, math.hypot(ex, ey))
            anchors[f] = pos
    for f in (0, 1):
        if anchors[f] is not None:
            slide = max(slide, math.hypot(*(feet[-1, f, :2] - anchors[f])))
    assert not res.fell and len(sched.checks) >= 4 and len(sched.lifts) == len(sched.checks)
    assert res.step_error_m == step_err
    assert res.planted_slide_m == slide
    assert res.step_error_m < step_tolerance_m(0.10)
    assert res.planted_slide_m < 0.005
    assert res.foothold_error_m > res.step_error_m


def test_the_outcome_reader_keeps_stored_outcomes_and_derives_only_the_missing_ones():
    """criteria.outcomes: a stored outcome stands (even one the rule would not give today),
    a row without one (empty or unknown) gets outcome_of; figures and reports read this."""
    import pandas as pd

    from comanwalk.outcome.criteria import outcome_of, outcomes

    rows = [
        {"status": "ok", "fell": True, "outcome": "walk"},  # stored: kept as logged
        {"status": "ok", "fell": True, "outcome": ""},  # missing: derived
        {"status": "timeout", "fell": True, "outcome": "nonsense"},  # unknown: derived
    ]
    got = outcomes(pd.DataFrame(rows)).tolist()
    assert got == ["walk", "fall", "timeout"]
    assert got[1:] == [outcome_of(r) for r in rows[1:]]
    assert outcomes(pd.DataFrame(rows).drop(columns="outcome")).tolist() == [
        "fall",
        "fall",
        "timeout",
    ]
