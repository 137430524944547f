"""Ground truth: every gait of a dense grid over the parameter box (``comanwalk grid``).

Where is the stable region really? The grid answers it without an optimizer: an
``n_step × n_sway`` grid (end points included) over the gait box at one speed, simulated on
the same farm and logged in the same run store (``trials.parquet``: parent null, noise NaN,
generation = chunk of ``chunk`` trials), so that ``comanwalk plot`` and the cluster function
read it like a learn run. It is resumable: the store is rewritten after every chunk, and a
second invocation with ``resume`` runs only the missing grid points (refusing a store made
with another grid or configuration). The command is :func:`comanwalk.cli.runs.grid_command`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from comanwalk import config as cfgmod
from comanwalk.errors import UsageError
from comanwalk.runs.farm import Farm
from comanwalk.runs.jobs import TrialJob, trial_seed
from comanwalk.runs.loop import stored_rows
from comanwalk.runs.progress import Progress
from comanwalk.runs.store import RunStore, check_unedited, is_empty_dir

__all__ = ["grid_points", "run_grid", "store_in_chunks"]


def grid_points(cfg: cfgmod.Config, n_step: int, n_sway: int) -> np.ndarray:
    """(n_step · n_sway, 2) grid points (step size [m], sway [m]), step-major order."""
    (slo, shi), (alo, ahi) = cfg.gait.bounds[:2]  # extra parameters stay at their pattern values
    steps = np.linspace(slo, shi, n_step)
    sways = np.linspace(alo, ahi, n_sway)
    return np.array([(s, a) for s in steps for a in sways])


def run_grid(
    cfg: cfgmod.Config,
    out: Path,
    n_step: int = 20,
    n_sway: int = 20,
    chunk: int = 10,
    resume: bool = False,
    progress=sys.stderr,
    limit: int | None = None,
) -> Path:
    """Simulate the grid (or its missing points) and store every trial.

    ``limit`` stops after that many new trials (the rest is left for a ``resume``).

    Raises:
        UsageError: ``out`` holds something else (without ``resume``: anything).
        StoreError: ``out`` holds a corrupt store.
    """
    spec = {"n_step": n_step, "n_sway": n_sway, "speed_mps": cfg.run.speed_mps}
    points = grid_points(cfg, n_step, n_sway)
    out = Path(out)
    if out.exists() and not is_empty_dir(out):
        if not resume:
            raise UsageError(f"{out} is not empty; pass resume to complete the grid stored there")
        store = RunStore.open(out)
        meta = store.meta
        check_unedited(out, meta)
        if meta.get("grid") != spec or cfgmod.comparable(
            meta.get("config", {})
        ) != cfgmod.comparable(cfg):
            raise UsageError(f"{out} holds another grid or configuration; refusing to mix them")
    else:
        meta = {"grid": spec, "config": cfgmod.to_dict(cfg), "seed": cfg.run.seed}
        store = RunStore.create(out, meta)
    done = set(int(t) for t in store.trials["trial"]) if resume else set()
    todo = [i for i in range(len(points)) if i + 1 not in done]
    if limit is not None:
        todo = todo[:limit]
    bar = Progress(
        len(points), len(points) - len(todo), progress, label="grid", speed_mps=cfg.run.speed_mps
    )
    jobs = [
        TrialJob(
            i + 1,
            float(points[i, 0]),
            float(points[i, 1]),
            cfg.run.speed_mps,
            trial_seed(cfg.run.seed, i + 1),
        )
        for i in todo
    ]
    store_in_chunks(store, cfg, jobs, chunk, bar)
    return out


def store_in_chunks(store: RunStore, cfg: cfgmod.Config, jobs: list, chunk: int, bar) -> None:
    """Run ``jobs`` (:class:`~comanwalk.runs.jobs.TrialJob`, in trial order) on a farm of
    ``cfg`` and append them to ``store`` ``chunk`` at a time, one generation each, so that a
    kill loses at most one chunk; ``bar`` (a :class:`~comanwalk.runs.progress.Progress`) is
    updated after each and closed, and the store's lock is held meanwhile and released."""
    store.lock()
    try:
        with Farm(cfg, workers=min(cfg.run.workers, chunk)) as farm:
            generation = store.n_generations
            for start in range(0, len(jobs), chunk):
                part = jobs[start : start + chunk]
                generation += 1
                store.append(stored_rows(part, farm.run(part), generation))
                bar.update(store.trials)
    finally:
        bar.close()
        store.unlock()
