"""The world families: each a builder of a :class:`cdviz.generate.scene.Scene` and a route claim."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cdviz.generate.checks import SLACK, enclosing_disk
from cdviz.generate.scene import (
    GAP,
    Scene,
    ShapeMaker,
    random_box,
    random_circle,
    random_mixed,
    to_mm,
)
from cdviz.world import (
    Box,
    Circle,
    Polygon,
    Shape,
)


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
    open_every: int = 0
    """When > 0, world ``k`` with ``k % open_every == open_every - 1`` claims the
    opposite of ``blocked`` (a blocked family then has a free route there)."""

    def blocked_at(self, index: int) -> bool:
        """The route claim of world ``index``: True for blocked, False for a free route."""
        if self.open_every > 0 and index % self.open_every == self.open_every - 1:
            return not self.blocked
        return self.blocked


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
                "door",
                Circle(radius=to_mm(width / 2 - GAP)),
                (x, (low + high) / 2, 0.0),
                check=False,
            )
        else:
            size = (to_mm(scene.rng.uniform(0.4, 0.8)), to_mm(width - 2 * GAP))
            scene.add("door", Box(size=size), (x, (low + high) / 2, 0.0), check=False)
    scene.scatter(scene.budget, random_mixed)


def _rooms(scene: Scene) -> None:
    furniture = ((1.6, 0.8), (1.2, 0.7), (0.9, 0.9), (2.0, 0.9), (0.6, 1.4))
    for x, low, high in _walls(scene):
        # A heavy piece just past the doorway, wider than it: nothing squeezes between.
        side = 1 if scene.rng.uniform() < 0.5 else -1
        length = to_mm(high - low + 0.8)
        cx = x + side * (0.15 + GAP + 0.3)
        weight = to_mm(scene.rng.uniform(2.0, 5.0))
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
        length = to_mm(high - GAP - hinge_y)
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
        size = (to_mm(scene.rng.uniform(0.3, 0.6)), to_mm(high - low - 2 * GAP))
        scene.add(
            "slider", Box(size=size), (x, (low + high) / 2, 0.0), check=False, motion="translate"
        )
    scene.scatter(scene.budget, random_box, motion="translate")


def _bounded(scene: Scene) -> None:
    def bound(shape: Shape) -> float:
        # 0.8 to 2 times the obstacle's reach: some bounds bind, most leave a way out.
        return to_mm(scene.rng.uniform(0.8, 2.0) * shape.extent)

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


REMOVE_ROWS = (5, 6, 7)
"""Rows of cells across the corridor in the ``remove`` family (one drawn per world)."""
REMOVE_WEIGHTS = (1.0, 1.0, 2.0, 3.0)
"""Weights a box of a mixed-weight ``remove`` world is drawn from."""
PILLAR_CHANCE = 0.06
"""Chance that a cell of a ``remove`` world holds a fixed pillar instead of a box."""


def _removal_grid(scene: Scene) -> None:
    """The classic grid MCR: square cells wall to wall, each a removable box, a few empty.

    Cells are ``pitch`` apart with ``GAP`` plus a few mm between boxes, far narrower
    than any robot, so only empty cells let it through. Two dead-end passages of empty
    cells run in from the start and goal sides; a world that claims a free route
    (``scene.blocked`` False) also gets one passage carved from the first column to the
    last. Weights are all 1 or drawn from ``REMOVE_WEIGHTS``; a few cells hold fixed
    pillars. The generator's route checks keep the claim (a dead end that happens to
    meet the other is redrawn).
    """
    rng = scene.rng
    xmin, ymin, xmax, ymax = scene.bounds
    rows = int(rng.choice(REMOVE_ROWS))
    pitch = (ymax - ymin - GAP) / rows
    side = to_mm(pitch - GAP - 0.004)  # the extra 4 mm survive rounding to mm
    _, reach = enclosing_disk(scene.robot.shape)
    keep = reach + 0.35 + GAP  # Scene.keep_clear's radius, and a gap
    x_lo, x_hi = scene.robot.start[0] + keep, scene.robot.goal[0] - keep
    cols = min(int((x_hi - x_lo) // pitch), scene.budget // rows)
    if cols < 1:
        return  # no room (or budget) for one column: the route check refuses the world
    x0 = x_lo + (x_hi - x_lo - cols * pitch) / 2
    empty: set[tuple[int, int]] = set()
    if not scene.blocked:
        empty |= _passage(rng, rows, cols, 0, cols - 1)
    # Dead ends from either side, a third of the way in at most.
    empty |= _passage(rng, rows, cols, 0, int(rng.integers(0, max(1, cols // 3))))
    empty |= _passage(rng, rows, cols, cols - 1, cols - 1 - int(rng.integers(0, max(1, cols // 3))))
    mixed = bool(rng.uniform() < 0.5)
    for j in range(cols):
        for i in range(rows):
            if (i, j) in empty:
                continue
            centre = (x0 + (j + 0.5) * pitch, ymin + GAP / 2 + (i + 0.5) * pitch, 0.0)
            if rng.uniform() < PILLAR_CHANCE:
                scene.add("pillar", Box(size=(side, side)), centre, movable=False)
                continue
            weight = float(rng.choice(REMOVE_WEIGHTS)) if mixed else 1.0
            scene.add("box", Box(size=(side, side)), centre, motion="remove", weight=weight)


def _passage(
    rng: np.random.Generator, rows: int, cols: int, first: int, last: int
) -> set[tuple[int, int]]:
    """Cells (row, column) of a 4-connected walk from column ``first`` to column ``last``.

    The walk starts in a random row and steps one column towards ``last`` at a time;
    before a step it climbs or descends one row, each with chance 1/4.
    """
    i = int(rng.integers(rows))
    cells = {(i, first)}
    step = 1 if last >= first else -1
    for j in range(first, last + step, step):
        target = int(np.clip(i + rng.choice((-1, 0, 0, 1)), 0, rows - 1))
        while i != target:
            i += 1 if target > i else -1
            cells.add((i, j))
        cells.add((i, j))
        if j != last:
            cells.add((i, j + step))
    return cells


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
        Family(
            "remove",
            "classic grid MCR: wall-to-wall cells of removable boxes (motion remove, weights "
            "1, or 1-3 mixed), fixed pillars, dead-end passages; blocked, except worlds "
            "3, 7, 11, ... which have one open passage",
            True,
            _removal_grid,
            60,
            (12.0, 6.0),
            open_every=4,
        ),
    )
}
"""Every family by name."""


__all__ = [
    "FAMILIES",
    "Family",
]
