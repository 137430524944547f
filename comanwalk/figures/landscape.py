"""Figs. 8/10 of the paper: the reward landscape of a run, with the clusters of its gaits.

The trials are drawn in the gait box (step size L [m] horizontal, lateral sway A [m]
vertical), one marker per outcome (:mod:`comanwalk.outcome.criteria`): walk ●, creep ■,
shuffle ▲ and stand ⬟ coloured by reward (colour bar from the smallest to the largest reward
of those trials), falls as red ×, infeasible plans as faint grey open diamonds (never
simulated: drawn apart, never counted as falls), failures and time-outs grey; the best trial
as a star. The walking gaits are drawn last, above every other marker and the hulls, larger
and edged in :data:`~comanwalk.figures.kit.C_WALK` (a colour neither the other outcomes nor
the colour map use): a run's few walks are otherwise lost among its creeps.

The clusters of the stable trials (:func:`comanwalk.search.clusters.cluster_rows`, found in
every searched dimension and numbered as ``comanwalk report`` numbers them) of at least
:data:`MIN_HULL_CLUSTER` trials are drawn as dashed convex hulls in the step × sway plane,
split where a physical fall lies inside (:mod:`comanwalk.figures.hulls`); the cluster is
labelled once, on its largest part, and the panel notes name the falls that caused a split.
Smaller clusters are isolated gaits, ringed. At most :data:`MAX_DRAWN_CLUSTERS` hulls are
drawn, the largest clusters first. A label is put once the axes are final (limits, colour
bar), at the free place nearest its hull's highest vertex
(:func:`comanwalk.figures.labels.free_place`): inside the axes, on no marker and on no other
label, with a thin leader line when it had to move off the vertex; when a full grid of
trials leaves no room inside, in a band above the axes (the title moves up to clear it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import Normalize
from matplotlib.patches import Polygon, Rectangle
from matplotlib.ticker import ScalarFormatter

from comanwalk.figures import hulls as geo
from comanwalk.figures import kit
from comanwalk.figures import labels as lab
from comanwalk.figures.kit import (
    C_CLUSTER,
    C_FALLEN,
    C_INFEASIBLE,
    C_NOT_RUN,
    C_WALK,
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
from comanwalk.gait.parameters import LATERAL_SWAY, STEP_SIZE
from comanwalk.outcome.criteria import OUTCOMES, STABLE_OUTCOMES
from comanwalk.runs.store import Run
from comanwalk.search.clusters import cluster_rows

__all__ = [
    "DRAW_ORDER",
    "LABEL_BAND_PT",
    "LABEL_FONTSIZE",
    "MAX_DRAWN_CLUSTERS",
    "MIN_HULL_CLUSTER",
    "cluster_boxes",
    "plot_reward_landscape",
]

#: The reward landscape draws the hulls of at most this many clusters (the largest).
MAX_DRAWN_CLUSTERS = 12
#: Clusters of fewer stable trials are isolated gaits: ringed, not drawn as labelled hulls.
MIN_HULL_CLUSTER = 3
#: The order the outcomes' markers are drawn in: :data:`~comanwalk.outcome.criteria.OUTCOMES`
#: backwards, so that the walks come last, on top of everything.
DRAW_ORDER = tuple(reversed(OUTCOMES))
#: Size of the cluster labels [pt].
LABEL_FONTSIZE = 8.5
#: Height of the band above the axes where a label goes when the axes have no room [pt].
LABEL_BAND_PT = 18.0
_LABEL_PAD = 0.15  # white box round a label's text [fraction of the font size]
_LEADER_PT = 4.0  # a label whose box is farther than this from its vertex gets a leader [pt]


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
        if key == "walk":
            kw = {"mfc": grey, "mec": C_WALK, "mew": 1.6, "ms": 8}
        elif key in _COLOURED:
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


def _label_hulls(ax, panel: Panel) -> None:
    """Write the label of each drawn cluster (the largest first) at the free place nearest
    its largest part's highest vertex (module docstring); when the axes have no room, in the
    band of :data:`LABEL_BAND_PT` above them (the title then moves up to clear it). A label
    that found no free place is said in the panel notes."""
    markers = lab.markers_pt(ax)
    pts_per_px = 72.0 / ax.figure.dpi
    placed: list[tuple[float, float, float, float]] = []
    top_pt = ax.bbox.y1 * pts_per_px
    style = {
        "fontsize": LABEL_FONTSIZE,
        "ha": "center",
        "va": "center",
        "zorder": 6,
        "annotation_clip": False,
        "bbox": {"boxstyle": f"round,pad={_LABEL_PAD}", "fc": "white", "ec": "none", "alpha": 0.8},
    }
    for box in sorted(panel.drawn_boxes, key=lambda b: (-b.size, b.label)):
        hull = box.hulls[0]
        top = hull[np.lexsort((hull[:, 0], -hull[:, 1]))[0]]  # highest vertex, leftmost on ties
        xy = (float(top[0]), float(top[1]))
        anchor = ax.transData.transform(top.reshape(1, 2))[0] * pts_per_px
        w, h, cx, cy = lab.drawn_extent_pt(ax, xy, box.text, **style)
        (dx, dy), where, free = lab.free_place(
            ax, anchor, (w, h), markers, placed, band_pt=LABEL_BAND_PT
        )
        placed.append(where)
        gap = np.hypot(
            max(0.0, where[0] - anchor[0], anchor[0] - where[2]),
            max(0.0, where[1] - anchor[1], anchor[1] - where[3]),
        )
        leader = {"arrowstyle": "-", "color": C_CLUSTER, "linewidth": 0.6}
        ax.annotate(
            box.text,
            xy,
            xytext=(dx - cx, dy - cy),
            textcoords="offset points",
            arrowprops={**leader, "shrinkA": 0.0, "shrinkB": 0.0} if gap > _LEADER_PT else None,
            **style,
        )
        if not free:
            panel.notes.append(
                f"label {box.text} found no place free of markers within "
                f"{lab.REACH_PT:g} pt of its hull"
            )
    if placed and max(b[3] for b in placed) > top_pt:  # a label in the band: clear the title
        # The pad is to the title's baseline: its descent (a quarter of its size) below that.
        pad = LABEL_BAND_PT + 0.3 * ax.title.get_fontsize() + 1.0
        ax.set_title(ax.get_title(), fontsize=ax.title.get_fontsize(), pad=pad)


def _outcome_style(key: str, reward: np.ndarray, norm: Normalize) -> dict:
    """Scatter keywords of one outcome's trials: the trials that stood coloured by reward."""
    if key == "walk":  # on top of every marker and hull, larger, edged in its own colour
        return {
            "c": reward,
            "cmap": CMAP,
            "norm": norm,
            "s": 64,
            "edgecolors": C_WALK,
            "linewidths": 1.6,
            "zorder": 5.5,
        }
    if key in _COLOURED:
        return {
            "c": reward,
            "cmap": CMAP,
            "norm": norm,
            "s": 30,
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
    """One series per outcome, in :data:`DRAW_ORDER` (the walks last), then the best trial;
    returns a non-empty coloured scatter (the colour bar's mappable) or ``None``."""
    mappable = None
    for key in DRAW_ORDER:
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
            zorder=5.7,  # above the walks (it is open: the marker it rings shows)
            clip_on=False,
        )
    return mappable


def _draw_clusters(ax, panel: Panel, run: RunData) -> None:
    """The hulls of the :data:`MAX_DRAWN_CLUSTERS` largest clusters of ``panel.boxes``
    (``panel.drawn_boxes``) and rings round the members of the isolated gaits (the labels
    come once the axes are final: :func:`_label_hulls`)."""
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
        zorder=5.6,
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
    members of the clusters of fewer than :data:`MIN_HULL_CLUSTER` trials). The outcomes are
    drawn in :data:`DRAW_ORDER`, the walks last and above the hulls, larger and edged in
    :data:`~comanwalk.figures.kit.C_WALK` (``Series.zorder``, ``size``, ``edgecolors``). The
    legend lists each outcome present with its count.

    ``Panel.boxes`` holds every cluster of the stable trials (:class:`Box`); the clusters of
    at least :data:`MIN_HULL_CLUSTER` trials are drawn (the :data:`MAX_DRAWN_CLUSTERS`
    largest, ``Panel.drawn_boxes``) as the dashed convex hulls of their members, split where
    a physical fall lies inside (module docstring), and labelled ``Ck (n)`` where the label
    covers no marker (placed when the axes are final: a caller's layout that moves the axes
    afterwards moves the markers from under the labels' computed places). With extra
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
        ax.set_xlabel(STEP_SIZE.label)
        ax.set_ylabel(LATERAL_SWAY.label)
        title = f"Reward in the gait parameter space (Fig. 8/10) \u2014 {run.title_suffix()}"
        if run.extra:
            title += "\n(projected on step \u00d7 sway; clusters found in all dimensions)"
        ax.set_title(title, fontsize=10.5)
        _legend_below(ax, -0.11, _landscape_legend(panel))
        _label_hulls(ax, panel)
        if not run.stable.any():
            panel.notes.append("no stable trial: no cluster")
        finish_panel(ax, panel)
        path = save_figure(fig, out)
    return FigureData("reward_landscape", title, path, {"main": panel}, fig)
