"""The editor trusts no client: a websocket Origin check and range checks on every GUI value.

viser 1.1 offers neither, so both hook into the installed viser as it runs:

- :func:`restrict_origins` wraps the ``process_request`` of the websockets server
  viser started, so a handshake whose ``Origin`` is not the editor's own (or one
  allowed with ``cdviz serve --allow-origin``) gets HTTP 403 before any message is
  read. A web page the user visits cannot drive an editor on their machine.
- :func:`guard_gui_updates` puts a check in front of viser's handler of
  ``GuiUpdateMessage``: a value outside its widget's range or options, of the
  wrong type, for a disabled widget, or for a property other than ``value`` is
  refused before viser stores or broadcasts it; the sender's widget is put back
  and the sender is told why.

Both touch private viser attributes (named in one place each); a viser upgrade
that moves them makes :func:`restrict_origins` raise at start-up rather than run
unguarded.
"""

from __future__ import annotations

import gc
import http
import inspect
import math
from collections.abc import Callable, Iterable
from typing import Any

import viser
from viser import _messages

LOCAL_HOSTS = ("127.0.0.1", "localhost", "[::1]")
"""Host names a local browser may use to reach the editor."""

Refusal = Callable[[int, str, str], None]
"""``on_refused(client_id, widget_label, reason)``: told about each refused GUI value."""


# ---------------------------------------------------------------------- origins


def allowed_origins(host: str, port: int, extra: Iterable[str] = ()) -> frozenset[str]:
    """The Origins whose pages may open the editor's websocket.

    Args:
        host: the interface the server binds.
        port: the port it listens on.
        extra: further origins (``"http://lab-pc:8080"``), or ``"*"`` for any.
    """
    hosts = set(LOCAL_HOSTS)
    if host not in ("", "0.0.0.0", "::"):
        hosts.add(f"[{host}]" if ":" in host else host)
    origins = {f"http://{h}:{port}" for h in hosts}
    origins |= {o.rstrip("/") for o in extra}
    return frozenset(origins)


def origin_refusal(origin: str | None, allowed: frozenset[str]) -> str | None:
    """Why a websocket handshake with this Origin header is refused, None when allowed.

    A missing Origin is allowed: browsers always send one on websocket handshakes,
    so only non-browser clients (scripts on this machine) omit it.
    """
    if origin is None or "*" in allowed or origin.rstrip("/") in allowed:
        return None
    return (
        f"origin {origin!r} may not connect to this cdviz editor; allowed: "
        f"{', '.join(sorted(allowed))} (cdviz serve --allow-origin ORIGIN adds one)"
    )


def _websockets_server(server: viser.ViserServer) -> Any:
    """The ``websockets`` Server object viser runs on ``server``'s port.

    viser keeps it in a local variable of its event-loop thread, so it is found
    among live objects, by the port its socket is bound to.
    """
    from websockets.asyncio.server import Server

    port = server.get_port()
    for obj in gc.get_objects():
        if isinstance(obj, Server):
            sockets = getattr(getattr(obj, "server", None), "sockets", None) or ()
            if any(s.getsockname()[1] == port for s in sockets):
                return obj
    raise RuntimeError(
        f"cdviz: cannot find viser's websocket server on port {port}; this viser "
        f"version ({viser.__version__}) is not supported by cdviz.app.guard"
    )


def restrict_origins(server: viser.ViserServer, allowed: frozenset[str]) -> None:
    """Refuse (HTTP 403) websocket handshakes from pages of other origins.

    Raises:
        RuntimeError: viser's websocket server could not be found (the check
            would not run, so the editor must not start).
    """
    ws_server = _websockets_server(server)
    inner = ws_server.process_request

    async def process_request(connection: Any, request: Any) -> Any:
        if request.headers.get("Upgrade", "").lower() == "websocket":
            reason = origin_refusal(request.headers.get("Origin"), allowed)
            if reason is not None:
                return connection.respond(http.HTTPStatus.FORBIDDEN, reason + "\n")
        if inner is None:
            return None
        response = inner(connection, request)
        return await response if inspect.isawaitable(response) else response

    ws_server.process_request = process_request


# ---------------------------------------------------------------------- GUI values


def _number(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    number = float(value)
    return number if math.isfinite(number) else None


def value_refusal(handle: Any, value: object) -> str | None:
    """Why ``value`` may not become ``handle``'s value, None when it may.

    Unknown widget kinds refuse everything: the editor only builds the kinds below.
    """
    if getattr(handle, "disabled", False):
        return "the widget is disabled"
    if isinstance(handle, viser.GuiButtonHandle):
        return None if isinstance(value, bool) else f"a button sends true/false, not {value!r}"
    if isinstance(handle, viser.GuiCheckboxHandle):
        return None if isinstance(value, bool) else f"expected true or false, found {value!r}"
    if isinstance(handle, (viser.GuiDropdownHandle, viser.GuiButtonGroupHandle)):
        options = tuple(handle.options)
        if isinstance(value, str) and value in options:
            return None
        return f"found {value!r}; allowed: {', '.join(map(repr, options))}"
    if isinstance(handle, (viser.GuiSliderHandle, viser.GuiNumberHandle)):
        number = _number(value)
        if number is None:
            return f"expected a finite number, found {value!r}"
        low, high = handle.min, handle.max
        if (low is not None and number < low) or (high is not None and number > high):
            return f"found {number:g}; allowed: {low} to {high}"
        if isinstance(handle.value, int) and number != round(number):
            return f"expected a whole number, found {number:g}"
        return None
    if isinstance(handle, viser.GuiVector2Handle):
        numbers = [_number(v) for v in value] if isinstance(value, (list, tuple)) else []
        if len(numbers) != 2 or any(n is None for n in numbers):
            return f"expected two finite numbers, found {value!r}"
        lows, highs = handle.min or (None, None), handle.max or (None, None)
        for n, low, high in zip(numbers, lows, highs, strict=True):
            assert n is not None
            if (low is not None and n < low) or (high is not None and n > high):
                return f"found {n:g}; allowed: {low} to {high}"
        return None
    return f"{type(handle).__name__} accepts no values from a browser"


def guard_gui_updates(server: viser.ViserServer, on_refused: Refusal | None = None) -> None:
    """Check every incoming GUI update before viser applies and broadcasts it.

    Args:
        server: the editor's server (its GUI must be built or built later; the
            check looks widgets up when a message arrives).
        on_refused: told ``(client_id, label, reason)`` of each refused update.
    """
    gui = server.gui
    infra = server._websock_server
    handlers: list[Any] = infra._incoming_handlers[_messages.GuiUpdateMessage]
    inner: Any = gui._handle_gui_updates  # viser's own handler, replaced by the guarded one

    async def guarded(client_id: Any, message: _messages.GuiUpdateMessage) -> None:
        handle = gui._gui_input_handle_from_uuid.get(message.uuid)
        if handle is None:
            return  # viser ignores unknown widgets too
        updates = message.updates if isinstance(message.updates, dict) else {}
        reason = None
        if set(updates) != {"value"}:
            reason = f"only a value may be set, not {sorted(map(str, updates)) or 'nothing'}"
        else:
            reason = value_refusal(handle, updates["value"])
        if reason is None:
            await inner(client_id, message)
            return
        label = str(getattr(handle, "label", "") or message.uuid)
        client = server.get_clients().get(client_id)
        if client is not None and not isinstance(handle, viser.GuiButtonHandle):
            # Put the sender's widget back on the server's value (the others never saw it).
            client._websock_connection.queue_message(
                _messages.GuiUpdateMessage(message.uuid, {"value": handle.value})
            )
        if on_refused is not None:
            on_refused(client_id, label, reason)

    handlers[handlers.index(inner)] = guarded


def guard_uploads(
    server: viser.ViserServer, max_bytes: int, on_refused: Refusal | None = None
) -> None:
    """Bound what an upload may hold in memory before the editor ever reads it.

    viser buffers every declared part of an upload until it is complete; a client
    could declare gigabytes. A start message declaring more than ``max_bytes`` (or
    more parts than bytes) is dropped, and so is any part that would carry the
    transfer past its declared size.
    """
    gui = server.gui
    infra = server._websock_server
    starts: list[Any] = infra._incoming_handlers[_messages.FileTransferStartUpload]
    parts: list[Any] = infra._incoming_handlers[_messages.FileTransferPart]
    start_inner: Any = gui._handle_file_transfer_start
    part_inner: Any = gui._handle_file_transfer_part

    def start(client_id: Any, message: _messages.FileTransferStartUpload) -> None:
        size, count = message.size_bytes, message.part_count
        if not (0 <= size <= max_bytes and 0 <= count <= max(size, 1)):
            if on_refused is not None:
                on_refused(
                    client_id,
                    str(message.filename)[:80],
                    f"an upload of {size} bytes in {count} parts; uploads are capped at "
                    f"{max_bytes} bytes",
                )
            return
        start_inner(client_id, message)

    def part(client_id: Any, message: _messages.FileTransferPart) -> None:
        state = gui._current_file_upload_states.get(message.transfer_uuid)
        if state is None:
            return
        if state["transferred_bytes"] + len(message.content) > state["total_bytes"]:
            return  # more than was declared: never buffered
        part_inner(client_id, message)

    starts[starts.index(start_inner)] = start
    parts[parts.index(part_inner)] = part


__all__ = [
    "guard_uploads",
    "allowed_origins",
    "guard_gui_updates",
    "origin_refusal",
    "restrict_origins",
    "value_refusal",
]
