"""The exact-results gait set: a few trials and search draws whose every number is printed
to the last bit, to show that a trial is the same on every CPU (:mod:`comanwalk.exact`).

``python -m comanwalk.tools.exact_set`` prints one JSON object: for each gait of
:data:`GAITS` a digest of its plan (joint references, feed-forward, pelvis, CoM and ZMP
arrays) and every field of its trial record, floats as ``float.hex``; and the θ that RLPF
draws on a synthetic reward with the ``exp`` and ``power`` transforms. ``--write FILE``
stores it (``tests/data/exact_trials.json`` is compared bit for bit by ``make test``, and
the same set run with numpy's dispatched loops switched off must print the same).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
from pathlib import Path

import numpy as np

#: (label, step size [m], sway [m], V_d [m/s], settings): walks and creeps at both of the
#: paper's speeds, a gait that falls, and the servos and feed-forward whose arithmetic the
#: default path does not reach (compensated servo with the dynamic feed-forward, link servo).
GAITS = (
    ("walk-0.05", 0.05, 0.06, 0.05, ()),
    ("long-0.05", 0.09, 0.065, 0.05, ()),
    ("fast-0.15", 0.10, 0.06, 0.15, ()),
    ("fall-sway", 0.06, 0.01, 0.05, ()),
    (
        "compensated-dynamic",
        0.04,
        0.06,
        0.05,
        ("sim.actuators.servo=compensated", "gait.feedforward=dynamic"),
    ),
    ("link-servo", 0.05, 0.06, 0.05, ("sim.actuators.servo=link",)),
)


def _hex(v):
    if isinstance(v, float):
        return v.hex()
    if isinstance(v, (np.floating,)):
        return float(v).hex()
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    return v


def plan_digest(gp) -> str:
    """SHA-256 of a plan's arrays (joint references, feed-forward, pelvis, CoM, ZMP)."""
    tr, pat = gp.trajectory, gp.pattern
    h = hashlib.sha256()
    for a in (tr.q_ref, tr.tau_ff, tr.base_pos, pat.com, pat.zmp, pat.left_load):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()


def _search_draws() -> dict[str, list[list[str]]]:
    """θ drawn by RLPF over 40 trials of a synthetic two-peak reward, per transform."""
    from comanwalk.search.rlpf import RLPF

    def reward(t):
        a = math.exp(-((t[0] - 0.3) ** 2 + (t[1] - 0.6) ** 2) / 0.02)
        b = 0.7 * math.exp(-((t[0] - 0.8) ** 2 + (t[1] - 0.2) ** 2) / 0.01)
        return 1000.0 * (a + b) + math.sin(7.0 * t[0])

    out = {}
    for name in ("exp", "power"):
        opt = RLPF(
            [(0.0, 1.0), (0.0, 1.0)],
            n_init=8,
            noise0=0.2,
            decay=0.95,
            max_particles=12,
            n_trials=40,
            transform=name,
            seed=3,
        )
        drawn = []
        while len(drawn) < 40:
            th = opt.ask(2)
            opt.tell(th, [reward(t) for t in th])
            drawn += [[float(x).hex() for x in t] for t in th]
        out[name] = drawn
    return out


def exact_set() -> dict:
    """The whole set as a JSON-ready dict (see the module docstring)."""
    from comanwalk.config import Config, with_settings
    from comanwalk.errors import GaitInfeasible
    from comanwalk.runs.trial import plan_for, run_trial

    gaits = {}
    for label, step, sway, speed, settings in GAITS:
        cfg = with_settings(Config(), list(settings))
        try:
            digest = plan_digest(plan_for(step, sway, speed, cfg))
        except GaitInfeasible as exc:
            digest = f"infeasible: {exc}"
        rec = run_trial(step, sway, speed, cfg)
        fields = {
            k: _hex(v)
            for k, v in sorted(rec.items())
            if k != "wall_time_s" and not isinstance(v, (dict, list, tuple, np.ndarray))
        }
        gaits[label] = {"plan": digest, "record": fields}
    return {"gaits": gaits, "search": _search_draws()}


def cpu_dispatch() -> dict[str, bool]:
    """numpy's dispatch targets of this build and whether each is in use in this process."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    return {name: bool(__cpu_features__.get(name)) for name in __cpu_dispatch__}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m comanwalk.tools.exact_set", description=__doc__)
    ap.add_argument("--write", type=Path, help="write the set to this JSON file")
    args = ap.parse_args(argv)
    out = exact_set()
    out["numpy_dispatch"] = cpu_dispatch()
    text = json.dumps(out, indent=1, sort_keys=True)
    if args.write:
        args.write.write_text(text + "\n")
    else:
        sys.stdout.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
