"""The importance weights of RLPF (§4): the transformation ``g`` of the rewards and the
mode-preserving replacement rules (niching), as named, parameterized tables.

Transformation ``g``
The paper allows "an arbitrary non-negative function" and uses none in particular. The
default here is ``"rank"``: ``g(R_i)`` is the rank of ``R_i`` in ``S`` (1 for the worst,
``|S|`` for the best, ties averaged). With the identity, the paper's own reward (eq. (4)) gives
a fallen trial at most 1000 and a stable one 1000-2000, so the best particle is picked at
most about twice as often as a fall: selection is weak and the search stays close to uniform.
Ranks give the best of ``σ`` particles ``σ`` times the weight of the worst whatever the
reward's scale or offset, need no tuning, work unchanged for negative rewards, and keep every
weight positive, so no particle is ever starved outright. On Himmelblau's function (tests)
ranks kept 2.7 of 4 optima against 2.3 for the identity/shift (mean of 30 seeds) at the same
concentration, and nearly doubled the concentration under niching. Their cost: the size of a
reward gap is ignored (a 1-point and a 1000-point lead weigh the same); use ``"exp"`` or
``"power"`` when the gap should count. See :data:`TRANSFORMS` for the
alternatives (``"identity"``, ``"shift"``, ``"exp"``, ``"power"``) and ``transform=`` in
:class:`RLPF` for callables. All transforms are applied *array-wise* to the rewards of ``S``
(so ``g`` may depend on the set, as ranks do); an elementwise function is a special case.
Weights that are all zero fall back to uniform selection over ``S``.

Beyond Algorithm 1: niching (``niching=``, off by default)
---------------------------------------------------------
The faithful rule "drop the globally worst particle" combined with reward-proportional selection
lets the richest mode crowd the others out of ``S``. Two mode-preserving rules are offered:

``"rtr"`` (restricted tournament replacement, ``window`` default 3; recommended)
    When ``S`` is full, a new particle competes only with its ``window`` nearest particles in
    range-normalized space (Euclidean on ``(θ − low)/(high − low)``, ties to the older one); the
    one with the smallest ``g(R)`` among the new particle and those neighbours is removed (the
    same ties rule as above). ``window = 1`` is deterministic crowding, ``window ≥ σ`` recovers
    Algorithm 1. A mode is then only displaced by a better point that lands among its nearest
    particles. Window 1 keeps modes best but concentrates least (late trials keep refining
    poor leftovers of the uniform phase); 3 kept 3.8 of Himmelblau's 4 optima at twice the
    concentration of window 1, 5 kept 3.7 at three times.
``"sharing"`` (fitness sharing, ``radius`` in range-normalized units, default 0.1)
    Both selection and removal use ``g(R_i) / m_i`` with the niche count
    ``m_i = Σ_j max(0, 1 − d_ij / radius)`` (``m_i ≥ 1``): a crowded mode is picked less often and
    loses its members first. It kept 3.5 of 4 optima with the faithful concentration, but
    depends on a radius matched to the size of the modes.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from comanwalk.exact import exp_each, power_each

__all__ = ["DEFAULT_TRANSFORM", "NICHING", "TRANSFORMS", "TransformFn", "apply_transform"]

TransformFn = Callable[[np.ndarray], np.ndarray]

#: Transform names and their parameters with defaults. Every transform is applied to the array of
#: rewards ``r`` of the current particle set and returns non-negative weights.
#:
#: * ``"identity"``: ``r``, shifted by ``−min(r)`` only if some reward is negative (the paper's
#:   "a constant positive number can be added to the reward").
#: * ``"shift"``: ``r − min(r)``; the worst particle of the set gets weight 0.
#: * ``"rank"`` (default): average ranks, 1 (worst) .. ``|S|`` (best).
#: * ``"exp"``: ``exp((r − max r) / (temperature · (max r − min r)))``, a softmax whose temperature
#:   is a fraction of the rewards' spread in the set: the worst particle weighs
#:   ``exp(−1/temperature)`` of the best.
#: * ``"power"``: ``((r − min r) / (max r − min r)) ** exponent``.
TRANSFORMS: dict[str, dict[str, float]] = {
    "identity": {},
    "shift": {},
    "rank": {},
    "exp": {"temperature": 0.25},
    "power": {"exponent": 2.0},
}

#: Niching rules and their parameters with defaults (see the module docstring).
NICHING: dict[str, dict[str, float]] = {
    "rtr": {"window": 3},
    "sharing": {"radius": 0.1},
}

DEFAULT_TRANSFORM = "rank"


def _average_ranks(r: np.ndarray) -> np.ndarray:
    """Ranks 1..k of ``r`` (ascending), ties given their average rank."""
    values, inverse, counts = np.unique(r, return_inverse=True, return_counts=True)
    starts = np.cumsum(counts) - counts  # number of strictly smaller values
    return (starts + (counts + 1) / 2.0)[inverse].astype(float)


def apply_transform(rewards: np.ndarray, name: str, params: Mapping[str, float]) -> np.ndarray:
    """Apply a named transformation ``g`` to the rewards of a particle set.

    Args:
        rewards: Rewards of the set, shape ``(k,)``, finite.
        name: One of :data:`TRANSFORMS`.
        params: Its parameters (complete, see :data:`TRANSFORMS`).

    Returns:
        Non-negative finite weights, shape ``(k,)`` (not normalized; may be all zero).
    """
    r = np.asarray(rewards, dtype=float)
    if r.size == 0:
        return r.copy()
    lo, hi = float(r.min()), float(r.max())
    spread = hi - lo
    if name == "identity":
        return r - lo if lo < 0.0 else r.copy()
    if name == "shift":
        return r - lo
    if name == "rank":
        return _average_ranks(r)
    if name == "exp":
        if spread == 0.0 or not math.isfinite(spread):
            return np.ones_like(r)
        return exp_each((r - hi) / (params["temperature"] * spread))  # libm, not numpy's SIMD
    if name == "power":
        if spread == 0.0 or not math.isfinite(spread):
            return np.ones_like(r)
        return power_each((r - lo) / spread, params["exponent"])
    raise ValueError(f"transform: unknown name {name!r}; choose one of {sorted(TRANSFORMS)}")


def _is_int(x: Any) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def _is_real(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _parse_named(
    arg: str, value: str | Mapping[str, Any], table: dict[str, dict[str, float]]
) -> tuple[str, dict[str, float]]:
    """Parse ``"name"`` or ``{"name": ..., param: value}`` against a table of defaults."""
    if isinstance(value, str):
        name, given = value, {}
    elif isinstance(value, Mapping):
        given = dict(value)
        name = given.pop("name", None)
        if not isinstance(name, str):
            raise ValueError(f"{arg}: a mapping needs a string 'name' key, got {value!r}")
    else:
        raise ValueError(f"{arg}: expected a name or a mapping, got {type(value).__name__}")
    if name not in table:
        raise ValueError(f"{arg}: unknown name {name!r}; choose one of {sorted(table)}")
    params = dict(table[name])
    for key, val in given.items():
        if key not in params:
            allowed = sorted(params) or "none"
            raise ValueError(f"{arg}: {name!r} has no parameter {key!r} (parameters: {allowed})")
        if not _is_real(val) or not math.isfinite(val) or val <= 0:
            raise ValueError(f"{arg}: {name}.{key} must be a finite number > 0, got {val!r}")
        params[key] = val
    return name, params
