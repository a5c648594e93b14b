"""Geometry: covers contain their shapes, overlap depth is the paper's L, swept areas contain the motion."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from cdviz import geometry as G
from cdviz.world import Box, Circle, Polygon, Shape

TOL = 1e-9

# --------------------------------------------------------------------------- strategies

lengths = st.floats(min_value=0.02, max_value=5.0)
angles = st.floats(min_value=-math.pi, max_value=math.pi)
coords = st.floats(min_value=-20.0, max_value=20.0)
poses = st.tuples(coords, coords, angles)

boxes = st.builds(Box, size=st.tuples(lengths, lengths))


@st.composite
def star_polygons(draw: st.DrawFn) -> Polygon:
    """Simple polygons, mostly non-convex: random radii at increasing angles around the origin."""
    n = draw(st.integers(3, 12))
    gaps = draw(st.lists(st.floats(0.05, 1.0), min_size=n, max_size=n))
    total = sum(gaps)
    offset = draw(angles)
    radii = draw(st.lists(st.floats(0.05, 3.0), min_size=n, max_size=n))
    theta = offset + 2 * math.pi * np.cumsum(gaps) / total
    vertices = tuple(
        (float(r * math.cos(t)), float(r * math.sin(t))) for r, t in zip(radii, theta, strict=True)
    )
    polygon = Polygon(vertices=vertices)
    shapely_polygon = shapely.geometry.Polygon(vertices)
    assume(shapely_polygon.is_valid and shapely_polygon.area > 1e-3)
    return polygon


@st.composite
def bent_polygons(draw: st.DrawFn) -> Polygon:
    """L and U shapes with random arms, shifted off the origin (not star-shaped about it)."""
    w, h, t = draw(lengths), draw(lengths), draw(st.floats(0.01, 0.9))
    arm = t * min(w, h)
    # no subnormals: world files read them as 0 (cdviz.world.rules.TINY)
    dx = draw(st.floats(-2, 2, allow_subnormal=False))
    dy = draw(st.floats(-2, 2, allow_subnormal=False))
    if draw(st.booleans()):  # L
        outline = [(0, 0), (w, 0), (w, arm), (arm, arm), (arm, h), (0, h)]
    else:  # U
        assume(w > 2 * arm)
        outline = [
            (0, 0),
            (w, 0),
            (w, h),
            (w - arm, h),
            (w - arm, arm),
            (arm, arm),
            (arm, h),
            (0, h),
        ]
    return Polygon(vertices=tuple((x + dx, y + dy) for x, y in outline))


polygons = st.one_of(star_polygons(), bent_polygons())
non_circles = st.one_of(boxes, polygons)
shapes = st.one_of(st.builds(Circle, radius=lengths), boxes, polygons)


def _sample_points(shape: Shape, n: int = 40) -> np.ndarray:
    """Points of the shape (M, 2): its vertices, its boundary densely, and an interior grid.

    A circle is sampled on the true disk, not on the polygon that circumscribes it
    in footprints (that polygon pokes out by r (1 / cos(pi / 64) - 1)).
    """
    if isinstance(shape, Circle):
        t = np.linspace(0.0, 2 * math.pi, 400, endpoint=False)
        rings = [r * np.column_stack([np.cos(t), np.sin(t)]) for r in np.linspace(0, 1, 20)]
        return shape.radius * np.vstack(rings)
    polygon = shape.body_polygon()
    boundary = np.asarray(polygon.exterior.segmentize(polygon.length / 400).coords)
    xmin, ymin, xmax, ymax = polygon.bounds
    gx, gy = np.meshgrid(np.linspace(xmin, xmax, n), np.linspace(ymin, ymax, n))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    inside = grid[shapely.contains_xy(polygon, grid[:, 0], grid[:, 1])]
    return np.vstack([boundary, inside])


def _assert_cover_contains(shape: Shape, cover: G.CircleCover) -> None:
    points = _sample_points(shape)
    gap = np.linalg.norm(points[:, None, :] - cover.centers_array[None], axis=2) - cover.radii_array
    assert np.min(gap, axis=1).max() <= TOL  # every sample point is in some circle
    if not isinstance(shape, Circle):
        uncovered = shape.body_polygon().difference(cover.union()).area
        assert uncovered <= 1e-9 * shape.area


# --------------------------------------------------------------------------- covers


@settings(max_examples=40, deadline=None)
@given(shape=non_circles, count=st.integers(1, 5))
def test_circle_cover_contains_its_shape(shape: Shape, count: int) -> None:
    """A cover by 1-5 circles contains every point of a box or a (non-convex) polygon."""
    cover = G.circle_cover(shape, count)
    assert 1 <= cover.count <= count
    _assert_cover_contains(shape, cover)


@settings(max_examples=40, deadline=None)
@given(shape=shapes)
def test_default_cover_contains_its_shape_and_is_small(shape: Shape) -> None:
    """The default cover contains the shape; it is the first of 1-4 circles adding <= 60 % area, else 4."""
    cover = G.default_cover(shape)
    _assert_cover_contains(shape, cover)
    assert cover.count <= 4
    if isinstance(shape, Circle):
        assert cover.count == 1 and cover.radii[0] == shape.radius
        return
    tried = [G.circle_cover(shape, count) for count in (1, 2, 3, 4)]
    assert cover in tried
    chosen = tried.index(cover)
    assert all(G.cover_excess(shape, fewer) > 0.6 for fewer in tried[:chosen])
    if chosen < 3:
        assert G.cover_excess(shape, cover) <= 0.6


def test_circle_covers_itself_exactly() -> None:
    """A circle's cover is the circle itself, whatever count is asked for."""
    for count in (1, 3):
        cover = G.circle_cover(Circle(0.7), count)
        assert cover.centers == ((0.0, 0.0),) and cover.radii == (0.7,)


def test_cover_rejects_zero_circles() -> None:
    """Asking for fewer than one circle is an error, not an empty cover."""
    with pytest.raises(ValueError, match="at least one circle"):
        G.circle_cover(Box(size=(1.0, 1.0)), 0)


@settings(max_examples=30, deadline=None)
@given(shape=non_circles, count=st.integers(2, 5))
def test_more_circles_are_never_larger_than_the_single_circle(shape: Shape, count: int) -> None:
    """Each circle of a k-circle cover bounds a piece of the shape, so none exceeds the 1-circle MEC."""
    (single,) = G.circle_cover(shape, 1).radii
    assert max(G.circle_cover(shape, count).radii) <= single * (1 + 1e-6)


@settings(max_examples=30, deadline=None)
@given(width=st.floats(0.1, 5.0), aspect=st.floats(3.0, 10.0), theta=angles)
def test_two_circles_bound_an_elongated_box_tighter_than_one(
    width: float, aspect: float, theta: float
) -> None:
    """The paper's Fig. 3: for a box at least 3:1, two circles add less area than one."""
    del theta  # the cover is in the body frame; the pose cannot matter
    box = Box(size=(width * aspect, width))
    one, two = G.circle_cover(box, 1), G.circle_cover(box, 2)
    assert two.count == 2
    assert G.cover_excess(box, two) < G.cover_excess(box, one)


def test_one_circle_of_a_box_is_its_circumcircle() -> None:
    """The minimum enclosing circle of a w x h box has radius hypot(w, h) / 2 at the centre."""
    cover = G.circle_cover(Box(size=(3.0, 4.0)), 1)
    assert cover.radii[0] == pytest.approx(2.5, rel=1e-8)
    assert np.allclose(cover.centers_array, 0.0, atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(
    points=st.lists(st.tuples(coords, coords), min_size=1, max_size=30),
)
def test_min_enclosing_circle_contains_points_and_obeys_jung(
    points: list[tuple[float, float]],
) -> None:
    """Every point is inside; diameter / 2 <= r <= diameter / sqrt(3) (Jung's theorem in the plane)."""
    array = np.asarray(points)
    center, radius = G.min_enclosing_circle(array)
    assert np.all(np.linalg.norm(array - center, axis=1) <= radius)
    diameter = float(np.max(np.linalg.norm(array[:, None] - array[None], axis=2)))
    assert radius >= diameter / 2
    assert radius <= diameter / math.sqrt(3) * (1 + 1e-6) + 1e-9


def test_min_enclosing_circle_needs_points() -> None:
    """No points is a ValueError, not a shapely crash."""
    with pytest.raises(ValueError, match="at least one point"):
        G.min_enclosing_circle(np.zeros((0, 2)))


# --------------------------------------------------------------------------- overlap depth


def test_overlap_depth_is_the_papers_formula() -> None:
    """Two single circles: L = (r_r + r_o) - |x' - o| when they overlap, 0 otherwise."""
    robot = G.circle_cover(Circle(0.5), 1)
    obstacle = G.circle_cover(Circle(0.3), 1)
    assert G.overlap_depth(robot, (0, 0, 0), obstacle, (0.6, 0, 1.0)) == pytest.approx(0.2)
    assert G.overlap_depth(robot, (0, 0, 0), obstacle, (0.0, 0.4, 0)) == pytest.approx(0.4)
    assert G.overlap_depth(robot, (0, 0, 0), obstacle, (0.81, 0, 0)) == 0.0
    depths = G.pair_depths(
        np.zeros((1, 2)), np.array([0.5]), np.array([[0.6, 0.0]]), np.array([0.3])
    )
    assert depths.shape == (1, 1) and depths[0, 0] == pytest.approx(0.2)


@settings(max_examples=50, deadline=None)
@given(a=shapes, b=shapes, pose_a=poses, pose_b=poses)
def test_overlap_depth_is_symmetric(a: Shape, b: Shape, pose_a: tuple, pose_b: tuple) -> None:
    """L(A, B) == L(B, A) for any two covers at any poses."""
    ca, cb = G.default_cover(a), G.default_cover(b)
    forward = G.overlap_depth(ca, pose_a, cb, pose_b)
    assert forward == pytest.approx(G.overlap_depth(cb, pose_b, ca, pose_a), abs=1e-12)
    assert forward >= 0.0


@settings(max_examples=50, deadline=None)
@given(a=shapes, b=shapes, pose_a=poses, pose_b=poses, motion=poses)
def test_overlap_depth_is_invariant_under_moving_both(
    a: Shape, b: Shape, pose_a: tuple, pose_b: tuple, motion: tuple
) -> None:
    """Applying one rigid transform to both poses leaves the overlap depth unchanged."""
    ca, cb = G.default_cover(a), G.default_cover(b)
    before = G.overlap_depth(ca, pose_a, cb, pose_b)
    after = G.overlap_depth(ca, G.compose(motion, pose_a), cb, G.compose(motion, pose_b))
    assert after == pytest.approx(before, abs=1e-9)


@settings(max_examples=50, deadline=None)
@given(a=shapes, b=shapes, pose_a=poses, direction=angles, gap=st.floats(0.0, 5.0), theta_b=angles)
def test_overlap_depth_is_zero_when_apart_or_touching(
    a: Shape, b: Shape, pose_a: tuple, direction: float, gap: float, theta_b: float
) -> None:
    """Covers farther apart than their extents (gap >= 0, gap = 0 touching) have L = 0."""
    ca, cb = G.default_cover(a), G.default_cover(b)

    def reach(cover: G.CircleCover) -> float:
        return float(np.max(np.linalg.norm(cover.centers_array, axis=1) + cover.radii_array))

    distance = reach(ca) + reach(cb) + gap
    pose_b = (
        pose_a[0] + distance * math.cos(direction),
        pose_a[1] + distance * math.sin(direction),
        theta_b,
    )
    assert G.overlap_depth(ca, pose_a, cb, pose_b) <= 1e-12


@settings(max_examples=50, deadline=None)
@given(r_a=lengths, r_b=lengths, direction=angles, center=st.tuples(coords, coords))
def test_touching_circles_have_zero_depth(
    r_a: float, r_b: float, direction: float, center: tuple[float, float]
) -> None:
    """Circles whose centres are exactly r_a + r_b apart touch: L = 0 up to rounding."""
    d = r_a + r_b
    other = (center[0] + d * math.cos(direction), center[1] + d * math.sin(direction), 0.0)
    depth = G.overlap_depth(
        G.circle_cover(Circle(r_a), 1), (*center, 0.0), G.circle_cover(Circle(r_b), 1), other
    )
    assert depth <= 1e-12 * (1 + abs(center[0]) + abs(center[1]))


@settings(max_examples=50, deadline=None)
@given(a=shapes, b=shapes, pose_a=poses, pose_b=poses)
@example(a=Circle(0.5), b=Circle(0.5), pose_a=(0.0, 0.0, 0.0), pose_b=(0.0, 1.0, 0.0))  # tangent
def test_overlapping_shapes_have_positive_depth(
    a: Shape, b: Shape, pose_a: tuple, pose_b: tuple
) -> None:
    """Covers contain their shapes, so shapes that share area always give L > 0.

    A circle's footprint is a polygon drawn round it (0.12 % of the radius outside), so
    two tangent circles' footprints share a sliver (1.5e-5 m^2 at radius 0.5) while the
    circles themselves do not: the footprints are shrunk by 0.2 % of each shape's extent
    first, which keeps them inside the shapes."""
    pose_b = (pose_a[0] + (pose_b[0] % 2.0), pose_a[1] + (pose_b[1] % 2.0), pose_b[2])
    inner_a = G.footprint(a, pose_a).buffer(-2e-3 * a.extent)
    inner_b = G.footprint(b, pose_b).buffer(-2e-3 * b.extent)
    shared = inner_a.intersection(inner_b).area
    assume(shared > 1e-6)
    assert G.overlap_depth(G.default_cover(a), pose_a, G.default_cover(b), pose_b) > 0.0


# --------------------------------------------------------------------------- footprints


@settings(max_examples=40, deadline=None)
@given(shape=shapes, pose=poses, motion=poses)
def test_footprint_is_rigid(shape: Shape, pose: tuple, motion: tuple) -> None:
    """A footprint keeps the shape's area, and moving the pose moves it rigidly (compose)."""
    placed = G.footprint(shape, pose)
    assert placed.area == pytest.approx(shape.body_polygon().area, rel=1e-9)
    moved = G.footprint(shape, G.compose(motion, pose))
    expected = shapely.geometry.Polygon(
        G.transform_points(np.asarray(placed.exterior.coords), motion)
    )
    assert moved.symmetric_difference(expected).area <= 1e-9 * max(placed.area, 1e-3)


def test_box_footprint_corners() -> None:
    """A 2 x 1 box turned by 90 degrees at (3, 4) spans x in [2.5, 3.5], y in [3, 5]."""
    bounds = G.footprint(Box(size=(2.0, 1.0)), (3.0, 4.0, math.pi / 2)).bounds
    assert np.allclose(bounds, (2.5, 3.0, 3.5, 5.0))


def test_circle_footprint_circumscribes_the_disk() -> None:
    """The polygon standing for a circle contains the true disk: its inradius is the radius."""
    disk = G.footprint(Circle(1.0), (0.0, 0.0, 0.3))
    assert disk.exterior.distance(shapely.Point(0.0, 0.0)) >= 1.0 - 1e-12


@settings(max_examples=40, deadline=None)
@given(shape=non_circles)
def test_convex_parts_union_is_the_shape(shape: Shape) -> None:
    """Convex parts are convex, do not overlap, and their union is exactly the shape."""
    polygon = shape.body_polygon()
    parts = [shapely.geometry.Polygon(p) for p in G.convex_parts(shape)]
    union = shapely.union_all(parts)
    assert union.symmetric_difference(polygon).area <= 1e-9 * polygon.area
    assert sum(p.area for p in parts) == pytest.approx(polygon.area, rel=1e-9)
    for part in parts:
        assert part.convex_hull.area == pytest.approx(part.area, rel=1e-9, abs=1e-15)


@settings(max_examples=40, deadline=None)
@given(shape=non_circles)
def test_sweep_parts_are_fewer_convex_parts_that_make_up_the_shape(shape: Shape) -> None:
    """The sweeps' parts are convex, no more than the triangles, and their union is the
    shape (the merge only joins neighbours whose union is convex)."""
    polygon = shape.body_polygon()
    parts = [shapely.geometry.Polygon(p) for p in G.sweep_parts(shape)]
    assert len(parts) <= len(G.convex_parts(shape))
    union = shapely.union_all(parts)
    assert union.symmetric_difference(polygon).area <= 1e-9 * polygon.area
    for part in parts:
        assert part.convex_hull.area == pytest.approx(part.area, rel=1e-9, abs=1e-15)


def test_an_l_shaped_robot_sweeps_as_two_rectangles_not_four_triangles() -> None:
    """abcd's L-shaped robot triangulates into four parts; two rectangles make it up."""
    shape = Polygon(
        vertices=(
            (-0.35, -0.35),
            (0.65, -0.35),
            (0.65, -0.05),
            (-0.05, -0.05),
            (-0.05, 0.65),
            (-0.35, 0.65),
        )
    )
    assert len(G.convex_parts(shape)) == 4
    parts = [shapely.geometry.Polygon(p) for p in G.sweep_parts(shape)]
    assert len(parts) == 2
    assert all(len(p.exterior.coords) == 5 for p in parts)  # four corners each
    assert sum(p.area for p in parts) == pytest.approx(shape.body_polygon().area)


def test_convex_parts_are_read_only() -> None:
    """convex_parts is cached; its arrays cannot be changed by a caller by accident."""
    (part,) = G.convex_parts(Box(size=(1.0, 2.0)))
    with pytest.raises(ValueError):
        part[0, 0] = 5.0


@settings(max_examples=30, deadline=None)
@given(
    shape=shapes,
    pose_a=poses,
    step=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-3.1, 3.1)),
    max_angle=st.sampled_from([0.05, 0.5]),
)
def test_swept_footprint_contains_the_interpolated_motion(
    shape: Shape, pose_a: tuple, step: tuple, max_angle: float
) -> None:
    """The swept area contains the footprint at both ends and at 25 poses between (linear interpolation)."""
    pose_b = (pose_a[0] + step[0], pose_a[1] + step[1], pose_a[2] + step[2])
    swept = G.swept_footprint(shape, pose_a, pose_b, max_angle=max_angle)
    dtheta = G.wrap_angle(pose_b[2] - pose_a[2])
    for s in np.linspace(0.0, 1.0, 25):
        pose = (
            pose_a[0] + s * step[0],
            pose_a[1] + s * step[1],
            pose_a[2] + s * dtheta,
        )
        placed = G.footprint(shape, pose)
        vertices = np.asarray(placed.exterior.coords)
        assert np.max(shapely.distance(swept, shapely.points(vertices))) <= TOL
        assert placed.difference(swept).area <= 1e-9 * placed.area


@settings(max_examples=20, deadline=None)
@given(
    shape=shapes,
    pose_a=poses,
    steps=st.lists(
        st.tuples(
            st.floats(-1, 1), st.floats(-1, 1), st.floats(-3.1, 3.1), st.sampled_from([0.0, 0.02])
        ),
        min_size=1,
        max_size=6,
    ),
)
def test_swept_footprints_build_the_same_areas_as_one_by_one(
    shape: Shape, pose_a: tuple, steps: list
) -> None:
    """The batched sweep (verification's) gives, move for move, the area the one-move
    function gives (the same construction), turns, slack and multi-part shapes included."""
    a = np.array([pose_a] * len(steps), dtype=float)
    b = a + np.array([s[:3] for s in steps])
    slack = np.array([s[3] for s in steps])
    batched = G.swept_footprints(shape, a, b, slack=slack)
    assert len(batched) == len(steps)
    for k, area in enumerate(batched):
        one = G.swept_footprint(shape, a[k], b[k], slack=float(slack[k]))
        assert area.symmetric_difference(one).area <= 1e-9 * max(one.area, 1.0)


def test_swept_footprint_with_a_tiny_turn_is_not_empty() -> None:
    """Regression: a 1e-9 rad turn once grew the hull by ~1e-21 m, which GEOS buffers to empty."""
    shape = Box(size=(0.1, 0.02))
    swept = G.swept_footprint(shape, (0.0, 0.0, 0.002), (0.0, 1.0, 0.002 + 1.4e-9))
    assert swept.area >= G.footprint(shape, (0.0, 0.0, 0.0)).area
    assert swept.contains(G.footprint(shape, (0.0, 0.5, 0.002)).buffer(-1e-9))


def test_swept_footprint_without_motion_is_the_footprint() -> None:
    """Sweeping from a pose to itself covers exactly the footprint there."""
    shape = Polygon(vertices=((0, 0), (2, 0), (2, 1), (1, 0.4), (0, 1)))
    swept = G.swept_footprint(shape, (1.0, 2.0, 0.5), (1.0, 2.0, 0.5))
    assert swept.symmetric_difference(G.footprint(shape, (1.0, 2.0, 0.5))).area <= 1e-9


def test_swept_path_gives_one_area_per_segment() -> None:
    """swept_path over T + 1 poses yields T swept areas, each containing its two end footprints."""
    shape = Box(size=(1.0, 0.5))
    path = np.array([[0, 0, 0], [1, 0, 0.5], [2, 1, 1.0], [2, 2, 1.0]])
    areas = G.swept_path(shape, path)
    assert len(areas) == 3
    for k, area in enumerate(areas):
        for pose in (path[k], path[k + 1]):
            assert G.footprint(shape, pose).difference(area).area <= 1e-9
    assert len(G.swept_path(shape, path[:1])) == 1


@settings(max_examples=40, deadline=None)
@given(outer=poses, inner=poses, points=st.lists(st.tuples(coords, coords), min_size=1, max_size=5))
def test_compose_matches_transforming_twice(outer: tuple, inner: tuple, points: list) -> None:
    """transform_points(p, compose(A, B)) == transform_points(transform_points(p, B), A)."""
    p = np.asarray(points)
    twice = G.transform_points(G.transform_points(p, inner), outer)
    assert np.allclose(G.transform_points(p, G.compose(outer, inner)), twice, atol=1e-9)


def test_wrap_angle_range() -> None:
    """wrap_angle maps to [-pi, pi) and keeps the angle modulo 2 pi."""
    for theta in np.linspace(-20, 20, 101):
        wrapped = G.wrap_angle(float(theta))
        assert -math.pi <= wrapped < math.pi
        assert math.isclose(math.cos(wrapped), math.cos(theta), abs_tol=1e-12)
        assert math.isclose(math.sin(wrapped), math.sin(theta), abs_tol=1e-12)


@pytest.mark.parametrize(
    "shape",
    [
        Box((14.0, 0.2)),
        Box((0.4, 2.0)),
        Box((1.0, 1.0)),
        Polygon(((0, 0), (3, 0), (3, 0.3), (0.3, 0.3), (0.3, 3), (0, 3))),
    ],
)
def test_tight_cover_contains_the_shape_and_hugs_it(shape):
    """tight_cover contains its shape and sticks out less than a loose default cover does."""
    from cdviz.geometry import tight_cover

    polygon = shape.body_polygon()
    cover = tight_cover(shape, 0.1)
    assert cover.union().buffer(1e-9).contains(polygon)
    overhang = cover.union().hausdorff_distance(polygon)
    # Up to 64 circles; the 14 m wall needs all of them and gets within 0.11 m.
    assert overhang <= 0.11 or cover.count == 64
    assert overhang <= G.default_cover(shape).union().hausdorff_distance(polygon) + 1e-9


def test_a_disk_turning_on_the_spot_sweeps_one_hull_a_few_millimetres_wide() -> None:
    """A circle's polygon is centred on the body origin and turned stays within its
    circumradius, so its sweep needs no piece per turn: a half turn on the spot with a
    move gives one convex area (a box's gives a union of pieces), the hull of the two
    end footprints grown by at most circumradius - inradius (x the buffer's corner
    factor), and it contains the footprint at 49 headings on the way."""
    disk = Circle(0.3)
    a, b = (1.0, 2.0, 0.0), (1.4, 2.1, 3.0)
    swept = G.swept_footprint(disk, a, b, max_angle=0.05)
    assert swept.geom_type == "Polygon"
    assert swept.equals(swept.convex_hull)
    hull = G.footprint(disk, a).union(G.footprint(disk, b)).convex_hull
    (part,) = G.convex_parts(disk)
    gap = float(np.max(np.linalg.norm(part, axis=1))) - disk.radius
    assert 0.0 < gap < 0.003
    assert hull.buffer(1.1 * gap).contains(swept) and swept.contains(hull)
    for s in np.linspace(0.0, 1.0, 49):
        pose = (a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), s * 3.0)
        assert G.footprint(disk, pose).difference(swept).area <= 1e-12
    box = G.swept_footprint(Box((0.6, 0.4)), a, b, max_angle=0.05)
    assert not box.equals(box.convex_hull)


def _plain_kmeans(points: np.ndarray, count: int, iterations: int = 30) -> np.ndarray:
    """The k-means of the covers as first written: every distance again each step."""
    centres = [points[np.argmin(points[:, 0] + 1e-3 * points[:, 1])]]
    for _ in range(1, count):
        dist = np.min(
            np.linalg.norm(points[:, None, :] - np.asarray(centres)[None], axis=2), axis=1
        )
        centres.append(points[int(np.argmax(dist))])
    c = np.asarray(centres, dtype=float)
    for _ in range(iterations):
        labels = np.argmin(np.linalg.norm(points[:, None, :] - c[None], axis=2), axis=1)
        moved = np.array(
            [
                points[labels == k].mean(axis=0) if np.any(labels == k) else c[k]
                for k in range(count)
            ]
        )
        if np.allclose(moved, c, atol=1e-9):
            break
        c = moved
    return c


@pytest.mark.parametrize("seed", range(6))
def test_the_fast_kmeans_gives_the_plain_loops_centres_to_the_bit(seed):
    """The covers' k-means keeps running distances and sorts labels once a step (about
    twice as fast on the shipped worlds' wall covers); its centres are exactly those of
    the plain loops, so every cover, and every solve that uses one, is unchanged. Grid
    samples (ties between equidistant points) and random ones, 2 to 64 centres."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.linspace(0.0, 3.0 + seed, 40), np.linspace(0.0, 0.2 + 0.3 * seed, 40))
    for points in (np.column_stack([gx.ravel(), gy.ravel()]), rng.normal(size=(700, 2))):
        for count in (2, 3, 8, 24, 64):
            fast = G._kmeans_centres(points, count)
            assert np.array_equal(fast, _plain_kmeans(points, count)), (seed, count)
