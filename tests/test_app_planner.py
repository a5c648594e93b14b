"""The editor and the default planner: strategies, anytime improvements, the stage-1 preview.

Real solver, real viser server (no client connects; the browser side is in
tests/browser). Small time budgets keep them fast.
"""

from __future__ import annotations

import dataclasses
import threading
import time

import pytest
import viser

from cdviz.app import EditorApp
from cdviz.app.editing import move_obstacle
from cdviz.app.panels import DEFAULT_TIME_BUDGET_S, STRATEGIES
from cdviz.app.solver_worker import SolveJob
from cdviz.verify import verify_plan
from cdviz.world import load_world


@pytest.fixture
def server():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield server
    server.stop()


@pytest.fixture
def tutorial():
    """The shipped tutorial world: the paper's MCD plan there pushes two obstacles (0.96 m),
    a far better one nudges the wedge (about 0.1 m)."""
    return load_world("tutorial")


class Recorder:
    """Wraps the app's own interim handler: what arrived, when, and what the panel said."""

    def __init__(self, app: EditorApp) -> None:
        self.app = app
        self.events: list[tuple[str, float, float, str, str]] = []
        """(kind, seconds since start, total displacement, status text, results text)."""
        self.done_at: float | None = None
        self.t0 = time.perf_counter()
        self._lock = threading.Lock()
        handler, finished = app.worker.on_interim, app.worker.on_done
        assert handler is not None

        def interim(job, plan, kind):
            handler(job, plan, kind)
            with self._lock:
                self.events.append(
                    (
                        kind,
                        time.perf_counter() - self.t0,
                        plan.metrics.total_displacement,
                        app.solve_panel.status.content,
                        app.results.text.content,
                    )
                )

        def done(outcome):
            finished(outcome)
            self.done_at = time.perf_counter() - self.t0

        app.worker.on_interim, app.worker.on_done = interim, done


def test_time_budget_default_matches_the_planner():
    """The Time budget field and `cdviz solve --help` start at the planner's own default
    (repeated there so the editor and the parser start without loading CasADi)."""
    from cdviz import cli
    from cdviz.planner import DEFAULT_TIME_BUDGET

    assert DEFAULT_TIME_BUDGET_S == DEFAULT_TIME_BUDGET == cli.DEFAULT_TIME_BUDGET_S


def test_strategy_options_match_the_planner():
    """The Strategy dropdown's options are the planner's strategies, in its order (repeated
    in the panel so the editor starts without loading CasADi)."""
    from cdviz import planner

    assert STRATEGIES == planner.STRATEGIES


def test_best_strategy_shows_each_improvement_and_ends_on_the_planners_plan(server, tutorial):
    """With the default strategy the first verified plan is on screen before the solve
    returns, each later one replaces it with an "improved: a m -> b m" notice, and the plan
    shown at the end has the total displacement of the planner's final plan (verified),
    without being drawn a second time."""
    app = EditorApp(server, tutorial)
    app.solve_panel.time_budget.value = 2.0
    record = Recorder(app)
    tokens: list[int] = []
    app.worker.on_start = lambda job: tokens.append(app.animator.plan_token)
    try:
        job = app.request_solve()
        assert (job.strategy, job.time_budget) == ("best", 2.0)
        assert app.worker.wait_idle(180)
    finally:
        app.close()
    # One drawing per improvement: the returned plan (the last improvement) is not redrawn.
    assert app.animator.plan_token - tokens[0] == len(record.events)
    outcome = app.last_outcome
    assert outcome is not None and outcome.plan is not None, outcome
    final = outcome.plan
    assert final.verified and verify_plan(tutorial, final) == ()
    kinds = [event[0] for event in record.events]
    # The run's first trajectory comes first when stage 1 ends before a verified plan.
    improved = [event for event in record.events if event[0] == "improved"]
    assert improved and kinds[len(kinds) - len(improved) :] == ["improved"] * len(improved), kinds
    assert kinds.count("motion") <= 1
    assert record.done_at is not None and record.events[0][1] < record.done_at
    first = improved[0]
    assert first[3].startswith(f"Revision {job.revision}: first plan: {first[2]:.2f} m")
    assert "Verified plan" in first[4]
    for (_, _, before, _, _), (_, _, after, status, _) in zip(improved, improved[1:], strict=False):
        assert after <= before + 1e-9
        if f"{before:.2f}" != f"{after:.2f}":
            assert f"improved: {before:.2f} m -> {after:.2f} m" in status
        else:  # a tie broken by a shorter path says so, not "0.10 m -> 0.10 m"
            assert f"improved: {after:.2f} m, path " in status or (
                f"improved slightly: {after:.2f} m" in status
            )
    assert app.plan_view is not None and app.plan_view.verified
    assert app.plan_view.metrics.total_displacement == pytest.approx(
        final.metrics.total_displacement, abs=1e-9
    )


def test_the_first_trajectory_is_drawn_before_the_verified_plan(server):
    """Through cdviz.planner.solve's on_motion (strategy two-stage on abcd: one run, its
    stage-1 motion first) the editor draws the run's first trajectory at once, marked
    "unverified, stage 1" with nothing displaced, as a still while the solve goes on; the
    verified plan then replaces it and plays. (Which candidate of the default strategy
    comes first is the planner's business: test_best_strategy_shows_each_improvement...
    checks that a first trajectory, when there is one, comes first.)"""
    world = load_world("abcd")
    app = EditorApp(server, world, warm_solver=True)  # as serve does: the search process too
    assert app.solver_ready.wait(300)
    app.solve_panel.strategy.value = "two-stage"
    record = Recorder(app)
    drawn: list[tuple[str, bool]] = []
    load = app.animator.load

    def recording_load(view, **kwargs):
        load(view, **kwargs)
        drawn.append(("verified" if view.verified else "unverified", bool(view.moves)))

    app.animator.load = recording_load  # type: ignore[method-assign]
    playing: list[bool] = []
    shown = app.worker.on_interim
    assert shown is not None

    def interim(job, plan, kind):
        shown(job, plan, kind)
        playing.append(app.animator.playing)

    app.worker.on_interim = interim
    try:
        job = app.request_solve()
        assert job.strategy == "two-stage"
        assert app.worker.wait_idle(180)
        # A still while searching (playback frames cost the browser a core); the final
        # plan plays once the solve has ended.
        assert playing == [False], playing
        assert app.animator.playing
    finally:
        app.close()
    assert [event[0] for event in record.events] == ["motion"]
    _, at, displaced, status, results = record.events[0]
    assert record.done_at is not None and at < record.done_at
    assert displaced == 0.0
    assert "unverified, stage 1" in status and "Unverified, stage 1" in results
    assert drawn[0] == ("unverified", False) and drawn[-1][0] == "verified", drawn
    assert app.plan is not None and app.plan.verified
    assert app.shown_label == "MCD, two-stage"


def test_the_editors_solves_read_its_solver_cache(server, tutorial):
    """The default strategy's MPC runs take their solvers from the cache the editor holds
    (and warms), not from another one: the editor's cache is asked for solvers (MCR: the
    planner runs the paper's MPC among its first candidates)."""
    from cdviz.overlap import SolverCache

    class CountingCache(SolverCache):
        def __init__(self) -> None:
            super().__init__()
            self.asked = 0

        def get(self, *args, **kwargs):
            self.asked += 1
            return super().get(*args, **kwargs)

    cache = CountingCache()
    mcr = dataclasses.replace(
        tutorial, planner=dataclasses.replace(tutorial.planner, objective="mcr")
    )
    app = EditorApp(server, mcr, solver_cache=cache)
    app.solve_panel.time_budget.value = 1.0
    try:
        app.request_solve()
        assert app.worker.wait_idle(180) and app.plan is not None
    finally:
        app.close()
    assert cache.asked > 0


def test_a_better_plan_replaces_the_shown_one_with_a_notice(server, tutorial):
    """Handed the paper's verified plan (0.96 m) and then a better verified one (the grid
    reference, 0.10 m: deterministic, unlike which candidate the planner finishes first),
    the app shows the first, then replaces it: the shown plan, results and the notice
    "improved: 0.96 m -> 0.10 m" all name the better plan; a stale one is not shown."""
    from cdviz.compare import reference_plan
    from cdviz.plan import solve as two_stage

    paper = two_stage(tutorial, seed="off")
    best = reference_plan(tutorial, "mcd-reference", 0.1)
    assert paper.verified and best.verified
    assert best.metrics.total_displacement < paper.metrics.total_displacement - 0.1
    app = EditorApp(server, tutorial)
    try:
        job = SolveJob(tutorial, tutorial.planner, app.state.revision)
        app._interim(job, paper, "improved")
        assert app.plan is paper
        assert app.improvements == [f"first plan: {paper.metrics.total_displacement:.2f} m"]
        app._interim(job, best, "improved")
        notice = (
            f"improved: {paper.metrics.total_displacement:.2f} m -> "
            f"{best.metrics.total_displacement:.2f} m"
        )
        assert app.improvements[-1] == notice
        assert notice in app.solve_panel.status.content
        assert app.plan is best and app.plan_view is not None
        shown = app.plan_view.metrics.total_displacement
        assert f"| total displacement | {shown:.2f} m |" in app.results.text.content
        assert shown == best.metrics.total_displacement
        # A plan for a revision that an edit made stale is not shown.
        assert app.state.apply(move_obstacle("ball", (3.0, 1.8, 0.0))).accepted
        app._interim(job, paper, "improved")
        assert app.plan is None
    finally:
        app.close()


def test_paper_strategy_shows_the_stage_1_trajectory_first(server, tutorial):
    """With strategy "paper" the overlap-stage trajectory is drawn as soon as it exists,
    marked "unverified, stage 1" (no plan export), and then the verified plan of
    plan.solve(seed='off') replaces it."""
    app = EditorApp(server, tutorial)
    app.solve_panel.strategy.value = "paper"
    record = Recorder(app)
    try:
        job = app.request_solve()
        assert job.strategy == "paper"
        assert app.worker.wait_idle(180)
    finally:
        app.close()
    assert [event[0] for event in record.events] == ["motion"]
    kind, at, _, status, results = record.events[0]
    assert record.done_at is not None and at < record.done_at
    assert "unverified, stage 1" in status and "Unverified, stage 1" in results
    assert app.plan is not None and app.plan.verified
    assert app.plan.metrics.extras["seed"] == "off"
    assert app.shown_label == "MCD, paper"
    assert "Verified plan" in app.results.text.content


def test_an_edit_cancels_the_running_best_solve(server, tutorial):
    """An edit during a default-strategy solve cancels it: the worker goes idle long before
    the time budget would end the search, and nothing of the stale solve is shown."""
    app = EditorApp(server, tutorial)
    app.solve_panel.time_budget.value = 60.0
    started = threading.Event()
    app.worker.on_start = lambda job: started.set()
    try:
        app.request_solve()
        assert started.wait(10)
        time.sleep(0.5)  # into the search
        assert app.state.apply(move_obstacle("ball", (3.0, 1.8, 0.0))).accepted
        assert app.worker.wait_idle(30), "the solve was not cancelled"
        assert app.plan is None and app.last_outcome is None
    finally:
        app.close()
