"""Oracle tests of the motion models: Jacobians, closed forms, windows, broadcasting, arguments."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from behavior_id.core.models.constant_velocity import ConstantVelocity
from behavior_id.core.models.lane_change import SinusoidalLaneChange
from behavior_id.core.truth.synthetic_truth import simulate

SEEDS = range(6)
LANE_WIDTHS = (2.5, 3.5, 3.7, 4.2)
LENGTHS = (40.0, 100.0, 150.0, 320.0)
STARTS = (-25.0, 0.0, 37.5, 1000.0)
DTS = (0.04, 0.1, 0.25)


def cv_matrix(dt: float) -> np.ndarray:
    return np.array([[1.0, dt, 0.0, 0.0],
                     [0.0, 1.0, 0.0, 0.0],
                     [0.0, 0.0, 1.0, dt],
                     [0.0, 0.0, 0.0, 1.0]])


def random_setup(seed: int, direction: str):
    """A lane-change model with random geometry and dt, from a seeded generator."""
    rng = np.random.default_rng(seed)
    model = SinusoidalLaneChange(direction, float(rng.choice(LANE_WIDTHS)),
                                 float(rng.choice(LENGTHS)), float(rng.choice(STARTS)))
    return rng, model, float(rng.choice(DTS))


def states_in_window(rng, model: SinusoidalLaneChange, dt: float, k: int,
                     lo: float = 0.05, hi: float = 0.95) -> np.ndarray:
    """States whose x_{k+1} - start lies in [lo L, hi L], well away from the window edges."""
    vx = rng.uniform(5.0, 35.0, k)
    u = rng.uniform(lo, hi, k) * model.length  # x_{k+1} - start
    x = model.start + u - vx * dt
    y = rng.uniform(-5.0, 5.0, k)
    vy = rng.uniform(-2.0, 2.0, k)
    return np.stack([x, vx, y, vy], axis=-1)


def central_difference(model, states: np.ndarray, dt: float) -> np.ndarray:
    """Central finite-difference Jacobian (k, 4, 4) of model.transition, batched over k."""
    k = states.shape[0]
    jac = np.empty((k, 4, 4))
    for j in range(4):
        h = 1e-6 * np.maximum(1.0, np.abs(states[:, j]))
        step = np.zeros_like(states)
        step[:, j] = h
        diff = model.transition(states + step, dt) - model.transition(states - step, dt)
        jac[:, :, j] = diff / (2.0 * h[:, None])
    return jac


def signed_amplitude(model: SinusoidalLaneChange) -> float:
    return model.lane_width if model.direction == "left" else -model.lane_width


# -- exact Jacobian against finite differences ----------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("direction", ["left", "right"])
def test_lane_change_jacobian_matches_central_difference(seed, direction):
    rng, model, dt = random_setup(seed, direction)
    states = states_in_window(rng, model, dt, 40)
    jac = model.jacobian(states, dt)
    assert jac.shape == (40, 4, 4)
    np.testing.assert_allclose(jac, central_difference(model, states, dt), rtol=1e-6, atol=1e-8)
    # the last row is not trivially zero inside the window
    assert np.all(np.abs(jac[:, 3, :2]).max(axis=-1) > 1e-6)


@pytest.mark.parametrize("seed", SEEDS)
def test_constant_velocity_jacobian_matches_central_difference(seed):
    rng = np.random.default_rng(seed)
    dt = float(rng.choice(DTS))
    states = np.stack([rng.uniform(-200, 2000, 30), rng.uniform(5, 35, 30),
                       rng.uniform(-5, 5, 30), rng.uniform(-2, 2, 30)], axis=-1)
    model = ConstantVelocity()
    np.testing.assert_allclose(model.jacobian(states, dt), central_difference(model, states, dt),
                               rtol=1e-6, atol=1e-8)


# -- outside the maneuver window -----------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("direction", ["left", "right"])
@pytest.mark.parametrize("side", ["before", "after"])
def test_lane_change_outside_window_is_straight(seed, direction, side):
    rng, model, dt = random_setup(seed, direction)
    k = 25
    vx = rng.uniform(5.0, 35.0, k)
    if side == "before":
        u = -rng.uniform(1e-3, 200.0, k)
    else:
        u = model.length + rng.uniform(1e-3, 200.0, k)
    x = model.start + u - vx * dt
    states = np.stack([x, vx, rng.uniform(-5, 5, k), rng.uniform(-2, 2, k)], axis=-1)
    nxt = model.transition(states, dt)
    np.testing.assert_array_equal(nxt[:, 3], 0.0)
    np.testing.assert_allclose(nxt[:, 0], x + vx * dt, rtol=1e-15, atol=1e-14)
    np.testing.assert_allclose(nxt[:, 2], states[:, 2] + states[:, 3] * dt, rtol=1e-15, atol=1e-14)
    jac = model.jacobian(states, dt)
    np.testing.assert_array_equal(jac[:, 3, :], 0.0)
    np.testing.assert_array_equal(jac[:, :3, :], np.broadcast_to(cv_matrix(dt)[:3], (k, 3, 4)))


# -- closed forms --------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_constant_velocity_closed_form(seed):
    rng = np.random.default_rng(seed)
    dt = float(rng.uniform(0.01, 0.5))
    states = np.stack([rng.uniform(-100, 100, 20), rng.uniform(5, 35, 20),
                       rng.uniform(-5, 5, 20), rng.uniform(-2, 2, 20)], axis=-1)
    F = cv_matrix(dt)
    model = ConstantVelocity()
    np.testing.assert_allclose(model.transition(states, dt), states @ F.T, rtol=1e-15, atol=1e-14)
    np.testing.assert_array_equal(model.jacobian(states, dt), np.broadcast_to(F, (20, 4, 4)))
    np.testing.assert_array_equal(model.jacobian(states[0], dt), F)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("direction", ["left", "right"])
def test_lane_change_closed_form(seed, direction):
    rng, model, dt = random_setup(seed, direction)
    states = states_in_window(rng, model, dt, 30, lo=0.0, hi=1.0)
    x, vx, y, vy = states.T
    w, L, s = model.lane_width, model.length, model.start
    sign = 1.0 if direction == "left" else -1.0
    expected_vy = sign * (w * math.pi * vx / (2 * L)) * np.sin(math.pi * (x + vx * dt - s) / L)
    nxt = model.transition(states, dt)
    np.testing.assert_allclose(nxt[:, 3], expected_vy, rtol=0, atol=1e-14)
    np.testing.assert_allclose(nxt[:, :3], np.stack([x + vx * dt, vx, y + vy * dt], axis=-1),
                               rtol=1e-15, atol=1e-14)
    # right moves towards -y, left towards +y (inside the open window the sine is positive)
    assert np.all(sign * nxt[:, 3] >= 0.0)


@pytest.mark.parametrize("direction", ["left", "right"])
@pytest.mark.parametrize(("width", "length", "dt"),
                         [(3.7, 150.0, 0.1), (3.5, 100.0, 0.05), (4.0, 200.0, 0.1),
                          (2.5, 60.0, 0.2)])
def test_simulated_lane_change_ends_one_lane_over(direction, width, length, dt):
    model = SinusoidalLaneChange(direction, width, length)
    steps = round(length / (10.0 * dt))
    traj = simulate(model.params, np.array([0.0, 10.0, 0.0, 0.0]), steps, dt)
    assert traj.shape == (steps + 1, 4)
    sign = 1.0 if direction == "left" else -1.0
    # With K = L / (vx T) steps, vy_k = A pi/(2 K T) sin(pi k / K) for k >= 1 and vy_0 = 0, so
    # y_K = T sum_{k<K} vy_k is the trapezoidal sum of the sinusoid, exactly
    # A h cot(h) = A (1 - h^2/3 - h^4/45 - ...) with h = pi/2K: the discretisation error lies
    # between |A| h^2/3 and |A| h^2/2 (about 1.4e-4 m for w = 3.7, K = 150).
    half = math.pi / (2 * steps)
    np.testing.assert_allclose(traj[-1, 2], sign * width * half / math.tan(half), rtol=1e-9)
    error = abs(traj[-1, 2] - sign * width)
    assert width * half**2 / 3.0 <= error <= width * half**2 / 2.0
    assert abs(traj[-1, 2]) < width  # the sum undershoots the lane width
    assert error < 3e-3  # below 3 mm for every K >= 30 used here
    dy = np.diff(traj[:, 2])
    assert np.all(sign * dy >= 0.0)  # monotone lateral motion
    assert np.all(sign * dy[1:-1] > 0.0)
    np.testing.assert_allclose(traj[-1, 0], length, rtol=1e-12)


# -- the paper's printed Jacobian ----------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("direction", ["left", "right"])
def test_printed_jacobian_entries_and_not_the_derivative(seed, direction):
    rng, exact, dt = random_setup(seed, direction)
    printed = SinusoidalLaneChange(direction, exact.lane_width, exact.length, exact.start,
                                   jacobian_form="printed")
    states = states_in_window(rng, exact, dt, 20, lo=0.1, hi=0.9)
    x, vx = states[:, 0], states[:, 1]
    A, L, s = signed_amplitude(exact), exact.length, exact.start
    phase = np.cos(math.pi * (x - s) / L)
    a = 0.5 * A * (math.pi / L) ** 2 * vx * phase
    b = A * math.pi / (2 * L) * phase
    jac = printed.jacobian(states, dt)
    np.testing.assert_allclose(jac[:, 3, 0], a, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(jac[:, 3, 1], b, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(jac[:, 3, 2:], 0.0)
    np.testing.assert_array_equal(jac[:, :3], np.broadcast_to(cv_matrix(dt)[:3], (20, 3, 4)))
    # the transition itself does not depend on the Jacobian form
    np.testing.assert_array_equal(printed.transition(states, dt), exact.transition(states, dt))


@pytest.mark.parametrize("direction", ["left", "right"])
def test_printed_b_is_not_the_derivative(direction):
    model = SinusoidalLaneChange(direction, 3.7, 150.0, jacobian_form="printed")
    dt = 0.1
    # a generic state: x_{k+1} - start = 0.3 L
    state = np.array([[0.3 * 150.0 - 20.0 * dt, 20.0, 0.5, 0.1]])
    b_printed = model.jacobian(state, dt)[0, 3, 1]
    b_fd = central_difference(model, state, dt)[0, 3, 1]
    exact = SinusoidalLaneChange(direction, 3.7, 150.0)
    np.testing.assert_allclose(exact.jacobian(state, dt)[0, 3, 1], b_fd, rtol=1e-6, atol=1e-8)
    assert not np.isclose(b_printed, b_fd, rtol=1e-2, atol=1e-6)
    assert abs(b_printed - b_fd) > 0.1 * abs(b_fd)


# -- broadcasting --------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", ["cv", "left", "right"])
def test_transition_and_jacobian_broadcast(seed, kind):
    if kind == "cv":
        rng = np.random.default_rng(seed)
        model, dt = ConstantVelocity(), 0.1
        states = rng.uniform(-3, 30, (2, 3, 4))
    else:
        rng, model, dt = random_setup(seed, kind)
        states = states_in_window(rng, model, dt, 6, lo=-0.3, hi=1.3).reshape(2, 3, 4)
    nxt = model.transition(states, dt)
    jac = model.jacobian(states, dt)
    assert nxt.shape == (2, 3, 4)
    assert jac.shape == (2, 3, 4, 4)
    for i in range(2):
        for j in range(3):
            np.testing.assert_array_equal(nxt[i, j], model.transition(states[i, j], dt))
            np.testing.assert_array_equal(jac[i, j], model.jacobian(states[i, j], dt))
    assert model.transition(states[0, 0], dt).shape == (4,)


# -- bad arguments -------------------------------------------------------------------------------


def message(name: str, value: str) -> str:
    return f"{re.escape(name)}.*{re.escape(value)}"


@pytest.mark.parametrize(
    ("kwargs", "name", "value"),
    [
        ({"direction": "up"}, "direction", "'up'"),
        ({"lane_width": -1}, "lane_width", "-1"),
        ({"lane_width": -1.5}, "lane_width", "-1.5"),
        ({"lane_width": float("nan")}, "lane_width", "nan"),
        ({"lane_width": True}, "lane_width", "True"),
        ({"length": 0}, "length", "0"),
        ({"length": -10.0}, "length", "-10.0"),
        ({"length": float("inf")}, "length", "inf"),
        ({"jacobian_form": "x"}, "jacobian_form", "'x'"),
        ({"start": float("nan")}, "start", "nan"),
    ],
)
def test_lane_change_bad_arguments(kwargs, name, value):
    args = {"direction": "left", "lane_width": 3.7, "length": 150.0} | kwargs
    with pytest.raises(ValueError, match=message(name, value)):
        SinusoidalLaneChange(**args)


@pytest.mark.parametrize("model", [ConstantVelocity(), SinusoidalLaneChange("right", 3.7, 150.0)])
@pytest.mark.parametrize(("dt", "value"), [(0, "0"), (0.0, "0.0"), (-0.1, "-0.1"),
                                           (float("nan"), "nan"), (float("inf"), "inf")])
def test_bad_dt(model, dt, value):
    state = np.array([10.0, 20.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=message("dt", value)):
        model.transition(state, dt)
    with pytest.raises(ValueError, match=message("dt", value)):
        model.jacobian(state, dt)


def test_bad_state_shape():
    with pytest.raises(ValueError, match=r"x must have shape"):
        ConstantVelocity().transition(np.zeros(3), 0.1)


@pytest.mark.parametrize("width", [np.int64(3), np.float32(3.5), np.float64(3.7)])
def test_numpy_scalar_lane_width_is_accepted(width):
    model = SinusoidalLaneChange("left", width, 150.0)
    np.testing.assert_allclose(model.params[1], float(width))
