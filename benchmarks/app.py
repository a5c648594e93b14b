"""Editor latency: Solve to first animation frame, edit to new trajectory, playback frame rate.

Runs a real viser server with the editor on ``abcd`` and (when Debian's Chromium
is installed) one real browser tab connected, so every scene update goes over
the websocket. Times are measured on the server: from the Solve request (or the
end of an edit, as a drag's end commits it) to the moment the first animation
frame of the new plan has been flushed to the clients. Prints a table and
writes benchmarks/results/app.json.

    python benchmarks/app.py [--world abcd] [--repeats 5] [--no-browser]
    python benchmarks/app.py --screenshot assets/app-abcd.png   # the README's picture
    python benchmarks/app.py --phases assets/app-phases.png     # the playback phases
    python benchmarks/app.py --compare assets/app-compare.png   # MCR beside MCD
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import viser

from cdviz.app import EditorApp
from cdviz.app.editing import move_obstacle
from cdviz.app.panels import STRATEGIES
from cdviz.world import Box, Circle, Obstacle, World, load_world

# The headless-Chromium helper is test code (tests/browser/chromium.py), not part of cdviz.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from browser.chromium import (  # noqa: E402
    close_webgl_notice,
    find_chromium,
    launch_chromium,
    project,
)

RESULTS = Path(__file__).resolve().parent / "results" / "app.json"


def wait(predicate, timeout: float = 300.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError("benchmark step timed out")
        time.sleep(0.002)


def wait_for_plan(app: EditorApp, token: int) -> tuple[float, float]:
    """Wait until the solve queued after ``token`` has ended and its plan is on screen.

    Returns ``time.perf_counter()`` of the first animation frame of (the first new
    trajectory: the paper's unverified stage-1 path or the default strategy's first
    verified plan; the final plan). They are equal when the solve showed one plan only.
    """
    first: list[float] = []

    def new_plan_drawn() -> bool:
        if app.last_outcome is not None and app.last_outcome.error != "":
            return True
        drawn = (
            app.animator.plan_token > token
            and app.animator.first_frame_at is not None
            and app.plan_revision == app.state.revision
        )
        if drawn and not first:
            first.append(app.animator.first_frame_at)
        return drawn and not app.worker.busy and app.last_outcome is not None

    wait(new_plan_drawn)
    if app.last_outcome is not None and app.last_outcome.error:
        raise RuntimeError(app.last_outcome.error)
    assert app.animator.first_frame_at is not None
    return first[0], app.animator.first_frame_at


SOLVER_S: list[float] = []
"""Time inside solve_fn of each measured run [s]; the rest is the app's share."""
FIRST_S: list[float] = []
"""Request (or edit end) -> first new trajectory on screen of each measured run [s]."""


def solve_to_frame(app: EditorApp) -> float:
    """Seconds from the Solve request to the final plan's first frame (the first new
    trajectory's time goes to :data:`FIRST_S`)."""
    token = app.animator.plan_token
    t0 = time.perf_counter()
    app.request_solve()
    first, final = wait_for_plan(app, token)
    assert app.last_outcome is not None
    SOLVER_S.append(app.last_outcome.elapsed_s)
    FIRST_S.append(first - t0)
    return final - t0


def edit_to_frame(app: EditorApp, oid: str, dy: float) -> float:
    o = app.state.world.obstacle(oid)
    token = app.animator.plan_token
    t0 = time.perf_counter()
    outcome = app.editor.commit(
        move_obstacle(oid, (o.pose[0], o.pose[1] + dy, o.pose[2])), "bench", None
    )
    assert outcome.accepted, outcome.message
    first, final = wait_for_plan(app, token)
    assert app.last_outcome is not None
    SOLVER_S.append(app.last_outcome.elapsed_s)
    FIRST_S.append(first - t0)
    return final - t0


def _message_bytes(frame: bytes) -> bytes:
    """The msgpack messages of one viser websocket frame (16-byte header, zstd payload)."""
    import zstandard

    if len(frame) < 16:
        return frame
    size = int.from_bytes(frame[0:8], "little")
    compressed = int.from_bytes(frame[8:16], "little")
    try:
        return zstandard.ZstdDecompressor().decompress(
            frame[16 : 16 + compressed], max_output_size=size
        )
    except zstandard.ZstdError:
        return frame


class FrameLog:
    """Websocket frames the page received, with ``time.perf_counter()`` on arrival."""

    def __init__(self, page) -> None:
        self.frames: list[tuple[float, bytes]] = []
        page.on("websocket", lambda ws: ws.on("framereceived", self._received))

    def _received(self, payload) -> None:
        now = time.perf_counter()
        data = payload if isinstance(payload, bytes) else str(payload).encode()
        self.frames.append((now, _message_bytes(data)))

    def first_after(self, t0: float, *markers: bytes) -> float | None:
        """When the first frame after ``t0`` holding every marker arrived."""
        for t, data in list(self.frames):
            if t >= t0 and all(m in data for m in markers):
                return t
        return None


NEW_PATH = (b"/plan/path", b"LineSegmentsMessage")
"""A frame that adds the plan's path (its removal, on the edit, says RemoveSceneNode)."""


def browser_drag(
    app: EditorApp, page, log: FrameLog, oid: str, dy_m: float
) -> tuple[float, float, float]:
    """Drag ``oid``'s gizmo in the browser with Solve on edit; seconds from mouse-up to
    (the page receiving the first new path: stage 1's or the first verified plan's, the
    server showing the final plan, the server committing the drag's edit). Negative: it
    came before mouse-up (the held pose was being solved).

    The page's receive time is Playwright's websocket event, seen when the benchmark
    polls Playwright (every 5 ms), so it is an upper bound by about that much.
    """
    client = list(app.server.get_clients().values())[-1]
    app.editor.select(oid)
    o = app.state.world.obstacle(oid)
    assert app.editor.obstacle_gizmo is not None
    distance = 4.5 * max(1.0, app.editor.obstacle_gizmo.scale)  # the whole gizmo in view
    camera = client.camera
    before = camera.update_timestamp
    camera.position = (o.pose[0], o.pose[1] - 0.35 * distance, distance)
    camera.look_at = (o.pose[0], o.pose[1], 0.0)
    wait(lambda: client.camera.update_timestamp > before, 20)
    page.wait_for_timeout(1200)
    assert app.editor.obstacle_gizmo is not None
    scale = app.editor.obstacle_gizmo.scale
    z = 0.32
    start = project(page, client.camera, (o.pose[0], o.pose[1] + 0.8 * scale, z))
    end = project(page, client.camera, (o.pose[0], o.pose[1] + 0.8 * scale + dy_m, z))
    revision = app.state.revision
    token = app.animator.plan_token
    committed: list[float] = []
    app.state.on_change(lambda snap, label, origin: committed.append(time.perf_counter()))
    page.mouse.move(*start)
    page.mouse.down()
    for k in range(1, 5):
        f = k / 4
        page.mouse.move(start[0] + f * (end[0] - start[0]), start[1] + f * (end[1] - start[1]))
    t_up = time.perf_counter()
    page.mouse.up()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        page.wait_for_timeout(5)  # lets Playwright deliver the frame events
        done = (
            app.state.revision > revision
            and app.animator.plan_token > token
            and app.plan_revision == app.state.revision
            and app.animator.first_frame_at is not None
            and not app.worker.busy  # the final plan, not an early one
            and app.last_outcome is not None
            and app.last_outcome.job.revision == app.state.revision
        )
        if done and log.first_after(app.last_outcome.job.submitted_at, *NEW_PATH) is not None:
            break
    else:
        raise TimeoutError("the drag produced no new plan")
    # With Solve on edit a drag held still is solved before it ends (its path may reach
    # the page before mouse-up: a negative latency). Count only paths of the solve that
    # produced the shown plan, so a held pose the drag then left does not count.
    assert app.last_outcome is not None
    received = log.first_after(min(t_up, app.last_outcome.job.submitted_at), *NEW_PATH)
    assert received is not None and app.animator.first_frame_at is not None and committed
    app.state._listeners.pop()  # the listener added above
    return received - t_up, app.animator.first_frame_at - t_up, committed[0] - t_up


def cancel_to_idle(app: EditorApp, running_s: float = 0.6) -> float:
    """Start a solve, let it run ``running_s``, cancel it: seconds until the worker is idle."""
    started: list[float] = []
    app.worker.on_start = lambda job: started.append(time.perf_counter())
    try:
        app.request_solve()
        wait(lambda: bool(started), 60)
        time.sleep(running_s)
        t0 = time.perf_counter()
        app.worker.cancel()
        wait(lambda: not app.worker.busy, 120)
        return time.perf_counter() - t0
    finally:
        app.worker.on_start = None


def with_obstacles(world: World, count: int) -> World:
    """The world padded with small obstacles along its long edges up to ``count``."""
    extra: list[Obstacle] = []
    xmin, ymin, xmax, ymax = world.bounds
    k = 0
    while len(world.obstacles) + len(extra) < count:
        x = xmin + 1.0 + (k // 2) * 1.2
        y = ymin + 0.4 if k % 2 == 0 else ymax - 0.4
        shape = Circle(radius=0.25) if k % 3 else Box(size=(0.4, 0.3))
        extra.append(Obstacle(id=f"pad{k}", shape=shape, pose=(x, y, 0.0)))
        k += 1
    return dataclasses.replace(world, obstacles=(*world.obstacles, *extra))


def stats(values: list[float]) -> dict[str, float]:
    ordered = sorted(values)
    return {
        "median": statistics.median(ordered),
        "min": ordered[0],
        "max": ordered[-1],
        "p95": ordered[min(len(ordered) - 1, round(0.95 * (len(ordered) - 1)))],
        "n": len(ordered),
    }


def open_editor_page(p, server: viser.ViserServer):
    """A 1280x800 Chromium page on the editor, connected, the WebGL notice closed."""
    context = launch_chromium(p, {"width": 1280, "height": 800})
    page = context.new_page()
    page.goto(f"http://127.0.0.1:{server.get_port()}")
    page.get_by_role("button", name="Solve").wait_for(timeout=60_000)
    wait(lambda: len(server.get_clients()) == 1, 60)
    close_webgl_notice(page)
    return context, page


def close_notifications(page) -> None:
    """Close the notices a solve left (e.g. "Better plan"): they would cover the scene."""
    page.wait_for_timeout(1500)  # the last ones may still be on their way to the page
    notices = page.locator(".mantine-Notification-root button")
    for _ in range(notices.count()):
        try:
            notices.first.click(timeout=2000)
        except Exception:  # it closed itself meanwhile
            pass


def screenshot(world_name: str, path: Path, compare: bool = False) -> None:
    """Solve ``world_name`` in the editor, show the plan's last frame, save a 1280x800 PNG.

    With ``compare``: solve MCD, then MCR, and draw the MCD plan beside the MCR one.
    """
    from playwright.sync_api import sync_playwright

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = EditorApp(server, load_world(world_name), warm_solver=True)
    # A loaded machine must not leave a picture without a plan (3 x the 1.8 s default
    # found none for MCR on abcd at load 10).
    app.solve_panel.time_budget.value = 5.0
    app.solver_ready.wait(600)
    app.request_solve()  # warm the solver cache, so the panel shows a warm solve time
    app.worker.wait_idle(600)
    try:
        with sync_playwright() as p:
            context, page = open_editor_page(p, server)
            token = app.animator.plan_token
            page.get_by_role("button", name="Solve").click()
            wait_for_plan(app, token)
            if compare:
                app.state.set_settings(objective="mcr")
                token = app.animator.plan_token
                app.request_solve()
                wait_for_plan(app, token)
                app._compare("MCD")
            app.animator.seek(1.0)  # displaced obstacles in cyan, ghosts at the old poses
            close_notifications(page)
            time.sleep(3.0)
            path.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(path))
            context.close()
    finally:
        app.close()
        server.stop()
    print(f"wrote {path}")


def phase_strip(world_name: str, path: Path) -> None:
    """Solve ``world_name``, take the middle of each playback phase, save them side by side."""
    import io

    from PIL import Image, ImageDraw
    from playwright.sync_api import sync_playwright

    from cdviz.app.animation import PHASES, Animator

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = EditorApp(server, load_world(world_name))
    shots: list[Image.Image] = []
    try:
        with sync_playwright() as p:
            context, page = open_editor_page(p, server)
            token = app.animator.plan_token
            app.request_solve()
            wait_for_plan(app, token)
            assert app.plan_view is not None
            starts = (*Animator.phase_starts(app.plan_view), 1.0)
            for k in range(3):
                app.animator.seek(0.5 * (starts[k] + starts[k + 1]))
                time.sleep(2.5)
                png = page.screenshot(clip={"x": 0, "y": 250, "width": 900, "height": 300})
                shot = Image.open(io.BytesIO(png)).convert("RGB")
                ImageDraw.Draw(shot).text((12, 10), f"Phase {PHASES[k]}", fill=(20, 20, 20))
                shots.append(shot)
            context.close()
    finally:
        app.close()
        server.stop()
    strip = Image.new("RGB", (shots[0].width, sum(s.height for s in shots)), "white")
    y = 0
    for shot in shots:
        strip.paste(shot, (0, y))
        y += shot.height
    path.parent.mkdir(parents=True, exist_ok=True)
    strip.save(path)
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", default="abcd")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-browser", action="store_true")
    parser.add_argument(
        "--strategy", choices=STRATEGIES, default="best", help="the editor's Strategy"
    )
    parser.add_argument(
        "--time-budget", type=float, default=2.0, help="the default strategy's budget [s]"
    )
    parser.add_argument(
        "--objective", choices=("mcd", "mcr", "shortest"), help="default: the world's own"
    )
    parser.add_argument("--screenshot", type=Path, help="only save a PNG of the solved world")
    parser.add_argument(
        "--phases", type=Path, help="only save a strip of the three playback phases (PNG)"
    )
    parser.add_argument(
        "--compare", type=Path, help="only save a PNG of MCR with the MCD plan beside it"
    )
    args = parser.parse_args()
    if args.screenshot is not None:
        screenshot(args.world, args.screenshot)
        return
    if args.compare is not None:
        screenshot(args.world, args.compare, compare=True)
        return
    if args.phases is not None:
        phase_strip(args.world, args.phases)
        return

    world = load_world(args.world)
    if args.objective is not None:
        world = dataclasses.replace(
            world, planner=dataclasses.replace(world.planner, objective=args.objective)
        )
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = EditorApp(server, world)
    app.solve_panel.strategy.value = args.strategy
    app.solve_panel.time_budget.value = args.time_budget
    playwright = context = page = None
    browser = "none"
    executable = find_chromium()
    if executable and not args.no_browser:
        from playwright.sync_api import sync_playwright

        playwright = sync_playwright().start()
        context = launch_chromium(playwright, {"width": 800, "height": 600}, executable=executable)
        page = context.new_page()
        frame_log = FrameLog(page)
        page.goto(f"http://127.0.0.1:{server.get_port()}")
        page.get_by_role("button", name="Solve").wait_for(timeout=60_000)
        wait(lambda: len(server.get_clients()) == 1, 60)
        close_webgl_notice(page)
        browser = "chromium (headless, software WebGL)"
    try:
        cold = solve_to_frame(app)  # builds or loads the solver: the warm-up
        SOLVER_S.clear()
        FIRST_S.clear()
        solve_times = [solve_to_frame(app) for _ in range(args.repeats)]
        solve_solver = list(SOLVER_S)
        solve_first = list(FIRST_S)
        SOLVER_S.clear()
        FIRST_S.clear()
        click_times: list[float] = []
        click_latency: list[float] = []  # click to the job reaching the worker
        click_solver: list[float] = []
        if page is not None:  # the same, starting from a click on Solve in the browser
            for _ in range(args.repeats):
                token = app.animator.plan_token
                t0 = time.perf_counter()
                # dispatch_event skips Playwright's actionability waits (which wait for
                # stable animation frames, slow under software WebGL): closer to a user's click.
                page.get_by_role("button", name="Solve").dispatch_event("click")
                _, final = wait_for_plan(app, token)
                assert app.last_outcome is not None
                click_times.append(final - t0)
                click_latency.append(app.last_outcome.job.submitted_at - t0)
                click_solver.append(app.last_outcome.elapsed_s)
        app.solve_panel.solve_on_edit.value = True
        oid = app.state.world.movable[len(app.state.world.movable) // 2].id
        edit_times = [
            edit_to_frame(app, oid, 0.05 if k % 2 == 0 else -0.05) for k in range(args.repeats)
        ]
        edit_solver = list(SOLVER_S)
        edit_first = list(FIRST_S)
        drag_page: list[float] = []  # mouse-up -> the page receives the new path
        drag_server: list[float] = []  # mouse-up -> the verified plan's first frame
        drag_commit: list[float] = []  # mouse-up -> the edit committed on the server
        if page is not None:
            for k in range(args.repeats):
                try:
                    received, shown, commit = browser_drag(
                        app, page, frame_log, oid, 0.4 if k % 2 == 0 else -0.4
                    )
                except (TimeoutError, AssertionError) as error:
                    print(f"browser drag {k}: no sample ({error})")
                    continue
                drag_page.append(received)
                drag_server.append(shown)
                drag_commit.append(commit)
        app.solve_panel.solve_on_edit.value = False
        metrics = app.plan.metrics if app.plan is not None else None
        cancel_times = [cancel_to_idle(app) for _ in range(args.repeats)]

        # Playback with 60 obstacles: frame cost and achieved frame rate.
        padded = with_obstacles(app.state.world, 60)
        app.state.replace(padded, "pad to 60")
        solve_to_frame(app)
        app.animator.frame_ms.clear()
        app.animator.seek(0.0)
        frames0 = app.animator.frames
        t0 = time.perf_counter()
        app.animator.play()
        time.sleep(3.0)
        fps = (app.animator.frames - frames0) / (time.perf_counter() - t0)
        frame_ms = list(app.animator.frame_ms)
    finally:
        app.close()
        if context is not None:
            context.close()
        if playwright is not None:
            playwright.stop()
        server.stop()

    results = {
        "world": args.world,
        "strategy": args.strategy,
        "objective": world.planner.objective,
        "time_budget_s": args.time_budget,
        "browser": browser,
        "machine": f"{platform.machine()}, {platform.python_implementation()} {platform.python_version()}",
        "first_solve_to_frame_s": cold,
        "solve_to_first_frame_s": stats(solve_times),
        "solve_to_first_trajectory_s": stats(solve_first),
        "edit_to_first_trajectory_s": stats(edit_first),
        "browser_click_to_first_frame_s": stats(click_times) if click_times else None,
        "browser_click_to_job_s": stats(click_latency) if click_latency else None,
        "browser_click_solver_s": stats(click_solver) if click_solver else None,
        "edit_to_new_trajectory_s": stats(edit_times),
        "cancel_to_worker_idle_s": stats(cancel_times),
        "browser_mouse_up_to_new_path_received_s": stats(drag_page) if drag_page else None,
        "browser_mouse_up_to_verified_plan_s": stats(drag_server) if drag_server else None,
        "browser_mouse_up_to_edit_committed_s": stats(drag_commit) if drag_commit else None,
        "solver_share_s": {"solve": stats(solve_solver), "edit": stats(edit_solver)},
        "app_overhead_s": stats(
            [
                t - v
                for t, v in zip(solve_times + edit_times, solve_solver + edit_solver, strict=True)
            ]
        ),
        "last_plan_stage_s": {
            k: getattr(metrics, k)
            for k in ("overlap_stage_s", "displacement_stage_s", "verify_s")
            if metrics is not None
        },
        "playback_60_obstacles": {
            "fps": fps,
            "target_fps": 30.0,
            "frame_ms": stats(frame_ms) if frame_ms else {},
        },
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")

    def row(label: str, st: dict[str, float] | None) -> None:
        if st:
            print(f"{label:<44} {st['median']:8.2f} {st['min']:8.2f} {st['max']:8.2f}")

    print(
        f"cdviz editor on {args.world} ({browser}); {world.planner.objective.upper()}, "
        f"strategy {args.strategy}"
        + (f" (budget {args.time_budget:g} s)" if args.strategy == "best" else "")
        + f"; {args.repeats} repeats, warm solver cache"
    )
    print(f"{'measure':<44} {'median':>8} {'min':>8} {'max':>8}")
    print(f"{'first solve (warm-up) -> first frame [s]':<44} {cold:8.2f}")
    row("Solve -> first new trajectory shown [s]", results["solve_to_first_trajectory_s"])
    row("Solve -> final plan's first frame [s]", results["solve_to_first_frame_s"])
    row("click Solve (browser) -> first frame [s]", results["browser_click_to_first_frame_s"])
    row("  of which click -> job queued [s]", results["browser_click_to_job_s"])
    row("  of which solve_fn [s]", results["browser_click_solver_s"])
    row("edit end -> first new trajectory shown [s]", results["edit_to_first_trajectory_s"])
    row("edit end -> final plan shown [s]", results["edit_to_new_trajectory_s"])
    row("cancel (solve running 0.6 s) -> worker idle [s]", results["cancel_to_worker_idle_s"])
    row(
        "mouse-up (browser drag) -> first path in page [s]",
        results["browser_mouse_up_to_new_path_received_s"],
    )
    row(
        "mouse-up (browser drag) -> final plan [s]",
        results["browser_mouse_up_to_verified_plan_s"],
    )
    row(
        "  of which mouse-up -> edit committed [s]", results["browser_mouse_up_to_edit_committed_s"]
    )
    row("  of which solve_fn, Solve runs [s]", results["solver_share_s"]["solve"])
    row("  of which solve_fn, edit runs [s]", results["solver_share_s"]["edit"])
    row("  final frame - solve_fn time [s] (< 0: shown early)", results["app_overhead_s"])
    for key, value in results["last_plan_stage_s"].items():
        print(f"{'  last plan: ' + key + ' [s]':<44} {value:8.2f}")
    row("playback, 60 obstacles: frame cost [ms]", results["playback_60_obstacles"]["frame_ms"])
    print(f"{'playback, 60 obstacles: frames per second':<44} {fps:8.1f}   (target 30)")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
