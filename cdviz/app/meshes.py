"""Meshes and colours of the editor's scene, and the GLB export (trimesh, no viser)."""

from __future__ import annotations

import io
import math
from functools import lru_cache

import numpy as np
import trimesh
from shapely.geometry import Polygon as ShapelyPolygon

from cdviz.geometry import extrude
from cdviz.world import Obstacle, Pose, Shape, World

OBSTACLE_HEIGHT = 0.3
"""Height obstacles are extruded to [m]."""
ROBOT_HEIGHT = 0.2
"""Height of the robot's extrusion [m]."""
HEAVY_WEIGHT = 2.0
"""Obstacles with at least this weight are drawn as heavy."""

RGB = tuple[int, int, int]
COLORS: dict[str, RGB] = {
    "movable": (215, 120, 30),
    "heavy": (130, 55, 20),
    "fixed": (70, 72, 82),
    "selected": (240, 200, 20),
    "overlapped": (220, 30, 30),
    "displaced": (0, 185, 215),
    "robot": (30, 80, 210),
    "start": (20, 150, 60),
    "goal": (130, 40, 180),
    "path": (30, 60, 160),
    "bounds": (40, 40, 40),
}


def role(obstacle: Obstacle) -> str:
    """``fixed``, ``heavy`` or ``movable``: how an obstacle is coloured."""
    if not obstacle.movable:
        return "fixed"
    return "heavy" if obstacle.weight >= HEAVY_WEIGHT else "movable"


def yaw_wxyz(theta: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation by theta about z."""
    return (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))


def wxyz_yaw(wxyz: tuple[float, float, float, float] | np.ndarray) -> float:
    """The rotation about z of a quaternion (its x and y parts are dropped)."""
    w, _x, _y, z = (float(v) for v in wxyz)
    return 2.0 * math.atan2(z, w)


@lru_cache(maxsize=1024)
def shape_mesh(shape: Shape, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float32 and faces (F, 3) uint32 of a shape extruded to ``height``."""
    mesh = extrude(shape, height)
    return np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32)


@lru_cache(maxsize=8)
def arrow_mesh(length: float, height: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """A flat arrow along +x from the origin, extruded to ``height``: a heading marker."""
    w = length * 0.18
    head = length * 0.4
    outline = ShapelyPolygon(
        [
            (0.0, -w / 2),
            (length - head, -w / 2),
            (length - head, -w * 1.4),
            (length, 0.0),
            (length - head, w * 1.4),
            (length - head, w / 2),
            (0.0, w / 2),
        ]
    )
    mesh = trimesh.creation.extrude_polygon(outline, height)
    return np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32)


def marker_length(world: World) -> float:
    """Length of the start / goal heading arrows [m]: about the robot's size."""
    return max(0.3, 1.6 * world.robot.shape.extent)


def _placed(shape: Shape, pose: Pose, height: float, color: RGB, alpha: int = 255):
    mesh = extrude(shape, height)
    transform = trimesh.transformations.rotation_matrix(pose[2], (0, 0, 1))
    transform[:2, 3] = pose[:2]
    mesh.apply_transform(transform)
    mesh.visual = trimesh.visual.ColorVisuals(
        mesh, face_colors=np.tile([*color, alpha], (len(mesh.faces), 1))
    )
    return mesh


def scene_glb(world: World, moves: tuple = ()) -> bytes:
    """The world (and, given a plan's moves, the displaced obstacles) as a binary glTF.

    Args:
        world: the world as edited.
        moves: :class:`cdviz.app.planview.Move` items; displaced obstacles are
            written in cyan at their new poses, with the original kept as a ghost;
            removed ones only as a fainter ghost where they stood.
    """
    scene = trimesh.Scene()
    moved = {m.id: m for m in moves}
    xmin, ymin, xmax, ymax = world.bounds
    ground = trimesh.creation.box(extents=(xmax - xmin, ymax - ymin, 0.01))
    ground.apply_translation(((xmin + xmax) / 2, (ymin + ymax) / 2, -0.005))
    ground.visual = trimesh.visual.ColorVisuals(
        ground, face_colors=np.tile([235, 235, 235, 255], (len(ground.faces), 1))
    )
    scene.add_geometry(ground, node_name="ground")
    for o in world.obstacles:
        color = COLORS[role(o)]
        if o.id in moved and moved[o.id].removed:  # lifted away: only a faint ghost stays
            scene.add_geometry(
                _placed(o.shape, o.pose, OBSTACLE_HEIGHT, color, 40), node_name=f"removed_{o.id}"
            )
        elif o.id in moved:
            scene.add_geometry(
                _placed(o.shape, o.pose, OBSTACLE_HEIGHT, color, 70), node_name=f"ghost_{o.id}"
            )
            scene.add_geometry(
                _placed(o.shape, moved[o.id].to_pose, OBSTACLE_HEIGHT, COLORS["displaced"]),
                node_name=f"obstacle_{o.id}",
            )
        else:
            scene.add_geometry(
                _placed(o.shape, o.pose, OBSTACLE_HEIGHT, color), node_name=f"obstacle_{o.id}"
            )
    robot = world.robot
    scene.add_geometry(
        _placed(robot.shape, robot.start, ROBOT_HEIGHT, COLORS["robot"]), node_name="robot_start"
    )
    scene.add_geometry(
        _placed(robot.shape, robot.goal, 0.02, COLORS["goal"], 160), node_name="robot_goal"
    )
    with io.BytesIO() as buffer:
        scene.export(buffer, file_type="glb")
        return buffer.getvalue()


__all__ = [
    "COLORS",
    "OBSTACLE_HEIGHT",
    "ROBOT_HEIGHT",
    "arrow_mesh",
    "marker_length",
    "role",
    "scene_glb",
    "shape_mesh",
    "wxyz_yaw",
    "yaw_wxyz",
]
