"""The figures of the servo study (:mod:`comanwalk.tools.servos`): the outcome map of each
servo side by side at one speed, and how the stable and walking regions move when an
unsourced value changes. Drawn off-screen with :mod:`comanwalk.figures.kit`; written only
when given a path.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from comanwalk.figures import kit
from comanwalk.gait.parameters import LATERAL_SWAY, STEP_SIZE
from comanwalk.outcome.criteria import outcomes

__all__ = ["plot_outcome_maps", "plot_sensitivity"]

#: Colour of each outcome on the maps.
_COLOURS = {
    "walk": "#1a9850",
    "creep": "#fdae61",
    "shuffle": "#9e9ac8",
    "stand": "#4575b4",
    "fall": "#d73027",
    "infeasible": "#7f7f7f",
    "failed": "#000000",
    "timeout": "#000000",
}

_SERVO_WORDS = {
    "paper": "paper: motor-position PID (§3)",
    "compensated": "compensated (extension)",
    "link": "link-position PID (extension)",
}


def plot_outcome_maps(
    stores: Mapping[str, pd.DataFrame], speed_mps: float, out: str | Path | None = None
) -> kit.FigureData:
    """One panel per servo (``stores``: servo → the trials of its grid): every grid point in
    step size × lateral sway [m], marked and coloured by its outcome."""
    names = list(stores)
    fig, axes = kit.new_figure(figsize=(4.6 * len(names), 4.4), ncols=len(names), sharey=True)
    axes = np.atleast_1d(axes)
    panels = {}
    with kit.styled():
        for ax, servo in zip(axes, names, strict=True):
            df = stores[servo]
            kinds = outcomes(df)
            panel = kit.Panel()
            for kind, (marker, words) in kit.OUTCOME_STYLE.items():
                sel = kinds == kind
                if not sel.any():
                    continue
                ax.scatter(
                    df["step_size_m"][sel],
                    df["lateral_sway_m"][sel],
                    marker=marker,
                    s=22,
                    color=_COLOURS[kind],
                    label=f"{words} ({int(sel.sum())})",
                )
            ax.set_title(_SERVO_WORDS.get(servo, servo), fontsize=10)
            ax.set_xlabel(STEP_SIZE.label)
            ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
            panels[servo] = panel
        axes[0].set_ylabel(LATERAL_SWAY.label)
        title = f"Outcome of each gait by servo — V_d = {speed_mps:g} m/s"
        fig.suptitle(title)
        path = kit.save_figure(fig, out)
    return kit.FigureData("servo_maps", title, path, panels, fig)


def plot_sensitivity(
    sensitivity: Mapping[str, Mapping[str, dict]], out: str | Path | None = None
) -> kit.FigureData:
    """For each servo and variation (``sensitivity``: servo → variant → the numbers of
    :func:`comanwalk.tools.servos.classify`): the share of the grid that walks and the
    stable and walking step ranges [m], the baseline first."""
    servos = list(sensitivity)
    variants = list(next(iter(sensitivity.values())))
    y = np.arange(len(variants))
    fig, axes = kit.new_figure(figsize=(11.0, 0.35 * len(variants) + 2.0), ncols=2, sharey=True)
    with kit.styled():
        height = 0.8 / max(1, len(servos))
        for k, servo in enumerate(servos):
            rows = [sensitivity[servo].get(v) for v in variants]
            share = [np.nan if r is None else r["share_walking"] for r in rows]
            offset = (k - (len(servos) - 1) / 2) * height
            axes[0].barh(y + offset, share, height=height, label=servo)
            for j, r in enumerate(rows):
                if r is None:
                    continue
                for key, lw in (("stable_step_range_m", 1.5), ("walking_step_range_m", 4.0)):
                    rng = r[key]
                    if rng is not None:
                        # a marker at each end, so that a range of one step shows too
                        axes[1].plot(
                            rng, [y[j] + offset] * 2, lw=lw, color=f"C{k}", marker="|", ms=2 * lw
                        )
        axes[0].set_yticks(y, variants)
        axes[0].invert_yaxis()
        axes[0].set_xlabel("share of the 8 × 8 grid that walks")
        axes[0].legend(fontsize=8)
        axes[1].set_xlabel(f"{STEP_SIZE.label}: stable range (thin), walking range (thick)")
        title = "How the stable and walking regions move with the unsourced values (0.05 m/s)"
        fig.suptitle(title)
        path = kit.save_figure(fig, out)
    return kit.FigureData("servo_sensitivity", title, path, {}, fig)
