"""What a trial's step loop leaves behind, and the trial's measures computed from it.

Both step loops (reference and compiled) end in a :class:`LoopEnd`; :func:`measure` turns it,
the actuators' energy log and the whole-body CoM at the walk start, the last touchdown and
the end into the :class:`~comanwalk.outcome.result.TrialResult` (speed, distance, energy,
cost of transport, swing measures, footholds, the end-of-trial balance check). No engine is
imported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from comanwalk.gait.trajectory import JointTrajectory
from comanwalk.outcome.result import TrialResult
from comanwalk.physics.actuators import SeriesElasticActuators
from comanwalk.physics.support import support_margin
from comanwalk.robot import model
from comanwalk.sim.config import SimConfig
from comanwalk.sim.schedule import Schedule


@dataclass
class StepTotals:
    """What a step loop accumulates over a trial's steps, and how far it is through the
    schedule's lists of events (world frame, SI units).

    The reference loop (:mod:`comanwalk.sim.reference`) keeps one and its stages update it;
    the compiled loop keeps the same numbers in its accumulator arrays (``A_*`` and ``IA_*``
    of :mod:`comanwalk.sim.kernel`) and :mod:`comanwalk.sim.compiled` reads them back into
    one. :meth:`start` is the one rule for the values before the first step.

    Attributes:
        max_swing: largest normal force on a swing foot in the middle of its swing [N]
            (NaN without swings).
        foot_err: largest foothold error [m] of the checks passed (NaN without checks).
        step_err: largest error of a step [m]: the landed foot's position relative to the
            stance foot's at the check, against the plan's (NaN without checks).
        planted_slide: largest distance [m] a planted foot moved between the start of its
            stance (walk start, or its landing's check) and its lift-off (NaN without
            lift-offs); after the loop :func:`slide_to_end` adds the feet still planted.
        max_yaw, max_tilt: largest |yaw| and trunk tilt [rad] at the fall checks.
        max_drift: largest |Waist y − planned y| [m] at the fall checks.
        min_margin: smallest CoP margin to the support polygon [m] at the fall checks (inf
            if never loaded).
        checks_done: foothold checks passed.
        lifts_done: lift-offs passed.
        foot_anchor: (2,) where each planted foot's stance began, (x, y) [m], or None for a
            foot not planted (L, R).
    """

    max_swing: float
    foot_err: float
    step_err: float
    planted_slide: float
    max_yaw: float = 0.0
    max_tilt: float = 0.0
    max_drift: float = 0.0
    min_margin: float = math.inf
    checks_done: int = 0
    lifts_done: int = 0
    foot_anchor: list = field(default_factory=lambda: [None, None])

    @classmethod
    def start(cls, sched: Schedule) -> StepTotals:
        """Before the first step of ``sched``: maxima 0, or NaN for a measure the schedule
        has no event for (no swing, foothold check or lift-off)."""
        return cls(
            max_swing=0.0 if sched.windows else math.nan,
            foot_err=0.0 if sched.checks else math.nan,
            step_err=0.0 if sched.checks else math.nan,
            planted_slide=0.0 if sched.lifts else math.nan,
        )


@dataclass
class LoopEnd:
    """The state a step loop ends in and what it accumulated (world frame, SI units): the
    one result of both loops.

    Attributes:
        k: the last step simulated (the fall step if the robot fell).
        fell, reason, k_fall: a fall seen by the loop's checks (``k_fall`` −1 without).
        com_start, com_td: whole-body CoM [m] at the walk start and at the last touchdown
            (None if not reached).
        probe_com, probe_k: the last CoM sample (x, y) [m] of the rest check and its step
            (None, −1 without one).
        rest_speed_mps: the CoM's speed over the last rest window [m/s] (NaN without one).
        at_rest: whether the trial ended because the robot came to rest.
        totals: the measures accumulated over the steps (:class:`StepTotals`), its
            ``planted_slide`` including the feet still planted at the end.
        slip: (8,) total sliding distance of each sole corner [m].
        corner_fz: (8,) the last step's normal force of each sole corner [N].
        corner_xy: the last step's (x, y) of each sole corner [m].
        y: the last link state (q [rad], q̇ [rad/s]).
        rec: the traces (dict of arrays or lists), or None.
    """

    k: int
    fell: bool
    reason: str
    k_fall: int
    com_start: np.ndarray | None
    com_td: np.ndarray | None
    probe_com: tuple[float, float] | None
    probe_k: int
    rest_speed_mps: float
    at_rest: bool
    totals: StepTotals
    slip: list
    corner_fz: list
    corner_xy: list
    y: np.ndarray
    rec: dict | None


def slide_to_end(slide: float, anchors, last) -> float:
    """``slide`` [m] raised to the distance each foot still planted at the trial's end moved
    since its stance began: ``anchors`` (2,) of (x, y) or None (not planted), ``last`` (2,)
    of the feet's (x, y) at the last step read [m]. Both step loops call it."""
    for a, p in zip(anchors, last, strict=True):
        if a is not None:
            slide = max(slide, math.hypot(float(p[0]) - float(a[0]), float(p[1]) - float(a[1])))
    return slide


def swing_contact(log_fz, windows, steps_done: int) -> tuple[float, float]:
    """(largest contact fraction, largest mean normal force [N]) of a swing foot over one
    swing's middle (``windows``, from :func:`comanwalk.sim.schedule.swing_windows`), from the
    per-step foot forces ``log_fz`` (N, 2) (L, R); swings not reached by step ``steps_done``
    are skipped. NaN without any swing."""
    frac = load = math.nan
    for foot, a, e in windows:
        a, e = max(a, 0), min(e, steps_done)
        if e <= a:
            continue
        f = log_fz[a:e, foot]
        fr, ld = float(np.count_nonzero(f > 0.0)) / f.size, float(f.mean())
        frac = fr if math.isnan(frac) else max(frac, fr)
        load = ld if math.isnan(load) else max(load, ld)
    return frac, load


def measure(
    result: TrialResult,
    end: LoopEnd,
    *,
    traj: JointTrajectory,
    cfg: SimConfig,
    sched: Schedule,
    act: SeriesElasticActuators,
    log_fz: np.ndarray,
    com_end: np.ndarray | None,
    mass_kg: float,
    corner_ground: bool,
) -> TrialResult:
    """Fill ``result`` from the loop's end state.

    ``com_end`` is the whole-body CoM after the last step (None if the state is not finite);
    with ``corner_ground`` a trial that ends with the CoM outside the support polygon of the
    loaded corners counts as a fall (the robot is falling, it would hit a threshold given
    time).

    Speed. A perfect tracker of the plan must score V_d, and the end hold must not count:
    ``speed_walk_mps`` = V_d · (the CoM's advance from the walk start to the last touchdown)
    / (the planned CoM's advance over the same window, ``traj.planned_walk_advance_m``). The
    plain mean speed over that window would not do: the window opens with the weight shift
    and closes before the CoM reaches the final feet, so a perfect tracker's mean speed
    there is only 0.47–0.77 V_d (measured on 2–10 cm steps at both speeds) and such a
    reward would favour overshooting gaits. ``speed_hold_mps`` = the advance to the end of
    the trial (end hold included) over the planned travel time (comanwalk's earlier
    measure). ``speed_mps`` is the one ``cfg.speed_measure`` names. After a fall all three
    are the advance until the fall over the time walked. ``end_speed_mps``: the CoM's
    horizontal speed over the trial's last rest window (0.1 s; the end hold waits for
    rest by up to ``cfg.rest_wait_max_s``, :class:`comanwalk.sim.schedule.Schedule`).
    Energy and cost of transport per
    :class:`~comanwalk.outcome.result.TrialResult`.
    """
    dt = cfg.timestep_s
    k, fell, reason, k_fall = end.k, end.fell, end.reason, end.k_fall
    steps_done = k + 1
    result.sim_steps = steps_done
    result.sim_time_s = steps_done * dt
    totals = end.totals
    result.max_lateral_drift_m = float(totals.max_drift)
    result.max_yaw_rad = totals.max_yaw
    result.max_trunk_tilt_rad = totals.max_tilt
    result.min_cop_margin_m = totals.min_margin if math.isfinite(totals.min_margin) else math.nan
    result.max_foot_slip_m = max(end.slip)
    en = act.energy()
    result.saturation_fraction = en["saturation_fraction"]
    result.energy_j = en["positive_work_j"] + en["copper_loss_j"]
    walk_en = act.energy(sched.k_walk, sched.k_td)
    result.energy_walk_j = walk_en["positive_work_j"] + walk_en["copper_loss_j"]
    result.max_swing_load_n = totals.max_swing
    frac, mean_load = swing_contact(log_fz, sched.windows, steps_done)
    result.swing_contact_fraction = frac
    result.swing_mean_load_n = mean_load
    result.foothold_error_m = totals.foot_err
    result.step_error_m = totals.step_err
    result.planted_slide_m = totals.planted_slide
    com_start = end.com_start
    if com_start is None:
        com_start = com_end if com_end is not None else np.zeros(3)
    if not fell and com_end is not None and corner_ground:
        pts = [end.corner_xy[i] for i in range(8) if end.corner_fz[i] > 0.0]
        margin = support_margin(float(com_end[0]), float(com_end[1]), pts)
        if not margin >= -cfg.end_com_tolerance_m:
            fell, k_fall = True, k
            reason = "not balanced at the end (CoM outside the support polygon)"
    if fell:
        result.fell = True
        result.fall_reason = reason
        result.fall_time_s = k_fall * dt
        if totals.checks_done < len(sched.checks):
            result.foothold_error_m = float("nan")
            result.step_error_m = float("nan")
        result.planted_slide_m = float("nan")
    if com_end is not None:
        result.distance_m = float(com_end[0] - com_start[0])
    if traj.travel_time_s > 0:
        if fell:
            walked = (k_fall - sched.k_walk) * dt
            result.speed_mps = result.distance_m / walked if walked > 0 else 0.0
            result.speed_hold_mps = result.speed_walk_mps = result.speed_mps
        else:
            result.speed_hold_mps = result.distance_m / traj.travel_time_s
            if end.com_td is not None and traj.planned_walk_advance_m > 0.0:
                advance = float(end.com_td[0] - com_start[0])
                ratio = advance / traj.planned_walk_advance_m
                result.speed_walk_mps = traj.desired_speed_mps * ratio
            result.speed_mps = (
                result.speed_walk_mps if cfg.speed_measure == "walk" else result.speed_hold_mps
            )
    if end.at_rest:
        result.end_speed_mps = end.rest_speed_mps
    elif com_end is not None and end.probe_com is not None and end.k + 1 > end.probe_k:
        span = (end.k + 1 - end.probe_k) * dt
        dx = float(com_end[0]) - end.probe_com[0]
        dy = float(com_end[1]) - end.probe_com[1]
        result.end_speed_mps = math.hypot(dx, dy) / span
    weight_n = mass_kg * model.GRAVITY_MPS2
    if result.distance_m > 1e-3:
        result.cost_of_transport = result.energy_j / (weight_n * result.distance_m)
    if not fell and end.com_td is not None and com_start is not None:
        result.distance_walk_m = float(end.com_td[0] - com_start[0])
        if result.distance_walk_m > 1e-3:
            result.cost_of_transport_walk = result.energy_walk_j / (
                weight_n * result.distance_walk_m
            )
    if not math.isfinite(result.speed_mps):
        result.speed_mps = 0.0
    if end.rec is not None:
        result.traces = {key: np.asarray(v) for key, v in end.rec.items()}
    return result
