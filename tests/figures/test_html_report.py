"""Tests of comanwalk.figures.html_report (``comanwalk report RUN --html``): the page is read
back with html.parser and its numbers compared with those computed here from the store; the
images are decoded; nothing outside the file is referred to; the configuration round-trips.

The run read is tests/data/frozen-v0.05-seed1 (a copy of the committed v0.05-seed1 of before
the §5 rerun, kept for its mix of outcomes: one walk among creeps and shuffles); it is read,
never written: every page goes to a temporary directory.

What the page showed when it was built from Python strings (before the Jinja2 template) is
stored in tests/data/html_report_page.json (:data:`EXPECTED`, see :func:`page_digest`): the
template must show the same sections, headings, tables, values, images and text. Running this
file as a script writes that file again from the current code: do
it only for an intended change of what the page shows, and look at the diff (from the
repository: ``PYTHONPATH=.:tests python tests/figures/test_html_report.py``)."""

from __future__ import annotations

import base64
import io
import json
import math
import re
import tomllib
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from support import assert_one_line_error, invoke, merge, store_run, trial_row

from comanwalk import __version__
from comanwalk import config as cfgmod
from comanwalk.analysis.report import build_report
from comanwalk.errors import UsageError
from comanwalk.figures import html_report
from comanwalk.figures.html_report import (
    REPORT_FILE,
    render_html_report,
    write_html_report,
)
from comanwalk.runs.store import load_run

DATA = Path(__file__).resolve().parents[1] / "data"
RUN = DATA / "frozen-v0.05-seed1"
COMMITTED = Path(__file__).resolve().parents[2] / "results" / "reproduction"
#: What the pages of :data:`EXPECTED_PAGES` show (:func:`page_digest`), as the string-built
#: html_report of commit 9bb32fb rendered them.
EXPECTED = DATA / "html_report_page.json"
#: The pages of the committed run compared with :data:`EXPECTED`: name → render keywords.
EXPECTED_PAGES = {
    "walking": {"snapshots": False},
    "stable_top3": {"snapshots": False, "criterion": "stable", "top": 3},
}


class Page(HTMLParser):
    """What a test reads back from a page: data-key → (data-value, text), the images, every
    tag and the attributes that refer to something, the text of chosen elements, the
    ``<script>`` elements (their attributes and text) and the interactive plots (``plots``:
    name → the ``<svg>``'s attributes and its markers, each a dict of its attributes, its
    group's ``data-outcome`` and its ``<title>``)."""

    def __init__(self, text: str):
        super().__init__(convert_charrefs=True)
        self.values: dict[str, str | None] = {}
        self.texts: dict[str, str] = {}
        self.images: list[dict[str, str]] = []
        self.tags: list[str] = []
        self.refs: list[str] = []
        self.attributes: set[str] = set()
        self.scripts: list[dict] = []
        self.plots: dict[str, dict] = {}
        self.h1 = ""
        self._open: list[tuple[str, str | None]] = []
        self._plot: str | None = None
        self._group: str | None = None
        self._mark: dict | None = None
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        self.attributes |= set(a)
        for name in ("src", "href", "srcset", "action", "poster", "data", "xlink:href"):
            if name in a:
                self.refs.append(a[name])
        if tag == "img":
            self.images.append(a)
        if tag == "script":
            self.scripts.append({"attrs": a, "text": ""})
        if tag == "figure" and "data-plot" in a:
            self._plot = a["data-plot"]
            self.plots[self._plot] = {"svg": {}, "marks": [], "hulls": []}
        if tag == "svg" and self._plot is not None:
            self.plots[self._plot]["svg"] = a
        if tag == "g" and "data-outcome" in a:
            self._group = a["data-outcome"]
        if tag == "path" and "data-trial" in a and self._plot is not None:
            self._mark = {**a, "outcome": self._group, "title": ""}
            self.plots[self._plot]["marks"].append(self._mark)
        if tag == "path" and a.get("class") == "hull" and self._plot is not None:
            self.plots[self._plot]["hulls"].append(a)
        if "data-key" in a:
            self.values[a["data-key"]] = a.get("data-value")
        self._open.append((tag, a.get("data-key")))

    def handle_endtag(self, tag):
        if tag == "figure":
            self._plot = None
        if tag == "g":
            self._group = None
        if tag == "path":
            self._mark = None
        while self._open:
            t, _ = self._open.pop()
            if t == tag:
                break

    def handle_data(self, data):
        if self._open and self._open[-1][0] == "script":
            self.scripts[-1]["text"] += data
            return
        if self._mark is not None and self._open and self._open[-1][0] == "title":
            self._mark["title"] += data
        for _tag, key in self._open:
            if key is not None:
                self.texts[key] = self.texts.get(key, "") + data
        if any(t == "h1" for t, _ in self._open):
            self.h1 += data

    def json(self, element_id: str):
        """The JSON of the ``<script id=element_id>``."""
        (script,) = [x for x in self.scripts if x["attrs"].get("id") == element_id]
        return json.loads(script["text"])


class Digest(HTMLParser):
    """What a reader sees on a page, whatever the layout of its markup (the line breaks
    between elements, how a quote is escaped): the title, the element ids in order, the
    headings, every table (its class, head, and rows of [text, data-key, data-value, class]
    cells), every data-key element as [key, data-value, text], the images' attributes (the
    PNG itself as its data: prefix), the links and the rest of the visible text, each text
    node with its runs of white space made one space. The configuration's TOML is left out
    (``{config_toml}``: it follows the current schema; compared with ``_toml`` instead), and
    so are the trials' JSON and the inside of the interactive plots, which the tests compare
    with the store number by number; of each plot the digest keeps (``plots``) its name, its
    markers per outcome group in drawing order, its hulls' count and its texts (ticks, axis
    labels, legend)."""

    def __init__(self, text: str):
        super().__init__(convert_charrefs=True)
        self.out: dict = {"title": "", "ids": [], "headings": [], "tables": [], "values": []}
        self.out.update(images=[], links=[], text=[], plots=[])
        self._svg: dict | None = None
        self._open: list[str] = []
        self._keyed: list[list] = []  # [tag, key, value, text] of the open data-key elements
        self._table: dict | None = None
        self._row: dict | None = None
        self._cell: list | None = None
        self._heading: list | None = None
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag not in ("meta", "img", "br"):  # void elements never close
            self._open.append(tag)
        if self._svg is not None:
            if tag == "g" and "data-outcome" in a:
                self._svg["groups"].append([a["data-outcome"], 0])
            elif tag == "path" and "data-trial" in a:
                self._svg["groups"][-1][1] += 1
            elif tag == "path" and a.get("class") == "hull":
                self._svg["hulls"] += 1
            return
        if tag == "svg":
            self._svg = {"label": a.get("aria-label"), "groups": [], "hulls": 0, "text": []}
            return
        if "id" in a:
            self.out["ids"].append(a["id"])
        if tag == "a" and "href" in a:
            self.out["links"].append(a["href"])
        if tag == "img":
            img = dict(sorted(a.items()))
            img["src"] = img["src"].partition(",")[0]
            self.out["images"].append(img)
        if "data-key" in a:
            self._keyed.append([tag, a["data-key"], a.get("data-value"), ""])
        if tag in ("h1", "h2", "h3"):
            self._heading = [tag, ""]
        if tag == "table":
            self._table = {"class": a.get("class"), "head": [], "rows": []}
        elif tag == "tr":
            self._row = {"class": a.get("class"), "cells": []}
        elif tag in ("td", "th"):
            self._cell = ["", a.get("data-key"), a.get("data-value"), a.get("class")]

    def handle_endtag(self, tag):
        while self._open and self._open.pop() != tag:
            pass
        if tag == "svg" and self._svg is not None:
            self.out["plots"].append(self._svg)
            self._svg = None
        if self._svg is not None:
            return
        if self._keyed and self._keyed[-1][0] == tag:
            _, key, value, text = self._keyed.pop()
            self.out["values"].append([key, value, text])
        if tag in ("h1", "h2", "h3") and self._heading is not None:
            self.out["headings"].append(self._heading)
            self._heading = None
        if tag == "th" and self._cell is not None:
            self._table["head"].append(self._cell[0])
            self._cell = None
        elif tag == "td" and self._cell is not None:
            self._row["cells"].append(self._cell)
            self._cell = None
        elif tag == "tr" and self._row is not None:
            if self._row["cells"]:
                self._table["rows"].append(self._row)
            self._row = None
        elif tag == "table" and self._table is not None:
            self.out["tables"].append(self._table)
            self._table = None

    def handle_data(self, data):
        if "style" in self._open or "script" in self._open:
            return
        if self._svg is not None:
            if "title" not in self._open and data.strip():  # a tooltip is a marker's
                self._svg["text"].append(re.sub(r"\s+", " ", data))
            return
        if "pre" in self._open:
            data = "{config_toml}"
        elif not data.strip():
            return
        text = re.sub(r"\s+", " ", data)
        if "title" in self._open:
            self.out["title"] += text
            return
        for keyed in self._keyed:
            keyed[3] += text
        if self._heading is not None:
            self._heading[1] += text
        if self._cell is not None:
            self._cell[0] += text
        elif self._table is None:
            self.out["text"].append(text)


def page_digest(page: str) -> dict:
    """:class:`Digest` of a page of :data:`RUN`, its path and comanwalk's version replaced
    by ``{run}`` and ``{version}`` (what changes with the checkout, not with the page)."""
    page = page.replace(str(RUN), "{run}").replace(f"(comanwalk {__version__})", "({version})")
    return Digest(page).out


def write_expected() -> None:
    """Write :data:`EXPECTED` from the current code (the module docstring says when)."""
    doc = {
        "about": "What the pages of tests/data/frozen-v0.05-seed1 show (tests/figures/"
        "test_html_report.py: page_digest, EXPECTED_PAGES); first written from the "
        "string-built comanwalk/figures/html_report.py of commit 9bb32fb, before the page "
        "moved to a Jinja2 template; written again when the page gained its section "
        "'Explore the trials' (issue 27: the landscape and the speed figure as inline SVG "
        "with a tooltip per trial, the trials' JSON, the nav link; the digest keeps a "
        "summary of each plot in 'plots') and the captions of the reward and speed "
        "figures named their outcome markers. Nothing else changed.",
        "pages": {
            name: page_digest(render_html_report(RUN, **kw).html)
            for name, kw in EXPECTED_PAGES.items()
        },
    }
    EXPECTED.write_text(_json_lines(doc) + "\n", encoding="utf-8")


def _json_lines(v, pad: str = "") -> str:
    """JSON with one line per table row, image or value (a diff shows what changed)."""
    flat = json.dumps(v, ensure_ascii=False)
    if not isinstance(v, dict | list) or len(flat) + len(pad) <= 100:
        return flat
    inner = pad + " "
    if isinstance(v, dict):
        items = [f"{inner}{json.dumps(k)}: {_json_lines(x, inner)}" for k, x in v.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    return "[\n" + ",\n".join(inner + _json_lines(x, inner) for x in v) + "\n" + pad + "]"


@pytest.fixture(scope="module")
def committed():
    """The page of the committed run, without snapshots (read from the store alone)."""
    res = render_html_report(RUN, snapshots=False)
    return res, Page(res.html)


def floats(value: str) -> list[float]:
    return [float(v) for v in value.split(",")]


# --------------------------------------------------------------------------------------------
# The numbers
# --------------------------------------------------------------------------------------------


def test_headline_numbers_are_those_of_the_store(committed):
    """Every count and gait of the page, against pandas on trials.parquet."""
    _, page = committed
    v = page.values
    df = load_run(RUN).trials
    oc = df["outcome"].astype(str)
    stable = (~df["fell"].astype(bool)) & (df["status"] == "ok")
    walk = oc == "walk"
    assert int(v["n_trials"]) == len(df) == 120
    assert int(v["n_stable"]) == int(stable.sum()) == 59
    assert int(v["n_walking"]) == int(walk.sum()) == 1
    assert int(v["n_fell"]) == int((oc == "fall").sum()) == 60
    assert int(v["n_infeasible"]) == int((oc == "infeasible").sum()) == 1
    assert int(v["n_not_run"]) == int(oc.isin(["failed", "timeout"]).sum())
    for name, n in oc.value_counts().items():
        assert int(v[f"outcome.{name}"]) == n
    assert int(v["last_fall_trial"]) == int(df.loc[oc == "fall", "trial"].max())

    def first(frame, by, ascending):
        return frame.sort_values([by, "trial"], ascending=[ascending, True]).iloc[0]

    err = (df["speed_mps"] - df["desired_speed_mps"]).abs()
    best = first(df, "reward", False)
    fastest_walk = first(df[walk], "speed_mps", False)
    fastest_stable = first(df[stable], "speed_mps", False)
    nearest = first(df[walk].assign(err=err[walk]), "err", True)
    for key, row in (
        ("best", best),
        ("fastest_walking", fastest_walk),
        ("fastest_stable", fastest_stable),
        ("nearest_walking", nearest),
    ):
        assert int(v[f"{key}.trial"]) == int(row["trial"]), key
        assert page.texts[f"{key}.outcome"] == row["outcome"]
        assert float(v[f"{key}.step_size_m"]) == row["step_size_m"]
        assert float(v[f"{key}.lateral_sway_m"]) == row["lateral_sway_m"]
        assert float(v[f"{key}.speed_mps"]) == row["speed_mps"]
        assert float(v[f"{key}.speed_error_mps"]) == pytest.approx(
            abs(row["speed_mps"] - row["desired_speed_mps"]), abs=1e-15
        )
        assert float(v[f"{key}.reward"]) == row["reward"]
        # The shown text is the value rounded (SI units in the column heads).
        assert page.texts[f"{key}.speed_mps"] == f"{row['speed_mps']:.4f}"
    assert (int(best["trial"]), best["outcome"]) == (118, "shuffle")
    assert int(fastest_walk["trial"]) == 19
    for key, mask in (("stable", stable), ("walking", walk)):
        steps = df.loc[mask, "step_size_m"]
        sways = df.loc[mask, "lateral_sway_m"]
        assert floats(v[f"{key}_step_range_m"]) == [steps.min(), steps.max()]
        assert floats(v[f"{key}_sway_range_m"]) == [sways.min(), sways.max()]
    # The reproduction script's own summary of the same run agrees.
    from comanwalk.tools.reproduce import summarize_run

    run = load_run(RUN)
    doc = json.loads(json.dumps(summarize_run(run.trials, run.config.gait.bounds)))
    assert floats(v["stable_step_range_m"]) == pytest.approx(doc["stable_step_range_m"])
    assert int(v["best.trial"]) == doc["best"]["trial"]


def test_the_foothold_error_is_shown_in_millimetres_as_the_text_report_prints_it(committed):
    """One unit for a person: the page's foothold column is in mm (1 decimal), the same
    number as ``comanwalk report``'s foothold_mm column; data-value keeps the store's metres."""
    from comanwalk.analysis.report import format_table

    res, page = committed
    heads = re.findall(r"<th>([^<]*foothold[^<]*)</th>", res.html)
    assert heads and set(heads) == {"foothold error [mm]"}  # the gait tables and the ranking
    rep = build_report(RUN)
    row = rep.candidates.iloc[0]
    table = format_table(rep.candidates).splitlines()
    col = table[0].split().index("foothold_mm")
    assert float(page.values["rank1.foothold_error_m"]) == row["foothold_error_m"]  # [m]
    shown = page.texts["rank1.foothold_error_m"]
    assert shown == f"{row['foothold_error_m'] * 1e3:.1f}" == table[1].split()[col]
    assert 1.0 < float(shown) < 50.0  # millimetres, not metres (0.00x)
    df = load_run(RUN).trials.set_index("trial")
    best = int(page.values["best.trial"])
    assert page.texts["best.foothold_error_m"] == f"{df.loc[best, 'foothold_error_m'] * 1e3:.1f}"


def test_best_gait_of_each_outcome_is_the_largest_reward_of_that_outcome(committed):
    _, page = committed
    df = load_run(RUN).trials
    shown = {k.split(".")[0][5:] for k in page.values if k.startswith("best_")}
    assert shown == {"walk", "creep", "shuffle"}  # the stable outcomes of this run
    for outcome in shown:
        rows = df[df["outcome"] == outcome].sort_values(["reward", "trial"], ascending=[0, 1])
        assert int(page.values[f"best_{outcome}.trial"]) == int(rows.iloc[0]["trial"])
        assert float(page.values[f"best_{outcome}.reward"]) == rows.iloc[0]["reward"]


def test_ranking_and_clusters_are_those_of_build_report(committed):
    res, page = committed
    v = page.values
    rep = build_report(RUN)
    assert res.report.criterion == "walking"
    cand = rep.candidates
    assert int(v["n_ranked"]) == len(cand) == 1  # the one walking gait of the run
    assert int(v["rank1.trial"]) == 19 and page.texts["rank1.outcome"] == "walk"
    assert float(v["rank1.cost_of_transport"]) == cand.iloc[0]["cost_of_transport"]
    assert "rank2.trial" not in v
    assert v["front_trials"] == "19"
    assert len(rep.clusters) == 4
    for c in rep.clusters:
        k = f"C{c.label}"
        assert int(v[f"{k}.size"]) == c.size
        assert floats(v[f"{k}.step_range_m"]) == list(c.step_range_m)
        assert floats(v[f"{k}.sway_range_m"]) == list(c.sway_range_m)
        assert float(v[f"{k}.best_reward"]) == c.best_reward
        expect = "none" if c.best_trial is None else str(c.best_trial)
        assert v[f"{k}.best_trial"] == expect
    assert sum(int(v[f"C{c.label}.size"]) for c in rep.clusters) == int(v["n_stable"])
    # Every stable gait: the cheapest is a creep, and the page ranks 59 - 1 (no CoT) of them.
    every = render_html_report(RUN, criterion="stable", snapshots=False, top=3)
    p = Page(every.html)
    assert int(p.values["n_ranked"]) == len(build_report(RUN, criterion="stable").candidates)
    assert p.texts["rank1.outcome"] == "creep" and "rank4.trial" not in p.values


def test_the_configuration_is_the_run_s_and_reads_back(committed):
    _, page = committed
    text = page.texts["config_toml"]
    run = load_run(RUN)
    back = cfgmod.from_dict(tomllib.loads(text))
    assert cfgmod.comparable(back, ()) == cfgmod.comparable(run.config, ())
    assert "speed_mps = 0.05" in text and "seed = 1" in text
    assert page.texts["meta.versions.pybullet"] == run.meta["versions"]["pybullet"]


# --------------------------------------------------------------------------------------------
# Self-contained
# --------------------------------------------------------------------------------------------


def decode(src: str) -> Image.Image:
    head, _, data = src.partition(",")
    assert head == "data:image/png;base64"
    img = Image.open(io.BytesIO(base64.b64decode(data, validate=True)))
    img.load()
    return img


def test_figures_are_embedded_and_decode(committed):
    res, page = committed
    figs = {a["data-figure"]: decode(a["src"]) for a in page.images if "data-figure" in a}
    assert list(figs) == res.figures
    assert res.figures == ["reward_vs_trial", "reward_landscape", "speed_vs_step", "pareto"]
    for name, img in figs.items():
        assert img.format == "PNG" and img.width > 600 and img.height > 300, name
        colours = np.asarray(img.convert("RGB")).reshape(-1, 3)
        assert len(np.unique(colours[::7], axis=0)) > 50, name  # drawn, not blank
    assert all(a.get("alt") for a in page.images)
    assert not any("data-snapshot" in a for a in page.images)  # snapshots=False


def test_nothing_outside_the_file_is_referred_to(committed):
    """No address outside the page (no http(s) or ftp anywhere, no link, frame or object), no
    code: the one script is the trials' data as JSON, inline; every url() and anchor points
    at an element of the page (the colour bar's gradient, the sections)."""
    res, page = committed
    for ref in page.refs:
        assert ref.startswith(("data:image/png;base64,", "#")), ref[:60]
    assert not {"link", "iframe", "object", "embed", "base", "frame"} & set(page.tags)
    assert [x["attrs"] for x in page.scripts] == [
        {"type": "application/json", "id": "trial-data"}
    ]  # no src: nothing loaded, nothing run
    assert page.tags.count("script") == 1 and "src" not in page.scripts[0]["attrs"]
    assert re.search(r"(?i)\b(?:https?|ftp)://", res.html) is None
    assert re.search(r"(?i)\bon[a-z]+=", res.html) is None  # no event handler either
    assert "@import" not in res.html and "javascript:" not in res.html
    ids = set(re.findall(r'\bid="([^"]+)"', res.html))
    urls = re.findall(r"url\(([^)]*)\)", res.html)
    assert urls == ["#cbar-reward_landscape"] and urls[0][1:] in ids
    # Anchors point at sections of the page.
    assert {r[1:] for r in page.refs if r.startswith("#")} <= ids


def test_text_is_escaped(tmp_path, short_config):
    """A run directory named like markup shows as text, and adds no element."""
    name = 'run <b onclick="x">&amp; "q"'
    d = store_run(tmp_path / name, short_config, [trial_row(1), trial_row(2, fell=True)])
    res = render_html_report(d, snapshots=False)
    page = Page(res.html)
    assert page.h1 == f"comanwalk report \u2014 {name}"
    assert "onclick" not in page.attributes and "<b onclick" not in res.html
    assert page.texts["run_dir"] == str(d)


# --------------------------------------------------------------------------------------------
# The interactive plots and the trials' data
# --------------------------------------------------------------------------------------------


def test_the_page_embeds_every_stored_trial_as_json(committed):
    """The JSON of ``<script id="trial-data">``: one row per row of trials.parquet, in the
    store's order, the trial number, outcome, θ, V and reward exactly as stored."""
    from comanwalk.outcome.criteria import outcomes

    _, page = committed
    doc = page.json("trial-data")
    df = load_run(RUN).trials
    assert doc["columns"] == [
        "trial",
        "outcome",
        "step_size_m",
        "lateral_sway_m",
        "speed_mps",
        "reward",
    ]
    assert len(doc["rows"]) == len(df) == 120
    got = {c: [r[k] for r in doc["rows"]] for k, c in enumerate(doc["columns"])}
    assert got["trial"] == df["trial"].tolist()
    assert got["outcome"] == outcomes(df).tolist()
    for c in ("step_size_m", "lateral_sway_m", "speed_mps", "reward"):
        assert got[c] == df[c].tolist(), c  # full precision: the very floats
    assert got["outcome"].count("walk") == 1 and got["outcome"].count("creep") == 34


def test_the_trial_data_of_a_run_with_extra_parameters_and_gaps(tmp_path, short_config):
    """Extra searched parameters are columns after θ; a value that is not finite is null."""
    from comanwalk.figures.interactive import trial_data

    extra = {"gait": {"extra_parameters": ["swing_height_m"]}}
    cfg = cfgmod.from_dict(merge(cfgmod.to_dict(short_config), extra))
    rows = [trial_row(1, swing_height_m=0.03), trial_row(2, fell=True, swing_height_m=0.04)]
    rows[1]["speed_mps"] = math.nan
    d = store_run(tmp_path / "run", cfg, rows)
    page = Page(render_html_report(d, snapshots=False).html)
    doc = page.json("trial-data")
    assert doc["columns"][4] == "swing_height_m"
    assert [r[4] for r in doc["rows"]] == [0.03, 0.04]
    assert doc["rows"][1][5] is None  # the NaN speed
    assert doc == trial_data(load_run(d).trials, ["swing_height_m"])


def _translate(mark) -> tuple[float, float]:
    m = re.fullmatch(r"translate\(([-\d.]+) ([-\d.]+)\)", mark["transform"])
    return float(m[1]), float(m[2])


def _to_data(svg, px, py):
    """SVG coordinates → data, by the frame and limits the ``<svg>`` carries."""
    left, top, w, h = floats(svg["data-frame"])
    x0, x1 = floats(svg["data-xlim"])
    y0, y1 = floats(svg["data-ylim"])
    return x0 + (px - left) / w * (x1 - x0), y0 + (1 - (py - top) / h) * (y1 - y0)


def test_the_interactive_landscape_and_speed_plots_show_every_trial_where_it_is(committed):
    """Every plotted trial is one marker of the landscape at its θ, every stable trial one
    of the speed plot at (L, V), to the SVG's rounding (0.005 units); the tooltip names the
    trial, its outcome, θ, V and R as the store holds them; the walks come last (on top);
    the landscape fills the trials that stood by reward (viridis over the colour bar's
    limits), the speed plot by outcome."""
    import matplotlib as mpl

    from comanwalk.figures import kit
    from comanwalk.figures.landscape import plot_reward_landscape
    from comanwalk.figures.report import OUTCOME_COLOURS
    from comanwalk.outcome.criteria import outcomes

    res, page = committed
    assert res.plots == list(page.plots) == ["reward_landscape", "speed_vs_step"]
    trials = load_run(RUN).trials
    df = trials.assign(outcome=outcomes(trials)).set_index("trial")
    land, speed = page.plots["reward_landscape"], page.plots["speed_vs_step"]
    clim = plot_reward_landscape(RUN).panel.clim
    for name, plot, ycol in (("landscape", land, "lateral_sway_m"), ("speed", speed, "speed_mps")):
        svg = plot["svg"]
        _, _, w, h = floats(svg["data-frame"])
        x0, x1 = floats(svg["data-xlim"])
        y0, y1 = floats(svg["data-ylim"])
        tol_x, tol_y = 0.006 / w * (x1 - x0), 0.006 / h * (y1 - y0)
        trials = [int(m["data-trial"]) for m in plot["marks"]]
        assert len(trials) == len(set(trials)), name
        for m in plot["marks"]:
            t = int(m["data-trial"])
            row = df.loc[t]
            x, y = _to_data(svg, *_translate(m))
            assert abs(x - row["step_size_m"]) <= tol_x, (name, t)
            assert abs(y - row[ycol]) <= tol_y, (name, t)
            assert m["outcome"] == row["outcome"], (name, t)
            lines = m["title"].split("\n")
            assert lines[0] == f"trial {t}: {row['outcome']}"
            assert lines[1] == (
                f"\u03b8: L = {row['step_size_m']:.4f} m, A = {row['lateral_sway_m']:.4f} m"
            )
            assert lines[2] == f"V = {row['speed_mps']:.4f} m/s"
            assert lines[3] == f"R = {row['reward']:.1f} points"
        outcomes_drawn = [m["outcome"] for m in plot["marks"]]
        last = outcomes_drawn.index("walk")
        assert outcomes_drawn[last:] == ["walk"], name  # the one walk drawn last
    assert sorted(int(m["data-trial"]) for m in land["marks"]) == sorted(df.index)  # all 120
    stable = df.index[df["outcome"].isin(["walk", "creep", "shuffle", "stand"])]
    assert sorted(int(m["data-trial"]) for m in speed["marks"]) == sorted(stable)  # 59
    cmap = mpl.colormaps[kit.CMAP]
    norm = mpl.colors.Normalize(*clim)
    for m in land["marks"]:
        row = df.loc[int(m["data-trial"])]
        if row["outcome"] in ("walk", "creep", "shuffle", "stand"):
            assert m["fill"] == mpl.colors.to_hex(cmap(norm(row["reward"])))
    for m in speed["marks"]:
        assert m["fill"] == OUTCOME_COLOURS[m["outcome"]]
    # Each drawn hull of the landscape is an outline with its cluster as tooltip.
    assert len(land["hulls"]) == sum(
        len(b.hulls) for b in plot_reward_landscape(RUN).panel.drawn_boxes
    )


def test_the_interactive_plots_are_left_out_of_print_and_the_figures_kept(committed):
    """A print stylesheet hides what has class ``screen`` (the section of the interactive
    plots and its nav link); the PNG figures are outside it, so a printed page has them."""
    res, page = committed
    css = re.search(r"@media print\s*\{(.*?)\n\}", res.html, re.S)
    assert css and re.search(r"\.screen\s*\{\s*display:\s*none", css[1])
    section = re.search(r'<section id="explore"([^>]*)>(.*?)</section>', res.html, re.S)
    assert 'class="screen"' in section[1]
    assert "<img" not in section[2] and section[2].count("<svg") == 2
    figures = re.search(r'<section id="figures"[^>]*>(.*?)</section>', res.html, re.S)
    assert figures[1].count("<img") == 4 and "screen" not in figures[1]
    assert re.search(r'<a class="screen" href="#explore">', res.html)


def test_the_interactive_part_costs_a_few_hundred_bytes_a_trial():
    """The plots and the JSON of a 400-trial run (v0.15-seed2) add under 600 bytes a trial to
    the page (for comparison: an inlined plotly would add about 4.6 MB)."""
    run = COMMITTED / "v0.15-seed2"
    html = render_html_report(run, snapshots=False).html
    svg = sum(len(x.encode()) for x in re.findall(r"<svg.*?</svg>", html, re.S))
    data = re.search(r'<script type="application/json" id="trial-data">(.*?)</script>', html, re.S)
    n = len(load_run(run).trials)
    assert n == 400
    assert 100 * n < svg + len(data[1].encode()) < 600 * n


# --------------------------------------------------------------------------------------------
# The template: the page the strings built, deterministic, shipped
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(EXPECTED_PAGES))
def test_the_page_shows_what_the_string_built_page_showed(committed, name):
    """Sections, headings, every table cell with its data-key and data-value, the images,
    the links and the text: as tests/data/html_report_page.json stored them from the page
    of before the template (its markup's layout may differ, not what a reader sees)."""
    want = json.loads(EXPECTED.read_text(encoding="utf-8"))["pages"][name]
    kw = EXPECTED_PAGES[name]
    page = committed[0].html if kw == {"snapshots": False} else render_html_report(RUN, **kw).html
    got = page_digest(page)
    assert list(got) == list(want)
    for part in want:
        assert got[part] == want[part], part
    # The TOML left out of the digest is the run's configuration as _toml writes it.
    assert Page(page).texts["config_toml"] == html_report._toml(load_run(RUN).config)[0]


def test_the_embedded_images_are_the_figures_bytes(committed):
    """Each image's data: URI is the base64 of the figure's PNG as drawn, unchanged by the
    template's escaping (nothing is marked safe: the URI has no character to escape)."""
    from comanwalk.runs.progress import no_steps

    res, page = committed
    rep, run = build_report(RUN), load_run(RUN)
    drawn = html_report._run_figures(run, rep, None, 0.08, 1, [], no_steps)
    embedded = {a["data-figure"]: a["src"] for a in page.images}
    assert [n for n, _, _, _ in drawn] == list(embedded) == res.figures
    for name, _, png, _ in drawn:
        assert embedded[name] == "data:image/png;base64," + base64.b64encode(png).decode()


def test_the_same_store_gives_the_same_bytes(committed):
    assert render_html_report(RUN, snapshots=False).html == committed[0].html


def test_the_template_is_package_data_and_jinja2_a_dependency():
    """An installed comanwalk has its template: every file of comanwalk/figures/templates
    matches a package-data pattern of pyproject.toml, and jinja2 is a dependency."""
    import fnmatch
    from importlib.resources import files

    project = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    deps = [re.split(r"[<>=!~ ;\[]", d)[0].lower() for d in project["project"]["dependencies"]]
    assert "jinja2" in deps
    patterns = project["tool"]["setuptools"]["package-data"]["comanwalk.figures"]
    here = files("comanwalk.figures")
    shipped = sorted(p.name for p in here.joinpath("templates").iterdir() if p.is_file())
    assert {html_report.TEMPLATE, "report.css"} <= set(shipped)
    for name in shipped:
        assert any(fnmatch.fnmatch(f"templates/{name}", pat) for pat in patterns), name


# --------------------------------------------------------------------------------------------
# Snapshots (re-simulation)
# --------------------------------------------------------------------------------------------


def test_the_walking_gait_s_strip_is_a_reproduced_re_simulation(tmp_path):
    """Trial 19 of the committed run, re-simulated with its stored configuration (one strip,
    two frames: a few seconds)."""
    res = write_html_report(RUN, tmp_path, snapshots=True, frames=2, snapshot_outcomes=["walk"])
    assert res.snapshots == {"walk": 19} and res.notes == []
    page = Page(res.path.read_text())
    (strip,) = [a for a in page.images if "data-snapshot" in a]
    assert (strip["data-snapshot"], strip["data-trial"]) == ("walk", "19")
    img = np.asarray(decode(strip["src"]).convert("RGB")).astype(int)
    # Two frames side by side, the robot's blue legs in each half.
    legs = (img[:, :, 2] - img[:, :, 0]) > 40
    half = img.shape[1] // 2
    assert legs[:, :half].sum() > 500 and legs[:, half:].sum() > 500
    assert 'class="warn"' not in res.path.read_text()  # reproduced the stored trial
    assert sorted(p.name for p in tmp_path.iterdir()) == [REPORT_FILE]  # no stray strip


def test_a_strip_that_does_not_reproduce_the_store_says_so(tmp_path, short_config):
    """A stored reward that the re-simulation cannot give (1234.5) is flagged on the page."""
    d = store_run(tmp_path / "run", short_config, [trial_row(1, reward=1234.5)])
    res = render_html_report(d, frames=1)
    assert res.snapshots == {"walk": 1}
    assert len(res.notes) == 1 and "logged 1234.5" in res.notes[0]
    assert "The re-simulation did not reproduce the stored trial" in res.html


def test_each_slow_step_is_told_to_the_progress_callback(tmp_path, short_config):
    """The figures, the re-simulation and its frames, the file: in order, before each runs,
    through the callback (the library prints nothing)."""
    d = store_run(tmp_path / "run", short_config, [trial_row(1), trial_row(2, fell=True)])
    steps = []
    res = write_html_report(d, tmp_path / "o", frames=2, progress=lambda *s: steps.append(s))
    assert res.figures == ["reward_vs_trial", "reward_landscape", "speed_vs_step", "pareto"]
    assert res.snapshots == {"walk": 1}
    size_mb = len(res.path.read_bytes()) / 1e6
    assert steps == [
        *[("drawing figure", k, 4) for k in (1, 2, 3, 4)],
        ("best walk (1/1): re-simulating trial 1", None, None),
        ("best walk (1/1): rendering frame", 1, 2),
        ("best walk (1/1): rendering frame", 2, 2),
        ("best walk (1/1): writing snapshots_trial001.png", None, None),
        (f"writing report.html ({size_mb:.1f} MB)",),
    ]


# --------------------------------------------------------------------------------------------
# Files and the command
# --------------------------------------------------------------------------------------------


def test_command_writes_the_page_and_leaves_the_run_untouched(tmp_path):
    before = {p.name: p.stat().st_mtime_ns for p in RUN.iterdir()}
    out = tmp_path / "out"
    r = invoke("report", RUN, "--html", "--no-snapshots", "--out", out)
    assert r.exit_code == 0, r.output
    lines = r.stdout.strip().splitlines()
    assert lines[-1] == str(out / REPORT_FILE) and lines[-2] == str(out / "pareto.png")
    # What it was doing went to stderr, a line a step with the elapsed time; stdout holds
    # the ranking and the paths, as before.
    said = r.stderr.splitlines()
    assert [ln.split(" \u2026 | ")[0] for ln in said[:4]] == [
        f"report: drawing figure {k}/4" for k in (1, 2, 3, 4)
    ]
    assert re.fullmatch(
        r"report: writing report\.html \(\d+\.\d MB\) \u2026 \| \d+s elapsed", said[4]
    )
    assert re.fullmatch(r"report: done \| \d+s elapsed", said[5]) and len(said) == 6
    assert not any("report:" in ln or "elapsed" in ln for ln in r.stdout.splitlines())
    assert sorted(p.name for p in out.iterdir()) == ["pareto.png", REPORT_FILE]
    assert {p.name: p.stat().st_mtime_ns for p in RUN.iterdir()} == before
    page = Page((out / REPORT_FILE).read_text())
    # The notes on the page name the command's flags.
    notes = [t for k, t in page.texts.items() if k == "note"]
    assert notes and "--all-stable ranks them all" in notes[0]
    assert int(page.values["n_stable"]) == 59
    # Written again: the earlier page is comanwalk's own, so it is replaced.
    r = invoke("report", RUN, "--html", "--no-snapshots", "--out", out, "--all-stable")
    assert r.exit_code == 0, r.output
    assert "all stable gaits: 59" in (out / REPORT_FILE).read_text()


def test_a_report_html_comanwalk_did_not_write_is_never_replaced(tmp_path):
    mine = tmp_path / REPORT_FILE
    mine.write_text("<html>my notes</html>")
    r = invoke("report", RUN, "--html", "--no-snapshots", "--out", tmp_path)
    assert_one_line_error(r, "was not written by comanwalk: not replaced")
    assert mine.read_text() == "<html>my notes</html>"
    assert sorted(p.name for p in tmp_path.iterdir()) == [REPORT_FILE]  # nor pareto.png
    with pytest.raises(UsageError, match="not replaced"):
        write_html_report(RUN, tmp_path, snapshots=False)


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("--html", "--frames", "0"), ["--frames", "1 to 40"]),
        (("--html", "--frames", "41"), ["--frames"]),
        (("--frames", "3"), ["--frames", "--html"]),
    ],
)
def test_bad_options_are_one_line_exit_2(tmp_path, args, words):
    r = invoke("report", RUN, "--out", tmp_path / "o", *args)
    assert_one_line_error(r, *words)
    assert not (tmp_path / "o" / REPORT_FILE).exists()


def test_library_checks(tmp_path):
    with pytest.raises(UsageError, match="^snapshot_outcomes must be among"):
        render_html_report(RUN, snapshot_outcomes=["fall"])
    with pytest.raises(UsageError, match="^top must be"):
        render_html_report(RUN, top=0)
    (tmp_path / "file").write_text("x")
    with pytest.raises(UsageError, match="is not a directory"):
        write_html_report(RUN, tmp_path / "file", snapshots=False)


def test_runs_with_nothing_to_rank_still_get_a_page(tmp_path, short_config):
    empty = store_run(tmp_path / "empty", short_config, [])
    res = write_html_report(empty, tmp_path / "o1")
    page = Page(res.path.read_text())
    assert res.figures == [] and page.images == []
    assert "has no trial yet" in page.texts["message"]
    fallen = store_run(
        tmp_path / "fallen", short_config, [trial_row(1, fell=True, reward=math.exp(-0.25) * 1e3)]
    )
    res = write_html_report(fallen, tmp_path / "o2")
    page = Page(res.path.read_text())
    assert res.figures == ["reward_vs_trial", "reward_landscape", "speed_vs_step"]  # no Pareto
    assert int(page.values["n_fell"]) == 1 and int(page.values["n_stable"]) == 0
    assert page.values["fastest_walking.trial"] is None
    assert page.texts["fastest_walking.trial"] == "none"
    assert res.snapshots == {}  # no stable gait: nothing re-simulated


if __name__ == "__main__":
    write_expected()


def test_the_page_never_writes_a_negative_zero():
    """A creep's V of -0.00004 m/s is 0.0000 on the page and in its tooltips, as in the
    learn summary (``runs.progress.summary_number``)."""
    from comanwalk.figures import html_report, interactive

    assert html_report._num(-0.00004) == "0.0000" and html_report._num(-0.04) == "-0.0400"
    assert html_report._num(-0.0, 1, "mm") == "0.0 mm"
    assert interactive._num(-0.0004, 3) == "0.000" and interactive._num(-0.4, 3) == "-0.400"
