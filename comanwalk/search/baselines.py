r"""Baseline optimizers for the gait search, behind RLPF's ask/tell interface (issue 8).

Every method maximizes the same reward (eq. (4), computed by the trial) over the same box Θ of
gait parameters, in generations of ``batch`` points, and never returns a point outside Θ.
:func:`make_optimizer` builds one; each object has

* ``ask(n) -> (n, d)`` points inside the box, then ``tell(thetas, rewards)`` with exactly those
  points (ask and tell alternate, as in ``comanwalk learn``);
* ``n_asked``, ``n_told``, ``generation``, ``last_parents`` and ``last_noise`` (the RLPF
  provenance of the last batch; ``None`` per point for the other methods);
* ``settings``: a plain dict of what the method was run with (stored in ``run.json``).

Methods
-------
================  ========================================================================
``rlpf``          :class:`comanwalk.search.rlpf.RLPF` itself, built as ``comanwalk learn`` builds it
                  (``rlpf`` layer of the configuration); the reference.
``random``        uniform random search over Θ.
``cmaes``         CMA-ES (pycma, ``cma``) on the range-normalized box
                  :math:`u = (\theta - \text{low}) / (\text{high} - \text{low}) \in [0, 1]^d`
                  with pycma's ``BoundTransform``; the start point :math:`x_0` is uniform in
                  the box (drawn from the seed: the box centre would land in the walking region
                  and flatter the method), :math:`\sigma_0 = 0.25`; the population size is
                  pycma's default :math:`4 + \lfloor 3 \ln d \rfloor` rounded up to a multiple of
                  ``batch``, so that a generation never straddles two CMA populations; when a
                  pycma stop criterion fires (e.g. ``tolflatfitness`` on a plateau of falls) it
                  restarts from a new uniform :math:`x_0` with the same settings.
``tpe``           Optuna's TPE sampler (multivariate, constant liar for the points of a
                  generation still running), on :math:`u`; its first ``rlpf.n_init`` trials
                  (Optuna's startup trials) are RLPF's uniform first L, enqueued.
``mapelites``     MAP-Elites (pyribs): a :class:`ribs.archives.GridArchive` of 10 cells a
                  dimension over :math:`u` whose measures are the point itself (so it keeps
                  the best gait of every cell of the box: diversity in parameter space, the
                  kind of result the paper wants from RLPF), filled by ``rlpf.n_init``
                  uniform points, then a
                  :class:`ribs.emitters.GaussianEmitter` (std ``rlpf.noise0`` of each range,
                  RLPF's ε₀; pyribs clips to the box) mutating uniformly chosen elites.
================  ========================================================================

Shared initial design: with the same seed, the first ``rlpf.n_init`` points of ``rlpf``,
``random``, ``tpe`` (enqueued as Optuna's startup trials) and ``mapelites`` are the same uniform
points (one PCG64 stream seeded with the seed, drawn as RLPF draws them), and CMA-ES starts
from the first of them: the four differ only in what they do after the initial design, so a
comparison over seeds is paired (common random numbers).

Determinism: every random stream comes from the seed (same seed → same points for the same
rewards and batch sizes). pycma gets a ``randn`` drawing from our own
:class:`numpy.random.Generator` (so it never seeds or reads the global ``np.random``); the
Optuna sampler gets the seed itself, the pyribs archive and emitters seeds derived from it by
:class:`numpy.random.SeedSequence`.

cma, optuna and ribs are optional (``pip install 'comanwalk[baselines]'``); a method whose
library is missing raises :class:`MissingLibraryError` from :func:`make_optimizer`, and
:func:`missing_library` says so without building anything.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.metadata
import math
import warnings
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from comanwalk.errors import MissingLibraryError
from comanwalk.search.clusters import check_bounds
from comanwalk.search.rlpf import RLPF, RLPFConfig

__all__ = [
    "LIBRARIES",
    "METHODS",
    "MissingLibraryError",
    "Optimizer",
    "library_versions",
    "make_optimizer",
    "missing_library",
    "settings_of",
]

#: Methods in their display order.
METHODS = ("rlpf", "random", "cmaes", "tpe", "mapelites")

#: The optional library (import name, distribution name) each method needs.
LIBRARIES: dict[str, tuple[str, str]] = {
    "cmaes": ("cma", "cma"),
    "tpe": ("optuna", "optuna"),
    "mapelites": ("ribs", "ribs"),
}

#: CMA-ES initial step size in the normalized box [0, 1]^d.
CMA_SIGMA0 = 0.25
#: MAP-Elites archive cells per dimension (cells of 0.1 of each range; clusters.py groups
#: stable gaits at 0.08).
MAPELITES_CELLS = 10

_INSTALL_HINT = "pip install 'comanwalk[baselines]'"


class Optimizer(Protocol):
    """What :func:`make_optimizer` returns (RLPF's ask/tell interface)."""

    n_asked: int
    n_told: int
    generation: int

    def ask(self, n: int) -> np.ndarray: ...

    def tell(self, thetas: np.ndarray, rewards: Any) -> None: ...


def missing_library(method: str) -> str | None:
    """``None`` if ``method`` can run here, else a one-line note saying what is missing."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    if method not in LIBRARIES:
        return None
    module, dist = LIBRARIES[method]
    try:
        importlib.import_module(module)
    except ImportError:
        return f"{method} needs the optional library {dist}, not installed ({_INSTALL_HINT})"
    return None


def _require(method: str):
    note = missing_library(method)
    if note:
        raise MissingLibraryError(note)
    return importlib.import_module(LIBRARIES[method][0])


def library_versions(method: str) -> dict[str, str]:
    """``{distribution: version}`` of the optional library ``method`` uses (empty if none)."""
    if method not in LIBRARIES:
        return {}
    dist = LIBRARIES[method][1]
    try:
        return {dist: importlib.metadata.version(dist)}
    except importlib.metadata.PackageNotFoundError:
        return {}


def _child_seed(seed: int, *key: int) -> int:
    """A 32-bit seed for the stream ``key`` of a run seeded ``seed`` (SeedSequence child)."""
    ss = np.random.SeedSequence(seed, spawn_key=tuple(key))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


# ----------------------------------------------------------------------------- the adapter


class _Baseline:
    """Common ask/tell bookkeeping; subclasses work on the normalized box ``u ∈ [0, 1]^d``.

    A subclass implements ``_ask_unit(n) -> (n, d)`` and ``_tell_unit(u, rewards)``; this class
    maps ``u`` to θ (clipped to the box), enforces ask/tell alternation and the budget, and
    checks that ``tell`` gets the asked points and finite rewards.
    """

    name = "?"

    def __init__(self, bounds, budget: int, seed: int, batch: int):
        self.low, self.high = check_bounds(bounds)
        self.dim = self.low.size
        for key, value, least in (("budget", budget, 1), ("seed", seed, 0), ("batch", batch, 1)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < least:
                raise ValueError(f"{key} must be an integer >= {least}, got {value!r}")
        self.budget, self.seed, self.batch = int(budget), int(seed), int(batch)
        self.n_asked = 0
        self.n_told = 0
        self.generation = 0
        self.last_parents: list[int | None] = []
        self.last_noise: list[float | None] = []
        self._pending_theta: np.ndarray | None = None
        self._pending_u: np.ndarray | None = None

    @property
    def bounds(self) -> np.ndarray:
        return np.stack([self.low, self.high], axis=1)

    @property
    def settings(self) -> dict[str, Any]:
        return {"method": self.name, "seed": self.seed, "batch": self.batch, **self._settings()}

    def _settings(self) -> dict[str, Any]:
        return {}

    def ask(self, n: int) -> np.ndarray:
        """The next ``n`` points, shape ``(n, d)``, inside the box."""
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        if self._pending_theta is not None:
            raise RuntimeError("ask: tell the previous batch before asking again")
        if self.n_asked + n > self.budget:
            raise ValueError(
                f"n: asking {n} more would exceed the budget of {self.budget} "
                f"({self.budget - self.n_asked} left)"
            )
        u = np.clip(np.asarray(self._ask_unit(int(n)), dtype=float).reshape(n, self.dim), 0, 1)
        theta = np.clip(self.low + u * (self.high - self.low), self.low, self.high)
        self._pending_u, self._pending_theta = u, theta
        self.n_asked += int(n)
        self.generation += 1
        self.last_parents = [None] * int(n)
        self.last_noise = [None] * int(n)
        return theta.copy()

    def tell(self, thetas, rewards) -> None:
        """Report the rewards of the points of the last :meth:`ask`, in the asked order."""
        if self._pending_theta is None:
            raise RuntimeError("tell: nothing was asked")
        th = np.asarray(thetas, dtype=float)
        if th.shape != self._pending_theta.shape or not np.array_equal(th, self._pending_theta):
            raise ValueError("thetas: tell takes exactly the points of the last ask, in order")
        r = np.asarray(rewards, dtype=float).reshape(-1)
        if r.shape != (th.shape[0],) or not np.all(np.isfinite(r)):
            raise ValueError(f"rewards: expected {th.shape[0]} finite rewards, got {rewards!r}")
        self._tell_unit(self._pending_u, r)
        self.n_told += th.shape[0]
        self._pending_theta = self._pending_u = None

    # subclasses
    def _ask_unit(self, n: int) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _tell_unit(self, u: np.ndarray, rewards: np.ndarray) -> None:  # pragma: no cover
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<{type(self).__name__} seed={self.seed} told={self.n_told}/{self.budget}>"


class RandomSearch(_Baseline):
    """Uniform random search over the box (PCG64 seeded with the seed)."""

    name = "random"

    def __init__(self, bounds, budget, seed, batch):
        super().__init__(bounds, budget, seed, batch)
        self._rng = np.random.default_rng(self.seed)

    def _ask_unit(self, n):
        return self._rng.random((n, self.dim))

    def _tell_unit(self, u, rewards):
        pass


class CMAES(_Baseline):
    """CMA-ES (pycma) on the normalized box with uniform restarts; see the module docstring."""

    name = "cmaes"

    def __init__(self, bounds, budget, seed, batch, sigma0: float = CMA_SIGMA0):
        super().__init__(bounds, budget, seed, batch)
        self._cma = _require("cmaes")
        if not (math.isfinite(sigma0) and sigma0 > 0):
            raise ValueError(f"sigma0 must be > 0, got {sigma0!r}")
        self.sigma0 = float(sigma0)
        default = 4 + int(3 * math.log(self.dim))
        self.popsize = self.batch * math.ceil(default / self.batch)
        self._rng = np.random.default_rng(self.seed)  # x0 draws and pycma's normal samples
        self.restarts = 0
        self.stops: list[str] = []
        self.starts: list[list[float]] = []  # x0 of every (re)start, in θ units
        self._start()

    def _randn(self, *shape):
        return self._rng.standard_normal(shape)

    def _start(self) -> None:
        x0 = self._rng.random(self.dim)
        self.starts.append((self.low + x0 * (self.high - self.low)).tolist())
        opts = {
            "bounds": [[0.0] * self.dim, [1.0] * self.dim],
            "popsize": self.popsize,
            "randn": self._randn,
            "seed": math.nan,  # pycma: no seeding of the global np.random (randn is ours)
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
        }
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._es = self._cma.CMAEvolutionStrategy(list(x0), self.sigma0, opts)
        self._pop: list[np.ndarray] = []
        self._values: list[float] = []

    def _ask_unit(self, n):
        if len(self._values) == len(self._pop):  # the population is done: a new one
            self._pop = [np.asarray(x, dtype=float) for x in self._es.ask()]
            self._values = []
        start = len(self._values)
        if start + n > len(self._pop):
            raise ValueError(
                f"n: {n} points would straddle two CMA-ES populations of {self.popsize} "
                f"(ask at most batch={self.batch} points at a time)"
            )
        return np.array(self._pop[start : start + n])

    def _tell_unit(self, u, rewards):
        self._values.extend(float(-r) for r in rewards)  # pycma minimizes
        if len(self._values) < len(self._pop):
            return
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._es.tell(self._pop, self._values)
            stop = self._es.stop()
        if stop:
            self.stops.append(",".join(sorted(stop)))
            self.restarts += 1
            self._start()

    def _settings(self):
        return {
            "sigma0": self.sigma0,
            "popsize": self.popsize,
            "x0": "uniform in the box",
            "starts": [list(x) for x in self.starts],
            "restarts": self.restarts,
            "stop_criteria": list(self.stops),
        }


@contextlib.contextmanager
def _quiet_optuna(optuna):
    level = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            yield
    finally:
        optuna.logging.set_verbosity(level)


class TPE(_Baseline):
    """Optuna's TPE sampler on the normalized box; see the module docstring."""

    name = "tpe"

    def __init__(self, bounds, budget, seed, batch, n_startup: int = 10):
        super().__init__(bounds, budget, seed, batch)
        optuna = self._optuna = _require("tpe")
        if isinstance(n_startup, bool) or not isinstance(n_startup, int) or n_startup < 1:
            raise ValueError(f"n_startup must be an integer >= 1, got {n_startup!r}")
        self.n_startup = n_startup
        self._dists = {
            f"u{k}": optuna.distributions.FloatDistribution(0.0, 1.0) for k in range(self.dim)
        }
        with _quiet_optuna(optuna):
            sampler = optuna.samplers.TPESampler(
                seed=self.seed,
                n_startup_trials=n_startup,
                multivariate=True,
                constant_liar=True,
            )
            self._study = optuna.create_study(direction="maximize", sampler=sampler)
            # The startup trials: the uniform points RLPF's first L trials are (same stream).
            design = np.random.default_rng(self.seed).random((min(n_startup, budget), self.dim))
            for point in design:
                self._study.enqueue_trial({f"u{k}": float(x) for k, x in enumerate(point)})
        self._trials: list = []

    def _ask_unit(self, n):
        with _quiet_optuna(self._optuna):
            self._trials = [self._study.ask(self._dists) for _ in range(n)]
        return np.array([[t.params[f"u{k}"] for k in range(self.dim)] for t in self._trials])

    def _tell_unit(self, u, rewards):
        with _quiet_optuna(self._optuna):
            for trial, r in zip(self._trials, rewards, strict=True):
                self._study.tell(trial, float(r))
        self._trials = []

    def _settings(self):
        return {"n_startup_trials": self.n_startup, "multivariate": True, "constant_liar": True}


class MAPElites(_Baseline):
    """MAP-Elites (pyribs) with the point as its own measure; see the module docstring."""

    name = "mapelites"

    def __init__(self, bounds, budget, seed, batch, n_init: int, sigma: float):
        super().__init__(bounds, budget, seed, batch)
        self._ribs = _require("mapelites")
        from ribs.archives import GridArchive

        if isinstance(n_init, bool) or not isinstance(n_init, int) or n_init < 1:
            raise ValueError(f"n_init must be an integer >= 1, got {n_init!r}")
        if not (math.isfinite(sigma) and sigma > 0):
            raise ValueError(f"sigma must be > 0, got {sigma!r}")
        self.n_init, self.sigma = n_init, float(sigma)
        self.archive = GridArchive(
            solution_dim=self.dim,
            dims=[MAPELITES_CELLS] * self.dim,
            ranges=[(0.0, 1.0)] * self.dim,
            seed=_child_seed(self.seed, 0),  # its elite sampling
        )
        self._rng = np.random.default_rng(self.seed)  # the uniform phase: RLPF's first L
        self._schedulers: dict[int, Any] = {}  # one per emitted batch size, sharing the archive
        self._n_uniform = 0  # uniform points of the pending batch (they come first)
        self._scheduler = None

    def _scheduler_for(self, n: int):
        if n not in self._schedulers:
            from ribs.emitters import GaussianEmitter
            from ribs.schedulers import Scheduler

            emitter = GaussianEmitter(
                self.archive,
                sigma=self.sigma,
                x0=np.full(self.dim, 0.5),
                bounds=[(0.0, 1.0)] * self.dim,
                batch_size=n,
                seed=_child_seed(self.seed, 2, n),
            )
            self._schedulers[n] = Scheduler(self.archive, [emitter])
        return self._schedulers[n]

    def _ask_unit(self, n):
        k = max(0, min(n, self.n_init - self.n_asked))
        parts = [self._rng.random((k, self.dim))]
        self._n_uniform, self._scheduler = k, None
        if n > k:
            self._scheduler = self._scheduler_for(n - k)
            parts.append(np.asarray(self._scheduler.ask(), dtype=float))
        return np.concatenate(parts, axis=0)

    def _tell_unit(self, u, rewards):
        k = self._n_uniform
        if k:
            self.archive.add(u[:k], rewards[:k], u[:k])
        if self._scheduler is not None:
            self._scheduler.tell(rewards[k:], u[k:])
        self._scheduler = None

    def _settings(self):
        return {
            "cells": [MAPELITES_CELLS] * self.dim,
            "measures": "the normalized point itself",
            "n_init": self.n_init,
            "sigma": self.sigma,
            "filled_cells": int(len(self.archive)),
        }


# ----------------------------------------------------------------------------- the factory


def make_optimizer(
    method: str,
    bounds: Sequence[Sequence[float]],
    budget: int,
    seed: int,
    batch: int,
    rlpf: RLPFConfig | None = None,
) -> Optimizer:
    """An ask/tell maximizer of ``method`` over ``bounds`` (see the module docstring).

    Args:
        method: one of :data:`METHODS`.
        bounds: ``(low, high)`` per dimension (e.g. ``cfg.gait.bounds``).
        budget: the number of trials the search may ask.
        seed: the search's seed (int ≥ 0); same seed, rewards and batch sizes → same points.
        batch: points per generation (``cfg.run.batch``); CMA-ES sizes its population by it.
        rlpf: RLPF's settings (``n_init`` is also TPE's startup and MAP-Elites' uniform
            phase, ``noise0`` MAP-Elites' mutation std); default :class:`RLPFConfig`'s.

    Raises:
        ValueError: For an unknown method or a bad argument (the message names it).
        MissingLibraryError: If the method's optional library is not installed.
    """
    r = RLPFConfig() if rlpf is None else rlpf
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    if method == "rlpf":
        return RLPF(
            bounds,
            n_init=r.n_init,
            noise0=r.noise0,
            decay=r.decay,
            max_particles=r.max_particles,
            n_trials=budget,
            transform=r.transform,
            seed=seed,
            niching=r.niching,
        )
    if method == "random":
        return RandomSearch(bounds, budget, seed, batch)
    if method == "cmaes":
        return CMAES(bounds, budget, seed, batch)
    if method == "tpe":
        return TPE(bounds, budget, seed, batch, n_startup=r.n_init)
    return MAPElites(bounds, budget, seed, batch, n_init=r.n_init, sigma=r.noise0)


def settings_of(opt: Any) -> dict[str, Any]:
    """What an optimizer from :func:`make_optimizer` was run with (for ``run.json``)."""
    if hasattr(opt, "settings"):
        return dict(opt.settings)
    return {"method": "rlpf", **opt.config()}
