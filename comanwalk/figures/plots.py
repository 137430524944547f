"""Figures of the paper's §3 and §5 from a run directory or a pattern (matplotlib, headless).

=========================  ===========  =====================================================
file                       paper        what
=========================  ===========  =====================================================
``reward_vs_trial.<fmt>``  Figs. 7, 9   reward R(θ) (eq. 4) against the trial number, the
                                        "did not fall" line R = c₁, the running best; the
                                        trials that stood as blue dots, physical falls as
                                        red ×, infeasible plans (never simulated) as small
                                        grey open diamonds, failures / time-outs as grey +
``reward_landscape.<fmt>`` Figs. 8, 10  the trials in the gait box: step size [m] horizontal,
                                        lateral sway [m] vertical; one marker per outcome
                                        (:mod:`comanwalk.outcome.criteria`): walk ●, creep ■,
                                        shuffle ▲ coloured by reward (colour bar from the
                                        smallest to the largest reward of those trials),
                                        falls as red ×, infeasible plans as faint grey
                                        open diamonds (not falls); the clusters of ≥ 3 stable
                                        trials (:func:`comanwalk.search.clusters.find_clusters`)
                                        as dashed convex hulls, split so that no fall lies
                                        inside; smaller clusters as black rings (isolated
                                        gaits); the best trial as a star
``speed_vs_step.<fmt>``    —            achieved speed V against step size for the stable
                                        trials, desired speed V_d as a horizontal line
(:func:`plot_pattern`)     Fig. 4       planned CoM, ZMP reference and cart-table ZMP against
                                        time in the sagittal (x) and lateral (y) planes, the
                                        footholds, optionally the measured CoM and centre of
                                        pressure of a simulated trial
=========================  ===========  =====================================================

:func:`plot_run` reads the run store alone (``trials.parquet`` with pandas, ``run.json`` with
json; no re-simulation) and tolerates a table without the optional columns: only
``step_size_m``, ``lateral_sway_m`` and ``reward`` are required. Without ``fell`` a trial counts
as fallen when its reward is at most c₁ (eq. 4: a stable trial scores above c₁); without
``status`` every row is ``ok``; without ``trial`` the rows are numbered 1, 2, …

Each trial's outcome is the store's ``outcome`` column, or for a store written before it (or a
table without it) the one :func:`comanwalk.outcome.criteria.outcomes` derives from the other
columns. An
``infeasible`` trial is a plan the planner refused: the robot was never simulated, so the figures
draw it apart (faint, its own legend entry) and never count it as a fall: it is neither in the
``fall`` series nor considered when a cluster's hull is checked for falls. ``fell`` keeps the
paper's reward bit (an infeasible plan scores as fallen with V = 0), so its reward is drawn as
stored.

A cluster of the reward landscape is drawn as the convex hull of its members in the step × sway
plane (range-normalised, so both axes count alike). When a physical fall (outcome ``fall``)
lies inside that hull, the hull would claim a region the robot did not survive, so the cluster
is drawn as several convex parts instead, none holding a fall and none crossing another: a part
grows from the best member left, nearest members first, as long as its hull stays clean
(:func:`_grow_clean`). The parts are drawn in the cluster's style and the cluster is labelled
once, on its largest part; ``Box.falls_inside`` lists the falls that caused the split and the
panel notes say so. The outlines are drawn a little outside the members (at most
:data:`HULL_PAD`, never as far as a fall). Clusters of fewer than :data:`MIN_HULL_CLUSTER`
trials are not labelled clusters but isolated gaits (ringed).

Every figure function returns a :class:`FigureData` holding what was drawn, read back from the
matplotlib artists (scatter offsets and colour values, line data, colour limits, rectangles),
so that tests and scripts can check a figure without looking at its pixels.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import matplotlib

from comanwalk.errors import UsageError

matplotlib.use("Agg")  # headless: must precede the pyplot import

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.patches import Polygon, Rectangle  # noqa: E402
from matplotlib.ticker import MaxNLocator, ScalarFormatter  # noqa: E402
from scipy.spatial import ConvexHull, QhullError  # noqa: E402

from comanwalk.figures.kit import (  # noqa: E402
    C_BEST,
    C_CLUSTER,
    C_FALLEN,
    C_INFEASIBLE,
    C_NOT_RUN,
    C_REF,
    C_STABLE,
    CMAP,
    FORMATS,
    M_BEST,
    M_STABLE,
    OUTCOME_STYLE,
    STYLE,
    Box,
    FigureData,
    Panel,
    Series,
    _count_label,
    _hline,
    _legend_below,
    finish_panel,
    line_series,
    reward_clim,
    save_figure,
    scatter_series,
)
from comanwalk.outcome.criteria import OUTCOMES, STABLE_OUTCOMES, outcomes  # noqa: E402
from comanwalk.search.clusters import find_clusters  # noqa: E402

__all__ = [
    "FORMATS",
    "MIN_HULL_CLUSTER",
    "OUTCOME_STYLE",
    "STYLE",
    "Box",
    "FigureData",
    "Panel",
    "UsageError",
    "RunData",
    "Series",
    "plot_pattern",
    "plot_reward_landscape",
    "plot_reward_vs_trial",
    "plot_run",
    "plot_speed_vs_step",
]

# Defaults of the run configuration (comanwalk.config), used when run.json does not say.
_DEFAULT_C1 = 1000.0
_DEFAULT_STEP_BOUNDS = (0.005, 0.15)
_DEFAULT_SWAY_BOUNDS = (0.0, 0.10)
_REQUIRED = ("step_size_m", "lateral_sway_m", "reward")


# --------------------------------------------------------------------------------------------
# Reading a run directory
# --------------------------------------------------------------------------------------------


@dataclass
class RunData:
    """A run as the figures need it (arrays aligned by row, one row per plotted trial).

    Attributes:
        run_dir: the run directory.
        trial: trial numbers; step, sway: θ [m]; reward: eq. (4) [points].
        fallen: fell, or status not ``ok`` (counted as fallen, DESIGN.md): "not stable", the
            paper's bit, true for infeasible plans too (use :attr:`physical_fall` for falls).
        status: the ``status`` column (``"ok"`` where absent).
        speed: achieved speed V [m/s] (NaN where the column is absent).
        speed_mps: the desired speed V_d [m/s] (NaN if unknown).
        seed: the run seed (``None`` if unknown).
        c1: the "did not fall" reward [points].
        step_bounds, sway_bounds: the gait box [m].
        n_rows: rows in trials.parquet (rows with a non-finite reward are not plotted).
        missing: optional columns absent from the table.
        extra: searched extra gait parameters (``gait.extra_parameters``), name → values per
            plotted trial; the landscapes are then projections onto step × sway, and the
            clusters are found in all dimensions (as ``learn`` and ``report`` find them).
        extra_bounds: their search boxes, name → (low, high).
        outcome: the outcome of each trial (:data:`comanwalk.outcome.criteria.OUTCOMES`); when not
            given, derived from :attr:`status` and :attr:`fallen` alone (a trial that did not
            fall is then a ``stand``).
    """

    run_dir: Path
    trial: np.ndarray
    step: np.ndarray
    sway: np.ndarray
    reward: np.ndarray
    fallen: np.ndarray
    status: np.ndarray
    speed: np.ndarray
    speed_mps: float
    seed: int | None
    c1: float
    step_bounds: tuple[float, float]
    sway_bounds: tuple[float, float]
    n_rows: int
    missing: tuple[str, ...] = ()
    extra: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    extra_bounds: dict[str, tuple[float, float]] = dataclasses.field(default_factory=dict)
    outcome: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.outcome is None:
            self.outcome = _fallback_outcome(np.asarray(self.fallen), np.asarray(self.status))
        self.outcome = np.asarray(self.outcome).astype(str)

    @property
    def physical_fall(self) -> np.ndarray:
        """Trials simulated that fell (outcome ``fall``; not infeasible plans, failures or
        time-outs)."""
        return self.outcome == "fall"

    @property
    def infeasible(self) -> np.ndarray:
        """Plans the planner refused (outcome ``infeasible``): never simulated."""
        return self.outcome == "infeasible"

    def outcome_counts(self) -> dict[str, int]:
        """Number of plotted trials per outcome, every outcome of :data:`OUTCOMES` in order."""
        return {k: int((self.outcome == k).sum()) for k in OUTCOMES}

    @property
    def points(self) -> np.ndarray:
        """(n, d) searched parameters per trial: step size, sway, then the extras."""
        return np.column_stack([self.step, self.sway, *self.extra.values()])

    @property
    def bounds(self) -> tuple[tuple[float, float], ...]:
        """The search box of :attr:`points`."""
        return (self.step_bounds, self.sway_bounds, *self.extra_bounds.values())

    @property
    def n(self) -> int:
        """Number of plotted trials."""
        return int(self.trial.size)

    @property
    def stable(self) -> np.ndarray:
        """Trials that did not fall and whose status is ``ok``."""
        return ~self.fallen

    def title_suffix(self) -> str:
        speed = "V_d = ?" if not math.isfinite(self.speed_mps) else f"V_d = {self.speed_mps:g} m/s"
        seed = "?" if self.seed is None else str(self.seed)
        extra = f", {2 + len(self.extra)}-D search" if self.extra else ""
        return f"{speed}, {self.n_rows} trial{'s' if self.n_rows != 1 else ''}, seed {seed}{extra}"


def _fallback_outcome(fallen: np.ndarray, status: np.ndarray) -> np.ndarray:
    """Outcomes from the reward bit and the status alone: the status when not ``ok`` (an
    unknown one as ``failed``), else ``fall`` or ``stand``."""
    status = status.astype(str)
    not_ok = np.where(np.isin(status, OUTCOMES), status, "failed")
    return np.where(status != "ok", not_ok, np.where(fallen, "fall", "stand")).astype(str)


def _outcome_column(df: pd.DataFrame, fell: np.ndarray, status: np.ndarray) -> np.ndarray:
    """The outcome per row: the stored column, or :func:`comanwalk.outcome.criteria.outcomes` of the
    row with the ``fell`` and ``status`` the figures read (a table may lack both); a value
    that is not an outcome (a hand-edited or foreign store) falls back to the status and
    ``fell`` alone."""
    out = outcomes(df.assign(fell=fell, status=status)).astype(str)
    fallback = _fallback_outcome(fell | (status != "ok"), status)
    return np.where(np.isin(out, OUTCOMES), out, fallback).astype(str)


def _get(d: Mapping, *keys, default=None):
    for k in keys:
        if not isinstance(d, Mapping) or k not in d:
            return default
        d = d[k]
    return default if d is None else d


def _pair(value, default: tuple[float, float]) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        return default
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        return default
    return lo, hi


def check_run_dir(run_dir: str | Path) -> Path:
    """``run_dir`` as a Path if it is an existing, non-empty directory, else UsageError."""
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise UsageError(f"run directory {run_dir} does not exist")
    if not run_dir.is_dir():
        raise UsageError(f"{run_dir} is not a directory")
    if next(run_dir.iterdir(), None) is None:
        raise UsageError(f"run directory {run_dir} is empty")
    return run_dir


def read_run_json(run_dir: Path) -> dict:
    """``run.json`` of a run as a dict ({} if absent); UsageError if it is not a JSON object.
    Lenient on purpose (figures of partial or foreign runs), unlike ``store.read_meta``."""
    path = run_dir / "run.json"
    if not path.exists():
        return {}
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"{path} is not readable JSON: {' '.join(str(exc).split())}") from None
    if not isinstance(meta, dict):
        raise UsageError(f"{path} is not a JSON object")
    return meta


def _config_dict(meta: Mapping) -> dict:
    """The resolved configuration in run.json: under ``config`` (the store), or top level."""
    cfg = meta.get("config")
    return cfg if isinstance(cfg, dict) else dict(meta)


def read_table(run_dir: Path) -> pd.DataFrame:
    """``trials.parquet`` as it is (any columns; the figures check what they need), unlike
    ``store.read_trials``, which insists on the store's schema."""
    path = run_dir / "trials.parquet"
    if not path.exists():
        raise UsageError(f"{run_dir} has no trials.parquet (not a comanwalk run, or no trial yet)")
    try:
        return pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises many kinds
        raise UsageError(f"{path} is not readable: {' '.join(str(exc).split())}") from None


def load_run_data(run_dir: str | Path) -> RunData:
    """Read a run directory for plotting (see the module docstring for what may be missing)."""
    run_dir = check_run_dir(run_dir)
    df = read_table(run_dir)
    meta = read_run_json(run_dir)
    cfg = _config_dict(meta)
    absent = [c for c in _REQUIRED if c not in df.columns]
    if absent:
        raise UsageError(f"{run_dir / 'trials.parquet'} lacks the column(s) {', '.join(absent)}")
    n_rows = len(df)
    if n_rows == 0:
        raise UsageError(f"{run_dir} has no trials yet")
    optional = ("trial", "fell", "status", "speed_mps", "desired_speed_mps")
    missing = tuple(c for c in optional if c not in df.columns)

    def num(col):
        return pd.to_numeric(df[col], errors="coerce").to_numpy(dtype=float)

    c1 = float(_get(cfg, "reward", "c1", default=_DEFAULT_C1))
    reward = num("reward")
    step, sway = num("step_size_m"), num("lateral_sway_m")
    trial = num("trial") if "trial" in df.columns else np.arange(1, n_rows + 1, dtype=float)
    if not np.all(np.isfinite(trial)):
        trial = np.arange(1, n_rows + 1, dtype=float)
    values, counts = np.unique(trial, return_counts=True)
    if (counts > 1).any():  # refuse before any figure is written
        raise UsageError(
            f"{run_dir / 'trials.parquet'} holds trial {int(values[counts > 1][0])} "
            f"{int(counts.max())} times (a corrupt or hand-edited store)"
        )
    status = (
        df["status"].fillna("ok").astype(str).to_numpy()
        if "status" in df.columns
        else np.full(n_rows, "ok", dtype=object)
    )
    if "fell" in df.columns:
        fell = df["fell"].astype("boolean").fillna(True).to_numpy(dtype=bool)
    else:
        fell = ~(reward > c1)  # eq. (4): a stable trial scores above c1
    fallen = fell | (status != "ok")
    outcome = _outcome_column(df, fell, status)
    speed = num("speed_mps") if "speed_mps" in df.columns else np.full(n_rows, np.nan)

    speed_mps = _get(cfg, "run", "speed_mps", default=meta.get("desired_speed_mps"))
    if speed_mps is None and "desired_speed_mps" in df.columns:
        vd = num("desired_speed_mps")
        vd = vd[np.isfinite(vd)]
        speed_mps = float(np.median(vd)) if vd.size else None
    speed_mps = float("nan") if speed_mps is None else float(speed_mps)
    seed = meta.get("seed", _get(cfg, "run", "seed"))
    try:
        seed = None if seed is None else int(seed)
    except (TypeError, ValueError):
        seed = None
    step_bounds = _pair(_get(cfg, "gait", "step_size_bounds_m"), _DEFAULT_STEP_BOUNDS)
    sway_bounds = _pair(_get(cfg, "gait", "sway_bounds_m"), _DEFAULT_SWAY_BOUNDS)

    from comanwalk.gait.planner import EXTRA_PARAMETERS, GaitConfig

    names = _get(cfg, "gait", "extra_parameters", default=()) or ()
    extra, extra_bounds = {}, {}
    for name in names:
        if name not in EXTRA_PARAMETERS or name not in df.columns:
            raise UsageError(f"{run_dir}: the searched parameter {name!r} has no column")
        box = getattr(GaitConfig(), EXTRA_PARAMETERS[name])
        extra_bounds[name] = _pair(_get(cfg, "gait", EXTRA_PARAMETERS[name]), box)
        extra[name] = num(name)
    keep = np.isfinite(reward) & np.isfinite(step) & np.isfinite(sway)
    for values in extra.values():
        keep &= np.isfinite(values)
    if not keep.any():
        raise UsageError(f"{run_dir}: no trial has a finite reward, step size and sway")
    return RunData(
        run_dir=run_dir,
        trial=trial[keep].astype(int),
        step=step[keep],
        sway=sway[keep],
        reward=reward[keep],
        fallen=fallen[keep],
        status=status[keep],
        speed=speed[keep],
        speed_mps=speed_mps,
        seed=seed,
        c1=c1,
        step_bounds=step_bounds,
        sway_bounds=sway_bounds,
        n_rows=n_rows,
        missing=missing,
        extra={k: v[keep] for k, v in extra.items()},
        extra_bounds=extra_bounds,
        outcome=outcome[keep],
    )


# --------------------------------------------------------------------------------------------
# Run figures
# --------------------------------------------------------------------------------------------


def plot_reward_vs_trial(run: RunData, out: str | Path | None = None) -> FigureData:
    """Figs. 7/9: reward per trial, the c₁ "did not fall" line and the running best.

    Series (x the trial number, y the reward R(θ) [points], ``ids`` the trials): ``stable``
    (every outcome of a trial that stood: walk, creep, shuffle, stand), ``fall`` (physical
    falls), ``infeasible`` (plans the planner refused, never simulated: drawn apart, not as
    falls, at their stored reward, which eq. 4 scores as a fall at V = 0), ``failed`` and
    ``timeout`` (trials not simulated to the end), ``running_best`` (a line); ``hlines["c1"]``.
    Each legend entry gives its count; empty series are not in the legend.
    """
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(7.5, 4.2))
        panel = Panel()
        order = np.argsort(run.trial, kind="stable")
        t, r, oc = run.trial[order], run.reward[order], run.outcome[order]
        st = np.isin(oc, STABLE_OUTCOMES)
        scatter_series(
            ax,
            panel,
            "stable",
            t[st],
            r[st],
            label=_count_label("did not fall", int(st.sum())),
            marker=M_STABLE,
            ids=t[st],
            s=22,
            color=C_STABLE,
            zorder=3,
        )
        styles = {
            "fall": {"s": 30, "color": C_FALLEN, "linewidths": 1.3, "zorder": 3},
            "infeasible": {
                "s": 18,
                "facecolors": "none",
                "edgecolors": C_INFEASIBLE,
                "linewidths": 0.9,
                "zorder": 2,
            },
            "failed": {"s": 40, "color": C_NOT_RUN, "linewidths": 1.2, "zorder": 3},
            "timeout": {"s": 40, "color": C_NOT_RUN, "linewidths": 1.2, "zorder": 3},
        }
        for key, kw in styles.items():
            sel = oc == key
            marker, words = OUTCOME_STYLE[key]
            scatter_series(
                ax,
                panel,
                key,
                t[sel],
                r[sel],
                label=_count_label(words, int(sel.sum())),
                marker=marker,
                ids=t[sel],
                **kw,
            )
        line_series(
            ax,
            panel,
            "running_best",
            t,
            np.maximum.accumulate(r),
            label="running best",
            ids=t,
            color=C_BEST,
            drawstyle="steps-post",
            zorder=2,
        )
        _hline(
            ax,
            panel,
            "c1",
            run.c1,
            label=f"R = c\u2081 = {run.c1:g} (did not fall above)",
            color=C_REF,
            linestyle="--",
            linewidth=1.1,
            zorder=1,
        )
        ax.set_xlabel("trial")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
        ax.set_ylabel("reward R(\u03b8) [points]")
        span = max(1, int(t.max()) - int(t.min())) if t.size else 1
        ax.set_xlim(float(t.min()) - 0.02 * span - 0.5, float(t.max()) + 0.02 * span + 0.5)
        lo = min(0.0, float(r.min())) if r.size else 0.0
        hi = max(float(r.max()), run.c1) if r.size else run.c1
        ax.set_ylim(lo - 0.04 * (hi - lo), hi + 0.1 * (hi - lo))
        title = f"Reward per trial (Fig. 7/9) \u2014 {run.title_suffix()}"
        ax.set_title(title)
        # Below the axes: inside, the legend would hide the falls of the early trials.
        _legend_below(ax, -0.15)
        finish_panel(ax, panel)
        path = save_figure(fig, out)
        plt.close(fig)
    return FigureData("reward_vs_trial", title, path, {"main": panel})


#: The reward landscape draws the hulls of at most this many clusters (the largest).
MAX_DRAWN_CLUSTERS = 12
#: Clusters of fewer stable trials are isolated gaits: ringed, not drawn as labelled hulls.
MIN_HULL_CLUSTER = 3
#: How far a hull outline is drawn outside its members, range-normalised (a fraction of each
#: side of the gait box), so that the markers on the hull lie inside the line.
HULL_PAD = 0.016
_TOL = 1e-9  # normalised units


def _hull_vertices(pts: np.ndarray) -> np.ndarray:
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


def _boundary_distance(verts: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Distance of each point of ``q`` (m, 2) to the boundary of a hull given by
    :func:`_hull_vertices` (its edges, its segment or its point)."""
    q = np.asarray(q, dtype=float).reshape(-1, 2)
    if len(verts) == 1:
        return np.linalg.norm(q - verts[0], axis=1)
    a = verts if len(verts) >= 3 else verts[:1]
    b = np.roll(verts, -1, axis=0) if len(verts) >= 3 else verts[1:]
    ab = b - a
    aq = q[:, None, :] - a[None, :, :]
    f = np.clip((aq * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    return np.linalg.norm(aq - f[..., None] * ab, axis=-1).min(axis=1)


def _inside(verts: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Which points of ``q`` (m, 2) lie in the closed hull given by :func:`_hull_vertices`."""
    q = np.asarray(q, dtype=float).reshape(-1, 2)
    if len(q) == 0:
        return np.zeros(0, dtype=bool)
    if len(verts) >= 3:
        e = np.roll(verts, -1, axis=0) - verts
        w = q[:, None, :] - verts[None, :, :]
        cross = e[None, :, 0] * w[..., 1] - e[None, :, 1] * w[..., 0]
        return (cross >= -_TOL).all(axis=1)
    return _boundary_distance(verts, q) <= _TOL


def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two hulls given by :func:`_hull_vertices` share a point (touching counts as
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


def _grow_clean(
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
    import heapq

    left = {int(r) for r in rows}
    seeds = sorted(left, key=lambda r: (-reward[r], trial[r]))
    parts: list[np.ndarray] = []
    hulls: list[np.ndarray] = []
    for seed in seeds:
        if seed not in left:
            continue
        part, out = {seed}, set()
        verts = _hull_vertices(u[[seed]])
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
            grown = _hull_vertices(np.vstack([verts, u[q]]))
            if _inside(grown, falls).any() or any(_overlap(grown, h) for h in hulls):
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
            part |= {int(r) for r in rest[_inside(verts, u[rest])]}
        left -= part
        parts.append(np.array(sorted(part, key=lambda r: trial[r]), dtype=int))
        hulls.append(verts)
    return parts


def _outline(pts: np.ndarray, falls: np.ndarray, pad: float = HULL_PAD) -> np.ndarray:
    """The drawn outline (k, 2) of the normalised points ``pts``: their convex hull widened
    by ``pad`` (a Minkowski sum with a 24-gon), or by less, 45 % of the way to the nearest
    fall outside the hull, so that the line never encloses a fall. Counter-clockwise."""
    verts = _hull_vertices(pts)
    if len(falls):
        dist = _boundary_distance(verts, falls)
        outside = dist[~_inside(verts, falls)]
        if outside.size:
            pad = min(pad, 0.45 * float(outside.min()))
    a = np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)]) * max(pad, 1e-4)
    cloud = (verts[:, None, :] + ring[None, :, :]).reshape(-1, 2)
    return cloud[ConvexHull(cloud).vertices]


def _cluster_boxes(run: RunData, eps: float, min_samples: int) -> list[Box]:
    """The clusters of the stable trials (all of them, the numbering of ``comanwalk report``)
    with their drawn hulls: found in every searched dimension, drawn in the step × sway plane
    [m]; a hull holding a physical fall is split (module docstring)."""
    st = run.stable
    if not st.any():
        return []
    clusters = find_clusters(
        run.points[st],
        run.bounds,
        rewards=run.reward[st],
        trial_ids=run.trial[st],
        eps=eps,
        min_samples=min_samples,
    )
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
            inside = _inside(_hull_vertices(u[rows]), falls)
            inside_ids = tuple(int(t) for t in run.trial[fall_rows[inside]])
            pieces = (
                _grow_clean(u, rows, falls[inside], run.reward, run.trial, eps)
                if inside.any()
                else [rows]
            )
            pieces.sort(key=lambda p: (-len(p), int(run.trial[p].min())))
            parts = tuple(tuple(sorted(int(t) for t in run.trial[p])) for p in pieces)
            hulls = tuple(_outline(u[p], falls) * span + low for p in pieces)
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


def plot_reward_landscape(
    run: RunData,
    out: str | Path | None = None,
    *,
    eps: float = 0.08,
    min_samples: int = 1,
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
        run: the loaded run.
        out: file to write (``None``: do not save).
        eps, min_samples: clustering of the stable trials (see :mod:`comanwalk.search.clusters`).
    """
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(7.5, 5.4))
        panel = Panel()
        oc = run.outcome
        coloured = np.isin(oc, _COLOURED)
        clim = reward_clim(run.reward[coloured])
        norm = Normalize(vmin=clim[0], vmax=clim[1])
        mappable = None
        for key in OUTCOMES:
            sel = oc == key
            marker, words = OUTCOME_STYLE[key]
            if key in _COLOURED:
                kw = {
                    "c": run.reward[sel],
                    "cmap": CMAP,
                    "norm": norm,
                    "s": 34 if key == "walk" else 30,
                    "edgecolors": "black",
                    "linewidths": 0.4,
                    "zorder": 3,
                }
            elif key == "fall":
                kw = {"color": C_FALLEN, "s": 30, "linewidths": 1.2, "zorder": 3}
            elif key == "infeasible":
                kw = {
                    "s": 14,
                    "facecolors": "none",
                    "edgecolors": C_INFEASIBLE,
                    "linewidths": 0.8,
                    "zorder": 2,
                }
            else:
                kw = {"color": C_NOT_RUN, "s": 40, "linewidths": 1.2, "zorder": 3}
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
                **kw,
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
        panel.boxes = _cluster_boxes(run, eps, min_samples)
        # Draw at most MAX_DRAWN_CLUSTERS hulls, the largest clusters first (a 5-D search can
        # have dozens of small clusters, which would bury the figure).
        hulled = sorted(
            (b for b in panel.boxes if not b.isolated), key=lambda b: (-b.size, b.label)
        )
        drawn = sorted(hulled[:MAX_DRAWN_CLUSTERS], key=lambda b: b.label)
        panel.drawn_boxes = drawn
        for box in drawn:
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
        plt.close(fig)
    return FigureData("reward_landscape", title, path, {"main": panel})


def plot_speed_vs_step(run: RunData, out: str | Path | None = None) -> FigureData:
    """Achieved speed against step size for the stable trials, desired speed as a line."""
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(7.5, 4.2))
        panel = Panel()
        sel = run.stable & np.isfinite(run.speed)
        scatter_series(
            ax,
            panel,
            "stable",
            run.step[sel],
            run.speed[sel],
            label="stable trials",
            marker=M_STABLE,
            ids=run.trial[sel],
            s=26,
            color=C_STABLE,
            zorder=3,
        )
        if math.isfinite(run.speed_mps):
            _hline(
                ax,
                panel,
                "desired_speed",
                run.speed_mps,
                label=f"desired speed V_d = {run.speed_mps:g} m/s",
                color=C_REF,
                linestyle="--",
                linewidth=1.1,
            )
        if "speed_mps" in run.missing:
            panel.notes.append("no speed_mps column in trials.parquet")
        elif not sel.any():
            panel.notes.append("no stable trial")
        for k, note in enumerate(panel.notes):
            ax.text(
                0.5,
                0.55 - 0.08 * k,
                note,
                transform=ax.transAxes,
                ha="center",
                va="center",
                color=C_REF,
                fontsize=10,
            )
        ax.set_xlim(*run.step_bounds)
        ys = list(run.speed[sel]) + ([run.speed_mps] if math.isfinite(run.speed_mps) else [])
        if ys:
            lo, hi = min(0.0, min(ys)), max(ys)
            hi = hi if hi > lo else lo + 0.01
            ax.set_ylim(lo - 0.05 * (hi - lo), hi + 0.15 * (hi - lo))
        else:
            ax.set_ylim(0.0, 0.1)
        ax.set_xlabel("step size L [m]")
        ax.set_ylabel("achieved speed V [m/s]")
        title = f"Achieved speed of the stable trials \u2014 {run.title_suffix()}"
        ax.set_title(title)
        if sel.any() or panel.hlines:
            ax.legend(loc="lower right")
        finish_panel(ax, panel)
        path = save_figure(fig, out)
        plt.close(fig)
    return FigureData("speed_vs_step", title, path, {"main": panel})


def plot_run(
    run_dir: str | Path,
    out_dir: str | Path | None = None,
    fmt: str = "png",
    *,
    eps: float = 0.08,
    min_samples: int = 1,
) -> list[FigureData]:
    """Write the run's figures from its store alone (no re-simulation).

    Args:
        run_dir: the run directory (``trials.parquet``, ``run.json``).
        out_dir: where to write (default: the run directory).
        fmt: ``"png"``, ``"svg"`` or ``"pdf"``.
        eps, min_samples: clustering of the stable trials in the landscape.

    Returns:
        The :class:`FigureData` of ``reward_vs_trial``, ``reward_landscape`` and
        ``speed_vs_step``, in that order (``.path`` is the written file).

    Raises:
        UsageError: missing or empty run directory, no ``trials.parquet``, no trial, a required
            column missing, an unknown format.
    """
    fmt = str(fmt).lower().lstrip(".")
    if fmt not in FORMATS:
        raise UsageError(f"unknown format {fmt!r}: choose one of {', '.join(FORMATS)}")
    run = load_run_data(run_dir)
    out_dir = run.run_dir if out_dir is None else Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"output {out_dir} exists and is not a directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    return [
        plot_reward_vs_trial(run, out_dir / f"reward_vs_trial.{fmt}"),
        plot_reward_landscape(
            run, out_dir / f"reward_landscape.{fmt}", eps=eps, min_samples=min_samples
        ),
        plot_speed_vs_step(run, out_dir / f"speed_vs_step.{fmt}"),
    ]


# --------------------------------------------------------------------------------------------
# Fig. 4: CoM and ZMP of a pattern
# --------------------------------------------------------------------------------------------


def plot_pattern(
    pattern,
    out: str | Path | None = None,
    measured: Mapping[str, np.ndarray] | None = None,
    *,
    settle_s: float | None = None,
    title: str | None = None,
) -> FigureData:
    """Fig. 4: CoM and ZMP trajectories in the sagittal (x) and lateral (y) planes.

    Panels ``"sagittal"`` (x [m] against t [s]) and ``"lateral"`` (y [m] against t [s]), both
    in the world frame on the plan's clock, with the series ``com`` (planned CoM),
    ``zmp_ref`` (ZMP reference), ``zmp`` (cart-table ZMP ``com − z_c/g·com_acc`` of the
    planned CoM), ``footholds_left`` / ``footholds_right`` (the feet at t = 0 and each
    planned placement at its touch-down time) and, with ``measured``, ``com_measured`` and
    ``cop_measured``. Single-support intervals are shaded (``Panel.spans``).

    Args:
        pattern: a :class:`comanwalk.gait.pattern.Pattern`.
        out: file to write (``None``: do not save); the format follows the suffix.
        measured: simulator traces (``TrialResult.traces``) with ``t`` [s], ``com`` (N, 3)
            and ``cop`` (N, 2) [m]. Their clock starts ``settle_s`` before the plan's t = 0.
        settle_s: the simulator's settle time [s] subtracted from ``measured["t"]``
            (default ``SimConfig().settle_s``).
        title: overrides the default title.
    """
    t = np.asarray(pattern.t, dtype=float)
    meas = None
    if measured is not None:
        if settle_s is None:
            from comanwalk.sim.config import SimConfig

            settle_s = SimConfig().settle_s
        for key in ("t", "com", "cop"):
            if key not in measured:
                raise UsageError(f"measured traces lack {key!r}")
        tm = np.asarray(measured["t"], dtype=float) - float(settle_s)
        keep = (tm >= -1e-9) & (tm <= t[-1] + 1e-9)
        meas = {
            "t": tm[keep],
            "com": np.asarray(measured["com"], dtype=float)[keep],
            "cop": np.asarray(measured["cop"], dtype=float)[keep],
        }
    cfg = pattern.config
    half = 0.5 * cfg.foot_separation_m
    feet = {"left": ([0.0], [0.0], [half]), "right": ([0.0], [0.0], [-half])}
    for fs in pattern.footholds:
        ft, fx, fy = feet[fs.side]
        ft.append(fs.t_touchdown_s)
        fx.append(fs.x_m)
        fy.append(fs.y_m)
    if title is None:
        title = (
            f"CoM and ZMP (Fig. 4) \u2014 step {pattern.step_size_m:.3g} m, sway "
            f"{pattern.sway_m:.3g} m, V_d = {pattern.speed_mps:g} m/s, {pattern.n_steps} steps"
        )

    panels: dict[str, Panel] = {}
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(2, 1, figsize=(8.0, 6.4), sharex=True)
        for ax, (name, axis, ylabel) in zip(
            axes,
            (("sagittal", 0, "x [m] (forward)"), ("lateral", 1, "y [m] (left)")),
            strict=True,
        ):
            panel = Panel()
            for i, (_side, t0, t1) in enumerate(pattern.swings):
                ax.axvspan(
                    t0,
                    t1,
                    color="#bbbbbb",
                    alpha=0.25,
                    linewidth=0,
                    zorder=0,
                    label="single support" if i == 0 else None,
                )
                panel.spans.append((float(t0), float(t1)))
            line_series(
                ax,
                panel,
                "zmp_ref",
                t,
                pattern.zmp_ref[:, axis],
                label="ZMP reference p_ref",
                color="black",
                linestyle="--",
                linewidth=1.2,
                zorder=5,
            )
            line_series(
                ax,
                panel,
                "zmp",
                t,
                pattern.zmp[:, axis],
                label="ZMP of the cart-table p",
                color="#ff7f0e",
                linewidth=2.6,
                alpha=0.8,
                zorder=2,
            )
            line_series(
                ax,
                panel,
                "com",
                t,
                pattern.com[:, axis],
                label="CoM (planned)",
                color=C_STABLE,
                linewidth=2.0,
                zorder=4,
            )
            if meas is not None:
                line_series(
                    ax,
                    panel,
                    "com_measured",
                    meas["t"],
                    meas["com"][:, axis],
                    label="CoM (measured)",
                    color="#9467bd",
                    linewidth=1.3,
                    zorder=5,
                )
                line_series(
                    ax,
                    panel,
                    "cop_measured",
                    meas["t"],
                    meas["cop"][:, axis],
                    label="centre of pressure (measured)",
                    color="#8c564b",
                    linewidth=0.8,
                    alpha=0.75,
                    zorder=1,
                )
            for side, marker, colour in (("left", "^", C_BEST), ("right", "v", C_FALLEN)):
                ft, fx, fy = feet[side]
                scatter_series(
                    ax,
                    panel,
                    f"footholds_{side}",
                    ft,
                    fx if axis == 0 else fy,
                    label=f"foothold ({side})",
                    marker=marker,
                    s=46,
                    color=colour,
                    edgecolors="black",
                    linewidths=0.5,
                    zorder=6,
                    clip_on=False,
                )
            ax.set_ylabel(ylabel)
            ax.set_title(f"{name} plane", fontsize=10, loc="left")
            panels[name] = panel
        axes[1].set_xlabel("time t [s]")
        axes[0].set_xlim(float(t[0]), float(t[-1]))
        handles, labels = axes[0].get_legend_handles_labels()
        fig.suptitle(title, fontsize=11)
        fig.tight_layout()
        axes[1].legend(
            handles,
            labels,
            loc="upper center",
            ncols=4,
            bbox_to_anchor=(0.5, -0.2),
            frameon=False,
        )
        for ax, panel in zip(axes, panels.values(), strict=True):
            finish_panel(ax, panel)
        path = save_figure(fig, out)
        plt.close(fig)
    return FigureData("pattern", title, path, panels)
