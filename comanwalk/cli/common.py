"""What every command shares: the one error handler and the result printers.

:func:`guard` is applied to every command when it is registered (:mod:`comanwalk.cli.app`):
a :class:`~comanwalk.errors.ComanwalkError` (or an unreadable or unwritable file) becomes one
line ``comanwalk: error: <message>`` on stderr and exit code 2, with the configuration keys
the library names (``learn.trials``) shown as the command's flags (``--trials``). Any other
exception is a defect and keeps its traceback.

The conventions every command follows, and the helpers that keep them:

* ``--out DIR`` is always a directory (:func:`out_dir_option`); an option naming one file
  says so, ``--out-file FILE`` (:func:`out_file_option`); :func:`check_out_dir` refuses an
  ``--out`` that names a file, pointing to ``--out-file``.
* Every default is shown one way, Click's ``[default: X]``: a real default by Click, a
  default that comes from the configuration (the option's own default is ``None``) as
  ``show_default=`` the built-in configuration's value (:func:`config_default`); help texts
  say no default in prose.
"""

from __future__ import annotations

import functools
import json
import math
import re
from collections.abc import Callable, Mapping
from pathlib import Path

import typer

from comanwalk.errors import ComanwalkError, SettingError, UsageError
from comanwalk.physics.actuators import SERVO_HELP, SERVOS

__all__ = [
    "FILE_SUFFIXES",
    "SERVO_HELP",
    "SET_HELP",
    "UsageError",
    "check_out_dir",
    "config_default",
    "fail",
    "from_command_line",
    "guard",
    "json_line",
    "out_dir_option",
    "out_file_option",
    "print_result",
    "say_flags",
    "servo_option",
    "settings_option",
]

#: Help of ``--set``, the one way to change any setting from the command line.
SET_HELP = (
    "Change one setting of the configuration: section.key=value, the value in TOML "
    "(0.05, true, [0.0, 0.08], or a bare word), e.g. --set sim.actuators.servo=compensated; "
    "repeatable. `comanwalk config show` prints every key."
)


def settings_option():
    """The ``--set`` option (a list of ``section.key=value``;
    :func:`comanwalk.config.with_settings` applies them)."""
    return typer.Option(None, "--set", metavar="SECTION.KEY=VALUE", help=SET_HELP)


#: Help of ``--servo``: the library's, without its default in prose (the option shows it as
#: ``[default: ...]``, which for a command that reads a run is the run's servo).


def servo_option(default: str | None = None):
    """The ``--servo`` option; ``default`` is what it shows as its default (the built-in
    configuration's servo unless given, e.g. ``"the run's"``)."""
    return typer.Option(
        None,
        "--servo",
        metavar="|".join(SERVOS),
        help=SERVO_HELP,
        show_default=config_default("sim.actuators.servo") if default is None else default,
    )


def config_default(key: str) -> str:
    """The built-in configuration's value of ``key`` (``"run.trials"`` → ``"120"``), as an
    option's ``show_default``: the default of an option whose own default is ``None`` because
    the configuration (``--config``, else the built-in one) decides."""
    from comanwalk.config import Config

    value = Config()
    for part in key.split("."):
        value = getattr(value, part)
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (tuple, list)):
        return ",".join(map(str, value)) or "none"
    return str(value)


#: The suffixes of the files comanwalk reads or writes: an ``--out`` ending in one (and not
#: an existing directory) is a file name given where a directory is asked for.
FILE_SUFFIXES = frozenset(
    {".csv", ".parquet", ".pq", ".json", ".png", ".svg", ".pdf", ".gif", ".mp4", ".html", ".toml"}
)


def _plain_path(value):
    """A path a table can show on one line: no newline or other control character (refused
    with a usage error: a run directory so named would break every one-row-per-run list)."""
    if value is not None and any(ord(c) < 32 or ord(c) == 127 for c in str(value)):
        raise typer.BadParameter(f"{str(value)!r} holds a newline or control character")
    return value


def out_dir_option(help: str, show_default: str | bool = False, default=None):
    """An ``--out DIR`` option (``help`` must say it is a directory)."""
    return typer.Option(
        default, "--out", metavar="DIR", help=help, show_default=show_default,
        callback=_plain_path,
    )  # fmt: skip


def out_file_option(help: str):
    """An ``--out-file FILE`` option: the one file a command writes instead of its files in a
    directory (no default)."""
    return typer.Option(None, "--out-file", metavar="FILE", help=help)


def check_out_dir(out: Path | None, out_file: Path | None = None) -> None:
    """``--out`` names a directory and ``--out-file`` a file, and not both are given.

    Raises:
        UsageError: both given; ``--out`` is an existing file, or names a file (a
            :data:`FILE_SUFFIXES` suffix, e.g. ``x.csv``, and no such directory): the message
            says to give ``--out-file`` (an old script's ``--out FILE`` fails clearly
            instead of making a directory called ``x.csv``).
    """
    if out is not None and out_file is not None:
        raise UsageError("give --out DIR or --out-file FILE, not both")
    if out is None or out.is_dir():
        return
    if out.exists() or out.suffix.lower() in FILE_SUFFIXES:
        what = "is a file" if out.exists() else "names a file"
        raise UsageError(
            f"--out {out} {what}, but --out is a directory: to write one file, use --out-file {out}"
        )


def from_command_line(ctx: typer.Context, name: str) -> bool:
    """Whether the parameter ``name`` (the function's argument) was given on the command
    line, not taken from its default."""
    source = ctx.get_parameter_source(name)
    return source is not None and source.name not in ("DEFAULT", "DEFAULT_MAP")


#: Errors a command reports as one line: comanwalk's own and the operating system's (a file
#: that is not there, a directory that cannot be written).
USER_ERRORS: tuple[type[BaseException], ...] = (ComanwalkError, OSError)


def fail(message: str, code: int = 2):
    """Print ``comanwalk: error: <message>`` (one line) on stderr and exit with ``code``."""
    typer.echo(f"comanwalk: error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(code)


def say_flags(message: str, flags: Mapping[str, str]) -> str:
    """``message`` with each configuration key of ``flags`` (``"learn.trials"``) replaced by
    its command-line flag (``"--trials"``); keys are matched whole, longest first. What the
    message quotes (``'…'``, a value the user typed, as ``repr`` writes it) is left as it is:
    ``--filter 'filter>1'`` is not to become ``'--filter>1'``."""
    # odd indices: the quoted spans (a quote after "=" belongs to a key: criterion='stable')
    parts = re.split(r"(?<![=\w])('[^']*')", message)
    for key in sorted(flags, key=len, reverse=True):
        pattern = rf"(?<![\w.-]){re.escape(key)}(?![\w])"
        parts = [p if i % 2 else re.sub(pattern, flags[key], p) for i, p in enumerate(parts)]
    return "".join(parts)


def _set_keys(kwargs: Mapping) -> set[str]:
    """The configuration keys a command's ``--set`` pairs name (its list of ``k=v`` texts)."""
    keys = set()
    for value in kwargs.values():
        if isinstance(value, list | tuple) and value and all(isinstance(v, str) for v in value):
            keys.update(v.partition("=")[0].strip() for v in value if "=" in v)
    return keys


def guard(fn: Callable, flags: Mapping[str, str] | None = None) -> Callable:
    """``fn`` with comanwalk's errors turned into one stderr line and exit code 2.

    ``flags`` maps the configuration keys the library names in its messages to this
    command's flags, so a user reads the flag they typed."""
    flags = dict(flags or {})

    @functools.wraps(fn)
    def command(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except BrokenPipeError:
            raise  # the reader went away (``| head``): Click ends quietly, not an error line
        except USER_ERRORS as exc:
            message = str(exc) if not isinstance(exc, OSError) else _os_message(exc)
            # A key the user set with --set is named as they typed it, not as a flag.
            typed = _set_keys(kwargs)
            shown = {k: v for k, v in flags.items() if k not in typed}
            fail(message if isinstance(exc, SettingError) else say_flags(message, shown))

    return command


def _os_message(exc: OSError) -> str:
    if exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    return str(exc)


def error_text(exc: BaseException) -> str:
    """An error as one line: an OS error as ``PATH: what went wrong`` (not Python's
    ``[Errno 20] …``), anything else as its message."""
    text = _os_message(exc) if isinstance(exc, OSError) else str(exc)
    return " ".join(text.split())


def json_line(record: Mapping) -> str:
    """``record`` as one JSON line; non-finite floats become ``null``."""

    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if hasattr(v, "item"):
            return clean(v.item())
        return v

    return json.dumps({k: clean(v) for k, v in record.items()}, sort_keys=False)


def print_result(record: Mapping, as_json: bool) -> None:
    """A trial record as aligned ``key: value`` lines, or one JSON line."""
    if as_json:
        typer.echo(json_line(record))
        return
    for key, value in record.items():
        if isinstance(value, float):
            value = f"{value:.6g}"
        typer.echo(f"{key:>22}: {value}")
