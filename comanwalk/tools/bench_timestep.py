"""What limits the physics timestep on this model, measured.

The default timestep is 0.25 ms. A larger one would make every trial cheaper, but only if it
changes nothing. This study measures, with the compiled loop:

1. **Standing** 3 s at several timesteps: the standard deviation of the summed vertical
   contact force over the last second (as a fraction of the weight; the standing test's
   bound is 1 %), the range of the Waist's pitch over that second, and whether it fell.
2. **Which part limits it**, at the first timestep that chatters: the same standing test
   with, one at a time, (a) the harmonic-drive springs of the stiff joints 10× softer and
   (b) the ground's springs and dampers (K_G, K_F, D_G, D_F) 4× softer. These are diagnostic
   models only — never used for results: the one whose change removes the chatter names the
   limit.
3. **The gait set** of :mod:`comanwalk.tools.bench_kernel` at each timestep: how many outcomes
   (walk / creep / shuffle / fall / infeasible) differ from those at 0.25 ms, and the
   largest change of the achieved speed among gaits with the same outcome.

Prints the tables; asserts nothing. ``--quick`` uses every fourth gait of the set.

    python -m comanwalk.tools.bench_timestep [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from comanwalk.gait.planner import GaitInfeasible, standing_trajectory
from comanwalk.robot import model
from comanwalk.runs.trial import plan_for
from comanwalk.sim.config import SimConfig
from comanwalk.sim.world import get_world
from comanwalk.tools.bench_kernel import gait_set, outcome

TIMESTEPS_S = (0.00025, 0.000333, 0.0004, 0.0005, 0.001)


def standing(cfg: SimConfig, duration_s: float = 3.0) -> dict:
    """Force chatter, pitch range and fall of ``duration_s`` of standing."""
    traj = standing_trajectory(duration_s)
    cfg = dataclasses.replace(cfg, trace_every=1)
    res = get_world().run(traj, cfg, traces=True)
    tr = res.traces
    weight = model.total_mass_kg() * model.GRAVITY_MPS2
    t = tr["t"]
    last = t >= t[-1] - 1.0 if len(t) else np.zeros(0, dtype=bool)
    fz = tr["foot_fz"].sum(axis=1)[last] if last.any() else np.array([math.nan])
    pitch = tr["base_rpy"][last, 1] if last.any() else np.array([math.nan])
    return {
        "fell": res.fell,
        "reason": res.fall_reason,
        "force_std": float(np.std(fz) / weight),
        "pitch_range_rad": float(np.ptp(pitch)),
    }


def _sim_with(dt: float, **changes) -> SimConfig:
    base = SimConfig()
    return dataclasses.replace(base, timestep_s=dt, **changes)


def diagnostics(dt: float) -> dict[str, dict]:
    """Standing at ``dt`` with the model as it is and with each suspect softened."""
    base = SimConfig()
    act = dataclasses.replace(
        base.actuators,
        drive_stiffness_nm_per_rad=base.actuators.drive_stiffness_nm_per_rad / 10.0,
    )
    g = base.ground
    ground = dataclasses.replace(
        g,
        normal_stiffness_n_per_m=g.normal_stiffness_n_per_m / 4,
        tangential_stiffness_n_per_m=g.tangential_stiffness_n_per_m / 4,
        normal_damping_ns_per_m=g.normal_damping_ns_per_m / 4,
        tangential_damping_ns_per_m=g.tangential_damping_ns_per_m / 4,
    )
    return {
        "model as it is": standing(_sim_with(dt)),
        "stiff drives 10x softer": standing(_sim_with(dt, actuators=act)),
        "ground 4x softer": standing(_sim_with(dt, ground=ground)),
    }


def gait_outcomes(dt: float, gaits) -> list[tuple[str, float]]:
    """(outcome, achieved speed) of each gait at timestep ``dt``."""
    out = []
    for g in gaits:
        cfg = g.config()
        cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, timestep_s=dt))
        try:
            traj = plan_for(g.step_size_m, g.sway_m, g.speed_mps, cfg).trajectory
        except GaitInfeasible:
            out.append(("infeasible", 0.0))
            continue
        res = get_world(cfg.sim.camera_staff).run(traj, cfg.sim)
        out.append((outcome(res), res.speed_mps))
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="every fourth gait of the set")
    args = ap.parse_args(argv)
    print("standing 3 s (last second): force std / weight, Waist pitch range")
    print(f"  {'dt ms':>6s}  {'force std':>9s}  {'pitch rad':>9s}  fell")
    chatter_dt = None
    for dt in TIMESTEPS_S:
        r = standing(_sim_with(dt))
        print(
            f"  {1e3 * dt:6.3f}  {r['force_std']:9.2e}  {r['pitch_range_rad']:9.2e}  "
            f"{r['reason'] if r['fell'] else '-'}"
        )
        if chatter_dt is None and (r["fell"] or r["force_std"] > 0.01):
            chatter_dt = dt
    if chatter_dt is not None:
        print(f"what limits it, standing at dt = {1e3 * chatter_dt:.3f} ms (diagnostic models):")
        for name, r in diagnostics(chatter_dt).items():
            print(
                f"  {name:26s} force std {r['force_std']:9.2e}  pitch range "
                f"{r['pitch_range_rad']:9.2e}  {r['reason'] if r['fell'] else '-'}"
            )
    gaits = gait_set()[:: 4 if args.quick else 1]
    ref = gait_outcomes(TIMESTEPS_S[0], gaits)
    print(f"gait set ({len(gaits)} gaits): outcomes against dt = 0.25 ms")
    for dt in TIMESTEPS_S[1:]:
        got = gait_outcomes(dt, gaits)
        flips = [
            f"{g.label} {a[0]}→{b[0]}"
            for g, a, b in zip(gaits, ref, got, strict=True)
            if a[0] != b[0]
        ]
        dv = [abs(a[1] - b[1]) for a, b in zip(ref, got, strict=True) if a[0] == b[0]]
        print(
            f"  dt {1e3 * dt:6.3f} ms: {len(flips)} of {len(gaits)} outcomes differ; largest "
            f"|ΔV| among the others {max(dv) if dv else 0.0:.4f} m/s"
        )
        for f in flips:
            print(f"      {f}")


if __name__ == "__main__":
    main()
