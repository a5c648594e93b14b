"""Rasterise a union of c-space pieces onto the grid: nodes inside, edges crossing."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from cdviz.errors import CancelledError
from cdviz.grid.cspace import Piece, Pieces
from cdviz.grid.lattice import DIRECTIONS, Grid


def rasterise(
    grid: Grid,
    pieces: Sequence[Piece],
    edges: bool,
    cancel: Callable[[], bool] | None = None,
) -> tuple[tuple[int, int, int, int], np.ndarray, list[tuple[int, int, int]]]:
    """Grid points strictly inside the union of pieces, and the straight edges that
    meet it with neither end inside (thin slivers between grid points).

    Returns the virtual index box [i0, i1) x [j0, j1) (may reach past the grid),
    the (ni, nj) mask over it and the crossing edges as (direction, i, j) of
    their first node. Every other edge's set is the union of its end nodes' sets.
    ``cancel`` is looked at between chunks (a large obstacle covers many points).
    """

    def stop_if_cancelled() -> None:
        if cancel is not None and cancel():
            raise CancelledError("reference cancelled while rasterising")

    stack = Pieces(pieces)
    pad = 1 if edges else 0
    # Virtual indices (the grid extended past its ends), so a raster can be shifted.
    i0, i1, j0, j1 = grid.virtual_range(stack.bounds, pad)
    if i1 <= i0 or j1 <= j0:
        return (i0, i0, j0, j0), np.zeros((0, 0), dtype=bool), []
    gx, gy = np.meshgrid(
        float(grid.xs[0]) + grid.h * np.arange(i0, i1),
        float(grid.ys[0]) + grid.h * np.arange(j0, j1),
        indexing="ij",
    )
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    flat_inside = np.zeros(len(pts), dtype=bool)
    # Chunks keep the (n, P, m) temporaries small on long fixed walls.
    chunk = max(1, 200_000 // (stack.V.shape[0] * stack.V.shape[1]))
    for a in range(0, len(pts), chunk):
        stop_if_cancelled()
        flat_inside[a : a + chunk] = stack.contains(pts[a : a + chunk])
    inside = flat_inside.reshape(gx.shape)
    crossing: list[tuple[int, int, int]] = []
    if edges:
        # An edge meeting a piece has an end within half a diagonal of it.
        grown = Pieces(pieces, grow=0.75 * grid.h)
        near = np.zeros(len(pts), dtype=bool)
        for a in range(0, len(pts), chunk):
            stop_if_cancelled()
            near[a : a + chunk] = grown.contains(pts[a : a + chunk])
        near = near.reshape(gx.shape) & ~inside
        ni, nj = gx.shape
        for d, (di, dj) in enumerate(DIRECTIONS):
            ia = np.arange(max(0, -di), ni - max(0, di))
            ja = np.arange(max(0, -dj), nj - max(0, dj))
            if len(ia) == 0 or len(ja) == 0:
                continue
            aa = np.ix_(ia, ja)
            bb = np.ix_(ia + di, ja + dj)
            cand = (near[aa] | near[bb]) & ~inside[aa] & ~inside[bb]
            ci, cj = np.nonzero(cand)
            if len(ci) == 0:
                continue
            ii, jj = ia[ci], ja[cj]
            p0 = np.stack([gx[ii, jj], gy[ii, jj]], axis=1)
            p1 = np.stack([gx[ii + di, jj + dj], gy[ii + di, jj + dj]], axis=1)
            hit = np.zeros(len(p0), dtype=bool)
            for a in range(0, len(p0), chunk):
                stop_if_cancelled()
                hit[a : a + chunk] = stack.hits_segments(p0[a : a + chunk], p1[a : a + chunk])
            crossing.extend(
                (d, int(i) + i0, int(j) + j0) for i, j in zip(ii[hit], jj[hit], strict=True)
            )
    return (i0, i1, j0, j1), inside, crossing
