"""Long walks of a run's best gaits (``comanwalk verify RUN_DIR``): steady gaits or lucky starts?

The paper's reward, and a run's, judge a gait by its four steps. Four steps can be a
transient: a gait that stands for four may fall on the sixth. ``verify`` takes the ``top``
best stable gaits of a run (by reward, the earlier trial on ties) and walks each of them
again with more steps (``steps``, e.g. 8, 16, 32), θ and every other setting as the run
stored them, on the same farm. Each length is a store of its own under ``out`` (default
``RUN_DIR/verify``): ``steps-<N>/`` with ``trials.parquet`` (trial i is the i-th gait picked;
``run.json`` records the run, the source trials and N) so that ``comanwalk plot`` and
``report`` read it like any run, and a second invocation completes what a kill left and
simulates nothing twice. ``verify.json`` gives, per gait, the outcome and V of the run's own
trial and of each longer walk, and a verdict per length: ``persists`` (the same outcome),
``falls``, or ``changes outcome`` (to the outcome named); ``comanwalk.tools.reproduce``'s
8-step check of the committed runs is the same measurement.

The step budget ``sim.max_steps`` of a long walk is scaled with its length (it only bounds a
trial; it changes none of its numbers).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd

from comanwalk import config as cfgmod
from comanwalk.errors import UsageError
from comanwalk.gait import parameters as gait_parameters
from comanwalk.limits import MAX_STEPS, check_count
from comanwalk.outcome.criteria import read_outcome, stable_mask
from comanwalk.runs.grid import store_in_chunks
from comanwalk.runs.jobs import TrialJob
from comanwalk.runs.progress import Progress
from comanwalk.runs.store import (
    RunStore,
    atomic_write_json,
    check_unedited,
    is_empty_dir,
    json_safe,
    load_run,
)

__all__ = ["VERDICTS", "VERIFY_DIR", "best_stable", "verdict", "verify_run"]

#: Where ``verify`` stores its walks unless told otherwise (inside the run directory).
VERIFY_DIR = "verify"
#: What a longer walk says about a gait.
VERDICTS = ("persists", "falls", "changes outcome")


def best_stable(trials: pd.DataFrame, top: int) -> pd.DataFrame:
    """The ``top`` best stable trials of a run by reward (the earlier trial on ties)."""
    stable = trials[stable_mask(trials)]
    return stable.sort_values(["reward", "trial"], ascending=[False, True]).head(top)


def verdict(before: str, after: str) -> str:
    """A longer walk's verdict on a gait whose own trial's outcome was ``before``."""
    if after == before:
        return "persists"
    return "falls" if after == "fall" else "changes outcome"


def _walk_store(out: Path, spec: dict, cfg: cfgmod.Config) -> RunStore:
    """The store of one length: created, or reopened when it holds the same walks."""
    if out.exists() and not is_empty_dir(out):
        store = RunStore.open(out)
        check_unedited(out, store.meta)
        same = store.meta.get("verify") == spec and cfgmod.comparable(
            store.meta.get("config", {})
        ) == cfgmod.comparable(cfg)
        if not same:
            raise UsageError(
                f"{out} holds other walks (another run, other gaits or another configuration); "
                "give another --out"
            )
        return store
    return RunStore.create(
        out, {"verify": spec, "config": cfgmod.to_dict(cfg), "seed": cfg.run.seed}
    )


def verify_run(
    run_dir: str | Path,
    top: int | None = 10,
    steps: tuple[int, ...] = (8,),
    out: str | Path | None = None,
    workers: int | None = None,
    chunk: int = 10,
    progress=sys.stderr,
) -> dict:
    """Walk the ``top`` best stable gaits of ``run_dir`` (None: every stable gait) with each
    number of ``steps``
    (module docstring); returns the ``verify.json`` document (also written into ``out``;
    an undefined number, such as the step error of a walk that fell first, is None).

    Raises:
        UsageError: a bad ``top`` or ``steps``, a run without stable gaits, an ``out`` that
            holds other walks.
        StoreError: an unreadable run.
    """
    if top is not None:
        check_count("--top", top, 1, 10_000)
    steps = tuple(steps)
    if not steps:
        raise UsageError("--steps needs at least one number of steps")
    for n in steps:
        check_count("--steps", n, 1, MAX_STEPS)
    run_dir = Path(run_dir)
    source = load_run(run_dir, need_trials=True)
    cfg = source.config
    picked = best_stable(source.trials, len(source.trials) if top is None else top)
    if picked.empty:
        raise UsageError(f"{run_dir} has no stable gait to verify")
    out = run_dir / VERIFY_DIR if out is None else Path(out)
    names = cfg.gait.parameter_names
    gaits = picked.to_dict("records")
    doc: dict = {
        "run": str(run_dir),
        "top": len(picked),
        "steps_of_the_run": int(cfg.gait.n_steps),
        "steps": list(steps),
        "gaits": [
            {
                "trial": int(g["trial"]),
                **{n: float(g[n]) for n in names},
                "outcome": read_outcome(g),
                "speed_mps": float(g["speed_mps"]),
                "walks": {},
            }
            for g in gaits
        ],
    }
    for n in steps:
        cfg_n = cfgmod.with_walk_length(cfg, n)
        if workers is not None:
            cfg_n = cfgmod.with_overrides(cfg_n, {"run": {"workers": int(workers)}})
        spec = {
            "run": str(run_dir),
            "source_trials": [int(g["trial"]) for g in gaits],
            "n_steps": int(n),
        }
        store = _walk_store(out / f"steps-{n}", spec, cfg_n)
        done = len(store.trials)
        todo = list(range(done, len(gaits)))
        bar = Progress(len(gaits), done, progress, label=f"verify {n} steps",
                       speed_mps=cfg.run.speed_mps)  # fmt: skip
        jobs = [
            TrialJob.from_theta(
                i + 1, [gaits[i][p] for p in names], names, cfg.run.speed_mps,
                int(gaits[i]["seed"]),
            )
            for i in todo
        ]  # fmt: skip
        store_in_chunks(store, cfg_n, jobs, chunk, bar)
        walked = store.trials.sort_values("trial").to_dict("records")
        for g, w in zip(doc["gaits"], walked, strict=True):
            after = read_outcome(w)
            g["walks"][str(n)] = {
                "outcome": after,
                "speed_mps": float(w["speed_mps"]),
                "step_error_m": float(w["step_error_m"]),
                "verdict": verdict(g["outcome"], after),
            }
    doc["counts"] = {
        str(n): {v: sum(1 for g in doc["gaits"] if g["walks"][str(n)]["verdict"] == v)
                 for v in VERDICTS}
        for n in steps
    }  # fmt: skip
    doc = json_safe(doc)  # a walk that fell before its first foothold has no error: null
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "verify.json", doc)
    return doc


def verify_table(doc: dict) -> str:
    """The walks of a ``verify.json`` document as an aligned text table and a count line."""
    steps = [str(n) for n in doc["steps"]]
    head = ["trial", "θ", f"{doc['steps_of_the_run']} steps (run)"] + [f"{n} steps" for n in steps]
    rows = []
    for g in doc["gaits"]:
        theta = "/".join(f"{100 * g[p.name]:.1f}" for p in gait_parameters.BASE)
        cells = [str(g["trial"]), f"{theta} cm", f"{g['outcome']} {g['speed_mps']:.3f}"]
        cells += [f"{g['walks'][n]['outcome']} {g['walks'][n]['speed_mps']:.3f}" for n in steps]
        rows.append(cells)
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
             for r in [head, *rows]]  # fmt: skip
    for n in steps:
        c = doc["counts"][n]
        lines.append(
            f"over {n} steps: {c['persists']} persist, {c['falls']} fall, "
            f"{c['changes outcome']} change outcome (of {len(doc['gaits'])}; V in m/s)"
        )
    return "\n".join(lines)


def read_verify(out: str | Path) -> dict:
    """A ``verify.json`` document."""
    return json.loads((Path(out) / "verify.json").read_text())
