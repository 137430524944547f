"""Scaffolding shared by the tests: a shortened trial and synthetic run directories.

The shortened trial (1 step, 0.3 s / 0.2 s holds, 0.5 ms physics step, 0.1 s settle) costs
~0.3 s instead of ~2 s; physics tests that need the default trial do not use it. Import as
``from support import ...`` (pytest puts ``tests/`` on the path).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from comanwalk import config as cfgmod
from comanwalk.runs.store import RunStore

#: The shortened trial as config overrides (the ``gait`` and ``sim`` layers only).
SHORT_TRIAL: dict = {
    "gait": {"n_steps": 1, "pattern": {"start_hold_s": 0.3, "end_hold_s": 0.2}},
    "sim": {"timestep_s": 0.0005, "settle_s": 0.1, "rest_wait_max_s": 0.0},
}

#: The same as TOML tables, to append to a file's own ``[run]`` / ``[rlpf]`` tables.
SHORT_TRIAL_TOML = """\
[gait]
n_steps = 1

[gait.pattern]
start_hold_s = 0.3
end_hold_s = 0.2

[sim]
timestep_s = 0.0005
settle_s = 0.1
rest_wait_max_s = 0.0
"""


#: A whole configuration file for end-to-end runs of 4 shortened trials (L = 2, σ = 4, B = 2,
#: 2 workers, seed 0) at 0.05 m/s.
TINY_RUN_TOML = (
    """\
[run]
speed_mps = 0.05
trials = 4
seed = 0
batch = 2
workers = 2

[rlpf]
n_init = 2
max_particles = 4

"""
    + SHORT_TRIAL_TOML
)


def merge(base: dict, over: dict) -> dict:
    """``base`` with the nested dict ``over`` merged in (neither is changed)."""
    out = dict(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def short(over: dict | None = None) -> dict:
    """The shortened trial's overrides with ``over`` merged in (a dict for ``from_dict``)."""
    return merge(SHORT_TRIAL, over or {})


def store_run(
    path: Path, cfg: cfgmod.Config, records: list[dict], meta: dict | None = None
) -> Path:
    """A run directory holding ``records`` as its trials (one generation each); the columns a
    record lacks take neutral values (V = 0, no energy, no error). ``meta``: more fields of
    ``run.json`` (``{"verify": {...}}`` makes a store as ``comanwalk verify`` writes one)."""
    store = RunStore.create(
        path, {"config": cfgmod.to_dict(cfg), "seed": cfg.run.seed, **(meta or {})}
    )
    for i, rec in enumerate(records, start=1):
        row = {
            "trial": i,
            "generation": i,
            "desired_speed_mps": cfg.run.speed_mps,
            "speed_mps": 0.0,
            "distance_m": 0.0,
            "energy_j": 0.0,
            "cost_of_transport": math.nan,
            "foothold_error_m": math.nan,
            "sim_time_s": 1.0,
            "wall_time_s": 0.1,
            "parent": None,
            "noise": math.nan,
            "seed": i,
            "error": "",
            "fall_reason": "",
            **{k: v for k, v in rec.items() if v is not None and k != "seed"},
        }
        store.append([row])
    store.unlock()
    return path


def trial_row(trial: int = 1, **over) -> dict:
    """A complete stored row of a stable 2 cm / 3 cm trial at 0.05 m/s, with ``over`` applied."""
    row = dict(
        trial=trial,
        generation=trial,
        step_size_m=0.02,
        lateral_sway_m=0.03,
        desired_speed_mps=0.05,
        speed_mps=0.05,
        distance_m=0.2,
        fell=False,
        fall_reason="",
        reward=2000.0,
        energy_j=1.0,
        cost_of_transport=1.0,
        foothold_error_m=0.004,
        sim_time_s=1.0,
        wall_time_s=1.0,
        status="ok",
        error="",
        parent=None,
        noise=math.nan,
        seed=trial,
        max_swing_load_n=0.0,
        swing_contact_fraction=0.0,
    )
    row.update(over)
    return row


def invoke(*args):
    """Run the ``comanwalk`` application in-process with ``args`` (the command first, as on
    the command line) and return Click's result (``exit_code``, ``stdout``, ``stderr``)."""
    from typer.testing import CliRunner

    from comanwalk.cli import app

    return CliRunner().invoke(app, [str(a) for a in args])


def assert_one_line_error(result, *words) -> str:
    """A usage error as the CLI reports it: exit code 2, no traceback, and one stderr line
    ``comanwalk: error: …`` holding each of ``words``; returns that line. ``result`` is
    Click's (from :func:`invoke`) or a finished ``subprocess.run`` of ``python -m
    comanwalk``."""
    code = getattr(result, "exit_code", None)
    code = result.returncode if code is None else code
    output = getattr(result, "output", "") or ""
    assert code == 2, result.stderr + output
    assert "Traceback" not in result.stderr + output
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("comanwalk: error: "), result.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def compensated_on_the_torque_drive(cfg: cfgmod.Config) -> cfgmod.Config:
    """``cfg`` with the compensated servo on the torque drive and its gains (both extensions,
    the setup the committed compensated runs were made with): the one with which the
    10 cm / 6 cm gait at 0.05 m/s walks."""
    from comanwalk.physics.actuators import TORQUE_DRIVE

    return cfgmod.with_overrides(
        cfg, {"sim": {"actuators": {"servo": "compensated", **TORQUE_DRIVE}}}
    )


def older_copy(src: Path, dst: Path, groups: tuple[int, ...], version=None) -> Path:
    """A copy of run ``src`` as an older comanwalk wrote it: the column groups ``groups`` of
    ``runs.columns.ADDED_GROUPS`` left out of trials.parquet, and ``schema_version`` as given
    (None: absent)."""
    import pyarrow.parquet as pq

    from comanwalk.runs import columns as col
    from comanwalk.runs import store as st

    dst.mkdir()
    table = pq.read_table(src / st.TRIALS_FILE)
    drop = [c for i in groups for c in col.ADDED_GROUPS[i] if c in table.column_names]
    table = table.drop_columns(drop)
    pq.write_table(table, dst / st.TRIALS_FILE)
    meta = json.loads((src / st.META_FILE).read_text())
    meta.pop("schema_version", None)
    if version is not None:
        meta["schema_version"] = version
    (dst / st.META_FILE).write_text(json.dumps(meta))
    return dst
