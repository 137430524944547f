"""Benchmarks (``make bench``): print figures, assert nothing.

* Simulator: µs per simulated step of the full trial loop — the compiled loop
  (:mod:`comanwalk.sim.kernel`, the default) and the Python reference loop — and of a raw
  ``stepSimulation`` of the same model with the same engine settings (no contact forces, no
  actuator torques), the compiled loop's ratio to the raw step, the real-time factor on one
  core and the process's peak memory. Each is the median of several repetitions measured
  in one run. Then where a compiled step's time goes (:func:`comanwalk.tools.bench_kernel.profile`)
  and how a trial's wall time grows with its length (2, 4, 8, 16 steps).
* Plans, a trial's set-up and start-up (:mod:`comanwalk.tools.bench_setup`): ms per plan
  with the compiled posture and with its reference, ms per schedule, the CLI's and a fresh
  worker's start (``--cold``: also with an empty kernel cache).
* Farm (:mod:`comanwalk.tools.bench_learn`): trials per minute with 1 and 2 workers and the
  speed-up.
* Experiments (:func:`comanwalk.tools.bench_setup.experiment`): the 120-trial 0.05 m/s run
  of the built-in configuration and the 400-trial 0.15 m/s run of
  ``experiments/coman_0.15mps.toml``, each against its engine limit (Σ simulated steps ×
  the raw step ÷ workers, with the raw step before and after the engine settings of
  issue 24) and with its workers' waiting share (``--quick`` skips them).

``--doc docs/performance.md`` replaces the generated part of that file with this run's
tables.
* Compare (:mod:`comanwalk.tools.bench_compare`): every method's optimizer cost per trial (2-D and
  5-D, no physics) and a short ``compare`` of all methods on real trials.
"""

from __future__ import annotations

import os
import resource
import statistics
import time
from pathlib import Path

from comanwalk.gait import planner as gait
from comanwalk.sim import world as sim
from comanwalk.sim._pybullet import pb
from comanwalk.sim.config import SimConfig

#: The benchmark's gait (step size [m], lateral sway [m], desired speed [m/s]): near the best
#: gaits of the 0.05 m/s reproduction (trial 100 of ``v0.05-seed1``), it stays up for 2, 4, 8
#: and 16 steps with the default configuration, so every trial of the tables runs its length.
BENCH_GAIT = (0.036, 0.036, 0.05)


def _gait_text() -> str:
    step, sway, speed = BENCH_GAIT
    return f"{step:.3f} m step, {sway:.3f} m sway at {speed:g} m/s"


def raw_step_us(all_shapes: bool, seconds: float = 4.0, world=None, traj=None) -> float:
    """µs per raw ``stepSimulation`` of this model with the default engine settings (no
    contact forces, no torques: the robot released from the plan's first pose), loaded with
    every collision and visual shape (``all_shapes``: as before issue 24) or without."""
    cfg = SimConfig()
    world = world or sim.get_world(cfg.camera_staff)
    traj = traj or gait.plan(*BENCH_GAIT).trajectory
    world.rebuild(cfg.timestep_s, all_shapes=all_shapes)
    world.set_state(traj.base_pos[0], traj.base_rot0, traj.q_ref[0])
    n = int(seconds / cfg.timestep_s)
    t0 = time.perf_counter()
    for _ in range(n):
        pb.stepSimulation(physicsClientId=world.cid)
    return 1e6 * (time.perf_counter() - t0) / n


def bench_simulator(repeats: int = 7, walk_s: float = 4.0) -> dict[str, float]:
    """Median µs per step of the compiled loop, the Python loop and the raw engine step."""
    cfg = SimConfig()
    traj = gait.plan(*BENCH_GAIT).trajectory  # a trial that steps (contacts change)
    world = sim.get_world(cfg.camera_staff)
    world.run(traj, cfg)  # load the compiled loop
    full, ref, raw, raw_before = [], [], [], []
    for i in range(repeats):
        res = world.run(traj, cfg, loop="kernel")
        full.append(1e6 * res.wall_time_s / res.sim_steps)
        if i < max(1, repeats // 2):  # the slow loop fewer times
            res = world.run(traj, cfg, loop="reference")
            ref.append(1e6 * res.wall_time_s / res.sim_steps)
        for all_shapes, out in ((False, raw), (True, raw_before)):
            out.append(raw_step_us(all_shapes, walk_s, world, traj))
    f, p, r = statistics.median(full), statistics.median(ref), statistics.median(raw)
    return {
        "full_us_per_step": f,
        "reference_us_per_step": p,
        "raw_us_per_step": r,
        "raw_before_us_per_step": statistics.median(raw_before),
        "ratio": f / r,
        "reference_ratio": p / r,
        "real_time_factor": 1e6 * cfg.timestep_s / f,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "repeats": repeats,
        "loop": "kernel" if world._capi is not None else f"reference ({world._capi_error})",
    }


def trial_length_table(n_steps=(2, 4, 8, 16), repeats: int = 3) -> list[dict]:
    """Wall time of one trial of :data:`BENCH_GAIT` against its number
    of steps: simulated steps, median wall time of the simulation [s], µs per simulated
    step, and the median time of its plan (pattern, preview control, IK) [s]."""
    from comanwalk.gait.planner import GaitConfig

    world = sim.get_world()
    cfg = SimConfig()
    rows = []
    for n in n_steps:
        plans = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            traj = gait.plan(*BENCH_GAIT, GaitConfig(n_steps=n)).trajectory
            plans.append(time.perf_counter() - t0)
        walls, steps, fell = [], 0, False
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = world.run(traj, cfg)
            walls.append(time.perf_counter() - t0)
            steps, fell = res.sim_steps, res.fell
        w = statistics.median(walls)
        rows.append(
            {
                "n_steps": n,
                "sim_steps": steps,
                "wall_s": w,
                "us_per_step": 1e6 * w / steps,
                "plan_s": statistics.median(plans),
                "fell": fell,
            }
        )
    return rows


def plot(sim_figures: dict, profile: dict, lengths: list[dict], path) -> None:
    """docs/performance.png: where a step's time goes before and after the compiled loop,
    and a trial's wall time against its length."""
    import numpy as np

    from comanwalk.figures.kit import new_figure

    fig, (ax1, ax2) = new_figure(figsize=(11, 4.2), ncols=2)
    parts = [k for k in profile if k != "compiled step (the trial)"]
    colors = ["#4c72b0", "#dd8452", "#55a868", "#8172b3", "#c44e52"]
    bottom = 0.0
    for name, color in zip(parts, colors, strict=False):
        ax1.bar(1, profile[name], bottom=bottom, color=color, label=name)
        bottom += profile[name]
    ax1.bar(0, sim_figures["reference_us_per_step"], color="#999999", label="Python loop (all)")
    raw_least = profile["stepSimulation (1)"]
    ax1.bar(2, raw_least, color=colors[3])
    ax1.set_xticks(
        [0, 1, 2], ["Python loop\n(before)", "compiled loop\n(after)", "raw\nstepSimulation"]
    )
    ax1.set_ylabel(f"µs per {1e3 * SimConfig().timestep_s:.3f} ms step")
    ax1.set_title(
        f"one step: compiled {profile['compiled step (the trial)'] / raw_least:.2f}× the raw "
        f"step (least of 5)\nmedians: compiled {sim_figures['ratio']:.2f}×, Python loop "
        f"{sim_figures['reference_ratio']:.1f}×",
        fontsize=9,
    )
    ax1.legend(fontsize=7, loc="upper right")
    steps = np.array([r["sim_steps"] for r in lengths], dtype=float)
    wall = np.array([r["wall_s"] for r in lengths])
    ax2.plot(steps / 1e3, wall, "o-", label="measured")
    slope, icpt = np.polyfit(steps, wall, 1)
    ax2.plot(
        steps / 1e3,
        slope * steps + icpt,
        "--",
        color="gray",
        label=f"fit: {1e6 * slope:.1f} µs/step + {icpt:.2f} s",
    )
    for r in lengths:
        ax2.annotate(
            f"{r['n_steps']} steps",
            (r["sim_steps"] / 1e3, r["wall_s"]),
            textcoords="offset points",
            xytext=(5, -12),
            fontsize=8,
        )
    ax2.set_xlabel("simulated physics steps [thousands]")
    ax2.set_ylabel("wall time of one trial [s]")
    ax2.set_title(f"a trial of {_gait_text()}\nagainst its length", fontsize=9)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _row(cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


BEGIN = "<!-- BEGIN generated by python -m comanwalk.tools.bench --doc: do not edit -->"
END = "<!-- END generated by comanwalk.tools.bench -->"


def doc_section(f: dict) -> str:
    """The generated tables of docs/performance.md from one bench run's figures ``f``."""
    s, p, st = f["simulator"], f["plans"], f["startup"]
    raw0 = s["raw_before_us_per_step"]
    out = [
        BEGIN,
        "",
        f"Measured by `make bench` on {f['date']} ({f['cpu']}, {f['cpus']} CPUs; load average "
        f"{f['load']:.2f} at the start), one run; each figure a median of repeats.",
        "",
        f"**One physics step** (dt = {1e3 * f['timestep_s']:.3f} ms, a trial of "
        f"{f['gait'][0]:.3f} m step, {f['gait'][1]:.3f} m sway at {f['gait'][2]:g} m/s):",
        "",
        _row(["loop", "µs per step", "× raw step (after)", "× raw step (before)"]),
        _row(["---", "---:", "---:", "---:"]),
    ]
    for label, us in (
        ("raw `stepSimulation`, every shape loaded (before issue 24)", raw0),
        ("raw `stepSimulation`, no collision or visual shapes (now)", s["raw_us_per_step"]),
        ("compiled loop (the default)", s["full_us_per_step"]),
        ('Python loop (`loop="reference"`)', s["reference_us_per_step"]),
    ):
        out.append(
            _row([label, f"{us:.1f}", f"{us / s['raw_us_per_step']:.2f}", f"{us / raw0:.2f}"])
        )
    out += [
        "",
        "Where a compiled step goes (each engine call timed alone in a compiled loop; the least "
        "of 5 measurements):",
        "",
        _row(["part of a compiled step", "µs"]),
        _row(["---", "---:"]),
    ]
    out += [_row([name, f"{us:.1f}"]) for name, us in f["profile"].items()]
    out += [
        "",
        f"**A trial's set-up** (the first {p['plans']} uniform draws of RLPF at 0.05 m/s, "
        f"{p['infeasible']} infeasible):",
        "",
        _row(["part", "mean [ms]", "median [ms]"]),
        _row(["---", "---:", "---:"]),
        _row(["plan, the posture in one compiled kernel (now)", f"{p['plan_ms']:.1f}",
              f"{p['plan_median_ms']:.1f}"]),
        _row(["plan, the posture as array iterations (its reference)",
              f"{p['plan_reference_ms']:.1f}", f"{p['plan_reference_median_ms']:.1f}"]),
        _row(["the step schedule from the plan", f"{p['schedule_ms']:.1f}", "–"]),
    ]  # fmt: skip
    out += [
        "",
        f"(The plans average {p['samples_mean']:.0f} samples; the largest took "
        f"{p['plan_max_ms']:.1f} ms.)",
        "",
        "**Start-up** (wall time of a fresh process):",
        "",
        _row(["process", "s"]),
        _row(["---", "---:"]),
        _row(["`comanwalk --help`", f"{st['cli_help_s']:.2f}"]),
        _row(["a farm worker: imports and the cached kernels", f"{st['worker_s']:.2f}"]),
    ]
    if "worker_cold_s" in st:
        out.append(
            _row(["a farm worker, empty kernel cache (compiles)", f"{st['worker_cold_s']:.1f}"])
        )
    out += [
        "",
        "**Trial length** (one trial of that gait, the simulation; then its plan):",
        "",
        _row(["steps", "simulated steps", "wall [s]", "µs per step", "plan [ms]"]),
        _row(["---:", "---:", "---:", "---:", "---:"]),
    ]
    for r in f["lengths"]:
        out.append(
            _row([r["n_steps"], r["sim_steps"], f"{r['wall_s']:.2f}", f"{r['us_per_step']:.1f}",
                  f"{1e3 * r['plan_s']:.1f}"])
        )  # fmt: skip
    if f.get("farm"):
        fm = f["farm"]
        out += [
            "",
            f"**The farm** (one batch of {fm['trials']} trials on a warm pool; `learn` with "
            "generations of 2, pool start included):",
            "",
            _row(["set", "1 worker [trials/min]", "2 workers [trials/min]", "speed-up"]),
            _row(["---", "---:", "---:", "---:"]),
        ]
        for label in ("the same stable gait", "a mix of uniform draws", "learn loop"):
            m1, m2 = fm[label][:2]
            out.append(_row([label, f"{m1:.1f}", f"{m2:.1f}", f"{m2 / m1:.2f}×"]))
    if f.get("experiments"):
        out += [
            "",
            "**The paper's experiments** against their engine limit (Σ simulated steps × the raw "
            "step ÷ workers):",
            "",
            _row(["run", "trials", "simulated steps", "wall [s]", "raw step before / now [µs]",
                  "limit, raw step before [s]", "wall ÷ limit", "limit, raw step now [s]",
                  "wall ÷ limit", "waiting share"]),
            _row(["---", "---:", "---:", "---:", "---:", "---:", "---:", "---:", "---:", "---:"]),
        ]  # fmt: skip
        for label, e in f["experiments"].items():
            lb, ln = e["engine_limit_s"]["before"], e["engine_limit_s"]["now"]
            out.append(
                _row([label, e["trials"], f"{e['sim_steps']:,}", f"{e['wall_s']:.1f}",
                      f"{e['raw_us_per_step']['before']:.1f} / {e['raw_us_per_step']['now']:.1f}",
                      f"{lb:.1f}", f"{e['wall_s'] / lb:.2f}×", f"{ln:.1f}",
                      f"{e['wall_s'] / ln:.2f}×", f"{100 * e['waiting_share']:.1f} %"])
            )  # fmt: skip
    out += ["", END]
    return "\n".join(out)


def write_doc(doc: Path, figures: dict) -> None:
    """Replace the generated part of ``doc`` with :func:`doc_section` of ``figures``."""
    from comanwalk.runs.store import atomic_write_bytes

    text = doc.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{doc} has no generated section ({BEGIN!r} … {END!r})")
    head, rest = text.split(BEGIN, 1)
    atomic_write_bytes(doc, (head + doc_section(figures) + rest.split(END, 1)[1]).encode())


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


def main(argv: list[str] | None = None) -> dict:
    import argparse
    import datetime
    import json

    from comanwalk import config as cfgmod
    from comanwalk.tools import bench_setup

    ap = argparse.ArgumentParser(prog="python -m comanwalk.tools.bench", description=__doc__)
    ap.add_argument("--plot", metavar="PNG", help="also draw the simulator figures to PNG")
    ap.add_argument("--simulator-only", action="store_true", help="skip the farm and compare")
    ap.add_argument("--quick", action="store_true", help="skip the 120- and 400-trial runs")
    ap.add_argument("--cold", action="store_true", help="also time a worker compiling the kernels")
    ap.add_argument("--doc", metavar="MD", help="write the tables into MD's generated section")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    cfg = SimConfig()
    figs: dict = {
        "date": datetime.date.today().isoformat(),
        "cpu": _cpu_name(),
        "cpus": os.cpu_count(),
        "load": load,
        "timestep_s": cfg.timestep_s,
        "gait": BENCH_GAIT,
    }

    def save() -> None:  # after every part, so that a crash keeps what was measured
        if args.json:
            Path(args.json).write_text(json.dumps(figs, indent=1, default=str) + "\n")

    s = figs["simulator"] = bench_simulator()
    print(
        f"simulator (dt = {1e3 * cfg.timestep_s:.3f} ms, a trial of {_gait_text()}; load "
        f"average {load:.2f} on {os.cpu_count()} CPUs), medians of {s['repeats']}:"
    )
    print(f"  compiled loop      {s['full_us_per_step']:7.1f} µs/step  ({s['loop']})")
    print(f"  Python loop        {s['reference_us_per_step']:7.1f} µs/step  (loop='reference')")
    print(f"  raw stepSimulation {s['raw_us_per_step']:7.1f} µs/step  (same model and settings)")
    print(
        f"  raw step, shapes loaded {s['raw_before_us_per_step']:7.1f} µs/step  (the load "
        "before collision and visual shapes were skipped)"
    )
    print(
        f"  ratio              {s['ratio']:7.2f}×   (target ≤ 2.0×; Python loop "
        f"{s['reference_ratio']:.2f}×)"
    )
    print(f"  real-time factor   {s['real_time_factor']:7.2f}    (one core)")
    print(f"  peak memory        {s['peak_rss_mb']:7.0f} MB")
    from comanwalk.tools import bench_kernel

    prof = figs["profile"] = bench_kernel.profile(gait_args=BENCH_GAIT)
    print(
        "  where a compiled step goes (µs, engine calls timed alone in compiled loops; least of 5):"
    )
    for name, us in prof.items():
        print(f"    {name:34s} {us:6.1f}")
    save()
    p = figs["plans"] = bench_setup.bench_plans()
    print(
        f"a trial's set-up ({p['plans']} uniform draws at 0.05 m/s, {p['infeasible']} "
        f"infeasible, {p['samples_mean']:.0f} plan samples on average; each the median of 5):"
    )
    print(
        f"  plan, compiled posture     {p['plan_ms']:6.1f} ms mean, {p['plan_median_ms']:.1f} "
        f"median, {p['plan_max_ms']:.1f} largest (target ≤ 10 ms)"
    )
    print(
        f"  plan, reference posture    {p['plan_reference_ms']:6.1f} ms mean, "
        f"{p['plan_reference_median_ms']:.1f} median (array iterations)"
    )
    print(f"  schedule                   {p['schedule_ms']:6.1f} ms mean")
    st = figs["startup"] = bench_setup.bench_startup(cold=args.cold)
    print("start-up (wall time of a fresh process, median of 3):")
    print(f"  comanwalk --help           {st['cli_help_s']:6.2f} s")
    print(f"  farm worker (cached)       {st['worker_s']:6.2f} s")
    if "worker_cold_s" in st:
        print(f"  farm worker (compiling)    {st['worker_cold_s']:6.1f} s")
    save()
    lengths = figs["lengths"] = trial_length_table()
    save()
    print(f"trial length (one trial of {_gait_text()}, median of 3):")
    print("  steps  sim steps   wall s   µs/step   plan s")
    for row in lengths:
        print(
            f"  {row['n_steps']:5d}  {row['sim_steps']:9d}  {row['wall_s']:7.2f}  "
            f"{row['us_per_step']:8.1f}  {row['plan_s']:7.2f}{'  (fell)' if row['fell'] else ''}"
        )
    if args.plot:
        plot(s, prof, lengths, args.plot)
        print(f"  figure: {args.plot}")
    if not args.simulator_only:
        from comanwalk.tools import bench_compare, bench_learn

        figs["farm"] = bench_learn.main([])
        save()
        if not args.quick:
            from comanwalk.experiments import experiment_config

            runs = {
                "`comanwalk learn --speed 0.05` (built-in)": cfgmod.Config(),
                "`comanwalk learn --config experiments/coman_0.15mps.toml`": experiment_config(
                    "0.15"
                ),
            }
            figs["experiments"] = {}
            for label, run_cfg in runs.items():
                e = figs["experiments"][label] = bench_setup.experiment(run_cfg, raw_step_us)
                save()
                lb, ln = e["engine_limit_s"]["before"], e["engine_limit_s"]["now"]
                print(
                    f"{label}: {e['trials']} trials, {e['wall_s']:.1f} s wall; engine limit "
                    f"{lb:.1f} s with the raw step before ({e['wall_s'] / lb:.2f}×, target ≤ "
                    f"1.25×), {ln:.1f} s now ({e['wall_s'] / ln:.2f}×); Σ trial wall "
                    f"{e['trial_wall_sum_s']:.1f} s, waiting share "
                    f"{100 * e['waiting_share']:.1f} %; {e['stable']} stable"
                )
        bench_compare.main([])
    save()
    if args.doc:
        write_doc(Path(args.doc), figs)
        print(f"tables written to {args.doc}")
    return figs


if __name__ == "__main__":
    main()
