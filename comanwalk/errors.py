"""The errors comanwalk raises on purpose, under one base.

A :class:`ComanwalkError` is a failure the user can act on: its message is one line that
names what to change (a configuration key such as ``learn.trials``, a run directory, a trial
number). The command line prints it as ``comanwalk: error: <message>`` and exits with code 2
(:mod:`comanwalk.cli`); a Python caller catches ``ComanwalkError`` or one of the classes
below. Anything else that escapes is a defect of comanwalk and keeps its traceback.

The classes that were ``ValueError`` (or ``RuntimeError``, ``ImportError``) before they had a
common base still are, so code that caught those keeps working.
"""

from __future__ import annotations


class ComanwalkError(Exception):
    """Base of every error comanwalk raises on purpose (the message is one line)."""


class UsageError(ComanwalkError, ValueError):
    """A request that cannot be carried out as asked: a bad value, options that conflict,
    a trial or run that is not there. The message says what to change."""


class ConfigError(ComanwalkError, ValueError):
    """A configuration file or value that cannot be used (the message names the key)."""


class SettingError(ConfigError):
    """A ``section.key=value`` setting (``--set``) naming no key of the configuration; its
    message names keys as the user types them after ``--set``, not as flags."""


class StoreError(ComanwalkError, RuntimeError):
    """A run directory that cannot be used (missing, corrupt, locked, another schema)."""


class BusyError(StoreError):
    """The run directory is being written by another comanwalk process (its lock is held):
    nothing of this process was stored there, and a ``--resume`` now would be refused too."""


class FarmError(ComanwalkError, RuntimeError):
    """The farm itself cannot run (no backend, no workers); never raised for a bad trial."""


class MissingLibraryError(ComanwalkError, ImportError):
    """A baseline optimizer whose optional library is not installed (the message says
    which)."""


class NoDisplay(ComanwalkError, ValueError):
    """PyBullet's GUI cannot be opened here (the message says why and what to do)."""


class PatternError(ComanwalkError, ValueError):
    """A walking pattern (or its configuration) that cannot be built; the message names the
    offending parameter."""


class GaitInfeasible(ComanwalkError, ValueError):
    """The gait cannot be built (the reason is the message). A trial whose plan raises it is
    stored with status ``infeasible``: the robot was never simulated."""


class CapiUnavailable(ComanwalkError, RuntimeError):
    """PyBullet's C API cannot be used on this build (the reason is the message); the
    simulator falls back to its reference step loop."""
