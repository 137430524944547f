"""Benchmarks (``make bench``): print figures, assert nothing.

* Simulator: µs per simulated step of the full trial loop (contact, actuators, PyBullet) and
  of a raw ``stepSimulation`` of the same model with the same engine settings (no contact
  forces, no actuator torques), their ratio, the real-time factor on one core, and the
  process's peak memory. Each is the median of several repetitions measured in one run.
* Farm (:mod:`comanwalk.bench_learn`, when present): trials per minute with 1 and 2 workers,
  the speed-up, and optionally the wall time of the 120-trial 0.05 m/s experiment
  (``COMANWALK_BENCH_FULL=1``).
* Compare (:mod:`comanwalk.bench_compare`): every method's optimizer cost per trial (2-D and
  5-D, no physics) and a short ``compare`` of all methods on real trials.
"""

from __future__ import annotations

import resource
import statistics
import time

from comanwalk import gait, sim
from comanwalk._pybullet import pb


def bench_simulator(repeats: int = 5, walk_s: float = 4.0) -> dict[str, float]:
    """Median µs per step of the full loop and of the raw engine step."""
    cfg = sim.SimConfig()
    traj = gait.plan(0.10, 0.06, 0.05).trajectory  # a walking trial (contacts change)
    world = sim.get_world(cfg.camera_staff)
    full, raw = [], []
    for _ in range(repeats):
        res = world.run(traj, cfg)
        full.append(1e6 * res.wall_time_s / res.sim_steps)
        world.rebuild(cfg.timestep_s)
        world.set_state(traj.base_pos[0], traj.base_rot0, traj.q_ref[0])
        n = int(walk_s / cfg.timestep_s)
        t0 = time.perf_counter()
        for _ in range(n):
            pb.stepSimulation(physicsClientId=world.cid)
        raw.append(1e6 * (time.perf_counter() - t0) / n)
    f, r = statistics.median(full), statistics.median(raw)
    return {
        "full_us_per_step": f,
        "raw_us_per_step": r,
        "ratio": f / r,
        "real_time_factor": 1e6 * cfg.timestep_s / f,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def main() -> None:
    s = bench_simulator()
    print("simulator (dt = 0.25 ms, walking trial 0.10 m step, 0.06 m sway, 0.05 m/s):")
    print(f"  full loop        {s['full_us_per_step']:7.1f} µs/step (median of 5)")
    print(f"  raw stepSimulation {s['raw_us_per_step']:5.1f} µs/step (same model and settings)")
    print(f"  ratio            {s['ratio']:7.2f}×   (target ≤ 2.5×)")
    print(f"  real-time factor {s['real_time_factor']:7.2f}    (one core)")
    print(f"  peak memory      {s['peak_rss_mb']:7.0f} MB")
    from comanwalk import bench_compare, bench_learn

    bench_learn.main([])
    bench_compare.main([])


if __name__ == "__main__":
    main()
