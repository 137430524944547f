"""The README's Python example runs as printed (the notebook user's entry points:
``comanwalk.run_trial``, ``load_run``, the figure functions with ``ax=``, ``build_report``,
``RLPF``), and the package's names load lazily."""

from __future__ import annotations

import contextlib
import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _readme_example() -> str:
    text = (REPO / "README.md").read_text()
    block = re.search(
        r"<!-- BEGIN python-api -->\s*```python\n(.*?)```\s*<!-- END python-api -->", text, re.S
    )
    assert block, "README.md has no python-api example"
    return block.group(1)


@pytest.mark.slow
def test_the_readme_example_runs_and_writes_only_what_it_asks(tmp_path, monkeypatch):
    run_dir = REPO / "results" / "reproduction" / "v0.05-seed1"
    before = sorted(p.name for p in run_dir.iterdir())
    code = _readme_example().replace("/tmp/comanwalk-figs-7-8.png", str(tmp_path / "f.png"))
    code = code.replace("/tmp/comanwalk-report", str(tmp_path / "page"))
    monkeypatch.chdir(REPO)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
    printed = out.getvalue().splitlines()
    assert printed[0].split()[0] in ("walk", "creep", "shuffle", "stand", "fall")
    assert printed[1].startswith("120 trials;")
    assert "stable," in printed[2] and "walking" in printed[2]
    line = next(p for p in printed if p.startswith("best θ:"))
    best = eval(line.split(":", 1)[1])  # noqa: S307 - our own print of a tuple
    assert all(abs(v - 0.3) < 0.1 for v in best)  # RLPF found the maximum of the bowl
    assert (tmp_path / "f.png").stat().st_size > 10_000
    assert "['[run]', 'speed_mps = 0.05', 'trials = 40']" in printed  # with_settings, config_toml
    page = (tmp_path / "page" / "report.html").read_text()
    assert printed[-1] == f"wrote {tmp_path / 'page' / 'report.html'}"
    assert page.lstrip().lower().startswith("<!doctype html") and "v0.05-seed1" in page
    assert sorted(p.name for p in run_dir.iterdir()) == before  # nothing written into the run


def test_import_comanwalk_loads_nothing_heavy_and_names_resolve_lazily():
    code = (
        "import sys, comanwalk\n"
        "heavy = [m for m in ('pybullet', 'matplotlib', 'typer', 'pandas') if m in sys.modules]\n"
        "assert heavy == [], heavy\n"
        "from comanwalk import RLPF, Config, ComanwalkError\n"
        "assert 'pybullet' not in sys.modules\n"
        "assert set(comanwalk.__all__) <= set(dir(comanwalk))\n"
        "for name in comanwalk.__all__: getattr(comanwalk, name)\n"
        "print('ok')\n"
    )
    env = {**os.environ, "MPLBACKEND": "Agg"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        import comanwalk

        comanwalk.nonsense  # noqa: B018
