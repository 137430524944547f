"""What the campaign tools share (``make beyond``, ``make steady``; ``make servos`` for its
document): running a list of ``comanwalk`` commands in order, each one resumable, with
``--only NAME[,NAME…]``; and rewriting a document's generated section.

A campaign is a list of ``(name, comanwalk arguments)``. Each command runs as its own
process in the project directory, printed before it runs and timed after; the first that
fails stops the campaign with its exit code. A ``learn`` into a directory that already
holds trials gets ``--resume`` (every other command of a campaign resumes by itself).
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from comanwalk.robot.model import PROJECT_DIR
from comanwalk.runs.store import atomic_write_bytes, is_empty_dir

__all__ = ["choose", "resume_argv", "rewrite_generated", "run_commands"]

Step = tuple[str, tuple[str, ...]]


def resume_argv(args: Sequence[str]) -> list[str]:
    """``args``, with ``--resume`` for a learn into a directory that already holds trials."""
    args = list(args)
    if args[0] == "learn":
        out = PROJECT_DIR / args[args.index("--out") + 1]
        if out.exists() and not is_empty_dir(out):
            args.append("--resume")
    return args


def choose(prog: str, steps: Sequence[Step], argv: list[str], extra=()) -> list[str] | int:
    """The step names ``argv`` asks for (``[]`` → all; ``--only A,B``), or an exit code 2
    after a one-line error. ``extra``: names that are not commands (e.g. ``summary``)."""
    names = [n for n, _ in steps]
    if not argv:
        return names
    if argv[:1] == ["--only"] and len(argv) == 2:
        chosen = [n.strip() for n in argv[1].split(",") if n.strip()]
        unknown = [n for n in chosen if n not in names + list(extra)]
        if unknown:
            known = ", ".join(names + list(extra))
            print(f"{prog}: error: unknown step {unknown[0]!r} (known: {known})", file=sys.stderr)
            return 2
        return chosen
    print(f"usage: python -m {prog} [--only NAME[,NAME...]]", file=sys.stderr)
    return 2


def run_commands(steps: Sequence[Step], chosen: Sequence[str]) -> int:
    """Run the ``chosen`` steps in order (module docstring); 0, or the first failure's code."""
    for name, args in steps:
        if name not in chosen:
            continue
        argv = resume_argv(args)
        print(f"[{name}] comanwalk {' '.join(argv)}", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.run([sys.executable, "-m", "comanwalk", *argv], cwd=PROJECT_DIR).returncode
        print(f"[{name}] exit {rc} after {time.perf_counter() - t0:.0f} s", flush=True)
        if rc != 0:
            return rc
    return 0


def rewrite_generated(doc: Path, begin: str, end: str, section: str) -> None:
    """Replace the part of ``doc`` from the line ``begin`` to the line ``end`` (both kept in
    ``section``, which starts with ``begin`` and ends with ``end``), atomically."""
    text = doc.read_text()
    if begin not in text or end not in text:
        raise SystemExit(f"{doc} has no generated section ({begin!r} … {end!r})")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    atomic_write_bytes(doc, (head + section + tail).encode())
