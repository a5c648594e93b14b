"""Bounded resources: cancel latency, and time and peak memory on adversarial valid worlds.

Prints two tables and writes JSON to ``benchmarks/results/bounds.json``.

    python benchmarks/bounds.py            # cancel latencies and every world case
    python benchmarks/bounds.py --cancel   # only the cancel latencies

Cancel latency: the work runs in a thread, the token is cancelled after each of a few
delays, and the time from ``cancel()`` to the raised ``CancelledError`` is recorded
(stage 2 placing 256-vertex stars, ``verify_plan`` on a long sweep, a grid reference over
500 fixed obstacles). World cases each run in a subprocess under ``RLIMIT_AS`` = 2 GB:
wall time, peak RSS and how it ended. The worlds are the ones of ``tests/test_bounds.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from test_bounds import (  # noqa: E402 - the worlds are the tests'
    MEMORY_CAP,
    crowd_world,
    long_plan,
    run_and_cancel,
    star,
    star_world,
    straight_probe,
)

from cdviz.displace import run_displacement_stage  # noqa: E402
from cdviz.dynamics import robot_model  # noqa: E402
from cdviz.grid import solve_mcr  # noqa: E402
from cdviz.verify import verify_plan  # noqa: E402
from cdviz.world import Box, Obstacle, Robot, World  # noqa: E402

DELAYS = (0.1, 0.3, 0.7)
"""When the token is cancelled after the work started [s]."""

CASES = {
    "7 star obstacles: stage 2 + check": """
        from cdviz.plan import displace_and_check
        world = star_world(7)
        plan = displace_and_check(world, straight_probe(world))
        print(f"verified={plan.verified} moved={len(plan.displaced)}")
    """,
    "7 star obstacles, 256-vertex star robot": """
        from cdviz.plan import displace_and_check
        from cdviz.world import Robot
        import dataclasses
        world = star_world(7)
        world = dataclasses.replace(world, robot=dataclasses.replace(world.robot, shape=star(256, 0.3, 0.15)))
        plan = displace_and_check(world, straight_probe(world))
        print(f"verified={plan.verified} moved={len(plan.displaced)}")
    """,
    "500 obstacles: stage 2 + check": """
        from cdviz.plan import displace_and_check
        world = crowd_world(500)
        plan = displace_and_check(world, straight_probe(world))
        print(f"verified={plan.verified} moved={len(plan.displaced)} unresolved={len(plan.unresolved)}")
    """,
    "500 obstacles: MCD reference at 0.1 m": """
        from cdviz.grid import solve_mcd
        r = solve_mcd(crowd_world(500), 0.1)
        print(f"{r.status} nodes={r.grid_nodes} cost={r.cost:.3g}")
    """,
    "20 km world: MCR at 0.1 m": """
        from cdviz.errors import CdvizError
        from cdviz.grid import solve_mcr
        try:
            solve_mcr(huge_world(), 0.1)
        except CdvizError as error:
            print("refused:", str(error)[:90])
    """,
    "20 km world: seed route (adapted resolution)": """
        from cdviz.grid import seed_route
        route, r = seed_route(huge_world())
        print(f"{r.status} resolution={r.resolution:g} nodes={r.grid_nodes}")
    """,
}


def cancel_latencies() -> list[dict[str, object]]:
    """Seconds from cancel() to CancelledError, per kind of work and delay."""
    stars = star_world(7)
    probe = straight_probe(stars)
    model = robot_model(probe.model, probe.dt, probe.limits)
    dense = model.densify(probe.states_array, probe.controls_array, 4)
    open_world = World(
        name="open",
        bounds=(0.0, 0.0, 40.0, 20.0),
        robot=Robot(shape=star(64, 0.4, 0.2), start=(1.0, 1.0, 0.0), goal=(39.0, 19.0, 0.0)),
    )
    plan = long_plan(open_world, 6)
    crowd = crowd_world(500)
    fixed = World(
        name="fixed",
        bounds=crowd.bounds,
        robot=Robot(shape=Box(size=(0.3, 0.2)), start=crowd.robot.start, goal=crowd.robot.goal),
        obstacles=tuple(
            Obstacle(id=o.id, shape=o.shape, pose=o.pose, movable=False) for o in crowd.obstacles
        ),
    )
    work = {
        "stage 2 (7 stars)": lambda token: run_displacement_stage(stars, dense, cancel=token),
        "verify_plan (long sweep)": lambda token: verify_plan(open_world, plan, cancel=token),
        "grid MCR (500 fixed)": lambda token: solve_mcr(
            fixed, 0.1, headings=16, cancel=lambda: token.cancelled
        ),
    }
    rows = []
    for name, job in work.items():
        for delay in DELAYS:
            error, latency = run_and_cancel(job, delay)
            rows.append(
                {
                    "work": name,
                    "delay_s": delay,
                    "raised": type(error).__name__ if error else "finished first",
                    "latency_ms": 1e3 * latency,
                }
            )
    return rows


def world_case(name: str, body: str) -> dict[str, object]:
    """Run one case under the 2 GB cap: wall time, peak RSS, exit code and last line."""
    script = (
        textwrap.dedent(
            f"""
        import resource, sys
        resource.setrlimit(resource.RLIMIT_AS, ({MEMORY_CAP}, {MEMORY_CAP}))
        sys.path.insert(0, {str(ROOT / "tests")!r})
        from test_bounds import *
        """
        )
        + textwrap.dedent(body)
        + "\nprint(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
    )
    t0 = time.perf_counter()
    try:
        result = subprocess.run(
            [sys.executable, "-c", script],
            capture_output=True,
            check=False,
            text=True,
            timeout=300,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
        code, out = result.returncode, (result.stdout + result.stderr).strip().splitlines()
    except subprocess.TimeoutExpired:
        code, out = -1, ["timeout after 300 s"]
    wall = time.perf_counter() - t0
    peak = float(out.pop()) / 1e3 if code == 0 and out and out[-1].isdigit() else None
    return {
        "case": name,
        "wall_s": wall,
        "peak_rss_mb": peak,  # the child's own maximum resident set [MB]
        "exit": code,
        "result": out[-1] if out else "",
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cancel", action="store_true", help="only the cancel latencies")
    args = parser.parse_args()
    latencies = cancel_latencies()
    print("cancel latency (cancel() -> CancelledError)")
    print(f"{'work':28s} {'delay [s]':>9s} {'raised':>16s} {'latency [ms]':>12s}")
    for row in latencies:
        print(
            f"{row['work']:28s} {row['delay_s']:9.1f} {row['raised']:>16s} "
            f"{row['latency_ms']:12.1f}"
        )
    cases = [] if args.cancel else [world_case(n, b) for n, b in CASES.items()]
    if cases:
        print("\nadversarial worlds under a 2 GB address-space cap")
        print(f"{'case':46s} {'wall [s]':>8s} {'peak [MB]':>9s} {'exit':>4s}  result")
        for row in cases:
            peak = row["peak_rss_mb"]
            shown = f"{peak:9.0f}" if isinstance(peak, float) else f"{'-':>9s}"
            print(
                f"{row['case']:46s} {row['wall_s']:8.1f} {shown} {row['exit']:4d}  {row['result']}"
            )
    load = os.getloadavg()[0]
    out = ROOT / "benchmarks" / "results" / "bounds.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "load_1min": load},
        "cancel": latencies,
        "worlds": cases,
    }
    out.write_text(json.dumps(record, indent=1))
    print(f"\nwrote {out}  (load average {load:.1f} on {os.cpu_count()} cpus)")


if __name__ == "__main__":
    main()
