"""Tests of the overlap stage (stage 1): small worlds, short horizons.

Most tests use the uncompiled solver (``compile=False``) so the suite needs no
gcc run per structure; the cache tests compile tiny structures into a
temporary directory.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil

import numpy as np
import pytest
from hypothesis import given
from hypothesis import settings as hypothesis_settings
from hypothesis import strategies as st

from cdviz.cancel import CancelToken
from cdviz.dynamics import robot_model
from cdviz.errors import WorldError
from cdviz.geometry import default_cover, footprint, pair_depths
from cdviz.overlap import (
    OverlapOptions,
    OverlapResult,
    SolverCache,
    cache_dir,
    run_overlap_stage,
    structure_for,
)
from cdviz.overlap.codegen import fallback_structure
from cdviz.world import Circle, Obstacle, PlannerSettings, Robot, World

FAST = OverlapOptions(compile=False, obstacle_budget=4, fixed_budget=4)
"""Small budgets, no gcc: each MPC step is a few milliseconds."""


def _world(
    obstacles: tuple[Obstacle, ...] = (),
    *,
    bounds: tuple[float, float, float, float] = (0.0, -2.0, 7.0, 2.0),
    start: tuple[float, float, float] = (0.5, 0.0, 0.0),
    goal: tuple[float, float, float] = (6.5, 0.0, 0.0),
    objective: str = "mcd",
    horizon: int = 10,
    M_i: float = 0.7,
) -> World:
    return World(
        name="test",
        bounds=bounds,
        robot=Robot(shape=Circle(0.3), model="omni", start=start, goal=goal),
        obstacles=obstacles,
        planner=PlannerSettings(objective=objective, horizon=horizon, M_i=M_i),
    )


def _disk(oid: str, x: float, y: float, r: float, **kw) -> Obstacle:
    return Obstacle(id=oid, shape=Circle(r), pose=(x, y, 0.0), **kw)


def _run(world: World, objective: str | None = None, **kw) -> OverlapResult:
    settings = world.planner
    if objective is not None:
        settings = dataclasses.replace(settings, objective=objective)
    return run_overlap_stage(world, settings, options=kw.pop("options", FAST), **kw)


def _sum(result: OverlapResult, oid: str) -> float:
    return float(np.sum(result.overlaps[:, result.obstacle_ids.index(oid)]))


# --------------------------------------------------------------------------- behaviour


def test_free_world_reaches_goal_and_result_is_consistent():
    """With no obstacles every objective reaches the goal; the result's arrays agree."""
    world = _world()
    for objective in ("mcd", "mcr", "shortest"):
        result = _run(world, objective)
        assert result.status == "reached_goal", result.message
        assert result.reached_goal
        assert np.linalg.norm(result.states[-1, :2] - np.array(world.robot.goal[:2])) <= 0.05
        assert np.allclose(result.states[0], world.robot.start)
        T = len(result.controls)
        assert result.states.shape == (T + 1, 3)
        assert result.overlaps.shape == (T + 1, 0)
        assert len(result.step_ms) == T
        # The states are the model rolled out under the controls (what is executed).
        model = robot_model("omni", world.planner.dt)
        assert np.allclose(model.simulate(result.states[0], result.controls), result.states)
        assert np.all(np.abs(result.controls) <= np.array(model.u_max) + 1e-9)
        json.dumps(result.to_dict())


def test_shortest_ignores_movable_obstacles():
    """The baseline drives straight through a movable obstacle on the direct line."""
    world = _world((_disk("big", 3.5, 0.0, 0.8),))
    result = _run(world, "shortest")
    assert result.reached_goal, result.message
    assert np.max(np.abs(result.states[:, 1])) < 0.02
    assert result.touched == ("big",)
    # The overlaps are the summed circle-pair depth at the executed states.
    expected = pair_depths(
        result.states[:, :2], np.full(len(result.states), 0.3), [[3.5, 0]], [0.8]
    )
    assert np.allclose(result.overlaps[:, 0], expected[:, 0])


def test_mcd_reduces_overlap_against_shortest():
    """On a blocked corridor MCD's summed overlap is at most half the baseline's."""
    world = _world(
        (_disk("a", 2.5, 0.3, 0.7), _disk("b", 4.5, -0.4, 0.7), _disk("c", 4.0, 1.4, 0.5))
    )
    mcd = _run(world, "mcd")
    shortest = _run(world, "shortest")
    assert mcd.reached_goal and shortest.reached_goal
    assert mcd.summed_overlap <= 0.5 * shortest.summed_overlap


def test_mcr_touches_no_more_than_shortest():
    """MCR touches at most as many obstacles as the shortest path on a cluttered corridor."""
    obstacles = (
        _disk("a", 2.0, 0.0, 0.5),
        _disk("b", 3.2, 0.9, 0.5),
        _disk("c", 3.2, -0.9, 0.5),
        _disk("d", 4.5, 0.0, 0.6),
        _disk("e", 5.5, 1.3, 0.5),
    )
    world = _world(obstacles)
    mcr = _run(world, "mcr")
    shortest = _run(world, "shortest")
    assert mcr.reached_goal, mcr.message
    assert len(mcr.touched) <= len(shortest.touched)
    assert len(shortest.touched) >= 2  # the test means something: the line is blocked


def _big_and_small_wall() -> World:
    # A wall across the corridor: a big disk above and a small one below, tangent to
    # each other and to the bounds. At the junction the robot (r 0.3) overlaps both
    # by about 0.3 m; a way through one disk alone reaches 0.6 m deep.
    return _world(
        (_disk("big", 3.5, 1.1, 1.1), _disk("small", 3.5, -0.7, 0.7)),
        bounds=(0.0, -1.4, 7.0, 2.2),
        start=(0.5, 0.3, 0.0),
        goal=(6.5, 0.3, 0.0),
    )


def test_mcd_and_mcr_choose_differently_one_versus_two():
    """MCD squeezes through the junction (two shallow overlaps), MCR crosses one disk."""
    world = _big_and_small_wall()
    mcd = _run(world, "mcd")
    mcr = _run(world, "mcr")
    assert mcd.reached_goal and mcr.reached_goal, (mcd.message, mcr.message)
    assert set(mcd.touched) == {"big", "small"}
    assert len(mcr.touched) == 1
    # MCD spreads its overlap: neither disk is entered as deeply as MCR's one.
    assert np.max(mcd.overlaps) < np.max(mcr.overlaps)


def _two_disk_wall(top_weight: float, bottom_weight: float) -> World:
    # Two equal disks that meet on the direct line and span the corridor.
    return _world(
        (
            _disk("top", 3.5, 1.0, 1.0, weight=top_weight),
            _disk("bottom", 3.5, -1.0, 1.0, weight=bottom_weight),
        )
    )


def test_heavy_obstacle_is_avoided_in_favour_of_a_light_one():
    """Between a heavy and a light disk, MCD goes deeper into the light one."""
    for heavy, light in (("top", "bottom"), ("bottom", "top")):
        weights = {heavy: 10.0, light: 1.0}
        world = _two_disk_wall(weights["top"], weights["bottom"])
        result = _run(world, "mcd")
        assert result.reached_goal, result.message
        assert _sum(result, heavy) < 0.5 * _sum(result, light)


def test_fixed_obstacles_and_bounds_are_never_overlapped():
    """A fixed wall on the direct line: the path goes round it, footprints stay clear."""
    wall = Obstacle(id="wall", shape=Circle(0.8), pose=(3.5, 0.2, 0.0), movable=False)
    post = Obstacle(id="post", shape=Circle(0.25), pose=(5.0, -0.9, 0.0), movable=False)
    world = _world((wall, post, _disk("m", 2.0, -1.2, 0.5)))
    for objective in ("shortest", "mcd", "mcr"):
        result = _run(world, objective)
        assert result.reached_goal, result.message
        assert result.fixed_violations == ()
        model = robot_model("omni", world.planner.dt)
        dense = model.densify(result.states, result.controls, substeps=8)
        for obstacle in (wall, post):
            polygon = footprint(obstacle.shape, obstacle.pose)
            areas = [footprint(world.robot.shape, x).intersection(polygon).area for x in dense]
            assert max(areas) < 1e-9
        xmin, ymin, xmax, ymax = world.bounds
        assert np.all(dense[:, 1] - 0.3 >= ymin - 1e-9) and np.all(dense[:, 1] + 0.3 <= ymax)


def test_dct_big_steps_do_not_jump_over_obstacles():
    """The dct model moves up to 2.1 m per step: overlap and fixed constraints are also
    sampled between states, so neither a thin fixed post nor the swept path cheats."""
    post = Obstacle(id="post", shape=Circle(0.15), pose=(3.5, 0.0, 0.0), movable=False)
    world = dataclasses.replace(
        _world((post, _disk("thin", 5.0, 0.1, 0.15))),
        robot=Robot(shape=Circle(0.3), model="dct", start=(0.5, 0, 0), goal=(6.5, 0, 0)),
    )
    structure = structure_for(world, world.planner, FAST)
    assert structure.interpolation >= 3  # 2.1 m steps, 0.6 m robot circle
    model = robot_model("dct", world.planner.dt)
    for objective in ("shortest", "mcd"):
        result = _run(world, objective)
        assert result.reached_goal, result.message
        dense = model.densify(result.states, result.controls, substeps=16)
        polygon = footprint(post.shape, post.pose)
        areas = [footprint(world.robot.shape, x).intersection(polygon).area for x in dense]
        assert max(areas) < 1e-9, objective
        # Touched is judged on the dense path too: it agrees with an exact check.
        depth = pair_depths(dense[:, :2], np.full(len(dense), 0.3), [[5.0, 0.1]], [0.15])
        if np.max(depth) > 1e-3:
            assert "thin" in result.touched
        if "thin" in result.touched:
            assert np.max(depth) > 0


def test_dead_end_behind_a_fixed_partition_is_avoided():
    """A fixed partition blocks the direct line, the door is off to the side: the robot
    finds the door (the grid guide) instead of stalling in front of the wall."""
    from cdviz.world import Box

    partition = Obstacle(
        id="partition", shape=Box(size=(0.2, 4.4)), pose=(4.0, -0.8, 0.0), movable=False
    )
    world = _world(
        (partition,), bounds=(0.0, -3.0, 8.0, 3.0), start=(1.0, 0.0, 0.0), goal=(7.0, 0.0, 0.0)
    )
    result = _run(world, "mcd")
    assert result.reached_goal, result.message
    assert result.fixed_violations == ()
    crossing = result.states[np.argmin(np.abs(result.states[:, 0] - 4.0))]
    assert crossing[1] > 1.4  # through the door
    # The world is a real trap: drawn straight at the goal, the robot stalls.
    unguided = _run(world, "mcd", options=dataclasses.replace(FAST, guide=False))
    assert unguided.status == "stalled"


def test_no_way_past_fixed_obstacles_is_reported():
    """A fixed wall across the whole corridor: the run does not reach the goal and says so."""
    wall = Obstacle(
        id="wall", shape=Circle(2.5), pose=(3.5, 0.0, 0.0), movable=False
    )  # covers y in [-2.5, 2.5] > the bounds
    world = _world((wall,))
    result = _run(world, "shortest", max_steps=80)
    assert result.status == "stalled"
    assert not result.reached_goal
    assert "stalled" in result.message and "from the goal" in result.message
    assert "wall off the goal" in result.message
    assert result.fixed_violations == ()
    assert len(result.controls) < 80


# --------------------------------------------------------------------------- control


def test_progress_is_called_once_per_step():
    """The progress callback sees steps 1, 2, ..., T with a constant max_steps."""
    calls: list[tuple[int, int]] = []
    result = _run(_world(), progress=lambda step, total: calls.append((step, total)))
    assert [c[0] for c in calls] == list(range(1, len(result.step_ms) + 1))
    assert len({c[1] for c in calls}) == 1
    assert calls[0][1] >= len(result.step_ms)


def test_cancel_stops_within_one_step():
    """Cancelling during step 3 ends the run before step 4: status cancelled, 3 controls."""
    token = CancelToken()
    assert not token.cancelled

    def progress(step: int, total: int) -> None:
        if step == 3:
            token.cancel()

    result = _run(_world(), progress=progress, cancel=token)
    assert token.cancelled
    assert result.status == "cancelled"
    assert len(result.controls) == 3
    assert len(result.states) == 4


def test_step_limit_is_reported():
    """A run cut short by max_steps says step_limit."""
    result = _run(_world(), max_steps=5)
    assert result.status == "step_limit"
    assert len(result.controls) == 5


# --------------------------------------------------------------------------- caching


def test_in_process_cache_is_keyed_by_structure():
    """Same structure -> the same solver; a changed horizon or cover -> a new one."""
    world = _world((_disk("a", 3.0, 0.0, 0.5),))
    cache = SolverCache()
    a, _ = cache.get(structure_for(world, world.planner, FAST), FAST)
    b, built = cache.get(structure_for(world, world.planner, FAST), FAST)
    assert a is b and not built
    longer = dataclasses.replace(world.planner, horizon=world.planner.horizon + 1)
    c, built = cache.get(structure_for(world, longer, FAST), FAST)
    assert built and c is not a
    other_cover = dataclasses.replace(
        world, robot=dataclasses.replace(world.robot, shape=Circle(0.25))
    )
    d, built = cache.get(structure_for(other_cover, world.planner, FAST), FAST)
    assert built and d is not a
    # Editing obstacles, weights, start or goal does not change the structure.
    moved = _world((_disk("a", 4.0, 0.5, 0.9, weight=3.0),), goal=(6.0, 1.0, 0.0))
    assert structure_for(moved, moved.planner, FAST) == structure_for(world, world.planner, FAST)


def test_solver_key_ignores_docstrings_and_comments_but_not_code():
    """Rewording a docstring or comment in the solver's source keeps every compiled
    library; a change to the code (or an attribute's type) does not."""
    from pathlib import Path

    from cdviz.overlap import nlp

    source = Path(nlp.__file__).read_text()
    reworded = source.replace('"""', '"""Reworded. ', 1) + "\n# a new comment\n"
    assert reworded != source
    assert nlp.code_fingerprint(reworded) == nlp.code_fingerprint(source)
    changed = source.replace("SQRT_EPS = 1e-9", "SQRT_EPS = 1e-8", 1)
    assert changed != source
    assert nlp.code_fingerprint(changed) != nlp.code_fingerprint(source)
    attribute = 'class A:\n    x: int\n    """the x"""\n'
    assert nlp.code_fingerprint(attribute) == nlp.code_fingerprint("class A:\n    x: int\n")
    assert nlp.code_fingerprint(attribute) != nlp.code_fingerprint("class A:\n    x: float\n")


def test_compiled_cache_on_disk_is_keyed_and_not_reused_across_structures(tmp_path):
    """A compiled solver is saved and reloaded; another structure's file is never used."""
    options = OverlapOptions(cache_dir=str(tmp_path), obstacle_budget=2, fixed_budget=2)
    world = _world((_disk("a", 3.0, 0.1, 0.5),), horizon=4)
    first = SolverCache().prepare(world, options=options)
    assert first.compiled and first.library is not None
    assert first.library.parent == tmp_path / "overlap"
    again = SolverCache().prepare(world, options=options)
    assert again.library == first.library and again.build_s < first.build_s

    # Plant the first structure's library under the second structure's key: the
    # metadata does not match, so it is rebuilt rather than loaded.
    other = dataclasses.replace(world.planner, horizon=5)
    key = structure_for(world, other, options).key()
    assert key != structure_for(world, world.planner, options).key()
    planted = tmp_path / "overlap" / f"{key}.so"
    shutil.copy(first.library, planted)
    shutil.copy(first.library.with_suffix(".json"), planted.with_suffix(".json"))
    second = SolverCache().prepare(world, other, options)
    meta = json.loads(planted.with_suffix(".json").read_text())
    assert meta["key"] == key and meta["structure"]["horizon"] == 5
    assert second.solver.size_in(0) != first.solver.size_in(0)  # a horizon-5 NLP
    # The default cache lives under the user's cache directory, never the repo.
    assert "cdviz" in str(cache_dir())


def test_compiled_and_uncompiled_solvers_agree(tmp_path):
    """The compiled stage-wise derivatives give the same trajectory as casadi's own."""
    world = _world((_disk("a", 3.0, 0.2, 0.6), _disk("b", 4.5, -0.5, 0.5)), horizon=6)
    compiled = OverlapOptions(cache_dir=str(tmp_path), obstacle_budget=2, fixed_budget=2)
    plain = dataclasses.replace(compiled, compile=False)
    a = run_overlap_stage(world, options=compiled, max_steps=25)
    b = run_overlap_stage(world, options=plain, max_steps=25)
    assert np.allclose(a.states, b.states, atol=1e-5)


def test_robot_cover_defaults_and_overrides():
    """The robot cover is geometry.default_cover unless a circle count is given; an
    unknown objective is refused by PlannerSettings, and by the stage itself if one
    slips past it."""
    world = _world()
    s = structure_for(world, world.planner, FAST)
    assert s.robot_radii == default_cover(world.robot.shape).radii
    with pytest.raises(WorldError, match="objective: found 'fastest'"):
        dataclasses.replace(world.planner, objective="fastest")
    forged = dataclasses.replace(world.planner)
    object.__setattr__(forged, "objective", "fastest")
    with pytest.raises(ValueError, match="fastest"):
        run_overlap_stage(world, forged)


# --------------------------------------------------------------------------- shipped worlds


@pytest.mark.slow
def test_shipped_worlds_quality():
    """Every objective reaches the goal on every shipped world; on abcd MCD at most halves
    the baseline's summed overlap and MCR touches fewer; MCR never touches more weight
    (the summed weight of the obstacles touched: the count when all weights are 1, as
    on every shipped world but two-rooms, where MCR rightly takes two light boxes
    rather than the heavy cabinet the baseline drives through)."""
    from cdviz.world import load_world, shipped_worlds

    options = OverlapOptions()
    for name in shipped_worlds():
        world = load_world(name)
        results = {}
        for objective in ("shortest", "mcd", "mcr"):
            settings = dataclasses.replace(world.planner, objective=objective)
            result = run_overlap_stage(world, settings, options=options)
            assert result.reached_goal, (name, objective, result.message)
            assert result.fixed_violations == (), (name, objective)
            results[objective] = result
        weight = {o.id: o.weight for o in world.movable}

        mcr_weight = sum(weight[i] for i in results["mcr"].touched)
        assert mcr_weight <= sum(weight[i] for i in results["shortest"].touched), name
        if all(w == 1.0 for w in weight.values()):
            assert len(results["mcr"].touched) <= len(results["shortest"].touched), name
        if name == "abcd":
            assert results["mcd"].summed_overlap <= 0.5 * results["shortest"].summed_overlap
            assert len(results["mcr"].touched) < len(results["shortest"].touched)


def test_prepare_builds_every_requested_objective():
    """SolverCache.prepare warms one solver per objective structure it is asked for, and
    with fatrop the IPOPT solver that retries its failed calls."""
    world = _world((_disk("a", 3.0, 0.0, 0.5),), horizon=5)
    cache = SolverCache()
    cache.prepare(world, options=FAST, objectives=("mcd", "mcr", "shortest"))
    assert cache.builds == 6
    for objective in ("mcd", "mcr", "shortest"):
        settings = dataclasses.replace(world.planner, objective=objective)
        structure = structure_for(world, settings, FAST)
        assert structure.solver == "fatrop"
        _, built = cache.get(structure, FAST)
        assert not built, objective
        fallback, built = cache.get(fallback_structure(structure), FAST)
        assert not built and fallback.structure.solver == "ipopt", objective


def test_prepare_builds_no_fallback_where_none_is_used():
    """Without the fallback option, or with IPOPT itself, prepare builds one solver."""
    world = _world((_disk("a", 3.0, 0.0, 0.5),), horizon=5)
    for options in (
        OverlapOptions(compile=False, fallback=False),
        OverlapOptions(compile=False, solver="ipopt"),
    ):
        cache = SolverCache()
        cache.prepare(world, options=options)
        assert cache.builds == 1 and len(cache) == 1


class _CancelAfterReads:
    """A cancel flag that is off for its first ``n`` reads and on from then on."""

    def __init__(self, n: int):
        self.n = n
        self.reads = 0

    @property
    def cancelled(self) -> bool:
        self.reads += 1
        return self.reads > self.n


def test_a_cancel_stops_an_ipopt_call_after_its_current_iteration():
    """IPOPT asks the run's cancel after every iteration (its iteration callback), so a
    cancel that turns on inside a solver call ends that call, not only the run at the
    next step: a call's own cap is 5 s, far past a planner's budget."""
    world = _world((_disk("a", 3.0, 0.0, 0.5),), horizon=5)
    options = OverlapOptions(compile=False, solver="ipopt", obstacle_budget=4, fixed_budget=4)
    whole = run_overlap_stage(world, options=options, max_steps=1)
    assert whole.iterations >= 5, "the first step converges too fast to cut"
    # Read 1 is the loop's check before step 0 (off); read 2 is IPOPT's first iteration.
    token = _CancelAfterReads(1)
    cut = run_overlap_stage(world, options=options, cancel=token)
    assert cut.status == "cancelled"
    assert len(cut.step_ms) == 1 and cut.iterations <= 2
    # Off throughout, the callback changes nothing.
    again = run_overlap_stage(world, options=options, max_steps=1, cancel=_CancelAfterReads(10**9))
    assert again.iterations == whole.iterations


@hypothesis_settings(max_examples=40, deadline=None)
@given(
    poses=st.lists(
        st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-math.pi, math.pi)),
        min_size=1,
        max_size=5,
    ),
    obstacle=st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(0.1, 1.5)),
)
def test_overlaps_are_summed_circle_pair_depths(poses, obstacle):
    """The result's per-state overlap equals geometry.overlap_depth of the two covers."""
    from cdviz.geometry import overlap_depth
    from cdviz.overlap.circles import Circles, depth_per_obstacle
    from cdviz.world import Box

    robot = Box(size=(0.8, 0.3))
    cover = default_cover(robot)
    ox, oy, r = obstacle
    obstacles = (Obstacle(id="o", shape=Box(size=(2 * r, r)), pose=(ox, oy, 0.4)),)
    circles = Circles.of(obstacles)
    got = depth_per_obstacle(cover, np.asarray(poses), circles, 1)[:, 0]
    o_cover = default_cover(obstacles[0].shape)
    expected = [overlap_depth(cover, pose, o_cover, obstacles[0].pose) for pose in poses]
    assert np.allclose(got, expected)


def test_start_at_goal_takes_no_steps():
    """A start within the goal tolerance is reported reached with an empty trajectory."""
    world = _world((_disk("a", 3.0, 0.0, 0.5),), start=(2.0, 0.0, 0.0), goal=(2.01, 0.0, 0.0))
    result = _run(world)
    assert result.status == "reached_goal"
    assert result.states.shape == (1, 3) and result.controls.shape == (0, 3)
    assert result.overlaps.shape == (1, 1) and result.step_ms == ()


def test_disk_cache_is_pruned_to_the_most_recent_entries(tmp_path):
    """Old compiled solvers are deleted (with their metadata); the newest are kept."""
    import os

    from cdviz.overlap.codegen import prune_cache

    for k in range(5):
        for suffix in (".so", ".json"):
            path = tmp_path / f"entry{k}{suffix}"
            path.write_text("x")
            os.utime(path, (1000 + k, 1000 + k))
    prune_cache(tmp_path, keep=2)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "entry3.json",
        "entry3.so",
        "entry4.json",
        "entry4.so",
    ]


def test_thin_fixed_walls_leave_their_corridor_open():
    """A corridor 0.9 m wide between two thin fixed walls lets a 0.6 m robot through.

    With a loose cover each 6 m wall would sit inside circles of radius ~0.8 m and
    close the corridor; fixed obstacles get geometry.tight_cover instead.
    """
    from cdviz.world import Box

    walls = tuple(
        Obstacle(id=f"wall{k}", shape=Box((6.0, 0.1)), pose=(3.5, y, 0.0), movable=False)
        for k, y in enumerate((0.5, -0.5))
    )
    result = _run(
        _world(walls, objective="shortest"), options=dataclasses.replace(FAST, fixed_budget=8)
    )
    assert result.reached_goal, result.message
    assert result.fixed_violations == ()
    assert np.all(np.abs(result.states[:, 1]) < 0.5 - 0.05 - 0.3 + 1e-6)


def _two_openings(cabinet_weight: float) -> World:
    # A fixed partition at x = 4 with two 1 m openings: the lower one on the direct
    # line is closed by two small boxes, the upper one (1.6 m above) by one cabinet.
    from cdviz.world import Box

    def part(oid: str, y0: float, y1: float) -> Obstacle:
        return Obstacle(
            id=oid, shape=Box(size=(0.2, y1 - y0)), pose=(4.0, (y0 + y1) / 2, 0.0), movable=False
        )

    obstacles = (
        part("low", 0.0, 1.0),
        part("mid", 2.0, 2.6),
        part("high", 3.6, 5.0),
        Obstacle(id="box-1", shape=Box(size=(0.45, 0.48)), pose=(4.0, 1.25, 0.0)),
        Obstacle(id="box-2", shape=Box(size=(0.45, 0.48)), pose=(4.0, 1.75, 0.0)),
        Obstacle(
            id="cabinet", shape=Box(size=(0.5, 0.98)), pose=(4.0, 3.1, 0.0), weight=cabinet_weight
        ),
    )
    return _world(
        obstacles,
        bounds=(0.0, 0.0, 8.0, 5.0),
        start=(0.8, 1.5, 0.0),
        goal=(7.2, 1.5, 0.0),
        objective="mcr",
    )


def test_mcr_weights_choose_the_opening():
    """The paper's discussion: with equal weights MCR removes the one cabinet (a detour),
    with the cabinet weighing 10 the two light boxes on the direct line."""
    for cabinet_weight, expected in ((10.0, {"box-1", "box-2"}), (1.0, {"cabinet"})):
        result = _run(_two_openings(cabinet_weight))
        assert result.reached_goal, result.message
        assert result.fixed_violations == ()
        assert set(result.touched) == expected, cabinet_weight
    # The paper's plain MPC keeps the way it first heads (the direct line) either way.
    plain = _run(_two_openings(1.0), options=dataclasses.replace(FAST, mcr_route=False))
    assert plain.reached_goal and set(plain.touched) == {"box-1", "box-2"}


def test_guide_route_is_followed_in_order():
    """A route that goes out of the way (up, along, down) is followed, not cut off."""
    world = _world(objective="mcd")
    route = ((0.5, 0.0, 0.0), (0.5, 1.5, 0.0), (6.5, 1.5, 0.0), (6.5, 0.0, 0.0))
    result = _run(world, options=dataclasses.replace(FAST, guide_route=route, route_lookahead=0.5))
    assert result.reached_goal, result.message
    middle = result.states[np.abs(result.states[:, 0] - 3.5) < 1.0]
    assert len(middle) and np.all(middle[:, 1] > 1.0)


def test_guide_route_leading_away_from_the_goal_does_not_stall():
    """Progress along the route counts: 5 m away from a goal 0.5 m off, then back."""
    world = _world(start=(6.0, 0.0, 0.0), goal=(6.5, 0.0, 0.0), objective="mcd")
    route = ((6.0, 0.0, 0.0), (0.8, 0.0, 0.0), (6.5, 0.0, 0.0))
    result = _run(world, options=dataclasses.replace(FAST, guide_route=route, route_lookahead=0.5))
    assert result.reached_goal, result.message
    assert np.min(result.states[:, 0]) < 1.5
    assert len(result.controls) > 35  # longer than the stall window (30 steps)


def test_unusable_cache_falls_back_to_the_uncompiled_solver(tmp_path):
    """A cache path that cannot be created costs speed, not the solve: a warning, same result."""
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("a file where the cache directory should go")
    world = _world(horizon=5)
    options = dataclasses.replace(FAST, compile=True, cache_dir=str(blocker / "cache"))
    if shutil.which("gcc") is None:
        pytest.skip("no gcc: the compiled path is not taken at all")
    with pytest.warns(RuntimeWarning, match="uncompiled solver"):
        result = _run(world, "shortest", options=options)
    assert result.reached_goal


# --------------------------------------------------------------------------- the cache object


def test_solver_cache_builds_once_and_reuses_across_runs():
    """A SolverCache held by the caller builds a structure's solver on the first run only:
    a second run with the same structure (an edited obstacle, a new goal) adds no build
    and uses the same solver object; a new horizon builds a second one."""
    cache = SolverCache()
    world = _world((_disk("a", 3.0, 0.0, 0.5),), horizon=5)
    first = run_overlap_stage(world, options=FAST, cache=cache, max_steps=3)
    assert cache.builds == 1 and len(cache) == 1
    solver, built = cache.get(structure_for(world, world.planner, FAST), FAST)
    assert not built
    edited = _world((_disk("a", 3.5, 0.3, 0.7, weight=2.0),), horizon=5, goal=(6.0, 0.5, 0.0))
    second = run_overlap_stage(edited, options=FAST, cache=cache, max_steps=3)
    assert cache.builds == 1 and len(cache) == 1
    assert cache.get(structure_for(edited, edited.planner, FAST), FAST) == (solver, False)
    assert len(first.step_ms) == len(second.step_ms) == 3
    longer = dataclasses.replace(world.planner, horizon=6)
    run_overlap_stage(world, longer, options=FAST, cache=cache, max_steps=1)
    assert cache.builds == 2 and len(cache) == 2


def test_separate_caches_do_not_share_solvers():
    """Two SolverCache objects each build their own solver (the editor's warm cache is
    its own, not the library default's)."""
    world = _world(horizon=4)
    a, b = SolverCache(), SolverCache()
    sa = a.prepare(world, options=FAST)
    sb = b.prepare(world, options=FAST)
    assert sa is not sb and a.builds == b.builds == 2  # fatrop and its IPOPT fallback


def test_verbose_prints_the_solver_log(capfd):
    """verbose=True shows the NLP solver's own iteration log (fatrop's and IPOPT's
    'iter  objective' table), not only cdviz's line per step; quiet runs print nothing."""
    world = _world(horizon=4)
    cache = SolverCache()
    run_overlap_stage(world, options=FAST, cache=cache, max_steps=2)
    assert capfd.readouterr().out == ""
    for solver in ("fatrop", "ipopt"):
        options = dataclasses.replace(FAST, solver=solver)
        run_overlap_stage(world, options=options, cache=cache, max_steps=2, verbose=True)
        out = capfd.readouterr().out
        assert "objective" in out and "inf_pr" in out, solver  # the solver's table header
        assert "step    0" in out, solver


# --------------------------------------------------------------------------- options


def test_option_keywords_and_groups_are_the_same_options():
    """A short keyword sets the field of its group: OverlapOptions(obstacle_budget=4) equals
    OverlapOptions(budgets=Budgets(movable=4)), also through dataclasses.replace; an
    unknown keyword is a TypeError naming it and the allowed ones."""
    from cdviz.overlap import Budgets, McrCost, Steering

    assert OverlapOptions(obstacle_budget=4, mcr_relax=0.5) == OverlapOptions(
        budgets=Budgets(movable=4), mcr=McrCost(relax=0.5)
    )
    replaced = dataclasses.replace(OverlapOptions(), mcr_route=False, route_lookahead=0.5)
    assert replaced.steering == Steering(mcr_route=False, route_lookahead=0.5)
    assert replaced.budgets == Budgets()
    with pytest.raises(TypeError, match="obstacle_budgets.*allowed:.*obstacle_budget"):
        OverlapOptions(obstacle_budgets=4)


def test_option_defaults_are_unchanged():
    """The grouped options keep the defaults the flat OverlapOptions had (figures stay)."""
    o = OverlapOptions()
    flat = {
        "obstacle_budget": (o.budgets.movable, 12),
        "fixed_budget": (o.budgets.fixed, 8),
        "max_steps": (o.budgets.max_steps, None),
        "robot_circles": (o.budgets.robot_circles, None),
        "interpolation": (o.budgets.interpolation, None),
        "goal_tolerance": (o.stall.goal_tolerance, 0.05),
        "solver": (o.nlp.name, "fatrop"),
        "compile": (o.nlp.compile, True),
        "cache_dir": (o.nlp.cache_dir, None),
        "stall_steps": (o.stall.steps, 30),
        "stall_distance": (o.stall.distance, 0.05),
        "max_failures": (o.stall.max_failures, 5),
        "fixed_margin": (o.fixed_margin, 0.005),
        "guide": (o.steering.guide, True),
        "mcr_eta": (o.mcr.eta, 100.0),
        "mcr_eps": (o.mcr.eps, 0.05),
        "max_iter": (o.nlp.max_iter, 100),
        "terminal_delta": (o.terminal_delta, 1.0),
        "mcr_smooth": (o.mcr.smooth, 0.05),
        "mcr_patience": (o.mcr.patience, 4),
        "mcr_relax": (o.mcr.relax, 0.3),
        "mcr_scale": (o.mcr.scale, 1e-3),
        "tol": (o.nlp.tol, 1e-4),
        "guide_route": (o.steering.guide_route, None),
        "route_lookahead": (o.steering.route_lookahead, None),
        "mcr_route": (o.steering.mcr_route, True),
        "mcr_route_penalty": (o.steering.mcr_route_penalty, 10.0),
        "route_release": (o.steering.route_release, ()),
    }
    assert {k: v[0] for k, v in flat.items()} == {k: v[1] for k, v in flat.items()}


class _CancelInStep:
    """A cancel flag that turns on inside MPC step ``k``: after ``k`` steps have been
    reported (the progress callback), its first read is the loop's check before step
    ``k`` (still off) and every later read is inside that step."""

    def __init__(self, k: int):
        self.k = k
        self.steps = 0
        self.reads_in_step = 0

    def progress(self, step: int, max_steps: int) -> None:
        self.steps += 1

    @property
    def cancelled(self) -> bool:
        if self.steps < self.k:
            return False
        self.reads_in_step += 1
        return self.reads_in_step > 1


def test_a_cancel_inside_a_stalled_step_skips_the_ipopt_retry():
    """On sliders-s16-003 the paper's MPC stalls from step 3 on: fatrop fails, and
    without a cancel the step retries with IPOPT (300 iterations, about 1 s) and solves
    again. A cancel that comes during step 3 stops the run after that step's first
    fatrop solve (at most fatrop's 100 iterations more than the first three steps),
    instead of after the whole step (300 IPOPT iterations more)."""
    from cdviz.generate import generate_world

    world = generate_world("sliders", 16, 3)
    three = run_overlap_stage(world, max_steps=3)
    four = run_overlap_stage(world, max_steps=4)
    assert four.iterations >= three.iterations + 300, "step 3 no longer stalls here"
    token = _CancelInStep(3)
    cut = run_overlap_stage(world, cancel=token, progress=token.progress)
    assert cut.status == "cancelled"
    assert len(cut.step_ms) == 4
    assert cut.iterations <= three.iterations + 100
