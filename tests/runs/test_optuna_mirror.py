"""Tests of comanwalk.runs.optuna_mirror: a run's stored trials as an Optuna study.

Each test mirrors into a fresh SQLite file and reads the study back with Optuna's own
``optuna.load_study``. The synthetic store has one row of every status (two ``ok`` rows, one
of which fell, and one each ``infeasible``, ``failed``, ``timeout``); the committed run
``results/reproduction/v0.05-seed1`` (read only) gives real rows, one of them infeasible.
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

import numpy as np
import pandas as pd
import pytest
from support import assert_one_line_error, invoke, trial_row

from comanwalk import config
from comanwalk.errors import MissingLibraryError, StoreError, UsageError
from comanwalk.runs import optuna_mirror
from comanwalk.runs.optuna_mirror import MirrorWarning, OptunaMirror, mirror_run
from comanwalk.runs.store import RunStore, load_run

optuna = pytest.importorskip("optuna")
COMPLETE, FAIL = optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.FAIL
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
    return {t.user_attrs["trial"]: t for t in study.get_trials(deepcopy=False)}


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
        assert t.params == {
            "step_size_m": row["step_size_m"],
            "lateral_sway_m": row["lateral_sway_m"],
        }
        assert t.distributions["step_size_m"] == optuna.distributions.FloatDistribution(0.005, 0.15)
        assert t.distributions["lateral_sway_m"] == optuna.distributions.FloatDistribution(0.0, 0.1)
        assert t.user_attrs["status"] == row["status"] and t.user_attrs["reward"] == row["reward"]
        assert t.user_attrs["generation"] == row["generation"]
        assert t.user_attrs["seed"] == row["seed"] and t.user_attrs["outcome"] == row["outcome"]
        assert t.user_attrs["measures"]["distance_m"] == row["distance_m"]
        if row["status"] == "ok":
            assert t.state == COMPLETE and t.value == row["reward"]
        else:
            assert t.state == FAIL and t.value is None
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
    assert study.best_trial.user_attrs["trial"] == 1 and study.best_value == 1999.4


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
    failed = sorted(n for n, t in trials.items() if t.state == FAIL)
    assert failed == rows.loc[rows["status"] != "ok", "trial"].tolist() == [13]
    for row in rows.to_dict("records"):
        t = trials[row["trial"]]
        assert t.params["step_size_m"] == row["step_size_m"]
        assert t.params["lateral_sway_m"] == row["lateral_sway_m"]
        if row["status"] == "ok":
            assert t.value == row["reward"]
        parent = t.user_attrs["measures"]["parent"]
        assert parent is None if pd.isna(row["parent"]) else parent == int(row["parent"])
    best = rows.loc[rows["status"] == "ok", "reward"].idxmax()
    assert study.best_trial.user_attrs["trial"] == rows.loc[best, "trial"]


def test_searched_extra_parameters_are_params(tmp_path, url):
    cfg = config.from_dict({"gait": {"extra_parameters": ["com_height_m"]}})
    rows = [
        trial_row(1, com_height_m=0.47, swing_height_m=0.03),
        trial_row(2, com_height_m=0.52, reward=10.0),
    ]
    run_dir = make_run(tmp_path / "run3d", rows, cfg)
    name, added = mirror_run(run_dir, url)
    trials = by_trial(optuna.load_study(study_name=name, storage=url))
    assert added == 2 and trials[1].params["com_height_m"] == 0.47
    assert set(trials[2].params) == {"step_size_m", "lateral_sway_m", "com_height_m"}
    dist = trials[2].distributions["com_height_m"]
    assert (dist.low, dist.high) == (0.44, 0.53)
    assert trials[1].user_attrs["measures"]["swing_height_m"] == 0.03  # not searched: an attr


def test_a_stored_value_outside_the_box_widens_its_distribution(tmp_path, url):
    run_dir = make_run(tmp_path / "r", [trial_row(1, step_size_m=0.2)])
    name, added = mirror_run(run_dir, url)
    (t,) = optuna.load_study(study_name=name, storage=url).trials
    assert added == 1 and t.params["step_size_m"] == 0.2
    assert (t.distributions["step_size_m"].low, t.distributions["step_size_m"].high) == (0.005, 0.2)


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
    assert sorted(t.user_attrs["trial"] for t in study.trials) == [1, 2, 3, 4, 5]


def test_row_dicts_as_a_generation_stores_them(run_dir, url):
    """add takes the row dicts that the learn loop appends to the store, not only a table."""
    run = load_run(run_dir)
    mirror = OptunaMirror(url, run.config, run_dir)
    assert mirror.add([ROWS[0], ROWS[2]]) == 2
    assert mirror.add([ROWS[0], ROWS[0], ROWS[1]]) == 1  # repeats in one call count once
    trials = by_trial(optuna.load_study(study_name="v0.05-demo", storage=url))
    # These dicts have no outcome column (the store adds it): the mirror classifies them.
    assert "outcome" not in ROWS[1] and trials[2].user_attrs["outcome"] == "fall"
    assert trials[3].state == FAIL and trials[3].user_attrs["outcome"] == "infeasible"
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
    assert sorted(t.user_attrs["trial"] for t in study.trials) == [1, 2, 3, 4, 5]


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
    values = sorted(
        t.value for t in optuna.load_study(study_name="mine", storage=url).trials if t.value
    )
    assert np.allclose(values, [601.25, 1999.4], rtol=0, atol=0)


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
    got = sorted(study.trials, key=lambda t: t.user_attrs["trial"])
    assert [t.user_attrs["trial"] for t in got] == df["trial"].tolist()
    for t, (_, row) in zip(got, df.iterrows(), strict=True):
        assert t.params == {
            "step_size_m": row["step_size_m"],
            "lateral_sway_m": row["lateral_sway_m"],
        }
        if row["status"] == "ok":
            assert t.state == COMPLETE and t.value == row["reward"]
        else:
            assert t.state == FAIL
    r = invoke("learn", "--config", toml, "--out", out, "--resume")
    assert r.exit_code == 0


def test_learn_refuses_a_bad_storage_url_before_writing(tmp_path):
    out = tmp_path / "run"
    r = invoke("learn", "--speed", "0.05", "--out", out, "--optuna-storage", "nonsense")
    assert_one_line_error(r, "--optuna-storage")
    assert not out.exists()
