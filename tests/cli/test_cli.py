"""The command line as a user runs it: usage errors are one line on stderr with exit 2."""

import subprocess
import sys

import pytest
from support import assert_one_line_error

CASES = [
    ["simulate", "--speed", "0.05", "--step-size", "0.3", "--sway", "0.05"],
    ["simulate", "--speed", "0.05", "--sway", "0.05"],
    ["learn", "--speed", "-1"],
    ["learn", "--speed", "0.05", "--backend", "spark"],
    ["plot", "/nonexistent/run"],
    ["simulate", "--stand", "1", "--servo", "nosuch"],
    ["learn", "--speed", "0.05", "--servo", "nosuch"],
    ["grid", "--out", "g", "--servo", "nosuch"],
    ["sweep", "--speeds", "0.05", "--out", "s", "--servo", "nosuch"],
    ["compare", "--speed", "0.05", "--out", "c", "--servo", "nosuch"],
]


@pytest.mark.parametrize("args", CASES, ids=[" ".join(a[:2]) + str(i) for i, a in enumerate(CASES)])
def test_usage_error_is_one_line_and_exit_2(args, tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "comanwalk", *args], capture_output=True, text=True, cwd=tmp_path
    )
    assert_one_line_error(res)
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


def test_simulate_servo_flag_and_json_fields():
    """--servo picks the servo; the JSON carries the outcome and the new measures."""
    import json

    out = {}
    for servo in ("paper", "compensated"):
        res = subprocess.run(
            [
                sys.executable,
                "-m",
                "comanwalk",
                "simulate",
                "--stand",
                "0.5",
                "--json",
                "--servo",
                servo,
            ],
            capture_output=True,
            text=True,
        )
        assert res.returncode == 0, res.stderr
        out[servo] = json.loads(res.stdout.strip().splitlines()[-1])
    for rec in out.values():
        assert rec["outcome"] == "stand" and "energy_walk_j" in rec
        assert "swing_contact_fraction" in rec
    # The springs sag with the paper servo and are pre-deflected with the compensated one.
    assert out["paper"]["max_trunk_tilt_rad"] > 10 * out["compensated"]["max_trunk_tilt_rad"]


@pytest.mark.parametrize("command", ["simulate", "snapshots", "pattern", "grid", "learn"])
def test_help_shows_the_units_in_brackets(command):
    """Help texts are printed as written: "[m/s]" is not taken for markup and dropped."""
    from support import invoke

    r = invoke(command, "-h")
    assert r.exit_code == 0, r.output
    assert "[m/s]" in r.output or "m/s" in r.output and "V_d ." not in r.output
    if command in ("simulate", "snapshots", "pattern", "grid"):
        assert "Desired speed V_d [m/s]" in " ".join(r.output.split())


def test_version_and_short_help():
    from support import invoke

    from comanwalk import __version__

    r = invoke("--version")
    assert r.exit_code == 0 and r.output.strip() == f"comanwalk {__version__}"
    assert invoke("-h").output == invoke("--help").output


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (["learn", "--speed", "abc"], "--speed: 'abc' is not a number"),
        (["learn", "--speed", "0.05", "--trials=x"], "--trials: 'x' is not a whole number"),
    ],
)
def test_a_value_that_is_not_a_number_is_named_in_plain_words(args, line, tmp_path):
    """Not Typer's conversion message ("Input should be a valid number, unable to parse
    string as a number"), which names neither the value nor what is wrong with it."""
    res = subprocess.run(
        [sys.executable, "-m", "comanwalk", *args], capture_output=True, text=True, cwd=tmp_path
    )
    assert assert_one_line_error(res) == f"comanwalk: error: {line}"
    assert "Input should be" not in res.stderr and list(tmp_path.iterdir()) == []


def test_a_closed_output_pipe_ends_quietly():
    """``comanwalk runs | head``: the reader has gone when the table is written; the command
    stops without an error line (it printed "comanwalk: error: [Errno 32] Broken pipe")."""
    import subprocess
    import sys

    from comanwalk.robot.model import PROJECT_DIR

    proc = subprocess.Popen(
        [sys.executable, "-m", "comanwalk", "runs", "results"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=PROJECT_DIR,
    )  # fmt: skip
    proc.stdout.close()  # gone before the listing (which reads every run first) is written
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 1
    assert err == ""
