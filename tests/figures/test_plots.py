"""Tests of the run and pattern figures (comanwalk.figures.search, .landscape, .pattern, through
their modules in comanwalk.figures) and the figure commands: the drawn data, not only the
files."""

from __future__ import annotations

import dataclasses
import itertools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image
from support import assert_one_line_error, invoke, merge, store_run

from comanwalk.config import from_dict
from comanwalk.errors import StoreError, UsageError
from comanwalk.figures import kit
from comanwalk.figures.hulls import HULL_PAD
from comanwalk.figures.landscape import LABEL_BAND_PT, MAX_DRAWN_CLUSTERS, plot_reward_landscape
from comanwalk.figures.pattern import plot_pattern
from comanwalk.figures.rundata import load_run_data
from comanwalk.figures.search import plot_reward_vs_trial, plot_run, plot_speed_vs_step
from comanwalk.gait.pattern import make_pattern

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
            "max_swing_load_n": 0.0,  # with the foothold error: the stable trials walk
            "sim_time_s": 10.0,
            "wall_time_s": 3.0,
            "status": status,
            "error": "",
            "parent": pd.array([None] * 10 + list(range(1, n - 9)), dtype="Int64"),
            "noise": 0.1,
            "seed": np.arange(n),
        }
    )


def write_store(path, df: pd.DataFrame, config: dict | None = None, *, c1=1000.0, seed=7):
    """A run directory written by the run store holding the rows of ``df`` (the columns a row
    lacks take neutral values), with the configuration ``config`` over V_d = 0.05 m/s, c₁ and
    the seed."""
    base = {"run": {"speed_mps": 0.05, "seed": seed}, "reward": {"c1": c1}}
    cfg = from_dict(merge(base, config or {}))
    records = [  # one generation per row (store_run)
        {k: (None if v is pd.NA else v) for k, v in row.items() if k != "generation"}
        for row in df.to_dict("records")
    ]
    return store_run(path, cfg, records)


@pytest.fixture
def run_dir(tmp_path):
    return write_store(tmp_path / "run", synthetic_rows())


def by_name(figs):
    return {fd.name: fd for fd in figs}


# --------------------------------------------------------------------------------------------
# plot_run
# --------------------------------------------------------------------------------------------


def test_plot_run_writes_three_readable_figures(run_dir):
    figs = plot_run(run_dir)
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
    fd = by_name(plot_run(run_dir))["reward_vs_trial"]
    s = fd.series
    fallen = df["fell"].to_numpy() | (df["status"] != "ok").to_numpy()
    infeasible = (df["status"] == "infeasible").to_numpy()
    assert sum(len(s[k]) for k in kit.OUTCOME_STYLE) == len(df)  # every trial once
    assert len(s["walk"]) + len(s["fall"]) + len(s["infeasible"]) == len(df)  # they all walk
    np.testing.assert_array_equal(s["fall"].ids, df["trial"][fallen & ~infeasible])
    np.testing.assert_array_equal(s["walk"].ids, df["trial"][~fallen])
    np.testing.assert_allclose(s["fall"].y, df["reward"][fallen & ~infeasible])
    np.testing.assert_allclose(s["walk"].x, df["trial"][~fallen])
    np.testing.assert_allclose(s["walk"].y, df["reward"][~fallen])
    assert s["fall"].marker == "x" and s["walk"].marker == kit.OUTCOME_STYLE["walk"][0]
    # Trial 4 is an infeasible plan: drawn apart at its reward, not as a fall.
    assert s["infeasible"].ids.tolist() == [4] and 4 not in s["fall"].ids
    assert s["infeasible"].y.tolist() == [df["reward"][3]]
    assert s["infeasible"].marker not in ("x", s["walk"].marker)
    assert fd.panel.hlines["c1"] == 1000.0
    np.testing.assert_allclose(s["running_best"].y, np.maximum.accumulate(df["reward"]))


def test_c1_line_follows_the_run_config(tmp_path):
    d = write_store(tmp_path / "run", synthetic_rows(), c1=800.0)
    fd = by_name(plot_run(d))["reward_vs_trial"]
    assert fd.panel.hlines["c1"] == 800.0


def test_landscape_colours_limits_markers_bounds_and_clusters(run_dir):
    df = synthetic_rows()
    fd = by_name(plot_run(run_dir))["reward_landscape"]
    p, s = fd.panel, fd.series
    assert len(s["walk"]) + len(s["fall"]) + len(s["infeasible"]) == len(df)
    assert (len(s["walk"]), len(s["fall"]), len(s["infeasible"])) == (20, 19, 1)
    stood = ~df["fell"]
    # The colour bar spans the rewards of the trials coloured: those that stood.
    assert p.clim == pytest.approx((df["reward"][stood].min(), df["reward"][stood].max()))
    # Colours are the rewards of the very points drawn.
    rewards = dict(zip(df["trial"], df["reward"], strict=True))
    steps = dict(zip(df["trial"], df["step_size_m"], strict=True))
    np.testing.assert_allclose(s["walk"].c, [rewards[t] for t in s["walk"].ids])
    for key in ("walk", "fall", "infeasible"):
        np.testing.assert_allclose(s[key].x, [steps[t] for t in s[key].ids])
    assert s["fall"].c is None and s["infeasible"].c is None  # not colour-mapped
    assert s["fall"].marker == "x" and s["walk"].marker == "o"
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
    gait = {"gait": {"step_size_bounds_m": [0.0, 0.2], "sway_bounds_m": [0.01, 0.12]}}
    d = write_store(tmp_path / "run", df, gait, seed=3)
    fd = by_name(plot_run(d))["reward_landscape"]
    assert fd.panel.xlim == pytest.approx((0.0, 0.2))
    assert fd.panel.ylim == pytest.approx((0.01, 0.12))
    assert "seed 3" in fd.title


def test_speed_vs_step_shows_only_stable_ok_trials_and_the_desired_speed(run_dir):
    df = synthetic_rows()
    fd = by_name(plot_run(run_dir))["speed_vs_step"]
    ok = (~df["fell"]) & (df["status"] == "ok")
    assert set(fd.series) == {"walk", "creep", "shuffle", "stand"}  # stable outcomes only
    np.testing.assert_array_equal(fd.series["walk"].ids, df["trial"][ok])  # they all walk
    np.testing.assert_allclose(fd.series["walk"].y, df["speed_mps"][ok])
    np.testing.assert_allclose(fd.series["walk"].x, df["step_size_m"][ok])
    assert [len(fd.series[k]) for k in ("creep", "shuffle", "stand")] == [0, 0, 0]
    assert fd.panel.hlines["desired_speed"] == 0.05


@pytest.mark.parametrize("fmt", ["svg", "pdf"])
def test_other_formats_and_out_dir(run_dir, tmp_path, fmt):
    out = tmp_path / "figs"
    figs = plot_run(run_dir, out, fmt)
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
    figs = by_name(plot_run(d))
    stood = ("walk", "creep", "shuffle", "stand")
    assert sum(len(figs["reward_vs_trial"].series[k]) for k in stood) == 0
    assert len(figs["reward_vs_trial"].series["fall"]) == len(df) - 1  # trial 4: infeasible
    assert len(figs["reward_vs_trial"].series["infeasible"]) == 1
    land = figs["reward_landscape"]
    assert land.panel.boxes == [] and len(land.series["fall"]) == len(df) - 1
    assert land.panel.clim is None  # nothing coloured by reward: no colour bar
    assert "no stable trial: no cluster" in land.panel.notes
    assert sum(len(figs["speed_vs_step"].series[k]) for k in stood) == 0
    assert all(fd.path.is_file() for fd in figs.values())


def test_a_run_with_one_trial_plots(tmp_path):
    d = write_store(tmp_path / "run", synthetic_rows().iloc[[25]].assign(trial=1))
    figs = by_name(plot_run(d))
    assert "1 trial," in figs["reward_vs_trial"].title
    land = figs["reward_landscape"]
    assert len(land.series["walk"]) == 1 and len(land.panel.boxes) == 1
    lo, hi = land.panel.clim
    assert lo < land.series["walk"].c[0] < hi  # a single value: limits widened around it
    box = land.panel.boxes[0]
    assert box.x1 > box.x0 and box.isolated and box.text == ""  # one trial: not a cluster
    assert land.series["isolated"].ids.tolist() == [1] and land.panel.drawn_boxes == []


@pytest.mark.parametrize(
    "setup, message",
    [
        (lambda p: None, "does not exist"),
        (lambda p: p.mkdir(), "is empty"),
        (lambda p: (p.mkdir(), (p / "run.json").write_text("{}")), "not a comanwalk run"),
        (lambda p: write_store(p, synthetic_rows().iloc[:0]), "no trials yet"),
        (lambda p: _drop_column(write_store(p, synthetic_rows()), "reward"), "reward"),
    ],
)
def test_plot_run_errors(tmp_path, setup, message):
    d = tmp_path / "run"
    setup(d)
    with pytest.raises(StoreError, match=message):
        plot_run(d)


def _drop_column(run_dir, column: str):
    path = run_dir / "trials.parquet"
    pd.read_parquet(path).drop(columns=column).to_parquet(path)
    return run_dir


def test_unknown_format_and_an_output_that_is_a_file_are_refused_naming_the_parameter(
    run_dir, tmp_path
):
    with pytest.raises(UsageError, match="^fmt must be one of png, svg, pdf, got 'gif'$"):
        plot_run(run_dir, fmt="gif")
    (tmp_path / "file").write_text("x")
    with pytest.raises(UsageError, match="^out_dir .* is not a directory$"):
        plot_run(run_dir, tmp_path / "file")


# --------------------------------------------------------------------------------------------
# Fig. 4
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pattern():
    return make_pattern(0.10, 0.06, 0.05, n_steps=3)


def test_plot_pattern_draws_the_planned_com_zmp_reference_and_footholds(pattern, tmp_path):
    fd = plot_pattern(pattern, tmp_path / "fig4.png")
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
    fd = plot_pattern(pattern, measured={"t": t, "com": com, "cop": cop}, settle_s=settle)
    assert fd.path is None  # not saved without out
    s = fd.panels["sagittal"].series
    np.testing.assert_allclose(s["com_measured"].x, pattern.t, atol=1e-9)
    np.testing.assert_allclose(s["com_measured"].y, pattern.com[:, 0] + 0.001)
    lateral = fd.panels["lateral"].series["cop_measured"]
    np.testing.assert_allclose(lateral.y, cop[-pattern.t.size :, 1])


# --------------------------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------------------------


assert_usage_error = assert_one_line_error


def test_plot_command_writes_and_prints_the_figures(run_dir, tmp_path):
    r = invoke("plot", run_dir, "--out", tmp_path / "o", "--format", "svg")
    assert r.exit_code == 0, r.output
    paths = r.stdout.split()
    assert [p.rsplit("/", 1)[1] for p in paths] == [
        "reward_vs_trial.svg",
        "reward_landscape.svg",
        "speed_vs_step.svg",
    ]


def test_plot_command_errors(tmp_path, run_dir):
    assert_usage_error(invoke("plot", tmp_path / "missing"), "does not exist")
    (tmp_path / "empty").mkdir()
    assert_usage_error(invoke("plot", tmp_path / "empty"), "empty")
    (tmp_path / "norun").mkdir()
    (tmp_path / "norun" / "notes.txt").write_text("x")
    assert_usage_error(invoke("plot", tmp_path / "norun"), "not a comanwalk run")
    assert_usage_error(invoke("plot", run_dir, "--format", "gif"), "--format")


def test_snapshots_command_argument_errors(run_dir, tmp_path):
    assert_usage_error(invoke("snapshots"), "RUN_DIR")
    assert_usage_error(invoke("snapshots", run_dir, "--speed", "0.05"), "not both")
    assert_usage_error(invoke("snapshots", "--speed", "0.05", "--sway", "0.06"), "--step-size")
    explicit = ("--speed", "0.05", "--step-size", "0.1", "--sway", "0.06")
    assert_usage_error(invoke("snapshots", *explicit, "--trial", 3), "--trial")
    assert_usage_error(invoke("snapshots", run_dir, "--trial", 999), "trial 999")
    assert_usage_error(invoke("snapshots", tmp_path / "missing"), "does not exist")
    assert_usage_error(invoke("snapshots", run_dir, "--frames", 0), "--frames")
    assert_usage_error(
        invoke("snapshots", "--speed", "0.05", "--step-size", "0.5", "--sway", "0.06"), "box"
    )


GAIT_ARGS = ("--speed", 0.05, "--step-size", 0.1, "--sway", 0.06)


def test_pattern_command(tmp_path, monkeypatch):
    out = tmp_path / "fig4.png"
    r = invoke("pattern", *GAIT_ARGS, "--out-file", out)
    assert r.exit_code == 0, r.output
    assert out.read_bytes().startswith(b"\x89PNG") and r.stdout.strip() == str(out)
    # --out DIR (made if missing) gets pattern.<format>; the default directory is the current.
    r = invoke("pattern", *GAIT_ARGS, "--out", tmp_path / "figs", "--format", "pdf")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "figs" / "pattern.pdf").read_bytes().startswith(b"%PDF")
    monkeypatch.chdir(tmp_path / "figs")
    r = invoke("pattern", *GAIT_ARGS)
    assert r.exit_code == 0, r.output
    assert r.stdout.strip() == "pattern.png" and (tmp_path / "figs" / "pattern.png").is_file()
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == ["pattern.pdf", "pattern.png"]


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("--speed", 0.05, "--sway", 0.06), ["--step-size"]),
        ((*GAIT_ARGS, "--out-file", "a.gif"), ["--out-file must end in", ".png"]),
        ((*GAIT_ARGS, "--out-file", "a.svg", "--format", "pdf"), ["--format pdf", "a.svg"]),
        ((*GAIT_ARGS, "--format", "gif"), ["--format must be png, svg or pdf"]),
        ((*GAIT_ARGS, "--out", "fig4.png"), ["--out fig4.png names a file", "--out-file"]),
        ((*GAIT_ARGS, "--out", "d", "--out-file", "a.png"), ["not both"]),
        ((*GAIT_ARGS, "--config", "nope.toml"), ["nope.toml"]),
    ],
)
def test_pattern_command_errors_write_nothing(tmp_path, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    assert_usage_error(invoke("pattern", *args), *words)
    assert list(tmp_path.iterdir()) == []


def test_plots_read_a_run_written_by_the_run_store(tmp_path):
    from comanwalk.config import Config, to_dict
    from comanwalk.runs import store

    df = synthetic_rows(n=12)
    run = tmp_path / "run"
    s = store.RunStore.create(run, {"config": to_dict(Config()), "seed": 5})
    for g in sorted(set(df["generation"])):
        s.append(df[df["generation"] == g].to_dict("records"))
    s.unlock()
    figs = by_name(plot_run(run))
    assert (
        "12 trials" in figs["reward_vs_trial"].title and "seed 5" in figs["reward_vs_trial"].title
    )
    s_ = figs["reward_landscape"].series
    assert sum(len(s_[k]) for k in ("walk", "fall", "infeasible")) == 12
    assert s_["infeasible"].ids.tolist() == [4]  # the store keeps the outcome of trial 4


def test_a_5d_run_is_clustered_in_all_dimensions_and_rings_the_isolated_gaits(tmp_path):
    """20 stable trials at one (step, sway): 6 share every coordinate (one cluster), the other
    14 each sit alone in CoM height × double support × swing height — 15 clusters in 5-D, one
    in the step × sway projection. The landscape keeps all 15, draws the hull of the 6 and
    rings the 14 isolated gaits."""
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
    extra = ["com_height_m", "double_support_fraction", "swing_height_m"]
    run = write_store(tmp_path / "run5d", df, {"gait": {"extra_parameters": extra}}, seed=1)
    land = by_name(plot_run(run))["reward_landscape"]
    boxes = land.panel.boxes
    sizes = sorted((len(b.members) for b in boxes), reverse=True)
    assert sizes[0] == 6 and sum(sizes) == n  # the 6 identical trials are one cluster
    assert len(boxes) == n - 5
    (drawn,) = land.panel.drawn_boxes
    assert drawn.members == tuple(range(1, 7)) and drawn.text == f"C{drawn.label} (6)"
    assert len(drawn.hulls) == 1  # six trials at one point: a small ring-shaped hull
    assert sorted(land.series["isolated"].ids) == list(range(7, 21))
    assert "5-D search" in land.title and "projected" in land.title


# --------------------------------------------------------------------------------------------
# Outcomes, hulls and isolated gaits
# --------------------------------------------------------------------------------------------

#: Per outcome: fell, status, swing contact fraction, foothold error [m], reward [points].
OUTCOME_ROW = {
    "walk": (False, "ok", 0.05, 0.004, 1900.0),
    "creep": (False, "ok", 0.05, 0.03, 1700.0),
    "shuffle": (False, "ok", 0.5, 0.004, 1500.0),
    "fall": (True, "ok", 0.05, 0.004, 600.0),
    "infeasible": (True, "infeasible", np.nan, np.nan, 778.8),
    "failed": (True, "failed", np.nan, np.nan, 0.0),
}


def outcome_rows(points) -> pd.DataFrame:
    """A run of the given (outcome, step size [m], sway [m]) trials, numbered from 1, with the
    columns :mod:`comanwalk.outcome.criteria` derives the outcome from (no ``outcome`` column)."""
    rows = []
    for i, (kind, step, sway) in enumerate(points, start=1):
        fell, status, frac, foot, reward = OUTCOME_ROW[kind]
        rows.append(
            {
                "trial": i,
                "step_size_m": step,
                "lateral_sway_m": sway,
                "reward": reward + 0.01 * i,  # distinct rewards: a unique best
                "fell": fell,
                "status": status,
                "swing_contact_fraction": frac,
                "max_swing_load_n": 30.0 if frac == frac else np.nan,
                "foothold_error_m": foot,
                "speed_mps": 0.0 if fell else 0.05,
                "desired_speed_mps": 0.05,
            }
        )
    return pd.DataFrame(rows)


def trials_of(df: pd.DataFrame, kind: str) -> list[int]:
    return [t for t, k in zip(df["trial"], df["kind"], strict=True) if k == kind]


@pytest.fixture
def mixed():
    """22 trials spread in the box with known outcomes."""
    kinds = ["walk"] * 6 + ["creep"] * 4 + ["shuffle"] * 3 + ["fall"] * 5
    kinds += ["infeasible"] * 3 + ["failed"]
    rng = np.random.default_rng(3)
    step = rng.uniform(0.01, 0.14, len(kinds))
    sway = rng.uniform(0.005, 0.095, len(kinds))
    df = outcome_rows(zip(kinds, step, sway, strict=True))
    return df.assign(kind=kinds)


@pytest.mark.parametrize("stored", [False, True])
def test_each_outcome_is_its_own_series_with_its_count_and_infeasible_plans_are_not_falls(
    tmp_path, mixed, stored
):
    df = mixed.drop(columns="kind")
    if stored:  # the stored column wins over the measures (made useless here)
        df = df.assign(outcome=mixed["kind"], swing_contact_fraction=np.nan, foothold_error_m=0.5)
    figs = by_name(plot_run(write_store(tmp_path / "run", df)))
    land, per_trial = figs["reward_landscape"].series, figs["reward_vs_trial"].series
    expected = {k: trials_of(mixed, k) for k in kit.OUTCOME_STYLE}
    counts = {k: len(v) for k, v in expected.items()}
    assert counts == {
        "walk": 6,
        "creep": 4,
        "shuffle": 3,
        "stand": 0,
        "fall": 5,
        "infeasible": 3,
        "failed": 1,
        "timeout": 0,
    }
    for kind, ids in expected.items():
        assert sorted(land[kind].ids) == ids, kind
        assert land[kind].label.endswith(f"({len(ids)})")  # the legend's count
    assert len({land[k].marker for k in kit.OUTCOME_STYLE}) == len(kit.OUTCOME_STYLE)
    assert not set(land["infeasible"].ids) & set(land["fall"].ids)
    # The trials that stood are coloured by their rewards; the colour bar spans them.
    stood = mixed["kind"].isin(["walk", "creep", "shuffle"])
    for kind in ("walk", "creep", "shuffle"):
        rew = df.set_index("trial").loc[land[kind].ids, "reward"]
        np.testing.assert_allclose(land[kind].c, rew)
    assert figs["reward_landscape"].panel.clim == pytest.approx(
        (df["reward"][stood].min(), df["reward"][stood].max())
    )
    # Reward per trial: each outcome apart, with the landscape's markers.
    for kind in ("walk", "creep", "shuffle", "fall", "infeasible", "failed"):
        assert sorted(per_trial[kind].ids) == expected[kind]
        assert per_trial[kind].label.endswith(f"({counts[kind]})")
        assert per_trial[kind].marker == land[kind].marker == kit.OUTCOME_STYLE[kind][0]
    assert per_trial["infeasible"].marker not in (per_trial["fall"].marker, kit.M_STABLE)
    assert len(per_trial["timeout"]) == 0


def block(kind_at, steps, sways):
    """(outcome, step, sway) on a grid; ``kind_at(i, j)`` gives the outcome of node (i, j)."""
    return [
        (kind_at(i, j), float(x), float(y))
        for i, x in enumerate(steps)
        for j, y in enumerate(sways)
    ]


def hull_path(h):
    from matplotlib.path import Path as MPath

    return MPath(np.asarray(h))


def xy(df, ids):
    d = df.set_index("trial")
    return d.loc[list(ids), ["step_size_m", "lateral_sway_m"]].to_numpy(dtype=float)


def test_a_fall_inside_a_cluster_splits_its_hull_and_an_infeasible_plan_does_not(tmp_path):
    # A: 5 × 5 walks, 0.062 × 0.06 of the box apart (linked at eps = 0.08), a fall at the
    # centre. B: 3 × 3 walks elsewhere, an infeasible plan at the centre.
    steps_a, sways_a = 0.03 + 0.009 * np.arange(5), 0.03 + 0.006 * np.arange(5)
    pts = block(lambda i, j: "fall" if (i, j) == (2, 2) else "walk", steps_a, sways_a)
    steps_b, sways_b = 0.11 + 0.009 * np.arange(3), 0.07 + 0.006 * np.arange(3)
    pts += block(lambda i, j: "infeasible" if (i, j) == (1, 1) else "walk", steps_b, sways_b)
    pts += [("fall", 0.10, 0.01), ("fall", 0.02, 0.09)]  # falls outside every cluster
    df = outcome_rows(pts).assign(kind=[k for k, _, _ in pts])
    land = by_name(plot_run(write_store(tmp_path / "run", df.drop(columns="kind"))))
    panel = land["reward_landscape"].panel
    fall_ids = trials_of(df, "fall")
    centre_fall, infeasible = fall_ids[0], trials_of(df, "infeasible")[0]
    a = next(b for b in panel.boxes if centre_fall - 1 in b.members)
    b = next(b for b in panel.boxes if infeasible - 1 in b.members)
    assert (a.size, b.size) == (24, 8)
    assert panel.drawn_boxes == sorted([a, b], key=lambda x: x.label)
    # A's hull held the fall: split into parts that partition its members.
    assert a.falls_inside == (centre_fall,)
    assert len(a.parts) >= 2 and sorted(t for p in a.parts for t in p) == list(a.members)
    assert len(a.hulls) == len(a.parts) and a.text == f"C{a.label} (24)"
    assert any(f"C{a.label}: 1 fall(s) inside" in n for n in panel.notes)
    # No fall of the run inside any drawn outline; each outline holds its part's members
    # and no member of another part.
    for box in (a, b):
        for k, (h, part) in enumerate(zip(box.hulls, box.parts, strict=True)):
            path = hull_path(h)
            assert path.contains_points(xy(df, part)).all()
            assert not path.contains_points(xy(df, fall_ids)).any()
            others = [t for j, p in enumerate(box.parts) if j != k for t in p]
            if others:
                assert not path.contains_points(xy(df, others)).any()
    # B: an infeasible plan is not a fall, so B stays one hull, with the plan inside it.
    assert b.falls_inside == () and b.parts == (b.members,) and len(b.hulls) == 1
    assert hull_path(b.hulls[0]).contains_points(xy(df, [infeasible])).all()


def test_hulls_of_a_messy_run_hold_their_members_and_no_fall(tmp_path):
    """A blob of 120 walks with 30 falls sprinkled through it (seeded)."""
    rng = np.random.default_rng(11)
    walk = rng.normal([0.08, 0.05], [0.012, 0.008], (120, 2))
    fall = rng.normal([0.08, 0.05], [0.012, 0.008], (30, 2))
    pts = [("walk", x, y) for x, y in walk] + [("fall", x, y) for x, y in fall]
    df = outcome_rows(pts)
    fig = by_name(plot_run(write_store(tmp_path / "run", df)))["reward_landscape"]
    falls = xy(df, range(121, 151))
    hulled = [b for b in fig.panel.boxes if not b.isolated]
    assert hulled and any(b.falls_inside for b in hulled)
    for box in hulled:
        assert sorted(t for p in box.parts for t in p) == list(box.members)
        for h, part in zip(box.hulls, box.parts, strict=True):
            path = hull_path(h)
            assert path.contains_points(xy(df, part)).all()
            assert not path.contains_points(falls).any()
    lone = sorted(t for b in fig.panel.boxes if b.isolated for t in b.members)
    assert sorted(fig.series["isolated"].ids) == lone


def test_clusters_of_fewer_than_three_trials_are_isolated_gaits_without_a_label(tmp_path):
    pts = [("walk", 0.03, 0.02), ("walk", 0.035, 0.022)]  # a cluster of 2
    pts += [("walk", 0.10, 0.08), ("walk", 0.105, 0.08), ("walk", 0.10, 0.085)]  # of 3
    pts += [("walk", 0.14, 0.01), ("fall", 0.06, 0.05)]  # a lone gait, a fall
    df = outcome_rows(pts)
    fig = by_name(plot_run(write_store(tmp_path / "run", df)))["reward_landscape"]
    boxes = {b.members: b for b in fig.panel.boxes}
    assert set(boxes) == {(1, 2), (3, 4, 5), (6,)}
    for members in ((1, 2), (6,)):
        b = boxes[members]
        assert b.isolated and b.text == "" and b.hulls == () and b.parts == ()
    three = boxes[(3, 4, 5)]
    assert not three.isolated and three.text == f"C{three.label} (3)"
    assert fig.panel.drawn_boxes == [three]
    assert sorted(fig.series["isolated"].ids) == [1, 2, 6]
    assert hull_path(three.hulls[0]).contains_points(xy(df, three.members)).all()


def test_a_collinear_cluster_is_drawn_as_a_thin_hull(tmp_path):
    pts = [("walk", 0.03 + 0.005 * k, 0.05) for k in range(4)]
    df = outcome_rows(pts)
    fig = by_name(plot_run(write_store(tmp_path / "run", df)))["reward_landscape"]
    (box,) = fig.panel.boxes
    (h,) = box.hulls
    height = h[:, 1].max() - h[:, 1].min()
    width = h[:, 0].max() - h[:, 0].min()
    assert 0.0 < height <= 2 * HULL_PAD * 0.10 + 1e-12  # the pad of the sway range
    assert width == pytest.approx(0.015 + 2 * HULL_PAD * 0.145, rel=1e-3)
    assert hull_path(h).contains_points(xy(df, box.members)).all()


def test_the_landscape_draws_the_hulls_of_the_largest_clusters_only(tmp_path):
    # 15 clusters of 3 walks on a 4 × 4 grid of centres (one of them of 4 walks), far apart.
    centres = [(a, b) for a in (0.1, 0.37, 0.63, 0.9) for b in (0.1, 0.37, 0.63, 0.9)][:15]
    pts = []
    for k, (a, b) in enumerate(centres):
        offsets = [(0, 0), (0.02, 0), (0, 0.02)] + ([(0.02, 0.02)] if k == 7 else [])
        for da, db in offsets:
            pts.append(("walk", 0.005 + (a + da) * 0.145, (b + db) * 0.10))
    df = outcome_rows(pts)
    fig = by_name(plot_run(write_store(tmp_path / "run", df)))["reward_landscape"]
    assert len(fig.panel.boxes) == 15 and not any(b.isolated for b in fig.panel.boxes)
    drawn = fig.panel.drawn_boxes
    assert len(drawn) == MAX_DRAWN_CLUSTERS and max(b.size for b in drawn) == 4
    assert [b.label for b in drawn] == sorted(b.label for b in drawn)


def test_run_data_without_outcomes_derives_them_from_fallen_and_status(run_dir):
    run = load_run_data(run_dir)
    assert run.outcome_counts() == {
        "walk": 20,
        "creep": 0,
        "shuffle": 0,
        "stand": 0,
        "fall": 19,
        "infeasible": 1,
        "failed": 0,
        "timeout": 0,
    }
    assert run.physical_fall.sum() == 19 and run.infeasible.tolist().index(True) == 3
    assert (run.fallen == ~run.stable).all() and run.fallen.sum() == 20  # the reward bit
    bare = dataclasses.replace(run, outcome=None)
    assert bare.outcome.tolist().count("stand") == 20 and bare.outcome[3] == "infeasible"


# --------------------------------------------------------------------------------------------
# Drawing into the caller's axes; what importing the figures loads
# --------------------------------------------------------------------------------------------


def test_figure_functions_draw_into_the_callers_axes_and_write_nothing(run_dir, pattern):
    from matplotlib.figure import Figure

    before = sorted(p.name for p in run_dir.iterdir())
    run = load_run_data(run_dir)
    fig = Figure(figsize=(12, 4))
    ax_trial, ax_land, ax_speed = fig.subplots(1, 3)
    drawn = [
        plot_reward_vs_trial(run, ax=ax_trial),
        plot_reward_landscape(run, ax=ax_land),
        plot_speed_vs_step(run, ax=ax_speed),
    ]
    for fd, ax in zip(drawn, (ax_trial, ax_land, ax_speed), strict=True):
        assert fd.figure is fig and fd.path is None
        assert ax.get_title() == fd.panel.title and ax.collections  # drawn there
    assert len(drawn[0].series["walk"]) == 20 and len(drawn[1].panel.boxes) == 2
    assert len(fig.axes) == 4  # the three axes and the landscape's colour bar
    two = Figure().subplots(2, 1)
    fd = plot_pattern(pattern, axes=two)
    assert fd.figure is two[0].figure and fd.path is None
    assert set(fd.panels) == {"sagittal", "lateral"} and two[0].get_lines()
    assert sorted(p.name for p in run_dir.iterdir()) == before  # no file written


def test_a_figure_of_its_own_is_returned_and_written_only_when_asked(run_dir, tmp_path):
    from matplotlib.figure import Figure

    run = load_run_data(run_dir)
    fd = plot_speed_vs_step(run)
    assert isinstance(fd.figure, Figure) and fd.path is None
    out = tmp_path / "speed.svg"
    assert plot_speed_vs_step(run, out).path == out and out.is_file()


def test_importing_the_figures_loads_neither_the_engine_nor_pyplot_nor_sets_a_backend():
    code = (
        "import sys, matplotlib\n"
        "before = matplotlib.rcParams._get_backend_or_none()\n"
        "import comanwalk.figures.search, comanwalk.figures.landscape, comanwalk.figures.pattern\n"
        "import comanwalk.figures.snapshots, comanwalk.figures.viewer\n"
        "after = matplotlib.rcParams._get_backend_or_none()\n"
        "loaded = [m for m in ('pybullet', 'matplotlib.pyplot', 'typer') if m in sys.modules]\n"
        "print(loaded, before == after)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["[]", "True"], out.stdout


# --------------------------------------------------------------------------------------------
# Walking gaits in sight, cluster labels off the markers
# --------------------------------------------------------------------------------------------

RESULTS = Path(__file__).resolve().parents[2] / "results"
STOOD = ("walk", "creep", "shuffle", "stand")


def _colour_hexes(coll) -> set[str]:
    from matplotlib.colors import to_hex

    cols = [*np.asarray(coll.get_facecolor()).reshape(-1, 4)]
    cols += [*np.asarray(coll.get_edgecolor()).reshape(-1, 4)]
    return {to_hex(c) for c in cols if c[3] > 0}


@pytest.mark.parametrize("figure", ["reward_landscape", "reward_vs_trial", "speed_vs_step"])
def test_the_walks_are_drawn_last_larger_and_edged_in_a_colour_of_their_own(
    tmp_path, mixed, figure
):
    """In each run figure the walking gaits' scatter is drawn after (and above) every other
    marker of a trial that stood and every hull, at least 1.8 times their size [pt²], edged
    in kit.C_WALK, a colour no other series of the figure uses (face or edge)."""
    figs = by_name(plot_run(write_store(tmp_path / "run", mixed.drop(columns="kind"))))
    fd = figs[figure]
    ax = fd.figure.axes[0]
    s = fd.series
    walk = s["walk"]
    assert sorted(walk.ids) == trials_of(mixed, "walk") and len(walk) == 6
    assert walk.edgecolors == (kit.C_WALK,)
    others = [k for k in s if k not in ("walk", "best", "isolated", "running_best")]
    for key in others:
        assert walk.zorder > s[key].zorder, key
        assert kit.C_WALK not in s[key].edgecolors, key
    for key in ("creep", "shuffle"):
        assert walk.size >= 1.8 * s[key].size, key
    # The artists: the walks' collection is the last marker collection drawn among the
    # outcomes, its zorder above every patch (the hulls), its colour nowhere else.
    colls = {c.get_label(): c for c in ax.collections}
    mine = colls[walk.label]
    assert mine.get_zorder() == walk.zorder
    assert all(p.get_zorder() < walk.zorder for p in ax.patches)
    outcome_colls = [c for c in ax.collections if c.get_label() in {s[k].label for k in others}]
    assert ax.collections.index(mine) > max(ax.collections.index(c) for c in outcome_colls)
    for c in ax.collections:
        if c is not mine:
            assert kit.C_WALK not in _colour_hexes(c), c.get_label()


def test_the_speed_and_reward_figures_mark_every_outcome_in_a_committed_run():
    """compensated/v0.05-seed3 (68 walk, 23 creep, 11 shuffle, 11 fall, 7 infeasible): each
    stable outcome its own series with the project's marker, the trials and numbers of the
    store, and a legend entry with its count."""
    from comanwalk.outcome.criteria import outcomes
    from comanwalk.runs.store import load_run

    d = RESULTS / "beyond" / "compensated" / "v0.05-seed3"
    df = load_run(d).trials.set_index("trial")
    oc = pd.Series(outcomes(df.reset_index()), index=df.index)
    run = load_run_data(d)
    speed, per_trial = plot_speed_vs_step(run), plot_reward_vs_trial(run)
    counts = {"walk": 68, "creep": 23, "shuffle": 11, "stand": 0}
    for key, n in counts.items():
        ids = sorted(oc.index[oc == key])
        assert len(ids) == n, key
        for fd, y in ((speed, "speed_mps"), (per_trial, "reward")):
            ser = fd.series[key]
            assert sorted(ser.ids) == ids and ser.marker == kit.OUTCOME_STYLE[key][0], key
            np.testing.assert_array_equal(ser.y, df.loc[ser.ids, y].to_numpy())
        np.testing.assert_array_equal(
            speed.series[key].x, df.loc[speed.series[key].ids, "step_size_m"]
        )
        np.testing.assert_array_equal(per_trial.series[key].x, per_trial.series[key].ids)
    for fd in (speed, per_trial):
        texts = [t.get_text() for t in fd.figure.axes[0].get_legend().get_texts()]
        want = [f"{kit.OUTCOME_STYLE[k][1]} ({n})" for k, n in counts.items() if n]
        assert texts[: len(want)] == want  # the stable outcomes first, walk on top
    assert "desired speed V_d = 0.05 m/s" in [
        t.get_text() for t in speed.figure.axes[0].get_legend().get_texts()
    ]


def _drawn_labels(fd):
    """The cluster labels of a landscape as drawn by Agg: text → (annotation, box [px] of its
    white background), with the renderer."""
    import re

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Annotation, Text
    from matplotlib.transforms import Bbox

    fig = fd.figure
    FigureCanvasAgg(fig)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    out = {}
    for a in ax.texts:
        if isinstance(a, Annotation) and re.fullmatch(r"C\d+ \(\d+\)", a.get_text()):
            text = Text.get_window_extent(a, renderer)  # the text alone, not its leader line
            patch = a.get_bbox_patch()
            box = text if patch is None else Bbox.union([text, patch.get_window_extent(renderer)])
            out[a.get_text()] = (a, box)
    return ax, out, renderer


def _marker_paths(ax):
    """Every scatter marker of ``ax`` as drawn: its outline in display pixels, and half its
    line width [px]."""
    from matplotlib.collections import PathCollection
    from matplotlib.transforms import Affine2D

    out = []
    for coll in ax.collections:
        if not isinstance(coll, PathCollection) or not len(coll.get_offsets()):
            continue
        path = coll.get_paths()[0]
        scales = coll.get_transforms()  # one per marker (its size), in pixels
        centres = coll.get_offset_transform().transform(coll.get_offsets())
        lw = float(np.max(coll.get_linewidths())) * ax.figure.dpi / 72 / 2
        for k, (x, y) in enumerate(centres):
            m = scales[k % len(scales)]
            out.append((path.transformed(Affine2D(m).translate(x, y)), lw))
    return out


LABELLED_RUNS = [
    "reproduction/grid-v0.05-20x20",  # a full grid: no room inside, the band above
    "beyond/compensated/grid-v0.15-20x20",
    "reproduction/v0.15-seed2",  # six clusters, one walk
    "beyond/compensated/v0.05-seed1",  # 85 walks
    "beyond/compensated/v0.05-seed3",
    "reproduction/v0.05-seed1",
]


@pytest.mark.parametrize("name", LABELLED_RUNS)
def test_cluster_labels_cover_no_marker_and_no_other_label(name):
    """Each drawn hull's label, its white box measured as Agg draws it, keeps off the outline
    of every marker drawn (the markers' own paths at their sizes, their line widths
    included), off the other labels and the title, inside the axes or the band above them,
    and near its hull's top vertex unless a leader line joins them."""
    from matplotlib.path import Path as MPath
    from matplotlib.transforms import Bbox

    fd = plot_reward_landscape(RESULTS / name)
    ax, labels, renderer = _drawn_labels(fd)
    drawn = fd.panel.drawn_boxes
    assert sorted(labels) == sorted(b.text for b in drawn) and labels
    assert not any("found no place" in n for n in fd.panel.notes)
    markers = _marker_paths(ax)
    assert len(markers) >= sum(len(s) for s in fd.series.values())
    for text, (_, box) in labels.items():
        for path, half in markers:
            grown = Bbox.from_extents(box.x0 - half, box.y0 - half, box.x1 + half, box.y1 + half)
            # A closed marker (●, ■, ▲, ◇, …) covers its inside; × and + only their strokes.
            filled = path.codes is not None and MPath.CLOSEPOLY in path.codes
            hit = path.intersects_bbox(grown, filled=filled)
            assert not hit, f"{name}: {text} covers a marker at {path.vertices.mean(axis=0)}"
    for (t1, (_, b1)), (t2, (_, b2)) in itertools.combinations(labels.items(), 2):
        assert not b1.overlaps(b2), f"{name}: labels {t1} and {t2} overlap"
    frame = ax.get_window_extent(renderer)
    title = ax.title.get_window_extent(renderer)
    band = LABEL_BAND_PT * fd.figure.dpi / 72
    for text, (a, box) in labels.items():
        assert frame.x0 <= box.x0 and box.x1 <= frame.x1, text
        assert frame.y0 <= box.y0 and box.y1 <= frame.y1 + band + 0.5, text
        assert not box.overlaps(title), text
        (b,) = [b for b in drawn if b.text == text]
        hull = b.hulls[0]
        top = ax.transData.transform(hull[np.lexsort((hull[:, 0], -hull[:, 1]))[0]])
        gap = math.hypot(
            max(box.x0 - top[0], 0, top[0] - box.x1), max(box.y0 - top[1], 0, top[1] - box.y1)
        )
        assert a.xy == pytest.approx(tuple(hull[np.lexsort((hull[:, 0], -hull[:, 1]))[0]]))
        if gap > 6 * fd.figure.dpi / 72:  # moved off its vertex: a leader line back to it
            assert a.arrow_patch is not None, text


def test_a_full_grid_puts_its_labels_above_the_axes_and_moves_the_title_up():
    """reproduction/grid-v0.05-20x20 fills the gait box with 400 markers 21 × 17 pt apart: no
    label fits between them, so both go into the band above the axes, the title above it."""
    fd = plot_reward_landscape(RESULTS / "reproduction" / "grid-v0.05-20x20")
    ax, labels, renderer = _drawn_labels(fd)
    assert sorted(labels) == ["C0 (95)", "C1 (7)"]
    frame = ax.get_window_extent(renderer)
    title = ax.title.get_window_extent(renderer)
    for _, box in labels.values():
        assert box.y0 > frame.y1  # above the axes
        assert title.y0 >= box.y1  # and the title above the labels
    # The one walk of the grid is drawn, over the shuffles and the hull.
    walk = fd.series["walk"]
    assert walk.ids.tolist() == [273] and (walk.x[0], walk.y[0]) == pytest.approx(
        (0.1042, 0.0632), abs=1e-4
    )
    assert walk.zorder > max(p.get_zorder() for p in ax.patches)


def test_free_place_takes_the_nearest_hole_and_says_when_there_is_none():
    """Markers 10 pt apart on a grid round an anchor (itself on a marker), a 3 × 3 block of
    them left out to its upper right: no 10 × 6 pt label fits between four markers, so the
    label goes into the hole, at its corner nearest the anchor; a second label goes into the
    hole beside the first. With the whole grid filled and no band, no place is free."""
    from matplotlib.figure import Figure

    from comanwalk.figures import labels as lab

    def axes():
        ax = Figure(figsize=(4, 4), dpi=72).add_axes((0, 0, 1, 1))  # 1 px = 1 pt
        ax.set_xlim(0, 288)
        ax.set_ylim(0, 288)
        return ax

    grid = np.array([(x, y) for x in range(24, 280, 10) for y in range(24, 280, 10)], float)
    hole = np.all((grid >= 164) & (grid <= 184), axis=1)
    assert hole.sum() == 9
    ax = axes()
    ax.scatter(*grid[~hole].T, s=16, marker="o", linewidths=0)  # radius 2 pt
    markers = lab.markers_pt(ax)
    # The disc holds the marker (radius 2 pt; a little more: the curve's control points).
    assert len(markers[0]) == (~hole).sum() and np.all((2.0 <= markers[1]) & (markers[1] < 2.1))
    reach = float(markers[1].max()) + lab.CLEARANCE_PT
    (dx, dy), box, free = lab.free_place(ax, (144.0, 144.0), (10.0, 6.0), markers, [])
    assert free
    # The hole is free from 154 + reach to 194 - reach; on the 1 pt grid of places, the
    # nearest corner starts at the next whole point.
    corner = math.ceil(154 + reach)
    assert box == pytest.approx((corner, corner, corner + 10, corner + 6))
    assert (dx, dy) == pytest.approx((corner + 5 - 144, corner + 3 - 144))
    centres, radii = markers
    ex = np.clip(centres[:, 0], box[0], box[2]) - centres[:, 0]
    ey = np.clip(centres[:, 1], box[1], box[3]) - centres[:, 1]
    assert np.all(np.hypot(ex, ey) >= radii + lab.CLEARANCE_PT)
    (_, _), box2, free2 = lab.free_place(ax, (144.0, 144.0), (10.0, 6.0), markers, [box])
    assert free2 and 154 < min(box2) and max(box2) < 194  # in the hole too
    apart = (
        box2[0] >= box[2] + lab.LABEL_GAP_PT
        or box[0] >= box2[2] + lab.LABEL_GAP_PT
        or box2[1] >= box[3] + lab.LABEL_GAP_PT
        or box[1] >= box2[3] + lab.LABEL_GAP_PT
    )
    assert apart
    full = axes()
    full.scatter(*grid.T, s=16, marker="o", linewidths=0)
    (_, _), _, free = lab.free_place(full, (144.0, 144.0), (10.0, 6.0), lab.markers_pt(full), [])
    assert not free
