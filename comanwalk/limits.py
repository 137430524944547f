"""Plausible ranges of the numbers a user gives comanwalk (one place for all commands).

Every physical input and every size has a range; a value outside it is a usage error with
one line naming the input (``--speed must be in (0, 2] m/s, got 1e+200``), before anything
is written. The upper bounds are far beyond any sensible use and are there so that a typo
cannot overflow a computation, start a thousand processes or ask for a billion trials.
"""

from __future__ import annotations

import math

from comanwalk.errors import UsageError

#: Desired speed V_d [m/s]: the gait box's largest step (0.15 m) at 2 m/s is a 75 ms period,
#: far shorter than any step this robot model can take.
MAX_SPEED_MPS = 2.0
#: Trials of one run.
MAX_TRIALS = 1_000_000
#: Worker processes on one machine (a Dask cluster decides its own).
MAX_WORKERS = 256
#: Points along one axis of a grid (200 × 200 = 40 000 trials).
MAX_GRID_POINTS = 200
#: Wall-clock watchdog per trial [s].
MAX_TRIAL_TIMEOUT_S = 86_400.0
#: Standing time of ``simulate --stand`` [s] (the trial's step budget bounds it further).
MAX_STAND_S = 600.0
#: Steps of one walking trial.
MAX_STEPS = 100


def check_range(
    name: str,
    value,
    low: float,
    high: float,
    unit: str = "",
    low_open: bool = True,
    error: type[Exception] = UsageError,
) -> None:
    """Raise ``error`` (``"<name> must be in (low, high] unit, got value"``) unless ``value``
    is a finite number in the range (``low_open``: ``low`` itself excluded). ``error`` is a
    :class:`~comanwalk.errors.UsageError` for a request, a
    :class:`~comanwalk.errors.ConfigError` for a configuration setting."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    ok = math.isfinite(v) and (v > low if low_open else v >= low) and v <= high
    if not ok:
        left = "(" if low_open else "["
        u = f" {unit}" if unit else ""
        raise error(f"{name} must be in {left}{low:g}, {high:g}]{u}, got {value!r}")


def check_count(name: str, value, low: int, high: int, error: type[Exception] = UsageError) -> None:
    """Raise ``error`` (as :func:`check_range`) unless ``value`` is an integer in [low, high]."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise error(f"{name} must be an integer in [{low}, {high}], got {value!r}")
