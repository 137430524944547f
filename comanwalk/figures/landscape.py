"""Figs. 8/10 of the paper: the reward landscape of a run, with the clusters of its gaits.

The trials are drawn in the gait box (step size L [m] horizontal, lateral sway A [m]
vertical), one marker per outcome (:mod:`comanwalk.outcome.criteria`): walk ●, creep ■,
shuffle ▲ and stand ⬟ coloured by reward (colour bar from the smallest to the largest reward
of those trials), falls as red ×, infeasible plans as faint grey open diamonds (never
simulated: drawn apart, never counted as falls), failures and time-outs grey; the best trial
as a star.

The clusters of the stable trials (:func:`comanwalk.search.clusters.cluster_rows`, found in
every searched dimension and numbered as ``comanwalk report`` numbers them) of at least
:data:`MIN_HULL_CLUSTER` trials are drawn as dashed convex hulls in the step × sway plane,
split where a physical fall lies inside (:mod:`comanwalk.figures.hulls`); the cluster is
labelled once, on its largest part, and the panel notes name the falls that caused a split.
Smaller clusters are isolated gaits, ringed. At most :data:`MAX_DRAWN_CLUSTERS` hulls are
drawn, the largest clusters first.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import Normalize
from matplotlib.patches import Polygon, Rectangle
from matplotlib.ticker import ScalarFormatter

from comanwalk.figures import hulls as geo
from comanwalk.figures import kit
from comanwalk.figures.kit import (
    C_CLUSTER,
    C_FALLEN,
    C_INFEASIBLE,
    C_NOT_RUN,
    CMAP,
    M_BEST,
    OUTCOME_STYLE,
    Box,
    FigureData,
    Panel,
    _count_label,
    _legend_below,
    finish_panel,
    reward_clim,
    save_figure,
    scatter_series,
)
from comanwalk.figures.rundata import RunData, as_run_data
from comanwalk.outcome.criteria import OUTCOMES, STABLE_OUTCOMES
from comanwalk.runs.store import Run
from comanwalk.search.clusters import cluster_rows

__all__ = ["MAX_DRAWN_CLUSTERS", "MIN_HULL_CLUSTER", "cluster_boxes", "plot_reward_landscape"]

#: The reward landscape draws the hulls of at most this many clusters (the largest).
MAX_DRAWN_CLUSTERS = 12
#: Clusters of fewer stable trials are isolated gaits: ringed, not drawn as labelled hulls.
MIN_HULL_CLUSTER = 3


def cluster_boxes(run: RunData, eps: float, min_samples: int) -> list[Box]:
    """The clusters of the stable trials (all of them, the numbering of ``comanwalk report``)
    with their drawn hulls: found in every searched dimension, drawn in the step × sway plane
    [m]; a hull holding a physical fall is split (module docstring)."""
    st = run.stable
    if not st.any():
        return []
    names = [f"p{i}" for i in range(run.points.shape[1])]  # the searched dimensions
    table = {
        **dict(zip(names, run.points.T, strict=True)),
        "reward": run.reward,
        "trial": run.trial,
    }
    clusters, _ = cluster_rows(table, names, run.bounds, st, eps=eps, min_samples=min_samples)
    low = np.array([run.step_bounds[0], run.sway_bounds[0]])
    span = np.array([run.step_bounds[1], run.sway_bounds[1]]) - low
    u = (np.column_stack([run.step, run.sway]) - low) / span
    row_of = {int(t): i for i, t in enumerate(run.trial)}
    fall_rows = np.flatnonzero(run.physical_fall)
    fall_rows = fall_rows[np.argsort(run.trial[fall_rows], kind="stable")]
    falls = u[fall_rows]
    px, py = 0.01 * span
    boxes = []
    for c in clusters:
        rows = np.array([row_of[t] for t in c.members], dtype=int)
        isolated = c.size < MIN_HULL_CLUSTER
        hulls: tuple[np.ndarray, ...] = ()
        parts: tuple[tuple[int, ...], ...] = ()
        inside_ids: tuple[int, ...] = ()
        if not isolated:
            inside = geo.inside(geo.hull_vertices(u[rows]), falls)
            inside_ids = tuple(int(t) for t in run.trial[fall_rows[inside]])
            pieces = (
                geo.grow_clean(u, rows, falls[inside], run.reward, run.trial, eps)
                if inside.any()
                else [rows]
            )
            pieces.sort(key=lambda p: (-len(p), int(run.trial[p].min())))
            parts = tuple(tuple(sorted(int(t) for t in run.trial[p])) for p in pieces)
            hulls = tuple(geo.outline(u[p], falls) * span + low for p in pieces)
        boxes.append(
            Box(
                label=c.label,
                lows=(c.lows[0], c.lows[1]),
                highs=(c.highs[0], c.highs[1]),
                x0=c.lows[0] - px,
                x1=c.highs[0] + px,
                y0=c.lows[1] - py,
                y1=c.highs[1] + py,
                size=c.size,
                members=c.members,
                best_trial=c.best_trial,
                best_reward=c.best_reward,
                text="" if isolated else f"C{c.label} ({c.size})",
                isolated=isolated,
                hulls=hulls,
                parts=parts,
                falls_inside=inside_ids,
            )
        )
    return boxes


#: The outcomes of a trial that stood, coloured by reward in the landscape.
_COLOURED = tuple(k for k in OUTCOMES if k in STABLE_OUTCOMES)


def _landscape_legend(panel: Panel) -> list:
    """Legend entries, each with its count; the outcomes coloured by reward in neutral grey."""
    from matplotlib.lines import Line2D

    grey = "#777777"
    handles = []
    for key in OUTCOMES:
        s = panel.series[key]
        if not len(s):
            continue
        if key in _COLOURED:
            kw = {"mfc": grey, "mec": "black", "mew": 0.4}
        elif key == "fall":
            kw = {"mec": C_FALLEN, "mew": 1.3}
        elif key == "infeasible":
            kw = {"mfc": "none", "mec": C_INFEASIBLE, "mew": 0.9, "ms": 4.5}
        else:
            kw = {"mec": C_NOT_RUN, "mew": 1.2}
        handles.append(Line2D([], [], marker=s.marker, ls="", label=s.label, **kw))
    if "best" in panel.series:
        handles.append(
            Line2D(
                [],
                [],
                marker=M_BEST,
                ls="",
                ms=13,
                mfc="none",
                mec=C_FALLEN,
                mew=1.4,
                label=panel.series["best"].label,
            )
        )
    hulls = [b for b in panel.boxes if not b.isolated]
    if hulls:
        split = any(len(b.parts) > 1 for b in panel.drawn_boxes)
        handles.append(
            Rectangle(
                (0, 0),
                1,
                1,
                fill=False,
                ec=C_CLUSTER,
                ls="--",
                lw=1.1,
                label="cluster Ck (n trials), hull"
                + (" (split round falls)" if split else "")
                + (
                    f"; the {len(panel.drawn_boxes)} largest of {len(hulls)}"
                    if len(panel.drawn_boxes) < len(hulls)
                    else ""
                ),
            )
        )
    if len(panel.series.get("isolated", ())):
        handles.append(
            Line2D(
                [],
                [],
                marker="o",
                ls="",
                ms=10,
                mfc="none",
                mec=C_CLUSTER,
                mew=0.9,
                label=f"isolated gait (cluster < {MIN_HULL_CLUSTER} trials)",
            )
        )
    return handles


def _label_hull(ax, run: RunData, box: Box) -> None:
    """Write the cluster's label centred above its largest part's highest vertex; when the
    part reaches the top of the gait box, beside it instead, at its top, on the left (on the
    right when it also reaches the left side)."""
    hull = box.hulls[0]
    (x_lo, x_hi), (y_lo, y_hi) = run.step_bounds, run.sway_bounds
    top = hull[np.lexsort((hull[:, 0], -hull[:, 1]))[0]]  # highest vertex, leftmost on ties
    x, y = float(top[0]), float(top[1])
    if y > y_hi - 0.08 * (y_hi - y_lo):
        y = min(y, y_hi)
        band = hull[hull[:, 1] >= y - 0.05 * (y_hi - y_lo), 0]  # the part's upper edge
        if band.min() > x_lo + 0.12 * (x_hi - x_lo):
            x, ha, dx = float(band.min()), "right", -3
        else:
            x, ha, dx = float(band.max()), "left", 3
        xytext, va = (dx, 0), "top"
    else:
        ha, xytext, va = "center", (0, 2), "bottom"
        if x < x_lo + 0.06 * (x_hi - x_lo):
            x, ha = max(float(hull[:, 0].min()), x_lo), "left"
        elif x > x_hi - 0.06 * (x_hi - x_lo):
            x, ha = min(float(hull[:, 0].max()), x_hi), "right"
    ax.annotate(
        box.text,
        (x, y),
        xytext=xytext,
        textcoords="offset points",
        fontsize=8.5,
        ha=ha,
        va=va,
        zorder=6,
        annotation_clip=False,
        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8},
    )


def _outcome_style(key: str, reward: np.ndarray, norm: Normalize) -> dict:
    """Scatter keywords of one outcome's trials: the trials that stood coloured by reward."""
    if key in _COLOURED:
        return {
            "c": reward,
            "cmap": CMAP,
            "norm": norm,
            "s": 34 if key == "walk" else 30,
            "edgecolors": "black",
            "linewidths": 0.4,
            "zorder": 3,
        }
    if key == "fall":
        return {"color": C_FALLEN, "s": 30, "linewidths": 1.2, "zorder": 3}
    if key == "infeasible":
        return {
            "s": 14,
            "facecolors": "none",
            "edgecolors": C_INFEASIBLE,
            "linewidths": 0.8,
            "zorder": 2,
        }
    return {"color": C_NOT_RUN, "s": 40, "linewidths": 1.2, "zorder": 3}


def _draw_trials(ax, panel: Panel, run: RunData, norm: Normalize):
    """One series per outcome, then the best trial; returns the first non-empty coloured
    scatter (the colour bar's mappable) or ``None``."""
    mappable = None
    for key in OUTCOMES:
        sel = run.outcome == key
        marker, words = OUTCOME_STYLE[key]
        art = scatter_series(
            ax,
            panel,
            key,
            run.step[sel],
            run.sway[sel],
            label=_count_label(words, int(sel.sum())),
            marker=marker,
            ids=run.trial[sel],
            clip_on=False,
            **_outcome_style(key, run.reward[sel], norm),
        )
        if key in _COLOURED and sel.any() and mappable is None:
            mappable = art
    if run.n:
        b = int(np.argmax(run.reward))  # first maximum
        scatter_series(
            ax,
            panel,
            "best",
            run.step[b : b + 1],
            run.sway[b : b + 1],
            label=f"best: trial {run.trial[b]} ({run.reward[b]:.1f})",
            marker=M_BEST,
            ids=run.trial[b : b + 1],
            s=260,
            facecolors="none",
            edgecolors=C_FALLEN,
            linewidths=1.4,
            zorder=4,
            clip_on=False,
        )
    return mappable


def _draw_clusters(ax, panel: Panel, run: RunData) -> None:
    """The hulls of the :data:`MAX_DRAWN_CLUSTERS` largest clusters of ``panel.boxes``
    (``panel.drawn_boxes``), labelled, and rings round the members of the isolated gaits."""
    hulled = sorted((b for b in panel.boxes if not b.isolated), key=lambda b: (-b.size, b.label))
    panel.drawn_boxes = sorted(hulled[:MAX_DRAWN_CLUSTERS], key=lambda b: b.label)
    for box in panel.drawn_boxes:
        for hull in box.hulls:
            ax.add_patch(
                Polygon(
                    hull,
                    closed=True,
                    fill=False,
                    edgecolor=C_CLUSTER,
                    linestyle="--",
                    linewidth=1.1,
                    zorder=5,
                    clip_on=False,
                )
            )
        _label_hull(ax, run, box)
        if box.falls_inside:
            panel.notes.append(
                f"C{box.label}: {len(box.falls_inside)} fall(s) inside the hull of its "
                f"members (trials {', '.join(map(str, box.falls_inside))}); drawn as "
                f"{len(box.hulls)} fall-free hulls"
            )
    lone = [t for b in panel.boxes if b.isolated for t in b.members]
    row_of = {int(t): i for i, t in enumerate(run.trial)}
    rows = np.array(sorted(row_of[t] for t in lone), dtype=int)
    scatter_series(
        ax,
        panel,
        "isolated",
        run.step[rows],
        run.sway[rows],
        label=f"isolated gait (cluster < {MIN_HULL_CLUSTER} trials)",
        marker="o",
        ids=run.trial[rows],
        s=110,
        facecolors="none",
        edgecolors=C_CLUSTER,
        linewidths=0.9,
        zorder=4,
        clip_on=False,
    )


def plot_reward_landscape(
    run: RunData | Run | str | Path,
    out: str | Path | None = None,
    *,
    eps: float = 0.08,
    min_samples: int = 1,
    ax=None,
) -> FigureData:
    """Figs. 8/10: the trials in the gait box, one marker per outcome, and the clusters.

    Panel ``main``, step size L [m] horizontal, lateral sway A [m] vertical. Series (``ids``
    the trials), one per outcome of :data:`comanwalk.outcome.criteria.OUTCOMES`, always present
    (possibly empty): ``walk`` ●, ``creep`` ■, ``shuffle`` ▲, ``stand`` ⬟ coloured by reward
    (``c``; the colour bar, ``Panel.clim``, spans the smallest to the largest reward of those
    trials; no colour bar when there are none), ``fall`` red × (physical falls), ``infeasible``
    faint grey open ◇ (plans the planner refused: drawn, so that the refused region shows, but
    apart and never as, nor counted with, the falls), ``failed`` and ``timeout`` grey; then
    ``best`` (the trial of the largest reward, a star) and ``isolated`` (rings around the
    members of the clusters of fewer than :data:`MIN_HULL_CLUSTER` trials). The legend lists
    each outcome present with its count.

    ``Panel.boxes`` holds every cluster of the stable trials (:class:`Box`); the clusters of
    at least :data:`MIN_HULL_CLUSTER` trials are drawn (the :data:`MAX_DRAWN_CLUSTERS`
    largest, ``Panel.drawn_boxes``) as the dashed convex hulls of their members, split where
    a physical fall lies inside (module docstring), and labelled ``Ck (n)``. With extra
    searched parameters the figure is the projection onto step × sway: the clusters are found
    in all dimensions, the hulls and the falls inside them in the projection.

    Args:
        run: the loaded run (:func:`comanwalk.figures.rundata.load_run_data`).
        out: file to write (``None``: do not save).
        eps, min_samples: clustering of the stable trials (see :mod:`comanwalk.search.clusters`).
        ax: a matplotlib axes to draw into (default: a new figure of its own).

    Returns:
        The :class:`FigureData`; ``.figure`` is the drawn figure (the caller's, with ``ax``).
    """
    run = as_run_data(run)
    fig, ax = kit.new_figure(ax, figsize=(7.5, 5.4))
    panel = Panel()
    with kit.styled():
        clim = reward_clim(run.reward[np.isin(run.outcome, _COLOURED)])
        mappable = _draw_trials(ax, panel, run, Normalize(vmin=clim[0], vmax=clim[1]))
        panel.boxes = cluster_boxes(run, eps, min_samples)
        _draw_clusters(ax, panel, run)
        if mappable is not None:
            mappable.set_clim(*clim)
            panel.clim = tuple(float(v) for v in mappable.get_clim())
            cbar = fig.colorbar(mappable, ax=ax, pad=0.02)
            panel.colorbar_label = "reward R(\u03b8) [points] of the trials that stood"
            cbar.set_label(panel.colorbar_label)
            cbar.formatter = ScalarFormatter(useOffset=False)
            cbar.update_ticks()
        ax.set_xlim(*run.step_bounds)
        ax.set_ylim(*run.sway_bounds)
        ax.set_xlabel("step size L [m]")
        ax.set_ylabel("lateral sway A [m]")
        title = f"Reward in the gait parameter space (Fig. 8/10) \u2014 {run.title_suffix()}"
        if run.extra:
            title += "\n(projected on step \u00d7 sway; clusters found in all dimensions)"
        ax.set_title(title, fontsize=10.5)
        _legend_below(ax, -0.11, _landscape_legend(panel))
        if not run.stable.any():
            panel.notes.append("no stable trial: no cluster")
        finish_panel(ax, panel)
        path = save_figure(fig, out)
    return FigureData("reward_landscape", title, path, {"main": panel}, fig)
