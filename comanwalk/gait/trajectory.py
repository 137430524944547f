"""What the planner hands the simulator: timed joint references (paper §3 → §2.2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from comanwalk.robot import model


@dataclass(frozen=True)
class JointTrajectory:
    """What the simulator tracks: timed joint references and what to measure against.

    All arrays are sampled every ``dt_s`` on the plan's clock (t = 0 at the first sample).

    Attributes:
        dt_s: sample period [s].
        q_ref: (N, 15) joint references [rad].
        tau_ff: (N, 15) quasi-static joint torques for the gravity feed-forward [N·m].
        base_pos: (N, 3) planned Waist position, world frame [m] (row 0 is the start pose).
        base_rot0: (3, 3) initial Waist orientation (Waist → world).
        desired_speed_mps: V_d (0 for standing).
        travel_time_s: planned CoM travel / V_d [s] (0 for standing: no speed measured).
        t_walk_start_s: plan time at which the walk starts [s].
        planned_walk_advance_m: the planned CoM's forward advance (world x) from the walk
            start to the last touchdown [m] (0 for standing): what a perfect tracker
            advances over the walking window (:func:`comanwalk.sim.measures.measure`).
        swing_intervals: (side, t_start, t_end) of every swing, plan time [s].
        foothold_checks: (side, t_check, x, y, x_stance, y_stance): planned ankle position
            of a landed foot, checked at t_check [s], and the other (stance) foot's planned
            position at that time, world frame [m].
        label: free text for logs.
        sole_height_m: the ankle-to-sole height the plan assumed [m]. If the simulated robot's
            (``SimConfig.sole_height_m``) differs, the robot starts lowered by the difference
            so that its soles rest on the ground.
    """

    dt_s: float
    q_ref: np.ndarray
    tau_ff: np.ndarray
    base_pos: np.ndarray
    base_rot0: np.ndarray
    desired_speed_mps: float = 0.0
    travel_time_s: float = 0.0
    t_walk_start_s: float = 0.0
    planned_walk_advance_m: float = 0.0
    swing_intervals: tuple = ()
    foothold_checks: tuple = ()
    label: str = ""
    sole_height_m: float = model.ANKLE_HEIGHT_M

    @property
    def duration_s(self) -> float:
        return (self.q_ref.shape[0] - 1) * self.dt_s

    @property
    def t_last_touchdown_s(self) -> float:
        """Plan time of the last touchdown (the end of the last swing) [s]; the walk start
        for a trajectory without swings."""
        return max((t1 for _, _, t1 in self.swing_intervals), default=self.t_walk_start_s)
