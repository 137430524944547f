"""Checks a run makes before it writes anything: settings, stored configuration, scheduler.

The layer configurations check their own fields (:class:`comanwalk.config.RunConfig`,
:class:`comanwalk.search.rlpf.RLPFConfig`: a bad value raises
:class:`~comanwalk.errors.ConfigError` naming its key); what is left here are the checks that
tie fields together and the ones that look at the world (a run directory, a scheduler).
Messages name configuration keys (``run.trials``); the command line shows its flags instead.
"""

from __future__ import annotations

import json
import socket
from urllib.parse import urlparse

from comanwalk import config as cfgmod
from comanwalk.config import Config
from comanwalk.errors import ConfigError, UsageError

__all__ = ["SCHEDULER_TIMEOUT_S", "check_config", "check_scheduler", "config_difference"]

#: Connect timeout for a Dask scheduler [s].
SCHEDULER_TIMEOUT_S = 5.0


def check_config(cfg: Config, initial: str = "the initial uniform trials") -> None:
    """Raise :class:`~comanwalk.errors.ConfigError` for settings that cannot run together:
    a budget below the initial uniform trials, a first generation larger than them, the
    dask backend without a scheduler. ``initial`` says what the initial trials are in the
    message (``compare`` names every method that draws them)."""
    run, n_init = cfg.run, cfg.rlpf.n_init
    if run.trials < n_init:
        raise ConfigError(f"run.trials ({run.trials}) must be >= rlpf.n_init ({n_init}), {initial}")
    if run.batch > n_init:
        raise ConfigError(
            f"run.batch ({run.batch}) must not exceed rlpf.n_init ({n_init}): the first "
            "generation is drawn uniformly"
        )
    if run.backend == "dask" and not run.scheduler:
        raise ConfigError("run.backend dask needs run.scheduler ADDRESS (e.g. tcp://host:8786)")


def config_difference(stored: dict | Config, cfg: Config, ignore=cfgmod.EXECUTION):
    """The first setting in which ``cfg`` differs from a stored configuration, beyond
    ``ignore``: ``(key, stored value, value now)`` as JSON text, or ``None``.

    The stored configuration is first read into the current schema, so a setting added to
    comanwalk after the run was stored takes its default (which keeps the old behaviour).

    Raises:
        ConfigError: the stored configuration cannot be read (an unknown setting).
    """
    then, now = cfgmod.comparable(stored, ignore), cfgmod.comparable(cfg, ignore)
    diff = cfgmod.first_difference(then, now)
    if not diff:
        return None
    return diff, json.dumps(cfgmod.lookup(then, diff)), json.dumps(cfgmod.lookup(now, diff))


def check_scheduler(address: str) -> None:
    """Fail fast (:class:`~comanwalk.errors.UsageError`) on a ``run.scheduler`` address that
    is not one, or a tcp:// address with nothing listening."""
    u = urlparse(address if "://" in address else f"tcp://{address}")
    if u.scheme not in ("tcp", "tls", "ws", "wss", "inproc", "ucx"):
        raise UsageError(f"run.scheduler {address!r} is not a scheduler address (tcp://HOST:PORT)")
    if u.scheme != "tcp":
        return
    try:
        port = u.port
    except ValueError:  # urllib's own: a port that is not a number
        port = None
    if not u.hostname or port is None:
        raise UsageError(f"run.scheduler {address!r} must be tcp://HOST:PORT")
    try:
        with socket.create_connection((u.hostname, port), timeout=SCHEDULER_TIMEOUT_S):
            pass
    except OSError as exc:
        raise UsageError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
