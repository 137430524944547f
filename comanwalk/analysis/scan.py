"""The local line scan behind ``comanwalk sensitivity``: from a centre θ, march along every
parameter axis in both directions until the box edge or the first probe that fails a
criterion, then bisect the boundary (:mod:`comanwalk.analysis.sensitivity` describes the
method and what it reports).

Pure: the probes are evaluated through a callable (θ list → records), so the scan runs on a
farm of simulations or on an analytic map alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from comanwalk.errors import UsageError
from comanwalk.gait import parameters as gait_parameters
from comanwalk.outcome.criteria import check_criterion, describe, passes

__all__ = ["AXES", "AxisInterval", "Evaluator", "check_steps", "scan_lines", "unit"]

#: The scanned parameters of the paper's 2-D search, in the order of θ (the default; a run
#: scans its ``gait.parameter_names``, which begin with these two).
AXES: tuple[str, ...] = gait_parameters.names(gait_parameters.BASE)

#: Evaluates gait parameters: a list of θ = (step size [m], sway [m], *extras) (one
#: coordinate per scanned parameter, in order) → one record each.
Evaluator = Callable[[list[tuple[float, ...]]], list[dict]]

#: The record's measurements copied into every probe of the log.
RECORD_KEYS = (
    "status",
    "fell",
    "fall_reason",
    "speed_mps",
    "foothold_error_m",
    "max_swing_load_n",
    "reward",
)


def unit(name: str) -> str:
    """The unit of a gait parameter, ``m`` or ``-``, from the registry
    (:func:`comanwalk.gait.parameters.unit`; `docs/design.md` "Seams")."""
    return gait_parameters.unit(name)


def check_steps(resolution: float, bisections: int) -> None:
    """Check the scan's step settings.

    Raises:
        UsageError: ``resolution`` not a number in (0, 1], or ``bisections`` not an integer
            ≥ 0 (the message names the parameter).
    """
    if not (
        isinstance(resolution, int | float)
        and not isinstance(resolution, bool)
        and math.isfinite(resolution)
    ):
        raise UsageError(f"resolution must be a number in (0, 1], got {resolution!r}")
    if not 0 < resolution <= 1:
        raise UsageError(f"resolution must be in (0, 1], got {resolution:g}")
    if isinstance(bisections, bool) or not isinstance(bisections, int) or bisections < 0:
        raise UsageError(f"bisections must be an integer ≥ 0, got {bisections!r}")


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
            self.limited_by = describe(self.bad_rec or {"fell": True})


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
            beyond the box) or the first failing probe's
            :func:`~comanwalk.outcome.criteria.describe`.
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


def _interval(name: str, lo_ray: _Ray, hi_ray: _Ray, rng: float) -> AxisInterval:
    lo, hi = lo_ray.ok, hi_ray.ok
    unc = [abs(r.ok - r.bad) for r in (lo_ray, hi_ray) if r.bad is not None]
    return AxisInterval(
        axis=name,
        interval_m=(float(lo), float(hi)),
        width_m=float(hi - lo),
        width_fraction=float((hi - lo) / rng),
        bracket_m=(lo_ray.bad, hi_ray.bad),
        limited_by=(lo_ray.limited_by, hi_ray.limited_by),
        censored=(lo_ray.bad is None, hi_ray.bad is None),
        n_probes=lo_ray.n_probes + hi_ray.n_probes,
        uncertainty_m=float(max(unc, default=0.0)),
        unit=unit(name),
    )


def _key(theta: Sequence[float]) -> tuple[float, ...]:
    return tuple(round(float(v), 12) for v in theta)


def _box_and_names(bounds, names, centres) -> tuple[np.ndarray, tuple[str, ...]]:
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
    return box, names


class _Scan:
    """The state of a scan: its rays, the evaluated records (one per distinct θ) and the
    probe log."""

    def __init__(self, centres, box, names, evaluate, criterion, resolution, bisections):
        self.centres = [tuple(float(v) for v in c) for c in centres]
        self.names, self.evaluate, self.criterion = names, evaluate, criterion
        self.rng = box[:, 1] - box[:, 0]
        self.cache: dict[tuple[float, ...], dict] = {}
        self.log: list[dict] = []
        self.rays = [
            _Ray(
                key=i,
                axis=axis,
                direction=d,
                x0=c[axis],
                edge=float(box[axis, 0] if d < 0 else box[axis, 1]),
                h=float(resolution * self.rng[axis]),
                bisections=bisections,
            )
            for i, c in enumerate(self.centres)
            for axis in range(len(names))
            for d in (-1, +1)
        ]
        self.centre_ok: list[bool] = []

    def simulate(self, points: list[tuple[float, ...]]) -> None:
        """Evaluate the points not evaluated yet (each distinct θ once)."""
        todo = list(dict.fromkeys(_key(p) for p in points if _key(p) not in self.cache))
        if todo:
            recs = self.evaluate([tuple(float(v) for v in p) for p in todo])
            if len(recs) != len(todo):
                raise UsageError(f"evaluate returned {len(recs)} records for {len(todo)}")
            self.cache.update(zip(todo, recs, strict=True))

    def entry(self, centre: int, axis: int | None, direction: int, role: str, gen: int, theta):
        """Log one use of an evaluated probe; returns (its record, whether it passes)."""
        rec = self.cache[_key(theta)]
        ok = passes(rec, self.criterion)
        self.log.append(
            {
                "centre": centre,
                "axis": "" if axis is None else self.names[axis],
                "direction": direction,
                "role": role,
                "generation": gen,
                **{n: float(v) for n, v in zip(self.names, theta, strict=True)},
                "passes": ok,
                "outcome": describe(rec),
                **{k: rec.get(k) for k in RECORD_KEYS},
            }
        )
        return rec, ok

    def theta_of(self, ray: _Ray, x: float) -> tuple[float, ...]:
        c = list(self.centres[ray.key])
        c[ray.axis] = x
        return tuple(float(v) for v in c)

    def next_probes(self) -> list[tuple[_Ray, float, str]]:
        return [(r, *nxt) for r in self.rays if (nxt := r.next()) is not None]

    def run(self, progress: Callable[[int, int], None] | None) -> None:
        """Generation 0: the centres and (speculatively) the first march probe of every line;
        then the next probe of every open line per generation until all are done."""
        gen = 0
        pending = self.next_probes()
        self.simulate(self.centres + [self.theta_of(r, x) for r, x, _ in pending])
        self.centre_ok = [
            self.entry(i, None, 0, "centre", gen, c)[1] for i, c in enumerate(self.centres)
        ]
        while True:
            for r, x, role in pending:
                if not self.centre_ok[r.key]:
                    r.done, r.limited_by = True, "centre does not pass"
                    continue
                rec, ok = self.entry(r.key, r.axis, r.direction, role, gen, self.theta_of(r, x))
                r.update(x, role, ok, rec)
            if progress is not None:
                progress(gen, len(self.cache))
            pending = self.next_probes()
            if not pending:
                return
            gen += 1
            self.simulate([self.theta_of(r, x) for r, x, _ in pending])

    def results(self) -> list[dict]:
        out = []
        for i, c in enumerate(self.centres):
            item: dict = {"record": self.cache[_key(c)], "passes": self.centre_ok[i]}
            if self.centre_ok[i]:
                mine = {(r.axis, r.direction): r for r in self.rays if r.key == i}
                item["axes"] = {
                    n: _interval(n, mine[(a, -1)], mine[(a, +1)], float(self.rng[a]))
                    for a, n in enumerate(self.names)
                }
            out.append(item)
        return out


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
) -> tuple[list[dict], list[dict], list[dict]]:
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
        criterion: ``stable`` or ``walking`` (:func:`comanwalk.outcome.criteria.passes`).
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

    Raises:
        UsageError: a bad criterion, resolution, bisection count, box, names or centre.
    """
    check_criterion(criterion)
    check_steps(resolution, bisections)
    box, names = _box_and_names(bounds, names, centres)
    scan = _Scan(centres, box, names, evaluate, criterion, resolution, bisections)
    scan.run(progress)
    return scan.results(), scan.log, list(scan.cache.values())


def label(name: str) -> str:
    """The words for a gait parameter in the summary and the figure (``step size``, ``sway``,
    …): its short words in the registry (:data:`comanwalk.gait.parameters.PARAMETERS`)."""
    return gait_parameters.short(name)
