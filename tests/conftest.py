"""Fixtures shared by the whole suite. Plain helpers (the shortened trial, synthetic run
directories, the in-process CLI) are in ``support.py`` (``from support import ...``); the
fixtures here wrap those that a test takes as an argument."""

from __future__ import annotations

from pathlib import Path

import pytest
from support import SHORT_TRIAL, TINY_RUN_TOML, invoke

from comanwalk import config as cfgmod

#: The edit–test loop's subset (``make check``, ``pytest -m check``): the tests of the pure
#: layers and the repository-wide static checks, without the ``slow`` ones. Under 90 s on
#: this machine; ``make test`` still runs everything.
CHECK_PATHS = (
    "search/",
    "robot/",
    "physics/",
    "gait/",
    "outcome/",
    "tools/test_bench.py",
    "test_config.py",
    "test_experiments.py",
    "test_layering.py",
    "test_references.py",
)
_TESTS = Path(__file__).resolve().parent


def pytest_collection_modifyitems(config, items):
    """Mark the tests of :data:`CHECK_PATHS` that are not ``slow`` with ``check``."""
    for item in items:
        rel = Path(str(item.path)).resolve().relative_to(_TESTS).as_posix()
        if rel.startswith(CHECK_PATHS) and item.get_closest_marker("slow") is None:
            item.add_marker(pytest.mark.check)


@pytest.fixture
def short_config() -> cfgmod.Config:
    """The default configuration with the shortened trial (1 step, 0.5 ms physics step)."""
    return cfgmod.from_dict(SHORT_TRIAL)


@pytest.fixture
def tiny_run_toml(tmp_path: Path) -> Path:
    """A configuration file of a 4-trial run of shortened trials at 0.05 m/s."""
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_RUN_TOML)
    return path


@pytest.fixture
def cli():
    """``cli("learn", "--speed", 0.05, ...)``: the ``comanwalk`` application run in-process;
    returns Click's result (``exit_code``, ``stdout``, ``stderr``)."""
    return invoke
