"""Seeded families of worlds for studies: ``cdviz generate FAMILY --count N --seed S -o DIR``.

Each family builds worlds of one kind (fields of circles, boxes, polygons,
walls with doorways, rooms with heavy furniture, rotate-only doors,
translate-only sliders, displacement bounds, every robot shape and model) in a
corridor, from a :class:`numpy.random.Generator` seeded by (family, seed,
index), so the same seed writes byte-identical files.

Every world is checked before it is written:

- :func:`cdviz.world.validate_world` (start and goal in bounds and clear of
  fixed obstacles, every field in range);
- obstacles are pairwise apart, inside the bounds, and clear of the robot at
  start and goal;
- the family's route claim, with exact shapely geometry (:func:`surely_blocked`,
  :func:`surely_open`): a *blocked* family has no collision-free route among all
  obstacles but one among its fixed obstacles (so moving obstacles is both needed
  and enough); an *open* family has a collision-free route.

A sampled layout that fails a check is redrawn from the same generator, so the
result stays a function of the seed. The route checks are sound, not exact: a
world that passes ``surely_blocked`` has no route, one that passes
``surely_open`` has one.

A ``remove`` family (obstacles the planner may take away) will come with the
removal motion of issue 10: add its builder to :data:`FAMILIES`.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import shapely
from shapely.geometry import Point
from shapely.geometry import Polygon as ShapelyPolygon

from cdviz.errors import CdvizError
from cdviz.geometry import footprint, min_enclosing_circle, transform_points
from cdviz.world import (
    MODELS,
    Box,
    Circle,
    Obstacle,
    Polygon,
    Robot,
    Shape,
    World,
    dumps_world,
    validate_world,
)

DEFAULT_OBSTACLES = 60
"""Cap on obstacles per world unless ``--obstacles`` says otherwise."""
SLACK = 0.01
"""Margin of the route checks that covers shapely's polygonal buffers [m]."""
GAP = 0.03
"""Smallest clearance between generated obstacles, and between them and the bounds [m]."""
ATTEMPTS = 60
"""Layouts drawn per world before the generator gives up."""
DIGITS = 3
"""Decimals kept in generated coordinates (mm), so files are short and exact."""

RobotShape = Literal["circle", "box", "polygon"]
ROBOT_SHAPES: dict[str, Shape] = {
    "circle": Circle(radius=0.3),
    "box": Box(size=(0.6, 0.4)),
    "polygon": Polygon(
        vertices=((-0.3, -0.22), (0.25, -0.22), (0.4, 0.0), (0.25, 0.22), (-0.3, 0.22))
    ),
}
"""Robot footprints by name: a disk, the tutorial's box, an arrow-head pentagon."""
MODEL_LIMITS: dict[str, dict[str, float]] = {
    "omni": {},
    # Per-step increments: 0.2 m per step cannot jump over a 0.12 m door panel plus the robot.
    "dct": {"down": 0.2, "cross": 0.2, "turn": 0.6},
    "unicycle": {"v": 1.5, "w": 3.0},
}
"""Limits per model: the defaults for omni; dct and unicycle tuned to corridor scale."""
COMBOS: tuple[tuple[str, str], ...] = tuple((s, m) for s in ROBOT_SHAPES for m in MODELS)
"""(shape, model) pairs the ``robots`` family cycles through."""


# --------------------------------------------------------------------------- route checks


def inscribed_disk(shape: Shape) -> tuple[np.ndarray, float]:
    """A disk inside a footprint: body-frame centre (2,) and radius [m]."""
    if isinstance(shape, Circle):
        return np.zeros(2), shape.radius
    line = shapely.maximum_inscribed_circle(shape.body_polygon(), 1e-4)
    return np.asarray(line.coords[0]), float(line.length)


def enclosing_disk(shape: Shape) -> tuple[np.ndarray, float]:
    """A disk that holds a footprint at every heading: body-frame centre (2,), radius [m]."""
    if isinstance(shape, Circle):
        return np.zeros(2), shape.radius
    return min_enclosing_circle(np.asarray(shape.body_polygon().exterior.coords[:-1]))


def _free(world: World, obstacles: Iterable[Obstacle], radius: float) -> shapely.Geometry:
    """Where a disk centre of ``radius`` is clear of the bounds and the obstacles."""
    inside = shapely.box(*world.bounds).buffer(-radius, join_style="mitre")
    grown = [footprint(o.shape, o.pose).buffer(radius, quad_segs=16) for o in obstacles]
    return inside.difference(shapely.union_all(grown)) if grown else inside


def _connected(free: shapely.Geometry, a: np.ndarray, b: np.ndarray) -> bool:
    for part in shapely.get_parts(free):
        if part.covers(Point(a)):
            return bool(part.covers(Point(b)))
    return False


def _ends(world: World, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return (
        transform_points(centre, world.robot.start)[0],
        transform_points(centre, world.robot.goal)[0],
    )


def surely_blocked(world: World, obstacles: Iterable[Obstacle] | None = None) -> bool:
    """True only if no collision-free route from start to goal exists among ``obstacles``.

    The robot contains its inscribed disk. The obstacles grown by that radius less
    ``SLACK`` (shapely's buffer lies inside the exact grown shape, so free space is
    over-estimated) and the eroded bounds leave the disk centre's start and goal
    in different parts: even the disk cannot pass.
    """
    centre, r = inscribed_disk(world.robot.shape)
    obstacles = world.obstacles if obstacles is None else obstacles
    return not _connected(_free(world, obstacles, r - SLACK), *_ends(world, centre))


def surely_open(world: World, obstacles: Iterable[Obstacle] | None = None) -> bool:
    """True only if a collision-free route from start to goal exists among ``obstacles``.

    A disk of the robot's enclosing radius plus ``SLACK`` (covering the buffer's
    chords) holds the robot at every heading; if its centre can move from start to
    goal clear of the grown obstacles and inside the eroded bounds, so can the robot.
    """
    centre, r = enclosing_disk(world.robot.shape)
    obstacles = world.obstacles if obstacles is None else obstacles
    return _connected(_free(world, obstacles, r + SLACK), *_ends(world, centre))


def check_generated(world: World, blocked: bool) -> str | None:
    """Why a generated world breaks its family's promise, or None when it keeps it."""
    box = shapely.box(*world.bounds)
    placed = [footprint(o.shape, o.pose) for o in world.obstacles]
    robot_at = [footprint(world.robot.shape, p) for p in (world.robot.start, world.robot.goal)]
    for o, poly in zip(world.obstacles, placed, strict=True):
        if not box.contains(poly):
            return f"obstacle {o.id!r} leaves the bounds"
        if any(poly.intersects(r) for r in robot_at):
            return f"obstacle {o.id!r} overlaps the robot at start or goal"
    tree = shapely.STRtree(placed)
    for i, j in zip(*tree.query(placed, predicate="intersects"), strict=True):
        if i < j:
            return f"obstacles {world.obstacles[i].id!r} and {world.obstacles[j].id!r} overlap"
    if blocked:
        if not surely_blocked(world):
            return "a collision-free route may exist, the family promises none"
        if not surely_open(world, world.fixed):
            return "no route among the fixed obstacles is certain, so moving may not suffice"
    elif not surely_open(world):
        return "no collision-free route is certain, the family promises one"
    return None


# --------------------------------------------------------------------------- building blocks


def _r(value: float) -> float:
    return round(float(value), DIGITS)


def _scaled(shape: Shape, s: float) -> Shape:
    if isinstance(shape, Circle):
        return Circle(radius=_r(shape.radius * s))
    if isinstance(shape, Box):
        return Box(size=(_r(shape.size[0] * s), _r(shape.size[1] * s)))
    return Polygon(vertices=tuple((_r(x * s), _r(y * s)) for x, y in shape.vertices))


def random_circle(rng: np.random.Generator, lo: float = 0.3, hi: float = 0.7) -> Shape:
    return Circle(radius=_r(rng.uniform(lo, hi)))


def random_box(rng: np.random.Generator, lo: float = 0.4, hi: float = 1.2) -> Shape:
    return Box(size=(_r(rng.uniform(lo, hi)), _r(rng.uniform(lo, hi))))


def random_polygon(rng: np.random.Generator, lo: float = 0.35, hi: float = 0.75) -> Shape:
    """A star-shaped polygon (simple by construction: vertices at increasing angles)."""
    n = int(rng.integers(4, 9))
    angles = np.sort(rng.uniform(0, 2 * math.pi, n))
    # Spread the angles so no two vertices nearly coincide (keeps the polygon fat).
    angles = (np.arange(n) + 0.35 * rng.uniform(-1, 1, n)) * 2 * math.pi / n + angles[0]
    radius = rng.uniform(lo, hi)
    radii = radius * rng.uniform(0.55, 1.0, n)
    return Polygon(
        vertices=tuple(
            (_r(r * math.cos(a)), _r(r * math.sin(a))) for r, a in zip(radii, angles, strict=True)
        )
    )


def random_mixed(rng: np.random.Generator) -> Shape:
    kind = int(rng.integers(3))
    return (random_circle, random_box, random_polygon)[kind](rng)


ShapeMaker = Callable[[np.random.Generator], Shape]


@dataclass
class Scene:
    """A world under construction: bounds, robot, obstacles placed so far, the generator."""

    rng: np.random.Generator
    bounds: tuple[float, float, float, float]
    robot: Robot
    budget: int
    """Most obstacles this world may hold."""
    obstacles: list[Obstacle] = dataclasses.field(default_factory=list)
    placed: list[ShapelyPolygon] = dataclasses.field(default_factory=list)

    def __post_init__(self) -> None:
        _, reach = enclosing_disk(self.robot.shape)
        self.keep_clear = [
            Point(p[0], p[1]).buffer(reach + 0.35) for p in (self.robot.start, self.robot.goal)
        ]

    @property
    def full(self) -> bool:
        return len(self.obstacles) >= self.budget

    def fits(self, poly: ShapelyPolygon) -> bool:
        """Inside the bounds by GAP, GAP from every obstacle, clear of start and goal."""
        xmin, ymin, xmax, ymax = self.bounds
        bx = poly.bounds
        if bx[0] < xmin + GAP or bx[1] < ymin + GAP or bx[2] > xmax - GAP or bx[3] > ymax - GAP:
            return False
        if any(poly.intersects(zone) for zone in self.keep_clear):
            return False
        return all(poly.distance(other) >= GAP for other in self.placed)

    def add(
        self,
        prefix: str,
        shape: Shape,
        pose: Sequence[float],
        *,
        check: bool = True,
        **fields: Any,
    ) -> bool:
        """Place an obstacle if it fits (or unconditionally with ``check=False``) and budget allows."""
        if self.full:
            return False
        pose3 = (_r(pose[0]), _r(pose[1]), _r(pose[2]))
        poly = footprint(shape, pose3)
        if check and not self.fits(poly):
            return False
        oid = f"{prefix}{sum(o.id.startswith(prefix) for o in self.obstacles) + 1}"
        self.obstacles.append(Obstacle(id=oid, shape=shape, pose=pose3, **fields))  # type: ignore[arg-type]
        self.placed.append(poly)
        return True

    def scatter(self, n: int, make: ShapeMaker, prefix: str = "o", **fields: Any) -> None:
        """Up to ``n`` obstacles at random free poses (fewer when the corridor fills up)."""
        xmin, ymin, xmax, ymax = self.bounds
        placed = 0
        for _ in range(40 * n):
            if placed >= n or self.full:
                return
            shape = make(self.rng)
            pose = (
                self.rng.uniform(xmin, xmax),
                self.rng.uniform(ymin, ymax),
                self.rng.uniform(-math.pi, math.pi),
            )
            placed += self.add(prefix, shape, pose, **fields)

    def curtain(
        self, x: float, make: ShapeMaker, prefix: str, *, jitter: float = 0.12, **fields: Any
    ) -> None:
        """Obstacles stacked from wall to wall at about ``x``, gaps narrower than the robot.

        Shapes get a random heading, are stacked by their y-extents with gaps
        below the inscribed diameter, then scaled together so the stack spans the
        corridor (the y-extent of a rotated shape scales with it).
        """
        xmin, ymin, xmax, ymax = self.bounds
        _, r_in = inscribed_disk(self.robot.shape)
        gap_hi = max(GAP + 0.01, 1.2 * (r_in - SLACK))
        height = ymax - ymin
        items: list[tuple[Shape, float, float, float]] = []  # shape, theta, lo, extent
        gaps = [self.rng.uniform(GAP + 0.005, gap_hi)]
        total = gaps[0]
        while total < height:
            shape = make(self.rng)
            theta = self.rng.uniform(-0.4, 0.4) if not isinstance(shape, Circle) else 0.0
            b = footprint(shape, (0.0, 0.0, theta)).bounds
            items.append((shape, theta, b[1], b[3] - b[1]))
            gaps.append(self.rng.uniform(GAP + 0.005, gap_hi))
            total += b[3] - b[1] + gaps[-1]
        spans = sum(item[3] for item in items)
        s_all = (height - sum(gaps)) / spans
        if len(items) > 2:  # dropping the last item may need less stretching
            s_less = (height - sum(gaps[:-1])) / (spans - items[-1][3])
            if abs(math.log(s_less)) < abs(math.log(s_all)):
                items, gaps, s_all = items[:-1], gaps[:-1], s_less
        # Shrink a hair more so rounding to mm never closes a gap below GAP.
        s_all *= 1 - 2e-3
        y = ymin + gaps[0]
        for (shape, theta, lo, extent), gap in zip(items, gaps[1:], strict=True):
            placed = _scaled(shape, s_all)
            cx = x + self.rng.uniform(-jitter, jitter)
            self.add(prefix, placed, (cx, y - lo * s_all, theta), check=False, **fields)
            y += extent * s_all + gap

    def wall(self, x: float, door_width: float, thickness: float = 0.3) -> tuple[float, float]:
        """A fixed wall across the corridor at ``x`` with one doorway; returns its (y_low, y_high)."""
        xmin, ymin, xmax, ymax = self.bounds
        low = self.rng.uniform(ymin + 0.6, ymax - 0.6 - door_width)
        high = low + door_width
        for name, (a, b) in (("wall", (ymin + GAP, low)), ("wall", (high, ymax - GAP))):
            size = (thickness, _r(b - a))
            self.add(name, Box(size=size), (x, (a + b) / 2, 0.0), check=False, movable=False)
        return _r(low), _r(high)


# --------------------------------------------------------------------------- families


@dataclass(frozen=True)
class Family:
    """A kind of world: how to build one, and whether it is blocked."""

    name: str
    summary: str
    """One line for ``--help`` and the README."""
    blocked: bool
    """True: no collision-free route, one among the fixed obstacles. False: a free route."""
    build: Callable[[Scene], None]
    obstacles: int
    """Default obstacle count (capped by ``--obstacles``)."""
    size: tuple[float, float] = (14.0, 6.0)
    """Corridor length and width [m]."""


def _door_width(scene: Scene) -> float:
    _, reach = enclosing_disk(scene.robot.shape)
    return 2 * (reach + SLACK) + float(scene.rng.uniform(0.35, 0.7))


def _walls(scene: Scene, count: int = 2) -> list[tuple[float, float, float]]:
    """``count`` fixed walls evenly along the corridor; (x, y_low, y_high) of each doorway."""
    xmin, _, xmax, _ = scene.bounds
    xs = [xmin + (xmax - xmin) * (k + 1) / (count + 1) for k in range(count)]
    return [(x, *scene.wall(x, _door_width(scene))) for x in xs]


def _curtains(scene: Scene, count: int, make: ShapeMaker, prefix: str = "c", **fields: Any):
    xmin, _, xmax, _ = scene.bounds
    for k in range(count):
        scene.curtain(
            xmin + (xmax - xmin) * (k + 1) / (count + 1), make, f"{prefix}{k + 1}-", **fields
        )


def _circles_sparse(scene: Scene) -> None:
    scene.scatter(scene.budget, random_circle)


def _circles_dense(scene: Scene) -> None:
    _curtains(scene, 3, lambda g: random_circle(g, 0.35, 0.7))
    scene.scatter(scene.budget, lambda g: random_circle(g, 0.25, 0.55))


def _boxes(scene: Scene) -> None:
    _curtains(scene, 2, lambda g: random_box(g, 0.5, 1.2), prefix="b")
    scene.scatter(scene.budget, random_box, prefix="b")


def _polygons(scene: Scene) -> None:
    _curtains(scene, 2, random_mixed, prefix="m")
    scene.scatter(scene.budget, random_mixed, prefix="m")


def _doorways(scene: Scene) -> None:
    for x, low, high in _walls(scene):
        width = high - low
        if scene.rng.uniform() < 0.5:
            scene.add(
                "door", Circle(radius=_r(width / 2 - GAP)), (x, (low + high) / 2, 0.0), check=False
            )
        else:
            size = (_r(scene.rng.uniform(0.4, 0.8)), _r(width - 2 * GAP))
            scene.add("door", Box(size=size), (x, (low + high) / 2, 0.0), check=False)
    scene.scatter(scene.budget, random_mixed)


def _rooms(scene: Scene) -> None:
    furniture = ((1.6, 0.8), (1.2, 0.7), (0.9, 0.9), (2.0, 0.9), (0.6, 1.4))
    for x, low, high in _walls(scene):
        # A heavy piece just past the doorway, wider than it: nothing squeezes between.
        side = 1 if scene.rng.uniform() < 0.5 else -1
        length = _r(high - low + 0.8)
        cx = x + side * (0.15 + GAP + 0.3)
        weight = _r(scene.rng.uniform(2.0, 5.0))
        scene.add(
            "heavy",
            Box(size=(0.6, length)),
            (cx, (low + high) / 2, 0.0),
            check=False,
            weight=weight,
        )

    def piece(g: np.random.Generator) -> Shape:
        w, h = furniture[int(g.integers(len(furniture)))]
        return Box(size=(w, h))

    scene.scatter(max(0, scene.budget // 2), piece, prefix="heavy", weight=3.0)
    scene.scatter(scene.budget, lambda g: random_circle(g, 0.2, 0.35), prefix="chair")


def _doors_rotate(scene: Scene) -> None:
    thickness = 0.12
    for x, low, high in _walls(scene):
        # A panel hinged near the lower jamb (its body origin), closing the doorway.
        # The hinge sits half a thickness plus GAP above the jamb, so the panel
        # turned a quarter either way lies clear of the wall.
        hinge_y = low + thickness / 2 + GAP
        length = _r(high - GAP - hinge_y)
        panel = Polygon(
            vertices=(
                (0.0, -thickness / 2),
                (length, -thickness / 2),
                (length, thickness / 2),
                (0.0, thickness / 2),
            )
        )
        hinge = (x, hinge_y, math.pi / 2)
        scene.add("door", panel, hinge, check=False, motion="rotate")
    scene.scatter(scene.budget, lambda g: random_circle(g, 0.25, 0.5))


def _sliders(scene: Scene) -> None:
    for x, low, high in _walls(scene):
        size = (_r(scene.rng.uniform(0.3, 0.6)), _r(high - low - 2 * GAP))
        scene.add(
            "slider", Box(size=size), (x, (low + high) / 2, 0.0), check=False, motion="translate"
        )
    scene.scatter(scene.budget, random_box, motion="translate")


def _bounded(scene: Scene) -> None:
    def bound(shape: Shape) -> float:
        # 0.8 to 2 times the obstacle's reach: some bounds bind, most leave a way out.
        return _r(scene.rng.uniform(0.8, 2.0) * shape.extent)

    xmin, _, xmax, _ = scene.bounds
    for k, x in enumerate((xmin + (xmax - xmin) / 3, xmin + 2 * (xmax - xmin) / 3)):
        before = len(scene.obstacles)
        scene.curtain(x, random_mixed, f"c{k + 1}-")
        for i in range(before, len(scene.obstacles)):
            scene.obstacles[i] = dataclasses.replace(
                scene.obstacles[i], max_displacement=bound(scene.obstacles[i].shape)
            )
    while not scene.full:
        before = len(scene.obstacles)
        scene.scatter(1, random_mixed)
        if len(scene.obstacles) == before:
            break
        last = scene.obstacles[-1]
        scene.obstacles[-1] = dataclasses.replace(last, max_displacement=bound(last.shape))


def _robots(scene: Scene) -> None:
    xmin, _, xmax, _ = scene.bounds
    scene.curtain((xmin + xmax) / 2, lambda g: random_circle(g, 0.35, 0.7), "c1-")
    scene.scatter(scene.budget, random_mixed)


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family(
            "circles-sparse",
            "a few movable circles; a collision-free route exists",
            False,
            _circles_sparse,
            12,
        ),
        Family(
            "circles-dense",
            "three wall-to-wall curtains of circles plus a dense field; blocked",
            True,
            _circles_dense,
            45,
        ),
        Family(
            "boxes", "two curtains of rotated boxes plus a box field; blocked", True, _boxes, 30
        ),
        Family(
            "polygons",
            "curtains and a field of circles, boxes and star polygons; blocked",
            True,
            _polygons,
            30,
        ),
        Family(
            "doorways",
            "two fixed walls, each doorway closed by a movable circle or box; blocked",
            True,
            _doorways,
            14,
        ),
        Family(
            "rooms",
            "three rooms; a heavy piece (weight 2-5) past each doorway, heavy furniture and chairs; blocked",
            True,
            _rooms,
            20,
            (16.0, 8.0),
        ),
        Family(
            "doors-rotate",
            "two fixed walls, each doorway closed by a rotate-only hinged panel; blocked",
            True,
            _doors_rotate,
            10,
        ),
        Family(
            "sliders",
            "two fixed walls, each doorway closed by a translate-only slider; blocked",
            True,
            _sliders,
            12,
        ),
        Family(
            "bounded",
            "curtains and a field in which every obstacle has a max_displacement of 0.8-2 times its reach; blocked",
            True,
            _bounded,
            24,
        ),
        Family(
            "robots",
            "one curtain of circles; world k uses robot shape x model number k mod 9; blocked",
            True,
            _robots,
            12,
        ),
        # "remove": obstacles the planner may take away; comes with issue 10's removal motion.
    )
}
"""Every family by name."""


# --------------------------------------------------------------------------- generate


def _robot(shape: str, model: str, length: float) -> Robot:
    return Robot(
        shape=ROBOT_SHAPES[shape],
        model=model,  # type: ignore[arg-type]
        limits=dict(MODEL_LIMITS[model]),
        start=(1.0, 0.0, 0.0),
        goal=(length - 1.0, 0.0, 0.0),
    )


def generate_world(
    family: str,
    seed: int,
    index: int = 0,
    *,
    obstacles: int | None = None,
    robot: str | None = None,
    model: str | None = None,
) -> World:
    """One world of a family, a pure function of its arguments.

    Args:
        family: a key of :data:`FAMILIES`.
        seed: the study's seed.
        index: which world of the study (0-based).
        obstacles: most obstacles (default: the family's count, at most ``DEFAULT_OBSTACLES``).
        robot: ``circle``, ``box`` or ``polygon`` (default: box; ``robots`` cycles).
        model: ``omni``, ``dct`` or ``unicycle`` (default: omni; ``robots`` cycles).

    Raises:
        CdvizError: an unknown family, shape or model, or no layout kept the
            family's promise in ``ATTEMPTS`` draws.
    """
    if family not in FAMILIES:
        raise CdvizError(f"unknown family {family!r}; families are {', '.join(FAMILIES)}")
    if robot is not None and robot not in ROBOT_SHAPES:
        raise CdvizError(f"unknown robot shape {robot!r}; allowed: {', '.join(ROBOT_SHAPES)}")
    if model is not None and model not in MODELS:
        raise CdvizError(f"unknown model {model!r}; allowed: {', '.join(MODELS)}")
    spec = FAMILIES[family]
    budget = min(spec.obstacles, DEFAULT_OBSTACLES) if obstacles is None else obstacles
    if budget < 0:
        raise CdvizError(f"--obstacles must be >= 0, found {budget}")
    combo = COMBOS[index % len(COMBOS)] if family == "robots" else ("box", "omni")
    shape_name, model_name = robot or combo[0], model or combo[1]
    length, width = spec.size
    bounds = (0.0, -width / 2, length, width / 2)
    # One stream per (family, seed, index): crc32 is stable across runs, unlike hash().
    rng = np.random.default_rng([zlib.crc32(family.encode()), seed, index])
    name = f"{family}-s{seed}-{index:03d}"
    claim = "no collision-free route" if spec.blocked else "a collision-free route exists"
    why = ""
    for _attempt in range(ATTEMPTS):
        scene = Scene(rng, bounds, _robot(shape_name, model_name, length), budget)
        spec.build(scene)
        world = World(
            name=name,
            bounds=bounds,
            robot=scene.robot,
            obstacles=tuple(scene.obstacles),
            description=f"Generated by `cdviz generate {family} --seed {seed}` (world {index}): "
            f"{spec.summary}. Robot {shape_name}, model {model_name}; {claim} "
            f"(checked with shapely).",
        )
        problem = check_generated(world, spec.blocked)
        if problem is None:
            return validate_world(world, name)
        why = problem
    raise CdvizError(
        f"{family}: no layout kept the family's promise in {ATTEMPTS} draws "
        f"(seed {seed}, world {index}; last: {why}); try another --seed or fewer --obstacles"
    )


def generate(
    family: str,
    count: int,
    seed: int,
    out_dir: str | Path,
    **options: object,
) -> list[Path]:
    """Write ``count`` worlds of a family to ``out_dir`` as ``<family>-s<seed>-<k>.json``.

    Returns:
        The files written, in index order.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for index in range(count):
        world = generate_world(family, seed, index, **options)  # type: ignore[arg-type]
        path = out / f"{world.name}.json"
        path.write_text(dumps_world(world))
        paths.append(path)
    return paths


# --------------------------------------------------------------------------- command line


def families_help() -> str:
    """The family list for ``--help`` and the README."""
    lines = [f"  {f.name:<15} {f.summary}" for f in FAMILIES.values()]
    return "families:\n" + "\n".join(lines)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``cdviz generate``."""
    parser = subparsers.add_parser(
        "generate",
        help="write seeded families of world files for studies",
        description="Write COUNT seeded worlds of a family to DIR (same seed, same bytes). "
        "Every world is validated, its obstacles are apart and clear of start and goal, and "
        "its route claim is checked with shapely: 'blocked' families have no collision-free "
        "route but one among their fixed obstacles; open ones have a collision-free route.",
        epilog=families_help()
        + f"\n\nRobots: shapes {', '.join(ROBOT_SHAPES)}; models {', '.join(MODELS)}.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("family", choices=sorted(FAMILIES), metavar="FAMILY", help="see below")
    parser.add_argument("--count", type=int, default=10, help="worlds to write (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the family (default 0)")
    parser.add_argument("-o", "--out", required=True, metavar="DIR", help="output directory")
    parser.add_argument(
        "--obstacles",
        type=int,
        metavar="N",
        help=f"most obstacles per world (default: the family's, <= {DEFAULT_OBSTACLES})",
    )
    parser.add_argument("--robot", choices=sorted(ROBOT_SHAPES), help="robot shape (default box)")
    parser.add_argument("--model", choices=MODELS, help="robot model (default omni)")
    parser.set_defaults(func=run_cli)


def run_cli(args: argparse.Namespace) -> int:
    """``cdviz generate``: write the worlds, print one line per file."""
    if args.count < 0:
        raise CdvizError(f"--count must be >= 0, found {args.count}")
    paths = generate(
        args.family,
        args.count,
        args.seed,
        args.out,
        obstacles=args.obstacles,
        robot=args.robot,
        model=args.model,
    )
    for path in paths:
        print(path)
    return 0


__all__ = [
    "COMBOS",
    "FAMILIES",
    "ROBOT_SHAPES",
    "Family",
    "add_parser",
    "check_generated",
    "generate",
    "generate_world",
    "surely_blocked",
    "surely_open",
]
