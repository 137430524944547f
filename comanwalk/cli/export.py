"""``comanwalk export``: a logged gait's joint reference trajectories for the robot
(registered on the app in :mod:`comanwalk.cli`):

    comanwalk export RUN_DIR --trial N --out FILE [--format csv|parquet] [--with-feedforward]
                     [--with-pattern] [--allow-fallen] [--force]

Thin: parse, call :mod:`comanwalk.analysis.export`, print the files written.
"""

from __future__ import annotations

from pathlib import Path

import typer

from comanwalk.analysis import export
from comanwalk.cli.common import guard

__all__ = ["COMMANDS", "export_command"]

#: The parameter names the library's messages say → the flags.
EXPORT_FLAGS = {"fmt": "--format", "force=True": "--force", "allow_fallen=True": "--allow-fallen"}

_RUN_DIR = typer.Argument(..., metavar="RUN_DIR", help="Run directory (trials.parquet, run.json).")


def export_command(
    run_dir: Path = _RUN_DIR,
    trial: int = typer.Option(..., "--trial", help="Trial number in the run."),
    out: Path = typer.Option(..., "--out", help="Output file (.csv or .parquet)."),
    fmt: str | None = typer.Option(
        None, "--format", help="csv or parquet (default: from the suffix of --out)."
    ),
    with_feedforward: bool = typer.Option(
        False, "--with-feedforward", help="Add the feed-forward torques <Joint>_ff_Nm."
    ),
    with_pattern: bool = typer.Option(
        False, "--with-pattern", help="Add the planned CoM, ZMP reference and sole positions."
    ),
    allow_fallen: bool = typer.Option(
        False, "--allow-fallen", help="Export a trial that fell in simulation."
    ),
    force: bool = typer.Option(False, "--force", help="Replace an existing output file."),
):
    """Write a logged gait's joint reference trajectories (re-planned with the run's
    configuration, not simulated) for use on the robot: time_s, then <Joint>_rad per joint."""
    res = export.export_trial(
        run_dir,
        trial,
        out,
        fmt,
        feedforward=with_feedforward,
        pattern=with_pattern,
        force=force,
        allow_fallen=allow_fallen,
    )
    typer.echo(str(res.path))
    if res.sidecar is not None:
        typer.echo(str(res.sidecar))


COMMANDS = {"export": guard(export_command, EXPORT_FLAGS)}
