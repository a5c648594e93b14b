"""From a built graph to a :class:`ReferenceResult`: run the searches, say why none."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cdviz.grid.graph import Graph
from cdviz.grid.lazy import Layout, lazy_search
from cdviz.grid.result import ReferenceResult
from cdviz.grid.search import SearchOut, node_path, search

Decode = Callable[[int], tuple[tuple[str, ...], tuple, tuple, tuple[str, ...]]]
"""Item set -> (obstacle ids, MCD targets, MCD conflicts, MCD removed ids)."""


def infeasible_reason(graph: Graph, objective: str) -> str:
    """One line saying why no grid path exists."""
    if graph.comp[graph.start_node] < 0:
        return (
            "the start is blocked on this grid (a fixed obstacle or the bounds lie within "
            "the conservative margin of the robot's footprint)"
        )
    if not any(v == graph.goal_region for edges in graph.adj for v, *_ in edges):
        return "no grid node near the goal reaches it without a fixed obstacle or the bounds"
    if objective == "mcr":
        return "no grid path to the goal even with every movable obstacle gone"
    return "no grid path with the candidate displacements (fixed obstacles or bounds in the way)"


@dataclass(frozen=True)
class _Searched:
    """The greedy pass, the best answer and what the exact search proved."""

    greedy: SearchOut
    best: SearchOut
    status: str
    lower: float
    optimal: bool
    expanded: int
    created: int


def _run_searches(
    graph: Graph,
    cost_of: Callable[[int], float],
    method: str,
    deadline: float,
    cancel: Callable[[], bool] | None,
    layout: Layout | None = None,
    late_bound: bool = True,
    on_greedy: Callable[[SearchOut], None] | None = None,
    exact_s: float | None = None,
) -> _Searched:
    """The greedy pass, then (``exact``) best-first with the greedy cost as upper bound
    (with a ``layout``, MCD's candidate groups: rounds of :func:`cdviz.grid.lazy.lazy_search`).

    ``late_bound``: with a layout, still compute the lower bound when the greedy pass
    ends past the deadline (a linear pass over the graph, 0.3-0.5 s on a dense field);
    without it such a search returns the greedy path with the trivial bound 0.

    ``on_greedy``: called with the greedy pass's path when an exact search follows it
    (an anytime caller can use that path while the exact one runs).

    ``exact_s``: the exact search gets at most this long [s] after the greedy pass
    (and never past ``deadline``); None: until ``deadline``."""
    # The greedy pass is one label per region (cheap) and always runs to the end, so
    # a time limit still returns a cover when one exists.
    g = search(graph, cost_of, greedy=True, deadline=math.inf, cancel=cancel)
    expanded, created = g.expanded, g.created
    late = not late_bound and time.perf_counter() > deadline
    if exact_s is not None:
        deadline = min(deadline, time.perf_counter() + exact_s)
    if on_greedy is not None and method == "exact" and g.found and not late:
        on_greedy(g)
    best = g
    status = "greedy"
    lower = 0.0
    optimal = False
    if method == "exact" and layout is not None:
        if not g.found and g.exhausted:
            best, lower, optimal = g, math.inf, True
        elif late:
            pass  # the greedy path, no bound: nothing more fits the time
        else:
            lz = lazy_search(graph, cost_of, layout, g, deadline=deadline, cancel=cancel)
            expanded += lz.expanded
            created += lz.created
            best, lower, optimal = lz.best, lz.lower, lz.optimal
        status = "optimal" if optimal else "time_limit"
    elif method == "exact":
        if not g.found and g.exhausted:
            best, lower, optimal = g, math.inf, True
        else:
            e = search(
                graph,
                cost_of,
                greedy=False,
                deadline=deadline,
                upper_bound=g.cost if g.found else math.inf,
                cancel=cancel,
            )
            expanded += e.expanded
            created += e.created
            if e.found:
                best, lower, optimal = e, e.cost, True
            elif e.exhausted:
                # Nothing beats the greedy cover: it is optimal.
                lower, optimal = g.cost, True
            else:
                lower = min(e.lower_bound, g.cost)
        status = "optimal" if optimal else "time_limit"
    return _Searched(g, best, status, lower, optimal, expanded, created)


def finish(
    graph: Graph,
    cost_of: Callable[[int], float],
    *,
    method: str,
    time_limit: float,
    t0: float,
    objective: str,
    cost_kind: str,
    decode: Decode,
    cancel: Callable[[], bool] | None,
    layout: Layout | None = None,
    late_bound: bool = True,
    on_greedy: Callable[[ReferenceResult], None] | None = None,
    exact_s: float | None = None,
) -> ReferenceResult:
    """Search the graph and package the answer (or why there is none).

    Args:
        graph: the contracted grid.
        cost_of: item set -> cost, monotone, inf when infeasible.
        method: ``exact`` or ``greedy``.
        time_limit: budget from ``t0`` [s].
        t0: when the whole call started (``time.perf_counter()``) [s].
        objective: ``mcr`` or ``mcd``.
        cost_kind: ``weight``, ``count`` or ``distance``.
        decode: what an item set means.
        cancel: a callable returning True to stop early.
        layout: MCD's candidate groups in the item bitset (the exact search then tracks
            candidate poses lazily, :mod:`cdviz.grid.lazy`).
        late_bound: see :func:`_run_searches`.
        on_greedy: with ``exact``, called with the greedy pass's answer (status
            ``greedy``, no bound) before the exact search starts.
        exact_s: see :func:`_run_searches`.
    """

    def common(expanded: int, created: int, greedy_cost: float) -> dict[str, Any]:
        return dict(
            objective=objective,
            method=method,
            nodes_expanded=expanded,
            labels=created,
            build_s=graph.build_s,
            resolution=graph.grid.h,
            headings=len(graph.grid.thetas),
            grid_nodes=graph.grid.size,
            regions=graph.n_regions,
            cost_kind=cost_kind,
            greedy_cost=greedy_cost,
        )

    def answer(
        out: SearchOut, status: str, message: str, lower: float, optimal: bool, **counts: Any
    ) -> ReferenceResult:
        """A found path ``out`` packaged (the final answer, or the greedy one ahead)."""
        ids, targets, conflicts, removed = decode(out.items)
        return ReferenceResult(
            status=status,
            message=message,
            path=node_path(graph, out.labels_path),
            obstacle_ids=ids,
            cost=out.cost,
            lower_bound=lower,
            optimal=optimal,
            elapsed_s=time.perf_counter() - t0,
            targets=targets,
            conflicts=conflicts,
            removed=removed,
            **common(**counts),
        )

    def greedy_found(g: SearchOut) -> None:
        assert on_greedy is not None
        message = f"greedy: cost {g.cost:g} (an exact search follows)"
        counts = {"expanded": g.expanded, "created": g.created, "greedy_cost": g.cost}
        on_greedy(answer(g, "greedy", message, 0.0, False, **counts))

    run = _run_searches(
        graph,
        cost_of,
        method,
        t0 + time_limit,
        cancel,
        layout,
        late_bound,
        greedy_found if on_greedy is not None else None,
        exact_s,
    )
    best = run.best
    if not best.found:
        status = "infeasible" if run.optimal or method == "greedy" else "time_limit"
        if method == "greedy" and not run.greedy.exhausted:
            status = "time_limit"
        return ReferenceResult(
            status=status,
            message=infeasible_reason(graph, objective)
            if status == "infeasible"
            else "the time limit ran out before any path was found",
            path=np.zeros((0, 3)),
            obstacle_ids=(),
            cost=math.inf,
            lower_bound=run.lower if method == "exact" else 0.0,
            optimal=status == "infeasible",
            elapsed_s=time.perf_counter() - t0,
            **common(run.expanded, run.created, run.greedy.cost),
        )
    if run.status == "optimal":
        message = f"optimal on this grid: cost {best.cost:g}"
    elif run.status == "time_limit":
        message = f"time limit: best cost {best.cost:g}, lower bound {run.lower:g}"
    else:
        message = f"greedy: cost {best.cost:g} (no optimality claim)"
    counts = {"expanded": run.expanded, "created": run.created, "greedy_cost": run.greedy.cost}
    return answer(best, run.status, message, run.lower, run.optimal, **counts)
