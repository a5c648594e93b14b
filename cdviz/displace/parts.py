"""Convex parts of a shape for stage 2: few, small, and their union contains the shape.

A 256-vertex star comes out of :func:`cdviz.geometry.convex_parts` as 254
triangles. Every swept piece, Minkowski sum and separating-axis pair of stage 2
multiplies with the part count and the vertices per part, so a shape that needs
more than ``MAX_PARTS`` parts or ``MAX_PART_VERTICES`` vertices per part is
*covered* instead: neighbouring parts are merged into their hull (least added
area first), and parts with too many vertices are circumscribed by fewer edges.
The union then contains the shape, so whatever clears the cover clears the shape
(stage 2 is conservative there; shapely's exact check has the last word). Every
shape of the shipped worlds stays below both caps and keeps its exact parts.
"""

from __future__ import annotations

import heapq
import math
from functools import lru_cache

import numpy as np
import shapely
from shapely.geometry import Polygon as ShapelyPolygon

from cdviz.convex_merge import Edge, edges_of, merge_neighbours
from cdviz.displace.separation import convex
from cdviz.geometry import convex_parts
from cdviz.tolerances import CIRCLE_SEGMENTS
from cdviz.world import Circle, Shape

CIRCLE_PIECE_SEGMENTS = 32
"""Sides of the polygon standing for a circular robot or blocker inside stage 2."""
MAX_PARTS = 16
"""Most convex parts stage 2 keeps per shape; more are merged into covering hulls."""
MAX_PART_VERTICES = 64
"""Most vertices stage 2 keeps per convex part; more are circumscribed by fewer edges."""
EXACT_MERGE_PARTS = 64
"""Shapes of more triangles than this skip the exact merge (quadratic in the triangles)
and are covered at once by :data:`MAX_PARTS` hulls of neighbouring triangles."""


@lru_cache(maxsize=512)
def merged_parts(shape: Shape) -> tuple[np.ndarray, ...]:
    """Convex parts (body frame, each (V, 2) counter-clockwise) whose union contains the shape.

    :func:`cdviz.geometry.convex_parts` with neighbours merged while their union stays
    convex (an L-shaped robot comes as four triangles and leaves as two rectangles),
    then, past ``MAX_PARTS`` / ``MAX_PART_VERTICES``, covered by fewer, coarser parts.
    """
    if isinstance(shape, Circle):
        # A coarser polygon around the 64-gon that stands for the circle: half the
        # vertices for every swept piece and SAT pair, 0.5 % of the radius larger.
        n = CIRCLE_PIECE_SEGMENTS
        r = shape.radius / math.cos(math.pi / CIRCLE_SEGMENTS) / math.cos(math.pi / n)
        a = 2 * math.pi * np.arange(n) / n
        return (np.column_stack([r * np.cos(a), r * np.sin(a)]),)
    triangles = convex_parts(shape)
    if len(triangles) > EXACT_MERGE_PARTS:
        polys = _chunk_cover(triangles, MAX_PARTS)
    else:
        polys, neighbours = merge_neighbours(triangles)
        if len(polys) > MAX_PARTS:
            polys = _coarsen(polys, neighbours, MAX_PARTS)
    out = []
    for p in polys:
        v = convex(shapely.get_coordinates(p.exterior)).vertices
        if len(v) > MAX_PART_VERTICES:
            v = circumscribe(v, MAX_PART_VERTICES)
        out.append(v)
    return tuple(out)


def _coarsen(
    polys: list[ShapelyPolygon], neighbours: dict[int, set[int]], count: int
) -> list[ShapelyPolygon]:
    """Merge neighbouring parts into their hull, least added area first, to ``count`` parts.

    Each hull contains the parts it replaces, so the union keeps containing the shape.
    """
    alive: dict[int, ShapelyPolygon] = dict(enumerate(polys))
    near = {k: set(v) for k, v in neighbours.items()}
    version = dict.fromkeys(alive, 0)
    heap: list[tuple[float, int, int, int, int]] = []

    def push(i: int, j: int) -> None:
        hull = shapely.union(alive[i], alive[j]).convex_hull
        added = hull.area - alive[i].area - alive[j].area
        heapq.heappush(heap, (added, min(i, j), max(i, j), version[i], version[j]))

    for i in alive:
        for j in near[i]:
            if i < j:
                push(i, j)
    while len(alive) > count and heap:
        _, i, j, vi, vj = heapq.heappop(heap)
        if i not in alive or j not in alive:
            continue
        if version[i] != vi or version[j] != vj:
            # Priced before one of them grew: price again, lazily (a part with a hundred
            # neighbours would otherwise re-price them all after each merge).
            push(i, j)
            continue
        alive[i] = shapely.union(alive[i], alive[j]).convex_hull
        del alive[j]
        version[i] += 1
        near[i] = (near[i] | near.pop(j)) - {i, j}
        for k in near[i]:
            near[k].discard(j)
            if i not in near[k]:
                near[k].add(i)
                push(i, k)
    if len(alive) > count:  # parts that share no edge (a shape of several pieces)
        rest = sorted(alive, key=lambda k: alive[k].area)
        keep = rest[len(rest) - count + 1 :]
        merged = shapely.union_all([alive[k] for k in rest[: len(rest) - count + 1]]).convex_hull
        return [merged, *(alive[k] for k in sorted(keep))]
    return [alive[k] for k in sorted(alive)]


def _chunk_cover(parts: tuple[np.ndarray, ...], count: int) -> list[ShapelyPolygon]:
    """``count`` hulls of runs of neighbouring parts (a walk over shared edges): linear time.

    The parts are ordered by a depth-first walk from part to edge-sharing part, so each
    run of the walk is a connected patch of the shape; its hull contains it.
    """
    edge_owner: dict[Edge, list[int]] = {}
    for k, p in enumerate(parts):
        for key in edges_of(p):
            edge_owner.setdefault(key, []).append(k)
    near: list[list[int]] = [[] for _ in parts]
    for owners in edge_owner.values():
        for i in owners:
            near[i].extend(j for j in owners if j != i)
    order: list[int] = []
    seen = [False] * len(parts)
    for root in range(len(parts)):
        stack = [root]
        while stack:
            k = stack.pop()
            if seen[k]:
                continue
            seen[k] = True
            order.append(k)
            stack.extend(m for m in near[k] if not seen[m])
    runs = np.array_split(np.asarray(order), min(count, len(order)))
    return [ShapelyPolygon(hull_of(np.vstack([parts[k] for k in run]))) for run in runs]


def hull_of(points: np.ndarray) -> np.ndarray:
    """Convex hull vertices (V, 2) of points (n, 2)."""
    hull = shapely.convex_hull(shapely.multipoints(points))
    return shapely.get_coordinates(hull.exterior)[:-1]


def circumscribe(vertices: np.ndarray, count: int) -> np.ndarray:
    """A convex polygon of at most ``count`` vertices containing the convex ``vertices``.

    Removes one edge at a time by extending its two neighbours to where they meet
    (possible when the two turns at its ends add up to less than a half turn),
    always the edge whose removal adds the least area.
    """
    v = np.asarray(vertices, dtype=float)
    while len(v) > max(count, 3):
        n = len(v)
        a, b = v, np.roll(v, -1, axis=0)  # edge k: v[k] -> v[k + 1]
        prev_dir = a - np.roll(v, 1, axis=0)  # edge k - 1
        next_dir = np.roll(v, -2, axis=0) - b  # edge k + 1
        # Intersection of line (a, prev_dir) with line (b, next_dir): a + s prev_dir.
        denom = prev_dir[:, 0] * next_dir[:, 1] - prev_dir[:, 1] * next_dir[:, 0]
        rel = b - a
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (rel[:, 0] * next_dir[:, 1] - rel[:, 1] * next_dir[:, 0]) / denom
        apex = a + s[:, None] * prev_dir
        edge = b - a
        # Triangle (a, apex, b) area; valid only if the apex lies ahead of a (s > 0).
        area = 0.5 * np.abs(
            edge[:, 0] * (apex[:, 1] - a[:, 1]) - edge[:, 1] * (apex[:, 0] - a[:, 0])
        )
        area = np.where((denom > 1e-15) & (s > 0) & np.isfinite(s), area, np.inf)
        k = int(np.argmin(area))
        if not math.isfinite(float(area[k])):
            break  # no edge can go (a triangle-like polygon): keep what there is
        v = (
            np.vstack([v[:k], apex[k : k + 1], v[k + 2 :]])
            if k + 1 < n
            else np.vstack([apex[k : k + 1], v[1:k]])
        )
    return v
