"""Comparing plans: the last plan of each objective and steering, and a second one drawn beside it.

Every solved plan is kept under its label ("MCD", "MCR", "MCR, exact MCR route", ...),
the newest per label. A kept plan is *stale* once the world it was solved for
differs from the current one in anything but the planner settings (settings are
what is being compared). The Results panel's "Compare with" dropdown draws one kept
plan beside the shown one: its path in magenta, its displaced obstacles as magenta
outlines at their new poses, and both plans' numbers in one table.
"""

from __future__ import annotations

import dataclasses
import threading
from dataclasses import dataclass

import numpy as np
import viser

from cdviz.app.meshes import OBSTACLE_HEIGHT, shape_mesh, yaw_wxyz
from cdviz.app.planview import PlanView, removed_cell
from cdviz.world import World

COMPARE_COLOR = (200, 40, 160)
"""Colour of the compared plan's path and displaced outlines."""


@dataclass(frozen=True)
class KeptPlan:
    """A plan kept for comparison."""

    label: str
    view: PlanView
    world: World
    """The world it was solved for."""
    elapsed_s: float


def same_scene(a: World, b: World) -> bool:
    """Whether two worlds differ at most in their planner settings."""
    return dataclasses.replace(a, planner=b.planner) == b


class PlanStore:
    """The newest plan per label, thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._plans: dict[str, KeptPlan] = {}

    def keep(self, plan: KeptPlan) -> None:
        with self._lock:
            self._plans[plan.label] = plan

    def get(self, label: str) -> KeptPlan | None:
        with self._lock:
            return self._plans.get(label)

    def labels(self) -> list[str]:
        with self._lock:
            return list(self._plans)

    def is_stale(self, label: str, world: World) -> bool:
        kept = self.get(label)
        return kept is None or not same_scene(kept.world, world)


def comparison_markdown(shown: KeptPlan | None, other: KeptPlan, other_stale: bool) -> str:
    """Both plans' numbers side by side (the shown one may be absent)."""
    plans = [p for p in (shown, other) if p is not None]
    head = "| | " + " | ".join(p.label for p in plans) + " |"
    rule = "| --- |" + " --- |" * len(plans)

    def row(name: str, cells: list[str]) -> str:
        return f"| {name} | " + " | ".join(cells) + " |"

    lines = [head, rule]
    lines.append(row("verified", ["yes" if p.view.verified else "NO" for p in plans]))
    lines.append(
        row("reached goal", ["yes" if p.view.metrics.reached_goal else "no" for p in plans])
    )
    lines.append(row("displaced", [str(p.view.metrics.displaced_count) for p in plans]))
    lines.append(row("removed", [removed_cell(p.view.metrics) for p in plans]))
    lines.append(
        row("total displacement", [f"{p.view.metrics.total_displacement:.2f} m" for p in plans])
    )
    lines.append(row("path length", [f"{p.view.metrics.path_length:.2f} m" for p in plans]))
    lines.append(row("solve time", [f"{p.elapsed_s:.2f} s" for p in plans]))
    note = (
        f"\n\n*{other.label} (magenta) is stale: the world changed since it was solved.*"
        if other_stale
        else f"\n\n*{other.label} is drawn in magenta.*"
    )
    return "**Comparison**\n\n" + "\n".join(lines) + note


class ComparisonView:
    """Draws one kept plan beside the shown one, under ``/compare``."""

    def __init__(self, server: viser.ViserServer) -> None:
        self.server = server
        self._nodes: list[viser.SceneNodeHandle] = []
        self._lock = threading.Lock()
        self.shown: str | None = None
        """Label of the plan drawn, None when none is."""

    def clear(self) -> None:
        with self._lock:
            for node in self._nodes:
                node.remove()
            self._nodes = []
            self.shown = None

    def show(self, kept: KeptPlan) -> None:
        """Draw ``kept``'s path and its displaced obstacles' new poses."""
        self.clear()
        scene = self.server.scene
        with self._lock, self.server.atomic():
            states = kept.view.states
            if len(states) >= 2:
                z = 0.03
                seg = np.stack(
                    [
                        np.c_[states[:-1, :2], np.full(len(states) - 1, z)],
                        np.c_[states[1:, :2], np.full(len(states) - 1, z)],
                    ],
                    axis=1,
                )
                self._nodes.append(
                    scene.add_line_segments(
                        "/compare/path",
                        points=seg,
                        colors=COMPARE_COLOR,
                        thickness=3.0,
                        thickness_units="screen",
                    )
                )
            for move in kept.view.moves:
                if move.removed:
                    continue  # gone in that plan: nothing to draw at a new pose
                try:
                    o = kept.world.obstacle(move.id)
                except KeyError:
                    continue
                vertices, faces = shape_mesh(o.shape, OBSTACLE_HEIGHT)
                self._nodes.append(
                    scene.add_mesh_simple(
                        f"/compare/displaced/{move.id}",
                        vertices,
                        faces,
                        color=COMPARE_COLOR,
                        opacity=0.35,
                        position=(move.to_pose[0], move.to_pose[1], 0.0),
                        wxyz=yaw_wxyz(move.to_pose[2]),
                    )
                )
            self.shown = kept.label


__all__ = [
    "COMPARE_COLOR",
    "ComparisonView",
    "KeptPlan",
    "PlanStore",
    "comparison_markdown",
    "same_scene",
]
