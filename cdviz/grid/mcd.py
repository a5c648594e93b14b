"""Resolution-optimal MCD: least summed displacement over grid paths and candidate poses.

Each movable obstacle gets a small set of candidate poses: its own pose (cost 0)
and pushes in ``directions`` directions at ``distances`` (rotations for
``motion="rotate"`` obstacles), each kept only if it stays in bounds, respects
``max_displacement`` and adds no overlap with fixed obstacles or with other
obstacles at their original poses. A label's set holds every (obstacle,
candidate) pair the path so far overlaps; its cost is, summed over obstacles, the
cheapest candidate the path has not ruled out. Two displaced obstacles landing on
each other are not modelled (checked afterwards; the next cheapest compatible
candidates are tried), nor displacements off the candidate set. A ``remove``
obstacle's only other candidate is "removed" at its weight, with no footprint. The
exact search runs in relaxed rounds (:mod:`cdviz.grid.lazy`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from cdviz.errors import CancelledError, CdvizError
from cdviz.geometry import footprint
from cdviz.grid.cspace import Item
from cdviz.grid.gc_pause import with_gc_paused
from cdviz.grid.graph import build_graph
from cdviz.grid.lattice import BUILD_TIME_LIMIT, default_headings, make_grid
from cdviz.grid.lazy import Layout
from cdviz.grid.outcome import Decode, finish
from cdviz.grid.result import Method, ReferenceResult
from cdviz.grid.search import bits
from cdviz.tolerances import OVERLAP_AREA
from cdviz.world import Obstacle, World

Price = Literal["distance", "weight"]
"""What a candidate costs: its displacement (MCD), or its obstacle's weight (MCR)."""
WEIGHT_TIE = 1e-3
"""With ``price="weight"``: cost per metre of a move on top of the weight, so among
places of one obstacle the nearest wins and the total still ranks by weight first."""
TURN_TIE = 1e-3
"""With ``price="distance"``: cost per metre of arc (extent x angle) of a turn of a
rotate-only obstacle. The MCD objective (:func:`cdviz.result.mcd_cost`) sums
translations only, so a turn about the pose origin costs nothing there; pricing it at
its full arc made the search push a rigid obstacle (0.135 m) rather than swing a door
(0 m). The tie keeps the smaller turn first and fewer turns ahead of more."""


@dataclass(frozen=True)
class Candidate:
    """One place an obstacle may go in the MCD reference."""

    pose: tuple[float, float, float]
    """The obstacle's pose there (x [m], y [m], theta [rad])."""
    cost: float
    """Its displacement: |dxy| [m]; for a turn of a rotate-only obstacle
    :data:`TURN_TIE` x extent x |dtheta| (the MCD objective counts no turns); for a
    removal the obstacle's weight (a removal of weight w costs as much as a w m push)."""
    removed: bool = False
    """Lifted away (``motion="remove"``): no footprint, no room needed; ``pose`` is the
    pose it is lifted from."""


@dataclass(frozen=True)
class Footprints:
    """Every obstacle's footprint at its own pose, and their tree (shared by candidates)."""

    geoms: list[BaseGeometry]
    tree: shapely.STRtree
    index: dict[str, int]
    """Obstacle id -> position in ``geoms``."""

    @classmethod
    def of(cls, world: World) -> Footprints:
        geoms = [footprint(o.shape, o.pose) for o in world.obstacles]
        return cls(geoms, shapely.STRtree(geoms), {o.id: k for k, o in enumerate(world.obstacles)})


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
    footprints: Footprints | None = None,
    price: Price = "distance",
) -> list[Candidate]:
    """The candidate poses of one movable obstacle, cheapest first; the first is its own.

    Translations (``rigid``, ``translate``): ``directions`` evenly spaced directions
    times ``distances``, snapped to whole grid steps (so the grid raster is shared).
    Rotations (``rotate``, not circles): +-``angles``. A ``remove`` obstacle has one
    candidate besides its own pose: removed, costing its weight, with no footprint (so no
    room is needed and nothing is checked). Pushes are kept only if the obstacle there
    stays in bounds, respects ``max_displacement`` and adds no overlap with fixed
    obstacles or other obstacles at their original poses. ``footprints``: the world's
    obstacle footprints and their tree, built once for all obstacles (else here).
    ``price="weight"``: a move costs the obstacle's weight (plus :data:`WEIGHT_TIE` per
    metre, so the nearest place still comes first), the MCR objective with each
    obstacle's motion limits kept.
    """
    if obstacle.motion == "remove":
        # Stays, or is lifted away at the cost of its weight: nothing else to try.
        return [
            Candidate(pose=obstacle.pose, cost=0.0),
            Candidate(pose=obstacle.pose, cost=float(obstacle.weight), removed=True),
        ]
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
    elif obstacle.turns_in_place:
        for a in angles:
            for sgn in (1.0, -1.0):
                raw.setdefault((x, y, th + sgn * a), obstacle.shape.extent * a)
    limit = obstacle.max_displacement
    box = shapely.box(*world.bounds).buffer(1e-9)
    if footprints is None:
        footprints = Footprints.of(world)
    geoms, tree = footprints.geoms, footprints.tree
    me = footprints.index[obstacle.id]
    here = geoms[me]
    before = {
        int(q): here.intersection(geoms[int(q)]).area
        for q in tree.query(here, predicate="intersects")
        if int(q) != me
    }
    out = [Candidate(pose=(x, y, th), cost=0.0)]
    ranked = [
        (pose, cost)
        for pose, cost in sorted(raw.items(), key=lambda kv: (kv[1], kv[0]))
        if limit is None or math.hypot(pose[0] - x, pose[1] - y) <= limit + 1e-9
    ]
    if not ranked:
        return out
    # All footprints at once: a translation shifts the obstacle's own footprint's
    # coordinates (one vectorised call), a rotation is built on its own.
    shifted = [k for k, (pose, _) in enumerate(ranked) if pose[2] == th]
    there = np.empty(len(ranked), dtype=object)
    if shifted:
        offsets = np.array([(ranked[k][0][0] - x, ranked[k][0][1] - y) for k in shifted])
        copies = np.array([here] * len(shifted), dtype=object)
        per = shapely.get_num_coordinates(here)
        there[shifted] = shapely.transform(copies, lambda c: c + np.repeat(offsets, per, axis=0))
    for k, (pose, _) in enumerate(ranked):
        if pose[2] != th:
            there[k] = footprint(obstacle.shape, pose)
    ok = shapely.contains(box, there)
    # Overlap with the others at their own poses must not grow.
    cand, other = tree.query(there, predicate="intersects")
    mine = other != me
    cand, other = cand[mine], other[mine]
    if len(cand):
        grown = shapely.area(
            shapely.intersection(there[cand], np.asarray(geoms, dtype=object)[other])
        )
        allowed = np.array([before.get(int(q), 0.0) for q in other]) + OVERLAP_AREA
        ok[cand[grown > allowed]] = False
    out.extend(
        Candidate(pose=pose, cost=_priced(obstacle, cost, price))
        for (pose, cost), good in zip(ranked, ok, strict=True)
        if good
    )
    return out


def _priced(obstacle: Obstacle, distance: float, price: Price) -> float:
    """A candidate's cost from its displacement (``distance``: |dxy|, or the arc of a
    turn of a rotate-only obstacle)."""
    if price == "weight":
        return float(obstacle.weight) + WEIGHT_TIE * distance
    if obstacle.motion == "rotate":
        return TURN_TIE * distance
    return distance


@with_gc_paused
def solve_mcd(
    world: World,
    resolution: float = 0.1,
    *,
    headings: int | None = None,
    method: Method = "exact",
    directions: int = 8,
    distances: Sequence[float] | None = None,
    time_limit: float = 60.0,
    build_time_limit: float = BUILD_TIME_LIMIT,
    cancel: Callable[[], bool] | None = None,
    late_bound: bool = True,
    price: Price = "distance",
    on_greedy: Callable[[ReferenceResult], None] | None = None,
    exact_s: float | None = None,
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
        build_time_limit: wall time the rasters may take [s]; past it a CdvizError says
            what to change (many obstacles or candidates on a fine grid).
        cancel: a callable returning True to stop early.
        late_bound: when the greedy path comes in past ``time_limit``, still compute a
            lower bound (the reference states one); False returns the path at once with
            the trivial bound 0 (a planner's route, which needs no bound).
        price: ``distance`` (MCD), or ``weight``: the least summed weight of the obstacles
            moved, each within its motion limits (an MCR route for a world whose
            obstacles cannot all be pushed anywhere); see :func:`candidates`.
        on_greedy: with ``exact``, called with the greedy pass's answer (status
            ``greedy``) before the exact search starts: a route to use meanwhile.
        exact_s: the exact search gets at most this long [s] after the greedy pass
            (within ``time_limit``); None: the whole of ``time_limit``.
    """
    t0 = time.perf_counter()
    if method not in ("exact", "greedy"):
        raise CdvizError(f"unknown method {method!r}; allowed: exact, greedy")
    k = default_headings(world) if headings is None else headings
    movable = world.movable
    groups: list[list[Candidate]] = []
    shared = Footprints.of(world)
    for o in movable:
        if cancel is not None and cancel():
            raise CancelledError("reference cancelled while choosing candidates")
        if time.perf_counter() > t0 + build_time_limit:
            raise CdvizError(
                f"choosing the MCD candidates of {len(movable)} movable obstacles did not "
                "finish within its time limit; use a coarser resolution, fewer candidate "
                "directions or distances, or a longer build_time_limit"
            )
        groups.append(
            candidates(
                world,
                o,
                resolution=resolution,
                directions=directions,
                distances=distances,
                footprints=shared,
                price=price,
            )
        )
    grid = make_grid(world, resolution, k, sum(len(g) for g in groups))
    items: list[Item] = []
    base: list[int] = []
    for o, group in zip(movable, groups, strict=True):
        base.append(len(items))
        items.extend(Item(o, c.pose, removed=c.removed) for c in group)
    graph = build_graph(world, grid, items, cancel, t0 + build_time_limit)
    cost_of, decode = _candidate_costs(movable, groups, base)
    result = finish(
        graph,
        cost_of,
        method=method,
        time_limit=time_limit,
        t0=t0,
        objective="mcd",
        cost_kind="distance",
        decode=decode,
        cancel=cancel,
        late_bound=late_bound,
        exact_s=exact_s,
        on_greedy=None
        if on_greedy is None
        else lambda greedy: on_greedy(_repriced(greedy, movable, groups)),
        layout=Layout(
            base=base, sizes=[len(g) for g in groups], costs=[[c.cost for c in g] for g in groups]
        ),
    )
    return _repriced(result, movable, groups)


def _candidate_costs(
    movable: Sequence[Obstacle], groups: Sequence[Sequence[Candidate]], base: Sequence[int]
) -> tuple[Callable[[int], float], Decode]:
    """The search's cost of an item set, and what a final set means.

    Bit ``base[n] + c`` is obstacle n's candidate c; an obstacle whose own pose
    (candidate 0) the path overlaps pays its cheapest candidate the path left free.
    """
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
            for b in bits(s & stay_mask):
                n = group_of[b]
                c = first_free(s, n)
                if c >= len(costs[n]):
                    v = math.inf
                    break
                v += costs[n][c]
            cache[s] = v
        return v

    def decode(s: int) -> tuple[tuple[str, ...], tuple, tuple, tuple[str, ...]]:
        blocked = {group_of[b] for b in bits(s & stay_mask)}
        choice = {n: first_free(s, n) for n in blocked}
        conflicts = _resolve_conflicts(movable, groups, base, s, choice)
        ids = tuple(movable[n].id for n in sorted(choice))
        targets = tuple(
            (movable[n].id, groups[n][choice[n]].pose)
            for n in sorted(choice)
            if not groups[n][choice[n]].removed
        )
        removed = tuple(movable[n].id for n in sorted(choice) if groups[n][choice[n]].removed)
        return ids, targets, conflicts, removed

    return cost_of, decode


def _repriced(
    result: ReferenceResult, movable: Sequence[Obstacle], groups: Sequence[Sequence[Candidate]]
) -> ReferenceResult:
    """The result at the cost of the candidates it reports, pushes and removals (the
    conflict repair may have picked dearer candidates than the search priced)."""
    if not result.feasible:
        return result
    index = {o.id: n for n, o in enumerate(movable)}
    total = 0.0
    for oid, pose in result.targets:
        total += next(c.cost for c in groups[index[oid]] if c.pose == pose and not c.removed)
    for oid in result.removed:
        total += next(c.cost for c in groups[index[oid]] if c.removed)
    if abs(total - result.cost) <= 1e-9:
        return result
    return dataclasses.replace(
        result,
        cost=total,
        optimal=False,
        status="time_limit" if result.optimal else result.status,
        message=result.message + f"; conflict repair raised the cost to {total:g}",
    )


def _resolve_conflicts(
    movable: Sequence[Obstacle],
    groups: Sequence[Sequence[Candidate]],
    base: Sequence[int],
    s: int,
    choice: dict[int, int],
) -> tuple[tuple[str, str], ...]:
    """Change `choice` in place so displaced obstacles do not overlap each other.

    Tries, for each conflicting pair, the next cheapest candidate of either obstacle
    the path left free; a few rounds. Returns the pairs that still overlap.
    """

    def gone(n: int) -> bool:
        return groups[n][choice[n]].removed

    def geom(n: int) -> BaseGeometry:
        return footprint(movable[n].shape, groups[n][choice[n]].pose)

    def original_overlap(a: int, b: int) -> float:
        return (
            footprint(movable[a].shape, movable[a].pose)
            .intersection(footprint(movable[b].shape, movable[b].pose))
            .area
        )

    def conflicts() -> list[tuple[int, int]]:
        moved = [n for n in sorted(choice) if not gone(n)]  # a removed one is in no one's way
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
