"""The one generation loop of a search run and its replay (docs/design.md "Data flow").

A search run (``learn``: RLPF; ``compare``: RLPF or a baseline) is a loop of generations:
the optimizer asks B trials (``run.batch``; fewer for the last generation), the farm
(:mod:`comanwalk.runs.farm`) simulates them, the optimizer is told their rewards (eq. 4) and
the generation is appended to the store (:mod:`comanwalk.runs.store`) atomically, with
``run.json``'s progress. Trial ``n`` of a run seeded ``s`` gets the seed
:func:`comanwalk.runs.jobs.trial_seed` ``(s, n)``.

Resume is by :func:`replay`: a fresh optimizer is asked each stored generation again, the
asked θ (exactly), parents, noise fractions and seeds are checked against the stored rows,
and the stored rewards are told. Every optimizer is deterministic given its seed, so the
continued run equals an uninterrupted one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from comanwalk.config import Config
from comanwalk.errors import StoreError
from comanwalk.outcome.result import TrialResult
from comanwalk.runs.columns import empty_frame
from comanwalk.runs.farm import Farm
from comanwalk.runs.jobs import TrialJob, trial_seed
from comanwalk.runs.meta import progress_meta, session_record
from comanwalk.runs.progress import Progress
from comanwalk.runs.store import RunStore

__all__ = [
    "generation_sizes",
    "open_store",
    "replay",
    "run_generations",
    "stored_rows",
]

#: Measurement defaults for fields a (custom) trial function does not return.
_DEFAULT_RECORD = TrialResult().to_dict()


def generation_sizes(cfg: Config, n_done: int) -> list[int]:
    """Sizes of the generations that hold the first ``n_done`` trials of a run of ``cfg``:
    ``run.batch`` each, the last one cut at the budget ``run.trials``."""
    sizes, done = [], 0
    while done < n_done:
        sizes.append(min(cfg.run.batch, cfg.run.trials - done))
        done += sizes[-1]
    return sizes


def _none_if_nan(value):
    return None if value is None or pd.isna(value) else value


def replay(opt, trials: pd.DataFrame, cfg: Config) -> None:
    """Rebuild a fresh optimizer ``opt`` (RLPF or a baseline, as the run made it) from the
    stored rows ``trials`` of a run of ``cfg``.

    Raises:
        StoreError: If the rows are not what this configuration and code produce (another
            budget, batch size, seed, speed or optimizer setting).
    """
    n = len(trials)
    if n > cfg.run.trials:
        raise StoreError(f"the store holds {n} trials, more than the budget of {cfg.run.trials}")
    expected = generation_sizes(cfg, n)
    groups = [g for _, g in trials.groupby("generation", sort=True)]
    sizes = [len(g) for g in groups]
    if sizes != expected:
        raise StoreError(
            f"the stored generations have {sizes} trials, batch {cfg.run.batch} gives {expected}"
        )
    names = list(cfg.gait.parameter_names)
    for g in groups:
        stored = g[names].to_numpy(dtype=float)
        asked = opt.ask(len(g))
        if not np.array_equal(asked, stored):
            k = int(np.flatnonzero(np.any(asked != stored, axis=1))[0])
            raise StoreError(
                f"replay differs from the store at trial {int(g['trial'].iloc[k])}: stored "
                f"{stored[k].tolist()}, asked {asked[k].tolist()} (another configuration, "
                "seed or batch size?)"
            )
        for k, (_, row) in enumerate(g.iterrows()):
            trial = int(row["trial"])
            parent, noise = _none_if_nan(opt.last_parents[k]), _none_if_nan(opt.last_noise[k])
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
        opt.tell(asked, g["reward"].to_numpy(dtype=float))


def stored_rows(
    jobs: Sequence[TrialJob],
    records: Sequence[dict],
    generation: int,
    parents: Sequence[int | None] | None = None,
    noises: Sequence[float | None] | None = None,
) -> list[dict]:
    """The store rows of one generation: each trial's record (the defaults of
    :class:`~comanwalk.outcome.result.TrialResult` filled in for a minimal one) with the
    job's columns (:meth:`~comanwalk.runs.farm.TrialJob.columns`), the generation, reward,
    parent and noise; ``parents``/``noises`` default to none (not a perturbation)."""
    n = len(jobs)
    parents = [None] * n if parents is None else parents
    noises = [math.nan] * n if noises is None else noises
    rows = []
    for job, rec, parent, noise in zip(jobs, records, parents, noises, strict=True):
        row = {**_DEFAULT_RECORD, **rec}
        row.update(
            job.columns(),
            trial=job.trial,
            generation=generation,
            reward=float(rec["reward"]),
            parent=parent,
            noise=noise,
        )
        rows.append(row)
    return rows


def open_store(
    directory: Path,
    cfg: Config,
    n_stored: int | None,
    new_meta: Callable[[], dict],
    check: Callable[[RunStore], None] | None = None,
) -> tuple[RunStore, dict]:
    """The store of a run, locked for writing, and its ``run.json``.

    ``n_stored`` is the number of trials found when the run was checked (``None``: a new
    run, created with ``new_meta()``). An existing store is locked, must still hold
    ``n_stored`` trials, has its leftover temporary files removed, is passed to ``check``
    (e.g. a :func:`replay`; the lock is released if it raises) and gets a new ``sessions``
    entry.

    Raises:
        StoreError: another writer holds the lock or changed the store since it was checked.
    """
    if n_stored is None:
        meta = new_meta()
        return RunStore.create(directory, progress_meta(meta, empty_frame(), cfg)), meta
    store = RunStore.open(directory)
    store.lock()
    try:
        if store.n_trials != n_stored:
            raise StoreError(f"{directory} changed since it was checked (another writer?)")
        store.cleanup_temp_files()
        if check is not None:
            check(store)
    except BaseException:
        store.unlock()
        raise
    meta = dict(store.meta)
    meta["sessions"] = [*meta.get("sessions", []), session_record(cfg, n_stored)]
    store.write_meta(meta)
    return store, meta


def run_generations(
    opt,
    farm: Farm,
    store: RunStore,
    cfg: Config,
    meta: dict,
    bar: Progress,
    on_generation: Callable[[dict, float, float], dict] | None = None,
    after_store: Callable[[pd.DataFrame], object] | None = None,
) -> dict:
    """Ask, simulate, tell and store generations until ``opt`` has asked ``run.trials``.

    After each generation ``on_generation(meta, optimizer_s, wall_s)`` may update
    ``run.json`` (``optimizer_s``: time in ``ask``/``tell`` [s]; ``wall_s``: the
    generation's wall-clock time [s]); then the progress is written, ``after_store`` is
    given the generation's stored rows (e.g. a mirror to an Optuna study; it must not
    raise) and ``bar`` updated. Returns the last ``run.json`` written.
    """
    run = cfg.run
    while opt.n_asked < run.trials:
        t0 = time.monotonic()
        n = min(run.batch, run.trials - opt.n_asked)
        thetas = opt.ask(n)
        parents, noises = list(opt.last_parents), list(opt.last_noise)
        t_opt = time.monotonic() - t0
        jobs = [
            TrialJob.from_theta(
                t, th, cfg.gait.parameter_names, run.speed_mps, trial_seed(run.seed, t)
            )
            for t, th in enumerate(thetas, start=opt.n_asked - n + 1)
        ]
        records = farm.run(jobs)
        rewards = np.array([float(r["reward"]) for r in records])
        t1 = time.monotonic()
        opt.tell(thetas, rewards)
        t_opt += time.monotonic() - t1
        generation = store.n_generations + 1
        store.append(stored_rows(jobs, records, generation, parents, noises))
        if on_generation is not None:
            meta = on_generation(meta, t_opt, time.monotonic() - t0)
        meta = progress_meta(meta, store.trials, cfg)
        store.write_meta(meta)
        if after_store is not None:
            after_store(store.trials.tail(n))
        bar.update(store.trials)
    return meta
