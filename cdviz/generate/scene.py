"""Building blocks of generated worlds: random shapes and a :class:`Scene` that places them.

A scene places obstacles apart (``GAP``), inside the bounds and clear of the
robot at start and goal; curtains span the corridor wall to wall with gaps
narrower than the robot.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from shapely.geometry import Point
from shapely.geometry import Polygon as ShapelyPolygon

from cdviz.generate.checks import SLACK, enclosing_disk, inscribed_disk
from cdviz.geometry import footprint
from cdviz.world import (
    Box,
    Circle,
    Obstacle,
    Polygon,
    Robot,
    Shape,
)

GAP = 0.03
"""Smallest clearance between generated obstacles, and between them and the bounds [m]."""
DIGITS = 3
"""Decimals kept in generated coordinates (mm), so files are short and exact."""


def to_mm(value: float) -> float:
    """A coordinate rounded to ``DIGITS`` decimals (mm)."""
    return round(float(value), DIGITS)


def _scaled(shape: Shape, s: float) -> Shape:
    if isinstance(shape, Circle):
        return Circle(radius=to_mm(shape.radius * s))
    if isinstance(shape, Box):
        return Box(size=(to_mm(shape.size[0] * s), to_mm(shape.size[1] * s)))
    return Polygon(vertices=tuple((to_mm(x * s), to_mm(y * s)) for x, y in shape.vertices))


def random_circle(rng: np.random.Generator, lo: float = 0.3, hi: float = 0.7) -> Shape:
    return Circle(radius=to_mm(rng.uniform(lo, hi)))


def random_box(rng: np.random.Generator, lo: float = 0.4, hi: float = 1.2) -> Shape:
    return Box(size=(to_mm(rng.uniform(lo, hi)), to_mm(rng.uniform(lo, hi))))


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
            (to_mm(r * math.cos(a)), to_mm(r * math.sin(a)))
            for r, a in zip(radii, angles, strict=True)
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
    blocked: bool = True
    """The route claim this world must keep (:meth:`cdviz.generate.Family.blocked_at`);
    a builder whose layout depends on it (``remove``) reads it."""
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
        pose3 = (to_mm(pose[0]), to_mm(pose[1]), to_mm(pose[2]))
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
            size = (thickness, to_mm(b - a))
            self.add(name, Box(size=size), (x, (a + b) / 2, 0.0), check=False, movable=False)
        return to_mm(low), to_mm(high)


__all__ = [
    "DIGITS",
    "GAP",
    "Scene",
    "ShapeMaker",
    "random_box",
    "random_circle",
    "random_mixed",
    "random_polygon",
    "to_mm",
]
