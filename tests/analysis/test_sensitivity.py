"""Tests of comanwalk.analysis.sensitivity: the criteria, the line scan on an analytic stability map
(a known stable rectangle: the scan must find its edges within the resolution), the scan of a
stored run on the farm, searches with extra parameters (a 3-D box, a 5-D ellipsoid, a stored
4-D run: every axis scanned, the extras carried by the jobs), the command's errors, and one
tiny real run.

The analytic trial functions are module-level so that loky workers can unpickle them. Real
trials are shortened (1 step, short holds, 0.5 ms physics step: well under a second each).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from support import compensated_on_the_torque_drive, invoke, short, store_run

from comanwalk import config as cfgmod
from comanwalk.analysis import sensitivity as sm
from comanwalk.analysis.scan import AXES, scan_lines, unit
from comanwalk.analysis.sensitivity_text import format_summary
from comanwalk.errors import UsageError
from comanwalk.figures.sensitivity import plot_sensitivity
from comanwalk.gait.planner import EXTRA_PARAMETERS, GaitConfig
from comanwalk.outcome import criteria
from comanwalk.runs.jobs import TrialJob, job_kwargs, trial_seed
from comanwalk.runs.trial import run_trial

BOX = ((0.005, 0.15), (0.0, 0.10))
#: The stable rectangle of the analytic map: step [0.04, 0.11] m × sway [0.03, 0.075] m.
RECT = (0.04, 0.11, 0.03, 0.075)
#: A second stable region, touching the top of the box: step [0.01, 0.025] × sway [0.06, 0.10].
RECT2 = (0.01, 0.025, 0.06, 0.10)

SHORT = short({"run": {"speed_mps": 0.05, "workers": 2}})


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
    assert [criteria.passes(r) for r in (walk, creep, shuffle, unknown, fell, infeasible)] == [
        True,
        True,
        True,
        True,
        False,
        False,
    ]
    assert [criteria.passes(r, "walking") for r in (walk, creep, shuffle, unknown, fell)] == [
        True,
        False,
        False,
        False,
        False,
    ]
    with pytest.raises(UsageError, match="criterion"):
        criteria.passes(walk, "upright")
    assert criteria.describe(walk) == "walks"
    assert criteria.describe(creep) == "creeps (foothold 30 mm)"
    assert criteria.describe(shuffle).startswith("shuffles")
    assert criteria.describe({**fell, "fall_reason": "trunk tilted"}) == "falls (trunk tilted)"
    assert criteria.describe({**infeasible, "error": "too far"}) == "infeasible (too far)"


# ----------------------------------------------------------------------------- line scan


@pytest.mark.parametrize("resolution, bisections", [(0.05, 2), (0.1, 1), (0.2, 0)])
def test_scan_finds_the_rectangle_edges_within_the_resolution(resolution, bisections):
    evaluate, calls = evaluator()
    centre = (0.08, 0.05)
    res, log, recs = scan_lines(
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
    res, _, _ = scan_lines([(0.02, 0.08)], BOX, evaluate, resolution=0.05, bisections=2)
    step, sway = res[0]["axes"]["step_size_m"], res[0]["axes"]["lateral_sway_m"]
    assert sway.interval_m[1] == BOX[1][1] and sway.censored == (False, True)
    assert sway.limited_by[1] == "box edge" and sway.bracket_m[1] is None
    assert abs(sway.interval_m[0] - RECT2[2]) <= 0.05 * 0.1 / 4 + 1e-12
    assert abs(step.interval_m[0] - RECT2[0]) <= 0.05 * 0.145 / 4 + 1e-12
    # Along the step axis from inside RECT, the upper end is a fall, not the planner's limit;
    # with a region reaching the infeasible zone the end says so.
    wide = lambda s, a: box_record(s, a) if s > 0.14 else box_record(0.08, 0.05)  # noqa: E731
    res, _, _ = scan_lines([(0.08, 0.05)], BOX, evaluator(wide)[0], resolution=0.1)
    assert res[0]["axes"]["step_size_m"].limited_by[1].startswith("infeasible")
    assert res[0]["axes"]["step_size_m"].limited_by[0] == "box edge"


def test_scan_drops_a_centre_that_does_not_pass_and_uses_the_criterion():
    evaluate, _ = evaluator(lambda s, a: box_record(s, a, walking_sway_max=0.06))
    res, log, _ = scan_lines(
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
        with pytest.raises(UsageError, match=text):
            scan_lines([(0.08, 0.05)], BOX, evaluate, **kw)


def test_the_library_names_its_parameters_and_the_command_its_flags(tmp_path):
    run = analytic_run(tmp_path / "run", [(0.08, 0.05)])
    for kw, text, flag in (
        ({"resolution": 0}, "resolution must be in (0, 1]", "--resolution must be"),
        ({"resolution": math.nan}, "resolution must be a number", "--resolution must be"),
        ({"bisections": -1}, "bisections must be an integer", "--bisect must be"),
        ({"max_clusters": 0}, "max_clusters must be at least 1", "--max-clusters must be"),
        ({"criterion": "upright"}, "criterion must be one of", "--criterion must be"),
        ({"cluster": -1}, "cluster = -1 must be a label", "--cluster -1 must be"),
    ):
        with pytest.raises(UsageError) as err:
            sm.scan_sensitivity(run, farm=InlineFarm(box_record), **kw)
        assert str(err.value).startswith(text) and "--" not in str(err.value)
        (key, value), *_ = kw.items()
        option = {"bisections": "--bisect", "max_clusters": "--max-clusters"}.get(key, f"--{key}")
        assert flag in one_error_line(cli(run, option, value, "--quiet"))


# ----------------------------------------------------------------------------- a stored run


@pytest.fixture(scope="module")
def box_run(tmp_path_factory) -> Path:
    """A stored run of the analytic map: two clusters (RECT best, RECT2) and some falls."""
    points = [(0.08, 0.05), (0.085, 0.052), (0.02, 0.08), (0.12, 0.02), (0.03, 0.01)]
    return analytic_run(tmp_path_factory.mktemp("box") / "run", points)


def test_scan_sensitivity_on_the_farm(box_run, tmp_path):
    res = sm.scan_sensitivity(box_run, trial_fn=box_trial, workers=2, resolution=0.1, bisections=2)
    assert not (box_run / "sensitivity.json").exists()  # computed only: nothing written
    assert res.write_json(tmp_path) == tmp_path / "sensitivity.json"
    figure = plot_sensitivity(res, tmp_path / "sensitivity.png")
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
    series = figure.series
    assert series["interval_C0_step"].x.tolist() == list(step.interval_m)
    assert series["interval_C0_sway"].y.tolist() == list(sway.interval_m)
    n_probe = sum(p["role"] != "centre" for p in res.probes)
    assert len(series["probes_pass"]) + len(series["probes_fail"]) == n_probe
    assert len(series["stable"]) == 3 and len(series["fallen"]) == 2
    text = format_summary(res)
    assert "C0" in text and "C1" in text and "box edge" in text


def test_scan_sensitivity_cluster_choice_and_walking_centre(tmp_path):
    # Cluster 0's best member creeps (sway above 0.06 creeps); a walking member exists.
    run = analytic_run(
        tmp_path / "run", [(0.08, 0.07), (0.08, 0.05), (0.02, 0.08)], walking_sway_max=0.06
    )
    farm = InlineFarm(lambda s, a: box_record(s, a, walking_sway_max=0.06))
    res = sm.scan_sensitivity(run, criterion="walking", farm=farm, resolution=0.2)
    by = {c.label: c for c in res.clusters}
    assert by[0].trial == 2  # the best walking member, not the best (creeping) one
    from matplotlib.figure import Figure

    fig = Figure()
    fd = plot_sensitivity(res, ax=fig.subplots())  # into a caller's axes, no file
    assert fd.figure is fig and fd.path is None and set(fd.panels) == {"main"}
    assert sorted(p.name for p in run.iterdir()) == ["run.json", "trials.parquet"]
    assert fd.series["centre_C0"].x.tolist() == [0.08]
    assert by[1].trial is None and "not scanned" in by[1].note  # RECT2 creeps everywhere
    res = sm.scan_sensitivity(run, cluster=1, farm=InlineFarm(box_record))
    assert [c.label for c in res.clusters] == [1]
    res = sm.scan_sensitivity(run, max_clusters=1, farm=InlineFarm(box_record))
    assert [c.label for c in res.clusters] == [0] and res.notes
    assert "(max_clusters)" in res.notes[0]  # the parameter, not the command's flag
    with pytest.raises(UsageError, match="cluster = 5"):
        sm.scan_sensitivity(run, cluster=5, farm=InlineFarm(box_record))
    fallen = analytic_run(tmp_path / "fallen", [(0.12, 0.02)])
    with pytest.raises(UsageError, match="no stable trial"):
        sm.scan_sensitivity(fallen, farm=InlineFarm(box_record))


# ----------------------------------------------------------------------------- N-D searches

#: The extra searched parameters of the 4-D analytic run, and their stable ranges: a CoM
#: height of [0.46, 0.50] m (box 0.44-0.53 m) and a double-support fraction of [0.2, 0.5]
#: (box 0.1-0.6): together with RECT a 4-D stable box.
COM_OK = (0.46, 0.50)
DSF_OK = (0.20, 0.50)
NAMES3 = ("step_size_m", "lateral_sway_m", "com_height_m")
BOX3 = (*BOX, (0.44, 0.53))
NAMES4 = (*NAMES3, "double_support_fraction")
SHORT4 = {
    **SHORT,
    "gait": {**SHORT["gait"], "extra_parameters": ["com_height_m", "double_support_fraction"]},
}


def box4_record(step, sway, com_height_m=0.48, double_support_fraction=0.35) -> dict:
    """box_record, also falling outside COM_OK or DSF_OK; the reward drops 1000 points per
    metre of CoM height away from 0.48 m (so the records show the CoM height they used)."""
    rec = box_record(step, sway)
    if rec["status"] != "ok" or rec["fell"]:
        return rec
    if not (
        COM_OK[0] <= com_height_m <= COM_OK[1] and DSF_OK[0] <= double_support_fraction <= DSF_OK[1]
    ):
        return {
            **rec,
            "fell": True,
            "fall_reason": "trunk tilted",
            "reward": 100.0,
            "foothold_error_m": None,
            "max_swing_load_n": None,
        }
    return {**rec, "reward": rec["reward"] - 1000.0 * abs(com_height_m - 0.48)}


def box4_trial(step_size_m, sway_m, speed_mps, cfg, seed=None, extra=None):
    """The 4-D analytic map as a farm trial function; it needs the ``extra`` of the job."""
    return box4_record(step_size_m, sway_m, **extra)


class RecordingFarm:
    """A farm stand-in recording the jobs and running them in this process with their extras."""

    def __init__(self, fn):
        self.fn = fn
        self.jobs = []

    def run(self, jobs):
        jobs = list(jobs)
        self.jobs += jobs
        return [self.fn(j.step_size_m, j.sway_m, **dict(j.extra)) for j in jobs]


def analytic_run4(path: Path, points) -> Path:
    """A stored 4-D run (SHORT4) of box4_record at ``points`` (step, sway, com, dsf); a None
    coordinate is stored as NaN."""
    recs = []
    for s, a, com, dsf in points:
        rec = box4_record(s, a, 0.48 if com is None else com, 0.35 if dsf is None else dsf)
        recs.append(
            {
                **rec,
                "step_size_m": s,
                "lateral_sway_m": a,
                "com_height_m": com,
                "double_support_fraction": dsf,
            }
        )
    return store_run(path, cfgmod.from_dict(SHORT4), recs)


def test_the_default_axes_are_the_2d_theta():
    assert AXES == ("step_size_m", "lateral_sway_m")
    assert GaitConfig().parameter_names == AXES
    assert [unit(n) for n in NAMES4] == ["m", "m", "m", "-"]


@pytest.mark.parametrize("resolution, bisections", [(0.05, 2), (0.1, 3), (0.25, 0)])
def test_scan_finds_a_3d_box_along_every_axis_within_the_resolution(resolution, bisections):
    calls = []

    def evaluate(points):
        calls.append(list(points))
        assert all(len(p) == 3 for p in points)
        return [box4_record(s, a, com) for s, a, com in points]

    centre = (0.08, 0.05, 0.48)
    res, log, recs = scan_lines(
        [centre], BOX3, evaluate, names=NAMES3, resolution=resolution, bisections=bisections
    )
    assert res[0]["passes"]
    axes = res[0]["axes"]
    assert list(axes) == list(NAMES3)
    for i, (name, (lo, hi)) in enumerate(zip(NAMES3, (RECT[:2], RECT[2:], COM_OK), strict=True)):
        a = axes[name]
        rng = BOX3[i][1] - BOX3[i][0]
        tol = resolution * rng / 2**bisections + 1e-12
        assert a.axis == name and a.unit == "m"
        assert lo - 1e-12 <= a.interval_m[0] <= lo + tol  # conservative: inside the region
        assert hi - tol <= a.interval_m[1] <= hi + 1e-12
        assert a.bracket_m[0] < lo and a.bracket_m[1] > hi
        assert a.uncertainty_m <= tol and a.censored == (False, False)
        assert a.width_fraction == pytest.approx((a.interval_m[1] - a.interval_m[0]) / rng)
    assert axes["com_height_m"].limited_by == ("falls (trunk tilted)",) * 2
    assert axes["step_size_m"].limited_by == ("falls (pelvis too low (0.250 m))",) * 2
    # Every probe moves exactly the coordinate of its axis, all others stay at the centre.
    for p in log:
        moved = [n for n, c in zip(NAMES3, centre, strict=True) if p[n] != c]
        assert moved == ([] if p["role"] == "centre" else [p["axis"]])
    assert {p["axis"] for p in log} == {"", *NAMES3}
    # Generation 0: the centre and the first probe of all six lines; no θ simulated twice.
    assert len(calls[0]) == 7 and all(len(c) <= 6 for c in calls[1:])
    assert len(recs) == sum(len(c) for c in calls)


def test_scan_recovers_the_chords_of_an_ellipsoid_in_a_5d_search():
    gait = GaitConfig(extra_parameters=tuple(EXTRA_PARAMETERS))
    names, box = gait.parameter_names, np.asarray(gait.bounds, dtype=float)
    assert len(names) == 5
    mid, radius = box.mean(axis=1), 0.3 * (box[:, 1] - box[:, 0])  # well inside the box
    start = mid + radius * np.array([0.4, -0.3, 0.2, 0.0, -0.5])

    def evaluate(points):
        return [
            {"status": "ok", "fell": float(np.sum(((np.asarray(p) - mid) / radius) ** 2)) > 1}
            for p in points
        ]

    res, _, _ = scan_lines(
        [tuple(start)], gait.bounds, evaluate, names=names, resolution=0.05, bisections=3
    )
    axes = res[0]["axes"]
    for i, name in enumerate(names):
        others = sum(((start[j] - mid[j]) / radius[j]) ** 2 for j in range(5) if j != i)
        half_chord = radius[i] * math.sqrt(1 - others)
        lo, hi = mid[i] - half_chord, mid[i] + half_chord
        tol = 0.05 * (box[i, 1] - box[i, 0]) / 2**3 + 1e-12
        a = axes[name]
        assert lo - 1e-12 <= a.interval_m[0] <= lo + tol, name
        assert hi - tol <= a.interval_m[1] <= hi + 1e-12, name
        assert a.bracket_m[0] < lo and a.bracket_m[1] > hi
        assert a.unit == ("-" if name == "double_support_fraction" else "m")


def test_scan_lines_checks_the_dimensions():
    evaluate, _ = evaluator()
    with pytest.raises(UsageError, match="names"):
        scan_lines([(0.08, 0.05, 0.48)], BOX3, evaluate)  # N-D needs the names
    with pytest.raises(UsageError, match="names"):
        scan_lines([(0.08, 0.05, 0.48)], BOX3, evaluate, names=AXES)
    with pytest.raises(UsageError, match="3 coordinates"):
        scan_lines([(0.08, 0.05)], BOX3, evaluate, names=NAMES3)


def test_farm_evaluator_builds_jobs_carrying_the_extras():
    farm = RecordingFarm(lambda s, a, **extra: {"status": "ok", "fell": False, **extra})
    evaluate = sm._farm_evaluator(farm, 0.05, 7, NAMES4)
    recs = evaluate([(0.08, 0.05, 0.48, 0.3), (0.09, 0.04, 0.5, 0.2)])
    evaluate([(0.1, 0.06, 0.45, 0.55)])
    j1, j2, j3 = farm.jobs
    assert [j.trial for j in farm.jobs] == [1, 2, 3]  # numbered across calls
    assert [j.seed for j in farm.jobs] == [trial_seed(7, n) for n in (1, 2, 3)]
    assert (j1.step_size_m, j1.sway_m, j1.speed_mps) == (0.08, 0.05, 0.05)
    assert j1.extra == (("com_height_m", 0.48), ("double_support_fraction", 0.3))
    assert j3.extra == (("com_height_m", 0.45), ("double_support_fraction", 0.55))
    assert job_kwargs(j2) == {"extra": {"com_height_m": 0.5, "double_support_fraction": 0.2}}
    assert recs[1]["com_height_m"] == 0.5
    # 2-D: the jobs of before, without extra (2-D trial functions need not accept it).
    flat = RecordingFarm(lambda s, a: {"status": "ok", "fell": False})
    sm._farm_evaluator(flat, 0.05, 7)([(0.08, 0.05)])
    assert flat.jobs == [TrialJob(1, 0.08, 0.05, 0.05, trial_seed(7, 1))]
    assert job_kwargs(flat.jobs[0]) == {}


@pytest.fixture(scope="module")
def run4(tmp_path_factory) -> Path:
    """A stored 4-D run: C0 = trials 1-2 (CoM 0.48 m), C1 = trial 4 (RECT2), C2 = trial 6 —
    at the θ of trial 1 but a CoM height of 0.46 m, its own cluster only in 4-D — and trial 7,
    stable but without stored extras."""
    points = [
        (0.08, 0.05, 0.48, 0.35),
        (0.085, 0.052, 0.48, 0.35),
        (0.08, 0.05, 0.52, 0.35),  # falls: CoM too high
        (0.02, 0.08, 0.47, 0.30),
        (0.12, 0.02, 0.48, 0.35),
        (0.08, 0.05, 0.46, 0.35),
        (0.09, 0.05, None, None),
    ]
    return analytic_run4(tmp_path_factory.mktemp("box4") / "run", points)


def test_scan_sensitivity_of_a_4d_run(run4, tmp_path):
    farm = RecordingFarm(box4_record)
    res = sm.scan_sensitivity(run4, farm=farm, resolution=0.1, bisections=2)
    res.write_json(tmp_path)
    fig = plot_sensitivity(res, tmp_path / "sensitivity.png")
    assert res.names == NAMES4 and len(res.bounds) == 4
    assert res.n_clusters == 3  # trials 1 and 6 share θ: clustered in all 4 dimensions
    assert any("1 stable trial(s) without a value" in n for n in res.notes)
    c0, c1, c2 = res.clusters
    assert (c0.trial, c1.trial, c2.trial) == (1, 4, 6)
    assert c0.centre == (0.08, 0.05, 0.48, 0.35) and c2.centre == (0.08, 0.05, 0.46, 0.35)
    # Each centre is re-simulated with the extras of its stored row.
    centre_jobs = farm.jobs[:3]
    assert [j.extra for j in centre_jobs] == [
        (("com_height_m", 0.48), ("double_support_fraction", 0.35)),
        (("com_height_m", 0.47), ("double_support_fraction", 0.30)),
        (("com_height_m", 0.46), ("double_support_fraction", 0.35)),
    ]
    assert [p["reward"] for p in res.probes if p["role"] == "centre"] == pytest.approx(
        [2000.0, 2000.0 - 6.0 - 10.0, 2000.0 - 20.0]
    )
    assert all(len(j.extra) == 2 for j in farm.jobs)
    assert list(c0.axes) == list(NAMES4)
    for name, (lo, hi), (blo, bhi) in (
        ("com_height_m", COM_OK, (0.44, 0.53)),
        ("double_support_fraction", DSF_OK, (0.1, 0.6)),
    ):
        a = c0.axes[name]
        tol = 0.1 * (bhi - blo) / 4 + 1e-12
        assert lo - 1e-12 <= a.interval_m[0] <= lo + tol
        assert hi - tol <= a.interval_m[1] <= hi + 1e-12
        assert a.limited_by == ("falls (trunk tilted)",) * 2
    assert c0.axes["double_support_fraction"].unit == "-"
    assert c2.axes["com_height_m"].interval_m[0] == 0.46  # it starts on the region's edge
    assert c0.width_fractions == {n: c0.axes[n].width_fraction for n in NAMES4}
    assert c0.sway_to_step_ratio == pytest.approx(
        c0.axes["lateral_sway_m"].width_fraction / c0.axes["step_size_m"].width_fraction
    )
    doc = json.loads((tmp_path / "sensitivity.json").read_text())
    assert doc["parameters"] == list(NAMES4)
    assert doc["units"] == {
        "step_size_m": "m",
        "lateral_sway_m": "m",
        "com_height_m": "m",
        "double_support_fraction": "-",
    }
    assert doc["bounds_m"]["com_height_m"] == [0.44, 0.53]
    assert doc["increments_m"]["double_support_fraction"] == pytest.approx(0.05)
    d0 = doc["clusters"][0]
    assert d0["centre_m"] == [0.08, 0.05, 0.48, 0.35]
    assert d0["axes"]["com_height_m"]["interval_m"] == list(c0.axes["com_height_m"].interval_m)
    assert d0["axes"]["double_support_fraction"]["unit"] == "-"
    assert d0["width_fractions"] == pytest.approx(c0.width_fractions)
    assert {p["axis"] for p in doc["probes"]} == {"", *NAMES4}
    assert all(p["double_support_fraction"] is not None for p in doc["probes"])
    # The figure: the step × sway projection (probes along step and sway only) and the bars.
    assert list(fig.panels) == ["main", "widths"] and "projection of the 4-D search" in fig.title
    n_plane = sum(p["role"] != "centre" and p["axis"] in AXES for p in res.probes)
    assert len(fig.series["probes_pass"]) + len(fig.series["probes_fail"]) == n_plane
    assert n_plane < sum(p["role"] != "centre" for p in res.probes)
    bars = fig.panels["widths"].series
    assert set(bars) == {"width_C0", "width_C1", "width_C2"}
    assert bars["width_C0"].y.tolist() == pytest.approx([c0.width_fractions[n] for n in NAMES4])
    from matplotlib.figure import Figure

    mine = Figure()
    a, b = mine.subplots(1, 2)
    again = plot_sensitivity(res, ax=a, widths_ax=b)  # the caller's two axes
    assert again.figure is mine and again.path is None and list(again.panels) == ["main", "widths"]
    assert again.panels["widths"].series["width_C0"].y.tolist() == bars["width_C0"].y.tolist()
    assert (tmp_path / "sensitivity.png").stat().st_size > 0
    text = format_summary(res)
    assert "at step 8.0 cm, sway 5.0 cm, CoM height 48.0 cm, double support 0.350" in text
    assert "1.00 cm of sway, 0.90 cm of CoM height, 0.050 of double support" in text
    lo, hi = c0.axes["double_support_fraction"].interval_m
    assert f"double support [{lo:.3f}, {hi:.3f}] [-] = " in text
    assert "fraction of the step period [-]" in text and "sway/step width ratio" in text


def test_scan_sensitivity_of_a_4d_run_on_the_farm(run4, tmp_path):
    # The farm passes each job's extras to the trial function (box4_trial needs them).
    res = sm.scan_sensitivity(
        run4,
        cluster=0,
        trial_fn=box4_trial,
        workers=1,
        resolution=0.25,
        bisections=1,
    )
    (c0,) = res.clusters
    assert c0.centre_passes and c0.centre_outcome == "walks"
    com = c0.axes["com_height_m"]
    assert com.bracket_m[0] < COM_OK[0] <= com.interval_m[0] <= 0.48 <= com.interval_m[1]
    assert com.interval_m[1] <= COM_OK[1] < com.bracket_m[1]
    assert all(p["status"] == "ok" for p in res.probes)


# ----------------------------------------------------------------------------- command


def cli(*args):
    return invoke("sensitivity", *args)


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
    """Two real shortened trials stored as a run; a coarse scan of its best cluster (the
    compensated servo, with which the 10 cm / 6 cm gait walks)."""
    cfg = compensated_on_the_torque_drive(cfgmod.from_dict(SHORT))  # 10 cm / 6 cm walks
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
