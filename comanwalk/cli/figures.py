"""Typer command functions for the figures (registered on the main app in :mod:`comanwalk.cli`):

    comanwalk plot RUN_DIR [--out DIR] [--format png|svg|pdf]
    comanwalk snapshots (RUN_DIR [--trial N] | --speed V --step-size L --sway A)
                        [--frames K] [--gif] [--out DIR] [--config FILE]
    comanwalk pattern --speed V --step-size L --sway A [--out FILE] [--simulate] [--config FILE]

Thin: check how the arguments combine, call :mod:`comanwalk.figures.search`,
:mod:`comanwalk.figures.snapshots` or :mod:`comanwalk.figures.pattern`. The library checks
the values and names its parameters (``fmt``, ``frames``, ``step_size_m``); :func:`guard`
shows them as this module's flags. Every usage error is one line ``comanwalk: error: …`` on
stderr with exit code 2, no traceback.
"""

from __future__ import annotations

from pathlib import Path

import typer

from comanwalk.cli.common import fail, guard
from comanwalk.cli.simulate import FLAGS as GAIT_FLAGS

__all__ = ["pattern_command", "plot_command", "snapshots_command"]


def _load_config(path: Path | None):
    from comanwalk import config as cfgmod

    return cfgmod.load(path) if path is not None else cfgmod.Config()


def plot_command(
    run_dir: Path = typer.Argument(
        ..., metavar="RUN_DIR", help="Run directory (trials.parquet, run.json)."
    ),
    out: Path | None = typer.Option(
        None, "--out", help="Directory for the figures (default: the run directory)."
    ),
    fmt: str = typer.Option("png", "--format", help="Image format: png, svg or pdf."),
):
    """Draw a run's figures from its store: reward per trial (Figs. 7/9), reward in the
    parameter space with the clusters (Figs. 8/10) and achieved speed against step size."""
    from comanwalk.figures.search import plot_run

    for fd in plot_run(run_dir, out, fmt):
        typer.echo(str(fd.path))


def snapshots_command(
    run_dir: Path | None = typer.Argument(
        None, metavar="RUN_DIR", help="Run directory: re-simulate its best trial (or --trial N)."
    ),
    trial: int | None = typer.Option(None, "--trial", help="Trial number in the run."),
    speed: float | None = typer.Option(None, "--speed", help="Desired speed V_d [m/s]."),
    step_size: float | None = typer.Option(None, "--step-size", help="Step size L [m]."),
    sway: float | None = typer.Option(None, "--sway", help="Lateral sway amplitude [m]."),
    frames: int = typer.Option(6, "--frames", help="Frames in the strip."),
    gif: bool = typer.Option(False, "--gif", help="Also write an animated GIF of the trial."),
    out: Path | None = typer.Option(
        None, "--out", help="Output directory (default: the run directory, or the current one)."
    ),
    config: Path | None = typer.Option(
        None, "--config", help="TOML configuration for explicit gait parameters."
    ),
):
    """Re-simulate a gait and write snapshots of it (Fig. 6): RUN_DIR [--trial N] for a logged
    trial (default: the best), or --speed V --step-size L --sway A for explicit parameters."""
    from comanwalk.figures import snapshots

    explicit = {"--speed": speed, "--step-size": step_size, "--sway": sway}
    given = [k for k, v in explicit.items() if v is not None]
    if run_dir is not None and given:
        fail(f"give either RUN_DIR or --speed/--step-size/--sway, not both ({given[0]})")
    if run_dir is None and not given:
        fail("give a RUN_DIR, or all of --speed, --step-size and --sway")
    if run_dir is None and len(given) < 3:
        missing = [k for k in explicit if k not in given]
        fail(f"missing {', '.join(missing)} (give all of --speed, --step-size and --sway)")
    if trial is not None and run_dir is None:
        fail("--trial needs a RUN_DIR")
    if run_dir is not None and config is not None:
        fail("--config is for explicit parameters: a run uses its stored configuration")
    if run_dir is not None:
        res = snapshots.snapshots_for_run(run_dir, trial=trial, frames=frames, gif=gif, out_dir=out)
    else:
        res = snapshots.snapshots_for_gait(
            speed, step_size, sway, _load_config(config), frames=frames, gif=gif, out_dir=out
        )
    for note in res.notes:
        typer.echo(f"comanwalk: warning: {note}", err=True)
    typer.echo(str(res.strip))
    if res.gif is not None:
        typer.echo(str(res.gif))


def pattern_command(
    speed: float | None = typer.Option(None, "--speed", help="Desired speed V_d [m/s]."),
    step_size: float | None = typer.Option(None, "--step-size", help="Step size L [m]."),
    sway: float | None = typer.Option(None, "--sway", help="Lateral sway amplitude [m]."),
    out: Path = typer.Option(
        Path("pattern.png"), "--out", help="Output file (.png, .svg or .pdf)."
    ),
    simulate: bool = typer.Option(
        False, "--simulate", help="Also simulate the trial and draw the measured CoM and CoP."
    ),
    config: Path | None = typer.Option(None, "--config", help="TOML configuration file."),
):
    """Draw the CoM and ZMP trajectories in the sagittal and lateral planes (Fig. 4)."""
    from comanwalk.figures.kit import FORMATS
    from comanwalk.figures.pattern import plot_pattern

    missing = [
        k
        for k, v in (("--speed", speed), ("--step-size", step_size), ("--sway", sway))
        if v is None
    ]
    if missing:
        fail(f"missing {', '.join(missing)} (give all of --speed, --step-size and --sway)")
    suffix = out.suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        fail(f"--out must end in .png, .svg or .pdf, got {out.name!r}")
    cfg = _load_config(config)
    measured = None
    if simulate:
        from comanwalk.gait.planner import GaitInfeasible
        from comanwalk.runs.trial import plan_for
        from comanwalk.sim.world import simulate as run_sim

        try:
            gp = plan_for(step_size, sway, speed, cfg)
        except GaitInfeasible as exc:
            fail(f"the gait is infeasible: {exc}")
        pattern = gp.pattern
        res = run_sim(gp.trajectory, cfg.sim, traces=True)
        measured = res.traces
        if res.fell:
            typer.echo(
                f"comanwalk: warning: the robot fell at t = "
                f"{res.fall_time_s - cfg.sim.settle_s:.2f} s ({res.fall_reason})",
                err=True,
            )
    else:
        from comanwalk.gait.pattern import make_pattern
        from comanwalk.gait.planner import check_parameters

        check_parameters(step_size, sway, speed, cfg.gait)
        pattern = make_pattern(
            step_size, sway, speed, n_steps=cfg.gait.n_steps, cfg=cfg.gait.pattern
        )
    fd = plot_pattern(pattern, out, measured=measured, settle_s=cfg.sim.settle_s)
    typer.echo(str(fd.path))


#: The parameters the figure functions name in their messages, as the flags that set them.
PLOT_FLAGS = {"fmt": "--format", "out_dir": "--out"}
SNAPSHOT_FLAGS = {**GAIT_FLAGS, "frames": "--frames", "out_dir": "--out"}

COMMANDS = {
    "plot": guard(plot_command, PLOT_FLAGS),
    "snapshots": guard(snapshots_command, SNAPSHOT_FLAGS),
    "pattern": guard(pattern_command, GAIT_FLAGS),
}
