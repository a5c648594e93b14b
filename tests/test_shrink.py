"""The shrink (cdviz.planner.shrink): a verified MCD plan's pushes pulled back.

Real depth map, real drive, real displacement stage, real exact verification: a plan
that shoves a crate out of a straight path is replaced by one that goes past it and
pays a fraction of the push.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import shapely

from cdviz.geometry import footprint, swept_path
from cdviz.plan import verify_plan
from cdviz.planner.depth import DepthMap
from cdviz.planner.refine import drive_route
from cdviz.planner.routes import Route
from cdviz.planner.shrink import Shrink
from cdviz.result import mcd_cost
from cdviz.world import Box, Circle, Obstacle, PlannerSettings, Robot, World

SETTINGS = PlannerSettings(objective="mcd")


def hall() -> World:
    """A corridor 3 m high, a crate (1 x 2 m) in its middle: 0.5 m above and below it, too
    little for the disk robot (0.6 m across), so the crate must move."""
    crate = Obstacle("crate", Box((1.0, 2.0)), pose=(5.0, 0.0, 0.0))
    return World(
        name="hall",
        bounds=(0.0, -1.5, 10.0, 1.5),
        robot=Robot(shape=Circle(0.3), start=(1.0, -0.85, 0.0), goal=(9.0, -0.85, 0.0)),
        obstacles=(crate,),
        planner=SETTINGS,
    )


def straight_along(world: World):
    """The straight route at y = -0.85, driven and displaced: a real, verified plan that
    pushes the crate up ~0.45 m, where hugging the wall needs ~0.15 m."""
    path = np.array([[x, -0.85, 0.0] for x in np.linspace(1.0, 9.0, 81)])
    route = Route("straight", path, ("crate",), 0.0, "heuristic", 0.1, 0.0)
    plan = drive_route(world, SETTINGS, route)
    assert plan.verified, plan.problems
    return plan


def test_a_band_search_finds_the_route_the_whole_lattice_finds_in_that_band():
    """route_past within a band (searched on the band's own, smaller lattice) returns
    the path the whole lattice returns with everything outside the band blocked; it
    stays in the band, and a band that leaves out the goal's end gives no route."""
    world = hall()
    depth_map = DepthMap(world)
    poses = {"crate": (5.0, 0.3, 0.0)}
    wide = depth_map.route_past(poses)
    assert wide is not None
    band = depth_map.band(wide.route.path, 0.4)
    assert band.mean() < 0.8  # a real restriction of the grid
    found = depth_map.route_past(poses, within=band)
    assert found is not None
    lattice = depth_map.lattice
    cost = np.ones(depth_map.blocked.shape)
    blocked = depth_map.blocked | ~band[None]
    cells = lattice.path(cost, blocked, True)
    sub = lattice.within(band)
    assert sub.n < 0.8 * lattice.n
    assert sub.path(cost, blocked, True) == cells
    grid = depth_map.grid
    for x, y in found.route.path[1:-1, :2]:
        assert band[grid.cell(x, y)]
    no_goal = band.copy()
    no_goal[:, grid.cell(8.0, 0.0)[1] :] = False  # nothing within 1 m of the goal (x = 9 m)
    assert depth_map.route_past(poses, within=no_goal) is None


def test_route_past_goes_through_the_gap_the_pulled_back_crate_leaves():
    """With the crate given a pose 0.3 m up, the gap below it (0.8 m) lets the robot
    pass: a route exists and keeps clear of the crate there; with the crate where it
    stands (0.5 m gaps) there is none."""
    world = hall()
    depth_map = DepthMap(world)
    assert depth_map.route_past({}) is None  # the crate at its pose closes both gaps
    found = depth_map.route_past({"crate": (5.0, 0.3, 0.0)})
    assert found is not None
    moved = footprint(world.obstacle("crate").shape, (5.0, 0.3, 0.0))
    path = shapely.LineString(found.route.path[:, :2])
    assert path.distance(moved) >= 0.3 - depth_map.grid.res


def test_shrink_pulls_a_needless_push_back_and_the_plan_still_verifies():
    """A plan that pushes the crate ~0.45 m is shrunk to a verified plan that pushes it
    at most half as far (hugging the wall needs ~0.15 m). The exact check agrees."""
    world = hall()
    plan = straight_along(world)
    before = mcd_cost(world, plan)
    assert before > 0.4
    shrink = Shrink(world, SETTINGS)
    assert shrink.level(plan) == 0
    shrunk = shrink.next(plan, 0)
    assert shrunk.verified, shrunk.problems
    assert not verify_plan(world, shrunk)
    assert 0.0 < mcd_cost(world, shrunk) < before / 2
    # Between samples too: the swept robot misses the crate where the plan leaves it.
    crate = next(d for d in shrunk.displaced if d.id == "crate")
    swept = shapely.union_all(swept_path(world.robot.shape, np.asarray(shrunk.states)))
    moved = footprint(world.obstacle("crate").shape, crate.to_pose)
    assert swept.intersection(moved).area < 1e-9
    # The same plan is not shrunk twice at one level.
    assert shrink.level(plan) == 1


def test_shrink_picks_the_cheapest_plan_not_shrunk_and_ignores_unverified_ones():
    """``pick`` takes the cheapest verified plan with a shrink level left (and that
    level), skips unverified ones."""
    world = hall()
    plan = straight_along(world)
    shrink = Shrink(world, SETTINGS)
    unverified = dataclasses.replace(plan, verified=False)
    assert shrink.pick([unverified]) is None
    assert shrink.pick([plan]) == (plan, 0)
    shrink.done[shrink._key(plan)] = 1
    assert shrink.pick([plan]) == (plan, 1)
    shrink.done[shrink._key(plan)] = 2
    assert shrink.pick([plan]) is None


def door() -> World:
    """A wall at x = 5 with a 1.2 m opening; a tall crate (0.4 x 3 m) stands right
    behind it, across the opening. Pushed down out of a straight path it moves ~1.75 m;
    slid right, away from the wall, ~0.5 m opens a way down the gap and under it."""
    walls = [
        Obstacle("wall-top", Box((0.2, 3.4)), pose=(5.0, 2.3, 0.0), movable=False),
        Obstacle("wall-low", Box((0.2, 3.4)), pose=(5.0, -2.3, 0.0), movable=False),
    ]
    crate = Obstacle("crate", Box((0.4, 3.0)), pose=(5.35, 0.0, 0.0))
    return World(
        name="door",
        bounds=(0.0, -4.0, 10.0, 4.0),
        robot=Robot(shape=Circle(0.25), start=(2.0, 0.0, 0.0), goal=(8.0, 0.0, 0.0)),
        obstacles=(*walls, crate),
        planner=SETTINGS,
    )


def test_level_one_slides_a_door_along_its_wall_where_pulling_back_cannot():
    """The straight plan pushes the crate down ~1.75 m. Pulled back along that push
    (level 0) it still needs well over a metre (the robot must pass the opening below
    the crate's end); level 1 tries other directions and slides it ~0.5 m right
    instead: a verified plan costing less than half of level 0's."""
    world = door()
    path = np.array([[x, 0.0, 0.0] for x in np.linspace(2.0, 8.0, 61)])
    plan = drive_route(
        world, SETTINGS, Route("straight", path, ("crate",), 0.0, "heuristic", 0.1, 0.0)
    )
    assert plan.verified and mcd_cost(world, plan) > 1.5
    back = Shrink(world, SETTINGS).next(plan, 0)
    slid = Shrink(world, SETTINGS).next(plan, 1)
    assert back.verified and slid.verified, (back.problems, slid.problems)
    assert mcd_cost(world, back) > 1.0
    assert mcd_cost(world, slid) < 0.5 * mcd_cost(world, back)
    assert not verify_plan(world, slid)
