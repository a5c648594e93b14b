"""Write the shipped worlds (worlds/*.json) from seeded, reviewable recipes.

The paper publishes no coordinates, so every world here is a reconstruction of
the character of a scene it shows; each world's ``description`` says what it
reconstructs. The recipes are deterministic (fixed seeds, rounded coordinates),
so running this again writes byte-identical files.

    python tools/make_worlds.py             # rewrite worlds/*.json
    python tools/make_worlds.py --check     # exit 1 if a file differs from its recipe
    python tools/make_worlds.py --report    # print counts that characterise each world
    python tools/make_worlds.py --png DIR   # draw each world (needs matplotlib)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon as ShapelyPolygon

from cdviz.geometry import footprint
from cdviz.world import World, parse_world

WORLDS_DIR = Path(__file__).resolve().parent.parent / "worlds"
DIGITS = 3
"""Coordinates are rounded to mm so the files stay readable and stable."""

Json = dict[str, Any]

# --------------------------------------------------------------------------- building blocks


def _r(value: float) -> float:
    return round(float(value), DIGITS) + 0.0  # + 0.0 turns -0.0 into 0.0


def circle(radius: float) -> Json:
    return {"type": "circle", "radius": _r(radius)}


def box(width: float, height: float) -> Json:
    return {"type": "box", "size": [_r(width), _r(height)]}


def polygon(vertices: Sequence[Sequence[float]]) -> Json:
    return {"type": "polygon", "vertices": [[_r(x), _r(y)] for x, y in vertices]}


def regular(count: int, radius: float, phase: float = 0.0) -> Json:
    """A regular polygon with ``count`` corners on a circle of ``radius``."""
    return polygon(
        [
            (
                radius * math.cos(phase + 2 * math.pi * k / count),
                radius * math.sin(phase + 2 * math.pi * k / count),
            )
            for k in range(count)
        ]
    )


def obstacle(
    oid: str,
    shape: Json,
    x: float,
    y: float,
    theta: float = 0.0,
    *,
    movable: bool = True,
    weight: float = 1.0,
) -> Json:
    return {
        "id": oid,
        "shape": shape,
        "pose": [_r(x), _r(y), _r(theta)],
        "movable": movable,
        "motion": "rigid",
        "weight": weight,
        "max_displacement": None,
    }


def planner(
    objective: str = "mcd",
    *,
    horizon: int = 21,
    dt: float = 0.1,
    M_x: float = 0.5,
    M_i: float = 0.7,
    M_u: float = 0.1,
    M_g: float = 10.0,
) -> Json:
    return {
        "objective": objective,
        "horizon": horizon,
        "dt": dt,
        "M_x": M_x,
        "M_i": M_i,
        "M_u": M_u,
        "M_g": M_g,
    }


def world(
    name: str,
    description: str,
    bounds: Sequence[float],
    robot: Json,
    obstacles: list[Json],
    planner_block: Json,
) -> Json:
    return {
        "format": "cdviz.world",
        "version": 1,
        "name": name,
        "description": description,
        "bounds": [_r(b) for b in bounds],
        "robot": robot,
        "obstacles": obstacles,
        "planner": planner_block,
    }


def shape_geometry(shape: Json, pose: Sequence[float]) -> ShapelyPolygon:
    """The exact footprint cdviz uses for a JSON shape at a pose."""
    probe = parse_world(
        {
            "format": "cdviz.world",
            "version": 1,
            "bounds": [-1e3, -1e3, 1e3, 1e3],
            "robot": {
                "shape": {"type": "circle", "radius": 0.01},
                "start": [999, 999, 0],
                "goal": [999, 999, 0],
            },
            "obstacles": [{"id": "probe", "shape": shape, "pose": [0, 0, 0]}],
        },
        "<probe>",
    )
    return footprint(probe.obstacles[0].shape, pose)


def slide_to_gap(
    shape: Json,
    at: Callable[[float], tuple[float, float, float]],
    others: Sequence[ShapelyPolygon],
    gap: float,
    hi: float = 20.0,
) -> tuple[float, float, float]:
    """The pose ``at(s)``, s in [0, hi], whose distance to ``others`` is ``gap`` [m].

    ``at(s)`` must move the shape away from ``others`` as s grows; a bisection
    finds the s where the clearance equals ``gap`` (to 0.1 mm).
    """
    union = shapely.union_all(list(others))
    lo = 0.0
    if shape_geometry(shape, at(hi)).distance(union) < gap:
        raise ValueError("slide_to_gap: no clearance even at s = hi")
    for _ in range(60):
        mid = (lo + hi) / 2
        if shape_geometry(shape, at(mid)).distance(union) < gap:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-4:
            break
    return at(hi)


# --------------------------------------------------------------------------- robots

L_ROBOT = polygon(
    # Arms 1.0 m long and 0.3 m wide; the body origin sits near the L's centroid.
    [(-0.35, -0.35), (0.65, -0.35), (0.65, -0.05), (-0.05, -0.05), (-0.05, 0.65), (-0.35, 0.65)]
)


# --------------------------------------------------------------------------- abcd


def abcd_obstacles(seed: int = 1) -> list[Json]:
    """53 circles: five curtains from wall to wall, plus free-standing circles in the pockets.

    Each curtain is a chain of circles with gaps of at most 0.27 m (a 0.35 m
    disk cannot pass, so neither can the L robot, whose inscribed disk is 0.35 m
    across). Where the straight line y = 0 crosses a curtain, the chain is two
    circles (r 0.7-0.85) side by side, and the circles above and below come
    within 0.27 m of both: crossing there costs two obstacles. Away from the line, one circle
    (r 0.5-0.9) opens a curtain. One small circle stands on the line in each
    pocket between curtains, and two more stand out in the pockets' outer
    parts, so the straight path meets at least 14 obstacles while a route that
    leaves the line needs 5.
    """
    rng = np.random.default_rng(seed)
    top, bottom = 5.0, -5.0
    out: list[Json] = []
    centres_x: list[float] = []
    for k in range(5):
        xc = 4.3 + 5.35 * k + rng.uniform(-0.2, 0.2)
        centres_x.append(xc)
        yc = rng.uniform(-0.12, 0.12)
        rb1, rb2 = rng.uniform(0.7, 0.85, size=2)
        g = rng.uniform(0.08, 0.16)
        pair = [(xc - rb1 - g / 2, yc, rb1), (xc + rb2 + g / 2, yc, rb2)]
        circles = list(pair)
        for side, wall in ((1, top), (-1, bottom)):
            slope = rng.uniform(-0.12, 0.12)
            # The first chain circle sits over the pair, 0.08-0.14 m from the nearer one.
            ra = rng.uniform(0.75, 0.9)
            xa = xc + rng.uniform(-0.15, 0.15)
            t = rng.uniform(0.08, 0.14)
            ya = yc + side * max(
                math.sqrt((ra + rb + t) ** 2 - (xa - xb) ** 2) for xb, _, rb in pair
            )
            chain = [(xa, ya, ra)]
            # Then circles out to the wall, radii scaled to close the remaining height.
            remaining = abs(wall - ya) - ra
            n = max(1, round(remaining / 1.3))
            gaps = rng.uniform(0.08, 0.18, size=n)
            wall_gap = rng.uniform(0.06, 0.14)
            raw = rng.uniform(0.5, 0.75, size=n)
            scale = (remaining - wall_gap - gaps.sum()) / (2 * raw.sum())
            radii = np.clip(raw * scale, 0.5, 1.0)
            for r, gap in zip(radii, gaps, strict=True):
                xp, yp, rp = chain[-1]
                x = xa + slope * (len(chain)) + rng.uniform(-0.08, 0.08)
                dy = math.sqrt((rp + r + gap) ** 2 - (x - xp) ** 2)
                chain.append((x, yp + side * dy, r))
            circles.extend(chain)
        names = ["b1", "b2", "n1", "n2", "n3", "s1", "s2", "s3"]
        for name, (x, y, r) in zip(names, circles, strict=True):
            out.append(obstacle(f"c{k + 1}-{name}", circle(r), x, y))
    # Free-standing circles in the four pockets between curtains.
    for k in range(4):
        xm = (centres_x[k] + centres_x[k + 1]) / 2
        out.append(
            obstacle(
                f"p{k + 1}-mid",
                circle(rng.uniform(0.5, 0.6)),
                xm + rng.uniform(-0.15, 0.15),
                rng.uniform(-0.2, 0.2),
            )
        )
        for side, tag in ((1, "n"), (-1, "s")):
            out.append(
                obstacle(
                    f"p{k + 1}-{tag}",
                    circle(rng.uniform(0.5, 0.75)),
                    xm + rng.uniform(-0.4, 0.4),
                    side * rng.uniform(3.1, 3.5),
                )
            )
    out.append(obstacle("goal-n", circle(0.6), 28.3, 3.4))
    return out


ABCD_NOTE = (
    "Reconstruction: the paper publishes no coordinates for its ABCD domain, so this scene "
    "rebuilds its character: 53 movable circles (r 0.5-1.0 m) that do not overlap, in five "
    "curtains from wall to wall, with free-standing circles between them. Every "
    "collision-free route is blocked. The straight path meets at least 14 circles (two side "
    "by side where it crosses each curtain, one standing in each pocket between curtains); "
    "a route that leaves the line opens each curtain with one circle (5 in all), or grazes "
    "the gaps between two. "
)


def make_abcd() -> Json:
    robot = {
        "shape": L_ROBOT,
        "model": "omni",
        "start": [1.0, 0.0, 0.0],
        "goal": [29.0, 0.0, 0.0],
    }
    return world(
        "abcd",
        ABCD_NOTE + "Robot: the L-shaped robot (arms 1.0 m x 0.3 m), omnidirectional, the paper's "
        "limits |u|, |v|, |w| <= 2.5; planner weights as in the paper's evaluation (L = 21, "
        "dt 0.1 s, M_i 0.7, M_u 0.1, M_g 10).",
        [0.0, -5.0, 30.0, 5.0],
        robot,
        abcd_obstacles(),
        planner("mcd", M_x=0.5, M_i=0.7),
    )


def make_abcd_disk() -> Json:
    robot = {
        "shape": circle(0.5),
        "model": "dct",
        "limits": {"down": 0.35, "cross": 0.35, "turn": 0.8},
        "start": [1.0, 0.0, 0.0],
        "goal": [29.0, 0.0, 0.0],
    }
    return world(
        "abcd-disk",
        ABCD_NOTE + "Robot: a disk (r 0.5 m) with the paper's down-range / cross-range / turn "
        "model, as in its 13-versus-8-obstacle example. The paper's bounds of 1.5 m per step "
        "would let one step jump clean over a 1 m circle, and the planner checks overlap only "
        "at the steps, so the limits here are 0.35 m per step (less than the smallest circle's "
        "radius, so no step skips an obstacle) and 0.8 rad per step.",
        [0.0, -5.0, 30.0, 5.0],
        robot,
        abcd_obstacles(),
        planner("mcd", M_x=0.5, M_i=0.7),
    )


# --------------------------------------------------------------------------- roomba


def make_roomba() -> Json:
    fixed = {"movable": False}
    obstacles = [
        # The start nook, top left: a shelf down from the top wall, a dresser out from the
        # left wall, and the armchair between them, across the straight way out.
        obstacle("shelf", box(0.35, 1.0), 2.025, 4.45, **fixed),
        obstacle("dresser", box(1.3, 0.5), 0.7, 3.1, **fixed),
        obstacle("armchair", box(0.8, 0.8), 1.8, 3.45),
        # The dock's corner, bottom right: a wardrobe up from the bottom wall, a TV stand
        # out from the right wall, and a round ottoman in the opening between them.
        obstacle("wardrobe", box(0.5, 0.9), 4.05, 0.5, **fixed),
        obstacle("tv-stand", box(1.0, 0.4), 5.45, 1.75, **fixed),
        obstacle("ottoman", circle(0.38), 4.625, 1.25),
        # The sofa, an L along the right wall (heavy: fixed).
        obstacle(
            "sofa",
            polygon(
                [
                    (-0.45, -1.0),
                    (0.45, -1.0),
                    (0.45, 1.0),
                    (-0.45, 1.0),
                    (-0.45, 0.4),
                    (-1.35, 0.4),
                    (-1.35, -0.3),
                    (-0.45, -0.3),
                ]
            ),
            5.5,
            3.6,
            **fixed,
        ),
        obstacle("coffee-table", box(0.9, 0.5), 3.4, 3.45, 0.1),
        obstacle("plant", circle(0.22), 2.9, 4.6),
        obstacle("basket", box(0.45, 0.35), 3.2, 2.3, 0.4),
        # A dining table with four chairs in the lower left of the room.
        obstacle("table", box(1.2, 0.8), 1.6, 1.25),
        obstacle("chair-1", box(0.42, 0.42), 1.3, 2.0, 0.15),
        obstacle("chair-2", box(0.42, 0.42), 2.0, 0.48, -0.1),
        obstacle("chair-3", box(0.42, 0.42), 0.65, 1.1, 0.2),
        obstacle("chair-4", box(0.42, 0.42), 2.55, 1.35, -0.25),
        obstacle("side-table", regular(6, 0.25), 3.1, 0.45),
    ]
    robot = {
        "shape": circle(0.17),
        "model": "unicycle",
        "start": [0.45, 4.55, -0.68],
        "goal": [5.6, 0.4, -0.68],
    }
    return world(
        "roomba",
        "Reconstruction of the paper's Roomba scene (it publishes no coordinates): a 6 x 5 m "
        "living room with furniture as boxes and polygons; the heavy pieces (shelf, dresser, "
        "wardrobe, TV stand, L-shaped sofa) are fixed. A Roomba (r 0.17 m) starts in the nook at the top "
        "left, closed by the armchair, and its charging station is in the bottom-right corner "
        "behind the ottoman, so two obstacles must move (the paper's 2-obstacle solution). "
        "Model: unicycle, because a Roomba is a differential drive and cannot move sideways as "
        "the dct model's cross-range control would let it; 0.5 m/s and 4 rad/s are a Roomba's "
        "own limits. The planner step is 0.2 s so the 21-step horizon looks 2 m ahead.",
        [0.0, 0.0, 6.0, 5.0],
        robot,
        obstacles,
        planner("mcd", dt=0.2, M_x=0.5, M_i=0.7),
    )


# --------------------------------------------------------------------------- world19

SHAPES19: dict[str, Json] = {
    "L": polygon([(-0.8, -0.8), (0.8, -0.8), (0.8, -0.3), (-0.3, -0.3), (-0.3, 0.8), (-0.8, 0.8)]),
    "T": polygon(
        [
            (-0.9, 0.35),
            (-0.9, 0.75),
            (0.9, 0.75),
            (0.9, 0.35),
            (0.2, 0.35),
            (0.2, -0.8),
            (-0.2, -0.8),
            (-0.2, 0.35),
        ]
    ),
    "U": polygon(
        [
            (-0.8, -0.6),
            (0.8, -0.6),
            (0.8, 0.7),
            (0.4, 0.7),
            (0.4, -0.2),
            (-0.4, -0.2),
            (-0.4, 0.7),
            (-0.8, 0.7),
        ]
    ),
    "tri": polygon([(-0.8, -0.6), (0.9, -0.5), (0.0, 0.9)]),
    "pent": regular(5, 0.8, 0.3),
    "hex": regular(6, 0.75),
    "quad": polygon([(-0.7, -0.6), (0.8, -0.4), (0.6, 0.7), (-0.5, 0.5)]),
    "trap": polygon([(-0.9, -0.5), (0.9, -0.5), (0.5, 0.5), (-0.5, 0.5)]),
    "crate": box(1.6, 0.8),
    "block": box(1.1, 1.1),
}


def barrier(
    prefix: str,
    x: float,
    pieces_low: Sequence[tuple[str, float, float]],
    pieces_high: Sequence[tuple[str, float, float]],
    bounds: tuple[float, float],
    rng: np.random.Generator,
    fixed_ids: Sequence[str] = (),
) -> list[Json]:
    """A wall-to-wall chain of polygons across y, closed in the middle by a fitted crate.

    ``pieces_low`` stack up from the bottom wall, ``pieces_high`` down from the top
    wall, each entry (shape name, x offset [m], theta [rad]); every gap is 0.08-0.25 m.
    A box whose height is fitted closes the middle so it too leaves gaps of at
    most 0.2 m.
    """
    ymin, ymax = bounds
    placed: list[tuple[str, Json, tuple[float, float, float]]] = []
    geoms: list[ShapelyPolygon] = []
    for pieces, wall, side in ((pieces_low, ymin, 1), (pieces_high, ymax, -1)):
        previous = (
            shapely.box(x - 50, wall - 1, x + 50, wall)
            if side > 0
            else shapely.box(x - 50, wall, x + 50, wall + 1)
        )
        y_ref = wall
        for name, dx, theta in pieces:
            shape = SHAPES19[name]
            gap = rng.uniform(0.08, 0.25)
            pose = slide_to_gap(
                shape,
                lambda s, dx=dx, theta=theta, y_ref=y_ref, side=side: (
                    x + dx,
                    y_ref + side * s,
                    theta,
                ),
                [previous],
                gap,
            )
            previous = shape_geometry(shape, pose)
            y_ref = pose[1]
            geoms.append(previous)
            placed.append((name, shape, pose))
    # The middle crate: its bottom edge 0.08-0.2 m above the lower chain's last piece,
    # its top edge 0.08-0.2 m below the upper chain's last piece.
    low_top, high_bottom = geoms[len(pieces_low) - 1], geoms[-1]
    width = rng.uniform(0.9, 1.3)
    slab = box(width, 0.01)
    y_lo = slide_to_gap(
        slab, lambda s: (x, low_top.bounds[1] + s, 0.0), [low_top], rng.uniform(0.08, 0.2)
    )[1]
    y_hi = slide_to_gap(
        slab, lambda s: (x, high_bottom.bounds[3] - s, 0.0), [high_bottom], rng.uniform(0.08, 0.2)
    )[1]
    h, yc = y_hi - y_lo, (y_lo + y_hi) / 2
    out = []
    for k, (name, shape, pose) in enumerate(placed):
        oid = f"{prefix}-{k + 1}-{name}"
        out.append(obstacle(oid, shape, *pose, movable=oid not in fixed_ids))
    out.append(obstacle(f"{prefix}-mid-crate", box(width, h), x, yc))
    return out


def make_world19() -> Json:
    rng = np.random.default_rng(19)
    bounds_y = (0.0, 10.0)
    obstacles: list[Json] = []
    obstacles += barrier(
        "w1",
        4.3,
        [("L", -0.6, 0.3), ("pent", -0.2, 0.0), ("quad", 0.3, 0.5)],
        [("tri", 0.9, math.pi), ("T", 0.4, math.pi - 0.25)],
        bounds_y,
        rng,
        fixed_ids=("w1-4-tri",),
    )
    obstacles += barrier(
        "w2",
        8.1,
        [("crate", 0.7, 1.3), ("U", 0.4, -0.4), ("trap", -0.1, 0.2)],
        [("block", -0.9, 0.4), ("L", -0.5, 2.0)],
        bounds_y,
        rng,
    )
    obstacles += barrier(
        "w3",
        11.9,
        [("hex", -0.8, 0.0), ("T", -0.3, 0.1), ("quad", 0.1, 2.2)],
        [("pent", 0.7, 1.0), ("U", 0.3, math.pi + 0.3)],
        bounds_y,
        rng,
        fixed_ids=("w3-1-hex",),
    )
    # A free-standing piece on the straight line.
    obstacles.append(obstacle("loose", regular(5, 0.55, 0.4), 2.6, 6.0))
    robot = {
        "shape": box(0.8, 0.5),
        "model": "omni",
        "start": [1.2, 5.8, 0.0],
        "goal": [14.8, 5.8, 0.0],
    }
    return world(
        "world19",
        "Reconstruction of the paper's 19-obstacle MCD domain (it publishes no coordinates): "
        "19 polygon obstacles (boxes, triangles, pentagons, hexagons, a quadrilateral, a "
        "trapezoid and non-convex L, T and U shapes) in three wall-to-wall barriers with "
        "gaps under 0.25 m, plus one piece standing on the straight line near the start; two barrier pieces "
        "are fixed. A 0.8 x 0.5 m box robot, omnidirectional, must displace obstacles to get "
        "through (the paper shows an 8-obstacle solution).",
        [0.0, 0.0, 16.0, 10.0],
        robot,
        obstacles,
        planner("mcd", M_x=0.5, M_i=0.7),
    )


# --------------------------------------------------------------------------- two rooms


def make_two_rooms(
    door: tuple[float, float] = (3.6, 5.0), low: tuple[float, float] = (2.2, 3.2)
) -> Json:
    fixed = {"movable": False}
    heavy = {"weight": 10.0}
    obstacles = [
        # The bounds are the outer walls. The partition at x = 7 is three fixed boxes
        # with two openings: the doorway and, below it on the straight line, one 1 m wide.
        obstacle("partition-low", box(0.2, low[0]), 7.0, low[0] / 2, **fixed),
        obstacle("partition-mid", box(0.2, door[0] - low[1]), 7.0, (low[1] + door[0]) / 2, **fixed),
        obstacle("partition-high", box(0.2, 7.0 - door[1]), 7.0, (door[1] + 7.0) / 2, **fixed),
        # The doorway is blocked by one large cabinet (gaps 0.05 m); the lower opening by
        # two small boxes (gaps 0.05 and 0.02 m): with one box gone, 0.51 m is left, too
        # little for the 0.6 m robot.
        obstacle("cabinet", box(0.5, door[1] - door[0] - 0.1), 7.0, sum(door) / 2, **heavy),
        obstacle("box-1", box(0.45, 0.44), 7.0, low[0] + 0.27),
        obstacle("box-2", box(0.45, 0.44), 7.0, low[0] + 0.73),
        # Left room: sofa, bed, wardrobe (large) and small things, all clear of the routes.
        obstacle("sofa", box(2.0, 0.9), 2.0, 6.2, **heavy),
        obstacle("bed", box(2.0, 1.5), 1.4, 1.0, **heavy),
        obstacle("wardrobe", box(0.6, 1.4), 5.8, 6.05, **heavy),
        obstacle("lamp", circle(0.2), 3.6, 6.4),
        obstacle("stool-1", circle(0.25), 3.8, 1.0),
        obstacle("toy-box", box(0.5, 0.4), 5.2, 0.6, 0.3),
        obstacle("plant-1", circle(0.22), 0.55, 3.5),
        # Right room: a table, a desk (large) and chairs.
        obstacle("table", box(1.6, 0.9), 10.5, 6.0, **heavy),
        obstacle("desk", box(1.4, 0.7), 12.8, 1.2, **heavy),
        obstacle("chair-1", box(0.45, 0.45), 10.1, 5.15),
        obstacle("chair-2", box(0.45, 0.45), 11.0, 5.15, 0.1),
        obstacle("chair-3", box(0.45, 0.45), 11.3, 1.6, -0.2),
        obstacle("stool-2", circle(0.25), 9.2, 0.8),
        obstacle("plant-2", circle(0.22), 13.4, 6.4),
    ]
    robot = {
        "shape": circle(0.3),
        "model": "omni",
        "start": [1.5, 2.7, 0.0],
        "goal": [12.5, 2.7, 0.0],
    }
    return world(
        "two-rooms",
        "Reconstruction of the paper's discussion figure (it publishes no coordinates): a "
        "robot (disk r 0.3 m, omnidirectional) goes from the left room to the right one. The "
        "bounds are the outer walls and the partition between the rooms is three fixed boxes; "
        "17 obstacles are movable, 6 of them large and heavy "
        "(weight 10). The straight line crosses the partition at a 1 m opening blocked by two "
        "small boxes; the doorway 1.6 m above it is blocked by one large cabinet. With equal "
        "weights the fewest-obstacles answer moves the cabinet (one obstacle, a detour); with "
        "the heavy weights it moves the two small boxes instead (weight 2 against 10).",
        [0.0, 0.0, 14.0, 7.0],
        robot,
        obstacles,
        planner("mcr", M_x=0.5, M_i=0.7),
    )


# --------------------------------------------------------------------------- tutorial


def make_tutorial() -> Json:
    obstacles = [
        obstacle("wall", box(0.4, 1.3), 5.0, 1.85, movable=False),
        obstacle("ball", circle(0.55), 5.0, 0.6),
        obstacle("crate", box(0.6, 1.1), 5.05, -0.58, 0.05),
        obstacle("wedge", polygon([(-0.5, -0.45), (0.55, -0.4), (0.05, 0.45)]), 5.0, -1.95),
    ]
    robot = {
        "shape": box(0.6, 0.4),
        "model": "omni",
        "start": [1.0, 0.0, 0.0],
        "goal": [9.0, 0.0, 0.0],
    }
    return world(
        "tutorial",
        "First contact: a 0.6 x 0.4 m box robot must cross a 10 x 5 m corridor closed by a "
        "fixed wall piece and three movable obstacles (a circle, a box and a triangle); moving "
        "one of them opens the way. Small, so it solves in a moment.",
        [0.0, -2.5, 10.0, 2.5],
        robot,
        obstacles,
        planner("mcd", M_x=0.5, M_i=0.5),
    )


RECIPES: dict[str, Callable[[], Json]] = {
    "abcd": make_abcd,
    "abcd-disk": make_abcd_disk,
    "roomba": make_roomba,
    "world19": make_world19,
    "two-rooms": make_two_rooms,
    "tutorial": make_tutorial,
}


# --------------------------------------------------------------------------- output


def dumps(data: Json) -> str:
    """JSON with one obstacle per line, so diffs of a world stay reviewable."""
    lines = ["{"]
    keys = list(data)
    for i, key in enumerate(keys):
        end = "," if i < len(keys) - 1 else ""
        value = data[key]
        if key == "obstacles":
            lines.append('  "obstacles": [')
            for j, item in enumerate(value):
                sep = "," if j < len(value) - 1 else ""
                lines.append("    " + json.dumps(item) + sep)
            lines.append("  ]" + end)
        else:
            lines.append(f"  {json.dumps(key)}: {json.dumps(value)}{end}")
    lines.append("}")
    return "\n".join(lines) + "\n"


def build(name: str) -> tuple[str, World]:
    """The file text of a world and the World it parses to (validated)."""
    data = RECIPES[name]()
    text = dumps(data)
    return text, parse_world(json.loads(text), f"{name}.json")


def report(name: str, w: World) -> str:
    """Counts that characterise a world: obstacles, and what the straight path meets."""
    from cdviz.geometry import swept_footprint

    start, goal = w.robot.start, w.robot.goal
    swept = swept_footprint(w.robot.shape, start, goal)
    hit = [o.id for o in w.movable if swept.intersects(footprint(o.shape, o.pose))]
    heavy = sum(1 for o in w.movable if o.weight != 1.0)
    return (
        f"{name:10s} {len(w.obstacles):3d} obstacles ({len(w.movable)} movable, "
        f"{len(w.fixed)} fixed, {heavy} heavy); straight start-goal sweep meets {len(hit)}"
    )


def draw(name: str, w: World, directory: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xmin, ymin, xmax, ymax = w.bounds
    fig, ax = plt.subplots(figsize=(12, 12 * (ymax - ymin) / (xmax - xmin) + 0.5))
    ax.add_patch(plt.Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False))
    for o in w.obstacles:
        g = footprint(o.shape, o.pose)
        color = "0.3" if not o.movable else ("tab:red" if o.weight > 1 else "tab:orange")
        ax.fill(*g.exterior.xy, color=color, alpha=0.7)
        ax.text(o.pose[0], o.pose[1], o.id, fontsize=5, ha="center", va="center")
    for pose, color in ((w.robot.start, "tab:green"), (w.robot.goal, "tab:blue")):
        g = footprint(w.robot.shape, pose)
        ax.fill(*g.exterior.xy, color=color, alpha=0.8)
    ax.set_aspect("equal")
    ax.set_xlim(xmin - 0.2, xmax + 0.2)
    ax.set_ylim(ymin - 0.2, ymax + 0.2)
    ax.set_title(name)
    path = directory / f"{name}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    parser.add_argument("--report", action="store_true", help="print counts per world")
    parser.add_argument("--png", type=Path, help="draw each world into this directory")
    parser.add_argument("--out", type=Path, default=WORLDS_DIR, help="where the worlds go")
    parser.add_argument("names", nargs="*", default=list(RECIPES), help="worlds to build")
    args = parser.parse_args(argv)
    stale = []
    for name in args.names:
        text, w = build(name)
        path = args.out / f"{name}.json"
        if args.check:
            if not path.is_file() or path.read_text() != text:
                stale.append(name)
        elif not (args.report or args.png):
            path.write_text(text)
        if args.report:
            print(report(name, w))
        if args.png:
            args.png.mkdir(parents=True, exist_ok=True)
            print(draw(name, w, args.png))
    if stale:
        print(f"differs from its recipe: {', '.join(stale)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
