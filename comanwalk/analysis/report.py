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
(both minimized, :func:`pareto_front`) is drawn to ``pareto.png``.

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
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import typer

from comanwalk.errors import StoreError, UsageError
from comanwalk.outcome.criteria import (
    WALKING_RULE,
    stable_mask,
    walking_mask,
)
from comanwalk.runs.store import load_run
from comanwalk.search.clusters import find_clusters

if TYPE_CHECKING:  # matplotlib is imported only when a figure is drawn (a fast CLI start)
    from comanwalk.figures import kit

__all__ = [
    "ClusterSummary",
    "Report",
    "UsageError",
    "build_report",
    "format_clusters",
    "format_table",
    "pareto_front",
    "plot_pareto",
    "report_command",
]

# ``--walking-only`` keeps the gaits whose outcome is ``walk`` (comanwalk.outcome.criteria).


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
        run_dir: the run.
        n_trials: rows in the store; n_stable: stable trials; n_walking: stable trials that
            walk (NaN-free foothold error and swing load within the thresholds).
        candidates: the ranked candidates (ascending CoT, ties by trial), columns ``trial``,
            ``step_size_m``, ``lateral_sway_m``, ``speed_mps``, ``speed_error_mps``,
            ``energy_j``, ``cost_of_transport``, ``foothold_error_m``, ``min_cop_margin_m``,
            ``max_swing_load_n``, ``cluster`` (−1: none), ``pareto`` (bool).
        front_trials: trial numbers of the Pareto front, in drawing order.
        clusters: one :class:`ClusterSummary` per cluster of stable trials.
        figure: the Pareto figure (``None`` when there is no candidate).
        message: a plain sentence when there is nothing to rank (else "").
        notes: what the filters removed.
    """

    run_dir: Path
    speed_mps: float
    n_trials: int
    n_stable: int
    n_walking: int
    candidates: pd.DataFrame
    front_trials: np.ndarray
    clusters: list[ClusterSummary]
    figure: kit.FigureData | None
    message: str = ""
    notes: list[str] = field(default_factory=list)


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
    "cluster",
    "pareto",
)


def _title_suffix(speed_mps: float, n_trials: int, seed) -> str:
    speed = "V_d = ?" if not math.isfinite(speed_mps) else f"V_d = {speed_mps:g} m/s"
    return f"{speed}, {n_trials} trial{'s' if n_trials != 1 else ''}, seed {seed}"


def build_report(
    run_dir: str | Path,
    out_dir: str | Path | None = None,
    *,
    max_speed_error_mps: float | None = None,
    walking_only: bool = False,
    eps: float = 0.08,
    min_samples: int = 1,
) -> Report:
    """Rank a run's stable gaits by cost of transport and draw their Pareto front.

    Args:
        run_dir: the run directory (``run.json``, ``trials.parquet``).
        out_dir: where ``pareto.png`` goes (default: the run directory).
        max_speed_error_mps: keep only gaits with ``|V − V_d|`` at most this [m/s].
        walking_only: keep only walking gaits (see the module docstring).
        eps, min_samples: the clustering of the stable trials (as ``comanwalk plot``).

    Returns:
        The :class:`Report`. With no candidate its ``message`` says why and no figure is
        written.

    Raises:
        UsageError: no such run, a corrupt store, a bad filter value.
    """
    from comanwalk import config as cfgmod

    if max_speed_error_mps is not None and not (
        math.isfinite(max_speed_error_mps) and max_speed_error_mps >= 0
    ):
        raise UsageError(f"--max-speed-error must be ≥ 0 m/s, got {max_speed_error_mps}")
    run_dir = Path(run_dir)
    try:
        run = load_run(run_dir)
        cfg, meta, df = run.config, run.meta, run.trials
    except (cfgmod.ConfigError, StoreError) as exc:
        raise UsageError(str(exc)) from None
    speed_mps = float(cfg.run.speed_mps)
    seed = meta.get("seed", cfg.run.seed)
    n = len(df)

    def num(col: str) -> np.ndarray:
        return df[col].to_numpy(dtype=float)

    stable, walking = stable_mask(df), walking_mask(df)
    foot, swing = num("foothold_error_m"), num("max_swing_load_n")
    err = np.abs(num("speed_mps") - num("desired_speed_mps"))
    cot = num("cost_of_transport")
    trial = df["trial"].to_numpy(dtype=int)

    # Clusters of all stable trials, exactly as the reward landscape draws them.
    label = np.full(n, -1, dtype=int)
    clusters = []
    if stable.any():
        clusters = find_clusters(
            np.column_stack([num(c)[stable] for c in cfg.gait.parameter_names]),
            cfg.gait.bounds,
            rewards=num("reward")[stable],
            trial_ids=trial[stable],
            eps=eps,
            min_samples=min_samples,
        )
        row_of = {t: i for i, t in enumerate(trial)}
        for c in clusters:
            label[[row_of[t] for t in c.members]] = c.label

    keep = walking.copy() if walking_only else stable.copy()
    notes = []
    if walking_only:
        notes.append(
            f"--walking-only: {int(walking.sum())} of {int(stable.sum())} stable gaits walk "
            f"({WALKING_RULE})"
        )
    if max_speed_error_mps is not None:
        before = int(keep.sum())
        keep &= err <= max_speed_error_mps
        notes.append(
            f"--max-speed-error {max_speed_error_mps:g}: {int(keep.sum())} of {before} "
            f"within |V - V_d| ≤ {max_speed_error_mps:g} m/s"
        )
    filters = list(notes)  # drawn on the figure
    no_cot = keep & ~np.isfinite(cot)
    if no_cot.any():
        notes.append(
            f"{int(no_cot.sum())} gait(s) without a cost of transport (CoM advance < 1 mm) "
            "left out of the ranking"
        )
    keep &= np.isfinite(cot) & np.isfinite(err)

    rows = np.flatnonzero(keep)
    rows = rows[np.lexsort((trial[rows], cot[rows]))]  # ascending CoT, ties by trial
    cand = pd.DataFrame(
        {
            "trial": trial[rows],
            "step_size_m": num("step_size_m")[rows],
            "lateral_sway_m": num("lateral_sway_m")[rows],
            "speed_mps": num("speed_mps")[rows],
            "speed_error_mps": err[rows],
            "energy_j": num("energy_j")[rows],
            "cost_of_transport": cot[rows],
            "foothold_error_m": foot[rows],
            "min_cop_margin_m": num("min_cop_margin_m")[rows],
            "max_swing_load_n": swing[rows],
            "cluster": label[rows],
            "pareto": np.zeros(rows.size, dtype=bool),
            # searched extra gait parameters (none for the paper's 2-D search)
            **{n: num(n)[rows] for n in cfg.gait.extra_parameters},
        },
        columns=[*_CANDIDATE_COLUMNS, *cfg.gait.extra_parameters],
    )
    front = pareto_front(cand["speed_error_mps"], cand["cost_of_transport"])
    cand.loc[front, "pareto"] = True
    front_trials = cand["trial"].to_numpy()[front]

    summaries = []
    for c in clusters:
        mine = cand[cand["cluster"] == c.label]
        best = mine.iloc[0] if len(mine) else None  # cand is sorted by CoT
        summaries.append(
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

    message = ""
    if n == 0:
        message = f"{run_dir} has no trial yet: nothing to report"
    elif not stable.any():
        status = df["status"].to_numpy(dtype=object)
        parts = [f"{int((status == 'ok').sum())} fell"]
        parts += [f"{int((status == s).sum())} {s}" for s in sorted(set(status) - {"ok"})]
        message = (
            f"no stable gait in {run_dir}: every one of its {n} trial{'s' if n != 1 else ''} "
            f"fell or did not run ({', '.join(parts)})"
        )
    elif cand.empty and not filters:
        message = (
            f"none of the {int(stable.sum())} stable gaits has a cost of transport "
            "(their CoM advanced less than 1 mm): nothing to rank"
        )
    elif cand.empty:
        message = f"none of the {int(stable.sum())} stable gaits passes the filters"
    figure = None
    if not cand.empty:
        out_dir = run_dir if out_dir is None else Path(out_dir)
        if out_dir.exists() and not out_dir.is_dir():
            raise UsageError(f"output {out_dir} exists and is not a directory")
        figure = plot_pareto(
            cand,
            front,
            out_dir / "pareto.png",
            title_suffix=_title_suffix(speed_mps, n, seed),
            filters=filters,
        )
    return Report(
        run_dir=run_dir,
        speed_mps=speed_mps,
        n_trials=n,
        n_stable=int(stable.sum()),
        n_walking=int(walking.sum()),
        candidates=cand,
        front_trials=front_trials,
        clusters=summaries,
        figure=figure,
        message=message,
        notes=notes,
    )


# --------------------------------------------------------------------------------------------
# The figure
# --------------------------------------------------------------------------------------------


def plot_pareto(
    candidates: pd.DataFrame,
    front: np.ndarray,
    out: str | Path | None = None,
    *,
    title_suffix: str = "",
    filters: list[str] | None = None,
) -> kit.FigureData:
    """Speed error |V − V_d| against cost of transport: every candidate, the front connected.

    Series (in the returned :class:`~comanwalk.figures.kit.FigureData`): ``"gaits"`` (all
    candidates, ids = trial numbers) and ``"front"`` (the non-dominated ones, a line with
    markers in order of increasing speed error).
    """
    from comanwalk.figures import kit, plots

    plt = plots.plt  # pyplot on the headless backend plots selects

    e = candidates["speed_error_mps"].to_numpy(dtype=float)
    c = candidates["cost_of_transport"].to_numpy(dtype=float)
    ids = candidates["trial"].to_numpy()
    with plt.rc_context(kit.STYLE):
        fig, ax = plt.subplots(figsize=(7.5, 4.6))
        panel = kit.Panel()
        kit.scatter_series(
            ax,
            panel,
            "gaits",
            e,
            c,
            label="stable gaits",
            marker=kit.M_STABLE,
            ids=ids,
            s=24,
            color=kit.C_STABLE,
            alpha=0.7,
            zorder=3,
        )
        kit.line_series(
            ax,
            panel,
            "front",
            e[front],
            c[front],
            label=f"Pareto front ({len(front)})",
            ids=ids[front],
            color=kit.C_BEST,
            marker="D",
            markersize=6,
            linewidth=1.4,
            zorder=4,
        )
        for k, (t, x, y) in enumerate(zip(ids[front], e[front], c[front], strict=True)):
            ax.annotate(
                f"{t}",
                (x, y),
                xytext=(5, 4) if k % 2 == 0 else (5, -11),  # neighbours on either side
                textcoords="offset points",
                fontsize=8,
                color=kit.C_REF,
            )
        ax.set_xlabel("speed error |V \u2212 V_d| [m/s]")
        ax.set_ylabel("cost of transport E/(m g d) [\u2013]")
        title = "Speed error against cost of transport"
        if title_suffix:
            title += f" \u2014 {title_suffix}"
        ax.set_title(title)
        ax.margins(x=0.06, y=0.08)
        # The front hugs the lower left, the dominated gaits fill the rest: the legend and the
        # filter notes go outside the axes.
        panel.notes.extend(filters or [])
        for k, note in enumerate(panel.notes):
            ax.text(
                0.0,
                -0.14 - 0.06 * k,
                note,
                transform=ax.transAxes,
                ha="left",
                va="top",
                color=kit.C_REF,
                fontsize=8,
            )
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
        kit.finish_panel(ax, panel)
        path = kit.save_figure(fig, out)
        plt.close(fig)
    return kit.FigureData("pareto", title, path, {"main": panel})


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


# --------------------------------------------------------------------------------------------
# Command
# --------------------------------------------------------------------------------------------


def _fail(message: str, code: int = 2):
    typer.echo(f"comanwalk: error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(code)


def report_command(
    run_dir: Path = typer.Argument(
        ..., metavar="RUN_DIR", help="Run directory (trials.parquet, run.json)."
    ),
    out: Path | None = typer.Option(
        None, "--out", help="Directory for pareto.png (default: the run directory)."
    ),
    top: int = typer.Option(10, "--top", help="Gaits in the table (lowest cost of transport)."),
    max_speed_error: float | None = typer.Option(
        None, "--max-speed-error", help="Keep gaits with |V - V_d| at most this [m/s]."
    ),
    walking_only: bool = typer.Option(
        False,
        "--walking-only",
        help="Keep gaits whose outcome is walk (footholds within 1 cm, swing feet off the ground).",
    ),
):
    """Rank a run's stable gaits by cost of transport: a table of the top N, the best gait of
    each cluster and the Pareto front of speed error against cost of transport (pareto.png)."""
    if top < 1:
        _fail(f"--top must be at least 1, got {top}")
    try:
        rep = build_report(
            run_dir, out, max_speed_error_mps=max_speed_error, walking_only=walking_only
        )
    except (UsageError, OSError) as exc:
        _fail(str(exc))
    for note in rep.notes:
        typer.echo(note)
    if rep.message:
        typer.echo(rep.message)
        return
    n = len(rep.candidates)
    shown = min(top, n)
    typer.echo(
        f"{rep.n_stable} stable of {rep.n_trials} trials ({rep.n_walking} walking); "
        f"{n} ranked by cost of transport, the {shown} cheapest:"
    )
    typer.echo(format_table(rep.candidates, top))
    typer.echo("")
    front = ", ".join(map(str, rep.front_trials))
    typer.echo(f"Pareto front (|V - V_d| against CoT), by speed error: trials {front}")
    typer.echo("")
    typer.echo("Clusters of stable gaits (labels as in reward_landscape):")
    typer.echo(format_clusters(rep.clusters))
    typer.echo(str(rep.figure.path))
