"""Configuration-space geometry: where the robot's footprint overlaps an item.

A point ``(x, y)`` at heading theta overlaps an obstacle iff it lies inside the
Minkowski sum of the obstacle's convex parts and the robot's reflected convex
parts at theta. Turns in place use hulls of the parts at the ends of short pieces
grown by the arc's sagitta plus the sagitta of
:func:`cdviz.geometry.swept_footprint`'s own pieces (conservative).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from shapely.geometry.base import BaseGeometry

from cdviz.displace.parts import EXACT_MERGE_PARTS, merged_parts
from cdviz.errors import CdvizError
from cdviz.geometry import convex_parts, footprint, transform_points
from cdviz.grid.lattice import Grid
from cdviz.tolerances import CIRCLE_SEGMENTS, SWEPT_MAX_ANGLE
from cdviz.world import Circle, Obstacle, Shape, World

TURN_SAGITTA = 0.005
"""Turns in place are split into pieces whose arc sagitta is at most this [m]."""
TOUCH = 1e-9
"""Contact closer than this [m] is touching, not overlap (it has no area)."""
STAGE2_CIRCLE_SIDES = 32
"""Sides of the polygon the displacement stage sweeps for a disk robot."""


def circumscribed_radius(shape: Circle) -> float:
    """Radius of a disk holding the shape's 64-gon at any rotation [m]."""
    return shape.radius / math.cos(math.pi / CIRCLE_SEGMENTS) * (1 + 1e-9)


def hull_ccw(points: np.ndarray) -> np.ndarray:
    """Convex hull vertices (m, 2), counter-clockwise; m >= 3 or a single point.

    Andrew's monotone chain in plain Python: the hulls here have a few dozen points
    (a robot part plus an obstacle part), where qhull's set-up cost a quarter of the
    rasters' time."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    ordered = pts[np.lexsort((pts[:, 1], pts[:, 0]))].tolist()
    unique = [ordered[0]]
    for p in ordered[1:]:
        if p != unique[-1]:
            unique.append(p)
    if len(unique) == 1:
        return np.array(unique)

    def chain(seq: list[list[float]]) -> list[list[float]]:
        out: list[list[float]] = []
        for p in seq:
            # Pop while the last two and p do not turn left (collinear points go too).
            while (
                len(out) >= 2
                and (
                    (out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                    - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])
                )
                <= 0.0
            ):
                out.pop()
            out.append(p)
        return out

    hull = chain(unique)[:-1] + chain(unique[::-1])[:-1]
    if len(hull) < 3:
        raise CdvizError("a c-space piece is flat: its points are collinear")
    return np.array(hull)


@dataclass(frozen=True)
class Piece:
    """A convex polygon (or a point) grown by a disk: {p : dist(p, hull) < rho}."""

    verts: np.ndarray  # (m, 2) counter-clockwise, world frame; m == 1 is a point
    rho: float  # [m]; 0 means the open polygon itself


class Pieces:
    """Pieces stacked for vectorised tests (vertices padded to one count)."""

    def __init__(self, pieces: Sequence[Piece], grow: float = 0.0):
        m = max(len(p.verts) for p in pieces)
        P = len(pieces)
        self.V = np.zeros((P, m, 2))
        self.valid = np.zeros((P, m), dtype=bool)
        for n, p in enumerate(pieces):
            k = len(p.verts)
            self.V[n, :k] = p.verts
            self.V[n, k:] = p.verts[-1]
            self.valid[n, :k] = True
        # Edge from each valid vertex to the next valid one (wrapping per piece).
        nxt = np.zeros((P, m, 2))
        for n, p in enumerate(pieces):
            k = len(p.verts)
            nxt[n, :k] = np.roll(p.verts, -1, axis=0)
            nxt[n, k:] = p.verts[-1]
        self.E = nxt - self.V  # (P, m, 2)
        self.L2 = np.maximum(np.sum(self.E**2, axis=2), 1e-300)  # (P, m)
        self.len = np.sqrt(self.L2)  # (P, m)
        self.rho = np.array([p.rho for p in pieces]) + grow  # (P,)
        # Pieces with no rounding (a polygon robot against a polygon obstacle) need no
        # distances: inside is the edge test alone, about half the work.
        self.rounded = bool(np.any(self.rho > TOUCH))
        self.polygon = np.array([len(p.verts) >= 3 for p in pieces])  # (P,)
        lo = self.V.min(axis=1) - self.rho[:, None]
        hi = self.V.max(axis=1) + self.rho[:, None]
        self.bounds = (
            float(lo[:, 0].min()),
            float(lo[:, 1].min()),
            float(hi[:, 0].max()),
            float(hi[:, 1].max()),
        )

    def _inside(self, rel: np.ndarray) -> np.ndarray:
        """Inside flags (n, P) of points given relative to the vertices (n, P, m, 2)."""
        ex, ey = self.E[..., 0], self.E[..., 1]
        cross = ex * rel[..., 1] - ey * rel[..., 0]  # (n, P, m)
        # Contact within TOUCH does not count: float noise must not decide touching.
        return np.all((cross > TOUCH * self.len) | ~self.valid, axis=2) & self.polygon

    def _dist(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inside flags and distances (n, P) of points (n, 2) to each piece's polygon."""
        rel = pts[:, None, None, :] - self.V[None]  # (n, P, m, 2)
        ex, ey = self.E[..., 0], self.E[..., 1]
        inside = self._inside(rel)
        t = np.clip((rel[..., 0] * ex + rel[..., 1] * ey) / self.L2, 0.0, 1.0)
        d = np.hypot(rel[..., 0] - t * ex, rel[..., 1] - t * ey)
        d = np.where(self.valid, d, np.inf).min(axis=2)
        return inside, d

    def contains(self, pts: np.ndarray) -> np.ndarray:
        """Points (n, 2) strictly inside the union of the pieces."""
        if len(pts) == 0:
            return np.zeros(0, dtype=bool)
        if not self.rounded:
            return np.any(self._inside(pts[:, None, None, :] - self.V[None]), axis=1)
        inside, d = self._dist(pts)
        return np.any(inside | (d < self.rho - TOUCH), axis=1)

    def hits_segments(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Segments p0 -> p1 ((E, 2) each) that meet the closed union (touching counts)."""
        if len(p0) == 0:
            return np.zeros(0, dtype=bool)
        nx, ny = self.E[..., 1], -self.E[..., 0]  # outward normals, counter-clockwise
        r0 = p0[:, None, None, :] - self.V[None]
        r1 = p1[:, None, None, :] - self.V[None]
        s0 = r0[..., 0] * nx + r0[..., 1] * ny
        s1 = r1[..., 0] * nx + r1[..., 1] * ny
        tol = TOUCH * self.len  # normals are not unit length
        separated = np.any((s0 > -tol) & (s1 > -tol) & self.valid & self.polygon[:, None], axis=2)
        d = p1 - p0  # (E, 2)
        side = -d[:, None, None, 1] * (-r0[..., 0]) + d[:, None, None, 0] * (-r0[..., 1])
        stol = TOUCH * np.hypot(d[:, 0], d[:, 1])[:, None, None]
        pos = np.all((side > -stol) | ~self.valid, axis=2)
        neg = np.all((side < stol) | ~self.valid, axis=2)
        separated |= pos | neg
        hit = ~separated  # (E, P)
        if not self.rounded:  # a distance below rho <= TOUCH cannot occur
            return np.any(hit, axis=1)
        # Disjoint convex sets: the closest pair has a vertex of one of them.
        _, d0 = self._dist(p0)
        _, d1 = self._dist(p1)
        dd = np.sum(d * d, axis=1)[:, None, None]
        rel = -r0  # vertices relative to p0
        t = np.clip(
            (rel[..., 0] * d[:, None, None, 0] + rel[..., 1] * d[:, None, None, 1])
            / np.maximum(dd, 1e-300),
            0,
            1,
        )
        dv = np.hypot(rel[..., 0] - t * d[:, None, None, 0], rel[..., 1] - t * d[:, None, None, 1])
        dv = np.where(self.valid, dv, np.inf).min(axis=2)
        dist = np.minimum(np.minimum(d0, d1), dv)
        hit |= dist < self.rho - TOUCH
        return np.any(hit, axis=1)


@dataclass(frozen=True)
class Item:
    """One obstacle at one pose: what a bit of a node's set stands for."""

    obstacle: Obstacle
    pose: tuple[float, float, float]
    removed: bool = False
    """The obstacle lifted away (MCD's removal candidate): no footprint, so no node or
    edge ever overlaps it and its bit is never set."""

    @property
    def geometry(self) -> BaseGeometry:
        return footprint(self.obstacle.shape, self.pose)


def _area(verts: np.ndarray) -> float:
    x, y = verts[:, 0], verts[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _merge_convex(parts: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Fewer convex parts with the same union: merge pairs whose union is convex."""
    out = [np.asarray(p, dtype=float) for p in parts]
    merged = True
    while merged and len(out) > 1:
        merged = False
        for a in range(len(out)):
            for b in range(a + 1, len(out)):
                hull = hull_ccw(np.vstack([out[a], out[b]]))
                if abs(_area(hull) - _area(out[a]) - _area(out[b])) <= 1e-9 * max(1.0, _area(hull)):
                    out[a] = hull
                    del out[b]
                    merged = True
                    break
            if merged:
                break
    return out


SMALL_MERGE_PARTS = 8
"""Robots of at most this many triangles keep this module's own exact merge."""


def grid_parts(shape: Shape, merge: bool = False) -> list[np.ndarray]:
    """Convex parts of a shape for the c-space: exact, or for a shape of more triangles
    than :data:`cdviz.displace.parts.EXACT_MERGE_PARTS`, stage 2's covering parts.

    Covering parts contain the shape, so every overlap set is a superset of the exact one
    (conservative, like the rest of the grid); a 256-vertex star would otherwise give 254
    triangles, times the robot's parts, c-space pieces per item and heading. ``merge``
    merges the exact parts whose union is convex (the robot's; past
    :data:`SMALL_MERGE_PARTS` triangles with stage 2's merge, same union).
    """
    parts = convex_parts(shape)
    if merge and len(parts) > SMALL_MERGE_PARTS:
        # _merge_convex is cubic in the parts (a 64-vertex robot: 30 s); stage 2's merge
        # is near-linear and exact up to its caps, covering past them.
        return [np.asarray(p) for p in merged_parts(shape)]
    if len(parts) > EXACT_MERGE_PARTS:
        return [np.asarray(p) for p in merged_parts(shape)]
    return _merge_convex(parts) if merge else list(parts)


class RobotCSpace:
    """The robot's footprint as seen from configuration space."""

    def __init__(self, world: World, grid: Grid):
        self.shape = world.robot.shape
        self.grid = grid
        self.circle = isinstance(self.shape, Circle)
        self.parts = grid_parts(self.shape, merge=True)  # body frame, each (n, 2)
        # A disk robot: the disk holding stage 2's coarser polygon around the 64-gon
        # (cdviz.displace.CIRCLE_PIECE_SEGMENTS sides), so stage 2 sees no extra contact.
        self.radius = (
            circumscribed_radius(self.shape) / math.cos(math.pi / STAGE2_CIRCLE_SIDES)
            if isinstance(self.shape, Circle)
            else 0.0
        )
        k = len(grid.thetas)
        dtheta = 2 * math.pi / k if k > 1 else 0.0
        # Turn pieces: sagitta of the farthest part point <= TURN_SAGITTA.
        extent = max(float(np.max(np.linalg.norm(p, axis=1))) for p in self.parts)
        step = 2 * math.acos(max(-1.0, 1 - TURN_SAGITTA / max(extent, 1e-9)))
        self.turn_pieces = max(1, math.ceil(dtheta / step)) if k > 1 else 0
        piece = dtheta / self.turn_pieces if k > 1 else 0.0
        swept_step = dtheta / max(1, math.ceil(dtheta / SWEPT_MAX_ANGLE)) if k > 1 else 0.0
        # My pieces' chords stray by at most the sagitta; swept_footprint grows its own
        # (finer) pieces by r * step**2 / 8 with a corner factor: cover both.
        corner = 1.0 / math.cos(math.pi / 8)
        self.turn_grow = [
            float(np.max(np.linalg.norm(p, axis=1)))
            * ((1 - math.cos(piece / 2)) + swept_step**2 / 8 * corner)
            + 1e-9
            for p in self.parts
        ]
        self.dtheta = dtheta
        # Reflected robot parts per heading, and per turn piece the reflected hull of
        # the part at both ends of the piece (with its sagitta growth).
        self.neg: list[list[np.ndarray]] = []
        self.neg_turn: list[list[tuple[np.ndarray, float]]] = []
        for kk in range(k):
            t0 = float(grid.thetas[kk])
            self.neg.append([hull_ccw(-q) for q in self.rotated(t0)])
            turn: list[tuple[np.ndarray, float]] = []
            for m in range(self.turn_pieces):
                a = self.rotated(t0 + dtheta * m / self.turn_pieces)
                b = self.rotated(t0 + dtheta * (m + 1) / self.turn_pieces)
                for qa, qb, grow in zip(a, b, self.turn_grow, strict=True):
                    turn.append((hull_ccw(-np.vstack([qa, qb])), grow))
            self.neg_turn.append(turn)

    def rotated(self, theta: float) -> list[np.ndarray]:
        c, s = math.cos(theta), math.sin(theta)
        rot = np.array([[c, -s], [s, c]])
        return [p @ rot.T for p in self.parts]

    def cspace(self, item: Item, k: int, turn: bool = False) -> list[Piece]:
        """Pieces whose union holds every (x, y) where the robot at heading k overlaps
        the item (``turn``: where turning in place from heading k to k + 1 overlaps)."""
        shape, pose = item.obstacle.shape, item.pose
        centre = np.array(pose[:2], dtype=float)
        if isinstance(shape, Circle):
            rc = circumscribed_radius(shape)
            if self.circle:
                return [Piece(centre[None, :], rc + self.radius)]
            if turn:
                return [Piece(q + centre, rc + g) for q, g in self.neg_turn[k]]
            return [Piece(q + centre, rc) for q in self.neg[k]]
        parts = [transform_points(p, pose) for p in grid_parts(shape)]
        if self.circle:
            return [Piece(hull_ccw(p), self.radius) for p in parts]
        if turn:
            return [
                Piece(hull_ccw(p[:, None, :] + q[None, :, :]), g)
                for q, g in self.neg_turn[k]
                for p in parts
            ]
        return [
            Piece(hull_ccw(p[:, None, :] + q[None, :, :]), 0.0) for q in self.neg[k] for p in parts
        ]

    def offsets(self, k: int, turn: bool = False) -> tuple[float, float, float, float]:
        """Bounding box of the footprint (or the turn's sweep) relative to the origin."""
        if self.circle:
            r = self.radius
            return (-r, -r, r, r)
        t0 = float(self.grid.thetas[k])
        angles = [t0]
        if turn:
            angles = [t0 + self.dtheta * m / 16 for m in range(17)]
        pts = np.vstack([q for a in angles for q in self.rotated(a)])
        g = max(self.turn_grow) if turn else 0.0
        return (
            float(pts[:, 0].min()) - g,
            float(pts[:, 1].min()) - g,
            float(pts[:, 0].max()) + g,
            float(pts[:, 1].max()) + g,
        )
