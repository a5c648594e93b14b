"""Batch engine benchmark: tasks per second on 1 and 2 workers, scheduling overhead, same results.

Prints a table and writes JSON to ``benchmarks/results/batch.json``.

    python benchmarks/batch.py              # 24 solve tasks, 60 overhead tasks
    python benchmarks/batch.py --worlds 6 --overhead-tasks 100

- **Throughput.** The same study (generated ``circles-sparse`` and ``doorways``
  worlds, mcd and mcr, horizon 11) runs on a local cluster of 1 worker, then of
  2, each into a fresh results file. Tasks per second counts only the run
  (first submission to last row), not starting the cluster and warming up, which
  are reported apart. The aim is a speed-up of >= 1.7 on 2 cores; the machine is
  shared with other jobs, so the load average is printed beside the numbers.
- **Overhead.** Tasks whose world is malformed do ~1 ms of work (parse, fail)
  and go through the whole path: submit, run on a worker, return, SQLite write.
  Per task: ``run_s * workers / tasks - mean task time`` on 2 workers. Also for the
  solve study: worker time not spent in tasks, per task (this includes the tail
  where one worker waits for the other's last task). The aim is <= 50 ms.
- **The machine's share.** The same solve in 1 and then 2 plain processes (no Dask)
  says what speed-up the shared machine allows at that moment; the engine's is
  set against it.
- **Same results.** Per task key, the 1- and 2-worker rows agree on status,
  verified, displaced count and the plan digest (a hash of states, controls and
  final obstacle poses).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from cdviz import __version__
from cdviz.batch.engine import run_study
from cdviz.batch.spec import Study, expand
from cdviz.batch.store import Store
from cdviz.generate import generate

RESULTS = Path(__file__).resolve().parent / "results"
COMPARED = ("status", "verified", "displaced_count", "plan_digest")


def _run(study: Study) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    tasks = expand(study)
    outcome = run_study(study, tasks, show_progress=False, echo=lambda _: None)
    with Store(study.out) as store:
        rows = store.rows()
    busy = sum(r["time_s"] or 0.0 for r in rows)
    n = len(rows)
    return {
        "workers": outcome.workers,
        "tasks": n,
        "done": outcome.done,
        "failed": outcome.failed,
        "startup_s": outcome.startup_s,
        "run_s": outcome.run_s,
        "tasks_per_s": n / outcome.run_s,
        "mean_task_s": busy / n,
        "mean_cpu_s": sum(r["cpu_s"] or 0.0 for r in rows) / n,
        "idle_per_task_ms": 1000 * (outcome.run_s * outcome.workers - busy) / n,
        "warm_up": outcome.warm_up,
    }, rows


def _solve_loop(count: int) -> float:
    """Solves per second of one process on one generated world (no Dask)."""
    from cdviz.generate import generate_world
    from cdviz.plan import solve

    world = generate_world("doorways", 11, 0, obstacles=8)
    settings = dataclasses.replace(world.planner, horizon=11)
    solve(world, settings)  # build or load the solver
    t0 = time.perf_counter()
    for _ in range(count):
        solve(world, settings)
    return count / (time.perf_counter() - t0)


def machine_speedup(count: int = 8) -> tuple[float, float]:
    """Solves per second with 1 and 2 plain processes: what the machine allows right now."""
    context = multiprocessing.get_context("spawn")
    rates = []
    for procs in (1, 2):
        with context.Pool(procs) as pool:
            rates.append(sum(pool.map(_solve_loop, [count] * procs)))
    return rates[0], rates[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=6, help="worlds per family (2 families)")
    parser.add_argument("--overhead-tasks", type=int, default=60)
    parser.add_argument("--rounds", type=int, default=2, help="alternating 1- and 2-worker runs")
    parser.add_argument("-o", "--output", default=str(RESULTS / "batch.json"))
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        generate("circles-sparse", args.worlds, 11, tmp / "worlds", obstacles=8)
        generate("doorways", args.worlds, 11, tmp / "worlds", obstacles=8)
        base = Study(
            worlds=(str(tmp / "worlds"),),
            objectives=("mcd", "mcr"),
            # A deterministic strategy: the default planner (best) is anytime and its
            # answer depends on the wall time its budget allows, so 1 and 2 workers on a
            # loaded machine may rightly differ; the identity check needs the same work.
            strategies=("two-stage",),
            settings={"horizon": (21.0,)},
            time_limit=120.0,
            retries=0,
            name="benchmark",
        )
        # Rounds alternate 1 and 2 workers so a change in the machine's load hits both.
        runs: dict[int, list[dict[str, Any]]] = {1: [], 2: []}
        rows = {}
        for round_ in range(args.rounds):
            for workers in (1, 2):
                out = str(tmp / f"w{workers}-r{round_}.sqlite")
                study = dataclasses.replace(base, workers=workers, out=out)
                result, rows[workers] = _run(study)
                runs[workers].append(result)
        for k in range(args.overhead_tasks):
            (tmp / "broken" / f"b{k:03d}.json").parent.mkdir(exist_ok=True)
            (tmp / "broken" / f"b{k:03d}.json").write_text(f'{{"format": "cdviz.world", "n": {k}}}')
        empty = Study(
            worlds=(str(tmp / "broken"),),
            objectives=("mcd",),
            workers=2,
            retries=0,
            out=str(tmp / "empty.sqlite"),
        )
        overhead, _ = _run(empty)

    raw1, raw2 = machine_speedup()
    by_key = {w: {r["key"]: tuple(r[c] for c in COMPARED) for r in rows[w]} for w in (1, 2)}
    differ = [k for k in by_key[1] if by_key[1][k] != by_key[2].get(k)]
    best = {w: max(runs[w], key=lambda r: r["tasks_per_s"]) for w in runs}
    speedup = best[2]["tasks_per_s"] / best[1]["tasks_per_s"]
    per_task_ms = 1000 * (
        overhead["run_s"] * overhead["workers"] / overhead["tasks"] - overhead["mean_task_s"]
    )
    load = os.getloadavg()

    print(
        f"cdviz {__version__}, {os.cpu_count()} cores, load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}"
    )
    print(
        f"{'workers':>7} {'tasks':>5} {'done':>4} {'start+warm [s]':>14} {'run [s]':>8} "
        f"{'tasks/s':>8} {'mean task [s]':>13} {'task CPU [s]':>12} {'idle/task [ms]':>14}"
    )
    for w in (1, 2):
        for r in runs[w]:
            print(
                f"{w:>7} {r['tasks']:>5} {r['done']:>4} {r['startup_s']:>14.1f} {r['run_s']:>8.1f} "
                f"{r['tasks_per_s']:>8.2f} {r['mean_task_s']:>13.3f} {r['mean_cpu_s']:>12.3f} "
                f"{r['idle_per_task_ms']:>14.0f}"
            )
    print(f"speed-up 2 vs 1 workers (best round of each): {speedup:.2f}x (aim >= 1.7)")
    print(
        f"the machine without Dask: 2 processes solve {raw2 / raw1:.2f}x as fast as 1 "
        f"({raw1:.2f} vs {raw2:.2f} solves/s), so the engine keeps "
        f"{speedup / (raw2 / raw1):.0%} of what 2 cores give now"
    )
    print(
        f"scheduling overhead: {per_task_ms:.1f} ms per task over {overhead['tasks']} ~1 ms tasks on 2 workers "
        f"(aim <= 50 ms); {overhead['tasks_per_s']:.0f} tasks/s"
    )
    print(
        f"same results 1 vs 2 workers: {'yes' if not differ else 'NO'} ({len(by_key[1]) - len(differ)}/{len(by_key[1])} rows agree on {', '.join(COMPARED)})"
    )

    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {
                "cdviz": __version__,
                "machine": {
                    "cores": os.cpu_count(),
                    "load": load,
                    "python": platform.python_version(),
                },
                "runs": {str(w): runs[w] for w in runs},
                "best": {str(w): best[w] for w in best},
                "speedup": speedup,
                "machine_speedup": raw2 / raw1,
                "machine_solves_per_s": [raw1, raw2],
                "overhead": {**overhead, "per_task_ms": per_task_ms},
                "same_results": not differ,
                "differing_keys": differ,
                "median_task_s": statistics.median(r["time_s"] for r in rows[1]),
            },
            indent=2,
        )
        + "\n"
    )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
