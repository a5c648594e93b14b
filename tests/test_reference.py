"""Grid references: exact and greedy MCR on worlds with known optima, bounds, paths."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import shapely

from cdviz.geometry import footprint, swept_footprint
from cdviz.reference import _build_graph, _make_grid, _movable_items, solve_mcr
from cdviz.world import Box, Circle, Obstacle, Polygon, Robot, World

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
    graph = _build_graph(world, _make_grid(world, 0.2, 1), _movable_items(world))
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
