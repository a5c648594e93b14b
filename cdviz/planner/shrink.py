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

Two levels per plan (:data:`LEVELS`): level 0 pulls back along the pushes, all
together and then the longest one by one, on the cheapest map; level 1 also tries
the two longest pushes along :data:`DIRECTIONS` other directions, on the
all-headings map of a non-circular robot too (a crate across a doorway is often
cheaper slid along the wall, the robot turned through the gap it leaves). The
searches stay near the plan's path (:data:`BAND`) and are capped per map
(:data:`SEARCH_LAYERS`), so a shrink costs a few tenths of a second.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from cdviz.cancel import Cancel
from cdviz.displace import CostBound
from cdviz.errors import CdvizError
from cdviz.planner.depth import DepthMap
from cdviz.planner.refine import drive_route
from cdviz.result import Plan, mcd_cost
from cdviz.world import Circle, PlannerSettings, World

if TYPE_CHECKING:
    from cdviz.planner.depth import DepthRoute

Pose = tuple[float, float, float]

LEVELS = 2
"""Shrinks per plan: 0 pulls the pushes back along themselves on the cheapest map (a
few milliseconds a route); 1 also pushes the longest ones along other directions, on
every map (a door slid along the wall instead of across the route)."""
BISECTIONS = 3
"""Halvings of the interval of ``alpha`` per pull (the last open one is within 1/8)."""
BIG_PUSH = 0.1
"""Pushes longer than this [m] are also pulled back one obstacle at a time."""
MAX_SINGLE = 4
"""At most this many obstacles are pulled back one at a time (the longest pushes)."""
WITHIN = 1.5
"""Plans costing up to this many times the best are shrunk too (after the cheaper)."""
TURNS_NEED_S = 0.5
"""Budget left [s] a level-1 shrink needs to start (it takes 0.2-0.8 s here)."""
SEARCH_LAYERS = 192
"""Route searches one shrink may run per map, in map layers: 192 on a one-heading map
(a few milliseconds each), 24 on a map of 8 headings (each costs about 8 times as much)."""
BAND = 2.0
"""Routes are searched within this distance [m] of the plan's path."""
MAX_TURNED = 2
"""The longest this many pushes are also tried along each of :data:`DIRECTIONS`."""
DIRECTIONS = 8
"""Push directions tried for a long push (a door blocked across the route is often
cheaper to slide along it, the route going round the end it leaves)."""
FIRST_PULL = 0.8
"""An option is tried first at this fraction of the push it would replace (or of the
best option's so far)."""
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


def _along(here: Pose, push: float, angle: float) -> Callable[[float], Pose]:
    """Poses ``f * push`` [m] from ``here`` in direction ``angle``, not turned."""
    ux, uy = math.cos(angle), math.sin(angle)
    return lambda f: (here[0] + f * push * ux, here[1] + f * push * uy, here[2])


class Shrink:
    """Shrinks plans on one world (its depth maps are built once, on first use)."""

    def __init__(self, world: World, settings: PlannerSettings):
        self.world = world
        self.settings = settings
        self.maps: dict[bool, DepthMap] = {}
        """By ``one_heading``: a non-circular robot is tried at its start heading (a
        finer grid, a route in a few milliseconds), then turning."""
        self.done: dict[tuple[tuple[str, float], ...], int] = {}
        """Shrink levels run per plan (by its pushes)."""

    def level(self, plan: Plan | None) -> int | None:
        """The next shrink level of ``plan``: None if it is unverified, pushes next to
        nothing, or had every level."""
        if plan is None or not plan.verified:
            return None
        pushed = [d for d in plan.displaced if not d.removed]
        if sum(d.distance for d in pushed) < MIN_PUSH:
            return None
        level = self.done.get(self._key(plan), 0)
        return level if level < LEVELS else None

    def pick(self, plans: list[Plan], time_left: float = math.inf) -> tuple[Plan, int] | None:
        """The plan to shrink next among verified ``plans`` (cheapest first) and its
        level: the cheapest one with a level left, if it costs at most :data:`WITHIN`
        times the best (one a little dearer may pull back much further). Level 1 only
        with :data:`TURNS_NEED_S` left (cut by the deadline it would be time lost)."""
        if not plans:
            return None
        limit = WITHIN * mcd_cost(self.world, plans[0])
        for plan in plans:
            if mcd_cost(self.world, plan) > limit:
                return None
            level = self.level(plan)
            if level is not None and (level == 0 or time_left >= TURNS_NEED_S):
                return plan, level
        return None

    @staticmethod
    def _key(plan: Plan) -> tuple[tuple[str, float], ...]:
        return tuple(sorted((d.id, round(d.distance, 3)) for d in plan.displaced))

    def _map(self, one_heading: bool, stop: Callable[[], bool] | None) -> DepthMap:
        if one_heading not in self.maps:
            self.maps[one_heading] = DepthMap(self.world, one_heading=one_heading, cancel=stop)
        return self.maps[one_heading]

    def route(
        self, plan: Plan, level: int = LEVELS - 1, stop: Callable[[], bool] | None = None
    ) -> DepthRoute | None:
        """The route past the plan's pushed obstacles moved the least a grid allows at
        this level (None: no cheaper poses found)."""
        circle = isinstance(self.world.robot.shape, Circle)
        kinds = (False,) if circle else ((True,) if level == 0 else (True, False))
        found: list[tuple[float, DepthRoute]] = []
        for one_heading in kinds:
            depth_map = self._map(one_heading, stop)
            pulls = _Pulls(depth_map, plan, stop, SEARCH_LAYERS)
            # The all-headings map of a non-circular robot is 8 times the size: there
            # only the turned pushes (what a turning robot adds: a gap it fits sideways).
            turned_only = not circle and not one_heading
            result = pulls.run(turn=level > 0, pull_back=not turned_only)
            if result is not None:
                found.append(result)
        return min(found, key=lambda f: f[0])[1] if found else None

    def next(
        self,
        plan: Plan,
        level: int = LEVELS - 1,
        cancel: Cancel | None = None,
        cost_bound: CostBound = None,
    ) -> Plan:
        """A plan on the shrunk route of ``plan`` (verified or not).

        Raises:
            CdvizError: no route past the obstacles pulled back.
            CancelledError: cancelled while refining.
        """
        self.done[self._key(plan)] = level + 1
        stop = (lambda: bool(cancel.cancelled)) if cancel is not None else None
        found = self.route(plan, level, stop)
        if found is None:
            raise CdvizError("shrink: no route past the pushed obstacles pulled back")
        shrunk = drive_route(
            self.world, self.settings, found.route, cancel=cancel, cost_bound=cost_bound
        )
        if mcd_cost(self.world, shrunk) > (1.0 - MIN_GAIN) * mcd_cost(self.world, plan):
            # No gain: shrinking it again would repeat this.
            self.done[self._key(shrunk)] = LEVELS
        return shrunk


class _Pulls:
    """The search for cheaper poses of one plan's pushed obstacles on one depth map."""

    def __init__(
        self,
        depth_map: DepthMap,
        plan: Plan,
        stop: Callable[[], bool] | None,
        work: int = 10**9,
    ):
        self.map = depth_map
        self.work = work
        """Route searches left, in map layers (an all-headings map's search costs its
        headings): the search ends, keeping what it found, when they run out."""
        self.stop = stop or (lambda: False)
        self.world = depth_map.world
        self.start = {d.id: d.from_pose for d in plan.displaced if not d.removed}
        self.poses = {d.id: d.to_pose for d in plan.displaced if not d.removed}
        # A removed obstacle stays removed: nothing of it to avoid (the plan pays for it).
        self.gone = frozenset(d.id for d in plan.displaced if d.removed)
        self.route: DepthRoute | None = None
        # Routes past obstacles pulled back stay near the plan's path: searched there.
        self.within = depth_map.band(np.asarray(plan.states), BAND)

    def push(self, oid: str, pose: Pose) -> float:
        a = self.start[oid]
        return math.hypot(pose[0] - a[0], pose[1] - a[1])

    def past(self, trial: dict[str, Pose]) -> DepthRoute | None:
        layers = len(self.map.grid.headings)
        if self.work < layers:
            return None  # out of searches: as if closed
        self.work -= layers
        return self.map.route_past(trial, self.gone, slack=self.map.grid.res, within=self.within)

    def smallest(
        self, pose_at: Callable[[float], Pose], oid: str, top: float
    ) -> tuple[float, DepthRoute] | None:
        """The smallest fraction ``f`` in (0, ``top``] (to within the bisections) whose
        ``pose_at(f)`` for ``oid`` leaves a route open, and that route."""
        found = self.past({**self.poses, oid: pose_at(top)})
        if found is None:
            return None
        lo, hi = 0.0, top
        for _ in range(BISECTIONS - 1):
            if self.stop():
                break
            mid = 0.5 * (lo + hi)
            route = self.past({**self.poses, oid: pose_at(mid)})
            if route is None:
                lo = mid
            else:
                hi, found = mid, route
        return hi, found

    def together(self) -> None:
        """All pushes pulled back along themselves by one fraction."""
        lo, hi = 0.0, 1.0
        for _ in range(BISECTIONS):
            if self.stop():
                return
            mid = 0.5 * (lo + hi)
            trial = {oid: _between(self.start[oid], p, mid) for oid, p in self.poses.items()}
            route = self.past(trial)
            if route is None:
                lo = mid
            else:
                hi, self.route = mid, route
        if hi < 1.0:
            self.poses = {oid: _between(self.start[oid], p, hi) for oid, p in self.poses.items()}

    def one(self, oid: str, turn: bool) -> None:
        """``oid`` pulled back along its push; with ``turn``, also pushed instead along
        each of :data:`DIRECTIONS` (clear of the route on another side): the least push
        that leaves a route open wins."""
        now = self.push(oid, self.poses[oid])
        here, there = self.start[oid], self.poses[oid]
        options: list[Callable[[float], Pose]] = [lambda f: _between(here, there, f)]
        o = self.world.obstacle(oid)
        if turn and o.motion in ("translate", "rigid"):
            options += [_along(here, now, 2 * math.pi * k / DIRECTIONS) for k in range(DIRECTIONS)]
        best: tuple[float, Pose, DepthRoute] | None = None
        for pose_at in options:
            if self.stop():
                break
            # Each further option must beat the best so far by a step (prunes most).
            top = FIRST_PULL * (1.0 if best is None else best[0])
            found = self.smallest(pose_at, oid, top)
            if found is not None and (best is None or found[0] < best[0]):
                best = (found[0], pose_at(found[0]), found[1])
        if best is not None:
            self.poses[oid] = best[1]
            self.route = best[2]

    def run(self, turn: bool, pull_back: bool = True) -> tuple[float, DepthRoute] | None:
        """(Predicted total push [m], the route), or None when nothing was pulled back.
        ``turn``: the longest pushes are also tried along other directions; without
        ``pull_back`` only that (not the pulls along the pushes themselves)."""
        if pull_back:
            self.together()
        longest = sorted(self.poses, key=lambda oid: -self.push(oid, self.poses[oid]))
        big = [oid for oid in longest if self.push(oid, self.poses[oid]) > BIG_PUSH]
        for k, oid in enumerate(big[:MAX_SINGLE]):
            if pull_back or (turn and k < MAX_TURNED):
                self.one(oid, turn=turn and k < MAX_TURNED)
        if self.route is None:
            return None
        # The shortcuts the drive takes stay clear of the obstacles where the route was
        # found clear of them (:func:`refine._smoothing`).
        targets = tuple(self.poses.items())
        route = dataclasses.replace(self.route.route, targets=targets)
        total = sum(self.push(oid, p) for oid, p in self.poses.items())
        return total, dataclasses.replace(self.route, route=route)


__all__ = ["Shrink"]
