"""The paper's experiments: the committed experiment files write out every setting and
match :func:`comanwalk.experiments.experiment_toml`; the RLPF settings chosen for them
construct and run (their noise schedule ends at a tenth of ε₀, as argued in
:mod:`comanwalk.experiments`)."""

import tomllib
from pathlib import Path

import numpy as np
import pytest

from comanwalk import config as cfgmod
from comanwalk.experiments import EXPERIMENTS, PAPER_EXPERIMENT_DEFAULTS, experiment_toml
from comanwalk.search.rlpf import RLPF

REPO = Path(__file__).resolve().parent.parent


def sphere(th: np.ndarray) -> np.ndarray:
    """A smooth reward over the paper's box, maximal inside it."""
    return -(((th - np.array([0.05, 0.05])) / np.array([0.1, 0.1])) ** 2).sum(axis=1)


def drive(opt: RLPF, f, n_total: int, batch: int = 1) -> None:
    """Ask/tell until n_total trials."""
    while opt.n_asked < n_total:
        th = opt.ask(min(batch, n_total - opt.n_asked))
        opt.tell(th, f(th))


@pytest.mark.parametrize("key", list(EXPERIMENTS))
def test_experiment_files_write_out_every_setting(key):
    path = REPO / "experiments" / EXPERIMENTS[key]
    text = path.read_text()
    assert text == experiment_toml(key), (
        f"{path} is out of date; regenerate with "
        "python -c \"import comanwalk.experiments as m; m.write_experiment_files('experiments')\""
    )
    cfg = cfgmod.load(path)
    speed, _, servo = key.partition("-")
    assert cfg.sim.actuators.servo == (servo or "paper")  # the paper's servo unless marked
    p = PAPER_EXPERIMENT_DEFAULTS[speed]
    assert cfg.run.speed_mps == p["desired_speed_mps"] and cfg.run.trials == p["n_trials"]
    assert (cfg.run.seed, cfg.run.batch, cfg.run.workers, cfg.run.backend) == (0, 2, 2, "loky")
    for k in ("n_init", "noise0", "decay", "max_particles", "transform", "niching"):
        assert getattr(cfg.rlpf, k) == p[k], k
    assert [list(b) for b in cfg.gait.bounds] == p["bounds"]

    # Every field of every layer is in the file (None-valued ones as a comment).
    data = tomllib.loads(text)

    def keys(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from keys(v, f"{prefix}{k}.")
            elif v is not None:
                yield f"{prefix}{k}"

    assert set(keys(cfgmod.to_dict(cfgmod.Config()))) == set(keys(data))


def test_flags_override_the_experiment_file():
    path = REPO / "experiments" / EXPERIMENTS["0.15"]
    base = cfgmod.load(path)
    cfg = cfgmod.with_overrides(base, {"run": {"seed": 9, "trials": 100}, "rlpf": {"n_init": 30}})
    assert (cfg.run.seed, cfg.run.trials, cfg.rlpf.n_init, cfg.run.speed_mps) == (9, 100, 30, 0.15)


def test_paper_defaults_construct_and_run():
    assert set(PAPER_EXPERIMENT_DEFAULTS) == {"0.05", "0.15"}
    for cfg in PAPER_EXPERIMENT_DEFAULTS.values():
        args = {k: v for k, v in cfg.items() if k != "desired_speed_mps"}
        opt = RLPF(seed=0, **args)
        drive(opt, sphere, 2 * cfg["n_init"], batch=2)
        assert opt.noise_at(cfg["n_trials"]) == pytest.approx(0.1 * cfg["noise0"], rel=0.1)
