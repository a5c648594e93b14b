"""Grid references as plans, and how far the two-stage planner is from them.

Above :mod:`cdviz.plan`: :func:`reference_plan` turns a :mod:`cdviz.grid` search
into a verified :class:`~cdviz.plan.Plan` (same format and check as
:func:`cdviz.plan.solve`); :func:`gap_report` and :func:`gap_table` compare the
two-stage planner's plans against those (``cdviz gap``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from cdviz.cancel import Cancel
from cdviz.errors import CancelledError, CdvizError
from cdviz.grid import CostKind, Method, ReferenceResult, path_motion, solve_mcd, solve_mcr
from cdviz.plan import displace_and_check, solve
from cdviz.result import OverlapSummary, Plan, PlanMetrics
from cdviz.world import Objective, World

REFERENCE_KINDS: dict[str, tuple[Objective, Method]] = {
    "mcr-exact": ("mcr", "exact"),
    "mcr-greedy": ("mcr", "greedy"),
    "mcd-reference": ("mcd", "exact"),
    "mcd-greedy": ("mcd", "greedy"),
}
"""Reference objective name -> (objective, search method)."""

# --------------------------------------------------------------------------- plans


def reference_plan(
    world: World,
    objective: str = "mcr-exact",
    resolution: float = 0.1,
    *,
    headings: int | None = None,
    time_limit: float = 60.0,
    cost: CostKind = "weight",
    cancel: Cancel | None = None,
    result: ReferenceResult | None = None,
) -> Plan:
    """A verified Plan from a grid reference (same format and check as :func:`cdviz.plan.solve`).

    ``mcr-exact`` removes the fewest (lightest) obstacles on the grid; ``mcd-reference``
    runs :func:`cdviz.grid.solve_mcd`; ``mcr-greedy`` / ``mcd-greedy`` use the greedy
    searches. The reference path becomes states and controls of the robot's model
    (:func:`cdviz.grid.path_motion`); the obstacles those poses overlap are then
    displaced by :func:`cdviz.displace.run_displacement_stage` (the least displacement
    that clears the path, as in the two-stage planner) and the plan is checked by
    :func:`cdviz.plan.verify_plan`.

    Args:
        world: the problem.
        objective: ``mcr-exact``, ``mcd-reference``, ``mcr-greedy`` or ``mcd-greedy``.
        resolution: grid spacing [m].
        headings: headings per grid point (default 1 for circular robots, else 16).
        time_limit: search budget [s].
        cost: MCR cost, ``weight`` or ``count``.
        cancel: a ``CancelToken`` (anything with ``cancelled``).
        result: a reference already computed for this world (skips the search).
    """
    if objective not in REFERENCE_KINDS:
        raise CdvizError(
            f"unknown reference objective {objective!r}; allowed: {', '.join(REFERENCE_KINDS)}"
        )
    if result is None:
        result = _search(world, objective, resolution, headings, time_limit, cost, cancel)
    if cancel is not None and cancel.cancelled:
        raise CancelledError("reference cancelled")
    common: dict[str, Any] = dict(
        world=world.name,
        objective=objective,
        settings={"resolution": result.resolution, "headings": float(result.headings)},
        dt=world.planner.dt,
        model=world.robot.model,
        limits=dict(world.robot.limits),
    )
    summary = OverlapSummary(
        message=result.message,
        obstacle_ids=tuple(o.id for o in world.movable),
        touched=result.obstacle_ids,
    )
    extras = _reference_extras(result)
    if not result.feasible:
        sx, sy, st = (float(v) for v in world.robot.start)
        return Plan(
            states=((sx, sy, st),),
            controls=(),
            metrics=PlanMetrics(extras=extras),
            verified=False,
            problems=(f"reference found no path: {result.message}",),
            overlap=dataclasses.replace(summary, status="stalled"),
            **common,
        )
    states, controls = path_motion(world, result.path, world.planner.dt)
    probe = Plan(
        states=tuple(map(tuple, states)),
        controls=tuple(map(tuple, controls)),
        overlap=summary,
        **common,
    )
    return displace_and_check(
        world, probe, cancel=cancel, extras={**extras, "overlap_steps": len(probe.controls)}
    )


def _search(
    world: World,
    objective: str,
    resolution: float,
    headings: int | None,
    time_limit: float,
    cost: CostKind,
    cancel: Cancel | None,
) -> ReferenceResult:
    """Run the grid search a reference objective names."""
    kind, method = REFERENCE_KINDS[objective]
    stop = (lambda: bool(cancel.cancelled)) if cancel is not None else None
    if kind == "mcr":
        return solve_mcr(
            world,
            resolution,
            headings=headings,
            method=method,
            cost=cost,
            time_limit=time_limit,
            cancel=stop,
        )
    return solve_mcd(
        world, resolution, headings=headings, method=method, time_limit=time_limit, cancel=stop
    )


def _reference_extras(result: ReferenceResult) -> dict[str, Any]:
    """The search's figures as plan metrics extras (``reference_*``)."""
    return {
        "reference_status": result.status,
        "reference_cost": result.cost if math.isfinite(result.cost) else None,
        "reference_cost_kind": result.cost_kind,
        "reference_lower_bound": result.lower_bound if math.isfinite(result.lower_bound) else None,
        "reference_optimal": result.optimal,
        "reference_obstacles": list(result.obstacle_ids),
        "reference_s": result.elapsed_s,
        "reference_build_s": result.build_s,
        "reference_nodes_expanded": result.nodes_expanded,
        "reference_regions": result.regions,
    }


# --------------------------------------------------------------------------- gap report


def _gap(ours: float | None, ref: float | None) -> float | None:
    """(ours - ref) / ref; None when either is missing; 0/0 is 0, x/0 is inf."""
    if ours is None or ref is None or not math.isfinite(ours) or not math.isfinite(ref):
        return None
    if ref == 0:
        return 0.0 if ours == 0 else math.inf
    return (ours - ref) / ref


def _plan_summary(world: World, plan: Plan, reference: bool) -> dict[str, Any]:
    m = plan.metrics
    weights = {o.id: o.weight for o in world.obstacles}
    if reference:
        search = float(m.extras.get("reference_s", 0.0))
    else:
        search = m.overlap_stage_s
    total = search + m.displacement_stage_s + m.verify_s
    return {
        "objective": plan.objective,
        "verified": plan.verified,
        "problems": list(plan.problems),
        "displaced": [d.id for d in plan.displaced],
        "count": len(plan.displaced),
        "weight": float(sum(weights.get(d.id, 1.0) for d in plan.displaced)),
        "total_displacement": float(sum(d.distance for d in plan.displaced)),
        "search_s": search,
        "time_s": total,
    }


def gap_report(
    world: World,
    *,
    resolution: float = 0.1,
    headings: int | None = None,
    time_limit: float = 60.0,
    two_stage: Mapping[str, Plan] | None = None,
    reference: Mapping[str, Plan] | None = None,
) -> dict[str, Any]:
    """The two-stage planner against the grid references, per objective.

    For ``mcr`` the numbers compared are the displaced obstacles' summed weights
    (their count when every weight is 1): the two-stage plan's against the exact
    MCR's. For ``mcd`` they are the summed displacement distances [m] after stage
    2 of each plan (the reference route is displaced by the same stage). ``gap``
    is (ours - ref) / ref; a negative MCD gap means the local plan beat the grid
    reference (which is resolution-optimal, not a bound on the continuous optimum;
    ``reference.lower_bound`` bounds only the grid problem).

    Args:
        world: the problem.
        resolution: grid spacing of the references [m].
        headings: headings of the references (default 1 for circles, else 16).
        time_limit: search budget of each reference [s].
        two_stage: plans already solved by :func:`cdviz.plan.solve`, keyed ``mcr`` /
            ``mcd``; missing ones are solved here.
        reference: reference plans already made by :func:`reference_plan`, keyed
            ``mcr`` / ``mcd``; missing ones are made here.

    Returns:
        ``{"world", "resolution", "headings", "mcr": {...}, "mcd": {...},
        "reference_route": [[x, y, theta], ...]}``; each objective holds ``ours``,
        ``reference`` (plus ``cost``, ``lower_bound``, ``optimal`` of the search)
        and ``gap``. ``reference_route`` is the exact MCR path, for seeding.
    """
    two_stage = dict(two_stage or {})
    reference = dict(reference or {})
    out: dict[str, Any] = {"world": world.name, "resolution": resolution}
    route: list[list[float]] = []
    pairs: tuple[tuple[Objective, str], ...] = (("mcr", "mcr-exact"), ("mcd", "mcd-reference"))
    for objective, ref_name in pairs:
        ours = two_stage.get(objective)
        if ours is None:
            ours = solve(world, dataclasses.replace(world.planner, objective=objective))
        ref = reference.get(objective)
        if ref is None:
            ref = reference_plan(
                world, ref_name, resolution, headings=headings, time_limit=time_limit
            )
        a, b = _plan_summary(world, ours, False), _plan_summary(world, ref, True)
        rm = ref.metrics.extras
        b.update(
            {
                "cost": rm.get("reference_cost"),
                "cost_kind": rm.get("reference_cost_kind"),
                "lower_bound": rm.get("reference_lower_bound"),
                "optimal": rm.get("reference_optimal"),
                "status": rm.get("reference_status"),
            }
        )
        key = "weight" if objective == "mcr" else "total_displacement"
        out[objective] = {
            "ours": a,
            "reference": b,
            "compared": key,
            "gap": _gap(a[key], b[key]),
        }
        out["headings"] = int(ref.settings.get("headings", 1))
        if objective == "mcr":
            route = [list(s) for s in ref.states]
    out["reference_route"] = route
    return out


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.{digits}g}"
    return str(v)


def gap_table(reports: Sequence[Mapping[str, Any]]) -> str:
    """Markdown table of :func:`gap_report` results, one row per world and objective."""
    lines = [
        "| world | objective | ours | ref | gap | ref status | ref lower bound | "
        "ours [s] | ref [s] | verified (ours / ref) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for report in reports:
        for objective in ("mcr", "mcd"):
            part = report.get(objective)
            if not part:
                continue
            key = part["compared"]
            ours, ref = part["ours"], part["reference"]
            gap = part["gap"]
            lines.append(
                f"| {report['world']} | {objective} ({key}) | {_fmt(ours[key])} | "
                f"{_fmt(ref[key])} | {'-' if gap is None else f'{100 * gap:+.0f} %'} | "
                f"{ref.get('status')} | {_fmt(ref.get('lower_bound'))} | "
                f"{ours['time_s']:.2f} | {ref['time_s']:.2f} | "
                f"{ours['verified']} / {ref['verified']} |"
            )
    return "\n".join(lines)


__all__ = ["REFERENCE_KINDS", "gap_report", "gap_table", "reference_plan"]
