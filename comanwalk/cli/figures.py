"""Typer command functions for the figures (registered on the main app in :mod:`comanwalk.cli`):

    comanwalk plot RUN_DIR [--out DIR] [--format png|svg|pdf]
    comanwalk snapshots (RUN_DIR [--trial N] | --speed V --step-size L --sway A)
                        [--frames K] [--camera fixed|follow] [--format png|gif|mp4] [--gif]
                        [--width-px W] [--fps F] [--out DIR | --out-file FILE] [--config FILE]
    comanwalk pattern --speed V --step-size L --sway A [--out DIR | --out-file FILE]
                      [--format png|svg|pdf] [--simulate] [--config FILE]

``--out DIR`` is a directory (created if missing): ``snapshots`` writes
``snapshots_<name>.png`` (and ``walk_<name>.gif``/``.mp4``) into it, ``pattern`` writes
``pattern.<format>``. ``--out-file FILE`` writes just that one file, its suffix saying what:
for ``snapshots`` ``.png`` the strip, ``.gif`` or ``.mp4`` the video alone; for ``pattern``
``.png``, ``.svg`` or ``.pdf``. An ``--out`` that names a file (``--out pattern.png``) is a
one-line error pointing to ``--out-file``.

Thin: check how the arguments combine, call :mod:`comanwalk.figures.search`,
:mod:`comanwalk.figures.snapshots` or :mod:`comanwalk.figures.pattern`. The library checks
the values and names its parameters (``fmt``, ``frames``, ``step_size_m``); :func:`guard`
shows them as this module's flags. Every usage error is one line ``comanwalk: error: …`` on
stderr with exit code 2, no traceback.

``snapshots`` says what it is doing on stderr while it re-simulates and renders
(:class:`comanwalk.runs.progress.Activity`: ``snapshots: rendering frame 3/6 … | 12s
elapsed``, redrawn in place on a terminal); stdout holds only the paths written.
"""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from comanwalk.cli.common import (
    check_out_dir,
    fail,
    from_command_line,
    guard,
    out_dir_option,
    out_file_option,
    settings_option,
)
from comanwalk.cli.simulate import FLAGS as GAIT_FLAGS

__all__ = ["pattern_command", "plot_command", "snapshots_command"]

#: The name of ``pattern``'s figure in ``--out DIR``: ``pattern.<format>``.
PATTERN_STEM = "pattern"


def _load_config(path: Path | None, settings: list[str] | None = None):
    """``--config`` (else the built-in configuration) with the ``--set`` settings."""
    from comanwalk import config as cfgmod

    cfg = cfgmod.load(path) if path is not None else cfgmod.Config()
    return cfgmod.with_settings(cfg, settings)


def plot_command(
    run_dir: Path = typer.Argument(
        ..., metavar="RUN_DIR", help="Run directory (trials.parquet, run.json)."
    ),
    out: Path | None = out_dir_option("Directory for the figures.", "the run directory"),
    fmt: str = typer.Option("png", "--format", help="Image format: png, svg or pdf."),
):
    """Draw a run's figures from its store: reward per trial (Figs. 7/9), reward in the
    parameter space with the clusters (Figs. 8/10) and achieved speed against step size."""
    from comanwalk.figures.search import plot_run

    for fd in plot_run(run_dir, out, fmt):
        typer.echo(str(fd.path))


def snapshots_command(
    ctx: typer.Context,
    run_dir: Path | None = typer.Argument(
        None, metavar="RUN_DIR", help="Run directory: re-simulate its best trial (or --trial N)."
    ),
    trial: int | None = typer.Option(
        None, "--trial", help="Trial number in the run.", show_default="the best"
    ),
    speed: float | None = typer.Option(None, "--speed", help="Desired speed V_d [m/s]."),
    step_size: float | None = typer.Option(None, "--step-size", help="Step size L [m]."),
    sway: float | None = typer.Option(None, "--sway", help="Lateral sway amplitude [m]."),
    frames: int = typer.Option(6, "--frames", help="Frames in the strip."),
    camera: str = typer.Option(
        "fixed",
        "--camera",
        help="fixed: one world-frame view of the whole trial (the robot crosses the "
        "picture as far as it walks); follow: the robot kept at the centre of every frame.",
    ),
    fmt: str = typer.Option(
        "png",
        "--format",
        help="png: the strip; gif or mp4: the strip and a real-time video of the whole "
        "trial (mp4 needs ffmpeg: imageio-ffmpeg or one on PATH). With --out-file: its "
        "suffix.",
    ),
    gif: bool = typer.Option(False, "--gif", help="Also write a GIF (the same as --format gif)."),
    width_px: int = typer.Option(
        640, "--width-px", help="Width of the video's frames [px]; the height is 3/4 of it."
    ),
    fps: float = typer.Option(10.0, "--fps", help="Frames per second of the video [1/s]."),
    out: Path | None = out_dir_option(
        "Directory for snapshots_<name>.png and the video walk_<name>.gif/.mp4.",
        "the run directory, or the current one",
    ),
    out_file: Path | None = out_file_option(
        "Write only this file instead: .png the strip, .gif or .mp4 the video."
    ),
    config: Path | None = typer.Option(
        None, "--config", help="TOML configuration for explicit gait parameters."
    ),
    settings: list[str] | None = settings_option(),
):
    """Re-simulate a gait and write snapshots of it (Fig. 6): RUN_DIR [--trial N] for a logged
    trial (without --trial: the best), or --speed V --step-size L --sway A for explicit
    parameters."""
    from comanwalk.figures import snapshots
    from comanwalk.runs.progress import Activity

    check_out_dir(out, out_file)
    fmt = fmt if from_command_line(ctx, "fmt") else None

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
    if run_dir is not None and (config is not None or settings):
        flag = "--config" if config is not None else "--set"
        fail(f"{flag} is for explicit parameters: a run uses its stored configuration")
    if fmt is not None and fmt not in snapshots.OUTPUT_SUFFIXES.values():
        fail(f"--format must be png, gif or mp4, got {fmt!r}")
    if gif and fmt not in (None, "gif"):
        fail(f"--gif asks for a GIF, --format {fmt} for something else: give one of them")
    fmt = "gif" if gif else fmt
    if out_file is not None:
        wanted = snapshots.OUTPUT_SUFFIXES.get(out_file.suffix.lower())
        if wanted is None:
            fail(f"--out-file must end in .png, .gif or .mp4, got {out_file.name!r}")
        if fmt is not None and fmt != wanted:
            asks = "--gif" if gif else f"--format {fmt}"
            fail(
                f"--out-file {out_file.name} is a {wanted.upper()} file, but {asks} asks for {fmt}"
            )
    video_format = None if fmt in (None, "png") or out_file is not None else fmt
    options = dict(
        frames=frames,
        video_format=video_format,
        out_dir=out,
        out_file=out_file,
        camera=camera,
        video_width_px=width_px,
        fps=fps,
    )
    with Activity("snapshots", sys.stderr) as activity:
        if run_dir is not None:
            res = snapshots.snapshots_for_run(run_dir, trial=trial, progress=activity, **options)
        else:
            res = snapshots.snapshots_for_gait(
                speed, step_size, sway, _load_config(config, settings), progress=activity, **options
            )
    for note in res.notes:
        typer.echo(f"comanwalk: warning: {note}", err=True)
    for path in (res.strip, res.video):
        if path is not None:
            typer.echo(str(path))


def pattern_command(
    ctx: typer.Context,
    speed: float | None = typer.Option(None, "--speed", help="Desired speed V_d [m/s]."),
    step_size: float | None = typer.Option(None, "--step-size", help="Step size L [m]."),
    sway: float | None = typer.Option(None, "--sway", help="Lateral sway amplitude [m]."),
    out: Path | None = out_dir_option(
        f"Directory to write {PATTERN_STEM}.<format> into.", "the current directory"
    ),
    out_file: Path | None = out_file_option(
        "Write the figure to this file instead: .png, .svg or .pdf."
    ),
    fmt: str = typer.Option(
        "png", "--format", help="Image format: png, svg or pdf (with --out-file: its suffix)."
    ),
    simulate: bool = typer.Option(
        False, "--simulate", help="Also simulate the trial and draw the measured CoM and CoP."
    ),
    config: Path | None = typer.Option(None, "--config", help="TOML configuration file."),
    settings: list[str] | None = settings_option(),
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
    check_out_dir(out, out_file)
    fmt = fmt.lower()
    if fmt not in FORMATS:
        fail(f"--format must be png, svg or pdf, got {fmt!r}")
    if out_file is not None:
        suffix = out_file.suffix.lower().lstrip(".")
        if suffix not in FORMATS:
            fail(f"--out-file must end in .png, .svg or .pdf, got {out_file.name!r}")
        if from_command_line(ctx, "fmt") and fmt != suffix:
            fail(f"--format {fmt} contradicts --out-file {out_file.name}")
        path = out_file
    else:
        path = (Path(".") if out is None else out) / f"{PATTERN_STEM}.{fmt}"
    cfg = _load_config(config, settings)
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
    fd = plot_pattern(pattern, path, measured=measured, settle_s=cfg.sim.settle_s)
    typer.echo(str(fd.path))


#: The parameters the figure functions name in their messages, as the flags that set them.
PLOT_FLAGS = {"fmt": "--format", "out_dir": "--out"}
SNAPSHOT_FLAGS = {
    **GAIT_FLAGS,
    "frames": "--frames",
    "out_dir": "--out",
    "out_file": "--out-file",
    "camera": "--camera",
    "video_format": "--format",
    "video_width_px": "--width-px",
    "fps": "--fps",
}

COMMANDS = {
    "plot": guard(plot_command, PLOT_FLAGS),
    "snapshots": guard(snapshots_command, SNAPSHOT_FLAGS),
    "pattern": guard(pattern_command, GAIT_FLAGS),
}
