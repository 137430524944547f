"""Benchmark of the trial farm and the learn loop (``make bench``).

Figures printed:

1. Farm throughput: ``--trials`` real default trials at 0.05 m/s run as one batch on 1 and on
   2 loky workers, pool start-up excluded; trials per minute and the speed-up (medians over
   ``--repeats``). Two sets: the same stable gait (step 0.06 m, sway 0.05 m) every time, which
   measures the parallel efficiency of the processes, and a realistic mix (the first uniform
   draws of the default RLPF: walks of ~2 s and falls of ~0.1 s), where the batch's tail
   (the last long trial running alone) costs some of it.
2. The learn loop as ``comanwalk learn`` runs it (generations of B = 2, so each generation
   waits for its slower trial), 1 and 2 workers, pool start-up included.

The whole experiments against their engine limit are :func:`comanwalk.tools.bench_setup.experiment`.
Target: speed-up ≥ 1.8×.

    python -m comanwalk.tools.bench_learn [--trials 10] [--repeats 3]
"""

from __future__ import annotations

import argparse
import io
import os
import statistics
import tempfile
import time
from pathlib import Path

from comanwalk import config as cfgmod
from comanwalk.runs.farm import Farm
from comanwalk.runs.jobs import TrialJob, trial_seed


def _jobs(cfg: cfgmod.Config, n: int) -> list[TrialJob]:
    from comanwalk.tools.bench_setup import uniform_draws

    return [
        TrialJob(k + 1, step, sway, cfg.run.speed_mps, trial_seed(cfg.run.seed, k + 1))
        for k, (step, sway) in enumerate(uniform_draws(cfg, n))
    ]


def _same_jobs(cfg: cfgmod.Config, n: int, step_m: float = 0.06, sway_m: float = 0.05):
    return [
        TrialJob(k + 1, step_m, sway_m, cfg.run.speed_mps, trial_seed(cfg.run.seed, k + 1))
        for k in range(n)
    ]


def farm_throughput(
    cfg: cfgmod.Config, workers: int, jobs: list[TrialJob], repeats: int
) -> list[float]:
    """Trials per minute of one batch of ``jobs``, ``repeats`` times (warm pool)."""
    n = len(jobs)
    rates = []
    with Farm(cfg, workers=workers) as farm:
        farm.run(jobs[:workers])  # start the pool and touch every worker
        for _ in range(repeats):
            t0 = time.perf_counter()
            recs = farm.run(jobs)
            dt = time.perf_counter() - t0
            assert all(r["status"] in ("ok", "infeasible") for r in recs)
            rates.append(60.0 * n / dt)
    return rates


def learn_throughput(cfg: cfgmod.Config, workers: int, n: int) -> tuple[float, float]:
    """(wall time [s], trials per minute) of ``comanwalk learn`` with ``n`` trials, B = 2."""
    from comanwalk.runs.learn import learn

    run_cfg = cfgmod.with_overrides(
        cfg,
        {
            "run": {"trials": n, "workers": workers, "batch": 2},
            "rlpf": {"n_init": min(n, cfg.rlpf.n_init)},
        },
    )
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        learn(run_cfg, Path(tmp) / "run", quiet=True, progress=io.StringIO())
        dt = time.perf_counter() - t0
    return dt, 60.0 * n / dt


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark, print its figures and return them."""
    ap = argparse.ArgumentParser(prog="python -m comanwalk.tools.bench_learn", description=__doc__)
    ap.add_argument("--trials", type=int, default=10, help="trials per measurement")
    ap.add_argument("--repeats", type=int, default=3, help="repeats of the farm measurement")
    args = ap.parse_args(argv)
    cfg = cfgmod.Config()
    n = args.trials
    print(f"comanwalk bench_learn: default trial at {cfg.run.speed_mps} m/s, {os.cpu_count()} CPUs")
    figs: dict = {"trials": n}

    for label, jobs in (
        ("the same stable gait", _same_jobs(cfg, n)),
        ("a mix of uniform draws", _jobs(cfg, n)),
    ):
        r1 = farm_throughput(cfg, 1, jobs, args.repeats)
        r2 = farm_throughput(cfg, 2, jobs, args.repeats)
        m1, m2 = statistics.median(r1), statistics.median(r2)
        print(f"farm, one batch of {n} trials, {label} (median of {args.repeats}, warm pool):")
        print(f"  1 worker : {m1:6.1f} trials/min   ({', '.join(f'{x:.1f}' for x in r1)})")
        print(f"  2 workers: {m2:6.1f} trials/min   ({', '.join(f'{x:.1f}' for x in r2)})")
        print(f"  speed-up : {m2 / m1:.2f}x (target >= 1.8x)")
        figs[label] = (m1, m2)

    w1, l1 = learn_throughput(cfg, 1, n)
    w2, l2 = learn_throughput(cfg, 2, n)
    print(f"learn loop, {n} trials in generations of 2 (pool start-up included):")
    print(f"  1 worker : {l1:6.1f} trials/min ({w1:.1f} s)")
    print(f"  2 workers: {l2:6.1f} trials/min ({w2:.1f} s)")
    print(f"  speed-up : {l2 / l1:.2f}x")
    figs["learn loop"] = (l1, l2, w1, w2)
    return figs


if __name__ == "__main__":
    main()
