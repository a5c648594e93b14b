"""Per grid node and edge: what blocks it and which items it overlaps (before contraction)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from cdviz.errors import CancelledError, CdvizError
from cdviz.geometry import body_vertices
from cdviz.grid.cspace import Item, RobotCSpace
from cdviz.grid.lattice import Grid, check_grid_size
from cdviz.grid.raster import rasterise
from cdviz.world import World

_EPS = 1e-9
"""Slack on the world bounds [m]."""

Raster = tuple[tuple[int, int, int, int], np.ndarray, list[tuple[int, int, int]]]
"""What :func:`cdviz.grid.raster.rasterise` returns: virtual box, mask, crossing edges."""


def words(n_items: int) -> int:
    """64-bit words per bitset of ``n_items`` items."""
    return max(1, (n_items + 63) // 64)


@dataclass
class Occupancy:
    """The rasters of the fixed obstacles, the bounds and the items over the grid."""

    free: np.ndarray
    """(K, NX, NY) nodes inside the bounds and clear of fixed obstacles."""
    turn_free: np.ndarray
    """(K, NX, NY) turns in place from heading k to k + 1 that are clear likewise."""
    node_words: np.ndarray
    """(K, NX, NY, W) uint64 bitsets: the items each node overlaps."""
    turn_words: np.ndarray
    """(K, NX, NY, W) uint64 bitsets: the items each turn overlaps."""
    extras: dict[tuple[int, int], int]
    """(direction, node a) -> items a straight edge crosses with neither end inside."""
    blocked_edges: set[tuple[int, int]]
    """(direction, node a) of straight edges that cross a fixed obstacle."""


def occupancy(
    world: World,
    grid: Grid,
    robot: RobotCSpace,
    items: Sequence[Item],
    cancel: Callable[[], bool] | None = None,
    deadline: float = math.inf,
) -> Occupancy:
    """Rasterise the bounds, the fixed obstacles and the items at every heading.

    Raises:
        CancelledError: ``cancel()`` said stop.
        CdvizError: the rasters were not done by ``deadline`` (``time.perf_counter()``
            [s]): a world of many obstacles or candidates on a fine grid.
    """
    K, NX, NY = grid.shape
    W = words(len(items))
    # Refused before anything is allocated (make_grid checks too, when it knows the items).
    check_grid_size(world, grid.h, K, len(items))
    free, turn_free = _inside_bounds(world, grid, robot)
    occ = Occupancy(
        free=free,
        turn_free=turn_free,
        node_words=np.zeros((K, NX, NY, W), dtype=np.uint64),
        turn_words=np.zeros((K, NX, NY, W), dtype=np.uint64),
        extras={},
        blocked_edges=set(),
    )
    fixed_items = [Item(o, o.pose) for o in world.fixed]
    # A robot that looks the same turned half way round (a box, a centred symmetric
    # polygon) has the same rasters at heading k and k + K/2: compute half, copy half.
    computed = K // 2 if half_turn_symmetric(world, K) else K
    for k in range(computed):
        guard = _Guard(cancel, deadline, len(items), grid)
        _add_fixed(occ, grid, robot, fixed_items, k, guard)
        _add_items(occ, grid, robot, items, k, guard)
    if computed < K:
        _mirror_half(occ, grid)
    return occ


def half_turn_symmetric(world: World, headings: int) -> bool:
    """Whether the grid's headings come in opposite pairs (an even count) and the robot's
    footprint is the same turned by pi about its pose origin."""
    if headings < 2 or headings % 2:
        return False
    vertices = body_vertices(world.robot.shape)
    turned = -vertices
    gaps = np.abs(vertices[:, None, :] - turned[None, :, :]).max(axis=2)  # (V, V)
    return bool(np.all(gaps.min(axis=1) <= 1e-9))


def _mirror_half(occ: Occupancy, grid: Grid) -> None:
    """Fill headings K/2..K-1 from 0..K/2-1 (nodes, turns, items, straight edges)."""
    K, NX, NY = grid.shape
    half = K // 2
    occ.free[half:] = occ.free[:half]
    occ.turn_free[half:] = occ.turn_free[:half]
    occ.node_words[half:] = occ.node_words[:half]
    occ.turn_words[half:] = occ.turn_words[:half]
    shift = half * NX * NY  # node index of heading k + K/2 minus that of heading k
    occ.blocked_edges |= {(d, n + shift) for d, n in occ.blocked_edges}
    occ.extras.update({(d, n + shift): bits for (d, n), bits in list(occ.extras.items())})


class _Guard:
    """Raises when the rasters should stop: a cancel, or the build's deadline passed."""

    def __init__(
        self, cancel: Callable[[], bool] | None, deadline: float, n_items: int, grid: Grid
    ) -> None:
        self.cancel = cancel
        self.deadline = deadline
        self.n_items = n_items
        self.grid = grid

    def __call__(self) -> None:
        if self.cancel is not None and self.cancel():
            raise CancelledError("reference cancelled while rasterising")
        if time.perf_counter() > self.deadline:
            K, NX, NY = self.grid.shape
            raise CdvizError(
                f"the grid reference's rasters ({NX} x {NY} x {K} nodes, {self.n_items} "
                "items) did not finish within its time limit; use a coarser resolution, "
                "fewer headings, fewer MCD candidates or a longer time limit"
            )


def _inside_bounds(world: World, grid: Grid, robot: RobotCSpace) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and turns whose footprint's bounding box lies inside the world box."""
    K, NX, NY = grid.shape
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
    return free, turn_free


def _clip(
    grid: Grid, box: tuple[int, int, int, int], mask: np.ndarray
) -> tuple[tuple[slice, slice], np.ndarray] | None:
    """The part of a virtual raster on the grid: grid slices and mask slice."""
    _, NX, NY = grid.shape
    i0, i1, j0, j1 = box
    a0, a1, b0, b1 = max(0, i0), min(NX, i1), max(0, j0), min(NY, j1)
    if a1 <= a0 or b1 <= b0:
        return None
    return (slice(a0, a1), slice(b0, b1)), mask[a0 - i0 : a1 - i0, b0 - j0 : b1 - j0]


def _on_grid(
    grid: Grid, crossing: Iterable[tuple[int, int, int]]
) -> Iterator[tuple[int, int, int]]:
    """The crossing edges (direction, i, j) whose first node is on the grid."""
    _, NX, NY = grid.shape
    for d, i, j in crossing:
        if 0 <= i < NX and 0 <= j < NY:
            yield d, i, j


def _add_fixed(
    occ: Occupancy,
    grid: Grid,
    robot: RobotCSpace,
    fixed_items: Sequence[Item],
    k: int,
    guard: _Guard,
) -> None:
    """Block the nodes, straight edges and turns at heading k that meet a fixed obstacle."""
    K = len(grid.thetas)
    for item in fixed_items:
        guard()
        box, inside, crossing = rasterise(grid, robot.cspace(item, k), True, guard.cancel)
        part = _clip(grid, box, inside)
        if part is not None:
            occ.free[k][part[0]] &= ~part[1]
        for d, i, j in _on_grid(grid, crossing):
            occ.blocked_edges.add((d, grid.node(k, i, j)))
        if K > 1:
            box, inside, _ = rasterise(grid, robot.cspace(item, k, True), False, guard.cancel)
            part = _clip(grid, box, inside)
            if part is not None:
                occ.turn_free[k][part[0]] &= ~part[1]


def _add_items(
    occ: Occupancy,
    grid: Grid,
    robot: RobotCSpace,
    items: Sequence[Item],
    k: int,
    guard: _Guard,
) -> None:
    """Set each item's bit on the nodes, straight edges and turns at heading k it overlaps."""
    K = len(grid.thetas)
    # Items that are one obstacle shifted by whole grid steps share one raster.
    cache: dict[tuple, tuple[tuple[int, int], Raster, Raster | None]] = {}
    for b, item in enumerate(items):
        guard()
        if item.removed:  # gone: it overlaps nothing
            continue
        word, bit = divmod(b, 64)
        # Whole grid steps and the fraction left over: equal fractions, equal rasters.
        fx = (item.pose[0] - grid.xs[0]) / grid.h
        fy = (item.pose[1] - grid.ys[0]) / grid.h
        mi, mj = math.floor(fx + 1e-7), math.floor(fy + 1e-7)
        key = (item.obstacle.id, round(item.pose[2], 9), round(fx - mi, 6), round(fy - mj, 6))
        if key in cache:
            (bi, bj), node_r, turn_r = cache[key]
            di, dj = mi - bi, mj - bj
        else:
            node_r = rasterise(grid, robot.cspace(item, k), True, guard.cancel)
            turn_r = (
                rasterise(grid, robot.cspace(item, k, True), False, guard.cancel) if K > 1 else None
            )
            cache[key] = ((mi, mj), node_r, turn_r)
            di, dj = 0, 0
        (i0, i1, j0, j1), inside, crossing = node_r
        part = _clip(grid, (i0 + di, i1 + di, j0 + dj, j1 + dj), inside)
        if part is not None:
            occ.node_words[k][part[0] + (word,)] |= part[1].astype(np.uint64) << np.uint64(bit)
        for d, i, j in _on_grid(grid, ((d, i + di, j + dj) for d, i, j in crossing)):
            edge = (d, grid.node(k, i, j))
            occ.extras[edge] = occ.extras.get(edge, 0) | (1 << b)
        if turn_r is not None:
            (i0, i1, j0, j1), inside, _ = turn_r
            part = _clip(grid, (i0 + di, i1 + di, j0 + dj, j1 + dj), inside)
            if part is not None:
                occ.turn_words[k][part[0] + (word,)] |= part[1].astype(np.uint64) << np.uint64(bit)
