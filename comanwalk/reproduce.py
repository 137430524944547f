"""``make reproduce``: the paper's two experiments on three seeds, the ground-truth grid, their
figures, and the numbers of ``docs/reproduction.md`` (``python -m comanwalk.reproduce``).

Everything is resumable: a run directory that exists is continued with ``--resume`` (a
finished one is left as it is), so an interrupted ``make reproduce`` picks up where it
stopped. Outputs go to ``results/reproduction/``; the measured figures are written to
``results/reproduction/summary.json``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from comanwalk import config as cfgmod
from comanwalk.clusters import find_clusters
from comanwalk.criteria import walking_mask
from comanwalk.model import PROJECT_DIR
from comanwalk.store import atomic_write_bytes, is_empty_dir, read_trials

OUT = PROJECT_DIR / "results" / "reproduction"
EXPERIMENTS = {"0.05": "coman_0.05mps.toml", "0.15": "coman_0.15mps.toml"}
SEEDS = (1, 2, 3)
GRID = (20, 20)


def _run_dir(speed: str, seed: int) -> Path:
    return OUT / f"v{speed}-seed{seed}"


def run_all(workers: int = 2) -> dict[str, float]:
    """Run (or complete) every experiment and the grid; returns wall times [s]."""
    from comanwalk.figures_cli import plot_command  # noqa: F401  (import check only)
    from comanwalk.grid import run_grid
    from comanwalk.learn import learn

    times = {}
    for speed, toml in EXPERIMENTS.items():
        base = cfgmod.load(PROJECT_DIR / "experiments" / toml)
        for seed in SEEDS:
            cfg = cfgmod.with_overrides(base, {"run": {"seed": seed, "workers": workers}})
            out = _run_dir(speed, seed)
            t0 = time.perf_counter()
            res = learn(cfg, out, resume=out.exists() and not is_empty_dir(out), quiet=True)
            times[out.name] = time.perf_counter() - t0
            print(res.summary.splitlines()[0], f"({times[out.name]:.0f} s)", flush=True)
    base = cfgmod.load(PROJECT_DIR / "experiments" / EXPERIMENTS["0.05"])
    cfg = cfgmod.with_overrides(base, {"run": {"workers": workers}})
    gdir = OUT / f"grid-v0.05-{GRID[0]}x{GRID[1]}"
    t0 = time.perf_counter()
    run_grid(cfg, gdir, *GRID, resume=gdir.exists() and not is_empty_dir(gdir), progress=None)
    times[gdir.name] = time.perf_counter() - t0
    print(f"grid {gdir.name} ({times[gdir.name]:.0f} s)", flush=True)
    return times


def figures() -> None:
    """Figs. 7-10 for every run and the grid, and Fig. 6 snapshots of each run's best gait."""
    from comanwalk.plots import plot_run
    from comanwalk.snapshots import snapshots_for_run

    for d in sorted(p for p in OUT.iterdir() if p.is_dir()):
        plot_run(d, d)
        if d.name.startswith("v"):
            snapshots_for_run(d, out_dir=d)


def _stable(df: pd.DataFrame) -> pd.Series:
    return (~df["fell"].astype(bool)) & (df["status"] == "ok")


def _walking(df: pd.DataFrame) -> pd.Series:
    """Stable and really walking: every foothold within 1 cm and no shuffling swing foot."""
    return pd.Series(walking_mask(df), index=df.index)


def _clusters(df: pd.DataFrame, mask: pd.Series, bounds) -> list:
    pts = df.loc[mask, ["step_size_m", "lateral_sway_m"]].to_numpy()
    return find_clusters(
        pts,
        bounds,
        rewards=df.loc[mask, "reward"].to_numpy(),
        trial_ids=df.loc[mask, "trial"].to_numpy(),
    )


def _last_fall(df: pd.DataFrame) -> int:
    fell = df.loc[~_stable(df), "trial"]
    return int(fell.max()) if len(fell) else 0


def _sensitivity(df: pd.DataFrame) -> dict[str, float]:
    """How much each parameter alone explains stability: the spread (std) of the stable
    fraction across equal-width bins of one parameter, over the trials of a run or grid.
    A parameter that matters shows bins that are all-stable and all-fallen (spread ≈ 0.5);
    one that does not shows similar fractions in every bin (spread ≈ 0)."""
    out = {}
    stable = _stable(df).astype(float)
    for col, lo, hi in (("step_size_m", 0.005, 0.15), ("lateral_sway_m", 0.0, 0.10)):
        bins = np.linspace(lo, hi, 6)
        idx = np.clip(np.digitize(df[col], bins) - 1, 0, 4)
        fr = [stable[idx == b].mean() for b in range(5) if (idx == b).sum() >= 3]
        out[col] = float(np.std(fr)) if fr else math.nan
    return out


def _grid_coverage(
    grid_df: pd.DataFrame, run_df: pd.DataFrame, bounds, eps: float = 0.08, mask=None
):
    """Which clusters of the grid's stable gaits a run found, and when.

    A grid cluster counts as found by the run once one of the run's stable trials lies
    within ``eps`` (range-normalised distance, the cluster function's own radius) of one of
    the cluster's grid points. Returns one entry per grid cluster (largest first)."""
    lo = np.array([b[0] for b in bounds])
    span = np.array([b[1] - b[0] for b in bounds])
    mask = mask or _stable
    grid_cl = _clusters(grid_df, mask(grid_df), bounds)
    pts = grid_df.set_index("trial")[["step_size_m", "lateral_sway_m"]]
    rs = run_df.loc[mask(run_df)].sort_values("trial")
    rpts = (rs[["step_size_m", "lateral_sway_m"]].to_numpy() - lo) / span
    out = []
    for c in sorted(grid_cl, key=lambda c: -c.size):
        g = (pts.loc[list(c.members)].to_numpy() - lo) / span
        if len(rpts):
            d = np.sqrt(((rpts[:, None, :] - g[None, :, :]) ** 2).sum(-1)).min(axis=1)
            hit = np.flatnonzero(d <= eps)
        else:
            hit = np.array([], dtype=int)
        out.append(
            {
                "grid_cluster_size": int(c.size),
                "step_m": [float(c.lows[0]), float(c.highs[0])],
                "sway_m": [float(c.lows[1]), float(c.highs[1])],
                "found": bool(len(hit)),
                "first_trial": int(rs["trial"].iloc[hit[0]]) if len(hit) else None,
                "run_trials_inside": int(len(hit)),
            }
        )
    return out


def summarize() -> dict:
    """The figures quoted in docs/reproduction.md."""
    out: dict = {}
    grid_dir = OUT / f"grid-v0.05-{GRID[0]}x{GRID[1]}"
    grid_df = read_trials(grid_dir) if (grid_dir / "trials.parquet").exists() else None
    for d in sorted(p for p in OUT.iterdir() if p.is_dir()):
        df = read_trials(d)
        meta = json.loads((d / "run.json").read_text())
        cfg = cfgmod.from_dict(meta["config"])
        bounds = cfg.gait.bounds
        stable = _stable(df)
        walking = _walking(df)
        cl = _clusters(df, stable, bounds)
        wcl = _clusters(df, walking, bounds)
        best = df.sort_values(["reward", "trial"], ascending=[False, True]).iloc[0]
        s = df.loc[stable]
        first_stable = int(df.loc[stable, "trial"].min()) if stable.any() else None
        first_walk = int(df.loc[walking, "trial"].min()) if walking.any() else None
        n = len(df)
        halves = [df.iloc[: n // 2], df.iloc[n // 2 :]]
        walk_sens = _sensitivity(df.assign(fell=~walking.to_numpy()))
        out[d.name] = {
            "sensitivity_spread_walking": walk_sens,
            "trials": n,
            "stable": int(stable.sum()),
            "walking": int(walking.sum()),
            "last_fall_trial": _last_fall(df),
            "first_stable_trial": first_stable,
            "first_walking_trial": first_walk,
            "fall_rate_first_half": float((~_stable(halves[0])).mean()),
            "fall_rate_second_half": float((~_stable(halves[1])).mean()),
            "best_trial": int(best["trial"]),
            "best_reward": float(best["reward"]),
            "best_step_m": float(best["step_size_m"]),
            "best_sway_m": float(best["lateral_sway_m"]),
            "best_speed_mps": float(best["speed_mps"]),
            "max_stable_speed_mps": float(s["speed_mps"].max()) if len(s) else math.nan,
            "stable_step_range_m": [float(s["step_size_m"].min()), float(s["step_size_m"].max())]
            if len(s)
            else None,
            "clusters_stable": [_cl(c) for c in cl],
            "clusters_stable_3plus": sum(1 for c in cl if c.size >= 3),
            "clusters_walking": [_cl(c) for c in wcl],
            "clusters_walking_3plus": sum(1 for c in wcl if c.size >= 3),
            "sensitivity_spread": _sensitivity(df),
        }
        if grid_df is not None and d.name.startswith("v0.05"):
            out[d.name]["grid_clusters"] = _grid_coverage(grid_df, df, bounds)
            out[d.name]["grid_clusters_walking"] = _grid_coverage(
                grid_df, df, bounds, mask=_walking
            )
    return out


def _cl(c) -> dict:
    return {
        "size": int(c.size),
        "step_m": [float(c.lows[0]), float(c.highs[0])],
        "sway_m": [float(c.lows[1]), float(c.highs[1])],
        "best_trial": int(c.best_trial),
        "best_reward": float(c.best_reward),
    }


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    OUT.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    times = {} if "--no-run" in argv else run_all()
    if "--no-figures" not in argv:
        figures()
    previous = OUT / "summary.json"
    if not times and previous.exists():  # --no-run: keep the wall times of the runs
        old = json.loads(previous.read_text())
        summary = {k: old[k] for k in ("wall_time_s", "total_wall_time_s") if k in old}
    else:
        summary = {"wall_time_s": times, "total_wall_time_s": time.perf_counter() - t0}
    summary["runs"] = summarize()
    atomic_write_bytes(OUT / "summary.json", (json.dumps(summary, indent=1) + "\n").encode())
    print(f"wrote {OUT / 'summary.json'} ({summary['total_wall_time_s']:.0f} s in all)")


if __name__ == "__main__":
    main()
