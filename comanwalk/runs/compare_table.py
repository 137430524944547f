"""The table of ``comanwalk compare``: one row of figures per method, medians over seeds.

:func:`run_summary` reads one search's stored rows; :func:`table` takes the median of each
figure over a method's seeds; :func:`format_table` aligns it as text. The columns are
described in :mod:`comanwalk.runs.compare`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from comanwalk.config import Config
from comanwalk.outcome.tally import tally

__all__ = ["TABLE_COLUMNS", "format_table", "run_summary", "table"]

#: Columns of a table row, in order.
TABLE_COLUMNS = (
    "method",
    "seeds",
    "first_stable_trial",
    "stable_found",
    "best_reward",
    "stable_share",
    "clusters",
    "walking_share",
    "walking_clusters",
    "best_walking_cot",
    "sim_time_s",
    "wall_time_s",
    "optimizer_time_s",
)


def run_summary(trials: pd.DataFrame, cfg: Config) -> dict:
    """The per-search figures of the table (see the module docstring) from its stored rows
    (the counts and the best trial: the one run summary, :func:`comanwalk.outcome.tally.tally`)."""
    from comanwalk.search.clusters import cluster_rows

    names, bounds = cfg.gait.parameter_names, cfg.gait.bounds
    t = tally(trials)
    n, stable, walking, b = t.n, t.stable, t.walking, t.best
    rewards = trials["reward"].to_numpy(dtype=float)
    out: dict[str, Any] = {
        "trials": n,
        "first_stable_trial": int(trials["trial"].to_numpy()[stable][0]) if stable.any() else None,
        "n_stable": t.n_stable,
        "stable_share": float(stable.mean()) if n else None,
        "best_reward": None if b is None else float(rewards[b]),
        "best_trial": None if b is None else int(trials["trial"].iloc[b]),
        "best_stable": None if b is None else bool(stable[b]),
    }
    if b is not None:
        out["best_theta"] = [float(trials.iloc[b][name]) for name in names]
    clusters = cluster_rows(trials, names, bounds, stable)[0]
    out["clusters"] = len(clusters)
    out["cluster_centres"] = [list(c.centre) for c in clusters]
    # What a researcher picks from: the gaits that really walk, and the cheapest of them.
    out["n_walking"] = t.n_walking
    out["walking_share"] = float(walking.mean()) if n else None
    out["walking_clusters"] = len(cluster_rows(trials, names, bounds, walking)[0])
    cot = trials["cost_of_transport"].to_numpy(dtype=float)[walking]
    cot = cot[np.isfinite(cot)]
    out["best_walking_cot"] = float(cot.min()) if cot.size else None
    out["sim_time_s"] = float(np.nansum(trials["sim_time_s"].to_numpy(dtype=float)))
    return out


def _median(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.median(vals)) if vals else None


def _median_first(values: Sequence[int | None]) -> float | None:
    """Median trial of the first stable gait, a search that found none counting as +∞."""
    if not values:
        return None
    m = float(np.median([math.inf if v is None else v for v in values]))
    return None if math.isinf(m) else m


def table(runs: Sequence[dict], methods: Sequence[str]) -> list[dict]:
    """One row per method (in ``methods`` order) from per-search summaries."""
    rows = []
    for method in methods:
        mine = [r for r in runs if r["method"] == method]
        if not mine:
            continue
        rows.append(
            {
                "method": method,
                "seeds": len(mine),
                "first_stable_trial": _median_first([r["first_stable_trial"] for r in mine]),
                "stable_found": sum(r["first_stable_trial"] is not None for r in mine),
                "best_reward": _median([r["best_reward"] for r in mine]),
                "stable_share": _median([r["stable_share"] for r in mine]),
                "clusters": _median([r["clusters"] for r in mine]),
                "walking_share": _median([r.get("walking_share") for r in mine]),
                "walking_clusters": _median([r.get("walking_clusters") for r in mine]),
                "best_walking_cot": _median([r.get("best_walking_cot") for r in mine]),
                "sim_time_s": _median([r.get("sim_time_s") for r in mine]),
                "wall_time_s": _median([r["wall_time_s"] for r in mine]),
                "optimizer_time_s": _median([r["optimizer_time_s"] for r in mine]),
            }
        )
    return rows


def format_table(rows: Sequence[dict], budget: int) -> str:
    """The table as aligned text (medians over seeds)."""

    def num(v, fmt):
        return "-" if v is None else format(v, fmt)

    head = (
        "method",
        "seeds",
        "first stable",
        "best reward",
        "stable share",
        "clusters",
        "walking",
        "walk clusters",
        "best CoT walking",
        "sim time",
        "wall time",
        "optimizer",
    )
    body = []
    for r in rows:
        first = r["first_stable_trial"]
        first_txt = f">{budget}" if first is None else f"{first:g}"
        body.append(
            (
                r["method"],
                str(r["seeds"]),
                f"{first_txt} ({r['stable_found']}/{r['seeds']})",
                num(r["best_reward"], ".1f"),
                num(r["stable_share"], ".2f"),
                num(r["clusters"], "g"),
                num(r["walking_share"], ".2f"),
                num(r["walking_clusters"], "g"),
                num(r["best_walking_cot"], ".3f"),
                "-" if r["sim_time_s"] is None else f"{r['sim_time_s']:.0f} s",
                "-" if r["wall_time_s"] is None else f"{r['wall_time_s']:.1f} s",
                "-" if r["optimizer_time_s"] is None else f"{r['optimizer_time_s']:.2f} s",
            )
        )
    widths = [max(len(x) for x in col) for col in zip(head, *body, strict=True)]
    lines = [
        "  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip()
        for line in (head, *body)
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
