"""The integral gain of the paper's servo: standing drift and tracking against K_i
(``python -m comanwalk.tools.bench_servo``).

The paper's joint servo is a "decentralized PID" on the motor positions (§3) and it prints no
gains. This study measures, for the paper servo (q_m,ref = q_ref, no feed-forward) and a
range of K_i, what an integral term does:

* **standing** (the initial posture held for ``--stand`` s): whether it falls, the trunk
  pitch drift between t = 1 s and the end [mrad], the trunk pitch oscillation over the last
  second (peak to peak) [mrad], the motor tracking error |q_m − q_ref| and the link error
  |q − q_ref| at the end (RMS over the 15 joints) [mrad];
* **tracking while walking** (a fixed set of gaits at the paper's two speeds): the RMS motor
  and link tracking errors over the walk [mrad], compared over the gaits that no K_i lets
  fall, and, for the record only, whether it fell.

K_i is chosen by :func:`choose_ki` from the standing and tracking numbers alone, never from
which gaits fall or how a result compares with the paper's: the largest K_i of the scan
whose standing oscillation stays within :data:`MAX_STAND_OSCILLATION_MRAD` and drift within
:data:`MAX_STAND_DRIFT_MRAD`, provided it lowers the walking motor tracking error by at
least :data:`MIN_TRACKING_GAIN` against K_i = 0; otherwise 0.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from comanwalk import config as cfgmod
from comanwalk.gait.planner import GaitInfeasible
from comanwalk.runs.trial import plan_for, standing_for
from comanwalk.sim.world import simulate

#: The K_i values scanned [N·m/(rad·s)].
KI_SCAN = (0.0, 30.0, 100.0, 300.0, 1000.0, 3000.0)
#: Walking gaits tracked: (V_d [m/s], step size [m], sway [m]).
TRACKING_GAITS = ((0.05, 0.02, 0.04), (0.05, 0.05, 0.05), (0.15, 0.05, 0.05), (0.15, 0.10, 0.05))
#: Standing acceptance: trunk pitch drift from t = 1 s to the end [mrad].
MAX_STAND_DRIFT_MRAD = 5.0
#: Standing acceptance: trunk pitch oscillation (peak to peak) over the last second [mrad].
MAX_STAND_OSCILLATION_MRAD = 2.0
#: An integral term must lower the walking motor tracking error by this fraction.
MIN_TRACKING_GAIN = 0.10


def _cfg(ki: float, servo: str = "paper") -> cfgmod.Config:
    return cfgmod.with_overrides(
        cfgmod.Config(), {"sim": {"actuators": {"servo": servo, "ki_nm_per_rad_s": ki}}}
    )


def _rms_mrad(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a**2)) * 1e3) if a.size else math.nan


def standing(ki: float, duration_s: float = 5.0, servo: str = "paper") -> dict:
    """Hold the initial posture for ``duration_s`` with the given K_i; the standing numbers."""
    cfg = _cfg(ki, servo)
    traj = standing_for(duration_s, cfg)
    res = simulate(traj, cfg.sim, traces=True)
    tr = res.traces
    t = tr["t"] - cfg.sim.settle_s
    pitch = tr["base_rpy"][:, 1]
    late = t >= t[-1] - 1.0
    i1 = int(np.searchsorted(t, 1.0))
    return {
        "fell": bool(res.fell),
        "pitch_drift_mrad": float((pitch[-1] - pitch[min(i1, len(pitch) - 1)]) * 1e3),
        "pitch_oscillation_mrad": float(np.ptp(pitch[late]) * 1e3),
        "max_trunk_tilt_rad": float(res.max_trunk_tilt_rad),
        "motor_error_mrad": _rms_mrad(tr["qm"][-1] - tr["q_ref"][-1]),
        "link_error_mrad": _rms_mrad(tr["q"][-1] - tr["q_ref"][-1]),
    }


def tracking(ki: float, speed_mps: float, step_m: float, sway_m: float, servo="paper") -> dict:
    """Walk one gait with the given K_i; RMS tracking errors over the walk [mrad]."""
    cfg = _cfg(ki, servo)
    try:
        gp = plan_for(step_m, sway_m, speed_mps, cfg)
    except GaitInfeasible:
        return {"fell": None, "motor_error_mrad": math.nan, "link_error_mrad": math.nan}
    res = simulate(gp.trajectory, cfg.sim, traces=True)
    tr = res.traces
    t = tr["t"] - cfg.sim.settle_s
    walk = t >= gp.trajectory.t_walk_start_s
    return {
        "fell": bool(res.fell),
        "speed_mps": float(res.speed_mps),
        "motor_error_mrad": _rms_mrad(tr["qm"][walk] - tr["q_ref"][walk]),
        "link_error_mrad": _rms_mrad(tr["q"][walk] - tr["q_ref"][walk]),
    }


def study(ki_values=KI_SCAN, stand_s: float = 5.0, servo: str = "paper") -> list[dict]:
    """Every K_i of the scan: its standing numbers and its tracking of each gait.

    The walking errors ``walk_motor_error_mrad`` / ``walk_link_error_mrad`` are the means
    over the gaits that no K_i of the scan let fall (a trial cut short by a fall tracks a
    shorter, different stretch and would not compare)."""
    rows = [
        {
            "ki_nm_per_rad_s": float(ki),
            "standing": standing(ki, stand_s, servo),
            "walks": [tracking(ki, *g, servo=servo) for g in TRACKING_GAITS],
        }
        for ki in ki_values
    ]
    common = [
        i for i in range(len(TRACKING_GAITS)) if all(r["walks"][i]["fell"] is False for r in rows)
    ]
    for r in rows:
        for key in ("motor_error_mrad", "link_error_mrad"):
            vals = [r["walks"][i][key] for i in common]
            r[f"walk_{key}"] = float(np.mean(vals)) if vals else math.nan
        r["compared_gaits"] = [list(TRACKING_GAITS[i]) for i in common]
    return rows


def acceptable_standing(row: dict) -> bool:
    """Standing without a fall, drift or sustained oscillation (the thresholds above)."""
    s = row["standing"]
    return (
        not s["fell"]
        and abs(s["pitch_drift_mrad"]) <= MAX_STAND_DRIFT_MRAD
        and s["pitch_oscillation_mrad"] <= MAX_STAND_OSCILLATION_MRAD
    )


def choose_ki(rows: list[dict]) -> float:
    """The rule of the module docstring: the largest K_i that stands acceptably and lowers
    the walking motor tracking error by :data:`MIN_TRACKING_GAIN`; else 0."""
    base = next(r for r in rows if r["ki_nm_per_rad_s"] == 0.0)
    best = 0.0
    for r in rows:
        gain = 1.0 - r["walk_motor_error_mrad"] / base["walk_motor_error_mrad"]
        if acceptable_standing(r) and gain >= MIN_TRACKING_GAIN:
            best = max(best, r["ki_nm_per_rad_s"])
    return best


def format_table(rows: list[dict]) -> str:
    head = "K_i      stand: fell drift osc  motor link [mrad] | walk: motor link [mrad]  falls"
    lines = [head]
    for r in rows:
        s = r["standing"]
        falls = sum(1 for w in r["walks"] if w["fell"])
        lines.append(
            f"{r['ki_nm_per_rad_s']:<8g} {'yes' if s['fell'] else 'no':>10} "
            f"{s['pitch_drift_mrad']:6.2f} {s['pitch_oscillation_mrad']:5.2f} "
            f"{s['motor_error_mrad']:6.2f} {s['link_error_mrad']:5.1f}      |"
            f" {r['walk_motor_error_mrad']:11.2f} {r['walk_link_error_mrad']:5.1f}"
            f"  {falls:>10}/{len(r['walks'])}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m comanwalk.tools.bench_servo", description=__doc__)
    ap.add_argument("--stand", type=float, default=5.0, help="standing time [s]")
    ap.add_argument(
        "--servo", default="paper", help="paper (default), compensated or link (the same study)"
    )
    ap.add_argument("--json", help="also write the rows to this JSON file")
    args = ap.parse_args(argv)
    rows = study(stand_s=args.stand, servo=args.servo)
    print(format_table(rows))
    ki = choose_ki(rows)
    print(f"chosen K_i = {ki:g} N·m/(rad·s) (rule: comanwalk.tools.bench_servo.choose_ki)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "chosen_ki": ki}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
