"""A run as the figures see it: :class:`RunData`, built from the one run reader.

:func:`load_run_data` reads a run directory with :func:`comanwalk.runs.store.load_run` (which
checks ``run.json`` and the trials' schema, and reads stores written before a column group
existed with NaN there and the outcome of their time) and lays the trials out as aligned
arrays, one row per plotted trial. Nothing is re-simulated.

A trial counts as fallen ("not stable", the paper's reward bit, eq. 4) when it fell or its
status is not ``ok``; its outcome (:data:`comanwalk.outcome.criteria.OUTCOMES`) is the store's
``outcome`` column. An ``infeasible`` trial is a plan the planner refused: never simulated, it
is fallen by the reward bit but never a physical fall (:attr:`RunData.physical_fall`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from comanwalk.errors import StoreError
from comanwalk.outcome.criteria import STABLE_OUTCOMES, outcome_counts, outcomes

__all__ = ["RunData", "load_run_data"]


@dataclass
class RunData:
    """A run as the figures need it (arrays aligned by row, one row per plotted trial).

    Attributes:
        run_dir: the run directory.
        trial: trial numbers; step, sway: θ [m]; reward: eq. (4) [points].
        fallen: fell, or status not ``ok`` (counted as fallen, docs/design.md "Run
            directory"): "not stable", the paper's bit, true for infeasible plans too (use
            :attr:`physical_fall` for falls).
        status: the ``status`` column.
        speed: achieved speed V [m/s].
        speed_mps: the desired speed V_d [m/s] (NaN if unknown).
        seed: the run seed (``None`` if unknown).
        c1: the "did not fall" reward [points].
        step_bounds, sway_bounds: the gait box [m].
        n_rows: rows in trials.parquet (rows with a non-finite parameter are not plotted).
        extra: searched extra gait parameters (``gait.extra_parameters``), name → values per
            plotted trial; the landscapes are then projections onto step × sway, and the
            clusters are found in all dimensions (as ``learn`` and ``report`` find them).
        extra_bounds: their search boxes, name → (low, high).
        outcome: the outcome of each trial (:data:`comanwalk.outcome.criteria.OUTCOMES`); when not
            given, read by the one outcome reader (:func:`comanwalk.outcome.criteria.outcomes`)
            from :attr:`status` and :attr:`fallen` alone, which is all it then has: the status
            when not ``ok``, else ``fall`` or ``stand``.
    """

    run_dir: Path
    trial: np.ndarray
    step: np.ndarray
    sway: np.ndarray
    reward: np.ndarray
    fallen: np.ndarray
    status: np.ndarray
    speed: np.ndarray
    speed_mps: float
    seed: int | None
    c1: float
    step_bounds: tuple[float, float]
    sway_bounds: tuple[float, float]
    n_rows: int
    extra: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    extra_bounds: dict[str, tuple[float, float]] = dataclasses.field(default_factory=dict)
    outcome: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.outcome is None:
            fell = np.asarray(self.fallen, dtype=bool)
            self.outcome = outcomes(pd.DataFrame({"status": np.asarray(self.status), "fell": fell}))
        self.outcome = np.asarray(self.outcome).astype(str)

    @property
    def physical_fall(self) -> np.ndarray:
        """Trials simulated that fell (outcome ``fall``; not infeasible plans, failures or
        time-outs)."""
        return self.outcome == "fall"

    @property
    def infeasible(self) -> np.ndarray:
        """Plans the planner refused (outcome ``infeasible``): never simulated."""
        return self.outcome == "infeasible"

    def outcome_counts(self) -> dict[str, int]:
        """Number of plotted trials per outcome, every outcome of :data:`OUTCOMES` in order."""
        return outcome_counts(self.outcome)

    @property
    def points(self) -> np.ndarray:
        """(n, d) searched parameters per trial: step size, sway, then the extras."""
        return np.column_stack([self.step, self.sway, *self.extra.values()])

    @property
    def bounds(self) -> tuple[tuple[float, float], ...]:
        """The search box of :attr:`points`."""
        return (self.step_bounds, self.sway_bounds, *self.extra_bounds.values())

    @property
    def n(self) -> int:
        """Number of plotted trials."""
        return int(self.trial.size)

    @property
    def stable(self) -> np.ndarray:
        """Trials of a stable outcome (:data:`~comanwalk.outcome.criteria.STABLE_OUTCOMES`):
        they did not fall and their status is ``ok``."""
        return np.isin(self.outcome, STABLE_OUTCOMES)

    def title_suffix(self) -> str:
        """``V_d = …, n trials, seed s`` (and the search's dimension) for figure titles."""
        speed = "V_d = ?" if not math.isfinite(self.speed_mps) else f"V_d = {self.speed_mps:g} m/s"
        seed = "?" if self.seed is None else str(self.seed)
        extra = f", {2 + len(self.extra)}-D search" if self.extra else ""
        return f"{speed}, {self.n_rows} trial{'s' if self.n_rows != 1 else ''}, seed {seed}{extra}"


def _seed(value) -> int | None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    return int(value)


def load_run_data(run_dir: str | Path) -> RunData:
    """Read a run directory for plotting (:func:`comanwalk.runs.store.load_run`).

    Raises:
        StoreError: a missing, empty or corrupt run directory, no trial yet, no trial with
            finite parameters.
    """
    from comanwalk.runs.store import is_empty_dir, load_run

    if is_empty_dir(run_dir):
        raise StoreError(f"run directory {run_dir} is empty")
    return run_data(load_run(run_dir, need_trials=True))


def as_run_data(run) -> RunData:
    """What a figure function was given, as :class:`RunData`: a RunData as it is, a
    :class:`comanwalk.runs.store.Run` (from :func:`comanwalk.load_run`) or a run directory."""
    if isinstance(run, RunData):
        return run
    if isinstance(run, str | Path):
        return load_run_data(run)
    return run_data(run)


def run_data(run) -> RunData:
    """A :class:`comanwalk.runs.store.Run` as the figures see it.

    Raises:
        StoreError: no trial yet, or no trial with finite parameters.
    """
    from comanwalk.gait import parameters as gait_parameters

    df, cfg = run.trials, run.config
    if len(df) == 0:
        raise StoreError(f"{run.directory} has no trials yet")

    def num(col: str) -> np.ndarray:
        return df[col].to_numpy(dtype=float, na_value=math.nan)

    reward, step, sway = num("reward"), num("step_size_m"), num("lateral_sway_m")
    status = df["status"].astype(str).to_numpy()
    fell = df["fell"].to_numpy(dtype=bool)
    fallen = fell | (status != "ok")
    outcome = outcomes(df)
    extra = {name: num(name) for name in cfg.gait.extra_parameters}
    extra_bounds = {
        name: tuple(float(v) for v in getattr(cfg.gait, gait_parameters.get(name).box))
        for name in cfg.gait.extra_parameters
    }
    keep = np.isfinite(reward) & np.isfinite(step) & np.isfinite(sway)
    for values in extra.values():
        keep &= np.isfinite(values)
    if not keep.any():
        raise StoreError(f"{run.directory}: no trial has a finite reward, step size and sway")
    return RunData(
        run_dir=run.directory,
        trial=df["trial"].to_numpy(dtype=int)[keep],
        step=step[keep],
        sway=sway[keep],
        reward=reward[keep],
        fallen=fallen[keep],
        status=status[keep],
        speed=num("speed_mps")[keep],
        speed_mps=float(cfg.run.speed_mps),
        seed=_seed(run.meta.get("seed", cfg.run.seed)),
        c1=float(cfg.reward.c1),
        step_bounds=tuple(float(v) for v in cfg.gait.step_size_bounds_m),
        sway_bounds=tuple(float(v) for v in cfg.gait.sway_bounds_m),
        n_rows=len(df),
        extra={k: v[keep] for k, v in extra.items()},
        extra_bounds=extra_bounds,
        outcome=outcome[keep].astype(str),
    )
