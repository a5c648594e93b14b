"""Merging a triangulation's neighbouring parts while their union stays convex.

Shared by the sweeps (:func:`cdviz.geometry.sweep_parts`: every swept piece, hull
and union multiplies with the robot's part count) and stage 2's parts
(:func:`cdviz.displace.parts.merged_parts`). It imports nothing of cdviz, so the
geometry module can use it.
"""

from __future__ import annotations

import heapq

import numpy as np
import shapely
from shapely.geometry import Polygon as ShapelyPolygon

Edge = tuple[tuple[float, float], tuple[float, float]]
"""A polygon edge as its two end points, the smaller first (shared edges compare equal)."""


def edges_of(ring: np.ndarray) -> list[Edge]:
    """The edges of a ring of vertices (V, 2)."""
    pts = [(float(q[0]), float(q[1])) for q in ring]
    return [(a, b) if a <= b else (b, a) for a, b in zip(pts, pts[1:] + pts[:1], strict=True)]


def merge_neighbours(
    parts: tuple[np.ndarray, ...],
) -> tuple[list[ShapelyPolygon], dict[int, set[int]]]:
    """Merge neighbouring parts whose union is convex (to 1e-12 of its area).

    The merges happen in the order of a scan over all pairs restarted after each
    merge (the first pair (i, j), i < j, in list order), which is the order the
    quadratic scan this replaces used, so the parts are the same; only neighbours
    (parts sharing an edge of the triangulation) are ever tried, and a heap of
    the mergeable pairs keeps it near-linear (a 256-vertex star: 254 triangles in
    milliseconds instead of half a minute). Returns the parts (in slot order) and
    which of them are neighbours.
    """
    polys: dict[int, ShapelyPolygon] = {k: ShapelyPolygon(p) for k, p in enumerate(parts)}
    neighbours: dict[int, set[int]] = {k: set() for k in polys}
    edge_owner: dict[Edge, int] = {}
    for k, p in enumerate(parts):
        for key in edges_of(p):
            other = edge_owner.setdefault(key, k)
            if other != k:
                neighbours[k].add(other)
                neighbours[other].add(k)
    version = dict.fromkeys(polys, 0)
    heap: list[tuple[int, int, int, int]] = []

    def consider(i: int, j: int) -> None:
        i, j = min(i, j), max(i, j)
        union = shapely.union(polys[i], polys[j])
        if union.geom_type != "Polygon":
            return
        hull = union.convex_hull
        if hull.area - union.area <= 1e-12 * max(1.0, hull.area):
            heapq.heappush(heap, (i, j, version[i], version[j]))

    for i in polys:
        for j in neighbours[i]:
            if i < j:
                consider(i, j)
    while heap:
        i, j, vi, vj = heapq.heappop(heap)
        if i not in polys or j not in polys or version[i] != vi or version[j] != vj:
            continue
        polys[i] = shapely.union(polys[i], polys[j]).convex_hull
        del polys[j]
        version[i] += 1
        near = (neighbours[i] | neighbours.pop(j)) - {i, j}
        neighbours[i] = near
        for k in near:
            neighbours[k].discard(j)
            neighbours[k].add(i)
            consider(i, k)
    order = sorted(polys)
    slot = {k: n for n, k in enumerate(order)}
    return [polys[k] for k in order], {slot[k]: {slot[m] for m in neighbours[k]} for k in order}
