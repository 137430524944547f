"""``comanwalk sweep``: one RLPF run per walking speed, then the gait map across speeds.

The paper's conclusion asks to "predict the optimal step length for a given walking speed"
(§6). A sweep runs :func:`comanwalk.runs.learn.learn` once per desired speed V_d and puts the runs
side by side:

* every speed is its own run directory ``<out>/v<speed>/`` (``v0.05``, ``v0.12``, …), written
  exactly as ``comanwalk learn --resume --out <out>/v<speed>`` writes it: a missing directory
  starts the run, an unfinished one is continued exactly, a finished one is left as it is;
* the configuration of speed V is the base configuration (``--config``, else
  :class:`comanwalk.config.Config`) with ``run.speed_mps = V`` and the ``--trials``/``--seed``/
  ``--workers`` flags. The RLPF settings are the base configuration's for *every* speed — by
  default those of the 0.05 m/s experiment (L = 20, ε₀ = 0.10, λ = 0.977, σ = 30, tuned for
  120 trials, and not rescaled to another ``--trials``); a ``--config`` file gives others.
  Every speed gets the same run seed, so the first ``rlpf.n_init`` (uniform) trials try the
  same θ at every speed: the speeds are paired;
* then :func:`gait_map` builds the map from the stored runs alone (no simulation) and writes
  ``gait_map.json`` and ``gait_map.png`` into ``<out>``. ``comanwalk sweep --out DIR --no-run``
  redraws it.

What the map shows per speed (stable, walking and the CoT are those of
:mod:`comanwalk.analysis.report`):

=======================  ==================================================================
stable step range        smallest / largest step size L [m] of the stable trials (did not
                         fall, status ``ok``): the span found, not a claim that every step in
                         between is stable (the stable steps are drawn as dots)
walking step range       the same over the *walking* trials: stable, every foothold within
                         1 cm of the plan (``foothold_error_m ≤ 0.01``) and the swing feet
                         unloaded (``max_swing_load_n < 1``)
most efficient gait      the lowest cost of transport CoT = E / (m g d) among the walking
                         trials, or among the stable ones when none walks (``among`` says
                         which); trials without a CoT (CoM advanced < 1 mm) are left out
best gait by reward      the largest reward of eq. (4) (the first on ties), stable or not
=======================  ==================================================================

and, as a guide, the constant-period lines L = V·T (the pattern's step period is
T = L / V_d, README "Gait"). Two simple models of the most efficient step length L* against
V are fitted by least squares over the speeds that have one (:func:`fit_models`):

* ``constant_period``: L* = V·T*, T* = Σ VᵢLᵢ / Σ Vᵢ² (one parameter: a preferred period);
* ``line``: L* = a + b·V (needs two distinct speeds; with exactly two it is exact).

Each reports its residuals Lᵢ − L̂(Vᵢ) [m] and their root mean square. A most efficient step at
the edge of the gait box (within 1 % of its range) is flagged ``at_bound``: there the optimum
may lie outside the searched box.

Python API: :func:`sweep` (validate everything, run what is missing, draw the map),
:func:`gait_map` (the map from the stores), :func:`parse_speeds`; :func:`sweep_command` is the
Typer command.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np
import pandas as pd
import typer

from comanwalk import config as cfgmod
from comanwalk.config import Config, ConfigError
from comanwalk.errors import UsageError
from comanwalk.outcome.criteria import WALKING_RULE, WALKING_THRESHOLDS, walking_mask
from comanwalk.runs import learn as lm
from comanwalk.runs.farm import TrialFn
from comanwalk.runs.store import (
    META_FILE,
    StoreError,
    atomic_write_json,
    is_empty_dir,
    json_safe,
    read_meta,
    read_trials,
)
from comanwalk.runs.trial import run_trial

if TYPE_CHECKING:  # matplotlib is imported only when the map is drawn
    from comanwalk.figures import kit

__all__ = [
    "DEFAULT_OUT",
    "DEFAULT_PERIODS_S",
    "FIGURE_FILE",
    "MAP_FILE",
    "GaitMap",
    "GaitPick",
    "ModelFit",
    "SpeedEntry",
    "UsageError",
    "SweepResult",
    "fit_models",
    "gait_map",
    "parse_speeds",
    "plot_gait_map",
    "speed_dir",
    "sweep",
    "sweep_command",
]

MAP_FILE = "gait_map.json"
FIGURE_FILE = "gait_map.png"
MAP_FORMAT = "comanwalk-gait-map"
MAP_VERSION = 1

#: Default sweep directory (deterministic, so rerunning the same command resumes it).
DEFAULT_OUT = Path("results/sweep")
#: Periods T [s] of the guide lines L = V·T.
DEFAULT_PERIODS_S = (0.5, 1.0, 2.0)
#: A most efficient step within this fraction of the step range of a box edge is "at_bound".
AT_BOUND_FRACTION = 0.01


# ----------------------------------------------------------------------------- inputs


def parse_speeds(text: str | Sequence[float]) -> list[float]:
    """``"0.03,0.05,0.1"`` (or a sequence) → the speeds [m/s], in the order given.

    Raises:
        UsageError: empty list or item, a non-numeric or non-finite item, a speed ≤ 0, or the
            same speed twice (``0.1`` and ``0.10`` are the same speed).
    """
    if isinstance(text, str):
        items = [s.strip() for s in text.split(",")]
        if not text.strip():
            raise UsageError("--speeds is empty; give speeds in m/s, e.g. --speeds 0.05,0.1")
        if any(not s for s in items):
            raise UsageError(f"--speeds {text!r} has an empty item (two commas, or one at an end)")
    else:
        items = list(text)
        if not items:
            raise UsageError("--speeds is empty; give speeds in m/s, e.g. --speeds 0.05,0.1")
    speeds = []
    for s in items:
        try:
            if isinstance(s, bool):
                raise ValueError
            v = float(s)
        except (TypeError, ValueError):
            raise UsageError(f"--speeds: {s!r} is not a number (speeds in m/s)") from None
        if not math.isfinite(v) or v <= 0:
            raise UsageError(f"--speeds: every speed must be a finite number > 0 m/s, got {s!r}")
        speeds.append(v)
    seen: dict[float, Any] = {}
    for s, v in zip(items, speeds, strict=True):
        if v in seen:
            raise UsageError(f"--speeds: {s!r} repeats {seen[v]!r} (each speed once)")
        seen[v] = s
    return speeds


def speed_dir(out: str | Path, speed_mps: float) -> Path:
    """``<out>/v<speed>``: the run directory of one speed (``v0.05``; shortest exact form)."""
    return Path(out) / f"v{float(speed_mps)!r}"


def speed_config(base: Config, speed_mps: float) -> Config:
    """The base configuration at ``speed_mps`` (everything else, RLPF included, unchanged)."""
    return cfgmod.with_overrides(base, {"run": {"speed_mps": float(speed_mps)}})


def _check_config(cfg: Config) -> None:
    r = cfg.rlpf
    if cfg.run.trials >= 1 and cfg.run.trials < r.n_init:
        raise UsageError(
            f"--trials ({cfg.run.trials}) must be >= rlpf.n_init ({r.n_init}), the initial "
            "uniform trials of RLPF (lower it in a --config file)"
        )
    if cfg.run.batch > r.n_init:
        raise UsageError(
            f"run.batch ({cfg.run.batch}) must not exceed rlpf.n_init ({r.n_init}): the first "
            "generation is drawn uniformly"
        )
    try:
        lm.check_config(cfg)
    except UsageError as exc:
        raise UsageError(str(exc)) from None


def _is_speed_run(p: Path) -> bool:
    return p.is_dir() and p.name.startswith("v") and (p / META_FILE).exists()


def _check_out(directory: Path) -> None:
    if directory.exists() and not directory.is_dir():
        raise UsageError(f"--out {directory} exists and is not a directory")
    if not directory.is_dir() or is_empty_dir(directory):
        return
    ours = (directory / MAP_FILE).exists() or any(_is_speed_run(p) for p in directory.iterdir())
    if not ours:
        raise UsageError(
            f"--out {directory} is not empty and holds no sweep; choose another directory"
        )


# ----------------------------------------------------------------------------- the map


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
        figure: the drawn figure (``None`` when not drawn).
        json_path, png_path: the written files (``None`` when not written).
    """

    directory: Path
    entries: list[SpeedEntry]
    fits: dict[str, ModelFit]
    step_bounds_m: tuple[float, float]
    notes: list[str] = field(default_factory=list)
    figure: kit.FigureData | None = None
    json_path: Path | None = None
    png_path: Path | None = None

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
            "created": lm.now_iso(),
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
    n = len(df)
    stable, walking = lm.stable_mask(df), walking_mask(df)
    step = df["step_size_m"].to_numpy(dtype=float)
    cot = df["cost_of_transport"].to_numpy(dtype=float)
    trial = df["trial"].to_numpy(dtype=int)
    bounds = tuple(float(b) for b in cfg.gait.step_size_bounds_m)

    def span(mask):
        return (float(step[mask].min()), float(step[mask].max())) if mask.any() else None

    best = None
    if n:
        b = int(np.argmax(df["reward"].to_numpy(dtype=float)))  # the first on ties
        best = _pick(df, b, stable, walking, bounds)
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
        n_stable=int(stable.sum()),
        n_walking=int(walking.sum()),
        stable_step_range_m=span(stable),
        walking_step_range_m=span(walking),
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
    periods_s: Sequence[float] = DEFAULT_PERIODS_S,
) -> GaitMap:
    """The gait map of every speed stored in a sweep directory (no simulation).

    Reads each ``<out_dir>/v*/`` run (``run.json``, ``trials.parquet``); the speed is the
    stored ``run.speed_mps``. Unfinished runs are mapped with what they hold (noted).

    Args:
        out_dir: the sweep directory.
        write: write ``gait_map.json`` and ``gait_map.png`` into ``out_dir``.
        periods_s: periods T [s] of the guide lines L = V·T.

    Raises:
        UsageError: no such directory, no run in it, a corrupt store, two runs of one speed.
    """
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise UsageError(f"sweep directory {out_dir} does not exist")
    runs = sorted(p for p in out_dir.iterdir() if _is_speed_run(p))
    if not runs:
        raise UsageError(f"{out_dir} holds no speed run (no v<speed>/{META_FILE}); run the sweep")
    entries: list[SpeedEntry] = []
    configs: list[tuple[Path, Config]] = []
    for p in runs:
        try:
            meta = read_meta(p)
            cfg = cfgmod.from_dict(meta["config"])
            df = read_trials(p)  # one read: a running job may append meanwhile
        except (StoreError, ConfigError) as exc:
            raise UsageError(f"{p}: {exc}") from None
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
        gm.png_path = out_dir / FIGURE_FILE
        gm.figure = plot_gait_map(gm, gm.png_path, periods_s=periods_s)
        gm.json_path = out_dir / MAP_FILE
        atomic_write_json(gm.json_path, json_safe(gm.to_dict()))
    return gm


# ----------------------------------------------------------------------------- the figure

_C_STABLE_BAR = "#9ecae1"
_C_WALKING_BAR = "#08519c"
_C_LINE_FIT = "#9467bd"
_C_PERIOD_FIT = "#ff7f0e"


def _bars(entries, ranges) -> tuple[np.ndarray, np.ndarray]:
    """x, y of vertical bars as one polyline broken by NaN: (V, lo), (V, hi), NaN, …"""
    x, y = [], []
    for e, r in zip(entries, ranges, strict=True):
        if r is not None:
            x += [e.speed_mps, e.speed_mps, np.nan]
            y += [r[0], r[1], np.nan]
    return np.asarray(x, dtype=float), np.asarray(y, dtype=float)


def plot_gait_map(
    gm: GaitMap,
    out: str | Path | None = None,
    *,
    periods_s: Sequence[float] = DEFAULT_PERIODS_S,
) -> kit.FigureData:
    """Step size against speed: stable and walking step ranges, the most efficient step, the
    best-reward step, the guide lines L = V·T and the fitted models.

    Series (in the returned :class:`~comanwalk.figures.kit.FigureData`): ``"stable_range"`` and
    ``"walking_range"`` (vertical bars as one NaN-broken line: (V, min), (V, max), NaN, …),
    ``"stable_steps"`` (every stable trial), ``"efficient_walking"`` / ``"efficient_stable"``
    (the most efficient step, by ``among``; ids = trial numbers), ``"best_reward"``,
    ``"no_stable"`` (speeds without a stable gait, at the box's lower edge), ``"period_<T>"``
    (guide lines), ``"fit_constant_period"`` and ``"fit_line"``.
    """
    from comanwalk.figures import kit, plots

    plt = plots.plt
    entries = gm.entries
    v = np.array([e.speed_mps for e in entries], dtype=float)
    lo_b, hi_b = gm.step_bounds_m
    pad = 0.03 * (hi_b - lo_b)
    xmax = 1.12 * float(v.max())
    xs = np.linspace(0.0, xmax, 50)
    with plt.rc_context(kit.STYLE):
        fig, ax = plt.subplots(figsize=(8.0, 5.0))
        panel = kit.Panel()
        for T in periods_s:
            kit.line_series(
                ax,
                panel,
                f"period_{T:g}",
                xs,
                xs * T,
                label="",
                color=kit.C_REF,
                linestyle=":",
                linewidth=0.9,
                zorder=1,
            )
            # label where the line leaves the axes (top edge or right edge)
            xe = min(xmax, (hi_b + pad) / T)
            ax.annotate(
                f"T = {T:g} s",
                (xe, xe * T),
                xytext=(-3, -3),
                textcoords="offset points",
                ha="right",
                va="top",
                fontsize=7.5,
                color=kit.C_REF,
            )
        x, y = _bars(entries, [e.stable_step_range_m for e in entries])
        art = kit.line_series(
            ax,
            panel,
            "stable_range",
            x,
            y,
            label="stable step range",
            color=_C_STABLE_BAR,
            linewidth=10,
            solid_capstyle="butt",
            marker="_",
            markersize=10,
            markeredgewidth=1.5,
            zorder=2,
        )
        if not np.isfinite(x).any():  # nothing to show: keep it out of the legend
            art.set_label("_nolegend_")
        x, y = _bars(entries, [e.walking_step_range_m for e in entries])
        art = kit.line_series(
            ax,
            panel,
            "walking_range",
            x,
            y,
            label=f"walking step range ({WALKING_RULE})",
            color=_C_WALKING_BAR,
            linewidth=4,
            solid_capstyle="butt",
            marker="_",
            markersize=7,
            markeredgewidth=1.5,
            zorder=3,
        )
        if not np.isfinite(x).any():  # nothing to show: keep it out of the legend
            art.set_label("_nolegend_")
        sx = np.concatenate([np.full(e.stable_steps_m.size, e.speed_mps) for e in entries])
        sy = np.concatenate([e.stable_steps_m for e in entries])
        kit.scatter_series(
            ax,
            panel,
            "stable_steps",
            sx,
            sy,
            label="stable trials (their steps)",
            marker="_",
            s=160,  # wider than the bars: every trial shows as a notch
            color="black",
            alpha=0.6,
            linewidths=0.8,
            zorder=4,
        )
        for among, face in (("walking", kit.C_BEST), ("stable", "white")):
            mine = [e for e in entries if e.efficient_among == among]
            kit.scatter_series(
                ax,
                panel,
                f"efficient_{among}",
                [e.speed_mps for e in mine],
                [e.most_efficient.step_size_m for e in mine],
                label=f"lowest cost of transport ({among} gaits)",
                marker=kit.M_BEST,
                ids=[e.most_efficient.trial for e in mine],
                s=150,
                facecolors=face,
                edgecolors="black",
                linewidths=0.8,
                zorder=6,
            )
        best = [e for e in entries if e.best is not None]
        kit.scatter_series(
            ax,
            panel,
            "best_reward",
            [e.speed_mps for e in best],
            [e.best.step_size_m for e in best],
            label="best reward (eq. 4)",
            marker="+",
            ids=[e.best.trial for e in best],
            s=60,
            color=kit.C_REF,
            linewidths=1.2,
            zorder=5,
        )
        none = [e for e in entries if e.n_stable == 0]
        kit.scatter_series(
            ax,
            panel,
            "no_stable",
            [e.speed_mps for e in none],
            [lo_b] * len(none),
            label="no stable gait",
            marker=kit.M_FALLEN,
            s=40,
            color=kit.C_FALLEN,
            linewidths=1.4,
            zorder=5,
            clip_on=False,
        )
        fp = gm.fits.get("constant_period")
        if fp is not None:
            kit.line_series(
                ax,
                panel,
                "fit_constant_period",
                xs,
                fp.predict(xs),
                label=(
                    f"fit L = V\u00b7T*, T* = {fp.params['period_s']:.2f} s "
                    f"(rms {fp.rms_m * 1e3:.1f} mm)"
                ),
                color=_C_PERIOD_FIT,
                linestyle="--",
                linewidth=1.4,
                zorder=4,
            )
        fl = gm.fits.get("line")
        if fl is not None:
            xl = np.linspace(float(fl.speeds_mps.min()), float(fl.speeds_mps.max()), 20)
            kit.line_series(
                ax,
                panel,
                "fit_line",
                xl,
                fl.predict(xl),
                label=(
                    f"fit L = a + bV, a = {fl.params['intercept_m'] * 100:.1f} cm, "
                    f"b = {fl.params['slope_s']:.2f} s (rms {fl.rms_m * 1e3:.1f} mm)"
                ),
                color=_C_LINE_FIT,
                linestyle="-",
                linewidth=1.4,
                zorder=4,
            )
        ax.set_xlim(0.0, xmax)
        ax.set_ylim(lo_b - pad, hi_b + pad)
        ax.set_xlabel("desired speed V_d [m/s]")
        ax.set_ylabel("step size L [m]")
        trials = sorted({e.budget for e in entries})
        each = (
            f"{trials[0]} trials each"
            if len(trials) == 1
            else "trials " + "/".join(map(str, trials))
        )
        title = f"Gait map \u2014 {len(entries)} speeds, {each}"
        ax.set_title(title)
        panel.notes.extend(gm.notes)
        for k, note in enumerate(panel.notes):
            ax.text(
                0.0,
                -0.12 - 0.05 * k,
                note,
                transform=ax.transAxes,
                ha="left",
                va="top",
                color=kit.C_REF,
                fontsize=7.5,
            )
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
        kit.finish_panel(ax, panel)
        path = kit.save_figure(fig, out)
        plt.close(fig)
    return kit.FigureData("gait_map", title, path, {"main": panel})


# ----------------------------------------------------------------------------- the sweep


@dataclass
class SweepResult:
    """What :func:`sweep` did and left in its directory.

    Attributes:
        directory: the sweep directory.
        speeds: the speeds asked for, in the order run.
        runs: the :class:`comanwalk.runs.learn.LearnResult` of each, in the same order.
        new_trials: trials simulated by this call (0: everything was stored already).
        gait_map: the map of every speed stored in ``directory``.
    """

    directory: Path
    speeds: list[float]
    runs: list[lm.LearnResult]
    new_trials: int
    gait_map: GaitMap


def sweep(
    base: Config,
    speeds: str | Sequence[float],
    out_dir: str | Path = DEFAULT_OUT,
    *,
    quiet: bool = False,
    progress: TextIO | None = None,
    trial_fn: TrialFn = run_trial,
    periods_s: Sequence[float] = DEFAULT_PERIODS_S,
) -> SweepResult:
    """Run (or continue) one learning run per speed, then write the gait map.

    Everything is validated before anything is written: the speeds, every speed's
    configuration and every existing run directory (it must be a store of the same
    configuration, replayed exactly; :func:`comanwalk.runs.learn.prepare`).

    Args:
        base: the configuration of every speed (``run.speed_mps`` is replaced).
        speeds: the desired speeds [m/s] (a comma list or a sequence).
        out_dir: the sweep directory; speed V goes to :func:`speed_dir` ``(out_dir, V)``.
        quiet: no progress output.
        progress: stream for progress (default ``sys.stderr``).
        trial_fn: the workers' trial function (default the simulated trial).
        periods_s: periods of the guide lines of the figure.

    Raises:
        UsageError: a usage error (speeds, settings, directories, a stored run of another
            configuration or one that does not replay).
        StoreError, FarmError: a failure while running (what finished is stored).
    """
    progress = sys.stderr if progress is None else progress
    say = (
        (lambda msg: None)
        if quiet
        else (lambda msg: (progress.write(msg + "\n"), progress.flush()))
    )
    speed_list = parse_speeds(speeds)
    out_dir = Path(out_dir)
    cfgs = [speed_config(base, v) for v in speed_list]
    for cfg in cfgs:
        _check_config(cfg)
    _check_out(out_dir)
    plans = []
    for v, cfg in zip(speed_list, cfgs, strict=True):
        d = speed_dir(out_dir, v)
        try:
            plans.append(lm.prepare(cfg, d, resume=True))
        except (UsageError, StoreError) as exc:
            for p in plans:
                lm.close_client(p)
            raise UsageError(f"{v:g} m/s ({d}): {exc}") from None
    done = sum(p.finished for p in plans)
    say(
        f"comanwalk sweep: {len(plans)} speeds ({', '.join(f'{v:g}' for v in speed_list)} m/s), "
        f"{base.run.trials} trials each; {done} already finished -> {out_dir}"
    )
    runs, new = [], 0
    for i, (v, plan) in enumerate(zip(speed_list, plans, strict=True), start=1):
        if plan.finished:
            say(f"comanwalk sweep: [{i}/{len(plans)}] {v:g} m/s: finished, left as it is")
        res = lm.execute(plan, trial_fn=trial_fn, progress=progress, quiet=quiet)
        runs.append(res)
        new += res.new_trials
        if res.new_trials:
            st = int(lm.stable_mask(res.trials).sum())
            say(
                f"comanwalk sweep: [{i}/{len(plans)}] {v:g} m/s: {res.new_trials} new trials, "
                f"{st} of {len(res.trials)} stable"
            )
    gm = gait_map(out_dir, periods_s=periods_s)
    return SweepResult(out_dir, speed_list, runs, new, gm)


# ----------------------------------------------------------------------------- the command


def _fail(message: str, code: int = 2):
    typer.echo(f"comanwalk: error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(code)


def _report(gm: GaitMap) -> None:
    typer.echo(gm.table())
    for name in ("constant_period", "line"):
        if name in gm.fits:
            typer.echo(f"fit {name}: {gm.fits[name].describe()}")
    if not gm.fits:
        typer.echo("fit: no speed has a stable gait with a cost of transport")
    for note in gm.notes:
        typer.echo(f"note: {note}")
    typer.echo(f"{gm.json_path}")
    typer.echo(f"{gm.png_path}")


def sweep_command(
    speeds: str | None = typer.Option(
        None,
        "--speeds",
        help="Comma-separated desired speeds in m/s, e.g. 0.03,0.05,0.08,0.1,0.12,0.15.",
    ),
    trials: int | None = typer.Option(
        None, "--trials", help="Trial budget of every speed (default 120)."
    ),
    seed: int | None = typer.Option(None, "--seed", help="Run seed of every speed (default 0)."),
    config: Path | None = typer.Option(
        None,
        "--config",
        help="TOML configuration of every speed (its speed is replaced); default: the built-in "
        "one, whose RLPF settings are the 0.05 m/s experiment's.",
    ),
    out: Path = typer.Option(
        DEFAULT_OUT, "--out", help="Sweep directory; speed V is run in <out>/v<V>/."
    ),
    workers: int | None = typer.Option(None, "--workers", help="Worker processes (default 2)."),
    quiet: bool = typer.Option(False, "--quiet", help="Print only the gait map."),
    servo: str | None = typer.Option(None, "--servo", help=cfgmod.SERVO_HELP),
    no_run: bool = typer.Option(
        False, "--no-run", help="Only redraw the gait map from the runs stored in --out."
    ),
):
    """Learn gaits at several speeds (one resumable run each, in <out>/v<speed>/) and draw the
    gait map: stable and walking step ranges and the most efficient step against speed, with a
    fitted model of the optimal step length (gait_map.json, gait_map.png)."""
    with lm.rerun_to_continue(out):
        try:
            if no_run:
                given = [
                    flag
                    for flag, value in (
                        ("--speeds", speeds),
                        ("--trials", trials),
                        ("--seed", seed),
                        ("--config", config),
                        ("--workers", workers),
                        ("--servo", servo),
                    )
                    if value is not None
                ]
                if given:
                    raise UsageError(
                        f"--no-run redraws the map of every run stored in --out; drop {given[0]}"
                    )
                gm = gait_map(out)
            else:
                if speeds is None:
                    raise UsageError("--speeds is required, e.g. --speeds 0.03,0.05,0.08,0.1")
                speed_list = parse_speeds(speeds)
                base = cfgmod.load(config) if config is not None else Config()
                over = {"trials": trials, "seed": seed, "workers": workers}
                base = cfgmod.with_overrides(
                    base, {"run": {k: v for k, v in over.items() if v is not None}}
                )
                base = cfgmod.with_servo(base, servo)
                gm = sweep(base, speed_list, out, quiet=quiet, progress=sys.stderr).gait_map
        except (UsageError, ConfigError):
            raise  # one stderr line, exit 2 (comanwalk.cli.common.guard)
    _report(gm)
