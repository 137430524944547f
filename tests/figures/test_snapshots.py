"""Tests of comanwalk.figures.snapshots and .render: headless renders of a real (short) walking
trial, the fixed and following cameras, the GIF and MP4 files and the snapshots command."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from support import assert_one_line_error

from comanwalk.config import Config, to_dict
from comanwalk.errors import UsageError
from comanwalk.figures import snapshots
from comanwalk.figures.render import (
    Camera,
    fixed_camera,
    frame_indices,
    render_frames,
    resolve_camera,
    view_targets,
)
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


def robot_mask(img: np.ndarray) -> np.ndarray:
    """The robot's blue legs (0.30, 0.45, 0.70): not in the grey floor or white sky."""
    return (img[:, :, 2].astype(int) - img[:, :, 0].astype(int)) > 40


def robot_pixels(img: np.ndarray) -> int:
    return int(robot_mask(img).sum())


def robot_column(img: np.ndarray) -> float:
    """Mean image column of the robot's blue pixels [px]."""
    return float(np.nonzero(robot_mask(img))[1].mean())


@pytest.fixture(scope="module")
def walk_times(walk):
    gp, _ = walk
    settle = SimConfig().settle_s
    return np.linspace(settle + gp.pattern.t_walk_start_s, settle + gp.pattern.t_walk_end_s, 5)


@pytest.fixture(scope="module")
def frames(walk, walk_times):
    """The walk seen by the following camera."""
    _, traces = walk
    return render_frames(traces, width=SIZE[0], height=SIZE[1], times=walk_times, camera="follow")


@pytest.fixture(scope="module")
def fixed_frames(walk, walk_times):
    """The walk seen by the fixed camera (the default)."""
    _, traces = walk
    return render_frames(traces, width=SIZE[0], height=SIZE[1], times=walk_times)


def test_frames_are_rgb_images_showing_the_robot(frames):
    assert len(frames) == 5
    for f in frames:
        assert f.shape == (SIZE[1], SIZE[0], 3) and f.dtype == np.uint8
        assert robot_pixels(f) > 300
        # The robot is in the middle of the picture (the camera follows it).
        cols = np.flatnonzero(robot_mask(f).any(axis=0))
        assert SIZE[0] * 0.2 < cols.mean() < SIZE[0] * 0.8


def test_a_fixed_camera_shows_the_robot_advancing(walk, walk_times, frames, fixed_frames):
    """Seen from a fixed camera the robot crosses the picture by as many pixels as the
    camera's geometry gives for the Waist's advance; the following camera keeps it still."""
    _, traces = walk
    idx = frame_indices(traces, 5, walk_times)
    x = np.asarray(traces["base_pos"])[idx, 0]
    assert x[-1] - x[0] > 0.3  # the walk advances 0.3 m or more between the first and last
    cam = resolve_camera("fixed", traces, *SIZE)
    # Pixels per metre along x: the picture spans 2·d·aspect·tan(fov/2) across at the target,
    # and x runs across it at cos(yaw).
    span_m = 2 * cam.distance_m * SIZE[0] / SIZE[1] * math.tan(math.radians(cam.fov_deg / 2))
    px_per_m = SIZE[0] / span_m * math.cos(math.radians(cam.yaw_deg))
    fixed_cols = np.array([robot_column(f) for f in fixed_frames])
    follow_cols = np.array([robot_column(f) for f in frames])
    moved = fixed_cols[-1] - fixed_cols[0]
    assert 0.7 * px_per_m * (x[-1] - x[0]) < moved < 1.3 * px_per_m * (x[-1] - x[0])
    assert np.all(np.diff(fixed_cols) > -3.0)  # never back by more than the sway's wobble
    assert np.ptp(follow_cols) < 0.15 * moved
    for f in fixed_frames:  # the whole robot stays in the picture
        cols = np.flatnonzero(robot_mask(f).any(axis=0))
        assert robot_pixels(f) > 300 and cols.min() > 2 and cols.max() < SIZE[0] - 3


def test_the_fixed_camera_target_is_constant_in_the_world_frame(walk):
    _, traces = walk
    idx = frame_indices(traces, 8)
    base_x = np.asarray(traces["base_pos"])[idx, 0]
    fixed = view_targets(traces, idx, resolve_camera("fixed", traces, *SIZE))
    follow = view_targets(traces, idx, resolve_camera("follow", traces, *SIZE))
    assert np.ptp(base_x) > 0.3
    assert np.ptp(fixed, axis=0).max() == 0.0  # one world point in every frame
    x = np.asarray(traces["base_pos"])[:, 0]
    assert fixed[0, 0] == pytest.approx((x.min() + x.max()) / 2)  # the middle of the path
    np.testing.assert_array_equal(follow[:, 0], base_x)  # the following one tracks the Waist
    np.testing.assert_array_equal(follow[:, 1:], fixed[:, 1:])


def test_a_fixed_camera_backs_off_to_hold_a_long_path_and_never_comes_closer():
    base = Camera()
    assert fixed_camera((0.0, 0.05), 0.8).distance_m == base.distance_m
    near, far = fixed_camera((0.0, 0.6), 0.8), fixed_camera((0.0, 1.2), 0.8)
    assert base.distance_m < near.distance_m < far.distance_m
    assert fixed_camera((0.0, 1.2), 4 / 3).distance_m < far.distance_m  # a wider picture
    # The path's ends (with the margin) fit in the picture's half-width at the target.
    half_width = far.distance_m * 0.8 * math.tan(math.radians(far.fov_deg / 2))
    assert 0.6 * math.cos(math.radians(far.yaw_deg)) + 0.3 <= half_width
    assert (far.target_x_m, far.follow_x) == (0.6, False)
    with pytest.raises(UsageError, match="^camera must be one of fixed, follow"):
        resolve_camera("side", {"base_pos": np.zeros((1, 3))}, 10, 10)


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

    steps = []
    res = snapshots.snapshots_for_run(
        run,
        frames=3,
        video_format="gif",
        width=96,
        height=120,
        video_width_px=80,
        fps=2,
        progress=lambda *step: steps.append(step),
    )
    assert res.trial == 2 and res.reproduced is True and res.notes == []
    assert res.strip == run / "snapshots_trial002.png" and res.strip.is_file()
    assert res.video == run / "walk_trial002.gif" and res.video.is_file()
    assert len(res.frames) == 3 and all(robot_pixels(f) > 50 for f in res.frames)
    assert res.record["reward"] == rec["reward"]
    # The GIF: 80 px wide, 3/4 as high, one frame every 0.5 s of the whole trial.
    n = snapshots.video_frame_count(0.0, rec["sim_time_s"], 2)
    assert n == round(rec["sim_time_s"] * 2) + 1 and res.video_frames == n
    with Image.open(res.video) as im:
        assert (im.size, im.n_frames, im.info["duration"]) == ((80, 60), n, 500)
    # Each slow step was told to the callback, in order, before it ran (nothing printed).
    assert steps == [
        ("re-simulating trial 2",),
        *[("rendering frame", k, 3) for k in (1, 2, 3)],
        ("writing snapshots_trial002.png",),
        *[("rendering video frame", k, n) for k in range(1, n + 1)],
        ("encoding walk_trial002.gif",),
    ]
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


# --------------------------------------------------------------------------------------------
# Videos
# --------------------------------------------------------------------------------------------

needs_ffmpeg = pytest.mark.skipif(snapshots.find_ffmpeg() is None, reason="no ffmpeg binary")


def square_frames(n: int, w: int = 64, h: int = 48) -> list[np.ndarray]:
    """Grey frames with a white 8 px square that moves 4 px right per frame."""
    out = []
    for k in range(n):
        f = np.full((h, w, 3), 60, dtype=np.uint8)
        f[20:28, 4 * k : 4 * k + 8] = 255
        out.append(f)
    return out


def decode_mp4(path) -> tuple[dict, list[np.ndarray]]:
    """The MP4's metadata and its frames, decoded by the same ffmpeg binary."""
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    return meta, [np.frombuffer(b, dtype=np.uint8).reshape(h, w, 3) for b in gen]


@needs_ffmpeg
def test_an_mp4_holds_every_frame_at_its_size_and_rate(tmp_path):
    frames = square_frames(7)
    out = snapshots.write_mp4(frames, tmp_path / "sq.mp4", fps=5)
    meta, back = decode_mp4(out)
    assert meta["size"] == (64, 48) and meta["fps"] == 5.0 and len(back) == 7
    for k, f in enumerate(back):  # the square is where it was drawn (lossy, so ±1 px)
        cols = np.flatnonzero((f[:, :, 0] > 160).any(axis=0))
        assert abs(cols.min() - 4 * k) <= 1 and abs(cols.max() - (4 * k + 7)) <= 1
    assert [p.name for p in tmp_path.iterdir()] == ["sq.mp4"]  # no temporary file left


def test_an_mp4_refuses_odd_sizes_and_says_when_there_is_no_encoder(tmp_path, monkeypatch):
    with pytest.raises(UsageError, match="even frame size"):
        snapshots.write_mp4(square_frames(2, 63, 48), tmp_path / "odd.mp4")
    monkeypatch.setattr(snapshots, "find_ffmpeg", lambda: None)
    with pytest.raises(UsageError) as exc:
        snapshots.write_mp4(square_frames(2), tmp_path / "none.mp4")
    assert str(exc.value) == snapshots.NO_ENCODER_MESSAGE
    assert list(tmp_path.iterdir()) == []


def test_a_failing_encoder_is_one_message_and_leaves_nothing(tmp_path):
    with pytest.raises(UsageError, match=r"^ffmpeg could not write the MP4 \(exit 1\)"):
        snapshots.write_mp4(square_frames(3), tmp_path / "bad.mp4", ffmpeg="/bin/false")
    assert list(tmp_path.iterdir()) == []


def test_a_video_too_large_for_memory_is_refused_before_any_file(tmp_path, monkeypatch):
    from support import short

    from comanwalk.config import from_dict

    # The shortened trial lasts about 2.2 s: at 40 pictures per second, about 90 of them.
    n = snapshots.video_frame_count(0.0, short_duration_s(), 40)
    monkeypatch.setattr(snapshots, "MAX_VIDEO_BYTES", (n - 1) * 64 * 48 * 3)
    with pytest.raises(UsageError, match=rf"would hold {n} pictures of 64x48 px.*lower fps"):
        snapshots.snapshots_for_gait(
            0.05,
            0.06,
            0.06,
            from_dict(short()),
            video_format="gif",
            out_dir=tmp_path,
            video_width_px=64,
            fps=40,
        )
    assert list(tmp_path.iterdir()) == []


def test_video_sizes_and_frame_counts():
    assert snapshots.video_size() == (640, 480)
    assert snapshots.video_size(100) == (100, 76) and snapshots.video_size(64, 64) == (64, 64)
    assert snapshots.video_frame_count(0.0, 8.6, 5) == 44
    assert snapshots.video_frame_count(1.0, 1.01, 10) == 2
    for bad in (8, 5000, 64.5, True):
        with pytest.raises(UsageError, match="^video_width_px must be"):
            snapshots.video_size(bad)


# --------------------------------------------------------------------------------------------
# The snapshots command (shortened trials: 1 step)
# --------------------------------------------------------------------------------------------


@pytest.fixture
def short_toml(tmp_path):
    from support import SHORT_TRIAL_TOML

    path = tmp_path / "short.toml"
    path.write_text(SHORT_TRIAL_TOML)
    return path


GAIT = ("--speed", "0.05", "--step-size", "0.06", "--sway", "0.06")


def short_duration_s() -> float:
    """Simulated time of the shortened 6 cm / 6 cm trial [s] (its traces' span)."""
    from support import short

    from comanwalk.config import from_dict

    return run_trial(0.06, 0.06, 0.05, from_dict(short()))["sim_time_s"]


def test_snapshots_command_writes_a_gif_of_the_asked_width(short_toml, tmp_path):
    from support import invoke

    out = tmp_path / "o"
    args = ("--config", short_toml, "--frames", 2, "--width-px", 96, "--fps", 4, "--out", out)
    r = invoke("snapshots", *GAIT, "--format", "gif", *args)
    assert r.exit_code == 0, r.output
    strip, gif = (Path(p) for p in r.stdout.split())
    assert strip == out / "snapshots_0.05mps_60.0mm_60.0mm.png" and strip.is_file()
    assert gif == out / "walk_0.05mps_60.0mm_60.0mm.gif"
    assert r.stdout.splitlines() == [str(strip), str(gif)]  # stdout: the paths alone
    n = snapshots.video_frame_count(0.0, short_duration_s(), 4)
    # stderr: what it was doing, a plain line a step (not a terminal), the elapsed time.
    said = [ln.split(" \u2026 | ")[0] for ln in r.stderr.splitlines()]
    step = math.ceil(n / 20)
    video = [k for k in range(1, n + 1) if k == 1 or k == n or k // step != (k - 1) // step]
    assert said == [
        "snapshots: simulating the gait (step 0.0600 m, sway 0.0600 m, 0.05 m/s)",
        "snapshots: rendering frame 1/2",
        "snapshots: rendering frame 2/2",
        f"snapshots: writing {strip.name}",
        *[f"snapshots: rendering video frame {k}/{n}" for k in video],
        f"snapshots: encoding {gif.name}",
        said[-1],
    ]
    assert re.fullmatch(r"snapshots: done \| \d+s elapsed", said[-1])
    assert all(re.search(r" \| \d+s elapsed$", ln) for ln in r.stderr.splitlines())
    with Image.open(gif) as im:
        assert (im.size, im.n_frames, im.info["duration"]) == ((96, 72), n, 250)
    # --gif still asks for the same GIF (and the strip).
    again = tmp_path / "again"
    r = invoke("snapshots", *GAIT, "--gif", *args[:-1], again)
    assert r.exit_code == 0, r.output
    with Image.open(again / gif.name) as im:
        assert (im.size, im.n_frames) == ((96, 72), n)


@needs_ffmpeg
def test_snapshots_command_writes_just_the_mp4_named_by_out_file(short_toml, tmp_path):
    from support import invoke

    out = tmp_path / "walk.mp4"
    r = invoke(
        "snapshots", *GAIT, "--config", short_toml, "--width-px", 64, "--fps", 5, "--out-file", out
    )
    assert r.exit_code == 0, r.output
    assert r.stdout.split() == [str(out)]
    assert sorted(tmp_path.iterdir()) == sorted([short_toml, out])  # no strip, no leftovers
    meta, back = decode_mp4(out)
    assert meta["size"] == (64, 48) and meta["fps"] == 5.0
    assert len(back) == snapshots.video_frame_count(0.0, short_duration_s(), 5)
    assert all(robot_pixels(f) > 20 for f in back)  # the robot is in every frame


def test_snapshots_command_without_an_encoder_fails_before_simulating(tmp_path, monkeypatch):
    from support import invoke

    def no_sim(*a, **k):
        raise AssertionError("must not simulate")

    monkeypatch.setattr("comanwalk.runs.trial.run_trial", no_sim)
    monkeypatch.setattr(snapshots, "find_ffmpeg", lambda: None)
    out = tmp_path / "o"
    r = invoke("snapshots", *GAIT, "--format", "mp4", "--out", out)
    assert_one_line_error(r)
    assert r.stderr.strip() == f"comanwalk: error: {snapshots.NO_ENCODER_MESSAGE}"
    assert_one_line_error(invoke("snapshots", *GAIT, "--out-file", tmp_path / "w.mp4"), "no MP4")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "args, words",
    [
        (("--camera", "side"), ("--camera must be one of fixed, follow",)),
        (("--format", "webm"), ("--format must be png, gif or mp4",)),
        (("--gif", "--format", "mp4"), ("--gif",)),
        (("--out-file", "x.gif", "--format", "mp4"), ("--out-file x.gif", "GIF", "--format mp4")),
        (("--out-file", "x.png", "--gif"), ("--out-file x.png", "PNG", "--gif")),
        (("--out-file", "x.webm"), ("--out-file must end in .png, .gif or .mp4",)),
        (("--out", "x.gif"), ("--out x.gif names a file", "use --out-file x.gif")),
        (("--out", "d", "--out-file", "x.png"), ("--out DIR or --out-file FILE, not both",)),
        (("--format", "mp4", "--width-px", "65"), ("--width-px must be even",)),
        (("--format", "gif", "--width-px", "8"), ("--width-px must be",)),
        (("--format", "gif", "--fps", "0"), ("--fps must be > 0",)),
    ],
)
def test_snapshots_command_refuses_bad_output_options(tmp_path, monkeypatch, args, words):
    from support import invoke

    def no_sim(*a, **k):
        raise AssertionError("must not simulate")

    monkeypatch.setattr("comanwalk.runs.trial.run_trial", no_sim)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(snapshots, "find_ffmpeg", lambda: "/usr/bin/ffmpeg")  # found, unused
    assert_one_line_error(invoke("snapshots", *GAIT, *args), *words)
    assert list(tmp_path.iterdir()) == []
