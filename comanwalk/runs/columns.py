"""The columns of ``trials.parquet``: the one definition of a stored trial row.

The measurement columns are the fields of the trial record,
:class:`comanwalk.outcome.result.TrialResult` (their types are taken from it); the columns of
the search point and of the run (trial, generation, θ, V_d, reward, parent, noise, seed,
the gait's extra parameters, the outcome) are typed here. The order is the file's.

Schema (:data:`COLUMNS`). The same Arrow schema for 0, 1 or many rows, so that every reader
(pandas, pyarrow, polars, duckdb) sees stable types:

================  ===========  ==============================================================
column            type         meaning
================  ===========  ==============================================================
trial             int64        trial number, 1-based
generation        int64        batch number, 1-based
step_size_m       float64      θ₁, step size L [m]
lateral_sway_m    float64      θ₂, lateral sway amplitude [m]
desired_speed_mps float64      V_d [m/s]
speed_mps         float64      achieved speed V [m/s] (0 for a row that is not ``ok``)
distance_m        float64      CoM advance [m]
fell              bool         fell (or not ``ok``: counted as fallen)
fall_reason       string       why it fell ("" if it did not)
reward            float64      eq. (4), what the optimizer was told
energy_j          float64      motor work + copper losses [J]
cost_of_transport float64      E / (m g d), NaN when d ≈ 0
foothold_error_m  float64      largest landed-foot distance to the plan [m], NaN if none
sim_time_s        float64      simulated time [s]
wall_time_s       float64      wall-clock time of the trial [s] (timing: not reproducible)
status            string       ``ok`` / ``infeasible`` / ``failed`` / ``timeout``
error             string       error text ("" if none)
parent            Int64        trial whose particle was perturbed; null for uniform draws
noise             float64      ε_n, std as a fraction of each range; NaN for uniform draws
seed              int64        the trial's seed (SeedSequence child of the run seed)
================  ===========  ==============================================================

followed by the extra measurements of the trial record (:data:`EXTRA_COLUMNS`), then
the gait's extra parameters ``com_height_m``, ``double_support_fraction`` and
``swing_height_m`` (the values the trial used, searched or not), then ``outcome`` (one of
:data:`comanwalk.outcome.criteria.OUTCOMES`), ``energy_walk_j``, ``distance_walk_m``,
``cost_of_transport_walk`` (walk start to last touchdown), the swing measures
``swing_contact_fraction`` and ``swing_mean_load_n``, and the speeds ``speed_walk_mps``,
``speed_hold_mps`` and ``end_speed_mps``, and the walk label's measures ``step_error_m`` and
``planted_slide_m`` (:class:`comanwalk.outcome.result.TrialResult`).
Text columns are never null ("" means none); float columns use NaN for "not measured".

Versions. The schema has a version (:data:`SCHEMA_VERSION`, 5), recorded in ``run.json`` as
``"schema_version"``: 1 is the 20 contract columns and the first 9 extra measurements
(29 columns), 2 added the gait's extra parameters (32), 3 the outcome group (38), 4 the
speed group (41), 5 the step error and the planted feet's sliding (43). A reader
gives a store of any version every current column: a group the file lacks
(:data:`ADDED_GROUPS`) is filled with NaN or "" (:data:`FILL`), and ``outcome`` is derived
from the row by the rule of its time (:data:`DERIVED`), so that tables of runs of different
versions concatenate. A ``run.json`` without ``schema_version`` (every run stored before the
version was recorded) says nothing: its file's columns tell which groups it lacks. The file is
not rewritten by reading; resuming such a run stores the filled values with the new rows.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping

import numpy as np
import pandas as pd
import pyarrow as pa

from comanwalk.errors import StoreError
from comanwalk.gait import parameters as _gait_params
from comanwalk.outcome.criteria import outcomes, read_outcome
from comanwalk.outcome.result import STATUSES, TrialResult

__all__ = [
    "ADDED_COLUMNS",
    "ADDED_GROUPS",
    "COLUMNS",
    "DTYPES",
    "EXTRA_COLUMNS",
    "TIMING_COLUMNS",
    "DERIVED",
    "FILL",
    "SCHEMA_VERSION",
    "arrow_schema",
    "check_schema_version",
    "columns_to_fill",
    "conform",
    "empty_frame",
    "fill_older",
    "to_frame",
]

TRIALS_FILE = "trials.parquet"

# The measurement columns take their types from the one trial record,
# :class:`~comanwalk.outcome.result.TrialResult` (its ``traces`` are never stored); the
# columns of the search point and of the run are typed here. The order is the file's.
_F = ("float64", pa.float64())
_I = ("int64", pa.int64())
_B = ("bool", pa.bool_())
_S = ("string", pa.string())
_KIND = {"float": _F, "int": _I, "bool": _B, "str": _S}
_RECORD_KINDS = {
    f.name: _KIND[f.type] for f in dataclasses.fields(TrialResult) if f.name != "traces"
}
#: The columns of the search point and of the run that are not gait parameters, typed here
#: (the gait parameters' columns are all float64, one per entry of the registry).
_RUN_KINDS = {
    "trial": _I,
    "generation": _I,
    "desired_speed_mps": _F,
    "reward": _F,
    "parent": ("Int64", pa.int64()),
    "noise": _F,
    "seed": _I,
    "outcome": _S,
}
#: The contract's columns (docs/design.md "Run directory") around θ, in column order: θ's
#: columns (:data:`comanwalk.gait.parameters.BASE`) come after ``_CONTRACT_HEAD``.
_CONTRACT_HEAD = ("trial", "generation")
_CONTRACT_TAIL = (
    "desired_speed_mps",
    "speed_mps",
    "distance_m",
    "fell",
    "fall_reason",
    "reward",
    "energy_j",
    "cost_of_transport",
    "foothold_error_m",
    "sim_time_s",
    "wall_time_s",
    "status",
    "error",
    "parent",
    "noise",
    "seed",
)
#: The extra measurements of schema version 1, in column order.
_FIRST_EXTRA_NAMES = (
    "max_swing_load_n",
    "max_lateral_drift_m",
    "max_yaw_rad",
    "max_trunk_tilt_rad",
    "fall_time_s",
    "saturation_fraction",
    "min_cop_margin_m",
    "max_foot_slip_m",
    "sim_steps",
)
#: Columns that are not gait parameters, added after the first stores were written, by the
#: schema version that added them (the extra gait parameters' columns come from the registry,
#: by their ``column_version``; within a version they come first).
_ADDED_MEASURES: dict[int, tuple[str, ...]] = {
    # the outcome, the walking-phase energy and the swing contact measures
    3: (
        "outcome",
        "energy_walk_j",
        "distance_walk_m",
        "cost_of_transport_walk",
        "swing_contact_fraction",
        "swing_mean_load_n",
    ),
    # the walking-window speed, the end-hold speed and the CoM speed at the end
    4: ("speed_walk_mps", "speed_hold_mps", "end_speed_mps"),
    # the per-step foothold error and the planted feet's sliding (the walk label)
    5: ("step_error_m", "planted_slide_m"),
}


@dataclasses.dataclass(frozen=True)
class Layout:
    """The store's columns as made from a registry of gait parameters (:func:`layout`).

    Attributes:
        contract: the contract's columns, in order.
        extra: the columns after the contract's, in order.
        added_groups: the groups of columns added after schema version 1, oldest first
            (group ``i`` came with version ``i + 2``).
        kinds: column → (pandas dtype, Arrow type).
    """

    contract: tuple[str, ...]
    extra: tuple[str, ...]
    added_groups: tuple[tuple[str, ...], ...]
    kinds: dict

    @property
    def schema_version(self) -> int:
        """The version these columns are: 1 plus the number of added groups."""
        return 1 + len(self.added_groups)


def layout(params=None) -> Layout:
    """The store's columns for the gait parameters ``params`` (default: the registry,
    :data:`comanwalk.gait.parameters.PARAMETERS`; `docs/design.md` "Seams").

    θ's columns (``column_version`` 1) sit in the contract after ``trial`` and ``generation``;
    every other parameter's column joins the group of the schema version that added it, ahead
    of that version's measurements. A version with neither is an error (the versions count up
    without a gap).

    Raises:
        ValueError: a gap in the versions, or a parameter of version 1 that is not θ.
    """
    params = _gait_params.PARAMETERS if params is None else tuple(params)
    theta = tuple(p.name for p in params if p.column_version == 1)
    if theta != tuple(p.name for p in params if not p.is_extra):
        raise ValueError(f"the contract's parameter columns must be θ's, got {theta}")
    later = {p.column_version for p in params if p.column_version > 1} | set(_ADDED_MEASURES)
    groups = []
    for version in range(2, max(later) + 1):
        group = tuple(p.name for p in params if p.column_version == version)
        group += _ADDED_MEASURES.get(version, ())
        if not group:
            raise ValueError(f"schema version {version} adds no column")
        groups.append(group)
    kinds = {**_RECORD_KINDS, **_RUN_KINDS, **{p.name: _F for p in params}}
    return Layout(
        contract=_CONTRACT_HEAD + theta + _CONTRACT_TAIL,
        extra=_FIRST_EXTRA_NAMES + tuple(c for g in groups for c in g),
        added_groups=tuple(groups),
        kinds=kinds,
    )


_LAYOUT = layout()
_KINDS = _LAYOUT.kinds
_CONTRACT_NAMES = _LAYOUT.contract
_EXTRA_NAMES = _LAYOUT.extra
_CONTRACT = [(name, _KINDS[name]) for name in _CONTRACT_NAMES]
_EXTRA = [(name, _KINDS[name]) for name in _EXTRA_NAMES]
# Every field of the trial record is stored, and nothing else is a measurement.
assert set(_CONTRACT_NAMES + _EXTRA_NAMES) == set(_KINDS), set(_KINDS) ^ set(
    _CONTRACT_NAMES + _EXTRA_NAMES
)
#: Groups of columns added after the first stores were written, oldest first; group ``i``
#: (0-based) came with schema version ``i + 2`` (:data:`SCHEMA_VERSION`). A store without a
#: group is read with :data:`FILL` there. Version 2 is the gait's extra parameters
#: (:data:`comanwalk.gait.parameters.EXTRA`), always recorded with the value the trial used.
ADDED_GROUPS: tuple[tuple[str, ...], ...] = _LAYOUT.added_groups
ADDED_COLUMNS: tuple[str, ...] = tuple(c for g in ADDED_GROUPS for c in g)
#: The version of the trial-row schema this comanwalk writes, recorded in ``run.json`` as
#: ``"schema_version"``. Version 1 is the contract and the first extra measurements
#: (29 columns); each later version added one group of :data:`ADDED_GROUPS` (version 2: the
#: gait's extra parameters, 32 columns; version 3: the outcome, walking-phase energy and swing
#: contact measures, 38 columns; version 4: the two speed measures and the end speed, 41
#: columns; version 5: the step error and the planted feet's sliding, 43 columns =
#: :data:`COLUMNS`). A ``run.json`` without the key was written
#: before the version was recorded: its file may lack any whole group, which is then filled.
SCHEMA_VERSION: int = _LAYOUT.schema_version

#: Column names in order: the contract's, then :data:`EXTRA_COLUMNS`.
COLUMNS: tuple[str, ...] = tuple(name for name, _ in _CONTRACT + _EXTRA)
#: Extra measurements stored after the contract columns (filled with a default if a record
#: lacks them: NaN, or 0 for ``sim_steps``).
EXTRA_COLUMNS: tuple[str, ...] = tuple(name for name, _ in _EXTRA)
#: Columns that measure wall-clock time: they differ between otherwise identical runs.
TIMING_COLUMNS: tuple[str, ...] = ("wall_time_s",)

DTYPES = {name: kind[0] for name, kind in _CONTRACT + _EXTRA}
#: What a reader puts in a column that an older store lacks: NaN for a number ("not
#: measured", the convention of every float column) and "" for text. Exception: ``outcome``
#: (:data:`DERIVED`), a classification and not a measurement, is derived from the row's stored
#: measures by the rule of their time (the one outcome reader,
#: :func:`comanwalk.outcome.criteria.outcomes`, classifies a row without a stored outcome with
#: :func:`~comanwalk.outcome.criteria.outcome_of`: without ``swing_contact_fraction`` a stood
#: trial shuffles when ``max_swing_load_n`` ≥ 1 N).
FILL: dict[str, float | str] = {
    c: math.nan if DTYPES[c] == "float64" else "" for c in ADDED_COLUMNS if c != "outcome"
}
#: Added columns that a reader derives from the row instead of filling.
DERIVED: tuple[str, ...] = ("outcome",)
# A column added later needs a fill that claims no measurement: NaN or "" (a bool or an
# integer has none, so such a column must be given one here explicitly).
assert all(DTYPES[c] in ("float64", "string") for c in ADDED_COLUMNS)
assert set(FILL) | set(DERIVED) == set(ADDED_COLUMNS)
_REQUIRED = {name for name, _ in _CONTRACT}
_NULLABLE = {"parent"}


def arrow_schema() -> pa.Schema:
    """The Arrow schema of ``trials.parquet`` (no metadata)."""
    return pa.schema([(name, kind[1]) for name, kind in _CONTRACT + _EXTRA])


def empty_frame() -> pd.DataFrame:
    """A zero-row table with the store's columns and dtypes."""
    return pd.DataFrame({c: pd.Series([], dtype=DTYPES[c]) for c in COLUMNS})


def _cell(name: str, value):
    kind = DTYPES[name]
    if kind == "float64":
        if value is None:
            return math.nan
        return float(value)
    if kind == "string":
        return "" if value is None else str(value)
    if kind == "bool":
        if not isinstance(value, bool | np.bool_):
            raise StoreError(f"column {name} must be a bool, got {value!r}")
        return bool(value)
    if value is None:
        if name in _NULLABLE:
            return pd.NA
        raise StoreError(f"column {name} must not be null")
    if isinstance(value, float) and not value.is_integer():
        raise StoreError(f"column {name} must be an integer, got {value!r}")
    return int(value)


def to_frame(rows: Iterable[Mapping]) -> pd.DataFrame:
    """Rows (dicts keyed by column name) as a table with the store's schema.

    Keys that are not columns are ignored; a missing contract column is an error; a missing
    extra column takes its default (NaN, or 0 for ``sim_steps``).

    Raises:
        StoreError: On a missing contract column, a value of the wrong kind or an unknown status.
    """
    rows = list(rows)
    if not rows:
        return empty_frame()
    data: dict[str, list] = {c: [] for c in COLUMNS}
    for k, row in enumerate(rows):
        missing = sorted(_REQUIRED - set(row))
        if missing:
            raise StoreError(f"row {k}: missing column {missing[0]}")
        if row["status"] not in STATUSES:
            raise StoreError(f"row {k}: status must be one of {STATUSES}, got {row['status']!r}")
        for c in COLUMNS:
            default = 0 if c == "sim_steps" else None
            if c == "outcome":  # the row's own label when it is one, else derived
                data[c].append(read_outcome(row))
                continue
            data[c].append(_cell(c, row.get(c, default)))
    return pd.DataFrame({c: pd.array(v, dtype=DTYPES[c]) for c, v in data.items()})


def conform(df: pd.DataFrame) -> pd.DataFrame:
    """Check a table read back has exactly the store's columns, and give it the store's dtypes."""
    if tuple(df.columns) != COLUMNS:
        extra = [c for c in df.columns if c not in COLUMNS]
        missing = [c for c in COLUMNS if c not in df.columns]
        detail = f"missing {missing}" if missing else f"unexpected {extra}" if extra else "order"
        raise StoreError(f"{TRIALS_FILE} has other columns than this version writes ({detail})")
    return df.astype(DTYPES)


def check_schema_version(recorded) -> int | None:
    """The ``schema_version`` a ``run.json`` records (``None`` if it records none).

    Raises:
        StoreError: not a positive integer, or newer than :data:`SCHEMA_VERSION` (a store
            written by a newer comanwalk, with columns this version does not know).
    """
    if recorded is None:
        return None
    if isinstance(recorded, bool) or not isinstance(recorded, int) or recorded < 1:
        raise StoreError(f"schema_version must be a positive integer, got {recorded!r}")
    if recorded > SCHEMA_VERSION:
        raise StoreError(
            f"the trials were written with schema version {recorded}, by a newer comanwalk; "
            f"this version reads up to {SCHEMA_VERSION}"
        )
    return recorded


def columns_to_fill(names: Iterable[str], recorded: int | None = None) -> tuple[str, ...]:
    """The columns of :data:`ADDED_GROUPS` that a store with the columns ``names`` lacks as
    whole groups (in file order): what a reader fills (:func:`fill_older`).

    ``recorded`` is the ``schema_version`` of its ``run.json`` (``None``: not recorded, any
    group may be missing). A store that records version ``v`` must hold every group of
    versions up to ``v``: one that does not is damaged, not old. A group missing only in
    part is left to :func:`conform`, which refuses it.

    Raises:
        StoreError: a group missing that the recorded version has, or a bad version.
    """
    recorded = check_schema_version(recorded)
    present = set(names)
    out: list[str] = []
    for i, group in enumerate(ADDED_GROUPS):
        if any(c in present for c in group):
            continue
        if recorded is not None and i + 2 <= recorded:
            raise StoreError(
                f"{TRIALS_FILE} lacks the columns {', '.join(group)} of schema version "
                f"{i + 2}, which its run.json records ({recorded})"
            )
        out += group
    return tuple(out)


def fill_older(df: pd.DataFrame, columns: Iterable[str]) -> pd.DataFrame:
    """``df`` (a trials table read from an older store) with ``columns`` added
    (:data:`FILL`; ``outcome`` derived from each row, :data:`DERIVED`) and the columns in
    :data:`COLUMNS` order when the set is complete. ``df`` itself is not changed."""
    columns = list(columns)
    if not columns:
        return df
    out = df.copy()
    for c in columns:
        if c not in DERIVED:
            out[c] = pd.array([FILL[c]] * len(out), dtype=DTYPES[c])
    if "outcome" in columns:  # the one outcome reader, which derives what is not stored
        out["outcome"] = pd.array(outcomes(out).tolist(), dtype=DTYPES["outcome"])
    if set(out.columns) == set(COLUMNS):
        out = out[list(COLUMNS)]
    return out
