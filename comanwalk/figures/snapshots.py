"""Snapshots of a simulated walk (paper Fig. 6): a PNG strip of headless renders, a GIF or an
MP4 of the whole trial.

:func:`snapshots_for_run` re-simulates a logged trial (default: the best one) with the run's
stored configuration (read by :func:`comanwalk.runs.store.load_run`) through
:func:`comanwalk.runs.trial.run_trial` and renders it (:mod:`comanwalk.figures.render`);
:func:`snapshots_for_gait` does the same for explicit gait parameters;
:func:`simulate_logged` is the re-simulation alone (with the traces), which the GUI replay
uses too. The strip's frames are spread evenly over the walk (from the start of the first
weight shift to the end of the final one, or until the fall); a video covers the whole trial
in real time.

Both report their slow steps to an optional ``progress`` callback
(:data:`comanwalk.runs.progress.StepReport`: ``progress("re-simulating trial 79")``,
``progress("rendering frame", 3, 8)``, …); they print nothing themselves.

By default the camera stays put in the world frame (``camera="fixed"``), so the robot
crosses the pictures as far as it walks and a 1 cm shuffle cannot pass for a 10 cm walk;
``"follow"`` keeps the robot at the centre of every frame (the floor's 0.1 m lines then show
the progress). An MP4 is encoded by an ``ffmpeg`` binary: imageio-ffmpeg's (the ``view``
extra) or one on ``PATH`` (:func:`find_ffmpeg`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from comanwalk.errors import UsageError
from comanwalk.figures import kit
from comanwalk.figures.render import (
    Camera,
    check_camera,
    frame_indices,
    render_frames,
    resolve_camera,
)
from comanwalk.runs.progress import no_steps
from comanwalk.runs.store import atomic_write_bytes, write_figure

__all__ = [
    "MAX_FRAMES",
    "NO_ENCODER_MESSAGE",
    "OUTPUT_SUFFIXES",
    "VIDEO_FORMATS",
    "LoggedTrial",
    "SnapshotResult",
    "find_ffmpeg",
    "simulate_logged",
    "snapshot_strip",
    "snapshots_for_gait",
    "snapshots_for_run",
    "video_frame_count",
    "video_size",
    "write_gif",
    "write_mp4",
]

#: Most frames a strip holds (each is 2.3 in wide).
MAX_FRAMES = 40
#: The formats of the whole-trial video.
VIDEO_FORMATS = ("gif", "mp4")
#: What a single output file's suffix asks for: the strip, or a video.
OUTPUT_SUFFIXES = {".png": "png", ".gif": "gif", ".mp4": "mp4"}
#: Default width of the video's frames [px] (the height is 3/4 of it).
VIDEO_WIDTH_PX = 640
#: Largest video frame rate [1/s] (the trial is shown in real time at that rate).
MAX_FPS = 60.0
#: Most memory the rendered pictures of one video may take [bytes] (they are all held until
#: the file is written): 640 x 480 px at 10 per second fits about 100 s of trial.
MAX_VIDEO_BYTES = 1_000_000_000

NO_ENCODER_MESSAGE = (
    "no MP4 encoder: install imageio-ffmpeg (pip install 'comanwalk[view]') or put ffmpeg on "
    "PATH; or ask for a GIF (--format gif)"
)


@dataclass
class SnapshotResult:
    """What :func:`snapshots_for_run` / :func:`snapshots_for_gait` produced.

    Attributes:
        strip: the PNG strip (``None`` when only a video was asked for).
        video: the GIF or MP4 (``None`` unless asked for).
        frames: the strip's frames (H, W, 3) uint8 (empty without a strip); times_s: their
            trace times [s] (the simulator's clock, which starts ``sim.settle_s`` before the
            plan).
        video_frames: how many frames the video holds (0 without one).
        video_size_px: the video's (width, height) [px] (``None`` without one).
        camera: the strip's view (a :class:`Camera`; a fixed one is the same world-frame
            target as the video's).
        step_size_m, sway_m, speed_mps: the gait.
        record: the re-simulated trial record (without traces).
        trial: the run's trial number (``None`` for explicit parameters).
        logged: the stored row of that trial (``None`` for explicit parameters).
        reproduced: whether the re-simulation reproduced the stored row, by
            :func:`comanwalk.runs.trial.reproduction_verdict` (``None`` without a stored row).
    """

    strip: Path | None
    video: Path | None
    frames: list[np.ndarray]
    times_s: np.ndarray
    step_size_m: float
    sway_m: float
    speed_mps: float
    record: dict
    video_frames: int = 0
    video_size_px: tuple[int, int] | None = None
    camera: Camera | None = None
    trial: int | None = None
    logged: dict | None = None
    reproduced: bool | None = None
    notes: list[str] = field(default_factory=list)


@dataclass
class LoggedTrial:
    """A logged trial re-simulated with its run's stored configuration (:func:`simulate_logged`).

    Attributes:
        number: the trial number; best: whether it was picked as the run's best.
        row: the stored row (plain Python values).
        config: the run's :class:`comanwalk.config.Config` (with the row's searched extra
            gait parameters applied).
        record: the new trial record (without traces).
        traces: its time traces (``t`` [s], ``base_pos``, ``base_quat``, ``q``, …).
        plan: the :class:`comanwalk.gait.planner.GaitPlan` that was simulated.
    """

    number: int
    row: dict
    config: object
    record: dict
    traces: dict
    plan: object
    best: bool = False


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


def find_ffmpeg() -> str | None:
    """Path of an ``ffmpeg`` binary that can encode an MP4: imageio-ffmpeg's if that package
    is installed (it ships one), else the first on ``PATH``; ``None`` if there is neither."""
    try:
        import imageio_ffmpeg
    except ImportError:
        pass
    else:
        try:
            return imageio_ffmpeg.get_ffmpeg_exe()
        except RuntimeError:  # the package is there but its binary is not
            pass
    return shutil.which("ffmpeg")


def _h264_available(ffmpeg: str) -> bool:
    out = subprocess.run(
        [ffmpeg, "-hide_banner", "-encoders"], capture_output=True, text=True, check=False
    )
    return any(line.split()[1:2] == ["libx264"] for line in out.stdout.splitlines())


def write_mp4(
    frames: Sequence[np.ndarray], out: str | Path, fps: float = 10.0, ffmpeg: str | None = None
) -> Path:
    """Write the frames as an MP4 at ``fps`` frames per second: H.264 (libx264, 4:2:0 chroma,
    CRF 20, the index at the front for streaming), or MPEG-4 part 2 when that ffmpeg has no
    libx264. Encoded into a temporary directory, then moved into place atomically.

    Args:
        frames: (H, W, 3) uint8 RGB images of one size; W and H must be even (4:2:0).
        ffmpeg: the binary (default :func:`find_ffmpeg`).

    Raises:
        UsageError: no frames, frames of different or odd sizes, ``fps`` not > 0, no
            encoder (:data:`NO_ENCODER_MESSAGE`), or ffmpeg failed (its last message).
    """
    if not frames:
        raise UsageError("no images to write")
    if not (math.isfinite(fps) and fps > 0):
        raise UsageError(f"fps must be > 0, got {fps}")
    h, w = np.asarray(frames[0]).shape[:2]
    if w % 2 or h % 2:
        raise UsageError(f"an MP4 needs an even frame size (4:2:0 chroma), got {w}x{h} px")
    if any(np.asarray(f).shape != (h, w, 3) for f in frames):
        raise UsageError(f"the images are not all {w}x{h} RGB")
    ffmpeg = find_ffmpeg() if ffmpeg is None else ffmpeg
    if ffmpeg is None:
        raise UsageError(NO_ENCODER_MESSAGE)
    codec = ["-c:v", "libx264", "-crf", "20"] if _h264_available(ffmpeg) else ["-c:v", "mpeg4"]
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="comanwalk-mp4-") as tmp:
        path, log = Path(tmp) / "walk.mp4", Path(tmp) / "ffmpeg.log"
        cmd = [
            ffmpeg,
            "-hide_banner",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            f"{w}x{h}",
            "-r",
            f"{fps:g}",
            "-i",
            "-",
            "-an",
            *codec,
            "-pix_fmt",
            "yuv420p",
            "-movflags",
            "+faststart",
            str(path),
        ]
        with log.open("wb") as err:
            proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=err)
            try:  # one image at a time: a long video is never held twice in memory
                for f in frames:
                    proc.stdin.write(np.ascontiguousarray(f, dtype=np.uint8).tobytes())
            except BrokenPipeError:  # ffmpeg stopped early: its log says why
                pass
            finally:
                with contextlib.suppress(BrokenPipeError):
                    proc.stdin.close()
                code = proc.wait()
        if code != 0 or not path.is_file():
            lines = log.read_text(errors="replace").strip().splitlines()
            raise UsageError(
                f"ffmpeg could not write the MP4 (exit {code}): "
                f"{lines[-1] if lines else 'no message'}"
            )
        atomic_write_bytes(out, path.read_bytes())
    return out


def video_size(width_px: int = VIDEO_WIDTH_PX, height_px: int | None = None) -> tuple[int, int]:
    """The video's (width, height) [px]: ``height_px`` defaults to 3/4 of ``width_px`` rounded
    to an even number (a landscape 4:3 picture, in which a fixed camera's robot can cross).

    Raises:
        UsageError: a size that is not a whole number in 16..4096 px.
    """
    for name, v in (("video_width_px", width_px), ("video_height_px", height_px)):
        if v is None and name == "video_height_px":
            continue
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 16 <= v <= 4096:
            raise UsageError(f"{name} must be a whole number of pixels in 16..4096, got {v!r}")
    w = int(width_px)
    h = int(height_px) if height_px is not None else max(16, int(round(w * 0.75 / 2)) * 2)
    return w, h


def video_frame_count(t_start_s: float, t_end_s: float, fps: float) -> int:
    """Frames of a real-time video from ``t_start_s`` to ``t_end_s`` [s] at ``fps``: one every
    1/fps s, both ends included (at least 2)."""
    return max(2, int(round((float(t_end_s) - float(t_start_s)) * float(fps))) + 1)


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


@dataclass(frozen=True)
class _Outputs:
    """What to write: the strip's path (or None) and the video's path and format (or None)."""

    strip: Path | None
    video: Path | None
    video_format: str | None
    video_size: tuple[int, int]


def _outputs(
    out_dir: Path,
    out_file: str | Path | None,
    stem: str,
    video_format: str | None,
    video_width_px: int,
    video_height_px: int | None,
    fps: float,
    camera,
) -> _Outputs:
    """Check the output request before anything is simulated (a missing MP4 encoder fails
    fast) and name the files."""
    if video_format is not None and video_format not in VIDEO_FORMATS:
        raise UsageError(f"video_format must be gif or mp4, got {video_format!r}")
    if out_file is not None:
        out_file = Path(out_file)
        kind = OUTPUT_SUFFIXES.get(out_file.suffix.lower())
        if kind is None:
            raise UsageError(f"out_file must end in .png, .gif or .mp4, got {out_file.name!r}")
        if video_format is not None and video_format != kind:
            raise UsageError(f"video_format {video_format} conflicts with out_file {out_file.name}")
        video_format = None if kind == "png" else kind
    if not (isinstance(fps, int | float) and math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise UsageError(f"fps must be > 0 and <= {MAX_FPS:g} [1/s], got {fps!r}")
    check_camera(camera)
    size = video_size(video_width_px, video_height_px)
    if video_format == "mp4":
        if size[0] % 2 or size[1] % 2:
            raise UsageError(
                f"video_width_px must be even for an MP4 (4:2:0 chroma), got {size[0]}x{size[1]}"
            )
        if find_ffmpeg() is None:
            raise UsageError(NO_ENCODER_MESSAGE)
    if out_file is not None:
        strip = out_file if video_format is None else None
        video = out_file if video_format is not None else None
    else:
        strip = out_dir / f"snapshots_{stem}.png"
        video = out_dir / f"walk_{stem}.{video_format}" if video_format else None
    return _Outputs(strip, video, video_format, size)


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


def _simulate(step_size_m, sway_m, speed_mps, cfg, seed=None, extra=None, announce=None):
    """(config with the extra parameters, gait plan, record without traces, traces);
    ``announce()`` is called once the gait is planned, before the simulation (a refused plan
    is a usage error with nothing said before it)."""
    from comanwalk.gait.planner import GaitInfeasible
    from comanwalk.runs.trial import plan_for, run_trial

    try:
        if extra:  # searched extra gait parameters of a stored trial
            cfg = dataclasses.replace(cfg, gait=cfg.gait.with_values(extra))
        gp = plan_for(step_size_m, sway_m, speed_mps, cfg)
    except GaitInfeasible as exc:
        raise UsageError(f"the gait is infeasible: {exc}") from None
    if announce is not None:
        announce()
    rec = run_trial(step_size_m, sway_m, speed_mps, cfg, traces=True, seed=seed)
    traces = rec.pop("traces", None)
    if rec.get("status") != "ok" or not traces or len(traces.get("t", ())) == 0:
        raise UsageError(
            f"the trial was not simulated (status {rec.get('status')!r}): {rec.get('error', '')}"
        )
    return cfg, gp, rec, traces


def _render(
    cfg,
    gp,
    rec: dict,
    traces: dict,
    outputs: _Outputs,
    *,
    frames: int,
    heading: str,
    width: int,
    height: int,
    camera,
    fps: float,
    progress: Callable[..., None] | None = None,
) -> SnapshotResult:
    """Render the strip and/or the video of a simulated trial and write them, saying each
    frame to ``progress`` (:data:`~comanwalk.runs.progress.StepReport`)."""
    say = no_steps if progress is None else progress
    pat = gp.pattern
    step_size_m, sway_m, speed_mps = pat.step_size_m, pat.sway_m, pat.speed_mps
    settle = cfg.sim.settle_s
    staff = cfg.sim.camera_staff
    t_all = np.asarray(traces["t"], dtype=float)
    res = SnapshotResult(
        strip=None,
        video=None,
        frames=[],
        times_s=np.zeros(0),
        step_size_m=float(step_size_m),
        sway_m=float(sway_m),
        speed_mps=float(speed_mps),
        record=rec,
    )
    w, h = outputs.video_size
    n = video_frame_count(t_all[0], t_all[-1], fps)
    if outputs.video is not None and n * w * h * 3 > MAX_VIDEO_BYTES:  # before any file
        raise UsageError(
            f"a video of this {t_all[-1] - t_all[0]:.0f} s trial would hold {n} pictures of "
            f"{w}x{h} px, over {MAX_VIDEO_BYTES / 1e9:g} GB: lower fps or video_width_px"
        )
    if outputs.strip is not None:
        times = _walk_times(gp, traces, settle, int(frames), bool(rec["fell"]))
        idx = frame_indices(traces, int(frames), times)
        times = t_all[idx]
        res.camera = resolve_camera(camera, traces, width, height)
        imgs = render_frames(
            traces,
            width=width,
            height=height,
            camera=res.camera,
            times=times,
            camera_staff=staff,
            progress=lambda k, n: say("rendering frame", k, n),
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
        say(f"writing {outputs.strip.name}")
        res.strip = snapshot_strip(imgs, outputs.strip, title=title, labels=labels)
        res.frames, res.times_s = imgs, times
    if outputs.video is not None:
        clip = render_frames(
            traces,
            n,
            width=w,
            height=h,
            camera=camera,
            camera_staff=staff,
            progress=lambda k, m: say("rendering video frame", k, m),
        )
        say(f"encoding {outputs.video.name}")
        if outputs.video_format == "mp4":
            res.video = write_mp4(clip, outputs.video, fps=fps)
        else:
            res.video = write_gif(clip, outputs.video, fps=fps)
        res.video_frames, res.video_size_px = len(clip), (w, h)
    return res


def _pick_row(run, trial: int | None) -> tuple[dict, bool]:
    """The stored row of ``trial`` (default: the best reward, the smallest number on ties)."""
    df = run.trials
    if trial is None:
        return _row_dict(df.sort_values(["reward", "trial"], ascending=[False, True]).iloc[0]), True
    hits = df[df["trial"] == int(trial)]
    if hits.empty:
        lo, hi = int(df["trial"].min()), int(df["trial"].max())
        raise UsageError(f"trial {trial} is not in {run.directory} (trials {lo}..{hi})")
    return _row_dict(hits.iloc[0]), False


def _logged(run, trial: int | None, progress=None) -> LoggedTrial:
    from comanwalk.runs.trial import row_extra

    cfg = run.config
    row, best = _pick_row(run, trial)
    n = int(row["trial"])
    speed = row.get("desired_speed_mps")
    if speed is None or not math.isfinite(float(speed)):
        speed = cfg.run.speed_mps
    seed = row.get("seed")
    seed = int(seed) if isinstance(seed, int | float) and math.isfinite(seed) else None
    cfg, gp, rec, traces = _simulate(
        float(row["step_size_m"]),
        float(row["lateral_sway_m"]),
        float(speed),
        cfg,
        seed=seed,
        extra=row_extra(row, cfg),
        announce=None if progress is None else lambda: progress(f"re-simulating trial {n}"),
    )
    return LoggedTrial(int(row["trial"]), row, cfg, rec, traces, gp, best)


def simulate_logged(run_dir: str | Path, trial: int | None = None) -> LoggedTrial:
    """Re-simulate a logged trial with the run's stored configuration, keeping the traces.

    The trial is simulated as :func:`comanwalk.runs.trial.resimulate` does it (the row's
    gait, desired speed, seed and searched extra parameters, a DIRECT client), so the
    record equals the logged row in the environment that logged it.

    Args:
        run_dir: the run directory (``run.json``, ``trials.parquet``).
        trial: the trial number (default: the best reward; the smallest number on ties).

    Raises:
        StoreError: a missing, unreadable or empty run.
        UsageError: an unknown ``trial``, an infeasible or unsimulated trial.
    """
    from comanwalk.runs.store import load_run

    return _logged(load_run(run_dir, need_trials=True), trial)


def snapshots_for_run(
    run_dir: str | Path,
    trial: int | None = None,
    frames: int = 6,
    video_format: str | None = None,
    out_dir: str | Path | None = None,
    *,
    out_file: str | Path | None = None,
    camera: Camera | str = "fixed",
    width: int = 320,
    height: int = 400,
    video_width_px: int = VIDEO_WIDTH_PX,
    video_height_px: int | None = None,
    fps: float = 10.0,
    progress: Callable[..., None] | None = None,
) -> SnapshotResult:
    """Re-simulate a logged trial with the run's stored configuration and render it.

    Args:
        run_dir: the run directory (``run.json`` with the configuration, ``trials.parquet``).
        trial: the trial number (default: the best reward; the smallest number on ties).
        frames: frames of the strip, spread over the walk (1 to :data:`MAX_FRAMES`).
        video_format: also write a video of the whole trial in real time at ``fps``:
            ``"gif"`` or ``"mp4"`` (an MP4 needs :func:`find_ffmpeg`).
        out_dir: where to write (default: the run directory): ``snapshots_trialNNN.png`` and
            ``walk_trialNNN.gif`` / ``.mp4``.
        out_file: instead, write just this one file, whose suffix says what: ``.png`` the
            strip, ``.gif`` / ``.mp4`` the video.
        camera: ``"fixed"`` (a world-frame view that holds the whole trial: the robot
            crosses the picture), ``"follow"`` (the robot centred) or a :class:`Camera`.
        width, height: the strip's frames [px].
        video_width_px, video_height_px: the video's frames [px] (see :func:`video_size`).
        progress: told each slow step, ``progress("re-simulating trial 79")`` and
            ``progress("rendering frame", k, n)`` (:data:`~comanwalk.runs.progress.StepReport`);
            nothing is printed.

    Returns:
        The :class:`SnapshotResult`.

    Raises:
        StoreError: a missing, unreadable or empty run (:func:`comanwalk.runs.store.load_run`).
        UsageError: ``frames`` outside 1..:data:`MAX_FRAMES`, an unknown ``trial``, camera,
            format or suffix, a bad size or frame rate, no MP4 encoder (checked before
            simulating), an infeasible or unsimulated trial.
    """
    from comanwalk.runs.store import load_run

    _check_frames(frames)
    run = load_run(run_dir, need_trials=True)
    row, best = _pick_row(run, trial)  # an unknown trial fails before the outputs are checked
    number = int(row["trial"])
    outputs = _outputs(
        run.directory if out_dir is None else Path(out_dir),
        out_file,
        f"trial{number:03d}",
        video_format,
        video_width_px,
        video_height_px,
        fps,
        camera,
    )
    logged = _logged(run, number, progress)
    heading = f"Trial {number}{' (best)' if best else ''}: "
    res = _render(
        logged.config,
        logged.plan,
        logged.record,
        logged.traces,
        outputs,
        frames=frames,
        heading=heading,
        width=width,
        height=height,
        camera=camera,
        fps=fps,
        progress=progress,
    )
    res.trial, res.logged = number, row
    if "reward" in row and row["reward"] is not None:
        from comanwalk.runs.trial import as_stored, differing_columns, reproduction_verdict

        rec = as_stored(res.record, run.filled)
        diffs = differing_columns(rec, row, run.filled)
        res.reproduced, note = reproduction_verdict(run.meta, rec, row, diffs)
        if note:
            res.notes.append(note)
    return res


def snapshots_for_gait(
    speed: float,
    step: float,
    sway: float,
    cfg=None,
    frames: int = 6,
    video_format: str | None = None,
    out_dir: str | Path | None = None,
    *,
    out_file: str | Path | None = None,
    camera: Camera | str = "fixed",
    width: int = 320,
    height: int = 400,
    video_width_px: int = VIDEO_WIDTH_PX,
    video_height_px: int | None = None,
    fps: float = 10.0,
    progress: Callable[..., None] | None = None,
) -> SnapshotResult:
    """Simulate the gait θ = (step, sway) [m] at ``speed`` [m/s] and render it.

    Args:
        cfg: a :class:`comanwalk.config.Config` (default: the default configuration).
        out_dir: where to write (default: the current directory); the files are
            ``snapshots_<V>mps_<L>mm_<A>mm.png`` (and ``walk_….gif`` / ``.mp4``).
        frames, video_format, out_file, camera, width, height, video_width_px,
        video_height_px, fps, progress: see :func:`snapshots_for_run`.

    Raises:
        UsageError: parameters outside the gait box (named ``step_size_m``, ``sway_m``,
            ``speed_mps``), ``frames`` outside 1..:data:`MAX_FRAMES`, a bad output request
            (as :func:`snapshots_for_run`), an infeasible gait.
    """
    from comanwalk.config import Config
    from comanwalk.gait.planner import check_parameters

    _check_frames(frames)
    cfg = Config() if cfg is None else cfg
    check_parameters(step, sway, speed, cfg.gait)
    outputs = _outputs(
        Path(".") if out_dir is None else Path(out_dir),
        out_file,
        f"{speed:g}mps_{step * 1000:.1f}mm_{sway * 1000:.1f}mm",
        video_format,
        video_width_px,
        video_height_px,
        fps,
        camera,
    )
    what = f"simulating the gait (step {step:.4f} m, sway {sway:.4f} m, {speed:g} m/s)"
    cfg, gp, rec, traces = _simulate(
        float(step),
        float(sway),
        float(speed),
        cfg,
        announce=None if progress is None else lambda: progress(what),
    )
    return _render(
        cfg,
        gp,
        rec,
        traces,
        outputs,
        frames=frames,
        heading="",
        width=width,
        height=height,
        camera=camera,
        fps=fps,
        progress=progress,
    )
