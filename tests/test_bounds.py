"""Bounded resources (issue 14, items 2 and 3): valid worlds at the format's caps finish or
refuse cleanly within 2 GB, and a cancel lands quickly in stage 2, the check and the grids.

The memory tests run each case in a subprocess under ``RLIMIT_AS`` = 2 GB and a timeout:
it must exit 0 having printed what it did (a verified plan, or the clear refusal it
expects); a ``MemoryError``, a ``bad_alloc``, a traceback or the timeout fails it. The
cancel tests start the work in a thread, cancel after a short delay and require
:class:`cdviz.errors.CancelledError` within a generous bound (the machine is shared; the
real latency is measured in ``benchmarks/bounds.py``).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cdviz.cancel import CancelToken
from cdviz.errors import CancelledError, CdvizError
from cdviz.grid import path_motion, seed_resolution, solve_mcr
from cdviz.grid.lattice import GRID_MEMORY_BUDGET, grid_bytes, make_grid, node_count
from cdviz.result import OverlapSummary, Plan
from cdviz.verify import verify_plan
from cdviz.world import Box, Circle, Obstacle, Polygon, Robot, World

MEMORY_CAP = 2 * 1024**3
"""The address-space cap of the subprocess cases [bytes] (the issue's 2 GB)."""
CASE_TIMEOUT = 240.0
"""Wall-clock bound of one subprocess case [s] (the target is 60 s on an idle machine;
the machine is shared by several agents)."""
CANCEL_BOUND = 1.0
"""How soon a cancelled call must raise [s] (the target is 100 ms; shared machine)."""

ROOT = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------- worlds


def star(n_vertices: int = 256, outer: float = 0.5, inner: float = 0.25) -> Polygon:
    """A star polygon of ``n_vertices`` (the format's cap is 256) [m]."""
    a = 2 * math.pi * np.arange(n_vertices) / n_vertices
    r = np.where(np.arange(n_vertices) % 2 == 0, outer, inner)
    return Polygon(
        vertices=tuple(
            (float(x), float(y)) for x, y in zip(r * np.cos(a), r * np.sin(a), strict=True)
        )
    )


def star_world(count: int = 7) -> World:
    """``count`` movable 256-vertex stars across a box robot's straight path."""
    obstacles = tuple(
        Obstacle(id=f"star{k}", shape=star(), pose=(2.0 + 1.2 * k, 0.1 * (-1) ** k, 0.0))
        for k in range(count)
    )
    return World(
        name="stars",
        bounds=(0.0, -5.0, 4.0 + 1.2 * count, 5.0),
        robot=Robot(
            shape=Box(size=(0.6, 0.4)), start=(0.5, 0.0, 0.0), goal=(2.5 + 1.2 * count, 0.0, 0.0)
        ),
        obstacles=obstacles,
    )


def crowd_world(count: int = 500) -> World:
    """``count`` (the cap) small obstacles on a 25 x 20 grid, a disk robot crossing them."""
    obstacles = []
    for k in range(count):
        i, j = divmod(k, 20)
        shape = Circle(radius=0.15) if k % 2 else Box(size=(0.3, 0.2))
        obstacles.append(
            Obstacle(
                id=f"o{k}",
                shape=shape,
                pose=(1.0 + i, 0.5 + j + 0.3 * (i % 2), 0.1 * k),
                movable=k % 7 != 0,
            )
        )
    return World(
        name="crowd",
        bounds=(0.0, 0.0, 27.0, 21.0),
        robot=Robot(shape=Circle(radius=0.3), start=(0.4, 10.4, 0.0), goal=(26.5, 10.4, 0.0)),
        obstacles=tuple(obstacles),
    )


def huge_world(half: float = 1.0e4) -> World:
    """The largest bounds the format allows (20 km square), a ``dct`` robot, two boxes."""
    return World(
        name="huge",
        bounds=(-half, -half, half, half),
        robot=Robot(
            shape=Box(size=(0.6, 0.4)), model="dct", start=(0.0, 0.0, 0.0), goal=(8.0, 0.0, 0.0)
        ),
        obstacles=(
            Obstacle(id="fixed", shape=Box(size=(1.0, 1.0)), pose=(4.0, 0.0, 0.0), movable=False),
            Obstacle(id="loose", shape=Box(size=(1.0, 1.0)), pose=(4.0, 1.5, 0.0)),
        ),
    )


def straight_probe(world: World, waypoints: list[tuple[float, float, float]] | None = None) -> Plan:
    """A plan whose motion is the model's path through ``waypoints`` (default start -> goal)."""
    path = np.array(waypoints or [world.robot.start, world.robot.goal], dtype=float)
    states, controls = path_motion(world, path, world.planner.dt)
    return Plan(
        world=world.name,
        objective="mcd",
        settings={},
        dt=world.planner.dt,
        states=tuple(map(tuple, states)),
        controls=tuple(map(tuple, controls)),
        overlap=OverlapSummary(
            status="reached_goal", obstacle_ids=tuple(o.id for o in world.movable)
        ),
        model=world.robot.model,
        limits=dict(world.robot.limits),
    )


# --------------------------------------------------------------------------- subprocess cases


def run_capped(body: str) -> subprocess.CompletedProcess[str]:
    """Run ``body`` (Python, with this module's helpers imported) under the memory cap."""
    preamble = textwrap.dedent(
        f"""
        import resource, sys
        resource.setrlimit(resource.RLIMIT_AS, ({MEMORY_CAP}, {MEMORY_CAP}))
        sys.path.insert(0, {str(ROOT / "tests")!r})
        from test_bounds import *
        """
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-c", preamble + textwrap.dedent(body)],
        capture_output=True,
        check=False,
        text=True,
        timeout=CASE_TIMEOUT,
        env=env,
        cwd=str(ROOT),
    )


def assert_clean(result: subprocess.CompletedProcess[str], expect: str) -> None:
    """Exit 0, ``expect`` printed, no traceback or allocation failure anywhere."""
    output = result.stdout + result.stderr
    for bad in ("Traceback", "MemoryError", "bad_alloc", "Unable to allocate"):
        assert bad not in output, output[-3000:]
    assert result.returncode == 0, output[-3000:]
    assert expect in result.stdout, output[-3000:]


def test_seven_star_obstacles_are_displaced_within_2_gb():
    """Stage 2 and the exact check on a straight path through seven movable 256-vertex
    stars finish within 2 GB with a verified plan that moved all seven (main: 15.7 GB)."""
    result = run_capped(
        """
        from cdviz.plan import displace_and_check
        world = star_world(7)
        plan = displace_and_check(world, straight_probe(world))
        print("verified", plan.verified, len(plan.displaced), plan.problems)
        """
    )
    assert_clean(result, "verified True 7 ()")


def test_five_hundred_obstacles_stage_2_and_check_within_2_gb():
    """500 obstacles (the cap), a path through a row of them: stage 2 and the check end
    within 2 GB with every movable obstacle on the path moved or reported, the plan checked."""
    result = run_capped(
        """
        from cdviz.plan import displace_and_check
        world = crowd_world(500)
        plan = displace_and_check(world, straight_probe(world))
        touched = len(plan.displaced) + len(plan.unresolved)
        print("checked", touched > 0, plan.verified == (not plan.problems))
        """
    )
    assert_clean(result, "checked True True")


def test_grid_references_refuse_or_adapt_within_2_gb():
    """A 20 km world (MCR and MCD) and a 30 m one (MCR): an explicit fine resolution is
    refused before any allocation, naming the finest resolution that fits; the seed
    resolution adapts to the budget (main: "Unable to allocate" / 4 GB)."""
    result = run_capped(
        """
        from cdviz.errors import CdvizError
        from cdviz.grid import solve_mcd, solve_mcr, seed_resolution
        for world, solver in ((huge_world(), solve_mcr), (huge_world(15.0), solve_mcr),
                              (huge_world(), solve_mcd)):
            try:
                solver(world, 0.1)
                print("solved")
            except CdvizError as error:
                assert "use a resolution of at least" in str(error), error
                print("refused")
        res, k = seed_resolution(huge_world())
        from cdviz.grid.lattice import node_count, grid_bytes, GRID_MEMORY_BUDGET
        assert grid_bytes(node_count(huge_world(), res, k), 1) <= GRID_MEMORY_BUDGET
        print("adapted", res)
        """
    )
    assert_clean(result, "refused\nrefused\nrefused\nadapted")


# --------------------------------------------------------------------------- in-process


def test_a_refused_grid_names_the_limit_and_the_fix():
    """make_grid refuses a grid past the budget with the nodes, the GB, the budget and the
    finest resolution that fits; that resolution does fit."""
    world = huge_world()
    with pytest.raises(CdvizError) as caught:
        make_grid(world, 0.1, 16, 1)
    message = str(caught.value)
    assert "GB" in message and "budget" in message and "resolution of at least" in message
    finest = float(message.split("resolution of at least ")[1].split(" m", maxsplit=1)[0])
    assert grid_bytes(node_count(world, finest, 16), 1) <= GRID_MEMORY_BUDGET
    make_grid(world, finest, 16, 1)  # builds


def test_seed_resolution_is_unchanged_on_small_worlds():
    """The budget only coarsens worlds that need it: a 10 x 5 m world keeps 0.1 m / 0.2 m."""
    small = huge_world(5.0)
    assert seed_resolution(small) == (0.2, 16)
    disk = World(
        name="disk",
        bounds=(0.0, 0.0, 10.0, 5.0),
        robot=Robot(shape=Circle(radius=0.3), start=(1.0, 1.0, 0.0), goal=(9.0, 1.0, 0.0)),
    )
    assert seed_resolution(disk) == (0.1, 1)


def run_and_cancel(
    work: Any, delay: float, ready: threading.Event | None = None
) -> tuple[BaseException | None, float]:
    """Run ``work(token)`` in a thread, cancel ``delay`` [s] after it started (or after
    ``ready`` is set); (what it raised, how long after the cancel it ended [s])."""
    token = CancelToken()
    outcome: dict[str, Any] = {}

    def target() -> None:
        try:
            work(token)
        except BaseException as error:  # noqa: BLE001 - handed to the test
            outcome["error"] = error
        outcome["end"] = time.perf_counter()

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    if ready is not None:
        ready.wait(timeout=120.0)
    time.sleep(delay)
    cancelled_at = time.perf_counter()
    token.cancel()
    thread.join(timeout=60.0)
    assert not thread.is_alive(), "the work did not end within 60 s of the cancel"
    return outcome.get("error"), outcome["end"] - cancelled_at


def test_cancel_during_placement_of_a_star_polygon():
    """Cancelling 0.2 s into the placement of the second 256-vertex star raises
    CancelledError within the bound (main: the placement ran to its end first)."""
    from cdviz.displace import run_displacement_stage
    from cdviz.dynamics import robot_model

    world = star_world(7)
    probe = straight_probe(world)
    model = robot_model(probe.model, probe.dt, probe.limits)
    dense = model.densify(probe.states_array, probe.controls_array, 4)
    placing = threading.Event()  # set when the second star's placement starts

    def progress(done: int, total: int) -> None:
        if done >= 1:
            placing.set()

    error, latency = run_and_cancel(
        lambda token: run_displacement_stage(world, dense, cancel=token, progress=progress),
        0.2,
        placing,
    )
    assert isinstance(error, CancelledError), error
    assert latency < CANCEL_BOUND, latency


def long_plan(world: World, laps: int) -> Plan:
    """A valid plan zig-zagging ``laps`` times across the world (a long verification)."""
    xmin, ymin, xmax, ymax = world.bounds
    points = [world.robot.start]
    for k in range(laps):
        y = ymin + 1.0 + (ymax - ymin - 2.0) * (k % 2)
        points += [(xmin + 1.0, y, 0.0), (xmax - 1.0, y, 0.0)]
    points.append(world.robot.goal)
    return straight_probe(world, points)


def test_cancel_during_verification():
    """verify_plan takes a cancel token and raises CancelledError within the bound when it
    is cancelled in the middle of a long sweep (main: no cancel at all)."""
    world = World(
        name="open",
        bounds=(0.0, 0.0, 40.0, 20.0),
        robot=Robot(shape=star(64, 0.4, 0.2), start=(1.0, 1.0, 0.0), goal=(39.0, 19.0, 0.0)),
    )
    plan = long_plan(world, 6)
    error, latency = run_and_cancel(lambda token: verify_plan(world, plan, cancel=token), 0.3)
    assert isinstance(error, CancelledError), error
    assert latency < CANCEL_BOUND, latency


def test_cancel_during_a_grid_reference_with_many_fixed_obstacles():
    """A grid reference over 500 obstacles (many fixed) stops within the bound of a cancel,
    also while rasterising fixed obstacles (main: not looked at there)."""
    world = crowd_world(500)
    fixed = World(
        name=world.name,
        bounds=world.bounds,
        robot=Robot(shape=Box(size=(0.3, 0.2)), start=world.robot.start, goal=world.robot.goal),
        obstacles=tuple(
            Obstacle(id=o.id, shape=o.shape, pose=o.pose, movable=False) for o in world.obstacles
        ),
    )

    def work(token: CancelToken) -> None:
        solve_mcr(fixed, 0.1, headings=16, cancel=lambda: token.cancelled)

    error, latency = run_and_cancel(work, 0.5)
    assert isinstance(error, CancelledError), error
    assert latency < CANCEL_BOUND, latency


def test_grid_rasters_past_their_time_limit_refuse_clearly():
    """Building a reference over 500 obstacles' MCD candidates stops at the build time
    limit with a CdvizError saying what to change, not after minutes of work."""
    from cdviz.grid import solve_mcd

    t0 = time.perf_counter()
    with pytest.raises(CdvizError, match="did not finish within its time limit; use a coarser"):
        solve_mcd(crowd_world(500), 0.1, build_time_limit=0.5)
    assert time.perf_counter() - t0 < 60.0


def test_grid_parts_of_a_large_robot_are_few_and_contain_it():
    """The c-space parts of a 256-vertex star robot are stage 2's covering parts (at most
    MAX_PARTS, their union contains the robot), so the grid stays conservative without
    254 triangles times every obstacle part per item and heading."""
    import shapely

    from cdviz.displace.parts import MAX_PARTS
    from cdviz.grid.cspace import grid_parts

    robot = star(256, 0.3, 0.15)
    parts = grid_parts(robot, merge=True)
    assert len(parts) <= MAX_PARTS
    union = shapely.union_all([shapely.Polygon(p) for p in parts])
    assert union.buffer(1e-9).contains(robot.body_polygon())
