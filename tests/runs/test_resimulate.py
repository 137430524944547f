"""`comanwalk simulate --run DIR --trial N` reproduces the logged row exactly."""

import json

import pytest
from support import short
from typer.testing import CliRunner

from comanwalk import config as cfgmod
from comanwalk.cli import app
from comanwalk.runs.learn import learn
from comanwalk.runs.store import read_trials
from comanwalk.runs.trial import REPRODUCED_COLUMNS, resimulate

SHORT = short({"run": {"trials": 4, "seed": 5, "batch": 2, "workers": 1}, "rlpf": {"n_init": 2}})


def test_every_logged_trial_is_reproduced(tmp_path):
    cfg = cfgmod.with_overrides(cfgmod.Config(), SHORT)
    out = tmp_path / "run"
    learn(cfg, out, quiet=True)
    df = read_trials(out)
    for n in df["trial"]:
        rec, row, diffs = resimulate(out, int(n))
        assert diffs == [], (n, {k: (rec[k], row[k]) for k in diffs})
    best = int(df.sort_values("reward", ascending=False)["trial"].iloc[0])
    res = CliRunner().invoke(app, ["simulate", "--run", str(out), "--trial", str(best), "--json"])
    assert res.exit_code == 0, res.output
    printed = json.loads(res.stdout.strip().splitlines()[-1])
    logged = df[df["trial"] == best].iloc[0]
    for k in REPRODUCED_COLUMNS:
        if isinstance(logged[k], float) and logged[k] != logged[k]:
            assert printed[k] is None
        else:
            assert printed[k] == logged[k], k
    bad = CliRunner().invoke(app, ["simulate", "--run", str(out), "--trial", "99"])
    assert bad.exit_code == 2


def test_reproduction_verdict_is_exact_for_cpu_independent_stores_and_outcome_only_before():
    """A store made with today's CPU-independent arithmetic must be reproduced exactly: any
    difference fails, whatever machine logged it. A store logged before passes when its
    status, fall and outcome hold (chaos moves every number), and the note says so."""
    from comanwalk.runs.trial import (
        ARITHMETIC,
        largest_relative_difference,
        reproduction_verdict,
    )

    row = {"status": "ok", "fell": False, "fall_reason": "", "speed_mps": 0.05,
           "energy_j": 300.0, "outcome": "walk"}  # fmt: skip
    near = dict(row, energy_j=300.0 * (1 + 1e-12))
    far = dict(row, energy_j=330.0)
    fallen = dict(far, fell=True, outcome="fall")
    crept = dict(far, outcome="creep")
    exact = {"versions": {"arithmetic": ARITHMETIC, "float_environment": "x86_64 AVX2 ?"}}
    older = {"versions": {"float_environment": "x86_64 AVX2 openblas:Haswell"}}
    oldest = {"versions": {}}
    assert reproduction_verdict(exact, row, row, []) == (True, "")
    ok, note = reproduction_verdict(exact, near, row, ["energy_j"])
    assert not ok and "energy_j" in note
    for meta in (older, oldest):
        for rec in (near, far):
            ok, note = reproduction_verdict(meta, rec, row, ["energy_j"])
            assert ok and "outcome alone" in note and "CPU-independent" in note
        assert not reproduction_verdict(meta, fallen, row, ["energy_j", "fell", "outcome"])[0]
        ok, note = reproduction_verdict(meta, crept, row, ["energy_j", "outcome"])
        assert not ok and "outcome logged 'walk', re-simulated 'creep'" in note
    assert largest_relative_difference(far, row) == pytest.approx(30.0 / 330.0)
    assert largest_relative_difference(fallen, row) == float("inf")
