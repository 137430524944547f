"""Screenshots of optuna-dashboard showing mirrored runs (``python -m
comanwalk.tools.dashboard_shots``): the pictures of the README's "The search in
optuna-dashboard", remade from the committed stores.

Each run is mirrored (:func:`comanwalk.runs.optuna_mirror.mirror_run`) into a fresh SQLite
file in a temporary directory; the dashboard's own WSGI application serves that file on the
loopback address, and a headless Chromium, driven by the ``playwright`` Python package
(``pip install playwright``; the browser is the machine's own, e.g. Debian's ``chromium``,
given by ``--browser`` or found on ``PATH``), opens its pages, waits for each plot to be
drawn and saves the card that holds it:

* ``dashboard_history.png``: the reward of every trial of ``--walking-run`` (the
  compensated servo at 0.05 m/s, which walks), walking gaits in colour with the best
  walking reward so far, every other outcome grey;
* ``dashboard_slice_outcome.png``: ``--run`` (the §5 run at 0.05 m/s), the outcome of every
  trial (``outcome_index``) against the step size;
* ``dashboard_contour.png``: ``--run``'s reward over θ, step size on x, lateral sway on y;
* ``dashboard_timeline.png``: ``--walking-run``'s trials over time, two at a time on two
  workers, walking gaits in colour;
* ``dashboard_trial.png``: ``--run``'s best trial's page, with its comanwalk number.

Nothing of the stores is written; only the PNGs in ``--out`` (default ``docs/``).
"""

from __future__ import annotations

import argparse
import shutil
import socketserver
import sys
import tempfile
import threading
from pathlib import Path
from wsgiref.simple_server import WSGIRequestHandler, WSGIServer, make_server

ROOT = Path(__file__).resolve().parents[2]
RUN = ROOT / "results" / "reproduction" / "v0.05-seed1"
WALKING_RUN = ROOT / "results" / "beyond" / "compensated" / "v0.05-seed1"
#: Browser window [px]; the cards are cut from it at one pixel per CSS pixel.
VIEWPORT = {"width": 1280, "height": 900}
#: How long a page or a plot may take to appear [ms].
TIMEOUT_MS = 60_000
#: Time left to a plot after its first drawing, for the redraws that follow [ms].
SETTLE_MS = 1500


class _Server(socketserver.ThreadingMixIn, WSGIServer):
    daemon_threads = True


class _Quiet(WSGIRequestHandler):
    def log_message(self, *args) -> None:  # no line per request
        pass


def find_browser(given: str | None) -> str:
    """The Chromium to drive: ``given``, else the first of the usual names on ``PATH``.

    Raises:
        SystemExit: none found (one line).
    """
    if given:
        return given
    for name in ("chromium", "chromium-browser", "chromium-headless-shell", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    raise SystemExit("dashboard_shots: no Chromium on PATH; give one with --browser PATH")


def serve(storage_url: str) -> tuple[_Server, str]:
    """optuna-dashboard on ``storage_url`` at a free loopback port: ``(server, base URL)``."""
    import optuna_dashboard

    server = make_server(
        "127.0.0.1", 0, optuna_dashboard.wsgi(storage_url), _Server, handler_class=_Quiet
    )
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, f"http://127.0.0.1:{server.server_port}/dashboard"


def _card(page, plot_id: str):
    """The card around the plot ``#plot_id``, once the plot is drawn."""
    page.wait_for_selector(f"#{plot_id} .main-svg", timeout=TIMEOUT_MS)
    page.mouse.move(0, 0)  # no hover: Plotly shows its tool bar under the pointer
    page.wait_for_timeout(SETTLE_MS)
    return page.locator(f".MuiCard-root:has(#{plot_id})").first


def _choose(page, card, label: str, option: str) -> None:
    """Pick ``option`` in the card's drop-down under the legend ``label``."""
    field = card.locator("fieldset", has=page.get_by_text(label, exact=True)).first
    field.locator("[role=combobox]").click()
    page.get_by_role("option", name=option, exact=True).click()


def shoot(base: str, run_study: int, walking_study: int, best: int, out: Path, browser: str):
    """Save the five PNGs (module docstring) into ``out``; return their paths."""
    from playwright.sync_api import sync_playwright

    out.mkdir(parents=True, exist_ok=True)
    saved = []
    with sync_playwright() as p:
        chrome = p.chromium.launch(executable_path=browser, args=["--no-sandbox"])
        page = chrome.new_page(viewport=VIEWPORT)
        page.set_default_timeout(TIMEOUT_MS)

        page.goto(f"{base}/studies/{walking_study}")
        for plot_id, name in (("plot-history", "history"), ("graph-timeline", "timeline")):
            path = out / f"dashboard_{name}.png"
            _card(page, plot_id).screenshot(path=path)
            saved.append(path)

        page.goto(f"{base}/studies/{run_study}/analytics")
        card = _card(page, "plot-slice")
        _choose(page, card, "Objective:", "User Attribute outcome_index")
        page.wait_for_timeout(SETTLE_MS)
        path = out / "dashboard_slice_outcome.png"
        card.screenshot(path=path)
        saved.append(path)

        load = page.get_by_text("Load plot anyway", exact=True)
        if load.count():  # more than 100 trials: the dashboard waits to be asked
            load.click()
        path = out / "dashboard_contour.png"
        _card(page, "graph-contour").screenshot(path=path)
        saved.append(path)

        page.goto(f"{base}/studies/{run_study}/trials?numbers={best}")
        page.get_by_text(f"Trial {best} (trial_id=", exact=False).first.wait_for()
        page.wait_for_timeout(SETTLE_MS)
        path = out / "dashboard_trial.png"
        page.screenshot(path=path, clip={"x": 0, "y": 0, "width": 1280, "height": 720})
        saved.append(path)
        chrome.close()
    return saved


def main(argv: list[str] | None = None) -> int:
    from comanwalk.runs.optuna_mirror import mirror_run

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, default=RUN, help="the run of most pictures")
    ap.add_argument("--walking-run", type=Path, default=WALKING_RUN, help="the history's run")
    ap.add_argument("--out", type=Path, default=ROOT / "docs", help="directory of the PNGs")
    ap.add_argument("--browser", help="the Chromium executable (default: found on PATH)")
    args = ap.parse_args(argv)
    browser = find_browser(args.browser)
    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'mirror.db'}"
        name, _ = mirror_run(args.run, url)
        walking, _ = mirror_run(
            args.walking_run, url, study_name=f"{args.walking_run.name} (walking)"
        )

        import optuna

        run_study = optuna.load_study(study_name=name, storage=url)
        walking_study = optuna.load_study(study_name=walking, storage=url)
        best = max(run_study.trials, key=lambda t: t.value).number
        server, base = serve(url)
        try:
            saved = shoot(
                base, run_study._study_id, walking_study._study_id, best, args.out, browser
            )
        finally:
            server.shutdown()
    for path in saved:
        print(f"{path} ({path.stat().st_size / 1000:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
