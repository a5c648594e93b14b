"""Solving a drag before it ends: with Solve on edit, the pose a gizmo drag holds.

A drag held still for :data:`PRESOLVE_QUIET_S` starts a solve of the world its pose
would commit (a *speculative* :class:`cdviz.app.solver_worker.SolveJob`, numbered with
the revision that commit will make). What it finds is shown while the drag is held:
the scene already shows that very world, since the mesh follows the gizmo. The drag's
end adopts the solve when it commits exactly that world, instead of starting from
nothing; moving on, or an end that is refused, cancels it and takes its plan off the
screen. In headless Chromium with software WebGL the drag's end reached the server
up to 0.7 s after mouse-up (median 0.4-0.56 s, benchmarks/app.py) while its last live
update had arrived well before it.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Protocol

from cdviz.app.panels import SolvePanel
from cdviz.app.solver_worker import SolveJob, SolverWorker
from cdviz.app.state import EditorState, Snapshot
from cdviz.world import World

PRESOLVE_QUIET_S = 0.12
"""How long a drag must be held still before its pose is solved [s]."""


class Host(Protocol):
    """What of the editor app a held drag reads and drives."""

    state: EditorState
    worker: SolverWorker
    solve_panel: SolvePanel
    plan_revision: int | None
    improvements: list[str]

    def clear_plan(self, reason: str = "") -> None: ...


class HeldDrag:
    """The speculative solve of the pose a drag holds (at most one)."""

    def __init__(self, host: Host, lock: threading.RLock) -> None:
        self.host = host
        self._lock = lock  # the app's plan lock: what is shown changes under it
        self._timer: threading.Timer | None = None
        self.job: SolveJob | None = None
        """The held pose's solve, None when no drag is held (or it has none yet)."""

    def holds(self, job: SolveJob) -> bool:
        """Whether ``job`` is the solve of the pose a drag holds right now."""
        return self.job is job

    def moved(self, edit: Callable[[World], World]) -> None:
        """A gizmo moved (not yet released): the held pose's plan goes, and with Solve on
        edit the world ``edit`` would commit is solved once the drag has been still for
        :data:`PRESOLVE_QUIET_S`."""
        self.drop()
        if not self.host.solve_panel.solve_on_edit.value:
            return
        with self._lock:
            timer = threading.Timer(PRESOLVE_QUIET_S, self._presolve, (edit,))
            timer.daemon = True
            self._timer = timer
        timer.start()

    def drop(self) -> None:
        """Forget the held pose's solve (the drag moved on, or its end was refused): stop
        its timer, cancel it, take its plan off the screen."""
        host = self.host
        with self._lock:
            self._stop_timer()
            held, self.job = self.job, None
            if held is not None and host.plan_revision == held.revision:
                host.clear_plan("The drag moved on; its plan no longer applies.")
            if held is not None and host.worker.current_job is held:
                host.worker.cancel()

    def adopt(self, snap: Snapshot) -> bool:
        """Whether the held pose's solve stands in for a new solve of the world just
        committed: it solves exactly that world with the chosen strategy (its plans on
        screen stay). Either way no drag is held any more."""
        host, panel = self.host, self.host.solve_panel
        with self._lock:
            self._stop_timer()
            job, self.job = self.job, None
            if job is None:
                return False
            fits = (
                panel.solve_on_edit.value
                and job.revision == snap.revision
                and (job.world is snap.world or job.world == snap.world)
                and (job.strategy, job.time_budget) == (panel.strategy_key, panel.time_budget_s)
                and (host.worker.current_job is job or host.plan_revision == job.revision)
            )
            if not fits:
                if host.worker.current_job is job:
                    host.worker.cancel()
                return False
            if host.plan_revision != job.revision:  # nothing of it on screen yet
                panel.show_progress(
                    panel.progress.value,
                    f"Solving revision {snap.revision} (started while the drag was held) ...",
                )
            return True

    def _stop_timer(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def _presolve(self, edit: Callable[[World], World]) -> None:
        host, panel = self.host, self.host.solve_panel
        snap = host.state.snapshot()
        world = host.state.preview(edit)
        if world is None or world == snap.world:
            return  # the pose would be refused, or changes nothing: no solve to start
        job = SolveJob(
            world,
            world.planner,
            snap.revision + 1,  # the revision the drag's end will make
            strategy=panel.strategy_key,
            time_budget=panel.time_budget_s,
            speculative=True,
        )
        with self._lock:
            if host.state.revision != snap.revision:
                return  # the drag ended meanwhile: its commit solves
            self.job = job
            host.improvements = []
            host.clear_plan("Solving the pose the drag holds ...")
            panel.show_progress(0.0, "Solving the pose the drag holds ...")
            panel.progress.animated = True
            host.worker.submit(job)


__all__ = ["PRESOLVE_QUIET_S", "HeldDrag", "Host"]
