"""One round of candidates: grid searches in the worker, MPC candidates here.

The worker runs the searches in order and drives each route into a verified plan
itself; each such plan is offered to the run the moment it arrives (from the
worker's reader thread), so a plan can win while this process is still inside an
MPC solve. Meanwhile this process runs the paper's MPC (and, for MCR, the
default weighted-grid steering), then the MPC following each route that arrived.
A non-circular robot gets quick searches at its start heading first (it only
translates; :func:`routes.grid_size`), then the searches over headings.
"""

from __future__ import annotations

import math
import queue
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

from cdviz.cancel import Cancel, with_deadline
from cdviz.errors import CdvizError
from cdviz.plan import solve as two_stage
from cdviz.planner.depth import DepthMap
from cdviz.planner.feedback import FeedbackSearch
from cdviz.planner.pool import Found, Searches
from cdviz.planner.refine import can_drive, drive_route, follow_route, preview_route
from cdviz.planner.routes import COARSE_MCR_SPACING, Route, grid_size, mcr_route
from cdviz.planner.shrink import Shrink
from cdviz.result import Plan
from cdviz.world import Circle, PlannerSettings, World

if TYPE_CHECKING:
    from cdviz.overlap import SolverCache

Thunk = Callable[[], Plan]


class Run(Protocol):
    """What a round needs of the planner run (:class:`cdviz.planner.search._Run`)."""

    @property
    def world(self) -> World: ...
    @property
    def settings(self) -> PlannerSettings: ...
    @property
    def objective(self) -> str: ...
    @property
    def budget_s(self) -> float: ...
    @property
    def budget(self) -> Cancel: ...
    @property
    def grid_notes(self) -> list[str]: ...
    @property
    def cache(self) -> SolverCache | None: ...

    def first_motion(self, plan: Plan) -> None: ...
    def verified_plans(self) -> list[Plan]: ...
    def time_left(self) -> float: ...
    def cost_bound(self) -> float | None: ...
    def wants_repair(self, tag: str) -> bool: ...
    def wants_motion(self) -> bool: ...
    def unclearable_ids(self) -> frozenset[str]: ...
    def grid_arrived(self) -> None: ...

    def stop(self) -> bool: ...
    def check_cancel(self) -> None: ...
    def out_of_time(self) -> bool: ...
    def displaces_nothing(self) -> bool: ...
    def note(self, name: str, why: str) -> None: ...
    def attempt(self, name: str, make: Thunk, world: World | None = None) -> None: ...
    def consider(self, name: str, plan: Plan, seconds: float, world: World | None) -> None: ...


SEARCH_SHARE = 0.35
"""Share of the time budget one grid search may use (at least MIN_SEARCH_S)."""
MIN_SEARCH_S = 0.5
"""A grid search gets at least this long [s] (its greedy pass always finishes)."""


EXACT_AFTER_GREEDY_S = 0.1
"""MCD, non-circular robot, no limited motions: how long [s] each of the worker's
displacement searches may run its exact search after its greedy pass. Of 152 such
searches (seeds 37 and 43, run alone) whose greedy pass ended within the search's limit,
the exact search changed the route on 4 (three at the start heading, one over headings);
the rest of its 0.63 s went to proving the greedy route optimal (53) or to nothing,
while the searches queued behind it waited: with the full search first, the coarse one
came in late on rooms where its route was the best. ``planner.solve`` on the 144 MCD
worlds of seeds 29, 37, 41 and 43 this applies to (box robots, no limited motions), the
cut against the same order uncut, alternating: 9 / 4, 12 / 9 and (seeds 29 and 37) 8 / 2
better / worse, geometric mean of the ratios 0.991, 1.007 and 0.974 (rooms-s37-004 1.29
-> 1.02 m, the coarse route again)."""


DEPTH_FIRST_STEPS = 2
"""MCD: feedback depth steps run before the paper's MPC and the route followers (a
driven depth route is verified in a few tenths of a second and usually the best
candidate; the MPC runs are kept for what the grids miss)."""


MCD_MPC_NEEDS_S = 0.6
"""MCD: an MPC run (the paper's, a route follower) starts only with this much of the
budget left (when the grid routes can be driven). One MPC step on a crowded world
can take longer than that, so a late start ran up to 0.7 s past the budget, and for
MCD these runs did not give the best plan on any of 204 generated worlds."""

LIMIT_FIXES = 4
"""MCR: quick exact searches run here with the obstacles stage 2 could not clear so far
made fixed (one each time that set grows, at most this many). The MCR routes ignore
``motion``, ``max_displacement`` and room (in a dense field an obstacle may have no free
place to go); a few tenths of a second each, this finds the fewest obstacles among
those that can be cleared long before a repair round would start (which waits until no
verified plan exists at all). On circles-dense-s16-001 it gave 4 obstacles at 0.2 s,
where the first plan otherwise came from the paper's MPC (7) or, past 1.5 s, from the
displacement search priced by weight (4)."""


DEFAULT_MPC_SHARE = 0.5
"""MCR: share of the budget the weighted-grid MPC run (``default``, first here) may
use. On a stiff world its fatrop steps fail and each IPOPT retry runs its 300
iterations (rooms-s37-002: 1.6-2.4 s per step, 19 s for the run alone), so it held
this process until the budget was gone on 6-10 of the 66 MCR worlds of each of three
benchmark runs (seeds 29 and 37), and the exact searches at other headings, queued
behind it, never ran. Where it gave a verified plan it took at most 1.46 s, and
where it won at most 0.69 s. With the cap, on the 132 MCR worlds of seeds 29 and 37
(two runs each, alternating with runs without it) every weighted count stayed the
same and the tie-break, the displacement, was lower on 9 and 11 worlds, higher on 4
and 4 (geometric mean of the ratios 0.98)."""


MPC_LABELS = frozenset({"paper", "default"})
"""Local candidates that are MPC runs (the rest are grid searches at fixed headings)."""
HEADING_TURNS = (math.pi / 2, math.pi / 4, -math.pi / 4)
"""MCR, non-circular robot: extra exact searches at these turns from the start heading."""


def _mcr_thunk(run: Run, world: World, none: str, **search: Any) -> Thunk:
    """An exact MCR search here (``search``: :func:`mcr_route`'s heading options), its
    route driven (or followed by the MPC) into a plan; ``none``: the error when the
    grid has no route."""

    def make() -> Plan:
        limit = max(MIN_SEARCH_S, SEARCH_SHARE * run.budget_s)
        route = mcr_route(world, time_limit=limit, cancel=run.stop, **search)
        if route is None:
            raise CdvizError(none)
        if can_drive(world):
            return drive_route(world, run.settings, route, cancel=run.budget)
        return follow_route(world, run.settings, route, cancel=run.budget, cache=run.cache)

    return make


def _limited(world: World) -> bool:
    """Whether some movable obstacle's motion is limited (``max_displacement``, or
    translate- or rotate-only): then a route that ignores motions may be unclearable."""
    return any(
        o.max_displacement is not None or o.motion in ("translate", "rotate") for o in world.movable
    )


def _quick(world: World) -> tuple[bool, ...]:
    """A non-circular robot is searched at its start heading first (fast), then over
    headings; a disk has one heading."""
    return (True, False) if not isinstance(world.robot.shape, Circle) else (False,)


def _turns_can_clear(world: World) -> bool:
    """Whether some movable obstacle moves only by turning (a rotate-only door) and some
    other must otherwise be pushed: then a route the turns alone clear is a search of its
    own (:func:`routes.mcd_route` ``turns_only``)."""
    turning = [o.turns_in_place for o in world.movable]
    return any(turning) and not all(turning)


def _coarse_differs(world: World) -> bool:
    """Whether the coarse MCR search over headings (``mcr_route(coarse=True)``) is a
    grid of its own: a non-circular robot (a disk has one heading, and its grid is
    fine enough) on a grid finer than :data:`COARSE_MCR_SPACING` / 1.5."""
    if isinstance(world.robot.shape, Circle):
        return False
    res, _ = grid_size(world, items=len(world.movable))
    return res < COARSE_MCR_SPACING / 1.5


def _kind(route: Route) -> str:
    """Routes of one kind and one obstacle set are near-copies (``mcr-count`` and
    ``mcr-c`` of ``mcr``)."""
    kind = route.name.replace("free", "mcr").replace("-count", "")
    return "mcr" if kind == "mcr-c" else kind


def _searches(run: Run, world: World) -> list[tuple[str, str, dict]]:
    """(label, kind, options) of the round's searches, in the order the worker runs them."""
    limit = max(MIN_SEARCH_S, SEARCH_SHARE * run.budget_s)
    drive = run.settings if can_drive(world) else None
    quick = _quick(world)
    limited = _limited(world)
    mcr: list[tuple[str, str, dict]] = []
    mcd: list[tuple[str, str, dict]] = []
    over_headings = {"one_heading": False, "time_limit": limit, "drive": drive}
    coarse_mcr = run.objective == "mcr" and _coarse_differs(world)
    for one_heading in quick:
        common = {**over_headings, "one_heading": one_heading}
        mcr.append(("MCR", "mcr", common))
        if coarse_mcr and not one_heading:
            # A second grid for MCR over headings: which passages a grid sees depends on
            # where its nodes and headings fall (circles-dense-s17-002: 4 at the planner's
            # spacing, 3 at 0.2 m; boxes-s23-004: 3 over 8 headings, 2 over 16, which this
            # grid has). Right after the fine one (0.3-0.4 s): at the end of the queue it
            # never came within the budget. With limited motions both come after the
            # displacement searches (below). Ahead of the count search over headings, if any:
            # on rooms-s29-001 (weights differ) the coarse route is the best (6.59 against
            # 9.59) and came in at 1.63 s, so it missed the budget in 2 of 6 runs; ahead of
            # the count search it came in both runs, and on 72 MCR worlds of seeds 29 and 31
            # (two runs each, alternating) no count route over headings won and no weighted
            # count got worse.
            mcr.append(("MCR coarse", "mcr", {**over_headings, "coarse": True}))
        if run.objective == "mcr" and len({o.weight for o in world.movable}) > 1:
            mcr.append(("MCR count", "mcr", {**common, "count": True}))
        # MCR too: only the displacement search knows each obstacle's motion and
        # limits (an exact MCR route through a rotate-only door may be unclearable);
        # for MCR it prices a move by the obstacle's weight, the objective.
        if run.objective == "mcr":
            mcd.append(("MCD by weight", "mcd", {**common, "price": "weight"}))
        else:
            mcd.append(("MCD", "mcd", common))
    if run.objective == "mcd" and len(quick) > 1:
        # A non-circular robot also gets a coarse displacement search over headings
        # (half the nodes, 4 headings: about 0.8 s where the full one takes 1.0-1.2 s).
        # Without limited motions the full one goes first, then the one at the start
        # heading, then the coarse one: the full one is the only displacement search that
        # plans turns on the planner's grid, and behind the coarse and quick ones (0.6-0.8 s
        # and 0.2-0.75 s on dense fields) it came in after the 1.8 s budget on dense
        # circle fields, rooms and boxes, where its route was the best
        # (circles-dense-s43-005: 5.52 -> 3.39 m, s43-002: 4.91 -> 3.33 m; the coarse
        # grid sees no route on s43-005). This process's depth searches already cover
        # the start heading and every heading. On the 72 MCD worlds of seeds 41 and 43
        # with box robots and no limited motions (circle and box fields, polygons,
        # doorways, rooms, robots; two runs each, alternating): 14 / 5 and 18 / 2 better
        # / worse (the old order against itself: 2 / 6), summed displacement 78.3 ->
        # 73.0 m and 79.7 -> 74.6 m, the worst first verified plan 0.38-0.48 s ->
        # 0.43-0.45 s. (The coarse one second instead: 13 / 5 and 18 / 4.) On the same
        # families of seeds 29 and 37: 9 / 10 and 14 / 6 (geometric mean of the ratios
        # 1.01 and 0.99), within noise; there the coarse route was the best on some rooms
        # (rooms-s37-004: 1.02 -> 1.29 m) and now comes in late (but see
        # :data:`EXACT_AFTER_GREEDY_S`).
        # With limited motions the one at the start heading goes first: there the depth
        # routes often meet a door no turn clears, and that search takes about 0.1 s
        # where the coarse one takes 0.5 s (first verified plan on doors-rotate, seeds
        # 13-16: worst 0.87 -> 0.35 s; the plans' cost unchanged within run-to-run
        # noise). Then the full one (0.45-0.6 s on doors-rotate), ahead of the coarse one:
        # only it found the doors-only plan on doors-rotate-s13-004 (0 m, where the coarse
        # route pushes a disk 0.135 m), and on 54 limited worlds (seeds 13, 16, 17) it was
        # 4 better, 1 worse (+0.01 m), with the worst first verified plan unchanged.
        quick_mcd, full_mcd = mcd
        coarse_mcd = ("MCD coarse", "mcd", {**over_headings, "coarse": True})
        if limited:
            mcd[:] = [quick_mcd, full_mcd, coarse_mcd]
        else:
            mcd[:] = [_exact_capped(s) for s in (full_mcd, quick_mcd, coarse_mcd)]
    if _turns_can_clear(world):
        # A search with only the rotate-only obstacles free to move (the rest held
        # fixed) finds a route the doors alone clear, if its grid sees one, in 0.03-0.4 s
        # (two items, not six), on the planner's grid and on the coarse MCR one. For MCD
        # such a route displaces nothing (turns cost nothing there); for MCR it moves only
        # doors, priced by weight. Right after the first displacement search (the quick
        # one at the start heading, the first verified plan on doors-rotate), ahead of the
        # full one over headings, which finds the same route only when its exact search
        # ends within its limit (doors-rotate-s23-001: 0.65-0.7 s in the planner with
        # 0.63 s allowed, so it returned a route pushing a disk 0.086 m in 2 of 3 benchmark
        # runs) and its grid sees it (doors-rotate-s43-005: no doors-only route on the
        # planner's grid, one on the coarse MCR grid). On the 30 doors-rotate worlds of
        # seeds 23, 29, 37, 41 and 43 (two runs each, alternating): MCD 27 -> 30 at 0 m,
        # MCR 3 better (3 -> 2), none worse in either.
        price = "weight" if run.objective == "mcr" else "distance"
        turns = {**over_headings, "turns_only": True, "price": price}
        mcd[1:1] = [
            ("MCD turns", "mcd", turns),
            ("MCD turns coarse", "mcd", {**turns, "coarse": True}),
        ]
    if run.objective == "mcd" or limited:
        # The quick MCR search first (for MCD it finds a free route fast), then every
        # displacement search, then MCR over headings. With limited motions only the
        # displacement search knows them: the MCR routes go where no allowed motion
        # clears (rotate-only doors, bounded pushes), and on bounded worlds its route
        # over headings was the first to verify, ahead of the MCR one (seeds 13-15).
        return mcr[:1] + mcd + mcr[1:]
    # MCR: every MCR search (quick, then over headings) before the displacement ones.
    return mcr + mcd


def _exact_capped(search: tuple[str, str, dict]) -> tuple[str, str, dict]:
    """The search with its exact part cut to :data:`EXACT_AFTER_GREEDY_S`."""
    label, kind, options = search
    return label, kind, {**options, "exact_s": EXACT_AFTER_GREEDY_S}


def _early_search(planned: list[tuple[str, str, dict]]) -> int | None:
    """Which of the round's searches sends its greedy route ahead: the first
    displacement search that drives its routes (None: none does).

    Its exact search often takes several times as long as the greedy pass and ends on
    the same path, and where the quick MCR route is unclearable (bounded pushes) this
    is the first route that can verify: bounded-s17-004's first verified plan came
    0.71 s after the start (MCR 0.67 s), for a greedy route the search had after
    0.12 s; driven ahead, 0.39 s (MCR 0.49 s). Only while no plan verifies (the round
    settles its searches then): on seeds 13 and 17, both objectives, the plans were
    then the same but for 3 of 264 within suite noise; driven always, 6 of 66 seed-17
    MCD plans were worse and none better."""
    for k, (_, kind, options) in enumerate(planned):
        if kind == "mcd" and options.get("drive") is not None:
            return k
    return None


def _local_candidates(run: Run, world: World) -> list[tuple[str, Thunk]]:
    """What this process runs besides depth steps and route followers, in order: the
    paper's MPC; for MCR first the default weighted-grid steering and, for a
    non-circular robot, exact searches at other fixed headings."""
    mpc: list[tuple[str, Thunk]] = [
        (
            "paper",
            lambda: two_stage(
                world,
                run.settings,
                cancel=run.budget,
                seed="off",
                cache=run.cache,
                on_motion=run.first_motion,
            ),
        )
    ]
    if run.objective != "mcr":
        return mpc
    default = (
        "default",
        lambda: two_stage(
            world,
            run.settings,
            cancel=with_deadline(run.budget, DEFAULT_MPC_SHARE * run.budget_s),
            cache=run.cache,
        ),
    )
    headings: list[tuple[str, Thunk]] = []
    if not isinstance(world.robot.shape, Circle):
        # Exact MCR at other fixed headings, here (each a few tenths of a second): a box
        # that fits a gap only sideways, while the worker searches all headings.
        headings = [
            (
                f"mcr-h{round(math.degrees(turn))}",
                _mcr_thunk(
                    run, world, "no grid route at this heading", heading=world.robot.start[2] + turn
                ),
            )
            for turn in HEADING_TURNS
        ]
    return [default, *headings, *mpc]


def _depth_waits_for_failure(run: Run, world: World) -> bool:
    """MCR without motion limits: its depth search steps only once stage 2 found an
    obstacle it could not clear (no room). Before that it only delays the MPC run that
    often wins (roomba: the depth route's drive took 0.98 s and the default run was cut)."""
    return run.objective == "mcr" and not _limited(world)


def _depth_searches(run: Run, world: World) -> tuple[deque[FeedbackSearch], int]:
    """The round's feedback depth searches (start heading, then all headings) and how
    many of their steps run before anything else here.

    MCD always; MCR when some obstacle's motion is limited (``max_displacement``,
    translate- or rotate-only): the MCR routes ignore limits, the depth map blocks what
    no allowed motion clears (and learns what stage 2 could not); else, for MCR, one
    search at the start heading, stepped once stage 2 could not clear some obstacle:
    while no plan verifies, and once the MPC runs are done."""
    if not world.movable:
        return deque(), 0
    if _depth_waits_for_failure(run, world):
        # One depth search at the start heading, stepped while no plan verifies
        # (``depth_turn``). The MCR routes know nothing of room: in a crowded field
        # their obstacles may have nowhere to go, and the displacement search that
        # prices the push can take a second; a depth route knows room and is driven
        # and verified in about 0.1 s.
        return deque([FeedbackSearch(world, run.settings, one_heading=True, cache=run.cache)]), 0
    searches: deque[FeedbackSearch] = deque()
    for one_heading in _quick(world):
        # The search over headings starts from the depth limits the quick one has
        # learnt by then (bounded obstacles stage 2 could not move far enough). On
        # bounded-s43-005 its first route otherwise went as deep into the clustered
        # obstacle the quick route had just failed on, and the first verified plan came
        # only at the fourth depth step (MCD: 0.66-1.09 s; with the limits 0.28 s, and
        # 0.585 -> 0.508 m). On the 72 bounded MCD worlds of seeds 13-59 (two runs each,
        # alternating) the rest moved within run-to-run noise (5 / 5, 2 / 1, 2 / 2, 1 / 1
        # better / worse). MCR too: there its first depth step over headings failed on
        # that obstacle as well, and the first verified plan waited for the second
        # search with the unclearables fixed (0.79-1.18 s; with the limits the depth step
        # verifies, 0.41-0.79 s). On the 90 limited MCR worlds of seeds 13, 17, 19, 41
        # and 43 (bounded, sliders, doors-rotate; two runs each, alternating) the summed
        # weighted counts came 197 -> 193 and 190 -> 193, within the noise of two runs of
        # the same code (197 and 190; 108 -> 109, 106 -> 108, 56 -> 58, 59 -> 58 on the
        # bounded worlds of seeds 13-59 when this was first measured).
        limits_from = searches[0] if searches else None
        searches.append(
            FeedbackSearch(
                world,
                run.settings,
                one_heading=one_heading,
                cache=run.cache,
                limits_from=limits_from,
            )
        )
    return searches, DEPTH_FIRST_STEPS if run.objective == "mcd" else 1


def _preview(run: Run, world: World) -> None:
    """A trajectory to show at once when no depth step comes first (MCR): the quick depth
    route priced per obstacle, driven, nothing displaced (tens of milliseconds; the MCR
    searches and the MPC take longer). Only drawn, never a candidate."""
    if not can_drive(world):
        return
    stop = run.stop
    try:
        found = DepthMap(world, one_heading=True, cancel=stop).route(flat=True)
        if found is not None:
            run.first_motion(preview_route(world, run.settings, found.route))
    except CdvizError:  # a route too long to drive at the robot's limits: no preview
        pass


def run_round(run: Run, world: World, tag: str = "") -> None:
    """Every candidate of one round on ``world`` (the original or a repaired copy)."""
    searches = Searches(run.stop)
    try:
        _run(run, world, tag, searches)
    finally:
        searches.close()


def _run(run: Run, world: World, tag: str, searches: Searches) -> None:
    repaired = world if world is not run.world else None
    arrived: queue.Queue[tuple[str, Found, BaseException | None]] = queue.Queue()

    def consider_drive(found: Found) -> None:
        if found.route is not None:
            name = f"{found.route.name}{tag}/drive"
            if found.drive is not None:
                run.consider(name, found.drive, found.drive_s, repaired)
                settle()
            elif found.note:
                run.note(name, found.note)

    settled = False

    def settle() -> None:
        # Once a plan verifies, the searches drive no greedy route ahead (pool).
        nonlocal settled
        if not settled and run.verified_plans():
            settled = True
            searches.settle()

    def on_done(label: str) -> Callable[[Found], None]:
        def done(found: Found) -> None:
            error: BaseException | None = None
            try:
                consider_drive(found)
            except BaseException as exc:  # e.g. the caller's on_improved: raise it there
                error = exc
            run.grid_arrived()
            arrived.put((label, found, error))

        return done

    def on_early(label: str) -> Callable[[Found], None]:
        def early(found: Found) -> None:
            try:
                consider_drive(found)
            except BaseException as exc:  # raised here by take(), like a search's
                arrived.put((label, Found(None), exc))

        return early

    planned = _searches(run, world)
    ahead = _early_search(planned)
    for k, (label, kind, options) in enumerate(planned):
        early = on_early(label) if k == ahead else None
        searches.submit(kind, world, on_done(label), early, **options)
    settle()  # a repair round after a verified plan drives no greedy route ahead
    searches.run_inline()  # no worker: the searches run here first

    mpc = _local_candidates(run, world)
    work: deque[tuple[str, Thunk]] = deque()
    seen: list[Route] = []
    received = 0
    depth, first_depth = _depth_searches(run, world)
    maps = list(depth)  # their depth maps, once built, serve the shrink too
    wait_for_failure = _depth_waits_for_failure(run, world)

    def depth_ready() -> bool:
        return bool(depth) and (not wait_for_failure or bool(run.unclearable_ids()))

    if not depth_ready() and world.movable and run.wants_motion():
        _preview(run, world)
    depth_steps = 0
    # MCD, first round: the best verified plan so far, its pushes pulled back.
    shrink = (
        Shrink(world, run.settings)
        if run.objective == "mcd" and not tag and can_drive(world)
        else None
    )

    shrunk_last = False  # a shrink ran last: a depth step, if any is left, goes next
    depth_last = False  # the last run here was a depth step
    fixes = LIMIT_FIXES if run.objective == "mcr" else 0
    fixed_for: set[frozenset[str]] = set()  # unclearable sets searched with fixed

    def fixable() -> frozenset[str] | None:
        """The unclearable obstacles of this world, if a search with them fixed is due."""
        if len(fixed_for) >= fixes:
            return None
        ids = frozenset(oid for oid in run.unclearable_ids() if world.obstacle(oid).movable)
        return ids if ids and ids not in fixed_for else None

    def late_for_mpc() -> bool:
        # A robot the grid routes cannot drive gets its plans from MPC runs: never late.
        mcd = run.objective == "mcd" and can_drive(world)
        return mcd and run.time_left() < MCD_MPC_NEEDS_S

    def shrink_step(best: Plan, level: int) -> None:
        nonlocal shrunk_last
        assert shrink is not None
        shrunk_last = True
        for search in maps:
            if search.map is not None:
                shrink.maps.setdefault(search.one_heading, search.map)
        run.attempt(
            f"shrink{level}{tag}",
            lambda: shrink.next(best, level, run.budget, run.cost_bound),
            repaired,
        )

    def depth_step() -> None:
        nonlocal depth_steps, depth_last
        search = depth.popleft()
        depth_steps += 1
        depth_last = True
        label = f"{search.name}#{search.steps + 1}{tag}"
        run.attempt(
            label,
            lambda: search.next(run.budget, run.cost_bound, on_motion=run.first_motion),
            repaired,
        )
        if not search.exhausted:
            depth.append(search)  # take turns: start heading, then all headings

    def take(item: tuple[str, Found, BaseException | None]) -> None:
        nonlocal received
        received += 1
        label, found, error = item
        if error is not None:
            raise error
        if found.error:
            run.grid_notes.append(f"{label} grid search: {found.error}")
        route = found.route
        if route is None:
            if not found.error and not run.out_of_time():
                run.grid_notes.append(f"{label} grid search found no route")
            return
        if any(r.obstacle_ids == route.obstacle_ids and _kind(r) == _kind(route) for r in seen):
            return  # the same obstacles as a route of its kind already followed
        seen.append(route)
        if run.objective == "mcd" and run.displaces_nothing():
            return  # a plan already displaces nothing: following cannot beat it
        work.append(
            (
                f"{route.name}{tag}/follow",
                lambda: follow_route(
                    world, run.settings, route, cancel=run.budget, cache=run.cache
                ),
            )
        )

    def depth_turn() -> bool:
        # MCR: while no plan verifies, every other run here is a depth step (the depth
        # map knows each motion limit and learns what stage 2 could not clear; the MCR
        # routes and the MPC runs ignore limits, and on a world of bounded obstacles
        # may fail for seconds).
        return (
            run.objective == "mcr" and depth_ready() and not depth_last and not run.verified_plans()
        )

    while not run.out_of_time():
        run.check_cancel()
        settle()
        while True:
            try:
                take(arrived.get_nowait())
            except queue.Empty:
                break
        if depth and run.displaces_nothing():
            depth.clear()  # a free route won: nothing can beat displacing nothing
        only_mpc_left = all(label in MPC_LABELS for label, _ in mpc)
        if (
            not depth_ready()
            and received == len(planned)
            and only_mpc_left
            and run.wants_repair(tag)
        ):
            # Every grid and depth route ran into an obstacle stage 2 cannot clear; the MPC
            # runs left seldom do better: re-plan with it fixed now (they run there too).
            break
        shrinkable = None
        if shrink is not None and not (shrunk_last and depth):
            shrinkable = shrink.pick(run.verified_plans(), run.time_left())
        unclearable = fixable() if fixes else None
        if depth and depth_steps < first_depth or depth_turn():
            depth_step()
            continue
        depth_last = False
        if unclearable is not None:
            fixed_for.add(unclearable)
            name = f"mcr-fixed{len(fixed_for)}{tag}/drive"
            fixed = world.with_fixed(unclearable)
            # At the start heading: a few tenths of a second (a repair round does more).
            none = "no grid route with the unclearable obstacles fixed"
            run.attempt(name, _mcr_thunk(run, fixed, none, one_heading=True), fixed)
        elif shrinkable is not None:
            shrink_step(*shrinkable)
        elif depth_ready() and (shrunk_last or not mpc or run.objective == "mcd"):
            # MCD: every depth step before the paper's MPC (on 204 generated worlds it
            # never gave the best MCD plan, while a depth step or the shrink it feeds
            # did; it still runs once they are done).
            shrunk_last = False
            depth_step()
        elif (mpc or work) and late_for_mpc():
            mpc.clear()  # too late for an MPC run (below): wait for the worker's routes
            work.clear()
        elif mpc:
            label, make = mpc.pop(0)
            run.attempt(label + tag, make, repaired)
        elif work:
            label, make = work.popleft()
            run.attempt(label, make, repaired)
        elif received < len(planned):
            try:
                take(arrived.get(timeout=0.05))
            except queue.Empty:
                pass
        else:
            break


__all__ = ["run_round"]
