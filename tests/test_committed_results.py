"""The committed reproduction runs still reproduce: the best gait of a run, re-simulated with
the run's stored configuration, gives exactly its logged row (issue "Reproduce", and a guard
against a silent change of the physics: if this fails after an intended model change, rerun
`make reproduce` and commit the new results)."""

import json
from pathlib import Path

import pytest

from comanwalk.trial import resimulate

RESULTS = Path(__file__).resolve().parent.parent / "results" / "reproduction"


@pytest.mark.slow
@pytest.mark.parametrize("run", ["v0.05-seed1", "v0.15-seed1"])
def test_best_gait_of_a_committed_run_reproduces_exactly(run):
    summary = RESULTS / "summary.json"
    if not (RESULTS / run / "trials.parquet").exists():
        pytest.skip(f"{run} is not committed")
    best = json.loads(summary.read_text())["runs"][run]["best_trial"]
    _, row, diffs = resimulate(RESULTS / run, best)
    assert diffs == [], diffs
    assert not row["fell"]


BEYOND = RESULTS.parent / "beyond"


@pytest.mark.slow
@pytest.mark.parametrize(("run", "trial"), [("v0.05-5d-seed1", 161), ("sweep-seed1/v0.08", 118)])
def test_quoted_gaits_of_the_beyond_the_paper_runs_reproduce_exactly(run, trial):
    """The cheapest walking gait of the 5-D search (docs/beyond_the_paper.md) and the most
    efficient 0.08 m/s gait of the gait map re-simulate to their logged rows."""
    if not (BEYOND / run / "trials.parquet").exists():
        pytest.skip(f"{run} is not committed")
    rec, row, diffs = resimulate(BEYOND / run, trial)
    assert diffs == [], diffs
    assert not row["fell"] and row["foothold_error_m"] <= 0.01
