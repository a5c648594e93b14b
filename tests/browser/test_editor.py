"""The editor in a real Chromium: render, solve, settings, upload, download, drag, errors."""

from __future__ import annotations

import dataclasses
import io
import json
import time

import numpy as np
import pytest
import trimesh
from PIL import Image

from cdviz.world import dumps_world, loads_world, world_to_dict

from .conftest import open_page, wait_for

pytestmark = pytest.mark.browser


def canvas_pixels(page) -> np.ndarray:
    png = page.locator("canvas").first.screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)


def open_files(page) -> None:
    """Open the Files folder (closed by default) if its buttons are hidden."""
    button = page.get_by_role("button", name="Export world JSON")
    if not button.is_visible():
        page.get_by_text("Files", exact=True).first.click()
        button.wait_for(timeout=10_000)


def slider(page, label: str):
    return page.locator(
        f'xpath=//label[normalize-space()="{label}"]/following::*[@role="slider"][1]'
    )


def test_page_renders_the_scene(fresh):
    """The canvas shows the world: not blank, with the obstacle colours in it."""
    time.sleep(2.0)
    pixels = canvas_pixels(fresh.page)
    assert pixels.std() > 10.0, f"canvas looks blank (pixel std {pixels.std():.1f})"
    # Some pixels are orange-ish (movable obstacles): red high, blue low.
    orange = (pixels[..., 0] > 170) & (pixels[..., 2] < 140) & (pixels[..., 1] > 90)
    assert orange.sum() > 50, "no movable-obstacle colour on screen"


def test_solve_shows_results(fresh):
    """Solve runs the real solver on the tutorial world and fills the results panel."""
    page, app = fresh.page, fresh.app
    page.get_by_role("button", name="Solve").click()
    wait_for(lambda: app.plan_view is not None or app.last_outcome is not None, 120, "a plan")
    assert app.plan_view is not None, f"solve failed: {app.last_outcome.error}"
    page.get_by_text("reached goal").wait_for(timeout=10_000)
    text = page.locator("text=/(Verified|Unverified) plan/").first.inner_text()
    assert "plan" in text
    assert app.plan_revision == app.state.revision
    wait_for(lambda: app.animator.frames > 3, 10, "animation frames")
    # Playback controls: Pause stops the clock; the timeline's End key seeks to the end,
    # where the displaced obstacles stand at their new poses.
    page.get_by_role("button", name="Pause", exact=True).click()
    wait_for(lambda: not app.animator.playing, 10, "playback paused")
    timeline = slider(page, "Timeline")
    timeline.focus()
    timeline.press("End")
    wait_for(lambda: app.playback.timeline.value == 100.0, 10, "the timeline at its end")

    def at_new_poses() -> bool:
        return all(
            np.allclose(app.view.displaced[m.id].position[:2], m.to_pose[:2], atol=1e-6)
            for m in app.plan_view.moves
        )

    # Polled: the slider may echo one stale value after End (a frame's time sent just
    # before the key press), which seeks back once before the End seek lands again.
    wait_for(at_new_poses, 10, "the displaced obstacles at their new poses")
    # Clicking a displaced (cyan) copy selects that obstacle.
    assert app.plan_view.moves, "the tutorial world is blocked: a plan must displace something"
    move = app.plan_view.moves[0]
    fresh.look_at(move.to_pose[:2], 4.0)
    page.mouse.click(*fresh.project((move.to_pose[0], move.to_pose[1], 0.3)))
    wait_for(lambda: app.editor.selected == move.id, 10, "the displaced copy's obstacle selected")
    # The plan downloads as Plan JSON v1 that reads back as the plan shown.
    from cdviz.plan import Plan

    with page.expect_download(timeout=20_000) as download:
        open_files(page)
        page.get_by_role("button", name="Export plan JSON").click()
    with open(download.value.path(), "rb") as f:
        downloaded = Plan.from_dict(json.loads(f.read()), "download")
    # Compared as JSON text: a NaN metric would make a dataclass comparison fail.
    assert json.dumps(downloaded.to_dict(), sort_keys=True) == json.dumps(
        app.plan.to_dict(), sort_keys=True
    )


def test_mcr_and_mi_slider_change_the_next_solve(fresh):
    """Objective MCR and a larger M_i from the browser reach the solver."""
    page, app = fresh.page, fresh.app
    page.get_by_role("combobox", name="Objective", exact=True).click()
    page.get_by_role("option", name="MCR", exact=True).click()
    wait_for(lambda: app.state.world.planner.objective == "mcr", 10, "objective mcr on the server")
    handle = slider(page, "M_i")
    handle.focus()
    for _ in range(4):
        handle.press("ArrowRight")
    wait_for(lambda: app.state.world.planner.M_i == pytest.approx(0.7), 10, "M_i 0.7")
    started = []
    app.worker.on_start = started.append
    try:
        page.get_by_role("button", name="Solve").click()
        wait_for(lambda: started, 30, "the solver to start")
        app.worker.wait_idle(120)
    finally:
        app.worker.on_start = None
    revision, settings = started[-1].revision, started[-1].settings
    assert settings.objective == "mcr"
    assert settings.M_i == pytest.approx(0.7)
    assert revision == app.state.revision


def test_upload_world_shows_it(fresh):
    page, app = fresh.page, fresh.app
    before = canvas_pixels(page)
    data = world_to_dict(fresh.world)
    data["name"] = "uploaded"
    kept = [o for o in data["obstacles"] if not o["movable"]][:1]
    data["obstacles"] = kept + [
        {"id": "big", "shape": {"type": "box", "size": [1.0, 2.0]}, "pose": [3.0, 0.0, 0.0]}
    ]
    page.locator("input[type=file]").set_input_files(
        files=[
            {
                "name": "uploaded.json",
                "mimeType": "application/json",
                "buffer": dumps_world(loads_world(json.dumps(data))).encode(),
            }
        ]
    )
    wait_for(lambda: app.state.world.name == "uploaded", 20, "the uploaded world on the server")
    ids = [o["id"] for o in data["obstacles"]]
    assert [o.id for o in app.state.world.obstacles] == ids
    # The state changes before its listeners redraw the scene: wait for the scene.
    wait_for(lambda: sorted(app.view.obstacle_ids()) == sorted(ids), 10, "the scene redrawn")
    time.sleep(2.0)
    after = canvas_pixels(page)
    changed = np.abs(after - before).max(axis=2) > 30
    assert changed.mean() > 0.002, "the scene did not change after the upload"


def test_download_world_validates(fresh):
    page, app = fresh.page, fresh.app
    with page.expect_download(timeout=20_000) as download:
        open_files(page)
        page.get_by_role("button", name="Export world JSON").click()
    with open(download.value.path(), "rb") as f:
        world = loads_world(f.read(), download.value.suggested_filename)
    assert world == app.state.world
    # The scene as GLB: one mesh per obstacle, plus ground, robot and goal.
    with page.expect_download(timeout=20_000) as download:
        page.get_by_role("button", name="Export scene GLB").click()
    scene = trimesh.load(download.value.path(), file_type="glb")
    assert len(scene.geometry) == len(world.obstacles) + 3


def test_malformed_upload_shows_error_and_changes_nothing(fresh):
    page, app = fresh.page, fresh.app
    revision = app.state.revision
    data = world_to_dict(fresh.world)
    data["obstacles"][1]["pose"] = [1.0, 2.0]  # a pose needs three numbers
    page.locator("input[type=file]").set_input_files(
        files=[
            {
                "name": "broken.json",
                "mimeType": "application/json",
                "buffer": json.dumps(data).encode(),
            }
        ]
    )
    # Named by the obstacle's id, not its list position.
    oid = fresh.world.obstacles[1].id
    page.get_by_text(f"{oid}.pose", exact=False).first.wait_for(timeout=15_000)
    assert app.state.revision == revision
    assert app.state.world == fresh.world


def test_click_then_drag_obstacle_moves_it_on_the_server(fresh):
    """Click a movable obstacle to select it, drag its gizmo's y arrow: the server's world changes."""
    page, app = fresh.page, fresh.app
    oid = fresh.world.movable[0].id
    c1 = fresh.world.obstacle(oid).pose
    fresh.look_at((c1[0] + 0.6, c1[1]), 4.5)
    x, y = fresh.project((c1[0], c1[1] - 0.3, 0.3))
    page.mouse.click(x, y)
    wait_for(lambda: app.editor.selected == oid, 10, f"{oid} selected by a click")
    time.sleep(1.5)
    gizmo_scale = app.editor.obstacle_gizmo.scale
    # The y arrow points up the screen, clear of the GUI panel on the right.
    start = fresh.project((c1[0], c1[1] + 0.8 * gizmo_scale, 0.32))
    end = fresh.project((c1[0], c1[1] + 0.8 * gizmo_scale + 0.6, 0.32))
    page.mouse.move(*start)
    page.mouse.down()
    for k in range(1, 6):
        f = k / 5
        page.mouse.move(start[0] + f * (end[0] - start[0]), start[1] + f * (end[1] - start[1]))
    page.mouse.up()
    wait_for(lambda: app.state.world.obstacle(oid).pose != c1, 10, f"{oid} moved on the server")
    moved = app.state.world.obstacle(oid).pose
    assert moved[1] > c1[1] + 0.1, f"dragged along +y, got {moved} from {c1}"
    # Undo from the browser puts it back.
    page.get_by_role("button", name="Undo", exact=True).click()
    wait_for(lambda: app.state.world.obstacle(oid).pose == c1, 10, "undo on the server")


def test_two_tabs_share_edits(fresh, browser_context):
    """An obstacle added in one tab shows in the other tab's obstacle list, with a notice
    there that names the change."""
    app = fresh.app
    other = open_page(browser_context, fresh.url, fresh.server, clients=2)
    try:
        fresh.page.get_by_role("button", name="Box", exact=True).click()
        wait_for(
            lambda: len(app.state.world.obstacles) == len(fresh.world.obstacles) + 1,
            10,
            "the new box on the server",
        )
        new_id = app.state.world.obstacles[-1].id
        # The other tab is told who changed what; the tab that made the edit is not.
        other.locator(".mantine-Notification-root", has_text="World changed in another tab").filter(
            has_text=f"add {new_id}"
        ).first.wait_for(timeout=10_000)
        mine = fresh.page.locator(".mantine-Notification-root", has_text="another tab")
        assert mine.count() == 0
        other.get_by_role("combobox", name="Obstacle", exact=True).click()
        other.get_by_role("option", name=new_id, exact=True).wait_for(timeout=10_000)
    finally:
        other.close()
    wait_for(lambda: len(fresh.server.get_clients()) == 1, 10, "the second tab to leave")
    assert (
        dataclasses.replace(app.state.world, obstacles=app.state.world.obstacles[:-1])
        == fresh.world
    )


def test_refused_edit_shows_a_notification_and_keeps_the_world(fresh):
    """Unticking Movable on an obstacle under the robot's start is refused, with the reason."""
    from cdviz.app.editing import move_obstacle

    page, app = fresh.page, fresh.app
    oid = fresh.world.movable[0].id
    start = fresh.world.robot.start
    assert app.state.apply(move_obstacle(oid, (start[0], start[1], 0.0)), "onto start").accepted
    app.editor.select(oid)
    before = (app.state.world, app.state.revision)
    page.get_by_label("Movable", exact=True).click(force=True)
    page.locator(".mantine-Notification-root", has_text="Edit refused").first.wait_for(
        timeout=10_000
    )
    assert page.get_by_text(f"fixed obstacle '{oid}'", exact=False).first.is_visible()
    assert (app.state.world, app.state.revision) == before
    assert app.state.world.obstacle(oid).movable
    # The checkbox shows the world's value again.
    wait_for(lambda: page.get_by_label("Movable", exact=True).is_checked(), 10, "Movable ticked")


def test_arrow_keys_on_a_focused_slider_leave_the_camera_alone(fresh):
    """ArrowRight x4 on the focused M_i slider moves M_i by 4 steps; the camera stays put."""
    page, app = fresh.page, fresh.app
    camera = fresh.client().camera
    before_position, before_stamp = tuple(camera.position), camera.update_timestamp
    m_i = app.state.world.planner.M_i
    handle = slider(page, "M_i")
    handle.focus()
    for _ in range(4):
        handle.press("ArrowRight")
    wait_for(
        lambda: app.state.world.planner.M_i == pytest.approx(m_i + 0.2), 10, "M_i four steps up"
    )
    time.sleep(1.0)  # a turning camera reports within a few frames
    camera = fresh.client().camera
    assert tuple(camera.position) == pytest.approx(before_position, abs=1e-6), (
        "the camera moved with the slider's arrow keys"
    )
    assert camera.update_timestamp == before_stamp


def test_a_refused_upload_shows_only_the_refusal(fresh):
    """No green "File uploaded successfully." beside a red "Import refused"."""
    page = fresh.page
    data = world_to_dict(fresh.world)
    data["obstacles"][0]["weight"] = -1
    page.locator("input[type=file]").set_input_files(
        files=[
            {
                "name": "neg.json",
                "mimeType": "application/json",
                "buffer": json.dumps(data).encode(),
            }
        ]
    )
    page.locator(".mantine-Notification-root", has_text="Import refused").first.wait_for(
        timeout=15_000
    )
    time.sleep(0.5)
    success = page.locator(".mantine-Notification-root", has_text="File uploaded successfully")
    assert all(not success.nth(k).is_visible() for k in range(success.count()))
    assert fresh.app.state.world == fresh.world


def test_clicking_the_robot_shows_its_gizmo_only(fresh):
    """A click on the robot at its start selects the start: its gizmo shows, no other does."""
    page, app = fresh.page, fresh.app
    start = fresh.world.robot.start
    fresh.look_at(start[:2], 4.0)
    page.mouse.click(*fresh.project((start[0], start[1], 0.1)))
    wait_for(lambda: app.editor.robot_selected == "start", 10, "the start selected by a click")
    assert app.editor.start_gizmo.visible and not app.editor.goal_gizmo.visible
    assert app.editor.obstacle_gizmo is None


def test_world_fills_the_free_canvas_and_top_down_looks_down(fresh):
    """Frame world puts all four corners of the bounds inside the canvas left of the panel,
    spanning most of its width or height; Top-down view then looks straight down."""
    page, app = fresh.page, fresh.app
    fresh.look_at(fresh.world.robot.start[:2], 3.0)  # somewhere else first
    frame = page.get_by_role("button", name="Frame world")
    frame.scroll_into_view_if_needed()
    before = fresh.client().camera.update_timestamp
    frame.click()
    wait_for(lambda: fresh.client().camera.update_timestamp > before, 10, "the camera framed")
    time.sleep(1.0)
    xmin, ymin, xmax, ymax = fresh.world.bounds
    corners = [fresh.project((x, y, 0.0)) for x in (xmin, xmax) for y in (ymin, ymax)]
    box = page.locator("canvas").first.bounding_box()
    free = box["width"] - app.PANEL_PX
    us, vs = [u - box["x"] for u, _ in corners], [v - box["y"] for _, v in corners]
    assert min(us) >= 0 and max(us) <= free + 2, us
    assert min(vs) >= 0 and max(vs) <= box["height"], vs
    camera = fresh.client().camera
    assert (max(us) - min(us)) / free > 0.75 or (max(vs) - min(vs)) / box["height"] > 0.75, (
        us,
        vs,
        camera.position,
        camera.look_at,
        camera.image_width,
        camera.image_height,
        camera.fov,
    )
    before = fresh.client().camera.update_timestamp
    page.get_by_label("Top-down view", exact=True).click(force=True)
    wait_for(lambda: fresh.client().camera.update_timestamp > before, 10, "the top-down camera")
    time.sleep(0.5)
    camera = fresh.client().camera
    look = np.asarray(camera.look_at) - np.asarray(camera.position)
    assert abs(look[2]) / np.linalg.norm(look) > 0.999, "not looking straight down"
    page.get_by_label("Top-down view", exact=True).click(force=True)  # back to 3D
