"""``cdviz serve``: start a viser server with the editor on it and run until Ctrl-C."""

from __future__ import annotations

import socket
import time
import webbrowser
from collections.abc import Iterable
from pathlib import Path

import viser

from cdviz.app.app import EditorApp
from cdviz.errors import CdvizError
from cdviz.world import load_world


def _check_port_free(host: str, port: int) -> None:
    if port == 0:
        return
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
        # As a listening server binds (asyncio sets SO_REUSEADDR): sockets of the last
        # run lingering in TIME_WAIT must not make the port look taken for a minute.
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as error:
            raise CdvizError(
                f"port {port} on {host} is taken ({error.strerror}); "
                f"pick another with --port, e.g. --port {port + 1}"
            ) from error


def serve(
    world: str | Path = "abcd",
    host: str = "127.0.0.1",
    port: int = 8080,
    *,
    open_browser: bool = False,
    allow_origins: Iterable[str] = (),
) -> None:
    """Run the editor until interrupted (Ctrl-C).

    Args:
        world: a shipped world's name or a path to a world JSON file.
        host: interface to bind; 127.0.0.1 keeps it local.
        port: TCP port; a clear :class:`CdvizError` if it is taken.
        open_browser: open the URL in the default browser.
        allow_origins: origins besides the editor's own whose pages may connect
            (``"http://lab-pc:8080"`` when served to other machines; ``"*"`` any).

    Raises:
        WorldError: the world cannot be loaded.
        CdvizError: the port is taken.
    """
    loaded = load_world(world)
    _check_port_free(host, port)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    if port != 0 and server.get_port() != port:  # viser moves to the next free port
        server.stop()
        raise CdvizError(f"port {port} on {host} is taken; pick another with --port")
    app = EditorApp(server, loaded, allow_origins=allow_origins, warm_solver=True)
    url = f"http://{host}:{server.get_port()}"
    print(f"cdviz editor on {url}  (world {loaded.name!r}; Ctrl-C stops it)", flush=True)
    if open_browser:
        webbrowser.open(url)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        app.close()
        server.stop()


__all__ = ["serve"]
