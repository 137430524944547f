"""``comanwalk simulate``: one trial (standing, walking, or a logged trial re-simulated), and
with ``--gui`` a replay of the walking or logged trial in PyBullet's GUI
(:mod:`comanwalk.figures.viewer`)."""

from __future__ import annotations

import math
from pathlib import Path

import typer

from comanwalk.cli.common import (
    config_default,
    fail,
    guard,
    print_result,
    servo_option,
    settings_option,
)
from comanwalk.errors import UsageError


def simulate(
    stand: float | None = typer.Option(
        None, "--stand", help="Hold the initial posture for this many seconds."
    ),
    speed: float | None = typer.Option(None, "--speed", help="Desired speed V_d [m/s]."),
    step_size: float | None = typer.Option(None, "--step-size", help="Step size L [m]."),
    sway: float | None = typer.Option(None, "--sway", help="Lateral sway amplitude [m]."),
    steps: int | None = typer.Option(
        None, "--steps", help="Number of steps.", show_default=config_default("gait.n_steps")
    ),
    config: Path | None = typer.Option(None, "--config", help="TOML configuration file."),
    run: Path | None = typer.Option(
        None, "--run", help="Re-simulate a logged trial of this run directory (with --trial)."
    ),
    trial: int | None = typer.Option(None, "--trial", help="Trial number in --run."),
    servo: str | None = servo_option(),
    settings: list[str] | None = settings_option(),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on the last line."),
    gui: bool = typer.Option(
        False,
        "--gui",
        help="Watch the walking or logged trial in PyBullet's GUI in real time (a display).",
    ),
):
    """Simulate one trial (standing, walking with given gait parameters, or a logged trial
    re-simulated with --run DIR --trial N) and print its TrialResult; with --gui, then watch
    the walk in PyBullet's GUI."""
    from comanwalk import config as cfgmod
    from comanwalk.runs.trial import run_standing, run_trial

    if gui:
        from comanwalk.figures.viewer import require_display

        if stand is not None:
            fail(
                "--gui shows a walking trial: use it with --speed, --step-size and --sway, "
                "or with --run DIR --trial N"
            )
        if run is None and trial is None:
            require_display()  # before anything is simulated

    if run is not None or trial is not None:
        others = [stand, speed, step_size, sway, steps, config, servo, settings or None]
        _resimulate(run, trial, as_json, others, gui)
        return
    traces = None
    cfg = cfgmod.load(config) if config else cfgmod.Config()
    cfg = cfgmod.with_servo(cfgmod.with_settings(cfg, settings), servo)
    cfg = cfgmod.with_walk_length(cfg, steps)  # a long walk gets a step budget to match
    if stand is not None:
        if any(v is not None for v in (speed, step_size, sway)):
            raise UsageError("--stand cannot be combined with --speed/--step-size/--sway")
        if not (math.isfinite(stand) and 0 < stand <= 600):
            raise UsageError(f"--stand must be a duration in (0, 600] s, got {stand}")
        record = run_standing(stand, cfg)
    else:
        missing = [
            n
            for n, v in (("--speed", speed), ("--step-size", step_size), ("--sway", sway))
            if v is None
        ]
        if missing:
            raise UsageError(
                f"give --stand SECONDS, or all of --speed, --step-size, --sway "
                f"(missing {', '.join(missing)})"
            )
        from comanwalk.gait.planner import check_parameters

        check_parameters(step_size, sway, speed, cfg.gait)
        record = run_trial(step_size, sway, speed, cfg, traces=gui)
        traces = record.pop("traces", None)
    if record["status"] == "infeasible" and not as_json:
        typer.echo(f"infeasible gait: {record['error']}")
    print_result(record, as_json)
    if traces is not None:
        from comanwalk.figures.viewer import replay

        typer.echo("replaying in the PyBullet window (close it to finish)", err=True)
        replay(traces, cfg.sim.camera_staff)


def _resimulate(
    run: Path | None, trial: int | None, as_json: bool, others: list, gui: bool = False
) -> None:
    """Re-simulate a logged trial, print it and whether it reproduces the row (exit 1 if
    not); with ``gui``, then replay it in the GUI (the display is checked before anything is
    simulated)."""
    from comanwalk.runs.store import load_run
    from comanwalk.runs.trial import reproduction_verdict, resimulate

    if run is None or trial is None:
        fail("--run DIR and --trial N go together")
    if any(v is not None for v in others):
        fail("--run/--trial take the gait and configuration from the run; drop the other options")
    if gui:
        from comanwalk.figures.viewer import require_display

        require_display()
    record, row, diffs = resimulate(run, trial)
    meta = load_run(run).meta
    print_result(record, as_json)
    reproduced, note = reproduction_verdict(meta, record, row, diffs)
    if note:
        typer.echo(f"comanwalk: {note}", err=True)
    if gui:
        from comanwalk.figures.viewer import replay_logged

        # resimulate keeps no traces: the replay simulates the trial once more, the same way.
        typer.echo(f"replaying trial {trial} in the PyBullet window (close it to finish)", err=True)
        replay_logged(run, trial)
    if not reproduced:
        raise typer.Exit(1)


#: The gait parameters the planner's messages name, as this command's flags.
FLAGS = {"step_size_m": "--step-size", "sway_m": "--sway", "speed_mps": "--speed"}

COMMANDS = {"simulate": guard(simulate, FLAGS)}
