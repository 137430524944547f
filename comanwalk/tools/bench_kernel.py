"""The compiled step loop against the Python reference loop, on a fixed gait set.

:mod:`comanwalk.sim.kernel` must simulate exactly what the Python loop of
:mod:`comanwalk.sim.reference` (``loop="reference"`` of
:meth:`comanwalk.sim.world.World.run`) simulates. This module holds the
fixed set of gaits that shows it — both speeds of the paper, walks, creeps, shuffles,
falls and infeasible plans, plus the options that take other branches of the loop (a push,
integral action, link damping, the camera staff, the compensated and link servos) — and
compares every measure of a :class:`comanwalk.outcome.result.TrialResult` between the two
loops. ``tests/sim/test_kernel.py`` runs a sample of it in ``make test``; the whole set runs
with::

    python -m comanwalk.tools.bench_kernel            # all gaits, a table and the largest
    differences

Prints, per gait, the outcome (walk / creep / shuffle / fall / infeasible, as
:mod:`comanwalk.outcome.criteria` defines walking), the fields that differ (none expected) and the
µs per step of both loops; then a summary line. Asserts nothing; exits 1 if any field
differs, so a script can use it.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import sys
from dataclasses import dataclass, field

from comanwalk import config as cfgmod
from comanwalk.gait.planner import GaitInfeasible
from comanwalk.outcome.criteria import outcome_of
from comanwalk.outcome.result import TrialResult
from comanwalk.runs.trial import plan_for
from comanwalk.sim.world import get_world

#: Fields of a TrialResult that are not measures of the trial.
_NOT_MEASURES = {"wall_time_s", "traces"}


@dataclass(frozen=True)
class Gait:
    """One member of the gait set: θ at a desired speed, and config overrides."""

    speed_mps: float
    step_size_m: float
    sway_m: float
    overrides: dict = field(default_factory=dict)
    note: str = ""

    def config(self) -> cfgmod.Config:
        """The default configuration with this gait's overrides."""
        cfg = cfgmod.Config()
        return cfgmod.with_overrides(cfg, self.overrides) if self.overrides else cfg

    @property
    def label(self) -> str:
        extra = f" {self.note}" if self.note else ""
        return f"V={self.speed_mps:.2f} L={self.step_size_m:.3f} A={self.sway_m:.3f}{extra}"


_COMPENSATED = {"sim": {"actuators": {"servo": "compensated"}}}
_LINK = {"sim": {"actuators": {"servo": "link"}}}


def gait_set() -> list[Gait]:
    """The fixed set: 8 step sizes × 2 sways at each of the paper's two speeds (32 gaits,
    the paper's servo), then 10 gaits with options that exercise the rest of the loop
    (among them 4 with the link servo: both speeds, with link damping, without K_i)."""
    gaits = [
        Gait(v, step, sway)
        for v in (0.05, 0.15)
        for step in (0.01, 0.02, 0.03, 0.05, 0.07, 0.10, 0.12, 0.14)
        for sway in (0.03, 0.06)
    ]
    push = {"sim": {"pushes": [[2.0, 30.0, 10.0, 0.0, 0.1]]}}
    gaits += [
        Gait(0.05, 0.10, 0.06, push, "push 30 N"),
        Gait(0.05, 0.05, 0.05, {"sim": {"actuators": {"ki_nm_per_rad_s": 200.0}}}, "K_i 200"),
        Gait(
            0.05,
            0.03,
            0.05,
            {"sim": {"actuators": {"link_damping_nms_per_rad": 100.0, "kd_nms_per_rad": 50.0}}},
            "K_l 100",
        ),
        Gait(0.05, 0.08, 0.05, {"sim": {"camera_staff": True}}, "camera staff"),
        Gait(0.05, 0.10, 0.06, _COMPENSATED, "compensated servo"),
        Gait(0.15, 0.10, 0.05, _COMPENSATED, "compensated servo"),
        Gait(0.05, 0.05, 0.05, _LINK, "link servo"),
        Gait(0.15, 0.10, 0.05, _LINK, "link servo at 0.15 m/s"),
        Gait(
            0.05,
            0.03,
            0.05,
            {"sim": {"actuators": {"servo": "link", "link_damping_nms_per_rad": 100.0}}},
            "link servo, K_l 100",
        ),
        Gait(
            0.05,
            0.10,
            0.06,
            {"sim": {"actuators": {"servo": "link", "ki_nm_per_rad_s": 0.0}}},
            "link servo, K_i 0",
        ),
        Gait(
            0.05,
            0.03,
            0.05,
            {"sim": {"actuators": {"velocity_feedforward": False}}},
            "no velocity feed-forward",
        ),
        Gait(
            0.05,
            0.10,
            0.06,
            {"sim": {"actuators": {"servo": "compensated", "velocity_feedforward": False}}},
            "compensated servo, no velocity feed-forward",
        ),
    ]
    return gaits


def outcome(res: TrialResult, step_size_m: float) -> str:
    """walk / creep / shuffle / fall / infeasible of one result of a gait of step size
    ``step_size_m`` [m] (see :mod:`comanwalk.outcome.criteria`)."""
    return outcome_of({**res.to_dict(), "step_size_m": step_size_m})


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def compare(gait: Gait, traces: bool = False) -> dict:
    """Simulate ``gait`` with both loops; the outcome, the fields that differ and, for
    numbers, the largest absolute difference, and both loops' µs per step."""
    cfg = gait.config()
    try:
        traj = plan_for(gait.step_size_m, gait.sway_m, gait.speed_mps, cfg).trajectory
    except GaitInfeasible:
        return {"gait": gait, "outcome": "infeasible", "diffs": {}, "us_ref": math.nan}
    world = get_world(cfg.sim.camera_staff)
    ref = world.run(traj, cfg.sim, traces=traces, loop="reference")
    ker = world.run(traj, cfg.sim, traces=traces, loop="kernel")
    if world._capi is None:
        raise RuntimeError(f"the compiled loop cannot run here: {world._capi_error}")
    diffs = {}
    for f in dataclasses.fields(TrialResult):
        if f.name in _NOT_MEASURES:
            continue
        a, b = getattr(ref, f.name), getattr(ker, f.name)
        if not _same(a, b):
            diffs[f.name] = abs(a - b) if isinstance(a, float) else (a, b)
    out = {
        "gait": gait,
        "outcome": outcome(ref, gait.step_size_m),
        "outcome_kernel": outcome(ker, gait.step_size_m),
        "diffs": diffs,
        "us_ref": 1e6 * ref.wall_time_s / ref.sim_steps,
        "us_kernel": 1e6 * ker.wall_time_s / ker.sim_steps,
        "steps": ref.sim_steps,
    }
    if traces:
        out["traces"] = (ref.traces, ker.traces)
    return out


# -- where a compiled step's time goes --------------------------------------------------
def _profile_kernels():
    """Compiled loops that issue one kind of engine call ``n`` times (built on first use)."""
    import numpy as np
    from numba import njit

    from comanwalk.sim import capi, kernel

    @njit
    def state(client, body, n, feet):
        ptrs = np.zeros(4, dtype=np.int64)
        qbuf = np.empty(22)
        ubuf = np.empty(21)
        buf = np.empty((2, capi.LINK_STATE_DOUBLES))
        for _ in range(n):
            cmd = capi.request_state(client, body)
            capi.request_link_velocity(cmd, 1)
            capi.request_forward_kinematics(cmd, 1)
            st = capi.submit(client, cmd)
            capi.status_actual_state(st, 0, 0, 0, 0, ptrs.ctypes.data + 8, ptrs.ctypes.data + 16, 0)
            kernel._memcpy(qbuf.ctypes.data, ptrs[1], 8 * 22)
            kernel._memcpy(ubuf.ctypes.data, ptrs[2], 8 * 21)
            for fi in range(2):
                capi.link_state(client, st, feet[fi], buf[fi].ctypes.data)

    @njit
    def wrenches(client, body, n, feet):
        v = np.zeros(3)
        for _ in range(n):
            for fi in range(2):
                kernel.send_wrench(client, body, feet[fi], v, v, v)

    @njit
    def torques(client, body, n, u_index):
        for _ in range(n):
            cmd = capi.joint_control_command(client, body, capi.CONTROL_MODE_TORQUE)
            for j in range(u_index.size):
                capi.set_joint_torque(cmd, u_index[j], 0.0)
            capi.submit(client, cmd)

    @njit
    def steps(client, n):
        for _ in range(n):
            capi.submit(client, capi.step_command(client))

    return state, wrenches, torques, steps


def profile(
    n: int = 20_000, repeats: int = 5, gait_args: tuple = (0.036, 0.036, 0.05)
) -> dict[str, float]:
    """µs per call of each engine call the compiled loop makes per step (each timed alone in
    a compiled loop of ``n`` calls, on the robot released from the plan's first pose), and
    the full compiled step of a trial of ``gait_args`` (step [m], sway [m], speed [m/s]);
    the remainder is the kernel's own arithmetic and bookkeeping. Each figure is the
    smallest of ``repeats`` measurements: on a shared machine noise only adds time, and a
    difference of medians can come out negative."""
    import time

    import numpy as np

    from comanwalk.gait import planner as gait
    from comanwalk.robot import model
    from comanwalk.sim import world as sim
    from comanwalk.sim.config import SimConfig

    state, wrenches, torques, steps = _profile_kernels()
    world = sim.get_world()
    cfg = SimConfig()
    traj = gait.plan(*gait_args).trajectory
    feet = np.array([model.FOOT_LINK_INDEX["L"], model.FOOT_LINK_INDEX["R"]], dtype=np.int64)
    parts = (
        ("state request (1) + reads", state, 2, feet),
        ("foot wrenches (4 commands)", wrenches, 2, feet),
        ("joint torques (1 command)", torques, 2, None),
        ("stepSimulation (1)", steps, 1, None),
    )
    best: dict[str, float] = {}
    for _ in range(repeats):
        full = world.run(traj, cfg)
        total = 1e6 * full.wall_time_s / full.sim_steps
        best["total"] = min(best.get("total", total), total)
        handle, _, _, u_index = world._capi
        for name, fn, at, extra in parts:
            world.rebuild(cfg.timestep_s)
            world.set_state(traj.base_pos[0], traj.base_rot0, traj.q_ref[0])
            if at == 1:
                call_args = [handle, 0]
            else:
                call_args = [handle, world.body, 0, u_index if extra is None else extra]
            fn(*call_args)  # compile
            call_args[at] = n
            t0 = time.perf_counter()
            fn(*call_args)
            us = 1e6 * (time.perf_counter() - t0) / n
            best[name] = min(best.get(name, us), us)
    total = best.pop("total")
    out = dict(best)
    out["kernel arithmetic and the rest"] = total - sum(best.values())
    out["compiled step (the trial)"] = total
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--limit", type=int, default=0, help="only the first N gaits")
    args = ap.parse_args(argv)
    gaits = gait_set()
    if args.limit:
        gaits = gaits[: args.limit]
    rows = []
    print(f"{'gait':40s} {'outcome':10s} {'steps':>6s} {'ref µs':>7s} {'kernel µs':>9s}  differs")
    for g in gaits:
        r = compare(g)
        rows.append(r)
        differ = ", ".join(sorted(r["diffs"])) or "-"
        if r["outcome"] == "infeasible":
            print(f"{g.label:40s} {'infeasible':10s} {'':>6s} {'':>7s} {'':>9s}  -")
            continue
        print(
            f"{g.label:40s} {r['outcome']:10s} {r['steps']:6d} {r['us_ref']:7.1f} "
            f"{r['us_kernel']:9.1f}  {differ}"
        )
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["outcome"]] = counts.get(r["outcome"], 0) + 1
    simulated = [r for r in rows if r["outcome"] != "infeasible"]
    differing = [r for r in rows if r["diffs"]]
    flips = [r for r in simulated if r["outcome"] != r["outcome_kernel"]]
    ratio = statistics.median(r["us_ref"] / r["us_kernel"] for r in simulated)
    print(
        f"{len(rows)} gaits ({', '.join(f'{v} {k}' for k, v in sorted(counts.items()))}); "
        f"{len(differing)} with a differing field, {len(flips)} outcome flips; "
        f"median speed-up of the loop {ratio:.1f}×"
    )
    return 1 if differing else 0


if __name__ == "__main__":
    sys.exit(main())
