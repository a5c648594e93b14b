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
``McrCost.smooth``, 5 cm), the weight ``M_i * weight * eta^2`` is
scaled by ``McrCost.scale`` (1e-3: a saturated sample then costs ``10 M_i weight``,
comparable with the progress terms), and when the robot is held up in front of
untouched obstacles (it moved less than 10 % of its top speed over
``McrCost.patience`` steps) their weights are multiplied by ``McrCost.relax`` each step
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

Where the goal parameter points (the goal, a grid guide round fixed walls, MCR's
weighted route, or a given route) is :mod:`cdviz.overlap.steering`.

**Bounded.** Every solver call is capped (``NlpSolver.max_iter``; IPOPT also by
``max_wall_time`` of wall and CPU time, and it stops after the iteration in which
the run's cancel turns true), a step that hits a cap is a failed step, and the
steering grids are sized from the world within ``steering.GUIDE_CELLS``.

**Build once, solve many.** The NLP depends only on a :class:`SolverStructure`
(robot model and dt, robot cover, horizon, obstacle budgets, interpolation,
solver); everything that changes between MPC steps or edits is a parameter.
Solvers are kept in a :class:`SolverCache` (the library default, or one the caller
holds and warms with :meth:`SolverCache.prepare`), and with ``compile`` set the
NLP's functions are compiled with gcc into a shared library cached on disk.

The package, by concern: :mod:`.options` (what can be asked, what is answered),
:mod:`.nlp` (the formulation), :mod:`.codegen` (gcc, disk and in-process caches),
:mod:`.mpc` (the receding-horizon loop), :mod:`.steering` (guide, routes),
:mod:`.circles` (culling and depths in numpy).
"""

from __future__ import annotations

from cdviz.overlap.codegen import DEFAULT_CACHE, OverlapSolver, SolverCache, cache_dir
from cdviz.overlap.mpc import run_overlap_stage
from cdviz.overlap.nlp import SolverStructure, robot_cover, structure_for
from cdviz.overlap.options import (
    STATUSES,
    Budgets,
    McrCost,
    NlpSolver,
    OverlapOptions,
    OverlapResult,
    StallRule,
    Steering,
)

__all__ = [
    "DEFAULT_CACHE",
    "STATUSES",
    "Budgets",
    "McrCost",
    "NlpSolver",
    "OverlapOptions",
    "OverlapResult",
    "OverlapSolver",
    "SolverCache",
    "SolverStructure",
    "StallRule",
    "Steering",
    "cache_dir",
    "robot_cover",
    "run_overlap_stage",
    "structure_for",
]
