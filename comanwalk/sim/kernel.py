"""The compiled trial loop: everything between two engine steps in one numba function.

:meth:`comanwalk.sim.world.World.run` simulates a trial as a sequence of physics steps.
:func:`run_steps` runs them in the stages of the reference loop (:mod:`comanwalk.sim.reference`),
in the same order and under the same names (``docs/design.md`` "Step loop"):

1. :func:`read_state`: **one** actual-state request to PyBullet's server (joint positions
   and velocities, the two feet's poses and velocities, and at the fall checks and trace
   samples every link's pose);
2. :func:`ground_contacts`: the 8 sole-corner contacts of eqs. (2)–(3) with their
   stick-slip anchors (:func:`corner_force`), summed into one force and one torque per foot
   (:mod:`comanwalk.physics.ground`);
3. :func:`apply_wrenches`: the foot wrenches and a push to the engine;
4. :func:`step_link`: the actuators of eq. (1) (:mod:`comanwalk.physics.actuators`): the
   servo's demand, the drive, the spring torques, the motors' state, the energy log;
5. :func:`apply_joint_torques`: the 15 spring torques as **one** command;
6. :func:`log_foot_loads`, :func:`planted_slide`, :func:`foothold_checks`: the feet's
   bookkeeping (swing-foot load, the slide of the planted feet, foothold and step errors);
7. :func:`record_trace`: a trace sample, every ``trace_every`` steps with traces on;
8. :func:`check_fall` and :func:`balance_measures`: every ``fall_check_every`` steps, the
   fall tests and the measures taken with them (yaw, drift, tilt, centre-of-pressure
   margin);
9. :func:`step_engine`: one engine step.

The stages are ``inline="always"`` functions: numba compiles them into :func:`run_steps`
(as one function, which it was before they had names), and each can also be called from
Python with the same arrays, which is how ``tests/sim/test_stages.py`` checks every stage
against its reference stage bit for bit.

The engine calls go straight to PyBullet's C API (:mod:`comanwalk.sim.capi`); the Python
API issues the same commands with the same numbers, so the engine computes the same motion.

**Same arithmetic as the Python loop.** The reference loop is the specification; this
kernel repeats its floating-point operations in the same order, so a trial gives
bit-identical results (tested on a gait set in ``tests/sim/test_kernel.py``). Three details
make that hold:

* the actuator update of :class:`comanwalk.physics.actuators.SeriesElasticActuators` is
  written elementwise there in this kernel's order of operations (no BLAS product, whose
  rounding would follow the CPU: :mod:`comanwalk.exact`);
* ``math.hypot`` in CPython is not the C library's ``hypot`` (it differs in the last bit in
  about 0.2 % of cases), so :func:`py_hypot` is CPython's algorithm (``vector_norm`` of
  ``Modules/mathmodule.c``, the 3.10–3.11 form with Veltkamp splitting, and the 3.12+ form
  with an exact product);
* quaternion → matrix and → roll-pitch-yaw are PyBullet's own formulas (``pybullet.c``),
  and link-frame poses come from PyBullet's own ``b3MultiplyTransforms``.

Energy and the whole-body CoM at the walk start and end stay in Python (numpy), in
:meth:`comanwalk.sim.world.World.run`, as before.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from comanwalk import _numba_cache
from comanwalk.exact import check_numba
from comanwalk.sim import capi
from comanwalk.sim.kernel_math import euler_from_quat, py_hypot, quat_matrix, support_margin

check_numba()
_numba_cache.install()

_memcpy = types.ExternalFunction("memcpy", types.int64(types.int64, types.int64, types.int64))

#: How the stages are compiled: into :func:`run_steps` (``inline="always"``), and on their
#: own when a test calls one from Python.
stage = njit(cache=True, nogil=True, inline="always")


# Fall codes returned in ``iacc[IA_FALL]``.
FALL_NONE, FALL_BLOWUP, FALL_PELVIS, FALL_TILT, FALL_LINK = 0, 1, 2, 3, 4
# Error codes in ``iacc[IA_ERROR]``: an engine command answered with an unexpected status.
#: ``ERR_LAW``: the actuators named a servo or drive code this kernel does not implement.
ERR_NONE, ERR_STATE, ERR_STEP, ERR_LAW = 0, 1, 2, 3
#: The servo and drive codes it implements (indices of ``physics.actuators.SERVOS`` and
#: ``DRIVES``; ``tests/sim/test_kernel.py`` checks the tuples name every one).
SERVO_PAPER, SERVO_COMPENSATED, SERVO_LINK = 0, 1, 2
DRIVE_TORQUE, DRIVE_VOLTAGE = 0, 1
KERNEL_SERVOS = ("paper", "compensated", "link")
KERNEL_DRIVES = ("torque", "voltage")

# Layout of ``act_par`` and ``drive_par``
# (:meth:`comanwalk.physics.actuators.SeriesElasticActuators.kernel_arrays`).
(AP_KP, AP_KD, AP_KI, AP_PHI, AP_DECAY, AP_GAMMA_Q, AP_GAMMA_DQ, AP_LIMIT, AP_LINK_DAMPING,
 AP_SERVO, AP_DRIVE) = range(11)  # fmt: skip
(DP_VOLT_PER_NM, DP_U_MAX, DP_BACK_EMF, DP_R_OHM, DP_I_DECAY, DP_I_MAX,
 DP_NM_PER_AMP) = range(7)  # fmt: skip
# Layout of ``ground``: (K_G, D_G, K_F, D_F, μ) (Table 1).
G_KG, G_DG, G_KF, G_DF, G_MU = range(5)

# Layout of the float accumulator ``acc`` (carried across calls of :func:`run_steps`; the
# fields of :class:`comanwalk.sim.measures.StepTotals`, and the value of the last fall check).
(A_MAX_SWING, A_FOOT_ERR, A_MAX_YAW, A_MAX_DRIFT, A_MAX_TILT, A_MIN_MARGIN, A_FALL_VALUE,
 A_STEP_ERR, A_SLIDE) = range(9)  # fmt: skip
N_ACC = 9
# Layout of the integer accumulator ``iacc``.
IA_CHECK, IA_FALL, IA_FALL_LINK, IA_LAST_STEP, IA_ERROR, IA_TRACE, IA_LIFT = range(7)
N_IACC = 7

# Columns of one trace sample (see :func:`record_trace`).
TRACE_COLUMNS = {
    "t": (0, 1),
    "base_pos": (1, 4),
    "base_rpy": (4, 7),
    "base_quat": (7, 11),
    "com": (11, 14),
    "cop": (14, 16),
    "q": (16, 31),
    "qm": (31, 46),
    "foot_fz": (46, 48),
    "corner_fz": (48, 56),
    "foot_pos": (56, 62),
    "tau_m": (62, 77),
}
N_TRACE = 77


@njit(cache=True, nogil=True)  # no Python object is touched: other threads may run meanwhile
def run_steps(
    client,
    body,
    ok_state,
    ok_step,
    k0,
    k1,
    # robot
    q_index,
    u_index,
    feet,
    non_foot,
    inv_inertial_pos,
    inv_inertial_orn,
    masses,
    # ground
    corners,
    ground,
    anchors,
    anchored,
    slip,
    corner_fz,
    corner_xy,
    fz_feet,
    # actuators
    act_par,
    kl,
    link_par,
    link_joints,
    k_s,
    b_s,
    s,
    integral,
    drive_par,
    current,
    log_tau,
    log_dqm,
    servo_u,
    qm_ref,
    log_fz,
    # bookkeeping
    swing_code,
    push_at,
    push_forces,
    check_step,
    check_foot,
    check_x,
    check_y,
    check_sx,
    check_sy,
    lift_step,
    lift_foot,
    k_walk,
    foot_anchor,
    foot_anchored,
    foot_last,
    plan_base_y,
    falls,
    fall_check_every,
    trace_every,
    dt,
    y,
    acc,
    iacc,
    trace,
):
    """Simulate physics steps ``k0 … k1-1`` of a trial (or up to a fall).

    Every array is preallocated by the caller and the state arrays (``anchors``, ``s``,
    ``acc``, …) carry over between calls, so a trial may be simulated in several calls.

    Args:
        client, body: the C client handle and the robot's body id.
        ok_state, ok_step: the server's status codes of a completed state request and step.
        q_index, u_index: (15,) position and velocity indices of the joints in the state.
        feet, non_foot: link indices of the two feet (L, R) and of the other 13 links.
        inv_inertial_pos, inv_inertial_orn: the Waist's CoM frame → link frame transform.
        masses: (16,) link masses [kg], base first (for the traced CoM).
        corners: (4, 3) sole corners in the ankle frame [m].
        ground: (K_G, D_G, K_F, D_F, μ) in SI units (Table 1).
        anchors, anchored: (8, 2) stick points [m] and (8,) whether each corner has one.
        slip: (8,) sliding distance of each corner so far [m].
        corner_fz, corner_xy, fz_feet: last normal force and position of each corner, and
            the normal force of each foot [N, m].
        act_par, drive_par: the actuators' coefficients, servo and drive codes
            (:meth:`comanwalk.physics.actuators.SeriesElasticActuators.kernel_arrays`;
            layouts ``AP_*`` and ``DP_*`` above).
        kl, k_s, b_s: (15,) link damping, spring stiffness and spring damping per joint.
        link_par: (2, 15) the link servo's deflection-loop gain G = 1 + K_p/K_s and its
            link PID's derivative gain K_d + K_l [N·m·s/rad] per joint (unused by the other
            servos).
        link_joints: (15,) the joints on which the link servo's PID measures the link (the
            series-elastic ones; the paper's motor PID on the others).
        s, integral, current: (30,) motor state (q_m, q̇_m), (15,) integral of the motor
            error and (15,) winding currents of the voltage drive [A].
        log_tau, log_dqm: (N, 15) logs of τ_m and q̇_m for the energy (N may be 0).
        servo_u, qm_ref: (N, 15) servo input and motor reference per step.
        log_fz: (N, 2) log of the feet's normal forces (L, R) [N], for the swing measures.
        swing_code, push_at: per step: 0/1/2 (no swing / L / R in its middle) and the index
            of the active push or −1.
        push_forces: (P, 3) push forces [N], world frame.
        check_step, check_foot, check_x, check_y: the planned footholds, sorted;
            check_sx, check_sy: the stance foot's planned position at each check [m].
        lift_step, lift_foot: the lift-offs (step, foot 0 L / 1 R), sorted.
        k_walk: the walk-start step, where both feet are anchored.
        foot_anchor, foot_anchored: (2, 2) where each foot's stance began [m] and (2,)
            whether it is planted; foot_last: (2, 2) the feet's (x, y) at the last step
            read [m] (for the sliding of the feet still planted at the end).
        plan_base_y: per step, the planned lateral Waist position [m].
        falls: (min pelvis height, max trunk tilt, min link height) [m, rad, m].
        fall_check_every, trace_every: check falls / record a trace sample every so many
            steps (``trace_every`` 0: no traces).
        dt: timestep [s].
        y: (30,) the link state (q, q̇) of the last step read.
        acc, iacc: accumulators (layouts ``A_*`` and ``IA_*`` above).
        trace: (samples, N_TRACE) trace buffer.

    Returns:
        The index of the last step simulated (its checks done). ``iacc[IA_FALL]`` says
        whether it fell and ``iacc[IA_ERROR]`` whether the engine failed.
    """
    n = q_index.size
    servo_code = int(act_par[AP_SERVO])
    drive_code = int(act_par[AP_DRIVE])
    if servo_code not in (SERVO_PAPER, SERVO_COMPENSATED, SERVO_LINK) or drive_code not in (
        DRIVE_TORQUE,
        DRIVE_VOLTAGE,
    ):
        iacc[IA_ERROR] = ERR_LAW
        return k0

    # The stages' buffers, allocated once per call.
    ptrs = np.zeros(4, dtype=np.int64)
    qbuf = np.empty(7 + n)  # the base's CoM pose (position, quaternion), then the joints
    ubuf = np.empty(6 + n)
    link_buf = np.empty((n, capi.LINK_STATE_DOUBLES))
    foot_buf = np.empty((2, capi.LINK_STATE_DOUBLES))
    force = np.empty(3)
    torque = np.empty(3)
    point = np.empty(3)
    rot = np.empty(9)
    tau = np.empty(n)
    tau_s = np.empty(n)
    lpos = np.empty(3)
    lorn = np.empty(4)
    rpy = np.empty(3)
    hull_x = np.empty(8)
    hull_y = np.empty(8)
    wrench = np.zeros((2, 6))
    has_wrench = np.zeros(2, dtype=np.bool_)
    cop = np.zeros(3)

    k = k0
    while k < k1:
        trace_now = trace_every > 0 and k % trace_every == 0
        check_now = k % fall_check_every == 0
        # 1. read the state
        whole_body = check_now or trace_now
        if not read_state(
            client, body, ok_state, q_index, u_index, feet, whole_body,
            ptrs, qbuf, ubuf, y, foot_buf, link_buf,
        ):  # fmt: skip
            iacc[IA_ERROR] = ERR_STATE
            break
        # 2. ground contacts
        ground_contacts(
            foot_buf, corners, ground, anchors, anchored, slip, corner_fz, corner_xy,
            fz_feet, wrench, has_wrench, cop, rot,
        )  # fmt: skip
        # 3. foot wrenches and a push to the engine
        apply_wrenches(
            client, body, feet, foot_buf, wrench, has_wrench, push_at[k], push_forces,
            qbuf, force, torque, point,
        )  # fmt: skip
        # 4. actuators, then their torques to the engine
        step_link(
            k, y, servo_u, qm_ref, act_par, drive_par, kl, link_par, link_joints, k_s, b_s,
            dt, s, integral, current, tau, tau_s, log_tau, log_dqm,
        )  # fmt: skip
        apply_joint_torques(client, body, u_index, tau_s)
        # 5. the feet's bookkeeping
        log_foot_loads(k, fz_feet, swing_code, log_fz, acc)
        planted_slide(k, k_walk, foot_buf, lift_step, lift_foot, foot_anchor, foot_anchored,
                      acc, iacc)  # fmt: skip
        foothold_checks(
            k, foot_buf, check_step, check_foot, check_x, check_y, check_sx, check_sy,
            foot_anchor, foot_anchored, acc, iacc,
        )  # fmt: skip
        # 6. a trace sample
        if trace_now:
            record_trace(
                k, dt, qbuf, inv_inertial_pos, inv_inertial_orn, masses, link_buf, y, s,
                tau, fz_feet, corner_fz, cop, foot_buf, lpos, lorn, rpy, trace, iacc,
            )  # fmt: skip
        # 7. the fall checks and the measures taken with them
        if check_now:
            code = check_fall(
                y, qbuf, link_buf, non_foot, inv_inertial_pos, inv_inertial_orn, falls,
                lpos, lorn, rpy, acc, iacc,
            )  # fmt: skip
            if code != FALL_NONE:
                iacc[IA_FALL] = code
                iacc[IA_LAST_STEP] = k
                return k
            balance_measures(
                k, lpos, rpy, acc[A_FALL_VALUE], plan_base_y, cop, corner_fz, corner_xy,
                hull_x, hull_y, acc,
            )  # fmt: skip
        # 8. one engine step
        if not step_engine(client, ok_step):
            iacc[IA_ERROR] = ERR_STEP
            break
        k += 1
    for fi in range(2):
        foot_last[fi, 0] = foot_buf[fi, capi.LS_LINK_POS]
        foot_last[fi, 1] = foot_buf[fi, capi.LS_LINK_POS + 1]
    iacc[IA_LAST_STEP] = k if k < k1 else k1 - 1
    return iacc[IA_LAST_STEP]


# -- 1. read the state -------------------------------------------------------------------
@stage
def read_state(
    client, body, ok_state, q_index, u_index, feet, whole_body, ptrs, qbuf, ubuf, y,
    foot_buf, link_buf,
):  # fmt: skip
    """One actual-state request (with link velocities and forward kinematics): the link
    state ``y`` = (q [rad], q̇ [rad/s]), the base's CoM pose in ``qbuf[0:7]``, the two feet's
    link states in ``foot_buf`` and, with ``whole_body``, every link's in ``link_buf``
    (``struct b3LinkState``, offsets ``capi.LS_*``). False: the server did not complete the
    request."""
    n = q_index.size
    cmd = capi.request_state(client, body)
    capi.request_link_velocity(cmd, 1)
    capi.request_forward_kinematics(cmd, 1)
    st = capi.submit(client, cmd)
    if capi.status_type(st) != ok_state:
        return False
    capi.status_actual_state(st, 0, 0, 0, 0, ptrs.ctypes.data + 8, ptrs.ctypes.data + 16, 0)
    _memcpy(qbuf.ctypes.data, ptrs[1], 8 * (7 + n))
    _memcpy(ubuf.ctypes.data, ptrs[2], 8 * (6 + n))
    for j in range(n):
        y[j] = qbuf[q_index[j]]
        y[n + j] = ubuf[u_index[j]]
    for fi in range(2):
        capi.link_state(client, st, feet[fi], foot_buf[fi].ctypes.data)
    if whole_body:
        for li in range(n):
            capi.link_state(client, st, li, link_buf[li].ctypes.data)
    return True


# -- 2. ground contacts ------------------------------------------------------------------
@stage
def ground_contacts(
    foot_buf, corners, ground, anchors, anchored, slip, corner_fz, corner_xy, fz_feet,
    wrench, has_wrench, cop, rot,
):  # fmt: skip
    """The corner contacts of eqs. (2)–(3) for both feet's link states ``foot_buf``: per
    corner the force (:func:`corner_force`), its stick point (``anchors``, ``anchored``) and
    sliding (``slip``), its normal force and position (``corner_fz``, ``corner_xy``); per
    foot the normal force ``fz_feet`` [N] and the wrench (force [N], torque [N·m] about the
    foot's CoM, world frame) in ``wrench`` (2, 6), ``has_wrench`` whether it is applied;
    ``cop`` = (Σ x f_z, Σ y f_z, Σ f_z) over the loaded corners; ``rot``: (9,) scratch."""
    cop[0] = 0.0
    cop[1] = 0.0
    cop[2] = 0.0
    for fi in range(2):
        fb = foot_buf[fi]
        pcx = fb[0]
        pcy = fb[1]
        pcz = fb[2]
        lpx = fb[capi.LS_LINK_POS]
        lpy = fb[capi.LS_LINK_POS + 1]
        lpz = fb[capi.LS_LINK_POS + 2]
        quat_matrix(fb[capi.LS_LINK_ORN : capi.LS_LINK_ORN + 4], rot)
        vx = fb[capi.LS_LIN_VEL]
        vy = fb[capi.LS_LIN_VEL + 1]
        vz = fb[capi.LS_LIN_VEL + 2]
        wx = fb[capi.LS_ANG_VEL]
        wy = fb[capi.LS_ANG_VEL + 1]
        wz = fb[capi.LS_ANG_VEL + 2]
        fx_t = 0.0
        fy_t = 0.0
        fz_t = 0.0
        tx = 0.0
        ty = 0.0
        tz = 0.0
        for ci in range(4):
            cx = corners[ci, 0]
            cy = corners[ci, 1]
            cz = corners[ci, 2]
            px = lpx + rot[0] * cx + rot[1] * cy + rot[2] * cz
            py = lpy + rot[3] * cx + rot[4] * cy + rot[5] * cz
            pz = lpz + rot[6] * cx + rot[7] * cy + rot[8] * cz
            ai = 4 * fi + ci
            if pz >= 0.0:
                anchored[ai] = False
                corner_fz[ai] = 0.0
                continue
            rx = px - pcx
            ry = py - pcy
            rz = pz - pcz
            cvx = vx + wy * rz - wz * ry
            cvy = vy + wz * rx - wx * rz
            cvz = vz + wx * ry - wy * rx
            had = anchored[ai]
            ax = anchors[ai, 0]
            ay = anchors[ai, 1]
            fx, fy, fz, nax, nay, moved = corner_force(
                px, py, pz, cvx, cvy, cvz, had, ax, ay, ground
            )
            if moved and had:  # the corner slid
                slip[ai] += py_hypot(nax - ax, nay - ay)
            anchors[ai, 0] = nax
            anchors[ai, 1] = nay
            anchored[ai] = True
            corner_fz[ai] = fz
            corner_xy[ai, 0] = px
            corner_xy[ai, 1] = py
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
        has_wrench[fi] = fz_t > 0.0 or fx_t != 0.0 or fy_t != 0.0
        wrench[fi, 0] = fx_t
        wrench[fi, 1] = fy_t
        wrench[fi, 2] = fz_t
        wrench[fi, 3] = tx
        wrench[fi, 4] = ty
        wrench[fi, 5] = tz


@stage
def corner_force(px, py, pz, vx, vy, vz, anchored, ax, ay, ground):
    """:func:`comanwalk.physics.ground.corner_force` for a corner in contact (``pz`` < 0) at
    (px, py, pz) [m] moving at (vx, vy, vz) [m/s], world frame, with the stick point
    (``ax``, ``ay``) [m] if ``anchored``: (f_x, f_y, f_z) [N], the new stick point, and
    whether the corner re-anchored (it slid, or it had no stick point)."""
    kg = ground[G_KG]
    dg = ground[G_DG]
    kf = ground[G_KF]
    df = ground[G_DF]
    mu = ground[G_MU]
    fz = kg * (-pz) - dg * vz
    if fz < 0.0:
        fz = 0.0
    if not anchored:
        ax = px
        ay = py
    fx = -kf * (px - ax) - df * vx
    fy = -kf * (py - ay) - df * vy
    ft = py_hypot(fx, fy)
    fmax = mu * fz
    if ft > fmax:
        if ft > 0.0:
            sc = fmax / ft
            fx *= sc
            fy *= sc
            return fx, fy, fz, px + fx / kf, py + fy / kf, True
        return fx, fy, fz, px, py, True
    return fx, fy, fz, ax, ay, not anchored


# -- 3. foot wrenches and a push to the engine -------------------------------------------
@stage
def apply_wrenches(
    client, body, feet, foot_buf, wrench, has_wrench, push, push_forces, qbuf, force,
    torque, point,
):  # fmt: skip
    """Send each foot's wrench (``has_wrench``) at the foot's CoM, and push ``push`` (an
    index into ``push_forces`` [N], or −1) at the Waist's CoM ``qbuf[0:3]``, world frame.

    One command per force and per torque, as the Python API sends them: PyBullet's
    ``b3ApplyExternalForce`` stores the n-th entry of a command at offset n instead of 3n,
    so a command holds one entry correctly."""
    for fi in range(2):
        if has_wrench[fi]:
            fb = foot_buf[fi]
            for i in range(3):
                force[i] = wrench[fi, i]
                torque[i] = wrench[fi, 3 + i]
                point[i] = fb[i]
            send_wrench(client, body, feet[fi], force, point, torque)
    if push >= 0:
        for i in range(3):
            force[i] = push_forces[push, i]
            point[i] = qbuf[i]  # the Waist's CoM, world frame
        cmd = capi.external_force_command(client)
        capi.external_force(
            cmd, body, -1, force.ctypes.data, point.ctypes.data, capi.EF_WORLD_FRAME
        )
        capi.submit(client, cmd)


@njit(cache=True, nogil=True)
def send_wrench(client, body, link, force, point, torque):
    """Apply ``force`` [N] at ``point`` [m] and ``torque`` [N·m] (world frame) to ``link`` for
    the next step: two commands, as ``pybullet.applyExternalForce`` and
    ``applyExternalTorque`` send them."""
    cmd = capi.external_force_command(client)
    capi.external_force(cmd, body, link, force.ctypes.data, point.ctypes.data, capi.EF_WORLD_FRAME)
    capi.submit(client, cmd)
    cmd = capi.external_force_command(client)
    capi.external_torque(cmd, body, link, torque.ctypes.data, capi.EF_WORLD_FRAME)
    capi.submit(client, cmd)


# -- 4. actuators ------------------------------------------------------------------------
@stage
def step_link(
    k, y, servo_u, qm_ref, act_par, drive_par, kl, link_par, link_joints, k_s, b_s, dt, s,
    integral, current, tau, tau_s, log_tau, log_dqm,
):  # fmt: skip
    """:meth:`comanwalk.physics.actuators.SeriesElasticActuators.step_link` for step ``k``,
    in its parts: the motor torque τ_m into ``tau`` and the spring torques τ_s into
    ``tau_s`` [N·m]; advances ``s``, ``integral`` and ``current`` and logs the step."""
    servo_torque(y, servo_u[k], qm_ref, k, act_par, kl, link_par, link_joints, dt, s,
                 integral, tau)  # fmt: skip
    drive_torque(act_par, drive_par, s, current, tau)
    spring_torque(y, s, k_s, b_s, tau_s)
    advance_motors(act_par, tau, tau_s, s)
    log_step(k, tau, s, log_tau, log_dqm)


@stage
def servo_torque(y, u, qm_ref, k, act_par, kl, link_par, link_joints, dt, s, integral, tau):
    """``SeriesElasticActuators.servo_torque``: the servo's demand [N·m] before the drive
    into ``tau`` for the servo input ``u`` (15,) (and the integral's reference ``qm_ref[k]``
    if ``qm_ref`` has rows); advances ``integral``."""
    if int(act_par[AP_SERVO]) == SERVO_LINK:
        link_servo_torque(y, u, qm_ref, k, act_par, link_par, link_joints, dt, s, integral, tau)
        return
    n = tau.size
    kp = act_par[AP_KP]
    kd = act_par[AP_KD]
    ki = act_par[AP_KI]
    for i in range(n):
        tau[i] = u[i] - (kp * s[i] + kd * s[n + i])
    if act_par[AP_LINK_DAMPING] != 0.0:
        for i in range(n):
            tau[i] -= kl[i] * y[n + i]
    if ki != 0.0 and qm_ref.shape[0] > 0:
        for i in range(n):
            integral[i] += (qm_ref[k, i] - s[i]) * dt
        for i in range(n):
            tau[i] = tau[i] + ki * integral[i]


@stage
def link_servo_torque(y, u, qm_ref, k, act_par, link_par, link_joints, dt, s, integral, tau):
    """``SeriesElasticActuators.link_servo_torque`` term by term: τ_m before its saturation
    into ``tau`` (the paper's law on the stiff joints, the saturated link-PID demand through
    the deflection loop on the others); advances ``integral``."""
    n = tau.size
    kp = act_par[AP_KP]
    kd = act_par[AP_KD]
    ki = act_par[AP_KI]
    limit = act_par[AP_LIMIT]
    integrate = ki != 0.0 and qm_ref.shape[0] > 0
    if integrate:
        for i in range(n):
            pos = y[i] if link_joints[i] else s[i]
            integral[i] += (qm_ref[k, i] - pos) * dt
    for i in range(n):
        if link_joints[i]:
            d = u[i] - (kp * y[i] + link_par[1, i] * y[n + i])
            if integrate:
                d = d + ki * integral[i]
            if d < -limit:
                d = -limit
            elif d > limit:
                d = limit
            tau[i] = link_par[0, i] * d - (kp * (s[i] - y[i]) + kd * (s[n + i] - y[n + i]))
        else:
            t = u[i] - (kp * s[i] + kd * s[n + i])
            if integrate:
                t = t + ki * integral[i]
            tau[i] = t


@stage
def drive_torque(act_par, drive_par, s, current, tau):
    """``SeriesElasticActuators.drive_torque``: the demand in ``tau`` becomes the motor
    torque the drive delivers [N·m], in place: the voltage drive (``drive_voltage``, which
    advances ``current`` [A]), or the torque drive's saturation at ±τ_limit."""
    n = tau.size
    if int(act_par[AP_DRIVE]) == DRIVE_VOLTAGE:
        volt_per_nm = drive_par[DP_VOLT_PER_NM]
        u_max = drive_par[DP_U_MAX]
        back_emf = drive_par[DP_BACK_EMF]
        r_ohm = drive_par[DP_R_OHM]
        i_decay = drive_par[DP_I_DECAY]
        i_max = drive_par[DP_I_MAX]
        nm_per_amp = drive_par[DP_NM_PER_AMP]
        for i in range(n):
            u = tau[i] * volt_per_nm
            if u < -u_max:
                u = -u_max
            elif u > u_max:
                u = u_max
            i_inf = (u - back_emf * s[n + i]) / r_ohm
            c = i_inf + (current[i] - i_inf) * i_decay
            if c < -i_max:
                c = -i_max
            elif c > i_max:
                c = i_max
            current[i] = c
            tau[i] = nm_per_amp * c
    else:
        limit = act_par[AP_LIMIT]
        for i in range(n):
            t = tau[i]
            if t < -limit:
                t = -limit
            elif t > limit:
                t = limit
            tau[i] = t


@stage
def spring_torque(y, s, k_s, b_s, tau_s):
    """``SeriesElasticActuators.spring_torque``: τ_s = K_s (q_m − q) + B_s (q̇_m − q̇) [N·m]
    into ``tau_s``, for the link state ``y`` and the motors' state ``s`` before the step."""
    n = tau_s.size
    for i in range(n):
        tau_s[i] = k_s[i] * (s[i] - y[i]) + b_s[i] * (s[n + i] - y[n + i])


@stage
def advance_motors(act_par, tau, tau_s, s):
    """``SeriesElasticActuators.advance_motors``: the motors' state ``s`` one step on under
    the motor torques ``tau`` and the spring torques ``tau_s`` [N·m], in place."""
    n = tau.size
    phi_c = act_par[AP_PHI]
    decay = act_par[AP_DECAY]
    gam0 = act_par[AP_GAMMA_Q]
    gam1 = act_par[AP_GAMMA_DQ]
    for i in range(n):
        v = tau[i] - tau_s[i]
        qm_new = (s[i] + phi_c * s[n + i]) + gam0 * v
        dqm_new = decay * s[n + i] + gam1 * v
        s[i] = qm_new
        s[n + i] = dqm_new


@stage
def log_step(k, tau, s, log_tau, log_dqm):
    """``SeriesElasticActuators.log_step``: τ_m [N·m] and the new q̇_m [rad/s] into row ``k``
    of the energy log (if it has one)."""
    n = tau.size
    if k < log_tau.shape[0]:
        for i in range(n):
            log_tau[k, i] = tau[i]
            log_dqm[k, i] = s[n + i]


@stage
def apply_joint_torques(client, body, u_index, tau_s):
    """Send the spring torques ``tau_s`` [N·m] to the joints as one torque command."""
    cmd = capi.joint_control_command(client, body, capi.CONTROL_MODE_TORQUE)
    for j in range(tau_s.size):
        capi.set_joint_torque(cmd, u_index[j], tau_s[j])
    capi.submit(client, cmd)


# -- 5. the feet's bookkeeping -----------------------------------------------------------
@stage
def log_foot_loads(k, fz_feet, swing_code, log_fz, acc):
    """Log the feet's normal forces ``fz_feet`` [N] at step ``k`` and, in the middle of a
    swing (``swing_code[k]`` 1: L, 2: R), raise the swing foot's largest load."""
    log_fz[k, 0] = fz_feet[0]
    log_fz[k, 1] = fz_feet[1]
    code = swing_code[k]
    if code:
        f = fz_feet[0] if code == 1 else fz_feet[1]
        if f > acc[A_MAX_SWING]:
            acc[A_MAX_SWING] = f


@stage
def planted_slide(k, k_walk, foot_buf, lift_step, lift_foot, foot_anchor, foot_anchored,
                  acc, iacc):  # fmt: skip
    """The slide of the planted feet: at the walk start ``k_walk`` both feet's stances
    begin where they stand; at each lift-off up to step ``k`` the lifted foot's distance
    [m] from where its stance began raises ``acc[A_SLIDE]``, and it is no longer planted."""
    n_lift = lift_step.size
    if k == k_walk and n_lift > 0:
        for fi in range(2):
            foot_anchor[fi, 0] = foot_buf[fi, capi.LS_LINK_POS]
            foot_anchor[fi, 1] = foot_buf[fi, capi.LS_LINK_POS + 1]
            foot_anchored[fi] = True
    il = iacc[IA_LIFT]
    while il < n_lift and lift_step[il] <= k:
        fi = lift_foot[il]
        if foot_anchored[fi]:
            fb = foot_buf[fi]
            e = py_hypot(
                fb[capi.LS_LINK_POS] - foot_anchor[fi, 0],
                fb[capi.LS_LINK_POS + 1] - foot_anchor[fi, 1],
            )
            if e > acc[A_SLIDE]:
                acc[A_SLIDE] = e
            foot_anchored[fi] = False
        il += 1
    iacc[IA_LIFT] = il


@stage
def foothold_checks(
    k, foot_buf, check_step, check_foot, check_x, check_y, check_sx, check_sy, foot_anchor,
    foot_anchored, acc, iacc,
):  # fmt: skip
    """The foothold checks due by step ``k``: the landed foot's distance [m] from its planned
    foothold raises ``acc[A_FOOT_ERR]``, its position relative to the stance foot's against
    the plan's raises ``acc[A_STEP_ERR]``, and its stance begins there."""
    n_checks = check_step.size
    ic = iacc[IA_CHECK]
    while ic < n_checks and check_step[ic] <= k:
        fi = check_foot[ic]
        fb = foot_buf[fi]
        ob = foot_buf[1 - fi]
        e = py_hypot(fb[capi.LS_LINK_POS] - check_x[ic], fb[capi.LS_LINK_POS + 1] - check_y[ic])
        if e > acc[A_FOOT_ERR]:
            acc[A_FOOT_ERR] = e
        ex = (fb[capi.LS_LINK_POS] - ob[capi.LS_LINK_POS]) - (check_x[ic] - check_sx[ic])
        ey = (fb[capi.LS_LINK_POS + 1] - ob[capi.LS_LINK_POS + 1]) - (check_y[ic] - check_sy[ic])
        e = py_hypot(ex, ey)
        if e > acc[A_STEP_ERR]:
            acc[A_STEP_ERR] = e
        foot_anchor[fi, 0] = fb[capi.LS_LINK_POS]
        foot_anchor[fi, 1] = fb[capi.LS_LINK_POS + 1]
        foot_anchored[fi] = True
        ic += 1
    iacc[IA_CHECK] = ic


# -- 6. a trace sample -------------------------------------------------------------------
@stage
def record_trace(
    k, dt, qbuf, inv_pos, inv_orn, masses, link_buf, y, s, tau, fz_feet, corner_fz, cop,
    foot_buf, lpos, lorn, rpy, trace, iacc,
):  # fmt: skip
    """Row ``iacc[IA_TRACE]`` of ``trace`` (columns :data:`TRACE_COLUMNS`) for step ``k``:
    time [s], the Waist's link-frame pose, the whole-body CoM (from the link CoMs in
    ``link_buf``), the CoP, q, q_m, the feet's and corners' normal forces, the feet's
    positions and τ_m; nothing once the buffer is full."""
    n = y.size // 2
    r = iacc[IA_TRACE]
    if r >= trace.shape[0]:
        return
    multiply_base(qbuf, inv_pos, inv_orn, lpos, lorn)
    euler_from_quat(lorn, rpy)
    trace[r, 0] = k * dt
    for i in range(3):
        trace[r, 1 + i] = lpos[i]
        trace[r, 4 + i] = rpy[i]
    for i in range(4):
        trace[r, 7 + i] = lorn[i]
    msum = 0.0
    for i in range(masses.size):
        msum += masses[i]
    for c in range(3):
        acc_c = masses[0] * qbuf[c]
        for li in range(n):
            acc_c += masses[li + 1] * link_buf[li, c]
        trace[r, 11 + c] = acc_c / msum
    if cop[2] > 0:
        trace[r, 14] = cop[0] / cop[2]
        trace[r, 15] = cop[1] / cop[2]
    else:
        trace[r, 14] = math.nan
        trace[r, 15] = math.nan
    for i in range(n):
        trace[r, 16 + i] = y[i]
        trace[r, 31 + i] = s[i]
        trace[r, 62 + i] = tau[i]
    trace[r, 46] = fz_feet[0]
    trace[r, 47] = fz_feet[1]
    for i in range(8):
        trace[r, 48 + i] = corner_fz[i]
    for fi in range(2):
        for i in range(3):
            trace[r, 56 + 3 * fi + i] = foot_buf[fi, capi.LS_LINK_POS + i]
    iacc[IA_TRACE] = r + 1


@njit(cache=True)
def multiply_base(qbuf, inv_pos, inv_orn, out_pos, out_orn):
    """The Waist's link-frame pose from its CoM pose ``qbuf[0:7]`` (PyBullet's own
    ``b3MultiplyTransforms``, as ``pybullet.multiplyTransforms``)."""
    capi.multiply_transforms(
        qbuf.ctypes.data,
        qbuf.ctypes.data + 24,
        inv_pos.ctypes.data,
        inv_orn.ctypes.data,
        out_pos.ctypes.data,
        out_orn.ctypes.data,
    )


# -- 7. the fall checks and the measures taken with them ---------------------------------
@stage
def check_fall(y, qbuf, link_buf, non_foot, inv_pos, inv_orn, falls, lpos, lorn, rpy, acc,
               iacc):  # fmt: skip
    """The fall tests: the fall code (``FALL_*``); fills the Waist pose ``lpos``/``lorn``
    and ``rpy`` and puts the tilt [rad] (or the height [m] of a too-low pelvis) in
    ``acc[A_FALL_VALUE]`` and a link below the ground in ``iacc[IA_FALL_LINK]``."""
    n = y.size
    big = 0.0
    for i in range(n):
        if not math.isfinite(y[i]):
            return FALL_BLOWUP
        a = abs(y[i])
        if a > big:
            big = a
    if big > 1e3:
        return FALL_BLOWUP
    for i in range(7):
        if not math.isfinite(qbuf[i]):
            return FALL_BLOWUP
    multiply_base(qbuf, inv_pos, inv_orn, lpos, lorn)
    euler_from_quat(lorn, rpy)
    rot = np.empty(9)
    quat_matrix(lorn, rot)
    tilt = math.acos(max(-1.0, min(1.0, rot[8])))  # the Waist z axis against the vertical
    acc[A_FALL_VALUE] = tilt
    if lpos[2] < falls[0]:
        acc[A_FALL_VALUE] = lpos[2]
        return FALL_PELVIS
    if tilt > falls[1]:
        return FALL_TILT
    for i in range(non_foot.size):
        j = non_foot[i]
        if link_buf[j, capi.LS_LINK_POS + 2] < falls[2]:
            iacc[IA_FALL_LINK] = j
            return FALL_LINK
    return FALL_NONE


@stage
def balance_measures(k, lpos, rpy, tilt, plan_base_y, cop, corner_fz, corner_xy, hull_x,
                     hull_y, acc):  # fmt: skip
    """The measures taken with the fall checks at step ``k``: the largest |yaw| and tilt
    [rad], the largest lateral drift of the Waist from its plan [m], and the smallest CoP
    margin to the support polygon of the loaded corners [m] (``hull_x``, ``hull_y``: (8,)
    scratch)."""
    yaw = abs(rpy[2])
    if yaw > acc[A_MAX_YAW]:
        acc[A_MAX_YAW] = yaw
    drift = abs(lpos[1] - plan_base_y[k])
    if drift > acc[A_MAX_DRIFT]:
        acc[A_MAX_DRIFT] = drift
    if tilt > acc[A_MAX_TILT]:
        acc[A_MAX_TILT] = tilt
    if cop[2] > 0.0:
        m = 0
        for i in range(8):
            if corner_fz[i] > 0.0:
                hull_x[m] = corner_xy[i, 0]
                hull_y[m] = corner_xy[i, 1]
                m += 1
        mg = support_margin(cop[0] / cop[2], cop[1] / cop[2], hull_x, hull_y, m)
        if mg < acc[A_MIN_MARGIN]:
            acc[A_MIN_MARGIN] = mg


# -- 8. one engine step ------------------------------------------------------------------
@stage
def step_engine(client, ok_step):
    """One engine step; False: the server did not complete it."""
    st = capi.submit(client, capi.step_command(client))
    return capi.status_type(st) == ok_step
