"""The solve worker: one thread that runs the planner off the GUI threads.

It is generic: it calls ``solve_fn(world, settings, progress=..., cancel=...)``
(by default :func:`default_solve`). Submitting a job cancels the one in
flight, and only the newest pending job is kept, so a burst of edits ends in
one solve of the latest world.

Plans that exist before the solve returns (the run's first trajectory, then
the anytime planner's verified improvements) reach ``on_interim`` through the
``interim`` keyword the worker passes to ``solve_fn`` when it was given one;
they may arrive in any thread (the planner's reader thread, too).
"""

from __future__ import annotations

import inspect
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from cdviz.cancel import CancelToken
from cdviz.errors import CdvizError
from cdviz.world import PlannerSettings, World

SolveFn = Callable[..., Any]
"""``solve_fn(world, settings, *, progress, cancel) -> Plan`` (see :func:`default_solve`)."""

Interim = Callable[[Any, str], None]
"""``interim(plan, kind)``: a plan shown before the final one; ``kind`` is
``"motion"`` (the run's first trajectory: unverified, nothing displaced; it comes
before any verified plan) or ``"improved"`` (a verified plan better than the last)."""

STRATEGY_BEST = "best"
"""The default strategy (:func:`cdviz.planner.solve`'s)."""


def default_solve(
    world: World,
    settings: PlannerSettings,
    *,
    progress,
    cancel,
    strategy: str = STRATEGY_BEST,
    time_budget: float | None = None,
    interim: Interim | None = None,
    cache: Any = None,
) -> Any:
    """Solve one job with :func:`cdviz.planner.solve` (imported when the first solve runs).

    Every strategy hands its first trajectory to ``interim(plan, "motion")`` as soon as
    it exists (the editor draws it at once), and ``best`` its verified improvements to
    ``interim(plan, "improved")``; ``cache`` is the editor's warmed solver cache.
    """
    from cdviz.planner import DEFAULT_TIME_BUDGET, STRATEGIES, solve

    if strategy not in STRATEGIES:
        raise CdvizError(f"unknown strategy {strategy!r}; allowed: {', '.join(STRATEGIES)}")

    def as_interim(kind: str) -> Callable[[Any], None] | None:
        return None if interim is None else (lambda plan: interim(plan, kind))

    return solve(
        world,
        settings,
        strategy=strategy,  # type: ignore[arg-type]  # checked against STRATEGIES above
        time_budget=time_budget if time_budget is not None else DEFAULT_TIME_BUDGET,
        progress=progress,
        on_improved=as_interim("improved"),
        on_motion=as_interim("motion"),
        cancel=cancel,
        cache=cache,
    )


@dataclass(frozen=True)
class SolveJob:
    """One solve request: the world and settings of one revision."""

    world: World
    settings: PlannerSettings
    revision: int
    submitted_at: float = field(default_factory=time.perf_counter)
    """``time.perf_counter()`` when it was submitted."""
    strategy: str = STRATEGY_BEST
    """One of :data:`cdviz.planner.STRATEGIES` (:func:`cdviz.planner.solve`'s ``strategy``)."""
    time_budget: float | None = None
    """Seconds the ``best`` search may spend [s]; None: the planner's default."""
    speculative: bool = False
    """Started during a drag for the world the drag would commit (``revision`` is the one
    that commit would make); it counts only once the state's world is this ``world``."""

    @property
    def solver_kwargs(self) -> dict[str, Any]:
        """The keywords beyond the defaults, so simple solve functions need not know them."""
        extra: dict[str, Any] = {}
        if self.strategy != STRATEGY_BEST:
            extra["strategy"] = self.strategy
        if self.time_budget is not None and self.strategy == STRATEGY_BEST:
            extra["time_budget"] = self.time_budget
        return extra


@dataclass(frozen=True)
class SolveOutcome:
    """What a job produced: a plan, or an error (a message and its traceback)."""

    job: SolveJob
    plan: Any | None
    error: str = ""
    detail: str = ""
    cancelled: bool = False
    elapsed_s: float = 0.0


class SolverWorker:
    """Runs solves one at a time in a daemon thread.

    Args:
        on_done: called in the worker thread with each finished (or failed) job.
        on_progress: called with (job, stage, fraction 0..1) while a job runs.
        solve_fn: the solver; :func:`default_solve` when None.
        on_interim: called with (job, plan, kind) for each plan the solver hands out
            before it returns (see :data:`Interim`), in whatever thread the solver
            calls from, and never once the job was cancelled; when None, ``solve_fn``
            gets no ``interim`` keyword.

    :attr:`on_start` (None by default) is called in the worker thread with each job
    just before the solver runs; tests and benchmarks use it to see what the solver
    was given and when.
    """

    def __init__(
        self,
        on_done: Callable[[SolveOutcome], None],
        on_progress: Callable[[SolveJob, str, float], None] | None = None,
        solve_fn: SolveFn | None = None,
        on_interim: Callable[[SolveJob, Any, str], None] | None = None,
    ) -> None:
        self.solve_fn = solve_fn or default_solve
        self.on_interim = on_interim
        self.on_done = on_done
        self.on_progress = on_progress
        self._cond = threading.Condition()
        self._pending: SolveJob | None = None
        self._running: SolveJob | None = None
        self._token: CancelToken | None = None
        self._stop = False
        self.on_start: Callable[[SolveJob], None] | None = None
        self._thread = threading.Thread(target=self._run, name="cdviz-solver", daemon=True)
        self._thread.start()

    @property
    def current_job(self) -> SolveJob | None:
        """The job pending, else the one running (None when idle)."""
        with self._cond:
            return self._pending or self._running

    @property
    def busy(self) -> bool:
        with self._cond:
            return self._running is not None or self._pending is not None

    def submit(self, job: SolveJob) -> None:
        """Queue a job; it replaces any pending one and cancels the one running."""
        with self._cond:
            self._pending = job
            if self._token is not None:
                self._token.cancel()
            self._cond.notify()

    def cancel(self) -> None:
        """Drop the pending job and cancel the running one."""
        with self._cond:
            self._pending = None
            if self._token is not None:
                self._token.cancel()

    def close(self) -> None:
        with self._cond:
            self._stop = True
            self._pending = None
            if self._token is not None:
                self._token.cancel()
            self._cond.notify()
        self._thread.join(timeout=5)

    def wait_idle(self, timeout: float = 60.0) -> bool:
        """Block until no job is pending or running (True) or the timeout passes."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._running is not None or self._pending is not None:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(min(left, 0.1))
        return True

    def _accepts(self, keyword: str) -> bool:
        """Whether ``solve_fn`` takes ``keyword`` (a test's two-line solver takes none of
        the optional ones; :func:`default_solve` and ``**kwargs`` solvers take all)."""
        try:
            parameters = inspect.signature(self.solve_fn).parameters
        except (TypeError, ValueError):  # a builtin without a signature: pass everything
            return True
        return keyword in parameters or any(
            p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()
        )

    def _interim_for(self, job: SolveJob, token: CancelToken) -> Interim:
        def interim(plan: Any, kind: str) -> None:
            # An edit cancels the job; a plan the planner hands out after that is stale.
            if self.on_interim is not None and not token.cancelled:
                self.on_interim(job, plan, kind)

        return interim

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                job = self._pending
                assert job is not None  # the wait above ends on a job or on stop
                self._pending = None
                token = CancelToken()
                self._running, self._token = job, token
            if self.on_start is not None:
                self.on_start(job)
            start = time.perf_counter()

            def progress(stage: str, fraction: float, job: SolveJob = job) -> None:
                if self.on_progress is not None:
                    self.on_progress(job, stage, fraction)

            extra = job.solver_kwargs
            if self.on_interim is not None:
                extra["interim"] = self._interim_for(job, token)
            extra = {k: v for k, v in extra.items() if self._accepts(k)}
            try:
                plan = self.solve_fn(
                    job.world, job.settings, progress=progress, cancel=token, **extra
                )
                outcome = SolveOutcome(
                    job, plan, cancelled=token.cancelled, elapsed_s=time.perf_counter() - start
                )
            except Exception as error:  # any solver failure is shown, never raised in the GUI
                outcome = SolveOutcome(
                    job,
                    None,
                    error=f"{type(error).__name__}: {error}",
                    detail=traceback.format_exc(),
                    cancelled=token.cancelled,
                    elapsed_s=time.perf_counter() - start,
                )
            try:
                self.on_done(outcome)
            finally:
                with self._cond:
                    self._running, self._token = None, None
                    self._cond.notify_all()


__all__ = [
    "STRATEGY_BEST",
    "CancelToken",
    "Interim",
    "SolveJob",
    "SolveOutcome",
    "SolverWorker",
    "default_solve",
]
