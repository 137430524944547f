"""The gait map of a sweep (``gait_map.png``): step size against speed.

Per speed (:class:`comanwalk.runs.gait_map.GaitMap`): the stable and walking step ranges as
bars, every stable trial's step as a notch, the most efficient step (lowest cost of
transport) and the best-reward step; the constant-period guide lines L = V·T (the pattern's
step period is T = L / V_d) and the two fitted models of the most efficient step length
(:func:`comanwalk.runs.gait_map.fit_models`). Drawn with :mod:`comanwalk.figures.kit`
off-screen; written only when given a path.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from comanwalk.figures import kit
from comanwalk.gait.parameters import STEP_SIZE
from comanwalk.outcome.criteria import WALKING_RULE
from comanwalk.runs.gait_map import DEFAULT_PERIODS_S, GaitMap

__all__ = ["plot_gait_map"]

_C_STABLE_BAR = "#9ecae1"
_C_WALKING_BAR = "#08519c"
_C_LINE_FIT = "#9467bd"
_C_PERIOD_FIT = "#ff7f0e"


def _bars(entries, ranges) -> tuple[np.ndarray, np.ndarray]:
    """x, y of vertical bars as one polyline broken by NaN: (V, lo), (V, hi), NaN, …"""
    x, y = [], []
    for e, r in zip(entries, ranges, strict=True):
        if r is not None:
            x += [e.speed_mps, e.speed_mps, np.nan]
            y += [r[0], r[1], np.nan]
    return np.asarray(x, dtype=float), np.asarray(y, dtype=float)


def _guides(ax, panel, xs, periods_s, xmax, top) -> None:
    """The lines L = V·T, labelled where they leave the axes (``top``: the upper y limit)."""
    for T in periods_s:
        kit.line_series(
            ax,
            panel,
            f"period_{T:g}",
            xs,
            xs * T,
            label="",
            color=kit.C_REF,
            linestyle=":",
            linewidth=0.9,
            zorder=1,
        )
        # label where the line leaves the axes (top edge or right edge)
        xe = min(xmax, top / T)
        ax.annotate(
            f"T = {T:g} s",
            (xe, xe * T),
            xytext=(-3, -3),
            textcoords="offset points",
            ha="right",
            va="top",
            fontsize=7.5,
            color=kit.C_REF,
        )


def _ranges(ax, panel, entries) -> None:
    """The stable and walking step ranges, one bar per speed."""
    x, y = _bars(entries, [e.stable_step_range_m for e in entries])
    art = kit.line_series(
        ax,
        panel,
        "stable_range",
        x,
        y,
        label="stable step range",
        color=_C_STABLE_BAR,
        linewidth=10,
        solid_capstyle="butt",
        marker="_",
        markersize=10,
        markeredgewidth=1.5,
        zorder=2,
    )
    if not np.isfinite(x).any():  # nothing to show: keep it out of the legend
        art.set_label("_nolegend_")
    x, y = _bars(entries, [e.walking_step_range_m for e in entries])
    art = kit.line_series(
        ax,
        panel,
        "walking_range",
        x,
        y,
        label=f"walking step range ({WALKING_RULE})",
        color=_C_WALKING_BAR,
        linewidth=4,
        solid_capstyle="butt",
        marker="_",
        markersize=7,
        markeredgewidth=1.5,
        zorder=3,
    )
    if not np.isfinite(x).any():  # nothing to show: keep it out of the legend
        art.set_label("_nolegend_")


def _picks(ax, panel, entries, lo_b) -> None:
    """Every stable step, the most efficient and best-reward steps, the speeds without a
    stable gait (at the box's lower edge ``lo_b``)."""
    sx = np.concatenate([np.full(e.stable_steps_m.size, e.speed_mps) for e in entries])
    sy = np.concatenate([e.stable_steps_m for e in entries])
    kit.scatter_series(
        ax,
        panel,
        "stable_steps",
        sx,
        sy,
        label="stable trials (their steps)",
        marker="_",
        s=160,  # wider than the bars: every trial shows as a notch
        color="black",
        alpha=0.6,
        linewidths=0.8,
        zorder=4,
    )
    for among, face in (("walking", kit.C_BEST), ("stable", "white")):
        mine = [e for e in entries if e.efficient_among == among]
        kit.scatter_series(
            ax,
            panel,
            f"efficient_{among}",
            [e.speed_mps for e in mine],
            [e.most_efficient.step_size_m for e in mine],
            label=f"lowest cost of transport ({among} gaits)",
            marker=kit.M_BEST,
            ids=[e.most_efficient.trial for e in mine],
            s=150,
            facecolors=face,
            edgecolors="black",
            linewidths=0.8,
            zorder=6,
        )
    best = [e for e in entries if e.best is not None]
    kit.scatter_series(
        ax,
        panel,
        "best_reward",
        [e.speed_mps for e in best],
        [e.best.step_size_m for e in best],
        label="best reward (eq. 4)",
        marker="+",
        ids=[e.best.trial for e in best],
        s=60,
        color=kit.C_REF,
        linewidths=1.2,
        zorder=5,
    )
    none = [e for e in entries if e.n_stable == 0]
    kit.scatter_series(
        ax,
        panel,
        "no_stable",
        [e.speed_mps for e in none],
        [lo_b] * len(none),
        label="no stable gait",
        marker=kit.M_FALLEN,
        s=40,
        color=kit.C_FALLEN,
        linewidths=1.4,
        zorder=5,
        clip_on=False,
    )


def _fits(ax, panel, gm, xs) -> None:
    """The fitted models of the most efficient step length."""
    fp = gm.fits.get("constant_period")
    if fp is not None:
        kit.line_series(
            ax,
            panel,
            "fit_constant_period",
            xs,
            fp.predict(xs),
            label=(
                f"fit L = V\u00b7T*, T* = {fp.params['period_s']:.2f} s "
                f"(rms {fp.rms_m * 1e3:.1f} mm)"
            ),
            color=_C_PERIOD_FIT,
            linestyle="--",
            linewidth=1.4,
            zorder=4,
        )
    fl = gm.fits.get("line")
    if fl is not None:
        xl = np.linspace(float(fl.speeds_mps.min()), float(fl.speeds_mps.max()), 20)
        kit.line_series(
            ax,
            panel,
            "fit_line",
            xl,
            fl.predict(xl),
            label=(
                f"fit L = a + bV, a = {fl.params['intercept_m'] * 100:.1f} cm, "
                f"b = {fl.params['slope_s']:.2f} s (rms {fl.rms_m * 1e3:.1f} mm)"
            ),
            color=_C_LINE_FIT,
            linestyle="-",
            linewidth=1.4,
            zorder=4,
        )


def _finish(ax, panel, gm, entries, xmax, lo_b, hi_b, pad) -> str:
    """Limits, labels, title, notes and legend; returns the title."""
    ax.set_xlim(0.0, xmax)
    ax.set_ylim(lo_b - pad, hi_b + pad)
    ax.set_xlabel("desired speed V_d [m/s]")
    ax.set_ylabel(STEP_SIZE.label)
    trials = sorted({e.budget for e in entries})
    each = (
        f"{trials[0]} trials each" if len(trials) == 1 else "trials " + "/".join(map(str, trials))
    )
    title = f"Gait map \u2014 {len(entries)} speeds, {each}"
    ax.set_title(title)
    panel.notes.extend(gm.notes)
    kit.notes_below(ax, panel.notes, top=-0.12, spacing=0.05, fontsize=7.5)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return title


def plot_gait_map(
    gm: GaitMap,
    out: str | Path | None = None,
    *,
    periods_s: Sequence[float] = DEFAULT_PERIODS_S,
    ax=None,
) -> kit.FigureData:
    """Step size against speed: stable and walking step ranges, the most efficient step, the
    best-reward step, the guide lines L = V·T and the fitted models.

    Series (in the returned :class:`~comanwalk.figures.kit.FigureData`, which holds the
    Figure): ``"stable_range"`` and ``"walking_range"`` (vertical bars as one NaN-broken
    line: (V, min), (V, max), NaN, …), ``"stable_steps"`` (every stable trial),
    ``"efficient_walking"`` / ``"efficient_stable"`` (the most efficient step, by ``among``;
    ids = trial numbers), ``"best_reward"``, ``"no_stable"`` (speeds without a stable gait,
    at the box's lower edge), ``"period_<T>"`` (guide lines), ``"fit_constant_period"`` and
    ``"fit_line"``. Draws into ``ax`` if given (else a new 8 × 5 in figure); writes ``out``
    only when given.
    """
    entries = gm.entries
    v = np.array([e.speed_mps for e in entries], dtype=float)
    lo_b, hi_b = gm.step_bounds_m
    pad = 0.03 * (hi_b - lo_b)
    xmax = 1.12 * float(v.max())
    xs = np.linspace(0.0, xmax, 50)
    fig, ax = kit.new_figure(ax, figsize=(8.0, 5.0))
    with kit.styled():
        panel = kit.Panel()
        _guides(ax, panel, xs, periods_s, xmax, hi_b + pad)
        _ranges(ax, panel, entries)
        _picks(ax, panel, entries, lo_b)
        _fits(ax, panel, gm, xs)
        title = _finish(ax, panel, gm, entries, xmax, lo_b, hi_b, pad)
        kit.finish_panel(ax, panel)
        path = kit.save_figure(fig, out)
    return kit.FigureData("gait_map", title, path, {"main": panel}, fig)
