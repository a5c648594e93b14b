"""Displacement-stage and end-to-end benchmark: time per obstacle, quality, solve per world.

Prints tables and writes JSON to ``benchmarks/results/displace.json``.

    python benchmarks/displace.py                    # shipped worlds, all objectives
    python benchmarks/displace.py --worlds abcd tutorial --repeats 3
    python benchmarks/displace.py --no-cli           # skip timing the `cdviz solve` process

Per obstacle: each shipped world's overlap-stage trajectory is densified and stage 2
runs ``--repeats`` times on it; per obstacle the fastest repeat counts (wall and
process CPU time: the machine is shared, CPU time is the steadier figure). A
seeded synthetic set (random circles, boxes and polygons on arcs, every motion)
adds samples. Quality: on abcd, MCD's total displacement and MCR's displaced
count against the shortest-path baseline's (issue 4: <= 0.82 and <= 0.75).
End to end: ``cdviz.plan.solve`` per world and objective (the solver cache is
warm after the first call of each structure), and ``cdviz solve abcd -o`` as a
process, start to plan written.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cdviz.displace import run_displacement_stage
from cdviz.dynamics import robot_model
from cdviz.overlap import run_overlap_stage
from cdviz.plan import SUBSTEPS, solve
from cdviz.world import (
    OBJECTIVES,
    Box,
    Circle,
    Obstacle,
    Polygon,
    Robot,
    World,
    load_world,
    shipped_worlds,
)

RESULTS = Path(__file__).resolve().parent / "results" / "displace.json"


def kind(obstacle: Obstacle) -> str:
    shape = {"circle": "circle", "box": "box", "polygon": "polygon"}[obstacle.shape.type]
    return f"{shape}/{obstacle.motion}"


def stage2_samples(world: World, poses: np.ndarray, repeats: int, label: str) -> list[dict]:
    runs = [run_displacement_stage(world, poses) for _ in range(repeats)]
    first = runs[0]
    wall = np.min([r.per_obstacle_ms for r in runs], axis=0) if first.timed_ids else []
    cpu = np.min([r.per_obstacle_cpu_ms for r in runs], axis=0) if first.timed_ids else []
    unresolved = dict(first.unresolved)
    return [
        {
            "source": label,
            "id": oid,
            "kind": kind(world.obstacle(oid)),
            "wall_ms": float(w),
            "cpu_ms": float(c),
            "resolved": oid not in unresolved,
        }
        for oid, w, c in zip(first.timed_ids, wall, cpu, strict=True)
    ]


def synthetic_worlds(count: int, seed: int = 7) -> list[tuple[World, np.ndarray]]:
    """Random fields on random arcs (the hand-made kind of tests/test_displace.py)."""
    rng = np.random.default_rng(seed)
    out = []
    for n in range(count):
        robot_shape = (
            Box((0.6, 0.4)),
            Circle(0.25),
            Polygon(((-0.3, -0.3), (0.4, -0.3), (0.4, 0.0), (0.0, 0.0), (0.0, 0.3), (-0.3, 0.3))),
        )[n % 3]
        obstacles: list[Obstacle] = []
        polys = []
        from cdviz.geometry import footprint

        for k in range(40):
            if len(obstacles) >= 12:
                break
            pose = (
                float(rng.uniform(1.5, 8.5)),
                float(rng.uniform(-3.0, 3.0)),
                float(rng.uniform(-3, 3)),
            )
            pick = k % 3
            if pick == 0:
                shape = Circle(float(rng.uniform(0.2, 0.6)))
            elif pick == 1:
                shape = Box((float(rng.uniform(0.2, 1.2)), float(rng.uniform(0.2, 0.8))))
            else:
                shape = Polygon(((-0.4, -0.3), (0.5, -0.3), (0.3, 0.1), (0.5, 0.5), (-0.3, 0.4)))
            poly = footprint(shape, pose)
            if any(poly.intersects(p) for p in polys):
                continue
            polys.append(poly)
            motion = (
                "rigid"
                if pick == 0
                else ("rigid", "rigid", "translate", "rotate")[int(rng.integers(0, 4))]
            )
            obstacles.append(Obstacle(f"s{k}", shape, pose, motion=motion))
        world = World(
            name=f"synthetic-{n}",
            bounds=(0.0, -4.0, 10.0, 4.0),
            robot=Robot(shape=robot_shape, start=(1.0, 0.0, 0.0), goal=(9.0, 0.0, 0.0)),
            obstacles=tuple(obstacles),
        )
        radius = float(rng.uniform(4, 9))
        a = np.linspace(2.2, 0.95, 200)
        cy = -radius + float(rng.uniform(-1, 1))
        poses = np.column_stack([5 + radius * np.cos(a), cy + radius * np.sin(a), a + math.pi / 2])
        out.append((world, poses))
    return out


def summary(values) -> dict:
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return {"n": 0}
    return {
        "n": int(len(v)),
        "median": float(np.median(v)),
        "p95": float(np.percentile(v, 95)),
        "max": float(np.max(v)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--worlds", nargs="*", default=None, help="shipped world names (default all)"
    )
    parser.add_argument("--objectives", nargs="*", default=list(OBJECTIVES))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--synthetic", type=int, default=12, help="synthetic worlds")
    parser.add_argument(
        "--no-cli", action="store_true", help="skip the `cdviz solve` process timing"
    )
    args = parser.parse_args()
    names = args.worlds or shipped_worlds()

    samples: list[dict] = []
    solves: list[dict] = []
    print(
        f"{'world':<10} {'obj':<9} {'ok':<5} {'moved':>5} {'total m':>8} {'rot':>6} "
        f"{'path m':>7} {'stage1 s':>8} {'stage2 s':>8} {'verify s':>8} {'solve s':>8}"
    )
    for name in names:
        world = load_world(name)
        for objective in args.objectives:
            settings = dataclasses.replace(world.planner, objective=objective)
            # Per-obstacle timings on this world's own stage-1 trajectory.
            overlap = run_overlap_stage(world, settings)
            model = robot_model(world.robot.model, settings.dt, world.robot.limits)
            poses = model.densify(overlap.states, overlap.controls, SUBSTEPS)
            samples += stage2_samples(world, poses, args.repeats, f"{name}/{objective}")
            # End to end (the solver is warm now: this is the cached-solver time).
            t0 = time.perf_counter()
            plan = solve(world, settings)
            wall = time.perf_counter() - t0
            m = plan.metrics
            row = {
                "world": name,
                "objective": objective,
                "verified": plan.verified,
                "problems": list(plan.problems),
                "solve_s": wall,
                **{
                    k: m[k]
                    for k in (
                        "reached_goal",
                        "displaced_count",
                        "total_displacement",
                        "total_rotation",
                        "path_length",
                        "overlap_stage_s",
                        "displacement_stage_s",
                        "verify_s",
                        "overlap_status",
                        "touched_count",
                        "unresolved_count",
                    )
                },
            }
            solves.append(row)
            print(
                f"{name:<10} {objective:<9} {str(plan.verified):<5} {m['displaced_count']:>5} "
                f"{m['total_displacement']:>8.2f} {m['total_rotation']:>6.2f} {m['path_length']:>7.2f} "
                f"{m['overlap_stage_s']:>8.2f} {m['displacement_stage_s']:>8.3f} {m['verify_s']:>8.3f} {wall:>8.2f}"
                + ("" if plan.verified else f"  <- {plan.problems[0][:70]}")
            )

    for world, poses in synthetic_worlds(args.synthetic):
        samples += stage2_samples(world, poses, args.repeats, world.name)

    print("\nper obstacle (fastest of the repeats) [ms]")
    print(
        f"{'set':<22} {'n':>4} {'wall med':>9} {'wall p95':>9} {'cpu med':>8} {'cpu p95':>8} {'cpu max':>8} {'unres':>5}"
    )
    groups: dict[str, list[dict]] = {
        "all": samples,
        "shipped": [
            s for s in samples if "/" in s["source"] and not s["source"].startswith("synthetic")
        ],
        "synthetic": [s for s in samples if s["source"].startswith("synthetic")],
    }
    for k in sorted({s["kind"] for s in samples}):
        groups[k] = [s for s in samples if s["kind"] == k]
    table = {}
    for label, group in groups.items():
        wall = summary([s["wall_ms"] for s in group])
        cpu = summary([s["cpu_ms"] for s in group])
        unresolved = sum(not s["resolved"] for s in group)
        table[label] = {"wall_ms": wall, "cpu_ms": cpu, "unresolved": unresolved}
        if wall["n"]:
            print(
                f"{label:<22} {wall['n']:>4} {wall['median']:>9.1f} {wall['p95']:>9.1f} "
                f"{cpu['median']:>8.1f} {cpu['p95']:>8.1f} {cpu['max']:>8.1f} {unresolved:>5}"
            )

    quality = {}
    by = {(r["world"], r["objective"]): r for r in solves}
    if all(("abcd", o) in by for o in ("mcd", "mcr", "shortest")):
        base = by[("abcd", "shortest")]
        mcd, mcr = by[("abcd", "mcd")], by[("abcd", "mcr")]
        quality = {
            "mcd_displacement_ratio": mcd["total_displacement"] / base["total_displacement"]
            if base["total_displacement"]
            else None,
            "mcr_count_ratio": mcr["displaced_count"] / base["displaced_count"]
            if base["displaced_count"]
            else None,
            "mcd_verified": mcd["verified"],
            "mcr_verified": mcr["verified"],
            "shortest_verified": base["verified"],
        }
        print(
            "\nabcd quality (issue 4 targets: MCD displacement <= 0.82 x shortest, MCR count <= 0.75 x)"
        )
        print(
            f"  MCD total displacement {mcd['total_displacement']:.2f} m vs shortest {base['total_displacement']:.2f} m"
            f" -> {quality['mcd_displacement_ratio']:.3f}"
            if quality["mcd_displacement_ratio"] is not None
            else "  -"
        )
        print(
            f"  MCR displaced {mcr['displaced_count']} vs shortest {base['displaced_count']}"
            f" -> {quality['mcr_count_ratio']:.3f}"
            + ("" if mcr["verified"] else "  (MCR plan NOT verified)")
        )

    cli = {}
    exe = shutil.which("cdviz")
    if not args.no_cli and exe:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "plan.json"
            times = []
            for _ in range(max(1, args.repeats)):
                t0 = time.perf_counter()
                proc = subprocess.run(
                    [exe, "solve", "abcd", "-o", str(out)],
                    check=False,
                    capture_output=True,
                    text=True,
                )
                times.append(time.perf_counter() - t0)
            cli = {
                "command": "cdviz solve abcd -o plan.json",
                "exit": proc.returncode,
                "wall_s": times,
                "plan_written": out.exists(),
            }
            print(
                f"\n`cdviz solve abcd -o plan.json` (process start to plan written): "
                f"{', '.join(f'{t:.2f}' for t in times)} s, exit {proc.returncode} (target <= 5 s warm)"
            )

    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(
        json.dumps(
            {
                "machine": {
                    "python": sys.version.split()[0],
                    "platform": platform.platform(),
                    "cpus": os.cpu_count(),
                    "load": os.getloadavg(),
                },
                "repeats": args.repeats,
                "per_obstacle": table,
                "samples": samples,
                "solves": solves,
                "abcd_quality": quality,
                "cli": cli,
            },
            indent=2,
        )
        + "\n"
    )
    print(
        f"\nwrote {RESULTS}  (load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cpus: timings are noisy)"
    )


if __name__ == "__main__":
    main()
