"""One trial end to end, as a worker runs it: θ → gait plan → simulation → reward → record.

A record is a plain dict (picklable, JSON-friendly) with the TrialResult fields plus the
trial's parameters and its reward (eq. 4). An infeasible plan is a record with status
``infeasible``, counted as fallen with V = 0, never an exception.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping

from comanwalk.config import Config
from comanwalk.errors import UsageError
from comanwalk.gait.planner import GaitInfeasible, GaitPlan, plan, standing_trajectory
from comanwalk.outcome.criteria import outcome_of
from comanwalk.outcome.result import TrialResult
from comanwalk.outcome.reward import reward
from comanwalk.sim.world import simulate


def planned_sole_height_m(cfg: Config) -> float:
    """The ankle-to-sole height the planner assumes [m]: ``gait.sole_height_m`` if set, else
    the simulated robot's ``sim.sole_height_m``."""
    return cfg.sim.sole_height_m if cfg.gait.sole_height_m is None else cfg.gait.sole_height_m


def plan_for(step_size_m: float, sway_m: float, speed_mps: float, cfg: Config) -> GaitPlan:
    """:func:`comanwalk.gait.planner.plan` with the robot model of ``cfg`` (camera staff, sole
    height).

    Raises:
        ValueError, GaitInfeasible: as :func:`comanwalk.gait.planner.plan`.
    """
    return plan(
        step_size_m,
        sway_m,
        speed_mps,
        cfg.gait,
        camera_staff=cfg.sim.camera_staff,
        sole_height_m=planned_sole_height_m(cfg),
    )


def _finish(res: TrialResult, speed_mps: float, cfg: Config) -> dict:
    rec = res.to_dict()
    ok = res.status == "ok"
    v = res.speed_mps if ok else 0.0
    rec["speed_mps"] = v
    rec["reward"] = reward(res.fell or not ok, v, speed_mps, cfg.reward)
    return rec


def run_trial(
    step_size_m: float,
    sway_m: float,
    speed_mps: float,
    cfg: Config,
    traces: bool = False,
    seed: int | None = None,
    extra: Mapping[str, float] | None = None,
) -> dict:
    """Simulate one walking trial and return its record (see the module docstring).

    Args:
        step_size_m, sway_m: the gait parameters θ [m].
        speed_mps: desired speed V_d [m/s].
        cfg: the run's configuration.
        traces: keep the time traces (under key ``traces``; not picklable-light).
        seed: the trial's seed (recorded; the simulation itself is deterministic).
        extra: values of searched extra gait parameters (``cfg.gait.extra_parameters``, e.g.
            ``{"com_height_m": 0.50}``); they replace the pattern's values for this trial.
            The record holds the value of every extra parameter the trial used.

    Raises:
        ValueError: an extra parameter that is not searched or lies outside its box.
    """
    t0 = time.perf_counter()
    if extra:
        cfg = dataclasses.replace(cfg, gait=cfg.gait.with_values(extra))
    try:
        gp = plan_for(step_size_m, sway_m, speed_mps, cfg)
    except GaitInfeasible as exc:
        res = TrialResult(
            status="infeasible", fell=True, fall_reason="infeasible plan", error=str(exc)
        )
    else:
        res = simulate(gp.trajectory, cfg.sim, traces=traces)
    rec = _finish(res, speed_mps, cfg)
    if traces:
        rec["traces"] = res.traces
    rec.update(
        step_size_m=float(step_size_m),
        lateral_sway_m=float(sway_m),
        desired_speed_mps=float(speed_mps),
        seed=seed,
        **cfg.gait.pattern_values(),
    )
    rec["outcome"] = outcome_of(rec)  # after θ: the walk label scales with the step size
    rec["wall_time_s"] = time.perf_counter() - t0
    return rec


def row_extra(row: Mapping, cfg: Config) -> dict[str, float]:
    """The searched extra gait parameters of a stored row (``run_trial``'s ``extra``).

    Raises:
        ValueError: a searched parameter's column is missing or not a number in the row.
    """
    out = {}
    for name in cfg.gait.extra_parameters:
        value = row.get(name)
        try:
            value = float(value)
        except (TypeError, ValueError):
            value = math.nan
        if not math.isfinite(value):
            raise UsageError(f"the row has no value of the searched parameter {name}")
        out[name] = value
    return out


def standing_for(duration_s: float, cfg: Config):
    """The trajectory that holds ``cfg``'s initial posture for ``duration_s`` [s]."""
    p = cfg.gait.pattern
    return standing_trajectory(
        duration_s,
        com_height_m=p.com_height_m,
        zmp_offset_x_m=p.zmp_offset_x_m,
        foot_separation_m=p.foot_separation_m,
        dt_s=p.dt_s,
        camera_staff=cfg.sim.camera_staff,
        sole_height_m=planned_sole_height_m(cfg),
    )


def run_standing(duration_s: float, cfg: Config) -> dict:
    """Hold the initial posture for ``duration_s`` and return the record (V_d = 0)."""
    res = simulate(standing_for(duration_s, cfg), cfg.sim)
    rec = _finish(res, 0.0, cfg)
    rec["desired_speed_mps"] = 0.0
    rec["outcome"] = outcome_of(rec)
    return rec


#: Columns of a logged row that a re-simulation must reproduce exactly.
REPRODUCED_COLUMNS = (
    "status",
    "fell",
    "fall_reason",
    "speed_mps",
    "distance_m",
    "reward",
    "energy_j",
    "cost_of_transport",
    "foothold_error_m",
    "sim_time_s",
    "outcome",
    "energy_walk_j",
    "swing_contact_fraction",
    "swing_mean_load_n",
)


def _same(a, b) -> bool:
    """Equal, with None, NaN and a missing number treated alike and floats compared exactly."""
    if a is None and isinstance(b, float) and math.isnan(b):
        return True
    if b is None and isinstance(a, float) and math.isnan(a):
        return True
    try:
        fa, fb = float(a), float(b)
    except (TypeError, ValueError):
        return (a if a is not None else "") == (b if b is not None else "")
    if math.isnan(fa) and math.isnan(fb):
        return True
    return fa == fb


def resimulate(run_dir, trial: int) -> tuple[dict, dict, list[str]]:
    """Re-simulate logged trial ``trial`` of a run with the run's stored configuration.

    Returns:
        (the new record, the logged row as a dict, the names of the reproduced columns
        whose values differ — empty when the re-simulation reproduces the row exactly).

    Raises:
        ValueError: no such run or trial (the message says which).
    """

    from comanwalk.runs.store import load_run

    stored = load_run(run_dir)
    cfg, df = stored.config, stored.trials
    hits = df[df["trial"] == int(trial)]
    if hits.empty:
        raise UsageError(f"trial {trial} is not in {run_dir} ({len(df)} trials stored)")
    row = {k: (v.item() if hasattr(v, "item") else v) for k, v in hits.iloc[0].to_dict().items()}
    seed = row.get("seed")
    rec = run_trial(
        row["step_size_m"],
        row["lateral_sway_m"],
        row["desired_speed_mps"],
        cfg,
        seed=None if seed is None or (isinstance(seed, float) and math.isnan(seed)) else int(seed),
        extra=row_extra(row, cfg),
    )
    rec = as_stored(rec, stored.filled)
    return rec, row, differing_columns(rec, row, stored.filled)


#: Measures the outcome rule reads that stores before them lack; a re-simulation of such a
#: store is labelled without them, by the rule of the store's time.
_LABEL_INPUTS = ("step_error_m", "planted_slide_m", "swing_contact_fraction")


def as_stored(rec: Mapping, filled=()) -> dict:
    """A re-simulated record as the store it re-simulates would have labelled it: the
    measures the store lacks (``filled``) that the outcome rule reads are blanked and the
    outcome derived again (:func:`comanwalk.outcome.criteria.outcome_of` then applies the
    rule of the store's time: the absolute 1 cm foothold before ``step_error_m``)."""
    lacking = [c for c in _LABEL_INPUTS if c in filled]
    if not lacking:
        return dict(rec)
    out = {**rec, **{c: math.nan for c in lacking}}
    out["outcome"] = outcome_of(out)
    return out


def differing_columns(rec: Mapping, row: Mapping, filled=()) -> list[str]:
    """The :data:`REPRODUCED_COLUMNS` in which a re-simulated record differs from its logged
    row. Columns the store lacked (``filled``: written before they were measured, filled
    on reading) are not compared: there is nothing to compare them with."""
    measured = [k for k in REPRODUCED_COLUMNS if k in row and k not in filled]
    return [k for k in measured if not _same(rec.get(k), row[k])]


# -- what exact reproduction depends on ----------------------------------------------------
#: The arithmetic a trial is computed with, recorded in ``run.json`` (``versions.arithmetic``):
#: since this version every number of a trial is made without BLAS and without numpy's
#: CPU-dispatched loops (:mod:`comanwalk.exact`), so a store that carries this mark
#: re-simulates exactly on any x86-64 CPU.
ARITHMETIC = "cpu-independent-1"

#: SIMD levels of numpy's run-time dispatch, best first (for the record only: since
#: :data:`ARITHMETIC` no number of a trial depends on them).
_SIMD_LEVELS = ("AVX512_SPR", "AVX512_ICL", "AVX512_SKX", "AVX512F", "AVX2", "FMA3", "SSE42")


def float_environment() -> str:
    """The machine's numerical libraries as one line: the architecture, the best SIMD level
    numpy dispatches to, and the kernel set of its BLAS (e.g. ``"x86_64 AVX2
    openblas:Haswell"``). Recorded in ``run.json``; stores logged before :data:`ARITHMETIC`
    depended on it in their last bits (the planner's BLAS products and numpy's SIMD
    transcendental functions), which a chaotic walk carries on to other numbers.
    """
    import platform

    simd = "?"
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as feats
    except ImportError:  # pragma: no cover - numpy < 2
        feats = {}
    for level in _SIMD_LEVELS:
        if feats.get(level):
            simd = level
            break
    blas = "?"
    try:
        import threadpoolctl

        for lib in threadpoolctl.threadpool_info():
            if lib.get("user_api") == "blas":
                blas = f"{lib.get('internal_api')}:{lib.get('architecture')}"
                break
    except Exception:  # noqa: BLE001 - an unknown BLAS is reported as such
        pass
    return f"{platform.machine()} {simd} {blas}"


def stored_float_environment(meta: Mapping) -> str | None:
    """The :func:`float_environment` a run directory's ``run.json`` recorded (None for runs
    stored before it was recorded)."""
    return (meta.get("versions") or {}).get("float_environment")


def stored_arithmetic(meta: Mapping) -> str | None:
    """The :data:`ARITHMETIC` a run's ``run.json`` recorded (None: logged before it)."""
    return (meta.get("versions") or {}).get("arithmetic")


#: Columns that survive a last-bit difference in a chaotic walk as long as the gait is
#: not at a boundary: what an older store's re-simulation is checked on.
OUTCOME_COLUMNS = ("status", "fell", "outcome")


def largest_relative_difference(rec: Mapping, row: Mapping, columns=REPRODUCED_COLUMNS) -> float:
    """max |a − b| / max(|a|, |b|) over the numeric reproduced columns (0 when equal; inf
    when a status, a fall or a reason differs, or a number is missing on one side only)."""
    worst = 0.0
    for k in columns:
        if k not in row or _same(rec.get(k), row[k]):
            continue
        a, b = rec.get(k), row[k]
        if isinstance(a, bool) or isinstance(b, bool) or isinstance(a, str) or isinstance(b, str):
            return math.inf
        try:
            fa, fb = float(a), float(b)
        except (TypeError, ValueError):
            return math.inf
        if not (math.isfinite(fa) and math.isfinite(fb)):
            return math.inf
        worst = max(worst, abs(fa - fb) / max(abs(fa), abs(fb)))
    return worst


def reproduction_verdict(meta: Mapping, rec: Mapping, row: Mapping, diffs: list[str]):
    """Whether a re-simulation reproduces its logged row, and a one-line note.

    A row of a store made with :data:`ARITHMETIC` must be reproduced exactly, on any CPU.
    A row logged before (by arithmetic that rounded by the CPU and, since, by another plan
    to the last bit) is checked on what survives chaos, :data:`OUTCOME_COLUMNS`; the note
    says so and how far the numbers moved.

    Returns:
        (reproduced, note): the note is empty for an exact reproduction.
    """
    if not diffs:
        return True, ""
    first = (*OUTCOME_COLUMNS, "reward")  # what matters most is shown first
    ordered = [c for c in first if c in diffs] + [c for c in diffs if c not in first]
    shown = "; ".join(
        f"{c} logged {_show(row.get(c))}, re-simulated {_show(rec.get(c))}" for c in ordered[:4]
    ) + ("; …" if len(ordered) > 4 else "")
    if stored_arithmetic(meta) == ARITHMETIC:
        return False, f"the re-simulation differs from the logged row: {shown}"
    there = stored_float_environment(meta) or "not recorded"
    rel = largest_relative_difference(rec, row, [c for c in diffs if c not in OUTCOME_COLUMNS])
    changed = [c for c in OUTCOME_COLUMNS if c in row and not _same(rec.get(c), row[c])]
    where = (
        f"the row was logged before comanwalk's arithmetic was CPU-independent (float "
        f"environment {there})"
    )
    if changed:
        return False, f"{where}, and its {', '.join(changed)} changed: {shown}"
    return True, (
        f"{where}: checked on its outcome alone, which holds ({row.get('outcome')}); "
        f"{', '.join(diffs)} differ by up to {rel:.1e} relative (rerun the store to check "
        "it exactly)"
    )


def _show(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else repr(v)
