"""The state of one overlap-stage run: what stays fixed (:class:`Run`), what each
MPC step changes (:class:`LoopState`), and how both are set up (:func:`set_up`)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import casadi as cs
import numpy as np

from cdviz.dynamics import RobotModel
from cdviz.geometry import CircleCover, tight_cover
from cdviz.overlap.circles import Circles, Segments, segment_clearance
from cdviz.overlap.codegen import OverlapSolver, SolverCache
from cdviz.overlap.nlp import (
    W_NAMES,
    SolverStructure,
    pack,
    robot_cover,
    robot_model_for,
)
from cdviz.overlap.options import OverlapOptions
from cdviz.overlap.steering import SteeringPlan, choose_steering
from cdviz.world import PlannerSettings, World


@dataclass(frozen=True)
class Run:
    """What stays fixed during one run."""

    world: World
    settings: PlannerSettings
    options: OverlapOptions
    """The caller's options with ``fixed_margin`` grown by the chord sagitta."""
    solver: OverlapSolver
    model: RobotModel
    cover: CircleCover
    goal: np.ndarray  # (3,)
    movable_circles: Circles
    fixed_circles: Circles
    """Tight circle covers of the fixed obstacles: the guide grid and the violation
    check's broad phase."""
    fixed_segments: Segments
    """The fixed obstacles exactly (edges): what the NLP's fixed slots hold."""
    slot_margin: float
    """Clearance the fixed slots keep [m]: the caller's ``fixed_margin``. The NLP keeps
    each chord between samples clear and adds the arc's deviation from it itself."""
    weights: np.ndarray  # (n_movable,) obstacle weights
    goal_gap: np.ndarray  # (n_fixed segments,) clearance of the robot at the goal
    u_max: np.ndarray  # (nu,)
    bounds: tuple[cs.DM, cs.DM, cs.DM, cs.DM]  # lbx, ubx, lbg, ubg (converted once)
    steering: SteeringPlan
    reach: float
    """How far the horizon gets at top speed, 70 % of it [m]: the guide's look-ahead."""
    lookahead: float
    """How far along a route the carrot is [m]."""
    max_steps: int
    warm_multipliers: bool
    """fatrop (through casadi) ignores initial multipliers (measured: identical
    iterates), so only IPOPT gets them; converting them costs time every step."""
    verbose: bool
    cache: SolverCache | None = None
    """Where the IPOPT fallback solver comes from (``NlpSolver.fallback``); None: no
    fallback."""

    @property
    def objective(self) -> str:
        return self.settings.objective

    @property
    def fixed(self) -> bool:
        """Whether fixed-obstacle slots are in play."""
        return bool(self.solver.structure.fixed_budget and len(self.fixed_segments.radii))


@dataclass
class LoopState:
    """What changes from one MPC step to the next."""

    x: np.ndarray  # (3,) the current pose
    p: np.ndarray  # (n_p,) the NLP's parameters
    plan_x: np.ndarray  # (L + 1, 3) the current (shifted) plan
    plan_u: np.ndarray  # (L, nu)
    w0: np.ndarray  # (n_w,) the next solve's initial guess
    lam_g0: np.ndarray  # (n_g,) its multipliers (IPOPT only)
    lam_x0: np.ndarray  # (n_w,)
    lam_g: np.ndarray  # (n_g,) the last accepted solve's multipliers
    lam_x: np.ndarray  # (n_w,)
    touched: np.ndarray  # (n_movable,) bool: eta = 0 for these (MCR)
    best_distance: float
    """The least distance to go so far [m] (along the route, if one is followed)."""
    status: str
    message: str
    relax: float = 1.0
    """MCR: factor on the untouched obstacles' weights while the robot is held up."""
    guided: bool = False
    """Whether the grid guide has taken over (after half a stall window)."""
    best_step: int = 0
    """The step at which ``best_distance`` last improved."""
    iterations: int = 0
    failures: int = 0
    consecutive_failures: int = 0
    states: list[np.ndarray] = field(default_factory=list)
    controls: list[np.ndarray] = field(default_factory=list)
    step_ms: list[float] = field(default_factory=list)
    step_cpu_ms: list[float] = field(default_factory=list)


@dataclass(frozen=True)
class Solve:
    """One MPC step's solve."""

    result: dict[str, Any]
    stats: dict[str, Any]
    w: np.ndarray  # (n_w,) the solver's iterate
    violation: float  # constraint violation of a failed solve (0 when it succeeded)

    @property
    def ok(self) -> bool:
        return bool(self.stats.get("success", False))

    @property
    def usable(self) -> bool:
        """Converged, or a finite iterate that (nearly) satisfies the constraints."""
        return self.ok or (self.violation < 1e-3 and bool(np.all(np.isfinite(self.w))))


def set_up(
    world: World,
    settings: PlannerSettings,
    options: OverlapOptions,
    solver: OverlapSolver,
    verbose: bool,
    max_steps: int | None,
    cache: SolverCache | None = None,
) -> tuple[Run, LoopState]:
    """Everything fixed for the run, and the loop state before the first step.

    ``cache`` supplies the IPOPT solver that retries failed fatrop steps.
    """
    s = solver.structure
    model = robot_model_for(world, settings)
    cover = robot_cover(world, options)
    start = np.asarray(world.robot.start, dtype=float)
    goal = np.asarray(world.robot.goal, dtype=float)
    mov_circles = Circles.of(world.movable)
    # Fixed obstacles are hard constraints: a loose cover (a thin wall inside a few
    # big circles) would close off free space beside them, so they get a tight one.
    fix_circles = Circles.of(world.fixed, tight_cover)
    fix_segments = Segments.of(world.fixed)
    slot_margin = float(options.fixed_margin)
    options = dataclasses.replace(
        options, fixed_margin=_chord_margin(options.fixed_margin, model, cover, fix_circles, s)
    )
    steering = choose_steering(
        world,
        options.steering,
        settings.objective,
        cover,
        options.fixed_margin,
        fix_circles,
        mov_circles,
        start,
        goal,
    )
    reach = 0.7 * s.horizon * model.max_step_distance
    lookahead = options.steering.route_lookahead
    problem = solver.problem
    u_max = np.asarray(model.u_max)
    run = Run(
        world=world,
        settings=settings,
        options=options,
        solver=solver,
        model=model,
        cover=cover,
        goal=goal,
        movable_circles=mov_circles,
        fixed_circles=fix_circles,
        fixed_segments=fix_segments,
        slot_margin=slot_margin,
        weights=np.array([o.weight for o in world.movable]),
        goal_gap=segment_clearance(cover, goal[None, :], fix_segments)
        if len(fix_segments.radii)
        else np.zeros(0),
        u_max=u_max,
        bounds=(
            *_control_bounds(u_max, s.horizon, problem.n_w),
            cs.DM(problem.lbg),
            cs.DM(problem.ubg),
        ),
        steering=steering,
        reach=reach,
        lookahead=reach if lookahead is None else lookahead,
        max_steps=0,  # set below, once the route's length is known
        warm_multipliers=s.solver == "ipopt",
        verbose=verbose,
        cache=cache if options.nlp.fallback and s.solver == "fatrop" else None,
    )
    return _initial_state(run, start, max_steps)


def _chord_margin(
    margin: float, model: RobotModel, cover: CircleCover, fixed: Circles, s: SolverStructure
) -> float:
    """The fixed margin plus the sagitta a chord between two samples can cut into a
    circle: fixed covers are only checked at the sample points [m]."""
    if not len(fixed.radii):
        return margin
    spacing = model.max_step_distance / (s.interpolation + 1)
    radius = float(np.min(cover.radii_array) + np.min(fixed.radii))
    half = min(spacing / 2, radius)
    return margin + radius - math.sqrt(radius**2 - half**2)


def _control_bounds(u_max: np.ndarray, L: int, n_w: int) -> tuple[cs.DM, cs.DM]:
    """Box limits on every u_k in the stage-wise variables x0 u0 x1 u1 ... x_L."""
    nu = len(u_max)
    lbx = np.full(n_w, -np.inf)
    ubx = np.full(n_w, np.inf)
    for k in range(L):
        i = k * (3 + nu) + 3
        lbx[i : i + nu] = -u_max
        ubx[i : i + nu] = u_max
    return cs.DM(lbx), cs.DM(ubx)


def _initial_state(run: Run, start: np.ndarray, max_steps: int | None) -> tuple[Run, LoopState]:
    """Standing still at the start (feasible for every model), and the step limit."""
    s = run.solver.structure
    problem = run.solver.problem
    lay = problem.layout
    route = run.steering.route
    p = np.zeros(lay.n_p)
    p[lay.i_goal : lay.i_goal + 3] = run.goal
    u_scale = np.zeros(3)
    u_scale[: s.nu] = 1.0 / run.u_max
    p[lay.i_w : lay.i_w + len(W_NAMES)] = [
        run.settings.M_x,
        run.settings.M_g,
        run.options.terminal_delta,
        run.settings.M_u,
        run.options.mcr.eps,
        *u_scale,
        run.options.mcr.smooth,
    ]
    touched = np.zeros(len(run.world.movable), dtype=bool)
    if route is not None and run.objective == "mcr" and run.steering.release:
        # The route removes these anyway: no reason to go round them.
        released = set(run.steering.release)
        touched = np.array([o.id in released for o in run.world.movable], dtype=bool)

    distance0 = float(np.linalg.norm(run.goal[:2] - start[:2]))
    step_length = max(run.model.max_step_distance, 1e-6)
    if max_steps is None:
        max_steps = run.options.budgets.max_steps
    if max_steps is None:
        max_steps = int(3 * distance0 / step_length) + 50
        if route is not None:
            # Following a route: as many steps as its length needs.
            max_steps = max(max_steps, int(3 * route.remaining / step_length) + 50)
    status = "step_limit"
    message = f"stopped after {max_steps} MPC steps without reaching the goal"
    if distance0 <= run.options.stall.goal_tolerance:
        status, message = "reached_goal", "the start is already at the goal"
        max_steps = 0

    plan_x = np.tile(start, (s.horizon + 1, 1))
    plan_u = np.zeros((s.horizon, s.nu))
    state = LoopState(
        x=start.copy(),
        p=p,
        plan_x=plan_x,
        plan_u=plan_u,
        w0=pack(plan_x, plan_u),
        lam_g0=np.zeros(problem.n_g),
        lam_x0=np.zeros(problem.n_w),
        lam_g=np.zeros(problem.n_g),
        lam_x=np.zeros(problem.n_w),
        touched=touched,
        best_distance=distance0 if route is None else max(distance0, route.remaining),
        status=status,
        message=message,
        states=[start.copy()],
    )
    return dataclasses.replace(run, max_steps=max_steps), state
