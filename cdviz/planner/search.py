"""The anytime loop: propose candidates, refine each, keep the best verified plan.

Per round, the grid searches (:mod:`routes`) start in a second process
(:mod:`pool`) while this process runs the MPC candidates, so both cores work:

1. the paper's unguided two-stage MPC (and, for MCR, the default weighted-grid
   steering of :func:`cdviz.plan.solve`): a first verified plan, early;
2. the exact MCR grid route (its cost is 0 when a collision-free route exists:
   the ``free`` route), driven by the robot's model and followed by the MPC;
3. MCD: the displacement-cost route (:func:`routes.mcd_route`), driven and
   followed (skipped once a plan displaces nothing: it cannot do better);
   MCR with unequal weights: the route counting obstacles;
4. repair rounds: obstacles stage 2 could not clear are made fixed, and the
   round runs again on that world (a few rounds).

Every plan is checked against the original world by :func:`cdviz.plan.verify_plan`
before it can win; the best by :func:`refine.score` is returned.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import Counter, deque
from collections.abc import Callable
from typing import Any

from cdviz.cancel import Cancel
from cdviz.errors import CancelledError, CdvizError
from cdviz.geometry import footprint
from cdviz.plan import solve as two_stage
from cdviz.planner.pool import Found, Searches
from cdviz.planner.refine import (
    better,
    can_drive,
    follow_route,
    score,
    total_displacement,
    weighted_count,
    with_extras,
)
from cdviz.planner.routes import Route
from cdviz.result import Plan
from cdviz.tolerances import OVERLAP_AREA
from cdviz.verify import verify_plan
from cdviz.world import PlannerSettings, World

Progress = Callable[[str, float], None]
Thunk = Callable[[], Plan]
OnImproved = Callable[[Plan], None]

REPAIR_ROUNDS = 3
"""Rounds of re-planning with unclearable obstacles made fixed."""
SEARCH_SHARE = 0.25
"""Share of the time budget one grid search may use (at least MIN_SEARCH_S)."""
MIN_SEARCH_S = 0.5
"""A grid search gets at least this long [s] (its greedy pass always finishes)."""


class _Budget:
    """A cancel flag for the inner stages: the caller's token, or the deadline once a
    verified plan exists (before that, a candidate may finish past the budget)."""

    def __init__(self, outer: Cancel | None, deadline: float):
        self.outer = outer
        self.deadline = deadline
        self.have_plan = False

    @property
    def user(self) -> bool:
        return self.outer is not None and bool(self.outer.cancelled)

    @property
    def expired(self) -> bool:
        return self.have_plan and time.perf_counter() > self.deadline

    @property
    def cancelled(self) -> bool:
        return self.user or self.expired


@dataclasses.dataclass
class _Tried:
    name: str
    verified: bool
    displacement: float
    weight: float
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
    ):
        self.world = world
        self.settings = settings
        self.objective = settings.objective
        self.t0 = time.perf_counter()
        self.budget_s = time_budget
        self.budget = _Budget(cancel, self.t0 + time_budget)
        self.progress = progress
        self.on_improved = on_improved
        self.best: Plan | None = None
        self.best_name = ""
        self.first_verified_s: float | None = None
        self.tried: list[_Tried] = []
        self.unclearable: Counter[str] = Counter()
        self.reasons: dict[str, str] = {}
        self.grid_notes: list[str] = []
        self.must_move = must_move(world)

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
        return self.best is not None and self.best.verified and self.elapsed() > self.budget_s

    def search_limit(self) -> float:
        return max(MIN_SEARCH_S, SEARCH_SHARE * (self.budget_s - self.elapsed()))

    def stop(self) -> bool:
        return bool(self.budget.cancelled)

    def displaces_nothing(self) -> bool:
        return self.best is not None and self.best.verified and not self.best.displaced

    # ------------------------------------------------------------ candidates

    def attempt(
        self,
        name: str,
        make: Callable[[], Plan],
        world: World | None = None,
        done_s: float | None = None,
    ) -> None:
        """Run one refinement; keep its plan if it verifies on the original world and wins.

        ``done_s``: the plan was already made elsewhere (in the worker, taking that
        long), so it is considered even when the budget is spent.
        """
        self.check_cancel()
        if self.out_of_time() and done_s is None:
            return
        started = time.perf_counter()
        try:
            plan = make()
        except CancelledError:
            self.check_cancel()  # the caller's cancel propagates; the deadline does not
            self.tried.append(_Tried(name, False, math.nan, math.nan, 0.0, "cut by the budget"))
            return
        except CdvizError as error:
            self.tried.append(_Tried(name, False, math.nan, math.nan, 0.0, str(error)))
            return
        seconds = time.perf_counter() - started if done_s is None else done_s
        if world is not None and plan.verified:
            # Planned on a repaired world: it must hold on the real one.
            problems = verify_plan(self.world, plan)
            if problems:
                plan = dataclasses.replace(plan, verified=False, problems=tuple(problems))
        for oid, why in plan.unresolved:
            o = next((o for o in self.world.obstacles if o.id == oid), None)
            if o is not None and o.movable:
                self.unclearable[oid] += 1
                self.reasons.setdefault(oid, why)
        self.tried.append(
            _Tried(
                name,
                plan.verified,
                total_displacement(plan),
                weighted_count(self.world, plan),
                seconds,
                "" if plan.verified else (plan.problems[0] if plan.problems else ""),
            )
        )
        if better(self.world, plan, self.best, self.objective):
            self.best, self.best_name = plan, name
            if plan.verified:
                self.budget.have_plan = True
                if self.first_verified_s is None:
                    self.first_verified_s = self.elapsed()
                if self.on_improved is not None:
                    self.on_improved(self.finished(plan, name))
        self.report()

    def follow(self, route: Route, world: World, tag: str) -> tuple[str, Thunk]:
        """The MPC following one route (on ``world``, a repaired copy or the original)."""
        return (
            f"{route.name}{tag}/follow",
            lambda: follow_route(world, self.settings, route, cancel=self.budget),
        )

    def found(self, searches: Searches, handle: Any, name: str) -> Found | None:
        """Wait for a grid search (cancellable; given up once the budget is spent)."""
        self.check_cancel()
        try:
            found = searches.wait(handle, lambda: self.budget.user or self.out_of_time())
        except CdvizError as error:
            self.grid_notes.append(f"{name} grid search: {error}")
            return None
        self.check_cancel()
        if found is not None and found.route is None and not self.out_of_time():
            self.grid_notes.append(f"{name} grid search found no route")
        return found

    def candidates(self, world: World, tag: str = "") -> None:
        """Every candidate of one round on ``world``: the grid searches run in the
        worker process while the MPC candidates run here."""
        searches = Searches(self.stop)
        try:
            self._round(world, tag, searches)
        finally:
            searches.close()

    def _round(self, world: World, tag: str, searches: Searches) -> None:
        """Refinements of routes as soon as their search is done, the MPC candidates
        while the searches still run; the cheap route drives first."""
        limit = max(MIN_SEARCH_S, SEARCH_SHARE * self.budget_s)
        # Inline (no worker), the parent drives routes itself, after the MPC runs.
        drive = self.settings if can_drive(world) else None
        pending: list[tuple[str, Any]] = [
            ("MCR", searches.submit("mcr", world, time_limit=limit, drive=drive))
        ]
        if self.objective == "mcd":
            pending.append(("MCD", searches.submit("mcd", world, time_limit=limit, drive=drive)))
        elif len({o.weight for o in world.movable}) > 1:
            pending.append(
                (
                    "MCR count",
                    searches.submit("mcr", world, count=True, time_limit=limit, drive=drive),
                )
            )
        mpc: list[tuple[str, Thunk]] = [
            ("paper", lambda: two_stage(world, self.settings, cancel=self.budget, seed="off"))
        ]
        if self.objective == "mcr":
            mpc.append(("default", lambda: two_stage(world, self.settings, cancel=self.budget)))
        work: deque[tuple[str, Thunk]] = deque()
        seen: list[Route] = []
        repaired = world if world is not self.world else None

        def take(name: str, handle: Any) -> None:
            found = self.found(searches, handle, name)
            if found is None or found.route is None:
                return
            route = found.route
            if any(
                r.obstacle_ids == route.obstacle_ids and (r.name == "mcd") == (route.name == "mcd")
                for r in seen
            ):
                return  # the same obstacles as an MCR route already refined
            seen.append(route)
            if found.drive is not None:
                plan = found.drive
                self.attempt(f"{route.name}{tag}/drive", lambda: plan, repaired, found.drive_s)
            elif found.note:
                self.tried.append(
                    _Tried(f"{route.name}{tag}/drive", False, math.nan, math.nan, 0.0, found.note)
                )
            if self.objective == "mcd" and name == "MCD" and self.displaces_nothing():
                return  # a plan already displaces nothing: following cannot beat it
            work.append(self.follow(route, world, tag))

        while not self.out_of_time():
            self.check_cancel()
            for item in [p for p in pending if searches.ready(p[1])]:
                pending.remove(item)
                take(*item)
            if work:
                label, make = work.popleft()
                self.attempt(label, make, repaired)
            elif mpc:
                label, make = mpc.pop(0)
                self.attempt(label + tag, make, repaired)
            elif pending:
                take(*pending.pop(0))
            else:
                break
        # Out of time: plans the worker already made still count.
        for item in [p for p in pending if searches.ready(p[1])]:
            take(*item)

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
            world = self.world
            for oid in sorted(fixed):
                world = world.replace_obstacle(
                    dataclasses.replace(world.obstacle(oid), movable=False)
                )
            self.candidates(world, f"+repair{rounds}")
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
        self.candidates(self.world)
        rounds = self.repair()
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
) -> Plan:
    """Strategy ``best``: see the module docstring."""
    return _Run(world, settings, time_budget, progress, on_improved, cancel).execute()


__all__ = ["run_best", "score"]
