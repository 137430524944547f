"""The stable gaits of a run ranked by energy: a table, a Pareto front, a per-cluster summary.

``comanwalk report RUN_DIR`` reads the run store alone (no re-simulation) and narrows its
trials in three steps:

1. **stable**: did not fall and status ``ok`` (the definition of every other command);
2. optionally **walking** (``--walking-only``): every landed foot within 1 cm of its planned
   foothold (``foothold_error_m ≤ 0.01``) and no swing foot on the ground for more than a
   quarter of mid-swing (outcome ``walk`` of :mod:`comanwalk.outcome.criteria`) — what tells a walk
   from a creep or a shuffle (README, "What walks");
3. optionally **on speed** (``--max-speed-error F``): ``|V − V_d| ≤ F`` [m/s].

The remaining gaits with a cost of transport (it is NaN when the CoM advanced less than
1 mm) are the *candidates*. They are ranked by cost of transport CoT = E / (m g d)
(:mod:`comanwalk.sim.world`), and their Pareto front of speed error |V − V_d| against CoT
(both minimized, :func:`pareto_front`) is found. :func:`build_report` computes only; the
command draws the front to ``pareto.png`` (:func:`comanwalk.figures.report.plot_pareto`).

Cluster labels are those of the reward landscape (``comanwalk plot``): the clusters of *all*
the stable trials of the run (:func:`comanwalk.search.clusters.find_clusters` with the same
``eps``, ``min_samples``, rewards and gait box), so ``C0`` here is the hull labelled ``C0``
in that figure whatever filter is applied (the figure labels clusters of 3 or more trials
only; smaller ones are ringed there as isolated gaits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from comanwalk.errors import UsageError
from comanwalk.outcome.criteria import WALKING_RULE, outcomes, stable_mask, walking_mask
from comanwalk.runs.store import load_run
from comanwalk.search.clusters import find_clusters

__all__ = [
    "FIGURE_FILE",
    "ClusterSummary",
    "Report",
    "build_report",
    "format_clusters",
    "format_table",
    "pareto_front",
]

#: The file the command draws the Pareto front to.
FIGURE_FILE = "pareto.png"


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


@dataclass
class Report:
    """What :func:`build_report` found.

    Attributes:
        run_dir: the run; speed_mps: its desired speed V_d [m/s]; seed: its seed.
        n_trials: rows in the store; n_stable: stable trials; n_walking: stable trials that
            walk (NaN-free foothold error and swing load within the thresholds).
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


_CANDIDATE_COLUMNS = (
    "trial",
    "step_size_m",
    "lateral_sway_m",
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


def _cluster_labels(df: pd.DataFrame, cfg, stable: np.ndarray, eps, min_samples):
    """The clusters of all stable trials, exactly as the reward landscape draws them, and
    each row's label (−1: none)."""
    trial = df["trial"].to_numpy(dtype=int)
    label = np.full(len(df), -1, dtype=int)
    if not stable.any():
        return [], label
    clusters = find_clusters(
        np.column_stack([df[c].to_numpy(dtype=float)[stable] for c in cfg.gait.parameter_names]),
        cfg.gait.bounds,
        rewards=df["reward"].to_numpy(dtype=float)[stable],
        trial_ids=trial[stable],
        eps=eps,
        min_samples=min_samples,
    )
    row_of = {t: i for i, t in enumerate(trial)}
    for c in clusters:
        label[[row_of[t] for t in c.members]] = c.label
    return clusters, label


def _filter(stable, walking, err, cot, walking_only, max_speed_error_mps):
    """The rows kept for ranking, the notes on what was removed, and the filter notes alone."""
    keep = walking.copy() if walking_only else stable.copy()
    notes = []
    if walking_only:
        notes.append(
            f"walking_only: {int(walking.sum())} of {int(stable.sum())} stable gaits walk "
            f"({WALKING_RULE})"
        )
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
        columns=[*_CANDIDATE_COLUMNS, *cfg.gait.extra_parameters],
    )
    front = pareto_front(cand["speed_error_mps"], cand["cost_of_transport"])
    cand.loc[front, "pareto"] = True
    return cand, cand["trial"].to_numpy()[front]


def _summaries(clusters, cand: pd.DataFrame) -> list[ClusterSummary]:
    out = []
    for c in clusters:
        mine = cand[cand["cluster"] == c.label]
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
            )
        )
    return out


def _message(run_dir, df, stable, cand, filters) -> str:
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
    if cand.empty and not filters:
        return (
            f"none of the {int(stable.sum())} stable gaits has a cost of transport "
            "(their CoM advanced less than 1 mm): nothing to rank"
        )
    if cand.empty:
        return f"none of the {int(stable.sum())} stable gaits passes the filters"
    return ""


def build_report(
    run_dir: str | Path,
    *,
    max_speed_error_mps: float | None = None,
    walking_only: bool = False,
    eps: float = 0.08,
    min_samples: int = 1,
) -> Report:
    """Rank a run's stable gaits by cost of transport and find their Pareto front.

    Computes only (nothing is written); :func:`comanwalk.figures.report.plot_pareto` draws
    the front.

    Args:
        run_dir: the run directory (``run.json``, ``trials.parquet``).
        max_speed_error_mps: keep only gaits with ``|V − V_d|`` at most this [m/s].
        walking_only: keep only walking gaits (see the module docstring).
        eps, min_samples: the clustering of the stable trials (as ``comanwalk plot``).

    Returns:
        The :class:`Report`. With no candidate its ``message`` says why.

    Raises:
        UsageError: a bad filter value (the message names the parameter).
        StoreError: no such run, a corrupt store.
    """
    if max_speed_error_mps is not None and not (
        math.isfinite(max_speed_error_mps) and max_speed_error_mps >= 0
    ):
        raise UsageError(f"max_speed_error_mps must be ≥ 0 m/s, got {max_speed_error_mps}")
    run_dir = Path(run_dir)
    run = load_run(run_dir)
    cfg, df = run.config, run.trials
    stable, walking = stable_mask(df), walking_mask(df)
    err = np.abs(df["speed_mps"].to_numpy(dtype=float) - df["desired_speed_mps"].to_numpy(float))
    cot = df["cost_of_transport"].to_numpy(dtype=float)
    clusters, label = _cluster_labels(df, cfg, stable, eps, min_samples)
    keep, notes, filters = _filter(stable, walking, err, cot, walking_only, max_speed_error_mps)
    cand, front_trials = _candidates(df, cfg, keep, err, label)
    return Report(
        run_dir=run_dir,
        speed_mps=float(cfg.run.speed_mps),
        n_trials=len(df),
        n_stable=int(stable.sum()),
        n_walking=int(walking.sum()),
        candidates=cand,
        front_trials=front_trials,
        clusters=_summaries(clusters, cand),
        message=_message(run_dir, df, stable, cand, filters),
        notes=notes,
        filters=filters,
        seed=run.meta.get("seed", cfg.run.seed),
    )


# --------------------------------------------------------------------------------------------
# Text
# --------------------------------------------------------------------------------------------


def _fmt(v: float, scale: float = 1.0, digits: int = 3) -> str:
    return "-" if not math.isfinite(v) else f"{v * scale:.{digits}f}"


def format_table(candidates: pd.DataFrame, top: int | None = None) -> str:
    """The candidates (already ranked) as aligned plain text, one gait per line.

    Columns: rank, trial, step [m], sway [m], the searched extra gait parameters (if any:
    the candidates' columns after :data:`_CANDIDATE_COLUMNS`), V [m/s], |V − V_d| [m/s],
    energy [J], cost of transport [–], foothold error [mm], smallest CoP margin [mm],
    cluster, and ``*`` for a gait on the Pareto front.
    """
    extra = [c for c in candidates.columns if c not in _CANDIDATE_COLUMNS]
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


def format_clusters(clusters: list[ClusterSummary]) -> str:
    """One line per cluster: size, θ ranges and its cheapest candidate."""
    lines = []
    for c in clusters:
        head = (
            f"C{c.label}: {c.size} stable, step {c.step_range_m[0]:.4f}-{c.step_range_m[1]:.4f}"
            f" m, sway {c.sway_range_m[0]:.4f}-{c.sway_range_m[1]:.4f} m"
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
