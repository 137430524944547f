"""Tests of comanwalk.figures.snapshots: headless renders of a real (short) walking trial."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from comanwalk.config import Config, to_dict
from comanwalk.errors import UsageError
from comanwalk.figures import snapshots
from comanwalk.figures.render import frame_indices, render_frames
from comanwalk.gait import planner as gait
from comanwalk.runs.store import RunStore
from comanwalk.runs.trial import run_trial
from comanwalk.sim import world as sim
from comanwalk.sim.config import SimConfig

SIZE = (160, 200)  # width, height [px]: small keeps the tests fast


@pytest.fixture(scope="module")
def walk():
    """A real 4-step walk at 0.05 m/s with traces (about 3 s of compute; the compensated
    servo, with which 10 cm / 6 cm walks)."""
    from comanwalk.physics.actuators import ActuatorConfig

    gp = gait.plan(0.10, 0.06, 0.05)
    cfg = SimConfig(actuators=ActuatorConfig(servo="compensated"))
    res = sim.simulate(gp.trajectory, cfg, traces=True)
    assert not res.fell
    return gp, res.traces


def write_run(path, cfg: Config, rows: list[dict]):
    """A run directory of ``cfg`` holding ``rows`` (trial records) as its first generation,
    as uniform draws (no parent, no noise)."""
    store = RunStore.create(path, {"config": to_dict(cfg), "seed": 0})
    store.append([{"parent": None, "noise": math.nan, **row} for row in rows])
    store.unlock()
    return path


def robot_pixels(img: np.ndarray) -> int:
    """Pixels of the robot's blue legs (0.30, 0.45, 0.70): not in the grey floor or white sky."""
    r, g, b = (img[:, :, i].astype(int) for i in range(3))
    return int(((b - r) > 40).sum())


@pytest.fixture(scope="module")
def frames(walk):
    _, traces = walk
    settle = SimConfig().settle_s
    gp = walk[0]
    times = np.linspace(settle + gp.pattern.t_walk_start_s, settle + gp.pattern.t_walk_end_s, 5)
    return render_frames(traces, width=SIZE[0], height=SIZE[1], times=times)


def test_frames_are_rgb_images_showing_the_robot(frames):
    assert len(frames) == 5
    for f in frames:
        assert f.shape == (SIZE[1], SIZE[0], 3) and f.dtype == np.uint8
        assert robot_pixels(f) > 300
        # The robot is in the middle of the picture (the camera follows it).
        cols = np.flatnonzero(((f[:, :, 2].astype(int) - f[:, :, 0]) > 40).any(axis=0))
        assert SIZE[0] * 0.2 < cols.mean() < SIZE[0] * 0.8


def test_frames_differ_from_one_another(frames):
    for i in range(len(frames)):
        for j in range(i + 1, len(frames)):
            diff = np.abs(frames[i].astype(int) - frames[j].astype(int)).max(axis=2)
            assert (diff > 30).sum() > 100, (i, j)


def test_default_frames_are_spread_over_the_trace(walk):
    _, traces = walk
    idx = frame_indices(traces, 4)
    assert idx[0] == 0 and idx[-1] == len(traces["t"]) - 1 and np.all(np.diff(idx) > 0)
    one = render_frames(traces, 1, width=64, height=80)
    assert len(one) == 1 and one[0].shape == (80, 64, 3)


def test_render_refuses_traces_without_poses():
    with pytest.raises(UsageError, match="base_quat"):
        render_frames({"t": np.zeros(3), "base_pos": np.zeros((3, 3))})


def test_strip_and_gif_files(frames, tmp_path):
    strip = snapshots.snapshot_strip(
        frames, tmp_path / "strip.png", title="walk", labels=[f"{i}" for i in range(5)]
    )
    with Image.open(strip) as im:
        assert im.format == "PNG"
        w, h = im.size
        assert 3 * h < w < 5 * h  # five portrait (4:5) frames side by side, a title, labels
    gif = snapshots.write_gif(frames, tmp_path / "walk.gif", fps=5)
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 5 and im.size == SIZE
        assert im.info.get("duration") == 200
    with pytest.raises(UsageError):
        snapshots.snapshot_strip([], tmp_path / "none.png")


def test_snapshots_for_run_resimulates_the_best_trial_with_the_stored_config(tmp_path):
    """End to end: a store with the trial's own record as its best row (~3 s)."""
    cfg = Config()
    rec = run_trial(0.10, 0.06, 0.05, cfg, seed=11)
    worse = dict(rec, step_size_m=0.03, lateral_sway_m=0.01, reward=5.0, fell=True)
    rows = [dict(worse, trial=1, generation=1), dict(rec, trial=2, generation=1)]
    run = write_run(tmp_path / "run", cfg, rows)

    res = snapshots.snapshots_for_run(run, frames=3, gif=True, width=96, height=120, fps=2)
    assert res.trial == 2 and res.reproduced is True and res.notes == []
    assert res.strip == run / "snapshots_trial002.png" and res.strip.is_file()
    assert res.gif == run / "walk_trial002.gif" and res.gif.is_file()
    assert len(res.frames) == 3 and all(robot_pixels(f) > 50 for f in res.frames)
    assert res.record["reward"] == rec["reward"]
    with pytest.raises(UsageError, match="trial 5 is not in"):
        snapshots.snapshots_for_run(run, trial=5)


def test_snapshots_for_gait_refuses_parameters_outside_the_box(tmp_path):
    with pytest.raises(UsageError, match="step_size_m = 0.5 is outside the box"):
        snapshots.snapshots_for_gait(0.05, 0.5, 0.06, out_dir=tmp_path)


@pytest.mark.parametrize("frames", [0, snapshots.MAX_FRAMES + 1, 2.5])
def test_a_frame_count_out_of_range_is_refused_naming_the_parameter(tmp_path, frames):
    with pytest.raises(UsageError, match="^frames must be"):
        snapshots.snapshots_for_gait(0.05, 0.10, 0.06, frames=frames, out_dir=tmp_path)
    with pytest.raises(UsageError, match="^frames must be"):
        snapshots.snapshots_for_run(tmp_path, frames=frames)
    assert list(tmp_path.iterdir()) == []


def test_snapshots_of_a_directory_that_is_not_a_run_name_it(tmp_path):
    from comanwalk.errors import StoreError

    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(StoreError, match="not a comanwalk run"):
        snapshots.snapshots_for_run(tmp_path)


def test_snapshots_of_a_3d_run_resimulate_with_the_rows_extra_parameter(tmp_path):
    """The stored row's swing apex (5 cm, not the pattern's 3 cm) must be used, or the
    re-simulation would not reproduce the logged record."""
    from support import short

    from comanwalk.config import from_dict

    cfg = from_dict(short({"gait": {"extra_parameters": ["swing_height_m"]}}))
    rec = run_trial(0.06, 0.06, 0.05, cfg, seed=4, extra={"swing_height_m": 0.05})
    plain = run_trial(0.06, 0.06, 0.05, cfg, seed=4)
    assert rec["energy_j"] != plain["energy_j"]  # the apex changes the trial
    run = write_run(tmp_path / "run3d", cfg, [dict(rec, trial=1, generation=1)])
    res = snapshots.snapshots_for_run(run, trial=1, frames=2, width=64, height=80)
    assert res.reproduced is True and res.record["swing_height_m"] == 0.05
    assert res.record["energy_j"] == rec["energy_j"]
