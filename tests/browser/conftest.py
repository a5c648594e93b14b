"""One Chromium for the whole browser suite, one editor server per module.

The browser is Debian's Chromium driven by Playwright; without it these tests
fail (they never skip). The recipe is ../shared/BROWSER_TESTING.md's.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import viser

from cdviz.app import EditorApp
from cdviz.world import World, load_world

from .chromium import close_webgl_notice, find_chromium, launch_chromium, project

VIEWPORT = {"width": 800, "height": 600}
FAST_BUDGET_S = 2.0
"""The default strategy's time budget in the browser tests [s]: keeps them fast."""


def wait_for(predicate: Callable[[], object], timeout: float = 20.0, what: str = "") -> object:
    """Poll ``predicate`` until it is truthy; fail with ``what`` after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    pytest.fail(f"timed out after {timeout:.0f} s waiting for {what or predicate}")


@pytest.fixture(scope="session")
def browser_context():
    from playwright.sync_api import sync_playwright

    executable = find_chromium()
    if executable is None:
        pytest.fail(
            "Debian's chromium is not installed (apt-get install chromium); "
            "the browser tests need it and do not skip"
        )
    with sync_playwright() as p:
        context = launch_chromium(p, VIEWPORT, executable=executable, accept_downloads=True)
        yield context
        context.close()


@dataclasses.dataclass
class Editor:
    server: viser.ViserServer
    app: EditorApp
    page: object  # playwright Page
    world: World

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server.get_port()}"

    def client(self) -> viser.ClientHandle:
        clients = list(self.server.get_clients().values())
        assert clients, "no browser client connected"
        return clients[-1]

    def project(self, point: tuple[float, float, float]) -> tuple[float, float]:
        """Page pixels of a world point, through the client's camera (OpenCV axes)."""
        return project(self.page, self.client().camera, point)

    def look_at(self, target: tuple[float, float], distance: float) -> None:
        """Put the camera above ``target``, tilted a little, and wait until the browser reports it."""
        camera = self.client().camera
        # Setting the position moves look_at along with it: position first.
        position = (target[0], target[1] - 0.35 * distance, distance)
        look_at = (target[0], target[1], 0.0)
        camera.position = position
        camera.look_at = look_at

        def arrived() -> bool:
            # The browser reports its camera back: both set values must have landed there
            # (the first report after the position alone came too early under load).
            now = self.client().camera
            return bool(
                np.allclose(now.position, position, atol=1e-3)
                and np.allclose(now.look_at, look_at, atol=1e-3)
            )

        wait_for(arrived, 10, "the camera at its new pose")
        time.sleep(0.5)


def open_page(context, url: str, server: viser.ViserServer, clients: int = 1):
    page = context.new_page()
    page.goto(url)
    page.wait_for_selector("canvas", timeout=30_000)
    page.get_by_role("button", name="Solve").wait_for(timeout=30_000)
    wait_for(lambda: len(server.get_clients()) >= clients, 20, "the client to connect")
    wait_for(
        lambda: all(c.camera.update_timestamp != 0.0 for c in server.get_clients().values()),
        20,
        "the canvas to mount",
    )
    close_webgl_notice(page)
    return page


@pytest.fixture(scope="module")
def editor(browser_context) -> Iterator[Editor]:
    world = load_world("tutorial")
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = EditorApp(server, world)
    page = open_page(browser_context, f"http://127.0.0.1:{server.get_port()}", server)
    yield Editor(server, app, page, world)
    page.close()
    app.close()
    server.stop()


@pytest.fixture
def fresh(editor: Editor) -> Editor:
    """The editor with the tutorial world as loaded, nothing selected, solve-on-edit off."""
    app = editor.app
    app.solve_panel.solve_on_edit.value = False
    app.solve_panel.strategy.value = "best"
    app.solve_panel.time_budget.value = FAST_BUDGET_S
    app.worker.cancel()
    app.worker.wait_idle(60)
    app.clear_plan()
    app.last_outcome = None  # tests wait for the outcome of their own solve
    app.editor.select(None)
    if app.state.world != editor.world:
        app.state.replace(editor.world, "reset")
    return editor
