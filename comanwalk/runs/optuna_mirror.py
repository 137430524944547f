"""A copy of a run's trials in an Optuna study, to browse them with ``optuna-dashboard``.

The run store (``trials.parquet``, :mod:`comanwalk.runs.store`) stays the one source of
truth; the mirror is a read-only view written beside it. Nothing is optimised by Optuna:
every stored trial becomes one finished Optuna trial (``optuna.trial.create_trial`` +
``Study.add_trial``), never an ask/tell.

What a mirrored trial holds:

* **params**: θ, the searched gait parameters (``cfg.gait.parameter_names``: step size and
  lateral sway [m], then any extra searched parameter), each with a ``FloatDistribution``
  over its box (``cfg.gait.bounds``; widened to hold a stored value outside it).
* **value**: the reward (eq. 4) the optimizer was told; the study maximizes.
* **state**: ``COMPLETE`` for a row with status ``ok`` (it may have fallen: falling is a
  measured outcome with a reward); ``FAIL`` for ``infeasible``, ``failed`` and ``timeout``
  rows (:data:`comanwalk.outcome.result.STATUSES`), which keep their params and user
  attributes but no value (their reward is the attribute ``reward``).
* **user attributes**: the stored columns of :data:`ATTR_COLUMNS` (``trial``,
  ``generation``, ``seed``, ``status``, ``outcome``, ``fell``, ``fall_reason``,
  ``speed_mps``, ``reward``, ``energy_j``, ``cost_of_transport``, ``foothold_error_m``;
  units in the names, see :mod:`comanwalk.runs.columns`), ``error`` when there is one,
  ``stable`` (:func:`comanwalk.outcome.criteria.is_stable`), and ``measures``: a dict of
  every other column of the row (θ excepted), so that the whole row is there. NaN and null
  become ``None``.

The study (default name: the run directory's name) carries the run's configuration as
user attributes: a flat summary for the dashboard (speed, seed, budget, servo, parameter
names and boxes, …) and the whole resolved configuration under ``config``. A study that
already exists is reused if it mirrors the same experiment (the same configuration up to
the execution settings, :func:`comanwalk.config.comparable`); any other study of that name
is refused.

Idempotent: a trial whose number (the user attribute ``trial``) is already in the study is
skipped, so mirroring a resumed run, or the same run twice, adds each trial once.

Failures. Bad requests raise at construction: an ``optuna`` (or database driver) that is not
installed → :class:`~comanwalk.errors.MissingLibraryError`; a storage URL that is not a
database URL, an in-memory database, an unusable study name, a study of that name that
mirrors another experiment → :class:`~comanwalk.errors.UsageError`. Everything the storage
itself does wrong (a file that cannot be opened, a locked or unreachable database, a schema
of another Optuna version) never raises: it is recorded in :attr:`OptunaMirror.warnings`
and issued as a :class:`MirrorWarning`. A mirror whose storage could not be opened is
disabled (:attr:`OptunaMirror.enabled` is false; :meth:`~OptunaMirror.add` does nothing); a
failed :meth:`~OptunaMirror.add` keeps the rows it could not write and retries them on the
next call, and after :data:`MAX_FAILURES` failed calls in a row the mirror disables itself.
A run is mirrored again, completing whatever is missing, with :func:`mirror_run`
(``comanwalk export RUN_DIR --optuna-storage URL``).

Optuna is imported only when a mirror is made: importing this module is cheap.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from comanwalk.errors import MissingLibraryError, StoreError, UsageError

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from comanwalk.config import Config

__all__ = [
    "ATTR_COLUMNS",
    "MAX_FAILURES",
    "MirrorWarning",
    "OptunaMirror",
    "check_storage",
    "default_study_name",
    "mirror_run",
    "study_summary",
]

#: Failed :meth:`OptunaMirror.add` calls in a row after which the mirror disables itself
#: (so that an unreachable database does not slow every generation of a run).
MAX_FAILURES = 3
#: Value of the study attribute ``format``.
FORMAT = "comanwalk-optuna-mirror"
FORMAT_VERSION = 1
_MAX_MESSAGE = 240
#: Store columns mirrored as user attributes of their own (every other column of the row,
#: θ excepted, goes into the one attribute ``measures``: Optuna writes each attribute with
#: its own statements, ~3 ms each, so a few dozen per trial would slow a run's loop).
ATTR_COLUMNS = (
    "trial",
    "generation",
    "seed",
    "status",
    "outcome",
    "fell",
    "fall_reason",
    "speed_mps",
    "reward",
    "energy_j",
    "cost_of_transport",
    "foothold_error_m",
)


class MirrorWarning(UserWarning):
    """The Optuna mirror could not write (the run store is not affected)."""


def default_study_name(directory: str | Path) -> str:
    """The study name of a run directory: its name (``results/v0.05-seed1`` →
    ``v0.05-seed1``)."""
    path = Path(directory)
    return path.name or path.resolve().name


def _import_optuna():
    try:
        import optuna
    except ImportError as exc:
        raise MissingLibraryError(
            f"the Optuna mirror needs optuna (pip install optuna optuna-dashboard): {exc}"
        ) from None
    return optuna


#: SQLite waits at most this long for a lock another connection holds [s] (sqlite3's own
#: default is 5 s, and Optuna retries: a database locked by another program stalled a run's
#: loop for ~50 s per generation); after it the write fails, is warned about at once and is
#: retried with the next generation's rows.
SQLITE_LOCK_TIMEOUT_S = 1.0
#: Attempts at opening a storage whose first use races another process's (two runs creating
#: the same new SQLite file at once: "UNIQUE constraint failed: alembic_version").
OPEN_ATTEMPTS = 4


def masked(url) -> str:
    """``url`` as text with the password of its user-info part (``user:password@``) hidden,
    whether or not the URL parses: every message that names a storage URL shows this."""
    text = str(url)
    at = text.rfind("@")
    if at < 0:
        return text
    start = text.rfind("/", 0, at) + 1  # the user-info begins after the last / before the @
    userinfo = text[start:at]
    if ":" not in userinfo:
        return text
    return text[:start] + userinfo.split(":", 1)[0] + ":***" + text[at:]


def _shown(url: str) -> str:
    """``url`` with any password hidden (for messages)."""
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 - only for display
        return masked(url)


def check_storage(storage_url) -> None:
    """Refuse, before anything is touched, a mirror that cannot run: Optuna missing, or what
    cannot be a persistent Optuna RDB storage (``learn`` checks this before it starts).

    Raises:
        UsageError: not a database URL, an unknown database, an in-memory SQLite database.
        MissingLibraryError: Optuna or the database's Python driver is not installed.
    """
    _import_optuna()
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    example = "e.g. sqlite:///optuna.db"
    if not isinstance(storage_url, str) or not storage_url.strip():
        raise UsageError(
            f"storage_url must be a database URL ({example}), got {masked(storage_url)!r}"
        )
    try:
        url = make_url(storage_url)
        port = url.port  # a port that is not a number fails here or in make_url
    except (ArgumentError, ValueError, TypeError) as exc:
        why = " ".join(str(exc).split()) if not isinstance(exc, ArgumentError) else ""
        why = masked(why).replace(storage_url, masked(storage_url)) if why else ""
        raise UsageError(
            f"storage_url must be a database URL ({example}), got {masked(storage_url)!r}"
            + (f" ({why})" if why else "")
        ) from None
    del port
    try:
        dialect = url.get_dialect()
    except NoSuchModuleError:
        raise UsageError(
            f"storage_url names an unknown database {url.drivername!r} ({example})"
        ) from None
    if url.get_backend_name() == "sqlite" and url.database in (None, "", ":memory:"):
        raise UsageError(
            f"storage_url {_shown(storage_url)!r} is an in-memory database, lost at exit: give "
            "a file, sqlite:///FILE.db"
        )
    if url.get_backend_name() == "sqlite":  # the mirror writes: say so before Optuna fails
        import os

        db = Path(url.database)
        where = db if db.exists() else db.parent
        if where.exists() and not os.access(where, os.W_OK):
            raise UsageError(
                f"storage_url {_shown(storage_url)!r}: {where} is read-only, and the mirror "
                "writes every trial to it"
            )
    try:
        dialect.import_dbapi()
    except ImportError as exc:
        raise MissingLibraryError(
            f"storage_url needs the {url.drivername} driver, which is not installed ({exc})"
        ) from None


def _open_storage(optuna, storage_url: str, engine_kwargs: Mapping | None):
    """Optuna's RDB storage of ``storage_url``: SQLite with a short lock wait
    (:data:`SQLITE_LOCK_TIMEOUT_S`, unless ``engine_kwargs`` sets its own), and a first use
    that loses a race with another process's (both creating the schema of a new file) tried
    again, up to :data:`OPEN_ATTEMPTS` times."""
    import time

    kwargs = dict(engine_kwargs or {})
    if storage_url.startswith("sqlite"):
        connect = dict(kwargs.get("connect_args") or {})
        connect.setdefault("timeout", SQLITE_LOCK_TIMEOUT_S)
        kwargs["connect_args"] = connect
    for attempt in range(OPEN_ATTEMPTS):
        try:
            return optuna.storages.RDBStorage(storage_url, engine_kwargs=kwargs)
        except Exception as exc:  # noqa: BLE001 - retried only when it is the schema race
            text = _one_line(exc)
            race = "alembic_version" in text or "already exists" in text
            if not race or attempt == OPEN_ATTEMPTS - 1:
                raise
            time.sleep(0.2 * (attempt + 1))
    raise AssertionError("unreachable")  # pragma: no cover


def _one_line(exc: BaseException) -> str:
    """An exception as one short line, ending with its root cause (Optuna wraps the
    database's own error, e.g. ``database is locked``, in a generic one)."""

    def text(e: BaseException) -> str:
        first = str(e).split("\n")[0]
        return f"{type(e).__name__}: {' '.join(first.split())}".rstrip(": ")

    root, seen = exc, {id(exc)}
    while (nxt := root.__cause__ or root.__context__) is not None and id(nxt) not in seen:
        root = nxt
        seen.add(id(root))
    line = text(root)
    if type(root).__name__ != type(exc).__name__:
        line += f" (raised as {type(exc).__name__})"
    return line if len(line) <= _MAX_MESSAGE else line[: _MAX_MESSAGE - 1] + "…"


def _plain(value):
    """A cell as a JSON value Optuna can store: numpy scalars unwrapped, NaN/NA → None."""
    import numpy as np
    import pandas as pd

    if value is None or value is pd.NA:
        return None
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, bool | int | float | str):
        return value
    return str(value)


def study_summary(cfg: Config, directory: str | Path) -> dict:
    """The study's user attributes: a flat summary of the run's configuration for the
    dashboard, and the whole configuration (``config``)."""
    from comanwalk import __version__
    from comanwalk import config as cfgmod

    gait = cfg.gait
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "comanwalk_version": __version__,
        "run_directory": str(Path(directory).resolve()),
        "desired_speed_mps": float(cfg.run.speed_mps),
        "seed": int(cfg.run.seed),
        "trial_budget": int(cfg.run.trials),
        "batch": int(cfg.run.batch),
        "servo": cfg.sim.actuators.servo,
        "timestep_s": float(cfg.sim.timestep_s),
        "parameters": list(gait.parameter_names),
        "bounds": {
            n: [float(lo), float(hi)]
            for n, (lo, hi) in zip(gait.parameter_names, gait.bounds, strict=True)
        },
        "value": "reward (eq. 4), maximized",
        "failed_trials": "status infeasible, failed or timeout (reward in user attr 'reward')",
        "config": cfgmod.plain(cfgmod.to_dict(cfg)),
    }


class OptunaMirror:
    """An Optuna study in an RDB storage that receives a run's stored trial rows.

    Args:
        storage_url: an SQLAlchemy database URL, e.g. ``sqlite:///optuna.db`` (a file,
            created if missing) or ``postgresql://user@host/db``.
        cfg: the run's configuration (θ's names and boxes, the study's attributes).
        directory: the run directory (the default study name, an attribute).
        study_name: the study; default :func:`default_study_name` of ``directory``.
        engine_kwargs: passed to SQLAlchemy's ``create_engine`` through Optuna's
            ``RDBStorage`` (e.g. ``{"connect_args": {"timeout": 1.0}}``: how long [s] SQLite
            waits for a lock).
        emit_warnings: issue a :class:`MirrorWarning` for each problem (it is recorded in
            :attr:`warnings` either way).

    Attributes:
        study_name: the study's name. storage_url: the URL as given.
        enabled: false when the storage could not be opened, or after :data:`MAX_FAILURES`
            failed :meth:`add` calls in a row; a disabled mirror writes nothing.
        warnings: every problem met, one line each, oldest first.

    Raises:
        MissingLibraryError: optuna, or the database's driver, is not installed.
        UsageError: a malformed or in-memory storage URL, an empty study name, a study of
            that name that mirrors another experiment or does not maximize.
    """

    def __init__(
        self,
        storage_url: str,
        cfg: Config,
        directory: Path,
        study_name: str | None = None,
        *,
        engine_kwargs: Mapping | None = None,
        emit_warnings=True,
    ):
        check_storage(storage_url)
        optuna = _import_optuna()
        name = default_study_name(directory) if study_name is None else study_name
        if not isinstance(name, str) or not name.strip():
            raise UsageError(f"study_name must be a non-empty name, got {name!r}")
        self.storage_url = storage_url
        self.study_name = name
        self.directory = Path(directory)
        self.enabled = False
        self.warnings: list[str] = []
        self._emit = emit_warnings
        self._names = tuple(cfg.gait.parameter_names)
        self._bounds = {
            n: (float(lo), float(hi))
            for n, (lo, hi) in zip(self._names, cfg.gait.bounds, strict=True)
        }
        self._summary = study_summary(cfg, directory)
        self._study = None
        self._known: set[int] = set()
        self._stale = True  # read the trial numbers in the study before the next write
        self._pending: dict[int, dict] = {}
        self._failures = 0
        self._open_error: str | None = None
        self._last_error: str | None = None
        verbosity = optuna.logging.get_verbosity()
        optuna.logging.set_verbosity(optuna.logging.WARNING)  # no "A new study created" line
        try:
            storage = _open_storage(optuna, storage_url, engine_kwargs)
            try:  # an existing study is opened by reading only
                study = optuna.load_study(study_name=name, storage=storage)
            except KeyError:
                study = optuna.create_study(
                    storage=storage, study_name=name, direction="maximize", load_if_exists=True
                )
            self._adopt(optuna, study)
            self._known = self._numbers_in(study)
            self._stale = False
        except UsageError:
            raise
        except Exception as exc:  # noqa: BLE001 - the storage's own failure: warn, disable
            why = _one_line(exc)
            if "Record does not exist" in why:  # Optuna's words for a write it could not make
                why = f"the study could not be created: is the database read-only? ({why})"
            self._open_error = f"cannot open study {name!r} in {_shown(storage_url)} ({why})"
            self._warn(f"Optuna mirror disabled: {self._open_error}; the run store is unaffected")
            return
        finally:
            optuna.logging.set_verbosity(verbosity)
        self._study = study
        self.enabled = True

    # ------------------------------------------------------------------------- internals

    def emit_to(self, tell) -> None:
        """From now on hand every warning to ``tell(message)`` as it happens (besides
        :attr:`warnings`)."""
        self._emit = tell

    @property
    def open_error(self) -> str | None:
        """Why the study could not be opened (None if it was)."""
        return self._open_error

    def _warn(self, message: str) -> None:
        self.warnings.append(message)
        if callable(self._emit):  # told as it happens (learn prints it at once)
            self._emit(message)
        elif self._emit:
            warnings.warn(message, MirrorWarning, stacklevel=3)

    def _adopt(self, optuna, study) -> None:
        """Check an existing study mirrors this experiment; give a new one its attributes.

        Raises:
            UsageError: the study mirrors another experiment, holds trials not made by
                comanwalk, or does not maximize a single value.
        """
        from comanwalk import config as cfgmod
        from comanwalk.errors import ConfigError

        where = f"study {self.study_name!r} in {_shown(self.storage_url)}"
        if study.directions != [optuna.study.StudyDirection.MAXIMIZE]:
            raise UsageError(
                f"{where} does not maximize one value: mirror into another study (export "
                "RUN_DIR --optuna-storage URL --study-name NAME) or another storage"
            )
        attrs = study.user_attrs
        if attrs.get("format") == FORMAT:
            mine = cfgmod.comparable(self._summary["config"])
            try:
                theirs = cfgmod.comparable(attrs.get("config") or {})
            except ConfigError:
                theirs = None
            diff = "config" if theirs is None else cfgmod.first_difference(theirs, mine)
            if diff is not None:
                raise UsageError(
                    f"{where} mirrors another experiment (run {attrs.get('run_directory')}; "
                    f"{diff} differs): mirror into another study (export RUN_DIR "
                    "--optuna-storage URL --study-name NAME) or another storage"
                )
            return
        if study.get_trials(deepcopy=False):
            raise UsageError(
                f"{where} already holds trials not mirrored by comanwalk: mirror into another "
                "study (export RUN_DIR --optuna-storage URL --study-name NAME) or another storage"
            )
        for key, value in self._summary.items():
            study.set_user_attr(key, value)

    @staticmethod
    def _numbers_in(study) -> set[int]:
        out = set()
        for t in study.get_trials(deepcopy=False):
            number = t.user_attrs.get("trial")
            if isinstance(number, int) and not isinstance(number, bool):
                out.add(number)
        return out

    def _frozen(self, row: Mapping):
        """The Optuna trial of one stored row.

        Raises:
            ValueError: a θ that is not a finite number (or a value Optuna refuses).
        """
        import optuna
        from optuna.distributions import FloatDistribution

        from comanwalk.outcome.criteria import is_stable, read_outcome

        params, dists = {}, {}
        for name in self._names:
            v = _plain(row[name])
            if not isinstance(v, int | float) or isinstance(v, bool):
                raise ValueError(f"{name} is {row[name]!r}, not a finite number")
            lo, hi = self._bounds[name]
            params[name] = float(v)
            dists[name] = FloatDistribution(min(lo, float(v)), max(hi, float(v)))
        attrs = {k: _plain(row[k]) for k in ATTR_COLUMNS if k in row}
        attrs["outcome"] = read_outcome(row)  # stored, or derived for a row not yet labelled
        if row.get("error"):
            attrs["error"] = _plain(row["error"])
        attrs["stable"] = bool(is_stable(row))
        attrs["measures"] = {
            k: _plain(v) for k, v in row.items() if k not in params and k not in attrs
        }
        reward = _plain(row["reward"])
        ok = row["status"] == "ok" and isinstance(reward, int | float)
        state = optuna.trial.TrialState.COMPLETE if ok else optuna.trial.TrialState.FAIL
        return optuna.trial.create_trial(
            state=state,
            value=float(reward) if ok else None,
            params=params,
            distributions=dists,
            user_attrs=attrs,
        )

    def _records(self, rows) -> list[dict]:
        """Stored rows as dicts (from a table or an iterable of mappings).

        Raises:
            UsageError: a row without a column the mirror needs.
        """
        import pandas as pd

        if isinstance(rows, pd.DataFrame):
            records = rows.to_dict("records")
        else:
            records = [dict(r) for r in rows]
        need = ("trial", "status", "reward", *self._names)
        for r in records:
            missing = [c for c in need if c not in r]
            if missing:
                raise UsageError(f"a trial row has no column {missing[0]} (rows: the store's)")
        return records

    # ---------------------------------------------------------------------------- the API

    @property
    def n_pending(self) -> int:
        """Rows a storage failure kept out of the study (retried on the next :meth:`add`)."""
        return len(self._pending)

    @property
    def n_mirrored(self) -> int:
        """Trial numbers known to be in the study (after the last successful read or write)."""
        return len(self._known)

    def add(self, rows: pd.DataFrame | Iterable[Mapping]) -> int:
        """Mirror stored trial rows (a ``trials.parquet`` table or some of its rows, or the
        row dicts a generation stores); return how many Optuna trials were added.

        A trial number already in the study is skipped. Rows that a storage failure kept
        out are retried on the next call. Never raises for an Optuna or storage failure:
        it warns (:attr:`warnings`) and returns what was added before it.

        Raises:
            UsageError: a row without the column ``trial``, ``status``, ``reward`` or a θ
                column (not a store row).
        """
        records = self._records(rows)
        if not self.enabled:
            return 0
        todo = dict(self._pending)
        for r in records:
            todo.setdefault(int(r["trial"]), r)
        added = 0
        try:
            if self._stale:
                self._known = self._numbers_in(self._study)
                self._stale = False
            for number in sorted(todo):
                if number in self._known:
                    continue
                try:
                    frozen = self._frozen(todo[number])
                except (ValueError, TypeError) as exc:  # one unusable row: skip it, go on
                    self._warn(f"Optuna mirror: trial {number} skipped ({exc})")
                    self._known.add(number)  # never retried: the row will not change
                    continue
                self._study.add_trial(frozen)
                self._known.add(number)
                added += 1
        except Exception as exc:  # noqa: BLE001 - the storage's own failure: warn, carry on
            self._stale = True  # a write may have landed before the error: read back first
            self._pending = {n: r for n, r in todo.items() if n not in self._known}
            self._failures += 1
            self._last_error = _one_line(exc)
            self._warn(
                f"Optuna mirror: {len(self._pending)} trial(s) not written to study "
                f"{self.study_name!r} in {_shown(self.storage_url)} ({self._last_error}); "
                "they are retried on the next add; the run store is unaffected"
            )
            if self._failures >= MAX_FAILURES:
                self.enabled = False
                self._warn(
                    f"Optuna mirror disabled after {self._failures} failed writes in a row; "
                    "mirror the run later with: comanwalk export RUN_DIR --optuna-storage URL"
                )
            return added
        self._pending = {}
        self._failures = 0
        return added


def mirror_run(
    run_dir: str | Path,
    storage_url: str,
    study_name: str | None = None,
    *,
    engine_kwargs: Mapping | None = None,
    progress=None,
) -> tuple[str, int]:
    """Mirror a stored run (finished, or as far as it is stored) into an Optuna study:
    ``(study name, trials added)``. Trials already in the study are skipped, so this also
    completes a mirror that a run's ``learn`` left incomplete.

    Unlike :meth:`OptunaMirror.add`, a storage failure raises here: mirroring is all this
    function does. ``engine_kwargs``: as :class:`OptunaMirror`. ``progress(what)`` is told
    once the study is open, before its trials are written (a storage that cannot be opened
    is an error before any progress).

    Raises:
        StoreError: no such run, a corrupt store, or the storage failed (the message says
            how).
        UsageError, MissingLibraryError: as :class:`OptunaMirror`.
    """
    from comanwalk.runs.store import load_run

    run = load_run(run_dir)
    mirror = OptunaMirror(
        storage_url,
        run.config,
        run.directory,
        study_name,
        engine_kwargs=engine_kwargs,
        emit_warnings=False,
    )
    if mirror._open_error is not None:
        raise StoreError(f"Optuna mirror: {mirror._open_error}")
    if progress is not None:
        progress(f"mirroring {len(run.trials)} trial(s) into Optuna study {mirror.study_name!r}")
    added = mirror.add(run.trials)
    if mirror.n_pending:
        raise StoreError(
            f"Optuna mirror: {mirror.n_pending} trial(s) not written to study "
            f"{mirror.study_name!r} in {_shown(storage_url)} ({mirror._last_error}); run it "
            f"again to complete the study ({added} written now; trials already there are skipped)"
        )
    return mirror.study_name, added


class MirrorThread:
    """An :class:`OptunaMirror` fed from a helper thread, so that the run's loop never waits
    for the database: :meth:`submit` hands a generation's rows over and returns at once, the
    thread writes them (a locked database costs the thread its lock timeouts and Optuna's
    retries, ~10 s per generation, not the search), and :meth:`close` waits for what is
    queued up to ``timeout_s`` and names how many trials it left unmirrored."""

    def __init__(self, mirror: OptunaMirror):
        import queue
        import threading

        self.mirror = mirror
        self._queue: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._work, name="optuna-mirror", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while True:
            rows = self._queue.get()
            try:
                if rows is None:
                    return
                self.mirror.add(rows)
            except Exception as exc:  # noqa: BLE001 - a row the mirror refuses: warn, go on
                self.mirror._warn(f"Optuna mirror: {_one_line(exc)}")
            finally:
                self._queue.task_done()

    def submit(self, rows) -> None:
        """Queue stored rows for the study (a list of row dicts or a table); returns at once."""
        self._queue.put(list(rows.to_dict("records")) if hasattr(rows, "to_dict") else list(rows))

    def close(self, timeout_s: float = 60.0) -> None:
        """Wait up to ``timeout_s`` [s] for the queued rows, then stop the thread; rows still
        queued or pending are named in a warning with the command that mirrors them later."""
        self._queue.put(None)
        self._thread.join(timeout_s)
        left = self._queue.qsize() + self.mirror.n_pending
        if self._thread.is_alive() or self.mirror.n_pending:
            self.mirror._warn(
                f"Optuna mirror: {left} stored trial(s) are not in the study yet; mirror them "
                "with: comanwalk export RUN_DIR --optuna-storage URL"
            )
