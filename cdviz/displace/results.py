"""What stage 2 returns: how each obstacle moved, and what could not be cleared."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from cdviz.geometry import wrap_angle
from cdviz.world import Obstacle, Pose


@dataclass(frozen=True)
class Displacement:
    """How one obstacle moved."""

    id: str
    """Obstacle id."""
    from_pose: Pose
    """Pose before (x [m], y [m], theta [rad]); JSON key ``from``."""
    to_pose: Pose
    """Pose after; JSON key ``to``."""
    distance: float
    """|to.xy - from.xy| [m]."""
    rotation: float
    """|wrapped to.theta - from.theta| [rad]."""
    removed: bool = False
    """Lifted away entirely (``motion="remove"``): gone from the world, not moved; then
    ``to_pose == from_pose`` and distance and rotation are 0. JSON ``"removed": true``,
    written only when true."""

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "id": self.id,
            "from": list(self.from_pose),
            "to": list(self.to_pose),
            "distance": self.distance,
            "rotation": self.rotation,
        }
        if self.removed:  # older readers never see the key on a plain move
            out["removed"] = True
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Displacement:
        f, t = data["from"], data["to"]
        removed = data.get("removed", False)
        if not isinstance(removed, bool):  # "false" would read as true through bool()
            raise ValueError(f"removed: expected true or false, got {removed!r}")
        return cls(
            id=str(data["id"]),
            from_pose=(float(f[0]), float(f[1]), float(f[2])),
            to_pose=(float(t[0]), float(t[1]), float(t[2])),
            distance=float(data["distance"]),
            rotation=float(data["rotation"]),
            removed=removed,
        )


def removal_of(obstacle: Obstacle) -> Displacement:
    """The removal of ``obstacle``: it stays where it was and is gone (no distance)."""
    return Displacement(
        id=obstacle.id,
        from_pose=obstacle.pose,
        to_pose=obstacle.pose,
        distance=0.0,
        rotation=0.0,
        removed=True,
    )


def displacement_of(obstacle: Obstacle, pose: Pose) -> Displacement:
    """The move of ``obstacle`` from its original pose to ``pose``."""
    a = obstacle.pose
    return Displacement(
        id=obstacle.id,
        from_pose=a,
        to_pose=pose,
        distance=math.hypot(pose[0] - a[0], pose[1] - a[1]),
        rotation=abs(wrap_angle(pose[2] - a[2])),
    )


BOUND_REASON = "not tried: the plan already costs more than the bound it was given"
"""Why an obstacle is unresolved when the stage stopped at its ``cost_bound``."""


@dataclass(frozen=True)
class DisplacementResult:
    """What stage 2 did."""

    displacements: tuple[Displacement, ...]
    """Obstacles that moved or were removed, in the order they were placed (the removed
    ones first: they are gone before anything is pushed)."""
    unresolved: tuple[tuple[str, str], ...]
    """(obstacle id, reason) for each obstacle the path overlaps that could not be cleared."""
    # Timings and diagnostics do not take part in equality: two results are the same
    # when they move the same obstacles the same way (and a plan read back from JSON,
    # which keeps only the moves, equals the plan that was saved).
    elapsed_s: float = field(compare=False)
    """Wall time of the whole stage [s]."""
    per_obstacle_ms: tuple[float, ...] = field(compare=False)
    """Wall time spent on each overlapped movable obstacle [ms], in ``timed_ids`` order."""
    timed_ids: tuple[str, ...] = field(default=(), compare=False)
    """Obstacle ids matching ``per_obstacle_ms``."""
    overlapped: tuple[str, ...] = field(default=(), compare=False)
    """Every obstacle (movable or fixed) the swept path overlapped at its original pose."""
    per_obstacle_cpu_ms: tuple[float, ...] = field(default=(), compare=False)
    """Process CPU time per obstacle [ms] (steadier than wall time on a shared machine)."""
    setup_s: float = field(default=0.0, compare=False)
    """Time building what all obstacles share (swept pieces, their union, merged pieces) [s]."""
    cut_by_bound: bool = field(default=False, compare=False)
    """The stage stopped once its cost passed the caller's ``cost_bound``: the obstacles
    in ``unresolved`` with :data:`BOUND_REASON` were not tried (not: could not be cleared)."""

    @property
    def resolved(self) -> bool:
        return not self.unresolved

    @property
    def removed(self) -> tuple[str, ...]:
        """Ids of the obstacles lifted away (``motion="remove"``), in placing order."""
        return tuple(d.id for d in self.displacements if d.removed)

    @property
    def total_displacement(self) -> float:
        return float(sum(d.distance for d in self.displacements))
