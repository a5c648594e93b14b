"""Stage 1 -> stage 2 -> an independent exact check: a verified :class:`Plan`.

:func:`solve` runs the overlap stage (:mod:`cdviz.overlap`), densifies its
controls into the poses the robot really passes through
(:meth:`cdviz.dynamics.RobotModel.densify`, ``SUBSTEPS`` per step), displaces
the obstacles those poses overlap (:mod:`cdviz.displace`) and checks the result
with :func:`verify_plan`, which trusts neither stage: it re-simulates the
controls, sweeps the robot with :func:`cdviz.geometry.swept_footprint` and
measures every overlap with shapely.

A plan serialises as Plan JSON v1 (:meth:`Plan.to_dict`, :func:`save_plan`,
:func:`load_plan`); the names of issue 4 are kept, extra fields are added
beside them (``overlap``, ``unresolved``, ``substeps``, ``goal_tolerance``).

Cancelling (``cancel.cancel()``) makes :func:`solve` raise
:class:`cdviz.errors.CancelledError`, in either stage; other stage-1 failures
(``solver_failure``, ``stalled``, ``step_limit``) still give a Plan, marked
unverified, whose problems say what happened.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from cdviz.cancel import Cancel
from cdviz.displace import Displacement, DisplacementResult, run_displacement_stage
from cdviz.dynamics import robot_model
from cdviz.errors import CancelledError, CdvizError
from cdviz.geometry import footprint, swept_path, wrap_angle
from cdviz.tolerances import AREA_TOLERANCE, DYNAMICS_TOLERANCE, GOAL_TOLERANCE, TOUCH_DEPTH
from cdviz.world import PlannerSettings, Pose, World

FORMAT = "cdviz.plan"
VERSION = 1
SUBSTEPS = 4
"""Dense poses per MPC step used by stage 2 and by the check."""

Progress = Callable[[str, float], None]
SEEDS: tuple[str | None, ...] = (None, "mcr-exact", "off")
"""Values of :func:`solve`'s ``seed``."""


@dataclass(frozen=True)
class Plan:
    """A two-stage plan: the robot's trajectory and the obstacles it displaces.

    Fields mirror Plan JSON v1; arrays are tuples so the plan is immutable data.
    """

    world: str
    """Name of the world it was solved for."""
    objective: str
    """``mcd``, ``mcr`` or ``shortest``."""
    settings: Mapping[str, float]
    """Planner settings used: horizon, dt, M_x, M_i, M_u, M_g."""
    dt: float
    """Step between states [s]."""
    states: tuple[tuple[float, float, float], ...]
    """Robot poses x_0 .. x_T (T + 1, 3)."""
    controls: tuple[tuple[float, ...], ...]
    """Controls u_0 .. u_{T-1} (T, nu)."""
    displaced: tuple[Displacement, ...] = ()
    """Obstacles that moved."""
    metrics: Mapping[str, Any] = field(default_factory=dict)
    """reached_goal, goal_error, displaced_count, total_displacement, total_rotation,
    path_length, overlap_stage_s, displacement_stage_s, verify_s and more."""
    verified: bool = False
    """True when :func:`verify_plan` found no problem (and both stages succeeded)."""
    problems: tuple[str, ...] = ()
    """What failed, one line each, naming the obstacle and step."""
    model: str = "omni"
    """Robot model the controls are for."""
    limits: Mapping[str, float] = field(default_factory=dict)
    """Robot limit overrides the controls were planned with."""
    substeps: int = SUBSTEPS
    """Dense poses per step for the swept checks."""
    goal_tolerance: float = GOAL_TOLERANCE
    """Position tolerance of the goal check [m]."""
    overlap_status: str = "reached_goal"
    """Stage 1's status."""
    overlap_message: str = ""
    """Stage 1's one-line message."""
    overlap_ids: tuple[str, ...] = ()
    """Movable obstacles, the column order of ``overlap_depths``."""
    overlap_depths: tuple[tuple[float, ...], ...] = ()
    """Stage 1's summed circle depth per state and movable obstacle (T + 1, n) [m]."""
    overlap_touched: tuple[str, ...] = ()
    """Obstacles stage 1's trajectory touched (circle covers)."""
    unresolved: tuple[tuple[str, str], ...] = ()
    """(obstacle id, reason) stage 2 could not clear."""
    format: str = FORMAT
    version: int = VERSION

    # ----------------------------------------------------------------- arrays

    @property
    def states_array(self) -> np.ndarray:
        return np.asarray(self.states, dtype=float).reshape(-1, 3)  # (T + 1, 3)

    @property
    def controls_array(self) -> np.ndarray:
        nu = 2 if self.model == "unicycle" else 3
        return np.asarray(self.controls, dtype=float).reshape(-1, nu)  # (T, nu)

    def touched_per_state(self) -> tuple[tuple[str, ...], ...]:
        """Per state, the obstacles stage 1's circles overlapped (for animation)."""
        return tuple(
            tuple(oid for oid, d in zip(self.overlap_ids, row, strict=True) if d > TOUCH_DEPTH)
            for row in self.overlap_depths
        )

    def dense_poses(self) -> np.ndarray:
        """The poses the robot passes through, ``substeps`` per step (N, 3)."""
        model = robot_model(self.model, self.dt, self.limits)
        return model.densify(self.states_array, self.controls_array, self.substeps)

    def displaced_world(self, world: World) -> World:
        """The world with each displaced obstacle at its new pose.

        Raises:
            CdvizError: when the plan names an obstacle the world does not have.
        """
        ids = {o.id for o in world.obstacles}
        for d in self.displaced:
            if d.id not in ids:
                raise CdvizError(
                    f"plan for world {self.world!r} displaces obstacle {d.id!r}, "
                    f"which world {world.name!r} does not have"
                )
            world = world.replace_obstacle(
                dataclasses.replace(world.obstacle(d.id), pose=d.to_pose)
            )
        return world

    # ----------------------------------------------------------------- JSON

    def to_dict(self) -> dict[str, Any]:
        """Plan JSON v1 data."""
        return {
            "format": self.format,
            "version": self.version,
            "world": self.world,
            "objective": self.objective,
            "settings": dict(self.settings),
            "dt": self.dt,
            "states": [list(s) for s in self.states],
            "controls": [list(u) for u in self.controls],
            "displaced": [d.to_dict() for d in self.displaced],
            "metrics": dict(self.metrics),
            "verified": self.verified,
            "problems": list(self.problems),
            "model": self.model,
            "limits": dict(self.limits),
            "substeps": self.substeps,
            "goal_tolerance": self.goal_tolerance,
            "overlap": {
                "status": self.overlap_status,
                "message": self.overlap_message,
                "obstacle_ids": list(self.overlap_ids),
                "depths": [list(r) for r in self.overlap_depths],
                "touched": list(self.overlap_touched),
                "touched_per_state": [list(t) for t in self.touched_per_state()],
            },
            "unresolved": [{"id": oid, "reason": why} for oid, why in self.unresolved],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<plan>") -> Plan:
        """Read Plan JSON v1 data (the inverse of :meth:`to_dict`).

        Raises:
            CdvizError: naming the source and field when the data is not a v1 plan.
        """

        def fail(where: str, what: str) -> CdvizError:
            return CdvizError(f"{source}: {where}: {what}")

        if not isinstance(data, Mapping):
            raise fail("<top level>", "expected a JSON object")
        if data.get("format") != FORMAT:
            raise fail("format", f"found {data.get('format')!r}; expected {FORMAT!r}")
        if data.get("version") != VERSION:
            raise fail("version", f"found {data.get('version')!r}; this cdviz reads {VERSION}")
        try:
            overlap = data.get("overlap", {})
            return cls(
                world=str(data["world"]),
                objective=str(data["objective"]),
                settings=dict(data.get("settings", {})),
                dt=float(data["dt"]),
                states=tuple(_pose(s) for s in data["states"]),
                controls=tuple(tuple(float(v) for v in u) for u in data["controls"]),
                displaced=tuple(Displacement.from_dict(d) for d in data.get("displaced", [])),
                metrics=dict(data.get("metrics", {})),
                verified=bool(data.get("verified", False)),
                problems=tuple(str(p) for p in data.get("problems", [])),
                model=str(data.get("model", "omni")),
                limits={str(k): float(v) for k, v in data.get("limits", {}).items()},
                substeps=int(data.get("substeps", SUBSTEPS)),
                goal_tolerance=float(data.get("goal_tolerance", GOAL_TOLERANCE)),
                overlap_status=str(overlap.get("status", "reached_goal")),
                overlap_message=str(overlap.get("message", "")),
                overlap_ids=tuple(str(i) for i in overlap.get("obstacle_ids", [])),
                overlap_depths=tuple(
                    tuple(float(v) for v in row) for row in overlap.get("depths", [])
                ),
                overlap_touched=tuple(str(i) for i in overlap.get("touched", [])),
                unresolved=tuple(
                    (str(u["id"]), str(u["reason"])) for u in data.get("unresolved", [])
                ),
            )
        except KeyError as error:
            raise fail(str(error.args[0]), "this field is required") from error
        except (TypeError, ValueError, IndexError) as error:
            raise fail("<plan>", f"malformed value ({error})") from error


def _pose(values: Sequence[float] | np.ndarray) -> Pose:
    if len(values) != 3:
        raise ValueError(f"expected [x, y, theta], got {list(values)!r}")
    return (float(values[0]), float(values[1]), float(values[2]))


def save_plan(plan: Plan, path: str | Path) -> None:
    """Write the plan as indented Plan JSON v1."""
    Path(path).write_text(json.dumps(plan.to_dict(), indent=2) + "\n")


def load_plan(path: str | Path) -> Plan:
    """Read a Plan JSON v1 file.

    Raises:
        CdvizError: the file is missing, not JSON, or not a v1 plan.
    """
    try:
        data = json.loads(Path(path).read_text())
    except OSError as error:
        raise CdvizError(f"{path}: cannot read the plan ({error.strerror})") from error
    except json.JSONDecodeError as error:
        raise CdvizError(f"{path}: line {error.lineno}: not valid JSON ({error.msg})") from error
    return Plan.from_dict(data, str(path))


# --------------------------------------------------------------------------- solve


def solve(
    world: World,
    settings: PlannerSettings | None = None,
    *,
    progress: Progress | None = None,
    cancel: Cancel | None = None,
    verbose: bool = False,
    seed: str | None = None,
) -> Plan:
    """Plan a path and the displacements that clear it, then check both exactly.

    Args:
        world: the problem.
        settings: objective, horizon and weights; default ``world.planner``.
        progress: called as ``progress(stage, fraction)`` with stage ``"overlap"``,
            ``"displacement"`` or ``"verify"`` and fraction in [0, 1].
        cancel: a :class:`cdviz.overlap.CancelToken`; cancelling raises.
        verbose: print the solver log and a line per stage.
        seed: how the overlap stage is steered. ``None``: the default
            :class:`cdviz.overlap.OverlapOptions` (MCR follows a weighted grid path,
            ``mcr_route``). ``"mcr-exact"``: first solve the exact MCR on a grid
            (:func:`cdviz.reference.seed_route`, obstacle weights count) and let the
            overlap stage follow that route (a carrot point along it instead of the
            goal; MCR does not avoid the obstacles the route removes); the search
            time is part of ``overlap_stage_s`` and also reported as ``seed_s``.
            ``"off"``: the paper's plain MPC (no MCR grid path; the fixed-obstacle
            guide still helps out of dead ends).

    Returns:
        The plan; ``plan.verified`` says whether it passed :func:`verify_plan`,
        ``plan.problems`` what failed otherwise.

    Raises:
        CancelledError: the token was cancelled during either stage.
    """
    from cdviz.overlap import run_overlap_stage  # the heavy CasADi stage, imported on use

    settings = settings or world.planner

    def report(stage: str, fraction: float) -> None:
        if progress is not None:
            progress(stage, min(1.0, max(0.0, fraction)))

    if seed not in SEEDS:
        raise CdvizError(f"unknown seed {seed!r}; allowed: None, mcr-exact, off")
    report("overlap", 0.0)
    t0 = time.perf_counter()
    options = None
    seed_metrics: dict[str, Any] = {}
    if seed == "off":
        from cdviz.overlap import OverlapOptions

        options = OverlapOptions(mcr_route=False)
        seed_metrics = {"seed": seed}
    if seed == "mcr-exact":
        from cdviz.grid import seed_route
        from cdviz.overlap import OverlapOptions

        stop = (lambda: bool(cancel.cancelled)) if cancel is not None else None
        route, ref = seed_route(world, cancel=stop)
        if cancel is not None and cancel.cancelled:
            raise CancelledError("solve cancelled during the seed search")
        seed_metrics = {
            "seed": seed,
            "seed_status": ref.status,
            "seed_cost": ref.cost if math.isfinite(ref.cost) else None,
            "seed_obstacles": list(ref.obstacle_ids),
            "seed_s": time.perf_counter() - t0,
        }
        if len(route) >= 2:
            release = ref.obstacle_ids if settings.objective == "mcr" else ()
            options = OverlapOptions(
                guide_route=tuple((float(r[0]), float(r[1]), float(r[2])) for r in route),
                route_release=tuple(release),
            )
    overlap = run_overlap_stage(
        world,
        settings,
        progress=lambda k, n: report("overlap", k / max(n, 1)),
        cancel=cancel,  # type: ignore[arg-type]
        verbose=verbose,
        options=options,
    )
    overlap_s = time.perf_counter() - t0
    if overlap.status == "cancelled" or (cancel is not None and cancel.cancelled):
        raise CancelledError("solve cancelled during the overlap stage")
    report("overlap", 1.0)
    if verbose:
        print(f"overlap stage: {overlap.status} in {overlap_s:.2f} s ({overlap.message})")

    states = np.asarray(overlap.states, dtype=float).reshape(-1, 3)
    controls = np.asarray(overlap.controls, dtype=float)
    model = robot_model(world.robot.model, settings.dt, world.robot.limits)
    dense = model.densify(states, controls, SUBSTEPS)

    report("displacement", 0.0)
    stage2 = run_displacement_stage(
        world,
        dense,
        cancel=cancel,
        progress=lambda k, n: report("displacement", k / max(n, 1)),
    )
    report("displacement", 1.0)
    if verbose:
        print(
            f"displacement stage: {len(stage2.displacements)} moved, "
            f"{len(stage2.unresolved)} unresolved in {stage2.elapsed_s:.2f} s"
        )

    per_ms = np.asarray(stage2.per_obstacle_ms, dtype=float)
    metrics: dict[str, Any] = {
        **outcome_metrics(world, states, dense, stage2),
        "overlap_stage_s": overlap_s,
        "displacement_stage_s": stage2.elapsed_s,
        "overlap_status": overlap.status,
        "overlap_build_s": overlap.build_s,
        "overlap_solve_s": overlap.solve_s,
        "overlap_steps": len(controls),
        "overlap_iterations": overlap.iterations,
        "overlap_failures": overlap.failures,
        "touched_count": len(overlap.touched),
        "displacement_ms_median": float(np.median(per_ms)) if len(per_ms) else 0.0,
        "displacement_ms_max": float(np.max(per_ms)) if len(per_ms) else 0.0,
        **seed_metrics,
    }
    plan = Plan(
        world=world.name,
        objective=settings.objective,
        settings={
            "horizon": settings.horizon,
            "dt": settings.dt,
            "M_x": settings.M_x,
            "M_i": settings.M_i,
            "M_u": settings.M_u,
            "M_g": settings.M_g,
        },
        dt=settings.dt,
        states=tuple(_pose(s) for s in states),
        controls=tuple(tuple(float(v) for v in u) for u in controls),
        displaced=stage2.displacements,
        metrics=metrics,
        model=world.robot.model,
        limits=dict(world.robot.limits),
        overlap_status=overlap.status,
        overlap_message=overlap.message,
        overlap_ids=tuple(overlap.obstacle_ids),
        overlap_depths=tuple(
            tuple(float(v) for v in row) for row in np.asarray(overlap.overlaps, dtype=float)
        ),
        overlap_touched=tuple(overlap.touched),
        unresolved=stage2.unresolved,
    )

    report("verify", 0.0)
    t0 = time.perf_counter()
    problems: list[str] = []
    if overlap.status != "reached_goal":
        problems.append(f"overlap stage ended with {overlap.status}: {overlap.message}")
    problems += [f"obstacle {oid!r} not displaced: {why}" for oid, why in stage2.unresolved]
    problems += verify_plan(world, plan)
    verify_s = time.perf_counter() - t0
    report("verify", 1.0)
    if verbose:
        print(f"verify: {len(problems)} problems in {verify_s:.2f} s")
    return dataclasses.replace(
        plan,
        verified=not problems,
        problems=tuple(problems),
        metrics={**metrics, "verify_s": verify_s},
    )


# --------------------------------------------------------------------------- verify


def outcome_metrics(
    world: World, states: np.ndarray, dense: np.ndarray, stage2: DisplacementResult
) -> dict[str, Any]:
    """The metrics every plan reports about its trajectory and its displacements.

    Args:
        world: the problem.
        states: the plan's states (T + 1, 3).
        dense: the dense poses the displacement stage cleared (N, 3).
        stage2: what the displacement stage did.
    """
    goal = np.asarray(world.robot.goal, dtype=float)
    goal_error = float(np.hypot(*(states[-1, :2] - goal[:2])))
    return {
        "reached_goal": bool(goal_error <= GOAL_TOLERANCE),
        "goal_error": goal_error,
        "goal_heading_error": abs(wrap_angle(float(states[-1, 2] - goal[2]))),
        "displaced_count": len(stage2.displacements),
        "total_displacement": float(sum(d.distance for d in stage2.displacements)),
        "total_rotation": float(sum(d.rotation for d in stage2.displacements)),
        "path_length": float(np.sum(np.hypot(*np.diff(dense[:, :2], axis=0).T))),
        "overlapped_count": len(stage2.overlapped),
        "unresolved_count": len(stage2.unresolved),
    }


def verify_plan(world: World, plan: Plan) -> tuple[str, ...]:
    """Check a plan against its world with exact geometry; trusts neither stage.

    Checks, each problem one line naming the obstacle id and the step:

    - the plan is for this robot (model) and its displacements name obstacles of
      this world, starting from their poses in it;
    - the states start at the world's start and follow from the controls (re-simulated);
    - the robot, swept between consecutive dense poses (``plan.substeps`` per
      step, :func:`cdviz.geometry.swept_footprint`), overlaps no obstacle at its
      final pose by more than ``AREA_TOLERANCE`` m^2, fixed ones included, and
      stays inside the bounds;
    - each displaced obstacle overlaps no other obstacle (touching allowed), stays
      in the bounds, is movable, and keeps its ``motion`` and ``max_displacement``;
      the listed distance and rotation are the real ones;
    - the final position is within ``plan.goal_tolerance`` of the goal.

    Returns:
        The problems; ``()`` when the plan is verified.
    """
    problems: list[str] = []
    states = plan.states_array
    if len(states) == 0:
        return ("the plan has no states",)
    if plan.model != world.robot.model:
        problems.append(
            f"plan is for robot model {plan.model!r}, the world's is {world.robot.model!r}"
        )
        return tuple(problems)

    # Displacements: real obstacles, from their world poses, within their limits.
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
        if o.motion == "translate" and turn > 1e-9:
            problems.append(f"obstacle {d.id!r} may only translate but turned {turn:.3g} rad")
        if o.motion == "rotate" and distance > 1e-9:
            problems.append(f"obstacle {d.id!r} may only rotate but moved {distance:.3g} m")
        if o.max_displacement is not None and distance > o.max_displacement + 1e-9:
            problems.append(
                f"obstacle {d.id!r} moved {distance:.3f} m, more than its "
                f"max_displacement {o.max_displacement:g} m"
            )
    final = world
    for d in plan.displaced:
        if d.id in ids:
            final = final.replace_obstacle(
                dataclasses.replace(final.obstacle(d.id), pose=d.to_pose)
            )

    # Dynamics: the states are what the controls do.
    start = np.asarray(world.robot.start, dtype=float)
    if np.max(np.abs(states[0] - start)) > DYNAMICS_TOLERANCE:
        problems.append(f"the plan starts at {states[0].tolist()}, the world at {list(start)}")
    try:
        model = robot_model(plan.model, plan.dt, plan.limits)
        controls = plan.controls_array
    except ValueError as error:
        return (*problems, f"cannot rebuild the robot model: {error}")
    if len(controls) != len(states) - 1:
        return (
            *problems,
            f"{len(controls)} controls for {len(states)} states (expected one fewer)",
        )
    if len(controls):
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
    dense = model.densify(states, controls, plan.substeps)

    # The robot's sweep against every obstacle at its final pose, and the bounds.
    sweeps = swept_path(world.robot.shape, dense)  # one per dense step
    polys = [footprint(o.shape, o.pose) for o in final.obstacles]
    if polys:
        tree = shapely.STRtree(polys)
        step_idx, obstacle_idx = tree.query(sweeps, predicate="intersects")
        areas = shapely.area(
            shapely.intersection(
                np.asarray(sweeps, dtype=object)[step_idx],
                np.asarray(polys, dtype=object)[obstacle_idx],
            )
        )
        worst: dict[int, tuple[float, int]] = {}
        for k, j, area in zip(step_idx, obstacle_idx, areas, strict=True):
            if area > AREA_TOLERANCE:
                best = worst.get(int(j))
                if best is None:
                    worst[int(j)] = (float(area), int(k))
                elif area > best[0]:
                    worst[int(j)] = (float(area), best[1])
        for j, (area, k) in sorted(worst.items(), key=lambda item: item[1][1]):
            o = final.obstacles[j]
            kind = "fixed obstacle" if not o.movable else "obstacle"
            moved = " at its displaced pose" if o.id in seen else ""
            problems.append(
                f"robot overlaps {kind} {o.id!r}{moved} (up to {area:.3g} m^2), first between "
                f"dense poses {k} and {k + 1} (state {k // max(plan.substeps, 1)})"
            )
    box = shapely.box(*world.bounds)
    outside = shapely.area(shapely.difference(np.asarray(sweeps, dtype=object), box))
    if np.any(outside > AREA_TOLERANCE):
        k = int(np.argmax(outside > AREA_TOLERANCE))
        problems.append(
            f"robot leaves the bounds between dense poses {k} and {k + 1} "
            f"(state {k // max(plan.substeps, 1)}, {float(outside[k]):.3g} m^2 outside)"
        )

    # Displaced obstacles against every other obstacle and the bounds.
    if polys:
        reported: set[frozenset[int]] = set()
        for d in plan.displaced:
            if d.id not in ids:
                continue
            k = next(i for i, o in enumerate(final.obstacles) if o.id == d.id)
            poly = polys[k]
            for j in tree.query(poly, predicate="intersects"):
                j = int(j)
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

    # The goal.
    goal = np.asarray(world.robot.goal, dtype=float)
    miss = float(np.hypot(*(states[-1, :2] - goal[:2])))
    if miss > plan.goal_tolerance:
        problems.append(
            f"the robot ends {miss:.3f} m from the goal (tolerance {plan.goal_tolerance:g} m)"
        )
    return tuple(problems)


__all__ = [
    "AREA_TOLERANCE",
    "FORMAT",
    "GOAL_TOLERANCE",
    "SUBSTEPS",
    "VERSION",
    "Plan",
    "load_plan",
    "outcome_metrics",
    "save_plan",
    "solve",
    "verify_plan",
]
