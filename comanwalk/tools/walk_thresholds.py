"""How many trials walk under other walk-label thresholds (``python -m
comanwalk.tools.walk_thresholds STORE…``): the threshold-sensitivity table of
``docs/reproduction.md``, "What walks".

A trial can walk only if it stood and its swing feet lifted (outcome ``walk`` or ``creep``);
this counts, for each store, how many of those pass each rule of :data:`RULES`: the rule of the
stores before schema version 5 (every landed ankle within 1 cm of its planned foothold,
accumulated over the walk), and the per-step rule (each step's own error within max(floor,
fraction × L), a planted foot sliding at most a bound) at several floors, fractions and
sliding bounds, the adopted one marked. Prints a Markdown table; ``--json`` prints the
counts.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from comanwalk.outcome.criteria import (
    PLANTED_SLIDE_M,
    STEP_TOLERANCE_FLOOR_M,
    STEP_TOLERANCE_FRACTION,
    WALKING_FOOTHOLD_ERROR_M,
    is_walk_step,
    outcomes,
)

#: (column heading, floor [m], fraction of L, planted-slide bound [m]); floor None: the
#: absolute rule of before (the accumulated foothold error within 1 cm).
RULES: tuple[tuple[str, float | None, float, float], ...] = (
    ("absolute 1 cm (before)", None, 0.0, math.inf),
    ("step ≤ 1 cm", 0.01, 0.0, PLANTED_SLIDE_M),
    ("max(1 cm, 10 % L)", 0.01, 0.10, PLANTED_SLIDE_M),
    ("**max(1 cm, 20 % L)**", STEP_TOLERANCE_FLOOR_M, STEP_TOLERANCE_FRACTION, PLANTED_SLIDE_M),
    ("max(1 cm, 30 % L)", 0.01, 0.30, PLANTED_SLIDE_M),
    ("max(2 cm, 20 % L)", 0.02, 0.20, PLANTED_SLIDE_M),
    ("max(1 cm, 20 % L), slide ≤ 2 cm", 0.01, 0.20, 0.02),
    ("max(1 cm, 20 % L), slide free", 0.01, 0.20, math.inf),
)


def counts(trials) -> dict:
    """{"candidates": stood with lifted feet, heading: walks under that rule} of one table."""
    kind = outcomes(trials)
    cand = trials[(kind == "walk") | (kind == "creep")]
    out = {"candidates": len(cand)}
    rows = cand.to_dict("records")
    for head, floor, frac, slide in RULES:
        if floor is None:
            n = sum(1 for r in rows if float(r["foothold_error_m"]) <= WALKING_FOOTHOLD_ERROR_M)
        else:
            n = sum(1 for r in rows if is_walk_step(r, None, floor, frac, slide))
        out[head] = n
    return out


def table(stores: list[Path]) -> tuple[str, dict]:
    from comanwalk.runs.store import read_trials

    docs = {}
    for s in stores:
        docs[str(s)] = counts(read_trials(s))
    heads = ["candidates"] + [r[0] for r in RULES]
    lines = ["| store | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    for name, c in docs.items():
        lines.append(f"| `{name}` | " + " | ".join(str(c[h]) for h in heads) + " |")
    return "\n".join(lines), docs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m comanwalk.tools.walk_thresholds")
    ap.add_argument("stores", nargs="+", type=Path, help="run directories")
    ap.add_argument("--json", action="store_true", help="print the counts as JSON")
    args = ap.parse_args(argv)
    for s in args.stores:
        if not (s / "trials.parquet").is_file():
            print(f"walk_thresholds: error: {s} has no trials.parquet", file=sys.stderr)
            return 2
    text, docs = table(args.stores)
    print(json.dumps(docs, indent=1) if args.json else text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
