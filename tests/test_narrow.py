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


def _fixed_rows_for_vertex(vertex: tuple[float, float], u: tuple[float, float, float]):
    """The stage's fixed-slot rows for a disk robot (r = 0.3, omni, dt = 0.1, one sample
    per step) leaving the origin under control u, with one fixed slot: a point."""
    import dataclasses

    from cdviz.overlap.nlp import FIXED_FIELDS, layout, stage_functions, structure_for

    world = _wall_with_gap(Circle(0.3), 1.0)
    s = dataclasses.replace(
        structure_for(world), interpolation=0, fixed_budget=1, obstacle_budget=0
    )
    lay = layout(s)
    p = np.zeros(lay.n_p)
    p[lay.i_fix : lay.i_fix + FIXED_FIELDS] = [*vertex, *vertex, 0.0]
    p[lay.i_bounds : lay.i_bounds + 4] = [-100.0, -100.0, 100.0, 100.0]
    stage, _ = stage_functions(s)
    _, x_next, h = stage(np.zeros(3), np.asarray(u), p)
    rows = np.asarray(h).ravel()[:2]  # the fixed rows come first (one slot, one circle)
    return np.asarray(x_next).ravel(), rows


def test_fixed_rows_keep_the_chord_between_samples_clear():
    """A fixed corner the robot would clip between two samples (both sample poses clear
    of it by 2 cm) violates the NLP's fixed rows; one 5 cm off the chord's reach does
    not. Moving at 5 m/s straight ahead for 0.1 s without turning."""
    x_next, rows = _fixed_rows_for_vertex((0.25, 0.2), (5.0, 0.0, 0.0))
    assert x_next[0] == pytest.approx(0.5)
    assert np.hypot(0.25, 0.2) - 0.3 > 0.02  # both samples keep clear of the corner
    assert np.min(rows) < -0.09  # the chord passes 0.2 m from it: 0.1 m too close
    _, rows = _fixed_rows_for_vertex((0.25, 0.35), (5.0, 0.0, 0.0))
    assert np.min(rows) == pytest.approx(0.05, abs=1e-3)


def test_fixed_rows_add_the_arc_deviation_when_turning():
    """Turning while moving, the real path bows off the chord by up to speed |w| dt^2 / 8
    (RobotModel.chord_deviation): the fixed row at the sample demands that much more
    clearance than the plain distance; standing still it demands none."""
    bow = 2.0 * 2.5 * 0.1**2 / 8
    x_next, rows = _fixed_rows_for_vertex((10.0, 10.0), (2.0, 0.0, 2.5))
    d_next = np.hypot(10.0 - x_next[0], 10.0 - x_next[1])
    assert rows[0] == pytest.approx(d_next - 0.3 - bow, abs=1e-6)
    _, still = _fixed_rows_for_vertex((10.0, 10.0), (0.0, 0.0, 0.0))
    assert still[0] == pytest.approx(np.hypot(10.0, 10.0) - 0.3, abs=1e-6)
