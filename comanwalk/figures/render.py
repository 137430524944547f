"""Headless renders of a simulated trial's recorded motion (for paper Fig. 6 and the GUI
replay).

Rendering uses PyBullet's software TinyRenderer (``getCameraImage(...,
renderer=ER_TINY_RENDERER)``) in a private DIRECT client of its own (a
:class:`comanwalk.sim.world.World`, closed afterwards): no display, no OpenGL. Each frame
places the robot in the recorded pose (``traces["base_pos"]``, ``traces["base_quat"]``: the
Waist link-frame pose in the world frame; ``traces["q"]``: the 15 joint angles) and draws it
on a visual-only ground plane (no collision shape; the simulator's contact is its own, see
:mod:`comanwalk.sim.world`) with a line every 0.1 m across the walking direction, so the
progress of the feet can be read off the strip. The camera looks from the robot's
front-right side; it either stays put in the world frame (``"fixed"``, placed by
:func:`fixed_camera` so that the whole trial is in view and the robot crosses the picture as
it walks) or keeps the Waist's x at the centre of every frame (``"follow"``). See
:class:`Camera` and :func:`resolve_camera`. The simulator is imported when a frame is
rendered, not with this module.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from comanwalk.errors import UsageError

__all__ = [
    "CAMERA_MODES",
    "Camera",
    "add_ground",
    "check_camera",
    "fixed_camera",
    "frame_indices",
    "render_frames",
    "resolve_camera",
    "view_targets",
]

#: The camera modes of :func:`resolve_camera` (and ``comanwalk snapshots --camera``).
CAMERA_MODES = ("fixed", "follow")

_GROUND_RGBA = (0.86, 0.86, 0.83, 1.0)
_LINE_RGBA = (0.58, 0.58, 0.56, 1.0)
_LINE_SPACING_M = 0.1
#: Room kept around the Waist's path by a fixed camera, in the picture's plane [m]: half the
#: robot's width with its feet apart, and some air.
_FIXED_MARGIN_M = 0.3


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

    def target(self, base_x_m: float) -> list[float]:
        """The point looked at, in the world frame [m], when the Waist is at x = ``base_x_m``."""
        x = float(base_x_m) if self.follow_x else float(self.target_x_m)
        return [x, float(self.target_y_m), float(self.target_height_m)]


def _finite_x_range(traces: Mapping[str, np.ndarray]) -> tuple[float, float]:
    x = np.asarray(traces["base_pos"], dtype=float)[:, 0]
    x = x[np.isfinite(x)]
    return (float(x.min()), float(x.max())) if x.size else (0.0, 0.0)


def fixed_camera(
    x_range_m: tuple[float, float], aspect: float, base: Camera | None = None
) -> Camera:
    """A camera fixed in the world frame that keeps a walk along x in view.

    The target is the middle of ``x_range_m`` (the Waist's x over the trial [m]); the view
    keeps ``base``'s yaw, pitch and field of view, and its distance is lengthened (never
    shortened) until the path, seen at the yaw's angle and widened by a margin for the
    robot's own width, fits across a picture of ``aspect`` = width / height.
    """
    base = Camera() if base is None else base
    if not (math.isfinite(aspect) and aspect > 0):
        raise UsageError(f"aspect must be > 0, got {aspect}")
    lo, hi = (float(v) for v in x_range_m)
    half = max(0.0, hi - lo) / 2.0
    yaw = math.radians(base.yaw_deg)
    # Half the horizontal field at distance d is d·aspect·tan(fov/2); the end of the path
    # nearer the camera is up to |sin yaw|·half closer, so it needs that much more distance.
    tan_half = aspect * math.tan(math.radians(base.fov_deg) / 2.0)
    across = abs(math.cos(yaw)) * half + _FIXED_MARGIN_M
    distance = max(base.distance_m, across / tan_half + abs(math.sin(yaw)) * half)
    return dataclasses.replace(
        base, distance_m=distance, follow_x=False, target_x_m=(lo + hi) / 2.0
    )


def check_camera(camera: Camera | str | None) -> None:
    """Raise :class:`UsageError` unless ``camera`` is a :class:`Camera`, ``None`` or a name in
    :data:`CAMERA_MODES`."""
    if camera is not None and not isinstance(camera, Camera) and camera not in CAMERA_MODES:
        raise UsageError(f"camera must be one of {', '.join(CAMERA_MODES)}; got {camera!r}")


def resolve_camera(
    camera: Camera | str | None, traces: Mapping[str, np.ndarray], width: int, height: int
) -> Camera:
    """The :class:`Camera` of ``camera``: itself if it is one; ``"follow"`` (or ``None``) is
    :class:`Camera()` (the Waist's x at the centre of each frame); ``"fixed"`` is
    :func:`fixed_camera` over the Waist's x range in the whole of ``traces``, so every
    render of one trial at one aspect (a strip, a video) shares one world-frame view.

    Raises:
        UsageError: a name that is not in :data:`CAMERA_MODES`.
    """
    check_camera(camera)
    if isinstance(camera, Camera):
        return camera
    if camera == "fixed":
        return fixed_camera(_finite_x_range(traces), int(width) / int(height))
    return Camera()


def view_targets(
    traces: Mapping[str, np.ndarray], idx: Sequence[int], camera: Camera
) -> np.ndarray:
    """(n, 3) points looked at in the frames of trace samples ``idx``, world frame [m]."""
    base_x = np.asarray(traces["base_pos"], dtype=float)[np.asarray(idx, dtype=int), 0]
    return np.array([camera.target(x) for x in base_x], dtype=float).reshape(-1, 3)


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
    ys = np.arange(-1.5, 1.51, piece)  # 16 pieces: as many as one visual shape array holds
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
    camera: Camera | str | None = "fixed",
    *,
    times: Sequence[float] | None = None,
    camera_staff: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> list[np.ndarray]:
    """Render the robot at ``n_frames`` instants of a simulated trial.

    Args:
        traces: ``TrialResult.traces`` (needs ``t``, ``base_pos``, ``base_quat``, ``q``).
        n_frames: frames evenly spread over the trace (ignored when ``times`` is given).
        width, height: image size [px].
        camera: the view: a :class:`Camera`, or ``"fixed"`` / ``"follow"`` (see
            :func:`resolve_camera`; ``None`` is ``"follow"``).
        times: trace times of the frames [s] (the nearest samples are used).
        camera_staff: render the model with the Xtion staff (as simulated).
        progress: called as ``progress(k, n)`` before frame k of n (1-based) is rendered.

    Returns:
        One (height, width, 3) uint8 RGB image per frame.

    Raises:
        UsageError: traces without the poses, an image under 16 × 16 px, an unknown camera,
            a frame whose state is not finite.
    """
    from scipy.spatial.transform import Rotation

    from comanwalk.sim._pybullet import pb
    from comanwalk.sim.world import World

    for key in ("t", "base_pos", "base_quat", "q"):
        if key not in traces:
            raise UsageError(f"the traces lack {key!r} (simulate with traces=True)")
    if int(width) < 16 or int(height) < 16:
        raise UsageError(f"image size {width}x{height} is too small (min 16x16)")
    camera = resolve_camera(camera, traces, width, height)
    idx = frame_indices(traces, n_frames, times)
    base_pos = np.asarray(traces["base_pos"], dtype=float)
    base_quat = np.asarray(traces["base_quat"], dtype=float)
    q = np.asarray(traces["q"], dtype=float)
    targets = view_targets(traces, idx, camera)
    x = np.concatenate([base_pos[idx, 0], targets[:, 0]])
    x = x[np.isfinite(x)]
    x_range = (float(x.min()), float(x.max())) if x.size else (0.0, 0.0)

    world = World(camera_staff, visual=True)
    try:
        cid = world.cid
        world.rebuild(0.001)  # the timestep is irrelevant: nothing is stepped
        add_ground(pb, cid, x_range)
        proj = pb.computeProjectionMatrixFOV(
            camera.fov_deg, width / height, 0.05, 30.0, physicsClientId=cid
        )
        frames = []
        for i, (k, target) in enumerate(zip(idx, targets, strict=True), start=1):
            if progress is not None:
                progress(i, len(idx))
            if not (np.isfinite(base_pos[k]).all() and np.isfinite(q[k]).all()):
                raise UsageError(f"the state at t = {traces['t'][k]:.3f} s is not finite")
            rot = Rotation.from_quat(base_quat[k]).as_matrix()
            world.set_state(base_pos[k], rot, q[k])
            view = pb.computeViewMatrixFromYawPitchRoll(
                target.tolist(),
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
