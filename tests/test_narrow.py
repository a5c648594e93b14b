"""Narrow passages between fixed obstacles (issue 14.7): stage 1 treats fixed
obstacles exactly (their edges), so a gap only 2 cm wider than the robot is passable.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from cdviz.geometry import default_cover, footprint
from cdviz.overlap.circles import Segments, segment_clearance
from cdviz.plan import solve
from cdviz.world import Box, Circle, Obstacle, PlannerSettings, Robot, Shape, World

WALL_X = 3.5  # [m] where the wall stands
THICKNESS = 0.2  # [m]


def _wall_with_gap(robot: Shape, gap: float) -> World:
    """A 4 m corridor closed by a 0.2 m thick fixed wall at x = 3.5 with a centred gap
    ``gap`` [m] wide; the robot starts left of it, off the gap's axis, the goal right."""
    y0, y1, half = -2.0, 2.0, gap / 2
    lower = Obstacle(
        id="lower",
        shape=Box((THICKNESS, -half - y0)),
        pose=(WALL_X, (y0 - half) / 2, 0.0),
        movable=False,
    )
    upper = Obstacle(
        id="upper",
        shape=Box((THICKNESS, y1 - half)),
        pose=(WALL_X, (y1 + half) / 2, 0.0),
        movable=False,
    )
    return World(
        name="narrow",
        bounds=(0.0, y0, 7.0, y1),
        robot=Robot(shape=robot, model="omni", start=(0.5, 0.3, 0.0), goal=(6.5, -0.2, 0.0)),
        obstacles=(lower, upper),
        planner=PlannerSettings(objective="mcd", horizon=11),
    )


def _assert_through_the_gap(world: World) -> None:
    plan = solve(world)
    assert plan.verified, plan.problems
    assert plan.metrics.reached_goal, plan.overlap.message
    states = np.asarray(plan.states)
    assert states[0, 0] < WALL_X < states[-1, 0]  # it went through the wall's line
    walls = shapely.union_all([footprint(o.shape, o.pose) for o in world.fixed])
    for pose in states:
        assert footprint(world.robot.shape, pose).intersection(walls).area < 1e-9


def test_disk_passes_a_gap_two_centimetres_wider_than_it():
    """A disk robot of radius 0.3 m (omni, default limits) crosses a 0.2 m thick fixed
    wall through a gap of 0.62 m: the plan reaches the goal and is verified exactly,
    and no state overlaps the wall."""
    _assert_through_the_gap(_wall_with_gap(Circle(0.3), 2 * 0.3 + 0.02))


def test_box_passes_a_gap_two_centimetres_wider_than_its_diagonal():
    """A 0.5 m square robot crosses the wall through a gap 2 cm wider than its diagonal
    (so it fits in any heading; its one-circle cover is its circumscribed circle)."""
    robot = Box((0.5, 0.5))
    assert default_cover(robot).count == 1
    _assert_through_the_gap(_wall_with_gap(robot, float(np.hypot(0.5, 0.5)) + 0.02))


@pytest.mark.parametrize(
    "shape, pose",
    [
        (Box((0.2, 2.0)), (1.0, 0.5, 0.3)),
        (Circle(0.4), (-0.5, 0.2, 0.0)),
        (Box((1.0, 0.3)), (0.3, -1.0, -1.1)),
    ],
)
def test_segment_clearance_is_the_exact_distance(shape: Shape, pose: tuple) -> None:
    """The fixed slots' segments give a robot circle's exact gap to the obstacle: for
    robot poses outside it, segment_clearance equals the distance from the robot disk's
    centre to the obstacle (shapely's for a box, the analytic one for a circle) minus
    the radius (within 1e-9 m)."""
    obstacle = Obstacle(id="o", shape=shape, pose=pose, movable=False)
    segments = Segments.of([obstacle])
    cover = default_cover(Circle(0.3))
    exact = footprint(shape, pose)
    rng = np.random.default_rng(3)
    points = rng.uniform(-3.0, 3.0, size=(200, 2))
    outside = [p for p in points if not exact.contains(shapely.Point(p))]
    assert len(outside) > 100
    for x, y in outside:
        gap = segment_clearance(cover, np.array([[x, y, 0.0]]), segments)
        if isinstance(shape, Circle):
            expected = np.hypot(x - pose[0], y - pose[1]) - shape.radius - 0.3
        else:
            expected = exact.exterior.distance(shapely.Point(x, y)) - 0.3
        assert np.min(gap) == pytest.approx(expected, abs=1e-9)
