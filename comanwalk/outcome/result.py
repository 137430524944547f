"""What one trial gives: its status and measures (the row of the run store)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

#: A trial's status: ``ok`` simulated; ``infeasible`` refused by the planner; ``failed`` an
#: exception in the worker; ``timeout`` over the farm's time budget.
STATUSES = ("ok", "infeasible", "failed", "timeout")


@dataclass
class TrialResult:
    """Outcome of one simulated trial (SI units; world frame).

    ``status`` is ``ok`` for a simulated trial; the planner and the farm use ``infeasible``,
    ``failed`` and ``timeout`` (those rows count as fallen with V = 0).

    Energy [J] is the positive motor work plus the copper losses
    (:meth:`SeriesElasticActuators.energy`): ``energy_j`` over the whole trial (settle and
    holds included), ``energy_walk_j`` from the walk start to the last touchdown, over
    which ``distance_walk_m`` (CoM travel, world x) and ``cost_of_transport_walk`` are
    measured (NaN when the robot fell).

    Speed (:func:`comanwalk.sim.measures.measure`): ``speed_mps`` is the V that the reward
    used, by the configuration's ``sim.speed_measure``; ``speed_walk_mps`` and
    ``speed_hold_mps`` are both measures whatever it says (the walking window's, and the
    figure of comanwalk before it, which counts the end hold); ``end_speed_mps`` is the
    whole-body CoM's horizontal speed over the trial's last 0.1 s window [m/s] (the end hold
    waits for rest: ``SimConfig.rest_wait_max_s``; NaN if no window was reached).

    Footholds (world frame, at each landing's check in the middle of the double support
    that follows it): ``foothold_error_m`` the largest distance of a landed ankle from its
    planned foothold (errors accumulate over the walk), ``step_error_m`` the largest error of
    one step (the landed foot's position relative to the stance foot's, against the plan's:
    what the step itself missed by), ``planted_slide_m`` the largest distance a planted foot
    moved during one stance (from the walk start or its landing's check to its lift-off or
    the trial's end); NaN when the robot fell before its last check.

    The swing measures look at the middle 60 % of every swing (the foot must be off the
    ground there): ``max_swing_load_n`` the largest normal force on a swing foot,
    ``swing_contact_fraction`` the largest fraction, over the swings, of those steps with
    the swing foot touching the ground, ``swing_mean_load_n`` the largest mean normal force
    of a swing foot over one swing's middle [N].
    """

    status: str = "ok"
    fell: bool = False
    fall_reason: str = ""
    fall_time_s: float = float("nan")
    speed_mps: float = 0.0
    speed_walk_mps: float = float("nan")
    speed_hold_mps: float = float("nan")
    end_speed_mps: float = float("nan")
    distance_m: float = 0.0
    energy_j: float = 0.0
    cost_of_transport: float = float("nan")
    energy_walk_j: float = 0.0
    distance_walk_m: float = float("nan")
    cost_of_transport_walk: float = float("nan")
    foothold_error_m: float = float("nan")
    step_error_m: float = float("nan")
    planted_slide_m: float = float("nan")
    max_swing_load_n: float = float("nan")
    swing_contact_fraction: float = float("nan")
    swing_mean_load_n: float = float("nan")
    max_lateral_drift_m: float = 0.0
    max_yaw_rad: float = 0.0
    max_trunk_tilt_rad: float = 0.0
    min_cop_margin_m: float = float("nan")
    max_foot_slip_m: float = 0.0
    saturation_fraction: float = 0.0
    sim_time_s: float = 0.0
    sim_steps: int = 0
    wall_time_s: float = 0.0
    error: str = ""
    traces: dict | None = None

    def to_dict(self, traces: bool = False) -> dict:
        """Plain-data record; non-finite floats become None (JSON ``null``)."""
        d = asdict(self)
        if not traces:
            d.pop("traces")
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d
