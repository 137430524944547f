"""The gaits of a run ranked by energy: a table, a Pareto front, a per-cluster summary, and
the run's headline numbers.

``comanwalk report RUN_DIR`` reads the run store alone (no re-simulation) and narrows its
trials in three steps:

1. **stable**: did not fall and status ``ok`` (the definition of every other command);
2. **walking**, by default (``criterion="walking"``): outcome ``walk`` of
   :mod:`comanwalk.outcome.criteria` — every step within max(1 cm, 20 % of its length) of
   the plan, no planted foot sliding, and no swing foot on the ground for more than a
   quarter of mid-swing, what tells a walk from a creep or a shuffle (README, "What
   walks"). ``criterion="stable"`` (``--all-stable``) ranks every stable gait instead:
   creeping gaits then come out cheapest, because a creep covers 2–3 times the planned
   distance for about the same work, which is why walking is the default;
3. optionally **on speed** (``--max-speed-error F``): ``|V − V_d| ≤ F`` [m/s].

The remaining gaits with a cost of transport (it is NaN when the CoM advanced less than
1 mm) are the *candidates*. They are ranked by cost of transport CoT = E / (m g d)
(:mod:`comanwalk.sim.world`), and their Pareto front of speed error |V − V_d| against CoT
(both minimized, :func:`pareto_front`) is found. :func:`build_report` computes only; the
command draws the front to ``pareto.png`` (:func:`comanwalk.figures.report.plot_pareto`) and,
with ``--html``, writes the whole report as one page
(:func:`comanwalk.figures.html_report.write_html_report`).

:func:`summarize_trials` (:attr:`Report.summary`) gives the numbers the paper's claims are
checked against, for the whole run whatever the filters: the trials of each outcome, the
best gait (largest reward), the fastest walking and stable gaits, the walking gait nearest
the desired speed, the step-size and sway ranges of the stable and the walking gaits, the
best gait of each stable outcome.

Cluster labels are those of the reward landscape (``comanwalk plot``): the clusters of *all*
the stable trials of the run (:func:`comanwalk.search.clusters.find_clusters` with the same
``eps``, ``min_samples``, rewards and gait box), so ``C0`` here is the hull labelled ``C0``
in that figure whatever filter is applied (the figure labels clusters of 3 or more trials
only; smaller ones are ringed there as isolated gaits).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from comanwalk.errors import UsageError
from comanwalk.gait import parameters as gait_parameters
from comanwalk.outcome.criteria import (
    STABLE_OUTCOMES,
    WALKING_RULE,
    check_criterion,
    outcome_counts,
    outcomes,
    stable_mask,
    walking_mask,
)
from comanwalk.outcome.tally import tally
from comanwalk.runs.store import load_run
from comanwalk.search.clusters import cluster_rows

__all__ = [
    "CANDIDATE_COLUMNS",
    "DEFAULT_CRITERION",
    "FIGURE_FILE",
    "ClusterSummary",
    "GaitSummary",
    "Report",
    "RunSummary",
    "build_report",
    "format_clusters",
    "format_table",
    "pareto_front",
    "summarize_trials",
]

#: The file the command draws the Pareto front to.
FIGURE_FILE = "pareto.png"
#: The gaits ranked unless asked otherwise: those that walk (outcome ``walk``).
DEFAULT_CRITERION = "walking"


# --------------------------------------------------------------------------------------------
# Pareto front
# --------------------------------------------------------------------------------------------


def pareto_front(speed_error, cot) -> np.ndarray:
    """Indices of the non-dominated points, minimizing both objectives.

    Point *j* dominates point *i* when ``speed_error[j] ≤ speed_error[i]`` and
    ``cot[j] ≤ cot[i]`` with at least one strict inequality. Identical points do not dominate
    each other: all copies of a front point are on the front.

    Args:
        speed_error: (n,) |V − V_d| [m/s], finite.
        cot: (n,) cost of transport [–], finite.

    Returns:
        The indices (into the inputs) of the front, ordered by increasing speed error (then
        decreasing cost of transport, then index): the order in which the front is drawn.

    Raises:
        ValueError: on different lengths or non-finite values (the message names the input).
    """
    e = np.asarray(speed_error, dtype=float).reshape(-1)
    c = np.asarray(cot, dtype=float).reshape(-1)
    if e.shape != c.shape:
        raise ValueError(f"speed_error and cot differ in length ({e.size} vs {c.size})")
    for name, v in (("speed_error", e), ("cot", c)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite (drop the NaN rows first)")
    order = np.lexsort((np.arange(e.size), c, e))  # by e, then c, then index
    front = []
    best_c, best_e = math.inf, math.nan
    for i in order:
        if c[i] < best_c:
            front.append(i)
            best_c, best_e = c[i], e[i]
        elif c[i] == best_c and e[i] == best_e:  # a copy of the last front point
            front.append(i)
    return np.asarray(front, dtype=int)


# --------------------------------------------------------------------------------------------
# The run's headline numbers
# --------------------------------------------------------------------------------------------


@dataclass
class GaitSummary:
    """One stored trial, in the figures a reader of the report looks for.

    Attributes:
        trial: its number; outcome: :data:`comanwalk.outcome.criteria.OUTCOMES`.
        step_size_m, lateral_sway_m: θ [m]; extra: the searched extra gait parameters.
        speed_mps: achieved speed V [m/s]; speed_error_mps: |V − V_d| [m/s].
        reward: eq. (4) [points]; cost_of_transport: E/(m g d) [–] (NaN without one);
        energy_j: motor energy [J]; foothold_error_m: largest landed-foot error [m].
    """

    trial: int
    outcome: str
    step_size_m: float
    lateral_sway_m: float
    speed_mps: float
    speed_error_mps: float
    reward: float
    cost_of_transport: float
    energy_j: float
    foothold_error_m: float
    extra: dict[str, float] = field(default_factory=dict)


@dataclass
class RunSummary:
    """The numbers of a whole run that the paper's claims are read against (no filter).

    Attributes:
        n_trials: rows in the store; outcome_counts: trials per outcome, every outcome of
            :data:`~comanwalk.outcome.criteria.OUTCOMES` in order (zeros included).
        n_stable: did not fall, status ``ok``; n_walking: outcome ``walk``;
        n_fell: simulated and fell (outcome ``fall``: physical falls only);
        n_infeasible: plans the planner refused (never simulated);
        n_not_run: trials that failed or timed out.
        last_fall_trial: the last trial that physically fell (``None``: none fell).
        best: the largest reward (ties: the smallest trial); fastest_walking,
            fastest_stable: the largest achieved speed among the walking / stable gaits;
            nearest_walking: the walking gait with the smallest |V − V_d| (``None`` when
            there is no such gait).
        best_by_outcome: the largest reward of each stable outcome present (walk, creep,
            shuffle, stand, in that order).
        stable_step_range_m, walking_step_range_m, stable_sway_range_m,
            walking_sway_range_m: smallest / largest θ of those gaits [m] (``None``: none).
    """

    n_trials: int
    outcome_counts: dict[str, int]
    n_stable: int
    n_walking: int
    n_fell: int
    n_infeasible: int
    n_not_run: int
    last_fall_trial: int | None
    best: GaitSummary | None
    fastest_walking: GaitSummary | None
    fastest_stable: GaitSummary | None
    nearest_walking: GaitSummary | None
    best_by_outcome: dict[str, GaitSummary]
    stable_step_range_m: tuple[float, float] | None
    walking_step_range_m: tuple[float, float] | None
    stable_sway_range_m: tuple[float, float] | None
    walking_sway_range_m: tuple[float, float] | None


def _gait(df: pd.DataFrame, i: int, outcome: str, extra_names) -> GaitSummary:
    r = df.iloc[i]

    def f(col: str) -> float:
        v = r[col] if col in df.columns else math.nan
        try:
            return float(v)
        except (TypeError, ValueError):
            return math.nan

    return GaitSummary(
        trial=int(r["trial"]),
        outcome=str(outcome),
        step_size_m=f("step_size_m"),
        lateral_sway_m=f("lateral_sway_m"),
        speed_mps=f("speed_mps"),
        speed_error_mps=abs(f("speed_mps") - f("desired_speed_mps")),
        reward=f("reward"),
        cost_of_transport=f("cost_of_transport"),
        energy_j=f("energy_j"),
        foothold_error_m=f("foothold_error_m"),
        extra={n: f(n) for n in extra_names},
    )


def _pick(df, mask, key, outcome, extra_names, *, largest=True) -> GaitSummary | None:
    """The row of ``mask`` with the largest (or smallest) ``key``, ties to the smaller trial;
    rows whose key is not finite are skipped."""
    key = np.asarray(key, dtype=float)
    rows = np.flatnonzero(np.asarray(mask, dtype=bool) & np.isfinite(key))
    if rows.size == 0:
        return None
    trial = df["trial"].to_numpy(dtype=int)[rows]
    order = np.lexsort((trial, -key[rows] if largest else key[rows]))
    i = int(rows[order[0]])
    return _gait(df, i, outcome[i], extra_names)


def summarize_trials(trials: pd.DataFrame, extra_parameters=()) -> RunSummary:
    """The headline numbers of a trials table (:class:`RunSummary`), every row counted: the
    counts, the masks and the ranges are the one run summary's
    (:func:`comanwalk.outcome.tally.tally`).

    Args:
        trials: the run's trials (:func:`comanwalk.runs.store.load_run`).
        extra_parameters: the searched extra gait parameters, copied into each
            :class:`GaitSummary`.
    """
    df = trials.reset_index(drop=True)
    t = tally(df)
    oc, stable, walking = t.outcome, t.stable, t.walking
    trial = df["trial"].to_numpy(dtype=int)
    speed = df["speed_mps"].to_numpy(dtype=float, na_value=math.nan)
    err = np.abs(speed - df["desired_speed_mps"].to_numpy(dtype=float, na_value=math.nan))
    reward = df["reward"].to_numpy(dtype=float, na_value=math.nan)
    fell = oc == "fall"
    extra = tuple(extra_parameters)
    by_outcome = {}
    for name in STABLE_OUTCOMES:
        g = _pick(df, oc == name, reward, oc, extra)
        if g is not None:
            by_outcome[name] = g
    return RunSummary(
        n_trials=t.n,
        outcome_counts=t.counts,
        n_stable=t.n_stable,
        n_walking=t.n_walking,
        n_fell=t.n_fell,
        n_infeasible=t.n_infeasible,
        n_not_run=t.n_not_run,
        last_fall_trial=int(trial[fell].max()) if fell.any() else None,
        best=None if t.best is None else _gait(df, t.best, oc[t.best], extra),
        fastest_walking=_pick(df, walking, speed, oc, extra),
        fastest_stable=_pick(df, stable, speed, oc, extra),
        nearest_walking=_pick(df, walking, err, oc, extra, largest=False),
        best_by_outcome=by_outcome,
        stable_step_range_m=t.stable_step_range_m,
        walking_step_range_m=t.walking_step_range_m,
        stable_sway_range_m=t.stable_sway_range_m,
        walking_sway_range_m=t.walking_sway_range_m,
    )


# --------------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------------


@dataclass
class ClusterSummary:
    """One cluster of stable gaits and its cheapest candidate.

    Attributes:
        label: the cluster's label (as in the reward landscape).
        size: stable trials in the cluster; candidates: of them, those that passed the filters
            and have a cost of transport.
        step_range_m, sway_range_m: smallest / largest member θ [m].
        best_trial: the candidate with the lowest CoT (``None`` if no candidate).
        best_cot, best_speed_error_mps, best_energy_j: its figures (NaN if no candidate).
        outcome_counts: members per stable outcome (walk, creep, shuffle, stand; zeros left
            out).
        best_reward_trial, best_reward: the member with the largest reward [points] (the one
            the landscape marks).
    """

    label: int
    size: int
    candidates: int
    step_range_m: tuple[float, float]
    sway_range_m: tuple[float, float]
    best_trial: int | None
    best_cot: float
    best_speed_error_mps: float
    best_energy_j: float
    outcome_counts: dict[str, int] = field(default_factory=dict)
    best_reward_trial: int | None = None
    best_reward: float = math.nan

    @property
    def n_walking(self) -> int:
        """Members that walk."""
        return int(self.outcome_counts.get("walk", 0))


@dataclass
class Report:
    """What :func:`build_report` found.

    Attributes:
        run_dir: the run; speed_mps: its desired speed V_d [m/s]; seed: its seed.
        n_trials: rows in the store; n_stable: stable trials; n_walking: stable trials that
            walk (NaN-free foothold error and swing load within the thresholds).
        criterion: the gaits ranked: ``"walking"`` (outcome walk, the default) or
            ``"stable"`` (every stable outcome).
        candidates: the ranked candidates (ascending CoT, ties by trial), columns ``trial``,
            ``step_size_m``, ``lateral_sway_m``, ``speed_mps``, ``speed_error_mps``,
            ``energy_j``, ``cost_of_transport``, ``foothold_error_m``, ``min_cop_margin_m``,
            ``max_swing_load_n``, ``outcome`` (walk, creep, shuffle or stand), ``cluster`` (−1:
            none), ``pareto`` (bool), then the searched extra gait parameters.
        front_trials: trial numbers of the Pareto front, in drawing order (increasing speed
            error).
        clusters: one :class:`ClusterSummary` per cluster of stable trials.
        message: a plain sentence when there is nothing to rank (else "").
        notes: what the filters removed; filters: the notes on the filters alone (the figure
            shows them).
        summary: the run's headline numbers (:func:`summarize_trials`), every trial counted.
    """

    run_dir: Path
    speed_mps: float
    n_trials: int
    n_stable: int
    n_walking: int
    candidates: pd.DataFrame
    front_trials: np.ndarray
    clusters: list[ClusterSummary]
    message: str = ""
    notes: list[str] = field(default_factory=list)
    filters: list[str] = field(default_factory=list)
    seed: int | None = None
    criterion: str = DEFAULT_CRITERION
    summary: RunSummary | None = None

    @property
    def front(self) -> np.ndarray:
        """Row positions in :attr:`candidates` of the Pareto front, in drawing order."""
        row = {int(t): i for i, t in enumerate(self.candidates["trial"])}
        return np.asarray([row[int(t)] for t in self.front_trials], dtype=int)

    @property
    def title_suffix(self) -> str:
        """``V_d = 0.05 m/s, 120 trials, seed 1``: the run, for figure titles."""
        speed = "V_d = ?" if not math.isfinite(self.speed_mps) else f"V_d = {self.speed_mps:g} m/s"
        n = self.n_trials
        return f"{speed}, {n} trial{'s' if n != 1 else ''}, seed {self.seed}"


#: The columns of a ranked gait, before the searched extra parameters.
CANDIDATE_COLUMNS = (
    "trial",
    *gait_parameters.names(gait_parameters.BASE),
    "speed_mps",
    "speed_error_mps",
    "energy_j",
    "cost_of_transport",
    "foothold_error_m",
    "min_cop_margin_m",
    "max_swing_load_n",
    "outcome",
    "cluster",
    "pareto",
)


def _mix(oc: np.ndarray, mask: np.ndarray) -> str:
    """``45 walk, 3 creep``: the stable outcomes of the rows of ``mask`` (zeros left out)."""
    counts = outcome_counts(oc[mask])
    return ", ".join(f"{counts[k]} {k}" for k in STABLE_OUTCOMES if counts[k])


def _filter(stable, walking, oc, err, cot, criterion, max_speed_error_mps):
    """The rows kept for ranking, the notes on what was removed, and the filter notes alone."""
    walking_only = criterion == "walking"
    keep = walking.copy() if walking_only else stable.copy()
    notes = []
    n_st, n_wk = int(stable.sum()), int(walking.sum())
    if walking_only:
        notes.append(
            f"walking gaits only: {n_wk} of {n_st} stable gaits walk ({WALKING_RULE}); "
            "criterion='stable' ranks them all"
        )
    elif n_st:
        notes.append(f"all stable gaits: {n_st} ({_mix(oc, stable)})")
    if max_speed_error_mps is not None:
        before = int(keep.sum())
        keep &= err <= max_speed_error_mps
        notes.append(
            f"max_speed_error_mps {max_speed_error_mps:g}: {int(keep.sum())} of {before} "
            f"within |V - V_d| ≤ {max_speed_error_mps:g} m/s"
        )
    filters = list(notes)
    no_cot = keep & ~np.isfinite(cot)
    if no_cot.any():
        notes.append(
            f"{int(no_cot.sum())} gait(s) without a cost of transport (CoM advance < 1 mm) "
            "left out of the ranking"
        )
    return keep & np.isfinite(cot) & np.isfinite(err), notes, filters


def _candidates(df, cfg, keep, err, label) -> tuple[pd.DataFrame, np.ndarray]:
    """The kept rows ranked by ascending CoT (ties by trial), the front marked."""

    def num(col: str) -> np.ndarray:
        return df[col].to_numpy(dtype=float)

    trial, cot = df["trial"].to_numpy(dtype=int), num("cost_of_transport")
    rows = np.flatnonzero(keep)
    rows = rows[np.lexsort((trial[rows], cot[rows]))]
    cand = pd.DataFrame(
        {
            "trial": trial[rows],
            "step_size_m": num("step_size_m")[rows],
            "lateral_sway_m": num("lateral_sway_m")[rows],
            "speed_mps": num("speed_mps")[rows],
            "speed_error_mps": err[rows],
            "energy_j": num("energy_j")[rows],
            "cost_of_transport": cot[rows],
            "foothold_error_m": num("foothold_error_m")[rows],
            "min_cop_margin_m": num("min_cop_margin_m")[rows],
            "max_swing_load_n": num("max_swing_load_n")[rows],
            "outcome": outcomes(df)[rows],
            "cluster": label[rows],
            "pareto": np.zeros(rows.size, dtype=bool),
            # searched extra gait parameters (none for the paper's 2-D search)
            **{n: num(n)[rows] for n in cfg.gait.extra_parameters},
        },
        columns=[*CANDIDATE_COLUMNS, *cfg.gait.extra_parameters],
    )
    front = pareto_front(cand["speed_error_mps"], cand["cost_of_transport"])
    cand.loc[front, "pareto"] = True
    return cand, cand["trial"].to_numpy()[front]


def _summaries(clusters, cand: pd.DataFrame, oc: np.ndarray, label: np.ndarray):
    out = []
    for c in clusters:
        mine = cand[cand["cluster"] == c.label]
        members = oc[label == c.label]
        counts = outcome_counts(members)
        best = mine.iloc[0] if len(mine) else None  # cand is sorted by CoT
        out.append(
            ClusterSummary(
                label=c.label,
                size=c.size,
                candidates=len(mine),
                step_range_m=(c.lows[0], c.highs[0]),
                sway_range_m=(c.lows[1], c.highs[1]),
                best_trial=None if best is None else int(best["trial"]),
                best_cot=math.nan if best is None else float(best["cost_of_transport"]),
                best_speed_error_mps=math.nan if best is None else float(best["speed_error_mps"]),
                best_energy_j=math.nan if best is None else float(best["energy_j"]),
                outcome_counts={k: counts[k] for k in STABLE_OUTCOMES if counts[k]},
                best_reward_trial=None if c.best_trial is None else int(c.best_trial),
                best_reward=math.nan if c.best_reward is None else float(c.best_reward),
            )
        )
    return out


def _message(run_dir, df, stable, walking, cand, criterion, speed_filtered) -> str:
    """Why there is nothing to rank ("" when there is)."""
    n = len(df)
    if n == 0:
        return f"{run_dir} has no trial yet: nothing to report"
    if not stable.any():
        status = df["status"].to_numpy(dtype=object)
        parts = [f"{int((status == 'ok').sum())} fell"]
        parts += [f"{int((status == s).sum())} {s}" for s in sorted(set(status) - {"ok"})]
        return (
            f"no stable gait in {run_dir}: every one of its {n} trial{'s' if n != 1 else ''} "
            f"fell or did not run ({', '.join(parts)})"
        )
    n_st = int(stable.sum())
    if cand.empty and criterion == "walking" and not walking.any():
        return (
            f"none of the {n_st} stable gait{'s' if n_st != 1 else ''} walks ({WALKING_RULE}): "
            "nothing to rank; criterion='stable' ranks every stable gait"
        )
    if cand.empty and not speed_filtered:
        what = "walking" if criterion == "walking" else "stable"
        n = int(walking.sum()) if criterion == "walking" else n_st
        return (
            f"none of the {n} {what} gaits has a cost of transport "
            "(their CoM advanced less than 1 mm): nothing to rank"
        )
    if cand.empty:
        return f"none of the {n_st} stable gaits passes the filters"
    return ""


def _resolve_criterion(criterion: str | None, walking_only: bool | None) -> str:
    """The criterion asked for, from ``criterion`` or the deprecated ``walking_only``."""
    if walking_only is not None:
        warnings.warn(
            "build_report(walking_only=...) is deprecated: use criterion='walking' (the "
            "default) or criterion='stable'",
            DeprecationWarning,
            stacklevel=3,
        )
        old = "walking" if walking_only else "stable"
        if criterion is not None and criterion != old:
            raise UsageError(
                f"criterion={criterion!r} contradicts walking_only={walking_only}: give one"
            )
        return old
    return DEFAULT_CRITERION if criterion is None else check_criterion(criterion)


def build_report(
    run_dir: str | Path,
    *,
    criterion: str | None = None,
    max_speed_error_mps: float | None = None,
    walking_only: bool | None = None,
    eps: float = 0.08,
    min_samples: int = 1,
) -> Report:
    """Rank a run's walking (or stable) gaits by cost of transport and find their Pareto front.

    Computes only (nothing is written); :func:`comanwalk.figures.report.plot_pareto` draws
    the front, :func:`comanwalk.figures.html_report.write_html_report` the whole report.

    Args:
        run_dir: the run directory (``run.json``, ``trials.parquet``).
        criterion: the gaits ranked: ``"walking"`` (outcome walk; the default) or
            ``"stable"`` (every gait that did not fall: walk, creep, shuffle, stand).
        max_speed_error_mps: keep only gaits with ``|V − V_d|`` at most this [m/s].
        walking_only: deprecated (``True`` is ``criterion="walking"``, ``False`` is
            ``criterion="stable"``); warns with a :class:`DeprecationWarning`.
        eps, min_samples: the clustering of the stable trials (as ``comanwalk plot``).

    Returns:
        The :class:`Report`. With no candidate its ``message`` says why.

    Raises:
        UsageError: a bad filter value or criterion (the message names the parameter).
        StoreError: no such run, a corrupt store.
    """
    criterion = _resolve_criterion(criterion, walking_only)
    if max_speed_error_mps is not None and not (
        math.isfinite(max_speed_error_mps) and max_speed_error_mps >= 0
    ):
        raise UsageError(f"max_speed_error_mps must be ≥ 0 m/s, got {max_speed_error_mps}")
    run_dir = Path(run_dir)
    run = load_run(run_dir)
    cfg, df = run.config, run.trials.reset_index(drop=True)
    stable, walking = stable_mask(df), walking_mask(df)
    oc = outcomes(df) if len(df) else np.array([], dtype=str)
    err = np.abs(df["speed_mps"].to_numpy(dtype=float) - df["desired_speed_mps"].to_numpy(float))
    cot = df["cost_of_transport"].to_numpy(dtype=float)
    # the clusters of all stable trials, as the reward landscape draws them; −1: in none
    names, bounds = cfg.gait.parameter_names, cfg.gait.bounds
    clusters, label = cluster_rows(df, names, bounds, stable, eps=eps, min_samples=min_samples)
    keep, notes, filters = _filter(stable, walking, oc, err, cot, criterion, max_speed_error_mps)
    cand, front_trials = _candidates(df, cfg, keep, err, label)
    return Report(
        run_dir=run_dir,
        speed_mps=float(cfg.run.speed_mps),
        n_trials=len(df),
        n_stable=int(stable.sum()),
        n_walking=int(walking.sum()),
        candidates=cand,
        front_trials=front_trials,
        clusters=_summaries(clusters, cand, oc, label),
        message=_message(
            run_dir, df, stable, walking, cand, criterion, max_speed_error_mps is not None
        ),
        notes=notes,
        filters=filters,
        seed=run.meta.get("seed", cfg.run.seed),
        criterion=criterion,
        summary=summarize_trials(df, cfg.gait.extra_parameters),
    )


# --------------------------------------------------------------------------------------------
# Text
# --------------------------------------------------------------------------------------------


def _fmt(v: float, scale: float = 1.0, digits: int = 3) -> str:
    """``v · scale`` to ``digits`` decimals, never ``-0.000`` (``runs.progress.summary_number``);
    ``-`` when not finite."""
    from comanwalk.runs.progress import summary_number

    return "-" if not math.isfinite(v) else summary_number(v * scale, f".{digits}f")


def format_table(candidates: pd.DataFrame, top: int | None = None) -> str:
    """The candidates (already ranked) as aligned plain text, one gait per line.

    Columns: rank, trial, step [m], sway [m], the searched extra gait parameters (if any:
    the candidates' columns after :data:`CANDIDATE_COLUMNS`), V [m/s], |V − V_d| [m/s],
    energy [J], cost of transport [–], foothold error [mm], smallest CoP margin [mm],
    cluster, and ``*`` for a gait on the Pareto front.
    """
    extra = [c for c in candidates.columns if c not in CANDIDATE_COLUMNS]
    head = (
        "rank",
        "trial",
        "step_m",
        "sway_m",
        *extra,
        "V_mps",
        "|V-Vd|_mps",
        "energy_J",
        "CoT",
        "foothold_mm",
        "cop_margin_mm",
        "cluster",
        "pareto",
    )
    rows = candidates if top is None else candidates.head(top)
    body = []
    for rank, r in enumerate(rows.itertuples(index=False), start=1):
        body.append(
            (
                str(rank),
                str(r.trial),
                _fmt(r.step_size_m, digits=4),
                _fmt(r.lateral_sway_m, digits=4),
                *(_fmt(getattr(r, c), digits=4) for c in extra),
                _fmt(r.speed_mps, digits=4),
                _fmt(r.speed_error_mps, digits=4),
                _fmt(r.energy_j, digits=1),
                _fmt(r.cost_of_transport, digits=3),
                _fmt(r.foothold_error_m, 1e3, digits=1),
                _fmt(r.min_cop_margin_m, 1e3, digits=1),
                f"C{r.cluster}" if r.cluster >= 0 else "-",
                "*" if r.pareto else "",
            )
        )
    width = [max(len(x) for x in col) for col in zip(head, *body, strict=True)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(head, width, strict=True)).rstrip()]
    for b in body:
        lines.append("  ".join(x.rjust(w) for x, w in zip(b, width, strict=True)).rstrip())
    return "\n".join(lines)


def _span(low: float, high: float) -> str:
    """``low-high`` [m], or the one value when both print alike (a one-gait cluster)."""
    lo, hi = f"{low:.4f}", f"{high:.4f}"
    return lo if lo == hi else f"{lo}-{hi}"


def format_clusters(clusters: list[ClusterSummary]) -> str:
    """One line per cluster: size, θ ranges and its cheapest candidate."""
    lines = []
    for c in clusters:
        head = (
            f"C{c.label}: {c.size} stable ({c.n_walking} walking), step "
            f"{_span(*c.step_range_m)} m, sway {_span(*c.sway_range_m)} m"
        )
        if c.best_trial is None:
            lines.append(f"{head}; no candidate")
        else:
            lines.append(
                f"{head}; best CoT {c.best_cot:.3f} (trial {c.best_trial}, "
                f"|V-Vd| {c.best_speed_error_mps:.4f} m/s, {c.best_energy_j:.1f} J; "
                f"{c.candidates} candidate{'s' if c.candidates != 1 else ''})"
            )
    return "\n".join(lines)
