"""The ``comanwalk`` command line (Typer). Thin: parse, validate, call the library.

Every usage error exits with code 2 and one line on stderr, without a traceback.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import typer

from comanwalk.config import SERVO_HELP

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Find stable walking gaits for the compliant humanoid COMAN by global policy search "
    "(RLPF) in a PyBullet simulation (Dallali et al. 2012).",
)


@app.callback()
def _root() -> None:
    """comanwalk: stable walking gaits for COMAN by RLPF in PyBullet."""


class UsageError(Exception):
    """A user mistake: reported as one line on stderr with exit code 2."""


def _fail(message: str, code: int = 2):
    typer.echo(f"comanwalk: error: {message}", err=True)
    raise typer.Exit(code)


def _json_line(record: dict) -> str:
    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if hasattr(v, "item"):
            return clean(v.item())
        return v

    return json.dumps({k: clean(v) for k, v in record.items()}, sort_keys=False)


def _print_result(record: dict, as_json: bool) -> None:
    if as_json:
        typer.echo(_json_line(record))
        return
    for key, value in record.items():
        if isinstance(value, float):
            value = f"{value:.6g}"
        typer.echo(f"{key:>22}: {value}")


@app.command()
def simulate(
    stand: float | None = typer.Option(
        None, "--stand", help="Hold the initial posture for this many seconds."
    ),
    speed: float | None = typer.Option(None, "--speed", help="Desired speed V_d [m/s]."),
    step_size: float | None = typer.Option(None, "--step-size", help="Step size L [m]."),
    sway: float | None = typer.Option(None, "--sway", help="Lateral sway amplitude [m]."),
    steps: int | None = typer.Option(None, "--steps", help="Number of steps (default 4)."),
    config: Path | None = typer.Option(None, "--config", help="TOML configuration file."),
    run: Path | None = typer.Option(
        None, "--run", help="Re-simulate a logged trial of this run directory (with --trial)."
    ),
    trial: int | None = typer.Option(None, "--trial", help="Trial number in --run."),
    servo: str | None = typer.Option(None, "--servo", help=SERVO_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on the last line."),
    gui: bool = typer.Option(
        False, "--gui", help="Watch the walking trial in PyBullet's GUI in real time (a display)."
    ),
):
    """Simulate one trial (standing, or walking with given gait parameters) and print its
    TrialResult."""
    from comanwalk import config as cfgmod
    from comanwalk.runs.trial import run_standing, run_trial

    if gui:
        from comanwalk.figures.viewer import NoDisplay, require_display

        if stand is not None or run is not None or trial is not None:
            _fail("--gui shows a walking trial: use it with --speed, --step-size and --sway")
        try:
            require_display()
        except NoDisplay as exc:
            _fail(str(exc))

    if run is not None or trial is not None:
        _resimulate(run, trial, as_json, [stand, speed, step_size, sway, steps, config, servo])
        return
    traces = None
    try:
        cfg = cfgmod.load(config) if config else cfgmod.Config()
        cfg = cfgmod.with_servo(cfg, servo)
        if steps is not None:
            cfg = cfgmod.with_overrides(cfg, {"gait": {"n_steps": steps}})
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
    except (UsageError, ValueError, cfgmod.ConfigError) as exc:
        _fail(str(exc))
    if record["status"] == "infeasible" and not as_json:
        typer.echo(f"infeasible gait: {record['error']}")
    _print_result(record, as_json)
    if traces is not None:
        from comanwalk.figures.viewer import replay

        typer.echo("replaying in the PyBullet window (close it to finish)", err=True)
        replay(traces, cfg.sim.camera_staff)


from comanwalk.analysis.export import export_command  # noqa: E402
from comanwalk.analysis.report import report_command  # noqa: E402
from comanwalk.analysis.robustness import robustness_command  # noqa: E402
from comanwalk.analysis.sensitivity import sensitivity_command  # noqa: E402
from comanwalk.cli.figures import pattern_command, plot_command, snapshots_command  # noqa: E402
from comanwalk.runs.compare import compare_command  # noqa: E402
from comanwalk.runs.grid import grid_command  # noqa: E402
from comanwalk.runs.learn import learn_command  # noqa: E402
from comanwalk.runs.sweep import sweep_command  # noqa: E402

app.command("learn")(learn_command)
app.command("grid")(grid_command)
app.command("plot")(plot_command)
app.command("snapshots")(snapshots_command)
app.command("pattern")(pattern_command)
app.command("report")(report_command)
app.command("export")(export_command)
app.command("compare")(compare_command)
app.command("sweep")(sweep_command)
app.command("sensitivity")(sensitivity_command)
app.command("robustness")(robustness_command)


def _resimulate(run: Path | None, trial: int | None, as_json: bool, others: list) -> None:
    from comanwalk.config import load_run
    from comanwalk.runs.trial import reproduction_verdict, resimulate

    if run is None or trial is None:
        _fail("--run DIR and --trial N go together")
    if any(v is not None for v in others):
        _fail("--run/--trial take the gait and configuration from the run; drop the other options")
    try:
        record, row, diffs = resimulate(run, trial)
        meta = load_run(run)[1]
    except ValueError as exc:
        _fail(str(exc))
    _print_result(record, as_json)
    reproduced, note = reproduction_verdict(meta, record, row, diffs)
    if note:
        typer.echo(f"comanwalk: {note}", err=True)
    if not reproduced:
        raise typer.Exit(1)


def main() -> None:  # the console script
    """Run the app; Click's own usage errors (an unknown flag, a value of the wrong type, a
    missing option, an unreadable file) become one stderr line and exit code 2, like every
    other usage error; SIGTERM is an interrupt (exit 143)."""
    from comanwalk.runs.learn import install_sigterm_handler, interrupt_code

    # Typer vendors Click; its UsageError (the base of every parsing error) is the base of
    # the exported typer.BadParameter.
    usage_error = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")
    install_sigterm_handler()
    try:
        rc = app(standalone_mode=False)
    except usage_error as exc:
        message = " ".join(exc.format_message().split())
        typer.echo(f"comanwalk: error: {message}", err=True)
        sys.exit(2)
    except typer.Abort:  # Ctrl-C at a prompt
        sys.exit(130)
    except KeyboardInterrupt as exc:  # pragma: no cover - an interrupt outside a command's own
        sys.exit(interrupt_code(exc))
    sys.exit(rc if isinstance(rc, int) else 0)
