"""The editor app without a browser: state, edits, imports, exports, the solve worker.

Each test starts a real viser server on port 0 (no client connects) or drives
the pure parts directly.
"""

from __future__ import annotations

import dataclasses
import io
import json
import socket
import threading
import time

import pytest
import trimesh
import viser

from cdviz.app import MAX_UPLOAD_BYTES, EditorApp, EditorState, serve
from cdviz.app.editing import move_obstacle, move_robot, new_obstacle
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


def make_app(server, world, solve_fn=None) -> EditorApp:
    return EditorApp(server, world, solve_fn=solve_fn)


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
        app.editor.set_selected("movable", False, None)
        assert not app.state.world.obstacle(new_id).movable
        app.editor.set_selected("weight", 3.0, None)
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
        assert "obstacles[0].shape.radius" in app.last_error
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
    assert [r for r, _ in worker.received] == [1, 4]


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
        # The plan JSON the export sends reads back as the same plan.
        assert Plan.from_dict(json.loads(json.dumps(app.plan.to_dict()))) == app.plan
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
        app.solve_panel.solve_on_edit.value = True
        oid = tutorial.movable[0].id
        x, y, _ = tutorial.obstacle(oid).pose
        for k in range(3):  # a burst of edits: only the last one's plan may show
            app.state.apply(move_obstacle(oid, (x, y + 0.05 * (k + 1), 0.0)))
        assert app.worker.wait_idle(180)
        assert app.plan_revision == app.state.revision == 3
        # Every solve the worker started was for a revision that existed; the last is current.
        assert app.worker.received[-1][0] == 3
    finally:
        app.close()


def test_unverified_plan_is_labelled_with_its_problems(tutorial):
    from cdviz.app.planview import plan_view, results_markdown

    data = {
        "states": [list(tutorial.robot.start), list(tutorial.robot.goal)],
        "dt": 0.1,
        "displaced": [],
        "metrics": {"reached_goal": False},
        "verified": False,
        "problems": ["robot overlaps c1 at step 3"],
    }
    text = results_markdown(plan_view(tutorial, data))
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
    from cdviz.app.editing import add_obstacle, set_obstacle

    state = EditorState(tutorial)
    outcome = state.apply(set_obstacle("c1", weight=0.0), "set weight")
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


def test_steering_dropdown_reaches_the_solver(server, tutorial):
    """Choosing "Paper's plain MPC" in Advanced makes the next solve run with seed='off'."""
    from cdviz.app.panels import STEERING_LABELS

    app = make_app(server, tutorial)
    try:
        app.solve_panel.steering.value = STEERING_LABELS["off"]
        job = app.request_solve()
        assert job.seed == "off"
        assert app.worker.wait_idle(180)
        assert app.plan is not None, app.last_outcome
        assert app.plan.metrics.extras["seed"] == "off"
        # Back to the default: no seed is passed and the plan records none.
        app.solve_panel.steering.value = STEERING_LABELS["default"]
        assert app.request_solve().seed == "default"
        assert app.worker.wait_idle(180)
        assert app.plan is not None and "seed" not in app.plan.metrics.extras
    finally:
        app.close()
