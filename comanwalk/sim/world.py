"""The PyBullet world: COMAN on the paper's compliant ground, tracking timed joint references
(paper §2.2).

One :class:`World` holds one PyBullet DIRECT client, created in the process that uses it
(never shared or pickled); :func:`get_world` keeps one per process and it is reused across
trials. Before every trial the world is rebuilt (``resetSimulation`` + reload), so a
trial's result never depends on what the client simulated before.

Per simulation step the loop
1. reads the joint states and the two feet (one batched call each),
2. computes the corner contact forces of eqs. (2)–(3) (:mod:`comanwalk.physics.ground`) and applies
   them as one force and one torque per foot at the foot's CoM,
3. advances the motor states of eq. (1) (:mod:`comanwalk.physics.actuators`) and applies the spring
   torques to the joints,
4. steps PyBullet.
PyBullet's own contact is disabled for every link (no ground body is loaded and collision
filtering is off), its default link damping and joint damping are zeroed and its velocity
motors are switched off, so they add nothing to eq. (1).

Falls (checked every ``fall_check_every`` steps, and a fall ends the trial at once):
pelvis below ``min_pelvis_height_m``; pelvis tilted more than ``max_trunk_tilt_rad`` from
vertical; a non-foot link frame below ``min_link_height_m``; a non-finite state
("numerical blow-up"); and, at the end of the trial, a whole-body CoM outside the support
polygon of the loaded corners (the robot is still falling when the plan ends). The trial
length is bounded by ``max_steps``.

Stability margins logged per trial: the smallest signed distance of the centre of pressure
to the edge of the loaded corners' support polygon (``min_cop_margin_m``, sampled with the
fall checks), the peak pelvis tilt, the largest total sliding distance of a sole corner
(``max_foot_slip_m``), the fraction of steps with a saturated motor and the fall time.

Achieved speed: V = (x_CoM at the end of the plan − x_CoM at the walk start) /
``travel_time_s``, where the travel time is the planned CoM travel divided by the desired
speed — a perfect tracker achieves exactly V_d (:mod:`comanwalk.gait.pattern`). If the robot
falls, V is the CoM advance up to the fall divided by the time walked until then.

Energy: ``energy_j`` = positive mechanical motor work + copper losses of the windings
(:mod:`comanwalk.physics.actuators`); cost of transport = E / (m g d) with d the CoM advance.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from comanwalk.exact import matrix_quaternion, weighted_mean_rows
from comanwalk.gait.trajectory import JointTrajectory
from comanwalk.outcome.result import TrialResult
from comanwalk.physics.actuators import SeriesElasticActuators
from comanwalk.physics.ground import GroundConfig, corner_force
from comanwalk.physics.support import support_margin
from comanwalk.robot import model
from comanwalk.sim._pybullet import pb
from comanwalk.sim.compiled import find_capi, run_compiled, run_probe_compiled
from comanwalk.sim.config import SimConfig
from comanwalk.sim.measures import LoopEnd, measure, slide_to_end
from comanwalk.sim.schedule import RestCheck, make_schedule, trial_steps
from comanwalk.sim.start import rest_state
from comanwalk.sim.stride import FullState, Probe

#: Implementations of the step loop (:meth:`World.run`).
LOOPS = ("kernel", "reference")


def default_loop() -> str:
    """The step loop used when :meth:`World.run` is not told: ``$COMANWALK_LOOP`` or
    ``"kernel"``."""
    return os.environ.get("COMANWALK_LOOP", "kernel") or "kernel"


def _inv_tf(pos, orn):
    return pb.invertTransform(pos, orn)


class World:
    """One PyBullet DIRECT client with COMAN loaded (one per process)."""

    def __init__(self, camera_staff: bool = False, visual: bool = False):
        """``visual``: load the robot's visual shapes (for rendering); a world that only
        simulates skips them."""
        self.camera_staff = camera_staff
        self.visual = visual
        self.cid = pb.connect(pb.DIRECT)
        self.pid = os.getpid()
        self.body = -1
        self.mass_kg = model.total_mass_kg(camera_staff)
        self.masses = np.array([lk.mass_kg for lk in model.links(camera_staff)])
        self._capi = None  # (C handle, status codes, q indices, u indices) once found
        self._capi_error = ""  # why the compiled loop cannot run on this world

    def close(self) -> None:
        if self.cid >= 0 and pb.isConnected(self.cid):
            pb.disconnect(self.cid)
        self.cid = -1

    # -- world construction -------------------------------------------------------------
    def rebuild(
        self, timestep_s: float, ground: GroundConfig | None = None, all_shapes: bool = False
    ) -> None:
        """Fresh world: reset, reload the robot, zero PyBullet's own damping and motors.

        With ``ground.model == "pybullet"`` a ground plane is added and PyBullet's compliant
        contact acts between it and the two sole boxes only. With the corner ground the
        robot is loaded without its collision shapes (nothing may collide with it) and,
        unless the world renders, without its visual shapes: neither changes the motion (the
        exact gait set is bit-identical), and the load takes 1.6 ms instead of 12 ms.
        ``all_shapes`` loads both anyway (as before; the bench's reference)."""
        c = self.cid
        pb.resetSimulation(physicsClientId=c)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=timestep_s, deterministicOverlappingPairs=1, physicsClientId=c
        )
        pb.setGravity(0, 0, -model.GRAVITY_MPS2, physicsClientId=c)
        flags = pb.URDF_USE_INERTIA_FROM_FILE
        if not (self.visual or all_shapes):
            flags |= pb.URDF_IGNORE_VISUAL_SHAPES
        if not all_shapes and (ground is None or ground.model != "pybullet"):
            flags |= pb.URDF_IGNORE_COLLISION_SHAPES
        self.body = pb.loadURDF(
            str(model.urdf_path(self.camera_staff)), flags=flags, physicsClientId=c
        )
        b = self.body
        for link in range(-1, model.N_JOINTS):
            pb.changeDynamics(
                b,
                link,
                linearDamping=0.0,
                angularDamping=0.0,
                jointDamping=0.0,
                physicsClientId=c,
            )
            pb.setCollisionFilterGroupMask(b, link, 0, 0, physicsClientId=c)
        self.joint_ids = list(range(model.N_JOINTS))
        pb.setJointMotorControlArray(
            b,
            self.joint_ids,
            pb.VELOCITY_CONTROL,
            forces=[0.0] * model.N_JOINTS,
            physicsClientId=c,
        )
        self.plane = -1
        if ground is not None and ground.model == "pybullet":
            col = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
            self.plane = pb.createMultiBody(0, col, physicsClientId=c)
            contact = dict(
                lateralFriction=ground.friction_coefficient,
                spinningFriction=0.0,
                rollingFriction=0.0,
                contactStiffness=ground.normal_stiffness_n_per_m,
                contactDamping=ground.normal_damping_ns_per_m,
                physicsClientId=c,
            )
            pb.changeDynamics(self.plane, -1, **contact)
            for side in ("L", "R"):
                foot = model.FOOT_LINK_INDEX[side]
                pb.setCollisionFilterGroupMask(b, foot, 1, 1, physicsClientId=c)
                pb.changeDynamics(b, foot, **contact)
        info = pb.getDynamicsInfo(b, -1, physicsClientId=c)
        self.base_inertial = (info[3], info[4])  # CoM frame in the Waist link frame

    def set_state(self, base_pos, base_rot, q) -> None:
        """Place the Waist link frame and the joints; all velocities zero."""
        orn = matrix_quaternion(base_rot)
        com_pos, com_orn = pb.multiplyTransforms(list(base_pos), list(orn), *self.base_inertial)
        pb.resetBasePositionAndOrientation(self.body, com_pos, com_orn, physicsClientId=self.cid)
        pb.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)
        for j in self.joint_ids:
            pb.resetJointState(self.body, j, float(q[j]), 0.0, physicsClientId=self.cid)

    def base_link_pose(self):
        """Waist link-frame pose (position, quaternion) in the world frame."""
        pos, orn = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.cid)
        return pb.multiplyTransforms(pos, orn, *_inv_tf(*self.base_inertial))

    def com(self) -> np.ndarray:
        """Whole-body CoM, world frame [m]."""
        c = self.cid
        pos, _ = pb.getBasePositionAndOrientation(self.body, physicsClientId=c)
        ls = pb.getLinkStates(self.body, self.joint_ids, physicsClientId=c)
        pts = np.array([pos] + [s[0] for s in ls])
        return weighted_mean_rows(self.masses, pts)

    # -- one trial ----------------------------------------------------------------------
    def run(
        self,
        traj: JointTrajectory,
        cfg: SimConfig = SimConfig(),
        traces: bool = False,
        loop: str | None = None,
    ) -> TrialResult:
        """Simulate one trial; never raises for physical failures (they become falls).

        ``loop`` picks the implementation of the step loop: ``"kernel"`` (the compiled loop
        of :mod:`comanwalk.sim.kernel`, the default for the corner ground) or ``"reference"``
        (:meth:`_loop_reference`, which the kernel reproduces bit for bit; also used for the
        ``pybullet`` ground model and when the C API is unavailable). ``None``: the
        ``COMANWALK_LOOP`` environment variable, else ``"kernel"``."""
        t_wall = time.perf_counter()
        loop = default_loop() if loop is None else loop
        if loop not in LOOPS:
            raise ValueError(f"loop must be one of {LOOPS}, got {loop!r}")
        if loop == "kernel" and cfg.ground.model == "corners":
            find_capi(self)
        result = TrialResult()
        setup = self._setup(traj, cfg)
        if isinstance(setup, str):
            result.status = "infeasible"
            result.fell = True
            result.fall_reason = "trial longer than the simulation-step budget"
            result.error = setup
            return result
        sched, act, log_fz, servo_u, qm_ref, corners, feet, non_foot = setup
        engine_ground = self.plane >= 0
        if self._use_kernel(loop, engine_ground):
            end = run_compiled(
                self, cfg, act, traces, sched, log_fz, servo_u, qm_ref, corners, feet, non_foot
            )
        else:
            end = self._loop_reference(
                cfg, act, traces, sched, log_fz, servo_u, qm_ref, corners, feet, non_foot
            )
        com_end = self.com() if np.isfinite(end.y).all() else None
        measure(
            result,
            end,
            traj=traj,
            cfg=cfg,
            sched=sched,
            act=act,
            log_fz=log_fz,
            com_end=com_end,
            mass_kg=self.mass_kg,
            corner_ground=not engine_ground,
        )
        result.wall_time_s = time.perf_counter() - t_wall
        return result

    def _setup(self, traj: JointTrajectory, cfg: SimConfig):
        """A fresh world in the trial's initial state and what both loops take: (schedule,
        actuators, foot-force log, servo input, integral reference, sole corners, feet,
        non-foot links); or, for a trial longer than ``cfg.max_steps``, why not (a str)."""
        self.rebuild(cfg.timestep_s, cfg.ground)
        n_total = trial_steps(traj, cfg)[1]
        if n_total > cfg.max_steps:
            return f"needs {n_total} steps, budget is sim.max_steps = {cfg.max_steps}"
        sched = make_schedule(traj, cfg, cfg.actuators.compensated)
        q_ref, tau_ff = sched.q_ref, sched.tau_ff

        # Initial state: the first reference, soles at their standing penetration.
        sink = self.mass_kg * model.GRAVITY_MPS2 / (8 * cfg.ground.normal_stiffness_n_per_m)
        sink += traj.sole_height_m - cfg.sole_height_m  # soles on the ground if plan ≠ robot
        base0 = np.array(traj.base_pos[0], dtype=float) - [0.0, 0.0, sink]
        act = SeriesElasticActuators(cfg.actuators, cfg.timestep_s)
        if cfg.start == "rest":  # the whole robot's equilibrium on its servos
            pos0, rot0, q0, _ = rest_state(
                act, q_ref[0], tau_ff[0], base0, traj.base_rot0, cfg.camera_staff, n_total
            )
            self.set_state(pos0, rot0, q0)
        else:
            self.set_state(base0, traj.base_rot0, q_ref[0])
            act.reset(q_ref[0], tau_ff[0], log_steps=n_total)
        servo_u = act.servo_input(q_ref, sched.dq_ref, tau_ff, sched.dtau_ff)
        qm_ref = act.motor_reference(q_ref, tau_ff) if cfg.actuators.ki_nm_per_rad_s else None

        log_fz = np.zeros((n_total, 2))  # normal force of each foot (L, R) per step [N]
        feet = [model.FOOT_LINK_INDEX["L"], model.FOOT_LINK_INDEX["R"]]
        corners = [(float(x), float(y), -cfg.sole_height_m) for x, y, _ in model.SOLE_CORNERS_M]
        non_foot = [j for j in self.joint_ids if j not in feet]
        return sched, act, log_fz, servo_u, qm_ref, corners, feet, non_foot

    def run_probe(
        self, traj: JointTrajectory, cfg: SimConfig, probe: Probe, loop: str | None = None
    ) -> LoopEnd:
        """Run a trial's steps with ``probe`` (:class:`Probe`): capture the whole state
        (:class:`FullState`) at the start of chosen steps, start from a captured state
        instead of the trial's own start, stop early. The steps are the trial's (same
        schedule, same actuators and ground); only the corner ground is supported. Returns
        the loop's end (``fell``, ``reason``, ``k``); the trial's measures are not taken (a
        run that starts mid-trial has no walk start).

        ``loop`` as in :meth:`run`: the compiled loop (:func:`run_probe_compiled`, the same
        states bit for bit) for a probe that stops before the end hold's rest samples, else
        the reference loop.

        Raises:
            ValueError: the pybullet ground, or a trial longer than ``cfg.max_steps``.
        """
        if cfg.ground.model != "corners":
            raise ValueError("run_probe needs the corner ground (ground.model = 'corners')")
        if probe.start is not None and probe.stop is not None and probe.stop <= probe.start.k:
            raise ValueError(f"run_probe: stop {probe.stop} is not after the start {probe.start.k}")
        loop = default_loop() if loop is None else loop
        if loop not in LOOPS:
            raise ValueError(f"loop must be one of {LOOPS}, got {loop!r}")
        if loop == "kernel":
            find_capi(self)
        setup = self._setup(traj, cfg)
        if isinstance(setup, str):
            raise ValueError(setup)
        sched, act, log_fz, servo_u, qm_ref, corners, feet, non_foot = setup
        early = probe.stop is not None and probe.stop < sched.k_rest0
        if self._use_kernel(loop, False) and early:
            return run_probe_compiled(
                self, cfg, act, sched, log_fz, servo_u, qm_ref, corners, feet, non_foot, probe
            )
        return self._loop_reference(
            cfg, act, False, sched, log_fz, servo_u, qm_ref, corners, feet, non_foot, probe
        )

    def capture(self, k: int, act: SeriesElasticActuators, anchors) -> FullState:
        """The whole state at the start of step ``k`` (:class:`FullState`)."""
        c, b = self.cid, self.body
        pos, orn = pb.getBasePositionAndOrientation(b, physicsClientId=c)
        vel, omega = pb.getBaseVelocity(b, physicsClientId=c)
        js = pb.getJointStates(b, self.joint_ids, physicsClientId=c)
        return FullState(
            k=int(k),
            base_pos=np.array(pos, dtype=float),
            base_orn=np.array(orn, dtype=float),
            base_vel=np.array(vel, dtype=float),
            base_omega=np.array(omega, dtype=float),
            q=np.array([s[0] for s in js], dtype=float),
            dq=np.array([s[1] for s in js], dtype=float),
            motor=np.array(act.s, dtype=float),
            integral=np.array(act.integral, dtype=float),
            current=np.array(act.current, dtype=float),
            anchors=tuple(None if a is None else (float(a[0]), float(a[1])) for a in anchors),
        )

    def restore(self, state: FullState, act: SeriesElasticActuators, anchors: list) -> None:
        """Put the world, ``act`` and the corner ``anchors`` (in place) in ``state``."""
        c, b = self.cid, self.body
        pb.resetBasePositionAndOrientation(
            b, state.base_pos.tolist(), state.base_orn.tolist(), physicsClientId=c
        )
        pb.resetBaseVelocity(
            b, state.base_vel.tolist(), state.base_omega.tolist(), physicsClientId=c
        )
        for j in self.joint_ids:
            pb.resetJointState(b, j, float(state.q[j]), float(state.dq[j]), physicsClientId=c)
        act.s = np.array(state.motor, dtype=float)
        act.integral = np.array(state.integral, dtype=float)
        act.current = np.array(state.current, dtype=float)
        anchors[:] = [None if a is None else (float(a[0]), float(a[1])) for a in state.anchors]

    def _use_kernel(self, loop: str, engine_ground: bool) -> bool:
        return loop == "kernel" and not engine_ground and self._capi is not None

    def _loop_reference(
        self, cfg, act, traces, sched, log_fz, servo_u, qm_ref, corners, feet, non_foot, probe=None
    ) -> LoopEnd:
        """The step loop in Python: the specification the compiled loop reproduces bit for
        bit (per step: read the state, the corner contacts of eqs. (2)–(3), a push, the
        actuators of eq. (1), the bookkeeping, the fall checks, one engine step). Its hot
        loop is written out inline on purpose (a call per corner costs ~10 % of a trial)."""
        c, b = self.cid, self.body
        dt = cfg.timestep_s
        gcfg = cfg.ground
        engine_ground = self.plane >= 0
        n_total, k_walk, k_td = sched.n_total, sched.k_walk, sched.k_td
        q_ref, swing_code, push_at = sched.q_ref, sched.swing_code, sched.push_at
        push_forces, checks, plan_base_y = sched.push_forces, sched.checks, sched.plan_base_y
        check_i = 0
        foot_err = 0.0 if checks else float("nan")
        step_err = 0.0 if checks else float("nan")
        lifts, lift_i = sched.lifts, 0
        slide = 0.0 if lifts else float("nan")
        foot_anchor: list = [None, None]  # where each planted foot's stance began (x, y)
        max_swing = 0.0 if sched.windows else float("nan")
        anchors: list = [None] * 8
        torques = pb.TORQUE_CONTROL
        get_js = pb.getJointStates
        get_ls = pb.getLinkStates
        apply_f = pb.applyExternalForce
        apply_t = pb.applyExternalTorque
        set_motors = pb.setJointMotorControlArray
        step_sim = pb.stepSimulation
        quat_mat = pb.getMatrixFromQuaternion
        world = pb.WORLD_FRAME
        joint_ids = self.joint_ids
        inv_inertial = _inv_tf(*self.base_inertial)
        rec: dict[str, list] = {} if traces else None
        if traces:
            for key in (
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
            ):
                rec[key] = []

        com_start = com_td = None
        rest = RestCheck(sched, cfg)
        fell, reason, k_fall = False, "", -1
        max_drift = max_yaw = max_tilt = 0.0
        fz_feet = [0.0, 0.0]
        corner_fz = [0.0] * 8
        corner_xy = [(0.0, 0.0)] * 8
        slip = [0.0] * 8
        min_margin = math.inf
        cop_acc = [0.0, 0.0, 0.0]
        k = k_begin = 0
        k_stop, capture = n_total, frozenset()
        if probe is not None:  # run_probe: start from a captured state, capture, stop early
            capture = frozenset(probe.capture)
            if probe.stop is not None:
                k_stop = min(n_total, probe.stop + 1)
            if probe.start is not None:
                k_begin = probe.start.k
                self.restore(probe.start, act, anchors)
        for k in range(k_begin, k_stop):
            if capture and k in capture:
                probe.states[k] = self.capture(k, act, anchors)
            if probe is not None and k == probe.stop:
                break
            if k == k_walk:
                com_start = self.com()
            if k == k_td:
                com_td = self.com()
            if rest.due(k) and rest.sample(k, self.com()):
                k -= 1  # at rest: step k is not simulated
                break
            js = get_js(b, joint_ids, physicsClientId=c)
            yl = [s[0] for s in js]
            yl += [s[1] for s in js]
            y = np.array(yl)
            ls = get_ls(
                b, feet, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=c
            )
            cop_acc[0] = cop_acc[1] = cop_acc[2] = 0.0
            if engine_ground:
                self._engine_contacts(feet, fz_feet, corner_fz, cop_acc, ls if traces else None)
            for fi in (0, 1) if not engine_ground else ():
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
                    cop_acc[0] += px * fz
                    cop_acc[1] += py * fz
                    cop_acc[2] += fz
                fz_feet[fi] = fz_t
                if fz_t > 0.0 or fx_t != 0.0 or fy_t != 0.0:
                    apply_f(
                        b,
                        feet[fi],
                        (fx_t, fy_t, fz_t),
                        (pcx, pcy, pcz),
                        world,
                        physicsClientId=c,
                    )
                    apply_t(b, feet[fi], (tx, ty, tz), world, physicsClientId=c)
            if cfg.pushes and push_at[k] >= 0:
                bcom = pb.getBasePositionAndOrientation(b, physicsClientId=c)[0]
                apply_f(b, -1, push_forces[push_at[k]], bcom, world, physicsClientId=c)
            tau = act.step_link(y, servo_u[k], None if qm_ref is None else qm_ref[k])
            set_motors(b, joint_ids, torques, forces=tau.tolist(), physicsClientId=c)
            log_fz[k, 0] = fz_feet[0]
            log_fz[k, 1] = fz_feet[1]
            code = swing_code[k]
            if code:
                f = fz_feet[0] if code == 1 else fz_feet[1]
                if f > max_swing:
                    max_swing = f
            if k == k_walk and lifts:
                foot_anchor = [ls[0][4][:2], ls[1][4][:2]]
            while lift_i < len(lifts) and lifts[lift_i][0] <= k:
                fi = lifts[lift_i][1]
                a = foot_anchor[fi]
                if a is not None:
                    lp = ls[fi][4]
                    slide = max(slide, math.hypot(lp[0] - a[0], lp[1] - a[1]))
                    foot_anchor[fi] = None
                lift_i += 1
            while check_i < len(checks) and checks[check_i][0] <= k:
                _, side, x_plan, y_plan, sx_plan, sy_plan = checks[check_i]
                fi = 0 if side == "L" else 1
                lp, op = ls[fi][4], ls[1 - fi][4]
                foot_err = max(foot_err, math.hypot(lp[0] - x_plan, lp[1] - y_plan))
                ex = (lp[0] - op[0]) - (x_plan - sx_plan)
                ey = (lp[1] - op[1]) - (y_plan - sy_plan)
                step_err = max(step_err, math.hypot(ex, ey))
                foot_anchor[fi] = lp[:2]
                check_i += 1
            if traces and k % cfg.trace_every == 0:
                bp, bo = pb.getBasePositionAndOrientation(b, physicsClientId=c)
                lpos, lorn = pb.multiplyTransforms(bp, bo, *inv_inertial)
                rec["t"].append(k * dt)
                rec["base_pos"].append(lpos)
                rec["base_rpy"].append(pb.getEulerFromQuaternion(lorn))
                rec["base_quat"].append(lorn)
                rec["com"].append(self.com())
                fzs = cop_acc[2]
                rec["cop"].append(
                    (cop_acc[0] / fzs, cop_acc[1] / fzs) if fzs > 0 else (math.nan, math.nan)
                )
                rec["q"].append(y[:15])
                rec["qm"].append(act.qm.copy())
                rec["q_ref"].append(q_ref[k])
                rec["foot_fz"].append(tuple(fz_feet))
                rec["corner_fz"].append(tuple(corner_fz))
                rec["foot_pos"].append((ls[0][4], ls[1][4]))
                rec["tau_m"].append(act.tau_m.copy())
            if k % cfg.fall_check_every == 0:
                reason, lpos, rpy, tilt = self._check(y, non_foot, inv_inertial, cfg)
                if reason:
                    fell, k_fall = True, k
                    break
                max_yaw = max(max_yaw, abs(rpy[2]))
                max_drift = max(max_drift, abs(lpos[1] - plan_base_y[k]))
                max_tilt = max(max_tilt, tilt)
                if not engine_ground and cop_acc[2] > 0.0:
                    pts = [corner_xy[i] for i in range(8) if corner_fz[i] > 0.0]
                    m = support_margin(cop_acc[0] / cop_acc[2], cop_acc[1] / cop_acc[2], pts)
                    if m < min_margin:
                        min_margin = m
            step_sim(physicsClientId=c)
        if not fell and k_walk <= k:
            slide = slide_to_end(slide, foot_anchor, (ls[0][4], ls[1][4]))  # still planted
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
            max_drift=max_drift,
            max_yaw=max_yaw,
            max_tilt=max_tilt,
            min_margin=min_margin,
            slip=slip,
            corner_fz=corner_fz,
            corner_xy=corner_xy,
            y=y,
            foot_err=foot_err,
            step_err=step_err,
            planted_slide=slide,
            max_swing=max_swing,
            check_i=check_i,
            rec=rec,
        )

    def _engine_contacts(self, feet, fz_feet, corner_fz, cop_acc, link_states) -> None:
        """Per-foot normal forces (and CoP sums) of PyBullet's own contact, from the last
        step's contact points; with ``link_states`` (traces on) each point is also credited
        to the sole corner of its quadrant."""
        fz_feet[0] = fz_feet[1] = 0.0
        for i in range(8):
            corner_fz[i] = 0.0
        for cp in pb.getContactPoints(self.body, self.plane, physicsClientId=self.cid):
            link, pos, fn = cp[3], cp[5], cp[9]
            fi = 0 if link == feet[0] else 1
            fz_feet[fi] += fn
            cop_acc[0] += pos[0] * fn
            cop_acc[1] += pos[1] * fn
            cop_acc[2] += fn
            if link_states is None:
                continue
            st = link_states[fi]
            local = pb.multiplyTransforms(*pb.invertTransform(st[4], st[5]), pos, (0, 0, 0, 1))[0]
            ci = (0 if local[0] > 0.03 else 3) if local[1] > 0 else (1 if local[0] > 0.03 else 2)
            corner_fz[4 * fi + ci] += fn

    def _check(self, y, non_foot, inv_inertial, cfg: SimConfig):
        """Fall test: (reason or "", Waist position, Waist roll-pitch-yaw, Waist tilt)."""
        c, b = self.cid, self.body
        nan3 = (math.nan,) * 3
        if not np.isfinite(y).all() or np.abs(y).max() > 1e3:
            return "numerical blow-up", nan3, nan3, math.nan
        bp, bo = pb.getBasePositionAndOrientation(b, physicsClientId=c)
        if not all(math.isfinite(x) for x in bp + bo):
            return "numerical blow-up", nan3, nan3, math.nan
        lpos, lorn = pb.multiplyTransforms(bp, bo, *inv_inertial)
        rpy = pb.getEulerFromQuaternion(lorn)
        rz = pb.getMatrixFromQuaternion(lorn)[8]
        tilt = math.acos(max(-1.0, min(1.0, rz)))
        if lpos[2] < cfg.min_pelvis_height_m:
            return f"pelvis too low ({lpos[2]:.3f} m)", lpos, rpy, tilt
        if tilt > cfg.max_trunk_tilt_rad:
            return f"trunk tilted {tilt:.2f} rad", lpos, rpy, tilt
        for j, st in zip(
            non_foot,
            pb.getLinkStates(b, non_foot, computeForwardKinematics=1, physicsClientId=c),
            strict=True,
        ):
            if st[4][2] < cfg.min_link_height_m:
                return f"{model.LINK_NAMES[j + 1]} below ground", lpos, rpy, tilt
        return "", lpos, rpy, tilt


_WORLDS: dict[bool, World] = {}


def get_world(camera_staff: bool = False) -> World:
    """This process's :class:`World` (created on first use, in this process)."""
    w = _WORLDS.get(camera_staff)
    if w is None or w.pid != os.getpid():
        w = World(camera_staff)
        _WORLDS[camera_staff] = w
    return w


def simulate(
    traj: JointTrajectory,
    cfg: SimConfig = SimConfig(),
    traces: bool = False,
    loop: str | None = None,
):
    """Run one trial in this process's world (``loop``: see :meth:`World.run`)."""
    return get_world(cfg.camera_staff).run(traj, cfg, traces=traces, loop=loop)


def warm_up(camera_staff: bool = False) -> str:
    """Create this process's world and load (or compile, the first time on a machine) the
    compiled step loop, so that no trial pays for either: a worker calls it when its pool
    starts. Simulates 10 ms of standing. Returns the loop that trials will use
    (``"kernel"``, or ``"reference"`` with the reason the kernel cannot run)."""
    from comanwalk.gait.planner import standing_trajectory

    world = get_world(camera_staff)
    if default_loop() != "kernel":
        return default_loop()
    traj = standing_trajectory(0.01, camera_staff=camera_staff)
    world.run(traj, SimConfig(camera_staff=camera_staff, settle_s=0.0))
    if world._capi is None:
        return f"reference ({world._capi_error})"
    return "kernel"


__all__ = [
    "World",
    "get_world",
    "simulate",
    "warm_up",
]
