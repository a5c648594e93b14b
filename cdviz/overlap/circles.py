"""Obstacle circles in numpy: culling, depths and clearances outside the NLP.

The NLP sees obstacles only as circles in parameter slots; these functions choose
which circles fill the slots at each MPC step, measure what the executed motion
overlapped, and check the result against the fixed obstacles with shapely.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
import shapely

from cdviz.geometry import CircleCover, default_cover, footprint, pair_depths
from cdviz.overlap.nlp import FIXED_FIELDS
from cdviz.tolerances import TOUCH_DEPTH
from cdviz.world import Circle as ShapeCircle
from cdviz.world import Obstacle, Shape, World

FAR = 1.0e3  # [m] where unused obstacle slots sit (relative to nothing; r = 0)


@dataclass
class Circles:
    """Obstacle circles in the world frame, with the obstacle each belongs to."""

    centers: np.ndarray  # (M, 2)
    radii: np.ndarray  # (M,)
    owner: np.ndarray  # (M,) index into the obstacle list

    @staticmethod
    def of(
        obstacles: Iterable[Obstacle], cover_of: Callable[[Shape], CircleCover] = default_cover
    ) -> Circles:
        centers, radii, owner = [], [], []
        for k, obstacle in enumerate(obstacles):
            cover = cover_of(obstacle.shape)
            c, r = cover.at(obstacle.pose)
            centers.append(c)
            radii.append(r)
            owner.append(np.full(len(r), k))
        if not centers:
            return Circles(np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=int))
        return Circles(np.vstack(centers), np.concatenate(radii), np.concatenate(owner))


def robot_circles(cover: CircleCover, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Robot circle centres (N, A, 2) and radii (A,) at poses (N, 3)."""
    c = np.cos(poses[:, 2])[:, None]
    s = np.sin(poses[:, 2])[:, None]
    b = cover.centers_array  # (A, 2)
    x = poses[:, 0:1] + c * b[:, 0] - s * b[:, 1]
    y = poses[:, 1:2] + s * b[:, 0] + c * b[:, 1]
    return np.stack([x, y], axis=2), cover.radii_array


def depth_per_obstacle(
    cover: CircleCover, poses: np.ndarray, circles: Circles, n_obstacles: int
) -> np.ndarray:
    """Summed circle-pair depth (N, n_obstacles) at poses (N, 3)."""
    out = np.zeros((len(poses), n_obstacles))
    if len(circles.radii) == 0 or len(poses) == 0:
        return out
    centres, radii = robot_circles(cover, poses)
    for a in range(len(radii)):
        depth = pair_depths(
            centres[:, a, :], np.full(len(poses), radii[a]), circles.centers, circles.radii
        )
        np.add.at(out.T, circles.owner, depth.T)  # sum each obstacle's circles
    return out


def clearance(cover: CircleCover, poses: np.ndarray, circles: Circles) -> np.ndarray:
    """Smallest gap between any robot circle and each obstacle circle over poses: (M,)."""
    centres, radii = robot_circles(cover, poses)  # (N, A, 2)
    pts = centres.reshape(-1, 2)
    rr = np.tile(radii, len(poses))
    d = np.linalg.norm(pts[:, None, :] - circles.centers[None, :, :], axis=2)
    return np.min(d - rr[:, None] - circles.radii[None, :], axis=0)


@dataclass
class Segments:
    """Fixed obstacles exactly, as segments with a radius (capsules) in the world frame.

    A polygon is its boundary edges (radius 0); a circle one segment of zero length
    with the circle's radius. A robot circle is clear of a fixed obstacle it does not
    contain when it keeps its radius from every one of these segments.
    """

    starts: np.ndarray  # (M, 2)
    ends: np.ndarray  # (M, 2)
    radii: np.ndarray  # (M,)
    owner: np.ndarray  # (M,) index into the obstacle list

    @staticmethod
    def of(obstacles: Iterable[Obstacle]) -> Segments:
        starts, ends, radii, owner = [], [], [], []
        for k, obstacle in enumerate(obstacles):
            if isinstance(obstacle.shape, ShapeCircle):
                centre = np.asarray(obstacle.pose[:2], dtype=float).reshape(1, 2)
                starts.append(centre)
                ends.append(centre)
                radii.append(np.array([float(obstacle.shape.radius)]))
            else:
                ring = np.asarray(footprint(obstacle.shape, obstacle.pose).exterior.coords)
                starts.append(ring[:-1])
                ends.append(ring[1:])
                radii.append(np.zeros(len(ring) - 1))
            owner.append(np.full(len(radii[-1]), k))
        if not starts:
            empty = np.zeros((0, 2))
            return Segments(empty, empty, np.zeros(0), np.zeros(0, dtype=int))
        return Segments(
            np.vstack(starts), np.vstack(ends), np.concatenate(radii), np.concatenate(owner)
        )

    def take(self, idx: np.ndarray) -> Segments:
        return Segments(self.starts[idx], self.ends[idx], self.radii[idx], self.owner[idx])


def point_segment_distance(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Distance from each point (N, 2) to each segment (M, 2)-(M, 2): (N, M) [m]."""
    delta = ends - starts  # (M, 2)
    length2 = np.einsum("ij,ij->i", delta, delta)
    rel = points[:, None, :] - starts[None, :, :]  # (N, M, 2)
    t = np.einsum("nmj,mj->nm", rel, delta) / np.where(length2 > 0, length2, 1.0)
    t = np.clip(np.where(length2 > 0, t, 0.0), 0.0, 1.0)
    nearest = starts[None, :, :] + t[:, :, None] * delta[None, :, :]
    return np.linalg.norm(points[:, None, :] - nearest, axis=2)


def segment_clearance(cover: CircleCover, poses: np.ndarray, segments: Segments) -> np.ndarray:
    """Smallest gap between any robot circle and each fixed segment over poses: (M,) [m].

    Negative where a robot circle reaches across a segment (or an obstacle's boundary).
    """
    centres, radii = robot_circles(cover, np.asarray(poses).reshape(-1, 3))
    pts = centres.reshape(-1, 2)
    rr = np.tile(radii, len(centres))
    d = point_segment_distance(pts, segments.starts, segments.ends)
    return np.min(d - rr[:, None] - segments.radii[None, :], axis=0)


def interpolate(states: np.ndarray, count: int) -> np.ndarray:
    """States with ``count`` linear points between consecutive ones: (T * (count+1) + 1, 3)."""
    if count <= 0 or len(states) < 2:
        return states
    fractions = np.arange(count + 1) / (count + 1)
    delta = states[1:] - states[:-1]
    inner = states[:-1, None, :] + fractions[None, :, None] * delta[:, None, :]
    return np.vstack([inner.reshape(-1, 3), states[-1:]])


def fixed_slots(
    cover: CircleCover,
    x: np.ndarray,
    predicted: np.ndarray,
    segments: Segments,
    goal_gap: np.ndarray,
    must: np.ndarray,
    budget: int,
    margin: float,
) -> np.ndarray:
    """Fixed-segment parameters (budget, 5: ax, ay, bx, by, r): the ``must`` segments,
    then the nearest to the prediction, each grown by ``margin`` [m] unless the state
    or goal is closer.

    The NLP checks a slot's start vertex against the chords between samples, not its
    end (``nlp._fixed_rows``); the end is the next edge's start, and that edge is at
    least as near to the prediction as the vertex, so it ranks no later."""
    slots = np.zeros((budget, FIXED_FIELDS))
    slots[:, 0:4] = FAR
    gap = segment_clearance(cover, predicted, segments)
    order = np.argsort(gap, kind="stable")
    rest = order[~np.isin(order, must)]
    chosen = np.concatenate([must, rest])[:budget].astype(int)
    n = len(chosen)
    # "No deeper than now": shrink a segment the current state already comes near.
    now = segment_clearance(cover, x[None, :], segments.take(chosen))
    slots[:n, 0:2] = segments.starts[chosen]
    slots[:n, 2:4] = segments.ends[chosen]
    # Nor closer than the goal needs: the goal (checked free with its footprint) may
    # lie nearer to an obstacle than the margin.
    allowed = np.minimum(np.minimum(margin, now - 1e-6), goal_gap[chosen] - 1e-6)
    slots[:n, 4] = segments.radii[chosen] + allowed
    return slots


def subset(circles: Circles, idx: np.ndarray) -> Circles:
    return Circles(circles.centers[idx], circles.radii[idx], circles.owner[idx])


def relaxed_bounds(
    bounds: tuple[float, float, float, float], cover: CircleCover, poses: np.ndarray, margin: float
) -> np.ndarray:
    """World bounds shrunk by the margin, widened just enough that the robot's circles
    at the poses (N, 3) (the current state and the goal) are inside."""
    bounds = (bounds[0] + margin, bounds[1] + margin, bounds[2] - margin, bounds[3] - margin)
    centres, radii = robot_circles(cover, np.asarray(poses).reshape(-1, 3))  # (N, A, 2)
    lo = np.min(centres - radii[None, :, None], axis=(0, 1)) - 1e-6
    hi = np.max(centres + radii[None, :, None], axis=(0, 1)) + 1e-6
    return np.array(
        [min(bounds[0], lo[0]), min(bounds[1], lo[1]), max(bounds[2], hi[0]), max(bounds[3], hi[1])]
    )


def fixed_violations(
    world: World, cover: CircleCover, dense: np.ndarray, fix_circles: Circles
) -> tuple[str, ...]:
    """Fixed obstacles (and "bounds") the robot's footprint overlaps at the dense poses."""
    found: list[str] = []
    xmin, ymin, xmax, ymax = world.bounds
    box = shapely.box(xmin, ymin, xmax, ymax)
    centres, radii = robot_circles(cover, dense)
    outside = np.any(
        (centres[:, :, 0] - radii < xmin)
        | (centres[:, :, 1] - radii < ymin)
        | (centres[:, :, 0] + radii > xmax)
        | (centres[:, :, 1] + radii > ymax),
        axis=1,
    )
    for k in np.flatnonzero(outside):
        if not box.buffer(1e-9).contains(footprint(world.robot.shape, dense[k])):
            found.append("bounds")
            break
    fixed = world.fixed
    if len(fix_circles.radii):
        depth = depth_per_obstacle(cover, dense, fix_circles, len(fixed))
        for j in np.flatnonzero(np.any(depth > TOUCH_DEPTH, axis=0)):
            polygon = footprint(fixed[j].shape, fixed[j].pose)
            for k in np.flatnonzero(depth[:, j] > TOUCH_DEPTH):
                if footprint(world.robot.shape, dense[k]).intersection(polygon).area > 1e-9:
                    found.append(fixed[j].id)
                    break
    return tuple(found)
