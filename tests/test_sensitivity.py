"""Tests of comanwalk.sensitivity: the criteria, the line scan on an analytic stability map
(a known stable rectangle: the scan must find its edges within the resolution), the scan of a
stored run on the farm, the command's errors, and one tiny real run.

The analytic trial functions are module-level so that loky workers can unpickle them. Real
trials are shortened (1 step, short holds, 0.5 ms physics step: well under a second each).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from comanwalk import config as cfgmod
from comanwalk import sensitivity as sm
from comanwalk.store import RunStore
from comanwalk.trial import run_trial

BOX = ((0.005, 0.15), (0.0, 0.10))
#: The stable rectangle of the analytic map: step [0.04, 0.11] m × sway [0.03, 0.075] m.
RECT = (0.04, 0.11, 0.03, 0.075)
#: A second stable region, touching the top of the box: step [0.01, 0.025] × sway [0.06, 0.10].
RECT2 = (0.01, 0.025, 0.06, 0.10)

SHORT = {
    "run": {"speed_mps": 0.05, "workers": 2},
    "gait": {"n_steps": 1, "pattern": {"start_hold_s": 0.3, "end_hold_s": 0.2}},
    "sim": {"timestep_s": 0.0005, "settle_s": 0.1},
}


def _inside(step, sway, rect) -> bool:
    return rect[0] <= step <= rect[1] and rect[2] <= sway <= rect[3]


def box_record(step, sway, speed=0.05, *, walking_sway_max=1.0) -> dict:
    """Stable inside RECT or RECT2, fell elsewhere; infeasible above 14 cm of step. Inside,
    the footholds are 3 mm off below ``walking_sway_max`` of sway and 2 cm off above it."""
    if step > 0.14:
        return {
            "status": "infeasible",
            "fell": True,
            "fall_reason": "infeasible plan",
            "error": "a leg cannot reach its foot",
            "speed_mps": 0.0,
            "reward": 0.0,
        }
    ok = _inside(step, sway, RECT) or _inside(step, sway, RECT2)
    return {
        "status": "ok",
        "fell": not ok,
        "fall_reason": "" if ok else "pelvis too low (0.250 m)",
        "speed_mps": speed if ok else 0.01,
        "reward": 2000.0 - 100 * abs(step - 0.08) if ok else 100.0,
        "foothold_error_m": (0.003 if sway <= walking_sway_max else 0.02) if ok else None,
        "max_swing_load_n": 0.0 if ok else None,
        "error": "",
    }


def box_trial(step_size_m, sway_m, speed_mps, cfg, seed=None):
    """The analytic map as a farm trial function (the run_trial signature)."""
    return box_record(step_size_m, sway_m, speed_mps)


def evaluator(fn=box_record):
    calls = []

    def evaluate(points):
        calls.append(list(points))
        return [fn(s, a) for s, a in points]

    return evaluate, calls


class InlineFarm:
    """A farm stand-in running jobs in this process (for the scan logic only)."""

    def __init__(self, fn):
        self.fn = fn
        self.jobs = []

    def run(self, jobs):
        self.jobs += list(jobs)
        return [self.fn(j.step_size_m, j.sway_m) for j in jobs]


def store_run(path: Path, cfg: cfgmod.Config, records: list[dict]) -> Path:
    """A run directory holding ``records`` as its trials (one generation each)."""
    store = RunStore.create(path, {"config": cfgmod.to_dict(cfg), "seed": cfg.run.seed})
    for i, rec in enumerate(records, start=1):
        row = {
            "trial": i,
            "generation": i,
            "desired_speed_mps": cfg.run.speed_mps,
            "speed_mps": 0.0,
            "distance_m": 0.0,
            "energy_j": 0.0,
            "cost_of_transport": math.nan,
            "foothold_error_m": math.nan,
            "sim_time_s": 1.0,
            "wall_time_s": 0.1,
            "parent": None,
            "noise": math.nan,
            "seed": i,
            "error": "",
            "fall_reason": "",
            **{k: v for k, v in rec.items() if v is not None and k != "seed"},
        }
        store.append([row])
    store.unlock()
    return path


def analytic_run(path: Path, points, **kw) -> Path:
    recs = []
    for s, a in points:
        rec = box_record(s, a, **kw)
        recs.append({**rec, "step_size_m": s, "lateral_sway_m": a})
    return store_run(path, cfgmod.from_dict(SHORT), recs)


# ----------------------------------------------------------------------------- criteria


def test_passes_stable_and_walking():
    walk = {"status": "ok", "fell": False, "foothold_error_m": 0.004, "max_swing_load_n": 0.0}
    creep = {**walk, "foothold_error_m": 0.03}
    shuffle = {**walk, "max_swing_load_n": 5.0}
    unknown = {**walk, "foothold_error_m": None}
    fell = {**walk, "fell": True}
    infeasible = {**walk, "status": "infeasible"}
    assert [sm.passes(r) for r in (walk, creep, shuffle, unknown, fell, infeasible)] == [
        True,
        True,
        True,
        True,
        False,
        False,
    ]
    assert [sm.passes(r, "walking") for r in (walk, creep, shuffle, unknown, fell)] == [
        True,
        False,
        False,
        False,
        False,
    ]
    with pytest.raises(sm.SensitivityError, match="criterion"):
        sm.passes(walk, "upright")
    assert sm.outcome(walk) == "walks"
    assert sm.outcome(creep) == "creeps (foothold 30 mm)"
    assert sm.outcome(shuffle).startswith("shuffles")
    assert sm.outcome({**fell, "fall_reason": "trunk tilted"}) == "falls (trunk tilted)"
    assert sm.outcome({**infeasible, "error": "too far"}) == "infeasible (too far)"


# ----------------------------------------------------------------------------- line scan


@pytest.mark.parametrize("resolution, bisections", [(0.05, 2), (0.1, 1), (0.2, 0)])
def test_scan_finds_the_rectangle_edges_within_the_resolution(resolution, bisections):
    evaluate, calls = evaluator()
    centre = (0.08, 0.05)
    res, log, recs = sm.scan_lines(
        [centre], BOX, evaluate, resolution=resolution, bisections=bisections
    )
    assert res[0]["passes"]
    axes = res[0]["axes"]
    for i, name, (lo, hi) in ((0, "step_size_m", RECT[:2]), (1, "lateral_sway_m", RECT[2:])):
        a = axes[name]
        tol = resolution * (BOX[i][1] - BOX[i][0]) / 2**bisections + 1e-12
        assert lo - 1e-12 <= a.interval_m[0] <= lo + tol  # conservative: inside the region
        assert hi - tol <= a.interval_m[1] <= hi + 1e-12
        assert a.bracket_m[0] < lo and a.bracket_m[1] > hi  # the failing probes are outside
        assert a.uncertainty_m <= tol
        assert a.censored == (False, False)
        assert a.limited_by == ("falls (pelvis too low (0.250 m))",) * 2
        assert a.width_m == pytest.approx(a.interval_m[1] - a.interval_m[0])
        assert a.width_fraction == pytest.approx(a.width_m / (BOX[i][1] - BOX[i][0]))
    # Every probe lies on one of the two lines through the centre, inside the box.
    for p in log:
        assert p["step_size_m"] == centre[0] or p["lateral_sway_m"] == centre[1]
        assert BOX[0][0] <= p["step_size_m"] <= BOX[0][1]
        assert BOX[1][0] <= p["lateral_sway_m"] <= BOX[1][1]
    # Generation 0 holds the centre and the first probe of all four lines; later ones ≤ 4.
    assert len(calls[0]) == 5 and all(len(c) <= 4 for c in calls[1:])
    assert len(recs) == sum(len(c) for c in calls)  # no θ simulated twice


def test_scan_stops_at_the_box_edge_and_at_an_infeasible_plan():
    evaluate, _ = evaluator()
    res, _, _ = sm.scan_lines([(0.02, 0.08)], BOX, evaluate, resolution=0.05, bisections=2)
    step, sway = res[0]["axes"]["step_size_m"], res[0]["axes"]["lateral_sway_m"]
    assert sway.interval_m[1] == BOX[1][1] and sway.censored == (False, True)
    assert sway.limited_by[1] == "box edge" and sway.bracket_m[1] is None
    assert abs(sway.interval_m[0] - RECT2[2]) <= 0.05 * 0.1 / 4 + 1e-12
    assert abs(step.interval_m[0] - RECT2[0]) <= 0.05 * 0.145 / 4 + 1e-12
    # Along the step axis from inside RECT, the upper end is a fall, not the planner's limit;
    # with a region reaching the infeasible zone the end says so.
    wide = lambda s, a: box_record(s, a) if s > 0.14 else box_record(0.08, 0.05)  # noqa: E731
    res, _, _ = sm.scan_lines([(0.08, 0.05)], BOX, evaluator(wide)[0], resolution=0.1)
    assert res[0]["axes"]["step_size_m"].limited_by[1].startswith("infeasible")
    assert res[0]["axes"]["step_size_m"].limited_by[0] == "box edge"


def test_scan_drops_a_centre_that_does_not_pass_and_uses_the_criterion():
    evaluate, _ = evaluator(lambda s, a: box_record(s, a, walking_sway_max=0.06))
    res, log, _ = sm.scan_lines(
        [(0.08, 0.05), (0.13, 0.01)], BOX, evaluate, criterion="walking", resolution=0.05
    )
    assert res[1]["passes"] is False and "axes" not in res[1]
    assert not [p for p in log if p["centre"] == 1 and p["role"] != "centre" and p["passes"]]
    sway = res[0]["axes"]["lateral_sway_m"]  # walking ends where the footholds drift
    assert sway.interval_m[1] <= 0.06 + 1e-12 and sway.limited_by[1].startswith("creeps")
    assert sway.interval_m[1] >= 0.06 - 0.005 / 4 - 1e-12


def test_scan_rejects_bad_arguments():
    evaluate, _ = evaluator()
    for kw, text in (
        ({"resolution": 0.0}, "resolution"),
        ({"resolution": 1.5}, "resolution"),
        ({"bisections": -1}, "bisections"),
        ({"criterion": "upright"}, "criterion"),
    ):
        with pytest.raises(sm.SensitivityError, match=text):
            sm.scan_lines([(0.08, 0.05)], BOX, evaluate, **kw)


# ----------------------------------------------------------------------------- a stored run


@pytest.fixture(scope="module")
def box_run(tmp_path_factory) -> Path:
    """A stored run of the analytic map: two clusters (RECT best, RECT2) and some falls."""
    points = [(0.08, 0.05), (0.085, 0.052), (0.02, 0.08), (0.12, 0.02), (0.03, 0.01)]
    return analytic_run(tmp_path_factory.mktemp("box") / "run", points)


def test_scan_sensitivity_on_the_farm(box_run, tmp_path):
    res = sm.scan_sensitivity(
        box_run, out_dir=tmp_path, trial_fn=box_trial, workers=2, resolution=0.1, bisections=2
    )
    assert res.n_clusters == 2 and [c.label for c in res.clusters] == [0, 1]
    c0, c1 = res.clusters
    assert c0.trial == 1 and c0.centre == (0.08, 0.05) and c0.centre_outcome == "walks"
    assert c1.trial == 3
    step, sway = c0.axes["step_size_m"], c0.axes["lateral_sway_m"]
    assert abs(step.interval_m[0] - RECT[0]) <= 0.1 * 0.145 / 4 + 1e-12
    assert abs(sway.interval_m[1] - RECT[3]) <= 0.1 * 0.1 / 4 + 1e-12
    assert c0.sway_to_step_ratio == pytest.approx(sway.width_fraction / step.width_fraction)
    assert {p["cluster"] for p in res.probes} == {0, 1}
    doc = json.loads((tmp_path / "sensitivity.json").read_text())
    assert doc["criterion"] == "stable" and doc["resolution"] == 0.1
    assert doc["clusters"][0]["axes"]["step_size_m"]["interval_m"] == list(step.interval_m)
    assert doc["clusters"][1]["axes"]["lateral_sway_m"]["censored"] == [False, True]
    assert len(doc["probes"]) == len(res.probes) and doc["n_simulated"] == res.n_simulated
    assert (tmp_path / "sensitivity.png").stat().st_size > 0
    series = res.figure.series
    assert series["interval_C0_step"].x.tolist() == list(step.interval_m)
    assert series["interval_C0_sway"].y.tolist() == list(sway.interval_m)
    n_probe = sum(p["role"] != "centre" for p in res.probes)
    assert len(series["probes_pass"]) + len(series["probes_fail"]) == n_probe
    assert len(series["stable"]) == 3 and len(series["fallen"]) == 2
    text = sm.format_summary(res)
    assert "C0" in text and "C1" in text and "box edge" in text


def test_scan_sensitivity_cluster_choice_and_walking_centre(tmp_path):
    # Cluster 0's best member creeps (sway above 0.06 creeps); a walking member exists.
    run = analytic_run(
        tmp_path / "run", [(0.08, 0.07), (0.08, 0.05), (0.02, 0.08)], walking_sway_max=0.06
    )
    farm = InlineFarm(lambda s, a: box_record(s, a, walking_sway_max=0.06))
    res = sm.scan_sensitivity(run, criterion="walking", farm=farm, figure=False, resolution=0.2)
    by = {c.label: c for c in res.clusters}
    assert by[0].trial == 2  # the best walking member, not the best (creeping) one
    assert by[1].trial is None and "not scanned" in by[1].note  # RECT2 creeps everywhere
    res = sm.scan_sensitivity(run, cluster=1, farm=InlineFarm(box_record), figure=False)
    assert [c.label for c in res.clusters] == [1]
    res = sm.scan_sensitivity(run, max_clusters=1, farm=InlineFarm(box_record), figure=False)
    assert [c.label for c in res.clusters] == [0] and res.notes
    with pytest.raises(sm.SensitivityError, match="--cluster 5"):
        sm.scan_sensitivity(run, cluster=5, farm=InlineFarm(box_record))
    fallen = analytic_run(tmp_path / "fallen", [(0.12, 0.02)])
    with pytest.raises(sm.SensitivityError, match="no stable trial"):
        sm.scan_sensitivity(fallen, farm=InlineFarm(box_record))


# ----------------------------------------------------------------------------- command

app = typer.Typer(add_completion=False)
app.command()(sm.sensitivity_command)


def cli(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def one_error_line(r) -> str:
    assert r.exit_code == 2, (r.exit_code, r.output)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("comanwalk: error: "), r.stderr
    return lines[0]


def test_command_usage_errors(box_run, tmp_path):
    assert "does not exist" in one_error_line(cli(tmp_path / "nope"))
    assert "--criterion" in one_error_line(cli(box_run, "--criterion", "upright"))
    assert "--resolution" in one_error_line(cli(box_run, "--resolution", "0"))
    assert "--max-clusters" in one_error_line(cli(box_run, "--max-clusters", "0"))
    assert "--bisect" in one_error_line(cli(box_run, "--bisect", "-1"))
    assert "--cluster 7" in one_error_line(cli(box_run, "--cluster", "7", "--out", tmp_path))
    (tmp_path / "file").write_text("x")
    assert "not a directory" in one_error_line(cli(box_run, "--out", tmp_path / "file"))


@pytest.mark.slow
def test_tiny_real_run(tmp_path):
    """Two real shortened trials stored as a run; a coarse scan of its best cluster."""
    cfg = cfgmod.from_dict(SHORT)
    recs = [run_trial(s, a, 0.05, cfg) for s, a in ((0.10, 0.06), (0.10, 0.0))]
    assert not recs[0]["fell"] and recs[1]["fell"]
    run = store_run(tmp_path / "run", cfg, recs)
    r = cli(run, "--cluster", "0", "--resolution", "0.5", "--bisect", "1", "--quiet")
    assert r.exit_code == 0, r.output
    doc = json.loads((run / "sensitivity.json").read_text())
    (c,) = doc["clusters"]
    assert c["trial"] == 1 and c["centre_passes"] is True
    for name, centre in (("step_size_m", 0.10), ("lateral_sway_m", 0.06)):
        lo, hi = c["axes"][name]["interval_m"]
        assert lo <= centre <= hi
    # The stored fall at sway 0 is on the sway line: the low sway end is a fall.
    assert c["axes"]["lateral_sway_m"]["limited_by"][0].startswith("falls")
    assert all(p["status"] in ("ok", "infeasible") for p in doc["probes"])
    assert (run / "sensitivity.png").exists()
    assert "sway/step width ratio" in r.output
    assert np.isfinite(doc["wall_time_s"])
