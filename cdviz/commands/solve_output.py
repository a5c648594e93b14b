"""What ``cdviz solve`` prints: the plan's summary rows, stage 1's rows, and the live
progress and improvement lines on stderr."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from cdviz.world import PlannerSettings, World

if TYPE_CHECKING:
    from cdviz.overlap import OverlapResult
    from cdviz.plan import Plan


def plan_rows(plan: Plan) -> list[tuple[str, str]]:
    """The (label, value) rows that ``cdviz solve`` prints for a plan."""
    m = plan.metrics
    rows = [
        ("world", plan.world),
        ("objective", plan.objective),
        ("reached goal", f"{'yes' if m.reached_goal else 'no'} (error {m.goal_error:.3f} m)"),
        ("displaced obstacles", str(m.displaced_count)),
        ("total displacement", f"{m.total_displacement:.3f} m"),
        ("total rotation", f"{m.total_rotation:.3f} rad"),
        ("path length", f"{m.path_length:.3f} m"),
        ("overlap stage", f"{m.overlap_stage_s:.3f} s ({plan.overlap.status})"),
        ("displacement stage", f"{m.displacement_stage_s:.3f} s"),
        ("verified", "yes" if plan.verified else "NO"),
    ]
    ref = m.extras
    if "reference_s" in ref:  # a grid reference: its search replaces the overlap stage
        rows[7] = (
            "reference search",
            f"{ref['reference_s']:.3f} s ({ref.get('reference_status', 'done')}, "
            f"cost {ref.get('reference_cost')}, lower bound {ref.get('reference_lower_bound')})",
        )
    if plan.displaced:
        rows.insert(4, ("moved", ", ".join(d.id for d in plan.displaced)))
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


def improvement_printer() -> Callable[[Plan], None]:
    """An ``on_improved`` callback that prints each better verified plan on stderr."""
    last: list[Plan] = []

    def report(plan: Plan) -> None:
        m = plan.metrics
        figure = (
            f"weighted count {m.displaced_weight:g}, {m.total_displacement:.3f} m"
            if plan.objective == "mcr"
            else f"{m.total_displacement:.3f} m"
        )
        if last:
            b = last[-1].metrics
            was = (
                f"weighted count {b.displaced_weight:g}, {b.total_displacement:.3f} m"
                if plan.objective == "mcr"
                else f"{b.total_displacement:.3f} m"
            )
            line = f"improved: {was} -> {figure}"
        else:
            line = f"improved: first verified plan, {figure}"
        candidate = m.extras.get("candidate")
        print(line + (f" ({candidate})" if candidate else ""), file=sys.stderr, flush=True)
        last.append(plan)

    return report
