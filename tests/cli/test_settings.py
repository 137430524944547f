"""Tests of ``--set section.key=value`` and ``comanwalk config show``: the printed TOML is a
configuration file that reads back to the same configuration, a setting reaches the
simulation, and a wrong key is one line naming the closest right one."""

from __future__ import annotations

import json

import pytest
from support import assert_one_line_error, invoke

from comanwalk import config as cfgmod
from comanwalk.errors import SettingError


def test_config_show_prints_a_file_that_reads_back(tmp_path):
    r = invoke(
        "config",
        "show",
        "--set",
        "sim.actuators.servo=compensated",
        "--set",
        "run.trials=50",
        "--set",
        "gait.step_size_bounds_m=[0.01, 0.09]",
    )
    assert r.exit_code == 0, r.stderr
    path = tmp_path / "shown.toml"
    path.write_text(r.stdout)
    cfg = cfgmod.load(path)
    want = cfgmod.with_overrides(
        cfgmod.Config(),
        {
            "sim": {"actuators": {"servo": "compensated"}},
            "run": {"trials": 50},
            "gait": {"step_size_bounds_m": [0.01, 0.09]},
        },
    )
    assert cfgmod.comparable(cfg, ignore=()) == cfgmod.comparable(want, ignore=())
    assert cfg.gait.step_size_bounds_m == (0.01, 0.09) and cfg.run.trials == 50


def test_config_show_starts_from_a_file(tmp_path):
    src = tmp_path / "base.toml"
    src.write_text("[run]\nspeed_mps = 0.15\n")
    r = invoke("config", "show", "--config", src, "--set", "run.seed=7")
    assert r.exit_code == 0, r.stderr
    shown = tmp_path / "shown.toml"
    shown.write_text(r.stdout)
    cfg = cfgmod.load(shown)
    assert (cfg.run.speed_mps, cfg.run.seed) == (0.15, 7)


def test_a_setting_reaches_the_simulation():
    """Halving the physics step doubles the steps of a 0.2 s stand (plus the settling)."""
    fine_dt = 0.5 * cfgmod.Config().sim.timestep_s
    base = invoke("simulate", "--stand", "0.2", "--json")
    fine = invoke("simulate", "--stand", "0.2", "--json", "--set", f"sim.timestep_s={fine_dt!r}")
    assert base.exit_code == 0 and fine.exit_code == 0, fine.stderr
    a = json.loads(base.stdout.strip().splitlines()[-1])
    b = json.loads(fine.stdout.strip().splitlines()[-1])
    assert a["sim_time_s"] == pytest.approx(b["sim_time_s"], abs=1e-3)
    assert 2 * (a["sim_steps"] - 1) == (b["sim_steps"] - 1)


@pytest.mark.parametrize(
    "pair, words",
    [
        ("run.sped_mps=0.1", "unknown setting run.sped_mps; did you mean run.speed_mps?"),
        ("sim.actuator.servo=link", "did you mean sim.actuators.servo?"),
        ("ground.model=x", "unknown setting ground.model; did you mean sim.ground.model?"),
        ("sim=1", "sim is a section"),
        ("run.trials", "--set expects section.key=value"),
        ("run.trials=many", "must be an integer"),
    ],
)
def test_bad_settings_are_one_line_and_write_nothing(pair, words, tmp_path):
    out = tmp_path / "run"
    r = invoke("learn", "--speed", "0.05", "--out", out, "--set", pair)
    assert_one_line_error(r, words)
    assert not out.exists()


def test_with_settings_is_the_python_side():
    cfg = cfgmod.with_settings(cfgmod.Config(), ["rlpf.decay=0.95", "run.backend=dask"])
    assert cfg.rlpf.decay == 0.95 and cfg.run.backend == "dask"
    assert cfgmod.with_settings(cfgmod.Config(), None) == cfgmod.Config()
    with pytest.raises(SettingError, match="did you mean rlpf.decay"):
        cfgmod.parse_settings(["rlpf.decy=1"])


def test_a_run_takes_its_stored_configuration_not_settings(tmp_path):
    r = invoke("snapshots", tmp_path, "--set", "run.seed=1")
    assert r.exit_code == 2 and "--set is for explicit parameters" in r.stderr
