"""Watch a trial in PyBullet's GUI, in real time (``comanwalk simulate … --gui``, and
``comanwalk simulate --run DIR --trial N --gui`` for a logged trial: :func:`replay_logged`).

The trial is simulated first, headless, exactly as every other command simulates it
(:func:`comanwalk.sim.world.simulate`, with traces; a logged trial through
:func:`comanwalk.figures.snapshots.simulate_logged`, with its run's stored configuration):
the GUI never changes the physics or the result. The recorded motion (Waist pose and joint
angles, ``traces``) is then replayed in a GUI client of its own, paced by the wall clock so
that one simulated second lasts one second, with the camera following the robot over a
visual-only floor (the simulator's contact is its own, :mod:`comanwalk.sim.world`). After the
replay the last pose stays on screen until the window is closed (or Ctrl-C).

PyBullet's GUI needs a display: on Linux (and other X11 systems) an X display named by
``DISPLAY`` that can be opened. PyBullet itself ends the whole process (exit status 1, with a
message of its own) when it cannot reach the X server, so :func:`gui_available` opens the
display first through libX11 (and closes it again): a headless machine gets one clear
message (:class:`NoDisplay`) instead.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from comanwalk.errors import NoDisplay, UsageError

__all__ = [
    "NO_DISPLAY_MESSAGE",
    "NoDisplay",
    "gui_available",
    "replay",
    "replay_logged",
    "require_display",
    "run_gui",
]

NO_DISPLAY_MESSAGE = (
    "no display: --gui needs an X display (DISPLAY is not set); "
    "run without --gui or use comanwalk snapshots"
)
_FPS = 60.0  # replay frames per second of wall time


def _x_display_opens(name: str) -> bool:
    """Whether libX11 can open the X display ``name`` (it is closed again at once)."""
    lib = ctypes.util.find_library("X11")
    if lib is None:
        return False
    try:
        x11 = ctypes.CDLL(lib)
    except OSError:
        return False
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    handle = x11.XOpenDisplay(name.encode())
    if not handle:
        return False
    x11.XCloseDisplay(handle)
    return True


def _display_problem() -> str | None:
    """Why PyBullet's GUI cannot be opened here, or ``None`` if it can."""
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        return None
    name = os.environ.get("DISPLAY")
    if not name:
        return NO_DISPLAY_MESSAGE
    if not _x_display_opens(name):
        return (
            f"no display: the X display {name!r} (DISPLAY) cannot be opened (no X server "
            "there, or no libX11); run without --gui or use comanwalk snapshots"
        )
    return None


def gui_available() -> bool:
    """Whether PyBullet's GUI can be opened: on macOS and Windows always; elsewhere (Linux,
    X11) only when ``DISPLAY`` names an X display that libX11 can open."""
    return _display_problem() is None


def require_display() -> None:
    """Raise :class:`NoDisplay` (saying why) unless :func:`gui_available`."""
    problem = _display_problem()
    if problem is not None:
        raise NoDisplay(problem)


def _connect(camera_staff: bool, gui: bool):
    """A :class:`comanwalk.sim.world.World` whose client is a GUI client (or its own DIRECT
    client when ``gui`` is false)."""
    from comanwalk.sim._pybullet import pb
    from comanwalk.sim.world import World

    world = World(camera_staff, visual=True)  # opens a DIRECT client: swap it for a GUI one
    if not gui:
        return world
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
    gui: bool = True,
) -> np.ndarray:
    """Replay a simulated trial's recorded motion in PyBullet's GUI.

    Args:
        traces: ``TrialResult.traces`` (``t`` [s], ``base_pos``, ``base_quat``: the Waist
            link-frame pose in the world frame, ``q``: joint angles [rad]).
        camera_staff: show the model with the Xtion staff (as simulated).
        speed: replay speed, 1 = real time.
        hold: keep the window open on the last pose until it is closed.
        gui: ``False`` plays the same poses, paced the same way, in a DIRECT client with no
            window and no display check (no hold): how the tests run the loop headless.

    Returns:
        The indices of the finite trace samples shown, in order (the first and the last
        always among them).

    Raises:
        NoDisplay: no display, or PyBullet could not open its GUI.
        UsageError: ``speed`` not > 0, traces without a finite state.
    """
    from scipy.spatial.transform import Rotation

    from comanwalk.figures.render import Camera, add_ground
    from comanwalk.sim._pybullet import pb

    if gui:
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
    world = _connect(camera_staff, gui)
    cid = world.cid
    cam = Camera()
    shown: list[int] = []
    try:
        world.rebuild(0.001)  # nothing is stepped: the poses are set
        pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=cid)
        add_ground(pb, cid, (float(base_pos[:, 0].min()), float(base_pos[:, 0].max())))
        start = time.perf_counter()
        k = 0
        while k < t.size and pb.isConnected(cid):
            rot = Rotation.from_quat(base_quat[k]).as_matrix()
            world.set_state(base_pos[k], rot, q[k])
            shown.append(k)
            pb.resetDebugVisualizerCamera(
                cam.distance_m,
                cam.yaw_deg,
                cam.pitch_deg,
                cam.target(base_pos[k, 0]),
                physicsClientId=cid,
            )
            # The next frame shows the sample due 1/_FPS of wall time from now, at its time.
            due = t[0] + (time.perf_counter() - start + 1.0 / _FPS) * speed
            if k == t.size - 1:
                break
            k = min(max(k + 1, int(np.searchsorted(t, due))), t.size - 1)  # last pose shown
            time.sleep(max(0.0, (t[k] - t[0]) / speed - (time.perf_counter() - start)))
        while gui and hold and pb.isConnected(cid):
            time.sleep(0.05)
    except pb.error:  # the window was closed mid-call
        pass
    except KeyboardInterrupt:
        pass
    finally:
        if pb.isConnected(cid):
            pb.disconnect(cid)
    return np.flatnonzero(ok)[shown]


def replay_logged(
    run_dir: str | Path, trial: int, *, speed: float = 1.0, hold: bool = True, gui: bool = True
):
    """Re-simulate a logged trial with its run's stored configuration and replay it.

    The display is checked before anything is simulated; the trial is simulated by
    :func:`comanwalk.figures.snapshots.simulate_logged` (headless, as the run logged it) and
    its traces are shown by :func:`replay`.

    Args:
        run_dir: the run directory; trial: the trial number.
        speed, hold, gui: see :func:`replay`.

    Returns:
        The :class:`comanwalk.figures.snapshots.LoggedTrial` that was shown.

    Raises:
        NoDisplay: no display (checked first).
        StoreError, UsageError: as :func:`comanwalk.figures.snapshots.simulate_logged`.
    """
    from comanwalk.figures.snapshots import simulate_logged

    if gui:
        require_display()
    logged = simulate_logged(run_dir, trial)
    replay(logged.traces, logged.config.sim.camera_staff, speed=speed, hold=hold, gui=gui)
    return logged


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
