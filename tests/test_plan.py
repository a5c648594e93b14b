"""Plans: the real two-stage solve on small worlds, Plan JSON v1, and an independent check
that catches every kind of broken plan (tampered by hand, so each check must fire)."""

from __future__ import annotations

import dataclasses
import json
import math
import time

import numpy as np
import pytest
import shapely

from cdviz.cancel import CancelToken, with_deadline
from cdviz.displace import Displacement, DisplacementResult
from cdviz.dynamics import robot_model
from cdviz.errors import CancelledError, CdvizError
from cdviz.geometry import footprint, swept_path
from cdviz.plan import solve
from cdviz.result import FORMAT, OverlapSummary, Plan, PlanMetrics, load_plan, save_plan
from cdviz.tolerances import AREA_TOLERANCE, GOAL_TOLERANCE
from cdviz.verify import verify_plan
from cdviz.world import (
    Box,
    Circle,
    Obstacle,
    PlannerSettings,
    Polygon,
    Robot,
    World,
    load_world,
)

# --------------------------------------------------------------------------- helpers


def corridor(*obstacles: Obstacle, robot: Robot | None = None) -> World:
    return World(
        name="corridor",
        bounds=(0.0, -3.0, 10.0, 3.0),
        robot=robot or Robot(shape=Box((0.6, 0.4)), start=(1.0, 0.0, 0.0), goal=(9.0, 0.0, 0.0)),
        obstacles=tuple(obstacles),
    )


def straight_plan(world: World, displaced=(), steps: int = 32) -> Plan:
    """A hand-made omni plan: constant forward speed from start to goal (no solver)."""
    dt = 0.1
    speed = (world.robot.goal[0] - world.robot.start[0]) / (steps * dt)
    controls = np.tile([speed, 0.0, 0.0], (steps, 1))
    model = robot_model("omni", dt)
    states = model.simulate(np.asarray(world.robot.start), controls)
    return Plan(
        world=world.name,
        objective="mcd",
        settings={"horizon": 21, "dt": dt, "M_x": 0.5, "M_i": 0.5, "M_u": 0.1, "M_g": 10.0},
        dt=dt,
        states=tuple(tuple(float(v) for v in s) for s in states),
        controls=tuple(tuple(float(v) for v in u) for u in controls),
        displacement=DisplacementResult(tuple(displaced), (), 0.0, ()),
        model="omni",
    )


def move(obstacle: Obstacle, to) -> Displacement:
    a = obstacle.pose
    return Displacement(
        id=obstacle.id,
        from_pose=a,
        to_pose=tuple(to),
        distance=math.hypot(to[0] - a[0], to[1] - a[1]),
        rotation=abs((to[2] - a[2] + math.pi) % (2 * math.pi) - math.pi),
    )


def independent_clear(world: World, plan: Plan) -> float:
    """Largest overlap of the swept robot with any obstacle at its final pose [m^2]."""
    final = plan.displaced_world(world)
    sweep = shapely.union_all(swept_path(world.robot.shape, plan.dense_poses()))
    return max(
        (sweep.intersection(footprint(o.shape, o.pose)).area for o in final.obstacles),
        default=0.0,
    )


# --------------------------------------------------------------------------- verify_plan


def test_clear_hand_made_plan_is_verified():
    """A straight path with the one obstacle on it moved aside passes every check."""
    c = Obstacle("c", Circle(0.5), (5.0, 0.0, 0.0))
    world = corridor(c)
    plan = straight_plan(world, [move(c, (5.0, 0.75, 0.0))])
    assert verify_plan(world, plan) == ()


def test_obstacle_left_on_the_path_is_named():
    """Not displacing an obstacle on the path is a problem naming it and a step."""
    world = corridor(Obstacle("c", Circle(0.5), (5.0, 0.0, 0.0)))
    problems = verify_plan(world, straight_plan(world))
    assert len(problems) == 1
    assert "'c'" in problems[0] and "dense poses" in problems[0]


def test_fixed_obstacle_on_the_path_and_displaced_fixed_obstacle_are_problems():
    """The check covers fixed obstacles: overlapped, and moved although fixed."""
    wall = Obstacle("wall", Box((0.4, 0.4)), (5.0, 0.0, 0.0), movable=False)
    world = corridor(wall)
    assert any("fixed obstacle 'wall'" in p for p in verify_plan(world, straight_plan(world)))
    moved = straight_plan(world, [move(wall, (5.0, 1.0, 0.0))])
    assert any("is fixed but was displaced" in p for p in verify_plan(world, moved))


def test_displaced_obstacles_must_not_overlap_each_other_or_leave_the_bounds():
    """Two obstacles moved onto each other, and one moved out of the world, are caught."""
    a = Obstacle("a", Circle(0.4), (5.0, 0.0, 0.0))
    b = Obstacle("b", Circle(0.4), (5.0, 1.5, 0.0))
    world = corridor(a, b)
    problems = verify_plan(world, straight_plan(world, [move(a, (5.2, 1.5, 0.0))]))
    assert any("'a' overlaps obstacle 'b'" in p for p in problems)
    out = verify_plan(world, straight_plan(world, [move(a, (5.0, -2.9, 0.0))]))
    assert any("'a' leaves the bounds" in p for p in out)


def test_touching_is_allowed():
    """A displaced obstacle exactly touching another one (zero area) is fine."""
    a = Obstacle("a", Box((0.4, 0.4)), (5.0, 0.0, 0.0))
    b = Obstacle("b", Box((0.4, 0.4)), (5.0, 1.0, 0.0))
    world = corridor(a, b)
    assert verify_plan(world, straight_plan(world, [move(a, (5.0, 0.6, 0.0))])) == ()


def test_motion_and_max_displacement_are_enforced():
    """translate may not turn, rotate may not move, max_displacement bounds the move."""
    t = Obstacle("t", Box((0.4, 0.4)), (3.0, 1.0, 0.0), motion="translate")
    r = Obstacle("r", Box((0.4, 0.4)), (5.0, 1.0, 0.0), motion="rotate")
    m = Obstacle("m", Box((0.4, 0.4)), (7.0, 1.0, 0.0), max_displacement=0.5)
    world = corridor(t, r, m)
    plan = straight_plan(
        world,
        [move(t, (3.0, 1.0, 0.3)), move(r, (5.0, 1.2, 0.0)), move(m, (7.0, 2.0, 0.0))],
    )
    problems = " | ".join(verify_plan(world, plan))
    assert "'t' may only translate" in problems
    assert "'r' may only rotate" in problems
    assert "'m' moved 1.000 m, more than its max_displacement" in problems


def test_listed_distances_must_be_the_real_ones_and_start_from_the_world():
    """Metrics cannot lie: a wrong distance, or a plan for another layout, is reported."""
    c = Obstacle("c", Circle(0.5), (5.0, 0.0, 0.0))
    world = corridor(c)
    honest = move(c, (5.0, 0.75, 0.0))
    lying = dataclasses.replace(honest, distance=0.1)
    assert any("listed distance" in p for p in verify_plan(world, straight_plan(world, [lying])))
    elsewhere = dataclasses.replace(honest, from_pose=(4.0, 0.0, 0.0))
    problems = verify_plan(world, straight_plan(world, [elsewhere]))
    assert any("the world has it at" in p for p in problems)


def test_states_must_follow_from_the_controls_and_reach_the_goal():
    """Edited states, controls over the limits, and stopping short are all problems."""
    world = corridor()
    plan = straight_plan(world)
    states = [list(s) for s in plan.states]
    states[10][1] += 0.05
    edited = dataclasses.replace(plan, states=tuple(tuple(s) for s in states))
    assert any("state 10 does not follow" in p for p in verify_plan(world, edited))
    fast = straight_plan(world, steps=10)  # 8 m in 1 s: 8 m/s > 2.5 m/s
    assert any("exceeds the limits" in p for p in verify_plan(world, fast))
    short = dataclasses.replace(plan, states=plan.states[:-5], controls=plan.controls[:-5])
    assert any("from the goal" in p for p in verify_plan(world, short))


def test_robot_leaving_the_bounds_is_a_problem():
    """A path through the world's edge is caught between samples."""
    world = dataclasses.replace(corridor(), bounds=(0.0, -0.25, 10.0, 3.0))
    plan = straight_plan(world)
    # The robot's lower edge is at y = -0.2, inside; shift the world so it is not.
    tight = dataclasses.replace(world, bounds=(0.0, -0.15, 10.0, 3.0))
    assert verify_plan(world, plan) == ()
    assert any("leaves the bounds" in p for p in verify_plan(tight, plan))


# --------------------------------------------------------------------------- Plan JSON


def test_json_round_trip(tmp_path):
    """to_dict/from_dict and save_plan/load_plan give back an equal Plan."""
    c = Obstacle("c", Circle(0.5), (5.0, 0.0, 0.0))
    world = corridor(c)
    plan = dataclasses.replace(
        straight_plan(world, [move(c, (5.0, 0.75, 0.0))]),
        metrics=PlanMetrics(reached_goal=True, goal_error=0.0, extras={"seed": "off"}),
        overlap=OverlapSummary(obstacle_ids=("c",), depths=((0.0,), (0.2,))),
        displacement=DisplacementResult(
            straight_plan(world, [move(c, (5.0, 0.75, 0.0))]).displaced, (("x", "why"),), 0.0, ()
        ),
        problems=("p",),
    )
    data = json.loads(json.dumps(plan.to_dict()))
    assert data["format"] == FORMAT and data["version"] == 1
    assert data["displaced"][0].keys() == {"id", "from", "to", "distance", "rotation"}
    assert Plan.from_dict(data) == plan
    path = tmp_path / "plan.json"
    save_plan(plan, path)
    assert load_plan(path) == plan


def test_bad_plan_files_raise_cdviz_errors(tmp_path):
    """A plan file that is not JSON, not a plan, or misses fields raises CdvizError."""
    bad = tmp_path / "bad.json"
    bad.write_text("{nope")
    with pytest.raises(CdvizError, match="not valid JSON"):
        load_plan(bad)
    bad.write_text(json.dumps({"format": "cdviz.world", "version": 1}))
    with pytest.raises(CdvizError, match="format"):
        load_plan(bad)
    bad.write_text(json.dumps({"format": FORMAT, "version": 1, "world": "w"}))
    with pytest.raises(CdvizError, match="required"):
        load_plan(bad)


def test_displaced_world_moves_exactly_the_displaced_obstacles():
    """displaced_world puts moved obstacles at their new poses and leaves the rest."""
    c = Obstacle("c", Circle(0.5), (5.0, 0.0, 0.0))
    d = Obstacle("d", Circle(0.5), (7.0, 2.0, 0.0))
    world = corridor(c, d)
    moved = straight_plan(world, [move(c, (5.0, 0.75, 0.0))]).displaced_world(world)
    assert moved.obstacle("c").pose == (5.0, 0.75, 0.0)
    assert moved.obstacle("d") == d
    with pytest.raises(CdvizError, match="does not have"):
        straight_plan(world, [move(c, (5.0, 0.75, 0.0))]).displaced_world(corridor(d))


# --------------------------------------------------------------------------- solve


@pytest.fixture(scope="module")
def tutorial_plans():
    world = load_world("tutorial")
    return world, {
        objective: solve(world, dataclasses.replace(world.planner, objective=objective))
        for objective in ("mcd", "shortest")
    }


def test_tutorial_plans_are_verified_and_consistent(tutorial_plans):
    """The shipped tutorial solves to verified plans whose metrics add up, and which an
    independent sweep (and a JSON round trip) confirms."""
    world, plans = tutorial_plans
    for objective, plan in plans.items():
        assert plan.verified, (objective, plan.problems)
        assert plan.problems == ()
        m = plan.metrics
        assert m.reached_goal and m.goal_error <= GOAL_TOLERANCE
        assert m.displaced_count == len(plan.displaced) >= 1
        assert m.total_displacement == pytest.approx(sum(d.distance for d in plan.displaced))
        assert m.total_rotation == pytest.approx(sum(d.rotation for d in plan.displaced))
        assert m.path_length >= 8.0 - GOAL_TOLERANCE  # start to goal is 8 m
        for value in (m.overlap_stage_s, m.displacement_stage_s, m.verify_s):
            assert value >= 0.0
        assert independent_clear(world, plan) <= AREA_TOLERANCE
        again = Plan.from_dict(json.loads(json.dumps(plan.to_dict())))
        assert verify_plan(world, again) == ()
        assert len(plan.touched_per_state()) == len(plan.states)


def test_progress_reports_each_stage_in_order(tutorial_plans):
    """progress(stage, fraction): overlap, then displacement, then verify, each reaching 1."""
    world, _ = tutorial_plans
    calls: list[tuple[str, float]] = []
    solve(world, progress=lambda stage, f: calls.append((stage, f)))
    stages = [s for s, _ in calls]
    assert stages[0] == "overlap" and stages[-1] == "verify"
    order = [s for k, s in enumerate(stages) if k == 0 or stages[k - 1] != s]
    assert order == ["overlap", "displacement", "verify"]
    assert all(0.0 <= f <= 1.0 for _, f in calls)
    for stage in ("overlap", "displacement", "verify"):
        assert max(f for s, f in calls if s == stage) == 1.0


def test_cancel_raises():
    """A cancelled token makes solve raise CancelledError."""
    token = CancelToken()
    token.cancel()
    with pytest.raises(CancelledError):
        solve(load_world("tutorial"), cancel=token)


def test_a_deadline_flag_turns_on_with_its_base_or_after_its_seconds():
    """with_deadline: off at first; on once its seconds pass; on at once when its base is."""
    base = CancelToken()
    capped = with_deadline(base, 0.05)
    assert not capped.cancelled
    time.sleep(0.06)
    assert capped.cancelled and not base.cancelled
    early = with_deadline(base, 60.0)
    base.cancel()
    assert early.cancelled


def test_unreachable_goal_gives_an_unverified_plan_saying_why():
    """A fixed wall across the corridor: stage 1 cannot reach the goal; the plan says so."""
    wall = Obstacle("wall", Box((0.4, 6.0)), (5.0, 0.0, 0.0), movable=False)
    plan = solve(corridor(wall), PlannerSettings(horizon=11))
    assert not plan.verified
    assert plan.metrics.reached_goal is False
    assert any(p.startswith("overlap stage ended with") for p in plan.problems)
    assert any("from the goal" in p for p in plan.problems)


def random_world(seed: int) -> World:
    """Seeded field of circles, boxes and polygons in a corridor; robot shape and model vary."""
    rng = np.random.default_rng(seed)
    robots = [
        (Box((0.6, 0.4)), "omni"),
        (Circle(0.25), "unicycle"),
        (
            Polygon(
                ((-0.3, -0.25), (0.35, -0.25), (0.35, 0.0), (0.0, 0.0), (0.0, 0.25), (-0.3, 0.25))
            ),
            "dct",
        ),
    ]
    shape, model = robots[seed % len(robots)]
    robot = Robot(shape=shape, model=model, start=(1.0, 0.0, 0.0), goal=(9.0, 0.0, 0.0))
    keep_out = [footprint(shape, robot.start).buffer(0.2), footprint(shape, robot.goal).buffer(0.2)]
    obstacles: list[Obstacle] = []
    polys: list[shapely.Geometry] = []
    for k in range(40):
        if len(obstacles) >= 9:
            break
        pose = (
            float(rng.uniform(2.5, 7.5)),
            float(rng.uniform(-2.3, 2.3)),
            float(rng.uniform(-3, 3)),
        )
        kind = k % 3
        if kind == 0:
            o_shape = Circle(float(rng.uniform(0.25, 0.5)))
        elif kind == 1:
            o_shape = Box((float(rng.uniform(0.3, 0.8)), float(rng.uniform(0.3, 0.8))))
        else:
            o_shape = Polygon(((-0.35, -0.3), (0.4, -0.25), (0.1, 0.4)))
        poly = footprint(o_shape, pose)
        if any(poly.distance(p) < 0.15 for p in polys + keep_out):
            continue
        polys.append(poly)
        obstacles.append(Obstacle(f"o{k}", o_shape, pose))
    return World(
        name=f"random-{seed}",
        bounds=(0.0, -3.0, 10.0, 3.0),
        robot=robot,
        obstacles=tuple(obstacles),
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_worlds_give_verified_plans(seed):
    """Seeded random worlds (each robot shape and model once) solve to verified plans."""
    world = random_world(seed)
    plan = solve(world, PlannerSettings(objective="mcd", horizon=11))
    assert plan.verified, plan.problems
    assert independent_clear(world, plan) <= AREA_TOLERANCE


def test_seeded_solve_follows_the_exact_mcr_route():
    """solve(seed="mcr-exact") on two-rooms: the weighted exact MCR removes the two light
    boxes, and the seeded plan displaces just those; an unknown seed is an error."""
    world = load_world("two-rooms")
    plan = solve(world, seed="mcr-exact")
    assert plan.verified, plan.problems
    extras = plan.metrics.extras
    assert extras["seed"] == "mcr-exact" and extras["seed_cost"] == 2.0
    assert sorted(extras["seed_obstacles"]) == ["box-1", "box-2"]
    assert sorted(d.id for d in plan.displaced) == ["box-1", "box-2"]
    assert plan.metrics.overlap_stage_s >= extras["seed_s"] > 0
    with pytest.raises(CdvizError):
        solve(world, seed="mcr-greedy")


@pytest.mark.parametrize("bad", ["mcd", {"horizon": 21}, 21])
def test_solve_refuses_settings_that_are_not_planner_settings(bad):
    """solve() names the settings argument and the type it got, instead of failing deep in
    the planner with an AttributeError (issue 14, item 5)."""
    from cdviz.errors import WorldError

    world = corridor(Obstacle("c", Circle(0.5), (5.0, 0.0, 0.0)))
    with pytest.raises(WorldError, match=f"settings: .*not a {type(bad).__name__}"):
        solve(world, bad)
