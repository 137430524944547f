"""The live progress line of a run (``learn``, ``compare``, ``sweep``) on a stream."""

from __future__ import annotations

import time
from typing import TextIO

import pandas as pd

from comanwalk.outcome.criteria import stable_mask

__all__ = ["Progress", "sayer"]


class Progress:
    """A live progress line on a stream: ``\\r``-updated on a terminal, a few lines otherwise
    (one every 5 % of ``total`` trials)."""

    def __init__(self, total: int, start: int, stream: TextIO | None, enabled: bool = True):
        self.total = total
        self.start = start
        self.stream = stream
        self.enabled = enabled and stream is not None
        self.t0 = time.monotonic()
        self.tty = bool(self.enabled and getattr(stream, "isatty", lambda: False)())
        self._last_line = start
        self._shown = False

    def line(self, trials: pd.DataFrame) -> str:
        n = len(trials)
        width = 24
        filled = int(width * n / self.total) if self.total else width
        best = f"{trials['reward'].max():.1f}" if n else "-"
        minutes = (time.monotonic() - self.t0) / 60.0
        rate = (n - self.start) / minutes if minutes > 0 and n > self.start else 0.0
        return (
            f"[{'#' * filled}{'.' * (width - filled)}] {n}/{self.total} trials | "
            f"best reward {best} | stable {int(stable_mask(trials).sum())} | "
            f"{rate:.1f} trials/min"
        )

    def update(self, trials: pd.DataFrame) -> None:
        if not self.enabled:
            return
        n = len(trials)
        if self.tty:
            self.stream.write("\r" + self.line(trials) + "\x1b[K")
            self._shown = True
        else:
            step = max(1, round(self.total / 20))
            if n // step == self._last_line // step and n < self.total:
                return
            self.stream.write(self.line(trials) + "\n")
        self._last_line = n
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self._shown:
            self.stream.write("\n")
            self.stream.flush()


def sayer(stream: TextIO | None, quiet: bool = False):
    """A function writing one line (flushed) on ``stream``; one doing nothing when ``quiet``
    or without a stream."""
    if quiet or stream is None:
        return lambda msg: None

    def say(msg: str) -> None:
        stream.write(msg + "\n")
        stream.flush()

    return say
