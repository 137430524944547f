"""The Pareto figure of ``comanwalk report``: speed error |V − V_d| against cost of transport
of a run's candidate gaits, the non-dominated ones connected
(:func:`comanwalk.analysis.report.build_report` computes them).

Labels. The front of a run tends to bunch up in the lower left corner (many gaits within a
few mm/s of V_d and a fraction of a CoT unit of each other), where trial numbers written at a
fixed offset ran into one another. Every front point keeps its trial number, placed by
:func:`place_labels`: it tries offsets around the point on rings of growing radius and takes
the first where the label's box overlaps no earlier label, no marker and stays inside the
axes; a label pushed off its point gets a thin leader line back to it. The text extents are
measured with matplotlib's text-to-path engine, so the placement does not need a canvas (and
works in a caller's axes). Only the front is labelled: the dominated gaits are never the
answer to "which gait", and their numbers would crowd the front's. A front longer than
:data:`MAX_LABELS` labels its two ends and evenly spaced points in between.

Scale. Every gait right of the front's last point is dominated by it, every gait above its
first point by that one, so the decisions lie in the box the front spans. When a few
dominated outliers (a CoT of 60 against a front at 2–5) would squash the front into a strip
(the gaits span more than :data:`ZOOM_WHEN` times the front along an axis), that axis ends
at :data:`ZOOM` front-spans beyond the front, and the gaits past it are drawn as open
triangles on the edge (series ``off_scale``, edged in their outcome's colour), a gait past
both limits in the corner, with a note of how many and how far. Every gait is drawn once:
inside the axes as a filled marker (series ``gaits``) or on the edge as a triangle, never
as a marker past an axis limit (which the axes would clip away), and the notes count each
off-scale gait once (top edge, right edge or corner).
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.font_manager import FontProperties
from matplotlib.lines import Line2D
from matplotlib.textpath import TextToPath

from comanwalk.figures import kit

if TYPE_CHECKING:
    from comanwalk.analysis.report import Report

__all__ = ["MAX_LABELS", "OUTCOME_COLOURS", "ZOOM", "ZOOM_WHEN", "place_labels", "plot_pareto"]

#: Most front points labelled with their trial number.
MAX_LABELS = 24
#: Characters per line of the notes under the axes (longer notes are wrapped).
NOTE_WIDTH = 110
#: An axis is cut when its gaits span more than this many times the front's span ...
ZOOM_WHEN = 2.5
#: ... and then shows this many front spans beyond the front's far end (module docstring).
ZOOM = 0.75
#: Fill colour of each stable outcome's candidates.
OUTCOME_COLOURS = {
    "walk": kit.C_STABLE,
    "creep": "#ff7f0e",
    "shuffle": "#9467bd",
    "stand": "#8c564b",
}
_LABEL_FONTSIZE = 8.0  # [pt]
_MARKER_RADIUS_PT = 3.6  # clearance kept around every drawn marker [pt]
_PAD_PT = 1.0  # clearance between two labels [pt]
_RADII_PT = (5.0, 9.0, 14.0, 20.0, 27.0, 35.0, 45.0, 58.0, 74.0)
_ANGLES_DEG = (45, 0, 90, -45, 135, 180, -90, -135, 22, 68, 112, 158, -22, -68, -112, -158)


def _text_size_pt(text: str, fontsize: float) -> tuple[float, float]:
    """Width and height [pt] of ``text`` at ``fontsize`` in the default font."""
    w, h, d = TextToPath().get_text_width_height_descent(
        text, FontProperties(size=fontsize), ismath=False
    )
    return float(w), max(float(h + d), float(fontsize))  # a line's height, as drawn


def _box(x, y, dx, dy, w, h):
    """The label box [pt] for anchor offset (dx, dy) from a point at (x, y): the text sits on
    the side the offset points to (left-aligned to the right, bottom-aligned above, …)."""
    ax_, ay_ = x + dx, y + dy
    x0 = ax_ if dx > 1e-9 else (ax_ - w if dx < -1e-9 else ax_ - w / 2)
    y0 = ay_ if dy > 1e-9 else (ay_ - h if dy < -1e-9 else ay_ - h / 2)
    return (x0, y0, x0 + w, y0 + h)


def _overlap(a, b, pad: float) -> bool:
    return not (
        a[2] + pad <= b[0] or b[2] + pad <= a[0] or a[3] + pad <= b[1] or b[3] + pad <= a[1]
    )


def _hits_marker(box, markers: np.ndarray, r: float) -> bool:
    if markers.size == 0:
        return False
    cx = np.clip(markers[:, 0], box[0], box[2])
    cy = np.clip(markers[:, 1], box[1], box[3])
    return bool(np.any((markers[:, 0] - cx) ** 2 + (markers[:, 1] - cy) ** 2 < r * r))


def _which_labels(n: int, most: int) -> np.ndarray:
    """Indices of the front points to label: all, or ``most`` spread evenly (ends kept)."""
    if n <= most:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, most)).astype(int))


def place_labels(ax, x, y, texts, *, obstacles=None, fontsize: float = _LABEL_FONTSIZE):
    """Write ``texts[i]`` beside the data point ``(x[i], y[i])`` of ``ax`` so that no two
    labels overlap and no label covers a marker (module docstring).

    Args:
        ax: the axes, its limits final (the placement is computed in its display geometry).
        x, y: the labelled points [data units]; texts: their labels.
        obstacles: (m, 2) further marker positions [data units] labels must keep off
            (the labelled points always are).
        fontsize: [pt].

    Returns:
        The matplotlib annotations, in the order of ``texts``. A label that found no free
        place (a very crowded axes) takes the place where it overlaps fewest others.
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    pts_per_px = 72.0 / ax.figure.dpi

    def to_pt(xy):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return ax.transData.transform(xy) * pts_per_px

    own = to_pt(np.column_stack([x, y])) if x.size else np.zeros((0, 2))
    others = to_pt(obstacles) if obstacles is not None and len(obstacles) else np.zeros((0, 2))
    markers = np.vstack([own, others])
    frame = ax.bbox.extents * pts_per_px  # (x0, y0, x1, y1) of the axes [pt]
    placed: list[tuple[float, float, float, float]] = []
    arts = []
    for (px, py), xd, yd, text in zip(own, x, y, texts, strict=True):
        w, h = _text_size_pt(str(text), fontsize)
        best, best_cost = None, math.inf
        for r in _RADII_PT:
            for a in _ANGLES_DEG:
                dx, dy = r * math.cos(math.radians(a)), r * math.sin(math.radians(a))
                box = _box(px, py, dx, dy, w, h)
                inside = (
                    box[0] >= frame[0]
                    and box[2] <= frame[2]
                    and box[1] >= frame[1]
                    and box[3] <= frame[3]
                )
                clashes = sum(_overlap(box, b, _PAD_PT) for b in placed)
                clashes += 2 * _hits_marker(box, markers, _MARKER_RADIUS_PT)
                cost = clashes * 1000 + (0 if inside else 500) + r
                if cost < best_cost:
                    best, best_cost = (dx, dy, box), cost
                if cost < 500:  # free and inside: the nearest such place
                    break
            if best_cost < 500:
                break
        dx, dy, box = best
        placed.append(box)
        ha = "left" if dx > 1e-9 else ("right" if dx < -1e-9 else "center")
        va = "bottom" if dy > 1e-9 else ("top" if dy < -1e-9 else "center")
        far = math.hypot(dx, dy) > _RADII_PT[0] + 0.5
        arts.append(
            ax.annotate(
                str(text),
                (xd, yd),
                xytext=(dx, dy),
                textcoords="offset points",
                ha=ha,
                va=va,
                fontsize=fontsize,
                color=kit.C_REF,
                zorder=6,
                arrowprops=(
                    {
                        "arrowstyle": "-",
                        "color": kit.C_REF,
                        "linewidth": 0.5,
                        "shrinkA": 0.0,
                        "shrinkB": 2.5,
                    }
                    if far
                    else None
                ),
            )
        )
    return arts


def _zoom_limit(values: np.ndarray, front: np.ndarray) -> float | None:
    """The upper limit of an axis that leaves out far outliers, or ``None`` to show all."""
    if front.size < 2 or values.size == 0:
        return None
    lo, hi = float(values.min()), float(front.max())
    if not hi > lo:
        return None
    if float(values.max()) - lo <= ZOOM_WHEN * (hi - lo):
        return None
    return hi + ZOOM * (hi - lo)


def _limits(values: np.ndarray, front: np.ndarray, pad: float) -> tuple[float, float]:
    """One axis's limits (module docstring): from the smallest gait, less ``pad`` of the
    span, to the zoomed end (:func:`_zoom_limit`) or to the largest gait plus ``pad``."""
    top = _zoom_limit(values, front)
    lo = float(values.min())
    hi = float(values.max()) if top is None else top
    span = (hi - lo) if hi > lo else max(abs(hi), 1e-3)
    return lo - pad * span, hi + (pad * span if top is None else 0.0)


def _gaits(n: int) -> str:
    return f"{n} gait{'s' if n != 1 else ''}"


def _off_scale_notes(e, c, x1: float, y1: float) -> list[str]:
    """What is drawn on the edges, each off-scale gait counted once: above the top only
    (top edge), beyond the right only (right edge), beyond both (the top right corner)."""
    top, right = c > y1, e > x1
    notes = []
    only_top, only_right, both = top & ~right, right & ~top, top & right
    if only_top.any():
        notes.append(
            f"{_gaits(int(only_top.sum()))} above CoT {y1:.3g} drawn as \u25b3 on the top edge "
            f"(up to {float(c[only_top].max()):.3g}; dominated by the front)"
        )
    if only_right.any():
        notes.append(
            f"{_gaits(int(only_right.sum()))} beyond |V \u2212 V_d| = {x1:.3g} m/s drawn as "
            f"\u25b3 on the right edge (up to {float(e[only_right].max()):.3g} m/s; dominated "
            "by the front)"
        )
    if both.any():
        notes.append(
            f"{_gaits(int(both.sum()))} above CoT {y1:.3g} and beyond |V \u2212 V_d| = "
            f"{x1:.3g} m/s drawn as \u25b3 in the top right corner (up to CoT "
            f"{float(c[both].max()):.3g} and {float(e[both].max()):.3g} m/s; dominated by the "
            "front)"
        )
    return notes


def plot_pareto(
    report: Report,
    out: str | Path | None = None,
    *,
    ax=None,
    filters: list[str] | None = None,
) -> kit.FigureData:
    """Speed error |V − V_d| against cost of transport: every candidate, the front connected
    and labelled with its trial numbers (:func:`place_labels`).

    Series (in the returned :class:`~comanwalk.figures.kit.FigureData`, whose figure is drawn
    into ``ax`` if given, else into a new off-screen figure): ``"gaits"`` (all candidates,
    ids = trial numbers, filled by outcome, :data:`OUTCOME_COLOURS`) and ``"front"`` (the
    non-dominated ones, a line with markers in order of increasing speed error). The notes
    under the axes are ``filters`` (default: the report's own,
    :attr:`~comanwalk.analysis.report.Report.filters`). Written to ``out`` only when given
    (the format from its suffix).
    """
    cand = report.candidates
    front = report.front
    e = cand["speed_error_mps"].to_numpy(dtype=float)
    c = cand["cost_of_transport"].to_numpy(dtype=float)
    ids = cand["trial"].to_numpy()
    oc = cand["outcome"].astype(str).to_numpy()
    front = np.asarray(front, dtype=int)
    what = "walking gaits" if report.criterion == "walking" else "stable gaits"
    colours = np.array([OUTCOME_COLOURS.get(o, kit.C_STABLE) for o in oc], dtype=object)
    with kit.styled():
        fig, ax = kit.new_figure(ax, figsize=(7.5, 4.6))
        panel = kit.Panel()
        kit.line_series(
            ax,
            panel,
            "front",
            e[front],
            c[front],
            label=f"Pareto front ({len(front)}), labelled by trial",
            ids=ids[front],
            color=kit.C_BEST,
            marker="D",
            markersize=6,
            linewidth=1.4,
            zorder=4,
        )
        ax.set_xlabel("speed error |V \u2212 V_d| [m/s]")
        ax.set_ylabel("cost of transport E/(m g d) [\u2013]")
        title = f"Speed error against cost of transport \u2014 {report.title_suffix}"
        ax.set_title(title)
        # The limits first, then each gait drawn once: inside them as a marker, past them as
        # a triangle on the edge.
        x0, x1 = _limits(e, e[front], 0.08)
        y0, y1 = _limits(c, c[front], 0.1)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        off = (e > x1) | (c > y1)
        kit.scatter_series(
            ax,
            panel,
            "gaits",
            e[~off],
            c[~off],
            label=f"{what} ({len(cand)})",
            marker=kit.M_STABLE,
            ids=ids[~off],
            s=24,
            c=list(colours[~off]),
            alpha=0.75,
            zorder=3,
        )
        kit.scatter_series(
            ax,
            panel,
            "off_scale",
            np.minimum(e[off], x1),
            np.minimum(c[off], y1),
            label="",
            marker="^",
            ids=ids[off],
            s=30,
            facecolors="none",
            edgecolors=list(colours[off]) if off.any() else kit.C_REF,
            linewidths=0.9,
            zorder=3,
            clip_on=False,
        )
        scale_notes = _off_scale_notes(e, c, x1, y1)
        corner = int(((e > x1) & (c > y1)).sum())
        if corner > 1:  # their triangles coincide: say how many the one in the corner is
            ax.annotate(
                f"\u00d7{corner}",
                (x1, y1),
                xytext=(5, 3),
                textcoords="offset points",
                fontsize=7,
                color=kit.C_REF,
                annotation_clip=False,
            )
        off = panel.series["off_scale"]
        chosen = front[_which_labels(len(front), MAX_LABELS)]
        obstacles = np.vstack([np.column_stack([e, c]), np.column_stack([off.x, off.y])])
        place_labels(ax, e[chosen], c[chosen], [str(t) for t in ids[chosen]], obstacles=obstacles)
        # The front hugs the lower left, the dominated gaits fill the rest: the legend and the
        # filter notes go outside the axes.
        panel.notes.extend(report.filters if filters is None else filters)
        panel.notes.extend(scale_notes)
        if len(chosen) < len(front):
            panel.notes.append(f"{len(chosen)} of the {len(front)} front gaits labelled")
        lines = [
            line
            for note in panel.notes
            for line in textwrap.wrap(note, NOTE_WIDTH, subsequent_indent="    ")
        ]
        kit.notes_below(ax, lines, top=-0.14, spacing=0.06, fontsize=8)
        handles = [
            Line2D([], [], marker="D", color=kit.C_BEST, markersize=6, linewidth=1.4),
        ]
        labels = [panel.series["front"].label]
        for o, colour in OUTCOME_COLOURS.items():
            n = int((oc == o).sum())
            if n:
                handles.append(
                    Line2D([], [], marker="o", linestyle="none", color=colour, alpha=0.75)
                )
                labels.append(f"{kit.OUTCOME_STYLE[o][1]} ({n})")
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        kit.finish_panel(ax, panel)
        path = kit.save_figure(fig, out)
    return kit.FigureData("pareto", title, path, {"main": panel}, figure=fig)
