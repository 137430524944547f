"""Tests of comanwalk.plots and the figure commands: the drawn data, not only the files."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import typer
from PIL import Image
from typer.testing import CliRunner

from comanwalk import plots
from comanwalk.figures_cli import pattern_command, plot_command, snapshots_command
from comanwalk.pattern import make_pattern

DESIGN_COLUMNS = (
    "trial generation step_size_m lateral_sway_m desired_speed_mps speed_mps distance_m fell "
    "fall_reason reward energy_j cost_of_transport foothold_error_m sim_time_s wall_time_s "
    "status error parent noise seed"
).split()


def synthetic_rows(n: int = 40, seed: int = 0) -> pd.DataFrame:
    """A run: random early trials (mostly falling), two tight stable clusters later."""
    rng = np.random.default_rng(seed)
    step = rng.uniform(0.005, 0.15, n)
    sway = rng.uniform(0.0, 0.10, n)
    fell = np.ones(n, dtype=bool)
    k = n // 2
    a, b = np.arange(k, n, 2), np.arange(k + 1, n, 2)
    step[a], sway[a] = 0.02 + rng.normal(0, 0.001, a.size), 0.06 + rng.normal(0, 0.002, a.size)
    step[b], sway[b] = 0.10 + rng.normal(0, 0.001, b.size), 0.04 + rng.normal(0, 0.002, b.size)
    fell[k:] = False
    speed = np.where(fell, 0.0, 0.05 + rng.normal(0, 0.004, n))
    status = np.array(["ok"] * n, dtype=object)
    status[3] = "infeasible"  # counted as fallen with V = 0
    fell[3] = True
    reward = np.where(fell, 0.0, 1000.0) + 1000.0 * np.exp(-100.0 * (0.05 - speed) ** 2)
    return pd.DataFrame(
        {
            "trial": np.arange(1, n + 1),
            "generation": np.arange(n) // 2 + 1,
            "step_size_m": step,
            "lateral_sway_m": sway,
            "desired_speed_mps": 0.05,
            "speed_mps": speed,
            "distance_m": speed * 3.5,
            "fell": fell,
            "fall_reason": np.where(fell, "pelvis too low", ""),
            "reward": reward,
            "energy_j": 40.0,
            "cost_of_transport": 2.0,
            "foothold_error_m": 0.01,
            "sim_time_s": 10.0,
            "wall_time_s": 3.0,
            "status": status,
            "error": "",
            "parent": pd.array([None] * 10 + list(range(1, n - 9)), dtype="Int64"),
            "noise": 0.1,
            "seed": np.arange(n),
        }
    )


def write_store(path, df: pd.DataFrame, meta: dict | None = None, *, c1=1000.0, seed=7):
    path.mkdir(parents=True, exist_ok=True)
    df.to_parquet(path / "trials.parquet", index=False)
    if meta is None:
        meta = {
            "format": "comanwalk-run",
            "format_version": 1,
            "seed": seed,
            "config": {
                "run": {"speed_mps": 0.05, "seed": seed},
                "reward": {"c1": c1},
                "gait": {"step_size_bounds_m": [0.005, 0.15], "sway_bounds_m": [0.0, 0.10]},
            },
        }
    if meta is not False:
        (path / "run.json").write_text(json.dumps(meta))
    return path


@pytest.fixture
def run_dir(tmp_path):
    return write_store(tmp_path / "run", synthetic_rows())


def by_name(figs):
    return {fd.name: fd for fd in figs}


# --------------------------------------------------------------------------------------------
# plot_run
# --------------------------------------------------------------------------------------------


def test_plot_run_writes_three_readable_figures(run_dir):
    figs = plots.plot_run(run_dir)
    assert [fd.name for fd in figs] == ["reward_vs_trial", "reward_landscape", "speed_vs_step"]
    for fd in figs:
        assert fd.path == run_dir / f"{fd.name}.png" and fd.path.is_file()
        with Image.open(fd.path) as im:
            assert im.format == "PNG" and im.size[0] > 400 and im.size[1] > 300
        # Titles name the speed, the trial count and the seed; axes have units.
        assert "0.05 m/s" in fd.title and "40 trials" in fd.title and "seed 7" in fd.title
        assert "[" in fd.panel.ylabel
    assert "[m]" in figs[1].panel.xlabel and "[m]" in figs[2].panel.xlabel


def test_reward_vs_trial_has_one_point_per_trial_the_c1_line_and_the_running_best(run_dir):
    df = synthetic_rows()
    fd = by_name(plots.plot_run(run_dir))["reward_vs_trial"]
    s = fd.series
    fallen = df["fell"].to_numpy() | (df["status"] != "ok").to_numpy()
    assert len(s["stable"]) + len(s["fallen"]) == len(df)
    np.testing.assert_array_equal(s["fallen"].ids, df["trial"][fallen])
    np.testing.assert_array_equal(s["stable"].ids, df["trial"][~fallen])
    np.testing.assert_allclose(s["fallen"].y, df["reward"][fallen])
    np.testing.assert_allclose(s["stable"].x, df["trial"][~fallen])
    assert s["fallen"].marker == "x" and s["stable"].marker != "x"
    assert 4 in s["fallen"].ids  # trial 4 is 'infeasible': counted as fallen
    assert fd.panel.hlines["c1"] == 1000.0
    np.testing.assert_allclose(s["running_best"].y, np.maximum.accumulate(df["reward"]))


def test_c1_line_follows_the_run_config(tmp_path):
    d = write_store(tmp_path / "run", synthetic_rows(), c1=800.0)
    fd = by_name(plots.plot_run(d))["reward_vs_trial"]
    assert fd.panel.hlines["c1"] == 800.0


def test_landscape_colours_limits_markers_bounds_and_clusters(run_dir):
    df = synthetic_rows()
    fd = by_name(plots.plot_run(run_dir))["reward_landscape"]
    p, s = fd.panel, fd.series
    assert len(s["stable"]) + len(s["fallen"]) == len(df)
    assert p.clim == pytest.approx((df["reward"].min(), df["reward"].max()))
    # Colours are the rewards of the very points drawn.
    rewards = dict(zip(df["trial"], df["reward"], strict=True))
    for key in ("stable", "fallen"):
        np.testing.assert_allclose(s[key].c, [rewards[t] for t in s[key].ids])
        steps = dict(zip(df["trial"], df["step_size_m"], strict=True))
        np.testing.assert_allclose(s[key].x, [steps[t] for t in s[key].ids])
    assert s["fallen"].marker == "x" and s["stable"].marker == "o"
    assert p.xlim == pytest.approx((0.005, 0.15)) and p.ylim == pytest.approx((0.0, 0.10))
    assert "step size" in p.xlabel and "sway" in p.ylabel and "[m]" in p.ylabel
    assert p.colorbar_label and "reward" in p.colorbar_label
    # Two clusters of stable trials, each rectangle containing its members.
    assert len(p.boxes) == 2
    stable_ids = set(df["trial"][~df["fell"]])
    assert set().union(*(set(b.members) for b in p.boxes)) == stable_ids
    steps = dict(zip(df["trial"], df["step_size_m"], strict=True))
    sways = dict(zip(df["trial"], df["lateral_sway_m"], strict=True))
    for b in p.boxes:
        for t in b.members:
            assert b.x0 <= steps[t] <= b.x1 and b.y0 <= sways[t] <= b.y1
    assert {round(np.mean([steps[t] for t in b.members]), 2) for b in p.boxes} == {0.02, 0.10}
    best = int(df["trial"][df["reward"].idxmax()])
    assert s["best"].ids.tolist() == [best]


def test_landscape_axes_follow_the_gait_box_of_the_run(tmp_path):
    df = synthetic_rows()
    meta = {"config": {"gait": {"step_size_bounds_m": [0.0, 0.2], "sway_bounds_m": [0.01, 0.12]}}}
    d = write_store(tmp_path / "run", df, meta)
    fd = by_name(plots.plot_run(d))["reward_landscape"]
    assert fd.panel.xlim == pytest.approx((0.0, 0.2))
    assert fd.panel.ylim == pytest.approx((0.01, 0.12))
    assert "seed ?" in fd.title  # no seed in that run.json


def test_speed_vs_step_shows_only_stable_ok_trials_and_the_desired_speed(run_dir):
    df = synthetic_rows()
    fd = by_name(plots.plot_run(run_dir))["speed_vs_step"]
    ok = (~df["fell"]) & (df["status"] == "ok")
    np.testing.assert_array_equal(fd.series["stable"].ids, df["trial"][ok])
    np.testing.assert_allclose(fd.series["stable"].y, df["speed_mps"][ok])
    np.testing.assert_allclose(fd.series["stable"].x, df["step_size_m"][ok])
    assert fd.panel.hlines["desired_speed"] == 0.05


@pytest.mark.parametrize("fmt", ["svg", "pdf"])
def test_other_formats_and_out_dir(run_dir, tmp_path, fmt):
    out = tmp_path / "figs"
    figs = plots.plot_run(run_dir, out, fmt)
    head = {"svg": b"<?xml", "pdf": b"%PDF"}[fmt]
    for fd in figs:
        assert fd.path.parent == out and fd.path.suffix == f".{fmt}"
        assert fd.path.read_bytes()[:5].startswith(head)


def test_a_run_without_stable_trials_still_plots(tmp_path):
    df = synthetic_rows()
    df["fell"] = True
    df["speed_mps"] = 0.0
    df["reward"] = 1000.0 * np.exp(-100.0 * 0.05**2) - np.arange(len(df)) * 0.1
    d = write_store(tmp_path / "run", df)
    figs = by_name(plots.plot_run(d))
    assert len(figs["reward_vs_trial"].series["stable"]) == 0
    assert len(figs["reward_vs_trial"].series["fallen"]) == len(df)
    land = figs["reward_landscape"]
    assert land.panel.boxes == [] and len(land.series["fallen"]) == len(df)
    assert land.panel.clim == pytest.approx((df["reward"].min(), df["reward"].max()))
    assert len(figs["speed_vs_step"].series["stable"]) == 0
    assert all(fd.path.is_file() for fd in figs.values())


def test_a_run_with_one_trial_plots(tmp_path):
    d = write_store(tmp_path / "run", synthetic_rows().iloc[[25]].assign(trial=1))
    figs = by_name(plots.plot_run(d))
    assert "1 trial," in figs["reward_vs_trial"].title
    land = figs["reward_landscape"]
    assert len(land.series["stable"]) == 1 and len(land.panel.boxes) == 1
    lo, hi = land.panel.clim
    assert lo < land.series["stable"].c[0] < hi  # a single value: limits widened around it
    assert land.panel.boxes[0].x1 > land.panel.boxes[0].x0  # a visible rectangle


def test_a_table_without_optional_columns_and_no_run_json_plots(tmp_path):
    df = synthetic_rows()[["step_size_m", "lateral_sway_m", "reward"]]
    d = write_store(tmp_path / "run", df, meta=False)
    figs = by_name(plots.plot_run(d))
    s = figs["reward_vs_trial"].series
    # Without 'fell' a trial is fallen when its reward is at most c1 = 1000 (eq. 4).
    assert set(s["fallen"].ids) == {i + 1 for i in np.flatnonzero(df["reward"] <= 1000.0)}
    np.testing.assert_array_equal(np.sort(np.r_[s["stable"].ids, s["fallen"].ids]), range(1, 41))
    land = figs["reward_landscape"].panel
    assert land.xlim == pytest.approx((0.005, 0.15)) and land.ylim == pytest.approx((0.0, 0.10))
    sp = figs["speed_vs_step"]
    assert len(sp.series["stable"]) == 0 and any("speed_mps" in n for n in sp.panel.notes)


@pytest.mark.parametrize(
    "setup, message",
    [
        (lambda p: None, "does not exist"),
        (lambda p: p.mkdir(), "is empty"),
        (lambda p: (p.mkdir(), (p / "run.json").write_text("{}")), "no trials.parquet"),
        (lambda p: write_store(p, synthetic_rows().iloc[:0]), "no trials yet"),
        (lambda p: write_store(p, synthetic_rows().drop(columns="reward")), "reward"),
    ],
)
def test_plot_run_errors(tmp_path, setup, message):
    d = tmp_path / "run"
    setup(d)
    with pytest.raises(plots.PlotError, match=message):
        plots.plot_run(d)


def test_unknown_format_is_refused(run_dir):
    with pytest.raises(plots.PlotError, match="format"):
        plots.plot_run(run_dir, fmt="gif")


# --------------------------------------------------------------------------------------------
# Fig. 4
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pattern():
    return make_pattern(0.10, 0.06, 0.05, n_steps=3)


def test_plot_pattern_draws_the_planned_com_zmp_reference_and_footholds(pattern, tmp_path):
    fd = plots.plot_pattern(pattern, tmp_path / "fig4.png")
    assert fd.path.is_file() and set(fd.panels) == {"sagittal", "lateral"}
    for axis, name in enumerate(("sagittal", "lateral")):
        s = fd.panels[name].series
        np.testing.assert_array_equal(s["com"].x, pattern.t)
        np.testing.assert_array_equal(s["com"].y, pattern.com[:, axis])
        np.testing.assert_array_equal(s["zmp_ref"].y, pattern.zmp_ref[:, axis])
        np.testing.assert_array_equal(s["zmp"].y, pattern.zmp[:, axis])
        assert "com_measured" not in s
        for fs in pattern.footholds:
            feet = s[f"footholds_{fs.side}"]
            hit = np.isclose(feet.x, fs.t_touchdown_s)
            assert hit.any()
            assert feet.y[hit][0] == pytest.approx(fs.x_m if axis == 0 else fs.y_m)
        assert len(fd.panels[name].spans) == pattern.n_steps
        assert "[s]" in fd.panels["lateral"].xlabel and "[m]" in fd.panels[name].ylabel


def test_plot_pattern_shifts_the_measured_traces_by_the_settle_time(pattern):
    settle = 0.3
    t = np.r_[np.arange(0.0, settle, pattern.dt_s), pattern.t + settle]
    com = np.vstack([np.repeat(pattern.com[:1], t.size - pattern.t.size, 0), pattern.com]) + 0.001
    cop = com[:, :2] - 0.002
    fd = plots.plot_pattern(pattern, measured={"t": t, "com": com, "cop": cop}, settle_s=settle)
    assert fd.path is None  # not saved without out
    s = fd.panels["sagittal"].series
    np.testing.assert_allclose(s["com_measured"].x, pattern.t, atol=1e-9)
    np.testing.assert_allclose(s["com_measured"].y, pattern.com[:, 0] + 0.001)
    lateral = fd.panels["lateral"].series["cop_measured"]
    np.testing.assert_allclose(lateral.y, cop[-pattern.t.size :, 1])


# --------------------------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cli():
    app = typer.Typer(add_completion=False)
    app.command("plot")(plot_command)
    app.command("snapshots")(snapshots_command)
    app.command("pattern")(pattern_command)
    runner = CliRunner()
    return lambda *args: runner.invoke(app, [str(a) for a in args])


def assert_usage_error(result, *words):
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("comanwalk: error: "), result.stderr
    assert "Traceback" not in result.output
    for w in words:
        assert w in lines[0]


def test_plot_command_writes_and_prints_the_figures(cli, run_dir, tmp_path):
    r = cli("plot", run_dir, "--out", tmp_path / "o", "--format", "svg")
    assert r.exit_code == 0, r.output
    paths = r.stdout.split()
    assert [p.rsplit("/", 1)[1] for p in paths] == [
        "reward_vs_trial.svg",
        "reward_landscape.svg",
        "speed_vs_step.svg",
    ]


def test_plot_command_errors(cli, tmp_path, run_dir):
    assert_usage_error(cli("plot", tmp_path / "missing"), "does not exist")
    (tmp_path / "empty").mkdir()
    assert_usage_error(cli("plot", tmp_path / "empty"), "empty")
    (tmp_path / "norun").mkdir()
    (tmp_path / "norun" / "notes.txt").write_text("x")
    assert_usage_error(cli("plot", tmp_path / "norun"), "trials.parquet")
    assert_usage_error(cli("plot", run_dir, "--format", "gif"), "--format")


def test_snapshots_command_argument_errors(cli, run_dir, tmp_path):
    assert_usage_error(cli("snapshots"), "RUN_DIR")
    assert_usage_error(cli("snapshots", run_dir, "--speed", "0.05"), "not both")
    assert_usage_error(cli("snapshots", "--speed", "0.05", "--sway", "0.06"), "--step-size")
    assert_usage_error(
        cli("snapshots", "--speed", "0.05", "--step-size", "0.1", "--sway", "0.06", "--trial", 3),
        "--trial",
    )
    assert_usage_error(cli("snapshots", run_dir, "--trial", 999), "trial 999")
    assert_usage_error(cli("snapshots", tmp_path / "missing"), "does not exist")
    assert_usage_error(cli("snapshots", run_dir, "--frames", 0), "--frames")
    assert_usage_error(
        cli("snapshots", "--speed", "0.05", "--step-size", "0.5", "--sway", "0.06"), "box"
    )


def test_pattern_command(cli, tmp_path):
    out = tmp_path / "fig4.png"
    r = cli("pattern", "--speed", 0.05, "--step-size", 0.1, "--sway", 0.06, "--out", out)
    assert r.exit_code == 0, r.output
    assert out.is_file() and r.stdout.strip() == str(out)
    assert_usage_error(cli("pattern", "--speed", 0.05, "--sway", 0.06), "--step-size")
    assert_usage_error(
        cli("pattern", "--speed", 0.05, "--step-size", 0.1, "--sway", 0.06, "--out", "a.gif"),
        ".png",
    )
    assert_usage_error(
        cli(
            "pattern",
            "--speed",
            0.05,
            "--step-size",
            0.1,
            "--sway",
            0.06,
            "--config",
            tmp_path / "nope.toml",
        ),
        "nope.toml",
    )


def test_plots_read_a_run_written_by_the_run_store(tmp_path):
    store = pytest.importorskip("comanwalk.store")
    from comanwalk.config import Config, to_dict

    df = synthetic_rows(n=12)
    run = tmp_path / "run"
    s = store.RunStore.create(run, {"config": to_dict(Config()), "seed": 5})
    for g in sorted(set(df["generation"])):
        s.append(df[df["generation"] == g].to_dict("records"))
    s.unlock()
    figs = by_name(plots.plot_run(run))
    assert (
        "12 trials" in figs["reward_vs_trial"].title and "seed 5" in figs["reward_vs_trial"].title
    )
    s_ = figs["reward_landscape"].series
    assert len(s_["stable"]) + len(s_["fallen"]) == 12


def test_a_5d_run_is_clustered_in_all_dimensions_and_draws_the_largest_clusters(tmp_path):
    """20 stable trials at one (step, sway): 6 share every coordinate (one cluster), the other
    14 each sit alone in CoM height × double support × swing height — 15 clusters in 5-D, one
    in the step × sway projection. The landscape keeps all 15 and draws the 12 largest."""
    df = synthetic_rows(n=20).iloc[:20].copy()
    n = len(df)
    df["step_size_m"], df["lateral_sway_m"] = 0.10, 0.05
    df["fell"], df["status"] = False, "ok"
    df["reward"] = 2000.0 - np.arange(n)
    grid = [(a, b, c) for a in (0.1, 0.5, 0.9) for b in (0.1, 0.5, 0.9) for c in (0.2, 0.8)]
    extra = np.full((n, 3), 0.5)  # normalized coordinates u in the box
    extra[6:] = grid[:14]  # 0.4 apart or more: far beyond eps = 0.08
    lo = np.array([0.44, 0.10, 0.01])
    hi = np.array([0.53, 0.60, 0.06])
    vals = lo + extra * (hi - lo)
    for k, name in enumerate(("com_height_m", "double_support_fraction", "swing_height_m")):
        df[name] = vals[:, k]
    meta = {
        "format": "comanwalk-run",
        "format_version": 1,
        "seed": 1,
        "config": {
            "run": {"speed_mps": 0.05, "seed": 1},
            "gait": {
                "extra_parameters": ["com_height_m", "double_support_fraction", "swing_height_m"]
            },
        },
    }
    run = write_store(tmp_path / "run5d", df, meta)
    land = by_name(plots.plot_run(run))["reward_landscape"]
    boxes = land.panel.boxes
    sizes = sorted((len(b.members) for b in boxes), reverse=True)
    assert sizes[0] == 6 and sum(sizes) == n  # the 6 identical trials are one cluster
    assert len(boxes) == n - 5 and len(land.panel.drawn_boxes) == plots.MAX_DRAWN_CLUSTERS
    assert max(len(b.members) for b in land.panel.drawn_boxes) == 6
    assert "5-D search" in land.title and "projected" in land.title
