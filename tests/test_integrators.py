"""Tests for formulations.integrators.step_function (explicit Euler and RK4)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from formulations import ModeGroup, Problem, ProblemError
from formulations.integrators import step_function

EMPTY = np.zeros(0)


def _one_state(name: str, x0: float, modes: dict) -> Problem:
    """x(0) = x0, cost x^2 over 10 intervals of 0.1 s; ``modes`` maps each mode's name to its
    dynamics as a function of (x, t)."""
    x, t = ca.SX.sym("x"), ca.SX.sym("t")
    return Problem(
        name=name,
        scenario="unit",
        x=x,
        w=ca.SX.sym("w", len(modes)),
        t=t,
        mode_dynamics=[f(x, t) for f in modes.values()],
        mode_groups=[ModeGroup("g", tuple(modes))],
        state_names=["x"],
        x0=[x0],
        horizon_s=1.0,
        n_intervals=10,
        stage_cost=x**2,
    )


def decay_problem() -> Problem:
    """x' = -x: one state, one mode."""
    return _one_state("decay", 1.0, {"only": lambda x, t: -x})


def forced_problem() -> Problem:
    """x' = w0 (-x + sin t) + w1 (2 t): time-varying dynamics, two modes."""
    return _one_state("forced", 0.5, {"decay": lambda x, t: -x + ca.sin(t), "ramp": lambda x, t: 2.0 * t})


@pytest.fixture(scope="module")
def decay() -> Problem:
    return decay_problem()


def step(phi: ca.Function, x: float, h: float, t: float = 0.0, w=(1.0,)) -> float:
    return float(phi(x, list(w), EMPTY, EMPTY, t, h)[0])


def integrate(phi: ca.Function, x: float, t_end: float, n: int, w=(1.0,)) -> float:
    h = t_end / n
    for k in range(n):
        x = step(phi, x, h, k * h, w)
    return x


@pytest.mark.parametrize("h", [0.01, 0.1, 0.5, 1.3])
@pytest.mark.parametrize("x", [1.0, -2.5, 7.0])
def test_euler_one_step(decay, x, h):
    phi = step_function(decay, "euler")
    assert step(phi, x, h) == pytest.approx(x * (1.0 - h), rel=1e-15, abs=1e-15)


@pytest.mark.parametrize("h", [0.01, 0.1, 0.5, 1.3])
@pytest.mark.parametrize("x", [1.0, -2.5, 7.0])
def test_rk4_one_step_is_taylor_polynomial(decay, x, h):
    phi = step_function(decay, "rk4")
    taylor = x * (1.0 - h + h**2 / 2.0 - h**3 / 6.0 + h**4 / 24.0)
    assert abs(step(phi, x, h) - taylor) <= 1e-14 * max(1.0, abs(x))


def test_mode_weight_scales_the_vector_field(decay):
    # w = 0 switches the only mode off: no motion
    assert step(step_function(decay, "rk4"), 3.0, 0.2, w=(0.0,)) == 3.0
    assert step(step_function(decay, "euler"), 3.0, 0.2, w=(0.5,)) == pytest.approx(3.0 * (1.0 - 0.1))


def global_error(problem: Problem, method: str, n: int) -> float:
    phi = step_function(problem, method)
    return abs(integrate(phi, 1.0, 1.0, n) - math.exp(-1.0))


def test_rk4_global_error_is_fourth_order(decay):
    ratio = global_error(decay, "rk4", 10) / global_error(decay, "rk4", 20)
    assert 14.0 < ratio < 18.0


def test_euler_global_error_is_first_order(decay):
    ratio = global_error(decay, "euler", 10) / global_error(decay, "euler", 20)
    assert 1.8 < ratio < 2.2


def test_rk4_fourth_order_with_time_varying_dynamics():
    # exact: x(t) = C e^-t + (sin t - cos t) / 2 with x(0) = 0.5 -> C = 1
    prob = forced_problem()
    phi = step_function(prob, "rk4")
    exact = math.exp(-1.0) + (math.sin(1.0) - math.cos(1.0)) / 2.0
    errors = [abs(integrate(phi, 0.5, 1.0, n, w=(1.0, 0.0)) - exact) for n in (10, 20)]
    assert 14.0 < errors[0] / errors[1] < 18.0


def test_rk4_exact_for_polynomial_in_t():
    # x' = 2 t from t0: exact x0 + (t0 + h)^2 - t0^2 (RK4 integrates a quadratic exactly)
    prob = forced_problem()
    phi = step_function(prob, "rk4")
    for t0, h in ((0.0, 0.3), (2.0, 0.7), (5.5, 1.0)):
        got = step(phi, 1.0, h, t0, w=(0.0, 1.0))
        assert got == pytest.approx(1.0 + (t0 + h) ** 2 - t0**2, rel=1e-14)


@pytest.mark.parametrize("method", ["euler", "rk4"])
@pytest.mark.parametrize("k", [2, 3, 4])
@pytest.mark.parametrize("make", [decay_problem, forced_problem])
def test_substeps_equal_repeated_small_steps(method, k, make):
    prob = make()
    w = [1.0] * prob.nw if prob.nw == 1 else [0.7, 0.3]
    big = step_function(prob, method, substeps=k)
    small = step_function(prob, method)
    for x0, t0, h in ((1.0, 0.0, 0.4), (-2.0, 1.5, 0.9), (3.0, 4.0, 0.05)):
        expected = x0
        for j in range(k):
            expected = step(small, expected, h / k, t0 + j * h / k, w)
        assert step(big, x0, h, t0, w) == pytest.approx(expected, rel=1e-13, abs=1e-14)


def test_substeps_reduce_the_error(decay):
    one = abs(step(step_function(decay, "euler", substeps=1), 1.0, 1.0) - math.exp(-1.0))
    many = abs(step(step_function(decay, "euler", substeps=8), 1.0, 1.0) - math.exp(-1.0))
    assert many < one / 5.0


def test_step_function_signature(decay):
    phi = step_function(decay, "rk4", substeps=2)
    assert phi.name_in() == ["x", "w", "u", "p", "t", "h"]
    assert phi.name_out() == ["xf", "qf"]


def test_stage_cost_quadrature_is_integrated_with_the_states(decay):
    """x' = -x, L = x^2: the cost over [0, h] is x0^2 (1 - exp(-2 h)) / 2 exactly."""
    x0, h = 1.5, 0.5
    exact = x0**2 * (1 - math.exp(-2 * h)) / 2
    q_euler = float(step_function(decay, "euler")(x0, [1.0], EMPTY, EMPTY, 0.0, h)[1])
    assert q_euler == pytest.approx(h * x0**2)  # one Euler step: the left Riemann sum
    q_rk4 = float(step_function(decay, "rk4", substeps=4)(x0, [1.0], EMPTY, EMPTY, 0.0, h)[1])
    assert abs(q_rk4 - exact) < 1e-5
    q_fine = float(step_function(decay, "euler", substeps=1000)(x0, [1.0], EMPTY, EMPTY, 0.0, h)[1])
    assert abs(q_fine - exact) < 2e-3 * exact


def test_unknown_method(decay):
    with pytest.raises(ProblemError, match=r"^integrator"):
        step_function(decay, "rk45")


@pytest.mark.parametrize("substeps", [0, -1])
def test_substeps_below_one(decay, substeps):
    with pytest.raises(ProblemError, match=r"^substeps"):
        step_function(decay, "euler", substeps=substeps)
