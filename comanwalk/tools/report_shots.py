"""Screenshots of ``report.html`` in a headless Chromium (``python -m
comanwalk.tools.report_shots``): the README's pictures of the report, remade from a
committed store.

It writes the report of ``--run`` (default ``results/reproduction/v0.15-seed1``, 400 trials at
0.15 m/s) into a temporary directory with ``comanwalk report RUN --html --out TMP``, opens the
page from its file (no server: the page needs none) in the machine's Chromium driven by the
``playwright`` Python package (the browser as for :mod:`comanwalk.tools.dashboard_shots`),
and saves:

* ``report_html.png``: the top of the page, as a reader first sees it (1280 × 900 px);
* ``report_html_explore.png``: the section "Explore the trials", the interactive landscape
  and speed plots (a browser shows a trial's number, θ, V, outcome and reward on hover; a
  screenshot cannot show that tooltip, which the browser draws outside the page).

Nothing of the store is written; only the PNGs in ``--out`` (default ``docs/``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from comanwalk.tools.dashboard_shots import ROOT, TIMEOUT_MS, find_browser

RUN = ROOT / "results" / "reproduction" / "v0.15-seed1"
VIEWPORT = {"width": 1280, "height": 900}


def shoot(page_file: Path, out: Path, browser: str) -> list[Path]:
    """Save the two PNGs (module docstring) of the report ``page_file`` into ``out``."""
    from playwright.sync_api import sync_playwright

    out.mkdir(parents=True, exist_ok=True)
    top, explore = out / "report_html.png", out / "report_html_explore.png"
    with sync_playwright() as p:
        chrome = p.chromium.launch(executable_path=browser, args=["--no-sandbox"])
        page = chrome.new_page(viewport=VIEWPORT)
        page.set_default_timeout(TIMEOUT_MS)
        page.goto(page_file.resolve().as_uri())
        page.wait_for_load_state("load")
        page.screenshot(path=top)
        page.locator("#explore").screenshot(path=explore)
        chrome.close()
    return [top, explore]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, default=RUN, help="the run whose report is shown")
    ap.add_argument("--out", type=Path, default=ROOT / "docs", help="directory of the PNGs")
    ap.add_argument("--browser", help="the Chromium executable (default: found on PATH)")
    args = ap.parse_args(argv)
    browser = find_browser(args.browser)
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "comanwalk", "report", str(args.run), "--html",
               "--out", tmp]  # fmt: skip
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if done.returncode != 0:
            print(done.stderr, file=sys.stderr)
            return done.returncode
        page = Path(tmp) / "report.html"
        print(f"{args.run.relative_to(ROOT)}: report.html {page.stat().st_size:,} bytes")
        saved = shoot(page, args.out, browser)
    for path in saved:
        print(f"{path} ({path.stat().st_size / 1000:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
