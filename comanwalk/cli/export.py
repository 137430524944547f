"""``comanwalk export``: a logged gait's joint references for the robot, or a run mirrored
into an Optuna study (registered on the app in :mod:`comanwalk.cli`):

    comanwalk export RUN_DIR --trial N (--out DIR | --out-file FILE) [--rate-hz R]
                     [--format csv|parquet] [--with-feedforward] [--with-pattern]
                     [--allow-fallen] [--force]
    comanwalk export RUN_DIR --optuna-storage URL [--study-name NAME]

The two may be given together (the trajectory is written first). ``--out DIR`` writes
``DIR/trial<N>.<format>`` (``--format``, csv unless given); ``--out-file FILE`` writes FILE,
its format the suffix's (.csv or .parquet). A trajectory needs ``--trial`` and exactly one of
``--out``/``--out-file``; ``--study-name`` needs ``--optuna-storage``; any other combination,
or an ``--out`` that names a file (``--out gait.csv``: use ``--out-file``), is a one-line
usage error and nothing is written.

Thin: parse, check the combination, call :mod:`comanwalk.analysis.export` and
:func:`comanwalk.runs.optuna_mirror.mirror_run`, print what was written. What it is doing
(re-planning, resampling, the CSV's rows, the mirroring) is said on stderr
(:class:`comanwalk.runs.progress.Activity`); stdout holds only the files and the study.
"""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from comanwalk.analysis import export
from comanwalk.cli.common import (
    check_out_dir,
    from_command_line,
    guard,
    out_dir_option,
    out_file_option,
)
from comanwalk.errors import UsageError

__all__ = ["COMMANDS", "export_command"]

#: The parameter names the library's messages say → the flags.
EXPORT_FLAGS = {
    "fmt": "--format",
    "force=True": "--force",
    "allow_fallen=True": "--allow-fallen",
    "rate_hz": "--rate-hz",
    "storage_url": "--optuna-storage",
    "study_name": "--study-name",
}

_RUN_DIR = typer.Argument(..., metavar="RUN_DIR", help="Run directory (trials.parquet, run.json).")

#: The format of ``--out DIR``'s file unless ``--format`` is given.
DEFAULT_FORMAT = export.FORMATS[0]

_HELP = f"""Export a run: a logged gait's joint references for the robot (--trial N with --out DIR
or --out-file FILE), or all its trials into an Optuna study (--optuna-storage URL), or both.

Trajectory: trial N's gait is re-planned with the run's stored configuration (not
simulated) and written to DIR/trial<N>.csv (or .parquet, --format) or to FILE, at
--rate-hz (from the plan's 200 Hz up to {export.MAX_RATE_HZ:g} Hz). Columns: time_s [s];
<Joint>_rad [rad], the link-side joint reference per joint; <Joint>_rad_s [rad/s], its
rate; with --with-feedforward <Joint>_ff_Nm [N*m]; with --with-pattern com_x/y/z_m,
zmp_ref_x/y_m, left/right_sole_x/y/z_m [m] (world frame: x forward, y left, z up). Position
and rate are samples of one C1 cubic Hermite curve through the plan's 5 ms samples, the
rate its exact derivative (its slopes at the plan's samples are the simulator's rate
reference), so integrating the rate gives back the position. A CSV gets a sidecar
<file>.json with the metadata (columns, units, rate, gait, source run); a Parquet file
holds it in its schema.

Optuna: every stored trial becomes one trial of the study (--study-name, else named
after the run directory) in the database URL, e.g. sqlite:///optuna.db, in comanwalk's order
(Optuna's trial n is comanwalk's n + 1, user attribute comanwalk_trial): params = the gait
parameters (θ1_step_size_m, θ2_lateral_sway_m, ...), value = reward, feasible = the gait
walks (outcome_index and the main measures as user attributes), times = when the trial ran.
Trials already in the study are skipped. View: optuna-dashboard URL."""


def export_command(
    ctx: typer.Context,
    run_dir: Path = _RUN_DIR,
    trial: int | None = typer.Option(None, "--trial", help="Trial number in the run."),
    out: Path | None = out_dir_option(
        "Directory to write the trajectory into, as trial<N>.csv (or .parquet, --format)."
    ),
    out_file: Path | None = out_file_option(
        "Write the trajectory to this file instead: .csv or .parquet."
    ),
    rate_hz: float | None = typer.Option(
        None,
        "--rate-hz",
        help="Sample rate of the file [Hz], at least the plan's 200.",
        show_default=f"{export.DEFAULT_RATE_HZ:g}",
    ),
    fmt: str = typer.Option(
        DEFAULT_FORMAT,
        "--format",
        help="csv or parquet: the format of --out DIR's file (of --out-file FILE: its suffix).",
    ),
    with_feedforward: bool = typer.Option(
        False, "--with-feedforward", help="Add the feed-forward torques <Joint>_ff_Nm [N*m]."
    ),
    with_pattern: bool = typer.Option(
        False, "--with-pattern", help="Add the planned CoM, ZMP reference and sole positions [m]."
    ),
    allow_fallen: bool = typer.Option(
        False, "--allow-fallen", help="Export a trial that fell in simulation."
    ),
    force: bool = typer.Option(False, "--force", help="Replace an existing trajectory file."),
    optuna_storage: str | None = typer.Option(
        None,
        "--optuna-storage",
        help="Mirror the run's trials into an Optuna study in this database URL "
        "(sqlite:///FILE.db, postgresql://...).",
    ),
    study_name: str | None = typer.Option(
        None,
        "--study-name",
        help="Optuna study name.",
        show_default="the run directory's name",
    ),
):
    from comanwalk.runs.progress import Activity

    fmt_given = from_command_line(ctx, "fmt")
    trajectory = _check_combination(
        trial,
        out,
        out_file,
        optuna_storage,
        study_name,
        {
            "--rate-hz": rate_hz is not None,
            "--format": fmt_given,
            "--with-feedforward": with_feedforward,
            "--with-pattern": with_pattern,
            "--allow-fallen": allow_fallen,
            "--force": force,
        },
    )
    written: list[str] = []
    try:
        with Activity("export", sys.stderr) as activity:
            _export(
                run_dir, trial if trajectory else None, out, out_file, fmt, fmt_given,
                rate_hz, with_feedforward, with_pattern, allow_fallen, force,
                optuna_storage, study_name, activity, written,
            )  # fmt: skip
    finally:  # a trajectory written before the mirror failed is still named
        for line in written:
            typer.echo(line)


export_command.__doc__ = _HELP


def _export(
    run_dir, trial, out, out_file, fmt, fmt_given, rate_hz, feedforward, pattern,
    allow_fallen, force, storage, study_name, progress, written: list[str],
) -> None:  # fmt: skip
    """Do what was asked (a trajectory when ``trial`` is given, the Optuna mirror when
    ``storage`` is), telling ``progress`` each step; what is done goes on ``written``, the
    lines for stdout."""
    if trial is not None:
        if out is not None:
            fmt = export.infer_format(Path(f"trial{trial}"), fmt)  # an unknown one refused
            path = out / f"trial{trial}.{fmt}"
        else:
            path = out_file
            fmt = fmt if fmt_given else None  # from the suffix unless --format says
        res = export.export_trial(
            run_dir,
            trial,
            path,
            fmt,
            feedforward=feedforward,
            pattern=pattern,
            force=force,
            allow_fallen=allow_fallen,
            rate_hz=export.DEFAULT_RATE_HZ if rate_hz is None else rate_hz,
            progress=progress,
        )
        written.append(str(res.path))
        if res.sidecar is not None:
            written.append(str(res.sidecar))
    if storage is not None:
        from comanwalk.runs.optuna_mirror import mirror_run

        name, added = mirror_run(run_dir, storage, study_name, progress=progress)
        written.append(f"optuna study {name}: {added} trial(s) added")


#: The forms of a trajectory request, as the messages say them.
_TRAJECTORY = "--trial N --out DIR (or --out-file FILE)"


def _check_combination(trial, out, out_file, storage, study_name, trajectory_flags: dict) -> bool:
    """Whether a trajectory is asked for; the options must form one of the command's forms.

    Raises:
        UsageError: ``--out`` and ``--out-file`` together, an ``--out`` that names a file
            (:func:`~comanwalk.cli.common.check_out_dir`), a trajectory option without
            ``--trial`` and one of them, ``--trial`` alone or they without it,
            ``--study-name`` without ``--optuna-storage``, a storage that is not a database
            URL, or nothing to do.
    """
    check_out_dir(out, out_file)
    target = "--out" if out is not None else "--out-file" if out_file is not None else None
    if trial is not None and target is None:
        raise UsageError(
            f"--trial needs --out DIR or --out-file FILE: a trajectory is {_TRAJECTORY}"
        )
    if trial is None and target is not None:
        raise UsageError(f"{target} needs --trial: a trajectory is {_TRAJECTORY}")
    trajectory = trial is not None
    if study_name is not None and storage is None:
        raise UsageError("--study-name needs --optuna-storage URL")
    stray = [flag for flag, given in trajectory_flags.items() if given]
    if stray and not trajectory:
        raise UsageError(f"{stray[0]} is a trajectory option: give {_TRAJECTORY} with it")
    if not trajectory and storage is None:
        raise UsageError(
            f"nothing to export: give {_TRAJECTORY} (a trajectory for the robot) and/or "
            "--optuna-storage URL (the run's trials into an Optuna study)"
        )
    if storage is not None:  # a malformed URL is refused before any progress line
        from comanwalk.runs.optuna_mirror import check_storage

        check_storage(storage)
    return trajectory


COMMANDS = {"export": guard(export_command, EXPORT_FLAGS)}
