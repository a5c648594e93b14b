"""Circle obstacles in closed form: the nearest centre outside the forbidden region.

The forbidden region is the swept area and the other obstacles in the way,
grown by the radius (plus the margin), computed with shapely on a circumscribing
buffer; the answer is at most ~0.1 % of the radius plus the margin (1 mm) from
the exact optimum, and never infeasible.
"""

from __future__ import annotations

import math

import shapely
from shapely.geometry import Point
from shapely.geometry.base import BaseGeometry

from cdviz.displace.scene import MARGIN, Scene, violations
from cdviz.tolerances import CIRCLE_SEGMENTS
from cdviz.world import Circle, Obstacle, Pose

CIRCLE_QUAD_SEGS = 16
"""Segments per quarter circle of the buffers that place circles."""


def place_circle(scene: Scene, obstacle: Obstacle) -> tuple[Pose | None, str]:
    """The least translation of a circle clear of everything; (None, reason) if none."""
    shape = obstacle.shape
    assert isinstance(shape, Circle)
    if obstacle.motion == "rotate":
        return None, "a circle that may only rotate cannot clear the path"
    x0, y0, theta0 = obstacle.pose
    centre = Point(x0, y0)
    r_eff = _grown_radius(shape)
    inside = _centres_inside(scene, shape)
    if inside is None:
        return None, "the circle does not fit inside the world bounds"
    xmin, ymin, xmax, ymax = scene.world.bounds
    limit = (
        obstacle.max_displacement
        if obstacle.max_displacement is not None
        else math.hypot(xmax - xmin, ymax - ymin)
    )
    radius = min(limit, shape.radius + 2 * scene.world.robot.shape.extent + 0.5)
    while True:
        scene.check_cancel()
        window = centre.buffer(radius, quad_segs=16)  # inscribed: stays within the limit
        forbidden = _forbidden_near(scene, obstacle, centre, radius, r_eff)
        allowed = window.intersection(inside).difference(forbidden)
        if not allowed.is_empty and allowed.area > 0:
            break
        if radius >= limit:
            if obstacle.max_displacement is not None:
                return None, (
                    f"no place clear of the path within max_displacement "
                    f"{obstacle.max_displacement:g} m"
                )
            return None, "no free place for it in the world"
        radius = min(limit, 2 * radius)
    target = shapely.shortest_line(allowed, centre).coords[0]
    pose: Pose = (float(target[0]), float(target[1]), theta0)
    bad_pieces, bad_ids, outside = violations(scene, obstacle, pose)
    if bad_pieces or bad_ids or outside:
        return None, "placement failed the exact check (numerical trouble)"
    return pose, ""


def nudge_circle(scene: Scene, obstacle: Obstacle, hint: Pose, reach: float) -> Pose | None:
    """The place nearest ``hint`` within ``reach`` [m] of it that is clear of everything
    (and within ``max_displacement`` of the obstacle's own pose); None if there is none.

    A grid search's target for a circle can miss the real path by a sliver (the path is
    smoothed and driven, not the grid's): a small nudge keeps the joint choice."""
    shape = obstacle.shape
    assert isinstance(shape, Circle)
    inside = _centres_inside(scene, shape)
    if obstacle.motion == "rotate" or inside is None:
        return None
    here = Point(hint[0], hint[1])
    window = here.buffer(reach, quad_segs=16).intersection(inside)
    if obstacle.max_displacement is not None:
        own = Point(obstacle.pose[0], obstacle.pose[1])
        window = window.intersection(own.buffer(obstacle.max_displacement, quad_segs=16))
    if window.is_empty:
        return None
    r_eff = _grown_radius(shape)
    allowed = window.difference(_forbidden_near(scene, obstacle, here, reach, r_eff))
    if allowed.is_empty or allowed.area <= 0:
        return None
    target = shapely.shortest_line(allowed, here).coords[0]
    pose: Pose = (float(target[0]), float(target[1]), obstacle.pose[2])
    bad_pieces, bad_ids, outside = violations(scene, obstacle, pose)
    return None if bad_pieces or bad_ids or outside else pose


def _polygon_radius(shape: Circle) -> float:
    """The circumradius of the polygon the exact checks use for the circle."""
    return shape.radius / math.cos(math.pi / CIRCLE_SEGMENTS)


def _grown_radius(shape: Circle) -> float:
    """How far a centre keeps from what it must avoid: the checks' polygon's circumradius
    plus the margin, circumscribed again by the buffer's own segments."""
    return (_polygon_radius(shape) + MARGIN) / math.cos(math.pi / (4 * CIRCLE_QUAD_SEGS))


def _centres_inside(scene: Scene, shape: Circle) -> BaseGeometry | None:
    """Where the centre may be for the circle to stay in the bounds; None if it cannot."""
    xmin, ymin, xmax, ymax = scene.world.bounds
    inner = _polygon_radius(shape) + 1e-6
    if xmax - xmin <= 2 * inner or ymax - ymin <= 2 * inner:
        return None
    return shapely.box(xmin + inner, ymin + inner, xmax - inner, ymax - inner)


def _forbidden_near(
    scene: Scene, obstacle: Obstacle, centre: Point, radius: float, r_eff: float
) -> BaseGeometry:
    """Centres within ``radius`` of ``centre`` that would touch the path or an obstacle in
    the way (both grown by ``r_eff``); what lies further out cannot change that."""
    reach = radius + r_eff + 0.01
    x, y = centre.x, centre.y
    near = [shapely.clip_by_rect(scene.sweep_union(), x - reach, y - reach, x + reach, y + reach)]
    near += [scene.footprints[k] for k in scene.blockers_near(centre, reach, obstacle.id)]
    # Grown one by one, then joined: the same region (growing distributes over a union)
    # in about 0.58 of the time of growing the union, whose outline in a dense field is
    # one long ring (circles-dense-s37-001: 54 calls, 0.19 s -> 0.11 s).
    return shapely.union_all(shapely.buffer(near, r_eff, quad_segs=CIRCLE_QUAD_SEGS))
