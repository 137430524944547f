"""The model changes ``comanwalk robustness`` re-evaluates the stable gaits under
(:mod:`comanwalk.analysis.robustness`).

A variant is declarative (:class:`Variant`): a name, a nested dict of config overrides applied
to the run's configuration with :func:`comanwalk.config.with_overrides`, and a description.
Two optional fields cover what a plain override cannot say:

* ``push`` and ``push_at_swing`` — a push (fx, fy, fz [N, world frame], duration [s]) on the
  Waist, centred on the middle of swing ``push_at_swing`` of each gait's own plan (1-based,
  clipped to the last swing), so every gait is pushed in the same phase; it becomes the
  gait's ``sim.pushes`` entry;
* ``max_timestep_s`` — the variant runs at a physics step of at most this (and the step budget
  ``sim.max_steps`` is scaled to the same simulated time).

To add one, append to :data:`VARIANTS` (or pass your own list to
:func:`comanwalk.analysis.robustness.evaluate_robustness`)::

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

Pushes use ``sim.pushes`` of :class:`comanwalk.sim.config.SimConfig` (timed forces on the Waist).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from comanwalk import config as cfgmod
from comanwalk.config import Config, ConfigError
from comanwalk.errors import PatternError, UsageError

__all__ = [
    "NOT_DONE",
    "PUSH_DURATION_S",
    "PUSH_FORCE_N",
    "SOLE_HEIGHT_ROBOTRAN_M",
    "VARIANTS",
    "Variant",
    "ResolvedVariants",
    "VariantTrial",
    "changes",
    "push_available",
    "push_start_time",
    "resolve_all",
    "resolve_variant",
    "variants_named",
]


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


def variants_named(names: str | Sequence[str]) -> list[Variant]:
    """The variants of :data:`VARIANTS` with these names (a list, or one comma-separated
    string), in the order given, each once.

    Raises:
        UsageError: no name, or an unknown one (the message names ``variants`` and lists the
            known names).
    """
    if isinstance(names, str):
        names = names.split(",")
    want = [w.strip() for w in names if w.strip()]
    if not want:
        raise UsageError("variants is empty")
    known = {v.name: v for v in VARIANTS}
    unknown = [w for w in want if w not in known]
    if unknown:
        raise UsageError(f"variants: unknown variant {unknown[0]!r} (known: {', '.join(known)})")
    return [known[w] for w in dict.fromkeys(want)]


def push_available() -> bool:
    """Whether :class:`comanwalk.sim.config.SimConfig` has the push fields the push variants
    need."""
    from comanwalk.sim.config import SimConfig

    return "pushes" in {f.name for f in dataclasses.fields(SimConfig)}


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
    from comanwalk.gait.pattern import make_pattern

    try:
        pat = make_pattern(
            step_size_m, sway_m, speed_mps, n_steps=cfg.gait.n_steps, cfg=cfg.gait.pattern
        )
    except PatternError:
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


@dataclass
class ResolvedVariants:
    """The variants resolved against a run's configuration.

    Identical configurations (with the same push) share one job key: ``configs[k]`` and
    ``pushes[k]`` are those of key ``k``, ``key_of`` gives each available variant's key.
    ``available``, ``same_as``, ``notes`` and ``changed`` are per variant name, as in
    :class:`comanwalk.analysis.robustness.RobustnessResult`."""

    configs: list[Config] = field(default_factory=list)
    pushes: list = field(default_factory=list)
    key_of: dict[str, int] = field(default_factory=dict)
    available: dict[str, str] = field(default_factory=dict)
    same_as: dict[str, str] = field(default_factory=dict)
    notes: dict[str, list[str]] = field(default_factory=dict)
    changed: dict[str, dict] = field(default_factory=dict)


def resolve_all(base: Config, variants: Sequence[Variant]) -> ResolvedVariants:
    """Resolve every variant (:func:`resolve_variant`) against ``base``; a variant this version
    cannot resolve is recorded as not available, with the reason."""
    out = ResolvedVariants()
    seen: dict[tuple, tuple[int, str]] = {}
    for v in variants:
        try:
            cfg, vn = resolve_variant(base, v)
        except ConfigError as exc:  # e.g. a setting this version does not have
            out.available[v.name] = str(exc)
            continue
        out.available[v.name] = ""
        out.notes[v.name] = vn
        out.changed[v.name] = changes(base, cfg)
        spec = None if v.push is None else (v.push_at_swing or 1, tuple(map(float, v.push)))
        ident = (repr(sorted(_leaves(cfgmod.to_dict(cfg)).items())), spec)
        if ident in seen:
            out.key_of[v.name], out.same_as[v.name] = seen[ident]
            continue
        out.key_of[v.name] = len(out.configs)
        seen[ident] = (len(out.configs), v.name)
        out.configs.append(cfg)
        out.pushes.append(spec)
    return out
