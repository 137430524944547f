"""A copy of a run's trials in an Optuna study, to browse them with ``optuna-dashboard``.

The run store (``trials.parquet``, :mod:`comanwalk.runs.store`) stays the one source of
truth; the mirror is a read-only view written beside it. Nothing is optimised by Optuna:
every stored trial becomes one finished Optuna trial (``optuna.trial.create_trial`` +
``Study.add_trial``), never an ask/tell. The choices below are made for what the dashboard
shows (optuna-dashboard 0.21; the README's "The search in optuna-dashboard" has pictures).

What a mirrored trial holds:

* **number**: Optuna numbers a study's trials from 0 in the order they are added, and the
  mirror adds them in comanwalk's order, so the dashboard's trial *n* is comanwalk's trial
  *n* + 1 (comanwalk counts from 1). The user attribute ``comanwalk_trial`` is comanwalk's
  number, the one ``comanwalk simulate --run RUN --trial N`` takes. (A row the mirror cannot
  use, a θ that is not a number, never in a real store, is skipped with a warning and the
  later trials then sit one further down.)
* **params**: θ, the searched gait parameters in ``cfg.gait.parameter_names``' order (step
  size, lateral sway, then any extra searched parameter), named ``θ1_step_size_m``,
  ``θ2_lateral_sway_m``, ``θ3_…`` (:func:`param_names`). The dashboard sorts parameters by
  name wherever it lists them and its contour plot puts the first on x and the second on y:
  with the index in front of the name the step size is on x and the lateral sway on y, as
  in the paper's Figs. 8 and 10. Each has a ``FloatDistribution`` over its box
  (``cfg.gait.bounds``; widened to hold a stored value outside it).
* **value**: the reward (eq. 4) the optimizer was told, for every row (a row that is not
  ``ok`` counts as fallen with V = 0 and has the reward that earned); the study maximizes
  and its one metric is named ``reward``. Every trial is ``COMPLETE``: the dashboard's
  contour plot pairs the parameters of all trials with the values of the complete ones by
  position, so a ``FAIL`` trial among them would draw every later reward at the wrong θ.
* **the outcome** (walk, creep, shuffle, stand, fall, infeasible, failed, timeout:
  :func:`comanwalk.outcome.criteria.outcomes`), three ways. As Optuna's constraint:
  ``constraints = [0]`` for a walk, ``[1]`` for any other outcome, so the dashboard draws
  walking gaits in colour and the others grey ("Infeasible Trial") in its history, slice
  and contour plots and its timeline. The reward already separates the stable gaits (above
  1000) from the falls, so colour and height together tell walk, stable but not walking,
  and fall apart. As the number ``outcome_index``, the outcome's place in
  :data:`~comanwalk.outcome.criteria.OUTCOMES` (0 walk, 1 creep, 2 shuffle, 3 stand, 4 fall,
  5 infeasible, 6 failed, 7 timeout): the dashboard offers numeric user attributes as the
  y axis of its history and slice plots, so every outcome has its own row there. And as the
  text ``outcome``.
* **times**: ``datetime_start`` and ``datetime_complete`` are when the trial ran, as far as
  the store tells (:func:`trial_times`): it records each trial's own wall time
  (``wall_time_s``) and each session's start and workers (``run.json``), not when each
  trial began. The first generation of a session starts at the session's start; each
  generation's trials run on the session's workers in trial order, each taking a free worker
  (on two workers a batch of two runs side by side), and the next generation starts when the
  last of them ends. A trial's duration is therefore its measured wall time exactly; the
  loop's own work between generations (ask, tell, store: ~60 ms) and the pool's start are
  not stored, so the timeline runs slightly ahead of the clock (the §5 run at 0.05 m/s:
  its last trial ends at 44 s of the 48 s run). A store that records no start at all
  (grids and verify runs) is laid out from the moment the mirror first sees it.
* **user attributes** (what the dashboard lists on a trial's page): ``comanwalk_trial``,
  ``outcome_index``, the stored columns of :data:`ATTR_COLUMNS` (``generation``, ``seed``,
  ``status``, ``outcome``, ``fell``, ``fall_reason``, ``speed_mps``, ``reward``,
  ``energy_j``, ``cost_of_transport``, ``foothold_error_m``, ``step_error_m``,
  ``planted_slide_m``, ``swing_contact_fraction``; units in the names, see
  :mod:`comanwalk.runs.columns`), ``error`` when there is one, and ``stable`` (the outcome
  is one of :data:`~comanwalk.outcome.criteria.STABLE_OUTCOMES`). The rest of the row (θ
  and these excepted) is the trial's system attribute ``comanwalk:measures``
  (:data:`MEASURES_ATTR`), a dict, so that the whole row is in the study. NaN and null
  become ``None``.

The study (default name: the run directory's name) carries the run's configuration as
user attributes: a flat summary for the dashboard (speed, seed, budget, servo, parameter
names and boxes, how to read numbers, outcomes and times, …) and the whole resolved
configuration under ``config``; a new study also gets a note (the dashboard's Markdown
note, when optuna-dashboard is installed) saying the same in a few lines. A study that
already exists is reused if it mirrors the same experiment (the same configuration up to
the execution settings, :func:`comanwalk.config.comparable`) in this mirror format
(:data:`FORMAT_VERSION`); any other study of that name is refused.

Idempotent: a trial whose number (the user attribute ``comanwalk_trial``) is already in the
study is skipped, so mirroring a resumed run, or the same run twice, adds each trial once.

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

import datetime as _dt
import math
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from comanwalk.errors import MissingLibraryError, StoreError, UsageError
from comanwalk.runs.listing import instant

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from comanwalk.config import Config

__all__ = [
    "ATTR_COLUMNS",
    "FORMAT_VERSION",
    "MAX_FAILURES",
    "MEASURES_ATTR",
    "METRIC_NAME",
    "TRIAL_ATTR",
    "MirrorWarning",
    "OptunaMirror",
    "check_storage",
    "default_study_name",
    "mirror_run",
    "param_names",
    "study_note",
    "study_summary",
    "trial_times",
]

#: Failed :meth:`OptunaMirror.add` calls in a row after which the mirror disables itself
#: (so that an unreachable database does not slow every generation of a run).
MAX_FAILURES = 3
#: Value of the study attribute ``format``.
FORMAT = "comanwalk-optuna-mirror"
#: The mirror's format: 2 names θ ``θ1_step_size_m``, …, makes every trial ``COMPLETE``
#: with the outcome as its constraint and ``outcome_index``, gives trials their times and
#: ``comanwalk_trial``, and keeps the rest of a row in a system attribute (1 had the store's
#: column names, ``FAIL`` trials, ``trial`` and a ``measures`` user attribute).
FORMAT_VERSION = 2
#: The name of the study's one metric (the dashboard's label of the objective).
METRIC_NAME = "reward"
_MAX_MESSAGE = 240
#: Store columns mirrored as user attributes of their own (every other column of the row,
#: θ excepted, goes into the one system attribute :data:`MEASURES_ATTR`: Optuna writes each
#: attribute with its own statements, ~3 ms each, so a few dozen per trial would slow a
#: run's loop).
ATTR_COLUMNS = (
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
    "step_error_m",
    "planted_slide_m",
    "swing_contact_fraction",
)
#: The system attribute of a trial that holds the rest of its row (a system attribute: the
#: dashboard would print it as one line of a thousand characters, which widens the trial's
#: page far past the screen).
MEASURES_ATTR = "comanwalk:measures"
#: The user attribute that holds comanwalk's trial number (the study's own numbers count
#: from 0: the module docstring).
TRIAL_ATTR = "comanwalk_trial"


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


def param_names(names: Iterable[str]) -> dict[str, str]:
    """The Optuna parameter name of each searched store column, in the configuration's order:
    ``θ1_step_size_m``, ``θ2_lateral_sway_m``, ``θ3_…`` (the index zero-padded when there
    are ten or more), so that sorting by name, as the dashboard does, keeps θ's order."""
    names = list(names)
    width = len(str(len(names)))
    return {name: f"θ{i:0{width}d}_{name}" for i, name in enumerate(names, start=1)}


def _workers(value) -> int:
    """A recorded number of workers: a positive integer, else 1."""
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= 1
    return value if ok else 1


def _sessions(meta: Mapping) -> list[tuple[int, _dt.datetime, int]]:
    """``(trials stored before, start, workers)`` of each session ``run.json`` records, in
    order; a run stored before sessions were recorded gives its start, if any."""
    out = []
    for s in meta.get("sessions") or []:
        if not isinstance(s, Mapping):
            continue
        start, before = instant(s.get("started")), s.get("trials_before")
        if start is not None and isinstance(before, int) and not isinstance(before, bool):
            out.append((before, start, _workers(s.get("workers"))))
    if not out and (start := instant(meta.get("started"))) is not None:
        run = (meta.get("config") or {}).get("run")
        out.append((0, start, _workers(run.get("workers") if isinstance(run, Mapping) else None)))
    return sorted(out, key=lambda x: x[0])


def _seconds(value) -> float:
    """A stored wall time [s] as a duration: 0 when missing, not finite or negative."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return 0.0
    return v if math.isfinite(v) and v > 0 else 0.0


def trial_times(
    rows: Iterable[Mapping], meta: Mapping, *, start: _dt.datetime | None = None
) -> dict[int, tuple[_dt.datetime, _dt.datetime]]:
    """When each trial ran, ``{trial: (start, end)}`` (aware datetimes), from what the store
    records: each row's ``trial``, ``generation`` and ``wall_time_s`` [s], and the sessions
    of ``meta`` (``run.json``: each one's start, trials stored before it, workers).

    The first generation of a session starts at the session's start. A generation's trials
    take, in trial order, the worker that is free first (of the session's workers), each for
    its wall time; the next generation starts when the generation's last trial ends. So a
    trial lasts exactly its measured wall time, and the time the loop spends between
    generations, which the store does not record, is left out (the module docstring). A
    ``meta`` without any start uses ``start`` for one session on one worker; without that
    either, the answer is empty. A row without a generation is a generation of its own.
    """
    sessions = _sessions(meta)
    if not sessions and start is not None:
        sessions = [(0, start if start.tzinfo else start.replace(tzinfo=_dt.UTC), 1)]
    if not sessions:
        return {}
    work: dict[int, dict[int, list[tuple[int, float]]]] = {}
    for r in rows:
        n = int(r["trial"])
        gen = r.get("generation")
        gen = n if gen is None or (isinstance(gen, float) and math.isnan(gen)) else int(gen)
        where = 0
        for i, (before, _, _) in enumerate(sessions):
            if before < n:
                where = i
        work.setdefault(where, {}).setdefault(gen, []).append((n, _seconds(r.get("wall_time_s"))))
    out = {}
    for where, generations in work.items():
        _, clock, workers = sessions[where]
        for gen in sorted(generations):
            trials = sorted(generations[gen])
            free = [clock] * max(1, min(workers, len(trials)))
            for n, wall in trials:
                w = free.index(min(free))
                begin = free[w]
                free[w] = begin + _dt.timedelta(seconds=wall)
                out[n] = (begin, free[w])
            clock = max(free)
    return out


def _optuna_time(t: _dt.datetime) -> _dt.datetime:
    """An aware time as Optuna keeps its own: naive, in this machine's local time."""
    return t.astimezone().replace(tzinfo=None)


def _outcomes(records: list[dict]) -> list[str]:
    """The outcome of each stored row or row dict, by the one outcome reader
    (:func:`comanwalk.outcome.criteria.outcomes`: the stored label, else the rule)."""
    import pandas as pd

    from comanwalk.outcome.criteria import outcomes

    if not records:
        return []
    return [str(o) for o in outcomes(pd.DataFrame.from_records(records))]


def study_summary(cfg: Config, directory: str | Path) -> dict:
    """The study's user attributes: a flat summary of the run's configuration for the
    dashboard, how to read the trials (numbers, parameters, outcomes, times), and the whole
    configuration (``config``)."""
    from comanwalk import __version__
    from comanwalk import config as cfgmod
    from comanwalk.outcome.criteria import OUTCOMES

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
        "params": param_names(gait.parameter_names),
        "value": f"{METRIC_NAME} (eq. 4), maximized; every trial is COMPLETE",
        "trial_numbers": f"Optuna's trial n is comanwalk's trial n + 1 (user attr {TRIAL_ATTR})",
        "feasible": "the gait walks: constraints [0] for outcome walk, [1] for any other",
        "outcome_index": {str(i): name for i, name in enumerate(OUTCOMES)},
        "times": "start of the session + the trials' wall times on its workers, generation "
        "after generation (the loop's time between generations left out)",
        "config": cfgmod.plain(cfgmod.to_dict(cfg)),
    }


def study_note(summary: Mapping) -> str:
    """The study's note for the dashboard (Markdown): the run, and how to read its trials."""
    params = ", ".join(f"`{v}`" for v in summary["params"].values())
    legend = ", ".join(f"{i} {name}" for i, name in summary["outcome_index"].items())
    return (
        f"**comanwalk run** `{summary['run_directory']}`: V_d = "
        f"{summary['desired_speed_mps']:g} m/s, seed {summary['seed']}, "
        f"{summary['trial_budget']} trials, servo {summary['servo']}.\n\n"
        "* **Trial numbers**: this dashboard counts from 0 in the order the trials were "
        "added, comanwalk's order, so its trial *n* is comanwalk's trial *n* + 1 (user "
        f"attribute `{TRIAL_ATTR}`, the number `comanwalk simulate --run RUN --trial N` "
        "takes).\n"
        f"* **Objective** `{METRIC_NAME}`: eq. (4), maximized; above 1000 the robot did not "
        "fall.\n"
        f"* **Parameters** {params} [m], step size first: the contour plot's x and y.\n"
        "* **Feasible** means the gait walks; grey (*Infeasible*) trials creep, shuffle, "
        "stand, fall, were infeasible plans, failed or timed out. The user attribute "
        f"`outcome_index` ({legend}) can be the y axis of the history and slice plots.\n"
        "* **Times**: each trial lasts its measured wall time; the store does not record "
        "when each began, so they are laid out from the session's start on its workers, "
        "generation after generation.\n"
    )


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
        self._params = param_names(self._names)
        self._bounds = {
            n: (float(lo), float(hi))
            for n, (lo, hi) in zip(self._names, cfg.gait.bounds, strict=True)
        }
        self._summary = study_summary(cfg, directory)
        self._study = None
        self._known: set[int] = set()
        self._stale = True  # read the trial numbers in the study before the next write
        self._pending: dict[int, dict] = {}
        self._seen: dict[int, dict] = {}  # trial → what trial_times needs, of every row given
        self._first_seen: _dt.datetime | None = None  # the layout's start without run.json's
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
        if attrs.get("format") == FORMAT and attrs.get("format_version") != FORMAT_VERSION:
            raise UsageError(
                f"{where} was mirrored in format {attrs.get('format_version')} by another "
                f"comanwalk (this one writes format {FORMAT_VERSION}): mirror into another "
                "study (export RUN_DIR --optuna-storage URL --study-name NAME) or another storage"
            )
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
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            study.set_metric_names([METRIC_NAME])
        try:  # the dashboard's note: only where the dashboard is installed
            from optuna_dashboard import save_note
        except ImportError:
            return
        save_note(study, study_note(self._summary))

    @staticmethod
    def _numbers_in(study) -> set[int]:
        out = set()
        for t in study.get_trials(deepcopy=False):
            number = t.user_attrs.get(TRIAL_ATTR)
            if isinstance(number, int) and not isinstance(number, bool):
                out.add(number)
        return out

    def _frozen(self, row: Mapping, outcome: str, when):
        """The Optuna trial of one stored row, its outcome (:func:`_outcomes`) and times
        (``(start, end)`` from :func:`trial_times`, or None: Optuna's own, now).

        Raises:
            ValueError: a θ or reward that is not a finite number (or a value Optuna
                refuses).
        """
        import optuna
        from optuna.distributions import FloatDistribution

        from comanwalk.outcome.criteria import OUTCOMES, STABLE_OUTCOMES

        params, dists = {}, {}
        for name in self._names:
            v = _plain(row[name])
            if not isinstance(v, int | float) or isinstance(v, bool):
                raise ValueError(f"{name} is {row[name]!r}, not a finite number")
            lo, hi = self._bounds[name]
            params[self._params[name]] = float(v)
            dists[self._params[name]] = FloatDistribution(min(lo, float(v)), max(hi, float(v)))
        reward = _plain(row["reward"])
        if not isinstance(reward, int | float) or isinstance(reward, bool):
            raise ValueError(f"reward is {row['reward']!r}, not a finite number")
        attrs = {TRIAL_ATTR: int(row["trial"]), "outcome_index": OUTCOMES.index(outcome)}
        attrs.update({k: _plain(row[k]) for k in ATTR_COLUMNS if k in row})
        attrs["outcome"] = outcome
        if row.get("error"):
            attrs["error"] = _plain(row["error"])
        attrs["stable"] = outcome in STABLE_OUTCOMES
        measures = {
            k: _plain(v)
            for k, v in row.items()
            if k not in self._names and k not in attrs and k != "trial"
        }
        trial = optuna.trial.create_trial(
            state=optuna.trial.TrialState.COMPLETE,
            value=float(reward),
            params=params,
            distributions=dists,
            user_attrs=attrs,
            # The list form of the system attribute: optuna-dashboard 0.21 reads only that
            # one, Optuna 5 reads it as the constraint "0" (its create_trial(constraints=)
            # writes named keys, which the dashboard does not see).
            system_attrs={
                "constraints": [0.0 if outcome == "walk" else 1.0],
                MEASURES_ATTR: measures,
            },
        )
        if when is not None:
            trial.datetime_start, trial.datetime_complete = (_optuna_time(t) for t in when)
        return trial

    def _times(self, records: list[dict]) -> dict:
        """:func:`trial_times` of every row given so far (a generation's rows start where
        the earlier generations of their session ended), with ``run.json`` as it is now."""
        from comanwalk.runs.store import read_meta

        for r in records:
            self._seen[int(r["trial"])] = {
                "trial": int(r["trial"]),
                "generation": r.get("generation"),
                "wall_time_s": r.get("wall_time_s"),
            }
        if self._first_seen is None:
            self._first_seen = _dt.datetime.now(_dt.UTC)
        try:
            meta = read_meta(self.directory)
        except Exception:  # noqa: BLE001 - no readable run.json: no recorded start
            meta = {}
        return trial_times(self._seen.values(), meta, start=self._first_seen)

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
        times = self._times(records)
        numbers = sorted(todo)
        labels = dict(zip(numbers, _outcomes([todo[n] for n in numbers]), strict=True))
        added = 0
        try:
            if self._stale:
                self._known = self._numbers_in(self._study)
                self._stale = False
            for number in numbers:
                if number in self._known:
                    continue
                try:
                    frozen = self._frozen(todo[number], labels[number], times.get(number))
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
