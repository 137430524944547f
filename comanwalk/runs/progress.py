"""The one progress display of every long command (``learn``, ``compare``, ``sweep``,
``grid``): trials done of the budget, elapsed time, ETA, trials per minute, the stable and
walking counts and the best |V − V_d| among the walking gaits so far; and its sibling
:class:`Activity`, the line of a command that works through a few slow steps instead of a
trial budget (``snapshots``, ``report --html``, ``export``): what it is doing and the elapsed
time, ``snapshots: rendering frame 3/8 … | 12s elapsed``.

On a terminal it is a live `rich <https://rich.readthedocs.io>`_ bar, redrawn in place (the
elapsed time ticks between generations); on any other stream (a log file, a pipe, CI) it is a
plain line every 5 % of the budget, so a log stays short and greppable. ``--quiet`` shows
nothing. The rate and the ETA count only the trials of this session after its first stored
generation (a resumed run's stored trials cost nothing now, and the first generation also
pays the farm's start-up). Both displays write durations with :func:`format_duration` and
only to their stream (stderr): what a command prints on stdout for scripts is never touched.

"Walking" and "stable" are the outcome rules of :mod:`comanwalk.outcome.criteria`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

import pandas as pd

from comanwalk.outcome.tally import tally

__all__ = [
    "Activity",
    "Progress",
    "ProgressStats",
    "StepReport",
    "format_duration",
    "no_steps",
    "sayer",
    "stats",
    "summary_number",
]

#: How library code reports a slow step: ``progress(what, done, total)``, e.g.
#: ``progress("rendering frame", 3, 8)`` before the third of eight frames, or
#: ``progress("re-simulating trial 79")`` for a step without a count. The library never prints;
#: the command passes an :class:`Activity` (or nothing).
StepReport = Callable[..., None]


def no_steps(what: str, done: int | None = None, total: int | None = None) -> None:
    """The :data:`StepReport` of a caller that asked for none: it says nothing."""


def format_duration(seconds: float | None) -> str:
    """``"42s"``, ``"3m05s"``, ``"1h02m"``; ``"-"`` for an unknown duration."""
    if seconds is None or not math.isfinite(seconds):
        return "-"
    s = max(0, int(round(seconds)))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


def summary_number(value: float, spec: str = ".4f") -> str:
    """How comanwalk writes a number for a person (the learn summary, the report's table and
    page): ``format(value, spec)`` (default 4 decimals: a distance in metres to 0.1 mm,
    ``0.0123``; a speed in m/s to 0.1 mm/s), without the sign of a value that rounds to zero
    (``-0.00001`` is ``0.0000``, never ``-0.0000``)."""
    text = format(float(value), spec)
    if text.startswith("-") and float(text) == 0.0:
        text = text[1:]
    return text


@dataclass(frozen=True)
class ProgressStats:
    """Where a run stands: ``n`` of ``total`` trials, ``elapsed_s`` since this session's
    start [s], ``rate_per_min`` (trials of this session per minute), ``eta_s`` [s] (None
    before the first trial of the session), the ``stable`` and ``walking`` counts, and
    ``best_speed_error_mps``: min |V − V_d| over the walking trials [m/s] (None if none
    walks or V_d is not known)."""

    n: int
    total: int
    elapsed_s: float
    rate_per_min: float
    eta_s: float | None
    stable: int
    walking: int
    best_speed_error_mps: float | None


def stats(
    trials: pd.DataFrame,
    total: int,
    start: int,
    elapsed_s: float,
    speed_mps: float | None,
    since: tuple[float, int] | None = None,
) -> ProgressStats:
    """The :class:`ProgressStats` of ``trials`` (the stored rows so far) for a budget of
    ``total`` trials of which ``start`` were stored before this session.

    ``since``: (elapsed time [s], trials stored) at this session's first stored generation.
    With it, the rate and the ETA count only the time and trials after that generation: the
    first one also pays the farm's start-up (worker processes, the compiled kernels loaded,
    the first plans), which made the first ETA of a 120-trial run 2.5× the time left
    (``python -m comanwalk.tools.bench_eta``). Until a second generation is stored there is
    then no rate and no ETA."""
    n = len(trials)
    t0, n0 = (0.0, start) if since is None else since
    new, took = n - n0, elapsed_s - t0
    rate = 60.0 * new / took if took > 0 and new > 0 else 0.0
    eta = (total - n) * took / new if new > 0 and took > 0 else None
    t = tally(trials, speed_mps)  # the one reading of the rows' outcomes
    best = None
    if t.closest_walking is not None:
        best = abs(float(trials["speed_mps"].iloc[t.closest_walking]) - float(speed_mps))
    return ProgressStats(n, total, elapsed_s, rate, eta, t.n_stable, t.n_walking, best)


def _counts(s: ProgressStats) -> str:
    best = "-" if s.best_speed_error_mps is None else f"{s.best_speed_error_mps:.4f} m/s"
    return f"stable {s.stable} | walking {s.walking} | best |V-V_d| walking {best}"


class Progress:
    """The progress display of one run of ``total`` trials, ``start`` of them stored before.

    Args:
        total: the trial budget.
        start: trials already stored when this session began.
        stream: where to draw it (None: nowhere).
        enabled: False shows nothing (``--quiet``).
        label: the command and run, e.g. ``"learn"`` or ``"compare tpe seed 2"``.
        speed_mps: the desired speed V_d [m/s], for the best |V − V_d|.
    """

    def __init__(
        self,
        total: int,
        start: int,
        stream: TextIO | None,
        enabled: bool = True,
        *,
        label: str = "trials",
        speed_mps: float | None = None,
    ):
        self.total = total
        self.start = start
        self.stream = stream
        self.enabled = enabled and stream is not None
        self.label = label
        self.speed_mps = speed_mps
        self.t0 = time.monotonic()
        self.tty = bool(self.enabled and getattr(stream, "isatty", lambda: False)())
        self._last_line = start
        self._since: tuple[float, int] | None = None  # (elapsed [s], n) at the first generation
        self._live = None  # the rich display, opened at the first update on a terminal
        self._task = None

    def stats(self, trials: pd.DataFrame) -> ProgressStats:
        """Where the run stands; the rate and ETA from this session's first stored
        generation on (:func:`stats`, ``since``)."""
        elapsed = self._mark(trials)
        return stats(trials, self.total, self.start, elapsed, self.speed_mps, self._since)

    def _mark(self, trials: pd.DataFrame) -> float:
        """The elapsed time [s]; at this session's first stored generation, remembered."""
        elapsed = time.monotonic() - self.t0
        if self._since is None and len(trials) > self.start:
            self._since = (elapsed, len(trials))
        return elapsed

    def line(self, trials: pd.DataFrame) -> str:
        """The plain progress line (the non-terminal display)."""
        s = self.stats(trials)
        width = 24
        filled = int(width * s.n / s.total) if s.total else width
        return (
            f"{self.label} [{'#' * filled}{'.' * (width - filled)}] {s.n}/{s.total} trials | "
            f"{format_duration(s.elapsed_s)} elapsed, ETA {format_duration(s.eta_s)} | "
            f"{s.rate_per_min:.1f} trials/min | {_counts(s)}"
        )

    def _open_live(self):
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, TextColumn
        from rich.progress import Progress as RichProgress
        from rich.text import Text

        class TwoLines(RichProgress):
            """The bar and its timing on one line, the counts on a second (each fits 80
            columns)."""

            counts = Text("")

            def get_renderables(self):
                yield self.make_tasks_table(self.tasks)
                yield self.counts

        console = Console(file=self.stream, force_terminal=True, highlight=False)
        self._live = TwoLines(
            TextColumn("{task.description}"),
            BarColumn(bar_width=24),
            MofNCompleteColumn(),
            TextColumn("trials |"),
            elapsed_column(),
            TextColumn("elapsed | {task.fields[timing]}"),
            console=console,
            refresh_per_second=2,
            transient=False,
        )
        self._task = self._live.add_task(
            self.label, total=self.total, completed=self.start, timing="ETA -"
        )
        self._live.start()

    def update(self, trials: pd.DataFrame) -> None:
        """Show the run's state after a generation was stored (``trials``: all stored rows)."""
        if not self.enabled:
            return
        self._mark(trials)
        n = len(trials)
        if self.tty:
            if self._live is None:
                self._open_live()
            from rich.text import Text

            s = self.stats(trials)
            timing = f"ETA {format_duration(s.eta_s)} | {s.rate_per_min:.1f} trials/min"
            self._live.counts = Text("  " + _counts(s))
            self._live.update(self._task, completed=n, timing=timing, refresh=True)
            return
        step = max(1, round(self.total / 20))
        if n // step == self._last_line // step and n < self.total:
            return
        self.stream.write(self.line(trials) + "\n")
        self.stream.flush()
        self._last_line = n

    def close(self) -> None:
        """End the display (the terminal keeps its last state)."""
        if self._live is not None:
            self._live.stop()
            self._live = None


class Activity:
    """The progress line of a command made of a few slow steps (``snapshots``,
    ``report --html``, ``export``): ``<label>: <what> [<done>/<total>] … | <elapsed> elapsed``.

    Call it as a :data:`StepReport` (``activity("rendering frame", 3, 8)``) before each step.
    On a terminal it is one line redrawn in place by rich, its elapsed time ticking while a
    step runs (a 20 s re-simulation is not silence); on any other stream a plain line per
    step, a counted step (frames, rows) at its first, every 5 % of its total and its last, so
    a log stays short. :meth:`close` ends it with ``<label>: done | <elapsed> elapsed``; as a
    context manager it does so unless the block raised (the error is then the last word).

    Args:
        label: the command, e.g. ``"snapshots"``.
        stream: where to draw it (None: nowhere).
        enabled: False shows nothing (``--quiet``).
    """

    def __init__(self, label: str, stream: TextIO | None, enabled: bool = True):
        self.label = label
        self.stream = stream
        self.enabled = enabled and stream is not None
        self.tty = bool(self.enabled and getattr(stream, "isatty", lambda: False)())
        self.t0 = time.monotonic()
        self._step: tuple[str, int | None] | None = None  # the last plain line's (what, 5 % bin)
        self._live = None
        self._task = None

    def text(self, what: str, done: int | None = None, total: int | None = None) -> str:
        """``<label>: <what> [<done>/<total>] …`` (the line without its elapsed time)."""
        count = f" {done}/{total}" if done is not None and total else ""
        return f"{self.label}: {what}{count} \u2026"

    def line(self, what: str, done: int | None = None, total: int | None = None) -> str:
        """The plain line (the non-terminal display)."""
        elapsed = format_duration(time.monotonic() - self.t0)
        return f"{self.text(what, done, total)} | {elapsed} elapsed"

    def __call__(self, what: str, done: int | None = None, total: int | None = None) -> None:
        if not self.enabled:
            return
        if self.tty:
            self._draw(self.text(what, done, total))
            return
        if done is not None and total:
            step = max(1, math.ceil(total / 20))
            key = (what, done // step if done < total else -1)
        else:
            key = (what, None)
        if key == self._step:
            return
        self._step = key
        self.stream.write(self.line(what, done, total) + "\n")
        self.stream.flush()

    def _draw(self, text: str) -> None:
        if self._live is None:
            from rich.console import Console
            from rich.progress import Progress as RichProgress
            from rich.progress import TextColumn

            console = Console(file=self.stream, force_terminal=True, highlight=False)
            self._live = RichProgress(
                TextColumn("{task.description} |"),
                elapsed_column(),
                TextColumn("elapsed"),
                console=console,
                refresh_per_second=2,
                transient=False,
                redirect_stdout=False,  # stdout is the scripts': never drawn into
            )
            self._task = self._live.add_task(text, total=None)
            self._live.start()
        self._live.update(self._task, description=text, refresh=True)

    def close(self, done: bool = True) -> None:
        """End the line: ``<label>: done | <elapsed> elapsed`` (``done=False``: as it stands)."""
        if not self.enabled:
            return
        if self._live is not None:
            if done:
                self._live.update(self._task, description=f"{self.label}: done", refresh=True)
            self._live.stop()
            self._live = None
        elif done and self._step is not None:
            elapsed = format_duration(time.monotonic() - self.t0)
            self.stream.write(f"{self.label}: done | {elapsed} elapsed\n")
            self.stream.flush()
        self.enabled = False

    def __enter__(self) -> Activity:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(done=exc_type is None)


def elapsed_column():
    """A rich progress column of the task's elapsed time in :func:`format_duration`'s form,
    the form of the ETA beside it (rich's own column prints ``0:00:23``)."""
    from rich.progress import ProgressColumn
    from rich.text import Text

    class Elapsed(ProgressColumn):
        def render(self, task) -> Text:
            return Text(format_duration(task.elapsed))

    return Elapsed()


def sayer(stream: TextIO | None, quiet: bool = False):
    """A function writing one line (flushed) on ``stream``; one doing nothing when ``quiet``
    or without a stream."""
    if quiet or stream is None:
        return lambda msg: None

    def say(msg: str) -> None:
        stream.write(msg + "\n")
        stream.flush()

    return say
