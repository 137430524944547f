"""Figures of the paper's §3 and §5 from a run directory or a pattern (matplotlib, headless).

=========================  ===========  =====================================================
file                       paper        what
=========================  ===========  =====================================================
``reward_vs_trial.<fmt>``  Figs. 7, 9   reward R(θ) (eq. 4) against the trial number, the
                                        "did not fall" line R = c₁, the running best; fallen
                                        trials (``fell`` or ``status`` not ``ok``) as red ×
``reward_landscape.<fmt>`` Figs. 8, 10  the trials in the gait box: step size [m] horizontal,
                                        lateral sway [m] vertical, colour = reward (colour
                                        bar from the smallest to the largest reward), fallen
                                        trials as ×, the clusters of stable trials
                                        (:func:`comanwalk.clusters.find_clusters`) as dashed
                                        rectangles of their step/sway range, the best trial
                                        as a star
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

Every figure function returns a :class:`FigureData` holding what was drawn, read back from the
matplotlib artists (scatter offsets and colour values, line data, colour limits, rectangles),
so that tests and scripts can check a figure without looking at its pixels.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: must precede the pyplot import

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from matplotlib.ticker import MaxNLocator, ScalarFormatter  # noqa: E402

from comanwalk.clusters import find_clusters  # noqa: E402

__all__ = [
    "FORMATS",
    "STYLE",
    "Box",
    "FigureData",
    "Panel",
    "PlotError",
    "RunData",
    "Series",
    "plot_pattern",
    "plot_reward_landscape",
    "plot_reward_vs_trial",
    "plot_run",
    "plot_speed_vs_step",
]

#: Output formats :func:`plot_run` writes.
FORMATS = ("png", "svg", "pdf")

#: The one style of every comanwalk figure (also used by :mod:`comanwalk.snapshots`).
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
CMAP = "viridis"
M_STABLE = "o"
M_FALLEN = "x"
M_BEST = "*"

# Defaults of the run configuration (comanwalk.config), used when run.json does not say.
_DEFAULT_C1 = 1000.0
_DEFAULT_STEP_BOUNDS = (0.005, 0.15)
_DEFAULT_SWAY_BOUNDS = (0.0, 0.10)
_REQUIRED = ("step_size_m", "lateral_sway_m", "reward")


class PlotError(ValueError):
    """A run directory (or request) that cannot be plotted; the message says why."""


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
    """

    x: np.ndarray
    y: np.ndarray
    label: str
    kind: str
    marker: str | None = None
    c: np.ndarray | None = None
    ids: np.ndarray | None = None

    def __len__(self) -> int:
        return int(np.asarray(self.x).size)


@dataclass
class Box:
    """A cluster rectangle in the reward landscape.

    Attributes:
        label: the cluster's label (0 = best cluster).
        lows, highs: smallest / largest member (step size, sway) [m].
        x0, x1, y0, y1: the drawn rectangle [m] (the range padded by 1 % of the gait box, so
            that a one-member cluster is visible).
        size: number of members; members: their trial numbers.
        best_trial, best_reward: the cluster's best member.
        text: the drawn label.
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
    drawn_boxes: list[Box] = field(default_factory=list)  # the boxes drawn (at most 12)
    clim: tuple[float, float] | None = None
    colorbar_label: str | None = None
    notes: list[str] = field(default_factory=list)


@dataclass
class FigureData:
    """A figure: its file (``None`` if not saved), title and panels (by name)."""

    name: str
    title: str
    path: Path | None
    panels: dict[str, Panel]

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
    panel.series[key] = Series(
        x=off[:, 0].copy(),
        y=off[:, 1].copy(),
        label=label,
        kind="scatter",
        marker=marker,
        c=None if c is None else np.asarray(c, dtype=float).copy(),
        ids=None if ids is None else np.asarray(ids).copy(),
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
    from comanwalk.store import write_figure

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_figure(fig, out)


# --------------------------------------------------------------------------------------------
# Reading a run directory
# --------------------------------------------------------------------------------------------


@dataclass
class RunData:
    """A run as the figures need it (arrays aligned by row, one row per plotted trial).

    Attributes:
        run_dir: the run directory.
        trial: trial numbers; step, sway: θ [m]; reward: eq. (4) [points].
        fallen: fell, or status not ``ok`` (counted as fallen, DESIGN.md).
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
    """``run_dir`` as a Path if it is an existing, non-empty directory, else PlotError."""
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise PlotError(f"run directory {run_dir} does not exist")
    if not run_dir.is_dir():
        raise PlotError(f"{run_dir} is not a directory")
    if next(run_dir.iterdir(), None) is None:
        raise PlotError(f"run directory {run_dir} is empty")
    return run_dir


def read_run_json(run_dir: Path) -> dict:
    """``run.json`` of a run as a dict ({} if absent); PlotError if it is not a JSON object.
    Lenient on purpose (figures of partial or foreign runs), unlike ``store.read_meta``."""
    path = run_dir / "run.json"
    if not path.exists():
        return {}
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PlotError(f"{path} is not readable JSON: {' '.join(str(exc).split())}") from None
    if not isinstance(meta, dict):
        raise PlotError(f"{path} is not a JSON object")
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
        raise PlotError(f"{run_dir} has no trials.parquet (not a comanwalk run, or no trial yet)")
    try:
        return pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises many kinds
        raise PlotError(f"{path} is not readable: {' '.join(str(exc).split())}") from None


def load_run_data(run_dir: str | Path) -> RunData:
    """Read a run directory for plotting (see the module docstring for what may be missing)."""
    run_dir = check_run_dir(run_dir)
    df = read_table(run_dir)
    meta = read_run_json(run_dir)
    cfg = _config_dict(meta)
    absent = [c for c in _REQUIRED if c not in df.columns]
    if absent:
        raise PlotError(f"{run_dir / 'trials.parquet'} lacks the column(s) {', '.join(absent)}")
    n_rows = len(df)
    if n_rows == 0:
        raise PlotError(f"{run_dir} has no trials yet")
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
        raise PlotError(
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

    from comanwalk.gait import EXTRA_PARAMETERS, GaitConfig

    names = _get(cfg, "gait", "extra_parameters", default=()) or ()
    extra, extra_bounds = {}, {}
    for name in names:
        if name not in EXTRA_PARAMETERS or name not in df.columns:
            raise PlotError(f"{run_dir}: the searched parameter {name!r} has no column")
        box = getattr(GaitConfig(), EXTRA_PARAMETERS[name])
        extra_bounds[name] = _pair(_get(cfg, "gait", EXTRA_PARAMETERS[name]), box)
        extra[name] = num(name)
    keep = np.isfinite(reward) & np.isfinite(step) & np.isfinite(sway)
    for values in extra.values():
        keep &= np.isfinite(values)
    if not keep.any():
        raise PlotError(f"{run_dir}: no trial has a finite reward, step size and sway")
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
    )


# --------------------------------------------------------------------------------------------
# Run figures
# --------------------------------------------------------------------------------------------


def reward_clim(reward: np.ndarray) -> tuple[float, float]:
    """Colour limits: the smallest and largest reward (widened by ±0.5 if they coincide)."""
    if reward.size == 0:
        return (0.0, 1.0)
    lo, hi = float(reward.min()), float(reward.max())
    return (lo - 0.5, hi + 0.5) if lo == hi else (lo, hi)


def plot_reward_vs_trial(run: RunData, out: str | Path | None = None) -> FigureData:
    """Figs. 7/9: reward per trial, the c₁ "did not fall" line and the running best."""
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(7.5, 4.2))
        panel = Panel()
        order = np.argsort(run.trial, kind="stable")
        t, r, f = run.trial[order], run.reward[order], run.fallen[order]
        scatter_series(
            ax,
            panel,
            "stable",
            t[~f],
            r[~f],
            label="did not fall",
            marker=M_STABLE,
            ids=t[~f],
            s=22,
            color=C_STABLE,
            zorder=3,
        )
        scatter_series(
            ax,
            panel,
            "fallen",
            t[f],
            r[f],
            label="fell (or not ok)",
            marker=M_FALLEN,
            ids=t[f],
            s=30,
            color=C_FALLEN,
            linewidths=1.3,
            zorder=3,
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
        ax.legend(loc="lower right", ncols=2)
        finish_panel(ax, panel)
        path = save_figure(fig, out)
        plt.close(fig)
    return FigureData("reward_vs_trial", title, path, {"main": panel})


#: The reward landscape draws the boxes of at most this many clusters (the largest).
MAX_DRAWN_CLUSTERS = 12


def _cluster_boxes(run: RunData, eps: float, min_samples: int) -> list[Box]:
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
    px = 0.01 * (run.step_bounds[1] - run.step_bounds[0])
    py = 0.01 * (run.sway_bounds[1] - run.sway_bounds[0])
    boxes = []
    for c in clusters:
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
                text=f"C{c.label} ({c.size})",
            )
        )
    return boxes


def _landscape_legend(ax, panel: Panel) -> list:
    """Legend entries in neutral colours (the points themselves are coloured by reward)."""
    from matplotlib.lines import Line2D

    grey = "#777777"
    handles = []
    if len(panel.series["stable"]):
        handles.append(
            Line2D(
                [], [], marker=M_STABLE, ls="", mfc=grey, mec="black", mew=0.4, label="did not fall"
            )
        )
    if len(panel.series["fallen"]):
        handles.append(
            Line2D([], [], marker=M_FALLEN, ls="", mec=grey, mew=1.4, label="fell (or not ok)")
        )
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
    if panel.boxes:
        handles.append(
            Rectangle(
                (0, 0),
                1,
                1,
                fill=False,
                ec=C_CLUSTER,
                ls="--",
                lw=1.2,
                label="stable cluster Ck (n trials)"
                + (
                    f", the {len(panel.drawn_boxes)} largest of {len(panel.boxes)}"
                    if len(panel.drawn_boxes) < len(panel.boxes)
                    else ""
                ),
            )
        )
    return handles


def plot_reward_landscape(
    run: RunData,
    out: str | Path | None = None,
    *,
    eps: float = 0.08,
    min_samples: int = 1,
) -> FigureData:
    """Figs. 8/10: the trials in the gait box coloured by reward, falls as ×, the clusters.

    Args:
        run: the loaded run.
        out: file to write (``None``: do not save).
        eps, min_samples: clustering of the stable trials (see :mod:`comanwalk.clusters`).
    """
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(7.5, 5.2))
        panel = Panel()
        clim = reward_clim(run.reward)
        norm = Normalize(vmin=clim[0], vmax=clim[1])
        st, fa = run.stable, run.fallen
        art = scatter_series(
            ax,
            panel,
            "stable",
            run.step[st],
            run.sway[st],
            label="did not fall",
            marker=M_STABLE,
            ids=run.trial[st],
            c=run.reward[st],
            cmap=CMAP,
            norm=norm,
            s=36,
            edgecolors="black",
            linewidths=0.4,
            zorder=3,
            clip_on=False,
        )
        art_f = scatter_series(
            ax,
            panel,
            "fallen",
            run.step[fa],
            run.sway[fa],
            label="fell (or not ok)",
            marker=M_FALLEN,
            ids=run.trial[fa],
            c=run.reward[fa],
            cmap=CMAP,
            norm=norm,
            s=38,
            linewidths=1.4,
            zorder=3,
            clip_on=False,
        )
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
        # Draw at most MAX_DRAWN_CLUSTERS boxes, the largest clusters first (a 5-D search
        # can have dozens of single-trial clusters, which would bury the figure).
        drawn = sorted(panel.boxes, key=lambda b: (-len(b.members), b.label))
        drawn = sorted(drawn[:MAX_DRAWN_CLUSTERS], key=lambda b: b.label)
        panel.drawn_boxes = drawn
        for i, box in enumerate(drawn):
            ax.add_patch(
                Rectangle(
                    (box.x0, box.y0),
                    box.x1 - box.x0,
                    box.y1 - box.y0,
                    fill=False,
                    edgecolor=C_CLUSTER,
                    linestyle="--",
                    linewidth=1.2,
                    zorder=5,
                    label="clusters of stable trials" if i == 0 else None,
                )
            )
            ax.annotate(
                box.text,
                (box.x0, box.y1),
                xytext=(0, 2),
                textcoords="offset points",
                fontsize=8.5,
                ha="left",
                va="bottom",
                zorder=6,
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8},
            )
        mappable = art if st.any() else art_f
        mappable.set_clim(*clim)
        panel.clim = tuple(float(v) for v in mappable.get_clim())
        cbar = fig.colorbar(mappable, ax=ax, pad=0.02)
        panel.colorbar_label = "reward R(\u03b8) [points]"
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
        ax.legend(
            handles=_landscape_legend(ax, panel),
            loc="upper center",
            bbox_to_anchor=(0.5, -0.11),
            ncols=4,
            frameon=False,
            handletextpad=0.3,
            columnspacing=1.2,
        )
        if not st.any():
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
        PlotError: missing or empty run directory, no ``trials.parquet``, no trial, a required
            column missing, an unknown format.
    """
    fmt = str(fmt).lower().lstrip(".")
    if fmt not in FORMATS:
        raise PlotError(f"unknown format {fmt!r}: choose one of {', '.join(FORMATS)}")
    run = load_run_data(run_dir)
    out_dir = run.run_dir if out_dir is None else Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise PlotError(f"output {out_dir} exists and is not a directory")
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
        pattern: a :class:`comanwalk.pattern.Pattern`.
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
            from comanwalk.sim import SimConfig

            settle_s = SimConfig().settle_s
        for key in ("t", "com", "cop"):
            if key not in measured:
                raise PlotError(f"measured traces lack {key!r}")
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
