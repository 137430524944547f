"""The figure of ``comanwalk robustness`` (:mod:`comanwalk.analysis.robustness`): the gait ×
variant table as a grid of cells coloured by outcome, with the achieved speed V in each.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.patches import Patch

from comanwalk.figures import kit

if TYPE_CHECKING:
    from comanwalk.analysis.robustness import RobustnessResult

__all__ = ["OUTCOME_COLOURS", "plot_robustness"]

#: The colour of each cell value (:data:`comanwalk.analysis.robustness.OUTCOMES` and ``n/a``).
OUTCOME_COLOURS = {
    "walks": "#2ca02c",
    "creeps": "#bcbd22",
    "falls": "#d62728",
    "infeasible": "#7f7f7f",
    "failed": "#9467bd",
    "n/a": "#ffffff",
}


def plot_robustness(
    result: RobustnessResult, out: str | Path | None = None, *, ax=None
) -> kit.FigureData:
    """The table as a grid: one row per gait, one column per variant, coloured by outcome,
    with V [m/s] in each cell (the outcome's name where there is no speed).

    Drawn into ``ax`` if given, else into a new off-screen figure sized to the table; written
    to ``out`` only when given. The panel's notes list each gait's row of outcomes.
    """
    keys = list(OUTCOME_COLOURS)
    grid = np.array(
        [
            [keys.index(result.outcomes.loc[g.trial, v.name]) for v in result.variants]
            for g in result.gaits
        ],
        dtype=float,
    )
    n_v, n_g = len(result.variants), len(result.gaits)
    with kit.styled():
        fig, ax = kit.new_figure(ax, figsize=(max(6.0, 0.85 * n_v + 2.5), 0.55 * n_g + 2.2))
        panel = kit.Panel()
        ax.imshow(
            grid,
            cmap=ListedColormap([OUTCOME_COLOURS[k] for k in keys]),
            vmin=-0.5,
            vmax=len(keys) - 0.5,
            aspect="auto",
        )
        for i, g in enumerate(result.gaits):
            for j, v in enumerate(result.variants):
                o = result.outcomes.loc[g.trial, v.name]
                s = result.speeds.loc[g.trial, v.name]
                txt = f"{s:.3f}" if o in ("walks", "creeps", "falls") and math.isfinite(s) else o
                ax.text(j, i, txt, ha="center", va="center", fontsize=7.5)
        ax.set_xticks(range(n_v), [v.name for v in result.variants], rotation=40, ha="right")
        ax.set_yticks(range(n_g), [g.label for g in result.gaits])
        ax.grid(False)
        ax.set_title(
            f"Robustness of the stable gaits to model changes (V in m/s; "
            f"V_d = {result.speed_mps:g} m/s)"
        )
        ax.legend(
            handles=[Patch(fc=OUTCOME_COLOURS[k], ec="black", lw=0.5, label=k) for k in keys],
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            frameon=False,
        )
        panel.notes = [f"{g.trial}: {list(result.outcomes.loc[g.trial])}" for g in result.gaits]
        kit.finish_panel(ax, panel)
        path = kit.save_figure(fig, out)
    return kit.FigureData("robustness", panel.title, path, {"main": panel}, figure=fig)
