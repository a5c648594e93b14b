"""Exceptions raised by cdviz: one root, a few specific kinds."""

from __future__ import annotations


class CdvizError(Exception):
    """Root of every error cdviz raises on purpose."""


class WorldError(CdvizError):
    """A world file or world dict is malformed.

    The message names the source (file), the field path (``obstacles[3].shape.radius``),
    the value found and what is allowed.
    """

    def __init__(self, source: str, field: str, value: object, allowed: str) -> None:
        self.source = source
        self.field = field
        self.value = value
        self.allowed = allowed
        shown = repr(value)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: found {shown}; {allowed}")

    def __reduce__(self) -> tuple[type[WorldError], tuple[str, str, object, str]]:
        # The default pickling calls cls(message) and fails on this signature;
        # errors cross process boundaries (worker pools), so rebuild from the parts.
        return (type(self), (self.source, self.field, self.value, self.allowed))


class SolverError(CdvizError):
    """A solver stage could not produce a result (the message says which and why)."""


class CancelledError(CdvizError):
    """A solve was cancelled through its cancel token."""
