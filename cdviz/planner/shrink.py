"""Local improvement of an MCD plan: pull its pushed obstacles back part of the way.

Stage 2 moves each overlapped obstacle just far enough to clear the route it is
given, but the route was chosen on a proxy of that cost (depth into the obstacle,
or the MPC's overlap), so another route past the same obstacles often needs much
less. This finds one: with every pushed obstacle at ``alpha`` of the way from where
it stood to where the plan put it (the others where they are, all as hard
obstacles), a route clear of them all exists for some ``alpha < 1``; the smallest
one the grid finds (a bisection, a few Dijkstras) is driven and displaced like any
candidate. Stage 2 then pays at most about ``alpha`` of each push (often less: it
is free to push another way), and the exact check decides. A better plan is shrunk
again.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from cdviz.cancel import Cancel
from cdviz.errors import CdvizError
from cdviz.planner.depth import DepthMap
from cdviz.planner.refine import drive_route
from cdviz.result import Plan, mcd_cost
from cdviz.world import Circle, PlannerSettings, World

if TYPE_CHECKING:
    from cdviz.planner.depth import DepthRoute

Pose = tuple[float, float, float]

BISECTIONS = 3
"""Halvings of the interval of ``alpha`` per pull (the last open one is within 1/8)."""
BIG_PUSH = 0.1
"""Pushes longer than this [m] are also pulled back one obstacle at a time."""
MAX_SINGLE = 4
"""At most this many obstacles are pulled back one at a time (the longest pushes)."""
WITHIN = 2.5
"""Plans costing up to this many times the best are shrunk too (after the cheaper)."""
MIN_GAIN = 0.01
"""A shrunk plan cheaper by less than this share is not shrunk again."""
MIN_PUSH = 0.02
"""A plan whose pushes sum to less than this [m] is not worth shrinking."""


def _between(a: Pose, b: Pose, alpha: float) -> Pose:
    turn = math.remainder(b[2] - a[2], 2 * math.pi)
    return (
        a[0] + alpha * (b[0] - a[0]),
        a[1] + alpha * (b[1] - a[1]),
        a[2] + alpha * turn,
    )


class Shrink:
    """Shrinks plans on one world (its depth maps are built once, on first use)."""

    def __init__(self, world: World, settings: PlannerSettings):
        self.world = world
        self.settings = settings
        self.maps: dict[bool, DepthMap] = {}
        """By ``one_heading``: a non-circular robot is tried at its start heading first
        (a finer grid: gaps the all-headings grid closes), then turning."""
        self.tried: set[tuple[tuple[str, float], ...]] = set()

    def wants(self, plan: Plan | None) -> bool:
        """Whether ``plan`` is a verified plan with pushes this has not shrunk yet."""
        if plan is None or not plan.verified:
            return False
        pushed = [d for d in plan.displaced if not d.removed]
        if sum(d.distance for d in pushed) < MIN_PUSH:
            return False
        return self._key(plan) not in self.tried

    def pick(self, plans: list[Plan]) -> Plan | None:
        """The plan to shrink next among verified ``plans`` (cheapest first): the
        cheapest one not shrunk yet, if it costs at most :data:`WITHIN` times the best
        (one a little dearer may pull back much further: another side, another gap)."""
        if not plans:
            return None
        limit = WITHIN * mcd_cost(self.world, plans[0])
        for plan in plans:
            if mcd_cost(self.world, plan) > limit:
                return None
            if self.wants(plan):
                return plan
        return None

    @staticmethod
    def _key(plan: Plan) -> tuple[tuple[str, float], ...]:
        return tuple(sorted((d.id, round(d.distance, 3)) for d in plan.displaced))

    def route(self, plan: Plan, stop: Callable[[], bool] | None = None) -> DepthRoute | None:
        """The route past the plan's pushed obstacles pulled back the furthest a grid
        allows (None: none pulled back at all)."""
        kinds = (False,) if isinstance(self.world.robot.shape, Circle) else (True, False)
        for one_heading in kinds:
            if one_heading not in self.maps:
                self.maps[one_heading] = DepthMap(self.world, one_heading=one_heading, cancel=stop)
            found = self._route_on(self.maps[one_heading], plan, stop)
            if found is not None:
                return found
        return None

    def _route_on(
        self, depth_map: DepthMap, plan: Plan, stop: Callable[[], bool] | None
    ) -> DepthRoute | None:
        slack = depth_map.grid.res
        moves = {d.id: (d.from_pose, d.to_pose) for d in plan.displaced if not d.removed}
        pushes = {d.id: d.distance for d in plan.displaced if not d.removed}
        # A removed obstacle stays removed: nothing of it to avoid (the plan pays for it).
        gone = frozenset(d.id for d in plan.displaced if d.removed)
        alphas = dict.fromkeys(moves, 1.0)

        def past(trial: dict[str, float]) -> DepthRoute | None:
            poses = {oid: _between(*moves[oid], a) for oid, a in trial.items()}
            return depth_map.route_past(poses, gone, slack=slack)

        def bisect(ids: list[str]) -> DepthRoute | None:
            """Pull ``ids`` back together as far as a route stays open."""
            lo, hi, found = 0.0, 1.0, None
            for _ in range(BISECTIONS):
                if stop is not None and stop():
                    break
                mid = 0.5 * (lo + hi)
                route = past({**alphas, **dict.fromkeys(ids, mid * alphas[ids[0]])})
                if route is None:
                    lo = mid
                else:
                    hi, found = mid, route
            if found is not None:
                for oid in ids:
                    alphas[oid] *= hi
            return found

        best = bisect(list(moves))  # all together: the cheapest to find
        # Then the biggest pushes one by one (a graze elsewhere cannot be pulled back).
        big = sorted((oid for oid in moves if pushes[oid] > BIG_PUSH), key=lambda o: -pushes[o])
        for oid in big[:MAX_SINGLE]:
            best = bisect([oid]) or best
        if best is None:
            return None
        # The shortcuts the drive takes stay clear of the obstacles where the route was
        # found clear of them (:func:`refine._smoothing`).
        targets = tuple((oid, _between(*moves[oid], a)) for oid, a in alphas.items())
        return dataclasses.replace(best, route=dataclasses.replace(best.route, targets=targets))

    def next(
        self,
        plan: Plan,
        cancel: Cancel | None = None,
        cost_bound: float | None = None,
    ) -> Plan:
        """A plan on the shrunk route of ``plan`` (verified or not).

        Raises:
            CdvizError: no route past the obstacles pulled back.
            CancelledError: cancelled while refining.
        """
        self.tried.add(self._key(plan))
        stop = (lambda: bool(cancel.cancelled)) if cancel is not None else None
        found = self.route(plan, stop)
        if found is None:
            raise CdvizError("shrink: no route past the pushed obstacles pulled back")
        shrunk = drive_route(
            self.world, self.settings, found.route, cancel=cancel, cost_bound=cost_bound
        )
        if mcd_cost(self.world, shrunk) > (1.0 - MIN_GAIN) * mcd_cost(self.world, plan):
            self.tried.add(self._key(shrunk))  # no gain: shrinking it again would repeat this
        return shrunk


__all__ = ["Shrink"]
