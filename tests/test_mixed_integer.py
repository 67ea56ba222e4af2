"""Exact mixed-integer backends (bnb, bonmin) against exhaustive enumeration of all mode sequences.

Each sequence is evaluated by the relaxed NLP with its modes fixed through the bounds (w_lb = w_ub):
for a fixed sequence only the states (a simulation) and the slacks remain, so that solve is the
sequence's true value.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import formulations
import solvers
from solvers.transcription.nlp import RelaxedNlp
from tests_helpers import toy_problem


def instance(name: str):
    """(problem, x0, t0, p) of a small instance."""
    if name == "toy":
        problem = toy_problem(n_intervals=8)
        return problem, problem.x0, 0.0, problem.p_default
    if name == "lotka_volterra":
        problem = formulations.build("lotka_volterra", n_intervals=10, substeps=10, plant_substeps=10)
        return problem, problem.x0, 0.0, problem.p_default
    # one robot 1.1 m before its obstacle, N = 8 intervals of 0.05 s
    problem = formulations.build("nsb_encounter", n_intervals=8, horizon_s=0.4)
    return problem, problem.x0, 0.0, problem.p_default


def enumerate_optimum(problem, x0, t0, p) -> tuple[float, np.ndarray]:
    """Minimum over all M^N mode sequences (one SOS1 group), each solved with its modes fixed."""
    nlp = RelaxedNlp(problem)
    m = problem.nw
    best = (np.inf, None)
    for seq in itertools.product(range(m), repeat=problem.n_intervals):
        w = np.eye(m)[list(seq)]
        res = nlp.solve(x0, t0, p, w_lb=w, w_ub=w)
        if res.status == "ok" and res.objective < best[0]:
            best = (res.objective, w)
    return best


@pytest.fixture(scope="module", params=["toy", "lotka_volterra", "nsb_single_robot"])
def case(request):
    problem, x0, t0, p = instance(request.param)
    return request.param, problem, x0, t0, p, enumerate_optimum(problem, x0, t0, p)


@pytest.mark.parametrize("solver", ["bnb", "bonmin"])
def test_exact_backends_reach_the_enumerated_optimum(case, solver):
    name, problem, x0, t0, p, (best, w_best) = case
    sol = solvers.get(solver)().compile(problem).solve(x0, t0, p)
    assert sol.status == "ok", sol.message
    assert sol.objective == pytest.approx(best, rel=1e-5, abs=1e-8)
    # the returned plan is an optimal one: evaluated with fixed modes it has the optimal value
    value = RelaxedNlp(problem).solve(x0, t0, p, w_lb=sol.w, w_ub=sol.w).objective
    assert value == pytest.approx(best, rel=1e-5, abs=1e-8)


def test_bnb_reports_bounds_and_gap(case):
    name, problem, x0, t0, p, (best, _) = case
    sol = solvers.get("bnb")().compile(problem).solve(x0, t0, p)
    assert sol.extra["gap"] <= 1e-6
    assert sol.extra["root_relaxed"] <= best + 1e-8  # the relaxation bounds every sequence
    assert sol.relaxed_objective == pytest.approx(sol.objective, rel=1e-6)
    assert sol.extra["bound"] == ("global" if name == "toy" else "local")
    assert sol.extra["nodes"] >= 1


def test_bnb_node_limit_is_a_limit_with_an_incumbent():
    problem, x0, t0, p = instance("lotka_volterra")
    sol = solvers.get("bnb")(max_nodes=3).compile(problem).solve(x0, t0, p)
    assert sol.status == "limit"
    assert sol.relaxed_objective <= sol.objective
    assert sol.extra["gap"] > 0
    assert np.isin(sol.w, (0.0, 1.0)).all() and np.allclose(sol.w.sum(axis=1), 1.0)


def test_bnb_and_bonmin_on_infeasible_problems():
    problem = toy_problem(hard_lower=2.0)
    for solver in ("bnb", "bonmin"):
        sol = solvers.get(solver)().compile(problem).solve(problem.x0, 0.0, problem.p_default)
        assert sol.status == "infeasible", (solver, sol.status, sol.message)


def test_an_unavailable_solver_is_a_clear_error_row_not_an_import_error():
    from benchmark.run.runner import Case, run_case

    row, _ = run_case(Case("nsb_encounter", "plugins_for_tests:UnavailableSolver", {}, "open_loop"))
    assert row["status"] == "error"
    assert row["error"] == "SolverError: plugins_for_tests:UnavailableSolver is unavailable here: missing package"


def test_bnb_reports_nodes_gap_and_bound_kind_in_the_trajectory():
    from benchmark.run.runner import Case, run_case

    row, frame = run_case(Case("nsb_encounter", "bnb", {"max_nodes": 20}, "open_loop"))
    assert row["status"] == "limit" and "local bound" in row["error"]
    first = frame.iloc[0]
    assert first["solver_bound"] == "local" and first["solver_nodes"] >= 20 and first["solver_gap"] > 0
    assert row["relaxed_cost"] <= row["cost"]


def test_a_solver_is_not_run_in_a_mode_its_capabilities_exclude():
    from benchmark.run.runner import Case, run_case

    row, _ = run_case(Case("nsb_static", "plugins_for_tests:OpenLoopOnlySolver"))
    assert row["status"] == "error"
    assert (
        row["error"] == "SolverError: plugins_for_tests:OpenLoopOnlySolver does not run closed loop (its capabilities)"
    )
