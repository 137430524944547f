"""The campaigns, declared as data: which commands make the committed results, in which
order, into which directories (``comanwalk campaign NAME [--resume]``; ``make reproduce``,
``make beyond``, ``make servos`` and ``make steady`` run it with ``--resume``).

A campaign is a list of :class:`Step`. Each step is one command: ``comanwalk …``, or
``python -m comanwalk.tools.… …`` for what is computed from the stores only (summaries,
tables of the documents, figures of several runs). Each step names what it makes
(:class:`Output`), and that decides whether it still has work to do:

* a directory is a run store (``run.json`` + ``trials.parquet``), complete when it holds
  all its trials: a learn run that says it finished, a grid with ``n_step × n_sway`` rows, a
  verify store with a row per gait it walks;
* a file is complete when it exists; a glob when it matches at least ``at_least`` files.

A **derived** step (summaries, figures, documents) reads the others' stores: it runs again
whenever any earlier step of its campaign ran, even in an invocation that was interrupted
before it reached the derived steps (``.campaign-pending`` in the campaign's first output
directory records that its derived steps are owed; it is removed once they all ran).

The seeds, speeds, grids and directories are here and nowhere else: the tools that summarise
a campaign (``comanwalk.tools.reproduce``, ``.servos``, ``.steady``) read them from this
module. A campaign's steps are written as comprehensions over those constants rather than as
a TOML file, since a product of seeds × speeds × servos is one line here and would need its
own expansion language in a data file.

Running one (:func:`run`): without ``--resume`` a campaign refuses to start when any of its
outputs exists (nothing is overwritten); with it, complete steps are skipped and the rest
run in order, each command resuming by itself (``learn`` gets ``--resume`` when its store
exists). A finished campaign run again does nothing and says so. Steps of one ``group`` run
side by side (the two one-worker literal Algorithm 1 runs).
"""

from __future__ import annotations

import itertools
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from comanwalk.errors import StoreError, UsageError
from comanwalk.experiments import EXPERIMENTS
from comanwalk.physics.actuators import TORQUE_DRIVE
from comanwalk.robot.model import PROJECT_DIR
from comanwalk.runs.progress import format_duration
from comanwalk.runs.store import read_meta

__all__ = [
    "CAMPAIGNS",
    "Campaign",
    "CampaignError",
    "Output",
    "Step",
    "pending_steps",
    "run",
    "status",
]


class CampaignError(UsageError):
    """A campaign that cannot start as asked (an unknown name or step, results in the
    way)."""


@dataclass(frozen=True)
class Output:
    """Something a step makes: ``path`` relative to the project (a run store's directory, a
    file, or a glob when it holds ``*``), complete as the module docstring says."""

    path: str
    at_least: int = 1


@dataclass(frozen=True)
class Step:
    """One command of a campaign.

    Attributes:
        name: unique within its campaign (``--only`` selects by it).
        argv: the ``comanwalk`` arguments; with ``module`` the arguments of ``python -m
            module``.
        makes: what it writes (:class:`Output`); a step with nothing complete is to run.
        derived: computed from the stores only; runs again whenever an earlier step ran.
        group: consecutive steps of one group run side by side.
        module: a ``python -m`` module instead of the ``comanwalk`` command.
    """

    name: str
    argv: tuple[str, ...]
    makes: tuple[Output, ...]
    derived: bool = False
    group: str | None = None
    module: str | None = None

    def command(self, root: Path = PROJECT_DIR) -> list[str]:
        """The process to start (in ``root``): a ``learn`` or ``grid`` into a store that
        already exists gets ``--resume``."""
        argv = list(self.argv)
        if self.module is None and argv[0] in ("learn", "grid") and "--resume" not in argv:
            out = root / argv[argv.index("--out") + 1]
            if (out / "trials.parquet").exists() or (out / "run.json").exists():
                argv.append("--resume")
        head = [sys.executable, "-m", self.module or "comanwalk"]
        return head + argv

    def shown(self) -> str:
        """The command as a user would type it."""
        head = f"python -m {self.module}" if self.module else "comanwalk"
        return " ".join([head, *self.argv])


@dataclass(frozen=True)
class Campaign:
    """A named list of steps (module docstring)."""

    name: str
    about: str
    steps: tuple[Step, ...]
    reads: tuple[str, ...] = field(default=())  # campaigns whose stores it reads (--list)

    def outputs(self) -> list[str]:
        return [o.path for s in self.steps for o in s.makes]

    def marker(self, root: Path = PROJECT_DIR) -> Path:
        """The file that says its derived steps are owed (never committed: it exists only
        between a step that ran and the end of the derived steps)."""
        return root / "results" / f".campaign-{self.name}-pending"


# --------------------------------------------------------------------------- completeness


def _rows(store: Path) -> int:
    import pyarrow.parquet as pq

    path = store / "trials.parquet"
    return pq.read_metadata(path).num_rows if path.exists() else 0


def store_complete(store: Path) -> bool:
    """Whether the run store ``store`` holds all its trials (module docstring)."""
    try:
        meta = read_meta(store)
    except StoreError:  # none yet, or not a comanwalk run: not complete
        return False
    if "progress" in meta:
        return bool(meta["progress"].get("finished"))
    if "grid" in meta:
        g = meta["grid"]
        return _rows(store) >= int(g["n_step"]) * int(g["n_sway"])
    if "verify" in meta:
        return _rows(store) >= len(meta["verify"]["source_trials"])
    return False


def output_complete(out: Output, root: Path = PROJECT_DIR) -> bool:
    if "*" in out.path:
        return len(list(root.glob(out.path))) >= out.at_least
    path = root / out.path
    if path.is_dir() or "." not in path.name:
        return store_complete(path)
    return path.is_file()


def output_exists(out: Output, root: Path = PROJECT_DIR) -> bool:
    if "*" in out.path:
        return any(root.glob(out.path))
    return (root / out.path).exists()


def pending_steps(c: Campaign, root: Path = PROJECT_DIR) -> list[Step]:
    """The steps with work to do: any not complete, and the derived ones when an earlier
    step has work or the campaign's marker says they are owed."""
    owed = c.marker(root).exists()
    out = []
    for s in c.steps:
        if s.derived and (owed or any(not p.derived for p in out)):
            out.append(s)
        elif not all(output_complete(o, root) for o in s.makes):
            out.append(s)
    return out


def status(c: Campaign, root: Path = PROJECT_DIR) -> list[tuple[Step, str]]:
    """Each step with ``"complete"``, ``"to run"`` or ``"owed"`` (a derived step that an
    earlier step's run makes due)."""
    todo = {s.name for s in pending_steps(c, root)}
    out = []
    for s in c.steps:
        if s.name not in todo:
            out.append((s, "complete"))
        else:
            done = all(output_complete(o, root) for o in s.makes)
            out.append((s, "owed" if s.derived and done else "to run"))
    return out


# ------------------------------------------------------------------------------ running


def _groups(steps: Sequence[Step]) -> list[list[Step]]:
    """Consecutive steps of one group together; every other step alone."""
    out: list[list[Step]] = []
    for s in steps:
        if out and s.group is not None and out[-1][0].group == s.group:
            out[-1].append(s)
        else:
            out.append([s])
    return out


def run(
    name: str | Campaign,
    *,
    resume: bool = False,
    only: Sequence[str] = (),
    root: Path = PROJECT_DIR,
    stream: TextIO | None = None,
) -> int:
    """Run campaign ``name`` (module docstring); 0, or the exit code of the first step that
    failed. ``only``: these steps (each resuming by itself), whatever their state.

    Raises:
        CampaignError: an unknown campaign or step; without ``resume``, an output that
            already exists (nothing is started).
    """
    stream = stream if stream is not None else sys.stdout
    c = name if isinstance(name, Campaign) else campaign(name)
    names = [s.name for s in c.steps]
    unknown = [n for n in only if n not in names]
    if unknown:
        raise CampaignError(
            f"campaign {c.name} has no step {unknown[0]!r} (its steps: `comanwalk campaign "
            f"{c.name} --list`)"
        )
    if not resume:
        there = next((o for s in c.steps for o in s.makes if output_exists(o, root)), None)
        if there is not None:
            raise CampaignError(
                f"{there.path} already holds results of campaign {c.name}: pass --resume to "
                "complete the campaign (nothing is overwritten)"
            )
    todo = [s for s in c.steps if s.name in only] if only else pending_steps(c, root)
    total = len(c.steps)
    if not todo:
        stream.write(
            f"campaign {c.name}: all {total} steps complete; nothing to do "
            f"(outputs under {', '.join(_roots(c))})\n"
        )
        return 0
    stream.write(
        f"campaign {c.name}: {len(todo)} of {total} steps to run ({total - len(todo)} complete)\n"
    )
    stream.flush()
    marker = c.marker(root)
    t0 = time.monotonic()
    n = 0
    for batch in _groups(todo):
        if any(not s.derived for s in batch):  # the derived steps are owed from now on
            marker.parent.mkdir(parents=True, exist_ok=True)
            marker.write_text(f"the derived steps are owed since a run of {batch[0].name}\n")
        for i, s in enumerate(batch):
            stream.write(f"[{n + i + 1}/{len(todo)}] {s.name}: {s.shown()}\n")
        stream.flush()
        t1 = time.monotonic()
        procs = [subprocess.Popen(s.command(root), cwd=root) for s in batch]
        codes = [p.wait() for p in procs]
        n += len(batch)
        took = format_duration(time.monotonic() - t1)
        elapsed = format_duration(time.monotonic() - t0)
        for s, rc in zip(batch, codes, strict=True):
            stream.write(f"[{s.name}] exit {rc} after {took} | {elapsed} elapsed\n")
        stream.flush()
        failed = next((rc for rc in codes if rc != 0), None)
        if failed is not None:
            stream.write(
                f"campaign {c.name}: stopped at {batch[0].name} (exit {failed}); rerun with "
                "--resume to continue\n"
            )
            return failed
    derived = {s.name for s in c.steps if s.derived}
    if derived <= {s.name for s in todo}:  # every derived step ran after the last run
        marker.unlink(missing_ok=True)
    stream.write(
        f"campaign {c.name}: done, {len(todo)} steps | "
        f"{format_duration(time.monotonic() - t0)} elapsed\n"
    )
    return 0


def _roots(c: Campaign) -> list[str]:
    """The top directories of a campaign's outputs (``results/reproduction`` …)."""
    out: dict[str, None] = {}
    for p in c.outputs():
        parts = Path(p).parts
        out["/".join(parts[:3] if parts[:2] == ("results", "beyond") else parts[:2])] = None
    return list(out)


def campaign(name: str) -> Campaign:
    """The campaign ``name`` of :data:`CAMPAIGNS`, or a :class:`CampaignError`."""
    try:
        return CAMPAIGNS[name]
    except KeyError:
        raise CampaignError(
            f"no campaign {name!r}; the campaigns: {', '.join(CAMPAIGNS)}"
        ) from None


def _learn(config: str, out: str, *extra: str) -> tuple[str, ...]:
    return ("learn", "--config", config, *extra, "--out", out, "--quiet")


def _store(path: str) -> tuple[Output, ...]:
    return (Output(path),)


def _experiment(speed: str, servo: str = "paper") -> str:
    key = speed if servo == "paper" else f"{speed}-{servo}"
    return f"experiments/{EXPERIMENTS[key]}"


# ----------------------------------------------------------------------------- reproduce
# §5 of the paper on three seeds per servo, the ground-truth grids, the literal Algorithm 1,
# the drive studies at 0.15 m/s (docs/reproduction.md).

#: Output directory of each servo's reproduction.
REPRODUCE_OUTS = {"paper": "results/reproduction", "compensated": "results/beyond/compensated"}
REPRODUCE_SEEDS = (1, 2, 3)
REPRODUCE_SPEEDS = ("0.05", "0.15")
#: Points of the ground-truth grids along (step size, lateral sway).
GRID = (20, 20)
#: The literal Algorithm 1: the paper's reward fed to RLPF untransformed, one trial at a time
#: (every trial sees every earlier one), seed 1, one worker.
LITERAL_SETTINGS = ("--set", "rlpf.transform=identity", "--batch", "1", "--workers", "1",
                    "--seed", "1")  # fmt: skip
#: The 0.15 m/s grid of the paper's servo on each drive × D-term form, each with the gains the
#: written rule of ``python -m comanwalk.tools.bench_servo`` chose for it (README, "The
#: drive"); the default, voltage drive with the D term on the measured rate, is the grid of
#: the reproduction itself.
DRIVE_GRIDS: dict[str, dict] = {
    "voltage-error": {"drive": "voltage", "velocity_feedforward": True,
                      "kd_nms_per_rad": 400.0, "ki_nm_per_rad_s": 3000.0},
    "torque-error": {"drive": "torque", "velocity_feedforward": True,
                     "kd_nms_per_rad": 600.0, "ki_nm_per_rad_s": 3000.0},
    "torque-measured": {"drive": "torque", "velocity_feedforward": False,
                        "kd_nms_per_rad": 100.0, "ki_nm_per_rad_s": 0.0},
}  # fmt: skip
#: The voltage drive's current limit either side of the chosen 50 A (ρ K_t · 50 A = 205 N·m at
#: the joint): 12.2 A is the old 50 N·m cap (the URDF's effort), 100 A twice the C
#: simulator's.
LIMIT_GRIDS: dict[str, dict] = {
    "current-12.2A": {"current_limit_a": 12.2},
    "current-100A": {"current_limit_a": 100.0},
}


def _toml(v) -> str:
    return str(v).lower() if isinstance(v, bool) else str(v)


def run_name(speed: str, seed: int) -> str:
    """A search's directory name under its servo's directory: ``v0.05-seed1``."""
    return f"v{speed}-seed{seed}"


def grid_name(speed: str) -> str:
    """A ground-truth grid's directory name: ``grid-v0.05-20x20``."""
    return f"grid-v{speed}-{GRID[0]}x{GRID[1]}"


def literal_name(speed: str) -> str:
    """The literal Algorithm 1 run's directory name: ``v0.05-literal``."""
    return f"v{speed}-literal"


def drive_name(name: str) -> str:
    """A drive-study grid's path under the paper servo's directory:
    ``v0.15-drive/torque-error-20x20``."""
    return f"v0.15-drive/{name}-{GRID[0]}x{GRID[1]}"


def reproduce_run(speed: str, seed: int, servo: str = "paper") -> str:
    return f"{REPRODUCE_OUTS[servo]}/{run_name(speed, seed)}"


def reproduce_grid(speed: str, servo: str = "paper") -> str:
    return f"{REPRODUCE_OUTS[servo]}/{grid_name(speed)}"


def literal_run(speed: str) -> str:
    return f"{REPRODUCE_OUTS['paper']}/{literal_name(speed)}"


def drive_grid(name: str) -> str:
    return f"{REPRODUCE_OUTS['paper']}/{drive_name(name)}"


def _grid(speed: str, config: str, out: str, shape=GRID, *extra: str) -> tuple[str, ...]:
    return ("grid", "--config", config, "--speed", speed, "--n-step", str(shape[0]),
            "--n-sway", str(shape[1]), *extra, "--out", out)  # fmt: skip


def _reproduce() -> Campaign:
    steps = [
        Step(f"literal-{v}", _learn(_experiment(v), literal_run(v), *LITERAL_SETTINGS),
             _store(literal_run(v)), group="literal")
        for v in REPRODUCE_SPEEDS
    ]  # fmt: skip
    for servo in REPRODUCE_OUTS:
        for v in REPRODUCE_SPEEDS:
            cfg = _experiment(v, servo)
            for seed in REPRODUCE_SEEDS:
                out = reproduce_run(v, seed, servo)
                steps.append(Step(f"{servo}-{v}-seed{seed}",
                                  _learn(cfg, out, "--seed", str(seed)), _store(out)))  # fmt: skip
            g = reproduce_grid(v, servo)
            steps.append(Step(f"{servo}-grid-{v}", _grid(v, cfg, g), _store(g)))
    for name, act in {**DRIVE_GRIDS, **LIMIT_GRIDS}.items():
        sets = [x for k, val in act.items() for x in ("--set", f"sim.actuators.{k}={_toml(val)}")]
        out = drive_grid(name)
        steps.append(Step(f"drive-{name}", _grid("0.15", _experiment("0.15"), out, GRID, *sets),
                          _store(out)))  # fmt: skip
    tool = "comanwalk.tools.reproduce"
    root = REPRODUCE_OUTS["paper"]
    steps += [
        Step("persistence", ("--persistence",), (Output(f"{root}/persistence.json"),),
             derived=True, module=tool),
        *(Step(f"summary-{servo}", ("--summary", "--servo", servo),
               (Output(f"{d}/summary.json"), Output(f"{d}/v0.05-seed1/reward_landscape.png")),
               derived=True, module=tool)
          for servo, d in REPRODUCE_OUTS.items()),
        Step("docs", ("--docs",), (Output("docs/reproduction.md"),), derived=True, module=tool),
    ]  # fmt: skip
    return Campaign(
        "reproduce",
        "§5 of the paper on 3 seeds per servo (paper's, compensated), the 20 × 20 grids, the "
        "literal Algorithm 1, the drive studies; docs/reproduction.md",
        tuple(steps),
    )


# -------------------------------------------------------------------------------- beyond
# The results beyond the paper (results/beyond/, docs/beyond_the_paper.md). The first steps
# read the reproduction's seed-1 run at 0.05 m/s.

BEYOND_RUN = reproduce_run("0.05", 1)
FIVE_D = "results/beyond/v0.05-5d-seed1"
SWEEP = "results/beyond/sweep-seed1"
SWEEP_SPEEDS = "0.03,0.05,0.08,0.1,0.12,0.15"
COMPARE = "results/beyond/compare-v0.05"
COMPARE_METHODS = ("cmaes", "mapelites", "random", "rlpf", "tpe")
COMPARE_SEEDS = 5


def _beyond() -> Campaign:
    sole = "results/beyond/robustness-sole-v0.05-seed1"
    sweep_runs = (*(Output(f"{SWEEP}/v{v}") for v in SWEEP_SPEEDS.split(",")),
                  Output(f"{SWEEP}/gait_map.json"))  # fmt: skip
    compare_runs = tuple(
        Output(f"{COMPARE}/{m}-seed{s}") for m in COMPARE_METHODS for s in range(COMPARE_SEEDS)
    )
    steps = (
        Step("report", ("report", BEYOND_RUN, "--all-stable"),
             (Output(f"{BEYOND_RUN}/pareto.png"),)),
        # The paper's criterion: with the paper's servo almost no gait of these runs walks.
        Step("sensitivity", ("sensitivity", BEYOND_RUN, "--criterion", "stable", "--quiet"),
             (Output(f"{BEYOND_RUN}/sensitivity.json"),)),
        Step("robustness", ("robustness", BEYOND_RUN, "--top", "5"),
             (Output(f"{BEYOND_RUN}/robustness.json"),)),
        Step("robustness-sole", ("robustness", BEYOND_RUN, "--top", "5", "--variants",
                                 "baseline,sole_0.079,sole_0.079_unplanned", "--out", sole),
             (Output(f"{sole}/robustness.json"),)),
        Step("sweep", ("sweep", "--speeds", SWEEP_SPEEDS, "--trials", "120", "--seed", "1",
                       "--out", SWEEP, "--quiet"), sweep_runs),
        Step("5d", _learn("experiments/coman_0.05mps_5d.toml", FIVE_D), _store(FIVE_D)),
        Step("5d-plot", ("plot", FIVE_D), (Output(f"{FIVE_D}/reward_landscape.png"),)),
        Step("5d-report", ("report", FIVE_D, "--all-stable"), (Output(f"{FIVE_D}/pareto.png"),)),
        Step("5d-sensitivity", ("sensitivity", FIVE_D, "--criterion", "stable", "--quiet"),
             (Output(f"{FIVE_D}/sensitivity.json"),)),
        Step("compare", ("compare", "--speed", "0.05", "--trials", "120", "--seeds",
                         str(COMPARE_SEEDS), "--config", _experiment("0.05"), "--out", COMPARE,
                         "--quiet"), (*compare_runs, Output(f"{COMPARE}/compare.json"))),
    )  # fmt: skip
    return Campaign(
        "beyond",
        "the results beyond the paper: report, sensitivity, robustness, speed sweep, 5-D "
        "search, optimizer comparison (docs/beyond_the_paper.md)",
        steps,
        reads=("reproduce",),
    )


# -------------------------------------------------------------------------------- servos
# Which servo widens the range of walking steps, and how far the answer depends on the
# values the paper does not print (docs/beyond_the_paper.md, the servo study).

SERVOS_OUT = "results/beyond/servos"
SERVOS = ("paper", "compensated", "link")
SERVO_SEEDS = (1, 2, 3)
SENSITIVITY_GRID = (8, 8)
SENSITIVITY_SPEED = "0.05"
#: The servos of the sensitivity study: the paper's and the study's winner (the widest
#: walking range at 0.05 m/s; ``comanwalk.tools.servos --summary`` checks that the winner it
#: computes is this one).
SENSITIVITY_SERVOS = ("paper", "compensated")

#: Variations of one value the paper does not print, each as ``--set`` settings; the first
#: is the study's configuration itself. Sources of the defaults: K_p, K_d from the servo
#: study of issue 12 (``tools/bench_servo.py``), B_s ≈ 3 % of critical (the reference
#: data's 0.0015 N·m·s/rad is also tried), the pattern values of ``gait.pattern``.
VARIANTS: dict[str, tuple[str, ...]] = {
    "baseline": (),
    "kp_250": ("sim.actuators.kp_nm_per_rad=250.0",),
    "kp_500": ("sim.actuators.kp_nm_per_rad=500.0",),
    "kp_2000": ("sim.actuators.kp_nm_per_rad=2000.0",),
    # The one COMAN gain in a public source: the leg stiffness of 50 N·m/deg in the Gazebo
    # configurations of the COMAN model repository (reference data, coman_lower_body.md,
    # "Surprises" 4): 50 · 180/π = 2864.8 N·m/rad. A simulation gain, not the hardware's.
    "kp_gazebo_2865": ("sim.actuators.kp_nm_per_rad=2864.79",),
    "kd_50": ("sim.actuators.kd_nms_per_rad=50.0",),
    "kd_300": ("sim.actuators.kd_nms_per_rad=300.0",),
    # K_i of the torque drive's runs (the default voltage drive's rule gives 0)
    "ki_1000": ("sim.actuators.ki_nm_per_rad_s=1000.0",),
    "bs_0.0015": ("sim.actuators.spring_damping_nms_per_rad=0.0015",),
    "bs_0.05": ("sim.actuators.spring_damping_nms_per_rad=0.05",),
    # the D terms on the rate error, the reference rate fed forward (the default: measured)
    "velocity_ff": ("sim.actuators.velocity_feedforward=true",),
    # the ideal torque source with its own gains (an extension: the committed runs' drive)
    "drive_torque": tuple(f"sim.actuators.{k}={_toml(v)}" for k, v in TORQUE_DRIVE.items()),
    "apex_0.02": ("gait.pattern.swing_height_m=0.02",),
    "apex_0.05": ("gait.pattern.swing_height_m=0.05",),
    "ds_0.2": ("gait.pattern.double_support_fraction=0.2",),
    "ds_0.5": ("gait.pattern.double_support_fraction=0.5",),
}


def servo_map(speed: str, servo: str) -> str:
    """The 20 × 20 grid of ``servo`` at ``speed``: the reproduction's for the paper's and the
    compensated servo, the study's own for the link servo."""
    return (reproduce_grid(speed, servo) if servo in REPRODUCE_OUTS
            else f"{SERVOS_OUT}/{servo}/grid-v{speed}-{GRID[0]}x{GRID[1]}")  # fmt: skip


def servo_search(seed: int, servo: str, speed: str = "0.05") -> str:
    return (reproduce_run(speed, seed, servo) if servo in REPRODUCE_OUTS
            else f"{SERVOS_OUT}/{servo}/v{speed}-seed{seed}")  # fmt: skip


def sensitivity_dir(servo: str, variant: str) -> str:
    return f"{SERVOS_OUT}/sensitivity/{servo}/{variant}"


def _servos() -> Campaign:
    own = [s for s in SERVOS if s not in REPRODUCE_OUTS]
    steps = [
        Step(f"map-{servo}-{v}", _grid(v, _experiment(v), servo_map(v, servo), GRID,
                                       "--servo", servo), _store(servo_map(v, servo)))
        for servo in own for v in REPRODUCE_SPEEDS
    ]  # fmt: skip
    steps += [
        Step(f"search-{servo}-seed{seed}",
             _learn(_experiment("0.05"), servo_search(seed, servo), "--servo", servo,
                    "--seed", str(seed)), _store(servo_search(seed, servo)))
        for servo in own for seed in SERVO_SEEDS
    ]  # fmt: skip
    for servo in SENSITIVITY_SERVOS:
        for variant, settings in VARIANTS.items():
            sets = [x for s in settings for x in ("--set", s)]
            out = sensitivity_dir(servo, variant)
            steps.append(Step(
                f"sensitivity-{servo}-{variant}",
                _grid(SENSITIVITY_SPEED, _experiment(SENSITIVITY_SPEED), out, SENSITIVITY_GRID,
                      "--servo", servo, *sets), _store(out)))  # fmt: skip
    tool = "comanwalk.tools.servos"
    steps += [
        Step("summary", ("--summary",), (Output(f"{SERVOS_OUT}/summary.json"),
                                         Output(f"{SERVOS_OUT}/maps_v0.05.png"),
                                         Output(f"{SERVOS_OUT}/maps_v0.15.png"),
                                         Output(f"{SERVOS_OUT}/sensitivity.png")),
             derived=True, module=tool),
        Step("docs", ("--docs",), (Output("docs/beyond_the_paper.md"),), derived=True,
             module=tool),
    ]  # fmt: skip
    return Campaign(
        "servos",
        "the servo study: paper, compensated and link servos on grids and searches, and the "
        "sensitivity to the values the paper does not print (docs/beyond_the_paper.md)",
        tuple(steps),
        reads=("reproduce",),
    )


# -------------------------------------------------------------------------------- steady
# Do the gaits the search finds keep walking? Long walks, stride maps and N-step searches
# (docs/beyond_the_paper.md, "Steady gaits").

#: The runs whose gaits are walked longer: (servo, speed, seed) → run directory.
STEADY_RUNS: dict[tuple[str, str, int], str] = {
    **{("paper", v, s): reproduce_run(v, s) for v in REPRODUCE_SPEEDS for s in (1, 2, 3)},
    **{("compensated", "0.05", s): reproduce_run("0.05", s, "compensated") for s in (1, 2, 3)},
    **{("link", "0.05", s): servo_search(s, "link") for s in (1, 2, 3)},
}
#: Lengths of the long walks [steps].
LENGTHS = "8,16,32"
#: The walk the stride map samples [steps]: 32 strides. The paper servo's gaits approach
#: their cycle slowly (successive strides closer by ~0.8 each on a 32-step walk of
#: results/reproduction/v0.05-seed1 trial 100, still 3.6 natural units apart at the end).
STRIDE_STEPS = "64"
#: How many of each run's best persisting gaits get a stride map.
STRIDE_TOP = 3
#: The gait whose stride map is also taken at the touchdown section, to compare with the
#: mid-stance one (a smooth cycle's multipliers do not depend on the phase): the steady
#: gait the stride step finds in results/reproduction/v0.05-seed1.
TOUCHDOWN_CHECK = "100"
#: The N-step searches: steps of every trial's walk, their configurations and seeds.
SEARCH_STEPS = 8
SEARCH_SPEEDS = ("0.05", "0.15")
SEARCH_SEEDS = (1, 2, 3)
STEADY_OUT = "results/beyond/steady"
#: The long walk the N-step searches' gaits are judged by [steps].
SEARCH_CHECK = "32"
#: The order of the other seeds' long walks: the cheapest first (link, compensated, paper
#: at 0.05 m/s; the paper's 0.15 m/s runs have 300-odd stable gaits each).
_COST = {("paper", "0.05"): 0, ("link", "0.05"): 1, ("compensated", "0.05"): 2,
         ("paper", "0.15"): 3}  # fmt: skip


def steady_search(speed: str, seed: int) -> str:
    return f"{STEADY_OUT}/v{speed}-{SEARCH_STEPS}steps-seed{seed}"


def _verify(run_dir: str, lengths: str) -> tuple[tuple[str, ...], tuple[Output, ...]]:
    """The arguments of ``verify RUN --all --steps LENGTHS`` and what it makes."""
    makes = tuple(Output(f"{run_dir}/verify/steps-{n}") for n in lengths.split(","))
    return ("verify", run_dir, "--all", "--steps", lengths), (
        *makes,
        Output(f"{run_dir}/verify/verify.json"),
    )


def _steady() -> Campaign:
    """Seed 1's walks and stride maps first, then the searches, then the other seeds'
    walks, cheapest first (an interrupted campaign has the answer to every question first,
    and more seeds of them later)."""

    def verify(key) -> Step:
        servo, speed, seed = key
        argv, makes = _verify(STEADY_RUNS[key], LENGTHS)
        return Step(f"verify-{servo}-{speed}-{seed}", argv, makes)

    first = [k for k in STEADY_RUNS if k[2] == 1]
    steps = [verify(k) for k in first]
    for servo, v, n in first:
        run_dir = STEADY_RUNS[(servo, v, n)]
        steps.append(Step(
            f"stride-{servo}-{v}",
            ("stride", run_dir, "--top", str(STRIDE_TOP), "--steps", STRIDE_STEPS),
            (Output(f"{run_dir}/stride/trial-*-{STRIDE_STEPS}steps-mid-stance.json",
                    STRIDE_TOP),)))  # fmt: skip
    run_dir = STEADY_RUNS[("paper", "0.05", 1)]
    steps.append(Step(
        "stride-touchdown",
        ("stride", run_dir, "--trial", TOUCHDOWN_CHECK, "--steps", STRIDE_STEPS,
         "--section", "touchdown"),
        (Output(f"{run_dir}/stride/trial-{int(TOUCHDOWN_CHECK):03d}-{STRIDE_STEPS}steps-"
                "touchdown.json"),)))  # fmt: skip
    for speed, seed in itertools.product(SEARCH_SPEEDS, SEARCH_SEEDS):
        d = steady_search(speed, seed)
        steps.append(Step(f"learn-{speed}-{seed}",
                          _learn(_experiment(speed), d, "--seed", str(seed), "--steps",
                                 str(SEARCH_STEPS)), _store(d)))  # fmt: skip
        argv, makes = _verify(d, SEARCH_CHECK)
        steps.append(Step(f"verify-search-{speed}-{seed}", argv, makes))
    later = sorted((k for k in STEADY_RUNS if k[2] != 1), key=lambda k: (_COST[k[:2]], k[2]))
    steps += [verify(k) for k in later]
    steps.append(Step("summary", ("--summary",), (Output(f"{STEADY_OUT}/summary.json"),
                                                  Output(f"{STEADY_OUT}/persistence.png"),
                                                  Output("docs/beyond_the_paper.md")),
                      derived=True, module="comanwalk.tools.steady"))  # fmt: skip
    return Campaign(
        "steady",
        "do the search's gaits keep walking? long walks, stride maps, 8-step searches "
        '(docs/beyond_the_paper.md, "Steady gaits")',
        tuple(steps),
        reads=("reproduce", "servos"),
    )


#: Every campaign by name, in the order they build on each other.
CAMPAIGNS: dict[str, Campaign] = {
    c.name: c for c in (_reproduce(), _beyond(), _servos(), _steady())
}
