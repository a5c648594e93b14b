"""The NLP of one polygon obstacle: a rigid pose change against convex pieces.

Variables: ``(dx, dy, dtheta)``, or its ``translate`` / ``rotate`` subset (no
shear, no mirror image). Objective: the summed squared vertex displacement (the
paper's), in closed form with its gradient. Constraints: a separating-axis signed
distance >= the margin from each nearby convex piece (analytic gradients), the
world bounds on every vertex when near them, and ``max_displacement``. Solved
with SLSQP under an evaluation budget. Starts: the paper's Delta push away from
the path, and for ``rotate`` the smallest clearing turn either way.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.optimize import minimize
from shapely.geometry import Point
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry.base import BaseGeometry

from cdviz.displace.parts import merged_parts
from cdviz.displace.scene import MARGIN, Scene
from cdviz.displace.separation import Convex, Pairs, convex, rot
from cdviz.displace.swept import body_of, footprint_at
from cdviz.geometry import transform_points
from cdviz.world import Obstacle, Pose

SLSQP_ITERATIONS = 20
"""Iterations per SLSQP solve; a start that needs more is not worth its time."""
SLSQP_EVALUATIONS = 60
"""Constraint evaluations per SLSQP solve (caps line searches stuck at kinks of the bound)."""
SLSQP_FTOL = 1e-6
"""SLSQP stops when the objective (summed squared vertex displacement [m^2]) changes by
less than this: a millimetre-scale change of the push. 1e-10 cost about 15 % more of
stage 2's time on room and polygon worlds for pushes equal to within 3 mm."""


class _OutOfBudget(Exception):
    """An SLSQP run used up its evaluations."""


_MOTION_AXES = {"rigid": (0, 1, 2), "translate": (0, 1), "rotate": (2,)}


class PolygonProblem:
    """The NLP of one polygon obstacle against a set of convex pieces."""

    def __init__(self, scene: Scene, obstacle: Obstacle):
        self.scene = scene
        self.obstacle = obstacle
        self.axes = _MOTION_AXES[obstacle.motion]
        x0, y0, theta0 = obstacle.pose
        self.c0 = np.array([x0, y0])
        self.theta0 = theta0
        self.parts = [convex(p) for p in merged_parts(obstacle.shape)]
        self.q = body_of(obstacle.shape) @ rot(theta0).T  # (V, 2) world offsets
        self.body = body_of(obstacle.shape)
        self.n_vertices = len(self.q)
        self.q_sum = self.q.sum(axis=0)
        self.q_norm = float(np.sum(self.q**2))
        self.blocker_convex: dict[int, list[Convex]] = {}  # world obstacle index -> parts
        # Bound constraints only near the bounds (or once a result leaves them).
        xmin, ymin, xmax, ymax = scene.world.bounds
        room = min(x0 - xmin, xmax - x0, y0 - ymin, ymax - y0)
        reach = 2 * obstacle.shape.extent + 2 * scene.world.robot.shape.extent + 0.5
        self.use_bounds = room < reach
        self.no_clear_turn = False  # set by rotation_starts
        self._bounds_rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    # pose helpers ---------------------------------------------------------
    def full(self, z: np.ndarray) -> np.ndarray:
        t = np.zeros(3)
        t[list(self.axes)] = z
        return t

    def pose(self, z: np.ndarray) -> Pose:
        t = self.full(z)
        return (float(self.c0[0] + t[0]), float(self.c0[1] + t[1]), float(self.theta0 + t[2]))

    def polygon(self, t: np.ndarray) -> ShapelyPolygon:
        return footprint_at(
            self.obstacle.shape, (self.c0[0] + t[0], self.c0[1] + t[1], self.theta0 + t[2])
        )

    # candidate pieces -------------------------------------------------------
    def pieces_near(self, geometry: BaseGeometry, distance: float) -> tuple[set[int], set[int]]:
        robot = {
            int(j)
            for j in self.scene.piece_tree.query(geometry, predicate="dwithin", distance=distance)
        }
        others = set(self.scene.blockers_near(geometry, distance, self.obstacle.id))
        return robot, others

    def build_pairs(self, robot: set[int], others: set[int]) -> Pairs | None:
        fixed: list[Convex] = [self.scene.convex_piece(j) for j in sorted(robot)]
        for k in sorted(others):
            if k not in self.blocker_convex:
                o = self.scene.world.obstacles[k]
                pose = self.scene.current[o.id]
                self.blocker_convex[k] = [
                    convex(transform_points(p, pose)) for p in merged_parts(o.shape)
                ]
            fixed.extend(self.blocker_convex[k])
        if not fixed:
            return None
        return Pairs.all_against_all(self.parts, fixed)

    # objective and constraints --------------------------------------------
    def objective(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        """Summed squared vertex displacement and its gradient.

        With e_k = d + (R - I) q_k over the V vertices: sum |e_k|^2 =
        V |d|^2 + 2 d.(R - I) S + 2 Q (1 - cos dtheta), S = sum q_k, Q = sum |q_k|^2.
        """
        t = self.full(z)
        c, s = math.cos(t[2]), math.sin(t[2])
        Sx, Sy = self.q_sum
        rs = (c * Sx - s * Sy - Sx, s * Sx + c * Sy - Sy)  # (R - I) S
        dx, dy = t[0], t[1]
        value = (
            self.n_vertices * (dx * dx + dy * dy)
            + 2 * (dx * rs[0] + dy * rs[1])
            + 2 * self.q_norm * (1 - c)
        )
        jrs = (-(s * Sx + c * Sy), c * Sx - s * Sy)  # J R S
        grad = np.array(
            [
                2 * self.n_vertices * dx + 2 * rs[0],
                2 * self.n_vertices * dy + 2 * rs[1],
                2 * (dx * jrs[0] + dy * jrs[1]) + 2 * self.q_norm * s,
            ]
        )
        return float(value), grad[list(self.axes)]

    def constraints(self, z: np.ndarray, pairs: Pairs | None) -> tuple[np.ndarray, np.ndarray]:
        """Values (>= 0 when feasible) and Jacobian (m, nz)."""
        t = self.full(z)
        theta = self.theta0 + t[2]
        R = rot(theta)
        c = self.c0 + t[:2]
        values: list[np.ndarray] = []
        jac: list[np.ndarray] = []
        if pairs is not None:
            sd, g = pairs.distance(R, c)
            values.append(sd - MARGIN)
            jac.append(g)
        if self.use_bounds:
            # World bounds on every vertex: x - xmin, xmax - x, y - ymin, ymax - y >= 0,
            # as sign * (vertex coordinate) + offset, rows in that order.
            if self._bounds_rows is None:
                xmin, ymin, xmax, ymax = self.scene.world.bounds
                V = len(self.body)
                sign = np.repeat([1.0, -1.0, 1.0, -1.0], V)
                offset = np.repeat([-xmin, xmax, -ymin, ymax], V)
                jb = np.zeros((4 * V, 3))
                jb[: 2 * V, 0] = sign[: 2 * V]
                jb[2 * V :, 1] = sign[2 * V :]
                self._bounds_rows = (sign, offset, jb)
            sign, offset, jb = self._bounds_rows
            w = self.body @ R.T  # (V, 2) vertex offsets from the centre
            verts = w + c
            values.append(
                sign * np.concatenate([verts[:, 0], verts[:, 0], verts[:, 1], verts[:, 1]]) + offset
            )
            jb = jb.copy()
            # d x / d theta = -w_y, d y / d theta = w_x
            jb[:, 2] = sign * np.concatenate([-w[:, 1], -w[:, 1], w[:, 0], w[:, 0]])
            jac.append(jb)
        limit = self.obstacle.max_displacement
        if limit is not None and self.obstacle.motion != "rotate":
            values.append(np.array([limit**2 - t[0] ** 2 - t[1] ** 2]))
            jac.append(np.array([[-2 * t[0], -2 * t[1], 0.0]]))
        if not values:  # nothing near: a constraint that always holds keeps SLSQP happy
            values, jac = [np.ones(1)], [np.zeros((1, 3))]
        return np.concatenate(values), np.vstack(jac)[:, list(self.axes)]

    def solve(self, z0: np.ndarray, pairs: Pairs | None) -> np.ndarray:
        """SLSQP from z0; at most ``SLSQP_EVALUATIONS`` constraint evaluations.

        The separating-axis bound is not smooth where its axis switches, and
        there SLSQP's line search can spend a hundred evaluations for nothing; a
        run out of budget returns the best (least objective) feasible point it
        evaluated, else the least violating one.
        """
        cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        best: list[Any] = [math.inf, math.inf, np.asarray(z0, dtype=float)]  # violation, f, z
        count = [0]

        def evaluate(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = z.tobytes()
            if key not in cache:
                self.scene.check_cancel()
                if count[0] >= SLSQP_EVALUATIONS:
                    raise _OutOfBudget
                count[0] += 1
                cache.clear()
                values = self.constraints(z, pairs)
                cache[key] = values
                violation = max(0.0, -float(np.min(values[0])))
                f = self.objective(z)[0]
                if (violation, f) < (best[0], best[1]) or (best[0] > 0 and violation < best[0]):
                    best[:] = [violation, f, np.array(z, dtype=float)]
            return cache[key]

        try:
            result = minimize(
                self.objective,
                z0,
                jac=True,
                method="SLSQP",
                constraints=[
                    {
                        "type": "ineq",
                        "fun": lambda z: evaluate(z)[0],
                        "jac": lambda z: evaluate(z)[1],
                    }
                ],
                options={"maxiter": SLSQP_ITERATIONS, "ftol": SLSQP_FTOL},
            )
        except _OutOfBudget:
            return np.asarray(best[2], dtype=float)
        return np.asarray(result.x, dtype=float)

    # starts -----------------------------------------------------------------
    def push(
        self, direction: np.ndarray, dtheta: float = 0.0, base: np.ndarray | None = None
    ) -> np.ndarray:
        """The paper's Delta start: from ``base`` (dx, dy) turned by ``dtheta``, the shift
        along ``direction`` that clears the path pieces; returns (dx, dy, dtheta)."""
        start = np.zeros(2) if base is None else np.asarray(base, dtype=float)
        shift = 0.0
        R = rot(self.theta0 + dtheta)
        for _ in range(8):
            t = np.array([*(start + direction * shift), dtheta])
            poly = self.polygon(t)
            hits = [
                int(j)
                for j in self.scene.piece_tree.query(poly, predicate="dwithin", distance=MARGIN)
            ]
            if not hits:
                break
            a = self.body @ R.T + self.c0 + t[:2]
            lo_a = float(np.min(a @ direction))
            extra = max(
                float(np.max(self.scene.convex_piece(j).vertices @ direction)) - lo_a for j in hits
            )
            shift += max(extra, 0.0) + 2 * MARGIN
        return np.array([*(start + direction * shift), dtheta])

    def starts(self) -> list[np.ndarray]:
        if self.obstacle.motion == "rotate":
            return self.rotation_starts()
        directions = [np.array(d, dtype=float) for d in ((1, 0), (-1, 0), (0, 1), (0, -1))]
        away = self.away_direction()
        if away is not None:
            directions.append(away)
        starts = [self.push(d) for d in directions]
        return [s[list(self.axes)] for s in starts]

    def away_direction(self) -> np.ndarray | None:
        """Unit vector from the nearest robot pose to the obstacle centre."""
        xy = self.scene.poses[:, :2]
        delta = self.c0 - xy
        dist = np.linalg.norm(delta, axis=1)
        k = int(np.argmin(dist))
        if dist[k] > 1e-6:
            return delta[k] / dist[k]
        # On the path: the normal to the path's direction there.
        lo, hi = max(0, k - 1), min(len(xy) - 1, k + 1)
        tangent = xy[hi] - xy[lo]
        norm = float(np.linalg.norm(tangent))
        if norm < 1e-9:
            return None
        return np.array([-tangent[1], tangent[0]]) / norm

    def rotation_starts(self) -> list[np.ndarray]:
        """The smallest turns either way that clear the path pieces (a 2.5 degree scan);
        where no turn does, the most clearing one (the NLP may still find a way)."""
        hull_r = float(np.max(np.linalg.norm(self.body, axis=1)))
        reach = hull_r + MARGIN + 0.05
        # The coarse pieces: fewer, and only starts are chosen here.
        _, coarse_tree, coarse_vertices = self.scene.coarse()
        fixed = [
            convex(coarse_vertices[int(j)])
            for j in coarse_tree.query(Point(self.c0), predicate="dwithin", distance=reach)
        ]
        for k in self.scene.blockers_near(Point(self.c0), reach, self.obstacle.id):
            o = self.scene.world.obstacles[k]
            pose = self.scene.current[o.id]
            fixed += [convex(transform_points(q, pose)) for q in merged_parts(o.shape)]
        if not fixed:
            return [np.zeros(1)]
        pairs = Pairs.all_against_all(self.parts, fixed)
        angles = np.deg2rad(np.arange(2.5, 180.1, 2.5))
        starts: list[np.ndarray] = []
        blocked = 0
        for sign in (1.0, -1.0):
            best, best_angle = -math.inf, 0.0
            for chunk in np.array_split(angles, 9):  # small batches: stop at the first clear turn
                self.scene.check_cancel()
                clearance = pairs.min_distance_at(self.theta0 + sign * chunk, self.c0)  # (M,)
                ok = np.flatnonzero(clearance >= MARGIN)
                if len(ok):
                    best_angle = float(chunk[ok[0]])
                    break
                k = int(np.argmax(clearance))
                if clearance[k] > best:
                    best, best_angle = float(clearance[k]), float(chunk[k])
            else:
                blocked += 1
            starts.append(np.array([sign * best_angle]))
        self.no_clear_turn = blocked == 2
        return starts
