"""What one displaced obstacle must avoid, and the exact shapely check of a pose.

The scene holds the robot's swept pieces (fine, and lazily merged into coarse
ones), every obstacle at its current pose, which obstacles still wait their
turn (those are not in the way: they move later and then avoid this one), and
which were removed (gone, so never in the way).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry.base import BaseGeometry

from cdviz.cancel import Cancel
from cdviz.displace.separation import Convex, polygon_convex
from cdviz.displace.swept import MERGE_SLACK, footprint_at, merge_pieces
from cdviz.errors import CancelledError
from cdviz.world import Obstacle, Pose, World

MARGIN = 1e-3
"""Clearance left between a displaced obstacle and anything it must avoid [m]."""


@dataclass
class Scene:
    """Everything an obstacle must avoid, with spatial indexes."""

    world: World
    pieces: list[BaseGeometry]
    piece_tree: shapely.STRtree
    piece_convex: dict[int, Convex]
    poses: np.ndarray  # (N, 3) robot poses, for the away-from-path direction
    current: dict[str, Pose]  # obstacle id -> current pose
    pending: set[str]  # obstacles that still move later: not in the way yet
    bounds_box: BaseGeometry
    footprints: list[ShapelyPolygon] = field(default_factory=list)  # current, per obstacle
    index: dict[str, int] = field(default_factory=dict)  # obstacle id -> world index
    _tree: shapely.STRtree | None = None
    steps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    shared: dict[str, Any] = field(default_factory=dict)  # lazy results kept across attempts
    cancel: Cancel | None = None
    gone: frozenset[str] = frozenset()  # removed obstacles: never in the way

    def check_cancel(self) -> None:
        """Raise :class:`cdviz.errors.CancelledError` if the stage was cancelled.

        Called inside every loop of a placement (each SLSQP evaluation, each start,
        each search window), so a cancel lands within milliseconds, not after the
        obstacle.
        """
        if self.cancel is not None and self.cancel.cancelled:
            raise CancelledError("displacement stage cancelled")

    def coarse(self) -> tuple[list[BaseGeometry], shapely.STRtree, list[np.ndarray]]:
        """Merged pieces (``MERGE_SLACK``), their tree and vertices (computed once)."""
        if "coarse" not in self.shared:
            merged, _ = merge_pieces(self.pieces, self.steps, MERGE_SLACK, self.check_cancel)
            # Each hull's ring without its closing point, all read at once (the users
            # take hulls of these points or re-orient them: order does not matter).
            coords, owner = shapely.get_coordinates(merged, return_index=True)
            ends = np.searchsorted(owner, np.arange(1, len(merged) + 1))
            rings = np.split(coords, ends[:-1])
            self.shared["coarse"] = (merged, shapely.STRtree(merged), [r[:-1] for r in rings])
        return self.shared["coarse"]

    def sweep_union(self) -> BaseGeometry:
        """The union of the fine pieces: the swept area (computed once)."""
        if "union" not in self.shared:
            self.shared["union"] = shapely.union_all(self.pieces)
        return self.shared["union"]

    def __post_init__(self) -> None:
        self.footprints = [footprint_at(o.shape, self.current[o.id]) for o in self.world.obstacles]
        self.index = {o.id: k for k, o in enumerate(self.world.obstacles)}

    def convex_piece(self, j: int) -> Convex:
        if j not in self.piece_convex:
            self.piece_convex[j] = polygon_convex(self.pieces[j])
        return self.piece_convex[j]

    def move(self, obstacle_id: str, pose: Pose) -> None:
        k = self.index[obstacle_id]
        self.current[obstacle_id] = pose
        self.footprints[k] = footprint_at(self.world.obstacles[k].shape, pose)
        self._tree = None

    def blockers_near(self, geometry: BaseGeometry, distance: float, exclude: str) -> list[int]:
        """Indexes (into world.obstacles) of obstacles in the way, within ``distance``.

        In the way: every obstacle but ``exclude``, the pending ones and the removed ones.
        """
        if not self.footprints:
            return []
        if self._tree is None:
            self._tree = shapely.STRtree(self.footprints)
        hits = self._tree.query(geometry, predicate="dwithin", distance=distance)
        obstacles = self.world.obstacles
        return sorted(
            int(k)
            for k in hits
            if obstacles[k].id != exclude
            and obstacles[k].id not in self.pending
            and obstacles[k].id not in self.gone
        )


def violations(scene: Scene, obstacle: Obstacle, pose: Pose) -> tuple[list[int], list[str], bool]:
    """Exact shapely check at a pose: violated piece indexes, blocking ids, out of bounds."""
    poly = footprint_at(obstacle.shape, pose)
    tol = MARGIN / 4
    near = scene.piece_tree.query(poly, predicate="dwithin", distance=tol)
    bad_pieces = [int(j) for j in near if scene.pieces[j].distance(poly) < tol]
    bad_ids = [
        scene.world.obstacles[k].id
        for k in scene.blockers_near(poly, tol, obstacle.id)
        if scene.footprints[k].distance(poly) < tol
    ]
    xmin, ymin, xmax, ymax = scene.world.bounds
    bx0, by0, bx1, by1 = poly.bounds
    outside = bx0 < xmin - 1e-9 or by0 < ymin - 1e-9 or bx1 > xmax + 1e-9 or by1 > ymax + 1e-9
    return bad_pieces, bad_ids, outside
