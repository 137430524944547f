"""Fig. 4 of the paper: the CoM and ZMP of a walking pattern, in the sagittal (x) and lateral
(y) planes against time (:func:`plot_pattern`).

Drawn: the planned CoM, the ZMP reference and the cart-table ZMP of the planned CoM
(:mod:`comanwalk.gait.pattern`), the footholds, the single-support intervals shaded, and
optionally the measured CoM and centre of pressure of a simulated trial, whose clock starts
the simulator's settle time before the plan's t = 0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from comanwalk.errors import UsageError
from comanwalk.figures import kit
from comanwalk.figures.kit import (
    C_BEST,
    C_FALLEN,
    C_STABLE,
    FigureData,
    Panel,
    finish_panel,
    line_series,
    save_figure,
    scatter_series,
)

__all__ = ["plot_pattern"]

#: The two panels: name, coordinate index, y label.
_PLANES = (("sagittal", 0, "x [m] (forward)"), ("lateral", 1, "y [m] (left)"))


def _measured(measured: Mapping[str, np.ndarray], settle_s: float | None, t_end_s: float):
    """The measured ``t`` [s] (on the plan's clock), ``com`` and ``cop`` [m] within the plan."""
    if settle_s is None:
        from comanwalk.sim.config import SimConfig

        settle_s = SimConfig().settle_s
    for key in ("t", "com", "cop"):
        if key not in measured:
            raise UsageError(f"measured lacks {key!r}")
    tm = np.asarray(measured["t"], dtype=float) - float(settle_s)
    keep = (tm >= -1e-9) & (tm <= t_end_s + 1e-9)
    return {
        "t": tm[keep],
        "com": np.asarray(measured["com"], dtype=float)[keep],
        "cop": np.asarray(measured["cop"], dtype=float)[keep],
    }


def _feet(pattern) -> dict[str, tuple[list, list, list]]:
    """Per side, (t [s], x [m], y [m]) of the foot at t = 0 and of each planned placement at
    its touch-down time."""
    half = 0.5 * pattern.config.foot_separation_m
    feet = {"left": ([0.0], [0.0], [half]), "right": ([0.0], [0.0], [-half])}
    for fs in pattern.footholds:
        ft, fx, fy = feet[fs.side]
        ft.append(fs.t_touchdown_s)
        fx.append(fs.x_m)
        fy.append(fs.y_m)
    return feet


def _draw_plane(ax, pattern, axis: int, meas: dict | None, feet: dict) -> Panel:
    """One plane (``axis`` 0: x, 1: y) of Fig. 4 into ``ax``; returns its panel."""
    panel = Panel()
    t = np.asarray(pattern.t, dtype=float)
    for i, (_side, t0, t1) in enumerate(pattern.swings):
        label = "single support" if i == 0 else None
        ax.axvspan(t0, t1, color="#bbbbbb", alpha=0.25, linewidth=0, zorder=0, label=label)
        panel.spans.append((float(t0), float(t1)))
    lines = [
        ("zmp_ref", t, pattern.zmp_ref[:, axis], "ZMP reference p_ref",
         {"color": "black", "linestyle": "--", "linewidth": 1.2, "zorder": 5}),
        ("zmp", t, pattern.zmp[:, axis], "ZMP of the cart-table p",
         {"color": "#ff7f0e", "linewidth": 2.6, "alpha": 0.8, "zorder": 2}),
        ("com", t, pattern.com[:, axis], "CoM (planned)",
         {"color": C_STABLE, "linewidth": 2.0, "zorder": 4}),
    ]  # fmt: skip
    if meas is not None:
        lines += [
            ("com_measured", meas["t"], meas["com"][:, axis], "CoM (measured)",
             {"color": "#9467bd", "linewidth": 1.3, "zorder": 5}),
            ("cop_measured", meas["t"], meas["cop"][:, axis], "centre of pressure (measured)",
             {"color": "#8c564b", "linewidth": 0.8, "alpha": 0.75, "zorder": 1}),
        ]  # fmt: skip
    for key, x, y, label, kw in lines:
        line_series(ax, panel, key, x, y, label=label, **kw)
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
    return panel


def plot_pattern(
    pattern,
    out: str | Path | None = None,
    measured: Mapping[str, np.ndarray] | None = None,
    *,
    settle_s: float | None = None,
    title: str | None = None,
    axes: Sequence | None = None,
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
        axes: two matplotlib axes (sagittal, lateral) to draw into, sharing their figure
            (default: a new figure of its own, which also gets the title and layout).

    Returns:
        The :class:`FigureData`; ``.figure`` is the drawn figure.
    """
    t = np.asarray(pattern.t, dtype=float)
    meas = None if measured is None else _measured(measured, settle_s, float(t[-1]))
    feet = _feet(pattern)
    if title is None:
        title = (
            f"CoM and ZMP (Fig. 4) \u2014 step {pattern.step_size_m:.3g} m, sway "
            f"{pattern.sway_m:.3g} m, V_d = {pattern.speed_mps:g} m/s, {pattern.n_steps} steps"
        )
    own = axes is None
    if own:
        fig, axes = kit.new_figure(figsize=(8.0, 6.4), nrows=2, ncols=1, sharex=True)
    else:
        if len(axes) != 2:
            raise UsageError(f"axes must hold 2 axes (sagittal, lateral), got {len(axes)}")
        fig = axes[0].figure
    panels: dict[str, Panel] = {}
    with kit.styled():
        for ax, (name, axis, ylabel) in zip(axes, _PLANES, strict=True):
            panels[name] = _draw_plane(ax, pattern, axis, meas, feet)
            ax.set_ylabel(ylabel)
            ax.set_title(f"{name} plane", fontsize=10, loc="left")
        axes[1].set_xlabel("time t [s]")
        axes[0].set_xlim(float(t[0]), float(t[-1]))
        handles, labels = axes[0].get_legend_handles_labels()
        if own:
            fig.suptitle(title, fontsize=11)
            fig.tight_layout()
        axes[1].legend(
            handles, labels, loc="upper center", ncols=4, bbox_to_anchor=(0.5, -0.2), frameon=False
        )
        for ax, panel in zip(axes, panels.values(), strict=True):
            finish_panel(ax, panel)
        path = save_figure(fig, out)
    return FigureData("pattern", title, path, panels, fig)
