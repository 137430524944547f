"""Tests of comanwalk.runs.sweep: the gait map from known stores (no simulation), the model fits, a
tiny real sweep that resumes without re-running a trial, and the usage errors.

The real sweep uses the shortened trial of tests/test_learn.py (1 step, short holds, 0.5 ms
physics step) and 4 trials per speed.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from support import TINY_RUN_TOML, assert_one_line_error, invoke

from comanwalk import config as cfgmod
from comanwalk.errors import UsageError
from comanwalk.figures.gait_map import plot_gait_map
from comanwalk.runs import sweep as sw
from comanwalk.runs.gait_map import DEFAULT_PERIODS_S, FIGURE_FILE, MAP_FILE, fit_models, gait_map
from comanwalk.runs.store import META_FILE, TRIALS_FILE, RunStore, read_trials

# --------------------------------------------------------------------------------------------
# Synthetic stores
# --------------------------------------------------------------------------------------------


def row(trial, vd, step, cot, *, speed=None, fell=False, status="ok", foot=0.004, swing=0.2):
    """A trial row at desired speed ``vd``; reward by eq. (4), CoT as given."""
    stable = not fell and status == "ok"
    v = (vd if speed is None else speed) if status == "ok" else 0.0
    return {
        "trial": trial,
        "generation": trial,
        "step_size_m": step,
        "lateral_sway_m": 0.06,
        "desired_speed_mps": vd,
        "speed_mps": v,
        "distance_m": v * 3.5,
        "fell": bool(fell or status != "ok"),
        "fall_reason": "" if stable else "pelvis too low",
        "reward": (1000.0 if stable else 0.0) + 1000.0 * math.exp(-100.0 * (vd - v) ** 2),
        "energy_j": 10.0 * cot if math.isfinite(cot) else 5.0,
        "cost_of_transport": cot,
        "foothold_error_m": foot,
        "sim_time_s": 10.0,
        "wall_time_s": 2.0,
        "status": status,
        "error": "",
        "parent": None,
        "noise": None,
        "seed": trial,
        "max_swing_load_n": swing,
    }


CREEP = {"foot": 0.03}  # footholds 3 cm off: stable, not walking
SHUFFLE = {"swing": 5.0}  # a loaded swing foot: stable, not walking


def rows_005():
    """0.05 m/s: walks at 8-12 cm (cheapest 10 cm), creeps at 2-4 cm (cheaper still), a fall."""
    vd = 0.05
    return [
        row(1, vd, 0.14, 0.1, fell=True),  # the cheapest of all, but it fell
        row(2, vd, 0.02, 0.5, speed=0.09, **CREEP),  # cheaper than any walk, but creeps
        row(3, vd, 0.08, 2.0, speed=0.049),
        row(4, vd, 0.10, 1.5, speed=0.048),  # the most efficient walk
        row(5, vd, 0.12, 1.8, speed=0.0495),
        row(6, vd, 0.04, 0.9, speed=0.05, **CREEP),  # exactly on speed: best reward
        row(7, vd, 0.06, 1.2, speed=0.051, **SHUFFLE),
    ]


def rows_010():
    """0.10 m/s: stable but never walking; one stable gait without a CoT."""
    vd = 0.10
    return [
        row(1, vd, 0.03, 3.0, speed=0.09, **CREEP),
        row(2, vd, 0.09, 1.0, speed=0.095, **SHUFFLE),  # the cheapest stable gait
        row(3, vd, 0.07, float("nan"), speed=0.0, **CREEP),  # did not move: no CoT
        row(4, vd, 0.12, 0.2, fell=True),
        row(5, vd, 0.15, float("nan"), status="infeasible"),
    ]


def rows_015():
    """0.15 m/s: nothing stable."""
    vd = 0.15
    return [
        row(1, vd, 0.05, 0.3, fell=True),
        row(2, vd, 0.15, float("nan"), status="infeasible"),
        row(3, vd, 0.10, float("nan"), status="failed"),
    ]


def make_store(path: Path, speed: float, rows, trials: int | None = None) -> Path:
    config = {
        "run": {"speed_mps": speed, "seed": 3, "trials": len(rows) if trials is None else trials},
        "gait": {"step_size_bounds_m": [0.005, 0.15], "sway_bounds_m": [0.0, 0.10]},
    }
    s = RunStore.create(path, {"config": config, "seed": 3})
    for r in rows:  # one generation per row
        s.append([r])
    s.unlock()
    return path


@pytest.fixture
def sweep_dir(tmp_path):
    out = tmp_path / "sweep"
    make_store(sw.speed_dir(out, 0.05), 0.05, rows_005())
    make_store(sw.speed_dir(out, 0.10), 0.10, rows_010())
    make_store(sw.speed_dir(out, 0.15), 0.15, rows_015())
    return out


@pytest.fixture(scope="module")
def cli():
    return lambda *args: invoke("sweep", *args)


# --------------------------------------------------------------------------------------------
# The map from known stores
# --------------------------------------------------------------------------------------------


def test_speed_dirs_are_named_by_the_exact_speed():
    assert sw.speed_dir("o", 0.05) == Path("o/v0.05")
    assert sw.speed_dir("o", 0.1) == sw.speed_dir("o", float("0.10")) == Path("o/v0.1")
    assert sw.speed_dir("o", 0.125) == Path("o/v0.125")


def test_gait_map_ranges_and_picks(sweep_dir):
    gm = gait_map(sweep_dir, write=False)
    assert gm.speeds == [0.05, 0.10, 0.15]
    assert gm.json_path is None

    a = gm.entry(0.05)
    assert (a.n_trials, a.budget, a.finished, a.n_stable, a.n_walking) == (7, 7, True, 6, 3)
    assert a.stable_step_range_m == (0.02, 0.12)
    assert a.walking_step_range_m == (0.08, 0.12)
    np.testing.assert_array_equal(a.stable_steps_m, [0.02, 0.04, 0.06, 0.08, 0.10, 0.12])
    # Lowest CoT among the walking gaits: the fallen (0.1) and creeping (0.5, 0.9) ones and the
    # shuffle (1.2) are cheaper but do not count while a gait walks.
    assert a.efficient_among == "walking"
    m = a.most_efficient
    assert (m.trial, m.step_size_m, m.cost_of_transport, m.speed_mps) == (4, 0.10, 1.5, 0.048)
    assert m.walking and m.stable and not m.at_bound
    assert (a.best.trial, a.best.step_size_m, a.best.walking) == (6, 0.04, False)

    b = gm.entry(0.10)
    assert (b.n_stable, b.n_walking) == (3, 0)
    assert b.stable_step_range_m == (0.03, 0.09) and b.walking_step_range_m is None
    assert b.efficient_among == "stable"  # no walking gait: the cheapest stable one
    assert (b.most_efficient.trial, b.most_efficient.cost_of_transport) == (2, 1.0)

    c = gm.entry(0.15)
    assert (c.n_stable, c.n_walking) == (0, 0)
    assert c.stable_step_range_m is None and c.most_efficient is None
    assert c.efficient_among is None and c.best is not None and not c.best.stable

    assert any("no walking gait at 0.1 m/s" in n for n in gm.notes)
    assert any("no stable gait" in n and "0.15" in n for n in gm.notes)
    assert not any("unfinished" in n for n in gm.notes)

    # The fit uses the two speeds with a pick: L* = 0.10 at 0.05 m/s, 0.09 at 0.10 m/s.
    fp = gm.fits["constant_period"]
    t = (0.05 * 0.10 + 0.10 * 0.09) / (0.05**2 + 0.10**2)
    assert fp.params["period_s"] == pytest.approx(t)
    np.testing.assert_allclose(fp.residuals_m, [0.10 - 0.05 * t, 0.09 - 0.10 * t])
    assert fp.dof == 1
    fl = gm.fits["line"]
    assert fl.dof == 0 and fl.rms_m == pytest.approx(0.0, abs=1e-12)
    assert fl.params["slope_s"] == pytest.approx(-0.2)
    assert fl.predict(0.075) == pytest.approx(0.095)


def test_the_gait_map_draws_into_a_callers_axes_without_writing(sweep_dir):
    from matplotlib.figure import Figure

    from comanwalk.figures.gait_map import plot_gait_map

    gm = gait_map(sweep_dir, write=False)
    assert gm.json_path is None
    assert not (sweep_dir / MAP_FILE).exists() and not (sweep_dir / FIGURE_FILE).exists()
    fig = Figure()
    ax = fig.subplots()
    data = plot_gait_map(gm, ax=ax)
    assert data.figure is fig and data.path is None and ax.get_title() == data.title
    assert data.series["stable_range"].x.size == 6 and ax.get_legend() is not None
    assert not (sweep_dir / FIGURE_FILE).exists()
    assert sorted(p.name for p in sweep_dir.iterdir()) == ["v0.05", "v0.1", "v0.15"]


def test_gait_map_writes_json_and_a_figure_of_what_it_found(sweep_dir):
    gm = gait_map(sweep_dir)
    assert gm.json_path == sweep_dir / MAP_FILE
    assert not (sweep_dir / FIGURE_FILE).exists()  # the CLI draws it, or the caller
    figure = plot_gait_map(gm, sweep_dir / FIGURE_FILE)
    with Image.open(sweep_dir / FIGURE_FILE) as im:
        assert im.format == "PNG" and im.size[0] > 600 and im.size[1] > 400
    doc = json.loads(gm.json_path.read_text())
    assert doc["format"] == "comanwalk-gait-map" and doc["figure"] == "gait_map.png"
    by_v = {s["speed_mps"]: s for s in doc["speeds"]}
    assert list(by_v) == [0.05, 0.1, 0.15]
    s = by_v[0.05]
    assert (s["n_stable"], s["n_walking"], s["directory"]) == (6, 3, "v0.05")
    assert s["stable_step_range_m"] == [0.02, 0.12] and s["walking_step_range_m"] == [0.08, 0.12]
    assert s["most_efficient"]["trial"] == 4 and s["most_efficient"]["cost_of_transport"] == 1.5
    assert s["most_efficient"]["speed_mps"] == 0.048 and s["best_by_reward"]["trial"] == 6
    assert by_v[0.15]["most_efficient"] is None and by_v[0.15]["stable_step_range_m"] is None
    assert doc["fits"]["constant_period"]["points"] == 2
    assert len(doc["fits"]["constant_period"]["residuals_m"]) == 2

    p = figure.panel
    assert "[m/s]" in p.xlabel and "[m]" in p.ylabel and "3 speeds" in figure.title
    bars = p.series["stable_range"]
    np.testing.assert_array_equal(bars.x, [0.05, 0.05, np.nan, 0.10, 0.10, np.nan])
    np.testing.assert_array_equal(bars.y, [0.02, 0.12, np.nan, 0.03, 0.09, np.nan])
    walk = p.series["walking_range"]
    np.testing.assert_array_equal(walk.y, [0.08, 0.12, np.nan])
    eff = p.series["efficient_walking"]
    assert eff.ids.tolist() == [4] and eff.x.tolist() == [0.05] and eff.y.tolist() == [0.10]
    assert p.series["efficient_stable"].ids.tolist() == [2]
    assert p.series["no_stable"].x.tolist() == [0.15]
    assert len(p.series["stable_steps"]) == 6 + 3
    for T in DEFAULT_PERIODS_S:  # the guide lines are L = V·T
        g = p.series[f"period_{T:g}"]
        np.testing.assert_allclose(g.y, g.x * T)
    f = p.series["fit_constant_period"]
    np.testing.assert_allclose(f.y, f.x * gm.fits["constant_period"].params["period_s"])


def test_unfinished_runs_and_mixed_configurations_are_noted(tmp_path):
    out = tmp_path / "sweep"
    make_store(sw.speed_dir(out, 0.05), 0.05, rows_005(), trials=10)
    make_store(sw.speed_dir(out, 0.10), 0.10, rows_010())
    gm = gait_map(out, write=False)
    assert not gm.entry(0.05).finished
    assert any("unfinished: 0.05 m/s (7/10)" in n for n in gm.notes)
    assert any("run.trials" in n for n in gm.notes)  # the budgets differ


def test_a_sweep_without_any_stable_gait_still_maps(cli, tmp_path):
    out = tmp_path / "sweep"
    make_store(sw.speed_dir(out, 0.15), 0.15, rows_015())
    (sw.speed_dir(out, 0.2)).mkdir()  # not a run (no run.json): ignored
    gm = gait_map(out)
    assert gm.speeds == [0.15] and gm.fits == {}
    assert plot_gait_map(gm).panel.series["no_stable"].x.tolist() == [0.15]
    r = cli("--out", out, "--no-run")
    assert r.exit_code == 0, r.stderr
    assert "fit: no speed has a stable gait" in r.stdout


def test_fit_models_recovers_known_models_and_states_residuals():
    v = np.array([0.03, 0.05, 0.08, 0.1])
    fits = fit_models(v, 1.6 * v)
    assert fits["constant_period"].params["period_s"] == pytest.approx(1.6)
    assert fits["constant_period"].rms_m == pytest.approx(0.0, abs=1e-12)
    assert fits["line"].params["intercept_m"] == pytest.approx(0.0, abs=1e-12)
    L = np.array([0.06, 0.08, 0.09, 0.11])
    line = fit_models(v, L)["line"]
    b, a = np.polyfit(v, L, 1)
    assert (line.params["intercept_m"], line.params["slope_s"]) == pytest.approx((a, b))
    np.testing.assert_allclose(line.residuals_m, L - (a + b * v))
    assert line.rms_m == pytest.approx(np.sqrt(np.mean((L - (a + b * v)) ** 2)))
    assert line.dof == 2 and "rms" in line.describe()
    # A period fit's residuals are orthogonal to V (the normal equation).
    cp = fit_models(v, L)["constant_period"]
    assert np.dot(cp.residuals_m, v) == pytest.approx(0.0, abs=1e-12)
    assert set(fit_models([0.05], [0.1])) == {"constant_period"}
    assert fit_models([], []) == {}


def test_no_run_redraws_the_map_from_the_stores(cli, sweep_dir):
    before = {p: p.stat().st_mtime_ns for p in sweep_dir.glob("v*/*")}
    r = cli("--out", sweep_dir, "--no-run")
    assert r.exit_code == 0, r.stderr
    assert (sweep_dir / MAP_FILE).is_file() and (sweep_dir / FIGURE_FILE).is_file()
    lines = r.stdout.splitlines()
    assert lines[0].split()[0] == "V_d_mps" and lines[1].split()[0] == "0.05"
    assert "fit constant_period: L = V * T*" in r.stdout and "residuals [mm]" in r.stdout
    assert before == {p: p.stat().st_mtime_ns for p in sweep_dir.glob("v*/*")}


# --------------------------------------------------------------------------------------------
# Usage errors
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "speeds, words",
    [
        ("", "empty"),
        (" ", "empty"),
        ("abc", "not a number"),
        ("0.05,fast", "not a number"),
        ("0.05,,0.1", "empty item"),
        ("0.05,", "empty item"),
        ("0", "> 0"),
        ("-0.05", "> 0"),
        ("nan", "finite"),
        ("inf", "finite"),
        ("0.05,0.05", "repeats"),
        ("0.1,0.10", "repeats"),
    ],
)
def test_bad_speeds_are_one_line_exit_2_and_write_nothing(cli, tmp_path, speeds, words):
    out = tmp_path / "out"
    r = cli(f"--speeds={speeds}", "--out", out)
    assert_one_line_error(r, words, "--speeds")
    assert not out.exists()
    with pytest.raises(UsageError):
        sw.parse_speeds(speeds)


@pytest.mark.parametrize(
    "args, words",
    [
        ((), "--speeds is required"),
        (("--speeds", "0.05", "--trials", "0"), "--trials"),
        (("--speeds", "0.05", "--trials", "5"), "rlpf.n_init (20)"),
        (("--speeds", "0.05", "--seed", "-1"), "--seed"),
        (("--speeds", "0.05", "--workers", "0"), "--workers"),
        (("--speeds", "0.05", "--config", "missing.toml"), "does not exist"),
        (("--no-run",), "no speed run"),
        (("--no-run", "--speeds", "0.05"), "drop --speeds"),
    ],
)
def test_bad_options_are_one_line_exit_2_and_write_nothing(cli, tmp_path, args, words):
    out = tmp_path / "out"
    if "--no-run" in args:
        out.mkdir()
    r = cli(*args, "--out", out)
    assert r.exit_code == 2, r.output
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("comanwalk: error:"), r.stderr
    assert words in lines[0]
    assert not out.exists() or not any(out.iterdir())


def test_out_that_is_not_a_sweep_is_refused(cli, tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    r = cli("--speeds", "0.05", "--out", tmp_path)
    assert r.exit_code == 2 and "holds no sweep" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]
    f = tmp_path / "file"
    f.write_text("")
    r = cli("--speeds", "0.05", "--out", f)
    assert r.exit_code == 2 and "not a directory" in r.stderr
    r = cli("--no-run", "--out", tmp_path / "missing")
    assert r.exit_code == 2 and "does not exist" in r.stderr


# --------------------------------------------------------------------------------------------
# A tiny real sweep
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def short_toml(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cfg") / "short.toml"
    path.write_text(TINY_RUN_TOML)
    return path


def snapshot(out: Path) -> dict:
    """Bytes and mtimes of every run file of a sweep."""
    return {
        p.relative_to(out): (p.read_bytes(), p.stat().st_mtime_ns)
        for p in sorted(out.glob("v*/*"))
        if p.name in (TRIALS_FILE, META_FILE)
    }


@pytest.fixture(scope="module")
def real_sweep(short_toml, tmp_path_factory, cli):
    """0.05 m/s through the API, then 0.05 and 0.08 m/s through the command (0.05 resumed)."""
    out = tmp_path_factory.mktemp("sweep") / "s"
    first = sw.sweep(cfgmod.load(short_toml), [0.05], out, quiet=True)
    after_first = snapshot(out)
    r = cli("--speeds", "0.05,0.08", "--config", short_toml, "--out", out, "--quiet")
    return out, first, after_first, r


def test_a_real_sweep_runs_each_speed_and_writes_the_map(real_sweep):
    out, first, _, r = real_sweep
    assert first.new_trials == 4 and first.speeds == [0.05]
    assert r.exit_code == 0, r.stderr
    for v in (0.05, 0.08):
        d = sw.speed_dir(out, v)
        df = read_trials(d)
        assert len(df) == 4 and set(df["desired_speed_mps"]) == {v}
        cfg = cfgmod.from_dict(json.loads((d / META_FILE).read_text())["config"])
        assert cfg.run.speed_mps == v and cfg.rlpf.n_init == 2 and cfg.run.trials == 4
    doc = json.loads((out / MAP_FILE).read_text())
    assert [s["speed_mps"] for s in doc["speeds"]] == [0.05, 0.08]
    assert all(s["trials"] == 4 and s["finished"] for s in doc["speeds"])
    assert (out / FIGURE_FILE).is_file()
    assert str(out / MAP_FILE) in r.stdout and "V_d_mps" in r.stdout
    # The map agrees with the stores.
    for s in doc["speeds"]:
        df = read_trials(out / s["directory"])
        stable = (~df["fell"]) & (df["status"] == "ok")
        assert s["n_stable"] == int(stable.sum())
        assert s["best_by_reward"]["reward"] == df["reward"].max()


def test_a_second_invocation_runs_no_trial(real_sweep, short_toml, cli):
    out, _, after_first, r = real_sweep
    now = snapshot(out)
    # The finished 0.05 m/s run was left exactly as it was by the second invocation.
    assert {k: v for k, v in now.items() if k.parts[0] == "v0.05"} == after_first
    r = cli("--speeds", "0.05,0.08", "--config", short_toml, "--out", out)
    assert r.exit_code == 0, r.stderr
    assert "already finished" in r.stderr and "left as it is" in r.stderr
    assert snapshot(out) == now
    res = sw.sweep(cfgmod.load(short_toml), "0.08,0.05", out, quiet=True)
    assert res.new_trials == 0 and snapshot(out) == now


def test_a_stored_run_of_another_configuration_is_refused_before_anything_runs(
    real_sweep, short_toml, cli, tmp_path
):
    out = tmp_path / "copy"
    shutil.copytree(real_sweep[0], out)
    before = snapshot(out)
    r = cli("--speeds", "0.05,0.1", "--config", short_toml, "--trials", "6", "--out", out)
    assert r.exit_code == 2, r.output
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and "0.05 m/s" in lines[0] and "--trials = 4, now 6" in lines[0]
    assert not sw.speed_dir(out, 0.1).exists() and snapshot(out) == before
