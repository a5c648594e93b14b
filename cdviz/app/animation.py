"""Playback of a plan: drive the overlapping path, slide the displaced obstacles, drive again.

The timeline has three phases: (1) the robot drives the overlap stage's path
while the obstacles it overlaps light up; (2) the displaced obstacles slide in
cyan from their old poses (left as faint ghosts) to their new ones, and removed
ones (``motion="remove"``) fade out where they stand; (3) the robot drives the
now-clear path. A thread advances the time at about 30 frames
per second while playing; :meth:`Animator.seek` renders any instant.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from cdviz.app.meshes import yaw_wxyz
from cdviz.app.planview import PlanView
from cdviz.app.scene import REMOVED_OPACITY, SceneView

FPS = 30.0
"""Frames per second of the playback thread."""
SLIDE_S = 3.0
"""Duration of the displacement phase at speed 1 [s] (long enough not to be missed)."""
PHASES: tuple[str, ...] = (
    "1 of 3: drive through the overlaps",
    "2 of 3: the obstacles slide aside (removed ones fade out)",
    "3 of 3: drive the clear path",
)
"""The label of each playback phase."""
MIN_DRIVE_S = 1.0
"""Shortest duration of a drive phase at speed 1 [s]."""


def _lerp_pose(a: tuple, b: tuple, f: float) -> tuple[float, float, float]:
    dtheta = (b[2] - a[2] + np.pi) % (2 * np.pi) - np.pi
    return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * dtheta)


class Animator:
    """Plays a :class:`PlanView` in a :class:`SceneView`."""

    def __init__(
        self,
        view: SceneView,
        on_time: Callable[[float], None] | None = None,
        on_phase: Callable[[int], None] | None = None,
    ) -> None:
        self.view = view
        self.on_time = on_time
        """Called with the timeline fraction (0..1) after each rendered frame."""
        self.on_phase = on_phase
        """Called with the phase index (0, 1, 2; see :data:`PHASES`) when it changes."""
        self.speed = 1.0
        self._lock = threading.RLock()
        self._plan: PlanView | None = None
        self._t = 0.0
        self._playing = False
        self._phase = -1
        self.frames = 0
        """Frames rendered for the current plan."""
        self.first_frame_at: float | None = None
        """``time.perf_counter()`` when the current plan's first frame was sent."""
        self.frame_ms: deque[float] = deque(maxlen=2000)
        """Wall time of each rendered frame (scene messages queued and flushed) [ms]."""
        self.plan_token = 0
        """Increments with each plan loaded (lets a waiter tell plans apart)."""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="cdviz-animator", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ control

    @property
    def plan(self) -> PlanView | None:
        return self._plan

    @property
    def playing(self) -> bool:
        return self._playing

    @property
    def duration(self) -> float:
        """Length of the timeline at speed 1 [s] (0 with no plan)."""
        plan = self._plan
        if plan is None:
            return 0.0
        return 2 * self._drive_s(plan) + SLIDE_S

    @staticmethod
    def _drive_s(plan: PlanView) -> float:
        return max(MIN_DRIVE_S, plan.steps * plan.dt)

    @classmethod
    def phase_starts(cls, plan: PlanView) -> tuple[float, float, float]:
        """Where each phase starts on the timeline (fractions 0..1)."""
        drive = cls._drive_s(plan)
        total = 2 * drive + SLIDE_S
        return (0.0, drive / total, (drive + SLIDE_S) / total)

    def load(
        self, plan: PlanView, *, play: bool = True, draw: Callable[[], None] | None = None
    ) -> None:
        """Show a plan from its start; renders the first frame before returning.

        ``draw`` (the scene's :meth:`SceneView.show_plan`) runs first, under the same
        lock as the frames: the playback thread must not move nodes of the old plan
        while they are being removed.
        """
        with self._lock:
            if draw is not None:
                draw()
            self._plan = plan
            self._t = 0.0
            self._phase = -1
            self.frames = 0
            self.first_frame_at = None
            self.plan_token += 1
            self._render()
            self._playing = play

    def clear(self) -> None:
        with self._lock:
            self._plan = None
            self._playing = False
            self._phase = -1

    def play(self) -> None:
        with self._lock:
            if self._plan is None:
                return
            if self._t >= self.duration:
                self._t = 0.0
            self._playing = True

    def pause(self) -> None:
        self._playing = False

    def seek(self, fraction: float) -> None:
        """Pause and show the instant ``fraction`` (0..1) of the timeline."""
        with self._lock:
            self._playing = False
            self._t = min(max(fraction, 0.0), 1.0) * self.duration
            if self._plan is not None:
                self._render()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)

    # ------------------------------------------------------------------ frames

    def _run(self) -> None:
        period = 1.0 / FPS
        last = next_tick = time.perf_counter()
        while True:
            # Fixed ticks (not a fixed sleep) so the frame cost does not lower the rate.
            next_tick = max(next_tick + period, time.perf_counter())
            if self._stop.wait(max(0.0, next_tick - time.perf_counter())):
                return
            now = time.perf_counter()
            elapsed, last = now - last, now
            with self._lock:
                if not self._playing or self._plan is None:
                    continue
                self._t = min(self._t + elapsed * self.speed, self.duration)
                if self._t >= self.duration:
                    self._playing = False
                self._render()

    def _render(self) -> None:
        start = time.perf_counter()
        plan = self._plan
        assert plan is not None
        view = self.view
        drive = self._drive_s(plan)
        t = self._t
        if t < drive:
            phase, f = 0, t / drive
        elif t < drive + SLIDE_S:
            phase, f = 1, (t - drive) / SLIDE_S
        else:
            phase, f = 2, min(1.0, (t - drive - SLIDE_S) / drive)
        ids = [m.id for m in plan.moves]
        with view.server.atomic():
            if phase != self._phase:
                self._phase = phase
                if self.on_phase is not None:
                    self.on_phase(phase)
                after = phase >= 1
                view.set_originals_visible(ids, not after)
                for oid in ids:
                    for group in (view.ghosts, view.displaced, view.lines, view.faded):
                        if oid in group:
                            group[oid].visible = after
            robot = view.plan_robot
            if phase >= 1:  # removed obstacles fade out while the others slide
                full, gone = REMOVED_OPACITY
                opacity = round(full + (gone - full) * _ease(f) if phase == 1 else gone, 3)
                for faded in view.faded.values():
                    if faded.opacity != opacity:
                        faded.opacity = opacity
            if phase == 1:
                view.set_lit(set())
                for m in plan.moves:
                    node = view.displaced.get(m.id)
                    if node is not None:
                        pose = _lerp_pose(m.from_pose, m.to_pose, _ease(f))
                        node.position = (pose[0], pose[1], 0.0)
                        node.wxyz = yaw_wxyz(pose[2])
                pose = tuple(plan.states[0])
            else:
                s = f * plan.steps
                pose = tuple(plan.pose_at(s))
                if phase == 0:
                    view.set_lit(plan.overlapped[round(s)])
                else:
                    view.set_lit(set())
                    for m in plan.moves:
                        node = view.displaced.get(m.id)
                        if node is not None:
                            node.position = (m.to_pose[0], m.to_pose[1], 0.0)
                            node.wxyz = yaw_wxyz(m.to_pose[2])
            if robot is not None:
                robot.position = (float(pose[0]), float(pose[1]), 0.001)
                robot.wxyz = yaw_wxyz(float(pose[2]))
        view.server.flush()
        self.frames += 1
        now = time.perf_counter()
        self.frame_ms.append(1000.0 * (now - start))
        if self.first_frame_at is None:
            self.first_frame_at = now
        if self.on_time is not None:
            duration = self.duration
            self.on_time(t / duration if duration > 0 else 0.0)


def _ease(f: float) -> float:
    return f * f * (3 - 2 * f)


__all__ = ["PHASES", "SLIDE_S", "Animator"]
