"""How right is the progress display's ETA? A benchmark of ``comanwalk learn``'s ETA against
the time the run really took (issue: the first ETA of a 120-trial run was 4–5× too long).

It runs ``comanwalk learn`` as a user would (a subprocess, the plain progress lines that a
log gets: one every 5 % of the budget, on stderr), then compares each line's predicted end,
elapsed + ETA, with the run's real end (the last line's elapsed time). Prints, per line, the
trials done, the elapsed time, the ETA, and the error of the predicted end in per cent of the
real remaining time; then the largest error over the lines after the first generation.

    python -m comanwalk.tools.bench_eta [--speed 0.05] [--trials 120] [--seed 7] [--keep DIR]

The run is a real one (2 workers, the default configuration): about 2–3 min on this
2-core machine when nothing else runs. The machine's load changes the run's speed while it
runs, and that is an error the ETA cannot know of: quote this figure from a quiet machine.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from comanwalk.robot.model import PROJECT_DIR

#: A plain progress line: ``… 12/120 trials | 1m02s elapsed, ETA 3m10s | …``.
LINE = re.compile(r"(\d+)/(\d+) trials \| (\S+) elapsed, ETA (\S+) \|")


def seconds(text: str) -> float | None:
    """``"42s"``, ``"3m05s"``, ``"1h02m"`` → seconds; ``"-"`` → None."""
    if text == "-":
        return None
    m = re.fullmatch(r"(?:(\d+)h)?(?:(\d+)m)?(?:(\d+)s)?", text)
    if m is None or not text:
        raise ValueError(f"not a duration: {text!r}")
    h, mi, s = (int(g) if g else 0 for g in m.groups())
    return 3600.0 * h + 60.0 * mi + s


def parse(stderr: str) -> list[tuple[int, int, float, float | None]]:
    """(trials done, budget, elapsed [s], ETA [s] or None) of each progress line."""
    out = []
    for ln in stderr.splitlines():
        m = LINE.search(ln)
        if m:
            out.append((int(m[1]), int(m[2]), seconds(m[3]), seconds(m[4])))
    return out


def errors(lines, batch: int) -> list[dict]:
    """Each line's predicted end against the real one (the last line's elapsed time): the
    error in per cent of the remaining time, for lines after the first generation that
    still had time to go."""
    end = lines[-1][2]
    rows = []
    for n, total, elapsed, eta in lines:
        remaining = end - elapsed
        err = None
        if eta is not None and remaining > 0:
            err = 100.0 * (elapsed + eta - end) / remaining
        rows.append({"n": n, "total": total, "elapsed_s": elapsed, "eta_s": eta,
                     "remaining_s": remaining, "error_pct": err,
                     "after_first_generation": n > batch})  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m comanwalk.tools.bench_eta", description=__doc__)
    ap.add_argument("--speed", default="0.05")
    ap.add_argument("--trials", type=int, default=120)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--keep", type=Path, default=None, help="run directory to keep")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep or Path(tmp) / "run"
        cmd = [sys.executable, "-m", "comanwalk", "learn", "--speed", args.speed,
               "--trials", str(args.trials), "--seed", str(args.seed), "--out", str(out),
               "--no-figures"]  # fmt: skip
        done = subprocess.run(cmd, cwd=PROJECT_DIR, capture_output=True, text=True)
    if done.returncode != 0:
        print(done.stderr, file=sys.stderr)
        return done.returncode
    lines = parse(done.stderr)
    if not lines:
        print("no progress lines in the run's stderr", file=sys.stderr)
        return 1
    rows = errors(lines, batch=2)
    print(f"{'trials':>9} {'elapsed':>8} {'ETA':>6} {'remaining':>9} {'error':>7}")
    for r in rows:
        err = "-" if r["error_pct"] is None else f"{r['error_pct']:+.0f} %"
        eta = "-" if r["eta_s"] is None else f"{r['eta_s']:.0f}"
        print(f"{r['n']:>4}/{r['total']:<4} {r['elapsed_s']:>7.0f}s {eta:>5}s "
              f"{r['remaining_s']:>8.0f}s {err:>7}")  # fmt: skip
    judged = [abs(r["error_pct"]) for r in rows
              if r["after_first_generation"] and r["error_pct"] is not None]  # fmt: skip
    worst = max(judged) if judged else float("nan")
    print(f"run: {lines[-1][2]:.0f} s; largest ETA error after the first generation: "
          f"{worst:.0f} % of the remaining time (target: within 50 %)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
