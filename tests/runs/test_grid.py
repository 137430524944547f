"""The ground-truth grid: every point simulated once, stored like a run, resumable."""

import pandas as pd
import pytest
from support import short

from comanwalk import config as cfgmod
from comanwalk.runs import grid
from comanwalk.runs.store import read_trials

SHORT = short()


def _cfg():
    return cfgmod.with_overrides(cfgmod.Config(), SHORT)


def test_grid_points_cover_the_box_end_to_end():
    pts = grid.grid_points(cfgmod.Config(), 20, 20)
    assert pts.shape == (400, 2)
    assert pts[:, 0].min() == 0.005 and pts[:, 0].max() == 0.15
    assert pts[:, 1].min() == 0.0 and pts[:, 1].max() == 0.10
    assert len({tuple(p) for p in pts}) == 400


def test_grid_is_stored_and_resumes_to_the_same_store(tmp_path):
    cfg = _cfg()
    full = tmp_path / "full"
    grid.run_grid(cfg, full, 2, 2, chunk=2, progress=None)
    df = read_trials(full)
    assert list(df["trial"]) == [1, 2, 3, 4]
    pts = grid.grid_points(cfg, 2, 2)
    assert (df[["step_size_m", "lateral_sway_m"]].to_numpy() == pts).all()
    assert df["parent"].isna().all()

    # A partial grid (first chunk only), then --resume, equals the full one (timing aside).
    part = tmp_path / "part"
    grid.run_grid(cfg, part, 2, 1, chunk=2, progress=None)  # another grid: 2 x 1
    with pytest.raises(ValueError, match="another grid"):
        grid.run_grid(cfg, part, 2, 2, chunk=2, resume=True, progress=None)
    with pytest.raises(ValueError, match="not empty"):
        grid.run_grid(cfg, full, 2, 2, chunk=2, progress=None)

    half = tmp_path / "half"
    grid.run_grid(cfg, half, 2, 2, chunk=2, progress=None, limit=2)  # interrupted after 2
    assert len(read_trials(half)) == 2
    grid.run_grid(cfg, half, 2, 2, chunk=2, resume=True, progress=None)
    a = read_trials(half).drop(columns=["wall_time_s"])
    b = df.drop(columns=["wall_time_s"])
    pd.testing.assert_frame_equal(a, b)
