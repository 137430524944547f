"""The run figures of the search (§5 of the paper), drawn from the run store alone.

=========================  ===========  =====================================================
file                       paper        what
=========================  ===========  =====================================================
``reward_vs_trial.<fmt>``  Figs. 7, 9   reward R(θ) (eq. 4) against the trial number, the
                                        "did not fall" line R = c₁, the running best; the
                                        trials that stood by outcome (walk, creep, shuffle,
                                        stand), physical falls as red ×, infeasible plans
                                        (never simulated) as small grey open diamonds,
                                        failures / time-outs grey
``reward_landscape.<fmt>`` Figs. 8, 10  the trials and their clusters in the gait box
                                        (:mod:`comanwalk.figures.landscape`)
``speed_vs_step.<fmt>``    —            achieved speed V against step size for the stable
                                        trials by outcome, desired speed V_d as a
                                        horizontal line
=========================  ===========  =====================================================

The trials that stood are drawn with the outcome markers of
:data:`~comanwalk.figures.kit.OUTCOME_STYLE`, filled in the outcome colours of the Pareto
figure (:data:`comanwalk.figures.report.OUTCOME_COLOURS`); the walks last, on top, larger and
edged in :data:`~comanwalk.figures.kit.C_WALK` as in the landscape, so that a run's few
walking gaits are not hidden behind its creeps. The legend gives each outcome's count.

:func:`plot_run` reads the run with :func:`comanwalk.figures.rundata.load_run_data` (no
re-simulation) and writes the three files. Each figure function draws into a new off-screen
figure, or into the axes given as ``ax``, and returns a :class:`~comanwalk.figures.kit.FigureData`
holding the figure and what was drawn (read back from the artists, so that tests and scripts
can check a figure without looking at its pixels); it writes a file only when given ``out``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.ticker import MaxNLocator

from comanwalk.errors import UsageError
from comanwalk.figures import kit
from comanwalk.figures.kit import (
    C_BEST,
    C_FALLEN,
    C_INFEASIBLE,
    C_NOT_RUN,
    C_REF,
    C_WALK,
    FORMATS,
    OUTCOME_STYLE,
    FigureData,
    Panel,
    _count_label,
    _hline,
    _legend_below,
    finish_panel,
    line_series,
    save_figure,
    scatter_series,
)
from comanwalk.figures.landscape import plot_reward_landscape
from comanwalk.figures.report import OUTCOME_COLOURS
from comanwalk.figures.rundata import RunData, as_run_data, load_run_data
from comanwalk.gait.parameters import STEP_SIZE
from comanwalk.outcome.criteria import OUTCOMES, STABLE_OUTCOMES
from comanwalk.runs.store import Run

__all__ = ["plot_reward_vs_trial", "plot_run", "plot_speed_vs_step"]

#: The outcomes of a trial that stood in the order they are drawn: the walks last, on top.
STOOD_DRAW_ORDER = tuple(reversed(STABLE_OUTCOMES))


def _stood_style(key: str, size: float) -> dict:
    """Scatter keywords of a stood outcome's trials (``size`` [pt²] that of the others)."""
    if key == "walk":
        return {
            "s": 2.2 * size,
            "color": OUTCOME_COLOURS[key],
            "edgecolors": C_WALK,
            "linewidths": 1.3,
            "zorder": 4,
        }
    return {
        "s": size,
        "color": OUTCOME_COLOURS.get(key, C_REF),
        "edgecolors": "black",
        "linewidths": 0.3,
        "zorder": 3,
    }


def _draw_stood(ax, panel: Panel, x, y, ids, outcome, size: float) -> None:
    """One series per stood outcome (:data:`STOOD_DRAW_ORDER`, each always present, maybe
    empty), labelled with its count."""
    for key in STOOD_DRAW_ORDER:
        sel = outcome == key
        marker, words = OUTCOME_STYLE[key]
        scatter_series(
            ax,
            panel,
            key,
            x[sel],
            y[sel],
            label=_count_label(words, int(sel.sum())),
            marker=marker,
            ids=ids[sel],
            **_stood_style(key, size),
        )


def _legend_handles(ax, order) -> list:
    """The legend's artists with a label, the outcomes' scatters in ``order`` of their
    labels' outcome first (walk before creep, …), the rest after as drawn."""
    handles, labels = ax.get_legend_handles_labels()
    rank = {words: k for k, (_, words) in enumerate(OUTCOME_STYLE[o] for o in order)}

    def key(item):
        lab = item[1].rsplit(" (", 1)[0]
        return rank.get(lab, len(rank))

    return [h for h, _ in sorted(zip(handles, labels, strict=True), key=key)]


#: Scatter keywords of the trials that did not stand, per outcome, in the reward per trial.
_NOT_STOOD = {
    "fall": {"s": 30, "color": C_FALLEN, "linewidths": 1.3, "zorder": 3},
    "infeasible": {
        "s": 18,
        "facecolors": "none",
        "edgecolors": C_INFEASIBLE,
        "linewidths": 0.9,
        "zorder": 2,
    },
    "failed": {"s": 40, "color": C_NOT_RUN, "linewidths": 1.2, "zorder": 3},
    "timeout": {"s": 40, "color": C_NOT_RUN, "linewidths": 1.2, "zorder": 3},
}


def plot_reward_vs_trial(
    run: RunData | Run | str | Path, out: str | Path | None = None, *, ax=None
) -> FigureData:
    """Figs. 7/9: reward per trial, the c₁ "did not fall" line and the running best.

    Series (x the trial number, y the reward R(θ) [points], ``ids`` the trials), one per
    outcome of :data:`comanwalk.outcome.criteria.OUTCOMES`, each always present (maybe
    empty): ``walk``, ``creep``, ``shuffle``, ``stand`` (the trials that stood, by outcome;
    the walks drawn last, on top), ``fall`` (physical falls), ``infeasible`` (plans the
    planner refused, never simulated: drawn apart, not as falls, at their stored reward,
    which eq. 4 scores as a fall at V = 0), ``failed`` and ``timeout`` (trials not simulated
    to the end); ``running_best`` (a line); ``hlines["c1"]``. Each legend entry gives its
    count; empty series are not in the legend.

    Args:
        run: the loaded run; out: file to write (``None``: do not save); ax: a matplotlib
            axes to draw into (default: a new figure of its own).
    """
    run = as_run_data(run)
    fig, ax = kit.new_figure(ax, figsize=(7.5, 4.2))
    panel = Panel()
    with kit.styled():
        order = np.argsort(run.trial, kind="stable")
        t, r, oc = run.trial[order], run.reward[order], run.outcome[order]
        for key, kw in _NOT_STOOD.items():
            sel = oc == key
            marker, words = OUTCOME_STYLE[key]
            label = _count_label(words, int(sel.sum()))
            scatter_series(
                ax, panel, key, t[sel], r[sel], label=label, marker=marker, ids=t[sel], **kw
            )
        _draw_stood(ax, panel, t, r, t, oc, 22)  # the trials that stood after, walks last
        line_series(
            ax,
            panel,
            "running_best",
            t,
            np.maximum.accumulate(r),
            label="running best",
            ids=t,
            color=C_BEST,
            drawstyle="steps-post",
            zorder=2,
        )
        _hline(
            ax,
            panel,
            "c1",
            run.c1,
            label=f"R = c\u2081 = {run.c1:g} (did not fall above)",
            color=C_REF,
            linestyle="--",
            linewidth=1.1,
            zorder=1,
        )
        ax.set_xlabel("trial")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
        ax.set_ylabel("reward R(\u03b8) [points]")
        span = max(1, int(t.max()) - int(t.min())) if t.size else 1
        ax.set_xlim(float(t.min()) - 0.02 * span - 0.5, float(t.max()) + 0.02 * span + 0.5)
        lo = min(0.0, float(r.min())) if r.size else 0.0
        hi = max(float(r.max()), run.c1) if r.size else run.c1
        ax.set_ylim(lo - 0.04 * (hi - lo), hi + 0.1 * (hi - lo))
        title = f"Reward per trial (Fig. 7/9) \u2014 {run.title_suffix()}"
        ax.set_title(title)
        # Below the axes: inside, the legend would hide the falls of the early trials.
        _legend_below(ax, -0.15, _legend_handles(ax, OUTCOMES))
        finish_panel(ax, panel)
        path = save_figure(fig, out)
    return FigureData("reward_vs_trial", title, path, {"main": panel}, fig)


def plot_speed_vs_step(
    run: RunData | Run | str | Path, out: str | Path | None = None, *, ax=None
) -> FigureData:
    """Achieved speed V [m/s] against step size L [m] for the stable trials, one series per
    stable outcome (``walk``, ``creep``, ``shuffle``, ``stand``, each always present, maybe
    empty; the walks drawn last, on top; ``ids`` the trials), the desired speed as a line
    (``hlines["desired_speed"]``); the legend, under the axes, gives each outcome's count.

    Args:
        run: the loaded run; out: file to write (``None``: do not save); ax: a matplotlib
            axes to draw into (default: a new figure of its own).
    """
    run = as_run_data(run)
    fig, ax = kit.new_figure(ax, figsize=(7.5, 4.2))
    panel = Panel()
    with kit.styled():
        sel = np.isin(run.outcome, STABLE_OUTCOMES) & np.isfinite(run.speed)
        _draw_stood(ax, panel, run.step[sel], run.speed[sel], run.trial[sel], run.outcome[sel], 26)
        if math.isfinite(run.speed_mps):
            _hline(
                ax,
                panel,
                "desired_speed",
                run.speed_mps,
                label=f"desired speed V_d = {run.speed_mps:g} m/s",
                color=C_REF,
                linestyle="--",
                linewidth=1.1,
            )
        if not sel.any():
            panel.notes.append("no stable trial")
        for k, note in enumerate(panel.notes):
            ax.text(
                0.5,
                0.55 - 0.08 * k,
                note,
                transform=ax.transAxes,
                ha="center",
                va="center",
                color=C_REF,
                fontsize=10,
            )
        ax.set_xlim(*run.step_bounds)
        ys = list(run.speed[sel]) + ([run.speed_mps] if math.isfinite(run.speed_mps) else [])
        if ys:
            lo, hi = min(0.0, min(ys)), max(ys)
            hi = hi if hi > lo else lo + 0.01
            ax.set_ylim(lo - 0.05 * (hi - lo), hi + 0.15 * (hi - lo))
        else:
            ax.set_ylim(0.0, 0.1)
        ax.set_xlabel(STEP_SIZE.label)
        ax.set_ylabel("achieved speed V [m/s]")
        title = f"Achieved speed of the stable trials \u2014 {run.title_suffix()}"
        ax.set_title(title)
        if sel.any() or panel.hlines:
            _legend_below(ax, -0.15, _legend_handles(ax, OUTCOMES))
        finish_panel(ax, panel)
        path = save_figure(fig, out)
    return FigureData("speed_vs_step", title, path, {"main": panel}, fig)


def plot_run(
    run_dir: str | Path,
    out_dir: str | Path | None = None,
    fmt: str = "png",
    *,
    eps: float = 0.08,
    min_samples: int = 1,
) -> list[FigureData]:
    """Write the run's figures from its store alone (no re-simulation).

    Args:
        run_dir: the run directory (``trials.parquet``, ``run.json``).
        out_dir: where to write (default: the run directory).
        fmt: ``"png"``, ``"svg"`` or ``"pdf"``.
        eps, min_samples: clustering of the stable trials in the landscape.

    Returns:
        The :class:`FigureData` of ``reward_vs_trial``, ``reward_landscape`` and
        ``speed_vs_step``, in that order (``.path`` is the written file).

    Raises:
        StoreError: a missing, empty or unreadable run directory, no trial.
        UsageError: an unknown ``fmt``; ``out_dir`` exists and is not a directory.
    """
    fmt = str(fmt).lower().lstrip(".")
    if fmt not in FORMATS:
        raise UsageError(f"fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
    run = load_run_data(run_dir)
    out_dir = run.run_dir if out_dir is None else Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"out_dir {out_dir} exists and is not a directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    return [
        plot_reward_vs_trial(run, out_dir / f"reward_vs_trial.{fmt}"),
        plot_reward_landscape(
            run, out_dir / f"reward_landscape.{fmt}", eps=eps, min_samples=min_samples
        ),
        plot_speed_vs_step(run, out_dir / f"speed_vs_step.{fmt}"),
    ]
