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

The campaign ``servos`` (:mod:`comanwalk.runs.campaigns`; ``comanwalk campaign servos``,
``make servos``) declares the runs: the link servo's 20 × 20 grids at 0.05 and 0.15 m/s and
its RLPF searches at 0.05 m/s (seeds 1-3; the paper's and the compensated servo's are those
of the reproduction), and an 8 × 8 grid at 0.05 m/s for the paper's servo and the study's
winner under each variation of an unsourced value (``VARIANTS``), one at a time. This
module holds what is computed from those stores:

* ``--summary``: ``results/beyond/servos/summary.json`` (every number the document quotes)
  and the figures ``maps_v0.05.png``, ``maps_v0.15.png`` and ``sensitivity.png``;
* ``--docs``: the generated tables of ``docs/beyond_the_paper.md`` from ``summary.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from comanwalk import config as cfgmod
from comanwalk.outcome.tally import as_list, tally
from comanwalk.robot.model import PROJECT_DIR
from comanwalk.runs import campaigns
from comanwalk.runs.store import atomic_write_bytes, load_run
from comanwalk.tools.campaign import rewrite_generated

OUT = PROJECT_DIR / campaigns.SERVOS_OUT
SERVOS = campaigns.SERVOS
SPEEDS = campaigns.REPRODUCE_SPEEDS
SEEDS = campaigns.SERVO_SEEDS
MAP_GRID = campaigns.GRID
SENSITIVITY_GRID = campaigns.SENSITIVITY_GRID
SENSITIVITY_SPEED = campaigns.SENSITIVITY_SPEED
VARIANTS = campaigns.VARIANTS


def experiment(speed: str, servo: str) -> cfgmod.Config:
    """The paper's experiment at ``speed`` (``experiments/coman_<speed>mps.toml``) with
    ``servo``."""
    from comanwalk.experiments import experiment_config

    return cfgmod.with_servo(experiment_config(speed), servo)


def map_dir(speed: str, servo: str) -> Path:
    return PROJECT_DIR / campaigns.servo_map(speed, servo)


def search_dir(seed: int, servo: str, speed: str = "0.05") -> Path:
    return PROJECT_DIR / campaigns.servo_search(seed, servo, speed)


def sensitivity_dir(servo: str, variant: str) -> Path:
    return PROJECT_DIR / campaigns.sensitivity_dir(servo, variant)


def variant_config(servo: str, variant: str) -> cfgmod.Config:
    """The configuration of one sensitivity grid: the study's experiment at 0.05 m/s with
    ``servo`` and the settings of ``VARIANTS[variant]``."""
    return cfgmod.with_settings(experiment(SENSITIVITY_SPEED, servo), list(VARIANTS[variant]))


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m comanwalk.tools.servos", description=__doc__)
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--summary", action="store_true", help="the summary and the figures")
    what.add_argument("--docs", action="store_true", help="rewrite the document's tables")
    args = parser.parse_args(argv)
    if args.docs:
        write_docs()
        return 0
    record = summarize()
    best = record["winner_0.05"]
    if best is not None and best not in campaigns.SENSITIVITY_SERVOS:
        print(
            f"comanwalk.tools.servos: error: the study's winner is now {best}, but the "
            f"campaign's sensitivity grids are for {', '.join(campaigns.SENSITIVITY_SERVOS)}: "
            "change SENSITIVITY_SERVOS in comanwalk/runs/campaigns.py",
            file=sys.stderr,
        )
        return 1
    print(write_summary(record))
    for path in draw(record):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
