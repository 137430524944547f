"""Do the stable gaits of a run survive the model changes a researcher worries about? (issue 8)

``comanwalk robustness RUN_DIR`` re-simulates stable gaits of a run — trial N, or the top K
stable trials by reward with distinct clusters preferred (the best trial of each cluster of
stable gaits first, best cluster first, then the next best stable trials) — under each
*variant* of the run's stored configuration and prints a table gait × variant:

``walks``
    outcome ``walk`` of :mod:`comanwalk.outcome.criteria` (every step within max(1 cm, 20 % of
    its length) of the plan, planted feet not sliding, swing feet off the ground): the gaits
    ``report`` ranks by default;
``creeps``
    stable but not walking: the criteria's ``creep``, ``shuffle`` or ``stand`` (a step off
    its plan or a planted foot sliding, a swing foot that stays down, no step measured);
``falls``
    fell (``infeasible`` and ``failed`` are shown as such),

each with the achieved speed V. ``robustness.json`` holds every record; ``robustness.png``
is the table as a figure.

The variants are :data:`comanwalk.analysis.variants.VARIANTS` (declarative; that module says
how to add one). :func:`evaluate_robustness` computes and returns a :class:`RobustnessResult`
without writing anything: :meth:`RobustnessResult.write_json` writes ``robustness.json``,
:func:`comanwalk.figures.robustness.plot_robustness` draws ``robustness.png``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np
import pandas as pd

from comanwalk import config as cfgmod
from comanwalk.analysis.variants import (
    NOT_DONE,
    VARIANTS,
    ResolvedVariants,
    Variant,
    VariantTrial,
    resolve_all,
    variants_named,
)
from comanwalk.errors import UsageError
from comanwalk.gait import parameters as gait_parameters
from comanwalk.outcome import criteria
from comanwalk.outcome.criteria import read_outcome, stable_mask
from comanwalk.runs.store import json_safe, load_run
from comanwalk.search.clusters import cluster_rows

if TYPE_CHECKING:
    from comanwalk.runs.jobs import TrialFn

__all__ = [
    "FIGURE_FILE",
    "JSON_FILE",
    "OUTCOMES",
    "SURVIVES",
    "Gait",
    "RobustnessResult",
    "classify",
    "evaluate_robustness",
    "format_table",
    "select_gaits",
]

JSON_FILE = "robustness.json"
FIGURE_FILE = "robustness.png"

#: The table's coarser grouping of the outcomes of :data:`comanwalk.outcome.criteria.OUTCOMES`:
#: a stable trial that does not walk counts as a creep, a time-out as a failure.
_GROUP = {"shuffle": "creep", "stand": "creep", "timeout": "failed"}
#: The cell of each outcome: the verb of its group (:data:`comanwalk.outcome.criteria.WORDS`).
_CELL = {o: criteria.WORDS[_GROUP.get(o, o)].verb for o in criteria.OUTCOMES}
#: Cell values of the table, from best to worst.
OUTCOMES = tuple(dict.fromkeys(_CELL.values()))
#: Outcomes in which the gait survives the variant.
SURVIVES = (_CELL["walk"], _CELL["creep"])


# --------------------------------------------------------------------------------------------
# Gaits and outcomes
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Gait:
    """A stored gait to re-evaluate.

    Attributes:
        trial: its trial number; step_size_m, lateral_sway_m: θ [m].
        cluster: its cluster of stable gaits (−1: none, e.g. a chosen trial that fell).
        reward: its stored reward; stored_outcome: :func:`classify` of the stored row.
        extra: ``(name, value)`` of the run's searched extra gait parameters (none for the
            paper's 2-D search).
    """

    trial: int
    step_size_m: float
    lateral_sway_m: float
    cluster: int
    reward: float
    stored_outcome: str
    extra: tuple[tuple[str, float], ...] = ()

    @property
    def label(self) -> str:
        c = f"C{self.cluster}" if self.cluster >= 0 else "--"
        return (
            f"trial {self.trial} {c} {self.step_size_m * 100:.1f}/{self.lateral_sway_m * 100:.1f}"
        )


def classify(rec: Mapping) -> str:
    """The table cell of a record (:data:`OUTCOMES`): its outcome
    (:func:`comanwalk.outcome.criteria.read_outcome`) in the table's words — ``walks``,
    ``creeps`` (stable, not walking), ``falls``, ``infeasible``, ``failed`` (an exception or
    a time-out)."""
    return _CELL[read_outcome(rec)]


def select_gaits(
    df: pd.DataFrame,
    bounds,
    *,
    trial: int | None = None,
    top: int = 5,
    eps: float = 0.08,
    min_samples: int = 1,
    names: Sequence[str] = gait_parameters.names(gait_parameters.BASE),
) -> list[Gait]:
    """Trial ``trial``, or the top ``top`` stable trials by reward, distinct clusters first.

    The best trial of each cluster of stable gaits comes first (best cluster first), then the
    remaining stable trials by reward (ties: smaller trial number); a θ already chosen is not
    chosen twice.

    Raises:
        UsageError: no such trial, or no stable trial.
    """
    stable = stable_mask(df)
    trials = df["trial"].to_numpy(dtype=int)
    points = df[list(names)].to_numpy(dtype=float)  # step size, sway, then the extras
    reward = df["reward"].to_numpy(dtype=float)
    clusters, label = cluster_rows(df, names, bounds, stable, eps=eps, min_samples=min_samples)

    def gait(i: int) -> Gait:
        return Gait(
            int(trials[i]),
            float(points[i, 0]),
            float(points[i, 1]),
            int(label[i]),
            float(reward[i]),
            classify(df.iloc[i].to_dict()),
            tuple((n, float(v)) for n, v in zip(names[2:], points[i, 2:], strict=True)),
        )

    if trial is not None:
        hits = np.flatnonzero(trials == int(trial))
        if hits.size == 0:
            raise UsageError(f"trial = {trial}: no such trial ({len(df)} trials stored)")
        return [gait(int(hits[0]))]
    if not stable.any():
        raise UsageError("the run has no stable trial: nothing to re-evaluate")
    row = {t: i for i, t in enumerate(trials)}
    order = [row[c.best_trial] for c in clusters]
    rest = np.flatnonzero(stable)
    order += [int(i) for i in rest[np.lexsort((trials[rest], -reward[rest]))]]
    chosen, seen = [], set()
    for i in order:
        key = tuple(round(float(v), 12) for v in points[i])
        if key in seen:
            continue
        seen.add(key)
        chosen.append(gait(i))
        if len(chosen) == top:
            break
    return chosen


# --------------------------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------------------------

_RECORD_KEYS = (
    "status",
    "fell",
    "fall_reason",
    "error",
    "speed_mps",
    "distance_m",
    "foothold_error_m",
    "max_swing_load_n",
    "reward",
    "energy_j",
    "cost_of_transport",
    "min_cop_margin_m",
    "max_foot_slip_m",
    "sim_time_s",
    "sim_steps",
)


@dataclass
class RobustnessResult:
    """The table and everything behind it.

    Attributes:
        outcomes: DataFrame, one row per gait (index: trial number), one column per variant
            (in the given order): :data:`OUTCOMES` values, or ``"n/a"`` for a variant that is
            not available.
        speeds: the same shape: achieved speed V [m/s] (NaN where not simulated).
        records: ``{(trial, variant name): record}``.
        gaits, variants: what was evaluated.
        available: per variant name, ``""`` or why it is not available.
        same_as: per variant name, the variant whose results it shows (its configuration is
            identical), or ``""``.
        variant_notes: per variant name, notes on its resolution (e.g. the timestep change).
        changed: per variant name, the dotted config keys it changes ``{key: (run, variant)}``.
    """

    run_dir: Path
    speed_mps: float
    gaits: list[Gait]
    variants: list[Variant]
    outcomes: pd.DataFrame
    speeds: pd.DataFrame
    records: dict[tuple[int, str], dict]
    available: dict[str, str]
    same_as: dict[str, str]
    variant_notes: dict[str, list[str]]
    changed: dict[str, dict[str, tuple[Any, Any]]]
    n_simulated: int
    wall_time_s: float
    notes: list[str] = field(default_factory=list)

    def survivors(self) -> pd.Series:
        """Per gait, the number of available variants it survives (walks or creeps)."""
        avail = [v.name for v in self.variants if not self.available[v.name]]
        return self.outcomes[avail].isin(SURVIVES).sum(axis=1)

    def _variant_doc(self, v: Variant) -> dict:
        return {
            "name": v.name,
            "description": v.description,
            "overrides": dict(v.overrides),
            "push": None if v.push is None else list(v.push),
            "push_at_swing": v.push_at_swing,
            "max_timestep_s": v.max_timestep_s,
            "available": not self.available[v.name],
            "not_available_because": self.available[v.name],
            "same_as": self.same_as.get(v.name, ""),
            "notes": self.variant_notes.get(v.name, []),
            "changes": {
                k: {"run": a, "variant": b} for k, (a, b) in self.changed.get(v.name, {}).items()
            },
        }

    def to_json(self) -> dict:
        """The JSON document of ``robustness.json`` (non-finite numbers as null)."""
        rows = [
            {
                "trial": g.trial,
                "variant": v.name,
                "outcome": classify(rec),
                **{k: rec.get(k) for k in _RECORD_KEYS},
            }
            for g in self.gaits
            for v in self.variants
            if (rec := self.records.get((g.trial, v.name))) is not None
        ]
        doc = {
            "run_dir": str(self.run_dir),
            "desired_speed_mps": self.speed_mps,
            "outcomes": list(OUTCOMES),
            "gaits": [dataclasses.asdict(g) | {"label": g.label} for g in self.gaits],
            "variants": [self._variant_doc(v) for v in self.variants],
            "not_done": [{"name": k, "reason": r} for k, r in NOT_DONE.items()],
            "table": {
                str(t): {v: self.outcomes.loc[t, v] for v in self.outcomes.columns}
                for t in self.outcomes.index
            },
            "survived": {str(t): int(n) for t, n in self.survivors().items()},
            "results": rows,
            "n_simulated": self.n_simulated,
            "wall_time_s": self.wall_time_s,
            "notes": list(self.notes),
        }
        return json_safe(doc)

    def write_json(self, out_dir: str | Path) -> Path:
        """Write :meth:`to_json` to ``out_dir``/``robustness.json`` (atomically; the directory
        is created) and return the path."""
        from comanwalk.runs.store import write_json_into

        return write_json_into(out_dir, JSON_FILE, self.to_json())


def _simulate(base, gaits, resolved: ResolvedVariants, *, trial_fn, workers, progress):
    """Every (gait, distinct configuration) trial as one batch on one loky farm; returns the
    records and the job index of each (trial, configuration key)."""
    from comanwalk.runs.farm import Farm
    from comanwalk.runs.jobs import TrialJob

    jobs = []
    job_of: dict[tuple[int, int], int] = {}
    speed = float(base.run.speed_mps)
    for g in gaits:
        for k in range(len(resolved.configs)):
            job_of[(g.trial, k)] = len(jobs)
            jobs.append(TrialJob(len(jobs) + 1, g.step_size_m, g.lateral_sway_m, speed, k, g.extra))
    if not jobs:
        return [], job_of
    if progress is not None:
        progress.write(
            f"comanwalk robustness: {len(gaits)} gait(s) × {len(resolved.configs)} distinct "
            f"configuration(s) = {len(jobs)} trials\n"
        )
        progress.flush()
    fn = VariantTrial(tuple(resolved.configs), tuple(resolved.pushes), trial_fn)
    with Farm(base, workers=workers, backend="loky", trial_fn=fn) as farm:
        return farm.run(jobs), job_of


def _check_variants(variants: Sequence[Variant] | Sequence[str] | str) -> list[Variant]:
    """The variants to evaluate: ``variants`` itself, or the :data:`VARIANTS` of the names it
    gives (:func:`~comanwalk.analysis.variants.variants_named`)."""
    if isinstance(variants, str) or any(isinstance(v, str) for v in variants):
        return variants_named(variants)
    variants = list(variants)
    if not variants:
        raise UsageError("variants is empty")
    names = [v.name for v in variants]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UsageError(f"variant names must be unique: {dup[0]!r} appears twice")
    return variants


def evaluate_robustness(
    run_dir: str | Path,
    *,
    trial: int | None = None,
    top: int = 5,
    variants: Sequence[Variant] | Sequence[str] | str = VARIANTS,
    trial_fn: TrialFn | None = None,
    workers: int | None = None,
    eps: float = 0.08,
    min_samples: int = 1,
    progress: TextIO | None = None,
    servo: str | None = None,
) -> RobustnessResult:
    """Re-simulate the chosen gaits under every variant (nothing is written: see
    :meth:`RobustnessResult.write_json` and :func:`comanwalk.figures.robustness.plot_robustness`).

    All (gait, variant) trials run as one batch on one farm (loky, ``workers`` processes,
    default the run's), each with its variant's configuration (:class:`VariantTrial`).

    Args:
        run_dir: the run directory.
        trial: re-evaluate only this trial (default: the top ``top`` stable gaits).
        top: gaits to re-evaluate (≥ 1).
        variants: the variants (names unique), or names of :data:`VARIANTS` (a list or one
            comma-separated string; each evaluated once); default :data:`VARIANTS`.
        trial_fn: the underlying trial function (default :func:`comanwalk.runs.trial.run_trial`).
        workers: loky worker processes.
        eps, min_samples: the clustering of the stable trials (as ``comanwalk plot``).
        progress: a stream for progress lines.
        servo: re-simulate with this servo instead of the run's (``sim.actuators.servo``).

    Raises:
        UsageError: no such trial, no stable trial, no variant or duplicate variant names, a
            bad ``top`` (the message names the parameter).
        StoreError: no such run, a corrupt store, no trial yet.
        ConfigError: an unknown servo.
    """
    t_start = time.perf_counter()
    run_dir = Path(run_dir)
    if isinstance(top, bool) or not isinstance(top, int) or top < 1:
        raise UsageError(f"top must be at least 1, got {top!r}")
    variants = _check_variants(variants)
    run = load_run(run_dir, need_trials=True)
    base, df = cfgmod.with_servo(run.config, servo), run.trials
    gaits = select_gaits(
        df,
        base.gait.bounds,
        trial=trial,
        top=top,
        eps=eps,
        min_samples=min_samples,
        names=base.gait.parameter_names,
    )
    notes = []
    if trial is not None and gaits[0].stored_outcome not in SURVIVES:
        notes.append(f"trial {trial} was not stable in the run ({gaits[0].stored_outcome})")
    if trial is None and len(gaits) < top:
        notes.append(f"only {len(gaits)} distinct stable gait(s) in the run")
    resolved = resolve_all(base, variants)
    recs, job_of = _simulate(
        base, gaits, resolved, trial_fn=trial_fn, workers=workers, progress=progress
    )
    names = [v.name for v in variants]
    index = pd.Index([g.trial for g in gaits], name="trial")
    outcomes = pd.DataFrame(index=index, columns=names)
    speeds = pd.DataFrame(np.nan, index=index.copy(), columns=names)
    records: dict[tuple[int, str], dict] = {}
    for g in gaits:
        for v in variants:
            if resolved.available[v.name]:
                outcomes.loc[g.trial, v.name] = "n/a"
                continue
            rec = recs[job_of[(g.trial, resolved.key_of[v.name])]]
            records[(g.trial, v.name)] = rec
            outcomes.loc[g.trial, v.name] = classify(rec)
            speeds.loc[g.trial, v.name] = float(rec.get("speed_mps") or 0.0)
    return RobustnessResult(
        run_dir=run_dir,
        speed_mps=float(base.run.speed_mps),
        gaits=gaits,
        variants=variants,
        outcomes=outcomes.astype(object),
        speeds=speeds.astype(float),
        records=records,
        available=resolved.available,
        same_as=resolved.same_as,
        variant_notes=resolved.notes,
        changed=resolved.changed,
        n_simulated=len(recs),
        wall_time_s=time.perf_counter() - t_start,
        notes=notes,
    )


# --------------------------------------------------------------------------------------------
# Table
# --------------------------------------------------------------------------------------------


def _cell(outcome: str, v: float) -> str:
    if outcome in ("walks", "creeps"):
        return f"{outcome} {v:.4f}"
    if outcome == "falls":
        return f"falls {v:.3f}" if math.isfinite(v) else "falls"
    return outcome


def format_table(result: RobustnessResult) -> str:
    """The gait × variant table (cells: outcome and V [m/s]), a survivor count, the legend."""
    names = [v.name for v in result.variants]
    head = ["gait (trial cluster step/sway cm)"] + names + ["survives"]
    surv = result.survivors()
    n_avail = sum(1 for n in names if not result.available[n])
    rows = []
    for g in result.gaits:
        cells = [g.label]
        for n in names:
            cells.append(_cell(result.outcomes.loc[g.trial, n], result.speeds.loc[g.trial, n]))
        cells.append(f"{int(surv[g.trial])}/{n_avail}")
        rows.append(cells)
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(head, widths, strict=True)).rstrip()]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    lines.append("")
    lines.append(
        "walks: outcome walk (each step within max(1 cm, 20 % of L), swing feet off the "
        "ground); creeps: stable but a creep or a shuffle; falls: fell (V up to the fall); V in m/s"
    )
    for v in result.variants:
        extra = ""
        if result.available[v.name]:
            extra = f"  [not available: {result.available[v.name]}]"
        elif result.same_as.get(v.name):
            extra = f"  [same configuration as {result.same_as[v.name]}: not re-simulated]"
        for note in result.variant_notes.get(v.name, []):
            extra += f"  [{note}]"
        lines.append(f"  {v.name}: {v.description}{extra}")
    for name, why in NOT_DONE.items():
        lines.append(f"  {name}: not done — {why}")
    return "\n".join(lines)
