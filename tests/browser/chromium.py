"""Drive the editor in Debian's headless Chromium: for the browser tests and benchmarks/app.py.

Playwright cannot download its own browser here, so it is pointed at Debian's
``chromium``. Playwright comes with the ``test`` extra; only callers that have it
import this module.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from typing import Any

import numpy as np

CHROMIUM_ARGS: tuple[str, ...] = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    # Without these Chromium floods a closed network with refused connections.
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
"""Flags that make Chromium start quickly and quietly with software WebGL."""


def find_chromium() -> str | None:
    """Path of Debian's Chromium, or None when it is not installed."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


def launch_chromium(
    playwright: Any,
    viewport: dict[str, int],
    *,
    executable: str | None = None,
    accept_downloads: bool = False,
) -> Any:
    """A persistent headless Chromium context (a fresh profile in a temp dir)."""
    return playwright.chromium.launch_persistent_context(
        tempfile.mkdtemp(prefix="cdviz-chromium-"),
        executable_path=executable or find_chromium(),
        headless=True,
        args=list(CHROMIUM_ARGS),
        viewport=viewport,
        accept_downloads=accept_downloads,
    )


def close_webgl_notice(page: Any, timeout_ms: float = 3000) -> None:
    """Close viser's "Software WebGL rendering detected" notice, if it shows up."""
    notice = page.locator(".mantine-Notification-root", has_text="Software WebGL")
    try:
        notice.first.wait_for(timeout=timeout_ms)
        notice.first.locator("button").first.click()
    except Exception:  # the notice did not appear (a real GPU); nothing to close
        pass


def project(page: Any, camera: Any, point: tuple[float, float, float]) -> tuple[float, float]:
    """Page pixels of a world point seen by a viser client's camera (wxyz: OpenCV axes)."""
    w, x, y, z = camera.wxyz
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    p = rotation.T @ (np.asarray(point, dtype=float) - np.asarray(camera.position))
    box = page.locator("canvas").first.bounding_box()
    fy = (box["height"] / 2) / math.tan(camera.fov / 2)
    return (
        box["x"] + box["width"] / 2 + fy * p[0] / p[2],
        box["y"] + box["height"] / 2 + fy * p[1] / p[2],
    )
