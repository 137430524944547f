"""The gait map of a sweep: what each speed's run found, and models of the best step length.

Built from the stored runs of a sweep directory alone (no simulation; :func:`gait_map`);
see :mod:`comanwalk.runs.sweep` for what it shows per speed and for the two models of the
most efficient step length L* against V (:func:`fit_models`). The figure is
:func:`comanwalk.figures.gait_map.plot_gait_map`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from comanwalk import config as cfgmod
from comanwalk.config import Config
from comanwalk.errors import StoreError, UsageError
from comanwalk.outcome.criteria import WALKING_THRESHOLDS
from comanwalk.outcome.tally import tally
from comanwalk.runs.meta import now_iso
from comanwalk.runs.store import META_FILE, atomic_write_json, json_safe, load_run

if TYPE_CHECKING:  # matplotlib is imported only when the map is drawn
    pass

__all__ = [
    "DEFAULT_PERIODS_S",
    "FIGURE_FILE",
    "MAP_FILE",
    "GaitMap",
    "GaitPick",
    "ModelFit",
    "SpeedEntry",
    "fit_models",
    "gait_map",
    "is_speed_run",
]

MAP_FILE = "gait_map.json"
FIGURE_FILE = "gait_map.png"
MAP_FORMAT = "comanwalk-gait-map"
MAP_VERSION = 1

#: Periods T [s] of the guide lines L = V·T.
DEFAULT_PERIODS_S = (0.5, 1.0, 2.0)
#: A most efficient step within this fraction of the step range of a box edge is "at_bound".
AT_BOUND_FRACTION = 0.01


def is_speed_run(p: Path) -> bool:
    """Whether ``p`` is a speed's run directory of a sweep (``v<speed>/`` with a run.json)."""
    return p.is_dir() and p.name.startswith("v") and (p / META_FILE).exists()


@dataclass(frozen=True)
class GaitPick:
    """One trial picked for the map.

    Attributes:
        trial: its number in the speed's run.
        step_size_m, lateral_sway_m: θ [m].
        speed_mps: the achieved speed V [m/s].
        reward: eq. (4) [points].
        cost_of_transport: E / (m g d) [–] (NaN if the CoM advanced < 1 mm).
        energy_j: positive mechanical work of the motors [J].
        stable, walking: its class (see the module docstring).
        at_bound: the step is within 1 % of the step range of a gait-box edge.
    """

    trial: int
    step_size_m: float
    lateral_sway_m: float
    speed_mps: float
    reward: float
    cost_of_transport: float
    energy_j: float
    stable: bool
    walking: bool
    at_bound: bool

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class SpeedEntry:
    """One speed of the map: what its run directory holds.

    Attributes:
        speed_mps: the desired speed V_d [m/s] (``run.speed_mps`` of the stored configuration).
        directory: the run directory.
        n_trials, budget, finished: stored trials, the run's ``run.trials``, n_trials ≥ budget.
        n_stable, n_walking: stable trials; walking trials (a subset of the stable ones).
        stable_step_range_m, walking_step_range_m: (min, max) step size [m], ``None`` if none.
        stable_steps_m: the step sizes of the stable trials [m], ascending.
        walking_steps_m: those of the walking trials [m], ascending.
        best: the best trial by reward (``None`` for an empty run).
        most_efficient: the lowest-CoT walking trial, else stable trial (``None`` if none).
        efficient_among: ``"walking"``, ``"stable"`` or ``None``.
    """

    speed_mps: float
    directory: Path
    n_trials: int
    budget: int
    finished: bool
    n_stable: int
    n_walking: int
    stable_step_range_m: tuple[float, float] | None
    walking_step_range_m: tuple[float, float] | None
    stable_steps_m: np.ndarray
    walking_steps_m: np.ndarray
    best: GaitPick | None
    most_efficient: GaitPick | None
    efficient_among: str | None

    def to_dict(self) -> dict:
        return {
            "speed_mps": self.speed_mps,
            "directory": self.directory.name,
            "trials": self.n_trials,
            "budget": self.budget,
            "finished": self.finished,
            "n_stable": self.n_stable,
            "n_walking": self.n_walking,
            "stable_step_range_m": _pair_or_none(self.stable_step_range_m),
            "walking_step_range_m": _pair_or_none(self.walking_step_range_m),
            "best_by_reward": None if self.best is None else self.best.to_dict(),
            "most_efficient": (
                None if self.most_efficient is None else self.most_efficient.to_dict()
            ),
            "efficient_among": self.efficient_among,
        }


@dataclass
class ModelFit:
    """A least-squares model of the most efficient step length L* [m] against speed V [m/s].

    Attributes:
        name: ``"constant_period"`` (L = V·T*) or ``"line"`` (L = a + b·V).
        params: ``{"period_s": T*}`` or ``{"intercept_m": a, "slope_s": b}``.
        speeds_mps, steps_m: the fitted points (V, L*).
        residuals_m: Lᵢ − L̂(Vᵢ) [m], in the order of the points.
        rms_m: root mean square of the residuals [m]; max_abs_m: the largest |residual| [m].
        dof: points minus parameters (0: the fit is exact and the residuals say nothing).
    """

    name: str
    params: dict[str, float]
    speeds_mps: np.ndarray
    steps_m: np.ndarray
    residuals_m: np.ndarray
    rms_m: float
    max_abs_m: float
    dof: int

    def predict(self, speed_mps: float | np.ndarray) -> np.ndarray | float:
        """L̂(V) [m] for a speed or an array of speeds [m/s]."""
        v = np.asarray(speed_mps, dtype=float)
        if self.name == "constant_period":
            out = v * self.params["period_s"]
        else:
            out = self.params["intercept_m"] + self.params["slope_s"] * v
        return float(out) if out.ndim == 0 else out

    def describe(self) -> str:
        if self.name == "constant_period":
            head = f"L = V * T*, T* = {self.params['period_s']:.3f} s"
        else:
            head = (
                f"L = a + b V, a = {self.params['intercept_m']:.4f} m, "
                f"b = {self.params['slope_s']:.3f} s"
            )
        res = ", ".join(f"{r * 1e3:+.1f}" for r in self.residuals_m)
        tail = " (exact: as many parameters as points)" if self.dof == 0 else ""
        return (
            f"{head}; {self.speeds_mps.size} points, residuals [mm] {res}; "
            f"rms {self.rms_m * 1e3:.1f} mm, max {self.max_abs_m * 1e3:.1f} mm{tail}"
        )

    def to_dict(self) -> dict:
        return {
            "model": "L = V * T*" if self.name == "constant_period" else "L = a + b * V",
            **self.params,
            "points": int(self.speeds_mps.size),
            "dof": self.dof,
            "speeds_mps": self.speeds_mps.tolist(),
            "steps_m": self.steps_m.tolist(),
            "residuals_m": self.residuals_m.tolist(),
            "rms_m": self.rms_m,
            "max_abs_residual_m": self.max_abs_m,
        }


@dataclass
class GaitMap:
    """The gait map of a sweep directory (see the module docstring).

    Attributes:
        directory: the sweep directory.
        entries: one :class:`SpeedEntry` per stored speed, by increasing speed.
        fits: the fitted models by name (absent when there are too few points).
        step_bounds_m: the gait box's step range [m] (of the first run).
        notes: what the reader should know (unfinished runs, differing configurations, …).
        json_path: ``gait_map.json`` once written (``None`` before).
    """

    directory: Path
    entries: list[SpeedEntry]
    fits: dict[str, ModelFit]
    step_bounds_m: tuple[float, float]
    notes: list[str] = field(default_factory=list)
    json_path: Path | None = None

    @property
    def speeds(self) -> list[float]:
        return [e.speed_mps for e in self.entries]

    def entry(self, speed_mps: float) -> SpeedEntry:
        """The entry of a speed (exact match)."""
        for e in self.entries:
            if e.speed_mps == float(speed_mps):
                return e
        raise KeyError(speed_mps)

    def to_dict(self) -> dict:
        return {
            "format": MAP_FORMAT,
            "format_version": MAP_VERSION,
            "created": now_iso(),
            "walking": dict(WALKING_THRESHOLDS),
            "step_bounds_m": list(self.step_bounds_m),
            "speeds": [e.to_dict() for e in self.entries],
            "fits": {k: f.to_dict() for k, f in self.fits.items()},
            "notes": list(self.notes),
            "figure": FIGURE_FILE,
        }

    def table(self) -> str:
        """One aligned line per speed."""
        head = (
            "V_d_mps",
            "trials",
            "stable",
            "walking",
            "stable_steps_m",
            "walking_steps_m",
            "efficient_step_m",
            "CoT",
            "V_mps",
            "among",
            "best_reward_step_m",
        )

        def rng(r):
            return "-" if r is None else f"{r[0]:.3f}-{r[1]:.3f}"

        body = []
        for e in self.entries:
            m, b = e.most_efficient, e.best
            body.append(
                (
                    f"{e.speed_mps:g}",
                    f"{e.n_trials}/{e.budget}",
                    str(e.n_stable),
                    str(e.n_walking),
                    rng(e.stable_step_range_m),
                    rng(e.walking_step_range_m),
                    "-" if m is None else f"{m.step_size_m:.4f}" + ("*" if m.at_bound else ""),
                    "-" if m is None else f"{m.cost_of_transport:.3f}",
                    "-" if m is None else f"{m.speed_mps:.4f}",
                    e.efficient_among or "-",
                    "-" if b is None else f"{b.step_size_m:.4f}",
                )
            )
        widths = [max(len(x) for x in col) for col in zip(head, *body, strict=True)]
        return "\n".join(
            "  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True)).rstrip()
            for line in (head, *body)
        )


def _pair_or_none(r):
    return None if r is None else [float(r[0]), float(r[1])]


def _pick(df: pd.DataFrame, i: int, stable, walking, bounds) -> GaitPick:
    r = df.iloc[i]
    lo, hi = bounds
    step = float(r["step_size_m"])
    tol = AT_BOUND_FRACTION * (hi - lo)
    return GaitPick(
        trial=int(r["trial"]),
        step_size_m=step,
        lateral_sway_m=float(r["lateral_sway_m"]),
        speed_mps=float(r["speed_mps"]),
        reward=float(r["reward"]),
        cost_of_transport=float(r["cost_of_transport"]),
        energy_j=float(r["energy_j"]),
        stable=bool(stable[i]),
        walking=bool(walking[i]),
        at_bound=bool(step <= lo + tol or step >= hi - tol),
    )


def _entry(directory: Path, cfg: Config, df: pd.DataFrame) -> SpeedEntry:
    t = tally(df)  # the one run summary: counts, ranges, best by reward
    n, stable, walking = t.n, t.stable, t.walking
    step = df["step_size_m"].to_numpy(dtype=float)
    cot = df["cost_of_transport"].to_numpy(dtype=float)
    trial = df["trial"].to_numpy(dtype=int)
    bounds = tuple(float(b) for b in cfg.gait.step_size_bounds_m)
    best = None if t.best is None else _pick(df, t.best, stable, walking, bounds)
    efficient, among = None, None
    for name, mask in (("walking", walking), ("stable", stable)):
        rows = np.flatnonzero(mask & np.isfinite(cot))
        if rows.size:
            i = int(rows[np.lexsort((trial[rows], cot[rows]))[0]])  # lowest CoT, ties by trial
            efficient, among = _pick(df, i, stable, walking, bounds), name
            break
    return SpeedEntry(
        speed_mps=float(cfg.run.speed_mps),
        directory=directory,
        n_trials=n,
        budget=int(cfg.run.trials),
        finished=n >= cfg.run.trials,
        n_stable=t.n_stable,
        n_walking=t.n_walking,
        stable_step_range_m=t.stable_step_range_m,
        walking_step_range_m=t.walking_step_range_m,
        stable_steps_m=np.sort(step[stable]),
        walking_steps_m=np.sort(step[walking]),
        best=best,
        most_efficient=efficient,
        efficient_among=among,
    )


def fit_models(
    speeds_mps: Sequence[float] | np.ndarray, steps_m: Sequence[float] | np.ndarray
) -> dict[str, ModelFit]:
    """Least-squares models of the most efficient step length against speed.

    ``constant_period`` (L = V·T*, needs one point) and ``line`` (L = a + b·V, needs two
    distinct speeds); a model without enough points is left out.
    """
    v = np.asarray(speeds_mps, dtype=float).reshape(-1)
    L = np.asarray(steps_m, dtype=float).reshape(-1)
    if v.shape != L.shape:
        raise ValueError(f"speeds and steps differ in length ({v.size} vs {L.size})")
    fits: dict[str, ModelFit] = {}

    def make(name, params, predicted, n_params):
        res = L - predicted
        return ModelFit(
            name=name,
            params=params,
            speeds_mps=v.copy(),
            steps_m=L.copy(),
            residuals_m=res,
            rms_m=float(np.sqrt(np.mean(res**2))),
            max_abs_m=float(np.max(np.abs(res))),
            dof=int(v.size - n_params),
        )

    if v.size >= 1:
        period = float(np.dot(v, L) / np.dot(v, v))  # argmin_T Σ (Lᵢ − Vᵢ T)²
        fits["constant_period"] = make("constant_period", {"period_s": period}, v * period, 1)
    if np.unique(v).size >= 2:
        A = np.column_stack([np.ones_like(v), v])
        (a, b), *_ = np.linalg.lstsq(A, L, rcond=None)
        fits["line"] = make("line", {"intercept_m": float(a), "slope_s": float(b)}, a + b * v, 2)
    return fits


#: What the runs of one gait map may differ in: how they were executed, and the speed.
_SAME_MAP = (*cfgmod.EXECUTION, "run.speed_mps")


def gait_map(
    out_dir: str | Path,
    *,
    write: bool = True,
) -> GaitMap:
    """The gait map of every speed stored in a sweep directory (no simulation).

    Reads each ``<out_dir>/v*/`` run (``run.json``, ``trials.parquet``); the speed is the
    stored ``run.speed_mps``. Unfinished runs are mapped with what they hold (noted).

    Args:
        out_dir: the sweep directory.
        write: write ``gait_map.json`` into ``out_dir`` (``gait_map.png`` is drawn by
            :func:`comanwalk.figures.gait_map.plot_gait_map`, which ``comanwalk sweep``
            calls).

    Raises:
        UsageError: no such directory, no run in it, a corrupt store, two runs of one speed.
    """
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise UsageError(f"sweep directory {out_dir} does not exist")
    runs = sorted(p for p in out_dir.iterdir() if is_speed_run(p))
    if not runs:
        raise UsageError(f"{out_dir} holds no speed run (no v<speed>/{META_FILE}); run the sweep")
    entries: list[SpeedEntry] = []
    configs: list[tuple[Path, Config]] = []
    for p in runs:
        try:
            run = load_run(p)  # one read: a running job may append meanwhile
        except StoreError as exc:
            raise UsageError(f"{p}: {exc}") from None
        cfg, df = run.config, run.trials
        entries.append(_entry(p, cfg, df))
        configs.append((p, cfg))
    order = np.argsort([e.speed_mps for e in entries], kind="stable")
    entries = [entries[i] for i in order]
    configs = [configs[i] for i in order]
    for a, b in zip(entries, entries[1:], strict=False):
        if a.speed_mps == b.speed_mps:
            raise UsageError(
                f"{a.directory.name} and {b.directory.name} are both runs at {a.speed_mps:g} m/s"
            )

    notes = []
    unfinished = [e for e in entries if not e.finished]
    if unfinished:
        notes.append(
            "unfinished: "
            + ", ".join(f"{e.speed_mps:g} m/s ({e.n_trials}/{e.budget})" for e in unfinished)
        )
    ref_dir, ref = configs[0]
    for p, cfg in configs[1:]:
        diff = cfgmod.first_difference(
            cfgmod.comparable(ref, _SAME_MAP), cfgmod.comparable(cfg, _SAME_MAP)
        )
        if diff:
            notes.append(f"{p.name} differs from {ref_dir.name} in {diff} (not one sweep?)")
    none = [e for e in entries if e.most_efficient is None]
    if none:
        notes.append(
            "no stable gait with a cost of transport at "
            + ", ".join(f"{e.speed_mps:g}" for e in none)
            + " m/s"
        )
    stable_only = [e for e in entries if e.efficient_among == "stable"]
    if stable_only:
        notes.append(
            "no walking gait at "
            + ", ".join(f"{e.speed_mps:g}" for e in stable_only)
            + " m/s: the most efficient stable gait is used there"
        )
    at_bound = [e for e in entries if e.most_efficient is not None and e.most_efficient.at_bound]
    if at_bound:
        notes.append(
            "most efficient step at the edge of the gait box at "
            + ", ".join(f"{e.speed_mps:g}" for e in at_bound)
            + " m/s: the optimum may lie outside the box"
        )

    picked = [e for e in entries if e.most_efficient is not None]
    fits = fit_models([e.speed_mps for e in picked], [e.most_efficient.step_size_m for e in picked])
    bounds = tuple(float(b) for b in ref.gait.step_size_bounds_m)
    gm = GaitMap(out_dir, entries, fits, bounds, notes)
    if write:
        gm.json_path = out_dir / MAP_FILE
        atomic_write_json(gm.json_path, json_safe(gm.to_dict()))
    return gm
