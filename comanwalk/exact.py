"""CPU-independent arithmetic: the rule every number of a trial is made by, and its helpers.

A trial's result must be a function of θ and the configuration alone, bit for bit, on any
x86-64 CPU (README, "Exact re-simulation on any CPU"). A walk is chaotic: a last-bit difference in
the plan grows into another fall time or another outcome. Two kinds of library code round
differently from one CPU to the next, and neither may make a number of a trial (the plan,
preview control, the leg IK, the feed-forward, the simulation's own arithmetic, the
measures):

* **BLAS and LAPACK** (``@``/``matmul``/``dot``/``inner`` on arrays, ``np.linalg``,
  ``scipy.linalg``): OpenBLAS picks its kernels at run time (Haswell on an AVX2 machine,
  SkylakeX on an AVX-512 one) and they sum in different orders, with and without FMA;
* **numpy's CPU-dispatched loops** (``einsum``, and the transcendental ufuncs on arrays:
  ``sin``, ``cos``, ``exp``, ``arctan2``, ``arcsin``, ``arccos``, ``power``, …): numpy runs an
  AVX2, AVX-512 or SVML version of the loop by the CPU, and they differ in the last bit.

What is exact everywhere, and what the trial path uses instead:

* numpy's elementwise ``+ − × ÷``, ``sqrt``, ``abs``, ``minimum``/``maximum``/``clip``,
  comparisons and indexing: IEEE 754 rounds each of them uniquely, so every SIMD width gives
  the same bits (numpy never fuses two ufunc calls into one FMA);
* numba-compiled loops (:mod:`comanwalk.robot.kernels`, :mod:`comanwalk.gait.preview_kernels`,
  :mod:`comanwalk.sim.kernel`) written as explicit scalar sums in a fixed order. numba is used
  without ``fastmath``: LLVM then carries no ``contract`` or ``reassoc`` flag on any
  floating-point instruction, so it neither fuses a multiply and an add into an FMA nor
  reorders a sum when it vectorizes for a wider CPU (tests/test_exact.py reads the compiled
  machine code of every kernel and finds no FMA instruction in it). Intel's SVML, which
  would give numba vectorized transcendental functions, is switched off before numba loads
  (:mod:`comanwalk._numba_env`, run by ``import comanwalk``);
* scalar transcendental functions (``math.sin``, ``math.atan2``, …, and the same calls
  inside numba code) go to the C library's ``libm`` one value at a time.

**The floor.** glibc's ``libm`` picks an FMA build of some functions (``sin``, ``cos``,
``exp``, ``atan``, …) on a CPU that has FMA3, a plain SSE2 build on one that has not. Every
x86-64 CPU with AVX2 (Intel since Haswell, AMD since Excavator and every Zen) and every
AVX-512 CPU has FMA3, so they all run the same builds; a pre-2013 CPU without FMA may differ
in the last bit. PyBullet itself calls the same ``libm`` (quaternion integration), so no
choice inside comanwalk could move this floor.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np


def check_numba() -> None:
    """Raise RuntimeError if numba runs with SVML (numba was imported before comanwalk in a
    process that has Intel's SVML library): the kernels would not be CPU-independent."""
    import numba

    if numba.config.USING_SVML:
        raise RuntimeError(
            "numba uses Intel SVML, whose vector math rounds unlike libm: set "
            "NUMBA_DISABLE_INTEL_SVML=1 (or import comanwalk before numba)"
        )


def total(values: Iterable[float]) -> float:
    """Σ values, added left to right in floating point (a fixed order on every CPU)."""
    acc = 0.0
    for v in values:
        acc += float(v)
    return acc


def weighted_mean_rows(weights: Sequence[float], points: np.ndarray) -> np.ndarray:
    """Σ_i w_i p_i / Σ_i w_i over the rows of ``points`` (M, D), left to right (the
    whole-body CoM from link masses and positions without a BLAS product)."""
    pts = np.asarray(points, dtype=float)
    acc = np.zeros(pts.shape[1])
    for w, p in zip(weights, pts, strict=True):
        acc = acc + float(w) * p
    return acc / total(weights)


def exp_each(x: np.ndarray) -> np.ndarray:
    """``exp`` of every element through ``math.exp`` (libm, one value at a time) instead of
    numpy's CPU-dispatched loop."""
    a = np.asarray(x, dtype=float)
    return np.array([math.exp(v) for v in a.ravel()], dtype=float).reshape(a.shape)


def power_each(x: np.ndarray, exponent: float) -> np.ndarray:
    """``x ** exponent`` of every element through Python's ``**`` (libm ``pow``)."""
    a = np.asarray(x, dtype=float)
    e = float(exponent)
    return np.array([float(v) ** e for v in a.ravel()], dtype=float).reshape(a.shape)


def matrix_quaternion(rot) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix (3, 3), by Shepperd's method in
    plain float arithmetic (the largest of the four squared components is solved first)."""
    r = [[float(rot[i][j]) for j in range(3)] for i in range(3)]
    tr = (r[0][0] + r[1][1]) + r[2][2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = ((r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s, 0.25 * s)
    elif r[0][0] > r[1][1] and r[0][0] > r[2][2]:
        s = 2.0 * math.sqrt(((1.0 + r[0][0]) - r[1][1]) - r[2][2])
        q = (0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s, (r[2][1] - r[1][2]) / s)
    elif r[1][1] > r[2][2]:
        s = 2.0 * math.sqrt(((1.0 + r[1][1]) - r[0][0]) - r[2][2])
        q = ((r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s, (r[0][2] - r[2][0]) / s)
    else:
        s = 2.0 * math.sqrt(((1.0 + r[2][2]) - r[0][0]) - r[1][1])
        q = ((r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s, (r[1][0] - r[0][1]) / s)
    n = math.sqrt(((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)
