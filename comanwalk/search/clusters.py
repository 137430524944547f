"""Clusters of gait parameters (e.g. the stable trials of a run), found reproducibly.

DBSCAN (Ester et al. 1996, as :class:`sklearn.cluster.DBSCAN` defines it), run on
range-normalized coordinates
``u = (x − low) / (high − low)`` so that both gait parameters count alike whatever their units;
distances are Euclidean in ``u``. A point is a *core* point if at least ``min_samples`` points
(itself included) lie within ``eps`` of it; clusters are the connected groups of core points
(core points within ``eps`` of each other), plus every non-core point within ``eps`` of a core
point (a *border* point). scikit-learn gives a border point to the first cluster that reaches
it; here it goes to the cluster of its nearest core point (ties to the smaller trial id), so the
result does not depend on the input order. Other points are noise and belong to no cluster.
:func:`_dbscan` is written here (pairwise distances a row at a time): importing scikit-learn
took 2 s of every ``learn`` run's end, for a few hundred points.

Defaults: ``eps = 0.08`` (8 % of each range: 1.2 cm of step size, 0.8 cm of lateral sway in the
default box, a bit more than the learner's late perturbation noise) and ``min_samples = 1``.
With ``min_samples = 1`` every point is a core point, so DBSCAN reduces to single-linkage
grouping at distance ``eps`` and no point is ever noise: a lone stable gait is reported as a
cluster of size 1. That is deliberate: for a researcher an isolated stable gait is still an
alternative solution (the paper's point is to find *multiple* stable gaits), and ``size`` shows
how well each cluster is supported. Pass ``min_samples ≥ 2`` to drop isolated points as noise
(``2`` drops exactly the isolated points; ``≥ 3`` also creates border points).

The result is deterministic and independent of input order: clusters are sorted by best reward
(descending), then by centre (lexicographic), then by smallest member id; members are sorted
by trial id; labels are 0, 1, … in that order.
"""

from __future__ import annotations

import functools
import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Cluster", "cluster_rows", "describe", "find_clusters"]


@dataclass(frozen=True)
class Cluster:
    """One cluster of points (original units throughout).

    Attributes:
        label: Position in the sorted result, 0-based.
        members: Trial ids of the members, ascending.
        centre: Mean of the members, per dimension.
        lows: Smallest member value, per dimension.
        highs: Largest member value, per dimension.
        best_trial: Trial id of the member with the highest reward (smallest id on ties), or
            ``None`` without rewards.
        best_reward: That reward, or ``None`` without rewards.
        size: Number of members.
    """

    label: int
    members: tuple[int, ...]
    centre: tuple[float, ...]
    lows: tuple[float, ...]
    highs: tuple[float, ...]
    best_trial: int | None
    best_reward: float | None
    size: int


def find_clusters(
    points: np.ndarray | Sequence[Sequence[float]],
    bounds: Sequence[Sequence[float]],
    *,
    rewards: np.ndarray | Sequence[float] | None = None,
    trial_ids: np.ndarray | Sequence[int] | None = None,
    eps: float = 0.08,
    min_samples: int = 1,
) -> list[Cluster]:
    """Find clusters of points with DBSCAN on range-normalized coordinates.

    Args:
        points: Shape ``(n, d)``, finite, original units (e.g. step size [m], lateral sway [m]).
        bounds: ``(low, high)`` per dimension (the parameter box), ``low < high``.
        rewards: Optional, shape ``(n,)``, finite; sets ``best_trial``/``best_reward`` and the
            order of the clusters.
        trial_ids: Optional unique integer ids, shape ``(n,)``; default ``0 .. n−1`` (the row
            index).
        eps: Neighbourhood radius in normalized units (fraction of each range), ``> 0``.
        min_samples: Points (itself included) within ``eps`` that make a core point, ``≥ 1``.

    Returns:
        The clusters, sorted (see the module docstring); ``[]`` for no points.

    Raises:
        ValueError: On bad shapes, non-finite values, bad bounds, duplicate ids, ``eps ≤ 0`` or
            ``min_samples < 1``; the message names the argument.

    """
    low, high = check_bounds(bounds)
    d = low.size
    x = np.asarray(points, dtype=float)
    if x.size == 0:
        x = x.reshape(0, d)
    if x.ndim != 2 or x.shape[1] != d:
        raise ValueError(f"points: expected shape (n, {d}) to match bounds, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("points: every coordinate must be finite")
    n = x.shape[0]
    if isinstance(eps, bool) or not isinstance(eps, numbers.Real) or not math.isfinite(eps):
        raise ValueError(f"eps must be a finite number > 0, got {eps!r}")
    if eps <= 0:
        raise ValueError(f"eps must be a finite number > 0, got {eps!r}")
    if isinstance(min_samples, bool) or not isinstance(min_samples, int | np.integer):
        raise ValueError(f"min_samples must be an integer >= 1, got {min_samples!r}")
    if min_samples < 1:
        raise ValueError(f"min_samples must be an integer >= 1, got {min_samples!r}")
    if trial_ids is None:
        ids = np.arange(n)
    else:
        ids = np.asarray(trial_ids)
        if ids.shape != (n,):
            raise ValueError(f"trial_ids: expected shape ({n},), got {ids.shape}")
        if n and not np.issubdtype(ids.dtype, np.integer):
            raise ValueError("trial_ids: must be integers")
        if np.unique(ids).size != n:
            raise ValueError("trial_ids: must be unique")
    r = None
    if rewards is not None:
        r = np.asarray(rewards, dtype=float)
        if r.shape != (n,):
            raise ValueError(f"rewards: expected shape ({n},), got {r.shape}")
        if not np.all(np.isfinite(r)):
            raise ValueError("rewards: every reward must be finite")
    if n == 0:
        return []

    # Canonical order (by trial id) so the result never depends on the input order.
    order = np.argsort(ids, kind="stable")
    ids, x = ids[order].astype(int), x[order]
    r = None if r is None else r[order]
    u = (x - low) / (high - low)
    labels = _dbscan(u, float(eps), int(min_samples))
    n_found = int(labels.max()) + 1 if n else 0

    clusters = []
    for lab in range(n_found):
        idx = np.flatnonzero(labels == lab)
        best_trial = best_reward = None
        if r is not None:
            b = idx[np.argmax(r[idx])]  # first maximum: smallest id on ties
            best_trial, best_reward = int(ids[b]), float(r[b])
        pts = x[idx]
        clusters.append(
            Cluster(
                label=-1,
                members=tuple(int(t) for t in ids[idx]),
                centre=tuple(float(v) for v in pts.mean(axis=0)),
                lows=tuple(float(v) for v in pts.min(axis=0)),
                highs=tuple(float(v) for v in pts.max(axis=0)),
                best_trial=best_trial,
                best_reward=best_reward,
                size=int(idx.size),
            )
        )

    def key(c: Cluster) -> tuple:
        if r is None:
            return (-c.size, c.centre, c.members[0])
        return (-float(c.best_reward), c.centre, c.members[0])  # type: ignore[arg-type]

    clusters.sort(key=key)
    return [
        Cluster(i, c.members, c.centre, c.lows, c.highs, c.best_trial, c.best_reward, c.size)
        for i, c in enumerate(clusters)
    ]


def cluster_rows(
    rows,
    names: Sequence[str],
    bounds: Sequence[Sequence[float]],
    mask=None,
    *,
    eps: float = 0.08,
    min_samples: int = 1,
) -> tuple[list[Cluster], np.ndarray]:
    """The clusters of the rows of a table (a pandas DataFrame of trials, or a mapping of
    column name → array) and each row's cluster label.

    The one way every command clusters trials: the rows selected by ``mask`` (all rows
    without one) with a finite value in every column of ``names`` (rows without, e.g. of a
    store written before a parameter was recorded, are left out: callers that report them
    count them first), clustered by :func:`find_clusters` in those columns with the
    ``reward`` and ``trial`` columns as rewards and ids.

    Returns:
        (clusters, labels): ``labels`` (len(rows),) holds each row's ``Cluster.label``, −1
        for a row in no cluster.
    """
    names = list(names)
    trial = np.asarray(rows["trial"]).astype(int)
    n = trial.shape[0]
    keep = np.ones(n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).copy()
    columns = [np.asarray(rows[c], dtype=float) for c in names]
    points = np.column_stack(columns).reshape(n, len(names))
    keep &= np.isfinite(points).all(axis=1)
    labels = np.full(n, -1, dtype=int)
    clusters = find_clusters(
        points[keep],
        bounds,
        rewards=np.asarray(rows["reward"], dtype=float)[keep],
        trial_ids=trial[keep],
        eps=eps,
        min_samples=min_samples,
    )
    row_of = {int(t): i for i, t in enumerate(trial)}
    for c in clusters:
        labels[[row_of[t] for t in c.members]] = c.label
    return clusters, labels


def _dbscan(u: np.ndarray, eps: float, min_samples: int) -> np.ndarray:
    """Cluster labels (0, 1, …; −1 for noise) of the rows of ``u`` (n, d): core points have
    ``≥ min_samples`` rows (themselves included) within Euclidean distance ``≤ eps``; a
    cluster is a connected group of core points within ``eps`` of each other, with each
    non-core point within ``eps`` of a core point given to its nearest one (the first row
    on ties)."""
    n = u.shape[0]
    near: list[tuple[np.ndarray, np.ndarray]] = []
    core = np.zeros(n, dtype=bool)
    for i in range(n):
        dist = np.sqrt(((u - u[i]) ** 2).sum(axis=1))
        idx = np.flatnonzero(dist <= eps)  # ascending
        near.append((idx, dist[idx]))
        core[i] = idx.size >= min_samples
    labels = np.full(n, -1)
    n_found = 0
    for i in np.flatnonzero(core):
        if labels[i] >= 0:
            continue
        labels[i], todo = n_found, [i]
        while todo:
            for j in near[todo.pop()][0]:
                if core[j] and labels[j] < 0:
                    labels[j] = n_found
                    todo.append(j)
        n_found += 1
    for i in np.flatnonzero(~core):
        idx, dist = near[i]
        keep = core[idx]
        if keep.any():
            labels[i] = labels[idx[keep][np.argmin(dist[keep])]]  # first minimum: smaller row
    return labels


def describe(
    clusters: Sequence[Cluster],
    names: Sequence[str] = ("step_size_m", "lateral_sway_m"),
    fmt: Callable[[str, float], str] | None = None,
) -> list[str]:
    """One short line per cluster, e.g. for the learn summary or the reproduction report.

    Example line::

        cluster 0: 12 trials, best 1987.3 (trial 118); step_size_m 0.012-0.031 (mean 0.021),
        lateral_sway_m 0.04-0.08 (mean 0.062)

    A dimension whose smallest and largest member print alike (a cluster of one trial, or
    an unsearched parameter) shows the one value: ``step_size_m 0.02795``.

    Args:
        clusters: As returned by :func:`find_clusters`.
        names: One name per dimension.
        fmt: writes a dimension's value, ``fmt(name, value)`` (default: 4 significant
            digits; the learn summary writes metres to 0.1 mm).

    Raises:
        ValueError: If ``names`` does not have one entry per dimension.
    """
    lines = []
    for c in clusters:
        if len(names) != len(c.centre):
            raise ValueError(f"names: expected {len(c.centre)} names, got {len(names)}")
        head = f"cluster {c.label}: {c.size} trial{'s' if c.size != 1 else ''}"
        if c.best_reward is not None:
            head += f", best {c.best_reward:.1f} (trial {c.best_trial})"
        dims = ", ".join(
            f"{name} {_span(lo, hi, m, functools.partial(fmt or _g4, name))}"
            for name, lo, hi, m in zip(names, c.lows, c.highs, c.centre, strict=True)
        )
        lines.append(f"{head}; {dims}")
    return lines


def _g4(name: str, value: float) -> str:
    return f"{value:.4g}"


def _span(low: float, high: float, mean: float, fmt: Callable[[float], str]) -> str:
    """``low-high (mean m)``, or the one value when ``low`` and ``high`` print alike."""
    lo, hi = fmt(low), fmt(high)
    return lo if lo == hi else f"{lo}-{hi} (mean {fmt(mean)})"


def check_bounds(bounds: Sequence[Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) arrays of a box given as (low, high) pairs; ValueError naming ``bounds``."""
    try:
        arr = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("bounds: expected a sequence of (low, high) pairs") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise ValueError(f"bounds: expected a non-empty sequence of (low, high) pairs, got {arr!r}")
    if not np.all(np.isfinite(arr)) or np.any(arr[:, 0] >= arr[:, 1]):
        raise ValueError(f"bounds: every pair must be finite with low < high, got {arr.tolist()}")
    return arr[:, 0].copy(), arr[:, 1].copy()
