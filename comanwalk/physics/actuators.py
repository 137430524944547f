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
  saturated at ±50 N·m (an assumption: the URDF's value, marked fake by its authors).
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

  K_i (``ki_nm_per_rad_s``): the paper says PID and prints no gains; the value used is
  chosen by a standing-drift and tracking study (``python -m comanwalk.tools.bench_servo``,
  README "The servo").

Energy (:meth:`SeriesElasticActuators.energy`): the positive motor mechanical work
∫ Σ max(0, τ_m q̇_m) dt and the copper losses ∫ Σ R (τ_m / (N K_t))² dt of the RBE 1211
windings behind the 100:1 drives (R = 0.664 Ω, K_t = 0.041 N·m/A).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from comanwalk.errors import ConfigError
from comanwalk.robot import model

#: Servo laws: the paper's motor-position PID and comanwalk's spring-compensating extension.
SERVOS = ("paper", "compensated")
#: Help text of every command's ``--servo`` option.
SERVO_HELP = (
    "Joint servo: 'paper' (the paper's motor-position PID, the default) or 'compensated' "
    "(an extension: gravity feed-forward and spring pre-deflection). Sets sim.actuators.servo."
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
        kp_nm_per_rad: motor-position proportional gain.
        kd_nms_per_rad: motor-velocity gain.
        ki_nm_per_rad_s: integral gain on the motor position error. 1000 N·m/(rad·s), chosen
            by ``python -m comanwalk.tools.bench_servo`` for the paper servo (the largest K_i of
            its scan that stands 5 s without drift or oscillation and lowers the walking
            motor tracking error by ≥ 10 %; 3000 oscillates standing). The same gain is used
            with the compensated servo, where it changes nothing measurable.
        link_damping_nms_per_rad: K_l, a velocity gain on the link side,
            τ_m += K_l (q̇_ref − q̇) on the series-elastic joints: damps the link's
            oscillation on its spring, which a motor-position servo alone damps weakly
            (B_s is tiny).
        torque_limit_nm: motor torque saturation |τ_m| ≤ limit.
        servo: ``"paper"`` (motor-position PID, q_m,ref = q_ref) or ``"compensated"``
            (τ_ff added and the motor reference pre-deflected by τ_ff / K_s: an extension).
    """

    spring_stiffness_nm_per_rad: float = model.SPRING_STIFFNESS_NM_PER_RAD
    spring_damping_nms_per_rad: float = model.SPRING_DAMPING_NMS_PER_RAD
    drive_stiffness_nm_per_rad: float = model.HARMONIC_DRIVE_STIFFNESS_NM_PER_RAD
    drive_damping_nms_per_rad: float = model.HARMONIC_DRIVE_DAMPING_NMS_PER_RAD
    motor_inertia_kgm2: float = model.MOTOR_INERTIA_KGM2
    motor_damping_nms_per_rad: float = model.MOTOR_DAMPING_NMS_PER_RAD
    kp_nm_per_rad: float = 1000.0
    kd_nms_per_rad: float = 150.0
    ki_nm_per_rad_s: float = 1000.0
    link_damping_nms_per_rad: float = 0.0
    torque_limit_nm: float = model.MOTOR_TORQUE_LIMIT_NM
    servo: str = "paper"

    @property
    def compensated(self) -> bool:
        """Whether the servo compensates the springs (the extension, not the paper's)."""
        return self.servo == "compensated"

    def __post_init__(self):
        if self.servo not in SERVOS:
            raise ConfigError(
                f"sim.actuators.servo must be one of {', '.join(SERVOS)}; got {self.servo!r}"
            )
        for name in (
            "spring_stiffness_nm_per_rad",
            "drive_stiffness_nm_per_rad",
            "motor_inertia_kgm2",
            "torque_limit_nm",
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

    The update is linear in the state s = (q_m, q̇_m) except for the torque saturation, so
    it is written as a few matrix products (semi-implicit Euler at a fixed ``dt``):

        τ_m = sat(u_k − G s),  τ_s = K_B (s − y),  s⁺ = Φ s + Γ (τ_m − τ_s)

    with y = (q, q̇) the link state and u_k the servo input, which depends on the reference
    only and is precomputed for a whole trajectory by :meth:`servo_input`.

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
        eye = np.eye(n)
        inv_j = 1.0 / cfg.motor_inertia_kgm2
        decay = 1.0 - self.dt * cfg.motor_damping_nms_per_rad * inv_j
        self._g = np.hstack([cfg.kp_nm_per_rad * eye, cfg.kd_nms_per_rad * eye])
        # Link damping only where a soft spring separates motor and link: a stiff joint's
        # motor already moves with its link, and feeding back the stiff drive's fast link
        # velocity only excites its mode.
        kl = cfg.link_damping_nms_per_rad * np.asarray(series_elastic, dtype=float)
        self._kl = kl
        self._h = np.hstack([np.zeros((n, n)), np.diag(kl)])
        self._kb = np.hstack([np.diag(self.k), np.diag(self.b)])
        self._phi = np.block([[eye, self.dt * decay * eye], [np.zeros((n, n)), decay * eye]])
        self._gamma = np.vstack([self.dt**2 * inv_j * eye, self.dt * inv_j * eye])
        self.limit = cfg.torque_limit_nm
        self.s = np.zeros(2 * n)
        self.integral = np.zeros(n)
        self.tau_m = np.zeros(n)
        self._log_tau: np.ndarray | None = None
        self._log_dqm: np.ndarray | None = None
        self._k = 0
        self._copper = (
            model.MOTOR_RESISTANCE_OHM
            / (model.GEAR_RATIO * model.MOTOR_TORQUE_CONSTANT_NM_PER_A) ** 2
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
        with ``dtau_ff`` = τ̇_ff [N·m/s] (None: zero, a constant feed-forward)."""
        cfg = self.cfg
        q_ref = np.asarray(q_ref, dtype=float)
        u = (cfg.kd_nms_per_rad + self._kl) * np.asarray(dq_ref, dtype=float)
        if cfg.compensated:
            tau_ff = np.asarray(tau_ff, dtype=float)
            if dtau_ff is not None:
                u = u + cfg.kd_nms_per_rad * (np.asarray(dtau_ff, dtype=float) / self.k)
            return u + cfg.kp_nm_per_rad * (q_ref + tau_ff / self.k) + tau_ff
        return u + cfg.kp_nm_per_rad * q_ref

    def motor_reference(self, q_ref, tau_ff) -> np.ndarray:
        """q_m,ref [rad]: q_ref with the paper servo, q_ref + τ_ff / K_s compensated."""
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
        self.tau_m = np.zeros(self.n)
        self._k = 0
        self._log_tau = np.zeros((log_steps, self.n)) if log_steps else None
        self._log_dqm = np.zeros((log_steps, self.n)) if log_steps else None

    def step_link(
        self, y: np.ndarray, u: np.ndarray, qm_ref: np.ndarray | None = None
    ) -> np.ndarray:
        """Advance the motors by one ``dt``; returns the spring torques (n,) [N·m] on the links.

        Args:
            y: (2n,) link positions [rad] then velocities [rad/s] at the start of the step.
            u: (n,) servo input from :meth:`servo_input`.
            qm_ref: (n,) motor reference from :meth:`motor_reference`; needed only for the
                integral term (K_i > 0).
        """
        s = self.s
        tau = u - self._g @ s
        if self.cfg.link_damping_nms_per_rad:
            tau -= self._h @ y
        if qm_ref is not None and self.cfg.ki_nm_per_rad_s:
            self.integral += (qm_ref - s[: self.n]) * self.dt
            tau = tau + self.cfg.ki_nm_per_rad_s * self.integral
        np.clip(tau, -self.limit, self.limit, out=tau)
        tau_s = self._kb @ (s - y)
        self.s = self._phi @ s + self._gamma @ (tau - tau_s)
        self.tau_m = tau
        if self._log_tau is not None and self._k < self._log_tau.shape[0]:
            self._log_tau[self._k] = tau
            self._log_dqm[self._k] = self.s[self.n :]
        self._k += 1
        return tau_s

    def step(self, q, dq, q_ref, dq_ref, tau_ff, dtau_ff=None) -> np.ndarray:
        """Convenience form of :meth:`step_link` taking the reference directly."""
        y = np.concatenate([np.asarray(q, dtype=float), np.asarray(dq, dtype=float)])
        qm_ref = self.motor_reference(q_ref, tau_ff) if self.cfg.ki_nm_per_rad_s else None
        return self.step_link(y, self.servo_input(q_ref, dq_ref, tau_ff, dtau_ff), qm_ref)

    def energy(self, start: int = 0, stop: int | None = None) -> dict[str, float]:
        """Energy over the logged steps ``start … stop-1`` (default: all) [J]: positive motor
        mechanical work, copper losses, and the fraction of steps with a saturated motor."""
        k = 0 if self._log_tau is None else min(self._k, self._log_tau.shape[0])
        if stop is not None:
            k = min(k, stop)
        if k <= start:
            return {"positive_work_j": 0.0, "copper_loss_j": 0.0, "saturation_fraction": 0.0}
        tau, dqm = self._log_tau[start:k], self._log_dqm[start:k]
        power = tau * dqm
        sat = (np.abs(tau) >= self.limit * (1 - 1e-12)).any(axis=1)
        return {
            "positive_work_j": float(self.dt * power[power > 0].sum()),
            "copper_loss_j": float(self.dt * self._copper * np.einsum("ij,ij->", tau, tau)),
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
