"""Depth routes: one shortest-path search on a cost map of how deep the robot sinks
into movable obstacles.

The displacement search (:func:`cdviz.grid.solve_mcd`) is exact on its candidate
poses but its label sets grow fast: on a field of 30 boxes it rarely finishes in the
planner's budget. This search trades that exactness for speed (a single Dijkstra,
tens of milliseconds): each grid pose costs ``1 + kappa * sum_i w_i * depth_i`` per
metre, where ``depth_i`` is how far the robot's covering circles reach into obstacle
``i`` there (a translation that would clear that one pose). The integral of depth
along a path is a proxy for the displacement stage's real cost (which pays the
deepest point per obstacle), so a few ``kappa`` values give routes that trade length
against depth differently; each is driven, displaced and verified, and the best
verified plan wins as for any candidate.

Depths come from exact signed distances at the cell centres; a non-circular robot's
covering circles sit at whole-cell offsets from its centre (good to about a cell),
and the drive's exact check decides.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.ndimage import distance_transform_edt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry.base import BaseGeometry

from cdviz.errors import CancelledError
from cdviz.geometry import default_cover, footprint
from cdviz.planner.routes import Route, grid_size
from cdviz.world import Circle, Obstacle, World

FIXED_MARGIN = 0.02
"""Clearance kept from fixed obstacles and the bounds beyond the raster's error [m]."""
ROTATE_ONLY_FACTOR = 2.0
"""A rotate-only obstacle's depth costs this much more (a turn clears less than a push)."""
KAPPAS = (10.0, 4.0, 30.0)
"""Depth weights [1/m] the feedback search cycles through: how many metres of detour
one metre of depth is worth."""
CROWDING = 2.0
"""How much more a metre of depth beyond an obstacle's gap to its neighbours costs
(pushing it that far needs room another obstacle takes)."""


@dataclass(frozen=True)
class _Grid:
    x0: float
    y0: float
    res: float
    nx: int
    ny: int
    headings: np.ndarray
    """Robot headings of the layers [rad]."""

    def centres(self, iy: slice, ix: slice) -> tuple[np.ndarray, np.ndarray]:
        xs = self.x0 + (np.arange(self.nx)[ix] + 0.5) * self.res
        ys = self.y0 + (np.arange(self.ny)[iy] + 0.5) * self.res
        return np.meshgrid(xs, ys)

    def cell(self, x: float, y: float) -> tuple[int, int]:
        ix = int(np.clip(math.floor((x - self.x0) / self.res), 0, self.nx - 1))
        iy = int(np.clip(math.floor((y - self.y0) / self.res), 0, self.ny - 1))
        return iy, ix


SEGMENT_BATCH = 64
"""Boundary segments measured against all window cells at once (bounds the temporary
arrays to 64 x cells floats)."""


def _signed_distance(geom, grid: _Grid, iy: slice, ix: slice) -> np.ndarray:
    """Signed distance [m] from the cell centres of the window ``iy, ix`` to ``geom``'s
    boundary (negative inside), exact at the centres.

    Point-to-segment distances in numpy over the boundary's segments: building a
    shapely point per cell cost more than the whole rest of the map.
    """
    X, Y = grid.centres(iy, ix)
    px, py = X.ravel(), Y.ravel()
    rings = [
        np.asarray(ring.coords)
        for part in shapely.get_parts(geom)
        for ring in shapely.get_rings(part)
    ]
    a = np.vstack([r[:-1] for r in rings])
    b = np.vstack([r[1:] for r in rings])
    best = np.full(px.shape, np.inf)
    for k in range(0, len(a), SEGMENT_BATCH):
        ax, ay = a[k : k + SEGMENT_BATCH, :1], a[k : k + SEGMENT_BATCH, 1:]
        dx, dy = b[k : k + SEGMENT_BATCH, :1] - ax, b[k : k + SEGMENT_BATCH, 1:] - ay
        length2 = np.maximum(dx * dx + dy * dy, 1e-18)
        t = np.clip(((px - ax) * dx + (py - ay) * dy) / length2, 0.0, 1.0)
        ex, ey = px - (ax + t * dx), py - (ay + t * dy)
        best = np.minimum(best, np.sqrt(ex * ex + ey * ey).min(axis=0))
    inside = shapely.contains_xy(geom, px, py)
    return np.where(inside, -best, best).reshape(X.shape)


def _window(grid: _Grid, bounds: tuple[float, float, float, float], pad: float):
    xmin, ymin, xmax, ymax = bounds
    i0 = max(0, math.floor((ymin - pad - grid.y0) / grid.res))
    i1 = min(grid.ny, math.ceil((ymax + pad - grid.y0) / grid.res) + 1)
    j0 = max(0, math.floor((xmin - pad - grid.x0) / grid.res))
    j1 = min(grid.nx, math.ceil((xmax + pad - grid.x0) / grid.res) + 1)
    return slice(i0, i1), slice(j0, j1)


class _Robot:
    """The robot's covering circles, per heading, as whole-cell offsets."""

    def __init__(self, world: World, grid: _Grid):
        cover = default_cover(world.robot.shape)
        self.radii = cover.radii_array
        c = cover.centers_array
        self.offsets = []  # per heading: (K, 2) integer (dy, dx) cell offsets
        for th in grid.headings:
            rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
            w = c @ rot.T
            self.offsets.append(np.rint(w[:, ::-1] / grid.res).astype(int))
        self.reach = float(np.max(np.hypot(c[:, 0], c[:, 1]) + self.radii))
        self.shift = int(max(np.abs(o).max() for o in self.offsets))
        """The largest whole-cell offset of a circle from the centre."""


def _depth_layers(
    sd: np.ndarray, robot: _Robot, pad: int, shape: tuple[int, int]
) -> list[np.ndarray]:
    """Per heading, the deepest reach of a covering circle into the field ``sd`` (which
    extends ``pad`` cells beyond the window of ``shape`` on every side)."""
    ny, nx = shape
    out = []
    for offs in robot.offsets:
        d = np.full(shape, -np.inf)
        for (dy, dx), r in zip(offs, robot.radii, strict=True):
            part = sd[pad + dy : pad + dy + ny, pad + dx : pad + dx + nx]
            d = np.maximum(d, r - part)
        out.append(d)
    return out


def _padded_window(grid: _Grid, iy: slice, ix: slice, pad: int) -> tuple[slice, slice]:
    return slice(iy.start - pad, iy.stop + pad), slice(ix.start - pad, ix.stop + pad)


def _field(geom, grid: _Grid, iy: slice, ix: slice, pad: int, disk=None) -> np.ndarray:
    """Signed distance on the window grown by ``pad`` cells (cells off the grid too);
    ``disk`` = (cx, cy, r) for a circle (exact, not its polygon)."""
    big = _Grid(
        grid.x0 + (ix.start - pad) * grid.res,
        grid.y0 + (iy.start - pad) * grid.res,
        grid.res,
        ix.stop - ix.start + 2 * pad,
        iy.stop - iy.start + 2 * pad,
        grid.headings,
    )
    if disk is not None:
        X, Y = big.centres(slice(None), slice(None))
        return np.hypot(X - disk[0], Y - disk[1]) - disk[2]
    return _signed_distance(geom, big, slice(None), slice(None))


TURNS = tuple(
    np.deg2rad(a) for a in (15, 30, 45, 60, 90, 120, 150, 180, -15, -30, -45, -60, -90, -120, -150)
)
"""Turns [rad] a rotate-only obstacle is tried at, to see which poses it can clear."""


@dataclass(frozen=True)
class _Others:
    """Every obstacle's footprint and the bounds, to tell which turns are free."""

    geoms: list[BaseGeometry]
    tree: shapely.STRtree
    ids: list[str]
    box: BaseGeometry

    @classmethod
    def of(cls, world: World) -> _Others:
        geoms = [footprint(o.shape, o.pose) for o in world.obstacles]
        box = shapely.box(*world.bounds).buffer(1e-9)
        return cls(geoms, shapely.STRtree(geoms), [o.id for o in world.obstacles], box)

    def free(self, oid: str, here, there) -> bool:
        """Whether the obstacle ``oid`` at ``there`` stays in bounds and overlaps nothing
        more than it did ``here``."""
        if not self.box.contains(there):
            return False
        for q in self.tree.query(there, predicate="intersects"):
            if self.ids[int(q)] == oid:
                continue
            other = self.geoms[int(q)]
            if there.intersection(other).area > here.intersection(other).area + 1e-9:
                return False
        return True


def _clearable_by_turning(
    world: World,
    o: Obstacle,
    grid: _Grid,
    body: _Robot,
    iy: slice,
    ix: slice,
    pad: int,
    others: _Others,
) -> list[np.ndarray]:
    """Per heading, on the window: poses some free turn of ``o`` (:data:`TURNS`) leaves
    clear. A single pose test: the turn must also clear the rest of the path, which the
    displacement stage decides (and the feedback learns)."""
    shape = (iy.stop - iy.start, ix.stop - ix.start)
    clear = [np.zeros(shape, dtype=bool) for _ in grid.headings]
    here = footprint(o.shape, o.pose)
    x, y, th = o.pose
    for turn in TURNS:
        there = footprint(o.shape, (x, y, th + float(turn)))
        if not others.free(o.id, here, there):
            continue
        sd = _field(there, grid, iy, ix, pad)
        for h, d in enumerate(_depth_layers(sd, body, pad, shape)):
            clear[h] |= d <= 0.0
    return clear


def _disk(o: Obstacle, pose: tuple[float, float, float]) -> tuple[float, float, float] | None:
    """(x, y, r) of a circular obstacle standing at ``pose``, else None."""
    if isinstance(o.shape, Circle):
        return (pose[0], pose[1], o.shape.radius)
    return None


def _reach(
    grid: _Grid, body: _Robot, pad: int, o: Obstacle, pose: tuple[float, float, float]
) -> tuple[slice, slice, list[np.ndarray]] | None:
    """(window rows, window columns, per heading how deep the robot reaches into ``o``
    standing at ``pose``, negative where clear) on the window of the grid it can
    touch; None when that window is off the grid."""
    geom = footprint(o.shape, pose)
    iy, ix = _window(grid, geom.bounds, body.reach + 2 * grid.res)
    if iy.stop <= iy.start or ix.stop <= ix.start:
        return None
    sd = _field(geom, grid, iy, ix, pad, _disk(o, pose))
    return iy, ix, _depth_layers(sd, body, pad, (iy.stop - iy.start, ix.stop - ix.start))


REMOVAL_DEPTH = 0.5
"""The depth [m] every pose overlapping a removable obstacle counts as: a removal costs
its weight however little the path overlaps it (:func:`cdviz.result.mcd_cost`)."""


def _cost_of(o: Obstacle) -> float:
    return o.weight * (ROTATE_ONLY_FACTOR if o.motion == "rotate" else 1.0)


def _gaps(world: World) -> dict[str, float]:
    """Each movable obstacle's clearance to its nearest neighbour or the bounds [m]:
    how far it can be pushed before it needs room another obstacle takes."""
    geoms = [footprint(o.shape, o.pose) for o in world.obstacles]
    tree = shapely.STRtree(geoms)
    box = shapely.box(*world.bounds).exterior
    out = {}
    for k, o in enumerate(world.obstacles):
        if not o.movable:
            continue
        g = geoms[k]
        near = [int(q) for q in tree.query(g, predicate="dwithin", distance=2.0) if int(q) != k]
        gap = min((g.distance(geoms[q]) for q in near), default=2.0)
        out[o.id] = min(gap, g.distance(box))
    return out


@dataclass(frozen=True)
class _Layer:
    """One movable obstacle's depth on its window of the grid, per heading."""

    id: str
    iy: slice
    ix: slice
    depth: list[np.ndarray]
    """Per heading: how deep the robot there reaches into the obstacle [m] (>= 0)."""
    gap: float
    """Its clearance to its nearest neighbour or the bounds [m]."""

    def at(self, h: int, iy: int, ix: int) -> float:
        if self.iy.start <= iy < self.iy.stop and self.ix.start <= ix < self.ix.stop:
            return float(self.depth[h][iy - self.iy.start, ix - self.ix.start])
        return 0.0


@dataclass(frozen=True)
class DepthRoute:
    """A depth route and what the map predicts it costs per obstacle."""

    route: Route
    depths: dict[str, float]
    """Deepest reach into each obstacle the route overlaps [m]."""


class DepthMap:
    """The grid, its blocked poses and every movable obstacle's depth: built once per
    world (tens of milliseconds), then :meth:`route` re-weights and searches."""

    def __init__(
        self,
        world: World,
        *,
        one_heading: bool = False,
        cancel: Callable[[], bool] | None = None,
    ):
        t0 = time.perf_counter()
        self.world = world
        self.one_heading = one_heading
        robot = world.robot
        res, headings = grid_size(world, one_heading=one_heading)
        if isinstance(robot.shape, Circle):
            headings = 1
        xmin, ymin, xmax, ymax = world.bounds
        nx, ny = max(1, math.ceil((xmax - xmin) / res)), max(1, math.ceil((ymax - ymin) / res))
        if headings == 1:
            ths = np.array([robot.start[2]])
        else:
            ths = robot.start[2] + 2 * math.pi * np.arange(headings) / headings
        grid = _Grid(xmin, ymin, res, nx, ny, ths)
        self.grid = grid
        body = _Robot(world, grid)
        pad = body.shift + 1  # the fields are sampled at most this many cells off
        stop = cancel or (lambda: False)

        # Blocked: a covering circle leaves the bounds or comes near a fixed obstacle.
        X, Y = grid.centres(slice(None), slice(None))
        blocked = np.zeros((headings, ny, nx), dtype=bool)
        for h in range(headings):
            for (dy, dx), r in zip(body.offsets[h], body.radii, strict=True):
                cx, cy = X + dx * res, Y + dy * res
                need = r + FIXED_MARGIN
                blocked[h] |= (cx - xmin < need) | (xmax - cx < need)
                blocked[h] |= (cy - ymin < need) | (ymax - cy < need)
        for o in world.obstacles:
            if o.movable:
                continue
            geom = footprint(o.shape, o.pose)
            iy, ix = _window(grid, geom.bounds, body.reach + 2 * res)
            if iy.stop <= iy.start or ix.stop <= ix.start:
                continue
            sd = _field(geom, grid, iy, ix, pad, _disk(o, o.pose)) - FIXED_MARGIN
            shape = (iy.stop - iy.start, ix.stop - ix.start)
            for h, layer in enumerate(_depth_layers(sd, body, pad, shape)):
                blocked[h, iy, ix] |= layer > 0
            if stop():
                raise CancelledError("depth route cancelled")
        gaps = _gaps(world)
        shared = _Others.of(world)
        self.layers: list[_Layer] = []
        for o in world.movable:
            if stop():
                raise CancelledError("depth route cancelled")
            reach = _reach(grid, body, pad, o, o.pose)
            if reach is None:
                continue
            iy, ix, raw = reach
            depth = [np.maximum(d, 0.0) for d in raw]
            if o.removable:
                depth = [np.where(d > 0.0, REMOVAL_DEPTH, 0.0) for d in depth]
            if o.max_displacement is not None:
                # Deeper than it may move: that pose cannot be cleared by this obstacle.
                for h, d in enumerate(depth):
                    blocked[h, iy, ix] |= d > o.max_displacement
            if o.turns_in_place:
                # A rotate-only obstacle clears a pose only if some turn it can make
                # (clear of the rest of the world) leaves that pose: else block it.
                clear = _clearable_by_turning(world, o, grid, body, iy, ix, pad, shared)
                for h, d in enumerate(depth):
                    blocked[h, iy, ix] |= (d > 0.0) & ~clear[h]
            gap = math.inf if o.removable else gaps[o.id]  # a removal needs no room
            self.layers.append(_Layer(o.id, iy, ix, depth, gap))
        self.blocked = blocked
        self.lattice = _Lattice.of(grid, blocked, world)
        self._body, self._pad = body, pad
        self._posed: dict[tuple[str, tuple[float, float, float]], _Posed | None] = {}
        self.build_s = time.perf_counter() - t0

    def route_past(
        self,
        poses: dict[str, tuple[float, float, float]],
        gone: frozenset[str] = frozenset(),
        *,
        slack: float = 0.0,
        within: np.ndarray | None = None,
    ) -> DepthRoute | None:
        """A route past the movable obstacles with those in ``poses`` standing there
        instead of where the world has them, and those in ``gone`` taken away: it
        reaches at most ``slack`` [m] into any of them (the robot's covering circles
        stand out of its footprint: a path stage 2 cleared exactly needs some), and
        pays for depth as :meth:`route` does at its first ``kappa``. ``within``:
        a (ny, nx) mask of the cells the route may use (:meth:`band`: a search near a
        known path settles a fraction of the grid). The local
        improvement of a plan (:mod:`cdviz.planner.shrink`) asks this with its pushed
        obstacles pulled back part of the way. None: no such route on the grid."""
        t0 = time.perf_counter()
        blocked = self.blocked.copy()
        if within is not None:
            blocked |= ~within[None, :, :]
        cost = np.zeros(blocked.shape)

        def add(h: int, iy: slice, ix: slice, d: np.ndarray) -> None:
            blocked[h, iy, ix] |= d > slack
            cost[h, iy, ix] += np.maximum(d, 0.0)

        for layer in self.layers:
            if layer.id in poses or layer.id in gone:
                continue
            for h, d in enumerate(layer.depth):
                add(h, layer.iy, layer.ix, d)
        for oid, pose in poses.items():
            posed = self._posed_depth(oid, pose)
            if posed is not None:
                iy, ix, layers = posed
                for h, d in enumerate(layers):
                    add(h, iy, ix, d)
        lattice = self.lattice if within is None else self.lattice.within(within)
        cells = lattice.path(1.0 + KAPPAS[0] * cost, blocked, True)
        if cells is None:
            return None
        return self._route(cells, {}, "shrink", t0)

    def _posed_depth(self, oid: str, pose: tuple[float, float, float]) -> _Posed | None:
        """(window rows, window columns, depth per heading) of obstacle ``oid`` standing
        at ``pose``; None off the grid. Kept per pose: a shrink asks for the same poses
        of the obstacles it is not moving in every search."""
        key = (oid, pose)
        if key not in self._posed:
            if len(self._posed) >= POSED_KEPT:
                self._posed.clear()
            o = self.world.obstacle(oid)
            self._posed[key] = _reach(self.grid, self._body, self._pad, o, pose)
        return self._posed[key]

    def band(self, path: np.ndarray, width: float) -> np.ndarray:
        """The (ny, nx) mask of cells within ``width`` [m] of the poses ``path`` (N, 2+)
        passes through, and of the start's and the goal's cells."""
        grid = self.grid
        near = np.zeros((grid.ny, grid.nx), dtype=bool)
        for x, y in np.asarray(path, dtype=float)[:, :2]:
            near[grid.cell(x, y)] = True
        reach = distance_transform_edt(~near) * grid.res
        return reach <= width

    def route(
        self,
        *,
        kappa: float = KAPPAS[0],
        crowding: float = CROWDING,
        factors: dict[str, float] | None = None,
        avoid: frozenset[str] = frozenset(),
        limits: dict[str, float] | None = None,
        flat: bool = False,
    ) -> DepthRoute | None:
        """The cheapest route under ``length + kappa * integral of sum_i c_i * d_i``, with
        ``d_i`` the depth into obstacle i plus ``crowding`` times what exceeds its gap,
        and ``c_i`` its weight (twice for rotate-only) times ``factors[i]`` (default 1).
        Poses overlapping an obstacle in ``avoid`` are blocked, and poses deeper into an
        obstacle than ``limits[i]`` [m] (where stage 2 found it could not be moved out
        of the way: the part of it the route may still overlap shrinks). ``flat`` (MCR): every
        overlap counts :data:`REMOVAL_DEPTH` however deep, so the route pays per obstacle
        (and still never goes deeper than an obstacle's ``max_displacement``).
        None: no route."""
        t0 = time.perf_counter()
        world = self.world
        factors = factors or {}
        limits = limits or {}
        cost = np.zeros(self.blocked.shape)
        blocked = self.blocked.copy() if avoid or limits else self.blocked
        for layer in self.layers:
            o = world.obstacle(layer.id)
            c = _cost_of(o) * factors.get(layer.id, 1.0)
            for h, d in enumerate(layer.depth):
                if layer.id in avoid:
                    blocked[h, layer.iy, layer.ix] |= d > 1e-9
                    continue
                if layer.id in limits:
                    blocked[h, layer.iy, layer.ix] |= d > limits[layer.id]
                if flat:
                    cost[h, layer.iy, layer.ix] += c * np.where(d > 0.0, REMOVAL_DEPTH, 0.0)
                    continue
                cost[h, layer.iy, layer.ix] += c * (d + crowding * np.maximum(d - layer.gap, 0.0))
        cells = self.lattice.path(1.0 + kappa * cost, blocked, blocked is not self.blocked)
        if cells is None:
            return None
        depths = {}
        for layer in self.layers:
            deepest = max(layer.at(h, iy, ix) for h, iy, ix in cells)
            if deepest > 1e-9:
                depths[layer.id] = deepest
        return self._route(cells, depths, "depth-1h" if self.one_heading else "depth", t0)

    def _route(
        self, cells: list[tuple[int, int, int]], depths: dict[str, float], name: str, t0: float
    ) -> DepthRoute:
        """The lattice path as a route from the start to the goal."""
        world, grid = self.world, self.grid
        robot = world.robot
        poses = [robot.start]
        for h, iy, ix in cells:
            x = grid.x0 + (ix + 0.5) * grid.res
            y = grid.y0 + (iy + 0.5) * grid.res
            poses.append((x, y, float(grid.headings[h])))
        poses.append(robot.goal)
        path = np.asarray(poses, dtype=float)
        if len(grid.headings) == 1 and isinstance(robot.shape, Circle):
            path[1:-1, 2] = robot.start[2]
        route = Route(
            name=name,
            path=path,
            obstacle_ids=tuple(depths),
            cost=float(sum(depths.values())),
            status="heuristic",
            resolution=grid.res,
            elapsed_s=self.build_s + time.perf_counter() - t0,
        )
        return DepthRoute(route, depths)


POSED_KEPT = 64
"""Obstacle poses whose depth :meth:`DepthMap.route_past` keeps, then it starts over
(each is a window of the grid per heading: a bound on the memory it holds)."""
_Posed = tuple[slice, slice, list[np.ndarray]]

WITHIN_KEPT = 4
"""Band lattices (:meth:`_Lattice.within`) a map keeps, then it starts over."""
BLOCKED_STEP = 1e30
"""The length given to an edge into a pose blocked after the lattice was built."""


class _Lattice:
    """The grid's edges between poses the map leaves free (8 neighbours at one heading,
    turns to the next heading), built once; each route only sets their lengths.

    Edges a -> b (sorted by a) of length ``step`` join the lattice's nodes: every pose
    of the (heading, y, x) ``shape`` (``nodes`` None), or only the poses ``nodes``
    (flat indices), numbered 0, 1, ... in that order (:meth:`within`)."""

    def __init__(
        self,
        grid: _Grid,
        world: World,
        shape: tuple[int, int, int],
        edges: tuple[np.ndarray, np.ndarray, np.ndarray],
        nodes: np.ndarray | None = None,
    ):
        self.grid, self.world, self.shape = grid, world, shape
        self.a, self.b, self.step = edges
        self.nodes = nodes
        self.n = int(np.prod(shape)) if nodes is None else len(nodes)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(self.a, minlength=self.n))])
        self._within: dict[bytes, _Lattice] = {}

    @classmethod
    def of(cls, grid: _Grid, blocked: np.ndarray, world: World) -> _Lattice:
        """The lattice of every pose ``blocked`` (heading, y, x) leaves free."""
        H, ny, nx = blocked.shape
        idx = np.arange(H * ny * nx).reshape(H, ny, nx)
        free = ~blocked
        rows, cols, steps = [], [], []
        for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
            here = _offset(ny, nx, 0, 0, dy, dx)
            there = _offset(ny, nx, dy, dx, dy, dx)
            ok = free[here] & free[there]
            if dx and dy:  # a diagonal step also passes the two side cells
                ok &= free[_offset(ny, nx, dy, 0, dy, dx)] & free[_offset(ny, nx, 0, dx, dy, dx)]
            rows.append(idx[here][ok])
            cols.append(idx[there][ok])
            steps.append(np.full(int(ok.sum()), grid.res * math.hypot(dx, dy)))
        if H > 1:
            turn = world.robot.shape.extent * 2 * math.pi / H
            for h in range(H):
                g = (h + 1) % H
                ok = free[h] & free[g]
                rows.append(idx[h][ok])
                cols.append(idx[g][ok])
                steps.append(np.full(int(ok.sum()), turn))
        r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(steps)
        a, b, step = np.concatenate([r, c]), np.concatenate([c, r]), np.concatenate([w, w])
        order = np.argsort(a, kind="stable")
        return cls(grid, world, (H, ny, nx), (a[order], b[order], step[order]))

    def within(self, mask: np.ndarray) -> _Lattice:
        """The lattice of the poses whose cell is in ``mask`` (ny, nx): a search asked
        only within a band of cells (:meth:`DepthMap.band`) settles the same paths on
        a fraction of the edges. Kept for the last few masks (a shrink asks with one)."""
        key = mask.tobytes()
        if key not in self._within:
            if len(self._within) >= WITHIN_KEPT:
                self._within.clear()
            keep = np.broadcast_to(mask[None], self.shape).ravel()
            number = np.cumsum(keep) - 1  # new index of each kept pose
            inside = keep[self.a] & keep[self.b]
            edges = (number[self.a[inside]], number[self.b[inside]], self.step[inside])
            self._within[key] = _Lattice(
                self.grid, self.world, self.shape, edges, np.flatnonzero(keep)
            )
        return self._within[key]

    def path(
        self, cell_cost: np.ndarray, blocked: np.ndarray, extra: bool
    ) -> list[tuple[int, int, int]] | None:
        """Cells (heading, iy, ix) of the cheapest path from the start's cell to the
        goal's; ``blocked``: every blocked pose (``extra``: more than at build time)."""
        cost = cell_cost.ravel()
        flat = blocked.ravel()
        if self.nodes is not None:
            cost, flat = cost[self.nodes], flat[self.nodes]
        data = self.step * 0.5 * (cost[self.a] + cost[self.b])
        if extra:
            data[flat[self.a] | flat[self.b]] = BLOCKED_STEP
        m = csr_matrix((data, self.b, self.indptr), shape=(self.n, self.n))
        grid, world = self.grid, self.world
        free = ~blocked
        s_iy, s_ix = grid.cell(*world.robot.start[:2])
        g_iy, g_ix = grid.cell(*world.robot.goal[:2])
        g_h = int(
            np.argmin(
                [abs(math.remainder(world.robot.goal[2] - t, 2 * math.pi)) for t in grid.headings]
            )
        )
        start = _nearest_free(free[0], s_iy, s_ix)
        goal = _nearest_free(free[g_h], g_iy, g_ix)
        if start is None or goal is None:
            return None
        s = int(np.ravel_multi_index((0, *start), self.shape))
        t = int(np.ravel_multi_index((g_h, *goal), self.shape))
        if self.nodes is not None:  # the start's and goal's poses in this lattice's numbering
            at = np.searchsorted(self.nodes, [s, t])
            if np.any(at >= self.n) or np.any(self.nodes[np.minimum(at, self.n - 1)] != [s, t]):
                return None  # outside the band (the caller blocks what is outside it)
            s, t = int(at[0]), int(at[1])
        # Limited: nothing is settled through a blocked edge (a far cheaper search on a
        # map with much blocked).
        dist, pred = dijkstra(m, indices=s, return_predecessors=True, limit=0.5 * BLOCKED_STEP)
        if not dist[t] < BLOCKED_STEP:
            return None
        out = []
        k = t
        while k != s and k >= 0:
            out.append(k)
            k = int(pred[k])
        out.append(s)
        out.reverse()
        poses = np.asarray(out) if self.nodes is None else self.nodes[np.asarray(out)]
        hs, ys, xs = np.unravel_index(poses, self.shape)
        return [(int(h), int(y), int(x)) for h, y, x in zip(hs, ys, xs, strict=True)]


def _offset(ny: int, nx: int, oy: int, ox: int, dy: int, dx: int) -> tuple[slice, slice, slice]:
    """Cells ``a + (oy, ox)`` for every cell ``a`` whose step ``(dy, dx)`` (dy >= 0) stays
    on the grid, as a slice of a (heading, y, x) array."""
    x_lo = max(0, -dx)
    x_hi = nx - max(0, dx)
    return (slice(None), slice(oy, ny - dy + oy), slice(x_lo + ox, x_hi + ox))


def _nearest_free(free: np.ndarray, iy: int, ix: int, reach: int = 3) -> tuple[int, int] | None:
    """The free cell nearest (iy, ix) within ``reach`` cells."""
    best = None
    for dy in range(-reach, reach + 1):
        for dx in range(-reach, reach + 1):
            y, x = iy + dy, ix + dx
            if 0 <= y < free.shape[0] and 0 <= x < free.shape[1] and free[y, x]:
                d = dy * dy + dx * dx
                if best is None or d < best[0]:
                    best = (d, y, x)
    return None if best is None else (best[1], best[2])


__all__ = ["CROWDING", "KAPPAS", "DepthMap", "DepthRoute"]
