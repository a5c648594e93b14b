"""World file text to JSON data: strict UTF-8, bounded nesting, every number kept for its field.

Python's json module is lenient where a world file must not be, and fails where
the failure should name a field:

- ``json.loads(bytes)`` guesses UTF-16 and UTF-32 and skips a byte-order mark;
  world files are UTF-8, so anything else is refused, saying so.
- Arrays nested about a thousand deep raise RecursionError (in the decoder or in
  whatever later shows the value), so nesting is bounded before decoding.
- An integer literal past Python's 4300-digit limit raises ValueError with no
  field; it is decoded to :class:`~cdviz.world.rules.HugeInteger`, which
  validation refuses at its field path.
- ``NaN`` and ``Infinity`` are decoded to marked floats that show as written, so
  validation refuses them at their field path.
"""

from __future__ import annotations

import codecs
import json
import re

import numpy as np

from cdviz.errors import WorldError
from cdviz.world.rules import MAX_JSON_DEPTH, HugeInteger

MAX_INTEGER_DIGITS = 1000
"""Longest integer literal decoded as a number; longer ones exceed every cap anyway."""

_BYTE_ORDER_MARKS = (  # UTF-32 first: its little-endian mark starts with UTF-16's
    (codecs.BOM_UTF32_LE, "UTF-32"),
    (codecs.BOM_UTF32_BE, "UTF-32"),
    (codecs.BOM_UTF8, "UTF-8 byte-order"),
    (codecs.BOM_UTF16_LE, "UTF-16"),
    (codecs.BOM_UTF16_BE, "UTF-16"),
)
_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)
"""A JSON string literal (brackets inside it do not nest)."""


def decode_json(text: str | bytes, source: str) -> object:
    """The JSON data of a world file's text.

    Args:
        text: the file's bytes (must be UTF-8) or its text.
        source: the file name for error messages.

    Raises:
        WorldError: naming the file and where (``line L column C``) for text that
            is not UTF-8, nests deeper than MAX_JSON_DEPTH or is not JSON.
    """
    if isinstance(text, bytes):
        text = _utf8(text, source)
    if text.startswith("\ufeff"):
        raise WorldError(
            source,
            "line 1 column 1",
            "\ufeff",
            "expected UTF-8 text without a byte-order mark; save the file as plain UTF-8",
        )
    if "\x00" in text:
        _refuse_nul(text, source)
    _check_depth(text, source)
    try:
        return json.loads(text, parse_constant=_JsonConstant, parse_int=_integer)
    except json.JSONDecodeError as error:
        raise WorldError(
            source, f"line {error.lineno} column {error.colno}", error.msg, "expected valid JSON"
        ) from error
    except (ValueError, RecursionError) as error:  # not expected past the checks above
        raise WorldError(source, "<file>", str(error), "expected valid JSON") from error


def _utf8(data: bytes, source: str) -> str:
    """The bytes decoded as strict UTF-8 (no byte-order mark, no NUL)."""
    for mark, name in _BYTE_ORDER_MARKS:
        if data.startswith(mark):
            raise WorldError(
                source,
                "line 1 column 1",
                data[: len(mark)],
                f"expected UTF-8 text; this starts with a {name} mark: save the file as "
                "UTF-8 without a byte-order mark",
            )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        where = _position(data[: error.start].decode("utf-8"))
        raise WorldError(
            source,
            where,
            data[error.start : error.start + 4],
            f"expected UTF-8 text ({error.reason}); save the file as UTF-8",
        ) from error


def _refuse_nul(text: str, source: str) -> None:
    offset = text.index("\x00")
    raise WorldError(
        source,
        _position(text[:offset]),
        text[max(0, offset - 2) : offset + 2],
        "expected UTF-8 text; found a NUL character (is the file UTF-16 or UTF-32? "
        "save it as UTF-8)",
    )


def _check_depth(text: str, source: str) -> None:
    """Refuse text whose arrays and objects nest deeper than MAX_JSON_DEPTH."""
    if text.count("[") + text.count("{") <= MAX_JSON_DEPTH:  # cannot be too deep
        return
    # Blank out string literals (same length, so offsets stay), then a running
    # sum of +1 per opening and -1 per closing bracket is the depth at each char.
    masked = _STRING.sub(lambda match: " " * len(match.group()), text)
    codes = np.frombuffer(masked.encode("utf-32-le", "surrogatepass"), dtype="<u4")
    steps = np.isin(codes, (ord("["), ord("{"))).astype(np.int32)
    steps -= np.isin(codes, (ord("]"), ord("}")))
    over = np.flatnonzero(np.cumsum(steps) > MAX_JSON_DEPTH)
    if over.size:
        offset = int(over[0])
        raise WorldError(
            source,
            _position(text[:offset]),
            f"nesting deeper than {MAX_JSON_DEPTH} levels",
            f"world files nest arrays and objects at most {MAX_JSON_DEPTH} deep "
            "(format v1 needs 6)",
        )


def _position(before: str) -> str:
    """``line L column C`` (1-based) of the character after ``before``."""
    line = before.count("\n") + 1
    column = len(before) - (before.rfind("\n") + 1) + 1
    return f"line {line} column {column}"


def _integer(literal: str) -> int | HugeInteger:
    digits = len(literal.lstrip("-"))
    return HugeInteger(digits) if digits > MAX_INTEGER_DIGITS else int(literal)


class _JsonConstant(float):
    """A ``NaN`` / ``Infinity`` literal from the JSON text; shows as written."""

    literal: str

    def __new__(cls, name: str) -> _JsonConstant:
        number = super().__new__(cls, name)
        number.literal = name
        return number

    def __repr__(self) -> str:
        return self.literal
