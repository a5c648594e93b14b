"""Overlap-stage benchmark: whole-stage time, per-step time and quality on shipped worlds.

Prints a table and writes JSON to ``benchmarks/results/overlap.json``.

    python benchmarks/overlap.py                       # abcd, L = 21 and 11, all objectives
    python benchmarks/overlap.py --worlds all --repeats 3
    python benchmarks/overlap.py --cold                # also time a cold build (temp cache)

"warm" runs reuse the in-process solver (and the compiled library on disk); the
first run of each structure is reported separately as "first" (it includes
loading or building the solver). ``--cold`` builds into an empty temporary cache
directory, so it includes code generation and gcc.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import casadi as cs
import numpy as np

from cdviz.overlap import OverlapOptions, SolverCache, run_overlap_stage
from cdviz.world import load_world, shipped_worlds

RESULTS = Path(__file__).resolve().parent / "results" / "overlap.json"
TARGETS = {("abcd", "mcd", 21): (0.5, 10.0), ("abcd", "mcd", 11): (0.3, None)}
"""Issue 3's speed targets: (whole-stage median [s], p95 per MPC step [ms])."""


def bench(
    world_name: str,
    objective: str,
    horizon: int,
    repeats: int,
    options: OverlapOptions,
    cache: SolverCache,
):
    world = load_world(world_name)
    settings = dataclasses.replace(world.planner, objective=objective, horizon=horizon)
    t0 = time.perf_counter()
    first = run_overlap_stage(world, settings, options=options, cache=cache)
    first_s = time.perf_counter() - t0
    runs = []
    cpu = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        c0 = time.process_time()
        result = run_overlap_stage(world, settings, options=options, cache=cache)
        cpu.append(time.process_time() - c0)
        runs.append((time.perf_counter() - t0, result))
    totals = np.array([t for t, _ in runs])
    steps = np.concatenate([np.asarray(r.step_ms) for _, r in runs])
    steps_cpu = np.concatenate([np.asarray(r.step_cpu_ms) for _, r in runs])
    last = runs[-1][1]
    return {
        "world": world_name,
        "objective": objective,
        "horizon": horizon,
        "status": last.status,
        "message": last.message,
        "steps": len(last.step_ms),
        "first_s": first_s,
        "first_build_s": first.build_s,
        "warm_median_s": float(np.median(totals)),
        "warm_min_s": float(np.min(totals)),
        # CPU time of this process: on a shared, oversubscribed machine the wall time
        # includes waiting for a core; CPU time is what an idle machine would take.
        "warm_cpu_median_s": float(np.median(cpu)),
        "step_median_ms": float(np.median(steps)),
        "step_p95_ms": float(np.percentile(steps, 95)),
        "step_cpu_median_ms": float(np.median(steps_cpu)),
        "step_cpu_p95_ms": float(np.percentile(steps_cpu, 95)),
        "iterations": last.iterations,
        "failures": last.failures,
        "summed_overlap": last.summed_overlap,
        "touched": len(last.touched),
        "fixed_violations": list(last.fixed_violations),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", default="abcd", help="comma-separated names, or 'all'")
    parser.add_argument("--objectives", default="mcd,mcr,shortest")
    parser.add_argument("--horizons", default="21,11")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cold", action="store_true", help="time a cold build in a temp cache")
    parser.add_argument("--no-compile", action="store_true", help="uncompiled casadi solver")
    args = parser.parse_args()

    names = shipped_worlds() if args.worlds == "all" else args.worlds.split(",")
    options = OverlapOptions(compile=not args.no_compile)
    rows = []
    cold = []
    if args.cold:
        for name in names:
            world = load_world(name)
            with tempfile.TemporaryDirectory() as tmp:
                cold_options = dataclasses.replace(options, cache_dir=tmp)
                t0 = time.perf_counter()
                result = run_overlap_stage(world, options=cold_options, cache=SolverCache())
                total = time.perf_counter() - t0
            cold.append(
                {
                    "world": name,
                    "objective": world.planner.objective,
                    "horizon": world.planner.horizon,
                    "build_s": result.build_s,
                    "total_s": total,
                    "status": result.status,
                }
            )
            print(
                f"cold {name:10s} {world.planner.objective:8s} L={world.planner.horizon}: "
                f"build {result.build_s:.2f} s, build + run {total:.2f} s ({result.status})"
            )
    cache = SolverCache()
    header = (
        f"{'world':10s} {'objective':9s} {'L':>3s} {'status':13s} {'T':>4s} {'first s':>8s} "
        f"{'warm med s':>10s} {'cpu med s':>9s} {'step med':>9s} {'step p95':>9s} {'cpu p95':>8s} {'fail':>4s} "
        f"{'sum L':>7s} {'touched':>7s}"
    )
    print(header)
    print("-" * len(header))
    for name in names:
        for horizon in (int(h) for h in args.horizons.split(",")):
            for objective in args.objectives.split(","):
                row = bench(name, objective, horizon, args.repeats, options, cache)
                rows.append(row)
                print(
                    f"{name:10s} {objective:9s} {horizon:3d} {row['status']:13s} "
                    f"{row['steps']:4d} {row['first_s']:8.2f} {row['warm_median_s']:10.3f} {row['warm_cpu_median_s']:9.3f} "
                    f"{row['step_median_ms']:9.2f} {row['step_p95_ms']:9.2f} {row['step_cpu_p95_ms']:8.2f} "
                    f"{row['failures']:4d} {row['summed_overlap']:7.2f} {row['touched']:7d}",
                    flush=True,
                )
    for row in rows:
        target = TARGETS.get((row["world"], row["objective"], row["horizon"]))
        if target is None:
            continue
        median_s, p95_ms = target
        line = (
            f"target {row['world']} {row['objective']} L={row['horizon']}: whole stage "
            f"<= {median_s} s (wall {row['warm_median_s']:.3f}, cpu "
            f"{row['warm_cpu_median_s']:.3f})"
        )
        if p95_ms is not None:
            line += (
                f", p95 step <= {p95_ms} ms (wall {row['step_p95_ms']:.2f}, cpu "
                f"{row['step_cpu_p95_ms']:.2f})"
            )
        print(line)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(
        json.dumps(
            {
                "casadi": str(cs.CasadiMeta.version()),
                "machine": platform.platform(),
                "processor": platform.processor(),
                "compile": not args.no_compile,
                "rows": rows,
                "cold": cold,
            },
            indent=2,
        )
    )
    print(f"wrote {RESULTS}")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores while measuring")


if __name__ == "__main__":
    main()
