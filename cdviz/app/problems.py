"""Refusal messages a user can act on: obstacles named by id, several problems at once.

The world parser names fields by list position (``obstacles[18].weight``), which
means nothing on screen; the editor shows ``c3-n1.weight``. An upload with
several broken obstacles lists up to :data:`MAX_PROBLEMS` of them in one message
instead of only the first.
"""

from __future__ import annotations

import copy
import json
import re
from collections.abc import Sequence

from cdviz.errors import WorldError
from cdviz.world import World, loads_world, parse_world

MAX_PROBLEMS = 4
"""Most problems named in one import refusal."""

_FIELD = re.compile(r"obstacles\[(\d+)\](\.)?")
_POSITION_NOTE = re.compile(r" \(obstacles\[\d+\]\)")


def name_obstacles(text: str, ids: Sequence[str | None]) -> str:
    """Replace ``obstacles[k]`` in a message with the id of obstacle ``k`` where known.

    ``obstacles[3].weight`` becomes ``c3-n1.weight``; a position noted after an id
    (``'wall' (obstacles[3])``) is dropped; unknown positions stay as they are.
    """
    text = _POSITION_NOTE.sub("", text)

    def named(match: re.Match[str]) -> str:
        k = int(match.group(1))
        if 0 <= k < len(ids) and ids[k]:
            return f"{ids[k]}{match.group(2) or ''}"
        return match.group(0)

    return _FIELD.sub(named, text)


def edit_refusal(error: WorldError, world: World) -> str:
    """The message of an edit refused by validation, obstacles named by id."""
    return name_obstacles(str(error), [o.id for o in world.obstacles])


def _ids_of(data: object) -> list[str | None]:
    obstacles = data.get("obstacles") if isinstance(data, dict) else None
    if not isinstance(obstacles, list):
        return []
    return [
        o["id"] if isinstance(o, dict) and isinstance(o.get("id"), str) else None for o in obstacles
    ]


def _obstacle_index(error: WorldError) -> int | None:
    match = re.match(r"obstacles\[(\d+)\]", error.field or "")
    return int(match.group(1)) if match else None


def read_world(content: bytes, source: str, limit: int = MAX_PROBLEMS) -> World | list[str]:
    """The world in an upload, or the problems that refuse it (at most ``limit``).

    After a problem in one obstacle, that obstacle is set aside and the rest is
    checked again, so several broken obstacles are named at once; a problem
    elsewhere (bounds, robot, format) ends the list.
    """
    first: WorldError
    try:
        return loads_world(content, source)
    except WorldError as caught:
        first = caught
    try:
        data = json.loads(content)
    except (ValueError, RecursionError):
        return [str(first)]
    ids = _ids_of(data)
    problems = [name_obstacles(str(first), ids)]
    positions = list(range(len(ids)))  # current index -> index in the upload
    error: WorldError = first
    data = copy.deepcopy(data)
    while len(problems) < limit:
        k = _obstacle_index(error)
        if k is None or k >= len(positions):
            break
        del data["obstacles"][k]
        del positions[k]
        try:
            parse_world(data, source)
            break
        except WorldError as later:
            error = later
        except (RecursionError, ValueError, TypeError):
            break
        shown = _FIELD.sub(
            lambda m: (
                f"obstacles[{positions[int(m.group(1))]}]{m.group(2) or ''}"
                if int(m.group(1)) < len(positions)
                else m.group(0)
            ),
            str(error),
        )
        problems.append(name_obstacles(shown, ids))
    return problems


__all__ = ["MAX_PROBLEMS", "edit_refusal", "name_obstacles", "read_world"]
