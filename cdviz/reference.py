"""Global references on a grid: exact MCR and resolution-optimal MCD.

The two-stage planner is local. These solvers give the best answer on a
discretised configuration space, so a user can see how far a local plan is
from it.

**The discretisation.** A grid over x and y with spacing ``resolution``,
aligned so the start is a node, and for a non-circular robot ``headings``
evenly spaced headings starting at the start heading. Edges join the 8
neighbours in x, y at one heading (straight translations) and neighbouring
headings at one x, y (turns in place); the goal joins the grid nodes within
1.5 steps by a straight move then a turn in place, checked with shapely.

**What a node and an edge carry.** The set of *items* the robot's footprint
overlaps there. For MCR an item is a movable obstacle; for MCD an item is one
candidate pose of one movable obstacle. The footprint is the shapely footprint
the verification uses (circles circumscribed by 64-gons), checked through
configuration-space obstacles: a point ``(x, y)`` at heading theta overlaps an
obstacle iff it lies inside the Minkowski sum of the obstacle's convex parts
and the robot's reflected convex parts at theta. Translations are exact
(segment against that sum); turns in place use hulls of the parts at the ends
of short pieces grown by the arc's sagitta plus the sagitta of
:func:`cdviz.geometry.swept_footprint`'s own pieces, so every set is a
superset of what ``swept_footprint`` would report (conservative). A circular
robot is the disk around the displacement stage's 32-gon around the 64-gon
(0.6 % larger than the radius), also conservative. Contact closer than 1e-9 m
is touching, not overlap. Fixed obstacles and the world bounds block nodes and
edges.

**The search.** Labels are (node, item set) with the set a Python int bitset.
Nodes with the same set joined by edges that add nothing are contracted into
one region first, so the search runs over regions. Best-first with dominance
pruning (a label is dropped when its region already holds a label whose set is
a subset), ordered by max(cost, bottleneck bound) where the bottleneck bound of
a region is the least, over its paths to the goal, of the largest single-edge
cost: the first label to reach the goal is optimal on this discretisation
(Hauser's exact MCR). A greedy pass (one label per region, ordered by cost)
runs first and gives an upper bound for pruning and the answer if the exact
search runs out of time; then the smallest key still open is a valid lower
bound. The path's length is not optimised (ties break on fewer region hops).

**MCD.** Each movable obstacle gets a small set of candidate poses: its own
pose (cost 0) and pushes in ``directions`` directions at ``distances``
(rotations for ``motion="rotate"`` obstacles), each kept only if it stays in
bounds, respects ``max_displacement`` and adds no overlap with fixed
obstacles or with other obstacles at their original poses. The label's set
holds every (obstacle, candidate) pair the path so far overlaps; its cost is,
summed over obstacles, the cheapest candidate the path has not ruled out.
So the search minimises, over grid paths and one candidate per obstacle, the
summed displacement distance [m] subject to every obstacle clearing the whole
path at its candidate. It does not model two displaced obstacles landing on
each other (checked afterwards; the next cheapest compatible candidates are
tried) nor displacements off the candidate set.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components
from scipy.spatial import ConvexHull
from shapely.geometry.base import BaseGeometry

from cdviz.errors import CancelledError, CdvizError
from cdviz.geometry import (
    convex_parts,
    footprint,
    swept_footprint,
    transform_points,
    wrap_angle,
)
from cdviz.tolerances import CIRCLE_SEGMENTS, OVERLAP_AREA, SWEPT_MAX_ANGLE
from cdviz.world import Circle, Objective, Obstacle, World

if TYPE_CHECKING:
    from cdviz.plan import Plan

Method = Literal["exact", "greedy"]
CostKind = Literal["weight", "count"]

TURN_SAGITTA = 0.005
"""Turns in place are split into pieces whose arc sagitta is at most this [m]."""
_EPS = 1e-9
_TOUCH = 1e-9
"""Contact closer than this [m] is touching, not overlap (it has no area)."""
_STAGE2_CIRCLE_SIDES = 32
"""Sides of the polygon the displacement stage sweeps for a disk robot."""

# Straight moves at one heading: +x, +y, +x+y, +x-y (edges are undirected).
_DIRECTIONS: tuple[tuple[int, int], ...] = ((1, 0), (0, 1), (1, 1), (1, -1))


# --------------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class ReferenceResult:
    """A reference solution on a grid (exact or greedy, MCR or MCD)."""

    objective: str
    """``mcr`` (fewest / lightest obstacles) or ``mcd`` (least summed displacement)."""
    method: str
    """``exact`` (best-first with dominance) or ``greedy`` (one label per region)."""
    status: str
    """``optimal``, ``time_limit`` (best found, with a lower bound), ``greedy`` or ``infeasible``."""
    message: str
    """One human line."""
    path: np.ndarray
    """Robot poses start .. goal (N, 3); consecutive poses are grid edges; empty if infeasible."""
    obstacle_ids: tuple[str, ...]
    """Movable obstacles the path overlaps (MCR: to remove; MCD: to displace)."""
    cost: float
    """MCR: summed weight (or count); MCD: summed candidate displacement [m]; inf if none."""
    lower_bound: float
    """A proven lower bound on the optimal cost on this discretisation."""
    optimal: bool
    """Whether ``cost`` is proven optimal on this discretisation."""
    nodes_expanded: int
    """Labels popped and expanded by the searches (greedy plus exact)."""
    labels: int
    """Labels created by the searches."""
    elapsed_s: float
    """Wall time of the whole call [s]."""
    build_s: float
    """Time spent rasterising and contracting the grid [s]."""
    resolution: float
    """Grid spacing in x and y [m]."""
    headings: int
    """Headings per grid point (1 for circular robots)."""
    grid_nodes: int
    """Grid nodes (x, y, heading), blocked ones included."""
    regions: int
    """Regions the search ran over after contraction."""
    cost_kind: str = "weight"
    """MCR: ``weight`` (sum of obstacle weights) or ``count``; MCD: ``distance``."""
    greedy_cost: float = math.inf
    """Cost the greedy pass found (the upper bound the exact search started from)."""
    targets: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    """MCD: (obstacle id, new pose) per displaced obstacle; MCR: ()."""
    conflicts: tuple[tuple[str, str], ...] = ()
    """MCD: pairs of displaced obstacles whose chosen candidates still overlap."""

    @property
    def feasible(self) -> bool:
        return len(self.path) > 0

    @property
    def gap_bound(self) -> float:
        """(cost - lower bound) / lower bound; 0 when optimal, inf when the bound is 0."""
        if self.optimal:
            return 0.0
        if self.lower_bound <= 0:
            return math.inf if self.cost > 0 else 0.0
        return (self.cost - self.lower_bound) / self.lower_bound

    def to_dict(self) -> dict[str, Any]:
        def num(v: float) -> float | None:
            return None if not math.isfinite(v) else float(v)

        return {
            "objective": self.objective,
            "method": self.method,
            "status": self.status,
            "message": self.message,
            "path": np.asarray(self.path).tolist(),
            "obstacle_ids": list(self.obstacle_ids),
            "cost": num(self.cost),
            "cost_kind": self.cost_kind,
            "lower_bound": num(self.lower_bound),
            "optimal": self.optimal,
            "greedy_cost": num(self.greedy_cost),
            "nodes_expanded": self.nodes_expanded,
            "labels": self.labels,
            "elapsed_s": self.elapsed_s,
            "build_s": self.build_s,
            "resolution": self.resolution,
            "headings": self.headings,
            "grid_nodes": self.grid_nodes,
            "regions": self.regions,
            "targets": [[i, list(p)] for i, p in self.targets],
            "conflicts": [list(c) for c in self.conflicts],
        }


# --------------------------------------------------------------------------- grid


@dataclass(frozen=True)
class _Grid:
    xs: np.ndarray  # (NX,)
    ys: np.ndarray  # (NY,)
    thetas: np.ndarray  # (K,)
    h: float

    @property
    def shape(self) -> tuple[int, int, int]:
        return (len(self.thetas), len(self.xs), len(self.ys))

    @property
    def size(self) -> int:
        k, nx, ny = self.shape
        return k * nx * ny

    def pose(self, node: int) -> tuple[float, float, float]:
        k, rest = divmod(int(node), len(self.xs) * len(self.ys))
        i, j = divmod(rest, len(self.ys))
        return (float(self.xs[i]), float(self.ys[j]), float(self.thetas[k]))

    def index_range(self, bounds: Sequence[float], pad: int = 0) -> tuple[int, int, int, int]:
        """Index ranges [i0, i1) x [j0, j1) of grid points inside bounds (minx, miny, maxx, maxy)."""
        i0, i1, j0, j1 = self.virtual_range(bounds, pad)
        return (
            max(0, i0),
            min(len(self.xs), i1),
            max(0, j0),
            min(len(self.ys), j1),
        )

    def virtual_range(self, bounds: Sequence[float], pad: int = 0) -> tuple[int, int, int, int]:
        """Like :meth:`index_range` on the grid extended beyond its ends (not clipped)."""
        x0, y0 = float(self.xs[0]), float(self.ys[0])
        return (
            math.ceil((bounds[0] - x0) / self.h - 1e-9) - pad,
            math.floor((bounds[2] - x0) / self.h + 1e-9) + 1 + pad,
            math.ceil((bounds[1] - y0) / self.h - 1e-9) - pad,
            math.floor((bounds[3] - y0) / self.h + 1e-9) + 1 + pad,
        )


def _make_grid(world: World, resolution: float, headings: int) -> _Grid:
    if not resolution > 0:
        raise CdvizError(f"resolution must be > 0 [m], got {resolution}")
    if headings < 1 or headings == 2:
        raise CdvizError(f"headings must be 1 or >= 3, got {headings}")
    xmin, ymin, xmax, ymax = world.bounds
    sx, sy, st = world.robot.start
    i0, i1 = math.ceil((xmin - sx) / resolution), math.floor((xmax - sx) / resolution)
    j0, j1 = math.ceil((ymin - sy) / resolution), math.floor((ymax - sy) / resolution)
    xs = sx + resolution * np.arange(i0, i1 + 1)
    ys = sy + resolution * np.arange(j0, j1 + 1)
    if len(xs) * len(ys) * headings > 20_000_000:
        raise CdvizError(
            f"a grid of {len(xs)} x {len(ys)} x {headings} nodes is too large; "
            "use a coarser resolution or fewer headings"
        )
    thetas = st + 2 * math.pi * np.arange(headings) / headings
    return _Grid(xs=xs, ys=ys, thetas=thetas, h=resolution)


# --------------------------------------------------------------------------- c-space geometry


def _circumscribed_radius(shape: Circle) -> float:
    """Radius of a disk holding the shape's 64-gon at any rotation [m]."""
    return shape.radius / math.cos(math.pi / CIRCLE_SEGMENTS) * (1 + 1e-9)


def _hull_ccw(points: np.ndarray) -> np.ndarray:
    """Convex hull vertices (m, 2), counter-clockwise; m >= 3 or a single point."""
    pts = np.unique(np.asarray(points, dtype=float).reshape(-1, 2), axis=0)
    if len(pts) == 1:
        return pts
    return pts[ConvexHull(pts).vertices]


@dataclass(frozen=True)
class _Piece:
    """A convex polygon (or a point) grown by a disk: {p : dist(p, hull) < rho}."""

    verts: np.ndarray  # (m, 2) counter-clockwise, world frame; m == 1 is a point
    rho: float  # [m]; 0 means the open polygon itself


class _Pieces:
    """Pieces stacked for vectorised tests (vertices padded to one count)."""

    def __init__(self, pieces: Sequence[_Piece], grow: float = 0.0):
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
        self.polygon = np.array([len(p.verts) >= 3 for p in pieces])  # (P,)
        lo = self.V.min(axis=1) - self.rho[:, None]
        hi = self.V.max(axis=1) + self.rho[:, None]
        self.bounds = (
            float(lo[:, 0].min()),
            float(lo[:, 1].min()),
            float(hi[:, 0].max()),
            float(hi[:, 1].max()),
        )

    def _dist(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inside flags and distances (n, P) of points (n, 2) to each piece's polygon."""
        rel = pts[:, None, None, :] - self.V[None]  # (n, P, m, 2)
        ex, ey = self.E[..., 0], self.E[..., 1]
        cross = ex * rel[..., 1] - ey * rel[..., 0]  # (n, P, m)
        # Contact within _TOUCH does not count: float noise must not decide touching.
        inside = np.all((cross > _TOUCH * self.len) | ~self.valid, axis=2) & self.polygon
        t = np.clip((rel[..., 0] * ex + rel[..., 1] * ey) / self.L2, 0.0, 1.0)
        d = np.hypot(rel[..., 0] - t * ex, rel[..., 1] - t * ey)
        d = np.where(self.valid, d, np.inf).min(axis=2)
        return inside, d

    def contains(self, pts: np.ndarray) -> np.ndarray:
        """Points (n, 2) strictly inside the union of the pieces."""
        if len(pts) == 0:
            return np.zeros(0, dtype=bool)
        inside, d = self._dist(pts)
        return np.any(inside | (d < self.rho - _TOUCH), axis=1)

    def hits_segments(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Segments p0 -> p1 ((E, 2) each) that meet the closed union (touching counts)."""
        if len(p0) == 0:
            return np.zeros(0, dtype=bool)
        nx, ny = self.E[..., 1], -self.E[..., 0]  # outward normals, counter-clockwise
        r0 = p0[:, None, None, :] - self.V[None]
        r1 = p1[:, None, None, :] - self.V[None]
        s0 = r0[..., 0] * nx + r0[..., 1] * ny
        s1 = r1[..., 0] * nx + r1[..., 1] * ny
        tol = _TOUCH * self.len  # normals are not unit length
        separated = np.any((s0 > -tol) & (s1 > -tol) & self.valid & self.polygon[:, None], axis=2)
        d = p1 - p0  # (E, 2)
        side = -d[:, None, None, 1] * (-r0[..., 0]) + d[:, None, None, 0] * (-r0[..., 1])
        stol = _TOUCH * np.hypot(d[:, 0], d[:, 1])[:, None, None]
        pos = np.all((side > -stol) | ~self.valid, axis=2)
        neg = np.all((side < stol) | ~self.valid, axis=2)
        separated |= pos | neg
        hit = ~separated  # (E, P)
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
        hit |= dist < self.rho - _TOUCH
        return np.any(hit, axis=1)


@dataclass(frozen=True)
class _Item:
    """One obstacle at one pose: what a bit of a node's set stands for."""

    obstacle: Obstacle
    pose: tuple[float, float, float]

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
                hull = _hull_ccw(np.vstack([out[a], out[b]]))
                if abs(_area(hull) - _area(out[a]) - _area(out[b])) <= 1e-9 * max(1.0, _area(hull)):
                    out[a] = hull
                    del out[b]
                    merged = True
                    break
            if merged:
                break
    return out


class _Robot:
    """The robot's footprint as seen from configuration space."""

    def __init__(self, world: World, grid: _Grid):
        self.shape = world.robot.shape
        self.grid = grid
        self.circle = isinstance(self.shape, Circle)
        self.parts = _merge_convex(convex_parts(self.shape))  # body frame, each (n, 2)
        # A disk robot: the disk holding stage 2's coarser polygon around the 64-gon
        # (cdviz.displace.CIRCLE_PIECE_SEGMENTS sides), so stage 2 sees no extra contact.
        self.radius = (
            _circumscribed_radius(self.shape) / math.cos(math.pi / _STAGE2_CIRCLE_SIDES)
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
            self.neg.append([_hull_ccw(-q) for q in self.rotated(t0)])
            turn: list[tuple[np.ndarray, float]] = []
            for m in range(self.turn_pieces):
                a = self.rotated(t0 + dtheta * m / self.turn_pieces)
                b = self.rotated(t0 + dtheta * (m + 1) / self.turn_pieces)
                for qa, qb, grow in zip(a, b, self.turn_grow, strict=True):
                    turn.append((_hull_ccw(-np.vstack([qa, qb])), grow))
            self.neg_turn.append(turn)

    def rotated(self, theta: float) -> list[np.ndarray]:
        c, s = math.cos(theta), math.sin(theta)
        rot = np.array([[c, -s], [s, c]])
        return [p @ rot.T for p in self.parts]

    def cspace(self, item: _Item, k: int, turn: bool = False) -> list[_Piece]:
        """Pieces whose union holds every (x, y) where the robot at heading k overlaps
        the item (``turn``: where turning in place from heading k to k + 1 overlaps)."""
        shape, pose = item.obstacle.shape, item.pose
        centre = np.array(pose[:2], dtype=float)
        if isinstance(shape, Circle):
            rc = _circumscribed_radius(shape)
            if self.circle:
                return [_Piece(centre[None, :], rc + self.radius)]
            if turn:
                return [_Piece(q + centre, rc + g) for q, g in self.neg_turn[k]]
            return [_Piece(q + centre, rc) for q in self.neg[k]]
        parts = [transform_points(p, pose) for p in convex_parts(shape)]
        if self.circle:
            return [_Piece(_hull_ccw(p), self.radius) for p in parts]
        if turn:
            return [
                _Piece(_hull_ccw(p[:, None, :] + q[None, :, :]), g)
                for q, g in self.neg_turn[k]
                for p in parts
            ]
        return [
            _Piece(_hull_ccw(p[:, None, :] + q[None, :, :]), 0.0)
            for q in self.neg[k]
            for p in parts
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


def _rasterise(
    grid: _Grid, pieces: Sequence[_Piece], edges: bool
) -> tuple[tuple[int, int, int, int], np.ndarray, list[tuple[int, int, int]]]:
    """Grid points strictly inside the union of pieces, and the straight edges that
    meet it with neither end inside (thin slivers between grid points).

    Returns the virtual index box [i0, i1) x [j0, j1) (may reach past the grid),
    the (ni, nj) mask over it and the crossing edges as (direction, i, j) of
    their first node. Every other edge's set is the union of its end nodes' sets.
    """
    stack = _Pieces(pieces)
    pad = 1 if edges else 0
    # Virtual indices (the grid extended past its ends), so a raster can be shifted.
    i0, i1, j0, j1 = grid.virtual_range(stack.bounds, pad)
    if i1 <= i0 or j1 <= j0:
        return (i0, i0, j0, j0), np.zeros((0, 0), dtype=bool), []
    gx, gy = np.meshgrid(
        float(grid.xs[0]) + grid.h * np.arange(i0, i1),
        float(grid.ys[0]) + grid.h * np.arange(j0, j1),
        indexing="ij",
    )
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    inside = np.zeros(len(pts), dtype=bool)
    # Chunks keep the (n, P, m) temporaries small on long fixed walls.
    chunk = max(1, 200_000 // (stack.V.shape[0] * stack.V.shape[1]))
    for a in range(0, len(pts), chunk):
        inside[a : a + chunk] = stack.contains(pts[a : a + chunk])
    inside = inside.reshape(gx.shape)
    crossing: list[tuple[int, int, int]] = []
    if edges:
        # An edge meeting a piece has an end within half a diagonal of it.
        grown = _Pieces(pieces, grow=0.75 * grid.h)
        near = np.zeros(len(pts), dtype=bool)
        for a in range(0, len(pts), chunk):
            near[a : a + chunk] = grown.contains(pts[a : a + chunk])
        near = near.reshape(gx.shape) & ~inside
        ni, nj = gx.shape
        for d, (di, dj) in enumerate(_DIRECTIONS):
            ia = np.arange(max(0, -di), ni - max(0, di))
            ja = np.arange(max(0, -dj), nj - max(0, dj))
            if len(ia) == 0 or len(ja) == 0:
                continue
            aa = np.ix_(ia, ja)
            bb = np.ix_(ia + di, ja + dj)
            cand = (near[aa] | near[bb]) & ~inside[aa] & ~inside[bb]
            ci, cj = np.nonzero(cand)
            if len(ci) == 0:
                continue
            ii, jj = ia[ci], ja[cj]
            p0 = np.stack([gx[ii, jj], gy[ii, jj]], axis=1)
            p1 = np.stack([gx[ii + di, jj + dj], gy[ii + di, jj + dj]], axis=1)
            hit = np.zeros(len(p0), dtype=bool)
            for a in range(0, len(p0), chunk):
                hit[a : a + chunk] = stack.hits_segments(p0[a : a + chunk], p1[a : a + chunk])
            crossing.extend(
                (d, int(i) + i0, int(j) + j0) for i, j in zip(ii[hit], jj[hit], strict=True)
            )
    return (i0, i1, j0, j1), inside, crossing


# --------------------------------------------------------------------------- graph


@dataclass
class _Graph:
    """The contracted grid: regions, their item sets and the edges between them."""

    grid: _Grid
    n_items: int
    comp: np.ndarray  # (N,) region of each grid node (-1 blocked)
    comp_mask: list[int]  # item set of each region
    adj: list[list[tuple[int, int, int, int]]]  # region -> (region, extra set, node a, node b)
    intra: Any  # csr adjacency of edges inside regions
    start_node: int
    goal_region: int
    goal_pose: tuple[float, float, float]
    n_regions: int
    build_s: float = 0.0
    node_free: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


def _words(n_items: int) -> int:
    return max(1, (n_items + 63) // 64)


def _to_int(row: np.ndarray) -> int:
    return int.from_bytes(np.ascontiguousarray(row, dtype="<u8").tobytes(), "little")


def _build_graph(
    world: World,
    grid: _Grid,
    items: Sequence[_Item],
    cancel: Callable[[], bool] | None = None,
) -> _Graph:
    """Rasterise the items and the fixed obstacles over the grid; contract into regions."""
    t0 = time.perf_counter()
    robot = _Robot(world, grid)
    K, NX, NY = grid.shape
    N = grid.size
    W = _words(len(items))
    if 2 * N * W * 8 > 4_000_000_000:
        raise CdvizError(
            f"{N} grid nodes x {len(items)} items need {2 * N * W * 8 / 1e9:.1f} GB of bitsets; "
            "use a coarser resolution, fewer headings or fewer MCD candidates"
        )
    node_words = np.zeros((K, NX, NY, W), dtype=np.uint64)
    turn_words = np.zeros((K, NX, NY, W), dtype=np.uint64)
    extras: dict[tuple[int, int], int] = {}  # (direction, node a) -> items crossed, not at ends
    fixed_items = [_Item(o, o.pose) for o in world.fixed]

    # Bounds: the footprint's bounding box inside the world box.
    xmin, ymin, xmax, ymax = world.bounds
    free = np.zeros((K, NX, NY), dtype=bool)
    turn_free = np.zeros((K, NX, NY), dtype=bool)
    for k in range(K):
        for target, turn in ((free, False), (turn_free, True)):
            if turn and K == 1:
                continue
            ox0, oy0, ox1, oy1 = robot.offsets(k, turn)
            okx = (grid.xs + ox0 >= xmin - _EPS) & (grid.xs + ox1 <= xmax + _EPS)
            oky = (grid.ys + oy0 >= ymin - _EPS) & (grid.ys + oy1 <= ymax + _EPS)
            target[k] = okx[:, None] & oky[None, :]
    blocked_edges: set[tuple[int, int]] = set()

    def node_index(k: int, i: int, j: int) -> int:
        return (k * NX + i) * NY + j

    def clip(box: tuple[int, int, int, int], mask: np.ndarray):
        """The part of a virtual raster on the grid: grid slices and mask slice."""
        i0, i1, j0, j1 = box
        a0, a1, b0, b1 = max(0, i0), min(NX, i1), max(0, j0), min(NY, j1)
        if a1 <= a0 or b1 <= b0:
            return None
        return (slice(a0, a1), slice(b0, b1)), mask[a0 - i0 : a1 - i0, b0 - j0 : b1 - j0]

    def on_grid(crossing):
        for d, i, j in crossing:
            if 0 <= i < NX and 0 <= j < NY:
                yield d, i, j

    for k in range(K):
        for item in fixed_items:
            box, inside, crossing = _rasterise(grid, robot.cspace(item, k), True)
            part = clip(box, inside)
            if part is not None:
                free[k][part[0]] &= ~part[1]
            for d, i, j in on_grid(crossing):
                blocked_edges.add((d, node_index(k, i, j)))
            if K > 1:
                box, inside, _ = _rasterise(grid, robot.cspace(item, k, True), False)
                part = clip(box, inside)
                if part is not None:
                    turn_free[k][part[0]] &= ~part[1]
        # Items that are one obstacle shifted by whole grid steps share one raster.
        cache: dict[tuple, tuple] = {}
        for b, item in enumerate(items):
            if cancel is not None and cancel():
                raise CancelledError("reference cancelled while rasterising")
            word, bit = divmod(b, 64)
            # Whole grid steps and the fraction left over: equal fractions, equal rasters.
            fx = (item.pose[0] - grid.xs[0]) / grid.h
            fy = (item.pose[1] - grid.ys[0]) / grid.h
            mi, mj = math.floor(fx + 1e-7), math.floor(fy + 1e-7)
            key = (
                item.obstacle.id,
                round(item.pose[2], 9),
                round(fx - mi, 6),
                round(fy - mj, 6),
            )
            if key in cache:
                (bi, bj), node_r, turn_r = cache[key]
                di_, dj_ = mi - bi, mj - bj
            else:
                node_r = _rasterise(grid, robot.cspace(item, k), True)
                turn_r = _rasterise(grid, robot.cspace(item, k, True), False) if K > 1 else None
                cache[key] = ((mi, mj), node_r, turn_r)
                di_, dj_ = 0, 0
            (i0, i1, j0, j1), inside, crossing = node_r
            part = clip((i0 + di_, i1 + di_, j0 + dj_, j1 + dj_), inside)
            if part is not None:
                node_words[k][part[0] + (word,)] |= part[1].astype(np.uint64) << np.uint64(bit)
            for d, i, j in on_grid((d, i + di_, j + dj_) for d, i, j in crossing):
                key2 = (d, node_index(k, i, j))
                extras[key2] = extras.get(key2, 0) | (1 << b)
            if turn_r is not None:
                (i0, i1, j0, j1), inside, _ = turn_r
                part = clip((i0 + di_, i1 + di_, j0 + dj_, j1 + dj_), inside)
                if part is not None:
                    turn_words[k][part[0] + (word,)] |= part[1].astype(np.uint64) << np.uint64(bit)

    flat_free = free.reshape(N)
    words = node_words.reshape(N, W)
    # Region keys: nodes with equal item sets.
    key_view = np.ascontiguousarray(words).view(np.dtype((np.void, 8 * W))).reshape(N)
    set_key = np.unique(key_view, return_inverse=True)[1].reshape(N)

    idx = np.arange(N).reshape(K, NX, NY)
    edge_a: list[np.ndarray] = []
    edge_b: list[np.ndarray] = []
    for d, (di, dj) in enumerate(_DIRECTIONS):
        ia = slice(max(0, -di), NX - max(0, di))
        ja = slice(max(0, -dj), NY - max(0, dj))
        ib = slice(max(0, -di) + di, NX - max(0, di) + di)
        jb = slice(max(0, -dj) + dj, NY - max(0, dj) + dj)
        ea = idx[:, ia, ja].ravel()
        eb = idx[:, ib, jb].ravel()
        ok = flat_free[ea] & flat_free[eb]
        ea, eb = ea[ok], eb[ok]
        if blocked_edges:
            bl = np.array([n for dd, n in blocked_edges if dd == d], dtype=np.int64)
            if len(bl):
                keep = ~np.isin(ea, bl)
                ea, eb = ea[keep], eb[keep]
        edge_a.append(ea)
        edge_b.append(eb)
    turn_extra_rows = np.zeros((0, W), dtype=np.uint64)
    if K > 1:
        ea = idx.ravel()
        eb = idx[(np.arange(K) + 1) % K].ravel()
        ok = flat_free[ea] & flat_free[eb] & turn_free.reshape(N)
        ea, eb = ea[ok], eb[ok]
        edge_a.append(ea)
        edge_b.append(eb)
        turn_extra_rows = turn_words.reshape(N, W)[ea] & ~(words[ea] | words[eb])
    A = np.concatenate(edge_a)
    B = np.concatenate(edge_b)
    has_extra = np.zeros(len(A), dtype=bool)
    extra_of: dict[int, int] = {}  # edge index -> extra items
    if extras:
        lookup: dict[int, dict[int, int]] = {}
        starts = np.cumsum([0] + [len(x) for x in edge_a])
        for d in range(len(_DIRECTIONS)):
            seg = A[starts[d] : starts[d + 1]]
            pos = {int(n): int(starts[d]) + m for m, n in enumerate(seg)}
            lookup[d] = pos
        for (d, n), m in extras.items():
            e = lookup[d].get(n)
            if e is not None:
                extra = m & ~(_to_int(words[n]) | _to_int(words[B[e]]))
                if extra:
                    has_extra[e] = True
                    extra_of[int(e)] = extra
    if K > 1:
        start_turn = len(A) - len(turn_extra_rows)
        nz = np.nonzero(np.any(turn_extra_rows != 0, axis=1))[0]
        for row in nz.tolist():
            has_extra[start_turn + row] = True
            extra_of[start_turn + row] = _to_int(turn_extra_rows[row])

    intra = (set_key[A] == set_key[B]) & ~has_extra
    graph = coo_matrix(
        (np.ones(int(intra.sum()), dtype=np.int8), (A[intra], B[intra])), shape=(N, N)
    ).tocsr()
    _, comp = connected_components(graph, directed=False)
    comp = comp.astype(np.int64)
    comp[~flat_free] = -1
    # Renumber regions densely over free nodes.
    used, comp_dense = np.unique(comp[flat_free], return_inverse=True)
    comp_full = np.full(N, -1, dtype=np.int64)
    comp_full[flat_free] = comp_dense
    n_regions = len(used)
    rep_node = np.zeros(n_regions, dtype=np.int64)
    rep_node[comp_dense] = np.nonzero(flat_free)[0]
    comp_mask = [_to_int(words[n]) for n in rep_node]

    adj: list[list[tuple[int, int, int, int]]] = [[] for _ in range(n_regions + 1)]
    inter = ~intra
    ia_, ib_ = A[inter], B[inter]
    ca, cb = comp_full[ia_], comp_full[ib_]
    plain = ~has_extra[inter]
    # Plain inter-region edges: one representative per ordered region pair.
    pa = np.concatenate([ca[plain], cb[plain]])
    pb = np.concatenate([cb[plain], ca[plain]])
    na = np.concatenate([ia_[plain], ib_[plain]])
    nb = np.concatenate([ib_[plain], ia_[plain]])
    if len(pa):
        pair = pa * (n_regions + 1) + pb
        _, first = np.unique(pair, return_index=True)
        for m in first:
            adj[int(pa[m])].append((int(pb[m]), 0, int(na[m]), int(nb[m])))
    seen: set[tuple[int, int, int]] = set()
    for edge in np.nonzero(has_extra)[0].tolist():
        extra = extra_of[edge]
        u0, v0 = int(A[edge]), int(B[edge])
        for u, v in ((u0, v0), (v0, u0)):
            triple = (int(comp_full[u]), int(comp_full[v]), extra)
            if triple not in seen:
                seen.add(triple)
                adj[triple[0]].append((triple[1], extra, u, v))

    # The goal joins nearby grid nodes by one straight swept motion, checked with shapely.
    goal = tuple(float(v) for v in world.robot.goal)
    goal_region = n_regions
    item_geoms = [item.geometry for item in items]
    tree = shapely.STRtree(item_geoms) if item_geoms else None
    fixed_geoms = [footprint(o.shape, o.pose) for o in world.fixed]
    box = shapely.box(*world.bounds).buffer(1e-9)
    gi0, gi1, gj0, gj1 = grid.index_range(
        (
            goal[0] - 1.5 * grid.h,
            goal[1] - 1.5 * grid.h,
            goal[0] + 1.5 * grid.h,
            goal[1] + 1.5 * grid.h,
        )
    )
    if K == 1:
        ks = [0]
    else:
        rel = np.array([wrap_angle(float(t) - goal[2]) for t in grid.thetas])
        ks = list(np.argsort(np.abs(rel))[:2])
    for k in ks:
        for i in range(gi0, gi1):
            for j in range(gj0, gj1):
                n = node_index(int(k), i, j)
                if not flat_free[n]:
                    continue
                # Translate at the node's heading, then turn in place at the goal.
                here = grid.pose(n)
                mid = (goal[0], goal[1], here[2])
                swept = swept_footprint(world.robot.shape, here, mid)
                if abs(wrap_angle(goal[2] - here[2])) > 1e-12:
                    swept = swept.union(swept_footprint(world.robot.shape, mid, goal))
                if not box.contains(swept):
                    continue
                if any(swept.intersection(f).area > OVERLAP_AREA for f in fixed_geoms):
                    continue
                mask = 0
                if tree is not None:
                    for q in tree.query(swept, predicate="intersects"):
                        if swept.intersection(item_geoms[int(q)]).area > OVERLAP_AREA:
                            mask |= 1 << int(q)
                adj[int(comp_full[n])].append((goal_region, mask, n, -1))

    start_node = node_index(
        0,
        int(np.argmin(np.abs(grid.xs - world.robot.start[0]))),
        int(np.argmin(np.abs(grid.ys - world.robot.start[1]))),
    )
    intra_sym = (graph + graph.T).tocsr()
    return _Graph(
        grid=grid,
        n_items=len(items),
        comp=comp_full,
        comp_mask=comp_mask + [0],
        adj=adj,
        intra=intra_sym,
        start_node=start_node,
        goal_region=goal_region,
        goal_pose=(goal[0], goal[1], goal[2]),
        n_regions=n_regions,
        build_s=time.perf_counter() - t0,
        node_free=flat_free,
    )


# --------------------------------------------------------------------------- search


@dataclass
class _SearchOut:
    labels_path: list[tuple[int, int, int]]  # (region, node a, node b) per hop; first is start
    items: int
    cost: float
    lower_bound: float
    exhausted: bool
    found: bool
    expanded: int
    created: int


def _search(
    graph: _Graph,
    cost_of: Callable[[int], float],
    *,
    greedy: bool,
    deadline: float,
    upper_bound: float = math.inf,
    cancel: Callable[[], bool] | None = None,
) -> _SearchOut:
    """Best-first search over (region, item set) labels.

    ``cost_of`` must be monotone (a superset never costs less) and inf for an
    infeasible set. Exact: a label is dropped when its region holds a label
    with a subset of its items. Greedy: a region keeps one label, the first
    settled. Labels that cannot beat ``upper_bound`` are dropped.
    """
    start_region = int(graph.comp[graph.start_node])
    if start_region < 0:
        return _SearchOut([], 0, math.inf, math.inf, True, False, 0, 0)
    s0 = graph.comp_mask[start_region]
    c0 = cost_of(s0)
    # Exact search: order by max(cost, bottleneck bound), still a lower bound on the
    # final cost and never falling along a path (see _bottleneck).
    bound = _bottleneck(graph, cost_of) if not greedy else None
    if bound is not None:
        c0 = max(c0, bound[start_region])
    lab_set: list[int] = [s0]
    lab_region: list[int] = [start_region]
    lab_parent: list[int] = [-1]
    lab_edge: list[tuple[int, int]] = [(-1, graph.start_node)]
    alive: list[bool] = [True]
    front: dict[int, list[int]] = {start_region: [0]}
    closed: set[int] = set()
    heap: list[tuple[float, int, int]] = [(c0, 0, 0)]
    expanded = 0
    found = -1
    comp_mask = graph.comp_mask
    adj = graph.adj
    goal = graph.goal_region
    check = 0
    timed_out = False
    while heap:
        cost, hops, lab = heapq.heappop(heap)
        if not alive[lab]:
            continue
        if cost >= upper_bound:
            # Every open label costs at least the bound: nothing can beat it.
            heap.clear()
            break
        region = lab_region[lab]
        if region == goal:
            found = lab
            break
        if greedy:
            if region in closed:
                continue
            closed.add(region)
        check += 1
        if check >= 256:
            check = 0
            if time.perf_counter() > deadline or (cancel is not None and cancel()):
                heapq.heappush(heap, (cost, hops, lab))
                timed_out = True
                break
        expanded += 1
        s = lab_set[lab]
        for nxt, extra, na, nb in adj[region]:
            s2 = s | comp_mask[nxt] | extra
            c2 = cost if s2 == s and bound is None else cost_of(s2)
            if bound is not None:
                c2 = max(c2, bound[nxt])
            if c2 >= upper_bound or c2 == math.inf:
                continue
            labs = front.get(nxt)
            if labs is None:
                labs = front[nxt] = []
            elif greedy:
                if nxt in closed:
                    continue
                old = labs[0]
                oc = cost_of(lab_set[old])
                if oc < c2 or (oc == c2 and lab_set[old] & ~s2 == 0):
                    continue
                alive[old] = False
                labs.clear()
            else:
                dominated = False
                for other in labs:
                    if lab_set[other] & ~s2 == 0:
                        dominated = True
                        break
                if dominated:
                    continue
                keep = []
                for other in labs:
                    if s2 & ~lab_set[other] == 0:
                        alive[other] = False
                    else:
                        keep.append(other)
                labs[:] = keep
            new = len(lab_set)
            lab_set.append(s2)
            lab_region.append(nxt)
            lab_parent.append(lab)
            lab_edge.append((na, nb))
            alive.append(True)
            labs.append(new)
            heapq.heappush(heap, (c2, hops + 1, new))
    # What is still open bounds the optimum from below.
    while heap and not alive[heap[0][2]]:
        heapq.heappop(heap)
    open_min = heap[0][0] if heap else math.inf
    exhausted = not heap and not timed_out
    if found < 0:
        return _SearchOut(
            [], 0, math.inf, min(open_min, upper_bound), exhausted, False, expanded, len(lab_set)
        )
    chain = []
    lab = found
    while lab >= 0:
        chain.append((lab_region[lab], *lab_edge[lab]))
        lab = lab_parent[lab]
    chain.reverse()
    best = cost_of(lab_set[found])
    return _SearchOut(chain, lab_set[found], best, best, True, True, expanded, len(lab_set))


def _bottleneck(graph: _Graph, cost_of: Callable[[int], float]) -> list[float]:
    """Per region, the least over paths to the goal of the largest single-edge cost.

    An edge u -> v costs cost(mask(u) | mask(v) | extra); every path's final set holds
    each of its edges' sets, so its cost is at least the largest edge cost (cost is
    monotone). Hence the value bounds any completion from below, and for a label at
    u with cost g, max(g, value(u)) never decreases along an edge.
    """
    n = graph.n_regions + 1
    reverse: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    for u, edges in enumerate(graph.adj):
        for v, extra, _, _ in edges:
            reverse[v].append((u, extra))
    value = [math.inf] * n
    value[graph.goal_region] = 0.0
    heap = [(0.0, graph.goal_region)]
    masks = graph.comp_mask
    while heap:
        hv, v = heapq.heappop(heap)
        if hv > value[v]:
            continue
        for u, extra in reverse[v]:
            cand = max(hv, cost_of(masks[u] | masks[v] | extra))
            if cand < value[u]:
                value[u] = cand
                heapq.heappush(heap, (cand, u))
    return value


def _node_path(graph: _Graph, chain: list[tuple[int, int, int]]) -> np.ndarray:
    """Grid poses along a label chain: walk inside each region between its entry and exit."""
    nodes: list[int] = []
    entry = graph.start_node
    for hop in range(1, len(chain)):
        _, exit_node, next_entry = chain[hop]
        nodes.extend(_walk(graph, entry, exit_node))
        entry = next_entry
    poses = np.array([graph.grid.pose(n) for n in nodes], dtype=float)
    # Continuous headings: unwrap along the path.
    poses[:, 2] = np.unwrap(poses[:, 2])
    gx, gy, gt = graph.goal_pose
    last = poses[-1, 2]
    tail = [(gx, gy, last)]
    turn = wrap_angle(gt - last)
    if abs(turn) > 1e-12:
        tail.append((gx, gy, last + turn))
    return np.vstack([poses, np.array(tail)])


def _walk(graph: _Graph, a: int, b: int) -> list[int]:
    if a == b:
        return [a]
    order, pred = breadth_first_order(graph.intra, a, directed=False, return_predecessors=True)
    path = [b]
    while path[-1] != a:
        p = int(pred[path[-1]])
        if p < 0:
            raise CdvizError("internal: region walk lost its way")
        path.append(p)
    path.reverse()
    return path


# --------------------------------------------------------------------------- MCR


def _default_headings(world: World) -> int:
    return 1 if isinstance(world.robot.shape, Circle) else 16


def _movable_items(world: World) -> list[_Item]:
    return [_Item(o, o.pose) for o in world.movable]


def solve_mcr(
    world: World,
    resolution: float = 0.1,
    *,
    headings: int | None = None,
    method: Method = "exact",
    cost: CostKind = "weight",
    time_limit: float = 60.0,
    cancel: Callable[[], bool] | None = None,
) -> ReferenceResult:
    """Fewest (``cost="count"``) or lightest (``cost="weight"``) obstacles to remove.

    Args:
        world: the problem.
        resolution: grid spacing in x and y [m].
        headings: headings per grid point; default 1 for a circular robot, else 16.
        method: ``exact`` (a greedy pass, then best-first with dominance) or ``greedy``.
        cost: ``weight`` sums obstacle weights; ``count`` counts obstacles.
        time_limit: wall-time budget for the searches [s]; the best cover found and a
            lower bound are returned when it runs out.
        cancel: a callable returning True to stop early (treated as the time limit).

    Returns:
        A :class:`ReferenceResult` with the path, the obstacles to remove and the bound.
    """
    t0 = time.perf_counter()
    if method not in ("exact", "greedy"):
        raise CdvizError(f"unknown method {method!r}; allowed: exact, greedy")
    if cost not in ("weight", "count"):
        raise CdvizError(f"unknown cost {cost!r}; allowed: weight, count")
    k = _default_headings(world) if headings is None else headings
    grid = _make_grid(world, resolution, k)
    movable = world.movable
    graph = _build_graph(world, grid, _movable_items(world), cancel)
    weights = [1.0 if cost == "count" else float(o.weight) for o in movable]

    if cost == "count":

        def cost_of(s: int) -> float:
            return float(s.bit_count())

    else:
        cache: dict[int, float] = {}

        def cost_of(s: int) -> float:
            v = cache.get(s)
            if v is None:
                v, rest = 0.0, s
                while rest:
                    low = rest & -rest
                    v += weights[low.bit_length() - 1]
                    rest ^= low
                cache[s] = v
            return v

    return _finish(
        world,
        graph,
        cost_of,
        method=method,
        time_limit=time_limit,
        t0=t0,
        objective="mcr",
        cost_kind=cost,
        decode=lambda s: (tuple(movable[b].id for b in _bits(s)), (), ()),
        cancel=cancel,
    )


def _infeasible_reason(graph: _Graph, objective: str) -> str:
    if graph.comp[graph.start_node] < 0:
        return (
            "the start is blocked on this grid (a fixed obstacle or the bounds lie within "
            "the conservative margin of the robot's footprint)"
        )
    if not any(v == graph.goal_region for edges in graph.adj for v, *_ in edges):
        return "no grid node near the goal reaches it without a fixed obstacle or the bounds"
    if objective == "mcr":
        return "no grid path to the goal even with every movable obstacle gone"
    return "no grid path with the candidate displacements (fixed obstacles or bounds in the way)"


def _bits(s: int) -> list[int]:
    out = []
    while s:
        low = s & -s
        out.append(low.bit_length() - 1)
        s ^= low
    return out


def _finish(
    world: World,
    graph: _Graph,
    cost_of: Callable[[int], float],
    *,
    method: str,
    time_limit: float,
    t0: float,
    objective: str,
    cost_kind: str,
    decode: Callable[[int], tuple[tuple[str, ...], tuple, tuple]],
    cancel: Callable[[], bool] | None,
) -> ReferenceResult:
    deadline = t0 + time_limit
    # The greedy pass is one label per region (cheap) and always runs to the end, so
    # a time limit still returns a cover when one exists.
    g = _search(graph, cost_of, greedy=True, deadline=math.inf, cancel=cancel)
    expanded, created = g.expanded, g.created
    best = g
    status = "greedy"
    lower = 0.0
    optimal = False
    if method == "exact":
        if not g.found and g.exhausted:
            best, lower, optimal = g, math.inf, True
        else:
            e = _search(
                graph,
                cost_of,
                greedy=False,
                deadline=deadline,
                upper_bound=g.cost if g.found else math.inf,
                cancel=cancel,
            )
            expanded += e.expanded
            created += e.created
            if e.found:
                best, lower, optimal = e, e.cost, True
            elif e.exhausted:
                # Nothing beats the greedy cover: it is optimal.
                lower, optimal = g.cost, True
            else:
                lower = min(e.lower_bound, g.cost)
        status = "optimal" if optimal else "time_limit"
    if not best.found:
        status = "infeasible" if optimal or method == "greedy" else "time_limit"
        if method == "greedy" and not g.exhausted:
            status = "time_limit"
        return ReferenceResult(
            objective=objective,
            method=method,
            status=status,
            message=_infeasible_reason(graph, objective)
            if status == "infeasible"
            else "the time limit ran out before any path was found",
            path=np.zeros((0, 3)),
            obstacle_ids=(),
            cost=math.inf,
            lower_bound=lower if method == "exact" else 0.0,
            optimal=status == "infeasible",
            nodes_expanded=expanded,
            labels=created,
            elapsed_s=time.perf_counter() - t0,
            build_s=graph.build_s,
            resolution=graph.grid.h,
            headings=len(graph.grid.thetas),
            grid_nodes=graph.grid.size,
            regions=graph.n_regions,
            cost_kind=cost_kind,
            greedy_cost=g.cost,
        )
    path = _node_path(graph, best.labels_path)
    ids, targets, conflicts = decode(best.items)
    if status == "optimal":
        message = f"optimal on this grid: cost {best.cost:g}"
    elif status == "time_limit":
        message = f"time limit: best cost {best.cost:g}, lower bound {lower:g}"
    else:
        message = f"greedy: cost {best.cost:g} (no optimality claim)"
    return ReferenceResult(
        objective=objective,
        method=method,
        status=status,
        message=message,
        path=path,
        obstacle_ids=ids,
        cost=best.cost,
        lower_bound=lower,
        optimal=optimal,
        nodes_expanded=expanded,
        labels=created,
        elapsed_s=time.perf_counter() - t0,
        build_s=graph.build_s,
        resolution=graph.grid.h,
        headings=len(graph.grid.thetas),
        grid_nodes=graph.grid.size,
        regions=graph.n_regions,
        cost_kind=cost_kind,
        greedy_cost=g.cost,
        targets=targets,
        conflicts=conflicts,
    )


# --------------------------------------------------------------------------- MCD


@dataclass(frozen=True)
class Candidate:
    """One place an obstacle may go in the MCD reference."""

    pose: tuple[float, float, float]
    """The obstacle's pose there (x [m], y [m], theta [rad])."""
    cost: float
    """Its displacement: |dxy| [m], or extent * |dtheta| [m] for rotations."""


def default_distances(world: World) -> tuple[float, ...]:
    """Push distances [m]: fractions and multiples of the robot's diameter."""
    d = 2 * world.robot.shape.extent
    return tuple(d * f for f in (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0))


def candidates(
    world: World,
    obstacle: Obstacle,
    *,
    resolution: float,
    directions: int = 8,
    distances: Sequence[float] | None = None,
    angles: Sequence[float] = (math.pi / 8, math.pi / 4, math.pi / 2),
) -> list[Candidate]:
    """The candidate poses of one movable obstacle, cheapest first; the first is its own.

    Translations (``rigid``, ``translate``): ``directions`` evenly spaced directions
    times ``distances``, snapped to whole grid steps (so the grid raster is shared).
    Rotations (``rotate``, not circles): +-``angles``. Kept only if the obstacle there
    stays in bounds, respects ``max_displacement`` and adds no overlap with fixed
    obstacles or other obstacles at their original poses.
    """
    dists = default_distances(world) if distances is None else tuple(distances)
    x, y, th = obstacle.pose
    raw: dict[tuple[float, float, float], float] = {}
    if obstacle.motion in ("rigid", "translate"):
        for d in dists:
            for k in range(directions):
                phi = 2 * math.pi * k / directions
                mx = round(d * math.cos(phi) / resolution)
                my = round(d * math.sin(phi) / resolution)
                if mx == 0 and my == 0:
                    continue
                dx, dy = mx * resolution, my * resolution
                raw.setdefault((x + dx, y + dy, th), math.hypot(dx, dy))
    elif obstacle.motion == "rotate" and not isinstance(obstacle.shape, Circle):
        for a in angles:
            for sgn in (1.0, -1.0):
                raw.setdefault((x, y, th + sgn * a), obstacle.shape.extent * a)
    limit = obstacle.max_displacement
    box = shapely.box(*world.bounds).buffer(1e-9)
    here = footprint(obstacle.shape, obstacle.pose)
    others = [o for o in world.obstacles if o.id != obstacle.id]
    geoms = [footprint(o.shape, o.pose) for o in others]
    tree = shapely.STRtree(geoms) if geoms else None
    before = {
        int(q): here.intersection(geoms[int(q)]).area
        for q in (tree.query(here, predicate="intersects") if tree is not None else [])
    }
    out = [Candidate(pose=(x, y, th), cost=0.0)]
    for pose, cost in sorted(raw.items(), key=lambda kv: (kv[1], kv[0])):
        if limit is not None and math.hypot(pose[0] - x, pose[1] - y) > limit + 1e-9:
            continue
        there = footprint(obstacle.shape, pose)
        if not box.contains(there):
            continue
        ok = True
        if tree is not None:
            for q in tree.query(there, predicate="intersects"):
                if there.intersection(geoms[int(q)]).area > before.get(int(q), 0.0) + OVERLAP_AREA:
                    ok = False
                    break
        if ok:
            out.append(Candidate(pose=pose, cost=cost))
    return out


def solve_mcd(
    world: World,
    resolution: float = 0.1,
    *,
    headings: int | None = None,
    method: Method = "exact",
    directions: int = 8,
    distances: Sequence[float] | None = None,
    time_limit: float = 60.0,
    cancel: Callable[[], bool] | None = None,
) -> ReferenceResult:
    """Least summed displacement over grid paths and candidate poses (resolution-optimal MCD).

    What it optimises over: every grid path (see the module docstring) and, per
    movable obstacle, one pose from :func:`candidates` (its own pose at cost 0,
    pushes in ``directions`` directions at ``distances`` [m]). It minimises the
    summed candidate cost subject to each obstacle at its candidate clearing the
    whole swept path. Two displaced obstacles landing on each other are not part
    of the search; the answer is checked afterwards and the next compatible
    candidates tried (``conflicts`` lists what remains).

    Args:
        world: the problem.
        resolution: grid spacing [m]; pushes are snapped to it.
        headings: headings per grid point; default 1 for a circular robot, else 16.
        method: ``exact`` (greedy pass, then best-first with dominance) or ``greedy``.
        directions: push directions per obstacle.
        distances: push distances [m]; default :func:`default_distances`.
        time_limit: wall-time budget for the searches [s].
        cancel: a callable returning True to stop early.
    """
    t0 = time.perf_counter()
    if method not in ("exact", "greedy"):
        raise CdvizError(f"unknown method {method!r}; allowed: exact, greedy")
    k = _default_headings(world) if headings is None else headings
    grid = _make_grid(world, resolution, k)
    movable = world.movable
    groups: list[list[Candidate]] = [
        candidates(world, o, resolution=resolution, directions=directions, distances=distances)
        for o in movable
    ]
    items: list[_Item] = []
    base: list[int] = []
    for o, group in zip(movable, groups, strict=True):
        base.append(len(items))
        items.extend(_Item(o, c.pose) for c in group)
    graph = _build_graph(world, grid, items, cancel)
    stay_mask = sum(1 << b for b in base)
    group_of = {b: n for n, b in enumerate(base)}
    costs = [[c.cost for c in g] for g in groups]
    fulls = [(1 << len(g)) - 1 for g in groups]
    cache: dict[int, float] = {}

    def first_free(s: int, n: int) -> int:
        g = (s >> base[n]) & fulls[n]
        return ((~g) & (g + 1)).bit_length() - 1

    def cost_of(s: int) -> float:
        v = cache.get(s)
        if v is None:
            v = 0.0
            for b in _bits(s & stay_mask):
                n = group_of[b]
                c = first_free(s, n)
                if c >= len(costs[n]):
                    v = math.inf
                    break
                v += costs[n][c]
            cache[s] = v
        return v

    def decode(s: int):
        blocked = {group_of[b] for b in _bits(s & stay_mask)}
        choice = {n: first_free(s, n) for n in blocked}
        conflicts = _resolve_conflicts(movable, groups, base, s, choice)
        ids = tuple(movable[n].id for n in sorted(choice))
        targets = tuple((movable[n].id, groups[n][choice[n]].pose) for n in sorted(choice))
        return ids, targets, conflicts

    result = _finish(
        world,
        graph,
        cost_of,
        method=method,
        time_limit=time_limit,
        t0=t0,
        objective="mcd",
        cost_kind="distance",
        decode=decode,
        cancel=cancel,
    )
    # The conflict repair may pick dearer candidates: report what the targets cost.
    if result.targets:
        total = sum(
            cand.cost
            for n, g in enumerate(groups)
            for c, cand in enumerate(g)
            for tid, tpose in result.targets
            if tid == movable[n].id and cand.pose == tpose
        )
        if abs(total - result.cost) > 1e-9:
            result = dataclasses.replace(
                result,
                cost=total,
                optimal=False,
                status="time_limit" if result.optimal else result.status,
                message=result.message + f"; conflict repair raised the cost to {total:g}",
            )
    return result


def _resolve_conflicts(movable, groups, base, s, choice) -> tuple[tuple[str, str], ...]:
    """Change `choice` in place so displaced obstacles do not overlap each other.

    Tries, for each conflicting pair, the next cheapest candidate of either obstacle
    the path left free; a few rounds. Returns the pairs that still overlap.
    """

    def geom(n: int) -> BaseGeometry:
        return footprint(movable[n].shape, groups[n][choice[n]].pose)

    def original_overlap(a: int, b: int) -> float:
        return (
            footprint(movable[a].shape, movable[a].pose)
            .intersection(footprint(movable[b].shape, movable[b].pose))
            .area
        )

    def conflicts() -> list[tuple[int, int]]:
        moved = sorted(choice)
        out = []
        for a, b in itertools.combinations(moved, 2):
            if geom(a).intersection(geom(b)).area > original_overlap(a, b) + OVERLAP_AREA:
                out.append((a, b))
        return out

    def free_choices(n: int) -> list[int]:
        g = (s >> base[n]) & ((1 << len(groups[n])) - 1)
        return [c for c in range(len(groups[n])) if not (g >> c) & 1]

    for _ in range(4 * len(choice) + 1):
        bad = conflicts()
        if not bad:
            return ()
        a, b = bad[0]
        best = None
        for n in (a, b):
            current = choice[n]
            for c in free_choices(n):
                if c == current:
                    continue
                choice[n] = c
                if not any(n in pair for pair in conflicts()):
                    extra = groups[n][c].cost - groups[n][current].cost
                    if best is None or extra < best[0]:
                        best = (extra, n, c)
                choice[n] = current
        if best is None:
            break
        choice[best[1]] = best[2]
    return tuple((movable[a].id, movable[b].id) for a, b in conflicts())


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.{digits}g}"
    return str(v)


def gap_table(reports: Sequence[Mapping[str, Any]]) -> str:
    """Markdown table of :func:`gap_report` results, one row per world and objective."""
    lines = [
        "| world | objective | ours | ref | gap | ref status | ref lower bound | "
        "ours [s] | ref [s] | verified (ours / ref) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for report in reports:
        for objective in ("mcr", "mcd"):
            part = report.get(objective)
            if not part:
                continue
            key = part["compared"]
            ours, ref = part["ours"], part["reference"]
            gap = part["gap"]
            lines.append(
                f"| {report['world']} | {objective} ({key}) | {_fmt(ours[key])} | "
                f"{_fmt(ref[key])} | {'-' if gap is None else f'{100 * gap:+.0f} %'} | "
                f"{ref.get('status')} | {_fmt(ref.get('lower_bound'))} | "
                f"{ours['time_s']:.2f} | {ref['time_s']:.2f} | "
                f"{ours['verified']} / {ref['verified']} |"
            )
    return "\n".join(lines)


# --------------------------------------------------------------------------- plans


def path_motion(
    world: World, path: np.ndarray, dt: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """States and controls of the world's robot model that follow a reference path.

    Collinear straight moves are merged, then every straight move and every turn in
    place is split into steps within the control limits; ``omni`` and ``dct`` move
    sideways as the grid does, a ``unicycle`` (circular robots only) turns in place
    to face each straight move first. The states are simulated from the controls.

    Returns:
        states (T + 1, 3) and controls (T, nu).

    Raises:
        CdvizError: for a non-circular unicycle (its grid moves are not drivable).
    """
    from cdviz.dynamics import robot_model

    dt = world.planner.dt if dt is None else dt
    model = robot_model(world.robot.model, dt, world.robot.limits)
    if model.name == "unicycle" and not isinstance(world.robot.shape, Circle):
        raise CdvizError(
            "the grid reference moves sideways; a unicycle robot must be circular to "
            "follow it (turning in place does not change a disk's footprint)"
        )
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    # Segments: ("move", dxy) or ("turn", dtheta); merge collinear moves.
    segments: list[tuple[str, np.ndarray | float]] = []
    for a, b in zip(path[:-1], path[1:], strict=True):
        dxy = b[:2] - a[:2]
        dth = float(b[2] - a[2])
        if np.hypot(*dxy) > 1e-12:
            if segments and segments[-1][0] == "move":
                prev = np.asarray(segments[-1][1])
                cross = prev[0] * dxy[1] - prev[1] * dxy[0]
                if abs(cross) < 1e-12 * max(1.0, float(np.hypot(*prev))) and prev @ dxy > 0:
                    segments[-1] = ("move", prev + dxy)
                    continue
            segments.append(("move", dxy))
        if abs(dth) > 1e-12:
            segments.append(("turn", dth))
    u_max = np.asarray(model.u_max, dtype=float)
    controls: list[np.ndarray] = []
    x = path[0].copy()

    def push(u: np.ndarray, n: int) -> None:
        nonlocal x
        for _ in range(n):
            controls.append(u)
        x = np.asarray(model.simulate(x, np.tile(u, (n, 1))))[-1]

    safety = 1.0 - 1e-6
    for kind, value in segments:
        if kind == "turn":
            dth = float(value)  # type: ignore[arg-type]
            w_max = u_max[2] if model.name != "unicycle" else u_max[1]
            rate = 1.0 if model.name == "dct" else dt
            n = max(1, math.ceil(abs(dth) / (w_max * rate * safety)))
            if model.name == "unicycle":
                push(np.array([0.0, dth / (n * dt)]), n)
            elif model.name == "dct":
                push(np.array([0.0, 0.0, dth / n]), n)
            else:
                push(np.array([0.0, 0.0, dth / (n * dt)]), n)
            continue
        dxy = np.asarray(value, dtype=float)
        if model.name == "unicycle":
            heading = math.atan2(dxy[1], dxy[0])
            face = wrap_angle(heading - float(x[2]))
            if abs(face) > 1e-12:
                n = max(1, math.ceil(abs(face) / (u_max[1] * dt * safety)))
                push(np.array([0.0, face / (n * dt)]), n)
            dist = float(np.hypot(*dxy))
            n = max(1, math.ceil(dist / (u_max[0] * dt * safety)))
            push(np.array([dist / (n * dt), 0.0]), n)
            continue
        c, sn = math.cos(float(x[2])), math.sin(float(x[2]))
        body = np.array([c * dxy[0] + sn * dxy[1], -sn * dxy[0] + c * dxy[1]])
        rate = 1.0 if model.name == "dct" else dt
        n = max(1, math.ceil(float(np.max(np.abs(body) / (u_max[:2] * rate * safety)))))
        push(np.array([body[0] / (n * rate), body[1] / (n * rate), 0.0]), n)
    if model.name == "unicycle":
        # End at the goal heading like the other models.
        face = wrap_angle(float(path[-1, 2]) - float(x[2]))
        if abs(face) > 1e-12:
            n = max(1, math.ceil(abs(face) / (u_max[1] * dt * safety)))
            push(np.array([0.0, face / (n * dt)]), n)
    u = np.asarray(controls, dtype=float).reshape(-1, model.nu)
    return model.simulate(path[0], u), u


def reference_plan(
    world: World,
    objective: str = "mcr-exact",
    resolution: float = 0.1,
    *,
    headings: int | None = None,
    time_limit: float = 60.0,
    cost: CostKind = "weight",
    cancel: Any = None,
    result: ReferenceResult | None = None,
) -> Plan:
    """A verified Plan from a grid reference (same format and check as :func:`cdviz.plan.solve`).

    ``mcr-exact`` removes the fewest (lightest) obstacles on the grid; ``mcd-reference``
    runs :func:`solve_mcd`; ``mcr-greedy`` / ``mcd-greedy`` use the greedy searches.
    The reference path becomes states and controls of the robot's model
    (:func:`path_motion`); the obstacles those poses overlap are then displaced by
    :func:`cdviz.displace.run_displacement_stage` (the least displacement that
    clears the path, as in the two-stage planner) and the plan is checked by
    :func:`cdviz.plan.verify_plan`.

    Args:
        world: the problem.
        objective: ``mcr-exact``, ``mcd-reference``, ``mcr-greedy`` or ``mcd-greedy``.
        resolution: grid spacing [m].
        headings: headings per grid point (default 1 for circular robots, else 16).
        time_limit: search budget [s].
        cost: MCR cost, ``weight`` or ``count``.
        cancel: a ``CancelToken`` (anything with ``cancelled``).
        result: a reference already computed for this world (skips the search).
    """
    from cdviz.displace import run_displacement_stage
    from cdviz.plan import checked_plan, outcome_metrics
    from cdviz.result import OverlapSummary, Plan, PlanMetrics

    kinds = {
        "mcr-exact": ("mcr", "exact"),
        "mcr-greedy": ("mcr", "greedy"),
        "mcd-reference": ("mcd", "exact"),
        "mcd-greedy": ("mcd", "greedy"),
    }
    if objective not in kinds:
        raise CdvizError(f"unknown reference objective {objective!r}; allowed: {', '.join(kinds)}")
    kind, method_name = kinds[objective]
    method: Method = "exact" if method_name == "exact" else "greedy"
    stop = (lambda: bool(cancel.cancelled)) if cancel is not None else None
    if result is None:
        if kind == "mcr":
            result = solve_mcr(
                world,
                resolution,
                headings=headings,
                method=method,
                cost=cost,
                time_limit=time_limit,
                cancel=stop,
            )
        else:
            result = solve_mcd(
                world,
                resolution,
                headings=headings,
                method=method,
                time_limit=time_limit,
                cancel=stop,
            )
    if cancel is not None and cancel.cancelled:
        raise CancelledError("reference cancelled")
    settings = {"resolution": result.resolution, "headings": float(result.headings)}
    dt = world.planner.dt
    extras: dict[str, Any] = {
        "reference_status": result.status,
        "reference_cost": result.cost if math.isfinite(result.cost) else None,
        "reference_cost_kind": result.cost_kind,
        "reference_lower_bound": result.lower_bound if math.isfinite(result.lower_bound) else None,
        "reference_optimal": result.optimal,
        "reference_obstacles": list(result.obstacle_ids),
        "reference_s": result.elapsed_s,
        "reference_build_s": result.build_s,
        "reference_nodes_expanded": result.nodes_expanded,
        "reference_regions": result.regions,
    }
    common: dict[str, Any] = dict(
        world=world.name,
        objective=objective,
        settings=settings,
        dt=dt,
        model=world.robot.model,
        limits=dict(world.robot.limits),
    )
    summary = OverlapSummary(
        message=result.message,
        obstacle_ids=tuple(o.id for o in world.movable),
        touched=result.obstacle_ids,
    )
    if not result.feasible:
        sx, sy, st = (float(v) for v in world.robot.start)
        return Plan(
            states=((sx, sy, st),),
            controls=(),
            metrics=PlanMetrics(extras=extras),
            verified=False,
            problems=(f"reference found no path: {result.message}",),
            overlap=dataclasses.replace(summary, status="stalled"),
            **common,
        )
    states, controls = path_motion(world, result.path, dt)
    probe = Plan(
        states=tuple(map(tuple, states)),
        controls=tuple(map(tuple, controls)),
        overlap=summary,
        **common,
    )
    dense = probe.dense_poses()
    t0 = time.perf_counter()
    stage2 = run_displacement_stage(world, dense, cancel=cancel)
    metrics = dataclasses.replace(
        outcome_metrics(world, np.asarray(states, dtype=float), dense, stage2),
        displacement_stage_s=time.perf_counter() - t0,
        extras={**extras, "overlap_steps": len(controls)},
    )
    return checked_plan(world, dataclasses.replace(probe, displacement=stage2, metrics=metrics))


def route_waypoints(path: np.ndarray, spacing: float = 0.5) -> np.ndarray:
    """Poses along a reference path at most ``spacing`` [m] of arc length apart (M, 3).

    The first and last poses are kept; the rest are interpolated along the path's
    polyline (heading linearly). Meant for seeding or guiding the overlap stage.
    """
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    if len(path) < 2:
        return path.copy()
    if not spacing > 0:
        raise CdvizError(f"spacing must be > 0 [m], got {spacing}")
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path[:, :2], axis=0).T))])
    count = max(1, math.ceil(arc[-1] / spacing))
    at = np.linspace(0.0, arc[-1], count + 1)
    out = np.column_stack([np.interp(at, arc, path[:, k]) for k in range(3)])
    out[-1] = path[-1]
    return out


def seed_resolution(world: World) -> tuple[float, int]:
    """Grid resolution [m] and headings :func:`seed_route` uses by default.

    0.05 m for a robot smaller than 0.25 m, else 0.1 m; a non-circular robot gets
    16 headings and at least 0.2 m (abcd's L robot: about 3 s on 2 cores).
    """
    res = 0.05 if world.robot.shape.extent < 0.25 else 0.1
    if isinstance(world.robot.shape, Circle):
        return res, 1
    return max(res, 0.2), 16


def seed_route(
    world: World,
    resolution: float | None = None,
    *,
    headings: int | None = None,
    cost: CostKind = "weight",
    time_limit: float = 30.0,
    spacing: float = 0.25,
    cancel: Callable[[], bool] | None = None,
) -> tuple[np.ndarray, ReferenceResult]:
    """The exact-MCR route for seeding the overlap stage, and the search result.

    Runs :func:`solve_mcr` (lightest obstacles by default: weights count) and
    resamples its path with :func:`route_waypoints`. Pass the route as
    ``OverlapOptions(guide_route=tuple(map(tuple, route)))`` (what
    ``cdviz.plan.solve(..., seed="mcr-exact")`` does).

    Returns:
        The waypoints (M, 3), empty when the reference found no path, and the result.
    """
    res, k = seed_resolution(world)
    result = solve_mcr(
        world,
        res if resolution is None else resolution,
        headings=k if headings is None else headings,
        cost=cost,
        time_limit=time_limit,
        cancel=cancel,
    )
    if not result.feasible:
        return np.zeros((0, 3)), result
    return route_waypoints(result.path, spacing), result


# --------------------------------------------------------------------------- gap report


def _gap(ours: float | None, ref: float | None) -> float | None:
    """(ours - ref) / ref; None when either is missing; 0/0 is 0, x/0 is inf."""
    if ours is None or ref is None or not math.isfinite(ours) or not math.isfinite(ref):
        return None
    if ref == 0:
        return 0.0 if ours == 0 else math.inf
    return (ours - ref) / ref


def _plan_summary(world: World, plan: Plan, reference: bool) -> dict[str, Any]:
    m = plan.metrics
    weights = {o.id: o.weight for o in world.obstacles}
    if reference:
        search = float(m.extras.get("reference_s", 0.0))
    else:
        search = m.overlap_stage_s
    total = search + m.displacement_stage_s + m.verify_s
    return {
        "objective": plan.objective,
        "verified": plan.verified,
        "problems": list(plan.problems),
        "displaced": [d.id for d in plan.displaced],
        "count": len(plan.displaced),
        "weight": float(sum(weights.get(d.id, 1.0) for d in plan.displaced)),
        "total_displacement": float(sum(d.distance for d in plan.displaced)),
        "search_s": search,
        "time_s": total,
    }


def gap_report(
    world: World,
    *,
    resolution: float = 0.1,
    headings: int | None = None,
    time_limit: float = 60.0,
    two_stage: Mapping[str, Plan] | None = None,
    reference: Mapping[str, Plan] | None = None,
) -> dict[str, Any]:
    """The two-stage planner against the grid references, per objective.

    For ``mcr`` the numbers compared are the displaced obstacles' summed weights
    (their count when every weight is 1): the two-stage plan's against the exact
    MCR's. For ``mcd`` they are the summed displacement distances [m] after stage
    2 of each plan (the reference route is displaced by the same stage). ``gap``
    is (ours - ref) / ref; a negative MCD gap means the local plan beat the grid
    reference (which is resolution-optimal, not a bound on the continuous optimum;
    ``reference.lower_bound`` bounds only the grid problem).

    Args:
        world: the problem.
        resolution: grid spacing of the references [m].
        headings: headings of the references (default 1 for circles, else 16).
        time_limit: search budget of each reference [s].
        two_stage: plans already solved by :func:`cdviz.plan.solve`, keyed ``mcr`` /
            ``mcd``; missing ones are solved here.
        reference: reference plans already made by :func:`reference_plan`, keyed
            ``mcr`` / ``mcd``; missing ones are made here.

    Returns:
        ``{"world", "resolution", "headings", "mcr": {...}, "mcd": {...},
        "reference_route": [[x, y, theta], ...]}``; each objective holds ``ours``,
        ``reference`` (plus ``cost``, ``lower_bound``, ``optimal`` of the search)
        and ``gap``. ``reference_route`` is the exact MCR path, for seeding.
    """
    from cdviz.plan import solve

    two_stage = dict(two_stage or {})
    reference = dict(reference or {})
    out: dict[str, Any] = {"world": world.name, "resolution": resolution}
    route: list[list[float]] = []
    pairs: tuple[tuple[Objective, str], ...] = (("mcr", "mcr-exact"), ("mcd", "mcd-reference"))
    for objective, ref_name in pairs:
        ours = two_stage.get(objective)
        if ours is None:
            ours = solve(world, dataclasses.replace(world.planner, objective=objective))
        ref = reference.get(objective)
        if ref is None:
            ref = reference_plan(
                world, ref_name, resolution, headings=headings, time_limit=time_limit
            )
        a, b = _plan_summary(world, ours, False), _plan_summary(world, ref, True)
        rm = ref.metrics.extras
        b.update(
            {
                "cost": rm.get("reference_cost"),
                "cost_kind": rm.get("reference_cost_kind"),
                "lower_bound": rm.get("reference_lower_bound"),
                "optimal": rm.get("reference_optimal"),
                "status": rm.get("reference_status"),
            }
        )
        key = "weight" if objective == "mcr" else "total_displacement"
        out[objective] = {
            "ours": a,
            "reference": b,
            "compared": key,
            "gap": _gap(a[key], b[key]),
        }
        out["headings"] = int(ref.settings.get("headings", 1))
        if objective == "mcr":
            route = [list(s) for s in ref.states]
    out["reference_route"] = route
    return out


__all__ = [
    "Candidate",
    "ReferenceResult",
    "candidates",
    "default_distances",
    "gap_report",
    "gap_table",
    "route_waypoints",
    "seed_resolution",
    "seed_route",
    "solve_mcd",
    "solve_mcr",
]
