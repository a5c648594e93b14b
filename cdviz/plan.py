"""Stage 1 -> stage 2 -> an independent exact check: a verified :class:`Plan`.

:func:`solve` runs the overlap stage (:mod:`cdviz.overlap`), densifies its
controls into the poses the robot really passes through
(:meth:`cdviz.dynamics.RobotModel.densify`, samples per step chosen from the motion), displaces
the obstacles those poses overlap (:mod:`cdviz.displace`) and checks the result
with :func:`cdviz.verify.verify_plan`, which trusts neither stage.

This is one run of the paper's two-stage method with one steering of stage 1;
:mod:`cdviz.planner` builds on it. The result is the typed :class:`Plan` of
:mod:`cdviz.result` (re-exported here with its JSON helpers, since ``solve``
returns it).

Cancelling (``cancel.cancel()``) makes :func:`solve` raise
:class:`cdviz.errors.CancelledError`, in either stage; other stage-1 failures
(``solver_failure``, ``stalled``, ``step_limit``) still give a Plan, marked
unverified, whose problems say what happened.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Literal, TypeAlias

import numpy as np

from cdviz.cancel import Cancel
from cdviz.displace import DisplacementResult, run_displacement_stage
from cdviz.dynamics import robot_model
from cdviz.errors import CancelledError, CdvizError
from cdviz.geometry import wrap_angle
from cdviz.result import SUBSTEPS, OverlapSummary, Plan, PlanMetrics, load_plan, save_plan
from cdviz.tolerances import GOAL_TOLERANCE
from cdviz.verify import verify_plan
from cdviz.world import PlannerSettings, World, check_settings

if TYPE_CHECKING:
    from cdviz.overlap import OverlapOptions, OverlapResult, SolverCache

Progress = Callable[[str, float], None]
Seed: TypeAlias = Literal["default", "off", "mcr-exact"]
"""How stage 1 is steered: ``default`` (MCR follows a weighted grid path), ``off`` (the
paper's plain MPC), ``mcr-exact`` (follow the exact grid MCR route)."""
SEEDS: tuple[Seed, ...] = ("default", "off", "mcr-exact")
"""Values of :func:`solve`'s ``seed``."""


# --------------------------------------------------------------------------- solve


def solve(
    world: World,
    settings: PlannerSettings | None = None,
    *,
    progress: Progress | None = None,
    cancel: Cancel | None = None,
    verbose: bool = False,
    seed: Seed = "default",
    options: OverlapOptions | None = None,
    cache: SolverCache | None = None,
    on_motion: Callable[[Plan], None] | None = None,
) -> Plan:
    """Plan a path and the displacements that clear it, then check both exactly.

    Args:
        world: the problem.
        settings: objective, horizon and weights; default ``world.planner``.
        progress: called as ``progress(stage, fraction)`` with stage ``"overlap"``,
            ``"displacement"`` or ``"verify"`` and fraction in [0, 1].
        cancel: a :class:`cdviz.cancel.CancelToken`; cancelling raises.
        verbose: print the solver log and a line per stage.
        seed: how the overlap stage is steered (:data:`SEEDS`). ``"default"``: the
            default :class:`cdviz.overlap.OverlapOptions` (MCR follows a weighted grid
            path, ``mcr_route``). ``"mcr-exact"``: first solve the exact MCR on a grid
            (obstacle weights count) and let the overlap stage follow that route (a
            carrot point along it instead of the goal; MCR does not avoid the obstacles
            the route removes); the search time is part of ``overlap_stage_s`` and also
            reported as ``seed_s``. ``"off"``: the paper's plain MPC (no MCR grid path;
            the fixed-obstacle guide still helps out of dead ends).
        options: overlap-stage options to use as given (e.g. a ``guide_route`` found by
            a global search); only with the default ``seed``.
        cache: the compiled-solver cache to build in or load from (the editor holds
            one and warms it at start-up); default ``cdviz.overlap.DEFAULT_CACHE``.
        on_motion: called with the unverified plan of stage 1 (states, controls, overlap
            summary; nothing displaced yet) as soon as it exists, so an editor can draw the
            trajectory while stage 2 and the check run.

    Returns:
        The plan; ``plan.verified`` says whether it passed
        :func:`cdviz.verify.verify_plan`, ``plan.problems`` what failed otherwise.

    Raises:
        CancelledError: the token was cancelled during either stage.
        CdvizError: an unknown seed, or both seed and options.
    """
    settings = world.planner if settings is None else check_settings(settings)
    if seed not in SEEDS:
        raise CdvizError(f"unknown seed {seed!r}; allowed values are {', '.join(SEEDS)}")
    if options is not None and seed != "default":
        raise CdvizError("give either seed or options, not both")

    def report(stage: str, fraction: float) -> None:
        if progress is not None:
            progress(stage, min(1.0, max(0.0, fraction)))

    overlap, overlap_s, seed_extras = _run_stage1(
        world, settings, seed, options, report, cancel, verbose, cache
    )
    probe = Plan(
        world=world.name,
        objective=settings.objective,
        settings=settings_record(settings),
        dt=settings.dt,
        states=tuple((float(x), float(y), float(t)) for x, y, t in overlap.states),
        controls=tuple(tuple(float(v) for v in u) for u in overlap.controls),
        overlap=OverlapSummary(
            status=overlap.status,
            message=overlap.message,
            obstacle_ids=tuple(overlap.obstacle_ids),
            depths=tuple(tuple(float(v) for v in row) for row in np.asarray(overlap.overlaps)),
            touched=tuple(overlap.touched),
        ),
        model=world.robot.model,
        limits=dict(world.robot.limits),
    )
    if on_motion is not None:
        on_motion(probe)
    checked = displace_and_check(
        world,
        probe,
        cancel=cancel,
        report=report,
        overlap_stage_s=overlap_s,
        extras={**_overlap_extras(overlap), **seed_extras},
    )
    if verbose:
        print(
            f"displacement stage: {len(checked.displaced)} moved, "
            f"{len(checked.unresolved)} unresolved in {checked.metrics.displacement_stage_s:.2f} s"
        )
        print(f"verify: {len(checked.problems)} problems in {checked.metrics.verify_s:.2f} s")
    return checked


def displace_and_check(
    world: World,
    probe: Plan,
    *,
    cancel: Cancel | None = None,
    report: Progress | None = None,
    overlap_stage_s: float = 0.0,
    extras: dict[str, Any] | None = None,
) -> Plan:
    """Stage 2 and the exact check for a plan whose motion is set (states, controls, overlap).

    The one tail every way of making a plan shares (a stage-1 run, a grid reference, a
    planner's candidate route): it picks the dense samples per step from the motion
    (:meth:`cdviz.dynamics.RobotModel.substeps_for`), lets stage 2 clear the swept robot
    grown by the chord deviation between samples, and checks the result with the same
    samples and growth (:func:`cdviz.verify.verify_plan`).

    Args:
        world: the problem.
        probe: the plan so far; its displacement, metrics and checks are replaced.
        cancel: a cancel token; cancelling raises in stage 2 or the check.
        report: ``report(stage, fraction)`` for ``"displacement"`` and ``"verify"``.
        overlap_stage_s: time spent making the motion [s], recorded in the metrics.
        extras: more entries for ``metrics.extras``.
    """
    model = robot_model(probe.model, probe.dt, probe.limits)
    states, controls = probe.states_array, probe.controls_array
    substeps = model.substeps_for(controls)
    dense = model.densify(states, controls, substeps)
    if report is not None:
        report("displacement", 0.0)
    stage2 = run_displacement_stage(
        world,
        dense,
        cancel=cancel,
        progress=None if report is None else lambda k, n: report("displacement", k / max(n, 1)),
        chord_slack=model.chord_deviation(controls, substeps),
    )
    metrics = dataclasses.replace(
        outcome_metrics(world, states, dense, stage2),
        overlap_stage_s=overlap_stage_s,
        displacement_stage_s=stage2.elapsed_s,
        extras={**_displacement_extras(stage2), **(extras or {})},
    )
    if report is not None:
        report("displacement", 1.0)
        report("verify", 0.0)
    checked = checked_plan(
        world,
        dataclasses.replace(probe, displacement=stage2, metrics=metrics, substeps=substeps),
        cancel=cancel,
    )
    if report is not None:
        report("verify", 1.0)
    return checked


def settings_record(settings: PlannerSettings) -> dict[str, float]:
    """The planner settings a plan records (Plan JSON v1 ``"settings"``)."""
    return {
        "horizon": settings.horizon,
        "dt": settings.dt,
        "M_x": settings.M_x,
        "M_i": settings.M_i,
        "M_u": settings.M_u,
        "M_g": settings.M_g,
    }


def checked_plan(world: World, plan: Plan, cancel: Cancel | None = None) -> Plan:
    """The plan with ``verified``, ``problems`` and ``metrics.verify_s`` filled in.

    Problems are stage 1 not reaching the goal, stage 2's unresolved obstacles, and
    whatever :func:`cdviz.verify.verify_plan` finds; cancelling ``cancel`` raises
    :class:`cdviz.errors.CancelledError` during the check.
    """
    t0 = time.perf_counter()
    problems: list[str] = []
    if not plan.overlap.reached_goal:
        problems.append(f"overlap stage ended with {plan.overlap.status}: {plan.overlap.message}")
    problems += [f"obstacle {oid!r} not displaced: {why}" for oid, why in plan.unresolved]
    problems += verify_plan(world, plan, cancel=cancel)
    metrics = dataclasses.replace(plan.metrics, verify_s=time.perf_counter() - t0)
    return dataclasses.replace(
        plan, verified=not problems, problems=tuple(problems), metrics=metrics
    )


def _run_stage1(
    world: World,
    settings: PlannerSettings,
    seed: Seed,
    options: OverlapOptions | None,
    report: Progress,
    cancel: Cancel | None,
    verbose: bool,
    cache: SolverCache | None,
) -> tuple[OverlapResult, float, dict[str, Any]]:
    """Stage 1 with its steering: (result, wall time with the seed search, seed extras)."""
    from cdviz.overlap import OverlapOptions, run_overlap_stage  # heavy: CasADi, on use

    report("overlap", 0.0)
    t0 = time.perf_counter()
    extras: dict[str, Any] = {}
    if seed == "off":
        options = OverlapOptions(mcr_route=False)
        extras = {"seed": seed}
    elif seed == "mcr-exact":
        options, extras = _exact_mcr_options(world, settings, cancel)
        extras["seed_s"] = time.perf_counter() - t0
    overlap = run_overlap_stage(
        world,
        settings,
        progress=lambda k, n: report("overlap", k / max(n, 1)),
        cancel=cancel,
        verbose=verbose,
        options=options,
        cache=cache,
    )
    overlap_s = time.perf_counter() - t0
    if overlap.status == "cancelled" or (cancel is not None and cancel.cancelled):
        raise CancelledError("solve cancelled during the overlap stage")
    report("overlap", 1.0)
    if verbose:
        print(f"overlap stage: {overlap.status} in {overlap_s:.2f} s ({overlap.message})")
    return overlap, overlap_s, extras


def _exact_mcr_options(
    world: World, settings: PlannerSettings, cancel: Cancel | None
) -> tuple[OverlapOptions | None, dict[str, Any]]:
    """Options that make stage 1 follow the exact grid MCR route, and what the search found."""
    from cdviz.grid import seed_route
    from cdviz.overlap import OverlapOptions

    stop = (lambda: bool(cancel.cancelled)) if cancel is not None else None
    route, ref = seed_route(world, cancel=stop)
    if cancel is not None and cancel.cancelled:
        raise CancelledError("solve cancelled during the seed search")
    extras: dict[str, Any] = {
        "seed": "mcr-exact",
        "seed_status": ref.status,
        "seed_cost": ref.cost if math.isfinite(ref.cost) else None,
        "seed_obstacles": list(ref.obstacle_ids),
    }
    if len(route) < 2:
        return None, extras
    release = ref.obstacle_ids if settings.objective == "mcr" else ()
    options = OverlapOptions(
        guide_route=tuple((float(r[0]), float(r[1]), float(r[2])) for r in route),
        route_release=tuple(release),
    )
    return options, extras


def _overlap_extras(overlap: OverlapResult) -> dict[str, Any]:
    """Stage-1 details kept in ``PlanMetrics.extras`` under their Plan JSON v1 names."""
    return {
        "overlap_status": overlap.status,
        "overlap_build_s": overlap.build_s,
        "overlap_solve_s": overlap.solve_s,
        "overlap_steps": len(overlap.controls),
        "overlap_iterations": overlap.iterations,
        "overlap_failures": overlap.failures,
        "touched_count": len(overlap.touched),
    }


def _displacement_extras(stage2: DisplacementResult) -> dict[str, Any]:
    """Stage-2 timings kept in ``PlanMetrics.extras`` under their Plan JSON v1 names."""
    per_ms = np.asarray(stage2.per_obstacle_ms, dtype=float)
    return {
        "displacement_ms_median": float(np.median(per_ms)) if len(per_ms) else 0.0,
        "displacement_ms_max": float(np.max(per_ms)) if len(per_ms) else 0.0,
    }


# --------------------------------------------------------------------------- metrics


def outcome_metrics(
    world: World, states: np.ndarray, dense: np.ndarray, stage2: DisplacementResult
) -> PlanMetrics:
    """The metrics every plan reports about its trajectory and its displacements.

    Args:
        world: the problem.
        states: the plan's states (T + 1, 3).
        dense: the dense poses the displacement stage cleared (N, 3).
        stage2: what the displacement stage did.
    """
    goal = np.asarray(world.robot.goal, dtype=float)
    goal_error = float(np.hypot(*(states[-1, :2] - goal[:2])))
    weights = {o.id: o.weight for o in world.obstacles}
    return PlanMetrics(
        reached_goal=bool(goal_error <= GOAL_TOLERANCE),
        goal_error=goal_error,
        goal_heading_error=abs(wrap_angle(float(states[-1, 2] - goal[2]))),
        displaced_count=len(stage2.displacements),
        displaced_weight=float(sum(weights.get(d.id, 1.0) for d in stage2.displacements)),
        total_displacement=float(sum(d.distance for d in stage2.displacements)),
        total_rotation=float(sum(d.rotation for d in stage2.displacements)),
        path_length=float(np.sum(np.hypot(*np.diff(dense[:, :2], axis=0).T))),
        overlapped_count=len(stage2.overlapped),
        unresolved_count=len(stage2.unresolved),
        removed_count=len(stage2.removed),
        removed_weight=float(sum(weights.get(oid, 1.0) for oid in stage2.removed)),
    )


__all__ = [
    "SEEDS",
    "SUBSTEPS",
    "Plan",
    "Seed",
    "load_plan",
    "outcome_metrics",
    "save_plan",
    "displace_and_check",
    "solve",
    "verify_plan",
]
