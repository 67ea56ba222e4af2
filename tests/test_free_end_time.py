"""Free end time: T as a decision variable (time-scaling transcription), reported by the backends
that optimise it, refused with a reason by the others; the time-optimal double integrator's
T = 2 is reached and checked against an exact integration of the returned plan."""

from __future__ import annotations

import numpy as np
import pytest

import formulations
import solvers
from benchmark.run.metrics import metrics
from benchmark.run.runner import Case, run_case
from benchmark.run.simulate import closed_loop, open_loop
from formulations.library.mintoc.time_optimal import DOUBLE_INTEGRATOR_MIN_TIME_S
from formulations.problem import ProblemError
from solvers.transcription.nlp import RelaxedNlp

ROCKET = "double_integrator_min_time"


@pytest.mark.parametrize("bounds", [(0.0, 5.0), (4.0, 5.0), (1.0, 2.0), (1.0,), "soon", (1.0, float("inf"))])
def test_bad_end_time_bounds_are_refused_naming_the_field(bounds):
    problem = formulations.build(ROCKET)
    with pytest.raises(ProblemError, match="free_end_time"):
        problem.with_changes(free_end_time=bounds)  # horizon_s = 3 must lie inside


def test_the_nlp_has_t_as_a_bounded_variable_and_finds_the_optimum():
    problem = formulations.build(ROCKET)
    nlp = RelaxedNlp(problem)
    assert nlp.idx_T == nlp.n_var - 1
    assert (nlp.lbx[nlp.idx_T], nlp.ubx[nlp.idx_T]) == (0.5, 10.0)
    assert nlp.initial_guess(problem.x0)[nlp.idx_T] == problem.horizon_s
    res = nlp.solve(problem.x0, 0.0, problem.p_default)
    assert res.status == "ok" and res.end_time_s == pytest.approx(DOUBLE_INTEGRATOR_MIN_TIME_S, rel=1e-6)
    assert res.objective == pytest.approx(res.end_time_s)  # terminal_cost = t at t = T


def exact_final_state(plan: np.ndarray, end_time_s: float) -> np.ndarray:
    """x'' = a integrated exactly (piecewise constant a) over N intervals of T / N, by hand."""
    x, v = 1.0, 0.0
    h = end_time_s / len(plan)
    for row in plan:
        a = -1.0 if row[0] > 0.5 else 1.0  # brake, accelerate
        x, v = x + v * h + 0.5 * a * h * h, v + a * h
    return np.array([x, v])


@pytest.mark.parametrize("name", ["cia", "bnb", "bonmin", "sur"])
def test_each_method_that_optimises_t_reaches_the_time_optimum(name):
    problem = formulations.build(ROCKET)
    compiled = solvers.create(name).compile(problem)
    sol = compiled.solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "ok"
    assert sol.end_time_s == pytest.approx(DOUBLE_INTEGRATOR_MIN_TIME_S, rel=1e-6)
    np.testing.assert_allclose(exact_final_state(sol.w, sol.end_time_s), 0.0, atol=1e-6)
    traj = open_loop(problem, solvers.create(name).compile(problem))
    assert traj.dt_s == pytest.approx(sol.end_time_s / problem.n_intervals)
    assert traj.t_s[-1] == pytest.approx(sol.end_time_s)
    row = metrics(problem, traj)
    assert row["cost"] == pytest.approx(DOUBLE_INTEGRATOR_MIN_TIME_S, rel=1e-6)  # the cost is T
    assert row["max_violation"] <= 1e-6 and row["switches"] == 1


@pytest.mark.parametrize("name", ["fixed", "logic", "highs", "scip"])
def test_methods_that_do_not_optimise_t_are_refused_with_a_reason(name):
    if not solvers.availability(name):
        pytest.skip(f"{name} is not installed here")
    row, _ = run_case(Case(ROCKET, name, {"mode": "brake"} if name == "fixed" else {}, "open_loop"))
    assert row["status"] == "error"
    assert "does not optimise a free end time" in row["error"], row["error"]


def test_rti_and_mode_rules_are_refused_with_a_free_end_time():
    problem = formulations.build(ROCKET)
    with pytest.raises(solvers.SolverError, match="rti=true"):
        solvers.create("sur", rti=True).compile(problem)
    with pytest.raises(ProblemError, match="mode_rules: not with a free end time"):
        problem.with_changes(mode_rules=formulations.ModeRules(min_up_s=0.2))


def test_the_problem_check_skips_the_closed_loop_of_a_free_end_time():
    from benchmark.checks.problem_check import check_closed_loop

    with pytest.raises(pytest.skip.Exception, match="open loop only"):
        check_closed_loop(ROCKET)


def test_a_free_end_time_runs_open_loop_only():
    problem = formulations.build(ROCKET)
    with pytest.raises(ProblemError, match="open loop only"):
        closed_loop(problem, solvers.create("cia").compile(problem))
    row, _ = run_case(Case(ROCKET, "cia", {}, "closed_loop"))
    assert row["status"] == "error" and "open loop only" in row["error"]


def test_fixed_horizons_are_as_before():
    problem = formulations.build("egerstedt")
    nlp = RelaxedNlp(problem, solver=None)
    assert nlp.idx_T is None
    sol = solvers.create("cia").compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert np.isnan(sol.end_time_s)
    assert open_loop(problem, solvers.create("cia").compile(problem)).dt_s == problem.dt_s


def test_the_time_optimal_f8_relaxation_reaches_the_origin_and_rounding_says_why_it_cannot():
    """The relaxed F-8 reaches x(T) = 0 (a local optimum near Sager's 5.734 s from the default start;
    the best known 3.78086 s needs a better one). With the modes rounded on the uniform grid only T
    is left to meet the three terminal equalities: cia reports infeasible with Ipopt's reason."""
    problem = formulations.build("f8_aircraft_min_time", n_intervals=40)
    res = RelaxedNlp(problem).solve(problem.x0, 0.0, problem.p_default)
    assert res.status == "ok" and 3.78 < res.end_time_s < 8.0
    assert np.abs(res.x[-1]).max() <= 1e-6
    row, _ = run_case(Case("f8_aircraft_min_time", "cia", {}, "open_loop", scenario_options={"n_intervals": 40}))
    assert row["status"] == "infeasible" and "modes fixed" in row["error"]
