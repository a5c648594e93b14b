"""The planner's search process: starting it, and the frames both sides speak.

This module imports nothing of the planner, so a command can start the process
first thing (:func:`start`) and the child's imports (the grid code and SciPy, about
a second) run while this process does its own; the planner's side of the searches
is :mod:`cdviz.planner.pool`. The child is a plain ``python -m cdviz.planner.worker``
speaking pickled frames over its stdin and stdout (not :mod:`multiprocessing`, whose
spawned workers re-import the caller's ``__main__`` script), kept for later calls.
``CDVIZ_PLANNER_WORKERS=1`` means no process: the searches run inline.
"""

from __future__ import annotations

import os
import pickle
import struct
import subprocess
import sys
import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import IO, Any

from cdviz.errors import CdvizError

_HEADER = struct.Struct("<Q")


def send_frame(stream: IO[bytes], message: Any) -> None:
    """Write one pickled message with its length in front."""
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def receive_frame(stream: IO[bytes]) -> Any:
    """Read one message written by :func:`send_frame`.

    Raises:
        EOFError: the stream ended (the other side exited).
    """
    head = stream.read(_HEADER.size)
    if len(head) < _HEADER.size:
        raise EOFError
    (size,) = _HEADER.unpack(head)
    data = stream.read(size)
    if len(data) < size:
        raise EOFError
    return pickle.loads(data)


class SearchProcess:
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
        self.early: dict[int, Callable[[Any], None]] = {}
        self.next_id = 0
        self.alive = True
        self.reader = threading.Thread(target=self._read, name="cdviz-planner-pool", daemon=True)
        self.reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        try:
            while True:
                tag, job, found, error = receive_frame(self.proc.stdout)
                if tag == "early":  # a search's result ahead of its end
                    with self.lock:
                        ahead = self.early.get(job)
                    if ahead is not None:
                        ahead(found)
                    continue
                with self.lock:
                    fut = self.futures.pop(job, None)
                    self.early.pop(job, None)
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
            self.early.clear()
        for fut in pending.values():
            fut.set_exception(RuntimeError("the planner's search process ended"))

    def submit(
        self,
        kind: str,
        world: Any,
        kwargs: dict[str, Any],
        on_early: Callable[[Any], None] | None = None,
    ) -> tuple[int, Future]:
        """Send a search (``kind``, the world, its options); its job id and future.
        ``on_early`` gets what the search sends ahead of its end (an ``early`` frame),
        on the reader thread."""
        fut: Future = Future()
        with self.lock:
            if not self.alive:
                raise RuntimeError("the planner's search process ended")
            job = self.next_id
            self.next_id += 1
            self.futures[job] = fut
            if on_early is not None:
                self.early[job] = on_early
            assert self.proc.stdin is not None
            send_frame(self.proc.stdin, ("search", job, kind, world, kwargs))
        return job, fut

    def settle(self, job: int) -> None:
        """Tell the child that the run of ``job`` has a verified plan already."""
        self._tell(("settle", job))

    def cancel(self, job: int) -> None:
        """Tell the child to stop (or skip) the search ``job``."""
        self._tell(("cancel", job))

    def _tell(self, message: tuple[str, int]) -> None:
        with self.lock:
            if not self.alive:
                return
            try:
                assert self.proc.stdin is not None
                send_frame(self.proc.stdin, message)
            except OSError:
                self.alive = False


class _Shared:
    """The one search process of this process, started on first use."""

    lock = threading.Lock()
    process: SearchProcess | None = None


def shared_process() -> SearchProcess | None:
    """This process's search process (started now if it is not running); None when
    ``CDVIZ_PLANNER_WORKERS=1`` or it cannot be started."""
    if os.environ.get("CDVIZ_PLANNER_WORKERS", "2") == "1":
        return None
    with _Shared.lock:
        if _Shared.process is not None and not _Shared.process.alive:
            _Shared.process = None
        if _Shared.process is None:
            try:
                _Shared.process = SearchProcess()
            except OSError:
                _Shared.process = None
        return _Shared.process


def start() -> bool:
    """Start the search process now (it takes about a second to import the grid code),
    e.g. when the editor opens or before a command imports the planner, so the first
    solve does not wait for it.

    Returns:
        Whether a process is running (False: searches will run inline).
    """
    return shared_process() is not None
