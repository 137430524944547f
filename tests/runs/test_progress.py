"""Tests of comanwalk.runs.progress: the numbers it shows (rate, ETA, counts, the best
|V - V_d| among walking gaits), the plain lines off a terminal and the live rich bar on one."""

from __future__ import annotations

import io

import pandas as pd
import pytest
from support import trial_row

from comanwalk.outcome.criteria import walking_mask
from comanwalk.runs.progress import Progress, format_duration, stats

# trial_row is a walking 2 cm step at 0.05 m/s; these make one slower walker, one fall, one
# creep (footholds 4 cm off) and one infeasible plan.
ROWS = [
    trial_row(1, speed_mps=0.047),
    trial_row(2, speed_mps=0.041),
    trial_row(3, fell=True, fall_reason="pelvis low", reward=10.0),
    trial_row(4, foothold_error_m=0.04, speed_mps=0.0499),
    trial_row(5, status="infeasible", reward=0.0, speed_mps=0.0),
]


@pytest.fixture
def trials() -> pd.DataFrame:
    return pd.DataFrame(ROWS)


def test_stats_count_this_sessions_trials_and_use_the_outcome_rules(trials):
    walking = walking_mask(trials)
    assert walking.tolist() == [True, True, False, False, False]  # the rules, not a copy
    s = stats(trials, total=20, start=1, elapsed_s=120.0, speed_mps=0.05)
    assert (s.n, s.total, s.stable, s.walking) == (5, 20, 3, 2)
    assert s.rate_per_min == pytest.approx(2.0)  # 4 new trials in 2 minutes
    assert s.eta_s == pytest.approx(15 * 30.0)  # 15 left at 30 s each
    # The creeping trial 4 is closer to V_d but does not walk: the walking best is 0.003.
    assert s.best_speed_error_mps == pytest.approx(0.003)


def test_stats_before_any_new_trial_have_no_eta_and_no_best():
    s = stats(pd.DataFrame([trial_row(1, fell=True)]), 10, 1, 5.0, 0.05)
    assert s.eta_s is None and s.rate_per_min == 0.0 and s.best_speed_error_mps is None


def test_the_rate_and_eta_start_after_the_first_generation(trials):
    """A first generation of 2 trials that took 20 s (start-up included), then 3 trials in
    6 s: 2 s a trial from then on, not (26 s / 5 trials)."""
    s = stats(trials, total=20, start=0, elapsed_s=26.0, speed_mps=0.05, since=(20.0, 2))
    assert s.rate_per_min == pytest.approx(30.0)  # 3 trials in 6 s
    assert s.eta_s == pytest.approx(15 * 2.0)  # 15 left at 2 s each
    first = stats(trials.iloc[:2], total=20, start=0, elapsed_s=20.0, speed_mps=0.05,
                  since=(20.0, 2))  # fmt: skip
    assert first.eta_s is None and first.rate_per_min == 0.0  # no rate before a second one


def test_the_display_remembers_its_first_generation_even_between_lines(trials, monkeypatch):
    """Off a terminal the line comes every 5 %; the first generation's time is taken when it
    is stored, not at the first line."""
    import comanwalk.runs.progress as progress

    clock = iter([0.0, 20.0, 22.0, 24.0, 26.0, 26.0])  # t0, then one tick per update / line
    monkeypatch.setattr(progress.time, "monotonic", lambda: next(clock))
    buf = io.StringIO()
    bar = Progress(100, 0, buf, label="learn", speed_mps=0.05)
    for k in (2, 3, 4, 5):  # the first generation is 2 trials at 20 s; a line at 5 only
        bar.update(trials.iloc[:k])
    (line,) = buf.getvalue().splitlines()
    # 3 trials in the 6 s after the first generation: 95 left at 2 s each
    assert "5/100 trials | 26s elapsed, ETA 3m10s | 30.0 trials/min" in line


def test_format_duration():
    assert [format_duration(x) for x in (None, 0.4, 59.6, 61, 3599, 3720)] == [
        "-",
        "0s",
        "1m00s",
        "1m01s",
        "59m59s",
        "1h02m",
    ]


def test_plain_lines_every_5_percent_with_elapsed_eta_and_counts(trials):
    buf = io.StringIO()
    bar = Progress(100, 0, buf, label="learn", speed_mps=0.05)
    frames = [trials.iloc[:k] for k in range(1, 6)]
    for f in frames:
        bar.update(f)  # 1..5 of 100: a line at 5 only
    bar.close()
    lines = buf.getvalue().splitlines()
    assert len(lines) == 1 and lines[-1].startswith("learn [")
    last = lines[-1]
    assert "5/100 trials" in last and "elapsed, ETA" in last and "trials/min" in last
    assert "stable 3 | walking 2 | best |V-V_d| walking 0.0030 m/s" in last
    assert "\r" not in buf.getvalue() and "\x1b" not in buf.getvalue()


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_on_a_terminal_a_live_rich_bar_with_the_same_numbers(trials):
    term = _Terminal()
    bar = Progress(10, 0, term, label="learn", speed_mps=0.05)
    bar.update(trials)
    bar.close()
    text = term.getvalue()
    assert "\x1b[" in text  # drawn with terminal control sequences
    assert "5/10" in text and "walking 2" in text and "0.0030 m/s" in text and "ETA" in text


def test_quiet_or_no_stream_shows_nothing(trials):
    buf = io.StringIO()
    Progress(10, 0, buf, enabled=False).update(trials)
    Progress(10, 0, None).update(trials)
    assert buf.getvalue() == ""


def test_the_live_display_writes_elapsed_time_as_it_writes_the_eta():
    """One duration format on the progress line: elapsed ``23s`` / ``3m05s`` beside the ETA,
    not rich's ``0:00:23``."""
    from types import SimpleNamespace

    from comanwalk.runs.progress import elapsed_column, format_duration

    col = elapsed_column()
    for s, text in ((23.2, "23s"), (185.0, "3m05s"), (3725.0, "1h02m"), (None, "-")):
        assert col.render(SimpleNamespace(elapsed=s)).plain == text == format_duration(s)


# --------------------------------------------------------------------------------------------
# Activity: the line of a command made of a few slow steps (snapshots, report --html, export)
# --------------------------------------------------------------------------------------------


def test_an_activity_writes_one_plain_line_per_step_with_the_elapsed_time():
    from comanwalk.runs.progress import Activity

    buf = io.StringIO()
    with Activity("snapshots", buf) as act:
        act.t0 -= 65.0  # as if the command had been busy for 1m05s
        act("re-simulating trial 79")
        act("rendering frame", 3, 8)
    assert buf.getvalue().splitlines() == [
        "snapshots: re-simulating trial 79 \u2026 | 1m05s elapsed",
        "snapshots: rendering frame 3/8 \u2026 | 1m05s elapsed",
        "snapshots: done | 1m05s elapsed",
    ]
    assert act.line("x") == "snapshots: x \u2026 | 1m05s elapsed"  # format_duration's form
    assert "\r" not in buf.getvalue() and "\x1b" not in buf.getvalue()


def test_a_counted_step_is_a_line_every_5_percent_and_at_its_end():
    from comanwalk.runs.progress import Activity

    buf = io.StringIO()
    act = Activity("export", buf)
    for k in range(1, 301):
        act("rendering video frame", k, 300)
    act("rows written", 0, 1000)
    act("rows written", 0, 1000)  # the same step again: no new line
    act.close()
    lines = buf.getvalue().splitlines()
    frames = [ln.split(" \u2026")[0].rsplit(" ", 1)[1] for ln in lines if "video" in ln]
    # 300 frames, a line every 15: frames 1, 15, 30, ..., 285 and the last, 300.
    assert frames == ["1/300"] + [f"{k}/300" for k in range(15, 300, 15)] + ["300/300"]
    assert sum("rows written 0/1000" in ln for ln in lines) == 1
    assert lines[-1].startswith("export: done | ") and len(lines) == 21 + 1 + 1


def test_an_activity_on_a_terminal_is_one_line_redrawn_in_place():
    from comanwalk.runs.progress import Activity

    term = _Terminal()
    with Activity("report", term) as act:
        act("drawing figure", 2, 4)
        act("best walk (1/2): rendering frame", 1, 4)
    text = term.getvalue()
    assert "\x1b[" in text and "\r" in text  # redrawn with terminal control sequences
    assert "report: drawing figure 2/4 \u2026 | " in text and "elapsed" in text
    assert "report: best walk (1/2): rendering frame 1/4 \u2026" in text
    assert "report: done | " in text
    assert text.count("\n") == 1  # one line, ended when the command is done


def test_an_activity_that_failed_or_was_silenced_says_nothing_more():
    from comanwalk.runs.progress import Activity

    buf = io.StringIO()
    with pytest.raises(RuntimeError), Activity("export", buf) as act:
        act("re-planning trial 3")
        raise RuntimeError("boom")
    assert buf.getvalue().splitlines() == [act.line("re-planning trial 3")]  # no "done"
    quiet = io.StringIO()
    with Activity("export", quiet, enabled=False) as act:
        act("re-planning trial 3")
    with Activity("export", None) as act:
        act("re-planning trial 3")
    with Activity("export", quiet):  # nothing happened: no "done" either
        pass
    assert quiet.getvalue() == ""
