"""Route checks with exact shapely geometry: is a world surely blocked, surely open?

Sound in each direction (see :func:`surely_blocked`, :func:`surely_open`); the
generator redraws a layout until its family's claim holds, and the tests check
the claim again independently.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import shapely
from shapely.geometry import Point

from cdviz.geometry import footprint, min_enclosing_circle, transform_points
from cdviz.world import (
    Circle,
    Obstacle,
    Shape,
    World,
)

SLACK = 0.01
"""Margin of the route checks that covers shapely's polygonal buffers [m]."""


def inscribed_disk(shape: Shape) -> tuple[np.ndarray, float]:
    """A disk inside a footprint: body-frame centre (2,) and radius [m]."""
    if isinstance(shape, Circle):
        return np.zeros(2), shape.radius
    line = shapely.maximum_inscribed_circle(shape.body_polygon(), 1e-4)
    return np.asarray(line.coords[0]), float(line.length)


def enclosing_disk(shape: Shape) -> tuple[np.ndarray, float]:
    """A disk that holds a footprint at every heading: body-frame centre (2,), radius [m]."""
    if isinstance(shape, Circle):
        return np.zeros(2), shape.radius
    return min_enclosing_circle(np.asarray(shape.body_polygon().exterior.coords[:-1]))


def _free(world: World, obstacles: Iterable[Obstacle], radius: float) -> shapely.Geometry:
    """Where a disk centre of ``radius`` is clear of the bounds and the obstacles."""
    inside = shapely.box(*world.bounds).buffer(-radius, join_style="mitre")
    grown = [footprint(o.shape, o.pose).buffer(radius, quad_segs=16) for o in obstacles]
    return inside.difference(shapely.union_all(grown)) if grown else inside


def _connected(free: shapely.Geometry, a: np.ndarray, b: np.ndarray) -> bool:
    for part in shapely.get_parts(free):
        if part.covers(Point(a)):
            return bool(part.covers(Point(b)))
    return False


def _ends(world: World, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return (
        transform_points(centre, world.robot.start)[0],
        transform_points(centre, world.robot.goal)[0],
    )


def surely_blocked(world: World, obstacles: Iterable[Obstacle] | None = None) -> bool:
    """True only if no collision-free route from start to goal exists among ``obstacles``.

    The robot contains its inscribed disk. The obstacles grown by that radius less
    ``SLACK`` (shapely's buffer lies inside the exact grown shape, so free space is
    over-estimated) and the eroded bounds leave the disk centre's start and goal
    in different parts: even the disk cannot pass.
    """
    centre, r = inscribed_disk(world.robot.shape)
    obstacles = world.obstacles if obstacles is None else obstacles
    return not _connected(_free(world, obstacles, r - SLACK), *_ends(world, centre))


def surely_open(world: World, obstacles: Iterable[Obstacle] | None = None) -> bool:
    """True only if a collision-free route from start to goal exists among ``obstacles``.

    A disk of the robot's enclosing radius plus ``SLACK`` (covering the buffer's
    chords) holds the robot at every heading; if its centre can move from start to
    goal clear of the grown obstacles and inside the eroded bounds, so can the robot.
    """
    centre, r = enclosing_disk(world.robot.shape)
    obstacles = world.obstacles if obstacles is None else obstacles
    return _connected(_free(world, obstacles, r + SLACK), *_ends(world, centre))


def check_generated(world: World, blocked: bool) -> str | None:
    """Why a generated world breaks its family's promise, or None when it keeps it."""
    box = shapely.box(*world.bounds)
    placed = [footprint(o.shape, o.pose) for o in world.obstacles]
    robot_at = [footprint(world.robot.shape, p) for p in (world.robot.start, world.robot.goal)]
    for o, poly in zip(world.obstacles, placed, strict=True):
        if not box.contains(poly):
            return f"obstacle {o.id!r} leaves the bounds"
        if any(poly.intersects(r) for r in robot_at):
            return f"obstacle {o.id!r} overlaps the robot at start or goal"
    tree = shapely.STRtree(placed)
    for i, j in zip(*tree.query(placed, predicate="intersects"), strict=True):
        if i < j:
            return f"obstacles {world.obstacles[i].id!r} and {world.obstacles[j].id!r} overlap"
    if blocked:
        if not surely_blocked(world):
            return "a collision-free route may exist, the family promises none"
        if not surely_open(world, world.fixed):
            return "no route among the fixed obstacles is certain, so moving may not suffice"
    elif not surely_open(world):
        return "no collision-free route is certain, the family promises one"
    return None


__all__ = [
    "SLACK",
    "check_generated",
    "enclosing_disk",
    "inscribed_disk",
    "surely_blocked",
    "surely_open",
]
