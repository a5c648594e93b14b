"""Worlds: the frozen types, the JSON format v1, validation, load and save.

A world holds the bounds, the robot (shape, model, start, goal), the obstacles
and optional planner settings. Metres and radians everywhere. A pose
``(x, y, theta)`` places a shape's body frame in the world:
``world point = R(theta) @ p + (x, y)``.

The package is split by job: :mod:`~cdviz.world.types` (the dataclasses and
the Literal option types), :mod:`~cdviz.world.rules` (format name, caps and
floors, the field reader), :mod:`~cdviz.world.jsontext` (strict UTF-8, bounded
JSON), :mod:`~cdviz.world.parse` (JSON data to a checked World) and
:mod:`~cdviz.world.io` (text, files, shipped worlds, schema). This module is the
public face: ``from cdviz.world import X`` for every public name.

Every malformed input raises :class:`cdviz.errors.WorldError` naming the
source, the field path, the value found and what is allowed. The package
imports nothing of cdviz but the errors and the tolerances.
"""

from __future__ import annotations

from cdviz.world.io import (
    dumps_world,
    load_world,
    loads_world,
    save_world,
    shipped_worlds,
    validate_world,
    world_path,
    world_schema,
    world_to_dict,
)
from cdviz.world.jsontext import MAX_INTEGER_DIGITS
from cdviz.world.parse import (
    check_settings,
    check_world,
    parse_world,
)
from cdviz.world.rules import (
    DT_RANGE,
    FORMAT,
    HORIZON_RANGE,
    MAX_COORDINATE,
    MAX_FILE_BYTES,
    MAX_JSON_DEPTH,
    MAX_LIMIT,
    MAX_OBSTACLES,
    MAX_POLYGON_VERTICES,
    MAX_WEIGHT,
    MIN_LIMIT,
    MIN_POLYGON_AREA,
    MIN_SHAPE_SIZE,
    VERSION,
)
from cdviz.world.types import (
    LIMIT_NAMES,
    MODELS,
    MOTIONS,
    OBJECTIVES,
    SETTINGS_SOURCE,
    SHAPE_TYPES,
    Box,
    Circle,
    Model,
    Motion,
    Objective,
    Obstacle,
    PlannerSettings,
    Polygon,
    Pose,
    Robot,
    Shape,
    World,
)

__all__ = [
    "DT_RANGE",
    "FORMAT",
    "HORIZON_RANGE",
    "LIMIT_NAMES",
    "MAX_COORDINATE",
    "MAX_FILE_BYTES",
    "MAX_INTEGER_DIGITS",
    "MAX_JSON_DEPTH",
    "MAX_LIMIT",
    "MAX_OBSTACLES",
    "MAX_POLYGON_VERTICES",
    "MAX_WEIGHT",
    "MIN_LIMIT",
    "MIN_POLYGON_AREA",
    "MIN_SHAPE_SIZE",
    "MODELS",
    "MOTIONS",
    "OBJECTIVES",
    "SETTINGS_SOURCE",
    "SHAPE_TYPES",
    "VERSION",
    "Box",
    "Circle",
    "Model",
    "Motion",
    "Objective",
    "Obstacle",
    "PlannerSettings",
    "Polygon",
    "Pose",
    "Robot",
    "Shape",
    "World",
    "check_settings",
    "check_world",
    "dumps_world",
    "load_world",
    "loads_world",
    "parse_world",
    "save_world",
    "shipped_worlds",
    "validate_world",
    "world_path",
    "world_schema",
    "world_to_dict",
]
