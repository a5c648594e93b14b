"""Exact footprints, swept footprints, bounding-circle covers and overlap depth.

Shapely carries the exact geometry (verification); circle covers carry the
smooth approximation the overlap stage optimises over (the paper's bounding
circles). A cover always contains its shape.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import MultiPoint
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry.base import BaseGeometry

from cdviz.convex_merge import merge_neighbours
from cdviz.tolerances import SWEPT_MAX_ANGLE
from cdviz.world import Box, Circle, Pose, Shape

if TYPE_CHECKING:
    import trimesh

# --------------------------------------------------------------------------- poses


def rotation(theta: float) -> np.ndarray:
    """2x2 rotation matrix R(theta)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def transform_points(points: np.ndarray, pose: Pose | Sequence[float]) -> np.ndarray:
    """Body-frame points (N, 2) to world points (N, 2): R(theta) p + (x, y)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    return points @ rotation(pose[2]).T + np.array([pose[0], pose[1]])


def wrap_angle(theta: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (theta + math.pi) % (2 * math.pi) - math.pi


def compose(T_a_b: Pose | Sequence[float], T_b_c: Pose | Sequence[float]) -> Pose:
    """The pose of frame c in frame a, given b in a and c in b (rigid transforms in SE(2)).

    ``transform_points(p, compose(T_a_b, T_b_c)) == transform_points(transform_points(p, T_b_c), T_a_b)``.
    The angle is summed, not wrapped.
    """
    x, y = transform_points(np.array([T_b_c[0], T_b_c[1]]), T_a_b)[0]
    return (float(x), float(y), float(T_a_b[2]) + float(T_b_c[2]))


# --------------------------------------------------------------------------- footprints


@lru_cache(maxsize=1024)
def body_vertices(shape: Shape) -> np.ndarray:
    """Vertices of the shape's polygon in the body frame (N, 2), counter-clockwise.

    A circle gives its circumscribing polygon (so it contains the true disk). Cached
    and read-only: every footprint starts here (building the shape's polygon each
    time was most of a footprint's cost).
    """
    vertices = np.asarray(shape.body_polygon().exterior.coords[:-1], dtype=float)
    vertices.setflags(write=False)
    return vertices


def footprint(shape: Shape, pose: Pose | Sequence[float]) -> ShapelyPolygon:
    """The shape placed at a pose, as a shapely polygon (circles circumscribed)."""
    return ShapelyPolygon(transform_points(body_vertices(shape), pose))


@lru_cache(maxsize=256)
def convex_parts(shape: Shape) -> tuple[np.ndarray, ...]:
    """Convex pieces (body frame, each (N, 2)) whose union is the shape."""
    polygon = shape.body_polygon()
    if isinstance(shape, (Circle, Box)) or polygon.equals(polygon.convex_hull):
        parts = [body_vertices(shape)]
    else:
        triangles = shapely.constrained_delaunay_triangles(polygon)
        parts = [
            np.asarray(t.exterior.coords[:-1], dtype=float)
            for t in shapely.get_parts(triangles)
            if t.area > 0.0
        ]
    for part in parts:
        part.setflags(write=False)  # cached and shared: callers must not mutate them
    return tuple(parts)


SWEEP_MERGE_PARTS = 64
"""Shapes of more triangles than this are swept triangle by triangle: the merge is
superlinear (0.37 s for a 256-vertex star's 254 triangles, which merge only to 129)."""


@lru_cache(maxsize=256)
def sweep_parts(shape: Shape) -> tuple[np.ndarray, ...]:
    """Convex parts (body frame) for sweeps: :func:`convex_parts` with neighbouring
    triangles merged while their union stays convex (to 1e-12 of its area, so the
    parts still contain the shape). Every swept piece, hull and union multiplies with
    the part count: an L-shaped robot sweeps as two rectangles, not four triangles,
    which took a third off its route's drive (smoothing checks, verification)."""
    triangles = convex_parts(shape)
    if len(triangles) < 2 or len(triangles) > SWEEP_MERGE_PARTS:
        return triangles
    merged, _ = merge_neighbours(triangles)
    parts = [shapely.get_coordinates(p.exterior)[:-1] for p in merged]
    for part in parts:
        part.setflags(write=False)  # cached and shared: callers must not mutate them
    return tuple(parts)


def turn_growth(shape: Shape, part: np.ndarray, step_angle: np.ndarray | float) -> np.ndarray:
    """How far a convex part (body frame) can stray outside the hull of its placements
    at the two ends of a piece of motion that turns by ``step_angle`` [rad] [m].

    In general ``r * d**2 / 8`` (r: the part's largest distance from the body origin):
    |R(s d) p - ((1 - s) p + s R(d) p)| <= s (1 - s) / 2 * |p| d^2 <= |p| d^2 / 8.
    A circle's polygon is centred on the body origin and contains the disk of its
    inradius, so the hull of its two end placements contains that disk swept along the
    chord at any turn; turned, the polygon stays within its circumradius. So a circle
    strays by circumradius - inradius (a few millimetres), whatever the turn, and its
    motion needs no pieces per turn (:func:`turn_pieces_angle`): a unicycle disk robot
    turning on the spot was swept as dozens of pieces, and their unions took most of
    its drive's time."""
    angle = np.abs(np.asarray(step_angle, dtype=float))
    radius = float(np.max(np.linalg.norm(part, axis=1)))
    if not isinstance(shape, Circle):
        return radius * angle**2 / 8
    edges = np.roll(part, -1, axis=0) - part
    cross = part[:, 0] * edges[:, 1] - part[:, 1] * edges[:, 0]  # |p x e| / |e|: edge distance
    inner = float(np.min(np.abs(cross) / np.maximum(np.linalg.norm(edges, axis=1), 1e-300)))
    return np.where(angle > 0.0, radius - inner, 0.0)


def turn_pieces_angle(shape: Shape, max_angle: float) -> float:
    """The largest turn [rad] one piece of a sweep may make: ``max_angle``, or for a
    circle any turn (see :func:`turn_growth`)."""
    return math.inf if isinstance(shape, Circle) else max_angle


SWEPT_QUAD_SEGS = 2
"""Segments per quarter circle of the grown hulls' rounded corners."""
BATCHED_PIECES = 4
"""From this many pieces on, :func:`swept_footprint` builds them with the array
functions of :func:`swept_footprints` (fewer, it is faster one by one)."""


def swept_footprint(
    shape: Shape,
    pose_a: Pose | Sequence[float],
    pose_b: Pose | Sequence[float],
    max_angle: float = SWEPT_MAX_ANGLE,
    slack: float = 0.0,
) -> BaseGeometry:
    """The area the shape covers moving from pose_a to pose_b.

    ``slack`` [m] is how far the body origin may stray from the straight chord
    between the two poses (the sagitta of an arc, :meth:`cdviz.dynamics.RobotModel.
    chord_deviation`); every part is grown by it too, so the result also contains
    the area swept along the real, curved path.

    The motion interpolates x, y and theta linearly (theta along the shorter way;
    a half turn, |dtheta| = pi, goes the way wrap_angle picks). It is split into
    pieces that turn at most ``max_angle`` [rad]. Each convex part's hull at the
    two ends of a piece is grown by ``r * dtheta**2 / 8`` (r: the part's largest
    distance from the body origin), a bound on how far a body point strays from
    the straight chord between its end positions; the buffer is grown further so
    that its polygonal corners still circumscribe the exact offset. So the result
    contains the true swept area.
    """
    geoms = swept_pieces(shape, pose_a, pose_b, max_angle, slack)
    return geoms[0] if len(geoms) == 1 else shapely.union_all(geoms)


def swept_pieces(
    shape: Shape,
    pose_a: Pose | Sequence[float],
    pose_b: Pose | Sequence[float],
    max_angle: float = SWEPT_MAX_ANGLE,
    slack: float = 0.0,
) -> list[BaseGeometry]:
    """The convex pieces whose union is :func:`swept_footprint` (not joined: a caller
    that only tests them against obstacles seldom needs the union, which cost as much
    as building them)."""
    a = np.asarray(pose_a, dtype=float)
    b = np.asarray(pose_b, dtype=float)
    dtheta = wrap_angle(float(b[2] - a[2]))
    max_angle = turn_pieces_angle(shape, max_angle)
    pieces = max(1, math.ceil(abs(dtheta) / max_angle))
    parts = sweep_parts(shape)
    if pieces * len(parts) >= BATCHED_PIECES:  # many pieces: built at once, the same ones
        built, _ = _pieces_of_moves(shape, a.reshape(1, 3), b.reshape(1, 3), max_angle, slack)
        return list(built)
    step_angle = abs(dtheta) / pieces
    geoms: list[BaseGeometry] = []
    corner = 1.0 / math.cos(math.pi / (4 * SWEPT_QUAD_SEGS))  # inscribed arcs -> circumscribed
    for part in parts:
        grow = (float(turn_growth(shape, part, step_angle)) + max(float(slack), 0.0)) * corner
        for k in range(pieces):
            s0, s1 = k / pieces, (k + 1) / pieces
            p0 = (a[0] + s0 * (b[0] - a[0]), a[1] + s0 * (b[1] - a[1]), a[2] + s0 * dtheta)
            p1 = (a[0] + s1 * (b[0] - a[0]), a[1] + s1 * (b[1] - a[1]), a[2] + s1 * dtheta)
            hull = MultiPoint(
                np.vstack([transform_points(part, p0), transform_points(part, p1)])
            ).convex_hull
            # GEOS returns an empty buffer for distances near 1e-21, so tiny growths
            # (below 1e-12 m) are skipped; a buffer that lost area is never used.
            grown = hull.buffer(grow, quad_segs=SWEPT_QUAD_SEGS) if grow > 1e-12 else hull
            geoms.append(grown if grown.area >= hull.area else hull)
    return geoms


def swept_footprints(
    shape: Shape,
    poses_a: np.ndarray,
    poses_b: np.ndarray,
    max_angle: float = SWEPT_MAX_ANGLE,
    slack: np.ndarray | float = 0.0,
) -> list[BaseGeometry]:
    """:func:`swept_footprint` of many moves at once, poses_a[k] -> poses_b[k] (T, 3):
    the same construction, built with shapely's array functions (a verification of a
    few hundred intervals spent most of its time building them one by one; for one
    move the scalar function is faster)."""
    a = np.asarray(poses_a, dtype=float).reshape(-1, 3)
    b = np.asarray(poses_b, dtype=float).reshape(-1, 3)
    T = len(a)
    pieces, move = _pieces_of_moves(shape, a, b, max_angle, slack)
    if len(pieces) == T:  # one part, one piece per move: nothing to join
        return list(pieces)
    order = np.argsort(move, kind="stable")
    bounds = np.searchsorted(move[order], np.arange(T + 1))
    return [
        pieces[order[bounds[t]]]
        if bounds[t + 1] - bounds[t] == 1
        else shapely.union_all(pieces[order[bounds[t] : bounds[t + 1]]])
        for t in range(T)
    ]


def _pieces_of_moves(
    shape: Shape,
    a: np.ndarray,
    b: np.ndarray,
    max_angle: float,
    slack: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray]:
    """The swept pieces of the moves a[k] -> b[k] (T, 3), built with shapely's array
    functions: (the pieces (M,), the move each belongs to (M,))."""
    T = len(a)
    slacks = np.maximum(np.broadcast_to(np.asarray(slack, dtype=float), (T,)), 0.0)
    of, p0, p1, step_angle = split_moves(a, b, turn_pieces_angle(shape, max_angle))
    corner = 1.0 / math.cos(math.pi / (4 * SWEPT_QUAD_SEGS))  # inscribed arcs -> circumscribed
    geoms, owner = [], []
    for part in sweep_parts(shape):
        grow = (turn_growth(shape, part, step_angle) + slacks[of]) * corner
        points = np.concatenate([place_points(part, p0), place_points(part, p1)], axis=1)
        hulls = shapely.convex_hull(shapely.multipoints(points))
        # GEOS returns an empty buffer for distances near 1e-21, so tiny growths
        # (below 1e-12 m) are skipped; a buffer that lost area is never used.
        grown = hulls.copy()
        big = grow > 1e-12
        if np.any(big):
            buffered = shapely.buffer(hulls[big], grow[big], quad_segs=SWEPT_QUAD_SEGS)
            keep = shapely.area(buffered) >= shapely.area(hulls[big])
            grown[np.flatnonzero(big)[keep]] = buffered[keep]
        geoms.append(grown)
        owner.append(of)
    return np.concatenate(geoms), np.concatenate(owner)


def split_moves(
    a: np.ndarray, b: np.ndarray, max_angle: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The moves a[k] -> b[k] (T, 3) cut into pieces that turn at most ``max_angle``
    (x, y and theta interpolated, theta the shorter way): (the move of each piece
    (M,), its start and end poses (M, 3), its turn [rad] (M,))."""
    dtheta = (b[:, 2] - a[:, 2] + math.pi) % (2 * math.pi) - math.pi  # wrap_angle
    count = np.maximum(1, np.ceil(np.abs(dtheta) / max_angle)).astype(int)  # pieces per move
    of = np.repeat(np.arange(len(a)), count)
    k = np.arange(len(of)) - np.repeat(np.cumsum(count) - count, count)  # piece within move
    n = count[of].astype(float)
    d = np.column_stack([b[:, 0] - a[:, 0], b[:, 1] - a[:, 1], dtheta])[of]
    p0 = a[of] + (k / n)[:, None] * d
    p1 = a[of] + ((k + 1) / n)[:, None] * d
    return of, p0, p1, np.abs(dtheta[of]) / n


def place_points(points: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Body points (V, 2) at many poses (M, 3): world points (M, V, 2)."""
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    x, y = points[:, 0], points[:, 1]
    return np.stack([c * x - s * y + poses[:, 0:1], s * x + c * y + poses[:, 1:2]], axis=2)


SWEEP_BATCH = 256
"""Intervals :func:`swept_path` sweeps at once (a bound on its temporaries: a batch of
half turns is 256 x 63 pieces), with a look at ``check`` before each batch."""


def swept_path(
    shape: Shape,
    poses: np.ndarray,
    max_angle: float = SWEPT_MAX_ANGLE,
    slack: np.ndarray | float = 0.0,
    check: Callable[[], None] | None = None,
) -> list[BaseGeometry]:
    """Swept footprints between consecutive poses (T + 1, 3): a list of T geometries.

    ``slack``: the chord deviation of each interval (T,) or one for all [m]
    (see :func:`swept_footprint`). ``check``: called before each batch of
    :data:`SWEEP_BATCH` intervals (it raises to stop, e.g. on a cancel).
    """
    poses = np.asarray(poses, dtype=float)
    if len(poses) == 1:
        return [footprint(shape, poses[0])]
    T = len(poses) - 1
    slacks = np.broadcast_to(np.asarray(slack, dtype=float), (T,))
    sweeps: list[BaseGeometry] = []
    for k in range(0, T, SWEEP_BATCH):
        if check is not None:
            check()
        end = min(k + SWEEP_BATCH, T)
        sweeps += swept_footprints(
            shape, poses[k:end], poses[k + 1 : end + 1], max_angle, slacks[k:end]
        )
    return sweeps


# --------------------------------------------------------------------------- circle covers


@dataclass(frozen=True)
class CircleCover:
    """Circles (in the body frame) whose union contains a shape."""

    centers: tuple[tuple[float, float], ...]
    """Circle centres in the body frame [m]."""
    radii: tuple[float, ...]
    """Circle radii [m]."""

    @property
    def count(self) -> int:
        return len(self.radii)

    @property
    def centers_array(self) -> np.ndarray:
        return np.asarray(self.centers, dtype=float).reshape(-1, 2)  # (K, 2)

    @property
    def radii_array(self) -> np.ndarray:
        return np.asarray(self.radii, dtype=float)  # (K,)

    def at(self, pose: Pose | Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """World centres (K, 2) and radii (K,) with the body at a pose."""
        return transform_points(self.centers_array, pose), self.radii_array

    def union(self, pose: Pose | Sequence[float] = (0.0, 0.0, 0.0)) -> BaseGeometry:
        """The cover as a shapely geometry (each disk slightly circumscribed)."""
        centers, radii = self.at(pose)
        n = 64
        scale = (1.0 + 1e-9) / math.cos(math.pi / n)
        return shapely.union_all(
            [
                shapely.Point(c).buffer(r * scale, quad_segs=n // 4)
                for c, r in zip(centers, radii, strict=True)
            ]
        )


def min_enclosing_circle(points: np.ndarray) -> tuple[np.ndarray, float]:
    """The minimum enclosing circle of points (N, 2): centre (2,) and radius [m].

    Every point lies inside the returned circle (the radius is grown by a relative
    1e-9 above the largest distance); the radius is within that margin of the
    minimum.

    Raises:
        ValueError: for no points.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(points) == 0:
        raise ValueError("min_enclosing_circle needs at least one point")
    geometry = MultiPoint(points)
    circle = shapely.minimum_bounding_circle(geometry)
    radius = float(shapely.minimum_bounding_radius(geometry))
    center = (
        np.asarray(circle.centroid.coords[0])
        if not circle.is_empty
        else np.asarray(geometry.geoms[0].coords[0])
    )
    # shapely's circle is a polygon; re-grow the radius so every point is inside exactly.
    radius = max(radius, float(np.max(np.linalg.norm(points - center, axis=1))))
    return center, radius * (1.0 + 1e-9) + 1e-12


def _kmeans_centres(points: np.ndarray, count: int, iterations: int = 30) -> np.ndarray:
    """Deterministic k-means (farthest-point start) over sample points (N, 2).

    The farthest-point start keeps each point's distance to the nearest centre so far
    (one new centre a step, not all of them again), and a step's means come from one
    sort of the labels: the same centres, to the bit, as the plain loops, which took 4-5 s for the
    shipped worlds' covers (64-circle covers of long walls), paid by the first MPC run
    of a process, inside its budget."""
    centres = [points[np.argmin(points[:, 0] + 1e-3 * points[:, 1])]]
    dist = np.linalg.norm(points - centres[0], axis=1)
    for _ in range(1, count):
        centres.append(points[int(np.argmax(dist))])
        dist = np.minimum(dist, np.linalg.norm(points - centres[-1], axis=1))
    c = np.asarray(centres, dtype=float)
    px, py = points[:, :1], points[:, 1:2]
    for _ in range(iterations):
        # |p - c| as np.linalg.norm computes it (sqrt of dx^2 + dy^2), so ties break alike.
        dx, dy = px - c[:, 0], py - c[:, 1]
        labels = np.argmin(np.sqrt(dx * dx + dy * dy), axis=1)
        order = np.argsort(labels, kind="stable")
        bounds = np.searchsorted(labels[order], np.arange(count + 1))
        moved = c.copy()
        for k in np.flatnonzero(bounds[1:] > bounds[:-1]):
            moved[k] = points[order[bounds[k] : bounds[k + 1]]].mean(axis=0)
        if np.allclose(moved, c, atol=1e-9):
            break
        c = moved
    return c


@lru_cache(maxsize=256)
def circle_cover(shape: Shape, count: int = 2) -> CircleCover:
    """A cover of the shape by up to ``count`` circles.

    The shape is split into the Voronoi cells of ``count`` k-means centres of its
    area; each piece gets its minimum enclosing circle. The pieces cover the
    shape and each circle contains its piece, so the cover contains the shape.
    More circles fit tighter. A circle is its own one-circle cover.
    """
    if count < 1:
        raise ValueError(f"a cover needs at least one circle, got count={count}")
    if isinstance(shape, Circle):
        return CircleCover(centers=((0.0, 0.0),), radii=(shape.radius,))
    polygon = shape.body_polygon()
    vertices = body_vertices(shape)
    if count == 1:
        c, r = min_enclosing_circle(vertices)
        return CircleCover(centers=((float(c[0]), float(c[1])),), radii=(r,))
    # Sample the area on a grid to place the centres where the mass is.
    xmin, ymin, xmax, ymax = polygon.bounds
    n = 40
    gx, gy = np.meshgrid(np.linspace(xmin, xmax, n), np.linspace(ymin, ymax, n))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    inside = grid[shapely.contains_xy(polygon, grid[:, 0], grid[:, 1])]
    samples = np.vstack([inside, vertices]) if len(inside) else vertices
    centres = _kmeans_centres(samples, min(count, len(samples)))
    cells = shapely.voronoi_polygons(
        MultiPoint(centres), extend_to=shapely.box(xmin - 1, ymin - 1, xmax + 1, ymax + 1)
    )
    circles: list[tuple[tuple[float, float], float]] = []
    for cell in shapely.get_parts(cells):
        piece = polygon.intersection(cell)
        if piece.is_empty or piece.area <= 1e-12:
            continue
        coords = np.vstack(
            [
                np.asarray(p.exterior.coords)
                for p in shapely.get_parts(piece)
                if p.geom_type == "Polygon"
            ]
        )
        c, r = min_enclosing_circle(coords)
        circles.append(((float(c[0]), float(c[1])), r))
    circles.sort()
    return CircleCover(centers=tuple(c for c, _ in circles), radii=tuple(r for _, r in circles))


def cover_excess(shape: Shape, cover: CircleCover) -> float:
    """How much area the cover adds beyond the shape, as a fraction of the shape's area."""
    return float(cover.union().difference(shape.body_polygon()).area / shape.area)


def default_cover(shape: Shape) -> CircleCover:
    """The cover the planner uses by default: tight enough, few circles.

    Circles stay one circle; elongated or non-convex shapes get 2-4 circles,
    the fewest whose extra area stays under 60 % of the shape's (the paper's
    rectangle bounded by two circles).
    """
    if isinstance(shape, Circle):
        return circle_cover(shape, 1)
    best = circle_cover(shape, 1)
    for count in (1, 2, 3, 4):
        cover = circle_cover(shape, count)
        best = cover
        if cover_excess(shape, cover) <= 0.6:
            break
    return best


TIGHT_COVER_COUNTS: tuple[int, ...] = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64)
"""Circle counts :func:`tight_cover` tries, fewest first."""


@lru_cache(maxsize=256)
def tight_cover(shape: Shape, max_overhang: float = 0.1) -> CircleCover:
    """The fewest circles (up to 64) whose cover sticks out of the shape by <= max_overhang [m].

    For fixed obstacles, which the planner must never overlap: a thin wall
    covered by a few large circles would block a wide band beside it. The
    overhang is the Hausdorff distance from the cover to the shape.
    """
    if isinstance(shape, Circle):
        return circle_cover(shape, 1)
    polygon = shape.body_polygon()
    cover = circle_cover(shape, 1)
    for count in TIGHT_COVER_COUNTS:
        cover = circle_cover(shape, count)
        if cover.union().hausdorff_distance(polygon) <= max_overhang:
            break
    return cover


# --------------------------------------------------------------------------- overlap depth


def pair_depths(
    centers_a: np.ndarray, radii_a: np.ndarray, centers_b: np.ndarray, radii_b: np.ndarray
) -> np.ndarray:
    """The paper's overlap depth L = (r_a + r_b) - |c_a - c_b|, clipped at 0, per pair (Na, Nb)."""
    d = np.linalg.norm(
        np.asarray(centers_a).reshape(-1, 1, 2) - np.asarray(centers_b).reshape(1, -1, 2), axis=2
    )
    return np.maximum(0.0, np.add.outer(np.asarray(radii_a), np.asarray(radii_b)) - d)


def overlap_depth(
    cover_a: CircleCover,
    pose_a: Pose | Sequence[float],
    cover_b: CircleCover,
    pose_b: Pose | Sequence[float],
) -> float:
    """Summed overlap depth over every circle pair of two covers at their poses [m]."""
    ca, ra = cover_a.at(pose_a)
    cb, rb = cover_b.at(pose_b)
    return float(np.sum(pair_depths(ca, ra, cb, rb)))


# --------------------------------------------------------------------------- meshes


def extrude(shape: Shape, height: float) -> trimesh.Trimesh:
    """The shape extruded along z from 0 to ``height`` (body frame), for drawing."""
    import trimesh

    return trimesh.creation.extrude_polygon(shape.body_polygon(), height)


__all__ = [
    "CircleCover",
    "body_vertices",
    "circle_cover",
    "compose",
    "convex_parts",
    "cover_excess",
    "default_cover",
    "extrude",
    "footprint",
    "min_enclosing_circle",
    "overlap_depth",
    "pair_depths",
    "rotation",
    "swept_footprint",
    "swept_pieces",
    "sweep_parts",
    "tight_cover",
    "swept_path",
    "transform_points",
    "wrap_angle",
]
