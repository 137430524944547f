"""The one summary of a table of trials: :func:`tally` returns a :class:`Tally`.

A run's numbers are read from its stored trials alone (docs/design.md "Run directory"):
each row's outcome by the one outcome reader (:func:`comanwalk.outcome.criteria.outcomes`),
the count of every outcome, the stable and the walking rows, the smallest and largest step
size and lateral sway of each [m], the row of the largest reward and the walking row closest
to V_d. The learn summary (``summary.json``, :func:`comanwalk.runs.learn.summary_record`),
the run listing (:mod:`comanwalk.runs.listing`), the report's headline numbers
(:func:`comanwalk.analysis.report.summarize_trials`), the gait map
(:mod:`comanwalk.runs.gait_map`) and the campaigns' summaries (``make reproduce``, ``make
servos``) take these numbers from here, so no two of them can count a run differently.

Light on purpose: numpy, and pandas tables as :mod:`.criteria` reads them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from comanwalk.outcome.criteria import (
    STABLE_OUTCOMES,
    closest_walking,
    outcome_counts,
    outcomes,
)

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Tally", "as_list", "tally", "value_range"]


def value_range(values: np.ndarray, mask: np.ndarray) -> tuple[float, float] | None:
    """(smallest, largest) of the finite ``values`` of the rows of ``mask``; ``None`` when
    there is none."""
    v = np.asarray(values, dtype=float)[np.asarray(mask, dtype=bool)]
    v = v[np.isfinite(v)]
    return (float(v.min()), float(v.max())) if v.size else None


def as_list(pair: tuple[float, float] | None) -> list[float] | None:
    """A range as JSON documents hold it: ``[low, high]``, or ``None``."""
    return None if pair is None else [pair[0], pair[1]]


@dataclass(frozen=True, eq=False)
class Tally:
    """What a trials table holds, counted (:func:`tally`). Rows are positions in the table.

    Attributes:
        n: rows.
        outcome: each row's outcome (:data:`comanwalk.outcome.criteria.OUTCOMES`).
        stable: rows of a stable outcome (:data:`~comanwalk.outcome.criteria.STABLE_OUTCOMES`);
            walking: rows of outcome ``walk``.
        stable_step_range_m, walking_step_range_m, stable_sway_range_m, walking_sway_range_m:
            (smallest, largest) step size L / lateral sway A of those rows [m], ``None``
            when there is none (:func:`value_range`).
        best: the row of the largest reward (ties: the smallest trial number; rows without a
            finite reward are skipped), ``None`` when there is none.
        closest_walking: the walking row whose speed is closest to V_d
            (:func:`comanwalk.outcome.criteria.closest_walking`), ``None`` when none walks or
            no V_d was given.
    """

    n: int
    outcome: np.ndarray
    stable: np.ndarray
    walking: np.ndarray
    stable_step_range_m: tuple[float, float] | None
    walking_step_range_m: tuple[float, float] | None
    stable_sway_range_m: tuple[float, float] | None
    walking_sway_range_m: tuple[float, float] | None
    best: int | None
    closest_walking: int | None

    @property
    def counts(self) -> dict[str, int]:
        """Rows per outcome, every outcome in order, zeros included."""
        return outcome_counts(self.outcome)

    def present(self) -> dict[str, int]:
        """:attr:`counts` without the outcomes no row has."""
        return {k: v for k, v in self.counts.items() if v}

    @property
    def n_stable(self) -> int:
        return int(self.stable.sum())

    @property
    def n_walking(self) -> int:
        return int(self.walking.sum())

    @property
    def n_fell(self) -> int:
        """Rows that were simulated and fell (outcome ``fall``)."""
        return int((self.outcome == "fall").sum())

    @property
    def n_infeasible(self) -> int:
        """Plans the planner refused (outcome ``infeasible``): never simulated."""
        return int((self.outcome == "infeasible").sum())

    @property
    def n_not_run(self) -> int:
        """Trials that failed or timed out."""
        return int(np.isin(self.outcome, ("failed", "timeout")).sum())


def tally(trials: pd.DataFrame, speed_mps: float | None = None) -> Tally:
    """The :class:`Tally` of a trials table (a store's, every row counted); ``speed_mps``:
    V_d [m/s], for :attr:`Tally.closest_walking`."""
    n = len(trials)
    if n == 0:
        empty = np.zeros(0, dtype=bool)
        return Tally(0, np.array([], dtype=str), empty, empty, None, None, None, None, None, None)
    kinds = outcomes(trials)
    stable = np.isin(kinds, STABLE_OUTCOMES)
    walking = kinds == "walk"

    def num(col: str) -> np.ndarray:
        return trials[col].to_numpy(dtype=float, na_value=math.nan)

    step, sway, reward = num("step_size_m"), num("lateral_sway_m"), num("reward")
    rows = np.flatnonzero(np.isfinite(reward))
    best = None
    if rows.size:
        trial = trials["trial"].to_numpy(dtype=int)[rows] if "trial" in trials else rows
        best = int(rows[np.lexsort((trial, -reward[rows]))[0]])
    return Tally(
        n=n,
        outcome=kinds,
        stable=stable,
        walking=walking,
        stable_step_range_m=value_range(step, stable),
        walking_step_range_m=value_range(step, walking),
        stable_sway_range_m=value_range(sway, stable),
        walking_sway_range_m=value_range(sway, walking),
        best=best,
        closest_walking=None if speed_mps is None else closest_walking(trials, speed_mps),
    )
