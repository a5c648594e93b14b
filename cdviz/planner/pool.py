"""Grid searches in a second process, so they run while the MPC runs here.

The searches are Python and numpy over bitsets and the MPC is CasADi; both hold
the GIL, so threads would take turns. A worker process uses the second core.
The process itself (starting it, the frames) is :mod:`cdviz.search_process`, which
imports nothing of the planner, so a command can start it before its own imports;
this module is what runs in it and what the planner sends it. A search of a
cancelled or finished run is told to stop and polls that flag every few hundred
node expansions. When no worker can be started, or ``CDVIZ_PLANNER_WORKERS=1``,
the searches run inline.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any

import numpy as np

from cdviz.cancel import CancelWhen
from cdviz.errors import CancelledError, CdvizError
from cdviz.planner.refine import can_drive, drive_route
from cdviz.planner.routes import Route, mcd_route, mcr_route
from cdviz.result import Plan
from cdviz.search_process import receive_frame, send_frame, shared_process
from cdviz.world import PlannerSettings, World


@dataclass(frozen=True)
class Found:
    """What one worker job returns: the route, and the route driven into a plan."""

    route: Route | None
    """The grid route; None when the search found none (or was stopped)."""
    drive: Plan | None = None
    """:func:`refine.drive_route` of it, verified or not; None when not driven."""
    drive_s: float = 0.0
    """Time driving, displacing and verifying [s]."""
    note: str = ""
    """Why there is no drive plan, when it was tried."""
    error: str = ""
    """Why the search gave nothing (it refused the world, or the worker died)."""


def _run_search(
    kind: str,
    world: World,
    kwargs: dict[str, Any],
    stop: Callable[[], bool],
    on_early: Callable[[Found], None] | None = None,
    settled: Callable[[], bool] = lambda: False,
) -> Found:
    """One grid search, and (with ``kwargs["drive"]``: the planner settings) the route
    driven by the robot's model into a verified plan, all without CasADi.

    ``kwargs["early"]`` (a displacement search that drives): its greedy route is driven
    as soon as the greedy pass ends and handed to ``on_early``, before the exact search
    runs (on bounded-s17-004 the greedy pass took 0.02 s, the exact one 0.34 s to end
    on the same path), unless ``settled()`` says the run has a verified plan already:
    then the drive would only delay the searches that improve on it (driving every
    greedy route made 6 of 66 seed-17 MCD plans worse and none better). An exact route
    on a driven greedy route's path is not driven again."""
    kwargs = dict(kwargs)
    settings: PlannerSettings | None = kwargs.pop("drive", None)
    early = kwargs.pop("early", False)
    if settings is not None and not can_drive(world):
        settings = None  # nothing drives here: the route alone
    ahead: list[Route] = []
    if early and settings is not None and kind == "mcd" and on_early is not None:
        drive = settings

        def greedy(route: Route) -> None:
            if not settled():
                ahead.append(route)
                on_early(_drive_found(world, drive, route, stop))

        kwargs["on_greedy"] = greedy
    search = mcd_route if kind == "mcd" else mcr_route
    route = search(world, cancel=stop, **kwargs)
    if route is None or settings is None:
        return Found(route)
    if ahead and np.array_equal(route.path, ahead[0].path):
        return Found(route, note=f"the path of its greedy pass, driven as {ahead[0].name}")
    return _drive_found(world, settings, route, stop)


def _drive_found(
    world: World, settings: PlannerSettings, route: Route, stop: Callable[[], bool]
) -> Found:
    """``route`` driven, displaced and verified (or why not)."""
    t0 = time.perf_counter()
    try:
        plan = drive_route(world, settings, route, cancel=CancelWhen(stop))
    except CancelledError:
        return Found(route, note="cut by the budget")
    except CdvizError as error:
        return Found(route, note=str(error))
    return Found(route, plan, time.perf_counter() - t0)


# --------------------------------------------------------------------------- parent side


def _outcome(fut: Future) -> Found:
    """A finished job's result; a refused world or a dead worker as a Found with no route."""
    try:
        found = fut.result()
    except CdvizError as error:
        return Found(None, error=str(error))
    except Exception:  # the worker died (memory, signal)
        return Found(None, error="the search process ended")
    return found if isinstance(found, Found) else Found(None, error="no result")


class Searches:
    """The grid searches of one planner round, in the worker process or inline."""

    def __init__(self, stop: Callable[[], bool]):
        self.stop = stop
        self.worker = shared_process()
        self.jobs: list[int] = []
        self.settled = False
        self.inline: list[
            tuple[
                str,
                World,
                dict[str, Any],
                Callable[[Found], None],
                Callable[[Found], None] | None,
            ]
        ] = []

    def submit(
        self,
        kind: str,
        world: World,
        on_done: Callable[[Found], None],
        on_early: Callable[[Found], None] | None = None,
        **kwargs: Any,
    ) -> None:
        """Start a search (``mcr`` or ``mcd``; ``drive=settings`` to drive the route too).

        ``on_done(found)`` is called when it ends; with ``on_early``, the search drives
        its greedy route ahead of the exact one and ``on_early(found)`` gets it. Both
        are called from the worker's reader thread, or, inline, from :meth:`run_inline`.
        """
        kwargs = {**kwargs, "early": on_early is not None}
        if self.worker is not None:
            try:
                job, fut = self.worker.submit(kind, world, kwargs, on_early)
                self.jobs.append(job)
                fut.add_done_callback(lambda f: on_done(_outcome(f)))
                return
            except (RuntimeError, OSError):
                self.worker = None
        self.inline.append((kind, world, kwargs, on_done, on_early))

    def settle(self) -> None:
        """The run has a verified plan: its searches drive no greedy route ahead."""
        self.settled = True
        if self.worker is not None:
            for job in self.jobs:
                self.worker.settle(job)

    def run_inline(self) -> None:
        """Run the searches no worker took, here and now, in submission order."""
        while self.inline:
            kind, world, kwargs, on_done, on_early = self.inline.pop(0)
            try:
                found = _run_search(kind, world, kwargs, self.stop, on_early, lambda: self.settled)
            except CdvizError as error:
                found = Found(None, error=str(error))
            on_done(found)

    def close(self) -> None:
        """Stop this round's searches that are still queued or running."""
        self.inline.clear()
        if self.worker is not None:
            for job in self.jobs:
                self.worker.cancel(job)


# --------------------------------------------------------------------------- child side


def serve() -> None:
    """The worker's loop: searches in order; cancel messages arrive on a thread."""
    stdin, stdout = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # nothing else may write into the frame stream
    jobs: queue.Queue = queue.Queue()
    cancelled = _Marks()
    settled = _Marks()  # jobs whose run has a verified plan (no early drive)

    def read() -> None:
        try:
            while True:
                message = receive_frame(stdin)
                if message[0] == "cancel":
                    cancelled.add(message[1])
                elif message[0] == "settle":
                    settled.add(message[1])
                else:
                    jobs.put(message)
        except (EOFError, OSError):
            jobs.put(None)

    threading.Thread(target=read, daemon=True).start()
    while True:
        message = jobs.get()
        if message is None:
            return
        _, job, kind, world, kwargs = message
        found, error = None, None

        def stop(job: int = job) -> bool:
            return job in cancelled

        def early(found: Found, job: int = job) -> None:
            send_frame(stdout, ("early", job, found, None))

        def has_plan(job: int = job) -> bool:
            return job in settled

        if job not in cancelled:
            try:
                found = _run_search(kind, world, kwargs, stop, early, has_plan)
            except CdvizError as exc:
                error = str(exc)
            except MemoryError:
                error = "the grid search ran out of memory"
        cancelled.finish(job)
        settled.finish(job)
        try:
            send_frame(stdout, ("done", job, found, error))
        except (BrokenPipeError, OSError):
            return  # the planner exited (a CLI run ends): nobody is listening


class _Marks:
    """Job ids marked by the parent (cancelled, settled), kept only for jobs not yet done.

    Jobs run in the order of their ids, so once job k is done no mark for an id up to k
    matters; a round cancels all its jobs at its end, finished ones too, and the marks
    of an editor's many solves would otherwise pile up for its lifetime."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.ids: set[int] = set()
        self.done_through = -1

    def add(self, job: int) -> None:
        with self.lock:
            if job > self.done_through:
                self.ids.add(job)

    def __contains__(self, job: object) -> bool:
        return job in self.ids

    def finish(self, job: int) -> None:
        """Job ``job`` (and so every earlier one) is done: forget their marks."""
        with self.lock:
            self.done_through = max(self.done_through, job)
            self.ids = {k for k in self.ids if k > self.done_through}


__all__ = ["Found", "Searches", "serve"]
