"""Robot motion models as named CasADi functions with a discrete step.

Each model maps a pose ``x = (x, y, theta)`` and a control ``u`` to the next
pose. ``omni`` and ``unicycle`` are continuous-time models whose step is the
exact flow of a control held for dt (constant body velocities drive a circular
arc, integrated in closed form: no integration error at any speed or dt);
``dct`` is the paper's discrete down-range / cross-range / turn model whose
controls are per-step increments, and between steps moves in a straight line.

The real path between two dense samples is an arc; :meth:`RobotModel.chord_deviation`
bounds how far it strays from the chord (the sagitta), and
:meth:`RobotModel.substeps_for` picks the samples per step that keep that bound
under a margin. Stage 2 and the exact check both grow the swept robot by it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as cs
import numpy as np

from cdviz.tolerances import MAX_SUBSTEPS, MIN_SUBSTEPS, SWEEP_MARGIN
from cdviz.world import LIMIT_NAMES

DEFAULT_LIMITS: dict[str, dict[str, float]] = {
    # The paper: |u|, |v| <= 2.5 m/s, |w| <= 2.5 rad/s.
    "omni": {"u": 2.5, "v": 2.5, "w": 2.5},
    # The paper: [-1.5 m, -1.5 m, -pi] .. [1.5 m, 1.5 m, pi] per step.
    "dct": {"down": 1.5, "cross": 1.5, "turn": math.pi},
    # A Roomba-like differential drive: 0.5 m/s, 4 rad/s.
    "unicycle": {"v": 0.5, "w": 4.0},
}

CONTROL_NAMES: dict[str, tuple[str, ...]] = {
    "omni": ("u [m/s]", "v [m/s]", "w [rad/s]"),
    "dct": ("D [m]", "C [m]", "T [rad]"),
    "unicycle": ("v [m/s]", "w [rad/s]"),
}


@dataclass(frozen=True)
class RobotModel:
    """A discrete-time robot model with box control limits."""

    name: str
    """Model name: one of ``LIMIT_NAMES``."""
    dt: float
    """Step [s] (unused by ``dct``, whose controls are per step)."""
    step: cs.Function
    """``x_next = step(x, u)`` with x (3,), u (nu,)."""
    u_max: tuple[float, ...]
    """Symmetric control bounds: -u_max <= u <= u_max."""

    @property
    def nx(self) -> int:
        return 3

    @property
    def nu(self) -> int:
        return len(self.u_max)

    @property
    def max_step_distance(self) -> float:
        """An upper bound on how far the origin can move in one step [m]."""
        if self.name == "omni":
            return math.hypot(self.u_max[0], self.u_max[1]) * self.dt
        if self.name == "unicycle":
            return self.u_max[0] * self.dt
        return math.hypot(self.u_max[0], self.u_max[1])

    def simulate(self, x0: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Roll the model out from x0 (3,) under controls (T, nu); returns states (T + 1, 3)."""
        controls = np.asarray(controls, dtype=float).reshape(-1, self.nu)
        if len(controls) == 0:
            return np.asarray(x0, dtype=float).reshape(1, 3)
        rollout = self.step.mapaccum(len(controls))
        xs = np.asarray(rollout(np.asarray(x0, dtype=float), controls.T)).T  # (T, 3)
        return np.vstack([np.asarray(x0, dtype=float).reshape(1, 3), xs])

    def chord_deviation(self, controls: np.ndarray, substeps: int) -> np.ndarray:
        """Per dense interval, a bound on how far the body origin strays from the chord
        between the interval's end poses [m] (T * substeps,).

        Under a constant control the origin runs on an arc of radius s / |w| (s: speed);
        over a time tau it leaves the chord by at most the sagitta
        ``s / |w| * (1 - cos(|w| tau / 2)) <= s |w| tau^2 / 8``. ``dct`` moves along
        its chord between steps (zeros).
        """
        controls = np.asarray(controls, dtype=float).reshape(-1, self.nu)
        n = max(int(substeps), 1)
        if self.name == "dct" or len(controls) == 0:
            return np.zeros(len(controls) * n)
        speed = (
            np.hypot(controls[:, 0], controls[:, 1])
            if self.name == "omni"
            else np.abs(controls[:, 0])
        )
        turn = np.abs(controls[:, -1])
        tau = self.dt / n
        bound = speed * turn * tau**2 / 8
        return np.repeat(bound, n)

    def substeps_for(self, controls: np.ndarray, margin: float = SWEEP_MARGIN) -> int:
        """Dense samples per step that keep :meth:`chord_deviation` at most ``margin`` [m].

        At least ``MIN_SUBSTEPS``; at most ``MAX_SUBSTEPS`` (past it the deviation is
        larger than the margin, and the swept robot is grown by what remains).
        """
        controls = np.asarray(controls, dtype=float).reshape(-1, self.nu)
        worst = float(np.max(self.chord_deviation(controls, 1), initial=0.0))
        if worst <= 0.0:
            return MIN_SUBSTEPS
        needed = math.ceil(math.sqrt(worst / margin))  # the bound falls as 1 / substeps^2
        return int(min(max(needed, MIN_SUBSTEPS), MAX_SUBSTEPS))

    def densify(self, states: np.ndarray, controls: np.ndarray, substeps: int = 4) -> np.ndarray:
        """Poses between the states, for checks between samples: (T * substeps + 1, 3).

        ``omni`` and ``unicycle`` follow the exact flow of each step's control (the
        motion the robot really makes); ``dct`` moves along its chord between steps,
        so its poses are interpolated linearly in x, y and theta. The given states are
        kept exactly.
        """
        states = np.asarray(states, dtype=float).reshape(-1, 3)
        controls = np.asarray(controls, dtype=float).reshape(-1, self.nu)
        if len(controls) == 0 or substeps <= 1:
            return states.copy()
        fractions = np.arange(1, substeps) / substeps  # (substeps - 1,)
        if self.name == "dct":
            delta = states[1:] - states[:-1]  # (T, 3)
            inner = states[:-1, None, :] + fractions[None, :, None] * delta[:, None, :]
        else:
            inner = exact_flow(self.name, states[:-1], controls, fractions * self.dt)
        dense = np.concatenate([states[:-1, None, :], inner], axis=1).reshape(-1, 3)
        return np.vstack([dense, states[-1:]])


def continuous_dynamics(name: str) -> cs.Function:
    """The continuous-time model ``xdot = f(x, u)`` of ``omni`` or ``unicycle``.

    ``omni`` is the paper's body-velocity model (x' = u cos th - v sin th,
    y' = u sin th + v cos th, th' = w); ``unicycle`` drives forward at v and turns
    at w. ``dct`` is discrete only and has no continuous form.

    Raises:
        ValueError: for ``dct`` or an unknown name.
    """
    if name not in ("omni", "unicycle"):
        raise ValueError(f"model {name!r} has no continuous form; allowed: omni, unicycle")
    x, u, xdot = _continuous_rhs(name)
    return cs.Function(f"{name}_rhs", [x, u], [xdot], ["x", "u"], ["xdot"])


def _continuous_rhs(name: str) -> tuple[cs.SX, cs.SX, cs.SX]:
    x = cs.SX.sym("x", 3)
    theta = x[2]
    if name == "omni":
        u = cs.SX.sym("u", 3)
        xdot = cs.vertcat(
            u[0] * cs.cos(theta) - u[1] * cs.sin(theta),
            u[0] * cs.sin(theta) + u[1] * cs.cos(theta),
            u[2],
        )
    else:  # unicycle
        u = cs.SX.sym("u", 2)
        xdot = cs.vertcat(u[0] * cs.cos(theta), u[0] * cs.sin(theta), u[1])
    return x, u, xdot


def _arc_factors(a: Any, small: Any, lib: Any) -> tuple[Any, Any]:
    """``sin(a) / a`` and ``(1 - cos(a)) / a``, with their series where |a| is small.

    ``lib`` is numpy or casadi; ``small`` says where the series is used (there the
    exact branch is evaluated at a = 1, so neither branch is ever 0 / 0).
    """
    safe = lib.where(small, 1.0, a) if lib is np else cs.if_else(small, 1.0, a)
    exact_s = lib.sin(safe) / safe
    exact_c = (1.0 - lib.cos(safe)) / safe
    a2 = a * a
    series_s = 1.0 - a2 / 6.0 + a2 * a2 / 120.0
    series_c = a / 2.0 - a * a2 / 24.0 + a * a2 * a2 / 720.0
    if lib is np:
        return np.where(small, series_s, exact_s), np.where(small, series_c, exact_c)
    return cs.if_else(small, series_s, exact_s), cs.if_else(small, series_c, exact_c)


_SERIES_BELOW = 1e-3
"""|w tau| below which the arc factors use their series (error < 1e-16)."""


def exact_flow(name: str, states: np.ndarray, controls: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """Poses after holding each control for each time: (T, len(taus), 3).

    Args:
        name: ``omni`` or ``unicycle``.
        states: start poses (T, 3).
        controls: one control per start pose (T, nu).
        taus: times [s] (F,).
    """
    states = np.asarray(states, dtype=float).reshape(-1, 3)
    controls = np.asarray(controls, dtype=float).reshape(len(states), -1)
    tau = np.asarray(taus, dtype=float)[None, :]  # (1, F)
    if name == "omni":
        u, v, w = controls[:, 0:1], controls[:, 1:2], controls[:, 2:3]  # (T, 1) each
    else:
        u, v, w = controls[:, 0:1], np.zeros((len(states), 1)), controls[:, 1:2]
    a = w * tau  # (T, F) turn over tau
    fs, fc = _arc_factors(a, np.abs(a) < _SERIES_BELOW, np)
    # Body-frame displacement: integral of R(w t) [u, v] dt over [0, tau].
    bx = tau * (fs * u - fc * v)
    by = tau * (fc * u + fs * v)
    theta = states[:, 2:3]
    c, s = np.cos(theta), np.sin(theta)
    out = np.empty((*a.shape, 3))
    out[..., 0] = states[:, 0:1] + c * bx - s * by
    out[..., 1] = states[:, 1:2] + s * bx + c * by
    out[..., 2] = theta + a
    return out


@lru_cache(maxsize=64)
def _exact_step(name: str, dt: float) -> cs.Function:
    """The exact flow of ``omni`` / ``unicycle`` over dt as a CasADi function (see exact_flow)."""
    x = cs.SX.sym("x", 3)
    if name == "omni":
        u = cs.SX.sym("u", 3)
        vx, vy, w = u[0], u[1], u[2]
    else:
        u = cs.SX.sym("u", 2)
        vx, vy, w = u[0], cs.SX(0.0), u[1]
    a = w * dt
    fs, fc = _arc_factors(a, cs.fabs(a) < _SERIES_BELOW, cs)
    bx = dt * (fs * vx - fc * vy)
    by = dt * (fc * vx + fs * vy)
    theta = x[2]
    x_next = x + cs.vertcat(
        cs.cos(theta) * bx - cs.sin(theta) * by,
        cs.sin(theta) * bx + cs.cos(theta) * by,
        a,
    )
    return cs.Function(f"{name}_step", [x, u], [x_next], ["x", "u"], ["x_next"])


def _dct_step() -> cs.Function:
    x = cs.SX.sym("x", 3)
    u = cs.SX.sym("u", 3)  # down-range D, cross-range C, turn T
    down, cross, turn = u[0], u[1], u[2]
    theta = x[2]
    x_next = x + cs.vertcat(
        down * cs.cos(theta + turn / 2) + cross * cs.cos(theta + (turn + math.pi) / 2),
        down * cs.sin(theta + turn / 2) + cross * cs.sin(theta + (turn + math.pi) / 2),
        turn,
    )
    return cs.Function("dct_step", [x, u], [x_next], ["x", "u"], ["x_next"])


def robot_model(
    name: str, dt: float = 0.1, limits: Mapping[str, float] | None = None
) -> RobotModel:
    """Build a robot model.

    Args:
        name: ``omni``, ``dct`` or ``unicycle``.
        dt: step [s], > 0.
        limits: overrides of :data:`DEFAULT_LIMITS` for this model, each > 0.

    Raises:
        ValueError: for an unknown model or limit name, dt <= 0 or a limit <= 0.
    """
    if name not in LIMIT_NAMES:
        raise ValueError(f"unknown robot model {name!r}; allowed: {', '.join(LIMIT_NAMES)}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0 [s], got {dt!r}")
    merged = dict(DEFAULT_LIMITS[name])
    for key, value in (limits or {}).items():
        if key not in merged:
            raise ValueError(f"model {name!r} has no limit {key!r}; allowed: {', '.join(merged)}")
        if not (math.isfinite(float(value)) and float(value) > 0):
            raise ValueError(
                f"limit {key!r} of model {name!r} must be finite and > 0, got {value!r}"
            )
        merged[key] = float(value)
    step = _dct_step() if name == "dct" else _exact_step(name, dt)
    return RobotModel(
        name=name, dt=dt, step=step, u_max=tuple(merged[k] for k in LIMIT_NAMES[name])
    )


__all__ = [
    "CONTROL_NAMES",
    "DEFAULT_LIMITS",
    "LIMIT_NAMES",
    "RobotModel",
    "continuous_dynamics",
    "exact_flow",
    "robot_model",
]
