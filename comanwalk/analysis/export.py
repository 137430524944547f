"""A logged gait's joint reference trajectories as a file for the real robot (CSV or Parquet).

``comanwalk export RUN_DIR --trial N (--out-file FILE | --out DIR) [--rate-hz R]`` re-plans
trial N's gait θ = (step size, lateral sway) at its desired speed with the run's stored
configuration (``run.json["config"]``, :func:`comanwalk.gait.planner.plan`; nothing is simulated),
resamples it at ``rate_hz`` (default :data:`DEFAULT_RATE_HZ` = 1000 Hz, a robot's servo
rate) and writes:

==========================  ======  ============================================================
column                      unit    what
==========================  ======  ============================================================
``time_s``                  s       the plan's clock, ``k / rate_hz`` (t = 0: the first sample)
``<JointName>_rad``         rad     link-side joint reference q_ref, one column per joint in
                                    :data:`comanwalk.robot.model.JOINT_NAMES` order
``<JointName>_rad_s``       rad/s   its rate dq_ref/dt, the exact derivative of the same curve
                                    (same joint order)
``<JointName>_ff_Nm``       N·m     gravity feed-forward torque τ_ff (``--with-feedforward``)
``com_{x,y,z}_m``           m       planned whole-body CoM, world frame (``--with-pattern``)
``zmp_ref_{x,y}_m``         m       ZMP reference, world frame (``--with-pattern``)
``{left,right}_sole_*_m``   m       planned sole point under each ankle (``--with-pattern``)
==========================  ======  ============================================================

World frame: x forward, y left, z up, origin on the ground midway between the initial feet.
The joint positions come first, then the joint rates, then the optional groups.

Resampling. The planner samples the gait every ``dt`` = 5 ms (200 Hz). Each joint's position
and rate in the file are samples of one curve: the piecewise-cubic Hermite interpolant
(:class:`scipy.interpolate.CubicHermiteSpline`) through the plan's positions whose slopes at
the plan's samples are the central differences (one-sided at the two ends) that the
simulator uses as its rate reference (:func:`comanwalk.sim.schedule.make_schedule`,
``numpy.gradient``). The rate column is that curve's analytic derivative (the spline's first
derivative), not a finite difference of the written rows, so the two are consistent:
integrating ``<Joint>_rad_s`` over time gives back ``<Joint>_rad`` up to the integration
rule's own error, which vanishes as the rate grows (the trapezoidal rule over the rows of a
1 kHz file drifts over the whole plan by 4e-6 rad for a 10 cm step at 0.05 m/s, 2e-5 rad for
12 cm at 0.15 m/s, 1e-4 rad for the quick 0.2 s steps of 1 cm at 0.05 m/s; 16× less at
4 kHz, as a second-order rule must; the metadata's ``velocity_check_rad`` is this drift for
the file written). The curve is C¹ (no rate jumps), passes through every plan sample
exactly, and at every plan sample its rate equals the simulator's rate reference exactly;
between samples it differs from the simulator's linear interpolation of the positions by
about ``dt²/8 · |q̈|`` (4e-5 rad for the 10 cm step). At a rate that is an integer multiple
of 200 Hz every plan sample is a row (at 200 Hz the rows are the plan's own samples). The
feed-forward and pattern columns, which have no rate column, are interpolated linearly, as
the simulator does for τ_ff; a linear interpolant never leaves the range of its neighbouring
samples (no sole below the ground). ``rate_hz`` must lie in
[plan rate, :data:`MAX_RATE_HZ`]: below the plan's rate, planned samples would be skipped.

The CSV is a plain header line plus one row per sample (floats written with the shortest
text that reads back to the same double), so any tool reads it; its metadata (gait, speed,
``rate_hz``, ``dt_s`` = the file's sample period, ``plan_dt_s``, the interpolation, source run
and trial, comanwalk version, the column list with each column's unit, the resolved
configuration) go to a sidecar ``<FILE>.json``. A Parquet file holds the same columns
(float64) and the same metadata as JSON under the schema's key-value metadata key
``comanwalk``.

How the simulator uses these references (the metadata repeats it): before the plan's clock
starts it holds the first row for ``sim.settle_s``; its motor-position servo tracks q_ref and,
with the gravity feed-forward on, adds τ_ff to the motor torque and pre-deflects the motor
reference by τ_ff / K_s on the series-elastic joints.

A trial whose stored status is ``infeasible``, or whose plan cannot be rebuilt, is an error; so
is one that fell in simulation, unless ``allow_fallen``. An existing output (or sidecar) is
never replaced unless ``force``; files are written atomically.

:func:`export_trial` tells its slow steps to an optional ``progress`` callback
(:data:`comanwalk.runs.progress.StepReport`): the re-planning, the resampling, and the CSV's
rows as they are written (:data:`CSV_CHUNK_ROWS` at a time: a 10 kHz file of a 12 s plan is
120 MB, ~8 s of text); it prints nothing.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from comanwalk.errors import GaitInfeasible, UsageError
from comanwalk.outcome.criteria import is_stable
from comanwalk.runs.progress import no_steps
from comanwalk.runs.store import check_replaceable, load_run

__all__ = [
    "DEFAULT_RATE_HZ",
    "FORMAT",
    "FORMATS",
    "MAX_RATE_HZ",
    "METADATA_KEY",
    "ExportResult",
    "export_trial",
    "infer_format",
    "check_rate",
    "csv_text",
    "joint_samples",
    "read_metadata",
    "sidecar_path",
    "trajectory_frame",
    "velocity_check",
]

FORMATS = ("csv", "parquet")
#: Value of ``format`` in the metadata.
FORMAT = "comanwalk-trajectory"
#: Version 2: rows at ``rate_hz`` (version 1: the plan's 200 Hz samples), joint rate
#: columns ``<Joint>_rad_s``, ``dt_s`` is the file's sample period (``plan_dt_s`` the plan's).
FORMAT_VERSION = 2
#: Sample rate of an export unless asked otherwise [Hz].
DEFAULT_RATE_HZ = 1000.0
#: Highest sample rate an export accepts [Hz] (10 kHz: 2.5× the simulator's 4 kHz step).
MAX_RATE_HZ = 10_000.0
#: How the rows are made from the plan's samples (repeated in the metadata).
INTERPOLATION = (
    "joints: piecewise-cubic Hermite through the plan's samples "
    "(scipy.interpolate.CubicHermiteSpline), slopes = numpy.gradient of the plan (the "
    "simulator's rate reference); <Joint>_rad_s is its analytic derivative. "
    "feed-forward and pattern columns: linear"
)
#: Key of the metadata in a Parquet file's schema.
METADATA_KEY = b"comanwalk"
#: Rows of a CSV turned into text at a time (the progress is told after each chunk; the text
#: is the same as in one go).
CSV_CHUNK_ROWS = 20_000
_SUFFIXES = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}


@dataclass
class ExportResult:
    """What :func:`export_trial` wrote.

    Attributes:
        path: the trajectory file; sidecar: its metadata file (CSV only, else ``None``).
        format: ``"csv"`` or ``"parquet"``.
        frame: the written table.
        metadata: the written metadata.
        plan: the :class:`comanwalk.gait.planner.GaitPlan` the table comes from.
    """

    path: Path
    sidecar: Path | None
    format: str
    frame: pd.DataFrame
    metadata: dict
    plan: object


def sidecar_path(path: str | Path) -> Path:
    """``<FILE>.json`` beside ``FILE``."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def infer_format(path: str | Path, fmt: str | None = None) -> str:
    """The file format: ``fmt`` if given (it must agree with a known suffix), else the suffix's.

    Raises:
        UsageError: unknown format, unknown suffix without ``fmt``, or the two disagree.
    """
    path = Path(path)
    by_suffix = _SUFFIXES.get(path.suffix.lower())
    if fmt is not None:
        fmt = str(fmt).lower().lstrip(".")
        if fmt not in FORMATS:
            raise UsageError(f"fmt must be csv or parquet, got {fmt!r}")
        if by_suffix is not None and by_suffix != fmt:
            raise UsageError(f"fmt {fmt} contradicts the file name {path.name!r}")
        return fmt
    if by_suffix is None:
        raise UsageError(
            f"cannot tell the format of {path.name!r}: name it .csv or .parquet, or give fmt"
        )
    return by_suffix


def check_rate(rate_hz, plan_dt_s: float) -> float:
    """``rate_hz`` as a float, checked: a finite number in [1 / ``plan_dt_s``,
    :data:`MAX_RATE_HZ`] [Hz].

    Raises:
        UsageError: ``rate_hz must be in [200, 10000] Hz, got …`` (the message names the
            parameter).
    """
    low = 1.0 / float(plan_dt_s)
    bad = isinstance(rate_hz, bool) or not isinstance(rate_hz, int | float | np.number)
    v = math.nan if bad else float(rate_hz)
    # A rate equal to the plan's up to rounding (1 / 0.005 s) is the plan's rate.
    if not (math.isfinite(v) and low * (1 - 1e-12) <= v <= MAX_RATE_HZ):
        raise UsageError(
            f"rate_hz must be in [{low:g}, {MAX_RATE_HZ:g}] Hz (from the plan's sample rate to "
            f"the largest accepted), got {rate_hz!r}"
        )
    return v


def _sample_grid(n_plan: int, plan_dt_s: float, rate_hz: float):
    """``(t, i, s)`` of the output rows: time ``k / rate_hz`` [s] for every k with
    t ≤ the plan's duration, the plan interval ``i`` holding it and the fraction ``s`` ∈ [0, 1]
    of that interval (exactly 0 at a plan sample when the rate is a multiple of the plan's)."""
    ratio = rate_hz * plan_dt_s  # output samples per plan interval
    if abs(ratio - round(ratio)) < 1e-9:
        ratio = float(round(ratio))
    k = np.arange(int(math.floor((n_plan - 1) * ratio + 1e-9)) + 1)
    u = k / ratio  # position on the plan's grid, in samples
    i = np.minimum(np.floor(u).astype(np.int64), n_plan - 2)
    return k / rate_hz, i, u - i


def _linear(values: np.ndarray, i: np.ndarray, s: np.ndarray) -> np.ndarray:
    w = s[:, None]
    return values[i] * (1.0 - w) + values[i + 1] * w


def _hermite(y: np.ndarray, h: float, i: np.ndarray, s: np.ndarray):
    """Positions and rates at (interval ``i``, fraction ``s``) of the piecewise-cubic Hermite
    curve through the rows of ``y`` (sampled every ``h`` [s]) with slopes
    ``numpy.gradient(y, h)``: :class:`scipy.interpolate.CubicHermiteSpline` and its first
    derivative.

    The spline's knots are ``arange(n) * h`` and it is evaluated at ``knot[i] + s * h``, which
    is the knot itself, bit for bit, where ``s`` is 0: SciPy evaluates a piece from its left
    knot (``c₃ + c₂·dx + …`` at ``dx = 0``), so the plan's samples and slopes come back
    exactly there. A point on the last knot falls in the last piece (at ``dx = h``, exact
    only up to rounding), so the final row is set to the plan's last sample and slope.
    Between the samples the numbers are those of the hand-written Hermite basis this replaced
    to 1e-12 of each curve's largest value (``tests/analysis/test_export.py`` keeps that
    formula as the reference: SciPy's power basis in ``dx`` rounds differently)."""
    from scipy.interpolate import CubicHermiteSpline

    m = np.gradient(y, h, axis=0)  # the simulator's rate reference at the samples
    knots = np.arange(y.shape[0]) * h
    curve = CubicHermiteSpline(knots, y, m, axis=0)
    t = knots[i] + s * h
    q, dq = curve(t), curve(t, nu=1)
    end = s == 1.0  # only the row at the plan's end (i is the last interval)
    q[end], dq[end] = y[-1], m[-1]
    return q, dq


def joint_samples(trajectory, rate_hz: float = DEFAULT_RATE_HZ):
    """The joint references of a :class:`~comanwalk.gait.trajectory.JointTrajectory`
    resampled at ``rate_hz`` [Hz]: ``(t [s], q [rad], dq [rad/s])``, shapes (M,), (M, 15),
    (M, 15).

    ``q`` and ``dq`` are samples of one C¹ piecewise-cubic Hermite curve and of its analytic
    derivative; the curve passes through every plan sample with slope ``numpy.gradient`` of
    the plan (module docstring).

    Raises:
        UsageError: a rate outside [plan rate, :data:`MAX_RATE_HZ`].
    """
    y, h = np.asarray(trajectory.q_ref, dtype=float), float(trajectory.dt_s)
    t, i, s = _sample_grid(y.shape[0], h, check_rate(rate_hz, h))
    return (t, *_hermite(y, h, i, s))


def trajectory_frame(
    gait_plan,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    feedforward: bool = False,
    pattern: bool = False,
) -> pd.DataFrame:
    """The table of a :class:`comanwalk.gait.planner.GaitPlan` at ``rate_hz`` [Hz] (columns
    and interpolation in the module docstring).

    Raises:
        UsageError: a rate outside [plan rate, :data:`MAX_RATE_HZ`].
    """
    from comanwalk.robot.model import JOINT_NAMES

    traj = gait_plan.trajectory
    y, h = np.asarray(traj.q_ref, dtype=float), float(traj.dt_s)
    t, i, s = _sample_grid(y.shape[0], h, check_rate(rate_hz, h))
    q, dq = _hermite(y, h, i, s)
    cols: dict[str, np.ndarray] = {"time_s": t}
    for j, name in enumerate(JOINT_NAMES):
        cols[f"{name}_rad"] = q[:, j]
    for j, name in enumerate(JOINT_NAMES):
        cols[f"{name}_rad_s"] = dq[:, j]
    if feedforward:
        tau = _linear(np.asarray(traj.tau_ff, dtype=float), i, s)
        for j, name in enumerate(JOINT_NAMES):
            cols[f"{name}_ff_Nm"] = tau[:, j]
    if pattern:
        pat = gait_plan.pattern
        com, zmp = _linear(pat.com, i, s), _linear(pat.zmp_ref, i, s)
        for k, axis in enumerate("xyz"):
            cols[f"com_{axis}_m"] = com[:, k]
        for k, axis in enumerate("xy"):
            cols[f"zmp_ref_{axis}_m"] = zmp[:, k]
        for side, sole in (("left", pat.left_foot), ("right", pat.right_foot)):
            sole = _linear(sole, i, s)
            for k, axis in enumerate("xyz"):
                cols[f"{side}_sole_{axis}_m"] = sole[:, k]
    return pd.DataFrame({k: np.asarray(v, dtype=np.float64) for k, v in cols.items()})


def velocity_check(frame: pd.DataFrame) -> float:
    """Largest |q(t_k) − q(0) − ∫₀^t_k dq dt| over the joints and rows of an exported table,
    the integral by the trapezoidal rule over the rows [rad]: how well the rate columns
    integrate back to the position columns."""
    from comanwalk.robot.model import JOINT_NAMES

    t = frame["time_s"].to_numpy()
    q = frame[[f"{n}_rad" for n in JOINT_NAMES]].to_numpy()
    dq = frame[[f"{n}_rad_s" for n in JOINT_NAMES]].to_numpy()
    steps = 0.5 * (dq[1:] + dq[:-1]) * np.diff(t)[:, None]
    integral = q[0] + np.vstack([np.zeros((1, q.shape[1])), np.cumsum(steps, axis=0)])
    return float(np.abs(integral - q).max())


def _unit(column: str) -> str:
    if column == "time_s":
        return "s"
    if column.endswith("_rad_s"):
        return "rad/s"
    if column.endswith("_rad"):
        return "rad"
    return "N*m" if column.endswith("_Nm") else "m"


def _logged_row(df: pd.DataFrame, trial: int, run_dir: Path) -> dict:
    hits = df[df["trial"] == int(trial)]
    if hits.empty:
        span = f"1..{len(df)}" if len(df) else "none stored yet"
        raise UsageError(f"trial {trial} is not in {run_dir} (trials {span})")
    return {k: (v.item() if hasattr(v, "item") else v) for k, v in hits.iloc[0].to_dict().items()}


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if v is pd.NA:
        return None
    return v


_LOGGED = (
    "status",
    "fell",
    "fall_reason",
    "speed_mps",
    "energy_j",
    "cost_of_transport",
    "foothold_error_m",
    "min_cop_margin_m",
    "reward",
)
_NOTES = (
    "q_ref is the link-side joint reference in the generated URDF's joint conventions "
    "(comanwalk/urdf, from iit-coman-ros-pkg); <Joint>_rad_s is its rate, the analytic "
    "derivative of the curve the rows sample (see interpolation); the simulator interpolates "
    "the plan's plan_dt_s samples linearly, holds row 0 for settle_s before t = 0, tracks "
    "q_ref with a "
    "motor-position PID (servo 'paper', the paper's) or, with servo 'compensated' "
    "(an extension), adds tau_ff to the motor torque and pre-deflects the motor "
    "reference by tau_ff / K_s (and its rate by d/dt tau_ff / K_s)"
)


def _where(row: dict, trial: int) -> str:
    step, sway, speed = row["step_size_m"], row["lateral_sway_m"], row["desired_speed_mps"]
    return f"trial {trial} (step {step:.4f} m, sway {sway:.4f} m, {speed:g} m/s)"


def _check_row(row: dict, trial: int, allow_fallen: bool) -> None:
    """Refuse, from the stored row alone, a trial that cannot be exported.

    Raises:
        UsageError: an infeasible trial, a fallen one without ``allow_fallen``.
    """
    where = _where(row, trial)
    if row["status"] == "infeasible":
        raise UsageError(f"{where} is infeasible: {row['error'] or 'no plan'}")
    if not is_stable(row) and not allow_fallen:
        why = row["fall_reason"] or row["status"]
        raise UsageError(
            f"{where} fell in simulation ({why}); pass allow_fallen=True to export it anyway"
        )


def _replan(row: dict, trial: int, cfg, allow_fallen: bool):
    """The logged row's gait re-planned with the run's configuration (its extra parameters
    set): ``(configuration, plan)``.

    Raises:
        UsageError: an infeasible trial, a fallen one without ``allow_fallen``
            (:func:`_check_row`), a plan that cannot be rebuilt.
    """
    from comanwalk.runs.trial import plan_for, row_extra

    _check_row(row, trial, allow_fallen)
    step, sway, speed = row["step_size_m"], row["lateral_sway_m"], row["desired_speed_mps"]
    where = _where(row, trial)
    try:
        cfg = dataclasses.replace(cfg, gait=cfg.gait.with_values(row_extra(row, cfg)))
        return cfg, plan_for(step, sway, speed, cfg)
    except GaitInfeasible as exc:
        raise UsageError(f"{where} cannot be planned: {exc}") from None
    except UsageError as exc:  # outside the run's gait box
        raise UsageError(f"{where}: {exc}") from None


def _metadata(run_dir: Path, meta: dict, trial: int, row: dict, cfg, gp, frame, rate_hz) -> dict:
    """The metadata written beside (CSV) or into (Parquet) the table (``velocity_check_rad``:
    :func:`velocity_check` of the table)."""
    from comanwalk import __version__
    from comanwalk import config as cfgmod
    from comanwalk.robot.model import JOINT_NAMES

    traj = gp.trajectory
    git = meta.get("git") if isinstance(meta.get("git"), dict) else None
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "comanwalk_version": __version__,
        "source_run": str(run_dir.resolve()),
        "source_git_commit": None if git is None else git.get("commit"),
        "source_git_dirty": None if git is None else git.get("dirty"),
        "trial": int(trial),
        "step_size_m": float(row["step_size_m"]),
        "lateral_sway_m": float(row["lateral_sway_m"]),
        "desired_speed_mps": float(row["desired_speed_mps"]),
        **cfg.gait.pattern_values(),
        "sole_height_m": float(traj.sole_height_m),
        "rate_hz": float(rate_hz),
        "dt_s": 1.0 / float(rate_hz),
        "plan_dt_s": float(traj.dt_s),
        "interpolation": INTERPOLATION,
        "velocity_check_rad": velocity_check(frame),
        "n_samples": int(len(frame)),
        "duration_s": float(frame["time_s"].iloc[-1]),
        "plan_duration_s": float(traj.duration_s),
        "t_walk_start_s": float(traj.t_walk_start_s),
        "travel_time_s": float(traj.travel_time_s),
        "settle_s": float(cfg.sim.settle_s),
        "servo": cfg.sim.actuators.servo,
        "joint_names": list(JOINT_NAMES),
        "frame": "world: x forward, y left, z up; origin on the ground between the initial feet",
        "columns": list(frame.columns),
        "units": {c: _unit(c) for c in frame.columns},
        "logged": {k: _clean(row.get(k)) for k in _LOGGED},
        "notes": _NOTES,
        "config": cfgmod.to_dict(cfg),
    }


def csv_text(frame: pd.DataFrame, progress: Callable[..., None] | None = None) -> str:
    """The table as CSV text (a header line, one row per sample), made
    :data:`CSV_CHUNK_ROWS` rows at a time; ``progress("rows written", done, total)`` before
    each chunk and at the end. The text is that of one ``to_csv`` call."""
    say = no_steps if progress is None else progress
    buf = io.StringIO()
    n = len(frame)
    for start in range(0, max(n, 1), CSV_CHUNK_ROWS):
        say("rows written", start, n)
        frame.iloc[start : start + CSV_CHUNK_ROWS].to_csv(
            buf, index=False, lineterminator="\n", header=start == 0
        )
    say("rows written", n, n)
    return buf.getvalue()


def _write(out: Path, side: Path | None, fmt: str, frame: pd.DataFrame, text: str, say) -> None:
    """The table (and, for CSV, its sidecar) written atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from comanwalk.runs import store

    out.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "csv":
        body = csv_text(frame, lambda what, done, total: say(f"{out.name}: {what}", done, total))
        store.atomic_write_bytes(out, body.encode())
        store.atomic_write_bytes(side, text.encode())
    else:
        table = pa.Table.from_pandas(frame, preserve_index=False)
        table = table.replace_schema_metadata({METADATA_KEY: text.encode()})
        say(f"writing {out.name} ({len(frame)} rows)")
        buf = io.BytesIO()
        pq.write_table(table, buf)
        store.atomic_write_bytes(out, buf.getvalue())


def export_trial(
    run_dir: str | Path,
    trial: int,
    out: str | Path,
    fmt: str | None = None,
    *,
    feedforward: bool = False,
    pattern: bool = False,
    force: bool = False,
    allow_fallen: bool = False,
    rate_hz: float = DEFAULT_RATE_HZ,
    progress: Callable[..., None] | None = None,
) -> ExportResult:
    """Re-plan logged trial ``trial`` of a run and write its joint references.

    Args:
        run_dir: the run directory.
        trial: the trial number (1-based, as in ``trials.parquet``).
        out: the output file.
        fmt: ``"csv"`` or ``"parquet"`` (default: from the suffix of ``out``).
        feedforward: add the feed-forward torque columns.
        pattern: add the planned CoM, ZMP reference and sole columns.
        force: replace an existing output (and sidecar).
        allow_fallen: export a trial that fell in simulation (status ``ok``); else refused.
        rate_hz: the file's sample rate [Hz], from the plan's (200 Hz) to
            :data:`MAX_RATE_HZ`; joint positions and rates are samples of one C¹ curve
            (module docstring).
        progress: told each slow step (:data:`~comanwalk.runs.progress.StepReport`):
            ``progress("re-planning trial 79")``, ``progress("sampling at 1000 Hz")``,
            ``progress("trial079.csv: rows written", 20000, 128251)``; nothing is printed.

    Raises:
        UsageError: no such trial, an infeasible or fallen trial, an existing output, an
            unknown format, a rate out of range (the messages name the parameters: ``fmt``,
            ``force``, ``allow_fallen``, ``rate_hz``).
        StoreError: no such run, a corrupt store.
    """
    run_dir, out = Path(run_dir), Path(out)
    fmt = infer_format(out, fmt)
    side = sidecar_path(out) if fmt == "csv" else None
    if not force:
        for p in (out, side):
            if p is not None and (p.exists() or p.is_symlink()):
                raise UsageError(f"{p} exists: pass force=True to replace it")
    if out.is_dir():
        raise UsageError(f"{out} is a directory: give a file name")
    for p in (out, side):
        if p is not None:
            check_replaceable(p)
    run = load_run(run_dir)
    rate_hz = check_rate(rate_hz, run.config.gait.pattern.dt_s)  # before any planning
    row = _logged_row(run.trials, trial, run_dir)
    say = no_steps if progress is None else progress
    _check_row(row, trial, allow_fallen)  # the refusals first: a usage error stays one line
    say(f"re-planning trial {trial}")
    cfg, gp = _replan(row, trial, run.config, allow_fallen)
    say(f"sampling at {rate_hz:g} Hz")
    frame = trajectory_frame(gp, rate_hz=rate_hz, feedforward=feedforward, pattern=pattern)
    metadata = _metadata(run_dir, run.meta, trial, row, cfg, gp, frame, rate_hz)
    text = json.dumps(metadata, indent=2, allow_nan=False) + "\n"
    _write(out, side, fmt, frame, text, say)
    # What a reader gets back (tuples become lists).
    return ExportResult(out, side, fmt, frame, json.loads(text), gp)


def read_metadata(path: str | Path) -> dict:
    """The metadata of an exported file: its sidecar (CSV) or schema metadata (Parquet)."""
    import pyarrow.parquet as pq

    path = Path(path)
    if infer_format(path) == "csv":
        return json.loads(sidecar_path(path).read_text())
    md = pq.read_schema(path).metadata or {}
    if METADATA_KEY not in md:
        raise UsageError(f"{path} has no comanwalk metadata")
    return json.loads(md[METADATA_KEY])
