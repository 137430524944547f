"""The driver of the compiled step loop: hands a trial to :func:`comanwalk.sim.kernel.run_steps`.

:func:`find_capi` finds, once per :class:`~comanwalk.sim.world.World`, the client's C handle,
the server's status codes and the joints' state indices (:mod:`comanwalk.sim.capi`);
:func:`run_compiled` packs the trial's :class:`~comanwalk.sim.schedule.Schedule`, the
actuators and the ground parameters into the kernel's arrays, runs it in segments
(the whole-body CoM is taken in Python at the walk start, the last touchdown and every rest
sample, as the reference loop does) and unpacks the :class:`~comanwalk.sim.measures.LoopEnd`.
"""

from __future__ import annotations

import math

import numpy as np

from comanwalk.physics.actuators import SeriesElasticActuators
from comanwalk.robot import model
from comanwalk.sim._pybullet import pb
from comanwalk.sim.config import SimConfig
from comanwalk.sim.measures import LoopEnd, StepTotals, slide_to_end
from comanwalk.sim.schedule import RestCheck, Schedule


def find_capi(world) -> None:
    """Set ``world._capi`` (C handle, status codes, q indices, u indices), or on failure
    ``world._capi_error`` (why; the world then runs the reference loop). Once per world."""
    if world._capi is not None or world._capi_error:
        return
    from comanwalk.sim import capi as bullet_capi

    try:
        world.rebuild(SimConfig.timestep_s)
        handle = bullet_capi.client_handle(world.cid, world.body)
        codes = bullet_capi.status_codes(handle, world.body)
    except bullet_capi.CapiUnavailable as exc:
        world._capi_error = str(exc)
        return
    info = [pb.getJointInfo(world.body, j, physicsClientId=world.cid) for j in world.joint_ids]
    world._capi = (
        handle,
        codes,
        np.array([i[3] for i in info], dtype=np.int64),  # qIndex
        np.array([i[4] for i in info], dtype=np.int64),  # uIndex
    )


def ground_array(g) -> np.ndarray:
    """The corner ground's parameters as the kernel takes them (layout ``kernel.G_*``):
    (K_G [N/m], D_G [N·s/m], K_F [N/m], D_F [N·s/m], μ) of a
    :class:`comanwalk.physics.ground.GroundConfig`."""
    return np.array(
        [
            g.normal_stiffness_n_per_m,
            g.normal_damping_ns_per_m,
            g.tangential_stiffness_n_per_m,
            g.tangential_damping_ns_per_m,
            g.friction_coefficient,
        ]
    )


def _kernel_args(world, cfg, act, traces, sched, log_fz, servo_u, qm_ref, corners, feet, non_foot):
    """The keyword arrays of :func:`comanwalk.sim.kernel.run_steps` (its state included: the
    kernel writes into ``acc``, ``iacc``, ``y``, the contact arrays and the logs)."""
    from comanwalk.sim import kernel

    _, _, q_index, u_index = world._capi
    n = model.N_JOINTS
    ground = ground_array(cfg.ground)
    pushes = np.array([p[1:4] for p in cfg.pushes], dtype=float).reshape(-1, 3)
    if pushes.shape[0] == 0:
        pushes = np.zeros((1, 3))
    inv_pos, inv_orn = (np.array(v, dtype=float) for v in pb.invertTransform(*world.base_inertial))
    totals = StepTotals.start(sched)
    acc = np.zeros(kernel.N_ACC)
    acc[kernel.A_MAX_SWING] = totals.max_swing
    acc[kernel.A_FOOT_ERR] = totals.foot_err
    acc[kernel.A_STEP_ERR] = totals.step_err
    acc[kernel.A_SLIDE] = totals.planted_slide
    acc[kernel.A_MAX_YAW] = totals.max_yaw
    acc[kernel.A_MAX_TILT] = totals.max_tilt
    acc[kernel.A_MAX_DRIFT] = totals.max_drift
    acc[kernel.A_MIN_MARGIN] = totals.min_margin
    trace_every = cfg.trace_every if traces else 0
    checks = sched.checks
    return dict(
        q_index=q_index,
        u_index=u_index,
        feet=np.array(feet, dtype=np.int64),
        non_foot=np.array(non_foot, dtype=np.int64),
        inv_inertial_pos=inv_pos,
        inv_inertial_orn=inv_orn,
        masses=world.masses.astype(float),
        corners=np.array(corners, dtype=float),
        ground=ground,
        anchors=np.zeros((8, 2)),
        anchored=np.zeros(8, dtype=np.bool_),
        slip=np.zeros(8),
        corner_fz=np.zeros(8),
        corner_xy=np.zeros((8, 2)),
        fz_feet=np.zeros(2),
        **act.kernel_arrays(),
        servo_u=np.ascontiguousarray(servo_u, dtype=float),
        qm_ref=np.zeros((0, n)) if qm_ref is None else np.ascontiguousarray(qm_ref, float),
        log_fz=log_fz,
        swing_code=sched.swing_code,
        push_at=sched.push_at,
        push_forces=pushes,
        check_step=np.array([c[0] for c in checks], dtype=np.int64),
        check_foot=np.array([0 if c[1] == "L" else 1 for c in checks], dtype=np.int64),
        check_x=np.array([c[2] for c in checks], dtype=float),
        check_y=np.array([c[3] for c in checks], dtype=float),
        check_sx=np.array([c[4] for c in checks], dtype=float),
        check_sy=np.array([c[5] for c in checks], dtype=float),
        lift_step=np.array([e[0] for e in sched.lifts], dtype=np.int64),
        lift_foot=np.array([e[1] for e in sched.lifts], dtype=np.int64),
        k_walk=int(sched.k_walk),
        foot_anchor=np.zeros((2, 2)),
        foot_anchored=np.zeros(2, dtype=np.bool_),
        foot_last=np.zeros((2, 2)),
        plan_base_y=np.ascontiguousarray(sched.plan_base_y, dtype=float),
        falls=np.array([cfg.min_pelvis_height_m, cfg.max_trunk_tilt_rad, cfg.min_link_height_m]),
        fall_check_every=int(cfg.fall_check_every),
        trace_every=int(trace_every),
        dt=float(cfg.timestep_s),
        y=np.zeros(2 * n),
        acc=acc,
        iacc=np.zeros(kernel.N_IACC, dtype=np.int64),
        trace=np.empty((sched.n_total // trace_every + 1 if traces else 0, kernel.N_TRACE)),
    )


def run_compiled(
    world,
    cfg: SimConfig,
    act: SeriesElasticActuators,
    traces: bool,
    sched: Schedule,
    log_fz: np.ndarray,
    servo_u: np.ndarray,
    qm_ref: np.ndarray | None,
    corners: list,
    feet: list,
    non_foot: list,
) -> LoopEnd:
    """The trial's step loop in compiled code; the same :class:`LoopEnd` as the reference
    loop (:func:`comanwalk.sim.reference.run_reference`), bit for bit."""
    from comanwalk.sim import kernel

    handle, (ok_state, ok_step), _, _ = world._capi
    args = _kernel_args(
        world, cfg, act, traces, sched, log_fz, servo_u, qm_ref, corners, feet, non_foot
    )
    iacc = args["iacc"]
    com_start = com_td = None
    rest = RestCheck(sched, cfg)
    k = 0
    k_walk, k_td = sched.k_walk, sched.k_td
    for k0, k1 in _segments(sched):
        if k0 == k_walk and com_start is None:
            com_start = world.com()
        if k0 == k_td and com_td is None:
            com_td = world.com()
        if rest.due(k0) and rest.sample(k0, world.com()):
            k = k0 - 1  # at rest: step k0 is not simulated
            break
        if k1 > k0:
            k = kernel.run_steps(handle, world.body, ok_state, ok_step, k0, k1, **args)
        _raise_on_error(iacc, k, act)
        if iacc[kernel.IA_FALL]:
            break
    act.record_steps(k + 1)
    end = _loop_end(
        args, k, com_start=com_start, com_td=com_td, rest=rest, rec=_traces(args, sched, traces)
    )
    totals = end.totals
    if not end.fell and k_walk <= k:  # the feet still planted at the end (as the reference)
        totals.planted_slide = slide_to_end(
            totals.planted_slide, totals.foot_anchor, args["foot_last"]
        )
    return end


def _raise_on_error(iacc, k: int, act) -> None:
    """The kernel's own failures as exceptions: a servo or drive it does not implement, an
    engine command answered with an unexpected status."""
    from comanwalk.sim import kernel

    if iacc[kernel.IA_ERROR] == kernel.ERR_LAW:
        raise RuntimeError(
            f"the compiled loop implements no servo {act.cfg.servo!r} with drive "
            f"{act.cfg.drive!r} (comanwalk.sim.kernel: KERNEL_SERVOS, KERNEL_DRIVES)"
        )
    if iacc[kernel.IA_ERROR]:
        raise RuntimeError(
            "PyBullet answered a command of the compiled loop with an unexpected "
            f"status (code {int(iacc[kernel.IA_ERROR])}) at step {k}"
        )


def _loop_end(args: dict, k: int, *, com_start, com_td, rest, rec) -> LoopEnd:
    """The :class:`LoopEnd` of the kernel's arrays after step ``k`` (``rest``: the trial's
    :class:`RestCheck`, or None for a probe, which takes no rest samples)."""
    from comanwalk.sim import kernel

    acc, iacc = args["acc"], args["iacc"]
    code = int(iacc[kernel.IA_FALL])
    fell = code != kernel.FALL_NONE
    return LoopEnd(
        k=k,
        fell=fell,
        reason=fall_reason(code, float(acc[kernel.A_FALL_VALUE]), int(iacc[kernel.IA_FALL_LINK])),
        k_fall=k if fell else -1,
        com_start=com_start,
        com_td=com_td,
        probe_com=None if rest is None else rest.probe_com,
        probe_k=-1 if rest is None else rest.probe_k,
        rest_speed_mps=math.nan if rest is None else rest.speed_mps,
        at_rest=False if rest is None else rest.at_rest,
        totals=totals_of(args),
        slip=args["slip"].tolist(),
        corner_fz=args["corner_fz"].tolist(),
        corner_xy=[(float(a), float(b)) for a, b in args["corner_xy"]],
        y=args["y"],
        rec=rec,
    )


def totals_of(args: dict) -> StepTotals:
    """The :class:`StepTotals` the kernel keeps in its arrays (``acc``, ``iacc``, the feet's
    stance anchors) of :func:`_kernel_args`."""
    from comanwalk.sim import kernel

    acc, iacc = args["acc"], args["iacc"]
    planted = zip(args["foot_anchor"], args["foot_anchored"], strict=True)
    return StepTotals(
        max_swing=float(acc[kernel.A_MAX_SWING]),
        foot_err=float(acc[kernel.A_FOOT_ERR]),
        step_err=float(acc[kernel.A_STEP_ERR]),
        planted_slide=float(acc[kernel.A_SLIDE]),
        max_yaw=float(acc[kernel.A_MAX_YAW]),
        max_tilt=float(acc[kernel.A_MAX_TILT]),
        max_drift=float(acc[kernel.A_MAX_DRIFT]),
        min_margin=float(acc[kernel.A_MIN_MARGIN]),
        checks_done=int(iacc[kernel.IA_CHECK]),
        lifts_done=int(iacc[kernel.IA_LIFT]),
        foot_anchor=[(float(a[0]), float(a[1])) if on else None for a, on in planted],
    )


def run_probe_compiled(
    world, cfg: SimConfig, act, sched, log_fz, servo_u, qm_ref, corners, feet, non_foot, probe
) -> LoopEnd:
    """:meth:`comanwalk.sim.world.World.run_probe` in the compiled loop: the same captured
    states as the reference loop, bit for bit (``tests/sim/test_stride.py``). The kernel runs
    from one capture to the next; the captured ground state is its ``anchors``/``anchored``.
    Only for probes that stop before the end hold's rest samples (``sched.k_rest0``), which
    the reference loop takes between steps."""
    from comanwalk.sim import kernel

    handle, (ok_state, ok_step), _, _ = world._capi
    k = 0
    anchors: list = [None] * 8
    if probe.start is not None:
        k = probe.start.k
        world.restore(probe.start, act, anchors)
    args = _kernel_args(
        world, cfg, act, False, sched, log_fz, servo_u, qm_ref, corners, feet, non_foot
    )
    for i, a in enumerate(anchors):
        if a is not None:
            args["anchors"][i] = a
            args["anchored"][i] = True
    iacc = args["iacc"]
    stop = sched.n_total if probe.stop is None else probe.stop
    for c in sorted({c for c in probe.capture if k <= c <= stop} | {stop}):
        if c > k:
            last = kernel.run_steps(handle, world.body, ok_state, ok_step, k, c, **args)
            _raise_on_error(iacc, last, act)
            if iacc[kernel.IA_FALL]:
                k = last
                break
        k = c
        if c in probe.capture:
            held = [tuple(args["anchors"][i]) if args["anchored"][i] else None for i in range(8)]
            probe.states[c] = world.capture(c, act, held)
    return _loop_end(args, k, com_start=None, com_td=None, rest=None, rec=None)


def _segments(sched: Schedule) -> list[tuple[int, int]]:
    """The kernel's calls: up to the walk start, to the last touchdown, to the first rest
    sample, then one rest window each (the CoM is taken in Python between them)."""
    bounds = {0, sched.k_walk, sched.k_td, sched.n_total}
    bounds.update(range(sched.k_rest0, sched.n_total, sched.rest_window))
    edges = sorted(b for b in bounds if 0 <= b <= sched.n_total)
    return list(zip(edges[:-1], edges[1:], strict=True))


def fall_reason(code: int, value: float, link_index: int) -> str:
    """The reference loop's words for a fall the kernel reported as ``code``."""
    from comanwalk.sim import kernel

    link = model.LINK_NAMES[link_index + 1]
    return {
        kernel.FALL_NONE: "",
        kernel.FALL_BLOWUP: "numerical blow-up",
        kernel.FALL_PELVIS: f"pelvis too low ({value:.3f} m)",
        kernel.FALL_TILT: f"trunk tilted {value:.2f} rad",
        kernel.FALL_LINK: f"{link} below ground",
    }[code]


def _traces(args: dict, sched: Schedule, traces: bool) -> dict | None:
    """The kernel's trace rows as the reference loop's trace dict (None without traces)."""
    if not traces:
        return None
    from comanwalk.sim import kernel

    r = int(args["iacc"][kernel.IA_TRACE])
    trace = args["trace"]
    rec = {key: trace[:r, a:b] for key, (a, b) in kernel.TRACE_COLUMNS.items()}
    rec["t"] = rec["t"][:, 0]
    rec["foot_pos"] = rec["foot_pos"].reshape(r, 2, 3)
    rec["q_ref"] = sched.q_ref[np.arange(r) * args["trace_every"]]
    return rec
