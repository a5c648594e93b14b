"""The rules of world format v1: its name and version, its caps, and the field reader.

Every check of a value read from a world file (or passed through the API, such
as :class:`cdviz.world.PlannerSettings`) goes through :class:`Reader`, so each
refusal is one :class:`cdviz.errors.WorldError` naming the source, the field
path, the value found and what is allowed.

This module imports nothing of cdviz but the errors, so the world types can use
it to check themselves on construction.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, TypeVar

from cdviz.errors import WorldError

FORMAT = "cdviz.world"
VERSION = 1

MAX_FILE_BYTES = 5_000_000
"""Largest world file accepted [bytes]."""
MAX_OBSTACLES = 500
"""Most obstacles a world may hold."""
MAX_POLYGON_VERTICES = 256
"""Most vertices a polygon shape may hold."""
MAX_COORDINATE = 1.0e4
"""Largest absolute coordinate accepted [m]."""
MIN_POLYGON_AREA = 1.0e-9
"""Smallest area a polygon shape may have [m^2]."""

_Choice = TypeVar("_Choice", bound=str)


class Reader:
    """Reads typed fields from JSON data and raises WorldError with the field path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, value: object, allowed: str) -> WorldError:
        return WorldError(self.source, path, value, allowed)

    def mapping(
        self,
        value: object,
        path: str,
        required: Sequence[str],
        optional: Sequence[str] = (),
    ) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(path or "<top level>", value, "expected a JSON object")
        for key in required:
            if key not in value:
                where = f"{path}.{key}" if path else key
                raise self.fail(where, "<missing>", "this field is required")
        allowed = set(required) | set(optional)
        for key in value:
            if key not in allowed:
                where = f"{path}.{key}" if path else str(key)
                raise self.fail(
                    where, key, f"unknown field; allowed fields are {', '.join(sorted(allowed))}"
                )
        return value

    def number(
        self,
        value: object,
        path: str,
        *,
        positive: bool = False,
        non_negative: bool = False,
        limit: float = MAX_COORDINATE,
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, value, "expected a number")
        try:
            number = float(value)
        except OverflowError:  # an integer too large for a float
            raise self.fail(path, value, f"expected |value| <= {limit:g}") from None
        if not math.isfinite(number):
            raise self.fail(path, value, "expected a finite number (no NaN or infinity)")
        if abs(number) > limit:
            raise self.fail(path, value, f"expected |value| <= {limit:g}")
        if positive and number <= 0:
            raise self.fail(path, value, "expected a number > 0")
        if non_negative and number < 0:
            raise self.fail(path, value, "expected a number >= 0")
        return number

    def integer(self, value: object, path: str, low: int, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise self.fail(path, value, f"expected an integer in [{low}, {high}]")
        if not low <= value <= high:
            raise self.fail(path, value, f"expected an integer in [{low}, {high}]")
        return value

    def string(self, value: object, path: str, choices: Sequence[str] | None = None) -> str:
        if not isinstance(value, str):
            raise self.fail(path, value, "expected a string")
        if choices is not None and value not in choices:
            raise self.fail(path, value, f"allowed values are {', '.join(choices)}")
        return value

    def choice(self, value: object, path: str, choices: Sequence[_Choice]) -> _Choice:
        """One of ``choices`` (typed as the Literal they belong to)."""
        text = self.string(value, path, choices)
        return next(c for c in choices if c == text)

    def boolean(self, value: object, path: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(path, value, "expected true or false")
        return value

    def vector(self, value: object, path: str, length: int) -> tuple[float, ...]:
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise self.fail(path, value, f"expected a list of {length} numbers")
        return tuple(self.number(v, f"{path}[{k}]") for k, v in enumerate(value))

    def pose(self, value: object, path: str) -> tuple[float, float, float]:
        x, y, theta = self.vector(value, path, 3)
        return (x, y, theta)
