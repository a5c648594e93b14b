"""A cancel flag shared by every long-running stage; imports nothing heavy.

The editor's worker, the CLI and the batch runner hold a :class:`CancelToken`
and pass it down; the overlap stage, the displacement stage, verification and
the grid searches poll ``token.cancelled`` inside their loops.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Protocol


class Cancel(Protocol):
    """Anything with a ``cancelled`` flag (a :class:`CancelToken`, or a test's own)."""

    @property
    def cancelled(self) -> bool: ...


class CancelToken:
    """A thread-safe flag that asks a running stage to stop at its next step."""

    def __init__(self) -> None:
        self._event = threading.Event()

    def cancel(self) -> None:
        """Ask the stage to stop."""
        self._event.set()

    @property
    def cancelled(self) -> bool:
        """Whether :meth:`cancel` was called."""
        return self._event.is_set()


class CancelWhen:
    """A :class:`Cancel` whose flag is a callable's answer (a stop function, a deadline)."""

    def __init__(self, stop: Callable[[], bool]):
        self.stop = stop

    @property
    def cancelled(self) -> bool:
        return bool(self.stop())


def with_deadline(base: Cancel, seconds: float) -> CancelWhen:
    """A flag that turns on with ``base``, or ``seconds`` from now, whichever comes first
    (the clock starts here: make it when the run it caps starts)."""
    until = time.perf_counter() + seconds
    return CancelWhen(lambda: base.cancelled or time.perf_counter() > until)


__all__ = ["Cancel", "CancelToken", "CancelWhen", "with_deadline"]
