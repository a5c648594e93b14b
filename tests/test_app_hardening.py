"""The editor's server trusts no client: forged GUI values and foreign origins, on a real server.

A raw websocket client (the ``websockets`` library, as any local program or web
page could) talks viser's own protocol to a real :class:`EditorApp`.
"""

from __future__ import annotations

import time

import msgspec
import pytest
import viser
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from cdviz.app import EditorApp
from cdviz.app.guard import allowed_origins, origin_refusal, value_refusal
from cdviz.app.panels import DEFAULT_TIME_BUDGET_S
from cdviz.world import dumps_world, load_world


@pytest.fixture
def editor():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = EditorApp(server, load_world("tutorial"))
    yield app
    app.close()
    server.stop()


def _ws(app: EditorApp, origin: str | None):
    return connect(
        f"ws://127.0.0.1:{app.server.get_port()}",
        subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
        origin=origin,  # type: ignore[arg-type]
        open_timeout=10,
    )


def _send(ws, message: dict) -> None:
    ws.send(msgspec.msgpack.encode(message))


def _camera(ws) -> None:
    """The first camera message makes viser treat the connection as a client."""
    _send(
        ws,
        {
            "type": "ViewerCameraMessage",
            "wxyz": [1.0, 0.0, 0.0, 0.0],
            "position": [5.0, -5.0, 8.0],
            "fov": 1.0,
            "near": 0.01,
            "far": 1000.0,
            "image_height": 600,
            "image_width": 800,
            "look_at": [5.0, 0.0, 0.0],
            "up_direction": [0.0, 0.0, 1.0],
        },
    )


def _update(ws, handle, value) -> None:
    _send(ws, {"type": "GuiUpdateMessage", "uuid": handle._impl.uuid, "updates": {"value": value}})


def _wait(predicate, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def test_forged_gui_values_are_refused_and_valid_ones_pass(editor):
    """A Strategy value that is no option (the old "Best (default)" label too), a Time
    budget out of range, a Horizon of -2**63, NaN or a string for M_i, a value for a
    hidden-field property: none changes the server, Solve still starts; a valid Horizon and
    a valid Strategy from the same client do arrive (so the check is not a wall)."""
    app = editor
    panel = app.solve_panel
    with _ws(app, origin=f"http://127.0.0.1:{app.server.get_port()}") as ws:
        _camera(ws)
        assert _wait(lambda: len(app.server.get_clients()) == 1)
        before = (panel.strategy.value, panel.horizon.value, panel.m_i.value)
        _update(ws, panel.strategy, "Best (default)")
        _update(ws, panel.horizon, -9223372036854775808)
        _update(ws, panel.m_i, float("nan"))
        _update(ws, panel.m_i, "0.7")
        _update(ws, panel.dt, 50.0)  # above its max of 1.0
        _update(ws, panel.time_budget, 1.0e9)  # above its max of 120 s
        _update(ws, panel.time_budget, -1.0)
        _update(ws, panel.strategy, "evil")
        _update(ws, app.edit_panel.motion, "teleport")
        _update(ws, app.edit_panel.robot_kind, "hexagon")  # not a shape kind
        _send(
            ws,
            {
                "type": "GuiUpdateMessage",
                "uuid": panel.horizon._impl.uuid,
                "updates": {"max": 10**9},
            },
        )
        _update(ws, panel.horizon, 30)  # valid: must arrive
        assert _wait(lambda: app.state.world.planner.horizon == 30), "a valid value was lost"
        assert panel.strategy.value == "best"  # neither forged strategy got through
        _update(ws, panel.strategy, "mcr-route")  # one of the planner's: must arrive
        assert _wait(lambda: panel.strategy.value == "mcr-route"), "a valid strategy was lost"
        _update(ws, panel.strategy, "best")
        assert _wait(lambda: panel.strategy.value == "best")
    assert (panel.strategy.value, panel.m_i.value) == (before[0], before[2]) == ("best", 0.5)
    assert panel.time_budget.value == DEFAULT_TIME_BUDGET_S
    assert app.state.world.robot.shape == load_world("tutorial").robot.shape
    assert panel.horizon.max == 100
    assert app.state.world.planner.dt == load_world("tutorial").planner.dt
    assert "Horizon: only a value may be set" in app.last_error
    job = app.request_solve()
    assert job.strategy == "best" and job.settings.horizon == 30
    app.worker.cancel()


def test_a_forged_value_is_not_broadcast_to_other_clients(editor):
    """The refused value never enters viser's broadcast buffer (what late joiners replay)."""
    app = editor
    panel = app.solve_panel
    with _ws(app, origin=None) as ws:
        _camera(ws)
        assert _wait(lambda: len(app.server.get_clients()) == 1)
        _update(ws, panel.horizon, -9223372036854775808)
        _update(ws, panel.horizon, 40)
        assert _wait(lambda: app.state.world.planner.horizon == 40)
    buffer = app.server._websock_server._broadcast_buffer
    values = [
        getattr(m, "updates", {}).get("value")
        for m in list(buffer.message_from_id.values())
        if getattr(m, "uuid", None) == panel.horizon._impl.uuid
    ]
    assert -9223372036854775808 not in values


def test_cross_origin_websocket_is_refused(editor):
    """A page on another origin gets HTTP 403 at the handshake; the editor's own origin and
    a non-browser client (no Origin header) connect."""
    app = editor
    with pytest.raises(InvalidStatus) as refused:
        _ws(app, origin="http://evil.example")
    assert refused.value.response.status_code == 403
    assert b"--allow-origin" in refused.value.response.body
    port = app.server.get_port()
    for origin in (f"http://127.0.0.1:{port}", f"http://localhost:{port}", None):
        with _ws(app, origin=origin):
            pass


def test_allow_origin_admits_a_named_origin():
    """``allow_origins`` (cdviz serve --allow-origin) lets a remote page's origin connect."""
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = EditorApp(server, load_world("tutorial"), allow_origins=["http://lab-pc:9000"])
    try:
        with _ws(app, origin="http://lab-pc:9000"):
            pass
        with pytest.raises(InvalidStatus):
            _ws(app, origin="http://lab-pc:9001")
    finally:
        app.close()
        server.stop()


def test_origin_and_value_rules():
    """The pure rules: which origins pass, which widget values pass."""
    allowed = allowed_origins("127.0.0.1", 8080, ["http://lab:1/"])
    assert origin_refusal("http://localhost:8080", allowed) is None
    assert origin_refusal("http://lab:1", allowed) is None
    assert "evil" in (origin_refusal("http://evil.example:8080", allowed) or "")
    # DNS rebinding: a foreign name on the right port is still foreign.
    assert origin_refusal("http://attacker.test:8080", allowed) is not None
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        slider = server.gui.add_slider("s", min=2, max=100, step=1, initial_value=20)
        assert value_refusal(slider, 50) is None
        assert value_refusal(slider, 1) is not None
        assert value_refusal(slider, 20.5) is not None  # a whole-number widget
        assert value_refusal(slider, True) is not None
        assert value_refusal(slider, float("inf")) is not None
        drop = server.gui.add_dropdown("d", ("a", "b"))
        assert value_refusal(drop, "b") is None and value_refusal(drop, "c") is not None
        box = server.gui.add_checkbox("c", initial_value=False, disabled=True)
        assert value_refusal(box, True) == "the widget is disabled"
    finally:
        server.stop()


def test_a_forged_oversized_upload_is_never_buffered(editor):
    """An upload declaring 1 GB is dropped at its start message (told why); parts past a
    small upload's declared size are never buffered; a proper upload still imports."""
    app = editor
    uuid = app.files.import_world._impl.uuid
    states = app.server.gui._current_file_upload_states
    with _ws(app, origin=None) as ws:
        _camera(ws)
        assert _wait(lambda: len(app.server.get_clients()) == 1)
        start = {
            "type": "FileTransferStartUpload",
            "source_component_uuid": uuid,
            "filename": "huge.json",
            "mime_type": "application/json",
        }
        _send(ws, {**start, "transfer_uuid": "t-huge", "part_count": 2000, "size_bytes": 10**9})
        assert _wait(lambda: "capped" in app.last_error)
        assert "t-huge" not in states
        _send(ws, {**start, "transfer_uuid": "t-small", "part_count": 2, "size_bytes": 10})
        assert _wait(lambda: "t-small" in states)
        part = {
            "type": "FileTransferPart",
            "source_component_uuid": uuid,
            "transfer_uuid": "t-small",
        }
        _send(ws, {**part, "part_index": 0, "content": b"x" * 10_000})
        time.sleep(0.3)
        assert states["t-small"]["transferred_bytes"] == 0
        data = dumps_world(load_world("tutorial")).replace('"tutorial"', '"sent"', 1).encode()
        _send(ws, {**start, "transfer_uuid": "t-ok", "part_count": 1, "size_bytes": len(data)})
        _send(ws, {**part, "transfer_uuid": "t-ok", "part_index": 0, "content": data})
        assert _wait(lambda: app.state.world.name == "sent"), app.last_error


def test_a_forged_gizmo_pose_is_refused_by_validation(editor):
    """A drag of the obstacle gizmo to a NaN or huge pose, sent as raw messages, changes
    nothing and says why; a sane forged pose is an ordinary edit."""
    app = editor
    oid = app.state.world.movable[0].id
    app.editor.select(oid)
    name = "/gizmos/obstacle"
    with _ws(app, origin=None) as ws:
        _camera(ws)
        assert _wait(lambda: len(app.server.get_clients()) == 1)
        for position, reason in (([float("nan"), 0.0, 0.3], "finite"), ([1e300, 0.0, 0.3], "<=")):
            _send(ws, {"type": "TransformControlsDragStartMessage", "name": name})
            _send(
                ws,
                {
                    "type": "TransformControlsUpdateMessage",
                    "name": name,
                    "wxyz": [1.0, 0.0, 0.0, 0.0],
                    "position": position,
                },
            )
            _send(ws, {"type": "TransformControlsDragEndMessage", "name": name})
            assert _wait(lambda reason=reason: reason in app.last_error), app.last_error
            assert app.state.revision == 0
        x, y, _ = app.state.world.obstacle(oid).pose
        _send(ws, {"type": "TransformControlsDragStartMessage", "name": name})
        _send(
            ws,
            {
                "type": "TransformControlsUpdateMessage",
                "name": name,
                "wxyz": [1.0, 0.0, 0.0, 0.0],
                "position": [x, y + 0.1, 0.3],
            },
        )
        _send(ws, {"type": "TransformControlsDragEndMessage", "name": name})
        assert _wait(lambda: app.state.revision == 1)
    assert app.state.world.obstacle(oid).pose[1] == pytest.approx(y + 0.1)
