"""``comanwalk compare``: RLPF against baseline optimizers on the same budget, seeds and farm.

For every method (:data:`comanwalk.search.baselines.METHODS`) and every seed ``k`` a full search of
``run.trials`` trials runs in generations of ``run.batch`` through one :class:`Farm` (shared by
all searches), and is stored as a run directory ``<out>/<method>-seed<k>/`` exactly like
``comanwalk learn`` stores one: ``run.json`` (the resolved configuration with ``run.seed = k``,
plus a ``compare`` block: method, optimizer settings, library versions, search wall time) and
``trials.parquet`` (same schema; ``parent``/``noise`` null for the methods without them).
Trial ``n`` of a search seeded ``k`` gets the seed :func:`comanwalk.runs.jobs.trial_seed` ``(k,
n)``,
as in ``learn``: ``rlpf-seed<k>`` holds the trials ``comanwalk learn --seed k`` would run.

Then the searches are summarized (:func:`run_summary`, one row per method in :func:`table`):

======================  ==============================================================
``first_stable_trial``  trial number of the first stable gait (did not fall, status ok);
                        median over seeds, a seed that found none counting as later than
                        any (the median is ``None``, printed ``>N``, when at least half of
                        the seeds found none)
``stable_found``        seeds that found at least one stable gait
``best_reward``         best reward of eq. (4) of a search, median over seeds
``stable_share``        fraction of a search's trials that were stable, median
``clusters``            distinct clusters of the stable trials (:func:`find_clusters`,
                        default ``eps``), median
``walking_share``       fraction of the trials that walk (:mod:`comanwalk.outcome.criteria`: stable,
                        outcome ``walk``), median
``walking_clusters``    distinct clusters of the walking trials, median
``best_walking_cot``    lowest cost of transport of a walking trial, median (None if none)
``sim_time_s``          simulated time of a search [s], median: its cost independent of the
                        machine's load (a walk lasts its whole plan, a fall ends it early)
``wall_time_s``         wall-clock time of a search (simulation, optimizer, store), median
``optimizer_time_s``    time spent in ``ask``/``tell`` alone, median
======================  ==============================================================

The per-seed values are in ``compare.json`` (``runs``) beside the table; ``compare.png`` shows
the best reward so far and the share of stable trials so far against the trial number, median
over seeds with the interquartile band.

Resume: a finished ``<method>-seed<k>`` directory of the same configuration is not run again; an
unfinished one is continued exactly (its stored generations are asked again from a fresh
optimizer, checked against the stored points and told the stored rewards: every method is
deterministic). So rerunning the same command after a kill, or with more seeds or methods,
only runs what is missing. A directory of another configuration is refused.

Python API: :func:`compare`; the figures of the table are :mod:`comanwalk.runs.compare_table`'s,
the figure :func:`comanwalk.figures.compare.plot_compare`; the command is
:func:`comanwalk.cli.runs.compare_command`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import pandas as pd

from comanwalk import config as cfgmod
from comanwalk.config import Config, ConfigError
from comanwalk.errors import StoreError, UsageError
from comanwalk.runs.checks import check_config, config_difference
from comanwalk.runs.compare_table import TABLE_COLUMNS, format_table, run_summary, table
from comanwalk.runs.farm import Farm
from comanwalk.runs.jobs import TrialFn
from comanwalk.runs.loop import open_store, replay, run_generations
from comanwalk.runs.meta import new_meta, now_iso, package_versions, timestamped_dir
from comanwalk.runs.progress import Progress, sayer
from comanwalk.runs.store import (
    META_FILE,
    atomic_write_json,
    is_empty_dir,
    json_safe,
    load_run,
)
from comanwalk.runs.trial import run_trial
from comanwalk.search import baselines

__all__ = [
    "COMPARE_FILE",
    "DEFAULT_SEEDS",
    "FIGURE_FILE",
    "CompareResult",
    "compare",
    "parse_methods",
    "run_dir",
]

COMPARE_FILE = "compare.json"
FIGURE_FILE = "compare.png"
COMPARE_FORMAT = "comanwalk-compare"
COMPARE_VERSION = 1

#: Default number of seeds per method.
DEFAULT_SEEDS = 5

#: What the initial uniform trials are, in the messages of :func:`check_config`.
_INITIAL = "the initial uniform trials of RLPF, TPE and MAP-Elites (lower it in the configuration)"


@dataclass
class CompareResult:
    """What :func:`compare` left in its directory."""

    directory: Path
    table: list[dict]
    runs: list[dict]
    skipped: dict[str, str]
    text: str
    trials: dict[tuple[str, int], pd.DataFrame] = field(repr=False, default_factory=dict)
    methods: list[str] = field(default_factory=list)


# ----------------------------------------------------------------------------- inputs


def parse_methods(text: str | Sequence[str]) -> list[str]:
    """``"rlpf,cmaes"`` (or a list) → known method names, duplicates dropped, order kept."""
    items = text.split(",") if isinstance(text, str) else list(text)
    names = [str(m).strip().lower() for m in items if str(m).strip()]
    if not names:
        raise UsageError(f"methods is empty; choose from {','.join(baselines.METHODS)}")
    unknown = [m for m in names if m not in baselines.METHODS]
    if unknown:
        raise UsageError(
            f"methods: unknown method {unknown[0]!r}; choose from {','.join(baselines.METHODS)}"
        )
    return list(dict.fromkeys(names))


def seed_list(cfg: Config, seeds: int | Sequence[int]) -> list[int]:
    """The seeds of the searches: a count ``K`` gives ``run.seed … run.seed + K − 1``."""
    if isinstance(seeds, bool):
        raise UsageError(f"seeds must be an integer >= 1, got {seeds!r}")
    if isinstance(seeds, int | np.integer):
        if seeds < 1:
            raise UsageError(f"seeds must be >= 1, got {seeds}")
        return [cfg.run.seed + k for k in range(int(seeds))]
    out = [int(s) for s in seeds]
    if not out or any(s < 0 for s in out) or len(set(out)) != len(out):
        raise UsageError(f"seeds must be distinct integers >= 0, got {list(seeds)}")
    return out


def run_dir(out: str | Path, method: str, seed: int) -> Path:
    """``<out>/<method>-seed<seed>``: the run directory of one search."""
    return Path(out) / f"{method}-seed{seed}"


def default_out_dir(cfg: Config, root: str | Path = "results") -> Path:
    """``results/compare-<speed>-<timestamp>`` (a numbered suffix if that exists already)."""
    return timestamped_dir(root, f"compare-{cfg.run.speed_mps:g}")


# ----------------------------------------------------------------------------- one search


@dataclass
class _Search:
    method: str
    seed: int
    cfg: Config
    directory: Path
    stored: pd.DataFrame | None = None  # rows already stored (None: a new directory)
    meta: dict | None = None

    @property
    def finished(self) -> bool:
        return self.stored is not None and len(self.stored) >= self.cfg.run.trials


def _inspect(search: _Search) -> None:
    """Validate an existing run directory of ``search`` (fills ``stored``/``meta``)."""
    d = search.directory
    if d.exists() and not d.is_dir():
        raise UsageError(f"{d} exists and is not a directory")
    if not d.exists() or is_empty_dir(d):
        return
    if not (d / META_FILE).exists():
        raise UsageError(f"{d} is not empty and holds no comanwalk run; move it away")
    run = load_run(d)
    meta = run.meta
    stored_method = (meta.get("compare") or {}).get("method")
    if stored_method is None:
        raise UsageError(f"{d} holds a learn run, not a compare search; move it away")
    if stored_method != search.method:
        raise UsageError(f"{d} holds a {stored_method} search, not {search.method}")
    try:  # into the current schema: a setting added later takes its default (as learn does)
        diff = config_difference(meta["config"], search.cfg)
    except ConfigError as exc:
        raise UsageError(f"{d}/{META_FILE}: {exc}") from None
    if diff:
        key, old, new = diff
        raise UsageError(
            f"{d} was run with {key} = {old}, now {new}; use another out_dir to compare other "
            "settings"
        )
    search.meta = meta
    search.stored = run.trials


def _new_meta(search: _Search, opt) -> dict:
    cfg = search.cfg
    versions = {**package_versions(cfg.run.backend), **baselines.library_versions(search.method)}
    info = {
        "method": search.method,
        "optimizer": baselines.settings_of(opt),
        "wall_time_s": 0.0,
        "optimizer_time_s": 0.0,
    }
    return new_meta(cfg, versions, compare=info)


def _run_search(
    search: _Search,
    get_farm: Callable[[], Farm],
    progress: TextIO | None,
    quiet: bool,
) -> tuple[pd.DataFrame, dict]:
    """Run (or continue) one search to its budget; returns its rows and ``run.json``."""
    cfg, run = search.cfg, search.cfg.run
    opt = baselines.make_optimizer(
        search.method, cfg.gait.bounds, run.trials, search.seed, run.batch, cfg.rlpf
    )
    n_stored = None if search.stored is None else len(search.stored)
    store, meta = open_store(
        search.directory,
        cfg,
        n_stored,
        lambda: _new_meta(search, opt),
        check=lambda store: replay(opt, store.trials, cfg),
    )

    def timed(meta: dict, optimizer_s: float, wall_s: float) -> dict:
        info = meta["compare"]
        info["optimizer"] = baselines.settings_of(opt)
        info["optimizer_time_s"] = float(info.get("optimizer_time_s", 0.0)) + optimizer_s
        info["wall_time_s"] = float(info.get("wall_time_s", 0.0)) + wall_s
        return {**meta, "compare": info}

    bar = Progress(
        run.trials,
        store.n_trials,
        progress,
        enabled=not quiet,
        label=f"compare {search.method} seed {search.seed}",
        speed_mps=run.speed_mps,
    )
    bar.enabled = bar.enabled and bar.tty  # live line on a terminal only; else one line a run
    try:
        meta = run_generations(opt, get_farm(), store, cfg, meta, bar, on_generation=timed)
    finally:
        bar.close()
        store.unlock()
    return store.trials, meta


# ----------------------------------------------------------------------------- the comparison


def _check_out(directory: Path) -> None:
    if directory.exists() and not directory.is_dir():
        raise UsageError(f"out_dir {directory} exists and is not a directory")
    if not directory.is_dir() or is_empty_dir(directory):
        return
    ours = (directory / COMPARE_FILE).exists() or any(
        p.is_dir() and "-seed" in p.name and (p / META_FILE).exists() for p in directory.iterdir()
    )
    if not ours:
        raise UsageError(
            f"out_dir {directory} is not empty and holds no comparison; choose another directory"
        )


def compare(
    cfg: Config,
    methods: str | Sequence[str] = baselines.METHODS,
    seeds: int | Sequence[int] = DEFAULT_SEEDS,
    out_dir: str | Path | None = None,
    *,
    trial_fn: TrialFn = run_trial,
    farm: Farm | None = None,
    client: Any = None,
    progress: TextIO | None = None,
    quiet: bool = False,
) -> CompareResult:
    """Run every (method, seed) search not already stored, then write the table and figure.

    Args:
        cfg: the configuration of every search (budget ``run.trials``, ``run.batch``, speed,
            model); ``run.seed`` is the first seed when ``seeds`` is a count.
        methods: names of :data:`comanwalk.search.baselines.METHODS` (a comma list or a sequence); a
            method whose optional library is missing is skipped (see ``skipped``).
        seeds: a count ``K`` (seeds ``run.seed … run.seed + K − 1``) or explicit seeds.
        out_dir: the comparison directory (default ``results/compare-<speed>-<timestamp>``).
        trial_fn: the workers' trial function (default the simulated trial).
        farm: an open :class:`Farm` for the same configuration to use (not closed here); by
            default one is started when the first trial is needed and closed at the end.
        client: a :class:`distributed.Client` for ``run.backend = "dask"``.
        progress: stream for progress and notes (default ``sys.stderr``).
        quiet: no progress output (notes about skipped methods are still in the result).

    Raises:
        UsageError: For a usage error (settings, methods, seeds, directories).
        StoreError: For a stored search that does not replay.
        FarmError: If the farm cannot run.
    """
    progress = sys.stderr if progress is None else progress
    say = sayer(progress, quiet)
    check_config(cfg, _INITIAL)
    methods = parse_methods(methods)
    seeds = seed_list(cfg, seeds)  # the seeds given, as a list
    directory = Path(out_dir) if out_dir is not None else default_out_dir(cfg)
    _check_out(directory)
    if farm is not None and cfgmod.comparable(farm.cfg, ignore=("run",)) != cfgmod.comparable(
        cfg, ignore=("run",)
    ):
        raise UsageError("the farm given was built for another configuration")

    active, skipped = _active_methods(methods, say)

    searches = [
        _Search(m, k, cfgmod.with_overrides(cfg, {"run": {"seed": k}}), run_dir(directory, m, k))
        for m in active
        for k in seeds
    ]
    for s in searches:
        try:
            _inspect(s)
        except StoreError as exc:
            raise UsageError(str(exc)) from None
    todo = [s for s in searches if not s.finished]
    say(
        f"comanwalk compare: {', '.join(active)} x seeds {seeds} at V_d = "
        f"{cfg.run.speed_mps:g} m/s, {cfg.run.trials} trials each (batch {cfg.run.batch}); "
        f"{len(searches) - len(todo)} of {len(searches)} searches already stored -> {directory}"
    )

    results = _run_missing(searches, cfg, farm, trial_fn, client, progress, quiet, say)
    return _write_results(directory, searches, results, cfg, active, seeds, skipped)


def _active_methods(methods: list[str], say) -> tuple[list[str], dict[str, str]]:
    """The methods whose optional library is installed, and a note for each one skipped."""
    skipped: dict[str, str] = {}
    for m in methods:
        note = baselines.missing_library(m)
        if note:
            skipped[m] = note
            say(f"comanwalk compare: skipping {note}")
    active = [m for m in methods if m not in skipped]
    if not active:
        raise UsageError(
            f"no method left to run ({', '.join(skipped)} skipped: optional libraries missing)"
        )
    return active, skipped


def _run_missing(searches, cfg, farm, trial_fn, client, progress, quiet, say) -> dict:
    """Run every unfinished search on one farm (``farm``, or one started when first needed
    and closed at the end); returns (rows, ``run.json``) of every search by (method, seed)."""
    own_farm: list[Farm] = []

    def get_farm() -> Farm:
        if farm is not None:
            return farm
        if not own_farm:
            workers = min(cfg.run.workers, cfg.run.batch)  # no more than a generation uses
            own_farm.append(Farm(cfg, workers=workers, trial_fn=trial_fn, client=client))
            # Start the workers now, so that their start-up is not timed as part of the first
            # search (Farm has no public start; loky starts on the first submit otherwise).
            start = getattr(getattr(own_farm[0], "_pool", None), "_executor", None)
            if callable(start):
                start()
        return own_farm[0]

    results: dict[tuple[str, int], tuple[pd.DataFrame, dict]] = {}
    try:
        for i, s in enumerate(searches, start=1):
            if s.finished:
                results[(s.method, s.seed)] = (s.stored, s.meta)
                continue
            n0 = 0 if s.stored is None else len(s.stored)
            verb = f"resuming at trial {n0 + 1}" if n0 else "starting"
            say(f"comanwalk compare: [{i}/{len(searches)}] {s.method} seed {s.seed}: {verb}")
            trials, meta = _run_search(s, get_farm, progress, quiet)
            results[(s.method, s.seed)] = (trials, meta)
            r = run_summary(trials, s.cfg)
            first = r["first_stable_trial"]
            say(
                f"comanwalk compare: [{i}/{len(searches)}] {s.method} seed {s.seed}: first stable "
                f"{first if first is not None else 'none'}, best {r['best_reward']:.1f}, "
                f"{r['n_stable']} stable, {r['clusters']} clusters, "
                f"{meta['compare']['wall_time_s']:.1f} s"
            )
    finally:
        for f in own_farm:
            f.close()
    return results


def _write_results(directory, searches, results, cfg, active, seeds, skipped) -> CompareResult:
    """The table and ``compare.json`` of the finished searches (``compare.png`` is drawn by
    :func:`comanwalk.figures.compare.plot_compare`, which ``comanwalk compare`` calls)."""
    runs = []
    for s in searches:
        trials, meta = results[(s.method, s.seed)]
        info = meta.get("compare") or {}
        runs.append(
            {
                "method": s.method,
                "seed": s.seed,
                "directory": s.directory.name,
                **run_summary(trials, s.cfg),
                "wall_time_s": info.get("wall_time_s"),
                "optimizer_time_s": info.get("optimizer_time_s"),
            }
        )
    rows = table(runs, active)
    text = format_table(rows, cfg.run.trials)
    frames = {key: value[0] for key, value in results.items()}
    doc = {
        "format": COMPARE_FORMAT,
        "format_version": COMPARE_VERSION,
        "created": now_iso(),
        "desired_speed_mps": cfg.run.speed_mps,
        "trials": cfg.run.trials,
        "batch": cfg.run.batch,
        "seeds": seeds,
        "methods": active,
        "skipped": skipped,
        "columns": list(TABLE_COLUMNS),
        "table": rows,
        "runs": runs,
        "config": cfgmod.to_dict(cfg),
        "figure": FIGURE_FILE,
    }
    atomic_write_json(directory / COMPARE_FILE, json_safe(doc))
    return CompareResult(directory, rows, runs, skipped, text, frames, list(active))
