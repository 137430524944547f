"""The corner contact law of eqs. (2)-(3) with Table 1's constants, without PyBullet."""

import numpy as np
import pytest

from comanwalk.physics.ground import GroundConfig, corner_force

G = GroundConfig()


def test_table_1_constants():
    assert (G.normal_stiffness_n_per_m, G.normal_damping_ns_per_m) == (150000.0, 150.0)
    assert (G.tangential_stiffness_n_per_m, G.tangential_damping_ns_per_m) == (150000.0, 150.0)
    assert G.friction_coefficient == 0.9


def test_point_mass_on_one_corner_settles_at_mg_over_k():
    m, g, dt = 2.0, 9.81, 1e-5
    z, vz, anchor = 0.01, 0.0, None
    for _ in range(int(0.5 / dt)):
        _, _, fz, anchor = corner_force(0.0, 0.0, z, 0.0, 0.0, vz, anchor, G)
        vz += dt * (fz / m - g)
        z += dt * vz
    assert -z == pytest.approx(m * g / G.normal_stiffness_n_per_m, rel=1e-3)
    assert abs(vz) < 1e-4


def test_ground_pushes_and_never_pulls():
    # Leaving fast: the damper would pull; the force is clipped at zero.
    assert corner_force(0.0, 0.0, -1e-4, 0.0, 0.0, 1.0, None, G)[2] == 0.0
    # Above ground: no force and the anchor is forgotten.
    assert corner_force(0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, (0.1, 0.2), G) == (0.0, 0.0, 0.0, None)


def _push(push_n, load_n=100.0, t_end=0.3, dt=1e-5, m=1.0, ramp_s=0.1):
    """A block (one corner) loaded with load_n and pushed along x with a force ramped up
    to push_n over ramp_s (slowly, so the stick test does not overshoot into sliding)."""
    z0 = -load_n / G.normal_stiffness_n_per_m
    x, vx, anchor = 0.0, 0.0, None
    anchors = []
    for i in range(int(t_end / dt)):
        push = push_n * min(1.0, i * dt / ramp_s)
        fx, fy, fz, anchor = corner_force(x, 0.0, z0, vx, 0.0, 0.0, anchor, G)
        assert fz == pytest.approx(load_n)
        assert np.hypot(fx, fy) <= G.friction_coefficient * fz * (1 + 1e-12)
        lag = x - anchor[0]  # at the position the force was computed for
        vx += dt * (fx + push) / m
        x += dt * vx
        anchors.append(anchor[0])
    return x, vx, np.array(anchors), lag


def test_block_sticks_below_mu_fz():
    x, vx, anchors, _ = _push(0.8 * 0.9 * 100.0)
    # It stays on its spring: static deflection push / K_F, anchor never moves.
    assert x == pytest.approx(72.0 / G.tangential_stiffness_n_per_m, rel=0.02)
    assert abs(vx) < 1e-3
    assert np.all(anchors == 0.0)


def test_block_slides_above_mu_fz_and_the_anchor_follows():
    push = 1.2 * 0.9 * 100.0
    x, vx, anchors, lag = _push(push)
    # Sliding friction is mu*Fz, so the block ends up accelerating at (push - mu Fz)/m:
    # after the ramp (slip starts at 90 N, i.e. t = 0.0833 s) the velocity gained is the
    # integral of the excess force.
    t_slip = 0.1 * 90.0 / push
    dv = 0.5 * (push - 90.0) * (0.1 - t_slip) + (push - 90.0) * 0.2
    assert vx == pytest.approx(dv, rel=0.03)
    assert anchors[-1] > 0.5 * x  # the anchor was dragged along
    # The spring alone carries mu*Fz: the anchor lags the corner by mu Fz / K_F.
    assert lag == pytest.approx(90.0 / G.tangential_stiffness_n_per_m, rel=1e-6)


def test_bad_ground_config_names_the_field():
    with pytest.raises(ValueError, match="friction_coefficient"):
        GroundConfig(friction_coefficient=-1.0)


def test_support_margin_of_the_centre_of_pressure():
    from comanwalk.physics.support import support_margin

    sole = [(0.13, 0.05), (0.13, -0.05), (-0.07, -0.05), (-0.07, 0.05)]
    assert support_margin(0.03, 0.0, sole) == pytest.approx(0.05)  # centre: 5 cm to the sides
    assert support_margin(0.12, 0.0, sole) == pytest.approx(0.01)
    assert support_margin(0.15, 0.0, sole) == pytest.approx(-0.02)  # 2 cm ahead of the toe
    assert support_margin(0.0, 0.0, [(0.0, 0.1)]) == pytest.approx(-0.1)  # one loaded corner
