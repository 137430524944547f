"""Every stage of the compiled step loop (comanwalk.sim.kernel) computes what its stage of the
reference loop (comanwalk.sim.reference, and SeriesElasticActuators.step_link's parts)
computes, bit for bit: each pair gets the same inputs and its outputs are compared with ==.
The inputs are drawn so that every branch of a stage is taken (contact and none, stick and
slip, saturated and free motors, each fall), and each test checks that they were."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from comanwalk.exact import weighted_mean_rows
from comanwalk.gait.planner import standing_trajectory
from comanwalk.physics.actuators import ActuatorConfig, SeriesElasticActuators
from comanwalk.physics.ground import GroundConfig, corner_force
from comanwalk.robot import model
from comanwalk.sim import capi, compiled, kernel, reference
from comanwalk.sim import world as sim
from comanwalk.sim._pybullet import pb
from comanwalk.sim.config import SimConfig
from comanwalk.sim.measures import StepTotals
from comanwalk.sim.stride import Probe

N = model.N_JOINTS
FEET = [model.FOOT_LINK_INDEX["L"], model.FOOT_LINK_INDEX["R"]]
NON_FOOT = [j for j in range(N) if j not in FEET]
CORNERS = [(float(x), float(y), -SimConfig.sole_height_m) for x, y, _ in model.SOLE_CORNERS_M]


def _unit_quat(rng, spread: float) -> tuple[float, ...]:
    """A unit quaternion (x, y, z, w) within about ``spread`` [rad] of the identity."""
    q = np.append(rng.normal(scale=spread / 2, size=3), 1.0)
    return tuple((q / math.sqrt(sum(float(v) * float(v) for v in q))).tolist())


def _link_state(com, pos, orn, vel=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0)) -> tuple:
    """A ``pybullet.getLinkStates`` entry: CoM position [0], link frame [4], [5], velocities
    [6], [7]."""
    z3, z4 = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
    return (tuple(com), z4, z3, z4, tuple(pos), tuple(orn), tuple(vel), tuple(omega))


def _link_buf(states) -> np.ndarray:
    """The same link states as the kernel reads them (``struct b3LinkState``)."""
    buf = np.full((len(states), capi.LINK_STATE_DOUBLES), np.nan)
    for i, st in enumerate(states):
        buf[i, capi.LS_COM_POS : capi.LS_COM_POS + 3] = st[0]
        buf[i, capi.LS_LINK_POS : capi.LS_LINK_POS + 3] = st[4]
        buf[i, capi.LS_LINK_ORN : capi.LS_LINK_ORN + 4] = st[5]
        buf[i, capi.LS_LIN_VEL : capi.LS_LIN_VEL + 3] = st[6]
        buf[i, capi.LS_ANG_VEL : capi.LS_ANG_VEL + 3] = st[7]
    return buf


def _same(a, b) -> bool:
    """Equal, NaN equal to NaN (an unloaded CoP)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))


# -- the world's stages: read the state, apply wrenches and torques, step -----------------
@pytest.fixture(scope="module")
def walking():
    """A world with C handle and a state in the middle of a 0.05 m/s walk (feet loaded and
    moving), captured by the reference loop."""
    from comanwalk import config as cfgmod
    from comanwalk.runs.trial import plan_for

    cfg = cfgmod.Config().sim
    traj = plan_for(0.05, 0.06, 0.05, cfgmod.Config()).trajectory
    world = sim.get_world()
    compiled.find_capi(world)
    assert world._capi is not None, world._capi_error
    probe = Probe(capture=frozenset({5003}), stop=5003)
    assert not world.run_probe(traj, cfg, probe, loop="reference").fell
    return world, cfg, probe.states[5003]


def _restore(world, cfg, state):
    world.rebuild(cfg.timestep_s, cfg.ground)
    act = SeriesElasticActuators(cfg.actuators, cfg.timestep_s)
    world.restore(state, act, [None] * 8)


def _kernel_read(world, whole_body: bool):
    handle, (ok_state, _), q_index, u_index = world._capi
    ptrs = np.zeros(4, dtype=np.int64)
    qbuf, ubuf, y = np.empty(7 + N), np.empty(6 + N), np.empty(2 * N)
    foot_buf = np.full((2, capi.LINK_STATE_DOUBLES), np.nan)
    link_buf = np.full((N, capi.LINK_STATE_DOUBLES), np.nan)
    feet = np.array(FEET, dtype=np.int64)
    ok = kernel.read_state(
        handle, world.body, ok_state, q_index, u_index, feet, whole_body, ptrs, qbuf, ubuf, y,
        foot_buf, link_buf,
    )  # fmt: skip
    assert ok
    return y, qbuf, foot_buf, link_buf


def _assert_same_state(ref, ker):
    """The reference read_state's answer against the kernel's buffers, field by field."""
    y, ls, base, links = ref
    ky, qbuf, foot_buf, link_buf = ker
    assert np.array_equal(y, ky)
    for fi in range(2):
        assert tuple(foot_buf[fi, capi.LS_COM_POS : capi.LS_COM_POS + 3]) == ls[fi][0]
        assert tuple(foot_buf[fi, capi.LS_LINK_POS : capi.LS_LINK_POS + 3]) == ls[fi][4]
        assert tuple(foot_buf[fi, capi.LS_LINK_ORN : capi.LS_LINK_ORN + 4]) == ls[fi][5]
        assert tuple(foot_buf[fi, capi.LS_LIN_VEL : capi.LS_LIN_VEL + 3]) == ls[fi][6]
        assert tuple(foot_buf[fi, capi.LS_ANG_VEL : capi.LS_ANG_VEL + 3]) == ls[fi][7]
    if base is not None:
        assert (tuple(qbuf[0:3]), tuple(qbuf[3:7])) == base
        for j in range(N):
            assert tuple(link_buf[j, capi.LS_COM_POS : capi.LS_COM_POS + 3]) == links[j][0]
            assert tuple(link_buf[j, capi.LS_LINK_POS : capi.LS_LINK_POS + 3]) == links[j][4]


def test_read_state(walking):
    world, cfg, state = walking
    _restore(world, cfg, state)
    for whole_body in (False, True):
        ref = reference.read_state(world.cid, world.body, world.joint_ids, FEET, whole_body)
        assert (ref[2] is None) == (not whole_body)
        _assert_same_state(ref, _kernel_read(world, whole_body))
    assert np.abs(ref[0][N:]).max() > 0.01  # the joints move: the velocities are compared


def test_apply_wrenches_apply_joint_torques_and_step_engine(walking):
    """The same wrenches, push and joint torques sent by each loop's stages, then one
    engine step each from the same state: the same state after it."""
    world, cfg, state = walking
    rng = np.random.default_rng(5)
    wrenches = [
        ((10.0, -4.0, 150.0), (0.5, -1.0, 0.2)),
        ((-3.0, 2.0, 90.0), (-0.3, 0.8, -0.1)),
    ]
    push_forces = [(0.0, 0.0, 0.0), (30.0, -10.0, 5.0)]
    tau_s = rng.normal(scale=20.0, size=N)
    after = {}
    for loop in ("reference", "kernel"):
        _restore(world, cfg, state)
        for push in (-1, 1):
            if loop == "reference":
                c, b = world.cid, world.body
                ls = reference.read_state(c, b, world.joint_ids, FEET, False)[1]
                reference.apply_wrenches(c, b, FEET, ls, wrenches, push, push_forces)
                reference.apply_joint_torques(c, b, world.joint_ids, tau_s)
                reference.step_engine(c)
            else:
                handle, (_, ok_step), _, u_index = world._capi
                _, qbuf, foot_buf, _ = _kernel_read(world, False)
                wrench = np.array([w[0] + w[1] for w in wrenches])
                kernel.apply_wrenches(
                    handle, world.body, np.array(FEET, dtype=np.int64), foot_buf, wrench,
                    np.ones(2, dtype=np.bool_), push, np.array(push_forces), qbuf,
                    np.empty(3), np.empty(3), np.empty(3),
                )  # fmt: skip
                kernel.apply_joint_torques(handle, world.body, u_index, tau_s)
                assert kernel.step_engine(handle, ok_step)
        after[loop] = reference.read_state(world.cid, world.body, world.joint_ids, FEET, True)
    _restore(world, cfg, state)
    unforced = reference.read_state(world.cid, world.body, world.joint_ids, FEET, True)
    assert not np.array_equal(after["reference"][0], unforced[0])  # the steps moved it
    ref, ker = after["reference"], after["kernel"]
    assert np.array_equal(ref[0], ker[0])
    assert ref[1] == ker[1] and ref[2] == ker[2] and ref[3] == ker[3]


# -- ground contacts ---------------------------------------------------------------------
GROUND = GroundConfig()


def test_corner_force():
    rng = np.random.default_rng(2)
    kinds = {"new": 0, "stick": 0, "slide": 0}
    ground = compiled.ground_array(GROUND)
    for _ in range(20_000):
        px, py = rng.normal(scale=0.1, size=2)
        pz = -abs(rng.normal(scale=2e-3))
        vx, vy, vz = rng.normal(scale=0.05, size=3)
        old = None if rng.random() < 0.2 else (px + rng.normal(scale=1e-3), py)
        fx, fy, fz, new = corner_force(px, py, pz, vx, vy, vz, old, GROUND)
        ax, ay = old if old is not None else (0.0, 0.0)
        kfx, kfy, kfz, kax, kay, moved = kernel.corner_force(
            px, py, pz, vx, vy, vz, old is not None, ax, ay, ground
        )
        assert (fx, fy, fz) == (kfx, kfy, kfz)
        assert new == (kax, kay)
        assert moved == (new is not old)
        kinds["new" if old is None else "slide" if moved else "stick"] += 1
    assert min(kinds.values()) > 1000, kinds


def _feet_states(rng, t: int) -> list:
    """Two feet near the ground at step ``t`` of a drawn sequence (the soles 0.09 m below
    the link frames): tilted, penetrating by a few mm at some corners, sliding at some."""
    out = []
    for fi in range(2):
        pos = (0.1 * fi + 1e-3 * t, 0.07 - 0.14 * fi, 0.09 + rng.normal(scale=2e-3))
        orn = _unit_quat(rng, 0.03)
        com = (pos[0] + 0.01, pos[1], pos[2] - 0.05)
        vel = tuple(rng.normal(scale=0.03, size=3).tolist())
        omega = tuple(rng.normal(scale=0.3, size=3).tolist())
        out.append(_link_state(com, pos, orn, vel, omega))
    return out


def test_ground_contacts():
    rng = np.random.default_rng(8)
    contacts = reference.CornerContacts()
    anchors, anchored = np.zeros((8, 2)), np.zeros(8, dtype=np.bool_)
    slip, corner_fz, corner_xy = np.zeros(8), np.zeros(8), np.zeros((8, 2))
    fz_feet, wrench, has_wrench = np.zeros(2), np.zeros((2, 6)), np.zeros(2, dtype=np.bool_)
    cop, rot = np.zeros(3), np.empty(9)
    seen = {"out": 0, "in": 0, "unloaded foot": 0}
    for t in range(400):
        ls = _feet_states(rng, t)
        wrenches = reference.ground_contacts(ls, CORNERS, GROUND, contacts)
        kernel.ground_contacts(
            _link_buf(ls), np.array(CORNERS), compiled.ground_array(GROUND), anchors, anchored,
            slip, corner_fz, corner_xy, fz_feet, wrench, has_wrench, cop, rot,
        )  # fmt: skip
        for i, a in enumerate(contacts.anchors):
            assert (a is not None) == anchored[i]
            if a is not None:
                assert a == tuple(anchors[i])
        assert contacts.slip == slip.tolist()
        assert contacts.corner_fz == corner_fz.tolist()
        assert contacts.corner_xy == [tuple(p) for p in corner_xy.tolist()]
        assert contacts.fz_feet == fz_feet.tolist() and contacts.cop == cop.tolist()
        for fi in range(2):
            assert (wrenches[fi] is not None) == has_wrench[fi]
            if wrenches[fi] is not None:
                assert wrenches[fi][0] + wrenches[fi][1] == tuple(wrench[fi])
            else:
                seen["unloaded foot"] += 1
        seen["in"] += int(anchored.sum())
        seen["out"] += int((~anchored).sum())
    assert min(seen.values()) > 20 and (slip > 0).sum() >= 4, (seen, slip)


# -- actuators ---------------------------------------------------------------------------
_LAWS = [
    {"servo": "paper"},
    {"servo": "paper", "drive": "torque", "ki_nm_per_rad_s": 500.0},
    {"servo": "paper", "link_damping_nms_per_rad": 80.0, "ki_nm_per_rad_s": 200.0},
    {"servo": "compensated", "ki_nm_per_rad_s": 300.0},
    {"servo": "link"},
    {"servo": "link", "drive": "torque", "ki_nm_per_rad_s": 400.0},
    {"servo": "link", "link_damping_nms_per_rad": 50.0, "ki_nm_per_rad_s": 100.0},
]


def _actuator_pair(law: dict, rng, steps: int):
    """Two actuators of one law in the same drawn state (motors, integrals, currents)."""
    cfg = ActuatorConfig(**law)
    pair = []
    for _ in range(2):
        act = SeriesElasticActuators(cfg, SimConfig.timestep_s)
        act.reset(np.zeros(N), log_steps=steps)
        pair.append(act)
    s = rng.normal(scale=0.2, size=2 * N)
    integral = rng.normal(scale=1e-3, size=N)
    current = rng.normal(scale=5.0, size=N)
    for act in pair:
        act.s, act.integral, act.current = s.copy(), integral.copy(), current.copy()
    return pair


def _inputs(rng, steps: int):
    """Link states, servo inputs (large enough to saturate some motors) and integral
    references for ``steps`` steps."""
    y = rng.normal(scale=0.2, size=(steps, 2 * N))
    u = rng.normal(scale=60.0, size=(steps, N)) * rng.choice([1.0, 30.0], size=(steps, N))
    qm_ref = rng.normal(scale=0.2, size=(steps, N))
    return y, u, qm_ref


@pytest.mark.parametrize("law", _LAWS, ids=lambda law: "-".join(map(str, law.values())))
def test_actuator_parts(law):
    """servo_torque, drive_torque, spring_torque, advance_motors and log_step, each on the
    same inputs in both loops."""
    rng = np.random.default_rng(13)
    steps = 50
    ref, ker = _actuator_pair(law, rng, steps)
    arr = ker.kernel_arrays()
    y_all, u_all, qm_ref = _inputs(rng, steps)
    dt = SimConfig.timestep_s
    saturated = 0
    for k in range(steps):
        y, u = y_all[k], u_all[k]
        demand = ref.servo_torque(y, u, qm_ref[k])
        kdemand = np.empty(N)
        kernel.servo_torque(
            y, u, qm_ref, k, arr["act_par"], arr["kl"], arr["link_par"], arr["link_joints"],
            dt, arr["s"], arr["integral"], kdemand,
        )  # fmt: skip
        assert np.array_equal(demand, kdemand) and np.array_equal(ref.integral, arr["integral"])
        tau = ref.drive_torque(demand)
        kernel.drive_torque(arr["act_par"], arr["drive_par"], arr["s"], arr["current"], kdemand)
        assert np.array_equal(tau, kdemand) and np.array_equal(ref.current, arr["current"])
        saturated += int((np.abs(tau) >= ref.limit).sum())
        tau_s = ref.spring_torque(y)
        ktau_s = np.empty(N)
        kernel.spring_torque(y, arr["s"], arr["k_s"], arr["b_s"], ktau_s)
        assert np.array_equal(tau_s, ktau_s)
        ref.advance_motors(tau, tau_s)
        kernel.advance_motors(arr["act_par"], kdemand, ktau_s, arr["s"])
        assert np.array_equal(ref.s, arr["s"])
        ref.log_step(tau)
        kernel.log_step(k, kdemand, arr["s"], arr["log_tau"], arr["log_dqm"])
    assert np.array_equal(ref.log_tau, arr["log_tau"])
    assert np.array_equal(ref.log_dqm, arr["log_dqm"])
    assert 0 < saturated < steps * N  # both branches of the saturation


@pytest.mark.parametrize("law", _LAWS, ids=lambda law: "-".join(map(str, law.values())))
def test_step_link(law):
    """The whole actuators' stage over a sequence of steps, with and without an integral
    reference: spring torques, motors, integrals, currents and the energy log."""
    for with_ref in (True, False):
        rng = np.random.default_rng(17)
        steps = 60
        ref, ker = _actuator_pair(law, rng, steps)
        arr = ker.kernel_arrays()
        y_all, u_all, qm_ref = _inputs(rng, steps)
        kref = qm_ref if with_ref else np.zeros((0, N))
        tau, tau_s = np.empty(N), np.empty(N)
        for k in range(steps):
            want = ref.step_link(y_all[k], u_all[k], qm_ref[k] if with_ref else None)
            kernel.step_link(
                k, y_all[k], u_all, kref, arr["act_par"], arr["drive_par"], arr["kl"],
                arr["link_par"], arr["link_joints"], arr["k_s"], arr["b_s"],
                SimConfig.timestep_s, arr["s"], arr["integral"], arr["current"], tau, tau_s,
                arr["log_tau"], arr["log_dqm"],
            )  # fmt: skip
            assert np.array_equal(want, tau_s)
            assert np.array_equal(ref.tau_m, tau)
            assert np.array_equal(ref.s, arr["s"])
            assert np.array_equal(ref.integral, arr["integral"])
            assert np.array_equal(ref.current, arr["current"])
        assert np.array_equal(ref.log_tau, arr["log_tau"])
        assert np.array_equal(ref.log_dqm, arr["log_dqm"])
        ker.record_steps(steps)
        assert ker.steps_done == ref.steps_done and np.array_equal(ker.tau_m, ref.tau_m)
        assert ker.energy() == ref.energy()


# -- the feet's bookkeeping --------------------------------------------------------------
def test_feet_bookkeeping():
    """log_foot_loads, planted_slide and foothold_checks over a drawn walk of 600 steps:
    the same StepTotals as the kernel's accumulators after every step."""
    rng = np.random.default_rng(21)
    steps, k_walk = 600, 40
    swing_code = rng.choice([0, 1, 2], size=steps).astype(np.int32)
    lifts = sorted((int(s), int(rng.integers(2))) for s in rng.choice(steps, 30, replace=False))
    lifts = [(s, f) for s, f in lifts if s >= k_walk - 5]
    checks = []
    for s in sorted(rng.choice(steps, 25, replace=False)):
        x, y, sx, sy = rng.normal(scale=0.1, size=4).tolist()
        checks.append((int(s), "L" if rng.random() < 0.5 else "R", x, y, sx, sy))
    sched = SimpleNamespace(windows=[(0, 0, 1)], checks=checks, lifts=lifts)
    totals = StepTotals.start(sched)
    args = {
        "acc": np.zeros(kernel.N_ACC),
        "iacc": np.zeros(kernel.N_IACC, dtype=np.int64),
        "foot_anchor": np.zeros((2, 2)),
        "foot_anchored": np.zeros(2, dtype=np.bool_),
    }
    acc, iacc = args["acc"], args["iacc"]
    acc[kernel.A_MAX_SWING] = totals.max_swing
    acc[kernel.A_FOOT_ERR] = totals.foot_err
    acc[kernel.A_STEP_ERR] = totals.step_err
    acc[kernel.A_SLIDE] = totals.planted_slide
    acc[kernel.A_MIN_MARGIN] = totals.min_margin
    log_ref, log_ker = np.zeros((steps, 2)), np.zeros((steps, 2))
    cs = np.array([c[0] for c in checks], dtype=np.int64)
    cf = np.array([0 if c[1] == "L" else 1 for c in checks], dtype=np.int64)
    cx, cy, csx, csy = (np.array([c[i] for c in checks]) for i in range(2, 6))
    ls_, lf = (np.array([e[i] for e in lifts], dtype=np.int64) for i in range(2))
    for k in range(steps):
        ls = [
            _link_state((0, 0, 0), tuple(rng.normal(scale=0.1, size=3).tolist()), (0, 0, 0, 1))
            for _ in range(2)
        ]
        fz_feet = [max(0.0, float(v)) for v in rng.normal(scale=100.0, size=2)]
        foot_buf = _link_buf(ls)
        reference.log_foot_loads(k, fz_feet, swing_code, log_ref, totals)
        reference.planted_slide(k, k_walk, ls, lifts, totals)
        reference.foothold_checks(k, ls, checks, totals)
        kernel.log_foot_loads(k, np.array(fz_feet), swing_code, log_ker, acc)
        kernel.planted_slide(
            k, k_walk, foot_buf, ls_, lf, args["foot_anchor"], args["foot_anchored"], acc, iacc
        )
        kernel.foothold_checks(
            k, foot_buf, cs, cf, cx, cy, csx, csy, args["foot_anchor"], args["foot_anchored"],
            acc, iacc,
        )  # fmt: skip
        assert compiled.totals_of(args) == totals, k
    assert np.array_equal(log_ref, log_ker)
    assert totals.checks_done == len(checks) and totals.lifts_done == len(lifts)
    assert totals.max_swing > 0 and totals.foot_err > 0 and totals.step_err > 0
    assert totals.planted_slide > 0


# -- a trace sample ----------------------------------------------------------------------
def test_record_trace():
    """The same sample from the same state; the reference's CoM is the World.com formula on
    the link CoMs that the kernel's sample sums."""
    rng = np.random.default_rng(4)
    masses = np.array([lk.mass_kg for lk in model.links(False)])
    inv_inertial = pb.invertTransform(*((0.01, 0.0, 0.02), _unit_quat(rng, 0.1)))
    act = SeriesElasticActuators(ActuatorConfig(), SimConfig.timestep_s)
    for r, loaded in enumerate((True, False)):
        base = (tuple(rng.normal(scale=0.3, size=3).tolist()), _unit_quat(rng, 0.2))
        links = [
            _link_state(rng.normal(scale=0.3, size=3), rng.normal(size=3), (0, 0, 0, 1))
            for _ in range(N)
        ]
        ls = [links[f] for f in FEET]
        y = rng.normal(size=2 * N)
        act.s, act.tau_m = rng.normal(size=2 * N), rng.normal(size=N)
        contacts = reference.CornerContacts(
            corner_fz=rng.normal(size=8).tolist(),
            fz_feet=rng.normal(size=2).tolist(),
            cop=[0.3, -0.2, 50.0 if loaded else 0.0],
        )
        com = weighted_mean_rows(masses, np.array([base[0]] + [st[0] for st in links]))
        rec = {key: [] for key in reference.TRACE_KEYS}
        reference.record_trace(rec, 7, 2.5e-4, base, com, inv_inertial, y, act, contacts,
                               np.zeros(N), ls)  # fmt: skip
        trace = np.full((2, kernel.N_TRACE), -1.0)
        iacc = np.zeros(kernel.N_IACC, dtype=np.int64)
        iacc[kernel.IA_TRACE] = r
        qbuf = np.array(base[0] + base[1] + (0.0,) * N)
        kernel.record_trace(
            7, 2.5e-4, qbuf, np.array(inv_inertial[0]), np.array(inv_inertial[1]), masses,
            _link_buf(links), y, act.s, act.tau_m, np.array(contacts.fz_feet),
            np.array(contacts.corner_fz), np.array(contacts.cop), _link_buf(ls), np.empty(3),
            np.empty(4), np.empty(3), trace, iacc,
        )  # fmt: skip
        assert iacc[kernel.IA_TRACE] == r + 1
        for key, (a, b) in kernel.TRACE_COLUMNS.items():
            assert _same(np.ravel(rec[key][0]), trace[r, a:b]), key
        assert math.isnan(trace[r, 14]) == (not loaded)


# -- the fall checks and the measures taken with them ------------------------------------
def _fall_case(rng, kind: str):
    """(y, base pose, link states) upright, or falling as ``kind`` says."""
    cfg = SimConfig()
    y = rng.normal(scale=0.3, size=2 * N)
    z = 0.6 if kind != "pelvis" else cfg.min_pelvis_height_m - 0.1
    orn = _unit_quat(rng, 0.1) if kind != "tilt" else _unit_quat(rng, 3.0 * cfg.max_trunk_tilt_rad)
    links = [_link_state((0, 0, 0.3), (0.0, 0.0, 0.3), (0, 0, 0, 1)) for _ in range(N)]
    if kind == "link":
        j = NON_FOOT[int(rng.integers(len(NON_FOOT)))]
        links[j] = _link_state((0, 0, 0), (0.1, 0.0, cfg.min_link_height_m - 0.01), (0, 0, 0, 1))
    if kind == "nan":
        y[int(rng.integers(2 * N))] = math.nan
    if kind == "big":
        y[int(rng.integers(2 * N))] = 2e3
    base = ((0.1, 0.0, z), orn)
    if kind == "nan base":
        base = ((0.1, math.nan, z), orn)
    return y, base, links


def test_check_fall():
    rng = np.random.default_rng(9)
    cfg = SimConfig()
    inv_inertial = pb.invertTransform((0.01, 0.0, 0.02), _unit_quat(rng, 0.05))
    falls = np.array([cfg.min_pelvis_height_m, cfg.max_trunk_tilt_rad, cfg.min_link_height_m])
    seen = set()
    for kind in ("none", "pelvis", "tilt", "link", "nan", "big", "nan base") * 30:
        y, base, links = _fall_case(rng, kind)
        reason, lpos, rpy, tilt = reference.check_fall(y, base, links, NON_FOOT, inv_inertial, cfg)
        acc, iacc = np.zeros(kernel.N_ACC), np.zeros(kernel.N_IACC, dtype=np.int64)
        klpos, klorn, krpy = np.empty(3), np.empty(4), np.empty(3)
        code = kernel.check_fall(
            y, np.array(base[0] + base[1]), _link_buf(links), np.array(NON_FOOT, dtype=np.int64),
            np.array(inv_inertial[0]), np.array(inv_inertial[1]), falls, klpos, klorn, krpy,
            acc, iacc,
        )  # fmt: skip
        value, link = float(acc[kernel.A_FALL_VALUE]), int(iacc[kernel.IA_FALL_LINK])
        assert compiled.fall_reason(code, value, link) == reason, kind
        if code != kernel.FALL_BLOWUP:
            assert (tuple(klpos), tuple(krpy)) == (lpos, rpy)
            assert value == (lpos[2] if code == kernel.FALL_PELVIS else tilt)
        seen.add(code)
    assert seen == {0, 1, 2, 3, 4}


def test_balance_measures():
    rng = np.random.default_rng(12)
    sched = SimpleNamespace(windows=[], checks=[], lifts=[])
    totals = StepTotals.start(sched)
    acc = np.zeros(kernel.N_ACC)
    acc[kernel.A_MIN_MARGIN] = totals.min_margin
    plan_base_y = rng.normal(scale=0.05, size=100)
    margins = 0
    for k in range(100):
        corner_fz = np.where(rng.random(8) < 0.6, np.abs(rng.normal(scale=80.0, size=8)), 0.0)
        corner_xy = rng.normal(scale=0.1, size=(8, 2))
        loaded = corner_fz > 0
        cop = [float((corner_xy[loaded, 0] * corner_fz[loaded]).sum()),
               float((corner_xy[loaded, 1] * corner_fz[loaded]).sum()),
               float(corner_fz.sum())]  # fmt: skip
        contacts = reference.CornerContacts(
            corner_fz=corner_fz.tolist(), corner_xy=[tuple(p) for p in corner_xy.tolist()], cop=cop
        )
        lpos = tuple(rng.normal(scale=0.1, size=3).tolist())
        rpy = tuple(rng.normal(scale=0.2, size=3).tolist())
        tilt = float(abs(rng.normal(scale=0.2)))
        reference.balance_measures(k, lpos, rpy, tilt, plan_base_y, contacts, totals, True)
        kernel.balance_measures(
            k, np.array(lpos), np.array(rpy), tilt, plan_base_y, np.array(cop), corner_fz,
            corner_xy, np.empty(8), np.empty(8), acc,
        )  # fmt: skip
        margins += cop[2] > 0
        assert (acc[kernel.A_MAX_YAW], acc[kernel.A_MAX_DRIFT], acc[kernel.A_MAX_TILT]) == (
            totals.max_yaw, totals.max_drift, totals.max_tilt
        )  # fmt: skip
        assert acc[kernel.A_MIN_MARGIN] == totals.min_margin
    assert 0 < margins < 100 and math.isfinite(totals.min_margin)


def test_a_trial_takes_the_actuators_arrays_from_their_public_api():
    """The compiled loop's actuator arrays are kernel_arrays(), the energy log the
    actuators' own: after a kernel trial the log, the step count, τ_m and the motors are
    what a reference trial leaves."""
    traj = standing_trajectory(0.2)
    cfg = dataclasses.replace(SimConfig(), settle_s=0.02)
    world = sim.get_world()
    compiled.find_capi(world)
    acts = {}
    for run in (reference.run_reference, compiled.run_compiled):
        sched, act, log_fz, servo_u, qm_ref, corners, feet, non_foot = world._setup(traj, cfg)
        run(world, cfg, act, False, sched, log_fz, servo_u, qm_ref, corners, feet, non_foot)
        acts[run] = act
    ref, ker = acts[reference.run_reference], acts[compiled.run_compiled]
    assert ker.steps_done == ref.steps_done > 0
    assert np.array_equal(ker.log_tau, ref.log_tau) and np.array_equal(ker.log_dqm, ref.log_dqm)
    assert np.array_equal(ker.tau_m, ref.tau_m) and np.array_equal(ker.s, ref.s)
