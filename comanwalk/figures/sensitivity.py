"""The figure of ``comanwalk sensitivity`` (:mod:`comanwalk.analysis.sensitivity`): the run's
reward landscape (its stored trials) with the scan lines through each cluster's centre and
their stable intervals; for a search with extra parameters the projection onto step size ×
sway and a second panel of the interval widths per parameter.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.colors import Normalize
from matplotlib.lines import Line2D
from matplotlib.ticker import PercentFormatter

from comanwalk.analysis.scan import AXES, label, unit
from comanwalk.figures import kit
from comanwalk.gait.parameters import LATERAL_SWAY, STEP_SIZE

if TYPE_CHECKING:
    from comanwalk.analysis.sensitivity import SensitivityResult

__all__ = ["plot_sensitivity", "plot_widths"]

_CLUSTER_COLOURS = ("#d62728", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf")


def _colour(i: int) -> str:
    return _CLUSTER_COLOURS[i % len(_CLUSTER_COLOURS)]


def _stored_trials(ax, panel: kit.Panel, run, norm):
    """The run's stored trials coloured by reward; returns the two artists."""
    st, fa = run.stable, run.fallen
    common = dict(cmap=kit.CMAP, norm=norm, zorder=3, clip_on=False)
    art = kit.scatter_series(
        ax,
        panel,
        "stable",
        run.step[st],
        run.sway[st],
        label="stored: did not fall",
        marker=kit.M_STABLE,
        ids=run.trial[st],
        c=run.reward[st],
        s=30,
        edgecolors="black",
        linewidths=0.4,
        **common,
    )
    art_f = kit.scatter_series(
        ax,
        panel,
        "fallen",
        run.step[fa],
        run.sway[fa],
        label="stored: fell",
        marker=kit.M_FALLEN,
        ids=run.trial[fa],
        c=run.reward[fa],
        s=32,
        linewidths=1.2,
        alpha=0.7,
        **common,
    )
    return art, art_f


def _probes(ax, panel: kit.Panel, result: SensitivityResult) -> None:
    """The probes along step size and sway (those along the extras project onto the
    centre), passing and failing."""
    probes = [p for p in result.probes if p["role"] != "centre" and p["axis"] in AXES]
    ok = np.array([bool(p["passes"]) for p in probes], dtype=bool)
    px = np.array([p["step_size_m"] for p in probes], dtype=float)
    py = np.array([p["lateral_sway_m"] for p in probes], dtype=float)
    common = dict(zorder=6, clip_on=False)
    kit.scatter_series(
        ax,
        panel,
        "probes_pass",
        px[ok] if ok.size else [],
        py[ok] if ok.size else [],
        label=f"probe passes ({result.criterion})",
        marker="o",
        s=11,
        facecolors="white",
        edgecolors="black",
        linewidths=0.6,
        **common,
    )
    kit.scatter_series(
        ax,
        panel,
        "probes_fail",
        px[~ok] if ok.size else [],
        py[~ok] if ok.size else [],
        label="probe fails",
        marker="x",
        s=16,
        color="black",
        linewidths=0.9,
        **common,
    )


def _legend_handles(criterion: str) -> list:
    grey = "#777777"
    return [
        Line2D(
            [], [], marker="o", ls="", mfc=grey, mec="black", mew=0.4, label="stored: did not fall"
        ),
        Line2D([], [], marker="x", ls="", mec=grey, mew=1.2, label="stored: fell"),
        Line2D(
            [],
            [],
            marker="o",
            ls="",
            ms=4,
            mfc="white",
            mec="black",
            mew=0.6,
            label=f"probe passes ({criterion})",
        ),
        Line2D([], [], marker="x", ls="", ms=4, mec="black", mew=0.9, label="probe fails"),
    ]


def _intervals(ax, panel: kit.Panel, result: SensitivityResult, handles: list) -> None:
    """Per scanned cluster: its step and sway intervals (lines through the centre), the
    centre, a legend entry and a note with the width fractions."""
    names = tuple(result.names)
    line = dict(label="", linewidth=3.2, alpha=0.75, solid_capstyle="butt", zorder=5)
    for i, c in enumerate(result.clusters):
        if not c.axes:
            continue
        colour = _colour(i)
        s_int, a_int = c.axes[AXES[0]].interval_m, c.axes[AXES[1]].interval_m
        kit.line_series(
            ax, panel, f"interval_C{c.label}_step", s_int, (c.centre[1],) * 2, color=colour, **line
        )
        kit.line_series(
            ax, panel, f"interval_C{c.label}_sway", (c.centre[0],) * 2, a_int, color=colour, **line
        )
        kit.scatter_series(
            ax,
            panel,
            f"centre_C{c.label}",
            [c.centre[0]],
            [c.centre[1]],
            label="",
            marker=kit.M_BEST,
            s=200,
            facecolors=colour,
            edgecolors="black",
            linewidths=0.8,
            zorder=7,
            clip_on=False,
        )
        ratio = "—" if c.sway_to_step_ratio is None else f"{c.sway_to_step_ratio:.2f}"
        extras = "".join(
            f", {label(n)} {c.axes[n].width_fraction:.0%}" for n in names[2:] if n in c.axes
        )
        text = (
            f"C{c.label} (trial {c.trial}): step {c.axes[AXES[0]].width_fraction:.0%}, "
            f"sway {c.axes[AXES[1]].width_fraction:.0%}{extras} of range, ratio {ratio}"
        )
        handles.append(Line2D([], [], color=colour, lw=3.2, alpha=0.75, label=text))
        panel.notes.append(text)
    panel.notes += [f"C{c.label}: {c.note}" for c in result.clusters if c.note]


def _title(result: SensitivityResult, run) -> str:
    names = tuple(result.names)
    projection = ""
    if len(names) > 2:
        projection = (
            f"\nprojection of the {len(names)}-D search onto step size \u00d7 sway "
            f"(the other parameters at each centre's values)"
        )
    return (
        f"Local sensitivity: stable intervals along each axis (criterion {result.criterion}, "
        f"{result.resolution:.0%} steps){projection}\n{run.title_suffix()}"
    )


def _landscape(fig, ax, result: SensitivityResult, run) -> kit.Panel:
    """The main panel: stored trials, probes, intervals, the colour bar, title and legend."""
    panel = kit.Panel()
    clim = kit.reward_clim(run.reward)
    art, art_f = _stored_trials(ax, panel, run, Normalize(vmin=clim[0], vmax=clim[1]))
    _probes(ax, panel, result)
    handles = _legend_handles(result.criterion)
    _intervals(ax, panel, result, handles)
    mappable = art if run.stable.any() else art_f
    mappable.set_clim(*clim)
    panel.clim = tuple(float(v) for v in mappable.get_clim())
    cbar = fig.colorbar(mappable, ax=ax, pad=0.02)
    panel.colorbar_label = "reward R(\u03b8) [points]"
    cbar.set_label(panel.colorbar_label)
    ax.set_xlim(*result.bounds[0])
    ax.set_ylim(*result.bounds[1])
    ax.set_xlabel(STEP_SIZE.label)
    ax.set_ylabel(LATERAL_SWAY.label)
    ax.set_title(_title(result, run), fontsize=10)
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.11),
        ncols=2,
        frameon=False,
        fontsize=8,
    )
    kit.finish_panel(ax, panel)
    return panel


def plot_sensitivity(
    result: SensitivityResult, out: str | Path | None = None, *, ax=None, widths_ax=None
) -> kit.FigureData:
    """The run's reward landscape (stored trials) with the scan lines and stable intervals.

    Panel ``main`` — series: ``stable`` / ``fallen`` (the stored trials), ``probes_pass`` /
    ``probes_fail`` (the probes along step size and sway), and per scanned cluster k
    ``interval_C{k}_step`` / ``interval_C{k}_sway`` (the stable interval, a line through the
    centre) and ``centre_C{k}``. When the run searches extra parameters the panel is the
    projection onto step size × sway (the stored trials at any value of the extras; the
    probes along the extra axes, which project onto the centre, are not drawn) and a second
    panel ``widths`` (:func:`plot_widths`) shows the width of every axis' stable interval.

    Args:
        result: the scan (:func:`comanwalk.analysis.sensitivity.scan_sensitivity`); the run's
            stored trials are read from ``result.run_dir``.
        out: the file to write (format from the suffix); ``None``: nothing is written.
        ax: draw the main panel into this axes (default: a new off-screen figure, with a
            second axes for the widths when extra parameters are searched).
        widths_ax: with ``ax``, the axes for the ``widths`` panel (N-D searches; without it
            that panel is not drawn).

    Returns:
        The :class:`~comanwalk.figures.kit.FigureData` (its ``figure`` the drawn figure).
    """
    from comanwalk.figures.rundata import load_run_data

    run = load_run_data(result.run_dir)
    n_d = len(result.names) > 2
    with kit.styled():
        if ax is not None:
            fig, bx = ax.figure, widths_ax
        elif n_d:
            fig, (ax, bx) = kit.new_figure(
                figsize=(13.5, 5.6), ncols=2, gridspec_kw={"width_ratios": (1.45, 1.0)}
            )
        else:
            (fig, ax), bx = kit.new_figure(figsize=(7.5, 5.6)), None
        panels = {"main": _landscape(fig, ax, result, run)}
        if n_d and bx is not None:
            panels["widths"] = _width_bars(bx, result)
        path = kit.save_figure(fig, out)
    return kit.FigureData("sensitivity", panels["main"].title, path, panels, figure=fig)


def _width_bars(ax, result: SensitivityResult) -> kit.Panel:
    """Bars of the width fraction of every axis' stable interval, grouped by axis, one colour
    per scanned cluster (as in the landscape); hatched where an end reached the box edge.
    Series ``width_C{k}`` per scanned cluster k: x the bar positions, y the width fractions in
    the order of ``result.names``."""
    panel = kit.Panel()
    names = tuple(result.names)
    scanned = [(i, c) for i, c in enumerate(result.clusters) if c.axes]
    x = np.arange(len(names), dtype=float)
    w = 0.8 / max(1, len(scanned))
    for j, (i, c) in enumerate(scanned):
        xs = x - 0.4 + w * (j + 0.5)
        ys = np.array([c.axes[n].width_fraction for n in names], dtype=float)
        bars = ax.bar(
            xs,
            ys,
            width=w,
            color=_colour(i),
            alpha=0.75,
            edgecolor="black",
            linewidth=0.6,
            label=f"C{c.label} (trial {c.trial})",
            zorder=3,
        )
        for patch, n in zip(bars.patches, names, strict=True):
            if any(c.axes[n].censored):
                patch.set_hatch("//")
        panel.series[f"width_C{c.label}"] = kit.Series(
            x=np.asarray(xs, dtype=float), y=ys, label=f"C{c.label}", kind="bar"
        )
    ax.set_xticks(x, [f"{label(n).replace(' ', chr(10))}\n[{unit(n)}]" for n in names])
    ax.set_xlim(-0.6, len(names) - 0.4)
    ax.set_ylim(0.0, 1.0)
    ax.yaxis.set_major_formatter(PercentFormatter(1.0))
    ax.set_ylabel("width of the stable interval [fraction of the axis' range]")
    ax.set_title(
        "Width of the stable interval per parameter\n(hatched: an end at the box edge, censored)",
        fontsize=10,
    )
    if scanned:
        ax.legend(loc="upper right", frameon=False, fontsize=8)
    kit.finish_panel(ax, panel)
    return panel


def plot_widths(
    result: SensitivityResult, out: str | Path | None = None, *, ax=None
) -> kit.FigureData:
    """The ``widths`` panel of :func:`plot_sensitivity` alone: the width of every parameter's
    stable interval as a fraction of its range, per scanned cluster (any dimension)."""
    with kit.styled():
        fig, ax = kit.new_figure(ax, figsize=(6.0, 5.6))
        panel = _width_bars(ax, result)
        path = kit.save_figure(fig, out)
    return kit.FigureData("sensitivity_widths", panel.title, path, {"widths": panel}, figure=fig)
