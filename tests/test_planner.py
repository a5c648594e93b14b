"""The default planner (cdviz.planner): candidates, refinement, repair, anytime, cancel.

Real solver, real grid searches, real worker process; small worlds so each test
takes a few seconds. Budgets are generous so no result depends on machine load.
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
import time

import numpy as np
import pytest

from cdviz.cancel import CancelToken
from cdviz.errors import CancelledError, CdvizError
from cdviz.overlap import DEFAULT_CACHE, SolverCache, structure_for
from cdviz.overlap.codegen import fallback_structure
from cdviz.plan import solve as two_stage
from cdviz.plan import verify_plan
from cdviz.planner import solve, warm_up
from cdviz.planner.refine import metric, score, weighted_count
from cdviz.planner.routes import NODE_BUDGET, grid_size, mcr_route
from cdviz.world import Box, Circle, Obstacle, PlannerSettings, Robot, World, load_world

BUDGET = 60.0  # [s] large: every candidate runs, so results do not depend on load
needs_worker = pytest.mark.skipif(
    os.environ.get("CDVIZ_PLANNER_WORKERS") == "1",
    reason="asserts what the search process beside this one does, or the order of runs "
    "with it; inline, every grid search runs before the first depth step or MPC run",
)
"""For tests of the worker's part: ``CDVIZ_PLANNER_WORKERS=1`` runs no search process."""


def disk_world(name: str, obstacles: list[Obstacle], objective: str, **robot) -> World:
    robot = {"start": (1.0, 0.0, 0.0), "goal": (9.0, 0.0, 0.0), **robot}
    return World(
        name=name,
        bounds=(0.0, -3.0, 10.0, 3.0),
        robot=Robot(shape=Circle(0.3), **robot),
        obstacles=tuple(obstacles),
        planner=PlannerSettings(objective=objective),  # type: ignore[arg-type]
    )


def for_mcr(world: World) -> World:
    """``world`` with its planner's objective set to MCR."""
    return dataclasses.replace(world, planner=dataclasses.replace(world.planner, objective="mcr"))


CHANNEL = 0.34
"""Height of the channel under the wall [m]: a 0.2 m thin box robot passes it, the depth
map's covering circles (0.36 m across, plus its margin to fixed obstacles) do not."""


def channel_world() -> World:
    """Fixed blocks at x 3..7 leave two ways for a thin box robot: a gap in the middle
    shut by a rotate-only circle (no turn of a circle clears anything), and a channel
    below, as tall as the box plus 7 cm on each side, holding two translate-only bars,
    each of which must slide about 2.8 m, farther than any push the grid's displacement
    search tries (3 robot diameters). The depth routes cannot use the channel (their
    covering circles do not fit it), so only the MCR route goes that way, and only once
    the circle counts as fixed."""
    top = -3.0 + CHANNEL  # the channel's ceiling, the wall's underside
    wall_b = -0.2 - top
    bar = Box((2.0, CHANNEL - 0.04))
    return World(
        name="channel",
        bounds=(0.0, -3.0, 10.0, 3.0),
        robot=Robot(shape=Box((0.6, 0.2)), start=(1.0, 0.4, 0.0), goal=(9.0, 0.4, 0.0)),
        obstacles=(
            Obstacle("wall-a", Box((4.0, 2.0)), pose=(5.0, 2.0, 0.0), movable=False),
            Obstacle(
                "wall-b", Box((4.0, wall_b)), pose=(5.0, top + wall_b / 2, 0.0), movable=False
            ),
            Obstacle("stuck", Circle(0.55), pose=(5.0, 0.4, 0.0), motion="rotate"),
            Obstacle("bar-1", bar, pose=(4.0, -3.0 + CHANNEL / 2, 0.0), motion="translate"),
            Obstacle("bar-2", bar, pose=(6.0, -3.0 + CHANNEL / 2, 0.0), motion="translate"),
        ),
        planner=PlannerSettings(objective="mcr"),
    )


def test_free_path_world_displaces_nothing_for_mcd():
    """Where a collision-free path exists, MCD moves nothing (the paper's MPC grazes)."""
    world = disk_world(
        "free",
        [
            Obstacle(f"c{i}", Circle(0.5), pose=(3.0 + 2 * i, 0.3 * (-1) ** i, 0.0))
            for i in range(3)
        ],
        "mcd",
    )
    plan = solve(world, time_budget=10.0)  # the free plan verifies in well under 10 s
    assert plan.verified, plan.problems
    assert plan.displaced == ()
    assert verify_plan(world, plan) == ()
    paper = two_stage(world, seed="off")
    assert paper.displaced, "the world no longer shows the paper's MPC grazing"


def test_only_a_repair_round_finds_the_plan():
    """MCD: every first-round candidate runs into the rotate-only circle, which stage 2
    cannot clear; made fixed, the next round slides the two bars out of the channel."""
    world = channel_world()
    world = dataclasses.replace(world, planner=PlannerSettings(objective="mcd"))
    plan = solve(world, time_budget=20.0)  # no verified plan in round 1: nothing is cut
    assert plan.verified, plan.problems
    assert "+repair" in metric(plan, "candidate")
    assert {d.id for d in plan.displaced} == {"bar-1", "bar-2"}
    first_round = [c for c in metric(plan, "candidates") if "+repair" not in c["name"]]
    assert first_round and not any(c["verified"] for c in first_round)
    assert not two_stage(world, seed="off").verified


def test_mcr_fixes_what_stage_two_could_not_clear_within_the_round():
    """MCR on the same world: once stage 2 reports the circle unclearable, an exact search
    with it fixed runs in the first round (no repair round needed) and slides the bars;
    before it, every candidate had failed."""
    world = channel_world()
    plan = solve(world, time_budget=20.0)
    assert plan.verified, plan.problems
    assert verify_plan(world, plan) == ()
    assert metric(plan, "candidate").startswith("mcr-fixed")
    assert {d.id for d in plan.displaced} == {"bar-1", "bar-2"}
    names = [c["name"] for c in metric(plan, "candidates")]
    fixed = next(k for k, n in enumerate(names) if n.startswith("mcr-fixed"))
    assert not any(c["verified"] for c in metric(plan, "candidates")[:fixed])


def test_no_plan_says_which_obstacle_and_which_limit():
    """When nothing verifies, the first problem is one line naming the obstacle and limit."""
    door = Obstacle("door", Circle(0.6), pose=(5.0, 0.4, 0.0), motion="rotate")
    world = disk_world(
        "shut",
        [
            Obstacle("wall-a", Box((0.4, 2.0)), pose=(5.0, 2.0, 0.0), movable=False),
            Obstacle("wall-b", Box((0.4, 2.8)), pose=(5.0, -1.6, 0.0), movable=False),
            door,
        ],
        "mcr",
        start=(1.0, 0.4, 0.0),
        goal=(9.0, 0.4, 0.0),
    )
    plan = solve(world, time_budget=BUDGET)
    assert not plan.verified
    line = plan.problems[0]
    assert line.startswith("no verified plan") and "\n" not in line
    assert "'door'" in line and "motion rotate" in line


@needs_worker
def test_mcd_starts_no_mpc_run_it_has_no_time_for():
    """MCD on a world whose grid routes the robot drives: with less budget left than
    MCD_MPC_NEEDS_S, neither the paper's MPC nor a route follower is started (one step
    of it may outlast the budget), while the depth steps run; with a large budget the
    paper's MPC does run (the rule is about time, not about dropping it)."""
    from cdviz.planner.rounds import MCD_MPC_NEEDS_S

    world = load_world("tutorial")
    assert world.planner.objective == "mcd"
    budget = 0.8 * MCD_MPC_NEEDS_S
    names = [c["name"] for c in metric(solve(world, time_budget=budget), "candidates")]
    assert any(n.startswith("depth") for n in names), names
    assert not any(n.startswith("paper") or n.endswith("/follow") for n in names), names
    roomy = [c["name"] for c in metric(solve(world, time_budget=BUDGET), "candidates")]
    assert "paper" in roomy, roomy


def _planned(world: World, objective: str) -> list[tuple[str, str, dict]]:
    """The round's searches for ``world``, (label, kind, options) in the worker's order."""
    from types import SimpleNamespace

    from cdviz.planner.rounds import _searches

    run = SimpleNamespace(budget_s=BUDGET, settings=world.planner, objective=objective)
    return _searches(run, world)


def _queue(world: World, objective: str) -> list[tuple[str, bool, bool]]:
    """The search process's queue for ``world``: (kind, one_heading, coarse) in order,
    kind ``turns`` for a displacement search with only the rotate-only obstacles free."""
    return [
        (
            "turns" if options.get("turns_only") else kind,
            options["one_heading"],
            options.get("coarse", False),
        )
        for _, kind, options in _planned(world, objective)
    ]


@pytest.mark.parametrize("objective", ["mcd", "mcr"])
def test_depth_search_over_headings_starts_from_the_quick_ones_limits(objective):
    """A box robot on a world of bounded pushes gets two depth searches, at the start
    heading and over headings. For either objective the second starts from the depth
    limits the first learnt (:class:`FeedbackSearch` ``limits_from``)."""
    from types import SimpleNamespace

    from cdviz.generate import generate_world
    from cdviz.planner.rounds import _depth_searches

    world = generate_world("bounded", 43, 5)
    assert not isinstance(world.robot.shape, Circle)
    run = SimpleNamespace(settings=world.planner, objective=objective, cache=None)
    searches, _ = _depth_searches(run, world)
    quick, over = searches
    assert quick.one_heading and not over.one_heading
    assert quick.limits_from is None
    assert over.limits_from is quick


@needs_worker
def test_mcr_depth_search_over_headings_avoids_what_the_quick_one_could_not_clear():
    """MCR on bounded-s43-005: the first depth route (start heading) goes into a bounded
    obstacle stage 2 cannot push far enough. The depth search over headings starts from
    the limit that taught, so its first route keeps out of that depth and verifies; it
    used to run into the same obstacle. The returned plan verifies (exact checks)."""
    from cdviz.generate import generate_world

    world = for_mcr(generate_world("bounded", 43, 5))
    plan = solve(world, time_budget=5.0)
    assert plan.verified, plan.problems
    assert verify_plan(world, plan) == ()
    tried = {c["name"]: c for c in metric(plan, "candidates")}
    quick, over = tried["depth-1h#1"], tried["depth#1"]
    assert not quick["verified"] and "max_displacement" in quick["note"], quick
    assert over["verified"], over


def test_mcd_searches_the_full_grid_over_headings_first():
    """MCD with a box robot: the worker's queue is the quick free-route (MCR) search,
    the full displacement search over headings (the only one that plans turns on the
    planner's grid: queued behind the others it came in after the budget on dense
    fields, where its route was the best), the one at the start heading, a coarse one
    over headings (4 headings, half the nodes, its route named ``mcd-c``), then MCR over
    headings. With limited motions (rotate-only doors) the quick one at the start
    heading comes first, then the full one, then the coarse one. A disk has one
    heading: MCR, then MCD.
    The coarse route is a real search: it reaches the goal on tutorial."""
    from cdviz.generate import generate_world
    from cdviz.planner.routes import COARSE_MCD_HEADINGS, mcd_route

    world = load_world("tutorial")
    assert not isinstance(world.robot.shape, Circle)
    assert _queue(world, "mcd") == [
        ("mcr", True, False),
        ("mcd", False, False),
        ("mcd", True, False),
        ("mcd", False, True),
        ("mcr", False, False),
    ]
    disk = dataclasses.replace(
        world, robot=dataclasses.replace(world.robot, shape=Circle(radius=0.25))
    )
    assert _queue(disk, "mcd") == [("mcr", False, False), ("mcd", False, False)]
    # Rotate-only doors (limited motions): the quick search at the start heading, the
    # two with only the doors free to move (planner grid, coarse MCR grid), then the
    # full one over headings, then the coarse one.
    doors = generate_world("doors-rotate", 13, 0)
    assert not isinstance(doors.robot.shape, Circle)
    assert _queue(doors, "mcd") == [
        ("mcr", True, False),
        ("mcd", True, False),
        ("turns", False, False),
        ("turns", False, True),
        ("mcd", False, False),
        ("mcd", False, True),
        ("mcr", False, False),
    ]
    # MCR searches the doors-only route too, priced by weight (it moves only doors).
    turns = [o for _, _, o in _planned(doors, "mcr") if o.get("turns_only")]
    assert [o.get("coarse", False) for o in turns] == [False, True]
    assert {o["price"] for o in turns} == {"weight"}
    # Bounded pushes, no doors: no such search.
    bounded = generate_world("bounded", 13, 0)
    assert not any(kind == "turns" for kind, _, _ in _queue(bounded, "mcd"))
    coarse = mcd_route(world, coarse=True, time_limit=BUDGET)
    full = mcd_route(world, time_limit=BUDGET)
    assert coarse is not None and full is not None
    assert coarse.name == "mcd-c"
    assert coarse.resolution >= full.resolution
    assert len(set(np.round(coarse.path[1:-1, 2], 6))) <= COARSE_MCD_HEADINGS
    assert np.allclose(coarse.path[-1], world.robot.goal)


def test_the_mcd_queue_cuts_each_exact_search_short_after_its_greedy_pass():
    """MCD with a box robot and no limited motions: each of the worker's displacement
    searches runs its exact search for at most ``EXACT_AFTER_GREEDY_S`` after its greedy
    pass (the searches behind it wait for it); with limited motions (rotate-only doors)
    they keep their whole limit. ``exact_s`` is a real cut: on polygons-s43-001, at the
    start heading, the exact search turns the greedy route (0.907 m) into the optimal one
    (0.624 m) given time; cut at once, the route is the greedy one, not proved optimal."""
    from cdviz.generate import generate_world
    from cdviz.planner.rounds import EXACT_AFTER_GREEDY_S
    from cdviz.planner.routes import mcd_route

    cuts = [o.get("exact_s") for _, kind, o in _planned(load_world("tutorial"), "mcd")]
    assert cuts == [None, EXACT_AFTER_GREEDY_S, EXACT_AFTER_GREEDY_S, EXACT_AFTER_GREEDY_S, None]
    doors = generate_world("doors-rotate", 13, 0)
    assert all("exact_s" not in o for _, _, o in _planned(doors, "mcd"))

    world = generate_world("polygons", 43, 1)
    greedy = []
    cut = mcd_route(world, one_heading=True, time_limit=10.0, exact_s=0.0, on_greedy=greedy.append)
    full = mcd_route(world, one_heading=True, time_limit=10.0)
    assert cut is not None and full is not None and len(greedy) == 1
    assert np.array_equal(cut.path, greedy[0].path) and cut.status == "time_limit"
    assert full.status == "optimal" and full.cost < cut.cost - 0.1


@pytest.mark.parametrize(("seed", "index", "coarse"), [(23, 1, False), (43, 5, True)])
def test_a_route_only_the_doors_clear_is_searched_and_driven_it_displaces_nothing(
    seed: int, index: int, coarse: bool
) -> None:
    """MCD counts no turns. On these doors-rotate worlds (rotate-only doors, pushable
    disks) a route exists that the doors' turns alone clear: the displacement search
    with every pushable obstacle held fixed finds it (s23-001 on the planner's grid,
    s43-005 on the coarse MCR grid, whose nodes see that passage). Its route overlaps
    only doors, and driven in the original world it is a verified plan (exact check,
    the whole trajectory) that pushes nothing: total displacement 0. Where its grid
    sees no such passage it has no route at all (it never pushes)."""
    from cdviz.generate import generate_world
    from cdviz.planner.refine import drive_route
    from cdviz.planner.routes import mcd_route
    from cdviz.result import mcd_cost

    world = generate_world("doors-rotate", seed, index)
    doors = {o.id for o in world.movable if o.motion == "rotate"}
    assert doors and len(doors) < len(world.movable)  # pushable obstacles too
    route = mcd_route(world, turns_only=True, coarse=coarse, time_limit=BUDGET)
    assert route is not None
    assert route.name == ("mcd-turns-c" if coarse else "mcd-turns")
    assert set(route.obstacle_ids) <= doors
    plan = drive_route(world, world.planner, route)
    assert plan.verified and verify_plan(world, plan) == ()
    assert {d.id for d in plan.displaced} <= doors
    assert mcd_cost(world, plan) == 0.0
    # The MCR search of it (priced by weight) is the same route, moving only doors.
    by_weight = mcd_route(world, turns_only=True, coarse=coarse, price="weight", time_limit=BUDGET)
    assert by_weight is not None and by_weight.name.startswith("mcdw-turns")
    assert set(by_weight.obstacle_ids) <= doors
    # It never pushes: on the other grid of s43-005 no doors-only passage lines up, so
    # it has no route, where the search free to push everything has one that pushes.
    if coarse:
        assert mcd_route(world, turns_only=True, time_limit=BUDGET) is None
        pushing = mcd_route(world, time_limit=BUDGET)
        assert pushing is not None and not set(pushing.obstacle_ids) <= doors


def test_mcr_searches_a_coarser_grid_over_headings_too_which_can_see_what_the_fine_one_misses():
    """MCR with a box robot: after the quick and the full MCR searches, one over headings
    at a spacing of at least 0.2 m (``mcr-c``). A grid sees a passage only where its
    nodes and headings fall right: on circles-dense-s17-002 the planner's grid (0.106 m,
    8 headings) removes 4 obstacles, the coarse one 3, and that plan verifies (shapely,
    whole trajectory), so the planner's best plan removes 3. A disk robot has no such
    search (one heading, and its grid is fine enough); neither has MCD."""
    from cdviz.generate import generate_world
    from cdviz.planner.refine import drive_route
    from cdviz.planner.routes import COARSE_MCR_SPACING

    world = for_mcr(generate_world("circles-dense", 17, 2))
    assert not isinstance(world.robot.shape, Circle)
    assert _queue(world, "mcr") == [
        ("mcr", True, False),
        ("mcr", False, False),
        ("mcr", False, True),
        ("mcd", True, False),
        ("mcd", False, False),
    ]
    assert ("mcr", False, True) not in _queue(world, "mcd")
    disk = dataclasses.replace(
        world, robot=dataclasses.replace(world.robot, shape=Circle(radius=0.25))
    )
    assert ("mcr", False, True) not in _queue(disk, "mcr")
    fine = mcr_route(world, time_limit=BUDGET)
    coarse = mcr_route(world, coarse=True, time_limit=BUDGET)
    assert fine is not None and coarse is not None
    assert coarse.name == "mcr-c" and coarse.resolution >= COARSE_MCR_SPACING
    assert fine.status == coarse.status == "optimal"
    assert (fine.cost, coarse.cost) == (4.0, 3.0)
    plan = drive_route(world, world.planner, coarse)
    assert plan.verified and verify_plan(world, plan) == ()
    assert weighted_count(world, plan) == 3
    best = solve(world, time_budget=BUDGET)
    assert best.verified and weighted_count(world, best) <= 3


def test_with_weights_the_coarse_mcr_search_comes_before_the_count_search_over_headings():
    """Where weights differ, MCR also searches by count; the coarse search over headings
    comes right after the fine one, ahead of the count search over headings (on
    rooms-s29-001 the coarse route is the best and, behind the count search, came in
    at 1.63 s of 1.8). The coarse route there is a real, better route: its count is below
    the fine one's weighted count."""
    from types import SimpleNamespace

    from cdviz.generate import generate_world
    from cdviz.planner.rounds import _searches

    world = generate_world("rooms", 29, 1)
    assert len({o.weight for o in world.movable}) > 1
    assert not isinstance(world.robot.shape, Circle)
    run = SimpleNamespace(budget_s=BUDGET, settings=world.planner, objective="mcr")
    labels = [(label, options["one_heading"]) for label, kind, options in _searches(run, world)]
    assert labels[:5] == [
        ("MCR", True),
        ("MCR count", True),
        ("MCR", False),
        ("MCR coarse", False),
        ("MCR count", False),
    ]
    fine = mcr_route(world, time_limit=BUDGET)
    coarse = mcr_route(world, coarse=True, time_limit=BUDGET)
    assert fine is not None and coarse is not None
    assert coarse.cost < fine.cost


def test_the_coarse_mcr_grid_has_more_headings_which_can_see_what_eight_miss():
    """The coarse MCR grid is finer in heading than the planner's (16 against 8): on
    boxes-s23-004 (a box robot in a box field) every 8-heading grid removes 3 obstacles,
    the coarse one 2, and that plan verifies (shapely, whole trajectory). A disk keeps
    its one heading, and the coarse grid never has more nodes than the fine one."""
    from cdviz.generate import generate_world
    from cdviz.planner.refine import drive_route
    from cdviz.planner.routes import COARSE_MCR_HEADINGS, PLANNER_HEADINGS, coarse_mcr_grid

    assert coarse_mcr_grid(0.106, 8) == (0.2, 16)
    assert coarse_mcr_grid(0.15, 8) == (0.2, 14)  # 8 x (0.2 / 0.15)^2 = 14.2 nodes' worth
    assert coarse_mcr_grid(0.2, 8) == (0.2, 8)  # a large world: no more nodes
    assert coarse_mcr_grid(0.3, 8) == (0.3, 8)
    assert coarse_mcr_grid(0.05, 1) == (0.2, 1)

    world = for_mcr(generate_world("boxes", 23, 4))
    assert not isinstance(world.robot.shape, Circle)
    fine = mcr_route(world, time_limit=BUDGET)
    coarse = mcr_route(world, coarse=True, time_limit=BUDGET)
    assert fine is not None and coarse is not None
    assert fine.status == coarse.status == "optimal"
    assert (fine.cost, coarse.cost) == (3.0, 2.0)
    # Every heading the coarse route takes is one of 16, some of them none of the 8.
    sixteenths = np.asarray(coarse.path[1:-1, 2] - world.robot.start[2]) / (
        2 * np.pi / COARSE_MCR_HEADINGS
    )
    assert np.allclose(sixteenths, np.round(sixteenths), atol=1e-6)
    eighths = sixteenths * PLANNER_HEADINGS / COARSE_MCR_HEADINGS
    assert not np.allclose(eighths, np.round(eighths), atol=1e-6)
    plan = drive_route(world, world.planner, coarse)
    assert plan.verified and verify_plan(world, plan) == ()
    assert weighted_count(world, plan) == 2
    # A goal turned a quarter: a grid of several headings would turn on the way there.
    turned_goal = (*world.robot.goal[:2], world.robot.start[2] + np.pi / 2)
    disk = dataclasses.replace(
        world,
        robot=dataclasses.replace(world.robot, shape=Circle(radius=0.2), goal=turned_goal),
    )
    on_disk = mcr_route(disk, coarse=True, time_limit=BUDGET)
    assert on_disk is not None
    assert len(set(np.round(on_disk.path[1:-1, 2], 9))) == 1


def test_best_of_candidates_beats_the_two_stage_plan_on_tutorial():
    """On tutorial (MCD) the best candidate displaces far less than the paper's method."""
    world = load_world("tutorial")
    ours = solve(world, time_budget=BUDGET)
    paper = solve(world, strategy="paper")
    assert ours.verified and paper.verified
    ours_m = sum(d.distance for d in ours.displaced)
    paper_m = sum(d.distance for d in paper.displaced)
    assert ours_m < 0.7 * paper_m, (ours_m, paper_m)


def test_paper_strategy_is_the_plain_two_stage_method():
    """strategy='paper' gives the same trajectory as plan.solve(seed='off')."""
    world = load_world("tutorial")
    a = solve(world, strategy="paper")
    b = two_stage(world, seed="off")
    assert a.states == b.states and a.displaced == b.displaced


def test_anytime_callbacks_arrive_in_improving_order():
    """on_improved gets a verified plan each time one beats every plan before it, in the
    order the candidates were found: each strictly better than the last, every record
    of the candidates' running best among them, and the returned plan last."""
    world = load_world("tutorial")
    seen = []
    plan = solve(world, time_budget=BUDGET, on_improved=seen.append)
    assert seen and all(p.verified for p in seen)
    keys = [score(world, p, "mcd") for p in seen]
    assert all(a > b for a, b in zip(keys, keys[1:], strict=False))
    assert score(world, plan, "mcd") == keys[-1]
    reported = [sum(d.distance for d in p.displaced) for p in seen]
    best = math.inf
    for c in metric(plan, "candidates"):
        if c["verified"] and c["displacement"] < best - 1e-6:
            best = c["displacement"]
            assert any(abs(best - r) < 1e-9 for r in reported), (best, reported)


def test_first_trajectory_arrives_before_any_verified_plan():
    """on_motion gets one trajectory, unverified and with nothing displaced yet, before
    solve returns and before (or instead of) any on_improved plan, so an editor can
    draw a path early; it runs the caller's solver cache."""
    world = load_world("tutorial")
    order = []
    plan = solve(
        world,
        time_budget=BUDGET,
        on_motion=lambda p: order.append(("motion", p)),
        on_improved=lambda p: order.append(("improved", p)),
        cache=DEFAULT_CACHE,
    )
    motions = [p for kind, p in order if kind == "motion"]
    assert len(motions) <= 1
    if motions:
        first = motions[0]
        assert order[0][0] == "motion"
        assert not first.verified and not first.displaced and len(first.states) > 1
    else:  # a verified plan came first: the early path would only have been older
        assert order[0][0] == "improved"
    assert plan.verified


def test_progress_is_monotone_and_ends_at_one():
    """progress('candidates', f) reports a non-decreasing share ending at 1."""
    calls = []
    solve(load_world("tutorial"), time_budget=BUDGET, progress=lambda s, f: calls.append((s, f)))
    fractions = [f for s, f in calls if s == "candidates"]
    assert fractions[-1] == 1.0
    assert all(a <= b for a, b in zip(fractions, fractions[1:], strict=False))


def test_cancel_stops_promptly():
    """A cancel 0.3 s into a long search raises CancelledError well before the budget
    (the solver is compiled first: a cold gcc build is not part of the search)."""
    world = load_world("abcd")
    DEFAULT_CACHE.prepare(world)
    warm_up()
    token = CancelToken()
    threading.Timer(0.3, token.cancel).start()
    t0 = time.perf_counter()
    with pytest.raises(CancelledError):
        solve(world, time_budget=BUDGET, cancel=token)
    assert time.perf_counter() - t0 < 10.0


def test_the_mpc_solvers_are_ready_before_the_budget_starts():
    """planner.solve builds or loads the MPC's solver and the IPOPT solver that retries a
    failed fatrop step before its clock starts: built inside a run, a first-time compile
    (5-6 s) took world19's MCR run to 7.2 s for a 1.8 s budget."""
    world = load_world("tutorial")
    cache = SolverCache()
    solve(world, time_budget=0.3, cache=cache)
    structure = structure_for(world, world.planner)
    assert cache.get(structure) == (cache.get(structure)[0], False)
    fallback, built = cache.get(fallback_structure(structure))
    assert not built and fallback.structure.solver == "ipopt"


def test_cancelled_before_start_raises():
    """A token cancelled beforehand raises without planning."""
    token = CancelToken()
    token.cancel()
    with pytest.raises(CancelledError):
        solve(load_world("tutorial"), cancel=token)


def test_start_inside_a_movable_obstacle_moves_it():
    """The robot starts inside a movable box: the plan displaces that box and verifies."""
    world = disk_world(
        "inside",
        [
            Obstacle("lid", Box((1.0, 1.0)), pose=(1.2, 0.0, 0.0)),
            Obstacle("c", Circle(0.5), pose=(5.0, 0.0, 0.0)),
        ],
        "mcd",
    )
    for objective in ("mcd", "mcr"):
        settings = PlannerSettings(objective=objective)  # type: ignore[arg-type]
        plan = solve(world, settings, time_budget=BUDGET)
        assert plan.verified, plan.problems
        assert "lid" in {d.id for d in plan.displaced}
        assert metric(plan, "must_move") == ["lid"]


def test_bad_arguments_raise():
    """Unknown strategies and non-positive budgets are refused by name."""
    world = load_world("tutorial")
    with pytest.raises(CdvizError, match="strategy"):
        solve(world, strategy="fastest")
    with pytest.raises(CdvizError, match="time_budget"):
        solve(world, time_budget=0)


def test_grids_are_sized_from_the_world():
    """A 20 km world gets a grid within the node budget, and its route search runs."""
    world = World(
        name="huge",
        bounds=(0.0, 0.0, 20_000.0, 20_000.0),
        robot=Robot(shape=Circle(0.3), start=(10.0, 10.0, 0.0), goal=(19_990.0, 10.0, 0.0)),
        obstacles=(Obstacle("rock", Circle(5.0), pose=(10_000.0, 10.0, 0.0)),),
    )
    res, headings = grid_size(world)
    nodes = (20_000.0 / res) ** 2 * headings
    assert nodes <= NODE_BUDGET * 1.01
    route = mcr_route(world, time_limit=5.0)
    assert route is not None and route.name in ("free", "mcr")
    assert math.isfinite(route.cost)


def curtain_world(objective: str) -> World:
    """A wall-to-wall curtain of removable boxes across x = 5 (no gaps: nothing can be
    pushed aside, and the robot fits nowhere between them); the middle box weighs 3."""
    boxes = [
        Obstacle(
            f"crate-{k}",
            Box((0.5, 1.0)),
            pose=(5.0, -2.5 + k, 0.0),
            motion="remove",
            weight=3.0 if k == 2 else 1.0,
        )
        for k in range(6)
    ]
    return disk_world("curtain", boxes, objective)


@pytest.mark.parametrize("objective", ["mcr", "mcd"])
def test_removal_lifts_away_the_fewest_lightest_crates(objective):
    """Every route crosses the curtain: the best plan removes boxes (never pushes them),
    the check passes on the world with them gone, and it pays for one light crate,
    never the heavy middle one, the costs counting removed weight."""
    world = curtain_world(objective)
    plan = solve(world, time_budget=BUDGET)
    assert plan.verified, plan.problems
    assert plan.displaced and all(d.removed for d in plan.displaced)
    assert "crate-2" not in plan.removed
    assert verify_plan(world, plan) == ()
    weight = sum(world.obstacle(oid).weight for oid in plan.removed)
    assert weight == 1.0, plan.removed


def test_a_weight_priced_displacement_route_moves_fewer_obstacles_for_mcr():
    """MCR on a world whose obstacles may move only so far (``max_displacement``): the
    exact MCR search ignores those limits, the displacement search keeps them. Priced
    by distance it pushes three obstacles a little (0.77 m in all); priced by weight,
    the MCR objective, it moves two, and both routes drive into verified plans with
    those counts (exact shapely checks). The MCR queue asks for the weight price."""
    from types import SimpleNamespace

    from cdviz.generate import generate_world
    from cdviz.planner.refine import drive_route
    from cdviz.planner.rounds import _searches
    from cdviz.planner.routes import mcd_route

    world = generate_world("bounded", 13, 1)
    world = for_mcr(world)
    assert all(o.max_displacement is not None for o in world.movable)
    counts = {}
    for price in ("distance", "weight"):
        route = mcd_route(world, one_heading=True, time_limit=10.0, price=price)
        assert route is not None and route.status == "optimal"
        plan = drive_route(world, world.planner, route)
        assert plan.verified, plan.problems
        counts[price] = weighted_count(world, plan)
    assert counts == {"distance": 3.0, "weight": 2.0}
    run = SimpleNamespace(budget_s=BUDGET, settings=world.planner, objective="mcr")
    prices = [options.get("price") for _, kind, options in _searches(run, world) if kind == "mcd"]
    assert prices and set(prices) == {"weight"}


@needs_worker
def test_mcr_with_limited_motions_takes_turns_with_depth_steps_until_a_plan_verifies():
    """MCR on a world of bounded pushes (bounded-s13-002): the MCR routes and the MPC
    ignore the bounds, and most run into an obstacle stage 2 cannot move far enough.
    Until some plan verifies, every other run in this process is a step of the depth
    search (it knows each limit and learns from stage 2) rather than one exact search
    after another with one more obstacle fixed; the first run here is a depth step. The
    worker runs both displacement searches before MCR over headings (fine, then coarse).
    The plan verifies (exact shapely checks)."""
    from cdviz.generate import generate_world

    world = generate_world("bounded", 13, 2)
    world = for_mcr(world)
    order = _queue(world, "mcr")
    assert order == [
        ("mcr", True, False),
        ("mcd", True, False),
        ("mcd", False, False),
        ("mcr", False, False),
        ("mcr", False, True),
    ]

    plan = solve(world, time_budget=2.0)
    assert plan.verified, plan.problems
    assert verify_plan(world, plan) == ()
    tried = metric(plan, "candidates")

    def here(c: dict) -> bool:  # this process's runs (the worker's arrive as "<route>/drive")
        return not c["name"].endswith("/drive") or c["name"].startswith("mcr-fixed")

    # The worker's first route takes longer than a depth step: nothing has verified yet.
    assert next(c["name"] for c in tried if here(c)).startswith("depth"), tried
    first = next(k for k, c in enumerate(tried) if c["verified"])
    runs = [c["name"] for c in tried[: first + 1] if here(c)]
    for a, b in zip(runs[:-1], runs[1:], strict=True):
        assert a.startswith("depth") or b.startswith("depth"), runs


def test_a_shortcut_test_of_the_pieces_decides_as_the_test_of_their_union():
    """Smoothing tests a shortcut's swept pieces one by one and joins them only when
    that cannot decide. On abcd (an L-shaped robot, 2 parts), for 300 random moves with
    and without a turn, that gives the answer of the union's test: in the bounds, and
    no blocked obstacle overlapped by more than OVERLAP_AREA."""
    from cdviz.geometry import swept_footprint
    from cdviz.planner.routes import _Clearance
    from cdviz.tolerances import OVERLAP_AREA

    world = load_world("abcd")
    allowed = [o.id for o in world.movable][::2]
    check = _Clearance(world, allowed)

    def by_union(a: np.ndarray, b: np.ndarray) -> bool:
        mid = (float(b[0]), float(b[1]), float(a[2]))
        swept = swept_footprint(world.robot.shape, tuple(a), mid)
        if abs(float(b[2]) - float(a[2])) > 1e-12:
            swept = swept.union(swept_footprint(world.robot.shape, mid, tuple(b)))
        if not check.box.contains(swept):
            return False
        return all(
            swept.intersection(blocked).area <= OVERLAP_AREA
            for blocked in check.blocked
            if swept.intersects(blocked)
        )

    rng = np.random.default_rng(3)
    x0, y0, x1, y1 = world.bounds
    answers = []
    for k in range(300):
        a = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-3, 3)])
        step = rng.normal(scale=1.5, size=2)
        turn = rng.uniform(-3, 3) if k % 2 else 0.0
        b = np.array([a[0] + step[0], a[1] + step[1], a[2] + turn])
        assert check.clear(a, b) == by_union(a, b), (a, b)
        answers.append(by_union(a, b))
    assert 30 < sum(answers) < 270  # both answers occur often: the comparison means something


def test_an_mcr_route_whose_shortcut_cut_too_deep_is_driven_again_clear_of_obstacles():
    """bounded-s13-002, MCR: the exact route at the start heading crosses 2 bounded
    circles. MCR shortcuts may cut into the route's obstacles, and here the cut is deeper
    than c2-4's max_displacement lets it clear; the drive then runs once more with the
    shortcuts kept out of every obstacle, and the plan with those 2 verifies (exact
    checks), each push within its bound."""
    from cdviz.generate import generate_world
    from cdviz.planner.refine import drive_route

    world = generate_world("bounded", 13, 2)
    world = for_mcr(world)
    route = mcr_route(world, one_heading=True, time_limit=BUDGET)
    assert route is not None and len(route.obstacle_ids) == 2
    plan = drive_route(world, world.planner, route)
    assert plan.verified, plan.problems
    assert verify_plan(world, plan) == ()
    assert weighted_count(world, plan) == 2.0
    for d in plan.displaced:
        bound = world.obstacle(d.id).max_displacement
        assert bound is None or d.distance <= bound + 1e-6


@needs_worker
def test_mcr_in_a_crowded_field_turns_to_depth_routes_and_fixes_what_had_no_room():
    """MCR in a dense field of circles (circles-dense-s16-001, no motion limits): the
    exact MCR routes cross circles that have no free place to go. Once stage 2 has said
    so ("no free place"), the next run in this process is a depth step (the depth map
    knows room), and it verifies; before any such failure no depth step runs (on an open
    world it would only delay the MPC). The failure is fed back as for a motion limit:
    an exact search with those circles fixed runs in the first round and verifies with
    fewer obstacles than the depth route. The returned plan is at least as good and
    verifies (exact checks)."""
    from cdviz.generate import generate_world

    world = generate_world("circles-dense", 16, 1)
    world = for_mcr(world)
    plan = solve(world, time_budget=5.0)
    assert plan.verified, plan.problems
    assert verify_plan(world, plan) == ()
    tried = metric(plan, "candidates")
    depth = next(k for k, c in enumerate(tried) if c["name"].startswith("depth"))
    assert tried[depth]["name"] == "depth-1h#1" and tried[depth]["verified"], tried[depth]
    assert any("no free place" in c["note"] for c in tried[:depth]), tried[: depth + 1]
    fixed = [c for c in tried if c["name"].startswith("mcr-fixed") and c["verified"]]
    assert fixed, [c["name"] for c in tried]
    assert min(c["weight"] for c in fixed) < tried[depth]["weight"]
    assert weighted_count(world, plan) <= min(c["weight"] for c in fixed)


def test_mcr_on_an_open_world_runs_no_depth_step_before_stage_two_fails():
    """MCR on roomba (no motion limits): a depth step runs only after stage 2 left some
    obstacle unresolved ("not displaced"), so on this world, where the routes clear, the
    default MPC run is not delayed behind one (its drive took 0.98 s here) and verifies."""
    world = load_world("roomba")
    world = for_mcr(world)
    plan = solve(world, time_budget=5.0)
    assert plan.verified, plan.problems
    tried = metric(plan, "candidates")
    depth = [k for k, c in enumerate(tried) if c["name"].startswith("depth")]
    if depth:
        assert any("not displaced" in c["note"] for c in tried[: depth[0]]), tried
    assert any(c["name"] == "default" and c["verified"] for c in tried), tried


def test_mcr_stops_its_weighted_grid_mpc_run_at_its_share_of_the_budget():
    """On rooms-s37-002 (MCR, a box robot among heavy crates in rooms) the weighted-grid
    MPC run is stiff: its fatrop steps fail and each IPOPT retry runs 300 iterations,
    19 s for the run alone. It is stopped at its share of the budget
    (``DEFAULT_MPC_SHARE``), so the exact searches at other headings queued behind it
    in this process run within the budget; before, it held this process to the end."""
    from cdviz.generate import generate_world

    world = for_mcr(generate_world("rooms", 37, 2))
    budget = 4.0
    started = time.perf_counter()
    plan = solve(world, time_budget=budget)
    assert time.perf_counter() - started < 3 * budget
    assert plan.verified, plan.problems
    tried = metric(plan, "candidates")
    default = [c for c in tried if c["name"] == "default"]
    assert len(default) == 1 and not default[0]["verified"], tried
    assert default[0]["note"] == "stopped at its limit", tried
    headings = [c["name"] for c in tried if c["name"].startswith("mcr-h")]
    assert headings, tried


def test_a_fixed_heading_route_finds_the_gap_a_box_fits_only_lengthwise():
    """A 0.8 x 0.3 m box robot starts and ends turned across its way (heading 90 deg).
    A fixed wall at x = 5 has a 0.5 m slot it passes only lengthwise, and a 1 m opening
    shut by a movable crate. At its start heading the exact MCR route removes the
    crate; at a quarter turn it slips through the slot for free, turning in place at
    both ends; the planner (MCR) finds that free plan."""
    obstacles = (
        Obstacle("wall-low", Box((0.3, 2.75)), pose=(5.0, -1.625, 0.0), movable=False),
        Obstacle("wall-mid", Box((0.3, 1.25)), pose=(5.0, 0.875, 0.0), movable=False),
        Obstacle("wall-top", Box((0.3, 0.5)), pose=(5.0, 2.75, 0.0), movable=False),
        Obstacle("crate", Box((0.3, 1.0)), pose=(5.0, 2.0, 0.0)),
    )
    half_turn = math.pi / 2
    world = World(
        name="slot",
        bounds=(0.0, -3.0, 10.0, 3.0),
        robot=Robot(shape=Box((0.8, 0.3)), start=(1.0, 0.0, half_turn), goal=(9.0, 0.0, half_turn)),
        obstacles=obstacles,
        planner=PlannerSettings(objective="mcr"),
    )
    across = mcr_route(world, one_heading=True, time_limit=10.0)
    assert across is not None and across.obstacle_ids == ("crate",)
    along = mcr_route(world, heading=0.0, time_limit=10.0)
    assert along is not None and along.obstacle_ids == () and along.name == "free-h-90"
    assert tuple(along.path[0]) == world.robot.start
    assert tuple(along.path[-1]) == world.robot.goal
    plan = solve(world, time_budget=10.0)  # the free plan verifies in well under 10 s
    assert plan.verified, plan.problems
    assert plan.displaced == ()


def test_the_first_displacement_search_drives_its_greedy_route_ahead_of_the_exact_one():
    """bounded-s17-004 (bounded pushes): the quick MCR route is unclearable there, so the
    first plan that can verify comes from the displacement search at the start heading,
    whose exact search runs many times as long as its greedy pass. The round marks that
    search (and only it) to send its greedy route ahead; run, the greedy route (named
    ``-g``) is driven and handed over before the search ends, its plan verifies (exact
    shapely checks), and the exact route, ending on the same path, is not driven again.
    On bounded-s17-003 the exact search finds a cheaper path, which is driven too."""
    from types import SimpleNamespace

    from cdviz.generate import generate_world
    from cdviz.planner.pool import Found, _run_search
    from cdviz.planner.rounds import _early_search, _searches

    world = generate_world("bounded", 17, 4)
    run = SimpleNamespace(budget_s=BUDGET, settings=world.planner, objective="mcd")
    planned = _searches(run, world)
    ahead = _early_search(planned)
    assert ahead is not None
    first_mcd = next(k for k, (_, kind, _) in enumerate(planned) if kind == "mcd")
    assert ahead == first_mcd and planned[ahead][2]["one_heading"]
    options = {"one_heading": True, "time_limit": 10.0, "drive": world.planner, "early": True}
    early: list[Found] = []
    found = _run_search("mcd", world, options, lambda: False, early.append)
    assert len(early) == 1
    greedy = early[0]
    assert greedy.route is not None and greedy.route.name == "mcd-1h-g"
    assert greedy.drive is not None and greedy.drive.verified, greedy.drive
    assert verify_plan(world, greedy.drive) == ()
    assert found.route is not None and found.route.name == "mcd-1h"
    assert found.route.status == "optimal"
    assert np.array_equal(found.route.path, greedy.route.path)
    assert found.drive is None and "greedy pass" in found.note
    # Without the mark, or once the run has a verified plan, the search sends nothing
    # ahead and drives its own route.
    for marked, settled in ((False, False), (True, True)):
        early.clear()
        plain = _run_search(
            "mcd",
            world,
            {**options, "early": marked},
            lambda: False,
            early.append,
            lambda settled=settled: settled,
        )
        assert early == [] and plain.drive is not None and plain.drive.verified
    cheaper = generate_world("bounded", 17, 3)
    early.clear()
    better = _run_search("mcd", cheaper, options, lambda: False, early.append)
    assert len(early) == 1 and early[0].route is not None and better.route is not None
    assert better.route.cost < early[0].route.cost - 0.1
    assert better.drive is not None


@needs_worker
def test_a_greedy_route_sent_ahead_arrives_from_the_search_process_before_its_search_ends():
    """The real search process: a displacement search marked ``early`` sends an
    ``early`` frame (the greedy route driven) before its ``done`` frame, and the parent
    hands it to the job's ``on_early`` on its reader thread. A job the parent settles
    (its run has a verified plan) before its greedy pass ends sends nothing ahead."""
    from cdviz.generate import generate_world
    from cdviz.search_process import shared_process

    world = generate_world("bounded", 17, 4)
    process = shared_process()
    assert process is not None
    order: list[str] = []
    arrived = threading.Event()

    def on_early(found) -> None:
        order.append(f"early {found.route.name}")

    options = {"one_heading": True, "time_limit": 10.0, "drive": world.planner, "early": True}
    _, fut = process.submit("mcd", world, options, on_early)
    fut.add_done_callback(lambda f: (order.append(f"done {f.result().route.name}"), arrived.set()))
    assert arrived.wait(120)
    assert order == ["early mcd-1h-g", "done mcd-1h"]
    assert process.early == {}  # the callback is dropped once its job is done
    # Settled right after it is sent: the worker's reader thread records that long
    # before the search's greedy pass ends (the grid alone takes about 0.1 s).
    order.clear()
    arrived.clear()
    job, fut = process.submit("mcd", world, options, on_early)
    process.settle(job)
    fut.add_done_callback(lambda f: (order.append(f"done {f.result().route.name}"), arrived.set()))
    assert arrived.wait(120)
    assert order == ["done mcd-1h"] and fut.result().drive is not None
