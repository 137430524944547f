"""The text summary of a sensitivity scan (:mod:`comanwalk.analysis.sensitivity`): one block per
cluster, one line per scanned parameter; lengths in cm, the double-support fraction [-].
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from comanwalk.analysis.scan import AxisInterval, label, unit

if TYPE_CHECKING:
    from comanwalk.analysis.sensitivity import ClusterSensitivity, SensitivityResult

__all__ = ["format_summary"]

#: Shorter labels where they differ (the increments of the summary's first line).
_SHORT = {"step_size_m": "step"}


def _display(name: str) -> tuple[float, str, int]:
    """(scale, unit, decimals) of a parameter in the text summary: lengths in cm."""
    return (100.0, "cm", 1) if unit(name) == "m" else (1.0, "[-]", 3)


def _fmt_interval(
    a: AxisInterval, unit_scale: float = 100.0, unit_text: str = "cm", digits: int = 1
) -> str:
    lo, hi = a.interval_m
    marks = ("[" if not a.censored[0] else "|", "]" if not a.censored[1] else "|")
    return (
        f"{marks[0]}{lo * unit_scale:.{digits}f}, {hi * unit_scale:.{digits}f}{marks[1]} "
        f"{unit_text} = {a.width_fraction:.0%}"
    )


def _fmt_value(name: str, value: float, digits: int | None = None) -> str:
    scale, text, d = _display(name)
    d = d if digits is None else digits
    return f"{value * scale:.{d}f} cm" if text == "cm" else f"{value * scale:.{d}f}"


def _cluster_lines(c: ClusterSensitivity, names, width: int) -> list[str]:
    head = f"C{c.label} ({c.size} stable trial{'s' if c.size != 1 else ''})"
    if not c.axes:
        return [f"{head}: {c.note}"]
    at = ", ".join(
        f"{_SHORT.get(n, label(n))} {_fmt_value(n, v)}"
        for n, v in zip(names, c.centre, strict=True)
    )
    lines = [f"{head}, from trial {c.trial} at {at} ({c.centre_outcome}):"]
    for name in names:
        a = c.axes[name]
        interval = _fmt_interval(a, *_display(name))
        lines.append(
            f"    {label(name):<{width}} {interval:<28} ended by: {a.limited_by[0]} / "
            f"{a.limited_by[1]}"
        )
    ratio = (
        "n/a (zero step width)" if c.sway_to_step_ratio is None else f"{c.sway_to_step_ratio:.2f}"
    )
    lines.append(f"    sway/step width ratio (fractions of range): {ratio}")
    return lines


def format_summary(result: SensitivityResult) -> str:
    """Human-readable lines: one block per cluster, one line per scanned parameter (lengths
    in cm, the double-support fraction [-]; % = width as a fraction of the axis' range)."""
    names = tuple(result.names)
    steps = ", ".join(
        f"{_fmt_value(n, result.resolution * (hi - lo), digits=2 if unit(n) == 'm' else 3)} of "
        f"{_SHORT.get(n, label(n))}"
        for n, (lo, hi) in zip(names, result.bounds, strict=True)
    )
    lines = [
        f"criterion {result.criterion}; increments {result.resolution:.0%} of each range "
        f"({steps}), {result.bisections} bisection(s); {result.n_simulated} gaits simulated "
        f"in {result.wall_time_s:.0f} s"
    ]
    width = max([9] + [len(label(n)) for n in names])
    for c in result.clusters:
        lines += _cluster_lines(c, names, width)
    lines.append("(| marks an end at the box edge: the interval may extend beyond the box)")
    if len(names) > 2:
        dsf = (
            "; the double-support fraction is a fraction of the step period [-]"
            if any(unit(n) == "-" for n in names)
            else ""
        )
        lines.append(
            f"(lengths in cm{dsf}; % is the interval's width as a fraction of the axis' range, "
            f"comparable across parameters)"
        )
    return "\n".join(lines)
