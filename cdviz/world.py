"""Worlds: frozen dataclasses, the JSON format v1, validation, load and save.

A world holds the bounds, the robot (shape, model, start, goal), the obstacles
and optional planner settings. Metres and radians everywhere. A pose
``(x, y, theta)`` places a shape's body frame in the world:
``world point = R(theta) @ p + (x, y)``.

Every malformed input raises :class:`cdviz.errors.WorldError` naming the
source, the field path, the value found and what is allowed.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal, TypeAlias, TypeVar

import shapely
import shapely.affinity
from shapely.geometry import Polygon as ShapelyPolygon

from cdviz.errors import WorldError
from cdviz.tolerances import CIRCLE_SEGMENTS

FORMAT = "cdviz.world"
VERSION = 1

MAX_FILE_BYTES = 5_000_000
"""Largest world file accepted [bytes]."""
MAX_OBSTACLES = 500
"""Most obstacles a world may hold."""
MAX_POLYGON_VERTICES = 256
"""Most vertices a polygon shape may hold."""
MAX_COORDINATE = 1.0e4
"""Largest absolute coordinate accepted [m]."""
MIN_POLYGON_AREA = 1.0e-9
"""Smallest area a polygon shape may have [m^2]."""

Pose: TypeAlias = tuple[float, float, float]
_Choice = TypeVar("_Choice", bound=str)
Objective: TypeAlias = Literal["mcd", "mcr", "shortest"]
"""What the overlap stage minimises: displacement, obstacle count, or nothing (shortest path)."""
Model: TypeAlias = Literal["omni", "dct", "unicycle"]
"""Robot motion models (:mod:`cdviz.dynamics`)."""
Motion: TypeAlias = Literal["rigid", "translate", "rotate"]
"""How a movable obstacle may be displaced."""
OBJECTIVES: tuple[Objective, ...] = ("mcd", "mcr", "shortest")
MODELS: tuple[Model, ...] = ("omni", "dct", "unicycle")
MOTIONS: tuple[Motion, ...] = ("rigid", "translate", "rotate")
LIMIT_NAMES: dict[str, tuple[str, ...]] = {
    "omni": ("u", "v", "w"),
    "dct": ("down", "cross", "turn"),
    "unicycle": ("v", "w"),
}
"""Limit names per model; each limit bounds a control symmetrically, |u_k| <= limit."""
SHAPE_TYPES: tuple[str, ...] = ("circle", "box", "polygon")


# --------------------------------------------------------------------------- shapes


@dataclass(frozen=True)
class Circle:
    """A disk centred on the body origin."""

    radius: float
    """Radius [m], > 0."""

    type: Literal["circle"] = "circle"

    def body_polygon(self) -> ShapelyPolygon:
        """The disk as a shapely polygon in the body frame.

        The polygon circumscribes the circle (its edges are tangent), so a check
        that finds it clear also finds the true disk clear.
        """
        n = CIRCLE_SEGMENTS
        r = self.radius / math.cos(math.pi / n)
        return ShapelyPolygon(
            [
                (r * math.cos(2 * math.pi * k / n), r * math.sin(2 * math.pi * k / n))
                for k in range(n)
            ]
        )

    @property
    def vertices(self) -> tuple[tuple[float, float], ...]:
        """Vertices of the circumscribing polygon (body frame) [m]."""
        return tuple(self.body_polygon().exterior.coords[:-1])  # type: ignore[return-value]

    @property
    def area(self) -> float:
        return math.pi * self.radius**2

    @property
    def extent(self) -> float:
        """Largest distance of a shape point from the body origin [m]."""
        return self.radius


@dataclass(frozen=True)
class Box:
    """An axis-aligned rectangle (in the body frame) centred on the body origin."""

    size: tuple[float, float]
    """Width along body x and height along body y [m], both > 0."""

    type: Literal["box"] = "box"

    @property
    def vertices(self) -> tuple[tuple[float, float], ...]:
        """Corners, counter-clockwise (body frame) [m]."""
        w, h = self.size[0] / 2, self.size[1] / 2
        return ((-w, -h), (w, -h), (w, h), (-w, h))

    def body_polygon(self) -> ShapelyPolygon:
        return ShapelyPolygon(self.vertices)

    @property
    def area(self) -> float:
        return self.size[0] * self.size[1]

    @property
    def extent(self) -> float:
        return math.hypot(self.size[0], self.size[1]) / 2


@dataclass(frozen=True)
class Polygon:
    """A simple polygon given by its vertices in the body frame."""

    vertices: tuple[tuple[float, float], ...]
    """At least 3 vertices [m]; the polygon must be simple with non-zero area."""

    type: Literal["polygon"] = "polygon"

    def body_polygon(self) -> ShapelyPolygon:
        return shapely.geometry.polygon.orient(ShapelyPolygon(self.vertices), 1.0)

    @property
    def area(self) -> float:
        return float(self.body_polygon().area)

    @property
    def extent(self) -> float:
        return max(math.hypot(x, y) for x, y in self.vertices)


Shape: TypeAlias = Circle | Box | Polygon


# --------------------------------------------------------------------------- world parts


@dataclass(frozen=True)
class Robot:
    """The robot: footprint, motion model, start and goal."""

    shape: Shape
    """Footprint in the body frame."""
    model: Model = "omni"
    """Motion model: one of ``MODELS``."""
    limits: Mapping[str, float] = field(default_factory=dict)
    """Model-specific limits overriding the defaults of :mod:`cdviz.dynamics`."""
    start: Pose = (0.0, 0.0, 0.0)
    """Start pose (x [m], y [m], theta [rad])."""
    goal: Pose = (1.0, 0.0, 0.0)
    """Goal pose (x [m], y [m], theta [rad])."""

    def __hash__(self) -> int:
        # limits is a dict, so the generated hash would fail; hash its items instead
        # (robots key caches of built solvers).
        return hash(
            (self.shape, self.model, tuple(sorted(self.limits.items())), self.start, self.goal)
        )


@dataclass(frozen=True)
class Obstacle:
    """One obstacle: a shape at a pose; movable ones may be displaced."""

    id: str
    """Unique identifier within the world."""
    shape: Shape
    """Footprint in the body frame."""
    pose: Pose = (0.0, 0.0, 0.0)
    """Pose of the body frame in the world (x [m], y [m], theta [rad])."""
    movable: bool = True
    """Whether the planner may displace it; fixed obstacles are never overlapped."""
    motion: Motion = "rigid"
    """How it may move: ``rigid`` (translate and rotate), ``translate``, ``rotate``."""
    weight: float = 1.0
    """Difficulty of moving it; multiplies M_i in the overlap stage (> 0)."""
    max_displacement: float | None = None
    """Largest distance its pose origin may move [m]; None for no bound."""


@dataclass(frozen=True)
class PlannerSettings:
    """Weights and horizon of the two-stage planner (the paper's notation)."""

    objective: Objective = "mcd"
    """``mcd`` (minimum displacement), ``mcr`` (fewest obstacles) or ``shortest``."""
    horizon: int = 21
    """MPC look-ahead L [steps]."""
    dt: float = 0.1
    """MPC step [s]."""
    M_x: float = 0.5
    """Weight of the state term."""
    M_i: float = 0.5
    """Weight of the overlap term (times each obstacle's weight)."""
    M_u: float = 0.1
    """Weight of the control term."""
    M_g: float = 10.0
    """Weight of the terminal goal term."""


@dataclass(frozen=True)
class World:
    """A constraint displacement problem."""

    name: str
    bounds: tuple[float, float, float, float]
    """(xmin, ymin, xmax, ymax) [m]."""
    robot: Robot
    obstacles: tuple[Obstacle, ...] = ()
    planner: PlannerSettings = field(default_factory=PlannerSettings)
    description: str = ""

    def obstacle(self, obstacle_id: str) -> Obstacle:
        """The obstacle with this id (KeyError if none)."""
        for obstacle in self.obstacles:
            if obstacle.id == obstacle_id:
                return obstacle
        raise KeyError(obstacle_id)

    @property
    def movable(self) -> tuple[Obstacle, ...]:
        return tuple(o for o in self.obstacles if o.movable)

    @property
    def fixed(self) -> tuple[Obstacle, ...]:
        return tuple(o for o in self.obstacles if not o.movable)

    def replace_obstacle(self, obstacle: Obstacle) -> World:
        """A copy with the obstacle of the same id replaced."""
        return dataclasses.replace(
            self, obstacles=tuple(obstacle if o.id == obstacle.id else o for o in self.obstacles)
        )


# --------------------------------------------------------------------------- validation


class _Reader:
    """Reads typed fields from JSON data and raises WorldError with the field path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, value: object, allowed: str) -> WorldError:
        return WorldError(self.source, path, value, allowed)

    def mapping(
        self,
        value: object,
        path: str,
        required: Sequence[str],
        optional: Sequence[str] = (),
    ) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(path or "<top level>", value, "expected a JSON object")
        for key in required:
            if key not in value:
                where = f"{path}.{key}" if path else key
                raise self.fail(where, "<missing>", "this field is required")
        allowed = set(required) | set(optional)
        for key in value:
            if key not in allowed:
                where = f"{path}.{key}" if path else str(key)
                raise self.fail(
                    where, key, f"unknown field; allowed fields are {', '.join(sorted(allowed))}"
                )
        return value

    def number(
        self,
        value: object,
        path: str,
        *,
        positive: bool = False,
        non_negative: bool = False,
        limit: float = MAX_COORDINATE,
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, value, "expected a number")
        try:
            number = float(value)
        except OverflowError:  # an integer too large for a float
            raise self.fail(path, value, f"expected |value| <= {limit:g}") from None
        if not math.isfinite(number):
            raise self.fail(path, value, "expected a finite number (no NaN or infinity)")
        if abs(number) > limit:
            raise self.fail(path, value, f"expected |value| <= {limit:g}")
        if positive and number <= 0:
            raise self.fail(path, value, "expected a number > 0")
        if non_negative and number < 0:
            raise self.fail(path, value, "expected a number >= 0")
        return number

    def integer(self, value: object, path: str, low: int, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise self.fail(path, value, f"expected an integer in [{low}, {high}]")
        if not low <= value <= high:
            raise self.fail(path, value, f"expected an integer in [{low}, {high}]")
        return value

    def string(self, value: object, path: str, choices: Sequence[str] | None = None) -> str:
        if not isinstance(value, str):
            raise self.fail(path, value, "expected a string")
        if choices is not None and value not in choices:
            raise self.fail(path, value, f"allowed values are {', '.join(choices)}")
        return value

    def choice(self, value: object, path: str, choices: Sequence[_Choice]) -> _Choice:
        """One of ``choices`` (typed as the Literal they belong to)."""
        text = self.string(value, path, choices)
        return next(c for c in choices if c == text)

    def boolean(self, value: object, path: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(path, value, "expected true or false")
        return value

    def vector(self, value: object, path: str, length: int) -> tuple[float, ...]:
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise self.fail(path, value, f"expected a list of {length} numbers")
        return tuple(self.number(v, f"{path}[{k}]") for k, v in enumerate(value))

    def pose(self, value: object, path: str) -> Pose:
        x, y, theta = self.vector(value, path, 3)
        return (x, y, theta)

    def shape(self, value: object, path: str) -> Shape:
        data = self.mapping(value, path, ["type"], ["radius", "size", "vertices"])
        kind = self.string(data["type"], f"{path}.type", SHAPE_TYPES)
        needed = {"circle": "radius", "box": "size", "polygon": "vertices"}[kind]
        for key in data:
            if key not in ("type", needed):
                raise self.fail(f"{path}.{key}", data[key], f"a {kind} shape has only {needed!r}")
        if needed not in data:
            raise self.fail(f"{path}.{needed}", "<missing>", f"a {kind} shape needs {needed!r}")
        if kind == "circle":
            radius = self.number(data["radius"], f"{path}.radius", positive=True)
            return Circle(radius=radius)
        if kind == "box":
            size = self.vector(data["size"], f"{path}.size", 2)
            for k, s in enumerate(size):
                if s <= 0:
                    raise self.fail(f"{path}.size[{k}]", s, "expected a number > 0")
            return Box(size=(size[0], size[1]))
        vertices = data["vertices"]
        if not isinstance(vertices, (list, tuple)):
            raise self.fail(f"{path}.vertices", vertices, "expected a list of [x, y] pairs")
        if not 3 <= len(vertices) <= MAX_POLYGON_VERTICES:
            raise self.fail(
                f"{path}.vertices",
                f"{len(vertices)} vertices",
                f"a polygon needs 3 to {MAX_POLYGON_VERTICES} vertices",
            )
        points = tuple(
            (p[0], p[1])
            for p in (self.vector(v, f"{path}.vertices[{k}]", 2) for k, v in enumerate(vertices))
        )
        polygon = ShapelyPolygon(points)
        # A bow tie has zero signed area but is a self-intersection, so judge the
        # area by the hull: zero hull area means the points are collinear.
        if polygon.convex_hull.area <= MIN_POLYGON_AREA:
            raise self.fail(
                f"{path}.vertices",
                vertices,
                f"the polygon must have non-zero area (> {MIN_POLYGON_AREA:g} m^2)",
            )
        if not polygon.is_valid:
            reason = shapely.is_valid_reason(polygon)
            raise self.fail(f"{path}.vertices", vertices, f"the polygon must be simple ({reason})")
        if polygon.area <= MIN_POLYGON_AREA:
            raise self.fail(
                f"{path}.vertices",
                vertices,
                f"the polygon must have non-zero area (> {MIN_POLYGON_AREA:g} m^2)",
            )
        return Polygon(vertices=points)


def parse_world(data: object, source: str = "<world>") -> World:
    """Build a validated World from JSON data (the v1 format).

    Args:
        data: the decoded JSON document.
        source: what to call the input in error messages (a file name).

    Raises:
        WorldError: naming source, field path, value and what is allowed.
    """
    r = _Reader(source)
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

    robot_data = r.mapping(top["robot"], "robot", ["shape", "start", "goal"], ["model", "limits"])
    shape = r.shape(robot_data["shape"], "robot.shape")
    model = r.choice(robot_data.get("model", "omni"), "robot.model", MODELS)
    limits_data = robot_data.get("limits", {})
    if not isinstance(limits_data, Mapping):
        raise r.fail("robot.limits", limits_data, "expected a JSON object of named limits")
    limits: dict[str, float] = {}
    for key, value in limits_data.items():
        if key not in LIMIT_NAMES[model]:
            raise r.fail(
                f"robot.limits.{key}",
                key,
                f"model {model!r} has limits {', '.join(LIMIT_NAMES[model])}",
            )
        limits[key] = r.number(value, f"robot.limits.{key}", positive=True)
    start = r.pose(robot_data["start"], "robot.start")
    goal = r.pose(robot_data["goal"], "robot.goal")
    robot = Robot(shape=shape, model=model, limits=limits, start=start, goal=goal)

    obstacles_data = top["obstacles"]
    if not isinstance(obstacles_data, list):
        raise r.fail("obstacles", obstacles_data, "expected a list of obstacles")
    if len(obstacles_data) > MAX_OBSTACLES:
        raise r.fail(
            "obstacles", f"{len(obstacles_data)} obstacles", f"at most {MAX_OBSTACLES} are allowed"
        )
    obstacles: list[Obstacle] = []
    seen: dict[str, int] = {}
    for k, item in enumerate(obstacles_data):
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
        obstacles.append(
            Obstacle(
                id=oid,
                shape=r.shape(o["shape"], f"{path}.shape"),
                pose=r.pose(o["pose"], f"{path}.pose"),
                movable=r.boolean(o.get("movable", True), f"{path}.movable"),
                motion=r.choice(o.get("motion", "rigid"), f"{path}.motion", MOTIONS),
                weight=r.number(o.get("weight", 1.0), f"{path}.weight", positive=True),
                max_displacement=None
                if max_disp is None
                else r.number(max_disp, f"{path}.max_displacement", non_negative=True),
            )
        )

    planner = PlannerSettings()
    if "planner" in top:
        p = r.mapping(
            top["planner"],
            "planner",
            [],
            ["objective", "horizon", "dt", "M_x", "M_i", "M_u", "M_g"],
        )
        planner = PlannerSettings(
            objective=r.choice(
                p.get("objective", planner.objective), "planner.objective", OBJECTIVES
            ),
            horizon=r.integer(p.get("horizon", planner.horizon), "planner.horizon", 2, 200),
            dt=r.number(p.get("dt", planner.dt), "planner.dt", positive=True, limit=10.0),
            M_x=r.number(p.get("M_x", planner.M_x), "planner.M_x", non_negative=True),
            M_i=r.number(p.get("M_i", planner.M_i), "planner.M_i", non_negative=True),
            M_u=r.number(p.get("M_u", planner.M_u), "planner.M_u", non_negative=True),
            M_g=r.number(p.get("M_g", planner.M_g), "planner.M_g", non_negative=True),
        )

    world = World(
        name=name,
        description=description,
        bounds=bounds,
        robot=robot,
        obstacles=tuple(obstacles),
        planner=planner,
    )
    check_world(world, source)
    return world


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


def validate_world(world: World, source: str = "<world>") -> World:
    """Every rule of the file format applied to an in-memory world (say, one built in an editor).

    :func:`check_world` checks only the geometric rules; this also checks what
    the dataclasses do not enforce (radius > 0, known models, unique ids, caps, ...)
    by writing the world as v1 data and parsing it back.

    Returns:
        The parsed world, equal to ``world`` when it is valid.

    Raises:
        WorldError: naming the field path, as for a file.
    """
    try:
        data = world_to_dict(world)
    except (AttributeError, TypeError, ValueError) as error:  # a dataclass holding junk
        raise WorldError(source, "<world>", type(error).__name__, str(error)) from error
    return parse_world(data, source)


def world_to_dict(world: World) -> dict[str, Any]:
    """The world as v1 JSON data (the inverse of :func:`parse_world`)."""

    def shape_dict(shape: Shape) -> dict[str, Any]:
        if isinstance(shape, Circle):
            return {"type": "circle", "radius": shape.radius}
        if isinstance(shape, Box):
            return {"type": "box", "size": list(shape.size)}
        return {"type": "polygon", "vertices": [list(v) for v in shape.vertices]}

    robot: dict[str, Any] = {
        "shape": shape_dict(world.robot.shape),
        "model": world.robot.model,
        "start": list(world.robot.start),
        "goal": list(world.robot.goal),
    }
    if world.robot.limits:
        robot["limits"] = dict(world.robot.limits)
    return {
        "format": FORMAT,
        "version": VERSION,
        "name": world.name,
        "description": world.description,
        "bounds": list(world.bounds),
        "robot": robot,
        "obstacles": [
            {
                "id": o.id,
                "shape": shape_dict(o.shape),
                "pose": list(o.pose),
                "movable": o.movable,
                "motion": o.motion,
                "weight": o.weight,
                "max_displacement": o.max_displacement,
            }
            for o in world.obstacles
        ],
        "planner": dataclasses.asdict(world.planner),
    }


def loads_world(text: str | bytes, source: str = "<world>") -> World:
    """Parse a world from JSON text, with the size cap and JSON errors reported as WorldError.

    Python's json module accepts the non-standard literals ``NaN``, ``Infinity``
    and ``-Infinity``; they are decoded to marked non-finite numbers so that
    validation rejects them with the path of the field that holds them.
    """
    size = len(text.encode("utf-8", "surrogatepass")) if isinstance(text, str) else len(text)
    if size > MAX_FILE_BYTES:
        raise WorldError(
            source, "<file>", f"{size} bytes", f"world files are capped at {MAX_FILE_BYTES} bytes"
        )
    try:
        data = json.loads(text, parse_constant=_JsonConstant)
    except UnicodeDecodeError as error:
        raise WorldError(
            source, "<file>", "undecodable bytes", f"expected UTF-8 JSON ({error.reason})"
        ) from error
    except json.JSONDecodeError as error:
        raise WorldError(
            source, f"line {error.lineno} column {error.colno}", error.msg, "expected valid JSON"
        ) from error
    except (ValueError, RecursionError) as error:  # e.g. integers past Python's digit cap
        raise WorldError(source, "<file>", str(error)[:60], "expected valid JSON") from error
    return parse_world(data, source)


class _JsonConstant(float):
    """A ``NaN`` / ``Infinity`` literal from the JSON text; shows as written."""

    literal: str

    def __new__(cls, name: str) -> _JsonConstant:
        number = super().__new__(cls, name)
        number.literal = name
        return number

    def __repr__(self) -> str:
        return self.literal


def dumps_world(world: World) -> str:
    """The world as indented v1 JSON text."""
    return json.dumps(world_to_dict(world), indent=2) + "\n"


def world_path(name_or_path: str | Path) -> Path:
    """Resolve a world argument: an existing path, or the name of a shipped world.

    Raises:
        WorldError: when neither a file nor a shipped world has that name.
    """
    path = Path(name_or_path)
    if path.is_file():
        return path
    stem = path.name.removesuffix(".json")
    shipped = _worlds_dir() / f"{stem}.json"
    if path.suffix != ".json" and "/" not in str(name_or_path) and shipped.is_file():
        return shipped
    raise WorldError(
        str(name_or_path),
        "<file>",
        str(name_or_path),
        f"no such file, and no shipped world of that name (shipped: {', '.join(shipped_worlds())})",
    )


def shipped_worlds() -> list[str]:
    """Names of the worlds that ship with cdviz."""
    return sorted(p.stem for p in _worlds_dir().glob("*.json"))


def world_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of world format v1, shipped as package data.

    The schema states the structure (fields, types, enums, caps); the geometric
    rules (simple polygons, start and goal free of fixed obstacles) are only
    checked by :func:`parse_world`.
    """
    text = resources.files("cdviz.schema").joinpath("world.schema.json").read_text("utf-8")
    schema: dict[str, Any] = json.loads(text)
    return schema


def _worlds_dir() -> Path:
    """Where the shipped worlds are: installed beside the package, else the checkout's worlds/.

    A wheel installs worlds/ as ``cdviz/worlds`` (see pyproject); an editable
    install leaves them at the top of the checkout.
    """
    package = Path(__file__).resolve().parent
    installed = package / "worlds"
    return installed if installed.is_dir() else package.parent / "worlds"


def load_world(name_or_path: str | Path) -> World:
    """Load and validate a world from a file path or a shipped world's name.

    Raises:
        WorldError: the file is missing, unreadable, too large or not a valid world.
    """
    path = world_path(name_or_path)
    source = str(name_or_path)
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise WorldError(
                source,
                "<file>",
                f"{size} bytes",
                f"world files are capped at {MAX_FILE_BYTES} bytes",
            )
        text = path.read_bytes()
    except OSError as error:
        raise WorldError(
            source, "<file>", error.strerror or str(error), "expected a readable file"
        ) from error
    return loads_world(text, source)


def save_world(world: World, path: str | Path) -> None:
    """Write the world as v1 JSON."""
    Path(path).write_text(dumps_world(world))


__all__ = [
    "FORMAT",
    "MAX_COORDINATE",
    "MAX_FILE_BYTES",
    "MAX_OBSTACLES",
    "MAX_POLYGON_VERTICES",
    "MIN_POLYGON_AREA",
    "MODELS",
    "MOTIONS",
    "OBJECTIVES",
    "SHAPE_TYPES",
    "VERSION",
    "Box",
    "Circle",
    "Obstacle",
    "PlannerSettings",
    "Polygon",
    "Pose",
    "Robot",
    "Shape",
    "World",
    "check_world",
    "dumps_world",
    "load_world",
    "loads_world",
    "parse_world",
    "save_world",
    "shipped_worlds",
    "validate_world",
    "world_path",
    "world_schema",
    "world_to_dict",
]
