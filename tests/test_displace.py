"""Stage 2 on hand-made trajectories (straight lines, arcs) through hand-made worlds.

Every check of "clear" here uses exact shapely geometry built from
cdviz.geometry.swept_path, not the stage's own pieces or claims.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cdviz.displace import run_displacement_stage, swept_pieces
from cdviz.displace.polygon_nlp import PolygonProblem
from cdviz.displace.scene import Scene
from cdviz.displace.separation import Pairs, convex, rot
from cdviz.displace.swept import sweep
from cdviz.errors import CancelledError
from cdviz.geometry import footprint, swept_path, wrap_angle
from cdviz.world import Box, Circle, Obstacle, Polygon, Robot, World

ROBOT = Box((0.6, 0.4))  # half height 0.2


def _rots(phi: np.ndarray) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (M, 2, 2)


def straight(x0: float = 1.0, x1: float = 9.0, y: float = 0.0, n: int = 81) -> np.ndarray:
    xs = np.linspace(x0, x1, n)
    return np.column_stack([xs, np.full(n, y), np.zeros(n)])  # (n, 3)


def arc(cx: float, cy: float, radius: float, a0: float, a1: float, n: int = 120) -> np.ndarray:
    a = np.linspace(a0, a1, n)
    return np.column_stack(
        [cx + radius * np.cos(a), cy + radius * np.sin(a), a + math.pi / 2]
    )  # (n, 3), heading along the arc


def world(*obstacles: Obstacle, bounds=(0.0, -4.0, 10.0, 4.0), robot=ROBOT) -> World:
    return World(
        name="hand",
        bounds=bounds,
        robot=Robot(shape=robot, start=(1.0, 0.0, 0.0), goal=(9.0, 0.0, 0.0)),
        obstacles=tuple(obstacles),
    )


def scene_of(w: World, poses: np.ndarray) -> Scene:
    """The displacement stage's scene for robot poses through ``w``, every obstacle at
    its own pose and none pending."""
    pieces, steps = sweep(w.robot.shape, poses)
    return Scene(
        world=w,
        pieces=pieces,
        piece_tree=shapely.STRtree(pieces),
        piece_convex={},
        poses=poses,
        current={o.id: o.pose for o in w.obstacles},
        pending=set(),
        bounds_box=shapely.box(*w.bounds),
        steps=steps,
    )


def displaced(w: World, result) -> World:
    for d in result.displacements:
        w = w.replace_obstacle(dataclasses.replace(w.obstacle(d.id), pose=d.to_pose))
    return w


def assert_clear(w: World, poses: np.ndarray, result) -> None:
    """Exact check of the stage's result: path clear, no overlaps, in bounds, limits kept;
    removed obstacles are removable, stay where they were, and are gone for the rest."""
    sweep = shapely.union_all(swept_path(w.robot.shape, poses))
    removed = set(result.removed)
    for d in result.displacements:
        if d.removed:
            assert w.obstacle(d.id).motion == "remove", d.id
            assert (d.to_pose, d.distance, d.rotation) == (d.from_pose, 0.0, 0.0), d.id
        else:
            assert w.obstacle(d.id).motion != "remove", d.id  # never pushed
    moved_world = displaced(w, result)  # removed ones "move" to where they were, then go
    final = dataclasses.replace(
        moved_world, obstacles=tuple(o for o in moved_world.obstacles if o.id not in removed)
    )
    unresolved = {oid for oid, _ in result.unresolved}
    assert not any(w.obstacle(oid).motion == "remove" for oid in unresolved)
    box = shapely.box(*w.bounds)
    polys = {o.id: footprint(o.shape, o.pose) for o in final.obstacles}
    for d in result.displacements:
        if d.removed:
            continue
        o = final.obstacle(d.id)
        poly = polys[d.id]
        assert sweep.intersection(poly).area <= 1e-9, d.id
        assert box.buffer(1e-9).contains(poly), d.id
        for other, other_poly in polys.items():
            if other != d.id:
                assert poly.intersection(other_poly).area <= 1e-9, (d.id, other)
        if o.max_displacement is not None:
            assert d.distance <= o.max_displacement + 1e-9
        if o.motion == "translate":
            assert d.rotation <= 1e-9
        if o.motion == "rotate":
            assert d.distance <= 1e-9
        assert d.distance == pytest.approx(
            math.hypot(d.to_pose[0] - d.from_pose[0], d.to_pose[1] - d.from_pose[1])
        )
        assert d.rotation == pytest.approx(abs(wrap_angle(d.to_pose[2] - d.from_pose[2])))
    # Whatever is neither displaced, removed nor reported must not be in the way.
    moved = {d.id for d in result.displacements}
    for o in final.obstacles:
        if o.id not in moved and o.id not in unresolved:
            assert sweep.intersection(polys[o.id]).area <= 1e-9, o.id


def test_circle_on_a_straight_path_moves_exactly_to_the_side():
    """A circle astride a straight path moves straight sideways, by the analytic optimum."""
    w = world(Obstacle("c", Circle(0.5), (5.0, 0.1, 0.0)))
    poses = straight()
    result = run_displacement_stage(w, poses)
    assert not result.unresolved
    (d,) = result.displacements
    # Clear of the band |y| <= 0.2: the centre goes to y = 0.2 + r, i.e. moves 0.6 m.
    assert d.to_pose[0] == pytest.approx(5.0, abs=1e-6)
    assert d.distance == pytest.approx(0.6, abs=3e-3)  # margin + buffer resolution
    assert d.distance >= 0.6
    assert_clear(w, poses, result)


def test_translating_box_moves_by_the_analytic_optimum():
    """A box that may only translate leaves a straight path along the shorter side."""
    w = world(Obstacle("b", Box((1.0, 0.6)), (5.0, -0.3, 0.0), motion="translate"))
    poses = straight()
    result = run_displacement_stage(w, poses)
    (d,) = result.displacements
    # Top edge at y = 0 must go below -0.2: move down 0.2 (up would be 0.8).
    assert d.rotation == 0.0
    assert d.to_pose[1] == pytest.approx(-0.5, abs=3e-3)
    assert d.distance >= 0.2
    assert_clear(w, poses, result)


def test_rigid_box_turning_costs_no_more_than_translating():
    """With rotation allowed the optimum is no worse than the translation-only one."""
    obstacle = Obstacle("b", Box((1.6, 0.3)), (5.0, 0.3, 0.4))
    poses = arc(5.0, -4.0, 4.2, 2.2, 0.9)
    costs = {}
    for motion in ("translate", "rigid"):
        w = world(dataclasses.replace(obstacle, motion=motion))
        result = run_displacement_stage(w, poses)
        assert not result.unresolved
        assert_clear(w, poses, result)
        (d,) = result.displacements
        q = footprint(obstacle.shape, d.to_pose).exterior.coords
        p = footprint(obstacle.shape, obstacle.pose).exterior.coords
        costs[motion] = float(np.sum((np.asarray(q) - np.asarray(p)) ** 2))
    assert costs["rigid"] <= costs["translate"] * (1 + 1e-6)


def test_rotate_only_rod_turns_about_its_origin():
    """A rod pinned at its centre across the path swings out of it without moving."""
    w = world(Obstacle("rod", Box((2.0, 0.1)), (5.0, 0.6, math.pi / 2), motion="rotate"))
    poses = straight()
    result = run_displacement_stage(w, poses)
    assert not result.unresolved
    (d,) = result.displacements
    assert d.distance == 0.0
    assert 1.0 < d.rotation < math.pi / 2  # a large swing, but short of a half turn
    assert_clear(w, poses, result)


def test_rotation_cannot_clear_a_rod_pinned_on_the_path():
    """A rod whose pivot lies on the path cannot be cleared by turning: reported by id."""
    w = world(Obstacle("rod", Box((2.0, 0.1)), (5.0, 0.0, 1.0), motion="rotate"))
    result = run_displacement_stage(w, straight())
    assert not result.displacements
    assert [oid for oid, _ in result.unresolved] == ["rod"]


def test_max_displacement_too_small_is_reported():
    """An obstacle that cannot clear the path within max_displacement is named, not moved."""
    w = world(
        Obstacle("c", Circle(0.5), (5.0, 0.0, 0.0), max_displacement=0.3),
        Obstacle("b", Box((0.8, 0.8)), (7.0, 0.0, 0.0), max_displacement=0.2),
    )
    result = run_displacement_stage(w, straight())
    reasons = dict(result.unresolved)
    assert set(reasons) == {"c", "b"}
    assert "max_displacement" in reasons["c"] and "max_displacement" in reasons["b"]
    assert not result.displacements


def test_max_displacement_is_honoured_when_it_suffices():
    """A bound that allows clearing is respected exactly (the side is chosen within it)."""
    w = world(Obstacle("c", Circle(0.5), (5.0, 0.0, 0.0), max_displacement=0.75))
    poses = straight()
    result = run_displacement_stage(w, poses)
    assert not result.unresolved
    assert result.displacements[0].distance <= 0.75
    assert_clear(w, poses, result)


def test_fixed_obstacle_on_the_path_is_reported():
    """A fixed obstacle the path runs through cannot be moved and is reported."""
    w = world(Obstacle("wall", Box((0.4, 0.4)), (5.0, 0.0, 0.0), movable=False))
    result = run_displacement_stage(w, straight())
    assert not result.displacements
    assert [oid for oid, _ in result.unresolved] == ["wall"]
    assert result.overlapped == ("wall",)


def test_displaced_obstacles_avoid_each_other_fixed_ones_and_bounds():
    """Crowded: walls beside the path, neighbours, a bound; nothing ends up overlapping."""
    w = world(
        Obstacle("c1", Circle(0.45), (4.0, 0.15, 0.0)),
        Obstacle("c2", Circle(0.45), (4.0, -1.0, 0.0)),  # beside the path, not on it
        Obstacle("c3", Circle(0.45), (4.9, 0.0, 0.0)),
        Obstacle("b1", Box((0.6, 0.6)), (6.0, 0.1, 0.2)),
        Obstacle("p1", Polygon(((-0.4, -0.4), (0.5, -0.3), (0.0, 0.6))), (7.0, -0.1, 0.0)),
        Obstacle("wall", Box((4.0, 0.3)), (5.0, 0.85, 0.0), movable=False),
        bounds=(0.0, -1.6, 10.0, 1.6),
    )
    poses = straight()
    result = run_displacement_stage(w, poses)
    assert not result.unresolved, result.unresolved
    assert {d.id for d in result.displacements} == {"c1", "c3", "b1", "p1"}
    assert_clear(w, poses, result)


def test_no_free_place_is_reported():
    """A circle in a corridor with no room beside the path cannot be cleared: reported."""
    w = world(
        Obstacle("c", Circle(0.5), (5.0, 0.0, 0.0)),
        bounds=(0.0, -0.6, 10.0, 0.6),
    )
    result = run_displacement_stage(w, straight())
    assert [oid for oid, _ in result.unresolved] == ["c"]


def test_arc_with_polygons_of_every_motion():
    """An arc through polygons, boxes and circles: every result passes the exact check."""
    w = world(
        Obstacle(
            "p",
            Polygon(((-0.5, -0.3), (0.6, -0.4), (0.2, 0.1), (0.5, 0.6), (-0.4, 0.4))),
            (3.2, 1.8, 0.3),
        ),
        Obstacle("b", Box((0.9, 0.5)), (5.0, 2.9, -0.5), motion="translate"),
        Obstacle("c", Circle(0.4), (7.0, 2.0, 0.0)),
        Obstacle("r", Box((1.2, 0.2)), (6.0, 2.9, 0.0), motion="rotate"),
        bounds=(0.0, -1.0, 10.0, 5.0),
    )
    poses = arc(5.0, -0.5, 3.2, 2.6, 0.5)
    result = run_displacement_stage(w, poses)
    assert not result.unresolved, result.unresolved
    assert len(result.displacements) >= 3
    assert_clear(w, poses, result)


def test_robot_polygon_and_circle_robots():
    """Non-convex and circular robots sweep correctly: results are clear of the true sweep."""
    for robot in (
        Polygon(((-0.3, -0.3), (0.3, -0.3), (0.3, -0.1), (-0.1, -0.1), (-0.1, 0.3), (-0.3, 0.3))),
        Circle(0.25),
    ):
        w = world(
            Obstacle("c", Circle(0.4), (4.0, 0.2, 0.0)),
            Obstacle("b", Box((0.5, 0.5)), (6.0, -0.2, 0.5)),
            robot=robot,
        )
        poses = straight()
        poses[:, 2] = np.linspace(0.0, 2.0, len(poses))  # turning while it drives
        result = run_displacement_stage(w, poses)
        assert not result.unresolved
        assert_clear(w, poses, result)


def test_cancel_raises():
    """A cancelled token stops the stage with CancelledError."""

    class Cancelled:
        cancelled = True

    w = world(Obstacle("c", Circle(0.5), (5.0, 0.0, 0.0)))
    with pytest.raises(CancelledError):
        run_displacement_stage(w, straight(), cancel=Cancelled())


def test_progress_counts_the_overlapped_obstacles():
    """progress(done, total) ends at (total, total) with total = overlapped movable obstacles."""
    calls = []
    w = world(
        Obstacle("c", Circle(0.5), (5.0, 0.0, 0.0)),
        Obstacle("far", Circle(0.5), (5.0, 3.0, 0.0)),
    )
    run_displacement_stage(w, straight(), progress=lambda k, n: calls.append((k, n)))
    assert calls[-1] == (1, 1)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.tuples(st.floats(-1.5, 1.5), st.floats(-0.3, 0.3)), min_size=1, max_size=6),
    st.floats(-0.6, 0.6),
)
def test_swept_pieces_contain_the_true_sweep(offsets, turn):
    """The stage's convex pieces contain geometry.swept_path's area (so clear of them is clear)."""
    poses = np.array([[2.0 * k, dy, dth * (1 + turn)] for k, (dth, dy) in enumerate(offsets)])
    shape = Polygon(((-0.3, -0.2), (0.4, -0.2), (0.4, 0.3), (0.1, 0.0), (-0.3, 0.3)))
    truth = shapely.union_all(swept_path(shape, poses))
    for slack in (0.0, 1e-4):
        pieces = shapely.union_all(swept_pieces(shape, poses, slack=slack))
        assert truth.difference(pieces).area <= 1e-12


@settings(max_examples=25, deadline=None)
@given(
    st.floats(-1.0, 1.0),
    st.floats(-1.0, 1.0),
    st.floats(-math.pi, math.pi),
    st.floats(-2.0, 2.0),
    st.floats(-2.0, 2.0),
)
def test_separating_axis_distance_bounds_the_true_distance_and_its_gradient(dx, dy, dtheta, bx, by):
    """The SAT value is <= the true distance when apart, = -depth-ish when overlapping
    (never positive then), and its analytic gradient matches finite differences."""
    part = convex(np.array([[-0.5, -0.2], [0.5, -0.2], [0.3, 0.3], [-0.4, 0.25]]))
    piece = convex(np.array([[0.0, 0.0], [0.7, 0.1], [0.5, 0.6], [0.1, 0.5]]) + (bx, by))
    pairs = Pairs([part], [piece], [(0, 0)])
    c0 = np.array([0.2, -0.1])
    theta0 = 0.3

    def sd(t):
        value, grad = pairs.distance(rot(theta0 + t[2]), c0 + t[:2])
        return float(value[0]), grad[0]

    t = np.array([dx, dy, dtheta])
    value, grad = sd(t)
    a = shapely.Polygon(part.vertices @ rot(theta0 + dtheta).T + c0 + t[:2])
    b = shapely.Polygon(piece.vertices)
    true = a.distance(b)
    if true > 0:
        assert value <= true + 1e-9
    else:
        assert value <= 1e-9
    # The max over axes is piecewise smooth; compare where the active axis is stable.
    h = 1e-6
    numeric = np.array([(sd(t + h * e)[0] - sd(t - h * e)[0]) / (2 * h) for e in np.eye(3)])
    kinks = [abs(sd(t + 1e-4 * e)[1] - sd(t - 1e-4 * e)[1]).max() for e in np.eye(3)]
    if max(kinks) < 1e-3:
        np.testing.assert_allclose(grad, numeric, atol=1e-5)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10_000))
def test_random_fields_on_random_arcs_are_cleared_or_reported(seed):
    """Random circles, boxes and polygons of every motion (removal too) on a random arc:
    each overlapped one is removed (if removable), displaced to an exactly clear pose, or
    reported; nothing is silently left in the way."""
    rng = np.random.default_rng(seed)
    obstacles = []
    for k in range(10):
        kind = k % 3
        pose = (float(rng.uniform(2, 8)), float(rng.uniform(-2.5, 2.5)), float(rng.uniform(-3, 3)))
        if kind == 0:
            shape = Circle(float(rng.uniform(0.2, 0.5)))
        elif kind == 1:
            shape = Box((float(rng.uniform(0.2, 0.9)), float(rng.uniform(0.2, 0.9))))
        else:
            shape = Polygon(((-0.3, -0.3), (0.4, -0.2), (0.1, 0.4)))
        poly = footprint(shape, pose)
        if any(poly.intersects(footprint(o.shape, o.pose)) for o in obstacles):
            continue
        motion = ("rigid", "translate", "rotate", "remove")[int(rng.integers(0, 4))]
        if not kind and motion == "rotate":  # a circle turning about its centre is no move
            motion = "rigid"
        obstacles.append(Obstacle(f"o{k}", shape, pose, motion=motion))
    w = world(*obstacles)
    radius = float(rng.uniform(4, 8))
    poses = arc(5.0, -radius, radius + float(rng.uniform(-1, 1)), 2.1, 1.0)
    result = run_displacement_stage(w, poses)
    assert_clear(w, poses, result)


def test_circle_on_an_arc_matches_a_brute_force_search():
    """On a curved path the circle's displacement is the optimum: no point on a fine
    grid of centres clear of the true sweep is closer (up to grid, margin and the
    polygon standing for the circle), and none is beaten by more than the grid step."""
    c = Obstacle("c", Circle(0.45), (5.0, 0.2, 0.0))
    w = world(c)
    poses = arc(5.0, -3.0, 3.1, 2.3, 0.8)
    result = run_displacement_stage(w, poses)
    (d,) = result.displacements
    sweep = shapely.union_all(swept_path(w.robot.shape, poses))
    radii = np.arange(0.3, 1.3, 0.002)
    angles = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    rr, aa = np.meshgrid(radii, angles)
    xs, ys = 5.0 + rr * np.cos(aa), 0.2 + rr * np.sin(aa)
    shapely.prepare(sweep)
    clear = ~shapely.dwithin(sweep, shapely.points(xs.ravel(), ys.ravel()), 0.45)
    best = float(np.min(rr.ravel()[clear]))
    assert d.distance <= best + 0.45 * 0.003 + 2e-3
    assert d.distance >= best - 2.5e-3
    assert_clear(w, poses, result)


@pytest.mark.parametrize("theta0", [0.0, 0.5, 1.2, -0.9])
def test_rigid_box_on_a_straight_path_matches_a_brute_force_over_turns(theta0):
    """A box across a straight band |y| <= 0.2: for each final heading phi the best move
    is straight up or down, so the optimum of the paper's objective is a 1-D search
    over phi. The NLP's result (with its multi-start) must reach it."""
    size = (0.9, 0.3)
    y0 = 0.05
    w = world(Obstacle("b", Box(size), (5.0, y0, theta0)))
    poses = straight()
    result = run_displacement_stage(w, poses)
    (d,) = result.displacements
    assert_clear(w, poses, result)
    p = np.array(Box(size).vertices)  # centred: sum p = 0, so the costs separate

    def cost(phi, dy):  # phi, dy: (M,)
        turn = np.einsum("mij,vj->mvi", _rots(phi), p) - p @ rot(theta0).T  # (M, 4, 2)
        return 4 * dy**2 + np.sum(turn**2, axis=(1, 2))

    phi = np.linspace(theta0 - math.pi, theta0 + math.pi, 40001)
    half = size[0] / 2 * np.abs(np.sin(phi)) + size[1] / 2 * np.abs(np.cos(phi))
    up, down = 0.2 + half + 1e-3 - y0, -0.2 - half - 1e-3 - y0
    best = float(min(cost(phi, up).min(), cost(phi, down).min()))
    ours = float(cost(np.array([d.to_pose[2]]), np.array([d.to_pose[1] - y0]))[0])
    ours += 4 * (d.to_pose[0] - 5.0) ** 2
    assert ours <= best * 1.01 + 1e-6
    assert ours >= best * (1 - 1e-3) - 1e-6


@settings(max_examples=30, deadline=None)
@given(
    st.floats(-2, 2), st.floats(-2, 2), st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi)
)
def test_objective_is_the_summed_squared_vertex_displacement(dx, dy, dtheta, theta0):
    """The NLP's closed-form objective equals the paper's sum over vertices of the squared
    displacement, and its gradient matches finite differences."""
    shape = Polygon(((-0.5, -0.3), (0.6, -0.4), (0.2, 0.1), (0.5, 0.6), (-0.4, 0.4)))
    obstacle = Obstacle("p", shape, (3.0, 1.0, theta0))
    w = world(obstacle)
    scene = scene_of(w, straight())
    problem = PolygonProblem(scene, obstacle)
    z = np.array([dx, dy, dtheta])
    value, grad = problem.objective(z)
    before = np.asarray(footprint(shape, obstacle.pose).exterior.coords)[:-1]
    after = np.asarray(footprint(shape, problem.pose(z)).exterior.coords)[:-1]
    assert value == pytest.approx(float(np.sum((after - before) ** 2)), rel=1e-9, abs=1e-12)
    h = 1e-6
    numeric = [
        (problem.objective(z + h * e)[0] - problem.objective(z - h * e)[0]) / (2 * h)
        for e in np.eye(3)
    ]
    np.testing.assert_allclose(grad, numeric, atol=1e-5)


# --------------------------------------------------------------------------- covering parts


def _star(n_vertices: int, outer: float = 0.5, inner: float = 0.25) -> Polygon:
    a = 2 * math.pi * np.arange(n_vertices) / n_vertices
    r = np.where(np.arange(n_vertices) % 2 == 0, outer, inner)
    return Polygon(
        vertices=tuple(zip((r * np.cos(a)).tolist(), (r * np.sin(a)).tolist(), strict=True))
    )


@pytest.mark.parametrize("n_vertices", [8, 40, 256])
def test_stage_parts_of_a_star_contain_it_within_the_caps(n_vertices):
    """Stage 2's convex parts of a star of up to 256 vertices are at most MAX_PARTS, each of
    at most MAX_PART_VERTICES vertices, convex, and their union contains the star; a small
    star (under the caps) keeps exact parts whose union is the star itself."""
    from cdviz.displace.parts import MAX_PART_VERTICES, MAX_PARTS, merged_parts

    shape = _star(n_vertices)
    parts = merged_parts(shape)
    assert len(parts) <= MAX_PARTS
    polys = [shapely.Polygon(p) for p in parts]
    for p, v in zip(polys, parts, strict=True):
        assert len(v) <= MAX_PART_VERTICES
        assert p.is_valid and abs(p.convex_hull.area - p.area) <= 1e-9 * max(1.0, p.area)
    union = shapely.union_all(polys)
    assert union.buffer(1e-9).contains(shape.body_polygon())
    if n_vertices == 8:
        assert abs(union.area - shape.body_polygon().area) < 1e-9


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(min_value=4, max_value=200),
    count=st.integers(min_value=3, max_value=40),
    seed=st.integers(min_value=0, max_value=10_000),
)
def test_circumscribe_contains_the_polygon_with_fewer_vertices(n, count, seed):
    """circumscribe returns a convex polygon of at most max(count, 3) vertices containing the
    convex input (the hull of n random points), whenever an edge can be removed."""
    from cdviz.displace.parts import circumscribe, hull_of

    rng = np.random.default_rng(seed)
    points = rng.normal(size=(n, 2))
    hull = hull_of(points)
    ring = convex(hull).vertices
    out = circumscribe(ring, count)
    poly = shapely.Polygon(out)
    assert poly.is_valid
    assert poly.buffer(1e-7 * (1 + poly.length)).contains(shapely.Polygon(ring))
    assert len(out) <= max(count, len(ring)) and (
        len(out) <= max(count, 3) or len(out) == len(ring)
    )


def test_removable_obstacles_are_removed_not_pushed_and_json_marks_only_them():
    """A removable circle and a rigid one on a straight path: the first is removed (pose kept,
    no distance), the second pushed; the result's ``removed`` view names the first; the JSON
    of a removal says ``"removed": true``, that of a push has no such key, and both read back."""
    gone = Obstacle("gone", Circle(0.5), (4.0, 0.0, 0.0), motion="remove")
    pushed = Obstacle("pushed", Circle(0.5), (6.5, 0.1, 0.0))
    w = world(gone, pushed)
    poses = straight()
    result = run_displacement_stage(w, poses)
    assert_clear(w, poses, result)
    assert result.removed == ("gone",)
    assert [d.id for d in result.displacements] == ["gone", "pushed"]
    removal, push = result.displacements
    assert removal.removed and removal.to_pose == gone.pose and removal.distance == 0.0
    assert not push.removed and push.distance > 0.5
    assert removal.to_dict()["removed"] is True and "removed" not in push.to_dict()
    assert [type(d).from_dict(d.to_dict()) for d in result.displacements] == list(
        result.displacements
    )
    assert result.total_displacement == pytest.approx(push.distance)


def test_cost_bound_stops_once_the_plan_costs_more():
    """Three circles astride a straight path each need a 0.6 m push: with no bound all
    three move; with a bound of 1.0 m the stage places two (1.2 m > 1.0), tries no
    more, reports the third with BOUND_REASON and says it was cut; what it did place is
    still clear of the path."""
    from cdviz.displace import BOUND_REASON

    w = world(*(Obstacle(f"c{k}", Circle(0.5), (3.0 + 2 * k, 0.1, 0.0)) for k in range(3)))
    poses = straight()
    full = run_displacement_stage(w, poses)
    assert len(full.displacements) == 3 and not full.unresolved and not full.cut_by_bound
    cut = run_displacement_stage(w, poses, cost_bound=1.0)
    assert cut.cut_by_bound
    assert [d.id for d in cut.displacements] == ["c0", "c1"]
    assert cut.unresolved == (("c2", BOUND_REASON),)
    assert sum(d.distance for d in cut.displacements) > 1.0
    loose = run_displacement_stage(w, poses, cost_bound=10.0)
    assert not loose.cut_by_bound and loose.displacements == full.displacements


def test_a_bound_that_tightens_while_the_stage_runs_stops_it():
    """The bound may be a callable (the planner's best plan improves while a stage
    runs): asked before each obstacle, it is loose for the first and drops to 0.5 m
    after, so the stage places the first circle (0.6 m), then stops and says so."""
    from cdviz.displace import BOUND_REASON

    w = world(*(Obstacle(f"c{k}", Circle(0.5), (3.0 + 2 * k, 0.1, 0.0)) for k in range(3)))
    asked: list[float] = []

    def bound() -> float:
        asked.append(10.0 if not asked else 0.5)
        return asked[-1]

    cut = run_displacement_stage(w, straight(), cost_bound=bound)
    assert cut.cut_by_bound
    assert [d.id for d in cut.displacements] == ["c0"]
    assert cut.unresolved == (("c1", BOUND_REASON), ("c2", BOUND_REASON))
    assert asked[:2] == [10.0, 0.5]


def test_hints_from_a_grid_route_give_a_cheaper_joint_placement():
    """Stage 2 places obstacles one at a time, so in a dense field a push lands where the
    next obstacle stands and that one goes further. Given the grid search's joint
    targets as hints it keeps the better of both, here strictly cheaper, and clear."""
    from cdviz.generate import generate_world
    from cdviz.planner.refine import drive_route
    from cdviz.planner.routes import mcd_route

    w = generate_world("circles-dense", 14, 0)  # a box robot in 45 circles 0.05 m apart
    route = mcd_route(w, coarse=True, time_limit=0.0)  # the greedy pass: deterministic
    assert route is not None and route.targets
    poses = drive_route(w, w.planner, route).dense_poses()
    plain = run_displacement_stage(w, poses)
    hinted = run_displacement_stage(w, poses, hints=dict(route.targets))
    assert not plain.unresolved and not hinted.unresolved
    total = sum(d.distance for d in plain.displacements)
    assert sum(d.distance for d in hinted.displacements) < total - 0.1
    assert_clear(w, poses, hinted)


def test_a_hint_past_an_obstacles_limits_or_on_the_path_is_refused():
    """A hint is a proposal: a clear one is taken, one past max_displacement or on the
    path is refused (a circle may be nudged only a little, and never past its limit)."""
    from cdviz.displace.stage import _hinted

    w = world(Obstacle("c", Circle(0.5), (5.0, 0.1, 0.0), max_displacement=1.0))
    scene = scene_of(w, straight())
    c = w.obstacle("c")
    assert _hinted(scene, c, (5.0, -0.75, 0.0)) == (5.0, -0.75, 0.0)  # clear, 0.85 m
    assert _hinted(scene, c, (5.0, 1.5, 0.0)) is None  # 1.4 m > 1.0 m
    assert _hinted(scene, c, (5.0, 0.3, 0.0)) is None  # on the path, beyond a nudge
    nudged = _hinted(scene, c, (5.0, 0.68, 0.0))  # 2 cm short of clear: nudged up
    assert nudged is not None and 0.70 <= nudged[1] <= 0.72


def test_the_region_a_circle_may_not_centre_in_is_the_path_and_its_neighbours_grown():
    """``_forbidden_near`` (where a displaced circle's centre may not go): in a ring of
    circles round one on the path, every sampled point within the grown radius of the
    swept path or of a neighbour is inside it, and every point farther from all of them
    than that radius is outside it (its buffers are polygons: a sliver of 0.2 % of the
    radius either side is not sampled)."""
    from shapely.geometry import Point

    from cdviz.displace.circle import _forbidden_near, _grown_radius

    ring = [
        Obstacle(f"n{k}", Circle(0.4), (5.0 + 1.1 * math.cos(a), 1.1 * math.sin(a), 0.0))
        for k, a in enumerate(np.linspace(0.0, 2 * math.pi, 7)[:-1])
    ]
    me = Obstacle("c", Circle(0.4), (5.0, 0.0, 0.0))
    w = world(me, *ring)
    poses = straight()
    pieces, _ = sweep(w.robot.shape, poses)
    scene = scene_of(w, poses)
    r_eff = _grown_radius(me.shape)
    centre = Point(5.0, 0.0)
    forbidden = _forbidden_near(scene, me, centre, 2.0, r_eff)
    avoid = shapely.union_all([*pieces, *(footprint(o.shape, o.pose) for o in ring)])
    rng = np.random.default_rng(3)
    inside = outside = 0
    for x, y in rng.uniform((3.5, -1.5), (6.5, 1.5), size=(3000, 2)):
        if math.hypot(x - 5.0, y) > 2.0:
            continue  # past the search window: not decided there
        gap = avoid.distance(Point(x, y))
        if gap <= 0.998 * r_eff:
            assert forbidden.covers(Point(x, y)), (x, y, gap)
            inside += 1
        elif gap >= 1.002 * r_eff:
            assert not forbidden.intersects(Point(x, y)), (x, y, gap)
            outside += 1
    assert inside > 500 and outside > 20
