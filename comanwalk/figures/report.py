"""The Pareto figure of ``comanwalk report``: speed error |V − V_d| against cost of transport
of a run's candidate gaits, the non-dominated ones connected
(:func:`comanwalk.analysis.report.build_report` computes them).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from comanwalk.figures import kit

if TYPE_CHECKING:
    from comanwalk.analysis.report import Report

__all__ = ["plot_pareto"]


def _annotate_front(ax, ids, e, c) -> None:
    """The trial number beside every front point, alternately above and below (neighbours
    on either side)."""
    for k, (t, x, y) in enumerate(zip(ids, e, c, strict=True)):
        ax.annotate(
            f"{t}",
            (x, y),
            xytext=(5, 4) if k % 2 == 0 else (5, -11),
            textcoords="offset points",
            fontsize=8,
            color=kit.C_REF,
        )


def plot_pareto(
    report: Report,
    out: str | Path | None = None,
    *,
    ax=None,
    filters: list[str] | None = None,
) -> kit.FigureData:
    """Speed error |V − V_d| against cost of transport: every candidate, the front connected.

    Series (in the returned :class:`~comanwalk.figures.kit.FigureData`, whose figure is drawn
    into ``ax`` if given, else into a new off-screen figure): ``"gaits"`` (all candidates,
    ids = trial numbers) and ``"front"`` (the non-dominated ones, a line with markers in
    order of increasing speed error). The notes under the axes are ``filters`` (default: the
    report's own, :attr:`~comanwalk.analysis.report.Report.filters`). Written to ``out`` only
    when given (the format from its suffix).
    """
    cand = report.candidates
    front = report.front
    e = cand["speed_error_mps"].to_numpy(dtype=float)
    c = cand["cost_of_transport"].to_numpy(dtype=float)
    ids = cand["trial"].to_numpy()
    with kit.styled():
        fig, ax = kit.new_figure(ax, figsize=(7.5, 4.6))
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
        _annotate_front(ax, ids[front], e[front], c[front])
        ax.set_xlabel("speed error |V \u2212 V_d| [m/s]")
        ax.set_ylabel("cost of transport E/(m g d) [\u2013]")
        title = f"Speed error against cost of transport \u2014 {report.title_suffix}"
        ax.set_title(title)
        ax.margins(x=0.06, y=0.08)
        # The front hugs the lower left, the dominated gaits fill the rest: the legend and the
        # filter notes go outside the axes.
        panel.notes.extend(report.filters if filters is None else filters)
        kit.notes_below(ax, panel.notes, top=-0.14, spacing=0.06, fontsize=8)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
        kit.finish_panel(ax, panel)
        path = kit.save_figure(fig, out)
    return kit.FigureData("pareto", title, path, {"main": panel}, figure=fig)
