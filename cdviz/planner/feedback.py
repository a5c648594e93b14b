"""Depth routes that learn from the displacement stage.

A depth route (:class:`cdviz.planner.depth.DepthMap`) predicts each obstacle's cost
from how deep the robot sinks into it. The displacement stage then says what clearing
it really took: an obstacle boxed in by its neighbours needs a long push, one that
could not be cleared at all is reported unresolved. :class:`FeedbackSearch` feeds that
back (the obstacle's cost factor grows by how much the prediction missed, an
unclearable one is avoided) and asks for the next route, so each round's route steers
around what the last one found expensive. Each route is driven by the robot's model
(or, for a robot that cannot drive grid moves, followed by the MPC), displaced and
verified like every other candidate; the best verified plan wins in
:mod:`cdviz.planner.search`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from cdviz.cancel import Cancel
from cdviz.displace import BOUND_REASON, CostBound
from cdviz.errors import CdvizError
from cdviz.planner.depth import KAPPAS, DepthMap, DepthRoute
from cdviz.planner.refine import can_drive, drive_route, follow_route
from cdviz.result import Plan
from cdviz.world import PlannerSettings, World

if TYPE_CHECKING:
    from cdviz.overlap import SolverCache

MAX_STEPS = 6
"""Routes one feedback search proposes at most."""
MISS_RATIO = 1.25
"""A real displacement this many times the predicted depth (or more) raises the
obstacle's cost factor by the ratio (at most :data:`MAX_RAISE`)."""
MAX_RAISE = 4.0
UNCLEARABLE_RAISE = 8.0
"""An obstacle stage 2 could not clear: its factor grows this much; the second time it
is avoided altogether (one with a ``max_displacement``: first the depth the route may
go into it halves, see :data:`LIMIT_SHRINK`, and only the third time it is avoided)."""
LIMIT_SHRINK = 0.5
"""Each time stage 2 could not clear a bounded obstacle, the depth a route may reach
into it shrinks by this factor (from its ``max_displacement``)."""
MIN_DEPTH = 0.05
"""Predicted depths below this count as this much [m] (a graze can still need a push)."""


class FeedbackSearch:
    """Successive depth routes on one world, each steered by what the last cost."""

    def __init__(
        self,
        world: World,
        settings: PlannerSettings,
        *,
        one_heading: bool = False,
        cache: SolverCache | None = None,
        limits_from: FeedbackSearch | None = None,
    ):
        self.world = world
        self.settings = settings
        self.one_heading = one_heading
        self.cache = cache
        self.map: DepthMap | None = None
        self.factors: dict[str, float] = {}
        self.unclearable: dict[str, int] = {}
        self.limits: dict[str, float] = {}
        self.limits_from = limits_from
        """A search whose depth limits this one starts from (:meth:`next`)."""
        self.seen: set[tuple[str, ...]] = set()
        self.steps = 0
        self.kappa_index = 0
        self.exhausted = False

    @property
    def name(self) -> str:
        return "depth-1h" if self.one_heading else "depth"

    def _next_route(self, cancel: Cancel | None) -> DepthRoute:
        if self.map is None:
            stop = (lambda: bool(cancel.cancelled)) if cancel is not None else None
            self.map = DepthMap(self.world, one_heading=self.one_heading, cancel=stop)
        if self.steps == 1:
            # First a route that overlaps nothing movable, if the map has one: a free
            # plan costs nothing, and it is found in one Dijkstra.
            free = self.map.route(avoid=frozenset(o.id for o in self.world.movable))
            if free is not None:
                self.seen.add(())
                return free
        avoid = frozenset(
            oid for oid, n in self.unclearable.items() if n >= (3 if oid in self.limits else 2)
        )
        for _ in range(len(KAPPAS)):
            found = self.map.route(
                kappa=KAPPAS[self.kappa_index % len(KAPPAS)],
                factors=self.factors,
                avoid=avoid,
                limits=self.limits,
                # MCR: every other route pays per obstacle instead of per metre of depth
                # (fewer obstacles), the first one by depth (the likeliest to clear).
                flat=self.settings.objective == "mcr" and self.steps % 2 == 0,
            )
            if found is None:
                break
            key = tuple(sorted(found.route.obstacle_ids))
            if key not in self.seen:
                self.seen.add(key)
                return found
            # The same obstacles again: another trade of length against depth may differ.
            self.kappa_index += 1
        self.exhausted = True
        raise CdvizError(f"{self.name}: no new route")

    def next(
        self,
        cancel: Cancel | None = None,
        cost_bound: CostBound = None,
        on_motion: Callable[[Plan], None] | None = None,
    ) -> Plan:
        """The next route, refined into a plan (verified or not), and learnt from.

        ``cost_bound``: the MCD cost of the best plan so far (or a callable giving
        it as it improves); a driven route that passes it stops early
        (:func:`refine.drive_route`) and is learnt from as far as stage 2 got.
        ``on_motion``: gets the driven route before stage 2 runs.

        Raises:
            CdvizError: no new route (``exhausted`` is then set).
            CancelledError: cancelled while building the map or refining.
        """
        if self.steps >= MAX_STEPS:
            self.exhausted = True
            raise CdvizError(f"{self.name}: {MAX_STEPS} routes tried")
        if self.steps == 0 and self.limits_from is not None:
            # What stage 2 could not move far enough there, it cannot here either. Only the
            # limits: the cost factors and avoided obstacles stay each search's own (shared
            # too, the two searches found the same routes, and MCD got worse on 14-23 of
            # 132 worlds of seeds 37 and 43).
            self.limits = dict(self.limits_from.limits)
        self.steps += 1
        found = self._next_route(cancel)
        if can_drive(self.world):
            plan = drive_route(
                self.world,
                self.settings,
                found.route,
                cancel=cancel,
                cost_bound=cost_bound,
                on_motion=on_motion,
            )
        else:
            plan = follow_route(
                self.world, self.settings, found.route, cancel=cancel, cache=self.cache
            )
        self.learn(found, plan)
        self.exhausted = self.steps >= MAX_STEPS
        return plan

    def learn(self, found: DepthRoute, plan: Plan) -> None:
        """Raise the cost factor of obstacles that cost more than the map predicted."""
        extents = {o.id: o.shape.extent for o in self.world.obstacles}
        # A removal costs its weight as predicted: nothing to learn from it.
        actual = {
            d.id: d.distance + extents.get(d.id, 0.0) * d.rotation
            for d in plan.displaced
            if not d.removed
        }
        for oid, predicted in found.depths.items():
            real = actual.get(oid)
            if real is None:
                continue
            ratio = real / max(predicted, MIN_DEPTH)
            if ratio >= MISS_RATIO:
                self.factors[oid] = self.factors.get(oid, 1.0) * min(ratio, MAX_RAISE)
        for oid, why in plan.unresolved:
            if why == BOUND_REASON:
                continue  # not tried: says nothing about the obstacle
            self.unclearable[oid] = self.unclearable.get(oid, 0) + 1
            self.factors[oid] = self.factors.get(oid, 1.0) * UNCLEARABLE_RAISE
            bound = self.world.obstacle(oid).max_displacement
            if bound is not None:
                # Treat it as the region it can be moved out of: shallower overlaps only.
                self.limits[oid] = LIMIT_SHRINK * self.limits.get(oid, bound)


__all__ = ["FeedbackSearch"]
