"""The editor app without a browser: state, edits, imports, exports, the solve worker.

Each test starts a real viser server on port 0 (no client connects) or drives
the pure parts directly.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import socket
import threading
import time

import pytest
import trimesh
import viser

from cdviz.app import MAX_UPLOAD_BYTES, EditorApp, EditorState, serve
from cdviz.app.editing import move_obstacle, move_robot, new_obstacle, set_movable, set_weight
from cdviz.app.meshes import scene_glb, wxyz_yaw, yaw_wxyz
from cdviz.app.planview import overlaps_per_state
from cdviz.app.solver_worker import SolveJob, SolverWorker
from cdviz.errors import CdvizError
from cdviz.world import dumps_world, loads_world, world_to_dict

SAMPLE = """{
  "format": "cdviz.world", "version": 1, "name": "tutorial",
  "bounds": [0, -3, 10, 3],
  "robot": {"shape": {"type": "box", "size": [0.6, 0.4]}, "model": "omni",
            "start": [1, 0, 0], "goal": [9, 0, 0]},
  "obstacles": [
    {"id": "c1", "shape": {"type": "circle", "radius": 0.7}, "pose": [4, 0.2, 0]},
    {"id": "b1", "shape": {"type": "box", "size": [0.8, 1.6]}, "pose": [6, -1.2, 0.3]},
    {"id": "p1", "shape": {"type": "polygon", "vertices": [[-0.5, -0.5], [0.6, -0.4], [0.1, 0.7]]},
     "pose": [6.2, 1.0, 0]},
    {"id": "wall", "shape": {"type": "box", "size": [0.4, 2.0]}, "pose": [4, 2.0, 0],
     "movable": false}
  ]
}"""


@pytest.fixture
def tutorial():
    """A fixed small world (the shipped worlds' layouts may change)."""
    return loads_world(SAMPLE, "sample.json")


@pytest.fixture
def server():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield server
    server.stop()


def straight_plan(world, **fields):
    """An unverified one-step plan from the start straight to the goal (what a solve
    shows before anything is checked); ``fields`` override the Plan's."""
    from cdviz.result import Plan

    return Plan(
        world=world.name,
        objective="mcd",
        settings={},
        dt=0.1,
        states=(world.robot.start, world.robot.goal),
        controls=((0.0, 0.0, 0.0),),
        verified=False,
        **fields,
    )


FAST_BUDGET_S = 1.0
"""Time budget of the default strategy in these tests [s]: keeps them fast."""


def make_app(server, world, solve_fn=None) -> EditorApp:
    app = EditorApp(server, world, solve_fn=solve_fn)
    app.solve_panel.time_budget.value = FAST_BUDGET_S
    return app


# ---------------------------------------------------------------------- state


def test_refused_edit_leaves_world_and_revision(tutorial):
    """Putting the start inside the fixed wall is refused with the WorldError text."""
    state = EditorState(tutorial)
    outcome = state.apply(move_robot("start", (4.0, 2.0, 0.0)), "move start")
    assert not outcome.accepted
    assert "fixed obstacle 'wall'" in outcome.message
    assert state.world == tutorial
    assert state.revision == 0
    assert not state.can_undo


def test_accepted_edit_bumps_revision_and_undo_restores(tutorial):
    state = EditorState(tutorial)
    assert state.apply(move_obstacle("c1", (5.0, 0.5, 0.3))).accepted
    assert state.world.obstacle("c1").pose == (5.0, 0.5, 0.3)
    assert state.revision == 1
    assert state.undo().accepted
    assert state.world == tutorial
    assert state.revision == 2  # undo is a change too: stale plans must not show


def test_settings_change_is_a_revision_but_not_an_undo_step(tutorial):
    state = EditorState(tutorial)
    state.apply(move_obstacle("c1", (5.0, 0.5, 0.0)))
    state.set_settings(objective="mcr", M_i=1.5)
    assert state.revision == 2
    state.undo()
    assert state.world.planner.objective == "mcr"  # undo keeps the current settings
    assert state.world.obstacle("c1").pose == tutorial.obstacle("c1").pose


def test_concurrent_edits_are_serialized(tutorial):
    """Threads doing read-modify-write edits lose none of them."""
    state = EditorState(tutorial)
    threads, per_thread = 6, 40

    def nudge():
        for _ in range(per_thread):
            state.apply(
                lambda w: w.replace_obstacle(
                    dataclasses.replace(
                        w.obstacle("c1"),
                        pose=(w.obstacle("c1").pose[0] + 0.001, *w.obstacle("c1").pose[1:]),
                    )
                )
            )

    workers = [threading.Thread(target=nudge) for _ in range(threads)]
    for t in workers:
        t.start()
    for t in workers:
        t.join()
    assert state.revision == threads * per_thread
    x = state.world.obstacle("c1").pose[0]
    assert x == pytest.approx(tutorial.obstacle("c1").pose[0] + 0.001 * threads * per_thread)


def test_new_obstacles_get_fresh_ids(tutorial):
    ids = {o.id for o in tutorial.obstacles}
    for kind in ("circle", "box", "polygon"):
        o = new_obstacle(tutorial, kind)
        assert o.id not in ids and o.id.startswith(kind)
    with pytest.raises(ValueError, match="unknown obstacle kind"):
        new_obstacle(tutorial, "torus")


def test_yaw_quaternion_round_trip():
    for theta in (-3.0, -1.0, 0.0, 0.4, 2.9):
        assert wxyz_yaw(yaw_wxyz(theta)) == pytest.approx(theta)


# ---------------------------------------------------------------------- app


def test_gizmo_drag_end_moves_the_obstacle(server, tutorial):
    app = make_app(server, tutorial)
    try:
        app.editor.select("b1")
        assert app.editor.obstacle_gizmo is not None
        outcome = app.editor.obstacle_gizmo_handler("b1")((6.5, -1.0, 0.7))
        assert outcome.accepted
        assert app.state.world.obstacle("b1").pose == (6.5, -1.0, 0.7)
        assert tuple(app.editor.obstacle_gizmo.position[:2]) == pytest.approx((6.5, -1.0))
    finally:
        app.close()


def test_refused_drag_keeps_world_and_reports(server, tutorial):
    """Making the wall fixed where the start sits cannot happen; dragging start into it neither."""
    app = make_app(server, tutorial)
    try:
        outcome = app.editor.commit(move_robot("start", (4.0, 2.0, 0.0)), "move start", None)
        assert not outcome.accepted
        assert app.state.world == tutorial
        assert "wall" in app.last_error
        # The start gizmo went back to the world's start.
        assert tuple(app.editor.start_gizmo.position[:2]) == pytest.approx(tutorial.robot.start[:2])
    finally:
        app.close()


def test_select_add_delete_and_edit_panel(server, tutorial):
    app = make_app(server, tutorial)
    try:
        app.editor.add("box", None)
        new_id = app.editor.selected
        assert new_id is not None and new_id in {o.id for o in app.state.world.obstacles}
        assert app.edit_panel.selected.value == new_id
        assert new_id in app.edit_panel.selected.options
        app.editor.change_selected(lambda oid: set_movable(oid, False), "set movable", None)
        assert not app.state.world.obstacle(new_id).movable
        app.editor.change_selected(lambda oid: set_weight(oid, 3.0), "set weight", None)
        assert app.state.world.obstacle(new_id).weight == 3.0
        app.editor.delete(None)
        assert new_id not in {o.id for o in app.state.world.obstacles}
        assert app.editor.selected is None and app.editor.obstacle_gizmo is None
    finally:
        app.close()


def test_world_export_is_valid_v1(server, tutorial):
    app = make_app(server, tutorial)
    try:
        app.state.apply(move_obstacle("p1", (7.0, 1.5, 0.2)))
        exported = loads_world(app.world_json(), "export.json")
        assert exported == app.state.world
    finally:
        app.close()


def test_malformed_import_changes_nothing(server, tutorial):
    app = make_app(server, tutorial)
    try:
        data = world_to_dict(tutorial)
        data["obstacles"][0]["shape"]["radius"] = -1
        assert not app.import_bytes(None, "bad.json", json.dumps(data).encode())
        assert "c1.shape.radius" in app.last_error  # named by id, not list position
        assert not app.import_bytes(None, "junk.json", b"{not json")
        assert "expected valid JSON" in app.last_error
        assert not app.import_bytes(None, "huge.json", b" " * (MAX_UPLOAD_BYTES + 1))
        assert "capped" in app.last_error
        assert app.state.world == tutorial and app.state.revision == 0
    finally:
        app.close()


def test_import_replaces_world(server, tutorial):
    app = make_app(server, tutorial)
    try:
        other = dataclasses.replace(tutorial, name="other", obstacles=tutorial.obstacles[:2])
        assert app.import_bytes(None, "other.json", dumps_world(other).encode())
        assert app.state.world.name == "other"
        assert sorted(app.view.obstacle_ids()) == sorted(o.id for o in other.obstacles)
        app.undo()
        assert app.state.world.name == "tutorial"
    finally:
        app.close()


def test_glb_export_holds_every_obstacle(tutorial):
    scene = trimesh.load(io.BytesIO(scene_glb(tutorial)), file_type="glb")
    # ground + obstacles + robot at start + goal footprint
    assert len(scene.geometry) == len(tutorial.obstacles) + 3


def test_overlaps_per_state_sees_the_obstacle_under_the_robot(tutorial):
    c1 = tutorial.obstacle("c1").pose
    hits = overlaps_per_state(tutorial, [tutorial.robot.start, (c1[0], c1[1], 0.0)])
    assert hits[0] == frozenset()
    assert hits[1] == frozenset({"c1"})


def test_serve_reports_a_taken_port():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(CdvizError, match=f"port {port}"):
            serve("tutorial", port=port)


# ---------------------------------------------------------------------- worker


def test_newer_job_cancels_the_running_one(tutorial):
    """The worker cancels a running solve when a newer job arrives, and runs the newest only."""
    started = threading.Event()
    outcomes = []

    def slow_solve(world, settings, *, progress, cancel):
        started.set()
        deadline = time.monotonic() + 10
        while not cancel.cancelled and time.monotonic() < deadline:
            time.sleep(0.01)
        return ("cancelled" if cancel.cancelled else "finished", settings.M_i)

    worker = SolverWorker(outcomes.append, solve_fn=slow_solve)
    started_revisions = []
    worker.on_start = lambda job: started_revisions.append(job.revision)
    try:
        worker.submit(SolveJob(tutorial, tutorial.planner, 1))
        assert started.wait(5)
        for revision in (2, 3, 4):
            worker.submit(
                SolveJob(tutorial, dataclasses.replace(tutorial.planner, M_i=revision), revision)
            )
        time.sleep(0.2)
        worker.cancel()  # lets the last one end too
        assert worker.wait_idle(10)
    finally:
        worker.close()
    first = outcomes[0]
    assert first.job.revision == 1 and first.cancelled and first.plan[0] == "cancelled"
    # Jobs 2 and 3 were replaced while pending; the solver never saw them.
    assert started_revisions == [1, 4]


def test_solver_exception_becomes_a_failure_outcome(tutorial):
    outcomes = []

    def broken(world, settings, *, progress, cancel):
        raise RuntimeError("no trajectory found")

    worker = SolverWorker(outcomes.append, solve_fn=broken)
    try:
        worker.submit(SolveJob(tutorial, tutorial.planner, 0))
        assert worker.wait_idle(10)
    finally:
        worker.close()
    assert outcomes[0].plan is None and "no trajectory found" in outcomes[0].error


def test_stale_result_is_not_shown(server, tutorial):
    """A result for revision r is dropped when the world changed during the solve."""
    release = threading.Event()

    def gated_solve(world, settings, *, progress, cancel):
        release.wait(10)
        raise RuntimeError("would be shown if the revision were current")

    app = make_app(server, tutorial, solve_fn=gated_solve)
    try:
        app.request_solve()
        app.state.apply(move_obstacle("c1", (4.2, 0.2, 0.0)))
        release.set()
        assert app.worker.wait_idle(10)
        assert app.last_outcome is None  # dropped: it belonged to revision 0
        assert "would be shown" not in app.results.text.content
    finally:
        app.close()


def test_solver_failure_is_shown_and_world_kept(server, tutorial):
    def broken(world, settings, *, progress, cancel):
        raise RuntimeError("overlap stage stalled")

    app = make_app(server, tutorial, solve_fn=broken)
    try:
        app.request_solve()
        assert app.worker.wait_idle(10)
        assert "Solver failure" in app.results.text.content
        assert "overlap stage stalled" in app.results.text.content
        assert app.state.world == tutorial
    finally:
        app.close()


# ---------------------------------------------------------------------- the real solver


def test_solve_shows_a_verified_plan_and_exports_it(server, tutorial):
    """The real two-stage solver on a small world: results, playback, plan JSON."""
    from cdviz.plan import Plan

    app = make_app(server, tutorial)
    try:
        app.request_solve()
        assert app.worker.wait_idle(180)
        assert app.last_outcome is not None and app.last_outcome.error == ""
        view = app.plan_view
        assert view is not None and app.plan_revision == app.state.revision
        assert ("Verified plan" if view.verified else "Unverified plan") in app.results.text.content
        assert "reached goal" in app.results.text.content
        assert not app.files.export_plan.disabled
        # The plan JSON the export sends reads back as the same plan. Compared as JSON
        # text: the planner lists a failed candidate's figures as NaN, and NaN != NaN.
        text = json.dumps(app.plan.to_dict(), sort_keys=True)
        assert json.dumps(Plan.from_dict(json.loads(text)).to_dict(), sort_keys=True) == text
        # Playback: the middle of the slide phase shows ghosts and cyan copies.
        if view.moves:
            drive = max(1.0, view.steps * view.dt)
            app.animator.seek((drive + 0.75) / app.animator.duration)
            moved = view.moves[0].id
            assert app.view.ghosts[moved].visible and app.view.displaced[moved].visible
            app.animator.seek(1.0)
            end = app.view.displaced[moved].position
            assert tuple(end[:2]) == pytest.approx(view.moves[0].to_pose[:2])
        # An edit makes the plan stale: it is cleared, not kept on screen.
        app.state.apply(move_obstacle(tutorial.movable[0].id, (2.5, -2.0, 0.0)))
        assert app.plan_view is None and app.files.export_plan.disabled
    finally:
        app.close()


def test_solve_on_edit_shows_the_plan_of_the_latest_world(server, tutorial):
    app = make_app(server, tutorial)
    try:
        started = []
        app.worker.on_start = lambda job: started.append(job.revision)
        app.solve_panel.solve_on_edit.value = True
        oid = tutorial.movable[0].id
        x, y, _ = tutorial.obstacle(oid).pose
        for k in range(3):  # a burst of edits: only the last one's plan may show
            app.state.apply(move_obstacle(oid, (x, y + 0.05 * (k + 1), 0.0)))
        assert app.worker.wait_idle(180)
        assert app.plan_revision == app.state.revision == 3
        # Every solve the worker started was for a revision that existed; the last is current.
        assert started[-1] == 3 and set(started) <= {1, 2, 3}
    finally:
        app.close()


def test_a_failed_solve_takes_its_first_trajectory_off_the_screen(server, tutorial):
    """A solve that drew its first trajectory and then failed leaves no plan on screen:
    the unverified path goes, and the results say why the solve failed."""
    motion = straight_plan(tutorial)
    drawn = threading.Event()

    def failing(world, settings, *, progress, cancel, interim):
        interim(motion, "motion")
        drawn.set()
        raise RuntimeError("no verified plan among 1 candidates")

    app = make_app(server, tutorial, solve_fn=failing)
    try:
        app.request_solve()
        assert app.worker.wait_idle(10) and drawn.is_set()
        assert app.plan_view is None and app.view.plan_robot is None
        assert "no verified plan among 1 candidates" in app.results.text.content
    finally:
        app.close()


def test_a_held_drag_is_solved_before_its_end_and_the_end_adopts_that_solve(server, tutorial):
    """With Solve on edit, a gizmo drag held still starts a solve of the world its pose
    would commit, before the drag ends; the drag's end (the same pose) adopts that solve:
    no second solve starts and the plan shown is the committed world's. A drag that moves
    on instead cancels the held pose's solve and nothing of it stays on screen."""
    app = make_app(server, tutorial)
    started: list = []
    app.worker.on_start = started.append
    try:
        app.solve_panel.solve_on_edit.value = True
        oid = tutorial.movable[0].id
        x, y, _ = tutorial.obstacle(oid).pose
        held = move_obstacle(oid, (x, y + 0.1, 0.0))
        app.held.moved(held)  # what each live update of the gizmo does
        deadline = time.monotonic() + 10
        while not started and time.monotonic() < deadline:
            time.sleep(0.01)
        assert started and started[0].speculative, "the held pose was not solved"
        assert started[0].world == held(tutorial) and app.state.revision == 0
        assert app.editor.commit(held, f"move {oid}", None).accepted  # the drag's end
        assert app.worker.wait_idle(180)
        assert len(started) == 1, started  # adopted, not restarted
        assert app.plan is not None and app.plan_revision == app.state.revision == 1
        assert app.last_outcome is not None and app.last_outcome.job is started[0]
        # Held, then moved on: the held pose's solve is cancelled, its plan not shown.
        app.held.moved(move_obstacle(oid, (x, y + 0.3, 0.0)))
        deadline = time.monotonic() + 10
        while len(started) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(started) == 2 and started[1].speculative
        app.held.moved(move_obstacle(oid, (x, y + 0.5, 0.0)))  # moves on, at once
        app.solve_panel.solve_on_edit.value = False  # no further presolve
        app.held.drop()
        assert app.worker.wait_idle(30)
        assert app.plan_revision != 2 and app.state.revision == 1
    finally:
        app.close()


def test_an_improvement_by_path_length_alone_says_so():
    """Two plans with the same displacement (to the cent) and a shorter path: the notice
    names the path, not "improved: 9.93 m -> 9.93 m"; a hair's difference in both says
    "improved slightly"; neither gets a "Better plan" pop-up."""
    from cdviz.app.planview import improvement_notice, worth_a_notice
    from cdviz.result import PlanMetrics

    before = PlanMetrics(total_displacement=9.931, path_length=33.5)
    after = PlanMetrics(total_displacement=9.929, path_length=33.3)
    assert improvement_notice("mcd", before, after) == ("improved: 9.93 m, path 33.50 m -> 33.30 m")
    shorter = PlanMetrics(total_displacement=0.1, path_length=40.0)
    assert improvement_notice("mcd", before, shorter) == "improved: 9.93 m -> 0.10 m"
    hair = PlanMetrics(total_displacement=9.929, path_length=33.499)
    assert improvement_notice("mcd", before, hair) == "improved slightly: 9.93 m, path 33.50 m"
    # Only a change in what the objective counts earns a pop-up.
    assert worth_a_notice("mcd", before, shorter)
    assert not worth_a_notice("mcd", before, after) and not worth_a_notice("mcd", before, hair)


def test_unverified_plan_is_labelled_with_its_problems(tutorial):
    from cdviz.app.planview import plan_view, results_markdown

    plan = straight_plan(tutorial, problems=("robot overlaps c1 at step 3",))
    text = results_markdown(plan_view(tutorial, plan))
    assert "Unverified plan" in text and "robot overlaps c1 at step 3" in text
    assert "| reached goal | no |" in text


def test_serve_prints_its_url_and_serves_the_page():
    """`serve` (what `cdviz serve` runs) binds, prints the URL and answers HTTP."""
    import subprocess
    import sys
    import urllib.request

    code = "from cdviz.app import serve; serve('tutorial', port=0)"
    process = subprocess.Popen(
        [sys.executable, "-u", "-c", code], stdout=subprocess.PIPE, text=True
    )
    try:
        url = ""
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and process.stdout is not None:
            line = process.stdout.readline()
            if "http://127.0.0.1:" in line:
                url = line.split()[3]
                break
        assert url.startswith("http://127.0.0.1:"), "serve printed no URL"
        with urllib.request.urlopen(url, timeout=20) as response:
            assert response.status == 200
            assert b"<html" in response.read(2000).lower()
    finally:
        process.terminate()
        process.wait(10)


def test_live_updates_after_a_drag_ended_are_dropped(server, tutorial):
    """Thread-pool callbacks can run out of order; an update after "end" must not move a mesh."""
    app = make_app(server, tutorial)
    try:
        track = app.editor._track
        assert not track("/gizmos/start", "update")  # no drag started
        assert track("/gizmos/start", "start")
        assert track("/gizmos/start", "update")
        assert track("/gizmos/start", "end")
        assert not track("/gizmos/start", "update")  # late: dropped
    finally:
        app.close()


def test_edits_that_would_not_load_from_a_file_are_refused(tutorial):
    """A zero weight or a duplicate id passes check_world but not the v1 format: refused."""
    from cdviz.app.editing import add_obstacle, set_weight

    state = EditorState(tutorial)
    outcome = state.apply(set_weight("c1", 0.0), "set weight")
    assert not outcome.accepted and "weight" in outcome.message
    outcome = state.apply(add_obstacle(tutorial.obstacle("b1")), "add duplicate")
    assert not outcome.accepted and "unique" in outcome.message
    assert state.world == tutorial and state.revision == 0


def test_a_second_solve_replaces_the_first_without_a_failure(server, tutorial):
    """Pressing Solve twice: the first solve is cancelled quietly, the second one shows."""
    app = make_app(server, tutorial)
    try:
        app.request_solve()
        time.sleep(0.05)
        app.request_solve()
        assert app.worker.wait_idle(180)
        assert app.plan_view is not None
        assert "Solver failure" not in app.results.text.content
    finally:
        app.close()


def test_one_strategy_dropdown_runs_each_of_the_planners_strategies(server, tutorial):
    """The Strategy dropdown offers exactly cdviz.planner.STRATEGIES (no Steering dropdown);
    Time budget is live for best only; "mcr-route" makes the next solve the single run
    steered by the exact MCR route (seed 'mcr-exact'), "paper" the paper's plain MPC (seed
    'off'), and each kept plan is labelled with the strategy as the CLI spells it."""
    from cdviz.planner import STRATEGIES

    app = make_app(server, tutorial)
    panel = app.solve_panel
    try:
        assert tuple(panel.strategy.options) == STRATEGIES
        assert panel.strategy.value == "best" and not panel.time_budget.disabled
        assert not hasattr(panel, "steering")
        panel.strategy.value = "mcr-route"
        assert panel.time_budget.disabled
        job = app.request_solve()
        assert job.strategy == "mcr-route"
        assert app.worker.wait_idle(180)
        assert app.plan is not None, app.last_outcome
        assert app.plan.metrics.extras["seed"] == "mcr-exact"
        assert app.shown_label == "MCD, mcr-route"
        panel.strategy.value = "paper"
        assert app.request_solve().strategy == "paper"
        assert app.worker.wait_idle(180)
        assert app.plan is not None and app.plan.metrics.extras["seed"] == "off"
        assert app.shown_label == "MCD, paper"
        assert app.kept.labels() == ["MCD, mcr-route", "MCD, paper"]
        panel.strategy.value = "best"
        assert not panel.time_budget.disabled
    finally:
        app.close()


def test_added_obstacles_land_in_free_space_near_the_view_centre(server, tutorial):
    """Circle, Box and Polygon added in a row do not stack, overlap nothing, sit near the
    requested centre, and each is selected."""
    from cdviz.geometry import footprint

    app = make_app(server, tutorial)
    try:
        near = (7.5, -1.0)
        for kind in ("circle", "box", "polygon"):
            outcome = app.editor.add(kind, None, near)
            assert outcome.accepted
            assert app.editor.selected == app.state.world.obstacles[-1].id
        world = app.state.world
        added = world.obstacles[-3:]
        others = [footprint(o.shape, o.pose) for o in world.obstacles if o not in added]
        robot = [footprint(world.robot.shape, p) for p in (world.robot.start, world.robot.goal)]
        for k, o in enumerate(added):
            area = footprint(o.shape, o.pose)
            assert not any(area.intersects(g) for g in others + robot), o.id
            assert not any(area.intersects(footprint(p.shape, p.pose)) for p in added[k + 1 :]), (
                o.id
            )
            assert math.dist(o.pose[:2], near) < 2.5, o.pose
    finally:
        app.close()


def test_undo_past_an_import_reframes_the_camera(server, tutorial):
    """The initial camera frames the small imported world, and the original one after undo."""
    app = make_app(server, tutorial)
    try:
        first = tuple(server.initial_camera.position)
        small = dataclasses.replace(
            tutorial,
            name="small",
            bounds=(0.0, -1.5, 4.0, 1.5),
            robot=dataclasses.replace(tutorial.robot, start=(0.5, 0, 0), goal=(3.5, 0, 0)),
            obstacles=(),
        )
        assert app.import_bytes(None, "small.json", dumps_world(small).encode())
        framed_small = tuple(server.initial_camera.position)
        assert framed_small != pytest.approx(first)
        app.undo()
        assert app.state.world.name == "tutorial"
        assert tuple(server.initial_camera.position) == pytest.approx(first)
    finally:
        app.close()


def test_panel_text_is_not_stale_after_import_undo_or_delete(server, tutorial):
    """After a plan, an edit leaves no "Solved revision" status, a timeline at 0, and no
    obstacle fields showing while nothing is selected."""
    app = make_app(server, tutorial)
    try:
        app.request_solve()
        assert app.worker.wait_idle(180) and app.plan is not None
        assert "Solved revision" in app.solve_panel.status.content
        app.playback.show_time(1.0)
        app.editor.select("c1")
        assert app.edit_panel.weight.visible
        app.editor.delete(None)
        assert "Solved revision" not in app.solve_panel.status.content
        assert "delete c1" in app.solve_panel.status.content
        assert app.playback.timeline.value == 0.0
        assert not app.edit_panel.weight.visible and not app.edit_panel.movable.visible
        app.undo()
        assert "undo delete c1" in app.solve_panel.status.content
    finally:
        app.close()


def test_port_check_ignores_time_wait_sockets():
    """A port whose last server closed connections actively (TIME_WAIT) is free to reuse."""
    from cdviz.app.serving import _check_port_free

    listener = socket.socket()
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    port = listener.getsockname()[1]
    client = socket.create_connection(("127.0.0.1", port))
    accepted, _ = listener.accept()
    accepted.close()  # the server side closes first: its port enters TIME_WAIT
    time.sleep(0.1)
    client.close()
    listener.close()
    _check_port_free("127.0.0.1", port)  # raised "port ... is taken" for about a minute


def test_refusals_name_obstacles_by_id(tutorial):
    """A refused weight names "c1.weight", not "obstacles[0].weight"."""
    state = EditorState(tutorial)
    outcome = state.apply(set_weight("c1", 0.0), "set weight")
    assert not outcome.accepted
    assert "c1.weight" in outcome.message and "obstacles[" not in outcome.message


def test_a_refused_upload_names_several_problems(server, tutorial):
    """Three broken obstacles in one upload: the one refusal names each of them by id."""
    app = make_app(server, tutorial)
    try:
        data = world_to_dict(tutorial)
        data["obstacles"][0]["shape"]["radius"] = -1
        data["obstacles"][1]["pose"] = [1.0]
        data["obstacles"][2]["weight"] = 0
        assert not app.import_bytes(None, "bad.json", json.dumps(data).encode())
        for field in ("c1.shape.radius", "b1.pose", "p1.weight"):
            assert field in app.last_error, app.last_error
        assert app.state.world == tutorial
    finally:
        app.close()


def test_solver_warm_up_runs_at_start(server, tutorial):
    """warm_solver=True (what serve uses) fills the editor's solver cache for every objective
    (fatrop and the IPOPT solver that retries its failed steps) in the background, and the
    editor's solves read that cache (no build at the first)."""
    import dataclasses as dc

    from cdviz.overlap import DEFAULT_CACHE, SolverCache, structure_for
    from cdviz.world import OBJECTIVES

    cache = SolverCache()
    app = EditorApp(server, tutorial, warm_solver=True, solver_cache=cache)
    try:
        assert app.solver_ready.wait(300)
        assert app.warm_error is None
        assert cache.builds == 2 * len(OBJECTIVES)
        for objective in OBJECTIVES:
            settings = dc.replace(tutorial.planner, objective=objective)
            _solver, built = cache.get(structure_for(tutorial, settings))
            assert not built, f"{objective} was not warmed"
        app.request_solve()  # the editor's solves use the cache it warmed: no new build
        assert app.worker.wait_idle(180) and app.plan is not None
        assert cache.builds == 2 * len(OBJECTIVES)
    finally:
        app.close()
    # Without one given, the editor warms the cache plan.solve reads.
    other = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        default = make_app(other, tutorial)
        assert default.solver_cache is DEFAULT_CACHE
        default.close()
    finally:
        other.stop()


def test_a_run_of_settings_changes_makes_one_revision():
    """Four slider steps 50 ms apart reach the state as one merged change, once."""
    from cdviz.app.panels import Debouncer

    calls = []
    debounce = Debouncer(0.2, lambda changes, origin: calls.append((changes, origin)))
    for k in range(4):
        debounce.add({"M_i": 0.5 + 0.05 * k}, 7)
        time.sleep(0.05)
    assert calls == []
    time.sleep(0.4)
    assert calls == [({"M_i": pytest.approx(0.65)}, 7)]
    debounce.add({"horizon": 30}, None)
    debounce.flush_now()  # Solve applies what is pending first
    assert calls[-1] == ({"horizon": 30}, None)


def test_a_change_from_one_tab_is_announced_in_the_others(server, tutorial):
    """Listeners hear who changed what; the app tells the other tabs (not the author)."""
    state = EditorState(tutorial)
    heard = []
    state.on_change(lambda snap, label, origin: heard.append((label, origin)))
    state.apply(move_obstacle("c1", (5.0, 0.5, 0.0)), "move c1", origin=3)
    state.undo(origin=4)
    assert heard == [("move c1", 3), ("undo move c1", 4)]


def test_shape_fields_edit_the_selected_obstacle(server, tutorial):
    """Circle radius and box size fields show for their shapes; a zero size is refused."""
    from cdviz.app.editing import set_shape
    from cdviz.world import Box, Circle

    app = make_app(server, tutorial)
    try:
        app.editor.select("c1")
        assert app.edit_panel.radius.visible and not app.edit_panel.size.visible
        app.editor.change_selected(lambda oid: set_shape(oid, Circle(radius=0.4)), "r", None)
        assert app.state.world.obstacle("c1").shape == Circle(radius=0.4)
        assert app.edit_panel.radius.value == pytest.approx(0.4)
        app.editor.select("b1")
        assert app.edit_panel.size.visible and not app.edit_panel.radius.visible
        revision = app.state.revision
        outcome = app.editor.change_selected(
            lambda oid: set_shape(oid, Box(size=(0.0, 1.0))), "set size", None
        )
        assert outcome is not None and not outcome.accepted
        assert "b1.shape" in outcome.message, outcome.message
        assert app.state.revision == revision
    finally:
        app.close()


def test_only_the_selected_thing_has_a_gizmo(server, tutorial):
    """At start no gizmo covers the start or goal; selecting one shows only its gizmo."""
    app = make_app(server, tutorial)
    try:
        editor = app.editor
        assert not editor.start_gizmo.visible and not editor.goal_gizmo.visible
        editor.select_robot("start")
        assert editor.start_gizmo.visible and not editor.goal_gizmo.visible
        assert editor.obstacle_gizmo is None
        editor.select("c1")
        assert editor.obstacle_gizmo is not None
        assert not editor.start_gizmo.visible and editor.robot_selected is None
        editor.select_robot("goal")
        assert editor.goal_gizmo.visible and editor.obstacle_gizmo is None
        assert editor.selected is None
    finally:
        app.close()


def test_mcd_and_mcr_plans_can_be_compared_on_one_scene(server, tutorial):
    """A settings change keeps the last MCD plan; after an MCR solve both are kept, MCD is
    drawn beside MCR with a two-column table, and an edit marks the compared plan stale."""
    app = make_app(server, tutorial)
    try:
        app.request_solve()
        assert app.worker.wait_idle(180) and app.plan is not None
        app.state.set_settings(objective="mcr")
        assert app.plan is None  # the shown plan is for other settings
        app.request_solve()
        assert app.worker.wait_idle(180) and app.plan is not None
        assert app.kept.labels() == ["MCD", "MCR"]
        assert "MCD" in app.results.compare.options
        app._compare("MCD")
        assert app.comparison.shown == "MCD"
        assert app.comparison._nodes, "nothing drawn for the compared plan"
        table = app.results.comparison.content
        assert "| | MCR | MCD |" in table and "stale" not in table
        mcd = app.kept.get("MCD")
        # The default planner finds a free route in this world: the kept plan is verified.
        assert mcd is not None and mcd.view.verified
        app.state.apply(move_obstacle("c1", (5.0, 0.5, 0.0)), "move c1")
        assert "stale" in app.results.comparison.content
        app._compare(None)
        assert app.comparison.shown is None and app.results.comparison.content == ""
    finally:
        app.close()


def test_polygon_vertices_can_be_moved_added_on_a_chosen_edge_and_deleted(server, tutorial):
    """Selecting polygon p1 puts a handle on each vertex and a marker on each edge's
    midpoint; a vertex drag moves that vertex; the marker of edge 0 (not the longest edge,
    which is edge 2) splits edge 0 at its midpoint and the new vertex is the one "Delete
    vertex" removes; a self-intersecting drag and a 2-vertex polygon are refused with the
    world's message and the handles stay on the world's vertices."""
    from cdviz.app.vertices import edge_midpoint, obstacle_target, to_world

    app = make_app(server, tutorial)
    try:
        vertices = app.editor.vertices
        app.editor.select("p1")
        p1 = app.state.world.obstacle("p1")
        assert vertices.oid == "p1" and len(vertices.handles) == len(p1.shape.vertices) == 3
        assert len(vertices.markers) == 3
        for k, marker in enumerate(vertices.markers):
            expected = to_world(p1.pose, *edge_midpoint(p1.shape, k))
            assert tuple(marker.position[:2]) == pytest.approx(expected)
        assert app.edit_panel.vertex.visible and app.edit_panel.vertex_hint.visible
        x, y = to_world(p1.pose, 0.8, -0.5)
        assert vertices.drag_end("p1", 1, (x, y), None).accepted
        moved = app.state.world.obstacle("p1").shape.vertices
        assert moved[1] == pytest.approx((0.8, -0.5))
        # Edge 0 runs from vertex 0 to vertex 1; the longest edge is another one.
        lengths = [math.dist(moved[k], moved[(k + 1) % 3]) for k in range(3)]
        assert max(range(3), key=lengths.__getitem__) != 0
        assert vertices.split_edge(obstacle_target("p1"), 0, None).accepted
        split = app.state.world.obstacle("p1").shape.vertices
        assert len(split) == 4 and len(vertices.handles) == 4 and len(vertices.markers) == 4
        assert split[1] == pytest.approx(((moved[0][0] + 0.8) / 2, (moved[0][1] - 0.5) / 2))
        assert (split[0], split[2], split[3]) == (moved[0], moved[1], moved[2])
        assert vertices.active == 1
        assert vertices.delete_vertex(None).accepted  # the vertex just added
        assert app.state.world.obstacle("p1").shape.vertices == moved
        assert vertices.delete_vertex(None) is not None
        revision = app.state.revision
        refused = vertices.delete_vertex(None)  # 2 vertices left: not a polygon
        assert not refused.accepted and "p1.shape" in refused.message, refused.message
        assert app.state.revision == revision
        # A unit square whose vertex 1 is dragged across the top edge crosses itself.
        from cdviz.app.editing import set_shape
        from cdviz.world import Polygon

        square = Polygon(vertices=((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)))
        assert app.state.apply(set_shape("p1", square), "square").accepted
        pose = app.state.world.obstacle("p1").pose
        revision = app.state.revision
        crossed = vertices.drag_end("p1", 1, to_world(pose, 0.5, 1.5), None)
        assert not crossed.accepted, "a self-intersecting polygon was accepted"
        assert app.state.revision == revision
        assert app.state.world.obstacle("p1").shape == square
        # The handles stand on the world's vertices (rebuilt after the refusal).
        corners = [tuple(h.position[:2]) for h in vertices.handles]
        expected = [to_world(pose, u, v) for u, v in square.vertices]
        assert corners == pytest.approx(expected)
    finally:
        app.close()


def test_the_robots_footprint_is_editable_as_a_polygon(server, tutorial):
    """With the start selected, "Robot shape" polygon turns the box robot into the polygon of
    its corners, with a handle on each vertex at the start pose; a vertex drag, an edge
    split and a delete reshape the robot; a self-intersecting footprint is refused with a
    message naming robot.shape and the handles snap back."""
    from cdviz.app.editing import set_robot_kind
    from cdviz.app.vertices import robot_target, to_world
    from cdviz.world import Box, Polygon

    app = make_app(server, tutorial)
    try:
        app.editor.select_robot("start")
        panel = app.edit_panel
        assert panel.robot_kind.visible and panel.robot_kind.value == "box"
        assert not panel.vertex.visible and app.editor.vertices.target is None
        assert app.editor.commit(set_robot_kind("polygon"), "kind", None).accepted
        shape = app.state.world.robot.shape
        assert shape == Polygon(vertices=Box(size=(0.6, 0.4)).vertices)
        assert panel.robot_kind.value == "polygon" and panel.vertex.visible
        assert not panel.robot_size.visible
        vertices = app.editor.vertices
        start = app.state.world.robot.start
        assert vertices.target == robot_target("start")
        corners = [tuple(h.position[:2]) for h in vertices.handles]
        assert corners == pytest.approx([to_world(start, u, v) for u, v in shape.vertices])
        target = robot_target("start")
        assert vertices.drag_end(target, 2, to_world(start, 0.4, 0.3), None).accepted
        assert app.state.world.robot.shape.vertices[2] == pytest.approx((0.4, 0.3))
        assert vertices.split_edge(target, 3, None).accepted  # edge 3: vertex 3 -> vertex 0
        assert len(app.state.world.robot.shape.vertices) == 5
        assert app.view._robot_shape == app.state.world.robot.shape  # meshes redrawn
        before = app.state.world.robot.shape
        revision = app.state.revision
        crossed = vertices.drag_end(target, 0, to_world(start, 0.0, 0.5), None)
        assert not crossed.accepted and "robot.shape" in crossed.message, crossed.message
        assert app.state.revision == revision and app.state.world.robot.shape == before
        corners = [tuple(h.position[:2]) for h in vertices.handles]
        assert corners == pytest.approx([to_world(start, u, v) for u, v in before.vertices])
        assert vertices.delete_vertex(None).accepted
        assert len(app.state.world.robot.shape.vertices) == 4
        assert app.editor.commit(set_robot_kind("box"), "kind", None).accepted
        assert isinstance(app.state.world.robot.shape, Box)
        assert vertices.target is None and not panel.vertex.visible
    finally:
        app.close()


def test_robot_footprint_fields_edit_the_robot(server, tutorial):
    """Selecting the start shows the robot's size; a new size reshapes the robot (and its
    meshes); a footprint that would cover the fixed wall at the goal is refused."""
    from cdviz.app.editing import set_robot_shape
    from cdviz.world import Box

    app = make_app(server, tutorial)
    try:
        app.editor.select_robot("start")
        panel = app.edit_panel
        assert panel.robot_size.visible and not panel.robot_radius.visible
        assert tuple(panel.robot_size.value) == pytest.approx((0.6, 0.4))
        assert app.editor.commit(set_robot_shape(Box(size=(0.8, 0.5))), "size", None).accepted
        assert app.state.world.robot.shape == Box(size=(0.8, 0.5))
        assert tuple(panel.robot_size.value) == pytest.approx((0.8, 0.5))
        assert app.view._robot_shape == Box(size=(0.8, 0.5))  # the meshes were redrawn
        revision = app.state.revision
        refused = app.editor.commit(set_robot_shape(Box(size=(9.0, 5.0))), "size", None)
        assert not refused.accepted and "robot" in refused.message
        assert app.state.revision == revision
        app.editor.select("c1")
        assert not panel.robot_size.visible
    finally:
        app.close()


def curtain_world(motion_of_middle: str = "remove"):
    """A corridor with three crates wall to wall across it at x = 5 (no way round): the
    outer two removable, the middle one ``motion_of_middle``."""
    from cdviz.world import Box, Obstacle, Robot, World

    crates = tuple(
        Obstacle(
            f"r{k}",
            Box((0.6, 5.0 / 3 - 0.03)),
            (5.0, -2.5 + (k + 0.5) * 5.0 / 3, 0.0),
            motion="remove" if k != 1 else motion_of_middle,  # type: ignore[arg-type]
        )
        for k in range(3)
    )
    robot = Robot(shape=Box((0.6, 0.4)), start=(1.0, 0.0, 0.0), goal=(9.0, 0.0, 0.0))
    return World(name="curtain", bounds=(0.0, -2.5, 10.0, 2.5), robot=robot, obstacles=crates)


def test_a_removed_obstacle_fades_out_and_is_counted(server):
    """Through a curtain of removable crates the editor's solve lifts one away: the plan is
    verified, the results and the comparison table count the removal, playback fades the
    removed crate out where it stands (its original hidden, no sliding copy) and the Motion
    dropdown offers "remove"."""
    from cdviz.app.compare import KeptPlan, comparison_markdown
    from cdviz.app.editing import set_motion
    from cdviz.app.scene import REMOVED_OPACITY

    world = curtain_world()
    app = make_app(server, world)
    try:
        assert "remove" in app.edit_panel.motion.options
        app.editor.select("r1")
        assert app.edit_panel.motion.value == "remove"
        app.request_solve()
        assert app.worker.wait_idle(180)
        view = app.plan_view
        assert view is not None and view.verified, app.last_outcome
        assert len(view.removed) >= 1 and set(view.removed) <= {"r0", "r1", "r2"}
        gone = view.removed[0]
        cell = f"{view.metrics.removed_count} (weight {view.metrics.removed_weight:g})"
        assert f"| removed | {cell} |" in app.results.text.content
        kept = KeptPlan("MCD", view, world, 1.0)
        assert f"| removed | {cell} |" in comparison_markdown(None, kept, False)
        assert gone not in app.view.displaced and gone in app.view.faded
        drive = max(1.0, view.steps * view.dt)
        app.animator.seek((drive + 1.5) / app.animator.duration)  # mid-fade
        faded = app.view.faded[gone]
        assert faded.visible and REMOVED_OPACITY[1] < faded.opacity < REMOVED_OPACITY[0]
        app.animator.seek(1.0)
        assert faded.visible and faded.opacity == REMOVED_OPACITY[1]
        assert not app.view._obstacles[gone].handle.visible
        app.animator.seek(0.0)  # before the fade: the crate stands as it is
        assert not faded.visible and app.view._obstacles[gone].handle.visible
        # A plan replaced at the end of playback (an anytime improvement, an edit) leaves
        # no removed crate hidden: the next plan may not remove it.
        app.animator.seek(1.0)
        assert not app.view._obstacles[gone].handle.visible
        app.view.show_plan(world, dataclasses.replace(view, moves=()))
        assert app.view._obstacles[gone].handle.visible and not app.view.faded
        # A motion of "remove" and a max_displacement are refused together.
        import dataclasses as dc

        capped = world.replace_obstacle(
            dc.replace(world.obstacle("r1"), motion="rigid", max_displacement=0.5)
        )
        assert app.state.replace(capped, "capped").accepted
        refused = app.editor.commit(set_motion("r1", "remove"), "set motion", None)
        assert not refused.accepted and "max_displacement" in refused.message, refused.message
    finally:
        app.close()
