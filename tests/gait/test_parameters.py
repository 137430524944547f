"""The registry of gait parameters (`comanwalk.gait.parameters`, docs/design.md "Seams"):
what is derived from it equals it, the store's schema came out of it unchanged, and a new
entry is followed by the pieces that claim to follow it."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest
import typer

import comanwalk
from comanwalk.analysis import scan
from comanwalk.cli.app import app
from comanwalk.cli.runs import search_help
from comanwalk.errors import ConfigError, UsageError
from comanwalk.gait import parameters as gp
from comanwalk.gait.pattern import PatternConfig
from comanwalk.gait.planner import BASE_PARAMETERS, EXTRA_PARAMETERS, GaitConfig
from comanwalk.runs import columns

PACKAGE = Path(comanwalk.__file__).resolve().parent

# ----------------------------------------------------------------------------- the registry


def test_registry_order_is_theta_then_the_extras():
    assert gp.names() == (
        "step_size_m",
        "lateral_sway_m",
        "com_height_m",
        "double_support_fraction",
        "swing_height_m",
    )
    assert gp.names(gp.BASE) == ("step_size_m", "lateral_sway_m")
    assert gp.extra_names() == ("com_height_m", "double_support_fraction", "swing_height_m")
    assert (gp.STEP_SIZE.name, gp.LATERAL_SWAY.name) == gp.names(gp.BASE)


def test_each_box_is_a_gait_config_field_and_each_extra_a_pattern_field_inside_it():
    gait_fields = {f.name for f in dataclasses.fields(GaitConfig)}
    pattern_fields = {f.name for f in dataclasses.fields(PatternConfig)}
    cfg = GaitConfig()
    for p in gp.PARAMETERS:
        assert p.box in gait_fields, p.name
        lo, hi = getattr(cfg, p.box)
        assert 0 <= lo < hi, p.name
        assert p.unit in ("m", "-"), p.name
        assert p.name.endswith("_m") == (p.unit == "m"), p.name  # SI unit in the name
    for p in gp.EXTRA:
        assert p.pattern_field == p.name  # store column = pattern field
        assert p.pattern_field in pattern_fields
        lo, hi = getattr(cfg, p.box)
        assert lo <= getattr(PatternConfig(), p.pattern_field) <= hi, p.name
    assert [p.pattern_field for p in gp.BASE] == [None, None]  # θ goes to the footstep plan


def test_labels_words_and_units():
    assert gp.label("step_size_m") == "step size L [m]"
    assert gp.label("lateral_sway_m") == "lateral sway A [m]"
    assert gp.label("com_height_m") == "CoM height z_c [m]"
    assert gp.label("double_support_fraction") == "double-support fraction f [-]"
    assert gp.label("swing_height_m") == "swing height h [m]"
    with pytest.raises(KeyError, match="no gait parameter 'speed_mps'"):
        gp.label("speed_mps")
    # the sensitivity scan's words and units, as they were before the registry
    assert [scan.label(n) for n in gp.names()] == [
        "step size",
        "sway",
        "CoM height",
        "double support",
        "swing height",
    ]
    assert [scan.unit(n) for n in gp.names()] == ["m", "m", "m", "-", "m"]
    assert scan.label("other") == "other" and scan.unit("other_m") == "m"


# ----------------------------------------------------------------------------- what is derived


def test_planner_and_scan_names_are_the_registry():
    assert BASE_PARAMETERS == gp.names(gp.BASE)
    assert EXTRA_PARAMETERS == {p.name: p.box for p in gp.EXTRA}
    assert list(EXTRA_PARAMETERS) == list(gp.extra_names())
    assert scan.AXES == gp.names(gp.BASE)
    assert GaitConfig().parameter_names == gp.names(gp.BASE)
    every = GaitConfig(extra_parameters=gp.extra_names())
    assert every.parameter_names == gp.names()
    assert every.bounds == tuple(tuple(getattr(every, p.box)) for p in gp.PARAMETERS)
    assert set(every.pattern_values()) == set(gp.extra_names())


def test_search_help_lists_every_extra_and_is_the_learn_option():
    text = search_help()
    # each choice as "name (description, symbol [unit])"
    assert re.findall(r"(\w+) \([^()]*\[[m-]\]\)", text) == list(gp.extra_names())
    assert "besides step size and lateral sway" in text
    learn = typer.main.get_command(app).commands["learn"]
    (option,) = [p for p in learn.params if p.name == "search"]
    assert option.help == text


# The store's schema as it was at the commit before the registry (eddc300), computed there
# with `comanwalk.runs.columns`: the registry must reproduce it exactly.
SCHEMA_AT_EDDC300 = {
    "trial": "int64",
    "generation": "int64",
    "step_size_m": "float64",
    "lateral_sway_m": "float64",
    "desired_speed_mps": "float64",
    "speed_mps": "float64",
    "distance_m": "float64",
    "fell": "bool",
    "fall_reason": "string",
    "reward": "float64",
    "energy_j": "float64",
    "cost_of_transport": "float64",
    "foothold_error_m": "float64",
    "sim_time_s": "float64",
    "wall_time_s": "float64",
    "status": "string",
    "error": "string",
    "parent": "Int64",
    "noise": "float64",
    "seed": "int64",
    "max_swing_load_n": "float64",
    "max_lateral_drift_m": "float64",
    "max_yaw_rad": "float64",
    "max_trunk_tilt_rad": "float64",
    "fall_time_s": "float64",
    "saturation_fraction": "float64",
    "min_cop_margin_m": "float64",
    "max_foot_slip_m": "float64",
    "sim_steps": "int64",
    "com_height_m": "float64",
    "double_support_fraction": "float64",
    "swing_height_m": "float64",
    "outcome": "string",
    "energy_walk_j": "float64",
    "distance_walk_m": "float64",
    "cost_of_transport_walk": "float64",
    "swing_contact_fraction": "float64",
    "swing_mean_load_n": "float64",
    "speed_walk_mps": "float64",
    "speed_hold_mps": "float64",
    "end_speed_mps": "float64",
    "step_error_m": "float64",
    "planted_slide_m": "float64",
}
GROUPS_AT_EDDC300 = (
    ("com_height_m", "double_support_fraction", "swing_height_m"),
    (
        "outcome",
        "energy_walk_j",
        "distance_walk_m",
        "cost_of_transport_walk",
        "swing_contact_fraction",
        "swing_mean_load_n",
    ),
    ("speed_walk_mps", "speed_hold_mps", "end_speed_mps"),
    ("step_error_m", "planted_slide_m"),
)
ARROW = {
    "float64": "double",
    "int64": "int64",
    "Int64": "int64",
    "bool": "bool",
    "string": "string",
}


def test_store_schema_is_exactly_as_before_the_registry():
    assert columns.COLUMNS == tuple(SCHEMA_AT_EDDC300)
    assert columns.DTYPES == SCHEMA_AT_EDDC300
    assert columns.SCHEMA_VERSION == 5
    assert columns.ADDED_GROUPS == GROUPS_AT_EDDC300
    assert columns.EXTRA_COLUMNS == tuple(SCHEMA_AT_EDDC300)[20:]
    schema = columns.arrow_schema()
    assert [(f.name, str(f.type)) for f in schema] == [
        (n, ARROW[t]) for n, t in SCHEMA_AT_EDDC300.items()
    ]
    # the parameters' columns are where the registry says
    assert columns.COLUMNS[2:4] == gp.names(gp.BASE)
    assert columns.ADDED_GROUPS[0] == gp.extra_names()  # column_version 2


def test_layout_refuses_a_gap_in_the_versions():
    late = dataclasses.replace(gp.EXTRA[0], name="late_m", column_version=7)
    with pytest.raises(ValueError, match="schema version 6 adds no column"):
        columns.layout(gp.PARAMETERS + (late,))


def test_no_hand_written_list_of_the_parameters_is_left():
    """The axis labels and the lists of θ's names are spelled in the registry alone (the
    search layer, which knows nothing of the robot, keeps its own default)."""
    allowed = {PACKAGE / "gait" / "parameters.py", PACKAGE / "search" / "clusters.py"}
    patterns = (
        '"step size L [m]',
        '"lateral sway A [m]',
        '("step_size_m", "lateral_sway_m"',
        '"lateral_sway_m": "sway"',
        '"com_height_m": "com_height_bounds_m"',
    )
    found = [
        (str(path.relative_to(PACKAGE)), pat)
        for path in sorted(PACKAGE.rglob("*.py"))
        if path not in allowed
        for pat in patterns
        if pat in path.read_text()
    ]
    assert found == []


# ----------------------------------------------------------------------------- a new parameter

FAKE = gp.GaitParameter(
    name="zmp_offset_x_m",
    symbol="x_p",
    words="ZMP offset",
    short="ZMP offset",
    unit="m",
    box="zmp_offset_x_bounds_m",
    pattern_field="zmp_offset_x_m",
    description="the ZMP reference's distance ahead of the ankle",
    column_version=6,
    default_box=(0.0, 0.06),
)


@pytest.fixture
def with_fake(monkeypatch):
    """The registry with one more extra parameter, over the existing pattern field
    ``zmp_offset_x_m`` [m]. ``GaitConfig`` is already built in this process, so its box is
    set here as a class attribute; in a fresh interpreter the registry entry alone makes the
    field (``test_a_registry_entry_alone_makes_a_searchable_stored_parameter``)."""
    monkeypatch.setattr(gp, "PARAMETERS", gp.PARAMETERS + (FAKE,))
    monkeypatch.setattr(gp, "EXTRA", gp.EXTRA + (FAKE,))
    monkeypatch.setattr(GaitConfig, "zmp_offset_x_bounds_m", (0.0, 0.06), raising=False)
    return FAKE


def test_an_unknown_extra_is_refused_without_the_registry_entry():
    with pytest.raises(ConfigError, match="unknown parameter 'zmp_offset_x_m'"):
        GaitConfig(extra_parameters=("zmp_offset_x_m",))


def test_a_new_registry_entry_is_searchable(with_fake):
    g = GaitConfig(extra_parameters=("zmp_offset_x_m", "com_height_m"))
    assert g.parameter_names == ("step_size_m", "lateral_sway_m", "zmp_offset_x_m", "com_height_m")
    assert g.bounds == ((0.005, 0.15), (0.0, 0.10), (0.0, 0.06), (0.44, 0.53))
    assert g.pattern_values()["zmp_offset_x_m"] == 0.03  # recorded in every trial row
    assert g.with_values({"zmp_offset_x_m": 0.05}).pattern.zmp_offset_x_m == 0.05
    with pytest.raises(UsageError, match=r"outside the box \[0.0, 0.06\]"):
        g.with_values({"zmp_offset_x_m": 0.07})


def test_a_new_registry_entry_reaches_the_columns_help_and_labels(with_fake):
    out = columns.layout()
    assert out.schema_version == 6  # its column is a new group
    assert out.added_groups == GROUPS_AT_EDDC300 + (("zmp_offset_x_m",),)
    assert out.contract == tuple(SCHEMA_AT_EDDC300)[:20]  # θ's place does not move
    assert out.extra == tuple(SCHEMA_AT_EDDC300)[20:] + ("zmp_offset_x_m",)
    assert out.kinds["zmp_offset_x_m"][0] == "float64"
    assert "zmp_offset_x_m (the ZMP reference's distance ahead of the ankle, x_p [m])" in (
        search_help()
    )
    assert gp.label("zmp_offset_x_m") == "ZMP offset x_p [m]"
    assert scan.label("zmp_offset_x_m") == "ZMP offset"
    # import-time constants keep the registry they were made from
    assert columns.SCHEMA_VERSION == 5 and "zmp_offset_x_m" not in columns.COLUMNS
    assert "zmp_offset_x_m" not in EXTRA_PARAMETERS


#: Run in a fresh interpreter: the fake entry is added to the registry before anything else
#: of comanwalk is imported, as an edit of gait/parameters.py would be, and nothing else.
FRESH = """
import dataclasses, json
import comanwalk.gait.parameters as gp
FAKE = gp.{fake!r}
gp.PARAMETERS += (FAKE,)
gp.EXTRA += (FAKE,)
from comanwalk import config as cfgmod
from comanwalk.cli.runs import search_help
from comanwalk.gait.planner import EXTRA_PARAMETERS, GaitConfig
from comanwalk.runs import columns
from comanwalk.runs.trial import run_trial
cfg = cfgmod.with_overrides(cfgmod.Config(), {{"gait": {{"extra_parameters": ["zmp_offset_x_m"]}}}})
rec = run_trial(0.05, 0.06, 0.05, cfg, extra={{"zmp_offset_x_m": 0.04}})
# the row a run stores: the optimizer's columns (trial, generation, noise …) beside the record
row = {{**{{c: columns.FILL.get(c, float("nan")) for c in columns.COLUMNS}}, **rec}}
frame = columns.to_frame([{{**row, "trial": 1, "generation": 1, "parent": None, "seed": 1}}])
print(json.dumps({{
    "fields": [f.name for f in dataclasses.fields(GaitConfig)],
    "default_box": list(GaitConfig().zmp_offset_x_bounds_m),
    "toml": "zmp_offset_x_bounds_m" in cfgmod.config_toml(cfg),
    "bounds": [list(b) for b in cfg.gait.bounds],
    "extra_parameters": EXTRA_PARAMETERS,
    "columns_tail": list(columns.COLUMNS[-2:]),
    "schema_version": columns.SCHEMA_VERSION,
    "help": "zmp_offset_x_m" in search_help(),
    "row": {{k: rec.get(k) for k in ("zmp_offset_x_m", "status", "sim_steps")}},
    "stored": sorted(set(frame.columns) ^ set(columns.COLUMNS)),
    "in_frame": float(frame["zmp_offset_x_m"].iloc[0]),
}}))
"""


@pytest.mark.slow
def test_a_registry_entry_alone_makes_a_searchable_stored_parameter():
    """Adding a parameter touches the registry (and the pattern, whose field exists here):
    in a fresh interpreter the entry gives ``GaitConfig`` its box field and TOML key, the
    store its column (schema 6), ``--search`` its help, and a real trial searched over it
    plans with the value, simulates and records it in its row."""
    import json
    import subprocess
    import sys

    code = FRESH.format(fake=FAKE)  # the entry as its repr: GaitParameter(name=…, …)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout.strip().splitlines()[-1])
    assert got["fields"][-1] == "zmp_offset_x_bounds_m" and got["default_box"] == [0.0, 0.06]
    assert got["toml"] and got["help"]
    assert got["bounds"] == [[0.005, 0.15], [0.0, 0.10], [0.0, 0.06]]
    assert got["extra_parameters"]["zmp_offset_x_m"] == "zmp_offset_x_bounds_m"
    assert got["columns_tail"][-1] == "zmp_offset_x_m" and got["schema_version"] == 6
    assert got["row"]["zmp_offset_x_m"] == 0.04 and got["row"]["status"] == "ok"
    assert got["row"]["sim_steps"] > 0 and got["stored"] == [] and got["in_frame"] == 0.04
