"""The plotting kit every comanwalk figure is drawn with: one style, the outcome markers, a
record of what was drawn (so tests read a figure's numbers back), and figure creation that
never touches pyplot's global state or the matplotlib backend.

:func:`new_figure` makes a figure on its own (a :class:`matplotlib.figure.Figure`, drawn
off-screen by the Agg canvas when saved) or draws into an axes the caller gives (``ax=``,
e.g. from a notebook's ``plt.subplots()``); nothing is written unless the caller asks
(:func:`save_figure`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure

from comanwalk.outcome.criteria import OUTCOMES, WORDS

#: Output formats :func:`plot_run` writes.
FORMATS = ("png", "svg", "pdf")

#: The one style of every comanwalk figure (also used by :mod:`comanwalk.figures.snapshots`).
STYLE: dict = {
    "figure.dpi": 100,
    "savefig.dpi": 150,
    "savefig.bbox": "tight",
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 8.5,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.6,
    "image.cmap": "viridis",
}

# Colours and markers shared by the figures.
C_STABLE = "#1f77b4"
C_FALLEN = "#d62728"
C_BEST = "#2ca02c"
C_REF = "#444444"
C_CLUSTER = "black"
C_INFEASIBLE = "#a8a8a8"
C_NOT_RUN = "#555555"
#: The edge of a walking gait's marker in the run figures: a colour no other outcome uses and
#: the reward colour map (viridis) does not hold, so the walks stand out among the creeps.
C_WALK = "#e7298a"
CMAP = "viridis"
M_STABLE = "o"
M_FALLEN = "x"
M_BEST = "*"
M_INFEASIBLE = "D"
M_NOT_RUN = "+"

#: The marker of each outcome of :data:`comanwalk.outcome.criteria.OUTCOMES` in the run figures
#: (one each, all different). The reward landscape colours the outcomes of a trial that stood
#: by its reward.
OUTCOME_MARKERS: dict[str, str] = {
    "walk": "o",
    "creep": "s",
    "shuffle": "^",
    "stand": "p",
    "fall": M_FALLEN,
    "infeasible": M_INFEASIBLE,
    "failed": M_NOT_RUN,
    "timeout": "1",
}
assert tuple(OUTCOME_MARKERS) == OUTCOMES, "one marker per outcome, in the outcomes' order"
#: Marker and legend words (:data:`comanwalk.outcome.criteria.WORDS`) of each outcome.
OUTCOME_STYLE: dict[str, tuple[str, str]] = {
    o: (OUTCOME_MARKERS[o], WORDS[o].legend) for o in OUTCOMES
}

# --------------------------------------------------------------------------------------------
# What was drawn
# --------------------------------------------------------------------------------------------


@dataclass
class Series:
    """One drawn data series, read back from its matplotlib artist.

    Attributes:
        x, y: the plotted coordinates (for scatters, the offsets).
        label: legend label ("" when not in the legend).
        kind: ``"scatter"`` or ``"line"``.
        marker: matplotlib marker (``None`` for a plain line).
        c: colour values of a colour-mapped scatter (the rewards), else ``None``.
        ids: trial numbers of the points (run figures), else ``None``.
        zorder: the artist's drawing order (a larger one is drawn over a smaller one).
        size: the largest marker size of a scatter [pt²] (``None`` for a line).
        edgecolors: the markers' edge colours of a scatter, as ``#rrggbb`` (one for all
            the points, or one each; ``()`` when none is drawn or for a line).
    """

    x: np.ndarray
    y: np.ndarray
    label: str
    kind: str
    marker: str | None = None
    c: np.ndarray | None = None
    ids: np.ndarray | None = None
    zorder: float = 0.0
    size: float | None = None
    edgecolors: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(np.asarray(self.x).size)


@dataclass
class Box:
    """A cluster of stable trials in the reward landscape.

    Attributes:
        label: the cluster's label (0 = best cluster), as :func:`find_clusters` and
            ``comanwalk report`` number it.
        lows, highs: smallest / largest member (step size, sway) [m].
        x0, x1, y0, y1: the members' range padded by 1 % of the gait box [m] (a bounding box;
            what is drawn is :attr:`hulls`).
        size: number of members; members: their trial numbers.
        best_trial, best_reward: the cluster's best member.
        text: the drawn label (``""`` for an isolated gait: no label).
        isolated: fewer than :data:`MIN_HULL_CLUSTER` members: drawn as rings around the
            members, not as a labelled hull.
        hulls: the drawn outlines, one (k, 2) array of (step size, sway) vertices [m] per part,
            counter-clockwise in range-normalised coordinates: the convex hull of the part's
            members widened by up to 1.6 % of the gait box, never as far as a fall (empty for
            an isolated gait).
        parts: the members of each hull, trial numbers (one part unless the hull was split).
        falls_inside: physical falls (outcome ``fall``) inside the hull of all the members
            in the step × sway plane, the reason for a split; ``()`` for a clean hull.
    """

    label: int
    lows: tuple[float, float]
    highs: tuple[float, float]
    x0: float
    x1: float
    y0: float
    y1: float
    size: int
    members: tuple[int, ...]
    best_trial: int | None
    best_reward: float | None
    text: str
    isolated: bool = False
    hulls: tuple[np.ndarray, ...] = ()
    parts: tuple[tuple[int, ...], ...] = ()
    falls_inside: tuple[int, ...] = ()


@dataclass
class Panel:
    """One axes of a figure."""

    title: str = ""
    xlabel: str = ""
    ylabel: str = ""
    xlim: tuple[float, float] = (0.0, 1.0)
    ylim: tuple[float, float] = (0.0, 1.0)
    series: dict[str, Series] = field(default_factory=dict)
    hlines: dict[str, float] = field(default_factory=dict)
    spans: list[tuple[float, float]] = field(default_factory=list)
    boxes: list[Box] = field(default_factory=list)
    drawn_boxes: list[Box] = field(default_factory=list)  # hulls drawn (at most 12)
    clim: tuple[float, float] | None = None
    colorbar_label: str | None = None
    notes: list[str] = field(default_factory=list)


@dataclass
class FigureData:
    """A figure: its file (``None`` if not saved), title and panels (by name), and the
    matplotlib :class:`~matplotlib.figure.Figure` drawn (``None`` if the maker kept none)."""

    name: str
    title: str
    path: Path | None
    panels: dict[str, Panel]
    figure: Figure | None = field(default=None, repr=False, compare=False)

    @property
    def panel(self) -> Panel:
        """The first (for single-axes figures: the only) panel."""
        return next(iter(self.panels.values()))

    @property
    def series(self) -> dict[str, Series]:
        """The series of :attr:`panel`."""
        return self.panel.series


def scatter_series(ax, panel: Panel, key: str, x, y, *, label: str, marker: str, ids=None, **kw):
    """``ax.scatter`` that also records the drawn points as ``panel.series[key]`` (the data
    tests and other commands read back); returns the artist."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    art = ax.scatter(x, y, marker=marker, label=label if x.size else None, **kw)
    off = np.asarray(art.get_offsets(), dtype=float).reshape(-1, 2)
    c = art.get_array()
    sizes = np.asarray(art.get_sizes(), dtype=float)
    edges = np.asarray(art.get_edgecolor(), dtype=float).reshape(-1, 4)
    panel.series[key] = Series(
        x=off[:, 0].copy(),
        y=off[:, 1].copy(),
        label=label,
        kind="scatter",
        marker=marker,
        c=None if c is None else np.asarray(c, dtype=float).copy(),
        ids=None if ids is None else np.asarray(ids).copy(),
        zorder=float(art.get_zorder()),
        size=float(sizes.max()) if sizes.size else None,
        edgecolors=tuple(mpl.colors.to_hex(e) for e in edges if e[3] > 0),
    )
    return art


def line_series(ax, panel: Panel, key: str, x, y, *, label: str, ids=None, **kw):
    """``ax.plot`` that also records the drawn line as ``panel.series[key]``; returns the
    artist."""
    (art,) = ax.plot(np.asarray(x, dtype=float), np.asarray(y, dtype=float), label=label, **kw)
    marker = art.get_marker()
    panel.series[key] = Series(
        x=np.asarray(art.get_xdata(), dtype=float).copy(),
        y=np.asarray(art.get_ydata(), dtype=float).copy(),
        label=label,
        kind="line",
        marker=None if marker in ("None", "none", "", " ", None) else str(marker),
        ids=None if ids is None else np.asarray(ids).copy(),
        zorder=float(art.get_zorder()),
    )
    return art


def _hline(ax, panel: Panel, key: str, y: float, *, label: str, **kw):
    art = ax.axhline(y, label=label, **kw)
    panel.hlines[key] = float(art.get_ydata()[0])
    return art


def finish_panel(ax, panel: Panel) -> None:
    """Copy the axes' title, labels and limits into ``panel`` (after drawing)."""
    panel.title = ax.get_title()
    panel.xlabel = ax.get_xlabel()
    panel.ylabel = ax.get_ylabel()
    panel.xlim = tuple(float(v) for v in ax.get_xlim())
    panel.ylim = tuple(float(v) for v in ax.get_ylim())


def save_figure(fig, out: str | Path | None) -> Path | None:
    """Save ``fig`` to ``out`` (parents created; the format from the suffix); ``None`` for no
    file. Returns the path written."""
    if out is None:
        return None
    from comanwalk.runs.store import write_figure

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_figure(fig, out)


def reward_clim(reward: np.ndarray) -> tuple[float, float]:
    """Colour limits: the smallest and largest reward (widened by ±0.5 if they coincide)."""
    if reward.size == 0:
        return (0.0, 1.0)
    lo, hi = float(reward.min()), float(reward.max())
    return (lo - 0.5, hi + 0.5) if lo == hi else (lo, hi)


def _count_label(words: str, n: int) -> str:
    return f"{words} ({n})"


def _legend_below(ax, y: float, handles=None) -> None:
    """A three-column legend centred under the axes, its top at ``y`` (axes fraction)."""
    kw = {} if handles is None else {"handles": handles}
    ax.legend(
        loc="upper center",
        bbox_to_anchor=(0.5, y),
        ncols=3,
        frameon=False,
        handletextpad=0.3,
        columnspacing=1.2,
        **kw,
    )


def notes_below(ax, notes, top: float, spacing: float, fontsize: float) -> None:
    """Write ``notes`` one per line under the axes, left-aligned, the first with its top at
    ``top`` and each next ``spacing`` lower (axes fractions, negative below the axes)."""
    for k, note in enumerate(notes):
        ax.text(
            0.0,
            top - spacing * k,
            note,
            transform=ax.transAxes,
            ha="left",
            va="top",
            color=C_REF,
            fontsize=fontsize,
        )


def new_figure(ax=None, *, figsize=(6.4, 4.8), nrows: int = 1, ncols: int = 1, **subplots_kw):
    """``(figure, axes)``: the axes ``ax`` and its figure if given, else a new off-screen
    :class:`~matplotlib.figure.Figure` of ``figsize`` [in] in :data:`STYLE` with
    ``nrows × ncols`` axes (one axes object, or an array of them, as ``plt.subplots``)."""
    if ax is not None:
        return ax.figure, ax
    with mpl.rc_context(STYLE):
        fig = Figure(figsize=figsize)
        axes = fig.subplots(nrows, ncols, **subplots_kw)
    return fig, axes


def styled():
    """A context in which matplotlib draws with :data:`STYLE` (wrap the drawing calls)."""
    return mpl.rc_context(STYLE)


__all__ = [
    "Box",
    "CMAP",
    "C_BEST",
    "C_CLUSTER",
    "C_FALLEN",
    "C_INFEASIBLE",
    "C_NOT_RUN",
    "C_REF",
    "C_STABLE",
    "C_WALK",
    "FORMATS",
    "FigureData",
    "M_BEST",
    "M_FALLEN",
    "M_INFEASIBLE",
    "M_NOT_RUN",
    "M_STABLE",
    "OUTCOME_MARKERS",
    "OUTCOME_STYLE",
    "Panel",
    "STYLE",
    "Series",
    "finish_panel",
    "line_series",
    "new_figure",
    "notes_below",
    "reward_clim",
    "save_figure",
    "scatter_series",
    "styled",
]
