"""Tests of comanwalk.runs.campaigns: the committed results are complete by the registry's
own rule, its commands rebuild the stored configurations, and the runner skips, resumes,
stops, refuses and owes its derived steps as its docstring says."""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support import assert_one_line_error, invoke

from comanwalk.robot.model import PROJECT_DIR
from comanwalk.runs import campaigns
from comanwalk.runs.campaigns import CAMPAIGNS, Campaign, CampaignError, Output, Step

# ----------------------------------------------------------------------- the registry


def test_step_names_are_unique_and_outputs_are_made_once():
    seen: dict[str, str] = {}
    for c in CAMPAIGNS.values():
        names = [s.name for s in c.steps]
        assert len(names) == len(set(names)), c.name
        for s in c.steps:
            assert s.makes, (c.name, s.name)
            for o in s.makes:
                if o.path.startswith("docs/"):  # several campaigns write one document's parts
                    continue
                assert o.path not in seen, (o.path, seen.get(o.path), s.name)
                seen[o.path] = s.name


def test_the_committed_results_are_complete_by_the_registrys_rule():
    for c in CAMPAIGNS.values():
        assert campaigns.pending_steps(c) == [], c.name
        assert not c.marker().exists(), c.marker()


def test_a_finished_campaign_does_nothing_and_says_so():
    result = invoke("campaign", "reproduce", "--resume")
    assert result.exit_code == 0, result.stderr
    assert "all 27 steps complete; nothing to do" in result.stdout


def test_every_step_writes_inside_its_campaigns_directories():
    roots = {
        "reproduce": ("results/reproduction/", "results/beyond/compensated/", "docs/"),
        "beyond": ("results/beyond/", "results/reproduction/v0.05-seed1/"),
        "servos": ("results/beyond/servos/", "docs/"),
        "steady": ("results/reproduction/", "results/beyond/", "docs/"),
    }
    for name, c in CAMPAIGNS.items():
        for o in (o for s in c.steps for o in s.makes):
            assert o.path.startswith(roots[name]), (name, o.path)


def _sample_steps() -> list[tuple[str, Step]]:
    """One learn or grid step of each kind the registry writes: a paper search, the literal
    Algorithm 1 (--set, --batch), a drive grid (--set of booleans and floats), a link-servo
    search (--servo), a sensitivity grid (--servo and --set), an 8-step search (--steps)."""
    want = {
        "reproduce": ("paper-0.15-seed2", "literal-0.05", "drive-torque-measured"),
        "servos": ("search-link-seed1", "sensitivity-compensated-kp_250"),
        "steady": ("learn-0.15-3",),
    }
    return [(n, s) for n, names in want.items() for s in CAMPAIGNS[n].steps if s.name in names]


@pytest.mark.slow
@pytest.mark.parametrize("name,step", _sample_steps(), ids=lambda v: getattr(v, "name", v))
def test_a_steps_command_resumes_its_committed_store_and_changes_nothing(tmp_path, name, step):
    """The command rebuilds the stored configuration: ``learn``/``grid --resume`` refuse a
    store made with another one (a different seed, servo or setting), and on a complete
    store they simulate nothing, so its trials come back byte for byte."""
    out = step.argv[step.argv.index("--out") + 1]
    copy = tmp_path / out
    copy.mkdir(parents=True)
    for f in ("run.json", "trials.parquet"):
        shutil.copy(PROJECT_DIR / out / f, copy / f)
    for d in ("experiments",):
        shutil.copytree(PROJECT_DIR / d, tmp_path / d)
    before = (copy / "trials.parquet").read_bytes()
    argv = step.command(tmp_path)
    assert "--resume" in argv
    done = subprocess.run(
        [*argv, "--no-figures"] if step.argv[0] == "learn" else argv,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert (copy / "trials.parquet").read_bytes() == before


# -------------------------------------------------------------------------- the runner


def _touch_step(name: str, path: str, *, derived=False, group=None, code=0) -> Step:
    """A step that appends its name to log.txt, writes ``path`` and exits with ``code``."""
    return Step(
        name,
        (name, path, str(code)),
        (Output(path),),
        derived=derived,
        group=group,
        module="stepmod",
    )


STEPMOD = """
import sys, time
from pathlib import Path
name, path, code = sys.argv[1], sys.argv[2], int(sys.argv[3])
with open("log.txt", "a") as f:
    f.write(f"{name} start {time.monotonic()}\\n")
time.sleep(0.3)
if code == 0:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(name)
with open("log.txt", "a") as f:
    f.write(f"{name} end {time.monotonic()}\\n")
sys.exit(code)
"""


@pytest.fixture
def root(tmp_path):
    (tmp_path / "stepmod.py").write_text(STEPMOD)
    return tmp_path


def _log(root: Path) -> list[tuple[str, str, float]]:
    if not (root / "log.txt").exists():
        return []
    return [(n, what, float(t)) for n, what, t in (ln.split() for ln in (root / "log.txt").open())]


def _ran(root: Path) -> list[str]:
    return [n for n, what, _ in _log(root) if what == "start"]


def _campaign(fail: str | None = None) -> Campaign:
    def step(name, path, **kw):
        return _touch_step(name, path, code=3 if name == fail else 0, **kw)

    return Campaign(
        "toy",
        "a toy campaign",
        (
            step("a", "results/toy/a.txt"),
            step("b", "results/toy/b.txt"),
            step("summary", "results/toy/summary.txt", derived=True),
        ),
    )


def _run(c, root, **kw) -> tuple[int, str]:
    out = io.StringIO()
    rc = campaigns.run(c, root=root, stream=out, **kw)
    return rc, out.getvalue()


def test_runs_every_step_in_order_then_does_nothing(root):
    rc, text = _run(_campaign(), root)
    assert rc == 0 and _ran(root) == ["a", "b", "summary"]
    assert "3 of 3 steps to run" in text and "[3/3] summary" in text
    rc, text = _run(_campaign(), root, resume=True)
    assert rc == 0 and _ran(root) == ["a", "b", "summary"]  # nothing more
    assert "all 3 steps complete; nothing to do" in text


def test_refuses_to_start_over_existing_results_without_resume(root):
    (root / "results/toy").mkdir(parents=True)
    (root / "results/toy/b.txt").write_text("kept")
    with pytest.raises(CampaignError, match="results/toy/b.txt already holds results"):
        _run(_campaign(), root)
    assert _ran(root) == [] and (root / "results/toy/b.txt").read_text() == "kept"


def test_a_failing_step_stops_the_campaign_and_the_derived_steps_stay_owed(root):
    rc, text = _run(_campaign(fail="b"), root)
    assert rc == 3 and _ran(root) == ["a", "b"]
    assert "stopped at b (exit 3); rerun with --resume" in text
    assert _campaign().marker(root).exists()
    # The next invocation skips a, runs b and then the summary (owed since a ran).
    rc, _ = _run(_campaign(), root, resume=True)
    assert rc == 0 and _ran(root) == ["a", "b", "b", "summary"]
    assert not _campaign().marker(root).exists()


def test_derived_steps_run_again_when_an_earlier_step_ran(root):
    _run(_campaign(), root)
    (root / "results/toy/a.txt").unlink()  # a's output lost: a runs again, then the summary
    rc, _ = _run(_campaign(), root, resume=True)
    assert rc == 0 and _ran(root) == ["a", "b", "summary", "a", "summary"]


def test_owed_derived_steps_run_even_when_every_output_exists(root):
    _run(_campaign(), root)
    _campaign().marker(root).write_text("owed")  # an invocation killed after a step ran
    rc, _ = _run(_campaign(), root, resume=True)
    assert rc == 0 and _ran(root)[3:] == ["summary"]
    assert not _campaign().marker(root).exists()


def test_only_runs_the_named_steps_whatever_their_state(root):
    _run(_campaign(), root)
    rc, _ = _run(_campaign(), root, resume=True, only=["b"])
    assert rc == 0 and _ran(root)[3:] == ["b"]
    assert _campaign().marker(root).exists()  # b ran: the summary is owed
    with pytest.raises(CampaignError, match="no step 'z'"):
        _run(_campaign(), root, resume=True, only=["z"])


def test_steps_of_one_group_run_side_by_side(root):
    c = Campaign(
        "pair",
        "two side by side",
        (
            _touch_step("x", "results/pair/x.txt", group="g"),
            _touch_step("y", "results/pair/y.txt", group="g"),
        ),
    )
    t0 = time.monotonic()
    rc, _ = _run(c, root)
    assert rc == 0
    log = {(n, what): t for n, what, t in _log(root)}
    # each sleeps 0.3 s: both started before either ended
    assert max(log[("x", "start")], log[("y", "start")]) < min(log[("x", "end")], log[("y", "end")])
    assert time.monotonic() - t0 < 10


def test_store_completeness_follows_the_store_kind(tmp_path):
    import pandas as pd

    from comanwalk.runs.store import META_FORMAT, META_VERSION

    def store(meta: dict, rows: int, document: bool = True) -> Path:
        d = tmp_path / f"s{len(list(tmp_path.iterdir()))}"
        d.mkdir()
        head = {"format": META_FORMAT, "format_version": META_VERSION, "config": {}}
        head = head if document else {}
        (d / "run.json").write_text(json.dumps({**head, **meta}))
        pd.DataFrame({"trial": range(rows)}).to_parquet(d / "trials.parquet")
        return d

    assert campaigns.store_complete(store({"progress": {"finished": True}}, 3))
    assert not campaigns.store_complete(store({"progress": {"finished": False}}, 3))
    grid = {"grid": {"n_step": 2, "n_sway": 3}}
    assert campaigns.store_complete(store(grid, 6))
    assert not campaigns.store_complete(store(grid, 5))
    verify = {"verify": {"source_trials": [4, 9]}}
    assert campaigns.store_complete(store(verify, 2))
    assert not campaigns.store_complete(store(verify, 1))
    assert not campaigns.store_complete(tmp_path / "missing")
    # a run.json that is not a comanwalk run document (read by runs.store.read_meta)
    assert not campaigns.store_complete(store({"progress": {"finished": True}}, 3, False))


def test_a_learn_into_an_existing_store_resumes(tmp_path):
    step = Step("s", ("learn", "--out", "results/r", "--quiet"), (Output("results/r"),))
    assert "--resume" not in step.command(tmp_path)
    (tmp_path / "results/r").mkdir(parents=True)
    (tmp_path / "results/r/run.json").write_text("{}")
    assert step.command(tmp_path)[-1] == "--resume"
    assert step.command(tmp_path)[:3] == [sys.executable, "-m", "comanwalk"]


# -------------------------------------------------------------------------------- the CLI


def test_cli_errors_are_one_line():
    assert_one_line_error(invoke("campaign", "nope", "--resume"), "no campaign 'nope'", "steady")
    assert_one_line_error(invoke("campaign", "reproduce"), "already holds results", "pass --resume")
    assert_one_line_error(invoke("campaign"), "name a campaign")
    assert_one_line_error(invoke("campaign", "servos", "--only", "zz"), "no step 'zz'")


def test_cli_lists_the_campaigns_and_a_campaigns_steps():
    result = invoke("campaign", "--list")
    assert result.exit_code == 0
    assert [ln.split()[0] for ln in result.stdout.splitlines()] == list(CAMPAIGNS)
    result = invoke("campaign", "steady", "--list")
    head, lines = result.stdout.splitlines()[:2], result.stdout.splitlines()[2:]
    assert head[1] == "  reads the stores of: reproduce, servos"
    assert len(lines) == len(CAMPAIGNS["steady"].steps)
    assert all(ln.split()[0] == "complete" for ln in lines)
    assert "comanwalk verify results/reproduction/v0.05-seed1 --all --steps 8,16,32" in lines[0]
