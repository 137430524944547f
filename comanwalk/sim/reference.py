"""The step loop in Python: the specification that the compiled loop reproduces bit for bit.

:func:`run_reference` simulates a trial's steps through the PyBullet Python API
(``loop="reference"`` of :meth:`comanwalk.sim.world.World.run`; also the loop of the
``pybullet`` ground model and of a world without the C API). Each step runs the stages of
:func:`comanwalk.sim.kernel.run_steps`, in the same order and under the same names
(``docs/design.md`` "Step loop"):

1. :func:`read_state`: the joints and the two feet (one batched call each), and at the
   fall checks and trace samples the base and every link;
2. :func:`ground_contacts`: the corner contacts of eqs. (2)–(3)
   (:func:`comanwalk.physics.ground.corner_force`), summed into one wrench per foot
   (:func:`engine_contacts` instead reads PyBullet's own contact for the ``pybullet``
   ground);
3. :func:`apply_wrenches`: the foot wrenches and a push to the engine;
4. the actuators, :meth:`~comanwalk.physics.actuators.SeriesElasticActuators.step_link`
   (the kernel's ``step_link``), then :func:`apply_joint_torques`;
5. :func:`log_foot_loads`, :func:`planted_slide`, :func:`foothold_checks`: the feet's
   bookkeeping;
6. :func:`record_trace`: a trace sample, every ``trace_every`` steps with traces on;
7. :func:`check_fall` and :func:`balance_measures`: every ``fall_check_every`` steps;
8. :func:`step_engine`: one engine step.

Between steps :func:`run_reference` also does what :func:`comanwalk.sim.compiled.run_compiled`
does between the kernel's calls: the whole-body CoM at the walk start and the last touchdown,
the end hold's rest samples, and a probe's captures and stop.

The accumulated measures live in a :class:`comanwalk.sim.measures.StepTotals` and the corner
ground's state in a :class:`CornerContacts`; the kernel keeps the same numbers in arrays.
PyBullet's own contact is disabled for every link (:meth:`comanwalk.sim.world.World.rebuild`),
so the corner ground is the only ground of the corner model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from comanwalk.physics.ground import corner_force
from comanwalk.physics.support import support_margin
from comanwalk.robot import model
from comanwalk.sim._pybullet import pb
from comanwalk.sim.config import SimConfig
from comanwalk.sim.measures import LoopEnd, StepTotals, slide_to_end
from comanwalk.sim.schedule import RestCheck

#: The keys of a trace sample (the kernel's ``TRACE_COLUMNS`` and the reference ``q_ref``).
TRACE_KEYS = (
    "t",
    "base_pos",
    "base_rpy",
    "base_quat",
    "com",
    "cop",
    "q",
    "qm",
    "q_ref",
    "foot_fz",
    "corner_fz",
    "foot_pos",
    "tau_m",
)


@dataclass
class CornerContacts:
    """The corner ground's state and the last step's contacts (world frame, SI units).

    Attributes:
        anchors: (8,) each corner's stick point (x, y) [m], None out of contact (L's four
            corners, then R's).
        slip: (8,) each corner's total sliding distance [m].
        corner_fz: (8,) each corner's normal force [N].
        corner_xy: (8,) each corner's last (x, y) in contact [m].
        fz_feet: (2,) each foot's normal force [N] (L, R).
        cop: (Σ x f_z [N·m], Σ y f_z [N·m], Σ f_z [N]) over the loaded corners.
    """

    anchors: list = field(default_factory=lambda: [None] * 8)
    slip: list = field(default_factory=lambda: [0.0] * 8)
    corner_fz: list = field(default_factory=lambda: [0.0] * 8)
    corner_xy: list = field(default_factory=lambda: [(0.0, 0.0)] * 8)
    fz_feet: list = field(default_factory=lambda: [0.0, 0.0])
    cop: list = field(default_factory=lambda: [0.0, 0.0, 0.0])


def run_reference(
    world, cfg: SimConfig, act, traces, sched, log_fz, servo_u, qm_ref, corners, feet, non_foot,
    probe=None,
) -> LoopEnd:  # fmt: skip
    """The trial's step loop in Python, on the arguments that
    :func:`comanwalk.sim.compiled.run_compiled` takes; with ``probe``
    (:class:`comanwalk.sim.stride.Probe`) it starts from a captured state, captures states
    and stops early."""
    c, b = world.cid, world.body
    dt = cfg.timestep_s
    gcfg = cfg.ground
    engine_ground = world.plane >= 0
    n_total, k_walk, k_td = sched.n_total, sched.k_walk, sched.k_td
    q_ref, swing_code, push_at = sched.q_ref, sched.swing_code, sched.push_at
    push_forces, checks, plan_base_y = sched.push_forces, sched.checks, sched.plan_base_y
    lifts = sched.lifts
    joint_ids = world.joint_ids
    inv_inertial = pb.invertTransform(*world.base_inertial)
    rec: dict[str, list] | None = {key: [] for key in TRACE_KEYS} if traces else None
    totals = StepTotals.start(sched)
    contacts = CornerContacts()

    com_start = com_td = None
    rest = RestCheck(sched, cfg)
    fell, reason, k_fall = False, "", -1
    k = k_begin = 0
    k_stop, capture = n_total, frozenset()
    if probe is not None:  # run_probe: start from a captured state, capture, stop early
        capture = frozenset(probe.capture)
        if probe.stop is not None:
            k_stop = min(n_total, probe.stop + 1)
        if probe.start is not None:
            k_begin = probe.start.k
            world.restore(probe.start, act, contacts.anchors)
    for k in range(k_begin, k_stop):
        # Between steps (run_compiled: between the kernel's calls).
        if capture and k in capture:
            probe.states[k] = world.capture(k, act, contacts.anchors)
        if probe is not None and k == probe.stop:
            break
        if k == k_walk:
            com_start = world.com()
        if k == k_td:
            com_td = world.com()
        if rest.due(k) and rest.sample(k, world.com()):
            k -= 1  # at rest: step k is not simulated
            break
        trace_now = traces and k % cfg.trace_every == 0
        check_now = k % cfg.fall_check_every == 0
        # 1. read the state
        y, ls, base, links = read_state(c, b, joint_ids, feet, check_now or trace_now)
        # 2. ground contacts
        if engine_ground:
            wrenches = engine_contacts(world, feet, contacts, ls if traces else None)
        else:
            wrenches = ground_contacts(ls, corners, gcfg, contacts)
        # 3. foot wrenches and a push to the engine
        apply_wrenches(c, b, feet, ls, wrenches, push_at[k] if cfg.pushes else -1, push_forces)
        # 4. actuators, then their torques to the engine
        tau_s = act.step_link(y, servo_u[k], None if qm_ref is None else qm_ref[k])
        apply_joint_torques(c, b, joint_ids, tau_s)
        # 5. the feet's bookkeeping
        log_foot_loads(k, contacts.fz_feet, swing_code, log_fz, totals)
        planted_slide(k, k_walk, ls, lifts, totals)
        foothold_checks(k, ls, checks, totals)
        # 6. a trace sample
        if trace_now:
            record_trace(rec, k, dt, base, world.com(), inv_inertial, y, act, contacts,
                         q_ref[k], ls)  # fmt: skip
        # 7. the fall checks and the measures taken with them
        if check_now:
            reason, lpos, rpy, tilt = check_fall(y, base, links, non_foot, inv_inertial, cfg)
            if reason:
                fell, k_fall = True, k
                break
            balance_measures(k, lpos, rpy, tilt, plan_base_y, contacts, totals, not engine_ground)
        # 8. one engine step
        step_engine(c)
    if not fell and k_walk <= k:  # the feet still planted at the end
        last = (ls[0][4], ls[1][4])
        totals.planted_slide = slide_to_end(totals.planted_slide, totals.foot_anchor, last)
    return LoopEnd(
        k=k,
        fell=fell,
        reason=reason,
        k_fall=k_fall,
        com_start=com_start,
        com_td=com_td,
        probe_com=rest.probe_com,
        probe_k=rest.probe_k,
        rest_speed_mps=rest.speed_mps,
        at_rest=rest.at_rest,
        totals=totals,
        slip=contacts.slip,
        corner_fz=contacts.corner_fz,
        corner_xy=contacts.corner_xy,
        y=y,
        rec=rec,
    )


# -- 1. read the state -------------------------------------------------------------------
def read_state(c: int, b: int, joint_ids, feet, whole_body: bool):
    """The link state y = (q [rad], q̇ [rad/s]) (30,), the feet's link states (with
    velocities; ``pybullet.getLinkStates`` tuples), and with ``whole_body`` the base's CoM
    pose (position, quaternion) and every link's state (else None, None)."""
    js = pb.getJointStates(b, joint_ids, physicsClientId=c)
    yl = [s[0] for s in js]
    yl += [s[1] for s in js]
    ls = pb.getLinkStates(
        b, feet, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=c
    )
    if not whole_body:
        return np.array(yl), ls, None, None
    base = pb.getBasePositionAndOrientation(b, physicsClientId=c)
    links = pb.getLinkStates(b, joint_ids, computeForwardKinematics=1, physicsClientId=c)
    return np.array(yl), ls, base, links


# -- 2. ground contacts ------------------------------------------------------------------
def ground_contacts(ls, corners, gcfg, contacts: CornerContacts) -> list:
    """The corner contacts of eqs. (2)–(3) for the feet's link states ``ls``: updates
    ``contacts`` (stick points, sliding, each corner's normal force and position, each
    foot's normal force, the CoP sums); returns per foot its wrench (force [N], torque
    [N·m] about the foot's CoM, world frame) or None when there is none to apply. Written
    out per corner on purpose: a call per corner beyond ``corner_force`` costs ~10 % of a
    trial."""
    quat_mat = pb.getMatrixFromQuaternion
    anchors, slip = contacts.anchors, contacts.slip
    corner_fz, corner_xy, fz_feet, cop = (
        contacts.corner_fz, contacts.corner_xy, contacts.fz_feet, contacts.cop
    )  # fmt: skip
    cop[0] = cop[1] = cop[2] = 0.0
    wrenches = [None, None]
    for fi in (0, 1):
        st = ls[fi]
        pcx, pcy, pcz = st[0]
        lpx, lpy, lpz = st[4]
        r = quat_mat(st[5])
        vx, vy, vz = st[6]
        wx, wy, wz = st[7]
        fx_t = fy_t = fz_t = tx = ty = tz = 0.0
        for ci in range(4):
            cx, cy, cz = corners[ci]
            px = lpx + r[0] * cx + r[1] * cy + r[2] * cz
            py = lpy + r[3] * cx + r[4] * cy + r[5] * cz
            pz = lpz + r[6] * cx + r[7] * cy + r[8] * cz
            ai = 4 * fi + ci
            if pz >= 0.0:
                anchors[ai] = None
                corner_fz[ai] = 0.0
                continue
            rx, ry, rz = px - pcx, py - pcy, pz - pcz
            cvx = vx + wy * rz - wz * ry
            cvy = vy + wz * rx - wx * rz
            cvz = vz + wx * ry - wy * rx
            old = anchors[ai]
            fx, fy, fz, new = corner_force(px, py, pz, cvx, cvy, cvz, old, gcfg)
            anchors[ai] = new
            if new is not old and old is not None:  # the corner slid
                slip[ai] += math.hypot(new[0] - old[0], new[1] - old[1])
            corner_fz[ai] = fz
            corner_xy[ai] = (px, py)
            fx_t += fx
            fy_t += fy
            fz_t += fz
            tx += ry * fz - rz * fy
            ty += rz * fx - rx * fz
            tz += rx * fy - ry * fx
            cop[0] += px * fz
            cop[1] += py * fz
            cop[2] += fz
        fz_feet[fi] = fz_t
        if fz_t > 0.0 or fx_t != 0.0 or fy_t != 0.0:
            wrenches[fi] = ((fx_t, fy_t, fz_t), (tx, ty, tz))
    return wrenches


def engine_contacts(world, feet, contacts: CornerContacts, link_states) -> list:
    """The ``pybullet`` ground's counterpart of :func:`ground_contacts`: per-foot normal
    forces and the CoP sums of PyBullet's own contact, from the last step's contact points
    (no wrench to apply: the engine's contact acts by itself); with ``link_states`` (traces
    on) each point is also credited to the sole corner of its quadrant."""
    fz_feet, corner_fz, cop = contacts.fz_feet, contacts.corner_fz, contacts.cop
    cop[0] = cop[1] = cop[2] = 0.0
    fz_feet[0] = fz_feet[1] = 0.0
    for i in range(8):
        corner_fz[i] = 0.0
    for cp in pb.getContactPoints(world.body, world.plane, physicsClientId=world.cid):
        link, pos, fn = cp[3], cp[5], cp[9]
        fi = 0 if link == feet[0] else 1
        fz_feet[fi] += fn
        cop[0] += pos[0] * fn
        cop[1] += pos[1] * fn
        cop[2] += fn
        if link_states is None:
            continue
        st = link_states[fi]
        local = pb.multiplyTransforms(*pb.invertTransform(st[4], st[5]), pos, (0, 0, 0, 1))[0]
        ci = (0 if local[0] > 0.03 else 3) if local[1] > 0 else (1 if local[0] > 0.03 else 2)
        corner_fz[4 * fi + ci] += fn
    return [None, None]


# -- 3. foot wrenches and a push to the engine -------------------------------------------
def apply_wrenches(c: int, b: int, feet, ls, wrenches, push: int, push_forces) -> None:
    """Apply each foot's wrench (``wrenches``, from :func:`ground_contacts`) at the foot's
    CoM, and push ``push`` (an index into ``push_forces`` [N], or −1) at the Waist's CoM,
    world frame."""
    world = pb.WORLD_FRAME
    for fi in (0, 1):
        if wrenches[fi] is not None:
            force, torque = wrenches[fi]
            pb.applyExternalForce(b, feet[fi], force, ls[fi][0], world, physicsClientId=c)
            pb.applyExternalTorque(b, feet[fi], torque, world, physicsClientId=c)
    if push >= 0:
        bcom = pb.getBasePositionAndOrientation(b, physicsClientId=c)[0]
        pb.applyExternalForce(b, -1, push_forces[push], bcom, world, physicsClientId=c)


# -- 4. actuators: SeriesElasticActuators.step_link ----------------------------------------
def apply_joint_torques(c: int, b: int, joint_ids, tau_s: np.ndarray) -> None:
    """Apply the spring torques ``tau_s`` [N·m] to the joints (one torque command)."""
    pb.setJointMotorControlArray(
        b, joint_ids, pb.TORQUE_CONTROL, forces=tau_s.tolist(), physicsClientId=c
    )


# -- 5. the feet's bookkeeping -----------------------------------------------------------
def log_foot_loads(k: int, fz_feet, swing_code, log_fz: np.ndarray, totals: StepTotals) -> None:
    """Log the feet's normal forces ``fz_feet`` [N] at step ``k`` and, in the middle of a
    swing (``swing_code[k]`` 1: L, 2: R), raise the swing foot's largest load."""
    log_fz[k, 0] = fz_feet[0]
    log_fz[k, 1] = fz_feet[1]
    code = swing_code[k]
    if code:
        f = fz_feet[0] if code == 1 else fz_feet[1]
        if f > totals.max_swing:
            totals.max_swing = f


def planted_slide(k: int, k_walk: int, ls, lifts, totals: StepTotals) -> None:
    """The slide of the planted feet: at the walk start ``k_walk`` both feet's stances
    begin where they stand; at each lift-off (``lifts``: (step, foot)) up to step ``k`` the
    lifted foot's distance [m] from where its stance began raises ``totals.planted_slide``,
    and it is no longer planted."""
    anchor = totals.foot_anchor
    if k == k_walk and lifts:
        anchor[0], anchor[1] = ls[0][4][:2], ls[1][4][:2]
    while totals.lifts_done < len(lifts) and lifts[totals.lifts_done][0] <= k:
        fi = lifts[totals.lifts_done][1]
        a = anchor[fi]
        if a is not None:
            lp = ls[fi][4]
            totals.planted_slide = max(totals.planted_slide, math.hypot(lp[0] - a[0], lp[1] - a[1]))
            anchor[fi] = None
        totals.lifts_done += 1


def foothold_checks(k: int, ls, checks, totals: StepTotals) -> None:
    """The foothold checks (``checks``: (step, side, x, y, x_stance, y_stance) [m]) due by
    step ``k``: the landed foot's distance from its planned foothold raises
    ``totals.foot_err``, its position relative to the stance foot's against the plan's raises
    ``totals.step_err``, and its stance begins there."""
    while totals.checks_done < len(checks) and checks[totals.checks_done][0] <= k:
        _, side, x_plan, y_plan, sx_plan, sy_plan = checks[totals.checks_done]
        fi = 0 if side == "L" else 1
        lp, op = ls[fi][4], ls[1 - fi][4]
        totals.foot_err = max(totals.foot_err, math.hypot(lp[0] - x_plan, lp[1] - y_plan))
        ex = (lp[0] - op[0]) - (x_plan - sx_plan)
        ey = (lp[1] - op[1]) - (y_plan - sy_plan)
        totals.step_err = max(totals.step_err, math.hypot(ex, ey))
        totals.foot_anchor[fi] = lp[:2]
        totals.checks_done += 1


# -- 6. a trace sample -------------------------------------------------------------------
def record_trace(
    rec: dict, k: int, dt: float, base, com, inv_inertial, y, act, contacts: CornerContacts,
    q_ref_k, ls,
) -> None:  # fmt: skip
    """Append step ``k``'s sample to the trace lists ``rec`` (:data:`TRACE_KEYS`): time [s],
    the Waist's link-frame pose from its CoM pose ``base``, the whole-body CoM ``com`` [m],
    the CoP, q, q_m, the reference, the feet's and corners' normal forces, the feet's
    positions and τ_m."""
    lpos, lorn = pb.multiplyTransforms(*base, *inv_inertial)
    rec["t"].append(k * dt)
    rec["base_pos"].append(lpos)
    rec["base_rpy"].append(pb.getEulerFromQuaternion(lorn))
    rec["base_quat"].append(lorn)
    rec["com"].append(com)
    cop = contacts.cop
    fzs = cop[2]
    rec["cop"].append((cop[0] / fzs, cop[1] / fzs) if fzs > 0 else (math.nan, math.nan))
    rec["q"].append(y[:15])
    rec["qm"].append(act.qm.copy())
    rec["q_ref"].append(q_ref_k)
    rec["foot_fz"].append(tuple(contacts.fz_feet))
    rec["corner_fz"].append(tuple(contacts.corner_fz))
    rec["foot_pos"].append((ls[0][4], ls[1][4]))
    rec["tau_m"].append(act.tau_m.copy())


# -- 7. the fall checks and the measures taken with them ---------------------------------
def check_fall(y, base, links, non_foot, inv_inertial, cfg: SimConfig):
    """The fall tests on the link state ``y``, the base's CoM pose ``base`` and the link
    states ``links`` (:func:`read_state`): (reason or "", Waist position [m], Waist
    roll-pitch-yaw [rad], Waist tilt from the vertical [rad])."""
    nan3 = (math.nan,) * 3
    if not np.isfinite(y).all() or np.abs(y).max() > 1e3:
        return "numerical blow-up", nan3, nan3, math.nan
    bp, bo = base
    if not all(math.isfinite(x) for x in bp + bo):
        return "numerical blow-up", nan3, nan3, math.nan
    lpos, lorn = pb.multiplyTransforms(bp, bo, *inv_inertial)
    rpy = pb.getEulerFromQuaternion(lorn)
    rz = pb.getMatrixFromQuaternion(lorn)[8]
    tilt = math.acos(max(-1.0, min(1.0, rz)))  # the Waist z axis against the vertical
    if lpos[2] < cfg.min_pelvis_height_m:
        return f"pelvis too low ({lpos[2]:.3f} m)", lpos, rpy, tilt
    if tilt > cfg.max_trunk_tilt_rad:
        return f"trunk tilted {tilt:.2f} rad", lpos, rpy, tilt
    for j in non_foot:
        if links[j][4][2] < cfg.min_link_height_m:
            return f"{model.LINK_NAMES[j + 1]} below ground", lpos, rpy, tilt
    return "", lpos, rpy, tilt


def balance_measures(
    k: int, lpos, rpy, tilt: float, plan_base_y, contacts: CornerContacts, totals: StepTotals,
    corner_ground: bool,
) -> None:  # fmt: skip
    """The measures taken with the fall checks at step ``k``: the largest |yaw| and tilt
    [rad], the largest lateral drift of the Waist from its plan [m] and, on the corner
    ground, the smallest CoP margin to the support polygon of the loaded corners [m]."""
    totals.max_yaw = max(totals.max_yaw, abs(rpy[2]))
    totals.max_drift = max(totals.max_drift, abs(lpos[1] - plan_base_y[k]))
    totals.max_tilt = max(totals.max_tilt, tilt)
    cop = contacts.cop
    if corner_ground and cop[2] > 0.0:
        pts = [contacts.corner_xy[i] for i in range(8) if contacts.corner_fz[i] > 0.0]
        m = support_margin(cop[0] / cop[2], cop[1] / cop[2], pts)
        if m < totals.min_margin:
            totals.min_margin = m


# -- 8. one engine step ------------------------------------------------------------------
def step_engine(c: int) -> None:
    """One engine step."""
    pb.stepSimulation(physicsClientId=c)
