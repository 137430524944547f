"""What a trial's outcome is: one definition for every command and every file.

Every trial gets exactly one outcome (:data:`OUTCOMES`, the ``outcome`` column of
``trials.parquet`` and the ``outcome`` field of ``simulate --json``):

``infeasible`` / ``failed`` / ``timeout``
    the trial's status: no plan (the planner refused θ), an exception, the watchdog. The
    robot was never simulated to the end; such a trial is *not* a physical fall.
``fall``
    simulated and fell (a fall threshold, or not balanced at the end).
``stand``
    a trial without steps (``simulate --stand``) that did not fall.
``shuffle``
    stood, but a swing foot stayed on the ground: over the middle 60 % of some swing it
    touched the ground in more than :data:`SHUFFLE_CONTACT_FRACTION` of the steps.
``creep``
    stood and the swing feet lifted, but a landed foot lies more than
    :data:`WALKING_FOOTHOLD_ERROR_M` from its planned foothold (the feet slide or land short).
``walk``
    stood, the swing feet lifted and every landed foot is on its planned foothold.

``fell`` stays the paper's bit for the reward (eq. 4): it is true for every outcome of the
first two lines. The paper judges stability only; the walk / creep / shuffle split is
comanwalk's (README, "What walks"). A single short toe strike late in a swing (the foot
clears the ground at mid-swing, one corner touches before the planned touchdown) is a walk:
the contact fraction measures how long a foot drags, not the peak force of one touch, which
``max_swing_load_n`` keeps.

The contact-fraction threshold sits in a gap of the measured distribution. On a set of 54
gaits (V_d 0.05 and 0.15 m/s × steps 1–12 cm × sways 3, 5, 7 cm, the paper's servo), the 27
that stood split into 21 whose swing feet touched the ground in 3.4–15 % of the
mid-swing steps (toe or heel touches, up to a few hundred newtons for a few milliseconds;
mean load 0.6–33 N) and 6 whose swing feet stayed down for 35–57 % (mean load 44–76 N);
nothing lay between 15 % and 35 %. The threshold 25 % is the middle of the gap. With the
compensated servo the same set had 42 standing gaits: 39 at 0–21 % (24 of them never touched)
and 3 at 43 % (1 cm steps at 0.15 m/s). The mean load is stored (``swing_mean_load_n``) but
not used: its groups overlap (compensated: 42 N in a 21 % gait, 35–38 N in the 43 % ones).

Stores written before the swing measures existed (no ``swing_contact_fraction``) are
classified by the rule of their time: a shuffle when ``max_swing_load_n`` ≥ 1 N.

Two criteria a trial can be asked to pass (:data:`CRITERIA`, :func:`passes`): ``stable``
(status ``ok`` and did not fall: any outcome of :data:`STABLE_OUTCOMES`; the paper's
"stable") and ``walking`` (outcome ``walk``). Each has a row form for one record
(:func:`is_stable`, :func:`passes`) and a table form for a trials table (:func:`stable_mask`,
:func:`walking_mask`, :func:`passes_mask`); :func:`describe` says in a few words why a record
passes or fails. The row forms classify the record's measures (:func:`outcome_of`); the
table forms read the stored ``outcome`` column when the table has one.

Light on purpose: numpy and pandas only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from comanwalk.errors import UsageError

__all__ = [
    "CRITERIA",
    "OUTCOMES",
    "SHUFFLE_CONTACT_FRACTION",
    "STABLE_OUTCOMES",
    "WALKING_FOOTHOLD_ERROR_M",
    "WALKING_RULE",
    "WALKING_THRESHOLDS",
    "check_criterion",
    "closest_walking",
    "describe",
    "is_stable",
    "outcome_of",
    "outcomes",
    "passes",
    "passes_mask",
    "stable_mask",
    "walking_mask",
]

#: Every outcome, in the order summaries list them.
OUTCOMES = ("walk", "creep", "shuffle", "stand", "fall", "infeasible", "failed", "timeout")
#: Outcomes of a trial the robot survived.
STABLE_OUTCOMES = ("walk", "creep", "shuffle", "stand")
#: Criteria a trial can be asked to pass: ``stable`` (an outcome of :data:`STABLE_OUTCOMES`)
#: and ``walking`` (outcome ``walk``).
CRITERIA = ("stable", "walking")
#: Walking: largest landed-foot distance to the planned foothold [m].
WALKING_FOOTHOLD_ERROR_M = 0.01
#: Shuffle: a swing foot touching the ground in more than this fraction of the steps of a
#: swing's middle 60 % (the middle of the measured gap, module docstring).
SHUFFLE_CONTACT_FRACTION = 0.25
#: The walking rule in words, for figure labels and summaries.
WALKING_RULE = (
    f"foothold ≤ {WALKING_FOOTHOLD_ERROR_M * 1e3:g} mm, swing foot on the ground ≤ "
    f"{SHUFFLE_CONTACT_FRACTION:.0%} of mid-swing"
)
#: The thresholds, for JSON documents.
WALKING_THRESHOLDS = {
    "foothold_error_m_max": WALKING_FOOTHOLD_ERROR_M,
    "swing_contact_fraction_max": SHUFFLE_CONTACT_FRACTION,
}
#: The rule of older stores (no contact fraction): swing load at or above this [N].
LEGACY_SWING_LOAD_N = 1.0


def _num(value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return math.nan
    return v


def outcome_of(row: Mapping) -> str:
    """The outcome (:data:`OUTCOMES`) of one trial record or stored row."""
    status = row.get("status", "ok")
    if status != "ok":
        return str(status)
    if bool(row.get("fell", False)):
        return "fall"
    frac = _num(row.get("swing_contact_fraction"))
    peak = _num(row.get("max_swing_load_n"))
    foot = _num(row.get("foothold_error_m"))
    if math.isnan(peak) and math.isnan(foot):
        return "stand"  # no swing and no foothold: a trial without steps
    if math.isnan(frac):  # an older store: the rule of its time
        if not peak < LEGACY_SWING_LOAD_N:
            return "shuffle"
    elif frac > SHUFFLE_CONTACT_FRACTION:
        return "shuffle"
    if not foot <= WALKING_FOOTHOLD_ERROR_M:
        return "creep"
    return "walk"


def outcomes(trials: pd.DataFrame) -> np.ndarray:
    """The outcome of every row of a trials table (the stored column when it has one)."""
    if "outcome" in trials.columns:
        stored = trials["outcome"].astype(str).to_numpy()
        if len(stored) == 0 or (stored != "").all():
            return stored
    return np.array([outcome_of(r) for r in trials.to_dict("records")], dtype=object).astype(str)


def stable_mask(trials: pd.DataFrame) -> np.ndarray:
    """Stable trials: did not fall and status ``ok``."""
    return (~trials["fell"].to_numpy(dtype=bool)) & (trials["status"].to_numpy() == "ok")


def walking_mask(trials: pd.DataFrame) -> np.ndarray:
    """Walking trials: outcome ``walk``."""
    return outcomes(trials) == "walk"


def closest_walking(trials: pd.DataFrame, speed_mps: float) -> int | None:
    """Row position of the walking trial whose speed is closest to V_d = ``speed_mps``
    [m/s] (the earliest on ties), or None when none walks."""
    walking = walking_mask(trials) if len(trials) else np.zeros(0, dtype=bool)
    if not walking.any():
        return None
    error = np.abs(trials["speed_mps"].to_numpy(dtype=float) - float(speed_mps))
    return int(np.argmin(np.where(walking, error, np.inf)))


def is_stable(row: Mapping) -> bool:
    """Whether one record (or stored row) is stable: status ``ok`` and did not fall (the row
    form of :func:`stable_mask`)."""
    return outcome_of(row) in STABLE_OUTCOMES


def check_criterion(criterion: str) -> str:
    """``criterion`` if it is one of :data:`CRITERIA`.

    Raises:
        UsageError: another value (the message names ``criterion``).
    """
    if criterion not in CRITERIA:
        raise UsageError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    return criterion


def passes(row: Mapping, criterion: str = "stable") -> bool:
    """Whether one record (or stored row) passes ``criterion`` (:data:`CRITERIA`): ``stable``
    is :func:`is_stable`, ``walking`` is outcome ``walk`` (a missing or NaN foothold error or
    swing measure fails it).

    Raises:
        UsageError: an unknown criterion.
    """
    check_criterion(criterion)
    what = outcome_of(row)
    return what == "walk" if criterion == "walking" else what in STABLE_OUTCOMES


def passes_mask(trials: pd.DataFrame, criterion: str = "stable") -> np.ndarray:
    """The table form of :func:`passes`: :func:`stable_mask` or :func:`walking_mask`.

    Raises:
        UsageError: an unknown criterion.
    """
    check_criterion(criterion)
    return walking_mask(trials) if criterion == "walking" else stable_mask(trials)


def describe(row: Mapping) -> str:
    """A record's outcome in a few words: ``walks``, ``stands``, ``creeps (foothold 14 mm)``,
    ``shuffles (swing foot down 40% of mid-swing)``, ``falls (<reason>)``, ``infeasible
    (<reason>)``, ``failed (<error>)``, ``timeout``."""
    what = outcome_of(row)
    if what == "infeasible":
        why = row.get("error") or row.get("fall_reason") or ""
        return f"infeasible ({why})" if why else "infeasible"
    if what in ("failed", "timeout"):
        why = row.get("error") or ""
        return f"{what} ({why})" if why else what
    if what == "fall":
        why = row.get("fall_reason") or ""
        return f"falls ({why})" if why else "falls"
    if what == "shuffle":
        frac = _num(row.get("swing_contact_fraction"))
        return (
            f"shuffles (swing foot down {frac:.0%} of mid-swing)"
            if math.isfinite(frac)
            else "shuffles"
        )
    if what == "creep":
        foot = _num(row.get("foothold_error_m"))
        return f"creeps (foothold {foot * 1e3:.0f} mm)" if math.isfinite(foot) else "creeps"
    return {"walk": "walks", "stand": "stands"}.get(what, what)
