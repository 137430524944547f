"""``comanwalk report RUN_DIR --html``: the whole report of a run as one self-contained page.

:func:`write_html_report` writes ``report.html`` (:data:`REPORT_FILE`); :func:`render_html_report`
builds the same page in memory. The page needs nothing but itself: every image is a base64
PNG inside it, the style sheet is inline, no script, font or address outside the file is
referred to (it opens offline, can be mailed, attached to an issue or archived beside the
run). It holds, from the store alone unless said otherwise:

1. the run's headline numbers (:func:`comanwalk.analysis.report.summarize_trials`): the
   trials of each outcome, stable, walking, fell (simulated and fell), infeasible (never
   simulated), failed or timed out, the last physical fall, the best gait (largest reward),
   the fastest walking and stable gaits, the walking gait nearest V_d and each one's speed
   error |V − V_d|, the step-size and sway ranges of the stable and the walking gaits;
2. the run's figures (reward per trial, reward landscape, speed against step size, as
   ``comanwalk plot`` draws them) and the Pareto front of the ranked gaits
   (:func:`comanwalk.figures.report.plot_pareto`);
3. the best gait (largest reward) of each stable outcome — walk, creep, shuffle, stand —
   each with a strip of snapshots: the one part that is *re-simulated*
   (:func:`comanwalk.figures.snapshots.snapshots_for_run`, a few seconds per gait; skip it
   with ``snapshots=False``); a re-simulation that does not give the stored reward is said so
   under its strip;
4. the ranking by cost of transport (walking gaits unless ``criterion="stable"``), its
   Pareto front and the clusters of stable gaits (:func:`comanwalk.analysis.report.build_report`);
5. the resolved configuration as TOML and the run's provenance (``run.json``).

Every number a reader may check sits in a cell with a ``data-key`` (and, for a number, a
``data-value`` at full precision, in the store's SI unit: the key names it, e.g.
``best.foothold_error_m``), so that a script or a test can read the page back. The text shows
the foothold error in millimetres, as ``comanwalk report`` prints it (:data:`FOOTHOLD_UNIT`).
The slow steps (the figures, each re-simulation and its frames, the file) are told to an
optional ``progress`` callback; nothing is printed.
"""

from __future__ import annotations

import base64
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
from comanwalk.outcome.criteria import STABLE_OUTCOMES, WALKING_RULE
from comanwalk.runs.progress import no_steps

__all__ = [
    "DEFAULT_FRAMES",
    "GENERATOR",
    "REPORT_FILE",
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
#: Resolution of the embedded figures [dots per inch].
FIGURE_DPI = 120
#: The unit the page shows the foothold error in (its ``data-value`` stays in metres, the
#: store's unit): millimetres, as the text report's ``foothold_mm`` column and the walking
#: rule's tolerances say it.
FOOTHOLD_UNIT = "mm"
#: Size of each rendered snapshot frame [px] (the strip scales it to 2.3 in per frame).
SNAPSHOT_SIZE = (280, 350)

_FIGURE_CAPTIONS = {
    "reward_vs_trial": "Reward R(\u03b8) of every trial (Figs. 7/9 of the paper), the "
    "\u201cdid not fall\u201d line c\u2081 and the running best.",
    "reward_landscape": "The trials in the gait box, one marker per outcome, coloured by "
    "reward, with the clusters of stable gaits (Figs. 8/10).",
    "speed_vs_step": "Achieved speed V of the stable trials against step size L, the desired "
    "speed V_d as a dashed line.",
    "pareto": "Speed error |V \u2212 V_d| against cost of transport of the ranked gaits; the "
    "Pareto front is connected and labelled with its trial numbers.",
}

_OUTCOME_WORDS = {
    "walk": "walks: every foot lands on its planned foothold, the swing feet lift",
    "creep": "creeps: stands, but a foot lands off its planned foothold",
    "shuffle": "shuffles: stands, but a swing foot stays on the ground",
    "stand": "stands without taking steps",
}

_CSS = """
:root { --ink: #1d2330; --muted: #5b6372; --rule: #d9dde3; --band: #f4f6f8; --accent: #2c7a3f; }
* { box-sizing: border-box; }
body { margin: 0; color: var(--ink); background: #fff;
  font: 15px/1.45 system-ui, -apple-system, "Segoe UI", "DejaVu Sans", Arial, sans-serif; }
header { background: var(--band); border-bottom: 1px solid var(--rule); padding: 18px 32px 12px; }
header h1 { margin: 0 0 4px; font-size: 22px; }
header p { margin: 2px 0; color: var(--muted); }
nav { margin-top: 8px; font-size: 14px; }
nav a { color: var(--accent); margin-right: 14px; text-decoration: none; }
main { padding: 4px 32px 40px; max-width: 1400px; }
section { margin-top: 22px; }
h2 { font-size: 18px; border-bottom: 2px solid var(--rule); padding-bottom: 3px; }
h3 { font-size: 15px; margin: 18px 0 6px; }
table { border-collapse: collapse; margin: 6px 0 10px; font-size: 13.5px; }
th, td { border: 1px solid var(--rule); padding: 3px 8px; text-align: left; vertical-align: top; }
th { background: var(--band); font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.range { white-space: nowrap; }
tr.front td { background: #eef7f0; }
.grid { display: flex; flex-wrap: wrap; gap: 18px; }
.cards { display: flex; flex-wrap: wrap; gap: 10px; margin: 8px 0 4px; }
.card { border: 1px solid var(--rule); border-radius: 6px; padding: 6px 12px; min-width: 110px;
  background: var(--band); }
.card b { display: block; font-size: 22px; font-variant-numeric: tabular-nums; }
.card span { color: var(--muted); font-size: 12.5px; }
figure { margin: 0; flex: 1 1 560px; max-width: 680px; }
figure img { width: 100%; height: auto; border: 1px solid var(--rule); }
figure.strip { max-width: 940px; }
figure.strip img { width: 100%; }
figcaption { color: var(--muted); font-size: 13px; margin-top: 3px; }
.note { color: var(--muted); font-size: 13px; margin: 3px 0; }
.warn { color: #8a4b00; background: #fff6e5; border-left: 3px solid #e0a030; padding: 4px 8px; }
pre { background: var(--band); border: 1px solid var(--rule); padding: 10px 14px;
  font-size: 12.5px; overflow-x: auto; column-width: 24em; column-gap: 28px;
  column-rule: 1px solid var(--rule); }
footer { color: var(--muted); font-size: 12.5px; border-top: 1px solid var(--rule);
  padding: 10px 32px; }
"""


@dataclass
class HtmlReport:
    """What :func:`render_html_report` / :func:`write_html_report` produced.

    Attributes:
        html: the page; path: the file written (``None`` when only rendered).
        report: the :class:`~comanwalk.analysis.report.Report` it shows.
        figures: names of the embedded figures, in page order.
        snapshots: outcome → trial of each embedded snapshot strip.
        notes: what could not be shown, and re-simulations that did not reproduce the
            stored trial (the page says the same).
    """

    html: str
    report: Report
    path: Path | None = None
    figures: list[str] = field(default_factory=list)
    snapshots: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------------------------
# Small builders (every text goes through _e)
# --------------------------------------------------------------------------------------------


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def _num(v, digits: int = 4, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "\u2013"
    if isinstance(v, int | bool):
        text = str(int(v))
    else:
        text = f"{v:.{digits}f}"
    return f"{text} {unit}".rstrip()


def _mm(v) -> str:
    """A length [m] shown in millimetres, one decimal (the foothold error: the unit of the
    text report's ``foothold_mm`` column and of the walking rule's tolerances)."""
    if v is None or not math.isfinite(float(v)):
        return _num(None)
    return _num(float(v) * 1e3, 1)


def _cell(
    key: str | None, text: str, value=None, *, num: bool = False, cls: str = "", tag: str = "td"
) -> str:
    """A table cell; ``key`` becomes ``data-key``, ``value`` (full precision) ``data-value``."""
    attrs = []
    if key is not None:
        attrs.append(f'data-key="{_e(key)}"')
    if value is not None:
        attrs.append(f'data-value="{_e(_value(value))}"')
    if num or cls:
        attrs.append(f'class="{"num" if num else _e(cls)}"')
    return f"<{tag}{' ' if attrs else ''}{' '.join(attrs)}>{_e(text)}</{tag}>"


def _value(v) -> str:
    if isinstance(v, tuple | list):
        return ",".join(_value(x) for x in v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else "nan"
    return str(v)


def _table(head: list[str], rows: list[str], cls: str = "") -> str:
    th = "".join(f"<th>{_e(h)}</th>" for h in head)
    klass = f' class="{_e(cls)}"' if cls else ""
    return f"<table{klass}><thead><tr>{th}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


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
# Sections
# --------------------------------------------------------------------------------------------


SEP = " \u00b7 "
FRONT_ROW = '<tr class="front">'


def _header(rep: Report, run, cfg) -> str:
    meta = run.meta if run is not None else {}
    speed = f"V_d = {rep.speed_mps:g} m/s" if math.isfinite(rep.speed_mps) else "V_d unknown"
    servo = getattr(getattr(getattr(cfg, "sim", None), "actuators", None), "servo", None)
    bits = [speed, f"seed {rep.seed}", f"{rep.n_trials} trials"]
    if servo:
        bits.append(f"servo: {servo}")
    if meta.get("started"):
        bits.append(f"started {meta['started']}")
    nav = "".join(
        f'<a href="#{k}">{_e(v)}</a>'
        for k, v in (
            ("numbers", "Numbers"),
            ("figures", "Figures"),
            ("gaits", "Best gait of each outcome"),
            ("ranking", "Ranking"),
            ("clusters", "Clusters"),
            ("configuration", "Configuration"),
        )
    )
    return (
        f"<header><h1>comanwalk report \u2014 {_e(rep.run_dir.name or rep.run_dir)}</h1>"
        f"<p>{_e(SEP.join(bits))}</p>"
        f'<p data-key="run_dir">{_e(rep.run_dir)}</p><nav>{nav}</nav></header>'
    )


def _gait_row(role: str, key: str, g: GaitSummary | None, extra_names) -> str:
    if g is None:
        cells = [f"<td>{_e(role)}</td>", _cell(f"{key}.trial", "none")]
        cells += ["<td></td>"] * (8 + len(extra_names))
        return f"<tr>{''.join(cells)}</tr>"
    cells = [
        f"<td>{_e(role)}</td>",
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
    return f"<tr>{''.join(cells)}</tr>"


def _gait_head(extra_names) -> list[str]:
    return [
        "",
        "trial",
        "outcome",
        "step size L [m]",
        "lateral sway A [m]",
        *(f"{n}" for n in extra_names),
        "V [m/s]",
        "|V \u2212 V_d| [m/s]",
        "reward [points]",
        "cost of transport [\u2013]",
        f"foothold error [{FOOTHOLD_UNIT}]",
    ]


def _numbers(rep: Report, extra_names) -> str:
    s = rep.summary
    if s is None or s.n_trials == 0:
        return (
            '<section id="numbers"><h2>Numbers</h2>'
            f'<p data-key="message">{_e(rep.message or "no trial yet")}</p></section>'
        )
    cards = [
        ("n_trials", s.n_trials, "trials"),
        ("n_stable", s.n_stable, "stable (did not fall)"),
        ("n_walking", s.n_walking, "walking (outcome walk)"),
        ("n_fell", s.n_fell, "fell (simulated)"),
        ("n_infeasible", s.n_infeasible, "infeasible (not simulated)"),
        ("n_not_run", s.n_not_run, "failed or timed out"),
    ]
    card_html = "".join(
        f'<div class="card"><b data-key="{k}" data-value="{v}">{v}</b><span>{_e(w)}</span></div>'
        for k, v, w in cards
    )
    rows = [
        "<tr><td>outcomes</td><td>"
        + ", ".join(
            f'<span data-key="outcome.{k}" data-value="{n}">{n} {_e(k)}</span>'
            for k, n in s.outcome_counts.items()
            if n or k in ("walk", "fall")
        )
        + "</td></tr>",
        "<tr><td>last physical fall (trial)</td>"
        + _cell(
            "last_fall_trial",
            "none" if s.last_fall_trial is None else str(s.last_fall_trial),
            s.last_fall_trial if s.last_fall_trial is not None else "none",
        )
        + "</tr>",
    ]
    for key, label, r in (
        ("stable_step_range_m", "step sizes of the stable gaits", s.stable_step_range_m),
        ("walking_step_range_m", "step sizes of the walking gaits", s.walking_step_range_m),
        ("stable_sway_range_m", "lateral sways of the stable gaits", s.stable_sway_range_m),
        ("walking_sway_range_m", "lateral sways of the walking gaits", s.walking_sway_range_m),
    ):
        rows.append(
            f"<tr><td>{_e(label)}</td>"
            + _cell(key, _range_text(r), "none" if r is None else r)
            + "</tr>"
        )
    gaits = [
        _gait_row("best gait (largest reward)", "best", s.best, extra_names),
        _gait_row("highest walking speed", "fastest_walking", s.fastest_walking, extra_names),
        _gait_row(
            "walking gait nearest V_d (smallest speed error)",
            "nearest_walking",
            s.nearest_walking,
            extra_names,
        ),
        _gait_row("highest stable speed", "fastest_stable", s.fastest_stable, extra_names),
    ]
    return (
        '<section id="numbers"><h2>Numbers</h2>'
        f'<div class="cards">{card_html}</div>'
        f"{_table(['quantity', 'value'], rows)}"
        f"{_table(_gait_head(extra_names), gaits, 'gaits')}"
        f'<p class="note">Walking: {_e(WALKING_RULE)}. Fell counts the trials that were '
        "simulated and fell; an infeasible plan was refused by the planner and never "
        "simulated (the reward scores both as falls, eq. 4). Speed error: |V \u2212 V_d| "
        f"with V_d = {_e(f'{rep.speed_mps:g}')} m/s.</p></section>"
    )


def _figures_section(images: list[tuple[str, str, bytes]]) -> str:
    if not images:
        return '<section id="figures"><h2>Figures</h2><p>No figure: the run has no trial.</p>'
    items = "".join(
        f'<figure><img data-figure="{_e(name)}" alt="{_e(title)}" src="{_png(data)}">'
        f"<figcaption>{_e(_FIGURE_CAPTIONS.get(name, title))}</figcaption></figure>"
        for name, title, data in images
    )
    return f'<section id="figures"><h2>Figures</h2><div class="grid">{items}</div></section>'


def _gaits_section(rep: Report, strips: dict, extra_names, which: tuple) -> str:
    """The best gait of each stable outcome, with the strips of the outcomes of ``which``."""
    s = rep.summary
    if s is None or not s.best_by_outcome:
        return (
            '<section id="gaits"><h2>Best gait of each outcome</h2><p>No stable gait.</p></section>'
        )
    parts = ['<section id="gaits"><h2>Best gait of each outcome</h2>']
    parts.append(
        '<p class="note">The gait of the largest reward among the trials of each outcome '
        "the robot survived. The snapshots re-simulate the stored trial with the run's "
        "configuration; everything else on this page is read from the store.</p>"
    )
    for outcome, g in s.best_by_outcome.items():
        parts.append(f'<h3 id="gait-{_e(outcome)}">{_e(outcome)} \u2014 trial {g.trial}: ')
        parts.append(f"{_e(_OUTCOME_WORDS.get(outcome, outcome))}</h3>")
        parts.append(
            _table(
                _gait_head(extra_names),
                [_gait_row(f"best {outcome}", f"best_{outcome}", g, extra_names)],
                "gaits",
            )
        )
        strip = strips.get(outcome)
        if strip is not None:
            data, caption, warn = strip
            parts.append(
                f'<figure class="strip"><img data-snapshot="{_e(outcome)}" '
                f'data-trial="{g.trial}" alt="{_e(f"snapshots of trial {g.trial}")}" '
                f'src="{_png(data)}"><figcaption>{_e(caption)}</figcaption></figure>'
            )
            if warn:
                parts.append(f'<p class="warn">{_e(warn)}</p>')
        elif outcome in which:
            parts.append('<p class="warn">No snapshots: see the notes at the end.</p>')
    if not which:
        parts.append(
            '<p class="note">Snapshots were not rendered (--no-snapshots, or snapshots=False).</p>'
        )
    parts.append("</section>")
    return "".join(parts)


def _ranking_section(rep: Report, notes: list[str], top: int) -> str:
    what = "walking gaits" if rep.criterion == "walking" else "stable gaits"
    parts = [f'<section id="ranking"><h2>Ranking of the {_e(what)} by cost of transport</h2>']
    parts += [f'<p class="note" data-key="note">{_e(n)}</p>' for n in notes]
    if rep.message:
        parts.append(f'<p data-key="message">{_e(rep.message)}</p></section>')
        return "".join(parts)
    cand = rep.candidates
    extra = [c for c in cand.columns if c not in CANDIDATE_COLUMNS]
    head = [
        "rank",
        "trial",
        "outcome",
        "step size L [m]",
        "lateral sway A [m]",
        *extra,
        "V [m/s]",
        "|V \u2212 V_d| [m/s]",
        "energy [J]",
        "cost of transport [\u2013]",
        f"foothold error [{FOOTHOLD_UNIT}]",
        "cluster",
        "Pareto front",
    ]
    rows = []
    for rank, r in enumerate(cand.head(top).itertuples(index=False), start=1):
        k = f"rank{rank}"
        rows.append(
            (FRONT_ROW if r.pareto else "<tr>")
            + _cell(None, str(rank), num=True)
            + _cell(f"{k}.trial", str(r.trial), int(r.trial), num=True)
            + _cell(f"{k}.outcome", str(r.outcome))
            + _cell(f"{k}.step_size_m", _num(r.step_size_m), float(r.step_size_m), num=True)
            + _cell(
                f"{k}.lateral_sway_m", _num(r.lateral_sway_m), float(r.lateral_sway_m), num=True
            )
            + "".join(
                _cell(f"{k}.{c}", _num(getattr(r, c)), float(getattr(r, c)), num=True)
                for c in extra
            )
            + _cell(f"{k}.speed_mps", _num(r.speed_mps), float(r.speed_mps), num=True)
            + _cell(
                f"{k}.speed_error_mps",
                _num(r.speed_error_mps),
                float(r.speed_error_mps),
                num=True,
            )
            + _cell(f"{k}.energy_j", _num(r.energy_j, 1), float(r.energy_j), num=True)
            + _cell(
                f"{k}.cost_of_transport",
                _num(r.cost_of_transport, 3),
                float(r.cost_of_transport),
                num=True,
            )
            + _cell(
                f"{k}.foothold_error_m",
                _mm(r.foothold_error_m),
                float(r.foothold_error_m),
                num=True,
            )
            + _cell(f"{k}.cluster", f"C{r.cluster}" if r.cluster >= 0 else "\u2013")
            + _cell(f"{k}.pareto", "\u2605" if r.pareto else "", bool(r.pareto))
            + "</tr>"
        )
    n = len(cand)
    parts.append(
        f'<p>{n} {_e(what)} ranked (<span data-key="n_ranked" data-value="{n}">{n}</span>); '
        f"the {min(top, n)} cheapest:</p>"
    )
    parts.append(_table(head, rows, "ranking"))
    front = ", ".join(str(int(t)) for t in rep.front_trials)
    parts.append(
        "<p>Pareto front of |V \u2212 V_d| against cost of transport, by speed error: trials "
        f'<span data-key="front_trials" data-value="{_e(front)}">{_e(front)}</span>.</p>'
    )
    parts.append("</section>")
    return "".join(parts)


def _clusters_section(rep: Report) -> str:
    parts = ['<section id="clusters"><h2>Clusters of stable gaits</h2>']
    if not rep.clusters:
        parts.append("<p>No stable gait: no cluster.</p></section>")
        return "".join(parts)
    parts.append(
        '<p class="note">The clusters of all the stable trials, labelled as in the reward '
        "landscape (C0 holds the best reward). The cheapest candidate is the cluster's "
        "lowest cost of transport among the ranked gaits.</p>"
    )
    what = "walking" if rep.criterion == "walking" else "stable"
    head = [
        "cluster",
        "stable trials",
        "outcomes",
        "step sizes [m]",
        "lateral sways [m]",
        "best reward (trial)",
        f"cheapest {what} gait (trial)",
        "its cost of transport [\u2013]",
        "its |V \u2212 V_d| [m/s]",
    ]
    rows = []
    for c in rep.clusters:
        k = f"C{c.label}"
        mix = ", ".join(f"{n} {o}" for o, n in c.outcome_counts.items())
        rows.append(
            "<tr>"
            + _cell(f"{k}.label", k)
            + _cell(f"{k}.size", str(c.size), c.size, num=True)
            + _cell(f"{k}.outcomes", mix)
            + _cell(
                f"{k}.step_range_m", _range_text(c.step_range_m, ""), c.step_range_m, cls="range"
            )
            + _cell(
                f"{k}.sway_range_m", _range_text(c.sway_range_m, ""), c.sway_range_m, cls="range"
            )
            + _cell(
                f"{k}.best_reward",
                f"{_num(c.best_reward, 1)} ({c.best_reward_trial})",
                c.best_reward,
                num=True,
            )
            + _cell(
                f"{k}.best_trial",
                "none" if c.best_trial is None else str(c.best_trial),
                "none" if c.best_trial is None else c.best_trial,
                num=True,
            )
            + _cell(f"{k}.best_cot", _num(c.best_cot, 3), c.best_cot, num=True)
            + _cell(
                f"{k}.best_speed_error_mps",
                _num(c.best_speed_error_mps),
                c.best_speed_error_mps,
                num=True,
            )
            + "</tr>"
        )
    parts.append(_table(head, rows, "clusters"))
    parts.append("</section>")
    return "".join(parts)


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


def _config_section(run, cfg) -> str:
    parts = ['<section id="configuration"><h2>Configuration</h2>']
    if cfg is None:
        parts.append("<p>The run's configuration could not be read.</p></section>")
        return "".join(parts)
    text, unset = _toml(cfg)
    parts.append(
        '<p class="note">The run\'s stored configuration read into the current schema '
        "(settings added to comanwalk after the run take their defaults), as TOML: "
        "<code>comanwalk learn --config FILE</code> reads it back."
        + (f" Unset, so not written: {_e(', '.join(unset))}." if unset else "")
        + "</p>"
    )
    parts.append(f'<pre data-key="config_toml">{_e(text)}</pre>')
    meta = run.meta if run is not None else {}
    prov = []
    for key in ("started", "updated"):
        if meta.get(key):
            prov.append(f"<tr><td>{_e(key)}</td>{_cell(f'meta.{key}', meta[key])}</tr>")
    git = meta.get("git") or {}
    if git.get("commit"):
        dirty = " (uncommitted changes)" if git.get("dirty") else ""
        prov.append(f"<tr><td>git commit</td>{_cell('meta.git', git['commit'] + dirty)}</tr>")
    for name, version in (meta.get("versions") or {}).items():
        prov.append(f"<tr><td>{_e(name)}</td>{_cell(f'meta.versions.{name}', version)}</tr>")
    if prov:
        parts.append("<h3>Provenance (run.json)</h3>")
        parts.append(_table(["", "value"], prov))
    parts.append("</section>")
    return "".join(parts)


# --------------------------------------------------------------------------------------------
# Assembly
# --------------------------------------------------------------------------------------------


def _run_figures(run, rep: Report, filters, eps, min_samples, notes, say) -> list:
    """(name, title, PNG bytes) of the run's figures and the Pareto figure (each said to
    ``say`` before it is drawn)."""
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
        out.append((fd.name, fd.title, _figure_png(fd.figure)))
    return out


def _strips(rep: Report, frames: int, which, say, notes) -> dict:
    """outcome → (PNG bytes, caption, warning) of the snapshot strip of its best gait, for
    the outcomes of ``which`` (each step said to ``say``, prefixed with the strip's outcome:
    ``best walk (1/2): rendering frame 3/4``)."""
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
            warn = ""
            if res.reproduced is False:
                warn = "The re-simulation did not reproduce the stored trial: " + "; ".join(
                    res.notes
                )
                notes.append(f"trial {g.trial}: " + "; ".join(res.notes))
            caption = (
                f"Trial {g.trial} re-simulated, {frames} frame{'s' if frames != 1 else ''} "
                "spread over the walk (t from the start of the plan, x the pelvis position)."
            )
            if res.reproduced and res.notes:  # an older store, checked on its outcome alone
                caption += " " + "; ".join(res.notes).capitalize() + "."
            out[outcome] = (res.strip.read_bytes(), caption, warn)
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
    strips = _strips(rep, frames, which, say, page_notes) if snapshots else {}
    ranking_notes = rep.notes if notes is None else notes
    body = [
        _header(rep, run, cfg),
        "<main>",
        _numbers(rep, extra_names),
        _figures_section(images),
        _gaits_section(rep, strips, extra_names, which if snapshots else ()),
        _ranking_section(rep, ranking_notes, top),
        _clusters_section(rep),
        _config_section(run, cfg),
    ]
    if page_notes:
        body.append('<section id="notes"><h2>Notes</h2>')
        body += [f'<p class="warn" data-key="page_note">{_e(n)}</p>' for n in page_notes]
        body.append("</section>")
    body.append("</main>")
    body.append(
        f"<footer>Written by {_e(GENERATOR)} from {_e(rep.run_dir)} "
        f"(comanwalk {_e(_version())}). Criterion of the ranking: {_e(rep.criterion)}"
        f"{'' if rep.criterion != DEFAULT_CRITERION else ' (the default)'}.</footer>"
    )
    title = f"comanwalk report \u2014 {rep.run_dir.name or rep.run_dir}"
    page = (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        f'<meta name="generator" content="{_e(GENERATOR)}">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{_e(title)}</title><style>{_CSS}</style></head>"
        f"<body>{''.join(body)}</body></html>\n"
    )
    return HtmlReport(
        html=page,
        report=rep,
        figures=[name for name, _, _ in images],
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
