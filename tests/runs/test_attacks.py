"""Defects of the second attack on the store and the CLI (issue 25), each kept as a case that
fails before its fix: bounded in time, only this test's own processes, everything under a
temporary directory."""

import io
import json

import pyarrow.parquet as pq
import pytest
from support import short

from comanwalk import config as cfgmod
from comanwalk.errors import StoreError, UsageError
from comanwalk.runs import learn as lm
from comanwalk.runs.grid import run_grid
from comanwalk.runs.store import CONFIG_KEY, META_FILE, TRIALS_FILE, trials_config


def _tiny(**over):
    return cfgmod.from_dict(
        short(
            {
                "run": {"trials": 4, "seed": 0, "batch": 2, "workers": 1, **over},
                "rlpf": {"n_init": 2, "max_particles": 4},
            }
        )
    )


def _edit(path, dotted, value):
    meta = json.loads((path / META_FILE).read_text())
    node = meta["config"]
    *parents, last = dotted.split(".")
    for k in parents:
        node = node[k]
    node[last] = value
    (path / META_FILE).write_text(json.dumps(meta))


@pytest.mark.parametrize(
    ("dotted", "value"),
    [("sim.timestep_s", 0.00025), ("sim.actuators.servo", "link"), ("reward.c1", 10.0)],
)
def test_resume_refuses_a_run_json_edited_after_its_trials_were_made(tmp_path, dotted, value):
    """Defect 2: the trials file records the configuration its rows were made with; a
    ``--resume`` of a run whose run.json was edited since is refused, naming the key, and
    writes nothing."""
    cfg = _tiny()
    out = tmp_path / "run"
    lm.learn(cfgmod.with_overrides(cfg, {"run": {"trials": 2}}), out, progress=io.StringIO())
    made = trials_config(out)
    assert made == json.loads(
        json.dumps(cfgmod.to_dict(cfgmod.with_overrides(cfg, {"run": {"trials": 2}})))
    )
    _edit(out, dotted, value)
    before = {f: (out / f).read_bytes() for f in (TRIALS_FILE, META_FILE)}
    edited = cfgmod.from_stored(json.loads((out / META_FILE).read_text())["config"])
    with pytest.raises(StoreError, match=f"was edited after its trials were made: {dotted} is"):
        lm.learn(edited, out, resume=True, progress=io.StringIO())
    assert {f: (out / f).read_bytes() for f in before} == before


def test_a_resume_may_change_what_execution_settings_allow_and_keeps_the_fingerprint(tmp_path):
    """Changing the worker count between sessions is not an edit of the experiment; the
    resumed rows record the configuration again."""
    cfg = _tiny()
    out = tmp_path / "run"
    lm.learn(cfg, out, progress=io.StringIO())
    _edit(out, "run.workers", 2)
    more = cfgmod.from_stored(json.loads((out / META_FILE).read_text())["config"])
    res = lm.learn(more, out, resume=True, progress=io.StringIO())
    assert len(res.trials) == 4
    assert CONFIG_KEY in (pq.read_schema(out / TRIALS_FILE).metadata or {})


def test_a_grid_resume_refuses_an_edited_run_json(tmp_path):
    cfg = _tiny()
    out = tmp_path / "grid"
    run_grid(cfg, out, 2, 1, limit=1, progress=None)
    _edit(out, "sim.settle_s", 0.2)
    edited = cfgmod.from_stored(json.loads((out / META_FILE).read_text())["config"])
    with pytest.raises(
        StoreError, match="sim.settle_s is 0.2 there but the trials were made with 0.1"
    ):
        run_grid(edited, out, 2, 1, resume=True, progress=None)
    assert pq.read_table(out / TRIALS_FILE).num_rows == 1  # nothing was added


def _stored(tmp_path):
    from comanwalk.runs.store import RunStore

    d = tmp_path / "ok"
    RunStore.create(d, {"config": cfgmod.to_dict(_tiny())}).unlock()
    return d


@pytest.mark.parametrize("name", [META_FILE, TRIALS_FILE])
@pytest.mark.parametrize("kind", ["dev-zero", "fifo", "huge"])
def test_a_store_file_that_is_not_a_regular_file_is_one_unreadable_row(tmp_path, name, kind):
    """Defect 4: run.json or trials.parquet linked to /dev/zero, made a FIFO, or far larger
    than any store: ``runs`` lists the run as unreadable at once (no read of gigabytes, no
    wait on the FIFO), beside a good run, and ``report`` says why in one line."""
    import os

    from typer.testing import CliRunner

    from comanwalk.cli import app
    from comanwalk.runs.listing import list_runs
    from comanwalk.runs.store import MAX_META_BYTES, MAX_TRIALS_BYTES, load_run

    good = _stored(tmp_path)
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in (META_FILE, TRIALS_FILE):
        (bad / f).write_bytes((good / f).read_bytes())
    (bad / name).unlink()
    if kind == "dev-zero":
        (bad / name).symlink_to("/dev/zero")
    elif kind == "fifo":
        os.mkfifo(bad / name)
    else:
        with open(bad / name, "wb") as fh:  # sparse: no disk used
            fh.truncate((MAX_META_BYTES if name == META_FILE else MAX_TRIALS_BYTES) + 1)
    df = list_runs(tmp_path)
    rows = {r["path"]: r for r in df.to_dict("records")}
    assert rows[str(good)]["error"] == ""
    why = "bytes, more than" if kind == "huge" else "is not a regular file"
    assert why in rows[str(bad)]["error"]
    with pytest.raises(StoreError, match="not a regular file|more than a comanwalk store holds"):
        load_run(bad)
    r = CliRunner().invoke(app, ["report", str(bad)])
    assert r.exit_code != 0 and len(r.output.strip().splitlines()) == 1, r.output


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["TERM", "INT", "TERM+INT"])
def test_a_command_stops_promptly_on_a_signal_in_the_middle_of_a_long_plan(tmp_path, sig):
    """Defect 7: a plan whose preview control runs for many seconds in compiled code
    (dt_s = 0.1 ms, a 10 s preview: ~13 s in one kernel) stops within 2 s of SIGTERM or
    SIGINT with the interrupt's exit code, where it used to run the kernel to its end; and
    (defect 11) a SIGINT that follows a SIGTERM does not turn the termination into an
    interrupt: the first signal names it (exit 143)."""
    import signal
    import subprocess
    import sys
    import time

    cmd = [sys.executable, "-m", "comanwalk", "simulate", "--step-size", "0.05", "--sway",
           "0.06", "--speed", "0.05", "--set", "gait.pattern.dt_s=1e-4", "--set",
           "gait.pattern.preview_time_s=10"]  # fmt: skip

    def default_signals():  # a job started in the background inherits SIGINT ignored
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)

    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path,
        preexec_fn=default_signals,
    )  # fmt: skip
    try:
        # Wait for the child's own CPU time rather than the clock: on a loaded machine its
        # start-up (imports, the kernels' cache) takes longer; by 5 CPU-seconds it is in the
        # ~13 s preview kernel.
        import psutil

        child, deadline = psutil.Process(proc.pid), time.monotonic() + 120
        while time.monotonic() < deadline:
            t = child.cpu_times()
            if t.user + t.system >= 5.0:
                break
            time.sleep(0.1)
        assert proc.poll() is None, proc.communicate()
        t0 = time.monotonic()
        for name in sig.split("+"):
            proc.send_signal(getattr(signal, f"SIG{name}"))
            time.sleep(0.02)
        rc = proc.wait(timeout=30)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = proc.stderr.read().decode()
    assert took < 2.0, (took, err)
    assert rc == (130 if sig == "INT" else 143), (rc, err)


# --------------------------------------------------------------------- the Optuna mirror
@pytest.mark.parametrize(
    ("url", "secret"),
    [
        ("postgresql://u:s3cret@host:notaport/db", "s3cret"),
        ("postgres//admin:Hunter2@db/x", "Hunter2"),
    ],
)
def test_a_malformed_storage_url_is_one_line_that_hides_the_password(url, secret):
    """Defect 8: a URL that does not parse is refused in one line, and no message shows its
    password, parsed or not."""
    from typer.testing import CliRunner

    from comanwalk.cli import app
    from comanwalk.errors import UsageError
    from comanwalk.runs.optuna_mirror import check_storage, masked

    pytest.importorskip("optuna")
    with pytest.raises(UsageError) as info:
        check_storage(url)
    assert secret not in str(info.value) and "\n" not in str(info.value)
    assert secret not in masked(url) and masked(url).count("***") == 1
    r = CliRunner().invoke(
        app, ["learn", "--optuna-storage", url, "--out", "unused", "--trials", "2"]
    )
    assert r.exit_code == 2 and secret not in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1, r.output


def test_a_locked_database_never_holds_up_the_run_and_catches_up(tmp_path):
    """Defect 9: with the study's database locked by another program, handing a generation
    to the mirror returns at once (the writes wait in their own thread, each failure warned
    as it happens); once the lock is gone the queued trials reach the study."""
    import sqlite3
    import time

    optuna = pytest.importorskip("optuna")
    from support import store_run

    from comanwalk.runs.optuna_mirror import MirrorThread, OptunaMirror
    from comanwalk.runs.store import load_run

    cfg = cfgmod.Config()
    recs = [
        dict(step_size_m=0.01 * i, lateral_sway_m=0.05, reward=float(i), fell=False, status="ok")
        for i in range(1, 5)
    ]
    run_dir = store_run(tmp_path / "v0.05-lock", cfg, recs)
    run = load_run(run_dir)
    db = tmp_path / "optuna.db"
    told = []
    mirror = OptunaMirror(f"sqlite:///{db}", run.config, run_dir, emit_warnings=False)
    mirror.emit_to(told.append)
    feed = MirrorThread(mirror)
    feed.submit(run.trials.head(1))
    time.sleep(1.0)
    holder = sqlite3.connect(db, isolation_level=None)
    holder.execute("BEGIN EXCLUSIVE")
    t0 = time.monotonic()
    feed.submit(run.trials.iloc[1:3])
    assert time.monotonic() - t0 < 0.1  # the run goes on
    deadline = time.monotonic() + 30
    while not told and time.monotonic() < deadline:
        time.sleep(0.1)
    assert told and "database is locked" in told[0]  # said while the run goes on
    holder.execute("COMMIT")
    holder.close()
    feed.submit(run.trials.iloc[3:])
    feed.close(60.0)
    study = optuna.load_study(study_name="v0.05-lock", storage=f"sqlite:///{db}")
    assert sorted(t.user_attrs["comanwalk_trial"] for t in study.trials) == [1, 2, 3, 4]


@pytest.mark.slow
def test_two_first_uses_of_one_new_sqlite_file_both_open_it(tmp_path):
    """Defect 10: two processes that open the same new SQLite file at the same moment both
    get their study (the loser of the schema race tries again), three times over."""
    import subprocess
    import sys
    import time

    pytest.importorskip("optuna")
    # Each process imports everything, says it is ready and waits for the word go: both then
    # open the file within a millisecond of each other, however long the imports took.
    code = (
        "import sys, time\n"
        "from comanwalk import config\n"
        "from comanwalk.runs.optuna_mirror import OptunaMirror\n"
        "from pathlib import Path\n"
        "Path(sys.argv[3]).touch()\n"
        "while not Path(sys.argv[4]).exists(): time.sleep(0.001)\n"
        "m = OptunaMirror(sys.argv[1], config.Config(), Path(sys.argv[2]), emit_warnings=False)\n"
        "print('ok' if m.enabled else 'disabled: ' + str(m.open_error))\n"
    )
    for round_ in range(3):
        url = f"sqlite:///{tmp_path / f'race{round_}.db'}"
        ready = [tmp_path / f"ready{round_}-{i}" for i in range(2)]
        go = tmp_path / f"go{round_}"
        procs = [
            subprocess.Popen(
                [
                    sys.executable,
                    "-c",
                    code,
                    url,
                    str(tmp_path / f"run{i}"),
                    str(ready[i]),
                    str(go),
                ],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )  # fmt: skip
            for i in range(2)
        ]
        deadline = time.monotonic() + 120
        while not all(r.exists() for r in ready) and time.monotonic() < deadline:
            time.sleep(0.001)
        go.touch()
        outs = [p.communicate(timeout=120) for p in procs]
        assert all(r.exists() for r in ready), outs
        assert all(o.strip() == "ok" for o, _ in outs), outs


# --------------------------------------------------------------------- messages (defect 11)
@pytest.mark.parametrize(
    ("args", "says", "code"),
    [
        (["learn", "--speed", "0.05", "--set", "run.speed_mps=1e200", "--out", "o"],
         "run.speed_mps must be in (0, 2] m/s", 2),
        (["learn", "--speed", "0.05", "--set", "reward.c1=1e308", "--out", "o"],
         "reward.c1 must be at most", 2),
        (["config", "show", "--config", "adir"], "config file adir is a directory", 2),
        (["learn", "--speed", "0.05", "--trials", "2", "--init", "2", "--out", "x\ny"],
         "holds a newline or control character", 2),
        (["learn", "--speed", "0.05", "--trials", "2", "--init", "2", "--out", "afile/sub"],
         "afile/sub: Not a directory; nothing was stored", 1),
    ],
)  # fmt: skip
def test_messages_say_what_is_true(tmp_path, monkeypatch, capsys, args, says, code):
    """Defect 11: the key the user set is named as typed (not as the flag --speed), reward
    constants that would overflow are refused, a directory given as --config is called one, a
    control character in --out is refused before anything is written, and an OS error is
    ``PATH: what went wrong`` without Python's [Errno …]."""
    import sys

    from comanwalk.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("")
    monkeypatch.setattr(sys, "argv", ["comanwalk", *args])
    # pytest's own signal handlers stay (the handlers are tested in a subprocess above)
    monkeypatch.setattr("comanwalk.runs.interrupt.install_sigterm_handler", lambda: None)
    with pytest.raises(SystemExit) as info:
        main()  # the console script, as a user runs it
    out = capsys.readouterr()
    text = out.out + out.err
    assert info.value.code == code and says in text and "[Errno" not in text, text
    assert len(text.strip().splitlines()) == 1, text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "afile"]  # nothing written


def test_the_loser_of_two_starts_into_one_directory_is_told_it_is_busy(tmp_path):
    """Defect 11: a store that another process holds is "being written by another comanwalk
    process" (BusyError, exit 2 in learn) whether the loser arrives before or after the
    winner's first write, never advice to --resume it."""
    from comanwalk.errors import BusyError
    from comanwalk.runs.store import RunStore

    d = tmp_path / "run"
    first = RunStore.create(d, {"config": cfgmod.to_dict(_tiny())})
    with pytest.raises(BusyError, match="being written by another comanwalk process"):
        RunStore.create(d, {"config": cfgmod.to_dict(_tiny())})
    with pytest.raises(BusyError, match="wait for it to finish"):
        RunStore.open(d).lock()
    with pytest.raises(UsageError, match="being written by another comanwalk process"):
        lm.learn(_tiny(), d, progress=io.StringIO())
    first.unlock()


def test_a_finished_run_resumed_with_a_mirror_points_to_export(tmp_path):
    from typer.testing import CliRunner

    from comanwalk.cli import app

    pytest.importorskip("optuna")
    out = tmp_path / "run"
    lm.learn(_tiny(), out, progress=io.StringIO())
    url = f"sqlite:///{tmp_path / 'o.db'}"
    r = CliRunner().invoke(app, ["learn", "--resume", "--out", str(out), "--optuna-storage", url])
    assert r.exit_code == 0 and f"comanwalk export {out} --optuna-storage URL" in r.output


def test_a_budget_below_the_default_initial_design_shrinks_it_and_says_so(tmp_path, capsys):
    """Issue 27, item 1: ``learn --speed 0.05 --trials 4`` runs (the uniform design shrinks to
    the budget, run.json records it), where it was refused; an explicit --init is kept and
    still checked."""
    import sys

    from comanwalk.cli import main

    def run(*args):
        sys_argv = sys.argv
        sys.argv = ["comanwalk", "learn", "--speed", "0.05", "--no-figures", "--quiet", *args]
        try:
            with pytest.raises(SystemExit) as info:
                main()
        finally:
            sys.argv = sys_argv
        return info.value.code, capsys.readouterr()

    import comanwalk.runs.interrupt as intr

    keep = intr.install_sigterm_handler
    intr.install_sigterm_handler = lambda: None
    try:
        code, _ = run("--trials", "4", "--out", str(tmp_path / "a"), "--set", "gait.n_steps=1")
        assert code == 0
        meta = json.loads((tmp_path / "a" / META_FILE).read_text())
        assert meta["config"]["rlpf"]["n_init"] == 4 and meta["config"]["run"]["trials"] == 4
        code, out = run("--trials", "4", "--init", "20", "--out", str(tmp_path / "b"))
        assert code == 2 and "--trials (4) must be >= --init (20)" in out.err
    finally:
        intr.install_sigterm_handler = keep
