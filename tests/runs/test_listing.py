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
        "n_steps": meta["config"]["gait"]["n_steps"],
        "started": meta.get("started"),
    }


def test_the_committed_reproduction_runs_are_listed_with_their_figures():
    df = listing.list_runs(REPRODUCTION)
    walks = df[df["kind"] == "verify"]  # the long walks of make steady, inside the runs
    df = df[df["kind"] != "verify"].reset_index(drop=True)
    for r in walks.to_dict("records"):
        d = Path(r["path"])
        spec = json.loads((d / "run.json").read_text())["verify"]
        assert d.parent.name == "verify" and d.name == f"steps-{spec['n_steps']}"
        assert r["n_steps"] == spec["n_steps"] and r["finished"]
        assert r["trials"] == r["budget"] == len(spec["source_trials"])
    assert len(walks) == 6 * 3  # 6 runs, 8, 16 and 32 steps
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
    meta["started"] = "2026-12-19T23:33:22+01:00"  # 22:33 UTC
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
    assert lines[1].split() == ["V_d", "best", "V", "wall", "started"]  # the units' line follows
    assert lines[2].split()[:2] == ["path", "[m/s]"] and lines[2].split()[-1] == "[UTC]"
    assert lines[2].split()[5:7] == ["walking", "stable"]
    body = {line.split()[0]: line.split() for line in lines[3:8]}
    assert body["a/learn"] == [
        *("a/learn", "0.05", "3", "paper", "3/4", "2", "2", "1", "0", "0.0510", "-", "-")
    ]  # walking 2, stable 2, fell 1, infeasible 0; no wall time, no start recorded
    # the start in UTC to the minute (stored as 23:33:22+01:00): date and time, two words
    assert body["b/rlpf-seed0"][-4:] == ["-", "2m05s", "2026-12-19", "22:33"]
    assert body["grid"][3:5] == ["compensated", "1/6"] and body["grid"][-2:] == ["1h02m", "-"]
    assert body["grid"][5:7] == ["0", "1"]  # walking 0, stable 1 (a creep)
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


def _edit_meta(run: Path, **fields) -> Path:
    meta = json.loads((run / META_FILE).read_text())
    meta.update(fields)
    (run / META_FILE).write_text(json.dumps(meta))
    return run


def _sortable_runs(root: Path) -> dict[str, Path]:
    """Five runs to sort and filter (in path order a, b, c, d, e):

    ====  =====  ===========  =======  ======  =====================  ====  =======
    run   V_d    servo        walking  best V  started (UTC)          wall  n_steps
    ====  =====  ===========  =======  ======  =====================  ====  =======
    a     0.05   paper        2        0.049   2026-12-19 22:33       47    4
    b     0.15   compensated  1        0.16    2026-12-19 21:10 (+2)  125   8
    c     0.05   compensated  0        -       -                      -     4
    d     0.05   paper        2        0.05    - (a verify store)     -     16
    e     unreadable
    ====  =====  ===========  =======  ======  =====================  ====  =======
    """
    base = cfgmod.with_overrides(cfgmod.Config(), {"run": {"trials": 3, "seed": 1}})
    a = store_run(
        root / "a-slow",
        base,
        [trial_row(1, speed_mps=0.049, reward=1990.0), trial_row(2, speed_mps=0.055)],
    )
    _edit_meta(a, started="2026-12-19T22:33:22+00:00", wall_time_s=47.0)
    comp = cfgmod.with_overrides(base, {"sim": {"actuators": {"servo": "compensated"}}})
    fast = cfgmod.with_overrides(comp, {"run": {"speed_mps": 0.15}, "gait": {"n_steps": 8}})
    b = store_run(root / "b-fast", fast, [trial_row(1, speed_mps=0.16, reward=2500.0)])
    # 21:10 UTC: earlier than a, although its text sorts after a's
    _edit_meta(b, started="2026-12-19T23:10:00+02:00", wall_time_s=125.0)
    c = store_run(root / "c-none", comp, [trial_row(1, fell=True, fall_reason="trunk tilted")])
    long_walks = cfgmod.with_walk_length(base, 16)
    spec = {"run": str(a), "source_trials": [1, 2], "n_steps": 16}
    d = store_run(
        root / "d-verify",
        long_walks,
        [trial_row(1, speed_mps=0.05), trial_row(2, speed_mps=0.056)],
        meta={"verify": spec},
    )
    e = root / "e-bad"
    e.mkdir()
    (e / META_FILE).write_text("{not json")
    return {"a": a, "b": b, "c": c, "d": d, "e": e}


@pytest.fixture(scope="module")
def sortable(tmp_path_factory) -> tuple[Path, pd.DataFrame]:
    """The runs of :func:`_sortable_runs`, stored once for the tests that only read them,
    and their listing."""
    root = tmp_path_factory.mktemp("sortable")
    _sortable_runs(root)
    return root, listing.list_runs(root)


def _names(df: pd.DataFrame) -> str:
    return "".join(Path(p).name[0] for p in df["path"])


def test_the_new_columns_started_n_steps_and_kind_verify(tmp_path):
    runs = _sortable_runs(tmp_path)
    df = listing.list_runs(tmp_path)
    assert {c: str(t) for c, t in df.dtypes.items()} == listing.LISTING_COLUMNS
    rows = df.set_index("path")
    a, b, c, d = (rows.loc[str(runs[k])] for k in "abcd")
    assert a["started"] == "2026-12-19T22:33:22+00:00"  # as stored
    assert b["started"] == "2026-12-19T23:10:00+02:00"
    assert c["started"] is pd.NA and d["started"] is pd.NA
    assert (a["n_steps"], b["n_steps"], c["n_steps"], d["n_steps"]) == (4, 8, 4, 16)
    assert (d["kind"], d["method"], d["trials"], d["budget"], d["finished"]) == (
        "verify",
        "verify",
        2,
        2,  # the gaits it walks again, not the run's 3 trials
        True,
    )
    assert (d["walking"], d["stable"], d["best_trial"], d["best_speed_mps"]) == (2, 2, 1, 0.05)
    assert (a["kind"], a["method"], a["budget"]) == ("learn", "rlpf", 3)
    assert rows.loc[str(runs["e"])]["n_steps"] is pd.NA


@pytest.mark.parametrize(
    ("key", "reverse", "order"),
    [
        ("path", False, "abcde"),
        ("path", True, "edcba"),
        # V_d 0.05 (a, c, d: ties in path order both ways), 0.15 (b); e has none: last
        ("speed", False, "acdbe"),
        ("speed_mps", True, "bacde"),
        # started as instants (b 21:10 UTC before a 22:33 UTC); c, d, e without one: last
        ("date", False, "bacde"),
        ("started", True, "abcde"),
        ("best", False, "adbce"),  # 0.049, 0.05, 0.16; c walks not, e unreadable
        ("best", True, "bdace"),
        ("wall", False, "abcde"),  # 47 s, 125 s, then the runs without a wall time
        ("wall", True, "bacde"),
        ("walking", False, "cbade"),  # 0, 1, 2, 2 (a before d), e null
        ("walking", True, "adbce"),
        ("n_steps", True, "dbace"),  # 16, 8, 4, 4
        ("servo", False, "bcade"),  # compensated before paper, e has none
        ("kind", True, "dabce"),  # verify, then learn (path order), e null
        ("finished", True, "dabce"),  # d (2 of 2) before a, b, c (of 3 trials)
    ],
)
def test_sort_by_a_column_or_alias_missing_values_last_ties_in_path_order(
    sortable, key, reverse, order
):
    df = sortable[1]
    got = listing.sort_runs(df, key, reverse)
    assert _names(got) == order
    assert list(got.index) == list(range(5)) and list(got.columns) == list(df.columns)


def test_sort_and_reverse_on_the_command_line(sortable, cli):
    tmp_path = sortable[0]
    for args, order in [
        ((), "abcde"),
        (("--sort", "date"), "bacde"),
        (("--sort", "date", "--reverse"), "abcde"),
        (("--sort", "Speed", "--reverse"), "bacde"),  # case does not matter
        (("--reverse",), "edcba"),  # path order reversed
    ]:
        r = cli("runs", tmp_path, "--format", "csv", *args)
        assert r.exit_code == 0, r.stderr
        assert _names(pd.read_csv(io.StringIO(r.stdout))) == order, args
        r = cli("runs", tmp_path, *args)  # the table: same order
        assert r.exit_code == 0, r.stderr
        body = r.stdout.splitlines()[3:8]
        assert "".join(line.split()[0][0] for line in body) == order, args


@pytest.mark.parametrize(
    ("exprs", "kept"),
    [
        (["walking>0"], "abd"),
        (["walking>1"], "ad"),
        (["walking>=1"], "abd"),
        (["walking<1"], "c"),  # e has no count: fails
        (["walking<=1"], "bc"),
        (["walking=2"], "ad"),
        (["walking==2"], "ad"),
        (["walking!=2"], "bce"),  # a missing value passes !=
        (["speed=0.05"], "acd"),  # 0.05 as stored (float)
        (["speed = 0.15"], "b"),  # spaces around the operator
        (["speed>0.05"], "b"),
        (["speed>=0.05"], "abcd"),
        (["best=0.049"], "a"),
        (["best<0.1"], "ad"),
        (["best_speed_mps!=0.16"], "acde"),
        (["servo=compensated"], "bc"),
        (["servo!=compensated"], "ade"),
        (["servo~comp"], "bc"),
        (["path~verify"], "d"),
        (["path~v0.15"], ""),
        (["kind=verify"], "d"),
        (["method=rlpf"], "abc"),
        (["n_steps>4"], "bd"),
        (["finished=true"], "d"),  # 2 of 2 walks; a, b, c stored fewer than 3 trials
        (["finished=no"], "abc"),
        (["error="], "abcd"),  # the readable runs
        (["error!="], "e"),
        (["error~corrupt"], "e"),
        (["date>=2026-12-19T22:00Z"], "a"),  # instants: b started 21:10 UTC
        (["date<2026-12-19 22:00"], "b"),  # a time without an offset is UTC
        (["date>2026-12-19"], "ab"),
        (["date=2026-12-19T22:10:00+01:00"], "b"),  # the same instant as b's 23:10+02:00
        (["started~+02:00"], "b"),  # ~ reads the text as stored
        (["date!=2026-12-19T22:33:22Z"], "bcde"),
        (["wall>60"], "b"),
        (["reward>=2000"], "abcd"),  # best rewards 2000, 2500, 2000, 2000; e none
        (["reward>2000"], "b"),
        (["servo=compensated", "walking>0"], "b"),
        (["speed=0.05", "walking>0", "kind!=verify"], "a"),
        (["servo=paper", "servo=compensated"], ""),
        ([], "abcde"),
    ],
)
def test_each_filter_operator_and_filters_together(sortable, exprs, kept):
    df = sortable[1]
    got = listing.filter_runs(df, exprs)
    assert _names(got) == kept
    assert list(got.index) == list(range(len(kept)))
    assert {c: str(t) for c, t in got.dtypes.items()} == listing.LISTING_COLUMNS


def test_parse_filter_gives_values_of_the_column_kind():
    f = listing.parse_filter("speed>=0.05")
    assert (f.column, f.op, f.value, f.text) == ("speed_mps", ">=", 0.05, "speed>=0.05")
    assert listing.parse_filter("finished=Yes").value is True
    assert listing.parse_filter("path~a=b").value == "a=b"  # the first operator splits
    t = listing.parse_filter("date<2026-12-19T23:10:00+02:00").value
    assert t.isoformat() == "2026-12-19T21:10:00+00:00"
    assert listing.parse_filter(f) is f
    assert listing.resolve_column("reward") == "best_reward" and listing.ALIASES["wall"] == (
        "wall_time_s"
    )


def test_filtered_and_sorted_listings_on_every_output(tmp_path, cli):
    runs = _sortable_runs(tmp_path / "runs")
    root = tmp_path / "runs"
    ref = listing.sort_runs(listing.filter_runs(listing.list_runs(root), ["error="]), "date")
    assert _names(ref) == "bacd"
    args = ("--filter", "error=", "--sort", "date")
    r = cli("runs", root, "--format", "csv", *args)
    assert r.exit_code == 0, r.stderr
    back = pd.read_csv(io.StringIO(r.stdout))
    assert list(back["path"]) == list(ref["path"]) and list(back["n_steps"]) == [8, 4, 4, 16]
    out = tmp_path / "picked.parquet"
    assert cli("runs", root, "--out-file", out, *args).exit_code == 0
    pd.testing.assert_frame_equal(pq.read_table(out).to_pandas(), ref)

    r = cli("runs", root, "--filter", "servo=compensated", "--sort", "walking", "--reverse")
    assert r.exit_code == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == f"2 of 5 runs under {root} match servo=compensated"
    b = lines[3].split()
    assert b[0] == "b-fast" and b[5:7] == ["1", "1"]  # walking 1, stable 1
    assert b[-2:] == ["2026-12-19", "21:10"]  # stored 23:10+02:00, shown in UTC
    c = lines[4].split()
    assert c[0] == "c-none" and c[5:7] == ["0", "0"] and c[-2:] == ["-", "-"]
    assert len(lines) == 5  # one line per run
    assert str(runs["e"]) not in r.stdout  # the unreadable run was filtered out

    r = cli("runs", root, "--filter", "servo=link", "--filter", "walking>0")
    assert r.exit_code == 0, r.stderr
    assert r.stdout.strip() == f"no runs under {root} match servo=link and walking>0 (of 5 runs)"
    r = cli("runs", root, "--filter", "servo=link", "--format", "csv")
    assert r.exit_code == 0 and r.stdout.strip() == ",".join(listing.LISTING_COLUMNS)


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (
            ["--filter", "walkng>0"],
            [
                "--filter 'walkng>0': unknown column 'walkng'; did you mean 'walking'?",
                "aliases: date=started, speed=speed_mps, best=best_speed_mps",
                "wall=wall_time_s, reward=best_reward",
            ],
        ),
        (["--sort", "sped"], ["--sort: unknown column 'sped'; did you mean 'speed' (speed_mps)?"]),
        (["--sort", "xyzzy"], ["unknown column 'xyzzy'", "the columns are path, kind,", "aliases"]),
        (["--filter", "walking"], ["--filter 'walking' is not COLUMN OP VALUE", "= != > >= <"]),
        (["--filter", ">0"], ["--filter '>0' is not COLUMN OP VALUE"]),
        (["--filter", "speed=fast"], ["--filter 'speed=fast': speed_mps is a number, 'fast'"]),
        (["--filter", "walking>"], ["walking is a number, '' is not"]),
        (["--filter", "speed=nan"], ["speed_mps is a number, 'nan' is not"]),
        (["--filter", "speed~0.05"], ["~ (contains) is for text columns; speed_mps is a number"]),
        (["--filter", "finished~t"], ["~ (contains) is for text columns; finished is a boolean"]),
        (["--filter", "finished>0"], ["finished is true or false: use = or !="]),
        (["--filter", "finished=maybe"], ["finished is true or false, not 'maybe'"]),
        (["--filter", "date>yesterday"], ["started is a date and time", "not 'yesterday'"]),
        (["--filter", "servo=paper", "--filter", "x=1"], ["--filter 'x=1': unknown column 'x'"]),
        # what the user typed is quoted as typed, even a word the messages turn into a flag
        (["--filter", "filter>1"], ["--filter 'filter>1': unknown column 'filter'"]),
        (["--filter", "fmt=csv"], ["--filter 'fmt=csv': unknown column 'fmt'"]),
    ],
)
def test_bad_sort_keys_and_filters_are_one_line_errors(sortable, tmp_path, cli, args, words):
    root, df = sortable
    out = tmp_path / "never.csv"
    r = cli("runs", root, *args, "--out-file", out)
    assert_one_line_error(r, *words)
    assert r.stdout == "" and not out.exists()
    with pytest.raises(UsageError):  # the library raises the same, naming its parameters
        if args[0] == "--sort":
            listing.sort_runs(df, args[1])
        else:
            listing.filter_runs(df, args[1::2])


def test_the_library_names_its_parameters_in_its_messages():
    empty = pd.DataFrame({c: pd.array([], dtype=t) for c, t in listing.LISTING_COLUMNS.items()})
    with pytest.raises(UsageError, match=r"^sort: unknown column 'sped'; did you mean 'speed'"):
        listing.sort_runs(empty, "sped")
    with pytest.raises(UsageError, match=r"^filter 'seeds=1': unknown column 'seeds'"):
        listing.filter_runs(empty, ["seeds=1"])
