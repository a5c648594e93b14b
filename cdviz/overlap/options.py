"""What the overlap stage can be told (:class:`OverlapOptions`) and what it answers
(:class:`OverlapResult`).

The planner's weights (``M_x``, ``M_i``, ...) live in ``PlannerSettings``; these are
the solver's knobs, grouped by what they govern: NLP size (:class:`Budgets`), the
numerical solver (:class:`NlpSolver`), when a run ends without the goal
(:class:`StallRule`), the shape of MCR's cost (:class:`McrCost`) and where the
robot is steered (:class:`Steering`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

STATUSES: tuple[str, ...] = ("reached_goal", "stalled", "step_limit", "cancelled", "solver_failure")
"""Values of :attr:`OverlapResult.status`."""


@dataclass(frozen=True)
class Budgets:
    """How big each MPC step's NLP is, and how many steps a run may take."""

    movable: int = 12
    """K: movable obstacle circles in the NLP; the K nearest to the predicted trajectory."""
    fixed: int = 8
    """Fixed obstacle circles in the NLP (hard constraints), the nearest ones."""
    robot_circles: int | None = None
    """Circles covering the robot; None: ``geometry.default_cover``."""
    interpolation: int | None = None
    """Overlap sample points between consecutive states; None: enough that samples are
    at most one robot-circle diameter apart at full speed (0 for the default omni)."""
    max_steps: int | None = None
    """MPC step limit; None: ``3 * distance / max_step_distance + 50``."""


@dataclass(frozen=True)
class NlpSolver:
    """The numerical solver of each MPC step and where its compiled code is kept."""

    name: str = "fatrop"
    """``fatrop`` (structure-exploiting interior point) or ``ipopt``."""
    compile: bool = True
    """Compile the NLP's functions with gcc and cache the library on disk."""
    cache_dir: str | None = None
    """Where compiled solvers live; None: ``$XDG_CACHE_HOME/cdviz`` or ``~/.cache/cdviz``."""
    max_iter: int = 100
    """Solver iterations per MPC step (a cap: a step that reaches it counts as failed)."""
    max_wall_time: float = 5.0
    """Wall-time cap of one solver call [s] (IPOPT's ``max_wall_time`` and
    ``max_cpu_time``; a normal step takes milliseconds). The bundled fatrop (1.1.8)
    has no time option and ignores iteration callbacks, so for fatrop ``max_iter``
    is the cap; a fatrop step that fails is retried once with IPOPT, which has both."""
    fallback: bool = True
    """Retry a failed fatrop step with IPOPT (same NLP, same parameters): fatrop's
    interior point sometimes stalls from a standing start that IPOPT solves."""
    tol: float = 1e-4
    """Solver tolerance."""


@dataclass(frozen=True)
class StallRule:
    """When a run counts as arrived, and when as stuck."""

    goal_tolerance: float = 0.05
    """The goal is reached when the position is this close [m]."""
    steps: int = 30
    """A run stalls when the best distance to the goal has not improved by
    ``distance`` in this many MPC steps."""
    distance: float = 0.05
    """Progress needed to not stall [m]."""
    max_failures: int = 5
    """Consecutive failed solves after which the run ends with ``solver_failure``."""


@dataclass(frozen=True)
class McrCost:
    """The saturating MCR overlap cost ``eta L / (L + eps)`` and its relaxation."""

    eta: float = 100.0
    """eta of untouched obstacles (0 once touched)."""
    eps: float = 0.05
    """eps of the cost [m]."""
    smooth: float = 0.05
    """Smoothing of max(0, L) [m]."""
    scale: float = 1e-3
    """Multiplies the overlap weight ``M_i * weight * eta^2``: with eta = 100 the
    saturated cost per sample is then ``10 M_i weight``, comparable with the progress
    terms (unscaled, the robot waits much longer in front of every obstacle)."""
    patience: int = 4
    """MPC steps with almost no motion before the untouched weights are relaxed."""
    relax: float = 0.3
    """Factor on the untouched weights per held-up step (reset on a new touch)."""


@dataclass(frozen=True)
class Steering:
    """Where the goal parameter of each MPC step points (see :mod:`.steering`)."""

    guide: bool = True
    """Steer along a grid path around fixed obstacles while they hide the goal."""
    guide_route: tuple[tuple[float, float, float], ...] | None = None
    """A route to follow, start to goal (e.g. ``cdviz.grid.seed_route``: the exact
    MCR path on a grid). The goal parameter of every MPC step is then a carrot point
    ``route_lookahead`` [m] along the route ahead of the robot's progress on it (the
    goal itself near the end); the overlap cost is unchanged, so the robot passes
    where the route passes but still avoids what it can. Replaces the grid guide."""
    route_lookahead: float | None = None
    """How far along ``guide_route`` the carrot is [m]; None: 70 % of the horizon's reach."""
    route_release: tuple[str, ...] = ()
    """MCR with ``guide_route``: movable obstacles the route removes anyway (the
    reference's answer); they cost nothing from the start, as if already touched."""
    mcr_route: bool = True
    """MCR without ``guide_route``: follow a grid path that pays ``mcr_route_penalty``
    per unit of weight for every movable obstacle it enters, so the obstacles' weights
    choose the way through (e.g. two light boxes rather than one heavy cabinet)
    instead of whichever way the robot first headed."""
    mcr_route_penalty: float = 10.0
    """Metres of detour one unit of obstacle weight is worth to ``mcr_route`` [m]."""


FLAT_NAMES: dict[str, tuple[str, str]] = {
    "obstacle_budget": ("budgets", "movable"),
    "fixed_budget": ("budgets", "fixed"),
    "robot_circles": ("budgets", "robot_circles"),
    "interpolation": ("budgets", "interpolation"),
    "max_steps": ("budgets", "max_steps"),
    "solver": ("nlp", "name"),
    "compile": ("nlp", "compile"),
    "cache_dir": ("nlp", "cache_dir"),
    "max_iter": ("nlp", "max_iter"),
    "max_wall_time": ("nlp", "max_wall_time"),
    "fallback": ("nlp", "fallback"),
    "tol": ("nlp", "tol"),
    "goal_tolerance": ("stall", "goal_tolerance"),
    "stall_steps": ("stall", "steps"),
    "stall_distance": ("stall", "distance"),
    "max_failures": ("stall", "max_failures"),
    "mcr_eta": ("mcr", "eta"),
    "mcr_eps": ("mcr", "eps"),
    "mcr_smooth": ("mcr", "smooth"),
    "mcr_scale": ("mcr", "scale"),
    "mcr_patience": ("mcr", "patience"),
    "mcr_relax": ("mcr", "relax"),
    **{name: ("steering", name) for name in (f.name for f in dataclasses.fields(Steering))},
}
"""Short keyword -> (group, field): ``OverlapOptions(mcr_route=False)`` is
``OverlapOptions(steering=Steering(mcr_route=False))``."""


@dataclass(frozen=True, init=False)
class OverlapOptions:
    """Solver knobs of the overlap stage, in groups.

    Set a group whole (``OverlapOptions(budgets=Budgets(movable=4))``) or one knob by
    its short keyword (``OverlapOptions(obstacle_budget=4)``; the keywords are the keys
    of :data:`FLAT_NAMES`). Both work in ``dataclasses.replace`` too.
    """

    budgets: Budgets
    nlp: NlpSolver
    stall: StallRule
    mcr: McrCost
    steering: Steering
    terminal_delta: float
    """Distance from the goal where the terminal term turns from quadratic to linear [m]."""
    fixed_margin: float
    """Clearance kept from fixed obstacle covers and the bounds [m] (footprints of
    circles are slightly circumscribed polygons, and covers touch box corners)."""

    def __init__(
        self,
        budgets: Budgets | None = None,
        nlp: NlpSolver | None = None,
        stall: StallRule | None = None,
        mcr: McrCost | None = None,
        steering: Steering | None = None,
        terminal_delta: float = 1.0,
        fixed_margin: float = 0.005,
        **knobs: Any,
    ) -> None:
        groups: dict[str, Any] = {
            "budgets": budgets or Budgets(),
            "nlp": nlp or NlpSolver(),
            "stall": stall or StallRule(),
            "mcr": mcr or McrCost(),
            "steering": steering or Steering(),
        }
        for keyword, value in knobs.items():
            if keyword not in FLAT_NAMES:
                allowed = ", ".join(
                    sorted([*FLAT_NAMES, *groups, "terminal_delta", "fixed_margin"])
                )
                raise TypeError(f"OverlapOptions has no option {keyword!r}; allowed: {allowed}")
            group, name = FLAT_NAMES[keyword]
            groups[group] = dataclasses.replace(groups[group], **{name: value})
        for group, value in groups.items():
            object.__setattr__(self, group, value)
        object.__setattr__(self, "terminal_delta", terminal_delta)
        object.__setattr__(self, "fixed_margin", fixed_margin)


@dataclass(frozen=True)
class OverlapResult:
    """What the overlap stage found: the executed trajectory and how it overlaps."""

    status: str
    """One of :data:`STATUSES`."""
    message: str
    """One human line, e.g. why it stalled."""
    states: np.ndarray
    """(T + 1, 3) poses x_0 .. x_T; x_0 is the world's start."""
    controls: np.ndarray
    """(T, nu) controls u_0 .. u_{T-1}."""
    obstacle_ids: tuple[str, ...]
    """Movable obstacles, the column order of ``overlaps``."""
    overlaps: np.ndarray
    """(T + 1, n_movable) summed circle-pair depth L per state [m]."""
    touched: tuple[str, ...]
    """Movable obstacles whose depth exceeded TOUCH_DEPTH at a state or midpoint."""
    build_s: float
    """Time building or loading the solver [s] (about 0 when the cache held it)."""
    solve_s: float
    """Time in the MPC loop [s]."""
    step_ms: tuple[float, ...]
    """Wall time of each MPC step [ms]."""
    iterations: int
    """Total solver iterations."""
    failures: int
    """MPC steps whose solve did not converge."""
    objective: str = "mcd"
    """The objective that was minimised."""
    fixed_violations: tuple[str, ...] = ()
    """Fixed obstacles (or ``"bounds"``) that the executed footprints overlap."""
    step_cpu_ms: tuple[float, ...] = ()
    """CPU time of each MPC step [ms] (less sensitive than wall time to a busy machine)."""

    @property
    def reached_goal(self) -> bool:
        return self.status == "reached_goal"

    @property
    def summed_overlap(self) -> float:
        """Sum over states and movable obstacles of the depth L [m]."""
        return float(np.sum(self.overlaps))

    def to_dict(self) -> dict[str, Any]:
        """The result as JSON-ready data."""
        return {
            "status": self.status,
            "message": self.message,
            "objective": self.objective,
            "states": self.states.tolist(),
            "controls": self.controls.tolist(),
            "obstacle_ids": list(self.obstacle_ids),
            "overlaps": self.overlaps.tolist(),
            "touched": list(self.touched),
            "fixed_violations": list(self.fixed_violations),
            "build_s": self.build_s,
            "solve_s": self.solve_s,
            "step_ms": list(self.step_ms),
            "step_cpu_ms": list(self.step_cpu_ms),
            "iterations": self.iterations,
            "failures": self.failures,
        }
