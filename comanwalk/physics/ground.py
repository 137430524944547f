"""The paper's compliant ground: spring-damper contact at the sole corners, eqs. (2)–(3), Table 1.

Contact acts only at the 4 sole corners of each foot (:data:`comanwalk.robot.model.SOLE_CORNERS_M`);
PyBullet's own contact never touches the feet. The ground is the plane z = 0 (world frame).

**Normal force, eq. (3).** The printed signs are inconsistent (Δz = z − z₀ "always positive");
the meaning we implement is: with penetration d = z₀ − z > 0,
F_z = max(0, K_G·d − D_G·ż): the ground pushes, never pulls.

**Tangential force, eq. (2).** A 2-D spring-damper anchored at the point a where the corner
first touched: F_t = −K_F (p − a) − D_F ṗ (p, ṗ the corner's horizontal position and
velocity). When |F_t| > μ F_z the corner slides: |F_t| = μ F_z along the trial force's
direction and the anchor is moved so that the spring alone carries μ F_z
(a = p + μ F_z u / K_F, u the unit trial force). This is stick-slip without the sgn(ẋ)
chatter of a Coulomb law at zero velocity. The anchor is forgotten when the corner leaves
the ground.

Table 1: K_G = K_F = 150000 N/m, D_G = D_F = 150 N·s/m, μ = 0.9.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from comanwalk.errors import ConfigError

Anchor = tuple[float, float] | None


@dataclass(frozen=True)
class GroundConfig:
    """Ground contact parameters (Table 1 of the paper).

    Attributes:
        normal_stiffness_n_per_m: K_G.
        normal_damping_ns_per_m: D_G.
        tangential_stiffness_n_per_m: K_F.
        tangential_damping_ns_per_m: D_F.
        friction_coefficient: μ.
        model: "corners" — the paper's explicit corner law above (default, faithful); or
            "pybullet" — PyBullet's own compliant contact on the sole boxes (the same K_G,
            D_G per contact point, solved implicitly in its constraint solver, with a rigid
            Coulomb friction cone instead of the tangential spring). The second is stable at
            larger timesteps; see the README for how far it agrees with the first.
    """

    normal_stiffness_n_per_m: float = 150000.0
    normal_damping_ns_per_m: float = 150.0
    tangential_stiffness_n_per_m: float = 150000.0
    tangential_damping_ns_per_m: float = 150.0
    friction_coefficient: float = 0.9
    model: str = "corners"

    def __post_init__(self):
        if self.model not in ("corners", "pybullet"):
            raise ConfigError(
                f"sim.ground.model must be 'corners' or 'pybullet', got {self.model!r}"
            )
        for name in ("normal_stiffness_n_per_m", "tangential_stiffness_n_per_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"sim.ground.{name} must be a positive number, got {v!r}")
        for name in (
            "normal_damping_ns_per_m",
            "tangential_damping_ns_per_m",
            "friction_coefficient",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"sim.ground.{name} must be a non-negative number, got {v!r}")


def corner_force(
    px: float,
    py: float,
    pz: float,
    vx: float,
    vy: float,
    vz: float,
    anchor: Anchor,
    cfg: GroundConfig,
) -> tuple[float, float, float, Anchor]:
    """Ground force on one corner point and its updated anchor.

    Args:
        px, py, pz: corner position, world frame [m] (ground at z = 0).
        vx, vy, vz: corner velocity, world frame [m/s].
        anchor: the stick point (x, y) [m] from the previous step, or None if the corner
            was not in contact.
        cfg: ground parameters.

    Returns:
        (fx, fy, fz, anchor): the force on the robot [N], world frame, and the new anchor
        (None when out of contact).
    """
    if pz >= 0.0:
        return 0.0, 0.0, 0.0, None
    fz = cfg.normal_stiffness_n_per_m * (-pz) - cfg.normal_damping_ns_per_m * vz
    if fz < 0.0:
        fz = 0.0
    if anchor is None:
        anchor = (px, py)
    kf = cfg.tangential_stiffness_n_per_m
    df = cfg.tangential_damping_ns_per_m
    fx = -kf * (px - anchor[0]) - df * vx
    fy = -kf * (py - anchor[1]) - df * vy
    ft = math.hypot(fx, fy)
    fmax = cfg.friction_coefficient * fz
    if ft > fmax:
        if ft > 0.0:
            s = fmax / ft
            fx *= s
            fy *= s
            # Re-anchor so that the spring alone carries mu*Fz along the trial direction.
            anchor = (px + fx / kf, py + fy / kf)
        else:
            anchor = (px, py)
    return fx, fy, fz, anchor
