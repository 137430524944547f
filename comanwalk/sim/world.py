"""The PyBullet world: COMAN on the paper's compliant ground, tracking timed joint references
(paper §2.2).

One :class:`World` holds one PyBullet DIRECT client, created in the process that uses it
(never shared or pickled); :func:`get_world` keeps one per process and it is reused across
trials. Before every trial the world is rebuilt (``resetSimulation`` + reload), so a
trial's result never depends on what the client simulated before.

A trial's steps run in one of two step loops with the same stages (``docs/design.md``
"Step loop"): the compiled loop (:mod:`comanwalk.sim.compiled`, :mod:`comanwalk.sim.kernel`)
or the reference loop in Python (:mod:`comanwalk.sim.reference`). Per step they read the
state, compute the corner contact forces of eqs. (2)–(3) (:mod:`comanwalk.physics.ground`)
and apply them as one force and one torque per foot at the foot's CoM, advance the motor
states of eq. (1) (:mod:`comanwalk.physics.actuators`) and apply the spring torques to the
joints, do the bookkeeping and the fall checks, and step PyBullet.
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

import os
import time

import numpy as np

from comanwalk.exact import matrix_quaternion, weighted_mean_rows
from comanwalk.gait.trajectory import JointTrajectory
from comanwalk.outcome.result import TrialResult
from comanwalk.physics.actuators import SeriesElasticActuators
from comanwalk.physics.ground import GroundConfig
from comanwalk.robot import model
from comanwalk.sim._pybullet import pb
from comanwalk.sim.compiled import find_capi, run_compiled, run_probe_compiled
from comanwalk.sim.config import SimConfig
from comanwalk.sim.measures import LoopEnd, measure
from comanwalk.sim.reference import run_reference
from comanwalk.sim.schedule import make_schedule, trial_steps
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
        (:func:`comanwalk.sim.reference.run_reference`, which the kernel reproduces bit for
        bit; also used for the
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
            end = run_reference(
                self, cfg, act, traces, sched, log_fz, servo_u, qm_ref, corners, feet, non_foot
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
        return run_reference(
            self, cfg, act, False, sched, log_fz, servo_u, qm_ref, corners, feet, non_foot, probe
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
