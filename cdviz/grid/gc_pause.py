"""Python's cycle collector paused while a grid search runs.

A search allocates hundreds of thousands of small containers (region edges, labels)
that live until it returns and form no cycles, so the collector's passes over them find
nothing to free; they took about 15 % of a displacement search's time (in-process,
alternating: 0.83-0.86 of the time with the collector paused, on a dense circle field
and a rooms world at 0.13 m over 8 headings). Reference counting still frees all of it.
"""

from __future__ import annotations

import functools
import gc
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import ParamSpec, TypeVar

P = ParamSpec("P")
R = TypeVar("R")


@contextmanager
def gc_paused() -> Iterator[None]:
    """No cyclic garbage collection inside; switched back on after, if it was on (a
    nested pause, or a caller that had it off, keeps it off)."""
    was_on = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_on:
            gc.enable()


def with_gc_paused(function: Callable[P, R]) -> Callable[P, R]:
    """``function`` run inside :func:`gc_paused`."""

    @functools.wraps(function)
    def paused(*args: P.args, **kwargs: P.kwargs) -> R:
        with gc_paused():
            return function(*args, **kwargs)

    return paused
