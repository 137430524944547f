"""``comanwalk simulate --run DIR --trial N --gui``: a logged trial replayed in PyBullet's GUI.

This machine has no display, so the GUI itself is never opened: the display check is tested
as it fails, and the replay loop runs in a DIRECT client (``viewer.replay(..., gui=False)``),
fed by the same re-simulation the command uses.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from support import assert_one_line_error, invoke, short, store_run

from comanwalk.config import from_dict
from comanwalk.figures import snapshots, viewer
from comanwalk.runs.trial import REPRODUCED_COLUMNS, run_trial

#: The shortened trials of the run: a 6 cm / 6 cm step and a 3 cm / 4 cm one at 0.05 m/s.
GAITS = [(0.06, 0.06), (0.03, 0.04)]


@pytest.fixture(scope="module")
def logged_run(tmp_path_factory):
    """A run of two real shortened trials (seeds 1 and 2 as stored) and its records."""
    cfg = from_dict(short({"sim": {"camera_staff": True}}))
    recs = [run_trial(L, A, 0.05, cfg, seed=i) for i, (L, A) in enumerate(GAITS, start=1)]
    path = store_run(tmp_path_factory.mktemp("replay") / "run", cfg, recs)
    return path, recs


@pytest.fixture
def headless(monkeypatch):
    """No display at all (``DISPLAY`` unset, a Linux platform), and no simulation allowed."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setattr(viewer.sys, "platform", "linux")

    def no_sim(*a, **k):
        raise AssertionError("must not simulate without a display")

    monkeypatch.setattr("comanwalk.runs.trial.run_trial", no_sim)


one_error_line = assert_one_line_error


def test_replay_without_a_display_is_one_line_and_simulates_nothing(logged_run, headless):
    run, _ = logged_run
    line = one_error_line(invoke("simulate", "--run", run, "--trial", 1, "--gui"))
    assert line == f"comanwalk: error: {viewer.NO_DISPLAY_MESSAGE}"
    assert invoke("simulate", "--run", run, "--trial", 1, "--gui").stdout == ""


def test_replay_on_a_display_that_cannot_be_opened_is_one_line(logged_run, headless, monkeypatch):
    """PyBullet would end the process on an unreachable X server: the check comes first."""
    run, _ = logged_run
    monkeypatch.setenv("DISPLAY", ":87")
    if viewer._x_display_opens(":87"):
        pytest.skip("an X server answers on :87 here")
    line = one_error_line(invoke("simulate", "--run", run, "--trial", 2, "--gui"))
    assert "':87'" in line and "cannot be opened" in line
    assert viewer.gui_available() is False


def test_replay_argument_errors_come_before_the_display_check(logged_run, headless):
    run, _ = logged_run
    assert "go together" in one_error_line(invoke("simulate", "--run", run, "--gui"))
    line = one_error_line(invoke("simulate", "--run", run, "--trial", 1, "--speed", 0.05, "--gui"))
    assert "drop the other options" in line
    line = one_error_line(invoke("simulate", "--stand", 1, "--gui"))
    assert "--run DIR --trial N" in line


def test_the_logged_trial_is_resimulated_as_logged(logged_run):
    """The function the replay calls gives the logged row: same columns, same duration."""
    run, recs = logged_run
    for number, rec in enumerate(recs, start=1):
        logged = snapshots.simulate_logged(run, number)
        assert logged.number == number and logged.config.sim.camera_staff is True
        for key in REPRODUCED_COLUMNS:
            if key in rec:
                assert logged.record[key] == rec[key] or (
                    isinstance(rec[key], float) and np.isnan(rec[key])
                ), key
        t = np.asarray(logged.traces["t"])
        assert 0.0 <= rec["sim_time_s"] - t[-1] < np.diff(t).max()  # the last sample kept
        assert len(logged.traces["q"]) == t.size


def test_the_replay_loop_shows_every_pose_in_order_at_the_asked_pace(logged_run):
    run, _ = logged_run
    traces = snapshots.simulate_logged(run, 1).traces
    t = np.asarray(traces["t"])
    speed = 8.0
    start = time.perf_counter()
    shown = viewer.replay(traces, True, speed=speed, hold=False, gui=False)
    wall = time.perf_counter() - start
    assert shown[0] == 0 and shown[-1] == t.size - 1 and np.all(np.diff(shown) > 0)
    # Paced by the wall clock: the recorded span takes span/speed (plus set-up).
    assert wall >= 0.95 * (t[-1] - t[0]) / speed
    # About 60 poses per second of wall time, not every 0.5 ms sample.
    assert len(shown) < 2 * 60 * (t[-1] - t[0]) / speed + 10


def test_simulate_run_trial_gui_prints_the_logged_trial_and_replays_its_traces(
    logged_run, monkeypatch
):
    """With a display (pretended), the command prints the re-simulated record, which
    reproduces the row, and hands the replay the traces of that same trial."""
    run, recs = logged_run
    monkeypatch.setattr(viewer, "_display_problem", lambda: None)
    calls = []
    real_replay = viewer.replay

    def recording_replay(traces, camera_staff=False, **kw):
        calls.append((traces, camera_staff, kw))
        return real_replay(traces, camera_staff, speed=50.0, hold=False, gui=False)

    monkeypatch.setattr(viewer, "replay", recording_replay)
    r = invoke("simulate", "--run", run, "--trial", 2, "--gui", "--json")
    assert r.exit_code == 0, r.output
    printed = json.loads(r.stdout.strip().splitlines()[-1])
    want = recs[1]
    for key in ("speed_mps", "distance_m", "reward", "fell", "outcome", "sim_time_s"):
        assert printed[key] == want[key], key
    assert "replaying trial 2" in r.stderr
    assert len(calls) == 1
    traces, staff, kw = calls[0]
    assert staff is True and kw == {"speed": 1.0, "hold": True, "gui": True}
    assert 0.0 <= want["sim_time_s"] - traces["t"][-1] < np.diff(traces["t"]).max()
    # The motion replayed is trial 2's exactly (its Waist path and joint angles), not trial 1's.
    again = snapshots.simulate_logged(run, 2).traces
    for key in ("base_pos", "base_quat", "q"):
        np.testing.assert_array_equal(traces[key], again[key])
    first = snapshots.simulate_logged(run, 1).traces["base_pos"]
    assert first.shape != traces["base_pos"].shape or not np.array_equal(first, traces["base_pos"])
