"""Seed routes: the exact-MCR path resampled as waypoints for the overlap stage."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from cdviz.errors import CdvizError
from cdviz.grid.lattice import finest_resolution
from cdviz.grid.mcr import solve_mcr
from cdviz.grid.result import CostKind, ReferenceResult
from cdviz.world import Circle, World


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
    16 headings and at least 0.2 m (abcd's L robot: about 3 s on 2 cores); in a world too
    large for that grid (:data:`cdviz.grid.lattice.GRID_MEMORY_BUDGET`), the finest
    spacing that fits.
    """
    res = 0.05 if world.robot.shape.extent < 0.25 else 0.1
    k = 1 if isinstance(world.robot.shape, Circle) else 16
    if k > 1:
        res = max(res, 0.2)
    # Large worlds get a coarser grid: the finest one that fits the memory budget.
    return max(res, finest_resolution(world, k, len(world.movable))), k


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
