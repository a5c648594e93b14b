"""The shipped worlds: they load, round-trip, stay apart and in bounds, and are blocked as designed.

Route checks are sound in each direction, with no grid:

- *No route*: the robot contains a disk (its inscribed circle). Grow every
  obstacle by that radius less 1 cm (shapely's buffer is a polygon inside the
  exact grown shape, so this over-estimates free space) and erode the bounds by
  it. If the disk centre's start and goal lie in different parts of that
  over-estimated free space, even the disk cannot pass, so the robot cannot.
- *A route*: a disk of the robot's circumscribed radius R (about its minimum
  enclosing circle's centre) contains the robot at every orientation. Grow the
  obstacles by R + 1 cm (the 1 cm covers the buffer's chords) and erode the
  bounds likewise. If start and goal lie in one part of that under-estimated
  free space, the disk can move between them, and so can the robot.
"""

from __future__ import annotations

import importlib.util
import itertools
import json
import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Point

from cdviz.geometry import footprint, min_enclosing_circle, transform_points
from cdviz.world import (
    Circle,
    Obstacle,
    World,
    load_world,
    parse_world,
    shipped_worlds,
    world_to_dict,
)

ROOT = Path(__file__).resolve().parent.parent
WORLD_FILES = sorted((ROOT / "worlds").glob("*.json"))
NAMES = [p.stem for p in WORLD_FILES]
BLOCKED = ["abcd", "abcd-disk", "roomba", "world19", "two-rooms", "tutorial"]
SLACK = 0.01  # [m]


def world(name: str) -> World:
    return load_world(ROOT / "worlds" / f"{name}.json")


# --------------------------------------------------------------------------- route checks


def inscribed_disk(w: World) -> tuple[np.ndarray, float]:
    """A disk inside the robot: body-frame centre (2,) and radius [m]."""
    shape = w.robot.shape
    if isinstance(shape, Circle):
        return np.zeros(2), shape.radius
    line = shapely.maximum_inscribed_circle(shape.body_polygon(), 1e-4)
    centre = np.asarray(line.coords[0])
    return centre, float(line.length)


def enclosing_disk(w: World) -> tuple[np.ndarray, float]:
    """A disk containing the robot at every orientation: body-frame centre (2,), radius [m]."""
    shape = w.robot.shape
    if isinstance(shape, Circle):
        return np.zeros(2), shape.radius
    vertices = np.asarray(shape.body_polygon().exterior.coords[:-1])
    return min_enclosing_circle(vertices)


def free_parts(w: World, obstacles: Iterable[Obstacle], radius: float):
    """Where a disk centre of ``radius`` is clear of bounds and obstacles (a shapely geometry)."""
    inside = shapely.box(*w.bounds).buffer(-radius, join_style="mitre")
    grown = [footprint(o.shape, o.pose).buffer(radius, quad_segs=16) for o in obstacles]
    return inside.difference(shapely.union_all(grown)) if grown else inside


def same_part(free, a: np.ndarray, b: np.ndarray) -> bool:
    for part in shapely.get_parts(free):
        if part.covers(Point(a)):
            return bool(part.covers(Point(b)))
    return False


def endpoints(w: World, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The body point ``centre`` in the world at the start and at the goal."""
    return (
        transform_points(centre, w.robot.start)[0],
        transform_points(centre, w.robot.goal)[0],
    )


def surely_blocked(w: World, obstacles: Iterable[Obstacle]) -> bool:
    """True only if no collision-free route from start to goal exists among ``obstacles``."""
    centre, r = inscribed_disk(w)
    free = free_parts(w, obstacles, r - SLACK)
    a, b = endpoints(w, centre)
    assert free.covers(Point(a)) and free.covers(Point(b)), "start or goal itself collides"
    return not same_part(free, a, b)


def surely_open(w: World, obstacles: Iterable[Obstacle]) -> bool:
    """True only if a collision-free route from start to goal exists among ``obstacles``."""
    centre, r = enclosing_disk(w)
    a, b = endpoints(w, centre)
    return same_part(free_parts(w, obstacles, r + SLACK), a, b)


def without(w: World, *ids: str) -> list[Obstacle]:
    for oid in ids:
        w.obstacle(oid)  # KeyError names a stale id
    return [o for o in w.obstacles if o.id not in ids]


# --------------------------------------------------------------------------- files


def test_the_six_worlds_ship() -> None:
    assert set(NAMES) == {"abcd", "abcd-disk", "roomba", "world19", "two-rooms", "tutorial"}


@pytest.mark.parametrize("path", WORLD_FILES, ids=NAMES)
def test_world_loads_and_round_trips_unchanged(path: Path) -> None:
    w = load_world(path)
    again = parse_world(json.loads(json.dumps(world_to_dict(w))), path.name)
    assert again == w
    assert w.name == path.stem


@pytest.mark.parametrize("name", NAMES)
def test_world_loads_by_name(name: str) -> None:
    assert name in shipped_worlds()
    assert load_world(name) == world(name)


def test_abcd_loads_by_name() -> None:
    assert load_world("abcd").name == "abcd"


@pytest.mark.parametrize("path", WORLD_FILES, ids=NAMES)
def test_file_has_planner_block_and_says_what_it_is(path: Path) -> None:
    data = json.loads(path.read_text())
    assert {"objective", "horizon", "dt", "M_x", "M_i", "M_u", "M_g"} <= set(data["planner"])
    if path.stem != "tutorial":
        assert "Reconstruction" in data["description"]


def test_files_are_what_the_generator_writes() -> None:
    """tools/make_worlds.py regenerates every shipped file byte for byte (it is deterministic)."""
    spec = importlib.util.spec_from_file_location("make_worlds", ROOT / "tools" / "make_worlds.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for name in NAMES:
        text, _ = module.build(name)
        assert text == (ROOT / "worlds" / f"{name}.json").read_text(), name


# --------------------------------------------------------------------------- geometry


@pytest.mark.parametrize("name", NAMES)
def test_obstacles_do_not_overlap(name: str) -> None:
    """Movable obstacles keep a gap to everything; fixed ones (walls) may only touch each other."""
    w = world(name)
    geoms = {o.id: footprint(o.shape, o.pose) for o in w.obstacles}
    for a, b in itertools.combinations(w.obstacles, 2):
        ga, gb = geoms[a.id], geoms[b.id]
        if a.movable or b.movable:
            assert not ga.intersects(gb), f"{a.id} and {b.id} overlap or touch"
        else:
            assert ga.intersection(gb).area <= 1e-9, f"walls {a.id} and {b.id} overlap"


@pytest.mark.parametrize("name", NAMES)
def test_everything_lies_inside_the_bounds(name: str) -> None:
    w = world(name)
    area = shapely.box(*w.bounds)
    for o in w.obstacles:
        assert area.covers(footprint(o.shape, o.pose)), o.id


@pytest.mark.parametrize("name", NAMES)
def test_start_and_goal_are_clear_of_every_obstacle(name: str) -> None:
    w = world(name)
    for pose in (w.robot.start, w.robot.goal):
        robot = footprint(w.robot.shape, pose)
        hits = [o.id for o in w.obstacles if robot.intersects(footprint(o.shape, o.pose))]
        assert not hits, (pose, hits)


# --------------------------------------------------------------------------- routes


@pytest.mark.parametrize("name", BLOCKED)
def test_no_route_with_all_obstacles(name: str) -> None:
    w = world(name)
    assert surely_blocked(w, w.obstacles)


@pytest.mark.parametrize("name", BLOCKED)
def test_a_route_once_the_movable_obstacles_are_gone(name: str) -> None:
    w = world(name)
    assert surely_open(w, w.fixed)


@pytest.mark.parametrize("name", ["abcd", "abcd-disk", "roomba", "world19"])
def test_no_single_obstacle_opens_the_way(name: str) -> None:
    w = world(name)
    for o in w.movable:
        assert surely_blocked(w, without(w, o.id)), o.id


# --------------------------------------------------------------------------- abcd


@pytest.mark.parametrize("name", ["abcd", "abcd-disk"])
def test_abcd_straight_path_meets_many_but_five_circles_open_a_route(name: str) -> None:
    """The shortest-path answer meets >= 14 circles; removing 5 (one per curtain) suffices."""
    from cdviz.geometry import swept_footprint

    w = world(name)
    assert len(w.obstacles) == len(w.movable) == 53
    radii = [o.shape.radius for o in w.obstacles if isinstance(o.shape, Circle)]
    assert len(radii) == 53 and 0.5 <= min(radii) and max(radii) <= 1.0
    sweep = swept_footprint(w.robot.shape, w.robot.start, w.robot.goal)
    met = [o.id for o in w.obstacles if sweep.intersects(footprint(o.shape, o.pose))]
    assert len(met) >= 14
    assert surely_open(w, without(w, *(f"c{k}-n1" for k in range(1, 6))))


def test_abcd_variants_share_their_obstacles() -> None:
    assert world("abcd").obstacles == world("abcd-disk").obstacles


def test_abcd_disk_steps_cannot_skip_past_an_obstacle() -> None:
    """One dct step moves at most |(down, cross)|; between two steps the robot can dip into
    an obstacle by at most rho - sqrt(rho^2 - s^2 / 4) (rho = robot + obstacle radius), which
    the limits keep under 5 cm. The paper's 1.5 m bounds would allow a 2.1 m step: a jump."""
    w = world("abcd-disk")
    assert w.robot.model == "dct"
    step = math.hypot(w.robot.limits["down"], w.robot.limits["cross"])
    rho = w.robot.shape.radius + min(o.shape.radius for o in w.obstacles)
    assert rho - math.sqrt(rho**2 - step**2 / 4) <= 0.05
    assert w.robot.limits["turn"] < math.pi


# --------------------------------------------------------------------------- roomba, world19


def test_roomba_two_obstacles_open_the_way() -> None:
    w = world("roomba")
    assert isinstance(w.robot.shape, Circle) and w.robot.shape.radius == pytest.approx(0.17)
    assert w.robot.model in ("dct", "unicycle")
    assert surely_open(w, without(w, "armchair", "ottoman"))


def test_world19_has_19_polygon_obstacles_and_some_must_move() -> None:
    w = world("world19")
    assert len(w.obstacles) == 19
    assert all(not isinstance(o.shape, Circle) for o in w.obstacles)
    concave = [
        o.id
        for o in w.obstacles
        if not o.shape.body_polygon().equals(o.shape.body_polygon().convex_hull)
    ]
    assert len(concave) >= 3
    assert surely_open(w, without(w, "w1-mid-crate", "w2-mid-crate", "w3-mid-crate"))


# --------------------------------------------------------------------------- two rooms


def test_two_rooms_weights() -> None:
    """17 movable obstacles, 6 of them large with weight 10, the other 11 weight 1."""
    w = world("two-rooms")
    assert len(w.movable) == 17
    heavy = [o for o in w.movable if o.weight == 10.0]
    light = [o for o in w.movable if o.weight == 1.0]
    assert len(heavy) == 6 and len(light) == 11
    assert min(o.shape.area for o in heavy) > max(o.shape.area for o in light)
    assert all(not o.movable for o in w.obstacles if o.id.startswith(("wall", "partition")))


def test_two_rooms_fewest_is_one_large_cheapest_is_two_small() -> None:
    """Only the cabinet opens the way on its own (fewest obstacles: 1, weight 10); the two
    boxes open it together (weight 2). Every other route needs at least two obstacles, and
    with weights 1 and 10 only a single light one could cost less than 2, which none does."""
    w = world("two-rooms")
    assert w.obstacle("cabinet").weight == 10.0
    assert w.obstacle("box-1").weight == w.obstacle("box-2").weight == 1.0
    for o in w.movable:
        if o.id != "cabinet":
            assert surely_blocked(w, without(w, o.id)), o.id
    assert surely_open(w, without(w, "cabinet"))
    assert surely_open(w, without(w, "box-1", "box-2"))
