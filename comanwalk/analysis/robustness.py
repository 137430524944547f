"""Do the stable gaits of a run survive the model changes a researcher worries about? (issue 8)

``comanwalk robustness RUN_DIR`` re-simulates stable gaits of a run — trial N, or the top K
stable trials by reward with distinct clusters preferred (the best trial of each cluster of
stable gaits first, best cluster first, then the next best stable trials) — under each
*variant* of the run's stored configuration and prints a table gait × variant:

``walks``
    outcome ``walk`` of :mod:`comanwalk.outcome.criteria` (every landed foot within 1 cm of its
    planned foothold, swing feet off the ground): the gaits of ``report --walking-only``;
``creeps``
    stable but not walking: the criteria's ``creep`` or ``shuffle`` (a foothold more than
    1 cm off, or a swing foot that stays down);
``falls``
    fell (``infeasible`` and ``failed`` are shown as such),

each with the achieved speed V. ``robustness.json`` holds every record; ``robustness.png``
is the table as a figure.

Variants
--------
A variant is declarative (:class:`Variant`): a name, a nested dict of config overrides applied
to the run's configuration with :func:`comanwalk.config.with_overrides`, and a description.
Two optional fields cover what a plain override cannot say:

* ``push`` and ``push_at_swing`` — a push (fx, fy, fz [N, world frame], duration [s]) on the
  Waist, centred on the middle of swing ``push_at_swing`` of each gait's own plan (1-based,
  clipped to the last swing), so every gait is pushed in the same phase; it becomes the
  gait's ``sim.pushes`` entry;
* ``max_timestep_s`` — the variant runs at a physics step of at most this (and the step budget
  ``sim.max_steps`` is scaled to the same simulated time).

To add one, append to :data:`VARIANTS` (or pass your own list to :func:`evaluate_robustness`)::

    Variant("kp_800", {"sim": {"actuators": {"kp_nm_per_rad": 800.0}}}, "motor K_p = 800")

A variant whose resolved configuration equals the baseline's (e.g. ``no_camera_staff`` on a
run without the staff) is not simulated again: it shows the baseline's results.

The default list (:data:`VARIANTS`): the spring K_s at the source's 390 and 415 N·m/rad (our
default is 400), with and without the Xtion camera staff, ground stiffness K_G 1.5e5 (Table 1)
and 1e6 N/m, friction μ 0.6 / 0.8 / 1.0 (default 0.9), the 0.0793 m sole planned for and
not planned for, a 20-step walk, and a sagittal and a lateral push at mid-swing of the second
step.

Stiff ground and the timestep (measured, this model): standing 3 s with K_G = 1e6 N/m at
0.25 ms, the summed vertical contact force over the last second has a standard deviation of
6.5e-5 of the weight (1.1e-5 at K_G = 1.5e5), the same order as at 0.125 ms (4.6e-5); the
10 cm / 0.06 m and 3 cm / 0.05 m gaits at 0.05 m/s give the same V to 1e-5 m/s and the same
footholds to 0.01 mm at 0.25 and 0.125 ms. At 0.5 ms it chatters at 154 % of the weight and
the 10 cm gait falls. The default 0.25 ms is therefore stable; ``ground_k_1e6`` caps the step
at 0.25 ms for runs configured coarser (e.g. shortened test runs at 0.5 ms).

Sole height: the reference data lists three ankle-to-sole heights (0.090 m URDF box,
0.0793 m Robotran contact points, 0.0932 m CAD mesh). ``sole_0.079`` plans and simulates the
0.0793 m sole (``sim.sole_height_m``, which the planner follows); ``sole_0.079_unplanned``
keeps the plan of the 0.090 m sole (``gait.sole_height_m``) on a robot whose sole is 0.0793 m:
what happens if the model's foot is wrong.

Pushes use ``sim.pushes`` of :class:`comanwalk.sim.world.SimConfig` (timed forces on the Waist).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np
import pandas as pd
import typer

from comanwalk import config as cfgmod
from comanwalk.analysis.sensitivity import passes
from comanwalk.config import Config, ConfigError
from comanwalk.errors import StoreError, UsageError
from comanwalk.runs.store import load_run
from comanwalk.search.clusters import find_clusters

if TYPE_CHECKING:
    from comanwalk.figures import kit
    from comanwalk.runs.farm import TrialFn

__all__ = [
    "NOT_DONE",
    "OUTCOMES",
    "VARIANTS",
    "Gait",
    "UsageError",
    "RobustnessResult",
    "Variant",
    "VariantTrial",
    "changes",
    "classify",
    "evaluate_robustness",
    "format_table",
    "plot_robustness",
    "push_available",
    "push_start_time",
    "resolve_variant",
    "robustness_command",
    "select_gaits",
]

JSON_FILE = "robustness.json"
FIGURE_FILE = "robustness.png"

#: Cell values of the table, from best to worst.
OUTCOMES = ("walks", "creeps", "falls", "infeasible", "failed")
#: Outcomes in which the gait survives the variant.
SURVIVES = ("walks", "creeps")


@dataclass(frozen=True)
class Variant:
    """A model change to re-evaluate the gaits under (see the module docstring).

    Attributes:
        name: short name (a table column).
        overrides: nested dict for :func:`comanwalk.config.with_overrides`.
        description: one line for the user.
        push: (fx_n, fy_n, fz_n, duration_s) of a push on the Waist, world frame; None: none.
        push_at_swing: centre the push on the middle of this swing (1-based) of each gait's
            plan.
        max_timestep_s: run at a physics step of at most this [s] (``sim.max_steps`` scaled
            to the same simulated time); ``None``: the run's step.
        offsets: dotted key → amount added to the run's value after the overrides (e.g.
            ``{"gait.pattern.com_height_m": -0.0107}``), for changes relative to the run.
    """

    name: str
    overrides: Mapping[str, Any]
    description: str
    push: tuple[float, float, float, float] | None = None
    push_at_swing: int | None = None
    max_timestep_s: float | None = None
    offsets: Mapping[str, float] = field(default_factory=dict)


#: The reference data's other ankle-to-sole height (Robotran contact points) [m].
SOLE_HEIGHT_ROBOTRAN_M = 0.0793
#: Push of the default push variants: 30 N for 0.1 s (3 N·s, a CoM velocity change of
#: 0.095 m/s on the 31.5 kg robot), centred on the middle of the second swing. Measured on the
#: 10.4 cm / 6.5 cm gait at 0.05 m/s (0.1 s pushes): forward, 10 N walks, 20 N puts a foothold
#: 1.0 cm off, 30 N creeps (3 cm), 40 N falls; outward (+y) 80 N walks, 160 N falls; inward
#: (−y) 40 N walks, 80 N falls.
PUSH_FORCE_N = 30.0
PUSH_DURATION_S = 0.1

#: The default variants, in table order.
VARIANTS: tuple[Variant, ...] = (
    Variant("baseline", {}, "the run's stored configuration"),
    Variant(
        "spring_390",
        {"sim": {"actuators": {"spring_stiffness_nm_per_rad": 390.0}}},
        "series spring K_s = 390 N·m/rad (the C simulator's value; default 400)",
    ),
    Variant(
        "spring_415",
        {"sim": {"actuators": {"spring_stiffness_nm_per_rad": 415.0}}},
        "series spring K_s = 415 N·m/rad (the theoretical value; default 400)",
    ),
    Variant(
        "no_camera_staff",
        {"sim": {"camera_staff": False}},
        "without the Xtion camera staff (31.46 kg)",
    ),
    Variant(
        "camera_staff",
        {"sim": {"camera_staff": True}},
        "with the Xtion camera staff mounted (32.05 kg)",
    ),
    Variant(
        "ground_k_1.5e5",
        {"sim": {"ground": {"normal_stiffness_n_per_m": 1.5e5}}},
        "ground normal stiffness K_G = 1.5e5 N/m (Table 1)",
    ),
    Variant(
        "ground_k_1e6",
        {"sim": {"ground": {"normal_stiffness_n_per_m": 1.0e6}}},
        "ground normal stiffness K_G = 1e6 N/m (a stiff floor; physics step at most 0.25 ms)",
        max_timestep_s=0.00025,
    ),
    Variant(
        "mu_0.6",
        {"sim": {"ground": {"friction_coefficient": 0.6}}},
        "friction coefficient μ = 0.6 (default 0.9)",
    ),
    Variant(
        "mu_0.8",
        {"sim": {"ground": {"friction_coefficient": 0.8}}},
        "friction coefficient μ = 0.8",
    ),
    Variant(
        "mu_1.0",
        {"sim": {"ground": {"friction_coefficient": 1.0}}},
        "friction coefficient μ = 1.0",
    ),
    Variant(
        "sole_0.079",
        {"sim": {"sole_height_m": SOLE_HEIGHT_ROBOTRAN_M}},
        "ankle-to-sole height 0.0793 m (the Robotran contact points; URDF 0.090 m), planned for "
        "it with the same leg posture: the CoM height z_c lowered by the 10.7 mm difference",
        offsets={"gait.pattern.com_height_m": SOLE_HEIGHT_ROBOTRAN_M - 0.09},
    ),
    Variant(
        "sole_0.079_unplanned",
        {"sim": {"sole_height_m": SOLE_HEIGHT_ROBOTRAN_M}, "gait": {"sole_height_m": 0.09}},
        "the gait planned for the URDF's 0.090 m sole on a robot whose sole is 0.0793 m (a "
        "model mismatch: the same joint references, the robot 10.7 mm lower than planned)",
    ),
    Variant(
        "walk_20_steps",
        {"gait": {"n_steps": 20}, "sim": {"max_steps": 800_000}},
        "a 20-step walk instead of 4 (step budget 800 000 steps: 200 s at 0.25 ms)",
    ),
    Variant(
        "push_sagittal",
        {},
        f"a forward push of {PUSH_FORCE_N:g} N for {PUSH_DURATION_S:g} s on the Waist at "
        "mid-swing of the second step",
        push=(PUSH_FORCE_N, 0.0, 0.0, PUSH_DURATION_S),
        push_at_swing=2,
    ),
    Variant(
        "push_lateral",
        {},
        f"a leftward (+y) push of {PUSH_FORCE_N:g} N for {PUSH_DURATION_S:g} s on the Waist at "
        "mid-swing of the second step (with the default first swing left, the left foot is the "
        "stance foot then: the push is outward, over its edge)",
        push=(0.0, PUSH_FORCE_N, 0.0, PUSH_DURATION_S),
        push_at_swing=2,
    ),
)

#: Variants asked for but not implemented, with the reason (none at present).
NOT_DONE: dict[str, str] = {}


def push_available() -> bool:
    """Whether :class:`comanwalk.sim.world.SimConfig` has the push fields the push variants need."""
    from comanwalk.sim.config import SimConfig

    return "pushes" in {f.name for f in dataclasses.fields(SimConfig)}


# --------------------------------------------------------------------------------------------
# Resolving a variant
# --------------------------------------------------------------------------------------------


def _leaves(d: Mapping, prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, Mapping):
            out.update(_leaves(v, key))
        else:
            out[key] = v
    return out


def changes(base: Config, cfg: Config) -> dict[str, tuple[Any, Any]]:
    """Dotted keys whose value differs between two configurations: ``{key: (base, cfg)}``."""
    a, b = _leaves(cfgmod.to_dict(base)), _leaves(cfgmod.to_dict(cfg))
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def resolve_variant(base: Config, variant: Variant) -> tuple[Config, list[str]]:
    """The variant's configuration (before any per-gait push time) and notes on it.

    Raises:
        ConfigError: the overrides are not valid for this version (e.g. no push support).
    """
    cfg = cfgmod.with_overrides(base, dict(variant.overrides))
    notes = []
    for key, delta in variant.offsets.items():
        *path, leaf = key.split(".")
        node = cfgmod.to_dict(cfg)
        for k in path:
            node = node.get(k) if isinstance(node, dict) else None
        if not isinstance(node, dict) or not isinstance(node.get(leaf), int | float):
            raise ConfigError(f"variant {variant.name}: {key} is not a numeric setting")
        value = float(node[leaf]) + float(delta)
        nested: dict = {leaf: value}
        for k in reversed(path):
            nested = {k: nested}
        cfg = cfgmod.with_overrides(cfg, nested)
        if leaf in cfg.gait.extra_parameters:
            notes.append(f"{key} is searched: each gait's own value is used, not the offset")
        else:
            notes.append(f"{key} = {value:.4g}")
    if variant.max_timestep_s is not None and cfg.sim.timestep_s > variant.max_timestep_s:
        scale = cfg.sim.timestep_s / variant.max_timestep_s
        notes.append(
            f"physics step {cfg.sim.timestep_s * 1e3:g} ms → {variant.max_timestep_s * 1e3:g} ms "
            f"(numerically unstable coarser), step budget × {scale:g}"
        )
        cfg = cfgmod.with_overrides(
            cfg,
            {
                "sim": {
                    "timestep_s": variant.max_timestep_s,
                    "max_steps": int(math.ceil(cfg.sim.max_steps * scale)),
                }
            },
        )
    return cfg, notes


def push_start_time(
    step_size_m: float,
    sway_m: float,
    speed_mps: float,
    cfg: Config,
    swing: int,
    duration_s: float = 0.0,
) -> float | None:
    """Start [s, plan clock] of a push of ``duration_s`` centred on the middle of swing
    ``swing`` (1-based, clipped to the last) of the gait's plan; None if no plan."""
    from comanwalk.gait.pattern import PatternError, make_pattern

    try:
        pat = make_pattern(
            step_size_m, sway_m, speed_mps, n_steps=cfg.gait.n_steps, cfg=cfg.gait.pattern
        )
    except (PatternError, ValueError):
        return None
    if not pat.swings:
        return None
    _, t0, t1 = pat.swings[min(max(swing, 1), len(pat.swings)) - 1]
    return max(0.0, 0.5 * (t0 + t1) - 0.5 * float(duration_s))


@dataclass(frozen=True)
class VariantTrial:
    """A farm trial function that runs each job under its own configuration.

    A :class:`comanwalk.runs.farm.Farm` sends every job the farm's one configuration; this
    callable (picklable: plain data and a module-level function) carries the configurations of
    all variants and picks the job's by the job's ``seed``, which :func:`evaluate_robustness`
    sets to the index into ``configs`` (the simulation is deterministic: the seed is only
    recorded, never used).

    Attributes:
        configs: one configuration per job key.
        pushes: per job key, None or (push_at_swing, (fx_n, fy_n, fz_n, duration_s)).
        trial_fn: the underlying trial function (:func:`comanwalk.runs.trial.run_trial`).
    """

    configs: tuple[Config, ...]
    pushes: tuple
    trial_fn: Any = None

    def __call__(self, step_size_m, sway_m, speed_mps, cfg, seed=None, extra=None) -> dict:
        from comanwalk.runs.trial import run_trial

        key = int(seed)
        vcfg = self.configs[key]
        if extra:  # the gait's searched extra parameters (the push timing depends on them)
            vcfg = dataclasses.replace(vcfg, gait=vcfg.gait.with_values(extra))
        push = self.pushes[key]
        if push is not None:
            swing, (fx, fy, fz, dur) = push
            t = push_start_time(step_size_m, sway_m, speed_mps, vcfg, swing, dur)
            if t is not None:
                vcfg = cfgmod.with_overrides(vcfg, {"sim": {"pushes": [[t, fx, fy, fz, dur]]}})
        fn = self.trial_fn or run_trial
        return fn(step_size_m, sway_m, speed_mps, vcfg, seed=seed)


# --------------------------------------------------------------------------------------------
# Gaits and outcomes
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Gait:
    """A stored gait to re-evaluate.

    Attributes:
        trial: its trial number; step_size_m, lateral_sway_m: θ [m].
        cluster: its cluster of stable gaits (−1: none, e.g. a --trial that fell).
        reward: its stored reward; stored_outcome: :func:`classify` of the stored row.
        extra: ``(name, value)`` of the run's searched extra gait parameters (none for the
            paper's 2-D search).
    """

    trial: int
    step_size_m: float
    lateral_sway_m: float
    cluster: int
    reward: float
    stored_outcome: str
    extra: tuple[tuple[str, float], ...] = ()

    @property
    def label(self) -> str:
        c = f"C{self.cluster}" if self.cluster >= 0 else "--"
        return (
            f"trial {self.trial} {c} {self.step_size_m * 100:.1f}/{self.lateral_sway_m * 100:.1f}"
        )


def classify(rec: Mapping) -> str:
    """``walks`` / ``creeps`` / ``falls`` / ``infeasible`` / ``failed`` (see the module doc)."""
    status = rec.get("status", "ok")
    if status == "infeasible":
        return "infeasible"
    if status in ("failed", "timeout"):
        return "failed"
    if not passes(rec, "stable"):
        return "falls"
    return "walks" if passes(rec, "walking") else "creeps"


def select_gaits(
    df: pd.DataFrame,
    bounds,
    *,
    trial: int | None = None,
    top: int = 5,
    eps: float = 0.08,
    min_samples: int = 1,
    names: Sequence[str] = ("step_size_m", "lateral_sway_m"),
) -> list[Gait]:
    """Trial ``trial``, or the top ``top`` stable trials by reward, distinct clusters first.

    The best trial of each cluster of stable gaits comes first (best cluster first), then the
    remaining stable trials by reward (ties: smaller trial number); a θ already chosen is not
    chosen twice.

    Raises:
        UsageError: no such trial, or no stable trial.
    """
    stable = (~df["fell"].to_numpy(dtype=bool)) & (df["status"].to_numpy(dtype=object) == "ok")
    trials = df["trial"].to_numpy(dtype=int)
    points = df[list(names)].to_numpy(dtype=float)  # step size, sway, then the extras
    step, sway = points[:, 0], points[:, 1]
    reward = df["reward"].to_numpy(dtype=float)
    label = np.full(len(df), -1, dtype=int)
    clusters = []
    if stable.any():
        clusters = find_clusters(
            points[stable],
            bounds,
            rewards=reward[stable],
            trial_ids=trials[stable],
            eps=eps,
            min_samples=min_samples,
        )
        row = {t: i for i, t in enumerate(trials)}
        for c in clusters:
            label[[row[t] for t in c.members]] = c.label

    def gait(i: int) -> Gait:
        rec = df.iloc[i].to_dict()
        return Gait(
            int(trials[i]),
            float(step[i]),
            float(sway[i]),
            int(label[i]),
            float(reward[i]),
            classify(rec),
            tuple((n, float(v)) for n, v in zip(names[2:], points[i, 2:], strict=True)),
        )

    if trial is not None:
        hits = np.flatnonzero(trials == int(trial))
        if hits.size == 0:
            raise UsageError(f"--trial {trial}: no such trial ({len(df)} trials stored)")
        return [gait(int(hits[0]))]
    if not stable.any():
        raise UsageError("the run has no stable trial: nothing to re-evaluate")
    row = {t: i for i, t in enumerate(trials)}
    order = [row[c.best_trial] for c in clusters]
    rest = np.flatnonzero(stable)
    rest = rest[np.lexsort((trials[rest], -reward[rest]))]
    order += [int(i) for i in rest]
    chosen, seen = [], set()
    for i in order:
        key = tuple(round(float(v), 12) for v in points[i])
        if key in seen:
            continue
        seen.add(key)
        chosen.append(gait(i))
        if len(chosen) == top:
            break
    return chosen


# --------------------------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------------------------


@dataclass
class RobustnessResult:
    """The table and everything behind it.

    Attributes:
        outcomes: DataFrame, one row per gait (index: trial number), one column per variant
            (in the given order): :data:`OUTCOMES` values, or ``"n/a"`` for a variant that is
            not available.
        speeds: the same shape: achieved speed V [m/s] (NaN where not simulated).
        records: ``{(trial, variant name): record}``.
        gaits, variants: what was evaluated.
        available: per variant name, ``""`` or why it is not available.
        same_as: per variant name, the variant whose results it shows (its configuration is
            identical), or ``""``.
        variant_notes: per variant name, notes on its resolution (e.g. the timestep change).
        changed: per variant name, the dotted config keys it changes ``{key: (run, variant)}``.
    """

    run_dir: Path
    speed_mps: float
    gaits: list[Gait]
    variants: list[Variant]
    outcomes: pd.DataFrame
    speeds: pd.DataFrame
    records: dict[tuple[int, str], dict]
    available: dict[str, str]
    same_as: dict[str, str]
    variant_notes: dict[str, list[str]]
    changed: dict[str, dict[str, tuple[Any, Any]]]
    n_simulated: int
    wall_time_s: float
    notes: list[str] = field(default_factory=list)
    json_path: Path | None = None
    figure: kit.FigureData | None = None

    def survivors(self) -> pd.Series:
        """Per gait, the number of available variants it survives (walks or creeps)."""
        avail = [v.name for v in self.variants if not self.available[v.name]]
        return self.outcomes[avail].isin(SURVIVES).sum(axis=1)

    def to_json(self) -> dict:
        from comanwalk.runs.store import json_safe

        rows = []
        for g in self.gaits:
            for v in self.variants:
                rec = self.records.get((g.trial, v.name))
                if rec is None:
                    continue
                rows.append(
                    {
                        "trial": g.trial,
                        "variant": v.name,
                        "outcome": classify(rec),
                        **{k: rec.get(k) for k in _RECORD_KEYS},
                    }
                )
        doc = {
            "run_dir": str(self.run_dir),
            "desired_speed_mps": self.speed_mps,
            "outcomes": list(OUTCOMES),
            "gaits": [dataclasses.asdict(g) | {"label": g.label} for g in self.gaits],
            "variants": [
                {
                    "name": v.name,
                    "description": v.description,
                    "overrides": dict(v.overrides),
                    "push": None if v.push is None else list(v.push),
                    "push_at_swing": v.push_at_swing,
                    "max_timestep_s": v.max_timestep_s,
                    "available": not self.available[v.name],
                    "not_available_because": self.available[v.name],
                    "same_as": self.same_as.get(v.name, ""),
                    "notes": self.variant_notes.get(v.name, []),
                    "changes": {
                        k: {"run": a, "variant": b}
                        for k, (a, b) in self.changed.get(v.name, {}).items()
                    },
                }
                for v in self.variants
            ],
            "not_done": [{"name": k, "reason": r} for k, r in NOT_DONE.items()],
            "table": {
                str(t): {v: self.outcomes.loc[t, v] for v in self.outcomes.columns}
                for t in self.outcomes.index
            },
            "survived": {str(t): int(n) for t, n in self.survivors().items()},
            "results": rows,
            "n_simulated": self.n_simulated,
            "wall_time_s": self.wall_time_s,
            "notes": list(self.notes),
        }
        return json_safe(doc)


_RECORD_KEYS = (
    "status",
    "fell",
    "fall_reason",
    "error",
    "speed_mps",
    "distance_m",
    "foothold_error_m",
    "max_swing_load_n",
    "reward",
    "energy_j",
    "cost_of_transport",
    "min_cop_margin_m",
    "max_foot_slip_m",
    "sim_time_s",
    "sim_steps",
)


def _load(run_dir: Path) -> tuple[Config, pd.DataFrame]:
    try:
        run = load_run(run_dir, need_trials=True)
        cfg, df = run.config, run.trials
    except (ConfigError, StoreError) as exc:
        raise UsageError(str(exc)) from None
    return cfg, df


def evaluate_robustness(
    run_dir: str | Path,
    *,
    trial: int | None = None,
    top: int = 5,
    variants: Sequence[Variant] = VARIANTS,
    out_dir: str | Path | None = None,
    trial_fn: TrialFn | None = None,
    workers: int | None = None,
    eps: float = 0.08,
    min_samples: int = 1,
    progress: TextIO | None = None,
    figure: bool = True,
    servo: str | None = None,
) -> RobustnessResult:
    """Re-simulate the chosen gaits under every variant and write ``robustness.json``.

    All (gait, variant) trials run as one batch on one farm (loky, ``workers`` processes,
    default the run's), each with its variant's configuration (:class:`VariantTrial`).

    Args:
        run_dir: the run directory.
        trial: re-evaluate only this trial (default: the top ``top`` stable gaits).
        top: gaits to re-evaluate (≥ 1).
        variants: the variants (names unique); default :data:`VARIANTS`.
        out_dir: where the files go (default: the run directory).
        trial_fn: the underlying trial function (default :func:`comanwalk.runs.trial.run_trial`).
        workers: loky worker processes.
        eps, min_samples: the clustering of the stable trials (as ``comanwalk plot``).
        progress: a stream for progress lines.
        figure: draw ``robustness.png``.
        servo: re-simulate with this servo instead of the run's (``sim.actuators.servo``).

    Raises:
        UsageError: no such run or trial, no stable trial, duplicate variant names.
    """
    from comanwalk.runs.farm import Farm, TrialJob
    from comanwalk.runs.store import atomic_write_json

    t_start = time.perf_counter()
    run_dir = Path(run_dir)
    if isinstance(top, bool) or not isinstance(top, int) or top < 1:
        raise UsageError(f"--top must be at least 1, got {top!r}")
    variants = list(variants)
    if not variants:
        raise UsageError("no variant to evaluate")
    names = [v.name for v in variants]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UsageError(f"variant names must be unique: {dup[0]!r} appears twice")
    out = run_dir if out_dir is None else Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"output {out} exists and is not a directory")
    base, df = _load(run_dir)
    try:
        base = cfgmod.with_servo(base, servo)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    gaits = select_gaits(
        df,
        base.gait.bounds,
        trial=trial,
        top=top,
        eps=eps,
        min_samples=min_samples,
        names=base.gait.parameter_names,
    )
    notes = []
    if trial is not None and gaits[0].stored_outcome not in SURVIVES:
        notes.append(f"trial {trial} was not stable in the run ({gaits[0].stored_outcome})")
    if trial is None and len(gaits) < top:
        notes.append(f"only {len(gaits)} distinct stable gait(s) in the run")

    # Resolve the variants; identical configurations are simulated once.
    available: dict[str, str] = {}
    same_as: dict[str, str] = {}
    vnotes: dict[str, list[str]] = {}
    changed: dict[str, dict] = {}
    configs: list[Config] = []
    pushes: list = []
    key_of: dict[str, int] = {}
    seen: dict[tuple, tuple[int, str]] = {}
    for v in variants:
        try:
            cfg, vn = resolve_variant(base, v)
        except ConfigError as exc:
            msg = str(exc)
            available[v.name] = msg
            continue
        available[v.name] = ""
        vnotes[v.name] = vn
        changed[v.name] = changes(base, cfg)
        spec = None if v.push is None else (v.push_at_swing or 1, tuple(map(float, v.push)))
        ident = (repr(sorted(_leaves(cfgmod.to_dict(cfg)).items())), spec)
        if ident in seen:
            key_of[v.name], same_as[v.name] = seen[ident][0], seen[ident][1]
            continue
        key_of[v.name] = len(configs)
        seen[ident] = (len(configs), v.name)
        configs.append(cfg)
        pushes.append(spec)

    jobs = []
    job_of: dict[tuple[int, int], int] = {}
    speed = float(base.run.speed_mps)
    for g in gaits:
        for k in range(len(configs)):
            job_of[(g.trial, k)] = len(jobs)
            jobs.append(TrialJob(len(jobs) + 1, g.step_size_m, g.lateral_sway_m, speed, k, g.extra))
    recs: list[dict] = []
    if jobs:
        if progress is not None:
            progress.write(
                f"comanwalk robustness: {len(gaits)} gait(s) × {len(configs)} distinct "
                f"configuration(s) = {len(jobs)} trials\n"
            )
            progress.flush()
        fn = VariantTrial(tuple(configs), tuple(pushes), trial_fn)
        with Farm(base, workers=workers, backend="loky", trial_fn=fn) as farm:
            recs = farm.run(jobs)
    records: dict[tuple[int, str], dict] = {}
    outcomes = pd.DataFrame(index=pd.Index([g.trial for g in gaits], name="trial"), columns=names)
    speeds = pd.DataFrame(
        np.nan, index=pd.Index([g.trial for g in gaits], name="trial"), columns=names
    )
    for g in gaits:
        for v in variants:
            if available[v.name]:
                outcomes.loc[g.trial, v.name] = "n/a"
                continue
            rec = recs[job_of[(g.trial, key_of[v.name])]]
            records[(g.trial, v.name)] = rec
            outcomes.loc[g.trial, v.name] = classify(rec)
            speeds.loc[g.trial, v.name] = float(rec.get("speed_mps") or 0.0)
    result = RobustnessResult(
        run_dir=run_dir,
        speed_mps=speed,
        gaits=gaits,
        variants=variants,
        outcomes=outcomes.astype(object),
        speeds=speeds.astype(float),
        records=records,
        available=available,
        same_as=same_as,
        variant_notes=vnotes,
        changed=changed,
        n_simulated=len(jobs),
        wall_time_s=time.perf_counter() - t_start,
        notes=notes,
    )
    out.mkdir(parents=True, exist_ok=True)
    result.json_path = out / JSON_FILE
    atomic_write_json(result.json_path, result.to_json())
    if figure:
        result.figure = plot_robustness(result, out / FIGURE_FILE)
    return result


# --------------------------------------------------------------------------------------------
# Table and figure
# --------------------------------------------------------------------------------------------


def _cell(outcome: str, v: float) -> str:
    if outcome in ("walks", "creeps"):
        return f"{outcome} {v:.4f}"
    if outcome == "falls":
        return f"falls {v:.3f}" if math.isfinite(v) else "falls"
    return outcome


def format_table(result: RobustnessResult) -> str:
    """The gait × variant table (cells: outcome and V [m/s]), a survivor count, the legend."""
    names = [v.name for v in result.variants]
    head = ["gait (trial cluster step/sway cm)"] + names + ["survives"]
    surv = result.survivors()
    n_avail = sum(1 for n in names if not result.available[n])
    rows = []
    for g in result.gaits:
        cells = [g.label]
        for n in names:
            cells.append(_cell(result.outcomes.loc[g.trial, n], result.speeds.loc[g.trial, n]))
        cells.append(f"{int(surv[g.trial])}/{n_avail}")
        rows.append(cells)
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(head, widths, strict=True)).rstrip()]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    lines.append("")
    lines.append(
        "walks: outcome walk (footholds within 1 cm, swing feet off the ground); creeps: "
        "stable but a creep or a shuffle; falls: fell (V up to the fall); V in m/s"
    )
    for v in result.variants:
        extra = ""
        if result.available[v.name]:
            extra = f"  [not available: {result.available[v.name]}]"
        elif result.same_as.get(v.name):
            extra = f"  [same configuration as {result.same_as[v.name]}: not re-simulated]"
        for note in result.variant_notes.get(v.name, []):
            extra += f"  [{note}]"
        lines.append(f"  {v.name}: {v.description}{extra}")
    for name, why in NOT_DONE.items():
        lines.append(f"  {name}: not done — {why}")
    return "\n".join(lines)


_OUTCOME_COLOURS = {
    "walks": "#2ca02c",
    "creeps": "#bcbd22",
    "falls": "#d62728",
    "infeasible": "#7f7f7f",
    "failed": "#9467bd",
    "n/a": "#ffffff",
}


def plot_robustness(result: RobustnessResult, out: str | Path | None = None) -> kit.FigureData:
    """The table as a grid: one row per gait, one column per variant, coloured by outcome,
    with V [m/s] in each cell."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from comanwalk.figures import kit, plots

    keys = list(_OUTCOME_COLOURS)
    grid = np.array(
        [
            [keys.index(result.outcomes.loc[g.trial, v.name]) for v in result.variants]
            for g in result.gaits
        ],
        dtype=float,
    )
    with plots.plt.rc_context(kit.STYLE):
        n_v, n_g = len(result.variants), len(result.gaits)
        fig, ax = plots.plt.subplots(figsize=(max(6.0, 0.85 * n_v + 2.5), 0.55 * n_g + 2.2))
        panel = kit.Panel()
        ax.imshow(
            grid,
            cmap=ListedColormap([_OUTCOME_COLOURS[k] for k in keys]),
            vmin=-0.5,
            vmax=len(keys) - 0.5,
            aspect="auto",
        )
        for i, g in enumerate(result.gaits):
            for j, v in enumerate(result.variants):
                o = result.outcomes.loc[g.trial, v.name]
                s = result.speeds.loc[g.trial, v.name]
                txt = f"{s:.3f}" if o in ("walks", "creeps", "falls") and math.isfinite(s) else o
                ax.text(j, i, txt, ha="center", va="center", fontsize=7.5)
        ax.set_xticks(range(n_v), [v.name for v in result.variants], rotation=40, ha="right")
        ax.set_yticks(range(n_g), [g.label for g in result.gaits])
        ax.grid(False)
        ax.set_title(
            f"Robustness of the stable gaits to model changes (V in m/s; "
            f"V_d = {result.speed_mps:g} m/s)"
        )
        ax.legend(
            handles=[Patch(fc=_OUTCOME_COLOURS[k], ec="black", lw=0.5, label=k) for k in keys],
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            frameon=False,
        )
        panel.notes = [f"{g.trial}: {list(result.outcomes.loc[g.trial])}" for g in result.gaits]
        kit.finish_panel(ax, panel)
        path = kit.save_figure(fig, out)
        plots.plt.close(fig)
    return kit.FigureData("robustness", ax.get_title(), path, {"main": panel})


# --------------------------------------------------------------------------------------------
# Command
# --------------------------------------------------------------------------------------------


def _fail(message: str, code: int = 2):
    typer.echo(f"comanwalk: error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(code)


def robustness_command(
    run_dir: Path = typer.Argument(
        ..., metavar="RUN_DIR", help="Run directory (trials.parquet, run.json)."
    ),
    trial: int | None = typer.Option(None, "--trial", help="Re-evaluate only this trial."),
    top: int = typer.Option(
        5, "--top", help="Stable gaits to re-evaluate, best first, distinct clusters first."
    ),
    variants: str | None = typer.Option(
        None, "--variants", help="Comma-separated variant names (default: all)."
    ),
    out: Path | None = typer.Option(
        None, "--out", help="Directory for robustness.json/.png (default: the run directory)."
    ),
    servo: str | None = typer.Option(None, "--servo", help=cfgmod.SERVO_HELP),
):
    """Re-simulate stable gaits of a run under model changes (spring stiffness, camera staff,
    ground stiffness and friction, sole height, a 20-step walk, pushes) and print which
    survive which."""
    from comanwalk.runs.farm import FarmError

    if top < 1:
        _fail(f"--top must be at least 1, got {top}")
    chosen: Sequence[Variant] = VARIANTS
    if variants is not None:
        known = {v.name: v for v in VARIANTS}
        want = [w.strip() for w in variants.split(",") if w.strip()]
        unknown = [w for w in want if w not in known]
        if unknown or not want:
            _fail(
                f"--variants: unknown variant {unknown[0]!r} (known: {', '.join(known)})"
                if unknown
                else "--variants is empty"
            )
        chosen = [known[w] for w in dict.fromkeys(want)]
    try:
        res = evaluate_robustness(
            run_dir,
            trial=trial,
            top=top,
            variants=chosen,
            out_dir=out,
            progress=sys.stderr,
            servo=servo,
        )
    except (UsageError, FarmError, OSError) as exc:
        _fail(str(exc))
    for note in res.notes:
        typer.echo(note)
    typer.echo(format_table(res))
    typer.echo(str(res.json_path))
    if res.figure is not None and res.figure.path is not None:
        typer.echo(str(res.figure.path))
