"""Stage 2: the least displacement of each obstacle the trajectory overlaps.

The robot's dense poses (N, 3) are swept between consecutive poses into convex
pieces (the construction of :func:`cdviz.geometry.swept_footprint`, kept as
separate convex polygons that contain its result). Every movable obstacle
whose exact footprint overlaps a piece is moved, one at a time in the order the
path meets them, to the nearest pose (in its allowed ``motion``, within its
``max_displacement``) that clears every piece by ``MARGIN``, stays in the world
bounds and overlaps no other obstacle at its current pose (fixed ones, ones
already placed, ones the path does not touch). Obstacles still waiting their
turn are not in the way: they move later and then avoid the ones placed before
them. If some obstacle fails, the whole sequence is tried once more with the
failed ones first, and the better outcome kept. What cannot be cleared is
returned in ``unresolved`` with a reason, never dropped.

- **Circles** get the optimum: the nearest point to the centre outside the
  forbidden region (the swept area and the other obstacles, grown by the
  radius), with shapely on a circumscribing buffer; it is at most ~0.1 % of the
  radius plus the margin (1 mm) from the exact optimum, and never infeasible.
- **Polygons** (boxes, polygons) minimise the summed squared vertex
  displacement (the paper's objective) over a rigid pose change
  ``(dx, dy, dtheta)`` (or its ``translate`` / ``rotate`` subset; no shear, no
  mirror image), subject to a separating-axis signed distance >= the margin
  from each nearby convex piece (analytic gradients, SLSQP). Starts: the exact
  best *translation* (nearest point outside the union of Minkowski sums, which
  alone answers ``translate``), that translation turned by +-0.3 rad, and the
  paper's Delta push away from the path; ``rotate`` starts from the smallest
  clearing turn either way. A start whose result costs more than the best
  translation stops there; the best result that passes the exact shapely check
  wins (rigid: after a polish on the fine pieces near it); pieces a result still
  runs into are added and the NLP re-solved.

The separating-axis distance is a lower bound of the true distance between
separated convex polygons, so its constraint is conservative; shapely has the
last word on every result.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
import shapely
from scipy.optimize import minimize
from shapely.geometry import Point
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry.base import BaseGeometry

from cdviz.cancel import Cancel
from cdviz.errors import CancelledError
from cdviz.geometry import body_vertices, convex_parts, transform_points, wrap_angle
from cdviz.tolerances import CIRCLE_SEGMENTS, OVERLAP_AREA, SWEPT_MAX_ANGLE
from cdviz.world import Circle, Obstacle, Pose, Shape, World

MARGIN = 1e-3
"""Clearance left between a displaced obstacle and anything it must avoid [m]."""
CIRCLE_QUAD_SEGS = 16
"""Segments per quarter circle of the buffers that place circles."""
MAX_ANGLE = SWEPT_MAX_ANGLE
"""Largest turn of one swept piece [rad] (as :func:`cdviz.geometry.swept_footprint`)."""
CIRCLE_PIECE_SEGMENTS = 32
"""Sides of the polygon standing for a circular robot or blocker inside stage 2."""
ROTATED_STARTS = (-0.3, 0.3)
"""Turns [rad] of the extra starts around the best translation (rigid polygons)."""
PUSH_START_RATIO = 2.5
"""The away-from-path start is solved unless its cost exceeds this times the best translation's."""
MERGE_SLACK = 1e-4
"""Largest area merging a run of consecutive swept pieces may add beyond their union [m^2].

The coarse pieces find the best translation of polygons and the turns that start
rotate-only ones; the fine (unmerged) pieces carry the NLP, the circles (through
their union) and every exact check, so the slack never reaches a result except
through the start of an NLP. On a straight stretch merging adds nothing; on a
curve a run of pieces becomes one hull with a thin sliver on the inside of the
bend (conservative)."""
SOLVE_ROUNDS = 4
"""Rounds of (solve, shapely check, add violated pieces) per start."""
POLISH = True
"""Re-solve the best rigid result on the fine pieces near it (a few cheap iterations)."""
SLSQP_ITERATIONS = 20
"""Iterations per SLSQP solve; a start that needs more is not worth its time."""
SLSQP_EVALUATIONS = 60
"""Constraint evaluations per SLSQP solve (caps line searches stuck at kinks of the bound)."""

_OCTAGON = np.array([(math.cos(a), math.sin(a)) for a in np.arange(8) * math.pi / 4]) / math.cos(
    math.pi / 8
)  # circumscribes the unit disk
_J = np.array([[0.0, -1.0], [1.0, 0.0]])  # 90 degree turn: d/dtheta R(theta) = J R(theta)


class _OutOfBudget(Exception):
    """An SLSQP run used up its evaluations."""


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class Displacement:
    """How one obstacle moved."""

    id: str
    """Obstacle id."""
    from_pose: Pose
    """Pose before (x [m], y [m], theta [rad]); JSON key ``from``."""
    to_pose: Pose
    """Pose after; JSON key ``to``."""
    distance: float
    """|to.xy - from.xy| [m]."""
    rotation: float
    """|wrapped to.theta - from.theta| [rad]."""

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "from": list(self.from_pose),
            "to": list(self.to_pose),
            "distance": self.distance,
            "rotation": self.rotation,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Displacement:
        f, t = data["from"], data["to"]
        return cls(
            id=str(data["id"]),
            from_pose=(float(f[0]), float(f[1]), float(f[2])),
            to_pose=(float(t[0]), float(t[1]), float(t[2])),
            distance=float(data["distance"]),
            rotation=float(data["rotation"]),
        )


@dataclass(frozen=True)
class DisplacementResult:
    """What stage 2 did."""

    displacements: tuple[Displacement, ...]
    """Obstacles that moved, in the order they were placed."""
    unresolved: tuple[tuple[str, str], ...]
    """(obstacle id, reason) for each obstacle the path overlaps that could not be cleared."""
    # Timings and diagnostics do not take part in equality: two results are the same
    # when they move the same obstacles the same way (and a plan read back from JSON,
    # which keeps only the moves, equals the plan that was saved).
    elapsed_s: float = field(compare=False)
    """Wall time of the whole stage [s]."""
    per_obstacle_ms: tuple[float, ...] = field(compare=False)
    """Wall time spent on each overlapped movable obstacle [ms], in ``timed_ids`` order."""
    timed_ids: tuple[str, ...] = field(default=(), compare=False)
    """Obstacle ids matching ``per_obstacle_ms``."""
    overlapped: tuple[str, ...] = field(default=(), compare=False)
    """Every obstacle (movable or fixed) the swept path overlapped at its original pose."""
    per_obstacle_cpu_ms: tuple[float, ...] = field(default=(), compare=False)
    """Process CPU time per obstacle [ms] (steadier than wall time on a shared machine)."""
    setup_s: float = field(default=0.0, compare=False)
    """Time building what all obstacles share (swept pieces, their union, merged pieces) [s]."""

    @property
    def resolved(self) -> bool:
        return not self.unresolved

    @property
    def total_displacement(self) -> float:
        return float(sum(d.distance for d in self.displacements))


# --------------------------------------------------------------------------- convex pieces


@dataclass
class _Convex:
    """A convex polygon with counter-clockwise vertices and outward edge normals."""

    vertices: np.ndarray  # (V, 2)
    normals: np.ndarray  # (V, 2); normal k belongs to edge vertices[k] -> vertices[k + 1]


def _convex(points: np.ndarray) -> _Convex:
    v = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(v) > 1 and v[0, 0] == v[-1, 0] and v[0, 1] == v[-1, 1]:
        v = v[:-1]
    nxt = np.concatenate([v[1:], v[:1]])
    if np.sum(v[:, 0] * nxt[:, 1] - nxt[:, 0] * v[:, 1]) < 0:
        v = v[::-1]
        nxt = np.concatenate([v[1:], v[:1]])
    edge = nxt - v
    length = np.hypot(edge[:, 0], edge[:, 1])
    keep = length > 1e-12
    v, edge, length = v[keep], edge[keep], length[keep]
    normals = np.column_stack([edge[:, 1], -edge[:, 0]]) / length[:, None]
    return _Convex(v, normals)


def _polygon_convex(polygon: BaseGeometry) -> _Convex:
    return _convex(shapely.get_coordinates(polygon.exterior))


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
    pieces, steps = _swept(shape, poses)
    return _merge_pieces(pieces, steps, slack)[0] if slack > 0 else pieces


@lru_cache(maxsize=1024)
def _body(shape: Shape) -> np.ndarray:
    """geometry.body_vertices, cached (read-only) (V, 2)."""
    v = body_vertices(shape)
    v.flags.writeable = False
    return v


def _footprint(shape: Shape, pose: Pose | Sequence[float]) -> ShapelyPolygon:
    """geometry.footprint with the body vertices cached."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    v = _body(shape)
    x = c * v[:, 0] - s * v[:, 1] + pose[0]
    y = s * v[:, 0] + c * v[:, 1] + pose[1]
    return shapely.polygons(np.column_stack([x, y]))


@lru_cache(maxsize=512)
def _merged_parts(shape: Shape) -> tuple[np.ndarray, ...]:
    """geometry.convex_parts with neighbours merged while their union stays convex.

    An L-shaped robot comes as four triangles and leaves as two rectangles: half
    the swept pieces, same union.
    """
    if isinstance(shape, Circle):
        # A coarser polygon around the 64-gon that stands for the circle: half the
        # vertices for every swept piece and SAT pair, 0.5 % of the radius larger.
        n = CIRCLE_PIECE_SEGMENTS
        r = shape.radius / math.cos(math.pi / CIRCLE_SEGMENTS) / math.cos(math.pi / n)
        a = 2 * math.pi * np.arange(n) / n
        return (np.column_stack([r * np.cos(a), r * np.sin(a)]),)
    polys = [ShapelyPolygon(p) for p in convex_parts(shape)]
    merged = True
    while merged and len(polys) > 1:
        merged = False
        for i in range(len(polys)):
            for j in range(i + 1, len(polys)):
                union = shapely.union(polys[i], polys[j])
                if union.geom_type != "Polygon":
                    continue
                hull = union.convex_hull
                if hull.area - union.area <= 1e-12 * max(1.0, hull.area):
                    polys[i] = hull
                    del polys[j]
                    merged = True
                    break
            if merged:
                break
    return tuple(_convex(shapely.get_coordinates(p.exterior)).vertices for p in polys)


def _swept(
    shape: Shape, poses: np.ndarray, max_angle: float = MAX_ANGLE
) -> tuple[list[BaseGeometry], np.ndarray]:
    """Swept convex pieces, part by part along the path, and the dense step of each."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    parts = _merged_parts(shape)
    if len(poses) == 1:
        return [ShapelyPolygon(transform_points(p, poses[0])) for p in parts], np.zeros(
            len(parts), dtype=int
        )
    # Split each step into sub-steps turning at most max_angle (as swept_footprint does).
    a, b = poses[:-1], poses[1:]
    dtheta = (b[:, 2] - a[:, 2] + math.pi) % (2 * math.pi) - math.pi
    count = np.maximum(1, np.ceil(np.abs(dtheta) / max_angle)).astype(int)  # (T,)
    step_of = np.repeat(np.arange(len(a)), count)  # (M,)
    j = np.arange(len(step_of)) - np.repeat(np.cumsum(count) - count, count)  # sub-step index
    n = count[step_of].astype(float)
    s0, s1 = j / n, (j + 1) / n
    d = np.column_stack([b[:, 0] - a[:, 0], b[:, 1] - a[:, 1], dtheta])[step_of]
    p0 = a[step_of] + s0[:, None] * d  # (M, 3)
    p1 = a[step_of] + s1[:, None] * d
    sub_angle = np.abs(dtheta[step_of]) / n  # (M,)
    pieces: list[BaseGeometry] = []
    steps: list[np.ndarray] = []
    for part in parts:
        radius = float(np.max(np.linalg.norm(part, axis=1)))
        # geometry.swept_footprint's bound on the stray from the chord, r d^2 / 8,
        # circumscribed the same way, so these pieces contain its result.
        grow = radius * sub_angle**2 / 8 / math.cos(math.pi / 8)  # (M,)
        ends = np.concatenate([_place_points(part, p0), _place_points(part, p1)], axis=1)
        # Each end point grown by an octagon circumscribing the sagitta disk: the hull
        # contains the rounded buffer and keeps few vertices.
        grown = ends[:, :, None, :] + grow[:, None, None, None] * _OCTAGON[None, None]
        # The hull of a (self-intersecting) ring of the points: the same hull as of a
        # multipoint, three times faster to build.
        hulls = shapely.convex_hull(shapely.polygons(grown.reshape(len(p0), -1, 2)))
        pieces.extend(hulls)
        steps.append(step_of)
    return pieces, np.concatenate(steps)


def _place_points(points: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Body points (V, 2) at many poses (M, 3): world points (M, V, 2)."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    x, y = points[:, 0], points[:, 1]
    return np.stack(
        [
            c[:, None] * x - s[:, None] * y + poses[:, 0:1],
            s[:, None] * x + c[:, None] * y + poses[:, 1:2],
        ],
        axis=2,
    )


def _merge_pieces(
    pieces: list[BaseGeometry], steps: np.ndarray, slack: float
) -> tuple[list[BaseGeometry], np.ndarray]:
    """Merge runs of consecutive convex pieces whose union is (nearly) convex.

    A straight stretch of the path sweeps pieces whose union is one convex
    polygon; keeping the hull instead of dozens of pieces makes every later
    query cheaper. Neighbours are merged pairwise in vectorised rounds; a merged
    piece may carry at most ``slack`` [m^2] of area beyond the union of the
    pieces it replaces, so the result still contains every piece (conservative).
    Returns the merged pieces and the first dense step of each.
    """
    geoms = np.asarray(pieces, dtype=object)
    first = np.asarray(steps, dtype=int)
    added = np.zeros(len(geoms))
    idle = 0
    for round_ in range(64):
        if len(geoms) < 2 or idle >= 2:
            break
        i = np.arange(round_ % 2, len(geoms) - 1, 2)
        a, b = geoms[i], geoms[i + 1]
        hull = shapely.convex_hull(shapely.union(a, b))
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


# --------------------------------------------------------------------------- separating axes


class _Pairs:
    """Obstacle convex parts against fixed convex pieces, padded for batched numpy.

    For pair p with moving part A (body frame) and fixed piece B (world frame),
    the signed distance lower bound is the largest gap over the edge normals of
    both: gap(n) = min_b n.b - max_a n.a for n an outward normal of A, and
    min_a m.a - max_b m.b for m an outward normal of B.
    """

    def __init__(self, parts: Sequence[_Convex], pieces: Sequence[_Convex], pair_index):
        va = max(len(parts[i].vertices) for i, _ in pair_index)
        vb = max(len(pieces[j].vertices) for _, j in pair_index)
        P = len(pair_index)
        self.A = np.empty((P, va, 2))
        self.An = np.empty((P, va, 2))
        self.B = np.empty((P, vb, 2))
        self.Bn = np.empty((P, vb, 2))
        for p, (i, j) in enumerate(pair_index):
            # Padding repeats the first vertex / normal: supports and gaps are unchanged.
            self.A[p] = _pad(parts[i].vertices, va)
            self.An[p] = _pad(parts[i].normals, va)
            self.B[p] = _pad(pieces[j].vertices, vb)
            self.Bn[p] = _pad(pieces[j].normals, vb)
        self.Bt = self.B.transpose(0, 2, 1).copy()  # (P, 2, Vb)
        self.NB = -self.Bn  # (P, Vb, 2) fixed axes: the inward normals of B
        self.va = va
        self.rows = np.arange(P)

    def __len__(self) -> int:
        return len(self.rows)

    def min_distance_at(self, thetas: np.ndarray, c: np.ndarray) -> np.ndarray:
        """The smallest bound over all pairs with A turned to each of ``thetas`` (M,)."""
        return _min_distance_at(self, thetas, c)

    def distance(self, R: np.ndarray, c: np.ndarray, grad: bool = True):
        """Signed distance lower bounds (P,) and their gradients (P, 3) in (dx, dy, dtheta).

        Over all axes n (A's outward normals, turning with A, then B's inward
        normals, fixed): gap(n) = min_b n.b - max_a n.a; the bound is the largest.
        """
        rows = self.rows
        A = self.A @ R.T + c  # (P, Va, 2)
        N = np.concatenate([self.An @ R.T, self.NB], axis=1)  # (P, K, 2)
        projB = N @ self.Bt  # (P, K, Vb)
        projA = N @ A.transpose(0, 2, 1)  # (P, K, Va)
        ib = projB.argmin(axis=2)  # (P, K)
        ia = projA.argmax(axis=2)
        # (argmin and a gather: faster than min() over a short last axis)
        gap = (
            np.take_along_axis(projB, ib[..., None], 2)[..., 0]
            - np.take_along_axis(projA, ia[..., None], 2)[..., 0]
        )  # (P, K)
        k = gap.argmax(axis=1)
        sd = gap[rows, k]
        if not grad:
            return sd, None
        n = N[rows, k]  # (P, 2)
        b_star = self.B[rows, ib[rows, k]]
        a_star = A[rows, ia[rows, k]]
        g = np.empty((len(rows), 3))
        g[:, :2] = -n
        # A turning axis: d gap / d theta = (J n).(b* - c); a fixed one: -n . J (a* - c).
        turning = -n[:, 1] * (b_star[:, 0] - c[0]) + n[:, 0] * (b_star[:, 1] - c[1])
        fixed = -(-n[:, 0] * (a_star[:, 1] - c[1]) + n[:, 1] * (a_star[:, 0] - c[0]))
        g[:, 2] = np.where(k < self.va, turning, fixed)
        return sd, g


def _min_distance_at(pairs: _Pairs, thetas: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The smallest signed distance bound over all pairs, for A turned to each of thetas (M,)."""
    cos, sin = np.cos(thetas), np.sin(thetas)
    R = np.stack([np.stack([cos, -sin], -1), np.stack([sin, cos], -1)], -2)  # (M, 2, 2)
    A = np.einsum("mij,pvj->mpvi", R, pairs.A) + c  # (M, P, Va, 2)
    nA = np.einsum("mij,pvj->mpvi", R, pairs.An)
    NB = np.broadcast_to(pairs.NB, (len(thetas), *pairs.NB.shape))
    N = np.concatenate([nA, NB], axis=2)  # (M, P, K, 2)
    gap = (N @ pairs.Bt[None]).min(axis=3) - (N @ A.swapaxes(-1, -2)).max(axis=3)  # (M, P, K)
    return gap.max(axis=2).min(axis=1)


def _pad(array: np.ndarray, size: int) -> np.ndarray:
    if len(array) == size:
        return array
    return np.vstack([array, np.repeat(array[:1], size - len(array), axis=0)])


def _rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


# --------------------------------------------------------------------------- the stage


@dataclass
class _Scene:
    """Everything an obstacle must avoid, with spatial indexes."""

    world: World
    pieces: list[BaseGeometry]
    piece_tree: shapely.STRtree
    piece_convex: dict[int, _Convex]
    poses: np.ndarray  # (N, 3) robot poses, for the away-from-path direction
    current: dict[str, Pose]  # obstacle id -> current pose
    pending: set[str]  # obstacles that still move later: not in the way yet
    bounds_box: BaseGeometry
    footprints: list[ShapelyPolygon] = field(default_factory=list)  # current, per obstacle
    index: dict[str, int] = field(default_factory=dict)  # obstacle id -> world index
    _tree: shapely.STRtree | None = None
    steps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    shared: dict[str, Any] = field(default_factory=dict)  # lazy results kept across attempts

    def coarse(self) -> tuple[list[BaseGeometry], shapely.STRtree, list[np.ndarray]]:
        """Merged pieces (``MERGE_SLACK``), their tree and vertices (computed once)."""
        if "coarse" not in self.shared:
            merged, _ = _merge_pieces(self.pieces, self.steps, MERGE_SLACK)
            self.shared["coarse"] = (
                merged,
                shapely.STRtree(merged),
                [_polygon_convex(p).vertices for p in merged],
            )
        return self.shared["coarse"]

    def sweep_union(self) -> BaseGeometry:
        """The union of the fine pieces: the swept area (computed once)."""
        if "union" not in self.shared:
            self.shared["union"] = shapely.union_all(self.pieces)
        return self.shared["union"]

    def __post_init__(self) -> None:
        self.footprints = [_footprint(o.shape, self.current[o.id]) for o in self.world.obstacles]
        self.index = {o.id: k for k, o in enumerate(self.world.obstacles)}

    def convex_piece(self, j: int) -> _Convex:
        if j not in self.piece_convex:
            self.piece_convex[j] = _polygon_convex(self.pieces[j])
        return self.piece_convex[j]

    def move(self, obstacle_id: str, pose: Pose) -> None:
        k = self.index[obstacle_id]
        self.current[obstacle_id] = pose
        self.footprints[k] = _footprint(self.world.obstacles[k].shape, pose)
        self._tree = None

    def blockers_near(self, geometry: BaseGeometry, distance: float, exclude: str) -> list[int]:
        """Indexes (into world.obstacles) of obstacles in the way, within ``distance``.

        In the way: every obstacle but ``exclude`` and the pending ones.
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
            if obstacles[k].id != exclude and obstacles[k].id not in self.pending
        )


def run_displacement_stage(
    world: World,
    poses: np.ndarray,
    *,
    cancel: Cancel | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> DisplacementResult:
    """Displace every movable obstacle the swept trajectory overlaps, as little as possible.

    Args:
        world: the world, obstacles at their original poses.
        poses: dense robot poses (N, 3); the footprint is swept between consecutive poses.
        cancel: checked between obstacles; raises :class:`cdviz.errors.CancelledError`.
        progress: called as ``progress(done, total)`` over the overlapped obstacles.

    Returns:
        The displacements, and (id, reason) for every overlapped obstacle that
        could not be cleared: fixed ones, ones whose ``motion`` or
        ``max_displacement`` cannot clear the path, ones with no free place.
    """
    started = time.perf_counter()
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    pieces, steps = _swept(world.robot.shape, poses)
    tree = shapely.STRtree(pieces)
    # Which obstacles does the path overlap, and where along it first?
    first_touch: dict[str, int] = {}
    polys = [_footprint(o.shape, o.pose) for o in world.obstacles]
    if polys:
        which, hit = tree.query(polys, predicate="intersects")  # (2, hits)
        areas = shapely.area(
            shapely.intersection(np.asarray(polys, dtype=object)[which], np.asarray(pieces)[hit])
        )
        for k, j, area in zip(which, hit, areas, strict=True):
            oid = world.obstacles[int(k)].id
            if area > OVERLAP_AREA:
                step = int(steps[j])
                first_touch[oid] = min(first_touch.get(oid, step), step)
    overlapped = tuple(o.id for o in world.obstacles if o.id in first_touch)
    fixed_hit = [
        (oid, "fixed obstacle overlapped by the trajectory")
        for oid in overlapped
        if not world.obstacle(oid).movable
    ]
    movable = [oid for oid in overlapped if world.obstacle(oid).movable]
    order = sorted(movable, key=lambda oid: first_touch[oid])

    timings: dict[str, float] = {}
    cpu: dict[str, float] = {}
    done = [0]
    piece_convex: dict[int, _Convex] = {}
    shared: dict[str, Any] = {}

    def tick() -> None:
        if cancel is not None and cancel.cancelled:
            raise CancelledError("displacement stage cancelled")
        if progress is not None:
            progress(min(done[0], len(order)), len(order))

    def new_scene(sequence: list[str]) -> _Scene:
        return _Scene(
            world=world,
            pieces=pieces,
            piece_tree=tree,
            piece_convex=piece_convex,
            poses=poses,
            current={o.id: o.pose for o in world.obstacles},
            pending=set(sequence),
            bounds_box=shapely.box(*world.bounds),
            steps=steps,
            shared=shared,
        )

    def attempt(sequence: list[str]):
        scene = new_scene(sequence)
        placed: list[Displacement] = []
        failed: list[tuple[str, str]] = []
        for oid in sequence:
            tick()
            t0, c0 = time.perf_counter(), time.process_time()
            obstacle = world.obstacle(oid)
            scene.pending.discard(oid)
            pose, reason = _place(scene, obstacle)
            timings[oid] = timings.get(oid, 0.0) + 1e3 * (time.perf_counter() - t0)
            cpu[oid] = cpu.get(oid, 0.0) + 1e3 * (time.process_time() - c0)
            if pose is None:
                failed.append((oid, reason))
            else:
                scene.move(oid, pose)
                placed.append(_displacement(obstacle, pose))
            done[0] += 1
        return placed, failed

    # What the obstacles share, built up front so per-obstacle times are their own.
    setup_scene = new_scene([])
    shapes = [world.obstacle(oid) for oid in order]
    if any(isinstance(o.shape, Circle) for o in shapes):
        setup_scene.sweep_union()
    if any(not isinstance(o.shape, Circle) for o in shapes):
        setup_scene.coarse()
    setup_s = time.perf_counter() - started

    placed, failed = attempt(order)
    if failed and len(order) > 1:
        # Another order: the obstacles that failed go first, before others take their room.
        failed_ids = [oid for oid, _ in failed]
        retry_order = failed_ids + [oid for oid in order if oid not in failed_ids]
        placed2, failed2 = attempt(retry_order)
        total = sum(d.distance for d in placed)
        total2 = sum(d.distance for d in placed2)
        if (len(failed2), total2) < (len(failed), total):
            placed, failed = placed2, failed2
    tick()
    return DisplacementResult(
        displacements=tuple(placed),
        unresolved=tuple(fixed_hit + failed),
        elapsed_s=time.perf_counter() - started,
        per_obstacle_ms=tuple(timings[oid] for oid in order),
        timed_ids=tuple(order),
        overlapped=overlapped,
        setup_s=setup_s,
        per_obstacle_cpu_ms=tuple(cpu[oid] for oid in order),
    )


def _displacement(obstacle: Obstacle, pose: Pose) -> Displacement:
    a = obstacle.pose
    return Displacement(
        id=obstacle.id,
        from_pose=a,
        to_pose=pose,
        distance=math.hypot(pose[0] - a[0], pose[1] - a[1]),
        rotation=abs(wrap_angle(pose[2] - a[2])),
    )


def _place(scene: _Scene, obstacle: Obstacle) -> tuple[Pose | None, str]:
    if isinstance(obstacle.shape, Circle):
        return _place_circle(scene, obstacle)
    return _place_polygon(scene, obstacle)


def _violations(scene: _Scene, obstacle: Obstacle, pose: Pose) -> tuple[list[int], list[str], bool]:
    """Exact shapely check at a pose: violated piece indexes, blocking ids, out of bounds."""
    poly = _footprint(obstacle.shape, pose)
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


# --------------------------------------------------------------------------- circles


def _place_circle(scene: _Scene, obstacle: Obstacle) -> tuple[Pose | None, str]:
    shape = obstacle.shape
    assert isinstance(shape, Circle)
    if obstacle.motion == "rotate":
        return None, "a circle that may only rotate cannot clear the path"
    x0, y0, theta0 = obstacle.pose
    centre = Point(x0, y0)
    # The checks use the circle's circumscribed polygon; grow by its circumradius,
    # plus the margin, circumscribed again by the buffer's own segments.
    r_poly = shape.radius / math.cos(math.pi / CIRCLE_SEGMENTS)
    r_eff = (r_poly + MARGIN) / math.cos(math.pi / (4 * CIRCLE_QUAD_SEGS))
    xmin, ymin, xmax, ymax = scene.world.bounds
    inner = r_poly + 1e-6
    if xmax - xmin <= 2 * inner or ymax - ymin <= 2 * inner:
        return None, "the circle does not fit inside the world bounds"
    inside = shapely.box(xmin + inner, ymin + inner, xmax - inner, ymax - inner)
    limit = (
        obstacle.max_displacement
        if obstacle.max_displacement is not None
        else math.hypot(xmax - xmin, ymax - ymin)
    )
    radius = min(limit, shape.radius + 2 * scene.world.robot.shape.extent + 0.5)
    while True:
        window = centre.buffer(radius, quad_segs=16)  # inscribed: stays within the limit
        # What lies within reach of the window; clipping further out cannot change it.
        reach = radius + r_eff + 0.01
        near = [
            shapely.clip_by_rect(
                scene.sweep_union(), x0 - reach, y0 - reach, x0 + reach, y0 + reach
            )
        ]
        near += [scene.footprints[k] for k in scene.blockers_near(centre, reach, obstacle.id)]
        forbidden = shapely.union_all(near).buffer(r_eff, quad_segs=CIRCLE_QUAD_SEGS)
        allowed = window.intersection(inside).difference(forbidden)
        if not allowed.is_empty and allowed.area > 0:
            break
        if radius >= limit:
            if obstacle.max_displacement is not None:
                return None, (
                    f"no place clear of the path within max_displacement "
                    f"{obstacle.max_displacement:g} m"
                )
            return None, "no free place for it in the world"
        radius = min(limit, 2 * radius)
    target = shapely.shortest_line(allowed, centre).coords[0]
    pose: Pose = (float(target[0]), float(target[1]), theta0)
    bad_pieces, bad_ids, outside = _violations(scene, obstacle, pose)
    if bad_pieces or bad_ids or outside:
        return None, "placement failed the exact check (numerical trouble)"
    return pose, ""


# --------------------------------------------------------------------------- polygons


_MOTION_AXES = {"rigid": (0, 1, 2), "translate": (0, 1), "rotate": (2,)}


class _PolygonProblem:
    """The NLP of one polygon obstacle against a set of convex pieces."""

    def __init__(self, scene: _Scene, obstacle: Obstacle):
        self.scene = scene
        self.obstacle = obstacle
        self.axes = _MOTION_AXES[obstacle.motion]
        x0, y0, theta0 = obstacle.pose
        self.c0 = np.array([x0, y0])
        self.theta0 = theta0
        self.parts = [_convex(p) for p in _merged_parts(obstacle.shape)]
        self.q = _body(obstacle.shape) @ _rot(theta0).T  # (V, 2) world offsets
        self.body = _body(obstacle.shape)
        self.n_vertices = len(self.q)
        self.q_sum = self.q.sum(axis=0)
        self.q_norm = float(np.sum(self.q**2))
        self.blocker_convex: dict[int, list[_Convex]] = {}  # world obstacle index -> parts
        # Bound constraints only near the bounds (or once a result leaves them).
        xmin, ymin, xmax, ymax = scene.world.bounds
        room = min(x0 - xmin, xmax - x0, y0 - ymin, ymax - y0)
        reach = 2 * obstacle.shape.extent + 2 * scene.world.robot.shape.extent + 0.5
        self.use_bounds = room < reach
        self.no_clear_turn = False  # set by rotation_starts
        self._bounds_rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    # pose helpers ---------------------------------------------------------
    def full(self, z: np.ndarray) -> np.ndarray:
        t = np.zeros(3)
        t[list(self.axes)] = z
        return t

    def pose(self, z: np.ndarray) -> Pose:
        t = self.full(z)
        return (float(self.c0[0] + t[0]), float(self.c0[1] + t[1]), float(self.theta0 + t[2]))

    def polygon(self, t: np.ndarray) -> ShapelyPolygon:
        return _footprint(
            self.obstacle.shape, (self.c0[0] + t[0], self.c0[1] + t[1], self.theta0 + t[2])
        )

    # candidate pieces -------------------------------------------------------
    def pieces_near(self, geometry: BaseGeometry, distance: float) -> tuple[set[int], set[int]]:
        robot = {
            int(j)
            for j in self.scene.piece_tree.query(geometry, predicate="dwithin", distance=distance)
        }
        others = set(self.scene.blockers_near(geometry, distance, self.obstacle.id))
        return robot, others

    def build_pairs(self, robot: set[int], others: set[int]) -> _Pairs | None:
        convex: list[_Convex] = [self.scene.convex_piece(j) for j in sorted(robot)]
        for k in sorted(others):
            if k not in self.blocker_convex:
                o = self.scene.world.obstacles[k]
                pose = self.scene.current[o.id]
                self.blocker_convex[k] = [
                    _convex(transform_points(p, pose)) for p in _merged_parts(o.shape)
                ]
            convex.extend(self.blocker_convex[k])
        if not convex:
            return None
        index = [(i, j) for i in range(len(self.parts)) for j in range(len(convex))]
        return _Pairs(self.parts, convex, index)

    # objective and constraints --------------------------------------------
    def objective(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        """Summed squared vertex displacement and its gradient.

        With e_k = d + (R - I) q_k over the V vertices: sum |e_k|^2 =
        V |d|^2 + 2 d.(R - I) S + 2 Q (1 - cos dtheta), S = sum q_k, Q = sum |q_k|^2.
        """
        t = self.full(z)
        c, s = math.cos(t[2]), math.sin(t[2])
        Sx, Sy = self.q_sum
        rs = (c * Sx - s * Sy - Sx, s * Sx + c * Sy - Sy)  # (R - I) S
        dx, dy = t[0], t[1]
        value = (
            self.n_vertices * (dx * dx + dy * dy)
            + 2 * (dx * rs[0] + dy * rs[1])
            + 2 * self.q_norm * (1 - c)
        )
        jrs = (-(s * Sx + c * Sy), c * Sx - s * Sy)  # J R S
        grad = np.array(
            [
                2 * self.n_vertices * dx + 2 * rs[0],
                2 * self.n_vertices * dy + 2 * rs[1],
                2 * (dx * jrs[0] + dy * jrs[1]) + 2 * self.q_norm * s,
            ]
        )
        return float(value), grad[list(self.axes)]

    def constraints(self, z: np.ndarray, pairs: _Pairs | None) -> tuple[np.ndarray, np.ndarray]:
        """Values (>= 0 when feasible) and Jacobian (m, nz)."""
        t = self.full(z)
        theta = self.theta0 + t[2]
        R = _rot(theta)
        c = self.c0 + t[:2]
        values: list[np.ndarray] = []
        jac: list[np.ndarray] = []
        if pairs is not None:
            sd, g = pairs.distance(R, c)
            values.append(sd - MARGIN)
            jac.append(g)
        if self.use_bounds:
            # World bounds on every vertex: x - xmin, xmax - x, y - ymin, ymax - y >= 0,
            # as sign * (vertex coordinate) + offset, rows in that order.
            if self._bounds_rows is None:
                xmin, ymin, xmax, ymax = self.scene.world.bounds
                V = len(self.body)
                sign = np.repeat([1.0, -1.0, 1.0, -1.0], V)
                offset = np.repeat([-xmin, xmax, -ymin, ymax], V)
                jb = np.zeros((4 * V, 3))
                jb[: 2 * V, 0] = sign[: 2 * V]
                jb[2 * V :, 1] = sign[2 * V :]
                self._bounds_rows = (sign, offset, jb)
            sign, offset, jb = self._bounds_rows
            w = self.body @ R.T  # (V, 2) vertex offsets from the centre
            verts = w + c
            values.append(
                sign * np.concatenate([verts[:, 0], verts[:, 0], verts[:, 1], verts[:, 1]]) + offset
            )
            jb = jb.copy()
            # d x / d theta = -w_y, d y / d theta = w_x
            jb[:, 2] = sign * np.concatenate([-w[:, 1], -w[:, 1], w[:, 0], w[:, 0]])
            jac.append(jb)
        limit = self.obstacle.max_displacement
        if limit is not None and self.obstacle.motion != "rotate":
            values.append(np.array([limit**2 - t[0] ** 2 - t[1] ** 2]))
            jac.append(np.array([[-2 * t[0], -2 * t[1], 0.0]]))
        if not values:  # nothing near: a constraint that always holds keeps SLSQP happy
            values, jac = [np.ones(1)], [np.zeros((1, 3))]
        return np.concatenate(values), np.vstack(jac)[:, list(self.axes)]

    def solve(self, z0: np.ndarray, pairs: _Pairs | None) -> np.ndarray:
        """SLSQP from z0; at most ``SLSQP_EVALUATIONS`` constraint evaluations.

        The separating-axis bound is not smooth where its axis switches, and
        there SLSQP's line search can spend a hundred evaluations for nothing; a
        run out of budget returns the best (least objective) feasible point it
        evaluated, else the least violating one.
        """
        cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        best: list[Any] = [math.inf, math.inf, np.asarray(z0, dtype=float)]  # violation, f, z
        count = [0]

        def evaluate(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = z.tobytes()
            if key not in cache:
                if count[0] >= SLSQP_EVALUATIONS:
                    raise _OutOfBudget
                count[0] += 1
                cache.clear()
                values = self.constraints(z, pairs)
                cache[key] = values
                violation = max(0.0, -float(np.min(values[0])))
                f = self.objective(z)[0]
                if (violation, f) < (best[0], best[1]) or (best[0] > 0 and violation < best[0]):
                    best[:] = [violation, f, np.array(z, dtype=float)]
            return cache[key]

        try:
            result = minimize(
                self.objective,
                z0,
                jac=True,
                method="SLSQP",
                constraints=[
                    {
                        "type": "ineq",
                        "fun": lambda z: evaluate(z)[0],
                        "jac": lambda z: evaluate(z)[1],
                    }
                ],
                options={"maxiter": SLSQP_ITERATIONS, "ftol": 1e-10},
            )
        except _OutOfBudget:
            return np.asarray(best[2], dtype=float)
        return np.asarray(result.x, dtype=float)

    # starts -----------------------------------------------------------------
    def push(
        self, direction: np.ndarray, dtheta: float = 0.0, base: np.ndarray | None = None
    ) -> np.ndarray:
        """The paper's Delta start: from ``base`` (dx, dy) turned by ``dtheta``, the shift
        along ``direction`` that clears the path pieces; returns (dx, dy, dtheta)."""
        start = np.zeros(2) if base is None else np.asarray(base, dtype=float)
        shift = 0.0
        R = _rot(self.theta0 + dtheta)
        for _ in range(8):
            t = np.array([*(start + direction * shift), dtheta])
            poly = self.polygon(t)
            hits = [
                int(j)
                for j in self.scene.piece_tree.query(poly, predicate="dwithin", distance=MARGIN)
            ]
            if not hits:
                break
            a = self.body @ R.T + self.c0 + t[:2]
            lo_a = float(np.min(a @ direction))
            extra = max(
                float(np.max(self.scene.convex_piece(j).vertices @ direction)) - lo_a for j in hits
            )
            shift += max(extra, 0.0) + 2 * MARGIN
        return np.array([*(start + direction * shift), dtheta])

    def starts(self) -> list[np.ndarray]:
        if self.obstacle.motion == "rotate":
            return self.rotation_starts()
        directions = [np.array(d, dtype=float) for d in ((1, 0), (-1, 0), (0, 1), (0, -1))]
        away = self.away_direction()
        if away is not None:
            directions.append(away)
        starts = [self.push(d) for d in directions]
        return [s[list(self.axes)] for s in starts]

    def away_direction(self) -> np.ndarray | None:
        """Unit vector from the nearest robot pose to the obstacle centre."""
        xy = self.scene.poses[:, :2]
        delta = self.c0 - xy
        dist = np.linalg.norm(delta, axis=1)
        k = int(np.argmin(dist))
        if dist[k] > 1e-6:
            return delta[k] / dist[k]
        # On the path: the normal to the path's direction there.
        lo, hi = max(0, k - 1), min(len(xy) - 1, k + 1)
        tangent = xy[hi] - xy[lo]
        norm = float(np.linalg.norm(tangent))
        if norm < 1e-9:
            return None
        return np.array([-tangent[1], tangent[0]]) / norm

    def rotation_starts(self) -> list[np.ndarray]:
        """The smallest turns either way that clear the path pieces (a 2.5 degree scan);
        where no turn does, the most clearing one (the NLP may still find a way)."""
        hull_r = float(np.max(np.linalg.norm(self.body, axis=1)))
        reach = hull_r + MARGIN + 0.05
        # The coarse pieces: fewer, and only starts are chosen here.
        _, coarse_tree, coarse_vertices = self.scene.coarse()
        convex = [
            _convex(coarse_vertices[int(j)])
            for j in coarse_tree.query(Point(self.c0), predicate="dwithin", distance=reach)
        ]
        for k in self.scene.blockers_near(Point(self.c0), reach, self.obstacle.id):
            o = self.scene.world.obstacles[k]
            pose = self.scene.current[o.id]
            convex += [_convex(transform_points(q, pose)) for q in _merged_parts(o.shape)]
        if not convex:
            return [np.zeros(1)]
        pairs = _Pairs(
            self.parts, convex, [(i, j) for i in range(len(self.parts)) for j in range(len(convex))]
        )
        angles = np.deg2rad(np.arange(2.5, 180.1, 2.5))
        starts: list[np.ndarray] = []
        blocked = 0
        for sign in (1.0, -1.0):
            best, best_angle = -math.inf, 0.0
            for chunk in np.array_split(angles, 9):  # small batches: stop at the first clear turn
                clearance = pairs.min_distance_at(self.theta0 + sign * chunk, self.c0)  # (M,)
                ok = np.flatnonzero(clearance >= MARGIN)
                if len(ok):
                    best_angle = float(chunk[ok[0]])
                    break
                k = int(np.argmax(clearance))
                if clearance[k] > best:
                    best, best_angle = float(clearance[k]), float(chunk[k])
            else:
                blocked += 1
            starts.append(np.array([sign * best_angle]))
        self.no_clear_turn = blocked == 2
        return starts


def _translation_optimum(problem: _PolygonProblem, theta: float) -> tuple[np.ndarray | None, str]:
    """The exact least translation (dx, dy) at heading ``theta`` that clears everything.

    Translating A clear of a convex piece B means d outside the Minkowski sum
    B - A, the convex hull of the pairwise vertex differences. The answer is the
    nearest point to the origin outside the union of these (grown by the
    margin), inside the translations that keep A in the bounds and within
    ``max_displacement``. Searched in growing windows.
    """
    scene, obstacle = problem.scene, problem.obstacle
    R = _rot(theta)
    parts = [p.vertices @ R.T + problem.c0 for p in problem.parts]  # world, at d = 0
    body = problem.body @ R.T + problem.c0
    xmin, ymin, xmax, ymax = scene.world.bounds
    lo = np.array([xmin, ymin]) - body.min(axis=0)
    hi = np.array([xmax, ymax]) - body.max(axis=0)
    if np.any(lo > hi):
        return None, "the obstacle does not fit inside the world bounds"
    box = shapely.box(lo[0], lo[1], hi[0], hi[1])
    here = (
        ShapelyPolygon(body)
        if len(problem.parts) == 1
        else problem.polygon(np.array([0.0, 0.0, theta - problem.theta0]))
    )
    limit = obstacle.max_displacement
    diagonal = math.hypot(xmax - xmin, ymax - ymin)
    cap = diagonal if limit is None else limit
    radius = min(cap, obstacle.shape.extent + scene.world.robot.shape.extent + 0.1)
    while True:
        _, others = problem.pieces_near(here, radius + MARGIN)
        _, coarse_tree, coarse_vertices = scene.coarse()
        robot = coarse_tree.query(here, predicate="dwithin", distance=radius + MARGIN)
        convex = [coarse_vertices[int(j)] for j in sorted(robot)]
        for k in sorted(others):
            o = scene.world.obstacles[k]
            pose = scene.current[o.id]
            convex.extend(transform_points(q, pose) for q in _merged_parts(o.shape))
        window = Point(0.0, 0.0).buffer(radius, quad_segs=16).intersection(box)
        if convex:
            sums = [(b[:, None, :] - a[None, :, :]).reshape(-1, 2) for a in parts for b in convex]
            size = max(len(q) for q in sums)
            padded = np.stack([_pad(q, size) for q in sums])
            hulls = shapely.convex_hull(shapely.polygons(padded))  # (as in _swept)
            # Only what reaches into the window can shape the free part of it.
            hulls = hulls[shapely.intersects(hulls, window.buffer(2 * MARGIN))]
            grown = shapely.buffer(hulls, 1.2 * MARGIN, join_style="mitre", mitre_limit=10.0)
            allowed = window.difference(shapely.union_all(grown)) if len(grown) else window
        else:
            allowed = window
        if not allowed.is_empty and allowed.area > 0:
            break
        if radius >= cap:
            if limit is not None:
                return None, f"no place clear of the path within max_displacement {limit:g} m"
            return None, "no free place for it in the world"
        radius = min(cap, 2 * radius)
    d = np.asarray(shapely.shortest_line(allowed, Point(0.0, 0.0)).coords[0], dtype=float)
    return d, ""


def _solve_from(
    problem: _PolygonProblem,
    z0: np.ndarray,
    near: tuple[set[int], set[int]] | None = None,
    bound: float = math.inf,
) -> tuple[np.ndarray | None, str]:
    """SLSQP from z0 with lazily added pieces; the result passes the exact check.

    ``near`` (robot pieces, blocking obstacles) seeds the constraints; without it,
    what is near the start. A result costing more than ``bound`` (a cost already
    reached elsewhere) is given up at once: it cannot win.
    """
    scene, obstacle = problem.scene, problem.obstacle
    # Constraints are generated lazily: what is near (the start, or every pose
    # cheaper than the bound), and whatever the exact check finds the result
    # running into later.
    if near is None:
        moved = problem.polygon(problem.full(z0))
        reach = 0.05 + (0.25 * obstacle.shape.extent if 2 in problem.axes else 0.0)
        robot, others = problem.pieces_near(moved, reach)
    else:
        robot, others = set(near[0]), set(near[1])
    z = z0
    for _ in range(SOLVE_ROUNDS):
        pairs = problem.build_pairs(robot, others)
        z = problem.solve(z, pairs)
        if problem.objective(z)[0] > bound:
            return None, "the optimiser's result costs more than a pose already found"
        pose = problem.pose(z)
        bad_pieces, bad_ids, outside = _violations(scene, obstacle, pose)
        t = problem.full(z)
        limit = obstacle.max_displacement
        over = limit is not None and math.hypot(t[0], t[1]) > limit + 1e-9
        if not (bad_pieces or bad_ids or outside or over):
            return z, ""
        if outside and not problem.use_bounds:
            problem.use_bounds = True  # the bounds matter here after all: add them, re-solve
            continue
        new_robot = set(bad_pieces) - robot
        new_others = {scene.index[i] for i in bad_ids} - others
        if not new_robot and not new_others:
            values, _ = problem.constraints(z, pairs)
            what = "the path" + (f" and obstacles {', '.join(bad_ids)}" if bad_ids else "")
            return None, (
                f"the optimiser found no pose clear of {what}"
                + (" inside the bounds" if outside else "")
                + (f" within max_displacement {limit:g} m" if over else "")
                + f" (constraint violation {max(0.0, -float(np.min(values))):.3g})"
            )
        robot |= new_robot
        others |= new_others
    return None, "the optimiser kept running into new path pieces"


def _place_polygon(scene: _Scene, obstacle: Obstacle) -> tuple[Pose | None, str]:
    problem = _PolygonProblem(scene, obstacle)
    candidates: list[np.ndarray] = []
    reasons: list[str] = []
    if obstacle.motion in ("translate", "rigid"):
        d, reason = _translation_optimum(problem, problem.theta0)
        if d is not None:
            z = np.array([d[0], d[1], 0.0])[list(problem.axes)]
            bad_pieces, bad_ids, outside = _violations(scene, obstacle, problem.pose(z))
            if not (bad_pieces or bad_ids or outside):
                candidates.append(z)
        else:
            reasons.append(reason)
    if obstacle.motion == "rigid":
        # Let it turn too: from the best translation, and from the paper's push away
        # from the path (which may find the other side).
        starts = list(candidates)
        away = problem.away_direction()
        for T in candidates[:1]:
            # The best translation turned a little either way, pushed clear along the
            # translation: reaches the rotated optima a polish from T alone misses.
            norm = float(np.linalg.norm(T[:2]))
            u = T[:2] / norm if norm > 1e-9 else away
            if u is not None:
                starts += [problem.push(u, turn, T[:2]) for turn in ROTATED_STARTS]
        if away is not None:
            push = problem.push(away)
            # Worth a solve unless it starts far worse than the best translation.
            best_cost = min((problem.objective(z)[0] for z in candidates), default=math.inf)
            if problem.objective(push)[0] <= PUSH_START_RATIO * best_cost:
                starts.append(push)
        # A start whose result costs more than the best translation cannot win: it
        # stops there instead of adding pieces and solving again.
        bound = problem.objective(candidates[0])[0] if candidates else math.inf
        solved_any = False
        for z0 in starts:
            solved, reason = _solve_from(problem, z0, None, bound * (1 + 1e-9) + 1e-12)
            if solved is not None:
                candidates.append(solved)
                solved_any = True
            else:
                reasons.append(reason)
        if solved_any and POLISH:
            best = min(candidates, key=lambda z: problem.objective(z)[0])
            fine = problem.pieces_near(problem.polygon(problem.full(best)), 0.05)
            polished, _ = _solve_from(problem, best, fine, problem.objective(best)[0])
            if polished is not None:
                candidates.append(polished)
    elif obstacle.motion == "rotate":
        for z0 in problem.rotation_starts():
            solved, reason = _solve_from(problem, z0)
            if solved is not None:
                candidates.append(solved)
            else:
                reasons.append(reason)
        if not candidates and problem.no_clear_turn:
            reasons.insert(
                0,
                "no turn about its pose origin clears the path (a 2.5 degree scan found "
                "none either way, nor did the optimiser)",
            )
    elif not candidates:
        # translate: the exact answer failed its check (numerics); fall back to the NLP.
        for z0 in problem.starts():
            solved, reason = _solve_from(problem, z0)
            if solved is not None:
                candidates.append(solved)
                break
            reasons.append(reason)
    if not candidates:
        return None, reasons[0] if reasons else "the optimiser found no pose clear of the path"
    best = min(candidates, key=lambda z: problem.objective(z)[0])
    return problem.pose(best), ""


__all__ = [
    "MARGIN",
    "Displacement",
    "DisplacementResult",
    "run_displacement_stage",
    "swept_pieces",
]
