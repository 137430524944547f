"""The stride map of a stored gait and its Floquet multipliers (``comanwalk stride RUN_DIR``):
a steady gait — a stable limit cycle — or a lucky start?

For one trial of a run, with θ and every setting as the run stored them but ``n_steps`` steps
(16 by default):

1. **The walk.** The gait walks once, and its whole state
   (:class:`comanwalk.sim.stride.FullState`: base, joints, motors, integrators, currents and
   the ground's stick points) is sampled once a stride, at the same phase of every stride
   (``section``: the middle of the left foot's single support by default, or the left
   foot's planned touchdown).
2. **Convergence.** The distance between successive samples, in units of the coordinates'
   natural sizes (1 mm, 1 mrad, 1 cm/s …, :data:`comanwalk.sim.stride.SCALES`): a steady
   gait's samples approach a fixed point, and the distance shrinks stride by stride. The
   map is linearised at the sample j* closest to its successor, excluding the first stride
   (the start) and the last (whose preview already sees the stop). A walk whose strides do
   not repeat — sample j* + 1 more than :data:`PERIODIC_TOL` natural units from j* in some
   coordinate, or another set of sole corners on the ground — has no fixed point to
   linearise at: it is reported as not periodic, without multipliers. How fast the
   distances shrink per stride on their approach (``convergence_rate``,
   :func:`comanwalk.analysis.floquet.convergence_rate`, the start and the stop left out) is
   reported either way: near a stable cycle they shrink like |λ|max per stride, so it
   estimates the largest multiplier from the motion alone.
3. **The Jacobian.** The map from section j* to j* + 1 is evaluated from the sample moved by
   ±ε s_i along each coordinate i (central differences: 2 d strides, d ≈ 90), on the farm.
   The stride is the plan's stride j*, so the joint references are the walk's own.
   :func:`comanwalk.analysis.floquet.converged_multipliers` repeats this with ε/4, ε/16 …
   until two successive steps give the same answer (the largest |λ| within ``tol``, as many
   multipliers outside the unit circle); the estimate at the smaller ε is kept. The first
   step is 1.6 natural units: smaller steps drown in the engine's floor (the restore error
   below, ~0.07 units over a 5 s stride), and 1.6 mm / 1.6 mrad is still small beside a
   stride (measured on a compensated walk: |λ|max 0.075 at ε = 1.6, 0.083 at 0.4, then
   0.13, 1.22 and 5.55 at 0.1, 0.025 and 0.006, where the floor dominates).
4. **The multipliers.** The eigenvalues of the Jacobian, largest modulus first; the gait is
   orbitally stable when all lie inside the unit circle. For the three largest, the
   coordinates that dominate their eigenvectors say which motion is slow to settle.

The neutral directions (base x, y and yaw, whose multipliers are 1 on flat ground) are not
coordinates of the map (:mod:`comanwalk.sim.stride`). The multipliers of a smooth periodic
motion are the same at every phase; the mid-stance section keeps every finite-difference
stride away from a contact event (at touchdown the perturbed strides would start with
different corners touching), which is why it is the default.

Also reported: the restore error, the distance between the captured sample j* + 1 and the map
of the (restored) sample j* — how exactly a stride continues from a restored state, the
floor under every difference. The analysis is written to
``RUN_DIR/stride/trial-NNN-<n>steps-<section>.json`` with the Jacobians beside it (``.npz``);
the images of each ε are kept as they complete (``…-eps<ε>.npz``), so a second invocation
simulates nothing twice.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from comanwalk import config as cfgmod
from comanwalk.analysis import floquet
from comanwalk.errors import UsageError
from comanwalk.limits import MAX_STEPS, check_count
from comanwalk.runs.store import atomic_write_bytes, atomic_write_json, json_safe, load_run
from comanwalk.runs.stride import SECTIONS, MapImages, SectionWalk, gait_plan, section_steps
from comanwalk.sim.stride import FullState, layout, reduce

__all__ = [
    "STRIDE_DIR",
    "analyse_gait",
    "analyse_run",
    "candidates",
    "result_path",
    "stride_table",
    "summary_table",
]

#: Where the analyses are written unless told otherwise (inside the run directory).
STRIDE_DIR = "stride"
#: A walk is periodic when a stride repeats its predecessor to within this many natural units
#: (1 mm, 1 mrad, 1 cm/s, 0.01 A … in every coordinate, at the sample linearised at).
PERIODIC_TOL = 1.0
#: The analysis's defaults (``comanwalk stride``).
DEFAULTS = {"n_steps": 16, "section": "mid-stance", "eps0": 1.6, "factor": 4.0, "tol": 0.01}


def result_path(out: Path, trial: int, n_steps: int, section: str) -> Path:
    return Path(out) / f"trial-{trial:03d}-{n_steps}steps-{section}.json"


def _farm(cfg, fn, jobs):
    from comanwalk.runs.farm import Farm

    with Farm(
        cfg, workers=min(cfg.run.workers, max(len(jobs), 1)), backend="loky", trial_fn=fn
    ) as farm:
        return farm.run(jobs)


def _jobs(row, names, speed, seeds):
    """One job per seed, all of the gait ``row`` (its θ: the ``names`` columns)."""
    from comanwalk.runs.jobs import TrialJob

    theta = [row[n] for n in names]
    return [TrialJob.from_theta(i + 1, theta, names, speed, int(s)) for i, s in enumerate(seeds)]


def _say(progress, text: str) -> None:
    if progress is not None:
        progress.write(text + "\n")
        progress.flush()


def analyse_gait(
    run_dir: str | Path,
    trial: int,
    n_steps: int = DEFAULTS["n_steps"],
    section: str = DEFAULTS["section"],
    eps0: float = DEFAULTS["eps0"],
    factor: float = DEFAULTS["factor"],
    tol: float = DEFAULTS["tol"],
    max_eps: int = 4,
    workers: int | None = None,
    out: str | Path | None = None,
    progress=sys.stderr,
) -> dict:
    """The stride map of trial ``trial`` of ``run_dir`` walked with ``n_steps`` steps (module
    docstring); returns the result document (also written into ``out``, default
    ``RUN_DIR/stride``). A walk that falls, or has fewer than 4 strides, gets a document
    without multipliers (``steady`` False and the reason).

    Raises:
        UsageError: a trial the run does not have, a bad number of steps, section or step.
        StoreError: an unreadable run.
    """
    from comanwalk.runs.trial import row_extra

    check_count("--steps", n_steps, 4, MAX_STEPS)
    if section not in SECTIONS:
        raise UsageError(f"--section must be one of {', '.join(SECTIONS)}, got {section!r}")
    if not (eps0 > 0 and math.isfinite(eps0)):
        raise UsageError(f"--eps must be a positive number, got {eps0}")
    run_dir = Path(run_dir)
    src = load_run(run_dir, need_trials=True)
    rows = src.trials[src.trials["trial"] == int(trial)]
    if rows.empty:
        raise UsageError(f"{run_dir} has no trial {trial} (trials 1-{len(src.trials)})")
    row = rows.iloc[0].to_dict()
    cfg = src.config
    cfg_n = cfgmod.with_walk_length(cfg, n_steps)
    if workers is not None:
        cfg_n = cfgmod.with_overrides(cfg_n, {"run": {"workers": int(workers)}})
    names = cfg.gait.parameter_names
    extra = row_extra(row, cfg)
    speed = float(cfg.run.speed_mps)
    spec = {
        "run": str(run_dir),
        "trial": int(trial),
        "theta": {n: float(row[n]) for n in names},
        "n_steps": int(n_steps),
        "section": section,
        "eps0": float(eps0),
        "factor": float(factor),
        "tol": float(tol),
        "max_eps": int(max_eps),
    }
    out = run_dir / STRIDE_DIR if out is None else Path(out)
    path = result_path(out, int(trial), int(n_steps), section)
    if path.exists():
        doc = json.loads(path.read_text())
        if doc.get("spec") == spec:
            _say(progress, f"stride: {path} is complete; nothing to simulate")
            return doc
        raise UsageError(f"{path} holds another analysis; give another --out")
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    traj = gait_plan(row["step_size_m"], row["lateral_sway_m"], speed, cfg_n, extra).trajectory
    steps = section_steps(traj, cfg_n, section)
    ki = cfg.sim.actuators.ki_nm_per_rad_s > 0
    voltage = cfg.sim.actuators.drive == "voltage"
    doc: dict = {"spec": spec, "sections": steps, "steady": False}

    # 1. the walk, sampled once a stride
    _say(progress, f"stride: trial {trial}, walking {n_steps} steps ({len(steps)} sections)")
    rec = _farm(cfg_n, SectionWalk(tuple(steps)), _jobs(row, names, speed, [0]))[0]
    if "states" not in rec:
        raise UsageError(f"the walk of trial {trial} failed: {rec.get('error', '?')}")
    states = [FullState.from_dict(s) for s in rec["states"]]
    doc["walk"] = {
        "fell": bool(rec["fell"]),
        "fall_reason": rec.get("fall_reason", ""),
        "sections_reached": len(states),
    }
    body = layout(states[0], ki, voltage, anchors=False) if states else None
    samples = [reduce(s, body) for s in states]
    dist = floquet.fixed_point_distances(samples, body.scales) if len(states) > 1 else []
    doc["distances"] = [float(d) for d in dist]
    # the approach to the cycle: start and stop left out (the stop's stride is the last)
    doc["convergence_rate"] = floquet.convergence_rate(dist[1:-1]) if len(dist) > 3 else None
    if rec["fell"] or len(states) < 4:
        doc["reason"] = (
            f"the walk fell ({rec.get('fall_reason', '')})"
            if rec["fell"]
            else f"only {len(states)} strides"
        )
        return _write(path, doc)

    # 2. the sample to linearise at: the closest to its successor, not the first or last stride
    cand = list(range(1, len(states) - 2))
    j = min(cand, key=lambda i: (dist[i], i))
    here, nxt = states[j], states[j + 1]
    lay = layout(here, ki, voltage)
    doc["section"] = {
        "index": j,
        "step": here.k,
        "next_step": nxt.k,
        "distance": float(dist[j]),
        "coordinates": list(lay.names),
        "scales": lay.scales.tolist(),
    }
    doc["periodic"] = bool(dist[j] <= PERIODIC_TOL and here.contact == nxt.contact)
    if not doc["periodic"]:
        worst = int(np.argmax(np.abs(samples[j + 1] - samples[j]) / body.scales))
        doc["reason"] = (
            f"no fixed point: successive strides differ by {dist[j]:.3g} natural units "
            f"(most in {body.names[worst]}), more than {PERIODIC_TOL:g}"
            if dist[j] > PERIODIC_TOL
            else "no fixed point: the strides' contact sets differ"
        )
        return _write(path, doc)

    # 3. the Jacobian at ε0, ε0/factor, … (images cached per ε)
    images: dict = {}

    def images_at(eps: float):
        cache = path.with_name(path.stem + f"-eps{eps:g}.npz")
        if cache.exists():
            with np.load(cache) as f:
                return f["plus"], f["minus"], f["origin"]
        fn = MapImages(here.to_dict(), lay, nxt.k, eps)
        seeds = [-1] + list(range(2 * lay.size))
        t0 = time.perf_counter()
        recs = _farm(cfg_n, fn, _jobs(row, names, speed, seeds))
        img = [r.get("image") for r in recs]
        bad = [i for i, v in enumerate(img) if v is None]
        nan = np.full(lay.size, np.nan)
        arr = np.array([nan if v is None else np.asarray(v, dtype=float) for v in img])
        plus, minus, origin = arr[1::2], arr[2::2], arr[0]
        _say(
            progress,
            f"stride: ε = {eps:g}: {len(seeds)} strides in "
            f"{time.perf_counter() - t0:.0f} s ({len(bad)} fell or changed contact)",
        )
        buf = _npz(plus=plus, minus=minus, origin=origin)
        atomic_write_bytes(cache, buf)
        return plus, minus, origin

    def jacobian_at(eps: float) -> np.ndarray:
        plus, minus, origin = images_at(eps)
        images[eps] = origin
        return floquet.jacobian_from_images(plus, minus, eps, lay.scales)

    est = floquet.converged_multipliers(jacobian_at, eps0, factor, tol, max_eps)
    origin = images[est.eps_tried[0]]
    restore = float(np.abs((origin - reduce(nxt, lay)) / lay.scales).max())
    lam = est.multipliers
    doc.update(
        steady=bool(doc["periodic"] and est.converged and est.n_outside == 0),
        restore_error=restore,
        estimate={
            "eps_tried": est.eps_tried,
            "largest": est.largest,
            "differences": est.differences,
            "eps": est.eps,
            "converged": est.converged,
        },
        max_modulus=est.max_modulus,
        n_outside=est.n_outside,
        multipliers=[[float(v.real), float(v.imag)] for v in lam],
        modes=_modes(est, lay),
        seconds=time.perf_counter() - t_start,
    )
    if not est.converged:
        doc["reason"] = "the estimate did not converge in the step size"
    atomic_write_bytes(
        path.with_suffix(".npz"),
        _npz(
            **{
                f"jacobian_eps{e:g}": jac
                for e, jac in zip(est.eps_tried, est.jacobians, strict=True)
            }
        ),
    )
    return _write(path, doc)


def candidates(run_dir: str | Path, top: int) -> tuple[list[int], str]:
    """The ``top`` gaits of a run to analyse, and where they come from: the best gaits that
    persist over every length of the run's ``verify`` walks (``RUN_DIR/verify/verify.json``,
    best reward first), else the best stable gaits."""
    from comanwalk.runs.verify import VERIFY_DIR, best_stable

    check_count("--top", top, 1, 10_000)
    path = Path(run_dir) / VERIFY_DIR / "verify.json"
    if path.exists():
        doc = json.loads(path.read_text())
        keep = [
            g["trial"]
            for g in doc["gaits"]
            if all(w["verdict"] == "persists" for w in g["walks"].values())
        ]
        lengths = ", ".join(str(n) for n in doc["steps"])
        return keep[:top], f"the best that persist over {lengths} steps ({path})"
    src = load_run(run_dir, need_trials=True)
    picked = best_stable(src.trials, top)["trial"].tolist()
    return [int(t) for t in picked], "the best stable gaits (the run has no verify walks)"


def analyse_run(
    run_dir: str | Path, trials=None, top: int = 3, progress=sys.stderr, **kwargs
) -> list[dict]:
    """:func:`analyse_gait` for each of ``trials`` (default: :func:`candidates`)."""
    if trials is None:
        trials, why = candidates(run_dir, top)
        _say(progress, f"stride: {len(trials)} gait(s) of {run_dir}: {why}")
        if not trials:
            raise UsageError(f"{run_dir} has no gait to analyse ({why})")
    return [analyse_gait(run_dir, int(t), progress=progress, **kwargs) for t in trials]


def summary_table(docs: list[dict]) -> str:
    """One line per analysed gait: periodic, |λ|max, outside, the step-size check."""
    head = ["trial", "strides apart", "periodic", "|λ|max", "outside", "ε", "steady"]
    rows = []
    for d in docs:
        sec = d.get("section", {})
        rows.append(
            [
                str(d["spec"]["trial"]),
                f"{sec['distance']:.3g}" if sec else "-",
                "yes" if d.get("periodic") else "no",
                f"{d['max_modulus']:.4f}" if "max_modulus" in d else "-",
                str(d["n_outside"]) if "n_outside" in d else "-",
                (
                    f"{d['estimate']['eps']:g}"
                    + ("" if d["estimate"]["converged"] else " (not converged)")
                )
                if "estimate" in d
                else "-",
                "yes" if d["steady"] else "no",
            ]
        )
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    return "\n".join(
        "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
        for r in [head, *rows]
    )


def _npz(**arrays) -> bytes:
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _modes(est: floquet.Estimate, lay, n: int = 3, top: int = 3) -> list[dict]:
    """The coordinates that dominate the eigenvectors of the ``n`` largest multipliers."""
    jac = est.jacobians[est.eps_tried.index(est.eps)]
    if not np.isfinite(jac).all():
        return []
    lam, vec = np.linalg.eig(jac)
    out = []
    for v in est.multipliers[:n]:
        i = int(np.argmin(np.abs(lam - v)))
        w = np.abs(vec[:, i])
        idx = np.argsort(-w)[:top]
        out.append(
            {
                "multiplier": [float(v.real), float(v.imag)],
                "modulus": float(abs(v)),
                "coordinates": [lay.names[k] for k in idx],
                "weights": [float(w[k] / w.max()) for k in idx],
            }
        )
    return out


def _write(path: Path, doc: dict) -> dict:
    doc = json_safe(doc)
    atomic_write_json(path, doc)
    return doc


def stride_table(doc: dict) -> str:
    """A stride-map document as text: the convergence, the step-size check, the multipliers."""
    spec = doc["spec"]
    theta = ", ".join(f"{k} = {100 * v:.1f} cm" for k, v in spec["theta"].items())
    lines = [f"trial {spec['trial']} ({theta}), {spec['n_steps']} steps, section {spec['section']}"]
    dist = doc.get("distances", [])
    if dist:
        lines.append(
            "distance between successive strides [natural units]: "
            + " ".join(f"{d:.3g}" for d in dist)
        )
    if doc.get("convergence_rate") is not None:
        lines.append(f"successive distances shrink by {doc['convergence_rate']:.3f} a stride")
    if "multipliers" not in doc:
        lines.append(f"no multipliers: {doc.get('reason', '?')}")
        return "\n".join(lines)
    sec, est = doc["section"], doc["estimate"]
    lines.append(
        f"linearised at stride {sec['index']} (step {sec['step']} → {sec['next_step']}), "
        f"{len(sec['coordinates'])} coordinates; restore error {doc['restore_error']:.2g}"
    )
    steps = " → ".join(
        f"ε={e:g}: |λ|max {m:.4f}" for e, m in zip(est["eps_tried"], est["largest"], strict=True)
    )
    lines.append(
        f"step-size check: {steps}; |λ|max changes by "
        + ", ".join(f"{d:.2g}" for d in est["differences"])
        + f" ({'converged' if est['converged'] else 'NOT converged'} at ε = {est['eps']:g})"
    )
    lam = [complex(*v) for v in doc["multipliers"]]
    lines.append("largest multipliers: " + ", ".join(_complex(v) for v in lam[:6]))
    lines.append(
        f"|λ|max = {doc['max_modulus']:.4f}, {doc['n_outside']} outside the unit circle: "
        + ("a steady gait (orbitally stable)" if doc["steady"] else "not shown steady")
    )
    for m in doc.get("modes", []):
        coords = ", ".join(
            f"{c} {w:.2f}" for c, w in zip(m["coordinates"], m["weights"], strict=True)
        )
        lines.append(f"  |λ| = {m['modulus']:.4f}: {coords}")
    return "\n".join(lines)


def _complex(v: complex) -> str:
    if abs(v.imag) < 5e-5:
        return f"{v.real:.4f}"
    return f"{v.real:.4f}{'+' if v.imag >= 0 else '−'}{abs(v.imag):.4f}i"
