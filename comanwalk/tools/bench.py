"""Benchmarks (``make bench``): print figures, assert nothing.

* Simulator: µs per simulated step of the full trial loop — the compiled loop
  (:mod:`comanwalk.sim.kernel`, the default) and the Python reference loop — and of a raw
  ``stepSimulation`` of the same model with the same engine settings (no contact forces, no
  actuator torques), the compiled loop's ratio to the raw step, the real-time factor on one
  core and the process's peak memory. Each is the median of several repetitions measured
  in one run. Then where a compiled step's time goes (:func:`comanwalk.tools.bench_kernel.profile`)
  and how a trial's wall time grows with its length (2, 4, 8, 16 steps).
* Farm (:mod:`comanwalk.tools.bench_learn`): trials per minute with 1 and 2 workers, the
  speed-up, and optionally the wall time of the 120-trial 0.05 m/s experiment
  (``COMANWALK_BENCH_FULL=1``).
* Compare (:mod:`comanwalk.tools.bench_compare`): every method's optimizer cost per trial (2-D and
  5-D, no physics) and a short ``compare`` of all methods on real trials.
"""

from __future__ import annotations

import os
import resource
import statistics
import time

from comanwalk.gait import planner as gait
from comanwalk.sim import world as sim
from comanwalk.sim._pybullet import pb
from comanwalk.sim.config import SimConfig


def bench_simulator(repeats: int = 5, walk_s: float = 4.0) -> dict[str, float]:
    """Median µs per step of the compiled loop, the Python loop and the raw engine step."""
    cfg = SimConfig()
    traj = gait.plan(0.10, 0.06, 0.05).trajectory  # a walking trial (contacts change)
    world = sim.get_world(cfg.camera_staff)
    world.run(traj, cfg)  # load the compiled loop
    full, ref, raw, raw_before = [], [], [], []
    for i in range(repeats):
        res = world.run(traj, cfg, loop="kernel")
        full.append(1e6 * res.wall_time_s / res.sim_steps)
        if i < max(1, repeats // 2):  # the slow loop fewer times
            res = world.run(traj, cfg, loop="reference")
            ref.append(1e6 * res.wall_time_s / res.sim_steps)
        for all_shapes, out in ((False, raw), (True, raw_before)):
            world.rebuild(cfg.timestep_s, all_shapes=all_shapes)
            world.set_state(traj.base_pos[0], traj.base_rot0, traj.q_ref[0])
            n = int(walk_s / cfg.timestep_s)
            t0 = time.perf_counter()
            for _ in range(n):
                pb.stepSimulation(physicsClientId=world.cid)
            out.append(1e6 * (time.perf_counter() - t0) / n)
    f, p, r = statistics.median(full), statistics.median(ref), statistics.median(raw)
    return {
        "full_us_per_step": f,
        "reference_us_per_step": p,
        "raw_us_per_step": r,
        "raw_before_us_per_step": statistics.median(raw_before),
        "ratio": f / r,
        "reference_ratio": p / r,
        "real_time_factor": 1e6 * cfg.timestep_s / f,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "repeats": repeats,
        "loop": "kernel" if world._capi is not None else f"reference ({world._capi_error})",
    }


def trial_length_table(n_steps=(2, 4, 8, 16), repeats: int = 3) -> list[dict]:
    """Wall time of one walking trial (0.10 m step, 0.06 m sway, 0.05 m/s) against its number
    of steps: simulated steps, median wall time of the simulation [s], µs per simulated
    step, and the median time of its plan (pattern, preview control, IK) [s]."""
    from comanwalk.gait.planner import GaitConfig

    world = sim.get_world()
    cfg = SimConfig()
    rows = []
    for n in n_steps:
        plans = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            traj = gait.plan(0.10, 0.06, 0.05, GaitConfig(n_steps=n)).trajectory
            plans.append(time.perf_counter() - t0)
        walls, steps, fell = [], 0, False
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = world.run(traj, cfg)
            walls.append(time.perf_counter() - t0)
            steps, fell = res.sim_steps, res.fell
        w = statistics.median(walls)
        rows.append(
            {
                "n_steps": n,
                "sim_steps": steps,
                "wall_s": w,
                "us_per_step": 1e6 * w / steps,
                "plan_s": statistics.median(plans),
                "fell": fell,
            }
        )
    return rows


def plot(sim_figures: dict, profile: dict, lengths: list[dict], path) -> None:
    """docs/performance.png: where a step's time goes before and after the compiled loop,
    and a trial's wall time against its length."""
    import numpy as np

    from comanwalk.figures.kit import new_figure

    fig, (ax1, ax2) = new_figure(figsize=(11, 4.2), ncols=2)
    parts = [k for k in profile if k != "compiled step (walking trial)"]
    colors = ["#4c72b0", "#dd8452", "#55a868", "#8172b3", "#c44e52"]
    bottom = 0.0
    for name, color in zip(parts, colors, strict=False):
        ax1.bar(1, profile[name], bottom=bottom, color=color, label=name)
        bottom += profile[name]
    ax1.bar(0, sim_figures["reference_us_per_step"], color="#999999", label="Python loop (all)")
    ax1.bar(2, sim_figures["raw_us_per_step"], color=colors[0])
    ax1.set_xticks(
        [0, 1, 2], ["Python loop\n(before)", "compiled loop\n(after)", "raw\nstepSimulation"]
    )
    ax1.set_ylabel("µs per 0.25 ms step")
    ax1.set_title(
        f"one step: {sim_figures['reference_ratio']:.1f}× → "
        f"{sim_figures['ratio']:.2f}× the raw step"
    )
    ax1.legend(fontsize=7, loc="upper right")
    steps = np.array([r["sim_steps"] for r in lengths], dtype=float)
    wall = np.array([r["wall_s"] for r in lengths])
    ax2.plot(steps / 1e3, wall, "o-", label="measured")
    slope, icpt = np.polyfit(steps, wall, 1)
    ax2.plot(
        steps / 1e3,
        slope * steps + icpt,
        "--",
        color="gray",
        label=f"fit: {1e6 * slope:.1f} µs/step + {icpt:.2f} s",
    )
    for r in lengths:
        ax2.annotate(
            f"{r['n_steps']} steps",
            (r["sim_steps"] / 1e3, r["wall_s"]),
            textcoords="offset points",
            xytext=(5, -12),
            fontsize=8,
        )
    ax2.set_xlabel("simulated physics steps [thousands]")
    ax2.set_ylabel("wall time of one trial [s]")
    ax2.set_title("a walking trial (0.10 m, 0.06 m, 0.05 m/s) against its length")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> None:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m comanwalk.tools.bench", description=__doc__)
    ap.add_argument("--plot", metavar="PNG", help="also draw the simulator figures to PNG")
    ap.add_argument("--simulator-only", action="store_true", help="skip the farm and compare")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    s = bench_simulator()
    print(
        f"simulator (dt = 0.25 ms, walking trial 0.10 m step, 0.06 m sway, 0.05 m/s; "
        f"load average {load:.2f} on {os.cpu_count()} CPUs), medians of {s['repeats']}:"
    )
    print(f"  compiled loop      {s['full_us_per_step']:7.1f} µs/step  ({s['loop']})")
    print(f"  Python loop        {s['reference_us_per_step']:7.1f} µs/step  (loop='reference')")
    print(f"  raw stepSimulation {s['raw_us_per_step']:7.1f} µs/step  (same model and settings)")
    print(
        f"  raw step, shapes loaded {s['raw_before_us_per_step']:7.1f} µs/step  (the load "
        "before collision and visual shapes were skipped)"
    )
    print(
        f"  ratio              {s['ratio']:7.2f}×   (target ≤ 2.0×; Python loop "
        f"{s['reference_ratio']:.2f}×)"
    )
    print(f"  real-time factor   {s['real_time_factor']:7.2f}    (one core)")
    print(f"  peak memory        {s['peak_rss_mb']:7.0f} MB")
    from comanwalk.tools import bench_kernel

    prof = bench_kernel.profile()
    lengths = trial_length_table()
    print("  where a compiled step goes (µs, engine calls timed alone in compiled loops):")
    for name, us in prof.items():
        print(f"    {name:34s} {us:6.1f}")
    print("trial length (one walking trial, median of 3):")
    print("  steps  sim steps   wall s   µs/step   plan s")
    for row in lengths:
        print(
            f"  {row['n_steps']:5d}  {row['sim_steps']:9d}  {row['wall_s']:7.2f}  "
            f"{row['us_per_step']:8.1f}  {row['plan_s']:7.2f}{'  (fell)' if row['fell'] else ''}"
        )
    if args.plot:
        plot(s, prof, lengths, args.plot)
        print(f"  figure: {args.plot}")
    if args.simulator_only:
        return
    from comanwalk.tools import bench_compare, bench_learn

    bench_learn.main([])
    bench_compare.main([])


if __name__ == "__main__":
    main()
