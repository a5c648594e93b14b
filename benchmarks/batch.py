"""Batch engine benchmark: tasks per second on 1 and 2 workers, against what 2 plain processes reach.

Prints a table and writes JSON to ``benchmarks/results/batch.json``.

    python benchmarks/batch.py              # 24 solve tasks, 2 rounds, 60 overhead tasks
    python benchmarks/batch.py --worlds 6 --rounds 3 --overhead-tasks 100

- **Throughput.** The same study (generated ``circles-sparse`` and ``doorways``
  worlds, mcd and mcr, horizon 21, the deterministic ``two-stage`` strategy)
  runs on a local cluster of 1 worker, then of 2, each into a fresh results
  file. Tasks per second counts only the run (first submission to last row),
  not starting the cluster and warming up, which are reported apart.
- **Why the ratio is what it is.** Each task runs under a wrapper that records,
  on its worker, its start and end (a machine-wide monotonic clock) and the CPU
  time of the thread that ran it. Per run this gives: the task's CPU time (does
  it rise when two run at once?), how much longer its wall time was than its CPU
  time (it waited for a core), the worker's idle gap between one task's end and
  its next one's start (the scheduler's round trip), the lead (loop start to
  first task) and tail (last task of one worker to the end), the CPU the worker
  processes spent outside tasks (event loop, heartbeats, moving results), and
  the CPU of this process (client, scheduler, nannies), each per task.
- **The ceiling.** The same tasks in 1 and then 2 plain processes (no Dask; the
  processes start together and take the next task from a shared queue) say what speed-up the machine
  allows at that moment; the engine's is set against it, round by round. The
  aim is >= 1.7 on 2 cores; the machine is shared with other jobs, so the load
  average is printed beside every run.
- **Overhead.** Tasks whose world is malformed do ~1 ms of work (parse, fail)
  and go through the whole path: submit, run on a worker, return, SQLite write.
  Per task: ``run_s * workers / tasks - mean task time`` on 2 workers. The aim
  is <= 50 ms.
- **Same results.** Per task key, the 1- and 2-worker rows (and the plain
  processes') agree on status, verified, displaced count and the plan digest (a
  hash of states, controls and final obstacle poses).

Notes: measured once with probes, not rerun here (2026-12-18, shared machine, load 5-7):

- An idle 2-worker local cluster used 72 ms of CPU per second (37 in this
  process, 35 in the workers); most of it is every server's event loop waking
  every 20 ms to check it is not blocked. With a 1 s tick (the engine's
  setting) 33 ms/s. The system monitor, memory monitor and work-stealing
  intervals changed nothing measurable.
- The default planner (``best``) starts a grid-search process beside each
  worker. 12 best tasks (6 generated worlds x mcd, mcr) on 2 workers, alternating
  runs: with a search process per worker 0.66 tasks/s and 0.71 s of CPU per
  task (worker and search process); inline (the engine's setting) 0.86 tasks/s
  and 0.53 s, summed MCR weight 12 instead of 14, summed MCD displacement
  10.46 m instead of 10.32.
- ``worker-saturation`` 2 (a second task waits on each worker) cut the median
  gap between tasks from 13-26 ms to 4-7 ms (mean 40-48 -> 6-7 ms) at load 7-8,
  but a worker then holds a task it may not start before the other worker runs
  dry (tails of up to two tasks), and a worker's death fails its queued task
  too; the engine keeps 1.
- Dask's nannies start workers with ``MALLOC_TRIM_THRESHOLD_=65536``; with it
  8 tasks in one process took 1.46-1.48 s of CPU each, 1.38-1.40 s without
  (load 1.2); the engine's local workers start without it.
- A SQLite row write costs 0.2 ms of CPU; the rich progress bar 17 ms of CPU
  per second at its default 10 redraws per second, 4 at the engine's 2.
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
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import psutil

from cdviz import __version__
from cdviz.batch.engine import Engine, warm_up_examples
from cdviz.batch.spec import Study, Task, expand
from cdviz.batch.store import Store
from cdviz.batch.task import run_task, warm_up
from cdviz.generate import generate

RESULTS = Path(__file__).resolve().parent / "results"
COMPARED = ("status", "verified", "displaced_count", "plan_digest")


def measured_task(task: Task) -> dict[str, Any]:
    """:func:`run_task` plus where and when it ran and its thread's CPU time (a worker calls it)."""
    start, thread = time.monotonic(), time.thread_time()
    row = run_task(task)
    row["bench"] = {
        "pid": os.getpid(),
        "start": start,
        "end": time.monotonic(),
        "thread_cpu_s": time.thread_time() - thread,
    }
    return row


def _process_cpu(process: psutil.Process) -> float:
    times = process.cpu_times()
    return float(times.user + times.system)


def _children_cpu() -> float:
    """CPU time of this process's live children (the local cluster's worker processes) [s]."""
    total = 0.0
    for child in psutil.Process().children(recursive=True):
        try:
            total += _process_cpu(child)
        except psutil.NoSuchProcess:
            pass
    return total


class MeasuredEngine(Engine):
    """The engine, with the CPU of this process and of the workers sampled around its loop."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.rows: list[dict[str, Any]] = []
        super().__init__(
            *args, runner=measured_task, on_row=lambda row, _: self.rows.append(row), **kwargs
        )

    def _loop(self) -> None:
        me = psutil.Process()
        self.loop_start, main0, workers0 = time.monotonic(), _process_cpu(me), _children_cpu()
        super()._loop()
        self.loop_end = time.monotonic()
        self.main_cpu_s = _process_cpu(me) - main0
        self.workers_cpu_s = _children_cpu() - workers0


def timeline(
    rows: Sequence[dict[str, Any]], start: float, end: float, slots: int
) -> dict[str, Any]:
    """Per-task means of a run from the tasks' measured start, end and CPU."""
    n = len(rows)
    by_pid: dict[int, list[dict[str, Any]]] = {}
    for r in rows:
        by_pid.setdefault(r["bench"]["pid"], []).append(r["bench"])
    gaps: list[float] = []
    for marks in by_pid.values():
        marks.sort(key=lambda m: m["start"])
        gaps += [b["start"] - a["end"] for a, b in zip(marks, marks[1:], strict=False)]
    busy = sum(r["bench"]["end"] - r["bench"]["start"] for r in rows)
    cpu = sum(r["bench"]["thread_cpu_s"] for r in rows)
    run_s = end - start
    return {
        "tasks": n,
        "workers": slots,
        "run_s": run_s,
        "tasks_per_s": n / run_s,
        "task_wall_s": busy / n,
        "task_cpu_s": cpu / n,
        "wait_for_core": busy / cpu - 1,
        "busy_share": busy / (slots * run_s),
        "gap_ms_median": 1000 * statistics.median(gaps) if gaps else 0.0,
        "gap_ms_mean": 1000 * statistics.fmean(gaps) if gaps else 0.0,
        "lead_ms": 1000 * (min(m["start"] for m in _marks(rows)) - start),
        "tail_ms": 1000
        * sum(end - max(m["end"] for m in marks) for marks in by_pid.values())
        / max(1, len(by_pid)),
        "load": os.getloadavg()[0],
    }


def _marks(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r["bench"] for r in rows]


def run_dask(study: Study) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """One engine run: its timeline and CPU split, and the stored rows."""
    engine = MeasuredEngine(study, expand(study), show_progress=False, echo=lambda _: None)
    outcome = engine.run()
    with Store(study.out) as store:
        stored = store.rows()
    n = len(engine.rows)
    task_cpu = sum(r["bench"]["thread_cpu_s"] for r in engine.rows)
    result = {
        **timeline(engine.rows, engine.loop_start, engine.loop_end, outcome.workers),
        "done": outcome.done,
        "failed": outcome.failed,
        "startup_s": outcome.startup_s,
        # Outside tasks: the workers' event loops, heartbeats, (de)serialising.
        "worker_other_cpu_ms": 1000 * (engine.workers_cpu_s - task_cpu) / n,
        # This process: the engine's loop, the client, the scheduler, the nannies.
        "main_cpu_ms": 1000 * engine.main_cpu_s / n,
        # The same two as CPU per second of the run [ms/s]: a share of a core.
        "worker_other_ms_per_s": 1000
        * (engine.workers_cpu_s - task_cpu)
        / (engine.loop_end - engine.loop_start),
        "main_ms_per_s": 1000 * engine.main_cpu_s / (engine.loop_end - engine.loop_start),
        "warm_up": outcome.warm_up,
    }
    return result, stored


def _plain_process(
    todo: Any, ready: Any, results: Any, warm: list[Any]
) -> None:  # pragma: no cover
    warm_up(warm)
    ready.wait()  # the processes start together
    rows = []
    while (task := todo.get()) is not None:
        rows.append(measured_task(task))
    results.put(rows)


def run_plain(tasks: Sequence[Task], procs: int) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The tasks over ``procs`` plain processes (no Dask) taking the next one from a shared
    queue as they finish: what a scheduler with no cost could do."""
    context = multiprocessing.get_context("spawn")
    ready = context.Barrier(procs + 1)
    todo, results = context.Queue(), context.Queue()
    for task in [*tasks, *[None] * procs]:
        todo.put(task)
    warm = warm_up_examples(tasks)
    children = [
        context.Process(target=_plain_process, args=(todo, ready, results, warm))
        for _ in range(procs)
    ]
    for child in children:
        child.start()
    ready.wait()
    start = time.monotonic()
    rows = [r for _ in children for r in results.get()]
    end = time.monotonic()
    for child in children:
        child.join()
    return timeline(rows, start, end, procs), rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=6, help="worlds per family (2 families)")
    parser.add_argument("--overhead-tasks", type=int, default=60)
    parser.add_argument("--rounds", type=int, default=2, help="rounds of 1 and 2 workers, each")
    parser.add_argument("-o", "--output", default=str(RESULTS / "batch.json"))
    args = parser.parse_args(argv)
    # The plain processes get what Dask's nannies give its workers (one BLAS thread).
    for name, value in {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}.items():
        os.environ.setdefault(name, value)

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
        tasks = expand(base)
        # Each round runs the engine and the plain processes with 1 and 2 of each,
        # so a change in the machine's load hits both sides.
        runs: dict[str, list[dict[str, Any]]] = {
            "dask-1": [],
            "dask-2": [],
            "plain-1": [],
            "plain-2": [],
        }
        rows: dict[str, list[dict[str, Any]]] = {}
        for round_ in range(args.rounds):
            for workers in (1, 2):
                out = str(tmp / f"w{workers}-r{round_}.sqlite")
                study = dataclasses.replace(base, workers=workers, out=out)
                result, rows[f"dask-{workers}"] = run_dask(study)
                runs[f"dask-{workers}"].append({"round": round_, **result})
            for procs in (1, 2):
                result, rows[f"plain-{procs}"] = run_plain(tasks, procs)
                runs[f"plain-{procs}"].append({"round": round_, **result})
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
        overhead, _ = run_dask(empty)

    by_key = {
        name: {r["key"]: tuple(r.get(c) for c in COMPARED) for r in rows[name]} for name in rows
    }
    differ = sorted(
        {
            k
            for name in by_key
            for k in by_key["dask-1"]
            if by_key["dask-1"][k] != by_key[name].get(k)
        }
    )
    best = {name: max(runs[name], key=lambda r: r["tasks_per_s"]) for name in runs}
    speedup = best["dask-2"]["tasks_per_s"] / best["dask-1"]["tasks_per_s"]
    ceiling = best["plain-2"]["tasks_per_s"] / best["plain-1"]["tasks_per_s"]
    per_round = [
        {
            "round": k,
            "dask": runs["dask-2"][k]["tasks_per_s"] / runs["dask-1"][k]["tasks_per_s"],
            "plain": runs["plain-2"][k]["tasks_per_s"] / runs["plain-1"][k]["tasks_per_s"],
        }
        for k in range(args.rounds)
    ]
    per_task_ms = 1000 * (
        overhead["run_s"] * overhead["workers"] / overhead["tasks"] - overhead["task_wall_s"]
    )
    load = os.getloadavg()

    print(
        f"cdviz {__version__}, {os.cpu_count()} cores, load average "
        f"{load[0]:.1f} {load[1]:.1f} {load[2]:.1f} at the end"
    )
    print(
        f"{'run':>8} {'rnd':>3} {'load':>4} {'tasks':>5} {'run [s]':>7} {'tasks/s':>7} "
        f"{'task CPU [s]':>12} {'wait core':>9} {'busy':>5} {'gap med/mean [ms]':>17} "
        f"{'lead+tail [ms]':>14} {'wkr other [ms]':>14} {'main [ms]':>9}"
    )
    for name, entries in runs.items():
        for r in entries:
            other = f"{r['worker_other_cpu_ms']:.0f}" if "worker_other_cpu_ms" in r else "-"
            main_ms = f"{r['main_cpu_ms']:.0f}" if "main_cpu_ms" in r else "-"
            print(
                f"{name:>8} {r['round']:>3} {r['load']:>4.1f} {r['tasks']:>5} {r['run_s']:>7.1f} "
                f"{r['tasks_per_s']:>7.3f} {r['task_cpu_s']:>12.3f} {r['wait_for_core']:>9.1%} "
                f"{r['busy_share']:>5.0%} {r['gap_ms_median']:>8.0f}/{r['gap_ms_mean']:<8.0f} "
                f"{r['lead_ms']:>6.0f}+{r['tail_ms']:<7.0f} {other:>14} {main_ms:>9}"
            )
    print(
        "  task CPU: the thread that ran it; wait core: task wall / CPU - 1; busy: share of "
        "workers x run time in tasks;\n  gap: a worker's idle time between two tasks; wkr other: "
        "worker CPU outside tasks per task; main: client + scheduler CPU per task"
    )
    d1, d2 = best["dask-1"], best["dask-2"]
    print(
        f"speed-up 2 vs 1 workers (best round of each): {speedup:.2f}x (aim >= 1.7) = 2 x "
        f"{d2['busy_share'] / d1['busy_share']:.2f} (busy share {d1['busy_share']:.0%} -> "
        f"{d2['busy_share']:.0%}) x {d1['task_wall_s'] / d2['task_wall_s']:.2f} (task wall "
        f"{d1['task_wall_s']:.3f} -> {d2['task_wall_s']:.3f} s, CPU {d1['task_cpu_s']:.3f} -> "
        f"{d2['task_cpu_s']:.3f} s)"
    )
    print(
        f"the machine without Dask (best round of each): 2 plain processes run the tasks "
        f"{ceiling:.2f}x as fast as 1 (task CPU {best['plain-1']['task_cpu_s']:.3f} -> "
        f"{best['plain-2']['task_cpu_s']:.3f} s); the engine reaches {speedup / ceiling:.0%} of it"
    )
    print(
        "per round, engine / plain: "
        + ", ".join(f"{r['dask']:.2f}x / {r['plain']:.2f}x" for r in per_round)
    )
    print(
        f"scheduling overhead: {per_task_ms:.1f} ms per task over {overhead['tasks']} ~1 ms tasks "
        f"on 2 workers (aim <= 50 ms); {overhead['tasks_per_s']:.0f} tasks/s"
    )
    agree = len(by_key["dask-1"]) - len(differ)
    print(
        f"same results 1 vs 2 workers and plain processes: {'yes' if not differ else 'NO'} "
        f"({agree}/{len(by_key['dask-1'])} rows agree on {', '.join(COMPARED)})"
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
                "runs": runs,
                "best": best,
                "speedup": speedup,
                "machine_speedup": ceiling,
                "share_of_machine": speedup / ceiling,
                "per_round": per_round,
                "overhead": {**overhead, "per_task_ms": per_task_ms},
                "same_results": not differ,
                "differing_keys": differ,
                "median_task_s": statistics.median(r["time_s"] for r in rows["dask-1"]),
            },
            indent=2,
        )
        + "\n"
    )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
