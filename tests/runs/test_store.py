"""Tests of comanwalk.runs.store: schema stability, atomic rewrites, validation on open."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from support import older_copy

from comanwalk.errors import StoreError
from comanwalk.runs import columns as col
from comanwalk.runs import store as st
from comanwalk.runs.columns import COLUMNS, EXTRA_COLUMNS, arrow_schema
from comanwalk.runs.store import RunStore

DESIGN_COLUMNS = [
    "trial",
    "generation",
    "step_size_m",
    "lateral_sway_m",
    "desired_speed_mps",
    "speed_mps",
    "distance_m",
    "fell",
    "fall_reason",
    "reward",
    "energy_j",
    "cost_of_transport",
    "foothold_error_m",
    "sim_time_s",
    "wall_time_s",
    "status",
    "error",
    "parent",
    "noise",
    "seed",
]


def row(trial, generation, **kw):
    """A plausible trial row (as learn builds them: a record plus the optimizer's columns)."""
    base = {
        "trial": trial,
        "generation": generation,
        "step_size_m": 0.01 * trial,
        "lateral_sway_m": 0.05,
        "desired_speed_mps": 0.05,
        "speed_mps": 0.04,
        "distance_m": 0.2,
        "fell": False,
        "fall_reason": "",
        "reward": 1990.0 + trial,
        "energy_j": 12.5,
        "cost_of_transport": None,  # non-finite floats arrive as None from TrialResult.to_dict
        "foothold_error_m": 0.01,
        "sim_time_s": 7.5,
        "wall_time_s": 1.2,
        "status": "ok",
        "error": "",
        "parent": None,
        "noise": None,
        "seed": 12345 + trial,
        "sim_steps": 30000,
        "pid": 999,  # not a column: ignored
    }
    base.update(kw)
    return base


def test_contract_columns_come_first_in_design_order():
    assert list(COLUMNS[: len(DESIGN_COLUMNS)]) == DESIGN_COLUMNS
    assert set(EXTRA_COLUMNS) <= set(COLUMNS[len(DESIGN_COLUMNS) :])


def test_schema_is_the_same_for_zero_one_and_many_rows(tmp_path):
    schemas = []
    frames = []
    for n in (0, 1, 5):
        d = tmp_path / f"run{n}"
        s = RunStore.create(d, {"config": {}})
        if n:
            s.append([row(1, 1)])
        for g, t in enumerate(range(2, n + 1), start=2):
            s.append([row(t, g, parent=1, noise=0.1, status="failed", fell=True, error="boom")])
        s.unlock()
        schemas.append(pq.read_schema(d / st.TRIALS_FILE).remove_metadata())
        frames.append(pd.read_parquet(d / st.TRIALS_FILE))
    assert schemas[0].equals(schemas[1]) and schemas[1].equals(schemas[2])
    assert schemas[0].equals(arrow_schema())
    dtypes = [f.dtypes.to_dict() for f in frames]
    assert dtypes[0] == dtypes[1] == dtypes[2]
    many = frames[2]
    assert str(many["parent"].dtype) == "Int64" and pd.isna(many["parent"].iloc[0])
    assert many["parent"].iloc[1] == 1
    assert str(many["status"].dtype) == "string" and str(many["fell"].dtype) == "bool"
    assert np.isnan(many["noise"].iloc[0]) and many["noise"].iloc[1] == 0.1
    assert np.isnan(many["cost_of_transport"]).all()
    assert "pid" not in many.columns


def test_pyarrow_reads_the_store_as_is(tmp_path):
    s = RunStore.create(tmp_path / "r", {"config": {}})
    s.append([row(1, 1), row(2, 1)])
    table = pq.read_table(tmp_path / "r" / st.TRIALS_FILE)
    assert table.column_names == list(COLUMNS)
    assert table.column("trial").to_pylist() == [1, 2]
    assert table.column("parent").to_pylist() == [None, None]


def test_append_checks_numbering_and_rewrites_atomically(tmp_path, monkeypatch):
    s = RunStore.create(tmp_path / "r", {"config": {}})
    s.append([row(1, 1), row(2, 1)])
    with pytest.raises(StoreError, match="continue the trial numbers"):
        s.append([row(4, 2)])
    with pytest.raises(StoreError, match="generation 2"):
        s.append([row(3, 3)])
    with pytest.raises(StoreError, match="status"):
        s.append([row(3, 2, status="weird")])
    before = (tmp_path / "r" / st.TRIALS_FILE).read_bytes()

    # A crash while writing (here: os.replace fails) leaves the previous file intact.
    def boom(*a, **k):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk gone"):
        s.append([row(3, 2)])
    monkeypatch.undo()
    assert (tmp_path / "r" / st.TRIALS_FILE).read_bytes() == before
    assert not list((tmp_path / "r").glob(".*tmp*"))
    assert len(RunStore.open(tmp_path / "r").trials) == 2


def test_a_stale_temp_file_does_not_disturb_reading(tmp_path):
    s = RunStore.create(tmp_path / "r", {"config": {"x": 1}})
    s.append([row(1, 1)])
    (tmp_path / "r" / ".trials.parquet.tmp-1234").write_bytes(b"half a parquet")
    again = RunStore.open(tmp_path / "r")
    assert len(again.trials) == 1
    assert again.cleanup_temp_files()
    assert not list((tmp_path / "r").glob(".*tmp*"))


def test_create_refuses_a_non_empty_directory(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "notes.txt").write_text("mine")
    with pytest.raises(StoreError, match="not empty"):
        RunStore.create(tmp_path / "x", {"config": {}})
    assert os.listdir(tmp_path / "x") == ["notes.txt"]


def test_a_second_writer_is_refused(tmp_path):
    s = RunStore.create(tmp_path / "r", {"config": {}})
    other = RunStore.open(tmp_path / "r")
    with pytest.raises(StoreError, match="being written by another comanwalk process"):
        other.lock()
    s.unlock()
    other.lock()
    other.unlock()


def test_open_refuses_corrupt_or_foreign_stores(tmp_path):
    good = tmp_path / "good"
    s = RunStore.create(good, {"config": {}})
    s.append([row(1, 1), row(2, 1)])
    s.unlock()

    def copy(name):
        d = tmp_path / name
        d.mkdir()
        for f in good.iterdir():
            (d / f.name).write_bytes(f.read_bytes())
        return d

    d = copy("torn")
    (d / st.TRIALS_FILE).write_bytes((good / st.TRIALS_FILE).read_bytes()[:100])
    with pytest.raises(StoreError, match="corrupt"):
        RunStore.open(d)

    d = copy("badjson")
    (d / st.META_FILE).write_text("{not json")
    with pytest.raises(StoreError, match="corrupt"):
        RunStore.open(d)

    d = copy("foreign")
    (d / st.META_FILE).write_text(json.dumps({"hello": 1}))
    with pytest.raises(StoreError, match="not a comanwalk run"):
        RunStore.open(d)

    d = copy("nometa")
    (d / st.META_FILE).unlink()
    with pytest.raises(StoreError, match="no run.json"):
        RunStore.open(d)

    d = copy("columns")
    df = pd.read_parquet(d / st.TRIALS_FILE).drop(columns=["noise"])
    df.to_parquet(d / st.TRIALS_FILE)
    with pytest.raises(StoreError, match="other columns"):
        RunStore.open(d)

    d = copy("types")
    df = pd.read_parquet(d / st.TRIALS_FILE)
    df["seed"] = df["seed"].astype(float)
    df.to_parquet(d / st.TRIALS_FILE)
    with pytest.raises(StoreError, match="column types"):
        RunStore.open(d)

    d = copy("numbering")
    df = pd.read_parquet(d / st.TRIALS_FILE)
    df["trial"] = [1, 3]
    df.to_parquet(d / st.TRIALS_FILE)
    with pytest.raises(StoreError, match="trial numbers"):
        RunStore.open(d)


def test_run_json_is_written_first_and_a_missing_parquet_means_no_trials(tmp_path):
    s = RunStore.create(tmp_path / "r", {"config": {"a": 1}, "seed": 3})
    s.unlock()
    (tmp_path / "r" / st.TRIALS_FILE).unlink()  # killed between the two writes
    again = RunStore.open(tmp_path / "r")
    assert again.n_trials == 0 and again.meta["seed"] == 3
    assert list(again.trials.columns) == list(COLUMNS)


# ----------------------------------------------------------------------------- schema versions

COMMITTED = Path(__file__).resolve().parents[2] / "results" / "reproduction" / "v0.05-seed1"


def test_the_schema_versions_and_their_column_counts():
    assert col.SCHEMA_VERSION == 1 + len(col.ADDED_GROUPS) == 5
    n5 = len(COLUMNS)
    n4 = n5 - len(col.ADDED_GROUPS[3])
    n3 = n4 - len(col.ADDED_GROUPS[2])
    n2 = n3 - len(col.ADDED_GROUPS[1])
    n1 = n2 - len(col.ADDED_GROUPS[0])
    assert (n1, n2, n3, n4, n5) == (29, 32, 38, 41, 43)
    # Every fill claims no measurement: NaN for numbers, "" for text, outcome derived.
    for c in col.ADDED_COLUMNS:
        if c == "outcome":
            assert c in col.DERIVED and c not in col.FILL
        elif col.DTYPES[c] == "float64":
            assert np.isnan(col.FILL[c])
        else:
            assert col.FILL[c] == ""


def test_new_runs_record_the_schema_version(tmp_path):
    from comanwalk import config as cfgmod
    from comanwalk.runs.meta import new_meta

    cfg = cfgmod.Config()
    meta = new_meta(cfg, versions={})
    assert meta["schema_version"] == col.SCHEMA_VERSION
    RunStore.create(tmp_path / "a", meta).unlock()
    # A store created with a bare document (as grid does) records it too.
    RunStore.create(tmp_path / "b", {"config": {}}).unlock()
    for d in ("a", "b"):
        assert json.loads((tmp_path / d / st.META_FILE).read_text())["schema_version"] == 5


def test_a_committed_store_loads_with_every_current_column_and_is_not_rewritten():
    before = {f: (COMMITTED / f).read_bytes() for f in (st.TRIALS_FILE, st.META_FILE)}
    run = st.load_run(COMMITTED)
    assert tuple(run.trials.columns) == COLUMNS and len(run.trials) == 120
    assert run.filled == ()  # written by this version: every column stored
    assert run.meta["schema_version"] == col.SCHEMA_VERSION
    assert {f: (COMMITTED / f).read_bytes() for f in before} == before


@pytest.mark.parametrize(("groups", "n_file"), [((1, 2, 3), 32), ((0, 1, 2, 3), 29)])
def test_an_older_store_reads_with_the_documented_fill_values(tmp_path, groups, n_file):
    old = older_copy(COMMITTED, tmp_path / "old", groups)
    assert len(pq.read_schema(old / st.TRIALS_FILE).names) == n_file
    before = (old / st.TRIALS_FILE).read_bytes()
    run = st.load_run(old)
    ref = st.load_run(COMMITTED).trials
    df = run.trials
    filled = [c for i in groups for c in col.ADDED_GROUPS[i]]
    assert tuple(df.columns) == COLUMNS and df.dtypes.to_dict() == ref.dtypes.to_dict()
    assert sorted(run.filled) == sorted(filled)
    kept = [c for c in COLUMNS if c not in filled]
    pd.testing.assert_frame_equal(df[kept], ref[kept], check_exact=True)
    for c in filled:
        if c == "outcome":
            continue
        assert df[c].isna().all() if col.DTYPES[c] == "float64" else (df[c] == "").all()
    # outcome: the rule of the store's time, from its own measures (no swing contact fraction:
    # a stood trial shuffles when its swing load reached 1 N, creeps beyond 10 mm, else walks).
    ok, fell = ref["status"] == "ok", ref["fell"]
    stood = ok & ~fell
    shuffle = stood & ~(ref["max_swing_load_n"] < 1.0)
    creep = stood & ~shuffle & ~(ref["foothold_error_m"] <= 0.01)
    expected = np.where(~ok, ref["status"], np.where(fell, "fall", "walk"))
    expected = np.where(shuffle, "shuffle", np.where(creep, "creep", expected))
    assert df["outcome"].tolist() == expected.tolist()
    counts = df["outcome"].value_counts().to_dict()
    assert sum(counts.values()) == 120 and counts.get("fall", 0) == int((ok & fell).sum())
    assert (old / st.TRIALS_FILE).read_bytes() == before  # reading never rewrites


def test_runs_of_different_versions_concatenate(tmp_path):
    import pyarrow as pa

    old = older_copy(COMMITTED, tmp_path / "old", (0, 1, 2, 3))
    new = RunStore.create(tmp_path / "new", {"config": {}})
    new.append([row(1, 1), row(2, 1)])
    new.unlock()
    # As stored, the files do not concatenate: 29 columns against 43.
    with pytest.raises(pa.ArrowInvalid):
        pa.concat_tables(
            [pq.read_table(old / st.TRIALS_FILE), pq.read_table(new.directory / st.TRIALS_FILE)]
        )
    a, b = st.load_run(old).trials, st.load_run(new.directory).trials
    both = pd.concat([a, b], ignore_index=True)
    assert both.shape == (122, 43) and both.dtypes.to_dict() == b.dtypes.to_dict()
    assert both["energy_walk_j"].isna().sum() == 120 + 2  # not measured in either
    assert both["com_height_m"].isna().sum() == 120 + 2
    tables = [
        pa.Table.from_pandas(t, schema=col.arrow_schema(), preserve_index=False) for t in (a, b)
    ]
    assert pa.concat_tables(tables).num_rows == 122


def test_a_store_of_a_newer_or_contradicting_version_is_refused(tmp_path):
    s = RunStore.create(tmp_path / "r", {"config": {}})
    s.append([row(1, 1)])
    s.unlock()
    meta = json.loads((tmp_path / "r" / st.META_FILE).read_text())
    (tmp_path / "r" / st.META_FILE).write_text(json.dumps({**meta, "schema_version": 6}))
    with pytest.raises(StoreError, match="schema version 6, by a newer comanwalk; .* up to 5"):
        st.load_run(tmp_path / "r")
    with pytest.raises(StoreError, match="newer comanwalk"):
        RunStore.open(tmp_path / "r")
    # A file without the outcome group although run.json records version 5: damaged, not old.
    old = older_copy(tmp_path / "r", tmp_path / "damaged", (1,), version=5)
    with pytest.raises(
        StoreError,
        match="lacks the columns outcome, .* schema version 3, which its run.json records \\(5\\)",
    ):
        st.load_run(old)
    # The same file without the later groups too, recording version 2, is an older store.
    old2 = older_copy(tmp_path / "r", tmp_path / "v2", (1, 2, 3), version=2)
    assert sorted(st.load_run(old2).filled) == sorted(
        col.ADDED_GROUPS[1] + col.ADDED_GROUPS[2] + col.ADDED_GROUPS[3]
    )


def test_appending_to_an_older_store_keeps_its_rows_and_records_the_version(tmp_path):
    s = RunStore.create(tmp_path / "r", {"config": {}})
    s.append([row(1, 1, max_swing_load_n=0.5), row(2, 1, max_swing_load_n=3.0)])
    s.unlock()
    old = older_copy(tmp_path / "r", tmp_path / "old", (0, 1, 2, 3))
    raw = pd.read_parquet(old / st.TRIALS_FILE)
    store = RunStore.open(old)
    store.write_meta({**store.meta, "note": 1})  # a new session entry, before any row
    assert "schema_version" not in json.loads((old / st.META_FILE).read_text())
    store.append([row(3, 2)], meta=store.meta)
    store.unlock()
    assert json.loads((old / st.META_FILE).read_text())["schema_version"] == 5
    back = st.load_run(old)
    assert back.filled == () and len(back.trials) == 3
    pd.testing.assert_frame_equal(
        back.trials.loc[:1, list(raw.columns)], raw.astype(back.trials[raw.columns].dtypes)
    )
    assert back.trials.loc[:1, "energy_walk_j"].isna().all()
    # derived by the rule of the old store's time (swing load ≥ 1 N shuffles), then stored
    assert pq.read_table(old / st.TRIALS_FILE).column("outcome").to_pylist()[:2] == [
        "walk",
        "shuffle",
    ]


@pytest.mark.slow
def test_an_older_store_resumes_to_the_run_an_uninterrupted_one_gives(tmp_path):
    """A 4-trial run stored by an older version (29 columns, no schema_version) after its
    first generation resumes: its two rows keep their values, the continuation asks and
    simulates exactly the trials 3-4 of an uninterrupted run."""
    import io

    import support

    from comanwalk import config as cfgmod
    from comanwalk.runs import learn as lm

    over = {
        "run": {"trials": 4, "seed": 0, "batch": 2, "workers": 1},
        "rlpf": {"n_init": 2, "max_particles": 4},
    }
    cfg = cfgmod.from_dict(support.short(over))
    full = tmp_path / "full"
    lm.learn(cfg, full, progress=io.StringIO())
    ref = st.load_run(full).trials
    part = older_copy(full, tmp_path / "part", (0, 1, 2, 3))
    table = pq.read_table(part / st.TRIALS_FILE)
    pq.write_table(table.slice(0, 2), part / st.TRIALS_FILE)
    lm.learn(cfg, part, resume=True, progress=io.StringIO())
    back = st.load_run(part)
    assert back.meta["schema_version"] == 5 and back.filled == () and len(back.trials) == 4
    same = [c for c in COLUMNS if c not in col.TIMING_COLUMNS]
    old_cols = [c for c in same if c not in col.ADDED_COLUMNS]
    pd.testing.assert_frame_equal(back.trials.loc[:1, old_cols], ref.loc[:1, old_cols])
    assert back.trials.loc[:1, "swing_contact_fraction"].isna().all()  # filled, not measured
    pd.testing.assert_frame_equal(back.trials.loc[2:, same], ref.loc[2:, same], check_exact=True)


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_a_store_with_a_non_finite_theta_is_a_one_line_store_error(tmp_path, value):
    """A trials.parquet whose θ is NaN or inf (found by the second attack: report died with
    a ValueError traceback, export --optuna-storage silently left trials out) is refused by
    every reader with the trial and the column named."""
    from support import assert_one_line_error, invoke, store_run, trial_row

    from comanwalk import config as cfgmod

    d = store_run(tmp_path / "r", cfgmod.Config(), [trial_row(1), trial_row(2)])
    table = pq.read_table(d / st.TRIALS_FILE).to_pandas()
    table.loc[1, "lateral_sway_m"] = value
    table.to_parquet(d / st.TRIALS_FILE, index=False)
    with pytest.raises(StoreError, match="trial 2 has a non-finite lateral_sway_m"):
        st.load_run(d)
    assert_one_line_error(invoke("report", str(d)), "trial 2 has a non-finite lateral_sway_m")
