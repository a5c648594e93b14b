"""The discretisation: a grid over x, y and headings, aligned so the start is a node."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cdviz.errors import CdvizError
from cdviz.world import Circle, World

# Straight moves at one heading: +x, +y, +x+y, +x-y (edges are undirected).
DIRECTIONS: tuple[tuple[int, int], ...] = ((1, 0), (0, 1), (1, 1), (1, -1))


@dataclass(frozen=True)
class Grid:
    """Grid points x, y [m] and headings theta [rad]; node = (k * NX + i) * NY + j."""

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

    def node(self, k: int, i: int, j: int) -> int:
        """Index of the node at heading k, x index i, y index j."""
        return (k * len(self.xs) + i) * len(self.ys) + j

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


BUILD_TIME_LIMIT = 60.0
"""Default wall time the rasters of a grid reference may take [s] (the searches have
their own ``time_limit``)."""
GRID_MEMORY_BUDGET = 1.0e9
"""Most memory a grid reference may take for its graph [bytes]; the search's labels have
their own budget (:data:`cdviz.grid.search.LABEL_MEMORY_BUDGET`). Together with the rest
of a solve this keeps every valid world within 2 GB."""
NODE_BYTES = 800
"""Memory per grid node, item sets aside [bytes] (measured: about 620 for a 30 x 30 m
world at 0.1 m and 16 headings: rasters, free edges, contraction, regions)."""
ITEM_WORD_BYTES = 24
"""Memory per grid node and 64 items of its set [bytes]: node and turn bitsets and the
regions' Python sets."""


def grid_bytes(nodes: int, n_items: int) -> float:
    """Estimated memory of a reference graph over ``nodes`` grid nodes and ``n_items`` items."""
    words = max(1, (n_items + 63) // 64)
    return float(nodes) * (NODE_BYTES + ITEM_WORD_BYTES * words)


def _axis_range(lo: float, hi: float, origin: float, h: float) -> tuple[int, int]:
    """Index range [i0, i1] of grid points origin + i h inside [lo, hi]."""
    return math.ceil((lo - origin) / h), math.floor((hi - origin) / h)


def node_count(world: World, resolution: float, headings: int) -> int:
    """Grid nodes at this spacing [m] and headings, counted without building the grid."""
    xmin, ymin, xmax, ymax = world.bounds
    sx, sy, _ = world.robot.start
    i0, i1 = _axis_range(xmin, xmax, sx, resolution)
    j0, j1 = _axis_range(ymin, ymax, sy, resolution)
    return max(0, i1 - i0 + 1) * max(0, j1 - j0 + 1) * headings


def finest_resolution(world: World, headings: int, n_items: int = 0) -> float:
    """The finest grid spacing [m] whose graph fits :data:`GRID_MEMORY_BUDGET`."""
    xmin, ymin, xmax, ymax = world.bounds
    per_node = grid_bytes(1, n_items)
    nodes = GRID_MEMORY_BUDGET / per_node / headings  # x-y points the budget allows
    # (w / h + 1)(d / h + 1) <= nodes, solved for h; then stepped up until it fits.
    w, d = xmax - xmin, ymax - ymin
    a = nodes - 1
    h = (w + d + math.sqrt((w + d) ** 2 + 4 * a * w * d)) / (2 * a) if a > 0 else max(w, d)
    h = float(f"{h:.2g}")  # a round number to show
    while grid_bytes(node_count(world, h, headings), n_items) > GRID_MEMORY_BUDGET:
        h = float(f"{h * 1.1:.2g}")
    return h


def check_grid_size(world: World, resolution: float, headings: int, n_items: int = 0) -> None:
    """Refuse, naming the finest resolution that fits, a grid beyond the memory budget."""
    nodes = node_count(world, resolution, headings)
    need = grid_bytes(nodes, n_items)
    if need > GRID_MEMORY_BUDGET:
        xmin, ymin, xmax, ymax = world.bounds
        raise CdvizError(
            f"a grid reference over {xmax - xmin:g} x {ymax - ymin:g} m at resolution "
            f"{resolution:g} m with {headings} headings and {n_items} items has {nodes} nodes "
            f"and would need about {need / 1e9:.3g} GB (the budget is "
            f"{GRID_MEMORY_BUDGET / 1e9:g} GB); use a resolution of at least "
            f"{finest_resolution(world, headings, n_items):g} m, fewer headings, fewer "
            "movable obstacles or smaller bounds"
        )


def make_grid(world: World, resolution: float, headings: int, n_items: int = 0) -> Grid:
    """The grid over the world's bounds with spacing ``resolution`` [m], the start a node.

    Raises:
        CdvizError: a bad resolution or heading count, or a grid whose graph with
            ``n_items`` items would pass :data:`GRID_MEMORY_BUDGET` (checked before
            anything is allocated).
    """
    if not resolution > 0 or not math.isfinite(resolution):
        raise CdvizError(f"resolution must be a finite number > 0 [m], got {resolution}")
    if headings < 1 or headings == 2:
        raise CdvizError(f"headings must be 1 or >= 3, got {headings}")
    check_grid_size(world, resolution, headings, n_items)
    xmin, ymin, xmax, ymax = world.bounds
    sx, sy, st = world.robot.start
    i0, i1 = _axis_range(xmin, xmax, sx, resolution)
    j0, j1 = _axis_range(ymin, ymax, sy, resolution)
    xs = sx + resolution * np.arange(i0, i1 + 1)
    ys = sy + resolution * np.arange(j0, j1 + 1)
    thetas = st + 2 * math.pi * np.arange(headings) / headings
    return Grid(xs=xs, ys=ys, thetas=thetas, h=resolution)


def default_headings(world: World) -> int:
    """Headings per grid point: 1 for a circular robot (turning changes nothing), else 16."""
    return 1 if isinstance(world.robot.shape, Circle) else 16


REFERENCE_NODES = 100_000
"""Most grid nodes (x, y, heading) a reference picks for itself (:func:`reference_grid`)."""
REFERENCE_NODE_OBSTACLES = 2.5e6
"""Most grid nodes times movable obstacles it picks: the rasters and the MCD candidates
grow with both (abcd, 53 obstacles and an L robot: 0.25 m and 8 headings, about 2 s of
grid build on one core)."""


def reference_grid(world: World) -> tuple[float, int]:
    """The finest grid a reference picks when none is given: resolution [m] and headings.

    A circular robot: 0.1 m, then 0.15, 0.2, 0.25, 0.3, 0.4, 0.5 m... A non-circular one:
    0.1 m with 16 headings, 0.15 and 0.2 m with 16, then 8 headings from 0.2 m on. The
    first that keeps the node count within :data:`REFERENCE_NODES` and nodes times
    movable obstacles within :data:`REFERENCE_NODE_OBSTACLES` (so a reference of the
    shipped worlds takes seconds, not minutes); what it picked is in the result.
    """
    circle = isinstance(world.robot.shape, Circle)
    steps = [0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0]
    ladder = (
        [(h, 1) for h in steps]
        if circle
        else [(0.1, 16), (0.15, 16), (0.2, 16)] + [(h, 8) for h in steps if h >= 0.2]
    )
    movable = max(1, len(world.movable))
    for res, k in ladder:
        nodes = node_count(world, res, k)
        if nodes <= REFERENCE_NODES and nodes * movable <= REFERENCE_NODE_OBSTACLES:
            return res, k
    res, k = ladder[-1]
    return max(res, finest_resolution(world, k, len(world.movable))), k
