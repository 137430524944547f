"""The derivative and integral gains of the paper's servo: standing drift and tracking
against K_d and K_i, for each drive and D-term form (``python -m comanwalk.tools.bench_servo``).

The paper's joint servo is a "decentralized PID" on the motor positions (§3) and it prints no
gains. This study measures, for the paper servo (q_m,ref = q_ref, no feed-forward) and a
range of K_i, what an integral term does:

* **standing** (the initial posture held for ``--stand`` s): whether it falls, the trunk
  pitch drift between t = 1 s and the end [mrad], the trunk pitch oscillation over the last
  second (peak to peak) [mrad], the motor tracking error |q_m − q_ref| and the link error
  |q − q_ref| at the end (RMS over the 15 joints) [mrad];
* **tracking while walking** (a fixed set of gaits at the paper's two speeds): the RMS motor
  and link tracking errors over the walk [mrad], compared on the stretch of each walk that
  every gain of the scan walked (up to the earliest fall), and, for the record only, whether
  it fell.

The gains are chosen from the standing and tracking numbers alone, never from which gaits
fall or how a result compares with the paper's, in two scans written down before any search
ran:

1. **K_d** (:func:`choose_kd`, K_i = 0): of :data:`KD_SCAN`, the K_d with the smallest walking
   motor tracking error among those whose standing oscillation stays within
   :data:`MAX_STAND_OSCILLATION_MRAD` and drift within :data:`MAX_STAND_DRIFT_MRAD`;
2. **K_i** (:func:`choose_ki`, at that K_d): the largest K_i of :data:`KI_SCAN` that stands
   the same way and lowers the walking motor tracking error by at least
   :data:`MIN_TRACKING_GAIN` against K_i = 0; otherwise 0.

The gains are the servo's demand per error in N·m-equivalents (``kp_nm_per_rad``, …). With
the voltage drive the PID's output is a voltage, and its gains are these times R / (ρ K_t)
= 0.162 V/(N·m): K_p = 1000 N·m/rad is 162 V/rad, the same stall stiffness
(:mod:`comanwalk.physics.actuators`, "Drive"). ``--drive`` and ``--no-velocity-ff`` pick the
drive and the D-term form studied; K_p stays at the torque drive's 1000 N·m/rad (162 V/rad).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from comanwalk import config as cfgmod
from comanwalk.gait.planner import GaitInfeasible
from comanwalk.robot import model
from comanwalk.runs.trial import plan_for, standing_for
from comanwalk.sim.world import simulate

#: The K_i values scanned [N·m/(rad·s)].
KI_SCAN = (0.0, 30.0, 100.0, 300.0, 1000.0, 3000.0)
#: The K_d values scanned [N·m·s/rad].
KD_SCAN = (0.0, 25.0, 50.0, 100.0, 150.0, 250.0, 400.0, 600.0)
#: Walking gaits tracked: (V_d [m/s], step size [m], sway [m]).
TRACKING_GAITS = ((0.05, 0.02, 0.04), (0.05, 0.05, 0.05), (0.15, 0.05, 0.05), (0.15, 0.10, 0.05))
#: Standing acceptance: trunk pitch drift from t = 1 s to the end [mrad].
MAX_STAND_DRIFT_MRAD = 5.0
#: Standing acceptance: trunk pitch oscillation (peak to peak) over the last second [mrad].
MAX_STAND_OSCILLATION_MRAD = 2.0
#: An integral term must lower the walking motor tracking error by this fraction.
MIN_TRACKING_GAIN = 0.10


def _cfg(settings) -> cfgmod.Config:
    return cfgmod.with_settings(cfgmod.Config(), list(settings))


def variant(servo: str = "paper", drive: str = "torque", velocity_ff: bool = True) -> list[str]:
    """The settings of one servo, drive and D-term form."""
    return [
        f"sim.actuators.servo={servo}",
        f"sim.actuators.drive={drive}",
        f"sim.actuators.velocity_feedforward={'true' if velocity_ff else 'false'}",
    ]


def _rms_mrad(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a**2)) * 1e3) if a.size else math.nan


def standing(settings, duration_s: float = 5.0) -> dict:
    """Hold the initial posture for ``duration_s`` with the given settings; the standing
    numbers."""
    cfg = _cfg(settings)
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


def tracking(settings, speed_mps: float, step_m: float, sway_m: float) -> dict:
    """Walk one gait with the given settings: RMS tracking errors over the walk [mrad], and
    per trace sample of the walk its time from the walk start [s] and the mean squared motor
    and link errors over the 15 joints [rad²] (for :func:`study`'s common stretch)."""
    cfg = _cfg(settings)
    try:
        gp = plan_for(step_m, sway_m, speed_mps, cfg)
    except GaitInfeasible:
        return {"fell": None, "motor_error_mrad": math.nan, "link_error_mrad": math.nan}
    res = simulate(gp.trajectory, cfg.sim, traces=True)
    tr = res.traces
    t = tr["t"] - cfg.sim.settle_s
    walk = t >= gp.trajectory.t_walk_start_s
    motor = tr["qm"][walk] - tr["q_ref"][walk]
    link = tr["q"][walk] - tr["q_ref"][walk]
    return {
        "fell": bool(res.fell),
        "speed_mps": float(res.speed_mps),
        "motor_error_mrad": _rms_mrad(motor),
        "link_error_mrad": _rms_mrad(link),
        "t_walk_s": (t[walk] - gp.trajectory.t_walk_start_s).tolist(),
        "motor_sq": np.mean(motor**2, axis=1).tolist(),
        "link_sq": np.mean(link**2, axis=1).tolist(),
    }


def study(
    values=KI_SCAN, key: str = "ki_nm_per_rad_s", base=(), stand_s: float = 5.0
) -> list[dict]:
    """Every value of a gain (``key``, a field of ``sim.actuators``) on top of the settings
    ``base``: its standing numbers and its tracking of each gait.

    The walking errors ``walk_motor_error_mrad`` / ``walk_link_error_mrad`` are the means
    over the gaits of the RMS errors over the stretch of each walk that every value of the
    scan walked: from the walk start to the earliest fall of that gait in the scan, or to
    the end (a trial cut short by a fall tracks a shorter, different stretch, so the
    comparison is made on the common one); ``compared_gaits`` lists the gaits and that
    stretch [s]."""
    rows = []
    for v in values:
        settings = [*base, f"sim.actuators.{key}={float(v)!r}"]
        rows.append(
            {
                key: float(v),
                "standing": standing(settings, stand_s),
                "walks": [tracking(settings, *g) for g in TRACKING_GAITS],
            }
        )
    # Each gait is compared over the stretch of its walk that every value of the scan walked
    # (up to the earliest fall, or the whole walk): a fall cuts a trial short, and errors
    # over different stretches would not compare.
    gaits = [
        i
        for i in range(len(TRACKING_GAITS))
        if all(r["walks"][i]["fell"] is not None for r in rows)
    ]
    cut = {i: min(max(r["walks"][i]["t_walk_s"], default=0.0) for r in rows) for i in gaits}
    for r in rows:
        for k, sq in (("motor_error_mrad", "motor_sq"), ("link_error_mrad", "link_sq")):
            vals = []
            for i in gaits:
                w = r["walks"][i]
                e = np.asarray(w[sq])[np.asarray(w["t_walk_s"]) <= cut[i]]
                if e.size:
                    vals.append(float(np.sqrt(np.mean(e)) * 1e3))
            r[f"walk_{k}"] = float(np.mean(vals)) if vals else math.nan
        r["compared_gaits"] = [[*TRACKING_GAITS[i], cut[i]] for i in gaits]
    for r in rows:  # the per-sample arrays served the comparison; keep the JSON small
        for w in r["walks"]:
            for k in ("t_walk_s", "motor_sq", "link_sq"):
                w.pop(k, None)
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


def choose_kd(rows: list[dict]) -> float:
    """The K_d rule of the module docstring: the smallest walking motor tracking error among
    the values that stand acceptably (the first K_d of the scan on a tie); NaN if none
    stands."""
    ok = [r for r in rows if acceptable_standing(r) and math.isfinite(r["walk_motor_error_mrad"])]
    if not ok:
        return math.nan
    return min(ok, key=lambda r: r["walk_motor_error_mrad"])["kd_nms_per_rad"]


def format_table(rows: list[dict], key: str = "ki_nm_per_rad_s") -> str:
    name = {"ki_nm_per_rad_s": "K_i", "kd_nms_per_rad": "K_d"}.get(key, key)
    head = f"{name:<8} stand: fell drift osc  motor link [mrad] | walk: motor link [mrad]  falls"
    lines = [head]
    for r in rows:
        s = r["standing"]
        falls = sum(1 for w in r["walks"] if w["fell"])
        lines.append(
            f"{r[key]:<8g} {'yes' if s['fell'] else 'no':>10} "
            f"{s['pitch_drift_mrad']:6.2f} {s['pitch_oscillation_mrad']:5.2f} "
            f"{s['motor_error_mrad']:6.2f} {s['link_error_mrad']:5.1f}      |"
            f" {r['walk_motor_error_mrad']:11.2f} {r['walk_link_error_mrad']:5.1f}"
            f"  {falls:>10}/{len(r['walks'])}"
        )
    return "\n".join(lines)


def choose_gains(base, stand_s: float = 5.0) -> dict:
    """Both scans of the module docstring on top of the settings ``base``: K_d with K_i = 0,
    then K_i at the chosen K_d. Returns the rows and the chosen gains."""
    kd_rows = study(
        KD_SCAN, "kd_nms_per_rad", [*base, "sim.actuators.ki_nm_per_rad_s=0.0"], stand_s
    )
    kd = choose_kd(kd_rows)
    if not math.isfinite(kd):
        return {"kd_rows": kd_rows, "kd": kd, "ki_rows": [], "ki": math.nan}
    ki_rows = study(
        KI_SCAN, "ki_nm_per_rad_s", [*base, f"sim.actuators.kd_nms_per_rad={kd!r}"], stand_s
    )
    return {"kd_rows": kd_rows, "kd": kd, "ki_rows": ki_rows, "ki": choose_ki(ki_rows)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m comanwalk.tools.bench_servo", description=__doc__)
    ap.add_argument("--stand", type=float, default=5.0, help="standing time [s]")
    ap.add_argument(
        "--servo", default="paper", help="paper (default), compensated or link (the same study)"
    )
    ap.add_argument("--drive", default="torque", help="torque (default) or voltage")
    ap.add_argument(
        "--no-velocity-ff",
        action="store_true",
        help="D terms on the measured rates alone (sim.actuators.velocity_feedforward=false)",
    )
    ap.add_argument(
        "--ki-only",
        action="store_true",
        help="scan K_i alone at the configured K_d (the study as it was first made)",
    )
    ap.add_argument("--json", help="also write the rows to this JSON file")
    args = ap.parse_args(argv)
    base = variant(args.servo, args.drive, not args.no_velocity_ff)
    if args.ki_only:
        rows = study(KI_SCAN, "ki_nm_per_rad_s", base, args.stand)
        out = {"ki_rows": rows, "ki": choose_ki(rows)}
    else:
        out = choose_gains(base, args.stand)
        print(format_table(out["kd_rows"], "kd_nms_per_rad"))
        print(f"chosen K_d = {out['kd']:g} N·m·s/rad (rule: comanwalk.tools.bench_servo.choose_kd)")
    print(format_table(out["ki_rows"]))
    print(f"chosen K_i = {out['ki']:g} N·m/(rad·s) (rule: comanwalk.tools.bench_servo.choose_ki)")
    if args.drive == "voltage":
        v = model.MOTOR_RESISTANCE_OHM / (model.GEAR_RATIO * model.MOTOR_TORQUE_CONSTANT_NM_PER_A)
        kd_v = out.get("kd", _cfg(base).sim.actuators.kd_nms_per_rad) * v
        print(f"as voltage gains: K_d = {kd_v:.4g} V·s/rad, K_i = {out['ki'] * v:.4g} V/(rad·s)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({**out, "settings": base}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
