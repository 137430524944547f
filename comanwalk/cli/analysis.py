"""Commands that read a run and compute from it (registered on the app in :mod:`comanwalk.cli`):

    comanwalk report RUN_DIR [--out DIR] [--top N] [--max-speed-error F] [--all-stable]
                     [--html [--no-snapshots] [--frames K]]
    comanwalk sensitivity RUN_DIR [--cluster K | --max-clusters N] [--resolution F]
                     [--bisect B] [--criterion stable|walking] [--out DIR] [--quiet] [--servo S]
    comanwalk robustness RUN_DIR [--trial N | --top K] [--variants A,B] [--out DIR] [--servo S]
    comanwalk stride RUN_DIR [--trial N,M | --top K] [--steps N] [--section S] [--eps E]
                     [--out DIR] [--workers N]

Thin: parse, call :mod:`comanwalk.analysis` (which computes and returns), then write and
print. The files and the text are those the commands always wrote. The library's messages
name its parameters (``resolution``, ``max_speed_error_mps``); each command's flags map shows
them as the flags the user typed (:func:`comanwalk.cli.common.guard`). ``report --html``
says its slow steps (figures, re-simulations, frames) on stderr
(:class:`comanwalk.runs.progress.Activity`); its stdout is what it always printed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from comanwalk.analysis import report, robustness, sensitivity
from comanwalk.analysis.sensitivity_text import format_summary
from comanwalk.analysis.variants import VARIANTS
from comanwalk.cli.common import fail, guard, out_dir_option, say_flags, servo_option
from comanwalk.errors import UsageError

__all__ = [
    "COMMANDS",
    "report_command",
    "robustness_command",
    "sensitivity_command",
    "stride_command",
]

#: Each command's parameter names (as the library's messages and notes say them) → its flags.
REPORT_FLAGS = {
    "max_speed_error_mps": "--max-speed-error",
    "criterion='stable'": "--all-stable",
    "walking_only": "--walking-only",
    "frames": "--frames",
}
SENSITIVITY_FLAGS = {
    "criterion": "--criterion",
    "resolution": "--resolution",
    "bisections": "--bisect",
    "max_clusters": "--max-clusters",
    "cluster =": "--cluster",
}
ROBUSTNESS_FLAGS = {"top": "--top", "trial =": "--trial", "variants": "--variants"}
STRIDE_FLAGS = {"eps0": "--eps"}

_RUN_DIR = typer.Argument(..., metavar="RUN_DIR", help="Run directory (trials.parquet, run.json).")

#: Where a command that reads a run writes its files unless --out says (:func:`_out_dir`).
_IN_THE_RUN = "the run directory"

#: What --servo re-simulates with unless given: the run's stored servo.
_THE_RUNS_SERVO = "the run's"

#: Frames of each snapshot strip of report.html unless --frames: the library's default
#: (:data:`comanwalk.figures.html_report.DEFAULT_FRAMES`; not imported here, it loads
#: matplotlib, which the application does not import at start-up; a test checks they agree).
_HTML_FRAMES = 4


def _out_dir(run_dir: Path, out: Path | None) -> Path:
    """Where a command's files go: ``out``, else the run directory.

    Raises:
        UsageError: it exists and is not a directory.
    """
    out = run_dir if out is None else out
    if out.exists() and not out.is_dir():
        raise UsageError(f"output {out} exists and is not a directory")
    return out


# --------------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------------


def report_command(
    run_dir: Path = _RUN_DIR,
    out: Path | None = out_dir_option("Directory for pareto.png and report.html.", _IN_THE_RUN),
    top: int = typer.Option(10, "--top", help="Gaits in the table (lowest cost of transport)."),
    max_speed_error: float | None = typer.Option(
        None, "--max-speed-error", help="Keep gaits with |V - V_d| at most this [m/s]."
    ),
    all_stable: bool = typer.Option(
        False,
        "--all-stable",
        help="Rank every stable gait (walk, creep, shuffle), not only those that walk.",
    ),
    walking_only: bool = typer.Option(
        False,
        "--walking-only",
        help="Deprecated: walking gaits are ranked unless --all-stable (which ranks them all).",
    ),
    html: bool = typer.Option(
        False, "--html", help="Also write report.html: the whole report as one page."
    ),
    no_snapshots: bool = typer.Option(
        False,
        "--no-snapshots",
        help="With --html: no snapshot strips (they re-simulate a few gaits, seconds each).",
    ),
    frames: int | None = typer.Option(
        None,
        "--frames",
        help="With --html: frames in each snapshot strip.",
        show_default=str(_HTML_FRAMES),
    ),
):
    """Rank a run's walking gaits (--all-stable: every stable gait) by cost of transport: a
    table of the top N, the best gait of each cluster and the Pareto front of speed error
    against cost of transport (pareto.png); --html also writes report.html (numbers, figures,
    snapshots of the best gait of each outcome, ranking, clusters, configuration)."""
    if top < 1:
        fail(f"--top must be at least 1, got {top}")
    if all_stable and walking_only:
        fail("--all-stable and --walking-only contradict each other: give one")
    if walking_only:
        typer.echo(
            "comanwalk: warning: --walking-only is deprecated: walking gaits are ranked by "
            "default (--all-stable ranks every stable gait)",
            err=True,
        )
    if not html and (no_snapshots or frames is not None):
        fail("--no-snapshots and --frames go with --html")
    out_dir = _out_dir(run_dir, out)
    rep = report.build_report(
        run_dir,
        criterion="stable" if all_stable else "walking",
        max_speed_error_mps=max_speed_error,
    )
    notes = [say_flags(n, REPORT_FLAGS) for n in rep.notes]
    filters = [say_flags(n, REPORT_FLAGS) for n in rep.filters]
    page = None
    if html:  # first: a page that cannot be written leaves pareto.png as it was
        from comanwalk.figures.html_report import write_html_report
        from comanwalk.runs.progress import Activity

        with Activity("report", sys.stderr) as activity:  # on stderr: stdout is the scripts'
            page = write_html_report(
                run_dir,
                out_dir,
                report=rep,
                top=top,
                snapshots=not no_snapshots,
                **({} if frames is None else {"frames": frames}),
                notes=notes,
                filters=filters,
                progress=activity,
            )
        for note in page.notes:
            typer.echo(f"comanwalk: warning: {note}", err=True)
    figure = None
    if not rep.candidates.empty:
        from comanwalk.figures.report import plot_pareto

        figure = plot_pareto(rep, out_dir / report.FIGURE_FILE, filters=filters)
    for note in notes:
        typer.echo(note)
    if rep.message:
        typer.echo(say_flags(rep.message, REPORT_FLAGS))
    else:
        n = len(rep.candidates)
        what = "walking gaits" if rep.criterion == "walking" else "stable gaits"
        typer.echo(
            f"{rep.n_stable} stable of {rep.n_trials} trials ({rep.n_walking} walking); "
            f"{n} {what} ranked by cost of transport, the {min(top, n)} cheapest:"
        )
        typer.echo(report.format_table(rep.candidates, top))
        typer.echo("")
        front = ", ".join(map(str, rep.front_trials))
        typer.echo(f"Pareto front (|V - V_d| against CoT), by speed error: trials {front}")
        typer.echo("")
        typer.echo("Clusters of stable gaits (labels as in reward_landscape):")
        typer.echo(report.format_clusters(rep.clusters))
        typer.echo(str(figure.path))
    if page is not None:
        typer.echo(str(page.path))


# --------------------------------------------------------------------------------------------
# sensitivity
# --------------------------------------------------------------------------------------------


def sensitivity_command(
    run_dir: Path = _RUN_DIR,
    cluster: int | None = typer.Option(
        None, "--cluster", help="Scan only this cluster (label as in reward_landscape)."
    ),
    max_clusters: int = typer.Option(
        3, "--max-clusters", help="Clusters scanned, best first (ignored with --cluster)."
    ),
    resolution: float = typer.Option(
        0.05, "--resolution", help="Scan increment as a fraction of each parameter's range."
    ),
    bisect: int = typer.Option(2, "--bisect", help="Bisections of each boundary."),
    criterion: str = typer.Option(
        "stable",
        "--criterion",
        help="stable (did not fall) or walking (outcome 'walk': each step within max(1 cm, "
        "20 %% of its length) of the plan, planted feet not sliding, swing feet off the "
        "ground).",
    ),
    out: Path | None = out_dir_option("Directory for sensitivity.json/.png.", _IN_THE_RUN),
    quiet: bool = typer.Option(False, "--quiet", help="No progress line."),
    servo: str | None = servo_option(_THE_RUNS_SERVO),
):
    """How far can each gait parameter move before the robot falls? Scans every searched
    parameter (step size, lateral sway and any gait.extra_parameters of the run) from the best
    gait of each cluster of stable gaits (re-simulating with the run's configuration) and
    reports the stable interval along each axis."""
    from comanwalk.figures.sensitivity import plot_sensitivity

    out_dir = _out_dir(run_dir, out)
    res = sensitivity.scan_sensitivity(
        run_dir,
        cluster=cluster,
        max_clusters=max_clusters,
        resolution=resolution,
        bisections=bisect,
        criterion=criterion,
        progress=None if quiet else sys.stderr,
        servo=servo,
    )
    res.notes = [say_flags(n, SENSITIVITY_FLAGS) for n in res.notes]
    json_path = res.write_json(out_dir)
    figure = plot_sensitivity(res, out_dir / sensitivity.FIGURE_FILE)
    for note in res.notes:
        typer.echo(note)
    typer.echo(format_summary(res))
    typer.echo(str(json_path))
    typer.echo(str(figure.path))


# --------------------------------------------------------------------------------------------
# robustness
# --------------------------------------------------------------------------------------------


def robustness_command(
    run_dir: Path = _RUN_DIR,
    trial: int | None = typer.Option(None, "--trial", help="Re-evaluate only this trial."),
    top: int = typer.Option(
        5, "--top", help="Stable gaits to re-evaluate, best first, distinct clusters first."
    ),
    variants: str | None = typer.Option(
        None, "--variants", help="Comma-separated variant names.", show_default="all"
    ),
    out: Path | None = out_dir_option("Directory for robustness.json/.png.", _IN_THE_RUN),
    servo: str | None = servo_option(_THE_RUNS_SERVO),
):
    """Re-simulate stable gaits of a run under model changes (spring stiffness, camera staff,
    ground stiffness and friction, sole height, a 20-step walk, pushes) and print which
    survive which."""
    from comanwalk.figures.robustness import plot_robustness

    out_dir = _out_dir(run_dir, out)
    res = robustness.evaluate_robustness(
        run_dir,
        trial=trial,
        top=top,
        variants=VARIANTS if variants is None else variants,
        progress=sys.stderr,
        servo=servo,
    )
    json_path = res.write_json(out_dir)
    figure = plot_robustness(res, out_dir / robustness.FIGURE_FILE)
    for note in res.notes:
        typer.echo(note)
    typer.echo(robustness.format_table(res))
    typer.echo(str(json_path))
    typer.echo(str(figure.path))


def stride_command(
    run_dir: Path = _RUN_DIR,
    trial: str | None = typer.Option(
        None,
        "--trial",
        help="Trials to analyse, comma-separated.",
        show_default="the best --top that persist in the run's verify walks",
    ),  # fmt: skip
    top: int = typer.Option(3, "--top", help="Gaits to analyse without --trial."),
    steps: int = typer.Option(16, "--steps", help="Steps of the walk the map is sampled on."),
    section: str = typer.Option(
        "mid-stance",
        "--section",
        metavar="mid-stance|touchdown",
        help="Phase of each stride the map samples: the middle of the left foot's single "
        "support, or the left foot's planned touchdown.",
    ),  # fmt: skip
    eps: float = typer.Option(
        1.6, "--eps", help="First finite-difference step, in the coordinates' natural sizes."
    ),
    out: Path | None = out_dir_option("Directory of the analyses.", "RUN_DIR/stride"),
    workers: int | None = typer.Option(None, "--workers", help="Worker processes."),
):
    """The stride map of a run's gaits: do successive strides converge to a fixed point, and
    are its Floquet multipliers inside the unit circle (a steady gait, not a lucky start)?"""
    from comanwalk.analysis import stride_map

    try:
        trials = None if trial is None else [int(v) for v in trial.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"--trial must be trial numbers such as 79,97, got {trial!r}") from None
    docs = stride_map.analyse_run(
        run_dir, trials, top=top, n_steps=steps, section=section, eps0=eps,
        workers=workers, out=out,
    )  # fmt: skip
    for doc in docs:
        typer.echo(stride_map.stride_table(doc))
        typer.echo("")
    typer.echo(stride_map.summary_table(docs))
    typer.echo(f"wrote: {out or run_dir / stride_map.STRIDE_DIR}")


COMMANDS = {
    "report": guard(report_command, REPORT_FLAGS),
    "sensitivity": guard(sensitivity_command, SENSITIVITY_FLAGS),
    "robustness": guard(robustness_command, ROBUSTNESS_FLAGS),
    "stride": guard(stride_command, STRIDE_FLAGS),
}
