"""The stage runner: which obstacles the path overlaps, in which order they move.

Every movable obstacle whose exact footprint overlaps a swept piece is removed
(``motion="remove"``: no NLP, no room needed, and it is in nobody's way after) or
moved, one at a time in the order the path meets them, to its least displacement
(:mod:`cdviz.displace.circle`, :mod:`cdviz.displace.polygon`). If some obstacle
fails, the whole sequence is tried once more with the failed ones first, and the
better outcome kept. Given ``hints`` (poses a grid search chose for the obstacles
together), the sequence is also tried with each obstacle at its hint where that pose
passes the exact check, and kept if it is better. What cannot be cleared is returned
in ``unresolved`` with a reason, never dropped.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from cdviz.cancel import Cancel
from cdviz.displace.circle import nudge_circle, place_circle
from cdviz.displace.polygon import place_polygon
from cdviz.displace.results import (
    BOUND_REASON,
    Displacement,
    DisplacementResult,
    displacement_of,
    removal_of,
)
from cdviz.displace.scene import Scene, violations
from cdviz.displace.separation import Convex
from cdviz.displace.swept import footprint_at, sweep
from cdviz.errors import CancelledError
from cdviz.tolerances import OVERLAP_AREA
from cdviz.world import Circle, Obstacle, Pose, World

CostBound = float | Callable[[], float | None] | None
"""A cost bound, or a callable giving the current one (a planner's best plan may
improve while a stage runs: the stage stops as soon as it is beaten)."""


def bound_now(bound: CostBound) -> float | None:
    """The bound's value now."""
    return bound() if callable(bound) else bound


def run_displacement_stage(
    world: World,
    poses: np.ndarray,
    *,
    cancel: Cancel | None = None,
    progress: Callable[[int, int], None] | None = None,
    chord_slack: np.ndarray | float = 0.0,
    cost_bound: CostBound = None,
    hints: Mapping[str, Pose] | None = None,
) -> DisplacementResult:
    """Displace every movable obstacle the swept trajectory overlaps, as little as possible.

    Args:
        world: the world, obstacles at their original poses.
        poses: dense robot poses (N, 3); the footprint is swept between consecutive poses.
        cancel: checked between obstacles; raises :class:`cdviz.errors.CancelledError`.
        progress: called as ``progress(done, total)`` over the overlapped obstacles.
        chord_slack: how far the real path strays from the chord of each dense
            interval (N - 1,) or of all [m]; the swept robot grows by it (the exact
            check grows by the same bound, ``RobotModel.chord_deviation``).
        cost_bound: stop once the removed weight plus the summed displacement passes
            this (a planner that holds a cheaper plan needs no more of this one); the
            obstacles not tried are unresolved with :data:`BOUND_REASON` and the result
            says ``cut_by_bound``. A callable is asked before each obstacle.
        hints: obstacle id -> a pose chosen for it jointly with the others (an MCD grid
            route's targets). Each obstacle is placed on its own, nearest first, so in
            a dense field one push can land where the next obstacle stands and that
            one must then go further. A further attempt puts every obstacle at its
            hint where the hint is clear, the others placed as usual; the better of
            the attempts (fewer failures, then less displacement) is kept
            (circles-dense-s14-000's coarse route: 5.07 -> 4.90 m; where the driven
            path meets obstacles the route did not, few hints are clear and the
            attempt seldom wins).

    Returns:
        The displacements, and (id, reason) for every overlapped obstacle that
        could not be cleared: fixed ones, ones whose ``motion`` or
        ``max_displacement`` cannot clear the path, ones with no free place.
    """
    started = time.perf_counter()
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    if cancel is not None and cancel.cancelled:
        raise CancelledError("displacement stage cancelled")
    pieces, steps = sweep(world.robot.shape, poses, chord_slack=chord_slack)
    tree = shapely.STRtree(pieces)
    if cancel is not None and cancel.cancelled:
        raise CancelledError("displacement stage cancelled")
    first_touch = _first_touch_steps(world, pieces, steps, tree, cancel)
    overlapped = tuple(o.id for o in world.obstacles if o.id in first_touch)
    fixed_hit = [
        (oid, "fixed obstacle overlapped by the trajectory")
        for oid in overlapped
        if not world.obstacle(oid).movable
    ]
    movable = [oid for oid in overlapped if world.obstacle(oid).movable]
    # Removable obstacles need no NLP and no room: they are lifted away, and from
    # then on are in nobody's way (the others may be pushed into where they stood).
    removals = [
        removal_of(world.obstacle(oid))
        for oid in sorted(movable, key=lambda oid: first_touch[oid])
        if world.obstacle(oid).removable
    ]
    gone = frozenset(d.id for d in removals)
    order = sorted((oid for oid in movable if oid not in gone), key=lambda oid: first_touch[oid])

    runs = _Sequencer(world, poses, pieces, steps, tree, len(order), cancel, progress, gone)
    runs.tick()
    # What the obstacles share, built up front so per-obstacle times are their own.
    runs.build_shared([world.obstacle(oid) for oid in order])
    setup_s = time.perf_counter() - started

    removed_cost = sum(world.obstacle(d.id).weight for d in removals)

    def room() -> float | None:
        bound = bound_now(cost_bound)
        return None if bound is None else bound - removed_cost

    placed, failed = runs.attempt(order, room)
    if failed and len(order) > 1 and not _cut(failed):
        # Another order: the obstacles that failed go first, before others take their room.
        failed_ids = [oid for oid, _ in failed]
        retry_order = failed_ids + [oid for oid in order if oid not in failed_ids]
        placed, failed = _better(placed, failed, *runs.attempt(retry_order, room))
    if hints and any(oid in hints for oid in order):
        placed, failed = _better(placed, failed, *runs.attempt(order, room, hints))
    runs.tick()
    return DisplacementResult(
        displacements=(*removals, *placed),
        unresolved=tuple(fixed_hit + failed),
        elapsed_s=time.perf_counter() - started,
        per_obstacle_ms=tuple(runs.wall_ms.get(oid, 0.0) for oid in order),
        timed_ids=tuple(order),
        overlapped=overlapped,
        setup_s=setup_s,
        per_obstacle_cpu_ms=tuple(runs.cpu_ms.get(oid, 0.0) for oid in order),
        cut_by_bound=_cut(failed),
    )


Attempt = tuple[list[Displacement], list[tuple[str, str]]]
"""What one placement sequence gives: the placed, and (id, reason) of the failed."""


def _better(
    placed: list[Displacement],
    failed: list[tuple[str, str]],
    other_placed: list[Displacement],
    other_failed: list[tuple[str, str]],
) -> Attempt:
    """The better of two attempts: fewer failures, then less displacement (the first on
    a tie)."""
    total = sum(d.distance for d in placed)
    other = sum(d.distance for d in other_placed)
    if (len(other_failed), other) < (len(failed), total):
        return other_placed, other_failed
    return placed, failed


def _cut(failed: list[tuple[str, str]]) -> bool:
    """Whether the attempt stopped at its cost bound."""
    return any(why == BOUND_REASON for _, why in failed)


TOUCH_BATCH = 32
"""Exact intersections computed between two looks at the cancel token (256-vertex
obstacles against swept pieces: a few ms a batch on an idle machine)."""


def _first_touch_steps(
    world: World,
    pieces: list[BaseGeometry],
    steps: np.ndarray,
    tree: shapely.STRtree,
    cancel: Cancel | None = None,
) -> dict[str, int]:
    """Obstacle id -> first dense step whose swept piece overlaps it (by > OVERLAP_AREA)."""
    first_touch: dict[str, int] = {}
    polys = [footprint_at(o.shape, o.pose) for o in world.obstacles]
    if not polys:
        return first_touch
    which, hit = tree.query(polys, predicate="intersects")  # (2, hits)
    poly_arr, piece_arr = np.asarray(polys, dtype=object), np.asarray(pieces)
    areas = np.zeros(len(which))
    for a in range(0, len(which), TOUCH_BATCH):
        if cancel is not None and cancel.cancelled:
            raise CancelledError("displacement stage cancelled")
        b = slice(a, a + TOUCH_BATCH)
        areas[b] = shapely.area(shapely.intersection(poly_arr[which[b]], piece_arr[hit[b]]))
    for k, j, area in zip(which, hit, areas, strict=True):
        oid = world.obstacles[int(k)].id
        if area > OVERLAP_AREA:
            step = int(steps[j])
            first_touch[oid] = min(first_touch.get(oid, step), step)
    return first_touch


HINT_NUDGE = 0.25
"""How far from its hint a circle may be nudged to clear the real path, in robot
extents (the grid and the driven path differ by a fraction of a grid step)."""


def _hinted(scene: Scene, obstacle: Obstacle, hint: Pose | None) -> Pose | None:
    """The hint if it is clear, else (a circle) the clear place nearest it within
    :data:`HINT_NUDGE` robot extents; None when neither."""
    if hint is None:
        return None
    if _clear_at(scene, obstacle, hint):
        return hint
    if isinstance(obstacle.shape, Circle):
        reach = HINT_NUDGE * scene.world.robot.shape.extent
        return nudge_circle(scene, obstacle, hint, reach)
    return None


def _clear_at(scene: Scene, obstacle: Obstacle, pose: Pose) -> bool:
    """Whether ``pose`` passes the placements' exact check (path, obstacles in the way,
    bounds) and the obstacle's own limits (a hint comes from elsewhere: check them)."""
    move = displacement_of(obstacle, pose)
    if obstacle.move_problems(move.distance, move.rotation):
        return False
    bad_pieces, bad_ids, outside = violations(scene, obstacle, pose)
    return not (bad_pieces or bad_ids or outside)


def _place(scene: Scene, obstacle: Obstacle) -> tuple[Pose | None, str]:
    if isinstance(obstacle.shape, Circle):
        return place_circle(scene, obstacle)
    return place_polygon(scene, obstacle)


@dataclass
class _Sequencer:
    """Places obstacles one after another in a given order; times add up over attempts."""

    world: World
    poses: np.ndarray
    pieces: list[BaseGeometry]
    steps: np.ndarray
    tree: shapely.STRtree
    total: int
    cancel: Cancel | None
    progress: Callable[[int, int], None] | None
    gone: frozenset[str] = frozenset()  # removed obstacles: in nobody's way
    wall_ms: dict[str, float] = field(default_factory=dict)
    cpu_ms: dict[str, float] = field(default_factory=dict)
    done: int = 0
    piece_convex: dict[int, Convex] = field(default_factory=dict)  # shared by every attempt
    shared: dict[str, Any] = field(default_factory=dict)  # Scene's lazy union / coarse pieces

    def tick(self) -> None:
        if self.cancel is not None and self.cancel.cancelled:
            raise CancelledError("displacement stage cancelled")
        if self.progress is not None:
            self.progress(min(self.done, self.total), self.total)

    def new_scene(self, sequence: list[str]) -> Scene:
        return Scene(
            world=self.world,
            pieces=self.pieces,
            piece_tree=self.tree,
            piece_convex=self.piece_convex,
            poses=self.poses,
            current={o.id: o.pose for o in self.world.obstacles},
            pending=set(sequence),
            bounds_box=shapely.box(*self.world.bounds),
            steps=self.steps,
            shared=self.shared,
            cancel=self.cancel,
            gone=self.gone,
        )

    def build_shared(self, obstacles: list[Obstacle]) -> None:
        """The swept union (for circles) and the coarse pieces (for polygons), once."""
        scene = self.new_scene([])
        if any(isinstance(o.shape, Circle) for o in obstacles):
            scene.sweep_union()
            self.tick()
        if any(not isinstance(o.shape, Circle) for o in obstacles):
            scene.coarse()
            self.tick()

    def attempt(
        self,
        sequence: list[str],
        room: Callable[[], float | None] | None = None,
        hints: Mapping[str, Pose] | None = None,
    ) -> Attempt:
        """Place each obstacle in ``sequence`` order; (placed, (id, reason) of the failed).

        ``room``: gives the displacement allowed now; once the summed displacement
        passes it, the rest are not tried (each gets :data:`BOUND_REASON`).
        ``hints``: an obstacle goes to its hinted pose when that pose passes the exact
        check in the scene as it is then (else it is placed as usual)."""
        scene = self.new_scene(sequence)
        placed: list[Displacement] = []
        failed: list[tuple[str, str]] = []
        for k, oid in enumerate(sequence):
            allowed = room() if room is not None else None
            if allowed is not None and sum(d.distance for d in placed) > allowed:
                failed.extend((rest, BOUND_REASON) for rest in sequence[k:])
                break
            self.tick()
            t0, c0 = time.perf_counter(), time.process_time()
            obstacle = self.world.obstacle(oid)
            scene.pending.discard(oid)
            hint = _hinted(scene, obstacle, hints.get(oid)) if hints else None
            pose: Pose | None = hint
            reason = ""
            if pose is None:
                pose, reason = _place(scene, obstacle)
            self.wall_ms[oid] = self.wall_ms.get(oid, 0.0) + 1e3 * (time.perf_counter() - t0)
            self.cpu_ms[oid] = self.cpu_ms.get(oid, 0.0) + 1e3 * (time.process_time() - c0)
            if pose is None:
                failed.append((oid, reason))
            else:
                scene.move(oid, pose)
                placed.append(displacement_of(obstacle, pose))
            self.done += 1
        return placed, failed
