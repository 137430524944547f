"""Which of a search's stable gaits keep walking (``make steady``): the gait box of each run
with its stable gaits marked by what a long walk made of them, and the gaits whose stride
map was analysed (docs/beyond_the_paper.md "Steady gaits").

One panel per run (step size × sway, the axes of the paper's Figs. 7 and 9): every trial of
the search as a small grey dot, each stable gait by its verdict over the longest walk
(``comanwalk verify``: persists, changes outcome, falls), and the stride-map gaits
(``comanwalk stride``, the mid-stance section) as stars, filled when steady (periodic,
converged, every multiplier inside the unit circle), open when not.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from comanwalk.figures.kit import (
    C_FALLEN,
    C_REF,
    FigureData,
    Panel,
    finish_panel,
    new_figure,
    save_figure,
    scatter_series,
    styled,
)
from comanwalk.gait.parameters import LATERAL_SWAY, STEP_SIZE

__all__ = ["plot_persistence"]

#: Colour and marker of each verdict of the longest walk.
VERDICT_STYLE = {
    "persists": ("#2ca02c", "o", "persists"),
    "changes outcome": ("#ff7f0e", "s", "changes outcome"),
    "falls": (C_FALLEN, "x", "falls"),
}


def plot_persistence(panels: list[tuple[str, Path]], out: str | Path | None = None) -> FigureData:
    """A panel per ``(title, run directory)``: its trials, its stable gaits by the verdict of
    its longest ``verify`` walk (``RUN/verify/verify.json``) and its stride-map gaits
    (``RUN/stride/*.json``)."""
    import pandas as pd

    with styled():
        fig, axes = new_figure(figsize=(4.2 * len(panels), 4.4), ncols=len(panels), squeeze=False)
        data = FigureData("persistence", "Do the stable gaits keep walking?", None, {})
        for ax, (title, run) in zip(axes[0], panels, strict=True):
            run = Path(run)
            panel = Panel()
            trials = pd.read_parquet(run / "trials.parquet")
            scatter_series(ax, panel, "trials", 100 * trials["step_size_m"],
                           100 * trials["lateral_sway_m"], label="trial", marker=".",
                           color="#c8c8c8", s=12, ids=trials["trial"])  # fmt: skip
            doc = json.loads((run / "verify" / "verify.json").read_text())
            longest = str(max(doc["steps"]))
            for verdict, (color, marker, words) in VERDICT_STYLE.items():
                gaits = [g for g in doc["gaits"] if g["walks"][longest]["verdict"] == verdict]
                scatter_series(
                    ax, panel, verdict,
                    [100 * g["step_size_m"] for g in gaits],
                    [100 * g["lateral_sway_m"] for g in gaits],
                    label=f"{words} over {longest} steps ({len(gaits)})", marker=marker,
                    color=color, s=22, ids=[g["trial"] for g in gaits],
                )  # fmt: skip
            strides = [json.loads(p.read_text()) for p in sorted((run / "stride").glob("*.json"))]
            strides = [d for d in strides if d["spec"]["section"] == "mid-stance"]
            for steady in (True, False):
                pick = [d for d in strides if bool(d["steady"]) == steady]
                xy = np.array([[100 * v for v in d["spec"]["theta"].values()][:2] for d in pick])
                xy = xy.reshape(-1, 2)
                scatter_series(
                    ax, panel, "steady" if steady else "not steady", xy[:, 0], xy[:, 1],
                    label=f"stride map: {'steady' if steady else 'not shown steady'} ({len(pick)})",
                    marker="*", s=190, edgecolors="black", linewidths=0.8,
                    facecolors="gold" if steady else "none", ids=[d["spec"]["trial"] for d in pick],
                )  # fmt: skip
            ax.set_title(title)
            ax.set_xlabel(f"{STEP_SIZE.words} [cm]")
            ax.set_ylabel(f"{LATERAL_SWAY.words} [cm]")
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False,
                      fontsize=7.5, ncols=1, labelcolor=C_REF)  # fmt: skip
            finish_panel(ax, panel)
            data.panels[title] = panel
        fig.suptitle(data.title)
        data.path = save_figure(fig, out)
    data.figure = fig
    return data
