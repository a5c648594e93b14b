"""The anytime loop: propose candidates, refine each, keep the best verified plan.

Per round (:mod:`rounds`), the grid searches (:mod:`routes`) run in a second
process (:mod:`pool`), which also drives each route into a verified plan, while
this process runs the MPC candidates, so both cores work:

1. the paper's unguided two-stage MPC (and, for MCR, the default weighted-grid
   steering of :func:`cdviz.plan.solve`);
2. the exact MCR grid route (cost 0 when a collision-free route exists: the
   ``free`` route) and, for MCD, the displacement-cost route; for MCR with
   unequal weights, the route counting obstacles; a non-circular robot first gets
   these at its start heading only (fast), then over several headings. Each is driven
   by the robot's model (in the worker) and followed by the MPC (here);
3. repair rounds: obstacles stage 2 could not clear are made fixed, and the
   round runs again on that world (a few rounds).

Every plan is checked against the original world by :func:`cdviz.plan.verify_plan`
before it can win; the best by :func:`refine.score` is returned.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from cdviz.cancel import Cancel
from cdviz.displace import BOUND_REASON
from cdviz.errors import CancelledError, CdvizError
from cdviz.geometry import footprint
from cdviz.planner.refine import (
    better,
    score,
    weighted_count,
    with_extras,
)
from cdviz.planner.rounds import run_round
from cdviz.result import Plan, mcd_cost
from cdviz.tolerances import OVERLAP_AREA
from cdviz.verify import verify_plan
from cdviz.world import PlannerSettings, World

if TYPE_CHECKING:
    from cdviz.overlap import SolverCache

Progress = Callable[[str, float], None]
OnImproved = Callable[[Plan], None]

NO_PLAN_FACTOR = 3.0
"""Without any verified plan the search still stops at this many times the budget."""
GRACE_FACTOR = 1.5
"""A run holding a verified plan still waits, up to this many times the budget, for the
worker's first grid search (the exact MCR route, or the free one): on a loaded machine
it can come in just past the budget, and it is often the best plan (abcd-disk MCD:
6.25 m against a depth route's 16 m)."""
REPAIR_ROUNDS = 3
"""Rounds of re-planning with unclearable obstacles made fixed."""


class _Budget:
    """A cancel flag for the inner stages: the caller's token, the deadline once a
    verified plan exists (before that, a candidate may finish past the budget), or
    :data:`NO_PLAN_FACTOR` times the budget in any case."""

    def __init__(
        self, outer: Cancel | None, deadline: float, hard_deadline: float, grace_deadline: float
    ):
        self.outer = outer
        self.deadline = deadline
        self.hard_deadline = hard_deadline
        self.grace_deadline = grace_deadline
        self.have_plan = False
        self.first_grid_pending = True
        """The worker's first search (the exact MCR or free route) has not reported: the
        budget waits for it up to ``grace_deadline``."""

    def past_budget(self, now: float) -> bool:
        """Whether a run holding a verified plan should stop now."""
        if now <= self.deadline:
            return False
        return not (self.first_grid_pending and now < self.grace_deadline)

    @property
    def user(self) -> bool:
        return self.outer is not None and bool(self.outer.cancelled)

    @property
    def expired(self) -> bool:
        now = time.perf_counter()
        return now > self.hard_deadline or (self.have_plan and self.past_budget(now))

    @property
    def cancelled(self) -> bool:
        return self.user or self.expired


@dataclasses.dataclass
class _Tried:
    name: str
    verified: bool
    displacement: float | None
    """MCD cost (:func:`cdviz.result.mcd_cost`: displacement [m] plus removed weight);
    None for a candidate that gave no plan (JSON has no NaN)."""
    weight: float | None
    seconds: float
    note: str

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def must_move(world: World) -> tuple[str, ...]:
    """Movable obstacles the robot overlaps at its start or goal: every plan moves them."""
    robot = world.robot
    here = [footprint(robot.shape, robot.start), footprint(robot.shape, robot.goal)]
    return tuple(
        o.id
        for o in world.movable
        if any(footprint(o.shape, o.pose).intersection(p).area > OVERLAP_AREA for p in here)
    )


class _Run:
    """One call of :func:`cdviz.planner.solve` with strategy ``best``."""

    def __init__(
        self,
        world: World,
        settings: PlannerSettings,
        time_budget: float,
        progress: Progress | None,
        on_improved: OnImproved | None,
        cancel: Cancel | None,
        on_motion: OnImproved | None = None,
        cache: SolverCache | None = None,
    ):
        self.world = world
        self.cache = cache
        self._on_motion = on_motion
        self.settings = settings
        self.objective = settings.objective
        self.t0 = time.perf_counter()
        self.budget_s = time_budget
        self.budget = _Budget(
            cancel,
            self.t0 + time_budget,
            self.t0 + NO_PLAN_FACTOR * time_budget,
            self.t0 + GRACE_FACTOR * time_budget,
        )
        self.progress = progress
        self.on_improved = on_improved
        self.best: Plan | None = None
        self.best_name = ""
        self.verified: list[Plan] = []
        """Every verified plan so far, on the original world (the shrink starts from
        the cheapest ones, not only the best: each pulls back differently)."""
        self.first_verified_s: float | None = None
        self.tried: list[_Tried] = []
        self.unclearable: Counter[str] = Counter()
        self.reasons: dict[str, str] = {}
        self.grid_notes: list[str] = []
        self.must_move = must_move(world)
        self.lock = threading.RLock()
        self.accepting = True  # False once the run has returned: late plans are dropped

    # ------------------------------------------------------------ bookkeeping

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def report(self) -> None:
        if self.progress is not None:
            self.progress("candidates", min(1.0, self.elapsed() / max(self.budget_s, 1e-9)))

    def check_cancel(self) -> None:
        if self.budget.user:
            raise CancelledError("planner cancelled")

    def out_of_time(self) -> bool:
        if self.elapsed() > NO_PLAN_FACTOR * self.budget_s:
            return True
        verified = self.best is not None and self.best.verified
        return verified and self.budget.past_budget(time.perf_counter())

    def grid_arrived(self) -> None:
        """The worker reported a search: the budget no longer waits for the first one."""
        self.budget.first_grid_pending = False

    def stop(self) -> bool:
        return bool(self.budget.cancelled)

    def first_motion(self, plan: Plan) -> None:
        """Pass the run's first trajectory to the caller's ``on_motion`` (once, and
        not after a verified plan went to ``on_improved``: that would draw an older,
        unverified path over it)."""
        with self.lock:
            call, self._on_motion = self._on_motion, None
            late = self.best is not None and self.best.verified
        if call is not None and self.accepting and not late:
            call(plan)

    def wants_motion(self) -> bool:
        """Whether the caller's ``on_motion`` still waits for a first trajectory."""
        with self.lock:
            return self._on_motion is not None and self.accepting

    def time_left(self) -> float:
        """Seconds until the budget's deadline (negative past it)."""
        return self.budget.deadline - time.perf_counter()

    def verified_plans(self) -> list[Plan]:
        """The verified plans so far, cheapest first by the objective."""
        with self.lock:
            plans = list(self.verified)
        return sorted(plans, key=lambda p: score(self.world, p, self.objective))

    def cost_bound(self) -> float | None:
        """MCD: the cost of the best verified plan (a candidate past it cannot win)."""
        with self.lock:
            best = self.best
        if self.objective != "mcd" or best is None or not best.verified:
            return None
        return mcd_cost(self.world, best)

    def wants_repair(self, tag: str) -> bool:
        """Whether a repair round should start now: no verified plan yet, stage 2 found
        obstacles it cannot clear, and this is not the last round."""
        with self.lock:
            verified = self.best is not None and self.best.verified
            stuck = bool(self.unclearable)
        return stuck and not verified and not tag.endswith(f"+repair{REPAIR_ROUNDS}")

    def unclearable_ids(self) -> frozenset[str]:
        """Movable obstacles stage 2 could not clear in some candidate so far."""
        with self.lock:
            return frozenset(self.unclearable)

    def displaces_nothing(self) -> bool:
        return self.best is not None and self.best.verified and not self.best.displaced

    # ------------------------------------------------------------ candidates

    def attempt(self, name: str, make: Callable[[], Plan], world: World | None = None) -> None:
        """Run one refinement here, then :meth:`consider` its plan."""
        self.check_cancel()
        if self.out_of_time():
            return
        started = time.perf_counter()
        try:
            plan = make()
        except CancelledError:
            self.check_cancel()  # the caller's cancel propagates; the deadline does not
            # A candidate may have a shorter limit of its own (the MCR weighted-grid run).
            self.note(
                name, "cut by the budget" if self.budget.cancelled else "stopped at its limit"
            )
            return
        except CdvizError as error:
            self.note(name, str(error))
            return
        self.consider(name, plan, time.perf_counter() - started, world)
        self.report()

    def note(self, name: str, why: str) -> None:
        """A candidate that gave no plan."""
        with self.lock:
            self.tried.append(_Tried(name, False, None, None, 0.0, why))

    def consider(self, name: str, plan: Plan, seconds: float, world: World | None) -> None:
        """Keep the plan if it verifies on the original world and beats the best.

        Thread-safe: plans the worker made arrive from its reader thread. ``world``:
        the repaired world the plan was made on (it is checked on the real one).
        """
        if world is not None and plan.verified:
            problems = verify_plan(self.world, plan)
            if problems:
                plan = dataclasses.replace(plan, verified=False, problems=tuple(problems))
        with self.lock:
            if not self.accepting:
                return
            for oid, why in plan.unresolved:
                if why == BOUND_REASON:
                    continue  # stage 2 stopped before trying it: no news about it
                o = next((o for o in self.world.obstacles if o.id == oid), None)
                if o is not None and o.movable:
                    self.unclearable[oid] += 1
                    self.reasons.setdefault(oid, why)
            self.tried.append(
                _Tried(
                    name,
                    plan.verified,
                    mcd_cost(self.world, plan),
                    weighted_count(self.world, plan),
                    seconds,
                    "" if plan.verified else (plan.problems[0] if plan.problems else ""),
                )
            )
            if plan.verified:
                self.verified.append(plan)
            if not better(self.world, plan, self.best, self.objective):
                return
            self.best, self.best_name = plan, name
            if plan.verified:
                self.budget.have_plan = True
                if self.first_verified_s is None:
                    self.first_verified_s = self.elapsed()
                if self.on_improved is not None:
                    self.on_improved(self.finished(plan, name))

    def candidates(self, world: World, tag: str = "") -> None:
        """Every candidate of one round on ``world`` (see :mod:`rounds`)."""
        run_round(self, world, tag)

    def repair(self) -> int:
        """Re-plan with unclearable obstacles fixed; returns the rounds run."""
        rounds = 0
        fixed: set[str] = set()
        while rounds < REPAIR_ROUNDS and not self.out_of_time():
            new = set(self.unclearable) - fixed
            if not new:
                break
            if (
                self.best is not None
                and self.best.verified
                and self.elapsed() > 0.5 * self.budget_s
            ):
                break
            fixed |= new
            rounds += 1
            self.candidates(self.world.with_fixed(fixed), f"+repair{rounds}")
        return rounds

    # ------------------------------------------------------------ result

    def finished(self, plan: Plan, name: str, rounds: int = 0) -> Plan:
        return with_extras(
            plan,
            strategy="best",
            must_move=list(self.must_move),
            candidate=name,
            planner_s=self.elapsed(),
            first_verified_s=self.first_verified_s,
            repair_rounds=rounds,
            candidates=[t.to_dict() for t in self.tried],
        )

    def why_not(self) -> str:
        """One line: why no verified plan was found."""
        if self.unclearable:
            oid, _ = self.unclearable.most_common(1)[0]
            o = self.world.obstacle(oid)
            limit = f"motion {o.motion}"
            if o.max_displacement is not None:
                limit += f", max_displacement {o.max_displacement:g} m"
            return (
                f"no verified plan: obstacle {oid!r} cannot be cleared ({limit}): "
                f"{self.reasons.get(oid, '')}; with it fixed no route was found"
            )
        if self.grid_notes:
            return "no verified plan: " + "; ".join(self.grid_notes)
        first = self.best.problems[0] if self.best is not None and self.best.problems else ""
        return f"no verified plan among {len(self.tried)} candidates: {first}"

    def execute(self) -> Plan:
        self.report()
        try:
            self.candidates(self.world)
            rounds = self.repair()
        finally:
            with self.lock:
                self.accepting = False
        if self.best is None:
            raise CdvizError(self.why_not())
        plan = self.finished(self.best, self.best_name, rounds)
        if not plan.verified:
            plan = dataclasses.replace(plan, problems=(self.why_not(), *plan.problems))
        if self.progress is not None:
            self.progress("candidates", 1.0)
        return plan


def run_best(
    world: World,
    settings: PlannerSettings,
    *,
    time_budget: float,
    progress: Progress | None,
    on_improved: OnImproved | None,
    cancel: Cancel | None,
    on_motion: OnImproved | None = None,
    cache: SolverCache | None = None,
) -> Plan:
    """Strategy ``best``: see the module docstring."""
    run = _Run(world, settings, time_budget, progress, on_improved, cancel, on_motion, cache)
    return run.execute()


__all__ = ["run_best", "score"]
