"""The default planner: global candidate routes, local refinement, repair; the best
verified plan wins.

:func:`solve` is what the CLI, the editor, batch runs and :func:`cdviz.solve`
call. ``strategy="best"`` (the default) proposes several routes from grid
searches over the whole world (:mod:`cdviz.planner.routes`), refines each into
a verified plan (:mod:`cdviz.planner.refine`), re-plans around obstacles the
displacement stage could not clear, and returns the best verified plan by the
objective (:mod:`cdviz.planner.search`). ``strategy="paper"`` is the paper's
two-stage method unchanged (:func:`cdviz.plan.solve` with ``seed="off"``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Literal, TypeAlias

from cdviz.cancel import Cancel
from cdviz.errors import CancelledError, CdvizError
from cdviz.overlap import DEFAULT_CACHE
from cdviz.plan import Seed
from cdviz.plan import solve as two_stage
from cdviz.planner.search import OnImproved, Progress, run_best
from cdviz.result import Plan
from cdviz.search_process import start as warm_up
from cdviz.world import PlannerSettings, World

if TYPE_CHECKING:  # CasADi loads with the first solve, not with this module
    from cdviz.overlap import SolverCache

Strategy: TypeAlias = Literal["best", "paper", "two-stage", "mcr-route"]
"""How a plan is made: ``best`` (candidate routes, refinement, repair; the default),
``paper`` (the paper's two-stage method unchanged: plain MPC, then stage 2),
``two-stage`` (one two-stage run whose MCR stage 1 follows a weighted grid path),
``mcr-route`` (one two-stage run following the exact grid MCR route)."""
STRATEGIES: tuple[Strategy, ...] = ("best", "paper", "two-stage", "mcr-route")
"""Values of :func:`solve`'s ``strategy``: one spelling in the library, CLI, batch and editor."""
SEED_OF: dict[str, Seed] = {"paper": "off", "two-stage": "default", "mcr-route": "mcr-exact"}
"""The steering of stage 1 (:data:`cdviz.plan.SEEDS`) of each single-run strategy."""
DEFAULT_TIME_BUDGET = 1.8
"""Seconds the ``best`` strategy may spend starting new candidates [s]; with it the median
solve stays under 2 s (benchmarks/quality.py: 2.0 s gave a 2.02 s median on a loaded machine)."""


def solve(
    world: World,
    settings: PlannerSettings | None = None,
    *,
    strategy: Strategy = "best",
    time_budget: float = DEFAULT_TIME_BUDGET,
    progress: Progress | None = None,
    on_improved: OnImproved | None = None,
    cancel: Cancel | None = None,
    on_motion: Callable[[Plan], None] | None = None,
    cache: SolverCache | None = None,
) -> Plan:
    """Plan a path and the displacements that clear it, near the optimum.

    Args:
        world: the problem.
        settings: objective, horizon and weights; default ``world.planner``.
        strategy: one of :data:`STRATEGIES`: ``best`` (candidates, refinement,
            repair), or a single two-stage run (:func:`cdviz.plan.solve` with the
            steering :data:`SEED_OF` names; ``paper`` is the paper's method unchanged).
        time_budget: ``best``: no new candidate starts after this many seconds,
            and a running one is cut once a verified plan exists [s]. Until a
            first plan is verified the search goes on, up to 3 times the budget.
        progress: called as ``progress(stage, fraction)``; ``best`` reports stage
            ``"candidates"`` with the share of the time budget used (0..1);
            ``paper`` reports the two stages' own progress.
        on_improved: ``best``: called with each verified plan that beats the
            previous one (improving order; the last call is the returned plan
            unless none verified). It may be called from the planner's reader
            thread (plans the search process made arrive there), never after
            :func:`solve` returned.
        cancel: a :class:`cdviz.cancel.CancelToken`; cancelling raises.
        on_motion: called once with the first trajectory the run has (an unverified
            plan: stage 1's motion, nothing displaced), as soon as it exists, so an
            editor can draw a path before any plan is verified; from this thread.
        cache: the compiled-solver cache the MPC runs use (the editor holds one, warmed
            at start-up); default ``cdviz.overlap.DEFAULT_CACHE``. The solvers the
            world needs are built or loaded first (:meth:`SolverCache.prepare`; a
            compile the first time on a machine, seconds), before the time budget starts.

    Returns:
        The best plan found; ``plan.verified`` says whether it passed the exact
        check. Unverified, its first problem says in one line why no plan was
        found (which obstacle, which limit). ``metrics`` (extras) name the
        winning ``candidate`` and list every candidate tried.

    Raises:
        CancelledError: the token was cancelled.
        CdvizError: an unknown strategy.
    """
    settings = settings or world.planner
    if strategy not in STRATEGIES:
        raise CdvizError(f"unknown strategy {strategy!r}; allowed: {', '.join(STRATEGIES)}")
    if not time_budget > 0:
        raise CdvizError(f"time_budget must be > 0 [s], got {time_budget!r}")
    # Build (or load) the MPC's solvers before any clock starts: the first build of a
    # robot's solver compiles for about 5 s, once per machine (then cached on disk),
    # and inside a run it ran past the budget by that much (world19, MCR: 7.2 s for a
    # 1.8 s budget, building the IPOPT solver that retries a failed fatrop step).
    if cancel is not None and cancel.cancelled:
        raise CancelledError("planner cancelled")
    (DEFAULT_CACHE if cache is None else cache).prepare(world, settings)
    # The shortest path ignores movable obstacles: nothing to trade off.
    single = SEED_OF.get(strategy) or ("off" if settings.objective == "shortest" else None)
    if single is not None:
        return two_stage(
            world,
            settings,
            seed=single,
            progress=progress,
            cancel=cancel,
            on_motion=on_motion,
            cache=cache,
        )
    return run_best(
        world,
        settings,
        time_budget=time_budget,
        progress=progress,
        on_improved=on_improved,
        cancel=cancel,
        on_motion=on_motion,
        cache=cache,
    )


__all__ = ["DEFAULT_TIME_BUDGET", "SEED_OF", "STRATEGIES", "Strategy", "solve", "warm_up"]
