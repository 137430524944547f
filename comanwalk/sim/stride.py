r"""The whole state of a simulated trial at one physics step, and the coordinates of the
stride map (``comanwalk stride``; docs/beyond_the_paper.md "Steady gaits").

A trial's state at the start of physics step k is everything the next steps depend on:

* the multibody: the base CoM frame's position and orientation, its linear and angular
  velocity (world frame), the 15 joint angles and rates;
* the actuators of eq. (1): the motor positions and rates (``SeriesElasticActuators.s``),
  the servo's integrators and the windings' currents (voltage drive);
* the ground of eqs. (2)-(3): the stick point (anchor) of every sole corner in contact.

:class:`FullState` holds it; :meth:`comanwalk.sim.world.World.run_probe` captures it at
chosen steps of a trial and starts a trial from one (the reference loop, which the
compiled loop reproduces bit for bit). Nothing else carries over a step: contact forces,
applied torques and the engine's external forces are recomputed or cleared every step
(``tests/sim/test_stride.py`` checks that a restored state continues the trial it was
captured from).

Stride-map coordinates
    Flat, uniform ground and joint-space servos make the dynamics the same after any
    horizontal translation and any rotation about the vertical (yaw): x, y and the yaw ψ are
    neutral directions, whose multipliers are exactly 1 and say nothing about stability. The
    map is therefore taken on the quotient: :func:`reduce` writes a state in coordinates
    that do not change under those motions — the base height, roll and pitch
    (R = R_z(ψ) R_y(pitch) R_x(roll)), the base velocities in the heading frame R_z(ψ), the
    joints and motors as they are, and each anchored corner's stick point relative to the
    base, in the heading frame — and :func:`lift` places such coordinates back at a given
    x, y, ψ. The integrators are left out when the servo has none (K_i = 0: they stay 0), and
    the currents when the drive is an ideal torque source.

Every function here is plain numpy (elementwise, the same bits on every CPU).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from comanwalk.robot import model

__all__ = [
    "FullState",
    "Probe",
    "Layout",
    "SCALES",
    "heading",
    "layout",
    "lift",
    "reduce",
]

N = model.N_JOINTS


@dataclass
class FullState:
    """A trial's state at the start of physics step ``k`` (module docstring).

    Attributes:
        k: the step it precedes.
        base_pos: (3,) base CoM frame position [m], world frame.
        base_orn: (4,) its orientation, quaternion (x, y, z, w), world frame.
        base_vel: (3,) linear velocity of the base CoM [m/s], world frame.
        base_omega: (3,) angular velocity of the base [rad/s], world frame.
        q: (15,) joint angles [rad]; dq: (15,) joint rates [rad/s].
        motor: (30,) motor positions [rad] then rates [rad/s] (joint side).
        integral: (15,) the servo's integrators [rad·s].
        current: (15,) winding currents [A].
        anchors: 8 stick points (x, y) [m], world frame, or None for a corner out of
            contact (left foot's 4 corners, then the right's).
    """

    k: int
    base_pos: np.ndarray
    base_orn: np.ndarray
    base_vel: np.ndarray
    base_omega: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    motor: np.ndarray
    integral: np.ndarray
    current: np.ndarray
    anchors: tuple

    def copy(self) -> FullState:
        return FullState(
            self.k,
            *(np.array(a, dtype=float) for a in (
                self.base_pos, self.base_orn, self.base_vel, self.base_omega,
                self.q, self.dq, self.motor, self.integral, self.current,
            )),
            tuple(None if a is None else (float(a[0]), float(a[1])) for a in self.anchors),
        )  # fmt: skip

    _ARRAYS = (
        "base_pos", "base_orn", "base_vel", "base_omega", "q", "dq", "motor", "integral", "current",
    )  # fmt: skip

    def to_dict(self) -> dict:
        """Plain values (lists, None), e.g. for a farm record or JSON."""
        out: dict = {"k": int(self.k)}
        out.update({a: [float(v) for v in getattr(self, a)] for a in self._ARRAYS})
        out["anchors"] = [None if a is None else [float(a[0]), float(a[1])] for a in self.anchors]
        return out

    @classmethod
    def from_dict(cls, d: dict) -> FullState:
        return cls(
            int(d["k"]),
            *(np.array(d[a], dtype=float) for a in cls._ARRAYS),
            tuple(None if a is None else (float(a[0]), float(a[1])) for a in d["anchors"]),
        )

    @property
    def contact(self) -> tuple[bool, ...]:
        """Which of the 8 sole corners are in contact (hold an anchor)."""
        return tuple(a is not None for a in self.anchors)


@dataclass
class Probe:
    """What :meth:`comanwalk.sim.world.World.run_probe` does with a trial.

    Attributes:
        capture: steps at whose start the state is captured (into ``states``).
        start: the state to start from (None: the trial's own start at step 0).
        stop: the step at whose start the run ends (after capturing it if asked); None:
            the trial's end.
        states: filled by the run: step → :class:`FullState`.
    """

    capture: frozenset = frozenset()
    start: FullState | None = None
    stop: int | None = None
    states: dict = field(default_factory=dict)


# -- orientation helpers (quaternion x, y, z, w) ----------------------------------------
def _quat_rpy(qt) -> tuple[float, float, float]:
    """Roll, pitch, yaw of R = R_z(yaw) R_y(pitch) R_x(roll) [rad]."""
    x, y, z, w = (float(v) for v in qt)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(max(-1.0, min(1.0, s)))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def _rpy_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ])  # fmt: skip


def _yaw_rotate(v, yaw: float) -> np.ndarray:
    """``v`` (…, 2 or 3) rotated by ``yaw`` about z."""
    v = np.array(v, dtype=float)
    c, s = math.cos(yaw), math.sin(yaw)
    x, y = v[..., 0].copy(), v[..., 1].copy()
    v[..., 0] = c * x - s * y
    v[..., 1] = s * x + c * y
    return v


# -- the map's coordinates --------------------------------------------------------------
@dataclass(frozen=True)
class Layout:
    """The stride map's coordinates for one servo, drive and contact set.

    Attributes:
        names: one name per coordinate (e.g. ``"q[LKneeSag]"``, ``"anchor[L0].x"``).
        scales: one natural size per coordinate, in its unit (1 mm, 1 mrad, 1 cm/s …): the
            finite-difference steps are multiples of it, and distances between states are
            taken in these units.
        integral, current: whether the integrators / currents are coordinates.
        contact: the anchored corners (the contact set the coordinates assume), or None
            for coordinates without the stick points.
    """

    names: tuple[str, ...]
    scales: np.ndarray
    integral: bool
    current: bool
    contact: tuple[bool, ...] | None

    @property
    def size(self) -> int:
        return len(self.names)


#: Natural sizes of the coordinate groups (:class:`Layout` ``scales``), SI units.
SCALES = {
    "height": 1e-3,  # m
    "angle": 1e-3,  # rad
    "velocity": 1e-2,  # m/s
    "rate": 1e-2,  # rad/s
    "integral": 1e-5,  # rad·s
    "current": 1e-2,  # A
    "anchor": 1e-4,  # m
}


def layout(state: FullState, integral: bool, current: bool, anchors: bool = True) -> Layout:
    """The coordinates of states with ``state``'s contact set; ``integral`` / ``current``:
    whether the servo integrates (K_i > 0) and the drive has windings (voltage drive);
    ``anchors`` False leaves out the stick points (``contact`` None: coordinates that any
    contact set has, for distances between samples of a walk)."""
    names: list[str] = ["base.z", "base.roll", "base.pitch"]
    scales: list[float] = [SCALES["height"], SCALES["angle"], SCALES["angle"]]
    names += [f"base.v{a}" for a in "xyz"] + [f"base.w{a}" for a in "xyz"]
    scales += [SCALES["velocity"]] * 3 + [SCALES["rate"]] * 3
    joints = model.JOINT_NAMES
    names += [f"q[{j}]" for j in joints] + [f"dq[{j}]" for j in joints]
    scales += [SCALES["angle"]] * N + [SCALES["rate"]] * N
    names += [f"qm[{j}]" for j in joints] + [f"dqm[{j}]" for j in joints]
    scales += [SCALES["angle"]] * N + [SCALES["rate"]] * N
    if integral:
        names += [f"z[{j}]" for j in joints]
        scales += [SCALES["integral"]] * N
    if current:
        names += [f"i[{j}]" for j in joints]
        scales += [SCALES["current"]] * N
    for ci, on in enumerate(state.contact if anchors else ()):
        if on:
            corner = f"{'LR'[ci // 4]}{ci % 4}"
            names += [f"anchor[{corner}].x", f"anchor[{corner}].y"]
            scales += [SCALES["anchor"]] * 2
    contact = state.contact if anchors else None
    return Layout(tuple(names), np.array(scales), integral, current, contact)


def heading(state: FullState) -> tuple[float, float, float]:
    """The neutral coordinates of a state: base x, y [m] and yaw [rad], world frame."""
    return float(state.base_pos[0]), float(state.base_pos[1]), _quat_rpy(state.base_orn)[2]


def reduce(state: FullState, lay: Layout) -> np.ndarray:
    """``state`` in the map's coordinates ``lay`` (module docstring).

    Raises:
        ValueError: the state's contact set is not the layout's (the map crossed a contact
            event, and its image has other coordinates).
    """
    if lay.contact is not None and state.contact != lay.contact:
        raise ValueError("the state's contact set differs from the layout's")
    x, y, yaw = heading(state)
    roll, pitch, _ = _quat_rpy(state.base_orn)
    parts = [
        [state.base_pos[2], roll, pitch],
        _yaw_rotate(state.base_vel, -yaw),
        _yaw_rotate(state.base_omega, -yaw),
        state.q,
        state.dq,
        state.motor,
    ]
    if lay.integral:
        parts.append(state.integral)
    if lay.current:
        parts.append(state.current)
    for a in state.anchors if lay.contact is not None else ():
        if a is not None:
            parts.append(_yaw_rotate([a[0] - x, a[1] - y], -yaw))
    return np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts])


def lift(z: np.ndarray, like: FullState, lay: Layout) -> FullState:
    """The full state with coordinates ``z`` at ``like``'s x, y and yaw (and step; ``like``'s
    integrators or currents where they are not coordinates)."""
    z = np.asarray(z, dtype=float)
    if z.shape != (lay.size,):
        raise ValueError(f"expected {lay.size} coordinates, got shape {z.shape}")
    x, y, yaw = heading(like)
    out = like.copy()
    out.base_pos = np.array([x, y, z[0]])
    out.base_orn = _rpy_quat(z[1], z[2], yaw)
    out.base_vel = _yaw_rotate(z[3:6], yaw)
    out.base_omega = _yaw_rotate(z[6:9], yaw)
    i = 9
    out.q, i = z[i : i + N].copy(), i + N
    out.dq, i = z[i : i + N].copy(), i + N
    out.motor, i = z[i : i + 2 * N].copy(), i + 2 * N
    if lay.integral:
        out.integral, i = z[i : i + N].copy(), i + N
    if lay.current:
        out.current, i = z[i : i + N].copy(), i + N
    if lay.contact is None:
        raise ValueError("lift needs a layout with the stick points")
    anchors = []
    for on in lay.contact:
        if on:
            ax, ay = _yaw_rotate(z[i : i + 2], yaw)
            anchors.append((float(ax + x), float(ay + y)))
            i += 2
        else:
            anchors.append(None)
    out.anchors = tuple(anchors)
    return out
