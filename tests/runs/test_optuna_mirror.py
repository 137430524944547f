"""Tests of comanwalk.runs.optuna_mirror: a run's stored trials as an Optuna study.

Each test mirrors into a fresh SQLite file and reads the study back with Optuna's own
``optuna.load_study`` (and, where it matters what the dashboard shows, through
optuna-dashboard's own server code). The synthetic store has one row of every status (two
``ok`` rows, one walking and one fallen, and one each ``infeasible``, ``failed``,
``timeout``); the committed run ``results/reproduction/v0.05-seed1`` (read only) gives real
rows, one of them infeasible.
Optuna writes each trial with several statements (~50 ms on this machine), so the tests
mirror a few rows, not whole runs.
"""

from __future__ import annotations

import json
import math
import sqlite3
import subprocess
import sys
import warnings
from pathlib import Path

import pandas as pd
import pytest
from support import assert_one_line_error, invoke, trial_row

from comanwalk import config
from comanwalk.errors import MissingLibraryError, StoreError, UsageError
from comanwalk.runs import optuna_mirror
from comanwalk.runs.optuna_mirror import MirrorWarning, OptunaMirror, mirror_run
from comanwalk.runs.store import RunStore, load_run

optuna = pytest.importorskip("optuna")
COMPLETE = optuna.trial.TrialState.COMPLETE
STEP, SWAY = "θ1_step_size_m", "θ2_lateral_sway_m"
COMMITTED = Path(__file__).resolve().parents[2] / "results" / "reproduction" / "v0.05-seed1"

ROWS = [
    trial_row(1, step_size_m=0.031, lateral_sway_m=0.052, reward=1999.4, speed_mps=0.0497),
    trial_row(
        2,
        step_size_m=0.112,
        lateral_sway_m=0.011,
        fell=True,
        fall_reason="trunk tilted 0.61 rad",
        reward=601.25,
        cost_of_transport=math.nan,
        foothold_error_m=math.nan,
    ),
    trial_row(
        3,
        generation=2,
        step_size_m=0.149,
        lateral_sway_m=0.094,
        status="infeasible",
        fell=True,
        fall_reason="infeasible plan",
        error="a leg cannot reach its foot at t = 2.10 s",
        speed_mps=0.0,
        reward=1779.0,
    ),
    trial_row(4, generation=2, status="failed", fell=True, error="ValueError: boom", reward=0.0),
    trial_row(5, generation=3, status="timeout", fell=True, error="over 300 s", reward=0.0),
]


def make_run(directory: Path, rows=ROWS, cfg: config.Config | None = None) -> Path:
    cfg = cfg or config.Config()
    store = RunStore.create(directory, {"config": config.to_dict(cfg), "seed": cfg.run.seed})
    for g in sorted({r["generation"] for r in rows}):
        store.append([r for r in rows if r["generation"] == g])
    store.unlock()
    return directory


@pytest.fixture
def run_dir(tmp_path):
    return make_run(tmp_path / "v0.05-demo")


@pytest.fixture
def url(tmp_path):
    return f"sqlite:///{tmp_path / 'optuna.db'}"


@pytest.fixture(scope="module")
def mirrored(tmp_path_factory):
    """The synthetic run mirrored once: ``(run_dir, url, (study name, trials added))``, for
    the tests that only read the study."""
    base = tmp_path_factory.mktemp("mirrored")
    run_dir = make_run(base / "v0.05-demo")
    url = f"sqlite:///{base / 'optuna.db'}"
    return run_dir, url, mirror_run(run_dir, url)


def by_trial(study) -> dict:
    return {t.user_attrs["comanwalk_trial"]: t for t in study.get_trials(deepcopy=False)}


# --------------------------------------------------------------------------------------------
# What a mirrored study holds
# --------------------------------------------------------------------------------------------


def test_every_stored_trial_is_in_the_study(mirrored):
    run_dir, url, (name, added) = mirrored
    assert (name, added) == ("v0.05-demo", 5)
    study = optuna.load_study(study_name=name, storage=url)
    assert study.direction == optuna.study.StudyDirection.MAXIMIZE
    stored = load_run(run_dir).trials
    trials = by_trial(study)
    assert len(study.trials) == len(stored) == 5 and sorted(trials) == [1, 2, 3, 4, 5]
    for row in stored.to_dict("records"):
        t = trials[row["trial"]]
        # θ exactly (float64 through SQLite), over the run's gait box.
        assert t.params == {STEP: row["step_size_m"], SWAY: row["lateral_sway_m"]}
        assert t.distributions[STEP] == optuna.distributions.FloatDistribution(0.005, 0.15)
        assert t.distributions[SWAY] == optuna.distributions.FloatDistribution(0.0, 0.1)
        assert t.user_attrs["status"] == row["status"] and t.user_attrs["reward"] == row["reward"]
        assert t.user_attrs["generation"] == row["generation"]
        assert t.user_attrs["seed"] == row["seed"] and t.user_attrs["outcome"] == row["outcome"]
        assert t.system_attrs["comanwalk:measures"]["distance_m"] == row["distance_m"]
        assert "measures" not in t.user_attrs and "trial" not in t.user_attrs
        # Every row is a COMPLETE trial with the reward the optimizer was told.
        assert t.state == COMPLETE and t.value == row["reward"]
    assert trials[1].user_attrs["stable"] is True and trials[1].user_attrs["speed_mps"] == 0.0497
    assert trials[2].user_attrs["fell"] is True and trials[2].user_attrs["stable"] is False
    assert trials[2].user_attrs["fall_reason"] == "trunk tilted 0.61 rad"
    assert trials[2].user_attrs["cost_of_transport"] is None  # NaN: not measured
    assert trials[1].user_attrs["cost_of_transport"] == 1.0
    assert trials[3].user_attrs["error"].startswith("a leg cannot reach")
    assert "error" not in trials[1].user_attrs  # only when there is one
    assert [trials[n].user_attrs["outcome"] for n in (3, 4, 5)] == [
        "infeasible",
        "failed",
        "timeout",
    ]
    assert study.best_trial.user_attrs["comanwalk_trial"] == 1 and study.best_value == 1999.4


def test_the_study_carries_the_runs_configuration(mirrored):
    run_dir, url, (name, _) = mirrored
    attrs = optuna.load_study(study_name=name, storage=url).user_attrs
    assert attrs["format"] == "comanwalk-optuna-mirror"
    assert attrs["desired_speed_mps"] == 0.05 and attrs["seed"] == 0
    assert attrs["parameters"] == ["step_size_m", "lateral_sway_m"]
    assert attrs["bounds"] == {"step_size_m": [0.005, 0.15], "lateral_sway_m": [0.0, 0.1]}
    assert attrs["servo"] == "paper" and attrs["run_directory"] == str(run_dir.resolve())
    assert config.from_dict(attrs["config"]) == config.Config()


def test_committed_rows_mirror_with_their_real_types(url):
    """The first 15 rows of a committed run (pyarrow strings, nullable parents, NaNs; trial
    13 is infeasible) as stored, through OptunaMirror.add."""
    run = load_run(COMMITTED)
    rows = run.trials.head(15)
    mirror = OptunaMirror(url, run.config, COMMITTED)
    assert mirror.add(rows) == 15 and mirror.warnings == []
    study = optuna.load_study(study_name="v0.05-seed1", storage=url)
    trials = by_trial(study)
    assert sorted(trials) == list(range(1, 16))
    infeasible = sorted(n for n, t in trials.items() if t.user_attrs["outcome"] == "infeasible")
    assert infeasible == rows.loc[rows["status"] != "ok", "trial"].tolist() == [13]
    assert (
        trials[13].state == COMPLETE
        and trials[13].value == rows.loc[12, "reward"] == 778.8007830714049
    )
    for row in rows.to_dict("records"):
        t = trials[row["trial"]]
        assert t.params[STEP] == row["step_size_m"] and t.params[SWAY] == row["lateral_sway_m"]
        assert t.value == row["reward"]
        parent = t.system_attrs["comanwalk:measures"]["parent"]
        assert parent is None if pd.isna(row["parent"]) else parent == int(row["parent"])
    # None of these rows walks (the paper's servo shuffles): none is feasible, and Optuna's
    # best trial, the best feasible one, does not exist; the dashboard's card shows the
    # storage's best value, the largest reward.
    assert not any(t.user_attrs["outcome"] == "walk" for t in trials.values())
    with pytest.raises(ValueError, match="feasible"):
        _ = study.best_trial
    best = rows["reward"].idxmax()
    best_id = study._storage.get_best_trial(study._study_id).user_attrs["comanwalk_trial"]
    assert best_id == rows.loc[best, "trial"]


def test_searched_extra_parameters_are_params(tmp_path, url):
    cfg = config.from_dict({"gait": {"extra_parameters": ["com_height_m"]}})
    rows = [
        trial_row(1, com_height_m=0.47, swing_height_m=0.03),
        trial_row(2, com_height_m=0.52, reward=10.0),
    ]
    run_dir = make_run(tmp_path / "run3d", rows, cfg)
    name, added = mirror_run(run_dir, url)
    trials = by_trial(optuna.load_study(study_name=name, storage=url))
    assert added == 2 and trials[1].params["θ3_com_height_m"] == 0.47
    assert list(trials[2].params) == [STEP, SWAY, "θ3_com_height_m"] == sorted(trials[2].params)
    dist = trials[2].distributions["θ3_com_height_m"]
    assert (dist.low, dist.high) == (0.44, 0.53)
    # not searched: a measure
    assert trials[1].system_attrs["comanwalk:measures"]["swing_height_m"] == 0.03


def test_a_stored_value_outside_the_box_widens_its_distribution(tmp_path, url):
    run_dir = make_run(tmp_path / "r", [trial_row(1, step_size_m=0.2)])
    name, added = mirror_run(run_dir, url)
    (t,) = optuna.load_study(study_name=name, storage=url).trials
    assert added == 1 and t.params[STEP] == 0.2
    assert (t.distributions[STEP].low, t.distributions[STEP].high) == (0.005, 0.2)


# --------------------------------------------------------------------------------------------
# What the dashboard shows: the metric, the numbers, the times, θ's order, the outcome
# --------------------------------------------------------------------------------------------

#: One row of each outcome, in the order of criteria.OUTCOMES (walk, creep, shuffle, stand,
#: fall, infeasible, failed, timeout): trial n has outcome_index n - 1.
OUTCOME_ROWS = [
    trial_row(1),  # lifted feet, foothold within 1 cm: walk
    trial_row(2, foothold_error_m=0.014),  # a step missed by more: creep
    trial_row(3, swing_contact_fraction=0.4),  # a swing foot down 40 % of mid-swing
    trial_row(4, max_swing_load_n=math.nan, foothold_error_m=math.nan),  # no steps: stand
    trial_row(5, fell=True, fall_reason="pelvis below 0.30 m", reward=420.0),
    trial_row(6, status="infeasible", fell=True, fall_reason="infeasible plan", reward=778.8),
    trial_row(7, status="failed", fell=True, error="ValueError: boom", reward=778.8),
    trial_row(8, status="timeout", fell=True, error="over 300 s", reward=778.8),
]


def test_the_metric_is_named_reward(mirrored):
    run_dir, url, (name, _) = mirrored
    study = optuna.load_study(study_name=name, storage=url)
    assert study.metric_names == ["reward"]
    # what the dashboard's server reads for its objective's label
    named = pytest.importorskip("optuna_dashboard._named_objectives")
    system = study._storage.get_study_system_attrs(study._study_id)
    assert named.get_objective_names(system) == ["reward"]


def test_optuna_numbers_are_comanwalks_minus_one(mirrored, url):
    run_dir, url_mirrored, (name, _) = mirrored
    study = optuna.load_study(study_name=name, storage=url_mirrored)
    pairs = [(t.number, t.user_attrs["comanwalk_trial"]) for t in study.trials]
    assert pairs == [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)]
    # a real run, mirrored in two calls as a resumed run is
    run = load_run(COMMITTED)
    mirror = OptunaMirror(url, run.config, COMMITTED)
    assert mirror.add(run.trials.head(6)) == 6 and mirror.add(run.trials.head(11)) == 5
    study = optuna.load_study(study_name="v0.05-seed1", storage=url)
    assert [t.number + 1 for t in study.trials] == list(range(1, 12))
    assert [t.user_attrs["comanwalk_trial"] for t in study.trials] == list(range(1, 12))
    # the study's note says so, for the dashboard's reader
    dashboard = pytest.importorskip("optuna_dashboard")
    note = dashboard.get_note(study)
    assert "its trial *n* is comanwalk's trial *n* + 1" in note
    assert "`θ1_step_size_m`, `θ2_lateral_sway_m`" in note


@pytest.fixture
def tokyo(monkeypatch):
    """This process in UTC+9 (no daylight saving), so that Optuna's local times differ from
    the store's UTC ones; the zone is restored afterwards."""
    import time

    monkeypatch.setenv("TZ", "Asia/Tokyo")
    time.tzset()
    yield
    monkeypatch.undo()
    time.tzset()


#: Two sessions: two workers from 22:33:22 UTC, then (resumed after trial 5) one worker from
#: 00:10 at UTC+1, i.e. 23:10 UTC. Trials [wall time s]: generation 1 = 1 [0.5], 2 [0.25],
#: 3 [1.0]; generation 2 = 4 [2.0], 5 [0.125]; generation 3 = 6 [0.75], 7 [1.5].
SESSIONS = [
    {"started": "2026-12-19T22:33:22+00:00", "trials_before": 0, "workers": 2},
    {"started": "2026-12-20T00:10:00+01:00", "trials_before": 5, "workers": 1},
]
TIMED = [
    trial_row(1, generation=1, wall_time_s=0.5),
    trial_row(2, generation=1, wall_time_s=0.25),
    trial_row(3, generation=1, wall_time_s=1.0),
    trial_row(4, generation=2, wall_time_s=2.0),
    trial_row(5, generation=2, wall_time_s=0.125),
    trial_row(6, generation=3, wall_time_s=0.75),
    trial_row(7, generation=3, wall_time_s=1.5),
]
#: (start, end) of each trial in Tokyo's local time (UTC+9), as Optuna keeps them: trial 3
#: takes the worker trial 2 freed at 0.25 s; generation 2 starts when trial 3 ends (1.25 s);
#: the second session's one worker runs 6 and then 7.
EXPECTED_TIMES = {
    1: ("2026-12-20 07:33:22", "2026-12-20 07:33:22.500000"),
    2: ("2026-12-20 07:33:22", "2026-12-20 07:33:22.250000"),
    3: ("2026-12-20 07:33:22.250000", "2026-12-20 07:33:23.250000"),
    4: ("2026-12-20 07:33:23.250000", "2026-12-20 07:33:25.250000"),
    5: ("2026-12-20 07:33:23.250000", "2026-12-20 07:33:23.375000"),
    6: ("2026-12-20 08:10:00", "2026-12-20 08:10:00.750000"),
    7: ("2026-12-20 08:10:00.750000", "2026-12-20 08:10:02.250000"),
}


def test_trial_times_come_from_the_store(tmp_path, url, tokyo):
    import datetime as dt

    cfg = config.Config()
    store = RunStore.create(
        tmp_path / "timed", {"config": config.to_dict(cfg), "seed": 0, "sessions": SESSIONS}
    )
    for g in (1, 2, 3):
        store.append([r for r in TIMED if r["generation"] == g])
    store.unlock()
    # the live mirror, one generation at a time as learn feeds it, and export agree
    mirror = OptunaMirror(url, cfg, tmp_path / "timed")
    for g in (1, 2, 3):
        assert mirror.add([r for r in TIMED if r["generation"] == g]) == len(
            [r for r in TIMED if r["generation"] == g]
        )
    assert mirror_run(tmp_path / "timed", url, study_name="exported") == ("exported", 7)
    for name in ("timed", "exported"):
        trials = by_trial(optuna.load_study(study_name=name, storage=url))
        got = {n: (str(t.datetime_start), str(t.datetime_complete)) for n, t in trials.items()}
        assert got == EXPECTED_TIMES
        for row in TIMED:  # each lasts its wall time, to the microsecond
            t = trials[row["trial"]]
            assert t.datetime_complete - t.datetime_start == dt.timedelta(
                seconds=row["wall_time_s"]
            )
    # the same layout in aware times, from the pure function
    times = optuna_mirror.trial_times(TIMED, {"sessions": SESSIONS})
    assert times[7] == (
        dt.datetime(2026, 12, 19, 23, 10, 0, 750000, tzinfo=dt.UTC),
        dt.datetime(2026, 12, 19, 23, 10, 2, 250000, tzinfo=dt.UTC),
    )


def test_trial_times_of_the_committed_run():
    """The §5 run at 0.05 m/s (batches of two on two workers): each generation's two trials
    start together, when the one before ended; the last ends 43.824 s after the start
    recorded in run.json (which was updated 48 s after it)."""
    import datetime as dt

    run = load_run(COMMITTED)
    meta = json.loads((COMMITTED / "run.json").read_text())
    times = optuna_mirror.trial_times(run.trials.to_dict("records"), meta)
    start = dt.datetime(2026, 12, 19, 22, 33, 22, tzinfo=dt.UTC)
    assert sorted(times) == list(range(1, 121)) and times[1][0] == times[2][0] == start
    previous_end = start
    for _, rows in run.trials.groupby("generation"):
        first, second = rows["trial"].tolist()
        assert times[first][0] == times[second][0] == previous_end
        for n, wall in zip(rows["trial"], rows["wall_time_s"], strict=True):
            assert times[n][1] - times[n][0] == dt.timedelta(seconds=wall)
        previous_end = max(times[first][1], times[second][1])
    assert round((times[120][1] - start).total_seconds(), 3) == 43.824
    # without any start recorded (grids, verify runs): from the start given, on one worker
    assert optuna_mirror.trial_times(TIMED, {}) == {}
    moved = optuna_mirror.trial_times(TIMED, {}, start=start)
    assert moved[1][0] == start and moved[7][1] == start + dt.timedelta(seconds=6.125)


def test_theta_is_ordered_step_size_first(mirrored):
    """The dashboard lists parameters sorted by name and its contour plot takes the first two
    as x and y: the names put θ's order first."""
    assert optuna_mirror.param_names(["step_size_m", "lateral_sway_m", "com_height_m"]) == {
        "step_size_m": "θ1_step_size_m",
        "lateral_sway_m": "θ2_lateral_sway_m",
        "com_height_m": "θ3_com_height_m",
    }
    ten = optuna_mirror.param_names([f"p{k}" for k in range(10)])
    assert list(ten.values())[::9] == ["θ01_p0", "θ10_p9"]
    assert sorted(ten.values()) == list(ten.values())
    # the dashboard's server, on the mirrored study: step size first, lateral sway second
    cache = pytest.importorskip("optuna_dashboard._inmemory_cache")
    run_dir, url, (name, _) = mirrored
    study = optuna.load_study(study_name=name, storage=url)
    intersection, union, _, _ = cache.get_cached_extra_study_property(
        cache.InMemoryCache(), study._study_id, study.get_trials(deepcopy=False)
    )
    assert [n for n, _ in intersection] == [n for n, _ in union] == [STEP, SWAY]


def test_the_outcome_is_the_constraint_and_outcome_index(tmp_path, url):
    run_dir = make_run(tmp_path / "outcomes", OUTCOME_ROWS)
    name, added = mirror_run(run_dir, url)
    study = optuna.load_study(study_name=name, storage=url)
    trials = study.trials
    assert added == 8 and all(t.state == COMPLETE for t in trials)
    assert [t.user_attrs["outcome"] for t in trials] == [
        "walk",
        "creep",
        "shuffle",
        "stand",
        "fall",
        "infeasible",
        "failed",
        "timeout",
    ]
    assert [t.user_attrs["outcome_index"] for t in trials] == [0, 1, 2, 3, 4, 5, 6, 7]
    assert [t.user_attrs["stable"] for t in trials] == [True] * 4 + [False] * 4
    assert [t.system_attrs["constraints"] for t in trials] == [[0.0]] + [[1.0]] * 7
    assert [t.constraints for t in trials] == [{"0": 0.0}] + [{"0": 1.0}] * 7  # Optuna's view
    assert [t.value for t in trials] == [2000.0] * 4 + [420.0] + [778.8] * 3
    assert study.best_trial.number == 0  # Optuna's best: the best feasible, a walking gait
    # what the dashboard's server sends its plots: one feasible trial, seven infeasible
    serializer = pytest.importorskip("optuna_dashboard._serializer")
    sent = [serializer.serialize_frozen_trial(study._study_id, t, {}) for t in trials]
    assert [s["constraints"] for s in sent] == [[0.0]] + [[1.0]] * 7
    assert [s["state"] for s in sent] == ["Complete"] * 8
    # outcome_index is a number in every trial: the dashboard offers it as a plot's y axis
    cache = pytest.importorskip("optuna_dashboard._inmemory_cache")
    _, _, attrs, _ = cache.get_cached_extra_study_property(
        cache.InMemoryCache(), study._study_id, trials
    )
    sortable = dict(attrs)
    assert sortable["outcome_index"] is True and sortable["comanwalk_trial"] is True
    assert sortable["outcome"] is False  # text: listed, not plotted


def test_a_study_of_an_older_mirror_format_is_refused(run_dir, url):
    study = optuna.create_study(storage=url, study_name="v0.05-demo", direction="maximize")
    study.set_user_attr("format", "comanwalk-optuna-mirror")
    study.set_user_attr("format_version", 1)
    with pytest.raises(UsageError, match=r"mirrored in format 1 .* writes format 2"):
        mirror_run(run_dir, url)
    assert_one_line_error(
        invoke("export", run_dir, "--optuna-storage", url), "format 1", "--study-name"
    )
    assert mirror_run(run_dir, url, study_name="v0.05-demo-2") == ("v0.05-demo-2", 5)


# --------------------------------------------------------------------------------------------
# Idempotency
# --------------------------------------------------------------------------------------------


def test_mirroring_twice_adds_nothing(mirrored):
    run_dir, url, first = mirrored
    assert first == ("v0.05-demo", 5)
    assert mirror_run(run_dir, url) == ("v0.05-demo", 0)
    assert len(optuna.load_study(study_name="v0.05-demo", storage=url).trials) == 5


def test_a_resumed_run_adds_only_its_new_trials(run_dir, url):
    run = load_run(run_dir)
    first = OptunaMirror(url, run.config, run_dir)
    assert first.add(run.trials.head(2)) == 2
    assert first.add(run.trials.head(3)) == 1  # the generation overlapping the first
    # A new session (a resumed run) on the same study knows what is there.
    again = OptunaMirror(url, run.config, run_dir)
    assert again.n_mirrored == 3
    assert again.add(run.trials) == 2
    study = optuna.load_study(study_name="v0.05-demo", storage=url)
    assert sorted(t.user_attrs["comanwalk_trial"] for t in study.trials) == [1, 2, 3, 4, 5]


def test_row_dicts_as_a_generation_stores_them(run_dir, url):
    """add takes the row dicts that the learn loop appends to the store, not only a table."""
    run = load_run(run_dir)
    mirror = OptunaMirror(url, run.config, run_dir)
    assert mirror.add([ROWS[0], ROWS[2]]) == 2
    assert mirror.add([ROWS[0], ROWS[0], ROWS[1]]) == 1  # repeats in one call count once
    trials = by_trial(optuna.load_study(study_name="v0.05-demo", storage=url))
    # These dicts have no outcome column (the store adds it): the mirror classifies them.
    assert "outcome" not in ROWS[1] and trials[2].user_attrs["outcome"] == "fall"
    assert trials[3].state == COMPLETE and trials[3].user_attrs["outcome"] == "infeasible"
    # A row whose θ is not a number (never in a real store) is skipped with a warning.
    with pytest.warns(MirrorWarning, match="trial 9 skipped"):
        assert mirror.add([dict(ROWS[0], trial=9, step_size_m=math.nan)]) == 0
    assert mirror.enabled and mirror.n_pending == 0
    with pytest.raises(UsageError, match="no column lateral_sway_m"):
        mirror.add([{"trial": 9, "status": "ok", "reward": 1.0, "step_size_m": 0.1}])


# --------------------------------------------------------------------------------------------
# Storage failures: warnings, never exceptions
# --------------------------------------------------------------------------------------------


def test_a_storage_that_cannot_be_opened_warns_and_disables(run_dir, tmp_path):
    bad = f"sqlite:///{tmp_path / 'no' / 'such' / 'dir' / 'x.db'}"
    cfg = load_run(run_dir).config
    with pytest.warns(MirrorWarning, match=r"disabled: cannot open study 'v0.05-demo'"):
        mirror = OptunaMirror(bad, cfg, run_dir)
    assert mirror.enabled is False and len(mirror.warnings) == 1
    assert "unable to open database file" in mirror.warnings[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a disabled mirror is silent
        assert mirror.add(load_run(run_dir).trials) == 0
    assert not (tmp_path / "no").exists()
    # mirror_run's only job is the mirror: there the failure is an error.
    with pytest.raises(StoreError, match="cannot open study"):
        mirror_run(run_dir, bad)


@pytest.fixture
def no_backoff(monkeypatch):
    """Optuna retries a failed trial write 5 times, sleeping up to 2 s between tries; the
    database really is locked in these tests, only the waiting is skipped."""
    monkeypatch.setattr("optuna.storages._rdb.storage.time.sleep", lambda s: None)


def lock(db: Path) -> sqlite3.Connection:
    con = sqlite3.connect(db, isolation_level=None)
    con.execute("BEGIN EXCLUSIVE")
    return con


def test_a_locked_database_warns_and_the_rows_are_written_later(run_dir, tmp_path, no_backoff):
    db = tmp_path / "optuna.db"
    url = f"sqlite:///{db}"
    run = load_run(run_dir)
    quick = {"connect_args": {"timeout": 0.05}}  # [s] SQLite waits this long for the lock
    mirror = OptunaMirror(url, run.config, run_dir, engine_kwargs=quick)
    assert mirror.add(run.trials.head(2)) == 2
    holder = lock(db)
    with pytest.warns(MirrorWarning, match=r"2 trial\(s\) not written .*database is locked"):
        assert mirror.add(run.trials.iloc[2:4]) == 0
    assert mirror.enabled and mirror.n_pending == 2
    holder.execute("COMMIT")
    holder.close()
    assert mirror.add(run.trials.iloc[4:]) == 3  # the two kept back, then the new one
    assert mirror.n_pending == 0
    study = optuna.load_study(study_name="v0.05-demo", storage=url)
    assert sorted(t.user_attrs["comanwalk_trial"] for t in study.trials) == [1, 2, 3, 4, 5]


def test_repeated_failures_disable_the_mirror(run_dir, tmp_path, no_backoff):
    db = tmp_path / "optuna.db"
    run = load_run(run_dir)
    mirror = OptunaMirror(
        f"sqlite:///{db}", run.config, run_dir, engine_kwargs={"connect_args": {"timeout": 0.05}}
    )
    holder = lock(db)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for k in range(optuna_mirror.MAX_FAILURES + 1):
                assert mirror.add(run.trials.iloc[[k]]) == 0
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    assert mirror.enabled is False
    assert len(caught) == optuna_mirror.MAX_FAILURES + 1 == len(mirror.warnings)
    assert all(issubclass(w.category, MirrorWarning) for w in caught)
    assert "disabled after 3 failed writes" in mirror.warnings[-1]
    assert "comanwalk export RUN_DIR --optuna-storage URL" in mirror.warnings[-1]
    # The run is mirrored afterwards, completely.
    assert mirror_run(run_dir, f"sqlite:///{db}") == ("v0.05-demo", 5)


def test_mirror_run_reports_a_write_failure_and_completes_when_run_again(
    mirrored, tmp_path, no_backoff
):
    run_dir, url, _ = mirrored
    db = tmp_path / "copy.db"
    url = f"sqlite:///{db}"
    run = load_run(run_dir)
    OptunaMirror(url, run.config, run_dir).add(run.trials.head(1))
    holder = sqlite3.connect(db, isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")  # readers may read, no one else may write
    quick = {"connect_args": {"timeout": 0.05}}
    try:
        with pytest.raises(StoreError, match=r"4 trial\(s\) not written .* run it again"):
            mirror_run(run_dir, url, engine_kwargs=quick)
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    assert mirror_run(run_dir, url, engine_kwargs=quick) == ("v0.05-demo", 4)
    assert len(optuna.load_study(study_name="v0.05-demo", storage=url).trials) == 5


# --------------------------------------------------------------------------------------------
# Bad requests raise at once
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("storage", "error", "words"),
    [
        ("not a url", UsageError, "must be a database URL"),
        ("", UsageError, "must be a database URL"),
        ("nosuchdb://host/x", UsageError, "unknown database 'nosuchdb'"),
        ("sqlite://", UsageError, "in-memory database"),
        ("sqlite:///:memory:", UsageError, "in-memory database"),
    ],
)
def test_bad_urls_raise(run_dir, storage, error, words):
    with pytest.raises(error, match=words):
        OptunaMirror(storage, config.Config(), run_dir)


def test_a_missing_database_driver_is_a_missing_library(run_dir):
    pytest.importorskip("sqlalchemy")
    try:
        import psycopg  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("psycopg is installed here")
    with pytest.raises(MissingLibraryError, match="postgresql driver"):
        OptunaMirror("postgresql://user@localhost/db", config.Config(), run_dir)


def test_a_study_of_another_experiment_is_refused(run_dir, tmp_path, url):
    mirror_run(run_dir, url)
    other = make_run(
        tmp_path / "elsewhere" / "v0.05-demo", cfg=config.from_dict({"run": {"speed_mps": 0.15}})
    )
    with pytest.raises(UsageError, match=r"mirrors another experiment .*run.speed_mps differs"):
        mirror_run(other, url)
    assert mirror_run(other, url, study_name="v0.15-demo") == ("v0.15-demo", 5)
    # Only execution settings differ (a resumed run with more workers): the same experiment.
    same = make_run(
        tmp_path / "again" / "v0.05-demo", cfg=config.from_dict({"run": {"workers": 1}})
    )
    assert mirror_run(same, url) == ("v0.05-demo", 0)


def test_a_foreign_study_with_trials_is_refused(run_dir, url):
    study = optuna.create_study(storage=url, study_name="v0.05-demo", direction="maximize")
    study.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=1)
    with pytest.raises(UsageError, match="holds trials not mirrored by comanwalk"):
        mirror_run(run_dir, url)
    optuna.create_study(storage=url, study_name="minimizing")
    with pytest.raises(UsageError, match="does not maximize"):
        mirror_run(run_dir, url, study_name="minimizing")


def test_importing_the_module_does_not_import_optuna():
    code = (
        "import json, sys, comanwalk.runs.optuna_mirror\n"
        "print(json.dumps([m for m in ('optuna', 'sqlalchemy') if m in sys.modules]))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == []


# --------------------------------------------------------------------------------------------
# The command line
# --------------------------------------------------------------------------------------------


def test_export_optuna_storage(run_dir, url):
    r = invoke("export", run_dir, "--optuna-storage", url)
    assert r.exit_code == 0, r.output
    assert r.stdout.splitlines() == ["optuna study v0.05-demo: 5 trial(s) added"]
    # no Optuna log lines: stderr holds the command's own progress lines only
    assert [ln for ln in r.stderr.splitlines() if not ln.startswith("export: ")] == []
    r = invoke("export", run_dir, "--optuna-storage", url, "--study-name", "mine")
    assert r.stdout.splitlines() == ["optuna study mine: 5 trial(s) added"]
    r = invoke("export", run_dir, "--optuna-storage", url)
    assert r.stdout.splitlines() == ["optuna study v0.05-demo: 0 trial(s) added"]
    names = sorted(s.study_name for s in optuna.get_all_study_summaries(storage=url))
    assert names == ["mine", "v0.05-demo"]
    values = sorted(t.value for t in optuna.load_study(study_name="mine", storage=url).trials)
    assert values == [0.0, 0.0, 601.25, 1779.0, 1999.4]


def test_export_optuna_storage_errors_are_one_line(run_dir, tmp_path, url):
    assert_one_line_error(
        invoke("export", run_dir, "--optuna-storage", "nope"), "--optuna-storage must be"
    )
    bad = f"sqlite:///{tmp_path / 'no' / 'x.db'}"
    assert_one_line_error(invoke("export", run_dir, "--optuna-storage", bad), "cannot open study")
    assert_one_line_error(invoke("export", tmp_path / "absent", "--optuna-storage", url), "absent")
    invoke("export", run_dir, "--optuna-storage", url)
    other = make_run(tmp_path / "x" / "v0.05-demo", cfg=config.from_dict({"run": {"seed": 7}}))
    assert_one_line_error(
        invoke("export", other, "--optuna-storage", url), "run.seed differs", "--study-name"
    )


def test_learn_mirrors_each_generation_as_it_is_stored(tmp_path):
    """`learn --optuna-storage` fills the study while the run goes; the study ends with the
    store's trials, and resuming the finished run adds none."""
    from support import SHORT_TRIAL_TOML

    from comanwalk.runs.store import read_trials

    toml = tmp_path / "short.toml"
    toml.write_text(
        "[run]\nspeed_mps = 0.05\ntrials = 4\nseed = 2\nbatch = 2\n\n[rlpf]\nn_init = 2\n\n"
        + SHORT_TRIAL_TOML
    )
    db = tmp_path / "live.db"
    out = tmp_path / "run"
    r = invoke("learn", "--config", toml, "--out", out, "--optuna-storage", f"sqlite:///{db}")
    assert r.exit_code == 0, r.stderr
    assert "mirroring trials to the Optuna study 'run'" in r.stderr
    df = read_trials(out)
    study = optuna.load_study(study_name="run", storage=f"sqlite:///{db}")
    got = study.trials
    assert [t.user_attrs["comanwalk_trial"] for t in got] == df["trial"].tolist() == [1, 2, 3, 4]
    assert [t.number for t in got] == [0, 1, 2, 3]
    meta = json.loads((out / "run.json").read_text())
    times = optuna_mirror.trial_times(df.to_dict("records"), meta)
    for t, (_, row) in zip(got, df.iterrows(), strict=True):
        assert t.params == {STEP: row["step_size_m"], SWAY: row["lateral_sway_m"]}
        assert t.state == COMPLETE and t.value == row["reward"]
        # the live mirror lays the trials out as export does, from the store
        start, end = (x.astimezone().replace(tzinfo=None) for x in times[row["trial"]])
        assert (t.datetime_start, t.datetime_complete) == (start, end)
    r = invoke("learn", "--config", toml, "--out", out, "--resume")
    assert r.exit_code == 0


def test_learn_refuses_a_bad_storage_url_before_writing(tmp_path):
    out = tmp_path / "run"
    r = invoke("learn", "--speed", "0.05", "--out", out, "--optuna-storage", "nonsense")
    assert_one_line_error(r, "--optuna-storage")
    assert not out.exists()
