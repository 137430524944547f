"""``comanwalk report RUN_DIR --html``: the whole report of a run as one self-contained page.

:func:`write_html_report` writes ``report.html`` (:data:`REPORT_FILE`); :func:`render_html_report`
builds the same page in memory. The page needs nothing but itself: every image is a base64
PNG inside it, the style sheet is inline, the interactive plots are inline SVG, and no
script, font or address outside the file is referred to (it opens offline, can be mailed,
attached to an issue or archived beside the run). It runs no code: the one ``<script>`` is
the trials' data as JSON (``type="application/json"``, never executed). It holds, from the
store alone unless said otherwise:

1. the run's headline numbers (:func:`comanwalk.analysis.report.summarize_trials`): the
   trials of each outcome, stable, walking, fell (simulated and fell), infeasible (never
   simulated), failed or timed out, the last physical fall, the best gait (largest reward),
   the fastest walking and stable gaits, the walking gait nearest V_d and each one's speed
   error |V − V_d|, the step-size and sway ranges of the stable and the walking gaits;
2. the run's figures (reward per trial, reward landscape, speed against step size, as
   ``comanwalk plot`` draws them) and the Pareto front of the ranked gaits
   (:func:`comanwalk.figures.report.plot_pareto`);
3. the reward landscape and the achieved speed again as interactive plots
   (:mod:`comanwalk.figures.interactive`: inline SVG, a tooltip on every trial with its
   number, θ, V, outcome and reward; left out when the page is printed, which has the
   figures), and the data of every stored trial as JSON (``<script id="trial-data">``,
   :func:`comanwalk.figures.interactive.trial_data`);
4. the best gait (largest reward) of each stable outcome — walk, creep, shuffle, stand —
   each with a strip of snapshots: the one part that is *re-simulated*
   (:func:`comanwalk.figures.snapshots.snapshots_for_run`, a few seconds per gait; skip it
   with ``snapshots=False``); a re-simulation that does not give the stored reward is said so
   under its strip;
5. the ranking by cost of transport (walking gaits unless ``criterion="stable"``), its
   Pareto front and the clusters of stable gaits (:func:`comanwalk.analysis.report.build_report`);
6. the resolved configuration as TOML and the run's provenance (``run.json``).

Every number a reader may check sits in a cell with a ``data-key`` (and, for a number, a
``data-value`` at full precision, in the store's SI unit: the key names it, e.g.
``best.foothold_error_m``), so that a script or a test can read the page back. The text shows
the foothold error in millimetres, as ``comanwalk report`` prints it (:data:`FOOTHOLD_UNIT`).
The slow steps (the figures, each re-simulation and its frames, the file) are told to an
optional ``progress`` callback; nothing is printed.

How the page is made: this module computes what the page shows — the numbers as the cells'
text (rounded, in the unit of the column) and ``data-value`` (full precision), the figures
and strips as PNG bytes — and the Jinja2 template :data:`TEMPLATE` (``templates/`` beside this
module, shipped as package data, with its style sheet ``report.css``) lays them out: the
sections, headings, column heads, notes and captions are the template's (what each outcome
means is said by :data:`comanwalk.outcome.criteria.WORDS`). The environment escapes every
value the template inserts (``autoescape``); nothing is marked safe but the trials' JSON,
which Jinja2's ``tojson`` writes with ``<``, ``>``, ``&`` and ``'`` escaped, so that it
cannot end its ``<script>`` element. The page is the same, byte for byte, for the same store
and options.
"""

from __future__ import annotations

import base64
import functools
import html
import io
import math
import re
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from comanwalk.analysis.report import (
    CANDIDATE_COLUMNS,
    DEFAULT_CRITERION,
    GaitSummary,
    Report,
    build_report,
)
from comanwalk.errors import ComanwalkError, UsageError
from comanwalk.figures import kit
from comanwalk.outcome.criteria import STABLE_OUTCOMES, WALKING_RULE, WORDS
from comanwalk.runs.progress import no_steps, summary_number

__all__ = [
    "DEFAULT_FRAMES",
    "GENERATOR",
    "REPORT_FILE",
    "TEMPLATE",
    "HtmlReport",
    "render_html_report",
    "write_html_report",
]

#: The file :func:`write_html_report` writes into the output directory.
REPORT_FILE = "report.html"
#: Frames in each snapshot strip (each costs a render; the re-simulation costs the most).
DEFAULT_FRAMES = 4
#: The ``generator`` of the page's ``<meta>``: a ``report.html`` without it is not
#: comanwalk's and is never replaced.
GENERATOR = "comanwalk report --html"
#: The page's Jinja2 template, in ``comanwalk/figures/templates/`` (package data).
TEMPLATE = "report.html.j2"
#: Resolution of the embedded figures [dots per inch].
FIGURE_DPI = 120
#: The unit the page shows the foothold error in (its ``data-value`` stays in metres, the
#: store's unit): millimetres, as the text report's ``foothold_mm`` column and the walking
#: rule's tolerances say it.
FOOTHOLD_UNIT = "mm"
#: Size of each rendered snapshot frame [px] (the strip scales it to 2.3 in per frame).
SNAPSHOT_SIZE = (280, 350)


@dataclass
class HtmlReport:
    """What :func:`render_html_report` / :func:`write_html_report` produced.

    Attributes:
        html: the page; path: the file written (``None`` when only rendered).
        report: the :class:`~comanwalk.analysis.report.Report` it shows.
        figures: names of the embedded figures, in page order.
        plots: names of the interactive plots, in page order.
        snapshots: outcome → trial of each embedded snapshot strip.
        notes: what could not be shown, and re-simulations that did not reproduce the
            stored trial (the page says the same).
    """

    html: str
    report: Report
    path: Path | None = None
    figures: list[str] = field(default_factory=list)
    plots: list[str] = field(default_factory=list)
    snapshots: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------------------------
# Values: the text of a cell and its data-value
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Cell:
    """A table cell as the template writes it: ``<td data-key data-value class>text</td>``.

    Attributes:
        text: what the reader sees (rounded, in the column's unit).
        key: its ``data-key`` (``None``: none).
        value: its ``data-value``, the full-precision text of the value (``None``: none).
        cls: its ``class`` (``""``: none).
    """

    text: str
    key: str | None = None
    value: str | None = None
    cls: str = ""


def _cell(key: str | None, text: str, value=None, *, num: bool = False, cls: str = "") -> _Cell:
    """A cell; ``key`` becomes ``data-key``, ``value`` (full precision) ``data-value``."""
    return _Cell(
        text=str(text),
        key=key,
        value=None if value is None else _value(value),
        cls="num" if num else cls,
    )


def _num(v, digits: int = 4, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "\u2013"
    if isinstance(v, int | bool):
        text = str(int(v))
    else:
        text = summary_number(v, f".{digits}f")  # never -0.0000
    return f"{text} {unit}".rstrip()


def _mm(v) -> str:
    """A length [m] shown in millimetres, one decimal (the foothold error: the unit of the
    text report's ``foothold_mm`` column and of the walking rule's tolerances)."""
    if v is None or not math.isfinite(float(v)):
        return _num(None)
    return _num(float(v) * 1e3, 1)


def _value(v) -> str:
    if isinstance(v, tuple | list):
        return ",".join(_value(x) for x in v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else "nan"
    return str(v)


def _range_text(r, unit: str = " m") -> str:
    return "none" if r is None else f"{r[0]:.4f} \u2013 {r[1]:.4f}{unit}"


def _png(data: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def _figure_png(fig) -> bytes:
    buf = io.BytesIO()
    with kit.styled():  # the style's tight bounding box keeps the legends under the axes
        fig.savefig(buf, format="png", dpi=FIGURE_DPI)
    return buf.getvalue()


# --------------------------------------------------------------------------------------------
# What each section shows (the template lays it out)
# --------------------------------------------------------------------------------------------


def _gait_cells(key: str, g: GaitSummary | None, extra_names) -> list[_Cell]:
    """The cells of a gait's row after its role (the gait tables' columns)."""
    if g is None:
        return [_cell(f"{key}.trial", "none")] + [_Cell("")] * (8 + len(extra_names))
    return [
        _cell(f"{key}.trial", str(g.trial), g.trial, num=True),
        _cell(f"{key}.outcome", g.outcome),
        _cell(f"{key}.step_size_m", _num(g.step_size_m), g.step_size_m, num=True),
        _cell(f"{key}.lateral_sway_m", _num(g.lateral_sway_m), g.lateral_sway_m, num=True),
        *(
            _cell(f"{key}.{n}", _num(g.extra.get(n, math.nan)), g.extra.get(n), num=True)
            for n in extra_names
        ),
        _cell(f"{key}.speed_mps", _num(g.speed_mps), g.speed_mps, num=True),
        _cell(f"{key}.speed_error_mps", _num(g.speed_error_mps), g.speed_error_mps, num=True),
        _cell(f"{key}.reward", _num(g.reward, 1), g.reward, num=True),
        _cell(
            f"{key}.cost_of_transport", _num(g.cost_of_transport, 3), g.cost_of_transport, num=True
        ),
        _cell(f"{key}.foothold_error_m", _mm(g.foothold_error_m), g.foothold_error_m, num=True),
    ]


def _header(rep: Report, run, cfg) -> dict:
    meta = run.meta if run is not None else {}
    speed = f"V_d = {rep.speed_mps:g} m/s" if math.isfinite(rep.speed_mps) else "V_d unknown"
    servo = getattr(getattr(getattr(cfg, "sim", None), "actuators", None), "servo", None)
    bits = [speed, f"seed {rep.seed}", f"{rep.n_trials} trials"]
    if servo:
        bits.append(f"servo: {servo}")
    if meta.get("started"):
        bits.append(f"started {meta['started']}")
    return {"name": str(rep.run_dir.name or rep.run_dir), "bits": bits}


def _numbers(rep: Report, extra_names) -> dict | None:
    """The headline numbers (``None``: no trial, the page says ``rep.message``)."""
    s = rep.summary
    if s is None or s.n_trials == 0:
        return None
    ranges = {
        "stable_step_range_m": s.stable_step_range_m,
        "walking_step_range_m": s.walking_step_range_m,
        "stable_sway_range_m": s.stable_sway_range_m,
        "walking_sway_range_m": s.walking_sway_range_m,
    }
    last = s.last_fall_trial
    return {
        "counts": {
            k: getattr(s, k)
            for k in ("n_trials", "n_stable", "n_walking", "n_fell", "n_infeasible", "n_not_run")
        },
        "outcomes": [(k, n) for k, n in s.outcome_counts.items() if n or k in ("walk", "fall")],
        "last_fall": _cell(
            "last_fall_trial",
            "none" if last is None else str(last),
            last if last is not None else "none",
        ),
        "ranges": {
            k: _cell(k, _range_text(r), "none" if r is None else r) for k, r in ranges.items()
        },
        "gaits": {
            key: _gait_cells(key, getattr(s, key), extra_names)
            for key in ("best", "fastest_walking", "nearest_walking", "fastest_stable")
        },
    }


def _gaits(rep: Report, strips: dict, extra_names) -> list[dict]:
    """The best gait of each stable outcome, with its strip (``None``: none rendered)."""
    s = rep.summary
    if s is None:
        return []
    return [
        {
            "outcome": outcome,
            "trial": g.trial,
            "cells": _gait_cells(f"best_{outcome}", g, extra_names),
            "strip": strips.get(outcome),
        }
        for outcome, g in s.best_by_outcome.items()
    ]


def _ranking(rep: Report, notes: list[str], top: int) -> dict:
    """The ranking: its notes and message, or its ``top`` rows (each ``front`` and its
    cells), the extra θ columns, the count ranked and the Pareto front's trials."""
    cand = rep.candidates
    out = {
        "what": "walking gaits" if rep.criterion == "walking" else "stable gaits",
        "notes": list(notes),
        "message": rep.message,
    }
    if rep.message:
        return out
    extra = [c for c in cand.columns if c not in CANDIDATE_COLUMNS]
    rows = []
    for rank, r in enumerate(cand.head(top).itertuples(index=False), start=1):
        k = f"rank{rank}"
        cells = [
            _cell(None, str(rank), num=True),
            _cell(f"{k}.trial", str(r.trial), int(r.trial), num=True),
            _cell(f"{k}.outcome", str(r.outcome)),
            _cell(f"{k}.step_size_m", _num(r.step_size_m), float(r.step_size_m), num=True),
            _cell(f"{k}.lateral_sway_m", _num(r.lateral_sway_m), float(r.lateral_sway_m), num=True),
            *(
                _cell(f"{k}.{c}", _num(getattr(r, c)), float(getattr(r, c)), num=True)
                for c in extra
            ),
            _cell(f"{k}.speed_mps", _num(r.speed_mps), float(r.speed_mps), num=True),
            _cell(
                f"{k}.speed_error_mps", _num(r.speed_error_mps), float(r.speed_error_mps), num=True
            ),
            _cell(f"{k}.energy_j", _num(r.energy_j, 1), float(r.energy_j), num=True),
            _cell(
                f"{k}.cost_of_transport",
                _num(r.cost_of_transport, 3),
                float(r.cost_of_transport),
                num=True,
            ),
            _cell(
                f"{k}.foothold_error_m",
                _mm(r.foothold_error_m),
                float(r.foothold_error_m),
                num=True,
            ),
            _cell(f"{k}.cluster", f"C{r.cluster}" if r.cluster >= 0 else "\u2013"),
            _cell(f"{k}.pareto", "\u2605" if r.pareto else "", bool(r.pareto)),
        ]
        rows.append({"front": bool(r.pareto), "cells": cells})
    out.update(
        extra=extra,
        rows=rows,
        n=len(cand),
        shown=min(top, len(cand)),
        front=", ".join(str(int(t)) for t in rep.front_trials),
    )
    return out


def _clusters(rep: Report) -> list[list[_Cell]]:
    """The cells of each cluster's row."""
    rows = []
    for c in rep.clusters:
        k = f"C{c.label}"
        mix = ", ".join(f"{n} {o}" for o, n in c.outcome_counts.items())
        best = "none" if c.best_trial is None else str(c.best_trial)
        rows.append(
            [
                _cell(f"{k}.label", k),
                _cell(f"{k}.size", str(c.size), c.size, num=True),
                _cell(f"{k}.outcomes", mix),
                _cell(
                    f"{k}.step_range_m",
                    _range_text(c.step_range_m, ""),
                    c.step_range_m,
                    cls="range",
                ),
                _cell(
                    f"{k}.sway_range_m",
                    _range_text(c.sway_range_m, ""),
                    c.sway_range_m,
                    cls="range",
                ),
                _cell(
                    f"{k}.best_reward",
                    f"{_num(c.best_reward, 1)} ({c.best_reward_trial})",
                    c.best_reward,
                    num=True,
                ),
                _cell(
                    f"{k}.best_trial",
                    best,
                    "none" if c.best_trial is None else c.best_trial,
                    num=True,
                ),
                _cell(f"{k}.best_cot", _num(c.best_cot, 3), c.best_cot, num=True),
                _cell(
                    f"{k}.best_speed_error_mps",
                    _num(c.best_speed_error_mps),
                    c.best_speed_error_mps,
                    num=True,
                ),
            ]
        )
    return rows


_ARRAY = re.compile(r"\[\n((?:[ \t]+[^\[\]{}\n]+,\n)+)\]")


def _toml(cfg) -> tuple[str, list[str]]:
    """The configuration as TOML, and the dotted keys left out because they are unset."""
    import tomli_w

    from comanwalk.config import to_dict

    unset: list[str] = []

    def clean(d, where=""):
        if isinstance(d, dict):
            out = {}
            for k, v in d.items():
                if v is None:
                    unset.append(f"{where}{k}")
                    continue
                out[str(k)] = clean(v, f"{where}{k}.")
            return out
        if isinstance(d, list | tuple):
            return [clean(v, where) for v in d]
        return d

    text = tomli_w.dumps(clean(to_dict(cfg)))
    # One line for an array of plain values (tomli_w writes one value a line).
    text = _ARRAY.sub(lambda m: "[" + ", ".join(re.findall(r"^\s+(.+),$", m[1], re.M)) + "]", text)
    return text, unset


def _configuration(run, cfg) -> dict | None:
    """The configuration as TOML, its unset keys and the provenance rows (label, cell)."""
    if cfg is None:
        return None
    text, unset = _toml(cfg)
    meta = run.meta if run is not None else {}
    prov = []
    for key in ("started", "updated"):
        if meta.get(key):
            prov.append((key, _cell(f"meta.{key}", meta[key])))
    git = meta.get("git") or {}
    if git.get("commit"):
        dirty = " (uncommitted changes)" if git.get("dirty") else ""
        prov.append(("git commit", _cell("meta.git", git["commit"] + dirty)))
    for name, version in (meta.get("versions") or {}).items():
        prov.append((name, _cell(f"meta.versions.{name}", version)))
    return {"toml": text, "unset": ", ".join(unset), "provenance": prov}


@functools.cache
def _environment():
    """The Jinja2 environment of the page's template (loaded once)."""
    import jinja2

    return jinja2.Environment(
        loader=jinja2.PackageLoader("comanwalk.figures", "templates"),
        # Every value the template inserts is HTML-escaped (text and attributes alike), so a
        # run directory or a note named like markup shows as text. Nothing is marked safe:
        # the only pre-built fragments, the images' data: URIs, are base64 text
        # ("data:image/png;base64,", A-Z a-z 0-9 + / =) that escaping leaves as it is.
        autoescape=True,
        undefined=jinja2.StrictUndefined,  # a misspelt name is an error, not an empty cell
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )


# --------------------------------------------------------------------------------------------
# Assembly
# --------------------------------------------------------------------------------------------


def _run_figures(run, rep: Report, filters, eps, min_samples, notes, say) -> list:
    """(name, title, PNG bytes, :class:`~comanwalk.figures.kit.FigureData`) of the run's
    figures and the Pareto figure (each said to ``say`` before it is drawn)."""
    from comanwalk.figures.landscape import plot_reward_landscape
    from comanwalk.figures.report import plot_pareto
    from comanwalk.figures.rundata import run_data
    from comanwalk.figures.search import plot_reward_vs_trial, plot_speed_vs_step

    out = []
    if run is None or rep.n_trials == 0:
        return out
    try:
        data = run_data(run)
    except ComanwalkError as exc:
        notes.append(f"no run figures: {exc}")
        data = None
    makers = []
    if data is not None:
        makers += [
            lambda: plot_reward_vs_trial(data),
            lambda: plot_reward_landscape(data, eps=eps, min_samples=min_samples),
            lambda: plot_speed_vs_step(data),
        ]
    if not rep.candidates.empty:
        makers.append(lambda: plot_pareto(rep, filters=filters))
    for k, make in enumerate(makers, start=1):
        say("drawing figure", k, len(makers))
        fd = make()
        out.append((fd.name, fd.title, _figure_png(fd.figure), fd))
    return out


def _plots(run, drawn) -> list:
    """The interactive plots (:mod:`comanwalk.figures.interactive`) of the landscape and
    the speed figures of ``drawn`` (:func:`_run_figures`), with the panels they drew."""
    from comanwalk.figures.interactive import landscape_plot, speed_plot
    from comanwalk.figures.rundata import run_data

    panels = {name: fd.panel for name, _, _, fd in drawn}
    if "reward_landscape" not in panels:
        return []
    data = run_data(run)
    return [
        landscape_plot(data, panels["reward_landscape"]),
        speed_plot(data, panels["speed_vs_step"]),
    ]


def _trial_data(run, extra_names) -> dict:
    from comanwalk.figures.interactive import trial_data

    if run is None:
        return {"columns": [], "rows": []}
    return trial_data(run.trials, extra_names)


def _strips(rep: Report, frames: int, which, say, notes) -> dict:
    """outcome → the snapshot strip of its best gait, for the outcomes of ``which``: a dict of
    ``src`` (the PNG as a data: URI), ``frames``, ``notes`` (what the re-simulation says of an
    older store, or ``""``) and ``mismatch`` (why it did not reproduce the stored trial, or
    ``""``); each step said to ``say``, prefixed with the strip's outcome:
    ``best walk (1/2): rendering frame 3/4``."""
    from comanwalk.figures.snapshots import snapshots_for_run

    out = {}
    if rep.summary is None:
        return out
    todo = [(o, g) for o, g in rep.summary.best_by_outcome.items() if o in which]
    with tempfile.TemporaryDirectory(prefix="comanwalk-report-") as tmp:
        for k, (outcome, g) in enumerate(todo, start=1):
            head = f"best {outcome} ({k}/{len(todo)})"

            def step(what, done=None, total=None, head=head):
                say(f"{head}: {what}", done, total)

            try:
                res = snapshots_for_run(
                    rep.run_dir,
                    trial=g.trial,
                    frames=frames,
                    out_dir=tmp,
                    width=SNAPSHOT_SIZE[0],
                    height=SNAPSHOT_SIZE[1],
                    progress=step,
                )
            except ComanwalkError as exc:
                notes.append(f"no snapshots of trial {g.trial} ({outcome}): {exc}")
                continue
            mismatch = ""
            if res.reproduced is False:
                mismatch = "; ".join(res.notes)
                notes.append(f"trial {g.trial}: " + "; ".join(res.notes))
            older = ""
            if res.reproduced and res.notes:  # an older store, checked on its outcome alone
                older = "; ".join(res.notes).capitalize()
            out[outcome] = {
                "src": _png(res.strip.read_bytes()),
                "frames": frames,
                "notes": older,
                "mismatch": mismatch,
            }
    return out


def _check(top: int, frames: int) -> None:
    from comanwalk.figures.snapshots import MAX_FRAMES

    if isinstance(top, bool) or not isinstance(top, int) or top < 1:
        raise UsageError(f"top must be a whole number ≥ 1, got {top!r}")
    if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= MAX_FRAMES:
        raise UsageError(f"frames must be a whole number from 1 to {MAX_FRAMES}, got {frames!r}")


def render_html_report(
    run_dir: str | Path,
    *,
    report: Report | None = None,
    criterion: str | None = None,
    max_speed_error_mps: float | None = None,
    top: int = 10,
    snapshots: bool = True,
    frames: int = DEFAULT_FRAMES,
    snapshot_outcomes: Sequence[str] = STABLE_OUTCOMES,
    notes: list[str] | None = None,
    filters: list[str] | None = None,
    eps: float = 0.08,
    min_samples: int = 1,
    progress: Callable[..., None] | None = None,
) -> HtmlReport:
    """Build the report page of a run in memory (module docstring); nothing is written.

    Args:
        run_dir: the run directory.
        report: a :func:`~comanwalk.analysis.report.build_report` result to show (default:
            built here from ``criterion``, ``max_speed_error_mps``, ``eps``, ``min_samples``).
        criterion: the gaits ranked, ``"walking"`` (default) or ``"stable"``.
        max_speed_error_mps: rank only gaits with |V − V_d| at most this [m/s].
        top: rows of the ranking table.
        snapshots: render a snapshot strip of the best gait of each stable outcome
            (re-simulates them: a few seconds each); frames: frames per strip;
            snapshot_outcomes: the outcomes whose best gait gets a strip (default: every
            stable outcome, :data:`~comanwalk.outcome.criteria.STABLE_OUTCOMES`).
        notes, filters: the ranking's notes and the Pareto figure's (default: the report's;
            the command passes them with its flags' names).
        progress: told each slow step (:data:`comanwalk.runs.progress.StepReport`):
            ``progress("drawing figure", 2, 4)``, ``progress("best walk (1/2): re-simulating
            trial 79")``, ``progress("best walk (1/2): rendering frame", 3, 4)``; nothing is
            printed.

    Raises:
        UsageError: a bad ``top``, ``frames``, criterion or filter, an outcome of
            ``snapshot_outcomes`` that is not a stable one.
        StoreError: no such run, a corrupt store.
    """
    from comanwalk.runs.store import load_run

    _check(top, frames)
    which = tuple(snapshot_outcomes)
    bad = [o for o in which if o not in STABLE_OUTCOMES]
    if bad:
        raise UsageError(
            f"snapshot_outcomes must be among {', '.join(STABLE_OUTCOMES)}, got {bad[0]!r}"
        )
    rep = report
    if rep is None:
        rep = build_report(
            run_dir,
            criterion=criterion,
            max_speed_error_mps=max_speed_error_mps,
            eps=eps,
            min_samples=min_samples,
        )
    run = load_run(run_dir)
    cfg = run.config
    extra_names = list(cfg.gait.extra_parameters)
    page_notes: list[str] = []
    say = no_steps if progress is None else progress
    images = _run_figures(run, rep, filters, eps, min_samples, page_notes, say)
    plots = _plots(run, images)
    strips = _strips(rep, frames, which, say, page_notes) if snapshots else {}
    page = (
        _environment()
        .get_template(TEMPLATE)
        .render(
            generator=GENERATOR,
            version=_version(),
            run_dir=str(rep.run_dir),
            header=_header(rep, run, cfg),
            message=rep.message or "no trial yet",
            numbers=_numbers(rep, extra_names),
            extra_names=extra_names,
            foothold_unit=FOOTHOLD_UNIT,
            walking_rule=WALKING_RULE,
            outcome_words={o: w.meaning for o, w in WORDS.items()},
            speed=f"{rep.speed_mps:g}",
            figures=[
                {"name": name, "title": title, "src": _png(data)} for name, title, data, _ in images
            ],
            plots=plots,
            trial_data=_trial_data(run, extra_names),
            gaits=_gaits(rep, strips, extra_names),
            snapshot_outcomes=which if snapshots else (),
            ranking=_ranking(rep, rep.notes if notes is None else notes, top),
            criterion=rep.criterion,
            default_criterion=DEFAULT_CRITERION,
            clusters=_clusters(rep),
            configuration=_configuration(run, cfg),
            page_notes=page_notes,
        )
    )
    return HtmlReport(
        html=page,
        report=rep,
        figures=[name for name, _, _, _ in images],
        plots=[p.name for p in plots],
        snapshots={o: rep.summary.best_by_outcome[o].trial for o in strips},
        notes=page_notes,
    )


def _version() -> str:
    from comanwalk import __version__

    return __version__


def _ours(path: Path) -> bool:
    """Whether the file at ``path`` is a page this module wrote (its generator meta)."""
    try:
        head = path.read_bytes()[:4096].decode("utf-8", errors="replace")
    except OSError:
        return False
    return f'<meta name="generator" content="{html.escape(GENERATOR, quote=True)}">' in head


def write_html_report(
    run_dir: str | Path,
    out_dir: str | Path | None = None,
    **kwargs,
) -> HtmlReport:
    """Write the report page of a run to ``<out_dir>/report.html`` (:func:`render_html_report`
    builds it; the keywords are its own).

    Args:
        run_dir: the run directory.
        out_dir: where to write (default: the run directory; created if missing).

    Returns:
        The :class:`HtmlReport`, ``.path`` the file written.

    Raises:
        UsageError: ``out_dir`` is a file; a ``report.html`` there that comanwalk did not
            write (it is never replaced); the errors of :func:`render_html_report`.
    """
    from comanwalk.runs.store import atomic_write_bytes

    out_dir = Path(run_dir) if out_dir is None else Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"output {out_dir} exists and is not a directory")
    path = out_dir / REPORT_FILE
    if (path.exists() or path.is_symlink()) and not _ours(path):
        raise UsageError(f"{path} exists and was not written by comanwalk: not replaced")
    res = render_html_report(run_dir, **kwargs)
    if kwargs.get("progress") is not None:
        kwargs["progress"](f"writing {path.name} ({len(res.html.encode('utf-8')) / 1e6:.1f} MB)")
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, res.html.encode("utf-8"))
    res.path = path
    return res
