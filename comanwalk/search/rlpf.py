"""Reinforcement Learning based on Particle Filters (RLPF): §4 and Algorithm 1 of the paper.

A global, derivative-free maximizer behind a small ask/tell interface. Nothing in this module
knows about robots: a point ``theta`` is a vector in a box, a reward is a finite float.

Algorithm 1, as implemented here
---------------------------------
* Trials ``1..L`` (``L = n_init``) are drawn uniformly over the box ("Draw θ_i ~ U(Θ)").
* Every later trial ``n`` selects a particle ``k`` of the current set ``S`` by inverse-CDF
  sampling of the importance weights ``ω_i = g(R_i) / Σ_j g(R_j)``: ``h`` is their cumulative sum,
  ``z ~ U(0, 1]`` and ``k`` is the first index with ``h(k) ≥ z``
  (:func:`numpy.searchsorted`). Then ``θ_n = θ_k + ε`` with ``ε`` Gaussian, of standard deviation
  ``ε_n · (high − low)`` per dimension and ``ε_n = ε_0 λ^(n − L − 1)``.
* The new particle joins ``S``; whenever ``|S| > σ`` (``σ = max_particles``) the particle with the
  smallest ``g(R)`` is removed. Ties (equal ``g``, then equal ``R``) remove the *oldest* particle
  (smallest trial number): a new trial that only equals the worst one replaces it, so the set
  keeps its most recent information, and the rule is deterministic.

Choices the paper leaves open
-----------------------------
Bounds
    A perturbed point that leaves the box is *reflected* back into it (folded as often as needed,
    so any noise level works). Reflection costs exactly ``d`` normal draws per point, so the
    random stream never depends on where the parent sits: that keeps replay and resume exact and
    the cost bounded (redrawing could loop for a long time on a corner with large noise). Near a
    face the step is the Gaussian folded back at that face: the mass that would fall outside
    lands just inside, instead of piling up on the face (clipping) or being spread over the
    whole distribution (redrawing, a truncated Gaussian).
Transformation ``g``
    The default is ``"rank"``; the alternatives and why ranks are the default are in
    :mod:`comanwalk.search.weights`.
Batches
    ``ask(n)`` draws ``n`` points at once, all selecting from the same weights (the ``S`` of the
    moment ``ask`` is called); trial numbers keep counting, so each point has its own ``ε_n``.
    With ``n = 1`` this is Algorithm 1 exactly. Trials numbered ``≤ L`` are uniform whatever
    the batch; a batch that straddles ``L`` is uniform up to trial ``L`` and perturbation draws
    after it, selected from the particles told so far. Only a first batch larger than ``L``
    (nothing told yet, ``S`` empty) is refused. The results of a batch enter ``S`` together, in
    trial-number order, once every point of the batch has been told, so the order in which
    results arrive never matters.
Random stream
    One :class:`numpy.random.Generator` (PCG64, from :func:`numpy.random.default_rng`) per
    instance. Each point consumes, in this order: a uniform point draws ``d`` uniforms; a
    perturbation draws one uniform (``z``) and then ``d`` standard normals. The stream is
    therefore the same whatever the batch size; the points only differ through ``S``. The θ
    sequence depends on the seed and the batch sizes alone, so a run is rebuilt exactly either
    from :meth:`RLPF.state_dict` or by replaying its stored trials (:meth:`RLPF.replay`).

Beyond Algorithm 1: niching (``niching=``, off by default)
---------------------------------------------------------
Two mode-preserving replacement rules, ``"rtr"`` and ``"sharing"``; see
:mod:`comanwalk.search.weights`.

See ``tests/search/test_rlpf.py`` for the measured effect on Himmelblau's function and on a
1-D bimodal function.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from comanwalk import limits
from comanwalk.errors import ConfigError
from comanwalk.search.weights import (
    DEFAULT_TRANSFORM,
    NICHING,
    TRANSFORMS,
    TransformFn,
    _is_int,
    _is_real,
    _parse_named,
    apply_transform,
)

__all__ = [
    "RLPF",
    "RLPFConfig",
    "TrialRecord",
]


@dataclass(frozen=True)
class RLPFConfig:
    """RLPF settings (Algorithm 1; see :class:`comanwalk.search.rlpf.RLPF`).

    Defaults are the 0.05 m/s experiment's (``comanwalk.experiments.PAPER_EXPERIMENT_DEFAULTS``;
    the paper prints none): L = 20 uniform trials, ε₀ = 10 % of each range, λ = 0.977 so
    that the last of 120 trials has ε₀/10, σ = 30 particles, rank transform.

    Attributes:
        n_init: L, the initial uniform trials.
        noise0: ε₀, the initial perturbation std as a fraction of each parameter's range.
        decay: λ, the per-trial noise decay factor.
        max_particles: σ, the particle set's cap.
        transform: the reward transformation g (a name of :data:`TRANSFORMS`).
        niching: None for the faithful Algorithm 1, or a mode-preserving rule's name.
    """

    n_init: int = 20
    noise0: float = 0.10
    decay: float = 0.977
    max_particles: int = 30
    transform: str = "rank"
    niching: str | None = None

    def __post_init__(self):
        limits.check_count("rlpf.n_init", self.n_init, 1, limits.MAX_TRIALS, error=ConfigError)
        limits.check_count(
            "rlpf.max_particles", self.max_particles, 1, limits.MAX_TRIALS, error=ConfigError
        )
        if not (_is_real(self.noise0) and math.isfinite(self.noise0) and self.noise0 > 0):
            raise ConfigError(f"rlpf.noise0 must be a finite number > 0, got {self.noise0!r}")
        if not (_is_real(self.decay) and math.isfinite(self.decay) and 0 < self.decay <= 1):
            raise ConfigError(f"rlpf.decay must be in (0, 1], got {self.decay!r}")
        for key, value, table in (
            ("rlpf.transform", self.transform, TRANSFORMS),
            ("rlpf.niching", self.niching, NICHING),
        ):
            if isinstance(value, str) and value not in table:
                raise ConfigError(
                    f"{key}: unknown name {value!r}; choose one of {', '.join(sorted(table))}"
                )


_STATE_VERSION = 1


@dataclass(frozen=True)
class TrialRecord:
    """One trial of a run.

    Attributes:
        trial: Trial number, 1-based, in ask order.
        generation: Batch number, 1-based (one ``ask`` call is one generation).
        theta: The asked point, original units.
        reward: The told reward, or ``None`` while the trial is pending.
        parent: Trial number of the particle that was perturbed, ``None`` for a uniform draw.
        noise: Noise fraction ``ε_n`` (std as a fraction of each range), ``None`` for a uniform
            draw.
    """

    trial: int
    generation: int
    theta: tuple[float, ...]
    reward: float | None
    parent: int | None
    noise: float | None

    def as_dict(self) -> dict[str, Any]:
        """Plain-data view (``theta`` as a list), e.g. for ``pandas.DataFrame(records)``."""
        out = asdict(self)
        out["theta"] = list(self.theta)
        return out


# --------------------------------------------------------------------------------------------
# Transforms and argument validation
# --------------------------------------------------------------------------------------------


def _reflect(x: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Fold ``x`` back into ``[low, high]`` by repeated mirror reflection at the faces."""
    span = high - low
    y = np.mod(x - low, 2.0 * span)
    y = np.where(y > span, 2.0 * span - y, y)
    return np.clip(low + y, low, high)


# --------------------------------------------------------------------------------------------
# The optimizer
# --------------------------------------------------------------------------------------------


class RLPF:
    """RLPF maximizer (Algorithm 1) with an ask/tell interface.

    Args:
        bounds: ``(low, high)`` per dimension, finite, ``low < high``; defines the box ``Θ``.
        n_init: ``L``, number of initial uniform trials (Algorithm 1, first loop), ``≥ 1``.
        noise0: ``ε_0``, initial perturbation std as a fraction of each dimension's range, ``> 0``.
        decay: ``λ`` in ``(0, 1]``; trial ``n > L`` has noise fraction ``ε_0 λ^(n − L − 1)``.
        max_particles: ``σ ≥ n_init``, the cap on ``|S|``.
        n_trials: ``N``, optional budget; ``ask`` refuses to go beyond it. ``n_init ≤ N``.
        transform: ``g``. ``None`` (default ``"rank"``), a name of :data:`TRANSFORMS`, a mapping
            ``{"name": "exp", "temperature": 0.1}``, or a callable applied to the array of
            rewards of ``S`` (shape ``(k,)``) that returns ``k`` non-negative finite weights
            (array-wise; a numpy ufunc such as ``np.exp`` works elementwise). Checked on every
            use; a bad result raises ``ValueError``.
        seed: Seed of the instance's PCG64 generator (int ``≥ 0``). ``None`` draws fresh entropy;
            the resolved value is kept in :attr:`seed` so such a run can still be replayed.
        niching: ``None`` (Algorithm 1, default), ``"rtr"``, ``"sharing"``, or a mapping such as
            ``{"name": "rtr", "window": 2}`` / ``{"name": "sharing", "radius": 0.1}``; see the
            module docstring and :data:`NICHING`.

    Raises:
        ValueError: On a bad argument; the message names it.

    Example:
        >>> opt = RLPF([(0, 1), (0, 1)], n_init=4, noise0=0.1, decay=0.99, max_particles=4, seed=0)
        >>> while opt.n_told < 20:
        ...     th = opt.ask(2)
        ...     opt.tell(th, -((th - 0.3) ** 2).sum(axis=1))
    """

    def __init__(
        self,
        bounds: Sequence[Sequence[float]],
        *,
        n_init: int,
        noise0: float,
        decay: float,
        max_particles: int,
        n_trials: int | None = None,
        transform: str | Mapping[str, Any] | TransformFn | None = None,
        seed: int | None = None,
        niching: str | Mapping[str, Any] | None = None,
    ) -> None:
        self._low, self._high = self._check_bounds(bounds)
        self._d = self._low.size
        self._span = self._high - self._low
        if not _is_int(n_init) or n_init < 1:
            raise ValueError(f"n_init must be an integer >= 1, got {n_init!r}")
        if not _is_real(noise0) or not math.isfinite(noise0) or noise0 <= 0:
            raise ValueError(f"noise0 must be a finite number > 0, got {noise0!r}")
        if not _is_real(decay) or not math.isfinite(decay) or not 0.0 < decay <= 1.0:
            raise ValueError(f"decay must be in (0, 1], got {decay!r}")
        if not _is_int(max_particles) or max_particles < n_init:
            raise ValueError(
                f"max_particles must be an integer >= n_init ({n_init}), got {max_particles!r}"
            )
        if n_trials is not None:
            if not _is_int(n_trials) or n_trials < 1:
                raise ValueError(f"n_trials must be None or an integer >= 1, got {n_trials!r}")
            if n_init > n_trials:
                raise ValueError(f"n_init ({n_init}) must not exceed n_trials ({n_trials})")
        self._n_init = int(n_init)
        self._noise0 = float(noise0)
        self._decay = float(decay)
        self._sigma = int(max_particles)
        self._n_trials = None if n_trials is None else int(n_trials)

        self._transform_fn: TransformFn | None = None
        if transform is None:
            transform = DEFAULT_TRANSFORM
        if callable(transform) and not isinstance(transform, str | Mapping):
            self._transform_fn = transform
            self._transform_name, self._transform_params = "callable", {}
        else:
            self._transform_name, self._transform_params = _parse_named(
                "transform", transform, TRANSFORMS
            )

        if niching is None:
            self._niching_name: str | None = None
            self._niching_params: dict[str, float] = {}
        else:
            self._niching_name, self._niching_params = _parse_named("niching", niching, NICHING)
            if self._niching_name == "rtr":
                window = self._niching_params["window"]
                if not _is_int(window) and not float(window).is_integer():
                    raise ValueError(f"niching: rtr.window must be an integer >= 1, got {window}")
                self._niching_params["window"] = int(window)

        if seed is None:
            seed = int(np.random.SeedSequence().entropy)
        if not _is_int(seed) or seed < 0:
            raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")
        self._seed = int(seed)
        self._rng = np.random.default_rng(self._seed)

        # Dynamic state.
        self._records: list[TrialRecord] = []  # committed trials, trial order
        self._pending: list[TrialRecord] = []  # asked batch not yet committed
        self._pending_rewards: list[float | None] = []
        self._generation = 0
        self._s_trials: list[int] = []  # trial numbers in S, ascending
        self._s_theta = np.empty((0, self._d))
        self._s_reward = np.empty(0)
        self._last: list[TrialRecord] = []

    # ---------------------------------------------------------------- validation helpers

    @staticmethod
    def _check_bounds(bounds: Any) -> tuple[np.ndarray, np.ndarray]:
        try:
            arr = np.asarray(bounds, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"bounds: expected a sequence of (low, high) pairs ({exc})") from None
        if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
            raise ValueError(
                f"bounds: expected a non-empty sequence of (low, high) pairs, got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError("bounds: every low and high must be finite")
        bad = np.flatnonzero(arr[:, 0] >= arr[:, 1])
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"bounds: dimension {i} has low >= high ({arr[i, 0]!r} >= {arr[i, 1]!r})"
            )
        return arr[:, 0].copy(), arr[:, 1].copy()

    # ---------------------------------------------------------------- read-only views

    @property
    def bounds(self) -> np.ndarray:
        """The box, shape ``(d, 2)``."""
        return np.column_stack([self._low, self._high])

    @property
    def dim(self) -> int:
        """Number of dimensions ``d``."""
        return self._d

    @property
    def seed(self) -> int:
        """The resolved seed (drawn from fresh entropy if ``None`` was given)."""
        return self._seed

    @property
    def n_init(self) -> int:
        """``L``."""
        return self._n_init

    @property
    def max_particles(self) -> int:
        """``σ``."""
        return self._sigma

    @property
    def n_trials(self) -> int | None:
        """The budget ``N`` or ``None``."""
        return self._n_trials

    @property
    def n_asked(self) -> int:
        """Number of trials asked so far (committed and pending)."""
        return len(self._records) + len(self._pending)

    @property
    def n_told(self) -> int:
        """Number of trials whose result has entered the particle set."""
        return len(self._records)

    @property
    def generation(self) -> int:
        """Number of ``ask`` calls so far (the current batch number)."""
        return self._generation

    @property
    def remaining(self) -> int | None:
        """Trials left in the budget, or ``None`` without a budget."""
        return None if self._n_trials is None else self._n_trials - self.n_asked

    @property
    def particles(self) -> np.ndarray:
        """The current set ``S``: thetas, shape ``(k, d)``, ascending trial number."""
        return self._s_theta.copy()

    @property
    def particle_rewards(self) -> np.ndarray:
        """Rewards of ``S``, shape ``(k,)``."""
        return self._s_reward.copy()

    @property
    def particle_trials(self) -> np.ndarray:
        """Trial numbers of ``S``, shape ``(k,)``, ascending."""
        return np.asarray(self._s_trials, dtype=int)

    @property
    def particle_weights(self) -> np.ndarray:
        """Selection probabilities ``ω`` of ``S`` (sum 1), shape ``(k,)``; empty if ``S`` is."""
        if not self._s_trials:
            return np.empty(0)
        return self._selection_weights()

    @property
    def history(self) -> list[TrialRecord]:
        """Every committed trial, as a list of :class:`TrialRecord` (not a DataFrame).

        ``pandas.DataFrame([r.as_dict() for r in opt.history])`` gives a table. Pending trials
        (asked, batch not fully told) are in :attr:`pending`.
        """
        return list(self._records)

    @property
    def pending(self) -> list[TrialRecord]:
        """The asked batch not yet committed (``reward`` set once told, else ``None``)."""
        return [
            TrialRecord(p.trial, p.generation, p.theta, r, p.parent, p.noise)
            for p, r in zip(self._pending, self._pending_rewards, strict=True)
        ]

    @property
    def last_trials(self) -> list[int]:
        """Trial numbers of the points returned by the last ``ask``."""
        return [p.trial for p in self._last]

    @property
    def last_parents(self) -> list[int | None]:
        """Parent trial numbers of the last ``ask`` (``None`` for uniform draws)."""
        return [p.parent for p in self._last]

    @property
    def last_noise(self) -> list[float | None]:
        """Noise fractions ``ε_n`` of the last ``ask`` (``None`` for uniform draws)."""
        return [p.noise for p in self._last]

    @property
    def best(self) -> TrialRecord | None:
        """The committed trial with the highest reward (earliest on ties), or ``None``."""
        if not self._records:
            return None
        return max(self._records, key=lambda r: (r.reward, -r.trial))

    def noise_at(self, trial: int) -> float | None:
        """Noise fraction ``ε_n = ε_0 λ^(n − L − 1)`` of trial ``n``; ``None`` if ``n ≤ L``."""
        if trial <= self._n_init:
            return None
        return self._noise0 * self._decay ** (trial - self._n_init - 1)

    # ---------------------------------------------------------------- weights

    def _g(self, rewards: np.ndarray) -> np.ndarray:
        """``g`` applied array-wise to rewards of the set; validated."""
        if self._transform_fn is None:
            w = apply_transform(rewards, self._transform_name, self._transform_params)
        else:
            try:
                w = np.asarray(self._transform_fn(rewards.copy()), dtype=float)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"transform: the callable failed: {exc}") from exc
            if w.shape != rewards.shape:
                raise ValueError(
                    f"transform: the callable returned shape {w.shape}, expected {rewards.shape}"
                )
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError(f"transform: weights must be finite and >= 0, got {w!r}")
        return w

    def _niche_counts(self, theta: np.ndarray) -> np.ndarray:
        """Sharing niche counts ``m_i = Σ_j max(0, 1 − d_ij / radius)`` (self included)."""
        u = (theta - self._low) / self._span
        dist = np.sqrt(((u[:, None, :] - u[None, :, :]) ** 2).sum(axis=-1))
        return np.maximum(0.0, 1.0 - dist / self._niching_params["radius"]).sum(axis=1)

    def _fitness(self, theta: np.ndarray, rewards: np.ndarray) -> np.ndarray:
        """Unnormalized weights used for selection and removal: ``g(R)``, or ``g(R)/m``."""
        w = self._g(rewards)
        if self._niching_name == "sharing":
            w = w / self._niche_counts(theta)
        return w

    def _selection_weights(self) -> np.ndarray:
        """``ω_i``, normalized (Algorithm 1, "Calc. importance weights"); uniform if all zero."""
        w = self._fitness(self._s_theta, self._s_reward)
        top = w.max()
        if top <= 0.0:
            return np.full(w.size, 1.0 / w.size)
        w = w / top  # avoid overflow of the sum
        return w / w.sum()

    # ---------------------------------------------------------------- ask / tell

    def ask(self, n: int = 1) -> np.ndarray:
        """Draw the next ``n`` points.

        Trials numbered ``≤ L`` are uniform over the box (Algorithm 1, first loop); later ones
        are perturbations of particles selected from the current ``S`` (second loop). The
        parents, noise fractions and trial numbers are in :attr:`last_parents`,
        :attr:`last_noise` and :attr:`last_trials` (and :attr:`pending`) right after.

        Args:
            n: Batch size, ``≥ 1``.

        Returns:
            Points, shape ``(n, d)``, inside the bounds.

        Raises:
            ValueError: If ``n`` is not an integer ``≥ 1``, exceeds the remaining budget, or a
                perturbation is needed while ``S`` is still empty (first batch larger than
                ``n_init``).
            RuntimeError: If the previous batch has not been fully told.
        """
        if not _is_int(n) or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        if self._pending:
            pairs = zip(self._pending, self._pending_rewards, strict=True)
            missing = [p.trial for p, r in pairs if r is None]
            raise RuntimeError(
                f"ask: the previous batch is not fully told (trials {missing} are missing); "
                "tell every asked point before asking again"
            )
        start = self.n_asked + 1  # trial number of the first point
        if self._n_trials is not None and start - 1 + n > self._n_trials:
            raise ValueError(
                f"n: asking {n} more trials would exceed n_trials={self._n_trials} "
                f"({self._n_trials - start + 1} left)"
            )
        if start + n - 1 > self._n_init and not self._s_trials:
            raise ValueError(
                f"n: the first batch may hold at most n_init={self._n_init} points (a perturbation "
                f"draw needs told particles), got {n}"
            )

        if start + n - 1 > self._n_init:
            cdf = np.cumsum(self._selection_weights())  # Algorithm 1: h(i) = h(i-1) + ω_i
            cdf[-1] = 1.0  # exact, so that every z in (0, 1] finds an index
        self._generation += 1
        out = np.empty((n, self._d))
        batch: list[TrialRecord] = []
        for j in range(n):
            trial = start + j
            if trial <= self._n_init:
                # Algorithm 1: "Draw θ_i ~ U(Θ)".
                theta = self._low + self._span * self._rng.random(self._d)
                parent = noise = None
            else:
                # Algorithm 1: "Draw z ~ U(0,1); y = h^-1(z); k = ceil(y)". z in (0, 1], so the
                # first index with h(k) >= z is never a zero-weight particle.
                z = 1.0 - self._rng.random()
                k = int(np.searchsorted(cdf, z, side="left"))
                # Algorithm 1: "ε_n = ε_0 λ^(n-L-1); θ_n = θ_k + ε_n", kept inside by reflection.
                noise = self._noise0 * self._decay ** (trial - self._n_init - 1)
                step = self._rng.standard_normal(self._d) * (noise * self._span)
                theta = _reflect(self._s_theta[k] + step, self._low, self._high)
                parent = self._s_trials[k]
            out[j] = theta
            point = tuple(float(x) for x in theta)
            batch.append(TrialRecord(trial, self._generation, point, None, parent, noise))
        self._pending = batch
        self._pending_rewards = [None] * n
        self._last = list(batch)
        return out

    def tell(self, thetas: np.ndarray | Sequence[Sequence[float]], rewards: Any) -> None:
        """Report rewards of asked points.

        A batch may be told in several calls and in any order; its results enter ``S`` (in
        trial-number order, Algorithm 1 "S = S ∪ {p_n}; if |S| > σ remove …") once every point
        of the batch is told.

        Args:
            thetas: Points exactly as returned by :meth:`ask`, shape ``(m, d)`` (or ``(d,)``).
            rewards: Their rewards, shape ``(m,)`` (or a scalar), finite.

        Raises:
            ValueError: On mismatched shapes, non-finite rewards, or a point that is not a
                pending asked point (never asked, or already told).
        """
        th = np.asarray(thetas, dtype=float)
        if th.ndim == 1 and th.size == self._d:
            th = th[None, :]
        if th.ndim != 2 or th.shape[1] != self._d:
            raise ValueError(f"thetas: expected shape (m, {self._d}), got {np.shape(thetas)}")
        r = np.atleast_1d(np.asarray(rewards, dtype=float))
        if r.ndim != 1 or r.shape[0] != th.shape[0]:
            raise ValueError(
                f"rewards: expected shape ({th.shape[0]},) to match thetas, got {np.shape(rewards)}"
            )
        if not np.all(np.isfinite(r)):
            raise ValueError(f"rewards: every reward must be finite, got {r.tolist()}")
        slots: list[int] = []
        for row in th:
            key = tuple(float(x) for x in row)
            slot = next(
                (
                    i
                    for i, p in enumerate(self._pending)
                    if p.theta == key and self._pending_rewards[i] is None and i not in slots
                ),
                None,
            )
            if slot is None:
                raise ValueError(f"thetas: {list(key)} is not a pending asked point")
            slots.append(slot)
        for slot, value in zip(slots, r, strict=True):
            self._pending_rewards[slot] = float(value)
        if all(v is not None for v in self._pending_rewards):
            self._commit()

    def replay(
        self,
        thetas: np.ndarray | Sequence[Sequence[float]],
        rewards: Any,
        *,
        atol: float = 0.0,
    ) -> None:
        """Re-ask one stored batch and tell its stored rewards (resume by replay).

        Asks ``len(rewards)`` points, checks they equal the stored ``thetas`` (row by row, within
        ``atol`` per coordinate) and tells the stored rewards for the asked points. Replaying
        every stored generation in order with the same constructor arguments and seed rebuilds
        the optimizer exactly.

        Args:
            thetas: The stored points of the batch, in trial order, shape ``(m, d)``.
            rewards: Their stored rewards, shape ``(m,)``.
            atol: Absolute tolerance on the coordinates (0: exact, as float64 storage gives).

        Raises:
            ValueError: If the stored batch does not match what this optimizer asks (different
                configuration, seed or batch sizes), or on bad shapes.
        """
        th = np.asarray(thetas, dtype=float)
        r = np.atleast_1d(np.asarray(rewards, dtype=float))
        if th.ndim != 2 or th.shape != (r.shape[0], self._d):
            raise ValueError(
                f"thetas: expected shape ({r.shape[0]}, {self._d}) to match rewards, got {th.shape}"
            )
        saved = (self._rng.bit_generator.state, self._generation, self._last)
        asked = self.ask(r.shape[0])
        if not np.all(np.abs(asked - th) <= atol):
            bad = int(np.flatnonzero(np.any(~(np.abs(asked - th) <= atol), axis=1))[0])
            trial = self._last[bad].trial
            # Undo the ask: the instance is left as it was before this call.
            self._rng.bit_generator.state, self._generation, self._last = saved
            self._pending, self._pending_rewards = [], []
            raise ValueError(
                f"thetas: stored trial {trial} is {th[bad].tolist()} but replay asks "
                f"{asked[bad].tolist()}; the configuration, seed or batch sizes differ"
            )
        self.tell(asked, r)

    # ---------------------------------------------------------------- commit / removal

    def _commit(self) -> None:
        for rec, reward in zip(self._pending, self._pending_rewards, strict=True):
            assert reward is not None
            done = TrialRecord(rec.trial, rec.generation, rec.theta, reward, rec.parent, rec.noise)
            self._records.append(done)
            self._insert(done)
        self._pending = []
        self._pending_rewards = []

    def _insert(self, rec: TrialRecord) -> None:
        """Algorithm 1: "S = S ∪ {p_n}; if |S| > σ: j = argmin g(R_j); S = S \\ {p_j}"."""
        self._s_trials.append(rec.trial)
        self._s_theta = np.vstack([self._s_theta, np.asarray(rec.theta)[None, :]])
        self._s_reward = np.append(self._s_reward, rec.reward)
        if len(self._s_trials) <= self._sigma:
            return
        fitness = self._fitness(self._s_theta, self._s_reward)
        k = len(self._s_trials)
        if self._niching_name == "rtr":
            # Restricted tournament: the newcomer (last) against its `window` nearest particles.
            u = (self._s_theta - self._low) / self._span
            dist = np.sqrt(((u[:-1] - u[-1]) ** 2).sum(axis=1))
            trials = np.asarray(self._s_trials[:-1])
            order = np.lexsort((trials, dist))  # nearest first, ties by trial number
            candidates = np.append(order[: self._niching_params["window"]], k - 1)
        else:
            candidates = np.arange(k)
        # Smallest g(R), then smallest R, then oldest (smallest trial number).
        trials_all = np.asarray(self._s_trials)
        c = candidates
        pick = np.lexsort((trials_all[c], self._s_reward[c], fitness[c]))[0]
        j = int(c[pick])
        del self._s_trials[j]
        self._s_theta = np.delete(self._s_theta, j, axis=0)
        self._s_reward = np.delete(self._s_reward, j)

    # ---------------------------------------------------------------- state

    def config(self) -> dict[str, Any]:
        """Constructor arguments as plain data (``transform`` ``"callable"`` if one was given)."""
        transform: Any
        if self._transform_fn is not None:
            transform = "callable"
        elif self._transform_params:
            transform = {"name": self._transform_name, **self._transform_params}
        else:
            transform = self._transform_name
        niching: Any = None
        if self._niching_name is not None:
            niching = {"name": self._niching_name, **self._niching_params}
        return {
            "bounds": self.bounds.tolist(),
            "n_init": self._n_init,
            "noise0": self._noise0,
            "decay": self._decay,
            "max_particles": self._sigma,
            "n_trials": self._n_trials,
            "transform": transform,
            "seed": self._seed,
            "niching": niching,
        }

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue the run, as JSON-serialisable plain data.

        Holds :meth:`config`, the generator's bit-generator state (its 128-bit integers are
        plain Python ints, which :mod:`json` round-trips exactly), every committed trial, the
        pending batch, and ``S`` (by trial number).
        """

        def rec(r: TrialRecord) -> dict[str, Any]:
            return r.as_dict()

        return {
            "version": _STATE_VERSION,
            "config": self.config(),
            "rng": _plain(self._rng.bit_generator.state),
            "generation": self._generation,
            "records": [rec(r) for r in self._records],
            "pending": [rec(r) for r in self._pending],
            "pending_rewards": list(self._pending_rewards),
            "particles": list(self._s_trials),
            "last": [r.trial for r in self._last],
        }

    @classmethod
    def from_state(cls, state: Mapping[str, Any], *, transform: TransformFn | None = None) -> RLPF:
        """Rebuild an optimizer from :meth:`state_dict` output; it continues exactly.

        Args:
            state: The state (e.g. after a JSON round trip).
            transform: The callable, required if the run was configured with one (callables are
                not serialised); must not be given otherwise.

        Raises:
            ValueError: On a state of another version or an inconsistent one.
        """
        if state.get("version") != _STATE_VERSION:
            raise ValueError(f"state: unsupported version {state.get('version')!r}")
        cfg = dict(state["config"])
        if cfg["transform"] == "callable":
            if transform is None:
                raise ValueError("transform: the run used a callable transform; pass it again")
            cfg["transform"] = transform
        elif transform is not None:
            raise ValueError("transform: the run used a named transform; do not pass a callable")
        cfg["bounds"] = [tuple(b) for b in cfg["bounds"]]
        opt = cls(**cfg)
        opt._rng.bit_generator.state = state["rng"]
        opt._generation = int(state["generation"])

        def rec(d: Mapping[str, Any]) -> TrialRecord:
            return TrialRecord(
                int(d["trial"]),
                int(d["generation"]),
                tuple(float(x) for x in d["theta"]),
                None if d["reward"] is None else float(d["reward"]),
                None if d["parent"] is None else int(d["parent"]),
                None if d["noise"] is None else float(d["noise"]),
            )

        opt._records = [rec(d) for d in state["records"]]
        opt._pending = [rec(d) for d in state["pending"]]
        opt._pending_rewards = [None if v is None else float(v) for v in state["pending_rewards"]]
        by_trial = {r.trial: r for r in opt._records}
        try:
            members = [by_trial[int(t)] for t in state["particles"]]
        except KeyError as exc:
            raise ValueError(f"state: particle {exc} is not a committed trial") from None
        opt._s_trials = [m.trial for m in members]
        opt._s_theta = np.asarray([m.theta for m in members], dtype=float).reshape(-1, opt._d)
        opt._s_reward = np.asarray([m.reward for m in members], dtype=float)
        everything = {**by_trial, **{r.trial: r for r in opt._pending}}
        opt._last = [everything[int(t)] for t in state["last"]]
        return opt

    def __repr__(self) -> str:
        return (
            f"RLPF(d={self._d}, n_init={self._n_init}, noise0={self._noise0}, "
            f"decay={self._decay}, max_particles={self._sigma}, n_trials={self._n_trials}, "
            f"transform={self._transform_name!r}, niching={self._niching_name!r}, "
            f"asked={self.n_asked}, told={self.n_told}, |S|={len(self._s_trials)})"
        )


def _plain(obj: Any) -> Any:
    """Convert numpy scalars/arrays inside nested dicts/lists to plain Python data."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    return obj
