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

Criteria (:func:`passes`):

``stable``
    did not fall and status ``ok`` (the definition of every other command);
``walking``
    outcome ``walk`` of :mod:`comanwalk.outcome.criteria`: every landed foot within 1 cm of its
    planned foothold and the swing feet off the ground (README, "What walks"; the gaits of
    ``comanwalk report --walking-only``).

Result per cluster and axis: the *stable interval* ``[lo, hi]`` spanned by the passing probes
(conservative: the true edge lies between it and the first failing probe, within ``resolution
× range / 2^bisections`` once bisected), its width and as a fraction of the axis' range, what
ended each side (``box edge`` — the interval is censored there — or the first failing probe's
outcome, e.g. ``falls (pelvis too low …)``, ``infeasible (…)``, ``creeps (foothold 14 mm)``),
and the ratio of the widths as fractions of the ranges, sway / step: a ratio above 1 means the
gait tolerates a larger share of the sway range than of the step range — what the paper's
remark claims. Units: step size, sway, ``com_height_m`` and ``swing_height_m`` in m,
``double_support_fraction`` as a fraction of the step period [-] (the JSON keys keep the
``_m`` suffix for every axis; each axis states its ``unit``); the width fractions compare the
axes of any dimension.

The scan is local: it follows the axis-parallel lines through the centre, one per parameter,
and stops at the first failure, so a stable region beyond a hole, or a diagonal extension, is
not seen.

Outputs: ``sensitivity.json`` (every probe, the intervals) and ``sensitivity.png`` (the reward
landscape of the run with the step and sway scan lines and their stable intervals — a
projection onto step × sway when extra parameters are searched, then with a second panel of
the width fraction per axis and cluster), in the run directory or ``--out``.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np
import typer

from comanwalk.errors import StoreError, UsageError
from comanwalk.outcome.criteria import WALKING_THRESHOLDS, outcome_of
from comanwalk.physics.actuators import SERVO_HELP
from comanwalk.runs.store import json_safe, load_run
from comanwalk.search.clusters import find_clusters

if TYPE_CHECKING:  # matplotlib and the simulator are imported only when needed
    from comanwalk.figures import kit
    from comanwalk.runs.farm import Farm, TrialFn

__all__ = [
    "AXES",
    "CRITERIA",
    "AxisInterval",
    "ClusterSensitivity",
    "UsageError",
    "SensitivityResult",
    "format_summary",
    "outcome",
    "passes",
    "plot_sensitivity",
    "scan_lines",
    "scan_sensitivity",
    "sensitivity_command",
    "unit",
]

#: The scanned parameters of the paper's 2-D search, in the order of θ (the default; a run
#: scans its ``gait.parameter_names``, which begin with these two).
AXES: tuple[str, str] = ("step_size_m", "lateral_sway_m")
#: Criteria a probe can be asked to pass (see the module docstring).
CRITERIA: tuple[str, ...] = ("stable", "walking")
# ``walking``: outcome ``walk`` of comanwalk.outcome.criteria.

#: Output files.
JSON_FILE = "sensitivity.json"
FIGURE_FILE = "sensitivity.png"

#: Evaluates gait parameters: a list of θ = (step size [m], sway [m], *extras) (one
#: coordinate per scanned parameter, in order) → one record each.
Evaluator = Callable[[list[tuple[float, ...]]], list[dict]]

#: Labels of the parameters in the text summary and the figure.
_LABELS = {
    "step_size_m": "step size",
    "lateral_sway_m": "sway",
    "com_height_m": "CoM height",
    "double_support_fraction": "double support",
    "swing_height_m": "swing height",
}
#: Shorter labels where they differ (the increments of the summary's first line).
_SHORT = {"step_size_m": "step"}


def _label(name: str) -> str:
    return _LABELS.get(name, name)


def unit(name: str) -> str:
    """The unit of a gait parameter: ``m`` for lengths (names ending in ``_m``), else ``-``
    (``double_support_fraction``: a fraction of the step period)."""
    return "m" if name.endswith("_m") else "-"


def _display(name: str) -> tuple[float, str, int]:
    """(scale, unit, decimals) of a parameter in the text summary: lengths in cm."""
    return (100.0, "cm", 1) if unit(name) == "m" else (1.0, "[-]", 3)


# --------------------------------------------------------------------------------------------
# Criteria
# --------------------------------------------------------------------------------------------


def _num(rec: Mapping, key: str) -> float:
    v = rec.get(key)
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _is_stable(rec: Mapping) -> bool:
    return rec.get("status") == "ok" and not bool(rec.get("fell", True))


def passes(rec: Mapping, criterion: str = "stable") -> bool:
    """Whether a trial record (or a stored row) passes ``criterion`` ("stable" or "walking").

    A missing or NaN foothold error or swing load fails ``walking``.
    """
    if criterion not in CRITERIA:
        raise UsageError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    if not _is_stable(rec):
        return False
    if criterion == "stable":
        return True
    return outcome_of(rec) == "walk"


def outcome(rec: Mapping) -> str:
    """A short sentence for a record: ``walks``, ``creeps (foothold 14 mm)``, ``shuffles (swing
    load 5 N)``, ``falls (reason)``, ``infeasible (reason)``, ``failed (…)``/``timeout``."""
    status = rec.get("status", "ok")
    if status == "infeasible":
        why = rec.get("error") or rec.get("fall_reason") or ""
        return f"infeasible ({why})" if why else "infeasible"
    if status in ("failed", "timeout"):
        why = rec.get("error") or ""
        return f"{status} ({why})" if why else str(status)
    if bool(rec.get("fell", True)):
        why = rec.get("fall_reason") or ""
        return f"falls ({why})" if why else "falls"
    what = outcome_of(rec)
    foot, frac = _num(rec, "foothold_error_m"), _num(rec, "swing_contact_fraction")
    if what == "shuffle":
        return (
            f"shuffles (swing foot down {frac:.0%} of mid-swing)"
            if math.isfinite(frac)
            else "shuffles"
        )
    if what == "creep":
        return f"creeps (foothold {foot * 1e3:.0f} mm)" if math.isfinite(foot) else "creeps"
    return {"walk": "walks", "stand": "stands"}.get(what, what)


# --------------------------------------------------------------------------------------------
# The line scan (pure: evaluates through a callable)
# --------------------------------------------------------------------------------------------


@dataclass
class _Ray:
    """One scan line from a centre along one axis in one direction."""

    key: int  # index of the centre
    axis: int  # index of the parameter (0: step size, 1: sway, then the extras)
    direction: int  # +1 or −1
    x0: float  # the centre's value on the axis (in the axis' unit, as every value here)
    edge: float  # the box edge in this direction
    h: float  # march increment
    bisections: int
    ok: float = math.nan  # last passing value
    bad: float | None = None  # first failing value (None: none yet)
    bad_rec: dict | None = None
    k: int = 0  # march steps taken
    left: int = 0  # bisections left
    done: bool = False
    limited_by: str = ""
    n_probes: int = 0

    def __post_init__(self):
        self.ok = self.x0
        self.left = self.bisections

    def _close(self, x: float) -> bool:
        return abs(x - self.edge) <= 1e-12 * max(1.0, abs(self.edge))

    def next(self) -> tuple[float, str] | None:
        """The next value to probe and its role (``march`` / ``bisect``), or None when done."""
        if self.done:
            return None
        if self.bad is None:
            if self._close(self.ok):
                self.done, self.limited_by = True, "box edge"
                return None
            x = self.x0 + self.direction * (self.k + 1) * self.h
            if self.direction * (x - self.edge) >= 0 or self._close(x):
                x = self.edge
            return x, "march"
        return 0.5 * (self.ok + self.bad), "bisect"

    def update(self, x: float, role: str, ok: bool, rec: dict) -> None:
        self.n_probes += 1
        if role == "march":
            self.k += 1
            if ok:
                self.ok = x
                if self._close(x):
                    self.done, self.limited_by = True, "box edge"
                return
            self.bad, self.bad_rec = x, rec
        else:
            if ok:
                self.ok = x
            else:
                self.bad, self.bad_rec = x, rec
            self.left -= 1
        if self.left <= 0:
            self.done = True
            self.limited_by = outcome(self.bad_rec or {})


@dataclass(frozen=True)
class AxisInterval:
    """The stable interval of one centre along one axis.

    Values are in the axis' :attr:`unit` (m, or [-] for ``double_support_fraction``); the
    ``_m`` field names are those of the 2-D version, kept for every axis.

    Attributes:
        axis: the parameter name (``step_size_m``, ``lateral_sway_m`` or an extra parameter).
        interval_m: (lo, hi), the smallest and largest passing probe on the line.
        width_m: hi − lo; width_fraction: as a fraction of the axis' range of the box.
        bracket_m: (first failing value below, first failing value above); ``None`` where
            the scan reached the box edge.
        limited_by: what ended each side: ``box edge`` (censored: the interval may go on
            beyond the box) or the first failing probe's :func:`outcome`.
        censored: (low side, high side) reached the box edge while passing.
        n_probes: probes on this axis (both directions).
        uncertainty_m: the largest distance from an interval end to its failing bracket
            (0 where censored).
        unit: ``m`` or ``-`` (:func:`unit`).
    """

    axis: str
    interval_m: tuple[float, float]
    width_m: float
    width_fraction: float
    bracket_m: tuple[float | None, float | None]
    limited_by: tuple[str, str]
    censored: tuple[bool, bool]
    n_probes: int
    uncertainty_m: float
    unit: str = "m"


def _interval(
    axis: int, lo_ray: _Ray, hi_ray: _Ray, rng: float, names: Sequence[str] = AXES
) -> AxisInterval:
    lo, hi = lo_ray.ok, hi_ray.ok
    unc = [abs(r.ok - r.bad) for r in (lo_ray, hi_ray) if r.bad is not None]
    return AxisInterval(
        axis=names[axis],
        interval_m=(float(lo), float(hi)),
        width_m=float(hi - lo),
        width_fraction=float((hi - lo) / rng),
        bracket_m=(lo_ray.bad, hi_ray.bad),
        limited_by=(lo_ray.limited_by, hi_ray.limited_by),
        censored=(lo_ray.bad is None, hi_ray.bad is None),
        n_probes=lo_ray.n_probes + hi_ray.n_probes,
        uncertainty_m=float(max(unc, default=0.0)),
        unit=unit(names[axis]),
    )


def _key(theta: Sequence[float]) -> tuple[float, ...]:
    return tuple(round(float(v), 12) for v in theta)


def scan_lines(
    centres: Sequence[Sequence[float]],
    bounds: Sequence[Sequence[float]],
    evaluate: Evaluator,
    *,
    criterion: str = "stable",
    resolution: float = 0.05,
    bisections: int = 2,
    progress: Callable[[int, int], None] | None = None,
    names: Sequence[str] | None = None,
) -> tuple[list[dict | None], list[dict], list[dict]]:
    """Line scans along every axis from every centre (see the module docstring).

    Each generation evaluates the centres (generation 0) or the next probe of every open scan
    line in one call of ``evaluate``; identical θ are simulated once (the simulation is
    deterministic). The first march probes run with the centres, before it is known whether
    the centres pass; the lines of a centre that fails are then dropped.

    Args:
        centres: points θ to scan from, one coordinate per parameter of ``names`` (step
            size [m], sway [m], then the extras).
        bounds: the gait box, ``(low, high)`` per parameter (``gait.bounds``).
        evaluate: θ list → one record each (e.g. trials on a farm); each θ is a tuple of
            ``len(bounds)`` floats.
        criterion: ``stable`` or ``walking`` (:func:`passes`).
        resolution: march increment as a fraction of each axis' range, in (0, 1].
        bisections: bisections of each boundary after the first failing probe (≥ 0).
        progress: called with (generation, probes so far) after every generation.
        names: the parameter names of the coordinates (``gait.parameter_names``); default
            :data:`AXES`, the 2-D θ (required for any other dimension).

    Returns:
        (per centre: ``{"record": centre record, "passes": bool, "axes": {name:
        AxisInterval}}``, or the same without ``axes`` if the centre fails; the probe log, one
        dict per probe use: ``centre``, ``axis``, ``direction`` (+1/−1, 0 for the centre),
        ``role`` (centre/march/bisect), ``generation``, the probe's value of every parameter
        (keyed by its name: ``step_size_m``, ``lateral_sway_m``, …), ``passes``, ``outcome``
        and the record's measurements; the distinct records).
    """
    if criterion not in CRITERIA:
        raise UsageError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    if not (isinstance(resolution, int | float) and 0 < resolution <= 1):
        raise UsageError(f"resolution must be in (0, 1], got {resolution!r}")
    if isinstance(bisections, bool) or not isinstance(bisections, int) or bisections < 0:
        raise UsageError(f"bisections must be an integer ≥ 0, got {bisections!r}")
    box = np.asarray(bounds, dtype=float)
    if box.ndim != 2 or box.shape[1] != 2 or box.shape[0] < 1:
        raise UsageError(f"bounds must be (low, high) per parameter, got {bounds!r}")
    dim = box.shape[0]
    names = tuple(AXES if names is None and dim == 2 else names or ())
    if len(names) != dim:
        raise UsageError(
            f"names must name the {dim} parameter(s) of the bounds, got {list(names)!r}"
        )
    for c in centres:
        if len(c) != dim:
            raise UsageError(f"centre {tuple(c)!r} does not have {dim} coordinates")
    rng = box[:, 1] - box[:, 0]
    cache: dict[tuple[float, ...], dict] = {}
    log: list[dict] = []
    rays: list[_Ray] = []
    for i, c in enumerate(centres):
        for axis in range(dim):
            for d in (-1, +1):
                rays.append(
                    _Ray(
                        key=i,
                        axis=axis,
                        direction=d,
                        x0=float(c[axis]),
                        edge=float(box[axis, 0] if d < 0 else box[axis, 1]),
                        h=float(resolution * rng[axis]),
                        bisections=bisections,
                    )
                )

    def run(points: list[tuple[float, ...]]) -> None:
        todo = list(dict.fromkeys(_key(p) for p in points if _key(p) not in cache))
        if todo:
            recs = evaluate([tuple(float(v) for v in p) for p in todo])
            if len(recs) != len(todo):
                raise UsageError(f"evaluate returned {len(recs)} records for {len(todo)}")
            cache.update(zip(todo, recs, strict=True))

    def entry(centre, axis, direction, role, gen, theta) -> dict:
        rec = cache[_key(theta)]
        ok = passes(rec, criterion)
        log.append(
            {
                "centre": centre,
                "axis": "" if axis is None else names[axis],
                "direction": direction,
                "role": role,
                "generation": gen,
                **{n: float(v) for n, v in zip(names, theta, strict=True)},
                "passes": ok,
                "outcome": outcome(rec),
                **{k: rec.get(k) for k in _RECORD_KEYS},
            }
        )
        return rec

    def theta_of(ray: _Ray, x: float) -> tuple[float, ...]:
        c = list(centres[ray.key])
        c[ray.axis] = x
        return tuple(float(v) for v in c)

    def next_probes() -> list[tuple[_Ray, float, str]]:
        out = []
        for r in rays:
            nxt = r.next()
            if nxt is not None:
                out.append((r, *nxt))
        return out

    gen = 0
    pending = next_probes()  # the first march probes run with the centres (speculatively)
    run([tuple(map(float, c)) for c in centres] + [theta_of(r, x) for r, x, _ in pending])
    centre_ok = []
    for i, c in enumerate(centres):
        rec = entry(i, None, 0, "centre", gen, c)
        centre_ok.append(passes(rec, criterion))
    while True:
        for r, x, role in pending:
            if not centre_ok[r.key]:
                r.done, r.limited_by = True, "centre does not pass"
                continue
            rec = entry(r.key, r.axis, r.direction, role, gen, theta_of(r, x))
            r.update(x, role, passes(rec, criterion), rec)
        if progress is not None:
            progress(gen, len(cache))
        pending = next_probes()
        if not pending:
            break
        gen += 1
        run([theta_of(r, x) for r, x, _ in pending])

    results: list[dict | None] = []
    for i, c in enumerate(centres):
        rec = cache[_key(c)]
        item: dict = {"record": rec, "passes": centre_ok[i]}
        if centre_ok[i]:
            mine = {(r.axis, r.direction): r for r in rays if r.key == i}
            item["axes"] = {
                names[a]: _interval(a, mine[(a, -1)], mine[(a, +1)], float(rng[a]), names)
                for a in range(dim)
            }
        results.append(item)
    return results, log, list(cache.values())


_RECORD_KEYS = (
    "status",
    "fell",
    "fall_reason",
    "speed_mps",
    "foothold_error_m",
    "max_swing_load_n",
    "reward",
)


# --------------------------------------------------------------------------------------------
# A run's clusters, scanned on a farm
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
        centre_outcome: :func:`outcome` of that re-simulation ("" if not simulated).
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


@dataclass
class SensitivityResult:
    """What :func:`scan_sensitivity` found and wrote.

    ``bounds`` holds ``(low, high)`` per scanned parameter of ``names`` (the run's
    ``gait.parameter_names``; :data:`AXES` for the paper's 2-D search).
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
    json_path: Path | None = None
    figure: kit.FigureData | None = None
    names: tuple[str, ...] = AXES

    def to_json(self) -> dict:
        """The JSON document written to ``sensitivity.json`` (non-finite numbers as null)."""

        def axis_doc(a: AxisInterval) -> dict:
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

        doc = {
            "run_dir": str(self.run_dir),
            "criterion": self.criterion,
            "criterion_thresholds": dict(WALKING_THRESHOLDS) if self.criterion == "walking" else {},
            "resolution": self.resolution,
            "bisections": self.bisections,
            "parameters": list(self.names),
            "units": {n: unit(n) for n in self.names},
            "increments_m": {
                self.names[i]: self.resolution * (hi - lo) for i, (lo, hi) in enumerate(self.bounds)
            },
            "bounds_m": {self.names[i]: list(b) for i, b in enumerate(self.bounds)},
            "desired_speed_mps": self.speed_mps,
            "n_clusters": self.n_clusters,
            "clusters": [
                {
                    "label": c.label,
                    "size": c.size,
                    "trial": c.trial,
                    "centre_m": None if c.centre is None else list(c.centre),
                    "centre_passes": c.centre_passes,
                    "centre_outcome": c.centre_outcome,
                    "axes": {k: axis_doc(v) for k, v in c.axes.items()},
                    "width_fractions": c.width_fractions,
                    "sway_to_step_ratio": c.sway_to_step_ratio,
                    "note": c.note,
                }
                for c in self.clusters
            ],
            "n_simulated": self.n_simulated,
            "wall_time_s": self.wall_time_s,
            "notes": list(self.notes),
            "probes": self.probes,
        }
        return json_safe(doc)


def _load(run_dir: Path):
    from comanwalk import config as cfgmod

    try:
        run = load_run(run_dir, need_trials=True)
        cfg, df = run.config, run.trials
    except (cfgmod.ConfigError, StoreError) as exc:
        raise UsageError(str(exc)) from None
    return cfg, df


def _farm_evaluator(
    farm: Farm, speed_mps: float, run_seed: int, names: Sequence[str] = AXES
) -> Evaluator:
    """θ (coordinates of the parameters ``names``) → trials on ``farm``, numbered 1, 2, … in
    the order asked, the extra parameters passed as the jobs' ``extra``."""
    from comanwalk.runs.farm import TrialJob, trial_seed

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


def scan_sensitivity(
    run_dir: str | Path,
    *,
    cluster: int | None = None,
    max_clusters: int = 3,
    resolution: float = 0.05,
    bisections: int = 2,
    criterion: str = "stable",
    out_dir: str | Path | None = None,
    trial_fn: TrialFn | None = None,
    workers: int | None = None,
    farm: Farm | None = None,
    eps: float = 0.08,
    min_samples: int = 1,
    progress: TextIO | None = None,
    figure: bool = True,
    servo: str | None = None,
) -> SensitivityResult:
    """Scan the clusters of stable gaits of a run and write ``sensitivity.json`` (+ figure).

    Args:
        run_dir: the run directory (``run.json``, ``trials.parquet``).
        cluster: scan only this cluster label (default: the first ``max_clusters``).
        max_clusters: clusters scanned, best first (ignored with ``cluster``).
        resolution: march increment as a fraction of each axis' range, in (0, 1].
        bisections: bisections of each boundary (≥ 0).
        criterion: ``stable`` or ``walking`` (:func:`passes`).
        out_dir: where the files go (default: the run directory).
        trial_fn: the trial function (default :func:`comanwalk.runs.trial.run_trial`; picklable).
        workers: loky workers (default: the run's ``run.workers``).
        farm: an open farm to use instead (its configuration must be the run's).
        eps, min_samples: the clustering of the stable trials (as ``comanwalk plot``).
        progress: a stream for a progress line (None: quiet).
        figure: draw ``sensitivity.png``.
        servo: re-simulate with this servo instead of the run's (``sim.actuators.servo``).

    Raises:
        UsageError: no such run or cluster, no stable trial, a bad argument.
    """
    from comanwalk.runs.store import atomic_write_json

    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    if criterion not in CRITERIA:
        raise UsageError(f"--criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    if not (isinstance(resolution, int | float) and math.isfinite(resolution)):
        raise UsageError(f"--resolution must be a number in (0, 1], got {resolution!r}")
    if not 0 < resolution <= 1:
        raise UsageError(f"--resolution must be in (0, 1], got {resolution:g}")
    if isinstance(bisections, bool) or not isinstance(bisections, int) or bisections < 0:
        raise UsageError(f"--bisect must be an integer ≥ 0, got {bisections!r}")
    if cluster is None and max_clusters < 1:
        raise UsageError(f"--max-clusters must be at least 1, got {max_clusters}")
    if cluster is not None and cluster < 0:
        raise UsageError(f"--cluster must be a label ≥ 0, got {cluster}")
    out = run_dir if out_dir is None else Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"output {out} exists and is not a directory")
    cfg, df = _load(run_dir)
    if servo is not None:
        from comanwalk import config as cfgmod

        try:
            cfg = cfgmod.with_servo(cfg, servo)
        except cfgmod.ConfigError as exc:
            raise UsageError(str(exc)) from None
    names = tuple(cfg.gait.parameter_names)
    bounds = tuple(tuple(float(v) for v in b) for b in cfg.gait.bounds)
    absent = [n for n in names if n not in df.columns]
    if absent:
        raise UsageError(
            f"{run_dir} stores no column {', '.join(absent)} of its searched parameters"
        )
    notes: list[str] = []

    stable = (~df["fell"].to_numpy(dtype=bool)) & (df["status"].to_numpy(dtype=object) == "ok")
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
    reward = df["reward"].to_numpy(dtype=float)
    trial = df["trial"].to_numpy(dtype=int)
    clusters = find_clusters(
        coords[stable],
        bounds,
        rewards=reward[stable],
        trial_ids=trial[stable],
        eps=eps,
        min_samples=min_samples,
    )
    if cluster is not None:
        chosen = [c for c in clusters if c.label == cluster]
        if not chosen:
            raise UsageError(
                f"--cluster {cluster}: {run_dir} has {len(clusters)} cluster(s) of stable gaits "
                f"(labels 0-{len(clusters) - 1})"
            )
    else:
        chosen = clusters[:max_clusters]

    rows = {int(t): df.iloc[i].to_dict() for i, t in enumerate(trial)}
    starts: list[tuple[int, int]] = []  # (cluster index in chosen, trial)
    for k, c in enumerate(chosen):
        members = [t for t in c.members if passes(rows[t], criterion)]
        if members:
            best = max(members, key=lambda t: (float(rows[t]["reward"]), -t))
            starts.append((k, best))
    if len(clusters) > len(chosen) and cluster is None:
        notes.append(
            f"{len(clusters)} clusters of stable gaits; the best {len(chosen)} scanned "
            f"(--max-clusters)"
        )
    # The centre is re-simulated with every stored parameter of its row, the extras included
    # (the values ``comanwalk.runs.trial.row_extra`` gives).
    centres = [tuple(float(rows[t][n]) for n in names) for _, t in starts]
    speed = float(cfg.run.speed_mps)

    def report(gen: int, n: int) -> None:
        if progress is not None:
            progress.write(f"\rcomanwalk sensitivity: generation {gen}, {n} gaits simulated")
            progress.flush()

    results: list[dict] = []
    log: list[dict] = []
    n_sim = 0
    if centres:
        own = None
        if farm is None:
            from comanwalk.runs.farm import Farm
            from comanwalk.runs.trial import run_trial

            own = farm = Farm(cfg, workers=workers, backend="loky", trial_fn=trial_fn or run_trial)
        try:
            evaluate = _farm_evaluator(farm, speed, int(cfg.run.seed), names)
            results, log, recs = scan_lines(
                centres,
                bounds,
                evaluate,
                criterion=criterion,
                resolution=resolution,
                bisections=bisections,
                progress=report,
                names=names,
            )
            n_sim = len(recs)
        finally:
            if own is not None:
                own.close()
            if progress is not None:
                progress.write("\n")
                progress.flush()

    by_cluster = {k: (t, results[i], centres[i]) for i, (k, t) in enumerate(starts)}
    out_clusters: list[ClusterSensitivity] = []
    for k, c in enumerate(chosen):
        if k not in by_cluster:
            out_clusters.append(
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
        note = ""
        if not res["passes"]:
            note = (
                f"the re-simulated centre (trial {t}) does not pass {criterion!r} "
                f"({outcome(res['record'])}): not scanned"
            )
        out_clusters.append(
            ClusterSensitivity(
                label=c.label,
                size=c.size,
                trial=t,
                centre=centre,
                centre_passes=bool(res["passes"]),
                centre_outcome=outcome(res["record"]),
                axes=axes,
                sway_to_step_ratio=ratio,
                note=note,
            )
        )
    for entry in log:  # the cluster label instead of the index into the centres
        entry["cluster"] = chosen[starts[entry.pop("centre")][0]].label
    result = SensitivityResult(
        run_dir=run_dir,
        criterion=criterion,
        resolution=float(resolution),
        bisections=bisections,
        bounds=bounds,
        speed_mps=speed,
        n_clusters=len(clusters),
        clusters=out_clusters,
        probes=log,
        n_simulated=n_sim,
        wall_time_s=time.perf_counter() - t0,
        notes=notes,
        names=names,
    )
    out.mkdir(parents=True, exist_ok=True)
    result.json_path = out / JSON_FILE
    atomic_write_json(result.json_path, result.to_json())
    if figure:
        result.figure = plot_sensitivity(result, out / FIGURE_FILE)
    return result


# --------------------------------------------------------------------------------------------
# Figure and text
# --------------------------------------------------------------------------------------------

_CLUSTER_COLOURS = ("#d62728", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf")


def plot_sensitivity(result: SensitivityResult, out: str | Path | None = None) -> kit.FigureData:
    """The run's reward landscape (stored trials) with the scan lines and stable intervals.

    Panel ``main`` — series: ``stable`` / ``fallen`` (the stored trials), ``probes_pass`` /
    ``probes_fail`` (the probes along step size and sway), and per scanned cluster k
    ``interval_C{k}_step`` / ``interval_C{k}_sway`` (the stable interval, a line through the
    centre) and ``centre_C{k}``. When the run searches extra parameters the panel is the
    projection onto step size × sway (the stored trials at any value of the extras; the
    probes along the extra axes, which project onto the centre, are not drawn) and a second
    panel ``widths`` shows, per scanned cluster k (series ``width_C{k}``: x the axis index in
    ``result.names``, y the width fraction), the width of the stable interval of every axis
    as a fraction of its range.
    """
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D

    from comanwalk.figures import kit, plots

    run = plots.load_run_data(result.run_dir)
    names = tuple(result.names)
    with plots.plt.rc_context(kit.STYLE):
        if len(names) > 2:
            fig, (ax, bx) = plots.plt.subplots(
                1, 2, figsize=(13.5, 5.6), gridspec_kw={"width_ratios": (1.45, 1.0)}
            )
        else:
            fig, ax = plots.plt.subplots(figsize=(7.5, 5.6))
        panel = kit.Panel()
        clim = kit.reward_clim(run.reward)
        norm = Normalize(vmin=clim[0], vmax=clim[1])
        st, fa = run.stable, run.fallen
        art = kit.scatter_series(
            ax,
            panel,
            "stable",
            run.step[st],
            run.sway[st],
            label="stored: did not fall",
            marker=kit.M_STABLE,
            ids=run.trial[st],
            c=run.reward[st],
            cmap=kit.CMAP,
            norm=norm,
            s=30,
            edgecolors="black",
            linewidths=0.4,
            zorder=3,
            clip_on=False,
        )
        art_f = kit.scatter_series(
            ax,
            panel,
            "fallen",
            run.step[fa],
            run.sway[fa],
            label="stored: fell",
            marker=kit.M_FALLEN,
            ids=run.trial[fa],
            c=run.reward[fa],
            cmap=kit.CMAP,
            norm=norm,
            s=32,
            linewidths=1.2,
            zorder=3,
            clip_on=False,
            alpha=0.7,
        )
        probes = [p for p in result.probes if p["role"] != "centre" and p["axis"] in AXES]
        ok = np.array([bool(p["passes"]) for p in probes], dtype=bool)
        px = np.array([p["step_size_m"] for p in probes], dtype=float)
        py = np.array([p["lateral_sway_m"] for p in probes], dtype=float)
        kit.scatter_series(
            ax,
            panel,
            "probes_pass",
            px[ok] if ok.size else [],
            py[ok] if ok.size else [],
            label=f"probe passes ({result.criterion})",
            marker="o",
            s=11,
            facecolors="white",
            edgecolors="black",
            linewidths=0.6,
            zorder=6,
            clip_on=False,
        )
        kit.scatter_series(
            ax,
            panel,
            "probes_fail",
            px[~ok] if ok.size else [],
            py[~ok] if ok.size else [],
            label="probe fails",
            marker="x",
            s=16,
            color="black",
            linewidths=0.9,
            zorder=6,
            clip_on=False,
        )
        handles = [
            Line2D(
                [],
                [],
                marker="o",
                ls="",
                mfc="#777777",
                mec="black",
                mew=0.4,
                label="stored: did not fall",
            ),
            Line2D([], [], marker="x", ls="", mec="#777777", mew=1.2, label="stored: fell"),
            Line2D(
                [],
                [],
                marker="o",
                ls="",
                ms=4,
                mfc="white",
                mec="black",
                mew=0.6,
                label=f"probe passes ({result.criterion})",
            ),
            Line2D([], [], marker="x", ls="", ms=4, mec="black", mew=0.9, label="probe fails"),
        ]
        for i, c in enumerate(result.clusters):
            if not c.axes:
                continue
            colour = _CLUSTER_COLOURS[i % len(_CLUSTER_COLOURS)]
            s_int, a_int = c.axes[AXES[0]].interval_m, c.axes[AXES[1]].interval_m
            kit.line_series(
                ax,
                panel,
                f"interval_C{c.label}_step",
                s_int,
                (c.centre[1], c.centre[1]),
                label="",
                color=colour,
                linewidth=3.2,
                alpha=0.75,
                solid_capstyle="butt",
                zorder=5,
            )
            kit.line_series(
                ax,
                panel,
                f"interval_C{c.label}_sway",
                (c.centre[0], c.centre[0]),
                a_int,
                label="",
                color=colour,
                linewidth=3.2,
                alpha=0.75,
                solid_capstyle="butt",
                zorder=5,
            )
            kit.scatter_series(
                ax,
                panel,
                f"centre_C{c.label}",
                [c.centre[0]],
                [c.centre[1]],
                label="",
                marker=kit.M_BEST,
                s=200,
                facecolors=colour,
                edgecolors="black",
                linewidths=0.8,
                zorder=7,
                clip_on=False,
            )
            ratio = "—" if c.sway_to_step_ratio is None else f"{c.sway_to_step_ratio:.2f}"
            extras = "".join(
                f", {_label(n)} {c.axes[n].width_fraction:.0%}" for n in names[2:] if n in c.axes
            )
            text = (
                f"C{c.label} (trial {c.trial}): step {c.axes[AXES[0]].width_fraction:.0%}, "
                f"sway {c.axes[AXES[1]].width_fraction:.0%}{extras} of range, ratio {ratio}"
            )
            handles.append(Line2D([], [], color=colour, lw=3.2, alpha=0.75, label=text))
            panel.notes.append(text)
        for c in result.clusters:
            if c.note:
                panel.notes.append(f"C{c.label}: {c.note}")
        mappable = art if st.any() else art_f
        mappable.set_clim(*clim)
        panel.clim = tuple(float(v) for v in mappable.get_clim())
        cbar = fig.colorbar(mappable, ax=ax, pad=0.02)
        panel.colorbar_label = "reward R(\u03b8) [points]"
        cbar.set_label(panel.colorbar_label)
        ax.set_xlim(*result.bounds[0])
        ax.set_ylim(*result.bounds[1])
        ax.set_xlabel("step size L [m]")
        ax.set_ylabel("lateral sway A [m]")
        projection = ""
        if len(names) > 2:
            projection = (
                f"\nprojection of the {len(names)}-D search onto step size \u00d7 sway "
                f"(the other parameters at each centre's values)"
            )
        title = (
            f"Local sensitivity: stable intervals along each axis (criterion {result.criterion}, "
            f"{result.resolution:.0%} steps){projection}\n{run.title_suffix()}"
        )
        ax.set_title(title, fontsize=10)
        ax.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.11),
            ncols=2,
            frameon=False,
            fontsize=8,
        )
        kit.finish_panel(ax, panel)
        panels = {"main": panel}
        if len(names) > 2:
            panels["widths"] = _width_bars(bx, result)
        path = kit.save_figure(fig, out)
        plots.plt.close(fig)
    return kit.FigureData("sensitivity", title, path, panels)


def _width_bars(ax, result: SensitivityResult) -> kit.Panel:
    """Bars of the width fraction of every axis' stable interval, grouped by axis, one colour
    per scanned cluster (as in the landscape); hatched where an end reached the box edge."""
    from matplotlib.ticker import PercentFormatter

    from comanwalk.figures import kit

    panel = kit.Panel()
    names = tuple(result.names)
    scanned = [(i, c) for i, c in enumerate(result.clusters) if c.axes]
    x = np.arange(len(names), dtype=float)
    w = 0.8 / max(1, len(scanned))
    for j, (i, c) in enumerate(scanned):
        colour = _CLUSTER_COLOURS[i % len(_CLUSTER_COLOURS)]
        xs = x - 0.4 + w * (j + 0.5)
        ys = np.array([c.axes[n].width_fraction for n in names], dtype=float)
        bars = ax.bar(
            xs,
            ys,
            width=w,
            color=colour,
            alpha=0.75,
            edgecolor="black",
            linewidth=0.6,
            label=f"C{c.label} (trial {c.trial})",
            zorder=3,
        )
        for patch, n in zip(bars.patches, names, strict=True):
            if any(c.axes[n].censored):
                patch.set_hatch("//")
        panel.series[f"width_C{c.label}"] = kit.Series(
            x=np.asarray(xs, dtype=float), y=ys, label=f"C{c.label}", kind="bar"
        )
    ax.set_xticks(x, [f"{_label(n).replace(' ', chr(10))}\n[{unit(n)}]" for n in names])
    ax.set_xlim(-0.6, len(names) - 0.4)
    ax.set_ylim(0.0, 1.0)
    ax.yaxis.set_major_formatter(PercentFormatter(1.0))
    ax.set_ylabel("width of the stable interval [fraction of the axis' range]")
    ax.set_title(
        "Width of the stable interval per parameter\n(hatched: an end at the box edge, censored)",
        fontsize=10,
    )
    if scanned:
        ax.legend(loc="upper right", frameon=False, fontsize=8)
    kit.finish_panel(ax, panel)
    return panel


def _fmt_interval(
    a: AxisInterval, unit_scale: float = 100.0, unit_text: str = "cm", digits: int = 1
) -> str:
    lo, hi = a.interval_m
    marks = ("[" if not a.censored[0] else "|", "]" if not a.censored[1] else "|")
    return (
        f"{marks[0]}{lo * unit_scale:.{digits}f}, {hi * unit_scale:.{digits}f}{marks[1]} "
        f"{unit_text} = {a.width_fraction:.0%}"
    )


def _fmt_value(name: str, value: float, digits: int | None = None) -> str:
    scale, text, d = _display(name)
    d = d if digits is None else digits
    return f"{value * scale:.{d}f} cm" if text == "cm" else f"{value * scale:.{d}f}"


def format_summary(result: SensitivityResult) -> str:
    """Human-readable lines: one block per cluster, one line per scanned parameter (lengths
    in cm, the double-support fraction [-]; % = width as a fraction of the axis' range)."""
    names = tuple(result.names)
    steps = ", ".join(
        f"{_fmt_value(n, result.resolution * (hi - lo), digits=2 if unit(n) == 'm' else 3)} of "
        f"{_SHORT.get(n, _label(n))}"
        for n, (lo, hi) in zip(names, result.bounds, strict=True)
    )
    lines = [
        f"criterion {result.criterion}; increments {result.resolution:.0%} of each range "
        f"({steps}), {result.bisections} bisection(s); {result.n_simulated} gaits simulated "
        f"in {result.wall_time_s:.0f} s"
    ]
    width = max([9] + [len(_label(n)) for n in names])
    for c in result.clusters:
        head = f"C{c.label} ({c.size} stable trial{'s' if c.size != 1 else ''})"
        if not c.axes:
            lines.append(f"{head}: {c.note}")
            continue
        at = ", ".join(
            f"{_SHORT.get(n, _label(n))} {_fmt_value(n, v)}"
            for n, v in zip(names, c.centre, strict=True)
        )
        lines.append(f"{head}, from trial {c.trial} at {at} ({c.centre_outcome}):")
        for name in names:
            a = c.axes[name]
            interval = _fmt_interval(a, *_display(name))
            lines.append(
                f"    {_label(name):<{width}} {interval:<28} ended by: {a.limited_by[0]} / "
                f"{a.limited_by[1]}"
            )
        ratio = (
            "n/a (zero step width)"
            if c.sway_to_step_ratio is None
            else (f"{c.sway_to_step_ratio:.2f}")
        )
        lines.append(f"    sway/step width ratio (fractions of range): {ratio}")
    lines.append("(| marks an end at the box edge: the interval may extend beyond the box)")
    if len(names) > 2:
        dsf = (
            "; the double-support fraction is a fraction of the step period [-]"
            if any(unit(n) == "-" for n in names)
            else ""
        )
        lines.append(
            f"(lengths in cm{dsf}; % is the interval's width as a fraction of the axis' range, "
            f"comparable across parameters)"
        )
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Command
# --------------------------------------------------------------------------------------------


def _fail(message: str, code: int = 2):
    typer.echo(f"comanwalk: error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(code)


def sensitivity_command(
    run_dir: Path = typer.Argument(
        ..., metavar="RUN_DIR", help="Run directory (trials.parquet, run.json)."
    ),
    cluster: int | None = typer.Option(
        None, "--cluster", help="Scan only this cluster (label as in reward_landscape)."
    ),
    max_clusters: int = typer.Option(
        3, "--max-clusters", help="Clusters scanned, best first (ignored with --cluster)."
    ),
    resolution: float = typer.Option(
        0.05, "--resolution", help="Scan increment as a fraction of each parameter's range."
    ),
    bisect: int = typer.Option(2, "--bisect", help="Bisections of each boundary."),
    criterion: str = typer.Option(
        "stable",
        "--criterion",
        help="stable (did not fall) or walking (outcome 'walk': footholds within 1 cm, swing "
        "feet off the ground).",
    ),
    out: Path | None = typer.Option(
        None, "--out", help="Directory for sensitivity.json/.png (default: the run directory)."
    ),
    quiet: bool = typer.Option(False, "--quiet", help="No progress line."),
    servo: str | None = typer.Option(None, "--servo", help=SERVO_HELP),
):
    """How far can each gait parameter move before the robot falls? Scans every searched
    parameter (step size, lateral sway and any gait.extra_parameters of the run) from the best
    gait of each cluster of stable gaits (re-simulating with the run's configuration) and
    reports the stable interval along each axis."""
    from comanwalk.runs.farm import FarmError

    if criterion not in CRITERIA:
        _fail(f"--criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    try:
        res = scan_sensitivity(
            run_dir,
            cluster=cluster,
            max_clusters=max_clusters,
            resolution=resolution,
            bisections=bisect,
            criterion=criterion,
            out_dir=out,
            progress=None if quiet else sys.stderr,
            servo=servo,
        )
    except (UsageError, FarmError, OSError) as exc:
        _fail(str(exc))
    for note in res.notes:
        typer.echo(note)
    typer.echo(format_summary(res))
    typer.echo(str(res.json_path))
    if res.figure is not None and res.figure.path is not None:
        typer.echo(str(res.figure.path))
