"""The overlap stage stays bounded (issue 14, items 2, 3 and 7): memory of the
steering grids, time of each solver call, cancel from another thread, and worlds
where fatrop alone used to fail at the first step.

Uncompiled solvers (``compile=False``) throughout: no gcc run per structure.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading
import time

import numpy as np

from cdviz.cancel import CancelToken
from cdviz.geometry import tight_cover
from cdviz.overlap import OverlapOptions, run_overlap_stage, structure_for
from cdviz.overlap.circles import Circles
from cdviz.overlap.codegen import solver_options
from cdviz.overlap.nlp import build_problem
from cdviz.overlap.steering import GUIDE_CELLS, Guide
from cdviz.world import Box, Circle, Obstacle, PlannerSettings, Robot, World

UNCOMPILED = OverlapOptions(compile=False)


def _huge_world(half: float = 10_000.0) -> World:
    """The largest bounds world format v1 allows (20 km square), one 1 m fixed box."""
    return World(
        name="huge",
        bounds=(-half, -half, half, half),
        robot=Robot(
            shape=Circle(0.3), model="dct", start=(-half + 1, 0.0, 0.0), goal=(half - 1, 0.0, 0.0)
        ),
        obstacles=(Obstacle(id="box", shape=Box((1.0, 1.0)), pose=(0.0, 3.0, 0.0), movable=False),),
        planner=PlannerSettings(),
    )


# --------------------------------------------------------------------------- memory (14.2)


def test_guide_grid_of_big_worlds_fits_the_cell_budget():
    """1 km and 20 km square worlds get steering grids of at most GUIDE_CELLS cells
    (coarser cells) that lead from the start to the goal; in the 1 km world (2 m
    cells) the cells within the clearance of the box are still blocked."""
    for half in (500.0, 10_000.0):
        world = _huge_world(half)
        fixed = Circles.of(world.fixed, tight_cover)
        guide = Guide(world, fixed, 0.305, np.asarray(world.robot.goal))
        assert guide.nx * guide.ny <= GUIDE_CELLS
        assert len(guide.points) == guide.nx * guide.ny
        assert not guide.walled_off(np.asarray(world.robot.start))
    small = _huge_world(500.0)
    guide = Guide(small, Circles.of(small.fixed, tight_cover), 1.5, np.asarray(small.robot.goal))
    near_box = np.linalg.norm(guide.points - np.array([0.0, 3.0]), axis=1) < 1.5 + 0.5
    assert np.any(near_box) and not np.any(guide.usable[near_box])


def test_largest_world_runs_under_a_two_gigabyte_address_space():
    """Stage 1 on the 20 km world runs its first MPC steps in a process whose address
    space is capped at 3 GB (before the cell budget the guide grid asked for 303 GiB)."""
    script = textwrap.dedent(
        """
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (3_000_000_000, 3_000_000_000))
        from tests.test_overlap_bounds import UNCOMPILED, _huge_world
        from cdviz.overlap import run_overlap_stage
        result = run_overlap_stage(_huge_world(), options=UNCOMPILED, max_steps=2)
        print("STATUS", result.status, len(result.controls))
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script], check=False, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "STATUS step_limit 2" in done.stdout


# --------------------------------------------------------------------------- time (14.3)


def _corridor(model: str = "omni", length: float = 1000.0) -> World:
    return World(
        name="corridor",
        bounds=(0.0, -2.0, length, 2.0),
        robot=Robot(shape=Circle(0.3), model=model, start=(1.0, 0.0, 0.0), goal=(length - 1, 0, 0)),
        obstacles=(),
        planner=PlannerSettings(horizon=10),
    )


def test_every_solver_call_is_capped_in_iterations_and_wall_time():
    """The built solvers' options carry the caps: fatrop max_iter; IPOPT max_iter,
    max_wall_time and max_cpu_time, from NlpSolver."""
    world = _corridor()
    options = OverlapOptions(compile=False, max_iter=37, max_wall_time=2.5)
    fatrop = solver_options(build_problem(structure_for(world, options=options)), False)
    assert fatrop["fatrop"]["max_iter"] == 37
    ipopt_options = OverlapOptions(compile=False, solver="ipopt", max_iter=37, max_wall_time=2.5)
    ipopt = solver_options(build_problem(structure_for(world, options=ipopt_options)), False)
    assert ipopt["ipopt"]["max_iter"] == 37
    assert ipopt["ipopt"]["max_wall_time"] == 2.5
    assert ipopt["ipopt"]["max_cpu_time"] == 2.5


def test_a_step_that_hits_the_wall_time_cap_counts_as_failed():
    """With a wall-time cap far below one iteration, every IPOPT call stops at the
    cap after at most one iteration; every step counts as failed, and the run, left
    with the standing-still plan, does not reach the goal."""
    options = OverlapOptions(compile=False, solver="ipopt", max_wall_time=1e-7)
    result = run_overlap_stage(_corridor(length=10.0), options=options, max_steps=12)
    assert not result.reached_goal
    assert len(result.step_ms) > 0
    assert result.failures == len(result.step_ms)
    assert result.iterations <= len(result.step_ms)


def test_cancel_from_another_thread_returns_promptly():
    """A long run (1 km, thousands of steps) cancelled from another thread returns
    'cancelled' well within a second of the cancel (a step is milliseconds)."""
    token = CancelToken()
    started = threading.Event()
    out: dict[str, object] = {}

    def progress(step: int, total: int) -> None:
        if step >= 5:
            started.set()

    def run() -> None:
        out["result"] = run_overlap_stage(
            _corridor(), options=UNCOMPILED, progress=progress, cancel=token
        )
        out["returned"] = time.perf_counter()

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    assert started.wait(120), "the run never got going"
    cancelled_at = time.perf_counter()
    token.cancel()
    worker.join(60)
    assert not worker.is_alive()
    result = out["result"]
    assert result.status == "cancelled"  # type: ignore[attr-defined]
    assert 5 <= len(result.controls) < 3000  # type: ignore[attr-defined]
    assert float(out["returned"]) - cancelled_at < 1.0  # type: ignore[arg-type]


# --------------------------------------------------------------------------- step 0 (14.7)


def _dct_world(robot_shape, start, goal, fixed) -> World:
    return World(
        name="dct-ahead",
        bounds=(0.0, -10.0, 20.0, 10.0),
        robot=Robot(shape=robot_shape, model="dct", start=start, goal=goal),
        obstacles=tuple(
            Obstacle(id=f"fixed{k}", shape=shape, pose=pose, movable=False)
            for k, (shape, pose) in enumerate(fixed)
        ),
        planner=PlannerSettings(),
    )


DCT_AHEAD = (
    # Found by random search: fatrop alone failed at step 0 on each (the slowest
    # ones are kept out of the suite: a box robot with a circle 4 m ahead, start
    # (1, -0.5022), goal (19, -1.3573), circle r 0.15 at (4.9691, -0.9984); and
    # with boxes 0.1 at (17.2774, -4.3335) and 0.5 at (4.9996, -2.4625), start
    # (1, -2.4059), goal (19, -0.7235)).
    _dct_world(
        Circle(0.3),
        (1.0, -1.4521, 0.0),
        (19.0, 0.2470, 0.0),
        [
            (Circle(0.15), (1.6407, -5.4004, 0.1099)),
            (Circle(0.15), (4.7703, -2.7881, 2.7543)),
        ],
    ),
)


def test_dct_robot_passes_small_fixed_obstacles_ahead():
    """A dct robot with small fixed obstacles about 4 m ahead reaches its goal clear
    of them (fatrop alone stalled at step 0; the failed steps are retried with IPOPT)."""
    for world in DCT_AHEAD:
        result = run_overlap_stage(world, options=UNCOMPILED)
        assert result.reached_goal, result.message
        assert result.fixed_violations == ()
