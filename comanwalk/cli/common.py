"""What every command shares: the one error handler and the result printers.

:func:`guard` is applied to every command when it is registered (:mod:`comanwalk.cli.app`):
a :class:`~comanwalk.errors.ComanwalkError` (or an unreadable or unwritable file) becomes one
line ``comanwalk: error: <message>`` on stderr and exit code 2, with the configuration keys
the library names (``learn.trials``) shown as the command's flags (``--trials``). Any other
exception is a defect and keeps its traceback.
"""

from __future__ import annotations

import functools
import json
import math
import re
from collections.abc import Callable, Mapping

import typer

from comanwalk.errors import ComanwalkError, UsageError

__all__ = ["UsageError", "fail", "guard", "json_line", "print_result", "say_flags"]

#: Errors a command reports as one line: comanwalk's own and the operating system's (a file
#: that is not there, a directory that cannot be written).
USER_ERRORS: tuple[type[BaseException], ...] = (ComanwalkError, OSError)


def fail(message: str, code: int = 2):
    """Print ``comanwalk: error: <message>`` (one line) on stderr and exit with ``code``."""
    typer.echo(f"comanwalk: error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(code)


def say_flags(message: str, flags: Mapping[str, str]) -> str:
    """``message`` with each configuration key of ``flags`` (``"learn.trials"``) replaced by
    its command-line flag (``"--trials"``); keys are matched whole, longest first."""
    for key in sorted(flags, key=len, reverse=True):
        message = re.sub(rf"(?<![\w.-]){re.escape(key)}(?![\w])", flags[key], message)
    return message


def guard(fn: Callable, flags: Mapping[str, str] | None = None) -> Callable:
    """``fn`` with comanwalk's errors turned into one stderr line and exit code 2.

    ``flags`` maps the configuration keys the library names in its messages to this
    command's flags, so a user reads the flag they typed."""
    flags = dict(flags or {})

    @functools.wraps(fn)
    def command(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except USER_ERRORS as exc:
            message = str(exc) if not isinstance(exc, OSError) else _os_message(exc)
            fail(say_flags(message, flags))

    return command


def _os_message(exc: OSError) -> str:
    if exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    return str(exc)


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
