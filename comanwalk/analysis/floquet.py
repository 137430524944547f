r"""Return maps and their Floquet multipliers: the machinery of ``comanwalk stride``,
and the two systems with a known answer it is checked on.

A periodic motion x(t + T) = x(t) of a system is orbitally stable when small deviations
die out from one period to the next. Sample the state once per period on a section (the
same phase of every period): the samples follow a map z_{j+1} = P(z_j), the periodic
motion is its fixed point z* = P(z*), and its stability is that of the fixed point: the
eigenvalues λ of the Jacobian ∂P/∂z at z* (the Floquet multipliers) all inside the unit
circle. For a walking robot P is the stride map and z the state at one phase of every
stride (docs/beyond_the_paper.md "Steady gaits").

The map of a simulated robot has no formula: its Jacobian is estimated by central
differences, column i being (P(z + h_i e_i) − P(z − h_i e_i)) / (2 h_i). The step h must be
small enough that the map is linear over it, and large enough that what is not smooth in
the simulated map does not swamp the difference: its rounding (a restored state continues
its stride to ~1e-11 of the coordinates' sizes), and the time step of the contacts — a
corner's damper pushes from the first step it is below the ground, so moving a touchdown by
one 1/3000 s step changes the stride by a small jump, and differences over too small a
step grow like jump / h. :func:`converged_multipliers` takes steps a factor apart and
accepts the estimate when two successive steps give the same answer; it divides the step
until they do. A Jacobian with a missing image (a perturbed stride that fell or crossed a
contact event) has no spectrum and agrees with nothing.

Steps are given in units of a natural size per coordinate (``scales``): the Jacobian is
estimated in those units, D⁻¹ J D with D = diag(scales), which has the same eigenvalues as J.

The known answers:

* :func:`oscillator_map` — a damped linear oscillator driven at period T and sampled once
  per period (a stroboscopic map): its multipliers are e^{s T} for the two roots s of
  s² + 2ζω s + ω² (or one root outside the circle for negative damping), whatever the drive.
* :func:`rimless_wheel_map` — McGeer's rimless wheel rolling down a slope γ on spokes 2α
  apart (McGeer 1990, "Passive dynamic walking"; Coleman, Chatterjee & Ruina 1997): the
  stance spoke is an inverted pendulum from φ = γ − α to φ = γ + α, and each spoke impact
  keeps the angular momentum about the new contact, ω⁺ = cos(2α) ω⁻. Its stride map on
  the post-impact rate, sampled at touchdown, has the fixed point
  ω*² = 4 (g/l) sin α sin γ · cos²2α / (1 − cos²2α) and the multiplier cos²(2α).

Both maps are integrated numerically here (fixed-step RK4, the wheel's impact located by
bisection), so the tests check the estimate, not a formula fed to itself. Everything is plain
numpy; the eigenvalues come from LAPACK (``numpy.linalg.eigvals``), which is the only step
that may round differently on another CPU (the multipliers are reported to 4 digits).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Estimate",
    "central_jacobian",
    "converged_multipliers",
    "convergence_rate",
    "fixed_point_distances",
    "iterate",
    "jacobian_from_images",
    "multipliers",
    "oscillator_map",
    "oscillator_multipliers",
    "rimless_wheel_fixed_point",
    "rimless_wheel_map",
    "spectrum_difference",
]

Map = Callable[[np.ndarray], np.ndarray]


# -- the machinery ----------------------------------------------------------------------
def iterate(fmap: Map, z0, n: int) -> np.ndarray:
    """``n + 1`` samples z_0 … z_n of the map from ``z0`` ((n + 1, d))."""
    out = [np.asarray(z0, dtype=float)]
    for _ in range(n):
        out.append(np.asarray(fmap(out[-1]), dtype=float))
    return np.array(out)


def fixed_point_distances(samples, scales=None) -> np.ndarray:
    """Distance between successive samples, max_i |z_{j+1,i} − z_{j,i}| / scale_i ((n − 1,)):
    how far the motion is from repeating itself, in units of the coordinates' sizes."""
    z = np.asarray(samples, dtype=float)
    s = np.ones(z.shape[1]) if scales is None else np.asarray(scales, dtype=float)
    return np.abs(np.diff(z, axis=0) / s).max(axis=1)


def convergence_rate(distances) -> float:
    """How fast a sequence of samples closes in on its fixed point, per sample: e^slope of
    the least-squares line through log d_j (:func:`fixed_point_distances`) over the
    approach, the distances before the first one within twice the smallest (from there on
    they stop shrinking: a floor of noise, or of a reference that is not exactly
    periodic). NaN when the approach has fewer than three distances: the samples settle
    within two, or come near their smallest distance at once and never close in. Near a
    stable fixed point the distances shrink like |λ|max^j, so the rate estimates the
    largest multiplier's modulus from the motion alone; a rate near 1 says the samples are
    not closing in."""
    d = np.asarray(distances, dtype=float)
    d = d[np.isfinite(d) & (d > 0)]
    if d.size < 3:
        return math.nan
    near = np.flatnonzero(d <= 2 * d.min())
    j = np.arange(int(near[0]))  # the approach: up to the first distance near the floor
    if j.size < 3:
        return math.nan
    x, y = j.astype(float), np.log(d[j])
    xm, ym = x.mean(), y.mean()
    slope = float(((x - xm) * (y - ym)).sum() / ((x - xm) ** 2).sum())
    return math.exp(slope)


def jacobian_from_images(plus, minus, eps: float, scales) -> np.ndarray:
    """The central-difference Jacobian D⁻¹ J D from the images of z ± ε s_i e_i
    (``plus[i]``, ``minus[i]``: (d, d), one image per row) with s = ``scales``."""
    plus, minus = np.asarray(plus, dtype=float), np.asarray(minus, dtype=float)
    s = np.asarray(scales, dtype=float)
    return ((plus - minus) / (2.0 * eps) / s).T  # column i: ∂(z/s)/∂(z_i/s_i)


def central_jacobian(fmap: Map, z, eps: float, scales=None) -> np.ndarray:
    """D⁻¹ J D of ``fmap`` at ``z`` by central differences with steps ε·scales."""
    z = np.asarray(z, dtype=float)
    s = np.ones(z.size) if scales is None else np.asarray(scales, dtype=float)
    plus, minus = [], []
    for i in range(z.size):
        dz = np.zeros(z.size)
        dz[i] = eps * s[i]
        plus.append(fmap(z + dz))
        minus.append(fmap(z - dz))
    return jacobian_from_images(plus, minus, eps, s)


def multipliers(jac) -> np.ndarray:
    """Eigenvalues of ``jac``, largest modulus first (ties: larger real part, then imaginary)."""
    return _by_modulus(np.linalg.eigvals(np.asarray(jac, dtype=float)))


def _by_modulus(lam) -> np.ndarray:
    lam = np.asarray(lam, dtype=complex)
    return lam[np.lexsort((-lam.imag, -lam.real, -np.round(np.abs(lam), 12)))]


def spectrum_difference(a, b) -> float:
    """How far two spectra are apart: the largest distance from an eigenvalue of one to the
    nearest of the other, both ways (a Hausdorff distance in the complex plane)."""
    a, b = np.asarray(a), np.asarray(b)
    d = np.abs(a[:, None] - b[None, :])
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


@dataclass
class Estimate:
    """A converged multiplier estimate (:func:`converged_multipliers`).

    Attributes:
        multipliers: the eigenvalues at the accepted step, largest modulus first.
        eps: the accepted step (in units of the scales).
        eps_tried: every step tried, largest first.
        largest: |λ| at each step tried.
        differences: |Δ|λ|max| between each pair of successive steps.
        converged: whether a pair gave the same answer (:func:`converged_multipliers`).
        jacobians: the Jacobian at each step tried (scaled coordinates).
    """

    multipliers: np.ndarray
    eps: float
    eps_tried: list
    largest: list
    differences: list
    converged: bool
    jacobians: list

    @property
    def max_modulus(self) -> float:
        return float(np.abs(self.multipliers).max())

    @property
    def n_outside(self) -> int:
        """Multipliers outside the unit circle."""
        return int((np.abs(self.multipliers) > 1.0).sum())


def _agree(a: np.ndarray, b: np.ndarray, tol: float) -> tuple[float, bool]:
    """(|Δ|λ|max|, whether two spectra give the same answer): their largest moduli within
    ``tol`` and as many multipliers outside the unit circle."""
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        return math.inf, False
    d = abs(float(np.abs(a).max()) - float(np.abs(b).max()))
    return d, bool(d <= tol and (np.abs(a) > 1).sum() == (np.abs(b) > 1).sum())


def converged_multipliers(
    jacobian_at: Callable[[float], np.ndarray],
    eps0: float,
    factor: float = 4.0,
    tol: float = 1e-2,
    max_steps: int = 4,
) -> Estimate:
    """Multipliers from Jacobians at steps ε0, ε0/factor, …: the first pair of successive
    steps that give the same answer — their largest |λ| within ``tol`` and as many
    multipliers outside the unit circle — gives the estimate at the smaller step of the pair.
    After ``max_steps`` steps without such a pair, the pair closest in |λ|max is taken and
    ``converged`` is False. (The small multipliers of a stiff system, which decide nothing,
    may move more between steps; :func:`spectrum_difference` reports it.)

    Args:
        jacobian_at: ε → the Jacobian with steps ε·scales (e.g. a closure over
            :func:`central_jacobian`).
    """
    if not (eps0 > 0 and factor > 1 and max_steps >= 2):
        raise ValueError("need eps0 > 0, factor > 1 and max_steps >= 2")
    eps_tried, jacs, spectra, diffs, ok = [], [], [], [], []
    eps = float(eps0)
    for i in range(max_steps):
        jac = jacobian_at(eps)
        eps_tried.append(eps)
        jacs.append(jac)
        finite = np.isfinite(jac).all()
        spectra.append(multipliers(jac) if finite else np.full(len(jac), complex(math.nan)))
        if i:
            d, agree = _agree(spectra[-2], spectra[-1], tol)
            diffs.append(d)
            ok.append(agree)
            if agree:
                break
        eps /= factor
    best = (ok.index(True) if any(ok) else int(np.argmin(diffs))) + 1
    return Estimate(
        multipliers=spectra[best],
        eps=eps_tried[best],
        eps_tried=eps_tried,
        largest=[float(np.abs(s).max()) for s in spectra],
        differences=diffs,
        converged=any(ok),
        jacobians=jacs,
    )


# -- known answer 1: a periodically driven damped oscillator ----------------------------
def _rk4(f, x, t, dt):
    k1 = f(t, x)
    k2 = f(t + dt / 2, x + dt / 2 * k1)
    k3 = f(t + dt / 2, x + dt / 2 * k2)
    k4 = f(t + dt, x + dt * k3)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def oscillator_map(
    omega_rad_s: float = 2 * math.pi,
    zeta: float = 0.1,
    period_s: float = 0.7,
    force: float = 1.0,
    n_sub: int = 2000,
) -> Map:
    """The once-per-period map of x'' + 2ζω x' + ω² x = F cos(2π t / T) on z = (x, x'),
    integrated by RK4 with ``n_sub`` substeps a period (the drive's phase is the section's)."""
    w, T = float(omega_rad_s), float(period_s)

    def f(t, x):
        return np.array(
            [x[1], force * math.cos(2 * math.pi * t / T) - 2 * zeta * w * x[1] - w * w * x[0]]
        )

    def fmap(z):
        x = np.asarray(z, dtype=float)
        dt = T / n_sub
        for i in range(n_sub):
            x = _rk4(f, x, i * dt, dt)
        return x

    return fmap


def oscillator_multipliers(
    omega_rad_s: float = 2 * math.pi, zeta: float = 0.1, period_s: float = 0.7
) -> np.ndarray:
    """The exact multipliers e^{sT} of :func:`oscillator_map`, largest modulus first."""
    w = omega_rad_s
    root = np.sqrt(complex(zeta * zeta - 1.0))
    s = np.array([w * (-zeta + root), w * (-zeta - root)])
    return _by_modulus(np.exp(s * period_s))


# -- known answer 2: the rimless wheel ---------------------------------------------------
def rimless_wheel_fixed_point(alpha_rad: float, gamma_rad: float, g_over_l: float) -> float:
    """The post-impact rate ω* [rad/s] of the rimless wheel's steady roll (module docstring)."""
    c2 = math.cos(2 * alpha_rad) ** 2
    return math.sqrt(4 * g_over_l * math.sin(alpha_rad) * math.sin(gamma_rad) * c2 / (1 - c2))


def rimless_wheel_map(
    alpha_rad: float = 0.3, gamma_rad: float = 0.08, g_over_l: float = 9.81, dt_s: float = 5e-4
) -> Map:
    """The rimless wheel's stride map on the post-impact rate z = (ω,) [rad/s]: the stance
    spoke φ'' = (g/l) sin φ integrated by RK4 from φ = γ − α until φ = γ + α (the crossing
    located by bisection on the last substep), then the impact ω⁺ = cos(2α) ω⁻. A wheel too
    slow to pass over the top returns ω = NaN."""
    a, g = float(alpha_rad), float(gamma_rad)

    def f(_t, x):
        return np.array([x[1], g_over_l * math.sin(x[0])])

    def fmap(z):
        omega = float(np.asarray(z, dtype=float).ravel()[0])
        x = np.array([g - a, omega])
        end = g + a
        for _ in range(int(100 / dt_s)):
            nxt = _rk4(f, x, 0.0, dt_s)
            if nxt[0] >= end:
                lo, hi = 0.0, dt_s
                for _ in range(60):
                    mid = (lo + hi) / 2
                    if _rk4(f, x, 0.0, mid)[0] >= end:
                        hi = mid
                    else:
                        lo = mid
                x = _rk4(f, x, 0.0, hi)
                return np.array([math.cos(2 * a) * x[1]])
            if nxt[1] <= 0.0 and nxt[0] < 0.0:
                return np.array([math.nan])  # rolls back: no step
            x = nxt
        return np.array([math.nan])

    return fmap


def validation(eps0: float = 1e-2) -> dict:
    """The machinery on both known answers: the estimate, the exact value and their error
    (the figures of docs/beyond_the_paper.md "Validation")."""
    out = {}
    for zeta in (0.1, -0.05):
        fmap = oscillator_map(zeta=zeta)
        z = np.zeros(2)
        est = converged_multipliers(lambda e, z=z, fmap=fmap: central_jacobian(fmap, z, e), eps0)
        exact = oscillator_multipliers(zeta=zeta)
        out[f"oscillator zeta={zeta}"] = {
            "estimate": [[float(v.real), float(v.imag)] for v in est.multipliers],
            "exact": [[float(v.real), float(v.imag)] for v in exact],
            "error": spectrum_difference(est.multipliers, exact),
            "eps": est.eps,
            "converged": est.converged,
        }
    alpha, gamma = 0.3, 0.08
    fmap = rimless_wheel_map(alpha, gamma)
    w_star = rimless_wheel_fixed_point(alpha, gamma, 9.81)
    samples = iterate(fmap, [1.5 * w_star], 40)
    z = samples[-1]
    est = converged_multipliers(lambda e: central_jacobian(fmap, z, e), eps0)
    exact = math.cos(2 * alpha) ** 2
    out["rimless wheel"] = {
        "fixed_point": float(z[0]),
        "fixed_point_exact": w_star,
        "estimate": float(est.multipliers[0].real),
        "exact": exact,
        "error": abs(float(est.multipliers[0].real) - exact),
        "eps": est.eps,
        "converged": est.converged,
        "distances": fixed_point_distances(samples)[-3:].tolist(),
    }
    return out
