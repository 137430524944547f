"""Snapshots of a simulated walk (paper Fig. 6): headless renders, a PNG strip, a GIF.

Rendering uses PyBullet's software TinyRenderer (``getCameraImage(...,
renderer=ER_TINY_RENDERER)``) in a private DIRECT client of its own (a
:class:`comanwalk.sim.world.World`, closed afterwards): no display, no OpenGL. Each frame places the
robot in the recorded pose (``traces["base_pos"]``, ``traces["base_quat"]``: the Waist
link-frame pose in the world frame; ``traces["q"]``: the 15 joint angles) and draws it on a
visual-only ground plane (no collision shape; the simulator's contact is its own, see
:mod:`comanwalk.sim.world`) with a line every 0.1 m across the walking direction, so the progress of
the feet can be read off the strip. The camera looks from the robot's front-right side and
follows its x (see :class:`Camera`).

:func:`snapshots_for_run` re-simulates a logged trial (default: the best one) with the run's
stored configuration (``run.json["config"]``) through :func:`comanwalk.runs.trial.run_trial` and
renders it; :func:`snapshots_for_gait` does the same for explicit gait parameters. The strip's
frames are spread evenly over the walk (from the start of the first weight shift to the end
of the final one, or until the fall).
"""

from __future__ import annotations

import dataclasses
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from comanwalk.errors import UsageError
from comanwalk.figures import (
    kit,
    plots,  # sets the Agg backend before pyplot is imported
)
from comanwalk.runs.store import atomic_write_bytes, write_figure

__all__ = [
    "Camera",
    "UsageError",
    "SnapshotResult",
    "frame_indices",
    "render_frames",
    "snapshot_strip",
    "snapshots_for_gait",
    "snapshots_for_run",
    "write_gif",
]

_GROUND_RGBA = (0.86, 0.86, 0.83, 1.0)
_LINE_RGBA = (0.58, 0.58, 0.56, 1.0)
_LINE_SPACING_M = 0.1


@dataclass(frozen=True)
class Camera:
    """Camera of the renders (PyBullet's yaw/pitch/distance convention, z up).

    Attributes:
        distance_m: distance from the target [m].
        yaw_deg: 0 looks from the robot's right side (camera at −y), 90 from the front (+x);
            the default 35° is a front-right view.
        pitch_deg: negative looks down [deg].
        target_height_m: height of the point looked at [m].
        target_y_m: lateral position of the point looked at [m].
        follow_x: keep the target at the Waist's x in every frame (else at ``target_x_m``).
        target_x_m: the target's x when not following [m].
        fov_deg: vertical field of view [deg].
    """

    distance_m: float = 2.1
    yaw_deg: float = 35.0
    pitch_deg: float = -12.0
    target_height_m: float = 0.40
    target_y_m: float = 0.0
    follow_x: bool = True
    target_x_m: float = 0.0
    fov_deg: float = 30.0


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
# Rendering
# --------------------------------------------------------------------------------------------


def frame_indices(
    traces: Mapping[str, np.ndarray], n_frames: int, times: Sequence[float] | None = None
) -> np.ndarray:
    """Indices of the trace samples nearest to ``times`` (default: ``n_frames`` evenly spread
    over the whole trace, first and last sample included)."""
    t = np.asarray(traces["t"], dtype=float)
    if t.size == 0:
        raise UsageError("the traces are empty: nothing to render")
    if times is None:
        if n_frames < 1:
            raise UsageError(f"n_frames must be >= 1, got {n_frames}")
        times = np.linspace(t[0], t[-1], n_frames)
    times = np.clip(np.asarray(times, dtype=float), t[0], t[-1])
    idx = np.clip(np.searchsorted(t, times), 0, t.size - 1)
    prev = np.clip(idx - 1, 0, t.size - 1)
    closer = np.abs(t[prev] - times) <= np.abs(t[idx] - times)
    return np.where(closer, prev, idx)


def add_ground(pb, cid: int, x_range: tuple[float, float]) -> None:
    """A visual-only floor (top face at z = 0) with lines every 0.1 m across x."""
    half = 12.0
    floor = pb.createVisualShape(
        pb.GEOM_BOX, halfExtents=[half, half, 0.005], rgbaColor=_GROUND_RGBA, physicsClientId=cid
    )
    pb.createMultiBody(0, -1, floor, basePosition=[0.0, 0.0, -0.005], physicsClientId=cid)
    # Each line is cut into short pieces: TinyRenderer rasterises a triangle over its screen
    # bounding box, and a long line seen obliquely covers the whole image (~3 ms per line);
    # short pieces cost next to nothing.
    lo = math.floor(x_range[0] / _LINE_SPACING_M) - 10
    hi = math.ceil(x_range[1] / _LINE_SPACING_M) + 15
    piece = 0.2  # [m]
    ys = np.arange(-0.7, 0.71, piece)
    for k in range(lo, hi + 1):  # one body per line (a visual shape array holds ≤ 16 shapes)
        lines = pb.createVisualShapeArray(
            shapeTypes=[pb.GEOM_BOX] * len(ys),
            halfExtents=[[0.004, piece / 2, 0.001]] * len(ys),
            visualFramePositions=[[k * _LINE_SPACING_M, float(y), 0.001] for y in ys],
            physicsClientId=cid,
        )
        body = pb.createMultiBody(0, -1, lines, physicsClientId=cid)
        pb.changeVisualShape(body, -1, rgbaColor=_LINE_RGBA, physicsClientId=cid)


def render_frames(
    traces: Mapping[str, np.ndarray],
    n_frames: int = 6,
    width: int = 320,
    height: int = 400,
    camera: Camera | None = None,
    *,
    times: Sequence[float] | None = None,
    camera_staff: bool = False,
) -> list[np.ndarray]:
    """Render the robot at ``n_frames`` instants of a simulated trial.

    Args:
        traces: ``TrialResult.traces`` (needs ``t``, ``base_pos``, ``base_quat``, ``q``).
        n_frames: frames evenly spread over the trace (ignored when ``times`` is given).
        width, height: image size [px].
        camera: the view (default :class:`Camera()`).
        times: trace times of the frames [s] (the nearest samples are used).
        camera_staff: render the model with the Xtion staff (as simulated).

    Returns:
        One (height, width, 3) uint8 RGB image per frame.
    """
    from scipy.spatial.transform import Rotation

    from comanwalk.sim._pybullet import pb
    from comanwalk.sim.world import World

    for key in ("t", "base_pos", "base_quat", "q"):
        if key not in traces:
            raise UsageError(f"the traces lack {key!r} (simulate with traces=True)")
    if int(width) < 16 or int(height) < 16:
        raise UsageError(f"image size {width}x{height} is too small (min 16x16)")
    camera = Camera() if camera is None else camera
    idx = frame_indices(traces, n_frames, times)
    base_pos = np.asarray(traces["base_pos"], dtype=float)
    base_quat = np.asarray(traces["base_quat"], dtype=float)
    q = np.asarray(traces["q"], dtype=float)
    x = base_pos[idx, 0]
    x = x[np.isfinite(x)]
    x_range = (float(x.min()), float(x.max())) if x.size else (0.0, 0.0)

    world = World(camera_staff)
    try:
        cid = world.cid
        world.rebuild(0.001)  # the timestep is irrelevant: nothing is stepped
        add_ground(pb, cid, x_range)
        proj = pb.computeProjectionMatrixFOV(
            camera.fov_deg, width / height, 0.05, 30.0, physicsClientId=cid
        )
        frames = []
        for k in idx:
            if not (np.isfinite(base_pos[k]).all() and np.isfinite(q[k]).all()):
                raise UsageError(f"the state at t = {traces['t'][k]:.3f} s is not finite")
            rot = Rotation.from_quat(base_quat[k]).as_matrix()
            world.set_state(base_pos[k], rot, q[k])
            tx = float(base_pos[k, 0]) if camera.follow_x else camera.target_x_m
            view = pb.computeViewMatrixFromYawPitchRoll(
                [tx, camera.target_y_m, camera.target_height_m],
                camera.distance_m,
                camera.yaw_deg,
                camera.pitch_deg,
                0.0,
                2,
                physicsClientId=cid,
            )
            img = pb.getCameraImage(
                int(width),
                int(height),
                view,
                proj,
                renderer=pb.ER_TINY_RENDERER,
                physicsClientId=cid,
            )
            rgba = np.reshape(np.asarray(img[2], dtype=np.uint8), (int(height), int(width), 4))
            frames.append(np.ascontiguousarray(rgba[:, :, :3]))
    finally:
        world.close()
    return frames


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
    import matplotlib.pyplot as plt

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
    with plt.rc_context({**kit.STYLE, "axes.grid": False, "savefig.bbox": None}):
        fig = plt.figure(figsize=(fig_w, fig_h))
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
        plt.close(fig)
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


def _read_run(run_dir: Path):
    """(configuration, trials table) of a run directory."""
    import pandas as pd

    from comanwalk import config as cfgmod

    plots.check_run_dir(run_dir)
    meta = plots.read_run_json(run_dir)
    if not meta:
        raise UsageError(f"{run_dir} has no run.json: the run's configuration is unknown")
    try:
        cfg = cfgmod.from_dict(_config_of(meta))
    except cfgmod.ConfigError as exc:
        raise UsageError(f"{run_dir / 'run.json'}: {exc}") from None
    df = plots.read_table(run_dir)
    if len(df) == 0:
        raise UsageError(f"{run_dir} has no trials yet")
    for col in ("step_size_m", "lateral_sway_m"):
        if col not in df.columns:
            raise UsageError(f"{run_dir / 'trials.parquet'} lacks the column {col}")
    if "trial" not in df.columns:
        df = df.assign(trial=np.arange(1, len(df) + 1))
    df = df.assign(trial=pd.to_numeric(df["trial"], errors="coerce"))
    return cfg, df


def _config_of(meta: dict) -> dict:
    """The configuration in run.json: its ``config`` object (what the store writes), or else
    the top-level sections that name a part of :class:`comanwalk.config.Config`."""
    if isinstance(meta.get("config"), dict):
        return meta["config"]
    from comanwalk.config import Config

    names = set(Config.__dataclass_fields__)
    return {k: v for k, v in meta.items() if k in names}


def _row_dict(row) -> dict:
    out = {}
    for k, v in row.items():
        if hasattr(v, "item"):
            v = v.item()
        if v is not None and not isinstance(v, str | bool | int | float):
            v = None if str(v) in ("<NA>", "NaT") else v
        out[k] = v
    return out


def _row_extra(logged: dict, cfg) -> dict[str, float]:
    from comanwalk.runs.trial import row_extra

    try:
        return row_extra(logged, cfg)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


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

    if int(frames) < 1:
        raise UsageError(f"frames must be >= 1, got {frames}")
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
        frames: frames of the strip, spread over the walk.
        gif: also write an animated GIF of the whole trial at ``fps`` (real time).
        out_dir: where to write (default: the run directory).
        width, height, camera: the renders (the GIF's are 3/4 of that size).

    Returns:
        The :class:`SnapshotResult` (``snapshots_trialNNN.png``, ``walk_trialNNN.gif``).

    Raises:
        UsageError: missing or empty run directory, no run.json or trials, an unknown trial,
            an infeasible or unsimulated trial.
    """
    import pandas as pd

    run_dir = Path(run_dir)
    try:
        cfg, df = _read_run(run_dir)
    except UsageError as exc:
        raise UsageError(str(exc)) from None
    if trial is None:
        if "reward" not in df.columns:
            raise UsageError("trials.parquet has no reward column: give the trial number")
        rewards = pd.to_numeric(df["reward"], errors="coerce")
        if not rewards.notna().any():
            raise UsageError("no trial has a reward: give the trial number")
        ordered = df.assign(_r=rewards).sort_values(["_r", "trial"], ascending=[False, True])
        row = ordered.iloc[0]
        heading_kind = "best"
    else:
        hits = df[df["trial"] == int(trial)]
        if hits.empty:
            lo, hi = int(df["trial"].min()), int(df["trial"].max())
            raise UsageError(f"trial {trial} is not in {run_dir} (trials {lo}..{hi})")
        row = hits.iloc[0]
        heading_kind = ""
    logged = _row_dict(row.drop(labels=["_r"], errors="ignore"))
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
        out_dir=run_dir if out_dir is None else Path(out_dir),
        stem=f"trial{number:03d}",
        heading=heading,
        width=width,
        height=height,
        camera=camera,
        fps=fps,
        seed=seed,
        extra=_row_extra(logged, cfg),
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
        UsageError: parameters outside the gait box, an infeasible gait.
    """
    from comanwalk.config import Config
    from comanwalk.gait.planner import check_parameters

    cfg = Config() if cfg is None else cfg
    try:
        check_parameters(step, sway, speed, cfg.gait)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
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
