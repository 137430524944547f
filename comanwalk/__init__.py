"""comanwalk: global policy search for stable walking gaits of the compliant humanoid COMAN.

Reproduces and extends Dallali, Kormushev, Li & Caldwell (2012), "On Global Optimization of
Walking Gaits for the Compliant Humanoid Robot, COMAN Using Reinforcement Learning".

The names below are the Python side of the command line, for a notebook or a script. They
load lazily: ``import comanwalk`` costs nothing, and the simulator, the plotting library and
the CLI are imported only by the names that need them.

* configuration: :class:`Config`, :func:`load_config` (a TOML file), :func:`experiment_config`
  (the paper's experiments, ``"0.05"`` / ``"0.15"``);
* one trial: :func:`plan` (θ → walking pattern and joint references), :func:`simulate` (a
  planned trajectory in PyBullet → :class:`TrialResult`), :func:`run_trial` (both, and the
  reward: the row a run stores);
* a search: :func:`learn` (RLPF over θ, stored in a run directory), :class:`RLPF` and
  :class:`RLPFConfig` (Algorithm 1 on any black box), :func:`load_run` (a run directory:
  configuration, ``run.json`` and the trials as a DataFrame);
* results: :func:`build_report` (the cheapest stable gaits, clusters and Pareto front,
  computed without writing), the figure functions (``ax=`` to draw into your axes; they
  return the figure and write only when given a path);
* :class:`ComanwalkError`, the base of every error comanwalk raises on purpose.
"""

from __future__ import annotations

import importlib

from comanwalk import _numba_env  # noqa: F401  (numba's environment, before numba loads)

__version__ = "0.1.0"

#: Public name → "module:attribute" it is loaded from on first use.
_LAZY = {
    "Config": "comanwalk.config:Config",
    "load_config": "comanwalk.config:load",
    "experiment_config": "comanwalk.experiments:experiment_config",
    "plan": "comanwalk.gait.planner:plan",
    "simulate": "comanwalk.sim.world:simulate",
    "run_trial": "comanwalk.runs.trial:run_trial",
    "TrialResult": "comanwalk.outcome.result:TrialResult",
    "learn": "comanwalk.runs.learn:learn",
    "load_run": "comanwalk.runs.store:load_run",
    "RLPF": "comanwalk.search.rlpf:RLPF",
    "RLPFConfig": "comanwalk.search.rlpf:RLPFConfig",
    "build_report": "comanwalk.analysis.report:build_report",
    "plot_reward_vs_trial": "comanwalk.figures.search:plot_reward_vs_trial",
    "plot_reward_landscape": "comanwalk.figures.landscape:plot_reward_landscape",
    "plot_speed_vs_step": "comanwalk.figures.search:plot_speed_vs_step",
    "plot_pattern": "comanwalk.figures.pattern:plot_pattern",
    "plot_run": "comanwalk.figures.search:plot_run",
    "load_run_data": "comanwalk.figures.rundata:load_run_data",
    "write_html_report": "comanwalk.figures.html_report:write_html_report",
    "list_runs": "comanwalk.runs.listing:list_runs",
    "mirror_run": "comanwalk.runs.optuna_mirror:mirror_run",
    "config_toml": "comanwalk.config:config_toml",
    "with_settings": "comanwalk.config:with_settings",
    "ComanwalkError": "comanwalk.errors:ComanwalkError",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    target = _LAZY.get(name)
    if target is None:
        raise AttributeError(f"module 'comanwalk' has no attribute {name!r}")
    module, _, attr = target.partition(":")
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
