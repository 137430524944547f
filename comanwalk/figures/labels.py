"""Labels that keep off the markers of an axes: the cluster labels of the reward landscape
(:mod:`comanwalk.figures.landscape`).

Everything is measured in display points [pt] of the axes as it stands (its limits and its
place in the figure final), so the result does not depend on the resolution the figure is
saved at, and no canvas is needed: a text's extent comes from matplotlib's text-to-path
engine (:func:`text_size_pt`) or, with its background box, from a scratch Agg renderer
(:func:`drawn_extent_pt`), a marker's from its path and size (:func:`markers_pt`).

:func:`free_place` looks, on a grid of :data:`GRID_PT` around an anchor, for the place of a
label box nearest to the anchor that stays inside the axes, covers no marker (a disc round
each marker's centre, its radius the marker's own plus :data:`CLEARANCE_PT`) and overlaps no
label placed before. Fine steps matter: a dense 20 × 20 grid of trials leaves bands of about
11 pt between its rows of markers, and a label of 8.5 pt text fits only where it is put
within a point or two.
"""

from __future__ import annotations

import numpy as np
from matplotlib.collections import PathCollection
from matplotlib.font_manager import FontProperties
from matplotlib.textpath import TextToPath

__all__ = [
    "CLEARANCE_PT",
    "GRID_PT",
    "LABEL_GAP_PT",
    "REACH_PT",
    "drawn_extent_pt",
    "free_place",
    "markers_pt",
    "text_size_pt",
]

#: Distance kept between a label box and a marker's outline [pt].
CLEARANCE_PT = 1.0
#: Distance kept between two label boxes [pt].
LABEL_GAP_PT = 1.0
#: Spacing of the candidate places of a label's centre [pt].
GRID_PT = 1.0
#: How far from its anchor a label's centre may be put [pt].
REACH_PT = 90.0


def drawn_extent_pt(ax, xy, text: str, **kw) -> tuple[float, float, float, float]:
    """The box [pt] that ``ax.annotate(text, xy, xytext=(0, 0), textcoords="offset points",
    **kw)`` covers as Agg draws it — its text and the background box of ``bbox=`` — as
    (width, height, cx, cy): the size and the box centre's offset from the annotated point.
    The annotation is drawn on a scratch renderer and removed again (the figure's canvas is
    not touched)."""
    from matplotlib.backends.backend_agg import RendererAgg
    from matplotlib.text import Text
    from matplotlib.transforms import Bbox

    fig = ax.figure
    renderer = RendererAgg(max(1, int(fig.bbox.width)), max(1, int(fig.bbox.height)), fig.dpi)
    a = ax.annotate(text, xy, xytext=(0, 0), textcoords="offset points", **kw)
    try:
        a.draw(renderer)
        boxes = [Text.get_window_extent(a, renderer)]
        if a.get_bbox_patch() is not None:
            boxes.append(a.get_bbox_patch().get_window_extent(renderer))
        box = Bbox.union(boxes)
        x, y = ax.transData.transform(np.asarray(xy, dtype=float).reshape(1, 2))[0]
    finally:
        a.remove()
    k = _pt(ax)
    return (
        box.width * k,
        box.height * k,
        ((box.x0 + box.x1) / 2 - x) * k,
        ((box.y0 + box.y1) / 2 - y) * k,
    )


def text_size_pt(text: str, fontsize: float) -> tuple[float, float]:
    """Width and height [pt] of one line of ``text`` at ``fontsize`` [pt] in the default
    font (the height at least ``fontsize``: a line as drawn)."""
    w, h, d = TextToPath().get_text_width_height_descent(
        text, FontProperties(size=fontsize), ismath=False
    )
    return float(w), max(float(h + d), float(fontsize))


def _pt(ax) -> float:
    """Points per display pixel of the axes' figure."""
    return 72.0 / ax.figure.dpi


def markers_pt(ax) -> tuple[np.ndarray, np.ndarray]:
    """Every scatter marker drawn in ``ax``: its centre (n, 2) and the radius (n,) of the
    disc holding it, outline included, in display points [pt]."""
    centres, radii = [], []
    k = _pt(ax)
    for coll in ax.collections:
        if not isinstance(coll, PathCollection):
            continue
        off = np.asarray(coll.get_offsets(), dtype=float).reshape(-1, 2)
        if off.size == 0 or not coll.get_paths():
            continue
        # A scatter's marker path has unit size; its size s [pt²] scales it by √s.
        reach = max(float(np.max(np.hypot(*p.vertices.T))) for p in coll.get_paths())
        sizes = np.broadcast_to(np.asarray(coll.get_sizes(), dtype=float), (len(off),))
        widths = np.asarray(coll.get_linewidths(), dtype=float).reshape(-1)
        lw = float(widths.max()) if widths.size else 0.0
        centres.append(coll.get_offset_transform().transform(off) * k)
        radii.append(reach * np.sqrt(sizes) + lw / 2)
    if not centres:
        return np.zeros((0, 2)), np.zeros(0)
    return np.vstack(centres), np.concatenate(radii)


def free_place(
    ax,
    anchor_pt,
    size_pt: tuple[float, float],
    markers: tuple[np.ndarray, np.ndarray],
    placed: list[tuple[float, float, float, float]],
    *,
    band_pt: float = 0.0,
) -> tuple[tuple[float, float], tuple[float, float, float, float], bool]:
    """Where to centre a label box of ``size_pt`` (width, height) [pt] near ``anchor_pt``.

    The candidates are the points of a :data:`GRID_PT` grid within :data:`REACH_PT` of the
    anchor and, when ``band_pt`` > 0, every point of that grid in a band of ``band_pt`` above
    the axes (across their width: where a label goes when the axes are full of markers). A
    candidate is free when its box lies inside the axes or the band, keeps
    :data:`CLEARANCE_PT` from every disc of ``markers`` (:func:`markers_pt`) and
    :data:`LABEL_GAP_PT` from every box of ``placed``. The nearest free one wins (the
    distance from the anchor to the box, then above before below, then left before right);
    when none is free, the one covering the fewest markers and labels, then the nearest.

    Returns:
        ``(dx, dy)``, the box centre's offset from the anchor [pt]; the box
        ``(x0, y0, x1, y1)`` [pt]; whether it is free.
    """
    ax0, ay0 = (float(v) for v in anchor_pt)
    w, h = size_pt
    fx0, fy0, fx1, fy1 = ax.bbox.extents * _pt(ax)
    steps = np.arange(-REACH_PT, REACH_PT + GRID_PT / 2, GRID_PT)
    gx, gy = np.meshgrid(steps, steps)
    near = np.hypot(gx, gy) <= REACH_PT
    cx, cy = [ax0 + gx[near]], [ay0 + gy[near]]
    if band_pt > 0 and band_pt >= h:
        bx, by = np.meshgrid(
            np.arange(fx0 + w / 2, fx1 - w / 2 + GRID_PT / 2, GRID_PT),
            np.arange(fy1 + h / 2, fy1 + band_pt - h / 2 + GRID_PT / 2, GRID_PT),
        )
        cx.append(bx.ravel())
        cy.append(by.ravel())
    cx, cy = np.concatenate(cx), np.concatenate(cy)
    x0, y0 = cx - w / 2, cy - h / 2
    x1, y1 = x0 + w, y0 + h
    inside = (x0 >= fx0) & (x1 <= fx1) & (y0 >= fy0) & (y1 <= fy1 + max(band_pt, 0.0))
    hits = np.zeros(cx.size, dtype=int)
    centres, radii = markers
    reach = radii + CLEARANCE_PT
    near = (
        (centres[:, 0] + reach > x0.min())
        & (centres[:, 0] - reach < x1.max())
        & (centres[:, 1] + reach > y0.min())
        & (centres[:, 1] - reach < y1.max())
    )
    for (mx, my), r in zip(centres[near], reach[near], strict=True):
        ex = np.clip(mx, x0, x1) - mx
        ey = np.clip(my, y0, y1) - my
        hits += ex * ex + ey * ey < r * r
    g = LABEL_GAP_PT
    for bx0, by0, bx1, by1 in placed:
        hits += ~((x1 + g <= bx0) | (bx1 + g <= x0) | (y1 + g <= by0) | (by1 + g <= y0))
    # Distance from the anchor to the box (0 when the box holds it).
    gap = np.hypot(
        np.maximum(0.0, np.maximum(x0 - ax0, ax0 - x1)),
        np.maximum(0.0, np.maximum(y0 - ay0, ay0 - y1)),
    )
    free = inside & (hits == 0)
    pool = inside if inside.any() else np.ones(cx.size, dtype=bool)
    dx, dy = cx - ax0, cy - ay0
    order = np.lexsort((dx, -dy, gap, hits))  # the last key first: fewest hits, nearest, above
    best = int(order[pool[order]][0])
    box = (float(x0[best]), float(y0[best]), float(x1[best]), float(y1[best]))
    return (float(dx[best]), float(dy[best])), box, bool(free[best])
