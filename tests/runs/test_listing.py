"""Tests of comanwalk.runs.listing and ``comanwalk runs``: every figure of a row checked
against the run's own files (trials.parquet, run.json, the committed summary.json)."""

from __future__ import annotations

import io
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from support import assert_one_line_error, invoke, store_run, trial_row

from comanwalk import config as cfgmod
from comanwalk.errors import UsageError
from comanwalk.runs import listing
from comanwalk.runs.store import META_FILE, TRIALS_FILE

REPRODUCTION = Path(__file__).resolve().parents[2] / "results" / "reproduction"


def expected_row(run_dir: Path) -> dict:
    """The figures of a run computed here from its raw files (pandas only)."""
    df = pd.read_parquet(run_dir / TRIALS_FILE)
    meta = json.loads((run_dir / META_FILE).read_text())
    vd = meta["config"]["run"]["speed_mps"]
    walk = df[df["outcome"] == "walk"].assign(err=lambda d: (d["speed_mps"] - vd).abs())
    best = walk.sort_values(["err", "trial"]).head(1)
    top = df.sort_values(["reward", "trial"], ascending=[False, True]).head(1)
    return {
        "trials": len(df),
        "walking": int((df["outcome"] == "walk").sum()),
        "fell": int((df["outcome"] == "fall").sum()),
        "infeasible": int((df["status"] == "infeasible").sum()),
        "stable": int(((df["status"] == "ok") & ~df["fell"]).sum()),
        "best_trial": int(best["trial"].iloc[0]) if len(best) else None,
        "best_speed_mps": float(best["speed_mps"].iloc[0]) if len(best) else math.nan,
        "best_reward_trial": int(top["trial"].iloc[0]),
        "trial_time_s": float(df["wall_time_s"].sum()),
        "speed_mps": vd,
        "seed": meta["config"]["run"]["seed"],
        "servo": meta["config"]["sim"]["actuators"]["servo"],
    }


def test_the_committed_reproduction_runs_are_listed_with_their_figures():
    df = listing.list_runs(REPRODUCTION)
    names = [str(Path(p).relative_to(REPRODUCTION)) for p in df["path"]]
    studies = ("current-100A", "current-12.2A", "torque-error", "torque-measured", "voltage-error")
    drive = [f"v0.15-drive/{n}-20x20" for n in studies]
    assert names == [
        "grid-v0.05-20x20",
        "grid-v0.15-20x20",
        "v0.05-literal",
        "v0.05-seed1",
        "v0.05-seed2",
        "v0.05-seed3",
        *drive,
        "v0.15-literal",
        "v0.15-seed1",
        "v0.15-seed2",
        "v0.15-seed3",
    ]
    assert list(df.columns) == list(listing.LISTING_COLUMNS)
    assert {c: str(t) for c, t in df.dtypes.items()} == listing.LISTING_COLUMNS
    summary = json.loads((REPRODUCTION / "summary.json").read_text())["runs"]
    for r in df.to_dict("records"):
        d = Path(r["path"])
        exp = expected_row(d)
        for key, value in exp.items():
            got = r[key]
            if isinstance(value, float) and math.isnan(value):
                assert math.isnan(got), (d, key)
            elif isinstance(value, float):
                assert got == pytest.approx(value, rel=1e-12), (d, key)
            else:
                assert (None if got is pd.NA else got) == value, (d, key)
        assert r["error"] == "" and r["finished"]
        name = str(d.relative_to(REPRODUCTION))
        grid = d.name.startswith("grid") or d.parent.name == "v0.15-drive"
        assert (r["kind"], r["method"]) == (("grid", "grid") if grid else ("learn", "rlpf"))
        assert r["budget"] == (400 if grid or d.name.startswith("v0.15") else 120)
        assert r["schema_version"] == 5  # made by this version (the §5 rerun)
        if not grid:
            assert r["wall_time_s"] > 0
        if name in summary:  # the reproduction tool's own counts agree
            s = summary[name]
            assert (r["walking"], r["stable"], r["infeasible"]) == (
                s["walking"],
                s["stable"],
                s["infeasible"],
            )
            assert r["fell"] == s["outcomes"]["fall"]
            assert r["best_reward_trial"] == s["best"]["trial"]
    one = df[df["path"].str.endswith("v0.05-seed1")].iloc[0]
    # Seed 1 at 0.05 m/s has no walking trial (docs/reproduction.md): no best walking gait.
    assert one["walking"] == 0 and pd.isna(one["best_trial"]) and math.isnan(one["best_speed_mps"])
    # ... while its best reward is the summary's best gait (V 0.050 m/s)
    best = summary["v0.05-seed1"]["best"]
    assert one["best_reward_speed_mps"] == pytest.approx(best["speed_mps"], rel=1e-12)


def _tiny_runs(root: Path) -> dict[str, Path]:
    """A learn run (3 trials of 4, walking at two speeds), a compare search with a wall
    time, a grid, an empty run, an unreadable one, a hidden run and a directory of notes."""
    cfg = cfgmod.with_overrides(cfgmod.Config(), {"run": {"trials": 4, "seed": 3}})
    learn = store_run(
        root / "a" / "learn",
        cfg,
        [
            trial_row(1, speed_mps=0.048, reward=1990.0),
            trial_row(2, speed_mps=0.051, reward=1995.0),  # closest to V_d, best reward
            trial_row(3, fell=True, fall_reason="trunk tilted", reward=900.0),
        ],
    )
    compare = store_run(
        root / "b" / "rlpf-seed0",
        cfg,
        [trial_row(1, status="infeasible", fell=True, speed_mps=0.0, reward=0.0)],
    )
    meta = json.loads((compare / META_FILE).read_text())
    meta["compare"] = {"method": "rlpf", "wall_time_s": 125.0}
    (compare / META_FILE).write_text(json.dumps(meta))
    grid_cfg = cfgmod.with_overrides(cfg, {"sim": {"actuators": {"servo": "compensated"}}})
    grid = store_run(root / "grid", grid_cfg, [trial_row(1, foothold_error_m=0.03)])
    meta = json.loads((grid / META_FILE).read_text())
    meta["grid"] = {"n_step": 2, "n_sway": 3, "speed_mps": 0.05}
    meta["wall_time_s"] = 3725.0
    (grid / META_FILE).write_text(json.dumps(meta))
    empty = store_run(root / "empty", cfg, [])
    bad = root / "bad"
    bad.mkdir()
    (bad / META_FILE).write_text("{not json")
    store_run(root / ".hidden" / "run", cfg, [trial_row(1)])
    (root / "notes").mkdir()
    (root / "notes" / "readme.txt").write_text("not a run")
    return {"learn": learn, "compare": compare, "grid": grid, "empty": empty, "bad": bad}


def test_a_tree_of_runs_lists_every_run_once_with_its_figures(tmp_path):
    runs = _tiny_runs(tmp_path)
    df = listing.list_runs(tmp_path).set_index("path")
    assert sorted(df.index) == sorted(str(p) for p in runs.values())  # no hidden, no notes
    learn = df.loc[str(runs["learn"])]
    assert (learn["kind"], learn["method"], learn["trials"], learn["budget"]) == (
        "learn",
        "rlpf",
        3,
        4,
    )
    assert not learn["finished"] and learn["seed"] == 3 and learn["servo"] == "paper"
    assert (learn["walking"], learn["stable"], learn["fell"], learn["infeasible"]) == (2, 2, 1, 0)
    assert learn["best_trial"] == 2 and learn["best_speed_mps"] == 0.051
    assert learn["best_reward_trial"] == 2 and learn["best_reward"] == 1995.0
    assert learn["trial_time_s"] == 3.0 and math.isnan(learn["wall_time_s"])
    assert learn["schema_version"] == 5  # stored by this version
    comp = df.loc[str(runs["compare"])]
    assert (comp["kind"], comp["method"], comp["wall_time_s"]) == ("compare", "rlpf", 125.0)
    assert (comp["infeasible"], comp["fell"], comp["walking"]) == (1, 0, 0)
    assert comp["best_trial"] is pd.NA and math.isnan(comp["best_speed_mps"])
    grid = df.loc[str(runs["grid"])]
    assert (grid["kind"], grid["budget"], grid["servo"], grid["wall_time_s"]) == (
        "grid",
        6,
        "compensated",
        3725.0,
    )
    assert grid["walking"] == 0 and grid["stable"] == 1  # a creep (foothold 30 mm)
    empty = df.loc[str(runs["empty"])]
    assert empty["trials"] == 0 and empty["best_reward_trial"] is pd.NA
    bad = df.loc[str(runs["bad"])]
    assert "corrupt" in bad["error"] and bad["trials"] is pd.NA


def test_the_table_shows_each_run_on_one_line(tmp_path, cli):
    runs = _tiny_runs(tmp_path)
    r = cli("runs", tmp_path)
    assert r.exit_code == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == f"5 runs under {tmp_path}"
    assert lines[1].split() == ["V_d", "best", "V", "wall"]  # the units' line follows
    assert lines[2].split()[:2] == ["path", "[m/s]"]
    body = {line.split()[0]: line.split() for line in lines[3:8]}
    assert body["a/learn"] == ["a/learn", "0.05", "3", "paper", "3/4", "2", "1", "0", "0.0510", "-"]
    assert body["b/rlpf-seed0"][-2:] == ["-", "2m05s"]
    assert body["grid"][3:5] == ["compensated", "1/6"] and body["grid"][-1] == "1h02m"
    assert body["bad"][3] == "unreadable"
    assert lines[8].startswith(f"unreadable: {runs['bad']}: ") and "corrupt" in lines[8]
    assert all(line == line.rstrip() and "\x1b" not in line for line in lines)  # plain text


def test_csv_on_stdout_and_files_never_overwritten_without_force(tmp_path, cli):
    runs = _tiny_runs(tmp_path / "runs")
    ref = listing.list_runs(tmp_path / "runs")
    r = cli("runs", tmp_path / "runs", "--format", "csv")
    assert r.exit_code == 0, r.stderr
    back = pd.read_csv(io.StringIO(r.stdout))
    assert list(back["path"]) == list(ref["path"])
    np.testing.assert_array_equal(back["trials"].fillna(-1), ref["trials"].fillna(-1))
    np.testing.assert_allclose(back["best_speed_mps"], ref["best_speed_mps"].to_numpy(float))

    out = tmp_path / "list.parquet"
    r = cli("runs", tmp_path / "runs", "--out-file", out)
    assert r.exit_code == 0 and r.stdout.strip() == str(out)
    table = pq.read_table(out).to_pandas()
    pd.testing.assert_frame_equal(table, ref)
    before = out.read_bytes()
    shutil.rmtree(runs["empty"])  # the listing changes; the file must not
    r = cli("runs", tmp_path / "runs", "--out-file", out)
    assert r.exit_code == 2 and r.stdout == ""
    assert r.stderr.strip() == f"comanwalk: error: {out} exists: pass --force to replace it"
    assert out.read_bytes() == before
    r = cli("runs", tmp_path / "runs", "--out-file", out, "--force")
    assert r.exit_code == 0 and len(pq.read_table(out)) == 4

    csv = tmp_path / "list.csv"
    assert cli("runs", tmp_path / "runs", "--out-file", csv).exit_code == 0
    assert pd.read_csv(csv)["walking"].fillna(-1).tolist() == [2, 0, -1, 0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--format", "parquet"], "--format parquet needs --out-file FILE"),
        (["--format", "xml"], "--format must be one of table, csv, parquet, got 'xml'"),
        (["--out-file", "x.txt"], "cannot tell the format of 'x.txt'"),
        (["--format", "table", "--out-file", "x.csv"], "--out-file FILE writes csv or parquet"),
        (["--out-file", "x.csv", "--format", "xml"], "--format must be one of"),
    ],
)
def test_bad_requests_are_one_line_errors(tmp_path, cli, args, message, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = cli("runs", tmp_path, *args)
    assert_one_line_error(r, message)
    assert list(tmp_path.iterdir()) == []


def test_the_format_of_out_file_is_its_suffix_unless_format_says(tmp_path, cli):
    _tiny_runs(tmp_path / "runs")
    ref = listing.list_runs(tmp_path / "runs")
    out = tmp_path / "list.dat"  # no known suffix: --format decides
    r = cli("runs", tmp_path / "runs", "--out-file", out, "--format", "parquet")
    assert r.exit_code == 0, r.stderr
    pd.testing.assert_frame_equal(pq.read_table(out).to_pandas(), ref)


def test_a_missing_directory_and_one_without_runs(tmp_path, cli):
    r = cli("runs", tmp_path / "nowhere")
    assert r.exit_code == 2 and "does not exist" in r.stderr
    with pytest.raises(UsageError, match="does not exist"):
        listing.list_runs(tmp_path / "nowhere")
    df = listing.list_runs(tmp_path)
    assert len(df) == 0 and list(df.columns) == list(listing.LISTING_COLUMNS)
    r = cli("runs", tmp_path)
    assert r.exit_code == 0 and r.stdout.strip() == f"no runs under {tmp_path}"


def test_invoke_is_the_real_application():
    r = invoke("runs", "--help")
    assert r.exit_code == 0 and "--format" in r.stdout and "best V" in r.stdout


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("compare", "x", None),  # not a comparison's record: the run lists as a search
        ("grid", {"n_step": 10**30, "n_sway": 3}, "grid shape"),
        ("grid", {"n_step": 0, "n_sway": 3}, "grid shape"),
    ],
)
def test_one_bad_run_json_is_one_unreadable_row(tmp_path, field, value, words):
    """A run.json whose fields make no sense (found by the second attack: "compare": "x"
    raised an AttributeError, a grid of 10**30 points an OverflowError, and the listing
    died) is one row saying so; the good run beside it is listed as usual."""
    good = store_run(tmp_path / "good", cfgmod.Config(), [trial_row(1)])
    bad = store_run(tmp_path / "bad", cfgmod.Config(), [trial_row(1)])
    meta = json.loads((bad / META_FILE).read_text())
    meta[field] = value
    (bad / META_FILE).write_text(json.dumps(meta))
    df = listing.list_runs(tmp_path).set_index("path")
    assert df.loc[str(good), "error"] == "" and df.loc[str(good), "trials"] == 1
    r = invoke("runs", str(tmp_path))
    assert r.exit_code == 0, r.output
    if words is None:
        assert df.loc[str(bad), "error"] == "" and df.loc[str(bad), "kind"] == "learn"
        return
    assert words in df.loc[str(bad), "error"] and str(bad / META_FILE) in df.loc[str(bad), "error"]
    assert "unreadable" in r.stdout


def test_force_replaces_files_never_a_fifo_or_a_device(tmp_path):
    """--force onto a special file was replacing it with a regular file (as root that would
    have been /dev/null): the listing and the trajectory export refuse, in one line, and
    the FIFO is left as it was."""
    import os
    import stat

    from comanwalk.analysis.export import export_trial

    store_run(tmp_path / "runs" / "a", cfgmod.Config(), [trial_row(1)])
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    r = invoke(
        "runs", str(tmp_path / "runs"), "--format", "csv", "--out-file", str(fifo), "--force"
    )
    assert_one_line_error(r, "is not a regular file")
    with pytest.raises(UsageError, match="is not a regular file"):
        export_trial(tmp_path / "runs" / "a", 1, fifo, force=True)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    plain = tmp_path / "plain.csv"
    plain.write_text("old\n")
    r = invoke(
        "runs", str(tmp_path / "runs"), "--format", "csv", "--out-file", str(plain), "--force"
    )
    assert r.exit_code == 0 and plain.read_text() != "old\n"  # a file is still replaced
