"""Commands that run trials and store them: learn, grid, compare, sweep.

The library (:mod:`comanwalk.runs`) names configuration keys and parameters in its messages
(``run.trials``, ``out_dir``); :data:`RUN_FLAGS` and each command's own map show the flags
instead (:func:`comanwalk.cli.common.guard`). A store, farm or file error while trials run
exits 1 with one line saying what is kept and how to continue (:func:`rerun_to_continue`,
:func:`_report_interrupted`); an interrupt exits 130, a SIGTERM 143.
"""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path
from typing import Any

import typer

from comanwalk import config as cfgmod
from comanwalk import limits
from comanwalk.cli.common import guard
from comanwalk.config import Config
from comanwalk.errors import FarmError, StoreError, UsageError
from comanwalk.runs import compare, grid, learn, sweep
from comanwalk.runs.gait_map import FIGURE_FILE, gait_map
from comanwalk.runs.interrupt import interrupt_code, interrupt_word
from comanwalk.runs.store import META_FILE, is_empty_dir, load_run, read_trials
from comanwalk.search import baselines

__all__ = [
    "COMMANDS",
    "RUN_FLAGS",
    "compare_command",
    "grid_command",
    "learn_command",
    "rerun_to_continue",
    "sweep_command",
]

#: The configuration keys the library names in its messages, as the flags that set them.
RUN_FLAGS = {
    "run.speed_mps": "--speed",
    "run.trials": "--trials",
    "run.seed": "--seed",
    "run.batch": "--batch",
    "run.workers": "--workers",
    "run.backend": "--backend",
    "run.scheduler": "--scheduler",
    "run.trial_timeout_s": "--trial-timeout",
    "rlpf.n_init": "--init",
}


def _flags(*names: str, **params: str) -> dict[str, str]:
    """The part of :data:`RUN_FLAGS` whose flags a command has, and the library parameters
    (``out_dir="--out"``) it names as flags."""
    return {**{k: v for k, v in RUN_FLAGS.items() if v in names}, **params}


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


# ----------------------------------------------------------------------------- learn


def _learn_config(
    speed, config: Path | None, out: Path | None, resume: bool, over: dict[str, Any], servo
) -> Config:
    """The configuration of ``learn``: ``--config``, else the stored one on ``--resume``,
    else the default; with the flags' overrides and the servo."""
    if resume and out is None:
        raise UsageError("--resume needs --out DIR, the run directory to continue")
    stored = None
    if resume and out.is_dir() and not is_empty_dir(out) and not (out / META_FILE).exists():
        raise UsageError(f"--resume: {out} is not empty and holds no comanwalk run")
    if resume and (out / META_FILE).exists():
        stored = load_run(out).config
    if config is not None:
        base = cfgmod.load(config)
    elif stored is not None:
        base = stored
    else:
        if speed is None:
            raise UsageError("--speed is required (or give --config FILE)")
        base = Config()
    run = over.get("run", {})
    if run.get("scheduler") is not None and run.get("backend", base.run.backend) != "dask":
        raise UsageError("--scheduler only applies to --backend dask")
    return cfgmod.with_servo(cfgmod.with_overrides(base, over), servo)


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
    cfg = _learn_config(speed, config, out, resume, over, servo)
    plan = learn.prepare(cfg, out, resume=resume)
    if plan.finished and not quiet:
        typer.echo(f"comanwalk learn: {plan.directory} is finished; nothing to do", err=True)
    try:
        result = learn.execute(plan, progress=sys.stderr, quiet=quiet)
    except KeyboardInterrupt as exc:
        _report_interrupted(plan, interrupted=interrupt_word(exc))
        raise typer.Exit(interrupt_code(exc)) from None
    except (StoreError, FarmError, OSError) as exc:
        _report_interrupted(plan, str(exc))
        raise typer.Exit(1) from None
    typer.echo(result.summary)


def _report_interrupted(
    plan: learn.Plan, error: str | None = None, interrupted: str = "interrupted"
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


# ----------------------------------------------------------------------------- compare


def compare_command(
    speed: float | None = typer.Option(
        None, "--speed", help="Desired walking speed V_d in m/s (required unless --config)."
    ),
    trials: int | None = typer.Option(
        None, "--trials", help="Trial budget of every search (default 120)."
    ),
    seeds: int = typer.Option(
        compare.DEFAULT_SEEDS, "--seeds", help="Seeds per method: run.seed, run.seed + 1, ..."
    ),
    out: Path | None = typer.Option(
        None, "--out", help="Comparison directory (default results/compare-<speed>-<timestamp>)."
    ),
    methods: str = typer.Option(
        ",".join(baselines.METHODS), "--methods", help="Comma-separated methods to compare."
    ),
    workers: int | None = typer.Option(None, "--workers", help="Worker processes (default 2)."),
    config: Path | None = typer.Option(
        None, "--config", help="TOML configuration, e.g. experiments/coman_0.05mps.toml."
    ),
    quiet: bool = typer.Option(False, "--quiet", help="Print only the table."),
    servo: str | None = typer.Option(None, "--servo", help=cfgmod.SERVO_HELP),
):
    """Compare RLPF with baselines on the same budget, seeds and farm; rerun to continue."""
    with rerun_to_continue(out):
        if config is not None:
            base = cfgmod.load(config)
        elif speed is None:
            raise UsageError("--speed is required (or give --config FILE)")
        else:
            base = Config()
        run_over = {"speed_mps": speed, "trials": trials, "workers": workers}
        cfg = cfgmod.with_overrides(
            base, {"run": {k: v for k, v in run_over.items() if v is not None}}
        )
        cfg = cfgmod.with_servo(cfg, servo)
        chosen = compare.parse_methods(methods)
        compare.seed_list(cfg, seeds)  # refused before anything else is checked
        result = compare.compare(cfg, chosen, seeds, out, progress=sys.stderr, quiet=quiet)
        from comanwalk.figures.compare import plot_compare  # matplotlib: only when drawing

        plot_compare(result.trials, result.methods, cfg, result.directory / compare.FIGURE_FILE)
    if quiet:  # otherwise compare() has said it already
        for note in result.skipped.values():
            typer.echo(f"comanwalk compare: skipping {note}", err=True)
    typer.echo(result.text)
    typer.echo(f"stored in {result.directory} ({compare.COMPARE_FILE}, {compare.FIGURE_FILE})")


# ----------------------------------------------------------------------------- sweep


def _report_map(gm, png_path) -> None:
    typer.echo(gm.table())
    for name in ("constant_period", "line"):
        if name in gm.fits:
            typer.echo(f"fit {name}: {gm.fits[name].describe()}")
    if not gm.fits:
        typer.echo("fit: no speed has a stable gait with a cost of transport")
    for note in gm.notes:
        typer.echo(f"note: {note}")
    typer.echo(f"{gm.json_path}")
    typer.echo(f"{png_path}")


def sweep_command(
    speeds: str | None = typer.Option(
        None,
        "--speeds",
        help="Comma-separated desired speeds in m/s, e.g. 0.03,0.05,0.08,0.1,0.12,0.15.",
    ),
    trials: int | None = typer.Option(
        None, "--trials", help="Trial budget of every speed (default 120)."
    ),
    seed: int | None = typer.Option(None, "--seed", help="Run seed of every speed (default 0)."),
    config: Path | None = typer.Option(
        None,
        "--config",
        help="TOML configuration of every speed (its speed is replaced); default: the built-in "
        "one, whose RLPF settings are the 0.05 m/s experiment's.",
    ),
    out: Path = typer.Option(
        sweep.DEFAULT_OUT, "--out", help="Sweep directory; speed V is run in <out>/v<V>/."
    ),
    workers: int | None = typer.Option(None, "--workers", help="Worker processes (default 2)."),
    quiet: bool = typer.Option(False, "--quiet", help="Print only the gait map."),
    servo: str | None = typer.Option(None, "--servo", help=cfgmod.SERVO_HELP),
    no_run: bool = typer.Option(
        False, "--no-run", help="Only redraw the gait map from the runs stored in --out."
    ),
):
    """Learn gaits at several speeds (one resumable run each, in <out>/v<speed>/) and draw the
    gait map: stable and walking step ranges and the most efficient step against speed, with a
    fitted model of the optimal step length (gait_map.json, gait_map.png)."""
    with rerun_to_continue(out):
        if no_run:
            given = [
                flag
                for flag, value in (
                    ("--speeds", speeds),
                    ("--trials", trials),
                    ("--seed", seed),
                    ("--config", config),
                    ("--workers", workers),
                    ("--servo", servo),
                )
                if value is not None
            ]
            if given:
                raise UsageError(
                    f"--no-run redraws the map of every run stored in --out; drop {given[0]}"
                )
            gm = gait_map(out)
        else:
            if speeds is None:
                raise UsageError("--speeds is required, e.g. --speeds 0.03,0.05,0.08,0.1")
            speed_list = sweep.parse_speeds(speeds)
            base = cfgmod.load(config) if config is not None else Config()
            over = {"trials": trials, "seed": seed, "workers": workers}
            base = cfgmod.with_overrides(
                base, {"run": {k: v for k, v in over.items() if v is not None}}
            )
            base = cfgmod.with_servo(base, servo)
            gm = sweep.sweep(base, speed_list, out, quiet=quiet, progress=sys.stderr).gait_map
        from comanwalk.figures.gait_map import plot_gait_map  # matplotlib: only when drawing

        png_path = out / FIGURE_FILE
        plot_gait_map(gm, png_path)
    _report_map(gm, png_path)


# ----------------------------------------------------------------------------- grid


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
    limits.check_count("--n-step", n_step, 2, limits.MAX_GRID_POINTS)
    limits.check_count("--n-sway", n_sway, 2, limits.MAX_GRID_POINTS)
    limits.check_count("--chunk", chunk, 1, limits.MAX_GRID_POINTS**2)
    cfg = cfgmod.load(config) if config else cfgmod.Config()
    cfg = cfgmod.with_overrides(cfg, {"run": {"speed_mps": speed, "workers": workers}})
    cfg = cfgmod.with_servo(cfg, servo)
    try:
        grid.run_grid(cfg, out, n_step, n_sway, chunk, resume)
    except OSError as exc:  # an unwritable --out, a full disk: one line, what is kept
        stored = (out / META_FILE).exists()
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


COMMANDS = {
    "learn": guard(
        learn_command,
        _flags(*RUN_FLAGS.values(), out_dir="--out", resume="--resume", quiet="--quiet"),
    ),
    "grid": guard(grid_command, _flags("--speed", "--workers", resume="--resume")),
    "compare": guard(
        compare_command,
        _flags(
            "--speed",
            "--trials",
            "--workers",
            out_dir="--out",
            methods="--methods",
            seeds="--seeds",
        ),
    ),
    "sweep": guard(
        sweep_command, _flags("--trials", "--seed", "--workers", out_dir="--out", speeds="--speeds")
    ),
}
