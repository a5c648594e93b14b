"""Depth routes and the feedback search (cdviz.planner.depth, cdviz.planner.feedback).

A wall of fixed blocks at x = 5 leaves two 1 m gaps for a disk robot of 0.3 m radius;
a movable obstacle narrows each, so every route overlaps one of them. Real grid, real
displacement stage, real verification.
"""

from __future__ import annotations

import pytest

from cdviz.errors import CdvizError
from cdviz.plan import verify_plan
from cdviz.planner.depth import DepthMap
from cdviz.planner.feedback import FeedbackSearch
from cdviz.planner.refine import drive_route
from cdviz.world import Box, Circle, Obstacle, PlannerSettings, Robot, World


def two_gaps(upper: Obstacle, lower: Obstacle) -> World:
    walls = [
        Obstacle("wall-top", Box((0.4, 1.0)), pose=(5.0, 2.5, 0.0), movable=False),
        Obstacle("wall-mid", Box((0.4, 2.0)), pose=(5.0, 0.0, 0.0), movable=False),
        Obstacle("wall-low", Box((0.4, 1.0)), pose=(5.0, -2.5, 0.0), movable=False),
    ]
    return World(
        name="two-gaps",
        bounds=(0.0, -3.0, 10.0, 3.0),
        robot=Robot(shape=Circle(0.3), start=(1.0, 0.0, 0.0), goal=(9.0, 0.0, 0.0)),
        obstacles=(*walls, upper, lower),
        planner=PlannerSettings(objective="mcd"),
    )


def test_depth_route_grazes_the_shallow_gap_not_the_deep_one():
    """The upper gap is shut by a big disk (the robot would sink ~0.75 m into it), the
    lower one narrowed by 0.05 m: the route takes the lower gap, predicts a graze of
    about 0.05 m, and driven it gives a verified plan moving only the small one."""
    world = two_gaps(
        Obstacle("plug", Circle(0.5), pose=(5.0, 1.5, 0.0)),
        Obstacle("graze", Circle(0.225), pose=(5.0, -1.225, 0.0)),
    )
    found = DepthMap(world).route()
    assert found is not None
    assert found.route.obstacle_ids == ("graze",)
    assert 0.0 < found.depths["graze"] < 0.15
    plan = drive_route(world, world.planner, found.route)
    assert plan.verified, plan.problems
    assert verify_plan(world, plan) == ()
    assert [d.id for d in plan.displaced] == ["graze"]
    assert sum(d.distance for d in plan.displaced) < 0.8


def test_feedback_avoids_what_stage_two_could_not_clear():
    """The upper gap's obstacle is a rotate-only disk (turning a disk clears nothing)
    grazed by 0.05 m; the lower gap's is a free disk grazed by 0.2 m. The first route
    takes the shallow graze and stage 2 reports the disk unclearable; fed back, the
    next route takes the other gap and verifies."""
    world = two_gaps(
        Obstacle("door", Circle(0.225), pose=(5.0, 1.775, 0.0), motion="rotate"),
        Obstacle("push", Circle(0.3), pose=(5.0, -1.3, 0.0)),
    )
    search = FeedbackSearch(world, world.planner)
    first = search.next()
    assert not first.verified
    assert [oid for oid, _ in first.unresolved] == ["door"]
    assert search.factors["door"] >= 8.0
    second = search.next()
    assert second.verified, second.problems
    assert [d.id for d in second.displaced] == ["push"]
    assert verify_plan(world, second) == ()


def test_a_search_starts_from_the_depth_limits_another_search_learnt():
    """The lower gap's disk may move only 0.1 m and lies against the wall: the robot
    grazes it 0.05 m deep, within the bound, but there is no room to push it clear, so
    the first route fails and the search limits how deep a route may go into it. A second
    search started from that search's limits (MCD's search over headings after the quick
    one) takes the upper gap at once and verifies, pushing the plug; one started afresh
    runs into the same disk. Only the limits carry over, not the cost factors."""
    world = two_gaps(
        Obstacle("plug", Circle(0.5), pose=(5.0, 1.5, 0.0)),
        Obstacle("graze", Circle(0.225), pose=(5.0, -1.225, 0.0), max_displacement=0.1),
    )
    quick = FeedbackSearch(world, world.planner, one_heading=True)
    failed = quick.next()
    assert [oid for oid, _ in failed.unresolved] == ["graze"]
    assert quick.limits == {"graze": pytest.approx(0.05)}

    taught = FeedbackSearch(world, world.planner, limits_from=quick)
    plan = taught.next()
    assert plan.verified, plan.problems
    assert verify_plan(world, plan) == ()
    assert [d.id for d in plan.displaced] == ["plug"]
    assert taught.factors.keys() <= {"plug"}  # graze's raised factor stayed with quick
    fresh = FeedbackSearch(world, world.planner).next()
    assert [oid for oid, _ in fresh.unresolved] == ["graze"]


def test_feedback_search_ends_when_no_new_route_exists():
    """With one way through, the search proposes it once and then says it has no new
    route (it never repeats an obstacle set)."""
    world = two_gaps(
        Obstacle("plug", Box((0.4, 1.0)), pose=(5.0, 1.5, 0.0), movable=False),
        Obstacle("graze", Circle(0.225), pose=(5.0, -1.225, 0.0)),
    )
    search = FeedbackSearch(world, world.planner)
    assert search.next().verified
    with pytest.raises(CdvizError, match="no new route"):
        for _ in range(10):
            search.next()
    assert search.exhausted


def test_first_route_is_free_when_the_map_has_a_free_way():
    """A movable disk narrows the lower gap but the upper one is open: the first route
    the feedback search proposes overlaps nothing movable, and driven it displaces
    nothing; on_motion sees the route driven as the grid has it (before shortcuts and
    stage 2), from the same start to the same end."""
    world = two_gaps(
        Obstacle("plug", Circle(0.5), pose=(5.0, -1.5, 0.0)),
        Obstacle("far", Circle(0.3), pose=(8.0, 2.5, 0.0)),
    )
    seen = []
    plan = FeedbackSearch(world, world.planner).next(on_motion=seen.append)
    assert plan.verified, plan.problems
    assert plan.displaced == ()
    assert len(seen) == 1 and not seen[0].displaced and not seen[0].verified
    assert seen[0].states[0] == plan.states[0]
    assert seen[0].states[-1] == pytest.approx(plan.states[-1], abs=1e-6)


def test_a_depth_limit_keeps_routes_out_of_what_cannot_be_cleared():
    """Given a limit on how deep a route may go into the lower gap's disk (as the
    feedback sets after stage 2 failed on a bounded obstacle), the route no longer
    grazes it 0.05 m deep but takes the upper gap through the plug."""
    world = two_gaps(
        Obstacle("plug", Circle(0.5), pose=(5.0, 1.5, 0.0)),
        Obstacle("graze", Circle(0.225), pose=(5.0, -1.225, 0.0)),
    )
    depth_map = DepthMap(world)
    assert depth_map.route().route.obstacle_ids == ("graze",)
    limited = depth_map.route(limits={"graze": 0.01})
    assert limited is not None and limited.route.obstacle_ids == ("plug",)


def test_rotate_only_doors_are_passed_where_a_turn_clears_them():
    """The issue's corridor with rotate-only doors hinged on its wall (generated family
    ``doors-rotate``): a route down the middle leaves no turn that clears a door. The
    map blocks poses no free turn of a door leaves, so the very first depth route keeps
    to where the doors can swing aside, and it verifies with the doors only turned."""
    from cdviz.generate import generate_world

    world = generate_world("doors-rotate", 10, 0)
    doors = {o.id for o in world.movable if o.motion == "rotate"}
    assert doors
    plan = FeedbackSearch(world, world.planner, one_heading=True).next()
    assert plan.verified, plan.problems
    assert verify_plan(world, plan) == ()
    turned = [d for d in plan.displaced if d.id in doors]
    assert turned and all(d.distance < 1e-9 and d.rotation > 0 for d in turned)
