"""Tests of comanwalk.search.baselines and comanwalk.runs.compare.

The adapters are tested on analytic rewards (no simulation): they stay in the box, the same
seed gives the same points, ask/tell is enforced. The pipeline runs end to end once on the
shortened simulated trial of tests/test_learn.py (2 methods x 1 seed x 4 trials), and on a
cheap injected trial function for resume and for a missing library.
"""

from __future__ import annotations

import io
import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from support import TINY_RUN_TOML, assert_one_line_error, invoke

from comanwalk import config as cfgmod
from comanwalk.config import Config
from comanwalk.errors import UsageError
from comanwalk.figures.compare import plot_compare
from comanwalk.outcome.criteria import stable_mask
from comanwalk.runs import compare as cm
from comanwalk.runs import learn as lm
from comanwalk.runs.columns import COLUMNS, arrow_schema
from comanwalk.runs.compare_table import TABLE_COLUMNS, format_table, run_summary, table
from comanwalk.runs.farm import Farm
from comanwalk.runs.jobs import trial_seed
from comanwalk.runs.store import META_FILE, TRIALS_FILE, read_meta, read_trials
from comanwalk.search import baselines as bl

AVAILABLE = [m for m in bl.METHODS if bl.missing_library(m) is None]
BOX = ((-5.0, 5.0), (0.0, 0.1))  # not the gait box: units differ by 100x


def corner_reward(th: np.ndarray) -> np.ndarray:
    """Largest at the box's (high, high) corner, so the searches press against two faces."""
    u = (th - np.array([-5.0, 0.0])) / np.array([10.0, 0.1])
    return 2000.0 - 1000.0 * ((u[:, 0] - 1.2) ** 2 + (u[:, 1] - 1.1) ** 2)


def drive(opt, budget: int, batch: int, fn=corner_reward) -> np.ndarray:
    """Run an adapter to its budget in generations of ``batch``; all asked points, in order."""
    points = []
    while opt.n_asked < budget:
        th = opt.ask(min(batch, budget - opt.n_asked))
        points.append(th)
        opt.tell(th, fn(th))
    return np.concatenate(points)


def small_cfg(**run) -> Config:
    return cfgmod.with_overrides(
        Config(), {"run": {"trials": 10, "workers": 1, **run}, "rlpf": {"n_init": 4}}
    )


# Trial function injected into the workers (module level: picklable by reference).
def fake_trial(step_size_m, sway_m, speed_mps, cfg, seed=None):
    """Cheap and deterministic: falls at small sway, speed peaks at 9 cm steps."""
    fell = bool(sway_m < 0.03)
    v = speed_mps * float(np.exp(-(((step_size_m - 0.09) / 0.05) ** 2)))
    r = (0.0 if fell else 1000.0) + 1000.0 * float(np.exp(-100.0 * (speed_mps - v) ** 2))
    return {"status": "ok", "fell": fell, "speed_mps": v, "reward": r, "wall_time_s": 0.0}


@pytest.fixture(scope="module")
def fake_farm():
    """One farm of cheap trials shared by the tests that do not simulate."""
    with Farm(small_cfg(), workers=1, trial_fn=fake_trial) as farm:
        yield farm


# ----------------------------------------------------------------------------- adapters


@pytest.mark.parametrize("method", AVAILABLE)
def test_adapter_stays_in_the_box(method):
    cfg = small_cfg()
    opt = bl.make_optimizer(method, BOX, 23, seed=1, batch=3, rlpf=cfg.rlpf)  # last generation: 2
    pts = drive(opt, 23, 3)
    assert pts.shape == (23, 2) and opt.n_told == 23
    low, high = np.array(BOX).T
    assert np.all(pts >= low) and np.all(pts <= high)
    assert np.all(np.isfinite(pts))
    # Pressed against the (high, high) corner, the searches still spread over the box.
    assert np.ptp(pts[:, 0]) > 1.0 and np.ptp(pts[:, 1]) > 0.01


@pytest.mark.parametrize("method", AVAILABLE)
def test_adapter_is_deterministic_per_seed(method):
    cfg = small_cfg()
    a = drive(bl.make_optimizer(method, BOX, 20, 5, 2, cfg.rlpf), 20, 2)
    b = drive(bl.make_optimizer(method, BOX, 20, 5, 2, cfg.rlpf), 20, 2)
    c = drive(bl.make_optimizer(method, BOX, 20, 6, 2, cfg.rlpf), 20, 2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_same_seed_same_initial_design():
    cfg = small_cfg()  # n_init = 4
    first = {m: drive(bl.make_optimizer(m, BOX, 8, 7, 2, cfg.rlpf), 8, 2)[:4] for m in AVAILABLE}
    for m in set(AVAILABLE) - {"cmaes"}:
        np.testing.assert_array_equal(first[m], first["rlpf"], err_msg=m)
    if "cmaes" in AVAILABLE:
        opt = bl.make_optimizer("cmaes", BOX, 8, 7, 2, cfg.rlpf)
        np.testing.assert_array_equal(opt.starts[0], first["rlpf"][0])


def test_cmaes_does_not_touch_the_global_random_state():
    if "cmaes" not in AVAILABLE:
        pytest.skip("cma is not installed")
    state = np.random.get_state()[1].copy()
    drive(bl.make_optimizer("cmaes", BOX, 12, 0, 2), 12, 2)
    np.testing.assert_array_equal(np.random.get_state()[1], state)


def test_cmaes_restarts_on_a_flat_reward_and_uses_the_whole_budget():
    if "cmaes" not in AVAILABLE:
        pytest.skip("cma is not installed")
    opt = bl.make_optimizer("cmaes", BOX, 60, 0, 2)
    pts = drive(opt, 60, 2, fn=lambda th: np.full(len(th), 1000.0))
    assert opt.n_told == 60 and opt.restarts >= 1
    assert opt.settings["restarts"] == opt.restarts
    assert opt.popsize % 2 == 0
    assert len(np.unique(pts, axis=0)) == 60


def test_the_rlpf_adapter_is_the_learn_optimizer():
    cfg = small_cfg(seed=3)
    a = drive(bl.make_optimizer("rlpf", cfg.gait.bounds, 10, 3, 2, cfg.rlpf), 10, 2)
    b = drive(lm.make_optimizer(cfg), 10, 2)
    np.testing.assert_array_equal(a, b)


def test_adapters_enforce_ask_then_tell():
    opt = bl.make_optimizer("random", BOX, 4, 0, 2)
    th = opt.ask(2)
    with pytest.raises(RuntimeError, match="tell the previous batch"):
        opt.ask(2)
    with pytest.raises(ValueError, match="exactly the points"):
        opt.tell(th[::-1], [1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        opt.tell(th, [1.0, np.nan])
    opt.tell(th, [1.0, 2.0])
    with pytest.raises(ValueError, match="budget"):
        opt.ask(3)
    with pytest.raises(ValueError, match="unknown method"):
        bl.make_optimizer("nelder-mead", BOX, 4, 0, 2)


# ----------------------------------------------------------------------------- missing library


def test_a_missing_library_is_skipped_with_a_note(monkeypatch, tmp_path, fake_farm):
    monkeypatch.setitem(sys.modules, "optuna", None)  # `import optuna` now raises ImportError
    note = bl.missing_library("tpe")
    assert note and "optuna" in note and "comanwalk[baselines]" in note and "\n" not in note
    with pytest.raises(bl.MissingLibraryError, match="optuna"):
        bl.make_optimizer("tpe", BOX, 4, 0, 2)

    buf = io.StringIO()
    res = cm.compare(
        small_cfg(trials=4), "random,tpe", 1, tmp_path / "cmp", farm=fake_farm, progress=buf
    )
    assert [r["method"] for r in res.table] == ["random"]
    assert set(res.skipped) == {"tpe"} and "optuna" in res.skipped["tpe"]
    assert sum("skipping tpe" in line for line in buf.getvalue().splitlines()) == 1
    assert not (tmp_path / "cmp" / "tpe-seed0").exists()
    doc = json.loads((tmp_path / "cmp" / cm.COMPARE_FILE).read_text())
    assert doc["skipped"] == res.skipped and doc["methods"] == ["random"]

    with pytest.raises(UsageError, match="no method left"):
        cm.compare(small_cfg(trials=4), "tpe", 1, tmp_path / "none", farm=fake_farm)


# ----------------------------------------------------------------------------- resume


def test_an_interrupted_comparison_continues_exactly(tmp_path, fake_farm):
    cfg = small_cfg()
    full = cm.compare(cfg, AVAILABLE, 1, tmp_path / "full", farm=fake_farm, quiet=True)
    # A kill after two generations: keep the first 4 of 10 stored rows of every search.
    cut = tmp_path / "cut"
    shutil.copytree(tmp_path / "full", cut)
    (cut / cm.COMPARE_FILE).unlink()
    for m in AVAILABLE:
        d = cm.run_dir(cut, m, 0)
        head = read_trials(d).head(4)
        table = pa.Table.from_pandas(head, schema=arrow_schema(), preserve_index=False)
        pq.write_table(table, d / TRIALS_FILE)
    res = cm.compare(cfg, AVAILABLE, 1, cut, farm=fake_farm, quiet=True)
    for m in AVAILABLE:
        a, b = full.trials[(m, 0)], res.trials[(m, 0)]
        assert len(b) == 10
        pd.testing.assert_frame_equal(a.drop(columns="wall_time_s"), b.drop(columns="wall_time_s"))
        assert len(read_meta(cm.run_dir(cut, m, 0))["sessions"]) == 2
    keep = ("first_stable_trial", "stable_found", "best_reward", "stable_share", "clusters")
    assert [{k: r[k] for k in keep} for r in res.table] == [
        {k: r[k] for k in keep} for r in full.table
    ]


def test_a_directory_of_other_settings_is_refused(tmp_path, fake_farm):
    cm.compare(small_cfg(trials=4), "random", 1, tmp_path / "c", farm=fake_farm, quiet=True)
    with pytest.raises(UsageError, match="run.trials"):
        cm.compare(small_cfg(trials=6), "random", 1, tmp_path / "c", farm=fake_farm)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match="holds no comparison"):
        cm.compare(small_cfg(trials=4), "random", 1, tmp_path / "other", farm=fake_farm)
    other_model = cfgmod.with_overrides(small_cfg(), {"gait": {"n_steps": 2}})
    with pytest.raises(UsageError, match="another configuration"):
        cm.compare(other_model, "random", 1, tmp_path / "d", farm=fake_farm)


# ----------------------------------------------------------------------------- end to end


@pytest.fixture(scope="module")
def short_toml(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cfg") / "short.toml"
    path.write_text(TINY_RUN_TOML)
    return path


@pytest.fixture(scope="module")
def simulated(short_toml, tmp_path_factory):
    """rlpf and random, seed 0, 4 shortened simulated trials each, through one farm."""
    out = tmp_path_factory.mktemp("cmp") / "cmp"
    cfg = cfgmod.load(short_toml)
    return cfg, cm.compare(cfg, "rlpf,random", 1, out, quiet=True)


def test_compare_runs_every_method_on_the_simulator_and_tabulates(simulated):
    cfg, res = simulated
    assert [r["method"] for r in res.table] == ["rlpf", "random"]
    for row in res.table:
        assert tuple(row) == TABLE_COLUMNS and row["seeds"] == 1
        assert 0.0 < row["best_reward"] <= 2000.0  # eq. (4): c1 + c2 at most
        assert row["wall_time_s"] > 0
    lines = res.text.splitlines()
    assert lines[0].split()[:2] == ["method", "seeds"] and len(lines) == 2 + 2
    doc = json.loads((res.directory / cm.COMPARE_FILE).read_text())
    assert doc["table"] == json.loads(json.dumps(res.table))
    assert [(r["method"], r["seed"]) for r in doc["runs"]] == [("rlpf", 0), ("random", 0)]
    assert not (res.directory / cm.FIGURE_FILE).exists()  # compare() computes; the CLI draws
    fig = plot_compare(res.trials, res.methods, cfg, res.directory / cm.FIGURE_FILE)
    assert len(fig.axes) == 2 and (res.directory / cm.FIGURE_FILE).stat().st_size > 10_000


def test_every_search_is_a_run_directory_with_the_store_schema(simulated):
    cfg, res = simulated
    for method in ("rlpf", "random"):
        d = cm.run_dir(res.directory, method, 0)
        df = read_trials(d)
        meta = read_meta(d)
        assert list(df.columns) == list(COLUMNS) and df["trial"].tolist() == [1, 2, 3, 4]
        assert df["generation"].tolist() == [1, 1, 2, 2]
        assert df["seed"].tolist() == [trial_seed(0, t) for t in range(1, 5)]
        assert (df["desired_speed_mps"] == 0.05).all() and set(df["status"]) <= {"ok", "infeasible"}
        assert meta["compare"]["method"] == method and meta["progress"]["finished"]
        assert meta["config"]["run"]["seed"] == 0 and meta["config"]["gait"]["n_steps"] == 1
        pd.testing.assert_frame_equal(df, res.trials[(method, 0)])
        summary = next(r for r in res.runs if r["method"] == method)
        stable = stable_mask(df)
        assert summary["n_stable"] == int(stable.sum())
        assert summary["best_reward"] == df["reward"].max()
    rand = read_trials(cm.run_dir(res.directory, "random", 0))
    assert rand["parent"].isna().all() and rand["noise"].isna().all()
    # The rlpf search is the learn run of the same configuration and seed.
    rlpf = read_trials(cm.run_dir(res.directory, "rlpf", 0))
    opt = lm.make_optimizer(cfg)
    for _, g in rlpf.groupby("generation"):
        th = opt.ask(len(g))
        np.testing.assert_array_equal(th, g[["step_size_m", "lateral_sway_m"]].to_numpy())
        opt.tell(th, g["reward"].to_numpy())


def test_a_finished_comparison_is_not_run_again(simulated, short_toml):
    cfg, res = simulated
    before = {
        m: (cm.run_dir(res.directory, m, 0) / TRIALS_FILE).stat().st_mtime_ns
        for m in ("rlpf", "random")
    }
    out = invoke(
        "compare",
        *[
            "--config",
            str(short_toml),
            "--seeds",
            "1",
            "--methods",
            "rlpf,random",
            "--out",
            str(res.directory),
            "--quiet",
        ],
    )
    assert out.exit_code == 0, out.output
    assert "method" in out.stdout and "rlpf" in out.stdout and "random" in out.stdout
    after = {
        m: (cm.run_dir(res.directory, m, 0) / TRIALS_FILE).stat().st_mtime_ns
        for m in ("rlpf", "random")
    }
    assert after == before
    assert (cm.run_dir(res.directory, "rlpf", 0) / META_FILE).exists()


# ----------------------------------------------------------------------------- the command


@pytest.mark.parametrize(
    ("args", "text"),
    [
        (["--speed", "0.05", "--methods", "rlpf,hillclimb"], "unknown method 'hillclimb'"),
        (["--speed", "0.05", "--seeds", "0"], "--seeds must be >= 1"),
        (["--seeds", "2"], "--speed is required"),
        (["--speed", "-1"], "--speed must be"),
        (["--speed", "0.05", "--trials", "5"], "rlpf.n_init"),
        (["--speed", "0.05", "--workers", "0"], "--workers"),
        (["--config", "/nonexistent.toml"], "does not exist"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, text, tmp_path):
    out = invoke("compare", *args, "--out", tmp_path / "c")
    assert_one_line_error(out, text)
    assert not (tmp_path / "c").exists()


def test_a_search_stored_before_a_setting_existed_is_taken_as_finished(tmp_path, fake_farm):
    """A run.json written before gait.extra_parameters and sim.sole_height_m existed reads
    with their defaults (as learn --resume reads it): the search is not run again."""
    cfg = small_cfg(trials=4)
    cm.compare(cfg, "random", 1, tmp_path / "c", farm=fake_farm, quiet=True)
    d = cm.run_dir(tmp_path / "c", "random", 0)
    meta = json.loads((d / META_FILE).read_text())
    for layer, key in (("gait", "extra_parameters"), ("sim", "sole_height_m")):
        del meta["config"][layer][key]
    (d / META_FILE).write_text(json.dumps(meta))
    before = (d / TRIALS_FILE).read_bytes()
    res = cm.compare(cfg, "random", 1, tmp_path / "c", farm=fake_farm, quiet=True)
    assert (d / TRIALS_FILE).read_bytes() == before and len(res.trials[("random", 0)]) == 4
    # A stored setting this version does not know is still refused.
    meta["config"]["gait"]["foot_length_m"] = 0.2
    (d / META_FILE).write_text(json.dumps(meta))
    with pytest.raises(UsageError, match="foot_length_m"):
        cm.compare(cfg, "random", 1, tmp_path / "c", farm=fake_farm, quiet=True)


def test_run_summary_counts_walking_gaits_and_simulated_time():
    """Four trials: a walk (CoT 3.0), a cheaper walk far away (2.5), a creep (foothold 2 cm,
    CoT 1.0: not walking, so not the best walking CoT) and a fall."""
    from comanwalk.runs.columns import to_frame

    base = {
        "generation": 1,
        "desired_speed_mps": 0.05,
        "speed_mps": 0.05,
        "distance_m": 0.2,
        "fell": False,
        "fall_reason": "",
        "reward": 2000.0,
        "energy_j": 100.0,
        "wall_time_s": 1.0,
        "status": "ok",
        "error": "",
        "parent": None,
        "noise": math.nan,
        "seed": 1,
        "max_swing_load_n": 0.0,
    }
    rows = [
        dict(
            base,
            trial=1,
            step_size_m=0.10,
            lateral_sway_m=0.06,
            cost_of_transport=3.0,
            foothold_error_m=0.003,
            sim_time_s=7.0,
        ),
        dict(
            base,
            trial=2,
            step_size_m=0.04,
            lateral_sway_m=0.05,
            cost_of_transport=2.5,
            foothold_error_m=0.004,
            sim_time_s=9.0,
        ),
        dict(
            base,
            trial=3,
            step_size_m=0.02,
            lateral_sway_m=0.05,
            cost_of_transport=1.0,
            foothold_error_m=0.02,
            sim_time_s=8.0,
        ),
        dict(
            base,
            trial=4,
            step_size_m=0.10,
            lateral_sway_m=0.0,
            cost_of_transport=math.nan,
            foothold_error_m=math.nan,
            sim_time_s=0.5,
            fell=True,
            fall_reason="pelvis too low",
            reward=500.0,
        ),
    ]
    s = run_summary(to_frame(rows), small_cfg())
    assert (s["n_stable"], s["n_walking"]) == (3, 2)
    assert s["walking_share"] == 0.5 and s["walking_clusters"] == 2
    assert s["best_walking_cot"] == 2.5 and s["sim_time_s"] == 24.5
    row = table(
        [{**s, "method": "random", "wall_time_s": 1.0, "optimizer_time_s": 0.0}], ["random"]
    )[0]
    assert tuple(row) == TABLE_COLUMNS and row["best_walking_cot"] == 2.5
    assert "2.500" in format_table([row], 4)
