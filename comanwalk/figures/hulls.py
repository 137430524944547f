"""The geometry of the reward landscape's cluster outlines (Figs. 8/10), in range-normalised
step × sway coordinates (both axes of the gait box scaled to [0, 1], so they count alike).

A cluster is drawn as the convex hull of its members. When a physical fall lies inside that
hull, the hull would claim a region the robot did not survive, so the cluster is drawn as
several convex parts instead, none holding a fall and none crossing another
(:func:`grow_clean`). Each outline is drawn a little outside its members (at most
:data:`HULL_PAD`, never as far as a fall: :func:`outline`).

Hulls are given by :func:`hull_vertices`: k ≥ 3 vertices counter-clockwise, the two ends of a
segment (collinear points), or one point (coincident points).
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

__all__ = [
    "HULL_PAD",
    "boundary_distance",
    "grow_clean",
    "hull_vertices",
    "inside",
    "outline",
    "overlap",
]

#: How far a hull outline is drawn outside its members, range-normalised (a fraction of each
#: side of the gait box), so that the markers on the hull lie inside the line.
HULL_PAD = 0.016
_TOL = 1e-9  # normalised units


def hull_vertices(pts: np.ndarray) -> np.ndarray:
    """Vertices of the convex hull of 2-D points: counter-clockwise (k ≥ 3), the two ends of
    a segment when the points are collinear, or one point when they coincide."""
    pts = np.unique(np.asarray(pts, dtype=float).reshape(-1, 2), axis=0)
    if len(pts) >= 3:
        try:
            return pts[ConvexHull(pts).vertices]  # 2-D: counter-clockwise
        except QhullError:
            pass  # collinear: the segment below
    centre = pts.mean(axis=0)
    d = pts - centre
    if len(pts) == 1 or np.abs(d).max() < _TOL:
        return pts[:1]
    axis = np.linalg.svd(d)[2][0]
    along = d @ axis
    return pts[[int(np.argmin(along)), int(np.argmax(along))]]


def boundary_distance(verts: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Distance of each point of ``q`` (m, 2) to the boundary of a hull given by
    :func:`hull_vertices` (its edges, its segment or its point)."""
    q = np.asarray(q, dtype=float).reshape(-1, 2)
    if len(verts) == 1:
        return np.linalg.norm(q - verts[0], axis=1)
    a = verts if len(verts) >= 3 else verts[:1]
    b = np.roll(verts, -1, axis=0) if len(verts) >= 3 else verts[1:]
    ab = b - a
    aq = q[:, None, :] - a[None, :, :]
    f = np.clip((aq * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    return np.linalg.norm(aq - f[..., None] * ab, axis=-1).min(axis=1)


def inside(verts: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Which points of ``q`` (m, 2) lie in the closed hull given by :func:`hull_vertices`."""
    q = np.asarray(q, dtype=float).reshape(-1, 2)
    if len(q) == 0:
        return np.zeros(0, dtype=bool)
    if len(verts) >= 3:
        e = np.roll(verts, -1, axis=0) - verts
        w = q[:, None, :] - verts[None, :, :]
        cross = e[None, :, 0] * w[..., 1] - e[None, :, 1] * w[..., 0]
        return (cross >= -_TOL).all(axis=1)
    return boundary_distance(verts, q) <= _TOL


def overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two hulls given by :func:`hull_vertices` share a point (touching counts as
    apart): no separating axis among their edge normals and segment directions."""
    axes = []
    for v in (a, b):
        if len(v) >= 2:
            e = (np.roll(v, -1, axis=0) - v) if len(v) >= 3 else (v[1:] - v[:1])
            axes.append(np.column_stack([-e[:, 1], e[:, 0]]))
            if len(v) == 2:
                axes.append(e)
    if not axes:
        return bool(np.linalg.norm(a[0] - b[0]) <= _TOL)
    for n in np.vstack(axes):
        pa, pb = a @ n, b @ n
        tol = _TOL * max(1.0, float(np.linalg.norm(n)))
        if pa.max() <= pb.min() + tol or pb.max() <= pa.min() + tol:
            return False
    return True


def grow_clean(
    u: np.ndarray,
    rows: np.ndarray,
    falls: np.ndarray,
    reward: np.ndarray,
    trial: np.ndarray,
    eps: float,
) -> list[np.ndarray]:
    """Parts of the cluster rows ``rows`` (of the normalised points ``u``) whose convex hulls
    hold no point of ``falls`` (normalised falls) and do not cross each other.

    A part grows from a seed, its best member left (largest reward, then smallest trial),
    nearest to the seed first, through members within ``eps`` of the part (the cluster's
    own radius, so that a part stays connected); a member whose addition would put a fall
    inside the hull, or make it cross an earlier part's hull, is left out of the part.
    Adding members only widens a hull, so a member left out stays out and each part is found
    in one pass. When the part can grow no more, the members left that lie inside its hull
    join it (the hull stays as it is) and the next part starts from the best member left.
    """
    left = {int(r) for r in rows}
    seeds = sorted(left, key=lambda r: (-reward[r], trial[r]))
    parts: list[np.ndarray] = []
    hulls: list[np.ndarray] = []
    for seed in seeds:
        if seed not in left:
            continue
        part, out = {seed}, set()
        verts = hull_vertices(u[[seed]])
        near = sorted(
            (float(np.hypot(*(u[q] - u[seed]))), int(trial[q]), q) for q in left if q != seed
        )
        heap: list[tuple[float, int, int]] = []
        reach = {seed}  # rows within eps of the part
        for item in near:
            if item[0] <= eps:
                reach.add(item[2])
                heapq.heappush(heap, item)
        while heap:
            _, _, q = heapq.heappop(heap)
            if q in part or q in out:
                continue
            grown = hull_vertices(np.vstack([verts, u[q]]))
            if inside(grown, falls).any() or any(overlap(grown, h) for h in hulls):
                out.add(q)
                continue
            part.add(q)
            verts = grown
            for d, t, r in near:  # members now within eps of the part, by seed distance
                if r not in reach and np.hypot(*(u[r] - u[q])) <= eps:
                    reach.add(r)
                    heapq.heappush(heap, (d, t, r))
        rest = np.array(sorted(left - part), dtype=int)
        if rest.size:
            part |= {int(r) for r in rest[inside(verts, u[rest])]}
        left -= part
        parts.append(np.array(sorted(part, key=lambda r: trial[r]), dtype=int))
        hulls.append(verts)
    return parts


def outline(pts: np.ndarray, falls: np.ndarray, pad: float = HULL_PAD) -> np.ndarray:
    """The drawn outline (k, 2) of the normalised points ``pts``: their convex hull widened
    by ``pad`` (a Minkowski sum with a 24-gon), or by less, 45 % of the way to the nearest
    fall outside the hull, so that the line never encloses a fall. Counter-clockwise."""
    verts = hull_vertices(pts)
    if len(falls):
        dist = boundary_distance(verts, falls)
        outside = dist[~inside(verts, falls)]
        if outside.size:
            pad = min(pad, 0.45 * float(outside.min()))
    a = np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)]) * max(pad, 1e-4)
    cloud = (verts[:, None, :] + ring[None, :, :]).reshape(-1, 2)
    return cloud[ConvexHull(cloud).vertices]
