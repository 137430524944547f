"""The configuration layer: TOML files read into frozen, validated layers; every error names
the dotted key; stored configurations of older versions read into today's schema; and the
one "same experiment" comparison (:func:`comanwalk.config.comparable`)."""

from __future__ import annotations

import dataclasses

import pytest

from comanwalk import config as cfgmod
from comanwalk.errors import ComanwalkError, ConfigError


def test_a_file_sets_any_subset_and_the_rest_keeps_its_defaults(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(
        "[run]\nspeed_mps = 0.15\ntrials = 400\n\n[sim.ground]\nfriction_coefficient = 0.5\n"
    )
    cfg = cfgmod.load(path)
    default = cfgmod.Config()
    assert (cfg.run.speed_mps, cfg.run.trials, cfg.sim.ground.friction_coefficient) == (
        0.15,
        400,
        0.5,
    )
    assert cfg.gait == default.gait and cfg.rlpf == default.rlpf and cfg.reward == default.reward
    assert cfg.sim.actuators == default.sim.actuators


def test_the_resolved_configuration_round_trips_through_a_plain_dict():
    cfg = cfgmod.with_overrides(cfgmod.Config(), {"gait": {"n_steps": 6}, "run": {"seed": 7}})
    again = cfgmod.from_dict(cfgmod.to_dict(cfg))
    assert again == cfg and dataclasses.is_dataclass(again)


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[run]\nspeeed_mps = 0.1\n", "run.speeed_mps"),
        ("[run]\ntrials = 0\n", "run.trials"),
        ("[run]\ntrials = 2.5\n", "run.trials"),
        ("[run]\nworkers = 0\n", "run.workers"),
        ("[run]\nspeed_mps = -0.1\n", "run.speed_mps"),
        ("[run]\nbackend = 'spark'\n", "run.backend"),
        ("[rlpf]\nn_init = 0\n", "rlpf.n_init"),
        ("[rlpf]\ndecay = 1.5\n", "rlpf.decay"),
        ("[rlpf]\nnoise0 = -1.0\n", "rlpf.noise0"),
        ("[rlpf]\ntransform = 'cube'\n", "rlpf.transform"),
        ("[rlpf]\nniching = 'tribes'\n", "rlpf.niching"),
        ("[sim]\ntimestep_s = 0.5\n", "sim.timestep_s"),
        ("[sim.actuators]\nservo = 'magic'\n", "servo"),
        ("[gait]\nn_steps = true\n", "gait.n_steps"),
    ],
)
def test_a_bad_value_is_a_config_error_naming_its_key(tmp_path, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        cfgmod.load(path)
    assert key in str(info.value)
    assert isinstance(info.value, ComanwalkError) and len(str(info.value).splitlines()) == 1


def test_unreadable_files_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        cfgmod.load(tmp_path / "missing.toml")
    (tmp_path / "broken.toml").write_text("[run\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        cfgmod.load(tmp_path / "broken.toml")


def test_an_old_store_reads_into_todays_schema():
    """``sim.actuators.gravity_feedforward`` (before the servo modes) reads as a servo, and
    settings added later take their defaults."""
    old = {"sim": {"actuators": {"gravity_feedforward": True}}, "run": {"speed_mps": 0.05}}
    assert cfgmod.from_dict(old).sim.actuators.servo == "compensated"
    old["sim"]["actuators"]["gravity_feedforward"] = False
    assert cfgmod.from_dict(old).sim.actuators.servo == "paper"


def test_comparable_leaves_out_what_may_differ_between_sessions():
    a = cfgmod.Config()
    b = cfgmod.with_overrides(a, {"run": {"workers": 8, "trial_timeout_s": 60.0}})
    c = cfgmod.with_overrides(a, {"run": {"seed": 3}})
    assert cfgmod.comparable(a) == cfgmod.comparable(b)
    assert cfgmod.comparable(a) != cfgmod.comparable(c)
    assert cfgmod.first_difference(cfgmod.comparable(a), cfgmod.comparable(c)) == "run.seed"
    # a stored dict compares in today's schema, and whole sections can be left out
    assert cfgmod.comparable(cfgmod.to_dict(b)) == cfgmod.comparable(a)
    assert "run" not in cfgmod.comparable(c, ignore=("run",))
    assert cfgmod.comparable(c, ignore=("run",)) == cfgmod.comparable(a, ignore=("run",))
    speed = cfgmod.with_overrides(a, {"run": {"speed_mps": 0.1}})
    same_map = (*cfgmod.EXECUTION, "run.speed_mps")
    assert cfgmod.comparable(speed, same_map) == cfgmod.comparable(a, same_map)


def test_with_servo_sets_the_servo_or_refuses_an_unknown_one():
    assert cfgmod.with_servo(cfgmod.Config(), "compensated").sim.actuators.servo == "compensated"
    assert cfgmod.with_servo(cfgmod.Config(), None) == cfgmod.Config()
    with pytest.raises(ConfigError, match="servo"):
        cfgmod.with_servo(cfgmod.Config(), "magic")


def _every_setting(d: dict, prefix: str = ""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _every_setting(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


@pytest.mark.parametrize(
    "over",
    [
        {},  # the defaults: scheduler, niching and sole height unset
        {
            "run": {"speed_mps": 0.15, "trials": 400, "seed": 7, "scheduler": "tcp://h:8786"},
            "rlpf": {"niching": "rtr", "noise0": 0.125},
            "gait": {
                "sole_height_m": 0.0793,
                "extra_parameters": ["swing_height_m"],
                "pattern": {"first_swing": "right"},
            },
            "sim": {"pushes": [[1.5, 20.0, 0.0, 0.0, 0.1]], "actuators": {"servo": "compensated"}},
        },
    ],
)
def test_config_toml_reads_back_as_the_same_configuration(tmp_path, over):
    import tomllib

    cfg = cfgmod.with_overrides(cfgmod.Config(), over)
    text = cfgmod.config_toml(cfg)
    path = tmp_path / "cfg.toml"
    path.write_text(text)
    assert cfgmod.load(path) == cfg
    # Every setting is in the text: set ones as values, unset ones as a comment line.
    data = dict(_every_setting(tomllib.loads(text)))
    for key, value in _every_setting(cfgmod.to_dict(cfg)):
        if value is None:
            assert key not in data and f"# {key.rsplit('.', 1)[1]} = (unset)" in text
        else:
            assert key in data, key
    assert len(data) + text.count("= (unset)") == len(dict(_every_setting(cfgmod.to_dict(cfg))))
    # One table per layer, in the order of the dataclasses.
    heads = [line for line in text.splitlines() if line.startswith("[")]
    assert heads == [
        "[run]",
        "[rlpf]",
        "[reward]",
        "[gait]",
        "[gait.pattern]",
        "[sim]",
        "[sim.ground]",
        "[sim.actuators]",
    ]


def test_a_stored_configuration_keeps_the_drive_it_was_made_with():
    """run.json holds every setting of its day: one written before sim.actuators.drive
    existed was made with the torque drive and is read so (config.STORED_BEFORE), whatever
    today's default; a partial user file still takes today's defaults."""
    import json
    from pathlib import Path

    from comanwalk import config as cfgmod

    stored = json.loads((Path(__file__).parent / "data/frozen-v0.05-seed1/run.json").read_text())[
        "config"
    ]
    assert "drive" not in stored["sim"]["actuators"]
    assert cfgmod.from_stored(stored).sim.actuators.drive == "torque"
    assert cfgmod.comparable(stored)["sim"]["actuators"]["drive"] == "torque"
    today = cfgmod.Config().sim.actuators.drive
    assert cfgmod.from_dict({"sim": {"actuators": {"servo": "link"}}}).sim.actuators.drive == today
    newer = json.loads(json.dumps(stored))
    newer["sim"]["actuators"]["drive"] = "voltage"
    assert cfgmod.from_stored(newer).sim.actuators.drive == "voltage"
