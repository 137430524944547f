"""Tests of comanwalk.runs.store: schema stability, atomic rewrites, validation on open."""

from __future__ import annotations

import json
import os

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from comanwalk.errors import StoreError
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
    with pytest.raises(StoreError, match="another process"):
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
