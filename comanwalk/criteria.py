"""What a stored trial is: stable, walking, or neither (one definition for every command).

``stable``
    did not fall and status ``ok`` (infeasible, failed and timed-out trials count as fallen);
``walking``
    stable, every landed foot within :data:`WALKING_FOOTHOLD_ERROR_M` of its planned foothold
    and the swing feet carrying less than :data:`WALKING_SWING_LOAD_N` over the middle 60 %
    of each swing: a walk, not a creep (the foot lands off the plan) or a shuffle (the swing
    foot drags). The thresholds are comanwalk's (README, "What walks"); the paper judges
    stability only.

Used by ``learn`` (summary), ``report --walking-only``, ``sensitivity --criterion walking``,
``robustness``, ``sweep`` and ``compare``. Light on purpose: numpy and pandas only.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["WALKING_FOOTHOLD_ERROR_M", "WALKING_SWING_LOAD_N", "stable_mask", "walking_mask"]

#: Walking: largest landed-foot distance to the planned foothold [m].
WALKING_FOOTHOLD_ERROR_M = 0.01
#: Walking: swing feet must carry less than this [N] (middle 60 % of the swing).
WALKING_SWING_LOAD_N = 1.0


def stable_mask(trials: pd.DataFrame) -> np.ndarray:
    """Stable trials: did not fall and status ``ok``."""
    return (~trials["fell"].to_numpy(dtype=bool)) & (trials["status"].to_numpy() == "ok")


def walking_mask(trials: pd.DataFrame) -> np.ndarray:
    """Walking trials (see the module docstring); a missing measurement (NaN) is not walking."""
    foot = pd.to_numeric(trials["foothold_error_m"], errors="coerce").to_numpy(dtype=float)
    swing = pd.to_numeric(trials["max_swing_load_n"], errors="coerce").to_numpy(dtype=float)
    with np.errstate(invalid="ignore"):
        return (
            stable_mask(trials)
            & (foot <= WALKING_FOOTHOLD_ERROR_M)
            & (swing < WALKING_SWING_LOAD_N)
        )
