"""Grid references: exact and greedy MCR on worlds with known optima, bounds, paths."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
import shapely

from cdviz.compare import gap_report, gap_table, reference_plan
from cdviz.errors import CdvizError
from cdviz.geometry import footprint, swept_footprint
from cdviz.grid import candidates, path_motion, solve_mcd, solve_mcr
from cdviz.grid.cspace import Item
from cdviz.grid.graph import build_graph
from cdviz.grid.lattice import make_grid
from cdviz.grid.mcr import movable_items
from cdviz.verify import verify_plan
from cdviz.world import Box, Circle, Obstacle, Polygon, Robot, World, load_world

L_SHAPE = Polygon(
    ((-0.35, -0.35), (0.65, -0.35), (0.65, -0.05), (-0.05, -0.05), (-0.05, 0.65), (-0.35, 0.65))
)


def _world(
    obstacles, bounds=(0.0, 0.0, 10.0, 4.0), robot=None, start=(1.0, 2.0, 0.0), goal=(9.0, 2.0, 0.0)
):
    return World(
        name="test",
        bounds=bounds,
        robot=Robot(shape=robot or Circle(0.3), start=start, goal=goal),
        obstacles=tuple(obstacles),
    )


def wall_world() -> World:
    """Four touching circles close the corridor at x = 5; crossing one circle's middle
    touches only that circle."""
    return _world([Obstacle(f"w{k}", Circle(0.5), (5.0, 0.5 + k, 0.0)) for k in range(4)])


def maze_world() -> World:
    """Two routes to a junction: the top one through `a` (1 obstacle), the middle one
    through `b` and `d` (2). The only way from the junction to the goal runs back
    through `b` and `d` (they reach across the fixed wall). Optimal {b, d} = 2; a
    search keeping one cover per node settles the junction with {a} and ends at 3."""
    return _world(
        [
            Obstacle("W1", Box((9.0, 0.4)), (4.5, 1.6, 0.0), movable=False),
            Obstacle("W2", Box((7.8, 0.4)), (5.1, 3.6, 0.0), movable=False),
            Obstacle("a", Circle(0.9), (5.0, 4.9, 0.0)),
            Obstacle("b", Box((0.4, 3.4)), (4.0, 1.7, 0.0)),
            Obstacle("d", Box((0.4, 3.4)), (6.0, 1.7, 0.0)),
        ],
        bounds=(0.0, 0.0, 10.0, 6.0),
        start=(0.6, 4.5, 0.0),
        goal=(0.6, 0.7, 0.0),
    )


def weighted_world(heavy: float) -> World:
    """Above: one big box (weight `heavy`); below: two circles in series (weight 1 each)."""
    return _world(
        [
            Obstacle("big", Box((1.0, 2.1)), (5.0, 2.95, 0.0), weight=heavy),
            Obstacle("c1", Circle(0.95), (4.0, 0.95, 0.0)),
            Obstacle("c2", Circle(0.95), (6.0, 0.95, 0.0)),
        ]
    )


def clutter_world(seed: int, n: int = 53, robot=None, size=(30.0, 10.0)) -> World:
    """Non-overlapping circles r 0.5-1 in a corridor, like the paper's ABCD domain."""
    rng = np.random.default_rng(seed)
    w, h = size
    obstacles: list[Obstacle] = []
    for _ in range(20000):
        if len(obstacles) == n:
            break
        r = float(rng.uniform(0.5, 1.0))
        x, y = float(rng.uniform(3, w - 3)), float(rng.uniform(-h / 2 + r, h / 2 - r))
        if all(
            math.hypot(x - o.pose[0], y - o.pose[1]) > r + o.shape.radius + 0.05 for o in obstacles
        ):
            obstacles.append(Obstacle(f"o{len(obstacles)}", Circle(r), (x, y, 0.0)))
    return _world(
        obstacles,
        bounds=(0.0, -h / 2, w, h / 2),
        robot=robot or Circle(0.5),
        start=(1.0, 0.0, 0.0),
        goal=(w - 1.0, 0.0, 0.0),
    )


def path_overlaps(world: World, path: np.ndarray) -> tuple[set[str], bool]:
    """Obstacles the swept path overlaps (area > 1e-9), and whether it stays in bounds."""
    box = shapely.box(*world.bounds).buffer(1e-9)
    geoms = {o.id: footprint(o.shape, o.pose) for o in world.obstacles}
    hit: set[str] = set()
    inside = True
    for a, b in zip(path[:-1], path[1:], strict=True):
        swept = swept_footprint(world.robot.shape, a, b)
        inside &= box.contains(swept)
        for oid, g in geoms.items():
            if oid not in hit and swept.intersects(g) and swept.intersection(g).area > 1e-9:
                hit.add(oid)
    return hit, inside


def test_wall_of_circles_needs_one_removal():
    """A closed wall of circles: the exact answer is 1 and greedy finds it too."""
    world = wall_world()
    for method in ("exact", "greedy"):
        result = solve_mcr(world, 0.1, method=method)
        assert result.cost == 1
        assert len(result.obstacle_ids) == 1
    assert solve_mcr(world, 0.1).optimal


def test_maze_exact_two_greedy_three():
    """Exact finds {b, d}; greedy commits to {a} at the junction and pays 3."""
    world = maze_world()
    exact = solve_mcr(world, 0.1, method="exact")
    greedy = solve_mcr(world, 0.1, method="greedy")
    assert exact.optimal and exact.cost == 2
    assert set(exact.obstacle_ids) == {"b", "d"}
    assert greedy.cost == 3
    assert set(greedy.obstacle_ids) == {"a", "b", "d"}
    assert exact.greedy_cost == 3  # the exact search started from the greedy bound


def test_weights_change_the_answer():
    """Counting removes the one big box; weighing it 10 removes the two light circles."""
    world = weighted_world(heavy=10.0)
    by_count = solve_mcr(world, 0.1, cost="count")
    by_weight = solve_mcr(world, 0.1, cost="weight")
    assert by_count.obstacle_ids == ("big",) and by_count.cost == 1
    assert set(by_weight.obstacle_ids) == {"c1", "c2"} and by_weight.cost == 2
    light = solve_mcr(weighted_world(heavy=1.5), 0.1, cost="weight")
    assert light.obstacle_ids == ("big",) and light.cost == 1.5


def test_time_limit_returns_cover_and_valid_lower_bound():
    """Cut off early: a cover and a bound with lower_bound <= optimum <= cost."""
    world = clutter_world(0)
    full = solve_mcr(world, 0.1)
    cut = solve_mcr(world, 0.1, time_limit=0.0)
    assert full.optimal
    assert cut.status == "time_limit" and not cut.optimal
    assert cut.feasible
    assert 0 <= cut.lower_bound <= full.cost <= cut.cost


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_path_is_clear_of_every_obstacle_not_removed(seed):
    """The swept path overlaps exactly the obstacles it reports, stays in bounds and
    runs from start to goal (checked with shapely, independently of the grid)."""
    world = clutter_world(seed)
    result = solve_mcr(world, 0.1)
    assert np.allclose(result.path[0], world.robot.start)
    assert np.allclose(result.path[-1], world.robot.goal)
    hit, inside = path_overlaps(world, result.path)
    assert inside
    assert hit <= set(result.obstacle_ids)
    assert len(result.obstacle_ids) == result.cost


def test_l_shaped_robot_with_headings_path_is_clear():
    """With headings, turns in place and straight moves both stay clear of kept obstacles."""
    world = clutter_world(3, n=14, robot=L_SHAPE, size=(12.0, 5.0))
    result = solve_mcr(world, 0.2, headings=8)
    assert result.optimal and result.headings == 8
    hit, inside = path_overlaps(world, result.path)
    assert inside and hit <= set(result.obstacle_ids)
    assert np.any(np.abs(np.diff(result.path[:, 2])) > 0)  # it did turn somewhere


def test_maze_path_respects_fixed_walls():
    """Fixed obstacles block: the path never overlaps a wall."""
    world = maze_world()
    result = solve_mcr(world, 0.1)
    hit, inside = path_overlaps(world, result.path)
    assert inside and "W1" not in hit and "W2" not in hit


def _feasible_without(graph, removed: int) -> bool:
    """Breadth-first over regions using only regions and edges inside `removed`."""
    start = int(graph.comp[graph.start_node])
    if graph.comp_mask[start] & ~removed:
        return False
    seen, todo = {start}, [start]
    while todo:
        region = todo.pop()
        for nxt, extra, _, _ in graph.adj[region]:
            if nxt in seen or (graph.comp_mask[nxt] | extra) & ~removed:
                continue
            if nxt == graph.goal_region:
                return True
            seen.add(nxt)
            todo.append(nxt)
    return False


@pytest.mark.parametrize("seed", [10, 11, 12])
def test_exact_matches_brute_force_over_subsets(seed):
    """On small worlds the exact search's count equals the smallest subset whose removal
    opens a grid path (enumerated over all subsets)."""
    world = clutter_world(seed, n=8, size=(10.0, 4.0))
    result = solve_mcr(world, 0.2, cost="count")
    graph = build_graph(world, make_grid(world, 0.2, 1), movable_items(world))
    n = len(world.movable)
    best = math.inf
    for size in range(n + 1):
        if any(
            _feasible_without(graph, sum(1 << b for b in c))
            for c in itertools.combinations(range(n), size)
        ):
            best = size
            break
    assert result.cost == best


def small_wall_world() -> World:
    """Three touching circles close a 3 m corridor at x = 5."""
    return _world(
        [Obstacle(f"w{k}", Circle(0.5), (5.0, 0.5 + k, 0.0)) for k in range(3)],
        bounds=(0.0, 0.0, 10.0, 3.0),
        start=(1.0, 1.5, 0.0),
        goal=(9.0, 1.5, 0.0),
    )


def test_mcd_matches_brute_force_over_candidate_assignments():
    """The MCD search's cost equals the cheapest assignment of one candidate per
    obstacle that leaves a grid path (all assignments enumerated), and the plan's
    targets clear the path (shapely)."""
    world = small_wall_world()
    kwargs = {"directions": 4, "distances": (0.6, 1.2)}
    result = solve_mcd(world, 0.1, **kwargs)
    groups = [candidates(world, o, resolution=0.1, **kwargs) for o in world.movable]
    items = [Item(o, c.pose) for o, g in zip(world.movable, groups, strict=True) for c in g]
    graph = build_graph(world, make_grid(world, 0.1, 1), items)
    offsets = np.cumsum([0] + [len(g) for g in groups])
    all_items = (1 << len(items)) - 1
    best = math.inf
    for choice in itertools.product(*(range(len(g)) for g in groups)):
        cost = sum(g[c].cost for g, c in zip(groups, choice, strict=True))
        if cost >= best:
            continue
        allowed = all_items & ~sum(1 << int(offsets[n] + c) for n, c in enumerate(choice))
        if _feasible_without(graph, allowed):
            best = cost
    assert result.optimal
    assert result.cost == pytest.approx(best)
    moved = world
    for oid, pose in result.targets:
        moved = moved.replace_obstacle(dataclasses.replace(moved.obstacle(oid), pose=pose))
    hit, inside = path_overlaps(moved, result.path)
    assert inside and not hit


def test_reference_plan_is_verified_and_displaces_only_what_it_removes():
    """The MCR reference becomes a Plan that verify_plan accepts; stage 2 moves exactly
    the obstacles the reference removes."""
    world = weighted_world(heavy=10.0)
    plan = reference_plan(world, "mcr-exact", 0.1)
    assert plan.verified, plan.problems
    assert verify_plan(world, plan) == ()
    assert {d.id for d in plan.displaced} == {"c1", "c2"}
    assert plan.metrics.extras["reference_optimal"] and plan.metrics.extras["reference_cost"] == 2


def stuck_gate_world() -> World:
    """A 3 m corridor closed at x = 5 by a movable box between fixed walls that may move
    at most 5 cm: the grid MCR removes it, stage 2 cannot clear the path with it."""
    return _world(
        [
            Obstacle("top", Box((0.4, 1.0)), (5.0, 3.5, 0.0), movable=False),
            Obstacle("low", Box((0.4, 1.0)), (5.0, 0.5, 0.0), movable=False),
            Obstacle("gate", Box((0.4, 2.0)), (5.0, 2.0, 0.0), max_displacement=0.05),
        ]
    )


def test_reference_plan_reports_obstacles_stage_two_cannot_place():
    """The gate may move 5 cm only, so stage 2 cannot clear it from the reference path:
    the plan is not verified and says why (the gate is unresolved)."""
    plan = reference_plan(stuck_gate_world(), "mcr-exact", 0.1)
    assert plan.metrics.extras["reference_obstacles"] == ["gate"]
    assert not plan.verified
    assert [oid for oid, _ in plan.unresolved] == ["gate"]
    assert any("not displaced" in p for p in plan.problems)


def _distance_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    a, b = line[:-1, None, :2], line[1:, None, :2]  # (S, 1, 2)
    d = b - a
    t = np.clip(
        np.sum((points[None, :, :2] - a) * d, axis=2) / np.maximum(np.sum(d * d, axis=2), 1e-300),
        0,
        1,
    )
    return np.min(
        np.hypot(*(points[None, :, :2] - a - t[..., None] * d).transpose(2, 0, 1)), axis=0
    )


@pytest.mark.parametrize("model", ["dct", "unicycle"])
def test_path_motion_follows_the_path_under_each_model(model):
    """The controls stay in the limits and their simulated states pass through every
    reference pose (a disk robot, so the unicycle may turn to face each move)."""
    world = dataclasses.replace(
        wall_world(), robot=dataclasses.replace(wall_world().robot, model=model)
    )
    result = solve_mcr(world, 0.1)
    states, controls = path_motion(world, result.path)
    from cdviz.dynamics import robot_model

    limits = np.asarray(robot_model(model, world.planner.dt).u_max)
    assert np.all(np.abs(controls) <= limits * (1 + 1e-9))
    # Every reference pose is on the states' polyline and the motion ends at the goal.
    assert np.max(_distance_to_polyline(result.path, states)) < 1e-9
    assert np.max(_distance_to_polyline(states, result.path)) < 1e-9
    assert np.allclose(states[-1, :2], world.robot.goal[:2])


@pytest.mark.parametrize("model", ["omni", "dct"])
def test_path_motion_keeps_a_turn_after_a_merged_straight_move(model):
    """A smoothed jump is a move then a turn; when its move continues the previous one
    straight on, the two moves merge and the turn must still happen. (It was dropped: the
    robot drove on a grid heading off, and a box robot swept what the route had cleared.)"""
    robot = Robot(shape=Box((0.6, 0.4)), model=model, start=(1.0, 2.0, 0.0), goal=(4.0, 2.0, 0.0))
    world = dataclasses.replace(_world([]), robot=robot)
    quarter = math.pi / 4
    path = np.array(
        [
            (1.0, 2.0, 0.0),
            (2.0, 2.0, 0.0),
            (3.0, 2.0, quarter),  # straight on from the last move, then a turn
            (4.0, 2.0, 0.0),  # straight on again, then the turn back
        ]
    )
    states, _ = path_motion(world, path)
    # The robot stops where it turns: there it reaches that pose's heading.
    for pose in path[[0, 2, 3]]:
        at = np.hypot(states[:, 0] - pose[0], states[:, 1] - pose[1]) < 1e-9
        assert np.any(np.abs(states[at, 2] - pose[2]) < 1e-9), (pose, states[at, 2])
    # The merged move from (1, 2) to (3, 2) keeps heading 0: the turn comes after it.
    moving = (states[:, 0] > 1.0 + 1e-9) & (states[:, 0] < 3.0 - 1e-9)
    assert moving.any() and np.allclose(states[moving, 2], 0.0)
    assert np.allclose(states[-1], path[-1])


def test_weight_priced_candidates_are_the_same_places_ranked_by_weight():
    """``price="weight"``: the same candidate poses; a move costs the obstacle's weight
    plus a thousandth of its distance (the nearest place of an obstacle still first), so
    a heavy obstacle's smallest push costs more than a light one's longest."""
    from cdviz.grid.mcd import WEIGHT_TIE

    light = Obstacle("light", Circle(0.3), pose=(4.0, 2.0, 0.0), weight=1.0)
    heavy = Obstacle("heavy", Circle(0.3), pose=(6.0, 2.0, 0.0), weight=3.0)
    world = _world([light, heavy])
    for o in (light, heavy):
        by_distance = candidates(world, o, resolution=0.1)
        by_weight = candidates(world, o, resolution=0.1, price="weight")
        assert [c.pose for c in by_weight] == [c.pose for c in by_distance]
        assert by_weight[0].cost == 0.0
        for d, w in zip(by_distance[1:], by_weight[1:], strict=True):
            assert w.cost == pytest.approx(o.weight + WEIGHT_TIE * d.cost)
    light_max = max(c.cost for c in candidates(world, light, resolution=0.1, price="weight"))
    heavy_min = min(c.cost for c in candidates(world, heavy, resolution=0.1, price="weight")[1:])
    assert light_max < heavy_min


def test_gap_report_agrees_with_the_plans_it_reads():
    """Given plans, the report's numbers are theirs and gap = (ours - ref) / ref."""
    world = weighted_world(heavy=1.5)
    ours = {
        "mcr": reference_plan(world, "mcr-greedy", 0.1),
        "mcd": reference_plan(world, "mcr-greedy", 0.1),
    }
    refs = {
        "mcr": reference_plan(world, "mcr-exact", 0.1),
        "mcd": reference_plan(world, "mcr-exact", 0.1),
    }
    report = gap_report(world, two_stage=ours, reference=refs)
    w_ours = sum(world.obstacle(d.id).weight for d in ours["mcr"].displaced)
    w_ref = sum(world.obstacle(d.id).weight for d in refs["mcr"].displaced)
    assert report["mcr"]["ours"]["weight"] == pytest.approx(w_ours)
    assert report["mcr"]["reference"]["weight"] == pytest.approx(w_ref)
    assert report["mcr"]["gap"] == pytest.approx((w_ours - w_ref) / w_ref)
    d_ours = sum(d.distance for d in ours["mcd"].displaced)
    d_ref = sum(d.distance for d in refs["mcd"].displaced)
    assert report["mcd"]["gap"] == pytest.approx((d_ours - d_ref) / d_ref)
    assert report["reference_route"][0] == list(world.robot.start)
    rows = [r for r in gap_table([report]).splitlines()[2:] if r.startswith("|")]
    assert len(rows) == 2 and rows[0].startswith("| test | mcr")
    for objective in ("mcr", "mcd"):  # the grid's bound bounds the grid's own cost
        ref = report[objective]["reference"]
        assert ref["grid_lower_bound"] <= ref["grid_cost"] + 1e-9


@pytest.mark.parametrize("name", ["tutorial", "world19"])
def test_shifted_raster_equals_a_fresh_one(name):
    """MCD candidates share one raster shifted by whole grid steps: node masks and
    crossing edges of a fresh raster at the shifted pose must be the same."""
    from cdviz.grid.cspace import RobotCSpace
    from cdviz.grid.raster import rasterise
    from cdviz.world import load_world

    world = load_world(name)
    grid = make_grid(world, 0.1, 4)
    robot = RobotCSpace(world, grid)
    for obstacle in world.movable[:4]:
        base = rasterise(grid, robot.cspace(Item(obstacle, obstacle.pose), 1), True)
        for cand in candidates(world, obstacle, resolution=0.1)[1::5]:
            mi = round((cand.pose[0] - obstacle.pose[0]) / 0.1)
            mj = round((cand.pose[1] - obstacle.pose[1]) / 0.1)
            box, inside, crossing = rasterise(
                grid, robot.cspace(Item(obstacle, cand.pose), 1), True
            )
            assert (box[0] - base[0][0], box[2] - base[0][2]) == (mi, mj)
            assert np.array_equal(inside, base[1])
            assert sorted(crossing) == sorted((d, i + mi, j + mj) for d, i, j in base[2])


def test_disk_robot_radius_covers_the_displacement_stage_polygon():
    """Stage 2 sweeps a disk robot as a coarser polygon; the reference's disk must hold
    it, or stage 2 sees contacts the reference did not count."""
    from cdviz import displace
    from cdviz.grid.cspace import STAGE2_CIRCLE_SIDES

    assert displace.CIRCLE_PIECE_SEGMENTS == STAGE2_CIRCLE_SIDES


def test_reference_plan_displaces_exactly_the_reference_obstacles_on_two_rooms():
    """On the shipped two-rooms world stage 2 moves just the obstacles the exact MCR removes."""
    from cdviz.world import load_world

    world = load_world("two-rooms")
    plan = reference_plan(world, "mcr-exact", 0.1)
    assert plan.verified, plan.problems
    assert {d.id for d in plan.displaced} == set(plan.metrics.extras["reference_obstacles"])


def test_infeasible_world_says_why():
    """A fixed wall across the corridor: no removal helps; the result says so."""
    world = _world([Obstacle("wall", Box((0.4, 4.0)), (5.0, 2.0, 0.0), movable=False)])
    result = solve_mcr(world, 0.1)
    assert result.status == "infeasible" and not result.feasible
    assert result.cost == math.inf and "every movable obstacle" in result.message


def test_route_waypoints_lie_on_the_path_and_are_spaced():
    """Waypoints keep both ends, lie on the path and are at most `spacing` apart."""
    from cdviz.grid import route_waypoints

    path = solve_mcr(maze_world(), 0.1).path
    points = route_waypoints(path, 0.5)
    assert np.allclose(points[0], path[0]) and np.allclose(points[-1], path[-1])
    assert np.max(_distance_to_polyline(points, path)) < 1e-9
    assert np.max(np.hypot(*np.diff(points[:, :2], axis=0).T)) <= 0.5 + 1e-9


# --------------------------------------------------------------------------- seeding


def _two_walls_and_a_shelf():
    """Two walls of touching disks across a 4 m corridor, and above them one long shelf
    that closes both walls' top: the direct line crosses a disk in each wall (2), the
    detour through the shelf crosses one obstacle."""
    from cdviz.world import PlannerSettings

    disks = tuple(
        Obstacle(id=f"w{k}{j}", shape=Circle(0.5), pose=(x, y, 0.0))
        for k, x in enumerate((2.5, 4.5))
        for j, y in enumerate((-1.5, -0.5, 0.5))
    )
    shelf = Obstacle(id="shelf", shape=Box(size=(3.4, 1.0)), pose=(3.5, 1.5, 0.0))
    return World(
        name="two-walls",
        bounds=(0.0, -2.0, 7.0, 2.0),
        robot=Robot(shape=Circle(0.3), model="omni", start=(0.5, 0.0, 0.0), goal=(6.5, 0.0, 0.0)),
        obstacles=(*disks, shelf),
        planner=PlannerSettings(objective="mcr", horizon=10, M_i=0.7),
    )


def test_seeded_overlap_stage_takes_the_reference_detour():
    """The paper's MPC crosses both walls (2 obstacles); the exact MCR goes through the
    shelf (1); the overlap stage seeded with that route touches just the shelf."""
    from cdviz.grid import seed_route
    from cdviz.overlap import OverlapOptions, run_overlap_stage

    world = _two_walls_and_a_shelf()
    fast = OverlapOptions(compile=False, obstacle_budget=4, fixed_budget=4)
    plain = run_overlap_stage(world, options=dataclasses.replace(fast, mcr_route=False))
    assert plain.reached_goal, plain.message
    assert len(plain.touched) == 2  # the test means something: plain MPC crosses 2

    route, ref = seed_route(world)
    assert ref.optimal and ref.obstacle_ids == ("shelf",)
    assert np.allclose(route[0], world.robot.start) and np.allclose(route[-1], world.robot.goal)
    seeded = run_overlap_stage(
        world,
        options=dataclasses.replace(
            fast,
            guide_route=tuple(tuple(map(float, p)) for p in route),
            route_release=ref.obstacle_ids,
        ),
    )
    assert seeded.reached_goal, seeded.message
    assert seeded.touched == ("shelf",)
    assert seeded.fixed_violations == ()


def test_seed_route_of_a_walled_off_goal_is_empty():
    """No way to the goal even with every movable obstacle gone: no route to follow."""
    wall = Obstacle(id="wall", shape=Circle(3.0), pose=(3.5, 0.0, 0.0), movable=False)
    world = World(
        name="walled",
        bounds=(0.0, -2.0, 7.0, 2.0),
        robot=Robot(shape=Circle(0.3), start=(0.5, 0.0, 0.0), goal=(6.5, 0.0, 0.0)),
        obstacles=(wall,),
    )
    from cdviz.grid import seed_route

    route, ref = seed_route(world)
    assert route.shape == (0, 3) and not ref.feasible


def test_grid_package_does_not_import_plan():
    """cdviz.grid sits below cdviz.plan: importing it (all its modules) loads neither
    cdviz.plan nor cdviz.compare, so plan can import seed_route without a cycle."""
    import subprocess
    import sys

    code = (
        "import pkgutil, importlib, sys, cdviz.grid as g\n"
        "for m in pkgutil.iter_modules(g.__path__):\n"
        "    importlib.import_module('cdviz.grid.' + m.name)\n"
        "bad = [n for n in ('cdviz.plan', 'cdviz.compare') if n in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


# --------------------------------------------------------------------------- MCD search


def _plain_exact_mcd(world: World, resolution: float, **kwargs) -> float:
    """The MCD optimum by the plain exact search (every candidate bit kept, no rounds)."""
    from cdviz.grid.mcd import _candidate_costs
    from cdviz.grid.search import search

    groups = [candidates(world, o, resolution=resolution, **kwargs) for o in world.movable]
    items, base = [], []
    for o, g in zip(world.movable, groups, strict=True):
        base.append(len(items))
        items.extend(Item(o, c.pose, removed=c.removed) for c in g)
    graph = build_graph(world, make_grid(world, resolution, 1), items)
    cost_of, _ = _candidate_costs(world.movable, groups, base)
    out = search(graph, cost_of, greedy=False, deadline=math.inf)
    assert out.exhausted
    return out.cost


MCD_SMALL_WORLDS = {
    "weighted": lambda: weighted_world(heavy=2.0),
    # 12 disks in 10 x 5 m where the greedy pass pays more than the optimum (2.3 > 2.1,
    # 3.38 > 2.78, 2.53 > 2.25 at 0.2 m with 8 x 3 pushes): the rounds must do better.
    "clutter32": lambda: clutter_world(32, n=12, size=(10.0, 5.0), robot=Circle(0.3)),
    "clutter40": lambda: clutter_world(40, n=12, size=(10.0, 5.0), robot=Circle(0.3)),
    "clutter45": lambda: clutter_world(45, n=12, size=(10.0, 5.0), robot=Circle(0.3)),
}


@pytest.mark.parametrize("name", sorted(MCD_SMALL_WORLDS))
def test_lazy_mcd_rounds_find_the_plain_exact_optimum(name):
    """The MCD search's relaxed rounds (price levels for untracked obstacles) end at the
    same optimum as the plain exact search that keeps every candidate bit, and say so."""
    world = MCD_SMALL_WORLDS[name]()
    kwargs = {"directions": 8, "distances": (0.3, 0.6, 1.2)}
    result = solve_mcd(world, 0.2, **kwargs)
    assert result.optimal and result.status == "optimal"
    assert result.cost == pytest.approx(_plain_exact_mcd(world, 0.2, **kwargs))
    if name.startswith("clutter"):
        assert result.cost < result.greedy_cost - 1e-6


@pytest.mark.parametrize("name", sorted(MCD_SMALL_WORLDS) + ["tutorial"])
def test_mcd_lower_bound_never_above_the_proven_optimum(name):
    """Where the exhaustive search finishes, every lower bound the MCD search states (cut
    off at once, after a few rounds, or at the end) is positive and at most the proven
    optimum, and the finished search's bound equals its cost."""
    from cdviz.world import load_world

    if name == "tutorial":
        world, kwargs = load_world(name), {}
    else:
        world, kwargs = MCD_SMALL_WORLDS[name](), {"distances": (0.3, 0.6, 1.2)}
    res = 0.2
    full = solve_mcd(world, res, **kwargs)
    assert full.optimal and full.lower_bound == pytest.approx(full.cost)
    for limit in (0.0, 0.05, 0.2):
        cut = solve_mcd(world, res, time_limit=limit, **kwargs)
        assert cut.lower_bound <= full.cost + 1e-9, (limit, cut.lower_bound, full.cost)
        # Even with no time at all the bottleneck bound is stated (every path here must
        # move something).
        assert cut.lower_bound > 0
        assert cut.cost >= full.cost - 1e-9  # and nothing claims to beat the optimum


def test_mcd_without_late_bound_returns_the_greedy_path_when_time_is_up():
    """A route search (``late_bound=False``) whose time is up after the greedy pass
    returns that pass's path and claims no bound; with time left it searches as usual."""
    world = MCD_SMALL_WORLDS["clutter32"]()
    kwargs = {"directions": 8, "distances": (0.3, 0.6, 1.2)}
    late = solve_mcd(world, 0.2, time_limit=0.0, late_bound=False, **kwargs)
    assert late.feasible and late.status == "time_limit" and not late.optimal
    assert late.lower_bound == 0.0 and late.cost == pytest.approx(late.greedy_cost)
    bounded = solve_mcd(world, 0.2, time_limit=0.0, **kwargs)
    assert bounded.lower_bound > 0  # the reference still states its bound
    timely = solve_mcd(world, 0.2, late_bound=False, **kwargs)
    assert timely.optimal and timely.cost < late.cost - 1e-6  # the rounds still run


def test_mcd_default_grids_of_the_shipped_worlds_stay_in_budget():
    """The references' own grid choice (reference_grid) keeps every shipped world within
    the node budgets, finer where the world is small."""
    from cdviz.grid import reference_grid
    from cdviz.grid.lattice import REFERENCE_NODE_OBSTACLES, REFERENCE_NODES, node_count
    from cdviz.world import load_world, shipped_worlds

    for name in shipped_worlds():
        world = load_world(name)
        res, k = reference_grid(world)
        nodes = node_count(world, res, k)
        assert nodes <= REFERENCE_NODES
        assert nodes * len(world.movable) <= REFERENCE_NODE_OBSTACLES
    assert reference_grid(load_world("tutorial")) == (0.1, 16)
    assert reference_grid(load_world("roomba")) == (0.1, 1)


# --------------------------------------------------------------------------- gap


def test_gap_compares_only_verified_plans():
    """An unverified plan (the stuck gate's MCR reference: stage 2 cannot clear the gate)
    is no solution: its side shows 'unverified', the gap is None and the row says why,
    while its raw figures stay in the report."""
    world = stuck_gate_world()
    failed = reference_plan(world, "mcr-exact", 0.1)
    assert not failed.verified
    report = gap_report(
        world, two_stage={"mcr": failed, "mcd": failed}, reference={"mcr": failed, "mcd": failed}
    )
    for objective in ("mcr", "mcd"):
        part = report[objective]
        assert part["gap"] is None
        assert part["ours"]["value"] is None and part["reference"]["value"] is None
        assert part["excluded"] == ["ours not verified", "reference not verified"]
        # The raw figure is kept, not compared: 0, it moved nothing (as a solution that
        # would look perfect).
        assert part["ours"]["weight"] == 0.0 and part["ours"]["verified"] is False
    rows = [r for r in gap_table([report]).splitlines()[2:] if r.startswith("| test")]
    assert len(rows) == 2
    assert all("| unverified | unverified | - |" in r for r in rows)


def _save(world: World, path) -> str:
    from cdviz.world import save_world

    save_world(world, path)
    return str(path)


def test_gap_gives_an_unhandled_world_an_error_row_and_prints_the_table(tmp_path, capsys):
    """A non-circular unicycle cannot follow the grid reference: `cdviz gap` on it and
    a good world prints the whole table, the good world's rows with numbers, the
    unicycle's reference side 'error' with the reason, and exits 1."""
    from cdviz.cli import main

    good = small_wall_world()
    good = dataclasses.replace(good, name="good")
    bad = dataclasses.replace(
        good,
        name="box-unicycle",
        robot=dataclasses.replace(good.robot, shape=Box((0.5, 0.3)), model="unicycle"),
    )
    code = main(["gap", _save(good, tmp_path / "good.json"), _save(bad, tmp_path / "bad.json")])
    out = capsys.readouterr().out
    assert code == 1
    rows = [r for r in out.splitlines() if r.startswith("| good") or r.startswith("| box")]
    assert len(rows) == 4
    good_rows = [r for r in rows if r.startswith("| good")]
    assert all("error" not in r for r in good_rows)
    bad_rows = [r for r in rows if r.startswith("| box-unicycle")]
    assert all("| error |" in r and "unicycle robot must be circular" in r for r in bad_rows)
    assert "not on any plan's displacement" in out  # the note says what the bound bounds


# --------------------------------------------------------------------------- removal


def removal_world(weight: float, push_room: bool = True) -> World:
    """A 4 m corridor closed at x = 5 by posts: between the top two a removable box
    (weight `weight`) closes a gap; with `push_room` the gap below the middle post holds
    a pushable disk that can be pushed along the corridor out of it (else a fixed post)."""
    obstacles = [
        Obstacle("post-top", Box((0.4, 1.0)), (5.0, 3.5, 0.0), movable=False),
        Obstacle("post-mid", Box((0.4, 1.0)), (5.0, 1.5, 0.0), movable=False),
        Obstacle("gate", Box((0.4, 1.0)), (5.0, 2.5, 0.0), motion="remove", weight=weight),
    ]
    if push_room:
        obstacles.append(Obstacle("disk", Circle(0.5), (5.0, 0.5, 0.0)))
    else:
        obstacles.append(Obstacle("post-low", Box((0.4, 1.0)), (5.0, 0.5, 0.0), movable=False))
    return _world(
        obstacles, bounds=(0.0, 0.0, 10.0, 4.0), start=(1.0, 2.5, 0.0), goal=(9.0, 2.5, 0.0)
    )


def door_or_disk_world() -> World:
    """A 4 m corridor closed at x = 5: between two fixed posts a rotate-only bar (2 m,
    turned about its middle) closes a 2 m gap; below the lower post a rigid disk closes
    the other gap and can be pushed along the corridor out of it."""
    return _world(
        [
            Obstacle("post-top", Box((0.4, 0.5)), (5.0, 3.75, 0.0), movable=False),
            Obstacle("post-mid", Box((0.4, 0.5)), (5.0, 1.25, 0.0), movable=False),
            Obstacle("door", Box((0.2, 2.0)), (5.0, 2.5, 0.0), motion="rotate"),
            Obstacle("disk", Circle(0.45), (5.0, 0.5, 0.0)),
        ],
        start=(1.0, 2.5, 0.0),
        goal=(9.0, 2.5, 0.0),
    )


def test_mcd_swings_a_door_rather_than_push_a_disk_since_turns_cost_nothing():
    """The MCD objective (`mcd_cost`) sums translations only, so the search prices a
    turn of a rotate-only obstacle at TURN_TIE x its arc: the door's candidates rank by
    angle at a thousandth of their arc, and the optimum swings the door (cost about
    0.002) where pricing the full arc (1.58 m for a quarter turn) pushed the disk about
    1.1 m. The reference plan built from it verifies and displaces 0 m."""
    from cdviz.grid.mcd import TURN_TIE
    from cdviz.result import mcd_cost

    world = door_or_disk_world()
    door = world.obstacle("door")
    group = candidates(world, door, resolution=0.1)
    assert group[0].cost == 0.0 and len(group) == 7
    for c in group[1:]:
        turn = abs(c.pose[2] - door.pose[2])
        assert c.pose[:2] == door.pose[:2]
        assert c.cost == pytest.approx(TURN_TIE * door.shape.extent * turn)
    result = solve_mcd(world, 0.1)
    assert result.optimal and result.obstacle_ids == ("door",)
    assert result.cost < 0.01
    plan = reference_plan(world, "mcd-reference", 0.1)
    assert plan.verified, plan.problems
    assert mcd_cost(world, plan) == 0.0
    assert [d.id for d in plan.displaced] == ["door"] and plan.displaced[0].rotation > 0.3


def test_mcr_counts_a_removable_obstacle_like_any_movable_one():
    """MCR: a removable obstacle is removed at its weight exactly as a movable one is;
    a heavy gate makes the exact MCR take the pushable disk instead."""
    light = solve_mcr(removal_world(0.5), 0.1)
    assert light.optimal and light.obstacle_ids == ("gate",) and light.cost == 0.5
    heavy = solve_mcr(removal_world(3.0), 0.1)
    assert heavy.optimal and heavy.obstacle_ids == ("disk",) and heavy.cost == 1.0


def test_mcd_removal_has_one_candidate_costing_its_weight_and_needs_no_room():
    """MCD: a removable obstacle's candidates are its own pose and 'removed' at its
    weight, with no footprint; wedged between fixed posts (no room for any push) it is
    still removed, it is listed in `removed` (not in `targets`) and the cost is its
    weight; a dear gate loses to pushing the disk aside."""
    world = removal_world(0.4, push_room=False)
    gate = world.obstacle("gate")
    group = candidates(world, gate, resolution=0.1)
    assert [(c.cost, c.removed) for c in group] == [(0.0, False), (0.4, True)]
    result = solve_mcd(world, 0.1)
    assert result.optimal
    assert result.obstacle_ids == ("gate",) and result.removed == ("gate",)
    assert result.targets == () and result.cost == pytest.approx(0.4)
    # The path goes through where the gate stood: only a removal opens it.
    hit, inside = path_overlaps(world, result.path)
    assert inside and hit == {"gate"}
    dear = solve_mcd(removal_world(50.0), 0.1)
    assert dear.optimal and dear.removed == () and dear.obstacle_ids == ("disk",)
    assert dear.cost < 50.0 and dear.targets[0][0] == "disk"


def test_mcd_with_removal_matches_the_plain_exact_search():
    """With a removable obstacle among pushable ones, the MCD rounds find the plain exact
    search's optimum (removal candidates included)."""
    for weight in (0.3, 1.0, 5.0):
        world = removal_world(weight)
        kwargs = {"directions": 8, "distances": (0.3, 0.6, 1.2)}
        result = solve_mcd(world, 0.2, **kwargs)
        assert result.optimal
        assert result.cost == pytest.approx(_plain_exact_mcd(world, 0.2, **kwargs))


def test_reference_plans_remove_a_wedged_gate_end_to_end():
    """Both references on the wedged removable gate become verified plans that remove it
    (stage 2 lifts it, no room needed); the MCD plan's cost (mcd_cost: displacement +
    removed weight) is the gate's weight, which is also the grid cost, and the gap
    report compares exactly that."""
    from cdviz.result import mcd_cost

    world = removal_world(0.4, push_room=False)
    mcd = reference_plan(world, "mcd-reference", 0.1)
    mcr = reference_plan(world, "mcr-exact", 0.1)
    for plan in (mcd, mcr):
        assert plan.verified, plan.problems
        assert plan.removed == ("gate",)
    assert mcd_cost(world, mcd) == pytest.approx(0.4)
    assert mcd.metrics.extras["reference_cost"] == pytest.approx(0.4)
    report = gap_report(
        world, two_stage={"mcr": mcr, "mcd": mcd}, reference={"mcr": mcr, "mcd": mcd}
    )
    assert report["mcd"]["compared"] == "mcd_cost"
    assert report["mcd"]["reference"]["value"] == pytest.approx(0.4)
    assert report["mcr"]["reference"]["value"] == pytest.approx(0.4)
    assert report["mcd"]["gap"] == 0.0


def test_half_turn_symmetric_robots_copy_half_their_rasters(monkeypatch):
    """A box looks the same turned half way round, so its rasters at heading k + K/2 are
    copied from heading k: the occupancy is identical to computing every heading (nodes,
    turns, item bits, blocked and crossing edges). An L-shaped robot is not symmetric
    and an odd heading count has no opposite pairs."""
    import numpy as np

    import cdviz.grid.occupancy as occupancy_module
    from cdviz.grid.cspace import Item, RobotCSpace
    from cdviz.grid.lattice import make_grid

    world = load_world("tutorial")  # a box robot among movable boxes and a wedge
    assert occupancy_module.half_turn_symmetric(world, 8)
    assert not occupancy_module.half_turn_symmetric(world, 7)
    assert not occupancy_module.half_turn_symmetric(load_world("abcd"), 8)  # the L robot
    grid = make_grid(world, 0.12, 8, len(world.movable))
    items = [Item(o, o.pose) for o in world.movable]
    robot = RobotCSpace(world, grid)
    mirrored = occupancy_module.occupancy(world, grid, robot, items)
    monkeypatch.setattr(occupancy_module, "half_turn_symmetric", lambda world, k: False)
    full = occupancy_module.occupancy(world, grid, robot, items)
    for name in ("free", "turn_free", "node_words", "turn_words"):
        assert np.array_equal(getattr(mirrored, name), getattr(full, name)), name
    assert mirrored.blocked_edges == full.blocked_edges
    assert mirrored.extras == full.extras


def test_grid_hulls_are_the_convex_hull_counter_clockwise():
    """hull_ccw (the c-space pieces' hulls) gives the vertices qhull gives, in
    counter-clockwise order, on random clouds and on Minkowski sums of boxes (repeated
    and collinear points included); a single point stays a point; a flat set is refused
    with a clear error rather than a degenerate piece."""
    from scipy.spatial import ConvexHull

    from cdviz.grid.cspace import hull_ccw

    rng = np.random.default_rng(7)
    box = np.array([[-0.3, -0.2], [0.3, -0.2], [0.3, 0.2], [-0.3, 0.2]])
    clouds = [rng.normal(size=(n, 2)) for n in (3, 5, 16, 40)]
    clouds += [(box[:, None, :] + (0.5 * box)[None, :, :]).reshape(-1, 2)]  # collinear
    clouds += [np.vstack([box, box, [[0.0, -0.2]]])]  # repeated, and one on an edge
    for pts in clouds:
        hull = hull_ccw(pts)
        expected = pts[ConvexHull(pts).vertices]
        assert sorted(map(tuple, hull)) == sorted(map(tuple, expected))
        x, y = hull[:, 0], hull[:, 1]
        signed = np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) / 2
        assert signed > 0  # counter-clockwise
        assert math.isclose(signed, ConvexHull(pts).volume)
    assert hull_ccw(np.array([[1.0, 2.0], [1.0, 2.0]])).tolist() == [[1.0, 2.0]]
    with pytest.raises(CdvizError, match="collinear"):
        hull_ccw(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]))


@pytest.mark.parametrize("world", [small_wall_world(), door_or_disk_world()], ids=["wall", "door"])
def test_mcd_hands_over_its_greedy_path_before_the_exact_search(world):
    """``on_greedy`` is called once, before the exact search, with the greedy pass's
    answer: status ``greedy``, no bound, its cost the final result's ``greedy_cost``
    and never below the exact optimum; its targets clear its own path (shapely), so it
    is a route a planner can use while the exact search runs. A greedy search (no
    exact one follows) calls nothing."""
    seen = []
    result = solve_mcd(world, 0.1, on_greedy=seen.append)
    assert result.optimal and len(seen) == 1
    greedy = seen[0]
    assert greedy.status == "greedy" and not greedy.optimal and greedy.lower_bound == 0.0
    assert greedy.cost == pytest.approx(result.greedy_cost)
    assert greedy.cost >= result.cost - 1e-9
    moved = world
    for oid, pose in greedy.targets:
        moved = moved.replace_obstacle(dataclasses.replace(moved.obstacle(oid), pose=pose))
    hit, inside = path_overlaps(moved, greedy.path)
    assert inside and not hit
    seen.clear()
    solve_mcd(world, 0.1, method="greedy", on_greedy=seen.append)
    assert seen == []


def test_the_grid_searches_run_with_the_cycle_collector_paused_and_switch_it_back_on():
    """solve_mcr and solve_mcd pause Python's cycle collector while they run (their many
    small containers form no cycles) and switch it back on after, also when the search
    ends in an error; a caller that had it off finds it off."""
    import gc

    from cdviz.errors import CancelledError

    world = load_world("tutorial")
    seen: list[bool] = []

    def watch() -> bool:
        seen.append(gc.isenabled())
        return False

    assert gc.isenabled()
    assert solve_mcr(world, 0.2, cancel=watch).feasible
    assert solve_mcd(world, 0.2, headings=1, cancel=watch, time_limit=5.0).feasible
    assert seen and not any(seen)
    assert gc.isenabled()
    with pytest.raises(CancelledError):
        solve_mcr(world, 0.2, cancel=lambda: True)
    assert gc.isenabled()
    gc.disable()
    try:
        solve_mcr(world, 0.2)
        assert not gc.isenabled()
    finally:
        gc.enable()
