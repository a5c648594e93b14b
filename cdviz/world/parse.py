"""Reading and checking worlds: JSON data of format v1 to a validated :class:`World`.

Every malformed input raises :class:`cdviz.errors.WorldError` naming the
source, the field path, the value found and what is allowed.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import shapely
import shapely.affinity
from shapely.geometry import Polygon as ShapelyPolygon

from cdviz.errors import WorldError
from cdviz.world.rules import (
    FORMAT,
    MAX_LIMIT,
    MAX_OBSTACLES,
    MAX_POLYGON_VERTICES,
    MAX_WEIGHT,
    MIN_LIMIT,
    MIN_POLYGON_AREA,
    MIN_SHAPE_SIZE,
    VERSION,
    Reader,
)
from cdviz.world.types import (
    LIMIT_NAMES,
    MODELS,
    MOTIONS,
    SETTINGS_SOURCE,
    SHAPE_TYPES,
    Box,
    Circle,
    Obstacle,
    PlannerSettings,
    Polygon,
    Pose,
    Robot,
    Shape,
    World,
)


def read_shape(r: Reader, value: object, path: str) -> Shape:
    """A circle, box or polygon from its JSON object (body frame) [m]."""
    data = r.mapping(value, path, ["type"], ["radius", "size", "vertices"])
    kind = r.string(data["type"], f"{path}.type", SHAPE_TYPES)
    needed = {"circle": "radius", "box": "size", "polygon": "vertices"}[kind]
    for key in data:
        if key not in ("type", needed):
            raise r.fail(f"{path}.{key}", data[key], f"a {kind} shape has only {needed!r}")
    if needed not in data:
        raise r.fail(f"{path}.{needed}", "<missing>", f"a {kind} shape needs {needed!r}")
    if kind == "circle":
        radius = r.number(data["radius"], f"{path}.radius", positive=True)
        _check_size(r, radius, f"{path}.radius", "a radius")
        return Circle(radius=radius)
    if kind == "box":
        size = r.vector(data["size"], f"{path}.size", 2)
        for k, s in enumerate(size):
            if s <= 0:
                raise r.fail(f"{path}.size[{k}]", s, "expected a number > 0")
            _check_size(r, s, f"{path}.size[{k}]", "a box side")
        return Box(size=(size[0], size[1]))
    vertices = data["vertices"]
    if not isinstance(vertices, (list, tuple)):
        raise r.fail(f"{path}.vertices", vertices, "expected a list of [x, y] pairs")
    if not 3 <= len(vertices) <= MAX_POLYGON_VERTICES:
        raise r.fail(
            f"{path}.vertices",
            f"{len(vertices)} vertices",
            f"a polygon needs 3 to {MAX_POLYGON_VERTICES} vertices",
        )
    points = tuple(
        (p[0], p[1])
        for p in (r.vector(v, f"{path}.vertices[{k}]", 2) for k, v in enumerate(vertices))
    )
    polygon = ShapelyPolygon(points)
    # A bow tie has zero signed area but is a self-intersection, so judge the
    # area by the hull: zero hull area means the points are collinear.
    if polygon.convex_hull.area <= MIN_POLYGON_AREA:
        raise r.fail(
            f"{path}.vertices",
            vertices,
            f"the polygon must have non-zero area (> {MIN_POLYGON_AREA:g} m^2)",
        )
    if not polygon.is_valid:
        reason = shapely.is_valid_reason(polygon)
        raise r.fail(f"{path}.vertices", vertices, f"the polygon must be simple ({reason})")
    if polygon.area <= MIN_POLYGON_AREA:
        raise r.fail(
            f"{path}.vertices",
            vertices,
            f"the polygon must have non-zero area (> {MIN_POLYGON_AREA:g} m^2)",
        )
    width = _width(polygon)
    if width < MIN_SHAPE_SIZE:
        raise r.fail(
            f"{path}.vertices",
            vertices,
            f"the polygon must be at least {MIN_SHAPE_SIZE:g} m wide in every direction "
            f"(it is {width:.3g} m; MIN_SHAPE_SIZE, below which the geometry degenerates)",
        )
    return Polygon(vertices=points)


def _check_size(r: Reader, size: float, path: str, what: str) -> None:
    if size < MIN_SHAPE_SIZE:
        raise r.fail(
            path,
            size,
            f"expected {what} >= {MIN_SHAPE_SIZE:g} m "
            "(MIN_SHAPE_SIZE, below which the geometry degenerates)",
        )


def _width(polygon: ShapelyPolygon) -> float:
    """The polygon's smallest width [m]: its extent across, minimised over directions.

    The minimum over all directions is reached across one of the convex hull's
    edges (rotating calipers), so only the edges' normals need checking.
    """
    hull = polygon.convex_hull
    if not isinstance(hull, ShapelyPolygon):  # a segment or a point
        return 0.0
    points = np.asarray(hull.exterior.coords)
    edges = np.diff(points, axis=0)
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    keep = lengths > 0
    normals = np.stack([-edges[keep, 1], edges[keep, 0]], axis=1) / lengths[keep, None]
    spans = points @ normals.T  # projection of every hull point on every edge normal
    return float(np.min(spans.max(axis=0) - spans.min(axis=0)))


def parse_world(data: object, source: str = "<world>") -> World:
    """Build a validated World from JSON data (the v1 format).

    Args:
        data: the decoded JSON document.
        source: what to call the input in error messages (a file name).

    Raises:
        WorldError: naming source, field path, value and what is allowed.
    """
    r = Reader(source)
    top = r.mapping(
        data,
        "",
        ["format", "version", "bounds", "robot", "obstacles"],
        ["name", "description", "planner"],
    )
    if top["format"] != FORMAT:
        raise r.fail("format", top["format"], f"expected {FORMAT!r}")
    if top["version"] != VERSION or isinstance(top["version"], bool):
        raise r.fail("version", top["version"], f"this cdviz reads version {VERSION}")
    name = r.string(top.get("name", Path(source).stem), "name")
    description = r.string(top.get("description", ""), "description")
    xmin, ymin, xmax, ymax = r.vector(top["bounds"], "bounds", 4)
    if not (xmin < xmax and ymin < ymax):
        raise r.fail(
            "bounds",
            top["bounds"],
            "expected [xmin, ymin, xmax, ymax] with xmin < xmax, ymin < ymax",
        )
    bounds = (xmin, ymin, xmax, ymax)

    world = World(
        name=name,
        description=description,
        bounds=bounds,
        robot=_read_robot(r, top["robot"]),
        obstacles=_read_obstacles(r, top["obstacles"]),
        planner=_read_planner(r, top.get("planner", {})),
    )
    check_world(world, source)
    return world


def _read_robot(r: Reader, value: object) -> Robot:
    data = r.mapping(value, "robot", ["shape", "start", "goal"], ["model", "limits"])
    shape = read_shape(r, data["shape"], "robot.shape")
    model = r.choice(data.get("model", "omni"), "robot.model", MODELS)
    limits_data = data.get("limits", {})
    if not isinstance(limits_data, Mapping):
        raise r.fail("robot.limits", limits_data, "expected a JSON object of named limits")
    limits: dict[str, float] = {}
    for key, limit in limits_data.items():
        if key not in LIMIT_NAMES[model]:
            raise r.fail(
                f"robot.limits.{key}",
                key,
                f"model {model!r} has limits {', '.join(LIMIT_NAMES[model])}",
            )
        limits[key] = r.in_range(
            limit,
            f"robot.limits.{key}",
            MIN_LIMIT,
            MAX_LIMIT,
            why="MIN_LIMIT: slower limits leave the solver creeping without end",
        )
    start = r.pose(data["start"], "robot.start")
    goal = r.pose(data["goal"], "robot.goal")
    return Robot(shape=shape, model=model, limits=limits, start=start, goal=goal)


def _read_obstacles(r: Reader, value: object) -> tuple[Obstacle, ...]:
    if not isinstance(value, list):
        raise r.fail("obstacles", value, "expected a list of obstacles")
    if len(value) > MAX_OBSTACLES:
        raise r.fail("obstacles", f"{len(value)} obstacles", f"at most {MAX_OBSTACLES} are allowed")
    obstacles: list[Obstacle] = []
    seen: dict[str, int] = {}
    for k, item in enumerate(value):
        path = f"obstacles[{k}]"
        o = r.mapping(
            item, path, ["id", "shape", "pose"], ["movable", "motion", "weight", "max_displacement"]
        )
        oid = r.string(o["id"], f"{path}.id")
        if not oid:
            raise r.fail(f"{path}.id", oid, "expected a non-empty string")
        if oid in seen:
            raise r.fail(
                f"{path}.id", oid, f"ids must be unique (obstacles[{seen[oid]}] has it too)"
            )
        seen[oid] = k
        max_disp = o.get("max_displacement")
        motion = r.choice(o.get("motion", "rigid"), f"{path}.motion", MOTIONS)
        if motion == "remove" and max_disp is not None:
            # A removal lifts the obstacle away: no distance to bound, so a bound
            # here is a mistake in the file (which of the two was meant?), not noise.
            raise r.fail(
                f"{path}.max_displacement",
                max_disp,
                'null or absent: an obstacle with motion "remove" is lifted away, not moved '
                "a distance (drop max_displacement, or choose motion rigid, translate or rotate)",
            )
        obstacles.append(
            Obstacle(
                id=oid,
                shape=read_shape(r, o["shape"], f"{path}.shape"),
                pose=r.pose(o["pose"], f"{path}.pose"),
                movable=r.boolean(o.get("movable", True), f"{path}.movable"),
                motion=motion,
                weight=r.number(
                    o.get("weight", 1.0), f"{path}.weight", positive=True, limit=MAX_WEIGHT
                ),
                max_displacement=None
                if max_disp is None
                else r.number(max_disp, f"{path}.max_displacement", non_negative=True),
            )
        )
    return tuple(obstacles)


def _read_planner(r: Reader, value: object) -> PlannerSettings:
    fields = ["objective", "horizon", "dt", "M_x", "M_i", "M_u", "M_g"]
    return PlannerSettings.read(r, r.mapping(value, "planner", [], fields), "planner.")


def check_settings(settings: object) -> PlannerSettings:
    """The settings, if they are a :class:`PlannerSettings` (for ``solve(world, settings)``).

    A PlannerSettings checks its own fields on construction; this refuses what
    is not one at all (a dict, a string), which would otherwise fail deep inside
    the planner with an AttributeError.

    Raises:
        WorldError: source ``<settings>``, field ``settings``, naming the type found.
    """
    if isinstance(settings, PlannerSettings):
        return settings
    raise WorldError(
        SETTINGS_SOURCE,
        "settings",
        settings,
        f"expected a cdviz.PlannerSettings, not a {type(settings).__name__} "
        "(build one: PlannerSettings(objective='mcd', horizon=21, dt=0.1, ...))",
    )


def _placed(shape: Shape, pose: Pose) -> ShapelyPolygon:
    """The shape's body polygon at a pose (what :func:`cdviz.geometry.footprint` gives).

    Kept here so that validation does not import geometry, which builds on these types.
    """
    placed = shapely.affinity.rotate(
        shape.body_polygon(), pose[2], origin=(0.0, 0.0), use_radians=True
    )
    return shapely.affinity.translate(placed, pose[0], pose[1])


def check_world(world: World, source: str = "<world>") -> None:
    """Check the geometric rules of a world (start/goal in bounds and free of fixed obstacles).

    Raises:
        WorldError: naming the offending field.
    """
    xmin, ymin, xmax, ymax = world.bounds
    box = shapely.box(xmin, ymin, xmax, ymax)
    for label, pose in (("robot.start", world.robot.start), ("robot.goal", world.robot.goal)):
        if not (xmin <= pose[0] <= xmax and ymin <= pose[1] <= ymax):
            raise WorldError(
                source,
                label,
                list(pose),
                f"the pose must lie inside bounds {list(world.bounds)}",
            )
        robot_area = _placed(world.robot.shape, pose)
        shape = world.robot.shape
        if isinstance(shape, Circle):  # the true disk, not its circumscribing polygon
            r = shape.radius
            inside = xmin <= pose[0] - r and pose[0] + r <= xmax
            inside = inside and ymin <= pose[1] - r and pose[1] + r <= ymax
        else:
            inside = box.contains(robot_area)
        if not inside:
            raise WorldError(
                source,
                label,
                list(pose),
                f"the robot's footprint must lie inside bounds {list(world.bounds)}",
            )
        for k, obstacle in enumerate(world.obstacles):
            if obstacle.movable:
                continue
            overlap = robot_area.intersection(_placed(obstacle.shape, obstacle.pose)).area
            if overlap > 1e-9:
                raise WorldError(
                    source,
                    label,
                    list(pose),
                    f"the robot there overlaps fixed obstacle {obstacle.id!r} (obstacles[{k}]) "
                    f"by {overlap:.3g} m^2; move the pose or make that obstacle movable",
                )
