"""Stage 2: the least displacement of each obstacle the trajectory overlaps.

The robot's dense poses (N, 3) are swept between consecutive poses into convex
pieces (the same construction as :func:`cdviz.geometry.swept_footprint`).
Every movable obstacle whose exact footprint overlaps a piece is moved, one at
a time, to the nearest pose (in its allowed ``motion``, within its
``max_displacement``) that clears every piece, stays in the world bounds and
overlaps no other obstacle at its current pose (fixed ones, ones already
placed, ones the path does not touch). Obstacles still waiting their turn are
not in the way: they move later and then avoid the ones placed before them.

- **Circles** get the exact optimum: the nearest point to the centre outside
  the forbidden region (pieces and other obstacles grown by the radius),
  computed with shapely on a circumscribed buffer, so the answer is at most
  about 0.1 % of the radius plus the clearance margin from the true optimum
  and never infeasible.
- **Polygons** (boxes, polygons) solve a small NLP over a rigid pose change
  ``(dx, dy, dtheta)`` (or its ``translate`` / ``rotate`` subset): minimise the
  summed squared vertex displacement (the paper's objective) subject to a
  separating-axis signed distance >= the margin from each nearby convex piece,
  with analytic gradients, by SLSQP. Starts are the paper's Delta pushes along
  +x, -x, +y, -y and away from the path (rotations for ``rotate``); the best
  feasible result wins. Each result is checked with shapely against all
  pieces; pieces it still violates are added and the NLP re-solved.

The separating-axis distance is a lower bound of the true distance between
separated convex polygons, so its constraint is conservative.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import shapely
from scipy.optimize import minimize
from shapely.geometry import MultiPoint, Point
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry.base import BaseGeometry

from cdviz.errors import CancelledError
from cdviz.geometry import body_vertices, convex_parts, footprint, transform_points, wrap_angle
from cdviz.world import CIRCLE_SEGMENTS, Circle, Obstacle, Pose, Shape, World

MARGIN = 1e-3
"""Clearance left between a displaced obstacle and anything it must avoid [m]."""
OVERLAP_AREA = 1e-9
"""An obstacle whose footprint overlaps the swept path by more than this is displaced [m^2]."""
CIRCLE_QUAD_SEGS = 16
"""Segments per quarter circle of the buffers that place circles."""
MAX_ANGLE = 0.05
"""Largest turn of one swept piece [rad] (as :func:`cdviz.geometry.swept_footprint`)."""
MERGE_SLACK = 1e-4
"""Largest area merging a run of consecutive swept pieces may add beyond their union [m^2].

The coarse pieces place circles and find the best translation of polygons;
the fine (unmerged) pieces carry the NLP and every exact check.

On a straight stretch merging adds nothing; on a curve the slack lets a run of
pieces become one hull with a sliver at most ~0.1-0.3 mm wide on the inside of
the bend (conservative: obstacles clear a bit more than the true sweep)."""
SOLVE_ROUNDS = 4
"""Rounds of (solve, shapely check, add violated pieces) per start."""

_OCTAGON = np.array([(math.cos(a), math.sin(a)) for a in np.arange(8) * math.pi / 4]) / math.cos(
    math.pi / 8
)  # circumscribes the unit disk
_J = np.array([[0.0, -1.0], [1.0, 0.0]])  # 90 degree turn: d/dtheta R(theta) = J R(theta)


class Cancel(Protocol):
    """Anything with a ``cancelled`` flag (``cdviz.overlap.CancelToken``)."""

    @property
    def cancelled(self) -> bool: ...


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
    elapsed_s: float
    """Wall time of the whole stage [s]."""
    per_obstacle_ms: tuple[float, ...]
    """Wall time spent on each overlapped movable obstacle [ms], in ``timed_ids`` order."""
    timed_ids: tuple[str, ...] = ()
    """Obstacle ids matching ``per_obstacle_ms``."""
    overlapped: tuple[str, ...] = field(default=())
    """Every obstacle (movable or fixed) the swept path overlapped at its original pose."""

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
    ``slack`` > 0, runs of consecutive pieces are merged into their hull while
    that adds at most ``slack`` [m^2] of area (fewer, coarser, still containing).
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    parts = convex_parts(shape)
    if len(poses) == 1:
        return [ShapelyPolygon(transform_points(p, poses[0])) for p in parts]
    radii = [float(np.max(np.linalg.norm(p, axis=1))) for p in parts]
    pieces: list[BaseGeometry] = []
    for k in range(len(poses) - 1):
        a, b = poses[k], poses[k + 1]
        dtheta = wrap_angle(float(b[2] - a[2]))
        count = max(1, math.ceil(abs(dtheta) / max_angle))
        step = abs(dtheta) / count
        for part, radius in zip(parts, radii, strict=True):
            # geometry.swept_footprint's bound on the stray from the chord, r d^2 / 8,
            # circumscribed the same way, so these pieces contain its result.
            grow = radius * step**2 / 8 / math.cos(math.pi / 8)
            for j in range(count):
                s0, s1 = j / count, (j + 1) / count
                p0 = (a[0] + s0 * (b[0] - a[0]), a[1] + s0 * (b[1] - a[1]), a[2] + s0 * dtheta)
                p1 = (a[0] + s1 * (b[0] - a[0]), a[1] + s1 * (b[1] - a[1]), a[2] + s1 * dtheta)
                points = np.vstack([transform_points(part, p0), transform_points(part, p1)])
                if grow > 0.0:
                    # Hull grown by an octagon circumscribing the sagitta disk: contains
                    # the rounded buffer and keeps few vertices.
                    points = (points[:, None, :] + grow * _OCTAGON[None]).reshape(-1, 2)
                pieces.append(MultiPoint(points).convex_hull)
    return _merge_pieces(pieces, slack) if slack > 0 else pieces


def _merge_pieces(pieces: list[BaseGeometry], slack: float) -> list[BaseGeometry]:
    """Merge runs of consecutive convex pieces whose union is (nearly) convex.

    A straight stretch of the path sweeps pieces whose union is one convex
    polygon; keeping the hull instead of dozens of pieces makes every later
    query cheaper. A merge may add at most ``slack`` [m^2] of area beyond the
    union, so the result still contains every piece (it is conservative).
    """
    merged: list[BaseGeometry] = []
    current: BaseGeometry | None = None
    added = 0.0
    for piece in pieces:
        if current is None:
            current, added = piece, 0.0
            continue
        hull = shapely.convex_hull(shapely.union(current, piece))
        excess = hull.area - (current.area + piece.area - current.intersection(piece).area)
        if added + excess <= slack:
            current, added = hull, added + max(0.0, excess)
        else:
            merged.append(current)
            current, added = piece, 0.0
    if current is not None:
        merged.append(current)
    return merged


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
        self.maxB = (self.Bn @ self.Bt).max(axis=2)  # (P, Vb)
        self.rows = np.arange(P)

    def __len__(self) -> int:
        return len(self.rows)

    def distance(self, R: np.ndarray, c: np.ndarray, grad: bool = True):
        """Signed distance lower bounds (P,) and their gradients (P, 3) in (dx, dy, dtheta)."""
        A = self.A @ R.T + c  # (P, Va, 2)
        nA = self.An @ R.T  # (P, Va, 2)
        At = A.transpose(0, 2, 1)  # (P, 2, Va)
        projB = nA @ self.Bt  # (P, Va, Vb)
        projA = nA @ At  # (P, Va, Va)
        gap_a = projB.min(axis=2) - projA.max(axis=2)  # (P, Va)
        projA_m = self.Bn @ At  # (P, Vb, Va)
        gap_b = projA_m.min(axis=2) - self.maxB  # (P, Vb)
        ka, kb = gap_a.argmax(axis=1), gap_b.argmax(axis=1)
        ga, gb = gap_a[self.rows, ka], gap_b[self.rows, kb]
        sd = np.maximum(ga, gb)
        if not grad:
            return sd, None
        g = np.empty((len(self.rows), 3))
        use_a = ga >= gb
        # Axis from A: n turns with the obstacle; d/dtheta = (J n).(b* - c).
        n = nA[self.rows, ka]  # (P, 2)
        b_star = self.B[self.rows, projB[self.rows, ka].argmin(axis=1)]  # (P, 2)
        jn = n @ _J.T
        ga_grad = np.column_stack([-n[:, 0], -n[:, 1], np.sum(jn * (b_star - c), axis=1)])
        # Axis from B: m fixed; d/dtheta = m . J (a* - c).
        m = self.Bn[self.rows, kb]
        a_star = A[self.rows, projA_m[self.rows, kb].argmin(axis=1)]
        gb_grad = np.column_stack([m[:, 0], m[:, 1], np.sum(m * ((a_star - c) @ _J.T), axis=1)])
        g[use_a] = ga_grad[use_a]
        g[~use_a] = gb_grad[~use_a]
        return sd, g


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
    coarse: list[BaseGeometry]
    coarse_tree: shapely.STRtree
    coarse_vertices: list[np.ndarray]
    poses: np.ndarray  # (N, 3) robot poses, for the away-from-path direction
    current: dict[str, Pose]  # obstacle id -> current pose
    pending: set[str]  # obstacles that still move later: not in the way yet
    bounds_box: BaseGeometry
    footprints: list[ShapelyPolygon] = field(default_factory=list)  # current, per obstacle
    index: dict[str, int] = field(default_factory=dict)  # obstacle id -> world index
    _tree: shapely.STRtree | None = None

    def __post_init__(self) -> None:
        self.footprints = [footprint(o.shape, self.current[o.id]) for o in self.world.obstacles]
        self.index = {o.id: k for k, o in enumerate(self.world.obstacles)}

    def convex_piece(self, j: int) -> _Convex:
        if j not in self.piece_convex:
            self.piece_convex[j] = _polygon_convex(self.pieces[j])
        return self.piece_convex[j]

    def move(self, obstacle_id: str, pose: Pose) -> None:
        k = self.index[obstacle_id]
        self.current[obstacle_id] = pose
        self.footprints[k] = footprint(self.world.obstacles[k].shape, pose)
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
    pieces = swept_pieces(world.robot.shape, poses)
    tree = shapely.STRtree(pieces)
    coarse = _merge_pieces(pieces, MERGE_SLACK)
    coarse_tree = shapely.STRtree(coarse)
    coarse_vertices = [_polygon_convex(p).vertices for p in coarse]
    # Which obstacles does the path overlap, and where along it first?
    first_touch: dict[str, int] = {}
    polys = [footprint(o.shape, o.pose) for o in world.obstacles]
    if polys:
        which, hit = tree.query(polys, predicate="intersects")  # (2, hits)
        areas = shapely.area(
            shapely.intersection(np.asarray(polys, dtype=object)[which], np.asarray(pieces)[hit])
        )
        for k, j, area in zip(which, hit, areas, strict=True):
            oid = world.obstacles[int(k)].id
            if area > OVERLAP_AREA:
                first_touch[oid] = min(first_touch.get(oid, int(j)), int(j))
    overlapped = tuple(o.id for o in world.obstacles if o.id in first_touch)
    fixed_hit = [
        (oid, "fixed obstacle overlapped by the trajectory")
        for oid in overlapped
        if not world.obstacle(oid).movable
    ]
    movable = [oid for oid in overlapped if world.obstacle(oid).movable]
    order = sorted(movable, key=lambda oid: first_touch[oid])

    timings: dict[str, float] = {}
    done = [0]
    piece_convex: dict[int, _Convex] = {}

    def tick() -> None:
        if cancel is not None and cancel.cancelled:
            raise CancelledError("displacement stage cancelled")
        if progress is not None:
            progress(min(done[0], len(order)), len(order))

    def attempt(sequence: list[str]):
        scene = _Scene(
            world=world,
            pieces=pieces,
            piece_tree=tree,
            piece_convex=piece_convex,
            coarse=coarse,
            coarse_tree=coarse_tree,
            coarse_vertices=coarse_vertices,
            poses=poses,
            current={o.id: o.pose for o in world.obstacles},
            pending=set(sequence),
            bounds_box=shapely.box(*world.bounds),
        )
        placed: list[Displacement] = []
        failed: list[tuple[str, str]] = []
        for oid in sequence:
            tick()
            t0 = time.perf_counter()
            obstacle = world.obstacle(oid)
            scene.pending.discard(oid)
            pose, reason = _place(scene, obstacle)
            timings[oid] = timings.get(oid, 0.0) + 1e3 * (time.perf_counter() - t0)
            if pose is None:
                failed.append((oid, reason))
            else:
                scene.move(oid, pose)
                placed.append(_displacement(obstacle, pose))
            done[0] += 1
        return placed, failed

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
    poly = footprint(obstacle.shape, pose)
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
        reach = radius + r_eff
        near = [
            scene.coarse[int(j)]
            for j in scene.coarse_tree.query(centre, predicate="dwithin", distance=reach)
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
        self.parts = [_convex(p) for p in convex_parts(obstacle.shape)]
        self.q = body_vertices(obstacle.shape) @ _rot(theta0).T  # (V, 2) world offsets
        self.body = body_vertices(obstacle.shape)
        self.blocker_convex: dict[int, list[_Convex]] = {}  # world obstacle index -> parts

    # pose helpers ---------------------------------------------------------
    def full(self, z: np.ndarray) -> np.ndarray:
        t = np.zeros(3)
        t[list(self.axes)] = z
        return t

    def pose(self, z: np.ndarray) -> Pose:
        t = self.full(z)
        return (float(self.c0[0] + t[0]), float(self.c0[1] + t[1]), float(self.theta0 + t[2]))

    def polygon(self, t: np.ndarray) -> ShapelyPolygon:
        return footprint(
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
                    _convex(transform_points(p, pose)) for p in convex_parts(o.shape)
                ]
            convex.extend(self.blocker_convex[k])
        if not convex:
            return None
        index = [(i, j) for i in range(len(self.parts)) for j in range(len(convex))]
        return _Pairs(self.parts, convex, index)

    # objective and constraints --------------------------------------------
    def objective(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        t = self.full(z)
        R = _rot(t[2])
        rq = self.q @ R.T  # (V, 2)
        e = t[:2] + rq - self.q  # (V, 2) vertex displacements
        grad = np.array([2 * e[:, 0].sum(), 2 * e[:, 1].sum(), 2 * np.sum(e * (rq @ _J.T))])
        return float(np.sum(e * e)), grad[list(self.axes)]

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
        # World bounds on every vertex.
        xmin, ymin, xmax, ymax = self.scene.world.bounds
        w = self.body @ R.T  # (V, 2) vertex offsets from the centre
        verts = w + c
        jw = w @ _J.T  # d vertex / d theta
        ones, zeros = np.ones(len(w)), np.zeros(len(w))
        values += [verts[:, 0] - xmin, xmax - verts[:, 0], verts[:, 1] - ymin, ymax - verts[:, 1]]
        jac += [
            np.column_stack([ones, zeros, jw[:, 0]]),
            np.column_stack([-ones, zeros, -jw[:, 0]]),
            np.column_stack([zeros, ones, jw[:, 1]]),
            np.column_stack([zeros, -ones, -jw[:, 1]]),
        ]
        limit = self.obstacle.max_displacement
        if limit is not None and self.obstacle.motion != "rotate":
            values.append(np.array([limit**2 - t[0] ** 2 - t[1] ** 2]))
            jac.append(np.array([[-2 * t[0], -2 * t[1], 0.0]]))
        return np.concatenate(values), np.vstack(jac)[:, list(self.axes)]

    def solve(self, z0: np.ndarray, pairs: _Pairs | None) -> np.ndarray:
        cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

        def evaluate(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = z.tobytes()
            if key not in cache:
                cache.clear()
                cache[key] = self.constraints(z, pairs)
            return cache[key]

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
            options={"maxiter": 100, "ftol": 1e-10},
        )
        return np.asarray(result.x, dtype=float)

    # starts -----------------------------------------------------------------
    def push(self, direction: np.ndarray) -> np.ndarray:
        """The paper's Delta start: a shift along ``direction`` that clears the path pieces."""
        shift = 0.0
        for _ in range(8):
            t = np.array([direction[0] * shift, direction[1] * shift, 0.0])
            poly = self.polygon(t)
            hits = [
                int(j)
                for j in self.scene.piece_tree.query(poly, predicate="dwithin", distance=MARGIN)
            ]
            if not hits:
                break
            extra = 0.0
            a = self.body @ _rot(self.theta0).T + self.c0 + t[:2]
            lo_a = float(np.min(a @ direction))
            for j in hits:
                b = self.scene.convex_piece(j).vertices
                extra = max(extra, float(np.max(b @ direction)) - lo_a)
            shift += extra + 2 * MARGIN
        return np.array([direction[0] * shift, direction[1] * shift, 0.0])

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
        """The smallest turns either way that clear the path pieces (a 2.5 degree scan)."""
        hull_r = float(np.max(np.linalg.norm(self.body, axis=1)))
        robot, others = self.pieces_near(Point(self.c0).buffer(hull_r, quad_segs=8), MARGIN)
        pairs = self.build_pairs(robot, others)
        starts: list[np.ndarray] = []
        if pairs is None:
            return [np.zeros(1)]
        angles = np.deg2rad(np.arange(2.5, 180.1, 2.5))
        for sign in (1.0, -1.0):
            for angle in angles:
                sd, _ = pairs.distance(_rot(self.theta0 + sign * angle), self.c0, grad=False)
                if np.min(sd) >= MARGIN:
                    starts.append(np.array([sign * angle]))
                    break
        return starts or [np.array([math.pi / 2]), np.array([-math.pi / 2])]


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
        robot = scene.coarse_tree.query(here, predicate="dwithin", distance=radius + MARGIN)
        convex = [scene.coarse_vertices[int(j)] for j in sorted(robot)]
        for k in sorted(others):
            o = scene.world.obstacles[k]
            pose = scene.current[o.id]
            convex.extend(transform_points(q, pose) for q in convex_parts(o.shape))
        window = Point(0.0, 0.0).buffer(radius, quad_segs=16).intersection(box)
        if convex:
            sums = [(b[:, None, :] - a[None, :, :]).reshape(-1, 2) for a in parts for b in convex]
            size = max(len(q) for q in sums)
            padded = np.stack([_pad(q, size) for q in sums])
            hulls = shapely.convex_hull(shapely.multipoints(padded))
            grown = shapely.buffer(hulls, 1.2 * MARGIN, join_style="mitre", mitre_limit=10.0)
            allowed = window.difference(shapely.union_all(grown))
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


def _solve_from(problem: _PolygonProblem, z0: np.ndarray) -> tuple[np.ndarray | None, str]:
    """SLSQP from z0 with lazily added pieces; the result passes the exact check."""
    scene, obstacle = problem.scene, problem.obstacle
    original = problem.polygon(np.zeros(3))
    moved = problem.polygon(problem.full(z0))
    reach = 0.05 + (0.25 * obstacle.shape.extent if 2 in problem.axes else 0.0)
    robot, others = problem.pieces_near(shapely.union(original, moved), reach)
    z = z0
    for _ in range(SOLVE_ROUNDS):
        pairs = problem.build_pairs(robot, others)
        z = problem.solve(z, pairs)
        pose = problem.pose(z)
        bad_pieces, bad_ids, outside = _violations(scene, obstacle, pose)
        t = problem.full(z)
        limit = obstacle.max_displacement
        over = limit is not None and math.hypot(t[0], t[1]) > limit + 1e-9
        if not (bad_pieces or bad_ids or outside or over):
            return z, ""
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
        if away is not None:
            starts.append(problem.push(away))
        for z0 in starts:
            z, reason = _solve_from(problem, z0)
            if z is not None:
                candidates.append(z)
            else:
                reasons.append(reason)
    elif obstacle.motion == "rotate":
        for z0 in problem.rotation_starts():
            z, reason = _solve_from(problem, z0)
            if z is not None:
                candidates.append(z)
            else:
                reasons.append(reason)
    elif not candidates:
        # translate: the exact answer failed its check (numerics); fall back to the NLP.
        for z0 in problem.starts():
            z, reason = _solve_from(problem, z0)
            if z is not None:
                candidates.append(z)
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
