"""The receding-horizon loop: set parameters, solve, execute the first control, repeat.

A run is :func:`run_overlap_stage`. What stays fixed during a run is a
:class:`~cdviz.overlap.run_state.Run` (set up once by ``set_up``); what changes
from step to step is a :class:`~cdviz.overlap.run_state.LoopState`. One MPC step
(:func:`_mpc_step`) is four small steps:

1. :func:`_set_parameters`: start, steered goal, the K nearest movable circles, bounds;
2. :func:`_solve_culled`: solve, adding fixed circles the plan runs into (up to 3 tries);
   a fatrop solve that fails is retried with IPOPT (:func:`_solve_fallback`);
3. :func:`_accept`: keep the new plan, or the shifted old one if the solve failed;
4. :func:`_execute`: apply u_0, update MCR's eta and relaxation, shift the warm start;

then :func:`_arrived_or_stuck` decides whether the run ends. :func:`_finish` measures
the executed trajectory and checks it against the fixed obstacles with shapely.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import casadi as cs
import numpy as np

from cdviz.cancel import Cancel
from cdviz.overlap.circles import (
    FAR,
    clearance,
    depth_per_obstacle,
    fixed_slots,
    fixed_violations,
    interpolate,
    relaxed_bounds,
    segment_clearance,
    subset,
)
from cdviz.overlap.codegen import DEFAULT_CACHE, OverlapSolver, SolverCache, fallback_structure
from cdviz.overlap.nlp import MOVABLE_FIELDS, pack, shift_multipliers, structure_for, unpack
from cdviz.overlap.options import OverlapOptions, OverlapResult
from cdviz.overlap.run_state import LoopState, Run, Solve, set_up
from cdviz.tolerances import TOUCH_DEPTH
from cdviz.world import PlannerSettings, World

Progress = Callable[[int, int], None]


def run_overlap_stage(
    world: World,
    settings: PlannerSettings | None = None,
    *,
    progress: Progress | None = None,
    cancel: Cancel | None = None,
    verbose: bool = False,
    max_steps: int | None = None,
    options: OverlapOptions | None = None,
    cache: SolverCache | None = None,
) -> OverlapResult:
    """Run the receding-horizon NMPC from the world's start towards its goal.

    Args:
        world: the problem.
        settings: objective, horizon and weights; default ``world.planner``.
        progress: called after every MPC step with (step, max_steps).
        cancel: a :class:`cdviz.cancel.CancelToken` (or anything with a ``cancelled``
            flag), checked before every MPC step; a cancelled run returns
            status ``"cancelled"`` with the trajectory so far. A step is bounded by
            the solver caps (``NlpSolver.max_iter``, ``max_wall_time``), so a cancel
            takes effect at the next step boundary.
        verbose: print the solver's iteration log and a line per step.
        max_steps: MPC step limit (overrides ``options.budgets.max_steps``).
        options: solver knobs.
        cache: where built solvers are kept; default :data:`DEFAULT_CACHE`.

    Returns:
        The executed trajectory, its overlaps, status and timings.
    """
    settings = settings or world.planner
    options = options or OverlapOptions()
    cache = DEFAULT_CACHE if cache is None else cache
    if settings.objective not in ("mcd", "mcr", "shortest"):
        raise ValueError(f"unknown objective {settings.objective!r}; allowed: mcd, mcr, shortest")
    structure = structure_for(world, settings, options)
    t_build = time.perf_counter()
    solver, _built = cache.get(structure, options, verbose)
    build_s = time.perf_counter() - t_build
    with solver.lock:
        run, state = set_up(world, settings, options, solver, verbose, max_steps, cache)
        t_loop = time.perf_counter()
        for step in range(run.max_steps):
            if cancel is not None and cancel.cancelled:
                state.status, state.message = "cancelled", f"cancelled after {step} MPC steps"
                break
            if _mpc_step(run, state, step, progress, cancel):
                break
        solve_s = time.perf_counter() - t_loop
        return _finish(run, state, build_s, solve_s)


# --------------------------------------------------------------------------- one MPC step


def _mpc_step(
    run: Run, state: LoopState, step: int, progress: Progress | None, cancel: Cancel | None = None
) -> bool:
    """One MPC step from ``state.x``; True when the run ends here."""
    t_step = time.perf_counter()
    c_step = time.process_time()
    predicted = _set_parameters(run, state)
    solve = _solve_culled(run, state, predicted, step, cancel)
    _accept(run, state, solve)
    if state.consecutive_failures > run.options.stall.max_failures:
        _record_time(state, t_step, c_step)
        x = state.x
        state.status = "solver_failure"
        state.message = (
            f"{state.consecutive_failures} MPC steps in a row failed at ({x[0]:.2f}, {x[1]:.2f}): "
            f"{solve.stats.get('return_status', 'failed')}, constraint violation "
            f"{solve.violation:.2g}; no trajectory clear of fixed obstacles and bounds may exist"
        )
        return True
    _execute(run, state, step)
    _record_time(state, t_step, c_step)
    if run.verbose:
        x = state.x
        print(
            f"step {step:4d}  x=({x[0]:7.3f}, {x[1]:7.3f}, {x[2]:6.3f})  "
            f"iter {int(solve.stats.get('iter_count', 0)):3d}  {state.step_ms[-1]:6.1f} ms  "
            f"{solve.stats.get('return_status', '')}"
        )
    if progress is not None:
        progress(step + 1, run.max_steps)
    return _arrived_or_stuck(run, state, step)


def _record_time(state: LoopState, t_step: float, c_step: float) -> None:
    state.step_ms.append((time.perf_counter() - t_step) * 1e3)
    state.step_cpu_ms.append((time.process_time() - c_step) * 1e3)


def _movable_weights(run: Run, state: LoopState) -> np.ndarray:
    """Per-obstacle weight of h(L)^2: M_i * weight (times eta^2, scaled, for mcr)."""
    if run.objective == "mcd":
        return run.settings.M_i * run.weights
    if run.objective == "mcr":
        mcr = run.options.mcr
        eta = np.where(state.touched, 0.0, mcr.eta)
        return run.settings.M_i * run.weights * eta**2 * mcr.scale * state.relax
    return np.zeros(len(run.weights))


def _set_parameters(run: Run, state: LoopState) -> np.ndarray:
    """Write this step's parameters into ``state.p``; returns the predicted poses."""
    s = run.solver.structure
    lay = run.solver.problem.layout
    p, x = state.p, state.x
    steering = run.steering
    p[lay.i_start : lay.i_start + 3] = x
    if steering.steer is not None and state.guided:
        p[lay.i_goal : lay.i_goal + 3] = steering.steer.target(x, run.reach)
    if steering.route is not None:
        p[lay.i_goal : lay.i_goal + 3] = steering.route.target(x, run.lookahead)
    predicted = interpolate(np.vstack([x[None, :], state.plan_x[1:]]), s.interpolation)
    slots = _movable_slots(run, predicted, _movable_weights(run, state))
    p[lay.i_mov : lay.i_mov + slots.size] = slots.ravel()
    p[lay.i_bounds : lay.i_bounds + 4] = relaxed_bounds(
        run.world.bounds, run.cover, np.vstack([x, run.goal]), run.options.fixed_margin
    )
    return predicted


def _movable_slots(run: Run, predicted: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Culling: the K movable circles nearest the predicted poses that still cost
    something, as (K, 4) slots (cx, cy, r, weight); unused slots sit far away."""
    budget = run.solver.structure.obstacle_budget
    circles = run.movable_circles
    slots = np.zeros((budget, MOVABLE_FIELDS))
    slots[:, 0:2] = FAR
    if not budget or not len(circles.radii):
        return slots
    idx = np.flatnonzero(weights[circles.owner] > 0)
    if len(idx):
        gap = clearance(run.cover, predicted, subset(circles, idx))
        chosen = idx[np.argsort(gap, kind="stable")[:budget]]
        n = len(chosen)
        slots[:n, 0:2] = circles.centers[chosen]
        slots[:n, 2] = circles.radii[chosen]
        slots[:n, 3] = weights[circles.owner[chosen]]
    return slots


def _solve_culled(
    run: Run, state: LoopState, predicted: np.ndarray, step: int, cancel: Cancel | None = None
) -> Solve:
    """Solve; if the plan runs into a fixed circle that culling left out, add the
    circles it violates to the slots and solve again (up to three solves).

    ``cancel`` is looked at after each solve: a cancelled run neither retries a failed
    fatrop solve with IPOPT nor solves again. A stalled step took two fatrop solves and
    two 300-iteration IPOPT retries, 2.2-2.6 s on sliders-s16-003, and a cancel waited
    for all of them (the planner's budget ran 1.6 s over)."""

    def cancelled() -> bool:
        return cancel is not None and bool(cancel.cancelled)

    s = run.solver.structure
    lay = run.solver.problem.layout
    x = state.x
    must: np.ndarray = np.zeros(0, dtype=int)
    solve = None
    for _attempt in range(3):
        if run.fixed:
            fslots = fixed_slots(
                run.cover,
                x,
                predicted,
                run.fixed_segments,
                run.goal_gap,
                must,
                s.fixed_budget,
                run.slot_margin,
            )
            state.p[lay.i_fix : lay.i_fix + fslots.size] = fslots.ravel()
        solve = _solve_once(run, state, step, stop=cancelled)
        state.iterations += int(solve.stats.get("iter_count", 0))
        if not solve.usable and run.cache is not None and not cancelled():
            solve = _solve_fallback(run, state, step, solve, cancelled)
        if not run.fixed or not np.all(np.isfinite(solve.w)) or cancelled():
            break
        new_x, _ = unpack(solve.w, s.horizon, s.nu)
        planned = interpolate(np.vstack([x[None, :], new_x[1:]]), s.interpolation)
        gap = segment_clearance(run.cover, planned, run.fixed_segments)
        now = segment_clearance(run.cover, x[None, :], run.fixed_segments)
        hit = np.flatnonzero(gap < np.minimum(0.0, now) - 1e-4)
        missing = np.setdiff1d(hit, must)
        if len(missing) == 0 or len(must) >= s.fixed_budget:
            break
        must = np.concatenate([must, missing])[: s.fixed_budget]
    assert solve is not None
    return solve


def _solve_fallback(
    run: Run, state: LoopState, step: int, failed: Solve, stop: Callable[[], bool]
) -> Solve:
    """Retry a failed fatrop solve with IPOPT on the same NLP and parameters.

    fatrop's interior point can stall from the standing start when a small fixed
    obstacle lies ahead (issue 14.7: a ``dct`` robot failed at step 0) where IPOPT,
    with its restoration phase, converges. The IPOPT solver is built on first use
    (from the run's cache) and capped in iterations and wall time like any call, and
    ends after the iteration in which ``stop()`` turns true (a cancel or the planner's
    deadline, :class:`cdviz.overlap.codegen.StopCheck`).
    The retry's result is kept only if it is usable; else the fatrop one is.
    (A shorter horizon also avoids the stall: the long ``dct`` horizon reaches
    far past the goal, and its 21 stacked states start as one point.)
    """
    assert run.cache is not None
    fallback, _ = run.cache.get(fallback_structure(run.solver.structure), run.options)
    if not fallback.lock.acquire(blocking=False):
        return failed  # another run holds it; the usual failure handling applies
    try:
        solve = _solve_once(run, state, step, fallback, warm_multipliers=False, stop=stop)
    finally:
        fallback.lock.release()
    state.iterations += int(solve.stats.get("iter_count", 0))
    if run.verbose:
        print(f"step {step}: fatrop failed, IPOPT retry {solve.stats.get('return_status', '')}")
    return solve if solve.usable else failed


def _solve_once(
    run: Run,
    state: LoopState,
    step: int,
    solver: OverlapSolver | None = None,
    warm_multipliers: bool | None = None,
    stop: Callable[[], bool] | None = None,
) -> Solve:
    """One call of the NLP solver (default the run's) with the current parameters
    and warm start; an IPOPT call ends early once ``stop()`` is true."""
    solver = run.solver if solver is None else solver
    problem = solver.problem
    lbx, ubx, lbg, ubg = run.bounds
    arguments: dict[str, Any] = {"x0": state.w0, "p": state.p, "lbx": lbx, "ubx": ubx}
    if run.warm_multipliers if warm_multipliers is None else warm_multipliers:
        arguments.update(lam_g0=state.lam_g0, lam_x0=state.lam_x0)
    try:
        with solver.stopping(stop):
            result = solver.solver(**arguments, lbg=lbg, ubg=ubg)
    except RuntimeError as error:  # e.g. a NaN in an evaluation: a failed step
        if run.verbose:
            print(f"step {step}: solver error {error}")
        result = {"x": cs.DM(state.w0), "g": cs.DM.nan(problem.n_g)}
        stats: dict[str, Any] = {"success": False, "iter_count": 0, "return_status": "solver error"}
    else:
        stats = solver.solver.stats()
    w = np.asarray(result["x"]).ravel()
    violation = 0.0
    if not stats.get("success", False):
        g = np.asarray(result["g"]).ravel()
        excess = np.maximum(problem.lbg - g, g - problem.ubg)
        violation = float(np.max(np.maximum(0.0, excess), initial=0))
    return Solve(result, stats, w, violation)


def _accept(run: Run, state: LoopState, solve: Solve) -> None:
    """Take the solve's plan if it is usable; else keep the previous (shifted,
    feasible) plan, which at the first step is standing still."""
    s = run.solver.structure
    problem = run.solver.problem
    if not solve.ok:
        state.failures += 1
    if solve.usable:
        # A feasible iterate that did not converge is still a usable plan.
        state.consecutive_failures = 0
        state.plan_x, state.plan_u = unpack(solve.w, s.horizon, s.nu)
        if run.warm_multipliers and "lam_g" in solve.result:
            state.lam_g = np.asarray(solve.result["lam_g"]).ravel()
            state.lam_x = np.asarray(solve.result["lam_x"]).ravel()
        return
    state.consecutive_failures += 1
    state.lam_g = np.zeros(problem.n_g)
    state.lam_x = np.zeros(problem.n_w)
    if run.objective == "mcr":
        # The stiff MCR cost is the usual culprit: soften it for the next try.
        state.relax = max(state.relax * run.options.mcr.relax, 1e-6)


def _execute(run: Run, state: LoopState, step: int) -> None:
    """Apply the plan's first control, update MCR's costs, shift the warm start."""
    s = run.solver.structure
    x = state.x
    u0 = np.clip(state.plan_u[0], -run.u_max, run.u_max)
    x_new = np.asarray(run.model.step(x, u0)).ravel()
    state.controls.append(u0)
    state.states.append(x_new)
    if run.objective == "mcr":
        _update_mcr(run, state, x, x_new, step)
    state.x = x_new
    # Warm start from the shifted solution (multipliers included).
    plan_x = np.vstack([state.plan_x[1:], state.plan_x[-1:]])
    plan_x[0] = x_new
    state.plan_x = plan_x
    state.plan_u = np.vstack([state.plan_u[1:], state.plan_u[-1:]])
    state.w0 = pack(state.plan_x, state.plan_u)
    if run.warm_multipliers:
        state.lam_g0 = shift_multipliers(state.lam_g, 3, 3 + run.solver.problem.n_h, s.horizon)
        state.lam_x0 = shift_multipliers(state.lam_x, 0, 3 + s.nu, s.horizon)


def _update_mcr(run: Run, state: LoopState, x: np.ndarray, x_new: np.ndarray, step: int) -> None:
    """eta: an obstacle the executed motion touched costs nothing from now on (and a
    new touch resets the relaxation). Relaxation: a robot held up by untouched
    obstacles lowers their weight step by step until it breaks through the one
    cheapest to cross."""
    mcr = run.options.mcr
    if len(run.world.movable):
        seg = interpolate(np.vstack([x, x_new]), max(1, run.solver.structure.interpolation))
        depth = depth_per_obstacle(run.cover, seg, run.movable_circles, len(run.world.movable))
        now_touched = state.touched | np.any(depth > TOUCH_DEPTH, axis=0)
        if np.any(now_touched & ~state.touched):
            state.relax = 1.0
        state.touched = now_touched
    if step >= mcr.patience:
        moved = np.linalg.norm(x_new[:2] - state.states[-1 - mcr.patience][:2])
        if moved < 0.1 * mcr.patience * run.model.max_step_distance:
            state.relax = max(state.relax * mcr.relax, 1e-6)


def _arrived_or_stuck(run: Run, state: LoopState, step: int) -> bool:
    """Goal reached, or no progress for a stall window: the run ends (True). Half a
    window without progress with a guide at hand hands steering to the guide."""
    stall = run.options.stall
    x = state.x
    distance = float(np.linalg.norm(run.goal[:2] - x[:2]))
    if distance <= stall.goal_tolerance:
        state.status = "reached_goal"
        state.message = f"reached the goal in {step + 1} MPC steps"
        return True
    # Progress along a route that leads away from the goal is progress too.
    route = run.steering.route
    to_go = distance if route is None else max(distance, route.remaining)
    if to_go < state.best_distance - stall.distance:
        state.best_distance = to_go
        state.best_step = step
    elif (
        run.steering.steer is not None
        and not state.guided
        and step - state.best_step >= stall.steps // 2
    ):
        # Held up with fixed obstacles about: follow the grid path round them,
        # with a fresh stall window.
        state.guided = True
        state.best_step = step
        if run.verbose:
            print(f"step {step}: no progress, steering along the grid path")
    elif step - state.best_step >= stall.steps:
        state.status = "stalled"
        state.message = (
            f"stalled {distance:.2f} m from the goal at ({x[0]:.2f}, {x[1]:.2f}): no progress "
            f"of {stall.distance} m in {stall.steps} MPC steps"
        )
        return True
    return False


# --------------------------------------------------------------------------- the result


def _finish(run: Run, state: LoopState, build_s: float, solve_s: float) -> OverlapResult:
    """Measure the executed trajectory: overlaps, touches, fixed-obstacle violations."""
    s = run.solver.structure
    movable = run.world.movable
    status, message = state.status, state.message
    guide = run.steering.guide
    if status in ("stalled", "step_limit") and guide is not None:
        if guide.walled_off(state.x):
            message += (
                f"; fixed obstacles seem to wall off the goal (no way round them on a "
                f"{guide.res:.2f} m grid)"
            )
        elif run.steering.narrow:
            message += (
                "; the only way round the fixed obstacles found is narrower than the "
                f"clearance the planner keeps ({run.options.fixed_margin:.3f} m)"
            )
    states = np.asarray(state.states).reshape(-1, 3)
    controls = np.asarray(state.controls).reshape(-1, s.nu)
    circles = run.movable_circles
    overlaps = depth_per_obstacle(run.cover, states, circles, len(movable))
    dense = run.model.densify(states, controls, substeps=max(2, s.interpolation + 1))
    dense_depth = depth_per_obstacle(run.cover, dense, circles, len(movable))
    hits = np.any(dense_depth > TOUCH_DEPTH, axis=0)
    touched = tuple(o.id for o, hit in zip(movable, hits, strict=True) if hit)
    violations = fixed_violations(run.world, run.cover, dense, run.fixed_circles)
    if violations and status != "cancelled":
        status = "solver_failure"
        message = (
            "no trajectory clear of fixed obstacles and bounds was found: the executed "
            f"path overlaps {', '.join(violations)}"
        )
    return OverlapResult(
        status=status,
        message=message,
        states=states,
        controls=controls,
        obstacle_ids=tuple(o.id for o in movable),
        overlaps=overlaps,
        touched=touched,
        build_s=build_s,
        solve_s=solve_s,
        step_ms=tuple(state.step_ms),
        step_cpu_ms=tuple(state.step_cpu_ms),
        iterations=state.iterations,
        failures=state.failures,
        objective=run.objective,
        fixed_violations=violations,
    )
