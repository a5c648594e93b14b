"""Removal in a real Chromium: the Motion option "remove", a plan that lifts an obstacle
away, and the page showing it faded where it stood."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest
from PIL import Image

from cdviz.app.meshes import OBSTACLE_HEIGHT
from cdviz.app.scene import REMOVED_OPACITY
from cdviz.world import Box, Obstacle, Robot, World

from .conftest import wait_for

pytestmark = pytest.mark.browser


def curtain() -> World:
    """Three crates wall to wall across the corridor at x = 5 (no way round); the outer two
    removable, the middle one rigid (the test makes it removable in the browser)."""
    crates = tuple(
        Obstacle(
            f"r{k}",
            Box((0.6, 5.0 / 3 - 0.03)),
            (5.0, -2.5 + (k + 0.5) * 5.0 / 3, 0.0),
            motion="rigid" if k == 1 else "remove",
        )
        for k in range(3)
    )
    robot = Robot(shape=Box((0.6, 0.4)), start=(1.0, 0.0, 0.0), goal=(9.0, 0.0, 0.0))
    return World(name="curtain", bounds=(0.0, -2.5, 10.0, 2.5), robot=robot, obstacles=crates)


def patch(page, xy: tuple[float, float], half: int = 4) -> np.ndarray:
    """Median colour of the canvas around page point ``xy``."""
    box = page.locator("canvas").first.bounding_box()
    png = page.locator("canvas").first.screenshot()
    pixels = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)
    # The screenshot is in CSS pixels of the canvas box.
    u, v = int(round(xy[0] - box["x"])), int(round(xy[1] - box["y"]))
    return np.median(pixels[v - half : v + half + 1, u - half : u + half + 1], axis=(0, 1))


def choose(page, label: str, option: str) -> None:
    page.get_by_role("combobox", name=label, exact=True).click()
    page.get_by_role("option", name=option, exact=True).click()


def test_solve_removes_a_blocking_crate_and_the_page_shows_it_faded(fresh):
    """In a corridor closed by crates, "remove" chosen in the Motion dropdown makes the
    middle crate removable too; Solve then gives a verified plan that lifts a crate away,
    the results on the page count it, and at the end of playback the page shows that crate
    faded (its pixels turn from crate orange to nearly the ground's colour) while the
    crates it neither removes nor pushes look as before."""
    page, app = fresh.page, fresh.app
    app.solve_panel.time_budget.value = 5.0  # the suite runs on a loaded machine
    world = curtain()
    assert app.state.replace(world, "curtain").accepted
    wait_for(lambda: sorted(app.view.obstacle_ids()) == ["r0", "r1", "r2"], 10, "the crates")
    choose(page, "Obstacle", "r1")
    wait_for(lambda: app.editor.selected == "r1", 10, "r1 selected")
    choose(page, "Motion", "remove")
    wait_for(lambda: app.state.world.obstacle("r1").motion == "remove", 10, "r1 removable")
    app.editor.select(None)  # the selection colour would hide the crate's own
    time.sleep(2.0)
    centres = {
        o.id: fresh.project((o.pose[0], o.pose[1], OBSTACLE_HEIGHT)) for o in world.obstacles
    }
    before = {oid: patch(page, xy) for oid, xy in centres.items()}
    page.get_by_role("button", name="Solve").click()
    wait_for(lambda: app.last_outcome is not None, 120, "the solve to end")
    view = app.plan_view
    assert view is not None and view.verified, app.last_outcome
    assert view.removed, f"the plan removes nothing: {view.moves}"
    gone = view.removed[0]
    page.get_by_text(f"{view.metrics.removed_count} (weight", exact=False).first.wait_for(
        timeout=10_000
    )
    page.get_by_role("button", name="Pause", exact=True).click()
    app.animator.seek(1.0)  # the end of playback: the removed crate has faded out
    wait_for(lambda: app.view.faded[gone].opacity == REMOVED_OPACITY[1], 10, "faded out")
    time.sleep(2.0)
    # Projected again: the view may have been re-framed since (the same world points).
    after = {
        o.id: patch(page, fresh.project((o.pose[0], o.pose[1], OBSTACLE_HEIGHT)))
        for o in world.obstacles
    }
    # Crate orange has little blue; faded over the light ground it is mostly ground.
    assert after[gone][2] > before[gone][2] + 80, (before[gone], after[gone])
    # Crates the plan neither removes nor pushes look as they did (a pushed one may
    # leave its old place: the planner may also push a crate when that costs less).
    pushed = {m.id for m in view.moves if not m.removed}
    for oid in set(centres) - set(view.removed) - pushed:
        assert np.abs(after[oid] - before[oid]).max() < 40, (oid, before[oid], after[oid])
