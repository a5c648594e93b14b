"""Best-first searches over (region, item set) labels, and the path they find.

Labels are (region, item set) with the set a Python int bitset. Exact: best-first
with dominance pruning (a label is dropped when its region already holds a label
whose set is a subset), ordered by max(cost, bottleneck bound), so the first label
to reach the goal is optimal on this discretisation (Hauser's exact MCR). Greedy:
one label per region, ordered by cost. Ties break on fewer region hops.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree

from cdviz.errors import CdvizError
from cdviz.geometry import wrap_angle
from cdviz.grid.graph import Graph

LABEL_MEMORY_BUDGET = 6.0e8
"""Most memory the labels of one search may take [bytes]; past it the search stops as
at its time limit (the best answer and the lower bound so far stand)."""
LABEL_BYTES = 250
"""Memory per label besides its item set [bytes]: list slots, heap entry, edge tuple."""


def bits(s: int) -> list[int]:
    """The indices of the set bits of ``s``, lowest first."""
    out = []
    while s:
        low = s & -s
        out.append(low.bit_length() - 1)
        s ^= low
    return out


@dataclass
class SearchOut:
    """What one search found (``found``) and what it proved (``lower_bound``, ``exhausted``)."""

    labels_path: list[tuple[int, int, int]]  # (region, node a, node b) per hop; first is start
    items: int
    cost: float
    lower_bound: float
    exhausted: bool
    found: bool
    expanded: int
    created: int


def search(
    graph: Graph,
    cost_of: Callable[[int], float],
    *,
    greedy: bool,
    deadline: float,
    upper_bound: float = math.inf,
    cancel: Callable[[], bool] | None = None,
    relax: Callable[[int, int], int] | None = None,
    bound: list[float] | None = None,
) -> SearchOut:
    """Best-first search over (region, item set) labels.

    One loop of about 120 lines on purpose: it is the hot path (millions of label
    pushes on large worlds) and keeps its state in locals; a helper per edge would
    cost a call each.

    ``cost_of`` must be monotone (a superset never costs less) and inf for an
    infeasible set. Exact: a label is dropped when its region holds a label
    with a subset of its items. Greedy: a region keeps one label, the first
    settled. Labels that cannot beat ``upper_bound`` are dropped.

    ``relax(set, added)`` maps every new item set (``added`` the bits an edge just
    added) to a subset of it, monotonely (a subset's image is a subset of the superset's),
    so the search solves a relaxation: its costs and bounds are lower bounds on the
    unrelaxed problem's (see :mod:`cdviz.grid.lazy`). ``bound``: :func:`bottleneck` of
    the unrelaxed problem, computed once by the caller (else here); it bounds the
    unrelaxed completions, so the keys max(cost, bound) stay lower bounds on the
    unrelaxed optimum, the first goal label popped included.
    """
    # Labels past the memory budget end the search as the time limit does (its bound
    # and best answer so far stand).
    max_labels = max(10_000, int(LABEL_MEMORY_BUDGET // (LABEL_BYTES + graph.n_items // 8)))
    start_region = int(graph.comp[graph.start_node])
    if start_region < 0:
        return SearchOut([], 0, math.inf, math.inf, True, False, 0, 0)
    s0 = graph.comp_mask[start_region]
    if relax is not None:
        s0 = relax(s0, s0)
    c0 = cost_of(s0)
    # Exact search: order by max(cost, bottleneck bound), still a lower bound on the
    # final cost and never falling along a path (see bottleneck).
    if bound is None and not greedy:
        bound = bottleneck(graph, cost_of, cancel)
    if greedy:
        bound = None
    if bound is None and not greedy:  # cancelled while bounding
        return SearchOut([], 0, math.inf, 0.0, False, False, 0, 0)
    if bound is not None:
        c0 = max(c0, bound[start_region])
    lab_set: list[int] = [s0]
    lab_raw: list[float] = [cost_of(s0)]  # cost of the set alone (no bound)
    lab_region: list[int] = [start_region]
    lab_parent: list[int] = [-1]
    lab_edge: list[tuple[int, int]] = [(-1, graph.start_node)]
    alive: list[bool] = [True]
    front: dict[int, list[int]] = {start_region: [0]}
    closed: set[int] = set()
    heap: list[tuple[float, int, int]] = [(c0, 0, 0)]
    expanded = 0
    found = -1
    comp_mask = graph.comp_mask
    adj = graph.adj
    goal = graph.goal_region
    check = 0
    timed_out = False
    while heap:
        cost, hops, lab = heapq.heappop(heap)
        if not alive[lab]:
            continue
        if cost >= upper_bound:
            # Every open label costs at least the bound: nothing can beat it.
            heap.clear()
            break
        region = lab_region[lab]
        if region == goal:
            found = lab
            break
        if greedy:
            if region in closed:
                continue
            closed.add(region)
        check += 1
        if check >= 256:
            check = 0
            if (
                time.perf_counter() > deadline
                or (cancel is not None and cancel())
                or len(lab_set) > max_labels
            ):
                heapq.heappush(heap, (cost, hops, lab))
                timed_out = True
                break
        expanded += 1
        s = lab_set[lab]
        raw = lab_raw[lab]
        for nxt, extra, na, nb in adj[region]:
            if greedy and nxt in closed:
                continue  # settled: its one label stays (checked before pricing the set)
            if relax is None:
                s2 = s | comp_mask[nxt] | extra
            else:
                added = comp_mask[nxt] | extra
                # Nothing new: a relaxed set stays as it is.
                s2 = s if added & ~s == 0 else relax(s | added, added)
            r2 = raw if s2 == s else cost_of(s2)
            c2 = r2 if bound is None else max(r2, bound[nxt])
            if c2 >= upper_bound or c2 == math.inf:
                continue
            labs = front.get(nxt)
            if labs is None:
                labs = front[nxt] = []
            elif greedy:
                old = labs[0]
                oc = lab_raw[old]
                if oc < c2 or (oc == c2 and lab_set[old] & ~s2 == 0):
                    continue
                alive[old] = False
                labs.clear()
            else:
                # One pass: is s2 dominated (a subset is here), does it dominate any?
                dominated = beats = False
                for other in labs:
                    x = lab_set[other]
                    if x & ~s2 == 0:
                        dominated = True
                        break
                    if not beats and s2 & ~x == 0:
                        beats = True
                if dominated:
                    continue
                if beats:
                    keep = []
                    for other in labs:
                        if s2 & ~lab_set[other] == 0:
                            alive[other] = False
                        else:
                            keep.append(other)
                    labs[:] = keep
            new = len(lab_set)
            lab_set.append(s2)
            lab_raw.append(r2)
            lab_region.append(nxt)
            lab_parent.append(lab)
            lab_edge.append((na, nb))
            alive.append(True)
            labs.append(new)
            heapq.heappush(heap, (c2, hops + 1, new))
    # What is still open bounds the optimum from below.
    while heap and not alive[heap[0][2]]:
        heapq.heappop(heap)
    open_min = heap[0][0] if heap else math.inf
    exhausted = not heap and not timed_out
    if found < 0:
        return SearchOut(
            [], 0, math.inf, min(open_min, upper_bound), exhausted, False, expanded, len(lab_set)
        )
    chain = []
    lab = found
    while lab >= 0:
        chain.append((lab_region[lab], *lab_edge[lab]))
        lab = lab_parent[lab]
    chain.reverse()
    best = cost_of(lab_set[found])
    return SearchOut(chain, lab_set[found], best, best, True, True, expanded, len(lab_set))


def bottleneck(
    graph: Graph, cost_of: Callable[[int], float], cancel: Callable[[], bool] | None = None
) -> list[float] | None:
    """Per region, the least over paths to the goal of the largest single-edge cost.

    An edge u - v costs cost(mask(u) | mask(v) | extra) (the same both ways); every
    path's final set holds each of its edges' sets, so (cost being monotone) its cost is
    at least the largest edge cost. The least over paths of the largest edge cost is read
    off a minimum spanning tree (a minimax path between two nodes of an undirected graph
    runs along it). Hence the value bounds any completion from below, and for a label at
    u with cost g, max(g, value(u)) never decreases along an edge. Linear in the graph;
    None when ``cancel`` says stop (no deadline: the bound is what a search cut short
    still states).
    """
    n = graph.n_regions + 1
    masks = graph.comp_mask

    def stopped(k: int) -> bool:
        return k % 4096 == 4095 and cancel is not None and cancel()

    pairs = graph.plain_pairs.tolist()
    plain_w = []
    for k, (a, b) in enumerate(pairs):
        if stopped(k):
            return None
        plain_w.append(cost_of(masks[a] | masks[b]))
    rows = [graph.plain_pairs[:, 0]]
    cols = [graph.plain_pairs[:, 1]]
    weights = [np.asarray(plain_w, dtype=float)]
    ea, eb, ew = [], [], []
    for k, (a, b, extra) in enumerate(graph.extra_edges):
        if stopped(k):
            return None
        ea.append(a)
        eb.append(b)
        ew.append(cost_of(masks[a] | masks[b] | extra))
    rows.append(np.asarray(ea, dtype=np.int64))
    cols.append(np.asarray(eb, dtype=np.int64))
    weights.append(np.asarray(ew, dtype=float))
    r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    keep = np.isfinite(w) & (r != c)
    r, c, w = r[keep], c[keep], w[keep]
    lo, hi = np.minimum(r, c), np.maximum(r, c)
    # One edge per pair, the cheapest; +1 because a sparse matrix's zeros are no edge.
    order = np.lexsort((w, hi, lo))
    lo, hi, w = lo[order], hi[order], w[order]
    first = np.ones(len(lo), dtype=bool)
    first[1:] = (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])
    lo, hi, w = lo[first], hi[first], w[first]
    value = [math.inf] * n
    value[graph.goal_region] = 0.0
    if len(w) == 0:
        return value
    tree = minimum_spanning_tree(coo_matrix((w + 1.0, (lo, hi)), shape=(n, n)).tocsr())
    reached, parent = breadth_first_order(
        tree, graph.goal_region, directed=False, return_predecessors=True
    )
    # The tree edges' exact weights (not w + 1 - 1, which may round up).
    child, up = reached[1:], parent[reached[1:]]
    keys = lo * n + hi
    step = w[np.searchsorted(keys, np.minimum(child, up) * n + np.maximum(child, up))]
    for node, above, edge in zip(child.tolist(), up.tolist(), step.tolist(), strict=True):
        value[node] = max(value[above], edge)
    return value


def path_items(graph: Graph, chain: list[tuple[int, int, int]]) -> int:
    """Every item a label chain's path overlaps: its regions' sets and its edges' extras."""
    items = graph.comp_mask[chain[0][0]]
    for (prev, _, _), (region, na, nb) in zip(chain[:-1], chain[1:], strict=True):
        extra = next(e for nxt, e, a, b in graph.adj[prev] if nxt == region and a == na and b == nb)
        items |= graph.comp_mask[region] | extra
    return items


def node_path(graph: Graph, chain: list[tuple[int, int, int]]) -> np.ndarray:
    """Grid poses along a label chain: walk inside each region between its entry and exit."""
    nodes: list[int] = []
    entry = graph.start_node
    for hop in range(1, len(chain)):
        _, exit_node, next_entry = chain[hop]
        nodes.extend(_walk(graph, entry, exit_node))
        entry = next_entry
    poses = np.array([graph.grid.pose(n) for n in nodes], dtype=float)
    # Continuous headings: unwrap along the path.
    poses[:, 2] = np.unwrap(poses[:, 2])
    gx, gy, gt = graph.goal_pose
    last = poses[-1, 2]
    tail = [(gx, gy, last)]
    turn = wrap_angle(gt - last)
    if abs(turn) > 1e-12:
        tail.append((gx, gy, last + turn))
    return np.vstack([poses, np.array(tail)])


def _walk(graph: Graph, a: int, b: int) -> list[int]:
    """Grid nodes from a to b inside one region (breadth-first over its edges)."""
    if a == b:
        return [a]
    order, pred = breadth_first_order(graph.intra, a, directed=False, return_predecessors=True)
    path = [b]
    while path[-1] != a:
        p = int(pred[path[-1]])
        if p < 0:
            raise CdvizError("internal: region walk lost its way")
        path.append(p)
    path.reverse()
    return path
