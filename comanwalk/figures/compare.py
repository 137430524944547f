"""The figure of ``comanwalk compare``: RLPF against the baselines, trial by trial.

Two panels against the trial number, per method: the best reward of eq. (4) found so far
and the share of stable trials so far, the median over the seeds with the interquartile
band (:func:`compare_curves`). Drawn off-screen (no pyplot); written only when given a path.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from comanwalk.config import Config
from comanwalk.outcome.criteria import stable_mask

__all__ = ["COLOURS", "compare_curves", "plot_compare"]

#: The colour of each method.
COLOURS = {
    "rlpf": "#1f77b4",
    "random": "#7f7f7f",
    "cmaes": "#d62728",
    "tpe": "#2ca02c",
    "mapelites": "#9467bd",
}


def compare_curves(trials: dict[tuple[str, int], pd.DataFrame], methods: Sequence[str]) -> dict:
    """Per method: trial numbers and (median, q25, q75) over the seeds of the best reward so
    far (``"best"``) and of the share of stable trials so far (``"share"``), up to the
    shortest search; ``trials`` maps (method, seed) to the search's stored rows."""
    out = {}
    for method in methods:
        frames = [df for (m, _), df in sorted(trials.items()) if m == method and len(df)]
        if not frames:
            continue
        n = min(len(df) for df in frames)
        best = np.array([np.maximum.accumulate(df["reward"].to_numpy(float)[:n]) for df in frames])
        share = np.array([np.cumsum(stable_mask(df)[:n]) / np.arange(1, n + 1) for df in frames])
        out[method] = {
            "trial": np.arange(1, n + 1),
            "best": np.percentile(best, [50, 25, 75], axis=0),
            "share": np.percentile(share, [50, 25, 75], axis=0),
            "seeds": len(frames),
        }
    return out


def plot_compare(
    trials: dict[tuple[str, int], pd.DataFrame],
    methods: Sequence[str],
    cfg: Config,
    out: str | Path | None = None,
):
    """Best reward so far and stable share so far against trial number, per method.

    Median over seeds with the interquartile band; the dashed line is the stability threshold
    ``c1`` of eq. (4) (a reward above it did not fall). Returns the
    :class:`~matplotlib.figure.Figure` (two axes); writes it to ``out`` (PNG, 120 dpi) when
    given.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from comanwalk.runs.store import write_figure

    curves = compare_curves(trials, methods)
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax_best, ax_share = fig.subplots(1, 2)
    for method, c in curves.items():
        colour = COLOURS.get(method)
        label = f"{method} ({c['seeds']} seed{'s' if c['seeds'] != 1 else ''})"
        for ax, key in ((ax_best, "best"), (ax_share, "share")):
            med, lo, hi = c[key]
            ax.plot(c["trial"], med, color=colour, label=label, lw=1.6)
            if c["seeds"] > 1:
                ax.fill_between(c["trial"], lo, hi, color=colour, alpha=0.18, lw=0)
    if cfg.reward.reading == "additive":
        ax_best.axhline(cfg.reward.c1, color="#444444", ls="--", lw=0.8, label="stable (R > c1)")
    ax_best.set(
        xlabel="trial",
        ylabel="best reward so far (eq. 4)",
        title=f"best reward so far, V_d = {cfg.run.speed_mps:g} m/s",
    )
    ax_share.set(
        xlabel="trial", ylabel="share of stable trials so far", title="stable trials", ylim=(0, 1)
    )
    for ax in (ax_best, ax_share):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    fig.text(0.01, 0.01, "median over seeds, band: 25-75 %", fontsize=7, color="#444444")
    if out is not None:
        write_figure(fig, out, dpi=120)
    return fig
