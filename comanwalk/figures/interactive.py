"""The interactive plots of ``report.html``: the reward landscape and the achieved speed as
inline SVG, one element per trial, each with a ``<title>`` the browser shows on hover.

Why SVG written here and not a plotting library: the page must open offline and stay one
file, so a library's script would have to be inlined into every page — plotly's bundle is
about 4.6 MB, Bokeh's inline resources about 1 MB — against a few hundred bytes per trial
here. A ``<title>`` tooltip needs no script at all: the page runs no code, works with
scripts disabled and has nothing to break when browsers change. What it gives up is what
the page does not need: zoom, pan, selection.

This module computes every number of a plot (:class:`Plot`): the SVG coordinates of the
frame, ticks, markers, hulls and lines, the colours, the tooltips; the page's template
(``templates/report.html.j2``) only writes them out. Each marker is a ``<path>`` moved to its
place by ``transform="translate(x y)"``, with ``data-trial``; the plot's ``<svg>`` carries
its frame and limits (``data-frame``, ``data-xlim``, ``data-ylim``), so that a script or a
test can map a marker back to the data. The markers, the fill colours (by reward in the
landscape, by outcome in the speed plot) and the drawing order (walks last, on top) are
those of the PNG figures (:mod:`comanwalk.figures.landscape`, :mod:`comanwalk.figures.search`).

:func:`trial_data` is the data of every stored trial the page embeds as JSON: the trial
number, the outcome, θ, the achieved speed and the reward, as the store holds them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import matplotlib as mpl
import numpy as np
from matplotlib.colors import Normalize
from matplotlib.ticker import MaxNLocator

from comanwalk.figures.kit import (
    C_FALLEN,
    C_INFEASIBLE,
    C_NOT_RUN,
    C_REF,
    C_WALK,
    CMAP,
    OUTCOME_STYLE,
    Panel,
)
from comanwalk.figures.landscape import DRAW_ORDER
from comanwalk.figures.report import OUTCOME_COLOURS
from comanwalk.figures.rundata import RunData
from comanwalk.gait.parameters import LATERAL_SWAY, STEP_SIZE
from comanwalk.outcome.criteria import STABLE_OUTCOMES, outcomes
from comanwalk.runs.progress import summary_number

__all__ = ["DATA_COLUMNS", "Mark", "Plot", "landscape_plot", "speed_plot", "trial_data"]

#: The columns of :func:`trial_data`, before the extra searched parameters.
DATA_COLUMNS = ("trial", "outcome", STEP_SIZE.name, LATERAL_SWAY.name, "speed_mps", "reward")

# The plot's canvas [SVG user units, drawn 1:1 as CSS px at full width].
_WIDTH = 640.0
_FRAME_TOP = 12.0
_FRAME_LEFT = 62.0
_FRAME_BOTTOM = 46.0  # ticks and the x label under the frame
_LEGEND_ROW = 17.0  # height of a legend row under the x label
_COLORBAR = 78.0  # room right of the frame for the colour bar and its ticks
_RIGHT = 14.0
_PLOT_HEIGHT = 360.0  # the frame's height
_R = 4.2  # a marker's half size [SVG units]
_R_WALK = 5.6
_STOOD = frozenset(STABLE_OUTCOMES)


@dataclass(frozen=True)
class Mark:
    """One trial's marker: its trial and outcome, the data it stands for (``x``, ``y`` in the
    plot's units), its place (``sx``, ``sy`` [SVG units]), its shape (``d``, a path about the
    origin), fill, stroke and stroke width, and the tooltip (``tip``, lines joined by
    newlines)."""

    trial: int
    outcome: str
    x: float
    y: float
    sx: float
    sy: float
    d: str
    fill: str
    stroke: str
    width: float
    tip: str

    @property
    def transform(self) -> str:
        return f"translate({self.sx:.2f} {self.sy:.2f})"


@dataclass
class Plot:
    """An interactive plot as the template draws it (all coordinates in SVG units, y down).

    Attributes:
        name: the figure it stands for (``reward_landscape``, ``speed_vs_step``).
        title: its title (the ``aria-label``); caption: what it shows, for the page.
        width, height: the canvas; frame: (left, top, width, height) of the axes.
        xlim, ylim: the data limits of the frame (plot units); xlabel, ylabel.
        xticks, yticks: (position, text) of each tick.
        marks: the trials, in drawing order (the walks last).
        hulls: the clusters' outlines, dicts of ``d`` (an SVG path) and ``tip``.
        hlines: horizontal reference lines, dicts of ``y``, ``x0``, ``x1``, ``label``.
        legend: dicts of ``x``, ``y``, ``d``, ``fill``, ``stroke``, ``width``, ``dash`` (a
            stroke-dasharray or ``""``), ``label``.
        colorbar: dict of ``x``, ``y``, ``w``, ``h``, ``stops`` [(offset %, colour)],
            ``ticks`` [(y, text)] and ``tick_x``, ``label`` at (``label_x``, ``label_y``),
            ``id``; or ``None``.
        axes: where the template writes the frame's parts: ``left``, ``top``, ``right``,
            ``bottom`` of the frame, ``tick_x`` (right end of the y tick texts),
            ``tick_y`` (baseline of the x tick texts), ``xlabel_x``, ``xlabel_y``,
            ``ylabel_x``, ``ylabel_y`` (the axis labels' centres).
    """

    name: str
    title: str
    caption: str
    width: float
    height: float
    frame: tuple[float, float, float, float]
    xlim: tuple[float, float]
    ylim: tuple[float, float]
    xlabel: str
    ylabel: str
    xticks: list[tuple[float, str]] = field(default_factory=list)
    yticks: list[tuple[float, str]] = field(default_factory=list)
    marks: list[Mark] = field(default_factory=list)
    hulls: list[dict] = field(default_factory=list)
    hlines: list[dict] = field(default_factory=list)
    legend: list[dict] = field(default_factory=list)
    colorbar: dict | None = None
    axes: dict = field(default_factory=dict)

    def to_x(self, x) -> np.ndarray:
        """SVG x of data x."""
        left, _, w, _ = self.frame
        x0, x1 = self.xlim
        return left + (np.asarray(x, dtype=float) - x0) / (x1 - x0) * w

    def to_y(self, y) -> np.ndarray:
        """SVG y of data y (down the canvas)."""
        _, top, _, h = self.frame
        y0, y1 = self.ylim
        return top + (1.0 - (np.asarray(y, dtype=float) - y0) / (y1 - y0)) * h

    @property
    def groups(self) -> list[dict]:
        """:attr:`marks` in runs of one outcome (drawn as one ``<g>`` each, which holds their
        stroke): dicts of ``outcome``, ``stroke``, ``width``, ``marks``."""
        out: list[dict] = []
        for m in self.marks:
            if not out or (out[-1]["outcome"], out[-1]["stroke"], out[-1]["width"]) != (
                m.outcome,
                m.stroke,
                m.width,
            ):
                out.append(
                    {"outcome": m.outcome, "stroke": m.stroke, "width": m.width, "marks": []}
                )
            out[-1]["marks"].append(m)
        return out

    @property
    def data_frame(self) -> str:
        return ",".join(f"{v:g}" for v in self.frame)

    @property
    def data_xlim(self) -> str:
        return ",".join(repr(float(v)) for v in self.xlim)

    @property
    def data_ylim(self) -> str:
        return ",".join(repr(float(v)) for v in self.ylim)


# --------------------------------------------------------------------------------------------
# Shapes
# --------------------------------------------------------------------------------------------


def _f(v: float) -> str:
    return f"{v:.2f}".rstrip("0").rstrip(".")


def _shape(marker: str, r: float) -> tuple[str, bool]:
    """The SVG path of a matplotlib marker code about the origin, of half size ``r``, and
    whether it is filled (``False``: an outline of strokes, as ×, +)."""
    if marker == "s":
        return f"M{_f(-r)} {_f(-r)}h{_f(2 * r)}v{_f(2 * r)}h{_f(-2 * r)}z", True
    if marker == "^":
        h = 1.15 * r
        return f"M0 {_f(-h)}L{_f(h)} {_f(0.8 * h)}H{_f(-h)}z", True
    if marker == "p":
        pts = [
            (r * 1.1 * math.sin(2 * math.pi * k / 5), -r * 1.1 * math.cos(2 * math.pi * k / 5))
            for k in range(5)
        ]
        return "M" + "L".join(f"{_f(x)} {_f(y)}" for x, y in pts) + "z", True
    if marker == "x":
        return f"M{_f(-r)} {_f(-r)}L{_f(r)} {_f(r)}M{_f(r)} {_f(-r)}L{_f(-r)} {_f(r)}", False
    if marker == "+":
        return f"M{_f(-r)} 0H{_f(r)}M0 {_f(-r)}V{_f(r)}", False
    if marker == "D":
        return f"M0 {_f(-r)}L{_f(r)} 0L0 {_f(r)}L{_f(-r)} 0z", True
    if marker == "1":  # a tri-star
        pts = [(r * math.sin(a), r * math.cos(a)) for a in (0.0, 2.094, -2.094)]
        return "".join(f"M0 0L{_f(x)} {_f(y)}" for x, y in pts), False
    # "o" and anything else: a circle
    return (
        f"M{_f(-r)} 0a{_f(r)} {_f(r)} 0 1 0 {_f(2 * r)} 0a{_f(r)} {_f(r)} 0 1 0 {_f(-2 * r)} 0z",
        True,
    )


def _style(key: str, fill: str | None) -> tuple[str, str, str, float]:
    """(path, fill, stroke, stroke width) of a marker of outcome ``key``; ``fill`` is the
    colour of a trial that stood (its reward's or its outcome's)."""
    marker = OUTCOME_STYLE.get(key, ("o", key))[0]
    r = _R_WALK if key == "walk" else _R
    d, filled = _shape(marker, r)
    if key in _STOOD:
        stroke, width = (C_WALK, 1.6) if key == "walk" else ("#000000", 0.5)
        return d, fill or OUTCOME_COLOURS.get(key, C_REF), stroke, width
    if key == "fall":
        return d, "none", C_FALLEN, 1.4
    if key == "infeasible":
        d, _ = _shape(marker, 0.8 * _R)
        return d, "none", C_INFEASIBLE, 1.0
    colour = C_NOT_RUN
    return d, (colour if filled else "none"), colour, 1.3


def _num(v: float, digits: int) -> str:
    return "\u2013" if not math.isfinite(v) else summary_number(v, f".{digits}f")


def _mark(run: RunData, i: int, key: str, y, sx, sy, fill, cluster: dict[int, str]) -> Mark:
    """The marker of row ``i`` (outcome ``key``): its data x = step size [m] and y = ``y[i]``,
    its place (``sx[i]``, ``sy[i]``) in the plot, its shape and colours, its tooltip."""
    d, fill, stroke, width = _style(key, fill)
    return Mark(int(run.trial[i]), key, float(run.step[i]), float(y[i]), float(sx[i]),
                float(sy[i]), d, fill, stroke, width, _tip(run, i, cluster))  # fmt: skip


def _tip(run: RunData, i: int, cluster: dict[int, str]) -> str:
    """The tooltip of row ``i``: trial and outcome, θ (step size L, sway A [m], then the
    extra searched parameters), V [m/s], reward R [points] (and the cluster)."""
    t = int(run.trial[i])
    theta = [f"L = {_num(run.step[i], 4)} m", f"A = {_num(run.sway[i], 4)} m"]
    theta += [f"{name} = {_num(float(v[i]), 4)}" for name, v in run.extra.items()]
    lines = [
        f"trial {t}: {run.outcome[i]}",
        "\u03b8: " + ", ".join(theta),
        f"V = {_num(run.speed[i], 4)} m/s",
        f"R = {_num(run.reward[i], 1)} points",
    ]
    if t in cluster:
        lines.append(f"cluster {cluster[t]}")
    return "\n".join(lines)


def _decimals(ticks: np.ndarray) -> int:
    if ticks.size < 2:
        return 2
    step = float(np.min(np.diff(ticks)))
    return max(0, -math.floor(math.log10(step) + 1e-9)) if step > 0 else 2


def _ticks(lo: float, hi: float, n: int = 6) -> tuple[np.ndarray, list[str]]:
    vals = MaxNLocator(n, steps=[1, 2, 5, 10]).tick_values(lo, hi)
    span = hi - lo
    vals = vals[(vals >= lo - 1e-9 * span) & (vals <= hi + 1e-9 * span)]
    k = _decimals(vals)
    return vals, [f"{v:.{k}f}" for v in vals]


def _frame_plot(name, title, caption, xlim, ylim, xlabel, ylabel, *, colorbar: bool, rows: int):
    right = _RIGHT + (_COLORBAR if colorbar else 0.0)
    w = _WIDTH - _FRAME_LEFT - right
    height = _FRAME_TOP + _PLOT_HEIGHT + _FRAME_BOTTOM + rows * _LEGEND_ROW + 6.0
    p = Plot(
        name=name,
        title=title,
        caption=caption,
        width=_WIDTH,
        height=height,
        frame=(_FRAME_LEFT, _FRAME_TOP, w, _PLOT_HEIGHT),
        xlim=(float(xlim[0]), float(xlim[1])),
        ylim=(float(ylim[0]), float(ylim[1])),
        xlabel=xlabel,
        ylabel=ylabel,
    )
    left, top, w, h = p.frame
    p.axes = {
        "left": left,
        "top": top,
        "right": left + w,
        "bottom": top + h,
        "tick_x": left - 5.0,
        "tick_y": top + h + 15.0,
        "xlabel_x": left + w / 2,
        "xlabel_y": top + h + 34.0,
        "ylabel_x": 14.0,
        "ylabel_y": top + h / 2,
    }
    xs, xt = _ticks(*p.xlim, 8)
    ys, yt = _ticks(*p.ylim, 6)
    p.xticks = [(float(v), s) for v, s in zip(p.to_x(xs), xt, strict=True)]
    p.yticks = [(float(v), s) for v, s in zip(p.to_y(ys), yt, strict=True)]
    return p


def _legend(p: Plot, items: list[tuple[str, str, str, float, str]]) -> None:
    """Lay the legend ``items`` (path, fill, stroke, width, label; a path starting ``M-8``
    is a dashed line) out in rows of three under the x label."""
    _, top, _, h = p.frame
    y0 = top + h + _FRAME_BOTTOM + 4.0
    col = (p.width - 2 * 8.0) / 3
    for k, (d, fill, stroke, width, label) in enumerate(items):
        p.legend.append(
            {
                "x": round(8.0 + 8.0 + (k % 3) * col, 2),
                "y": round(y0 + (k // 3) * _LEGEND_ROW, 2),
                "d": d,
                "fill": fill,
                "stroke": stroke,
                "width": width,
                "dash": "4 2" if d.startswith("M-8") else "",
                "label": label,
            }
        )


def _legend_rows(n: int) -> int:
    return max(1, math.ceil(n / 3))


# --------------------------------------------------------------------------------------------
# The plots
# --------------------------------------------------------------------------------------------


def landscape_plot(run: RunData, panel: Panel) -> Plot:
    """The reward landscape as an interactive plot: every plotted trial at its θ, shaped by
    outcome, the trials that stood filled by their reward (``panel.clim``, the colour bar),
    the cluster hulls ``panel.drawn_boxes`` dashed (hover one: its label and size), the
    walks drawn last. ``panel`` is the landscape figure's
    (:func:`comanwalk.figures.landscape.plot_reward_landscape`)."""
    counts = {k: int((run.outcome == k).sum()) for k in DRAW_ORDER}
    present = [k for k in reversed(DRAW_ORDER) if counts[k]]
    cbar = panel.clim is not None
    p = _frame_plot(
        "reward_landscape",
        f"Reward in the gait parameter space \u2014 {run.title_suffix()}",
        "Every trial at its θ, shaped by outcome, the trials that stood coloured by reward; "
        "the dashed outlines are the clusters of stable gaits, the walks are ringed in "
        "magenta and drawn on top. Hover a marker for its trial, θ, V, outcome and reward.",
        run.step_bounds,
        run.sway_bounds,
        STEP_SIZE.label,
        LATERAL_SWAY.label,
        colorbar=cbar,
        rows=_legend_rows(len(present)),
    )
    norm = Normalize(*panel.clim) if cbar else None
    cmap = mpl.colormaps[CMAP]
    cluster = {t: f"C{b.label}" for b in panel.boxes for t in b.members}
    sx, sy = p.to_x(run.step), p.to_y(run.sway)
    for key in DRAW_ORDER:
        for i in np.flatnonzero(run.outcome == key):
            fill = None
            if key in _STOOD and norm is not None:
                fill = mpl.colors.to_hex(cmap(norm(float(run.reward[i]))))
            p.marks.append(_mark(run, i, key, run.sway, sx, sy, fill, cluster))
    for box in panel.drawn_boxes:
        for part, hull in zip(box.parts, box.hulls, strict=True):
            xs, ys = p.to_x(hull[:, 0]), p.to_y(hull[:, 1])
            d = "M" + "L".join(f"{x:.1f} {y:.1f}" for x, y in zip(xs, ys, strict=True)) + "z"
            p.hulls.append(
                {
                    "d": d,
                    "tip": f"cluster C{box.label}: {box.size} stable trials ({len(part)} here)",
                }
            )
    grey = "#777777"
    items = []
    for key in present:
        d, fill, stroke, width = _style(key, grey if key in _STOOD else None)
        items.append((d, fill, stroke, width, f"{OUTCOME_STYLE[key][1]} ({counts[key]})"))
    _legend(p, items)
    if cbar:
        left, top, w, h = p.frame
        lo, hi = panel.clim
        vals, texts = _ticks(lo, hi, 8)
        stops = [(round(100.0 * k / 10, 1), mpl.colors.to_hex(cmap(k / 10))) for k in range(11)]
        x = left + w + 14.0
        p.colorbar = {
            "id": "cbar-" + p.name,
            "x": x,
            "y": top,
            "w": 12.0,
            "h": h,
            "tick_x": x + 16.0,
            "label_x": p.width - 8.0,
            "label_y": top + h / 2,
            "stops": stops,
            "ticks": [
                (round(top + (1.0 - (v - lo) / (hi - lo)) * h, 2), s)
                for v, s in zip(vals, texts, strict=True)
            ],
            "label": "reward R(θ) [points]",
        }
    return p


def speed_plot(run: RunData, panel: Panel) -> Plot:
    """Achieved speed V against step size L of the stable trials as an interactive plot,
    filled by outcome, the walks drawn last, V_d dashed; the limits those of the speed
    figure's ``panel`` (:func:`comanwalk.figures.search.plot_speed_vs_step`)."""
    sel = np.isin(run.outcome, STABLE_OUTCOMES) & np.isfinite(run.speed)
    order = [k for k in DRAW_ORDER if k in _STOOD]
    counts = {k: int((sel & (run.outcome == k)).sum()) for k in order}
    present = [k for k in reversed(order) if counts[k]]
    hl = "desired_speed" in panel.hlines
    p = _frame_plot(
        "speed_vs_step",
        f"Achieved speed of the stable trials \u2014 {run.title_suffix()}",
        "The stable trials' achieved speed V against step size L, by outcome, the walks ringed "
        "in magenta and drawn on top; the dashed line is V_d. Hover a marker for its trial, "
        "θ, V, outcome and reward.",
        panel.xlim,
        panel.ylim,
        STEP_SIZE.label,
        "achieved speed V [m/s]",
        colorbar=False,
        rows=_legend_rows(len(present) + hl),
    )
    sx, sy = p.to_x(run.step), p.to_y(run.speed)
    for key in order:
        for i in np.flatnonzero(sel & (run.outcome == key)):
            p.marks.append(_mark(run, i, key, run.speed, sx, sy, None, {}))
    items = []
    for key in present:
        d, fill, stroke, width = _style(key, None)
        items.append((d, fill, stroke, width, f"{OUTCOME_STYLE[key][1]} ({counts[key]})"))
    if hl:
        vd = panel.hlines["desired_speed"]
        left, _, w, _ = p.frame
        label = f"desired speed V_d = {vd:g} m/s"
        p.hlines.append(
            {"y": round(float(p.to_y(vd)), 2), "x0": left, "x1": left + w, "label": label}
        )
        items.append(("M-8 0H8", "none", C_REF, 1.2, label))
    _legend(p, items)
    return p


def trial_data(trials, extra_names=()) -> dict:
    """Every stored trial as the page embeds it (JSON): ``columns`` (:data:`DATA_COLUMNS`,
    then the extra searched parameters) and ``rows``, one list per trial in the store's
    order, numbers at full precision, ``null`` for a value that is not finite."""
    cols = [*DATA_COLUMNS[:4], *extra_names, *DATA_COLUMNS[4:]]
    oc = outcomes(trials)

    def value(v):
        if isinstance(v, bool | np.bool_):
            return bool(v)
        if isinstance(v, int | np.integer):
            return int(v)
        try:
            f = float(v)
        except (TypeError, ValueError):
            return None
        return f if math.isfinite(f) else None

    rows = []
    for k, rec in enumerate(trials.to_dict("records")):
        row = []
        for c in cols:
            if c == "outcome":
                row.append(str(oc[k]))
            elif c == "trial":
                row.append(int(rec[c]))
            else:
                row.append(value(rec.get(c)))
        rows.append(row)
    return {"columns": cols, "rows": rows}
