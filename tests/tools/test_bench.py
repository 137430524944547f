"""The benchmark's bookkeeping: the waiting share of a run, and docs/performance.md's tables
as the committed bench figures (docs/performance.json) render them."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from comanwalk.tools import bench, bench_setup

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_the_waiting_share_is_the_idle_part_of_the_workers_time():
    # generation 1: 1 s and 3 s (one worker idles 2 s); generation 2: 2 s and 2 s.
    trials = pd.DataFrame({"generation": [1, 1, 2, 2], "wall_time_s": [1.0, 3.0, 2.0, 2.0]})
    assert bench_setup.waiting_share(trials, 2) == pytest.approx(2.0 / 10.0)
    assert bench_setup.waiting_share(trials.iloc[2:], 2) == 0.0


def test_the_performance_doc_tables_are_the_committed_bench_figures():
    figures = json.loads((DOCS / "performance.json").read_text())
    text = (DOCS / "performance.md").read_text()
    start, end = text.index(bench.BEGIN), text.index(bench.END) + len(bench.END)
    assert text[start:end] == bench.doc_section(figures), (
        "docs/performance.md's generated tables differ from docs/performance.json: rerun "
        "make bench (python -m comanwalk.tools.bench --json docs/performance.json --doc "
        "docs/performance.md)"
    )
    e = next(iter(figures["experiments"].values()))
    ratio = f"{e['wall_s'] / e['engine_limit_s']['before']:.2f}×"
    assert ratio in text[start:end]
