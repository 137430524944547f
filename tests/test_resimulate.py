"""`comanwalk simulate --run DIR --trial N` reproduces the logged row exactly."""

import json

from support import short
from typer.testing import CliRunner

from comanwalk import config as cfgmod
from comanwalk.cli import app
from comanwalk.learn import learn
from comanwalk.store import read_trials
from comanwalk.trial import REPRODUCED_COLUMNS, resimulate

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
