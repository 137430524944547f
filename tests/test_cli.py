"""The command line as a user runs it: usage errors are one line on stderr with exit 2."""

import subprocess
import sys

import pytest

CASES = [
    ["simulate", "--speed", "0.05", "--step-size", "0.3", "--sway", "0.05"],
    ["simulate", "--speed", "0.05", "--sway", "0.05"],
    ["learn", "--speed", "-1"],
    ["learn", "--speed", "0.05", "--backend", "spark"],
    ["plot", "/nonexistent/run"],
]


@pytest.mark.parametrize("args", CASES, ids=[" ".join(a[:2]) + str(i) for i, a in enumerate(CASES)])
def test_usage_error_is_one_line_and_exit_2(args, tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "comanwalk", *args], capture_output=True, text=True, cwd=tmp_path
    )
    assert res.returncode == 2, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("comanwalk: error: ")
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_simulate_json_is_the_last_stdout_line():
    import json

    res = subprocess.run(
        [sys.executable, "-m", "comanwalk", "simulate", "--stand", "0.2", "--json"],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0
    rec = json.loads(res.stdout.strip().splitlines()[-1])
    assert rec["status"] == "ok" and rec["fell"] is False
    assert res.stderr.strip() == ""
