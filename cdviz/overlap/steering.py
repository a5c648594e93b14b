"""Where each MPC step's goal parameter points: the goal, a grid guide, or a route.

**Dead ends.** Drawn straight at the goal, the robot can get stuck in front of a
fixed wall whose door is off to the side. Once a run makes no progress for half
the stall window with fixed obstacles about, the goal parameter becomes a point
along a grid path around the fixed obstacles (Dijkstra from the goal, computed
once per run; see :class:`Guide`) while they hide the goal; movable obstacles are
left to the overlap term.

**MCR's way through, weighed on the whole world.** The MPC sees only its
horizon, so on its own it keeps whichever way it first headed. So MCR first finds
a grid path (:meth:`Guide.weighted_route`) that pays ``mcr_route_penalty`` metres
per unit of weight for every movable obstacle it enters, follows a carrot point
along it (:class:`Route`) and does not avoid the obstacles the path enters.
``Steering(mcr_route=False)`` is the paper's plain MPC.

**Seeding with a given route.** ``Steering(guide_route=...)`` replaces that path
with one from outside (e.g. the exact MCR route on a grid), and ``route_release``
names the obstacles it removes.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from cdviz.geometry import CircleCover, footprint
from cdviz.overlap.circles import Circles
from cdviz.overlap.options import Steering
from cdviz.world import World

GUIDE_CELLS = 250_000
"""Most cells of a steering grid (the guide and MCR's route grid). Its arrays and
graph take about 150 bytes per cell (under 40 MB here) and Dijkstra over it about
0.3 s; a larger world gets a coarser grid (a 1 km square: 2 m cells, the 20 km
maximum: 40 m) instead of exhausting memory. The shipped worlds need < 30,000.
A coarse grid is only guidance: it may miss a gap or an obstacle smaller than its
cells, which the NLP's hard constraints still see."""


def guide_resolution(bounds: tuple[float, float, float, float], clearance: float) -> float:
    """The steering grid's cell size [m]: a third of the clearance (4-20 cm), coarser
    where the world would need more than :data:`GUIDE_CELLS` cells."""
    xmin, ymin, xmax, ymax = bounds
    res = float(np.clip(clearance / 3, 0.04, 0.2))
    # (w / res + 1) (h / res + 1) <= GUIDE_CELLS, solved for res with a little slack.
    w, h = xmax - xmin, ymax - ymin
    a = GUIDE_CELLS - 1.0
    b = w + h
    needed = (b + math.sqrt(b * b + 4 * a * w * h)) / (2 * a)
    return max(res, needed * 1.001)


class Route:
    """A carrot point along a given route (M, 3) for the goal parameter.

    The robot's progress is the arc length of its projection onto the route,
    searched only a little behind and ahead of the previous progress (so a route
    that doubles back is followed in order) and never decreasing. The carrot is
    the route point ``lookahead`` further on; within ``lookahead`` of the route's
    end, the goal itself.
    """

    def __init__(self, points: np.ndarray, goal: np.ndarray):
        xy = points[:, :2]
        keep = np.concatenate([[True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-9])
        self.xy = xy[keep]
        self.goal = goal
        seg = np.diff(self.xy, axis=0)
        self.length = np.linalg.norm(seg, axis=1)
        self.arc = np.concatenate([[0.0], np.cumsum(self.length)])
        self.progress = 0.0

    def _project(self, p: np.ndarray, window: float) -> float:
        a, b = self.xy[:-1], self.xy[1:]
        seg = b - a
        length2 = np.maximum(np.sum(seg**2, axis=1), 1e-18)
        t = np.clip(np.sum((p - a) * seg, axis=1) / length2, 0.0, 1.0)
        s = self.arc[:-1] + t * self.length
        d = np.linalg.norm(a + t[:, None] * seg - p, axis=1)
        ok = (s >= self.progress - 0.5) & (s <= self.progress + window)
        if not np.any(ok):
            return self.progress
        d = np.where(ok, d, np.inf)
        return float(s[int(np.argmin(d))])

    @property
    def remaining(self) -> float:
        """Route length left after the robot's progress [m]."""
        return float(self.arc[-1] - self.progress)

    def target(self, x: np.ndarray, lookahead: float) -> np.ndarray:
        if len(self.xy) < 2:
            return self.goal
        self.progress = max(self.progress, self._project(x[:2], lookahead + 1.0))
        s = self.progress + lookahead
        if s >= self.arc[-1]:
            return self.goal
        point = [float(np.interp(s, self.arc, self.xy[:, k])) for k in range(2)]
        return np.array([*point, self.goal[2]])


class Guide:
    """Where to steer when fixed obstacles stand between the robot and the goal.

    A receding-horizon planner with a goal term is drawn straight at the goal and
    can end in a dead end behind a fixed wall (for example in front of a partition
    with the door off to the side). The guide is a grid over the bounds, with the
    fixed covers grown by the robot's largest circle; Dijkstra from the goal gives
    every free cell its distance to go and its next cell. While the straight line
    to the goal is blocked by a fixed cover, the NLP's goal parameter is a point
    along that path (the farthest one in sight within the horizon's reach); once the
    goal is in sight, the goal itself. Movable obstacles are ignored: the NLP's
    overlap term decides about them.
    """

    def __init__(self, world: World, circles: Circles, clearance: float, goal: np.ndarray):
        xmin, ymin, xmax, ymax = world.bounds
        self.res = res = guide_resolution(world.bounds, clearance)
        self.circles = circles
        self.clearance = clearance
        self.goal = goal
        self.origin = (xmin, ymin)
        self.nx = nx = int(math.ceil((xmax - xmin) / res)) + 1
        self.ny = ny = int(math.ceil((ymax - ymin) / res)) + 1
        gx, gy = np.meshgrid(xmin + res * np.arange(nx), ymin + res * np.arange(ny))
        points = np.column_stack([gx.ravel(), gy.ravel()])  # (ny * nx, 2), row-major
        del gx, gy
        free = ~self._cells_near(circles.centers, circles.radii + clearance, strict=False)
        free &= (points[:, 0] >= xmin + clearance) & (points[:, 0] <= xmax - clearance)
        free &= (points[:, 1] >= ymin + clearance) & (points[:, 1] <= ymax - clearance)
        index = np.arange(nx * ny, dtype=np.int32).reshape(ny, nx)
        rows, cols, weights = [], [], []
        for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = index[0 : ny - di, max(0, -dj) : nx - max(0, dj)].ravel()
            b = index[di:ny, max(0, dj) : nx - max(0, -dj)].ravel()
            keep = free[a] & free[b]
            rows.append(a[keep])
            cols.append(b[keep])
            weights.append(np.full(int(keep.sum()), res * math.hypot(di, dj)))
        r = np.concatenate(rows)
        c = np.concatenate(cols)
        wt = np.concatenate(weights)
        graph = coo_matrix(
            (np.concatenate([wt, wt]), (np.concatenate([r, c]), np.concatenate([c, r]))),
            shape=(nx * ny, nx * ny),
        ).tocsr()
        self.points = points
        self.edges = (r, c, wt)  # undirected grid edges between free cells
        self.usable = np.zeros(nx * ny, dtype=bool)
        self.to_go = np.full(nx * ny, np.inf)
        self.next = np.arange(nx * ny)
        candidates = np.flatnonzero(free)
        if len(candidates) == 0:
            return
        start = candidates[np.argmin(np.linalg.norm(points[candidates] - goal[:2], axis=1))]
        to_go, predecessors = dijkstra(
            graph, directed=False, indices=int(start), return_predecessors=True
        )
        self.to_go = to_go
        self.usable = np.isfinite(to_go)
        self.next = np.where(predecessors >= 0, predecessors, np.arange(nx * ny))

    def weighted_route(
        self,
        start: np.ndarray,
        movable: Circles,
        weights: np.ndarray,
        radius: float,
        penalty: float,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """A grid path start -> goal (M, 2) that pays ``penalty * weight`` [m] for
        every movable obstacle it enters, besides its length, and the indices of the
        obstacles it enters; None if there is none.

        A cell is inside obstacle j when a disk of ``radius`` (the robot's largest
        circle) there overlaps one of j's circles, so an edge entering j's region
        pays for j once; a path is charged by the weights of the obstacles it
        crosses, as MCR is (leaving and re-entering one pays twice). This is the
        MCR choice made on the whole world at once: the MPC's overlap cost sees only
        its horizon and would keep whichever way it first headed.
        """
        r, c, wt = self.edges
        n = len(self.points)
        if len(r) == 0 or len(self.to_go) != n:
            return None
        enter_rc = np.zeros(len(r))
        enter_cr = np.zeros(len(r))
        masks: dict[int, np.ndarray] = {}
        for j in np.unique(movable.owner):
            own = movable.owner == j
            inside = self._cells_near(movable.centers[own], movable.radii[own] + radius)
            masks[int(j)] = inside
            enter_rc += weights[j] * (inside[c] & ~inside[r])
            enter_cr += weights[j] * (inside[r] & ~inside[c])
        graph = coo_matrix(
            (
                np.concatenate([wt + penalty * enter_rc, wt + penalty * enter_cr]),
                (np.concatenate([r, c]), np.concatenate([c, r])),
            ),
            shape=(n, n),
        ).tocsr()
        usable = np.flatnonzero(self.usable)
        if len(usable) == 0:
            return None
        first = usable[np.argmin(np.linalg.norm(self.points[usable] - start[:2], axis=1))]
        last = usable[np.argmin(np.linalg.norm(self.points[usable] - self.goal[:2], axis=1))]
        _, predecessors = dijkstra(
            graph, directed=True, indices=int(first), return_predecessors=True
        )
        path = [int(last)]
        while path[-1] != first:
            before = int(predecessors[path[-1]])
            if before < 0:
                return None
            path.append(before)
        cells = np.asarray(path[::-1])
        entered = np.array([j for j, inside in masks.items() if np.any(inside[cells])], dtype=int)
        return np.vstack([start[:2], self.points[cells], self.goal[:2]]), entered

    def _cells_near(
        self, centers: np.ndarray, reach: np.ndarray, strict: bool = True
    ) -> np.ndarray:
        """Which grid cells (ny * nx,) lie within ``reach`` (M,) [m] of a centre (M, 2)
        (``d < reach``; ``d <= reach`` unless ``strict``).

        Each disk marks only the window of cells around it, so memory is one mask
        of the grid whatever the number of circles (not cells x circles).
        """
        mask = np.zeros((self.ny, self.nx), dtype=bool)
        x0, y0 = self.origin
        res = self.res
        for (cx, cy), r in zip(np.asarray(centers).reshape(-1, 2), np.asarray(reach), strict=True):
            i0 = max(0, int(math.floor((cx - r - x0) / res)))
            i1 = min(self.nx - 1, int(math.ceil((cx + r - x0) / res)))
            j0 = max(0, int(math.floor((cy - r - y0) / res)))
            j1 = min(self.ny - 1, int(math.ceil((cy + r - y0) / res)))
            if i0 > i1 or j0 > j1:
                continue
            dx = x0 + res * np.arange(i0, i1 + 1) - cx
            dy = y0 + res * np.arange(j0, j1 + 1) - cy
            d2 = dy[:, None] ** 2 + dx[None, :] ** 2
            mask[j0 : j1 + 1, i0 : i1 + 1] |= d2 < r * r if strict else d2 <= r * r
        return mask.ravel()

    def _clear(self, points: np.ndarray) -> np.ndarray:
        """Whether points (N, 2) keep the clearance from every fixed circle; circles
        are looked up in a k-d tree, so memory grows with N, not N x circles."""
        if len(self.circles.radii) == 0:
            return np.ones(len(points), dtype=bool)
        reach = self.circles.radii + self.clearance
        near = self._tree.query_ball_point(points, r=float(np.max(reach)))
        clear = np.ones(len(points), dtype=bool)
        for k, idx in enumerate(near):
            if idx:
                d = np.linalg.norm(self.circles.centers[idx] - points[k], axis=1)
                clear[k] = bool(np.all(d > reach[idx]))
        return clear

    @functools.cached_property
    def _tree(self) -> cKDTree:
        return cKDTree(self.circles.centers)

    def _visible(self, a: np.ndarray, b: np.ndarray) -> bool:
        n = max(2, int(np.linalg.norm(b - a) / (self.res / 2)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        return bool(np.all(self._clear(a[None, :] + t * (b - a)[None, :])))

    def walled_off(self, x: np.ndarray) -> bool:
        """Whether no grid path leads from x (3,) round the fixed obstacles to the goal."""
        usable = np.flatnonzero(self.usable)
        if len(usable) == 0:
            return True
        gap = float(np.min(np.linalg.norm(self.points[usable] - x[:2], axis=1)))
        return gap > 1.5 * self.res

    def target(self, x: np.ndarray, reach: float) -> np.ndarray:
        """The goal parameter for an MPC step from pose x (3,)."""
        if self._visible(x[:2], self.goal[:2]) or not np.any(self.usable):
            return self.goal
        usable = np.flatnonzero(self.usable)
        node = usable[np.argmin(np.linalg.norm(self.points[usable] - x[:2], axis=1))]
        path = [node]
        length = 0.0
        while length < reach and self.next[path[-1]] != path[-1]:
            nxt = self.next[path[-1]]
            length += float(np.linalg.norm(self.points[nxt] - self.points[path[-1]]))
            path.append(nxt)
        for node in reversed(path):
            if self._visible(x[:2], self.points[node]):
                if self.next[node] == node:
                    # The goal's own cell: the goal itself may sit closer to a fixed
                    # cover than the grid's clearance (which is conservative).
                    return self.goal
                return np.array([*self.points[node], self.goal[2]])
        return np.array([*self.points[path[min(len(path) - 1, 1)]], self.goal[2]])


@dataclass(frozen=True)
class SteeringPlan:
    """How one run steers, chosen before its first MPC step."""

    guide: Guide | None
    """The grid around the fixed obstacles (for messages: walled off, narrow way)."""
    narrow: bool
    """Only a way narrower than the kept clearance was found on the grid."""
    steer: Guide | None
    """The guide that takes over once the run is held up; None: steer at the goal."""
    route: Route | None
    """A route followed from the first step (given, or MCR's weighted grid path)."""
    release: tuple[str, ...]
    """Movable obstacles the route removes anyway (MCR treats them as touched)."""


def choose_steering(
    world: World,
    steering: Steering,
    objective: str,
    cover: CircleCover,
    clearance_margin: float,
    fixed: Circles,
    movable: Circles,
    start: np.ndarray,
    goal: np.ndarray,
) -> SteeringPlan:
    """The grid guide, the route to follow (if any) and what that route releases.

    Args:
        world: the problem (bounds, robot shape, movable obstacles and weights).
        steering: what the caller asked for.
        objective: ``mcd``, ``mcr`` or ``shortest`` (only MCR weighs its way).
        cover: the robot's circles.
        clearance_margin: clearance kept from fixed covers [m].
        fixed: fixed obstacle circles (tight covers).
        movable: movable obstacle circles.
        start: (3,) the start pose.
        goal: (3,) the goal pose.
    """
    guide = None
    narrow = False
    robot_radius = float(np.max(cover.radii_array))
    if len(fixed.radii) and steering.guide:
        guide = Guide(world, fixed, robot_radius + clearance_margin, goal)
        if guide.walled_off(start):
            narrow = True
            # The grid may be too coarse for a narrow gap the NLP can pass: try again
            # with the robot's radius alone, less half a cell.
            guide = Guide(world, fixed, robot_radius - guide.res / 2, goal)
    # A start still walled off: steer at the goal itself (the message says so).
    steer = guide if guide is not None and not guide.walled_off(start) else None
    route = None
    release = steering.route_release
    if steering.guide_route is not None and len(steering.guide_route) >= 2:
        route = Route(np.asarray(steering.guide_route, dtype=float).reshape(-1, 3), goal)
        steer = None  # the route already goes round the fixed obstacles
    elif objective == "mcr" and steering.mcr_route and len(world.movable):
        grid = guide or Guide(world, fixed, robot_radius + clearance_margin, goal)
        # The grid's robot is a disk: a circular robot's own, else one of the robot's
        # area (the largest cover circle lets an L-shaped robot into gaps it cannot pass).
        area = footprint(world.robot.shape, (0.0, 0.0, 0.0)).area
        radius = max(robot_radius, math.sqrt(area / math.pi))
        weights = np.array([o.weight for o in world.movable])
        found = grid.weighted_route(start, movable, weights, radius, steering.mcr_route_penalty)
        if found is not None:
            path, entered = found
            route = Route(np.column_stack([path, np.zeros(len(path))]), goal)
            steer = None
            release = tuple(world.movable[j].id for j in entered)
    return SteeringPlan(guide, narrow, steer, route, release)
