"""Tests of comanwalk.analysis.report: the Pareto front, the ranking, the filters and the
command."""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import invoke

from comanwalk.analysis.report import build_report, pareto_front
from comanwalk.figures.report import plot_pareto
from comanwalk.figures.search import plot_run
from comanwalk.runs.store import RunStore

V_D = 0.05


def row(trial, step, sway, speed, cot, *, fell=False, status="ok", foot=0.004, swing=0.2):
    """A trial row; reward by eq. (4) (gated reading), distance so that CoT is consistent."""
    stable = not fell and status == "ok"
    v = speed if status == "ok" else 0.0
    return {
        "trial": trial,
        "generation": 1,
        "step_size_m": step,
        "lateral_sway_m": sway,
        "desired_speed_mps": V_D,
        "speed_mps": v,
        "distance_m": v * 3.5,
        "fell": bool(fell or status != "ok"),
        "fall_reason": "" if stable else "pelvis too low",
        "reward": (1000.0 if stable else 0.0) + 1000.0 * math.exp(-100.0 * (V_D - v) ** 2),
        "energy_j": cot * 31.46 * 9.81 * v * 3.5 if math.isfinite(cot) else 5.0,
        "cost_of_transport": cot,
        "foothold_error_m": foot,
        "sim_time_s": 10.0,
        "wall_time_s": 2.0,
        "status": status,
        "error": "" if status == "ok" else "a leg cannot reach its foot",
        "parent": None,
        "noise": None,
        "seed": trial,
        "max_swing_load_n": swing,
        "min_cop_margin_m": 0.012,
    }


# A known set: cluster A around (0.10, 0.06), cluster B around (0.02, 0.05).
#   trial  |V - V_d|  CoT   note
#   1      0.0005     3.0   front
#   2      0.001      2.0   front; creeps (foothold 3 cm)
#   3      0.005      2.5   dominated by 2
#   4      0.010      1.0   front; shuffles (swing load 5 N)
#   5      0.030      0.5   fell: would dominate everything
#   6      -          -     infeasible
#   7      0.010      1.0   front: the same objectives as 4 (a copy is not dominated)
#   8      0.020      1.5   dominated by 4 and 7
#   9      0.050      NaN   stable but did not move: no CoT, left out of the ranking
KNOWN = [
    row(1, 0.100, 0.060, 0.0505, 3.0),
    row(2, 0.102, 0.061, 0.049, 2.0, foot=0.03),
    row(3, 0.098, 0.059, 0.045, 2.5),
    row(4, 0.020, 0.050, 0.040, 1.0, swing=5.0),
    row(5, 0.060, 0.010, 0.020, 0.5, fell=True),
    row(6, 0.150, 0.050, 0.0, math.nan, status="infeasible"),
    row(7, 0.021, 0.051, 0.040, 1.0),
    row(8, 0.019, 0.049, 0.030, 1.5),
    row(9, 0.099, 0.060, 0.0, math.nan),
]
RANKED = [4, 7, 8, 2, 3, 1]  # ascending CoT, ties by trial
FRONT = [1, 2, 4, 7]  # by speed error


def make_store(path, rows, seed=3):
    config = {
        "run": {"speed_mps": V_D, "seed": seed},
        "gait": {"step_size_bounds_m": [0.005, 0.15], "sway_bounds_m": [0.0, 0.10]},
    }
    s = RunStore.create(path, {"config": config, "seed": seed})
    s.append(rows)
    s.unlock()
    return path


@pytest.fixture
def run_dir(tmp_path):
    return make_store(tmp_path / "run", KNOWN)


@pytest.fixture(scope="module")
def cli():
    return lambda *args: invoke("report", *args)


# --------------------------------------------------------------------------------------------
# pareto_front
# --------------------------------------------------------------------------------------------


def dominated(e, c, i):
    """Brute force: is point i dominated by any point?"""
    better_eq = (e <= e[i]) & (c <= c[i])
    strict = (e < e[i]) | (c < c[i])
    return bool(np.any(better_eq & strict))


def test_pareto_front_of_a_known_set():
    e = np.array([0.0, 0.001, 0.005, 0.010, 0.010, 0.020])
    c = np.array([3.0, 2.0, 2.5, 1.0, 1.0, 1.5])
    np.testing.assert_array_equal(pareto_front(e, c), [0, 1, 3, 4])
    assert pareto_front([], []).size == 0
    np.testing.assert_array_equal(pareto_front([0.2], [7.0]), [0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pareto_front_is_non_dominated_and_complete(seed):
    rng = np.random.default_rng(seed)
    e = np.round(rng.uniform(0, 0.05, 300), 3)  # rounding makes ties and copies
    c = np.round(rng.uniform(0.5, 5, 300), 1)
    front = pareto_front(e, c)
    expected = [i for i in range(e.size) if not dominated(e, c, i)]
    assert sorted(front.tolist()) == expected  # exactly the non-dominated points
    assert np.all(np.diff(e[front]) >= 0)  # drawn by increasing speed error
    assert np.all(np.diff(c[front]) <= 0)  # ... and so by non-increasing CoT


def test_pareto_front_refuses_nan_and_mismatched_lengths():
    with pytest.raises(ValueError, match="cot"):
        pareto_front([0.1, 0.2], [1.0, math.nan])
    with pytest.raises(ValueError, match="length"):
        pareto_front([0.1], [1.0, 2.0])


# --------------------------------------------------------------------------------------------
# build_report
# --------------------------------------------------------------------------------------------


def test_report_ranks_stable_gaits_by_cot_and_excludes_fallen(run_dir):
    rep = build_report(run_dir)
    cand = rep.candidates
    assert cand["trial"].tolist() == RANKED
    assert np.all(np.diff(cand["cost_of_transport"]) >= 0)
    assert not {5, 6} & set(cand["trial"])  # fell, infeasible
    assert 9 not in set(cand["trial"])  # stable, but no CoT
    assert any("without a cost of transport" in n for n in rep.notes)
    assert (rep.n_trials, rep.n_stable, rep.n_walking) == (9, 7, 5)
    np.testing.assert_allclose(cand["speed_error_mps"], np.abs(cand["speed_mps"] - V_D))
    assert rep.front_trials.tolist() == FRONT
    assert cand.set_index("trial")["pareto"].to_dict() == {t: t in FRONT for t in RANKED}
    walks = {4: "shuffle", 2: "creep"}
    assert cand.set_index("trial")["outcome"].to_dict() == {t: walks.get(t, "walk") for t in RANKED}


def test_pareto_figure_draws_every_candidate_and_connects_the_front(run_dir, tmp_path):
    rep = build_report(run_dir)
    assert not (run_dir / "pareto.png").exists()  # the report computes, it does not draw
    fd = plot_pareto(rep, tmp_path / "out" / "pareto.png")
    assert fd.path == tmp_path / "out" / "pareto.png" and fd.path.stat().st_size > 5000
    s = fd.series
    assert sorted(s["gaits"].ids.tolist()) == sorted(RANKED)
    assert s["front"].kind == "line" and s["front"].ids.tolist() == FRONT
    cand = rep.candidates.set_index("trial")
    np.testing.assert_allclose(s["front"].x, cand.loc[FRONT, "speed_error_mps"])
    np.testing.assert_allclose(s["front"].y, cand.loc[FRONT, "cost_of_transport"])
    assert "[m/s]" in fd.panel.xlabel and "cost of transport" in fd.panel.ylabel
    assert "0.05 m/s" in fd.title and "9 trials" in fd.title and "seed 3" in fd.title
    assert not (run_dir / "pareto.png").exists()  # another path was given


def test_pareto_figure_draws_into_a_given_axes_and_writes_nothing(run_dir, tmp_path):
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.subplots()
    before = sorted(tmp_path.rglob("*"))
    rep = build_report(run_dir, walking_only=True)
    fd = plot_pareto(rep, ax=ax)
    assert fd.figure is fig and fd.path is None and sorted(tmp_path.rglob("*")) == before
    assert fd.series["front"].ids.tolist() == [1, 3, 7]
    assert fd.panel.notes == rep.filters and rep.filters[0].startswith("walking_only: ")


def test_cluster_labels_are_those_of_the_reward_landscape(run_dir, tmp_path):
    rep = build_report(run_dir)
    landscape = next(
        fd for fd in plot_run(run_dir, tmp_path / "figs") if fd.name == "reward_landscape"
    )
    label = rep.candidates.set_index("trial")["cluster"].to_dict()
    boxes = landscape.panel.boxes
    assert len(boxes) == 2
    for box in boxes:
        for t in box.members:
            if t in label:
                assert label[t] == box.label
    # Per-cluster summary: the cheapest candidate of each cluster (ties to the smaller trial).
    best = {c.label: (c.best_trial, c.best_cot, c.size) for c in rep.clusters}
    a, b = label[1], label[4]
    assert best[a] == (2, 2.0, 4)  # trials 1, 2, 3, 9
    assert best[b] == (4, 1.0, 3)  # trials 4, 7, 8


def test_walking_only_and_max_speed_error_narrow_the_candidates(run_dir):
    walk = build_report(run_dir, walking_only=True)
    assert walk.candidates["trial"].tolist() == [7, 8, 3, 1]  # not 2 (creeps), 4 (shuffles)
    assert walk.front_trials.tolist() == [1, 3, 7]
    near = build_report(run_dir, max_speed_error_mps=0.006)
    assert near.candidates["trial"].tolist() == [2, 3, 1]
    assert near.front_trials.tolist() == [1, 2]
    none = build_report(run_dir, walking_only=True, max_speed_error_mps=0.0001)
    assert none.candidates.empty and none.front_trials.size == 0
    assert none.message == "none of the 7 stable gaits passes the filters"
    with pytest.raises(ValueError, match="^max_speed_error_mps must be"):
        build_report(run_dir, max_speed_error_mps=-1.0)


# --------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------


def table_trials(stdout: str) -> list[int]:
    lines = stdout.splitlines()
    head = next(i for i, line in enumerate(lines) if line.split()[:2] == ["rank", "trial"])
    out = []
    for line in lines[head + 1 :]:
        if not line.strip():
            break
        out.append(int(line.split()[1]))
    return out


def test_command_prints_the_table_ordered_by_cot(cli, run_dir):
    r = cli(run_dir)
    assert r.exit_code == 0, r.output
    assert table_trials(r.stdout) == RANKED
    header = next(line for line in r.stdout.splitlines() if line.lstrip().startswith("rank"))
    for col in ("step_m", "sway_m", "V_mps", "|V-Vd|_mps", "energy_J", "CoT", "cop_margin_mm"):
        assert col in header
    assert "Pareto front" in r.stdout and "trials 1, 2, 4, 7" in r.stdout
    assert "C0:" in r.stdout and "C1:" in r.stdout and "best CoT" in r.stdout
    assert r.stdout.strip().splitlines()[-1] == str(run_dir / "pareto.png")
    assert (run_dir / "pareto.png").is_file()


def test_command_top_limits_the_table(cli, run_dir):
    r = cli(run_dir, "--top", "2", "--walking-only")
    assert r.exit_code == 0, r.output
    assert table_trials(r.stdout) == [7, 8]


def test_no_stable_gait_is_reported_plainly(cli, tmp_path):
    rows = [row(1, 0.05, 0.01, 0.01, 0.5, fell=True), row(2, 0.15, 0.05, 0, 1, status="infeasible")]
    d = make_store(tmp_path / "fallen", rows)
    r = cli(d, "--out", tmp_path / "o")
    assert r.exit_code == 0, r.output
    assert "no stable gait" in r.stdout and "1 fell, 1 infeasible" in r.stdout
    assert "Traceback" not in r.output and not (tmp_path / "o" / "pareto.png").exists()


def test_an_empty_store_and_gaits_that_did_not_move_are_reported_plainly(cli, tmp_path):
    r = cli(make_store(tmp_path / "empty", []))
    assert r.exit_code == 0, r.output
    assert "has no trial yet" in r.stdout
    r = cli(make_store(tmp_path / "still", [row(1, 0.05, 0.05, 0.0, math.nan)]))
    assert r.exit_code == 0, r.output
    assert "none of the 1 stable gaits has a cost of transport" in r.stdout


def test_filters_that_leave_nothing_are_reported_plainly(cli, run_dir):
    r = cli(run_dir, "--max-speed-error", "0", "--walking-only")
    assert r.exit_code == 0, r.output
    assert "none of the 7 stable gaits passes the filters" in r.stdout
    # The notes name the flags the user typed (the library's name the parameters).
    assert r.stdout.startswith("--walking-only: 5 of 7 stable gaits walk")
    assert "--max-speed-error 0: 0 of 5 within" in r.stdout
    assert not (run_dir / "pareto.png").exists()  # nothing to draw


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("{tmp}/missing",), ["does not exist"]),
        (("{run}", "--top", "0"), ["--top"]),
        (("{run}", "--max-speed-error", "-0.1"), ["--max-speed-error"]),
    ],
)
def test_command_errors_are_one_line_exit_2(cli, run_dir, tmp_path, args, words):
    r = cli(*[a.format(tmp=tmp_path, run=run_dir) for a in args])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("comanwalk: error: "), r.stderr
    for w in words:
        assert w in lines[0]


def test_a_search_with_extra_parameters_reports_and_clusters_them(tmp_path, cli):
    """Trials 1 and 3 share θ but differ in CoM height by the whole box: in the 3-D search
    they are two clusters, and the table shows each one's CoM height."""
    rows = [dict(r) for r in KNOWN]
    heights = {1: 0.44, 2: 0.445, 3: 0.53, 4: 0.50, 5: 0.50, 6: 0.50, 7: 0.50, 8: 0.50, 9: 0.50}
    for r in rows:
        r["com_height_m"] = heights[r["trial"]]
    rows[2].update(step_size_m=0.100, lateral_sway_m=0.060)  # trial 3 at trial 1's θ
    path = tmp_path / "run3d"
    config = {
        "run": {"speed_mps": V_D, "seed": 3},
        "gait": {"extra_parameters": ["com_height_m"]},
    }
    s = RunStore.create(path, {"config": config, "seed": 3})
    s.append(rows)
    s.unlock()
    rep = build_report(path)
    by = rep.candidates.set_index("trial")
    assert by.loc[1, "com_height_m"] == 0.44 and by.loc[3, "com_height_m"] == 0.53
    assert by.loc[1, "cluster"] == by.loc[2, "cluster"] != by.loc[3, "cluster"]
    res = cli(path)
    assert res.exit_code == 0
    header = next(line for line in res.output.splitlines() if line.startswith("rank"))
    assert header.split()[2:5] == ["step_m", "sway_m", "com_height_m"]
    assert "0.5300" in res.output and "0.4400" in res.output
