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


#: The interrupting signal this process received ("SIGTERM" or "SIGINT"): it names the
#: interrupt and its exit code; after it both signals are ignored while the job winds down
#: (a SIGINT after a SIGTERM is still a termination: exit 143; kill -9 still stops it).
RECEIVED: list[str] = []


def install_sigterm_handler() -> None:
    """Turn SIGTERM into :class:`Terminated` in this (main) process, and record it and every
    SIGINT (:data:`RECEIVED`)."""
    import signal

    def first(name: str) -> None:
        # The first interrupt winds the job down (the farm stops its workers, the store keeps
        # what is finished); a second one must not cut that short or change its exit code.
        RECEIVED.append(name)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    def on_term(signum, frame):
        first("SIGTERM")
        raise Terminated()

    def on_int(signum, frame):
        first("SIGINT")
        raise KeyboardInterrupt()

    signal.signal(signal.SIGTERM, on_term)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, on_int)


def _terminated(exc: BaseException | None) -> bool:
    if RECEIVED:
        return RECEIVED[0] == "SIGTERM"
    return isinstance(exc, Terminated)


def interrupt_code(exc: BaseException | None) -> int:
    """Exit code of an interrupt: 143 for a SIGTERM, 130 for Ctrl-C (by the first signal
    received, :data:`RECEIVED`)."""
    return 143 if _terminated(exc) else 130


def interrupt_word(exc: BaseException | None) -> str:
    """How the stderr line names the interrupt (by the first signal received)."""
    return "terminated (SIGTERM)" if _terminated(exc) else "interrupted"
