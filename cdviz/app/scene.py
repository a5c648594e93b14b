"""The 3D scene: ground grid and bounds, extruded obstacles, robot, start and goal, plans.

:class:`SceneView` owns every scene node. :meth:`SceneView.sync` redraws the
world by difference (a moved obstacle only gets a new pose); the plan overlay
(moving robot, lit obstacles, displaced copies, ghosts, lines) lives under
``/plan`` and is cleared with :meth:`SceneView.clear_plan`.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser

from cdviz.app.meshes import (
    COLORS,
    OBSTACLE_HEIGHT,
    ROBOT_HEIGHT,
    arrow_mesh,
    marker_length,
    role,
    shape_mesh,
    yaw_wxyz,
)
from cdviz.app.planview import PlanView
from cdviz.world import Obstacle, Pose, Shape, World

REMOVED_OPACITY = (0.95, 0.15)
"""Opacity of a removed obstacle when the slide phase starts, and once it has faded out."""


def _position(pose: Pose | np.ndarray, z: float = 0.0) -> tuple[float, float, float]:
    return (float(pose[0]), float(pose[1]), z)


@dataclass
class _ObstacleNode:
    handle: viser.MeshHandle
    shape: Shape
    color: tuple[int, int, int]
    pose: Pose


class SceneView:
    """Draws a world and a plan into a viser scene (shared by every client)."""

    def __init__(
        self,
        server: viser.ViserServer,
        on_click: Callable[[str], None],
        on_robot_click: Callable[[str], None] | None = None,
    ) -> None:
        """``on_click(obstacle_id)``; ``on_robot_click("start" | "goal")``."""
        self.server = server
        self.scene = server.scene
        self._on_click = on_click
        self._on_robot_click = on_robot_click
        self._lock = threading.RLock()
        self._obstacles: dict[str, _ObstacleNode] = {}
        self._selected: str | None = None
        self._bounds: tuple[float, float, float, float] | None = None
        self._robot_shape: Shape | None = None
        self._plan_nodes: list[viser.SceneNodeHandle] = []
        self._lit: set[str] = set()
        self.plan_robot: viser.MeshHandle | None = None
        self.displaced: dict[str, viser.MeshHandle] = {}
        self.ghosts: dict[str, viser.MeshHandle] = {}
        self.lines: dict[str, viser.LineSegmentsHandle] = {}
        self.faded: dict[str, viser.MeshHandle] = {}
        """Removed obstacles (``motion="remove"``): a copy at their pose that playback fades
        out (see :data:`REMOVED_OPACITY`)."""
        self._world: World | None = None
        self.scene.set_up_direction("+z")

    # ------------------------------------------------------------------ world

    def sync(self, world: World, selected: str | None) -> None:
        """Make the scene show ``world`` (only what changed is sent)."""
        with self._lock, self.server.atomic():
            self._selected = selected
            self._world = world
            if world.bounds != self._bounds:
                self._draw_bounds(world.bounds)
            if world.robot.shape != self._robot_shape:
                self._draw_robot(world)
            robot = world.robot
            self.robot.position = _position(robot.start, 0.001)
            self.robot.wxyz = yaw_wxyz(robot.start[2])
            self.start_marker.position = _position(robot.start, ROBOT_HEIGHT + 0.01)
            self.start_marker.wxyz = yaw_wxyz(robot.start[2])
            self.goal_marker.position = _position(robot.goal, 0.02)
            self.goal_marker.wxyz = yaw_wxyz(robot.goal[2])
            self.goal_outline.position = _position(robot.goal, 0.0)
            self.goal_outline.wxyz = yaw_wxyz(robot.goal[2])
            ids = {o.id for o in world.obstacles}
            for oid in [k for k in self._obstacles if k not in ids]:
                self._obstacles.pop(oid).handle.remove()
            for o in world.obstacles:
                self._sync_obstacle(o)

    def obstacle_color(self, o: Obstacle) -> tuple[int, int, int]:
        if o.id == self._selected:
            return COLORS["selected"]
        return COLORS[role(o)]

    def _sync_obstacle(self, o: Obstacle) -> None:
        node = self._obstacles.get(o.id)
        color = COLORS["overlapped"] if o.id in self._lit else self.obstacle_color(o)
        if node is None or node.shape != o.shape:
            if node is not None:
                node.handle.remove()
            vertices, faces = shape_mesh(o.shape, OBSTACLE_HEIGHT)
            handle = self.scene.add_mesh_simple(
                f"/world/obstacles/{o.id}",
                vertices,
                faces,
                color=color,
                flat_shading=True,
                position=_position(o.pose),
                wxyz=yaw_wxyz(o.pose[2]),
            )
            self._wire_click(handle, o.id)
            self._obstacles[o.id] = _ObstacleNode(handle, o.shape, color, o.pose)
            return
        if node.pose != o.pose:  # only send what changed: edits touch one obstacle
            node.handle.position = _position(o.pose)
            node.handle.wxyz = yaw_wxyz(o.pose[2])
            node.pose = o.pose
        if node.color != color:
            node.handle.color = color
            node.color = color

    def _wire_click(self, handle: viser.MeshHandle, oid: str) -> None:
        # A helper, so each callback keeps its own id (no late binding in a loop).
        @handle.on_click
        def _(_event: viser.SceneNodePointerEvent) -> None:
            self._on_click(oid)

    def _wire_robot_click(self, handle: viser.MeshHandle, which: str) -> None:
        @handle.on_click
        def _(_event: viser.SceneNodePointerEvent) -> None:
            if self._on_robot_click is not None:
                self._on_robot_click(which)

    def set_obstacle_pose(self, oid: str, pose: Pose) -> None:
        """Move one obstacle's mesh (live feedback while its gizmo is dragged)."""
        node = self._obstacles.get(oid)
        if node is not None:
            node.handle.position = _position(pose)
            node.handle.wxyz = yaw_wxyz(pose[2])
            node.pose = pose

    def set_robot_pose(self, pose: Pose) -> None:
        self.robot.position = _position(pose, 0.001)
        self.robot.wxyz = yaw_wxyz(pose[2])
        self.start_marker.position = _position(pose, ROBOT_HEIGHT + 0.01)
        self.start_marker.wxyz = yaw_wxyz(pose[2])

    def set_goal_pose(self, pose: Pose) -> None:
        for node, z in ((self.goal_marker, 0.02), (self.goal_outline, 0.0)):
            node.position = _position(pose, z)
            node.wxyz = yaw_wxyz(pose[2])

    def obstacle_ids(self) -> list[str]:
        with self._lock:
            return list(self._obstacles)

    def _draw_bounds(self, bounds: tuple[float, float, float, float]) -> None:
        self._bounds = bounds
        xmin, ymin, xmax, ymax = bounds
        width, height = xmax - xmin, ymax - ymin
        cell = 0.5 if max(width, height) <= 12 else 1.0
        self.scene.add_grid(
            "/world/grid",
            width=width,
            height=height,
            cell_size=cell,
            section_size=cell * 4,
            plane_color=(245, 245, 245),
            plane_opacity=1.0,
            position=((xmin + xmax) / 2, (ymin + ymax) / 2, -0.002),
        )
        corners = np.array(
            [[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax], [xmin, ymin]], dtype=float
        )
        points = np.stack(
            [np.c_[corners[:-1], np.zeros(4)], np.c_[corners[1:], np.zeros(4)]], axis=1
        )  # (4, 2, 3)
        self.scene.add_line_segments(
            "/world/bounds",
            points=points,
            colors=COLORS["bounds"],
            thickness=3.0,
            thickness_units="screen",
        )

    def _draw_robot(self, world: World) -> None:
        self._robot_shape = world.robot.shape
        vertices, faces = shape_mesh(world.robot.shape, ROBOT_HEIGHT)
        self.robot = self.scene.add_mesh_simple(
            "/world/robot", vertices, faces, color=COLORS["robot"], flat_shading=True
        )
        outline_v, outline_f = shape_mesh(world.robot.shape, 0.01)
        self.goal_outline = self.scene.add_mesh_simple(
            "/world/goal_footprint", outline_v, outline_f, color=COLORS["goal"], opacity=0.35
        )
        av, af = arrow_mesh(marker_length(world))
        self.start_marker = self.scene.add_mesh_simple(
            "/world/start_marker", av, af, color=COLORS["start"]
        )
        self.goal_marker = self.scene.add_mesh_simple(
            "/world/goal_marker", av, af, color=COLORS["goal"]
        )
        # Clicking the robot or a marker selects the start or the goal (shows its gizmo).
        for handle, which in (
            (self.robot, "start"),
            (self.start_marker, "start"),
            (self.goal_marker, "goal"),
            (self.goal_outline, "goal"),
        ):
            self._wire_robot_click(handle, which)
        # Labels ride on the markers (child nodes), so they follow every pose change.
        for which in ("start", "goal"):
            self.scene.add_label(
                f"/world/{which}_marker/label",
                which,
                position=(0.0, 0.0, 0.35),
                anchor="bottom-center",
                font_screen_scale=1.1,
            )

    # ------------------------------------------------------------------ plan

    def show_plan(self, world: World, view: PlanView) -> None:
        """Draw a plan's static parts: the path, ghosts, displacement lines, moving copies."""
        with self._lock, self.server.atomic():
            self.clear_plan()
            states = view.states
            if len(states) >= 2:
                z = 0.02
                seg = np.stack(
                    [
                        np.c_[states[:-1, :2], np.full(len(states) - 1, z)],
                        np.c_[states[1:, :2], np.full(len(states) - 1, z)],
                    ],
                    axis=1,
                )  # (T, 2, 3)
                self._plan_nodes.append(
                    self.scene.add_line_segments(
                        "/plan/path",
                        points=seg,
                        colors=COLORS["path"],
                        thickness=3.0,
                        thickness_units="screen",
                    )
                )
            vertices, faces = shape_mesh(world.robot.shape, ROBOT_HEIGHT)
            self.plan_robot = self.scene.add_mesh_simple(
                "/plan/robot",
                vertices,
                faces,
                color=COLORS["robot"],
                flat_shading=True,
                position=_position(states[0], 0.001),
                wxyz=yaw_wxyz(states[0][2]),
            )
            self._plan_nodes.append(self.plan_robot)
            self.robot.visible = False
            for move in view.moves:
                try:
                    o = world.obstacle(move.id)
                except KeyError:
                    continue
                ov, of = shape_mesh(o.shape, OBSTACLE_HEIGHT)
                if move.removed:  # lifted away: it fades out where it stood, nothing slides
                    faded = self.scene.add_mesh_simple(
                        f"/plan/removed/{move.id}",
                        ov,
                        of,
                        color=COLORS[role(o)],
                        opacity=REMOVED_OPACITY[0],  # below 1 from the start: drawn see-through
                        flat_shading=True,
                        position=_position(move.from_pose),
                        wxyz=yaw_wxyz(move.from_pose[2]),
                        visible=False,
                    )
                    self._wire_click(faded, move.id)
                    self.faded[move.id] = faded
                    self._plan_nodes.append(faded)
                    continue
                ghost = self.scene.add_mesh_simple(
                    f"/plan/ghosts/{move.id}",
                    ov,
                    of,
                    color=COLORS[role(o)],
                    opacity=0.25,
                    position=_position(move.from_pose),
                    wxyz=yaw_wxyz(move.from_pose[2]),
                    visible=False,
                )
                moving = self.scene.add_mesh_simple(
                    f"/plan/displaced/{move.id}",
                    ov,
                    of,
                    color=COLORS["displaced"],
                    flat_shading=True,
                    position=_position(move.from_pose),
                    wxyz=yaw_wxyz(move.from_pose[2]),
                    visible=False,
                )
                line = self.scene.add_line_segments(
                    f"/plan/lines/{move.id}",
                    points=np.array(
                        [
                            [
                                _position(move.from_pose, OBSTACLE_HEIGHT + 0.01),
                                _position(move.to_pose, OBSTACLE_HEIGHT + 0.01),
                            ]
                        ]
                    ),
                    colors=COLORS["displaced"],
                    thickness=2.0,
                    thickness_units="screen",
                    visible=False,
                )
                # Clicking a ghost or a displaced copy selects the obstacle itself.
                self._wire_click(ghost, move.id)
                self._wire_click(moving, move.id)
                self.lines[move.id] = line
                self.ghosts[move.id] = ghost
                self.displaced[move.id] = moving
                self._plan_nodes += [ghost, moving, line]

    def set_lit(self, lit: set[str] | frozenset[str]) -> None:
        """Colour the obstacles in ``lit`` as overlapped, the others by role."""
        with self._lock:
            world = self._world
            lit = set(lit)
            if world is None:
                return
            if lit == self._lit:
                return
            changed = lit ^ self._lit
            self._lit = lit
            for oid in changed:
                node = self._obstacles.get(oid)
                if node is None:
                    continue
                try:
                    o = world.obstacle(oid)
                except KeyError:
                    continue
                color = COLORS["overlapped"] if oid in lit else self.obstacle_color(o)
                node.handle.color = color
                node.color = color

    def set_originals_visible(self, ids: list[str], visible: bool) -> None:
        with self._lock:
            for oid in ids:
                node = self._obstacles.get(oid)
                if node is not None and node.handle.visible != visible:
                    node.handle.visible = visible

    def clear_plan(self) -> None:
        """Remove the plan overlay and show the world as edited."""
        with self._lock:
            for node in self._plan_nodes:
                node.remove()
            # Playback hid the originals of every moved obstacle, pushed or removed: show
            # them all again (a removed one left hidden would vanish from the next plan).
            self.set_originals_visible([*self.displaced, *self.faded], True)
            self.set_lit(set())
            self._plan_nodes = []
            self.lines = {}
            self.faded = {}
            self.plan_robot = None
            self.displaced = {}
            self.ghosts = {}
            if self._robot_shape is not None:
                self.robot.visible = True


__all__ = ["REMOVED_OPACITY", "SceneView"]
