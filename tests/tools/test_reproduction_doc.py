"""docs/reproduction.md quotes the committed stores: its generated tables are those of the two
summary.json files, and a sample of those summaries is recomputed from the stores."""

import json
import math

import pytest

from comanwalk.runs.store import load_run, read_trials
from comanwalk.tools import reproduce

PAPER = reproduce.OUTS["paper"]
COMPENSATED = reproduce.OUTS["compensated"]


def _summary(root):
    return json.loads((root / "summary.json").read_text())  # committed: missing is a failure


def test_the_docs_tables_are_the_summaries():
    _summary(PAPER)
    text = reproduce.DOC.read_text()
    assert reproduce.BEGIN in text and reproduce.END in text
    section = reproduce.BEGIN + text.split(reproduce.BEGIN, 1)[1].split(reproduce.END, 1)[0]
    assert section + reproduce.END == reproduce.docs_section(), (
        "docs/reproduction.md is out of date: python -m comanwalk.tools.reproduce --docs"
    )


def _close(a, b, path=""):
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-12), path
    else:
        assert a == b, path


@pytest.mark.parametrize(
    ("root", "name"),
    [
        (PAPER, "v0.05-seed1"),
        (PAPER, "v0.15-seed2"),
        (PAPER, "v0.05-literal"),
        (PAPER, "grid-v0.15-20x20"),
        (COMPENSATED, "v0.05-seed3"),
        (PAPER, "v0.15-drive/torque-error-20x20"),
    ],
)
def test_a_summary_entry_is_recomputed_from_its_store(root, name):
    runs = _summary(root)["runs"]
    assert name in runs, f"{name} is not in {root}/summary.json"
    d = root / name
    cfg = load_run(d).config
    speed = f"{cfg.run.speed_mps:g}"
    grid = root / f"grid-v{speed}-20x20"
    grid_df = (
        read_trials(grid) if d.name.startswith("v") and (grid / "trials.parquet").exists() else None
    )
    fresh = reproduce.summarize_run(read_trials(d), cfg.gait.bounds, grid_df)
    entry = reproduce.summary_entry(d, {speed: grid_df})  # the same, with the run's settings
    _close(json.loads(json.dumps(fresh)), {k: entry[k] for k in fresh}, name)
    _close(json.loads(json.dumps(entry)), runs[name], name)
    assert entry["servo"] == ("paper" if root == PAPER else "compensated")
