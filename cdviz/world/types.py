"""The world's types: shapes, robot, obstacles, planner settings and the world (frozen).

A world holds the bounds, the robot (shape, model, start, goal), the obstacles
and optional planner settings. Metres and radians everywhere. A pose
``(x, y, theta)`` places a shape's body frame in the world:
``world point = R(theta) @ p + (x, y)``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, TypeAlias

import shapely
from shapely.geometry import Polygon as ShapelyPolygon

from cdviz.tolerances import CIRCLE_SEGMENTS
from cdviz.world.rules import DT_RANGE, HORIZON_RANGE, MAX_WEIGHT, Reader

Pose: TypeAlias = tuple[float, float, float]
Objective: TypeAlias = Literal["mcd", "mcr", "shortest"]
"""What the overlap stage minimises: displacement, obstacle count, or nothing (shortest path)."""
Model: TypeAlias = Literal["omni", "dct", "unicycle"]
"""Robot motion models (:mod:`cdviz.dynamics`)."""
Motion: TypeAlias = Literal["rigid", "translate", "rotate", "remove"]
"""How a movable obstacle may be displaced: pushed (``rigid``, ``translate``, ``rotate``) or
lifted away entirely (``remove``, the classic minimum constraint removal)."""
OBJECTIVES: tuple[Objective, ...] = ("mcd", "mcr", "shortest")
MODELS: tuple[Model, ...] = ("omni", "dct", "unicycle")
MOTIONS: tuple[Motion, ...] = ("rigid", "translate", "rotate", "remove")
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
    """How it may move: ``rigid`` (translate and rotate), ``translate``, ``rotate``, or
    ``remove`` (lifted away entirely if the path needs it: no room needed, never pushed or
    turned; it costs its ``weight``). Ignored for fixed obstacles."""
    weight: float = 1.0
    """Difficulty of moving it; multiplies M_i in the overlap stage (> 0). For MCD a
    removal costs as much as a push of ``weight`` metres (:func:`cdviz.result.mcd_cost`)."""
    max_displacement: float | None = None
    """Largest distance its pose origin may move [m]; None for no bound. Must be None
    for ``motion="remove"`` (a removal is not a distance)."""

    @property
    def removable(self) -> bool:
        """Whether the planner may lift it away (movable, ``motion="remove"``)."""
        return self.movable and self.motion == "remove"

    @property
    def turns_in_place(self) -> bool:
        """Whether the planner may move it only by turning it in place (movable,
        ``motion="rotate"``, not a circle: turning a disk about its centre moves nothing)."""
        return self.movable and self.motion == "rotate" and not isinstance(self.shape, Circle)

    def move_problems(self, distance: float, turn: float) -> list[str]:
        """What a move of its pose origin by ``distance`` [m], turning by ``turn`` [rad],
        breaks of its ``motion`` and ``max_displacement`` (empty: allowed). A removal is
        not a move: it is checked apart."""
        problems: list[str] = []
        if self.motion == "remove":
            problems.append(
                f"obstacle {self.id!r} may only be removed (motion 'remove') but was moved"
            )
        if self.motion == "translate" and turn > 1e-9:
            problems.append(f"obstacle {self.id!r} may only translate but turned {turn:.3g} rad")
        if self.motion == "rotate" and distance > 1e-9:
            problems.append(f"obstacle {self.id!r} may only rotate but moved {distance:.3g} m")
        if self.max_displacement is not None and distance > self.max_displacement + 1e-9:
            problems.append(
                f"obstacle {self.id!r} moved {distance:.3f} m, more than its "
                f"max_displacement {self.max_displacement:g} m"
            )
        return problems


SETTINGS_SOURCE = "<settings>"
"""What errors call planner settings built in Python (not read from a file)."""


@dataclass(frozen=True)
class PlannerSettings:
    """Weights and horizon of the two-stage planner (the paper's notation).

    Checked on construction by the rules of the world file's ``planner`` block
    (see :meth:`read`), so ``PlannerSettings(horizon="21")`` raises
    :class:`cdviz.errors.WorldError` with source ``<settings>``, naming the field,
    the value and the allowed range. Integral floats (``horizon=21.0``) and
    integer weights (``dt=1``) are stored as int and float respectively.
    """

    objective: Objective = "mcd"
    """``mcd`` (minimum displacement), ``mcr`` (fewest obstacles) or ``shortest``."""
    horizon: int = 21
    """MPC look-ahead L [steps], in ``HORIZON_RANGE`` (2 to 200)."""
    dt: float = 0.1
    """MPC step [s], in ``DT_RANGE`` (0.001 to 10 s)."""
    M_x: float = 0.5
    """Weight of the state term, in [0, ``MAX_WEIGHT``]."""
    M_i: float = 0.5
    """Weight of the overlap term (times each obstacle's weight), in [0, ``MAX_WEIGHT``]."""
    M_u: float = 0.1
    """Weight of the control term, in [0, ``MAX_WEIGHT``]."""
    M_g: float = 10.0
    """Weight of the terminal goal term, in [0, ``MAX_WEIGHT``]."""

    def __post_init__(self) -> None:
        given = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        checked = _checked_settings(Reader(SETTINGS_SOURCE), given, "")
        for name, value in checked.items():
            if type(value) is not type(given[name]):  # 21.0 -> 21, 1 -> 1.0
                object.__setattr__(self, name, value)

    @classmethod
    def read(cls, r: Reader, data: Mapping[str, object], prefix: str) -> PlannerSettings:
        """Settings from a JSON object whose missing fields take the defaults.

        Args:
            r: the reader, which names the source in errors.
            data: field name -> JSON value (unknown names already refused).
            prefix: the field path before each name, e.g. ``"planner."``.

        Raises:
            WorldError: naming ``prefix + field``, the value and the allowed range.
        """
        defaults = {f.name: f.default for f in dataclasses.fields(cls)}
        return cls(**_checked_settings(r, {**defaults, **data}, prefix))


def _checked_settings(r: Reader, data: Mapping[str, object], prefix: str) -> dict[str, Any]:
    """Each planner setting checked against its rule (the one rule set for files and the API)."""
    low, high = HORIZON_RANGE
    checked: dict[str, Any] = {
        "objective": r.choice(data["objective"], f"{prefix}objective", OBJECTIVES),
        "horizon": r.integer(data["horizon"], f"{prefix}horizon", low, high),
        "dt": r.in_range(data["dt"], f"{prefix}dt", *DT_RANGE, " s"),
    }
    for name in ("M_x", "M_i", "M_u", "M_g"):
        checked[name] = r.in_range(data[name], f"{prefix}{name}", 0.0, MAX_WEIGHT)
    return checked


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

    def with_fixed(self, ids: Iterable[str]) -> World:
        """A copy with the obstacles ``ids`` made fixed (a planner holds them where they are)."""
        held = frozenset(ids)
        return dataclasses.replace(
            self,
            obstacles=tuple(
                dataclasses.replace(o, movable=False) if o.id in held else o for o in self.obstacles
            ),
        )
