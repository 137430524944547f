"""The return-map machinery (analysis/floquet.py) on systems whose multipliers are known:
a periodically driven damped oscillator (e^{sT}) and McGeer's rimless wheel (cos² 2α), and
the step-size check on a map with the kind of small jumps a time-stepped contact makes."""

import math

import numpy as np
import pytest

from comanwalk.analysis import floquet as fq


@pytest.mark.parametrize("zeta, outside", [(0.1, 0), (-0.05, 2)])
def test_the_driven_oscillator_has_the_multipliers_e_to_the_sT(zeta, outside):
    """x'' + 2ζω x' + ω² x = F cos(2πt/T) sampled once a period: the multipliers are e^{sT}
    for the roots s of s² + 2ζωs + ω², inside the unit circle for ζ > 0 and outside for
    ζ < 0, whatever the drive; the map is integrated (RK4), not written in closed form."""
    fmap = fq.oscillator_map(zeta=zeta)
    est = fq.converged_multipliers(lambda e: fq.central_jacobian(fmap, np.zeros(2), e), 1e-2)
    exact = fq.oscillator_multipliers(zeta=zeta)
    assert est.converged
    assert fq.spectrum_difference(est.multipliers, exact) < 1e-9
    assert est.n_outside == outside
    expected = math.exp(-zeta * 2 * math.pi * 0.7)  # |e^{sT}| = e^{−ζωT}
    assert est.max_modulus == pytest.approx(expected, rel=1e-9)


def test_the_rimless_wheel_rolls_to_its_fixed_point_with_multiplier_cos2_2alpha():
    """The stride map of the rimless wheel (stance by RK4, impact located by bisection):
    iterated 50 times from 1.5 ω* it converges to ω*, the successive distances shrink by the
    multiplier each stride, and the central-difference multiplier is cos²(2α)."""
    alpha, gamma = 0.3, 0.08
    fmap = fq.rimless_wheel_map(alpha, gamma)
    w_star = fq.rimless_wheel_fixed_point(alpha, gamma, 9.81)
    samples = fq.iterate(fmap, [1.5 * w_star], 50)
    assert samples[-1, 0] == pytest.approx(w_star, rel=1e-6)
    dist = fq.fixed_point_distances(samples)
    ratio = dist[20:] / dist[19:-1]  # the map is linear there
    lam = math.cos(2 * alpha) ** 2
    assert np.allclose(ratio, lam, rtol=2e-3)
    assert fq.convergence_rate(dist[15:45]) == pytest.approx(lam, rel=2e-3)
    floor = np.concatenate([dist[15:35], np.full(10, dist[35])])  # then a floor
    assert fq.convergence_rate(floor) == pytest.approx(lam, rel=2e-3)
    est = fq.converged_multipliers(lambda e: fq.central_jacobian(fmap, samples[-1], e), 1e-2)
    assert est.converged and est.n_outside == 0
    assert est.multipliers[0].real == pytest.approx(lam, abs=1e-5)
    # a wheel too slow to pass over the top takes no step
    assert math.isnan(fmap([0.01])[0])


def _jumpy(fmap, jump: float, grid: float):
    """``fmap`` plus a square wave of height ``jump`` and period 2 ``grid`` in each coordinate:
    the stride of a time-stepped contact changes by a small jump when a perturbation moves a
    touchdown by one time step."""

    def out(z):
        z = np.asarray(z, dtype=float)
        return fmap(z) + jump * (np.floor(z / grid) % 2).sum()

    return out


def test_the_step_size_check_stops_before_the_jumps_dominate():
    """With jumps of 1e-7 on a 1e-5 grid, differences over a small step are dominated by the
    jumps; the check accepts the first pair of steps that agree (large enough steps), and
    that estimate is the smooth map's. Started below the jumps' scale, no pair agrees."""
    smooth = fq.oscillator_map(zeta=0.1)
    fmap = _jumpy(smooth, 1e-7, 1e-5)
    z = np.array([0.3, -0.2])
    est = fq.converged_multipliers(lambda e: fq.central_jacobian(fmap, z, e), 1e-1)
    assert est.converged and est.eps >= 1e-3
    exact = fq.oscillator_multipliers(zeta=0.1)
    assert fq.spectrum_difference(est.multipliers, exact) < 1e-3
    small = fq.converged_multipliers(
        lambda e: fq.central_jacobian(fmap, z, e), 1e-6, factor=4, max_steps=3
    )
    assert not small.converged
    assert max(small.differences) > 1e-2


def test_a_missing_image_agrees_with_nothing():
    jac_at = lambda e: np.full((2, 2), np.nan) if e < 1e-2 else np.diag([0.5, 0.2])  # noqa: E731
    est = fq.converged_multipliers(jac_at, 1e-1, max_steps=3)
    assert est.converged and est.eps == pytest.approx(2.5e-2)
    est = fq.converged_multipliers(lambda e: np.full((2, 2), np.nan), 1e-1, max_steps=2)
    assert not est.converged and est.differences == [math.inf]


def test_multipliers_come_largest_first():
    lam = fq.multipliers(np.diag([0.1, -0.9, 0.5]))
    assert np.allclose(lam, [-0.9, 0.5, 0.1])
