"""Exact MCD search with lazily tracked candidate poses (counterexample-guided relaxation).

An MCD label's set holds every (obstacle, candidate) pair the path so far overlaps. Most
of those bits are *ghosts*: candidate poses of obstacles the path never touches at their
own pose. Those obstacles stay put, so their ghosts never change the cost, yet they make
labels incomparable (no subset relation), and that is what makes the exact search blow up
(roomba: 180 000 labels in 30 s without an answer).

The relaxation: for an *untracked* obstacle only its price level is kept (the longest run
of cheapest candidates the path rules out; ghosts of an obstacle the path has not touched
are forgotten altogether). That is a subset of the true set, so every cost is a lower
bound, and the map is monotone, so subset dominance stays valid; labels of one region
then differ only in levels, and far fewer are incomparable. Its optimum is a lower bound
on the true optimum. Its path is then priced with the true set (every bit the
path crosses): if each obstacle's cheapest free candidate is the same, the relaxed optimum
is feasible and therefore optimal. Otherwise the obstacles whose choice changed are tracked
exactly from then on, the true cost of that path is a new upper bound, and the search runs
again. Each round tracks more obstacles; in the worst case all, which is the plain search.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from cdviz.grid.graph import Graph
from cdviz.grid.search import SearchOut, bits, bottleneck, path_items, search


@dataclass(frozen=True)
class Layout:
    """Where each obstacle's candidates sit in the item bitset."""

    base: Sequence[int]
    """Bit of obstacle n's own pose (candidate 0); its candidates follow it."""
    sizes: Sequence[int]
    """Candidates per obstacle (its own pose included)."""
    costs: Sequence[Sequence[float]]
    """Each candidate's cost, per obstacle (cheapest first, the own pose's 0 first)."""

    def group(self, n: int) -> int:
        return ((1 << self.sizes[n]) - 1) << self.base[n]

    def first_free(self, s: int, n: int) -> int:
        """Obstacle n's cheapest candidate the set leaves free (== sizes[n]: none)."""
        g = (s >> self.base[n]) & ((1 << self.sizes[n]) - 1)
        return ((~g) & (g + 1)).bit_length() - 1

    def touched(self, s: int) -> list[int]:
        """Obstacles whose own pose the set holds."""
        of = {b: n for n, b in enumerate(self.base)}
        return [of[b] for b in bits(s & sum(1 << b for b in self.base))]


def relaxation(
    layout: Layout, tracked: set[int], upper: float = math.inf
) -> Callable[[int, int], int]:
    """``relax(set, added)``: the set after ``added`` joined it, relaxed.

    An untracked obstacle's candidates are cut to the longest prefix the set holds
    (cheapest first): its price (the first free candidate) is kept, what lies beyond is
    forgotten. So an obstacle whose own pose the set lacks keeps nothing, and one it
    holds keeps one number, its price level; labels then compare by level. The map is
    monotone and keeps a subset. Candidates costing at least ``upper`` are cleared as
    well: one is chosen only when every cheaper one is ruled out, and then the label costs
    ``upper`` or more and is dropped. Only obstacles with bits in ``added`` can change.
    """
    untracked = [n for n in range(len(layout.base)) if n not in tracked]
    loose = sum(layout.group(n) for n in untracked)
    owner = {layout.base[n] + c: n for n in untracked for c in range(layout.sizes[n])}
    shape = [(layout.base[n], (1 << layout.sizes[n]) - 1) for n in range(len(layout.base))]
    dear = ~sum(
        1 << (layout.base[n] + c)
        for n, costs in enumerate(layout.costs)
        for c, v in enumerate(costs)
        if c > 0 and v >= upper
    )
    cache: dict[int, tuple[tuple[int, int], ...]] = {}

    def relax(s: int, added: int) -> int:
        groups = cache.get(added)
        if groups is None:
            groups = tuple(shape[n] for n in sorted({owner[b] for b in bits(added & loose)}))
            cache[added] = groups
        for base, full in groups:
            g = (s >> base) & full
            prefix = (~g) & (g + 1)  # lowest clear bit; prefix - 1 is the run below it
            s = (s & ~(full << base)) | ((prefix - 1) << base)
        return s & dear

    return relax


@dataclass(frozen=True)
class LazyOut:
    """What the rounds found and proved."""

    best: SearchOut
    """The best path with its true item set and cost (the greedy one if nothing beat it)."""
    lower: float
    """A proven lower bound on the optimum of the unrelaxed problem."""
    optimal: bool
    expanded: int
    created: int
    rounds: int
    tracked: int
    """Obstacles tracked exactly in the last round."""


def lazy_search(
    graph: Graph,
    cost_of: Callable[[int], float],
    layout: Layout,
    greedy: SearchOut,
    *,
    deadline: float,
    cancel: Callable[[], bool] | None = None,
) -> LazyOut:
    """Rounds of relaxed exact search until the relaxed optimum is feasible (optimal), no
    label beats the best path (that path is optimal) or the deadline passes (a bound).

    ``greedy``: the greedy pass on the true problem (an upper bound, and the answer if
    nothing better is found).
    """
    best = greedy
    upper = greedy.cost if greedy.found else math.inf
    lower = 0.0
    # Nothing tracked at first: every obstacle tracked exactly makes labels incomparable
    # again (world19: a bound of 0.8 after 30 s tracking the greedy path's 3 obstacles,
    # 1.6 tracking none).
    tracked: set[int] = set()
    expanded = created = rounds = 0
    # The unrelaxed bound, once: it bounds every round's keys (see search).
    bound = bottleneck(graph, cost_of, cancel)
    if bound is None:  # cancelled
        return LazyOut(best, lower, False, expanded, created, rounds, len(tracked))
    lower = min(bound[int(graph.comp[graph.start_node])], upper)
    if lower >= upper:  # the bound meets the best path: it is optimal
        return LazyOut(best, upper, True, expanded, created, rounds, len(tracked))
    while True:
        rounds += 1
        out = search(
            graph,
            cost_of,
            greedy=False,
            deadline=deadline,
            upper_bound=upper,
            cancel=cancel,
            relax=relaxation(layout, tracked, upper),
            bound=bound,
        )
        expanded += out.expanded
        created += out.created
        if not out.found:
            if out.exhausted:  # nothing (even relaxed) beats the best path: it is optimal
                return LazyOut(best, upper, True, expanded, created, rounds, len(tracked))
            lower = max(lower, min(out.lower_bound, upper))
            return LazyOut(best, lower, False, expanded, created, rounds, len(tracked))
        lower = max(lower, out.cost)
        true_items = path_items(graph, out.labels_path)
        true_cost = cost_of(true_items)
        if true_cost < upper or not best.found:
            upper = true_cost
            best = SearchOut(out.labels_path, true_items, true_cost, lower, True, True, 0, 0)
        if true_cost <= out.cost:
            # The relaxed optimum is feasible: nothing can be cheaper.
            return LazyOut(best, true_cost, True, expanded, created, rounds, len(tracked))
        changed = {
            n
            for n in layout.touched(true_items)
            if layout.first_free(true_items, n) != layout.first_free(out.items, n)
        }
        tracked |= changed
        if upper <= lower or time.perf_counter() > deadline or (cancel is not None and cancel()):
            return LazyOut(
                best, min(lower, upper), upper <= lower, expanded, created, rounds, len(tracked)
            )
