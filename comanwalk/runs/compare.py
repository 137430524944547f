"""``comanwalk compare``: RLPF against baseline optimizers on the same budget, seeds and farm.

For every method (:data:`comanwalk.search.baselines.METHODS`) and every seed ``k`` a full search of
``run.trials`` trials runs in generations of ``run.batch`` through one :class:`Farm` (shared by
all searches), and is stored as a run directory ``<out>/<method>-seed<k>/`` exactly like
``comanwalk learn`` stores one: ``run.json`` (the resolved configuration with ``run.seed = k``,
plus a ``compare`` block: method, optimizer settings, library versions, search wall time) and
``trials.parquet`` (same schema; ``parent``/``noise`` null for the methods without them).
Trial ``n`` of a search seeded ``k`` gets the seed :func:`comanwalk.runs.farm.trial_seed` ``(k,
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

Python API: :func:`compare`; :func:`compare_command` is the Typer command.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import pandas as pd
import typer

from comanwalk import config as cfgmod
from comanwalk import limits
from comanwalk.config import Config, ConfigError
from comanwalk.errors import UsageError
from comanwalk.outcome.criteria import walking_mask
from comanwalk.runs import learn as lm
from comanwalk.runs.farm import Farm, TrialFn, TrialJob, trial_seed
from comanwalk.runs.store import (
    META_FILE,
    TRIALS_FILE,
    RunStore,
    StoreError,
    atomic_write_json,
    empty_frame,
    is_empty_dir,
    json_safe,
    read_meta,
    read_trials,
    write_figure,
)
from comanwalk.runs.trial import run_trial
from comanwalk.search import baselines

__all__ = [
    "COMPARE_FILE",
    "FIGURE_FILE",
    "TABLE_COLUMNS",
    "UsageError",
    "CompareResult",
    "compare",
    "compare_command",
    "format_table",
    "parse_methods",
    "plot_compare",
    "run_dir",
    "run_summary",
    "table",
]

COMPARE_FILE = "compare.json"
FIGURE_FILE = "compare.png"
COMPARE_FORMAT = "comanwalk-compare"
COMPARE_VERSION = 1

#: Columns of a table row, in order.
TABLE_COLUMNS = (
    "method",
    "seeds",
    "first_stable_trial",
    "stable_found",
    "best_reward",
    "stable_share",
    "clusters",
    "walking_share",
    "walking_clusters",
    "best_walking_cot",
    "sim_time_s",
    "wall_time_s",
    "optimizer_time_s",
)

#: Default number of seeds per method.
DEFAULT_SEEDS = 5

_COLOURS = {
    "rlpf": "#1f77b4",
    "random": "#7f7f7f",
    "cmaes": "#d62728",
    "tpe": "#2ca02c",
    "mapelites": "#9467bd",
}


@dataclass
class CompareResult:
    """What :func:`compare` left in its directory."""

    directory: Path
    table: list[dict]
    runs: list[dict]
    skipped: dict[str, str]
    text: str
    trials: dict[tuple[str, int], pd.DataFrame] = field(repr=False, default_factory=dict)


# ----------------------------------------------------------------------------- inputs


def parse_methods(text: str | Sequence[str]) -> list[str]:
    """``"rlpf,cmaes"`` (or a list) → known method names, duplicates dropped, order kept."""
    items = text.split(",") if isinstance(text, str) else list(text)
    names = [str(m).strip().lower() for m in items if str(m).strip()]
    if not names:
        raise UsageError(f"--methods is empty; choose from {','.join(baselines.METHODS)}")
    unknown = [m for m in names if m not in baselines.METHODS]
    if unknown:
        raise UsageError(
            f"--methods: unknown method {unknown[0]!r}; choose from {','.join(baselines.METHODS)}"
        )
    return list(dict.fromkeys(names))


def _seed_list(cfg: Config, seeds: int | Sequence[int]) -> list[int]:
    if isinstance(seeds, bool):
        raise UsageError(f"--seeds must be an integer >= 1, got {seeds!r}")
    if isinstance(seeds, int | np.integer):
        if seeds < 1:
            raise UsageError(f"--seeds must be >= 1, got {seeds}")
        return [cfg.run.seed + k for k in range(int(seeds))]
    out = [int(s) for s in seeds]
    if not out or any(s < 0 for s in out) or len(set(out)) != len(out):
        raise UsageError(f"seeds must be distinct integers >= 0, got {list(seeds)}")
    return out


def check_config(cfg: Config) -> None:
    """Raise :class:`UsageError` for settings no search can run with."""
    run, r = cfg.run, cfg.rlpf
    if not (math.isfinite(run.speed_mps) and run.speed_mps > 0):
        raise UsageError(f"--speed must be a finite speed > 0 m/s, got {run.speed_mps}")
    if run.trials < 1:
        raise UsageError(f"--trials must be >= 1, got {run.trials}")
    if run.trials < r.n_init:
        raise UsageError(
            f"--trials ({run.trials}) must be >= rlpf.n_init ({r.n_init}), the initial uniform "
            "trials of RLPF, TPE and MAP-Elites (lower it in a --config file)"
        )
    if run.batch > r.n_init:
        raise UsageError(
            f"run.batch ({run.batch}) must not exceed rlpf.n_init ({r.n_init}): the first "
            "generation is drawn uniformly"
        )
    if run.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {run.workers}")
    try:
        lm.check_config(cfg)
    except UsageError as exc:
        raise UsageError(str(exc)) from None


def run_dir(out: str | Path, method: str, seed: int) -> Path:
    """``<out>/<method>-seed<seed>``: the run directory of one search."""
    return Path(out) / f"{method}-seed{seed}"


def default_out_dir(cfg: Config, root: str | Path = "results") -> Path:
    """``results/compare-<speed>-<timestamp>`` (a numbered suffix if that exists already)."""
    return lm.timestamped_dir(root, f"compare-{cfg.run.speed_mps:g}")


def _seed_cfg(cfg: Config, seed: int) -> Config:
    return cfgmod.with_overrides(cfg, {"run": {"seed": seed}})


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
    meta = read_meta(d)
    stored_method = (meta.get("compare") or {}).get("method")
    if stored_method is None:
        raise UsageError(f"{d} holds a learn run, not a compare search; move it away")
    if stored_method != search.method:
        raise UsageError(f"{d} holds a {stored_method} search, not {search.method}")
    try:  # into the current schema: a setting added later takes its default (as learn does)
        then = cfgmod.comparable(meta["config"])
    except cfgmod.ConfigError as exc:
        raise UsageError(f"{d}/{META_FILE}: {exc}") from None
    now = cfgmod.comparable(search.cfg)
    diff = cfgmod.first_difference(then, now)
    if diff:
        old, new = (json.dumps(cfgmod.lookup(x, diff)) for x in (then, now))
        raise UsageError(
            f"{d} was run with {diff} = {old}, now {new}; use another --out to compare other "
            "settings"
        )
    search.meta = meta
    search.stored = read_trials(d)


def _replay(opt, trials: pd.DataFrame, cfg: Config) -> None:
    """Rebuild a fresh optimizer from stored rows (ask the stored sizes, check, tell)."""
    n = len(trials)
    sizes = [len(g) for _, g in trials.groupby("generation", sort=True)]
    expected, done = [], 0
    while done < n:
        expected.append(min(cfg.run.batch, cfg.run.trials - done))
        done += expected[-1]
    if sizes != expected:
        raise StoreError(f"the stored generations have {sizes} trials, batch gives {expected}")
    for _, g in trials.groupby("generation", sort=True):
        thetas = opt.ask(len(g))
        stored = g[list(cfg.gait.parameter_names)].to_numpy(dtype=float)
        first = int(g["trial"].iloc[0])
        if not np.array_equal(thetas, stored):
            raise StoreError(f"replay differs from the store at generation of trial {first}")
        for k, (_, row) in enumerate(g.iterrows()):
            parent = None if pd.isna(row["parent"]) else int(row["parent"])
            if parent != opt.last_parents[k] or int(row["seed"]) != trial_seed(
                cfg.run.seed, int(row["trial"])
            ):
                raise StoreError(f"replay differs from the store at trial {int(row['trial'])}")
        opt.tell(thetas, g["reward"].to_numpy(dtype=float))


def _meta_for(search: _Search, opt, n_before: int) -> dict:
    cfg = search.cfg
    versions = {**lm.package_versions(cfg.run.backend), **baselines.library_versions(search.method)}
    return {
        "config": cfgmod.to_dict(cfg),
        "seed": cfg.run.seed,
        "desired_speed_mps": cfg.run.speed_mps,
        "trials": cfg.run.trials,
        "started": lm.now_iso(),
        "versions": versions,
        "git": lm.git_state(),
        "columns": f"see comanwalk.runs.store ({TRIALS_FILE})",
        "sessions": [lm.session_record(cfg, n_before)],
        "compare": {
            "method": search.method,
            "optimizer": baselines.settings_of(opt),
            "wall_time_s": 0.0,
            "optimizer_time_s": 0.0,
        },
    }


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
    if search.stored is not None:
        store = RunStore.open(search.directory)
        store.lock()
        try:
            if store.n_trials != len(search.stored):
                raise StoreError(f"{search.directory} changed since it was checked")
            store.cleanup_temp_files()
            _replay(opt, store.trials, cfg)
        except BaseException:
            store.unlock()
            raise
        meta = dict(store.meta)
        meta["sessions"] = [*meta.get("sessions", []), lm.session_record(cfg, store.n_trials)]
        store.write_meta(meta)
    else:
        meta = _meta_for(search, opt, 0)
        store = RunStore.create(search.directory, lm.progress_meta(meta, empty_frame(), cfg))
    info = meta["compare"]
    bar = lm.Progress(run.trials, store.n_trials, progress, enabled=not quiet)
    bar.enabled = bar.enabled and bar.tty  # live line on a terminal only; else one line a run
    try:
        farm = get_farm()
        while opt.n_asked < run.trials:
            t0 = time.monotonic()
            n = min(run.batch, run.trials - opt.n_asked)
            thetas = opt.ask(n)
            parents, noises = list(opt.last_parents), list(opt.last_noise)
            t_opt = time.monotonic() - t0
            first = opt.n_asked - n + 1
            jobs = [
                TrialJob.from_theta(
                    t, th, cfg.gait.parameter_names, run.speed_mps, trial_seed(run.seed, t)
                )
                for t, th in enumerate(thetas, start=first)
            ]
            records = farm.run(jobs)
            rewards = np.array([float(r["reward"]) for r in records])
            t1 = time.monotonic()
            opt.tell(thetas, rewards)
            t_opt += time.monotonic() - t1
            generation = store.n_generations + 1
            store.append(lm.stored_rows(jobs, records, generation, parents, noises))
            info["optimizer"] = baselines.settings_of(opt)
            info["optimizer_time_s"] = float(info.get("optimizer_time_s", 0.0)) + t_opt
            info["wall_time_s"] = float(info.get("wall_time_s", 0.0)) + time.monotonic() - t0
            meta["compare"] = info
            meta = lm.progress_meta(meta, store.trials, cfg)
            store.write_meta(meta)
            bar.update(store.trials)
    finally:
        bar.close()
        store.unlock()
    return store.trials, meta


# ----------------------------------------------------------------------------- summaries


def run_summary(trials: pd.DataFrame, cfg: Config) -> dict:
    """The per-search figures of the table (see the module docstring) from its stored rows."""
    from comanwalk.search.clusters import find_clusters

    names = cfg.gait.parameter_names
    n = len(trials)
    stable = lm.stable_mask(trials) if n else np.zeros(0, dtype=bool)
    rewards = trials["reward"].to_numpy(dtype=float)
    out: dict[str, Any] = {
        "trials": n,
        "first_stable_trial": int(trials["trial"].to_numpy()[stable][0]) if stable.any() else None,
        "n_stable": int(stable.sum()),
        "stable_share": float(stable.mean()) if n else None,
        "best_reward": float(rewards.max()) if n else None,
        "best_trial": int(trials["trial"].iloc[int(np.argmax(rewards))]) if n else None,
        "best_stable": bool(stable[int(np.argmax(rewards))]) if n else None,
    }
    if n:
        b = trials.iloc[int(np.argmax(rewards))]
        out["best_theta"] = [float(b[n]) for n in names]

    def clusters_of(mask):
        st = trials[mask]
        return find_clusters(
            st[list(names)].to_numpy(dtype=float).reshape(-1, len(names)),
            cfg.gait.bounds,
            rewards=st["reward"].to_numpy(dtype=float),
            trial_ids=st["trial"].to_numpy(dtype=int),
        )

    clusters = clusters_of(stable)
    out["clusters"] = len(clusters)
    out["cluster_centres"] = [list(c.centre) for c in clusters]
    # What a researcher picks from: the gaits that really walk, and the cheapest of them.
    walking = walking_mask(trials) if n else np.zeros(0, dtype=bool)
    out["n_walking"] = int(walking.sum())
    out["walking_share"] = float(walking.mean()) if n else None
    out["walking_clusters"] = len(clusters_of(walking))
    cot = trials["cost_of_transport"].to_numpy(dtype=float)[walking]
    cot = cot[np.isfinite(cot)]
    out["best_walking_cot"] = float(cot.min()) if cot.size else None
    out["sim_time_s"] = float(np.nansum(trials["sim_time_s"].to_numpy(dtype=float)))
    return out


def _median(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.median(vals)) if vals else None


def _median_first(values: Sequence[int | None]) -> float | None:
    """Median trial of the first stable gait, a search that found none counting as +∞."""
    if not values:
        return None
    m = float(np.median([math.inf if v is None else v for v in values]))
    return None if math.isinf(m) else m


def table(runs: Sequence[dict], methods: Sequence[str]) -> list[dict]:
    """One row per method (in ``methods`` order) from per-search summaries."""
    rows = []
    for method in methods:
        mine = [r for r in runs if r["method"] == method]
        if not mine:
            continue
        rows.append(
            {
                "method": method,
                "seeds": len(mine),
                "first_stable_trial": _median_first([r["first_stable_trial"] for r in mine]),
                "stable_found": sum(r["first_stable_trial"] is not None for r in mine),
                "best_reward": _median([r["best_reward"] for r in mine]),
                "stable_share": _median([r["stable_share"] for r in mine]),
                "clusters": _median([r["clusters"] for r in mine]),
                "walking_share": _median([r.get("walking_share") for r in mine]),
                "walking_clusters": _median([r.get("walking_clusters") for r in mine]),
                "best_walking_cot": _median([r.get("best_walking_cot") for r in mine]),
                "sim_time_s": _median([r.get("sim_time_s") for r in mine]),
                "wall_time_s": _median([r["wall_time_s"] for r in mine]),
                "optimizer_time_s": _median([r["optimizer_time_s"] for r in mine]),
            }
        )
    return rows


def format_table(rows: Sequence[dict], budget: int) -> str:
    """The table as aligned text (medians over seeds)."""

    def num(v, fmt):
        return "-" if v is None else format(v, fmt)

    head = (
        "method",
        "seeds",
        "first stable",
        "best reward",
        "stable share",
        "clusters",
        "walking",
        "walk clusters",
        "best CoT walking",
        "sim time",
        "wall time",
        "optimizer",
    )
    body = []
    for r in rows:
        first = r["first_stable_trial"]
        first_txt = f">{budget}" if first is None else f"{first:g}"
        body.append(
            (
                r["method"],
                str(r["seeds"]),
                f"{first_txt} ({r['stable_found']}/{r['seeds']})",
                num(r["best_reward"], ".1f"),
                num(r["stable_share"], ".2f"),
                num(r["clusters"], "g"),
                num(r["walking_share"], ".2f"),
                num(r["walking_clusters"], "g"),
                num(r["best_walking_cot"], ".3f"),
                "-" if r["sim_time_s"] is None else f"{r['sim_time_s']:.0f} s",
                "-" if r["wall_time_s"] is None else f"{r['wall_time_s']:.1f} s",
                "-" if r["optimizer_time_s"] is None else f"{r['optimizer_time_s']:.2f} s",
            )
        )
    widths = [max(len(x) for x in col) for col in zip(head, *body, strict=True)]
    lines = [
        "  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip()
        for line in (head, *body)
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


# ----------------------------------------------------------------------------- figure


def _curves(trials: dict[tuple[str, int], pd.DataFrame], methods) -> dict:
    """Per method: trial numbers and (median, q25, q75) of best-so-far reward and stable share."""
    out = {}
    for method in methods:
        frames = [df for (m, _), df in sorted(trials.items()) if m == method and len(df)]
        if not frames:
            continue
        n = min(len(df) for df in frames)
        best = np.array([np.maximum.accumulate(df["reward"].to_numpy(float)[:n]) for df in frames])
        share = np.array([np.cumsum(lm.stable_mask(df)[:n]) / np.arange(1, n + 1) for df in frames])
        out[method] = {
            "trial": np.arange(1, n + 1),
            "best": np.percentile(best, [50, 25, 75], axis=0),
            "share": np.percentile(share, [50, 25, 75], axis=0),
            "seeds": len(frames),
        }
    return out


def plot_compare(
    trials: dict[tuple[str, int], pd.DataFrame],
    methods: Sequence[str],
    cfg: Config,
    out: str | Path | None = None,
) -> dict:
    """Best reward so far and stable share so far against trial number, per method.

    Median over seeds with the interquartile band; the dashed line is the stability threshold
    ``c1`` of eq. (4) (a reward above it did not fall). Returns the plotted curves.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    curves = _curves(trials, methods)
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax_best, ax_share = fig.subplots(1, 2)
    for method, c in curves.items():
        colour = _COLOURS.get(method)
        label = f"{method} ({c['seeds']} seed{'s' if c['seeds'] != 1 else ''})"
        for ax, key in ((ax_best, "best"), (ax_share, "share")):
            med, lo, hi = c[key]
            ax.plot(c["trial"], med, color=colour, label=label, lw=1.6)
            if c["seeds"] > 1:
                ax.fill_between(c["trial"], lo, hi, color=colour, alpha=0.18, lw=0)
    if cfg.reward.reading == "additive":
        ax_best.axhline(cfg.reward.c1, color="#444444", ls="--", lw=0.8, label="stable (R > c1)")
    ax_best.set(
        xlabel="trial",
        ylabel="best reward so far (eq. 4)",
        title=f"best reward so far, V_d = {cfg.run.speed_mps:g} m/s",
    )
    ax_share.set(
        xlabel="trial", ylabel="share of stable trials so far", title="stable trials", ylim=(0, 1)
    )
    for ax in (ax_best, ax_share):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    fig.text(0.01, 0.01, "median over seeds, band: 25-75 %", fontsize=7, color="#444444")
    if out is not None:
        write_figure(fig, out, dpi=120)
    return curves


# ----------------------------------------------------------------------------- the comparison


def _check_out(directory: Path) -> None:
    if directory.exists() and not directory.is_dir():
        raise UsageError(f"--out {directory} exists and is not a directory")
    if not directory.is_dir() or is_empty_dir(directory):
        return
    ours = (directory / COMPARE_FILE).exists() or any(
        p.is_dir() and "-seed" in p.name and (p / META_FILE).exists() for p in directory.iterdir()
    )
    if not ours:
        raise UsageError(
            f"--out {directory} is not empty and holds no comparison; choose another directory"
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
    say = (
        (lambda msg: None)
        if quiet
        else (lambda msg: (progress.write(msg + "\n"), progress.flush()))
    )
    check_config(cfg)
    methods = parse_methods(methods)
    seed_list = _seed_list(cfg, seeds)
    directory = Path(out_dir) if out_dir is not None else default_out_dir(cfg)
    _check_out(directory)
    if farm is not None and cfgmod.comparable(farm.cfg, ignore=("run",)) != cfgmod.comparable(
        cfg, ignore=("run",)
    ):
        raise UsageError("the farm given was built for another configuration")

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

    searches = [
        _Search(m, k, _seed_cfg(cfg, k), run_dir(directory, m, k))
        for m in active
        for k in seed_list
    ]
    for s in searches:
        try:
            _inspect(s)
        except StoreError as exc:
            raise UsageError(str(exc)) from None
    todo = [s for s in searches if not s.finished]
    say(
        f"comanwalk compare: {', '.join(active)} x seeds {seed_list} at V_d = "
        f"{cfg.run.speed_mps:g} m/s, {cfg.run.trials} trials each (batch {cfg.run.batch}); "
        f"{len(searches) - len(todo)} of {len(searches)} searches already stored -> {directory}"
    )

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
    plot_compare(frames, active, cfg, directory / FIGURE_FILE)
    doc = {
        "format": COMPARE_FORMAT,
        "format_version": COMPARE_VERSION,
        "created": lm.now_iso(),
        "desired_speed_mps": cfg.run.speed_mps,
        "trials": cfg.run.trials,
        "batch": cfg.run.batch,
        "seeds": seed_list,
        "methods": active,
        "skipped": skipped,
        "columns": list(TABLE_COLUMNS),
        "table": rows,
        "runs": runs,
        "config": cfgmod.to_dict(cfg),
        "figure": FIGURE_FILE,
    }
    atomic_write_json(directory / COMPARE_FILE, json_safe(doc))
    return CompareResult(directory, rows, runs, skipped, text, frames)


# ----------------------------------------------------------------------------- the command


def compare_command(
    speed: float | None = typer.Option(
        None, "--speed", help="Desired walking speed V_d in m/s (required unless --config)."
    ),
    trials: int | None = typer.Option(
        None, "--trials", help="Trial budget of every search (default 120)."
    ),
    seeds: int = typer.Option(
        DEFAULT_SEEDS, "--seeds", help="Seeds per method: run.seed, run.seed + 1, ..."
    ),
    out: Path | None = typer.Option(
        None, "--out", help="Comparison directory (default results/compare-<speed>-<timestamp>)."
    ),
    methods: str = typer.Option(
        ",".join(baselines.METHODS), "--methods", help="Comma-separated methods to compare."
    ),
    workers: int | None = typer.Option(None, "--workers", help="Worker processes (default 2)."),
    config: Path | None = typer.Option(
        None, "--config", help="TOML configuration, e.g. experiments/coman_0.05mps.toml."
    ),
    quiet: bool = typer.Option(False, "--quiet", help="Print only the table."),
    servo: str | None = typer.Option(None, "--servo", help=cfgmod.SERVO_HELP),
):
    """Compare RLPF with baselines on the same budget, seeds and farm; rerun to continue."""
    with lm.rerun_to_continue(out):
        try:
            if speed is not None:
                try:
                    limits.check_range("--speed", speed, 0.0, limits.MAX_SPEED_MPS, "m/s")
                except ValueError as exc:
                    raise UsageError(str(exc)) from None
            if config is not None:
                base = cfgmod.load(config)
            elif speed is None:
                raise UsageError("--speed is required (or give --config FILE)")
            else:
                base = Config()
            run_over = {"speed_mps": speed, "trials": trials, "workers": workers}
            cfg = cfgmod.with_overrides(
                base, {"run": {k: v for k, v in run_over.items() if v is not None}}
            )
            cfg = cfgmod.with_servo(cfg, servo)
            chosen = parse_methods(methods)
            if seeds < 1:
                raise UsageError(f"--seeds must be >= 1, got {seeds}")
            result = compare(cfg, chosen, seeds, out, progress=sys.stderr, quiet=quiet)
        except (UsageError, ConfigError):
            raise  # one stderr line, exit 2 (comanwalk.cli.common.guard)
    if quiet:  # otherwise compare() has said it already
        for note in result.skipped.values():
            typer.echo(f"comanwalk compare: skipping {note}", err=True)
    typer.echo(result.text)
    typer.echo(f"stored in {result.directory} ({COMPARE_FILE}, {FIGURE_FILE})")
