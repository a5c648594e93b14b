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
from cdviz.grid import (
    CostKind,
    Method,
    ReferenceResult,
    check_followable,
    path_motion,
    reference_grid,
    solve_mcd,
    solve_mcr,
)
from cdviz.plan import displace_and_check, solve
from cdviz.result import OverlapSummary, Plan, PlanMetrics, mcd_cost
from cdviz.world import Objective, World

REFERENCE_KINDS: dict[str, tuple[Objective, Method]] = {
    "mcr-exact": ("mcr", "exact"),
    "mcr-greedy": ("mcr", "greedy"),
    "mcd-reference": ("mcd", "exact"),
    "mcd-greedy": ("mcd", "greedy"),
}
"""Reference objective name -> (objective, search method)."""
REFERENCE_TIME_LIMIT = 8.0
"""Default budget of a reference search from its start, grid build included [s]: with the
default grid (:func:`cdviz.grid.reference_grid`) every shipped world's reference ends
within 10 s on 2 cores, proven optimal or with a lower bound."""

# --------------------------------------------------------------------------- plans


def reference_plan(
    world: World,
    objective: str = "mcr-exact",
    resolution: float | None = None,
    *,
    headings: int | None = None,
    time_limit: float = REFERENCE_TIME_LIMIT,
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
        resolution: grid spacing [m]; default :func:`cdviz.grid.reference_grid` (the
            finest grid within the reference's size budget; the plan's settings say which).
        headings: headings per grid point (default with the resolution; for a given
            resolution 1 for circular robots, else 16).
        time_limit: budget of the search, grid build included [s]; when it runs out the
            best path found so far is used and its status says ``time_limit`` (with a
            lower bound on the grid cost).
        cost: MCR cost, ``weight`` or ``count``.
        cancel: a ``CancelToken`` (anything with ``cancelled``).
        result: a reference already computed for this world (skips the search).
    """
    if objective not in REFERENCE_KINDS:
        raise CdvizError(
            f"unknown reference objective {objective!r}; allowed: {', '.join(REFERENCE_KINDS)}"
        )
    check_followable(world)  # before the search: its path must become a plan
    if result is None:
        if resolution is None:
            resolution, auto_headings = reference_grid(world)
            headings = auto_headings if headings is None else headings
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


def _objective_value(world: World, plan: Plan, objective: str) -> float:
    """What the objective counts: MCR the summed weight of the obstacles displaced or
    removed, MCD :func:`cdviz.result.mcd_cost` (displacement [m] + removed weight)."""
    if objective == "mcr":
        weights = {o.id: o.weight for o in world.obstacles}
        return float(sum(weights.get(d.id, 1.0) for d in plan.displaced))
    return mcd_cost(world, plan)


def _plan_summary(world: World, plan: Plan, reference: bool, objective: str) -> dict[str, Any]:
    """A plan's figures; ``value`` (what the gap compares) is None unless it is verified:
    a plan that failed is no solution, whatever it displaced."""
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
        "value": _objective_value(world, plan, objective) if plan.verified else None,
        "displaced": [d.id for d in plan.displaced],
        "count": len(plan.displaced),
        "weight": float(sum(weights.get(d.id, 1.0) for d in plan.displaced)),
        "total_displacement": float(sum(d.distance for d in plan.displaced if not d.removed)),
        "removed": list(plan.removed),
        "mcd_cost": mcd_cost(world, plan),
        "search_s": search,
        "time_s": total,
    }


def _grid_figures(plan: Plan) -> dict[str, Any]:
    """The reference search's own figures: its cost on the grid and a lower bound on that.

    Both are about the grid problem (grid paths, a conservative footprint, MCD pushes to
    candidate poses snapped to the grid), not about what stage 2 then displaces: the
    displacement stage may well need less than the grid's candidate cost.
    """
    rm = plan.metrics.extras
    cost, lower = rm.get("reference_cost"), rm.get("reference_lower_bound")
    if cost is not None and lower is not None and lower > cost + 1e-9:
        raise CdvizError(f"internal: grid lower bound {lower:g} above its own cost {cost:g}")
    return {
        "grid_cost": cost,
        "grid_lower_bound": lower,
        "cost_kind": rm.get("reference_cost_kind"),
        "optimal": rm.get("reference_optimal"),
        "status": rm.get("reference_status"),
        "resolution": plan.settings.get("resolution"),
        "headings": int(plan.settings.get("headings", 1)),
    }


def _failure(error: Exception) -> dict[str, Any]:
    return {"error": f"{type(error).__name__}: {error}", "verified": False, "value": None}


def gap_report(
    world: World,
    *,
    resolution: float | None = None,
    headings: int | None = None,
    time_limit: float = REFERENCE_TIME_LIMIT,
    two_stage: Mapping[str, Plan] | None = None,
    reference: Mapping[str, Plan] | None = None,
) -> dict[str, Any]:
    """The two-stage planner against the grid references, per objective.

    For ``mcr`` the numbers compared are the summed weights of the obstacles displaced
    or removed (their count when every weight is 1): the two-stage plan's against the
    exact MCR's. For ``mcd`` they are :func:`cdviz.result.mcd_cost` after stage 2 of
    each plan, total displacement [m] plus removed weight (the reference route is
    displaced by the same stage). Only
    verified plans are compared: ``gap`` is (ours - ref) / ref when both are
    verified, else None with ``excluded`` saying which failed. A negative gap means
    the local plan beat the grid reference (which is resolution-optimal, not a bound
    on the continuous optimum). The reference's ``grid_cost`` and
    ``grid_lower_bound`` are the search's own objective on its grid and a proven
    lower bound on *that*; they bound neither plan's displacement.

    A plan that cannot be made (e.g. a non-circular unicycle robot cannot follow the
    grid reference's sideways moves) gives that side ``error`` and no gap; the rest of
    the report stands.

    Args:
        world: the problem.
        resolution: grid spacing of the references [m]; default :func:`cdviz.grid.reference_grid`.
        headings: headings of the references (default with the resolution, else 1 for
            circles, 16 otherwise).
        time_limit: budget of each reference search, grid build included [s].
        two_stage: plans already solved by :func:`cdviz.plan.solve`, keyed ``mcr`` /
            ``mcd``; missing ones are solved here.
        reference: reference plans already made by :func:`reference_plan`, keyed
            ``mcr`` / ``mcd``; missing ones are made here.

    Returns:
        ``{"world", "mcr": {...}, "mcd": {...}, "reference_route": [[x, y, theta], ...]}``;
        each objective holds ``ours``, ``reference`` (plus the grid figures), ``compared``,
        ``gap`` and ``excluded``. ``reference_route`` is the exact MCR path (empty when
        there is none), for seeding.
    """
    two_stage = dict(two_stage or {})
    reference = dict(reference or {})
    out: dict[str, Any] = {"world": world.name}
    route: list[list[float]] = []
    pairs: tuple[tuple[Objective, str], ...] = (("mcr", "mcr-exact"), ("mcd", "mcd-reference"))
    for objective, ref_name in pairs:
        a: dict[str, Any]
        b: dict[str, Any]
        try:
            ours = two_stage.get(objective)
            if ours is None:
                ours = solve(world, dataclasses.replace(world.planner, objective=objective))
            a = _plan_summary(world, ours, False, objective)
        except CdvizError as error:
            a = _failure(error)
        try:
            ref = reference.get(objective)
            if ref is None:
                ref = reference_plan(
                    world, ref_name, resolution, headings=headings, time_limit=time_limit
                )
            b = {**_plan_summary(world, ref, True, objective), **_grid_figures(ref)}
            if objective == "mcr" and ref.verified:
                route = [list(s) for s in ref.states]
        except CdvizError as error:
            b = _failure(error)
        excluded = [
            f"{side} {'failed: ' + part['error'] if 'error' in part else 'not verified'}"
            for side, part in (("ours", a), ("reference", b))
            if part["value"] is None
        ]
        out[objective] = {
            "ours": a,
            "reference": b,
            "compared": "weight" if objective == "mcr" else "mcd_cost",
            "gap": _gap(a["value"], b["value"]),
            "excluded": excluded,
        }
    out["reference_route"] = route
    return out


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.{digits}g}"
    return str(v)


def _shown(part: Mapping[str, Any]) -> str:
    """A plan's compared value, or why there is none."""
    if "error" in part:
        return "error"
    if part["value"] is None:
        return "unverified"
    return _fmt(part["value"])


def _clean(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "/")


GAP_TABLE_NOTE = (
    "ours / ref: the objective of each verified plan after stage 2 (MCR: weight displaced "
    "or removed; MCD: total displacement [m] + removed weight); unverified plans are not "
    "compared. grid "
    "cost (bound): the reference search's own objective on its grid (conservative "
    "footprint; MCD pushes to candidate poses snapped to the grid) and a proven lower "
    "bound on that grid cost, not on any plan's displacement."
)


def gap_table(reports: Sequence[Mapping[str, Any]]) -> str:
    """Markdown table of :func:`gap_report` results, one row per world and objective.

    A side that failed shows ``error`` and the row says why; an unverified plan shows
    ``unverified`` and no gap. A note under the table says what the columns bound.
    """
    lines = [
        "| world | objective | ours | ref | gap | ref status (grid) | grid cost (bound) | "
        "grid [m] x headings | ours [s] | ref [s] | verified (ours / ref) | note |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for report in reports:
        if "error" in report:
            lines.append(
                f"| {report['world']} | - | error | error | - | - | - | - | - | - | - | "
                f"{_clean(report['error'])} |"
            )
            continue
        for objective in ("mcr", "mcd"):
            part = report.get(objective)
            if not part:
                continue
            ours, ref = part["ours"], part["reference"]
            gap = part["gap"]
            grid = "-"
            if ref.get("grid_cost") is not None:
                grid = f"{_fmt(ref['grid_cost'])} ({_fmt(ref.get('grid_lower_bound'))})"
            spacing = "-"
            if ref.get("resolution") is not None:
                spacing = f"{_fmt(ref['resolution'])} x {ref.get('headings', 1)}"
            note = "; ".join(_clean(e) for e in part.get("excluded", ()))
            lines.append(
                f"| {report['world']} | {objective} ({part['compared']}) | {_shown(ours)} | "
                f"{_shown(ref)} | {'-' if gap is None else f'{100 * gap:+.0f} %'} | "
                f"{ref.get('status', '-')} | {grid} | {spacing} | "
                f"{_fmt(ours.get('time_s'), 2)} | {_fmt(ref.get('time_s'), 2)} | "
                f"{ours['verified']} / {ref['verified']} | {note} |"
            )
    return "\n".join(lines) + "\n\n" + GAP_TABLE_NOTE


__all__ = [
    "GAP_TABLE_NOTE",
    "REFERENCE_KINDS",
    "REFERENCE_TIME_LIMIT",
    "gap_report",
    "gap_table",
    "reference_plan",
]
