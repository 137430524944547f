"""Tests of comanwalk.analysis.export (joint references for the robot) and of
comanwalk.figures.viewer's checks.

The export store is real but small: one walking row at step 0.10 m, sway 0.06 m, 0.05 m/s
with the default configuration in run.json, plus an infeasible and a fallen row. Nothing is
simulated: the export re-plans the gait (~0.15 s). The plan is sampled every 5 ms (200 Hz),
the default export at 1 kHz: every 5th row of a default export is a plan sample.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from support import assert_one_line_error, invoke

from comanwalk import __version__, config
from comanwalk.analysis.export import (
    METADATA_KEY,
    check_rate,
    export_trial,
    joint_samples,
    read_metadata,
    velocity_check,
)
from comanwalk.errors import UsageError
from comanwalk.figures import viewer
from comanwalk.gait import planner as gait
from comanwalk.robot.model import JOINT_NAMES
from comanwalk.runs.store import RunStore
from comanwalk.sim.schedule import make_schedule

STEP, SWAY, SPEED = 0.10, 0.06, 0.05
JOINT_COLUMNS = [f"{n}_rad" for n in JOINT_NAMES]
RATE_COLUMNS = [f"{n}_rad_s" for n in JOINT_NAMES]
EVERY = 5  # rows per plan interval at the default 1 kHz (plan: 200 Hz)


def row(trial, step, sway, **kw):
    base = {
        "trial": trial,
        "generation": 1,
        "step_size_m": step,
        "lateral_sway_m": sway,
        "desired_speed_mps": SPEED,
        "speed_mps": 0.0495,
        "distance_m": 0.17,
        "fell": False,
        "fall_reason": "",
        "reward": 1999.0,
        "energy_j": 120.0,
        "cost_of_transport": 2.3,
        "foothold_error_m": 0.0036,
        "sim_time_s": 11.0,
        "wall_time_s": 2.0,
        "status": "ok",
        "error": "",
        "parent": None,
        "noise": None,
        "seed": 100 + trial,
    }
    base.update(kw)
    return base


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("export") / "run"
    cfg = config.Config()
    s = RunStore.create(d, {"config": config.to_dict(cfg), "seed": 0, "git": {"commit": "abc"}})
    s.append(
        [
            row(1, STEP, SWAY),
            row(
                2,
                0.15,
                0.05,
                status="infeasible",
                fell=True,
                fall_reason="infeasible plan",
                error="a leg cannot reach its foot at t = 2.10 s",
                speed_mps=0.0,
                reward=1779.0,
            ),
            row(3, 0.05, 0.0, fell=True, fall_reason="pelvis too low", reward=900.0),
        ]
    )
    s.unlock()
    return d


@pytest.fixture(scope="module")
def planned():
    return gait.plan(STEP, SWAY, SPEED, config.Config().gait)


@pytest.fixture(scope="module")
def cli():
    return lambda *args: invoke("export", *args)


assert_usage_error = assert_one_line_error


# --------------------------------------------------------------------------------------------
# Round trips
# --------------------------------------------------------------------------------------------


def test_csv_round_trips_the_plan(cli, run_dir, planned, tmp_path):
    out = tmp_path / "gait.csv"
    r = cli(run_dir, "--trial", 1, "--out-file", out)
    assert r.exit_code == 0, r.output
    assert r.stdout.split() == [str(out), str(out) + ".json"]
    with out.open(newline="") as fh:
        header = next(csv.reader(fh))
    assert header == ["time_s", *JOINT_COLUMNS, *RATE_COLUMNS]  # a plain header: no comment
    back = pd.read_csv(out)
    traj = planned.trajectory
    n_plan = traj.q_ref.shape[0]
    assert len(back) == (n_plan - 1) * EVERY + 1  # 1 kHz from t = 0 to the plan's end
    np.testing.assert_allclose(back["time_s"], np.arange(len(back)) / 1000.0, rtol=0, atol=1e-12)
    assert back["time_s"].iloc[-1] == pytest.approx(traj.duration_s, abs=1e-12)
    # Every plan sample is a row, bit for bit; so is the simulator's rate reference there.
    knots = back.iloc[::EVERY]
    np.testing.assert_allclose(knots["time_s"], planned.pattern.t, rtol=0, atol=1e-12)
    assert np.array_equal(knots[JOINT_COLUMNS].to_numpy(), traj.q_ref)
    assert np.array_equal(
        knots[RATE_COLUMNS].to_numpy(), np.gradient(traj.q_ref, traj.dt_s, axis=0)
    )
    # Written as the shortest text of each double: read back exactly by a plain parser.
    exact = np.loadtxt(out, delimiter=",", skiprows=1)
    assert np.array_equal(exact[::EVERY, 1 : 1 + len(JOINT_NAMES)], traj.q_ref)
    # What it was doing went to stderr (a plain line a step, the elapsed time), never stdout.
    said = [ln.split(" \u2026 | ")[0] for ln in r.stderr.splitlines()]
    assert said == [
        "export: re-planning trial 1",
        "export: sampling at 1000 Hz",
        f"export: gait.csv: rows written 0/{len(back)}",
        f"export: gait.csv: rows written {len(back)}/{len(back)}",  # one chunk: < 20 000 rows
        said[-1],
    ]
    assert said[-1].startswith("export: done | ") and said[-1].endswith("s elapsed")


def test_a_csv_is_written_in_chunks_with_the_text_of_one_to_csv(run_dir, tmp_path, monkeypatch):
    """The CSV's rows are told as they are written, the text unchanged by the chunking."""
    from comanwalk.analysis import export

    monkeypatch.setattr(export, "CSV_CHUNK_ROWS", 1000)
    steps = []
    res = export_trial(run_dir, 1, tmp_path / "g.csv", progress=lambda *s: steps.append(s))
    n = len(res.frame)
    assert n > 5000  # several chunks
    whole = res.frame.to_csv(index=False, lineterminator="\n")
    assert (tmp_path / "g.csv").read_text() == whole == export.csv_text(res.frame)
    assert steps[:2] == [("re-planning trial 1",), ("sampling at 1000 Hz",)]
    rows = [s[1] for s in steps[2:]]
    assert rows == [*range(0, n, 1000), n] and {s[2] for s in steps[2:]} == {n}
    assert {s[0] for s in steps[2:]} == {"g.csv: rows written"}
    # A Parquet file is one step; a refused trial says nothing before its error.
    steps.clear()
    export_trial(run_dir, 1, tmp_path / "g.parquet", progress=lambda *s: steps.append(s))
    assert steps[-1] == (f"writing g.parquet ({n} rows)",)
    steps.clear()
    with pytest.raises(UsageError, match="infeasible"):
        export_trial(run_dir, 2, tmp_path / "x.csv", progress=lambda *s: steps.append(s))
    assert steps == []


def test_sidecar_holds_the_metadata(run_dir, planned, tmp_path):
    out = tmp_path / "gait.csv"
    res = export_trial(run_dir, 1, out)
    meta = json.loads((tmp_path / "gait.csv.json").read_text())
    assert meta == res.metadata == read_metadata(out)
    assert meta["format"] == "comanwalk-trajectory" and meta["format_version"] == 2
    assert meta["comanwalk_version"] == __version__
    assert meta["source_run"] == str(run_dir.resolve()) and meta["trial"] == 1
    assert meta["source_git_commit"] == "abc"
    assert (meta["step_size_m"], meta["lateral_sway_m"], meta["desired_speed_mps"]) == (
        STEP,
        SWAY,
        SPEED,
    )
    assert meta["rate_hz"] == 1000.0 and meta["dt_s"] == 0.001
    assert meta["plan_dt_s"] == planned.trajectory.dt_s == 0.005
    assert meta["n_samples"] == len(res.frame) == (planned.trajectory.q_ref.shape[0] - 1) * 5 + 1
    assert meta["duration_s"] == pytest.approx(meta["plan_duration_s"], abs=1e-12)
    assert meta["joint_names"] == list(JOINT_NAMES)
    assert meta["units"]["time_s"] == "s" and meta["units"]["WaistLat_rad"] == "rad"
    assert meta["units"]["WaistLat_rad_s"] == "rad/s"
    assert set(meta["units"]) == set(meta["columns"])
    assert meta["columns"] == ["time_s", *JOINT_COLUMNS, *RATE_COLUMNS]
    assert "Hermite" in meta["interpolation"] and "analytic derivative" in meta["interpolation"]
    assert meta["velocity_check_rad"] == velocity_check(res.frame) < 1e-5
    assert meta["logged"]["status"] == "ok" and meta["settle_s"] == 0.3
    assert config.from_dict(meta["config"]) == config.Config()


def test_parquet_round_trips_with_metadata_in_the_schema(cli, run_dir, planned, tmp_path):
    out = tmp_path / "gait.parquet"
    r = cli(run_dir, "--trial", 1, "--out-file", out, "--with-feedforward")
    assert r.exit_code == 0, r.output
    assert not (tmp_path / "gait.parquet.json").exists()  # the metadata is in the file
    back = pd.read_parquet(out)
    ff = [f"{n}_ff_Nm" for n in JOINT_NAMES]
    assert list(back.columns) == ["time_s", *JOINT_COLUMNS, *RATE_COLUMNS, *ff]
    assert all(back[c].dtype == np.float64 for c in back.columns)
    knots = back.iloc[::EVERY]
    assert np.array_equal(knots[JOINT_COLUMNS].to_numpy(), planned.trajectory.q_ref)
    assert np.array_equal(knots[ff].to_numpy(), planned.trajectory.tau_ff)
    # Between plan samples the torque is interpolated linearly (as the simulator does).
    tau = planned.trajectory.tau_ff
    np.testing.assert_allclose(
        back[ff].to_numpy()[2::EVERY], 0.6 * tau[:-1] + 0.4 * tau[1:], rtol=0, atol=1e-9
    )
    meta = json.loads(pq.read_schema(out).metadata[METADATA_KEY])
    assert meta["trial"] == 1 and meta["units"]["WaistLat_ff_Nm"] == "N*m"
    assert read_metadata(out) == meta


def test_pattern_columns_come_after_the_joints(run_dir, planned, tmp_path):
    res = export_trial(run_dir, 1, tmp_path / "g.csv", pattern=True)
    cols = list(res.frame.columns)
    n = 1 + 2 * len(JOINT_NAMES)
    assert cols[:n] == ["time_s", *JOINT_COLUMNS, *RATE_COLUMNS]
    assert cols[n:][:5] == [
        "com_x_m",
        "com_y_m",
        "com_z_m",
        "zmp_ref_x_m",
        "zmp_ref_y_m",
    ]
    knots = res.frame.iloc[::EVERY]
    np.testing.assert_array_equal(knots["com_x_m"], planned.pattern.com[:, 0])
    np.testing.assert_array_equal(knots["right_sole_y_m"], planned.pattern.right_foot[:, 1])
    # Linear between samples: a sole never goes below the ground.
    assert res.frame["left_sole_z_m"].min() >= 0.0 and res.frame["right_sole_z_m"].min() >= 0.0


# --------------------------------------------------------------------------------------------
# Rate and velocities
# --------------------------------------------------------------------------------------------


def test_rates_integrate_back_to_the_positions(planned):
    """The trapezoidal integral of <Joint>_rad_s gives back <Joint>_rad: within 1e-5 rad
    over the whole 10.7 s plan at 1 kHz, and the error falls as Δt² (16× at 4 kHz), as it
    must when the rate is the exact derivative of the positions' curve."""
    traj = planned.trajectory
    t, q, dq = joint_samples(traj, 1000.0)
    assert np.abs(dq).max() > 1.0  # the legs do move [rad/s]
    steps = 0.5 * (dq[1:] + dq[:-1]) * np.diff(t)[:, None]
    integral = q[0] + np.vstack([np.zeros((1, q.shape[1])), np.cumsum(steps, axis=0)])
    err_1k = np.abs(integral - q).max()
    assert err_1k < 1e-5
    err_4k = velocity_check(_frame(*joint_samples(traj, 4000.0)))
    assert velocity_check(_frame(t, q, dq)) == pytest.approx(err_1k, rel=1e-12)
    assert 12.0 < err_1k / err_4k < 20.0
    # A rate from the plan's samples (the simulator's reference, linearly interpolated) is
    # not the derivative of the written curve: its integral drifts 25× more.
    sched_rate = _frame(
        t, q, _linear_between_samples(traj, t, np.gradient(traj.q_ref, traj.dt_s, axis=0))
    )
    assert velocity_check(sched_rate) > 10 * err_1k


def _frame(t, q, dq) -> pd.DataFrame:
    cols = {"time_s": t}
    cols.update({c: q[:, j] for j, c in enumerate(JOINT_COLUMNS)})
    cols.update({c: dq[:, j] for j, c in enumerate(RATE_COLUMNS)})
    return pd.DataFrame(cols)


def _linear_between_samples(traj, t, values):
    grid = np.arange(values.shape[0]) * traj.dt_s
    return np.column_stack([np.interp(t, grid, values[:, j]) for j in range(values.shape[1])])


def test_resampled_positions_stay_within_50_microradians_of_the_simulators(planned):
    """Between plan samples the file's curve and the simulator's linear interpolation of the
    same samples differ by about dt²/8·|q̈| [rad]; at the samples not at all."""
    traj = planned.trajectory
    # with the reference rate fed forward (not the default), so the schedule carries it
    fed = config.with_settings(config.Config(), ["sim.actuators.velocity_feedforward=true"])
    t, q, dq = joint_samples(traj, 1.0 / fed.sim.timestep_s)  # the simulator's default step
    stride = int(round(traj.dt_s / fed.sim.timestep_s))  # physics steps per plan sample
    sched = make_schedule(traj, fed.sim, compensated=False)
    sim_q = sched.q_ref[sched.n_settle : sched.k_plan_end]  # the plan's clock, a row per step
    assert sim_q.shape == q.shape
    gap = np.abs(q - sim_q)
    assert gap[::stride].max() < 1e-14  # every stride-th step is a plan sample
    assert 1e-6 < gap.max() < 5e-5
    # The file's rate matches the simulator's rate reference at the plan samples and stays
    # close between them [rad/s].
    sim_dq = sched.dq_ref[sched.n_settle : sched.k_plan_end]
    assert np.abs(dq - sim_dq)[::stride].max() < 1e-12
    assert np.abs(dq - sim_dq).max() < 5e-3  # of a largest rate of 1.8 rad/s


def _hand_written_hermite(y, h, i, s):
    """The Hermite basis ``export._hermite`` wrote out by hand before it called SciPy (commit
    9bb32fb), kept here as the reference of the numbers."""
    m = np.gradient(y, h, axis=0)
    y0, y1, m0, m1 = y[i], y[i + 1], m[i], m[i + 1]
    s = s[:, None]
    s2, s3 = s * s, s * s * s
    q = (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * h * m0
    q = q + (3 * s2 - 2 * s3) * y1 + (s3 - s2) * h * m1
    dq = (6 * s - 6 * s2) * ((y1 - y0) / h) + (3 * s2 - 4 * s + 1) * m0 + (3 * s2 - 2 * s) * m1
    return q, dq


@pytest.mark.parametrize(
    ("step", "sway", "speed"), [(STEP, SWAY, SPEED), (0.12, 0.05, 0.15), (0.01, 0.03, 0.05)]
)
@pytest.mark.parametrize("rate", [200.0, 300.0, 1000.0, 1234.5, 10_000.0])
def test_the_scipy_spline_gives_the_numbers_of_the_hand_written_hermite(step, sway, speed, rate):
    """scipy.interpolate.CubicHermiteSpline and its derivative against the formula it
    replaced: equal to 1e-12 of each curve's largest |value| (measured at most 4e-15 of it
    for the positions, 3e-13 for the rates: 1e-12 rad/s of rates up to 9 rad/s). Not bit for
    bit between the plan samples: SciPy holds each piece in the power basis
    c0·dx³ + c1·dx² + c2·dx + c3 of dx = t − t_i in seconds, the old formula summed the
    Hermite basis functions of s = dx / h, and the two orders of operations round
    differently (t = t_i + s·h is itself rounded to the ulp of t_i, 2e-15 s at 10 s, which
    the rate feels through q̈). At the plan samples both are exact: there they agree bit
    for bit."""
    from comanwalk.analysis import export

    traj = gait.plan(step, sway, speed, config.Config().gait).trajectory
    y, h = np.asarray(traj.q_ref, dtype=float), float(traj.dt_s)
    t, q, dq = joint_samples(traj, rate)
    t_ref, i, s = export._sample_grid(y.shape[0], h, rate)
    q_ref, dq_ref = _hand_written_hermite(y, h, i, s)
    assert np.array_equal(t, t_ref) and q.shape == q_ref.shape == dq.shape
    assert np.abs(q - q_ref).max() <= 1e-12 * np.abs(q_ref).max()
    assert np.abs(dq - dq_ref).max() <= 1e-12 * np.abs(dq_ref).max()
    at_samples = (s == 0.0) | (s == 1.0)
    if rate % 200 == 0:  # every plan sample is a row
        assert at_samples.sum() == y.shape[0]
    assert np.array_equal(q[at_samples], q_ref[at_samples])
    assert np.array_equal(dq[at_samples], dq_ref[at_samples])


def test_the_curve_passes_through_every_sample_with_its_slope():
    """Exactly at the knots, for any samples (random ones here, whose last piece is not
    flat as a plan's end hold is): the positions are the samples and the rates the slopes
    numpy.gradient gives, bit for bit, the first and the last knot included."""
    rng = np.random.default_rng(27)
    h = 0.005
    y = rng.normal(size=(41, 3)) * rng.uniform(0.1, 3.0, size=3)
    traj = type("Traj", (), {"q_ref": y, "dt_s": h})()
    slopes = np.gradient(y, h, axis=0)
    for rate, every in ((200.0, 1), (1000.0, 5), (4000.0, 20)):
        t, q, dq = joint_samples(traj, rate)
        assert len(t) == (len(y) - 1) * every + 1
        assert np.array_equal(q[::every], y), rate
        assert np.array_equal(dq[::every], slopes), rate


def test_rate_200_hz_writes_the_plans_own_samples(run_dir, planned, tmp_path):
    res = export_trial(run_dir, 1, tmp_path / "g.parquet", rate_hz=200)
    traj = planned.trajectory
    assert np.array_equal(res.frame[JOINT_COLUMNS].to_numpy(), traj.q_ref)
    assert np.array_equal(
        res.frame[RATE_COLUMNS].to_numpy(), np.gradient(traj.q_ref, 0.005, axis=0)
    )
    assert res.metadata["rate_hz"] == 200.0 and res.metadata["dt_s"] == 0.005


def test_a_rate_that_is_not_a_multiple_of_the_plans(run_dir, planned, tmp_path):
    """At 300 Hz every other plan sample (each 10 ms) is a row; the last row is at the plan's
    end (10.7 s = 3210 / 300 s)."""
    res = export_trial(run_dir, 1, tmp_path / "g.csv", rate_hz=300)
    frame, traj = res.frame, planned.trajectory
    assert len(frame) == 3211
    np.testing.assert_allclose(frame["time_s"], np.arange(3211) / 300.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(frame[JOINT_COLUMNS].to_numpy()[::3], traj.q_ref[::2], atol=1e-12)
    assert res.metadata["velocity_check_rad"] < 1e-4


@pytest.mark.parametrize("rate", ["0", "-5", "199.5", "nan", "inf", "20000"])
def test_bad_rates_exit_2(cli, run_dir, tmp_path, rate):
    out = tmp_path / "x.csv"
    r = cli(run_dir, "--trial", 1, "--out-file", out, "--rate-hz", rate)
    assert_usage_error(r, "--rate-hz must be in [200, 10000] Hz", rate)
    assert not out.exists() and not (tmp_path / "x.csv.json").exists()


def test_check_rate_names_its_parameter():
    assert check_rate(1000, 0.005) == 1000.0 and check_rate(200.0, 0.005) == 200.0
    assert check_rate(100, 0.01) == 100.0  # a coarser plan allows a lower rate
    for bad in (True, "1000", None, 150.0, 1e5):
        with pytest.raises(UsageError, match=r"^rate_hz must be in \[200, 10000\] Hz"):
            check_rate(bad, 0.005)


# --------------------------------------------------------------------------------------------
# Refusals
# --------------------------------------------------------------------------------------------


def test_never_overwrites_without_force(cli, run_dir, tmp_path):
    out = tmp_path / "gait.csv"
    out.write_text("keep me\n")
    assert_usage_error(cli(run_dir, "--trial", 1, "--out-file", out), "exists", "--force")
    assert out.read_text() == "keep me\n" and not (tmp_path / "gait.csv.json").exists()
    # A leftover sidecar alone is protected too.
    out.unlink()
    (tmp_path / "gait.csv.json").write_text("{}")
    assert_usage_error(cli(run_dir, "--trial", 1, "--out-file", out), "gait.csv.json", "exists")
    assert not out.exists()
    r = cli(run_dir, "--trial", 1, "--out-file", out, "--force")
    assert r.exit_code == 0, r.output
    assert out.read_text().startswith("time_s,")
    assert json.loads((tmp_path / "gait.csv.json").read_text())["trial"] == 1


@pytest.mark.parametrize(
    ("trial", "extra", "words"),
    [
        (99, [], ["trial 99 is not in", "1..3"]),
        (2, [], ["trial 2", "infeasible", "cannot reach"]),
        (3, [], ["trial 3", "fell", "pelvis too low", "--allow-fallen"]),
    ],
)
def test_bad_trials_exit_2(cli, run_dir, tmp_path, trial, extra, words):
    out = tmp_path / "x.csv"
    assert_usage_error(cli(run_dir, "--trial", trial, "--out-file", out, *extra), *words)
    assert not out.exists()


def test_a_fallen_trial_exports_when_allowed(cli, run_dir, tmp_path):
    r = cli(run_dir, "--trial", 3, "--out-file", tmp_path / "f.parquet", "--allow-fallen")
    assert r.exit_code == 0, r.output
    assert read_metadata(tmp_path / "f.parquet")["logged"]["fell"] is True


@pytest.mark.parametrize(
    ("name", "extra", "words"),
    [
        ("gait.txt", [], ["cannot tell the format", "--format"]),
        ("gait.parquet", ["--format", "csv"], ["contradicts"]),
        ("gait.csv", ["--format", "xlsx"], ["--format"]),
    ],
)
def test_format_errors_exit_2(cli, run_dir, tmp_path, name, extra, words):
    assert_usage_error(cli(run_dir, "--trial", 1, "--out-file", tmp_path / name, *extra), *words)


def test_the_library_names_its_parameters_not_the_flags(run_dir, tmp_path):
    out = tmp_path / "gait.csv"
    export_trial(run_dir, 1, out)
    for args, kw, text in (
        ((out,), {}, "exists: pass force=True to replace it"),
        ((tmp_path / "f.csv",), {}, "pass allow_fallen=True to export it anyway"),
        ((tmp_path / "x.csv", "xlsx"), {}, "fmt must be csv or parquet"),
        ((tmp_path / "x.txt",), {}, "or give fmt"),
    ):
        with pytest.raises(UsageError, match=text) as err:
            export_trial(run_dir, 3 if "allow" in text else 1, *args, **kw)
        assert "--" not in str(err.value)


def test_explicit_format_for_an_unknown_suffix(cli, run_dir, tmp_path):
    out = tmp_path / "gait.dat"
    r = cli(run_dir, "--trial", 1, "--out-file", out, "--format", "csv")
    assert r.exit_code == 0, r.output
    assert out.read_text().startswith("time_s,WaistLat_rad,")


def test_out_dir_writes_trial_n_in_the_format_asked(cli, run_dir, tmp_path):
    """--out DIR (made if missing) gets trial<N>.<format>; --format parquet there, and a
    second export to the same file is refused (nothing replaced without --force)."""
    out = tmp_path / "made" / "here"
    r = cli(run_dir, "--trial", 1, "--out", out, "--format", "parquet")
    assert r.exit_code == 0, r.output
    assert r.stdout.split() == [str(out / "trial1.parquet")]
    assert sorted(p.name for p in out.iterdir()) == ["trial1.parquet"]
    assert read_metadata(out / "trial1.parquet")["trial"] == 1
    before = (out / "trial1.parquet").read_bytes()
    assert_usage_error(cli(run_dir, "--trial", 1, "--out", out, "--format", "parquet"), "--force")
    assert (out / "trial1.parquet").read_bytes() == before
    assert_usage_error(cli(run_dir, "--trial", 1, "--out", out, "--format", "xlsx"), "--format")
    assert sorted(p.name for p in out.iterdir()) == ["trial1.parquet"]


def test_not_a_run_exits_2(cli, tmp_path):
    assert_usage_error(
        cli(tmp_path / "nope", "--trial", 1, "--out-file", tmp_path / "a.csv"), "nope"
    )
    (tmp_path / "empty").mkdir()
    assert_usage_error(
        cli(tmp_path / "empty", "--trial", 1, "--out-file", tmp_path / "a.csv"),
        "not a comanwalk run",
    )


# --------------------------------------------------------------------------------------------
# comanwalk.figures.viewer (never opens a GUI: this machine has no display)
# --------------------------------------------------------------------------------------------


def test_gui_is_not_available_without_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setattr(viewer.sys, "platform", "linux")
    assert viewer.gui_available() is False
    with pytest.raises(viewer.NoDisplay) as exc:
        viewer.require_display()
    assert str(exc.value) == (
        "no display: --gui needs an X display (DISPLAY is not set); "
        "run without --gui or use comanwalk snapshots"
    )
    monkeypatch.setenv("DISPLAY", "")
    assert viewer.gui_available() is False


def test_run_gui_refuses_before_simulating(monkeypatch, planned):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setattr(viewer.sys, "platform", "linux")

    def no_sim(*a, **k):
        raise AssertionError("must not simulate without a display")

    monkeypatch.setattr("comanwalk.sim.world.simulate", no_sim)
    with pytest.raises(viewer.NoDisplay):
        viewer.run_gui(planned.trajectory)
    with pytest.raises(viewer.NoDisplay):
        viewer.replay({"t": [0.0], "base_pos": [[0, 0, 0.5]], "base_quat": [[0, 0, 0, 1]]})


def test_simulate_gui_without_display_exits_2(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setattr(viewer.sys, "platform", "linux")

    def no_sim(*a, **k):
        raise AssertionError("must not simulate without a display")

    monkeypatch.setattr("comanwalk.runs.trial.run_trial", no_sim)
    args = ["simulate", "--speed", "0.05", "--step-size", "0.10", "--sway", "0.06", "--gui"]
    r = invoke(*args)
    assert r.exit_code == 2, r.output
    assert r.stderr.strip().splitlines() == [f"comanwalk: error: {viewer.NO_DISPLAY_MESSAGE}"]


def test_a_searched_extra_parameter_shapes_the_exported_trajectory(tmp_path):
    """A 3-D run's row at z_c = 0.48 m exports the plan at z_c = 0.48 m, not the default's."""
    cfg = config.from_dict({"gait": {"extra_parameters": ["com_height_m"]}})
    d = tmp_path / "run3d"
    s = RunStore.create(d, {"config": config.to_dict(cfg), "seed": 0})
    s.append([row(1, STEP, SWAY, com_height_m=0.48)])
    s.unlock()
    res = export_trial(d, 1, tmp_path / "g.parquet")
    want = gait.plan(
        STEP, SWAY, SPEED, config.from_dict({"gait": {"pattern": {"com_height_m": 0.48}}}).gait
    ).trajectory
    back = pq.read_table(tmp_path / "g.parquet").to_pandas()
    np.testing.assert_allclose(
        back[JOINT_COLUMNS].to_numpy()[::EVERY], want.q_ref, rtol=0, atol=1e-12
    )
    default = gait.plan(STEP, SWAY, SPEED, config.Config().gait).trajectory
    assert np.abs(want.q_ref[0] - default.q_ref[0]).max() > 0.02  # 3 cm lower: knees bent more
    assert res.metadata["com_height_m"] == 0.48 and res.metadata["sole_height_m"] == 0.09
    assert res.metadata["config"]["gait"]["pattern"]["com_height_m"] == 0.48


# --------------------------------------------------------------------------------------------
# Which options go together
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "words"),
    [
        ([], ["nothing to export", "--trial N --out DIR (or --out-file FILE)", "--optuna-storage"]),
        (["--trial", "1"], ["--trial needs --out DIR or --out-file FILE"]),
        (["--out", "d"], ["--out needs --trial"]),
        (["--out-file", "a.csv"], ["--out-file needs --trial"]),
        (
            ["--trial", "1", "--out", "d", "--out-file", "a.csv"],
            ["--out DIR or --out-file", "not both"],
        ),
        (["--trial", "1", "--out", "a.csv"], ["--out a.csv names a file", "use --out-file a.csv"]),
        (["--format", "parquet"], ["--format is a trajectory option"]),
        (["--rate-hz", "500"], ["--rate-hz is a trajectory option"]),
        (["--with-pattern", "--optuna-storage", "sqlite:///x.db"], ["--with-pattern is a"]),
        (["--force", "--optuna-storage", "sqlite:///x.db"], ["--force is a trajectory option"]),
        (["--study-name", "s"], ["--study-name needs --optuna-storage"]),
    ],
)
def test_wrong_option_combinations_exit_2(cli, run_dir, tmp_path, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    assert_usage_error(cli(run_dir, *args), *words)
    assert list(tmp_path.iterdir()) == []  # nothing written, no database made


def test_a_trajectory_and_a_mirror_in_one_command(cli, run_dir, tmp_path):
    optuna = pytest.importorskip("optuna")
    out, db = tmp_path / "g.parquet", tmp_path / "o.db"
    r = cli(
        run_dir,
        "--trial",
        1,
        "--out-file",
        out,
        "--rate-hz",
        500,
        "--optuna-storage",
        f"sqlite:///{db}",
    )
    assert r.exit_code == 0, r.output
    assert r.stdout.splitlines() == [str(out), "optuna study run: 3 trial(s) added"]
    said = [ln.split(" \u2026 | ")[0] for ln in r.stderr.splitlines()]
    assert said[-2:] == ["export: mirroring 3 trial(s) into Optuna study 'run'", said[-1]]
    assert said[0] == "export: re-planning trial 1" and said[-1].startswith("export: done")
    assert read_metadata(out)["rate_hz"] == 500.0
    study = optuna.load_study(study_name="run", storage=f"sqlite:///{db}")
    assert sorted(t.user_attrs["comanwalk_trial"] for t in study.trials) == [1, 2, 3]


def test_help_documents_the_columns_and_units(cli):
    r = cli("-h")
    assert r.exit_code == 0, r.output
    text = " ".join(r.output.split())
    for words in (
        "time_s [s]",
        "<Joint>_rad [rad]",
        "<Joint>_rad_s [rad/s]",
        "<Joint>_ff_Nm [N*m]",
        "Sample rate of the file [Hz], at least the plan's 200. [default: (1000)]",
        "--rate-hz",
        "--optuna-storage",
        "optuna-dashboard URL",
    ):
        assert words in text, words
