"""Robot models: the paper's equations, exact derivatives, exact steps, dense poses, sagitta bounds."""

from __future__ import annotations

import math

import casadi as cs
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from cdviz import dynamics as D

MODELS = ("omni", "dct", "unicycle")
CONTINUOUS = ("omni", "unicycle")


def _random_controls(model: D.RobotModel, rng: np.random.Generator, n: int) -> np.ndarray:
    """Controls (n, nu) drawn uniformly inside the model's limits."""
    u_max = np.asarray(model.u_max)
    return rng.uniform(-u_max, u_max, size=(n, model.nu))


def _fine_solution(name: str, x0: np.ndarray, u: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Poses (len(times), 3) of the continuous model under constant u, integrated to 1e-12."""
    f = D.continuous_dynamics(name)
    sol = solve_ivp(
        lambda _t, x: np.asarray(f(x, u)).ravel(),
        (0.0, float(times[-1])),
        x0,
        t_eval=times,
        rtol=1e-12,
        atol=1e-12,
        method="DOP853",
    )
    assert sol.success
    return np.asarray(sol.y.T)


# --------------------------------------------------------------------------- the paper


def test_default_limits_are_the_papers() -> None:
    """omni |u|, |v| <= 2.5 m/s, |w| <= 2.5 rad/s; dct [-1.5 m, -1.5 m, -pi] .. [1.5 m, 1.5 m, pi]."""
    assert D.robot_model("omni").u_max == (2.5, 2.5, 2.5)
    assert D.robot_model("dct").u_max == (1.5, 1.5, math.pi)
    unicycle = D.robot_model("unicycle")
    assert unicycle.nu == 2 and all(limit > 0 for limit in unicycle.u_max)
    for name in MODELS:
        assert tuple(D.DEFAULT_LIMITS[name]) == D.LIMIT_NAMES[name]
        assert len(D.CONTROL_NAMES[name]) == len(D.LIMIT_NAMES[name])


def _paper_dct(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The paper's C-model, written out: D cos(th + T/2) + C cos(th + (T + pi)/2), ..."""
    down, cross, turn = u
    theta = x[2]
    return x + np.array(
        [
            down * math.cos(theta + turn / 2) + cross * math.cos(theta + (turn + math.pi) / 2),
            down * math.sin(theta + turn / 2) + cross * math.sin(theta + (turn + math.pi) / 2),
            turn,
        ]
    )


@settings(max_examples=50, deadline=None)
@given(
    x=st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-10, 10)),
    u=st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi)),
)
def test_dct_step_is_the_papers_formula(x: tuple, u: tuple) -> None:
    """dct_step(x, u) equals the paper's discrete down-range / cross-range / turn update."""
    step = D.robot_model("dct").step
    got = np.asarray(step(np.array(x), np.array(u))).ravel()
    assert np.allclose(got, _paper_dct(np.array(x), np.array(u)), atol=1e-12)


def test_dct_components_mean_what_their_names_say() -> None:
    """Down-range moves along the heading, cross-range to its left, turn changes the heading."""
    step = D.robot_model("dct").step
    x0 = np.array([1.0, 2.0, math.pi / 2])  # facing +y
    assert np.allclose(np.asarray(step(x0, [1.0, 0, 0])).ravel(), [1.0, 3.0, math.pi / 2])
    assert np.allclose(np.asarray(step(x0, [0, 1.0, 0])).ravel(), [0.0, 2.0, math.pi / 2])
    assert np.allclose(np.asarray(step(x0, [0, 0, 0.5])).ravel(), [1.0, 2.0, math.pi / 2 + 0.5])


def test_omni_rhs_is_the_papers_model() -> None:
    """omni: x' = u cos th - v sin th, y' = u sin th + v cos th, th' = w (the paper's L-model)."""
    f = D.continuous_dynamics("omni")
    rng = np.random.default_rng(0)
    for _ in range(20):
        x, u = rng.uniform(-3, 3, 3), rng.uniform(-2.5, 2.5, 3)
        th = x[2]
        expected = [
            u[0] * math.cos(th) - u[1] * math.sin(th),
            u[0] * math.sin(th) + u[1] * math.cos(th),
            u[2],
        ]
        assert np.allclose(np.asarray(f(x, u)).ravel(), expected, atol=1e-12)
    with pytest.raises(ValueError, match="no continuous form"):
        D.continuous_dynamics("dct")


def test_steps_are_named_casadi_functions() -> None:
    """Each model's step is a cs.Function x_next = <model>_step(x, u) with named ports."""
    for name in MODELS:
        model = D.robot_model(name)
        assert model.step.name() == f"{name}_step"
        assert model.step.name_in() == ["x", "u"]
        assert model.step.name_out() == ["x_next"]
        assert model.step.size1_in(0) == 3 and model.step.size1_in(1) == model.nu


# --------------------------------------------------------------------------- derivatives


@pytest.mark.parametrize("name", MODELS)
def test_step_jacobian_matches_finite_differences(name: str) -> None:
    """CasADi's d x_next / d(x, u) agrees with central finite differences at random points."""
    model = D.robot_model(name, dt=0.1)
    x = cs.SX.sym("x", 3)
    u = cs.SX.sym("u", model.nu)
    z = cs.vertcat(x, u)
    jacobian = cs.Function("J", [x, u], [cs.jacobian(model.step(x, u), z)])
    rng = np.random.default_rng(7)
    h = 1e-6
    for _ in range(10):
        x0 = rng.uniform([-5, -5, -math.pi], [5, 5, math.pi])
        u0 = _random_controls(model, rng, 1)[0]
        z0 = np.concatenate([x0, u0])
        numeric = np.zeros((3, len(z0)))
        for k in range(len(z0)):
            dz = np.zeros_like(z0)
            dz[k] = h
            plus = np.asarray(model.step((z0 + dz)[:3], (z0 + dz)[3:])).ravel()
            minus = np.asarray(model.step((z0 - dz)[:3], (z0 - dz)[3:])).ravel()
            numeric[:, k] = (plus - minus) / (2 * h)
        exact = np.asarray(jacobian(x0, u0))
        assert np.allclose(exact, numeric, atol=1e-7, rtol=1e-6)


# --------------------------------------------------------------------------- integration


@pytest.mark.parametrize("name", CONTINUOUS)
def test_step_is_close_to_a_fine_integration(name: str) -> None:
    """One step of dt = 0.1 s lands within 1e-6 m / rad of the exact flow at full limits."""
    model = D.robot_model(name, dt=0.1)
    rng = np.random.default_rng(3)
    for _ in range(10):
        x0 = rng.uniform([-5, -5, -math.pi], [5, 5, math.pi])
        u = _random_controls(model, rng, 1)[0]
        u[-1] = math.copysign(model.u_max[-1], u[-1])  # turn at the limit: the hard case
        exact = _fine_solution(name, x0, u, np.array([0.0, model.dt]))[-1]
        step = np.asarray(model.step(x0, u)).ravel()
        assert np.max(np.abs(step - exact)) <= 1e-6


def test_unicycle_step_matches_the_closed_form_arc() -> None:
    """Constant (v, w) drives an arc of radius v / w; the step lands on it to 1e-7."""
    model = D.robot_model("unicycle", dt=0.1)
    x0 = np.array([0.3, -0.2, 0.4])
    v, w = 0.5, 3.0
    th1 = x0[2] + w * model.dt
    arc = [
        x0[0] + v / w * (math.sin(th1) - math.sin(x0[2])),
        x0[1] - v / w * (math.cos(th1) - math.cos(x0[2])),
        th1,
    ]
    assert np.allclose(np.asarray(model.step(x0, [v, w])).ravel(), arc, atol=1e-7)


@pytest.mark.parametrize("name", MODELS)
def test_simulate_repeats_the_step(name: str) -> None:
    """simulate(x0, U) is x0 followed by step applied T times; zero controls give x0 alone."""
    model = D.robot_model(name)
    rng = np.random.default_rng(11)
    controls = _random_controls(model, rng, 6)
    x0 = np.array([1.0, -2.0, 0.3])
    states = model.simulate(x0, controls)
    assert states.shape == (7, 3)
    assert np.array_equal(states[0], x0)
    x = x0
    for k, u in enumerate(controls):
        x = np.asarray(model.step(x, u)).ravel()
        assert np.allclose(states[k + 1], x, atol=1e-12)
    assert model.simulate(x0, np.zeros((0, model.nu))).shape == (1, 3)


@settings(max_examples=30, deadline=None)
@given(name=st.sampled_from(MODELS), seed=st.integers(0, 2**32 - 1), dt=st.floats(0.01, 0.5))
def test_max_step_distance_bounds_every_step(name: str, seed: int, dt: float) -> None:
    """No control inside the limits moves the origin farther in one step than max_step_distance."""
    model = D.robot_model(name, dt=dt)
    rng = np.random.default_rng(seed)
    controls = _random_controls(model, rng, 20)
    corners = np.asarray(model.u_max) * rng.choice([-1.0, 1.0], size=(20, model.nu))
    for u in np.vstack([controls, corners]):
        x0 = rng.uniform([-5, -5, -math.pi], [5, 5, math.pi])
        moved = np.linalg.norm(np.asarray(model.step(x0, u)).ravel()[:2] - x0[:2])
        assert moved <= model.max_step_distance * (1 + 1e-9)


# --------------------------------------------------------------------------- densify


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("substeps", [1, 2, 5])
def test_densify_keeps_the_states(name: str, substeps: int) -> None:
    """densify returns (T * substeps + 1, 3) poses whose every substeps-th pose is a given state."""
    model = D.robot_model(name)
    rng = np.random.default_rng(5)
    controls = _random_controls(model, rng, 4)
    states = model.simulate(np.array([0.0, 0.0, 0.2]), controls)
    dense = model.densify(states, controls, substeps)
    assert dense.shape == (4 * substeps + 1, 3)
    assert np.array_equal(dense[::substeps], states)


@pytest.mark.parametrize("name", CONTINUOUS)
def test_densify_poses_lie_on_the_fine_trajectory(name: str) -> None:
    """Between states, omni / unicycle dense poses are the true motion under the held control (1e-6)."""
    model = D.robot_model(name, dt=0.1)
    rng = np.random.default_rng(9)
    substeps = 4
    controls = _random_controls(model, rng, 5)
    states = model.simulate(np.array([2.0, 1.0, -0.5]), controls)
    dense = model.densify(states, controls, substeps)
    times = np.arange(substeps + 1) * model.dt / substeps
    for k, u in enumerate(controls):
        fine = _fine_solution(name, states[k], u, times)
        chunk = dense[k * substeps : (k + 1) * substeps + 1]
        assert np.max(np.abs(chunk - fine)) <= 1e-6


def test_dct_densify_interpolates_linearly() -> None:
    """dct has no motion between steps: its dense poses split each step's (dx, dy, dtheta) evenly."""
    model = D.robot_model("dct")
    controls = np.array([[1.0, 0.5, 2.0], [-1.5, 0.0, -3.0]])
    states = model.simulate(np.zeros(3), controls)
    dense = model.densify(states, controls, 4)
    for k in range(2):
        for j in range(5):
            expected = states[k] + j / 4 * (states[k + 1] - states[k])
            assert np.allclose(dense[4 * k + j], expected, atol=1e-12)


# --------------------------------------------------------------------------- building


def test_limit_overrides_apply_and_bad_arguments_raise() -> None:
    """Overrides replace defaults in u_max order; unknown models, limits, dt <= 0 and limits <= 0 raise."""
    model = D.robot_model("omni", dt=0.2, limits={"w": 1.0})
    assert model.u_max == (2.5, 2.5, 1.0) and model.dt == 0.2
    with pytest.raises(ValueError, match="unknown robot model"):
        D.robot_model("car")
    with pytest.raises(ValueError, match="no limit 'turn'"):
        D.robot_model("omni", limits={"turn": 1.0})
    with pytest.raises(ValueError, match="dt must be"):
        D.robot_model("omni", dt=0.0)
    with pytest.raises(ValueError, match="must be finite and > 0"):
        D.robot_model("unicycle", limits={"v": -1.0})
    with pytest.raises(ValueError, match="must be finite and > 0"):
        D.robot_model("unicycle", limits={"v": math.nan})


@settings(max_examples=40, deadline=None)
@given(
    name=st.sampled_from(CONTINUOUS),
    speed=st.floats(0.01, 100.0),
    turn=st.floats(1e-9, 20.0),
    dt=st.floats(0.01, 1.0),
    seed=st.integers(0, 2**16),
)
def test_step_is_the_exact_flow_at_any_limit_and_dt(name, speed, turn, dt, seed) -> None:
    """At any speed, turn rate and dt the schema allows, one step equals a 1e-12 DOP853
    integration of the continuous model to 1e-8 (no integration error to hide a collision)."""
    model = D.robot_model(
        name,
        dt=dt,
        limits={"u": speed, "v": speed, "w": turn} if name == "omni" else {"v": speed, "w": turn},
    )
    rng = np.random.default_rng(seed)
    x0 = rng.uniform([-5, -5, -math.pi], [5, 5, math.pi])
    u = _random_controls(model, rng, 1)[0]
    exact = _fine_solution(name, x0, u, np.array([0.0, dt]))[-1]
    step = np.asarray(model.step(x0, u)).ravel()
    scale = max(1.0, speed * dt)
    assert np.max(np.abs(step - exact)) <= 1e-8 * scale


@pytest.mark.parametrize("name", CONTINUOUS)
def test_step_is_smooth_through_zero_turn(name: str) -> None:
    """Near w = 0 the series branch takes over: the step and its Jacobian are continuous."""
    model = D.robot_model(name, dt=0.5)
    x0 = np.array([0.1, 0.2, 0.3])
    u = np.array([1.0, 0.5, 0.0]) if name == "omni" else np.array([1.0, 0.0])
    x, uu = cs.SX.sym("x", 3), cs.SX.sym("u", len(u))
    jac = cs.Function("J", [x, uu], [cs.jacobian(model.step(x, uu), cs.vertcat(x, uu))])
    values = []
    for w in (
        -2e-3,
        -1e-3 * (1 + 1e-9),
        -1e-3 * (1 - 1e-9),
        0.0,
        1e-3 * (1 - 1e-9),
        1e-3 * (1 + 1e-9),
    ):
        u[-1] = w
        out = np.asarray(model.step(x0, u)).ravel()
        values.append(out)
        assert np.all(np.isfinite(out))
        assert np.all(np.isfinite(np.asarray(jac(x0, u))))
    assert np.max(np.abs(values[1] - values[2])) < 1e-9
    assert np.max(np.abs(values[4] - values[5])) < 1e-9


@settings(max_examples=40, deadline=None)
@given(
    name=st.sampled_from(CONTINUOUS),
    speed=st.floats(0.01, 100.0),
    turn=st.floats(0.0, 20.0),
    dt=st.floats(0.01, 1.0),
    seed=st.integers(0, 2**16),
)
def test_chord_deviation_bounds_the_real_path(name, speed, turn, dt, seed) -> None:
    """Between two dense samples (substeps_for), the real path strays from the chord by at
    most chord_deviation, and that bound is at most the margin unless MAX_SUBSTEPS capped it."""
    from cdviz.tolerances import MAX_SUBSTEPS, SWEEP_MARGIN

    limits = (
        {"u": speed, "v": speed, "w": turn + 1e-9}
        if name == "omni"
        else {"v": speed, "w": turn + 1e-9}
    )
    model = D.robot_model(name, dt=dt, limits=limits)
    rng = np.random.default_rng(seed)
    controls = _random_controls(model, rng, 3)
    n = model.substeps_for(controls)
    bound = model.chord_deviation(controls, n)
    if n < MAX_SUBSTEPS:
        assert np.max(bound) <= SWEEP_MARGIN * (1 + 1e-9)
    states = model.simulate(np.zeros(3), controls)
    fine = D.exact_flow(name, states[:-1], controls, np.linspace(0.0, dt / n, 33))  # (T, 33, 3)
    for k in range(len(controls)):
        a, b = fine[k, 0, :2], fine[k, -1, :2]
        chord = b - a
        length = float(np.hypot(*chord))
        points = fine[k, :, :2] - a
        if length < 1e-12:
            off = np.hypot(points[:, 0], points[:, 1])
        else:
            off = np.abs(points[:, 0] * chord[1] - points[:, 1] * chord[0]) / length
        assert np.max(off) <= bound[k * n] * (1 + 1e-6) + 1e-12
