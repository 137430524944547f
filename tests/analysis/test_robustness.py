"""Tests of comanwalk.analysis.robustness: the variant list resolves to valid configurations that
change
what they say, the gait choice, the table (one row per gait, one column per variant) on an
injected trial function whose outcome depends on the configuration, the command, and real
shortened trials for a couple of variants (and a push, once the simulator supports it).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from support import compensated_on_the_torque_drive, invoke, short, store_run

from comanwalk import config as cfgmod
from comanwalk.analysis import robustness as rb
from comanwalk.analysis.variants import (
    NOT_DONE,
    VARIANTS,
    Variant,
    VariantTrial,
    changes,
    push_available,
    push_start_time,
    resolve_variant,
    variants_named,
)
from comanwalk.errors import UsageError
from comanwalk.figures.robustness import plot_robustness
from comanwalk.runs.trial import plan_for, run_trial

SHORT = short({"run": {"speed_mps": 0.05, "workers": 2}})
BY_NAME = {v.name: v for v in VARIANTS}
PUSH = ("push_sagittal", "push_lateral")


def _get(cfg, dotted: str):
    obj = cfg
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def _leaves(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else k
        out.update(_leaves(v, key) if isinstance(v, dict) else {key: v})
    return out


# ----------------------------------------------------------------------------- variants


def test_variant_list_is_declarative_and_unique():
    names = [v.name for v in VARIANTS]
    assert len(names) == len(set(names)) and names[0] == "baseline"
    assert VARIANTS[0].overrides == {}
    for v in VARIANTS:
        assert v.description and isinstance(v.overrides, dict)
    wanted = {
        "spring_390",
        "spring_415",
        "camera_staff",
        "no_camera_staff",
        "ground_k_1.5e5",
        "ground_k_1e6",
        "mu_0.6",
        "mu_0.8",
        "mu_1.0",
        "walk_20_steps",
        *PUSH,
    }
    wanted |= {"sole_0.079", "sole_0.079_unplanned"}
    assert wanted <= set(names)
    assert NOT_DONE == {}  # every variant the issue asks for is offered


@pytest.mark.parametrize("variant", VARIANTS, ids=lambda v: v.name)
def test_each_variant_resolves_and_changes_what_it_says(variant):
    base = cfgmod.Config()
    cfg, notes = resolve_variant(base, variant)
    wanted = _leaves(dict(variant.overrides))
    wanted |= {k: _get(base, k) + d for k, d in variant.offsets.items()}
    for key, value in wanted.items():
        got = _get(cfg, key)
        assert (list(got) if isinstance(got, tuple) else got) == pytest.approx(value), key
    lowered = variant.max_timestep_s is not None and base.sim.timestep_s > variant.max_timestep_s
    if lowered:  # a finer step than the default, and a budget scaled to it
        scale = base.sim.timestep_s / variant.max_timestep_s
        wanted["sim.timestep_s"] = variant.max_timestep_s
        wanted["sim.max_steps"] = math.ceil(base.sim.max_steps * scale)
    changed = changes(base, cfg)
    assert set(changed) <= set(wanted)  # nothing else moves
    assert {k for k, v in wanted.items() if _get(base, k) != v} <= set(changed)
    # An offset says what it set; a lowered step says so.
    offsets = [f"{k} = {_get(cfg, k):.4g}" for k in variant.offsets]
    assert notes[: len(offsets)] == offsets
    assert len(notes) == len(offsets) + (1 if lowered else 0)
    if lowered:
        assert notes[-1].startswith(f"physics step {base.sim.timestep_s * 1e3:g} ms → 0.25 ms")


def test_the_sole_variants_plan_for_and_against_the_robotran_sole():
    base = cfgmod.Config()
    got = {v.name: resolve_variant(base, v)[0] for v in VARIANTS}
    planned, unplanned = got["sole_0.079"], got["sole_0.079_unplanned"]
    assert planned.sim.sole_height_m == unplanned.sim.sole_height_m == 0.0793
    # Same leg posture: the CoM 10.7 mm lower over a 10.7 mm shorter foot.
    assert planned.gait.pattern.com_height_m == pytest.approx(0.51 - 0.0107)
    assert planned.gait.sole_height_m is None  # the planner follows the robot's sole
    assert unplanned.gait.sole_height_m == 0.09 and unplanned.gait.pattern.com_height_m == 0.51
    p = plan_for(0.08, 0.06, 0.05, planned).trajectory
    u = plan_for(0.08, 0.06, 0.05, unplanned).trajectory
    assert (p.sole_height_m, u.sole_height_m) == (0.0793, 0.09)
    # Same joint references (same posture relative to the feet) up to the z_c change.
    assert np.abs(p.q_ref[0] - u.q_ref[0]).max() < 2e-3
    assert p.base_pos[0, 2] == pytest.approx(u.base_pos[0, 2] - 0.0107, abs=2e-4)


def test_expected_values_of_the_default_variants():
    base = cfgmod.Config()
    got = {v.name: resolve_variant(base, v)[0] for v in VARIANTS if v.name not in PUSH}
    assert got["spring_390"].sim.actuators.spring_stiffness_nm_per_rad == 390.0
    assert got["spring_415"].sim.actuators.spring_stiffness_nm_per_rad == 415.0
    assert got["camera_staff"].sim.camera_staff and not got["no_camera_staff"].sim.camera_staff
    assert got["ground_k_1e6"].sim.ground.normal_stiffness_n_per_m == 1e6
    assert got["ground_k_1e6"].sim.timestep_s == 0.00025
    assert [got[f"mu_{m}"].sim.ground.friction_coefficient for m in ("0.6", "0.8", "1.0")] == [
        0.6,
        0.8,
        1.0,
    ]
    long = got["walk_20_steps"]
    assert long.gait.n_steps == 20
    # The budget covers 20 steps of the longest feasible period in the box at 0.05 m/s.
    worst = 1.0 + 0.4 + 20 * (0.15 / 0.05) + 1.0 + long.sim.settle_s
    assert long.sim.max_steps * long.sim.timestep_s > worst


def test_stiff_ground_caps_a_coarse_timestep():
    base = cfgmod.from_dict(SHORT)  # 0.5 ms: a 1e6 N/m ground chatters there
    cfg, notes = resolve_variant(base, BY_NAME["ground_k_1e6"])
    assert cfg.sim.timestep_s == 0.00025 and cfg.sim.max_steps == 2 * base.sim.max_steps
    assert notes and "0.25 ms" in notes[0]
    assert set(changes(base, cfg)) == {
        "sim.ground.normal_stiffness_n_per_m",
        "sim.timestep_s",
        "sim.max_steps",
    }


def test_push_start_time_is_mid_swing():
    cfg = cfgmod.Config()
    t = push_start_time(0.10, 0.06, 0.05, cfg, 2)
    # 1 s hold, 0.7 s weight shift, period 2 s, 35 % double support: swing 2 is 3.7-5.0 s.
    assert t == pytest.approx(0.5 * (3.7 + 5.0))
    assert push_start_time(0.10, 0.06, 0.05, cfg, 2, 0.1) == pytest.approx(4.35 - 0.05)
    short = cfgmod.from_dict(SHORT)  # one step: clipped to the only swing
    assert push_start_time(0.10, 0.06, 0.05, short, 2) == pytest.approx(0.5 * (1.0 + 2.3))


# ----------------------------------------------------------------------------- gaits, table

V_D = 0.05


def fake_record(step, sway, cfg) -> dict:
    """An analytic outcome that depends on the variant's configuration:
    low friction makes long steps fall; a soft spring makes them creep; the camera staff
    slows every gait; twenty steps topple small sways; an infeasible plan above 14 cm."""
    if step > 0.14:
        return {"status": "infeasible", "fell": True, "reward": 0.0, "speed_mps": 0.0}
    fell = sway < 0.02
    fell |= cfg.sim.ground.friction_coefficient < 0.7 and step > 0.09
    fell |= cfg.gait.n_steps >= 20 and sway < 0.05
    foot = 0.02 if cfg.sim.actuators.spring_stiffness_nm_per_rad < 395 and step > 0.09 else 0.004
    v = 0.048 if cfg.sim.camera_staff else V_D
    if fell:
        v = 0.01
    return {
        "status": "ok",
        "fell": bool(fell),
        "fall_reason": "trunk tilted 0.61 rad" if fell else "",
        "speed_mps": v,
        "reward": (0.0 if fell else 1000.0) + 1000.0 * math.exp(-100 * (V_D - v) ** 2),
        "foothold_error_m": None if fell else foot,
        "max_swing_load_n": None if fell else 0.0,
        "sim_steps": 1000,
    }


def fake_trial(step_size_m, sway_m, speed_mps, cfg, seed=None):
    return fake_record(step_size_m, sway_m, cfg)


#: Stored gaits: three clusters; trial 2 is the best of cluster 0 but trial 1 is near it.
POINTS = [(0.10, 0.06), (0.101, 0.061), (0.05, 0.04), (0.12, 0.01), (0.03, 0.08), (0.145, 0.05)]


@pytest.fixture(scope="module")
def fake_run(tmp_path_factory) -> Path:
    cfg = cfgmod.from_dict(SHORT)
    recs = []
    for k, (s, a) in enumerate(POINTS):
        rec = fake_record(s, a, cfg)
        rec["reward"] += 0.1 * k if not rec["fell"] else 0.0  # a strict order: later is better
        recs.append({**rec, "step_size_m": s, "lateral_sway_m": a})
    return store_run(tmp_path_factory.mktemp("fake") / "run", cfg, recs)


def test_select_gaits_prefers_distinct_clusters(fake_run):
    from comanwalk.runs.store import read_trials

    df = read_trials(fake_run)
    bounds = cfgmod.from_dict(SHORT).gait.bounds
    gaits = rb.select_gaits(df, bounds, top=3)
    # Stable: 1, 2 (one cluster), 3, 5; best of each cluster first (5, 3, 2), then the rest.
    assert [g.trial for g in gaits] == [5, 3, 2]
    assert len({g.cluster for g in gaits}) == 3
    assert [g.trial for g in rb.select_gaits(df, bounds, top=10)] == [5, 3, 2, 1]
    assert rb.select_gaits(df, bounds, trial=4)[0].stored_outcome == "falls"
    with pytest.raises(UsageError, match="trial = 99: no such trial"):
        rb.select_gaits(df, bounds, trial=99)


def test_table_one_row_per_gait_one_column_per_variant(fake_run, tmp_path):
    variants = [v for v in VARIANTS if v.name not in PUSH or push_available()]
    res = rb.evaluate_robustness(fake_run, top=3, variants=variants, trial_fn=fake_trial, workers=2)
    assert not (fake_run / "robustness.json").exists()  # computed only: nothing written
    assert res.write_json(tmp_path) == tmp_path / "robustness.json"
    figure = plot_robustness(res, tmp_path / "robustness.png")
    table = res.outcomes
    assert list(table.index) == [5, 3, 2]
    assert list(table.columns) == [v.name for v in variants]
    assert table.shape == res.speeds.shape == (3, len(variants))
    assert set(table.to_numpy().ravel()) <= set(rb.OUTCOMES)
    # Trial 2 (10.1 cm / 6.1 cm): falls on μ 0.6, creeps on K_s 390, walks on the rest.
    row = table.loc[2]
    assert row["baseline"] == "walks" and row["mu_0.6"] == "falls"
    assert row["spring_390"] == "creeps" and row["spring_415"] == "walks"
    assert row["walk_20_steps"] == "walks"
    assert table.loc[3, "walk_20_steps"] == "falls" and table.loc[3, "mu_0.6"] == "walks"
    assert res.speeds.loc[5, "camera_staff"] == pytest.approx(0.048)
    assert res.speeds.loc[5, "baseline"] == pytest.approx(V_D)
    # Identical configurations are simulated once and say so.
    assert res.same_as["no_camera_staff"] == "baseline"
    assert res.same_as["ground_k_1.5e5"] == "baseline"
    n_distinct = len(variants) - len(res.same_as)
    assert res.n_simulated == 3 * n_distinct
    # The short run's 0.5 ms step is capped for the stiff ground.
    assert res.variant_notes["ground_k_1e6"]
    surv = res.survivors()
    assert surv[2] == len(variants) - 1 and surv[3] == len(variants) - 1
    text = rb.format_table(res)
    lines = text.splitlines()
    assert all(name in lines[0] for name in table.columns)
    assert sum(line.startswith("trial ") for line in lines) == 3
    assert "walks 0.0500" in text and "not done" not in text
    doc = json.loads((tmp_path / "robustness.json").read_text())
    assert doc["table"]["2"]["mu_0.6"] == "falls"
    assert len(doc["results"]) == 3 * len(variants)
    assert [v["name"] for v in doc["variants"]] == list(table.columns)
    assert doc["survived"]["2"] == int(surv[2])
    assert (tmp_path / "robustness.png").stat().st_size > 0
    assert figure.panel.notes == [f"{t}: {list(table.loc[t])}" for t in table.index]


def test_unavailable_variant_is_reported_not_simulated(fake_run, tmp_path):
    bogus = Variant("typo", {"sim": {"no_such_setting": 1.0}}, "a variant this version lacks")
    res = rb.evaluate_robustness(
        fake_run,
        trial=1,
        variants=[VARIANTS[0], bogus],
        trial_fn=fake_trial,
        workers=1,
    )
    assert res.outcomes.loc[1, "typo"] == "n/a" and "no_such_setting" in res.available["typo"]
    assert res.n_simulated == 1 and res.outcomes.loc[1, "baseline"] == "walks"
    # The figure draws into a caller's axes and writes nothing.
    from matplotlib.figure import Figure

    fig = Figure()
    fd = plot_robustness(res, ax=fig.subplots())
    assert fd.figure is fig and fd.path is None and not list(tmp_path.iterdir())
    assert fd.panel.notes == ["1: ['walks', 'n/a']"]
    with pytest.raises(UsageError, match="unique"):
        rb.evaluate_robustness(fake_run, variants=[bogus, bogus], trial_fn=fake_trial)


# ----------------------------------------------------------------------------- command


def cli(*args):
    return invoke("robustness", *args)


def one_error_line(r) -> str:
    assert r.exit_code == 2, (r.exit_code, r.output)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("comanwalk: error: "), r.stderr
    return lines[0]


def test_command_usage_errors(fake_run, tmp_path):
    assert "does not exist" in one_error_line(cli(tmp_path / "nope"))
    assert "--top" in one_error_line(cli(fake_run, "--top", "0"))
    assert "unknown variant 'mu_9'" in one_error_line(cli(fake_run, "--variants", "mu_9"))
    assert "--trial 99" in one_error_line(cli(fake_run, "--trial", "99", "--out", tmp_path))
    assert "--variants is empty" in one_error_line(cli(fake_run, "--variants", ","))
    (tmp_path / "file").write_text("x")
    assert "not a directory" in one_error_line(cli(fake_run, "--out", tmp_path / "file"))


def test_variants_by_name_and_the_library_messages(fake_run):
    chosen = variants_named("mu_0.6, baseline,mu_0.6")
    assert [v.name for v in chosen] == ["mu_0.6", "baseline"]  # in order, each once
    assert variants_named(["baseline"]) == [VARIANTS[0]]
    with pytest.raises(UsageError, match=r"^variants: unknown variant 'mu_9'"):
        variants_named("mu_9")
    with pytest.raises(UsageError, match="^variants is empty"):
        variants_named(" , ")
    with pytest.raises(UsageError, match="^top must be at least 1"):
        rb.evaluate_robustness(fake_run, top=0, trial_fn=fake_trial)
    with pytest.raises(UsageError, match="^variants is empty"):
        rb.evaluate_robustness(fake_run, variants=[], trial_fn=fake_trial)


@pytest.mark.slow
def test_real_short_trials_for_a_couple_of_variants(tmp_path):
    cfg = cfgmod.from_dict(SHORT)
    rec = run_trial(0.10, 0.06, 0.05, cfg)
    run = store_run(tmp_path / "run", cfg, [rec])
    r = cli(run, "--trial", "1", "--variants", "baseline,spring_390,mu_0.6")
    assert r.exit_code == 0, r.output
    doc = json.loads((run / "robustness.json").read_text())
    assert [v["name"] for v in doc["variants"]] == ["baseline", "spring_390", "mu_0.6"]
    by = {x["variant"]: x for x in doc["results"]}
    assert all(x["sim_steps"] > 0 and x["status"] == "ok" for x in by.values())
    # The baseline reproduces the stored trial exactly; the variants simulate something else.
    assert by["baseline"]["speed_mps"] == rec["speed_mps"]
    assert by["spring_390"]["energy_j"] != rec["energy_j"]
    assert by["mu_0.6"]["energy_j"] != rec["energy_j"]
    assert "trial 1" in r.output and "spring_390" in r.output


@pytest.mark.slow
def test_real_push_changes_the_trial():
    assert push_available()
    cfg = compensated_on_the_torque_drive(cfgmod.from_dict(SHORT))  # 10 cm / 6 cm walks
    push = Variant("shove", {}, "400 N", push=(0.0, 400.0, 0.0, 0.1), push_at_swing=1)
    vcfg, _ = resolve_variant(cfg, push)
    trial = VariantTrial((cfg, vcfg), (None, (1, push.push)))
    calm, shoved = trial(0.10, 0.06, 0.05, cfg, seed=0), trial(0.10, 0.06, 0.05, cfg, seed=1)
    assert not calm["fell"] and shoved["fell"]
