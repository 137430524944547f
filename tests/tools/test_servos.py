"""Tests of comanwalk.tools.servos: the numbers of one outcome map, the winner rule, and the
variations of the unsourced values (each a configuration comanwalk accepts, changing only
its own key)."""

from __future__ import annotations

import pandas as pd
import pytest
from support import trial_row

from comanwalk import config as cfgmod
from comanwalk.outcome import criteria
from comanwalk.tools import servos


def _map() -> pd.DataFrame:
    rows = [
        trial_row(1, step_size_m=0.02, speed_mps=0.049, cost_of_transport_walk=2.0),
        trial_row(2, step_size_m=0.06, speed_mps=0.053, cost_of_transport_walk=4.0),
        trial_row(3, step_size_m=0.10, fell=True, fall_reason="pelvis low", reward=5.0),
        trial_row(4, step_size_m=0.04, foothold_error_m=0.05, speed_mps=0.09),  # creep
        trial_row(5, step_size_m=0.14, status="infeasible", speed_mps=0.0, reward=0.0),
    ]
    return pd.DataFrame(rows)


def test_classify_counts_ranges_speeds_and_cost():
    c = servos.classify(_map(), 0.05)
    assert c["outcomes"] == {"walk": 2, "creep": 1, "fall": 1, "infeasible": 1}
    assert (c["stable"], c["walking"], c["share_walking"]) == (3, 2, pytest.approx(0.4))
    assert c["stable_step_range_m"] == [0.02, 0.06]
    assert c["walking_step_range_m"] == [0.02, 0.06]
    assert c["median_stable_step_m"] == pytest.approx(0.04)
    assert c["highest_stable_speed_mps"] == pytest.approx(0.09)  # the creep is fastest
    assert c["highest_walking_speed_mps"] == pytest.approx(0.053)
    assert c["closest_walking_speed_mps"] == pytest.approx(0.049)  # |0.049-0.05| < |0.053-0.05|
    assert (c["walking_cot_median"], c["walking_cot_min"]) == (3.0, 2.0)


def test_the_winner_has_the_widest_walking_range_and_ties_go_to_the_paper():
    def entry(r):
        return {"0.05": {"walking_step_range_m": r}}

    maps = {"paper": entry(None), "compensated": entry([0.04, 0.12]), "link": entry([0.1, 0.12])}
    assert servos.winner(maps) == "compensated"
    maps["compensated"] = entry([0.1, 0.12])
    maps["paper"] = entry([0.0, 0.02])
    assert servos.winner(maps) == "paper"


@pytest.mark.parametrize("variant", list(servos.VARIANTS))
def test_each_variant_changes_only_its_own_setting(variant):
    base = cfgmod.comparable(servos.variant_config("paper", "baseline"), ignore=())
    cfg = cfgmod.comparable(servos.variant_config("paper", variant), ignore=())
    changed = []

    def walk(a, b, path=""):
        for k in a:
            if isinstance(a[k], dict):
                walk(a[k], b[k], f"{path}{k}.")
            elif a[k] != b[k]:
                changed.append(f"{path}{k}")

    walk(base, cfg)
    keys = [s.split("=")[0] for s in servos.VARIANTS[variant]]
    assert sorted(changed) == sorted(keys)
    assert servos.variant_config("link", variant).sim.actuators.servo == "link"


SUMMARY = servos.OUT / "summary.json"


def test_the_committed_summary_recomputes_from_its_stores_and_the_doc_quotes_it():
    """A sample of summary.json recomputed from the committed stores (the link servo's map
    at 0.05 m/s, one sensitivity grid, one search), and the document's generated tables
    equal to what summary.json gives."""
    import json

    from comanwalk.runs.store import load_run

    record = json.loads(SUMMARY.read_text())
    link = record["maps"]["link"]["0.05"]
    again = servos.classify(load_run(servos.map_dir("0.05", "link")).trials, 0.05)
    assert {k: again[k] for k in again} == {k: link[k] for k in again}
    servo, variants = next(iter(record["sensitivity"].items()))
    name = next(iter(variants))
    grid = load_run(servos.sensitivity_dir(servo, name)).trials
    assert servos.classify(grid, 0.05)["walking"] == variants[name]["walking"]
    assert len(grid) == servos.SENSITIVITY_GRID[0] * servos.SENSITIVITY_GRID[1]
    row = record["searches"]["link"][0]
    search = load_run(servos.search_dir(row["seed"], "link")).trials
    assert int(criteria.walking_mask(search).sum()) == row["walking_trials"]
    assert record["winner_0.05"] == servos.winner(record["maps"])
    doc = servos.DOC.read_text()
    assert servos.doc_tables(record) in doc
