"""The committed reproduction runs still reproduce: the best gait of a run, re-simulated with
the run's stored configuration, gives exactly its logged row (issue "Reproduce", and a guard
against a silent change of the physics: if this fails after an intended model change, rerun
`make reproduce` and commit the new results).

"Exactly" holds on any CPU for a store made with comanwalk's CPU-independent arithmetic
(:data:`comanwalk.runs.trial.ARITHMETIC` in its ``run.json``). A store logged before it was
made by arithmetic that rounded by the CPU, and today's plan differs from it in the last bit:
its re-simulation is checked on what survives chaos, the status, the fall and the outcome
(:func:`comanwalk.runs.trial.reproduction_verdict`), and each such check says so as a warning
in the test summary."""

import json
import warnings
from pathlib import Path

import pytest

from comanwalk.runs.store import load_run
from comanwalk.runs.trial import reproduction_verdict, resimulate

RESULTS = Path(__file__).resolve().parent.parent / "results" / "reproduction"


def _say(run, trial: int, note: str) -> None:
    """A reproduction that was not exact (an older store checked on its outcome) is
    reported in the test summary, never silently passed."""
    if note:
        warnings.warn(f"{run} trial {trial}: {note}", UserWarning, stacklevel=2)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("root", "run"),
    [
        (RESULTS, "v0.05-seed1"),
        (RESULTS, "v0.15-seed1"),
        (RESULTS, "v0.05-literal"),
        (RESULTS.parent / "beyond" / "compensated", "v0.15-seed1"),
    ],
)
def test_best_gait_of_a_committed_run_reproduces_exactly(root, run):
    summary = root / "summary.json"  # committed: a missing file is a failure, not a skip
    best = json.loads(summary.read_text())["runs"][run]["best"]
    rec, row, diffs = resimulate(root / run, best["trial"])
    reproduced, note = reproduction_verdict(load_run(root / run).meta, rec, row, diffs)
    assert reproduced, note
    _say(run, best["trial"], note)
    assert not row["fell"] and not rec["fell"]
    assert rec["outcome"] == row["outcome"] == best["outcome"]


BEYOND = RESULTS.parent / "beyond"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("run", "trial", "cot"), [("v0.05-5d-seed1", 141, 2.99), ("sweep-seed1/v0.1", 39, 2.60)]
)
def test_quoted_gaits_of_the_beyond_the_paper_runs_reproduce_exactly(run, trial, cot):
    """The cheapest stable gait of the 5-D search and the most efficient stable gait of the
    gait map at 0.10 m/s, with the costs of transport docs/beyond_the_paper.md quotes,
    re-simulate to their logged rows."""
    rec, row, diffs = resimulate(BEYOND / run, trial)
    reproduced, note = reproduction_verdict(load_run(BEYOND / run).meta, rec, row, diffs)
    assert reproduced, note
    _say(run, trial, note)
    assert not row["fell"] and not rec["fell"]
    assert round(row["cost_of_transport"], 2) == cot


#: Of the servo study's 30 sensitivity grids (one per servo and variation, all made by the
#: same grid command), the sample re-simulated here: the baseline of each servo and the
#: variation that changes the step loop's inputs (the velocity feed-forward off). The other
#: variations only change configuration values the re-simulated ones already pass through.
SENSITIVITY_SAMPLE = ("baseline", "no_velocity_ff")
#: The long walks (``RUN/verify/steps-N``: one store per length, all made by the code path of
#: the run's own trials with more steps) that are sampled: the shortest and the longest of one
#: 4-step reproduction, and the check of one 8-step search.
VERIFY_SAMPLE = (
    "reproduction/v0.05-seed1/verify/steps-8",
    "reproduction/v0.05-seed1/verify/steps-32",
    "beyond/steady/v0.05-8steps-seed1/verify/steps-32",
)


def _sampled(d: Path) -> bool:
    """Whether the sample test re-simulates run ``d``: every run, except that of the
    sensitivity grids only :data:`SENSITIVITY_SAMPLE`, of the long walks those of
    :data:`VERIFY_SAMPLE`, of the N-step searches seed 1, and of the comparison's 25 searches
    (5 methods × 5 seeds, one code path each) one seed per method, a different seed for each
    method (``test_compare`` checks each method's determinism)."""
    if d.parent.parent.name == "sensitivity":
        return d.name in SENSITIVITY_SAMPLE
    if d.parent.name == "verify":  # the long walks: one code path, sampled on one run
        return d.relative_to(RESULTS.parent).as_posix() in VERIFY_SAMPLE
    if d.parent.name == "steady":  # the N-step searches: one seed per speed
        return d.name.endswith("-seed1")
    if d.parent.name.startswith("compare-") and "-seed" in d.name:
        method, _, seed = d.name.rpartition("-seed")
        methods = sorted(p.name.rpartition("-seed")[0] for p in d.parent.glob("*-seed0"))
        return method in methods and int(seed) == methods.index(method) % 5
    return True


def _run_dirs() -> list[Path]:
    root = RESULTS.parent
    return [d for d in sorted(p.parent for p in root.rglob("trials.parquet")) if _sampled(d)]


def _sample_trial(run_dir: Path) -> int:
    """One simulated trial of a run, picked without looking at its outcome: the middle one
    (by trial number) of the trials that reached the simulator."""
    import pandas as pd

    df = pd.read_parquet(run_dir / "trials.parquet", columns=["trial", "status"])
    simulated = df[df["status"] == "ok"].sort_values("trial")
    if simulated.empty:
        simulated = df.sort_values("trial")
    return int(simulated["trial"].iloc[len(simulated) // 2])


@pytest.mark.slow
@pytest.mark.parametrize("run_dir", _run_dirs(), ids=lambda p: str(p.relative_to(RESULTS.parent)))
def test_a_sample_trial_of_every_committed_run_reproduces(run_dir):
    """Every committed run directory still loads, and one of its trials re-simulates to its
    logged row (a guard for moves of code: the physics, the planner and the readers of old
    stores stay as they were)."""
    trial = _sample_trial(run_dir)
    rec, row, diffs = resimulate(run_dir, trial)
    reproduced, note = reproduction_verdict(load_run(run_dir).meta, rec, row, diffs)
    assert reproduced, f"trial {trial}: {note}"
    _say(run_dir.relative_to(RESULTS.parent), trial, note)
    assert rec["outcome"] == row["outcome"]
