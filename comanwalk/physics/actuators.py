"""Series-elastic actuators with decentralized motor PID, eq. (1) of the paper (pure numpy).

Every one of the 15 joints carries a motor (reflected inertia J, viscous damping B_m) that
drives the link through a spring K_s with a parallel damper B_s:

.. math::

    M\\ddot q + C\\dot q + G = K_s (q_m - q) + B_s (\\dot q_m - \\dot q)

    J \\ddot q_m + B_m \\dot q_m + K_s (q_m - q) + B_s (\\dot q_m - \\dot q) = \\tau_m

The first line is the multibody side, integrated by PyBullet: the simulator applies the
spring torque returned by :meth:`SeriesElasticActuators.step` as the joint torque. The
second line is integrated here (semi-implicit Euler at the simulator's timestep).

* **Series-elastic joints** (the six leg pitch joints, WaistSag, WaistYaw): K_s = 400
  N·m/rad, B_s = 0.5 N·m·s/rad (:mod:`comanwalk.robot.model`).
* **Stiff joints** (HipLat, HipYaw, AnkLat, WaistLat) carry the same motor and harmonic
  drive, and the drive's reflected inertia (0.139 kg·m², 35–48× the link side at the ankle
  and hip yaw) matters. PyBullet has no armature, and adding the inertia to a link's
  inertia tensor would wrongly resist whole-body rotation on a floating base. So a stiff
  joint is modelled exactly like an SEA whose spring is the harmonic drive's torsional
  stiffness (1.05e4 N·m/rad, the middle of the source's 8.4e3–1.3e4) with a small damper.
* **Decentralized PID** on each motor position (the paper's "decentralized PID"):
  τ_m = sat(K_p (q_m,ref − q_m) + K_d (q̇_m,ref − q̇_m) + K_i ∫(q_m,ref − q_m) dt + τ_ff),
  saturated at ±50 N·m (an assumption: the URDF's value, marked fake by its authors). The
  link servo puts the same PID on the link positions instead (below).
* **Servo** (``ActuatorConfig.servo``, one of :data:`SERVOS`):

  - ``"paper"`` — the paper's servo (§3, §5): a decentralized PID on the *motor* positions
    with q_m,ref = q_ref and q̇_m,ref = q̇_ref, no torque feed-forward and no compensation of
    the springs. The paper says its joint controller "does not include the dynamic effect
    of the springs" and names link-position control as future work (§5); under load the
    springs deflect by τ/K_s and the links sag below their references. Default.
  - ``"compensated"`` — an extension, not the paper's: τ_ff, the quasi-static torque the
    joint must carry in the planned support, is added to the motor torque and the motor
    reference is pre-deflected, q_m,ref = q_ref + τ_ff / K_s, so that the spring, not a
    position error, carries the load and the link settles on its reference. Its D term
    tracks the derivative of that reference, q̇_m,ref = q̇_ref + τ̇_ff / K_s; without it the
    D term resists every change of pre-deflection with time constant ≈ K_d / K_p.
  - ``"link"`` — an extension, the link-position servo the paper proposes in §5
    ("designing the servo controllers to control the link positions"): the PID acts on the
    link angle q (on COMAN the link encoder across the spring), and the motor is driven
    so that the link tracks q_ref. No model feed-forward: the load is found by feedback.

  K_i (``ki_nm_per_rad_s``): the paper says PID and prints no gains; the value used is
  chosen by a standing-drift and tracking study (``python -m comanwalk.tools.bench_servo``,
  README "The servo").

**The link servo, derived from eq. (1).** Take one series-elastic joint and lump what the
rest of the robot does to its link (the M q̈ + C q̇ + G of the other joints, the ground) into
a load torque τ_L [N·m]; with the deflection δ = q_m − q [rad] the two lines of eq. (1) read

.. math::

    I \\ddot q = \\tau_s + \\tau_L, \\qquad \\tau_s = K_s \\delta + B_s \\dot\\delta

    J \\ddot q_m + B_m \\dot q_m + \\tau_s = \\tau_m

The link is moved by the spring torque τ_s alone, so a link-position PID must command a
spring torque, τ_d = K_p e + K_d ė + K_i ∫e dt with e = q_ref − q (decentralized: the PID
stands in for the unknown load of each joint). The spring delivers τ_d at the deflection
δ_d = τ_d / K_s, and the motor is taken there by the paper's motor PD acting on the
deflection error, with the quasi-static motor torque τ_d (at rest the second line is
τ_m = τ_s) as feed-forward: τ_m = τ_d + K_p (δ_d − δ) − K_d δ̇. Collected,

.. math::

    \\tau_m = G \\big(K_p e + K_d \\dot e + K_i \\textstyle\\int e\\,dt\\big)
              - K_p (q_m - q) - K_d (\\dot q_m - \\dot q), \\qquad G = 1 + K_p / K_s

the paper's motor PD tracking the moving motor reference q_m,ref = q + (1/K_s + 1/K_p) τ_d,
q̇_m,ref = q̇: the measured link plus the deflection that makes the spring deliver τ_d plus
the motor's own servo sag under it. (K_l, if set, adds to the link PID's derivative gain:
τ_d gets (K_d + K_l) ė.)

*Torque limit.* At rest τ_m = τ_s, so the spring can hold no more than the motor's limit:
the PID's demand is saturated, |τ_d| ≤ τ_max, before it enters the deflection loop (the
set-point limit that is the usual anti-windup of a cascade; τ_m is then saturated as with
every servo). Without it a demand beyond the limit holds the motor in saturation, the
deflection loop no longer damps the link, and the joint falls into a bang-bang oscillation
(measured walking at 0.15 m/s, steps of 5, 10 and 14 cm: motors saturated in 50, 23 and 7 %
of the steps, 6, 5 and 3 % with the limit). Below the limit the law is linear; on one
joint:

* at rest τ_m = τ_s = K_s δ, so K_s δ = τ_d: the spring carries what the PID asks for; a
  constant load is held with ∫e constant, hence e = 0 — the link on its reference, the
  spring deflected by −τ_L / K_s (the paper servo with K_i leaves the link τ_L / K_s off);
  without K_i the link error is −τ_L / K_p (link stiffness K_p, where the paper servo gives
  K_s K_p / (K_s + K_p), 286 N·m/rad);
* the paper servo, τ_m = K_p (e − δ) + K_d (ė − δ̇) + K_i ∫(e − δ) dt, has the same form with
  link gains K_s K_p / (K_s + K_p) and K_s K_d / (K_s + K_p) and its integral on the motor
  error: the link servo is the same PID measuring the link instead of the motor;
* the direct law τ_m = K_p e + K_d ė + K_i ∫e is not usable: with B_s ≈ 0 its closed loop,
  J I s⁴ + B_m I s³ + K_s (J + I) s² + K_s (B_m + K_d) s + K_s K_p (K_i = 0), is stable only
  for K_d < B_m I / J (0.43 N·m·s/rad for I = 0.3 kg·m²), because the link is damped only
  through the spring. The motor-side K_d δ̇ of the deflection loop is what damps it.

*Gains.* The link servo uses the servo's own K_p, K_d, K_i (``kp_nm_per_rad``,
``kd_nms_per_rad``, ``ki_nm_per_rad_s``) in its link PID and K_p, K_d in its deflection
loop. Criterion: one set of PID gains for every servo, so that the paper and link servos
differ only in what their PID measures and a comparison isolates link-position control;
not chosen from any walking result. They are accepted because the design model
(:func:`closed_loop_model`: one joint of eq. (1) with COMAN's J, B_m, K_s, B_s, a link inertia
I from 0.005 to 10 kg·m², free or loaded by an upright-pendulum gravity stiffness
k_g = I g / l with l = 0.42 m, the standing CoM's height above the ankles) is stable
everywhere with every closed-loop damping ratio ≥ 0.03 (worst: the link's mode on its
spring, ζ ≈ 0.04 at I ≈ 0.3 kg·m²), and so is its discretization at the simulator's 0.25 ms
(``tests/physics/test_link_servo.py``). On the same model the paper servo loses stability
at the heaviest pendulum (I = 10 kg·m², k_g = 234 N·m/rad, close to the 286 N·m/rad it gives
the link between its integral's corner and the spring mode).

*Stiff joints.* The harmonic drive's deflection (≤ 5 mrad at the 50 N·m limit) has no
sensor and the link is the motor to within it, so ``"link"`` means the paper's motor servo
there, bit for bit (feeding back the stiff drive's link side would only excite its fast mode).

Energy (:meth:`SeriesElasticActuators.energy`): the positive motor mechanical work
∫ Σ max(0, τ_m q̇_m) dt and the copper losses ∫ Σ R (τ_m / (N K_t))² dt of the RBE 1211
windings behind the 100:1 drives (R = 0.664 Ω, K_t = 0.041 N·m/A).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comanwalk.errors import ConfigError
from comanwalk.robot import model

#: Servo laws: the paper's motor-position PID and comanwalk's two extensions, the
#: spring-compensating servo and the link-position servo.
SERVOS = ("paper", "compensated", "link")
#: Motor drives: an ideal torque source, or COMAN's voltage-driven BLDC motor (the module
#: docstring, "Drive").
DRIVES = ("torque", "voltage")
#: The torque drive as comanwalk ran it before the voltage drive, now an extension: the
#: ideal torque source with the gains chosen for it (K_d 150 N·m·s/rad, K_i 1000 N·m/(rad·s),
#: the D terms on the rate error): ``ActuatorConfig(**TORQUE_DRIVE)``.
TORQUE_DRIVE = {
    "drive": "torque",
    "kd_nms_per_rad": 150.0,
    "ki_nm_per_rad_s": 1000.0,
    "velocity_feedforward": True,
}
#: Help text of every command's ``--servo`` option.
SERVO_HELP = (
    "Joint servo: 'paper' (the paper's motor-position PID), 'compensated' "
    "(an extension: gravity feed-forward and spring pre-deflection) or 'link' (an "
    "extension: the PID on the link angles, the paper's §5 proposal). Sets "
    "sim.actuators.servo."
)


@dataclass(frozen=True)
class ActuatorConfig:
    """Actuator and servo parameters (joint side of the 100:1 drives).

    Attributes:
        spring_stiffness_nm_per_rad: K_s of the series-elastic joints.
        spring_damping_nms_per_rad: B_s of the series-elastic joints.
        drive_stiffness_nm_per_rad: harmonic-drive stiffness used as K_s of stiff joints.
        drive_damping_nms_per_rad: B_s of stiff joints.
        motor_inertia_kgm2: J, reflected rotor + wave-generator inertia.
        motor_damping_nms_per_rad: B_m, reflected viscous friction.
        kp_nm_per_rad: motor-position proportional gain [N·m/rad]; with the voltage drive
            the demand per radian, i.e. K_p R / (ρ K_t) = 162 V/rad for 1000 N·m/rad (the
            same stall stiffness). 1000: the walking prototype of the design notes.
        kd_nms_per_rad: motor-velocity gain [N·m·s/rad] (× 0.162 V/(N·m) with the voltage
            drive). 100 (16.2 V·s/rad), chosen for the default voltage drive with the D term
            on the measured rate by ``python -m comanwalk.tools.bench_servo --drive voltage
            --no-velocity-ff`` (its K_d rule: the best walking tracking among the gains that
            stand 5 s without drift or oscillation; below 100 the standing pitch oscillates).
            The torque drive's runs used 150.
        ki_nm_per_rad_s: integral gain on the motor position error [N·m/(rad·s)]. 0 for the
            default voltage drive (the same study's K_i rule: no K_i lowers its walking
            tracking error by 10 %; the first author's later simulator is a PD too). The
            torque drive's runs used 1000 (the rule's choice there, K_d 150). With the link
            servo K_p, K_d and K_i are the gains of the PID on the link error of the
            series-elastic joints (module docstring).
        link_damping_nms_per_rad: K_l, a velocity gain on the link side,
            τ_m += K_l (q̇_ref − q̇) on the series-elastic joints: damps the link's
            oscillation on its spring, which a motor-position servo alone damps weakly
            (B_s is tiny). With the link servo it adds to its link PID's K_d.
        torque_limit_nm: motor torque saturation |τ_m| ≤ limit.
        servo: ``"paper"`` (motor-position PID, q_m,ref = q_ref), ``"compensated"`` (τ_ff
            added and the motor reference pre-deflected by τ_ff / K_s: an extension) or
            ``"link"`` (the PID on the link angle of the series-elastic joints, driving the
            motor through a spring-deflection loop: an extension).
        velocity_feedforward: whether the D terms act on the rate error (q̇_ref − q̇, the
            reference rate fed forward) or on the measured rate alone (−q̇: the reference
            rate not fed forward; the default, the form of the first author's later
            simulator of these drives). The paper does not say which (README, "The servo").
        drive: ``"voltage"`` (the default: the demand sets a PWM voltage on COMAN's BLDC
            motor, whose current and back-EMF are simulated, as the paper's simulator models
            the motors, §2.1; module docstring, "Drive") or ``"torque"`` (an extension: the
            demand is the motor torque, an ideal torque source saturated at
            ``torque_limit_nm``; the drive of comanwalk's runs before the voltage drive).
        voltage_limit_v: the voltage drive's supply saturation [V].
        current_limit_a: the voltage drive's current saturation [A]; the motor torque is
            then at most ρ K_t times it (205 N·m for 50 A). The torque drive ignores both,
            the voltage drive ignores ``torque_limit_nm``.
    """

    spring_stiffness_nm_per_rad: float = model.SPRING_STIFFNESS_NM_PER_RAD
    spring_damping_nms_per_rad: float = model.SPRING_DAMPING_NMS_PER_RAD
    drive_stiffness_nm_per_rad: float = model.HARMONIC_DRIVE_STIFFNESS_NM_PER_RAD
    drive_damping_nms_per_rad: float = model.HARMONIC_DRIVE_DAMPING_NMS_PER_RAD
    motor_inertia_kgm2: float = model.MOTOR_INERTIA_KGM2
    motor_damping_nms_per_rad: float = model.MOTOR_DAMPING_NMS_PER_RAD
    kp_nm_per_rad: float = 1000.0
    kd_nms_per_rad: float = 100.0
    ki_nm_per_rad_s: float = 0.0
    link_damping_nms_per_rad: float = 0.0
    torque_limit_nm: float = model.MOTOR_TORQUE_LIMIT_NM
    servo: str = "paper"
    velocity_feedforward: bool = False
    drive: str = "voltage"
    voltage_limit_v: float = model.DRIVE_VOLTAGE_LIMIT_V
    current_limit_a: float = model.DRIVE_CURRENT_LIMIT_A

    @property
    def compensated(self) -> bool:
        """Whether the servo compensates the springs (the extension, not the paper's)."""
        return self.servo == "compensated"

    @property
    def link(self) -> bool:
        """Whether the servo is the link-position servo (an extension, not the paper's)."""
        return self.servo == "link"

    def __post_init__(self):
        if self.servo not in SERVOS:
            raise ConfigError(
                f"sim.actuators.servo must be one of {', '.join(SERVOS)}; got {self.servo!r}"
            )
        if self.drive not in DRIVES:
            raise ConfigError(
                f"sim.actuators.drive must be one of {', '.join(DRIVES)}; got {self.drive!r}"
            )
        for name in (
            "spring_stiffness_nm_per_rad",
            "drive_stiffness_nm_per_rad",
            "motor_inertia_kgm2",
            "torque_limit_nm",
            "voltage_limit_v",
            "current_limit_a",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"sim.actuators.{name} must be a positive number, got {v!r}")
        for name in (
            "spring_damping_nms_per_rad",
            "drive_damping_nms_per_rad",
            "motor_damping_nms_per_rad",
            "kp_nm_per_rad",
            "kd_nms_per_rad",
            "ki_nm_per_rad_s",
            "link_damping_nms_per_rad",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"sim.actuators.{name} must be a non-negative number, got {v!r}")

    def stiffness(self, series_elastic: np.ndarray = model.IS_SERIES_ELASTIC) -> np.ndarray:
        """(15,) K_s per joint [N·m/rad]."""
        return np.where(
            series_elastic, self.spring_stiffness_nm_per_rad, self.drive_stiffness_nm_per_rad
        )

    def damping(self, series_elastic: np.ndarray = model.IS_SERIES_ELASTIC) -> np.ndarray:
        """(15,) B_s per joint [N·m·s/rad]."""
        return np.where(
            series_elastic, self.spring_damping_nms_per_rad, self.drive_damping_nms_per_rad
        )


class SeriesElasticActuators:
    """Motor states and servo loops of a set of joints (eq. 1, motor side).

    The update is linear in the state s = (q_m, q̇_m) except for the torque saturation
    (semi-implicit Euler at a fixed ``dt``, joint by joint):

        τ_m = sat(u_k − (K_p q_m + K_d q̇_m)),  τ_s = K_s (q_m − q) + B_s (q̇_m − q̇),
        q̇_m⁺ = d q̇_m + (dt/J)(τ_m − τ_s),  q_m⁺ = (q_m + dt·d q̇_m) + (dt²/J)(τ_m − τ_s)

    with d = 1 − dt B_m / J. It is written elementwise in the compiled loop's order of
    operations (no matrix products, which BLAS would round by the CPU: :mod:`comanwalk.exact`).

    with y = (q, q̇) the link state and u_k the servo input, which depends on the reference
    only and is precomputed for a whole trajectory by :meth:`servo_input`. On its joints the
    link servo instead computes the PID's spring-torque demand
    τ_d = sat(u_k − K_p q − (K_d + K_l) q̇ + K_i z), z the integral of q_ref − q, and
    τ_m = sat(G τ_d − K_p (q_m − q) − K_d (q̇_m − q̇)) with G = 1 + K_p / K_s (module docstring).

    Args:
        cfg: parameters.
        dt: integration step [s].
        series_elastic: (n,) bool, which joints have the soft spring (default: COMAN's 15).
    """

    def __init__(
        self,
        cfg: ActuatorConfig,
        dt: float,
        series_elastic: np.ndarray = model.IS_SERIES_ELASTIC,
    ):
        self.cfg = cfg
        self.dt = float(dt)
        self.k = cfg.stiffness(series_elastic).astype(float)
        self.b = cfg.damping(series_elastic).astype(float)
        n = self.k.size
        self.n = n
        inv_j = 1.0 / cfg.motor_inertia_kgm2
        decay = 1.0 - self.dt * cfg.motor_damping_nms_per_rad * inv_j
        # Link damping only where a soft spring separates motor and link: a stiff joint's
        # motor already moves with its link, and feeding back the stiff drive's fast link
        # velocity only excites its mode.
        kl = cfg.link_damping_nms_per_rad * np.asarray(series_elastic, dtype=float)
        #: (n,) K_l per joint [N·m·s/rad]: the link damping, zero on the stiff joints.
        self.link_damping = kl
        # Link servo: its joints (the series-elastic ones), the deflection loop's gain
        # G = 1 + K_p/K_s on the PID's demand, and the PID's derivative gain K_d + K_l.
        self.link_joints = np.asarray(series_elastic, dtype=bool) & cfg.link
        #: (n,) the link servo's deflection-loop gain G = 1 + K_p/K_s (1 off its joints).
        self.link_gain = np.where(self.link_joints, 1.0 + cfg.kp_nm_per_rad / self.k, 1.0)
        #: (n,) the link PID's derivative gain K_d + K_l [N·m·s/rad].
        self.link_kd = cfg.kd_nms_per_rad + kl
        # s⁺ = Φ s + Γ v per joint: Φ = [[1, dt·d], [0, d]], Γ = (dt²/J, dt/J).
        self.decay = decay
        self.phi_c = self.dt * decay
        self.gamma_q = self.dt**2 * inv_j
        self.gamma_dq = self.dt * inv_j
        # The drive (module docstring, "Drive"): the demand τ [N·m] becomes a voltage
        # u = τ R / (ρ K_t) (the stall relation: at rest the drive then gives τ), saturated;
        # the current follows L di/dt = u − R i − K_b ρ q̇_m, integrated exactly over the step
        # with u and q̇_m held (i⁺ = i∞ + (i − i∞) e^(−R dt/L), i∞ = (u − K_b ρ q̇_m) / R) and
        # saturated; τ_m = ρ K_t i⁺.
        self.voltage = cfg.drive == "voltage"
        self.nm_per_amp = model.GEAR_RATIO * model.MOTOR_TORQUE_CONSTANT_NM_PER_A
        self.volt_per_nm = model.MOTOR_RESISTANCE_OHM / self.nm_per_amp
        self.back_emf_v_per_rad_s = model.GEAR_RATIO * model.MOTOR_BACK_EMF_V_PER_RAD_S
        self.current_decay = math.exp(
            -model.MOTOR_RESISTANCE_OHM * self.dt / model.MOTOR_INDUCTANCE_H
        )
        self.limit = self.nm_per_amp * cfg.current_limit_a if self.voltage else cfg.torque_limit_nm
        self.current = np.zeros(n)
        self.s = np.zeros(2 * n)
        self.integral = np.zeros(n)
        self.tau_m = np.zeros(n)
        #: (N, n) per step: τ_m [N·m] and q̇_m after the step [rad/s], for the energy (None:
        #: no log; :meth:`reset` preallocates it). Written by :meth:`log_step`, or in place
        #: by the compiled loop.
        self.log_tau: np.ndarray | None = None
        self.log_dqm: np.ndarray | None = None
        #: Steps advanced since the last :meth:`reset` (the log's fill).
        self.steps_done = 0
        self._copper = (
            model.MOTOR_RESISTANCE_OHM
            / (model.GEAR_RATIO * model.MOTOR_TORQUE_CONSTANT_NM_PER_A) ** 2
        )

    def kernel_arrays(self) -> dict[str, np.ndarray]:
        """The actuators' law and state as the compiled step loop takes them
        (:func:`comanwalk.sim.kernel.run_steps`): the one place that packs them, so that a
        drive or servo added here and in the kernel touches nothing else. The state arrays
        (``s``, ``integral``, ``current``) and the energy log (``log_tau``, ``log_dqm``; empty
        without one) are this object's own: the kernel advances and fills them in place, and
        :meth:`record_steps` takes up the count afterwards.

        ``act_par`` = (K_p, K_d, K_i, dt·d, d, dt²/J, dt/J, τ_limit, link damping on, servo
        code, drive code) with d = 1 − dt B_m / J, the codes the indices in :data:`SERVOS` and
        :data:`DRIVES` (the kernel refuses a code it does not know); ``drive_par`` = (R/(ρK_t)
        [V/(N·m)], u_max [V], K_b ρ [V·s/rad], R [Ω], e^(−R dt/L), i_max [A], ρ K_t [N·m/A]).
        """
        cfg = self.cfg
        act_par = np.array(
            [
                cfg.kp_nm_per_rad,
                cfg.kd_nms_per_rad,
                cfg.ki_nm_per_rad_s,
                self.phi_c,
                self.decay,
                self.gamma_q,
                self.gamma_dq,
                self.limit,
                1.0 if cfg.link_damping_nms_per_rad else 0.0,
                float(SERVOS.index(cfg.servo)),
                float(DRIVES.index(cfg.drive)),
            ]
        )
        drive_par = np.array(
            [
                self.volt_per_nm,
                cfg.voltage_limit_v,
                self.back_emf_v_per_rad_s,
                model.MOTOR_RESISTANCE_OHM,
                self.current_decay,
                cfg.current_limit_a,
                self.nm_per_amp,
            ]
        )
        return dict(
            act_par=act_par,
            drive_par=drive_par,
            kl=np.ascontiguousarray(self.link_damping, dtype=float),
            link_par=np.ascontiguousarray(np.vstack([self.link_gain, self.link_kd]), dtype=float),
            link_joints=np.ascontiguousarray(self.link_joints, dtype=np.bool_),
            k_s=np.ascontiguousarray(self.k, dtype=float),
            b_s=np.ascontiguousarray(self.b, dtype=float),
            s=self.s,
            integral=self.integral,
            current=self.current,
            log_tau=self.log_tau if self.log_tau is not None else np.zeros((0, self.n)),
            log_dqm=self.log_dqm if self.log_dqm is not None else np.zeros((0, self.n)),
        )

    @property
    def qm(self) -> np.ndarray:
        """Motor positions (joint side) [rad]."""
        return self.s[: self.n]

    @property
    def dqm(self) -> np.ndarray:
        """Motor velocities (joint side) [rad/s]."""
        return self.s[self.n :]

    def servo_input(self, q_ref, dq_ref, tau_ff, dtau_ff=None) -> np.ndarray:
        """The reference part of the servo law for one sample (n,) or a whole trajectory
        (N, n): u = K_p q_m,ref + K_d q̇_m,ref + K_l q̇_ref (+ τ_ff with the compensated servo).

        Paper servo: q_m,ref = q_ref, q̇_m,ref = q̇_ref (``tau_ff`` and ``dtau_ff`` unused).
        Compensated servo: q_m,ref = q_ref + τ_ff / K_s and q̇_m,ref = q̇_ref + τ̇_ff / K_s,
        with ``dtau_ff`` = τ̇_ff [N·m/s] (None: zero, a constant feed-forward).
        Link servo: the paper's u, K_p q_ref + (K_d + K_l) q̇_ref, which on the series-elastic
        joints is the reference part of the link PID's demand (``tau_ff`` unused)."""
        cfg = self.cfg
        q_ref = np.asarray(q_ref, dtype=float)
        u = (cfg.kd_nms_per_rad + self.link_damping) * np.asarray(dq_ref, dtype=float)
        if cfg.compensated:
            tau_ff = np.asarray(tau_ff, dtype=float)
            if dtau_ff is not None:
                u = u + cfg.kd_nms_per_rad * (np.asarray(dtau_ff, dtype=float) / self.k)
            return u + cfg.kp_nm_per_rad * (q_ref + tau_ff / self.k) + tau_ff
        return u + cfg.kp_nm_per_rad * q_ref

    def motor_reference(self, q_ref, tau_ff) -> np.ndarray:
        """The position the integral term integrates the error to [rad]: q_m,ref = q_ref
        with the paper servo, q_ref + τ_ff / K_s compensated; with the link servo q_ref (the
        link's reference on the series-elastic joints, the motor's on the stiff ones)."""
        q_ref = np.asarray(q_ref, dtype=float)
        if self.cfg.compensated:
            return q_ref + np.asarray(tau_ff, dtype=float) / self.k
        return q_ref

    def reset(self, q: np.ndarray, tau_ff: np.ndarray | None = None, log_steps: int = 0) -> None:
        """Motors at rest on their reference: at ``q`` (paper servo), or deflected so that the
        springs already carry ``tau_ff`` [N·m] (compensated servo); ``log_steps``
        preallocates the energy log."""
        q = np.asarray(q, dtype=float)
        pre = 0.0
        if tau_ff is not None and self.cfg.compensated:
            pre = np.asarray(tau_ff, dtype=float) / self.k
        self.s = np.concatenate([q + pre, np.zeros(self.n)])
        self.integral = np.zeros(self.n)
        self.current = np.zeros(self.n)
        self.tau_m = np.zeros(self.n)
        self.steps_done = 0
        self.log_tau = np.zeros((log_steps, self.n)) if log_steps else None
        self.log_dqm = np.zeros((log_steps, self.n)) if log_steps else None

    def reset_at_rest(
        self,
        q_ref: np.ndarray,
        tau_load: np.ndarray,
        tau_ff: np.ndarray | None = None,
        log_steps: int = 0,
    ) -> np.ndarray:
        """Start at the servo's static equilibrium under a load; returns the link positions
        (n,) [rad] that go with it.

        Every joint at rest carries ``tau_load`` [N·m] (the quasi-static torque of the initial
        posture) through its spring, so the motor sits ``tau_load / K`` beyond its link, and
        the servo holds the motor there with whatever error its law needs at rest (the D terms
        and the link damping see no motion). Per servo, with τ the load (saturated at the
        drive's static limit), K the joint's spring and K_p, K_i the servo's gains:

        * ``paper`` (and the stiff joints under ``link``): the motor stands τ / K_p short of
          its reference, q_m = q_ref − τ / K_p (K_i = 0), or on it with the integral holding
          τ (K_i > 0: z = τ / K_i); the link sags by τ / K more: q = q_m − τ / K;
        * ``compensated``: the motor on its pre-deflected reference q_ref + τ_ff / K, off it by
          (τ − τ_ff) / K_p (or that much in the integral); the link at q_m − τ / K, on its
          reference when the load is the planned one;
        * ``link`` (series-elastic joints): the link PID asks for τ, so the link stands
          τ / K_p short of its reference (K_i = 0) or on it (z = τ / K_i); q_m = q + τ / K.

        With the voltage drive the winding current is the current that gives τ at rest
        (τ / (ρ K_t)), so neither the current nor the motor moves on the first step. Used by
        ``SimConfig.start = "rest"``: a settle from undeflected springs drops the robot onto
        them, and the pelvis pitch rings through the settle into the walk.
        """
        cfg = self.cfg
        q_ref = np.asarray(q_ref, dtype=float)
        limit = self.limit
        if self.voltage:
            limit = min(limit, cfg.voltage_limit_v / self.volt_per_nm)
        tau = np.clip(np.asarray(tau_load, dtype=float), -limit, limit)
        kp, ki = cfg.kp_nm_per_rad, cfg.ki_nm_per_rad_s
        self.reset(q_ref, None, log_steps=log_steps)
        if cfg.compensated:
            ff = np.zeros(self.n) if tau_ff is None else np.asarray(tau_ff, dtype=float)
            target = q_ref + ff / self.k
            excess = tau - ff
        else:
            target = q_ref
            excess = tau
        if ki:
            qm = target.copy()
            self.integral = excess / ki
        else:
            qm = target - excess / kp
        q = qm - tau / self.k
        if cfg.link:
            lj = self.link_joints
            q_link = q_ref - (0.0 if ki else tau / kp)
            q = np.where(lj, q_link, q)
            qm = np.where(lj, q_link + tau / self.k, qm)
            if ki:
                self.integral = np.where(lj, tau / ki, self.integral)
        self.s = np.concatenate([qm, np.zeros(self.n)])
        if self.voltage:
            self.current = tau * self.volt_per_nm / model.MOTOR_RESISTANCE_OHM
        return q

    def step_link(
        self, y: np.ndarray, u: np.ndarray, qm_ref: np.ndarray | None = None
    ) -> np.ndarray:
        """Advance the motors by one ``dt``; returns the spring torques (n,) [N·m] on the links.

        The actuators' stage of the step loop, in its parts: :meth:`servo_torque`,
        :meth:`drive_torque`, :meth:`spring_torque`, :meth:`advance_motors`,
        :meth:`log_step` (``comanwalk.sim.kernel.step_link`` has the same parts, term by
        term; ``docs/design.md`` "Step loop").

        Args:
            y: (2n,) link positions [rad] then velocities [rad/s] at the start of the step.
            u: (n,) servo input from :meth:`servo_input`.
            qm_ref: (n,) reference of the integral term from :meth:`motor_reference`; needed
                only for the integral term (K_i > 0).
        """
        tau = self.drive_torque(self.servo_torque(y, u, qm_ref))
        tau_s = self.spring_torque(y)
        self.advance_motors(tau, tau_s)
        self.log_step(tau)
        return tau_s

    def servo_torque(
        self, y: np.ndarray, u: np.ndarray, qm_ref: np.ndarray | None = None
    ) -> np.ndarray:
        """The servo's motor-torque demand (n,) [N·m] before the drive, from the link state
        ``y`` (2n,), the servo input ``u`` (n,) and the integral's reference ``qm_ref`` (n,)
        (None: no integral term); advances the integral by one ``dt``."""
        s, n, cfg = self.s, self.n, self.cfg
        if cfg.link:
            return self.link_servo_torque(y, u, qm_ref)
        qm, dqm = s[:n], s[n:]
        tau = u - (cfg.kp_nm_per_rad * qm + cfg.kd_nms_per_rad * dqm)
        if cfg.link_damping_nms_per_rad:
            tau -= self.link_damping * y[n:]
        if qm_ref is not None and cfg.ki_nm_per_rad_s:
            self.integral += (qm_ref - qm) * self.dt
            tau = tau + cfg.ki_nm_per_rad_s * self.integral
        return tau

    def drive_torque(self, demand: np.ndarray) -> np.ndarray:
        """τ_m (n,) [N·m] the drive delivers over the step for the servo's ``demand`` (n,)
        [N·m]: the voltage drive (:meth:`drive_voltage`, which advances the currents), or
        the torque drive's saturation at ±``limit`` (in place)."""
        if self.voltage:
            return self.drive_voltage(demand, self.s[self.n :])
        np.clip(demand, -self.limit, self.limit, out=demand)
        return demand

    def spring_torque(self, y: np.ndarray) -> np.ndarray:
        """τ_s = K_s (q_m − q) + B_s (q̇_m − q̇) (n,) [N·m], the springs' torque on the links
        for the link state ``y`` (2n,) and the motors' state before the step."""
        s, n = self.s, self.n
        return self.k * (s[:n] - y[:n]) + self.b * (s[n:] - y[n:])

    def advance_motors(self, tau: np.ndarray, tau_s: np.ndarray) -> None:
        """The motors' state one ``dt`` on under the motor torque ``tau`` and the spring
        torque ``tau_s`` (n,) [N·m]: s⁺ = Φ s + Γ (τ_m − τ_s) (the class docstring)."""
        s, n = self.s, self.n
        qm, dqm = s[:n], s[n:]
        v = tau - tau_s
        self.s = np.concatenate([(qm + self.phi_c * dqm) + self.gamma_q * v,
                                 self.decay * dqm + self.gamma_dq * v])  # fmt: skip

    def log_step(self, tau: np.ndarray) -> None:
        """Record the step: τ_m ``tau`` [N·m] and the new q̇_m in the energy log, and count
        it."""
        self.tau_m = tau
        if self.log_tau is not None and self.steps_done < self.log_tau.shape[0]:
            self.log_tau[self.steps_done] = tau
            self.log_dqm[self.steps_done] = self.s[self.n :]
        self.steps_done += 1

    def record_steps(self, steps: int) -> None:
        """Take up ``steps`` steps that the compiled loop simulated since the last
        :meth:`reset`: it advanced :attr:`s`, :attr:`integral`, :attr:`current` and wrote
        the log in place (:meth:`kernel_arrays`); here the count and τ_m of the last step."""
        self.steps_done = steps
        if self.log_tau is not None and 0 < steps <= self.log_tau.shape[0]:
            self.tau_m = self.log_tau[steps - 1].copy()

    def drive_voltage(self, demand: np.ndarray, dqm: np.ndarray) -> np.ndarray:
        """The voltage drive over one step: the demand [N·m] as a saturated voltage, the
        winding current after the step (exact for the held voltage and speed), saturated;
        returns τ_m = ρ K_t i [N·m] (the compiled loop's order of operations)."""
        cfg = self.cfg
        u = np.clip(demand * self.volt_per_nm, -cfg.voltage_limit_v, cfg.voltage_limit_v)
        i_inf = (u - self.back_emf_v_per_rad_s * dqm) / model.MOTOR_RESISTANCE_OHM
        cur = i_inf + (self.current - i_inf) * self.current_decay
        np.clip(cur, -cfg.current_limit_a, cfg.current_limit_a, out=cur)
        self.current = cur
        return self.nm_per_amp * cur

    def link_servo_torque(self, y, u, qm_ref) -> np.ndarray:
        """τ_m of the link servo before its final saturation (n,) [N·m]: the paper's law on
        the stiff joints, on the series-elastic ones the PID's saturated spring-torque demand
        through the deflection loop (the order of operations is the compiled loop's)."""
        cfg, n, s = self.cfg, self.n, self.s
        kp, kd, ki = cfg.kp_nm_per_rad, cfg.kd_nms_per_rad, cfg.ki_nm_per_rad_s
        q, dq, qm, dqm = y[:n], y[n:], s[:n], s[n:]
        motor = u - (kp * qm + kd * dqm)
        demand = u - (kp * q + self.link_kd * dq)
        if qm_ref is not None and ki:
            self.integral += (qm_ref - np.where(self.link_joints, q, qm)) * self.dt
            motor = motor + ki * self.integral
            demand = demand + ki * self.integral
        np.clip(demand, -self.limit, self.limit, out=demand)
        link = self.link_gain * demand - (kp * (qm - q) + kd * (dqm - dq))
        return np.where(self.link_joints, link, motor)

    def step(self, q, dq, q_ref, dq_ref, tau_ff, dtau_ff=None) -> np.ndarray:
        """Convenience form of :meth:`step_link` taking the reference directly."""
        y = np.concatenate([np.asarray(q, dtype=float), np.asarray(dq, dtype=float)])
        qm_ref = self.motor_reference(q_ref, tau_ff) if self.cfg.ki_nm_per_rad_s else None
        return self.step_link(y, self.servo_input(q_ref, dq_ref, tau_ff, dtau_ff), qm_ref)

    def energy(self, start: int = 0, stop: int | None = None) -> dict[str, float]:
        """Energy over the logged steps ``start … stop-1`` (default: all) [J]: positive motor
        mechanical work, copper losses, and the fraction of steps with a saturated motor."""
        k = 0 if self.log_tau is None else min(self.steps_done, self.log_tau.shape[0])
        if stop is not None:
            k = min(k, stop)
        if k <= start:
            return {"positive_work_j": 0.0, "copper_loss_j": 0.0, "saturation_fraction": 0.0}
        tau, dqm = self.log_tau[start:k], self.log_dqm[start:k]
        power = tau * dqm
        sat = (np.abs(tau) >= self.limit * (1 - 1e-12)).any(axis=1)
        return {
            "positive_work_j": float(self.dt * power[power > 0].sum()),
            # Σ τ² by numpy's pairwise sum (a fixed order on every CPU), not einsum, whose
            # SIMD accumulators follow the CPU (comanwalk.exact).
            "copper_loss_j": float(self.dt * self._copper * np.sum(tau * tau)),
            "saturation_fraction": float(sat.mean()),
        }


def two_inertia_mode(
    k_nm_per_rad: float, b_nms_per_rad: float, motor_inertia_kgm2: float, link_inertia_kgm2: float
) -> tuple[float, float]:
    """Natural frequency [Hz] and damping ratio of the free relative mode of motor and link
    joined by a spring-damper (no servo, no motor friction): ω² = K (1/J + 1/I),
    ζ = B (1/J + 1/I) / (2ω)."""
    inv = 1.0 / motor_inertia_kgm2 + 1.0 / link_inertia_kgm2
    omega = np.sqrt(k_nm_per_rad * inv)
    return float(omega / (2.0 * np.pi)), float(b_nms_per_rad * inv / (2.0 * omega))


def closed_loop_model(
    cfg: ActuatorConfig,
    link_inertia_kgm2: float,
    gravity_stiffness_nm_per_rad: float = 0.0,
    series_elastic: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """The continuous closed loop of one joint of eq. (1) under the paper or link servo,
    below the torque limits: ẋ = A x + B w (the design model of the module docstring).

    State x = (q [rad], q̇ [rad/s], q_m [rad], q̇_m [rad/s], z [rad·s]), z the integral of the
    servo's position error (q_ref − q_m for the paper servo and the stiff joints, q_ref − q
    for the link servo); input w = (q_ref [rad], q̇_ref [rad/s], τ_L [N·m]), τ_L a load torque
    on the link. The link is a rigid inertia ``link_inertia_kgm2`` [kg·m²] about the joint
    axis, loaded by τ_L and by a linearized upright-pendulum gravity torque k_g q, with
    k_g = ``gravity_stiffness_nm_per_rad`` [N·m/rad] (0: no gravity):
    I q̈ = K_s (q_m − q) + B_s (q̇_m − q̇) + k_g q + τ_L. ``series_elastic`` picks the spring
    (K_s, B_s) or the stiff drive, where the link servo is the paper's.

    Raises:
        ConfigError: the compensated servo (its feed-forward is not a feedback law) or a
            non-positive inertia.
    """
    if cfg.compensated:
        raise ConfigError("closed_loop_model covers the paper and link servos, not 'compensated'")
    if not (np.isfinite(link_inertia_kgm2) and link_inertia_kgm2 > 0):
        raise ConfigError(f"link_inertia_kgm2 must be a positive number, got {link_inertia_kgm2!r}")
    se = np.array([bool(series_elastic)])
    k, b = float(cfg.stiffness(se)[0]), float(cfg.damping(se)[0])
    j, bm, inv_i = cfg.motor_inertia_kgm2, cfg.motor_damping_nms_per_rad, 1.0 / link_inertia_kgm2
    kp, kd, ki = cfg.kp_nm_per_rad, cfg.kd_nms_per_rad, cfg.ki_nm_per_rad_s
    kl = cfg.link_damping_nms_per_rad if series_elastic else 0.0
    a = np.zeros((5, 5))
    bw = np.zeros((5, 3))
    a[0, 1] = a[2, 3] = 1.0
    a[1] = [(gravity_stiffness_nm_per_rad - k) * inv_i, -b * inv_i, k * inv_i, b * inv_i, 0.0]
    bw[1, 2] = inv_i
    if cfg.link and series_elastic:
        g = 1.0 + kp / k
        # τ_m = G (K_p e + (K_d + K_l) ė + K_i z) − K_p (q_m − q) − K_d (q̇_m − q̇)
        tau_x = [kp - g * kp, kd - g * (kd + kl), -kp, -kd, g * ki]
        tau_w = [g * kp, g * (kd + kl), 0.0]
        a[4, 0], bw[4, 0] = -1.0, 1.0
    else:
        # τ_m = K_p (q_ref − q_m) + K_d (q̇_ref − q̇_m) + K_l (q̇_ref − q̇) + K_i z
        tau_x = [0.0, -kl, -kp, -kd, ki]
        tau_w = [kp, kd + kl, 0.0]
        a[4, 2], bw[4, 0] = -1.0, 1.0
    # J q̈_m = τ_m − B_m q̇_m − K_s (q_m − q) − B_s (q̇_m − q̇)
    a[3] = (np.array(tau_x) - np.array([-k, -b, k, b + bm, 0.0])) / j
    bw[3] = np.array(tau_w) / j
    return a, bw
