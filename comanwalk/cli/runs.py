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
from comanwalk.cli.common import (
    config_default,
    error_text,
    guard,
    out_dir_option,
    servo_option,
    settings_option,
)
from comanwalk.config import Config
from comanwalk.errors import BusyError, FarmError, StoreError, UsageError
from comanwalk.gait import parameters as gait_parameters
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

#: Where ``learn`` and ``compare`` store a run unless --out says (:func:`learn.default_out_dir`,
#: :func:`compare.default_out_dir`; the timestamp is the start's).
LEARN_OUT = "results/v<speed>-seed<seed>-<timestamp>"
COMPARE_OUT = "results/compare-<speed>-<timestamp>"

#: The configuration keys the library names in its messages, as the flags that set them.
RUN_FLAGS = {
    "optuna_storage": "--optuna-storage",
    "storage_url": "--optuna-storage",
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


def search_help() -> str:
    """The help of ``learn --search``: the extra gait parameters of the registry
    (:data:`comanwalk.gait.parameters.EXTRA`, `docs/design.md` "Seams"), each with its
    description and unit."""
    base = " and ".join(p.words for p in gait_parameters.BASE)
    choices = ", ".join(
        f"{p.name} ({p.description}, {p.symbol} [{p.unit}])" for p in gait_parameters.EXTRA
    )
    return (
        f"Extra gait parameters to search besides {base}, comma-separated: {choices}, or none "
        "(gait.extra_parameters; boxes in the config)."
    )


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
        text = error_text(exc)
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
    speed,
    config: Path | None,
    out: Path | None,
    resume: bool,
    over: dict[str, Any],
    servo,
    settings: list[str] | None = None,
) -> Config:
    """The configuration of ``learn``: ``--config``, else the stored one on ``--resume``,
    else the default; then the ``--set`` settings, the flags' overrides and the servo."""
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
    base = cfgmod.with_settings(base, settings)
    run = over.get("run", {})
    if run.get("scheduler") is not None and run.get("backend", base.run.backend) != "dask":
        raise UsageError("--scheduler only applies to --backend dask")
    return cfgmod.with_servo(cfgmod.with_overrides(base, over), servo)


def _fit_initial_design(
    cfg: Config, trials, design_given: bool, resume: bool, settings, quiet: bool
) -> Config:
    """A ``--trials`` budget below the initial uniform design L (``rlpf.n_init``, 20 by
    default) that nobody chose shrinks the design to the budget (and the first generation
    with it), and says so: ``learn --speed 0.05 --trials 10`` is a quick look, not an error.
    A design the user set (``--init``, ``--set rlpf.n_init=…``, a file's) is kept and checked
    as given; a resumed run keeps its stored one."""
    chosen = design_given or any(str(s).startswith("rlpf.n_init") for s in settings or ())
    if trials is None or chosen or resume or cfg.run.trials >= cfg.rlpf.n_init:
        return cfg
    n = cfg.run.trials
    if not quiet:
        typer.echo(
            f"comanwalk learn: --trials {n} is below the initial uniform design of "
            f"{cfg.rlpf.n_init} trials: the design shrinks to {n} (--init {n}), so every trial "
            "is a uniform draw",
            err=True,
        )
    return cfgmod.with_overrides(
        cfg, {"rlpf": {"n_init": n}, "run": {"batch": min(cfg.run.batch, n)}}
    )


def learn_command(
    speed: float | None = typer.Option(
        None,
        "--speed",
        help="Desired walking speed V_d [m/s] (required unless --config/--resume).",
    ),
    trials: int | None = typer.Option(
        None, "--trials", help="Trial budget N.", show_default=config_default("run.trials")
    ),
    init: int | None = typer.Option(
        None,
        "--init",
        help="Initial uniform trials L (rlpf.n_init).",
        show_default=config_default("rlpf.n_init"),
    ),
    batch: int | None = typer.Option(
        None,
        "--batch",
        help="Trials per generation B (never tied to --workers).",
        show_default=config_default("run.batch"),
    ),
    workers: int | None = typer.Option(
        None, "--workers", help="Worker processes.", show_default=config_default("run.workers")
    ),
    seed: int | None = typer.Option(
        None, "--seed", help="Run seed.", show_default=config_default("run.seed")
    ),
    config: Path | None = typer.Option(
        None, "--config", help="TOML configuration, e.g. experiments/coman_0.05mps.toml."
    ),
    out: Path | None = out_dir_option("Run directory.", LEARN_OUT),
    resume: bool = typer.Option(
        False, "--resume", help="Continue the run stored in --out (replays its trials)."
    ),
    backend: str | None = typer.Option(
        None,
        "--backend",
        metavar="|".join(cfgmod.BACKENDS),
        help="Where trials run: loky (local worker processes) or dask (a cluster).",
        show_default=config_default("run.backend"),
    ),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Dask scheduler address tcp://HOST:PORT (--backend dask)."
    ),
    trial_timeout: float | None = typer.Option(
        None,
        "--trial-timeout",
        help="Wall-clock watchdog per trial [s].",
        show_default=config_default("run.trial_timeout_s"),
    ),
    quiet: bool = typer.Option(False, "--quiet", help="Print only the final summary."),
    optuna_storage: str | None = typer.Option(
        None,
        "--optuna-storage",
        help="Mirror every stored trial into an Optuna study in this storage, e.g. "
        "sqlite:///search.db, and watch it live with `optuna-dashboard sqlite:///search.db`.",
    ),
    figures: bool = typer.Option(
        True,
        "--figures/--no-figures",
        help="Draw the run's figures into the run directory at the end.",
    ),
    servo: str | None = servo_option(),
    steps: int | None = typer.Option(
        None,
        "--steps",
        help="Steps of every trial's walk (gait.n_steps; the paper's 4): the reward of eq. (4) "
        "then scores N-step walks, a search for gaits that keep walking.",
        show_default=config_default("gait.n_steps"),
    ),
    settings: list[str] | None = settings_option(),
    search: str | None = typer.Option(
        None,
        "--search",
        help=search_help(),
        show_default=config_default("gait.extra_parameters"),
    ),
):
    """Learn walking gaits for a desired speed with RLPF; trials are stored in --out, and at
    the end its figures and summary.json too."""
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
    cfg = _learn_config(speed, config, out, resume, over, servo, settings)
    if steps is not None:
        limits.check_count("--steps", steps, 1, limits.MAX_STEPS)
        cfg = cfgmod.with_walk_length(cfg, steps)
    given = init is not None or config is not None  # --init, or a file's design: kept
    cfg = _fit_initial_design(cfg, trials, given, resume, settings, quiet)
    plan = learn.prepare(cfg, out, resume=resume, optuna_storage=optuna_storage)
    if plan.finished and not quiet:
        more = (
            f"; to mirror its trials into the study: comanwalk export {plan.directory} "
            "--optuna-storage URL"
            if optuna_storage is not None
            else ""
        )
        typer.echo(f"comanwalk learn: {plan.directory} is finished; nothing to do{more}", err=True)
    try:
        result = learn.execute(plan, progress=sys.stderr, quiet=quiet)
    except KeyboardInterrupt as exc:
        _report_interrupted(plan, interrupted=interrupt_word(exc))
        raise typer.Exit(interrupt_code(exc)) from None
    except BusyError as exc:  # lost a simultaneous start: nothing of ours is stored there
        typer.echo(f"comanwalk: error: {error_text(exc)}", err=True)
        raise typer.Exit(2) from None
    except (StoreError, FarmError, OSError) as exc:
        _report_interrupted(plan, error_text(exc))
        raise typer.Exit(1) from None
    typer.echo(result.summary)
    _finish_learn(result, figures)


def _finish_learn(result: learn.LearnResult, figures: bool) -> None:
    """After the summary: the figures drawn (unless --no-figures, or nothing ran: a finished
    run is left as it is), the files written and the commands to look further."""
    written = []
    if figures and result.new_trials:
        from comanwalk.figures.search import plot_run

        written = [fd.path for fd in plot_run(result.directory)]
    if result.summary_path is not None:
        written.append(result.summary_path)
    if written:
        typer.echo("wrote: " + ", ".join(p.name for p in written) + f" in {result.directory}")
    typer.echo(learn.next_steps(result.directory, result.trials, result.cfg))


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
        None, "--speed", help="Desired walking speed V_d [m/s] (required unless --config)."
    ),
    trials: int | None = typer.Option(
        None,
        "--trials",
        help="Trial budget of every search.",
        show_default=config_default("run.trials"),
    ),
    seeds: int = typer.Option(
        compare.DEFAULT_SEEDS, "--seeds", help="Seeds per method: run.seed, run.seed + 1, ..."
    ),
    out: Path | None = out_dir_option("Comparison directory.", COMPARE_OUT),
    methods: str = typer.Option(
        ",".join(baselines.METHODS), "--methods", help="Comma-separated methods to compare."
    ),
    workers: int | None = typer.Option(
        None, "--workers", help="Worker processes.", show_default=config_default("run.workers")
    ),
    config: Path | None = typer.Option(
        None, "--config", help="TOML configuration, e.g. experiments/coman_0.05mps.toml."
    ),
    quiet: bool = typer.Option(False, "--quiet", help="Print only the table."),
    servo: str | None = servo_option(),
    settings: list[str] | None = settings_option(),
):
    """Compare RLPF with baselines on the same budget, seeds and farm; rerun to continue."""
    with rerun_to_continue(out):
        if config is not None:
            base = cfgmod.load(config)
        elif speed is None:
            raise UsageError("--speed is required (or give --config FILE)")
        else:
            base = Config()
        base = cfgmod.with_settings(base, settings)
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
        help="Comma-separated desired speeds [m/s], e.g. 0.03,0.05,0.08,0.1,0.12,0.15.",
    ),
    trials: int | None = typer.Option(
        None,
        "--trials",
        help="Trial budget of every speed.",
        show_default=config_default("run.trials"),
    ),
    seed: int | None = typer.Option(
        None, "--seed", help="Run seed of every speed.", show_default=config_default("run.seed")
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        help="TOML configuration of every speed (its speed is replaced); the built-in one's "
        "RLPF settings are the 0.05 m/s experiment's.",
        show_default="the built-in configuration",
    ),
    out: Path = out_dir_option(
        "Sweep directory; speed V is run in <out>/v<V>/.", True, sweep.DEFAULT_OUT
    ),
    workers: int | None = typer.Option(
        None, "--workers", help="Worker processes.", show_default=config_default("run.workers")
    ),
    quiet: bool = typer.Option(False, "--quiet", help="Print only the gait map."),
    servo: str | None = servo_option(),
    settings: list[str] | None = settings_option(),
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
                    ("--set", settings or None),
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
            base = cfgmod.with_settings(base, settings)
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
    speed: float = typer.Option(Config().run.speed_mps, "--speed", help="Desired speed V_d [m/s]."),
    n_step: int = typer.Option(20, "--n-step", help="Grid points along the step size."),
    n_sway: int = typer.Option(20, "--n-sway", help="Grid points along the lateral sway."),
    out: Path = out_dir_option("Run directory to write (or complete).", default=...),
    config: Path | None = typer.Option(None, "--config", help="TOML configuration file."),
    workers: int = typer.Option(Config().run.workers, "--workers", help="Worker processes."),
    chunk: int = typer.Option(10, "--chunk", help="Trials stored per write."),
    resume: bool = typer.Option(False, "--resume", help="Complete a stored grid."),
    servo: str | None = servo_option(),
    settings: list[str] | None = settings_option(),
):
    """Simulate a dense grid over the gait box (the ground truth for the RLPF runs)."""
    limits.check_count("--n-step", n_step, 2, limits.MAX_GRID_POINTS)
    limits.check_count("--n-sway", n_sway, 2, limits.MAX_GRID_POINTS)
    limits.check_count("--chunk", chunk, 1, limits.MAX_GRID_POINTS**2)
    cfg = cfgmod.load(config) if config else cfgmod.Config()
    cfg = cfgmod.with_settings(cfg, settings)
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


def verify_command(
    run_dir: Path = typer.Argument(..., metavar="RUN_DIR", help="Run directory to verify."),
    top: int = typer.Option(10, "--top", help="How many of the best stable gaits to walk."),
    every: bool = typer.Option(False, "--all", help="Walk every stable gait (not only --top)."),
    steps: str = typer.Option("8", "--steps", help="Numbers of steps to walk, e.g. 8,16,32."),
    out: Path | None = out_dir_option("Directory of the walks' stores.", "RUN_DIR/verify"),
    workers: int | None = typer.Option(None, "--workers", help="Worker processes."),
):
    """Walk a run's best stable gaits for more steps: steady gaits or lucky starts?"""
    from comanwalk.runs.verify import verify_run, verify_table

    try:
        counts = tuple(int(v) for v in steps.split(",") if v.strip())
    except ValueError:
        raise UsageError(
            f"--steps must be numbers of steps such as 8,16,32, got {steps!r}"
        ) from None
    with rerun_to_continue(out or run_dir / "verify"):
        doc = verify_run(
            run_dir, top=None if every else top, steps=counts, out=out, workers=workers
        )
    typer.echo(verify_table(doc))
    typer.echo(f"wrote: {(out or run_dir / 'verify') / 'verify.json'}")


COMMANDS = {
    "learn": guard(
        learn_command,
        _flags(*RUN_FLAGS.values(), out_dir="--out", resume="--resume", quiet="--quiet"),
    ),
    "grid": guard(grid_command, _flags("--speed", "--workers", resume="--resume")),
    "verify": guard(verify_command, _flags("--workers")),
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
