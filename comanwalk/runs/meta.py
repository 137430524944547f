"""Run metadata: what ``run.json`` records about a run besides its trials.

A run directory's ``run.json`` (:mod:`comanwalk.runs.store`) holds the resolved
configuration, the schema version of its trial rows (``schema_version``,
:data:`comanwalk.runs.columns.SCHEMA_VERSION`; a ``run.json`` without it was written before
the version was recorded, and its file's columns say which column groups it lacks), the
versions of the packages and of the comanwalk checkout that ran it, one
``sessions`` entry per invocation (when, where, how many trials were stored before) and a
``progress`` block updated after every generation. ``learn`` and ``compare`` build it here;
``sweep`` runs ``learn``.
"""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import os
import platform
import subprocess
import sys
from pathlib import Path

import pandas as pd

from comanwalk import config as cfgmod
from comanwalk.config import Config
from comanwalk.runs.columns import SCHEMA_VERSION
from comanwalk.runs.store import TRIALS_FILE

__all__ = [
    "git_state",
    "new_meta",
    "now_iso",
    "package_versions",
    "progress_meta",
    "session_record",
    "timestamped_dir",
]

#: Packages whose versions are recorded in ``run.json``.
VERSIONED = (
    "comanwalk",
    "numpy",
    "scipy",
    "pybullet",
    "pandas",
    "pyarrow",
    "joblib",
    "typer",
    "dask",
    "distributed",
)


def package_versions(backend: str) -> dict[str, str]:
    """Versions of Python and of the packages a run depends on (dask only on the dask
    backend), the arithmetic the trials were made with
    (:data:`comanwalk.runs.trial.ARITHMETIC`: with it a re-simulation is exact on any CPU) and,
    for the record, the machine's numerical libraries
    (:func:`comanwalk.runs.trial.float_environment`)."""
    from comanwalk.runs.trial import ARITHMETIC, float_environment

    out = {
        "python": platform.python_version(),
        "arithmetic": ARITHMETIC,
        "float_environment": float_environment(),
    }
    for name in VERSIONED:
        if name in ("dask", "distributed") and backend != "dask":
            continue
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def git_state() -> dict | None:
    """``{"commit", "dirty"}`` of the comanwalk checkout, or None outside git."""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": bool(dirty)} if commit else None


def now_iso() -> str:
    """The current time, ISO 8601 with the local UTC offset, to the second."""
    return _dt.datetime.now(_dt.UTC).astimezone().isoformat(timespec="seconds")


def session_record(cfg: Config, trials_before: int) -> dict:
    """One ``sessions`` entry of ``run.json``: when, where and how this invocation runs."""
    r = cfg.run
    return {
        "started": now_iso(),
        "trials_before": trials_before,
        "workers": r.workers,
        "backend": r.backend,
        "scheduler": r.scheduler,
        "trial_timeout_s": r.trial_timeout_s,
        "host": platform.node(),
        "pid": os.getpid(),
        "argv": list(sys.argv),
    }


def new_meta(cfg: Config, versions: dict[str, str] | None = None, **extra) -> dict:
    """``run.json`` of a new run of ``cfg``: the configuration, the seed, speed and budget,
    the schema version of its rows (:data:`~comanwalk.runs.columns.SCHEMA_VERSION`), the
    versions (``versions``, default :func:`package_versions`), the git state and the first
    session; ``extra`` blocks (``compare``) follow."""
    return {
        "config": cfgmod.to_dict(cfg),
        "seed": cfg.run.seed,
        "desired_speed_mps": cfg.run.speed_mps,
        "trials": cfg.run.trials,
        "started": now_iso(),
        "versions": package_versions(cfg.run.backend) if versions is None else versions,
        "git": git_state(),
        "columns": f"see comanwalk.runs.store ({TRIALS_FILE})",
        "schema_version": SCHEMA_VERSION,
        "sessions": [session_record(cfg, 0)],
        **extra,
    }


def progress_meta(meta: dict, trials: pd.DataFrame, cfg: Config) -> dict:
    """``meta`` with its ``updated`` time and ``progress`` (trials and generations done)."""
    n = len(trials)
    return {
        **meta,
        "updated": now_iso(),
        "progress": {
            "trials_done": n,
            "generations_done": int(trials["generation"].max()) if n else 0,
            "finished": n >= cfg.run.trials,
        },
    }


def timestamped_dir(root: str | Path, prefix: str) -> Path:
    """``<root>/<prefix>-<timestamp>`` that does not exist yet (a numbered suffix if it does)."""
    stamp = _dt.datetime.now().strftime("%Y%m%dT%H%M%S")
    base = Path(root) / f"{prefix}-{stamp}"
    path, k = base, 2
    while path.exists():
        path, k = base.with_name(f"{base.name}-{k}"), k + 1
    return path
