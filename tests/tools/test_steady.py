"""make steady's committed results: the summary recomputes from the stores, the document
quotes it, and a sample of the stride maps re-simulates bit for bit."""

import json

import numpy as np
import pytest

from comanwalk.analysis import floquet
from comanwalk.robot.model import PROJECT_DIR
from comanwalk.tools import steady

SUMMARY = PROJECT_DIR / steady.OUT / "summary.json"


def test_the_committed_summary_recomputes_from_its_stores_and_the_doc_quotes_it():
    record = json.loads(SUMMARY.read_text())
    again = json.loads(json.dumps(steady.summary()))
    for name in ("runs", "searches", "lengths"):
        assert again[name] == record[name], name
    for name, v in record["validation"].items():
        assert again["validation"][name]["error"] == pytest.approx(v["error"], abs=1e-9)
    assert steady.doc_tables(record) in steady.DOC.read_text()
    # seed 1 of every servo and speed is in it (the runs the stride maps are taken on), each
    # with every stable gait of its run walked again
    from comanwalk.outcome.criteria import stable_mask
    from comanwalk.runs.store import load_run

    for (servo, speed, seed), run in steady.RUNS.items():
        key = f"{servo} {speed} {seed}"
        if seed == 1:
            assert key in record["runs"], key
        if key in record["runs"]:
            trials = load_run(PROJECT_DIR / run).trials
            assert record["runs"][key]["stable"] == int(stable_mask(trials).sum()), key


def _stride_docs():
    out = []
    for run in steady.RUNS.values():
        out += sorted((PROJECT_DIR / run / "stride").glob("trial-*steps-*.json"))
    return [p for p in out if "-eps" not in p.name]


def test_each_stride_analysis_holds_what_its_jacobians_say():
    """The multipliers of every committed stride analysis are the eigenvalues of its stored
    Jacobian at the accepted step, and its verdict follows from them."""
    docs = _stride_docs()
    assert docs, "no committed stride analysis"
    for path in docs:
        doc = json.loads(path.read_text())
        if "multipliers" not in doc:
            assert doc["steady"] is False and doc["reason"]
            continue
        with np.load(path.with_suffix(".npz")) as f:
            jac = f[f"jacobian_eps{doc['estimate']['eps']:g}"]
        lam = floquet.multipliers(jac)
        stored = np.array([complex(*v) for v in doc["multipliers"]])
        assert floquet.spectrum_difference(lam, stored) < 1e-9, path.name
        outside = int((np.abs(stored) > 1).sum())
        assert doc["n_outside"] == outside
        steady_ = doc["periodic"] and doc["estimate"]["converged"] and outside == 0
        assert doc["steady"] == steady_


@pytest.mark.slow
def test_a_stride_map_image_re_simulates_bit_for_bit():
    """Two images of the first committed analysis with multipliers (coordinate 0, ±ε at
    its first step) simulated again: the stored images exactly."""
    from comanwalk import config as cfgmod
    from comanwalk.analysis.stride_map import _jobs
    from comanwalk.runs.jobs import execute
    from comanwalk.runs.store import load_run
    from comanwalk.runs.stride import MapImages
    from comanwalk.sim.stride import FullState, layout

    path = next(p for p in _stride_docs() if "multipliers" in json.loads(p.read_text()))
    doc = json.loads(path.read_text())
    run = PROJECT_DIR / doc["spec"]["run"]
    src = load_run(run, need_trials=True)
    row = src.trials[src.trials["trial"] == doc["spec"]["trial"]].iloc[0].to_dict()
    cfg = cfgmod.with_walk_length(src.config, doc["spec"]["n_steps"])
    eps = doc["estimate"]["eps_tried"][0]
    with np.load(path.with_name(path.stem + f"-eps{eps:g}.npz")) as f:
        plus, minus = f["plus"], f["minus"]
    # the section state: the walk captured again
    from comanwalk.runs.stride import SectionWalk

    steps = doc["sections"]
    names = src.config.gait.parameter_names
    speed = float(src.config.run.speed_mps)
    walk = execute(SectionWalk(tuple(steps)), _jobs(row, names, speed, [0])[0], cfg)
    here = FullState.from_dict(walk["states"][doc["section"]["index"]])
    assert here.k == doc["section"]["step"]
    lay = layout(here, cfg.sim.actuators.ki_nm_per_rad_s > 0, cfg.sim.actuators.drive == "voltage")
    assert list(lay.names) == doc["section"]["coordinates"]
    fn = MapImages(here.to_dict(), lay, doc["section"]["next_step"], eps)
    for seed, stored in ((0, plus[0]), (1, minus[0])):
        rec = execute(fn, _jobs(row, names, speed, [seed])[0], cfg)
        assert np.array_equal(np.array(rec["image"]), stored)


def test_the_figure_marks_each_stable_gait_by_its_longest_walk():
    """persistence.png's panels, read back: every trial of the run drawn, each stable gait
    once under the verdict of its 32-step walk, and the stride-map gaits as stars."""
    from comanwalk.figures.steady import plot_persistence
    from comanwalk.runs.store import load_run

    runs = [(k, PROJECT_DIR / r) for k, r in steady.RUNS.items() if k[2] == 1]
    data = plot_persistence([(str(k), d) for k, d in runs])
    for key, run in runs:
        panel = data.panels[str(key)]
        doc = json.loads((run / "verify" / "verify.json").read_text())
        assert len(panel.series["trials"]) == len(load_run(run).trials)
        longest = str(max(doc["steps"]))
        drawn = []
        for verdict in ("persists", "changes outcome", "falls"):
            ids = panel.series[verdict].ids.tolist()
            want = [g["trial"] for g in doc["gaits"] if g["walks"][longest]["verdict"] == verdict]
            assert ids == want
            drawn += ids
        assert sorted(drawn) == sorted(g["trial"] for g in doc["gaits"])
        starred = panel.series["steady"].ids.tolist() + panel.series["not steady"].ids.tolist()
        assert len(starred) == 3  # the three stride maps of the run (mid-stance)
