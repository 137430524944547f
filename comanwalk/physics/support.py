"""Support-polygon geometry: how far a point lies inside the polygon of the loaded corners."""

from __future__ import annotations

import math


def support_margin(x: float, y: float, points: list[tuple[float, float]]) -> float:
    """Signed distance [m] of the point (x, y) to the edge of the convex hull of ``points``
    (the support polygon of the loaded corners, world frame): positive inside, negative
    outside. With one or two points the "polygon" is a point or a segment, and the margin
    is minus the distance to it."""
    pts = sorted(set(points))
    if not pts:
        return math.nan
    if len(pts) <= 2:
        return -_dist_to_segment(x, y, pts[0], pts[-1])

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:  # Andrew's monotone chain
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    hull = lower[:-1] + upper[:-1]  # counter-clockwise
    if len(hull) < 3:
        return -_dist_to_segment(x, y, hull[0], hull[-1])
    inside = all(cross(hull[i], hull[(i + 1) % len(hull)], (x, y)) >= 0 for i in range(len(hull)))
    d = min(_dist_to_segment(x, y, hull[i], hull[(i + 1) % len(hull)]) for i in range(len(hull)))
    return d if inside else -d


def _dist_to_segment(x, y, a, b) -> float:
    ax, ay = a
    bx, by = b
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / L2))
    return math.hypot(x - (ax + t * dx), y - (ay + t * dy))
