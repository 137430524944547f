"""Tests of comanwalk.analysis.export (joint references for the robot) and of
comanwalk.figures.viewer's checks.

The export store is real but small: one walking row at step 0.10 m, sway 0.06 m, 0.05 m/s
with the default configuration in run.json, plus an infeasible and a fallen row. Nothing is
simulated: the export re-plans the gait (~0.15 s).
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from support import invoke

from comanwalk import __version__, config
from comanwalk.analysis.export import METADATA_KEY, export_trial, read_metadata
from comanwalk.errors import UsageError
from comanwalk.figures import viewer
from comanwalk.gait import planner as gait
from comanwalk.robot.model import JOINT_NAMES
from comanwalk.runs.store import RunStore

STEP, SWAY, SPEED = 0.10, 0.06, 0.05
JOINT_COLUMNS = [f"{n}_rad" for n in JOINT_NAMES]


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


def assert_usage_error(result, *words):
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("comanwalk: error: "), result.stderr
    assert "Traceback" not in result.output
    for w in words:
        assert w in lines[0], lines[0]


# --------------------------------------------------------------------------------------------
# Round trips
# --------------------------------------------------------------------------------------------


def test_csv_round_trips_the_plan(cli, run_dir, planned, tmp_path):
    out = tmp_path / "gait.csv"
    r = cli(run_dir, "--trial", 1, "--out", out)
    assert r.exit_code == 0, r.output
    assert r.stdout.split() == [str(out), str(out) + ".json"]
    with out.open(newline="") as fh:
        header = next(csv.reader(fh))
    assert header == ["time_s", *JOINT_COLUMNS]  # a plain header: no comment line
    back = pd.read_csv(out)
    traj = planned.trajectory
    assert len(back) == traj.q_ref.shape[0]
    np.testing.assert_allclose(back["time_s"], np.arange(len(back)) * traj.dt_s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back[JOINT_COLUMNS].to_numpy(), traj.q_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back["time_s"], planned.pattern.t, rtol=0, atol=1e-12)
    # Written as the shortest text of each double: read back exactly by a plain parser.
    exact = np.loadtxt(out, delimiter=",", skiprows=1)
    assert np.array_equal(exact[:, 1:], traj.q_ref)


def test_sidecar_holds_the_metadata(run_dir, planned, tmp_path):
    out = tmp_path / "gait.csv"
    res = export_trial(run_dir, 1, out)
    meta = json.loads((tmp_path / "gait.csv.json").read_text())
    assert meta == res.metadata == read_metadata(out)
    assert meta["format"] == "comanwalk-trajectory"
    assert meta["comanwalk_version"] == __version__
    assert meta["source_run"] == str(run_dir.resolve()) and meta["trial"] == 1
    assert meta["source_git_commit"] == "abc"
    assert (meta["step_size_m"], meta["lateral_sway_m"], meta["desired_speed_mps"]) == (
        STEP,
        SWAY,
        SPEED,
    )
    assert meta["dt_s"] == planned.trajectory.dt_s
    assert meta["n_samples"] == planned.trajectory.q_ref.shape[0]
    assert meta["joint_names"] == list(JOINT_NAMES)
    assert meta["units"]["time_s"] == "s" and meta["units"]["WaistLat_rad"] == "rad"
    assert meta["columns"] == ["time_s", *JOINT_COLUMNS]
    assert meta["logged"]["status"] == "ok" and meta["settle_s"] == 0.3
    assert config.from_dict(meta["config"]) == config.Config()


def test_parquet_round_trips_with_metadata_in_the_schema(cli, run_dir, planned, tmp_path):
    out = tmp_path / "gait.parquet"
    r = cli(run_dir, "--trial", 1, "--out", out, "--with-feedforward")
    assert r.exit_code == 0, r.output
    assert not (tmp_path / "gait.parquet.json").exists()  # the metadata is in the file
    back = pd.read_parquet(out)
    ff = [f"{n}_ff_Nm" for n in JOINT_NAMES]
    assert list(back.columns) == ["time_s", *JOINT_COLUMNS, *ff]
    assert all(back[c].dtype == np.float64 for c in back.columns)
    assert np.array_equal(back[JOINT_COLUMNS].to_numpy(), planned.trajectory.q_ref)
    assert np.array_equal(back[ff].to_numpy(), planned.trajectory.tau_ff)
    meta = json.loads(pq.read_schema(out).metadata[METADATA_KEY])
    assert meta["trial"] == 1 and meta["units"]["WaistLat_ff_Nm"] == "N*m"
    assert read_metadata(out) == meta


def test_pattern_columns_come_after_the_joints(run_dir, planned, tmp_path):
    res = export_trial(run_dir, 1, tmp_path / "g.csv", pattern=True)
    cols = list(res.frame.columns)
    assert cols[: 1 + len(JOINT_NAMES)] == ["time_s", *JOINT_COLUMNS]
    assert cols[1 + len(JOINT_NAMES) :][:5] == [
        "com_x_m",
        "com_y_m",
        "com_z_m",
        "zmp_ref_x_m",
        "zmp_ref_y_m",
    ]
    np.testing.assert_array_equal(res.frame["com_x_m"], planned.pattern.com[:, 0])
    np.testing.assert_array_equal(res.frame["right_sole_y_m"], planned.pattern.right_foot[:, 1])


# --------------------------------------------------------------------------------------------
# Refusals
# --------------------------------------------------------------------------------------------


def test_never_overwrites_without_force(cli, run_dir, tmp_path):
    out = tmp_path / "gait.csv"
    out.write_text("keep me\n")
    assert_usage_error(cli(run_dir, "--trial", 1, "--out", out), "exists", "--force")
    assert out.read_text() == "keep me\n" and not (tmp_path / "gait.csv.json").exists()
    # A leftover sidecar alone is protected too.
    out.unlink()
    (tmp_path / "gait.csv.json").write_text("{}")
    assert_usage_error(cli(run_dir, "--trial", 1, "--out", out), "gait.csv.json", "exists")
    assert not out.exists()
    r = cli(run_dir, "--trial", 1, "--out", out, "--force")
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
    assert_usage_error(cli(run_dir, "--trial", trial, "--out", out, *extra), *words)
    assert not out.exists()


def test_a_fallen_trial_exports_when_allowed(cli, run_dir, tmp_path):
    r = cli(run_dir, "--trial", 3, "--out", tmp_path / "f.parquet", "--allow-fallen")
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
    assert_usage_error(cli(run_dir, "--trial", 1, "--out", tmp_path / name, *extra), *words)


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
    r = cli(run_dir, "--trial", 1, "--out", out, "--format", "csv")
    assert r.exit_code == 0, r.output
    assert out.read_text().startswith("time_s,WaistLat_rad,")


def test_not_a_run_exits_2(cli, tmp_path):
    assert_usage_error(cli(tmp_path / "nope", "--trial", 1, "--out", tmp_path / "a.csv"), "nope")
    (tmp_path / "empty").mkdir()
    assert_usage_error(
        cli(tmp_path / "empty", "--trial", 1, "--out", tmp_path / "a.csv"), "not a comanwalk run"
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
    np.testing.assert_allclose(back[JOINT_COLUMNS].to_numpy(), want.q_ref, rtol=0, atol=1e-12)
    default = gait.plan(STEP, SWAY, SPEED, config.Config().gait).trajectory
    assert np.abs(want.q_ref[0] - default.q_ref[0]).max() > 0.02  # 3 cm lower: knees bent more
    assert res.metadata["com_height_m"] == 0.48 and res.metadata["sole_height_m"] == 0.09
    assert res.metadata["config"]["gait"]["pattern"]["com_height_m"] == 0.48
