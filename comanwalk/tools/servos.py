"""``make servos``: the servo study of ``docs/beyond_the_paper.md`` (issue 17) — which servo
widens the range of walking steps, and how far the answer depends on the values the paper
does not print (``python -m comanwalk.tools.servos``).

§5 of the paper ends on a conjecture: servos that control the link positions "can improve
the range of step sizes". The study compares three servos on the same experiments:

* ``paper``: PID on the motor positions, springs not compensated (the paper's, eq. 1);
* ``compensated``: the same PID with gravity feed-forward and spring pre-deflection (an
  extension);
* ``link``: PID on the link positions, the motor driven through the spring (an extension;
  :mod:`comanwalk.physics.actuators`).

Steps, each resumable (a store that exists is completed, a finished one left as it is):

1. **maps**: a 20 × 20 grid over the gait box at 0.05 and at 0.15 m/s for each servo. The
   paper's and the compensated servo's grids are those of ``make reproduce``
   (``results/reproduction/``, ``results/beyond/compensated/``); the link servo's are made
   here, into ``results/beyond/servos/``.
2. **searches**: RLPF with each servo at 0.05 m/s, seeds 1-3 (the paper's and the compensated
   ones are those of ``make reproduce``; the link servo's are made here).
3. **sensitivity**: for the paper's servo and the study's winner, an 8 × 8 grid at 0.05 m/s
   under each variation of an unsourced value (:data:`VARIANTS`), one at a time.
4. **summary**: ``results/beyond/servos/summary.json`` (every number the document quotes) and
   the figures ``maps_v0.05.png``, ``maps_v0.15.png`` and ``sensitivity.png``.

Options: ``--only maps,searches,sensitivity,summary``; ``--no-run`` (= ``--only summary``);
``--docs`` rewrites the generated tables of ``docs/beyond_the_paper.md`` from
``summary.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

from comanwalk import config as cfgmod
from comanwalk.outcome.tally import as_list, tally
from comanwalk.physics.actuators import TORQUE_DRIVE
from comanwalk.robot.model import PROJECT_DIR
from comanwalk.runs.store import atomic_write_bytes, is_empty_dir, load_run
from comanwalk.tools.campaign import rewrite_generated

OUT = PROJECT_DIR / "results" / "beyond" / "servos"
SERVOS = ("paper", "compensated", "link")
SPEEDS = ("0.05", "0.15")
SEEDS = (1, 2, 3)
MAP_GRID = (20, 20)
SENSITIVITY_GRID = (8, 8)
SENSITIVITY_SPEED = "0.05"

#: The stores of ``make reproduce`` this study reads (servo → root).
REPRODUCED = {
    "paper": PROJECT_DIR / "results" / "reproduction",
    "compensated": PROJECT_DIR / "results" / "beyond" / "compensated",
}

#: Variations of one value the paper does not print, each as ``--set`` settings; the first
#: is the study's configuration itself. Sources of the defaults: K_p, K_d from the servo
#: study of issue 12 (``tools/bench_servo.py``), B_s ≈ 3 % of critical (the reference
#: data's 0.0015 N·m·s/rad is also tried), the pattern values of ``gait.pattern``.
VARIANTS: dict[str, tuple[str, ...]] = {
    "baseline": (),
    "kp_250": ("sim.actuators.kp_nm_per_rad=250.0",),
    "kp_500": ("sim.actuators.kp_nm_per_rad=500.0",),
    "kp_2000": ("sim.actuators.kp_nm_per_rad=2000.0",),
    # The one COMAN gain in a public source: the leg stiffness of 50 N·m/deg in the Gazebo
    # configurations of the COMAN model repository (reference data, coman_lower_body.md,
    # "Surprises" 4): 50 · 180/π = 2864.8 N·m/rad. A simulation gain, not the hardware's.
    "kp_gazebo_2865": ("sim.actuators.kp_nm_per_rad=2864.79",),
    "kd_50": ("sim.actuators.kd_nms_per_rad=50.0",),
    "kd_300": ("sim.actuators.kd_nms_per_rad=300.0",),
    # K_i of the torque drive's runs (the default voltage drive's rule gives 0)
    "ki_1000": ("sim.actuators.ki_nm_per_rad_s=1000.0",),
    "bs_0.0015": ("sim.actuators.spring_damping_nms_per_rad=0.0015",),
    "bs_0.05": ("sim.actuators.spring_damping_nms_per_rad=0.05",),
    # the D terms on the rate error, the reference rate fed forward (the default: measured)
    "velocity_ff": ("sim.actuators.velocity_feedforward=true",),
    # the ideal torque source with its own gains (an extension: the committed runs' drive)
    "drive_torque": tuple(
        f"sim.actuators.{k}={str(v).lower() if isinstance(v, bool) else v}"
        for k, v in TORQUE_DRIVE.items()
    ),
    "apex_0.02": ("gait.pattern.swing_height_m=0.02",),
    "apex_0.05": ("gait.pattern.swing_height_m=0.05",),
    "ds_0.2": ("gait.pattern.double_support_fraction=0.2",),
    "ds_0.5": ("gait.pattern.double_support_fraction=0.5",),
}


def experiment(speed: str, servo: str) -> cfgmod.Config:
    """The paper's experiment at ``speed`` (``experiments/coman_<speed>mps.toml``) with
    ``servo``."""
    from comanwalk.experiments import experiment_config

    return cfgmod.with_servo(experiment_config(speed), servo)


def map_dir(speed: str, servo: str) -> Path:
    root = REPRODUCED.get(servo, OUT / servo)
    return root / f"grid-v{speed}-{MAP_GRID[0]}x{MAP_GRID[1]}"


def search_dir(seed: int, servo: str, speed: str = "0.05") -> Path:
    return REPRODUCED.get(servo, OUT / servo) / f"v{speed}-seed{seed}"


def sensitivity_dir(servo: str, variant: str) -> Path:
    return OUT / "sensitivity" / servo / variant


def _resume(out: Path) -> bool:
    return out.exists() and not is_empty_dir(out)


def _grid(cfg: cfgmod.Config, out: Path, shape: tuple[int, int], workers: int) -> None:
    from comanwalk.runs.grid import run_grid

    cfg = cfgmod.with_overrides(cfg, {"run": {"workers": workers}})
    t0 = time.perf_counter()
    run_grid(cfg, out, *shape, resume=_resume(out), progress=None)
    print(f"grid {out.relative_to(PROJECT_DIR)} ({time.perf_counter() - t0:.0f} s)", flush=True)


def run_maps(workers: int = 2) -> None:
    for servo in SERVOS:
        for speed in SPEEDS:
            if servo in REPRODUCED and not (map_dir(speed, servo) / "run.json").exists():
                raise SystemExit(f"{map_dir(speed, servo)} is missing: run make reproduce first")
            if servo not in REPRODUCED:
                _grid(experiment(speed, servo), map_dir(speed, servo), MAP_GRID, workers)


def run_searches(workers: int = 2) -> None:
    from comanwalk.runs.learn import learn

    for servo in SERVOS:
        if servo in REPRODUCED:
            continue
        for seed in SEEDS:
            cfg = cfgmod.with_overrides(
                experiment("0.05", servo), {"run": {"seed": seed, "workers": workers}}
            )
            out = search_dir(seed, servo)
            res = learn(cfg, out, resume=_resume(out), quiet=True)
            print(res.summary.splitlines()[0], flush=True)


def variant_config(servo: str, variant: str) -> cfgmod.Config:
    return cfgmod.with_settings(experiment(SENSITIVITY_SPEED, servo), list(VARIANTS[variant]))


def run_sensitivity(servos: tuple[str, ...], workers: int = 2) -> None:
    for servo in servos:
        for variant in VARIANTS:
            cfg = variant_config(servo, variant)
            _grid(cfg, sensitivity_dir(servo, variant), SENSITIVITY_GRID, workers)


# ----------------------------------------------------------------------------- the numbers


def classify(trials: pd.DataFrame, speed_mps: float) -> dict:
    """The numbers of one map: the count of each outcome, the step-size ranges [m] of the
    stable and walking gaits, the share walking, the median stable step [m], the highest
    stable and walking speeds [m/s], the walking gait closest to V_d and the walking gaits'
    cost of transport over the walking phase (median, min)."""
    t = tally(trials, speed_mps)
    stable, walking = t.stable, t.walking
    step = trials["step_size_m"].to_numpy(dtype=float)
    speed = trials["speed_mps"].to_numpy(dtype=float)
    cot = trials["cost_of_transport_walk"].to_numpy(dtype=float)[walking]
    cot = cot[np.isfinite(cot)]
    closest = t.closest_walking
    return {
        "trials": t.n,
        "outcomes": t.present(),
        "stable": t.n_stable,
        "walking": t.n_walking,
        "share_walking": float(walking.mean()) if len(trials) else 0.0,
        "stable_step_range_m": as_list(t.stable_step_range_m),
        "walking_step_range_m": as_list(t.walking_step_range_m),
        "median_stable_step_m": float(np.median(step[stable])) if stable.any() else None,
        "highest_stable_speed_mps": float(speed[stable].max()) if stable.any() else None,
        "highest_walking_speed_mps": float(speed[walking].max()) if walking.any() else None,
        "closest_walking_speed_mps": None if closest is None else float(speed[closest]),
        "walking_cot_median": float(np.median(cot)) if len(cot) else None,
        "walking_cot_min": float(cot.min()) if len(cot) else None,
    }


def _found(search: pd.DataFrame, grid: pd.DataFrame) -> dict:
    """How much of the grid's walking step range a search's walking trials cover."""
    s, g = tally(search), tally(grid)
    return {
        "walking_trials": s.n_walking,
        "walking_step_range_m": as_list(s.walking_step_range_m),
        "grid_walking_step_range_m": as_list(g.walking_step_range_m),
    }


def winner(maps: dict) -> str:
    """The servo with the widest walking step range at 0.05 m/s (the paper's on ties)."""

    def width(servo: str) -> float:
        r = maps[servo]["0.05"]["walking_step_range_m"]
        return -math.inf if r is None else r[1] - r[0]

    return max(SERVOS, key=lambda s: (width(s), s == "paper"))


def summarize() -> dict:
    """The study's numbers from its stores (what is stored; a missing store is left out)."""
    maps: dict[str, dict] = {}
    for servo in SERVOS:
        for speed in SPEEDS:
            d = map_dir(speed, servo)
            if (d / "run.json").exists():
                entry = classify(load_run(d).trials, float(speed))
                entry["store"] = str(d.relative_to(PROJECT_DIR))
                maps.setdefault(servo, {})[speed] = entry
    searches: dict[str, list] = {}
    for servo in SERVOS:
        grid = map_dir("0.05", servo)
        for seed in SEEDS:
            d = search_dir(seed, servo)
            if (d / "run.json").exists() and (grid / "run.json").exists():
                row = _found(load_run(d).trials, load_run(grid).trials)
                row.update(seed=seed, store=str(d.relative_to(PROJECT_DIR)))
                searches.setdefault(servo, []).append(row)
    sensitivity: dict[str, dict] = {}
    for servo in SERVOS:
        for variant in VARIANTS:
            d = sensitivity_dir(servo, variant)
            if (d / "run.json").exists():
                entry = classify(load_run(d).trials, float(SENSITIVITY_SPEED))
                entry["settings"] = list(VARIANTS[variant])
                sensitivity.setdefault(servo, {})[variant] = entry
    complete = all(speed in maps.get(s, {}) for s in SERVOS for speed in SPEEDS)
    return {
        "maps": maps,
        "searches": searches,
        "sensitivity": sensitivity,
        "winner_0.05": winner(maps) if complete else None,
        "grids": {"maps": list(MAP_GRID), "sensitivity": list(SENSITIVITY_GRID)},
    }


def write_summary(record: dict) -> Path:
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / "summary.json"
    atomic_write_bytes(path, (json.dumps(record, indent=2) + "\n").encode())
    return path


def draw(record: dict) -> list[Path]:
    from comanwalk.figures.servos import plot_outcome_maps, plot_sensitivity

    written = []
    for speed in SPEEDS:
        stores = {
            s: load_run(map_dir(speed, s)).trials
            for s in SERVOS
            if speed in record["maps"].get(s, {})
        }
        if stores:
            path = OUT / f"maps_v{speed}.png"
            plot_outcome_maps(stores, float(speed), path)
            written.append(path)
    if record["sensitivity"]:
        path = OUT / "sensitivity.png"
        plot_sensitivity(record["sensitivity"], path)
        written.append(path)
    return written


# ----------------------------------------------------------------------------- the document

DOC = PROJECT_DIR / "docs" / "beyond_the_paper.md"
BEGIN = "<!-- BEGIN generated by python -m comanwalk.tools.servos --docs: do not edit -->"
END = "<!-- END generated by comanwalk.tools.servos -->"


def _cm(r: list[float] | None) -> str:
    return "none" if r is None else f"{100 * r[0]:.1f}–{100 * r[1]:.1f}"


def _num(x: float | None, fmt: str) -> str:
    return "–" if x is None else format(x, fmt)


def doc_tables(record: dict) -> str:
    """The generated part of the document: the maps, the searches and the sensitivity
    tables, every number from ``record`` (``summary.json``)."""
    out = [BEGIN, ""]
    out.append(
        "| servo | V_d [m/s] | walk | creep | shuffle | fall | infeasible | stable steps [cm] "
        "| walking steps [cm] | highest walking V [m/s] | walking CoT (median) |"
    )
    out.append("|---|---|---:|---:|---:|---:|---:|---|---|---:|---:|")
    for servo in SERVOS:
        for speed in SPEEDS:
            e = record["maps"].get(servo, {}).get(speed)
            if e is None:
                continue
            o = e["outcomes"]
            counts = " | ".join(
                str(o.get(k, 0)) for k in ("walk", "creep", "shuffle", "fall", "infeasible")
            )
            out.append(
                f"| {servo} | {speed} | {counts} | {_cm(e['stable_step_range_m'])} | "
                f"{_cm(e['walking_step_range_m'])} | "
                f"{_num(e['highest_walking_speed_mps'], '.4f')} | "
                f"{_num(e['walking_cot_median'], '.2f')} |"
            )
    out += ["", "RLPF at 0.05 m/s (120 trials each) against the grid's walking steps:", ""]
    out.append(
        "| servo | seed | walking trials | their steps [cm] | the grid's walking steps [cm] |"
    )
    out.append("|---|---:|---:|---|---|")
    for servo in SERVOS:
        for row in record["searches"].get(servo, []):
            out.append(
                f"| {servo} | {row['seed']} | {row['walking_trials']} | "
                f"{_cm(row['walking_step_range_m'])} | {_cm(row['grid_walking_step_range_m'])} |"
            )
    for servo, variants in record["sensitivity"].items():
        out += ["", f"Sensitivity, {servo} servo, 8 × 8 grid at 0.05 m/s:", ""]
        out.append(
            "| variant | setting | stable | walking | median stable step [cm] | "
            "walking steps [cm] | highest stable V [m/s] |"
        )
        out.append("|---|---|---:|---:|---:|---|---:|")
        for name, e in variants.items():
            setting = ", ".join(f"`{x}`" for x in e["settings"]) or "(the study's)"
            median = e["median_stable_step_m"]
            out.append(
                f"| {name} | {setting} | {e['stable']} | {e['walking']} | "
                f"{_num(None if median is None else 100 * median, '.1f')} | "
                f"{_cm(e['walking_step_range_m'])} | "
                f"{_num(e['highest_stable_speed_mps'], '.3f')} |"
            )
    out += ["", END]
    return "\n".join(out)


def write_docs(doc: Path = DOC) -> None:
    """Rewrite the generated part of ``doc`` from ``summary.json``."""
    record = json.loads((OUT / "summary.json").read_text())
    rewrite_generated(doc, BEGIN, END, doc_tables(record))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m comanwalk.tools.servos", description=__doc__)
    parser.add_argument("--only", default="maps,searches,sensitivity,summary")
    parser.add_argument("--no-run", action="store_true")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--docs", action="store_true", help="rewrite the document's tables")
    args = parser.parse_args(argv)
    if args.docs:
        write_docs()
        return
    steps = {"summary"} if args.no_run else set(args.only.split(","))
    unknown = steps - {"maps", "searches", "sensitivity", "summary"}
    if unknown:
        parser.error(f"unknown step {sorted(unknown)[0]}")
    if "maps" in steps:
        run_maps(args.workers)
    if "searches" in steps:
        run_searches(args.workers)
    if "sensitivity" in steps:
        record = summarize()
        best = record["winner_0.05"]
        if best is None:
            raise SystemExit("the sensitivity study needs the six maps: run --only maps first")
        run_sensitivity(tuple(dict.fromkeys(("paper", best))), args.workers)
    if "summary" in steps:
        record = summarize()
        print(write_summary(record))
        for path in draw(record):
            print(path)


if __name__ == "__main__":
    main()
