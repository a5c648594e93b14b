"""Turn a candidate route into a verified plan, and rank plans by the objective.

Two refinements per route, both ending in the real displacement stage and the
exact check (:func:`cdviz.plan.verify_plan`):

- :func:`follow_route`: the overlap-stage MPC follows the route
  (``OverlapOptions(guide_route=...)``), a smooth trajectory that still avoids
  what it can on the way;
- :func:`drive_route`: the route itself (shortcut by :func:`routes.smooth`)
  driven by the robot's model (:func:`cdviz.grid.path_motion`): it
  overlaps exactly what the grid route overlaps, so a free route stays free.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from cdviz.cancel import Cancel
from cdviz.displace import BOUND_REASON, CostBound, bound_now, run_displacement_stage
from cdviz.errors import CdvizError
from cdviz.grid import path_motion, route_waypoints
from cdviz.plan import checked_plan, outcome_metrics, settings_record, solve
from cdviz.planner.routes import Route, smooth
from cdviz.result import OverlapSummary, Plan, mcd_cost
from cdviz.world import PlannerSettings, World

if TYPE_CHECKING:
    from cdviz.overlap import SolverCache

ROUTE_SPACING = 0.25
"""Waypoint spacing of a route the MPC follows [m]."""


def metric(plan: Plan, name: str, default: Any = None) -> Any:
    """A plan metric by name: a typed field of ``plan.metrics`` or one of its extras."""
    if hasattr(plan.metrics, name) and name != "extras":
        return getattr(plan.metrics, name)
    return plan.metrics.extras.get(name, default)


def with_extras(plan: Plan, **extras: Any) -> Plan:
    """The plan with more metrics extras (planner bookkeeping)."""
    return dataclasses.replace(plan, metrics=plan.metrics.with_extras(**extras))


def weighted_count(world: World, plan: Plan) -> float:
    """Summed weight of the obstacles the plan displaces."""
    weights = {o.id: o.weight for o in world.obstacles}
    return float(sum(weights.get(d.id, 1.0) for d in plan.displaced))


def total_displacement(plan: Plan) -> float:
    """Summed displacement distance [m]."""
    return float(sum(d.distance for d in plan.displaced))


def score(world: World, plan: Plan, objective: str) -> tuple[float, ...]:
    """Sort key, smaller is better: verified plans first, then by the objective.

    MCD: :func:`cdviz.result.mcd_cost` (total displacement plus the weight of
    removed obstacles), then total rotation (what rotate-only obstacles move), then
    path length. MCR: weighted count, then displacement, then path
    length. Unverified plans rank by how many problems
    they have (a plan that reached the goal with one unresolved obstacle beats
    one that stalled).
    """
    length = float(metric(plan, "path_length", math.inf) or math.inf)
    if not plan.verified:
        return (1.0, float(len(plan.problems)), total_displacement(plan), length)
    if objective == "mcr":
        return (0.0, weighted_count(world, plan), total_displacement(plan), length)
    if objective == "shortest":
        return (0.0, length, total_displacement(plan), 0.0)
    rotation = float(sum(d.rotation for d in plan.displaced))
    return (0.0, mcd_cost(world, plan), rotation, length)


def better(world: World, a: Plan, b: Plan | None, objective: str) -> bool:
    """Whether ``a`` beats ``b`` by more than float noise (1e-6 relative)."""
    if b is None:
        return True
    ka, kb = score(world, a, objective), score(world, b, objective)
    for x, y in zip(ka, kb, strict=True):
        if abs(x - y) > 1e-6 * max(1.0, abs(y)):
            return x < y
    return False


def follow_route(
    world: World,
    settings: PlannerSettings,
    route: Route,
    *,
    cancel: Cancel | None = None,
    cache: SolverCache | None = None,
) -> Plan:
    """The overlap-stage MPC following the route, displaced and verified.

    MCR releases the route's obstacles (they cost nothing once the route removes
    them); MCD keeps its overlap cost, so the MPC still shaves depth off them.
    """
    from cdviz.overlap import OverlapOptions

    waypoints = route_waypoints(route.path, ROUTE_SPACING)
    release = route.obstacle_ids if settings.objective == "mcr" else ()
    options = OverlapOptions(
        guide_route=tuple((float(p[0]), float(p[1]), float(p[2])) for p in waypoints),
        route_release=tuple(release),
    )
    return solve(world, settings, cancel=cancel, options=options, cache=cache)


def _smoothing(
    world: World, settings: PlannerSettings, route: Route
) -> tuple[World, np.ndarray, tuple[str, ...]]:
    """Where shortcuts may go: for an MCD route, clear of every obstacle at the pose
    the search moves it to (so the displacement it priced still clears the path);
    for MCD otherwise, and for a depth route, clear of every obstacle (overlaps stay
    where the grid route has them: cutting deeper would cost displacement, or pass a
    ``max_displacement``); for MCR, anywhere in the obstacles the route removes anyway."""
    if route.targets:
        moved = world
        for oid, pose in route.targets:
            moved = moved.replace_obstacle(dataclasses.replace(moved.obstacle(oid), pose=pose))
        return moved, route.path, ()
    if settings.objective == "mcd" or route.name.startswith("depth"):
        # A depth route chose how deep it goes into each obstacle: keep that.
        return world, route.path, ()
    return world, route.path, route.obstacle_ids


def preview_route(world: World, settings: PlannerSettings, route: Route) -> Plan:
    """The route as the grid has it, driven by the robot's model: an unverified plan with
    nothing displaced, to draw while the real candidates run.

    Raises:
        CdvizError: the drive would take too many steps (:data:`MAX_DRIVE_STEPS`).
    """
    _check_drive_length(world, settings, route.path)
    return _driven(world, settings, route, route.path)


def _driven(world: World, settings: PlannerSettings, route: Route, path: np.ndarray) -> Plan:
    """The path driven by the robot's model, as a plan with nothing displaced yet."""
    states, controls = path_motion(world, path, settings.dt)
    return Plan(
        world=world.name,
        objective=settings.objective,
        settings=settings_record(settings),
        dt=settings.dt,
        states=tuple((float(s[0]), float(s[1]), float(s[2])) for s in states),
        controls=tuple(tuple(float(v) for v in u) for u in controls),
        overlap=OverlapSummary(
            status="reached_goal",
            message=f"grid route ({route.name}, {route.status}) driven by the robot's model",
            obstacle_ids=tuple(o.id for o in world.movable),
            touched=route.obstacle_ids,
        ),
        model=world.robot.model,
        limits=dict(world.robot.limits),
    )


def drive_route(
    world: World,
    settings: PlannerSettings,
    route: Route,
    *,
    cancel: Cancel | None = None,
    cost_bound: CostBound = None,
    on_motion: Callable[[Plan], None] | None = None,
) -> Plan:
    """The (shortcut) route driven by the robot's model, displaced and verified.

    ``on_motion``: called with the driven trajectory (nothing displaced yet) before
    stage 2 runs, as :func:`cdviz.plan.solve` does with stage 1's.

    ``cost_bound``: the MCD cost (:func:`cdviz.result.mcd_cost`) of the best plan the
    caller holds; once stage 2 passes it the plan cannot win, so stage 2 stops and the
    plan is returned unverified, unchecked (``displacement.cut_by_bound``). A callable
    is asked as stage 2 goes and before the exact check (a better plan may arrive
    from the search process meanwhile).

    Raises:
        CdvizError: when the model cannot follow grid moves (a non-circular unicycle).
        CancelledError: when cancelled during the displacement stage.
    """
    t0 = time.perf_counter()
    if on_motion is not None:
        # The route as the grid has it, before the shortcuts (which take longer on a
        # big world): something to draw at once.
        on_motion(preview_route(world, settings, route))
    moved, path, through = _smoothing(world, settings, route)
    plan = _drive(
        world,
        settings,
        route,
        smooth_in=(moved, path, through),
        t0=t0,
        cancel=cancel,
        cost_bound=cost_bound,
    )
    if through and any(why != BOUND_REASON for _, why in plan.unresolved):
        # MCR shortcuts cut into the route's obstacles (they are moved anyway), and a
        # deeper cut needs a longer push: past a ``max_displacement``, or where there is
        # no room. Once more with the shortcuts kept out of every obstacle, as for MCD
        # (bounded-s13-002: the exact route's 2 obstacles then clear).
        plan = _drive(
            world,
            settings,
            route,
            smooth_in=(moved, path, ()),
            t0=time.perf_counter(),
            cancel=cancel,
            cost_bound=cost_bound,
        )
    return plan


def _drive(
    world: World,
    settings: PlannerSettings,
    route: Route,
    *,
    smooth_in: tuple[World, np.ndarray, tuple[str, ...]],
    t0: float,
    cancel: Cancel | None,
    cost_bound: CostBound,
) -> Plan:
    """:func:`drive_route` for one choice of where the shortcuts may go."""
    stop = (lambda: bool(cancel.cancelled)) if cancel is not None else None
    path = smooth(*smooth_in, cancel=stop)
    _check_drive_length(world, settings, path)
    probe = _driven(world, settings, route, path)
    states = np.asarray(probe.states, dtype=float)
    controls = probe.controls
    smooth_s = time.perf_counter() - t0
    dense = probe.dense_poses()
    # The search's targets clear the route together: stage 2 tries them as well.
    stage2 = run_displacement_stage(
        world, dense, cancel=cancel, cost_bound=cost_bound, hints=dict(route.targets)
    )
    metrics = dataclasses.replace(
        outcome_metrics(world, np.asarray(states, dtype=float), dense, stage2),
        overlap_stage_s=route.elapsed_s + smooth_s,
        displacement_stage_s=stage2.elapsed_s,
        extras={"overlap_status": "reached_goal", "overlap_steps": len(controls)},
    )
    plan = dataclasses.replace(probe, displacement=stage2, metrics=metrics)
    bound = bound_now(cost_bound)
    if bound is not None and (stage2.cut_by_bound or mcd_cost(world, plan) > bound):
        why = f"costs more than the best plan so far ({bound:.3f}): not checked"
        return dataclasses.replace(plan, verified=False, problems=(why,))
    return checked_plan(world, plan, cancel)  # the exact check takes up to 0.7 s on abcd


MAX_DRIVE_STEPS = 4000
"""Most steps a driven route may take: a robot slowed to its floor limits would need
hundreds of thousands, and stage 2 sweeps every one of them."""


def _check_drive_length(world: World, settings: PlannerSettings, path: np.ndarray) -> None:
    """Refuse a route whose drive at the robot's speed limit takes too many steps.

    Raises:
        CdvizError: naming the step count and the limit.
    """
    from cdviz.dynamics import robot_model  # CasADi: already loaded by the planner

    model = robot_model(world.robot.model, settings.dt, world.robot.limits)
    length = float(np.sum(np.hypot(*np.diff(path[:, :2], axis=0).T)))
    steps = length / max(model.max_step_distance, 1e-12)
    if steps > MAX_DRIVE_STEPS:
        raise CdvizError(
            f"driving this route ({length:.1f} m) takes about {steps:.0f} steps at the "
            f"robot's speed limit, more than {MAX_DRIVE_STEPS}: not driven"
        )


def can_drive(world: World) -> bool:
    """Whether :func:`drive_route` can follow grid moves with this robot."""
    from cdviz.world import Circle

    return world.robot.model != "unicycle" or isinstance(world.robot.shape, Circle)


__all__ = [
    "better",
    "can_drive",
    "drive_route",
    "follow_route",
    "preview_route",
    "metric",
    "score",
    "total_displacement",
    "weighted_count",
    "with_extras",
]
