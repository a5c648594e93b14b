"""The search graph: grid nodes with equal item sets contracted into regions.

Steps (each a function below): rasterise what each node and edge overlaps
(:mod:`cdviz.grid.occupancy`), list the free edges and the items they cross
beyond their end nodes, contract edges that add nothing into regions, join the
regions, and join the grid nodes near the goal to it with shapely-checked moves.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from cdviz.errors import CancelledError
from cdviz.geometry import footprint, swept_footprint, wrap_angle
from cdviz.grid.cspace import Item, RobotCSpace
from cdviz.grid.lattice import DIRECTIONS, Grid
from cdviz.grid.occupancy import Occupancy, occupancy
from cdviz.tolerances import OVERLAP_AREA
from cdviz.world import World

Adjacency = list[list[tuple[int, int, int, int]]]
"""Per region: (next region, extra item set, grid node a, grid node b) per edge."""


@dataclass
class Graph:
    """The contracted grid: regions, their item sets and the edges between them."""

    grid: Grid
    n_items: int
    comp: np.ndarray  # (N,) region of each grid node (-1 blocked)
    comp_mask: list[int]  # item set of each region
    adj: Adjacency  # region -> (region, extra set, node a, node b)
    intra: Any  # csr adjacency of edges inside regions
    start_node: int
    goal_region: int
    goal_pose: tuple[float, float, float]
    n_regions: int
    build_s: float = 0.0
    node_free: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    plain_pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    """(P, 2) region pairs joined by an edge that adds nothing (each pair once, a < b)."""
    extra_edges: list[tuple[int, int, int]] = field(default_factory=list)
    """(region a, region b, extra set) of the edges with extras, the goal's edges included
    (b is the goal region); each once, in one of its directions."""


@dataclass
class _Edges:
    """The free grid edges: straight ones by direction, then the turns in place."""

    a: np.ndarray  # (E,) first node
    b: np.ndarray  # (E,) second node
    has_extra: np.ndarray  # (E,) whether the edge crosses items neither end overlaps
    extra_of: dict[int, int]  # edge index -> those items


def _to_int(row: np.ndarray) -> int:
    """A row of uint64 words as one Python int bitset."""
    return int.from_bytes(np.ascontiguousarray(row, dtype="<u8").tobytes(), "little")


def build_graph(
    world: World,
    grid: Grid,
    items: Sequence[Item],
    cancel: Callable[[], bool] | None = None,
    deadline: float = float("inf"),
) -> Graph:
    """Rasterise the items and the fixed obstacles over the grid; contract into regions.

    The rasters stop with a :class:`cdviz.errors.CdvizError` past ``deadline``
    (``time.perf_counter()`` [s]), with a :class:`cdviz.errors.CancelledError` on a cancel.
    """
    t0 = time.perf_counter()

    def stop_if_cancelled() -> None:
        if cancel is not None and cancel():
            raise CancelledError("reference cancelled while building the graph")

    occ = occupancy(world, grid, RobotCSpace(world, grid), items, cancel, deadline)
    N = grid.size
    flat_free = occ.free.reshape(N)
    words = occ.node_words.reshape(N, -1)
    stop_if_cancelled()
    edges = _free_edges(grid, occ, flat_free, words)
    stop_if_cancelled()
    intra_edge, intra, comp, n_regions, comp_mask = _contract(edges, flat_free, words)
    stop_if_cancelled()
    adj, plain_pairs, extra_edges = _region_adjacency(edges, intra_edge, comp, n_regions)
    stop_if_cancelled()
    goal = (float(world.robot.goal[0]), float(world.robot.goal[1]), float(world.robot.goal[2]))
    extra_edges += _join_goal(world, grid, items, flat_free, comp, adj, goal_region=n_regions)
    start_node = grid.node(
        0,
        int(np.argmin(np.abs(grid.xs - world.robot.start[0]))),
        int(np.argmin(np.abs(grid.ys - world.robot.start[1]))),
    )
    return Graph(
        grid=grid,
        n_items=len(items),
        comp=comp,
        comp_mask=comp_mask + [0],
        adj=adj,
        intra=intra,
        start_node=start_node,
        goal_region=n_regions,
        goal_pose=goal,
        n_regions=n_regions,
        build_s=time.perf_counter() - t0,
        node_free=flat_free,
        plain_pairs=plain_pairs,
        extra_edges=extra_edges,
    )


def _free_edges(grid: Grid, occ: Occupancy, flat_free: np.ndarray, words: np.ndarray) -> _Edges:
    """Edges between free nodes (straight ones not blocked, turns clear), with extras."""
    K, NX, NY = grid.shape
    N = grid.size
    idx = np.arange(N).reshape(K, NX, NY)
    edge_a: list[np.ndarray] = []
    edge_b: list[np.ndarray] = []
    for d, (di, dj) in enumerate(DIRECTIONS):
        ia = slice(max(0, -di), NX - max(0, di))
        ja = slice(max(0, -dj), NY - max(0, dj))
        ib = slice(max(0, -di) + di, NX - max(0, di) + di)
        jb = slice(max(0, -dj) + dj, NY - max(0, dj) + dj)
        ea = idx[:, ia, ja].ravel()
        eb = idx[:, ib, jb].ravel()
        ok = flat_free[ea] & flat_free[eb]
        ea, eb = ea[ok], eb[ok]
        if occ.blocked_edges:
            bl = np.array([n for dd, n in occ.blocked_edges if dd == d], dtype=np.int64)
            if len(bl):
                keep = ~np.isin(ea, bl)
                ea, eb = ea[keep], eb[keep]
        edge_a.append(ea)
        edge_b.append(eb)
    turn_extra_rows = np.zeros((0, words.shape[1]), dtype=np.uint64)
    if K > 1:
        ea = idx.ravel()
        eb = idx[(np.arange(K) + 1) % K].ravel()
        ok = flat_free[ea] & flat_free[eb] & occ.turn_free.reshape(N)
        ea, eb = ea[ok], eb[ok]
        edge_a.append(ea)
        edge_b.append(eb)
        turn_extra_rows = occ.turn_words.reshape(N, -1)[ea] & ~(words[ea] | words[eb])
    edges = _Edges(
        a=np.concatenate(edge_a),
        b=np.concatenate(edge_b),
        has_extra=np.zeros(sum(len(x) for x in edge_a), dtype=bool),
        extra_of={},
    )
    _straight_extras(edges, occ.extras, [len(x) for x in edge_a], words)
    # The turns come last.
    start_turn = len(edges.a) - len(turn_extra_rows)
    for row in np.nonzero(np.any(turn_extra_rows != 0, axis=1))[0].tolist():
        edges.has_extra[start_turn + row] = True
        edges.extra_of[start_turn + row] = _to_int(turn_extra_rows[row])
    return edges


def _straight_extras(
    edges: _Edges, extras: dict[tuple[int, int], int], lengths: list[int], words: np.ndarray
) -> None:
    """Record on the straight edges the items they cross beyond their end nodes' sets."""
    if not extras:
        return
    starts = np.cumsum([0] + lengths)
    # Each direction's first nodes are increasing (raveled in node order, then filtered),
    # so an edge is found by bisection.
    by_dir: dict[int, list[tuple[int, int]]] = {}
    for (d, n), m in extras.items():
        by_dir.setdefault(d, []).append((n, m))
    for d, found in by_dir.items():
        seg = edges.a[starts[d] : starts[d + 1]]
        nodes = np.array([n for n, _ in found], dtype=np.int64)
        pos = np.searchsorted(seg, nodes)
        hit = (
            (pos < len(seg)) & (seg[np.minimum(pos, len(seg) - 1)] == nodes)
            if len(seg)
            else pos < 0
        )
        for k in np.nonzero(hit)[0].tolist():
            n, m = found[k]
            e = int(starts[d]) + int(pos[k])
            extra = m & ~(_to_int(words[n]) | _to_int(words[edges.b[e]]))
            if extra:
                edges.has_extra[e] = True
                edges.extra_of[e] = extra


def _contract(
    edges: _Edges, flat_free: np.ndarray, words: np.ndarray
) -> tuple[np.ndarray, Any, np.ndarray, int, list[int]]:
    """Regions: free nodes joined by edges between equal item sets that add nothing.

    Returns which edges those are (E,), their symmetric csr adjacency, each node's region (-1
    blocked), the region count and each region's item set.
    """
    N = len(flat_free)
    W = words.shape[1]
    key_view = np.ascontiguousarray(words).view(np.dtype((np.void, 8 * W))).reshape(N)
    set_key = np.unique(key_view, return_inverse=True)[1].reshape(N)
    A, B = edges.a, edges.b
    intra = (set_key[A] == set_key[B]) & ~edges.has_extra
    graph = coo_matrix(
        (np.ones(int(intra.sum()), dtype=np.int8), (A[intra], B[intra])), shape=(N, N)
    ).tocsr()
    _, comp = connected_components(graph, directed=False)
    comp = comp.astype(np.int64)
    comp[~flat_free] = -1
    # Renumber regions densely over free nodes.
    used, comp_dense = np.unique(comp[flat_free], return_inverse=True)
    comp_full = np.full(N, -1, dtype=np.int64)
    comp_full[flat_free] = comp_dense
    n_regions = len(used)
    rep_node = np.zeros(n_regions, dtype=np.int64)
    rep_node[comp_dense] = np.nonzero(flat_free)[0]
    comp_mask = [_to_int(words[n]) for n in rep_node]
    return intra, (graph + graph.T).tocsr(), comp_full, n_regions, comp_mask


def _region_adjacency(
    edges: _Edges, intra: np.ndarray, comp: np.ndarray, n_regions: int
) -> tuple[Adjacency, np.ndarray, list[tuple[int, int, int]]]:
    """Edges between regions: one per ordered pair without extras, each distinct extra.

    ``intra`` (E,) marks the edges the contraction used (inside a region). Also returns
    the plain region pairs (P, 2) and the (a, b, extra) edges, each once (for bounds).
    """
    A, B = edges.a, edges.b
    adj: Adjacency = [[] for _ in range(n_regions + 1)]
    inter = ~intra
    ia_, ib_ = A[inter], B[inter]
    ca, cb = comp[ia_], comp[ib_]
    plain = ~edges.has_extra[inter]
    # Plain inter-region edges: one representative per ordered region pair.
    pa = np.concatenate([ca[plain], cb[plain]])
    pb = np.concatenate([cb[plain], ca[plain]])
    na = np.concatenate([ia_[plain], ib_[plain]])
    nb = np.concatenate([ib_[plain], ia_[plain]])
    plain_pairs = np.zeros((0, 2), dtype=np.int64)
    if len(pa):
        pair = pa * (n_regions + 1) + pb
        _, first = np.unique(pair, return_index=True)
        for a, b, x, y in zip(
            pa[first].tolist(),
            pb[first].tolist(),
            na[first].tolist(),
            nb[first].tolist(),
            strict=True,
        ):
            adj[a].append((b, 0, x, y))
        once = pa[first] < pb[first]
        plain_pairs = np.stack([pa[first][once], pb[first][once]], axis=1)
    seen: set[tuple[int, int, int]] = set()
    extra_edges: list[tuple[int, int, int]] = []
    with_extra = np.nonzero(edges.has_extra)[0]
    ends = zip(
        with_extra.tolist(),
        A[with_extra].tolist(),
        B[with_extra].tolist(),
        comp[A[with_extra]].tolist(),
        comp[B[with_extra]].tolist(),
        strict=True,
    )
    for edge, u0, v0, cu, cv in ends:
        extra = edges.extra_of[edge]
        if (cu, cv, extra) in seen:
            continue
        seen.add((cu, cv, extra))
        seen.add((cv, cu, extra))
        adj[cu].append((cv, extra, u0, v0))
        if cv != cu:
            adj[cv].append((cu, extra, v0, u0))
        extra_edges.append((cu, cv, extra))
    return adj, plain_pairs, extra_edges


def _join_goal(
    world: World,
    grid: Grid,
    items: Sequence[Item],
    flat_free: np.ndarray,
    comp: np.ndarray,
    adj: Adjacency,
    goal_region: int,
) -> list[tuple[int, int, int]]:
    """Join the free grid nodes within 1.5 steps of the goal to it (checked with shapely);
    returns those edges as (region, goal region, extra set).

    The move is a translation at the node's heading, then a turn in place at the goal;
    only the two headings nearest the goal's are tried.
    """
    goal = tuple(float(v) for v in world.robot.goal)
    # Only items near the goal can meet a move to it (a removed one has no footprint).
    reach = 1.01 * world.robot.shape.extent + 2.2 * grid.h
    present = [
        b
        for b, item in enumerate(items)
        if not item.removed
        and math.hypot(item.pose[0] - goal[0], item.pose[1] - goal[1])
        <= 1.01 * item.obstacle.shape.extent + reach
    ]
    item_geoms = [items[b].geometry for b in present]
    tree = shapely.STRtree(item_geoms) if item_geoms else None
    fixed_geoms = [footprint(o.shape, o.pose) for o in world.fixed]
    box = shapely.box(*world.bounds).buffer(1e-9)
    gi0, gi1, gj0, gj1 = grid.index_range(
        (
            goal[0] - 1.5 * grid.h,
            goal[1] - 1.5 * grid.h,
            goal[0] + 1.5 * grid.h,
            goal[1] + 1.5 * grid.h,
        )
    )
    joined: list[tuple[int, int, int]] = []
    if len(grid.thetas) == 1:
        ks = [0]
    else:
        rel = np.array([wrap_angle(float(t) - goal[2]) for t in grid.thetas])
        ks = list(np.argsort(np.abs(rel))[:2])
    for k in ks:
        for i in range(gi0, gi1):
            for j in range(gj0, gj1):
                n = grid.node(int(k), i, j)
                if not flat_free[n]:
                    continue
                here = grid.pose(n)
                mid = (goal[0], goal[1], here[2])
                swept = swept_footprint(world.robot.shape, here, mid)
                if abs(wrap_angle(goal[2] - here[2])) > 1e-12:
                    swept = swept.union(swept_footprint(world.robot.shape, mid, goal))
                if not box.contains(swept):
                    continue
                if any(swept.intersection(f).area > OVERLAP_AREA for f in fixed_geoms):
                    continue
                mask = 0
                if tree is not None:
                    for q in tree.query(swept, predicate="intersects"):
                        if swept.intersection(item_geoms[int(q)]).area > OVERLAP_AREA:
                            mask |= 1 << present[int(q)]
                adj[int(comp[n])].append((goal_region, mask, n, -1))
                joined.append((int(comp[n]), goal_region, mask))
    return joined
