"""The overlap stage's NLP: one horizon of the MPC as a CasADi problem.

:class:`SolverStructure` is everything the NLP's code depends on (robot model and
dt, robot cover, horizon, obstacle budgets, interpolation, solver); everything that
changes between MPC steps or edits (start, goal, weights, the ``K`` nearest obstacle
circles, ``eta``, bounds) is a parameter, laid out by :func:`layout`. The cost and
constraints are written once per stage (:func:`stage_functions`) and mapped over the
horizon (:func:`build_problem`); :func:`library_functions` adds hand-assembled
derivatives for code generation (see :mod:`.codegen`).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as cs
import numpy as np

from cdviz.dynamics import RobotModel, robot_model
from cdviz.geometry import CircleCover, circle_cover, default_cover
from cdviz.overlap.options import OverlapOptions
from cdviz.world import PlannerSettings, World

STATE_DELTA = 1.0  # [m] where the smooth distance of the state term turns quadratic
ROTATION_SHARE = 0.1  # weight of the goal heading relative to the goal position
CASADI_VERSION = str(cs.CasadiMeta.version())
SQRT_EPS = 1e-9  # keeps the distance differentiable when two centres coincide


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
    max_wall_time: float
    """Wall-time cap of one solver call [s] (IPOPT only; see ``NlpSolver``)."""

    @property
    def nu(self) -> int:
        return 2 if self.model == "unicycle" else 3

    def key(self) -> str:
        """A hash of the structure, the casadi version and the source it is built from."""
        text = json.dumps(
            {
                "structure": dataclasses.asdict(self),
                "casadi": CASADI_VERSION,
                "source": _source_hash(),
            },
            sort_keys=True,
        )
        return hashlib.sha256(text.encode()).hexdigest()[:24]


@functools.lru_cache(maxsize=1)
def _source_hash() -> str:
    """Hash of the code the generated C depends on: the formulation, its code
    generation and the robot models (read once, so it describes the running code).

    Only the code is hashed, not its comments and docstrings: a cold compile of every
    structure takes the test suite about four minutes, too much for a reworded line."""
    from cdviz import dynamics

    here = Path(__file__)
    digest = hashlib.sha256()
    # read, not imported: codegen builds on this module
    for path in (here, here.with_name("codegen.py"), Path(dynamics.__file__)):
        digest.update(code_fingerprint(path.read_text()).encode())
    return digest.hexdigest()


def code_fingerprint(source: str) -> str:
    """The module's syntax tree without its bare strings (docstrings, attribute
    docstrings): equal for sources that differ only in those, comments or layout."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        for field in ("body", "orelse", "finalbody"):
            statements = getattr(node, field, None)
            if not isinstance(statements, list) or not statements:
                continue
            kept = [s for s in statements if not _is_bare_string(s)]
            setattr(node, field, kept or [ast.Pass()])
    return ast.dump(tree, annotate_fields=False)


def _is_bare_string(statement: ast.AST) -> bool:
    """A string expression statement: a docstring, which does nothing when run."""
    return (
        isinstance(statement, ast.Expr)
        and isinstance(statement.value, ast.Constant)
        and isinstance(statement.value.value, str)
    )


def structure_for(
    world: World, settings: PlannerSettings | None = None, options: OverlapOptions | None = None
) -> SolverStructure:
    """The solver structure the overlap stage uses for this world and these settings."""
    settings = settings or world.planner
    options = options or OverlapOptions()
    model = robot_model_for(world, settings)
    cover = robot_cover(world, options)
    if options.budgets.interpolation is None:
        spacing = 2.0 * min(cover.radii)
        interpolation = max(0, min(4, math.ceil(model.max_step_distance / spacing) - 1))
    else:
        interpolation = options.budgets.interpolation
    return SolverStructure(
        model=model.name,
        dt=float(settings.dt),
        robot_centers=tuple((round(x, 12), round(y, 12)) for x, y in cover.centers),
        robot_radii=tuple(round(r, 12) for r in cover.radii),
        horizon=int(settings.horizon),
        # The shortest-path baseline needs no movable slots; a world without fixed
        # obstacles no fixed slots (fewer terms make every iteration cheaper).
        obstacle_budget=int(options.budgets.movable)
        if settings.objective != "shortest" and world.movable
        else 0,
        fixed_budget=int(options.budgets.fixed) if world.fixed else 0,
        interpolation=int(interpolation),
        overlap=OVERLAP_KIND[settings.objective],
        solver=options.nlp.name,
        max_iter=int(options.nlp.max_iter),
        tol=float(options.nlp.tol),
        max_wall_time=float(options.nlp.max_wall_time),
    )


def robot_cover(world: World, options: OverlapOptions | None = None) -> CircleCover:
    """The circles that stand for the robot in the NLP."""
    options = options or OverlapOptions()
    if options.budgets.robot_circles is None:
        return default_cover(world.robot.shape)
    return circle_cover(world.robot.shape, options.budgets.robot_circles)


def robot_model_for(world: World, settings: PlannerSettings) -> RobotModel:
    return robot_model(world.robot.model, settings.dt, world.robot.limits)


# Parameter layout: start (3), goal (3), weights, movable slots, fixed slots, bounds.
W_NAMES = ("M_x", "M_g", "delta_t", "M_u", "mcr_eps", "u_scale0", "u_scale1", "u_scale2", "smooth")
MOVABLE_FIELDS = 4  # cx, cy, r, weight
OVERLAP_KIND = {"mcd": "depth", "mcr": "saturating", "shortest": "none"}
FIXED_FIELDS = 5  # ax, ay, bx, by, r: a segment with a radius (a fixed obstacle's edge)
CHORD_EPS = 1e-6
"""[m^2] Keeps the projection onto a robot circle's chord defined when it has no
length; it can overstate a vertex's distance to the chord by at most
sqrt(CHORD_EPS) / 2 = 0.5 mm, well inside the fixed margin."""


@dataclass(frozen=True)
class Layout:
    """Where each parameter block starts in p."""

    n_p: int
    i_start: int
    i_goal: int
    i_w: int
    i_mov: int
    i_fix: int
    i_bounds: int


def layout(s: SolverStructure) -> Layout:
    i_start = 0
    i_goal = 3
    i_w = 6
    i_mov = i_w + len(W_NAMES)
    i_fix = i_mov + MOVABLE_FIELDS * s.obstacle_budget
    i_bounds = i_fix + FIXED_FIELDS * s.fixed_budget
    return Layout(i_bounds + 4, i_start, i_goal, i_w, i_mov, i_fix, i_bounds)


@dataclass(frozen=True)
class NlpProblem:
    """The horizon's NLP (symbolic) with its constraint bounds and sizes."""

    structure: SolverStructure
    layout: Layout
    nlp: dict[str, cs.MX]
    """nlpsol's ``x``, ``f``, ``g``, ``p``."""
    lbg: np.ndarray
    ubg: np.ndarray
    equality: list[bool]
    """Which rows of g are equalities (fatrop's structure detection needs it)."""
    n_h: int
    """Path constraints per stage."""
    n_w: int
    """Decision variables: (3 + nu) L + 3."""
    n_g: int
    """Constraint rows."""


# The stage function maps (x_k, u_k, p) to the stage cost, x_{k+1} and the
# path constraints at the sample points in (x_k, x_{k+1}].
def stage_functions(s: SolverStructure) -> tuple[cs.Function, cs.Function]:
    """The stage function (cost, x_{k+1}, path constraints h) and the terminal cost."""
    lay = layout(s)
    model = robot_model(s.model, s.dt)
    x = cs.SX.sym("x", 3)
    u = cs.SX.sym("u", s.nu)
    p = cs.SX.sym("p", lay.n_p)
    x_next = model.step(x, u)
    goal = p[lay.i_goal : lay.i_goal + 3]
    w = p[lay.i_w : lay.i_w + len(W_NAMES)]
    m_x, m_u, eps = w[0], w[3], w[4]
    u_scale = w[5 : 5 + s.nu]
    mov = cs.reshape(
        p[lay.i_mov : lay.i_mov + MOVABLE_FIELDS * s.obstacle_budget],
        MOVABLE_FIELDS,
        s.obstacle_budget,
    )
    fix = cs.reshape(
        p[lay.i_fix : lay.i_fix + FIXED_FIELDS * s.fixed_budget],
        FIXED_FIELDS,
        s.fixed_budget,
    )
    bounds = p[lay.i_bounds : lay.i_bounds + 4]
    centres = [(float(bx), float(by)) for bx, by in s.robot_centers]
    radii = np.asarray(s.robot_radii, dtype=float)

    n_samples = s.interpolation + 1
    fractions = [(j + 1) / n_samples for j in range(n_samples)]
    overlap = 0
    constraints = []
    deviation = _path_deviation(s, u, n_samples)
    # Each robot circle's centre at the previous sample (the stage's start first):
    # the fixed rows keep the whole chord between samples clear, not just its ends.
    c0, s0 = cs.cos(x[2]), cs.sin(x[2])
    previous = [(x[0] + c0 * bx - s0 * by, x[1] + s0 * bx + c0 * by) for bx, by in centres]
    for fraction in fractions:
        pose = x + fraction * (x_next - x) if fraction < 1 else x_next
        c, sn = cs.cos(pose[2]), cs.sin(pose[2])
        for a, ((bx, by), ra) in enumerate(zip(centres, radii, strict=True)):
            cx = pose[0] + c * bx - sn * by
            cy = pose[1] + sn * bx + c * by
            if s.obstacle_budget:
                d = cs.sqrt((cx - mov[0, :]) ** 2 + (cy - mov[1, :]) ** 2 + SQRT_EPS)
                signed = ra + mov[2, :] - d
                if s.overlap == "depth":
                    h = cs.fmax(0, signed)
                else:
                    # A smooth max(0, .): the saturating cost is so steep at contact
                    # that a kink there stalls Newton's method.
                    depth = 0.5 * (signed + cs.sqrt(signed**2 + w[8] ** 2 + SQRT_EPS))
                    h = depth / (depth + eps)
                overlap += cs.sum2(mov[3, :] * h**2)
            if s.fixed_budget:
                constraints += _fixed_rows(
                    (cx, cy), previous[a], fix, ra + deviation(math.hypot(bx, by))
                )
                previous[a] = (cx, cy)
            constraints.append(
                cs.vertcat(cx - ra - bounds[0], cy - ra - bounds[1]),
            )
            constraints.append(
                cs.vertcat(bounds[2] - cx - ra, bounds[3] - cy - ra),
            )
    distance = cs.sqrt(cs.sumsqr(x_next[:2] - goal[:2]) + STATE_DELTA**2) - STATE_DELTA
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
    terminal_cost = w[1] * (huber + ROTATION_SHARE * 2 * (1 - cs.cos(xt[2] - goal_t[2])))
    terminal = cs.Function("cdviz_overlap_terminal", [xt, p], [terminal_cost], ["x", "p"], ["cost"])
    return stage, terminal


def _segment_distance(
    px: Any, py: Any, ax: Any, ay: Any, bx: Any, by: Any, eps: float = 0.0
) -> cs.SX:
    """Distance from the point (px, py) to the segment a-b (elementwise) [m]."""
    ex, ey = bx - ax, by - ay
    t = ((px - ax) * ex + (py - ay) * ey) / (ex**2 + ey**2 + eps + SQRT_EPS)
    t = cs.fmin(1, cs.fmax(0, t))
    return cs.sqrt((px - ax - t * ex) ** 2 + (py - ay - t * ey) ** 2 + SQRT_EPS)


def _fixed_rows(
    centre: tuple[cs.SX, cs.SX], before: tuple[cs.SX, cs.SX], fix: cs.SX, reach: cs.SX
) -> list[cs.SX]:
    """Rows >= 0 that keep a robot circle's chord (before -> centre) ``reach`` [m] plus
    each slot's radius away from each fixed slot's segment.

    Two segments that do not cross are as far apart as the nearest of their four
    endpoints is from the other segment: the centre (the previous sample's rows
    cover ``before``) against the slot's segment, and the slot's ends against the
    chord. Only the slot's start gets a row: a polygon's edges run round its ring, so
    an edge's end is the next edge's start, and culling (``fixed_slots``) takes that
    edge too whenever the vertex is near (it is at least as near as the vertex); a
    circle's segment has one point. Dropping the end's row saves a third of the
    fixed rows (measured: about 20 % of stage-1 CPU time on worlds with walls). The
    segments cannot cross while both chord ends keep ``reach`` from the segment and
    the chord is shorter than 2 ``reach`` (the sample spacing).
    """
    cx, cy = centre
    px, py = before
    at_sample = _segment_distance(cx, cy, fix[0, :], fix[1, :], fix[2, :], fix[3, :])
    start_to_chord = _segment_distance(fix[0, :], fix[1, :], px, py, cx, cy, CHORD_EPS)
    return [(d - reach - fix[4, :]).T for d in (at_sample, start_to_chord)]


def _path_deviation(s: SolverStructure, u: cs.SX, n_samples: int) -> Callable[[float], Any]:
    """How far a robot circle at offset b [m] from the origin can stray from the chord
    between two samples, as a function of b, under the control u [m].

    The samples interpolate the pose linearly, so an offset circle runs on an arc of
    radius b turning by w dt / n between samples (sagitta <= b (w dt / n)^2 / 8), and
    the real origin leaves the straight line between the step's ends by at most the
    sagitta of its own arc (``RobotModel.chord_deviation``: speed |w| dt^2 / 8).
    """
    if s.model == "dct":
        turn_per_sample = cs.sqrt(u[2] ** 2 + SQRT_EPS) / n_samples
        origin: Any = 0.0
    else:
        turn = cs.sqrt(u[-1] ** 2 + SQRT_EPS)
        moving = u[0] ** 2 + u[1] ** 2 if s.model == "omni" else u[0] ** 2
        speed = cs.sqrt(moving + SQRT_EPS)
        turn_per_sample = turn * s.dt / n_samples
        origin = speed * turn * s.dt**2 / 8

    def deviation(offset: float) -> Any:
        if offset == 0.0:
            return origin
        return origin + offset * turn_per_sample**2 / 8

    return deviation


def build_problem(s: SolverStructure) -> NlpProblem:
    """The horizon's NLP in MX, stage-wise (x0 u0 x1 u1 ... x_L) as fatrop needs."""
    L = s.horizon
    nu = s.nu
    stage, terminal = stage_functions(s)
    n_h = stage.size1_out(2)
    p = cs.MX.sym("p", layout(s).n_p)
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
        lbg += [0.0] * 3 + [0.0] * n_h
        ubg += [0.0] * 3 + [math.inf] * n_h
        equality += [True] * 3 + [False] * n_h
    variables.append(xs[L])
    objective = cs.sum2(cost) + terminal(xs[L], p)
    nlp = {"x": cs.vertcat(*variables), "f": objective, "g": cs.vertcat(*constraints), "p": p}
    return NlpProblem(
        structure=s,
        layout=layout(s),
        nlp=nlp,
        lbg=np.asarray(lbg),
        ubg=np.asarray(ubg),
        equality=equality,
        n_h=n_h,
        n_w=(3 + nu) * L + 3,
        n_g=len(lbg),
    )


@dataclass(frozen=True)
class _StageDerivatives:
    """Per-stage SX functions of z = (x, u) and their derivatives (mapped over L later)."""

    val: cs.Function  # (z, p) -> cost, x_next, h
    jac: cs.Function  # (z, p) -> grad cost, [-d x_next / dz; dh / dz]
    grad_l: cs.Function  # (z, p, lam_f, lam_gap, lam_h) -> grad of the stage Lagrangian
    hess_l: cs.Function  # same inputs -> (grad, Hessian) of the stage Lagrangian
    t_val: cs.Function  # (x_L, p) -> terminal cost
    t_jac: cs.Function  # (x_L, p) -> its gradient
    t_hess: cs.Function  # (x_L, p, lam_f) -> lam_f * (gradient, Hessian)


def _stage_derivatives(s: SolverStructure, n_h: int, n_p: int) -> _StageDerivatives:
    nz = 3 + s.nu
    stage, terminal = stage_functions(s)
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

    return _StageDerivatives(f_val, f_jac, f_grad_l, f_hess_l, t_val, t_jac, t_hess)


def library_functions(problem: NlpProblem) -> list[cs.Function]:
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
    s = problem.structure
    L = s.horizon
    nz = 3 + s.nu
    n_h = problem.n_h
    n_p = problem.layout.n_p
    d = _stage_derivatives(s, n_h, n_p)
    f_val, f_jac, f_grad_l, f_hess_l = d.val, d.jac, d.grad_l, d.hess_l
    t_val, t_jac, t_hess = d.t_val, d.t_jac, d.t_hess

    # MX assembly.
    w = cs.MX.sym("x", problem.n_w)
    pm = cs.MX.sym("p", n_p)
    lf = cs.MX.sym("lam_f")
    lg = cs.MX.sym("lam_g", problem.n_g)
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
    j_const = cs.DM(cs.Sparsity.triplet(problem.n_g, problem.n_w, rows, cols), 1.0)

    grad_c, jac_blocks = f_jac.map("map_jac", "serial", L, [1], [])(zs, pm)
    blocks = cs.horzsplit(jac_blocks, nz)
    jac_var = cs.vertcat(
        cs.MX(3, problem.n_w),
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

    return _named_functions(
        s.solver,
        (w, pm, lf, lg),
        f_expr=f_expr,
        g_expr=g_expr,
        grad_f=grad_f,
        jac_g=jac_g,
        hess=hess,
        grad_gamma=grad_gamma,
        grad_gamma_h=grad_gamma_h,
        grad_gamma_p=grad_gamma_p,
    )


def _named_functions(
    solver: str,
    symbols: tuple[cs.MX, cs.MX, cs.MX, cs.MX],
    *,
    f_expr: cs.MX,
    g_expr: cs.MX,
    grad_f: cs.MX,
    jac_g: cs.MX,
    hess: cs.MX,
    grad_gamma: cs.MX,
    grad_gamma_h: cs.MX,
    grad_gamma_p: cs.MX,
) -> list[cs.Function]:
    """The functions under the names and signatures nlpsol looks up in a library."""
    w, pm, lf, lg = symbols
    # fatrop and ipopt look up slightly different signatures.
    if solver == "ipopt":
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


def pack(xs: np.ndarray, us: np.ndarray) -> np.ndarray:
    """Stage-wise variables x0 u0 x1 u1 ... x_L."""
    parts = []
    for k in range(len(us)):
        parts += [xs[k], us[k]]
    parts.append(xs[len(us)])
    return np.concatenate(parts)


def unpack(w: np.ndarray, L: int, nu: int) -> tuple[np.ndarray, np.ndarray]:
    """States (L + 1, 3) and controls (L, nu) from stage-wise variables."""
    stride = 3 + nu
    body = w[: L * stride].reshape(L, stride)
    xs = np.vstack([body[:, :3], w[L * stride :].reshape(1, 3)])
    return xs, body[:, 3:].copy()


def shift_multipliers(lam: np.ndarray, head: int, stride: int, L: int) -> np.ndarray:
    """Shift per-stage multiplier blocks one stage forward (the last block repeats)."""
    out = lam.copy()
    body = lam[head : head + L * stride].reshape(L, stride)
    shifted = np.vstack([body[1:], body[-1:]])
    out[head : head + L * stride] = shifted.ravel()
    return out
