"""Stage 1: a receding-horizon NMPC that drives the robot through movable obstacles.

At each MPC step the robot plans ``L`` steps ahead (the paper's look-ahead) by
solving one nonlinear program, executes the first control and plans again from
the new state. The program minimises

    sum_{l=1..L} [ M_x * s_1(|p_l - p_g|)                         (state term)
                   + sum_{a, j} M_i * w_j * h(L_aj(x_l))^2        (overlap term)
                   + M_u * |u_{l-1} / u_max|^2 ]                  (control term)
    + M_g * (2 delta s_delta(|p_L - p_g|)
             + 0.1 * 2 (1 - cos(theta_L - theta_g)))              (terminal term)

where ``p`` is the robot's position, ``s_delta(d) = sqrt(d^2 + delta^2) - delta``
(about ``d^2 / (2 delta)`` within ``delta`` of the goal, ``d - delta`` beyond),
``L_aj`` is the overlap depth ``(r_a + r_j) - |c_a - c_j|`` (clipped at 0) of
robot circle ``a`` and obstacle circle ``j``, and ``w_j`` is the obstacle's
``weight``. The control term is normalised by the model's limits so that
``M_u`` means the same for every model.

**The state term.** The paper writes ``||x||^2_{M_x}``, which taken literally
pulls the robot towards the world origin. We read it as the distance to the goal
along the horizon: it rewards progress at every look-ahead step, not only at
the end. A squared distance would grow with the square of the distance and
drown the overlap term far from the goal, so the term is the smooth distance
``s_1``: linear far away (a constant pull per metre, so a sideways detour
costs little), quadratic within about a metre of the goal.

**The terminal term.** The paper's ``M_g |x_L - x_g|^2``, except that beyond
``delta`` (``OverlapOptions.terminal_delta``, 1 m) it grows linearly (a
pseudo-Huber): a quadratic alone pulls weakly when close and the robot stalls
in front of obstacles (``SOLVER_NOTES.md``), and far away it would pull the
horizon's end straight at the goal through everything. The linear part keeps a
pull of ``2 M_g delta`` per metre at any distance. A stall detector still ends
a run that makes no progress (status ``"stalled"``).

**The overlap term.** ``mcd``: ``h(L) = L``. ``mcr``: ``h(L) = eta L / (L + eps)``
with ``eta`` = 100 for obstacles the executed trajectory has not touched and 0
once it has; ``eta`` is updated between MPC steps. ``shortest``: no overlap
term (the paper's baseline). MCR's cost is a cliff at contact, so three things
make it solvable by Newton's method: ``max(0, L)`` is smoothed (by
``OverlapOptions.mcr_smooth``, 5 cm), the weight ``M_i * weight * eta^2`` is
scaled by ``mcr_scale`` (1e-3: a saturated sample then costs ``10 M_i weight``,
comparable with the progress terms), and when the robot is held up in front of
untouched obstacles (it moved less than 10 % of its top speed over
``mcr_patience`` steps) their weights are multiplied by ``mcr_relax`` each step
until it breaks through the one cheapest to cross; the weights reset as soon as
a new obstacle is touched. Without the relaxation a blocked MCR robot either
waits forever or (unscaled) the solver fails at most steps.

Overlap is evaluated at each predicted state and at ``interpolation`` points
between consecutive states (linear in x, y, theta), so a model that moves far
in one step (``dct``) cannot jump over an obstacle. Only the ``K`` obstacle
circles nearest to the previous predicted trajectory enter the NLP.

**Fixed obstacles and bounds** are hard constraints on the circle covers
(``|c_a - c_j| >= r_a + r_j``; robot circles inside the bounds), at the same
sample points. Because covers are conservative, a start whose footprint is free
may still overlap a fixed obstacle's cover; the constraint is then relaxed to
"no deeper than now", so it tightens as the robot moves away. Between two
samples a straight chord can cut into a circle, so the clearance kept is
``fixed_margin`` plus that sagitta at full speed. When a plan runs into a fixed
circle that culling left out, the circle is added and the step solved again.
After the run the executed footprints (densified) are checked against the fixed
obstacles and bounds with shapely; a violation gives status ``"solver_failure"``
with a message naming the obstacle. A way blocked by fixed obstacles ends as
``"stalled"`` (or ``"step_limit"``), with a message saying where.

**Dead ends.** Drawn straight at the goal, the robot can get stuck in front of a
fixed wall whose door is off to the side. Once a run makes no progress for half
the stall window with fixed obstacles about, the goal parameter becomes a point
along a grid path around the fixed obstacles (Dijkstra from the goal, computed
once per run; see ``_Guide``) while they hide the goal; movable obstacles are
left to the overlap term.

**MCR's way through, weighed on the whole world.** The MPC sees only its
horizon, so on its own it keeps whichever way it first headed (on two-rooms the
box-limit speed-up of a diagonal heading drifts it towards the doorway, and it
crossed the heavy cabinet whatever the weights). So MCR first finds a grid path
(the guide's grid, ``_Guide.weighted_route``) that pays ``mcr_route_penalty``
metres per unit of weight for every movable obstacle it enters, follows a
carrot point along it (``_Route``) and does not avoid the obstacles the path
enters; the overlap cost still keeps it off every other one. Per-obstacle
weights so choose the way: two light boxes rather than one heavy cabinet, the
one cabinet when all weigh the same (the paper's discussion). ``mcr_route=False``
is the paper's plain MPC.

**Seeding with a given route.** ``OverlapOptions(guide_route=...)`` replaces that
path with one from outside, typically the exact MCR route on a grid
(``cdviz.reference.seed_route``; ``cdviz.plan.solve(..., seed="mcr-exact")``), and
``route_release`` names the obstacles it removes. With a route, progress along
it counts against stalling, so a route may lead away from the goal for a while.

**Build once, solve many.** The NLP depends only on a :class:`SolverStructure`
(robot model and dt, robot cover, horizon, obstacle budgets, interpolation,
solver); everything that changes between MPC steps or edits (start, goal,
weights, the ``K`` nearest obstacle circles, ``eta``, bounds) is a parameter.
Solvers are cached in-process, and when ``OverlapOptions.compile`` is set the
NLP's functions are compiled with gcc into a shared library under the user's
cache directory (``$XDG_CACHE_HOME/cdviz`` or ``~/.cache/cdviz``), keyed by a hash
of the structure, the casadi version and this module's source.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
import shutil
import subprocess
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as cs
import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from cdviz.cancel import CancelToken
from cdviz.dynamics import RobotModel, robot_model
from cdviz.geometry import (
    CircleCover,
    circle_cover,
    default_cover,
    footprint,
    pair_depths,
    tight_cover,
)
from cdviz.tolerances import TOUCH_DEPTH
from cdviz.world import Objective, PlannerSettings, Shape, World

STATUSES: tuple[str, ...] = ("reached_goal", "stalled", "step_limit", "cancelled", "solver_failure")
"""Values of :attr:`OverlapResult.status`."""


_STATE_DELTA = 1.0  # [m] where the smooth distance of the state term turns quadratic
_ROTATION_SHARE = 0.1  # weight of the goal heading relative to the goal position
_CASADI_VERSION = str(cs.CasadiMeta.version())
_SQRT_EPS = 1e-9  # keeps the distance differentiable when two centres coincide
_FAR = 1.0e3  # [m] where unused obstacle slots sit (relative to nothing; r = 0)


# --------------------------------------------------------------------------- public data


@dataclass(frozen=True)
class OverlapOptions:
    """Solver knobs of the overlap stage (the planner weights live in PlannerSettings)."""

    obstacle_budget: int = 12
    """K: movable obstacle circles in the NLP; the K nearest to the predicted trajectory."""
    fixed_budget: int = 8
    """Fixed obstacle circles in the NLP (hard constraints), the nearest ones."""
    max_steps: int | None = None
    """MPC step limit; None: ``3 * distance / max_step_distance + 50``."""
    goal_tolerance: float = 0.05
    """The goal is reached when the position is this close [m]."""
    robot_circles: int | None = None
    """Circles covering the robot; None: ``geometry.default_cover``."""
    interpolation: int | None = None
    """Overlap sample points between consecutive states; None: enough that samples are
    at most one robot-circle diameter apart at full speed (0 for the default omni)."""
    solver: str = "fatrop"
    """``fatrop`` (structure-exploiting interior point) or ``ipopt``."""
    compile: bool = True
    """Compile the NLP's functions with gcc and cache the library on disk."""
    cache_dir: str | None = None
    """Where compiled solvers live; None: ``$XDG_CACHE_HOME/cdviz`` or ``~/.cache/cdviz``."""
    stall_steps: int = 30
    """A run stalls when the best distance to the goal has not improved by
    ``stall_distance`` in this many steps."""
    stall_distance: float = 0.05
    """Progress needed to not stall [m]."""
    max_failures: int = 5
    """Consecutive failed solves after which the run ends with ``solver_failure``."""
    fixed_margin: float = 0.005
    """Clearance kept from fixed obstacle covers and the bounds [m] (footprints of
    circles are slightly circumscribed polygons, and covers touch box corners)."""
    guide: bool = True
    """Steer along a grid path around fixed obstacles while they hide the goal."""
    mcr_eta: float = 100.0
    """eta of untouched obstacles in the MCR overlap cost (0 once touched)."""
    mcr_eps: float = 0.05
    """eps of the MCR overlap cost ``eta L / (L + eps)`` [m]."""
    max_iter: int = 100
    """Solver iterations per MPC step."""
    terminal_delta: float = 1.0
    """Distance from the goal where the terminal term turns from quadratic to linear [m]."""
    mcr_smooth: float = 0.05
    """Smoothing of max(0, L) in the MCR cost [m]."""
    mcr_patience: int = 4
    """MCR: MPC steps with almost no motion before the untouched weights are relaxed."""
    mcr_relax: float = 0.3
    """MCR: factor on the untouched weights per held-up step (reset on a new touch)."""
    mcr_scale: float = 1e-3
    """Multiplies the MCR overlap weight ``M_i * weight * eta^2``: with eta = 100 the
    saturated cost per sample is then ``10 M_i weight``, comparable with the progress
    terms (unscaled, the robot waits much longer in front of every obstacle)."""
    tol: float = 1e-4
    """Solver tolerance."""
    guide_route: tuple[tuple[float, float, float], ...] | None = None
    """A route to follow, start to goal (e.g. ``cdviz.reference.seed_route``: the exact
    MCR path on a grid). The goal parameter of every MPC step is then a carrot point
    ``route_lookahead`` [m] along the route ahead of the robot's progress on it (the
    goal itself near the end); the overlap cost is unchanged, so the robot passes
    where the route passes but still avoids what it can. Replaces the grid guide."""
    route_lookahead: float | None = None
    """How far along ``guide_route`` the carrot is [m]; None: 70 % of the horizon's reach."""
    mcr_route: bool = True
    """MCR without ``guide_route``: follow a grid path that pays ``mcr_route_penalty``
    per unit of weight for every movable obstacle it enters (see ``_Guide``), so the
    obstacles' weights choose the way through (e.g. two light boxes rather than one
    heavy cabinet) instead of whichever way the robot first headed."""
    mcr_route_penalty: float = 10.0
    """Metres of detour one unit of obstacle weight is worth to ``mcr_route`` [m]."""
    route_release: tuple[str, ...] = ()
    """MCR with ``guide_route``: movable obstacles the route removes anyway (the
    reference's answer); they cost nothing from the start, as if already touched."""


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
    """Time building or loading the solver [s]."""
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


# --------------------------------------------------------------------------- structure


@dataclass(frozen=True)
class SolverStructure:
    """Everything the NLP's code depends on; the key of the solver caches."""

    model: str
    dt: float
    robot_centers: tuple[tuple[float, float], ...]
    robot_radii: tuple[float, ...]
    horizon: int
    obstacle_budget: int
    fixed_budget: int
    interpolation: int
    overlap: str
    """Overlap cost: ``depth`` (mcd, L^2), ``saturating`` (mcr) or ``none`` (shortest)."""
    solver: str
    max_iter: int
    tol: float

    @property
    def nu(self) -> int:
        return 2 if self.model == "unicycle" else 3

    def key(self) -> str:
        """A hash of the structure, the casadi version and the source it is built from."""
        text = json.dumps(
            {
                "structure": dataclasses.asdict(self),
                "casadi": _CASADI_VERSION,
                "source": _source_hash(),
            },
            sort_keys=True,
        )
        return hashlib.sha256(text.encode()).hexdigest()[:24]


@functools.lru_cache(maxsize=1)
def _source_hash() -> str:
    """Hash of the code the generated C depends on: this module and the robot models
    (read once, so it describes the code that is running)."""
    from cdviz import dynamics

    digest = hashlib.sha256(Path(__file__).read_bytes())
    digest.update(Path(dynamics.__file__).read_bytes())
    return digest.hexdigest()


def structure_for(
    world: World, settings: PlannerSettings | None = None, options: OverlapOptions | None = None
) -> SolverStructure:
    """The solver structure the overlap stage uses for this world and these settings."""
    settings = settings or world.planner
    options = options or OverlapOptions()
    model = _model(world, settings)
    cover = robot_cover(world, options)
    if options.interpolation is None:
        spacing = 2.0 * min(cover.radii)
        interpolation = max(0, min(4, math.ceil(model.max_step_distance / spacing) - 1))
    else:
        interpolation = options.interpolation
    return SolverStructure(
        model=model.name,
        dt=float(settings.dt),
        robot_centers=tuple((round(x, 12), round(y, 12)) for x, y in cover.centers),
        robot_radii=tuple(round(r, 12) for r in cover.radii),
        horizon=int(settings.horizon),
        # The shortest-path baseline needs no movable slots; a world without fixed
        # obstacles no fixed slots (fewer terms make every iteration cheaper).
        obstacle_budget=int(options.obstacle_budget)
        if settings.objective != "shortest" and world.movable
        else 0,
        fixed_budget=int(options.fixed_budget) if world.fixed else 0,
        interpolation=int(interpolation),
        overlap=_OVERLAP_KIND[settings.objective],
        solver=options.solver,
        max_iter=int(options.max_iter),
        tol=float(options.tol),
    )


def robot_cover(world: World, options: OverlapOptions | None = None) -> CircleCover:
    """The circles that stand for the robot in the NLP."""
    options = options or OverlapOptions()
    if options.robot_circles is None:
        return default_cover(world.robot.shape)
    return circle_cover(world.robot.shape, options.robot_circles)


def _model(world: World, settings: PlannerSettings) -> RobotModel:
    return robot_model(world.robot.model, settings.dt, world.robot.limits)


# --------------------------------------------------------------------------- the NLP

# Parameter layout: start (3), goal (3), weights, movable slots, fixed slots, bounds.
_W_NAMES = ("M_x", "M_g", "delta_t", "M_u", "mcr_eps", "u_scale0", "u_scale1", "u_scale2", "smooth")
_MOVABLE_FIELDS = 4  # cx, cy, r, weight
_OVERLAP_KIND = {"mcd": "depth", "mcr": "saturating", "shortest": "none"}
_FIXED_FIELDS = 3  # cx, cy, r


@dataclass
class _Layout:
    n_p: int
    i_start: int
    i_goal: int
    i_w: int
    i_mov: int
    i_fix: int
    i_bounds: int


def _layout(s: SolverStructure) -> _Layout:
    i_start = 0
    i_goal = 3
    i_w = 6
    i_mov = i_w + len(_W_NAMES)
    i_fix = i_mov + _MOVABLE_FIELDS * s.obstacle_budget
    i_bounds = i_fix + _FIXED_FIELDS * s.fixed_budget
    return _Layout(i_bounds + 4, i_start, i_goal, i_w, i_mov, i_fix, i_bounds)


class OverlapSolver:
    """A built (or loaded) NLP for one :class:`SolverStructure`, reused across runs."""

    def __init__(self, structure: SolverStructure, options: OverlapOptions, verbose: bool = False):
        self.structure = structure
        self.layout = _layout(structure)
        self.lock = threading.Lock()
        self.compiled = False
        self.library: Path | None = None
        t0 = time.perf_counter()
        self._build_problem()
        self.solver = self._make_solver(options, verbose)
        self.build_s = time.perf_counter() - t0

    # The stage function maps (x_k, u_k, p) to the stage cost, x_{k+1} and the
    # path constraints at the sample points in (x_k, x_{k+1}].
    def _stage_functions(self) -> tuple[cs.Function, cs.Function]:
        s = self.structure
        lay = self.layout
        model = robot_model(s.model, s.dt)
        x = cs.SX.sym("x", 3)
        u = cs.SX.sym("u", s.nu)
        p = cs.SX.sym("p", lay.n_p)
        x_next = model.step(x, u)
        goal = p[lay.i_goal : lay.i_goal + 3]
        w = p[lay.i_w : lay.i_w + len(_W_NAMES)]
        m_x, m_u, eps = w[0], w[3], w[4]
        u_scale = w[5 : 5 + s.nu]
        mov = cs.reshape(
            p[lay.i_mov : lay.i_mov + _MOVABLE_FIELDS * s.obstacle_budget],
            _MOVABLE_FIELDS,
            s.obstacle_budget,
        )
        fix = cs.reshape(
            p[lay.i_fix : lay.i_fix + _FIXED_FIELDS * s.fixed_budget],
            _FIXED_FIELDS,
            s.fixed_budget,
        )
        bounds = p[lay.i_bounds : lay.i_bounds + 4]
        centres = np.asarray(s.robot_centers, dtype=float)
        radii = np.asarray(s.robot_radii, dtype=float)

        n_samples = s.interpolation + 1
        fractions = [(j + 1) / n_samples for j in range(n_samples)]
        overlap = 0
        constraints = []
        for fraction in fractions:
            pose = x + fraction * (x_next - x) if fraction < 1 else x_next
            c, sn = cs.cos(pose[2]), cs.sin(pose[2])
            for (bx, by), ra in zip(centres, radii, strict=True):
                cx = pose[0] + c * bx - sn * by
                cy = pose[1] + sn * bx + c * by
                if s.obstacle_budget:
                    d = cs.sqrt((cx - mov[0, :]) ** 2 + (cy - mov[1, :]) ** 2 + _SQRT_EPS)
                    signed = ra + mov[2, :] - d
                    if s.overlap == "depth":
                        h = cs.fmax(0, signed)
                    else:
                        # A smooth max(0, .): the saturating cost is so steep at contact
                        # that a kink there stalls Newton's method.
                        depth = 0.5 * (signed + cs.sqrt(signed**2 + w[8] ** 2 + _SQRT_EPS))
                        h = depth / (depth + eps)
                    overlap += cs.sum2(mov[3, :] * h**2)
                if s.fixed_budget:
                    d = cs.sqrt((cx - fix[0, :]) ** 2 + (cy - fix[1, :]) ** 2 + _SQRT_EPS)
                    constraints.append((d - ra - fix[2, :]).T)
                constraints.append(
                    cs.vertcat(cx - ra - bounds[0], cy - ra - bounds[1]),
                )
                constraints.append(
                    cs.vertcat(bounds[2] - cx - ra, bounds[3] - cy - ra),
                )
        distance = cs.sqrt(cs.sumsqr(x_next[:2] - goal[:2]) + _STATE_DELTA**2) - _STATE_DELTA
        cost = m_x * distance + overlap / n_samples + m_u * cs.sumsqr(u * u_scale)
        stage = cs.Function(
            "cdviz_overlap_stage",
            [x, u, p],
            [cost, x_next, cs.vertcat(*constraints)],
            ["x", "u", "p"],
            ["cost", "x_next", "h"],
        )
        xt = cs.SX.sym("x", 3)
        goal_t = p[lay.i_goal : lay.i_goal + 3]
        d2 = cs.sumsqr(xt[:2] - goal_t[:2])
        delta_t = w[2]
        # Pseudo-Huber: M_g d^2 within delta_t of the goal, 2 M_g delta_t d beyond.
        huber = 2 * delta_t * (cs.sqrt(d2 + delta_t**2) - delta_t)
        terminal_cost = w[1] * (huber + _ROTATION_SHARE * 2 * (1 - cs.cos(xt[2] - goal_t[2])))
        terminal = cs.Function(
            "cdviz_overlap_terminal", [xt, p], [terminal_cost], ["x", "p"], ["cost"]
        )
        return stage, terminal

    def _build_problem(self) -> None:
        s = self.structure
        L = s.horizon
        nu = s.nu
        stage, terminal = self._stage_functions()
        self.n_h = stage.size1_out(2)
        p = cs.MX.sym("p", self.layout.n_p)
        xs = [cs.MX.sym(f"x{k}", 3) for k in range(L + 1)]
        us = [cs.MX.sym(f"u{k}", nu) for k in range(L)]
        mapped = stage.map(L)
        cost, x_next, h = mapped(cs.horzcat(*xs[:-1]), cs.horzcat(*us), p)
        variables: list[cs.MX] = []
        constraints: list[cs.MX] = [xs[0] - p[0:3]]
        lbg: list[float] = [0.0] * 3
        ubg: list[float] = [0.0] * 3
        equality: list[bool] = [True] * 3
        for k in range(L):
            variables += [xs[k], us[k]]
            constraints += [xs[k + 1] - x_next[:, k], h[:, k]]
            lbg += [0.0] * 3 + [0.0] * self.n_h
            ubg += [0.0] * 3 + [math.inf] * self.n_h
            equality += [True] * 3 + [False] * self.n_h
        variables.append(xs[L])
        objective = cs.sum2(cost) + terminal(xs[L], p)
        self.nlp = {
            "x": cs.vertcat(*variables),
            "f": objective,
            "g": cs.vertcat(*constraints),
            "p": p,
        }
        self.lbg = np.asarray(lbg)
        self.ubg = np.asarray(ubg)
        self.equality = equality
        self.n_w = (3 + nu) * L + 3
        self.n_g = len(lbg)

    def _solver_options(self, verbose: bool) -> dict[str, Any]:
        # The solver is cached and shared, so it is always built quiet; a verbose
        # run prints one line per MPC step instead of the solver's log.
        del verbose
        s = self.structure
        if s.solver == "fatrop":
            return {
                "structure_detection": "auto",
                "equality": self.equality,
                "print_time": False,
                "fatrop": {
                    "print_level": 0,
                    "max_iter": s.max_iter,
                    "tol": s.tol,
                    "mu_init": 1e-3,
                },
            }
        if s.solver == "ipopt":
            return {
                "print_time": False,
                "ipopt": {
                    "print_level": 0,
                    "sb": "yes",
                    "max_iter": s.max_iter,
                    "tol": s.tol,
                    "mu_init": 1e-3,
                    "warm_start_init_point": "yes",
                    "linear_solver": "mumps",
                },
            }
        raise ValueError(f"unknown overlap solver {s.solver!r}; allowed: fatrop, ipopt")

    def _library_functions(self) -> list[cs.Function]:
        """The NLP's functions, with derivatives built stage by stage.

        nlpsol would differentiate the whole MX graph, which for a mapped stage
        also differentiates with respect to every parameter and generates a large
        forward-over-adjoint function (tens of seconds of gcc). Each stage only
        couples (x_k, u_k) nonlinearly, so the Lagrangian's Hessian is block
        diagonal: one small SX Hessian per stage, mapped over the horizon. The
        functions carry the names and signatures nlpsol looks up in a library
        (``nlp``, ``nlp_f``, ``nlp_g``, ``nlp_grad_f``, ``nlp_jac_g``,
        ``nlp_hess_l``, ``nlp_grad``), so a library built from them is loaded as
        an ordinary compiled NLP.
        """
        s = self.structure
        L = s.horizon
        nu = s.nu
        nz = 3 + nu
        n_h = self.n_h
        stage, terminal = self._stage_functions()
        n_p = self.layout.n_p

        # Stage derivatives in SX, with respect to z = (x, u) only.
        z = cs.SX.sym("z", nz)
        p = cs.SX.sym("p", n_p)
        cost, x_next, h = stage(z[:3], z[3:], p)
        lam_f = cs.SX.sym("lam_f")
        lam_gap = cs.SX.sym("lam_gap", 3)
        lam_h = cs.SX.sym("lam_h", n_h)
        # Lagrangian of stage k: lam_f cost_k + lam_gap . (x_{k+1} - f(z_k)) + lam_h . h_k;
        # the x_{k+1} part is linear and handled by the constant Jacobian below.
        lagrangian = lam_f * cost - cs.dot(lam_gap, x_next) + cs.dot(lam_h, h)
        grad_l = cs.gradient(lagrangian, z)
        hess_l = cs.hessian(lagrangian, z)[0]
        f_val = cs.Function("cdviz_stage_val", [z, p], [cost, x_next, h])
        f_jac = cs.Function(
            "cdviz_stage_jac",
            [z, p],
            [cs.gradient(cost, z), cs.vertcat(-cs.jacobian(x_next, z), cs.jacobian(h, z))],
        )
        f_grad_l = cs.Function("cdviz_stage_gradl", [z, p, lam_f, lam_gap, lam_h], [grad_l])
        f_hess_l = cs.Function("cdviz_stage_hessl", [z, p, lam_f, lam_gap, lam_h], [grad_l, hess_l])
        xt = cs.SX.sym("x", 3)
        t_cost = terminal(xt, p)
        t_grad = cs.gradient(t_cost, xt)
        t_val = cs.Function("cdviz_terminal_val", [xt, p], [t_cost])
        t_jac = cs.Function("cdviz_terminal_grad", [xt, p], [t_grad])
        t_hess = cs.Function(
            "cdviz_terminal_hess",
            [xt, p, lam_f],
            [lam_f * t_grad, cs.hessian(lam_f * t_cost, xt)[0]],
        )

        def mapped(function: cs.Function) -> cs.Function:
            # p and the scalar lam_f are shared by every stage (not repeated).
            shared = [i for i in range(function.n_in()) if function.name_in(i) in ("i1", "i2")]
            return function.map(f"map_{function.name()}", "serial", L, shared, [])

        # MX assembly.
        w = cs.MX.sym("x", self.n_w)
        pm = cs.MX.sym("p", n_p)
        lf = cs.MX.sym("lam_f")
        lg = cs.MX.sym("lam_g", self.n_g)
        zs = cs.reshape(w[: L * nz], nz, L)  # (nz, L): column k is (x_k, u_k)
        x_last = w[L * nz :]
        x_vars_next = cs.horzcat(zs[:3, 1:], x_last)  # (3, L): x_1 .. x_L
        lam_stage = cs.reshape(lg[3:], 3 + n_h, L)

        costs, xn, hs = f_val.map("map_val", "serial", L, [1], [])(zs, pm)
        f_expr = cs.sum2(costs) + t_val(x_last, pm)
        g_expr = cs.vertcat(w[:3] - pm[:3], cs.reshape(cs.vertcat(x_vars_next - xn, hs), -1, 1))

        # The constant part of the constraint Jacobian: +I on x_0 (first block) and on
        # x_{k+1} in stage k's dynamics rows.
        rows, cols = list(range(3)), list(range(3))
        for k in range(L):
            for i in range(3):
                rows.append(3 + k * (3 + n_h) + i)
                cols.append((k + 1) * nz + i)
        j_const = cs.DM(cs.Sparsity.triplet(self.n_g, self.n_w, rows, cols), 1.0)

        grad_c, jac_blocks = f_jac.map("map_jac", "serial", L, [1], [])(zs, pm)
        blocks = cs.horzsplit(jac_blocks, nz)
        jac_var = cs.vertcat(
            cs.MX(3, self.n_w),
            cs.horzcat(cs.diagcat(*blocks), cs.MX(L * (3 + n_h), 3)),
        )
        jac_g = jac_var + j_const
        grad_f = cs.vertcat(cs.reshape(grad_c, -1, 1), t_jac(x_last, pm))

        gl_stage = f_grad_l.map("map_gradl", "serial", L, [1, 2], [])(
            zs, pm, lf, lam_stage[:3, :], lam_stage[3:, :]
        )
        const_term = cs.mtimes(j_const.T, lg)
        gl_terminal = lf * t_jac(x_last, pm)
        grad_gamma = cs.vertcat(cs.reshape(gl_stage, -1, 1), gl_terminal) + const_term

        gl_h, hess_blocks = f_hess_l.map("map_hessl", "serial", L, [1, 2], [])(
            zs, pm, lf, lam_stage[:3, :], lam_stage[3:, :]
        )
        t_g, t_h = t_hess(x_last, pm, lf)
        hess = cs.diagcat(*cs.horzsplit(hess_blocks, nz), t_h)
        grad_gamma_h = cs.vertcat(cs.reshape(gl_h, -1, 1), t_g) + const_term
        # Only used for the parameter multipliers; ordinary reverse mode is fine.
        grad_gamma_p = cs.gradient(lf * f_expr + cs.dot(lg, g_expr), pm)
        del mapped

        # fatrop and ipopt look up slightly different signatures.
        if s.solver == "ipopt":
            grad_f_function = cs.Function(
                "nlp_grad_f", [w, pm], [f_expr, grad_f], ["x", "p"], ["f", "grad_f_x"]
            )
            hess_function = cs.Function(
                "nlp_hess_l",
                [w, pm, lf, lg],
                [cs.triu(hess)],
                ["x", "p", "lam_f", "lam_g"],
                ["triu_hess_gamma_x_x"],
            )
        else:
            grad_f_function = cs.Function("nlp_grad_f", [w, pm], [grad_f], ["x", "p"], ["grad_f_x"])
            hess_function = cs.Function(
                "nlp_hess_l",
                [w, pm, lf, lg],
                [grad_gamma_h, hess],
                ["x", "p", "lam_f", "lam_g"],
                ["grad_gamma_x", "hess_gamma_x_x"],
            )
        return [
            cs.Function("nlp", [w, pm], [f_expr, g_expr], ["x", "p"], ["f", "g"]),
            cs.Function("nlp_f", [w, pm], [f_expr], ["x", "p"], ["f"]),
            cs.Function("nlp_g", [w, pm], [g_expr], ["x", "p"], ["g"]),
            grad_f_function,
            cs.Function("nlp_jac_g", [w, pm], [g_expr, jac_g], ["x", "p"], ["g", "jac_g_x"]),
            hess_function,
            cs.Function(
                "nlp_grad",
                [w, pm, lf, lg],
                [f_expr, g_expr, grad_gamma, grad_gamma_p],
                ["x", "p", "lam_f", "lam_g"],
                ["f", "g", "grad_gamma_x", "grad_gamma_p"],
            ),
        ]

    def _make_solver(self, options: OverlapOptions, verbose: bool) -> cs.Function:
        s = self.structure
        opts = self._solver_options(verbose)
        if not options.compile or shutil.which("gcc") is None:
            return cs.nlpsol("cdviz_overlap", s.solver, self.nlp, {**opts, "expand": True})
        directory = cache_dir(options) / "overlap"
        key = s.key()
        library = directory / f"{key}.so"
        meta = directory / f"{key}.json"
        expected = {"key": key, "structure": dataclasses.asdict(s), "casadi": _CASADI_VERSION}
        if library.is_file() and meta.is_file():
            try:
                if json.loads(meta.read_text()) == json.loads(json.dumps(expected)):
                    solver = cs.nlpsol("cdviz_overlap", s.solver, str(library), opts)
                    os.utime(library)  # recently used: pruning keeps it
                    self.compiled = True
                    self.library = library
                    return solver
            except (OSError, ValueError, RuntimeError):
                pass  # a broken cache entry is rebuilt below
        try:
            directory.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=directory) as tmp:
                built = Path(tmp) / "lib.so"
                _compile_library(self._library_functions(), Path(tmp), built)
                os.replace(built, library)
                meta_tmp = Path(tmp) / "meta.json"
                meta_tmp.write_text(json.dumps(expected, sort_keys=True))
                os.replace(meta_tmp, meta)
        except (OSError, subprocess.CalledProcessError) as error:
            # An unwritable cache or a failing compiler costs speed, not the solve.
            warnings.warn(
                f"cdviz: could not compile the overlap solver in {directory} ({error}); "
                "using the uncompiled solver",
                RuntimeWarning,
                stacklevel=2,
            )
            return cs.nlpsol("cdviz_overlap", s.solver, self.nlp, {**opts, "expand": True})
        _prune_cache(directory, keep=_CACHE_ENTRIES)
        self.compiled = True
        self.library = library
        return cs.nlpsol("cdviz_overlap", s.solver, str(library), opts)


# Which translation unit each function goes to, and its optimisation level: the
# per-iteration functions get -O1; nlp_grad (only there so the library is complete,
# fatrop does not call it per iteration) -O0. The units compile in parallel.
_UNITS = (
    ("-O1", ("nlp_hess_l",)),
    ("-O1", ("nlp_jac_g", "nlp_grad_f", "nlp_f", "nlp_g", "nlp")),
    ("-O0", ("nlp_grad",)),
)


def _compile_library(functions: list[cs.Function], tmp: Path, target: Path) -> None:
    """Generate C for the functions and build one shared library with gcc."""
    by_name = {f.name(): f for f in functions}
    jobs = []
    objects = []
    for k, (level, names) in enumerate(_UNITS):
        generator = cs.CodeGenerator(f"unit{k}.c", {"with_header": False})
        for name in names:
            generator.add(by_name.pop(name))
        generator.generate(str(tmp) + os.sep)
        obj = tmp / f"unit{k}.o"
        objects.append(str(obj))
        command = ["gcc", level, "-fPIC", "-c", str(tmp / f"unit{k}.c"), "-o", str(obj)]
        jobs.append(
            subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        )
    if by_name:
        raise AssertionError(f"functions without a unit: {sorted(by_name)}")
    for job in jobs:
        _, err = job.communicate()
        if job.returncode != 0:
            raise subprocess.CalledProcessError(job.returncode, job.args, stderr=err)
    subprocess.run(
        ["gcc", "-shared", *objects, "-o", str(target), "-lm"], check=True, capture_output=True
    )


_CACHE_ENTRIES = 48
"""Compiled solvers kept on disk (about 0.5 MB each); older ones are deleted."""


def _prune_cache(directory: Path, keep: int) -> None:
    """Delete all but the ``keep`` most recently written or loaded libraries (and their
    metadata)."""
    libraries = sorted(directory.glob("*.so"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in libraries[keep:]:
        for path in (old, old.with_suffix(".json")):
            try:
                path.unlink()
            except OSError:
                pass  # another process got there first


def cache_dir(options: OverlapOptions | None = None) -> Path:
    """Where compiled solvers are cached: ``options.cache_dir``, else the user's cache."""
    if options is not None and options.cache_dir is not None:
        return Path(options.cache_dir)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "cdviz"


_SOLVERS: dict[tuple[SolverStructure, bool, str], OverlapSolver] = {}
_SOLVERS_LOCK = threading.Lock()


def get_solver(
    structure: SolverStructure, options: OverlapOptions | None = None, verbose: bool = False
) -> tuple[OverlapSolver, bool]:
    """The solver for a structure from the in-process cache, building it if needed.

    Returns:
        The solver and whether it was built (or loaded from disk) by this call.
    """
    options = options or OverlapOptions()
    where = str(cache_dir(options)) if options.compile else ""
    key = (structure, bool(options.compile), where)
    with _SOLVERS_LOCK:
        solver = _SOLVERS.get(key)
        if solver is not None:
            return solver, False
        solver = OverlapSolver(structure, options, verbose)
        _SOLVERS[key] = solver
        return solver, True


def clear_solver_cache() -> None:
    """Forget the in-process solvers (the on-disk cache stays)."""
    with _SOLVERS_LOCK:
        _SOLVERS.clear()


def prepare_overlap_solver(
    world: World,
    settings: PlannerSettings | None = None,
    options: OverlapOptions | None = None,
    *,
    objectives: Sequence[Objective] | None = None,
) -> OverlapSolver:
    """Build or load the solvers this world needs, so a later run starts warm.

    Args:
        world: the world (its robot, horizon and which obstacle kinds it has matter).
        settings: default ``world.planner``.
        options: solver knobs.
        objectives: also prepare these objectives (e.g. all of ``OBJECTIVES`` at an
            editor's start-up); default only ``settings.objective``.

    Returns:
        The solver for ``settings.objective``.
    """
    settings = settings or world.planner
    for objective in objectives or ():
        if objective != settings.objective:
            other = dataclasses.replace(settings, objective=objective)
            get_solver(structure_for(world, other, options), options)
    solver, _ = get_solver(structure_for(world, settings, options), options)
    return solver


# --------------------------------------------------------------------------- obstacle data


@dataclass
class _Circles:
    """Obstacle circles in the world frame, with the obstacle each belongs to."""

    centers: np.ndarray  # (M, 2)
    radii: np.ndarray  # (M,)
    owner: np.ndarray  # (M,) index into the obstacle list

    @staticmethod
    def of(obstacles, cover_of: Callable[[Shape], CircleCover] = default_cover) -> _Circles:
        centers, radii, owner = [], [], []
        for k, obstacle in enumerate(obstacles):
            cover = cover_of(obstacle.shape)
            c, r = cover.at(obstacle.pose)
            centers.append(c)
            radii.append(r)
            owner.append(np.full(len(r), k))
        if not centers:
            return _Circles(np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=int))
        return _Circles(np.vstack(centers), np.concatenate(radii), np.concatenate(owner))


def _robot_circles(cover: CircleCover, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Robot circle centres (N, A, 2) and radii (A,) at poses (N, 3)."""
    c = np.cos(poses[:, 2])[:, None]
    s = np.sin(poses[:, 2])[:, None]
    b = cover.centers_array  # (A, 2)
    x = poses[:, 0:1] + c * b[:, 0] - s * b[:, 1]
    y = poses[:, 1:2] + s * b[:, 0] + c * b[:, 1]
    return np.stack([x, y], axis=2), cover.radii_array


def _depth_per_obstacle(
    cover: CircleCover, poses: np.ndarray, circles: _Circles, n_obstacles: int
) -> np.ndarray:
    """Summed circle-pair depth (N, n_obstacles) at poses (N, 3)."""
    out = np.zeros((len(poses), n_obstacles))
    if len(circles.radii) == 0 or len(poses) == 0:
        return out
    centres, radii = _robot_circles(cover, poses)
    for a in range(len(radii)):
        depth = pair_depths(
            centres[:, a, :], np.full(len(poses), radii[a]), circles.centers, circles.radii
        )
        np.add.at(out.T, circles.owner, depth.T)  # sum each obstacle's circles
    return out


def _clearance(cover: CircleCover, poses: np.ndarray, circles: _Circles) -> np.ndarray:
    """Smallest gap between any robot circle and each obstacle circle over poses: (M,)."""
    centres, radii = _robot_circles(cover, poses)  # (N, A, 2)
    pts = centres.reshape(-1, 2)
    rr = np.tile(radii, len(poses))
    d = np.linalg.norm(pts[:, None, :] - circles.centers[None, :, :], axis=2)
    return np.min(d - rr[:, None] - circles.radii[None, :], axis=0)


# --------------------------------------------------------------------------- the MPC loop


def _interpolate(states: np.ndarray, count: int) -> np.ndarray:
    """States with ``count`` linear points between consecutive ones: (T * (count+1) + 1, 3)."""
    if count <= 0 or len(states) < 2:
        return states
    fractions = np.arange(count + 1) / (count + 1)
    delta = states[1:] - states[:-1]
    inner = states[:-1, None, :] + fractions[None, :, None] * delta[:, None, :]
    return np.vstack([inner.reshape(-1, 3), states[-1:]])


def run_overlap_stage(
    world: World,
    settings: PlannerSettings | None = None,
    *,
    progress: Callable[[int, int], None] | None = None,
    cancel: CancelToken | None = None,
    verbose: bool = False,
    max_steps: int | None = None,
    options: OverlapOptions | None = None,
) -> OverlapResult:
    """Run the receding-horizon NMPC from the world's start towards its goal.

    Args:
        world: the problem.
        settings: objective, horizon and weights; default ``world.planner``.
        progress: called after every MPC step with (step, max_steps).
        cancel: checked before every MPC step; a cancelled run returns
            status ``"cancelled"`` with the trajectory so far.
        verbose: print the solver log and a line per step.
        max_steps: MPC step limit (overrides ``options.max_steps``).
        options: solver knobs.

    Returns:
        The executed trajectory, its overlaps, status and timings.
    """
    settings = settings or world.planner
    options = options or OverlapOptions()
    if settings.objective not in ("mcd", "mcr", "shortest"):
        raise ValueError(f"unknown objective {settings.objective!r}; allowed: mcd, mcr, shortest")
    structure = structure_for(world, settings, options)
    t_build = time.perf_counter()
    solver, _built = get_solver(structure, options, verbose)
    build_s = time.perf_counter() - t_build
    with solver.lock:
        return _run(world, settings, options, solver, build_s, progress, cancel, verbose, max_steps)


def _run(
    world: World,
    settings: PlannerSettings,
    options: OverlapOptions,
    solver: OverlapSolver,
    build_s: float,
    progress: Callable[[int, int], None] | None,
    cancel: CancelToken | None,
    verbose: bool,
    max_steps: int | None,
) -> OverlapResult:
    s = solver.structure
    lay = solver.layout
    L = s.horizon
    nu = s.nu
    model = _model(world, settings)
    cover = robot_cover(world, options)
    start = np.asarray(world.robot.start, dtype=float)
    goal = np.asarray(world.robot.goal, dtype=float)
    movable = world.movable
    fixed = world.fixed
    mov_circles = _Circles.of(movable)
    # Fixed obstacles are hard constraints: a loose cover (a thin wall inside a few
    # big circles) would close off free space beside them, so they get a tight one.
    fix_circles = _Circles.of(fixed, tight_cover)
    weights = np.array([o.weight for o in movable])
    objective = settings.objective

    # Fixed covers are only checked at the sample points; between two samples a chord
    # can cut a circle by its sagitta, so keep that much more clearance.
    fixed_margin = options.fixed_margin
    if len(fix_circles.radii):
        spacing = model.max_step_distance / (s.interpolation + 1)
        radius = float(np.min(cover.radii_array) + np.min(fix_circles.radii))
        half = min(spacing / 2, radius)
        fixed_margin += radius - math.sqrt(radius**2 - half**2)
    options = dataclasses.replace(options, fixed_margin=fixed_margin)
    distance0 = float(np.linalg.norm(goal[:2] - start[:2]))
    if max_steps is None:
        max_steps = options.max_steps
    auto_steps = max_steps is None
    if max_steps is None:
        max_steps = int(3 * distance0 / max(model.max_step_distance, 1e-6)) + 50

    # Parameters that stay fixed during the run.
    p = np.zeros(lay.n_p)
    p[lay.i_goal : lay.i_goal + 3] = goal
    guide = None
    narrow = False  # only a way narrower than the kept clearance was found
    if len(fix_circles.radii) and options.guide:
        clearance = float(np.max(cover.radii_array)) + options.fixed_margin
        guide = _Guide(world, fix_circles, clearance, goal)
        if guide.walled_off(start):
            narrow = True
            # The grid may be too coarse for a narrow gap the NLP can pass: try again
            # with the robot's radius alone, less half a cell.
            optimistic = float(np.max(cover.radii_array)) - guide.res / 2
            guide = _Guide(world, fix_circles, optimistic, goal)
    # A start still walled off: steer at the goal itself (the message says so).
    steer = guide if guide is not None and not guide.walled_off(start) else None
    route = None
    release_ids = options.route_release
    if options.guide_route is not None and len(options.guide_route) >= 2:
        route = _Route(np.asarray(options.guide_route, dtype=float).reshape(-1, 3), goal)
        steer = None  # the route already goes round the fixed obstacles
    elif objective == "mcr" and options.mcr_route and len(movable):
        grid = guide
        if grid is None:
            clearance = float(np.max(cover.radii_array)) + options.fixed_margin
            grid = _Guide(world, fix_circles, clearance, goal)
        # The grid's robot is a disk: a circular robot's own, else one of the robot's
        # area (the largest cover circle lets an L-shaped robot into gaps it cannot pass).
        area = footprint(world.robot.shape, (0.0, 0.0, 0.0)).area
        radius = max(float(np.max(cover.radii_array)), math.sqrt(area / math.pi))
        found = grid.weighted_route(start, mov_circles, weights, radius, options.mcr_route_penalty)
        if found is not None:
            path, entered = found
            route = _Route(np.column_stack([path, np.zeros(len(path))]), goal)
            steer = None
            release_ids = tuple(movable[j].id for j in entered)
    # The guide takes over only once the run is held up: straight at the goal is
    # usually better (the grid ignores the robot's shape and orientation).
    guided = False
    reach = 0.7 * L * model.max_step_distance
    lookahead = reach if options.route_lookahead is None else options.route_lookahead
    goal_gap = (
        _clearance(cover, goal[None, :], fix_circles) if len(fix_circles.radii) else np.zeros(0)
    )
    u_max = np.asarray(model.u_max)
    u_scale = np.zeros(3)
    u_scale[:nu] = 1.0 / u_max
    p[lay.i_w : lay.i_w + len(_W_NAMES)] = [
        settings.M_x,
        settings.M_g,
        options.terminal_delta,
        settings.M_u,
        options.mcr_eps,
        *u_scale,
        options.mcr_smooth,
    ]
    lbx = np.full(solver.n_w, -np.inf)
    ubx = np.full(solver.n_w, np.inf)
    for k in range(L):
        i = k * (3 + nu) + 3
        lbx[i : i + nu] = -u_max
        ubx[i : i + nu] = u_max

    # Converted once: these do not change during the run.
    lbx_dm, ubx_dm = cs.DM(lbx), cs.DM(ubx)
    lbg_dm, ubg_dm = cs.DM(solver.lbg), cs.DM(solver.ubg)
    touched = np.zeros(len(movable), dtype=bool)
    if route is not None and objective == "mcr" and release_ids:
        # The route removes these anyway: no reason to go round them.
        released = set(release_ids)
        touched = np.array([o.id in released for o in movable], dtype=bool)
    relax = [1.0]  # MCR weight relaxation while held up (see below)

    def movable_weights() -> np.ndarray:
        """Per-obstacle weight of h(L)^2: M_i * weight (times eta^2 for mcr)."""
        if objective == "mcd":
            return settings.M_i * weights
        if objective == "mcr":
            eta = np.where(touched, 0.0, options.mcr_eta)
            return settings.M_i * weights * eta**2 * options.mcr_scale * relax[0]
        return np.zeros(len(movable))

    # Initial guess: standing still at the start (feasible for every model).
    guess_x = np.tile(start, (L + 1, 1))
    guess_u = np.zeros((L, nu))
    w0 = _pack(guess_x, guess_u)
    lam_g0 = np.zeros(solver.n_g)
    lam_x0 = np.zeros(solver.n_w)
    lam_g, lam_x = lam_g0, lam_x0
    # fatrop (through casadi) ignores initial multipliers (measured: identical
    # iterates), so only IPOPT gets them; converting them costs time every step.
    warm_multipliers = s.solver == "ipopt"

    states = [start.copy()]
    controls: list[np.ndarray] = []
    step_ms: list[float] = []
    step_cpu_ms: list[float] = []
    iterations = 0
    failures = 0
    consecutive_failures = 0
    best_distance = distance0 if route is None else max(distance0, route.remaining)
    if auto_steps and route is not None:
        # Following a route: as many steps as its length needs.
        steps = int(3 * route.remaining / max(model.max_step_distance, 1e-6)) + 50
        max_steps = max(max_steps, steps)
    best_step = 0
    status = "step_limit"
    message = f"stopped after {max_steps} MPC steps without reaching the goal"
    plan_x = guess_x
    plan_u = guess_u
    t_loop = time.perf_counter()
    x = start.copy()

    if distance0 <= options.goal_tolerance:
        status, message = "reached_goal", "the start is already at the goal"
        max_steps = 0
    for step in range(max_steps):
        if cancel is not None and cancel.cancelled:
            status, message = "cancelled", f"cancelled after {step} MPC steps"
            break
        t_step = time.perf_counter()
        c_step = time.process_time()
        p[lay.i_start : lay.i_start + 3] = x
        if steer is not None and guided:
            p[lay.i_goal : lay.i_goal + 3] = steer.target(x, reach)
        if route is not None:
            p[lay.i_goal : lay.i_goal + 3] = route.target(x, lookahead)
        # Culling: the K nearest obstacle circles to the predicted trajectory.
        predicted = _interpolate(np.vstack([x[None, :], plan_x[1:]]), s.interpolation)
        w_obstacle = movable_weights()
        slots = np.zeros((s.obstacle_budget, _MOVABLE_FIELDS))
        slots[:, 0:2] = _FAR
        if s.obstacle_budget and len(mov_circles.radii):
            active = w_obstacle[mov_circles.owner] > 0
            idx = np.flatnonzero(active)
            if len(idx):
                gap = _clearance(cover, predicted, _subset(mov_circles, idx))
                chosen = idx[np.argsort(gap, kind="stable")[: s.obstacle_budget]]
                n = len(chosen)
                owner = mov_circles.owner[chosen]
                slots[:n, 0:2] = mov_circles.centers[chosen]
                slots[:n, 2] = mov_circles.radii[chosen]
                slots[:n, 3] = w_obstacle[owner]
        p[lay.i_mov : lay.i_mov + slots.size] = slots.ravel()
        p[lay.i_bounds : lay.i_bounds + 4] = _relaxed_bounds(
            world.bounds, cover, np.vstack([x, goal]), options.fixed_margin
        )
        must: np.ndarray = np.zeros(0, dtype=int)
        for _attempt in range(3):
            if s.fixed_budget and len(fix_circles.radii):
                fslots = _fixed_slots(cover, x, predicted, fix_circles, goal_gap, must, s, options)
                p[lay.i_fix : lay.i_fix + fslots.size] = fslots.ravel()
            arguments: dict[str, Any] = {"x0": w0, "p": p, "lbx": lbx_dm, "ubx": ubx_dm}
            if warm_multipliers:
                arguments.update(lam_g0=lam_g0, lam_x0=lam_x0)
            try:
                result = solver.solver(**arguments, lbg=lbg_dm, ubg=ubg_dm)
            except RuntimeError as error:  # e.g. a NaN in an evaluation: a failed step
                if verbose:
                    print(f"step {step}: solver error {error}")
                result = {"x": cs.DM(w0), "g": cs.DM.nan(solver.n_g)}
                stats: dict[str, Any] = {
                    "success": False,
                    "iter_count": 0,
                    "return_status": "solver error",
                }
            else:
                stats = solver.solver.stats()
            iterations += int(stats.get("iter_count", 0))
            w = np.asarray(result["x"]).ravel()
            violation = 0.0
            if not stats.get("success", False):
                g = np.asarray(result["g"]).ravel()
                violation = float(
                    np.max(np.maximum(0.0, np.maximum(solver.lbg - g, g - solver.ubg)), initial=0)
                )
            if not (s.fixed_budget and len(fix_circles.radii)) or not np.all(np.isfinite(w)):
                break
            # Culling may have left out a fixed circle the new plan runs into: add the
            # circles it violates to the set and solve again.
            new_x, _ = _unpack(w, L, nu)
            planned = _interpolate(np.vstack([x[None, :], new_x[1:]]), s.interpolation)
            gap = _clearance(cover, planned, fix_circles)
            now = _clearance(cover, x[None, :], fix_circles)
            hit = np.flatnonzero(gap < np.minimum(0.0, now) - 1e-4)
            missing = np.setdiff1d(hit, must)
            if len(missing) == 0 or len(must) >= s.fixed_budget:
                break
            must = np.concatenate([must, missing])[: s.fixed_budget]
        ok = bool(stats.get("success", False))
        if not ok:
            failures += 1
        if ok or violation < 1e-3 and np.all(np.isfinite(w)):
            # A feasible iterate that did not converge is still a usable plan.
            consecutive_failures = 0
            plan_x, plan_u = _unpack(w, L, nu)
            if warm_multipliers:
                lam_g = np.asarray(result["lam_g"]).ravel()
                lam_x = np.asarray(result["lam_x"]).ravel()
        else:
            # Keep the previous (shifted, feasible) plan; at the first step that is
            # standing still, which is feasible for every model.
            consecutive_failures += 1
            lam_g = np.zeros(solver.n_g)
            lam_x = np.zeros(solver.n_w)
            if objective == "mcr":
                # The stiff MCR cost is the usual culprit: soften it for the next try.
                relax[0] = max(relax[0] * options.mcr_relax, 1e-6)
        if consecutive_failures > options.max_failures:
            step_ms.append((time.perf_counter() - t_step) * 1e3)
            step_cpu_ms.append((time.process_time() - c_step) * 1e3)
            status = "solver_failure"
            message = (
                f"{consecutive_failures} MPC steps in a row failed at ({x[0]:.2f}, {x[1]:.2f}): "
                f"{stats.get('return_status', 'failed')}, constraint violation {violation:.2g}; "
                "no trajectory clear of fixed obstacles and bounds may exist"
            )
            break
        u0 = np.clip(plan_u[0], -u_max, u_max)
        x_new = np.asarray(model.step(x, u0)).ravel()
        controls.append(u0)
        states.append(x_new)
        # eta update: an obstacle the executed motion touched costs nothing from now on.
        if objective == "mcr" and len(movable):
            seg = _interpolate(np.vstack([x, x_new]), max(1, s.interpolation))
            depth = _depth_per_obstacle(cover, seg, mov_circles, len(movable))
            now_touched = touched | np.any(depth > TOUCH_DEPTH, axis=0)
            if np.any(now_touched & ~touched):
                relax[0] = 1.0
            touched = now_touched
        # MCR: a robot held up by untouched obstacles lowers their weight step by
        # step until it breaks through the one cheapest to cross (then it resets).
        if objective == "mcr" and step >= options.mcr_patience:
            moved = np.linalg.norm(x_new[:2] - states[-1 - options.mcr_patience][:2])
            if moved < 0.1 * options.mcr_patience * model.max_step_distance:
                relax[0] = max(relax[0] * options.mcr_relax, 1e-6)
        x = x_new
        # Warm start from the shifted solution (multipliers included).
        plan_x = np.vstack([plan_x[1:], plan_x[-1:]])
        plan_x[0] = x
        plan_u = np.vstack([plan_u[1:], plan_u[-1:]])
        w0 = _pack(plan_x, plan_u)
        if warm_multipliers:
            lam_g0 = _shift_multipliers(lam_g, 3, 3 + solver.n_h, L)
            lam_x0 = _shift_multipliers(lam_x, 0, 3 + nu, L)
        step_ms.append((time.perf_counter() - t_step) * 1e3)
        step_cpu_ms.append((time.process_time() - c_step) * 1e3)
        if verbose:
            print(
                f"step {step:4d}  x=({x[0]:7.3f}, {x[1]:7.3f}, {x[2]:6.3f})  "
                f"iter {int(stats.get('iter_count', 0)):3d}  {step_ms[-1]:6.1f} ms  "
                f"{stats.get('return_status', '')}"
            )
        if progress is not None:
            progress(step + 1, max_steps)
        distance = float(np.linalg.norm(goal[:2] - x[:2]))
        if distance <= options.goal_tolerance:
            status = "reached_goal"
            message = f"reached the goal in {step + 1} MPC steps"
            break
        # Progress along a route that leads away from the goal is progress too.
        to_go = distance if route is None else max(distance, route.remaining)
        if to_go < best_distance - options.stall_distance:
            best_distance = to_go
            best_step = step
        elif steer is not None and not guided and step - best_step >= options.stall_steps // 2:
            # Held up with fixed obstacles about: follow the grid path round them,
            # with a fresh stall window.
            guided = True
            best_step = step
            if verbose:
                print(f"step {step}: no progress, steering along the grid path")
        elif step - best_step >= options.stall_steps:
            status = "stalled"
            message = (
                f"stalled {distance:.2f} m from the goal at ({x[0]:.2f}, {x[1]:.2f}): no progress "
                f"of {options.stall_distance} m in {options.stall_steps} MPC steps"
            )
            break
    solve_s = time.perf_counter() - t_loop
    if status in ("stalled", "step_limit") and guide is not None:
        if guide.walled_off(x):
            message += (
                f"; fixed obstacles seem to wall off the goal (no way round them on a "
                f"{guide.res:.2f} m grid)"
            )
        elif narrow:
            message += (
                "; the only way round the fixed obstacles found is narrower than the "
                f"clearance the planner keeps ({options.fixed_margin:.3f} m)"
            )

    states_arr = np.asarray(states).reshape(-1, 3)
    controls_arr = np.asarray(controls).reshape(-1, nu)
    overlaps = _depth_per_obstacle(cover, states_arr, mov_circles, len(movable))
    dense = model.densify(states_arr, controls_arr, substeps=max(2, s.interpolation + 1))
    dense_depth = _depth_per_obstacle(cover, dense, mov_circles, len(movable))
    touched_ids = tuple(
        o.id
        for o, hit in zip(movable, np.any(dense_depth > TOUCH_DEPTH, axis=0), strict=True)
        if hit
    )
    violations = _fixed_violations(world, cover, dense, fix_circles)
    if violations and status not in ("cancelled",):
        status = "solver_failure"
        message = (
            "no trajectory clear of fixed obstacles and bounds was found: the executed "
            f"path overlaps {', '.join(violations)}"
        )
    return OverlapResult(
        status=status,
        message=message,
        states=states_arr,
        controls=controls_arr,
        obstacle_ids=tuple(o.id for o in movable),
        overlaps=overlaps,
        touched=touched_ids,
        build_s=build_s,
        solve_s=solve_s,
        step_ms=tuple(step_ms),
        step_cpu_ms=tuple(step_cpu_ms),
        iterations=iterations,
        failures=failures,
        objective=objective,
        fixed_violations=violations,
    )


class _Route:
    """A carrot point along a given route (M, 3) for the goal parameter.

    The robot's progress is the arc length of its projection onto the route,
    searched only a little behind and ahead of the previous progress (so a route
    that doubles back is followed in order) and never decreasing. The carrot is
    the route point ``lookahead`` further on; within ``lookahead`` of the route's
    end, the goal itself.
    """

    def __init__(self, points: np.ndarray, goal: np.ndarray):
        xy = points[:, :2]
        keep = np.concatenate([[True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-9])
        self.xy = xy[keep]
        self.goal = goal
        seg = np.diff(self.xy, axis=0)
        self.length = np.linalg.norm(seg, axis=1)
        self.arc = np.concatenate([[0.0], np.cumsum(self.length)])
        self.progress = 0.0

    def _project(self, p: np.ndarray, window: float) -> float:
        a, b = self.xy[:-1], self.xy[1:]
        seg = b - a
        length2 = np.maximum(np.sum(seg**2, axis=1), 1e-18)
        t = np.clip(np.sum((p - a) * seg, axis=1) / length2, 0.0, 1.0)
        s = self.arc[:-1] + t * self.length
        d = np.linalg.norm(a + t[:, None] * seg - p, axis=1)
        ok = (s >= self.progress - 0.5) & (s <= self.progress + window)
        if not np.any(ok):
            return self.progress
        d = np.where(ok, d, np.inf)
        return float(s[int(np.argmin(d))])

    @property
    def remaining(self) -> float:
        """Route length left after the robot's progress [m]."""
        return float(self.arc[-1] - self.progress)

    def target(self, x: np.ndarray, lookahead: float) -> np.ndarray:
        if len(self.xy) < 2:
            return self.goal
        self.progress = max(self.progress, self._project(x[:2], lookahead + 1.0))
        s = self.progress + lookahead
        if s >= self.arc[-1]:
            return self.goal
        point = [float(np.interp(s, self.arc, self.xy[:, k])) for k in range(2)]
        return np.array([*point, self.goal[2]])


class _Guide:
    """Where to steer when fixed obstacles stand between the robot and the goal.

    A receding-horizon planner with a goal term is drawn straight at the goal and
    can end in a dead end behind a fixed wall (for example in front of a partition
    with the door off to the side). The guide is a grid over the bounds, with the
    fixed covers grown by the robot's largest circle; Dijkstra from the goal gives
    every free cell its distance to go and its next cell. While the straight line
    to the goal is blocked by a fixed cover, the NLP's goal parameter is a point
    along that path (the farthest one in sight within the horizon's reach); once the
    goal is in sight, the goal itself. Movable obstacles are ignored: the NLP's
    overlap term decides about them.
    """

    def __init__(self, world: World, circles: _Circles, clearance: float, goal: np.ndarray):
        xmin, ymin, xmax, ymax = world.bounds
        self.res = res = float(np.clip(clearance / 3, 0.04, 0.2))
        self.circles = circles
        self.clearance = clearance
        self.goal = goal
        nx = int(math.ceil((xmax - xmin) / res)) + 1
        ny = int(math.ceil((ymax - ymin) / res)) + 1
        gx, gy = np.meshgrid(xmin + res * np.arange(nx), ymin + res * np.arange(ny))
        points = np.column_stack([gx.ravel(), gy.ravel()])  # (ny * nx, 2), row-major
        free = self._clear(points)
        free &= (points[:, 0] >= xmin + clearance) & (points[:, 0] <= xmax - clearance)
        free &= (points[:, 1] >= ymin + clearance) & (points[:, 1] <= ymax - clearance)
        index = np.arange(nx * ny).reshape(ny, nx)
        rows, cols, weights = [], [], []
        for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = index[0 : ny - di, max(0, -dj) : nx - max(0, dj)].ravel()
            b = index[di:ny, max(0, dj) : nx - max(0, -dj)].ravel()
            keep = free[a] & free[b]
            rows.append(a[keep])
            cols.append(b[keep])
            weights.append(np.full(int(keep.sum()), res * math.hypot(di, dj)))
        r = np.concatenate(rows)
        c = np.concatenate(cols)
        wt = np.concatenate(weights)
        graph = coo_matrix(
            (np.concatenate([wt, wt]), (np.concatenate([r, c]), np.concatenate([c, r]))),
            shape=(nx * ny, nx * ny),
        ).tocsr()
        self.points = points
        self.edges = (r, c, wt)  # undirected grid edges between free cells
        self.usable = np.zeros(nx * ny, dtype=bool)
        self.to_go = np.full(nx * ny, np.inf)
        self.next = np.arange(nx * ny)
        candidates = np.flatnonzero(free)
        if len(candidates) == 0:
            return
        start = candidates[np.argmin(np.linalg.norm(points[candidates] - goal[:2], axis=1))]
        to_go, predecessors = dijkstra(
            graph, directed=False, indices=int(start), return_predecessors=True
        )
        self.to_go = to_go
        self.usable = np.isfinite(to_go)
        self.next = np.where(predecessors >= 0, predecessors, np.arange(nx * ny))

    def weighted_route(
        self,
        start: np.ndarray,
        movable: _Circles,
        weights: np.ndarray,
        radius: float,
        penalty: float,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """A grid path start -> goal (M, 2) that pays ``penalty * weight`` [m] for
        every movable obstacle it enters, besides its length, and the indices of the
        obstacles it enters; None if there is none.

        A cell is inside obstacle j when a disk of ``radius`` (the robot's largest
        circle) there overlaps one of j's circles, so an edge entering j's region
        pays for j once; a path is charged by the weights of the obstacles it
        crosses, as MCR is (leaving and re-entering one pays twice). This is the
        MCR choice made on the whole world at once: the MPC's overlap cost sees only
        its horizon and would keep whichever way it first headed.
        """
        r, c, wt = self.edges
        n = len(self.points)
        if len(r) == 0 or len(self.to_go) != n:
            return None
        enter_rc = np.zeros(len(r))
        enter_cr = np.zeros(len(r))
        masks: dict[int, np.ndarray] = {}
        for j in np.unique(movable.owner):
            own = movable.owner == j
            d = np.linalg.norm(self.points[:, None, :] - movable.centers[own][None, :, :], axis=2)
            inside = np.any(d < movable.radii[own][None, :] + radius, axis=1)
            masks[int(j)] = inside
            enter_rc += weights[j] * (inside[c] & ~inside[r])
            enter_cr += weights[j] * (inside[r] & ~inside[c])
        graph = coo_matrix(
            (
                np.concatenate([wt + penalty * enter_rc, wt + penalty * enter_cr]),
                (np.concatenate([r, c]), np.concatenate([c, r])),
            ),
            shape=(n, n),
        ).tocsr()
        usable = np.flatnonzero(self.usable)
        if len(usable) == 0:
            return None
        first = usable[np.argmin(np.linalg.norm(self.points[usable] - start[:2], axis=1))]
        last = usable[np.argmin(np.linalg.norm(self.points[usable] - self.goal[:2], axis=1))]
        _, predecessors = dijkstra(
            graph, directed=True, indices=int(first), return_predecessors=True
        )
        path = [int(last)]
        while path[-1] != first:
            before = int(predecessors[path[-1]])
            if before < 0:
                return None
            path.append(before)
        cells = np.asarray(path[::-1])
        entered = np.array([j for j, inside in masks.items() if np.any(inside[cells])], dtype=int)
        return np.vstack([start[:2], self.points[cells], self.goal[:2]]), entered

    def _clear(self, points: np.ndarray) -> np.ndarray:
        if len(self.circles.radii) == 0:
            return np.ones(len(points), dtype=bool)
        d = np.linalg.norm(points[:, None, :] - self.circles.centers[None, :, :], axis=2)
        return np.all(d > self.circles.radii[None, :] + self.clearance, axis=1)

    def _visible(self, a: np.ndarray, b: np.ndarray) -> bool:
        n = max(2, int(np.linalg.norm(b - a) / (self.res / 2)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        return bool(np.all(self._clear(a[None, :] + t * (b - a)[None, :])))

    def walled_off(self, x: np.ndarray) -> bool:
        """Whether no grid path leads from x (3,) round the fixed obstacles to the goal."""
        usable = np.flatnonzero(self.usable)
        if len(usable) == 0:
            return True
        gap = float(np.min(np.linalg.norm(self.points[usable] - x[:2], axis=1)))
        return gap > 1.5 * self.res

    def target(self, x: np.ndarray, reach: float) -> np.ndarray:
        """The goal parameter for an MPC step from pose x (3,)."""
        if self._visible(x[:2], self.goal[:2]) or not np.any(self.usable):
            return self.goal
        usable = np.flatnonzero(self.usable)
        node = usable[np.argmin(np.linalg.norm(self.points[usable] - x[:2], axis=1))]
        path = [node]
        length = 0.0
        while length < reach and self.next[path[-1]] != path[-1]:
            nxt = self.next[path[-1]]
            length += float(np.linalg.norm(self.points[nxt] - self.points[path[-1]]))
            path.append(nxt)
        for node in reversed(path):
            if self._visible(x[:2], self.points[node]):
                if self.next[node] == node:
                    # The goal's own cell: the goal itself may sit closer to a fixed
                    # cover than the grid's clearance (which is conservative).
                    return self.goal
                return np.array([*self.points[node], self.goal[2]])
        return np.array([*self.points[path[min(len(path) - 1, 1)]], self.goal[2]])


def _fixed_slots(
    cover: CircleCover,
    x: np.ndarray,
    predicted: np.ndarray,
    circles: _Circles,
    goal_gap: np.ndarray,
    must: np.ndarray,
    s: SolverStructure,
    options: OverlapOptions,
) -> np.ndarray:
    """Fixed-circle parameters: the ``must`` circles, then the nearest to the prediction."""
    slots = np.zeros((s.fixed_budget, _FIXED_FIELDS))
    slots[:, 0:2] = _FAR
    gap = _clearance(cover, predicted, circles)
    order = np.argsort(gap, kind="stable")
    rest = order[~np.isin(order, must)]
    chosen = np.concatenate([must, rest])[: s.fixed_budget].astype(int)
    n = len(chosen)
    # "No deeper than now": shrink a circle the current state already overlaps.
    now = _clearance(cover, x[None, :], _subset(circles, chosen))
    slots[:n, 0:2] = circles.centers[chosen]
    # Nor closer than the goal needs: covers are conservative, and a goal (checked
    # free with its footprint) may lie nearer to one than the margin.
    allowed = np.minimum(np.minimum(options.fixed_margin, now - 1e-6), goal_gap[chosen] - 1e-6)
    slots[:n, 2] = circles.radii[chosen] + allowed
    return slots


def _subset(circles: _Circles, idx: np.ndarray) -> _Circles:
    return _Circles(circles.centers[idx], circles.radii[idx], circles.owner[idx])


def _relaxed_bounds(
    bounds: tuple[float, float, float, float], cover: CircleCover, poses: np.ndarray, margin: float
) -> np.ndarray:
    """World bounds shrunk by the margin, widened just enough that the robot's circles
    at the poses (N, 3) (the current state and the goal) are inside."""
    bounds = (bounds[0] + margin, bounds[1] + margin, bounds[2] - margin, bounds[3] - margin)
    centres, radii = _robot_circles(cover, np.asarray(poses).reshape(-1, 3))  # (N, A, 2)
    lo = np.min(centres - radii[None, :, None], axis=(0, 1)) - 1e-6
    hi = np.max(centres + radii[None, :, None], axis=(0, 1)) + 1e-6
    return np.array(
        [min(bounds[0], lo[0]), min(bounds[1], lo[1]), max(bounds[2], hi[0]), max(bounds[3], hi[1])]
    )


def _fixed_violations(
    world: World, cover: CircleCover, dense: np.ndarray, fix_circles: _Circles
) -> tuple[str, ...]:
    """Fixed obstacles (and "bounds") the robot's footprint overlaps at the dense poses."""
    found: list[str] = []
    xmin, ymin, xmax, ymax = world.bounds
    box = shapely.box(xmin, ymin, xmax, ymax)
    centres, radii = _robot_circles(cover, dense)
    outside = np.any(
        (centres[:, :, 0] - radii < xmin)
        | (centres[:, :, 1] - radii < ymin)
        | (centres[:, :, 0] + radii > xmax)
        | (centres[:, :, 1] + radii > ymax),
        axis=1,
    )
    for k in np.flatnonzero(outside):
        if not box.buffer(1e-9).contains(footprint(world.robot.shape, dense[k])):
            found.append("bounds")
            break
    fixed = world.fixed
    if len(fix_circles.radii):
        depth = _depth_per_obstacle(cover, dense, fix_circles, len(fixed))
        for j in np.flatnonzero(np.any(depth > TOUCH_DEPTH, axis=0)):
            polygon = footprint(fixed[j].shape, fixed[j].pose)
            for k in np.flatnonzero(depth[:, j] > TOUCH_DEPTH):
                if footprint(world.robot.shape, dense[k]).intersection(polygon).area > 1e-9:
                    found.append(fixed[j].id)
                    break
    return tuple(found)


def _pack(xs: np.ndarray, us: np.ndarray) -> np.ndarray:
    """Stage-wise variables x0 u0 x1 u1 ... x_L."""
    parts = []
    for k in range(len(us)):
        parts += [xs[k], us[k]]
    parts.append(xs[len(us)])
    return np.concatenate(parts)


def _unpack(w: np.ndarray, L: int, nu: int) -> tuple[np.ndarray, np.ndarray]:
    stride = 3 + nu
    body = w[: L * stride].reshape(L, stride)
    xs = np.vstack([body[:, :3], w[L * stride :].reshape(1, 3)])
    return xs, body[:, 3:].copy()


def _shift_multipliers(lam: np.ndarray, head: int, stride: int, L: int) -> np.ndarray:
    """Shift per-stage multiplier blocks one stage forward (the last block repeats)."""
    out = lam.copy()
    body = lam[head : head + L * stride].reshape(L, stride)
    shifted = np.vstack([body[1:], body[-1:]])
    out[head : head + L * stride] = shifted.ravel()
    return out


__all__ = [
    "STATUSES",
    "CancelToken",
    "OverlapOptions",
    "OverlapResult",
    "OverlapSolver",
    "SolverStructure",
    "cache_dir",
    "clear_solver_cache",
    "get_solver",
    "prepare_overlap_solver",
    "robot_cover",
    "run_overlap_stage",
    "structure_for",
]
