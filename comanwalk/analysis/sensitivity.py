"""How far can a stable gait's parameters move before the robot falls? (issue 8; paper §5, Fig. 8)

The paper remarks that "lateral sway has less sensitivity on stability compared to the step
length". ``comanwalk sensitivity RUN_DIR`` quantifies it with a *local line scan* around each
cluster of stable gaits of a run, along every searched parameter (``gait.parameter_names``:
step size, lateral sway and the run's ``gait.extra_parameters``, if any):

1. the clusters are those of ``comanwalk plot`` and ``comanwalk report``: the stable trials
   (did not fall, status ``ok``) clustered by :func:`comanwalk.search.clusters.find_clusters` in all
   searched dimensions with the same gait box (``gait.bounds``), rewards, ``eps`` and
   ``min_samples``, so ``C0`` is the ``C0`` box of the reward landscape;
2. the scan starts from the cluster's best member (by reward) that passes the criterion (with
   ``criterion="walking"`` that is the best *walking* member; a cluster without one is not
   scanned) and re-simulates it with all its stored parameters, extras included (a centre
   that no longer passes is reported, not scanned);
3. from there it steps along +/− every parameter axis with all the other parameters fixed at
   the centre's values, in increments of ``resolution`` × the axis' range of the gait box,
   until the box edge or the first probe that fails the criterion; the boundary is then
   bisected ``bisections`` times between the last passing and the first failing probe;
4. every probe is one trial simulated with the run's stored configuration (``run.json``) on
   one :class:`comanwalk.runs.farm.Farm`; the next probe of every open scan line forms one
   generation and runs in parallel.

Criteria (:func:`comanwalk.outcome.criteria.passes`):

``stable``
    did not fall and status ``ok`` (the definition of every other command);
``walking``
    outcome ``walk`` of :mod:`comanwalk.outcome.criteria`: every step within max(1 cm, 20 % of
    its length) of the plan, planted feet not sliding, swing feet off the ground (README,
    "What walks"; the gaits ``comanwalk report`` ranks by default).

Result per cluster and axis: the *stable interval* ``[lo, hi]`` spanned by the passing probes
(conservative: the true edge lies between it and the first failing probe, within ``resolution
× range / 2^bisections`` once bisected), its width and as a fraction of the axis' range, what
ended each side (``box edge`` — the interval is censored there — or the first failing probe's
outcome in words, :func:`comanwalk.outcome.criteria.describe`, e.g. ``falls (pelvis too low
…)``, ``infeasible (…)``, ``creeps (foothold 14 mm)``), and the ratio of the widths as
fractions of the ranges, sway / step: a ratio above 1 means the gait tolerates a larger share
of the sway range than of the step range — what the paper's remark claims. Units: step size,
sway, ``com_height_m`` and ``swing_height_m`` in m, ``double_support_fraction`` as a fraction
of the step period [-] (the JSON keys keep the ``_m`` suffix for every axis; each axis states
its ``unit``); the width fractions compare the axes of any dimension.

The scan is local: it follows the axis-parallel lines through the centre, one per parameter,
and stops at the first failure, so a stable region beyond a hole, or a diagonal extension, is
not seen.

:func:`scan_sensitivity` computes and returns a :class:`SensitivityResult`; nothing is
written unless asked. The command writes ``sensitivity.json``
(:meth:`SensitivityResult.write_json`: every probe, the intervals) and ``sensitivity.png``
(:func:`comanwalk.figures.sensitivity.plot_sensitivity`: the reward landscape of the run with
the step and sway scan lines and their stable intervals — a projection onto step × sway when
extra parameters are searched, then with a second panel of the width fraction per axis and
cluster), in the run directory or ``--out``. The line scan itself is
:func:`comanwalk.analysis.scan.scan_lines`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np
import pandas as pd

from comanwalk.analysis.scan import AXES, AxisInterval, Evaluator, check_steps, scan_lines, unit
from comanwalk.errors import UsageError
from comanwalk.outcome.criteria import (
    WALKING_THRESHOLDS,
    check_criterion,
    describe,
    passes,
    stable_mask,
)
from comanwalk.runs.store import json_safe, load_run
from comanwalk.search.clusters import cluster_rows

if TYPE_CHECKING:  # the simulator is imported only when a scan runs
    from comanwalk.config import Config
    from comanwalk.runs.farm import Farm
    from comanwalk.runs.jobs import TrialFn

__all__ = [
    "JSON_FILE",
    "FIGURE_FILE",
    "ClusterSensitivity",
    "SensitivityResult",
    "scan_sensitivity",
]

#: Output files.
JSON_FILE = "sensitivity.json"
FIGURE_FILE = "sensitivity.png"

# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ClusterSensitivity:
    """The local sensitivity of one cluster of stable gaits.

    Attributes:
        label: the cluster's label (as in the reward landscape); size: its stable trials.
        trial: the stored trial the scan started from (``None``: no member passes the
            criterion); centre: its θ, one value per scanned parameter (step size [m], sway
            [m], then the run's extra parameters, in ``gait.parameter_names`` order).
        centre_passes: whether its re-simulation passes the criterion.
        centre_outcome: :func:`~comanwalk.outcome.criteria.describe` of that re-simulation
            ("" if not simulated).
        axes: per scanned parameter its :class:`AxisInterval` (empty if not scanned).
        sway_to_step_ratio: width fraction of the sway interval / that of the step interval
            (``None`` if not scanned or the step width is zero).
        note: why a cluster was not scanned ("" if it was).
    """

    label: int
    size: int
    trial: int | None
    centre: tuple[float, ...] | None
    centre_passes: bool
    centre_outcome: str
    axes: dict[str, AxisInterval] = field(default_factory=dict)
    sway_to_step_ratio: float | None = None
    note: str = ""

    @property
    def width_fractions(self) -> dict[str, float]:
        """The width of every axis' interval as a fraction of its range (empty if not
        scanned): comparable across parameters of different units."""
        return {k: a.width_fraction for k, a in self.axes.items()}


def _axis_doc(a: AxisInterval) -> dict:
    return {
        "interval_m": list(a.interval_m),
        "width_m": a.width_m,
        "width_fraction": a.width_fraction,
        "bracket_m": list(a.bracket_m),
        "limited_by": list(a.limited_by),
        "censored": list(a.censored),
        "uncertainty_m": a.uncertainty_m,
        "n_probes": a.n_probes,
        "unit": a.unit,
    }


def _cluster_doc(c: ClusterSensitivity) -> dict:
    return {
        "label": c.label,
        "size": c.size,
        "trial": c.trial,
        "centre_m": None if c.centre is None else list(c.centre),
        "centre_passes": c.centre_passes,
        "centre_outcome": c.centre_outcome,
        "axes": {k: _axis_doc(v) for k, v in c.axes.items()},
        "width_fractions": c.width_fractions,
        "sway_to_step_ratio": c.sway_to_step_ratio,
        "note": c.note,
    }


@dataclass
class SensitivityResult:
    """What :func:`scan_sensitivity` found.

    ``bounds`` holds ``(low, high)`` per scanned parameter of ``names`` (the run's
    ``gait.parameter_names``; :data:`AXES` for the paper's 2-D search). ``probes`` is the
    probe log of :func:`~comanwalk.analysis.scan.scan_lines`, each probe with the label of
    its ``cluster``.
    """

    run_dir: Path
    criterion: str
    resolution: float
    bisections: int
    bounds: tuple[tuple[float, float], ...]
    speed_mps: float
    n_clusters: int
    clusters: list[ClusterSensitivity]
    probes: list[dict]
    n_simulated: int
    wall_time_s: float
    notes: list[str] = field(default_factory=list)
    names: tuple[str, ...] = AXES

    def to_json(self) -> dict:
        """The JSON document of ``sensitivity.json`` (non-finite numbers as null)."""
        names = self.names
        doc = {
            "run_dir": str(self.run_dir),
            "criterion": self.criterion,
            "criterion_thresholds": dict(WALKING_THRESHOLDS) if self.criterion == "walking" else {},
            "resolution": self.resolution,
            "bisections": self.bisections,
            "parameters": list(names),
            "units": {n: unit(n) for n in names},
            "increments_m": {
                names[i]: self.resolution * (hi - lo) for i, (lo, hi) in enumerate(self.bounds)
            },
            "bounds_m": {names[i]: list(b) for i, b in enumerate(self.bounds)},
            "desired_speed_mps": self.speed_mps,
            "n_clusters": self.n_clusters,
            "clusters": [_cluster_doc(c) for c in self.clusters],
            "n_simulated": self.n_simulated,
            "wall_time_s": self.wall_time_s,
            "notes": list(self.notes),
            "probes": self.probes,
        }
        return json_safe(doc)

    def write_json(self, out_dir: str | Path) -> Path:
        """Write :meth:`to_json` to ``out_dir``/``sensitivity.json`` (atomically; the directory
        is created) and return the path."""
        from comanwalk.runs.store import write_json_into

        return write_json_into(out_dir, JSON_FILE, self.to_json())


# --------------------------------------------------------------------------------------------
# A run's clusters, scanned on a farm
# --------------------------------------------------------------------------------------------


def _farm_evaluator(
    farm: Farm, speed_mps: float, run_seed: int, names: Sequence[str] = AXES
) -> Evaluator:
    """θ (coordinates of the parameters ``names``) → trials on ``farm``, numbered 1, 2, … in
    the order asked, the extra parameters passed as the jobs' ``extra``."""
    from comanwalk.runs.jobs import TrialJob, trial_seed

    counter = [0]
    names = tuple(names)

    def evaluate(points: list[tuple[float, ...]]) -> list[dict]:
        jobs = []
        for theta in points:
            counter[0] += 1
            n = counter[0]
            jobs.append(TrialJob.from_theta(n, theta, names, speed_mps, trial_seed(run_seed, n)))
        return farm.run(jobs)

    return evaluate


def _check_arguments(criterion, resolution, bisections, cluster, max_clusters) -> None:
    check_criterion(criterion)
    check_steps(resolution, bisections)
    if cluster is None and max_clusters < 1:
        raise UsageError(f"max_clusters must be at least 1, got {max_clusters}")
    if cluster is not None and cluster < 0:
        raise UsageError(f"cluster = {cluster} must be a label ≥ 0")


@dataclass
class _Clusters:
    """The clusters of a run's stable trials and the ones chosen for scanning."""

    found: list
    chosen: list
    notes: list[str]


def _find_clusters(run_dir, df: pd.DataFrame, names, bounds, eps, min_samples) -> _Clusters:
    """The clusters of the stable trials with a value of every searched parameter."""
    absent = [n for n in names if n not in df.columns]
    if absent:
        raise UsageError(
            f"{run_dir} stores no column {', '.join(absent)} of its searched parameters"
        )
    notes: list[str] = []
    stable = stable_mask(df)
    if not stable.any():
        raise UsageError(f"{run_dir} has no stable trial: there is nothing to scan")
    coords = df[list(names)].to_numpy(dtype=float).reshape(-1, len(names))
    unknown = stable & ~np.isfinite(coords).all(axis=1)
    if unknown.any():  # e.g. rows of a store written before the extras were recorded
        notes.append(
            f"{int(unknown.sum())} stable trial(s) without a value of every searched parameter "
            f"({', '.join(names)}) are not clustered"
        )
        stable = stable & ~unknown
        if not stable.any():
            raise UsageError(
                f"{run_dir} has no stable trial with a value of every searched parameter"
            )
    found = cluster_rows(df, names, bounds, stable, eps=eps, min_samples=min_samples)[0]
    return _Clusters(found, found, notes)


def _choose(clusters: _Clusters, run_dir, cluster: int | None, max_clusters: int) -> None:
    found = clusters.found
    if cluster is not None:
        clusters.chosen = [c for c in found if c.label == cluster]
        if not clusters.chosen:
            raise UsageError(
                f"cluster = {cluster}: {run_dir} has {len(found)} cluster(s) of stable gaits "
                f"(labels 0-{len(found) - 1})"
            )
        return
    clusters.chosen = found[:max_clusters]
    if len(found) > len(clusters.chosen):
        clusters.notes.append(
            f"{len(found)} clusters of stable gaits; the best {len(clusters.chosen)} scanned "
            f"(max_clusters)"
        )


def _starts(df: pd.DataFrame, chosen, names, criterion) -> tuple[list[tuple[int, int]], list]:
    """Per chosen cluster with a member passing ``criterion``: (its index in ``chosen``, its
    best such member by reward, ties to the smaller trial); and their θ, every stored
    parameter of the row (the extras included, the values ``comanwalk.runs.trial.row_extra``
    gives)."""
    trial = df["trial"].to_numpy(dtype=int)
    rows = {int(t): df.iloc[i].to_dict() for i, t in enumerate(trial)}
    starts: list[tuple[int, int]] = []
    for k, c in enumerate(chosen):
        members = [t for t in c.members if passes(rows[t], criterion)]
        if members:
            starts.append((k, max(members, key=lambda t: (float(rows[t]["reward"]), -t))))
    centres = [tuple(float(rows[t][n]) for n in names) for _, t in starts]
    return starts, centres


def _run_scan(cfg: Config, centres, bounds, names, *, farm, workers, trial_fn, progress, **scan):
    """:func:`scan_lines` from ``centres`` on ``farm`` (or a loky farm of ``workers`` opened
    and closed here); returns (results, probe log, records simulated)."""

    def report(gen: int, n: int) -> None:
        if progress is not None:
            progress.write(f"\rcomanwalk sensitivity: generation {gen}, {n} gaits simulated")
            progress.flush()

    own = None
    if farm is None:
        from comanwalk.runs.farm import Farm
        from comanwalk.runs.trial import run_trial

        own = farm = Farm(cfg, workers=workers, backend="loky", trial_fn=trial_fn or run_trial)
    try:
        evaluate = _farm_evaluator(farm, float(cfg.run.speed_mps), int(cfg.run.seed), names)
        results, log, recs = scan_lines(
            centres, bounds, evaluate, progress=report, names=names, **scan
        )
    finally:
        if own is not None:
            own.close()
        if progress is not None:
            progress.write("\n")
            progress.flush()
    return results, log, len(recs)


def _summaries(chosen, starts, results, centres, criterion) -> list[ClusterSensitivity]:
    by_cluster = {k: (t, results[i], centres[i]) for i, (k, t) in enumerate(starts)}
    out: list[ClusterSensitivity] = []
    for k, c in enumerate(chosen):
        if k not in by_cluster:
            out.append(
                ClusterSensitivity(
                    label=c.label,
                    size=c.size,
                    trial=None,
                    centre=None,
                    centre_passes=False,
                    centre_outcome="",
                    note=f"no member passes the criterion {criterion!r}: not scanned",
                )
            )
            continue
        t, res, centre = by_cluster[k]
        axes = res.get("axes", {})
        ratio = None
        if axes and axes[AXES[0]].width_fraction > 0:
            ratio = axes[AXES[1]].width_fraction / axes[AXES[0]].width_fraction
        said = describe(res["record"])
        note = ""
        if not res["passes"]:
            note = (
                f"the re-simulated centre (trial {t}) does not pass {criterion!r} ({said}): "
                "not scanned"
            )
        out.append(
            ClusterSensitivity(
                label=c.label,
                size=c.size,
                trial=t,
                centre=centre,
                centre_passes=bool(res["passes"]),
                centre_outcome=said,
                axes=axes,
                sway_to_step_ratio=ratio,
                note=note,
            )
        )
    return out


def scan_sensitivity(
    run_dir: str | Path,
    *,
    cluster: int | None = None,
    max_clusters: int = 3,
    resolution: float = 0.05,
    bisections: int = 2,
    criterion: str = "stable",
    trial_fn: TrialFn | None = None,
    workers: int | None = None,
    farm: Farm | None = None,
    eps: float = 0.08,
    min_samples: int = 1,
    progress: TextIO | None = None,
    servo: str | None = None,
) -> SensitivityResult:
    """Scan the clusters of stable gaits of a run.

    Nothing is written: :meth:`SensitivityResult.write_json` writes ``sensitivity.json``,
    :func:`comanwalk.figures.sensitivity.plot_sensitivity` draws the figure.

    Args:
        run_dir: the run directory (``run.json``, ``trials.parquet``).
        cluster: scan only this cluster label (default: the first ``max_clusters``).
        max_clusters: clusters scanned, best first (ignored with ``cluster``).
        resolution: march increment as a fraction of each axis' range, in (0, 1].
        bisections: bisections of each boundary (≥ 0).
        criterion: ``stable`` or ``walking`` (:func:`comanwalk.outcome.criteria.passes`).
        trial_fn: the trial function (default :func:`comanwalk.runs.trial.run_trial`; picklable).
        workers: loky workers (default: the run's ``run.workers``).
        farm: an open farm to use instead (its configuration must be the run's).
        eps, min_samples: the clustering of the stable trials (as ``comanwalk plot``).
        progress: a stream for a progress line (None: quiet).
        servo: re-simulate with this servo instead of the run's (``sim.actuators.servo``).

    Raises:
        UsageError: no such cluster, no stable trial, a bad argument (the message names it).
        StoreError: no such run, a corrupt store, no trial yet.
        ConfigError: an unknown servo.
    """
    from comanwalk import config as cfgmod

    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    _check_arguments(criterion, resolution, bisections, cluster, max_clusters)
    run = load_run(run_dir, need_trials=True)
    cfg, df = cfgmod.with_servo(run.config, servo), run.trials
    names = tuple(cfg.gait.parameter_names)
    bounds = tuple(tuple(float(v) for v in b) for b in cfg.gait.bounds)
    clusters = _find_clusters(run_dir, df, names, bounds, eps, min_samples)
    _choose(clusters, run_dir, cluster, max_clusters)
    starts, centres = _starts(df, clusters.chosen, names, criterion)
    results, log, n_sim = [], [], 0
    if centres:
        results, log, n_sim = _run_scan(
            cfg,
            centres,
            bounds,
            names,
            farm=farm,
            workers=workers,
            trial_fn=trial_fn,
            progress=progress,
            criterion=criterion,
            resolution=resolution,
            bisections=bisections,
        )
    for entry in log:  # the cluster label instead of the index into the centres
        entry["cluster"] = clusters.chosen[starts[entry.pop("centre")][0]].label
    return SensitivityResult(
        run_dir=run_dir,
        criterion=criterion,
        resolution=float(resolution),
        bisections=bisections,
        bounds=bounds,
        speed_mps=float(cfg.run.speed_mps),
        n_clusters=len(clusters.found),
        clusters=_summaries(clusters.chosen, starts, results, centres, criterion),
        probes=log,
        n_simulated=n_sim,
        wall_time_s=time.perf_counter() - t0,
        notes=clusters.notes,
        names=names,
    )
