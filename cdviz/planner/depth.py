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
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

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


def _signed_distance(geom, grid: _Grid, iy: slice, ix: slice) -> np.ndarray:
    """Signed distance [m] from the cell centres of the window ``iy, ix`` to ``geom``'s
    boundary (negative inside), exact at the centres."""
    X, Y = grid.centres(iy, ix)
    points = shapely.points(X, Y)
    boundary = geom.boundary
    d = shapely.distance(boundary, points)
    inside = shapely.contains_xy(geom, X, Y)
    return np.where(inside, -d, d)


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


def _field(geom, grid: _Grid, iy: slice, ix: slice, pad: int) -> np.ndarray:
    """Signed distance on the window grown by ``pad`` cells (cells off the grid too)."""
    big = _Grid(
        grid.x0 + (ix.start - pad) * grid.res,
        grid.y0 + (iy.start - pad) * grid.res,
        grid.res,
        ix.stop - ix.start + 2 * pad,
        iy.stop - iy.start + 2 * pad,
        grid.headings,
    )
    return _signed_distance(geom, big, slice(None), slice(None))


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
        pad = int(math.ceil(body.reach / res)) + 2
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
            sd = _field(geom, grid, iy, ix, pad) - FIXED_MARGIN
            shape = (iy.stop - iy.start, ix.stop - ix.start)
            for h, layer in enumerate(_depth_layers(sd, body, pad, shape)):
                blocked[h, iy, ix] |= layer > 0
            if stop():
                raise CancelledError("depth route cancelled")
        gaps = _gaps(world)
        self.layers: list[_Layer] = []
        for o in world.movable:
            if stop():
                raise CancelledError("depth route cancelled")
            geom = footprint(o.shape, o.pose)
            iy, ix = _window(grid, geom.bounds, body.reach + 2 * res)
            if iy.stop <= iy.start or ix.stop <= ix.start:
                continue
            sd = _field(geom, grid, iy, ix, pad)
            shape = (iy.stop - iy.start, ix.stop - ix.start)
            depth = [np.maximum(d, 0.0) for d in _depth_layers(sd, body, pad, shape)]
            if o.removable:
                depth = [np.where(d > 0.0, REMOVAL_DEPTH, 0.0) for d in depth]
            if o.max_displacement is not None:
                # Deeper than it may move: that pose cannot be cleared by this obstacle.
                for h, d in enumerate(depth):
                    blocked[h, iy, ix] |= d > o.max_displacement
            gap = math.inf if o.removable else gaps[o.id]  # a removal needs no room
            self.layers.append(_Layer(o.id, iy, ix, depth, gap))
        self.blocked = blocked
        self.build_s = time.perf_counter() - t0

    def route(
        self,
        *,
        kappa: float = KAPPAS[0],
        crowding: float = CROWDING,
        factors: dict[str, float] | None = None,
        avoid: frozenset[str] = frozenset(),
    ) -> DepthRoute | None:
        """The cheapest route under ``length + kappa * integral of sum_i c_i * d_i``, with
        ``d_i`` the depth into obstacle i plus ``crowding`` times what exceeds its gap,
        and ``c_i`` its weight (twice for rotate-only) times ``factors[i]`` (default 1).
        Poses overlapping an obstacle in ``avoid`` are blocked. None: no route."""
        t0 = time.perf_counter()
        world, grid = self.world, self.grid
        factors = factors or {}
        cost = np.zeros(self.blocked.shape)
        blocked = self.blocked.copy() if avoid else self.blocked
        for layer in self.layers:
            o = world.obstacle(layer.id)
            c = _cost_of(o) * factors.get(layer.id, 1.0)
            for h, d in enumerate(layer.depth):
                if layer.id in avoid:
                    blocked[h, layer.iy, layer.ix] |= d > 1e-9
                    continue
                cost[h, layer.iy, layer.ix] += c * (d + crowding * np.maximum(d - layer.gap, 0.0))
        cells = _dijkstra(grid, blocked, 1.0 + kappa * cost, world)
        if cells is None:
            return None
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
        depths = {}
        for layer in self.layers:
            deepest = max(layer.at(h, iy, ix) for h, iy, ix in cells)
            if deepest > 1e-9:
                depths[layer.id] = deepest
        route = Route(
            name="depth-1h" if self.one_heading else "depth",
            path=path,
            obstacle_ids=tuple(depths),
            cost=float(sum(depths.values())),
            status="heuristic",
            resolution=grid.res,
            elapsed_s=self.build_s + time.perf_counter() - t0,
        )
        return DepthRoute(route, depths)


def depth_route(
    world: World,
    *,
    kappa: float = KAPPAS[0],
    crowding: float = 0.0,
    one_heading: bool = False,
    cancel: Callable[[], bool] | None = None,
) -> Route | None:
    """One depth route (see :class:`DepthMap`); None when the goal is unreachable."""
    found = DepthMap(world, one_heading=one_heading, cancel=cancel).route(
        kappa=kappa, crowding=crowding
    )
    return None if found is None else found.route


def _dijkstra(
    grid: _Grid, blocked: np.ndarray, cell_cost: np.ndarray, world: World
) -> list[tuple[int, int, int]] | None:
    """Cells (heading, iy, ix) of the cheapest path from the start's cell to the goal's."""
    H, ny, nx = blocked.shape
    n = H * ny * nx
    idx = np.arange(n).reshape(H, ny, nx)
    free = ~blocked
    rows, cols, vals = [], [], []
    res = grid.res
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = _offset(ny, nx, 0, 0, dy, dx)
        b = _offset(ny, nx, dy, dx, dy, dx)
        ok = free[a] & free[b]
        if dx and dy:  # a diagonal step also passes the two side cells
            ok &= free[_offset(ny, nx, dy, 0, dy, dx)] & free[_offset(ny, nx, 0, dx, dy, dx)]
        step = res * math.hypot(dx, dy)
        w = step * 0.5 * (cell_cost[a] + cell_cost[b])
        rows.append(idx[a][ok])
        cols.append(idx[b][ok])
        vals.append(w[ok])
    if H > 1:
        extent = world.robot.shape.extent
        turn = extent * 2 * math.pi / H
        for h in range(H):
            g = (h + 1) % H
            ok = free[h] & free[g]
            w = turn * 0.5 * (cell_cost[h] + cell_cost[g])
            rows.append(idx[h][ok])
            cols.append(idx[g][ok])
            vals.append(w[ok])
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    v = np.concatenate(vals)
    m = coo_matrix(
        (np.concatenate([v, v]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(n, n)
    ).tocsr()
    s_iy, s_ix = grid.cell(*world.robot.start[:2])
    g_iy, g_ix = grid.cell(*world.robot.goal[:2])
    s_h = 0
    g_h = int(
        np.argmin(
            [abs(math.remainder(world.robot.goal[2] - t, 2 * math.pi)) for t in grid.headings]
        )
    )
    start = _nearest_free(free[s_h], s_iy, s_ix)
    goal = _nearest_free(free[g_h], g_iy, g_ix)
    if start is None or goal is None:
        return None
    s = int(idx[s_h, start[0], start[1]])
    t = int(idx[g_h, goal[0], goal[1]])
    dist, pred = dijkstra(m, indices=s, return_predecessors=True)
    if not np.isfinite(dist[t]):
        return None
    out = []
    k = t
    while k != s and k >= 0:
        out.append(k)
        k = int(pred[k])
    out.append(s)
    out.reverse()
    hs, ys, xs = np.unravel_index(np.asarray(out), (H, ny, nx))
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


__all__ = ["CROWDING", "KAPPAS", "DepthMap", "DepthRoute", "depth_route"]
