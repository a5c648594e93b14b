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
import numbers
import sys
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
TINY = sys.float_info.min
"""Subnormal numbers (smaller magnitude than the smallest normal float, 2.2e-308) are read
as 0: such noise makes GEOS raise topology errors in polygon operations."""
MAX_COORDINATE = 1.0e4
"""Largest absolute coordinate accepted [m]."""
MIN_POLYGON_AREA = 1.0e-9
"""Smallest area a polygon shape may have [m^2]."""
MIN_SHAPE_SIZE = 1.0e-3
"""Smallest radius, box side and polygon width [m] (1 mm).

Below it the geometry degenerates: a 1e-300 m box divides by zero in the planner,
and nothing that small is worth planning around.
"""
MAX_JSON_DEPTH = 32
"""Deepest nesting of JSON arrays and objects a world file may have (v1 needs 6)."""

MIN_LIMIT = 1.0e-3
"""Smallest robot limit [m/s or rad/s; m or rad per step for ``dct``].

A speed limit of 1e-160 leaves the solver creeping for hours; 1 mm/s (or
1 mrad/s) is far below any real robot and still solvable.
"""
MAX_LIMIT = MAX_COORDINATE
"""Largest robot limit, the coordinate cap [m/s or rad/s; m or rad per step for ``dct``]."""
HORIZON_RANGE = (2, 200)
"""Allowed MPC horizon L [steps]: at least one step ahead, at most what solves in seconds."""
DT_RANGE = (1.0e-3, 10.0)
"""Allowed MPC step dt [s]."""
MAX_WEIGHT = 1.0e4
"""Largest planner weight (M_x, M_i, M_u, M_g) and obstacle weight; weights are finite."""

_Choice = TypeVar("_Choice", bound=str)


class HugeInteger:
    """An integer literal too long for Python to convert (past its 4300-digit limit).

    The JSON decoder returns this in its place so that validation refuses it at
    the field that holds it, as it does any number past a cap.
    """

    def __init__(self, digits: int) -> None:
        self.digits = digits

    def __repr__(self) -> str:
        return f"<integer of {self.digits} digits>"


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
        if isinstance(value, HugeInteger):
            raise self.fail(path, value, f"expected |value| <= {limit:g}")
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self.fail(path, value, "expected a number")
        try:
            number = float(value)
        except OverflowError:  # an integer too large for a float
            raise self.fail(path, value, f"expected |value| <= {limit:g}") from None
        if not math.isfinite(number):
            raise self.fail(path, value, "expected a finite number (no NaN or infinity)")
        if abs(number) > limit:
            raise self.fail(path, value, f"expected |value| <= {limit:g}")
        if abs(number) < TINY:
            # Subnormal noise (a CAD export's 2e-313) makes GEOS raise topology errors
            # deep in a solve; it is zero for every purpose here.
            number = 0.0
        if positive and number <= 0:
            raise self.fail(path, value, "expected a number > 0")
        if non_negative and number < 0:
            raise self.fail(path, value, "expected a number >= 0")
        return number

    def in_range(
        self, value: object, path: str, low: float, high: float, unit: str = "", why: str = ""
    ) -> float:
        """A finite number in [low, high]; the message states the range, its unit and why."""
        span = f"in [{low:g}, {high:g}]{unit}" + (f" ({why})" if why else "")
        if isinstance(value, HugeInteger):
            raise self.fail(path, value, f"expected a number {span}")
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self.fail(path, value, "expected a number")
        try:
            number = float(value)
        except OverflowError:  # an integer too large for a float
            raise self.fail(path, value, f"expected a number {span}") from None
        if not math.isfinite(number):
            raise self.fail(path, value, f"expected a finite number {span} (no NaN or infinity)")
        if not low <= number <= high:
            raise self.fail(path, value, f"expected a number {span}")
        return number

    def integer(self, value: object, path: str, low: int, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise self.fail(path, value, f"expected an integer in [{low}, {high}]")
        value = int(value)  # numpy integers too
        if not low <= value <= high:
            raise self.fail(path, value, f"expected an integer in [{low}, {high}]")
        return value

    def string(self, value: object, path: str, choices: Sequence[str] | None = None) -> str:
        if not isinstance(value, str):
            raise self.fail(path, value, "expected a string")
        if not _is_unicode(value):
            # JSON's "\ud800" escape decodes to a lone surrogate, which no output
            # can encode: printing the name later would crash (after a solve).
            raise self.fail(
                path, value, "expected valid Unicode text (a lone surrogate such as \\ud800 is not)"
            )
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


def _is_unicode(text: str) -> bool:
    """Whether the text is valid Unicode (encodable as UTF-8, so no lone surrogates)."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True
