"""Truthfulness: a plan marked verified is clear along the robot's real motion.

The real motion is re-simulated here independently of cdviz's models and of
:func:`cdviz.verify.verify_plan`: scipy's DOP853 integrates the continuous
equations of each control (``dct`` moves along its chord), and the footprint is
checked with shapely at many samples per step (issue 14, item 1).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from cdviz.displace import DisplacementResult
from cdviz.dynamics import exact_flow, robot_model
from cdviz.geometry import footprint, swept_path
from cdviz.plan import solve
from cdviz.result import Plan
from cdviz.tolerances import AREA_TOLERANCE
from cdviz.verify import verify_plan
from cdviz.world import Box, Circle, Obstacle, PlannerSettings, Polygon, Robot, World

SHAPES = {
    "disk": Circle(0.3),
    "box": Box((0.6, 0.4)),
    "L": Polygon(((-0.3, -0.3), (0.3, -0.3), (0.3, -0.1), (-0.1, -0.1), (-0.1, 0.3), (-0.3, 0.3))),
}


def real_poses(model: str, dt: float, states: np.ndarray, controls: np.ndarray, per_step: int):
    """Poses along the real motion, ``per_step`` per step, integrated by scipy (M, 3)."""
    out = []
    for k, u in enumerate(controls):
        if model == "dct":
            f = np.linspace(0.0, 1.0, per_step)[:, None]
            out.append(states[k] + f * (states[k + 1] - states[k]))
            continue

        def rhs(_t, s, u=u):
            c, n = math.cos(s[2]), math.sin(s[2])
            if model == "omni":
                return [u[0] * c - u[1] * n, u[0] * n + u[1] * c, u[2]]
            return [u[0] * c, u[0] * n, u[1]]

        sol = solve_ivp(
            rhs,
            (0.0, dt),
            states[k],
            t_eval=np.linspace(0.0, dt, per_step),
            rtol=1e-11,
            atol=1e-11,
            method="DOP853",
        )
        out.append(sol.y.T)
    return np.vstack(out) if out else states


def real_overlap(world: World, plan: Plan, per_step: int = 96) -> float:
    """Largest overlap area of the robot on its real path with any obstacle where the plan
    leaves it [m^2]; also fails when the states do not follow the real dynamics."""
    states, controls = plan.states_array, plan.controls_array
    poses = real_poses(plan.model, plan.dt, states, controls, per_step)
    if len(controls):
        ends = poses[per_step - 1 :: per_step, :2]
        assert np.max(np.abs(ends - states[1:, :2])) < 1e-7, "states miss the real dynamics"
    final = plan.displaced_world(world)
    polys = [footprint(o.shape, o.pose) for o in final.obstacles]
    tree = shapely.STRtree(polys)
    worst = 0.0
    for pose in poses:
        robot = footprint(world.robot.shape, pose)
        for j in tree.query(robot, predicate="intersects"):
            worst = max(worst, robot.intersection(polys[int(j)]).area)
    return worst


# --------------------------------------------------------------------------- geometry


@settings(max_examples=60, deadline=None)
@given(
    shape=st.sampled_from(sorted(SHAPES)),
    model=st.sampled_from(("omni", "unicycle")),
    speed=st.floats(0.05, 100.0),
    turn=st.floats(0.0, 20.0),
    dt=st.floats(0.01, 1.0),
    seed=st.integers(0, 2**16),
)
def test_grown_sweep_contains_the_real_motion(shape, model, speed, turn, dt, seed):
    """At any limits and dt, the swept path at the chosen samples, grown by the chord
    deviation, contains the footprint at every point of the real (arc) motion."""
    names = ("u", "v", "w") if model == "omni" else ("v", "w")
    limits = dict(zip(names, (speed, speed, turn + 1e-3)[-len(names) :], strict=True))
    robot = robot_model(model, dt, limits)
    rng = np.random.default_rng(seed)
    u_max = np.asarray(robot.u_max)
    controls = rng.uniform(-u_max, u_max, size=(2, robot.nu))
    states = robot.simulate(np.zeros(3), controls)
    n = robot.substeps_for(controls)
    dense = robot.densify(states, controls, n)
    sweeps = swept_path(SHAPES[shape], dense, slack=robot.chord_deviation(controls, n))
    taus = np.linspace(0.0, dt / n, 9)
    for i in range(len(dense) - 1):
        u = controls[i // n][None, :]
        for pose in exact_flow(model, dense[i][None, :], u, taus)[0]:
            outside = footprint(SHAPES[shape], pose).difference(sweeps[i]).area
            assert outside <= 1e-9, (i, outside)


# --------------------------------------------------------------------------- the check


def test_check_sees_an_obstacle_the_chords_miss():
    """A fast turn with a large dt: a thin fixed box just outside the chords between the
    old 4 samples per step, but on the real arc, is reported (verified before this fix)."""
    dt, v, w = 1.0, 5.0, 2.5
    radius = v / w  # the arc's radius; its centre is at (0, radius)
    mid = w * dt / 8  # the middle of the first of four sub-arcs
    at = np.array([0.0, radius]) + 2.30 * np.array([math.sin(mid), -math.cos(mid)])
    model = robot_model("omni", dt, {"u": v, "v": v, "w": w})
    controls = np.array([[v, 0.0, w]])
    states = model.simulate(np.zeros(3), controls)
    world = World(
        name="arc",
        bounds=(-5.0, -5.0, 5.0, 5.0),
        robot=Robot(
            shape=Circle(0.3),
            start=(0.0, 0.0, 0.0),
            goal=tuple(float(s) for s in states[-1]),
            limits={"u": v, "v": v, "w": w},
        ),
        obstacles=(
            Obstacle("sliver", Box((0.08, 0.08)), (float(at[0]), float(at[1]), mid), movable=False),
        ),
        planner=PlannerSettings(dt=dt),
    )
    plan = Plan(
        world="arc",
        objective="mcd",
        settings={},
        dt=dt,
        states=tuple(tuple(float(c) for c in s) for s in states),
        controls=tuple(tuple(float(c) for c in u) for u in controls),
        displacement=DisplacementResult((), (), 0.0, ()),
        limits={"u": v, "v": v, "w": w},
        substeps=model.substeps_for(controls),
    )
    assert real_overlap(world, plan) > 1e-3  # the real motion does hit it
    problems = verify_plan(world, plan)
    assert any("sliver" in p for p in problems), problems
    # With the old fixed 4 samples and no growth the chords pass it by:
    old = dataclasses.replace(plan, substeps=4)
    chords = swept_path(world.robot.shape, old.dense_poses())
    box = footprint(world.obstacles[0].shape, world.obstacles[0].pose)
    assert max(s.intersection(box).area for s in chords) <= AREA_TOLERANCE


# --------------------------------------------------------------------------- whole solves


def random_world(seed: int) -> World:
    """A small corridor with a few movable and fixed obstacles, a random robot shape and
    model, fast limits and a long dt (the regime where chords and arcs differ)."""
    rng = np.random.default_rng(seed)
    model = ("omni", "unicycle", "dct")[seed % 3]
    shape = SHAPES[sorted(SHAPES)[seed % len(SHAPES)]]
    dt = float(rng.choice([0.2, 0.5]))
    fast = float(rng.uniform(3.0, 8.0))
    limits = {
        "omni": {"u": fast, "v": fast, "w": 3.0},
        "unicycle": {"v": fast, "w": 3.0},
        "dct": {"down": 1.5, "cross": 1.5, "turn": 1.0},
    }[model]
    obstacles = []
    for k in range(4):
        x = 3.0 + 1.5 * k + float(rng.uniform(-0.3, 0.3))
        y = float(rng.uniform(-1.0, 1.0))
        obstacles.append(Obstacle(f"m{k}", Circle(float(rng.uniform(0.3, 0.5))), (x, y, 0.0)))
    obstacles.append(Obstacle("wall", Box((6.0, 0.3)), (6.0, 2.2, 0.0), movable=False))
    return World(
        name=f"truth-{seed}",
        bounds=(0.0, -3.0, 12.0, 3.0),
        robot=Robot(
            shape=shape, model=model, start=(1.0, 0.0, 0.0), goal=(11.0, 0.5, 0.0), limits=limits
        ),
        obstacles=tuple(obstacles),
        planner=PlannerSettings(objective="mcd", horizon=11, dt=dt),
    )


@pytest.mark.parametrize("seed", range(6))
def test_verified_plans_are_clear_on_the_real_motion(seed):
    """Random models, shapes, fast limits and long steps: every plan marked verified is
    clear of every obstacle (at its final pose) along the independently re-simulated motion."""
    world = random_world(seed)
    plan = solve(world)
    assert plan.verified, plan.problems  # these worlds have room: a plan must be found
    assert real_overlap(world, plan) <= AREA_TOLERANCE
