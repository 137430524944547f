"""``comanwalk sweep``: one RLPF run per walking speed, then the gait map across speeds.

The paper's conclusion asks to "predict the optimal step length for a given walking speed"
(§6). A sweep runs :func:`comanwalk.runs.learn.learn` once per desired speed V_d and puts the runs
side by side:

* every speed is its own run directory ``<out>/v<speed>/`` (``v0.05``, ``v0.12``, …), written
  exactly as ``comanwalk learn --resume --out <out>/v<speed>`` writes it: a missing directory
  starts the run, an unfinished one is continued exactly, a finished one is left as it is;
* the configuration of speed V is the base configuration (``--config``, else
  :class:`comanwalk.config.Config`) with ``run.speed_mps = V`` and the ``--trials``/``--seed``/
  ``--workers`` flags. The RLPF settings are the base configuration's for *every* speed — by
  default those of the 0.05 m/s experiment (L = 20, ε₀ = 0.10, λ = 0.977, σ = 30, tuned for
  120 trials, and not rescaled to another ``--trials``); a ``--config`` file gives others.
  Every speed gets the same run seed, so the first ``rlpf.n_init`` (uniform) trials try the
  same θ at every speed: the speeds are paired;
* then :func:`gait_map` builds the map from the stored runs alone (no simulation) and writes
  ``gait_map.json`` and ``gait_map.png`` into ``<out>``. ``comanwalk sweep --out DIR --no-run``
  redraws it.

What the map shows per speed (stable, walking and the CoT are those of
:mod:`comanwalk.analysis.report`):

=======================  ==================================================================
stable step range        smallest / largest step size L [m] of the stable trials (did not
                         fall, status ``ok``): the span found, not a claim that every step in
                         between is stable (the stable steps are drawn as dots)
walking step range       the same over the *walking* trials: outcome ``walk`` of
                         :mod:`comanwalk.outcome.criteria` (every step within max(1 cm,
                         20 % of L) of the plan, no planted foot sliding, the swing feet off
                         the ground)
most efficient gait      the lowest cost of transport CoT = E / (m g d) among the walking
                         trials, or among the stable ones when none walks (``among`` says
                         which); trials without a CoT (CoM advanced < 1 mm) are left out
best gait by reward      the largest reward of eq. (4) (the first on ties), stable or not
=======================  ==================================================================

and, as a guide, the constant-period lines L = V·T (the pattern's step period is
T = L / V_d, README "Gait"). Two simple models of the most efficient step length L* against
V are fitted by least squares over the speeds that have one (:func:`fit_models`):

* ``constant_period``: L* = V·T*, T* = Σ VᵢLᵢ / Σ Vᵢ² (one parameter: a preferred period);
* ``line``: L* = a + b·V (needs two distinct speeds; with exactly two it is exact).

Each reports its residuals Lᵢ − L̂(Vᵢ) [m] and their root mean square. A most efficient step at
the edge of the gait box (within 1 % of its range) is flagged ``at_bound``: there the optimum
may lie outside the searched box.

Python API: :func:`sweep` (validate everything, run what is missing, draw the map),
:func:`comanwalk.runs.gait_map.gait_map` (the map from the stores), :func:`parse_speeds`;
the figure is :func:`comanwalk.figures.gait_map.plot_gait_map`, the command
:func:`comanwalk.cli.runs.sweep_command`.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from comanwalk import config as cfgmod
from comanwalk.config import Config
from comanwalk.errors import StoreError, UsageError
from comanwalk.outcome.criteria import stable_mask
from comanwalk.runs import learn as lm
from comanwalk.runs.checks import check_config
from comanwalk.runs.gait_map import (
    MAP_FILE,
    GaitMap,
    gait_map,
    is_speed_run,
)
from comanwalk.runs.jobs import TrialFn
from comanwalk.runs.progress import sayer
from comanwalk.runs.store import is_empty_dir
from comanwalk.runs.trial import run_trial

__all__ = [
    "DEFAULT_OUT",
    "SweepResult",
    "parse_speeds",
    "speed_dir",
    "sweep",
]

#: Default sweep directory (deterministic, so rerunning the same command resumes it).
DEFAULT_OUT = Path("results/sweep")

#: What the initial uniform trials are, in the messages of :func:`check_config`.
_INITIAL = "the initial uniform trials of RLPF (lower it in the configuration)"


# ----------------------------------------------------------------------------- inputs


def parse_speeds(text: str | Sequence[float]) -> list[float]:
    """``"0.03,0.05,0.1"`` (or a sequence) → the speeds [m/s], in the order given.

    Raises:
        UsageError: empty list or item, a non-numeric or non-finite item, a speed ≤ 0, or the
            same speed twice (``0.1`` and ``0.10`` are the same speed).
    """
    if isinstance(text, str):
        items = [s.strip() for s in text.split(",")]
        if not text.strip():
            raise UsageError("speeds is empty; give speeds in m/s, e.g. 0.05,0.1")
        if any(not s for s in items):
            raise UsageError(f"speeds {text!r} has an empty item (two commas, or one at an end)")
    else:
        items = list(text)
        if not items:
            raise UsageError("speeds is empty; give speeds in m/s, e.g. 0.05,0.1")
    speeds = []
    for s in items:
        try:
            if isinstance(s, bool):
                raise ValueError
            v = float(s)
        except (TypeError, ValueError):
            raise UsageError(f"speeds: {s!r} is not a number (speeds in m/s)") from None
        if not math.isfinite(v) or v <= 0:
            raise UsageError(f"speeds: every speed must be a finite number > 0 m/s, got {s!r}")
        speeds.append(v)
    seen: dict[float, Any] = {}
    for s, v in zip(items, speeds, strict=True):
        if v in seen:
            raise UsageError(f"speeds: {s!r} repeats {seen[v]!r} (each speed once)")
        seen[v] = s
    return speeds


def speed_dir(out: str | Path, speed_mps: float) -> Path:
    """``<out>/v<speed>``: the run directory of one speed (``v0.05``; shortest exact form)."""
    return Path(out) / f"v{float(speed_mps)!r}"


def speed_config(base: Config, speed_mps: float) -> Config:
    """The base configuration at ``speed_mps`` (everything else, RLPF included, unchanged)."""
    return cfgmod.with_overrides(base, {"run": {"speed_mps": float(speed_mps)}})


def _check_out(directory: Path) -> None:
    if directory.exists() and not directory.is_dir():
        raise UsageError(f"out_dir {directory} exists and is not a directory")
    if not directory.is_dir() or is_empty_dir(directory):
        return
    ours = (directory / MAP_FILE).exists() or any(is_speed_run(p) for p in directory.iterdir())
    if not ours:
        raise UsageError(
            f"out_dir {directory} is not empty and holds no sweep; choose another directory"
        )


# ----------------------------------------------------------------------------- the sweep


@dataclass
class SweepResult:
    """What :func:`sweep` did and left in its directory.

    Attributes:
        directory: the sweep directory.
        speeds: the speeds asked for, in the order run.
        runs: the :class:`comanwalk.runs.learn.LearnResult` of each, in the same order.
        new_trials: trials simulated by this call (0: everything was stored already).
        gait_map: the map of every speed stored in ``directory``.
    """

    directory: Path
    speeds: list[float]
    runs: list[lm.LearnResult]
    new_trials: int
    gait_map: GaitMap


def sweep(
    base: Config,
    speeds: str | Sequence[float],
    out_dir: str | Path = DEFAULT_OUT,
    *,
    quiet: bool = False,
    progress: TextIO | None = None,
    trial_fn: TrialFn = run_trial,
) -> SweepResult:
    """Run (or continue) one learning run per speed, then compute the gait map and write
    ``gait_map.json`` (the figure: :func:`comanwalk.figures.gait_map.plot_gait_map`).

    Everything is validated before anything is written: the speeds, every speed's
    configuration and every existing run directory (it must be a store of the same
    configuration, replayed exactly; :func:`comanwalk.runs.learn.prepare`).

    Args:
        base: the configuration of every speed (``run.speed_mps`` is replaced).
        speeds: the desired speeds [m/s] (a comma list or a sequence).
        out_dir: the sweep directory; speed V goes to :func:`speed_dir` ``(out_dir, V)``.
        quiet: no progress output.
        progress: stream for progress (default ``sys.stderr``).
        trial_fn: the workers' trial function (default the simulated trial).

    Raises:
        UsageError: a usage error (speeds, settings, directories, a stored run of another
            configuration or one that does not replay).
        StoreError, FarmError: a failure while running (what finished is stored).
    """
    progress = sys.stderr if progress is None else progress
    say = sayer(progress, quiet)
    speed_list = parse_speeds(speeds)
    out_dir = Path(out_dir)
    cfgs = [speed_config(base, v) for v in speed_list]
    for cfg in cfgs:
        check_config(cfg, _INITIAL)
    _check_out(out_dir)
    plans = []
    for v, cfg in zip(speed_list, cfgs, strict=True):
        d = speed_dir(out_dir, v)
        try:
            plans.append(lm.prepare(cfg, d, resume=True))
        except (UsageError, StoreError) as exc:
            for p in plans:
                lm.close_client(p)
            raise UsageError(f"{v:g} m/s ({d}): {exc}") from None
    done = sum(p.finished for p in plans)
    say(
        f"comanwalk sweep: {len(plans)} speeds ({', '.join(f'{v:g}' for v in speed_list)} m/s), "
        f"{base.run.trials} trials each; {done} already finished -> {out_dir}"
    )
    runs, new = [], 0
    for i, (v, plan) in enumerate(zip(speed_list, plans, strict=True), start=1):
        if plan.finished:
            say(f"comanwalk sweep: [{i}/{len(plans)}] {v:g} m/s: finished, left as it is")
        res = lm.execute(plan, trial_fn=trial_fn, progress=progress, quiet=quiet)
        runs.append(res)
        new += res.new_trials
        if res.new_trials:
            st = int(stable_mask(res.trials).sum())
            say(
                f"comanwalk sweep: [{i}/{len(plans)}] {v:g} m/s: {res.new_trials} new trials, "
                f"{st} of {len(res.trials)} stable"
            )
    gm = gait_map(out_dir)
    return SweepResult(out_dir, speed_list, runs, new, gm)
