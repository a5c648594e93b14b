"""What the editor draws of a plan: arrays and per-state overlaps, from Plan JSON v1.

The app reads plans through ``plan.to_dict()`` (the Plan JSON v1 fields), so it
does not depend on the Plan class's attributes. Pure numpy and shapely; no viser.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely

from cdviz.geometry import footprint
from cdviz.world import Pose, World


@dataclass(frozen=True)
class Move:
    """One displaced obstacle."""

    id: str
    from_pose: Pose
    to_pose: Pose
    distance: float
    rotation: float


@dataclass(frozen=True)
class PlanView:
    """A plan as the editor shows it."""

    data: dict[str, Any]
    """The Plan JSON v1 document."""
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
    metrics: dict[str, Any] = field(default_factory=dict)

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


def plan_view(world: World, data: dict[str, Any]) -> PlanView:
    """Read a Plan JSON v1 document against the world it was solved for."""
    states = np.asarray(data.get("states", []), dtype=float).reshape(-1, 3)
    if len(states) == 0:
        states = np.asarray([world.robot.start], dtype=float)
    moves = tuple(
        Move(
            id=str(d["id"]),
            from_pose=tuple(float(v) for v in d["from"]),  # type: ignore[arg-type]
            to_pose=tuple(float(v) for v in d["to"]),  # type: ignore[arg-type]
            distance=float(d.get("distance", 0.0)),
            rotation=float(d.get("rotation", 0.0)),
        )
        for d in data.get("displaced", [])
    )
    return PlanView(
        data=data,
        states=states,
        dt=float(data.get("dt", world.planner.dt)),
        moves=moves,
        overlapped=overlaps_per_state(world, states),
        verified=bool(data.get("verified", False)),
        problems=tuple(str(p) for p in data.get("problems", [])),
        metrics=dict(data.get("metrics", {})),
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
        f"| reached goal | {'yes' if m.get('reached_goal') else 'no'} |",
        f"| displaced | {m.get('displaced_count', len(view.moves))} |",
        f"| total displacement | {float(m.get('total_displacement', 0.0)):.2f} m |",
        f"| total rotation | {float(m.get('total_rotation', 0.0)):.2f} rad |",
        f"| path length | {float(m.get('path_length', 0.0)):.2f} m |",
    ]
    for key, label in (
        ("overlap_stage_s", "overlap stage"),
        ("displacement_stage_s", "displacement stage"),
        ("verify_s", "verification"),
    ):
        if key in m:
            lines.append(f"| {label} | {float(m[key]):.2f} s |")
    for label, seconds in (stage_times or {}).items():
        lines.append(f"| {label} | {seconds:.2f} s |")
    overlap = view.data.get("overlap", {})
    status = overlap.get("status", "")
    if status and status != "reached_goal":
        lines.append(f"| overlap stage status | {status}: {overlap.get('message', '')} |")
    if view.verified:
        head = "**Verified plan**"
    else:
        problems = "\n".join(f"- {p}" for p in view.problems) or "- (no reason given)"
        head = f"**Unverified plan**; problems:\n\n{problems}"
    return head + "\n\n" + "\n".join(lines)


__all__ = ["Move", "PlanView", "overlaps_per_state", "plan_view", "results_markdown"]
