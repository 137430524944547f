"""Watch a trial in PyBullet's GUI, in real time (``comanwalk simulate … --gui``).

The trial is simulated first, headless, exactly as every other command simulates it
(:func:`comanwalk.sim.world.simulate`, with traces): the GUI never changes the physics or the
result. The recorded motion (Waist pose and joint angles, ``traces``) is then replayed in a
GUI client of its own, paced by the wall clock so that one simulated second lasts one second,
with the camera following the robot over a visual-only floor (the simulator's contact is its
own, :mod:`comanwalk.sim.world`). After the replay the last pose stays on screen until the window
is closed (or Ctrl-C).

PyBullet's GUI needs a display: on Linux (and other X11 systems) an X display named by
``DISPLAY``; :func:`gui_available` checks for it so that a headless machine gets a clear
message (:class:`NoDisplay`) instead of PyBullet's own failure.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Mapping

import numpy as np

from comanwalk.errors import NoDisplay, UsageError

__all__ = [
    "NO_DISPLAY_MESSAGE",
    "NoDisplay",
    "gui_available",
    "replay",
    "require_display",
    "run_gui",
]

NO_DISPLAY_MESSAGE = (
    "no display: --gui needs an X display (DISPLAY is not set); "
    "run without --gui or use comanwalk snapshots"
)
_FPS = 60.0  # replay frames per second of wall time


def gui_available() -> bool:
    """Whether PyBullet's GUI can be opened: on macOS and Windows always; elsewhere (Linux,
    X11) only when ``DISPLAY`` names an X display."""
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        return True
    return bool(os.environ.get("DISPLAY"))


def require_display() -> None:
    """Raise :class:`NoDisplay` unless :func:`gui_available`."""
    if not gui_available():
        raise NoDisplay(NO_DISPLAY_MESSAGE)


def _connect_gui(camera_staff: bool):
    """A :class:`comanwalk.sim.world.World` whose client is a GUI client."""
    from comanwalk.sim._pybullet import pb
    from comanwalk.sim.world import World

    world = World(camera_staff)  # opens a DIRECT client: swap it for a GUI one
    pb.disconnect(world.cid)
    world.cid = pb.connect(pb.GUI)
    if world.cid < 0:
        raise NoDisplay(
            f"PyBullet could not open its GUI on display {os.environ.get('DISPLAY', '?')!r}; "
            "run without --gui or use comanwalk snapshots"
        )
    return world


def replay(
    traces: Mapping[str, np.ndarray],
    camera_staff: bool = False,
    *,
    speed: float = 1.0,
    hold: bool = True,
) -> None:
    """Replay a simulated trial's recorded motion in PyBullet's GUI.

    Args:
        traces: ``TrialResult.traces`` (``t`` [s], ``base_pos``, ``base_quat``: the Waist
            link-frame pose in the world frame, ``q``: joint angles [rad]).
        camera_staff: show the model with the Xtion staff (as simulated).
        speed: replay speed, 1 = real time.
        hold: keep the window open on the last pose until it is closed.

    Raises:
        NoDisplay: no display, or PyBullet could not open its GUI.
        UsageError: ``speed`` not > 0, traces without a finite state.
    """
    from scipy.spatial.transform import Rotation

    from comanwalk.figures.render import Camera, add_ground
    from comanwalk.sim._pybullet import pb

    require_display()
    if not (math.isfinite(speed) and speed > 0):
        raise UsageError(f"speed must be > 0, got {speed}")
    t = np.asarray(traces["t"], dtype=float)
    base_pos = np.asarray(traces["base_pos"], dtype=float)
    base_quat = np.asarray(traces["base_quat"], dtype=float)
    q = np.asarray(traces["q"], dtype=float)
    ok = np.isfinite(base_pos).all(axis=1) & np.isfinite(base_quat).all(axis=1)
    ok &= np.isfinite(q).all(axis=1)
    if not ok.any():
        raise UsageError("the traces hold no finite state: nothing to replay")
    t, base_pos, base_quat, q = t[ok], base_pos[ok], base_quat[ok], q[ok]
    world = _connect_gui(camera_staff)
    cid = world.cid
    cam = Camera()
    try:
        world.rebuild(0.001)  # nothing is stepped: the poses are set
        pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=cid)
        add_ground(pb, cid, (float(base_pos[:, 0].min()), float(base_pos[:, 0].max())))
        start = time.perf_counter()
        k = 0
        while k < t.size and pb.isConnected(cid):
            rot = Rotation.from_quat(base_quat[k]).as_matrix()
            world.set_state(base_pos[k], rot, q[k])
            pb.resetDebugVisualizerCamera(
                cam.distance_m,
                cam.yaw_deg,
                cam.pitch_deg,
                [float(base_pos[k, 0]), cam.target_y_m, cam.target_height_m],
                physicsClientId=cid,
            )
            # The next frame shows the sample due 1/_FPS of wall time from now, at its time.
            due = t[0] + (time.perf_counter() - start + 1.0 / _FPS) * speed
            if k == t.size - 1:
                break
            k = min(max(k + 1, int(np.searchsorted(t, due))), t.size - 1)  # last pose shown
            time.sleep(max(0.0, (t[k] - t[0]) / speed - (time.perf_counter() - start)))
        while hold and pb.isConnected(cid):
            time.sleep(0.05)
    except pb.error:  # the window was closed mid-call
        pass
    except KeyboardInterrupt:
        pass
    finally:
        if pb.isConnected(cid):
            pb.disconnect(cid)


def run_gui(traj, sim_cfg=None, *, speed: float = 1.0, hold: bool = True):
    """Simulate a trajectory (headless, as any trial) and replay it in the GUI in real time.

    Args:
        traj: the :class:`comanwalk.gait.trajectory.JointTrajectory` (e.g.
            ``gait.plan(...).trajectory``).
        sim_cfg: the :class:`comanwalk.sim.config.SimConfig` (default ``SimConfig()``).
        speed, hold: see :func:`replay`.

    Returns:
        The :class:`comanwalk.outcome.result.TrialResult` of the simulation (with traces).

    Raises:
        NoDisplay: no display (checked before simulating).
    """
    from comanwalk.sim.config import SimConfig
    from comanwalk.sim.world import simulate

    require_display()
    sim_cfg = SimConfig() if sim_cfg is None else sim_cfg
    res = simulate(traj, sim_cfg, traces=True)
    if res.traces is not None and len(res.traces.get("t", ())):
        replay(res.traces, sim_cfg.camera_staff, speed=speed, hold=hold)
    return res
