"""Tests of comanwalk.runs.farm: records for every trial, whatever the trial function does."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from comanwalk.config import Config
from comanwalk.errors import FarmError
from comanwalk.outcome.reward import reward
from comanwalk.runs.farm import Farm
from comanwalk.runs.jobs import TrialJob, execute, failed_record, trial_seed

CFG = Config()
SPEED = 0.05
FALLEN = reward(True, 0.0, SPEED, CFG.reward)


# Trial functions injected into the workers (module level: picklable by reference).
def fake_trial(step_size_m, sway_m, speed_mps, cfg, seed=None):
    """A cheap deterministic trial: the reward is a smooth function of θ."""
    r = 1000.0 + 1000.0 * np.exp(-((step_size_m - 0.06) ** 2 + (sway_m - 0.05) ** 2) / 0.001)
    return {
        "status": "ok",
        "fell": False,
        "fall_reason": "",
        "speed_mps": speed_mps,
        "reward": float(r),
        "step_size_m": step_size_m,
        "lateral_sway_m": sway_m,
        "desired_speed_mps": speed_mps,
        "seed": seed,
        "pid": os.getpid(),
        "wall_time_s": 0.0,
    }


def misbehaving_trial(step_size_m, sway_m, speed_mps, cfg, seed=None):
    """Trial 'kind' chosen by the step size: 0.01 raises, 0.02 hangs, 0.03 kills its process."""
    if step_size_m == 0.01:
        raise ValueError("boom in the trial")
    if step_size_m == 0.02:
        time.sleep(120)
    if step_size_m == 0.03:
        os._exit(13)
    return fake_trial(step_size_m, sway_m, speed_mps, cfg, seed)


def bad_record_trial(step_size_m, sway_m, speed_mps, cfg, seed=None):
    rec = fake_trial(step_size_m, sway_m, speed_mps, cfg, seed)
    rec["reward"] = float("nan")
    return rec


def jobs_for(steps, run_seed=0):
    return [
        TrialJob(trial=n, step_size_m=s, sway_m=0.05, speed_mps=SPEED, seed=trial_seed(run_seed, n))
        for n, s in enumerate(steps, start=1)
    ]


def test_trial_seed_is_the_spawned_child_of_the_run_seed():
    children = np.random.SeedSequence(7).spawn(5)
    for n, child in enumerate(children, start=1):
        assert trial_seed(7, n) == int(child.generate_state(1, dtype=np.uint32)[0])
    assert len({trial_seed(7, n) for n in range(1, 50)}) == 49
    assert trial_seed(7, 3) != trial_seed(8, 3)


def test_execute_turns_an_exception_into_a_failed_record():
    job = jobs_for([0.01])[0]
    rec = execute(misbehaving_trial, job, CFG)
    assert rec["status"] == "failed" and rec["fell"] is True
    assert rec["error"].startswith("ValueError: boom in the trial")
    assert "misbehaving_trial" in rec["error"]
    assert rec["reward"] == FALLEN and rec["speed_mps"] == 0.0
    assert rec["seed"] == job.seed


def test_a_record_with_a_non_finite_reward_is_failed():
    rec = execute(bad_record_trial, jobs_for([0.05])[0], CFG)
    assert rec["status"] == "failed" and "finite" in rec["error"]
    assert rec["reward"] == FALLEN


def test_failed_record_counts_as_a_fall_at_zero_speed():
    rec = failed_record(jobs_for([0.05])[0], "timeout", "hung", CFG, 1.5)
    assert rec["status"] == "timeout" and rec["fell"] and rec["speed_mps"] == 0.0
    assert rec["reward"] == FALLEN and rec["error"] == "hung" and rec["wall_time_s"] == 1.5


def test_farm_rejects_bad_settings():
    with pytest.raises(FarmError, match="unknown backend"):
        Farm(CFG, backend="spark")
    with pytest.raises(FarmError, match="workers"):
        Farm(CFG, workers=0)
    with pytest.raises(FarmError, match="scheduler"):
        Farm(CFG, backend="dask", scheduler=None)


def test_workers_are_reused_across_batches_and_results_keep_job_order():
    steps = [0.04, 0.05, 0.06, 0.07, 0.08]
    with Farm(CFG, workers=2, trial_fn=fake_trial) as farm:
        first = farm.run(jobs_for(steps))
        second = farm.run(jobs_for(steps))
    assert [r["step_size_m"] for r in first] == steps
    assert [r["reward"] for r in first] == [r["reward"] for r in second]
    pids = {r["pid"] for r in first + second}
    assert 1 <= len(pids) <= 2  # the same two processes served both batches
    assert all(r["status"] == "ok" for r in first)


@pytest.mark.parametrize("workers", [1, 2])
def test_raising_hanging_and_dying_trials_become_rows_and_the_batch_completes(workers):
    steps = [0.05, 0.01, 0.06, 0.02, 0.03, 0.07]
    jobs = jobs_for(steps)
    t0 = time.monotonic()
    with Farm(CFG, workers=workers, trial_timeout_s=3.0, trial_fn=misbehaving_trial) as farm:
        recs = farm.run(jobs)
        again = farm.run(jobs_for([0.04]))  # the farm still works after restarts
    elapsed = time.monotonic() - t0
    by_step = dict(zip(steps, recs, strict=True))
    assert [r["seed"] for r in recs] == [j.seed for j in jobs]
    for s in (0.05, 0.06, 0.07):
        assert by_step[s]["status"] == "ok"
        assert by_step[s]["reward"] == fake_trial(s, 0.05, SPEED, CFG)["reward"]
    raised, hung, died = by_step[0.01], by_step[0.02], by_step[0.03]
    assert raised["status"] == "failed" and "boom in the trial" in raised["error"]
    assert hung["status"] == "timeout" and "3 s" in hung["error"]
    assert hung["wall_time_s"] >= 3.0
    assert died["status"] == "failed" and "worker process died" in died["error"]
    for r in (raised, hung, died):
        assert r["fell"] is True and r["speed_mps"] == 0.0 and r["reward"] == FALLEN
    assert again[0]["status"] == "ok"
    assert elapsed < 60  # the hung trial (sleeping 120 s) was killed, not waited for


def test_dask_backend_records_raising_and_hanging_trials():
    distributed = pytest.importorskip("distributed")
    steps = [0.05, 0.01, 0.02, 0.06]
    with (
        distributed.LocalCluster(
            n_workers=2,
            processes=True,
            threads_per_worker=1,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster, set_as_default=False) as client,
    ):
        with Farm(
            CFG, backend="dask", client=client, trial_timeout_s=3.0, trial_fn=misbehaving_trial
        ) as farm:
            recs = farm.run(jobs_for(steps))
            again = farm.run(jobs_for([0.07]))
    by_step = dict(zip(steps, recs, strict=True))
    assert by_step[0.05]["status"] == by_step[0.06]["status"] == "ok"
    assert by_step[0.01]["status"] == "failed" and "boom" in by_step[0.01]["error"]
    assert by_step[0.02]["status"] == "timeout" and by_step[0.02]["reward"] == FALLEN
    assert again[0]["status"] == "ok"
