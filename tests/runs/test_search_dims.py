"""Extra search dimensions (CoM height, double-support fraction, swing height) and the
ankle-to-sole height setting.

Trials are shortened as in ``test_learn.py`` (1 step, short holds, 0.5 ms physics step).
"""

from __future__ import annotations

import dataclasses
import io
import math

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import support

from comanwalk import config as cfgmod
from comanwalk.errors import UsageError
from comanwalk.gait.planner import EXTRA_PARAMETERS, GaitConfig, standing_trajectory
from comanwalk.physics.actuators import ActuatorConfig
from comanwalk.robot import model
from comanwalk.runs import learn as lm
from comanwalk.runs.columns import COLUMNS
from comanwalk.runs.farm import Farm
from comanwalk.runs.jobs import TrialJob
from comanwalk.runs.store import ADDED_GROUPS, TRIALS_FILE, read_trials
from comanwalk.runs.trial import REPRODUCED_COLUMNS, resimulate, row_extra, run_trial
from comanwalk.sim.config import SimConfig
from comanwalk.sim.world import simulate

ADDED_COLUMNS = ADDED_GROUPS[0]  # the gait's extra parameters

SHORT = support.short(
    {
        "run": {"speed_mps": 0.05, "trials": 8, "seed": 5, "batch": 2, "workers": 2},
        "rlpf": {"n_init": 4},
    }
)
THREE_D = {**SHORT, "gait": {**SHORT["gait"], "extra_parameters": ["double_support_fraction"]}}


def short(over: dict | None = None) -> cfgmod.Config:
    return cfgmod.with_overrides(cfgmod.from_dict(SHORT), over or {})


# ----------------------------------------------------------------------------- configuration


def test_extra_parameters_extend_names_and_box_in_order():
    g = GaitConfig(extra_parameters=("swing_height_m", "com_height_m"))
    assert g.parameter_names == ("step_size_m", "lateral_sway_m", "swing_height_m", "com_height_m")
    assert g.bounds == ((0.005, 0.15), (0.0, 0.10), (0.01, 0.06), (0.44, 0.53))
    assert GaitConfig().bounds == ((0.005, 0.15), (0.0, 0.10))  # the paper's 2-D box
    assert set(EXTRA_PARAMETERS) == set(ADDED_COLUMNS)  # every searchable one is stored


@pytest.mark.parametrize(
    "over, needle",
    [
        ({"extra_parameters": ["foot_length_m"]}, "unknown parameter 'foot_length_m'"),
        ({"extra_parameters": ["com_height_m", "com_height_m"]}, "twice"),
        ({"double_support_fraction_bounds": [0.0, 0.5]}, "inside (0, 1)"),
        ({"swing_height_bounds_m": [0.05, 0.02]}, "low < high"),
        ({"sole_height_m": 0.2}, "sole_height_m"),
    ],
)
def test_bad_gait_settings_are_config_errors(over, needle):
    with pytest.raises(cfgmod.ConfigError, match=None) as exc:
        cfgmod.from_dict({"gait": over})
    assert needle in str(exc.value)


def test_with_values_sets_the_pattern_and_checks_the_box():
    g = GaitConfig(extra_parameters=("com_height_m", "swing_height_m"))
    h = g.with_values({"com_height_m": 0.47, "swing_height_m": 0.05})
    assert (h.pattern.com_height_m, h.pattern.swing_height_m) == (0.47, 0.05)
    assert h.pattern_values() == {
        "com_height_m": 0.47,
        "double_support_fraction": g.pattern.double_support_fraction,
        "swing_height_m": 0.05,
    }
    with pytest.raises(ValueError, match="outside the box"):
        g.with_values({"com_height_m": 0.60})
    with pytest.raises(ValueError, match="not a searched"):
        g.with_values({"double_support_fraction": 0.3})
    with pytest.raises(ValueError, match="finite"):
        g.with_values({"swing_height_m": math.nan})


def test_sole_height_needs_the_corner_ground():
    with pytest.raises(ValueError, match="corners"):
        SimConfig(sole_height_m=0.0793, ground=_pybullet_ground())
    with pytest.raises(ValueError, match="sole_height_m"):
        SimConfig(sole_height_m=0.02)


def _pybullet_ground():
    from comanwalk.physics.ground import GroundConfig

    return GroundConfig(model="pybullet")


# ----------------------------------------------------------------------------- one trial


def test_a_searched_value_is_the_same_trial_as_that_pattern_setting():
    """extra = {"swing_height_m": 0.05} on a 3-D search must simulate exactly what the
    2-D search with pattern.swing_height_m = 0.05 simulates; and the value must matter."""
    cfg3 = short({"gait": {"extra_parameters": ["swing_height_m"]}})
    a = run_trial(0.06, 0.06, 0.05, cfg3, extra={"swing_height_m": 0.05})
    b = run_trial(0.06, 0.06, 0.05, short({"gait": {"pattern": {"swing_height_m": 0.05}}}))
    base = run_trial(0.06, 0.06, 0.05, short())
    for k in REPRODUCED_COLUMNS:
        assert a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]), k
    assert a["swing_height_m"] == 0.05 and base["swing_height_m"] == 0.03
    assert a["com_height_m"] == base["com_height_m"] == 0.51
    assert a["status"] == base["status"] == "ok"
    # A 5 cm instead of 3 cm swing apex lifts the foot higher: more motor work.
    assert a["energy_j"] > base["energy_j"] * 1.01


def test_job_from_theta_carries_the_extras_and_the_farm_passes_them():
    names = ("step_size_m", "lateral_sway_m", "com_height_m")
    job = TrialJob.from_theta(3, np.array([0.06, 0.05, 0.48]), names, 0.05, 7)
    assert (job.step_size_m, job.sway_m, job.extra) == (0.06, 0.05, (("com_height_m", 0.48),))
    with pytest.raises(ValueError, match="coordinates"):
        TrialJob.from_theta(3, [0.06, 0.05], names, 0.05, 7)
    cfg = short({"gait": {"extra_parameters": ["com_height_m"]}})
    with Farm(cfg, workers=1, backend="loky") as farm:
        rec = farm.run([job])[0]
    assert rec["status"] == "ok" and rec["com_height_m"] == 0.48
    direct = run_trial(0.06, 0.05, 0.05, cfg, extra={"com_height_m": 0.48})
    assert rec["distance_m"] == direct["distance_m"]


# ----------------------------------------------------------------------------- a 3-D search


@pytest.fixture(scope="module")
def three_d_run(tmp_path_factory):
    cfg = cfgmod.from_dict(THREE_D)
    out = tmp_path_factory.mktemp("run3d") / "run"
    res = lm.learn(cfg, out, progress=io.StringIO())
    return cfg, out, res


def test_a_3d_search_stores_the_points_rlpf_asked(three_d_run):
    cfg, out, res = three_d_run
    df = read_trials(out)
    assert len(df) == 8 and tuple(df.columns) == COLUMNS
    pts = df[list(cfg.gait.parameter_names)].to_numpy(dtype=float)
    lo, hi = np.array(cfg.gait.bounds).T
    assert np.all(pts >= lo) and np.all(pts <= hi)
    # RLPF replayed from scratch asks exactly the stored 3-D points.
    opt = lm.make_optimizer(cfg)
    for _, g in df.groupby("generation", sort=True):
        asked = opt.ask(len(g))
        np.testing.assert_array_equal(asked, g[list(cfg.gait.parameter_names)].to_numpy(float))
        opt.tell(asked, g["reward"].to_numpy(float))
    assert df["double_support_fraction"].nunique() == 8  # searched: every trial its own
    assert df["swing_height_m"].eq(0.03).all()  # not searched: the pattern's value
    assert "double_support_fraction" in res.summary


def test_a_3d_trial_resimulates_exactly_and_a_resume_replays(three_d_run, tmp_path):
    cfg, out, _ = three_d_run
    df = read_trials(out)
    rec, row, diffs = resimulate(out, 5)
    assert diffs == [] and rec["double_support_fraction"] == row["double_support_fraction"]
    assert row_extra(row, cfg) == {"double_support_fraction": row["double_support_fraction"]}
    # Truncate to two generations and resume: the same eight trials.
    part = tmp_path / "part"
    part.mkdir()
    for f in out.iterdir():
        (part / f.name).write_bytes(f.read_bytes())
    pq.write_table(pa.Table.from_pandas(df.iloc[:4], preserve_index=False), part / TRIALS_FILE)
    lm.learn(cfg, part, resume=True, progress=io.StringIO())
    again = read_trials(part)
    cols = [c for c in COLUMNS if c != "wall_time_s"]
    pd.testing.assert_frame_equal(again[cols], df[cols], check_exact=True)


def test_resume_refuses_another_search_space(three_d_run, tmp_path):
    cfg, out, _ = three_d_run
    other = dataclasses.replace(cfg, gait=dataclasses.replace(cfg.gait, extra_parameters=()))
    with pytest.raises(UsageError, match="extra_parameters"):
        lm.prepare(other, out, resume=True)


# ----------------------------------------------------------------------------- old stores


def test_a_store_written_before_the_parameter_columns_reads_with_nan(three_d_run, tmp_path):
    _, out, _ = three_d_run
    df = read_trials(out).drop(columns=list(ADDED_COLUMNS))
    old = tmp_path / "old"
    old.mkdir()
    pq.write_table(pa.Table.from_pandas(df, preserve_index=False), old / TRIALS_FILE)
    back = read_trials(old)
    assert tuple(back.columns) == COLUMNS and back[list(ADDED_COLUMNS)].isna().all().all()
    # One of the columns missing alone is not an older store but a damaged one.
    pq.write_table(
        pa.Table.from_pandas(
            read_trials(out).drop(columns=["swing_height_m"]), preserve_index=False
        ),
        old / TRIALS_FILE,
    )
    with pytest.raises(Exception, match="columns"):
        read_trials(old)


# ----------------------------------------------------------------------------- sole height


def _stand(sim_over: dict, planned_sole_m: float) -> dict:
    # The compensated servo holds the posture: with the paper's the springs sag ~3 mm
    # under the weight, which would hide a drop at the start.
    cfg = SimConfig(
        timestep_s=0.00025, settle_s=0.1, actuators=ActuatorConfig(servo="compensated"), **sim_over
    )
    traj = standing_trajectory(1.0, sole_height_m=planned_sole_m)
    return simulate(traj, cfg, traces=True).traces


def test_a_robot_with_a_lower_sole_stands_lower_by_the_difference():
    """Plan for the URDF's 0.090 m sole, simulate a 0.0793 m sole: the robot is put down on its
    soles (not dropped) and stands 10.7 mm lower than the URDF robot, carrying its weight."""
    ref = _stand({}, model.ANKLE_HEIGHT_M)
    low = _stand({"sole_height_m": 0.0793}, model.ANKLE_HEIGHT_M)
    z_ref = np.asarray(ref["base_pos"])[:, 2]
    z_low = np.asarray(low["base_pos"])[:, 2]
    assert abs((z_ref[-1] - z_low[-1]) - (0.090 - 0.0793)) < 2e-4
    # No drop at the start: the Waist moves less than 1 mm over the whole stand.
    assert np.ptp(z_low) < 1e-3
    fz = np.asarray(low["foot_fz"], dtype=float).sum(axis=1)
    mg = model.total_mass_kg() * model.GRAVITY_MPS2
    assert abs(fz[0] - mg) < 0.05 * mg and abs(fz[-1] - mg) < 1e-3 * mg


# ----------------------------------------------------------------------------- the 5-D experiment


def test_the_5d_experiment_file_keeps_the_2d_noise_schedule():
    from pathlib import Path

    from comanwalk.runs.learn import make_optimizer

    path = Path(__file__).resolve().parents[2] / "experiments" / "coman_0.05mps_5d.toml"
    cfg = cfgmod.load(path)
    assert cfg.gait.parameter_names == (
        "step_size_m",
        "lateral_sway_m",
        "com_height_m",
        "double_support_fraction",
        "swing_height_m",
    )
    opt = make_optimizer(cfg)
    two_d = make_optimizer(cfgmod.Config())
    # The last trial's noise is ε_0/10 in both, as the file's comment says.
    assert opt.noise_at(cfg.run.trials) == pytest.approx(0.1 * cfg.rlpf.noise0, rel=1e-3)
    assert two_d.noise_at(120) == pytest.approx(0.1 * two_d.noise_at(21), rel=0.05)
    # Every other setting is the 0.05 m/s experiment's.
    base = cfgmod.to_dict(cfgmod.load(path.with_name("coman_0.05mps.toml")))
    mine = cfgmod.to_dict(cfg)
    for layer in ("reward", "sim"):
        assert mine[layer] == base[layer]
    assert mine["gait"]["pattern"] == base["gait"]["pattern"]
