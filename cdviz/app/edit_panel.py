"""The Edit folder: the selected obstacle's fields and shape, the robot's footprint, add, undo.

Polygons (an obstacle's, or the robot's footprint) are edited in the scene: vertex
handles and edge markers (:mod:`cdviz.app.vertices`); the panel says how and offers
"Delete vertex".

Callbacks only hand typed edits (the ``set_*`` functions of :mod:`cdviz.app.editing`)
to the app; the state's listeners refresh the widgets through :meth:`EditPanel.show`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import viser

from cdviz.app.editing import (
    SHAPE_KINDS,
    set_motion,
    set_movable,
    set_robot_kind,
    set_robot_shape,
    set_shape,
    set_weight,
)
from cdviz.app.panels import NO_SELECTION, _assign, _from_user
from cdviz.world import MOTIONS, Box, Circle, Motion, Obstacle, Polygon, Shape, World

ObstacleEdit = Callable[[str], Callable[[World], World]]
"""Given the selected obstacle's id, the edit to apply (one of the ``set_*`` edits)."""
RobotEdit = Callable[[Callable[[World], World], str, "viser.ClientHandle | None"], object]
"""``on_robot(edit, label, client)``: apply an edit of the robot."""
MOTION_OF: dict[str, Motion] = {m: m for m in MOTIONS}
"""The Motion dropdown's labels (checked against its options before they arrive)."""
VERTEX_HINT = (
    "Drag a vertex's square to move it; click a dark dot on an edge to add a vertex there."
)


class EditPanel:
    """The selected obstacle (movable, weight, motion, delete), adding obstacles, undo.

    The obstacle's fields are hidden while nothing is selected, so they never show a
    value of an obstacle that is gone or no longer selected.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        on_select: Callable[[str | None], None],
        on_set: Callable[[ObstacleEdit, str, viser.ClientHandle | None], None],
        on_add: Callable[[str, viser.ClientHandle | None], object],
        on_delete: Callable[[viser.ClientHandle | None], object],
        on_undo: Callable[[viser.ClientHandle | None], None],
        on_vertex: Callable[[str, viser.ClientHandle | None], object] | None = None,
        on_robot: RobotEdit | None = None,
    ) -> None:
        self._build(server.gui)
        self._wire_obstacle(on_select, on_set, on_delete)
        self._wire_shapes(on_set, on_vertex, on_robot)
        self._wire_buttons(on_add, on_undo)

    def _build(self, gui: Any) -> None:
        with gui.add_folder("Edit"):
            self.selected = gui.add_dropdown(
                "Obstacle", (NO_SELECTION,), initial_value=NO_SELECTION
            )
            self.movable = gui.add_checkbox("Movable", initial_value=True, visible=False)
            self.weight = gui.add_number(
                "Weight", initial_value=1.0, min=0.01, max=1000.0, step=0.1, visible=False
            )
            self.motion = gui.add_dropdown("Motion", MOTIONS, initial_value="rigid", visible=False)
            self.radius = gui.add_number(
                "Radius", initial_value=0.5, min=0.01, max=100.0, step=0.05, visible=False
            )
            self.size = gui.add_vector2(
                "Size",
                initial_value=(1.0, 1.0),
                min=(0.01, 0.01),
                max=(100.0, 100.0),
                step=0.05,
                visible=False,
            )
            self.vertex_hint = gui.add_markdown(VERTEX_HINT, visible=False)
            self.vertex = gui.add_button(
                "Delete vertex",
                visible=False,
                hint="Remove the vertex last dragged or added (a polygon keeps at least 3).",
            )
            self.delete = gui.add_button("Delete obstacle", color="red", visible=False)
            self.robot_kind = gui.add_dropdown(
                "Robot shape",
                SHAPE_KINDS,
                initial_value="box",
                visible=False,
                hint="The robot's footprint: a circle, a box, or a polygon with vertex handles.",
            )
            self.robot_radius = gui.add_number(
                "Robot radius", initial_value=0.3, min=0.01, max=50.0, step=0.05, visible=False
            )
            self.robot_size = gui.add_vector2(
                "Robot size",
                initial_value=(0.6, 0.4),
                min=(0.01, 0.01),
                max=(50.0, 50.0),
                step=0.05,
                visible=False,
            )
            self.add = gui.add_button_group("Add", ("Circle", "Box", "Polygon"))
            self.undo = gui.add_button("Undo", disabled=True)

    def _wire_obstacle(
        self,
        on_select: Callable[[str | None], None],
        on_set: Callable[[ObstacleEdit, str, viser.ClientHandle | None], None],
        on_delete: Callable[[viser.ClientHandle | None], object],
    ) -> None:
        @self.selected.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                value = event.target.value
                on_select(None if value == NO_SELECTION else value)

        @self.movable.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                value = bool(event.target.value)
                on_set(lambda oid: set_movable(oid, value), "set movable", event.client)

        @self.weight.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                value = float(event.target.value)
                on_set(lambda oid: set_weight(oid, value), "set weight", event.client)

        @self.motion.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                motion = MOTION_OF[str(event.target.value)]
                on_set(lambda oid: set_motion(oid, motion), "set motion", event.client)

        @self.delete.on_click
        def _(event: viser.GuiEvent) -> None:
            on_delete(event.client)

    def _wire_shapes(
        self,
        on_set: Callable[[ObstacleEdit, str, viser.ClientHandle | None], None],
        on_vertex: Callable[[str, viser.ClientHandle | None], object] | None,
        on_robot: RobotEdit | None,
    ) -> None:
        @self.radius.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                shape = Circle(radius=float(event.target.value))
                on_set(lambda oid: set_shape(oid, shape), "set radius", event.client)

        @self.size.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event):
                w, h = (float(v) for v in event.target.value)
                shape = Box(size=(w, h))
                on_set(lambda oid: set_shape(oid, shape), "set size", event.client)

        @self.robot_radius.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event) and on_robot is not None:
                shape = Circle(radius=float(event.target.value))
                on_robot(set_robot_shape(shape), "set robot radius", event.client)

        @self.robot_size.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event) and on_robot is not None:
                w, h = (float(v) for v in event.target.value)
                on_robot(set_robot_shape(Box(size=(w, h))), "set robot size", event.client)

        @self.vertex.on_click
        def _(event: viser.GuiEvent) -> None:
            if on_vertex is not None:
                on_vertex("Delete vertex", event.client)

        @self.robot_kind.on_update
        def _(event: viser.GuiEvent) -> None:
            if _from_user(event) and on_robot is not None:
                kind = str(event.target.value)
                on_robot(set_robot_kind(kind), f"make the robot a {kind}", event.client)

    def _wire_buttons(
        self,
        on_add: Callable[[str, viser.ClientHandle | None], object],
        on_undo: Callable[[viser.ClientHandle | None], None],
    ) -> None:
        @self.add.on_click
        def _(event: viser.GuiEvent) -> None:
            on_add(str(event.target.value).lower(), event.client)

        @self.undo.on_click
        def _(event: viser.GuiEvent) -> None:
            on_undo(event.client)

    def show(
        self,
        ids: list[str],
        obstacle: Obstacle | None,
        can_undo: bool,
        robot: Shape | None = None,
    ) -> None:
        """Refresh the widgets for the obstacle ids and the selected obstacle (or None).

        ``robot`` is the robot's footprint when the start or goal is selected.
        """
        options = (NO_SELECTION, *ids)
        if tuple(self.selected.options) != options:
            self.selected.options = options
        _assign(self.selected, NO_SELECTION if obstacle is None else obstacle.id)
        if obstacle is not None:  # values first, so the fields never show stale ones
            _assign(self.movable, obstacle.movable)
            _assign(self.weight, obstacle.weight)
            _assign(self.motion, obstacle.motion)
            if isinstance(obstacle.shape, Circle):
                _assign(self.radius, obstacle.shape.radius)
            if isinstance(obstacle.shape, Box):
                _assign(self.size, tuple(obstacle.shape.size))
        for widget in (self.movable, self.weight, self.motion, self.delete):
            widget.visible = obstacle is not None
        shape = obstacle.shape if obstacle is not None else None
        self.radius.visible = isinstance(shape, Circle)
        self.size.visible = isinstance(shape, Box)
        polygon = isinstance(shape, Polygon) or (obstacle is None and isinstance(robot, Polygon))
        self.vertex.visible = self.vertex_hint.visible = polygon
        if robot is not None:
            _assign(self.robot_kind, robot.type)
        self.robot_kind.visible = robot is not None
        if isinstance(robot, Circle):
            _assign(self.robot_radius, robot.radius)
        if isinstance(robot, Box):
            _assign(self.robot_size, tuple(robot.size))
        self.robot_radius.visible = isinstance(robot, Circle)
        self.robot_size.visible = isinstance(robot, Box)
        self.undo.disabled = not can_undo


__all__ = ["MOTION_OF", "EditPanel", "ObstacleEdit"]
