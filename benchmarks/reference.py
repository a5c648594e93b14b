"""Benchmark: grid references (exact / greedy MCR, MCD) on the shipped worlds.

Run ``python benchmarks/reference.py``: the yardstick table, ``mcd-reference`` and
``mcr-exact`` as ``cdviz gap`` runs them (each world's default grid,
:func:`cdviz.grid.reference_grid`, and :data:`cdviz.compare.REFERENCE_TIME_LIMIT`):
per world the status (``optimal`` or ``time_limit`` with a lower bound), cost, bound,
wall and CPU time, and the same MCD search as the planner calls it
(``cdviz.planner.routes.mcd_route``). ``--full`` adds the older sections (resolution
ladders, greedy against exact; ``--quick`` for fewer repeats and resolutions,
``--gap`` to add gap reports against the two-stage planner).
Prints Markdown tables and writes ``benchmarks/results/reference.json``.
``--seeded N`` instead compares the paper's MPC, the default two-stage planner and
the one seeded with the exact MCR route (``plan.solve(..., seed="mcr-exact")``) on
the shipped worlds and N random worlds per robot (disk, L); it writes
``benchmarks/results/reference_seeded.json``.

Timings are wall-clock on a shared 2-core machine: expect +-30 % noise, more
when other jobs run. The JSON records the load average next to each number.
Nothing here asserts speed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from cdviz.compare import REFERENCE_TIME_LIMIT, gap_report
from cdviz.grid import reference_grid, solve_mcd, solve_mcr
from cdviz.world import Circle, Objective, Obstacle, Robot, World, load_world, shipped_worlds

RESULTS = Path(__file__).resolve().parent / "results" / "reference.json"


def _load() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


def _num(v: float) -> float | None:
    return None if not math.isfinite(v) else v


def _row(name: str, r, repeats: list[float]) -> dict[str, Any]:
    return {
        "world": name,
        "objective": r.objective,
        "method": r.method,
        "resolution": r.resolution,
        "headings": r.headings,
        "status": r.status,
        "cost": _num(r.cost),
        "lower_bound": _num(r.lower_bound),
        "greedy_cost": _num(r.greedy_cost),
        "obstacles": list(r.obstacle_ids),
        "grid_nodes": r.grid_nodes,
        "regions": r.regions,
        "nodes_expanded": r.nodes_expanded,
        "labels": r.labels,
        "build_s": r.build_s,
        "elapsed_s_median": statistics.median(repeats),
        "elapsed_s_all": repeats,
        "load_avg_1min": _load(),
    }


def run(fn, repeats: int, **kwargs):
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn(**kwargs)
        times.append(time.perf_counter() - t0)
    return result, times


def random_world(seed: int, robot: str = "disk") -> World:
    """53 non-overlapping circles (r 0.5-1 m) in a 30 x 10 m corridor, disk robot r 0.5
    (``robot="L"``: abcd's L-shaped robot instead)."""
    rng = np.random.default_rng(seed)
    obstacles: list[Obstacle] = []
    while len(obstacles) < 53:
        r = float(rng.uniform(0.5, 1.0))
        x, y = float(rng.uniform(3.0, 27.0)), float(rng.uniform(-5.0 + r, 5.0 - r))
        if all(
            math.hypot(x - o.pose[0], y - o.pose[1]) > r + o.shape.radius + 0.05  # type: ignore[union-attr]
            for o in obstacles
        ):
            obstacles.append(Obstacle(f"o{len(obstacles)}", Circle(r), (x, y, 0.0)))
    shape = Circle(0.5) if robot == "disk" else load_world("abcd").robot.shape
    return World(
        name=f"random-{seed}" + ("" if robot == "disk" else f"-{robot}"),
        bounds=(0.0, -5.0, 30.0, 5.0),
        robot=Robot(shape=shape, start=(1.0, 0.0, 0.0), goal=(29.0, 0.0, 0.0)),
        obstacles=tuple(obstacles),
    )


def _weight(world: World, plan) -> float:
    weights = {o.id: o.weight for o in world.obstacles}
    return float(sum(weights[d.id] for d in plan.displaced))


def seeded_comparison(world: World) -> dict[str, Any]:
    """Two-stage MCR / MCD: ``paper`` (``seed="off"``: the paper's MPC, MCR only),
    ``plain`` (the default: MCR follows the weighted grid path) and ``seeded``
    (``plan.solve(world, settings, seed="mcr-exact")``: the exact MCR route; the
    seed's search time is part of the seeded overlap-stage time).
    """
    from cdviz.plan import Seed, solve

    entry: dict[str, Any] = {"world": world.name, "load_avg_1min": _load()}
    names = {"off": "paper", "default": "plain", "mcr-exact": "seeded"}
    runs: tuple[tuple[Objective, tuple[Seed, ...]], ...] = (
        ("mcr", ("off", "default", "mcr-exact")),
        ("mcd", ("default", "mcr-exact")),
    )
    for objective, seeds in runs:
        settings = dataclasses.replace(world.planner, objective=objective)
        for seed in seeds:
            t0 = time.perf_counter()
            plan = solve(world, settings, seed=seed)
            m = plan.metrics
            entry[f"{objective}_{names[seed]}"] = {
                "count": len(plan.displaced),
                "weight": _weight(world, plan),
                "total_displacement": float(m.total_displacement),
                "verified": plan.verified,
                "overlap_status": plan.overlap.status,
                "overlap_stage_s": float(m.overlap_stage_s),
                "seed_s": m.extras.get("seed_s"),
                "time_s": time.perf_counter() - t0,
                "reference_cost": m.extras.get("seed_cost"),
                "reference_obstacles": m.extras.get("seed_obstacles"),
            }
    entry["reference_cost"] = entry["mcr_seeded"]["reference_cost"]
    return entry


def _seeded_table(entries: list[dict[str, Any]]) -> dict[str, Any]:
    """Print the seeded-vs-plain table and return the summary counts."""
    print(
        "\n| world | ref MCR | MCR paper | MCR plain | MCR seeded | MCD plain [m] | "
        "MCD seeded [m] | MCR paper / plain / seeded stage 1 [s] | verified | load |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    summary: dict[str, Any] = {
        "worlds": 0,
        "paper_match": 0,
        "plain_match": 0,
        "seeded_match": 0,
        "mcd_seeded_better": 0,
        "paper_at_most": 0,
        "plain_at_most": 0,
        "seeded_at_most": 0,
    }
    ratios: list[float] = []
    keys = ("mcr_paper", "mcr_plain", "mcr_seeded", "mcd_plain", "mcd_seeded")
    for e in entries:
        ref = e["reference_cost"]
        mo, mp, ms = e["mcr_paper"], e["mcr_plain"], e["mcr_seeded"]
        dp, ds = e["mcd_plain"], e["mcd_seeded"]
        verified = all(e[k]["verified"] for k in keys)
        summary["worlds"] += 1
        if ref is not None:
            summary["paper_match"] += int(abs(mo["weight"] - ref) < 1e-9)
            summary["plain_match"] += int(abs(mp["weight"] - ref) < 1e-9)
            summary["seeded_match"] += int(abs(ms["weight"] - ref) < 1e-9)
            # The reference is optimal on its grid only: a local plan can do better.
            summary["paper_at_most"] += int(mo["weight"] <= ref + 1e-9)
            summary["plain_at_most"] += int(mp["weight"] <= ref + 1e-9)
            summary["seeded_at_most"] += int(ms["weight"] <= ref + 1e-9)
        summary["mcd_seeded_better"] += int(ds["total_displacement"] < dp["total_displacement"])
        if dp["total_displacement"] > 0:
            ratios.append(ds["total_displacement"] / dp["total_displacement"])
        print(
            f"| {e['world']} | {ref:g} | {mo['weight']:g} | {mp['weight']:g} | "
            f"{ms['weight']:g} | {dp['total_displacement']:.2f} | "
            f"{ds['total_displacement']:.2f} | {mo['overlap_stage_s']:.1f} / "
            f"{mp['overlap_stage_s']:.1f} / {ms['overlap_stage_s']:.1f} | {verified} | "
            f"{e['load_avg_1min']:.1f} |",
            flush=True,
        )
    summary["mcd_seeded_over_plain_median"] = statistics.median(ratios) if ratios else None
    print(
        f"\nMCR weight equal to the reference: paper MPC {summary['paper_match']}/"
        f"{summary['worlds']}, plain (weighted grid path) {summary['plain_match']}/"
        f"{summary['worlds']}, seeded {summary['seeded_match']}/{summary['worlds']} "
        f"(at most the reference: {summary['paper_at_most']}, {summary['plain_at_most']}, "
        f"{summary['seeded_at_most']}); "
        f"seeded MCD lower than plain in {summary['mcd_seeded_better']}/{summary['worlds']}, "
        f"median seeded/plain {summary['mcd_seeded_over_plain_median']}"
    )
    return summary


def yardstick(names: list[str], time_limit: float) -> list[dict[str, Any]]:
    """``mcd-reference`` and ``mcr-exact`` per world at its default grid, and the planner's
    MCD route search; prints a table row each and returns the rows."""
    from cdviz.planner.routes import mcd_route

    print(
        "| world | search | grid [m] x headings | status | cost | lower bound | wall [s] | "
        "CPU [s] | build [s] | expanded | load |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows: list[dict[str, Any]] = []
    for name in names:
        world = load_world(name)
        res, k = reference_grid(world)
        for label, fn in (("mcd-reference", solve_mcd), ("mcr-exact", solve_mcr)):
            wall, cpu = time.perf_counter(), time.process_time()
            r = fn(world, res, headings=k, time_limit=time_limit)
            row = _row(name, r, [time.perf_counter() - wall])
            row.update(search=label, cpu_s=time.process_time() - cpu)
            rows.append(row)
            print(
                f"| {name} | {label} | {res:g} x {k} | {r.status} | {r.cost:.4g} | "
                f"{r.lower_bound:.4g} | {row['elapsed_s_median']:.2f} | {row['cpu_s']:.2f} | "
                f"{r.build_s:.2f} | {r.nodes_expanded} | {row['load_avg_1min']:.1f} |",
                flush=True,
            )
        wall, cpu = time.perf_counter(), time.process_time()
        route = mcd_route(world, time_limit=0.5)
        rows.append(
            {
                "world": name,
                "search": "planner mcd_route (0.5 s)",
                "status": route.status if route else "none",
                "cost": _num(route.cost) if route else None,
                "resolution": route.resolution if route else None,
                "elapsed_s_median": time.perf_counter() - wall,
                "cpu_s": time.process_time() - cpu,
                "load_avg_1min": _load(),
            }
        )
        row = rows[-1]
        print(
            f"| {name} | planner mcd_route | {row['resolution']} | {row['status']} | "
            f"{row['cost']} | - | {row['elapsed_s_median']:.2f} | {row['cpu_s']:.2f} | - | - | "
            f"{row['load_avg_1min']:.1f} |",
            flush=True,
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--full", action="store_true", help="also the resolution ladders and greedy vs exact"
    )
    parser.add_argument(
        "--time-limit",
        type=float,
        default=REFERENCE_TIME_LIMIT,
        help="yardstick search budget, grid build included [s]",
    )
    parser.add_argument("worlds", nargs="*", help="shipped worlds for the yardstick (default all)")
    parser.add_argument("--quick", action="store_true", help="one repeat, fewer resolutions")
    parser.add_argument("--gap", action="store_true", help="also run gap reports (slow)")
    parser.add_argument("--mcd-limit", type=float, default=20.0, help="MCD time limit [s]")
    parser.add_argument("--random", type=int, default=0, help="seeded random worlds to add")
    parser.add_argument(
        "--seeded",
        type=int,
        default=None,
        metavar="N",
        help="only compare plain and seeded (seed='mcr-exact') two-stage plans on the "
        "shipped worlds and N random worlds per robot (disk, L)",
    )
    args = parser.parse_args()
    if args.seeded is not None:
        entries = [seeded_comparison(load_world(name)) for name in shipped_worlds()]
        shipped = _seeded_table(entries)
        randoms_s: list[dict[str, Any]] = []
        for robot in ("disk", "L"):
            for seed in range(args.seeded):
                randoms_s.append(seeded_comparison(random_world(seed, robot)))
        random_summary = _seeded_table(randoms_s)
        out = RESULTS.with_name("reference_seeded.json")
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(
            json.dumps(
                {
                    "machine": {
                        "python": platform.python_version(),
                        "cpus": os.cpu_count(),
                        "note": "shared 2-core VM; wall-clock timings are noisy",
                    },
                    "command": "python benchmarks/reference.py " + " ".join(sys.argv[1:]),
                    "shipped": entries,
                    "shipped_summary": shipped,
                    "random": randoms_s,
                    "random_summary": random_summary,
                },
                indent=1,
            )
            + "\n"
        )
        print(f"\nwrote {out}")
        return
    repeats = 1 if args.quick else 3
    rows: list[dict[str, Any]] = []
    yard = yardstick(args.worlds or list(shipped_worlds()), args.time_limit)
    if not args.full:
        _write({"yardstick": yard, "time_limit_s": args.time_limit})
        return

    def show(row: dict[str, Any]) -> None:
        print(
            f"| {row['world']} | {row['objective']} {row['method']} | {row['resolution']:g} | "
            f"{row['headings']} | {row['status']} | {row['cost']} | {row['lower_bound']} | "
            f"{row['greedy_cost']} | {row['regions']} | {row['nodes_expanded']} | "
            f"{row['build_s']:.2f} | {row['elapsed_s_median']:.2f} | {row['load_avg_1min']:.1f} |",
            flush=True,
        )

    print(
        "| world | search | res [m] | headings | status | cost | lower bound | greedy | "
        "regions | expanded | build [s] | total [s] (median) | load |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")

    # 1. The target: abcd-disk exact MCR at 0.1 m.
    disk = load_world("abcd-disk")
    for res in (0.1,) if args.quick else (0.1, 0.05):
        r, t = run(solve_mcr, repeats, world=disk, resolution=res)
        rows.append(_row("abcd-disk", r, t))
        show(rows[-1])

    # 2. abcd (L-shaped robot): which resolution solves within 60 s.
    abcd = load_world("abcd")
    ladder = [(0.25, 8), (0.2, 16), (0.1, 16)]
    if not args.quick:
        ladder += [(0.1, 32), (0.05, 16), (0.05, 32), (0.025, 16)]  # the last: ~5.5 GB
    for res, k in ladder:
        r, t = run(solve_mcr, 1, world=abcd, resolution=res, headings=k, time_limit=60.0)
        rows.append(_row("abcd", r, t))
        show(rows[-1])
        if statistics.median(t) > 60.0:
            break

    # 3. Greedy against exact MCR, and MCD, on every shipped world.
    for name in shipped_worlds():
        world = load_world(name)
        res = 0.05 if world.robot.shape.extent < 0.25 else 0.1
        for method in ("greedy", "exact"):
            r, t = run(solve_mcr, 1, world=world, resolution=res, method=method)
            rows.append(_row(name, r, t))
            show(rows[-1])
        for method in ("greedy", "exact"):
            r, t = run(
                solve_mcd,
                1,
                world=world,
                resolution=max(res, 0.1),
                method=method,
                time_limit=args.mcd_limit,
            )
            rows.append(_row(name, r, t))
            show(rows[-1])

    # 4. Seeded random worlds like the paper's ABCD (53 circles r 0.5-1, 30 x 10 m, disk
    # robot r 0.5): exact against greedy MCR, and (with --gap) the two-stage MCR count.
    randoms: list[dict[str, Any]] = []
    if args.random:
        print("\n| seed | exact | greedy | two-stage MCR | exact [s] | two-stage [s] |")
        print("|---|---|---|---|---|---|")
    for seed in range(args.random):
        world = random_world(seed)
        r, t = run(solve_mcr, 1, world=world, resolution=0.1)
        g = solve_mcr(world, 0.1, method="greedy")
        entry: dict[str, Any] = {
            "seed": seed,
            "exact": _num(r.cost),
            "optimal": r.optimal,
            "greedy": _num(g.cost),
            "exact_s": t[0],
        }
        if args.gap:
            from cdviz.plan import solve

            t0 = time.perf_counter()
            plan = solve(world, dataclasses.replace(world.planner, objective="mcr"))
            entry.update(
                {
                    "two_stage": len(plan.displaced),
                    "two_stage_verified": plan.verified,
                    "two_stage_s": time.perf_counter() - t0,
                }
            )
        randoms.append(entry)
        print(
            f"| {seed} | {entry['exact']} | {entry['greedy']} | {entry.get('two_stage', '-')} | "
            f"{entry['exact_s']:.2f} | {entry.get('two_stage_s', float('nan')):.1f} |",
            flush=True,
        )

    gaps: list[dict[str, Any]] = []
    if args.gap:
        from cdviz.compare import gap_table

        for name in shipped_worlds():
            # Each world at its default grid; a side that fails is an error in its row.
            gaps.append(gap_report(load_world(name), time_limit=args.time_limit))
        print("\n" + gap_table(gaps), flush=True)

    _write(
        {
            "yardstick": yard,
            "time_limit_s": args.time_limit,
            "rows": rows,
            "random_worlds": randoms,
            "gap_reports": gaps,
        }
    )


def _write(body: dict[str, Any]) -> None:
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(
        json.dumps(
            {
                "machine": {
                    "python": platform.python_version(),
                    "cpus": os.cpu_count(),
                    "note": "shared 2-core VM; wall-clock timings are noisy (+-30 % or more)",
                },
                "command": "python benchmarks/reference.py " + " ".join(sys.argv[1:]),
                **body,
            },
            indent=1,
        )
        + "\n"
    )
    print(f"\nwrote {RESULTS}")


if __name__ == "__main__":
    main()
