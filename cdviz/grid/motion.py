"""A grid path as states and controls of the robot's model (what a Plan stores)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from cdviz.errors import CdvizError
from cdviz.geometry import wrap_angle
from cdviz.world import Circle, World

_SAFETY = 1.0 - 1e-6
"""Steps use this fraction of the control limits, so float noise never exceeds them."""

Segment = tuple[str, "np.ndarray | float"]
"""``("move", dxy)`` [m] in the world frame or ``("turn", dtheta)`` [rad]."""


def check_followable(world: World) -> None:
    """Raise a CdvizError when the world's robot cannot follow grid paths as states and
    controls (a non-circular unicycle: grid moves go sideways).

    Call it before a search whose path will become a plan, so that is known at once.
    """
    if world.robot.model == "unicycle" and not isinstance(world.robot.shape, Circle):
        raise CdvizError(
            f"world {world.name!r}: the grid reference moves sideways; a unicycle robot must "
            "be circular to follow it (turning in place does not change a disk's "
            "footprint), this one is a "
            f"{type(world.robot.shape).__name__.lower()}"
        )


def path_motion(
    world: World, path: np.ndarray, dt: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """States and controls of the world's robot model that follow a reference path.

    Collinear straight moves are merged, then every straight move and every turn in
    place is split into steps within the control limits; ``omni`` and ``dct`` move
    sideways as the grid does, a ``unicycle`` (circular robots only) turns in place
    to face each straight move first. The states are simulated from the controls.

    Returns:
        states (T + 1, 3) and controls (T, nu).

    Raises:
        CdvizError: for a non-circular unicycle (its grid moves are not drivable).
    """
    from cdviz.dynamics import robot_model  # loads CasADi: imported on use

    check_followable(world)
    dt = world.planner.dt if dt is None else dt
    model = robot_model(world.robot.model, dt, world.robot.limits)
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    u_max = np.asarray(model.u_max, dtype=float)
    controls: list[np.ndarray] = []
    x = path[0].copy()

    def push(u: np.ndarray, n: int) -> None:
        nonlocal x
        for _ in range(n):
            controls.append(u)
        x = np.asarray(model.simulate(x, np.tile(u, (n, 1))))[-1]

    for kind, value in _segments(path):
        if kind == "turn":
            _turn(model.name, float(value), u_max, dt, push)  # type: ignore[arg-type]
        else:
            _move(model.name, np.asarray(value, dtype=float), float(x[2]), u_max, dt, push)
    if model.name == "unicycle":
        # End at the goal heading like the other models.
        face = wrap_angle(float(path[-1, 2]) - float(x[2]))
        if abs(face) > 1e-12:
            n = max(1, math.ceil(abs(face) / (u_max[1] * dt * _SAFETY)))
            push(np.array([0.0, face / (n * dt)]), n)
    u = np.asarray(controls, dtype=float).reshape(-1, model.nu)
    return model.simulate(path[0], u), u


def _segments(path: np.ndarray) -> list[Segment]:
    """The path's moves and turns in place, collinear consecutive moves merged."""
    segments: list[Segment] = []
    for a, b in zip(path[:-1], path[1:], strict=True):
        dxy = b[:2] - a[:2]
        dth = float(b[2] - a[2])
        if np.hypot(*dxy) > 1e-12:
            prev = np.asarray(segments[-1][1]) if segments and segments[-1][0] == "move" else None
            if (
                prev is not None
                and abs(prev[0] * dxy[1] - prev[1] * dxy[0])
                < 1e-12 * max(1.0, float(np.hypot(*prev)))
                and prev @ dxy > 0
            ):
                segments[-1] = ("move", prev + dxy)
            else:
                segments.append(("move", dxy))
        # The pair's turn comes after its move, merged or not (a smoothed jump is a move
        # then a turn: dropping the turn left the robot a grid heading off from there on).
        if abs(dth) > 1e-12:
            segments.append(("turn", dth))
    return segments


def _turn(
    name: str,
    dth: float,
    u_max: np.ndarray,
    dt: float,
    push: Callable[[np.ndarray, int], None],
) -> None:
    """Steps that turn in place by ``dth`` [rad] within the rate limit."""
    w_max = u_max[2] if name != "unicycle" else u_max[1]
    rate = 1.0 if name == "dct" else dt
    n = max(1, math.ceil(abs(dth) / (w_max * rate * _SAFETY)))
    if name == "unicycle":
        push(np.array([0.0, dth / (n * dt)]), n)
    elif name == "dct":
        push(np.array([0.0, 0.0, dth / n]), n)
    else:
        push(np.array([0.0, 0.0, dth / (n * dt)]), n)


def _move(
    name: str,
    dxy: np.ndarray,
    heading: float,
    u_max: np.ndarray,
    dt: float,
    push: Callable[[np.ndarray, int], None],
) -> None:
    """Steps that translate by ``dxy`` [m] (a unicycle first turns to face it)."""
    if name == "unicycle":
        face = wrap_angle(math.atan2(dxy[1], dxy[0]) - heading)
        if abs(face) > 1e-12:
            n = max(1, math.ceil(abs(face) / (u_max[1] * dt * _SAFETY)))
            push(np.array([0.0, face / (n * dt)]), n)
        dist = float(np.hypot(*dxy))
        n = max(1, math.ceil(dist / (u_max[0] * dt * _SAFETY)))
        push(np.array([dist / (n * dt), 0.0]), n)
        return
    c, sn = math.cos(heading), math.sin(heading)
    body = np.array([c * dxy[0] + sn * dxy[1], -sn * dxy[0] + c * dxy[1]])
    rate = 1.0 if name == "dct" else dt
    n = max(1, math.ceil(float(np.max(np.abs(body) / (u_max[:2] * rate * _SAFETY)))))
    push(np.array([body[0] / (n * rate), body[1] / (n * rate), 0.0]), n)
