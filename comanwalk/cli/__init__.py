"""The command line: the only package that imports Typer.

One module per family of commands (:mod:`.simulate`, :mod:`.runs`, :mod:`.figures`,
:mod:`.analysis`, :mod:`.export`), each exporting ``COMMANDS`` (name → guarded command
function), assembled in :mod:`.app`. Library errors (:mod:`comanwalk.errors`) reach the user
as one stderr line and exit code 2 (:func:`.common.guard`).
"""

from comanwalk.cli.app import app, main

__all__ = ["app", "main"]
