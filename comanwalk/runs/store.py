"""The run store: ``<run>/trials.parquet`` (one row per trial) and ``<run>/run.json``.

The store is the single source of truth of a run (docs/design.md "Run directory"): resuming
rebuilds the optimizer by replaying its rows. It knows nothing of the optimizer or of the
physics: it keeps rows with a fixed schema and a JSON document of metadata.

Durability. Both files are rewritten whole after every generation, atomically: written to a
temporary file in the same directory, ``fsync``-ed, renamed over the old file
(:func:`os.replace`), and the directory ``fsync``-ed. A kill at any instant leaves the previous
or the new version of each file, never a torn one, and a generation is stored entirely or not
at all. ``run.json`` is written first when a run is created, so a directory with ``run.json``
is a run (a missing ``trials.parquet`` then means "no trial stored yet"); afterwards
``trials.parquet`` is written before ``run.json``, whose progress fields are informative only.

Schema: :mod:`comanwalk.runs.columns` (the one definition of a stored row; its names are
re-exported here). Versions: ``run.json`` records the schema version of the rows
(``"schema_version"``, :data:`~comanwalk.runs.columns.SCHEMA_VERSION`; absent in runs stored
before it was recorded). The readers (:func:`read_trials`, :func:`load_run`,
:meth:`RunStore.open`) give a store of any version every current column, filling the groups
it lacks (:data:`~comanwalk.runs.columns.FILL`) without rewriting it; a store whose
``run.json`` records a newer version than this comanwalk's is refused. Appending to an older
store (resume) rewrites it whole in the current schema, the filled values included, and
records the current version.
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import math
import os
import stat
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from comanwalk.config import Config
from comanwalk.errors import BusyError, ConfigError, StoreError, UsageError
from comanwalk.gait import parameters as gait_parameters
from comanwalk.outcome.result import STATUSES
from comanwalk.runs.columns import (  # the schema's names are re-exported here
    ADDED_GROUPS,
    COLUMNS,
    DTYPES,
    SCHEMA_VERSION,
    TRIALS_FILE,
    arrow_schema,
    check_schema_version,
    columns_to_fill,
    conform,
    empty_frame,
    fill_older,
    to_frame,
)

__all__ = [
    "Run",
    "load_run",
    "META_FILE",
    "TRIALS_FILE",
    "RunStore",
    "atomic_write_bytes",
    "atomic_write_json",
    "write_json_into",
    "is_empty_dir",
    "read_meta",
    "read_trials",
    "ADDED_GROUPS",
    "COLUMNS",
    "DTYPES",
    "SCHEMA_VERSION",
]

META_FILE = "run.json"
META_FORMAT = "comanwalk-run"
META_VERSION = 1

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


def check_replaceable(path: str | Path) -> None:
    """Raise :class:`~comanwalk.errors.UsageError` if ``path`` exists and is neither a
    regular file nor a symbolic link: ``--force`` replaces files (a link itself, never its
    target: :func:`atomic_write_bytes`), never a device, a FIFO or a socket (as root,
    ``/dev/null`` would have become a file)."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    if not (stat.S_ISREG(mode) or stat.S_ISLNK(mode)):
        raise UsageError(f"{path} is not a regular file: --force replaces files only")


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


def write_json_into(directory: str | Path, name: str, obj) -> Path:
    """Write ``obj`` as ``directory/name`` (atomically, :func:`atomic_write_json`; the
    directory is created) and return the path."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / name
    atomic_write_json(path, obj)
    return path


#: Key of the configuration the rows were made with, in ``trials.parquet``'s metadata.
CONFIG_KEY = b"comanwalk.config"


def _parquet_bytes(df: pd.DataFrame, config: Mapping | None = None) -> bytes:
    """The rows as Parquet; ``config`` (the run's configuration) is written into the file's
    metadata (:data:`CONFIG_KEY`): the fingerprint a resume checks ``run.json`` against."""
    table = pa.Table.from_pandas(df, schema=arrow_schema(), preserve_index=False)
    if config is not None:
        text = json.dumps(json_safe(dict(config)), sort_keys=True)
        kept = dict(table.schema.metadata or {})  # pandas' own record of the dtypes stays
        table = table.replace_schema_metadata({**kept, CONFIG_KEY: text.encode()})
    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.getvalue()


def trials_config(directory: str | Path) -> dict | None:
    """The configuration a run's rows were made with, as ``trials.parquet`` records it
    (None: the file records none, as every store before the fingerprint, or is absent).

    Raises:
        StoreError: the file or its record is unreadable.
    """
    path = Path(directory) / TRIALS_FILE
    try:
        meta = pq.read_schema(pa.BufferReader(read_regular(path, MAX_TRIALS_BYTES))).metadata or {}
    except FileNotFoundError:
        return None
    except StoreError:
        raise
    except Exception as exc:
        raise StoreError(f"{path} is corrupt: {' '.join(str(exc).split())}") from None
    if CONFIG_KEY not in meta:
        return None
    try:
        doc = json.loads(meta[CONFIG_KEY])
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StoreError(f"{path}: its configuration record is corrupt ({exc})") from None
    if not isinstance(doc, dict):
        raise StoreError(f"{path}: its configuration record is not a configuration")
    return doc


def check_unedited(directory: str | Path, meta: Mapping) -> None:
    """Refuse to continue a run whose ``run.json`` configuration is not the one its rows were
    made with (edited by hand since): a resume would mix two configurations in one store.
    Settings that may change between sessions (``comanwalk.config.EXECUTION``) are not
    compared; a store without the fingerprint (written before it) is not checked.

    Raises:
        StoreError: naming the first setting that differs and both values.
    """
    from comanwalk import config as cfgmod

    made = trials_config(directory)
    if made is None:
        return
    try:
        then = cfgmod.comparable(made)
        now = cfgmod.comparable(meta.get("config", {}))
    except ConfigError as exc:
        raise StoreError(f"{Path(directory) / META_FILE}: {exc}") from None
    key = cfgmod.first_difference(then, now)
    if key:
        raise StoreError(
            f"{Path(directory) / META_FILE} was edited after its trials were made: {key} is "
            f"{json.dumps(cfgmod.lookup(now, key))} there but the trials were made with "
            f"{json.dumps(cfgmod.lookup(then, key))}; put it back, or start a new run"
        )


# ----------------------------------------------------------------------------- reading

#: The largest ``run.json`` and ``trials.parquet`` a reader takes [bytes]: a 400-trial store is
#: ~0.1 MB and a million trials ~0.3 GB, so these only stop a name that leads somewhere else
#: (a link to ``/dev/zero`` would otherwise be read until memory runs out).
MAX_META_BYTES = 64 * 2**20
MAX_TRIALS_BYTES = 2**30


def read_regular(path: str | Path, max_bytes: int) -> bytes:
    """The bytes of ``path``, which must be (or link to) a regular file of at most
    ``max_bytes``. It is opened without blocking, so a FIFO of that name is refused at once
    instead of waiting for a writer, and its type and size are checked on the open file.

    Raises:
        FileNotFoundError: no such file.
        StoreError: not a regular file, or larger than ``max_bytes``.
        OSError: it cannot be read.
    """
    path = Path(path)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise StoreError(f"{path} is not a regular file")
        if st.st_size > max_bytes:
            raise StoreError(f"{path} is {st.st_size} bytes, more than a comanwalk store holds "
                             f"({max_bytes})")  # fmt: skip
        chunks, left = [], max_bytes + 1
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 20))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
        data = b"".join(chunks)
        if len(data) > max_bytes:  # grew while it was read
            raise StoreError(f"{path} is larger than a comanwalk store holds ({max_bytes} bytes)")
        return data
    finally:
        os.close(fd)


def read_meta(directory: str | Path) -> dict:
    """``run.json`` of a run directory, checked to be a comanwalk run document."""
    path = Path(directory) / META_FILE
    try:
        meta = json.loads(read_regular(path, MAX_META_BYTES).decode())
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
    try:
        check_schema_version(meta.get("schema_version"))
    except StoreError as exc:
        raise StoreError(f"{path}: {exc}") from None
    return meta


def read_trials(directory: str | Path) -> pd.DataFrame:
    """``trials.parquet`` of a run directory with the store's dtypes and every current
    column (0 rows if absent); the groups of columns an older store lacks are filled
    (:func:`comanwalk.runs.columns.fill_older`). Reads the trials file only: use
    :func:`load_run` to check it against the schema version its ``run.json`` records.

    Raises:
        StoreError: If the file is unreadable, has other columns or inconsistent rows.
    """
    return _read_trials(directory)[0]


def _read_trials(
    directory: str | Path, recorded: int | None = None
) -> tuple[pd.DataFrame, tuple[str, ...]]:
    """:func:`read_trials` and the columns it filled; ``recorded`` is the schema version
    ``run.json`` records (:func:`comanwalk.runs.columns.columns_to_fill`)."""
    path = Path(directory) / TRIALS_FILE
    try:
        # One read of the file: a writer that replaces it meanwhile (every generation) must
        # not give the schema of one version and the rows of the next.
        data = read_regular(path, MAX_TRIALS_BYTES)
    except FileNotFoundError:
        return empty_frame(), ()
    except OSError as exc:
        raise StoreError(f"{path} is unreadable: {' '.join(str(exc).split())}") from None
    try:
        schema = pq.read_schema(pa.BufferReader(data)).remove_metadata()
        df = pd.read_parquet(io.BytesIO(data))
    except Exception as exc:
        raise StoreError(f"{path} is corrupt: {' '.join(str(exc).split())}") from None
    try:
        filled = columns_to_fill(schema.names, recorded)
    except StoreError as exc:
        raise StoreError(f"{path.parent}: {exc}") from None
    expected = pa.schema([f for f in arrow_schema() if f.name not in filled])
    df = conform(fill_older(df, filled))
    if not _same_types(schema, expected):
        raise StoreError(f"{path} has other column types than this version writes")
    _check_rows(df, path)
    return df, filled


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
    for column in (*gait_parameters.names(gait_parameters.BASE), "desired_speed_mps"):
        values = df[column].to_numpy(dtype=float)
        bad_rows = np.flatnonzero(~np.isfinite(values))
        if bad_rows.size:
            i = int(bad_rows[0])
            raise StoreError(
                f"{path}: trial {int(df['trial'].iloc[i])} has a non-finite {column} "
                f"({values[i]!r})"
            )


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
        # The schema version of the rows in the file: the recorded one (None if run.json
        # records none) until this store writes the file in the current schema.
        self._schema_version: int | None = check_schema_version(meta.get("schema_version"))

    # -- construction -------------------------------------------------------------------
    @classmethod
    def create(cls, directory: str | Path, meta: Mapping) -> RunStore:
        """Start a run in ``directory`` (created; it must not exist or be empty).

        ``meta`` gets ``format``/``format_version`` and the current ``schema_version`` and is
        written to ``run.json``; then an empty ``trials.parquet`` is written.
        """
        directory = Path(directory)
        if directory.exists() and not is_empty_dir(directory):
            if being_written(directory):
                raise BusyError(_busy(directory))
            raise StoreError(f"{directory} is not empty")
        meta = {"format": META_FORMAT, "format_version": META_VERSION, **dict(meta)}
        meta["schema_version"] = SCHEMA_VERSION
        directory.mkdir(parents=True, exist_ok=True)
        store = cls(directory, meta, empty_frame())
        store.lock()  # two starts into one new directory: the second stops here …
        if not is_empty_dir(directory):  # … or here, when the first has already finished
            store.unlock()
            raise BusyError(_busy(directory))
        store.cleanup_temp_files()
        atomic_write_json(directory / META_FILE, meta)
        atomic_write_bytes(
            directory / TRIALS_FILE, _parquet_bytes(store._trials, meta.get("config"))
        )
        return store

    @classmethod
    def open(cls, directory: str | Path) -> RunStore:
        """Open an existing run; validates ``run.json`` and ``trials.parquet`` (read-only)."""
        directory = Path(directory)
        if not directory.is_dir():
            raise StoreError(f"{directory} is not a directory")
        meta = read_meta(directory)
        return cls(directory, meta, _read_trials(directory, meta.get("schema_version"))[0])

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
            raise BusyError(_busy(self.directory)) from None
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
        config = (meta if meta is not None else self.meta).get("config")
        atomic_write_bytes(self.directory / TRIALS_FILE, _parquet_bytes(frame, config))
        self._trials = frame
        self._schema_version = SCHEMA_VERSION  # the whole file is now in the current schema
        if meta is not None:
            self.write_meta(meta)

    def write_meta(self, meta: Mapping) -> None:
        """Replace ``run.json`` (``format`` fields kept; ``schema_version`` set to the
        version of the rows in the file, left out while that is unknown)."""
        meta = {**dict(meta), "format": META_FORMAT, "format_version": META_VERSION}
        if self._schema_version is not None:
            meta["schema_version"] = self._schema_version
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


def _busy(directory: Path) -> str:
    return (
        f"{directory} is being written by another comanwalk process (one started into it "
        "at the same time, or still running); wait for it to finish or give another directory"
    )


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
        trials: the trials table, one row per stored trial, with every current column.
        filled: the columns of ``trials`` that the store lacks (written before they existed)
            and that the reader filled (:data:`comanwalk.runs.columns.FILL`): not measured.
    """

    directory: Path
    config: Config
    meta: dict
    trials: pd.DataFrame
    filled: tuple[str, ...] = ()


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
    # one read: a running job may append meanwhile
    trials, filled = _read_trials(run_dir, meta.get("schema_version"))
    try:
        cfg = cfgmod.from_stored(meta["config"])
    except ConfigError as exc:
        raise StoreError(f"{run_dir / META_FILE}: {exc}") from None
    if need_trials and len(trials) == 0:
        raise StoreError(f"{run_dir} has no trials yet")
    return Run(run_dir, cfg, meta, trials, filled)
