"""Ground truth: every gait of a dense grid over the parameter box (``comanwalk grid``).

Where is the stable region really? The grid answers it without an optimizer: an
``n_step × n_sway`` grid (end points included) over the gait box at one speed, simulated on
the same farm and logged in the same run store (``trials.parquet``: parent null, noise NaN,
generation = chunk of ``chunk`` trials), so that ``comanwalk plot`` and the cluster function
read it like a learn run. It is resumable: the store is rewritten after every chunk, and a
second invocation with ``--resume`` runs only the missing grid points (refusing a store made
with another grid or configuration).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import typer

from comanwalk import config as cfgmod
from comanwalk import limits
from comanwalk.runs.farm import Farm, TrialJob, trial_seed
from comanwalk.runs.learn import stored_rows
from comanwalk.runs.store import RunStore, StoreError, is_empty_dir, read_meta, read_trials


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

    ``limit`` stops after that many new trials (the rest is left for a ``resume``)."""
    spec = {"n_step": n_step, "n_sway": n_sway, "speed_mps": cfg.run.speed_mps}
    points = grid_points(cfg, n_step, n_sway)
    out = Path(out)
    if out.exists() and not is_empty_dir(out):
        if not resume:
            raise ValueError(f"{out} is not empty; pass --resume to complete the grid stored there")
        meta = read_meta(out)
        if meta.get("grid") != spec or cfgmod.comparable(
            meta.get("config", {})
        ) != cfgmod.comparable(cfg):
            raise ValueError(f"{out} holds another grid or configuration; refusing to mix them")
        store = RunStore.open(out)
    else:
        meta = {"grid": spec, "config": cfgmod.to_dict(cfg), "seed": cfg.run.seed}
        store = RunStore.create(out, meta)
    done = set(int(t) for t in read_trials(out)["trial"]) if resume else set()
    todo = [i for i in range(len(points)) if i + 1 not in done]
    if limit is not None:
        todo = todo[:limit]
    store.lock()
    try:
        with Farm(cfg, workers=min(cfg.run.workers, chunk)) as farm:
            generation = store.n_generations
            for start in range(0, len(todo), chunk):
                idx = todo[start : start + chunk]
                jobs = [
                    TrialJob(
                        i + 1,
                        float(points[i, 0]),
                        float(points[i, 1]),
                        cfg.run.speed_mps,
                        trial_seed(cfg.run.seed, i + 1),
                    )
                    for i in idx
                ]
                generation += 1
                store.append(stored_rows(jobs, farm.run(jobs), generation))
                n = store.n_trials
                if progress is not None:
                    progress.write(f"\rcomanwalk grid: {n}/{len(points)} trials")
                    progress.flush()
    finally:
        store.unlock()
        if progress is not None:
            progress.write("\n")
    return out


def grid_command(
    speed: float = typer.Option(0.05, "--speed", help="Desired speed V_d [m/s]."),
    n_step: int = typer.Option(20, "--n-step", help="Grid points along the step size."),
    n_sway: int = typer.Option(20, "--n-sway", help="Grid points along the lateral sway."),
    out: Path = typer.Option(..., "--out", help="Run directory to write (or complete)."),
    config: Path | None = typer.Option(None, "--config", help="TOML configuration file."),
    workers: int = typer.Option(2, "--workers", help="Worker processes."),
    chunk: int = typer.Option(10, "--chunk", help="Trials stored per write."),
    resume: bool = typer.Option(False, "--resume", help="Complete a stored grid."),
    servo: str | None = typer.Option(None, "--servo", help=cfgmod.SERVO_HELP),
):
    """Simulate a dense grid over the gait box (the ground truth for the RLPF runs)."""

    def fail(msg: str):
        typer.echo(f"comanwalk: error: {msg}", err=True)
        raise typer.Exit(2)

    try:
        limits.check_range("--speed", speed, 0.0, limits.MAX_SPEED_MPS, "m/s")
        limits.check_count("--n-step", n_step, 2, limits.MAX_GRID_POINTS)
        limits.check_count("--n-sway", n_sway, 2, limits.MAX_GRID_POINTS)
        limits.check_count("--workers", workers, 1, limits.MAX_WORKERS)
        limits.check_count("--chunk", chunk, 1, limits.MAX_GRID_POINTS**2)
    except ValueError as exc:
        fail(str(exc))
    try:
        cfg = cfgmod.load(config) if config else cfgmod.Config()
        cfg = cfgmod.with_overrides(cfg, {"run": {"speed_mps": speed, "workers": workers}})
        cfg = cfgmod.with_servo(cfg, servo)
        run_grid(cfg, out, n_step, n_sway, chunk, resume)
    except (ValueError, StoreError, json.JSONDecodeError) as exc:
        fail(str(exc))
    except OSError as exc:  # an unwritable --out, a full disk: one line, what is kept
        stored = (out / "run.json").exists()
        typer.echo(
            f"comanwalk: error: {' '.join(str(exc).split())}; "
            + (
                "the finished chunks are stored, rerun with --resume to continue"
                if stored
                else "nothing was stored"
            ),
            err=True,
        )
        raise typer.Exit(1) from None
