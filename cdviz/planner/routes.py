"""Candidate routes from global grid searches, sized from the problem.

A route is a grid path start -> goal (poses (N, 3)) with the movable obstacles
its conservative footprint overlaps. Three searches propose them, each over the
whole world (:mod:`cdviz.grid`):

- ``mcr``: the exact minimum-constraint-removal search (obstacle weights count).
  Its cost is 0 exactly when a collision-free route exists (every movable
  obstacle avoided), so the same search gives the free route.
- ``mcr-count``: the same search counting obstacles, when weights differ (a
  second homotopy class: through more, lighter obstacles or fewer heavy ones).
- ``mcd``: the resolution-optimal displacement search: each obstacle's candidate
  poses know its ``motion``, ``max_displacement`` and whether there is room to
  push it, so the route prefers what is cheap to clear.

Grids are sized from the world (:func:`grid_size`): the resolution grows until the
node count and the bitset memory fit their budgets, so a huge world gets a coarse
grid instead of exhausting memory (issue 14, item 2).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import shapely

from cdviz.errors import CancelledError
from cdviz.geometry import footprint, swept_pieces, wrap_angle
from cdviz.grid import (
    ReferenceResult,
    default_distances,
    seed_resolution,
    solve_mcd,
    solve_mcr,
)
from cdviz.grid.mcd import Price
from cdviz.tolerances import OVERLAP_AREA
from cdviz.world import World

NODE_BUDGET = 120_000
"""Grid nodes (x, y, heading) an MCR search may use; the resolution grows to fit."""
TURNING_NODE_BUDGET = 60_000
"""The same for a non-circular robot (each node's rasters cost more: headings, turns)."""
MCD_NODE_BUDGET = 40_000
"""Grid nodes for the displacement search (each node carries many more items)."""
COARSE_MCD_HEADINGS = 4
"""Headings of the coarse displacement search (``mcd_route(coarse=True)``)."""
MEMORY_BUDGET = 400e6
"""Bytes the item bitsets of one graph may take (nodes x words x 8 x 3 arrays)."""
ITEM_BUDGET = 3000
"""Candidate poses the displacement search may carry over all obstacles."""
PLANNER_HEADINGS = 8
"""Headings per grid point for a non-circular robot (the reference uses 16)."""
COARSE_MCR_SPACING = 0.2
"""Grid spacing [m] of the coarse MCR search over headings (``mcr_route(coarse=True)``),
the references' for a non-circular robot."""
COARSE_MCR_HEADINGS = 16
"""Headings of the coarse MCR search, at most (the references' 16): coarser in position
than the planner's grid, finer in heading, with no more nodes than it."""
SMOOTH_MARGIN = 0.01
"""Clearance a shortcut keeps from what it must not touch [m] (the check is exact
geometry, the later verification samples: keep a little room)."""


@dataclass(frozen=True, eq=False)
class Route:
    """A candidate route from a grid search."""

    name: str
    """Which search proposed it: ``free``, ``mcr``, ``mcr-count``, ``mcd`` or ``mcdw``
    (the displacement search priced by weight), with ``-1h``, ``-c`` or ``-h<turn>``,
    then ``-g`` for the greedy pass of a displacement search sent ahead of its exact one."""
    path: np.ndarray
    """Grid poses start .. goal (N, 3); consecutive poses are grid edges."""
    obstacle_ids: tuple[str, ...]
    """Movable obstacles the route overlaps (MCR: to remove; MCD: to displace)."""
    cost: float
    """The search's cost: summed weight, count, or candidate displacement [m]."""
    status: str
    """The search's status (``optimal``, ``time_limit``, ``greedy``)."""
    resolution: float
    """Grid spacing [m]."""
    elapsed_s: float
    """Search time, grid build included [s]."""
    targets: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    """MCD: (obstacle id, pose) the search displaces each obstacle to; the route is
    clear of them there."""


def grid_size(
    world: World,
    *,
    node_budget: int | None = None,
    items: int = 0,
    one_heading: bool = False,
    max_headings: int = PLANNER_HEADINGS,
) -> tuple[float, int]:
    """Resolution [m] and headings for a search on this world within the budgets.

    Starts from the references' resolution (0.05 m for a robot smaller than
    0.25 m, else 0.1 m; headings as :func:`cdviz.grid.seed_resolution`, at
    most ``max_headings`` (default :data:`PLANNER_HEADINGS`), or 1 with
    ``one_heading``: the robot keeps its start heading and only translates, exact
    for that motion, many times faster to build and blind only to passages that
    need a turn) and coarsens until
    ``width * height / res^2 * headings`` fits ``node_budget`` (default
    :data:`NODE_BUDGET`, :data:`TURNING_NODE_BUDGET` with several headings)
    and the bitsets of ``items`` items fit :data:`MEMORY_BUDGET`.
    """
    _, headings = seed_resolution(world)
    # Half the reference's headings: the routes only steer the refinement, which
    # is checked exactly; the grid build is linear in the headings.
    headings = 1 if one_heading else max(1, min(headings, max_headings))
    if node_budget is None:
        node_budget = NODE_BUDGET if headings == 1 else TURNING_NODE_BUDGET
    res = 0.05 if world.robot.shape.extent < 0.25 else 0.1
    xmin, ymin, xmax, ymax = world.bounds
    area = (xmax - xmin) * (ymax - ymin)
    words = max(1, math.ceil(max(items, 1) / 64))
    nodes_by_memory = MEMORY_BUDGET / (words * 8 * 3)
    nodes = max(1.0, min(float(node_budget), nodes_by_memory))
    res = max(res, math.sqrt(area * headings / nodes))
    return res, headings


def _route(name: str, result: ReferenceResult, started: float) -> Route | None:
    if not result.feasible:
        return None
    return Route(
        name=name,
        path=np.asarray(result.path, dtype=float),
        obstacle_ids=tuple(result.obstacle_ids),
        cost=float(result.cost),
        status=result.status,
        resolution=result.resolution,
        elapsed_s=time.perf_counter() - started,
        targets=tuple(result.targets),
    )


def mcr_route(
    world: World,
    *,
    count: bool = False,
    one_heading: bool = False,
    heading: float | None = None,
    coarse: bool = False,
    time_limit: float = 1.0,
    cancel: Callable[[], bool] | None = None,
) -> Route | None:
    """The exact (or, when time runs out, greedy) MCR route; None when there is none.

    Named ``free`` when it overlaps nothing (a collision-free route), else ``mcr``
    (``mcr-count`` with ``count``); ``one_heading`` searches at the start heading
    only (see :func:`grid_size`) and appends ``-1h`` to the name. ``heading`` [rad]:
    at that one heading instead (a box that fits a gap only sideways), the route
    turning in place at the start and the goal; the name ends ``-h<degrees>``.
    ``coarse``: at a spacing of at least :data:`COARSE_MCR_SPACING` and up to
    :data:`COARSE_MCR_HEADINGS` headings (as many as keep the nodes within the fine
    grid's), named ``-c``. A grid sees a passage only where
    its nodes and headings happen to line up with it (its occupancy is conservative),
    so a coarser grid is not a worse one but another one: on circles-dense-s17-002 the
    box robot's count is 4 at the planner's 0.106 m over 8 or 16 headings and at
    0.18 m, 3 at 0.2 m; on boxes-s23-004 it is 3 over 8 headings at 0.106, 0.15 or
    0.2 m, and 2 over 16 at 0.13, 0.15 or 0.2 m.
    """
    started = time.perf_counter()
    if heading is not None:
        return _at_heading(world, heading, count=count, time_limit=time_limit, cancel=cancel)
    res, headings = grid_size(world, items=len(world.movable), one_heading=one_heading)
    if coarse:
        res, headings = coarse_mcr_grid(res, headings)
    result = solve_mcr(
        world,
        res,
        headings=headings,
        cost="count" if count else "weight",
        time_limit=time_limit,
        cancel=cancel,
    )
    name = "mcr-count" if count else "mcr"
    if result.feasible and not result.obstacle_ids:
        name = "free"
    return _route(name + ("-1h" if one_heading else "-c" if coarse else ""), result, started)


def coarse_mcr_grid(res: float, headings: int) -> tuple[float, int]:
    """The coarse MCR grid's (spacing [m], headings) for a fine grid of ``res`` and
    ``headings``: at least :data:`COARSE_MCR_SPACING`, and more headings (up to
    :data:`COARSE_MCR_HEADINGS`) only as far as the coarser spacing pays for them, so
    it never has more nodes than the fine grid (a large world already at 0.2 m keeps
    its headings). One heading (a disk, or the start heading only) stays one."""
    coarse = max(res, COARSE_MCR_SPACING)
    if headings <= 1:
        return coarse, headings
    affordable = math.floor(headings * (coarse / res) ** 2 + 1e-9)
    return coarse, max(headings, min(COARSE_MCR_HEADINGS, affordable))


def _at_heading(
    world: World,
    heading: float,
    *,
    count: bool,
    time_limit: float,
    cancel: Callable[[], bool] | None,
) -> Route | None:
    """:func:`mcr_route` at one fixed heading, turning in place at both ends."""
    robot = world.robot
    turned = dataclasses.replace(
        world,
        robot=dataclasses.replace(
            robot, start=(*robot.start[:2], heading), goal=(*robot.goal[:2], heading)
        ),
    )
    route = mcr_route(turned, count=count, one_heading=True, time_limit=time_limit, cancel=cancel)
    if route is None:
        return None
    degrees = round(math.degrees(wrap_angle(heading - robot.start[2])))
    return dataclasses.replace(
        route,
        name=route.name.replace("-1h", f"-h{degrees}"),
        path=np.vstack([np.asarray(robot.start), route.path, np.asarray(robot.goal)]),
    )


def _mcd_distances(world: World) -> tuple[float, ...]:
    """Push distances for the displacement search, fewer when there are many obstacles."""
    full = default_distances(world)
    pushes = 8 * len(full)
    if len(world.movable) * (1 + pushes) <= ITEM_BUDGET:
        return full
    d = 2 * world.robot.shape.extent
    return tuple(d * f for f in (0.5, 1.0, 2.0))


def mcd_route(
    world: World,
    *,
    one_heading: bool = False,
    coarse: bool = False,
    turns_only: bool = False,
    time_limit: float = 1.0,
    cancel: Callable[[], bool] | None = None,
    price: Price = "distance",
    on_greedy: Callable[[Route], None] | None = None,
    exact_s: float | None = None,
) -> Route | None:
    """The displacement-cost route (:func:`cdviz.grid.solve_mcd`); None when none.

    ``one_heading``: at the start heading only (:func:`grid_size`), named ``mcd-1h``.
    ``coarse``: over :data:`COARSE_MCD_HEADINGS` headings on half the nodes, named
    ``mcd-c`` (built in about half the time: a route sooner, and a different one).
    ``turns_only``: only the obstacles that turn in place may move
    (:attr:`~cdviz.world.Obstacle.turns_in_place`), every other movable one is held
    fixed, named ``mcd-turns`` (``mcdw-turns`` by weight: an MCR route that moves only
    doors). MCD counts no turns, so where turning the doors clears a route that plan
    displaces nothing; with their few candidates alone the
    search takes a fraction of the full one's time (doors-rotate-s23-001: 0.2 s, where
    the full search over headings needs 0.45-0.7 s and, cut by its limit, returns a
    route that pushes a disk). With ``coarse`` it runs on the coarse MCR grid
    (:func:`coarse_mcr_grid`: 0.2 m, up to 16 headings), named ``mcd-turns-c``: which
    passages past the doors a grid sees depends on where its nodes fall
    (doors-rotate-s43-005 has a doors-only route at 0.2 m over 16 headings and none at
    the planner's 0.13 m over 8; doors-rotate-s23-001 the other way round).
    ``price="weight"``: the same search priced by the weight of what moves (``mcdw``):
    MCR within each obstacle's motion limits, which the exact MCR search ignores.
    ``on_greedy``: called with the search's greedy route (its name ending ``-g``) before
    the exact search starts, which may take several times as long and often ends on
    the same path.
    ``exact_s``: the exact search gets at most this long [s] after the greedy pass
    (:func:`cdviz.grid.solve_mcd`); None: until ``time_limit``.
    """
    started = time.perf_counter()
    if turns_only:
        world = world.with_fixed(o.id for o in world.movable if not o.turns_in_place)
    if not world.movable:
        return None
    distances = _mcd_distances(world)
    items = len(world.movable) * (1 + 8 * len(distances))
    base = ("mcdw" if price == "weight" else "mcd") + ("-turns" if turns_only else "")
    name = f"{base}-1h" if one_heading else (f"{base}-c" if coarse else base)
    coarse_mcd = coarse and not turns_only  # turns only: its coarse grid is the MCR one
    res, headings = grid_size(
        world,
        node_budget=MCD_NODE_BUDGET // 2 if coarse_mcd else MCD_NODE_BUDGET,
        items=items,
        one_heading=one_heading,
        max_headings=COARSE_MCD_HEADINGS if coarse_mcd else PLANNER_HEADINGS,
    )
    if coarse and turns_only:
        res, headings = coarse_mcr_grid(res, headings)
    result = solve_mcd(
        world,
        res,
        headings=headings,
        distances=distances,
        time_limit=time_limit,
        cancel=cancel,
        # A route needs no lower bound: past the time limit, return the greedy path.
        late_bound=False,
        price=price,
        exact_s=exact_s,
        on_greedy=None
        if on_greedy is None
        else lambda greedy: _greedy_route(on_greedy, f"{name}-g", greedy, started),
    )
    return _route(name, result, started)


def _greedy_route(
    on_greedy: Callable[[Route], None], name: str, result: ReferenceResult, started: float
) -> None:
    route = _route(name, result, started)
    if route is not None:
        on_greedy(route)


# --------------------------------------------------------------------------- smoothing


class _Clearance:
    """What a shortcut must not overlap: fixed obstacles, movable ones outside the
    allowed set (both grown by :data:`SMOOTH_MARGIN`) and the outside of the bounds."""

    def __init__(self, world: World, allowed: Sequence[str]):
        keep = set(allowed)
        self.shape = world.robot.shape
        blocked = [
            footprint(o.shape, o.pose).buffer(SMOOTH_MARGIN, quad_segs=4)
            for o in world.obstacles
            if not o.movable or o.id not in keep
        ]
        self.blocked = blocked
        self.tree = shapely.STRtree(blocked) if blocked else None
        self.box = shapely.box(*world.bounds).buffer(-SMOOTH_MARGIN, join_style="mitre")

    def clear(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether moving a -> (b's x, y at a's heading) -> b touches nothing blocked."""
        mid = (float(b[0]), float(b[1]), float(a[2]))
        pieces = swept_pieces(self.shape, tuple(a), mid)
        if abs(float(b[2]) - float(a[2])) > 1e-12:
            pieces += swept_pieces(self.shape, mid, tuple(b))
        if not all(self.box.contains(p) for p in pieces):
            return False
        if self.tree is None:
            return True
        # The pieces are tested one by one and joined only when that cannot decide:
        # the union's overlap is at least the largest piece's and at most their sum
        # (joining them cost as much as the rest of the test).
        hits = self.tree.query(pieces, predicate="intersects")
        swept = None
        for q in np.unique(hits[1]):
            blocked = self.blocked[int(q)]
            areas = [pieces[int(k)].intersection(blocked).area for k in hits[0][hits[1] == q]]
            if max(areas) > OVERLAP_AREA:
                return False
            if sum(areas) > OVERLAP_AREA:
                swept = shapely.union_all(pieces) if swept is None else swept
                if swept.intersection(blocked).area > OVERLAP_AREA:
                    return False
        return True


def smooth(
    world: World,
    path: np.ndarray,
    allowed: Sequence[str] = (),
    cancel: Callable[[], bool] | None = None,
) -> np.ndarray:
    """The grid path with shortcuts: from each kept pose, a far later pose reachable
    by one straight move then a turn in place (what
    :func:`cdviz.grid.path_motion` does between two poses) that overlaps no
    fixed obstacle, no movable obstacle outside ``allowed`` and stays in the bounds.

    The route's obstacle set can only shrink; MCD depths may change (the
    displacement stage measures them, the best verified plan wins). ``cancel`` is
    polled before each jump (a long route on a big world takes up to a second).

    Raises:
        CancelledError: ``cancel()`` became true.
    """
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    if len(path) <= 2:
        return path.copy()
    check = _Clearance(world, allowed)
    out = [path[0]]
    i, n = 0, len(path)
    while i < n - 1:
        if cancel is not None and cancel():
            raise CancelledError("route smoothing cancelled")
        # Doubling then bisection for a far clear pose: clearance is not monotone
        # along the path, so this is a heuristic, but every kept jump is checked.
        best, step = i + 1, 1
        while i + step < n and check.clear(path[i], path[i + step]):
            best = i + step
            step *= 2
        lo, hi = best, min(n, i + step)
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if check.clear(path[i], path[mid]):
                lo = mid
            else:
                hi = mid
        out.append(path[lo])
        i = lo
    return np.asarray(out)
