"""Solvers on problems with answers we can compute independently, and their failure modes."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import formulations
import solvers
from benchmark.run.runner import Case, expand, run_case
from benchmark.run.simulate import NoPlanError, closed_loop, open_loop, worst_status
from formulations import PathConstraint
from formulations.problem import ProblemError
from solvers.base import SolverError
from solvers.rounding import is_sos1, sur_error_bound
from solvers.transcription.nlp import RelaxedNlp
from tests_helpers import toy_problem


def euler_cost(w_up: np.ndarray, dt: float = 0.2, x0: float = 0.0) -> float:
    """The toy problem's objective for a binary plan, by hand: x+ = x + dt (0.5 + up - down)."""
    x, cost = x0, 0.0
    for up in w_up:
        cost += dt * (x - 0.3) ** 2
        x += dt * (0.5 + up - (1 - up))
    return cost + 2 * x**2


def test_relaxed_value_is_a_lower_bound_of_every_binary_plan_and_sur_is_one_of_them():
    problem = toy_problem()
    compiled = solvers.get("sur")().compile(problem)
    sol = compiled.solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "ok"
    brute = min(euler_cost(np.array(bits)) for bits in itertools.product([0, 1], repeat=problem.n_intervals))
    assert sol.relaxed_objective <= brute + 1e-8
    assert is_sos1(sol.w.T)
    assert sol.eta <= sur_error_bound(2, problem.dt_s) + 1e-12
    # the SUR plan, costed by hand, is at least the binary optimum
    assert euler_cost(sol.w[:, 0]) >= brute - 1e-12


def test_open_loop_row_cost_is_the_hand_computed_cost_of_the_applied_plan():
    problem = toy_problem()
    compiled = solvers.get("sur")().compile(problem)
    traj = open_loop(problem, compiled)
    from benchmark.run.metrics import metrics

    row = metrics(problem, traj)
    assert row["cost"] == pytest.approx(euler_cost(traj.w[:, 0]), rel=1e-12)
    assert row["relaxed_cost"] <= row["cost"] + 1e-12
    assert row["gap"] >= -1e-12
    assert row["n_steps"] == 1


def test_closed_loop_applies_first_modes_and_records_every_sample():
    problem = toy_problem()
    traj = closed_loop(problem, solvers.get("sur")().compile(problem))
    assert traj.n_steps == 6 and traj.x.shape == (7, 1) and traj.w.shape == (6, 2)
    # the plant is Euler here, so the recorded states follow the applied modes exactly
    expected = np.concatenate([[0.0], np.cumsum(0.2 * (0.5 + traj.w[:, 0] - traj.w[:, 1]))])
    np.testing.assert_allclose(traj.x[:, 0], expected, atol=1e-12)
    assert all(s == "ok" for s in traj.step_status)
    # and the applied mode of each sample is the first interval of a fresh solve from that sample
    fresh = solvers.get("sur")(warm_start="none").compile(problem)
    for k in range(traj.n_steps):
        np.testing.assert_array_equal(traj.w[k], fresh.solve(traj.x[k], traj.t_s[k], traj.p[k]).w[0])


def test_warm_starts_agree_near_an_obstacle_and_shift_saves_iterations():
    """From t = 4.1 s, just before robot 1 senses its obstacle, the warm starts give the same
    closed loop; shifting the last solution needs fewer NLP iterations than a cold start, and
    simulating its states from the measured state fewer still."""
    refs = np.array([[1.0, 1.0], [-4.0, 1.0], [1.0, -4.0]]) + 1.9 * 4.1
    problem = formulations.build("nsb_static", t_final_s=0.6).with_changes(x0=(refs - 0.15).reshape(-1))
    runs, iterations = {}, {}
    for ws in ("shift", "simulate", "previous", "none"):
        compiled = solvers.get("sur")(warm_start=ws).compile(problem)
        runs[ws] = closed_loop(problem, compiled, t0_s=4.1)
        iterations[ws] = sum(step["nlp_iterations"] for step in runs[ws].extra["steps"][1:])  # the first is cold
    assert (runs["shift"].p[:, 4] == 1).any()  # the obstacle is sensed during the run
    for ws in ("simulate", "previous", "none"):
        np.testing.assert_allclose(runs[ws].x, runs["shift"].x, atol=1e-5)
        np.testing.assert_array_equal(runs[ws].w, runs["shift"].w)
    assert iterations["simulate"] < iterations["shift"] < iterations["none"]


def test_predicted_motion_matches_the_closed_form_and_rk4_beats_euler():
    """With no obstacle sensed at t = 0, each robot follows p' = rho' + Lambda_B (rho - p), whose
    solution is p(t) = rho(t) - (rho(0) - p(0)) exp(-Lambda_B t): the NLP's prediction must match it."""
    problem = formulations.build("nsb_static")
    t = np.arange(problem.n_intervals + 1) * problem.dt_s
    ref0 = np.array([[1.0, 1.0], [-4.0, 1.0], [1.0, -4.0]])
    exact = (ref0.reshape(1, 6) + 1.9 * t[:, None]) - (ref0 - problem.x0.reshape(3, 2)).reshape(1, 6) * np.exp(
        -13.0 * t
    )[:, None]
    errors = {}
    for integrator in ("euler", "rk4"):
        sol = solvers.get("sur")(integrator=integrator).compile(problem).solve(problem.x0, 0.0, problem.p_default)
        errors[integrator] = np.abs(sol.x - exact).max()
    assert errors["rk4"] < 1e-3 < errors["euler"] < 0.25  # Euler: 1 - 0.65 vs exp(-0.65) after one step
    assert errors["rk4"] < errors["euler"] / 100


def test_iteration_limit_is_a_limit_row_with_the_reason():
    row, _ = run_case(Case("nsb_static", "sur", {"max_iter": 1}))
    assert row["status"] == "limit"
    assert "Maximum_Iterations_Exceeded" in row["error"]
    assert row["n_steps"] == 240  # the run still finished, every step recorded


def test_infeasible_hard_constraint_is_reported_as_infeasible():
    problem = toy_problem(hard_lower=2.0)  # x >= 2 from the first node on, but x moves at most 0.3 per interval
    sol = solvers.get("sur")().compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "infeasible"


def test_nan_and_wrong_shapes_at_solve_time_are_clear_errors():
    problem = formulations.build("nsb_static")
    compiled = solvers.get("sur")().compile(problem)
    p = problem.p_default.copy()
    p[3] = np.nan
    with pytest.raises(ProblemError, match="^p: contains NaN"):
        compiled.solve(problem.x0, 0.0, p)
    with pytest.raises(ProblemError, match="^x0: expected shape"):
        compiled.solve(problem.x0[:2], 0.0, problem.p_default)


def test_unknown_options_and_solvers_are_solver_errors():
    with pytest.raises(SolverError, match="unknown option 'nope'"):
        solvers.get("sur")(nope=1)
    with pytest.raises(SolverError, match="unknown solver 'nope'"):
        solvers.get("nope")
    with pytest.raises(SolverError, match="integrator"):
        solvers.get("sur")(integrator="leapfrog")
    assert solvers.parse_spec("sur[integrator=rk4, substeps=2]") == ("sur", {"integrator": "rk4", "substeps": "2"})
    with pytest.raises(SolverError):
        solvers.parse_spec("sur[integrator]")


def test_logic_needs_a_rule_and_checks_its_inputs():
    with pytest.raises(SolverError, match="no rule supervisor"):
        solvers.get("logic")().compile(toy_problem())
    problem = formulations.build("nsb_static")
    compiled = solvers.get("logic")().compile(problem)
    with pytest.raises(ProblemError, match="^p: "):
        compiled.solve(problem.x0, 0.0, np.full(problem.np_, np.nan))


def test_fixed_expands_to_one_case_per_mode_and_repeated_cases_run_once():
    cases = expand(["nsb_static", "nsb_static"], ["fixed", "logic", "logic"])
    assert [(c.solver, c.options) for c in cases] == [("fixed", {"mode": "A"}), ("fixed", {"mode": "B"}), ("logic", {})]


def test_python_options_are_type_checked():
    with pytest.raises(SolverError, match="substeps=1.5 is not a valid int"):
        solvers.get("sur")(substeps=1.5)
    with pytest.raises(SolverError, match="tol"):
        solvers.get("sur")(tol=float("inf"))
    with pytest.raises(SolverError, match="expected a name or a Solver class"):
        solvers.get(None)
    assert solvers.get("sur")(time_limit_s=5).options.time_limit_s == 5.0  # an int where a float is due


@pytest.mark.parametrize(
    "solver, message",
    [
        ("plugins_for_tests:BadShapeSolver", "mode plan has shape (1, 1)"),
        ("plugins_for_tests:CrashingSolver", "RuntimeError: solver exploded"),
    ],
)
def test_a_broken_first_step_is_an_error_row(solver, message):
    row, frame = run_case(Case("nsb_static", solver))
    assert row["status"] == "error"
    assert message in row["error"]
    assert frame is None


def test_a_solver_failing_mid_run_falls_back_on_its_last_plan_and_says_so():
    row, frame = run_case(Case("nsb_static", "plugins_for_tests:FailsLaterSolver"))
    assert row["status"] == "error"
    assert row["n_steps"] == 240
    assert row["error"].startswith("239 of 240 steps not ok")
    assert (frame["step_status"].iloc[1:-1] == "error").all()
    assert json.loads(row["switches_per_agent"]) == [0, 0, 0]


def test_infeasible_steps_are_recorded_in_the_closed_loop():
    problem = toy_problem(hard_lower=2.0)
    traj = closed_loop(problem, solvers.get("sur")().compile(problem))
    assert traj.n_steps == 6 and set(traj.step_status) == {"infeasible"}


def test_scenario_parameters_are_validated_by_name():
    with pytest.raises(ProblemError, match="^slak: unknown option of scenario nsb_static"):
        formulations.build("nsb_static", slak=3)
    with pytest.raises(ProblemError, match="^predictor"):
        formulations.build("nsb_static", predictor="oracle")
    with pytest.raises(ProblemError, match="^sensing_radius_m"):
        formulations.build("nsb_static", sensing_radius_m=0.0)
    from formulations.library.nsb.paper import Obstacle

    slow = formulations.build("nsb_dynamic", moving_obstacle=Obstacle((10.0, 0.0), (0.0, 1.0)))
    np.testing.assert_allclose(slow.environment.positions(2.0)[0], [10.0, 2.0])


def test_an_infeasible_open_loop_problem_is_an_infeasible_row_not_an_error():
    from benchmark.run.runner import run_case as run

    problem = toy_problem(hard_lower=2.0)
    row, frame = run(Case("toy", "bnb", {}, "open_loop"), problem)
    assert row["status"] == "infeasible" and frame is None
    assert "no plan" in row["error"] and row["compile_s"] > 0


def test_cia_takes_every_warm_start_of_its_relaxed_nlp_and_applies_the_same_plan(monkeypatch):
    """``cia``'s relaxed NLP is warm-started like ``sur``'s (``simulate``: the shifted solution with
    its states simulated from the measured state); on the convex toy problem every warm start
    reaches the same relaxed optimum, so the closed loops apply the same modes."""
    problem = toy_problem()
    calls = []
    original = RelaxedNlp.simulate
    monkeypatch.setattr(RelaxedNlp, "simulate", lambda self, *args: calls.append(1) or original(self, *args))
    runs = {
        ws: closed_loop(problem, solvers.get("cia")(warm_start=ws).compile(problem)) for ws in ("shift", "simulate")
    }
    assert len(calls) == runs["simulate"].n_steps - 1  # every warm-started solve; none for shift
    assert all(set(run.step_status) == {"ok"} for run in runs.values())
    np.testing.assert_array_equal(runs["simulate"].w, runs["shift"].w)
    with pytest.raises(solvers.SolverError, match="warm_start"):
        solvers.get("cia")(warm_start="auto")  # auto is sur's: cia has no warm-up to measure it


@pytest.mark.parametrize("spec", ["sur[warm_start=simulate]", "cia[warm_start=simulate]"])
def test_bad_input_to_a_simulated_warm_start_is_named_and_keeps_the_warm_start(spec):
    """The simulated warm start evaluates the rollout at x0 and p: bad ones are the field's
    ProblemError before it runs, and the next good solve is warm-started as before."""
    problem = toy_problem()
    name, options = solvers.parse_spec(spec)
    compiled = solvers.create(name, **options).compile(problem)
    x0, p = np.asarray(problem.x0, float), problem.p_default
    first = compiled.solve(x0, 0.0, p)
    cases = ((x0, np.append(p, 1.0), "p"), ([np.nan], p, "x0"), ([0.0, 0.0], p, "x0"))
    for bad_x0, bad_p, field in cases:
        with pytest.raises(ProblemError, match=f"^{field}: "):
            compiled.solve(bad_x0, 0.2, bad_p)
    again = compiled.solve(x0 + 0.1, 0.2, p)
    assert first.status == again.status == "ok"


def banded_toy(band_from_s: float = 1.5):
    """toy_problem whose x must stay in [0, 0.01] from ``band_from_s`` on. A relaxed plan can (w_up =
    0.25 holds x still), no mode plan can: every interval moves x by +0.3 or -0.1, so two nodes in
    the band in a row are out of reach. Horizons that end before the band have plans."""
    import casadi as ca

    problem = toy_problem()
    x, on = problem.x, problem.t >= band_from_s
    band = [
        PathConstraint("band_floor", ca.if_else(on, x, 1.0)),
        PathConstraint("band_ceiling", ca.if_else(on, 0.01 - x, 1.0)),
    ]
    return problem.with_changes(path_constraints=band)


@pytest.mark.parametrize("max_nodes, verdict", [(2, "limit"), (2000, "infeasible")])
def test_bnb_without_an_incumbent_has_one_status_open_and_closed_loop(max_nodes, verdict):
    """Stopped by its node limit before any incumbent: limit; the search proved there is none:
    infeasible; the same in a closed loop's step (which then applies its previous plan) as in an
    open-loop solve from that step's state and time."""
    problem = banded_toy()
    traj = closed_loop(problem, solvers.create("bnb", max_nodes=max_nodes).compile(problem))
    assert traj.n_steps == 6
    first = traj.fell_back.index(True)
    assert traj.t_s[first] + problem.horizon_s > 1.5 + problem.dt_s  # two band nodes in its horizon
    assert traj.fell_back == [False] * first + [True] * (6 - first)
    assert traj.step_status[first:] == [verdict] * (6 - first)
    assert traj.step_message[first].endswith(
        "(no integer-feasible plan found); the previous plan, shifted, was applied"
    )
    assert worst_status(traj.step_status) == verdict
    fresh = solvers.create("bnb", max_nodes=max_nodes).compile(problem)
    with pytest.raises(NoPlanError, match="no integer-feasible plan found") as info:
        open_loop(problem, fresh, x0=traj.x[first], t0_s=float(traj.t_s[first]))
    assert info.value.status == verdict


def test_bnb_whose_root_relaxation_hits_its_iteration_limit_is_limit_in_both_modes():
    problem = toy_problem(hard_lower=-0.05)
    for simulate in (open_loop, closed_loop):
        with pytest.raises(NoPlanError, match="root relaxation: Maximum_Iterations_Exceeded") as info:
            simulate(problem, solvers.create("bnb", max_iter=1).compile(problem))
        assert info.value.status == "limit"
