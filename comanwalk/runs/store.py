"""The run store: ``<run>/trials.parquet`` (one row per trial) and ``<run>/run.json``.

The store is the single source of truth of a run (DESIGN.md "Run directory"): resuming
rebuilds the optimizer by replaying its rows. It knows nothing of the optimizer or of the
physics: it keeps rows with a fixed schema and a JSON document of metadata.

Durability. Both files are rewritten whole after every generation, atomically: written to a
temporary file in the same directory, ``fsync``-ed, renamed over the old file
(:func:`os.replace`), and the directory ``fsync``-ed. A kill at any instant leaves the previous
or the new version of each file, never a torn one, and a generation is stored entirely or not
at all. ``run.json`` is written first when a run is created, so a directory with ``run.json``
is a run (a missing ``trials.parquet`` then means "no trial stored yet"); afterwards
``trials.parquet`` is written before ``run.json``, whose progress fields are informative only.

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
``cost_of_transport_walk`` (walk start to last touchdown) and the swing measures
``swing_contact_fraction`` and ``swing_mean_load_n`` (:class:`comanwalk.sim.world.TrialResult`).
Stores written before a group of these existed are read with NaN there
(:data:`ADDED_GROUPS`). Text columns are never null ("" means none);
float columns use NaN for "not measured".
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from comanwalk.config import Config
from comanwalk.errors import ConfigError, StoreError
from comanwalk.outcome.criteria import outcome_of

__all__ = [
    "Run",
    "load_run",
    "ADDED_COLUMNS",
    "COLUMNS",
    "EXTRA_COLUMNS",
    "META_FILE",
    "STATUSES",
    "TIMING_COLUMNS",
    "TRIALS_FILE",
    "RunStore",
    "StoreError",
    "arrow_schema",
    "atomic_write_bytes",
    "atomic_write_json",
    "empty_frame",
    "is_empty_dir",
    "read_meta",
    "read_trials",
    "to_frame",
]

TRIALS_FILE = "trials.parquet"
META_FILE = "run.json"
META_FORMAT = "comanwalk-run"
META_VERSION = 1

#: Allowed values of ``status``.
STATUSES = ("ok", "infeasible", "failed", "timeout")

# (name, (pandas dtype, arrow type)) in column order. The first block is DESIGN.md's contract.
_F = ("float64", pa.float64())
_I = ("int64", pa.int64())
_B = ("bool", pa.bool_())
_S = ("string", pa.string())
_CONTRACT = [
    ("trial", _I),
    ("generation", _I),
    ("step_size_m", _F),
    ("lateral_sway_m", _F),
    ("desired_speed_mps", _F),
    ("speed_mps", _F),
    ("distance_m", _F),
    ("fell", _B),
    ("fall_reason", _S),
    ("reward", _F),
    ("energy_j", _F),
    ("cost_of_transport", _F),
    ("foothold_error_m", _F),
    ("sim_time_s", _F),
    ("wall_time_s", _F),
    ("status", _S),
    ("error", _S),
    ("parent", ("Int64", pa.int64())),
    ("noise", _F),
    ("seed", _I),
]
_EXTRA = [
    ("max_swing_load_n", _F),
    ("max_lateral_drift_m", _F),
    ("max_yaw_rad", _F),
    ("max_trunk_tilt_rad", _F),
    ("fall_time_s", _F),
    ("saturation_fraction", _F),
    ("min_cop_margin_m", _F),
    ("max_foot_slip_m", _F),
    ("sim_steps", _I),
    ("com_height_m", _F),
    ("double_support_fraction", _F),
    ("swing_height_m", _F),
    ("outcome", _S),
    ("energy_walk_j", _F),
    ("distance_walk_m", _F),
    ("cost_of_transport_walk", _F),
    ("swing_contact_fraction", _F),
    ("swing_mean_load_n", _F),
]
#: Groups of columns added after the first stores were written, oldest first: a store
#: without a group is read with NaN there (and, for ``outcome``, the outcome that
#: :func:`comanwalk.outcome.criteria.outcome_of` gives its row by the rule of its time).
ADDED_GROUPS: tuple[tuple[str, ...], ...] = (
    # the gait's extra parameters, always recorded with the value the trial used
    ("com_height_m", "double_support_fraction", "swing_height_m"),
    # the outcome, the walking-phase energy and the swing contact measures
    (
        "outcome",
        "energy_walk_j",
        "distance_walk_m",
        "cost_of_transport_walk",
        "swing_contact_fraction",
        "swing_mean_load_n",
    ),
)
ADDED_COLUMNS: tuple[str, ...] = tuple(c for g in ADDED_GROUPS for c in g)

#: Column names in order: DESIGN.md's contract, then :data:`EXTRA_COLUMNS`.
COLUMNS: tuple[str, ...] = tuple(name for name, _ in _CONTRACT + _EXTRA)
#: Extra measurements stored after the contract columns (filled with a default if a record
#: lacks them: NaN, or 0 for ``sim_steps``).
EXTRA_COLUMNS: tuple[str, ...] = tuple(name for name, _ in _EXTRA)
#: Columns that measure wall-clock time: they differ between otherwise identical runs.
TIMING_COLUMNS: tuple[str, ...] = ("wall_time_s",)

_DTYPES = {name: kind[0] for name, kind in _CONTRACT + _EXTRA}
_REQUIRED = {name for name, _ in _CONTRACT}
_NULLABLE = {"parent"}


def arrow_schema() -> pa.Schema:
    """The Arrow schema of ``trials.parquet`` (no metadata)."""
    return pa.schema([(name, kind[1]) for name, kind in _CONTRACT + _EXTRA])


def empty_frame() -> pd.DataFrame:
    """A zero-row table with the store's columns and dtypes."""
    return pd.DataFrame({c: pd.Series([], dtype=_DTYPES[c]) for c in COLUMNS})


def _cell(name: str, value):
    kind = _DTYPES[name]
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
            if c == "outcome" and not row.get(c):
                data[c].append(outcome_of(row))
                continue
            data[c].append(_cell(c, row.get(c, default)))
    return pd.DataFrame({c: pd.array(v, dtype=_DTYPES[c]) for c, v in data.items()})


def _conform(df: pd.DataFrame) -> pd.DataFrame:
    """Check a table read back has exactly the store's columns, and give it the store's dtypes."""
    if tuple(df.columns) != COLUMNS:
        extra = [c for c in df.columns if c not in COLUMNS]
        missing = [c for c in COLUMNS if c not in df.columns]
        detail = f"missing {missing}" if missing else f"unexpected {extra}" if extra else "order"
        raise StoreError(f"{TRIALS_FILE} has other columns than this version writes ({detail})")
    return df.astype(_DTYPES)


# ----------------------------------------------------------------------------- atomic files


def write_figure(fig, path: str | Path, **savefig_kwargs) -> Path:
    """Save a matplotlib figure to ``path`` the way the store writes its files
    (:func:`atomic_write_bytes`: never through a link, never half-written); the format is
    the suffix's unless ``format=`` is given."""
    import io

    path = Path(path)
    buf = io.BytesIO()
    fmt = savefig_kwargs.pop("format", None) or (path.suffix.lstrip(".") or "png")
    fig.savefig(buf, format=fmt, **savefig_kwargs)
    atomic_write_bytes(path, buf.getvalue())
    return path


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Replace ``path`` by ``data`` atomically (temp file + fsync + rename + fsync dir).

    Never writes through a symbolic link: the temporary file is created exclusively (a link
    or file already there under its name is removed first, never followed) and the rename
    replaces a link at ``path`` itself, not its target. A run directory received from someone
    else cannot make comanwalk write outside it."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(tmp, flags, 0o644)
    except FileExistsError:
        os.unlink(tmp)  # a leftover of an earlier process with this pid, or a planted link
        fd = os.open(tmp, flags, 0o644)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def json_safe(obj):
    """A JSON-ready copy: non-finite floats → None, numpy scalars → Python numbers, tuples →
    lists, dict keys → str (so that :func:`atomic_write_json` accepts it)."""
    if isinstance(obj, dict):
        return {k if isinstance(k, str) else str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, str):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def atomic_write_json(path: str | Path, obj) -> None:
    """Write ``obj`` as indented JSON, atomically (non-finite floats are refused)."""
    text = json.dumps(obj, indent=2, allow_nan=False, sort_keys=False) + "\n"
    atomic_write_bytes(path, text.encode())


def _parquet_bytes(df: pd.DataFrame) -> bytes:
    table = pa.Table.from_pandas(df, schema=arrow_schema(), preserve_index=False)
    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.getvalue()


# ----------------------------------------------------------------------------- reading


def read_meta(directory: str | Path) -> dict:
    """``run.json`` of a run directory, checked to be a comanwalk run document."""
    path = Path(directory) / META_FILE
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise StoreError(f"{directory} is not a comanwalk run (no {META_FILE})") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StoreError(f"{path} is corrupt: {' '.join(str(exc).split())}") from None
    if not isinstance(meta, dict) or meta.get("format") != META_FORMAT:
        raise StoreError(f"{path} is not a comanwalk run document")
    if meta.get("format_version") != META_VERSION:
        raise StoreError(
            f"{path} has format version {meta.get('format_version')!r}; "
            f"this version reads {META_VERSION}"
        )
    if not isinstance(meta.get("config"), dict):
        raise StoreError(f"{path} has no configuration")
    return meta


def read_trials(directory: str | Path) -> pd.DataFrame:
    """``trials.parquet`` of a run directory with the store's dtypes (0 rows if absent).

    Raises:
        StoreError: If the file is unreadable, has other columns or inconsistent rows.
    """
    path = Path(directory) / TRIALS_FILE
    try:
        # One read of the file: a writer that replaces it meanwhile (every generation) must
        # not give the schema of one version and the rows of the next.
        data = path.read_bytes()
    except FileNotFoundError:
        return empty_frame()
    except OSError as exc:
        raise StoreError(f"{path} is unreadable: {' '.join(str(exc).split())}") from None
    try:
        schema = pq.read_schema(pa.BufferReader(data)).remove_metadata()
        df = pd.read_parquet(io.BytesIO(data))
    except Exception as exc:
        raise StoreError(f"{path} is corrupt: {' '.join(str(exc).split())}") from None
    expected = arrow_schema()
    older: list[str] = []
    for group in ADDED_GROUPS:
        missing = [c for c in group if c not in schema.names]
        if len(missing) == len(group):  # written before these columns existed
            older += missing
    for c in older:
        df[c] = "" if _DTYPES[c] == "string" else math.nan
    expected = pa.schema([f for f in expected if f.name not in older])
    if set(df.columns) == set(COLUMNS):
        df = df[list(COLUMNS)]
    if "outcome" in older and len(df):
        df["outcome"] = [outcome_of(r) for r in df.to_dict("records")]
    df = _conform(df)
    if not _same_types(schema, expected):
        raise StoreError(f"{path} has other column types than this version writes")
    _check_rows(df, path)
    return df


def _same_types(a: pa.Schema, b: pa.Schema) -> bool:
    """Same names and types (large_string counts as string: pandas may write either)."""

    def norm(t: pa.DataType) -> pa.DataType:
        return pa.string() if pa.types.is_large_string(t) else t

    return a.names == b.names and all(
        norm(x.type).equals(norm(y.type)) for x, y in zip(a, b, strict=True)
    )


def _check_rows(df: pd.DataFrame, path: Path) -> None:
    n = len(df)
    if n == 0:
        return
    if not np.array_equal(df["trial"].to_numpy(), np.arange(1, n + 1)):
        raise StoreError(f"{path}: trial numbers are not 1..{n} in order")
    gen = df["generation"].to_numpy()
    if gen[0] != 1 or np.any(np.diff(gen) < 0) or np.any(np.diff(gen) > 1):
        raise StoreError(f"{path}: generation numbers are not consecutive from 1")
    bad = sorted(set(df["status"]) - set(STATUSES))
    if bad:
        raise StoreError(f"{path}: unknown status {bad[0]!r}")
    if not np.all(np.isfinite(df["reward"].to_numpy())):
        raise StoreError(f"{path}: a reward is not finite")


# ----------------------------------------------------------------------------- the store


class RunStore:
    """A run directory: create, open (validated), append a generation, lock.

    Use :meth:`create` for a new run and :meth:`open` for an existing one; then
    :meth:`append` after every generation.
    """

    def __init__(self, directory: Path, meta: dict, trials: pd.DataFrame):
        self.directory = Path(directory)
        self.meta = meta
        self._trials = trials
        self._lock_fd: int | None = None

    # -- construction -------------------------------------------------------------------
    @classmethod
    def create(cls, directory: str | Path, meta: Mapping) -> RunStore:
        """Start a run in ``directory`` (created; it must not exist or be empty).

        ``meta`` gets ``format``/``format_version`` and is written to ``run.json``; then an empty
        ``trials.parquet`` is written.
        """
        directory = Path(directory)
        if directory.exists() and not is_empty_dir(directory):
            raise StoreError(f"{directory} is not empty")
        meta = {"format": META_FORMAT, "format_version": META_VERSION, **dict(meta)}
        directory.mkdir(parents=True, exist_ok=True)
        store = cls(directory, meta, empty_frame())
        store.lock()
        store.cleanup_temp_files()
        atomic_write_json(directory / META_FILE, meta)
        atomic_write_bytes(directory / TRIALS_FILE, _parquet_bytes(store._trials))
        return store

    @classmethod
    def open(cls, directory: str | Path) -> RunStore:
        """Open an existing run; validates ``run.json`` and ``trials.parquet`` (read-only)."""
        directory = Path(directory)
        if not directory.is_dir():
            raise StoreError(f"{directory} is not a directory")
        meta = read_meta(directory)
        return cls(directory, meta, read_trials(directory))

    # -- access ---------------------------------------------------------------------------
    @property
    def trials(self) -> pd.DataFrame:
        """A copy of the stored rows."""
        return self._trials.copy()

    @property
    def n_trials(self) -> int:
        return len(self._trials)

    @property
    def n_generations(self) -> int:
        return int(self._trials["generation"].max()) if len(self._trials) else 0

    # -- writing --------------------------------------------------------------------------
    def lock(self) -> None:
        """Take an exclusive lock on the directory for this process (refuses a second writer)."""
        if self._lock_fd is not None:
            return
        fd = os.open(self.directory, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise StoreError(f"{self.directory} is being written by another process") from None
        self._lock_fd = fd

    def unlock(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def append(self, rows: Iterable[Mapping], meta: Mapping | None = None) -> None:
        """Add one generation's rows; rewrites ``trials.parquet`` then (optionally) ``run.json``.

        Raises:
            StoreError: If the rows do not continue the trial and generation numbers.
        """
        new = to_frame(rows)
        if len(new) == 0:
            return
        n = len(self._trials)
        if not np.array_equal(new["trial"].to_numpy(), np.arange(n + 1, n + 1 + len(new))):
            raise StoreError(f"rows must continue the trial numbers from {n + 1}")
        gens = set(new["generation"])
        if gens != {self.n_generations + 1}:
            raise StoreError(f"rows must all belong to generation {self.n_generations + 1}")
        frame = new if n == 0 else pd.concat([self._trials, new], ignore_index=True)
        atomic_write_bytes(self.directory / TRIALS_FILE, _parquet_bytes(frame))
        self._trials = frame
        if meta is not None:
            self.write_meta(meta)

    def write_meta(self, meta: Mapping) -> None:
        """Replace ``run.json`` (``format`` fields kept)."""
        meta = {**dict(meta), "format": META_FORMAT, "format_version": META_VERSION}
        atomic_write_json(self.directory / META_FILE, meta)
        self.meta = meta

    def cleanup_temp_files(self) -> list[Path]:
        """Remove temporary files a killed writer may have left; returns them."""
        gone = []
        for p in self.directory.glob(".*.tmp-*"):
            if not is_leftover_temp(p.name):
                continue
            with contextlib.suppress(OSError):
                p.unlink()
                gone.append(p)
        return gone

    def __enter__(self) -> RunStore:
        return self

    def __exit__(self, *exc) -> None:
        self.unlock()


def being_written(directory: str | Path) -> bool:
    """Whether another process holds the writer's lock on ``directory``
    (:meth:`RunStore.lock`); probes the lock and releases it at once."""
    probe = RunStore(Path(directory), {}, empty_frame())
    try:
        probe.lock()
    except StoreError:
        return True
    finally:
        probe.unlock()
    return False


def is_leftover_temp(name: str) -> bool:
    """A temporary file of :func:`atomic_write_bytes` (``.<name>.tmp-<pid>``): what a writer
    killed mid-write leaves behind."""
    return name.startswith(".") and ".tmp-" in name and name.rsplit(".tmp-", 1)[1].isdigit()


def is_empty_dir(path: str | Path) -> bool:
    """True if ``path`` is a directory whose only entries, if any, are temporary files a
    killed writer left (:func:`is_leftover_temp`): a run killed during its very first
    ``run.json`` write stored nothing, so its directory counts as empty."""
    path = Path(path)
    return path.is_dir() and all(is_leftover_temp(p.name) for p in path.iterdir())


# ----------------------------------------------------------------------------- the run reader


@dataclass(frozen=True)
class Run:
    """A run directory as read: its resolved configuration, its ``run.json`` and its trials.

    Attributes:
        directory: the run directory.
        config: the stored configuration read into the current schema (settings added to
            comanwalk after the run was stored take their defaults).
        meta: ``run.json`` as a dict (the configuration as stored under ``"config"``).
        trials: the trials table, one row per stored trial.
    """

    directory: Path
    config: Config
    meta: dict
    trials: pd.DataFrame


def load_run(run_dir: str | Path, *, need_trials: bool = False) -> Run:
    """Read a run directory: the one reader of ``run.json`` + ``trials.parquet`` that every
    command and figure uses.

    Raises:
        StoreError: one line naming what is wrong — no such directory, not a run, a corrupt
            store, a configuration this version cannot read, or (``need_trials``) no trial.
    """
    from comanwalk import config as cfgmod

    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise StoreError(f"run directory {run_dir} does not exist")
    if not run_dir.is_dir():
        raise StoreError(f"{run_dir} is not a directory")
    meta = read_meta(run_dir)
    trials = read_trials(run_dir)  # one read: a running job may append meanwhile
    try:
        cfg = cfgmod.from_dict(meta["config"])
    except ConfigError as exc:
        raise StoreError(f"{run_dir / META_FILE}: {exc}") from None
    if need_trials and len(trials) == 0:
        raise StoreError(f"{run_dir} has no trials yet")
    return Run(run_dir, cfg, meta, trials)
