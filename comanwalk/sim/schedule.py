"""What a trial's step loop works from, laid out per physics step before the first step.

:func:`make_schedule` turns a :class:`~comanwalk.gait.trajectory.JointTrajectory` (sampled on
the plan's clock) into arrays indexed by physics step (settle phase first): the joint
references and the feed-forward resampled at the physics rate, and the step numbers of
every event the loop measures at (walk start, last touchdown, swing windows, pushes,
foothold checks). Both step loops (the reference loop of :mod:`comanwalk.sim.reference` and the
compiled one of :mod:`comanwalk.sim.compiled`) read the same schedule, so they cannot
disagree about when something happens. No engine is imported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comanwalk.gait.trajectory import JointTrajectory
from comanwalk.sim.config import SimConfig

#: The CoM's speed at the end, and whether the robot is at rest, are measured over windows
#: of 0.1 s [s].
REST_WINDOW_S = 0.1


@dataclass
class Schedule:
    """One trial, per physics step (index k = 0 … n_total − 1; the settle phase first).

    Attributes:
        n_settle: steps holding the first reference before the plan's clock starts.
        n_total: all steps of the trial (settle + plan).
        t_plan: (n_total,) plan time of each step [s] (0 during the settle phase).
        grid: (N,) plan time of the trajectory's samples [s].
        q_ref: (n_total, 15) joint references [rad].
        tau_ff: (n_total, 15) quasi-static joint torques [N·m].
        dq_ref: (n_total, 15) reference joint rates [rad/s] (0 while settling).
        dtau_ff: (n_total, 15) rate of ``tau_ff`` [N·m/s] for the compensated servo's D term
            (0 while settling), or None for the paper's servo.
        k_walk: step of the walk start.
        k_td: step of the last touchdown (the end of the last swing), ≥ ``k_walk``.
        k_plan_end: the step after the plan's last sample: where the trial ended before the
            end hold waited for rest; steps from here on hold the last reference.
        rest_window: steps of one rest window (:data:`REST_WINDOW_S`).
        k_rest0: the first step at which the whole-body CoM is sampled for the rest check,
            two windows before ``k_plan_end``; samples follow every ``rest_window`` steps, and
            from ``k_plan_end`` on the trial ends (before simulating the step) once the last
            two windows' speeds are below ``SimConfig.rest_speed_mps``.
        windows: (foot, first step, end step) of the middle of every swing
            (:func:`swing_windows`).
        swing_code: (n_total,) 0, or 1 + the swinging foot (0 L, 1 R) inside a window.
        push_at: (n_total,) index of the push acting at a step, −1 for none.
        push_forces: the pushes' forces (fx, fy, fz) [N], world frame.
        checks: (step, side, x, y, x_stance, y_stance) foothold checks, sorted by step: the
            planned ankle position [m] (world frame) of a landed foot and the stance foot's
            planned position then. At a check the loop measures the foot's distance to its
            planned foothold (accumulated over the walk), the step's own error (the landed
            foot relative to the stance foot, against the plan's) and takes the foot's
            position as the anchor of its stance, for its sliding.
        lifts: (step, foot) of every lift-off (foot 0 L, 1 R), sorted: where a planted
            foot's sliding since its anchor is measured. Both feet are anchored at
            ``k_walk``.
        plan_base_y: (n_total,) planned Waist y [m] (world frame), for the lateral drift.
    """

    n_settle: int
    n_total: int
    t_plan: np.ndarray
    grid: np.ndarray
    q_ref: np.ndarray
    tau_ff: np.ndarray
    dq_ref: np.ndarray
    dtau_ff: np.ndarray | None
    k_walk: int
    k_td: int
    k_plan_end: int
    rest_window: int
    k_rest0: int
    windows: list
    swing_code: np.ndarray
    push_at: np.ndarray
    push_forces: list
    checks: list
    lifts: list
    plan_base_y: np.ndarray


def trial_plan_steps(traj: JointTrajectory, cfg: SimConfig) -> int:
    """Steps of the plan's clock (its samples at ``cfg.timestep_s``)."""
    return int(math.floor(traj.duration_s / cfg.timestep_s + 1e-9)) + 1


def trial_steps(traj: JointTrajectory, cfg: SimConfig) -> tuple[int, int]:
    """(settle steps, most steps) of a trial of ``traj`` at ``cfg.timestep_s``: the settle,
    the plan and, for a walk (a trajectory with swings), the longest wait for rest
    (``cfg.rest_wait_max_s``); a stand lasts as long as it was asked to."""
    dt = cfg.timestep_s
    n_settle = int(round(cfg.settle_s / dt))
    n_wait = int(round(cfg.rest_wait_max_s / dt)) if traj.swing_intervals else 0
    return n_settle, n_settle + trial_plan_steps(traj, cfg) + n_wait


def plan_step(t_s: float, cfg: SimConfig) -> int:
    """The physics step at which the plan's clock reads ``t_s`` [s] (the settle first)."""
    return int(round(cfg.settle_s / cfg.timestep_s)) + int(round(t_s / cfg.timestep_s))


def make_schedule(traj: JointTrajectory, cfg: SimConfig, compensated: bool) -> Schedule:
    """The per-step schedule of a trial of ``traj`` (``compensated``: also the rate of the
    feed-forward, which the compensated servo's D term tracks)."""
    dt = cfg.timestep_s
    n_settle, n_total = trial_steps(traj, cfg)
    t_plan = np.clip((np.arange(n_total) - n_settle) * dt, 0.0, traj.duration_s)
    grid = np.arange(traj.q_ref.shape[0]) * traj.dt_s
    at = _Interpolation(t_plan, grid)
    q_ref = at.rows(traj.q_ref)
    tau_ff = at.rows(traj.tau_ff)
    rates = cfg.actuators.velocity_feedforward  # else the D terms see the measured rates alone
    if rates:
        dq_ref = at.rows(np.gradient(traj.q_ref, traj.dt_s, axis=0))
        dq_ref[:n_settle] = 0.0
    else:
        dq_ref = np.zeros_like(q_ref)
    dtau_ff = None
    if compensated:  # the rate of the pre-deflection, for the D term
        if rates:
            dtau_ff = at.rows(np.gradient(traj.tau_ff, traj.dt_s, axis=0))
            dtau_ff[:n_settle] = 0.0
        else:
            dtau_ff = np.zeros_like(tau_ff)

    step_of = lambda t_s: plan_step(t_s, cfg)  # noqa: E731
    k_walk = min(step_of(traj.t_walk_start_s), n_total - 1)
    # The walking phase ends at the last touchdown (the end of the last swing).
    k_td = min(max(step_of(traj.t_last_touchdown_s), k_walk), n_total - 1)
    k_plan_end = n_settle + trial_plan_steps(traj, cfg)
    rest_window = max(1, int(round(REST_WINDOW_S / dt)))
    k_rest0 = max(k_plan_end - 2 * rest_window, 0)
    windows = swing_windows(traj.swing_intervals, step_of)
    swing_code = np.zeros(n_total, dtype=np.int8)
    for foot, a, e in windows:
        swing_code[max(a, 0) : min(e, n_total)] = foot + 1
    push_at = np.full(n_total, -1, dtype=np.int32)
    for i, (t_push, _, _, _, dur) in enumerate(cfg.pushes):
        a, e = step_of(t_push), step_of(t_push + dur)
        push_at[max(a, 0) : max(min(e, n_total), 0)] = i
    return Schedule(
        n_settle=n_settle,
        n_total=n_total,
        t_plan=t_plan,
        grid=grid,
        q_ref=q_ref,
        tau_ff=tau_ff,
        dq_ref=dq_ref,
        dtau_ff=dtau_ff,
        k_walk=k_walk,
        k_td=k_td,
        k_plan_end=k_plan_end,
        rest_window=rest_window,
        k_rest0=k_rest0,
        windows=windows,
        swing_code=swing_code,
        push_at=push_at,
        push_forces=[tuple(map(float, p[1:4])) for p in cfg.pushes],
        checks=sorted((step_of(c[1]), c[0], *c[2:]) for c in traj.foothold_checks),
        lifts=sorted(
            (step_of(t0), 0 if side == "L" else 1) for side, t0, _ in traj.swing_intervals
        ),
        plan_base_y=at.rows(traj.base_pos[:, 1:2])[:, 0],
    )


class RestCheck:
    """The end hold's wait for rest, shared by both step loops: at the sample steps of the
    schedule (every ``rest_window`` steps from ``k_rest0``) the loop hands in the whole-body
    CoM, taken before the step is simulated; :meth:`sample` answers whether the trial ends
    there (from the plan's end on, two windows in a row with the CoM's horizontal speed
    below ``SimConfig.rest_speed_mps``)."""

    def __init__(self, sched: Schedule, cfg: SimConfig):
        self.k0, self.window, self.k_end = sched.k_rest0, sched.rest_window, sched.k_plan_end
        self.span_s = sched.rest_window * cfg.timestep_s
        self.rest_mps = cfg.rest_speed_mps
        self.probe_com: tuple[float, float] | None = None
        self.probe_k = -1
        self.below = 0
        self.speed_mps = math.nan
        self.at_rest = False

    def due(self, k: int) -> bool:
        """Whether step ``k`` is a sample step."""
        return k >= self.k0 and (k - self.k0) % self.window == 0

    def sample(self, k: int, com) -> bool:
        """Take the CoM ``com`` [m] (world frame) at sample step ``k``; True: at rest, the
        trial ends before step ``k``."""
        x, y = float(com[0]), float(com[1])
        if self.probe_com is not None:
            px, py = self.probe_com
            self.speed_mps = math.hypot(x - px, y - py) / self.span_s
            self.below = self.below + 1 if self.speed_mps < self.rest_mps else 0
        self.probe_com, self.probe_k = (x, y), k
        self.at_rest = k >= self.k_end and self.below >= 2
        return self.at_rest


def swing_windows(swing_intervals, step_of) -> list[tuple[int, int, int]]:
    """(foot, first step, end step) of the middle 60 % of every swing, where the swing foot
    must be off the ground; foot 0 is L, 1 is R, steps from ``step_of`` (plan time [s] →
    physics step), not clipped to the trial."""
    out = []
    for side, t0, t1 in swing_intervals:
        span = t1 - t0
        out.append((0 if side == "L" else 1, step_of(t0 + 0.2 * span), step_of(t1 - 0.2 * span)))
    return out


class _Interpolation:
    """Linear interpolation at times ``t`` of series sampled on ``grid``: the sample index
    and weight of each time are found once and serve every series of the trial."""

    def __init__(self, t: np.ndarray, grid: np.ndarray):
        self.idx = np.clip(np.searchsorted(grid, t, side="right") - 1, 0, len(grid) - 2)
        self.w = (t - grid[self.idx]) / (grid[self.idx + 1] - grid[self.idx])
        self.w0 = 1.0 - self.w

    def rows(self, values: np.ndarray) -> np.ndarray:
        """Each column of ``values`` (sampled on the grid) at the times:
        ``values[i] (1 − w) + values[i + 1] w`` (compiled, the same bits as numpy's form)."""
        from comanwalk.sim.kernel_math import interp_rows

        values = np.ascontiguousarray(values, dtype=float)
        out = np.empty((self.idx.shape[0], values.shape[1]))
        interp_rows(values, self.idx, self.w0, self.w, out)
        return out
