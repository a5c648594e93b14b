"""Editing: selection, transform gizmos (x, y, yaw) and the edits they make.

One gizmo follows the selected obstacle (so 53 gizmos do not clutter the
view); two more sit on the start and the goal. While a gizmo is dragged its
mesh follows live; at the end of the drag the new pose is committed through
:meth:`cdviz.app.state.EditorState.apply`. A refused edit snaps the gizmo and
the mesh back and tells the client why.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable
from typing import Any

import shapely
import viser

from cdviz.app.meshes import OBSTACLE_HEIGHT, marker_length, wxyz_yaw, yaw_wxyz
from cdviz.app.scene import SceneView
from cdviz.app.state import EditorState, EditOutcome
from cdviz.app.vertices import PolygonTarget, VertexHandles, obstacle_target, robot_target
from cdviz.geometry import footprint
from cdviz.world import Box, Circle, Motion, Obstacle, Polygon, Pose, Shape, World

PLANAR_AXES = (True, True, False)
"""x, y, the xy-plane square and rotation about z."""


def _pose_of(handle: viser.TransformControlsHandle) -> Pose:
    x, y, _z = (float(v) for v in handle.position)
    return (x, y, wxyz_yaw(handle.wxyz))


# ---------------------------------------------------------------------- pure edits


def move_obstacle(oid: str, pose: Pose) -> Callable[[World], World]:
    def edit(world: World) -> World:
        return world.replace_obstacle(dataclasses.replace(world.obstacle(oid), pose=pose))

    return edit


def _change_obstacle(oid: str, **changes: Any) -> Callable[[World], World]:
    def edit(world: World) -> World:
        return world.replace_obstacle(dataclasses.replace(world.obstacle(oid), **changes))

    return edit


def set_movable(oid: str, movable: bool) -> Callable[[World], World]:
    """Make obstacle ``oid`` movable or fixed."""
    return _change_obstacle(oid, movable=bool(movable))


def set_weight(oid: str, weight: float) -> Callable[[World], World]:
    """Set obstacle ``oid``'s displacement cost weight (validation refuses <= 0)."""
    return _change_obstacle(oid, weight=float(weight))


def set_motion(oid: str, motion: Motion) -> Callable[[World], World]:
    """Set how obstacle ``oid`` may be displaced (one of :data:`cdviz.world.MOTIONS`)."""
    return _change_obstacle(oid, motion=motion)


def set_shape(oid: str, shape: Shape) -> Callable[[World], World]:
    """Give obstacle ``oid`` a new shape (validation refuses degenerate ones)."""
    return _change_obstacle(oid, shape=shape)


def set_robot_shape(shape: Shape) -> Callable[[World], World]:
    """Give the robot a new footprint (validation refuses one that hits fixed obstacles)."""

    def edit(world: World) -> World:
        return dataclasses.replace(world, robot=dataclasses.replace(world.robot, shape=shape))

    return edit


SHAPE_KINDS: tuple[str, ...] = ("circle", "box", "polygon")
"""The shape kinds of the world format, as the Robot shape dropdown offers them."""


def as_kind(shape: Shape, kind: str) -> Shape:
    """``shape`` turned into a ``kind`` of about its size (the same shape when it is one).

    A box becomes the polygon of its corners, a circle the octagon around it; a polygon
    becomes the box of its extents or the circle through its farthest vertex.
    """
    if kind == shape.type:
        return shape
    if kind == "polygon":
        if isinstance(shape, Circle):
            r = shape.radius / math.cos(math.pi / 8)  # the octagon's sides touch the circle
            corners = [(2 * math.pi * k / 8 + math.pi / 8) for k in range(8)]
            return Polygon(vertices=tuple((r * math.cos(a), r * math.sin(a)) for a in corners))
        return Polygon(vertices=tuple(shape.vertices))
    if kind == "box":
        if isinstance(shape, Circle):
            return Box(size=(2 * shape.radius, 2 * shape.radius))
        xs, ys = [x for x, _ in shape.vertices], [y for _, y in shape.vertices]
        return Box(size=(max(xs) - min(xs), max(ys) - min(ys)))
    if kind == "circle":
        if isinstance(shape, Box):
            return Circle(radius=max(shape.size) / 2)
        return Circle(radius=shape.extent)
    raise ValueError(f"unknown shape kind {kind!r}; allowed: {', '.join(SHAPE_KINDS)}")


def set_robot_kind(kind: str) -> Callable[[World], World]:
    """Turn the robot's footprint into a ``kind`` (see :func:`as_kind`)."""

    def edit(world: World) -> World:
        return set_robot_shape(as_kind(world.robot.shape, kind))(world)

    return edit


def move_robot(which: str, pose: Pose) -> Callable[[World], World]:
    def edit(world: World) -> World:
        robot = world.robot
        if which == "start":
            robot = dataclasses.replace(robot, start=pose)
        elif which == "goal":
            robot = dataclasses.replace(robot, goal=pose)
        else:
            raise ValueError(f"which must be 'start' or 'goal', got {which!r}")
        return dataclasses.replace(world, robot=robot)

    return edit


def delete_obstacle(oid: str) -> Callable[[World], World]:
    def edit(world: World) -> World:
        world.obstacle(oid)  # KeyError if it is gone already
        return dataclasses.replace(
            world, obstacles=tuple(o for o in world.obstacles if o.id != oid)
        )

    return edit


def new_obstacle(world: World, kind: str, near: tuple[float, float] | None = None) -> Obstacle:
    """A movable obstacle of ``kind`` with a fresh id, in free space near ``near``.

    Args:
        world: the world it joins.
        kind: "circle", "box" or "polygon".
        near: where the user looks (the view's centre) [m]; the bounds' centre when None.

    The obstacle goes to the free spot closest to ``near`` (on rings around it):
    inside the bounds, clear of every obstacle and of the robot at start and goal by
    a small gap, so it is visible and does not stack on earlier ones.
    """
    xmin, ymin, xmax, ymax = world.bounds
    size = max(0.2, min(xmax - xmin, ymax - ymin) / 12)
    shapes: dict[str, Shape] = {
        "circle": Circle(radius=size / 2),
        "box": Box(size=(size, size)),
        "polygon": Polygon(
            vertices=((-size / 2, -size / 2), (size / 2, -size / 2), (0.0, size / 2))
        ),
    }
    if kind not in shapes:
        raise ValueError(f"unknown obstacle kind {kind!r}; allowed: {', '.join(shapes)}")
    ids = {o.id for o in world.obstacles}
    k = len(world.obstacles) + 1
    while f"{kind}{k}" in ids:
        k += 1
    x, y = free_spot(world, shapes[kind], near)
    return Obstacle(id=f"{kind}{k}", shape=shapes[kind], pose=(x, y, 0.0))


def free_spot(
    world: World, shape: Shape, near: tuple[float, float] | None = None
) -> tuple[float, float]:
    """The point nearest ``near`` where ``shape`` fits clear of obstacles and the robot [m].

    Searches rings of candidate points around ``near`` (spaced by the shape's size);
    when nothing is free, the clamped ``near`` itself (validation then decides).
    """
    xmin, ymin, xmax, ymax = world.bounds
    cx, cy = near if near is not None else ((xmin + xmax) / 2, (ymin + ymax) / 2)
    reach = shape.extent
    gap = 0.25 * reach
    cx = min(max(cx, xmin + reach), xmax - reach)
    cy = min(max(cy, ymin + reach), ymax - reach)
    taken = [footprint(o.shape, o.pose) for o in world.obstacles]
    taken += [footprint(world.robot.shape, p) for p in (world.robot.start, world.robot.goal)]
    tree = shapely.STRtree(taken)
    step = reach
    rings = int(max(xmax - xmin, ymax - ymin) / step) + 1
    for ring in range(rings):
        count = max(1, 8 * ring)
        for j in range(count):
            angle = 2 * math.pi * j / count
            x, y = cx + ring * step * math.cos(angle), cy + ring * step * math.sin(angle)
            if not (xmin + reach <= x <= xmax - reach and ymin + reach <= y <= ymax - reach):
                continue
            area = footprint(shape, (x, y, 0.0)).buffer(gap)
            if len(tree.query(area, predicate="intersects")) == 0:
                return (x, y)
    return (cx, cy)


def add_obstacle(obstacle: Obstacle) -> Callable[[World], World]:
    def edit(world: World) -> World:
        return dataclasses.replace(world, obstacles=(*world.obstacles, obstacle))

    return edit


# ---------------------------------------------------------------------- the editor


class Editor:
    """Selection and gizmos over a :class:`SceneView`, committing to an :class:`EditorState`."""

    def __init__(
        self,
        server: viser.ViserServer,
        state: EditorState,
        view: SceneView,
        notify: Callable[[viser.ClientHandle | None, str, str], None],
        on_selection: Callable[[], None],
    ) -> None:
        self.server = server
        self.state = state
        self.view = view
        self._notify = notify
        self._on_selection = on_selection
        self._lock = threading.RLock()
        self.selected: str | None = None
        self._dragging: set[str] = set()
        self.obstacle_gizmo: viser.TransformControlsHandle | None = None
        world = state.world
        self.robot_selected: str | None = None
        """"start" or "goal" when the robot's start or goal is selected (its gizmo shows)."""
        self.start_gizmo = self._robot_gizmo("start", world)
        self.goal_gizmo = self._robot_gizmo("goal", world)
        self.on_live_edit: Callable[[Callable[[World], World]], None] | None = None
        """Called with the edit each live gizmo update would commit (the app may solve its
        world ahead of the drag's end)."""
        self.on_refused: Callable[[], None] | None = None
        """Called after an edit was refused (and the scene put back)."""
        self.on_drag_start: Callable[[], None] | None = None
        """Called when a gizmo drag starts (the app pauses playback: the plan shown is
        about to go stale, and its frames cost the browser CPU during the drag)."""
        self.vertices = VertexHandles(server, self.commit)
        """Handles on the vertices and edges of the selected polygon (an obstacle's, or the
        robot's footprint while its start or goal is selected)."""

    def _gizmo_scale(self, world: World) -> float:
        return max(0.5, 1.5 * marker_length(world))

    def _robot_gizmo(self, which: str, world: World) -> viser.TransformControlsHandle:
        pose = getattr(world.robot, which)
        gizmo = self.server.scene.add_transform_controls(
            f"/gizmos/{which}",
            scale=self._gizmo_scale(world),
            active_axes=PLANAR_AXES,
            depth_test=False,
            position=(pose[0], pose[1], 0.05),
            wxyz=yaw_wxyz(pose[2]),
            visible=False,  # shown when the start (or goal) is clicked: arrows hide markers
        )

        self._wire_gizmo(
            gizmo,
            f"/gizmos/{which}",
            live=self.view.set_robot_pose if which == "start" else self.view.set_goal_pose,
            end=lambda pose: (move_robot(which, pose), f"move {which}"),
        )
        return gizmo

    # ------------------------------------------------------------------ selection

    def select_robot(self, which: str | None) -> None:
        """Select the robot's "start" or "goal" (its gizmo shows; the obstacle's goes)."""
        if which not in ("start", "goal", None):
            raise ValueError(f"which must be 'start', 'goal' or None, got {which!r}")
        self.select(None)
        with self._lock:
            # The gizmos first: a reader that sees the selection (the panel, a test
            # polling it without the lock) sees its gizmo already shown.
            self.start_gizmo.visible = which == "start"
            self.goal_gizmo.visible = which == "goal"
            self.robot_selected = which
            self.vertices.show(self.polygon_target(), self.state.world)
        self._on_selection()  # the panel shows the robot's footprint fields

    def select(self, oid: str | None) -> None:
        """Put the obstacle gizmo on ``oid`` (None removes it); only one thing has a gizmo."""
        with self._lock:
            world = self.state.world
            if oid is not None and oid not in {o.id for o in world.obstacles}:
                oid = None
            self.selected = oid
            self.robot_selected = None
            self.start_gizmo.visible = self.goal_gizmo.visible = False
            if self.obstacle_gizmo is not None:
                self.obstacle_gizmo.remove()
                self.obstacle_gizmo = None
            if oid is not None:
                o = world.obstacle(oid)
                gizmo = self.server.scene.add_transform_controls(
                    "/gizmos/obstacle",
                    scale=max(self._gizmo_scale(world), 1.4 * o.shape.extent),
                    active_axes=PLANAR_AXES,
                    depth_test=False,
                    position=(o.pose[0], o.pose[1], OBSTACLE_HEIGHT + 0.02),
                    wxyz=yaw_wxyz(o.pose[2]),
                )
                self._wire_obstacle_gizmo(gizmo, oid)
                self.obstacle_gizmo = gizmo
            self.vertices.show(self.polygon_target(), world)
            self.view.sync(world, oid)
        self._on_selection()

    def polygon_target(self) -> PolygonTarget | None:
        """Whose polygon gets vertex handles: the selected obstacle, else the robot while
        its start or goal is selected (None: nothing selected)."""
        if self.selected is not None:
            return obstacle_target(self.selected)
        if self.robot_selected is not None:
            return robot_target(self.robot_selected)
        return None

    def _wire_obstacle_gizmo(self, gizmo: viser.TransformControlsHandle, oid: str) -> None:
        self._wire_gizmo(
            gizmo,
            f"/gizmos/obstacle/{oid}",
            live=lambda pose: self.view.set_obstacle_pose(oid, pose),
            end=lambda pose: (move_obstacle(oid, pose), f"move {oid}"),
        )

    def _wire_gizmo(
        self,
        gizmo: viser.TransformControlsHandle,
        key: str,
        live: Callable[[Pose], None],
        end: Callable[[Pose], tuple[Callable[[World], World], str]],
    ) -> None:
        """Browser drags of a gizmo: live updates move the drawing, the end commits an edit.

        ``end(pose)`` gives the edit and its undo label. Events the server made
        itself (no client) are ignored.
        """

        @gizmo.on_update
        def _(event: viser.TransformControlsEvent) -> None:
            if event.client is None:
                return
            pose = _pose_of(event.target)
            if not self._track(key, event.phase):
                return  # a late live update after the drag ended
            if event.phase == "start" and self.on_drag_start is not None:
                self.on_drag_start()
            if event.phase == "end":
                edit, label = end(pose)
                self.commit(edit, label, event.client)
            else:
                live(pose)
                if event.phase == "update" and self.on_live_edit is not None:
                    self.on_live_edit(end(pose)[0])

    def _track(self, key: str, phase: str) -> bool:
        """Whether to act on a gizmo event; drops live updates that arrive after "end".

        Plain callbacks run in viser's thread pool, so an "update" can be handled
        after the "end" that committed the drag; acting on it would show a stale pose.
        """
        with self._lock:
            if phase == "start":
                self._dragging.add(key)
                return True
            if phase == "end":
                self._dragging.discard(key)
                return True
            return key in self._dragging

    def obstacle_gizmo_handler(self, oid: str) -> Callable[[Pose], EditOutcome]:
        """What the end of a drag of ``oid``'s gizmo does, callable without a browser."""
        return lambda pose: self.commit(move_obstacle(oid, pose), f"move {oid}", None)

    # ------------------------------------------------------------------ edits

    def commit(
        self, edit: Callable[[World], World], label: str, client: viser.ClientHandle | None
    ) -> EditOutcome:
        """Apply an edit; when refused, restore the scene and gizmos and say why."""
        origin = client.client_id if client is not None else None
        outcome = self.state.apply(edit, label, origin=origin)
        if not outcome.accepted:
            self._notify(client, "Edit refused", outcome.message)
            self.refresh(self.state.world)
            self.vertices.show(self.polygon_target(), self.state.world, force=True)
            self._on_selection()
            if self.on_refused is not None:
                self.on_refused()  # the panel's widgets go back to the world's values
        return outcome

    def refresh(self, world: World) -> None:
        """Put the gizmos and scene back on the world's poses (after any change)."""
        with self._lock, self.server.atomic():
            start, goal = world.robot.start, world.robot.goal
            scale = self._gizmo_scale(world)  # an import may bring another robot size
            for gizmo, pose in ((self.start_gizmo, start), (self.goal_gizmo, goal)):
                gizmo.position = (pose[0], pose[1], 0.05)
                gizmo.wxyz = yaw_wxyz(pose[2])
                if gizmo.scale != scale:
                    gizmo.scale = scale
            if self.selected is not None and self.selected not in {o.id for o in world.obstacles}:
                self.selected = None
                if self.obstacle_gizmo is not None:
                    self.obstacle_gizmo.remove()
                    self.obstacle_gizmo = None
            if self.selected is not None and self.obstacle_gizmo is not None:
                o = world.obstacle(self.selected)
                self.obstacle_gizmo.position = (o.pose[0], o.pose[1], OBSTACLE_HEIGHT + 0.02)
                self.obstacle_gizmo.wxyz = yaw_wxyz(o.pose[2])
            # Rebuilt on every change: a refused vertex drag snaps back this way.
            self.vertices.show(self.polygon_target(), world)
            self.view.sync(world, self.selected)

    def change_selected(
        self,
        edit: Callable[[str], Callable[[World], World]],
        label: str,
        client: viser.ClientHandle | None,
    ) -> EditOutcome | None:
        """Apply ``edit(selected_id)`` (one of the ``set_*`` edits) to the selected obstacle."""
        oid = self.selected
        if oid is None:
            return None
        return self.commit(edit(oid), f"{label} of {oid}", client)

    def add(
        self,
        kind: str,
        client: viser.ClientHandle | None,
        near: tuple[float, float] | None = None,
    ) -> EditOutcome:
        """Add a ``kind`` obstacle in free space near ``near`` (the view's centre) and select it."""
        obstacle = new_obstacle(self.state.world, kind, near)
        outcome = self.commit(add_obstacle(obstacle), f"add {obstacle.id}", client)
        if outcome.accepted:
            self.select(obstacle.id)
        return outcome

    def delete(self, client: viser.ClientHandle | None) -> EditOutcome | None:
        if self.selected is None:
            return None
        return self.commit(delete_obstacle(self.selected), f"delete {self.selected}", client)


__all__ = [
    "Editor",
    "add_obstacle",
    "delete_obstacle",
    "move_obstacle",
    "move_robot",
    "free_spot",
    "new_obstacle",
    "set_motion",
    "SHAPE_KINDS",
    "as_kind",
    "set_robot_kind",
    "set_robot_shape",
    "set_movable",
    "set_shape",
    "set_weight",
]
