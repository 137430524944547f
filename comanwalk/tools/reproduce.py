"""The numbers, figures and tables of the reproduction (``comanwalk campaign reproduce``;
``make reproduce``): §5 of the paper on three seeds for each servo, the ground-truth grids,
the literal Algorithm 1 and the drive studies, whose commands, seeds and directories are
declared in :mod:`comanwalk.runs.campaigns` (the campaign ``reproduce``). This module holds
what the campaign's derived steps compute from the stores alone:

* ``--persistence``: the best stable gaits of each seeded run of the paper's servo walked
  again with 8 steps (``results/reproduction/persistence.json``);
* ``--summary --servo paper|compensated [--no-figures]``: Figs. 7-10 of every run and grid,
  Fig. 6 of each run's best gait, and ``summary.json`` with the measured figures;
* ``--docs``: the generated tables of ``docs/reproduction.md`` from the two ``summary.json``.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from comanwalk import config as cfgmod
from comanwalk.gait.planner import BASE_PARAMETERS
from comanwalk.outcome.criteria import outcomes, stable_mask, walking_mask
from comanwalk.outcome.tally import as_list, tally
from comanwalk.robot.model import PROJECT_DIR
from comanwalk.runs import campaigns
from comanwalk.runs.campaigns import DRIVE_GRIDS, LIMIT_GRIDS
from comanwalk.runs.store import atomic_write_bytes, read_trials
from comanwalk.search.clusters import cluster_rows

#: Output directory of each servo.
OUTS = {servo: PROJECT_DIR / d for servo, d in campaigns.REPRODUCE_OUTS.items()}
OUT = OUTS["paper"]
SEEDS = campaigns.REPRODUCE_SEEDS
SPEEDS = campaigns.REPRODUCE_SPEEDS
#: The persistence check: the best stable gaits of each reproduction run re-simulated with
#: this many steps instead of the paper's 4.
PERSIST_STEPS = 8
PERSIST_TOP = 10


def _study_dir(name: str) -> Path:
    return PROJECT_DIR / campaigns.drive_grid(name)


def persistence(root: Path = OUT, top: int = PERSIST_TOP, n_steps: int = PERSIST_STEPS) -> dict:
    """The ``top`` best stable gaits (by reward) of every seeded run under ``root``,
    re-simulated with ``n_steps`` steps: each "persists" (the same outcome), "falls", or
    "changes outcome" (to the outcome named). Written to ``<root>/persistence.json``."""
    from comanwalk.runs.trial import row_extra, run_trial
    from comanwalk.runs.verify import VERDICTS, best_stable, verdict

    doc: dict = {"n_steps": n_steps, "top": top, "runs": {}}
    for d in _dirs(root):
        if "-seed" not in d.name:
            continue
        df = read_trials(d)
        meta = json.loads((d / "run.json").read_text())
        cfg = cfgmod.from_stored(meta["config"])
        long = cfgmod.with_overrides(cfg, {"gait": {"n_steps": n_steps}})
        rows = []
        for _, r in best_stable(df, top).iterrows():
            row = r.to_dict()
            rec = run_trial(
                row["step_size_m"],
                row["lateral_sway_m"],
                row["desired_speed_mps"],
                long,
                extra=row_extra(row, cfg),
            )
            was, now = str(row["outcome"]), str(rec["outcome"])
            rows.append({"trial": int(row["trial"]), "outcome_4": was, "outcome_8": now,
                         "speed_4_mps": _f(row["speed_mps"]), "speed_8_mps": _f(rec["speed_mps"]),
                         "verdict": verdict(was, now)})  # fmt: skip
        counts = {v: sum(1 for x in rows if x["verdict"] == v) for v in VERDICTS}
        doc["runs"][d.name] = {"gaits": rows, "counts": counts}
        print(f"{d.name}: {counts}", flush=True)
    atomic_write_bytes(root / "persistence.json", (json.dumps(doc, indent=1) + "\n").encode())
    return doc


def figures(servos=tuple(OUTS)) -> None:
    """Figs. 7-10 for every run and grid, and Fig. 6 snapshots of each run's best gait."""
    from comanwalk.figures.search import plot_run
    from comanwalk.figures.snapshots import snapshots_for_run

    for servo in servos:
        for d in _dirs(OUTS[servo]):
            plot_run(d, d)
            if d.name.startswith("v"):
                snapshots_for_run(d, out_dir=d)


def _dirs(root: Path) -> list[Path]:
    """The run directories under ``root`` (those with a ``run.json``), sorted."""
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if (p / "run.json").exists())


def _clusters(df: pd.DataFrame, mask, bounds) -> list:
    """The clusters of the rows of ``mask`` in θ (the paper's two parameters)."""
    return cluster_rows(df, BASE_PARAMETERS, bounds, mask)[0]


def _last(df: pd.DataFrame, mask) -> int | None:
    t = df.loc[np.asarray(mask, dtype=bool), "trial"]
    return int(t.max()) if len(t) else None


def _first(df: pd.DataFrame, mask) -> int | None:
    t = df.loc[np.asarray(mask, dtype=bool), "trial"]
    return int(t.min()) if len(t) else None


def _sensitivity(df: pd.DataFrame, mask) -> dict[str, float]:
    """How much each parameter alone explains ``mask`` (stable or walking): the spread (std)
    of the fraction across equal-width bins of one parameter, over the trials simulated
    (infeasible plans excluded). A parameter that matters shows bins that are all-in and
    all-out (spread ≈ 0.5); one that does not shows similar fractions (spread ≈ 0)."""
    out = {}
    sim = outcomes(df) != "infeasible"
    hit = pd.Series(np.asarray(mask, dtype=float), index=df.index)[sim]
    d = df[sim]
    paper_box = ((0.005, 0.15), (0.0, 0.10))  # the paper's θ box [m]
    for col, (lo, hi) in zip(BASE_PARAMETERS, paper_box, strict=True):
        bins = np.linspace(lo, hi, 6)
        idx = np.clip(np.digitize(d[col], bins) - 1, 0, 4)
        fr = [hit[idx == b].mean() for b in range(5) if (idx == b).sum() >= 3]
        out[col] = float(np.std(fr)) if fr else math.nan
    return out


def _grid_coverage(grid_df: pd.DataFrame, run_df: pd.DataFrame, bounds, eps=0.08, mask=stable_mask):
    """Which clusters (of 3 or more points) of the grid's ``mask`` gaits a run found, and
    when. A grid cluster counts as found once one of the run's ``mask`` trials lies within
    ``eps`` (range-normalised distance, the cluster function's own radius) of one of its
    grid points. One entry per grid cluster, largest first."""
    lo = np.array([b[0] for b in bounds])
    span = np.array([b[1] - b[0] for b in bounds])
    grid_cl = [c for c in _clusters(grid_df, mask(grid_df), bounds) if c.size >= 3]
    pts = grid_df.set_index("trial")[list(BASE_PARAMETERS)]
    rs = run_df.loc[np.asarray(mask(run_df), dtype=bool)].sort_values("trial")
    rpts = (rs[list(BASE_PARAMETERS)].to_numpy() - lo) / span
    out = []
    for c in sorted(grid_cl, key=lambda c: -c.size):
        g = (pts.loc[list(c.members)].to_numpy() - lo) / span
        if len(rpts):
            d = np.sqrt(((rpts[:, None, :] - g[None, :, :]) ** 2).sum(-1)).min(axis=1)
            hit = np.flatnonzero(d <= eps)
        else:
            hit = np.array([], dtype=int)
        out.append(
            {
                "grid_cluster_size": int(c.size),
                "step_m": [float(c.lows[0]), float(c.highs[0])],
                "sway_m": [float(c.lows[1]), float(c.highs[1])],
                "found": bool(len(hit)),
                "first_trial": int(rs["trial"].iloc[hit[0]]) if len(hit) else None,
                "run_trials_inside": int(len(hit)),
            }
        )
    return out


def _gait(row) -> dict:
    """The numbers of one trial that the docs quote."""
    return {
        "trial": int(row["trial"]),
        "outcome": str(row["outcome"]),
        "reward": float(row["reward"]),
        "step_m": float(row["step_size_m"]),
        "sway_m": float(row["lateral_sway_m"]),
        "speed_mps": float(row["speed_mps"]),
        "foothold_error_m": _f(row["foothold_error_m"]),
        "max_swing_load_n": _f(row["max_swing_load_n"]),
        "swing_contact_fraction": _f(row["swing_contact_fraction"]),
        "energy_walk_j": _f(row["energy_walk_j"]),
        "cost_of_transport_walk": _f(row["cost_of_transport_walk"]),
    }


def _f(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def summarize_run(df: pd.DataFrame, bounds, grid_df: pd.DataFrame | None = None) -> dict:
    """The figures of one run (or grid) that ``docs/reproduction.md`` quotes.

    Physical falls (outcome ``fall``) and infeasible plans are counted apart; "stable" is
    every outcome the robot survived (walk, creep, shuffle)."""
    t = tally(df)  # the one run summary
    out_of, stable, walking = t.outcome, t.stable, t.walking
    falls = out_of == "fall"
    infeasible = out_of == "infeasible"
    n = len(df)
    half = n // 2
    first, second = slice(0, half), slice(half, n)
    best = df.iloc[t.best]
    doc = {
        "trials": n,
        "outcomes": t.present(),
        "stable": t.n_stable,
        "walking": t.n_walking,
        "physical_falls": int(falls.sum()),
        "infeasible": int(infeasible.sum()),
        "last_physical_fall_trial": _last(df, falls),
        "last_infeasible_trial": _last(df, infeasible),
        "first_stable_trial": _first(df, stable),
        "first_walking_trial": _first(df, walking),
        "physical_fall_rate_first_half": float(falls[first].mean()) if half else math.nan,
        "physical_fall_rate_second_half": float(falls[second].mean()) if n else math.nan,
        "infeasible_rate_first_half": float(infeasible[first].mean()) if half else math.nan,
        "infeasible_rate_second_half": float(infeasible[second].mean()) if n else math.nan,
        "best": _gait(best),
        "stable_step_range_m": as_list(t.stable_step_range_m),
        "walking_step_range_m": as_list(t.walking_step_range_m),
        "median_stable_speed_mps": _f(df.loc[stable, "speed_mps"].median())
        if stable.any()
        else None,
        "stable_at_or_above_vd": int(
            (stable & (df["speed_mps"].to_numpy() >= df["desired_speed_mps"].to_numpy())).sum()
        ),
        "sensitivity_spread": _sensitivity(df, stable),
        "sensitivity_spread_walking": _sensitivity(df, walking),
    }
    for name, mask in (("stable", stable), ("walking", walking)):
        if mask.any():
            s = df.loc[mask]
            top = s.sort_values(["speed_mps", "trial"], ascending=[False, True]).iloc[0]
            doc[f"fastest_{name}"] = _gait(top)
        else:
            doc[f"fastest_{name}"] = None
        cl = _clusters(df, mask, bounds)
        doc[f"clusters_{name}"] = [_cl(c) for c in cl]
        doc[f"clusters_{name}_3plus"] = sum(1 for c in cl if c.size >= 3)
    if grid_df is not None:
        doc["grid_clusters"] = _grid_coverage(grid_df, df, bounds)
        doc["grid_clusters_walking"] = _grid_coverage(grid_df, df, bounds, mask=walking_mask)
    return doc


def summary_entry(d: Path, grids: dict) -> dict | None:
    """The summary of one run or grid directory ``d`` (None if it holds no trial); ``grids``
    maps a speed ("0.05") to that speed's grid table, for a run's grid coverage."""
    df = read_trials(d)
    if not len(df):
        return None
    meta = json.loads((d / "run.json").read_text())
    cfg = cfgmod.from_stored(meta["config"])
    speed = f"{cfg.run.speed_mps:g}"
    grid_df = grids.get(speed) if d.name.startswith("v") else None
    entry = summarize_run(df, cfg.gait.bounds, grid_df)
    entry["servo"] = cfg.sim.actuators.servo
    entry["desired_speed_mps"] = cfg.run.speed_mps
    act = cfg.sim.actuators
    entry["drive"] = {
        "drive": act.drive,
        "d_term": "rate error" if act.velocity_feedforward else "measured rate",
        "kd_nms_per_rad": act.kd_nms_per_rad,
        "ki_nm_per_rad_s": act.ki_nm_per_rad_s,
        "current_limit_a": act.current_limit_a,
    }
    return entry


def grid_tables(root: Path) -> dict:
    """The committed 20 × 20 grid of each speed under ``root`` (None where absent)."""
    out = {}
    for speed in SPEEDS:
        g = root / campaigns.grid_name(speed)
        out[speed] = read_trials(g) if (g / "trials.parquet").exists() else None
    return out


def summarize(root: Path = OUT) -> dict:
    """The figures of every run and grid under ``root`` (and of its 0.15 m/s drive study)."""
    out: dict = {}
    grids = grid_tables(root)
    for d in _dirs(root) + _dirs(root / "v0.15-drive"):
        entry = summary_entry(d, grids)
        if entry is not None:
            name = d.name if d.parent == root else f"{d.parent.name}/{d.name}"
            out[name] = entry
    return out


def _cl(c) -> dict:
    return {
        "size": int(c.size),
        "step_m": [float(c.lows[0]), float(c.highs[0])],
        "sway_m": [float(c.lows[1]), float(c.highs[1])],
        "best_trial": int(c.best_trial),
        "best_reward": float(c.best_reward),
    }


def wall_times(root: Path) -> dict[str, float]:
    """The wall time [s] of each search under ``root`` as its ``run.json`` records it (the
    sum over its sessions; grids record none)."""
    out = {}
    for d in _dirs(root):
        t = json.loads((d / "run.json").read_text()).get("wall_time_s")
        if t is not None:
            out[d.name] = float(t)
    return out


def write_summary(root: Path, servo: str) -> Path:
    """``<root>/summary.json``: the wall times [s] of the runs and :func:`summarize`. A
    search's time is its ``run.json``'s (:func:`wall_times`); a grid records none, so its
    time is kept from the previous summary (measured by the campaign tool that made it)."""
    path = root / "summary.json"
    old = json.loads(path.read_text()).get("wall_time_s", {}) if path.exists() else {}
    wall = {**old, **wall_times(root)}
    summary = {"wall_time_s": wall, "servo": servo, "runs": summarize(root)}
    atomic_write_bytes(path, (json.dumps(summary, indent=1) + "\n").encode())
    return path


USAGE = (
    "usage: python -m comanwalk.tools.reproduce --persistence | --summary "
    "[--servo paper|compensated] [--no-figures] | --docs   (the runs: comanwalk campaign "
    "reproduce --resume)"
)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    prog = "comanwalk.tools.reproduce"
    if argv == ["--docs"]:
        write_docs()
        print(f"wrote the generated section of {DOC}")
        return 0
    if argv == ["--persistence"]:
        persistence()
        return 0
    if argv[:1] != ["--summary"] or not set(argv[1:]) <= {"--servo", "--no-figures", *OUTS}:
        print(USAGE, file=sys.stderr)
        return 2
    servos = tuple(OUTS)
    if "--servo" in argv:
        i = argv.index("--servo") + 1
        if i >= len(argv) or argv[i] not in OUTS:
            print(f"{prog}: error: --servo must be one of {', '.join(OUTS)}", file=sys.stderr)
            return 2
        servos = (argv[i],)
    if "--no-figures" not in argv:
        figures(servos)
    for servo in servos:
        print(f"wrote {write_summary(OUTS[servo], servo)}")
    return 0


# ----------------------------------------------------------------------------- the docs' tables

#: Markers of the generated part of docs/reproduction.md.
DOC = PROJECT_DIR / "docs" / "reproduction.md"
BEGIN = "<!-- BEGIN generated by python -m comanwalk.tools.reproduce --docs: do not edit -->"
END = "<!-- END generated -->"


def _cm(v) -> str:
    return "–" if v is None else f"{100 * v:.1f}"


def _steps(r) -> str:
    return "none" if r is None else f"{_cm(r[0])}–{_cm(r[1])} cm"


def _gait_cell(g) -> str:
    if g is None:
        return "none"
    return (
        f"V {g['speed_mps']:.3f} ({g['outcome']}, {_cm(g['step_m'])}/{_cm(g['sway_m'])} cm, "
        f"trial {g['trial']})"
    )


def _clusters_cell(cl) -> str:
    big = sorted((c for c in cl if c["size"] >= 3), key=lambda c: -c["size"])
    if not big:
        return "none"
    parts = [f"{c['size']} at {_cm(c['step_m'][0])}–{_cm(c['step_m'][1])}" for c in big[:3]]
    more = f" (+{len(big) - 3})" if len(big) > 3 else ""
    return "; ".join(parts) + more + " cm"


def _outcomes_cell(o: dict) -> str:
    return ", ".join(f"{n} {k}" for k, n in o.items())


def _rate(a, b) -> str:
    return f"{100 * a:.1f} → {100 * b:.1f} %"


#: (label, cell function of a run's summary) for the claim tables.
ROWS = (
    ("outcomes", lambda r: _outcomes_cell(r["outcomes"])),
    ("last physical fall (trial)", lambda r: str(r["last_physical_fall_trial"] or "none")),
    ("last infeasible plan (trial)", lambda r: str(r["last_infeasible_trial"] or "none")),
    (
        "physical falls, 1st → 2nd half",
        lambda r: _rate(r["physical_fall_rate_first_half"], r["physical_fall_rate_second_half"]),
    ),
    (
        "infeasible plans, 1st → 2nd half",
        lambda r: _rate(r["infeasible_rate_first_half"], r["infeasible_rate_second_half"]),
    ),
    ("best reward: gait", lambda r: _gait_cell(r["best"])),
    ("highest stable speed", lambda r: _gait_cell(r["fastest_stable"])),
    ("highest walking speed", lambda r: _gait_cell(r["fastest_walking"])),
    ("stable step sizes", lambda r: _steps(r["stable_step_range_m"])),
    ("walking step sizes", lambda r: _steps(r["walking_step_range_m"])),
    ("stable clusters ≥ 3 (size at steps)", lambda r: _clusters_cell(r["clusters_stable"])),
    ("walking clusters ≥ 3 (size at steps)", lambda r: _clusters_cell(r["clusters_walking"])),
)


def claim_table(runs: dict, names: list[str]) -> str:
    """A markdown table: one column per run of ``names`` (present in ``runs``), one row per
    entry of :data:`ROWS`."""
    names = [n for n in names if n in runs]
    lines = ["| | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for label, cell in ROWS:
        lines.append(f"| {label} | " + " | ".join(cell(runs[n]) for n in names) + " |")
    return "\n".join(lines)


def grid_coverage_table(runs: dict, names: list[str]) -> str:
    """Which of the grid's clusters (≥ 3 points) each run reached, and at which trial."""
    names = [n for n in names if n in runs and "grid_clusters" in runs[n]]
    if not names:
        return ""
    lines = ["| run | grid stable clusters found (trial) | grid walking clusters found (trial) |"]
    lines.append("|---|---|---|")
    for n in names:
        cells = []
        for key in ("grid_clusters", "grid_clusters_walking"):
            cl = runs[n][key]
            cells.append(
                "; ".join(
                    f"{c['grid_cluster_size']} pts at {_cm(c['step_m'][0])}–{_cm(c['step_m'][1])}"
                    f" cm: " + (f"yes ({c['first_trial']})" if c["found"] else "no")
                    for c in cl
                )
                or "no cluster in the grid"
            )
        lines.append(f"| {n} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def _v(v) -> str:
    return "–" if v is None else f"{v:.3f}"


def drive_table(runs: dict) -> str:
    """The 0.15 m/s grids of the drive study side by side (what decides the result)."""
    names = [campaigns.grid_name("0.15")]
    names += [campaigns.drive_name(n) for n in (*DRIVE_GRIDS, *LIMIT_GRIDS)]
    names = [n for n in names if n in runs]
    head = ("| grid (0.15 m/s, paper's servo) | drive | D term on | K_d [N·m·s/rad] | "
            "K_i [N·m/(rad·s)] | current limit [A] | outcomes | stable with V ≥ V_d | "
            "median stable V [m/s] | highest stable V [m/s] |")  # fmt: skip
    lines = [head, "|---" * 10 + "|"]
    for n in names:
        r, d = runs[n], runs[n]["drive"]
        top = r["fastest_stable"]
        lines.append(
            f"| `{n}` | {d['drive']} | {d['d_term']} | {d['kd_nms_per_rad']:g} | "
            f"{d['ki_nm_per_rad_s']:g} | {d['current_limit_a']:g} | "
            f"{_outcomes_cell(r['outcomes'])} | {r['stable_at_or_above_vd']} | "
            f"{_v(r['median_stable_speed_mps'])} | {_v(top['speed_mps'] if top else None)} |"
        )
    return "\n".join(lines)


def persistence_table(doc: dict | None) -> str:
    """The 8-step re-simulation of the best gaits of each run (``persistence.json``)."""
    if not doc:
        return ""
    lines = [
        f"| run | of the {doc['top']} best stable gaits, over {doc['n_steps']} steps: persist | "
        "fall | change outcome |",
        "|---|---|---|---|",
    ]
    for name, r in doc["runs"].items():
        c = r["counts"]
        lines.append(f"| {name} | {c['persists']} | {c['falls']} | {c['changes outcome']} |")
    return "\n".join(lines)


def threshold_table(root: Path) -> str:
    """Walks on the grids under other walk-label thresholds
    (:mod:`comanwalk.tools.walk_thresholds`)."""
    from comanwalk.tools.walk_thresholds import table

    stores = [root / campaigns.grid_name(s) for s in SPEEDS]
    stores += [_study_dir(n) for n in DRIVE_GRIDS]
    stores = [s for s in stores if (s / "trials.parquet").exists()]
    if not stores:
        return ""
    text, _ = table(stores)
    return text.replace(str(PROJECT_DIR) + "/", "")


def generated_section(
    paper: dict, compensated: dict | None, persist: dict | None = None, thresholds: str = ""
) -> str:
    """The generated part of docs/reproduction.md, from the two summaries' ``runs``."""
    out = [BEGIN, ""]
    for speed in SPEEDS:
        seeds = [campaigns.run_name(speed, s) for s in SEEDS]
        names = [*seeds, campaigns.literal_name(speed), campaigns.grid_name(speed)]
        out += [f"### {speed} m/s, the paper's servo (`results/reproduction/`)", ""]
        out += [claim_table(paper, names), ""]
        cov = grid_coverage_table(paper, names)
        if cov:
            out += [cov, ""]
        if compensated:
            cnames = [*seeds, campaigns.grid_name(speed)]
            out += [
                f"### {speed} m/s, the compensated servo — an extension, not the paper's "
                "(`results/beyond/compensated/`)",
                "",
                claim_table(compensated, cnames),
                "",
            ]
    drive = drive_table(paper)
    if drive.count("\n") > 1:
        out += ["### What decides the 0.15 m/s result: drive, D term, current limit", "", drive, ""]
    if persist:
        out += ["### Do the best gaits persist over 8 steps?", "", persistence_table(persist), ""]
    if thresholds:
        out += ["### How many gaits walk under other walk-label thresholds", "", thresholds, ""]
    out.append(END)
    return "\n".join(out)


def docs_section() -> str:
    """:func:`generated_section` of the committed summaries, ``persistence.json`` and grids."""
    paper = json.loads((OUTS["paper"] / "summary.json").read_text())["runs"]
    comp_path = OUTS["compensated"] / "summary.json"
    comp = json.loads(comp_path.read_text())["runs"] if comp_path.exists() else None
    persist_path = OUTS["paper"] / "persistence.json"
    persist = json.loads(persist_path.read_text()) if persist_path.exists() else None
    return generated_section(paper, comp, persist, threshold_table(OUTS["paper"]))


def write_docs(doc: Path = DOC) -> None:
    """Replace the generated part of ``doc`` with :func:`docs_section`."""
    text = doc.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{doc} has no generated section ({BEGIN!r} … {END!r})")
    head, rest = text.split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    atomic_write_bytes(doc, (head + docs_section() + tail).encode())


if __name__ == "__main__":
    sys.exit(main())
