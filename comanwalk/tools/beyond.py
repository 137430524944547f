"""``make beyond``: the committed results beyond the paper (``results/beyond/``, described in
``docs/beyond_the_paper.md``), regenerated with the current code (``python -m
comanwalk.tools.beyond``).

Each step is one ``comanwalk`` command, exactly as the document quotes it; the long ones
resume where they stopped (``learn --resume``, a rerun of ``sweep`` or ``compare``), so an
interrupted ``make beyond`` continues when run again. The first steps read
``results/reproduction/v0.05-seed1``: run ``make reproduce`` first. The compensated servo's
runs (``results/beyond/compensated/``) are made by ``make reproduce``.

Options: ``--only NAME[,NAME…]`` runs those steps only (names: :data:`STEPS`).
"""

from __future__ import annotations

import sys

from comanwalk.tools.campaign import choose, run_commands

RUN = "results/reproduction/v0.05-seed1"
FIVE_D = "results/beyond/v0.05-5d-seed1"

#: (name, comanwalk arguments), in order.
STEPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("report", ("report", RUN, "--all-stable")),
    # The paper's criterion: with the paper's servo almost no gait of these runs walks.
    ("sensitivity", ("sensitivity", RUN, "--criterion", "stable", "--quiet")),
    ("robustness", ("robustness", RUN, "--top", "5")),
    (
        "robustness-sole",
        (
            "robustness",
            RUN,
            "--top",
            "5",
            "--variants",
            "baseline,sole_0.079,sole_0.079_unplanned",
            "--out",
            "results/beyond/robustness-sole-v0.05-seed1",
        ),
    ),
    (
        "sweep",
        (
            "sweep",
            "--speeds",
            "0.03,0.05,0.08,0.1,0.12,0.15",
            "--trials",
            "120",
            "--seed",
            "1",
            "--out",
            "results/beyond/sweep-seed1",
            "--quiet",
        ),
    ),
    ("5d", ("learn", "--config", "experiments/coman_0.05mps_5d.toml", "--out", FIVE_D, "--quiet")),
    ("5d-plot", ("plot", FIVE_D)),
    ("5d-report", ("report", FIVE_D, "--all-stable")),
    ("5d-sensitivity", ("sensitivity", FIVE_D, "--criterion", "stable", "--quiet")),
    (
        "compare",
        (
            "compare",
            "--speed",
            "0.05",
            "--trials",
            "120",
            "--seeds",
            "5",
            "--config",
            "experiments/coman_0.05mps.toml",
            "--out",
            "results/beyond/compare-v0.05",
            "--quiet",
        ),
    ),
)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    chosen = choose("comanwalk.tools.beyond", STEPS, argv)
    return chosen if isinstance(chosen, int) else run_commands(STEPS, chosen)


if __name__ == "__main__":
    sys.exit(main())
