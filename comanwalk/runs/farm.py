"""The trial farm: runs a generation of trials in worker processes and always returns one
record per trial (docs/design.md "Seams").

Backends
--------
``loky``
    A private :class:`joblib.externals.loky.ProcessPoolExecutor` (joblib's process backend)
    with ``workers`` processes, created once per :class:`Farm` and reused across generations:
    each worker keeps its one PyBullet DIRECT client (:func:`comanwalk.sim.world.get_world`), which
    rebuilds the world before every trial. The executor is our own instance, not joblib's
    global reusable one, so killing it after a hang touches nothing else.
``dask``
    The futures of a :class:`distributed.Client` connected to a running scheduler
    (``tcp://host:port``). Trials are plain function calls, so a cluster runs exactly the
    trials loky runs.

Why futures and not ``joblib.Parallel``: ``Parallel(timeout=…)`` aborts the whole batch on the
first slow call, and a worker that dies (segfault, ``os._exit``) breaks every call in flight.
Here every trial is its own future with its own deadline:

* at most one trial per worker (per worker *process* on dask) is in flight, so a trial starts
  when it is submitted; its wall-clock deadline runs from the moment ``submit`` returns, so
  a pool that (re)starts and warms its workers inside ``submit`` does not eat into it;
* every loky worker watches its parent (:func:`watch_parent`) and exits when the parent is
  gone: a ``kill -9`` of the run leaves no process behind;
* a trial that raises is caught inside the worker (:func:`execute`) and returned as a
  ``failed`` record with the error text;
* a trial past its deadline becomes a ``timeout`` record; on loky the pool is then killed and
  restarted (a hung C call cannot be interrupted any other way) and the other trials that were
  in flight are submitted again — they are deterministic, so re-running them changes nothing
  but the time spent; on dask the future is cancelled and its worker restarted (best effort);
* a worker process that dies breaks every loky future in flight and it is not known which
  trial killed it: those trials are re-run one at a time on a fresh pool. A trial whose
  worker dies while it runs alone is run alone once more on a fresh pool (the death may have
  come from outside: a ``kill``, the OOM killer), and becomes a ``failed`` record ("worker
  process died …; twice, running alone") only when its worker dies a second time. On dask
  the scheduler itself retries a task whose worker died and reports ``KilledWorker`` after
  ``distributed.scheduler.allowed-failures`` deaths; that becomes a ``failed`` record.

Whatever happens, a ``failed``/``timeout`` record counts as fallen with V = 0 (the reward of
:func:`comanwalk.outcome.reward.reward` for a fall at zero speed), so the run goes on and its trials
never depend on the number of workers or on their timing.

The trial function is injectable (``trial_fn``): any picklable module-level callable with the
signature of :func:`comanwalk.runs.trial.run_trial` (``fn(step_size_m, sway_m, speed_mps, cfg,
seed=seed) -> dict``, and an ``extra=`` keyword for jobs of a search with extra gait
parameters).
"""

from __future__ import annotations

import math
import os
import threading
import time
import uuid
from collections import deque
from collections.abc import Sequence

from comanwalk.config import Config
from comanwalk.errors import FarmError
from comanwalk.runs.jobs import (
    TrialFn,
    TrialJob,
    error_text,
    execute,
    failed_record,
)
from comanwalk.runs.trial import run_trial

__all__ = [
    "BACKENDS",
    "Farm",
    "connect_dask",
]

#: Backends :class:`Farm` knows.
BACKENDS = ("loky", "dask")

#: Environment of loky workers: one BLAS/OpenMP thread each (the arrays are tiny, and more
#: threads than cores only slow a 2-core machine down).
_WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

#: A trial becomes ``failed`` when its worker dies this many times while it runs alone: a
#: single death may come from outside (a kill, the OOM killer) and must not change the run.
_DEATHS_TO_FAIL = 2

#: Longest wait for a fresh loky pool to import comanwalk in every worker [s].
_WARMUP_TIMEOUT_S = 120.0


def _death_text(exc: BaseException) -> str:
    """Short text for a worker that died (loky's message ends with the exit codes)."""
    text = " ".join(str(exc).split())
    marker = "exit codes of the workers are"
    if marker in text:
        return f"worker process died (exit codes {text.split(marker, 1)[1].strip()})"
    return f"worker process died ({type(exc).__name__}: {text})" if text else "worker process died"


_WATCHER: list[int] = []  # the parent pid this worker watches, once started


def watch_parent(parent_pid: int | None = None, interval_s: float = 0.5) -> None:
    """Make this worker process exit when the process that started it dies (a ``kill -9`` of
    ``comanwalk learn`` leaves no worker behind): a daemon thread compares ``os.getppid()``
    with the parent's pid every ``interval_s`` and calls ``os._exit`` once the worker has
    been re-parented. ``parent_pid`` is the pid the pool's creator handed over: reading
    ``os.getppid()`` here instead would watch the adoptive parent (pid 1) forever if the
    creator died while the worker was starting. Idempotent. The compiled step loop releases
    the GIL, so the thread runs during a trial too."""
    if _WATCHER:
        return
    parent = os.getppid() if parent_pid is None else int(parent_pid)
    _WATCHER.append(parent)

    def watch() -> None:
        while True:
            time.sleep(interval_s)
            if os.getppid() != parent:
                os._exit(0)

    threading.Thread(target=watch, name="comanwalk-parent-watch", daemon=True).start()


def _warmup() -> int:
    """Import the trial machinery, create this process's PyBullet client and load the
    compiled step loop (:func:`comanwalk.sim.world.warm_up`)."""
    from comanwalk.sim.world import warm_up

    warm_up()
    return os.getpid()


# ----------------------------------------------------------------------------- backends


class _LokyPool:
    """Our own loky process pool (one per Farm), restartable after a hang or a death."""

    name = "loky"

    def __init__(self, workers: int):
        self.workers = workers
        self._ex = None

    def _executor(self):
        if self._ex is None:
            from joblib.externals import loky

            self._ex = loky.ProcessPoolExecutor(
                max_workers=self.workers,
                env=dict(_WORKER_ENV),
                initializer=watch_parent,
                initargs=(os.getpid(),),
            )
            futs = [self._ex.submit(_warmup) for _ in range(self.workers)]
            loky.wait(futs, timeout=_WARMUP_TIMEOUT_S)
            for f in futs:  # a pool that cannot even import comanwalk is a farm error
                if not f.done():
                    self.reset()
                    raise FarmError(f"loky workers did not start within {_WARMUP_TIMEOUT_S:.0f} s")
                if f.exception() is not None:
                    exc = f.exception()
                    self.reset()
                    raise FarmError(f"loky workers cannot start: {error_text(exc)}")
        return self._ex

    def slots(self) -> int:
        return self.workers

    def submit(self, fn, job, cfg):
        return self._executor().submit(execute, fn, job, cfg)

    @staticmethod
    def wait(handles, timeout):
        from joblib.externals import loky

        done, _ = loky.wait(list(handles), timeout=timeout, return_when=loky.FIRST_COMPLETED)
        return done

    @staticmethod
    def outcome(handle):
        """("ok", record) | ("died", text) | ("error", text) of a finished handle."""
        from concurrent.futures import BrokenExecutor, CancelledError

        try:
            exc = handle.exception(timeout=0)
        except CancelledError:
            return "died", "cancelled by a pool restart"
        if exc is None:
            return "ok", handle.result()
        if isinstance(exc, BrokenExecutor):
            return "died", _death_text(exc)
        return "error", error_text(exc)

    def cancel_hung(self, handles) -> bool:
        """Kill the pool (the only way to stop a hung call); True: the others were lost too."""
        self.reset()
        return True

    def reset(self) -> None:
        if self._ex is not None:
            try:
                self._ex.shutdown(wait=False, kill_workers=True)
            except Exception:  # pragma: no cover - best effort on a broken pool
                pass
            self._ex = None

    def close(self) -> None:
        if self._ex is not None:
            self._ex.shutdown(wait=True, kill_workers=False)
            self._ex = None


class _DaskPool:
    """Futures on a Dask distributed cluster."""

    name = "dask"

    def __init__(self, client, owned: bool):
        self.client = client
        self._owned = owned

    def slots(self) -> int:
        n = len(self.client.nthreads())  # worker processes (one trial at a time each)
        if n == 0:
            try:
                self.client.wait_for_workers(1, timeout=60)
            except Exception as exc:
                raise FarmError(f"the Dask cluster has no workers ({exc})") from None
            n = len(self.client.nthreads())
        return max(n, 1)

    def submit(self, fn, job, cfg):
        key = f"comanwalk-trial-{job.trial}-{uuid.uuid4().hex[:12]}"
        return self.client.submit(execute, fn, job, cfg, key=key)

    @staticmethod
    def wait(handles, timeout):
        # Polling: distributed.wait() needs a default client, and ours is not one.
        end = time.monotonic() + timeout
        while True:
            done = {h for h in handles if h.done()}
            if done or time.monotonic() >= end:
                return done
            time.sleep(0.02)

    @staticmethod
    def outcome(handle):
        if handle.status == "finished":
            return "ok", handle.result()
        if handle.status != "error":
            return "error", f"the Dask future ended with status {handle.status!r}"
        exc = handle.exception()
        if type(exc).__name__ == "KilledWorker":
            return "error", f"worker process died ({' '.join(str(exc).split())})"
        return "error", error_text(exc)

    def cancel_hung(self, handles) -> bool:
        keys = {h.key for h in handles}
        try:
            where = [w for w, ks in self.client.processing().items() if keys & set(ks)]
        except Exception:  # pragma: no cover - best effort
            where = []
        self.client.cancel(list(handles), force=True)
        # Restart only once the scheduler has forgotten the tasks: a worker that leaves while
        # a task is still "processing" there makes the scheduler run it again elsewhere.
        end = time.monotonic() + 10.0
        while time.monotonic() < end and self._known(keys):
            time.sleep(0.05)
        if where:
            try:
                self.client.restart_workers(where, raise_for_error=False)
            except Exception:  # pragma: no cover - best effort (no nanny, …)
                pass
        return False

    def _known(self, keys) -> bool:
        try:
            return bool(self.client.run_on_scheduler(_tasks_known, keys=sorted(keys)))
        except Exception:  # pragma: no cover - best effort
            return False

    def reset(self) -> None:
        pass

    def close(self) -> None:
        if self._owned:
            self.client.close()


def _tasks_known(keys, dask_scheduler=None) -> list:
    """(Runs on the scheduler.) The keys the scheduler still holds a task for."""
    return [k for k in keys if k in dask_scheduler.tasks]


def connect_dask(address: str, timeout_s: float = 5.0):
    """A :class:`distributed.Client` for ``address``; FarmError if it cannot be reached."""
    try:
        import distributed
    except ImportError:
        raise FarmError(
            "backend 'dask' needs the optional dependencies dask and distributed "
            "(pip install 'comanwalk[cluster]')"
        ) from None
    try:
        return distributed.Client(address, timeout=timeout_s, set_as_default=False)
    except Exception as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        raise FarmError(f"cannot reach the Dask scheduler at {address}: {msg}") from None


# ----------------------------------------------------------------------------- the farm


class Farm:
    """Runs batches of trials on a backend; one record per trial, whatever happens.

    Args:
        cfg: the run's configuration (sent to every trial; ``cfg.run`` gives the defaults of
            the execution settings below).
        workers: loky worker processes (default ``cfg.run.workers``); ignored by dask, whose
            cluster has its own workers.
        backend: ``"loky"`` or ``"dask"`` (default ``cfg.run.backend``).
        scheduler: Dask scheduler address (default ``cfg.run.scheduler``).
        trial_timeout_s: wall-clock watchdog per trial [s] (default ``cfg.run.trial_timeout_s``).
        trial_fn: the trial function (picklable; default :func:`comanwalk.runs.trial.run_trial`).
        client: an existing :class:`distributed.Client` to use for dask (not closed by us).

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(
        self,
        cfg: Config,
        *,
        workers: int | None = None,
        backend: str | None = None,
        scheduler: str | None = None,
        trial_timeout_s: float | None = None,
        trial_fn: TrialFn = run_trial,
        client=None,
    ):
        self.cfg = cfg
        self.workers = int(cfg.run.workers if workers is None else workers)
        self.backend = cfg.run.backend if backend is None else backend
        self.trial_timeout_s = float(
            cfg.run.trial_timeout_s if trial_timeout_s is None else trial_timeout_s
        )
        self.trial_fn = trial_fn
        if self.backend not in BACKENDS:
            choices = ", ".join(BACKENDS)
            raise FarmError(f"unknown backend {self.backend!r}; choose one of {choices}")
        if self.workers < 1:
            raise FarmError(f"workers must be >= 1, got {self.workers}")
        if not (math.isfinite(self.trial_timeout_s) and self.trial_timeout_s > 0):
            raise FarmError(f"trial timeout must be > 0 s, got {self.trial_timeout_s}")
        if self.backend == "loky":
            self._pool = _LokyPool(self.workers)
        else:
            if client is None:
                address = cfg.run.scheduler if scheduler is None else scheduler
                if not address:
                    raise FarmError("backend 'dask' needs a scheduler address (run.scheduler)")
                self._pool = _DaskPool(connect_dask(address), owned=True)
            else:
                self._pool = _DaskPool(client, owned=False)

    def __enter__(self) -> Farm:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self._pool.reset()  # interrupted: do not wait for running trials
        self.close()

    def close(self) -> None:
        """Stop the workers (waits for nothing: no trial is in flight between batches)."""
        self._pool.close()

    def run(self, jobs: Sequence[TrialJob]) -> list[dict]:
        """Run ``jobs`` and return their records in the same order (see the module docstring)."""
        jobs = list(jobs)
        results: list[dict | None] = [None] * len(jobs)
        queue: deque[int] = deque(range(len(jobs)))
        solo: deque[int] = deque()  # suspects of a worker death, re-run one at a time
        inflight: dict = {}  # handle -> (job index, submit time)
        deaths: dict[int, int] = {}  # job index -> worker deaths while it ran alone
        pool = self._pool
        timeout = self.trial_timeout_s

        def fail(i: int, status: str, text: str, t_sub: float) -> None:
            results[i] = failed_record(jobs[i], status, text, self.cfg, time.monotonic() - t_sub)

        def submit(i: int) -> None:
            # The clock starts once submit has returned: a (re)started pool starts and warms
            # its workers inside submit, and that time is not the trial's.
            handle = pool.submit(self.trial_fn, jobs[i], self.cfg)
            inflight[handle] = (i, time.monotonic())

        try:
            while queue or solo or inflight:
                if solo:
                    if not inflight:
                        submit(solo.popleft())
                else:
                    slots = pool.slots()
                    while queue and len(inflight) < slots:
                        submit(queue.popleft())
                now = time.monotonic()
                next_deadline = min(t + timeout for _, t in inflight.values())
                done = pool.wait(inflight, timeout=max(0.0, min(next_deadline - now, 1.0)))
                dead: list[tuple[int, float, str]] = []
                for h in done:
                    i, t_sub = inflight.pop(h)
                    kind, value = pool.outcome(h)
                    if kind == "ok":
                        results[i] = value
                    elif kind == "died":
                        dead.append((i, t_sub, value))
                    else:
                        fail(i, "failed", value, t_sub)
                if dead:
                    # The pool is broken: every trial still in flight is lost as well.
                    for i, t_sub in inflight.values():
                        dead.append((i, t_sub, ""))
                    inflight.clear()
                    pool.reset()
                    texts = [v for _, _, v in dead if v]
                    if len(dead) == 1:  # it was alone: it (or something outside) killed it
                        i, t_sub, _ = dead[0]
                        deaths[i] = deaths.get(i, 0) + 1
                        if deaths[i] >= _DEATHS_TO_FAIL:
                            text = texts[0] if texts else "worker process died"
                            fail(i, "failed", f"{text}; twice, running alone", t_sub)
                        else:  # once may be an outside kill: run it again on a fresh pool
                            solo.appendleft(i)
                    else:  # not known which one: re-run each alone
                        solo.extend(sorted(i for i, _, _ in dead))
                    continue
                now = time.monotonic()
                hung = [h for h, (_, t) in inflight.items() if now - t >= timeout]
                if hung:
                    for h in hung:
                        i, t_sub = inflight.pop(h)
                        fail(
                            i,
                            "timeout",
                            f"no result after {timeout:g} s (wall-clock watchdog)",
                            t_sub,
                        )
                    if pool.cancel_hung(hung):  # the others in flight were lost: run them again
                        for i, _ in sorted(inflight.values(), reverse=True):
                            (solo if solo else queue).appendleft(i)
                        inflight.clear()
        except BaseException:
            pool.reset()
            raise
        missing = [jobs[i].trial for i, r in enumerate(results) if r is None]
        if missing:  # pragma: no cover - defensive: the loop fills every slot
            raise FarmError(f"trials without a record: {missing}")
        return results  # type: ignore[return-value]
