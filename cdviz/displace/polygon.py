"""Polygon obstacles (boxes, polygons): the least rigid displacement clear of the path.

Starts: the exact best *translation* (nearest point outside the union of
Minkowski sums, which alone answers ``translate``), that translation turned by
+-0.3 rad, and the paper's Delta push away from the path; ``rotate`` starts from
the smallest clearing turn either way. A start whose result costs more than the
best translation stops there; the best result that passes the exact shapely check
wins (rigid: after a polish on the fine pieces near it); pieces a result still
runs into are added and the NLP (:mod:`cdviz.displace.polygon_nlp`) re-solved.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import shapely
from shapely.geometry import Point
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry.base import BaseGeometry

from cdviz.displace.parts import merged_parts
from cdviz.displace.polygon_nlp import PolygonProblem
from cdviz.displace.scene import MARGIN, Scene, violations
from cdviz.displace.separation import pad, rot
from cdviz.geometry import transform_points
from cdviz.world import Obstacle, Pose

ROTATED_STARTS = (-0.3, 0.3)
"""Turns [rad] of the extra starts around the best translation (rigid polygons)."""
PUSH_START_RATIO = 2.5
"""The away-from-path start is solved unless its cost exceeds this times the best translation's."""
SOLVE_ROUNDS = 4
"""Rounds of (solve, shapely check, add violated pieces) per start."""
POLISH = True
MINKOWSKI_BATCH_POINTS = 1_000_000
"""Most padded vertex differences built at once for the Minkowski sums (16 MB)."""
"""Re-solve the best rigid result on the fine pieces near it (a few cheap iterations)."""


def translation_optimum(problem: PolygonProblem, theta: float) -> tuple[np.ndarray | None, str]:
    """The exact least translation (dx, dy) at heading ``theta`` that clears everything.

    Translating A clear of a convex piece B means d outside the Minkowski sum
    B - A, the convex hull of the pairwise vertex differences. The answer is the
    nearest point to the origin outside the union of these (grown by the
    margin), inside the translations that keep A in the bounds and within
    ``max_displacement``. Searched in growing windows.
    """
    scene, obstacle = problem.scene, problem.obstacle
    R = rot(theta)
    parts = [p.vertices @ R.T + problem.c0 for p in problem.parts]  # world, at d = 0
    body = problem.body @ R.T + problem.c0
    xmin, ymin, xmax, ymax = scene.world.bounds
    lo = np.array([xmin, ymin]) - body.min(axis=0)
    hi = np.array([xmax, ymax]) - body.max(axis=0)
    if np.any(lo > hi):
        return None, "the obstacle does not fit inside the world bounds"
    box = shapely.box(lo[0], lo[1], hi[0], hi[1])
    here = (
        ShapelyPolygon(body)
        if len(problem.parts) == 1
        else problem.polygon(np.array([0.0, 0.0, theta - problem.theta0]))
    )
    limit = obstacle.max_displacement
    diagonal = math.hypot(xmax - xmin, ymax - ymin)
    cap = diagonal if limit is None else limit
    radius = min(cap, obstacle.shape.extent + scene.world.robot.shape.extent + 0.1)
    while True:
        scene.check_cancel()
        _, others = problem.pieces_near(here, radius + MARGIN)
        _, coarse_tree, coarse_vertices = scene.coarse()
        robot = coarse_tree.query(here, predicate="dwithin", distance=radius + MARGIN)
        convex = [coarse_vertices[int(j)] for j in sorted(robot)]
        for k in sorted(others):
            o = scene.world.obstacles[k]
            pose = scene.current[o.id]
            convex.extend(transform_points(q, pose) for q in merged_parts(o.shape))
        window = Point(0.0, 0.0).buffer(radius, quad_segs=16).intersection(box)
        if convex:
            hulls = minkowski_hulls(parts, convex, window.buffer(2 * MARGIN), scene.check_cancel)
            grown = shapely.buffer(hulls, 1.2 * MARGIN, join_style="mitre", mitre_limit=10.0)
            allowed = window.difference(shapely.union_all(grown)) if len(grown) else window
        else:
            allowed = window
        if not allowed.is_empty and allowed.area > 0:
            break
        if radius >= cap:
            if limit is not None:
                return None, f"no place clear of the path within max_displacement {limit:g} m"
            return None, "no free place for it in the world"
        radius = min(cap, 2 * radius)
    d = np.asarray(shapely.shortest_line(allowed, Point(0.0, 0.0)).coords[0], dtype=float)
    return d, ""


def minkowski_hulls(
    parts: list[np.ndarray],
    convex: list[np.ndarray],
    window: BaseGeometry,
    check_cancel: Callable[[], None],
) -> np.ndarray:
    """The Minkowski sums B - A (hulls of the pairwise vertex differences) that meet
    ``window``, for every part A and piece B, built in batches of at most
    ``MINKOWSKI_BATCH_POINTS`` points (many large parts would otherwise ask for
    gigabytes at once)."""
    pairs = [(a, b) for a in parts for b in convex]
    out: list[np.ndarray] = []
    start = 0
    while start < len(pairs):
        check_cancel()
        stop, size = start, 0  # the batch pads every sum to its largest, size
        while stop < len(pairs):
            a, b = pairs[stop]
            grown = max(size, len(a) * len(b))
            if stop > start and grown * (stop - start + 1) > MINKOWSKI_BATCH_POINTS:
                break
            size, stop = grown, stop + 1
        sums = [(b[:, None, :] - a[None, :, :]).reshape(-1, 2) for a, b in pairs[start:stop]]
        size = max(len(q) for q in sums)
        padded = np.stack([pad(q, size) for q in sums])
        hulls = shapely.convex_hull(shapely.polygons(padded))  # (as in swept.sweep)
        # Only what reaches into the window can shape the free part of it.
        out.append(hulls[shapely.intersects(hulls, window)])
        start = stop
    return np.concatenate(out) if out else np.zeros(0, dtype=object)


def solve_from(
    problem: PolygonProblem,
    z0: np.ndarray,
    near: tuple[set[int], set[int]] | None = None,
    bound: float = math.inf,
) -> tuple[np.ndarray | None, str]:
    """SLSQP from z0 with lazily added pieces; the result passes the exact check.

    ``near`` (robot pieces, blocking obstacles) seeds the constraints; without it,
    what is near the start. A result costing more than ``bound`` (a cost already
    reached elsewhere) is given up at once: it cannot win.
    """
    scene, obstacle = problem.scene, problem.obstacle
    # Constraints are generated lazily: what is near (the start, or every pose
    # cheaper than the bound), and whatever the exact check finds the result
    # running into later.
    if near is None:
        moved = problem.polygon(problem.full(z0))
        reach = 0.05 + (0.25 * obstacle.shape.extent if 2 in problem.axes else 0.0)
        robot, others = problem.pieces_near(moved, reach)
    else:
        robot, others = set(near[0]), set(near[1])
    z = z0
    for _ in range(SOLVE_ROUNDS):
        scene.check_cancel()
        pairs = problem.build_pairs(robot, others)
        z = problem.solve(z, pairs)
        if problem.objective(z)[0] > bound:
            return None, "the optimiser's result costs more than a pose already found"
        pose = problem.pose(z)
        bad_pieces, bad_ids, outside = violations(scene, obstacle, pose)
        t = problem.full(z)
        limit = obstacle.max_displacement
        over = limit is not None and math.hypot(t[0], t[1]) > limit + 1e-9
        if not (bad_pieces or bad_ids or outside or over):
            return z, ""
        if outside and not problem.use_bounds:
            problem.use_bounds = True  # the bounds matter here after all: add them, re-solve
            continue
        new_robot = set(bad_pieces) - robot
        new_others = {scene.index[i] for i in bad_ids} - others
        if not new_robot and not new_others:
            values, _ = problem.constraints(z, pairs)
            what = "the path" + (f" and obstacles {', '.join(bad_ids)}" if bad_ids else "")
            return None, (
                f"the optimiser found no pose clear of {what}"
                + (" inside the bounds" if outside else "")
                + (f" within max_displacement {limit:g} m" if over else "")
                + f" (constraint violation {max(0.0, -float(np.min(values))):.3g})"
            )
        robot |= new_robot
        others |= new_others
    return None, "the optimiser kept running into new path pieces"


def place_polygon(scene: Scene, obstacle: Obstacle) -> tuple[Pose | None, str]:
    """The least displacement of a polygon in its ``motion``; (None, reason) if none."""
    problem = PolygonProblem(scene, obstacle)
    candidates: list[np.ndarray] = []
    reasons: list[str] = []
    if obstacle.motion in ("translate", "rigid"):
        d, reason = translation_optimum(problem, problem.theta0)
        if d is not None:
            z = np.array([d[0], d[1], 0.0])[list(problem.axes)]
            bad_pieces, bad_ids, outside = violations(scene, obstacle, problem.pose(z))
            if not (bad_pieces or bad_ids or outside):
                candidates.append(z)
        else:
            reasons.append(reason)
    if obstacle.motion == "rigid":
        _solve_rigid(problem, candidates, reasons)
    elif obstacle.motion == "rotate":
        _solve_rotate(problem, candidates, reasons)
    elif not candidates:
        # translate: the exact answer failed its check (numerics); fall back to the NLP.
        for z0 in problem.starts():
            solved, reason = solve_from(problem, z0)
            if solved is not None:
                candidates.append(solved)
                break
            reasons.append(reason)
    if not candidates:
        return None, reasons[0] if reasons else "the optimiser found no pose clear of the path"
    best = min(candidates, key=lambda z: problem.objective(z)[0])
    return problem.pose(best), ""


def _rigid_starts(problem: PolygonProblem, candidates: list[np.ndarray]) -> list[np.ndarray]:
    """Starts that let it turn too: the best translation, it turned a little either way,
    and the paper's push away from the path (which may find the other side)."""
    starts = list(candidates)
    away = problem.away_direction()
    for T in candidates[:1]:
        # The best translation turned a little either way, pushed clear along the
        # translation: reaches the rotated optima a polish from T alone misses.
        norm = float(np.linalg.norm(T[:2]))
        u = T[:2] / norm if norm > 1e-9 else away
        if u is not None:
            starts += [problem.push(u, turn, T[:2]) for turn in ROTATED_STARTS]
    if away is not None:
        push = problem.push(away)
        # Worth a solve unless it starts far worse than the best translation.
        best_cost = min((problem.objective(z)[0] for z in candidates), default=math.inf)
        if problem.objective(push)[0] <= PUSH_START_RATIO * best_cost:
            starts.append(push)
    return starts


def _solve_rigid(problem: PolygonProblem, candidates: list[np.ndarray], reasons: list[str]) -> None:
    """Add to ``candidates`` the rigid results from every start (and a polish of the best)."""
    starts = _rigid_starts(problem, candidates)
    # A start whose result costs more than the best translation cannot win: it
    # stops there instead of adding pieces and solving again.
    bound = problem.objective(candidates[0])[0] if candidates else math.inf
    solved_any = False
    for z0 in starts:
        solved, reason = solve_from(problem, z0, None, bound * (1 + 1e-9) + 1e-12)
        if solved is not None:
            candidates.append(solved)
            solved_any = True
        else:
            reasons.append(reason)
    if solved_any and POLISH:
        best = min(candidates, key=lambda z: problem.objective(z)[0])
        fine = problem.pieces_near(problem.polygon(problem.full(best)), 0.05)
        polished, _ = solve_from(problem, best, fine, problem.objective(best)[0])
        if polished is not None:
            candidates.append(polished)


def _solve_rotate(
    problem: PolygonProblem, candidates: list[np.ndarray], reasons: list[str]
) -> None:
    """Add to ``candidates`` the turns found from the smallest clearing turn either way."""
    for z0 in problem.rotation_starts():
        solved, reason = solve_from(problem, z0)
        if solved is not None:
            candidates.append(solved)
        else:
            reasons.append(reason)
    if not candidates and problem.no_clear_turn:
        reasons.insert(
            0,
            "no turn about its pose origin clears the path (a 2.5 degree scan found "
            "none either way, nor did the optimiser)",
        )
