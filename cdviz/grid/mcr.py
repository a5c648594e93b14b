"""Exact MCR on the grid: the fewest (or lightest) movable obstacles to remove."""

from __future__ import annotations

import time
from collections.abc import Callable

from cdviz.errors import CdvizError
from cdviz.grid.cspace import Item
from cdviz.grid.gc_pause import with_gc_paused
from cdviz.grid.graph import build_graph
from cdviz.grid.lattice import BUILD_TIME_LIMIT, default_headings, make_grid
from cdviz.grid.outcome import finish
from cdviz.grid.result import CostKind, Method, ReferenceResult
from cdviz.grid.search import bits
from cdviz.world import World


def movable_items(world: World) -> list[Item]:
    """One item per movable obstacle, at its own pose (MCR's items)."""
    return [Item(o, o.pose) for o in world.movable]


@with_gc_paused
def solve_mcr(
    world: World,
    resolution: float = 0.1,
    *,
    headings: int | None = None,
    method: Method = "exact",
    cost: CostKind = "weight",
    time_limit: float = 60.0,
    build_time_limit: float = BUILD_TIME_LIMIT,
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
        build_time_limit: wall time the rasters may take [s]; past it a CdvizError says
            what to change (many obstacles or candidates on a fine grid).
        cancel: a callable returning True to stop early (treated as the time limit).

    Returns:
        A :class:`ReferenceResult` with the path, the obstacles to remove and the bound.
    """
    t0 = time.perf_counter()
    if method not in ("exact", "greedy"):
        raise CdvizError(f"unknown method {method!r}; allowed: exact, greedy")
    if cost not in ("weight", "count"):
        raise CdvizError(f"unknown cost {cost!r}; allowed: weight, count")
    k = default_headings(world) if headings is None else headings
    movable = world.movable
    grid = make_grid(world, resolution, k, len(movable))
    graph = build_graph(world, grid, movable_items(world), cancel, t0 + build_time_limit)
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

    return finish(
        graph,
        cost_of,
        method=method,
        time_limit=time_limit,
        t0=t0,
        objective="mcr",
        cost_kind=cost,
        decode=lambda s: (tuple(movable[b].id for b in bits(s)), (), (), ()),
        cancel=cancel,
    )
