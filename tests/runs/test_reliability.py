"""Reliability defects found by attacking the tool (issue 14), each with its regression test:
no process outlives a killed run, an outside worker kill does not change the science, every
input has a range, leftovers of a killed first write do not lock a directory, readers never
mix two versions of the store, outputs never follow symbolic links, and errors are one line.
"""

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
from support import TINY_RUN_TOML, store_run

from comanwalk import config as cfgmod
from comanwalk.errors import ComanwalkError, StoreError, UsageError
from comanwalk.figures.search import plot_run
from comanwalk.runs import learn as lm
from comanwalk.runs.farm import Farm
from comanwalk.runs.jobs import TrialJob
from comanwalk.runs.store import META_FILE, TRIALS_FILE, RunStore, atomic_write_bytes, read_trials

CLI = [sys.executable, "-m", "comanwalk"]


def record(i: int, step: float = 0.05, sway: float = 0.05, reward: float = 1500.0) -> dict:
    """A stored trial's own values (store_run fills the neutral rest)."""
    return {
        "step_size_m": step,
        "lateral_sway_m": sway,
        "fell": False,
        "status": "ok",
        "reward": reward,
        "max_swing_load_n": 0.0,
        "max_lateral_drift_m": 0.0,
        "max_yaw_rad": 0.0,
        "max_trunk_tilt_rad": 0.0,
        "fall_time_s": float("nan"),
        "saturation_fraction": 0.0,
        "min_cop_margin_m": 0.01,
        "max_foot_slip_m": 0.0,
        "sim_steps": 4000,
        "com_height_m": 0.51,
        "double_support_fraction": 0.35,
        "swing_height_m": 0.03,
    }


def run_cli(*args, cwd=None, timeout=300):
    return subprocess.run(
        [*CLI, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=timeout
    )


@pytest.fixture(scope="module")
def longer_run(tmp_path_factory):
    """The tiny run with 16 trials (long enough to be killed in the middle) and its
    uninterrupted store."""
    tmp = tmp_path_factory.mktemp("longer")
    path = tmp / "longer.toml"
    path.write_text(TINY_RUN_TOML.replace("trials = 4", "trials = 16"))
    reference = tmp / "reference"
    assert run_cli("learn", "--config", path, "--out", reference, "--quiet").returncode == 0
    return path, read_trials(reference)


def _start(toml, out):
    return subprocess.Popen(
        [*CLI, "learn", "--config", str(toml), "--out", str(out), "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_trials(proc, out, n, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / TRIALS_FILE).exists():
            try:
                if len(read_trials(out)) >= n:
                    return
            except StoreError:
                pass
        time.sleep(0.05)
    raise AssertionError(f"the run did not store {n} trials in time")


def _gone_within(pids, seconds):
    deadline = time.monotonic() + seconds
    alive = list(pids)
    while alive and time.monotonic() < deadline:
        alive = [
            p for p in alive if psutil.pid_exists(p) and psutil.Process(p).status() != "zombie"
        ]
        time.sleep(0.1)
    return alive


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_no_process_of_a_killed_run_remains_and_resume_is_exact(sig, longer_run, tmp_path):
    longer_toml, reference = longer_run
    out = tmp_path / "killed"
    proc = _start(longer_toml, out)
    try:
        _wait_for_trials(proc, out, 2)
        children = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
        assert len(children) >= 2  # the loky workers (and loky's helper)
        os.kill(proc.pid, sig)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    left = _gone_within(children, 10)
    assert left == [], f"processes of the killed run still alive: {left}"
    if sig == signal.SIGTERM:
        assert proc.returncode == 143
        lines = proc.stderr.read().strip().splitlines()
        assert len(lines) == 1 and "terminated (SIGTERM)" in lines[0] and "--resume" in lines[0]
    r = run_cli("learn", "--resume", "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    a, b = read_trials(out), reference
    cols = [c for c in a.columns if c != "wall_time_s"]
    assert a[cols].equals(b[cols])


# -- an outside kill of a worker ------------------------------------------------------------
def killable_trial(step_size_m, sway_m, speed_mps, cfg, seed=None):
    """Writes its pid to a file named by the sway and waits there until the file is gone
    (the test kills the worker meanwhile) — except on a second attempt, which returns."""
    marker = Path(os.environ["COMANWALK_TEST_DIR"]) / f"trial-{step_size_m:.3f}"
    done = marker.with_suffix(".attempted")
    if not done.exists():
        done.write_text("1")
        marker.write_text(str(os.getpid()))
        time.sleep(60)
    return {
        "status": "ok",
        "fell": False,
        "fall_reason": "",
        "speed_mps": speed_mps,
        "reward": 1500.0,
        "step_size_m": step_size_m,
        "lateral_sway_m": sway_m,
        "desired_speed_mps": speed_mps,
        "seed": seed,
        "wall_time_s": 0.0,
    }


def dying_trial(step_size_m, sway_m, speed_mps, cfg, seed=None):
    os._exit(13)


def test_an_outside_worker_kill_is_retried_and_a_trial_that_kills_twice_fails(
    tmp_path, monkeypatch
):
    monkeypatch.setenv("COMANWALK_TEST_DIR", str(tmp_path))
    cfg = cfgmod.Config()
    job = TrialJob(1, 0.05, 0.05, 0.05, 7)
    with Farm(cfg, workers=1, trial_fn=killable_trial, trial_timeout_s=120) as farm:
        result: list = []
        t = threading.Thread(target=lambda: result.extend(farm.run([job])))
        t.start()
        marker = tmp_path / "trial-0.050"
        deadline = time.monotonic() + 60
        while not marker.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        os.kill(int(marker.read_text()), signal.SIGKILL)  # from outside, while it runs alone
        t.join(120)
    assert result[0]["status"] == "ok" and result[0]["reward"] == 1500.0
    with Farm(cfg, workers=1, trial_fn=dying_trial) as farm:
        (rec,) = farm.run([job])
    assert rec["status"] == "failed" and "twice" in rec["error"]


# -- ranges and sizes -----------------------------------------------------------------------
@pytest.mark.parametrize(
    "args",
    [
        ["simulate", "--speed", "1e200", "--step-size", "0.1", "--sway", "0.06"],
        ["learn", "--speed", "1e200", "--out", "{out}"],
        ["learn", "--speed", "0.05", "--trials", "99999999999999999999", "--out", "{out}"],
        ["learn", "--speed", "0.05", "--workers", "1000", "--out", "{out}"],
        ["grid", "--speed", "1e200", "--out", "{out}"],
        ["grid", "--n-step", "100000", "--n-sway", "100000", "--out", "{out}"],
        ["compare", "--speed", "1e200", "--out", "{out}"],
        ["learn", "--sped", "0.05"],
        ["simulate", "--steps", "x"],
        ["grid", "--speed", "0.05"],
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(args, tmp_path):
    out = tmp_path / "out"
    r = run_cli(*[a.replace("{out}", str(out)) for a in args], timeout=120)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("comanwalk: error: "), r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_no_more_workers_than_a_generation_can_use(monkeypatch, tmp_path):
    seen = []

    class Recording(Farm):
        def __init__(self, cfg, **kw):
            seen.append(kw.get("workers"))
            super().__init__(cfg, **kw)

    monkeypatch.setattr(lm, "Farm", Recording)
    from test_farm import fake_trial  # a trial without physics

    cfg = cfgmod.with_overrides(
        cfgmod.Config(),
        {"run": {"trials": 4, "batch": 2, "workers": 8}, "rlpf": {"n_init": 2}},
    )
    lm.learn(cfg, tmp_path / "run", quiet=True, trial_fn=fake_trial)
    assert seen == [2]


# -- a kill during the very first run.json write ------------------------------------------
def test_a_directory_holding_only_a_killed_first_write_is_a_fresh_run(tmp_path):
    for resume in (False, True):
        d = tmp_path / f"d{int(resume)}"
        d.mkdir()
        (d / ".run.json.tmp-1").write_text("{")
        args = ["learn", "--config", tmp_path / "tiny.toml", "--out", d, "--quiet"]
        (tmp_path / "tiny.toml").write_text(TINY_RUN_TOML)
        r = run_cli(*args, *(["--resume"] if resume else []))
        assert r.returncode == 0, r.stderr
        assert len(read_trials(d)) == 4
        assert not (d / ".run.json.tmp-1").exists()


# -- readers and a writer -------------------------------------------------------------------
def test_a_reader_never_mixes_two_versions_of_the_store(tmp_path):
    """The writer alternates a store written before the added columns existed and a current
    one; a reader that opened the file twice saw the schema of one and the rows of the other."""
    cfg = cfgmod.Config()
    new = store_run(tmp_path / "new", cfg, [record(i) for i in range(3)])
    data_new = (new / TRIALS_FILE).read_bytes()
    import pyarrow as pa
    import pyarrow.parquet as pq

    from comanwalk.runs.columns import ADDED_COLUMNS

    table = pq.read_table(new / TRIALS_FILE)
    old = table.drop_columns(list(ADDED_COLUMNS))
    sink = pa.BufferOutputStream()
    pq.write_table(old, sink)
    data_old = sink.getvalue().to_pybytes()
    target = tmp_path / "run"
    target.mkdir()
    (target / META_FILE).write_text((new / META_FILE).read_text())
    atomic_write_bytes(target / TRIALS_FILE, data_new)
    stop = threading.Event()

    def writer():
        k = 0
        while not stop.is_set():
            atomic_write_bytes(target / TRIALS_FILE, data_old if k % 2 else data_new)
            k += 1

    t = threading.Thread(target=writer)
    t.start()
    try:
        for _ in range(300):
            df = read_trials(target)
            assert len(df) == 3
    finally:
        stop.set()
        t.join()


# -- outputs and symbolic links -------------------------------------------------------------
def test_figures_and_store_files_never_write_through_a_link(tmp_path):
    cfg = cfgmod.Config()
    recs = [record(i, step=0.01 * i, reward=1000.0 + 100 * i) for i in range(1, 5)]
    run = store_run(tmp_path / "run", cfg, recs)
    victim = tmp_path / "victim"
    victim.write_text("precious")
    (run / "reward_vs_trial.png").symlink_to(victim)
    (run / f".{TRIALS_FILE}.tmp-{os.getpid()}").symlink_to(victim)  # a planted temp name
    plot_run(run)
    atomic_write_bytes(run / TRIALS_FILE, (run / TRIALS_FILE).read_bytes())
    assert victim.read_text() == "precious"
    assert not (run / "reward_vs_trial.png").is_symlink()
    assert (run / "reward_vs_trial.png").read_bytes()[:4] == b"\x89PNG"


# -- one-line errors --------------------------------------------------------------------------
def test_errors_say_what_was_stored(tmp_path):
    (tmp_path / "f").write_text("")
    (tmp_path / "tiny.toml").write_text(TINY_RUN_TOML)
    r = run_cli("learn", "--config", tmp_path / "tiny.toml", "--out", tmp_path / "f" / "x")
    lines = r.stderr.strip().splitlines()
    assert r.returncode != 0 and len(lines) == 1, r.stderr
    assert "nothing was stored" in lines[0] and "--resume" not in lines[0]


def test_plot_refuses_a_store_with_a_duplicated_trial_before_writing(tmp_path):
    cfg = cfgmod.Config()
    run = store_run(tmp_path / "run", cfg, [record(i) for i in range(3)])
    import pandas as pd

    df = pd.read_parquet(run / TRIALS_FILE)
    df.loc[2, "trial"] = 2
    df.to_parquet(run / TRIALS_FILE)
    # The one run reader (comanwalk.runs.store.load_run) refuses it, before any figure.
    with pytest.raises(ComanwalkError, match="trial 2 2 times|trial numbers are not 1..3"):
        plot_run(run)
    assert not list(run.glob("*.png"))


def test_the_second_of_two_starts_is_told_the_first_is_running(tmp_path):
    cfg = cfgmod.with_overrides(
        cfgmod.Config(), {"run": {"trials": 4, "batch": 2}, "rlpf": {"n_init": 2}}
    )
    store = RunStore.create(tmp_path / "run", {"config": cfgmod.to_dict(cfg)})
    try:  # the first start holds the lock while it runs
        with pytest.raises(UsageError, match="being written by another comanwalk process"):
            lm.prepare(cfg, tmp_path / "run")
    finally:
        store.unlock()
    with pytest.raises(UsageError, match="is not empty; pass resume"):
        lm.prepare(cfg, tmp_path / "run")


def test_speed_term_does_not_overflow():
    from comanwalk.outcome.reward import RewardConfig, speed_term

    assert speed_term(0.0, 1e200) == 0.0
    assert speed_term(-1e300, 1e300, RewardConfig(c3_s2_per_m2=1e-3)) == 0.0
    assert speed_term(0.05, 0.05) == 1.0
    assert np.isclose(speed_term(0.0, 0.05), np.exp(-100 * 0.05**2))


@pytest.mark.parametrize(
    "args",
    [
        ["grid", "--speed", "0.05", "--n-step", "2", "--n-sway", "2"],
        ["compare", "--config", "{toml}", "--seeds", "1", "--methods", "rlpf"],
        ["sweep", "--config", "{toml}", "--speeds", "0.05"],
    ],
)
def test_an_unwritable_out_is_one_line_saying_nothing_was_stored(args, tmp_path):
    (tmp_path / "f").write_text("")  # --out under a file: no directory can be made there
    toml = tmp_path / "tiny.toml"
    toml.write_text(TINY_RUN_TOML)
    r = run_cli(*[a.replace("{toml}", str(toml)) for a in args], "--out", tmp_path / "f" / "x")
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("comanwalk: error")]
    assert r.returncode == 1 and len(errors) == 1, r.stderr
    assert "nothing was stored" in errors[0] and "Traceback" not in r.stderr


@pytest.mark.slow
def test_a_kill_9_while_the_pool_starts_leaves_no_worker(tmp_path):
    """kill -9 of learn while its loky workers are still starting (found by the second
    attack: each worker then read os.getppid() after its parent had gone and watched pid 1
    for ever). The workers are given their parent's pid and exit within seconds."""
    toml = tmp_path / "tiny.toml"
    toml.write_text(TINY_RUN_TOML)
    proc = subprocess.Popen(
        [*CLI, "learn", "--config", str(toml), "--out", str(tmp_path / "run"), "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    children = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(children) < 2:
            children = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
            time.sleep(0.01)
        assert len(children) >= 2, "the pool did not start"
        os.kill(proc.pid, signal.SIGKILL)  # the workers are still importing comanwalk
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    left = _gone_within(children, 15)
    for pid in left:  # never leave them to the next test
        with contextlib.suppress(psutil.Error):
            psutil.Process(pid).kill()
    assert left == [], f"workers of the killed run still alive: {left}"
