"""Snapshots of a simulated walk (paper Fig. 6): a PNG strip of headless renders, a GIF.

:func:`snapshots_for_run` re-simulates a logged trial (default: the best one) with the run's
stored configuration (read by :func:`comanwalk.runs.store.load_run`) through
:func:`comanwalk.runs.trial.run_trial` and renders it (:mod:`comanwalk.figures.render`);
:func:`snapshots_for_gait` does the same for explicit gait parameters. The strip's frames are
spread evenly over the walk (from the start of the first weight shift to the end of the final
one, or until the fall).
"""

from __future__ import annotations

import dataclasses
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from comanwalk.errors import UsageError
from comanwalk.figures import kit
from comanwalk.figures.render import Camera, frame_indices, render_frames
from comanwalk.runs.store import atomic_write_bytes, write_figure

__all__ = [
    "MAX_FRAMES",
    "SnapshotResult",
    "snapshot_strip",
    "snapshots_for_gait",
    "snapshots_for_run",
    "write_gif",
]

#: Most frames a strip holds (each is 2.3 in wide).
MAX_FRAMES = 40


@dataclass
class SnapshotResult:
    """What :func:`snapshots_for_run` / :func:`snapshots_for_gait` produced.

    Attributes:
        strip: the PNG strip; gif: the GIF (``None`` unless asked for).
        frames: the strip's frames (H, W, 3) uint8; times_s: their trace times [s] (the
            simulator's clock, which starts ``sim.settle_s`` before the plan).
        step_size_m, sway_m, speed_mps: the gait.
        record: the re-simulated trial record (without traces).
        trial: the run's trial number (``None`` for explicit parameters).
        logged: the stored row of that trial (``None`` for explicit parameters).
        reproduced: whether the re-simulation gave the stored fell/reward (``None`` without a
            stored row).
    """

    strip: Path
    gif: Path | None
    frames: list[np.ndarray]
    times_s: np.ndarray
    step_size_m: float
    sway_m: float
    speed_mps: float
    record: dict
    trial: int | None = None
    logged: dict | None = None
    reproduced: bool | None = None
    notes: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


def snapshot_strip(
    frames: Sequence[np.ndarray],
    out: str | Path,
    title: str | None = None,
    labels: Sequence[str] | None = None,
) -> Path:
    """Write the frames side by side as one PNG (Fig. 6), each with an optional label."""
    import matplotlib as mpl
    from matplotlib.figure import Figure

    if not frames:
        raise UsageError("no frames to write")
    if labels is not None and len(labels) != len(frames):
        raise UsageError(f"{len(labels)} labels for {len(frames)} frames")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0].shape[:2]
    n = len(frames)
    # Laid out by hand so that every image keeps its aspect with no slack around it [in].
    panel_w, gap = 2.3, 0.06
    panel_h = panel_w * h / w
    top = 0.42 if title else 0.06
    bottom = 0.28 if labels is not None else 0.06
    fig_w = n * panel_w + (n - 1) * gap
    fig_h = panel_h + top + bottom
    with mpl.rc_context({**kit.STYLE, "axes.grid": False, "savefig.bbox": None}):
        fig = Figure(figsize=(fig_w, fig_h))
        for i, frame in enumerate(frames):
            ax = fig.add_axes(
                (i * (panel_w + gap) / fig_w, bottom / fig_h, panel_w / fig_w, panel_h / fig_h)
            )
            ax.imshow(frame, interpolation="antialiased")
            ax.set_axis_off()
            if labels is not None:
                ax.text(
                    0.5,
                    -0.02,
                    labels[i],
                    transform=ax.transAxes,
                    ha="center",
                    va="top",
                    fontsize=9,
                )
        if title:
            fig.suptitle(title, y=1.0 - 0.1 / fig_h, va="top", fontsize=10.5)
        write_figure(fig, out, format="png")
    return out


def write_gif(frames: Sequence[np.ndarray], out: str | Path, fps: float = 10.0) -> Path:
    """Write the frames as an animated GIF looping forever at ``fps`` frames per second."""
    from PIL import Image  # a dependency of matplotlib

    if not frames:
        raise UsageError("no frames to write")
    if not (math.isfinite(fps) and fps > 0):
        raise UsageError(f"fps must be > 0, got {fps}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    buf = io.BytesIO()
    images[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=max(20, int(round(1000.0 / fps))),
        loop=0,
        optimize=False,
    )
    atomic_write_bytes(out, buf.getvalue())
    return out


# --------------------------------------------------------------------------------------------
# Re-simulation
# --------------------------------------------------------------------------------------------


def _row_dict(row) -> dict:
    out = {}
    for k, v in row.items():
        if hasattr(v, "item"):
            v = v.item()
        if v is not None and not isinstance(v, str | bool | int | float):
            v = None if str(v) in ("<NA>", "NaT") else v
        out[k] = v
    return out


def _check_frames(frames: int) -> None:
    if isinstance(frames, bool) or not isinstance(frames, int | np.integer):
        raise UsageError(f"frames must be a whole number, got {frames!r}")
    if not 1 <= frames <= MAX_FRAMES:
        raise UsageError(f"frames must be between 1 and {MAX_FRAMES}, got {frames}")


def _walk_times(plan, traces, settle_s: float, n_frames: int, fell: bool) -> np.ndarray:
    """Trace times of the strip: the walk (first weight shift … final one), or until the fall."""
    t = np.asarray(traces["t"], dtype=float)
    t0 = settle_s + plan.pattern.t_walk_start_s
    t1 = settle_s + plan.pattern.t_walk_end_s
    if fell or t1 > t[-1]:
        t1 = float(t[-1])
    if t0 >= t1:
        t0 = float(t[0])
    return np.linspace(t0, t1, n_frames)


def _render_gait(
    step_size_m: float,
    sway_m: float,
    speed_mps: float,
    cfg,
    *,
    frames: int,
    gif: bool,
    out_dir: Path,
    stem: str,
    heading: str,
    width: int,
    height: int,
    camera: Camera | None,
    fps: float,
    seed: int | None = None,
    extra: dict[str, float] | None = None,
) -> SnapshotResult:
    from comanwalk.gait.planner import GaitInfeasible
    from comanwalk.runs.trial import plan_for, run_trial

    try:
        if extra:  # searched extra gait parameters of a stored trial
            cfg = dataclasses.replace(cfg, gait=cfg.gait.with_values(extra))
        gp = plan_for(step_size_m, sway_m, speed_mps, cfg)
    except GaitInfeasible as exc:
        raise UsageError(f"the gait is infeasible: {exc}") from None
    rec = run_trial(step_size_m, sway_m, speed_mps, cfg, traces=True, seed=seed)
    traces = rec.pop("traces", None)
    if rec.get("status") != "ok" or not traces or len(traces.get("t", ())) == 0:
        raise UsageError(
            f"the trial was not simulated (status {rec.get('status')!r}): {rec.get('error', '')}"
        )
    settle = cfg.sim.settle_s
    times = _walk_times(gp, traces, settle, int(frames), bool(rec["fell"]))
    idx = frame_indices(traces, int(frames), times)
    times = np.asarray(traces["t"], dtype=float)[idx]
    imgs = render_frames(
        traces,
        width=width,
        height=height,
        camera=camera,
        times=times,
        camera_staff=cfg.sim.camera_staff,
    )
    outcome = (
        f"fell at t = {rec['fall_time_s'] - settle:.1f} s ({rec['fall_reason']})"
        if rec["fell"]
        else f"V = {rec['speed_mps']:.4f} m/s, did not fall"
    )
    title = (
        f"{heading}step size {step_size_m:.4g} m, lateral sway {sway_m:.4g} m, "
        f"V_d = {speed_mps:g} m/s: {outcome}"
    )
    x_base = np.asarray(traces["base_pos"], dtype=float)[idx, 0]
    labels = [
        f"t = {tk - settle:.1f} s, x = {xb:.2f} m" for tk, xb in zip(times, x_base, strict=True)
    ]
    out_dir.mkdir(parents=True, exist_ok=True)
    strip = snapshot_strip(imgs, out_dir / f"snapshots_{stem}.png", title=title, labels=labels)
    gif_path = None
    if gif:
        t_all = np.asarray(traces["t"], dtype=float)
        n_gif = max(2, int(round((t_all[-1] - t_all[0]) * fps)) + 1)
        gif_frames = render_frames(
            traces,
            n_gif,
            width=int(width * 0.75) // 2 * 2,
            height=int(height * 0.75) // 2 * 2,
            camera=camera,
            camera_staff=cfg.sim.camera_staff,
        )
        gif_path = write_gif(gif_frames, out_dir / f"walk_{stem}.gif", fps=fps)
    return SnapshotResult(
        strip=strip,
        gif=gif_path,
        frames=imgs,
        times_s=times,
        step_size_m=float(step_size_m),
        sway_m=float(sway_m),
        speed_mps=float(speed_mps),
        record=rec,
    )


def snapshots_for_run(
    run_dir: str | Path,
    trial: int | None = None,
    frames: int = 6,
    gif: bool = False,
    out_dir: str | Path | None = None,
    *,
    width: int = 320,
    height: int = 400,
    camera: Camera | None = None,
    fps: float = 10.0,
) -> SnapshotResult:
    """Re-simulate a logged trial with the run's stored configuration and render it.

    Args:
        run_dir: the run directory (``run.json`` with the configuration, ``trials.parquet``).
        trial: the trial number (default: the best reward; the smallest number on ties).
        frames: frames of the strip, spread over the walk (1 to :data:`MAX_FRAMES`).
        gif: also write an animated GIF of the whole trial at ``fps`` (real time).
        out_dir: where to write (default: the run directory).
        width, height, camera: the renders (the GIF's are 3/4 of that size).

    Returns:
        The :class:`SnapshotResult` (``snapshots_trialNNN.png``, ``walk_trialNNN.gif``).

    Raises:
        StoreError: a missing, unreadable or empty run (:func:`comanwalk.runs.store.load_run`).
        UsageError: ``frames`` outside 1..:data:`MAX_FRAMES`, an unknown ``trial``, an
            infeasible or unsimulated trial.
    """
    from comanwalk.runs.store import load_run
    from comanwalk.runs.trial import row_extra

    _check_frames(frames)
    run = load_run(run_dir, need_trials=True)
    cfg, df = run.config, run.trials
    if trial is None:  # the best reward, the smallest trial number on ties
        row = df.sort_values(["reward", "trial"], ascending=[False, True]).iloc[0]
        heading_kind = "best"
    else:
        hits = df[df["trial"] == int(trial)]
        if hits.empty:
            lo, hi = int(df["trial"].min()), int(df["trial"].max())
            raise UsageError(f"trial {trial} is not in {run.directory} (trials {lo}..{hi})")
        row = hits.iloc[0]
        heading_kind = ""
    logged = _row_dict(row)
    number = int(logged["trial"])
    speed = logged.get("desired_speed_mps")
    if speed is None or not math.isfinite(float(speed)):
        speed = cfg.run.speed_mps
    seed = logged.get("seed")
    seed = int(seed) if isinstance(seed, int | float) and math.isfinite(seed) else None
    heading = f"Trial {number}{' (' + heading_kind + ')' if heading_kind else ''}: "
    res = _render_gait(
        float(logged["step_size_m"]),
        float(logged["lateral_sway_m"]),
        float(speed),
        cfg,
        frames=frames,
        gif=gif,
        out_dir=run.directory if out_dir is None else Path(out_dir),
        stem=f"trial{number:03d}",
        heading=heading,
        width=width,
        height=height,
        camera=camera,
        fps=fps,
        seed=seed,
        extra=row_extra(logged, cfg),
    )
    res.trial = number
    res.logged = logged
    if "reward" in logged and logged["reward"] is not None:
        same_fall = "fell" not in logged or bool(logged["fell"]) == bool(res.record["fell"])
        res.reproduced = bool(
            same_fall and math.isclose(res.record["reward"], logged["reward"], abs_tol=1e-9)
        )
        if not res.reproduced:
            res.notes.append(
                f"the re-simulation gave reward {res.record['reward']:.6g}, "
                f"fell={res.record['fell']}; the run logged {logged['reward']:.6g}, "
                f"fell={logged.get('fell')}"
            )
    return res


def snapshots_for_gait(
    speed: float,
    step: float,
    sway: float,
    cfg=None,
    frames: int = 6,
    gif: bool = False,
    out_dir: str | Path | None = None,
    *,
    width: int = 320,
    height: int = 400,
    camera: Camera | None = None,
    fps: float = 10.0,
) -> SnapshotResult:
    """Simulate the gait θ = (step, sway) [m] at ``speed`` [m/s] and render it.

    Args:
        cfg: a :class:`comanwalk.config.Config` (default: the default configuration).
        out_dir: where to write (default: the current directory); the files are
            ``snapshots_<V>mps_<L>mm_<A>mm.png`` (and ``walk_….gif``).
        frames, gif, width, height, camera, fps: see :func:`snapshots_for_run`.

    Raises:
        UsageError: parameters outside the gait box (named ``step_size_m``, ``sway_m``,
            ``speed_mps``), ``frames`` outside 1..:data:`MAX_FRAMES`, an infeasible gait.
    """
    from comanwalk.config import Config
    from comanwalk.gait.planner import check_parameters

    _check_frames(frames)
    cfg = Config() if cfg is None else cfg
    check_parameters(step, sway, speed, cfg.gait)
    stem = f"{speed:g}mps_{step * 1000:.1f}mm_{sway * 1000:.1f}mm"
    return _render_gait(
        float(step),
        float(sway),
        float(speed),
        cfg,
        frames=frames,
        gif=gif,
        out_dir=Path(".") if out_dir is None else Path(out_dir),
        stem=stem,
        heading="",
        width=width,
        height=height,
        camera=camera,
        fps=fps,
    )
