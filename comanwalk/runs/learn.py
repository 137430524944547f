"""``comanwalk learn``: RLPF searches the gait parameters θ = (step size, lateral sway) for a
desired walking speed, one simulated trial per θ (paper §4–§5).

The loop (docs/design.md "Data flow", :mod:`comanwalk.runs.loop`): the optimizer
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

import re
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import pandas as pd

from comanwalk import config as cfgmod
from comanwalk.config import Config
from comanwalk.errors import ConfigError, FarmError, UsageError
from comanwalk.outcome.criteria import stable_mask
from comanwalk.outcome.tally import as_list, tally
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
from comanwalk.runs.progress import Progress, sayer, summary_number
from comanwalk.runs.store import (
    META_FILE,
    being_written,
    check_unedited,
    is_empty_dir,
    load_run,
    write_json_into,
)
from comanwalk.runs.trial import run_trial
from comanwalk.search.rlpf import RLPF

#: The run's summary (:func:`summary_record`), written at the end of every session.
SUMMARY_FILE = "summary.json"

__all__ = [
    "SUMMARY_FILE",
    "LearnResult",
    "Plan",
    "check_same_run",
    "close_client",
    "default_out_dir",
    "execute",
    "learn",
    "make_optimizer",
    "stable_clusters",
    "next_steps",
    "prepare",
    "summary",
    "summary_record",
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

#: Columns of the summary: a longer line is wrapped at a space, never inside a word or a number.
SUMMARY_WIDTH = 80


def _parameter(name: str, value: float) -> str:
    """A gait parameter as the summary writes it: a length (``…_m``) in metres to 0.1 mm,
    anything else (a fraction) to 4 significant digits."""
    return summary_number(value, ".4f" if name.endswith("_m") else ".4g")


#: Spaces the summary is never wrapped at: between a word and a number (``trial 79``,
#: ``speed 0.0501``), between a number and the word after it (``0.0501 m/s``, ``8/8
#: trials``) and around ``=``.
_GLUED = re.compile(r"(?<=[A-Za-z_]) (?=-?\d)|(?<=\d) (?=[A-Za-z])| (?==)|(?<==) ")
_NBSP = "\u00a0"  # not a break for textwrap; written back as a space


def _wrapped(lines: list[str]) -> str:
    """The lines wrapped at :data:`SUMMARY_WIDTH` columns, only at spaces and never inside a
    quantity (:data:`_GLUED`); a continuation is indented 4 columns past its line's own."""
    out = []
    for line in lines:
        body = line.lstrip(" ")
        indent = line[: len(line) - len(body)]
        wrapped = textwrap.wrap(
            _GLUED.sub(_NBSP, body),
            SUMMARY_WIDTH,
            initial_indent=indent,
            subsequent_indent=indent + "    ",
            break_long_words=False,
            break_on_hyphens=False,
        )
        out += [w.replace(_NBSP, " ") for w in wrapped] or [line]
    return "\n".join(out)


def _gait(row: pd.Series, names) -> dict:
    return {n: float(row[n]) for n in names}


def stable_clusters(trials: pd.DataFrame, cfg: Config) -> list:
    """The clusters of the stable trials in the searched parameters
    (:func:`comanwalk.search.clusters.cluster_rows`, normalised by the gait box)."""
    from comanwalk.search.clusters import cluster_rows

    names, bounds = cfg.gait.parameter_names, cfg.gait.bounds
    return cluster_rows(trials, names, bounds, stable_mask(trials))[0]


def summary_record(
    trials: pd.DataFrame,
    cfg: Config,
    directory: Path | str | None = None,
    meta: dict | None = None,
    clusters: list | None = None,
) -> dict:
    """What ``summary.json`` holds: the run's settings, counts per outcome, the best gait by
    reward, the walking gait closest to V_d, the step-size ranges [m] of the stable and
    walking gaits (all from the one run summary, :func:`comanwalk.outcome.tally.tally`), the
    clusters of stable gaits and the run's wall time [s] (all sessions; None for a run stored
    before it was recorded)."""

    names = list(cfg.gait.parameter_names)
    t = tally(trials, cfg.run.speed_mps)
    n = t.n
    record: dict[str, Any] = {
        "directory": None if directory is None else str(directory),
        "speed_mps": cfg.run.speed_mps,
        "seed": cfg.run.seed,
        "servo": cfg.sim.actuators.servo,
        "trials": n,
        "budget": cfg.run.trials,
        "generations": int(trials["generation"].max()) if n else 0,
        "finished": n >= cfg.run.trials,
        "wall_time_s": None if meta is None else meta.get("wall_time_s"),
        "outcomes": t.counts,
        "stable": t.n_stable,
        "walking": t.n_walking,
        "stable_step_range_m": as_list(t.stable_step_range_m),
        "walking_step_range_m": as_list(t.walking_step_range_m),
        "best": None,
        "best_walking": None,
        "clusters": [],
    }
    if n == 0:
        return record
    if t.best is not None:
        row = trials.iloc[t.best]
        record["best"] = {
            "trial": int(row["trial"]),
            **_gait(row, names),
            "speed_mps": float(row["speed_mps"]),
            "reward": float(row["reward"]),
            "outcome": str(t.outcome[t.best]),
        }
    if t.closest_walking is not None:
        row = trials.iloc[t.closest_walking]
        record["best_walking"] = {
            "trial": int(row["trial"]),
            **_gait(row, names),
            "speed_mps": float(row["speed_mps"]),
            "speed_error_mps": abs(float(row["speed_mps"]) - cfg.run.speed_mps),
            "reward": float(row["reward"]),
        }
    if clusters is None:
        clusters = stable_clusters(trials, cfg)
    record["clusters"] = [
        {
            "label": c.label,
            "size": c.size,
            "best_trial": c.best_trial,
            "best_reward": c.best_reward,
            "lows": dict(zip(names, map(float, c.lows), strict=True)),
            "highs": dict(zip(names, map(float, c.highs), strict=True)),
            "centre": dict(zip(names, map(float, c.centre), strict=True)),
        }
        for c in clusters
    ]
    return record


def summary(
    trials: pd.DataFrame,
    cfg: Config,
    directory: Path | str | None = None,
    meta: dict | None = None,
    clusters: list | None = None,
) -> str:
    """The final report: best gait, the walking gait closest to V_d, counts, clusters of
    stable gaits (``clusters``: :func:`stable_clusters`, computed here if not given), wall
    time. Lengths in metres to 0.1 mm and speeds to 0.1 mm/s (:func:`summary_number`: no
    ``-0.0000``); lines wrapped at spaces to :data:`SUMMARY_WIDTH` columns."""
    from comanwalk.runs.progress import format_duration
    from comanwalk.search.clusters import describe

    n = len(trials)
    lines = []
    head = f"run {directory}: " if directory is not None else ""
    gens = int(trials["generation"].max()) if n else 0
    servo = cfg.sim.actuators.servo
    servo_note = "" if servo == "paper" else f", {servo} servo (an extension)"
    wall = None if meta is None else meta.get("wall_time_s")
    wall_note = "" if wall is None else f" in {format_duration(wall)}"
    lines.append(
        f"{head}{n}/{cfg.run.trials} trials in {gens} generations{wall_note} at V_d = "
        f"{cfg.run.speed_mps:g} m/s (seed {cfg.run.seed}, batch {cfg.run.batch}{servo_note})"
    )
    if n == 0:
        lines.append("no trial stored yet")
        return _wrapped(lines)
    t = tally(trials, cfg.run.speed_mps)
    num = summary_number
    if t.best is None:
        lines.append("best gait: no trial has a reward")
    else:
        best = trials.iloc[t.best]
        fell = f"fell: {best['fall_reason'] or best['status']}"
        verdict = f"stable, {t.outcome[t.best]}" if t.stable[t.best] else fell
        extras = "".join(f", {n} {_parameter(n, best[n])}" for n in cfg.gait.extra_parameters)
        lines.append(
            f"best gait: trial {int(best['trial'])}, step size {num(best['step_size_m'])} m, "
            f"lateral sway {num(best['lateral_sway_m'])} m{extras}, speed "
            f"{num(best['speed_mps'])} m/s, reward {num(best['reward'], '.1f')} ({verdict})"
        )
    if t.closest_walking is None:
        lines.append("closest walking gait: none of the trials walks")
    else:
        row = trials.iloc[t.closest_walking]
        lines.append(
            f"closest walking gait: trial {int(row['trial'])}, step size "
            f"{num(row['step_size_m'])} m, lateral sway {num(row['lateral_sway_m'])} m, speed "
            f"{num(row['speed_mps'])} m/s (|V - V_d| = "
            f"{num(abs(row['speed_mps'] - cfg.run.speed_mps))} m/s)"
        )
    counts = t.counts
    others = ", ".join(f"{k} {counts[k]}" for k in ("infeasible", "failed", "timeout") if counts[k])
    lines.append(
        f"stable trials: {t.n_stable} of {n}, {t.n_walking} walking "
        f"(fell {t.n_fell}{', ' + others if others else ''})"
    )
    lines.append("outcomes: " + ", ".join(f"{v} {k}" for k, v in t.present().items()))
    if clusters is None:
        clusters = stable_clusters(trials, cfg)
    lines.append(f"clusters of stable gaits: {len(clusters)}")
    described = describe(clusters, cfg.gait.parameter_names, fmt=_parameter)
    lines.extend(f"  {line}" for line in described)
    return _wrapped(lines)


def next_steps(directory: Path | str, trials: pd.DataFrame, cfg: Config) -> str:
    """The commands to look further at a run, one a line below ``next:``: its figures, its
    report, a gait's snapshots (the walking gait closest to V_d, else the best by reward)."""
    d = str(directory)
    n = len(trials)
    if n == 0:
        return f"next: comanwalk learn --resume --out {d}"
    t = tally(trials, cfg.run.speed_mps)
    row = t.closest_walking if t.closest_walking is not None else t.best
    trial = int(trials.iloc[0 if row is None else row]["trial"])
    commands = [
        f"comanwalk plot {d}",
        f"comanwalk report {d} --html",
        f"comanwalk snapshots {d} --trial {trial}",
    ]
    # One command a line: three on one line pass 80 columns for any run directory's name.
    return "\n".join(["next:", *(f"  {c}" for c in commands)])


# ----------------------------------------------------------------------------- the run


def default_out_dir(cfg: Config, root: str | Path = "results") -> Path:
    """``results/v<speed>-seed<seed>-<timestamp>`` (a numbered suffix if that exists)."""
    return timestamped_dir(root, f"v{cfg.run.speed_mps:g}-seed{cfg.run.seed}")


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
    optuna_storage: str | None = None  # an Optuna RDB URL the trials are mirrored to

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
    meta: dict | None = field(repr=False, default=None)  # run.json as last written
    summary_path: Path | None = None  # summary.json (None when nothing ran)


def _check_directory(directory: Path, resume: bool) -> bool:
    """Whether ``directory`` is fresh (missing or empty); refuses one a run cannot use."""
    if directory.exists() and not directory.is_dir():
        raise UsageError(f"out_dir {directory} exists and is not a directory")
    fresh = not directory.exists() or is_empty_dir(directory)
    if not fresh and being_written(directory):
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
    optuna_storage: str | None = None,
) -> Plan:
    """Validate a run completely, without writing anything.

    Checks the settings (:func:`comanwalk.runs.checks.check_config`); the output directory
    (a new run needs a missing or empty one; ``resume`` needs a valid store of the same
    configuration, replayed here, or a missing/empty directory, which starts the run); and,
    for backend ``dask``, connects to the scheduler (unless ``client`` is given).
    ``optuna_storage`` (an Optuna RDB URL such as ``sqlite:///search.db``) mirrors every
    stored trial into an Optuna study (:mod:`comanwalk.runs.optuna_mirror`); the store stays
    the source of truth, and a mirror failure is a warning.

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
        check_unedited(directory, meta)  # run.json is the configuration the rows were made with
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
    if optuna_storage is not None:
        from comanwalk.runs.optuna_mirror import check_storage

        check_storage(optuna_storage)
    return Plan(
        cfg, directory, bool(resume and not fresh), opt, trials, meta, client, owns, optuna_storage
    )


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
    say = sayer(progress, quiet)
    if plan.finished:
        close_client(plan)
        meta = plan.meta
        text = summary(plan.trials, cfg, directory, meta)
        return LearnResult(directory, plan.trials, text, 0, True, cfg, meta=meta)

    mirror = None
    if plan.optuna_storage is not None:
        from comanwalk.runs.optuna_mirror import OptunaMirror

        mirror = OptunaMirror(plan.optuna_storage, cfg, directory, emit_warnings=False)
        if not mirror.enabled:  # nothing is stored yet: refuse rather than run unmirrored
            raise UsageError(f"optuna_storage: {mirror.open_error}; nothing was run")
        mirror.emit_to(lambda message: say(f"comanwalk learn: warning: {message}"))
    n0 = len(plan.trials)
    store, meta = open_store(directory, cfg, n0 if plan.resume else None, lambda: new_meta(cfg))
    verb = f"resuming at trial {n0 + 1}" if n0 else "starting"
    where = f"{run.workers} loky workers" if run.backend == "loky" else f"dask {run.scheduler}"
    say(
        f"comanwalk learn: {verb}: {run.trials} trials at V_d = {run.speed_mps:g} m/s, "
        f"batch {run.batch}, {where} -> {directory}"
    )
    feed = None
    if mirror is not None:
        from comanwalk.runs.optuna_mirror import MirrorThread

        say(f"comanwalk learn: mirroring trials to the Optuna study {mirror.study_name!r}")
        feed = MirrorThread(mirror)  # the database never holds up the search
        if n0:
            feed.submit(store.trials)
    bar = Progress(
        run.trials, n0, progress, enabled=not quiet, label="learn", speed_mps=run.speed_mps
    )
    finished = False
    try:
        # No more workers than a generation can use.
        workers = min(run.workers, run.batch)
        with Farm(cfg, workers=workers, trial_fn=trial_fn, client=plan.client) as farm:
            bar.update(store.trials)
            meta = run_generations(
                plan.optimizer,
                farm,
                store,
                cfg,
                meta,
                bar,
                on_generation=_add_wall_time,
                after_store=None if feed is None else feed.submit,
            )
        trials = store.trials
        clusters = stable_clusters(trials, cfg)  # once, for the file and the text
        record = summary_record(trials, cfg, directory, meta, clusters)
        summary_path = write_json_into(directory, SUMMARY_FILE, record)
        finished = True
    finally:
        bar.close()
        store.unlock()
        close_client(plan)
        if feed is not None:  # an interrupt does not wait for the database
            feed.close(60.0 if finished else 1.0)
    return LearnResult(
        directory,
        trials,
        summary(trials, cfg, directory, meta, clusters),
        len(trials) - n0,
        True,
        cfg,
        meta=meta,
        summary_path=summary_path,
    )


def _add_wall_time(meta: dict, optimizer_s: float, wall_s: float) -> dict:
    """``run.json`` with the generation's wall-clock time [s] added to ``wall_time_s`` (the
    run's wall time over all its sessions)."""
    return {**meta, "wall_time_s": float(meta.get("wall_time_s", 0.0)) + wall_s}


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
    optuna_storage: str | None = None,
) -> LearnResult:
    """Validate (:func:`prepare`) and run (:func:`execute`) a learning run."""
    plan = prepare(cfg, out_dir, resume=resume, client=client, optuna_storage=optuna_storage)
    return execute(plan, trial_fn=trial_fn, progress=progress, quiet=quiet)
