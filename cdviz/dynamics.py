"""Robot motion models as named CasADi functions with a discrete step.

Each model maps a pose ``x = (x, y, theta)`` and a control ``u`` to the next
pose. ``omni`` and ``unicycle`` are continuous-time models integrated with one
RK4 step of length dt; ``dct`` is the paper's discrete down-range /
cross-range / turn model whose controls are per-step increments.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache

import casadi as cs
import numpy as np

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

    def densify(self, states: np.ndarray, controls: np.ndarray, substeps: int = 4) -> np.ndarray:
        """Poses between the states, for checks between samples: (T * substeps + 1, 3).

        ``omni`` and ``unicycle`` integrate the same constant control over each
        step in ``substeps`` RK4 pieces (the motion the robot really makes);
        ``dct`` has no motion between steps, so its poses are interpolated
        linearly in x, y and theta. The given states are kept exactly.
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
            piece = _rk4_step(self.name, self.dt / substeps).mapaccum(substeps - 1)
            inner = np.stack(
                [
                    np.asarray(piece(x, np.tile(u[:, None], (1, substeps - 1)))).T
                    for x, u in zip(states[:-1], controls, strict=True)
                ]
            )  # (T, substeps - 1, 3)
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


@lru_cache(maxsize=64)
def _rk4_step(name: str, dt: float) -> cs.Function:
    x, u, xdot = _continuous_rhs(name)
    f = cs.Function(f"{name}_rhs", [x, u], [xdot])
    k1 = f(x, u)
    k2 = f(x + dt / 2 * k1, u)
    k3 = f(x + dt / 2 * k2, u)
    k4 = f(x + dt * k3, u)
    x_next = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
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
    step = _dct_step() if name == "dct" else _rk4_step(name, dt)
    return RobotModel(
        name=name, dt=dt, step=step, u_max=tuple(merged[k] for k in LIMIT_NAMES[name])
    )


__all__ = [
    "CONTROL_NAMES",
    "DEFAULT_LIMITS",
    "LIMIT_NAMES",
    "RobotModel",
    "continuous_dynamics",
    "robot_model",
]
