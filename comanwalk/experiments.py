"""The paper's experiments (§5) and their settings: the RLPF parameters the paper does not
print, chosen here and argued below, and the experiment files under ``experiments/``.

``EXPERIMENTS`` names the four experiment files: the paper's two speeds with the paper's
servo, and the same two with the compensated servo (an extension, labelled as such in every
file). :func:`experiment_config` builds one from :class:`comanwalk.config.Config` defaults
plus the values here; :func:`experiment_toml` writes it out with every setting of every
layer (:func:`comanwalk.config.config_toml`, below a header of comments that say where the
values come from), and a test keeps the committed files equal to it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from comanwalk import config as cfgmod
from comanwalk.config import Config
from comanwalk.gait.planner import GaitConfig
from comanwalk.search.weights import DEFAULT_TRANSFORM

#: The search box of the paper's two-parameter experiments: step size [m] × lateral sway [m]
#: (GaitConfig's defaults, the one place they are set).
PAPER_BOX = [list(GaitConfig().step_size_bounds_m), list(GaitConfig().sway_bounds_m)]

# Defaults for the paper's two experiments (§5); the paper does not print L, ε_0, λ or σ.
# Box: step size × lateral sway, the defaults of GaitConfig ([0.005, 0.15] m × [0.0, 0.10] m,
# the project's brief).
# * n_init L ≈ N/6: 20 of 120 trials. Fig. 7 shows no fall after trial ~30, so learning must
#   have started well before trial 30. Twenty uniform points put about five in each quarter of
#   the box, enough to find the stable region (sway < 0.0226 m falls for sure). 400 trials at
#   0.15 m/s: L = 60, since the faster gait's stable region is expected to be smaller.
# * noise0 ε_0 = 0.10 of each range (1.45 cm of step size, 1 cm of sway): wide enough to jump
#   between neighbouring initial particles, narrow enough to stay inside a stable region.
# * decay λ = 0.1^(1/(N − L − 1)): the last trial's noise is ε_0/10 (1.5 mm of step size), finer
#   than the clusters of Fig. 8/10 but not frozen: 0.977 (120 trials), 0.9932 (400 trials).
# * max_particles σ: 30 = 1.5 L at 0.05 m/s, 60 = L at 0.15 m/s. The set is full soon after the
#   uniform phase, so every new trial must beat the worst particle to stay. The paper found two
#   clusters at 0.05 m/s; on Himmelblau's function with the 120-trial settings (batch 2,
#   20 seeds) σ = 20 kept 1.6 of the 4 optima and both modes of a 1-D bimodal function in 11/20
#   seeds, σ = 30 kept 2.15 and 18/20 (concentration still 10x uniform search). The 400-trial
#   settings kept 2.65 of 4, 19/20, concentration 30x.
# * transform "rank" (see the module docstring); niching off, so the runs are Algorithm 1
#   (niching "rtr" kept 2.85 and 3.8 of 4 with the same settings).
PAPER_EXPERIMENT_DEFAULTS: dict[str, dict[str, Any]] = {
    "0.05": {
        "desired_speed_mps": 0.05,
        "bounds": PAPER_BOX,
        "n_trials": 120,
        "n_init": 20,
        "noise0": 0.10,
        "decay": 0.977,
        "max_particles": 30,
        "transform": DEFAULT_TRANSFORM,
        "niching": None,
    },
    "0.15": {
        "desired_speed_mps": 0.15,
        "bounds": PAPER_BOX,
        "n_trials": 400,
        "n_init": 60,
        "noise0": 0.10,
        "decay": 0.9932,
        "max_particles": 60,
        "transform": DEFAULT_TRANSFORM,
        "niching": None,
    },
}


#: The paper's two experiments (§5) with the paper's servo, the same two with the
#: compensated servo (an extension), and their files in ``experiments/``.
EXPERIMENTS = {
    "0.05": "coman_0.05mps.toml",
    "0.15": "coman_0.15mps.toml",
    "0.05-compensated": "coman_0.05mps_compensated.toml",
    "0.15-compensated": "coman_0.15mps_compensated.toml",
}

_EXPERIMENT_TEXT = {
    "0.05": "the first experiment of the paper (§5, Figs. 7-8): V_d = 0.05 m/s, 120 trials",
    "0.15": "the second experiment of the paper (§5, Figs. 9-10): V_d = 0.15 m/s, 400 trials",
    "0.05-compensated": "EXTENSION, not the paper's: the first experiment (V_d = 0.05 m/s, "
    "120 trials) with the compensated servo",
    "0.15-compensated": "EXTENSION, not the paper's: the second experiment (V_d = 0.15 m/s, "
    "400 trials) with the compensated servo",
}

_HEADER = """\
# comanwalk experiment: {what}.
#   comanwalk learn --config experiments/{file}      (flags override this file)
#
# Every setting of every layer is written out. Generated from comanwalk.config.Config()
# defaults plus the experiment's own values by comanwalk.experiments.experiment_toml;
# regenerate with
#   python -c "import comanwalk.experiments as m; m.write_experiment_files('experiments')"
# Where the values come from:
#   [run]      speed_mps, trials: paper §5 (Fig. 7: 120 trials at 0.05 m/s; Fig. 9: 400 trials
#              at 0.15 m/s). seed 0, batch 2 (generations of 2 trials, never tied to the worker
#              count), 2 loky workers: comanwalk defaults. trial_timeout_s is only a watchdog
#              for real hangs; a trial's length is bounded by sim.max_steps. scheduler: unset.
#   [rlpf]     L (n_init), eps0 (noise0), lambda (decay), sigma (max_particles), g (transform),
#              niching: comanwalk.experiments.PAPER_EXPERIMENT_DEFAULTS["{key}"] (the paper
#              does not print them; the reasoning is in experiments.py). niching unset:
#              Algorithm 1 as published.
#   [reward]   c1 = c2 = 1000, c3 = 100 s^2/m^2: eq. (4), "additive" reading (outcome/reward.py).
#   [gait]     parameter box step size [0.005, 0.15] m x sway [0.0, 0.10] m (GaitConfig), 4 steps
#              per trial (Fig. 6); [gait.pattern]: §3 (ZMP preview control), values in
#              gait/pattern.py.
#   [sim]      1/3000 s physics step (README "Timestep"), fall thresholds and step budget from
#              sim/config.py; [sim.ground]: Table 1 (eqs. 2-3); [sim.actuators]: eq. (1) on COMAN's
#              voltage-driven BLDC motors (paper 2.1; README "The drive": 40 V, 50 A), the
#              D term on the measured motor rate, K_p = 162 V/rad (1000 N m/rad at stall),
#              K_d and K_i from python -m comanwalk.tools.bench_servo --drive voltage
#              --no-velocity-ff. speed_measure "walk": V over the walking window.
#              servo = {servo_note}
"""

_SERVO_NOTE = {
    "paper": '"paper": the paper\'s decentralized PID on the motor positions (§3, §5).',
    "compensated": '"compensated": gravity feed-forward and spring pre-deflection, an\n#'
    '              extension of comanwalk (README "The servo"), NOT the paper\'s servo.',
    "link": '"link": a PID on the link positions driving the motors through the springs, an\n#'
    '              extension of comanwalk (README "The servo"), NOT the paper\'s servo.',
}


def experiment_config(key: str) -> Config:
    """The configuration of experiment ``key`` (:data:`EXPERIMENTS`): the paper's ``"0.05"``
    or ``"0.15"``, with ``-compensated`` the same with the compensated servo."""
    speed, _, servo = key.partition("-")
    p = PAPER_EXPERIMENT_DEFAULTS[speed]
    over = {
        "sim": {"actuators": {"servo": servo or "paper"}},
        "run": {"speed_mps": p["desired_speed_mps"], "trials": p["n_trials"]},
        "rlpf": {
            k: p[k] for k in ("n_init", "noise0", "decay", "max_particles", "transform", "niching")
        },
        "gait": {"step_size_bounds_m": p["bounds"][0], "sway_bounds_m": p["bounds"][1]},
    }
    return cfgmod.with_overrides(Config(), over)


def experiment_toml(key: str) -> str:
    """The text of ``experiments/coman_<key>mps.toml``."""
    cfg = experiment_config(key)
    text = _HEADER.format(
        what=_EXPERIMENT_TEXT[key],
        file=EXPERIMENTS[key],
        key=key.partition("-")[0],
        servo_note=_SERVO_NOTE[cfg.sim.actuators.servo],
    )
    return f"{text.rstrip()}\n\n{cfgmod.config_toml(cfg)}"


def write_experiment_files(directory: str | Path = "experiments") -> list[Path]:
    """(Re)write the experiment TOML files."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for key, name in EXPERIMENTS.items():
        path = directory / name
        path.write_text(experiment_toml(key))
        paths.append(path)
    return paths
