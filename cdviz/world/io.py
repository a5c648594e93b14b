"""Worlds in and out: JSON text and files, the shipped worlds, the JSON Schema.

Reading is bounded (size cap) and every failure is a
:class:`cdviz.errors.WorldError` naming the file and the field.
"""

from __future__ import annotations

import dataclasses
import json
from importlib import resources
from pathlib import Path
from typing import Any

from cdviz.errors import WorldError
from cdviz.world.jsontext import decode_json
from cdviz.world.parse import parse_world
from cdviz.world.rules import FORMAT, MAX_FILE_BYTES, VERSION
from cdviz.world.types import Box, Circle, Shape, World


def validate_world(world: World, source: str = "<world>") -> World:
    """Every rule of the file format applied to an in-memory world (say, one built in an editor).

    :func:`check_world` checks only the geometric rules; this also checks what
    the dataclasses do not enforce (radius > 0, known models, unique ids, caps, ...)
    by writing the world as v1 data and parsing it back.

    Returns:
        The parsed world, equal to ``world`` when it is valid.

    Raises:
        WorldError: naming the field path, as for a file.
    """
    try:
        data = world_to_dict(world)
    except (AttributeError, TypeError, ValueError) as error:  # a dataclass holding junk
        raise WorldError(source, "<world>", type(error).__name__, str(error)) from error
    return parse_world(data, source)


def world_to_dict(world: World) -> dict[str, Any]:
    """The world as v1 JSON data (the inverse of :func:`parse_world`)."""

    def shape_dict(shape: Shape) -> dict[str, Any]:
        if isinstance(shape, Circle):
            return {"type": "circle", "radius": shape.radius}
        if isinstance(shape, Box):
            return {"type": "box", "size": list(shape.size)}
        return {"type": "polygon", "vertices": [list(v) for v in shape.vertices]}

    robot: dict[str, Any] = {
        "shape": shape_dict(world.robot.shape),
        "model": world.robot.model,
        "start": list(world.robot.start),
        "goal": list(world.robot.goal),
    }
    if world.robot.limits:
        robot["limits"] = dict(world.robot.limits)
    return {
        "format": FORMAT,
        "version": VERSION,
        "name": world.name,
        "description": world.description,
        "bounds": list(world.bounds),
        "robot": robot,
        "obstacles": [
            {
                "id": o.id,
                "shape": shape_dict(o.shape),
                "pose": list(o.pose),
                "movable": o.movable,
                "motion": o.motion,
                "weight": o.weight,
                "max_displacement": o.max_displacement,
            }
            for o in world.obstacles
        ],
        "planner": dataclasses.asdict(world.planner),
    }


def loads_world(text: str | bytes, source: str = "<world>") -> World:
    """Parse a world from JSON text, with the size cap and JSON errors reported as WorldError.

    Bytes must be UTF-8; nesting is bounded; ``NaN``, ``Infinity`` and integers
    too long to convert reach validation, which refuses them at their field path
    (see :mod:`cdviz.world.jsontext`).
    """
    size = len(text.encode("utf-8", "surrogatepass")) if isinstance(text, str) else len(text)
    if size > MAX_FILE_BYTES:
        raise WorldError(
            source, "<file>", f"{size} bytes", f"world files are capped at {MAX_FILE_BYTES} bytes"
        )
    return parse_world(decode_json(text, source), source)


def dumps_world(world: World) -> str:
    """The world as indented v1 JSON text."""
    return json.dumps(world_to_dict(world), indent=2) + "\n"


def world_path(name_or_path: str | Path) -> Path:
    """Resolve a world argument: an existing path, or the name of a shipped world.

    Raises:
        WorldError: when neither a file nor a shipped world has that name.
    """
    path = Path(name_or_path)
    if path.is_file():
        return path
    stem = path.name.removesuffix(".json")
    shipped = _worlds_dir() / f"{stem}.json"
    if path.suffix != ".json" and "/" not in str(name_or_path) and shipped.is_file():
        return shipped
    raise WorldError(
        str(name_or_path),
        "<file>",
        str(name_or_path),
        f"no such file, and no shipped world of that name (shipped: {', '.join(shipped_worlds())})",
    )


def shipped_worlds() -> list[str]:
    """Names of the worlds that ship with cdviz."""
    return sorted(p.stem for p in _worlds_dir().glob("*.json"))


def world_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of world format v1, shipped as package data.

    The schema states the structure (fields, types, enums, caps); the geometric
    rules (simple polygons, start and goal free of fixed obstacles) are only
    checked by :func:`parse_world`.
    """
    text = resources.files("cdviz.schema").joinpath("world.schema.json").read_text("utf-8")
    schema: dict[str, Any] = json.loads(text)
    return schema


def _worlds_dir() -> Path:
    """Where the shipped worlds are: installed beside the package, else the checkout's worlds/.

    A wheel installs worlds/ as ``cdviz/worlds`` (see pyproject); an editable
    install leaves them at the top of the checkout.
    """
    package = Path(__file__).resolve().parent.parent
    installed = package / "worlds"
    return installed if installed.is_dir() else package.parent / "worlds"


def load_world(name_or_path: str | Path) -> World:
    """Load and validate a world from a file path or a shipped world's name.

    Raises:
        WorldError: the file is missing, unreadable, too large or not a valid world.
    """
    path = world_path(name_or_path)
    source = str(name_or_path)
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise WorldError(
                source,
                "<file>",
                f"{size} bytes",
                f"world files are capped at {MAX_FILE_BYTES} bytes",
            )
        with path.open("rb") as file:  # at most one byte past the cap: a file may grow
            text = file.read(MAX_FILE_BYTES + 1)
    except OSError as error:
        raise WorldError(
            source, "<file>", error.strerror or str(error), "expected a readable file"
        ) from error
    return loads_world(text, source)


def save_world(world: World, path: str | Path) -> None:
    """Write the world as v1 JSON (UTF-8, whatever the locale)."""
    Path(path).write_text(dumps_world(world), encoding="utf-8")
