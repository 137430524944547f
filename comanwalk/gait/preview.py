r"""ZMP preview control of the cart-table model (paper §3; Kajita et al. 2003).

The discretised cart-table model, the preview-control gains from its discrete Riccati
equation (cached per parameter set), and the CoM it produces for a sampled ZMP reference
(:func:`simulate_cart_table`, used by :func:`comanwalk.gait.pattern.make_pattern`). The
arithmetic of a plan runs in :mod:`comanwalk.gait.preview_kernels` (compiled, explicit sums,
no BLAS or LAPACK: the same gains and CoM to the last bit on every CPU, :mod:`comanwalk.exact`);
``scipy.linalg.solve_discrete_are`` remains as a cross-check (``method="scipy"``).

Cart-table model (paper §3, eq. "p = x − z_c/g·ẍ")
    .. math::

        p_x = x - \frac{z_c}{g}\ddot x, \qquad p_y = y - \frac{z_c}{g}\ddot y

    with state :math:`\mathbf{x} = (x, \dot x, \ddot x)` and input the CoM jerk :math:`u`,
    discretised exactly (triple integrator, zero-order hold on the jerk):

    .. math::

        \mathbf{x}_{k+1} = A\mathbf{x}_k + B u_k,\quad
        A = \begin{bmatrix}1&\Delta t&\Delta t^2/2\\0&1&\Delta t\\0&0&1\end{bmatrix},\quad
        B = \begin{bmatrix}\Delta t^3/6\\ \Delta t^2/2\\ \Delta t\end{bmatrix},\quad
        p_k = C\mathbf{x}_k,\ C = [1,\ 0,\ -z_c/g].

Preview control (Kajita et al. 2003, after Katayama et al. 1985)
    Augmented state :math:`(e_k, \Delta\mathbf{x}_k)` with the ZMP error
    :math:`e = p - p^{ref}`, input :math:`\Delta u_k`, cost
    :math:`\sum q e_k^2 + r \Delta u_k^2`. The summed control law is

    .. math::

        u_k = -G_i\sum_{i\le k} e_i - G_x\mathbf{x}_k - \sum_{j=1}^{N} G_d(j)\, p^{ref}_{k+j}

    ``Gd[0]`` multiplies :math:`p^{ref}_{k+1}`, ``Gd < 0`` and ``Gd[0] = -Gi``.
    :func:`simulate_cart_table` runs this law in coordinates relative to the first reference
    value, which is the incremental (Katayama) form started from rest: the CoM starts on the ZMP
    reference at rest (paper §3, "the initial position of the CoM and the ZMP should coincide").
"""

from __future__ import annotations

import functools
import math
import numbers
from dataclasses import dataclass
from typing import Literal

import numpy as np

from comanwalk.errors import PatternError
from comanwalk.interruptible import call

__all__ = [
    "RiccatiSolution",
    "preview_gains",
    "preview_riccati",
    "simulate_cart_table",
]


# --------------------------------------------------------------------------------------------
# Preview control of the cart-table model
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RiccatiSolution:
    """Solution of the preview-control discrete algebraic Riccati equation.

    .. math::

        P = \\tilde A^T P \\tilde A - \\tilde A^T P \\tilde B
            (R + \\tilde B^T P \\tilde B)^{-1} \\tilde B^T P \\tilde A + \\tilde Q

    Attributes:
        P: (4, 4) stabilising solution.
        A_aug: (4, 4) augmented state matrix, state ``(e, Δx, Δẋ, Δẍ)``.
        B_aug: (4, 1) augmented input matrix, input ``Δu`` (jerk increment).
        Q_aug: (4, 4) state weight ``diag(q, 0, 0, 0)``.
        R: (1, 1) input weight ``[[r]]``.
        A: (3, 3), B: (3,), C: (3,) cart-table matrices (see the module docstring).
        method: ``"iterate"`` (fixed-point iteration of the Riccati recursion, compiled and
            CPU-independent) or ``"scipy"`` (``scipy.linalg.solve_discrete_are``, LAPACK).
        iterations: number of recursion steps for ``"iterate"``, 0 for ``"scipy"``.
    """

    P: np.ndarray
    A_aug: np.ndarray
    B_aug: np.ndarray
    Q_aug: np.ndarray
    R: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    method: str
    iterations: int

    def residual(self) -> np.ndarray:
        """Right-hand side minus left-hand side of the Riccati equation, shape (4, 4)."""
        return _riccati_step(self.P, self.A_aug, self.B_aug, self.Q_aug, self.R) - self.P


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    a.setflags(write=False)
    return a


def _check_preview_args(zc: float, dt: float, q: float, r: float, g: float) -> None:
    for name, value in (("zc", zc), ("dt", dt), ("q", q), ("r", r), ("g", g)):
        if not (math.isfinite(value) and value > 0.0):
            raise PatternError(f"{name} must be a finite number > 0, got {value!r}")


def _cart_table(zc: float, dt: float, g: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    A = np.array([[1.0, dt, dt * dt / 2.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    B = np.array([dt**3 / 6.0, dt * dt / 2.0, dt])
    C = np.array([1.0, 0.0, -zc / g])
    return A, B, C


def _kernels():
    from comanwalk.gait import preview_kernels

    return preview_kernels


def _riccati_step(P, A, B, Q, R) -> np.ndarray:
    """One step of the Riccati recursion (compiled: CPU-independent)."""
    out = np.empty(A.shape)
    _kernels().riccati_step(
        np.ascontiguousarray(P, dtype=float),
        np.ascontiguousarray(A),
        np.ascontiguousarray(B[:, 0]),
        np.ascontiguousarray(Q),
        float(R[0, 0]),
        out,
    )
    return out


def _riccati_ok_exact(P, A, B, Q, R) -> bool:
    """The checks of :func:`_riccati_ok` in CPU-independent arithmetic (no eigenvalue
    solver): finite, symmetric, its equation satisfied, the closed loop stable (the
    spectral radius of A − B K below 1, shown by repeated squaring)."""
    if P is None or P.shape != A.shape or not np.all(np.isfinite(P)):
        return False
    scale = float(np.abs(P).max())
    if scale == 0.0 or np.abs(P - P.T).max() > 1e-8 * scale or np.diag(P).min() < 0.0:
        return False
    if np.abs(_riccati_step(P, A, B, Q, R) - P).max() > 1e-7 * scale:
        return False
    k = np.empty(A.shape[0])
    _kernels().gains(
        np.ascontiguousarray(P), A, np.ascontiguousarray(B[:, 0]), float(R[0, 0]), 0, k, np.empty(0)
    )
    closed = A - B * k[None, :]
    return bool(_kernels().spectral_radius_below_one(np.ascontiguousarray(closed), 40))


def _solve_with_scipy(A, B, Q, R) -> np.ndarray | None:
    """``scipy.linalg.solve_discrete_are`` (LAPACK: its last bits depend on the CPU; the
    cross-check of ``method="scipy"``, never a trial's gains), None where it fails."""
    import scipy.linalg

    try:
        return scipy.linalg.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError):
        return None


def _riccati_ok(P, A, B, Q, R) -> bool:
    """Finite, symmetric, positive semi-definite, satisfies its equation, stabilising
    (LAPACK's eigenvalues: the checks of the ``"scipy"`` cross-check only)."""
    if P is None or P.shape != A.shape or not np.all(np.isfinite(P)):
        return False
    scale = float(np.abs(P).max())
    if scale == 0.0 or np.abs(P - P.T).max() > 1e-8 * scale:
        return False
    if np.linalg.eigvalsh(0.5 * (P + P.T)).min() < -1e-9 * scale:
        return False
    if np.abs(_riccati_step(P, A, B, Q, R) - P).max() > 1e-7 * scale:
        return False
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return bool(np.abs(np.linalg.eigvals(A - B @ K)).max() < 1.0)


def _iterate_riccati(A, B, Q, R, tol=1e-13, max_iter=200_000) -> tuple[np.ndarray, int]:
    """Fixed-point iteration of the Riccati recursion from P = Q until it stops changing
    (compiled: the same P to the last bit on every CPU)."""
    P = np.empty(A.shape)
    it = call(
        _kernels().riccati_iterate,
        np.ascontiguousarray(A),
        np.ascontiguousarray(B[:, 0]),
        np.ascontiguousarray(Q),
        float(R[0, 0]),
        float(tol),
        int(max_iter),
        P,
    )
    if it < 0:
        raise PatternError(f"Riccati iteration did not converge in {max_iter} steps")
    return P, it


@functools.lru_cache(maxsize=64)
def _preview_riccati_cached(zc, dt, q, r, g, method) -> RiccatiSolution:
    A, B, C = _cart_table(zc, dt, g)
    A_aug = np.zeros((4, 4))
    A_aug[0, 0] = 1.0
    A_aug[0, 1:] = [(C[0] * A[0, j] + C[1] * A[1, j]) + C[2] * A[2, j] for j in range(3)]
    A_aug[1:, 1:] = A
    B_aug = np.array([(C[0] * B[0] + C[1] * B[1]) + C[2] * B[2], *B])[:, None]
    Q_aug = np.zeros((4, 4))
    Q_aug[0, 0] = q
    R = np.array([[r]])

    iterations = 0
    if method == "scipy":
        P = _solve_with_scipy(A_aug, B_aug, Q_aug, R)
        used = "scipy"
        if not _riccati_ok(P, A_aug, B_aug, Q_aug, R):
            raise PatternError(
                f"scipy.linalg.solve_discrete_are gave no valid solution for "
                f"zc={zc}, dt={dt}, q={q}, r={r}"
            )
    else:
        P, iterations = _iterate_riccati(A_aug, B_aug, Q_aug, R)
        used = "iterate"
        if not _riccati_ok_exact(P, A_aug, B_aug, Q_aug, R):
            raise PatternError(
                f"no stabilising Riccati solution for zc={zc}, dt={dt}, q={q}, r={r}"
            )
    return RiccatiSolution(
        P=_readonly(P),
        A_aug=_readonly(A_aug),
        B_aug=_readonly(B_aug),
        Q_aug=_readonly(Q_aug),
        R=_readonly(R),
        A=_readonly(A),
        B=_readonly(B),
        C=_readonly(C),
        method=used,
        iterations=iterations,
    )


def preview_riccati(
    zc: float,
    dt: float,
    q: float = 1.0,
    r: float = 1e-6,
    g: float = 9.81,
    *,
    method: Literal["auto", "scipy", "iterate"] = "auto",
) -> RiccatiSolution:
    """Solve the preview-control Riccati equation of the cart-table model (cached).

    Args:
        zc: CoM height [m].
        dt: sampling period [s].
        q: weight of the squared ZMP error [1/m²].
        r: weight of the squared jerk increment.
        g: gravity [m/s²].
        method: ``"auto"`` and ``"iterate"``: the fixed-point iteration of the Riccati
            recursion from P = Q (compiled; the same bits on every CPU), checked to be
            finite, symmetric, to satisfy its equation and to stabilise the loop;
            ``"scipy"``: ``scipy.linalg.solve_discrete_are`` (LAPACK, whose last bits depend
            on the CPU: a cross-check, never used for a trial), checked the same way with
            eigenvalues.

    Returns:
        The solution with the augmented matrices (arrays are read-only: they are shared).

    Raises:
        PatternError: a non-positive or non-finite argument, or no valid solution.
    """
    zc, dt, q, r, g = (float(v) for v in (zc, dt, q, r, g))
    _check_preview_args(zc, dt, q, r, g)
    if method not in ("auto", "scipy", "iterate"):
        raise PatternError(f"method must be 'auto', 'scipy' or 'iterate', got {method!r}")
    return _preview_riccati_cached(zc, dt, q, r, g, method)


@functools.lru_cache(maxsize=64)
def _preview_gains_cached(zc, dt, n_preview, q, r, g, method):
    sol = _preview_riccati_cached(zc, dt, q, r, g, method)
    k = np.empty(4)
    gd = np.empty(n_preview)
    call(
        _kernels().gains,
        np.ascontiguousarray(sol.P),
        np.ascontiguousarray(sol.A_aug),
        np.ascontiguousarray(sol.B_aug[:, 0]),
        float(sol.R[0, 0]),
        n_preview,
        k,
        gd,
    )
    return float(k[0]), _readonly(k[1:].copy()), _readonly(gd)


def preview_gains(
    zc: float,
    dt: float,
    n_preview: int,
    q: float = 1.0,
    r: float = 1e-6,
    g: float = 9.81,
    *,
    method: Literal["auto", "scipy", "iterate"] = "auto",
) -> tuple[float, np.ndarray, np.ndarray]:
    """Preview-control gains of the cart-table model (Kajita et al. 2003), cached.

    The control law is
    ``u(k) = −Gi·Σ_{i≤k} e(i) − Gx·x(k) − Σ_{j=1..N} Gd[j−1]·p_ref(k+j)`` with
    ``e = p − p_ref``, ``x = (position, velocity, acceleration)`` of the CoM and ``u`` its jerk.

    Args:
        zc: CoM height [m].
        dt: sampling period [s].
        n_preview: number of preview samples N (horizon ``N·dt`` [s]).
        q: weight of the squared ZMP error.
        r: weight of the squared jerk increment.
        g: gravity [m/s²].
        method: Riccati solver, see :func:`preview_riccati`.

    Returns:
        ``(Gi, Gx, Gd)``: Gi a float, Gx shape (3,), Gd shape (n_preview,) with ``Gd[0] = −Gi``.
        The arrays are read-only (shared by the cache). Kajita's example (zc = 0.814 m,
        dt = 5 ms, N = 320, q = 1, r = 1e-6) gives Gi ≈ 618.7, Gx ≈ (7.272e4, 2.155e4, 177.0),
        Gd[:3] ≈ (−618.7, −777.5, −952.3).
    """
    if isinstance(n_preview, bool) or not isinstance(n_preview, numbers.Integral):
        raise PatternError(f"n_preview must be an integer >= 1, got {n_preview!r}")
    if n_preview < 1:
        raise PatternError(f"n_preview must be an integer >= 1, got {n_preview!r}")
    sol = preview_riccati(zc, dt, q, r, g, method=method)  # validates the scalars
    return _preview_gains_cached(
        float(zc), float(dt), int(n_preview), float(q), float(r), float(g), sol.method
    )


def simulate_cart_table(
    p_ref: np.ndarray,
    zc: float,
    dt: float,
    n_preview: int,
    x0: np.ndarray | None = None,
    *,
    q: float = 1.0,
    r: float = 1e-6,
    g: float = 9.81,
) -> tuple[np.ndarray, np.ndarray]:
    """Run the preview controller on the cart-table model over a ZMP reference.

    The reference is extended beyond its end by holding its last value for the preview horizon.
    The law is run relative to ``p_ref[0]`` (the incremental form from rest), so with the default
    ``x0`` the CoM starts on the first reference value at rest and stays there while the
    reference does.

    Args:
        p_ref: ZMP reference [m], shape (K,) for one axis or (K, M) for M independent axes
            (e.g. M = 2 for x and y), sampled every ``dt``.
        zc, dt, n_preview, q, r, g: see :func:`preview_gains`.
        x0: initial CoM state (position [m], velocity [m/s], acceleration [m/s²]), shape (3,)
            or (M, 3); default ``(p_ref[0], 0, 0)`` per axis.

    Returns:
        ``(x, p)``: the CoM state, shape ``p_ref.shape + (3,)``, and the cart-table ZMP
        ``p = x − zc/g·ẍ``, shape ``p_ref.shape``, at the same samples (``x[0] = x0``).
    """
    ref = np.asarray(p_ref, dtype=float)
    if ref.ndim not in (1, 2) or ref.shape[0] < 1:
        raise PatternError(f"p_ref must have shape (K,) or (K, M) with K >= 1, got {ref.shape}")
    if not np.all(np.isfinite(ref)):
        raise PatternError("p_ref must be finite")
    squeeze = ref.ndim == 1
    ref2 = ref[:, None] if squeeze else ref
    K, M = ref2.shape
    Gi, Gx, Gd = preview_gains(zc, dt, n_preview, q, r, g)
    sol = preview_riccati(zc, dt, q, r, g)
    A, B, C = sol.A, sol.B, sol.C

    origin = ref2[0].copy()
    rel = np.ascontiguousarray(ref2 - origin)
    if x0 is None:
        x = np.zeros((M, 3))
    else:
        x = np.broadcast_to(np.asarray(x0, dtype=float), (M, 3)).copy()
        if not np.all(np.isfinite(x)):
            raise PatternError("x0 must be finite")
        x[:, 0] -= origin

    xs = np.empty((K, M, 3))
    call(
        _kernels().cart_table,
        rel, Gi, np.ascontiguousarray(Gx), np.ascontiguousarray(Gd), A, B, C, x, xs,
    )  # fmt: skip
    p = (xs[:, :, 0] * C[0] + xs[:, :, 1] * C[1]) + xs[:, :, 2] * C[2] + origin
    xs[:, :, 0] += origin
    if squeeze:
        return xs[:, 0, :], p[:, 0]
    return xs, p
