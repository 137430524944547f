"""Interrupts of a running job: SIGTERM taken as Ctrl-C, and their exit codes.

A run stores every finished generation at once (:mod:`comanwalk.runs.store`), so an
interrupt loses at most the generation in flight; the command line says how to go on
(:mod:`comanwalk.cli.runs`).
"""

from __future__ import annotations

__all__ = ["Terminated", "install_sigterm_handler", "interrupt_code", "interrupt_word"]


class Terminated(KeyboardInterrupt):
    """A SIGTERM, raised in the main thread by the console script's handler
    (:func:`install_sigterm_handler`) so that it takes every path an interrupt takes: the farm
    kills its workers, the store keeps the finished generations, one line says how to go on.
    Exit code 143 (128 + SIGTERM) instead of an interrupt's 130."""


def install_sigterm_handler() -> None:
    """Turn SIGTERM into :class:`Terminated` in this (main) process."""
    import signal

    def handler(signum, frame):
        raise Terminated()

    signal.signal(signal.SIGTERM, handler)


def interrupt_code(exc: BaseException) -> int:
    """Exit code of an interrupt: 143 for a SIGTERM, 130 for Ctrl-C."""
    return 143 if isinstance(exc, Terminated) else 130


def interrupt_word(exc: BaseException) -> str:
    """How the stderr line names the interrupt."""
    return "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
