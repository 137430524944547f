"""The conventions every command follows (issue 16), checked on the application itself.

Every registered command is walked through Click's own objects (``typer.main.get_command``):
``--out`` is always a directory (``--out DIR``); a command that writes one file names it
with ``--out-file FILE``; every default is shown one way, Click's ``[default: X]``, the value
of a setting the configuration decides taken from the built-in configuration; no help text
says a default in prose. Then the behaviour behind the flags: ``export --out DIR``,
``pattern --out-file``, and an old script's ``--out FILE`` failing in one line.
"""

from __future__ import annotations

import inspect
import re
import subprocess
import sys

import pytest
import typer
from support import assert_one_line_error, invoke, store_run, trial_row

from comanwalk.cli import app
from comanwalk.cli.common import FILE_SUFFIXES, check_out_dir
from comanwalk.config import Config
from comanwalk.errors import UsageError

#: The commands the conventions were written for (a new command is walked too).
KNOWN_COMMANDS = {
    "simulate",
    "learn",
    "grid",
    "compare",
    "sweep",
    "runs",
    "plot",
    "snapshots",
    "pattern",
    "report",
    "sensitivity",
    "robustness",
    "export",
    "config show",
}

#: The commands that can write one named file, with --out-file FILE.
ONE_FILE_COMMANDS = {"export", "pattern", "snapshots", "runs"}


# Typer vendors Click (typer._click): its objects are told apart by what they have, not by
# the classes of an installed Click.
def _walk(command, prefix: str = ""):
    if hasattr(command, "commands"):  # a group
        for name, sub in command.commands.items():
            yield from _walk(sub, f"{prefix} {name}".strip())
    else:
        yield prefix, command


COMMANDS = dict(_walk(typer.main.get_command(app)))


def _options(name: str):
    return [p for p in COMMANDS[name].params if p.param_type_name == "option"]


def _option(name: str, flag: str):
    (opt,) = [p for p in _options(name) if flag in p.opts]
    return opt


def _record(name: str, option) -> str:
    """The help Click prints for ``option`` (its help text and the bracketed extras)."""
    return option.get_help_record(typer.Context(COMMANDS[name], info_name=name))[1]


def shown_default(name: str, flag: str) -> str | None:
    """What ``[default: X]`` shows for option ``flag`` of command ``name`` (None: nothing)."""
    extras = re.search(r"\[([^\[\]]*)\]$", _record(name, _option(name, flag)))
    if extras is None:
        return None
    for part in extras.group(1).split("; "):
        if part.startswith("default: "):
            return part.removeprefix("default: ")
    return None


def _help_texts():
    """(command, what, text) for every help text written: the command's and each
    parameter's."""
    for name, command in COMMANDS.items():
        yield name, "the command", command.help or ""
        for param in command.params:
            yield name, "/".join(param.opts), getattr(param, "help", None) or ""


def test_every_command_is_walked():
    assert set(COMMANDS) >= KNOWN_COMMANDS
    assert all(_options(name) for name in COMMANDS)  # -h at least


# --------------------------------------------------------------------------------------------
# --out DIR, --out-file FILE
# --------------------------------------------------------------------------------------------


def test_out_is_always_a_directory():
    having = set()
    for name in COMMANDS:
        for opt in _options(name):
            assert not {"-o", "--output", "--output-dir"} & set(opt.opts), (name, opt.opts)
            if "--out" not in opt.opts:
                continue
            having.add(name)
            help_text = opt.help or ""
            assert opt.metavar == "DIR" and not opt.is_flag, (name, opt.metavar)
            assert re.search(r"\bdirectory\b", help_text, re.I), (name, help_text)
            assert not re.search(r"\bfile\b", help_text, re.I), (name, help_text)
    # Every command that writes anything has --out DIR, except runs (a table on stdout, or one
    # --out-file), simulate and config show (they print) and campaign (it writes where its
    # registry declares the committed results to be).
    assert having == set(COMMANDS) - {"runs", "simulate", "config show", "campaign"}


def test_one_file_outputs_are_out_file():
    having = {name for name in COMMANDS if any("--out-file" in o.opts for o in _options(name))}
    assert having == ONE_FILE_COMMANDS
    for name in having:
        opt = _option(name, "--out-file")
        assert opt.metavar == "FILE" and opt.default is None and not opt.required
        assert re.search(r"\bfile\b", opt.help, re.I), (name, opt.help)
        assert shown_default(name, "--out-file") is None  # no default: nothing is shown


# --------------------------------------------------------------------------------------------
# Defaults: [default: X] only
# --------------------------------------------------------------------------------------------


HELP_TEXTS = list(_help_texts())


@pytest.mark.parametrize(
    ("name", "what", "text"), HELP_TEXTS, ids=[f"{n} {w}" for n, w, _ in HELP_TEXTS]
)
def test_no_help_text_says_a_default_in_prose(name, what, text):
    assert not re.search(r"\bdefaults?\b", text, re.I), (name, what, text)


@pytest.mark.parametrize("name", sorted(KNOWN_COMMANDS))
def test_the_printed_help_shows_defaults_only_as_default_brackets(name):
    r = invoke(*name.split(), "-h")
    assert r.exit_code == 0, r.output
    text = " ".join(r.output.split())
    assert "(default" not in text
    # Help is wrapped at spaces, never inside "[default:"; what is left names no default.
    assert not re.search(r"\bdefault\b", re.sub(r"\[default: [^\]]*\]", "", text), re.I), text


def test_every_real_default_is_shown_and_nothing_else():
    """An option with a value for its default shows it; a flag that is off and an option
    whose ``None`` means "not given" show nothing, unless a string says what the default is."""
    for name in COMMANDS:
        for opt in _options(name):
            if opt.hidden or "--help" in opt.opts:
                continue
            shown = shown_default(name, opt.opts[0])
            if isinstance(opt.show_default, str):
                assert shown == f"({opt.show_default})", (name, opt.opts)
            elif opt.is_flag and not opt.secondary_opts:
                assert opt.default is False and shown is None, (name, opt.opts)
            elif opt.default is None or opt.required:
                assert shown is None, (name, opt.opts)
            else:
                assert shown is not None, (name, opt.opts)


def _config(key: str):
    value = Config()
    for part in key.split("."):
        value = getattr(value, part)
    return value


#: Options whose default the configuration decides (their own default is None): each shows
#: the built-in configuration's value.
CONFIG_DEFAULTS = [
    ("simulate", "--steps", "gait.n_steps"),
    ("learn", "--trials", "run.trials"),
    ("learn", "--init", "rlpf.n_init"),
    ("learn", "--batch", "run.batch"),
    ("learn", "--workers", "run.workers"),
    ("learn", "--seed", "run.seed"),
    ("learn", "--backend", "run.backend"),
    ("learn", "--trial-timeout", "run.trial_timeout_s"),
    ("compare", "--trials", "run.trials"),
    ("compare", "--workers", "run.workers"),
    ("sweep", "--trials", "run.trials"),
    ("sweep", "--seed", "run.seed"),
    ("sweep", "--workers", "run.workers"),
    *[
        (name, "--servo", "sim.actuators.servo")
        for name in ("simulate", "learn", "grid", "compare", "sweep", "config show")
    ],
]


@pytest.mark.parametrize(("name", "flag", "key"), CONFIG_DEFAULTS)
def test_a_configuration_default_shows_the_built_in_value(name, flag, key):
    value = _config(key)
    assert _option(name, flag).default is None  # --config (else the built-in one) decides
    expected = f"{value:g}" if isinstance(value, float) else str(value)  # 300.0 s: "300"
    assert shown_default(name, flag) == f"({expected})"


def test_the_other_defaults_come_from_the_code():
    from comanwalk.analysis import export
    from comanwalk.figures import html_report, snapshots
    from comanwalk.runs import compare, sweep

    assert shown_default("learn", "--search") == "(none)" and not _config("gait.extra_parameters")
    assert shown_default("compare", "--seeds") == str(compare.DEFAULT_SEEDS)
    assert shown_default("sweep", "--out") == str(sweep.DEFAULT_OUT)
    assert shown_default("grid", "--speed") == str(_config("run.speed_mps"))
    assert shown_default("grid", "--workers") == str(_config("run.workers"))
    assert shown_default("export", "--rate-hz") == f"({export.DEFAULT_RATE_HZ:g})"
    assert shown_default("export", "--format") == export.FORMATS[0]
    assert shown_default("report", "--frames") == f"({html_report.DEFAULT_FRAMES})"
    assert shown_default("snapshots", "--width-px") == str(snapshots.VIDEO_WIDTH_PX)
    library = inspect.signature(snapshots.snapshots_for_run).parameters
    assert shown_default("snapshots", "--frames") == str(library["frames"].default)
    assert shown_default("snapshots", "--fps") == str(library["fps"].default)
    for name in ("sensitivity", "robustness"):  # they re-simulate with the run's servo
        assert shown_default(name, "--servo") == "(the run's)"
    for name in ("plot", "report", "sensitivity", "robustness"):
        assert shown_default(name, "--out") == "(the run directory)"
    assert shown_default("pattern", "--out") == "(the current directory)"


# --------------------------------------------------------------------------------------------
# What the flags do
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A run of two stored walking rows (a plan is rebuilt from a row, nothing simulated)."""
    return store_run(
        tmp_path_factory.mktemp("conventions") / "run",
        Config(),
        [
            trial_row(1, step_size_m=0.06, lateral_sway_m=0.06),
            trial_row(2, step_size_m=0.10, lateral_sway_m=0.06),
        ],
    )


def test_export_out_dir_writes_trial_n_csv_there(run_dir, tmp_path):
    out = tmp_path / "robot"
    r = invoke("export", run_dir, "--trial", 2, "--out", out)
    assert r.exit_code == 0, r.output
    csv = out / "trial2.csv"
    assert r.stdout.split() == [str(csv), str(csv) + ".json"]
    assert sorted(p.name for p in out.iterdir()) == ["trial2.csv", "trial2.csv.json"]
    assert csv.read_text().startswith("time_s,")


@pytest.mark.parametrize("name", ["x.csv", "x.parquet", "sub/x.CSV"])
def test_export_out_naming_a_file_is_one_line_and_writes_nothing(run_dir, tmp_path, name):
    r = invoke("export", run_dir, "--trial", 2, "--out", tmp_path / name)
    assert_one_line_error(r, "--out", "is a directory", f"use --out-file {tmp_path / name}")
    assert list(tmp_path.iterdir()) == []  # no directory called x.csv either


def test_pattern_out_file_writes_an_svg(tmp_path):
    out = tmp_path / "f.svg"
    r = invoke("pattern", "--speed", 0.05, "--step-size", 0.1, "--sway", 0.06, "--out-file", out)
    assert r.exit_code == 0, r.output
    assert r.stdout.strip() == str(out) and list(tmp_path.iterdir()) == [out]
    text = out.read_text()
    assert text.startswith("<?xml") and "<svg" in text


def test_an_existing_directory_is_a_directory_whatever_its_name(tmp_path):
    figures = tmp_path / "figs.png"
    figures.mkdir()
    r = invoke("pattern", "--speed", 0.05, "--step-size", 0.1, "--sway", 0.06, "--out", figures)
    assert r.exit_code == 0, r.output
    assert [p.name for p in figures.iterdir()] == ["pattern.png"]


def test_check_out_dir(tmp_path):
    check_out_dir(None)
    check_out_dir(tmp_path)
    check_out_dir(tmp_path / "v0.05-seed0")  # a run's name with a dot is no file suffix
    check_out_dir(tmp_path / "new", None)
    for suffix in sorted(FILE_SUFFIXES):
        with pytest.raises(UsageError, match=f"use --out-file .*x{re.escape(suffix)}$"):
            check_out_dir(tmp_path / f"x{suffix}")
    (tmp_path / "notes").write_text("keep")
    with pytest.raises(UsageError, match="is a file, but --out is a directory"):
        check_out_dir(tmp_path / "notes")
    with pytest.raises(UsageError, match="not both"):
        check_out_dir(tmp_path, tmp_path / "a.csv")
    assert (tmp_path / "notes").read_text() == "keep"


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["runs", "--out", "list.csv"], ["No such option: --out", "--out-file"]),
        (
            [
                "pattern",
                "--speed",
                "0.05",
                "--step-size",
                "0.1",
                "--sway",
                "0.06",
                "--out",
                "p.png",
            ],
            ["use --out-file p.png"],
        ),
    ],
)
def test_an_old_scripts_out_file_fails_in_one_line(tmp_path, args, words):
    """As a user runs it (the console script's error handler): one stderr line, exit 2."""
    res = subprocess.run(
        [sys.executable, "-m", "comanwalk", *args], capture_output=True, text=True, cwd=tmp_path
    )
    assert_one_line_error(res, *words)
    assert list(tmp_path.iterdir()) == []


def test_every_command_line_of_the_help_is_a_whole_sentence():
    """``comanwalk -h`` lists each command with its own short help, never a first sentence
    cut inside "(Fig. 6)"."""
    import importlib

    appmod = importlib.import_module("comanwalk.cli.app")  # the module, not the Typer app
    r = invoke("--help")
    assert r.exit_code == 0
    listed = {c.name for c in appmod.app.registered_commands}
    assert listed == set(appmod.SHORT_HELP)
    for name, text in appmod.SHORT_HELP.items():
        assert text.endswith(".") and text.count("(") == text.count(")"), name
    flat = " ".join(r.stdout.split())
    for text in appmod.SHORT_HELP.values():
        assert text in flat
    assert "(Fig. " not in flat.replace("(Fig. 6)", "").replace("(Fig. 4)", "")


def test_choice_options_show_their_choices():
    """``--servo`` and ``--backend`` show what they accept, not a type name."""
    flat = " ".join(invoke("learn", "--help").stdout.split())
    assert "--servo paper|compensated|link" in flat and "--backend loky|dask" in flat
    assert "--servo <str>" not in flat and "--backend <str>" not in flat


# --------------------------------------------------------------------------------------------
# Usage lines
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_usage_lines_name_arguments_as_posix_does(name):
    """A required argument bare (``RUN_DIR``), an optional one in brackets (``[DIR]``); never
    in braces, which in a usage line mean a choice of values."""
    result = invoke(*name.split(), "-h")
    assert result.exit_code == 0, result.output
    usage = next(ln for ln in result.output.splitlines() if ln.startswith("Usage:"))
    assert "{" not in usage and "}" not in usage, usage
    for p in COMMANDS[name].params:
        if p.param_type_name != "argument":
            continue
        shown = p.metavar or p.name.upper()
        assert (shown if p.required else f"[{shown}]") in usage.split(), (usage, shown)
