"""Commands that run trials and store them: learn, grid, compare, sweep."""

from __future__ import annotations

from comanwalk.cli.common import guard
from comanwalk.runs.compare import compare_command
from comanwalk.runs.grid import grid_command
from comanwalk.runs.learn import learn_command
from comanwalk.runs.sweep import sweep_command

#: The configuration keys the library names in its messages, as the flags that set them.
RUN_FLAGS = {
    "run.speed_mps": "--speed",
    "run.trials": "--trials",
    "run.seed": "--seed",
    "run.batch": "--batch",
    "run.workers": "--workers",
    "run.backend": "--backend",
    "run.scheduler": "--scheduler",
    "run.trial_timeout_s": "--trial-timeout",
    "rlpf.n_init": "--init",
}


def _flags(*names: str) -> dict[str, str]:
    """The part of :data:`RUN_FLAGS` whose flags a command has."""
    return {k: v for k, v in RUN_FLAGS.items() if v in names}


COMMANDS = {
    "learn": guard(learn_command, RUN_FLAGS),
    "grid": guard(grid_command, _flags("--speed", "--workers")),
    "compare": guard(compare_command, _flags("--speed", "--trials", "--workers")),
    "sweep": guard(sweep_command, _flags("--trials", "--seed", "--workers")),
}
