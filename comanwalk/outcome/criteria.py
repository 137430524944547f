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
    stood and the swing feet lifted, but a step missed its plan by more than the step
    tolerance max(:data:`STEP_TOLERANCE_FLOOR_M`, :data:`STEP_TOLERANCE_FRACTION` × L), L
    the gait's step size, or a planted foot slid more than :data:`PLANTED_SLIDE_M`.
``walk``
    stood, the swing feet lifted, every step landed within its tolerance and no planted foot
    slid.

**The walk label is per step and scales with it** (schema version 5 on). A step's error
(``step_error_m``) is where the landed foot lies relative to the stance foot it was taken
from, against the plan's (world frame, at the check in the middle of the following double
support): the step itself, not the drift the walk has accumulated before it. The absolute
distance to the planned foothold (``foothold_error_m``) sums every step's overshoot, so a
fixed bound on it judges a 9 cm step gait by a tenth of a step and a 2 cm one by half a
step; it is kept as a measure. A planted foot's sliding (``planted_slide_m``: how far an
ankle moved between the start of a stance and its lift-off) is measured apart from where it
landed: a foot can land on its mark and then skate. The thresholds and the table of how
many trials of the 20 × 20 grids walk under others are in ``docs/reproduction.md``, "What
walks"; ``python -m comanwalk.tools.walk_thresholds STORE…`` prints that table for any
store. Rows of older stores (no ``step_error_m``) are labelled by the rule of their time:
the landed ankle within :data:`WALKING_FOOTHOLD_ERROR_M` of its planned foothold.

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
passes or fails.

**One classification, one reader.** :func:`outcome_of` classifies a record from its measures;
it is what a trial labels itself with and what fills the column of a store written before it
existed. Everything else reads outcomes through :func:`read_outcome` (one row) or
:func:`outcomes` (a table): the stored ``outcome`` when it is one of :data:`OUTCOMES`, else
:func:`outcome_of` of the row. Both forms of every criterion, the figures, the reports, the
listings and the summaries go through it, and :func:`outcome_counts` counts what it gives
(the whole summary of a table of trials is :func:`comanwalk.outcome.tally.tally`). A
table that holds only ``status`` and ``fell`` (no measure at all) reads as its status when
not ``ok``, else ``fall`` or ``stand``: the reward bit and nothing finer.

**One vocabulary.** :data:`WORDS` says each outcome in words (:class:`OutcomeWords`): the
verb of :func:`describe` and of the robustness table, the figures' legend and a sentence of
what it means. Other modules take their words from it, keyed by :data:`OUTCOMES`.

Light on purpose: numpy and pandas only.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from comanwalk.errors import UsageError

if TYPE_CHECKING:  # the trial path (a farm worker) loads no pandas
    import pandas as pd

__all__ = [
    "CRITERIA",
    "OUTCOMES",
    "SHUFFLE_CONTACT_FRACTION",
    "STABLE_OUTCOMES",
    "WALKING_FOOTHOLD_ERROR_M",
    "WALKING_RULE",
    "WALKING_THRESHOLDS",
    "PLANTED_SLIDE_M",
    "STEP_TOLERANCE_FLOOR_M",
    "STEP_TOLERANCE_FRACTION",
    "WORDS",
    "OutcomeWords",
    "is_walk_step",
    "step_tolerance_m",
    "check_criterion",
    "closest_walking",
    "describe",
    "is_stable",
    "outcome_counts",
    "outcome_of",
    "outcomes",
    "passes",
    "passes_mask",
    "read_outcome",
    "stable_mask",
    "walking_mask",
]

#: Every outcome, in the order summaries list them.
OUTCOMES = ("walk", "creep", "shuffle", "stand", "fall", "infeasible", "failed", "timeout")
#: Outcomes of a trial the robot survived.
STABLE_OUTCOMES = ("walk", "creep", "shuffle", "stand")


@dataclass(frozen=True)
class OutcomeWords:
    """How one outcome is said.

    Attributes:
        verb: what the trial did, one word (``walks``, ``falls``); an outcome that is a
            status and no motion keeps its name (``infeasible``, ``failed``, ``timeout``).
            :func:`describe` starts with it; the robustness table's cells are verbs.
        legend: the words of the outcome in the figures' legends.
        meaning: a sentence of what the outcome means, starting with the verb (the report
            page's heading of the best gait of each outcome).
    """

    verb: str
    legend: str
    meaning: str


#: The one vocabulary of outcome words, keyed by every outcome of :data:`OUTCOMES`.
WORDS: dict[str, OutcomeWords] = {
    "walk": OutcomeWords(
        "walks", "walk", "walks: every foot lands on its planned foothold, the swing feet lift"
    ),
    "creep": OutcomeWords(
        "creeps",
        "creep (foot off its foothold)",
        "creeps: stands, but a foot lands off its planned foothold",
    ),
    "shuffle": OutcomeWords(
        "shuffles",
        "shuffle (swing foot dragged)",
        "shuffles: stands, but a swing foot stays on the ground",
    ),
    "stand": OutcomeWords("stands", "stood (no step measures)", "stands without taking steps"),
    "fall": OutcomeWords(
        "falls", "fell", "falls: a fall threshold was crossed, or it was not balanced at the end"
    ),
    "infeasible": OutcomeWords(
        "infeasible",
        "infeasible plan, not simulated",
        "infeasible: the planner refused the gait, so it was never simulated",
    ),
    "failed": OutcomeWords(
        "failed", "failed (an exception)", "failed: the trial stopped on an exception"
    ),
    "timeout": OutcomeWords(
        "timeout", "timed out", "timeout: the watchdog stopped the trial before its end"
    ),
}
assert tuple(WORDS) == OUTCOMES
#: Criteria a trial can be asked to pass: ``stable`` (an outcome of :data:`STABLE_OUTCOMES`)
#: and ``walking`` (outcome ``walk``).
CRITERIA = ("stable", "walking")
#: Walking, the rule of stores before schema version 5: largest landed-foot distance to
#: the planned foothold [m].
WALKING_FOOTHOLD_ERROR_M = 0.01
#: Walking: a step's error may reach max(this floor [m], :data:`STEP_TOLERANCE_FRACTION` ×
#: the step size L). The floor is the old absolute bound (what a 5 cm step or shorter is
#: held to); the fraction lets a long step miss by a fifth of itself.
STEP_TOLERANCE_FLOOR_M = 0.01
STEP_TOLERANCE_FRACTION = 0.2
#: Walking: a planted foot may move this far during one stance [m].
PLANTED_SLIDE_M = 0.01
#: Shuffle: a swing foot touching the ground in more than this fraction of the steps of a
#: swing's middle 60 % (the middle of the measured gap, module docstring).
SHUFFLE_CONTACT_FRACTION = 0.25
#: The walking rule in words, for figure labels and summaries.
WALKING_RULE = (
    f"step error ≤ max({STEP_TOLERANCE_FLOOR_M * 1e3:g} mm, {STEP_TOLERANCE_FRACTION:.0%} of "
    f"the step), planted foot sliding ≤ {PLANTED_SLIDE_M * 1e3:g} mm, swing foot on the "
    f"ground ≤ {SHUFFLE_CONTACT_FRACTION:.0%} of mid-swing"
)
#: The thresholds, for JSON documents.
WALKING_THRESHOLDS = {
    "step_error_floor_m": STEP_TOLERANCE_FLOOR_M,
    "step_error_fraction_of_step": STEP_TOLERANCE_FRACTION,
    "planted_slide_m_max": PLANTED_SLIDE_M,
    "swing_contact_fraction_max": SHUFFLE_CONTACT_FRACTION,
    "foothold_error_m_max_before_schema_5": WALKING_FOOTHOLD_ERROR_M,
}


def step_tolerance_m(
    step_size_m: float,
    floor_m: float = STEP_TOLERANCE_FLOOR_M,
    fraction: float = STEP_TOLERANCE_FRACTION,
) -> float:
    """The error a step of a gait of step size ``step_size_m`` [m] may have and still walk
    [m]: max(``floor_m``, ``fraction`` × |L|)."""
    return max(floor_m, fraction * abs(step_size_m))


#: The rule of older stores (no contact fraction): swing load at or above this [N].
LEGACY_SWING_LOAD_N = 1.0


def _num(value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return math.nan
    return v


def outcome_of(row: Mapping) -> str:
    """The outcome (:data:`OUTCOMES`) of one trial record or stored row, classified from its
    measures (module docstring); a status comanwalk does not write counts as ``failed``.
    Readers call :func:`read_outcome`, which keeps a stored outcome."""
    status = row.get("status", "ok")
    if status != "ok":
        return str(status) if status in OUTCOMES else "failed"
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
    step = _num(row.get("step_error_m"))
    if math.isnan(step):  # a store before schema version 5: the rule of its time
        return "creep" if not foot <= WALKING_FOOTHOLD_ERROR_M else "walk"
    return "walk" if is_walk_step(row, step) else "creep"


def is_walk_step(
    row: Mapping,
    step_error_m: float | None = None,
    floor_m: float = STEP_TOLERANCE_FLOOR_M,
    fraction: float = STEP_TOLERANCE_FRACTION,
    slide_m: float = PLANTED_SLIDE_M,
) -> bool:
    """Whether a stood trial with lifted swing feet passes the per-step foothold rule (module
    docstring) under the given thresholds: its ``step_error_m`` within
    :func:`step_tolerance_m` of its ``step_size_m`` and its ``planted_slide_m`` ≤ ``slide_m``
    (a missing measure fails)."""
    step = _num(row.get("step_error_m")) if step_error_m is None else step_error_m
    slide = _num(row.get("planted_slide_m"))
    size = _num(row.get("step_size_m"))
    if not math.isfinite(size):
        return False
    return step <= step_tolerance_m(size, floor_m, fraction) and slide <= slide_m


def read_outcome(row: Mapping) -> str:
    """The outcome of one record or stored row, as every reader sees it: its ``outcome``
    when that is one of :data:`OUTCOMES` (a stored label stands, whatever rule made it),
    else :func:`outcome_of` the row (a record of an older store, or one not labelled yet).
    The row form of :func:`outcomes`."""
    stored = row.get("outcome")
    if isinstance(stored, str) and stored in OUTCOMES:
        return stored
    return outcome_of(row)


def outcomes(trials: pd.DataFrame) -> np.ndarray:
    """The outcome of every row of a trials table (:func:`read_outcome` of each row, with
    the stored column read at once): the one outcome reader of the figures, the reports,
    the listings and the summaries. A table needs ``status`` and ``fell`` at least; the
    measures it lacks read as not measured (module docstring)."""
    n = len(trials)
    if "outcome" in trials.columns:
        stored = trials["outcome"].astype(str).to_numpy()
    else:
        stored = np.full(n, "")
    known = np.isin(stored, OUTCOMES)
    if known.all():
        return stored
    out = stored.astype(object)
    rows = trials.to_dict("records")
    for i in np.flatnonzero(~known):
        out[i] = read_outcome(rows[i])
    return out.astype(str)


def outcome_counts(kinds: Iterable[str]) -> dict[str, int]:
    """How many of ``kinds`` (outcomes, e.g. :func:`outcomes` of a table) are each outcome:
    every outcome of :data:`OUTCOMES` in that order, zeros included."""
    kinds = np.asarray(list(kinds), dtype=str)
    return {k: int((kinds == k).sum()) for k in OUTCOMES}


def stable_mask(trials: pd.DataFrame) -> np.ndarray:
    """Stable trials: an outcome of :data:`STABLE_OUTCOMES` (:func:`outcomes`), which a
    trial has when it did not fall and its status is ``ok``."""
    return np.isin(outcomes(trials), STABLE_OUTCOMES)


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
    """Whether one record (or stored row) is stable: its outcome (:func:`read_outcome`) is
    one of :data:`STABLE_OUTCOMES` (the row form of :func:`stable_mask`)."""
    return read_outcome(row) in STABLE_OUTCOMES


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
    what = read_outcome(row)
    return what == "walk" if criterion == "walking" else what in STABLE_OUTCOMES


def passes_mask(trials: pd.DataFrame, criterion: str = "stable") -> np.ndarray:
    """The table form of :func:`passes`: :func:`stable_mask` or :func:`walking_mask`.

    Raises:
        UsageError: an unknown criterion.
    """
    check_criterion(criterion)
    return walking_mask(trials) if criterion == "walking" else stable_mask(trials)


def describe(row: Mapping) -> str:
    """A record's outcome in a few words: the verb of its outcome (:func:`read_outcome`,
    :data:`WORDS`) and what made it, when known: ``walks``, ``stands``, ``creeps (foothold
    14 mm)``, ``shuffles (swing foot down 40% of mid-swing)``, ``falls (<reason>)``,
    ``infeasible (<reason>)``, ``failed (<error>)``, ``timeout``."""
    what = read_outcome(row)
    verb = WORDS[what].verb
    why = _why(what, row)
    return f"{verb} ({why})" if why else verb


def _why(what: str, row: Mapping) -> str:
    """What made a record's outcome ``what``, in a few words ("" when nothing is known)."""
    if what == "infeasible":
        return row.get("error") or row.get("fall_reason") or ""
    if what in ("failed", "timeout"):
        return row.get("error") or ""
    if what == "fall":
        return row.get("fall_reason") or ""
    if what == "shuffle":
        frac = _num(row.get("swing_contact_fraction"))
        return f"swing foot down {frac:.0%} of mid-swing" if math.isfinite(frac) else ""
    if what == "creep":
        step = _num(row.get("step_error_m"))
        if math.isfinite(step):
            slide = _num(row.get("planted_slide_m"))
            tol = step_tolerance_m(_num(row.get("step_size_m")))
            parts = []
            if step > tol:
                parts.append(f"step off by {step * 1e3:.0f} mm > {tol * 1e3:.0f} mm")
            if not slide <= PLANTED_SLIDE_M:
                parts.append(f"planted foot slid {slide * 1e3:.0f} mm")
            if parts:
                return ", ".join(parts)
        foot = _num(row.get("foothold_error_m"))
        return f"foothold {foot * 1e3:.0f} mm" if math.isfinite(foot) else ""
    return ""
