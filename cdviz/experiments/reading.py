"""The one place that reads a solved plan's numbers (through Plan JSON v1 data).

Everything the experiments take from a plan goes through :func:`read_plan`, so a
switch to the typed :class:`cdviz.plan.Plan` attributes changes only this module.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

METRICS = (
    "reached_goal",
    "goal_error",
    "displaced_count",
    "total_displacement",
    "total_rotation",
    "path_length",
    "overlap_stage_s",
    "displacement_stage_s",
    "overlap_steps",
    "overlap_iterations",
    "overlap_status",
    "touched_count",
    "overlapped_count",
)
"""Numbers copied from each row's result, and the metrics they come from."""


@dataclass(frozen=True)
class PlanReading:
    """What the experiments need from one plan."""

    data: dict[str, Any]
    """The plan's JSON v1 data (written to ``plans/<key>.json``)."""
    metrics: Mapping[str, Any]
    """Every metric the plan carries, by name."""
    moved_to: Mapping[str, Sequence[float]]
    """Displaced obstacle id -> its new pose, in the order they were placed."""
    states: Sequence[Sequence[float]]
    """The robot's MPC states (x [m], y [m], theta [rad], ...)."""
    verified: bool
    """Whether the plan passed the exact geometric verification."""
    problems: tuple[str, ...]
    """What verification found wrong."""


def read_plan(plan: Any) -> PlanReading:
    """The numbers of a Plan (anything with ``to_dict()``) or of a Plan JSON v1 dict."""
    data = plan.to_dict() if hasattr(plan, "to_dict") else dict(plan)
    return PlanReading(
        data=data,
        metrics=data.get("metrics", {}),
        moved_to={str(d["id"]): d["to"] for d in data.get("displaced", [])},
        states=data.get("states", []),
        verified=bool(data.get("verified", False)),
        problems=tuple(str(p) for p in data.get("problems", [])),
    )
