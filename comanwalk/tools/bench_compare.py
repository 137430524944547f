"""Benchmark of ``comanwalk compare`` (part of ``make bench``).

Figures printed:

1. Optimizer cost per trial of every method (RLPF, random search, CMA-ES, TPE, MAP-Elites):
   the time of ``ask`` + ``tell`` per trial over a whole search of ``--budget`` trials in
   generations of 2, on an analytic reward (no physics), in the paper's 2-D box and in the
   5-D box with all three extra gait parameters; the median of ``--repeats`` searches.
   Set beside the median simulated trial (≈ 1–3 s here), it says whether a method's own
   bookkeeping matters.
2. ``compare`` end to end on real trials: every method, one seed, ``--trials`` trials each,
   on the default 2 loky workers (one farm for all searches, as ``compare`` runs them): wall
   time per method, the optimizer's share of it and trials per minute.

    python -m comanwalk.tools.bench_compare [--budget 120] [--repeats 3] [--trials 8]
"""

from __future__ import annotations

import argparse
import io
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from comanwalk import config as cfgmod
from comanwalk.gait.planner import EXTRA_PARAMETERS
from comanwalk.search import baselines


def _reward(u: np.ndarray) -> np.ndarray:
    """A stand-in landscape on the unit box: 2000 inside a ball (stable and on speed), a
    speed term decaying away from it, 1000 below, like eq. (4)'s levels [points]."""
    d = np.linalg.norm(u - 0.6, axis=1)
    return np.where(d < 0.25, 1000.0 + 1000.0 * np.exp(-10.0 * d**2), 1000.0 * np.exp(-d))


def optimizer_cost(method: str, bounds, budget: int, seed: int, cfg: cfgmod.Config) -> float:
    """Seconds of ``ask`` + ``tell`` per trial over one search of ``budget`` trials."""
    opt = baselines.make_optimizer(method, bounds, budget, seed, 2, cfg.rlpf)
    lo, hi = np.array(bounds, dtype=float).T
    spent = 0.0
    asked = 0
    while asked < budget:
        n = min(2, budget - asked)
        t0 = time.perf_counter()
        theta = np.asarray(opt.ask(n), dtype=float)
        t1 = time.perf_counter()
        r = _reward((theta - lo) / (hi - lo))
        t2 = time.perf_counter()
        opt.tell(theta, r)
        spent += (t1 - t0) + (time.perf_counter() - t2)
        asked += n
    return spent / budget


def available_methods() -> list[str]:
    """The methods whose optional libraries are installed."""
    return [m for m in baselines.METHODS if baselines.missing_library(m) is None]


def end_to_end(cfg: cfgmod.Config, methods: list[str], trials: int) -> list[dict]:
    """One ``compare`` of every method on real trials (one seed); its table rows."""
    from comanwalk.runs.compare import compare

    small = cfgmod.with_overrides(
        cfg, {"run": {"trials": trials}, "rlpf": {"n_init": min(cfg.rlpf.n_init, trials)}}
    )
    with tempfile.TemporaryDirectory() as tmp:
        res = compare(small, methods, 1, Path(tmp) / "cmp", progress=io.StringIO(), quiet=True)
    return res.table


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and print its figures."""
    ap = argparse.ArgumentParser(
        prog="python -m comanwalk.tools.bench_compare", description=__doc__
    )
    ap.add_argument("--budget", type=int, default=120, help="trials of an optimizer-only search")
    ap.add_argument("--repeats", type=int, default=3, help="optimizer-only searches per method")
    ap.add_argument("--trials", type=int, default=8, help="real trials per method (0: skip)")
    args = ap.parse_args(argv)
    cfg = cfgmod.Config()
    five = cfgmod.with_overrides(cfg, {"gait": {"extra_parameters": list(EXTRA_PARAMETERS)}})
    methods = available_methods()
    missing = [m for m in baselines.METHODS if m not in methods]
    print(
        f"comanwalk bench_compare: methods {', '.join(methods)}"
        + (f" (missing libraries: {', '.join(missing)})" if missing else "")
    )
    print(
        f"optimizer cost per trial, ask + tell, {args.budget}-trial search in generations of 2 "
        f"(median of {args.repeats}):"
    )
    print(f"  {'method':<10} {'2-D [ms]':>9} {'5-D [ms]':>9}")
    for m in methods:
        optimizer_cost(m, cfg.gait.bounds, args.budget, 99, cfg)  # warm-up: imports, caches
        row = []
        for c in (cfg, five):
            costs = [
                optimizer_cost(m, c.gait.bounds, args.budget, s, c) for s in range(args.repeats)
            ]
            row.append(1e3 * statistics.median(costs))
        print(f"  {m:<10} {row[0]:9.3f} {row[1]:9.3f}")
    if args.trials <= 0:
        print("compare end to end: skipped (--trials 0)")
        return
    t0 = time.perf_counter()
    table = end_to_end(cfg, methods, args.trials)
    total = time.perf_counter() - t0
    print(
        f"compare end to end: {len(methods)} methods x 1 seed x {args.trials} real trials at "
        f"{cfg.run.speed_mps} m/s, {cfg.run.workers} workers, one farm ({total:.1f} s in all):"
    )
    print(f"  {'method':<10} {'wall [s]':>9} {'optimizer':>10} {'trials/min':>11}")
    for r in table:
        wall, opt = r["wall_time_s"], r["optimizer_time_s"]
        share = f"{100 * opt / wall:.2f} %" if wall else "-"
        rate = f"{60 * args.trials / wall:.1f}" if wall else "-"
        print(f"  {r['method']:<10} {wall:9.1f} {share:>10} {rate:>11}")


if __name__ == "__main__":
    main()
