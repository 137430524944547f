"""The compiled step loop (comanwalk.sim.kernel) simulates exactly what the Python reference loop
simulates: its scalar helpers round as CPython and PyBullet do, and on a sample of the fixed
gait set (comanwalk.tools.bench_kernel) every measure of a trial is bit-identical."""

import dataclasses
import math

import numpy as np
import pytest

from comanwalk.gait.planner import standing_trajectory
from comanwalk.physics.support import support_margin
from comanwalk.sim import kernel_math
from comanwalk.sim import world as sim
from comanwalk.sim._pybullet import pb
from comanwalk.sim.compiled import find_capi
from comanwalk.sim.config import SimConfig
from comanwalk.tools import bench_kernel


def test_py_hypot_rounds_as_cpython():
    rng = np.random.default_rng(7)
    n = 100_000
    a = rng.normal(size=n) * 10.0 ** rng.uniform(-12, 6, n)
    b = a * rng.choice([0.0, 1e-9, 1e-3, 0.5, 1.0, 3.0, 1e4], n) * rng.normal(size=n)
    special = [
        (0.0, 0.0),
        (-0.0, 3.0),
        (math.inf, 1.0),
        (1.0, -math.inf),
        (math.nan, 2.0),
        (5e-324, 1e-310),
        (1e-310, 3e-310),
        (1e300, 1e300),
        (3.0, 4.0),
    ]
    xs = list(zip(a.tolist(), b.tolist(), strict=True)) + special
    got = np.array([kernel_math.py_hypot(x, y) for x, y in xs])
    want = np.array([math.hypot(x, y) for x, y in xs])
    same = (got == want) | (np.isnan(got) & np.isnan(want))
    assert same.all(), [xs[i] for i in np.flatnonzero(~same)[:5]]
    # The C library's hypot is not CPython's: without this helper the loops would diverge.
    assert (np.hypot(a, b) != want[:n]).sum() > 10


def test_quaternion_helpers_round_as_pybullet():
    rng = np.random.default_rng(3)
    quats = rng.normal(size=(20_000, 4))
    quats[:5000] /= np.linalg.norm(quats[:5000], axis=1, keepdims=True)
    quats[-200:] = [0.70710678, 0.0, 0.0, 0.70710678] + rng.normal(size=(200, 4)) * 1e-6
    mat, rpy = np.empty(9), np.empty(3)
    for q in quats:
        kernel_math.quat_matrix(q, mat)
        assert tuple(mat) == pb.getMatrixFromQuaternion(q.tolist())
        kernel_math.euler_from_quat(q, rpy)
        assert tuple(rpy) == pb.getEulerFromQuaternion(q.tolist())


def test_support_margin_is_the_reference_one():
    rng = np.random.default_rng(11)
    for trial in range(3000):
        m = int(rng.integers(1, 9))
        pts = rng.normal(size=(m, 2)) * 0.1
        if trial % 5 == 0 and m > 2:  # duplicates and collinear points
            pts[1] = pts[0]
            pts[2] = 0.5 * (pts[0] + pts[-1])
        x, y = rng.normal(size=2) * 0.1
        want = support_margin(x, y, [tuple(p) for p in pts.tolist()])
        got = kernel_math.support_margin(x, y, pts[:, 0].copy(), pts[:, 1].copy(), m)
        assert got == want or (math.isnan(got) and math.isnan(want)), (pts, x, y)


def _fields(res):
    return {k: v for k, v in res.to_dict().items() if k != "wall_time_s"}


#: A sample of the fixed gait set: a fall, a creep at 0.05 m/s, a 0.15 m/s walk that ends
#: unbalanced, and the loop's other branches (push, integral action, link damping, the
#: link servo).
SAMPLE = ["V=0.05 L=0.050 A=0.030", "V=0.05 L=0.020 A=0.060", "V=0.15 L=0.070 A=0.060"]
SAMPLE_NOTES = ["push 30 N", "K_i 200", "K_l 100", "link servo"]


@pytest.mark.slow
@pytest.mark.parametrize("label", SAMPLE + SAMPLE_NOTES)
def test_gait_set_sample_is_bit_identical(label):
    gaits = {g.label: g for g in bench_kernel.gait_set()}
    gaits.update({g.note: g for g in bench_kernel.gait_set() if g.note})
    row = bench_kernel.compare(gaits[label])
    assert row["outcome"] != "infeasible"
    assert row["diffs"] == {}, row["diffs"]
    assert row["outcome"] == row["outcome_kernel"]


def test_traces_agree_with_the_reference_loop():
    traj = standing_trajectory(0.3)
    cfg = dataclasses.replace(SimConfig(), settle_s=0.05)
    world = sim.get_world()
    ref = world.run(traj, cfg, traces=True, loop="reference")
    ker = world.run(traj, cfg, traces=True, loop="kernel")
    assert _fields(ref) == _fields(ker)
    assert set(ref.traces) == set(ker.traces)
    for key, a in ref.traces.items():
        b = ker.traces[key]
        assert a.shape == b.shape, key
        if key == "com":  # a numpy product against a plain sum: last-bit differences only
            assert np.abs(a - b).max() < 1e-15, key
        else:
            assert np.array_equal(a, b, equal_nan=True), key


def test_the_reference_loop_runs_when_the_kernel_cannot():
    """A world without a C handle runs the Python loop (and gives the same trial); the
    engine's own ground model always does; an unknown loop name is refused."""
    traj = standing_trajectory(0.5)
    world = sim.get_world()
    cfg = SimConfig()
    want = _fields(world.run(traj, cfg, loop="reference"))
    saved = world._capi
    try:
        world._capi, world._capi_error = None, "pretend"
        find_capi(world)  # remembers the failure, does not retry
        assert world._capi is None
        assert _fields(world.run(traj, cfg)) == want
    finally:
        world._capi, world._capi_error = saved, ""
    engine = dataclasses.replace(cfg, ground=dataclasses.replace(cfg.ground, model="pybullet"))
    assert not world.run(traj, engine, loop="kernel").fell
    with pytest.raises(ValueError, match="loop must be one of"):
        world.run(traj, cfg, loop="fast")


def test_warm_up_loads_the_kernel():
    assert sim.warm_up() == "kernel"


# -- every servo with every drive ----------------------------------------------------------
def _servo_drive_pairs():
    from comanwalk.physics.actuators import DRIVES, SERVOS

    return [(s, d) for s in SERVOS for d in DRIVES]


def test_the_kernel_implements_every_servo_and_drive_the_actuators_define():
    from comanwalk.physics.actuators import DRIVES, SERVOS
    from comanwalk.sim import kernel

    assert kernel.KERNEL_SERVOS == SERVOS
    assert kernel.KERNEL_DRIVES == DRIVES


@pytest.mark.slow
@pytest.mark.parametrize(("servo", "drive"), _servo_drive_pairs())
def test_every_servo_and_drive_is_bit_identical_in_both_loops(servo, drive):
    """A 0.05 m/s walk (5 cm steps) with each pair, both D-term forms on the voltage drive:
    every measure the same in the compiled and the Python loop."""
    from comanwalk import config as cfgmod
    from comanwalk.runs.trial import plan_for

    forms = ("true", "false") if drive == "voltage" else ("true",)
    for ff in forms:
        cfg = cfgmod.with_settings(
            cfgmod.Config(),
            [
                f"sim.actuators.servo={servo}",
                f"sim.actuators.drive={drive}",
                f"sim.actuators.velocity_feedforward={ff}",
            ],
        )
        traj = plan_for(0.05, 0.06, 0.05, cfg).trajectory
        world = sim.get_world()
        ref = world.run(traj, cfg.sim, loop="reference")
        ker = world.run(traj, cfg.sim, loop="kernel")
        assert _fields(ref) == _fields(ker), (servo, drive, ff)


def test_a_law_the_kernel_does_not_know_fails_loudly(monkeypatch):
    """An actuator code the compiled loop does not implement stops the trial with an error
    naming the servo and drive, never a silent fallback."""
    from comanwalk.physics.actuators import SeriesElasticActuators

    original = SeriesElasticActuators.kernel_arrays

    def unknown(self):
        arrays = original(self)
        arrays["act_par"][10] = 7.0  # a drive code beyond KERNEL_DRIVES
        return arrays

    monkeypatch.setattr(SeriesElasticActuators, "kernel_arrays", unknown)
    with pytest.raises(RuntimeError, match="implements no servo 'paper' with drive 'voltage'"):
        sim.get_world().run(standing_trajectory(0.1), SimConfig(), loop="kernel")
