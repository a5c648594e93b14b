"""What every ``cdviz`` command shares: exit codes, the WORLD help, safe printing.

Text printed comes from files and the command line (world names, obstacle ids, file
names): it is escaped so that it can neither raise on a terminal that is not UTF-8
nor reach the terminal as an escape sequence.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import TextIO

from cdviz.world import shipped_worlds

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2

WORLD_HELP = "a world file, or the name of a shipped world ({names})"


def world_help() -> str:
    """The help of a WORLD argument, naming the shipped worlds."""
    try:
        names = ", ".join(shipped_worlds())
    except OSError:  # pragma: no cover - a broken install still gets help
        names = "none found"
    return WORLD_HELP.format(names=names)


def printable(text: str, stream: TextIO) -> str:
    """The text with what the stream cannot encode backslash-escaped.

    A file name from the command line may hold undecodable bytes (as lone
    surrogates) and a terminal may not be UTF-8; printing must not raise.
    """
    encoding = getattr(stream, "encoding", None) or "utf-8"
    return text.encode(encoding, "backslashreplace").decode(encoding, "replace")


def say(line: str) -> None:
    """Print one line to stdout, escaping control characters and what it cannot encode.

    World names and descriptions are the file's text: an escape sequence in
    them must not reach the terminal as one.
    """
    if not line.isprintable():
        line = "".join(c if c.isprintable() else repr(c)[1:-1] for c in line)
    print(printable(line, sys.stdout))


def error(message: object) -> None:
    """Print one error line to stderr (escaping what it cannot show)."""
    print(printable(f"error: {message}", sys.stderr), file=sys.stderr)


def print_rows(rows: Sequence[tuple[str, str]]) -> None:
    """Print (label, value) rows as a two-column table, labels padded to one width."""
    width = max(len(label) for label, _ in rows)
    for label, value in rows:
        say(f"{label:<{width}}  {value}")
