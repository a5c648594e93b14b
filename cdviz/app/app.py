"""The editor app: wires state, scene, editing, panels, the solve worker and playback.

``EditorApp(server, world)`` builds everything on a running viser server (tests
start one on port 0); :func:`cdviz.app.serving.serve` is what ``cdviz serve`` calls.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from cdviz.app.animation import PHASES, Animator
from cdviz.app.client_patch import install as install_client_patch
from cdviz.app.compare import ComparisonView, KeptPlan, PlanStore, comparison_markdown
from cdviz.app.edit_panel import EditPanel
from cdviz.app.editing import Editor
from cdviz.app.framing import TILT_3D, TILT_TOP, camera_pose
from cdviz.app.guard import (
    allowed_origins,
    guard_gui_updates,
    guard_uploads,
    restrict_origins,
)
from cdviz.app.held_drag import HeldDrag
from cdviz.app.meshes import scene_glb
from cdviz.app.panels import (
    FilesPanel,
    PlaybackPanel,
    ResultsPanel,
    SolvePanel,
    ViewPanel,
    plan_label,
)
from cdviz.app.planview import (
    PlanView,
    improvement_notice,
    plan_view,
    results_markdown,
    worth_a_notice,
)
from cdviz.app.problems import read_world
from cdviz.app.scene import SceneView
from cdviz.app.solver_worker import SolveFn, SolveJob, SolveOutcome, SolverWorker
from cdviz.app.state import EditorState, Snapshot
from cdviz.errors import WorldError
from cdviz.world import World, dumps_world

if TYPE_CHECKING:
    from cdviz.overlap import SolverCache

MAX_UPLOAD_BYTES = 2_000_000
"""Largest world upload accepted [bytes]."""

STAGE_SPANS: dict[str, tuple[float, float]] = {
    "overlap": (0.0, 80.0),
    "displacement": (80.0, 95.0),
    "verify": (95.0, 100.0),
}
"""Where each solver stage's progress lands on the bar [%]."""


class EditorApp:
    """The cdviz editor on a viser server.

    Args:
        server: a running viser server; the scene and GUI are shared by all its clients.
        world: the world to start with.
        solve_fn: the solver, ``solve_fn(world, settings, *, progress, cancel) -> Plan``
            (it may also take ``strategy``, ``time_budget`` and ``interim``; see
            :class:`cdviz.app.solver_worker.SolverWorker`); when None,
            :func:`cdviz.app.solver_worker.default_solve` with the editor's solver cache
            (:func:`cdviz.planner.solve` with the Strategy dropdown's strategy).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        world: World,
        *,
        solve_fn: SolveFn | None = None,
        allow_origins: Iterable[str] = (),
        warm_solver: bool = False,
        solver_cache: SolverCache | None = None,
    ) -> None:
        # Guards first: no client message may reach a widget before its check is in place.
        restrict_origins(
            server, allowed_origins(server.get_host(), server.get_port(), allow_origins)
        )
        guard_gui_updates(server, self._refused_value)
        guard_uploads(server, MAX_UPLOAD_BYTES, self._refused_value)
        install_client_patch(server)
        self.server = server
        self.state = EditorState(world)
        self._plan_lock = threading.RLock()
        self.plan: Any | None = None
        """The last plan shown (a :class:`cdviz.plan.Plan`), None when stale or absent."""
        self.plan_view: PlanView | None = None
        self.plan_revision: int | None = None
        """The revision the shown plan was solved for."""
        self.shown_label: str | None = None
        """The kept-plan label of the shown plan (see :func:`cdviz.app.panels.plan_label`)."""
        self.last_outcome: SolveOutcome | None = None
        """The last solve outcome that belonged to the current revision."""
        self.last_error: str = ""
        """The last import / edit error shown to a user."""
        self.solver_ready = threading.Event()
        """Set once the start-up warm-up has built (or loaded) the overlap-stage solvers."""
        self.warm_error: str | None = None
        """Why the warm-up failed, None when it succeeded (or has not run)."""
        self._solver_cache = solver_cache
        self._canvas_px: dict[int, tuple[int, int]] = {}
        """Largest canvas size [px] each client reported (see _frame_client)."""

        server.gui.configure_theme(control_width="medium", dark_mode=False)
        self.view = SceneView(server, on_click=self._clicked, on_robot_click=self._robot_clicked)
        self.solve_panel = SolvePanel(server, world.planner, self._set_settings, self.request_solve)
        self.files = FilesPanel(
            server, self._export_world, self._export_plan, self._export_glb, self.import_bytes
        )
        self.results = ResultsPanel(server, self._compare)
        self.kept = PlanStore()
        """The last plan of each objective and strategy, for comparison."""
        self.comparison = ComparisonView(server)
        self.playback = PlaybackPanel(server, self._play, self._pause, self._set_speed, self._seek)
        self.edit_panel = EditPanel(
            server,
            on_select=self._select,
            on_set=self._set_selected,
            on_add=self._add,
            on_delete=self._delete,
            on_undo=self.undo,
            on_vertex=self._vertex,
            on_robot=self._edit_robot,
        )
        self.view_panel = ViewPanel(server, self._reframe)
        self.editor = Editor(server, self.state, self.view, self.notify, self._refresh_edit_panel)
        self.animator = Animator(
            self.view,
            on_time=self.playback.show_time,
            on_phase=lambda k: self.playback.show_phase(PHASES[k]),
        )
        self.editor.on_drag_start = self.animator.pause
        self.held = HeldDrag(self, self._plan_lock)
        """With Solve on edit, the solve of the pose a drag holds (see its module)."""
        self.editor.on_live_edit = self.held.moved
        self.editor.on_refused = self.held.drop
        self.worker = SolverWorker(
            self._solved, self._progress, solve_fn or self._solve, on_interim=self._interim
        )
        self.improvements: list[str] = []
        """The "improved: ..." notices of the current solve, in order."""
        self.state.on_change(self._changed)
        self.view.sync(world, None)
        self._refresh_edit_panel()
        self._frame_camera(world)
        self._bounds = world.bounds
        if warm_solver:
            self.warm_solver(world)

        @server.on_client_connect
        def _(client: viser.ClientHandle) -> None:
            # A new client applies the initial camera after connecting; frame it for its
            # own canvas size a moment later.
            timer = threading.Timer(0.8, self._frame_client, (client, self.state.world))
            timer.daemon = True
            timer.start()

    # ------------------------------------------------------------------ lifecycle

    def close(self) -> None:
        self.worker.close()
        self.animator.close()

    def warm_solver(self, world: World) -> threading.Thread:
        """Build or load the overlap-stage solvers for ``world`` and start the planner's
        search process, in a background thread.

        The first Solve in the browser then does not pay the build (seconds with gcc).
        :attr:`solver_ready` is set when it is done (also when it failed: the solve
        then builds what it needs and reports any error itself).
        """

        def warm() -> None:
            try:
                from cdviz.planner import warm_up
                from cdviz.world import OBJECTIVES

                warm_up()  # the planner's search process: about a second of imports
                self.solver_cache.prepare(world, objectives=OBJECTIVES)
            except Exception as error:  # never fatal: the solve reports real errors
                self.warm_error = f"{type(error).__name__}: {error}"
                print(f"cdviz: solver warm-up failed ({error}); the first solve builds it")
            finally:
                self.solver_ready.set()

        thread = threading.Thread(target=warm, name="cdviz-warm-solver", daemon=True)
        thread.start()
        return thread

    def _solve(self, world: World, settings: Any, **kwargs: Any) -> Any:
        """:func:`cdviz.app.solver_worker.default_solve` with the editor's (warmed) cache."""
        from cdviz.app.solver_worker import default_solve

        return default_solve(world, settings, cache=self.solver_cache, **kwargs)

    @property
    def solver_cache(self) -> SolverCache:
        """The overlap-stage solver cache the editor warms and solves with
        (``cdviz.overlap.DEFAULT_CACHE`` unless another was given).

        Imported on first use: CasADi is heavy, and the editor starts without it.
        """
        if self._solver_cache is None:
            from cdviz.overlap import DEFAULT_CACHE

            self._solver_cache = DEFAULT_CACHE
        return self._solver_cache

    def _reframe(self) -> None:
        self._frame_camera(self.state.world)

    def _refused_value(self, client_id: int, label: str, reason: str) -> None:
        client = self.server.get_clients().get(client_id)
        self.notify(client, "Value refused", f"{label}: {reason}")

    PANEL_PX = 340
    """Width of viser's GUI panel at control_width="medium" [px], kept clear of the world."""

    def _frame_camera(self, world: World) -> None:
        """Aim every camera (and the initial one) so the world fits left of the GUI panel."""
        camera = self.server.initial_camera
        look_at, position = self._camera_pose(world, 800, 600, camera.fov)
        camera.look_at, camera.position, camera.up = look_at, position, (0.0, 0.0, 1.0)
        for client in self.server.get_clients().values():
            self._frame_client(client, world)

    def _frame_client(self, client: viser.ClientHandle, world: World) -> None:
        if client.client_id not in self.server.get_clients():
            return
        cam = client.camera
        # viser lowers its render resolution when frames are slow and reports that size,
        # while the GUI panel keeps its CSS width: frame for the largest size seen.
        seen = self._canvas_px.get(client.client_id, (0, 0))
        reported = (cam.image_width or 800, cam.image_height or 600)
        if reported[0] * reported[1] > seen[0] * seen[1]:
            self._canvas_px[client.client_id] = seen = reported
        look_at, position = self._camera_pose(world, seen[0], seen[1], cam.fov)
        cam.position = position  # moves look_at along with it, so set look_at after
        cam.look_at = look_at

    def _camera_pose(
        self, world: World, width_px: int, height_px: int, fov: float
    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        tilt = TILT_TOP if self.view_panel.top_down.value else TILT_3D
        return camera_pose(world.bounds, width_px, height_px, fov, self.PANEL_PX, tilt)

    # ------------------------------------------------------------------ notifications

    def notify(
        self, client: viser.ClientHandle | None, title: str, body: str, *, error: bool = True
    ) -> None:
        """Show a notification to one client (all when None); red for errors, else blue."""
        if error:
            self.last_error = body
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for c in clients:
            c.add_notification(
                title, body, color="red" if error else "blue", auto_close_seconds=10.0
            )

    # ------------------------------------------------------------------ state changes

    def clear_plan(self, reason: str = "") -> None:
        """Stop playback and remove the shown plan (the world stays as edited)."""
        with self._plan_lock:
            if self.plan_view is None:
                return
            self.animator.clear()
            self.view.clear_plan()
            self.playback.show_phases(None)
            self.plan = self.plan_view = self.plan_revision = None
            self.files.export_plan.disabled = True
            self.results.show(reason or "No plan shown.")

    def _changed(self, snap: Snapshot, label: str, origin: int | None) -> None:
        # Listeners of concurrent edits may run out of order: always draw the latest world.
        latest = self.state.snapshot()
        adopted = self.held.adopt(latest)  # the held drag's solve, for the world committed
        if not adopted:
            self.clear_plan(f"World changed ({label}); the last plan no longer applies.")
        self.editor.refresh(latest.world)
        self.solve_panel.show_settings(latest.settings)
        self._refresh_edit_panel()
        if not adopted:
            self.playback.show_time(0.0)
            self.solve_panel.show_progress(
                0.0, f"Revision {latest.revision}: world changed ({label}). Press **Solve**."
            )
        if latest.world.bounds != self._bounds:  # an import, or an undo past one
            self._bounds = latest.world.bounds
            self._frame_camera(latest.world)
        self._refresh_comparison()  # the compared plan may have gone stale
        if origin is not None:
            for client_id, client in self.server.get_clients().items():
                if client_id != origin:
                    client.add_notification(
                        "World changed in another tab",
                        f"{label} (revision {latest.revision})",
                        color="blue",
                        auto_close_seconds=6.0,
                    )
        if adopted:
            return  # it runs on (or has ended) for exactly this world
        if self.solve_panel.solve_on_edit.value:
            self.request_solve()  # cancels the stale solve in flight
        elif self.worker.busy:
            self.worker.cancel()  # whatever it was solving is stale now
            self.solve_panel.progress.animated = False
            self.solve_panel.show_progress(
                0.0, f"Solve cancelled: the world changed ({label}). Press **Solve** again."
            )

    def _refresh_edit_panel(self) -> None:
        world = self.state.world
        selected = self.editor.selected if hasattr(self, "editor") else None
        obstacle = None
        if selected is not None:
            try:
                obstacle = world.obstacle(selected)
            except KeyError:
                obstacle = None
        robot = None
        if hasattr(self, "editor") and self.editor.robot_selected is not None:
            robot = world.robot.shape
        self.edit_panel.show([o.id for o in world.obstacles], obstacle, self.state.can_undo, robot)

    def _clicked(self, oid: str) -> None:
        self.editor.select(oid)

    def _robot_clicked(self, which: str) -> None:
        self.editor.select_robot(which)

    def _select(self, oid: str | None) -> None:
        self.editor.select(oid)

    # The editor is built after the panels (it needs the scene): delegate late.
    def _set_selected(
        self,
        edit: Callable[[str], Callable[[World], World]],
        label: str,
        client: viser.ClientHandle | None,
    ) -> None:
        self.editor.change_selected(edit, label, client)

    def _add(self, kind: str, client: viser.ClientHandle | None) -> None:
        near = None
        if client is not None:  # the centre of that user's view
            look_at = client.camera.look_at
            near = (float(look_at[0]), float(look_at[1]))
        self.editor.add(kind, client, near)

    def _delete(self, client: viser.ClientHandle | None) -> None:
        self.editor.delete(client)

    def _edit_robot(
        self, edit: Callable[[World], World], label: str, client: viser.ClientHandle | None
    ) -> None:
        self.editor.commit(edit, label, client)

    def _vertex(self, action: str, client: viser.ClientHandle | None) -> None:
        if action == "Delete vertex":
            self.editor.vertices.delete_vertex(client)

    def _set_settings(self, changes: dict[str, Any], origin: int | None = None) -> None:
        outcome = self.state.set_settings(origin, **changes)
        if not outcome.accepted:
            self.notify(None, "Setting refused", outcome.message)
            self.solve_panel.show_settings(self.state.world.planner)

    def undo(self, client: viser.ClientHandle | None = None) -> None:
        self.state.undo(client.client_id if client is not None else None)

    # ------------------------------------------------------------------ solving

    def request_solve(self) -> SolveJob:
        """Queue a solve of the world as it is now (cancels a stale one)."""
        snap = self.state.snapshot()
        panel = self.solve_panel
        job = SolveJob(
            snap.world,
            snap.settings,
            snap.revision,
            strategy=panel.strategy_key,
            time_budget=panel.time_budget_s,
        )
        with self._plan_lock:
            self.improvements = []
        # Pause the old plan's playback: its frames cost browser CPU the solver can use.
        self.animator.pause()
        self.solve_panel.show_progress(0.0, f"Solving revision {snap.revision} ...")
        self.solve_panel.progress.animated = True
        self.worker.submit(job)
        return job

    def _current(self, job: SolveJob) -> bool:
        """Whether ``job``'s plans are shown: it solves the world as it is, or it is the
        solve of the pose a drag holds (a speculative one shows while held, and after the
        drag's end committed exactly the world it solves)."""
        revision = self.state.revision
        if job.speculative and job.revision == revision + 1:
            return self.held.holds(job)
        if job.revision != revision:
            return False
        world = self.state.world
        return not job.speculative or job.world is world or job.world == world

    def _progress(self, job: SolveJob, stage: str, fraction: float) -> None:
        if not self._current(job):
            return
        low, high = STAGE_SPANS.get(stage, (0.0, 100.0))
        self.solve_panel.show_progress(low + (high - low) * min(max(fraction, 0.0), 1.0))

    def _solved(self, outcome: SolveOutcome) -> None:
        with self._plan_lock:
            job = outcome.job
            if not self._current(job):
                return  # a newer edit exists; its own solve (if any) will report
            if outcome.cancelled:
                return  # cancelled by a newer Solve (which reports) or by an edit
            self.solve_panel.progress.animated = False
            if outcome.plan is None:
                if self.plan is None:  # the first trajectory drawn: nothing came of it
                    self.clear_plan()
                self.solve_panel.show_progress(0.0, "Solve failed.")
                self.results.show(
                    f"**Solver failure** (the edited world is kept):\n\n`{outcome.error}`"
                )
                self.last_outcome = outcome
                return
            if self._is_shown(outcome.plan):
                view = self.plan_view  # the last improvement, drawn already: play it
                self.animator.play()
            else:
                view = plan_view(job.world, outcome.plan)
                self.playback.show_phases(Animator.phase_starts(view))
                self._draw_plan(job.world, view)
            assert view is not None
            # last_outcome is published with the plan, never before it: readers that see
            # a successful outcome can rely on plan_view being the plan it produced.
            self.plan, self.plan_view, self.plan_revision = outcome.plan, view, job.revision
            self.last_outcome = outcome
            self.files.export_plan.disabled = False
            verdict = "verified" if view.verified else "UNVERIFIED"
            improved = f" {'; '.join(self.improvements)}." if len(self.improvements) > 1 else ""
            self.solve_panel.show_progress(
                100.0,
                f"Solved revision {job.revision} in {outcome.elapsed_s:.2f} s ({verdict})."
                + improved,
            )
            self.results.show(
                results_markdown(view, {"wall time (solve + editor)": outcome.elapsed_s})
            )
            label = plan_label(job.settings.objective, job.strategy)
            self.kept.keep(KeptPlan(label, view, job.world, outcome.elapsed_s))
            self.shown_label = label
            self._refresh_comparison()

    def _draw_plan(self, world: World, view: PlanView, *, play: bool = True) -> None:
        """Draw a plan and play it from the start (``play``), or show one still frame.

        Plans drawn while the search goes on are stills: in a browser with software
        WebGL each playback frame costs about a full core (Chromium measured at 1.0 core
        playing, 0.2 idle), taken from the solver on the same machine. A verified one
        shows its end (obstacles at their new poses); playback starts when the solve ends.
        """
        self.animator.load(view, play=play, draw=lambda: self.view.show_plan(world, view))
        if not play and view.verified:
            self.animator.seek(1.0)

    def _is_shown(self, plan: Any) -> bool:
        """Whether ``plan`` is the verified plan already on screen: the planner returns its
        last improvement again, with more extras (the candidates tried), and plans made in
        its search process arrive as copies; path and displacements decide."""
        shown = self.plan
        if shown is None or self.plan_view is None or not self.plan_view.verified:
            return False
        return shown is plan or (
            bool(plan.verified)
            and tuple(shown.displacement.displacements) == tuple(plan.displacement.displacements)
            and np.array_equal(np.asarray(shown.states), np.asarray(plan.states))
        )

    def _interim(self, job: SolveJob, plan: Any, kind: str) -> None:
        """Show a plan that exists before the solve returns (any thread; see the worker).

        ``motion``: the run's first trajectory (stage 1's, nothing displaced), drawn the
        moment it exists and marked unverified while the search goes on (it is not kept,
        compared or exported). ``improved``: a verified plan better than the last; it
        replaces the shown one with a notice "improved: 0.96 m -> 0.10 m" (MCD: total
        displacement; MCR: weighted count).
        """
        with self._plan_lock:
            if not self._current(job):
                return  # an edit made it stale; the cancelled solve reports nothing
            view = plan_view(job.world, plan)
            if kind == "motion":
                self.plan, self.plan_view, self.plan_revision = None, view, job.revision
                self.files.export_plan.disabled = True
                self.playback.show_phases(Animator.phase_starts(view))
                self._draw_plan(job.world, view, play=False)
                self.solve_panel.show_progress(
                    STAGE_SPANS["displacement"][0],
                    f"Revision {job.revision}: first trajectory shown (unverified, stage 1); "
                    "looking for a verified plan ...",
                )
                self.results.show(
                    "**Unverified, stage 1**: the overlap-stage trajectory; the displacement "
                    "stage and the exact check are running."
                )
                return
            if not view.verified:
                return  # the planner hands out verified plans only; never show others as such
            before = self.plan_view if self.plan_revision == job.revision else None
            if before is not None and not before.verified:
                before = None  # the first trajectory: this is the first plan, not a better one
            notice = improvement_notice(
                job.settings.objective,
                before.metrics if before is not None else None,
                view.metrics,
            )
            self.improvements.append(notice)
            self.plan, self.plan_view, self.plan_revision = plan, view, job.revision
            self.files.export_plan.disabled = False
            self.playback.show_phases(Animator.phase_starts(view))
            self._draw_plan(job.world, view, play=False)
            self.solve_panel.show_progress(
                self.solve_panel.progress.value,
                f"Revision {job.revision}: {notice}; still searching ...",
            )
            self.results.show(
                results_markdown(view, {"found after": time.perf_counter() - job.submitted_at})
            )
            if before is not None and worth_a_notice(
                job.settings.objective, before.metrics, view.metrics
            ):
                self.notify(None, "Better plan", notice, error=False)

    # ------------------------------------------------------------------ comparing

    def _compare(self, label: str | None) -> None:
        """Draw the kept plan ``label`` beside the shown one (None: stop comparing)."""
        kept = self.kept.get(label) if label is not None else None
        if kept is None:
            self.comparison.clear()
        else:
            self.comparison.show(kept)
        self._refresh_comparison()

    def _refresh_comparison(self) -> None:
        chosen = self.comparison.shown
        self.results.show_kept(self.kept.labels(), chosen)
        other = self.kept.get(chosen) if chosen is not None else None
        if other is None:
            self.results.show_comparison("")
            return
        with self._plan_lock:
            shown_label = self.shown_label if self.plan_view is not None else None
        shown = self.kept.get(shown_label) if shown_label not in (None, chosen) else None
        stale = self.kept.is_stale(other.label, self.state.world)
        self.results.show_comparison(comparison_markdown(shown, other, stale))

    # ------------------------------------------------------------------ playback

    def _play(self) -> None:
        self.animator.play()

    def _pause(self) -> None:
        self.animator.pause()

    def _set_speed(self, speed: float) -> None:
        self.animator.speed = speed

    def _seek(self, fraction: float) -> None:
        self.animator.seek(fraction)

    # ------------------------------------------------------------------ files

    def world_json(self) -> str:
        return dumps_world(self.state.world)

    def _export_world(self, client: viser.ClientHandle) -> None:
        world = self.state.world
        client.send_file_download(
            f"{world.name}.json", self.world_json().encode(), save_immediately=True
        )

    def _export_plan(self, client: viser.ClientHandle) -> None:
        with self._plan_lock:
            plan = self.plan
        if plan is None:
            self.notify(client, "No plan", "Solve first; edits make the last plan stale.")
            return
        text = json.dumps(plan.to_dict(), indent=2) + "\n"
        client.send_file_download(
            f"{self.state.world.name}-plan.json", text.encode(), save_immediately=True
        )

    def _export_glb(self, client: viser.ClientHandle) -> None:
        with self._plan_lock:
            moves = self.plan_view.moves if self.plan_view is not None else ()
        world = self.state.world
        client.send_file_download(
            f"{world.name}.glb", scene_glb(world, moves), save_immediately=True
        )

    def import_bytes(self, client: viser.ClientHandle | None, name: str, content: bytes) -> bool:
        """Replace the world with an uploaded one; on any problem, say so and keep the world."""
        if len(content) > MAX_UPLOAD_BYTES:
            problems: World | list[str] = [
                str(
                    WorldError(
                        name,
                        "",
                        f"{len(content)} bytes",
                        f"uploads are capped at {MAX_UPLOAD_BYTES} bytes",
                    )
                )
            ]
        else:
            problems = read_world(content, name or "upload")
        if isinstance(problems, list):
            self.notify(client, "Import refused", "\n\n".join(problems))
            return False
        world = problems
        origin = client.client_id if client is not None else None
        outcome = self.state.replace(world, f"import {name}", origin)
        if not outcome.accepted:
            self.notify(client, "Import refused", outcome.message)
            return False
        self.editor.select(None)
        self.notify(client, "Imported", f"{name}: world {world.name!r}", error=False)
        return True


__all__ = ["MAX_UPLOAD_BYTES", "EditorApp"]
