r"""Walking pattern: footstep plan, ZMP reference, swing-foot paths, CoM by preview control.

Paper §3 (Dallali et al. 2012): the CoM trajectory is generated from a ZMP reference by the
preview control of the cart-table model (Kajita et al. 2003). This module is plain numpy
(elementwise arithmetic only, the same bits on every CPU: :mod:`comanwalk.exact`);
it knows nothing of the simulator or of the leg kinematics (``robot/ik.py`` and
``gait/planner.py`` consume a :class:`Pattern`).

Frames and units
    Every trajectory is in the world frame, x forward, y left, z up, in [m], [m/s], [m/s²], on
    the time grid ``t = k·dt_s`` [s]. At ``t = 0`` both ankles are at x = 0, y = ±foot_separation/2
    (left foot at +y); the mid-line is y = 0 and stays there (straight walking).

The CoM is planned by :mod:`comanwalk.gait.preview` (cart-table model, preview control).

Step timeline (:func:`make_pattern`), step period ``T = step_size_m / speed_mps``, double-support
fraction ``f``:

    ``start_hold_s`` standing (ZMP at the feet mid-point + offset) → step 1: weight shift onto
    the first stance foot (``max(f·T, min_transfer_s)``), single support ``(1 − f)·T`` while the
    first swing foot moves by L → steps k = 2..N: double support ``f·T`` (ZMP from the previous
    stance foot to the new one), single support ``(1 − f)·T`` (the other foot moves by 2L) →
    final shift ``max(f·T, min_transfer_s)`` to the mid-point of the (staggered) final feet →
    ``end_hold_s`` standing. Placements are at x = L, 2L, …, N·L, alternating feet; there is no
    closing step.

Achieved speed (definition shared with ``sim/measures.py``)
    ``planned_com_travel_m`` = final planned CoM x − initial CoM x ≈ (N − ½)·L for this plan (the
    CoM ends on the final feet mid-point + offset, to ≤ 0.1 mm after ``end_hold_s`` = 1 s) and
    ``travel_time_s = planned_com_travel_m / speed_mps`` ≈ (N − ½)·T. The achieved speed of a
    trial is the measured CoM (or pelvis) forward displacement between the start and the end of
    the pattern divided by ``travel_time_s``, so that a perfect tracker achieves exactly the
    desired speed V_d (independent of the hold and transfer durations).

ZMP interpolation (paper §3: "either linear or spline interpolation of a set of ZMP points")
    The ZMP points are the phase corners: constant on the stance foot during single support and
    at the feet mid-point while standing. ``"linear"`` joins them by straight lines;
    ``"spline"`` is the monotone piecewise-cubic Hermite interpolant (scipy's
    ``PchipInterpolator``) through the same corners. Because every double-support segment lies
    between two flat segments, PCHIP gives zero slope at both corners, i.e. exactly the cubic
    ``σ(s) = 3s² − 2s³`` of the phase progress ``s``: C¹, never overshooting the foot. It is
    evaluated in that closed form per phase (the tests check it equals ``PchipInterpolator``).

Swing-foot path
    Horizontal progress is the minimum-jerk quintic ``10τ³ − 15τ⁴ + 6τ⁵`` and the height the
    sextic bump ``64·h·τ³(1 − τ)³`` (apex h at τ = ½), τ ∈ [0, 1] the single-support progress:
    position, velocity and acceleration are zero at lift-off and at touch-down in all axes.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from comanwalk.errors import PatternError
from comanwalk.gait.preview import simulate_cart_table

__all__ = [
    "PHASE_DOUBLE_SUPPORT",
    "PHASE_LEFT_STANCE",
    "PHASE_RIGHT_STANCE",
    "Footstep",
    "Pattern",
    "PatternConfig",
    "PatternError",
    "make_pattern",
    "swing_profile",
]

PHASE_DOUBLE_SUPPORT = 0  #: both feet on the ground (also the start and end holds)
PHASE_LEFT_STANCE = 1  #: left foot stance, right foot swing
PHASE_RIGHT_STANCE = 2  #: right foot stance, left foot swing

_SIDES = ("left", "right")
_INTERPOLATIONS = ("linear", "spline")


# --------------------------------------------------------------------------------------------
# Footstep plan and ZMP reference
# --------------------------------------------------------------------------------------------


#: Upper and lower bounds of the pattern settings (a plan's arrays grow with their ratios:
#: a 1e-7 s sample period or a 1e300 s preview horizon would ask for gigabytes, not a gait).
#: Lower bounds of the settings that must be positive are checked as > 0 first.
_BOUNDS: dict[str, tuple[float, float]] = {
    "com_height_m": (0.05, 2.0),
    "dt_s": (1e-4, 0.05),
    "preview_time_s": (1e-4, 10.0),
    "q": (1e-12, 1e12),
    "r": (1e-15, 1e12),
    "gravity_mps2": (0.1, 100.0),
    "swing_height_m": (1e-4, 0.5),
    "foot_separation_m": (0.01, 1.0),
    "zmp_offset_x_m": (-0.5, 0.5),
    "start_hold_s": (0.0, 60.0),
    "min_transfer_s": (0.0, 60.0),
    "end_hold_s": (0.0, 60.0),
    "max_duration_s": (1.0, 3600.0),
}


@dataclass(frozen=True)
class PatternConfig:
    """Pattern-generator parameters (one frozen dataclass per layer; saved with each run).

    Attributes:
        com_height_m: cart-table CoM height z_c [m]; COMAN with bent knees (pelvis ≈ 0.48 m).
        dt_s: sampling period of the pattern and of the preview controller [s].
        preview_time_s: preview horizon [s] (Kajita's 1.6 s; at z_c = 0.51 m the last gain
            is Gd[319] ≈ 2e-3·Gd[0]).
        q: weight of the squared ZMP error [1/m²].
        r: weight of the squared jerk increment [s⁶/m²].
        gravity_mps2: g [m/s²].
        double_support_fraction: fraction f of the step period in double support, 0 < f < 1.
        swing_height_m: apex of the swing-foot path above the ground [m].
        foot_separation_m: lateral distance between the ankles [m] (COMAN hip width; footholds
            at ±foot_separation_m/2 about the mid-line).
        zmp_offset_x_m: ZMP reference ahead of the ankle [m] (sole spans x ∈ [−0.07, +0.13] m
            in the ankle frame: +0.03 m is the sole centre).
        start_hold_s: standing time before the first weight shift [s]. 1.0 s rather than
            0.5 s: the CoM starts at rest but the preview already sees the first shift, so a
            short hold makes the CoM jerk at t = 0. At z_c = 0.51 m, sway 0.05 m, the cart-table
            ZMP then leaves the reference by 3.8–4.9 cm (toward the swing foot) in the first
            samples with 0.5 s, by 3–6 mm with 1.0 s (Gd has decayed to 2.6 % of Gd[0]).
        min_transfer_s: lower bound on the first and the final weight shifts [s], so that very
            short step periods do not make the start and the stop violent.
        end_hold_s: standing time after the final weight shift [s] (lets the CoM settle on the
            final ZMP; 1 s leaves ≤ 0.1 mm and ≤ 0.5 mm/s at z_c = 0.51 m).
        interpolation: ``"linear"`` or ``"spline"`` (PCHIP) ZMP reference between the corners.
        first_swing: the foot that swings first, ``"left"`` or ``"right"``.
        max_duration_s: refuse plans longer than this [s] (guards against absurd periods).
    """

    com_height_m: float = 0.51  # [m]
    dt_s: float = 0.005  # [s]
    preview_time_s: float = 1.6  # [s]
    q: float = 1.0  # [1/m²]
    r: float = 1e-6  # [s⁶/m²]
    gravity_mps2: float = 9.81  # [m/s²]
    double_support_fraction: float = 0.35  # [-]
    swing_height_m: float = 0.03  # [m]
    foot_separation_m: float = 0.1452  # [m]
    zmp_offset_x_m: float = 0.03  # [m]
    start_hold_s: float = 1.0  # [s]
    min_transfer_s: float = 0.4  # [s]
    end_hold_s: float = 1.0  # [s]
    interpolation: Literal["linear", "spline"] = "linear"
    first_swing: Literal["left", "right"] = "left"
    max_duration_s: float = 600.0  # [s]

    def __post_init__(self) -> None:
        positive = (
            "com_height_m",
            "dt_s",
            "preview_time_s",
            "q",
            "r",
            "gravity_mps2",
            "swing_height_m",
            "foot_separation_m",
            "max_duration_s",
        )
        non_negative = ("start_hold_s", "min_transfer_s", "end_hold_s")
        for name in positive + non_negative + ("zmp_offset_x_m", "double_support_fraction"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise PatternError(f"PatternConfig.{name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise PatternError(f"PatternConfig.{name} must be finite, got {value!r}")
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise PatternError(f"PatternConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in non_negative:
            if getattr(self, name) < 0.0:
                raise PatternError(f"PatternConfig.{name} must be >= 0, got {getattr(self, name)}")
        for name, (lo, hi) in _BOUNDS.items():
            value = getattr(self, name)
            if not lo <= value <= hi:
                raise PatternError(
                    f"PatternConfig.{name} must be in [{lo:g}, {hi:g}], got {value!r}"
                )
        if not 0.0 < self.double_support_fraction < 1.0:
            raise PatternError(
                "PatternConfig.double_support_fraction must be in (0, 1), "
                f"got {self.double_support_fraction}"
            )
        if self.preview_time_s < self.dt_s:
            raise PatternError(
                f"PatternConfig.preview_time_s ({self.preview_time_s}) must be >= dt_s "
                f"({self.dt_s})"
            )
        if self.interpolation not in _INTERPOLATIONS:
            raise PatternError(
                f"PatternConfig.interpolation must be 'linear' or 'spline', "
                f"got {self.interpolation!r}"
            )
        if self.first_swing not in _SIDES:
            raise PatternError(
                f"PatternConfig.first_swing must be 'left' or 'right', got {self.first_swing!r}"
            )

    @property
    def n_preview(self) -> int:
        """Preview horizon in samples, ``round(preview_time_s / dt_s)``."""
        return max(1, round(self.preview_time_s / self.dt_s))


@dataclass(frozen=True)
class Footstep:
    """One planned foot placement (world frame).

    Attributes:
        index: step number, 1-based.
        side: the swing (placed) foot, ``"left"`` or ``"right"``.
        x_m, y_m: placement of the sole point under the ankle [m].
        from_x_m: where that foot lifts off [m].
        t_liftoff_s, t_touchdown_s: the swing interval (single support of this step) [s].
    """

    index: int
    side: str
    x_m: float
    y_m: float
    from_x_m: float
    t_liftoff_s: float
    t_touchdown_s: float


@dataclass(frozen=True, eq=False)
class Pattern:
    """A planned walk: trajectories on the grid ``t = k·dt`` in the world frame (x fwd, y left).

    Attributes:
        t: (K,) time [s].
        zmp_ref: (K, 2) ZMP reference (x, y) [m].
        com: (K, 3) planned CoM position [m] (z = com_height_m).
        com_vel: (K, 3) [m/s]; com_acc: (K, 3) [m/s²] (z components zero).
        zmp: (K, 2) cart-table ZMP of the planned CoM, ``com − zc/g·com_acc`` [m].
        left_foot, right_foot: (K, 3) sole point under each ankle [m]; z = 0 on the ground,
            z > 0 strictly inside its swing interval.
        left_load: (K,) quasi-static fraction of the weight on the left foot, in [0, 1]:
            1 / 0 in single support; in double support the projection of the ZMP reference on
            the segment between the two feet's single-support ZMP points (0.5 standing).
        phase: (K,) int, 0 double support, 1 left stance / right swing, 2 right stance /
            left swing (see ``PHASE_*``). A sample belongs to the phase ``[t0, t1)`` holding it.
        footholds: the planned placements in order (:class:`Footstep`).
        step_period_s: T = step_size_m / speed_mps [s], double support included.
        n_steps, step_size_m [m], sway_m [m], speed_mps [m/s]: the request.
        t_walk_start_s: start of step 1's weight shift [s].
        t_walk_end_s: end of the final weight shift [s].
        planned_com_travel_m: final planned CoM x − initial CoM x [m]; (n_steps − ½)·step_size_m
            (the final feet mid-point) up to the settling left after ``end_hold_s`` (≤ 0.1 mm).
        travel_time_s: planned_com_travel_m / speed_mps [s]: divide a measured CoM
            displacement by it to get the achieved speed.
        config: the :class:`PatternConfig` used.
    """

    t: np.ndarray
    zmp_ref: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    com_acc: np.ndarray
    zmp: np.ndarray
    left_foot: np.ndarray
    right_foot: np.ndarray
    left_load: np.ndarray
    phase: np.ndarray
    footholds: tuple[Footstep, ...]
    step_period_s: float
    n_steps: int
    step_size_m: float
    sway_m: float
    speed_mps: float
    t_walk_start_s: float
    t_walk_end_s: float
    planned_com_travel_m: float
    travel_time_s: float
    config: PatternConfig = field(default_factory=PatternConfig)

    @property
    def dt_s(self) -> float:
        """Sampling period [s]."""
        return self.config.dt_s

    @property
    def duration_s(self) -> float:
        """Time of the last sample [s]."""
        return float(self.t[-1])

    @property
    def swing_intervals(self) -> np.ndarray:
        """(n_steps, 2) ``[t_liftoff_s, t_touchdown_s]`` of each step's swing foot [s]."""
        return np.array([[f.t_liftoff_s, f.t_touchdown_s] for f in self.footholds])

    @property
    def swings(self) -> tuple[tuple[str, float, float], ...]:
        """``(side, t_liftoff_s, t_touchdown_s)`` of every swing, in order [s]."""
        return tuple((f.side, f.t_liftoff_s, f.t_touchdown_s) for f in self.footholds)

    @property
    def swing_sides(self) -> tuple[str, ...]:
        """The swing foot of each step, ``"left"`` or ``"right"``."""
        return tuple(f.side for f in self.footholds)

    @property
    def right_load(self) -> np.ndarray:
        """(K,) fraction of the weight on the right foot, ``1 − left_load``."""
        return 1.0 - self.left_load


def swing_profile(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Normalised swing path: horizontal progress and height over the swing progress τ.

    ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`` (minimum jerk) and ``h(τ) = 64·τ³(1 − τ)³`` (apex 1 at τ = ½);
    both have zero first and second derivatives at τ = 0 and τ = 1. τ is clipped to [0, 1].

    Returns:
        ``(s, ds/dτ, h, dh/dτ)``.
    """
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    # Powers as products: numpy's ``power`` loop is CPU-dispatched (comanwalk.exact).
    t2 = tau * tau
    t3 = t2 * tau
    om = 1.0 - tau
    om2 = om * om
    s = t3 * (10.0 - 15.0 * tau + 6.0 * t2)
    ds = 30.0 * t2 * om2
    h = 64.0 * t3 * (om2 * om)
    dh = 192.0 * t2 * om2 * (1.0 - 2.0 * tau)
    return s, ds, h, dh


def _blend(s: np.ndarray, interpolation: str) -> np.ndarray:
    """Progress σ(s) of the ZMP through a transfer: linear, or PCHIP between flat corners."""
    if interpolation == "linear":
        return s
    return s * s * (3.0 - 2.0 * s)


@dataclass(frozen=True)
class _Phase:
    t0: float
    t1: float
    code: int
    zmp0: tuple[float, float]
    zmp1: tuple[float, float]
    load0: float
    load1: float


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise PatternError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise PatternError(f"{name} must be finite, got {value!r}")
    return value


def _check_arguments(step_size_m, sway_m, speed_mps, n_steps) -> tuple[float, float, float, int]:
    """(L [m], sway [m], V [m/s], N) of :func:`make_pattern`'s arguments, checked."""
    L = _number("step_size_m", step_size_m)
    sway = _number("sway_m", sway_m)
    V = _number("speed_mps", speed_mps)
    if isinstance(n_steps, bool) or not isinstance(n_steps, numbers.Integral):
        raise PatternError(f"n_steps must be an integer >= 1, got {n_steps!r}")
    n = int(n_steps)
    if n < 1:
        raise PatternError(f"n_steps must be an integer >= 1, got {n}")
    if L <= 0.0:
        raise PatternError(f"step_size_m must be > 0, got {L}")
    if V <= 0.0:
        raise PatternError(f"speed_mps must be > 0, got {V}")
    if sway < 0.0:
        raise PatternError(f"sway_m must be >= 0, got {sway}")
    return L, sway, V, n


def _timing(L: float, V: float, n: int, cfg: PatternConfig) -> tuple[float, float, float, float]:
    """(step period T, double support, single support, first/last transfer) [s] of a walk,
    refused when a phase is shorter than one sample or the plan longer than allowed."""
    dt = cfg.dt_s
    f = cfg.double_support_fraction
    T = L / V
    t_ds, t_ss = f * T, (1.0 - f) * T
    t_transfer = max(t_ds, cfg.min_transfer_s)
    tiny = 1e-9 * dt
    for label, duration in (("double support", t_ds), ("single support", t_ss)):
        if duration < dt - tiny:
            raise PatternError(
                f"step period T = step_size_m / speed_mps = {L:g} / {V:g} = {T:.4g} s gives a "
                f"{label} phase of {duration:.4g} s, shorter than one sample "
                f"(dt_s = {dt:g} s): increase step_size_m or decrease speed_mps"
            )
    total = cfg.start_hold_s + 2.0 * t_transfer + t_ss + (n - 1) * T + cfg.end_hold_s
    if total > cfg.max_duration_s:
        raise PatternError(
            f"the plan would last {total:.4g} s > max_duration_s = {cfg.max_duration_s:g} s: "
            f"step_size_m / speed_mps = {T:.4g} s per step is too long (or n_steps too many)"
        )
    return T, t_ds, t_ss, t_transfer


def _phase_table(L, sway, n, T, t_ds, t_ss, t_transfer, cfg: PatternConfig):
    """The walk's phases (ZMP corners and left-foot load of each) and footholds:
    (phases, footholds, walk start [s], walk end [s], plan end [s])."""
    dt = cfg.dt_s
    half = 0.5 * cfg.foot_separation_m
    off = cfg.zmp_offset_x_m
    side_y = {"left": half, "right": -half}
    sway_y = {"left": sway, "right": -sway}
    load_of = {"left": 1.0, "right": 0.0}
    stance_code = {"left": PHASE_LEFT_STANCE, "right": PHASE_RIGHT_STANCE}
    other = {"left": "right", "right": "left"}
    foot_x = {"left": 0.0, "right": 0.0}

    def advance(t: float, duration: float) -> float:
        """t + duration, snapped onto the grid when within rounding of a sample time, so that a
        boundary falling on a sample belongs unambiguously to the phase starting there."""
        end = t + duration
        k = round(end / dt)
        return k * dt if abs(end / dt - k) < 1e-6 else end

    phases: list[_Phase] = []
    footholds: list[Footstep] = []
    t = 0.0
    mid = (off, 0.0)
    if cfg.start_hold_s > 0.0:
        t = advance(0.0, cfg.start_hold_s)
        phases.append(_Phase(0.0, t, PHASE_DOUBLE_SUPPORT, mid, mid, 0.5, 0.5))
    t_walk_start = t
    swing = cfg.first_swing
    prev_zmp, prev_load = mid, 0.5
    for k in range(1, n + 1):
        stance = other[swing]
        zmp_stance = (foot_x[stance] + off, sway_y[stance])
        load = load_of[stance]
        t_lift = advance(t, t_transfer if k == 1 else t_ds)
        phases.append(
            _Phase(t, t_lift, PHASE_DOUBLE_SUPPORT, prev_zmp, zmp_stance, prev_load, load)
        )
        t_touch = advance(t_lift, t_ss)
        phases.append(
            _Phase(t_lift, t_touch, stance_code[stance], zmp_stance, zmp_stance, load, load)
        )
        footholds.append(
            Footstep(
                index=k,
                side=swing,
                x_m=k * L,
                y_m=side_y[swing],
                from_x_m=foot_x[swing],
                t_liftoff_s=t_lift,
                t_touchdown_s=t_touch,
            )
        )
        t = t_touch
        foot_x[swing] = k * L
        prev_zmp, prev_load = zmp_stance, load
        swing = stance
    final_mid = (0.5 * (foot_x["left"] + foot_x["right"]) + off, 0.0)
    t_walk_end = advance(t, t_transfer)
    phases.append(_Phase(t, t_walk_end, PHASE_DOUBLE_SUPPORT, prev_zmp, final_mid, prev_load, 0.5))
    t_end = advance(t_walk_end, cfg.end_hold_s)
    return phases, footholds, t_walk_start, t_walk_end, t_end


def _sample_reference(phases, t_end: float, cfg: PatternConfig):
    """The phase table sampled every ``cfg.dt_s``: (time [s], ZMP reference (N, 2) [m],
    left-foot load share, phase code)."""
    dt = cfg.dt_s
    n_samples = int(math.floor(t_end / dt + 1e-9)) + 1
    time = np.arange(n_samples) * dt
    starts = np.array([p.t0 for p in phases])
    idx = np.clip(np.searchsorted(starts, time, side="right") - 1, 0, len(phases) - 1)
    t0 = starts[idx]
    t1 = np.array([p.t1 for p in phases])[idx]
    after = time >= t1  # only in the end hold (past the last phase)
    s = np.clip((time - t0) / (t1 - t0), 0.0, 1.0)
    sigma = _blend(s, cfg.interpolation)
    zmp0 = np.array([p.zmp0 for p in phases])[idx]
    zmp1 = np.array([p.zmp1 for p in phases])[idx]
    zmp_ref = zmp0 + sigma[:, None] * (zmp1 - zmp0)
    load0 = np.array([p.load0 for p in phases])[idx]
    load1 = np.array([p.load1 for p in phases])[idx]
    left_load = np.clip(load0 + sigma * (load1 - load0), 0.0, 1.0)
    phase = np.array([p.code for p in phases], dtype=int)[idx]
    phase[after] = PHASE_DOUBLE_SUPPORT
    return time, zmp_ref, left_load, phase


def _feet_paths(time, footholds, cfg: PatternConfig) -> dict[str, np.ndarray]:
    """Each ankle's planned position (N, 3) [m] in the world frame: fixed in stance, the
    swing profile (:func:`swing_profile`) between lift-off and touch-down."""
    half = 0.5 * cfg.foot_separation_m
    side_y = {"left": half, "right": -half}
    n_samples = time.shape[0]
    feet = {}
    for side in _SIDES:
        pos = np.zeros((n_samples, 3))
        pos[:, 1] = side_y[side]
        for step in (fs for fs in footholds if fs.side == side):
            pos[time >= step.t_touchdown_s, 0] = step.x_m
            inside = (time > step.t_liftoff_s) & (time < step.t_touchdown_s)
            tau = (time[inside] - step.t_liftoff_s) / (step.t_touchdown_s - step.t_liftoff_s)
            prog, _, lift, _ = swing_profile(tau)
            pos[inside, 0] = step.from_x_m + prog * (step.x_m - step.from_x_m)
            pos[inside, 2] = cfg.swing_height_m * lift
        feet[side] = pos
    return feet


def make_pattern(
    step_size_m: float,
    sway_m: float,
    speed_mps: float,
    n_steps: int = 4,
    cfg: PatternConfig | None = None,
) -> Pattern:
    """Plan a straight walk of ``n_steps`` steps and its CoM by preview control (paper §3).

    Args:
        step_size_m: forward advance L of each foot placement over the previous one [m] (> 0).
        sway_m: lateral ZMP reference amplitude about the mid-line in single support [m]
            (>= 0). Below foot_separation/2 − 0.05 m = 0.0226 m the reference is outside the
            stance foot's inner edge: such gaits are expected to fall, they are not refused.
        speed_mps: desired speed V_d [m/s] (> 0); step period T = step_size_m / speed_mps.
        n_steps: number of steps N (>= 1).
        cfg: pattern configuration (default :class:`PatternConfig()`).

    Returns:
        The :class:`Pattern`.

    Raises:
        PatternError: a non-finite or out-of-range argument, or a phase shorter than one
            sample ``cfg.dt_s``; the message names the parameter.
    """
    cfg = PatternConfig() if cfg is None else cfg
    if not isinstance(cfg, PatternConfig):
        raise PatternError(f"cfg must be a PatternConfig, got {type(cfg).__name__}")
    L, sway, V, n = _check_arguments(step_size_m, sway_m, speed_mps, n_steps)
    T, t_ds, t_ss, t_transfer = _timing(L, V, n, cfg)
    plan = _phase_table(L, sway, n, T, t_ds, t_ss, t_transfer, cfg)
    phases, footholds, t_walk_start, t_walk_end, t_end = plan
    time, zmp_ref, left_load, phase = _sample_reference(phases, t_end, cfg)
    feet = _feet_paths(time, footholds, cfg)
    n_samples = time.shape[0]

    # CoM by preview control (both axes, same gains).
    state, zmp = simulate_cart_table(
        zmp_ref,
        cfg.com_height_m,
        cfg.dt_s,
        cfg.n_preview,
        q=cfg.q,
        r=cfg.r,
        g=cfg.gravity_mps2,
    )
    com = np.empty((n_samples, 3))
    com[:, :2] = state[:, :, 0]
    com[:, 2] = cfg.com_height_m
    com_vel = np.zeros((n_samples, 3))
    com_vel[:, :2] = state[:, :, 1]
    com_acc = np.zeros((n_samples, 3))
    com_acc[:, :2] = state[:, :, 2]

    # Achieved-speed definition: a perfect tracker of this CoM achieves exactly speed_mps.
    # The planned CoM reaches the final feet mid-point + offset, (n − ½)·L ahead of its start,
    # to within 0.1 mm after end_hold_s = 1 s.
    travel = float(com[-1, 0] - com[0, 0])
    return Pattern(
        t=time,
        zmp_ref=zmp_ref,
        com=com,
        com_vel=com_vel,
        com_acc=com_acc,
        zmp=zmp,
        left_foot=feet["left"],
        right_foot=feet["right"],
        left_load=left_load,
        phase=phase,
        footholds=tuple(footholds),
        step_period_s=T,
        n_steps=n,
        step_size_m=L,
        sway_m=sway,
        speed_mps=V,
        t_walk_start_s=t_walk_start,
        t_walk_end_s=t_walk_end,
        planned_com_travel_m=travel,
        travel_time_s=travel / V,
        config=cfg,
    )
