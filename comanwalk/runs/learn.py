"""``comanwalk learn``: RLPF searches the gait parameters θ = (step size, lateral sway) for a
desired walking speed, one simulated trial per θ (paper §4–§5).

The loop (DESIGN.md "Data flow"): the optimizer (:class:`comanwalk.search.rlpf.RLPF`, seeded from
the
run seed) asks a generation of B trials, the farm (:mod:`comanwalk.runs.farm`) simulates them, the
optimizer is told their rewards and the generation is appended to the store
(:mod:`comanwalk.runs.store`) atomically. B is fixed (default 2) and independent of the number of
workers, and every trial gets its seed from the run seed and its trial number, so the trials of
a run depend on its seed and configuration only — not on the worker count, the backend or
timing.

Resume. The store is the single source of truth: ``--resume`` rebuilds the optimizer by
replaying the stored generations (ask with the stored batch size, check the asked θ, parents,
noise and seeds equal the stored ones, tell the stored rewards) and continues; the finished
store equals that of an uninterrupted run (``wall_time_s`` aside). Only the execution settings
(workers, backend, scheduler, trial timeout, quiet) may differ from ``run.json``.

Python API: :func:`prepare` validates everything and returns a :class:`Plan` without touching
the disk; :func:`execute` runs it; :func:`learn` does both. :func:`learn_command` is the Typer
command.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import importlib.metadata
import json
import math
import os
import platform
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO
from urllib.parse import urlparse

import numpy as np
import pandas as pd
import typer

from comanwalk import config as cfgmod
from comanwalk import limits
from comanwalk.config import EXECUTION_KEYS, Config, ConfigError
from comanwalk.errors import UsageError
from comanwalk.outcome import criteria
from comanwalk.outcome.result import TrialResult
from comanwalk.runs.farm import (
    BACKENDS,
    Farm,
    FarmError,
    TrialFn,
    TrialJob,
    connect_dask,
    trial_seed,
)
from comanwalk.runs.store import (
    META_FILE,
    TRIALS_FILE,
    RunStore,
    StoreError,
    being_written,
    empty_frame,
    is_empty_dir,
    read_meta,
    read_trials,
)
from comanwalk.runs.trial import run_trial
from comanwalk.search.rlpf import RLPF

__all__ = [
    "UsageError",
    "LearnResult",
    "Plan",
    "default_out_dir",
    "execute",
    "learn",
    "learn_command",
    "make_optimizer",
    "prepare",
    "replay",
    "stable_mask",
    "summary",
]

#: Packages whose versions are recorded in ``run.json``.
_VERSIONED = (
    "comanwalk",
    "numpy",
    "scipy",
    "pybullet",
    "pandas",
    "pyarrow",
    "joblib",
    "typer",
    "dask",
    "distributed",
)

#: Measurement defaults for fields a (custom) trial function does not return.
_DEFAULT_RECORD = TrialResult().to_dict()

#: Connect timeout for a Dask scheduler [s].
SCHEDULER_TIMEOUT_S = 5.0


# ----------------------------------------------------------------------------- config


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


def check_config(cfg: Config) -> None:
    """Raise :class:`UsageError` for settings a run cannot use (checked before anything runs)."""
    run = cfg.run
    try:
        limits.check_range("--speed", run.speed_mps, 0.0, limits.MAX_SPEED_MPS, "m/s")
        limits.check_count("--trials", run.trials, 1, limits.MAX_TRIALS)
        limits.check_count("--workers", run.workers, 1, limits.MAX_WORKERS)
        limits.check_range(
            "--trial-timeout", run.trial_timeout_s, 0.0, limits.MAX_TRIAL_TIMEOUT_S, "s"
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if cfg.rlpf.n_init < 1:
        raise UsageError(f"--init must be >= 1, got {cfg.rlpf.n_init}")
    if run.trials < cfg.rlpf.n_init:
        raise UsageError(
            f"--trials ({run.trials}) must be >= --init ({cfg.rlpf.n_init}), "
            "the initial uniform trials"
        )
    if run.batch < 1:
        raise UsageError(f"--batch must be >= 1, got {run.batch}")
    if run.batch > cfg.rlpf.n_init:
        raise UsageError(
            f"--batch ({run.batch}) must not exceed --init ({cfg.rlpf.n_init}): the first "
            "generation is drawn uniformly"
        )
    if run.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {run.workers}")
    if run.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {run.seed}")
    if run.backend not in BACKENDS:
        raise UsageError(f"--backend must be one of {', '.join(BACKENDS)}, got {run.backend!r}")
    if run.backend == "dask" and not run.scheduler:
        raise UsageError("--backend dask needs --scheduler ADDRESS (e.g. tcp://host:8786)")
    if not (math.isfinite(run.trial_timeout_s) and run.trial_timeout_s > 0):
        raise UsageError(f"--trial-timeout must be > 0 s, got {run.trial_timeout_s}")
    try:
        make_optimizer(cfg)
    except ValueError as exc:
        raise UsageError(f"rlpf settings: {exc}") from None


def check_same_run(cfg: Config, stored: dict, directory: Path) -> None:
    """Refuse (UsageError) if ``cfg`` differs from the stored configuration beyond execution.

    The stored configuration is first read into the current schema, so a setting added to
    comanwalk after the run was stored takes its default (which keeps the old behaviour)
    instead of making every older run unresumable; an unknown stored setting is refused."""
    try:
        stored = cfgmod.to_dict(cfgmod.from_dict(stored))
    except ConfigError as exc:
        raise UsageError(f"--resume: {directory}/run.json: {exc}") from None
    now, then = cfgmod.comparable(cfg), cfgmod.comparable(stored)
    diff = cfgmod.first_difference(then, now)
    if diff:
        allowed = ", ".join(sorted(EXECUTION_KEYS))
        raise UsageError(
            f"--resume: {directory} was run with {diff} = {json.dumps(cfgmod.lookup(then, diff))}, "
            f"now {json.dumps(cfgmod.lookup(now, diff))}; only {allowed} (and --quiet) may change"
        )


# ----------------------------------------------------------------------------- replay


def _generation_sizes(cfg: Config, n_done: int) -> list[int]:
    sizes, done = [], 0
    while done < n_done:
        sizes.append(min(cfg.run.batch, cfg.run.trials - done))
        done += sizes[-1]
    return sizes


def replay(opt: RLPF, trials: pd.DataFrame, cfg: Config) -> None:
    """Rebuild ``opt`` (fresh, from :func:`make_optimizer`) from stored rows.

    Each stored generation is asked again with its size, the asked θ (exactly), parents,
    noise fractions and the trials' seeds are checked against the stored ones, and the stored
    rewards are told.

    Raises:
        StoreError: If the rows are not what this configuration and code produce.
    """
    n = len(trials)
    if n > cfg.run.trials:
        raise StoreError(f"the store holds {n} trials, more than the budget of {cfg.run.trials}")
    expected = _generation_sizes(cfg, n)
    groups = [g for _, g in trials.groupby("generation", sort=True)]
    sizes = [len(g) for g in groups]
    if sizes != expected[: len(sizes)] or sum(sizes) != n:
        raise StoreError(
            f"the stored generations have {sizes} trials, batch {cfg.run.batch} gives {expected}"
        )
    for g in groups:
        thetas = g[list(cfg.gait.parameter_names)].to_numpy(dtype=float)
        rewards = g["reward"].to_numpy(dtype=float)
        try:
            opt.replay(thetas, rewards)
        except ValueError as exc:
            raise StoreError(f"replay differs from the store: {exc}") from None
        for k, (_, row) in enumerate(g.iterrows()):
            trial = int(row["trial"])
            parent = opt.last_parents[k]
            noise = opt.last_noise[k]
            stored_parent = None if pd.isna(row["parent"]) else int(row["parent"])
            stored_noise = None if pd.isna(row["noise"]) else float(row["noise"])
            if parent != stored_parent or noise != stored_noise:
                raise StoreError(
                    f"replay differs from the store at trial {trial} (parent/noise "
                    f"{parent}/{noise} vs stored {stored_parent}/{stored_noise})"
                )
            if int(row["seed"]) != trial_seed(cfg.run.seed, trial):
                raise StoreError(
                    f"trial {trial}'s seed is not the one run seed {cfg.run.seed} gives"
                )
            if float(row["desired_speed_mps"]) != cfg.run.speed_mps:
                raise StoreError(
                    f"trial {trial} was run at {row['desired_speed_mps']} m/s, "
                    f"not {cfg.run.speed_mps}"
                )


# ----------------------------------------------------------------------------- summary


stable_mask = criteria.stable_mask  # kept here: learn's summary and older callers use it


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
    verdict = (
        f"stable, {kinds[b]}"
        if stable_mask(trials)[b]
        else f"fell: {best['fall_reason'] or best['status']}"
    )
    extras = "".join(f", {n} {float(best[n]):.4g}" for n in cfg.gait.extra_parameters)
    lines.append(
        f"best gait: trial {int(best['trial'])}, step size {best['step_size_m']:.4f} m, "
        f"lateral sway {best['lateral_sway_m']:.4f} m{extras}, speed {best['speed_mps']:.4f} "
        f"m/s, reward {best['reward']:.1f} ({verdict})"
    )
    stable = stable_mask(trials)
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


# ----------------------------------------------------------------------------- progress


class Progress:
    """A live progress line on a stream: ``\\r``-updated on a terminal, a few lines otherwise."""

    def __init__(self, total: int, start: int, stream: TextIO | None, enabled: bool = True):
        self.total = total
        self.start = start
        self.stream = stream
        self.enabled = enabled and stream is not None
        self.t0 = time.monotonic()
        self.tty = bool(self.enabled and getattr(stream, "isatty", lambda: False)())
        self._last_line = start
        self._shown = False

    def line(self, trials: pd.DataFrame) -> str:
        n = len(trials)
        width = 24
        filled = int(width * n / self.total) if self.total else width
        best = f"{trials['reward'].max():.1f}" if n else "-"
        minutes = (time.monotonic() - self.t0) / 60.0
        rate = (n - self.start) / minutes if minutes > 0 and n > self.start else 0.0
        return (
            f"[{'#' * filled}{'.' * (width - filled)}] {n}/{self.total} trials | "
            f"best reward {best} | stable {int(stable_mask(trials).sum())} | "
            f"{rate:.1f} trials/min"
        )

    def update(self, trials: pd.DataFrame) -> None:
        if not self.enabled:
            return
        n = len(trials)
        if self.tty:
            self.stream.write("\r" + self.line(trials) + "\x1b[K")
            self._shown = True
        else:
            step = max(1, round(self.total / 20))
            if n // step == self._last_line // step and n < self.total:
                return
            self.stream.write(self.line(trials) + "\n")
        self._last_line = n
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self._shown:
            self.stream.write("\n")
            self.stream.flush()


# ----------------------------------------------------------------------------- metadata


def package_versions(backend: str) -> dict[str, str]:
    """Versions of Python and of the packages a run depends on (dask only on the dask
    backend), and the machine's float environment (:func:`comanwalk.runs.trial.float_environment`:
    a re-simulation is exact where it is the same)."""
    from comanwalk.runs.trial import float_environment

    out = {"python": platform.python_version(), "float_environment": float_environment()}
    for name in _VERSIONED:
        if name in ("dask", "distributed") and backend != "dask":
            continue
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def git_state() -> dict | None:
    """``{"commit", "dirty"}`` of the comanwalk checkout, or None outside git."""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": bool(dirty)} if commit else None


def now_iso() -> str:
    """The current time, ISO 8601 with the local UTC offset, to the second."""
    return _dt.datetime.now(_dt.UTC).astimezone().isoformat(timespec="seconds")


def session_record(cfg: Config, trials_before: int) -> dict:
    """One ``sessions`` entry of ``run.json``: when, where and how this invocation runs."""
    r = cfg.run
    return {
        "started": now_iso(),
        "trials_before": trials_before,
        "workers": r.workers,
        "backend": r.backend,
        "scheduler": r.scheduler,
        "trial_timeout_s": r.trial_timeout_s,
        "host": platform.node(),
        "pid": os.getpid(),
        "argv": list(sys.argv),
    }


def progress_meta(meta: dict, trials: pd.DataFrame, cfg: Config) -> dict:
    """``meta`` with its ``updated`` time and ``progress`` (trials and generations done)."""
    n = len(trials)
    return {
        **meta,
        "updated": now_iso(),
        "progress": {
            "trials_done": n,
            "generations_done": int(trials["generation"].max()) if n else 0,
            "finished": n >= cfg.run.trials,
        },
    }


# ----------------------------------------------------------------------------- the run


def timestamped_dir(root: str | Path, prefix: str) -> Path:
    """``<root>/<prefix>-<timestamp>`` that does not exist yet (a numbered suffix if it does)."""
    stamp = _dt.datetime.now().strftime("%Y%m%dT%H%M%S")
    base = Path(root) / f"{prefix}-{stamp}"
    path, k = base, 2
    while path.exists():
        path, k = base.with_name(f"{base.name}-{k}"), k + 1
    return path


def default_out_dir(cfg: Config, root: str | Path = "results") -> Path:
    """``results/<speed>-<seed>-<timestamp>`` (a numbered suffix if that exists already)."""
    return timestamped_dir(root, f"{cfg.run.speed_mps:g}-{cfg.run.seed}")


class Terminated(KeyboardInterrupt):
    """A SIGTERM, raised in the main thread by the console script's handler
    (:func:`install_sigterm_handler`) so that it takes every path an interrupt takes: the farm
    kills its workers, the store keeps the finished generations, one line says how to go on.
    Exit code 143 (128 + SIGTERM) instead of an interrupt's 130."""


def install_sigterm_handler() -> None:
    """Turn SIGTERM into :class:`Terminated` in this (main) process."""
    import signal

    def handler(signum, frame):
        raise Terminated()

    signal.signal(signal.SIGTERM, handler)


def interrupt_code(exc: BaseException) -> int:
    """Exit code of an interrupt: 143 for a SIGTERM, 130 for Ctrl-C."""
    return 143 if isinstance(exc, Terminated) else 130


def interrupt_word(exc: BaseException) -> str:
    return "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"


def _stores_anything(out: Path | None) -> bool | None:
    """Whether ``out`` holds a stored run (a ``run.json`` at any depth); None if unknown."""
    if out is None:
        return None
    out = Path(out)
    try:
        return out.is_dir() and next(out.glob("**/run.json"), None) is not None
    except OSError:
        return None


@contextlib.contextmanager
def rerun_to_continue(out: Path | None = None):
    """For the commands whose rerun continues a stopped job (``compare``, ``sweep``): an
    interrupt exits 130 (a SIGTERM 143), a store, farm or OS error exits 1, each with one
    stderr line saying that the finished generations are kept and the same command
    continues — or, when ``out`` holds no stored run, that nothing was stored."""
    try:
        yield
    except KeyboardInterrupt as exc:
        typer.echo(
            f"comanwalk: {interrupt_word(exc)}; rerun the same command to continue", err=True
        )
        raise typer.Exit(interrupt_code(exc)) from None
    except (StoreError, FarmError, OSError) as exc:
        text = " ".join(str(exc).split())
        if _stores_anything(out) is False:
            typer.echo(f"comanwalk: error: {text}; nothing was stored", err=True)
        else:
            typer.echo(
                f"comanwalk: error: {text}; the finished generations are stored, rerun the "
                "same command to continue",
                err=True,
            )
        raise typer.Exit(1) from None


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


def _check_scheduler(address: str) -> None:
    """Fail fast (UsageError) on a tcp:// address with nothing listening."""
    u = urlparse(address if "://" in address else f"tcp://{address}")
    if u.scheme not in ("tcp", "tls", "ws", "wss", "inproc", "ucx"):
        raise UsageError(f"--scheduler {address!r} is not a scheduler address (tcp://HOST:PORT)")
    if u.scheme != "tcp":
        return
    try:
        port = u.port
    except ValueError:
        port = None
    if not u.hostname or port is None:
        raise UsageError(f"--scheduler {address!r} must be tcp://HOST:PORT")
    try:
        with socket.create_connection((u.hostname, port), timeout=SCHEDULER_TIMEOUT_S):
            pass
    except OSError as exc:
        raise UsageError(f"cannot reach the Dask scheduler at {address}: {exc}") from None


def prepare(
    cfg: Config,
    out_dir: str | Path | None = None,
    *,
    resume: bool = False,
    client: Any = None,
) -> Plan:
    """Validate a run completely, without writing anything.

    Checks the settings (:func:`check_config`); the output directory (a new run needs a missing
    or empty one; ``resume`` needs a valid store of the same configuration, replayed here, or a
    missing/empty directory, which starts the run); and, for backend ``dask``, connects to the
    scheduler (unless ``client`` is given).

    Raises:
        UsageError: For a usage error (settings, directory, scheduler).
        StoreError: For a store that is corrupt or from another configuration or code version.
    """
    check_config(cfg)
    directory = Path(out_dir) if out_dir is not None else default_out_dir(cfg)
    if directory.exists() and not directory.is_dir():
        raise UsageError(f"--out {directory} exists and is not a directory")
    opt = make_optimizer(cfg)
    meta = None
    fresh = not directory.exists() or is_empty_dir(directory)
    if not fresh and not resume and (directory / META_FILE).exists() and being_written(directory):
        raise UsageError(
            f"--out {directory} is being written by another comanwalk process; wait for it "
            "or choose another directory"
        )
    if not fresh and not resume:
        raise UsageError(
            f"--out {directory} is not empty; pass --resume to continue the run stored there, "
            "or choose another directory"
        )
    if fresh:
        trials = empty_frame()
    else:
        if not (directory / META_FILE).exists():
            raise UsageError(f"--resume: {directory} is not empty and holds no comanwalk run")
        meta = read_meta(directory)
        trials = read_trials(directory)
        check_same_run(cfg, meta["config"], directory)
        replay(opt, trials, cfg)
        if being_written(directory):  # refused now, not after the start
            raise UsageError(f"{directory} is being written by another process")
    owns = False
    if cfg.run.backend == "dask" and client is None and not (len(trials) >= cfg.run.trials):
        _check_scheduler(cfg.run.scheduler)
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
    cfg = plan.cfg
    run = cfg.run
    directory = plan.directory
    if plan.finished:
        close_client(plan)
        text = summary(plan.trials, cfg, directory)
        return LearnResult(directory, plan.trials, text, 0, True, cfg)

    n0 = len(plan.trials)
    if plan.resume:
        store = RunStore.open(directory)
        store.lock()
        if store.n_trials != n0:
            store.unlock()
            raise StoreError(f"{directory} changed since it was checked (another writer?)")
        store.cleanup_temp_files()
        meta = dict(store.meta)
        meta["sessions"] = [*meta.get("sessions", []), session_record(cfg, n0)]
        store.write_meta(meta)
    else:
        meta = {
            "config": cfgmod.to_dict(cfg),
            "seed": run.seed,
            "desired_speed_mps": run.speed_mps,
            "trials": run.trials,
            "started": now_iso(),
            "versions": package_versions(run.backend),
            "git": git_state(),
            "columns": f"see comanwalk.runs.store ({TRIALS_FILE})",
            "sessions": [session_record(cfg, 0)],
        }
        store = RunStore.create(directory, progress_meta(meta, plan.trials, cfg))
    say = (
        (lambda msg: None)
        if (quiet or progress is None)
        else (lambda msg: (progress.write(msg + "\n"), progress.flush()))
    )
    verb = f"resuming at trial {n0 + 1}" if n0 else "starting"
    where = f"{run.workers} loky workers" if run.backend == "loky" else f"dask {run.scheduler}"
    say(
        f"comanwalk learn: {verb}: {run.trials} trials at V_d = {run.speed_mps:g} m/s, "
        f"batch {run.batch}, {where} -> {directory}"
    )
    bar = Progress(run.trials, n0, progress, enabled=not quiet)
    opt = plan.optimizer
    try:
        # No more workers than a generation can use.
        workers = min(cfg.run.workers, cfg.run.batch)
        with Farm(cfg, workers=workers, trial_fn=trial_fn, client=plan.client) as farm:
            bar.update(store.trials)
            while opt.n_asked < run.trials:
                n = min(run.batch, run.trials - opt.n_asked)
                thetas = opt.ask(n)
                numbers = opt.last_trials
                parents, noises = opt.last_parents, opt.last_noise
                generation = opt.generation
                jobs = [
                    TrialJob.from_theta(
                        t, th, cfg.gait.parameter_names, run.speed_mps, trial_seed(run.seed, t)
                    )
                    for t, th in zip(numbers, thetas, strict=True)
                ]
                records = farm.run(jobs)
                rewards = np.array([float(r["reward"]) for r in records])
                opt.tell(thetas, rewards)
                store.append(stored_rows(jobs, records, generation, parents, noises))
                store.write_meta(progress_meta(meta, store.trials, cfg))
                bar.update(store.trials)
    finally:
        bar.close()
        store.unlock()
        close_client(plan)
    trials = store.trials
    return LearnResult(
        directory, trials, summary(trials, cfg, directory), len(trials) - n0, True, cfg
    )


def stored_rows(jobs, records, generation: int, parents=None, noises=None) -> list[dict]:
    """The store rows of one generation: each trial's record (defaults filled in for a
    minimal one) with the trial's number, generation, θ, desired speed, reward, parent,
    noise and seed; ``parents``/``noises`` default to none (not a perturbation)."""
    n = len(jobs)
    parents = [None] * n if parents is None else parents
    noises = [math.nan] * n if noises is None else noises
    rows = []
    for job, rec, parent, noise in zip(jobs, records, parents, noises, strict=True):
        row = {**_DEFAULT_RECORD, **rec}
        row.update(
            trial=job.trial,
            generation=generation,
            step_size_m=float(job.step_size_m),
            lateral_sway_m=float(job.sway_m),
            desired_speed_mps=float(job.speed_mps),
            reward=float(rec["reward"]),
            parent=parent,
            noise=noise,
            seed=job.seed,
            **dict(job.extra),
        )
        rows.append(row)
    return rows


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


# ----------------------------------------------------------------------------- the command


def fail(message: str, code: int = 2):
    """Print a one-line usage error on stderr and exit with ``code`` (2 by default)."""
    typer.echo(f"comanwalk: error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(code)


def learn_command(
    speed: float | None = typer.Option(
        None,
        "--speed",
        help="Desired walking speed V_d in m/s (required unless --config/--resume).",
    ),
    trials: int | None = typer.Option(None, "--trials", help="Trial budget N (default 120)."),
    init: int | None = typer.Option(None, "--init", help="Initial uniform trials L (rlpf.n_init)."),
    batch: int | None = typer.Option(
        None, "--batch", help="Trials per generation B (default 2; never tied to --workers)."
    ),
    workers: int | None = typer.Option(None, "--workers", help="Worker processes (default 2)."),
    seed: int | None = typer.Option(None, "--seed", help="Run seed (default 0)."),
    config: Path | None = typer.Option(
        None, "--config", help="TOML configuration, e.g. experiments/coman_0.05mps.toml."
    ),
    out: Path | None = typer.Option(
        None, "--out", help="Run directory (default results/<speed>-<seed>-<timestamp>)."
    ),
    resume: bool = typer.Option(
        False, "--resume", help="Continue the run stored in --out (replays its trials)."
    ),
    backend: str | None = typer.Option(None, "--backend", help="loky (default) or dask."),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Dask scheduler address tcp://HOST:PORT (--backend dask)."
    ),
    trial_timeout: float | None = typer.Option(
        None, "--trial-timeout", help="Wall-clock watchdog per trial in s (default 300)."
    ),
    quiet: bool = typer.Option(False, "--quiet", help="Print only the final summary."),
    servo: str | None = typer.Option(None, "--servo", help=cfgmod.SERVO_HELP),
    search: str | None = typer.Option(
        None,
        "--search",
        help="Extra gait parameters to search besides step size and sway, comma-separated: "
        "com_height_m, double_support_fraction, swing_height_m (gait.extra_parameters; boxes "
        "in the config).",
    ),
):
    """Learn walking gaits for a desired speed with RLPF; trials are stored in --out."""
    if resume and out is None:
        raise UsageError("--resume needs --out DIR, the run directory to continue")
    stored = None
    if resume and out.is_dir() and not is_empty_dir(out) and not (out / META_FILE).exists():
        raise UsageError(f"--resume: {out} is not empty and holds no comanwalk run")
    if resume and (out / META_FILE).exists():
        meta = read_meta(out)
        try:
            stored = cfgmod.from_dict(meta["config"])
        except ConfigError as exc:
            raise StoreError(f"{out}/{META_FILE}: configuration not readable: {exc}") from None
    if config is not None:
        base = cfgmod.load(config)
    elif stored is not None:
        base = stored
    else:
        if speed is None:
            raise UsageError("--speed is required (or give --config FILE)")
        base = Config()
    for flag, value, high, unit in (
        ("--speed", speed, limits.MAX_SPEED_MPS, "m/s"),
        ("--trial-timeout", trial_timeout, limits.MAX_TRIAL_TIMEOUT_S, "s"),
    ):
        if value is not None:
            try:
                limits.check_range(flag, value, 0.0, high, unit)
            except ValueError as exc:
                raise UsageError(str(exc)) from None
    if scheduler is not None and (backend or base.run.backend) != "dask":
        raise UsageError("--scheduler only applies to --backend dask")
    run_over = {
        "speed_mps": speed,
        "trials": trials,
        "batch": batch,
        "workers": workers,
        "seed": seed,
        "backend": backend,
        "scheduler": scheduler,
        "trial_timeout_s": trial_timeout,
    }
    over: dict[str, Any] = {"run": {k: v for k, v in run_over.items() if v is not None}}
    if init is not None:
        over["rlpf"] = {"n_init": init}
    if search is not None:
        names = [n.strip() for n in search.split(",") if n.strip() and n.strip() != "none"]
        over["gait"] = {"extra_parameters": names}
    cfg = cfgmod.with_servo(cfgmod.with_overrides(base, over), servo)
    plan = prepare(cfg, out, resume=resume)
    if plan.finished and not quiet:
        typer.echo(f"comanwalk learn: {plan.directory} is finished; nothing to do", err=True)
    try:
        result = execute(plan, progress=sys.stderr, quiet=quiet)
    except KeyboardInterrupt as exc:
        _report_interrupted(plan, interrupted=interrupt_word(exc))
        raise typer.Exit(interrupt_code(exc)) from None
    except (StoreError, FarmError, OSError) as exc:
        _report_interrupted(plan, str(exc))
        raise typer.Exit(1) from None
    typer.echo(result.summary)


def _report_interrupted(
    plan: Plan, error: str | None = None, interrupted: str = "interrupted"
) -> None:
    try:
        n = len(read_trials(plan.directory))
    except StoreError:
        n = "?"
    what = f"error: {' '.join(error.split())}; " if error else f"{interrupted}; "
    if not (plan.directory / META_FILE).exists():
        typer.echo(f"comanwalk: {what}nothing was stored", err=True)
        return
    typer.echo(
        f"comanwalk: {what}{n}/{plan.cfg.run.trials} trials are stored in {plan.directory}; "
        f"continue with: comanwalk learn --resume --out {plan.directory}",
        err=True,
    )


def main() -> None:
    """``python -m comanwalk.runs.learn``: the learn command on its own."""
    app = typer.Typer(add_completion=False)
    app.command()(learn_command)
    app()


if __name__ == "__main__":
    main()
