"""The whole state of a trial (sim/stride.py, World.run_probe): a captured state continues
its trial when restored, the map's coordinates are blind to where the robot stands and
which way it faces (flat ground), and they round-trip."""

import math

import numpy as np
import pytest
from support import short

from comanwalk import config as cfgmod
from comanwalk.runs.stride import gait_plan, section_steps
from comanwalk.runs.trial import standing_for
from comanwalk.sim.stride import FullState, Probe, heading, layout, lift, reduce
from comanwalk.sim.world import get_world

#: Two steps with the shortened trial's holds at the default 3 kHz: a stance on each foot.
CFG = cfgmod.from_dict(short({"gait": {"n_steps": 2}, "sim": {"timestep_s": 1 / 3000}}))
THETA = (0.05, 0.05)


@pytest.fixture(scope="module")
def walk():
    """The trajectory and states captured at the start of three steps of its first swing."""
    traj = gait_plan(*THETA, CFG.run.speed_mps, CFG).trajectory
    _, t0, t1 = traj.swing_intervals[0]
    n_settle = round(CFG.sim.settle_s / CFG.sim.timestep_s)
    ks = [n_settle + round(t / CFG.sim.timestep_s) for t in (t0 + 0.1, t0 + 0.2, t0 + 0.3)]
    probe = Probe(capture=frozenset(ks), stop=ks[-1])
    end = get_world().run_probe(traj, CFG.sim, probe)
    assert not end.fell and sorted(probe.states) == ks
    return traj, [probe.states[k] for k in ks]


def _lay(state):
    return layout(state, integral=False, current=True)


def test_a_restored_state_continues_its_trial(walk):
    """Restart from the first captured state: the state 0.2 s later is the captured one to
    ~1e-11 of the coordinates' natural sizes (the reset calls round at the last digits)."""
    traj, (a, _, c) = walk
    probe = Probe(capture=frozenset({c.k}), start=a, stop=c.k)
    get_world().run_probe(traj, CFG.sim, probe)
    lay = _lay(c)
    err = np.abs((reduce(probe.states[c.k], lay) - reduce(c, lay)) / lay.scales).max()
    assert err < 1e-8
    assert probe.states[c.k].contact == c.contact


def test_the_dynamics_do_not_depend_on_where_the_robot_stands_or_faces():
    """Flat ground and joint-space servos: standing, the same state moved 0.36 m and turned
    0.6 rad about the vertical moves on as the original does, in the map's coordinates.

    Not to the last digit: the engine's step has a small discontinuity, and any change to a
    state — moving the Waist up by 1e-12 m — moves a joint rate 0.3 s later by up to 3e-5
    rad/s (0.003 natural units; measured on this stand: the jump appears in one step, in
    PyBullet's joint rate, with the motors and anchors equal to 1e-13). The moved and turned
    state stays within that floor, and the floor is far below the motion's own response:
    moving the Waist up by 0.1 mm changes the state by more than a natural unit."""
    cfg = cfgmod.Config()
    traj = standing_for(0.6, cfg)
    k0, k1 = 1500, 2400
    probe = Probe(capture=frozenset({k0}), stop=k0)
    get_world().run_probe(traj, cfg.sim, probe)
    a = probe.states[k0]
    assert all(a.contact)
    lay = _lay(a)

    def after(start):
        p = Probe(capture=frozenset({k1}), start=start, stop=k1)
        get_world().run_probe(traj, cfg.sim, p)
        return reduce(p.states[k1], lay) / lay.scales

    base = after(a)
    moved = a.copy()
    moved.base_pos = moved.base_pos + [0.3, -0.2, 0.0]
    moved.anchors = tuple(None if p is None else (p[0] + 0.3, p[1] - 0.2) for p in a.anchors)
    turned = lift(reduce(moved, lay), _turn(moved, 0.6), lay)
    assert abs(heading(turned)[2] - heading(a)[2] - 0.6) < 1e-12
    assert np.abs(after(turned) - base).max() < 0.1
    raised = a.copy()
    raised.base_pos = raised.base_pos + [0.0, 0.0, 1e-4]
    assert np.abs(after(raised) - base).max() > 1.0


def _turn(state: FullState, yaw: float) -> FullState:
    """``state`` with its yaw increased by ``yaw`` (only the heading; lift does the rest)."""
    out = state.copy()
    half = yaw / 2
    qz = np.array([0.0, 0.0, math.sin(half), math.cos(half)])
    x, y, z, w = out.base_orn
    a, b, c, d = qz
    out.base_orn = np.array([
        d * x + a * w + b * z - c * y,
        d * y - a * z + b * w + c * x,
        d * z + a * y - b * x + c * w,
        d * w - a * x - b * y - c * z,
    ])  # fmt: skip
    return out


def test_coordinates_round_trip_and_refuse_another_contact_set(walk):
    _, (a, b, _) = walk
    lay = _lay(a)
    z = reduce(a, lay)
    assert lay.size == len(z) == 9 + 60 + 15 + 2 * sum(a.contact)
    back = lift(z, a, lay)
    assert np.allclose(back.base_pos, a.base_pos, atol=1e-15)
    assert np.allclose(back.base_orn, a.base_orn, atol=1e-14)
    assert np.abs(reduce(back, lay) - z).max() < 1e-13
    assert FullState.from_dict(a.to_dict()).to_dict() == a.to_dict()
    if b.contact != a.contact:
        with pytest.raises(ValueError, match="contact set"):
            reduce(b, lay)
    traj = walk[0]
    with pytest.raises(ValueError, match="not after the start"):
        get_world().run_probe(traj, CFG.sim, Probe(start=b, stop=b.k))


def test_sections_are_one_a_stride_at_the_phase_asked():
    cfg = cfgmod.with_overrides(CFG, {"gait": {"n_steps": 6}})
    traj = gait_plan(*THETA, cfg.run.speed_mps, cfg).trajectory
    mid = section_steps(traj, cfg, "mid-stance")
    td = section_steps(traj, cfg, "touchdown")
    period = 2 * THETA[0] / cfg.run.speed_mps / cfg.sim.timestep_s  # one stride [steps]
    assert len(mid) == 3 and len(td) == 3
    assert all(abs(d - period) <= 1 for d in np.diff(mid))
    assert all(abs(d - period) <= 1 for d in np.diff(td))
    with pytest.raises(ValueError, match="section must be one of"):
        section_steps(traj, cfg, "apex")


def test_the_compiled_probe_captures_the_reference_loops_states_bit_for_bit(walk):
    """run_probe in the compiled loop (the default) and in the reference loop: the same
    captured states, from the trial's start and from a restored state."""
    traj, (a, b, c) = walk
    got = {}
    for loop in ("kernel", "reference"):
        p = Probe(capture=frozenset({a.k, c.k}), stop=c.k)
        get_world().run_probe(traj, CFG.sim, p, loop=loop)
        q = Probe(capture=frozenset({c.k}), start=b, stop=c.k)
        get_world().run_probe(traj, CFG.sim, q, loop=loop)
        got[loop] = [p.states[a.k].to_dict(), p.states[c.k].to_dict(), q.states[c.k].to_dict()]
    assert got["kernel"] == got["reference"]
    assert got["kernel"][0] == a.to_dict()  # the fixture's (default loop) capture
