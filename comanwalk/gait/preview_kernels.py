"""Compiled arithmetic of the preview controller: the Riccati recursion, the gains and the
cart-table run (numba, no fastmath; explicit sums in a fixed order, no BLAS or LAPACK, so
the same bits on every CPU: :mod:`comanwalk.exact`).

:mod:`comanwalk.gait.preview` is the interface and states the equations; this module is
imported on first use.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from comanwalk import _numba_cache
from comanwalk.exact import check_numba

check_numba()
_numba_cache.install()


@njit(cache=True, inline="always")
def _matmul(a, b, out):
    n, m, p = a.shape[0], a.shape[1], b.shape[1]
    for i in range(n):
        for j in range(p):
            acc = 0.0
            for k in range(m):
                acc += a[i, k] * b[k, j]
            out[i, j] = acc


@njit(cache=True, inline="always")
def _pb_and_s(p, b, r, pb):
    """pb = P B, and returns S = R + Bᵀ P B (one input: B (n,), R a scalar)."""
    n = b.shape[0]
    for i in range(n):
        acc = 0.0
        for k in range(n):
            acc += p[i, k] * b[k]
        pb[i] = acc
    s = r
    for i in range(n):
        s += b[i] * pb[i]
    return s


@njit(cache=True)
def riccati_step(p, a, b, q, r, out):
    """out = Aᵀ P A − (Aᵀ P B)(R + Bᵀ P B)⁻¹(Bᵀ P A) + Q, symmetrized, for one input
    (B (n,), R a scalar)."""
    n = a.shape[0]
    pb = np.empty(n)
    s = _pb_and_s(p, b, r, pb)
    apb = np.empty(n)  # Aᵀ P B (= (Bᵀ P A)ᵀ term by term)
    for j in range(n):
        acc = 0.0
        for i in range(n):
            acc += pb[i] * a[i, j]
        apb[j] = acc
    pa = np.empty((n, n))
    _matmul(p, a, pa)
    nxt = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += a[k, i] * pa[k, j]
            nxt[i, j] = (acc - apb[i] * (apb[j] / s)) + q[i, j]
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.5 * (nxt[i, j] + nxt[j, i])


@njit(cache=True, nogil=True)  # run by comanwalk.interruptible.call
def riccati_iterate(a, b, q, r, tol, max_iter, out):
    """Fixed-point iteration of :func:`riccati_step` from P = Q until the largest change is
    at most ``tol`` times the largest entry; P into ``out``. Returns the iterations taken,
    or −1 (not converged) or −2 (not finite)."""
    n = a.shape[0]
    p = q.copy()
    nxt = np.empty((n, n))
    for it in range(1, max_iter + 1):
        riccati_step(p, a, b, q, r, nxt)
        change = 0.0
        scale = 0.0
        for i in range(n):
            for j in range(n):
                v = nxt[i, j]
                if not np.isfinite(v):
                    return -2
                d = abs(v - p[i, j])
                if d > change:
                    change = d
                if abs(v) > scale:
                    scale = abs(v)
        if change <= tol * scale:
            out[:, :] = nxt
            return it
        p[:, :] = nxt
    return -1


@njit(cache=True, nogil=True)  # run by comanwalk.interruptible.call
def gains(p, a, b, r, n_preview, k_out, gd_out):
    """K = (R + Bᵀ P B)⁻¹ Bᵀ P A into ``k_out`` (n,) and the preview gains
    Gd(j+1) = −(R + Bᵀ P B)⁻¹ Bᵀ (A_cᵀ)ʲ P e₁, A_c = A − B K, into ``gd_out``."""
    n = a.shape[0]
    pb = np.empty(n)
    s = _pb_and_s(p, b, r, pb)
    for j in range(n):
        acc = 0.0
        for i in range(n):
            acc += pb[i] * a[i, j]
        k_out[j] = acc / s
    ac = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            ac[i, j] = a[i, j] - b[i] * k_out[j]
    v = np.empty(n)
    w = np.empty(n)
    for i in range(n):
        v[i] = p[i, 0]
    for jj in range(n_preview):
        acc = 0.0
        for i in range(n):
            acc += b[i] * v[i]
        gd_out[jj] = -acc / s
        for i in range(n):
            acc = 0.0
            for k in range(n):
                acc += ac[k, i] * v[k]
            w[i] = acc
        v[:] = w
    return s


@njit(cache=True)
def spectral_radius_below_one(m, squarings):
    """True when ‖M^(2^squarings)‖_max < 1e-6 (then the spectral radius of M is below 1:
    a stability check without an eigenvalue solver)."""
    n = m.shape[0]
    x = m.copy()
    y = np.empty((n, n))
    for _ in range(squarings):
        _matmul(x, x, y)
        x[:, :] = y
        big = 0.0
        for i in range(n):
            for j in range(n):
                if not np.isfinite(x[i, j]):
                    return False
                if abs(x[i, j]) > big:
                    big = abs(x[i, j])
        if big < 1e-6:
            return True
    return False


@njit(cache=True, nogil=True)  # run by comanwalk.interruptible.call
def cart_table(rel, gi, gx, gd, a, b, c, x0, xs):
    """Preview control of the cart-table model on the reference ``rel`` (K, M), taken
    relative to its first row and held at its last row beyond the end; CoM states into
    ``xs`` (K, M, 3), starting from ``x0`` (M, 3)."""
    n_k, n_m = rel.shape
    n_p = gd.shape[0]
    x = x0.copy()
    nx = np.empty(3)
    e_sum = np.zeros(n_m)
    for k in range(n_k):
        for m in range(n_m):
            f = 0.0  # Σ_j Gd[j] p_ref(k + 1 + j), the reference held at its last value
            for j in range(n_p):
                idx = k + 1 + j
                if idx > n_k - 1:
                    idx = n_k - 1
                f += rel[idx, m] * gd[j]
            for i in range(3):
                xs[k, m, i] = x[m, i]
            zmp = (x[m, 0] * c[0] + x[m, 1] * c[1]) + x[m, 2] * c[2]
            e_sum[m] += zmp - rel[k, m]
            gxx = (x[m, 0] * gx[0] + x[m, 1] * gx[1]) + x[m, 2] * gx[2]
            u = ((-gi) * e_sum[m] - gxx) - f
            for i in range(3):
                nx[i] = ((x[m, 0] * a[i, 0] + x[m, 1] * a[i, 1]) + x[m, 2] * a[i, 2]) + u * b[i]
            for i in range(3):
                x[m, i] = nx[i]
