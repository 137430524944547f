"""The runs stored under a directory, one row each (``comanwalk runs``).

:func:`list_runs` walks a directory tree (symbolic links to directories are not followed,
hidden directories are skipped) and reads every directory holding a ``run.json`` with the one
run reader (:func:`comanwalk.runs.store.load_run`): learn runs, the searches of a
``compare``, the runs of a ``sweep`` and ``grid`` runs alike. Nothing is re-simulated and
nothing is written. A directory that cannot be read is listed with its error instead of
stopping the listing.

Columns (:data:`LISTING_COLUMNS`):

======================  ========  ==========================================================
column                  type      meaning
======================  ========  ==========================================================
path                    string    the run directory (``root`` joined with its place below it)
kind                    string    ``learn``, ``compare`` (a search of ``comanwalk compare``),
                                  ``grid`` or ``verify`` (the long walks of one length of
                                  ``comanwalk verify``: its ``run.json`` has a ``verify``
                                  record)
method                  string    the search: ``rlpf`` (learn), the compared method, ``grid``,
                                  ``verify``
speed_mps               float64   V_d [m/s]
seed                    Int64     the run seed
servo                   string    ``paper`` or an extension (``compensated``, …)
n_steps                 Int64     the walk length: steps per trial (``gait.n_steps``)
trials                  Int64     trials stored
budget                  Int64     trials planned (``run.trials``; a grid: its points; a verify
                                  store: the gaits it walks again)
finished                boolean   trials ≥ budget
stable                  Int64     stable trials (an outcome the robot survived)
walking                 Int64     walking trials (outcome ``walk``)
fell                    Int64     trials with outcome ``fall`` (simulated and fell)
infeasible              Int64     trials with outcome ``infeasible`` (the planner refused θ)
failed                  Int64     trials with outcome ``failed`` or ``timeout``
best_trial              Int64     the walking trial whose speed is closest to V_d (the
                                  earliest on ties); null when no trial walks
best_speed_mps          float64   its achieved speed V [m/s] ("best V"); NaN when none walks
best_reward_trial       Int64     the trial of the highest reward (the earliest on ties)
best_reward_speed_mps   float64   its achieved speed V [m/s]
best_reward             float64   that reward, eq. (4)
wall_time_s             float64   the run's wall-clock time over all its sessions [s], as
                                  ``run.json`` records it (learn: ``wall_time_s``; compare:
                                  ``compare.wall_time_s``); NaN when it records none
trial_time_s            float64   the trials' own wall-clock times summed [s] (with W
                                  workers about W times the elapsed time)
started                 string    when the run started: ``run.json``'s ``started``, ISO 8601 as
                                  stored (with its UTC offset); null when it records none
                                  (grids and verify stores do not)
schema_version          Int64     the ``schema_version`` of ``run.json``; null when it
                                  records none (stored before versions were recorded)
error                   string    why the run could not be read ("" if it could)
======================  ========  ==========================================================

The counts and the best trials are those of the one run summary
(:func:`comanwalk.outcome.tally.tally`), which ``summary.json`` and ``comanwalk report`` also
show. "best V" is the speed of the walking gait closest to V_d, not of the best-reward gait: the
reward (eq. 4) also pays for energy, so its best gait may creep or walk slower than another
walking gait; both are listed. Rows are sorted by path.

Sorting and filtering (``comanwalk runs --sort KEY [--reverse] --filter EXPR …``): a KEY or
the COLUMN of an EXPR is a column above or an alias (:data:`ALIASES`: ``date`` → ``started``,
``speed`` → ``speed_mps``, ``best`` → ``best_speed_mps``, ``wall`` → ``wall_time_s``,
``reward`` → ``best_reward``). :func:`sort_runs` orders the rows by one column, ascending
(``reverse``: descending); rows without a value (NaN, null, a ``started`` that is no time)
come last either way, and ties keep path order. ``started`` sorts and compares as the instant
it names (offsets taken into account; a time without one is UTC; ``~`` reads its text).
:func:`filter_runs` keeps the rows for which every ``COLUMN OP VALUE`` holds, OP one of ``=``
``!=`` ``>`` ``>=`` ``<`` ``<=`` and ``~`` (contains, text columns only). A number column
compares as numbers (``=`` within a relative 1e-9, so ``speed=0.05`` matches the stored
0.05), ``finished`` takes ``true`` or ``false`` (``=`` and ``!=`` only), ``started`` an ISO
date or time (``date>=2026-12-19``), a text column compares as text (``error=`` keeps the
readable runs). A row without a value fails every comparison but ``!=``. An unknown column,
an expression that is not ``COLUMN OP VALUE``, a value of the wrong kind and ``~`` on a
column that is not text raise :class:`~comanwalk.errors.UsageError`.
"""

from __future__ import annotations

import datetime as _dt
import difflib
import io
import math
import os
import re
from collections.abc import Iterable
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from comanwalk.errors import StoreError, UsageError
from comanwalk.outcome.tally import tally
from comanwalk.runs.store import META_FILE, atomic_write_bytes, check_replaceable, load_run

__all__ = [
    "ALIASES",
    "FILTER_OPS",
    "FORMATS",
    "LISTING_COLUMNS",
    "TABLE_HEADERS",
    "RunFilter",
    "check_output",
    "filter_runs",
    "find_run_dirs",
    "instant",
    "list_runs",
    "listing_csv",
    "listing_format",
    "parse_filter",
    "resolve_column",
    "run_row",
    "sort_runs",
    "table_rows",
    "write_listing",
]

#: Columns of :func:`list_runs` and their dtypes, in order.
LISTING_COLUMNS: dict[str, str] = {
    "path": "string",
    "kind": "string",
    "method": "string",
    "speed_mps": "float64",
    "seed": "Int64",
    "servo": "string",
    "n_steps": "Int64",
    "trials": "Int64",
    "budget": "Int64",
    "finished": "boolean",
    "stable": "Int64",
    "walking": "Int64",
    "fell": "Int64",
    "infeasible": "Int64",
    "failed": "Int64",
    "best_trial": "Int64",
    "best_speed_mps": "float64",
    "best_reward_trial": "Int64",
    "best_reward_speed_mps": "float64",
    "best_reward": "float64",
    "wall_time_s": "float64",
    "trial_time_s": "float64",
    "started": "string",
    "schema_version": "Int64",
    "error": "string",
}

#: File formats of :func:`write_listing` (and the terminal table of the command).
FORMATS = ("table", "csv", "parquet")
_SUFFIXES = {".csv": "csv", ".parquet": "parquet"}

#: Headers of the terminal table (:func:`table_rows`), in order (a unit on a second line).
TABLE_HEADERS = (
    "path",
    "V_d\n[m/s]",
    "seed",
    "servo",
    "trials",
    "walking",
    "stable",
    "fell",
    "infeasible",
    "best V\n[m/s]",
    "wall\ntime",
    "started\n[UTC]",
)


def find_run_dirs(root: str | Path) -> list[Path]:
    """Every directory at or below ``root`` holding a ``run.json``, sorted; hidden
    directories (``.name``) are skipped and symbolic links to directories not followed.

    Raises:
        UsageError: ``root`` does not exist or is not a directory.
    """
    root = Path(root)
    if not root.exists():
        raise UsageError(f"{root} does not exist")
    if not root.is_dir():
        raise UsageError(f"{root} is not a directory")
    found = []
    for here, dirs, files in os.walk(root, followlinks=False):
        dirs[:] = [d for d in dirs if not d.startswith(".")]
        if META_FILE in files:
            found.append(Path(here))
    return sorted(found)


def _wall_time(meta: dict) -> float:
    compare = meta.get("compare")
    compare = compare if isinstance(compare, dict) else {}
    for value in (meta.get("wall_time_s"), compare.get("wall_time_s")):
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
    return math.nan


def _kind(meta: dict) -> tuple[str, str]:
    if isinstance(meta.get("verify"), dict):
        return "verify", "verify"
    if isinstance(meta.get("grid"), dict):
        return "grid", "grid"
    if isinstance(meta.get("compare"), dict):
        return "compare", str(meta["compare"].get("method", ""))
    return "learn", "rlpf"


def run_row(directory: str | Path) -> dict:
    """The :func:`list_runs` row of one run directory (see the module docstring); a run
    that cannot be read gives a row with its path and ``error`` only."""
    directory = Path(directory)
    row: dict = {c: None for c in LISTING_COLUMNS}
    row.update(path=str(directory), error="")
    try:
        run = load_run(directory)
    except StoreError as exc:
        row["error"] = str(exc)
        return row
    try:
        _describe(row, run)
    except (AttributeError, TypeError, ValueError, OverflowError, KeyError) as exc:
        # one bad run.json is one unreadable row, never the end of the listing
        row = {c: None for c in LISTING_COLUMNS}
        row.update(path=str(directory), error=f"{directory / META_FILE}: unreadable ({exc})")
    return row


#: The largest grid shape a listing believes (points per axis).
_MAX_GRID_AXIS = 100_000


def _describe(row: dict, run) -> None:
    """Fill ``row`` from a loaded run (raises on a run.json whose fields make no sense)."""
    cfg, meta, df = run.config, run.meta, run.trials
    kind, method = _kind(meta)
    grid = meta.get("grid") if kind == "grid" else {}
    shape = [grid.get(k) for k in ("n_step", "n_sway")]
    if all(isinstance(v, int) and not isinstance(v, bool) for v in shape):
        if not all(1 <= v <= _MAX_GRID_AXIS for v in shape):
            raise ValueError(f"grid shape {shape} is out of range")
        budget = shape[0] * shape[1]  # a grid's budget is its points
    elif kind == "verify" and isinstance(meta["verify"].get("source_trials"), list):
        budget = len(meta["verify"]["source_trials"])  # one walk per gait picked
    else:
        budget = cfg.run.trials
    t = tally(df, cfg.run.speed_mps)
    n = t.n
    recorded = meta.get("schema_version")
    started = meta.get("started")
    row.update(
        kind=kind,
        method=method,
        speed_mps=cfg.run.speed_mps,
        seed=cfg.run.seed,
        servo=cfg.sim.actuators.servo,
        n_steps=cfg.gait.n_steps,
        trials=n,
        budget=budget,
        finished=n >= budget,
        stable=t.n_stable,
        walking=t.n_walking,
        fell=t.n_fell,
        infeasible=t.n_infeasible,
        failed=t.n_not_run,
        wall_time_s=_wall_time(meta),
        trial_time_s=float(df["wall_time_s"].sum()),
        started=started if isinstance(started, str) else None,
        schema_version=recorded if isinstance(recorded, int) else None,
    )
    speed = df["speed_mps"].to_numpy(dtype=float)
    if t.best is not None:
        b = t.best
        row.update(
            best_reward_trial=int(df["trial"].iloc[b]),
            best_reward_speed_mps=float(speed[b]),
            best_reward=float(df["reward"].iloc[b]),
        )
    w = t.closest_walking
    if w is not None:
        row.update(best_trial=int(df["trial"].iloc[w]), best_speed_mps=float(speed[w]))


def list_runs(root: str | Path = "results") -> pd.DataFrame:
    """One row per run directory at or below ``root`` (:func:`find_run_dirs`), with the
    columns of :data:`LISTING_COLUMNS` (module docstring); zero rows if there is none.

    Raises:
        UsageError: ``root`` does not exist or is not a directory.
    """
    rows = [run_row(d) for d in find_run_dirs(root)]
    data = {c: [r[c] for r in rows] for c in LISTING_COLUMNS}
    out = pd.DataFrame(
        {
            c: pd.array(v, dtype=t)
            for (c, t), v in zip(LISTING_COLUMNS.items(), data.values(), strict=True)
        }
    )
    for c in ("speed_mps", "best_speed_mps", "best_reward_speed_mps", "best_reward"):
        out[c] = out[c].astype("float64")  # None → NaN
    return out


def _number(value, fmt: str) -> str:
    if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return format(value, fmt)


def instant(value) -> _dt.datetime | None:
    """The time an ISO 8601 text names, in UTC (a time without an offset is UTC); None when
    ``value`` is missing or names no time."""
    if not isinstance(value, str):
        return None
    try:
        t = _dt.datetime.fromisoformat(value.strip())
    except ValueError:
        return None
    return t.replace(tzinfo=_dt.UTC) if t.tzinfo is None else t.astimezone(_dt.UTC)


def _minute(value) -> str:
    """A stored start time as ``2026-12-19 22:33`` (UTC, to the minute); ``-`` if none."""
    t = instant(value)
    return "-" if t is None else t.strftime("%Y-%m-%d %H:%M")


def table_rows(df: pd.DataFrame, root: str | Path | None = None) -> list[list[str]]:
    """The cells of the terminal table (:data:`TABLE_HEADERS`), one list per run: the path
    (relative to ``root`` if given: ``.`` for ``root`` itself), V_d as given and best V to
    4 decimals [m/s], trials as done/budget, the wall time as ``1h02m`` (``-``: not
    recorded), the start as ``2026-12-19 22:33`` in UTC (``-``: not recorded); a run that
    could not be read shows ``unreadable`` in place of its servo and ``-`` for its figures
    (its ``error`` says why)."""
    from comanwalk.runs.progress import format_duration

    rows = []
    for r in df.to_dict("records"):
        path = r["path"]
        if root is not None:
            path = os.path.relpath(path, root)
        if r["error"]:
            rows.append([path, "-", "-", "unreadable", *["-"] * (len(TABLE_HEADERS) - 4)])
            continue
        wall = r["wall_time_s"]
        rows.append(
            [
                path,
                _number(r["speed_mps"], "g"),
                _number(r["seed"], "d"),
                str(r["servo"]),
                f"{r['trials']}/{r['budget']}",
                _number(r["walking"], "d"),
                _number(r["stable"], "d"),
                _number(r["fell"], "d"),
                _number(r["infeasible"], "d"),
                _number(r["best_speed_mps"], ".4f"),
                format_duration(None if pd.isna(wall) else float(wall)),
                _minute(r["started"]),
            ]
        )
    return rows


# -- sorting and filtering -------------------------------------------------------------------

#: Short names of listing columns for sorting and filtering (``--sort``, ``--filter``).
ALIASES: dict[str, str] = {
    "date": "started",
    "speed": "speed_mps",
    "best": "best_speed_mps",
    "wall": "wall_time_s",
    "reward": "best_reward",
}

#: The operators of a filter expression (``~``: contains, text columns only).
FILTER_OPS = ("=", "!=", ">", ">=", "<", "<=", "~")

_EXPR = re.compile(r"^\s*(?P<column>[^=!<>~]*?)\s*(?P<op>!=|>=|<=|==|=|>|<|~)\s*(?P<value>.*?)\s*$")
_TRUE, _FALSE = ("true", "yes", "1"), ("false", "no", "0")


def _aliases_text() -> str:
    return ", ".join(f"{a}={c}" for a, c in ALIASES.items())


def resolve_column(name: str, what: str = "sort") -> str:
    """The listing column ``name`` names: a column of :data:`LISTING_COLUMNS` or an alias of
    :data:`ALIASES` (case does not matter). ``what`` starts the error message (``sort``, or
    ``filter 'EXPR'``).

    Raises:
        UsageError: no column of that name (the message names the closest one and the
            aliases).
    """
    key = str(name).strip().lower()
    if key in LISTING_COLUMNS:
        return key
    if key in ALIASES:
        return ALIASES[key]
    close = difflib.get_close_matches(key, [*LISTING_COLUMNS, *ALIASES], n=1, cutoff=0.6)
    if close:
        near = close[0]
        hint = f"did you mean {near!r}" + (f" ({ALIASES[near]})" if near in ALIASES else "") + "?"
    else:
        hint = f"the columns are {', '.join(LISTING_COLUMNS)};"
    raise UsageError(
        f"{what}: unknown column {str(name).strip()!r}; {hint} aliases: {_aliases_text()}"
    )


def _class(column: str) -> str:
    """How a column compares: ``number``, ``boolean``, ``time`` (``started``) or ``text``."""
    if column == "started":
        return "time"
    dtype = LISTING_COLUMNS[column]
    if dtype in ("Int64", "float64"):
        return "number"
    return "boolean" if dtype == "boolean" else "text"


class RunFilter(NamedTuple):
    """One parsed filter expression (:func:`parse_filter`): ``column op value``, ``value``
    already of the column's kind (a float, a bool, a UTC datetime or a text)."""

    column: str
    op: str
    value: object
    text: str


def parse_filter(expr: str | RunFilter) -> RunFilter:
    """``COLUMN OP VALUE`` parsed and checked against the column (module docstring); a
    :class:`RunFilter` is returned as it is.

    Raises:
        UsageError: not ``COLUMN OP VALUE``, an unknown column, a value of the wrong kind
            (not a number for a number column, …), ``~`` on a column that is not text or an
            order on ``finished``.
    """
    if isinstance(expr, RunFilter):
        return expr
    text = str(expr)
    where = f"filter {text!r}"
    m = _EXPR.match(text)
    if m is None or not m["column"]:
        raise UsageError(
            f"{where} is not COLUMN OP VALUE with OP one of {' '.join(FILTER_OPS)} "
            "(e.g. servo=compensated, walking>0)"
        )
    column = resolve_column(m["column"], where)
    op = "=" if m["op"] == "==" else m["op"]
    raw = m["value"]
    kind = _class(column)
    if op == "~":
        if kind != "text" and kind != "time":
            raise UsageError(f"{where}: ~ (contains) is for text columns; {column} is a {kind}")
        return RunFilter(column, op, raw, text)
    if kind == "number":
        try:
            value = float(raw)
        except ValueError:
            value = math.nan
        if math.isnan(value):
            raise UsageError(f"{where}: {column} is a number, {raw!r} is not") from None
    elif kind == "boolean":
        if op not in ("=", "!="):
            raise UsageError(f"{where}: {column} is true or false: use = or !=")
        low = raw.lower()
        if low not in _TRUE + _FALSE:
            raise UsageError(f"{where}: {column} is true or false, not {raw!r}")
        value = low in _TRUE
    elif kind == "time":
        value = instant(raw)
        if value is None:
            raise UsageError(
                f"{where}: {column} is a date and time (ISO 8601, e.g. 2026-12-19 or "
                f"2026-12-19T22:33), not {raw!r}"
            )
    else:
        value = raw
    return RunFilter(column, op, value, text)


def _comparable(df: pd.DataFrame, column: str) -> list:
    """The values of ``column`` as Python values to compare, None where there is none."""
    kind = _class(column)
    out = []
    for v in df[column].tolist():
        if v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v)):
            out.append(None)
        elif kind == "time":
            out.append(instant(v))
        elif kind == "number":
            out.append(float(v))
        elif kind == "boolean":
            out.append(bool(v))
        else:
            out.append(str(v))
    return out


def _holds(got, op: str, value) -> bool:
    if got is None:
        return op == "!="
    if isinstance(value, float):
        equal = math.isclose(got, value, rel_tol=1e-9, abs_tol=0.0)
    else:
        equal = got == value
    if op == "=":
        return equal
    if op == "!=":
        return not equal
    if op == ">":
        return got > value and not equal
    if op == ">=":
        return got > value or equal
    if op == "<":
        return got < value and not equal
    return got < value or equal  # <=


def filter_runs(df: pd.DataFrame, exprs: Iterable[str | RunFilter]) -> pd.DataFrame:
    """The rows of a listing for which every expression of ``exprs`` holds (``COLUMN OP
    VALUE``, module docstring), in their order, re-indexed from 0.

    Raises:
        UsageError: an expression :func:`parse_filter` refuses.
    """
    filters = [parse_filter(e) for e in exprs]
    keep = np.ones(len(df), dtype=bool)
    for f in filters:
        if f.op == "~":
            texts = df[f.column].tolist()
            hold = [isinstance(t, str) and f.value in t for t in texts]
        else:
            hold = [_holds(v, f.op, f.value) for v in _comparable(df, f.column)]
        keep &= np.array(hold, dtype=bool)
    return df[keep].reset_index(drop=True)


def sort_runs(df: pd.DataFrame, key: str, reverse: bool = False) -> pd.DataFrame:
    """The rows of a listing sorted by the column ``key`` names (a column or an alias),
    ascending or, with ``reverse``, descending; rows without a value last either way, ties in
    the order of ``df`` (path order, from :func:`list_runs`). Re-indexed from 0.

    Raises:
        UsageError: an unknown column.
    """
    column = resolve_column(key, "sort")
    values = _comparable(df, column)
    present = [i for i, v in enumerate(values) if v is not None]
    missing = [i for i, v in enumerate(values) if v is None]
    # sorted() is stable, also with reverse=True: ties keep their order both ways
    order = sorted(present, key=lambda i: values[i], reverse=reverse) + missing
    return df.iloc[order].reset_index(drop=True)


def listing_format(out: str | Path | None, fmt: str | None) -> str:
    """The output format: ``fmt`` if given, else the suffix of ``out`` (``.csv``,
    ``.parquet``), else ``table``.

    Raises:
        UsageError: an unknown format or suffix, ``table`` with a file, ``parquet`` without
            one (the messages name ``fmt`` and ``out=FILE``).
    """
    if fmt is not None:
        fmt = str(fmt).lower()
        if fmt not in FORMATS:
            raise UsageError(f"fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
    elif out is not None:
        fmt = _SUFFIXES.get(Path(out).suffix.lower())
        if fmt is None:
            raise UsageError(
                f"cannot tell the format of {Path(out).name!r}: name it .csv or .parquet, "
                "or give fmt csv or parquet"
            )
    else:
        fmt = "table"
    if fmt == "table" and out is not None:
        raise UsageError("out=FILE writes csv or parquet, not the table: give fmt csv or parquet")
    if fmt == "parquet" and out is None:
        raise UsageError("fmt parquet needs out=FILE")
    return fmt


def listing_csv(df: pd.DataFrame) -> str:
    """The listing as CSV text (NaN and null as empty fields)."""
    buf = io.StringIO()
    df.to_csv(buf, index=False, lineterminator="\n")
    return buf.getvalue()


def check_output(out: str | Path, *, force: bool = False) -> Path:
    """``out`` as a path, if the listing may be written there (checked before the listing
    is made, and again when it is written).

    Raises:
        UsageError: ``out`` is a directory, exists and ``force`` is not given, or is a
            device, FIFO or socket.
    """
    out = Path(out)
    if out.is_dir():
        raise UsageError(f"{out} is a directory: give a file name")
    if not force and (out.exists() or out.is_symlink()):
        raise UsageError(f"{out} exists: pass force=True to replace it")
    check_replaceable(out)
    return out


def write_listing(df: pd.DataFrame, out: str | Path, fmt: str, *, force: bool = False) -> Path:
    """Write the listing to ``out`` as ``fmt`` (``csv`` or ``parquet``), atomically
    (:func:`comanwalk.runs.store.atomic_write_bytes`); an existing file is never replaced
    unless ``force``. Returns ``out``.

    Raises:
        UsageError: ``out`` exists (without ``force``) or is a directory, or another format.
    """
    if fmt not in ("csv", "parquet"):
        raise UsageError(f"fmt must be csv or parquet to write a file, got {fmt!r}")
    out = check_output(out, force=force)
    if fmt == "csv":
        data = listing_csv(df).encode()
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        buf = io.BytesIO()
        pq.write_table(pa.Table.from_pandas(df, preserve_index=False), buf)
        data = buf.getvalue()
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, data)
    return out
