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


def test_reproduction_verdict_is_exact_at_home_and_close_elsewhere():
    """In the float environment that logged a row, any difference fails; a row from another
    environment (or an old run without one) passes only if the outcome is the same and every
    number agrees to CROSS_MACHINE_RTOL."""
    from comanwalk.runs.trial import (
        CROSS_MACHINE_RTOL,
        float_environment,
        largest_relative_difference,
        reproduction_verdict,
    )

    row = {"status": "ok", "fell": False, "fall_reason": "", "speed_mps": 0.05, "energy_j": 300.0}
    near = dict(row, energy_j=300.0 * (1 + 0.5 * CROSS_MACHINE_RTOL))
    far = dict(row, energy_j=300.0 * (1 + 3 * CROSS_MACHINE_RTOL))
    fallen = dict(near, fell=True)
    here = {"versions": {"float_environment": float_environment()}}
    there = {"versions": {"float_environment": "x86_64 AVX512_SKX openblas:SkylakeX"}}
    old = {"versions": {}}
    assert reproduction_verdict(here, row, row, []) == (True, "")
    assert not reproduction_verdict(here, near, row, ["energy_j"])[0]
    for meta in (there, old):
        ok, note = reproduction_verdict(meta, near, row, ["energy_j"])
        assert ok and "agree to" in note
        assert not reproduction_verdict(meta, far, row, ["energy_j"])[0]
        assert not reproduction_verdict(meta, fallen, row, ["energy_j", "fell"])[0]
    assert largest_relative_difference(far, row) == pytest.approx(3 * CROSS_MACHINE_RTOL, rel=1e-3)
    assert largest_relative_difference(fallen, row) == float("inf")
