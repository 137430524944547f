"""What a trial costs besides its physics steps, and what a run costs besides its trials
(``make bench``, :mod:`comanwalk.tools.bench`): plans, a trial's set-up, start-up, and the
paper's experiments against their engine limit. Prints figures, asserts nothing.

* **Plans** (:func:`bench_plans`): µs per plan (footstep pattern, preview control, the
  whole-body posture, the feed-forward torques) over the first uniform draws of the default
  RLPF at the run's speed, with the compiled posture kernel and with its array-at-a-time
  reference (:func:`comanwalk.gait.planner.posture_reference`), and the schedule a trial
  builds from its plan (:func:`comanwalk.sim.schedule.make_schedule`).
* **Start-up** (:func:`bench_startup`): ``comanwalk --help``, a fresh worker process (import
  what a trial needs and load the cached kernels: :func:`comanwalk.runs.farm._warmup`), and
  optionally (``cold``) the same worker with an empty numba cache, i.e. compiling them.
* **Experiments** (:func:`experiment`): a whole ``learn`` run of the built-in configuration
  (120 trials at 0.05 m/s, or the 400-trial 0.15 m/s file), its wall time against its
  **engine limit** (Σ of its trials' simulated steps × the raw engine step, measured just
  before and after the run, ÷ workers), and
  the share of the workers' time spent waiting for a generation's slower trial.
"""

from __future__ import annotations

import io
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from comanwalk import config as cfgmod


def uniform_draws(cfg: cfgmod.Config, n: int) -> list[tuple[float, float]]:
    """The first ``n`` uniform draws of the run's RLPF (θ of its initial design)."""
    from comanwalk.runs.learn import make_optimizer

    k = max(n, cfg.rlpf.n_init)
    rlpf = {"n_init": k, "max_particles": max(k, cfg.rlpf.max_particles)}
    opt = make_optimizer(cfgmod.with_overrides(cfg, {"rlpf": rlpf}))
    return [(float(t[0]), float(t[1])) for t in opt.ask(n)]


def _per_call_ms(fn, args_list, repeats: int) -> np.ndarray:
    """Each call's time [ms]: the median over ``repeats`` passes over ``args_list``."""
    times = np.empty((repeats, len(args_list)))
    for r in range(repeats):
        for i, args in enumerate(args_list):
            t0 = time.perf_counter()
            fn(*args)
            times[r, i] = time.perf_counter() - t0
    return 1e3 * np.median(times, axis=0)


def bench_plans(cfg: cfgmod.Config | None = None, n: int = 40, repeats: int = 5) -> dict:
    """Time of a plan [ms] (each the median of ``repeats``; mean, median and largest over
    ``n`` draws), with the compiled posture and with its reference; a trial's schedule [ms]
    (mean); the plans' mean number of samples."""
    from comanwalk.errors import GaitInfeasible
    from comanwalk.gait import planner
    from comanwalk.runs.trial import plan_for
    from comanwalk.sim.schedule import make_schedule

    cfg = cfg or cfgmod.Config()
    speed = cfg.run.speed_mps
    draws = uniform_draws(cfg, n)

    def one(step, sway):
        try:
            return plan_for(step, sway, speed, cfg)
        except GaitInfeasible:
            return None

    plans = [p for p in (one(*d) for d in draws) if p is not None]  # compiles on first use
    fused = _per_call_ms(one, draws, repeats)
    kernel = planner.whole_body_posture
    planner.whole_body_posture = planner.posture_reference
    try:
        reference = _per_call_ms(one, draws, repeats)
    finally:
        planner.whole_body_posture = kernel
    sim = cfg.sim
    schedule = _per_call_ms(
        lambda p: make_schedule(p.trajectory, sim, sim.actuators.compensated),
        [(p,) for p in plans],
        repeats,
    )
    return {
        "plans": len(draws),
        "infeasible": len(draws) - len(plans),
        "plan_ms": float(np.mean(fused)),
        "plan_median_ms": float(np.median(fused)),
        "plan_max_ms": float(np.max(fused)),
        "plan_reference_ms": float(np.mean(reference)),
        "plan_reference_median_ms": float(np.median(reference)),
        "schedule_ms": float(np.mean(schedule)),
        "samples_mean": float(np.mean([p.trajectory.q_ref.shape[0] for p in plans])),
    }


def _wall_s(argv: list[str], env: dict | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, env=env, timeout=600)
    return time.perf_counter() - t0


WORKER_START = "from comanwalk.runs.farm import _warmup; _warmup()"


def bench_startup(repeats: int = 3, cold: bool = False) -> dict:
    """Wall times [s] of ``comanwalk --help`` and of a fresh worker's start (medians of
    ``repeats``); with ``cold`` also the worker's start with an empty kernel cache."""
    exe = Path(sys.executable).with_name("comanwalk")
    cli = [str(exe), "--help"] if exe.exists() else [sys.executable, "-m", "comanwalk", "--help"]
    out = {
        "cli_help_s": statistics.median(_wall_s(cli) for _ in range(repeats)),
        "worker_s": statistics.median(
            _wall_s([sys.executable, "-c", WORKER_START]) for _ in range(repeats)
        ),
    }
    if cold:
        with tempfile.TemporaryDirectory() as tmp:
            env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
            out["worker_cold_s"] = _wall_s([sys.executable, "-c", WORKER_START], env)
    return out


def waiting_share(trials, workers: int) -> float:
    """Share of the workers' time in a run's generations spent idle, waiting for the
    generation's slower trial: 1 − Σ trial wall ÷ (workers × Σ generation's longest trial)
    (generations no larger than the workers, as ``learn`` runs them)."""
    longest = trials.groupby("generation")["wall_time_s"].max().sum()
    return float(1.0 - trials["wall_time_s"].sum() / (workers * longest))


def experiment(cfg: cfgmod.Config, raw_step_us) -> dict:
    """Run ``cfg`` as ``comanwalk learn`` does (a temporary directory) and compare its wall
    time with its engine limits: Σ simulated steps × the raw engine step ÷ workers, the raw
    step (``raw_step_us(all_shapes)`` [µs], the model loaded with every shape as before
    issue 24, and as now) measured just before and just after the run and averaged, so that
    the machine's drift during a run of minutes counts on both sides."""
    from comanwalk.outcome.criteria import stable_mask
    from comanwalk.runs.learn import learn

    samples = {"before": [raw_step_us(True)], "now": [raw_step_us(False)]}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = learn(cfg, Path(tmp) / "run", quiet=True, progress=io.StringIO())
        wall = time.perf_counter() - t0
    samples["before"].append(raw_step_us(True))
    samples["now"].append(raw_step_us(False))
    raw = {k: float(np.mean(v)) for k, v in samples.items()}
    df = res.trials
    workers = min(cfg.run.workers, cfg.run.batch)
    steps = int(df["sim_steps"].sum())
    limits = {k: steps * v * 1e-6 / workers for k, v in raw.items()}
    return {
        "trials": len(df),
        "speed_mps": cfg.run.speed_mps,
        "workers": workers,
        "wall_s": wall,
        "sim_steps": steps,
        "raw_us_per_step": raw,
        "engine_limit_s": limits,
        "trial_wall_sum_s": float(df["wall_time_s"].sum()),
        "waiting_share": waiting_share(df, workers),
        "stable": int(stable_mask(df).sum()),
        "best_reward": float(np.nanmax(df["reward"].to_numpy(dtype=float))),
    }
