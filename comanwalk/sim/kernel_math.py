"""Scalar arithmetic of the compiled loop that must round exactly as the Python loop does.

:mod:`comanwalk.sim.kernel` repeats the reference loop's floating-point operations in the
same order; these numba functions are the pieces where "the same formula" is not enough:

* :func:`py_hypot` is CPython's ``math.hypot`` (``vector_norm`` of ``Modules/mathmodule.c``:
  the 3.10–3.11 form with Veltkamp splitting, the 3.12+ form with an exact product), which
  differs from the C library's ``hypot`` in the last bit in about 0.2 % of cases;
* :func:`quat_matrix` and :func:`euler_from_quat` are PyBullet's own formulas
  (``pybullet.c``);
* :func:`support_margin` is :func:`comanwalk.physics.support.support_margin` (the signed
  distance of a point to the convex hull of the loaded sole corners) on arrays.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from numba import njit

from comanwalk import _numba_cache
from comanwalk.exact import check_numba

check_numba()
_numba_cache.install()

_T27 = 134217729.0  # 2**27 + 1, Veltkamp's splitting constant
_PY312 = sys.version_info >= (3, 12)
_PYBULLET_PI = 3.1415926535897932384626433832795029  # pybullet.c's PYBULLET_PI


# -- scalar helpers that round exactly as the Python loop ----------------------------------
@njit(cache=True, inline="always")
def _split(x):
    t = x * _T27
    hi = t - (t - x)
    return hi, x - hi


@njit(cache=True)
def py_hypot(a, b):
    """``math.hypot(a, b)`` with CPython's rounding (its ``vector_norm`` for two values)."""
    x0 = abs(a)
    x1 = abs(b)
    mx = 0.0
    if x0 > mx:
        mx = x0
    if x1 > mx:
        mx = x1
    if math.isinf(mx):
        return mx
    if math.isnan(x0) or math.isnan(x1):
        return math.nan
    if mx == 0.0:
        return mx
    _, max_e = math.frexp(mx)
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    frac3 = 0.0
    if max_e < -1023:
        if _PY312:  # 3.12+: rescale the subnormals and recurse
            return 2.2250738585072014e-308 * py_hypot(
                x0 / 2.2250738585072014e-308, x1 / 2.2250738585072014e-308
            )
        for i in range(2):  # 3.10-3.11: divide by the largest
            x = (x0 if i == 0 else x1) / mx
            x = x * x
            old = csum
            csum += x
            frac1 += (old - csum) + x
        return mx * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -max_e)
    if _PY312:
        # dl_mul(x, x) = (x*x, fma(x, x, -x*x)); the error term is exact, so Dekker's
        # product gives the same pair without an fma instruction.
        for i in range(2):
            x = (x0 if i == 0 else x1) * scale
            hi = x * x
            xh, xl = _split(x)
            lo = ((xh * xh - hi) + 2.0 * xh * xl) + xl * xl
            s = csum + hi
            frac1 += lo
            frac2 += (csum - s) + hi
            csum = s
        h = math.sqrt(csum - 1.0 + (frac1 + frac2))
        hi = -h * h
        hh, hl = _split(h)
        lo = ((-hh * hh - hi) - 2.0 * hh * hl) - hl * hl
        s = csum + hi
        frac1 += lo
        frac2 += (csum - s) + hi
        csum = s
        x = csum - 1.0 + (frac1 + frac2)
        h += x / (2.0 * h)
        return h / scale
    for i in range(2):
        x = (x0 if i == 0 else x1) * scale
        hi, lo = _split(x)
        x = hi * hi
        old = csum
        csum += x
        frac1 += (old - csum) + x
        x = 2.0 * hi * lo
        old = csum
        csum += x
        frac2 += (old - csum) + x
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    hi, lo = _split(h)
    x = -hi * hi
    old = csum
    csum += x
    frac1 += (old - csum) + x
    x = -2.0 * hi * lo
    old = csum
    csum += x
    frac2 += (old - csum) + x
    x = -lo * lo
    old = csum
    csum += x
    frac3 += (old - csum) + x
    x = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + x / (2.0 * h)) / scale


@njit(cache=True)
def quat_matrix(q, out):
    """``pybullet.getMatrixFromQuaternion(q)`` into ``out`` (9,), row-major."""
    d = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
    s = 2.0 / d
    xs = q[0] * s
    ys = q[1] * s
    zs = q[2] * s
    wx = q[3] * xs
    wy = q[3] * ys
    wz = q[3] * zs
    xx = q[0] * xs
    xy = q[0] * ys
    xz = q[0] * zs
    yy = q[1] * ys
    yz = q[1] * zs
    zz = q[2] * zs
    out[0] = 1.0 - (yy + zz)
    out[1] = xy - wz
    out[2] = xz + wy
    out[3] = xy + wz
    out[4] = 1.0 - (xx + zz)
    out[5] = yz - wx
    out[6] = xz - wy
    out[7] = yz + wx
    out[8] = 1.0 - (xx + yy)


@njit(cache=True)
def euler_from_quat(q, out):
    """``pybullet.getEulerFromQuaternion(q)`` (roll, pitch, yaw) into ``out`` (3,)."""
    sqx = q[0] * q[0]
    sqy = q[1] * q[1]
    sqz = q[2] * q[2]
    squ = q[3] * q[3]
    sarg = -2 * (q[0] * q[2] - q[3] * q[1])
    if sarg <= -0.99999:
        out[0] = 0.0
        out[1] = -0.5 * _PYBULLET_PI
        out[2] = 2 * math.atan2(q[0], -q[1])
    elif sarg >= 0.99999:
        out[0] = 0.0
        out[1] = 0.5 * _PYBULLET_PI
        out[2] = 2 * math.atan2(-q[0], q[1])
    else:
        out[0] = math.atan2(2 * (q[1] * q[2] + q[3] * q[0]), squ - sqx - sqy + sqz)
        out[1] = math.asin(sarg)
        out[2] = math.atan2(2 * (q[0] * q[1] + q[3] * q[2]), squ + sqx - sqy - sqz)


@njit(cache=True)
def _dist_to_segment(x, y, ax, ay, bx, by):
    dx = bx - ax
    dy = by - ay
    L2 = dx * dx + dy * dy
    if L2 == 0:
        t = 0.0
    else:
        t = max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / L2))
    return py_hypot(x - (ax + t * dx), y - (ay + t * dy))


@njit(cache=True)
def _cross(ox, oy, ax, ay, bx, by):
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@njit(cache=True)
def support_margin(x, y, px, py, n):
    """:func:`comanwalk.physics.support.support_margin` of the point (x, y) and the first
    ``n`` points (px, py) [m]: the signed distance to the edge of their convex hull,
    positive inside. ``px`` and ``py`` are reordered in place."""
    # sorted(set(points)): insertion sort on (x, y), then drop exact duplicates.
    for i in range(1, n):
        kx = px[i]
        ky = py[i]
        j = i - 1
        while j >= 0 and (px[j] > kx or (px[j] == kx and py[j] > ky)):
            px[j + 1] = px[j]
            py[j + 1] = py[j]
            j -= 1
        px[j + 1] = kx
        py[j + 1] = ky
    m = 0
    for i in range(n):
        if m > 0 and px[i] == px[m - 1] and py[i] == py[m - 1]:
            continue
        px[m] = px[i]
        py[m] = py[i]
        m += 1
    if m == 0:
        return math.nan
    if m <= 2:
        return -_dist_to_segment(x, y, px[0], py[0], px[m - 1], py[m - 1])
    hx = np.empty(2 * m + 2)
    hy = np.empty(2 * m + 2)
    lo = 0
    for i in range(m):  # Andrew's monotone chain, lower hull
        while lo >= 2 and _cross(hx[lo - 2], hy[lo - 2], hx[lo - 1], hy[lo - 1], px[i], py[i]) <= 0:
            lo -= 1
        hx[lo] = px[i]
        hy[lo] = py[i]
        lo += 1
    ux = np.empty(m + 1)
    uy = np.empty(m + 1)
    up = 0
    for i in range(m - 1, -1, -1):  # upper hull
        while up >= 2 and _cross(ux[up - 2], uy[up - 2], ux[up - 1], uy[up - 1], px[i], py[i]) <= 0:
            up -= 1
        ux[up] = px[i]
        uy[up] = py[i]
        up += 1
    nh = 0
    for i in range(lo - 1):
        hx[nh] = hx[i]
        hy[nh] = hy[i]
        nh += 1
    for i in range(up - 1):
        hx[nh] = ux[i]
        hy[nh] = uy[i]
        nh += 1
    if nh < 3:
        return -_dist_to_segment(x, y, hx[0], hy[0], hx[nh - 1], hy[nh - 1])
    inside = True
    for i in range(nh):
        j = (i + 1) % nh
        if not _cross(hx[i], hy[i], hx[j], hy[j], x, y) >= 0:
            inside = False
            break
    d = math.inf
    for i in range(nh):
        j = (i + 1) % nh
        e = _dist_to_segment(x, y, hx[i], hy[i], hx[j], hy[j])
        if e < d:
            d = e
    return d if inside else -d


# -- the step loop ------------------------------------------------------------------------


@njit(cache=True)
def interp_rows(values, idx, w0, w, out):
    """out[n] = values[idx[n]] w0[n] + values[idx[n] + 1] w[n], row by row: the linear
    interpolation of :class:`comanwalk.sim.schedule._Interpolation` (each product rounded,
    then the sum, as numpy's elementwise form; written out because numpy's broadcast of a
    (N, 1) weight over 15 columns is the slowest part of a trial's set-up)."""
    for n in range(idx.shape[0]):
        i = idx[n]
        a, b = w0[n], w[n]
        for c in range(values.shape[1]):
            out[n, c] = values[i, c] * a + values[i + 1, c] * b
