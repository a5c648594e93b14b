"""Benchmark: the default planner (cdviz.planner.solve) against the best known plans.

Run ``python benchmarks/quality.py`` (``--quick`` for the shipped worlds plus 2
worlds per family). For each world and each objective (MCD, MCR) it solves with

- ours: ``cdviz.planner.solve`` (strategy ``best``, ``--budget`` seconds);
- the paper's method: ``cdviz.planner.solve(strategy="paper")``;
- the grid references: ``mcd-reference`` / ``mcr-exact`` (``--ref-limit`` s),

and compares ours with the best *verified* plan any of them found (MCD: total
displacement [m]; MCR: displaced weight) and, for MCR, with the exact reference's
cost when it is proven optimal on its grid. Worlds: the shipped ones plus a seeded
generated suite (``cdviz.generate``, every family, ``--per-family`` each).

Prints a per-world table and a summary (median, 90th percentile and worst ratio to
the best known, exact 0 where a free path exists, MCR equal to exact, verified share,
time, first verified time) and writes ``benchmarks/results/quality.json`` after every world.
Timings are wall clock on a shared 2-core machine (the load average is recorded);
nothing here asserts speed. Not timed: compiling a robot's MPC the first time (cached on
disk in normal use) and starting the planner's search process. Bound it from the shell, e.g.
``(ulimit -v 8000000; timeout 5400 python benchmarks/quality.py)``.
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

from cdviz.compare import reference_plan
from cdviz.generate import FAMILIES, generate_world
from cdviz.overlap import DEFAULT_CACHE
from cdviz.plan import Plan
from cdviz.planner import DEFAULT_TIME_BUDGET, solve, warm_up
from cdviz.planner.refine import metric, weighted_count
from cdviz.result import mcd_cost
from cdviz.world import World, load_world, shipped_worlds

RESULTS = Path(__file__).resolve().parent / "results" / "quality.json"
CACHE = Path(__file__).resolve().parent / "results" / "quality_yardsticks.json"
SEED = 10
"""Seed of the generated suite (issue 10)."""


def _load() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


def suite(per_family: int, shipped: bool = True, seed: int = SEED) -> list[World]:
    """The shipped worlds, then ``per_family`` generated worlds of every family."""
    worlds = [load_world(n) for n in shipped_worlds()] if shipped else []
    for family in FAMILIES:
        for index in range(per_family):
            kwargs: dict[str, Any] = {}
            if family == "circles-sparse" and index % 2:
                kwargs["robot"] = "circle"  # the disk robot in a random field
            worlds.append(generate_world(family, seed, index, **kwargs))
    return worlds


def _summary(world: World, plan: Plan | None, seconds: float) -> dict[str, Any]:
    if plan is None:
        return {"verified": False, "time_s": seconds, "error": "no plan"}
    return {
        "verified": plan.verified,
        # MCD's cost: total displacement [m] plus the weight of removed obstacles.
        "displacement": mcd_cost(world, plan),
        "weight": weighted_count(world, plan),
        "count": len(plan.displaced),
        "path_length": float(metric(plan, "path_length", math.nan) or math.nan),
        "time_s": seconds,
        "first_verified_s": metric(plan, "first_verified_s"),
        "candidate": metric(plan, "candidate"),
        "problem": plan.problems[0] if plan.problems else "",
    }


def _timed(fn) -> tuple[Plan | None, float, str]:
    t0 = time.perf_counter()
    try:
        plan = fn()
    except Exception as error:  # a row with an error, never an aborted table
        return None, time.perf_counter() - t0, f"{type(error).__name__}: {error}"
    return plan, time.perf_counter() - t0, ""


def yardsticks(world: World, objective: str, ref_limit: float) -> dict[str, Any]:
    """The paper's method and the grid reference on one world (they do not depend on
    the planner under test, so ``--cache`` keeps them between runs)."""
    settings = dataclasses.replace(world.planner, objective=objective)  # type: ignore[arg-type]
    paper, paper_s, paper_err = _timed(lambda: solve(world, settings, strategy="paper"))
    ref_name = "mcd-reference" if objective == "mcd" else "mcr-exact"
    ref, ref_s, ref_err = _timed(lambda: reference_plan(world, ref_name, time_limit=ref_limit))
    out = {
        "paper": {**_summary(world, paper, paper_s), "error": paper_err},
        "reference": {**_summary(world, ref, ref_s), "error": ref_err},
    }
    if ref is not None:
        out["reference"].update(
            {
                "status": metric(ref, "reference_status"),
                "cost": metric(ref, "reference_cost"),
                "optimal": bool(metric(ref, "reference_optimal")),
            }
        )
    return out


def run_world(
    world: World, objective: str, budget: float, ref_limit: float, cache: dict[str, Any]
) -> dict[str, Any]:
    """One world, one objective: ours against the paper's method and the grid reference."""
    settings = dataclasses.replace(world.planner, objective=objective)  # type: ignore[arg-type]
    # Not timed: the one-time compile of this robot's MPC (cached on disk in normal
    # use) and the search process's start (kept for later calls).
    DEFAULT_CACHE.prepare(world, settings)
    warm_up()
    ours, ours_s, ours_err = _timed(lambda: solve(world, settings, time_budget=budget))
    key_c = f"{world.name}/{objective}/{ref_limit:g}"
    if key_c not in cache:
        cache[key_c] = yardsticks(world, objective, ref_limit)
    row: dict[str, Any] = {
        "world": world.name,
        "objective": objective,
        "obstacles": len(world.obstacles),
        "movable": len(world.movable),
        "robot": f"{world.robot.shape.type}/{world.robot.model}",
        "ours": {**_summary(world, ours, ours_s), "error": ours_err},
        **cache[key_c],
        "load": _load(),
    }
    # Candidates ours tried are plans the benchmark found too.
    cands = metric(ours, "candidates", []) if ours is not None else []
    row["ours"]["candidates"] = cands
    # Every verified plan found for this world, as (weight, displacement): a plan for
    # one objective is a valid plan for the other too (see finalize).
    row["found"] = [
        [row[k]["weight"], row[k]["displacement"]]
        for k in ("ours", "paper", "reference")
        if row[k].get("verified")
    ] + [[c["weight"], c["displacement"]] for c in cands if c.get("verified")]
    row["free_path"] = bool(objective == "mcd" and row["reference"].get("cost") == 0.0) or any(
        c.get("verified") and c["name"].startswith("free") for c in cands
    )
    if objective == "mcr" and row["reference"].get("optimal"):
        row["exact"] = row["reference"].get("cost")
    return row


def finalize(rows: list[dict[str, Any]]) -> None:
    """Best known per world and objective over every verified plan of that world (both
    objectives' runs), and ours' ratio to it (1 when ours is the best known)."""
    by_world: dict[str, list[list[float]]] = {}
    for r in rows:
        by_world.setdefault(r["world"], []).extend(r["found"])
    for r in rows:
        col = 1 if r["objective"] == "mcd" else 0
        key = "displacement" if r["objective"] == "mcd" else "weight"
        found = [f[col] for f in by_world[r["world"]]]
        r["best_known"] = min(found) if found else None
        a, b = r["ours"].get(key), r["best_known"]
        r.pop("ratio", None)
        if r["ours"]["verified"] and b is not None:
            r["ratio"] = 1.0 if a <= b + 1e-9 else (math.inf if b == 0 else a / b)


def _fmt(v: Any, d: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.{d}f}"
    return str(v)


def table(rows: list[dict[str, Any]]) -> str:
    head = "| world | obj | ours | paper | best known | ratio | exact | time s | first s | verified | winner |"
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        key = "displacement" if r["objective"] == "mcd" else "weight"
        ours = r["ours"]
        lines.append(
            "| "
            + " | ".join(
                [
                    r["world"],
                    r["objective"],
                    _fmt(ours.get(key)) if ours["verified"] else "unverified",
                    _fmt(r["paper"].get(key)) if r["paper"]["verified"] else "unverified",
                    _fmt(r["best_known"]),
                    _fmt(r.get("ratio")),
                    _fmt(r.get("exact")),
                    _fmt(ours["time_s"], 2),
                    _fmt(ours.get("first_verified_s"), 2),
                    _fmt(ours["verified"]),
                    str(ours.get("candidate") or ours.get("error", "")[:40]),
                ]
            )
            + " |"
        )
    return "\n".join(lines)


def _against_exact(rows: list[dict[str, Any]], kind: str) -> dict[str, int]:
    """How many of ``rows`` (MCR, exact count known) ours matches, does not exceed (the
    exact search is exact at its resolution: a finer route or a turn can beat it), or
    stays within +1 of."""
    ours = [(r["ours"]["weight"], r["exact"]) for r in rows if r["ours"]["verified"]]
    return {
        f"equal_to_{kind}exact": sum(1 for w, e in ours if abs(w - e) < 1e-9),
        f"at_most_{kind}exact": sum(1 for w, e in ours if w <= e + 1e-9),
        f"at_most_{kind}exact_plus_1": sum(1 for w, e in ours if w <= e + 1),
    }


def _nearest_rank(values: list[float], q: float) -> float | None:
    """The value at rank ``floor(q * (n - 1))`` of the sorted values (no interpolation:
    a ratio some world really had), None for none."""
    if not values:
        return None
    ordered = sorted(values)
    return ordered[math.floor(q * (len(ordered) - 1))]


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for objective in ("mcd", "mcr"):
        rs = [r for r in rows if r["objective"] == objective]
        if not rs:
            continue
        ratios = [r["ratio"] for r in rs if "ratio" in r]
        solvable = [r for r in rs if r["best_known"] is not None]
        times = [r["ours"]["time_s"] for r in rs]
        firsts = [r["ours"]["first_verified_s"] for r in rs if r["ours"].get("first_verified_s")]
        s: dict[str, Any] = {
            "worlds": len(rs),
            "solvable": len(solvable),
            "verified_where_solvable": sum(r["ours"]["verified"] for r in solvable),
            "ratio_median": statistics.median(ratios) if ratios else None,
            "ratio_p90": _nearest_rank(ratios, 0.9),
            "ratio_worst": max(ratios) if ratios else None,
            "at_best_known": sum(1 for x in ratios if x <= 1.0 + 1e-9),
            "time_median_s": statistics.median(times),
            "time_worst_s": max(times),
            "first_verified_median_s": statistics.median(firsts) if firsts else None,
            "first_verified_worst_s": max(firsts) if firsts else None,
            "paper_ratio_median": None,
        }
        key = "displacement" if objective == "mcd" else "weight"
        paper = [
            (r["paper"][key] / r["best_known"] if r["best_known"] else 1.0)
            if r["paper"][key] > 0 or r["best_known"]
            else 1.0
            for r in rs
            if r["paper"]["verified"] and r["best_known"] is not None
        ]
        if paper:
            s["paper_ratio_median"] = statistics.median(paper)
        if objective == "mcd":
            free = [r for r in rs if r["free_path"]]
            s["free_path_worlds"] = len(free)
            s["free_path_exact_zero"] = sum(
                1 for r in free if r["ours"]["verified"] and r["ours"]["displacement"] == 0.0
            )
        else:
            ex = [r for r in rs if r.get("exact") is not None]
            s["exact_known"] = len(ex)
            s.update(_against_exact(ex, ""))
            s["below_exact"] = sum(
                1 for r in ex if r["ours"]["verified"] and r["ours"]["weight"] < r["exact"] - 1e-9
            )
            # The exact grid MCR ignores motions and max_displacement: where its own plan
            # does not verify, its count is a bound no plan reaches. Also counted apart.
            vx = [r for r in ex if r["reference"].get("verified")]
            s["exact_verified_known"] = len(vx)
            s.update(_against_exact(vx, "verified_"))
        out[objective] = s
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-family", type=int, default=6, help="generated worlds per family")
    parser.add_argument(
        "--budget", type=float, default=DEFAULT_TIME_BUDGET, help="ours: time budget [s]"
    )
    parser.add_argument("--ref-limit", type=float, default=10.0, help="references: limit [s]")
    parser.add_argument("--quick", action="store_true", help="2 worlds per family")
    parser.add_argument("--only", nargs="*", help="world names to run")
    parser.add_argument("--objectives", nargs="*", default=["mcd", "mcr"])
    parser.add_argument(
        "--seed",
        type=int,
        default=SEED,
        help="seed of the generated suite (another: unseen worlds)",
    )
    parser.add_argument("--no-shipped", action="store_true", help="generated worlds only")
    parser.add_argument("-o", "--output", type=Path, default=RESULTS)
    parser.add_argument(
        "--cache",
        type=Path,
        default=CACHE,
        help="JSON of the paper's and the references' results per world (reused)",
    )
    args = parser.parse_args(argv)
    cache: dict[str, Any] = json.loads(args.cache.read_text()) if args.cache.exists() else {}
    worlds = suite(2 if args.quick else args.per_family, not args.no_shipped, args.seed)
    if args.only:
        worlds = [w for w in worlds if w.name in set(args.only)]
    rows: list[dict[str, Any]] = []
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.cache.parent.mkdir(parents=True, exist_ok=True)  # a fresh clone has no results/
    meta = {
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "budget_s": args.budget,
        "ref_limit_s": args.ref_limit,
        "seed": args.seed,
        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    for n, world in enumerate(worlds):
        for objective in args.objectives:
            row = run_world(world, objective, args.budget, args.ref_limit, cache)
            args.cache.write_text(json.dumps(cache))
            rows.append(row)
            finalize(rows)
            o = row["ours"]
            print(
                f"[{n + 1}/{len(worlds)}] {world.name} {objective}: ours "
                f"{_fmt(o.get('displacement' if objective == 'mcd' else 'weight'))} "
                f"verified {_fmt(o['verified'])} in {o['time_s']:.2f} s; best known "
                f"{_fmt(row['best_known'])}; ratio {_fmt(row.get('ratio'))}",
                flush=True,
            )
            args.output.write_text(
                json.dumps({"meta": meta, "rows": rows, "summary": summary(rows)}, indent=1)
            )
    print()
    print(table(rows))
    print()
    print(json.dumps(summary(rows), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
