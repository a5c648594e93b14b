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


def make_grid(world: World, resolution: float, headings: int) -> Grid:
    """The grid over the world's bounds with spacing ``resolution`` [m], the start a node."""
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
    return Grid(xs=xs, ys=ys, thetas=thetas, h=resolution)


def default_headings(world: World) -> int:
    """Headings per grid point: 1 for a circular robot (turning changes nothing), else 16."""
    return 1 if isinstance(world.robot.shape, Circle) else 16
