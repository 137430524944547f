"""comanwalk verify: a run's best stable gaits walked for more steps, in resumable stores of
their own, each walk the same trial as a direct simulation of that gait with more steps."""

import json

import pyarrow.parquet as pq
import pytest
from support import short

from comanwalk import config as cfgmod
from comanwalk.errors import UsageError
from comanwalk.runs.store import TRIALS_FILE, load_run, read_trials
from comanwalk.runs.trial import run_trial
from comanwalk.runs.verify import best_stable, verdict, verify_run, verify_table


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A stored run of shortened trials (1 step) with two stable gaits or more: the gaits
    simulated by run_trial and stored as a run stores them (the first marked fallen)."""
    from support import store_run

    cfg = cfgmod.from_dict(short({"run": {"seed": 3, "workers": 1}}))
    recs = []
    for i, (step, sway) in enumerate([(0.05, 0.0), (0.02, 0.04), (0.03, 0.05), (0.01, 0.03)]):
        rec = run_trial(step, sway, cfg.run.speed_mps, cfg, seed=i + 1)
        if i == 0:
            rec.update(fell=True, outcome="fall", reward=500.0)
        recs.append({k: v for k, v in rec.items() if k not in ("wall_time_s",)})
    out = tmp_path_factory.mktemp("verify") / "run"
    store_run(out, cfg, recs)
    assert (~read_trials(out)["fell"]).sum() >= 2
    return out


def test_the_best_stable_gaits_walk_again_with_more_steps(run_dir, tmp_path):
    out = tmp_path / "walks"
    doc = verify_run(run_dir, top=2, steps=(2, 3), out=out, workers=1, progress=None)
    src = load_run(run_dir)
    picked = best_stable(src.trials, 2)
    assert [g["trial"] for g in doc["gaits"]] == picked["trial"].tolist()
    for n in (2, 3):
        walks = read_trials(out / f"steps-{n}")
        assert walks["step_size_m"].tolist() == picked["step_size_m"].tolist()
        assert json.loads((out / f"steps-{n}" / "run.json").read_text())["verify"]["n_steps"] == n
        # each walk is the gait simulated directly with n steps, bit for bit
        g = picked.iloc[0]
        cfg_n = cfgmod.with_overrides(src.config, {"gait": {"n_steps": n}})
        rec = run_trial(g["step_size_m"], g["lateral_sway_m"], g["desired_speed_mps"], cfg_n)
        row = walks.iloc[0]
        for col in ("speed_mps", "distance_m", "reward", "energy_j", "sim_time_s", "outcome"):
            assert rec[col] == row[col] or (rec[col] is None and row[col] != row[col]), col
        assert row["sim_time_s"] > g["sim_time_s"]  # longer walks
        counts = doc["counts"][str(n)]
        assert sum(counts.values()) == len(picked) >= 1
        for gait in doc["gaits"]:
            w = gait["walks"][str(n)]
            assert w["verdict"] == verdict(gait["outcome"], w["outcome"])
    assert "over 3 steps:" in verify_table(doc)
    assert json.loads((out / "verify.json").read_text()) == json.loads(json.dumps(doc))


def test_a_second_invocation_completes_and_simulates_nothing_twice(run_dir, tmp_path):
    out = tmp_path / "walks"
    verify_run(run_dir, top=2, steps=(2,), out=out, workers=1, progress=None)
    table = pq.read_table(out / "steps-2" / TRIALS_FILE)
    pq.write_table(table.slice(0, 1), out / "steps-2" / TRIALS_FILE)  # as if killed after one
    doc = verify_run(run_dir, top=2, steps=(2,), out=out, workers=1, progress=None)
    back = read_trials(out / "steps-2")
    assert back["trial"].tolist() == list(range(1, len(doc["gaits"]) + 1))
    before = (out / "steps-2" / TRIALS_FILE).read_bytes()
    assert verify_run(run_dir, top=2, steps=(2,), out=out, workers=1, progress=None) == doc
    assert (out / "steps-2" / TRIALS_FILE).read_bytes() == before  # finished: nothing rerun
    with pytest.raises(UsageError, match="holds other walks"):
        verify_run(run_dir, top=1, steps=(2,), out=out, workers=1, progress=None)


def test_a_walk_without_a_step_error_is_written_as_null(run_dir, tmp_path, monkeypatch):
    """A walk that falls before its first foothold check has no step error (NaN in the
    store); verify.json, which refuses non-finite numbers, records null for it."""
    import comanwalk.runs.grid as grid

    real = grid.Farm

    class FallingFarm(real):
        def run(self, jobs):
            recs = super().run(jobs)
            for r in recs:
                r.update(fell=True, outcome="fall", step_error_m=float("nan"))
            return recs

    monkeypatch.setattr(grid, "Farm", FallingFarm)
    out = tmp_path / "walks"
    doc = verify_run(run_dir, top=1, steps=(2,), out=out, workers=1, progress=None)
    walk = doc["gaits"][0]["walks"]["2"]
    assert walk["step_error_m"] is None and walk["verdict"] == "falls"
    assert json.loads((out / "verify.json").read_text()) == doc
    assert doc["counts"]["2"]["falls"] == 1


def test_all_walks_every_stable_gait(run_dir, tmp_path):
    doc = verify_run(run_dir, top=None, steps=(2,), out=tmp_path / "w", workers=1, progress=None)
    stable = best_stable(load_run(run_dir).trials, 100)
    assert doc["top"] == len(doc["gaits"]) == len(stable) >= 2
    assert [g["trial"] for g in doc["gaits"]] == stable["trial"].tolist()


def test_bad_requests_are_refused():
    assert verdict("walk", "walk") == "persists" and verdict("walk", "fall") == "falls"
    assert verdict("shuffle", "creep") == "changes outcome"
    with pytest.raises(UsageError, match="--steps"):
        verify_run("nowhere", top=2, steps=(), progress=None)
    with pytest.raises(UsageError, match="--top"):
        verify_run("nowhere", top=0, steps=(8,), progress=None)
