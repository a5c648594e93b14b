"""Shape editing in a real Chromium: vertex handles, edge markers, Delete vertex, size fields.

Everything here is done as a user does it: the mouse on the handles in the scene,
the dropdowns and number fields in the panel. The server's world is the judge.
"""

from __future__ import annotations

import time

import pytest

from cdviz.app.meshes import OBSTACLE_HEIGHT
from cdviz.app.vertices import edge_midpoint, plane_square_offset, to_body, to_world
from cdviz.world import Box, Polygon

from .conftest import wait_for

pytestmark = pytest.mark.browser


def choose(page, label: str, option: str) -> None:
    page.get_by_role("combobox", name=label, exact=True).click()
    page.get_by_role("option", name=option, exact=True).click()


def number_field(page, label: str, k: int = 1):
    """The ``k``-th number box after the label (a Vector2 has two)."""
    return page.locator(f'xpath=//label[normalize-space()="{label}"]/following::input[{k}]')


def enter(field, value: str) -> None:
    field.fill(value)
    field.press("Enter")


def drag(page, start: tuple[float, float], end: tuple[float, float], steps: int = 4) -> None:
    page.mouse.move(*start)
    page.mouse.down()
    for k in range(1, steps + 1):
        f = k / steps
        page.mouse.move(start[0] + f * (end[0] - start[0]), start[1] + f * (end[1] - start[1]))
    page.mouse.up()


def test_polygon_vertices_are_dragged_added_on_a_clicked_edge_and_deleted(fresh):
    """On the wedge: dragging vertex 0's square moves vertex 0 (along +x, so edge 0 becomes
    the shortest); clicking the marker on edge 0 (not the longest edge) adds a vertex at that edge's midpoint, and Delete vertex then
    removes that new vertex again."""
    page, app = fresh.page, fresh.app
    choose(page, "Obstacle", "wedge")
    wait_for(lambda: app.editor.vertices.oid == "wedge", 10, "the wedge's vertex handles")
    wedge = app.state.world.obstacle("wedge")
    assert isinstance(wedge.shape, Polygon)
    # The wedge left of the GUI panel, seen from close above.
    fresh.look_at((wedge.pose[0] + 0.8, wedge.pose[1] + 0.25), 2.5)
    top = OBSTACLE_HEIGHT + 0.03
    handle = app.editor.vertices.handles[0]
    off = plane_square_offset(handle.scale)
    x0, y0 = to_world(wedge.pose, *wedge.shape.vertices[0])
    grab = fresh.project((x0 + off, y0 + off, top))
    drop = fresh.project((x0 + off + 0.3, y0 + off, top))
    drag(page, grab, drop)
    wait_for(lambda: app.state.world.obstacle("wedge").shape != wedge.shape, 15, "vertex 0 moved")
    dragged = app.state.world.obstacle("wedge").shape
    assert isinstance(dragged, Polygon) and len(dragged.vertices) == 3
    assert dragged.vertices[1:] == wedge.shape.vertices[1:]  # only vertex 0 moved
    u, v = dragged.vertices[0]
    assert u > wedge.shape.vertices[0][0] + 0.1, (u, v)  # dragged along +x
    # Edge 0 (vertex 0 -> 1) is not the longest: a click on its marker splits it.
    lengths = [
        ((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2) ** 0.5
        for a, b in zip(dragged.vertices, dragged.vertices[1:] + dragged.vertices[:1], strict=True)
    ]
    assert max(range(3), key=lengths.__getitem__) != 0
    wait_for(lambda: len(app.editor.vertices.markers) == 3, 10, "the markers redrawn")
    time.sleep(1.0)  # the redrawn handles reach the page
    marker = app.editor.vertices.markers[0]
    page.mouse.click(*fresh.project(tuple(marker.position)))
    wait_for(
        lambda: len(app.state.world.obstacle("wedge").shape.vertices) == 4, 15, "a vertex added"
    )
    split = app.state.world.obstacle("wedge").shape
    assert split.vertices[1] == pytest.approx(edge_midpoint(dragged, 0))
    assert split.vertices[:1] + split.vertices[2:] == dragged.vertices
    page.get_by_role("button", name="Delete vertex", exact=True).click()
    wait_for(
        lambda: app.state.world.obstacle("wedge").shape == dragged, 15, "the new vertex deleted"
    )
    # The handles stand on the world's vertices again.
    pose = app.state.world.obstacle("wedge").pose
    corners = [c for h in app.editor.vertices.handles for c in to_body(pose, *h.position[:2])]
    assert corners == pytest.approx([c for uv in dragged.vertices for c in uv], abs=1e-6)


def test_radius_size_and_robot_fields_reshape_and_refuse(fresh):
    """The ball's Radius and the crate's Size fields reshape them; with the start selected,
    a Robot size that covers the fixed wall is refused with a notice naming the robot and
    the field snaps back; Robot shape polygon makes the footprint the polygon of its
    corners, and box makes it the same box again."""
    page, app = fresh.page, fresh.app
    choose(page, "Obstacle", "ball")
    wait_for(lambda: app.editor.selected == "ball", 10, "the ball selected")
    enter(number_field(page, "Radius"), "0.4")
    wait_for(lambda: app.state.world.obstacle("ball").shape.radius == 0.4, 10, "radius 0.4")
    choose(page, "Obstacle", "crate")
    wait_for(lambda: app.editor.selected == "crate", 10, "the crate selected")
    enter(number_field(page, "Size", 1), "0.5")
    wait_for(
        lambda: app.state.world.obstacle("crate").shape == Box(size=(0.5, 1.1)), 10, "size 0.5"
    )
    start = app.state.world.robot.start
    fresh.look_at(start[:2], 4.0)
    page.mouse.click(*fresh.project((start[0], start[1], 0.1)))
    wait_for(lambda: app.editor.robot_selected == "start", 10, "the start selected")
    robot = app.state.world.robot.shape
    revision = app.state.revision
    width = number_field(page, "Robot size", 1)
    enter(width, "9")
    page.locator(".mantine-Notification-root", has_text="Edit refused").filter(
        has_text="robot"
    ).first.wait_for(timeout=10_000)
    assert app.state.revision == revision and app.state.world.robot.shape == robot
    wait_for(lambda: width.input_value() == "0.6", 10, "Robot size back at 0.6")
    choose(page, "Robot shape", "polygon")
    wait_for(lambda: isinstance(app.state.world.robot.shape, Polygon), 10, "a polygon footprint")
    assert app.state.world.robot.shape == Polygon(vertices=robot.vertices)
    wait_for(lambda: len(app.editor.vertices.handles) == 4, 10, "vertex handles on the robot")
    choose(page, "Robot shape", "box")
    wait_for(lambda: app.state.world.robot.shape == robot, 10, "the box footprint again")
