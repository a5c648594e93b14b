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
        shown = _one_line(_shown(value))
        where = _one_line(f"{source}: {field}" if field else source)
        super().__init__(f"{where}: found {shown}; {allowed}")

    def __reduce__(self) -> tuple[type[WorldError], tuple[str, str, object, str]]:
        # The default pickling calls cls(message) and fails on this signature;
        # errors cross process boundaries (worker pools), so rebuild from the parts.
        return (type(self), (self.source, self.field, self.value, self.allowed))


SHOWN_WIDTH = 80
"""Longest value an error message shows [characters]; longer ones end in "..."."""


def _one_line(text: str) -> str:
    """The text with unprintable characters (newlines, surrogates, controls) escaped.

    File names and field names come from the input (a JSON key may be ``"\\n"``);
    the message must stay one printable line.
    """
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _shown(value: object) -> str:
    """The value as a message shows it: its repr, cut to SHOWN_WIDTH, never raising.

    repr itself can fail on what a bad input holds: a list nested a thousand deep
    (RecursionError) or an integer past Python's 4300-digit string limit
    (ValueError). The error being reported must still come out, so those get a
    summary such as ``<integer of 5000 digits>``.
    """
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 10_000:
        digits = int(value.bit_length() * 0.30103) + 1  # log10(2): about this many digits
        return f"<integer of about {digits} digits>"
    try:
        shown = repr(value)
    except (RecursionError, ValueError):
        shown = f"<{type(value).__name__} too deep or too large to show>"
    if len(shown) > SHOWN_WIDTH:
        shown = shown[: SHOWN_WIDTH - 3] + "..."
    return shown


class SolverError(CdvizError):
    """A solver stage could not produce a result (the message says which and why)."""


class CancelledError(CdvizError):
    """A solve was cancelled through its cancel token."""
