"""The robot's swept path as convex pieces, and obstacle footprints, fast and cached.

The dense robot poses (N, 3) are swept between consecutive poses into convex
pieces: the construction of :func:`cdviz.geometry.swept_footprint`, kept as
separate convex polygons that contain its result. Runs of consecutive pieces can
be merged into coarser hulls (still containing) for cheaper queries.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import lru_cache

import numpy as np
import shapely
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry.base import BaseGeometry

from cdviz.displace.parts import merged_parts
from cdviz.geometry import (
    body_vertices,
    place_points,
    split_moves,
    transform_points,
    turn_growth,
    turn_pieces_angle,
)
from cdviz.tolerances import SWEPT_MAX_ANGLE
from cdviz.world import Pose, Shape

MAX_ANGLE = SWEPT_MAX_ANGLE
"""Largest turn of one swept piece [rad] (as :func:`cdviz.geometry.swept_footprint`)."""
MERGE_SLACK = 1e-4
"""Largest area merging a run of consecutive swept pieces may add beyond their union [m^2].

The coarse pieces find the best translation of polygons and the turns that start
rotate-only ones; the fine (unmerged) pieces carry the NLP, the circles (through
their union) and every exact check, so the slack never reaches a result except
through the start of an NLP. On a straight stretch merging adds nothing; on a
curve a run of pieces becomes one hull with a thin sliver on the inside of the
bend (conservative)."""

_OCTAGON = np.array([(math.cos(a), math.sin(a)) for a in np.arange(8) * math.pi / 4]) / math.cos(
    math.pi / 8
)  # circumscribes the unit disk


def swept_pieces(
    shape: Shape, poses: np.ndarray, max_angle: float = MAX_ANGLE, slack: float = 0.0
) -> list[BaseGeometry]:
    """Convex pieces whose union is the area the shape sweeps along the poses (N, 3).

    The same construction as :func:`cdviz.geometry.swept_footprint`, kept as
    separate convex polygons: per convex part of the shape and per motion piece
    turning at most ``max_angle``, the hull of the part at both ends grown by
    the arc's sagitta. One pose gives the footprint's convex parts. With
    ``slack`` > 0, runs of consecutive pieces (of one part) are merged into their
    hull while that adds at most ``slack`` [m^2] of area (fewer, coarser, still
    containing).
    """
    pieces, steps = sweep(shape, poses, max_angle)
    return merge_pieces(pieces, steps, slack)[0] if slack > 0 else pieces


@lru_cache(maxsize=1024)
def body_of(shape: Shape) -> np.ndarray:
    """geometry.body_vertices, cached (read-only) (V, 2)."""
    v = body_vertices(shape)
    v.flags.writeable = False
    return v


def footprint_at(shape: Shape, pose: Pose | Sequence[float]) -> ShapelyPolygon:
    """geometry.footprint with the body vertices cached."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    v = body_of(shape)
    x = c * v[:, 0] - s * v[:, 1] + pose[0]
    y = s * v[:, 0] + c * v[:, 1] + pose[1]
    return shapely.polygons(np.column_stack([x, y]))


def sweep(
    shape: Shape,
    poses: np.ndarray,
    max_angle: float = MAX_ANGLE,
    chord_slack: np.ndarray | float = 0.0,
) -> tuple[list[BaseGeometry], np.ndarray]:
    """Swept convex pieces, part by part along the path, and the dense step of each.

    ``chord_slack``: per dense interval (N - 1,) or one for all, how far the real path
    strays from the chord between its poses [m] (``RobotModel.chord_deviation``); the
    pieces grow by it, as :func:`cdviz.geometry.swept_footprint` does, so stage 2 clears
    the area the exact check checks.
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    parts = merged_parts(shape)
    if len(poses) == 1:
        return [ShapelyPolygon(transform_points(p, poses[0])) for p in parts], np.zeros(
            len(parts), dtype=int
        )
    # Split each step into sub-steps turning at most max_angle (as swept_footprint does).
    step_of, p0, p1, sub_angle = split_moves(
        poses[:-1], poses[1:], turn_pieces_angle(shape, max_angle)
    )
    stray = np.broadcast_to(np.asarray(chord_slack, dtype=float), (len(poses) - 1,))[step_of]
    pieces: list[BaseGeometry] = []
    steps: list[np.ndarray] = []
    for part in parts:
        # geometry.swept_footprint's bound on the stray from the chord,
        # circumscribed the same way, so these pieces contain its result.
        grow = (turn_growth(shape, part, sub_angle) + np.maximum(stray, 0.0)) / math.cos(
            math.pi / 8
        )
        ends = np.concatenate([place_points(part, p0), place_points(part, p1)], axis=1)
        # Each end point grown by an octagon circumscribing the sagitta disk: the hull
        # contains the rounded buffer and keeps few vertices.
        grown = ends[:, :, None, :] + grow[:, None, None, None] * _OCTAGON[None, None]
        # The hull of a (self-intersecting) ring of the points: the same hull as of a
        # multipoint, three times faster to build.
        hulls = shapely.convex_hull(shapely.polygons(grown.reshape(len(p0), -1, 2)))
        pieces.extend(hulls)
        steps.append(step_of)
    return pieces, np.concatenate(steps)


def merge_pieces(
    pieces: list[BaseGeometry],
    steps: np.ndarray,
    slack: float,
    check_cancel: Callable[[], None] | None = None,
) -> tuple[list[BaseGeometry], np.ndarray]:
    """Merge runs of consecutive convex pieces whose union is (nearly) convex.

    A straight stretch of the path sweeps pieces whose union is one convex
    polygon; keeping the hull instead of dozens of pieces makes every later
    query cheaper. Neighbours are merged pairwise in vectorised rounds; a merged
    piece may carry at most ``slack`` [m^2] of area beyond the union of the
    pieces it replaces, so the result still contains every piece (conservative).
    Returns the merged pieces and the first dense step of each. ``check_cancel`` is
    called before each round (it raises to stop).
    """
    geoms = np.asarray(pieces, dtype=object)
    first = np.asarray(steps, dtype=int)
    added = np.zeros(len(geoms))
    idle = 0
    for round_ in range(64):
        if len(geoms) < 2 or idle >= 2:
            break
        if check_cancel is not None:
            check_cancel()
        i = np.arange(round_ % 2, len(geoms) - 1, 2)
        a, b = geoms[i], geoms[i + 1]
        # The hull of the pair as one multipolygon: the same hull as of their union,
        # without the overlay (four times faster).
        pair = np.empty(2 * len(i), dtype=object)
        pair[0::2], pair[1::2] = a, b
        hull = shapely.convex_hull(
            shapely.multipolygons(pair, indices=np.repeat(np.arange(len(i)), 2))
        )
        union_area = shapely.area(a) + shapely.area(b) - shapely.area(shapely.intersection(a, b))
        excess = np.maximum(0.0, shapely.area(hull) - union_area)
        ok = added[i] + added[i + 1] + excess <= slack
        if not np.any(ok):
            idle += 1
            continue
        idle = 0
        keep = np.ones(len(geoms), dtype=bool)
        keep[i[ok] + 1] = False
        geoms[i[ok]] = hull[ok]
        added[i[ok]] += added[i[ok] + 1] + excess[ok]
        geoms, added, first = geoms[keep], added[keep], first[keep]
    return list(geoms), first
