"""One trial as the farm runs it: the job, its seed, and the worker-side call.

A :class:`TrialJob` is θ, the desired speed and the trial's seed (:func:`trial_seed`);
:func:`execute` runs the trial function in a worker process and always returns a record —
one that raises or returns something that is not a record becomes a ``failed`` record
(:func:`failed_record`: counts as fallen with V = 0). The farm itself is
:mod:`comanwalk.runs.farm`.
"""

from __future__ import annotations

import math
import os
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from comanwalk.config import Config
from comanwalk.outcome.result import STATUSES, TrialResult
from comanwalk.outcome.reward import reward

__all__ = [
    "TrialFn",
    "TrialJob",
    "error_text",
    "execute",
    "failed_record",
    "job_kwargs",
    "trial_seed",
]

#: A trial function: ``fn(step_size_m, sway_m, speed_mps, cfg, seed=seed) -> dict`` (and
#: ``extra=`` for jobs with extra gait parameters), like :func:`comanwalk.runs.trial.run_trial`.
TrialFn = Callable[..., dict]

#: Record keys a trial function must return.
_REQUIRED_KEYS = ("status", "fell", "reward", "speed_mps")


@dataclass(frozen=True)
class TrialJob:
    """One trial to run: θ, the desired speed and the trial's seed.

    Attributes:
        trial: trial number, 1-based.
        step_size_m: step size L [m].
        sway_m: lateral sway amplitude [m].
        speed_mps: desired speed V_d [m/s].
        seed: the trial's seed (:func:`trial_seed`).
        extra: ``(name, value)`` pairs of searched extra gait parameters
            (``gait.extra_parameters``, in that order); empty for the paper's 2-D search.
    """

    trial: int
    step_size_m: float
    sway_m: float
    speed_mps: float
    seed: int
    extra: tuple[tuple[str, float], ...] = ()

    @classmethod
    def from_theta(cls, trial: int, theta, names, speed_mps: float, seed: int) -> TrialJob:
        """The job of a search point ``theta`` whose coordinates are the parameters ``names``
        (``cfg.gait.parameter_names``: step size, sway, then the extras)."""
        theta = [float(v) for v in theta]
        if len(theta) != len(names):
            raise ValueError(f"theta has {len(theta)} coordinates, the search {len(names)}")
        return cls(
            trial,
            theta[0],
            theta[1],
            float(speed_mps),
            int(seed),
            tuple(zip(tuple(names)[2:], theta[2:], strict=True)),
        )

    def columns(self) -> dict:
        """The store columns the job fixes: θ (``step_size_m``, ``lateral_sway_m`` and the
        searched extras), ``desired_speed_mps`` and ``seed``."""
        return {
            "step_size_m": float(self.step_size_m),
            "lateral_sway_m": float(self.sway_m),
            "desired_speed_mps": float(self.speed_mps),
            "seed": self.seed,
            **dict(self.extra),
        }


def job_kwargs(job: TrialJob) -> dict:
    """Keyword arguments a trial function gets besides ``seed``: ``extra`` only when the job
    has extra parameters (so 2-D trial functions need not accept it)."""
    return {"extra": dict(job.extra)} if job.extra else {}


def trial_seed(run_seed: int, trial: int) -> int:
    """Deterministic seed of trial ``trial`` (1-based) of a run seeded ``run_seed``.

    Trial n's :class:`numpy.random.SeedSequence` is the n-th child of the run's,
    ``SeedSequence(run_seed).spawn(N)[n - 1]`` (built directly from its spawn key, so it does
    not depend on N); the recorded seed is that child's first 32-bit state word.
    """
    if trial < 1:
        raise ValueError(f"trial numbers are 1-based, got {trial}")
    child = np.random.SeedSequence(run_seed, spawn_key=(trial - 1,))
    return int(child.generate_state(1, dtype=np.uint32)[0])


def failed_record(job: TrialJob, status: str, error: str, cfg: Config, wall_time_s: float) -> dict:
    """The record of a trial that did not produce one: counts as fallen with V = 0."""
    reasons = {"failed": "trial failed", "timeout": "trial timed out"}
    res = TrialResult(status=status, fell=True, fall_reason=reasons.get(status, status))
    rec = res.to_dict()
    rec.update(
        job.columns(),
        speed_mps=0.0,
        reward=float(reward(True, 0.0, job.speed_mps, cfg.reward)),
        error=error,
        wall_time_s=float(wall_time_s),
    )
    return rec


# One trial at a time per process: a PyBullet client is per process, so two threads of one
# (dask) worker must never simulate at once.
_TRIAL_LOCK = threading.Lock()


def error_text(exc: BaseException) -> str:
    """``Type: message (at file:line in function)`` of the innermost frame."""
    text = f"{type(exc).__name__}: {exc}".strip()
    tb = traceback.extract_tb(exc.__traceback__)
    if tb:
        f = tb[-1]
        text += f" (at {os.path.basename(f.filename)}:{f.lineno} in {f.name})"
    return " ".join(text.split())


def execute(trial_fn: TrialFn, job: TrialJob, cfg: Config) -> dict:
    """Run one trial in this (worker) process; an exception becomes a ``failed`` record."""
    t0 = time.perf_counter()
    with _TRIAL_LOCK:
        try:
            rec = trial_fn(
                job.step_size_m, job.sway_m, job.speed_mps, cfg, seed=job.seed, **job_kwargs(job)
            )
            problem = _check_record(rec)
            if problem:
                return failed_record(
                    job, "failed", f"invalid trial record: {problem}", cfg, time.perf_counter() - t0
                )
            rec = dict(rec)
            rec["seed"] = job.seed
            return rec
        except Exception as exc:  # the trial's own failure, reported as a row
            return failed_record(job, "failed", error_text(exc), cfg, time.perf_counter() - t0)


def _check_record(rec) -> str:
    if not isinstance(rec, dict):
        return f"expected a dict, got {type(rec).__name__}"
    missing = [k for k in _REQUIRED_KEYS if k not in rec]
    if missing:
        return f"missing {', '.join(missing)}"
    if rec["status"] not in STATUSES:
        return f"status must be one of {', '.join(STATUSES)}, got {rec['status']!r}"
    r = rec["reward"]
    if not isinstance(r, int | float | np.floating) or not math.isfinite(float(r)):
        return f"reward must be a finite number, got {r!r}"
    return ""
