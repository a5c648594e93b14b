"""Polygon vertex editing: handles on the vertices and edges of the selected polygon.

The selected polygon is an obstacle's shape or, with the start or goal selected, the
robot's footprint (drawn at that pose). Each vertex gets a small square handle:
dragging it moves that vertex. Each edge gets a small round marker at its midpoint:
clicking it splits that edge there (the new vertex is then the active one, ready to
drag). "Delete vertex" removes the active vertex (the one last dragged or added; the
last one when none was). Each change is an ordinary edit through
:meth:`cdviz.app.state.EditorState.apply`, so a self-intersecting polygon or one with
fewer than 3 vertices is refused by the world's own validation, with its message, and
the handles snap back to the world's vertices.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import viser

from cdviz.app.meshes import OBSTACLE_HEIGHT, ROBOT_HEIGHT, shape_mesh
from cdviz.world import Circle, Polygon, Pose, Shape, World

Commit = Callable[[Callable[[World], World], str, "viser.ClientHandle | None"], object]

EDGE_MARKER_COLOR = (25, 25, 25)
"""Colour of the edge-midpoint markers: dark, so they show on the yellow of the selected
polygon and on the light ground alike."""


@dataclass(frozen=True)
class PolygonTarget:
    """Whose polygon the handles edit: an obstacle's, or the robot's at its start or goal."""

    kind: Literal["obstacle", "robot"]
    key: str
    """The obstacle's id, or ``"start"`` / ``"goal"`` (where the robot's footprint is drawn)."""

    @property
    def name(self) -> str:
        """How edit labels name it."""
        return self.key if self.kind == "obstacle" else "the robot"

    def shape(self, world: World) -> Shape:
        if self.kind == "robot":
            return world.robot.shape
        return world.obstacle(self.key).shape

    def pose(self, world: World) -> Pose:
        if self.kind == "robot":
            return world.robot.start if self.key == "start" else world.robot.goal
        return world.obstacle(self.key).pose

    def exists(self, world: World) -> bool:
        return self.kind == "robot" or self.key in {o.id for o in world.obstacles}


def obstacle_target(oid: str) -> PolygonTarget:
    return PolygonTarget("obstacle", oid)


def robot_target(which: str) -> PolygonTarget:
    return PolygonTarget("robot", which)


# ---------------------------------------------------------------------- pure geometry


def to_body(pose: Pose, x: float, y: float) -> tuple[float, float]:
    """World point -> the body frame of something at ``pose`` [m]."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = x - pose[0], y - pose[1]
    return (c * dx + s * dy, -s * dx + c * dy)


def to_world(pose: Pose, u: float, v: float) -> tuple[float, float]:
    """Body-frame point -> world [m]."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return (pose[0] + c * u - s * v, pose[1] + s * u + c * v)


def moved_vertex(shape: Polygon, k: int, uv: tuple[float, float]) -> Polygon:
    """``shape`` with vertex ``k`` at body-frame point ``uv``."""
    vertices = list(shape.vertices)
    vertices[k] = (float(uv[0]), float(uv[1]))
    return Polygon(vertices=tuple(vertices))


def edge_midpoint(shape: Polygon, k: int) -> tuple[float, float]:
    """Body-frame midpoint of edge ``k`` (from vertex ``k`` to vertex ``k + 1``)."""
    n = len(shape.vertices)
    (ax, ay), (bx, by) = shape.vertices[k % n], shape.vertices[(k + 1) % n]
    return ((ax + bx) / 2, (ay + by) / 2)


def with_edge_split(shape: Polygon, k: int) -> Polygon:
    """``shape`` with a new vertex ``k + 1`` at the midpoint of edge ``k``."""
    n = len(shape.vertices)
    if not 0 <= k < n:
        raise ValueError(f"edge {k} does not exist; the polygon has edges 0 to {n - 1}")
    vertices = list(shape.vertices)
    vertices.insert(k + 1, edge_midpoint(shape, k))
    return Polygon(vertices=tuple(vertices))


def with_vertex_removed(shape: Polygon, k: int) -> Polygon:
    """``shape`` without vertex ``k`` (validation refuses fewer than 3)."""
    vertices = list(shape.vertices)
    del vertices[k]
    return Polygon(vertices=tuple(vertices))


def reshape(
    target: PolygonTarget, change: Callable[[Polygon], Polygon]
) -> Callable[[World], World]:
    """The edit that applies ``change`` to the target's polygon."""

    def edit(world: World) -> World:
        shape = target.shape(world)
        if not isinstance(shape, Polygon):
            raise ValueError(f"{target.name} is a {shape.type}, not a polygon")
        new = change(shape)
        if target.kind == "robot":
            robot = dataclasses.replace(world.robot, shape=new)
            return dataclasses.replace(world, robot=robot)
        o = world.obstacle(target.key)
        return world.replace_obstacle(dataclasses.replace(o, shape=new))

    return edit


# ---------------------------------------------------------------------- handles


def vertex_handle_scale(shape: Polygon) -> float:
    """The vertex handles' gizmo scale [m]: big enough to grab, small beside the polygon."""
    return max(0.3, 0.45 * shape.extent)


def plane_square_offset(scale: float) -> float:
    """Where a vertex handle's square is, from its vertex along +x and +y [m].

    viser draws transform controls with drei's PivotControls, whose plane square sits at
    ``1.7 * scale / 7`` on both axes (its side is ``0.225 * scale``); tests grab it there.
    """
    return 1.7 * scale / 7


class VertexHandles:
    """The vertex handles and edge markers of the selected polygon (none for other shapes)."""

    def __init__(self, server: viser.ViserServer, commit: Commit) -> None:
        self.server = server
        self._commit = commit
        self._lock = threading.RLock()
        self._handles: list[viser.TransformControlsHandle] = []
        self._markers: list[viser.MeshHandle] = []
        self.target: PolygonTarget | None = None
        """Whose vertices have handles, None when none has."""
        self.active: int | None = None
        """Index of the vertex last dragged or added (what "Delete vertex" removes)."""
        self._shown: tuple[PolygonTarget, Shape, Pose] | None = None

    @property
    def oid(self) -> str | None:
        """The obstacle whose vertices have handles (None: none, or the robot's)."""
        target = self.target
        return target.key if target is not None and target.kind == "obstacle" else None

    @property
    def handles(self) -> list[viser.TransformControlsHandle]:
        with self._lock:
            return list(self._handles)

    @property
    def markers(self) -> list[viser.MeshHandle]:
        """The edge-midpoint markers, edge ``k``'s at index ``k``."""
        with self._lock:
            return list(self._markers)

    def clear(self) -> None:
        with self._lock:
            for node in [*self._handles, *self._markers]:
                node.remove()
            self._handles, self._markers = [], []
            self.target = None
            self.active = None
            self._shown = None

    def show(self, target: PolygonTarget | None, world: World, *, force: bool = False) -> None:
        """Put handles on the target's vertices and edges (nothing unless it is a polygon).

        Unchanged polygons keep their handles (an edit elsewhere must not interrupt a
        drag) unless ``force``: after a refused edit the browser's handle has moved
        although the world has not.
        """
        with self._lock:
            if target is not None and not target.exists(world):
                target = None
            shown = None
            if target is not None:
                shown = (target, target.shape(world), target.pose(world))
            if not force and shown == self._shown and (shown is None) == (self.target is None):
                return
            active = self.active if target is not None and target == self.target else None
            self.clear()
            if shown is None or not isinstance(shown[1], Polygon):
                return
            _, shape, pose = shown
            assert target is not None and isinstance(shape, Polygon)
            self.target, self.active, self._shown = target, active, shown
            top = (OBSTACLE_HEIGHT if target.kind == "obstacle" else ROBOT_HEIGHT) + 0.03
            scale = vertex_handle_scale(shape)
            dot = shape_mesh(Circle(radius=0.2 * scale), 0.01)
            with self.server.atomic():
                for k, (u, v) in enumerate(shape.vertices):
                    x, y = to_world(pose, u, v)
                    handle = self.server.scene.add_transform_controls(
                        f"/gizmos/vertex/{k}",
                        scale=scale,
                        active_axes=(True, True, False),
                        disable_rotations=True,
                        disable_axes=True,  # the plane square only: small and unambiguous
                        depth_test=False,
                        position=(x, y, top),
                    )
                    self._wire_vertex(handle, target, k)
                    self._handles.append(handle)
                for k in range(len(shape.vertices)):
                    x, y = to_world(pose, *edge_midpoint(shape, k))
                    marker = self.server.scene.add_mesh_simple(
                        f"/gizmos/edge/{k}", *dot, color=EDGE_MARKER_COLOR, position=(x, y, top)
                    )
                    self._wire_marker(marker, target, k)
                    self._markers.append(marker)

    def _wire_vertex(
        self, handle: viser.TransformControlsHandle, target: PolygonTarget, k: int
    ) -> None:
        @handle.on_update
        def _(event: viser.TransformControlsEvent) -> None:
            if event.client is None or event.phase != "end":
                return
            x, y = (float(c) for c in event.target.position[:2])
            self.drag_end(target, k, (x, y), event.client)

    def _wire_marker(self, marker: viser.MeshHandle, target: PolygonTarget, k: int) -> None:
        @marker.on_click
        def _(event: viser.SceneNodePointerEvent) -> None:
            self.split_edge(target, k, event.client)

    def drag_end(
        self,
        target: PolygonTarget | str,
        k: int,
        xy: tuple[float, float],
        client: viser.ClientHandle | None,
    ) -> object:
        """Commit vertex ``k`` of the target (or obstacle id) dragged to world point ``xy``
        (also callable without a browser)."""
        target = obstacle_target(target) if isinstance(target, str) else target
        with self._lock:
            self.active = k

        def edit(world: World) -> World:
            uv = to_body(target.pose(world), *xy)
            return reshape(target, lambda shape: moved_vertex(shape, k, uv))(world)

        return self._commit(edit, f"move vertex {k} of {target.name}", client)

    def split_edge(
        self, target: PolygonTarget, k: int, client: viser.ClientHandle | None
    ) -> object:
        """Add a vertex at the midpoint of edge ``k`` (a click on its marker); it becomes
        the active vertex."""
        with self._lock:
            self.active = k + 1
        return self._commit(
            reshape(target, lambda shape: with_edge_split(shape, k)),
            f"add a vertex on edge {k} of {target.name}",
            client,
        )

    def delete_vertex(self, client: viser.ClientHandle | None) -> object:
        with self._lock:
            target = self.target
            if target is None:
                return None
            k = len(self._handles) - 1 if self.active is None else self.active
            self.active = None
        return self._commit(
            reshape(target, lambda shape: with_vertex_removed(shape, k)),
            f"delete vertex {k} of {target.name}",
            client,
        )


__all__ = [
    "PolygonTarget",
    "VertexHandles",
    "edge_midpoint",
    "moved_vertex",
    "obstacle_target",
    "plane_square_offset",
    "reshape",
    "robot_target",
    "to_body",
    "to_world",
    "with_edge_split",
    "vertex_handle_scale",
    "with_vertex_removed",
]
