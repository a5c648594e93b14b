"""Displacement-stage and end-to-end benchmark: time per obstacle, quality, solve per world.

Prints tables and writes JSON to ``benchmarks/results/displace.json``.

    python benchmarks/displace.py                    # shipped worlds, all objectives
    python benchmarks/displace.py --worlds abcd tutorial --repeats 3
    python benchmarks/displace.py --no-cli           # skip timing the `cdviz solve` process
    python benchmarks/displace.py --poses p.npz      # stage-1 poses saved once, then reused

With ``--poses`` the stage-1 trajectories are written to that file the first time
and read back after, so stage 2 before and after a change sees the same input
(the overlap stage changes too; its trajectories would otherwise differ).

Per obstacle: each shipped world's overlap-stage trajectory is densified and stage 2
runs ``--repeats`` times on it; per obstacle the fastest repeat counts (wall and
process CPU time: the machine is shared, CPU time is the steadier figure). A
seeded synthetic set (random circles, boxes and polygons on arcs, every motion)
adds samples. Stage-2 quality per world: the summed displacement [m], the summed
objective (squared vertex displacements, the paper's) [m^2], moved and unresolved
counts, on the same trajectories the timings use. Quality: on abcd, MCD's total displacement and MCR's displaced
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
    Shape,
    World,
    load_world,
    shipped_worlds,
)

RESULTS = Path(__file__).resolve().parent / "results" / "displace.json"


def kind(obstacle: Obstacle) -> str:
    shape = {"circle": "circle", "box": "box", "polygon": "polygon"}[obstacle.shape.type]
    return f"{shape}/{obstacle.motion}"


def vertex_cost(obstacle: Obstacle, to_pose) -> float:
    """The paper's objective for one obstacle: summed squared vertex displacement [m^2]."""
    from cdviz.geometry import body_vertices, transform_points

    v = body_vertices(obstacle.shape)
    moved = transform_points(v, to_pose) - transform_points(v, obstacle.pose)
    return float(np.sum(moved**2))


def stage2_quality(world: World, result) -> dict:
    return {
        "total_displacement": float(sum(d.distance for d in result.displacements)),
        "total_rotation": float(sum(d.rotation for d in result.displacements)),
        "objective": float(
            sum(vertex_cost(world.obstacle(d.id), d.to_pose) for d in result.displacements)
        ),
        "moved": len(result.displacements),
        "unresolved": len(result.unresolved),
    }


def stage2_samples(
    world: World, poses: np.ndarray, repeats: int, label: str, quality: dict | None = None
) -> list[dict]:
    runs = [run_displacement_stage(world, poses) for _ in range(repeats)]
    first = runs[0]
    if quality is not None:
        quality[label] = stage2_quality(world, first)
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
        polys: list = []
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
            shape: Shape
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
    parser.add_argument(
        "--poses",
        type=Path,
        default=None,
        help="stage-1 dense poses per world/objective (.npz): written if absent, else reused",
    )
    parser.add_argument(
        "--no-solve", action="store_true", help="skip the end-to-end plan.solve per world"
    )
    args = parser.parse_args()
    names = args.worlds or shipped_worlds()
    cached: dict[str, np.ndarray] = {}
    if args.poses is not None and args.poses.exists():
        with np.load(args.poses) as data:
            cached = {k: data[k] for k in data.files}
    fresh: dict[str, np.ndarray] = {}
    stage2: dict[str, dict] = {}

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
            key = f"{name}/{objective}"
            if key in cached:
                poses = cached[key]
            else:
                overlap = run_overlap_stage(world, settings)
                model = robot_model(world.robot.model, settings.dt, world.robot.limits)
                poses = model.densify(overlap.states, overlap.controls, SUBSTEPS)
            fresh[key] = poses
            samples += stage2_samples(world, poses, args.repeats, key, stage2)
            if args.no_solve:
                continue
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

    if args.poses is not None and not args.poses.exists():
        args.poses.parent.mkdir(parents=True, exist_ok=True)
        np.savez(args.poses, **fresh)  # type: ignore[arg-type]
        print(f"saved stage-1 poses to {args.poses}")

    for world, poses in synthetic_worlds(args.synthetic):
        samples += stage2_samples(world, poses, args.repeats, world.name, stage2)

    print("\nstage-2 quality on the timed trajectories")
    print(
        f"{'trajectory':<22} {'moved':>5} {'unres':>5} {'sum m':>8} {'sum rad':>8} {'objective m2':>12}"
    )
    for label, q in stage2.items():
        print(
            f"{label:<22} {q['moved']:>5} {q['unresolved']:>5} {q['total_displacement']:>8.3f} "
            f"{q['total_rotation']:>8.3f} {q['objective']:>12.4f}"
        )
    shipped_q = [q for label, q in stage2.items() if "/" in label]
    if shipped_q:
        print(
            f"{'shipped, summed':<22} {sum(q['moved'] for q in shipped_q):>5} "
            f"{sum(q['unresolved'] for q in shipped_q):>5} "
            f"{sum(q['total_displacement'] for q in shipped_q):>8.3f} "
            f"{sum(q['total_rotation'] for q in shipped_q):>8.3f} "
            f"{sum(q['objective'] for q in shipped_q):>12.4f}"
        )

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
    groups["polygons (box+polygon)"] = [s for s in samples if not s["kind"].startswith("circle")]
    groups["rigid polygons"] = [s for s in samples if s["kind"] in ("box/rigid", "polygon/rigid")]
    for k in sorted({s["kind"] for s in samples}):
        groups[k] = [s for s in samples if s["kind"] == k]
    table: dict[str, dict] = {}
    for label, group in groups.items():
        wall_t = summary([s["wall_ms"] for s in group])
        cpu_t = summary([s["cpu_ms"] for s in group])
        unresolved = sum(not s["resolved"] for s in group)
        table[label] = {"wall_ms": wall_t, "cpu_ms": cpu_t, "unresolved": unresolved}
        if wall_t["n"]:
            print(
                f"{label:<22} {wall_t['n']:>4} {wall_t['median']:>9.1f} {wall_t['p95']:>9.1f} "
                f"{cpu_t['median']:>8.1f} {cpu_t['p95']:>8.1f} {cpu_t['max']:>8.1f} {unresolved:>5}"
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
                "stage2_quality": stage2,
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
