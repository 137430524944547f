"""Tests of comanwalk.runs.learn: end to end, determinism across workers and backends, kill -9 and
resume, failing trials, usage errors, the experiment files.

Trials here are shortened (1 step, short holds, 0.5 ms physics step: ~0.3 s each) and runs
are small (8 trials, L = 4, B = 2: four generations).
"""

from __future__ import annotations

import io
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import typer
from support import SHORT_TRIAL_TOML, invoke, trial_row

from comanwalk import config as cfgmod
from comanwalk.cli.runs import rerun_to_continue
from comanwalk.errors import StoreError
from comanwalk.outcome import criteria
from comanwalk.outcome.reward import reward
from comanwalk.runs import learn as lm
from comanwalk.runs.columns import COLUMNS, TIMING_COLUMNS
from comanwalk.runs.jobs import trial_seed
from comanwalk.runs.loop import replay
from comanwalk.runs.store import META_FILE, TRIALS_FILE, read_trials
from comanwalk.runs.trial import run_trial

REPO = Path(__file__).resolve().parents[2]

SHORT_TOML = (
    """\
[run]
speed_mps = 0.05
trials = 8
seed = 3
batch = 2
workers = 2

[rlpf]
n_init = 4

"""
    + SHORT_TRIAL_TOML
)


def cli(*args: str):
    return invoke("learn", *args)


def without_timing(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=list(TIMING_COLUMNS))


def assert_same_trials(a: pd.DataFrame, b: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(without_timing(a), without_timing(b), check_exact=True)


@pytest.fixture(scope="module")
def short_toml(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cfg") / "short.toml"
    path.write_text(SHORT_TOML)
    return path


@pytest.fixture(scope="module")
def short_cfg(short_toml) -> cfgmod.Config:
    return cfgmod.load(short_toml)


@pytest.fixture(scope="module")
def reference(short_cfg, tmp_path_factory):
    """An uninterrupted 2-worker run of the short configuration."""
    out = tmp_path_factory.mktemp("ref") / "run"
    buf = io.StringIO()
    res = lm.learn(short_cfg, out, progress=buf)
    return res, buf.getvalue()


# ----------------------------------------------------------------------------- end to end


def test_short_learn_stores_what_rlpf_was_told(reference, short_cfg):
    res, progress = reference
    df = read_trials(res.directory)
    assert res.finished and res.new_trials == 8
    assert list(df.columns) == list(COLUMNS)
    assert df["trial"].tolist() == list(range(1, 9))
    assert df["generation"].tolist() == [1, 1, 2, 2, 3, 3, 4, 4]
    assert set(df["status"]) <= {"ok", "infeasible"}

    # Replaying the stored θ and rewards rebuilds the optimizer's history exactly.
    opt = lm.make_optimizer(short_cfg)
    for _, g in df.groupby("generation"):
        th = opt.ask(len(g))
        np.testing.assert_array_equal(th, g[["step_size_m", "lateral_sway_m"]].to_numpy())
        opt.tell(th, g["reward"].to_numpy())
    hist = opt.history
    assert [h.trial for h in hist] == df["trial"].tolist()
    assert [h.generation for h in hist] == df["generation"].tolist()
    assert [h.reward for h in hist] == df["reward"].tolist()
    assert [h.parent for h in hist] == [None if pd.isna(p) else int(p) for p in df["parent"]]
    assert [h.noise for h in hist] == [None if np.isnan(x) else x for x in df["noise"]]
    assert df["parent"].isna().tolist() == [True] * 4 + [False] * 4
    assert df["noise"].iloc[4] == short_cfg.rlpf.noise0

    # Each stored reward is eq. (4) of that row's record; seeds come from the run seed.
    for _, r in df.iterrows():
        ok = r["status"] == "ok"
        v = r["speed_mps"] if ok else 0.0
        assert r["reward"] == reward(bool(r["fell"]) or not ok, v, 0.05, short_cfg.reward)
        assert r["seed"] == trial_seed(3, int(r["trial"]))
        assert r["desired_speed_mps"] == 0.05

    # A stored row is the trial's record: re-simulating trial 5 in this process reproduces it.
    r5 = df.iloc[4]
    rec = run_trial(r5["step_size_m"], r5["lateral_sway_m"], 0.05, short_cfg, seed=int(r5["seed"]))
    for col in ("reward", "speed_mps", "distance_m", "energy_j", "sim_time_s", "sim_steps"):
        assert rec[col] == r5[col], col

    meta = json.loads((res.directory / META_FILE).read_text())
    assert meta["config"] == json.loads(json.dumps(cfgmod.to_dict(short_cfg)))
    assert meta["seed"] == 3 and meta["progress"] == {
        "trials_done": 8,
        "generations_done": 4,
        "finished": True,
    }
    assert {"numpy", "pybullet", "pandas", "pyarrow", "comanwalk"} <= set(meta["versions"])
    assert "started" in meta and "git" in meta

    assert "8/8 trials" in progress and "trials/min" in progress and "stable" in progress
    flat = " ".join(res.summary.split())  # the summary is wrapped at 80 columns
    assert "best gait: trial" in flat and "clusters of stable gaits:" in flat


def test_the_end_of_a_run_summary_json_wall_time_and_walking_count(reference, short_cfg):
    res, _ = reference
    flat = " ".join(res.summary.split())  # the summary is wrapped at 80 columns
    df = read_trials(res.directory)
    record = json.loads((res.directory / lm.SUMMARY_FILE).read_text())
    assert res.summary_path == res.directory / lm.SUMMARY_FILE
    kinds = criteria.outcomes(df)
    walking = criteria.walking_mask(df)
    assert record["trials"] == 8 and record["budget"] == 8 and record["finished"]
    assert record["outcomes"] == {k: int((kinds == k).sum()) for k in criteria.OUTCOMES}
    assert sum(record["outcomes"].values()) == 8
    assert record["walking"] == int(walking.sum())
    assert record["stable"] == int(criteria.stable_mask(df).sum())
    assert record["best"]["trial"] == int(df["trial"].iloc[int(df["reward"].to_numpy().argmax())])
    if walking.any():  # the walking gait closest to V_d, and its step within the walking range
        err = (df["speed_mps"] - 0.05).abs().where(walking)
        assert record["best_walking"]["trial"] == int(df["trial"][err.idxmin()])
        lo, hi = record["walking_step_range_m"]
        assert lo <= record["best_walking"]["step_size_m"] <= hi
    else:
        assert record["best_walking"] is None and "none of the trials walks" in flat
    # The run's wall time is the sum of its generations' and is said in the summary.
    meta = json.loads((res.directory / META_FILE).read_text())
    assert 0 < meta["wall_time_s"] == record["wall_time_s"]
    assert meta["wall_time_s"] >= df.groupby("generation")["wall_time_s"].max().sum() * 0.99
    assert f"{record['walking']} walking" in flat and " generations in " in flat
    assert res.directory.name == "run"


COMPENSATED = REPO / "results" / "beyond" / "compensated" / "v0.05-seed1"


def test_the_summary_wraps_at_80_columns_only_at_spaces(monkeypatch):
    """The committed compensated run (ten clusters, a long directory line): no line over 80
    columns, and the words are those of the unwrapped summary, in order (no word, number or
    'number unit' pair is cut)."""
    from comanwalk.runs.store import load_run

    run = load_run(COMPENSATED)
    text = lm.summary(run.trials, run.config, COMPENSATED, run.meta)
    lines = text.splitlines()
    assert max(len(ln) for ln in lines) <= lm.SUMMARY_WIDTH == 80
    monkeypatch.setattr(lm, "SUMMARY_WIDTH", 10_000)
    whole = lm.summary(run.trials, run.config, COMPENSATED, run.meta)
    assert len(whole.splitlines()) == 16 < len(lines)  # it was wrapped ...
    assert text.split() == whole.split()  # ... at spaces only
    # A continuation is indented past its line; a quantity stays on one line.
    for ln in lines:
        if ln.startswith("    ") and not ln.startswith("      "):  # a top-level continuation
            assert ln[4] != " "
    for quantity in ("speed 0.0470 m/s", "(|V - V_d| = 0.0030 m/s)", "V_d = 0.05 m/s"):
        assert any(quantity in ln for ln in lines), quantity


def test_the_summary_writes_metres_to_a_tenth_of_a_millimetre_and_no_negative_zero(
    short_config,
):
    from support import trial_row

    # A best gait that drifted back by 20 um/s, a cluster of two.
    rows = [
        trial_row(1, speed_mps=-0.00002, step_size_m=0.0064812, lateral_sway_m=0.0793812),
        trial_row(2, speed_mps=0.0003, step_size_m=0.0071, lateral_sway_m=0.08, reward=1500.0),
    ]
    text = lm.summary(pd.DataFrame(rows), short_config)
    flat = " ".join(text.split())
    assert "step size 0.0065 m, lateral sway 0.0794 m, speed 0.0000 m/s" in flat
    assert "speed 0.0003 m/s (|V - V_d| = 0.0497 m/s)" in flat  # the closest walking gait
    assert "step_size_m 0.0065-0.0071 (mean 0.0068)" in flat  # 4 decimals, not 0.006481
    assert re.search(r"\d\.\d{5,}", text) is None  # never more than 4 decimals
    assert re.search(r"-0\.0+\b", text) is None  # never a negative zero
    # The one helper: sign kept for a real negative, dropped when it rounds to zero.
    assert [lm.summary_number(v) for v in (-0.04, -0.00004, 0.0123456, -0.0)] == [
        "-0.0400",
        "0.0000",
        "0.0123",
        "0.0000",
    ]
    assert lm.summary_number(-0.04, ".1f") == "0.0" and lm.summary_number(-0.4, ".4g") == "-0.4"


def test_learn_command_ends_with_figures_and_the_next_commands(short_toml, tmp_path):
    out = tmp_path / "run"
    r = cli("--config", short_toml, "--out", out, "--trials", 4, "--init", 2, "--quiet")
    assert r.exit_code == 0, r.stderr
    names = {"reward_vs_trial.png", "reward_landscape.png", "speed_vs_step.png", "summary.json"}
    assert names <= {p.name for p in out.iterdir()}
    lines = r.stdout.rstrip().splitlines()
    trial = json.loads((out / "summary.json").read_text())
    shown = (trial["best_walking"] or trial["best"])["trial"]
    commands = [f"comanwalk plot {out}", f"comanwalk report {out} --html",
                f"comanwalk snapshots {out} --trial {shown}"]  # fmt: skip
    assert lines[-4:] == ["next:", *(f"  {c}" for c in commands)]


def test_the_next_commands_go_one_a_line_within_80_columns():
    trials = pd.DataFrame([trial_row(1, reward=1500.0), trial_row(2, reward=2000.0)])
    lines = lm.next_steps("results/run-7", trials, cfgmod.Config()).splitlines()
    assert lines == ["next:", "  comanwalk plot results/run-7",
                     "  comanwalk report results/run-7 --html",
                     "  comanwalk snapshots results/run-7 --trial 1"]  # fmt: skip
    assert max(map(len, lines)) <= 80


def test_default_run_directory_names_speed_and_seed(short_cfg, tmp_path):
    d = lm.default_out_dir(short_cfg, tmp_path)
    assert d.parent == tmp_path and d.name.startswith("v0.05-seed3-")


def test_one_worker_stores_the_same_trials_as_two(reference, short_cfg, tmp_path):
    one = cfgmod.with_overrides(short_cfg, {"run": {"workers": 1}})
    res = lm.learn(one, tmp_path / "w1", quiet=True)
    assert_same_trials(read_trials(res.directory), read_trials(reference[0].directory))


def test_kill_9_then_resume_equals_the_uninterrupted_run(reference, short_toml, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "comanwalk", "learn", "--config", short_toml, "--out", out]
    proc = subprocess.Popen(
        [str(c) for c in cmd],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: the loky workers die with it
    )
    stored = 0
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and proc.poll() is None:
            path = out / TRIALS_FILE
            if path.exists():
                stored = pq.read_metadata(path).num_rows
                if stored >= 2:
                    break
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert 2 <= stored < 8, f"kill came too late ({stored} trials stored)"
    partial = read_trials(out)
    assert len(partial) % 2 == 0  # whole generations only

    # The out dir is not empty: a new run there is refused, and nothing changes.
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    r = cli("--config", short_toml, "--out", out)
    assert r.exit_code == 2 and "not empty" in r.stderr
    # Resuming with another non-execution setting is refused, too.
    r = cli("--resume", "--out", out, "--seed", 4)
    assert r.exit_code == 2 and "--seed = 3, now 4" in r.stderr and len(r.stderr.splitlines()) == 1
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before

    # Resume with other execution flags only (one worker): equal to the uninterrupted run.
    r = cli("--resume", "--out", out, "--workers", 1, "--quiet")
    assert r.exit_code == 0, r.stderr
    assert r.stderr == "" and "best gait" in r.stdout
    assert_same_trials(read_trials(out), read_trials(reference[0].directory))
    meta = json.loads((out / META_FILE).read_text())
    assert [s["trials_before"] for s in meta["sessions"]] == [0, len(partial)]
    assert meta["sessions"][1]["workers"] == 1

    # Resuming the finished run prints the summary, exits 0 and changes nothing.
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir()}
    r = cli("--resume", "--out", out)
    assert r.exit_code == 0 and "8/8 trials" in r.stdout and "clusters of stable gaits" in r.stdout
    assert {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir()} == before


def test_resume_refuses_a_store_from_another_code_version(reference, tmp_path):
    src = reference[0].directory
    out = tmp_path / "tampered"
    out.mkdir()
    for f in src.iterdir():
        (out / f.name).write_bytes(f.read_bytes())
    df = pd.read_parquet(out / TRIALS_FILE)
    df = df.iloc[:4].copy()
    df.loc[3, "lateral_sway_m"] += 1e-9  # not what this code asks for trial 4
    df.to_parquet(out / TRIALS_FILE)
    before = (out / TRIALS_FILE).read_bytes()
    r = cli("--resume", "--out", out)
    assert r.exit_code == 2 and "replay" in r.stderr and "trial 4" in r.stderr
    assert len(r.stderr.splitlines()) == 1
    assert (out / TRIALS_FILE).read_bytes() == before

    (out / TRIALS_FILE).write_bytes(before[: len(before) // 2])  # torn: not by us, but refused
    r = cli("--resume", "--out", out)
    assert r.exit_code == 2 and "corrupt" in r.stderr


# ----------------------------------------------------------------------------- failures

FAIL_SEED = 5
RAISES, HANGS, DIES = (trial_seed(FAIL_SEED, n) for n in (2, 5, 7))


def flaky_trial(step_size_m, sway_m, speed_mps, cfg, seed=None):
    """A cheap trial (no simulation) that raises, hangs or kills its worker for some trials."""
    if seed == RAISES:
        raise RuntimeError("simulated crash in trial 2")
    if seed == HANGS:
        time.sleep(120)
    if seed == DIES:
        os._exit(3)
    v = speed_mps * (1.0 - abs(step_size_m - 0.07) * 5)
    fell = sway_m < 0.0226
    return {
        "status": "ok",
        "fell": fell,
        "fall_reason": "ZMP outside the foot" if fell else "",
        "speed_mps": v,
        "reward": reward(fell, v, speed_mps, cfg.reward),
        "distance_m": v * 4,
        "sim_time_s": 4.0,
        "wall_time_s": 0.0,
    }


def test_raising_hanging_and_dying_trials_are_rows_and_the_run_completes(tmp_path):
    cfg = cfgmod.with_overrides(
        cfgmod.Config(),
        {
            "run": {"trials": 8, "seed": FAIL_SEED, "batch": 2, "workers": 2},
            "rlpf": {"n_init": 4},
        },
    )
    t0 = time.monotonic()
    plan = lm.prepare(cfg, tmp_path / "run")
    plan.cfg = cfgmod.with_overrides(cfg, {"run": {"trial_timeout_s": 3.0}})
    res = lm.execute(plan, trial_fn=flaky_trial, quiet=True)
    assert time.monotonic() - t0 < 60
    df = read_trials(res.directory)
    assert len(df) == 8
    fallen = reward(True, 0.0, cfg.run.speed_mps, cfg.reward)
    by = df.set_index("trial")
    assert by.loc[2, "status"] == "failed" and "simulated crash in trial 2" in by.loc[2, "error"]
    assert by.loc[5, "status"] == "timeout" and "watchdog" in by.loc[5, "error"]
    assert by.loc[7, "status"] == "failed" and "worker process died" in by.loc[7, "error"]
    for t in (2, 5, 7):
        assert by.loc[t, "fell"] and by.loc[t, "speed_mps"] == 0.0
        assert by.loc[t, "reward"] == fallen
    others = [t for t in range(1, 9) if t not in (2, 5, 7)]
    assert (by.loc[others, "status"] == "ok").all() and (by.loc[others, "error"] == "").all()
    # The failed rows were told to RLPF like any other: the store replays.
    opt = lm.make_optimizer(cfg)
    replay(opt, df, cfg)
    assert [h.reward for h in opt.history] == df["reward"].tolist()


# ----------------------------------------------------------------------------- usage errors


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--speed", "0"], "--speed"),
        (["--speed", "-0.1"], "--speed"),
        (["--speed", "nan"], "--speed"),
        (["--speed", "inf"], "--speed"),
        ([], "--speed is required"),
        (["--speed", "0.05", "--trials", "3", "--init", "4"], "--trials"),
        (["--speed", "0.05", "--workers", "0"], "--workers"),
        (["--speed", "0.05", "--batch", "0"], "--batch"),
        (["--speed", "0.05", "--seed", "-1"], "--seed"),
        (["--speed", "0.05", "--backend", "spark"], "--backend"),
        (["--speed", "0.05", "--backend", "dask"], "--scheduler"),
        (["--speed", "0.05", "--scheduler", "tcp://127.0.0.1:8786"], "--backend dask"),
        (["--speed", "0.05", "--backend", "dask", "--scheduler", "nonsense"], "scheduler"),
        (["--speed", "0.05", "--trial-timeout", "0"], "--trial-timeout"),
        (["--speed", "0.05", "--config", "missing.toml"], "does not exist"),
        (["--speed", "0.05", "--config", "bad.toml"], "not valid TOML"),
        (["--speed", "0.05", "--config", "typo.toml"], "unknown setting"),
        (["--speed", "0.05", "--out", "full"], "not empty"),
        (["--resume"], "--out"),
        (["--resume", "--out", "full"], "no comanwalk run"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(args, needle, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.toml").write_text("[run\nspeed_mps = ")
    (tmp_path / "typo.toml").write_text("[run]\nspeeed_mps = 0.1\n")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "notes.txt").write_text("keep me")
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    r = cli(*args, "--quiet")
    assert r.exit_code == 2, r.output
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("comanwalk: error:"), r.stderr
    assert needle in lines[0]
    assert "Traceback" not in r.output
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before  # nothing created or changed


def test_unreachable_scheduler_is_a_usage_error(tmp_path):
    t0 = time.monotonic()
    r = cli(
        "--speed",
        "0.05",
        "--backend",
        "dask",
        "--scheduler",
        f"tcp://127.0.0.1:{_free_port()}",
        "--out",
        tmp_path / "run",
    )
    assert r.exit_code == 2 and "cannot reach the Dask scheduler" in r.stderr
    assert len(r.stderr.splitlines()) == 1
    assert not (tmp_path / "run").exists()
    assert time.monotonic() - t0 < 15


# ----------------------------------------------------------------------------- dask


def test_dask_local_cluster_runs_the_same_trials_as_loky(reference, short_toml, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2,
        processes=True,
        threads_per_worker=1,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        out = tmp_path / "dask"
        r = cli(
            "--config",
            short_toml,
            "--backend",
            "dask",
            "--scheduler",
            cluster.scheduler_address,
            "--out",
            out,
            "--quiet",
        )
    assert r.exit_code == 0, r.stderr
    assert_same_trials(read_trials(out), read_trials(reference[0].directory))
    meta = json.loads((out / META_FILE).read_text())
    assert meta["config"]["run"]["backend"] == "dask"


def test_python_m_comanwalk_learn_is_registered():
    from comanwalk import cli as climod

    names = [c.name or c.callback.__name__ for c in climod.app.registered_commands]
    assert "learn" in names
    r = subprocess.run(
        [sys.executable, "-m", "comanwalk", "learn", "--speed", "0", "--quiet"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=60,
    )
    assert r.returncode == 2 and "--speed" in r.stderr.splitlines()[-1]


@pytest.mark.parametrize(
    ("exc", "code", "words"),
    [
        (KeyboardInterrupt(), 130, "interrupted; rerun the same command"),
        (StoreError("trials.parquet is corrupt"), 1, "trials.parquet is corrupt; the finished"),
        (OSError("disk full"), 1, "disk full; the finished generations are stored"),
    ],
)
def test_rerun_to_continue_exits_with_one_line(exc, code, words, capsys):
    """compare and sweep end a stopped job this way: exit code and one stderr line."""
    with pytest.raises(typer.Exit) as info, rerun_to_continue():
        raise exc
    assert info.value.exit_code == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]
    # A usage error (already an Exit) passes through untouched.
    with pytest.raises(typer.Exit) as info, rerun_to_continue():
        raise typer.Exit(2)
    assert info.value.exit_code == 2


def test_the_run_utilities_load_no_typer_and_no_matplotlib():
    code = (
        "import sys, comanwalk.runs.learn, comanwalk.runs.compare, comanwalk.runs.sweep, "
        "comanwalk.runs.grid, comanwalk.runs.gait_map; "
        "print([m for m in ('typer', 'matplotlib') if m in sys.modules])"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stderr


@pytest.mark.parametrize(
    ("over", "keys"),
    [
        ({"run": {"trials": 3}, "rlpf": {"n_init": 4}}, ("run.trials (3)", "rlpf.n_init (4)")),
        ({"run": {"batch": 5}, "rlpf": {"n_init": 4}}, ("run.batch (5)", "rlpf.n_init (4)")),
        ({"run": {"backend": "dask"}}, ("run.backend dask", "run.scheduler")),
    ],
)
def test_settings_that_cannot_run_together_name_their_keys(over, keys, tmp_path):
    """The library names configuration keys; the command line shows its flags instead."""
    cfg = cfgmod.with_overrides(cfgmod.Config(), over)
    with pytest.raises(cfgmod.ConfigError) as info:
        lm.prepare(cfg, tmp_path / "run")
    assert all(k in str(info.value) for k in keys) and "--" not in str(info.value)
    assert not (tmp_path / "run").exists()
