"""``comanwalk learn``: RLPF searches the gait parameters θ = (step size, lateral sway) for a
desired walking speed, one simulated trial per θ (paper §4–§5).

The loop (DESIGN.md "Data flow", :mod:`comanwalk.runs.loop`): the optimizer
(:class:`comanwalk.search.rlpf.RLPF`, seeded from the run seed) asks a generation of B
trials, the farm (:mod:`comanwalk.runs.farm`) simulates them, the optimizer is told their
rewards and the generation is appended to the store (:mod:`comanwalk.runs.store`)
atomically. B is fixed (default 2) and independent of the number of workers, and every trial
gets its seed from the run seed and its trial number, so the trials of a run depend on its
seed and configuration only — not on the worker count, the backend or timing.

Resume. The store is the single source of truth: ``resume`` rebuilds the optimizer by
replaying the stored generations (:func:`comanwalk.runs.loop.replay`) and continues; the
finished store equals that of an uninterrupted run (``wall_time_s`` aside). Only the
execution settings (:data:`comanwalk.config.EXECUTION`, and ``quiet``) may differ from
``run.json``.

Python API: :func:`prepare` validates everything and returns a :class:`Plan` without touching
the disk; :func:`execute` runs it; :func:`learn` does both. The command is
:func:`comanwalk.cli.runs.learn_command`.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import pandas as pd

from comanwalk import config as cfgmod
from comanwalk.config import Config
from comanwalk.errors import ConfigError, FarmError, UsageError
from comanwalk.outcome import criteria
from comanwalk.outcome.criteria import stable_mask
from comanwalk.runs.checks import (
    SCHEDULER_TIMEOUT_S,
    check_config,
    check_scheduler,
    config_difference,
)
from comanwalk.runs.columns import empty_frame
from comanwalk.runs.farm import Farm, connect_dask
from comanwalk.runs.jobs import TrialFn
from comanwalk.runs.loop import open_store, replay, run_generations
from comanwalk.runs.meta import new_meta, timestamped_dir
from comanwalk.runs.progress import Progress, sayer
from comanwalk.runs.store import META_FILE, being_written, is_empty_dir, load_run
from comanwalk.runs.trial import run_trial
from comanwalk.search.rlpf import RLPF

__all__ = [
    "LearnResult",
    "Plan",
    "check_same_run",
    "close_client",
    "default_out_dir",
    "execute",
    "learn",
    "make_optimizer",
    "prepare",
    "summary",
]


def make_optimizer(cfg: Config) -> RLPF:
    """The run's RLPF: the gait box, the ``rlpf`` layer, the trial budget and the run seed."""
    r = cfg.rlpf
    return RLPF(
        cfg.gait.bounds,
        n_init=r.n_init,
        noise0=r.noise0,
        decay=r.decay,
        max_particles=r.max_particles,
        n_trials=cfg.run.trials,
        transform=r.transform,
        seed=cfg.run.seed,
        niching=r.niching,
    )


def check_same_run(cfg: Config, stored: dict, directory: Path) -> None:
    """Refuse (UsageError) if ``cfg`` differs from the stored configuration beyond execution
    (:func:`comanwalk.runs.checks.config_difference`; an unknown stored setting is refused)."""
    try:
        diff = config_difference(stored, cfg)
    except ConfigError as exc:
        raise UsageError(f"resume: {directory}/{META_FILE}: {exc}") from None
    if diff:
        key, then, now = diff
        allowed = ", ".join(cfgmod.EXECUTION)
        raise UsageError(
            f"resume: {directory} was run with {key} = {then}, now {now}; only {allowed} "
            "(and quiet) may change"
        )


# ----------------------------------------------------------------------------- summary


def summary(trials: pd.DataFrame, cfg: Config, directory: Path | str | None = None) -> str:
    """The final report: best gait, stable trials, clusters of stable gaits."""
    from comanwalk.search.clusters import describe, find_clusters

    n = len(trials)
    lines = []
    head = f"run {directory}: " if directory is not None else ""
    gens = int(trials["generation"].max()) if n else 0
    servo = cfg.sim.actuators.servo
    servo_note = "" if servo == "paper" else f", {servo} servo (an extension)"
    lines.append(
        f"{head}{n}/{cfg.run.trials} trials in {gens} generations at V_d = "
        f"{cfg.run.speed_mps:g} m/s (seed {cfg.run.seed}, batch {cfg.run.batch}{servo_note})"
    )
    if n == 0:
        lines.append("no trial stored yet")
        return "\n".join(lines)
    rewards = trials["reward"].to_numpy(dtype=float)
    b = int(np.argmax(rewards))  # first maximum: the earliest trial on ties
    best = trials.iloc[b]
    kinds = criteria.outcomes(trials)
    stable = stable_mask(trials)
    verdict = (
        f"stable, {kinds[b]}" if stable[b] else f"fell: {best['fall_reason'] or best['status']}"
    )
    extras = "".join(f", {n} {float(best[n]):.4g}" for n in cfg.gait.extra_parameters)
    lines.append(
        f"best gait: trial {int(best['trial'])}, step size {best['step_size_m']:.4f} m, "
        f"lateral sway {best['lateral_sway_m']:.4f} m{extras}, speed {best['speed_mps']:.4f} "
        f"m/s, reward {best['reward']:.1f} ({verdict})"
    )
    counts = trials["status"].value_counts()
    others = ", ".join(
        f"{k} {int(counts[k])}" for k in ("infeasible", "failed", "timeout") if k in counts
    )
    fell = int((trials["fell"].to_numpy(dtype=bool) & (trials["status"] == "ok").to_numpy()).sum())
    lines.append(
        f"stable trials: {int(stable.sum())} of {n} (fell {fell}{', ' + others if others else ''})"
    )
    lines.append(
        "outcomes: "
        + ", ".join(
            f"{int((kinds == k).sum())} {k}" for k in criteria.OUTCOMES if (kinds == k).any()
        )
    )
    st = trials[stable]
    clusters = find_clusters(
        st[list(cfg.gait.parameter_names)].to_numpy(dtype=float),
        cfg.gait.bounds,
        rewards=st["reward"].to_numpy(dtype=float),
        trial_ids=st["trial"].to_numpy(dtype=int),
    )
    lines.append(f"clusters of stable gaits: {len(clusters)}")
    lines.extend(f"  {line}" for line in describe(clusters, cfg.gait.parameter_names))
    return "\n".join(lines)


# ----------------------------------------------------------------------------- the run


def default_out_dir(cfg: Config, root: str | Path = "results") -> Path:
    """``results/<speed>-<seed>-<timestamp>`` (a numbered suffix if that exists already)."""
    return timestamped_dir(root, f"{cfg.run.speed_mps:g}-{cfg.run.seed}")


@dataclass
class Plan:
    """A validated run, ready for :func:`execute` (nothing has been written yet)."""

    cfg: Config
    directory: Path
    resume: bool
    optimizer: RLPF
    trials: pd.DataFrame
    meta: dict | None  # the stored run.json on resume
    client: Any = None  # a connected distributed.Client for backend dask
    owns_client: bool = False

    @property
    def finished(self) -> bool:
        return len(self.trials) >= self.cfg.run.trials


@dataclass
class LearnResult:
    """What a run left in its directory."""

    directory: Path
    trials: pd.DataFrame
    summary: str
    new_trials: int
    finished: bool
    cfg: Config = field(repr=False, default=None)


def _check_directory(directory: Path, resume: bool) -> bool:
    """Whether ``directory`` is fresh (missing or empty); refuses one a run cannot use."""
    if directory.exists() and not directory.is_dir():
        raise UsageError(f"out_dir {directory} exists and is not a directory")
    fresh = not directory.exists() or is_empty_dir(directory)
    if not fresh and not resume and (directory / META_FILE).exists() and being_written(directory):
        raise UsageError(
            f"out_dir {directory} is being written by another comanwalk process; wait for it "
            "or choose another directory"
        )
    if not fresh and not resume:
        raise UsageError(
            f"out_dir {directory} is not empty; pass resume to continue the run stored there, "
            "or choose another directory"
        )
    if not fresh and not (directory / META_FILE).exists():
        raise UsageError(f"resume: {directory} is not empty and holds no comanwalk run")
    return fresh


def prepare(
    cfg: Config,
    out_dir: str | Path | None = None,
    *,
    resume: bool = False,
    client: Any = None,
) -> Plan:
    """Validate a run completely, without writing anything.

    Checks the settings (:func:`comanwalk.runs.checks.check_config`); the output directory
    (a new run needs a missing or empty one; ``resume`` needs a valid store of the same
    configuration, replayed here, or a missing/empty directory, which starts the run); and,
    for backend ``dask``, connects to the scheduler (unless ``client`` is given).

    Raises:
        UsageError, ConfigError: For a usage error (settings, directory, scheduler).
        StoreError: For a store that is corrupt or from another configuration or code version.
    """
    check_config(cfg)
    directory = Path(out_dir) if out_dir is not None else default_out_dir(cfg)
    fresh = _check_directory(directory, resume)
    opt = make_optimizer(cfg)
    meta = None
    if fresh:
        trials = empty_frame()
    else:
        stored = load_run(directory)
        meta, trials = stored.meta, stored.trials
        check_same_run(cfg, meta["config"], directory)
        replay(opt, trials, cfg)
        if being_written(directory):  # refused now, not after the start
            raise UsageError(f"{directory} is being written by another process")
    owns = False
    if cfg.run.backend == "dask" and client is None and not (len(trials) >= cfg.run.trials):
        check_scheduler(cfg.run.scheduler)
        try:
            client = connect_dask(cfg.run.scheduler, timeout_s=SCHEDULER_TIMEOUT_S)
        except FarmError as exc:
            raise UsageError(str(exc)) from None
        owns = True
    return Plan(cfg, directory, bool(resume and not fresh), opt, trials, meta, client, owns)


def execute(
    plan: Plan,
    *,
    trial_fn: TrialFn = run_trial,
    progress: TextIO | None = None,
    quiet: bool = False,
) -> LearnResult:
    """Run (or continue) a prepared run to its trial budget; returns what is stored.

    Every generation is stored atomically as soon as it is complete; an interruption
    (KeyboardInterrupt, a kill) loses at most the generation in flight.

    Args:
        plan: from :func:`prepare`.
        trial_fn: the trial function run by the workers (:func:`comanwalk.runs.trial.run_trial`).
        progress: stream for the progress line (default ``sys.stderr``).
        quiet: no progress output at all.
    """
    if progress is None:
        progress = sys.stderr
    cfg, run, directory = plan.cfg, plan.cfg.run, plan.directory
    if plan.finished:
        close_client(plan)
        text = summary(plan.trials, cfg, directory)
        return LearnResult(directory, plan.trials, text, 0, True, cfg)

    n0 = len(plan.trials)
    store, meta = open_store(directory, cfg, n0 if plan.resume else None, lambda: new_meta(cfg))
    verb = f"resuming at trial {n0 + 1}" if n0 else "starting"
    where = f"{run.workers} loky workers" if run.backend == "loky" else f"dask {run.scheduler}"
    sayer(progress, quiet)(
        f"comanwalk learn: {verb}: {run.trials} trials at V_d = {run.speed_mps:g} m/s, "
        f"batch {run.batch}, {where} -> {directory}"
    )
    bar = Progress(run.trials, n0, progress, enabled=not quiet)
    try:
        # No more workers than a generation can use.
        workers = min(run.workers, run.batch)
        with Farm(cfg, workers=workers, trial_fn=trial_fn, client=plan.client) as farm:
            bar.update(store.trials)
            run_generations(plan.optimizer, farm, store, cfg, meta, bar)
    finally:
        bar.close()
        store.unlock()
        close_client(plan)
    trials = store.trials
    return LearnResult(
        directory, trials, summary(trials, cfg, directory), len(trials) - n0, True, cfg
    )


def close_client(plan: Plan) -> None:
    """Close the Dask client of ``plan`` if the plan opened it."""
    if plan.owns_client and plan.client is not None:
        plan.client.close()
        plan.client = None


def learn(
    cfg: Config,
    out_dir: str | Path | None = None,
    *,
    resume: bool = False,
    quiet: bool = False,
    trial_fn: TrialFn = run_trial,
    client: Any = None,
    progress: TextIO | None = None,
) -> LearnResult:
    """Validate (:func:`prepare`) and run (:func:`execute`) a learning run."""
    plan = prepare(cfg, out_dir, resume=resume, client=client)
    return execute(plan, trial_fn=trial_fn, progress=progress, quiet=quiet)
