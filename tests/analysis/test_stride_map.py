"""comanwalk stride and learn --steps: what they refuse, and the walk length they set.
(The stride map's numbers: tests/analysis/test_floquet.py for the machinery,
tests/sim/test_stride.py for the simulated state, tests/tools/test_steady.py for the
committed analyses.)"""

import json

import pytest
from support import TINY_RUN_TOML, assert_one_line_error, invoke

from comanwalk import config as cfgmod

RUN = "results/reproduction/v0.05-seed1"


@pytest.mark.parametrize(
    "args, words",
    [
        (["--trial", "abc"], ["--trial", "79,97"]),
        (["--trial", "999"], ["no trial 999"]),
        (["--trial", "79", "--section", "apex"], ["--section", "mid-stance"]),
        (["--trial", "79", "--steps", "2"], ["--steps"]),
        (["--trial", "79", "--eps", "0"], ["--eps"]),
        (["--top", "0"], ["--top"]),
    ],
)
def test_bad_requests_are_one_line_errors(args, words, tmp_path):
    res = invoke("stride", RUN, "--out", tmp_path / "s", *args)
    assert_one_line_error(res, *words)
    assert not (tmp_path / "s").exists() or not any((tmp_path / "s").iterdir())


def test_a_longer_walk_scales_the_step_budget_and_nothing_else():
    cfg = cfgmod.Config()
    long = cfgmod.with_walk_length(cfg, 16)
    assert long.gait.n_steps == 16 and long.sim.max_steps == 4 * cfg.sim.max_steps
    assert cfgmod.with_walk_length(long, 16) == long
    assert cfgmod.with_walk_length(cfg, 2).sim.max_steps == cfg.sim.max_steps
    a, b = cfgmod.to_dict(cfg), cfgmod.to_dict(long)
    changed = {(s, k) for s in a for k in a[s] if a[s][k] != b[s][k]}
    assert changed == {("gait", "n_steps"), ("sim", "max_steps")}


def test_learn_steps_searches_on_longer_walks(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_RUN_TOML)
    out = tmp_path / "run"
    res = invoke("learn", "--config", path, "--steps", "2", "--trials", "2", "--init", "2",
                 "--out", out, "--quiet", "--no-figures")  # fmt: skip
    assert res.exit_code == 0, res.stderr
    stored = json.loads((out / "run.json").read_text())["config"]
    assert stored["gait"]["n_steps"] == 2
    assert stored["sim"]["max_steps"] == 2 * cfgmod.Config().sim.max_steps
    assert_one_line_error(invoke("learn", "--speed", "0.05", "--steps", "0"), "--steps")
