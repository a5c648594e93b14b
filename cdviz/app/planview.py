"""What the editor draws of a plan: arrays and per-state overlaps, read from a typed Plan.

:func:`plan_view` is the one place the app reads a :class:`cdviz.result.Plan`;
the rest of the app uses the :class:`PlanView`. Pure numpy and shapely; no viser.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from cdviz.displace import Displacement
from cdviz.geometry import footprint
from cdviz.result import OverlapSummary, Plan, PlanMetrics
from cdviz.world import World

Move = Displacement
"""One displaced obstacle (id, from_pose, to_pose, distance, rotation, removed)."""


@dataclass(frozen=True)
class PlanView:
    """A plan as the editor shows it."""

    states: np.ndarray
    """Robot poses (T + 1, 3)."""
    dt: float
    """Step between states [s]."""
    moves: tuple[Move, ...]
    """Displaced obstacles."""
    overlapped: tuple[frozenset[str], ...]
    """Per state: ids of movable obstacles (at their original poses) the robot overlaps."""
    verified: bool
    problems: tuple[str, ...]
    metrics: PlanMetrics
    overlap: OverlapSummary

    @property
    def removed(self) -> tuple[str, ...]:
        """Ids of the obstacles the plan lifts away (``motion="remove"``)."""
        return tuple(m.id for m in self.moves if m.removed)

    @property
    def touched(self) -> frozenset[str]:
        return frozenset().union(*self.overlapped) if self.overlapped else frozenset()

    @property
    def steps(self) -> int:
        return len(self.states) - 1

    def pose_at(self, s: float) -> np.ndarray:
        """The robot pose at fractional state index s in [0, T] (theta along the short way)."""
        s = min(max(s, 0.0), float(self.steps))
        k = min(int(math.floor(s)), max(self.steps - 1, 0))
        a = self.states[k]
        b = self.states[min(k + 1, self.steps)]
        f = s - k
        dtheta = (b[2] - a[2] + math.pi) % (2 * math.pi) - math.pi
        return np.array([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * dtheta])


def plan_view(world: World, plan: Plan) -> PlanView:
    """Read a plan against the world it was solved for."""
    states = np.asarray(plan.states, dtype=float).reshape(-1, 3)
    if len(states) == 0:
        states = np.asarray([world.robot.start], dtype=float)
    return PlanView(
        states=states,
        dt=float(plan.dt),
        moves=tuple(plan.displacement.displacements),
        overlapped=overlaps_per_state(world, states),
        verified=bool(plan.verified),
        problems=tuple(str(p) for p in plan.problems),
        metrics=plan.metrics,
        overlap=plan.overlap,
    )


def overlaps_per_state(world: World, states: np.ndarray) -> tuple[frozenset[str], ...]:
    """For each robot pose (N, 3), the movable obstacles whose footprint it overlaps."""
    movable = world.movable
    if not movable or len(states) == 0:
        return tuple(frozenset() for _ in range(len(states)))
    tree = shapely.STRtree([footprint(o.shape, o.pose) for o in movable])
    robots = [footprint(world.robot.shape, p) for p in states]
    robot_idx, obstacle_idx = tree.query(robots, predicate="intersects")
    hits: list[set[str]] = [set() for _ in range(len(states))]
    for r, o in zip(robot_idx, obstacle_idx, strict=True):
        hits[int(r)].add(movable[int(o)].id)
    return tuple(frozenset(h) for h in hits)


def results_markdown(view: PlanView, stage_times: dict[str, float] | None = None) -> str:
    """The results panel's text for a plan."""
    m = view.metrics
    lines = [
        "| | |",
        "| --- | --- |",
        f"| reached goal | {'yes' if m.reached_goal else 'no'} |",
        f"| displaced | {m.displaced_count} |",
        f"| removed | {removed_cell(m)} |",
        f"| total displacement | {m.total_displacement:.2f} m |",
        f"| total rotation | {m.total_rotation:.2f} rad |",
        f"| path length | {m.path_length:.2f} m |",
        f"| overlap stage | {m.overlap_stage_s:.2f} s |",
        f"| displacement stage | {m.displacement_stage_s:.2f} s |",
        f"| verification | {m.verify_s:.2f} s |",
    ]
    for label, seconds in (stage_times or {}).items():
        lines.append(f"| {label} | {seconds:.2f} s |")
    status = view.overlap.status
    if status and status != "reached_goal":
        lines.append(f"| overlap stage status | {status}: {view.overlap.message} |")
    if view.verified:
        head = "**Verified plan**"
    else:
        problems = "\n".join(f"- {p}" for p in view.problems) or "- (no reason given)"
        head = f"**Unverified plan**; problems:\n\n{problems}"
    return head + "\n\n" + "\n".join(lines)


def removed_cell(m: PlanMetrics) -> str:
    """How many obstacles a plan removes (counted in "displaced" too), with their weight."""
    if m.removed_count == 0:
        return "0"
    return f"{m.removed_count} (weight {m.removed_weight:g})"


def mcd_figure(m: PlanMetrics) -> str:
    """A plan's MCD cost as the editor says it: total displacement [m], plus the removed
    obstacles' weight when it removes any (:func:`cdviz.result.mcd_cost`'s sum)."""
    if m.removed_count == 0:
        return f"{m.total_displacement:.2f} m"
    return (
        f"{m.total_displacement + m.removed_weight:.2f} "
        f"({m.total_displacement:.2f} m + removed weight {m.removed_weight:g})"
    )


def improvement_notice(objective: str, before: PlanMetrics | None, after: PlanMetrics) -> str:
    """ "improved: 0.96 m -> 0.10 m" (MCD: total displacement, plus removed weight; MCR:
    weighted count), "improved: 0.96 m, path 9.10 m -> 8.70 m" when only the path got
    shorter (the planner's tie-break), or "first plan: 0.96 m" when nothing was shown."""

    def figure(metrics: PlanMetrics) -> str:
        if objective == "mcr":
            return f"weighted count {metrics.displaced_weight:g}"
        return mcd_figure(metrics)

    if before is None:
        return f"first plan: {figure(after)}"
    if figure(before) == figure(after):  # a tie broken by the path: say what got better
        if f"{before.path_length:.2f}" == f"{after.path_length:.2f}":
            return f"improved slightly: {figure(after)}, path {after.path_length:.2f} m"
        return (
            f"improved: {figure(after)}, path {before.path_length:.2f} m -> "
            f"{after.path_length:.2f} m"
        )
    return f"improved: {figure(before)} -> {figure(after)}"


def worth_a_notice(objective: str, before: PlanMetrics, after: PlanMetrics) -> bool:
    """Whether an improvement changes what the objective counts, as the editor prints it
    (a pop-up for a path a millimetre shorter would only distract)."""
    notice = improvement_notice(objective, before, after)
    return notice.startswith("improved: ") and ", path " not in notice


__all__ = [
    "Move",
    "PlanView",
    "improvement_notice",
    "worth_a_notice",
    "overlaps_per_state",
    "mcd_figure",
    "plan_view",
    "removed_cell",
    "results_markdown",
]
