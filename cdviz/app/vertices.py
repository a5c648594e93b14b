"""Polygon vertex editing: a small handle per vertex of the selected polygon obstacle.

Dragging a handle moves that vertex; "Add vertex" splits the polygon's longest edge
at its midpoint; "Delete vertex" removes the vertex last dragged (or the last one).
Each change is an ordinary edit through :meth:`cdviz.app.state.EditorState.apply`,
so a self-intersecting polygon or one with fewer than 3 vertices is refused by the
world's own validation, with its message, and the handles snap back.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable

import viser

from cdviz.app.meshes import OBSTACLE_HEIGHT
from cdviz.world import Obstacle, Polygon, Pose, World

Commit = Callable[[Callable[[World], World], str, "viser.ClientHandle | None"], object]


# ---------------------------------------------------------------------- pure geometry


def to_body(pose: Pose, x: float, y: float) -> tuple[float, float]:
    """World point -> the obstacle's body frame [m]."""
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


def with_vertex_added(shape: Polygon) -> Polygon:
    """``shape`` with a new vertex at the midpoint of its longest edge."""
    vertices = list(shape.vertices)
    n = len(vertices)
    k = max(range(n), key=lambda i: math.dist(vertices[i], vertices[(i + 1) % n]))
    (ax, ay), (bx, by) = vertices[k], vertices[(k + 1) % n]
    vertices.insert(k + 1, ((ax + bx) / 2, (ay + by) / 2))
    return Polygon(vertices=tuple(vertices))


def with_vertex_removed(shape: Polygon, k: int) -> Polygon:
    """``shape`` without vertex ``k`` (validation refuses fewer than 3)."""
    vertices = list(shape.vertices)
    del vertices[k]
    return Polygon(vertices=tuple(vertices))


def reshape(oid: str, change: Callable[[Polygon], Polygon]) -> Callable[[World], World]:
    """The edit that applies ``change`` to polygon obstacle ``oid``'s shape."""

    def edit(world: World) -> World:
        o = world.obstacle(oid)
        if not isinstance(o.shape, Polygon):
            raise ValueError(f"{oid} is a {o.shape.type}, not a polygon")
        return world.replace_obstacle(dataclasses.replace(o, shape=change(o.shape)))

    return edit


# ---------------------------------------------------------------------- handles


class VertexHandles:
    """The vertex handles of the selected polygon (none for other shapes)."""

    def __init__(self, server: viser.ViserServer, commit: Commit) -> None:
        self.server = server
        self._commit = commit
        self._lock = threading.RLock()
        self._handles: list[viser.TransformControlsHandle] = []
        self.oid: str | None = None
        """The polygon whose vertices have handles, None when none has."""
        self.active: int | None = None
        """Index of the vertex last dragged (what "Delete vertex" removes)."""
        self._shown: Obstacle | None = None

    def clear(self) -> None:
        with self._lock:
            for handle in self._handles:
                handle.remove()
            self._handles = []
            self.oid = None
            self.active = None
            self._shown = None

    def show(self, obstacle: Obstacle | None, *, force: bool = False) -> None:
        """Put a handle on each vertex of ``obstacle`` (nothing unless it is a polygon).

        Unchanged obstacles keep their handles (an edit elsewhere must not interrupt a
        drag) unless ``force``: after a refused edit the browser's handle has moved
        although the world has not.
        """
        with self._lock:
            if not force and obstacle == self._shown and (obstacle is None) == (self.oid is None):
                return
            active = self.active if obstacle is not None and obstacle.id == self.oid else None
            self.clear()
            if obstacle is None or not isinstance(obstacle.shape, Polygon):
                return
            self.oid = obstacle.id
            self.active = active
            self._shown = obstacle
            scale = max(0.25, 0.35 * obstacle.shape.extent)
            with self.server.atomic():
                for k, (u, v) in enumerate(obstacle.shape.vertices):
                    x, y = to_world(obstacle.pose, u, v)
                    handle = self.server.scene.add_transform_controls(
                        f"/gizmos/vertex/{k}",
                        scale=scale,
                        active_axes=(True, True, False),
                        disable_rotations=True,
                        disable_axes=True,  # the plane square only: small and unambiguous
                        depth_test=False,
                        position=(x, y, OBSTACLE_HEIGHT + 0.03),
                    )
                    self._wire(handle, obstacle, k)
                    self._handles.append(handle)

    def _wire(self, handle: viser.TransformControlsHandle, obstacle: Obstacle, k: int) -> None:
        @handle.on_update
        def _(event: viser.TransformControlsEvent) -> None:
            if event.client is None or event.phase != "end":
                return
            x, y = (float(c) for c in event.target.position[:2])
            self.drag_end(obstacle.id, k, (x, y), event.client)

    def drag_end(
        self, oid: str, k: int, xy: tuple[float, float], client: viser.ClientHandle | None
    ) -> object:
        """Commit vertex ``k`` of ``oid`` dragged to world point ``xy`` (also without a browser)."""
        with self._lock:
            self.active = k

        def edit(world: World) -> World:
            o = world.obstacle(oid)
            uv = to_body(o.pose, *xy)
            return reshape(oid, lambda shape: moved_vertex(shape, k, uv))(world)

        return self._commit(edit, f"move vertex {k} of {oid}", client)

    def add_vertex(self, client: viser.ClientHandle | None) -> object:
        oid = self.oid
        if oid is None:
            return None
        return self._commit(reshape(oid, with_vertex_added), f"add a vertex to {oid}", client)

    def delete_vertex(self, client: viser.ClientHandle | None) -> object:
        oid = self.oid
        if oid is None:
            return None
        k = len(self._handles) - 1 if self.active is None else self.active
        with self._lock:
            self.active = None
        return self._commit(
            reshape(oid, lambda shape: with_vertex_removed(shape, k)),
            f"delete vertex {k} of {oid}",
            client,
        )


__all__ = [
    "VertexHandles",
    "moved_vertex",
    "reshape",
    "to_body",
    "to_world",
    "with_vertex_added",
    "with_vertex_removed",
]
