"""A logged gait's joint reference trajectories as a file for the real robot (CSV or Parquet).

``comanwalk export RUN_DIR --trial N --out FILE`` re-plans trial N's gait θ = (step size,
lateral sway) at its desired speed with the run's stored configuration
(``run.json["config"]``, :func:`comanwalk.gait.planner.plan`; nothing is simulated) and writes:

==========================  ======  ============================================================
column                      unit    what
==========================  ======  ============================================================
``time_s``                  s       the plan's clock, ``k·dt_s`` (t = 0: the first sample)
``<JointName>_rad``         rad     link-side joint reference q_ref, one column per joint in
                                    :data:`comanwalk.robot.model.JOINT_NAMES` order
``<JointName>_ff_Nm``       N·m     gravity feed-forward torque τ_ff (``--with-feedforward``)
``com_{x,y,z}_m``           m       planned whole-body CoM, world frame (``--with-pattern``)
``zmp_ref_{x,y}_m``         m       ZMP reference, world frame (``--with-pattern``)
``{left,right}_sole_*_m``   m       planned sole point under each ankle (``--with-pattern``)
==========================  ======  ============================================================

World frame: x forward, y left, z up, origin on the ground midway between the initial feet.
The joint columns always come first. The CSV is a plain header line plus one row per
sample (floats written with the shortest text that reads back to the same double), so any
tool reads it; its metadata (gait, speed, dt, source run and trial, comanwalk version, the
resolved configuration) go to a sidecar ``<FILE>.json``. A Parquet file holds the same columns
(float64) and the same metadata as JSON under the schema's key-value metadata key
``comanwalk``.

How the simulator uses these references (the metadata repeats it): before the plan's clock
starts it holds the first row for ``sim.settle_s``; its motor-position servo tracks q_ref and,
with the gravity feed-forward on, adds τ_ff to the motor torque and pre-deflects the motor
reference by τ_ff / K_s on the series-elastic joints.

A trial whose stored status is ``infeasible``, or whose plan cannot be rebuilt, is an error; so
is one that fell in simulation, unless ``allow_fallen``. An existing output (or sidecar) is
never replaced unless ``force``; files are written atomically.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from comanwalk.errors import GaitInfeasible, UsageError
from comanwalk.outcome.criteria import is_stable
from comanwalk.runs.store import load_run

__all__ = [
    "FORMAT",
    "FORMATS",
    "METADATA_KEY",
    "ExportResult",
    "export_trial",
    "infer_format",
    "read_metadata",
    "sidecar_path",
    "trajectory_frame",
]

FORMATS = ("csv", "parquet")
#: Value of ``format`` in the metadata.
FORMAT = "comanwalk-trajectory"
FORMAT_VERSION = 1
#: Key of the metadata in a Parquet file's schema.
METADATA_KEY = b"comanwalk"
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


def trajectory_frame(gait_plan, *, feedforward: bool = False, pattern: bool = False):
    """The table of a :class:`comanwalk.gait.planner.GaitPlan` (columns in the module docstring)."""
    from comanwalk.robot.model import JOINT_NAMES

    traj = gait_plan.trajectory
    q = np.asarray(traj.q_ref, dtype=float)
    n = q.shape[0]
    cols: dict[str, np.ndarray] = {"time_s": np.arange(n) * traj.dt_s}  # the simulator's grid
    for j, name in enumerate(JOINT_NAMES):
        cols[f"{name}_rad"] = q[:, j]
    if feedforward:
        tau = np.asarray(traj.tau_ff, dtype=float)
        for j, name in enumerate(JOINT_NAMES):
            cols[f"{name}_ff_Nm"] = tau[:, j]
    if pattern:
        pat = gait_plan.pattern
        for k, axis in enumerate("xyz"):
            cols[f"com_{axis}_m"] = pat.com[:, k]
        for k, axis in enumerate("xy"):
            cols[f"zmp_ref_{axis}_m"] = pat.zmp_ref[:, k]
        for side, sole in (("left", pat.left_foot), ("right", pat.right_foot)):
            for k, axis in enumerate("xyz"):
                cols[f"{side}_sole_{axis}_m"] = sole[:, k]
    return pd.DataFrame({k: np.asarray(v, dtype=np.float64) for k, v in cols.items()})


def _unit(column: str) -> str:
    if column == "time_s":
        return "s"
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
    "(comanwalk/urdf, from iit-coman-ros-pkg); the simulator interpolates linearly "
    "between rows, holds row 0 for settle_s before t = 0, tracks q_ref with a "
    "motor-position PID (servo 'paper', the paper's) or, with servo 'compensated' "
    "(an extension), adds tau_ff to the motor torque and pre-deflects the motor "
    "reference by tau_ff / K_s (and its rate by d/dt tau_ff / K_s)"
)


def _replan(row: dict, trial: int, cfg, allow_fallen: bool):
    """The logged row's gait re-planned with the run's configuration (its extra parameters
    set): ``(configuration, plan)``.

    Raises:
        UsageError: an infeasible trial, a fallen one without ``allow_fallen``, a plan that
            cannot be rebuilt.
    """
    from comanwalk.runs.trial import plan_for, row_extra

    step, sway, speed = row["step_size_m"], row["lateral_sway_m"], row["desired_speed_mps"]
    where = f"trial {trial} (step {step:.4f} m, sway {sway:.4f} m, {speed:g} m/s)"
    if row["status"] == "infeasible":
        raise UsageError(f"{where} is infeasible: {row['error'] or 'no plan'}")
    if not is_stable(row) and not allow_fallen:
        why = row["fall_reason"] or row["status"]
        raise UsageError(
            f"{where} fell in simulation ({why}); pass allow_fallen=True to export it anyway"
        )
    try:
        cfg = dataclasses.replace(cfg, gait=cfg.gait.with_values(row_extra(row, cfg)))
        return cfg, plan_for(step, sway, speed, cfg)
    except GaitInfeasible as exc:
        raise UsageError(f"{where} cannot be planned: {exc}") from None
    except UsageError as exc:  # outside the run's gait box
        raise UsageError(f"{where}: {exc}") from None


def _metadata(run_dir: Path, meta: dict, trial: int, row: dict, cfg, gp, frame) -> dict:
    """The metadata written beside (CSV) or into (Parquet) the table."""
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
        "dt_s": float(traj.dt_s),
        "n_samples": int(len(frame)),
        "duration_s": float(traj.duration_s),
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


def _write(out: Path, side: Path | None, fmt: str, frame: pd.DataFrame, text: str) -> None:
    """The table (and, for CSV, its sidecar) written atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from comanwalk.runs import store

    out.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "csv":
        buf = io.StringIO()
        frame.to_csv(buf, index=False, lineterminator="\n")
        store.atomic_write_bytes(out, buf.getvalue().encode())
        store.atomic_write_bytes(side, text.encode())
    else:
        table = pa.Table.from_pandas(frame, preserve_index=False)
        table = table.replace_schema_metadata({METADATA_KEY: text.encode()})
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

    Raises:
        UsageError: no such trial, an infeasible or fallen trial, an existing output, an
            unknown format (the messages name the parameters: ``fmt``, ``force``,
            ``allow_fallen``).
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
    run = load_run(run_dir)
    row = _logged_row(run.trials, trial, run_dir)
    cfg, gp = _replan(row, trial, run.config, allow_fallen)
    frame = trajectory_frame(gp, feedforward=feedforward, pattern=pattern)
    metadata = _metadata(run_dir, run.meta, trial, row, cfg, gp, frame)
    text = json.dumps(metadata, indent=2, allow_nan=False) + "\n"
    _write(out, side, fmt, frame, text)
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
