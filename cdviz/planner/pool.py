"""Grid searches in a second process, so they run while the MPC runs here.

The searches are Python and numpy over bitsets and the MPC is CasADi; both hold
the GIL, so threads would take turns. A worker process uses the second core.
It is a plain ``python -m cdviz.planner.worker`` child speaking pickled frames
over its stdin and stdout (not :mod:`multiprocessing`, whose spawned workers
re-import the caller's ``__main__`` script), started on first use and kept
for later calls. A search of a cancelled or finished run is told to stop and
polls that flag every few hundred node expansions. When no worker can be
started, or ``CDVIZ_PLANNER_WORKERS=1``, the searches run inline.
"""

from __future__ import annotations

import os
import pickle
import queue
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import IO, Any

from cdviz.errors import CancelledError, CdvizError
from cdviz.planner.refine import can_drive, drive_route
from cdviz.planner.routes import Route, mcd_route, mcr_route
from cdviz.result import Plan
from cdviz.world import PlannerSettings, World

_HEADER = struct.Struct("<Q")


def _send(stream: IO[bytes], message: Any) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def _receive(stream: IO[bytes]) -> Any:
    head = stream.read(_HEADER.size)
    if len(head) < _HEADER.size:
        raise EOFError
    (size,) = _HEADER.unpack(head)
    data = stream.read(size)
    if len(data) < size:
        raise EOFError
    return pickle.loads(data)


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


class _Flag:
    """A :class:`cdviz.cancel.Cancel` over a stop callable."""

    def __init__(self, stop: Callable[[], bool]):
        self.stop = stop

    @property
    def cancelled(self) -> bool:
        return bool(self.stop())


def _run_search(kind: str, world: World, kwargs: dict[str, Any], stop: Callable[[], bool]) -> Found:
    """One grid search, and (with ``kwargs["drive"]``: the planner settings) the route
    driven by the robot's model into a verified plan, all without CasADi."""
    kwargs = dict(kwargs)
    settings: PlannerSettings | None = kwargs.pop("drive", None)
    search = mcd_route if kind == "mcd" else mcr_route
    route = search(world, cancel=stop, **kwargs)
    if route is None or settings is None or not can_drive(world):
        return Found(route)
    t0 = time.perf_counter()
    try:
        plan = drive_route(world, settings, route, cancel=_Flag(stop))
    except CancelledError:
        return Found(route, note="cut by the budget")
    except CdvizError as error:
        return Found(route, note=str(error))
    return Found(route, plan, time.perf_counter() - t0)


# --------------------------------------------------------------------------- parent side


class _Worker:
    """The child process and the futures of the searches sent to it."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "cdviz.planner.worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=os.environ.copy(),
        )
        self.lock = threading.Lock()
        self.futures: dict[int, Future] = {}
        self.next_id = 0
        self.alive = True
        self.reader = threading.Thread(target=self._read, name="cdviz-planner-pool", daemon=True)
        self.reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        try:
            while True:
                _, job, found, error = _receive(self.proc.stdout)
                with self.lock:
                    fut = self.futures.pop(job, None)
                if fut is not None:
                    if error is not None:
                        fut.set_exception(CdvizError(error))
                    else:
                        fut.set_result(found)
        except (EOFError, OSError, pickle.UnpicklingError):
            pass
        with self.lock:
            self.alive = False
            pending, self.futures = self.futures, {}
        for fut in pending.values():
            fut.set_exception(RuntimeError("the planner's search process ended"))

    def submit(self, kind: str, world: World, kwargs: dict[str, Any]) -> tuple[int, Future]:
        fut: Future = Future()
        with self.lock:
            if not self.alive:
                raise RuntimeError("the planner's search process ended")
            job = self.next_id
            self.next_id += 1
            self.futures[job] = fut
            assert self.proc.stdin is not None
            _send(self.proc.stdin, ("search", job, kind, world, kwargs))
        return job, fut

    def cancel(self, job: int) -> None:
        with self.lock:
            if not self.alive:
                return
            try:
                assert self.proc.stdin is not None
                _send(self.proc.stdin, ("cancel", job))
            except OSError:
                self.alive = False


class _Shared:
    """The one worker of this process, started on first use."""

    lock = threading.Lock()
    worker: _Worker | None = None


def _get_worker() -> _Worker | None:
    if os.environ.get("CDVIZ_PLANNER_WORKERS", "2") == "1":
        return None
    with _Shared.lock:
        if _Shared.worker is not None and not _Shared.worker.alive:
            _Shared.worker = None
        if _Shared.worker is None:
            try:
                _Shared.worker = _Worker()
            except OSError:
                _Shared.worker = None
        return _Shared.worker


def warm_up() -> bool:
    """Start the search process now (it takes about a second to import the grid code),
    e.g. when the editor opens, so the first solve does not wait for it.

    Returns:
        Whether a worker is running (False: searches will run inline).
    """
    return _get_worker() is not None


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
        self.worker = _get_worker()
        self.jobs: list[int] = []
        self.inline: list[tuple[str, World, dict[str, Any], Callable[[Found], None]]] = []

    def submit(
        self, kind: str, world: World, on_done: Callable[[Found], None], **kwargs: Any
    ) -> None:
        """Start a search (``mcr`` or ``mcd``; ``drive=settings`` to drive the route too).

        ``on_done(found)`` is called when it ends: from the worker's reader thread,
        or, inline, from :meth:`run_inline`.
        """
        if self.worker is not None:
            try:
                job, fut = self.worker.submit(kind, world, kwargs)
                self.jobs.append(job)
                fut.add_done_callback(lambda f: on_done(_outcome(f)))
                return
            except (RuntimeError, OSError):
                self.worker = None
        self.inline.append((kind, world, kwargs, on_done))

    def run_inline(self) -> None:
        """Run the searches no worker took, here and now, in submission order."""
        while self.inline:
            kind, world, kwargs, on_done = self.inline.pop(0)
            try:
                found = _run_search(kind, world, kwargs, self.stop)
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
    cancelled: set[int] = set()

    def read() -> None:
        try:
            while True:
                message = _receive(stdin)
                if message[0] == "cancel":
                    cancelled.add(message[1])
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

        if job not in cancelled:
            try:
                found = _run_search(kind, world, kwargs, stop)
            except CdvizError as exc:
                error = str(exc)
            except MemoryError:
                error = "the grid search ran out of memory"
        try:
            _send(stdout, ("done", job, found, error))
        except (BrokenPipeError, OSError):
            return  # the planner exited (a CLI run ends): nobody is listening


__all__ = ["Found", "Searches", "serve", "warm_up"]
