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
    outcome_of,
    outcomes,
    passes,
    passes_mask,
    stable_mask,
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
