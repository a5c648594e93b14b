"""The exact check of a plan against its world; trusts neither stage.

:func:`verify_plan` runs small ``check_*`` functions, each returning its
problems as lines that name the obstacle and the step:

- :func:`check_model`: the plan is for this robot's model;
- :func:`check_displacements`: moves name obstacles of this world, start from
  their poses, respect ``movable``, ``motion`` and ``max_displacement``, and
  list their real distance and rotation; removals (``"removed": true``) are of
  ``motion="remove"`` obstacles only and move nothing;
- :func:`check_dynamics`: states start at the world's start, controls keep the
  limits, and re-simulating the controls gives the states;
- :func:`check_sweep`: the robot, swept between consecutive dense poses
  (:func:`cdviz.geometry.swept_path`) and grown by the bound on how far the real
  arc strays from each chord (:meth:`cdviz.dynamics.RobotModel.chord_deviation`),
  overlaps no obstacle at its final pose by more than ``AREA_TOLERANCE`` and stays
  inside the bounds (removed obstacles are gone: :func:`final_world` leaves them
  out). So the check covers the real motion, at any limits and dt;
- :func:`check_displaced_obstacles`: moved obstacles overlap no other obstacle
  still there (removed ones are gone) and stay inside the bounds;
- :func:`check_goal`: the robot ends within the plan's goal tolerance.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import shapely

from cdviz.cancel import Cancel
from cdviz.dynamics import RobotModel, robot_model
from cdviz.errors import CancelledError
from cdviz.geometry import footprint, swept_path, wrap_angle
from cdviz.result import Plan
from cdviz.tolerances import AREA_TOLERANCE, DYNAMICS_TOLERANCE
from cdviz.world import Obstacle, World


def check_model(world: World, plan: Plan) -> list[str]:
    """The plan's controls are for the world's robot model."""
    if plan.model != world.robot.model:
        return [f"plan is for robot model {plan.model!r}, the world's is {world.robot.model!r}"]
    return []


def check_displacements(world: World, plan: Plan) -> list[str]:
    """Each move names a movable obstacle of the world, once, and keeps its limits."""
    problems: list[str] = []
    ids = {o.id for o in world.obstacles}
    seen: set[str] = set()
    for d in plan.displaced:
        if d.id not in ids:
            problems.append(f"displaced obstacle {d.id!r} is not in world {world.name!r}")
            continue
        if d.id in seen:
            problems.append(f"obstacle {d.id!r} is displaced twice")
        seen.add(d.id)
        o = world.obstacle(d.id)
        if np.max(np.abs(np.subtract(d.from_pose, o.pose))) > 1e-9:
            problems.append(
                f"obstacle {d.id!r}: displacement starts at {list(d.from_pose)}, "
                f"but the world has it at {list(o.pose)}"
            )
        distance = math.hypot(d.to_pose[0] - o.pose[0], d.to_pose[1] - o.pose[1])
        turn = abs(wrap_angle(d.to_pose[2] - o.pose[2]))
        if abs(distance - d.distance) > 1e-6 or abs(turn - d.rotation) > 1e-6:
            problems.append(
                f"obstacle {d.id!r}: listed distance {d.distance:.6g} m / rotation "
                f"{d.rotation:.6g} rad, real {distance:.6g} m / {turn:.6g} rad"
            )
        if not o.movable:
            problems.append(f"obstacle {d.id!r} is fixed but was displaced")
        if d.removed:
            problems += _check_removal(d.id, o, distance, turn)
            continue
        problems += o.move_problems(distance, turn)
    return problems


def _check_removal(oid: str, o: Obstacle, distance: float, turn: float) -> list[str]:
    """A removal is of a removable obstacle, and lists no move."""
    problems: list[str] = []
    if o.movable and o.motion != "remove":
        problems.append(
            f"obstacle {oid!r} is listed as removed, but its motion is {o.motion!r}; "
            "only obstacles with motion 'remove' may be removed"
        )
    if distance > 1e-9 or turn > 1e-9:
        problems.append(
            f"obstacle {oid!r} is listed as removed but also moves "
            f"({distance:.3g} m, {turn:.3g} rad); a removal stays at its pose"
        )
    return problems


def final_world(world: World, plan: Plan) -> World:
    """The world after the plan: every move that names one of its obstacles applied, and
    every rightful removal (of a movable ``motion="remove"`` obstacle) taken out.

    A removal of any other obstacle is a problem :func:`check_displacements` reports;
    that obstacle stays (at its listed pose), so the sweep also checks the robot
    against it.
    """
    ids = {o.id for o in world.obstacles}
    gone: set[str] = set()
    for d in plan.displaced:
        if d.id not in ids:
            continue
        world = world.replace_obstacle(dataclasses.replace(world.obstacle(d.id), pose=d.to_pose))
        if d.removed and world.obstacle(d.id).removable:
            gone.add(d.id)
    return dataclasses.replace(
        world, obstacles=tuple(o for o in world.obstacles if o.id not in gone)
    )


def check_dynamics(world: World, plan: Plan, model: RobotModel) -> list[str]:
    """States start at the world's start and follow from the controls within the limits."""
    problems: list[str] = []
    states = plan.states_array
    controls = plan.controls_array
    start = np.asarray(world.robot.start, dtype=float)
    if np.max(np.abs(states[0] - start)) > DYNAMICS_TOLERANCE:
        problems.append(f"the plan starts at {states[0].tolist()}, the world at {list(start)}")
    if len(controls) != len(states) - 1:
        return [
            *problems,
            f"{len(controls)} controls for {len(states)} states (expected one fewer)",
        ]
    if not len(controls):
        return problems
    over = np.abs(controls) > np.asarray(model.u_max) * (1 + 1e-6) + 1e-9
    if np.any(over):
        k = int(np.argwhere(over)[0][0])
        problems.append(
            f"control {k} {controls[k].tolist()} exceeds the limits {list(model.u_max)}"
        )
    replay = model.simulate(states[0], controls)
    offset = np.abs(replay - states)
    offset[:, 2] = np.abs((replay[:, 2] - states[:, 2] + math.pi) % (2 * math.pi) - math.pi)
    if np.max(offset) > DYNAMICS_TOLERANCE:
        k = int(np.argmax(np.max(offset, axis=1)))
        problems.append(
            f"state {k} does not follow from the controls (off by {np.max(offset):.3g})"
        )
    return problems


AREA_BATCH = 32
"""Intersections computed between two looks at the cancel token (a few ms with
256-vertex obstacles)."""


def _stop_if_cancelled(cancel: Cancel | None) -> None:
    if cancel is not None and cancel.cancelled:
        raise CancelledError("verification cancelled")


def _swept(world: World, plan: Plan, dense: np.ndarray, cancel: Cancel | None) -> list[Any]:
    """:func:`cdviz.geometry.swept_path`, grown by the chord deviation (the real path
    between samples is an arc), looking at the cancel token between batches."""
    return swept_path(
        world.robot.shape,
        dense,
        slack=plan.chord_slack() if len(dense) > 1 else 0.0,
        check=lambda: _stop_if_cancelled(cancel),
    )


def check_sweep(
    world: World, final: World, plan: Plan, dense: np.ndarray, cancel: Cancel | None = None
) -> list[str]:
    """The swept robot overlaps no obstacle at its final pose and stays in the bounds."""
    problems: list[str] = []
    moved = {d.id for d in plan.displaced if not d.removed}
    per_state = max(plan.substeps, 1)
    sweeps = _swept(world, plan, dense, cancel)  # one per interval
    polys = [footprint(o.shape, o.pose) for o in final.obstacles]
    if polys:
        step_idx, obstacle_idx = shapely.STRtree(polys).query(sweeps, predicate="intersects")
        swept_arr, poly_arr = np.asarray(sweeps, dtype=object), np.asarray(polys, dtype=object)
        areas = np.zeros(len(step_idx))
        for a in range(0, len(step_idx), AREA_BATCH):
            _stop_if_cancelled(cancel)
            b = slice(a, a + AREA_BATCH)
            areas[b] = shapely.area(
                shapely.intersection(swept_arr[step_idx[b]], poly_arr[obstacle_idx[b]])
            )
        worst: dict[int, tuple[float, int]] = {}  # obstacle -> (largest area, first step)
        for k, j, area in zip(step_idx, obstacle_idx, areas, strict=True):
            if area > AREA_TOLERANCE:
                seen = worst.get(int(j))
                if seen is None:
                    worst[int(j)] = (float(area), int(k))
                elif area > seen[0]:
                    worst[int(j)] = (float(area), seen[1])
        for j, (largest, k) in sorted(worst.items(), key=lambda item: item[1][1]):
            o = final.obstacles[j]
            kind = "fixed obstacle" if not o.movable else "obstacle"
            where = " at its displaced pose" if o.id in moved else ""
            problems.append(
                f"robot overlaps {kind} {o.id!r}{where} (up to {largest:.3g} m^2), first between "
                f"dense poses {k} and {k + 1} (state {k // per_state})"
            )
    box = shapely.box(*world.bounds)
    outside = shapely.area(shapely.difference(np.asarray(sweeps, dtype=object), box))
    if np.any(outside > AREA_TOLERANCE):
        k = int(np.argmax(outside > AREA_TOLERANCE))
        problems.append(
            f"robot leaves the bounds between dense poses {k} and {k + 1} "
            f"(state {k // per_state}, {float(outside[k]):.3g} m^2 outside)"
        )
    return problems


def check_displaced_obstacles(
    world: World, final: World, plan: Plan, cancel: Cancel | None = None
) -> list[str]:
    """Each moved obstacle overlaps no other obstacle and stays in the bounds."""
    problems: list[str] = []
    polys = [footprint(o.shape, o.pose) for o in final.obstacles]
    if not polys:
        return problems
    tree = shapely.STRtree(polys)
    index = {o.id: k for k, o in enumerate(final.obstacles)}
    box = shapely.box(*world.bounds)
    reported: set[frozenset[int]] = set()
    for d in plan.displaced:
        _stop_if_cancelled(cancel)
        k = index.get(d.id)
        if k is None or d.removed:  # not in this world, or removed: did not move
            continue
        poly = polys[k]
        for j in map(int, tree.query(poly, predicate="intersects")):
            if j == k or frozenset((j, k)) in reported:
                continue
            area = poly.intersection(polys[j]).area
            if area > AREA_TOLERANCE:
                reported.add(frozenset((j, k)))
                problems.append(
                    f"displaced obstacle {d.id!r} overlaps obstacle "
                    f"{final.obstacles[j].id!r} by {area:.3g} m^2"
                )
        out = poly.difference(box).area
        if out > AREA_TOLERANCE:
            problems.append(f"displaced obstacle {d.id!r} leaves the bounds ({out:.3g} m^2)")
    return problems


def check_goal(world: World, plan: Plan) -> list[str]:
    """The final position is within the plan's goal tolerance."""
    goal = np.asarray(world.robot.goal, dtype=float)
    miss = float(np.hypot(*(plan.states_array[-1, :2] - goal[:2])))
    if miss > plan.goal_tolerance:
        return [f"the robot ends {miss:.3f} m from the goal (tolerance {plan.goal_tolerance:g} m)"]
    return []


def verify_plan(world: World, plan: Plan, cancel: Cancel | None = None) -> tuple[str, ...]:
    """Check a plan against its world with exact geometry (the module docstring lists how).

    Args:
        world: the problem.
        plan: the plan to check.
        cancel: a cancel token, looked at between intervals of the sweep and batches
            of intersections; cancelling raises :class:`cdviz.errors.CancelledError`.

    Returns:
        The problems, one line each; ``()`` when the plan is verified.
    """
    if len(plan.states) == 0:
        return ("the plan has no states",)
    problems = check_model(world, plan)
    if problems:
        return tuple(problems)
    problems += check_displacements(world, plan)
    final = final_world(world, plan)
    try:
        model = robot_model(plan.model, plan.dt, plan.limits)
        plan.controls_array  # noqa: B018 - raises on a malformed control shape
    except ValueError as error:
        return (*problems, f"cannot rebuild the robot model: {error}")
    dynamics = check_dynamics(world, plan, model)
    problems += dynamics
    if len(plan.controls) != len(plan.states) - 1:
        return tuple(problems)
    dense = model.densify(plan.states_array, plan.controls_array, plan.substeps)
    _stop_if_cancelled(cancel)
    problems += check_sweep(world, final, plan, dense, cancel)
    problems += check_displaced_obstacles(world, final, plan, cancel)
    problems += check_goal(world, plan)
    return tuple(problems)


__all__ = [
    "check_displaced_obstacles",
    "check_displacements",
    "check_dynamics",
    "check_goal",
    "check_model",
    "check_sweep",
    "final_world",
    "verify_plan",
]
