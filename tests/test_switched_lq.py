"""The switched linear-quadratic family: seeded instances, a convex relaxation, and optima that
exact methods prove and an independent enumeration of every mode sequence confirms."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import formulations
import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import open_loop
from formulations.library.switched_lq import draw
from formulations.problem import ProblemError
from solvers.backends.bnb import relaxation_is_convex
from solvers.transcription.nlp import RelaxedNlp


def _rk4_interval(a: np.ndarray, b: np.ndarray, x: np.ndarray, h: float) -> tuple[np.ndarray, float]:
    """One RK4 step of x' = A x + b with the cost q' = |x|^2 as a quadrature state (NumPy, by hand)."""

    def f(xk):
        return a @ xk + b, float(xk @ xk)

    k1, q1 = f(x)
    k2, q2 = f(x + h / 2 * k1)
    k3, q3 = f(x + h / 2 * k2)
    k4, q4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), h / 6 * (q1 + 2 * q2 + 2 * q3 + q4)


def _euler_interval(a: np.ndarray, b: np.ndarray, x: np.ndarray, h: float) -> tuple[np.ndarray, float]:
    return x + h * (a @ x + b), h * float(x @ x)


STEPS = {"rk4": _rk4_interval, "euler": _euler_interval}


def plan_cost(problem, modes: tuple[int, ...], integrator: str) -> float:
    """The objective of one mode sequence: the stage-cost quadrature of every interval plus |x(T)|^2."""
    a, b = problem.metadata["a"], problem.metadata["b"]
    x, cost, h = np.asarray(problem.x0, float), 0.0, problem.dt_s
    for j in modes:
        x, q = STEPS[integrator](a, b[j], x, h)
        cost += q
    return cost + float(x @ x)


def enumerated_optimum(problem, integrator: str) -> tuple[float, tuple[int, ...]]:
    m, n = problem.nw, problem.n_intervals
    return min((plan_cost(problem, modes, integrator), modes) for modes in itertools.product(range(m), repeat=n))


def test_a_seed_is_one_instance_and_seeds_differ():
    one, again, other = draw(3, 4, seed=7), draw(3, 4, seed=7), draw(3, 4, seed=8)
    for field in ("a", "b", "x0"):
        np.testing.assert_array_equal(getattr(one, field), getattr(again, field))
    assert not np.allclose(one.b, other.b)
    assert np.linalg.eigvals(one.a).real.max() == pytest.approx(-0.5)  # -a I + skew: every mode decays
    assert formulations.is_seeded("switched_lq")


@pytest.mark.parametrize(
    "options, field",
    [
        ({"n_modes": 1}, "n_modes"),
        ({"n_states": 0}, "n_states"),
        ({"seed": -1}, "seed"),
        ({"horizon_s": 0}, "horizon_s"),
    ],
)
def test_bad_sizes_are_refused_naming_the_option(options, field):
    with pytest.raises(ProblemError, match=field):
        formulations.build("switched_lq", **options)


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_the_relaxation_is_a_convex_qp(integrator):
    problem = formulations.build("switched_lq", n_states=3, n_modes=3, n_intervals=5, integrator=integrator)
    assert relaxation_is_convex(RelaxedNlp(problem, solver=None))


@pytest.mark.parametrize("seed, integrator", [(0, "rk4"), (1, "rk4"), (2, "euler")])
def test_bnb_proves_the_optimum_that_enumerating_every_mode_sequence_finds(seed, integrator):
    problem = formulations.build("switched_lq", n_intervals=6, horizon_s=1.5, seed=seed, integrator=integrator)
    best, best_modes = enumerated_optimum(problem, integrator)  # 3^6 = 729 sequences
    sol = solvers.create("bnb", tol=1e-10).compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "ok" and sol.extra["bound"] == "global"
    assert sol.objective == pytest.approx(best, rel=1e-7)
    modes = tuple(int(np.argmax(row)) for row in sol.w)
    assert plan_cost(problem, modes, integrator) == pytest.approx(best, rel=1e-7)  # the plan is an optimum
    assert sol.relaxed_objective <= best + 1e-9  # a valid lower bound
    assert best_modes is not None


def test_the_harness_scores_the_optimal_plan_at_its_enumerated_cost():
    """Open loop through the harness (plant = the NLP's RK4): the results row's cost is the plan's."""
    problem = formulations.build("switched_lq", n_intervals=6, horizon_s=1.5, seed=3)
    best, _ = enumerated_optimum(problem, "rk4")
    compiled = solvers.create("bnb", tol=1e-10).compile(problem)
    row = metrics(problem, open_loop(problem, compiled))
    assert row["cost"] == pytest.approx(best, rel=1e-7)
    assert row["max_violation"] == 0.0


@pytest.mark.skipif(not solvers.availability("scip"), reason="pyscipopt not installed")
def test_scip_solves_it_globally_to_the_same_optimum():
    problem = formulations.build("switched_lq", n_intervals=6, horizon_s=1.5, seed=2)  # bnb needs 56 nodes
    best, _ = enumerated_optimum(problem, "rk4")
    sol = solvers.create("scip", gap=1e-9).compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "ok"
    modes = tuple(int(np.argmax(row)) for row in sol.w)
    assert plan_cost(problem, modes, "rk4") == pytest.approx(best, rel=1e-9)  # SCIP's plan is the optimum
    assert sol.objective == pytest.approx(best, rel=1e-5)  # its model's value, equalities met to feastol 1e-6


def test_rounding_is_no_better_than_the_certified_optimum():
    problem = formulations.build("switched_lq", n_intervals=6, horizon_s=1.5, seed=5)
    best, _ = enumerated_optimum(problem, "rk4")
    for name in ("sur", "cia"):
        sol = solvers.create(name).compile(problem).solve(problem.x0, 0.0, problem.p_default)
        modes = tuple(int(np.argmax(row)) for row in sol.w)
        assert plan_cost(problem, modes, "rk4") >= best - 1e-12, name
