"""Camera poses that make a world fill the canvas left of the GUI panel. Pure math; no viser.

The camera looks at the world's centre from the -y side, tilted from vertical by
``tilt`` (35 degrees for the 3D look, about 0 for the top-down view of this planar
problem). Its distance is the smallest at which all four corners of the bounds,
projected through the pinhole camera, fall inside ``FILL`` of the free canvas.
"""

from __future__ import annotations

import math

import numpy as np

FILL = 0.9
"""Share of the free canvas (width and height) the world's bounds may use."""
TILT_3D = math.radians(35.0)
"""Tilt of the default 3D view from vertical [rad]."""
TILT_TOP = math.radians(0.5)
"""Tilt of the top-down view [rad] (not 0: a camera looking along its up axis is undefined)."""

Vec3 = tuple[float, float, float]


def _project(point: np.ndarray, eye: np.ndarray, aim: np.ndarray, f: float) -> tuple[float, float]:
    """Pixel offsets (right, down) from the image centre of a world point."""
    forward = (aim - eye) / np.linalg.norm(aim - eye)
    right = np.cross(forward, np.array([0.0, 0.0, 1.0]))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rel = point - eye
    depth = float(rel @ forward)
    return f * float(rel @ right) / depth, f * float(rel @ down) / depth


def camera_pose(
    bounds: tuple[float, float, float, float],
    width_px: int,
    height_px: int,
    fov: float,
    panel_px: int,
    tilt: float = TILT_3D,
) -> tuple[Vec3, Vec3]:
    """(look_at, position) of a camera that shows ``bounds`` filling the free canvas.

    Args:
        bounds: (xmin, ymin, xmax, ymax) [m].
        width_px, height_px: the canvas size [px].
        fov: vertical field of view [rad].
        panel_px: width of the GUI panel over the canvas's right side [px].
        tilt: angle of the view from vertical [rad].
    """
    xmin, ymin, xmax, ymax = bounds
    width_px, height_px = max(width_px, 1), max(height_px, 1)
    free_px = max(0.35 * width_px, width_px - panel_px)
    f = (height_px / 2) / math.tan(fov / 2)
    centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0])
    corners = [np.array([x, y, 0.0]) for x in (xmin, xmax) for y in (ymin, ymax)]
    offset = np.array([0.0, -math.sin(tilt), math.cos(tilt)])
    # Aim right of the centre so the world's middle sits in the middle of the free part.
    shift_px = (width_px - free_px) / 2

    def fits(d: float) -> tuple[bool, np.ndarray]:
        aim = centre + np.array([shift_px * d / f, 0.0, 0.0])
        eye = aim + d * offset
        us, vs = zip(*(_project(c, eye, aim, f) for c in corners), strict=True)
        ok = (
            max(abs(u + shift_px) for u in us) <= FILL * free_px / 2
            and max(abs(v) for v in vs) <= FILL * height_px / 2
        )
        return ok, aim

    low, high = 0.1, 10.0 * max(xmax - xmin, ymax - ymin, 1.0) + 1.0
    for _ in range(50):
        mid = (low + high) / 2
        if fits(mid)[0]:
            high = mid
        else:
            low = mid
    aim = fits(high)[1]
    eye = aim + high * offset
    return (
        (float(aim[0]), float(aim[1]), float(aim[2])),
        (float(eye[0]), float(eye[1]), float(eye[2])),
    )


__all__ = ["FILL", "TILT_3D", "TILT_TOP", "camera_pose"]
