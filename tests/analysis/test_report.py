"""Tests of comanwalk.analysis.report: the Pareto front, the ranking (walking gaits by default,
every stable gait on request), the filters, the run summary, the Pareto figure's labels and
scale, and the command."""

from __future__ import annotations

import itertools
import math
import re
from pathlib import Path

import numpy as np
import pytest
from support import invoke

from comanwalk.analysis.report import build_report, pareto_front, summarize_trials
from comanwalk.errors import UsageError
from comanwalk.figures.report import plot_pareto
from comanwalk.figures.search import plot_run
from comanwalk.runs.store import RunStore, load_run

COMMITTED = Path(__file__).resolve().parents[2] / "results" / "reproduction" / "v0.05-seed1"
#: The v0.05-seed1 of before the §5 rerun (tests/data/frozen-v0.05-seed1/ABOUT.md): a crowded
#: Pareto front and far outliers, for the figure's layout.
FROZEN = Path(__file__).resolve().parents[1] / "data" / "frozen-v0.05-seed1"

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
RANKED = [4, 7, 8, 2, 3, 1]  # every stable gait, ascending CoT, ties by trial
FRONT = [1, 2, 4, 7]  # by speed error
WALKING = [7, 8, 3, 1]  # the default ranking: not 2 (creeps), 4 (shuffles)
WALKING_FRONT = [1, 3, 7]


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
    rep = build_report(run_dir, criterion="stable")
    assert rep.criterion == "stable"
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
    assert rep.filters == ["all stable gaits: 7 (5 walk, 1 creep, 1 shuffle)"]


def test_walking_gaits_are_ranked_by_default(run_dir):
    """The cheapest stable gait (trial 4) shuffles and trial 2 creeps: by default neither is
    ranked, so the cheapest gait reported is one that walks."""
    rep = build_report(run_dir)
    assert rep.criterion == "walking"
    assert rep.candidates["trial"].tolist() == WALKING
    assert set(rep.candidates["outcome"]) == {"walk"}
    assert rep.front_trials.tolist() == WALKING_FRONT
    assert rep.filters[0].startswith("walking gaits only: 5 of 7 stable gaits walk (step error ")
    assert rep.filters[0].endswith("criterion='stable' ranks them all")
    same = build_report(run_dir, criterion="walking")
    assert same.candidates["trial"].tolist() == WALKING


def test_walking_only_still_works_but_warns(run_dir):
    with pytest.warns(DeprecationWarning, match="walking_only"):
        walk = build_report(run_dir, walking_only=True)
    assert walk.candidates["trial"].tolist() == WALKING
    with pytest.warns(DeprecationWarning):
        every = build_report(run_dir, walking_only=False)
    assert every.candidates["trial"].tolist() == RANKED
    with pytest.warns(DeprecationWarning), pytest.raises(UsageError, match="walking_only"):
        build_report(run_dir, walking_only=True, criterion="stable")
    with pytest.raises(UsageError, match="^criterion must be one of stable, walking"):
        build_report(run_dir, criterion="creep")


def test_summary_counts_every_trial_whatever_the_filters(run_dir):
    s = build_report(run_dir, max_speed_error_mps=0.0001).summary
    assert (s.n_trials, s.n_stable, s.n_walking, s.n_fell, s.n_infeasible, s.n_not_run) == (
        9, 7, 5, 1, 1, 0,
    )  # fmt: skip
    assert s.outcome_counts == {
        "walk": 5, "creep": 1, "shuffle": 1, "stand": 0, "fall": 1, "infeasible": 1,
        "failed": 0, "timeout": 0,
    }  # fmt: skip
    assert s.last_fall_trial == 5
    # Largest reward: trial 1 (|V - V_d| = 0.5 mm/s), a walk.
    assert (s.best.trial, s.best.outcome) == (1, "walk")
    assert s.best.speed_error_mps == pytest.approx(0.0005)
    assert s.best.reward == pytest.approx(1000 + 1000 * math.exp(-100 * 0.0005**2))
    assert s.fastest_walking.trial == 1 and s.fastest_stable.trial == 1
    assert s.nearest_walking.trial == 1
    assert {k: g.trial for k, g in s.best_by_outcome.items()} == {
        "walk": 1, "creep": 2, "shuffle": 4,
    }  # fmt: skip
    assert s.stable_step_range_m == (0.019, 0.102)  # trials 8 and 2
    assert s.walking_step_range_m == (0.019, 0.100)  # trials 8 and 1
    assert s.stable_sway_range_m == (0.049, 0.061)
    assert s.walking_sway_range_m == (0.049, 0.060)


def test_summary_of_a_committed_run_matches_its_summary_json():
    """Two computations of the same numbers: the report's and the reproduction script's
    (results/reproduction/summary.json, committed with the run)."""
    import json

    doc = json.loads((COMMITTED.parent / "summary.json").read_text())["runs"][COMMITTED.name]
    run = load_run(COMMITTED)
    s = summarize_trials(run.trials)
    assert (s.n_trials, s.n_stable, s.n_walking) == (doc["trials"], doc["stable"], doc["walking"])
    assert (s.n_fell, s.n_infeasible) == (doc["physical_falls"], doc["infeasible"])
    assert s.last_fall_trial == doc["last_physical_fall_trial"]
    assert {k: n for k, n in s.outcome_counts.items() if n} == doc["outcomes"]
    assert s.best.trial == doc["best"]["trial"]
    assert s.best.speed_mps == pytest.approx(doc["best"]["speed_mps"], abs=1e-12)
    for mine, theirs in ((s.fastest_walking, doc["fastest_walking"]),
                         (s.fastest_stable, doc["fastest_stable"])):  # fmt: skip
        assert (mine is None) == (theirs is None)
        assert mine is None or mine.trial == theirs["trial"]
    for mine, theirs in ((s.stable_step_range_m, doc["stable_step_range_m"]),
                         (s.walking_step_range_m, doc["walking_step_range_m"])):  # fmt: skip
        assert (mine is None) == (theirs is None)
        assert mine is None or list(mine) == pytest.approx(theirs, abs=1e-12)


def test_pareto_figure_draws_every_candidate_and_connects_the_front(run_dir, tmp_path):
    rep = build_report(run_dir, criterion="stable")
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
    assert len(s["off_scale"]) == 0  # no outlier: every gait inside the axes
    assert s["gaits"].label == "stable gaits (6)"


def _labels(fd):
    """The drawn trial labels of a Pareto figure: text → window extent [px] (on Agg)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Annotation

    fig = fd.figure
    FigureCanvasAgg(fig)
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    return ax, {a.get_text(): a for a in ax.texts if isinstance(a, Annotation)}, renderer


def test_pareto_labels_of_a_crowded_front_do_not_overlap():
    """v0.05-seed1 ranked over every stable gait: 15 front gaits, 8 of them within 5 mm/s and
    1.2 CoT of each other (the labels used to run into one blob)."""
    rep = build_report(FROZEN, criterion="stable")
    fd = plot_pareto(rep)
    ax, labels, renderer = _labels(fd)
    front = rep.front_trials.tolist()
    assert len(front) == 15
    assert sorted(labels) == sorted(str(t) for t in front)  # every front gait, nothing else
    boxes = {t: a.get_window_extent(renderer) for t, a in labels.items()}
    for (t1, b1), (t2, b2) in itertools.combinations(boxes.items(), 2):
        assert not b1.overlaps(b2), f"labels {t1} and {t2} overlap"
    axes_box = ax.get_window_extent(renderer)
    cand = rep.candidates.set_index("trial")
    points = ax.transData.transform(cand[["speed_error_mps", "cost_of_transport"]].to_numpy())
    px_per_pt = fd.figure.dpi / 72
    for t, b in boxes.items():
        assert axes_box.x0 <= b.x0 and b.x1 <= axes_box.x1, t
        assert axes_box.y0 <= b.y0 and b.y1 <= axes_box.y1, t
        # No label covers the centre of a gait's marker.
        inside = (
            (points[:, 0] > b.x0) & (points[:, 0] < b.x1)
            & (points[:, 1] > b.y0) & (points[:, 1] < b.y1)
        )  # fmt: skip
        assert not inside.any(), f"label {t} covers a marker"
        # ... and each stays near its own point (within 80 pt of the box).
        x, y = ax.transData.transform(cand.loc[int(t), ["speed_error_mps", "cost_of_transport"]])
        dx = max(b.x0 - x, 0, x - b.x1)
        dy = max(b.y0 - y, 0, y - b.y1)
        assert math.hypot(dx, dy) < 80 * px_per_pt, t


def test_far_outliers_are_drawn_on_the_edge_and_noted():
    """v0.05-seed1 over every stable gait: the front spans CoT 2.9-5.0; the 4 gaits above
    CoT 6.69 (the only walk at 15.1 among them) are drawn on the top edge, not scaled to."""
    rep = build_report(FROZEN, criterion="stable")
    fd = plot_pareto(rep)
    cand = rep.candidates.set_index("trial")
    y_top = fd.panel.ylim[1]
    front_cot = cand.loc[rep.front_trials, "cost_of_transport"]
    lo = cand["cost_of_transport"].min()
    assert y_top == pytest.approx(front_cot.max() + 0.75 * (front_cot.max() - lo))
    above = sorted(cand.index[cand["cost_of_transport"] > y_top])
    off = fd.series["off_scale"]
    assert sorted(off.ids.tolist()) == above and len(above) == 4
    np.testing.assert_allclose(off.y, y_top)
    np.testing.assert_allclose(sorted(off.x), sorted(cand.loc[above, "speed_error_mps"]))
    assert any(n.startswith("4 gaits above CoT 6.69") for n in fd.panel.notes)
    # The whole front stays inside the axes.
    assert fd.panel.xlim[1] >= cand.loc[rep.front_trials, "speed_error_mps"].max()
    assert y_top >= front_cot.max()


COMPENSATED = COMMITTED.parents[1] / "beyond" / "compensated" / "v0.05-seed1"


def _off_scale_counts(notes: list[str]) -> dict[str, int]:
    """Where the off-scale notes put how many gaits: top edge, right edge, corner."""
    out = {}
    for n in notes:
        m = re.match(
            r"(\d+) gaits? .* drawn as \u25b3 (?:on|in) the (top edge|right edge|top right corner)",
            n,
        )
        if m:
            assert m[2] not in out, notes  # one note per place
            out[m[2]] = int(m[1])
    return out


@pytest.mark.parametrize(
    ("run", "criterion", "places"),
    [
        # The walking gaits of the compensated run: trial 1 is past both limits; it was noted
        # on the top edge and on the right edge (8 gaits noted, 7 drawn).
        (COMPENSATED, "walking", {"top edge": 1, "right edge": 5, "top right corner": 1}),
        (COMPENSATED, "stable", {"top edge": 1, "right edge": 5, "top right corner": 17}),
        (COMMITTED, "stable", {"right edge": 24, "top right corner": 8}),
        (FROZEN, "stable", {"top edge": 4}),
    ],
)
def test_every_drawn_gait_is_inside_the_axes_and_counted_once(run, criterion, places):
    """The committed runs: no marker past an axis limit (where the axes clipped it away
    under its triangle), each candidate drawn once (a marker inside or a triangle on the
    edge) and each off-scale gait counted once in the notes."""
    rep = build_report(run, criterion=criterion)
    fd = plot_pareto(rep)
    (x0, x1), (y0, y1) = fd.panel.xlim, fd.panel.ylim
    for name, series in fd.series.items():
        assert len(series) > 0 or name == "off_scale"
        assert np.all((series.x >= x0) & (series.x <= x1)), name
        assert np.all((series.y >= y0) & (series.y <= y1)), name
    inside, off = fd.series["gaits"].ids.tolist(), fd.series["off_scale"].ids.tolist()
    trials = rep.candidates["trial"].tolist()
    assert sorted(inside + off) == sorted(trials) and len(set(inside + off)) == len(trials)
    assert set(fd.series["front"].ids.tolist()) <= set(inside)  # the front is never cut
    counts = _off_scale_counts(fd.panel.notes)
    assert counts == places and sum(counts.values()) == len(off)
    # Drawn where the notes say: the corner's at both limits, the edges' at one only.
    o = fd.series["off_scale"]
    at_top, at_right = np.isclose(o.y, y1), np.isclose(o.x, x1)
    assert int((at_top & at_right).sum()) == places.get("top right corner", 0)
    assert int((at_top & ~at_right).sum()) == places.get("top edge", 0)
    assert int((at_right & ~at_top).sum()) == places.get("right edge", 0)
    cand = rep.candidates.set_index("trial")
    assert sorted(off) == sorted(
        cand.index[(cand["speed_error_mps"] > x1) | (cand["cost_of_transport"] > y1)]
    )


def test_pareto_figure_draws_into_a_given_axes_and_writes_nothing(run_dir, tmp_path):
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.subplots()
    before = sorted(tmp_path.rglob("*"))
    rep = build_report(run_dir)
    fd = plot_pareto(rep, ax=ax)
    assert fd.figure is fig and fd.path is None and sorted(tmp_path.rglob("*")) == before
    assert fd.series["front"].ids.tolist() == WALKING_FRONT
    assert fd.series["gaits"].label == "walking gaits (4)"
    assert fd.panel.notes == rep.filters and rep.filters[0].startswith("walking gaits only: ")


def test_cluster_labels_are_those_of_the_reward_landscape(run_dir, tmp_path):
    rep = build_report(run_dir, criterion="stable")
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
    mix = {c.label: c.outcome_counts for c in rep.clusters}
    assert mix[a] == {"walk": 3, "creep": 1} and mix[b] == {"walk": 2, "shuffle": 1}
    top = {c.label: c.best_reward_trial for c in rep.clusters}
    # The largest reward, the smallest |V - V_d|: trial 1; trials 4 and 7 tie (V = 0.040).
    assert top[a] == 1 and top[b] == 4
    # Ranking walking gaits, the cheapest of each cluster is the cheapest that walks.
    walking = {c.label: (c.best_trial, c.candidates) for c in build_report(run_dir).clusters}
    assert walking[a] == (3, 2) and walking[b] == (7, 2)  # trial 9 walks but has no CoT


def test_max_speed_error_narrows_the_candidates(run_dir):
    near = build_report(run_dir, criterion="stable", max_speed_error_mps=0.006)
    assert near.candidates["trial"].tolist() == [2, 3, 1]
    assert near.front_trials.tolist() == [1, 2]
    walk_near = build_report(run_dir, max_speed_error_mps=0.006)
    assert walk_near.candidates["trial"].tolist() == [3, 1]
    none = build_report(run_dir, max_speed_error_mps=0.0001)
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
    r = cli(run_dir, "--all-stable")
    assert r.exit_code == 0, r.output
    assert table_trials(r.stdout) == RANKED
    assert r.stdout.startswith("all stable gaits: 7 (5 walk, 1 creep, 1 shuffle)")
    header = next(line for line in r.stdout.splitlines() if line.lstrip().startswith("rank"))
    for col in ("step_m", "sway_m", "V_mps", "|V-Vd|_mps", "energy_J", "CoT", "cop_margin_mm"):
        assert col in header
    assert "Pareto front" in r.stdout and "trials 1, 2, 4, 7" in r.stdout
    assert "C0:" in r.stdout and "C1:" in r.stdout and "best CoT" in r.stdout
    assert r.stdout.strip().splitlines()[-1] == str(run_dir / "pareto.png")
    assert (run_dir / "pareto.png").is_file()


def test_command_ranks_walking_gaits_by_default(cli, run_dir):
    r = cli(run_dir)
    assert r.exit_code == 0, r.output
    assert table_trials(r.stdout) == WALKING
    assert "4 walking gaits ranked by cost of transport" in r.stdout
    assert "trials 1, 3, 7" in r.stdout
    # The note names the flag that ranks every stable gait.
    assert r.stdout.startswith("walking gaits only: 5 of 7 stable gaits walk")
    assert "--all-stable ranks them all" in r.stdout and "criterion=" not in r.stdout


def test_command_top_limits_the_table(cli, run_dir):
    r = cli(run_dir, "--top", "2")
    assert r.exit_code == 0, r.output
    assert table_trials(r.stdout) == [7, 8]


def test_walking_only_is_deprecated_but_works(cli, run_dir):
    r = cli(run_dir, "--walking-only")
    assert r.exit_code == 0, r.output
    assert table_trials(r.stdout) == WALKING
    assert "comanwalk: warning: --walking-only is deprecated" in r.stderr
    r = cli(run_dir, "--walking-only", "--all-stable")
    assert r.exit_code == 2
    assert r.stderr.strip().splitlines() == [
        "comanwalk: error: --all-stable and --walking-only contradict each other: give one"
    ]


def test_a_run_without_walking_gaits_says_how_to_rank_the_stable_ones(cli, tmp_path):
    rows = [row(1, 0.10, 0.06, 0.05, 2.0, foot=0.03), row(2, 0.02, 0.05, 0.04, 1.0, swing=5.0)]
    d = make_store(tmp_path / "creeps", rows)
    r = cli(d, "--out", tmp_path / "o")
    assert r.exit_code == 0, r.output
    assert "none of the 2 stable gaits walks" in r.stdout
    assert "--all-stable ranks every stable gait" in r.stdout
    assert not (tmp_path / "o" / "pareto.png").exists()
    r = cli(d, "--out", tmp_path / "o", "--all-stable")
    assert r.exit_code == 0, r.output
    assert table_trials(r.stdout) == [2, 1] and (tmp_path / "o" / "pareto.png").is_file()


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
    assert "none of the 1 walking gaits has a cost of transport" in r.stdout
    r = cli(make_store(tmp_path / "still2", [row(1, 0.05, 0.05, 0.0, math.nan)]), "--all-stable")
    assert "none of the 1 stable gaits has a cost of transport" in r.stdout


def test_filters_that_leave_nothing_are_reported_plainly(cli, run_dir):
    r = cli(run_dir, "--max-speed-error", "0")
    assert r.exit_code == 0, r.output
    assert "none of the 7 stable gaits passes the filters" in r.stdout
    # The notes name the flags the user typed (the library's name the parameters).
    assert r.stdout.startswith("walking gaits only: 5 of 7 stable gaits walk")
    assert "--max-speed-error 0: 0 of 5 within" in r.stdout
    assert not (run_dir / "pareto.png").exists()  # nothing to draw


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("{tmp}/missing",), ["does not exist"]),
        (("{run}", "--top", "0"), ["--top"]),
        (("{run}", "--max-speed-error", "-0.1"), ["--max-speed-error"]),
        (("{run}", "--no-snapshots"), ["--no-snapshots", "--html"]),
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
    rep = build_report(path, criterion="stable")
    by = rep.candidates.set_index("trial")
    assert by.loc[1, "com_height_m"] == 0.44 and by.loc[3, "com_height_m"] == 0.53
    assert by.loc[1, "cluster"] == by.loc[2, "cluster"] != by.loc[3, "cluster"]
    res = cli(path, "--all-stable")
    assert res.exit_code == 0
    header = next(line for line in res.output.splitlines() if line.startswith("rank"))
    assert header.split()[2:5] == ["step_m", "sway_m", "com_height_m"]
    assert "0.5300" in res.output and "0.4400" in res.output


def test_the_table_never_prints_a_negative_zero():
    """A creeping gait's speed of -0.00004 m/s rounds to 0.0000 and prints so, without a
    sign (the same rule as the learn summary's numbers)."""
    import pandas as pd

    from comanwalk.analysis.report import CANDIDATE_COLUMNS, format_table

    row = dict.fromkeys(CANDIDATE_COLUMNS, 0.0)
    row.update(trial=7, step_size_m=0.02, lateral_sway_m=0.05, speed_mps=-0.00004,
               speed_error_mps=0.05004, min_cop_margin_m=-0.00001, cluster=-1,
               pareto=False, outcome="creep")  # fmt: skip
    line = format_table(pd.DataFrame([row])).splitlines()[1].split()
    assert line[4] == "0.0000" and line[9] == "0.0"  # V [m/s], cop margin [mm]
    assert "-0.0" not in " ".join(line)
