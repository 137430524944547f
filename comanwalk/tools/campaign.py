"""What the campaigns' summary tools share (``comanwalk.tools.reproduce``, ``.servos``,
``.steady``): rewriting a document's generated section. The campaigns themselves are data,
in :mod:`comanwalk.runs.campaigns`.
"""

from __future__ import annotations

from pathlib import Path

from comanwalk.runs.store import atomic_write_bytes

__all__ = ["rewrite_generated"]


def rewrite_generated(doc: Path, begin: str, end: str, section: str) -> None:
    """Replace the part of ``doc`` from the line ``begin`` to the line ``end`` (both kept in
    ``section``, which starts with ``begin`` and ends with ``end``), atomically."""
    text = doc.read_text()
    if begin not in text or end not in text:
        raise SystemExit(f"{doc} has no generated section ({begin!r} … {end!r})")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    atomic_write_bytes(doc, (head + section + tail).encode())
