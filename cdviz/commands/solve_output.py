"""What ``cdviz solve`` prints: the plan's summary rows, stage 1's rows, and the live
progress and improvement lines on stderr.

:mod:`cdviz.result` is imported where it is used: it loads CasADi, which `cdviz
validate` and `cdviz info` (parsed by the same parser) should not wait for.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from cdviz.world import PlannerSettings, World

if TYPE_CHECKING:
    from cdviz.overlap import OverlapResult
    from cdviz.plan import Plan


def plan_rows(plan: Plan, world: World) -> list[tuple[str, str]]:
    """The (label, value) rows that ``cdviz solve`` prints for a plan of ``world``.

    Moved and removed obstacles get a row each (when there are any); a plan that
    removes obstacles also shows its MCD cost (:func:`cdviz.result.mcd_cost`), since
    its total displacement leaves the removals out.
    """
    from cdviz.result import mcd_cost, removed_weight

    m = plan.metrics
    moved = [d.id for d in plan.displaced if not d.removed]
    count = str(m.displaced_count)
    rows = [
        ("world", plan.world),
        ("objective", plan.objective),
        ("reached goal", f"{'yes' if m.reached_goal else 'no'} (error {m.goal_error:.3f} m)"),
        (
            "displaced obstacles",
            f"{count} ({len(plan.removed)} removed)" if plan.removed else count,
        ),
    ]
    if moved:
        rows.append(("moved", ", ".join(moved)))
    weight = removed_weight(world, plan)
    if plan.removed:
        rows.append(("removed", f"{', '.join(plan.removed)}, weight {weight:g}"))
    rows.append(("total displacement", f"{m.total_displacement:.3f} m"))
    if plan.removed:
        cost = mcd_cost(world, plan)
        detail = f"{m.total_displacement:.3f} m displacement + removed weight {weight:g}"
        rows.append(("MCD cost", f"{cost:.3f} ({detail})"))
    ref = m.extras
    if "reference_s" in ref:  # a grid reference: its search replaces the overlap stage
        stage_one = (
            "reference search",
            f"{ref['reference_s']:.3f} s ({ref.get('reference_status', 'done')}, "
            f"cost {ref.get('reference_cost')}, lower bound {ref.get('reference_lower_bound')})",
        )
    else:
        stage_one = ("overlap stage", f"{m.overlap_stage_s:.3f} s ({plan.overlap.status})")
    rows += [
        ("total rotation", f"{m.total_rotation:.3f} rad"),
        ("path length", f"{m.path_length:.3f} m"),
        stage_one,
        ("displacement stage", f"{m.displacement_stage_s:.3f} s"),
        ("verified", "yes" if plan.verified else "NO"),
    ]
    return rows


def overlap_rows(
    world: World, settings: PlannerSettings, result: OverlapResult
) -> list[tuple[str, str]]:
    """The rows ``cdviz solve --stage overlap`` prints for stage 1's result."""
    steps = np.asarray(result.step_ms) if result.step_ms else np.zeros(1)
    return [
        ("world", world.name),
        ("objective", settings.objective),
        ("status", f"{result.status}: {result.message}" if result.message else result.status),
        ("MPC steps", str(len(result.controls))),
        ("touched obstacles", f"{len(result.touched)} ({', '.join(result.touched)})"),
        ("summed overlap", f"{result.summed_overlap:.3f} m"),
        ("build", f"{result.build_s:.3f} s"),
        ("MPC loop", f"{result.solve_s:.3f} s"),
        (
            "per step",
            f"median {np.median(steps):.2f} ms, p95 {np.percentile(steps, 95):.2f} ms",
        ),
    ]


def progress_printer(enabled: bool) -> Callable[[str, float], None] | None:
    """A progress callback that redraws one stderr line per stage (only on a terminal)."""
    if not enabled:
        return None
    last: dict[str, int] = {}

    def report(stage: str, fraction: float) -> None:
        percent = int(100 * fraction)
        if last.get(stage) == percent:
            return
        last[stage] = percent
        print(f"\r{stage:<13} {percent:3d} %", end="" if percent < 100 else "\n", file=sys.stderr)

    return report


def improvement_figure(plan: Plan, world: World) -> str:
    """How good a plan is, in the terms its objective ranks by.

    MCR: the weighted count (removed weight included) and the displacement. MCD and
    shortest: the displacement; in a world with removable obstacles the MCD cost
    instead, so that a plan that lifts a crate away does not read as free.
    """
    from cdviz.result import mcd_cost, removed_weight

    m = plan.metrics
    if plan.objective == "mcr":
        removed = f" ({len(plan.removed)} removed)" if plan.removed else ""
        return f"weighted count {m.displaced_weight:g}{removed}, {m.total_displacement:.3f} m"
    if any(o.removable for o in world.obstacles):
        return (
            f"cost {mcd_cost(world, plan):.3f} = {m.total_displacement:.3f} m "
            f"+ removed weight {removed_weight(world, plan):g}"
        )
    return f"{m.total_displacement:.3f} m"


def improvement_printer(world: World) -> Callable[[Plan], None]:
    """An ``on_improved`` callback that prints each better verified plan on stderr."""
    last: list[Plan] = []

    def report(plan: Plan) -> None:
        figure = improvement_figure(plan, world)
        if last:
            line = f"improved: {improvement_figure(last[-1], world)} -> {figure}"
        else:
            line = f"improved: first verified plan, {figure}"
        candidate = plan.metrics.extras.get("candidate")
        print(line + (f" ({candidate})" if candidate else ""), file=sys.stderr, flush=True)
        last.append(plan)

    return report
