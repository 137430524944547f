"""One outcome reader, one vocabulary, one run summary (docs/design.md "Invariants").

Every module that counts a run's outcomes must count what the one reader
(:func:`comanwalk.outcome.criteria.outcomes`) gives. On a committed store the stored label and
the rule agree, so a module deriving outcomes a second time would go unnoticed there; the
test therefore also reads a copy whose stored labels differ from the rule on every stable
row (a label stands whatever rule wrote it), and a copy of an older schema, whose labels the
reader has to derive. Each module is asked through its public entry point, and what it says
is compared with the reader's counts as whole dicts.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from support import older_copy

from comanwalk.analysis import report, robustness
from comanwalk.figures import kit
from comanwalk.figures.rundata import RunData, load_run_data
from comanwalk.outcome import criteria
from comanwalk.outcome.criteria import OUTCOMES, STABLE_OUTCOMES, WORDS
from comanwalk.outcome.tally import tally
from comanwalk.runs import compare_table, learn, listing
from comanwalk.runs.columns import to_frame
from comanwalk.runs.gait_map import gait_map
from comanwalk.runs.store import TRIALS_FILE, load_run
from comanwalk.tools import reproduce, servos, walk_thresholds

RESULTS = Path(__file__).resolve().parents[2] / "results"
#: The Optuna mirror is an optional extra: its outcomes are compared when it is installed.
HAVE_OPTUNA = importlib.util.find_spec("optuna") is not None
#: A committed search with every stable outcome but ``stand`` (85 walk, 11 creep, 5 shuffle),
#: falls and infeasible plans.
SOURCE = RESULTS / "beyond" / "compensated" / "v0.05-seed1"


def _coarse(counts: dict[str, int]) -> dict[str, int]:
    """What the coarser summaries report, from full outcome counts."""
    return {
        "stable": sum(counts[k] for k in STABLE_OUTCOMES),
        "walking": counts["walk"],
        "fell": counts["fall"],
        "infeasible": counts["infeasible"],
        "not_run": counts["failed"] + counts["timeout"],
    }


def _present(counts: dict[str, int]) -> dict[str, int]:
    return {k: v for k, v in counts.items() if v}


def _summary_line(text: str) -> dict[str, int]:
    """The ``outcomes: 85 walk, 11 creep, …`` line of the learn summary as counts."""
    (line,) = [ln for ln in text.splitlines() if ln.startswith("outcomes: ")]
    return {k: int(n) for n, k in re.findall(r"(\d+) (\w+)", line)}


def what_each_module_says(run_dir: Path, tmp_path: Path) -> dict[str, dict]:
    """The outcome counts of one store as each module reports them (full counts, counts
    without zeros, or the coarse numbers of :func:`_coarse`, as the module has them)."""
    run = load_run(run_dir)
    df, cfg = run.trials, run.config
    v = cfg.run.speed_mps
    rows = df.to_dict("records")
    said: dict[str, dict] = {}
    rec = learn.summary_record(df, cfg)
    said["learn.summary_record"] = rec["outcomes"]
    said["learn.summary_record coarse"] = {"stable": rec["stable"], "walking": rec["walking"]}
    said["learn.summary"] = _summary_line(learn.summary(df, cfg))
    r = listing.run_row(run_dir)
    said["listing.run_row"] = {
        "stable": r["stable"],
        "walking": r["walking"],
        "fell": r["fell"],
        "infeasible": r["infeasible"],
        "not_run": r["failed"],
    }
    s = report.summarize_trials(df)
    said["report.summarize_trials"] = s.outcome_counts
    said["report.summarize_trials coarse"] = {
        "stable": s.n_stable,
        "walking": s.n_walking,
        "fell": s.n_fell,
        "infeasible": s.n_infeasible,
        "not_run": s.n_not_run,
    }
    rep = report.build_report(run_dir)
    said["report.build_report"] = {"stable": rep.n_stable, "walking": rep.n_walking}
    said["RunData.outcome_counts"] = load_run_data(run_dir).outcome_counts()
    said["RunData.stable"] = {"stable": int(load_run_data(run_dir).stable.sum())}
    said["servos.classify"] = servos.classify(df, v)["outcomes"]
    said["reproduce.summarize_run"] = reproduce.summarize_run(df, cfg.gait.bounds)["outcomes"]
    c = compare_table.run_summary(df, cfg)
    said["compare_table.run_summary"] = {"stable": c["n_stable"], "walking": c["n_walking"]}
    sweep = tmp_path / "sweep"
    shutil.copytree(run_dir, sweep / f"v{v:g}")
    e = gait_map(sweep, write=False).entries[0]
    said["gait_map"] = {"stable": e.n_stable, "walking": e.n_walking}
    said["walk_thresholds.counts"] = {"walking": walk_thresholds.counts(df)["candidates"]}
    said["criteria masks"] = {
        "stable": int(criteria.stable_mask(df).sum()),
        "walking": int(criteria.walking_mask(df).sum()),
    }
    said["criteria rows"] = criteria.outcome_counts(criteria.read_outcome(r) for r in rows)
    said["criteria.passes rows"] = {
        "stable": sum(criteria.passes(r, "stable") for r in rows),
        "walking": sum(criteria.passes(r, "walking") for r in rows),
    }
    verbs = [criteria.describe(r).split(" (")[0] for r in rows]
    said["criteria.describe"] = {o: verbs.count(WORDS[o].verb) for o in OUTCOMES}
    cells = [robustness.classify(r) for r in rows]
    said["robustness.classify"] = {c: cells.count(c) for c in robustness.OUTCOMES}
    said["columns.to_frame"] = criteria.outcome_counts(to_frame(rows)["outcome"])
    if not HAVE_OPTUNA:
        return said
    from comanwalk.runs.optuna_mirror import OptunaMirror, _outcomes

    mirror = OptunaMirror(f"sqlite:///{tmp_path / 'o.db'}", cfg, run_dir, emit_warnings=False)
    records = mirror._records(df)
    labels = _outcomes(records)
    attrs = [mirror._frozen(r, o, None).user_attrs for r, o in zip(records, labels, strict=True)]
    said["optuna_mirror"] = criteria.outcome_counts(a["outcome"] for a in attrs)
    said["optuna_mirror stable"] = {"stable": sum(a["stable"] for a in attrs)}
    return said


def what_each_module_should_say(counts: dict[str, int]) -> dict[str, dict]:
    """:func:`what_each_module_says` as the one reader's ``counts`` make it."""
    coarse = _coarse(counts)
    two = {k: coarse[k] for k in ("stable", "walking")}
    cells = {c: 0 for c in robustness.OUTCOMES}
    for o, n in counts.items():
        cells[robustness.classify({"outcome": o})] += n
    want = {
        "learn.summary_record": counts,
        "learn.summary_record coarse": two,
        "learn.summary": _present(counts),
        "listing.run_row": coarse,
        "report.summarize_trials": counts,
        "report.summarize_trials coarse": coarse,
        "report.build_report": two,
        "RunData.outcome_counts": counts,
        "RunData.stable": {"stable": coarse["stable"]},
        "servos.classify": _present(counts),
        "reproduce.summarize_run": _present(counts),
        "compare_table.run_summary": two,
        "gait_map": two,
        "walk_thresholds.counts": {"walking": counts["walk"] + counts["creep"]},
        "criteria masks": two,
        "criteria rows": counts,
        "criteria.passes rows": two,
        "criteria.describe": counts,
        "robustness.classify": cells,
        "columns.to_frame": counts,
    }
    if HAVE_OPTUNA:
        want["optuna_mirror"] = counts
        want["optuna_mirror stable"] = {"stable": coarse["stable"]}
    return want


def _relabelled_copy(src: Path, dst: Path) -> tuple[Path, np.ndarray]:
    """A copy of run ``src`` whose stored outcome of every stable row is another stable
    outcome than the one the rule gives (cycling through walk, creep, shuffle, stand), and
    those labels."""
    shutil.copytree(src, dst)
    table = pq.read_table(src / TRIALS_FILE)
    labels = np.array(table.column("outcome").to_pylist(), dtype=object)
    for k, i in enumerate(np.flatnonzero(np.isin(labels, STABLE_OUTCOMES))):
        new = STABLE_OUTCOMES[k % 4]
        labels[i] = new if new != labels[i] else STABLE_OUTCOMES[(k + 1) % 4]
    at = table.column_names.index("outcome")
    table = table.set_column(at, "outcome", pa.array(labels.tolist(), type=pa.string()))
    pq.write_table(table, dst / TRIALS_FILE)
    return dst, labels.astype(str)


def test_every_module_counts_relabelled_outcomes_as_the_one_reader_does(tmp_path):
    """Stored labels that today's rule would not give are what every module counts: a module
    that classified the rows again, or took stable from the fall bit, would count 85 walks
    where the store holds 4."""
    d, labels = _relabelled_copy(SOURCE, tmp_path / "v0.05-relabelled")
    df = load_run(d).trials
    derived = np.array([criteria.outcome_of(r) for r in df.to_dict("records")])
    stable = np.isin(labels, STABLE_OUTCOMES)
    assert (derived[stable] != labels[stable]).all()  # every stable row disagrees with the rule
    assert (derived[~stable] == labels[~stable]).all()
    counts = criteria.outcome_counts(criteria.outcomes(df))
    assert criteria.outcomes(df).tolist() == labels.tolist()
    assert counts == {
        "walk": 4,
        "creep": 45,
        "shuffle": 26,
        "stand": 26,
        "fall": 9,
        "infeasible": 10,
        "failed": 0,
        "timeout": 0,
    }
    assert what_each_module_says(d, tmp_path) == what_each_module_should_say(counts)


def test_every_module_counts_an_old_schema_store_as_the_one_reader_derives_it(tmp_path):
    """A schema-2 copy (no outcome, swing, speed or step-error columns): the reader labels it
    by the rules of its time (a stood trial shuffles when its swing load reached 1 N, creeps
    when a foot landed more than 1 cm off its foothold), and every module counts that."""
    d = older_copy(SOURCE, tmp_path / "v0.05-schema2", (1, 2, 3))
    run = load_run(d)
    assert "outcome" in run.filled and "swing_contact_fraction" in run.filled
    df = run.trials
    rows = df.to_dict("records")
    assert criteria.outcomes(df).tolist() == [criteria.outcome_of(r) for r in rows]
    counts = criteria.outcome_counts(criteria.outcomes(df))
    assert counts == {
        "walk": 11,
        "creep": 76,
        "shuffle": 14,
        "stand": 0,
        "fall": 9,
        "infeasible": 10,
        "failed": 0,
        "timeout": 0,
    }
    stood = (df["status"] == "ok") & ~df["fell"]
    assert counts["shuffle"] == int((stood & (df["max_swing_load_n"] >= 1.0)).sum())
    assert what_each_module_says(d, tmp_path) == what_each_module_should_say(counts)


def test_the_current_store_is_counted_alike_too(tmp_path):
    """The committed store itself: 85 walk, 11 creep, 5 shuffle, as its summary.json says."""
    counts = criteria.outcome_counts(criteria.outcomes(load_run(SOURCE).trials))
    assert _present(counts) == {"walk": 85, "creep": 11, "shuffle": 5, "fall": 9, "infeasible": 10}
    assert json.loads((SOURCE / "summary.json").read_text())["outcomes"] == counts
    assert what_each_module_says(SOURCE, tmp_path) == what_each_module_should_say(counts)


def test_a_table_of_status_and_fall_alone_reads_as_its_reward_bit():
    """Without a measure or a label the reader has the reward bit only (what a RunData made
    without outcomes holds): the status when not ok, else fall or stand; a status comanwalk
    does not write counts as failed."""
    status = np.array(["ok", "ok", "infeasible", "timeout", "failed", "lost"])
    fell = np.array([False, True, True, True, True, True])
    table = pd.DataFrame({"status": status, "fell": fell})
    want = ["stand", "fall", "infeasible", "timeout", "failed", "failed"]
    assert criteria.outcomes(table).tolist() == want
    z = np.zeros(6)
    run = RunData(
        run_dir=Path("."),
        trial=np.arange(1, 7),
        step=z,
        sway=z,
        reward=z,
        fallen=fell,
        status=status,
        speed=z,
        speed_mps=0.05,
        seed=1,
        c1=1.0,
        step_bounds=(0.0, 1.0),
        sway_bounds=(0.0, 1.0),
        n_rows=6,
    )
    assert run.outcome.tolist() == want
    assert run.stable.tolist() == [True, False, False, False, False, False]
    assert run.outcome_counts() == {**dict.fromkeys(OUTCOMES, 0), "stand": 1, "fall": 1,
                                    "infeasible": 1, "timeout": 1, "failed": 2}  # fmt: skip


def test_the_committed_summaries_hold_the_one_reader_s_counts():
    """Every committed summary.json of a learn run, and the campaigns' summaries of the
    reproduction and of the servo study, count the outcomes of their stores as the reader
    does (a file written by a summary that counted differently fails here)."""
    checked = 0
    for path in sorted(RESULTS.rglob("summary.json")):
        doc = json.loads(path.read_text())
        if "outcomes" in doc and (path.parent / TRIALS_FILE).exists():  # a learn run's
            counts = criteria.outcome_counts(criteria.outcomes(load_run(path.parent).trials))
            assert doc["outcomes"] == counts, path
            checked += 1
    assert checked == 30
    for root in reproduce.OUTS.values():
        runs = json.loads((root / "summary.json").read_text())["runs"]
        for name, entry in runs.items():
            got = tally(load_run(root / name).trials).present()
            assert entry["outcomes"] == got, f"{root.name}/{name}"
            checked += 1
    maps = json.loads((servos.OUT / "summary.json").read_text())["maps"]
    for servo, by_speed in maps.items():
        for speed, entry in by_speed.items():
            got = tally(load_run(RESULTS.parent / entry["store"]).trials).present()
            assert entry["outcomes"] == got, f"{servo} {speed}"
            checked += 1
    assert checked == 30 + 23 + 6  # learn runs, the two reproductions, the servo maps


def test_one_vocabulary_of_outcome_words():
    """The words of each outcome: one entry per outcome of OUTCOMES; the figures' markers are
    keyed by the same list, one different marker each, with the vocabulary's legend words;
    the robustness cells are the verbs of their groups; describe starts with the verb."""
    assert tuple(WORDS) == OUTCOMES
    assert len({w.verb for w in WORDS.values()}) == len(OUTCOMES)
    assert all(w.meaning.startswith(w.verb) for w in WORDS.values())
    assert tuple(kit.OUTCOME_MARKERS) == tuple(kit.OUTCOME_STYLE) == OUTCOMES
    assert len(set(kit.OUTCOME_MARKERS.values())) == len(OUTCOMES)
    assert {o: w for o, (_, w) in kit.OUTCOME_STYLE.items()} == {
        o: w.legend for o, w in WORDS.items()
    }
    assert robustness.OUTCOMES == ("walks", "creeps", "falls", "infeasible", "failed")
    cells = {o: robustness.classify({"outcome": o}) for o in OUTCOMES}
    assert cells == {
        "walk": "walks",
        "creep": "creeps",
        "shuffle": "creeps",
        "stand": "creeps",
        "fall": "falls",
        "infeasible": "infeasible",
        "failed": "failed",
        "timeout": "failed",
    }
    said = {o: criteria.describe({"outcome": o}) for o in OUTCOMES}
    assert said == {o: WORDS[o].verb for o in OUTCOMES}
