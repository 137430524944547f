r"""ZMP preview control of the cart-table model (paper §3; Kajita et al. 2003).

Pure numpy/scipy: the discretised cart-table model, the preview-control gains from its
discrete Riccati equation (cached per parameter set), and the CoM it produces for a sampled ZMP
reference (:func:`simulate_cart_table`, used by :func:`comanwalk.gait.pattern.make_pattern`).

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
import scipy.linalg

from comanwalk.errors import PatternError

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
        method: ``"scipy"`` (``scipy.linalg.solve_discrete_are``) or ``"iterate"``
            (fixed-point iteration of the Riccati recursion).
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


def _riccati_step(P, A, B, Q, R) -> np.ndarray:
    PB = P @ B
    S = R + B.T @ PB
    nxt = A.T @ P @ A - (A.T @ PB) @ np.linalg.solve(S, PB.T @ A) + Q
    return 0.5 * (nxt + nxt.T)


def _riccati_ok(P, A, B, Q, R) -> bool:
    """Finite, symmetric, positive semi-definite, satisfies its equation, stabilising."""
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
    """Fixed-point iteration of the Riccati recursion from P = Q until it stops changing."""
    P = Q.copy()
    for it in range(1, max_iter + 1):
        nxt = _riccati_step(P, A, B, Q, R)
        if not np.all(np.isfinite(nxt)):
            break
        if np.abs(nxt - P).max() <= tol * np.abs(nxt).max():
            return nxt, it
        P = nxt
    raise PatternError(f"Riccati iteration did not converge in {max_iter} steps")


@functools.lru_cache(maxsize=64)
def _preview_riccati_cached(zc, dt, q, r, g, method) -> RiccatiSolution:
    A, B, C = _cart_table(zc, dt, g)
    A_aug = np.zeros((4, 4))
    A_aug[0, 0] = 1.0
    A_aug[0, 1:] = C @ A
    A_aug[1:, 1:] = A
    B_aug = np.concatenate(([C @ B], B))[:, None]
    Q_aug = np.zeros((4, 4))
    Q_aug[0, 0] = q
    R = np.array([[r]])

    P, used, iterations = None, method, 0
    if method in ("auto", "scipy"):
        try:
            P = scipy.linalg.solve_discrete_are(A_aug, B_aug, Q_aug, R)
        except (np.linalg.LinAlgError, ValueError):
            P = None
        used = "scipy"
        if not _riccati_ok(P, A_aug, B_aug, Q_aug, R):
            if method == "scipy":
                raise PatternError(
                    f"scipy.linalg.solve_discrete_are gave no valid solution for "
                    f"zc={zc}, dt={dt}, q={q}, r={r}"
                )
            P = None
    if P is None:
        P, iterations = _iterate_riccati(A_aug, B_aug, Q_aug, R)
        used = "iterate"
        if not _riccati_ok(P, A_aug, B_aug, Q_aug, R):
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
        method: ``"auto"`` tries ``scipy.linalg.solve_discrete_are`` and falls back to the
            fixed-point iteration when it raises or its result is non-finite, not symmetric
            positive semi-definite, does not satisfy the equation or is not stabilising;
            ``"scipy"`` / ``"iterate"`` force one of them.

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
    P, A, B, R = sol.P, sol.A_aug, sol.B_aug, sol.R
    S = R + B.T @ P @ B
    K = np.linalg.solve(S, B.T @ P @ A)[0]  # (Gi, Gx)
    Ac = A - B @ K[None, :]
    Gd = np.empty(n_preview)
    v = P[:, 0].copy()  # P · I, I = (1, 0, 0, 0)
    for j in range(n_preview):  # Gd(j+1) = -S⁻¹ Bᵀ (Acᵀ)^j P I
        Gd[j] = -(B[:, 0] @ v) / S[0, 0]
        v = Ac.T @ v
    return float(K[0]), _readonly(K[1:].copy()), _readonly(Gd)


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
    rel = ref2 - origin
    if x0 is None:
        x = np.zeros((M, 3))
    else:
        x = np.broadcast_to(np.asarray(x0, dtype=float), (M, 3)).copy()
        if not np.all(np.isfinite(x)):
            raise PatternError("x0 must be finite")
        x[:, 0] -= origin

    # Preview term F[k] = Σ_j Gd[j-1]·p_ref(k+j), reference held at its last value.
    ext = np.concatenate((rel, np.repeat(rel[-1:], n_preview, axis=0)), axis=0)
    windows = np.lib.stride_tricks.sliding_window_view(ext[1:], n_preview, axis=0)  # (K, M, N)
    F = windows @ Gd

    xs = np.empty((K, M, 3))
    e_sum = np.zeros(M)
    for k in range(K):
        xs[k] = x
        e_sum += x @ C - rel[k]
        u = -Gi * e_sum - x @ Gx - F[k]
        x = x @ A.T + u[:, None] * B
    p = xs @ C + origin
    xs[:, :, 0] += origin
    if squeeze:
        return xs[:, 0, :], p[:, 0]
    return xs, p
