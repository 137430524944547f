"""Gait parameters → timed joint references for the simulator (paper §3, Fig. 5).

``plan(θ, speed, cfg)`` chains the footstep plan and ZMP preview control of
:mod:`comanwalk.gait.pattern` with the leg IK of :mod:`comanwalk.robot.ik`:

1. the pattern gives the planned CoM, ZMP and sole trajectories (world frame);
2. the pelvis is placed so that the **whole-body** kinematic CoM — not the pelvis — follows
   the planned CoM: starting from "CoM minus the standing offset", a few fixed-point
   iterations of (leg IK → forward kinematics → whole-body CoM → shift the pelvis by the
   CoM error) converge to well under a millimetre (the residual is returned and checked);
   the pelvis stays upright with zero yaw and the waist joints at zero;
3. the feed-forward torques are the quasi-static joint torques of that posture with the
   weight split between the feet as planned and the ground reaction acting at the planned
   (cart-table) ZMP (:func:`comanwalk.robot.kinematics.static_joint_torques`).

Parameters that make the plan impossible to build (a leg cannot reach, a joint limit would
be exceeded, a phase shorter than a sample) raise :class:`GaitInfeasible` with the reason;
the trial runner turns it into a trial with status ``infeasible``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from comanwalk.errors import ConfigError, GaitInfeasible, UsageError
from comanwalk.gait import parameters as _params
from comanwalk.gait.pattern import Pattern, PatternConfig, PatternError, make_pattern
from comanwalk.gait.trajectory import JointTrajectory
from comanwalk.robot import model
from comanwalk.robot.ik import leg_ik, limit_violations
from comanwalk.robot.kinematics import (
    center_of_mass,
    forward_kinematics,
    joint_torques,
    link_motion,
)


def whole_body_posture(
    com_target: np.ndarray,
    ankle: dict[str, np.ndarray],
    iterations: int = 12,
    tol_m: float = 1e-5,
    camera_staff: bool = False,
):
    """Pelvis positions and joint angles that put the whole-body CoM on a target.

    Args:
        com_target: (N, 3) planned CoM, world frame [m].
        ankle: {"L": (N, 3), "R": (N, 3)} ankle centres, world frame [m]; feet kept flat
            with zero yaw.
        iterations: maximum fixed-point iterations.
        tol_m: stop once the largest CoM error is below this.

    Returns:
        (pelvis_pos (N, 3), q (N, 15), frames, com_error_m (float), reachable (N,) bool)

    The iterations run in one compiled kernel, a sample at a time
    (:func:`comanwalk.robot.kernels.posture_iterations`); :func:`posture_reference` is the
    same loop written with the array-at-a-time kinematics, kept as its readable reference
    (the tests compare the two bit for bit, ``make bench`` times both).
    """
    from comanwalk.robot import kernels
    from comanwalk.robot.kinematics import _tree

    com_target = np.ascontiguousarray(np.atleast_2d(np.asarray(com_target, dtype=float)))
    n = com_target.shape[0]
    t = _tree(camera_staff)
    q = np.zeros((n, model.N_JOINTS))
    # The Waist sits about 3 cm below the CoM in a bent-knee stance.
    pelvis = np.ascontiguousarray(com_target - np.array([0.0, 0.0, 0.03]))
    reachable = np.empty(n, dtype=bool)
    side_arrays = {
        s: np.ascontiguousarray(np.broadcast_to(np.asarray(ankle[s], dtype=float), (n, 3)))
        for s in ("L", "R")
    }
    err = kernels.posture_iterations(
        com_target,
        side_arrays["L"],
        side_arrays["R"],
        np.asarray(model.HIP_CENTER_M["L"], dtype=float),
        np.asarray(model.HIP_CENTER_M["R"], dtype=float),
        model.LEG_SLICES["L"].start,
        model.LEG_SLICES["R"].start,
        model.THIGH_LENGTH_M,
        model.SHANK_LENGTH_M,
        t.parent,
        t.origin,
        t.axis,
        t.com,
        t.mass,
        iterations,
        tol_m,
        pelvis,
        q,
        reachable,
    )
    frames = forward_kinematics(pelvis, np.eye(3), q, camera_staff)
    return pelvis, q, frames, float(err), reachable


def posture_reference(
    com_target: np.ndarray,
    ankle: dict[str, np.ndarray],
    iterations: int = 12,
    tol_m: float = 1e-5,
    camera_staff: bool = False,
):
    """:func:`whole_body_posture` as array-at-a-time iterations of the public kinematics
    (leg IK → forward kinematics → whole-body CoM → shift the pelvis by the CoM error): the
    readable reference of the compiled kernel, the same result to the last bit."""
    com_target = np.atleast_2d(com_target)
    n = com_target.shape[0]
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    q = np.zeros((n, model.N_JOINTS))
    pelvis = com_target - np.array([0.0, 0.0, 0.03])
    err = np.inf
    frames = None
    for it in range(iterations):
        reachable = np.ones(n, dtype=bool)
        for side in ("L", "R"):
            res = leg_ik(side, pelvis, eye, ankle[side], eye)
            q[:, model.LEG_SLICES[side]] = res.q
            reachable &= res.reachable
        frames = forward_kinematics(pelvis, eye, q, camera_staff)
        delta = com_target - center_of_mass(frames, camera_staff)
        err = float(np.abs(delta).max())
        if err < tol_m or it == iterations - 1:
            break  # keep the pelvis that the joint angles were solved for
        pelvis = pelvis + delta
    return pelvis, q, frames, err, reachable


def feedforward_torques(
    frames,
    left_load: np.ndarray,
    cop: np.ndarray,
    sole_point: dict[str, np.ndarray],
    camera_staff: bool = False,
    dt_s: float | None = None,
) -> np.ndarray:
    """Feed-forward joint torques (N, 15) [N·m] for a planned support.

    The ground reaction is split between the feet by ``left_load`` (fraction on the left
    foot) and acts at ``cop`` (N, 2) (the planned ZMP); in double support each foot's centre
    of pressure is its ``sole_point`` shifted by the same offset so that the two together
    act at ``cop``. Quasi-static by default: the reaction is the weight m·g and the links
    are at rest. With ``dt_s`` (the samples form a trajectory) the torques are the inverse
    dynamics of the planned motion: link accelerations by finite differences and a ground
    reaction m·(g + a_CoM) with the planned horizontal CoM acceleration.
    """
    m = model.total_mass_kg(camera_staff)
    mg = m * model.GRAVITY_MPS2
    n = left_load.shape[0]
    motion = None
    horizontal = np.zeros((n, 2))
    if dt_s is not None:
        motion = link_motion(frames, dt_s)
        horizontal = m * np.gradient(
            np.gradient(center_of_mass(frames, camera_staff)[:, :2], dt_s, axis=0), dt_s, axis=0
        )
    w = {"L": left_load, "R": 1.0 - left_load}
    mean = w["L"][:, None] * sole_point["L"][:, :2] + w["R"][:, None] * sole_point["R"][:, :2]
    shift = cop - mean
    force, point = {}, {}
    for side in ("L", "R"):
        f = np.zeros((n, 3))
        f[:, 2] = w[side] * mg
        f[:, :2] = w[side][:, None] * horizontal
        force[side] = f
        p = np.zeros((n, 3))
        p[:, :2] = sole_point[side][:, :2] + shift
        point[side] = p
    return joint_torques(frames, force, point, motion, camera_staff=camera_staff)


def standing_trajectory(
    duration_s: float,
    com_height_m: float = 0.51,
    zmp_offset_x_m: float = 0.03,
    foot_separation_m: float = model.HIP_WIDTH_M,
    dt_s: float = 0.005,
    camera_staff: bool = False,
    sole_height_m: float = model.ANKLE_HEIGHT_M,
) -> JointTrajectory:
    """Hold the initial double-support posture: feet side by side at x = 0, the whole-body
    CoM at (zmp_offset_x_m, 0, com_height_m) over the middle of the support polygon
    (``sole_height_m``: the ankle-to-sole height assumed [m])."""
    n = max(2, int(round(duration_s / dt_s)) + 1)
    half = foot_separation_m / 2.0
    ankle = {
        "L": np.tile([0.0, half, sole_height_m], (n, 1)),
        "R": np.tile([0.0, -half, sole_height_m], (n, 1)),
    }
    com = np.tile([zmp_offset_x_m, 0.0, com_height_m], (n, 1))
    pelvis, q, frames, err, reachable = whole_body_posture(com, ankle, camera_staff=camera_staff)
    if not reachable.all():
        raise GaitInfeasible(f"CoM height {com_height_m} m is out of the legs' reach")
    bad = limit_violations(q)
    if bad:
        raise GaitInfeasible(f"joint limits exceeded: {', '.join(bad)}")
    sole = {s: ankle[s] - [0.0, 0.0, sole_height_m] for s in ankle}
    tau = feedforward_torques(frames, np.full(n, 0.5), com[:, :2], sole, camera_staff)
    return JointTrajectory(
        dt_s=dt_s,
        q_ref=q,
        tau_ff=tau,
        base_pos=pelvis,
        base_rot0=np.eye(3),
        label=f"stand {duration_s:g} s",
        sole_height_m=float(sole_height_m),
    )


#: The two parameters the paper searches, θ = (step size, lateral sway), as stored (column
#: names): the names of :data:`comanwalk.gait.parameters.BASE`, kept under this name.
BASE_PARAMETERS: tuple[str, ...] = _params.names(_params.BASE)

#: Gait parameters that may be searched besides θ (``gait.extra_parameters``): name → the
#: :class:`GaitConfig` attribute holding its search box. Each is the
#: :class:`~comanwalk.gait.pattern.PatternConfig` field of the same name. Not in the paper (it
#: fixes them); comanwalk's extension. Made from :data:`comanwalk.gait.parameters.EXTRA` (the
#: registry, `docs/design.md` "Seams") at import, kept under this name; the checks of
#: :class:`GaitConfig` read the registry itself.
EXTRA_PARAMETERS: dict[str, str] = {p.name: p.box for p in _params.EXTRA}


@dataclass(frozen=True)
@_params.box_fields
class GaitConfig:
    """Gait generation settings (paper §3).

    Attributes:
        pattern: footstep plan, ZMP reference and preview-control settings.
        n_steps: steps per trial (4, as in the paper's Fig. 6).
        step_size_bounds_m: the search box for the step size [m].
        sway_bounds_m: the search box for the lateral sway [m].
        feedforward_cop: where the planned ground reaction acts for the gravity
            feed-forward: "zmp" (the cart-table ZMP of the planned CoM, so the ankle
            feed-forward includes the planned dynamic ankle torque) or "com" (under the CoM:
            purely static).
        feedforward: "static" (quasi-static torques of the planned support, the
            simulator issue's gravity feed-forward) or "dynamic" (inverse dynamics of the
            planned motion, which also pre-tensions the springs for the swing leg's and the
            body's accelerations).
        joint_limit_margin_rad: refuse plans that come closer than this to a joint limit.
        sole_height_m: the ankle-to-sole height the planner assumes [m]; ``None`` (default):
            the simulated robot's, ``sim.sole_height_m``. Set it to plan for one foot and
            simulate another (a model-mismatch test, ``comanwalk robustness``).
        extra_parameters: pattern settings searched as extra dimensions after θ, in this
            order (names from :data:`comanwalk.gait.parameters.EXTRA`); empty (the paper's
            2-D search) by default. A searched value replaces the ``pattern`` value for that trial.
        com_height_bounds_m, double_support_fraction_bounds, swing_height_bounds_m: the search
            box of each extra parameter (of the CoM height z_c [m], the double-support
            fraction of the step period [-], the swing-foot apex height [m]), ``(low, high)``:
            fields made from the registry (:func:`comanwalk.gait.parameters.box_fields`, one
            per entry of :data:`~comanwalk.gait.parameters.EXTRA`, its ``default_box`` the
            default and the measurements behind it).
    """

    pattern: PatternConfig = field(default_factory=PatternConfig)
    n_steps: int = 4
    step_size_bounds_m: tuple[float, float] = (0.005, 0.15)
    sway_bounds_m: tuple[float, float] = (0.0, 0.10)
    feedforward_cop: str = "zmp"
    feedforward: str = "static"
    joint_limit_margin_rad: float = 0.0
    sole_height_m: float | None = None
    extra_parameters: tuple[str, ...] = ()
    # then a search-box field per extra parameter, from the registry (box_fields)

    def __post_init__(self):
        if int(self.n_steps) != self.n_steps or not 1 <= self.n_steps <= 100:
            raise ConfigError(f"gait.n_steps must be an integer in [1, 100], got {self.n_steps!r}")
        for name in (p.box for p in _params.PARAMETERS):
            box = getattr(self, name)
            if len(box) != 2:
                raise ConfigError(f"gait.{name} must be [low, high], got {box!r}")
            lo, hi = box
            if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
                raise ConfigError(f"gait.{name} must be 0 ≤ low < high, got {(lo, hi)!r}")
        h = self.sole_height_m
        if h is not None and not (math.isfinite(h) and 0.05 <= h <= 0.12):
            raise ConfigError(f"gait.sole_height_m must be in [0.05, 0.12] m or unset, got {h!r}")
        lo, hi = self.double_support_fraction_bounds
        if hi >= 1.0 or lo <= 0.0:
            raise ConfigError(
                f"gait.double_support_fraction_bounds must lie inside (0, 1), got {(lo, hi)!r}"
            )
        known = _params.extra_names()
        for name in self.extra_parameters:
            if name not in known:
                raise ConfigError(
                    f"gait.extra_parameters: unknown parameter {name!r}; choose from "
                    f"{', '.join(known)}"
                )
        if len(set(self.extra_parameters)) != len(self.extra_parameters):
            raise ConfigError(
                f"gait.extra_parameters names a parameter twice: {list(self.extra_parameters)}"
            )
        if self.feedforward not in ("static", "dynamic"):
            raise ConfigError(
                f"gait.feedforward must be 'static' or 'dynamic', got {self.feedforward!r}"
            )
        if self.feedforward_cop not in ("zmp", "com"):
            raise ConfigError(
                f"gait.feedforward_cop must be 'zmp' or 'com', got {self.feedforward_cop!r}"
            )

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The searched parameters in order: step size, lateral sway, then the extras (the
        store's column names)."""
        return _params.names(_params.BASE) + tuple(self.extra_parameters)

    @property
    def bounds(self) -> tuple[tuple[float, float], ...]:
        """The search box, ``(low, high)`` per parameter of :attr:`parameter_names`
        (θ = (step size [m], lateral sway [m]) unless extras are searched)."""
        return tuple(tuple(getattr(self, _params.get(n).box)) for n in self.parameter_names)

    def pattern_values(self) -> dict[str, float]:
        """The value every extra parameter takes in :attr:`pattern` (searched or not)."""
        return {p.name: float(getattr(self.pattern, p.pattern_field)) for p in _params.EXTRA}

    def with_values(self, extra: Mapping[str, float] | None) -> GaitConfig:
        """This configuration with searched extra parameters set in its pattern.

        Raises:
            UsageError: a name that is not searched, a value that is not finite or lies
                outside its box.
        """
        if not extra:
            return self
        changes = {}
        for name, value in extra.items():
            if name not in self.extra_parameters:
                raise UsageError(
                    f"{name} is not a searched gait parameter (gait.extra_parameters = "
                    f"{list(self.extra_parameters)})"
                )
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise UsageError(f"{name} must be a finite number, got {value!r}")
            if not math.isfinite(value):
                raise UsageError(f"{name} must be a finite number, got {value!r}")
            p = _params.get(name)
            lo, hi = getattr(self, p.box)
            if not lo <= value <= hi:
                raise UsageError(f"{name} = {value} is outside the box [{lo}, {hi}]")
            changes[p.pattern_field] = float(value)
        return dataclasses.replace(self, pattern=dataclasses.replace(self.pattern, **changes))


@dataclass(frozen=True, eq=False)
class GaitPlan:
    """A planned walk: the pattern (CoM, ZMP, feet) and the joint trajectory to track."""

    pattern: Pattern
    trajectory: JointTrajectory
    com_placement_error_m: float


def check_parameters(step_size_m: float, sway_m: float, speed_mps: float, cfg: GaitConfig) -> None:
    """Raise :class:`~comanwalk.errors.UsageError` for parameters outside the box or not
    finite (the message names the parameter)."""
    for name, v in (("step_size_m", step_size_m), ("sway_m", sway_m), ("speed_mps", speed_mps)):
        if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v)):
            raise UsageError(f"{name} must be a finite number, got {v!r}")
    from comanwalk.limits import MAX_SPEED_MPS, check_range

    check_range("speed_mps", speed_mps, 0.0, MAX_SPEED_MPS, "m/s")
    (slo, shi), (alo, ahi) = cfg.bounds[:2]
    if not slo <= step_size_m <= shi:
        raise UsageError(f"step_size_m = {step_size_m} is outside the box [{slo}, {shi}] m")
    if not alo <= sway_m <= ahi:
        raise UsageError(f"sway_m = {sway_m} is outside the box [{alo}, {ahi}] m")


def plan(
    step_size_m: float,
    sway_m: float,
    speed_mps: float,
    cfg: GaitConfig = GaitConfig(),
    camera_staff: bool = False,
    sole_height_m: float | None = None,
) -> GaitPlan:
    """θ = (step size, lateral sway) at a desired speed → the joint references of a walk.

    The model assumed is the robot without (or with) the camera staff and an ankle-to-sole
    height of ``sole_height_m`` (default ``cfg.sole_height_m``, else the URDF's 0.090 m);
    :func:`comanwalk.runs.trial.plan_for` fills both from a run's configuration.

    Raises:
        ValueError: parameters outside the box or not finite (a usage error).
        GaitInfeasible: the plan cannot be built (unreachable, joint limits, too short a
            phase); the reason is the message.
    """
    check_parameters(step_size_m, sway_m, speed_mps, cfg)
    pcfg = cfg.pattern
    try:
        pat = make_pattern(step_size_m, sway_m, speed_mps, n_steps=cfg.n_steps, cfg=pcfg)
    except PatternError as exc:
        raise GaitInfeasible(str(exc)) from exc
    if sole_height_m is None:
        sole_height_m = model.ANKLE_HEIGHT_M if cfg.sole_height_m is None else cfg.sole_height_m
    lift = np.array([0.0, 0.0, sole_height_m])
    sole = {"L": pat.left_foot, "R": pat.right_foot}
    ankle = {s: sole[s] + lift for s in sole}
    pelvis, q, frames, err, reachable = whole_body_posture(
        pat.com, ankle, camera_staff=camera_staff
    )
    if not reachable.all():
        t_bad = pat.t[np.flatnonzero(~reachable)[0]]
        raise GaitInfeasible(f"a leg cannot reach its foot at t = {t_bad:.2f} s")
    if err > 1e-3:
        raise GaitInfeasible(f"whole-body CoM placement did not converge ({err * 1e3:.1f} mm)")
    bad = limit_violations(q, cfg.joint_limit_margin_rad)
    if bad:
        raise GaitInfeasible(f"joint limits exceeded: {', '.join(bad)}")
    cop = pat.zmp if cfg.feedforward_cop == "zmp" else pat.com[:, :2]
    dyn = pcfg.dt_s if cfg.feedforward == "dynamic" else None
    tau = feedforward_torques(frames, pat.left_load, cop, sole, camera_staff, dt_s=dyn)
    f = pcfg.double_support_fraction
    checks = []
    for step in pat.footholds:
        t_check = min(step.t_touchdown_s + 0.5 * f * pat.step_period_s, pat.duration_s)
        # The other foot's planned place at the check: the stance foot the step is taken
        # from, for the step's own error (the walk label, comanwalk.outcome.criteria).
        i_check = min(int(round(t_check / pcfg.dt_s)), pat.t.size - 1)
        other = pat.right_foot if _SIDE[step.side] == "L" else pat.left_foot
        sx, sy = float(other[i_check, 0]), float(other[i_check, 1])
        checks.append((_SIDE[step.side], t_check, step.x_m, step.y_m, sx, sy))
    t_td = max((t1 for _, _, t1 in pat.swings), default=pat.t_walk_start_s)
    advance = _com_x_at(pat, t_td) - _com_x_at(pat, pat.t_walk_start_s)
    traj = JointTrajectory(
        dt_s=pcfg.dt_s,
        q_ref=q,
        tau_ff=tau,
        base_pos=pelvis,
        base_rot0=np.eye(3),
        desired_speed_mps=float(speed_mps),
        travel_time_s=pat.travel_time_s,
        t_walk_start_s=pat.t_walk_start_s,
        planned_walk_advance_m=advance,
        swing_intervals=tuple((_SIDE[s], t0, t1) for s, t0, t1 in pat.swings),
        foothold_checks=tuple(checks),
        label=f"step {step_size_m:.4f} m, sway {sway_m:.4f} m, {speed_mps:g} m/s",
        sole_height_m=float(sole_height_m),
    )
    return GaitPlan(pattern=pat, trajectory=traj, com_placement_error_m=err)


_SIDE = {"left": "L", "right": "R"}


def _com_x_at(pat: Pattern, t_s: float) -> float:
    """The planned CoM's x at plan time ``t_s`` [m], linear between the pattern's samples
    (written out: np.interp is not on comanwalk.exact's list of exact operations)."""
    dt = pat.config.dt_s
    x = pat.com[:, 0]
    j = min(max(int(math.floor(t_s / dt)), 0), x.shape[0] - 2)
    w = (t_s - j * dt) / dt
    return float(x[j] * (1.0 - w) + x[j + 1] * w)
