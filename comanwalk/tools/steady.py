"""The numbers, figure and document section of the steady-gait study (``comanwalk campaign
steady``; ``make steady``; docs/beyond_the_paper.md "Steady gaits"): do the gaits the
search finds keep walking?

The campaign ``steady`` (:mod:`comanwalk.runs.campaigns`) declares the runs: ``verify RUN
--all --steps 8,16,32`` for the paper's servo at 0.05 and 0.15 m/s and the compensated and
link servos at 0.05 m/s (seeds 1–3); ``stride RUN --top 3 --steps 64`` for seed 1 of each,
and one stride map at the left foot's touchdown (a smooth cycle's multipliers do not depend
on the section's phase); RLPF scoring 8-step walks (``learn … --steps 8``) at both speeds,
seeds 1–3, each verified over 32 steps. This module computes from those stores:

* ``--summary``: ``results/beyond/steady/summary.json``, ``persistence.png`` and the
  document's generated section;
* ``--docs``: the document's section from the summary alone.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from comanwalk.robot.model import PROJECT_DIR
from comanwalk.runs import campaigns
from comanwalk.runs.campaigns import LENGTHS, SEARCH_CHECK, SEARCH_STEPS, STRIDE_STEPS
from comanwalk.runs.store import atomic_write_json
from comanwalk.tools.campaign import rewrite_generated

RUNS = campaigns.STEADY_RUNS
OUT = campaigns.STEADY_OUT
SEARCH_SPEEDS = campaigns.SEARCH_SPEEDS
SEARCH_SEEDS = campaigns.SEARCH_SEEDS
search_dir = campaigns.steady_search

# ----------------------------------------------------------------------------- the summary


def _read(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


def _persistence(doc: dict) -> dict:
    """Per length: how many of the run's stable gaits persist, fall or change outcome."""
    n = len(doc["gaits"])
    out = {"stable": n}
    for length in doc["steps"]:
        c = doc["counts"][str(length)]
        out[str(length)] = {**c, "share": c["persists"] / n if n else None}
    every = [
        g for g in doc["gaits"] if all(w["verdict"] == "persists" for w in g["walks"].values())
    ]
    out["every_length"] = len(every)
    out["outcomes"] = {o: sum(1 for g in doc["gaits"] if g["outcome"] == o)
                       for o in sorted({g["outcome"] for g in doc["gaits"]})}  # fmt: skip
    return out


def _stride(run: Path) -> list[dict]:
    """The stride analyses of a run, as table rows (best gait first)."""
    rows = []
    for path in sorted((run / "stride").glob("trial-*.json")):
        d = json.loads(path.read_text())
        rows.append({
            "trial": d["spec"]["trial"],
            "section": d["spec"]["section"],
            "theta_cm": [round(100 * v, 1) for v in d["spec"]["theta"].values()],
            "distance": d.get("section", {}).get("distance"),
            "rate": d.get("convergence_rate"),
            "periodic": d.get("periodic"),
            "max_modulus": d.get("max_modulus"),
            "n_outside": d.get("n_outside"),
            "eps": d.get("estimate", {}).get("eps"),
            "converged": d.get("estimate", {}).get("converged"),
            "restore_error": d.get("restore_error"),
            "steady": d["steady"],
            "reason": d.get("reason", ""),
            "mode": (d.get("modes") or [{}])[0].get("coordinates", [])[:2],
        })  # fmt: skip
    return rows


def _search_cost(run: Path) -> dict:
    import pandas as pd

    t = pd.read_parquet(run / "trials.parquet")
    return {"trials": int(len(t)), "trial_wall_s": float(t["wall_time_s"].sum()),
            "sim_s": float(t["sim_time_s"].sum())}  # fmt: skip


def summary(root: Path = PROJECT_DIR) -> dict:
    """Everything the document's section says, from the stores alone."""
    from comanwalk.analysis.floquet import validation

    doc: dict = {"lengths": LENGTHS, "validation": validation(), "runs": {}, "searches": {}}
    for (servo, speed, seed), run in RUNS.items():
        v = _read(root / run / "verify" / "verify.json")
        if v is None:
            continue
        doc["runs"][f"{servo} {speed} {seed}"] = {
            "run": run, "servo": servo, "speed": speed, "seed": seed,
            **_persistence(v), "stride": _stride(root / run),
            "cost": _search_cost(root / run),
        }  # fmt: skip
    for speed in SEARCH_SPEEDS:
        for seed in SEARCH_SEEDS:
            d = search_dir(speed, seed)
            v = _read(root / d / "verify" / "verify.json")
            if v is None:
                continue
            doc["searches"][f"{speed} {seed}"] = {
                "run": d, "speed": speed, "seed": seed, "steps": SEARCH_STEPS,
                **_persistence(v), "cost": _search_cost(root / d),
            }  # fmt: skip
    return doc


def plot(root: Path = PROJECT_DIR) -> Path | None:
    """The figure of the seed-1 runs' long walks and stride maps (``persistence.png``)."""
    from comanwalk.figures.steady import plot_persistence

    panels = [
        (f"{servo} servo, {speed} m/s, seed {seed}", root / run)
        for (servo, speed, seed), run in RUNS.items()
        if seed == 1 and (root / run / "verify" / "verify.json").exists()
    ]
    if not panels:
        return None
    return plot_persistence(panels, root / OUT / "persistence.png").path


# ----------------------------------------------------------------------------- the document

DOC = PROJECT_DIR / "docs" / "beyond_the_paper.md"
BEGIN = "<!-- BEGIN generated by python -m comanwalk.tools.steady --docs: do not edit -->"
END = "<!-- END generated by comanwalk.tools.steady -->"


def _pct(part: int, whole: int) -> str:
    return f"{part} ({100 * part / whole:.0f} %)" if whole else "–"


def _complex(re: float, im: float) -> str:
    return f"{re:.6f}" if abs(im) < 5e-7 else f"{re:.6f} {'+' if im >= 0 else '−'} {abs(im):.6f}i"


def _num(x, fmt: str) -> str:
    return "–" if x is None else format(x, fmt)


def doc_tables(record: dict) -> str:
    """The generated part of the document, every number from ``record`` (summary.json)."""
    lengths = record["lengths"].split(",")
    out = [BEGIN, "", "The validation (`comanwalk.analysis.floquet.validation`):", ""]
    out.append("| system | exact multipliers | estimated | error | step ε |")
    out.append("|---|---|---|---:|---:|")
    for name, v in record["validation"].items():
        if name == "rimless wheel":
            exact, est = f"{v['exact']:.6f}", f"{v['estimate']:.6f}"
            name = (
                f"rimless wheel, α = 0.3, γ = 0.08 rad (fixed point {v['fixed_point']:.6f} "
                f"rad/s, exact {v['fixed_point_exact']:.6f})"
            )
        else:
            exact = ", ".join(_complex(*z) for z in v["exact"])
            est = ", ".join(_complex(*z) for z in v["estimate"])
            name = f"driven oscillator, ζ = {name.split('=')[1]}"
        out.append(f"| {name} | {exact} | {est} | {v['error']:.1e} | {v['eps']:g} |")
    out += ["", "Every stable gait of each run walked again (`comanwalk verify RUN --all "
           f"--steps {record['lengths']}`): how many keep their outcome.", ""]  # fmt: skip
    out.append("| servo | V_d [m/s] | seed | stable gaits (their outcomes) | "
               + " | ".join(f"persist over {n} steps" for n in lengths)
               + " | persist over all |")  # fmt: skip
    out.append("|---|---|---:|---|" + "---:|" * (len(lengths) + 1))
    for e in record["runs"].values():
        outcomes = ", ".join(f"{k} {v}" for k, v in e["outcomes"].items())
        cells = " | ".join(_pct(e[n]["persists"], e["stable"]) for n in lengths)
        out.append(f"| {e['servo']} | {e['speed']} | {e['seed']} | {e['stable']} ({outcomes}) | "
                   f"{cells} | {_pct(e['every_length'], e['stable'])} |")  # fmt: skip
    cmd = f"comanwalk stride RUN --top 3 --steps {STRIDE_STEPS}"
    out += ["", "The stride map of the three best gaits that persist over every length, "
            f"seed 1 of each (`{cmd}`):", ""]  # fmt: skip
    head = [
        "servo",
        "V_d [m/s]",
        "trial",
        "θ (step, sway) [cm]",
        "strides apart",
        "periodic",
        "distances shrink by",
        "\\|λ\\|max",
        "outside",
        "ε",
        "steady",
        "slowest mode in",
    ]
    out.append("| " + " | ".join(head) + " |")
    out.append("|---|---|---:|---|---|---:|---|---:|---:|---:|---|---|---|")
    for e in record["runs"].values():
        for r in e["stride"]:
            eps = (
                "–"
                if r["eps"] is None
                else (f"{r['eps']:g}" + ("" if r["converged"] else " (not converged)"))
            )
            out.append(
                f"| {e['servo']} | {e['speed']} | {r['trial']} | {r['section']} | "
                f"{r['theta_cm'][0]}, "
                f"{r['theta_cm'][1]} | {_num(r['distance'], '.3g')} | "
                f"{'yes' if r['periodic'] else 'no'} | {_num(r['rate'], '.3f')} | "
                f"{_num(r['max_modulus'], '.4f')} | "
                f"{_num(r['n_outside'], 'd')} | {eps} | {'yes' if r['steady'] else 'no'} | "
                f"{', '.join(f'`{c}`' for c in r['mode']) or '–'} |"
            )
    if record["searches"]:
        out += ["", f"RLPF scoring {SEARCH_STEPS}-step walks (`comanwalk learn --config … --steps "
                f"{SEARCH_STEPS}`) against the paper's 4-step search, same seeds: stable gaits "
                f"that persist over {SEARCH_CHECK} steps, and the cost.", ""]  # fmt: skip
        out.append(f"| V_d [m/s] | seed | search | trials | stable | persist over {SEARCH_CHECK} "
                   "steps | trials' wall time [s] | simulated time [s] |")  # fmt: skip
        out.append("|---|---:|---|---:|---:|---:|---:|---:|")
        for s in record["searches"].values():
            base = record["runs"].get(f"paper {s['speed']} {s['seed']}")
            rows = []
            if base is not None:
                rows.append(("4 steps (paper)", base))
            rows.append((f"{SEARCH_STEPS} steps", s))
            for label, e in rows:
                c = e.get(SEARCH_CHECK)
                out.append(
                    f"| {s['speed']} | {s['seed']} | {label} | {e['cost']['trials']} | "
                    f"{e['stable']} | {'–' if c is None else _pct(c['persists'], e['stable'])} | "
                    f"{e['cost']['trial_wall_s']:.0f} | {e['cost']['sim_s']:.0f} |"
                )
    out += ["", END]
    return "\n".join(out)


def write_docs(doc: Path = DOC, root: Path = PROJECT_DIR) -> None:
    """Rewrite the generated part of ``doc`` from ``results/beyond/steady/summary.json``."""
    record = json.loads((root / OUT / "summary.json").read_text())
    rewrite_generated(doc, BEGIN, END, doc_tables(record))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv == ["--docs"]:
        write_docs()
        return 0
    if argv != ["--summary"]:
        print("usage: python -m comanwalk.tools.steady --summary | --docs   (the runs: "
              "comanwalk campaign steady --resume)", file=sys.stderr)  # fmt: skip
        return 2
    (PROJECT_DIR / OUT).mkdir(parents=True, exist_ok=True)
    atomic_write_json(PROJECT_DIR / OUT / "summary.json", summary())
    figure = plot()
    write_docs()
    print(f"wrote: {OUT}/summary.json, {figure}, {DOC.relative_to(PROJECT_DIR)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
