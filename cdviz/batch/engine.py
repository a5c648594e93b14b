"""Run a study's tasks on Dask distributed and store each row as it finishes.

The engine is a client-side loop over Dask futures:

- **Cluster.** A :class:`distributed.LocalCluster` of single-threaded worker
  processes (one per core by default), started and stopped here; or an existing
  cluster at ``study.scheduler``. The dashboard link is printed.
- **Warm-up.** A worker plugin builds or loads the study's compiled overlap
  solvers when a worker starts (also a worker that was restarted), so tasks
  find them in the process cache, and has the planner run its grid searches
  inline: each worker has a core, a search process beside it would share it.
- **Flow.** Two tasks per worker thread are in flight (one running, one in the
  scheduler's queue). A task's deadline runs from its submission and restarts
  while the scheduler still holds it queued (it is in no worker's list).
- **Faults.** A failed row (the task's own time limit, a solver exception), a
  worker that dies (``KilledWorker``: a local cluster's scheduler is told to
  allow no silent re-runs, so the engine sees every death; an existing cluster
  keeps its own ``allowed-failures``, by default 3 re-runs before it reports), or a task past its deadline (the
  worker is restarted) is logged in the ``failures`` table and retried up to
  ``study.retries`` times; the last failure becomes the task's row. A world
  error is not retried: it would fail the same way.
- **Ctrl-C** cancels what is in flight and closes the cluster; every finished
  row is already committed.
"""

from __future__ import annotations

import asyncio
import logging
import os
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from distributed.diagnostics.plugin import WorkerPlugin

from cdviz.batch.progress import StudyProgress
from cdviz.batch.spec import Study, Task, planner_settings
from cdviz.batch.store import Store
from cdviz.batch.task import REASON_WORLD, run_task, warm_up
from cdviz.errors import CdvizError, WorldError
from cdviz.world import loads_world

if TYPE_CHECKING:
    from distributed import Client, Future

GRACE_S = 15.0
"""Slack past twice a task's limit before the engine gives up on its worker [s] (twice:
on a cluster that is not ours, a task may sit behind another on its worker)."""
AHEAD = 2
"""Tasks in flight per worker thread: one running, one queued in the scheduler, so a
worker that finishes starts the next task without waiting for this client."""
POLL_S = 0.2
"""How often the loop looks at the futures when none finished [s]."""
SEARCH_PROCESSES = "CDVIZ_PLANNER_WORKERS"
"""The planner's switch for its search process (``1``: searches run inline,
:mod:`cdviz.planner.pool`); study workers set it to 1 unless it is set."""

RowHook = Callable[[dict[str, Any], "Engine"], None]


@dataclass
class Outcome:
    """What a run did."""

    total: int
    """Tasks in the study."""
    skipped: int
    """Already in the store."""
    done: int = 0
    failed: int = 0
    retried: int = 0
    """Failed attempts that were tried again."""
    interrupted: bool = False
    elapsed_s: float = 0.0
    """Whole run, cluster start and stop included [s]."""
    startup_s: float = 0.0
    """Cluster start and warm-up [s]."""
    run_s: float = 0.0
    """From the first submission to the last row [s]."""
    warm_up: list[dict[str, Any]] = field(default_factory=list)
    workers: int = 0
    dashboard: str | None = None


@dataclass
class _Attempt:
    task: Any
    """A :class:`Task`, or another job with ``key`` and ``time_limit``."""
    number: int
    submitted: float


def _say(line: str) -> None:
    # Flushed: a study's log is often a file, read while the study runs.
    print(line, flush=True)


def default_workers() -> int:
    """Worker processes for a local cluster: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return max(1, os.cpu_count() or 1)


def warm_up_examples(tasks: Iterable[Task]) -> list[tuple[str, dict[str, float], str]]:
    """One (world text, settings, objective) per distinct overlap solver the tasks need."""
    seen: set[tuple[Any, ...]] = set()
    parsed: dict[str, Any] = {}
    examples = []
    for task in tasks:
        if task.strategy == "reference":
            continue
        if task.world_hash not in parsed:
            try:
                parsed[task.world_hash] = loads_world(task.world_text, task.source)
            except WorldError:
                parsed[task.world_hash] = None
        world = parsed[task.world_hash]
        if world is None:
            continue
        s = planner_settings(world.planner, task)
        robot = world.robot
        signature = (
            robot.shape,
            robot.model,
            tuple(sorted(robot.limits.items())),
            s.dt,
            s.horizon,
            s.objective,
            bool(world.movable),
            bool(world.fixed),
        )
        if signature not in seen:
            seen.add(signature)
            examples.append((task.world_text, dict(task.settings), task.objective))
    return examples


class WarmUp(WorkerPlugin):
    """A Dask worker plugin: build or load the study's solvers when a worker starts."""

    name = "cdviz-warm-up"

    def __init__(self, examples: list[tuple[str, dict[str, float], str]]) -> None:
        self.examples = examples

    async def setup(self, worker: Any) -> None:
        # The default planner (strategy best) runs its grid searches in a process of
        # its own, to use a second core while its MPC runs; a study's workers have a
        # core each already, so that would be two CPU-bound processes per core. Inline,
        # 12 best tasks on 2 workers ran 0.86 tasks/s instead of 0.66, with 0.53 s of
        # CPU each instead of 0.71 (benchmarks/batch.py's notes). A worker started with
        # the variable set keeps its value.
        os.environ.setdefault(SEARCH_PROCESSES, "1")
        # In a thread: compiling can take seconds and the event loop must keep
        # answering the scheduler's heartbeats meanwhile.
        loop = asyncio.get_running_loop()
        worker.cdviz_warm_up = await loop.run_in_executor(None, warm_up, self.examples)


def _warm_up_report(dask_worker: Any) -> dict[str, Any]:
    return dict(getattr(dask_worker, "cdviz_warm_up", {}))


@contextmanager
def _closing_clusters_left_half_started() -> Iterator[None]:
    """Close the clusters the block started if it ends with an exception.

    A Ctrl-C inside ``LocalCluster(...)`` returns no object to close, but the cluster is
    already in distributed's registry; at exit distributed's hook closes it and fails
    with a traceback (``AssertionError: Status.init``) after the clean "interrupted"
    line. Clusters that existed before the block (a caller's own) are left alone; the
    ones closed here are marked closed, so the hook passes them by.
    """
    from distributed.core import Status
    from distributed.deploy.spec import SpecCluster

    registry = getattr(SpecCluster, "_instances", ())
    before = set(registry)
    try:
        yield
    except BaseException:
        for cluster in [c for c in list(registry) if c not in before]:
            with suppress(Exception):
                cluster.close(timeout=5)
            cluster.status = Status.closed
        raise


class Engine:
    """One run: the client, the store, the queue; :meth:`run` does the work."""

    def __init__(
        self,
        study: Study,
        tasks: Sequence[Any],
        *,
        retry_failed: bool = False,
        show_progress: bool = True,
        on_row: RowHook | None = None,
        echo: Callable[[str], None] | None = None,
        runner: Callable[[Any], dict[str, Any]] = run_task,
        store: Any = None,
        warm: list[tuple[str, dict[str, float], str]] | None = None,
    ) -> None:
        """Prepare a run; nothing starts until :meth:`run`.

        Args:
            study: where to run (workers, scheduler), retries, the study name.
            tasks: anything with ``key`` and ``time_limit`` that ``runner`` accepts;
                :class:`Task` by default.
            retry_failed: also re-run keys whose stored row failed.
            show_progress: draw the progress bar.
            on_row: called with each stored row and the engine.
            echo: prints a line (default: print, flushed).
            runner: the function a worker calls with one task; returns its row.
            store: where rows go (``finished``, ``write``, ``log_failure``, ``close``);
                default a :class:`Store` at ``study.out``.
            warm: the warm-up examples; default from the tasks (:func:`warm_up_examples`).
        """
        self.study = study
        self.store = Store(study.out) if store is None else store
        self.runner = runner
        self.warm = warm
        unique = {t.key: t for t in tasks}
        finished = self.store.finished(include_failed=not retry_failed)
        self.todo = [t for t in unique.values() if t.key not in finished]
        self.outcome = Outcome(total=len(unique), skipped=len(unique) - len(self.todo))
        self.on_row = on_row
        self.echo = echo or _say
        self.show_progress = show_progress
        self.client: Client | None = None
        self.cluster: Any = None

    # ----------------------------------------------------------------- cluster

    def _start(self) -> None:
        import dask
        from distributed import Client, LocalCluster

        # Every worker death must reach the engine as KilledWorker (which it
        # records and retries) instead of a silent re-run by the scheduler.
        # worker-saturation 1.0: a worker holds only the task it runs; the rest wait
        # in the scheduler's queue, where a finished worker gets the next one at once.
        dask.config.set(
            {
                "distributed.scheduler.allowed-failures": 0,
                "distributed.scheduler.worker-saturation": 1.0,
                # The sampling profiler wakes every 10 ms in each worker; solves are
                # CPU-bound, so it only takes CPU from them.
                "distributed.worker.profile.enabled": False,
                # Every server's event loop (scheduler, nannies, workers) also wakes
                # every 20 ms only to check that it is not blocked: an idle 2-worker
                # cluster used 72 ms of CPU per second so, 33 with a 1 s tick
                # (benchmarks/batch.py's notes). On a 2-core machine that CPU comes
                # out of the solves.
                "distributed.admin.tick.interval": "1s",
                # Dask's nannies start workers with MALLOC_TRIM_THRESHOLD_=65536 (hand
                # freed memory back to the system early); the solves allocate and free
                # all the time, and a task took 1.47 s of CPU so, 1.39 s without.
                "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
            }
        )
        if self.study.scheduler:
            self.client = Client(self.study.scheduler, timeout=30)
        else:
            workers = self.study.workers or default_workers()
            with _closing_clusters_left_half_started():
                self.cluster = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0",
                    silence_logs=logging.ERROR,
                )
            self.client = Client(self.cluster)
        self.outcome.dashboard = self.client.dashboard_link
        examples = warm_up_examples(self.todo) if self.warm is None else self.warm
        # One worker first: a solver missing from the disk cache is compiled once,
        # then every worker's plugin loads the library in milliseconds. (Each
        # machine of a multi-machine cluster has its own cache and compiles once.)
        self.client.submit(warm_up, examples, pure=False).result()
        self.client.register_plugin(WarmUp(examples), name=WarmUp.name)
        self.outcome.warm_up = list(self.client.run(_warm_up_report).values())
        self.outcome.workers = len(self.client.nthreads())

    def _stop(self) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def _slots(self) -> int:
        assert self.client is not None
        return max(1, sum(self.client.nthreads().values()))

    # ----------------------------------------------------------------- run

    def run(self) -> Outcome:
        """Run every task not yet in the store; returns what happened."""
        t0 = time.perf_counter()
        if not self.todo:
            self.echo(f"nothing to do: all {self.outcome.total} tasks are in {self.study.out}")
            self.store.close()
            return self.outcome
        try:
            self._start()
            self.outcome.startup_s = time.perf_counter() - t0
            where = self.study.scheduler or f"a local cluster of {self.outcome.workers} workers"
            self.echo(
                f"{len(self.todo)} tasks to run ({self.outcome.skipped} already done) on {where}"
            )
            self.echo(f"dashboard: {self.outcome.dashboard}")
            t1 = time.perf_counter()
            try:
                self._loop()
            finally:
                self.outcome.run_s = time.perf_counter() - t1
        except KeyboardInterrupt:
            self.outcome.interrupted = True
        finally:
            self.outcome.elapsed_s = time.perf_counter() - t0
            self._stop()
            self.store.close()
        return self.outcome

    def _loop(self) -> None:
        from distributed import wait

        assert self.client is not None
        queue: deque[_Attempt] = deque(_Attempt(t, 1, 0.0) for t in self.todo)
        inflight: dict[Future, _Attempt] = {}
        slots, slots_at = self._slots(), time.monotonic()
        with StudyProgress(len(self.todo), self.show_progress, self.echo) as bar:
            try:
                while queue or inflight:
                    if time.monotonic() - slots_at > 1.0:
                        slots, slots_at = self._slots(), time.monotonic()
                    while queue and len(inflight) < AHEAD * slots:
                        attempt = queue.popleft()
                        attempt.submitted = time.monotonic()
                        future = self.client.submit(
                            self.runner,
                            attempt.task,
                            key=f"cdviz-{attempt.task.key[:16]}-{attempt.number}",
                            pure=False,
                        )
                        inflight[future] = attempt
                    bar.update(self.outcome.done, self.outcome.failed, min(len(inflight), slots))
                    try:
                        finished, _ = wait(
                            list(inflight), timeout=POLL_S, return_when="FIRST_COMPLETED"
                        )
                    except (TimeoutError, asyncio.TimeoutError):  # nothing finished yet
                        finished = set()
                    for future in finished:
                        self._settle(future, inflight.pop(future), queue)
                    self._expire(inflight, queue)
                bar.update(self.outcome.done, self.outcome.failed, 0)
            except KeyboardInterrupt:
                for future in inflight:
                    future.cancel()
                self.echo(
                    f"interrupted: {len(inflight)} running tasks cancelled; finished rows are saved"
                )
                raise

    def _settle(self, future: Future, attempt: _Attempt, queue: deque[_Attempt]) -> None:
        """Store a finished future's row, or log its failure and retry it."""
        from distributed.scheduler import KilledWorker

        if future.status == "finished":
            row = future.result()
        else:
            error = future.exception() if future.status == "error" else None
            if isinstance(error, KilledWorker):
                reason = f"worker died while running it ({error})"
            else:
                reason = f"lost by the cluster ({future.status}: {error!r})"
            row = {"status": "failed", "reason": reason, "retry": True}
        future.release()
        self._record(attempt, row, queue)

    def _record(self, attempt: _Attempt, row: dict[str, Any], queue: deque[_Attempt]) -> None:
        if row.get("status") == "failed":
            self.store.log_failure(
                attempt.task.key, attempt.number, row["reason"], row.get("worker")
            )
            retry = row.get("retry", True) and not str(row["reason"]).startswith(REASON_WORLD)
            if retry and attempt.number <= self.study.retries:
                self.outcome.retried += 1
                queue.appendleft(_Attempt(attempt.task, attempt.number + 1, 0.0))
                return
            self.outcome.failed += 1
        else:
            self.outcome.done += 1
        self.store.write(attempt.task, row, attempt.number, self.study.name)
        if self.on_row is not None:
            self.on_row(row, self)

    def _expire(self, inflight: dict[Future, _Attempt], queue: deque[_Attempt]) -> None:
        """Give up on tasks far past their limit: restart their worker, record, retry."""
        now = time.monotonic()
        late = [
            f for f, a in inflight.items() if now - a.submitted > 2 * a.task.time_limit + GRACE_S
        ]
        if not late:
            return
        assert self.client is not None
        processing = self.client.processing()
        where = {key: worker for worker, keys in processing.items() for key in keys}
        for future in late:
            attempt = inflight[future]
            worker = where.get(future.key)
            if worker is None:  # still queued (a worker was lost): its clock starts now
                attempt.submitted = now
                continue
            del inflight[future]
            future.cancel()
            try:
                self.client.restart_workers([worker], timeout=60)
            except Exception as error:  # an unrestartable worker is the cluster's problem
                self.echo(f"could not restart {worker}: {error}")
            reason = (
                f"timeout: no answer {now - attempt.submitted:.0f} s after submission "
                f"(limit {attempt.task.time_limit:g} s); worker {worker} restarted"
            )
            self._record(
                attempt,
                {"status": "failed", "reason": reason, "retry": True, "worker": worker},
                queue,
            )


def run_study(study: Study, tasks: Sequence[Task], **options: Any) -> Outcome:
    """Run a study (see :class:`Engine` for the options)."""
    if not tasks:
        raise CdvizError("the study has no tasks (no worlds?)")
    return Engine(study, tasks, **options).run()


__all__ = ["Engine", "Outcome", "WarmUp", "default_workers", "run_study", "warm_up_examples"]
