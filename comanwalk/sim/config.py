"""The simulator's settings (no engine import: reading a configuration never loads PyBullet)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from comanwalk.errors import ConfigError
from comanwalk.physics.actuators import ActuatorConfig
from comanwalk.physics.ground import GroundConfig
from comanwalk.robot import model

#: The achieved-speed measures (:attr:`SimConfig.speed_measure`).
SPEED_MEASURES = ("walk", "hold")
#: How a trial's initial state is made (:attr:`SimConfig.start`).
STARTS = ("rest", "reference")


@dataclass(frozen=True)
class SimConfig:
    """Simulator settings.

    Attributes:
        timestep_s: physics step [s]. 1/3000 s: the explicit Table-1 contact on this model
            chatters at 0.5 ms; 1/3000 s stands as steadily as 0.25 ms and gives the same
            outcomes as 0.1 ms on the 44-gait set (README, "Timestep").
        settle_s: time holding the first reference before the plan's clock starts [s].
        camera_staff: mount the Xtion staff (32.05 kg model instead of 31.46 kg).
        min_pelvis_height_m: fall if the Waist frame goes lower [m] (stance ≈ 0.47 m).
        max_trunk_tilt_rad: fall if the Waist z axis tilts more from vertical [rad].
        min_link_height_m: fall if a non-foot link frame goes lower [m].
        end_com_tolerance_m: at the end of the trial the whole-body CoM must project inside
            the support polygon of the loaded sole corners (to this tolerance [m]); otherwise
            the robot is falling and the trial counts as a fall.
        pushes: external pushes on the pelvis, each (t_s, fx_n, fy_n, fz_n, duration_s): a
            constant force [N] in the world frame applied at the Waist's CoM from plan time
            t_s [s] for duration_s [s] (for robustness tests; none by default).
        fall_check_every: fall checks every this many steps.
        max_steps: simulation-step budget of one trial.
        trace_every: with traces on, record every this many steps.
        speed_measure: which achieved speed V the trial reports as ``speed_mps`` and the
            reward uses (:func:`comanwalk.sim.measures.measure`): ``"walk"`` (the default) the
            CoM's advance over the walking window, from the walk start to the last
            touchdown, as a fraction of the plan's over the same window, times V_d;
            ``"hold"`` the CoM's advance to the end of the end hold over the planned travel
            time (comanwalk's measure before, which counts a lurch during the hold).
        rest_speed_mps: the whole-body CoM is at rest when its horizontal speed over a 0.1 s
            window is below this [m/s]. 0.01: standing 5 s from the initial posture (either
            drive) stays below 5.8 mm/s after its first 2 s, while walking trials end their
            1 s end hold at 20–120 mm/s (measured with this code).
        rest_wait_max_s: the end hold is extended, holding the last reference, until the CoM
            has been at rest over two consecutive 0.1 s windows, by at most this [s]; the
            fall and balance checks then judge the robot at rest. 0: no extension (the
            trials of comanwalk before it).
        start: the initial state. ``"rest"`` (the default): every joint starts at its servo's
            static equilibrium under the initial posture's quasi-static load, the plan's
            feed-forward torque of its first sample (springs deflected by τ / K, motors
            where the servo holds them, the voltage drive's current flowing; the link
            angles are what that equilibrium gives, and the Waist is placed so that the
            feet stay on their planned places:
            :meth:`comanwalk.physics.actuators.SeriesElasticActuators.reset_at_rest`).
            ``"reference"``: links and motors on the first reference with the springs
            undeflected (compensated servo: pre-deflected), comanwalk's start before; the
            robot then drops onto its springs and rings through the settle.
        sole_height_m: ankle-to-sole height of the simulated robot [m]: the contact corners
            lie at z = −sole_height_m in the ankle frame. 0.090 m is the URDF's sole box and
            sole frame; the reference data also lists 0.0793 m (Robotran contact points) and
            0.0932 m (CAD mesh). Only the corner ground model can change it (PyBullet's own
            contact uses the URDF's sole box).
    """

    timestep_s: float = 1.0 / 3000.0
    settle_s: float = 0.3
    camera_staff: bool = False
    min_pelvis_height_m: float = 0.30
    max_trunk_tilt_rad: float = 0.6
    min_link_height_m: float = 0.03
    end_com_tolerance_m: float = 0.0
    pushes: tuple[tuple[float, float, float, float, float], ...] = ()
    fall_check_every: int = 16
    max_steps: int = 160_000
    trace_every: int = 4
    sole_height_m: float = model.ANKLE_HEIGHT_M
    speed_measure: str = "walk"
    rest_speed_mps: float = 0.01
    rest_wait_max_s: float = 2.0
    start: str = "rest"
    ground: GroundConfig = field(default_factory=GroundConfig)
    actuators: ActuatorConfig = field(default_factory=ActuatorConfig)

    def __post_init__(self):
        if not (math.isfinite(self.timestep_s) and 0 < self.timestep_s <= 0.01):
            raise ConfigError(f"sim.timestep_s must be in (0, 0.01] s, got {self.timestep_s!r}")
        if not (math.isfinite(self.settle_s) and self.settle_s >= 0):
            raise ConfigError(f"sim.settle_s must be ≥ 0, got {self.settle_s!r}")
        for p in self.pushes:
            if len(p) != 5 or not all(math.isfinite(float(v)) for v in p) or p[4] <= 0:
                raise ConfigError(
                    f"sim.pushes entries must be (t_s, fx_n, fy_n, fz_n, duration_s > 0), got {p!r}"
                )
        for name in ("fall_check_every", "max_steps", "trace_every"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"sim.{name} must be ≥ 1")
        if not (math.isfinite(self.sole_height_m) and 0.05 <= self.sole_height_m <= 0.12):
            raise ConfigError(
                f"sim.sole_height_m must be in [0.05, 0.12] m, got {self.sole_height_m!r}"
            )
        if not (math.isfinite(self.rest_speed_mps) and 0.0 < self.rest_speed_mps <= 1.0):
            raise ConfigError(
                f"sim.rest_speed_mps must be in (0, 1] m/s, got {self.rest_speed_mps!r}"
            )
        if not (math.isfinite(self.rest_wait_max_s) and 0.0 <= self.rest_wait_max_s <= 30.0):
            raise ConfigError(
                f"sim.rest_wait_max_s must be in [0, 30] s, got {self.rest_wait_max_s!r}"
            )
        if self.start not in STARTS:
            raise ConfigError(f"sim.start must be one of {', '.join(STARTS)}, got {self.start!r}")
        if self.speed_measure not in SPEED_MEASURES:
            raise ConfigError(
                f"sim.speed_measure must be one of {', '.join(SPEED_MEASURES)}, got "
                f"{self.speed_measure!r}"
            )
        if self.ground.model == "pybullet" and self.sole_height_m != model.ANKLE_HEIGHT_M:
            raise ConfigError(
                f"sim.sole_height_m = {self.sole_height_m} needs ground.model = 'corners' (the "
                f"'pybullet' ground contacts the URDF's sole box at {model.ANKLE_HEIGHT_M} m)"
            )
