"""The CasADi -> Pyomo translator and the backends on it (scip, highs), against exhaustive enumeration.

Small instances only: every binary plan is evaluated independently (by hand, by simulation, or
by Ipopt with the modes fixed through w_lb = w_ub, where the slacks are the only free variables),
and SCIP's global optimum must be the best of them.
"""

from __future__ import annotations

import itertools
import sys

import casadi as ca
import numpy as np
import pyomo.environ as pyo
import pytest

import formulations
from benchmark.run.simulate import open_loop
from formulations import Problem
from formulations.integrators import step_function
from formulations.library.nsb.paper import NsbParams, Obstacle, build_from_params
from solvers.backends.highs import HighsSolver
from solvers.backends.scip import ScipSolver
from solvers.base import Availability, SolverError
from solvers.transcription.nlp import RelaxedNlp
from solvers.transcription.pyomo_model import SUPPORTED_OPS, build_model, is_linear, translate
from tests_helpers import switch_problem, toy_problem

needs_scip = pytest.mark.skipif(not ScipSolver.available(), reason="pyscipopt not installed")


def casadi_values(nlp: RelaxedNlp, v: np.ndarray, p: np.ndarray) -> tuple[float, np.ndarray]:
    ex = nlp.expressions
    f, g = ca.Function("fg", [ex["x"], ex["p"]], [ex["f"], ex["g"]])(v, p)
    return float(f), np.asarray(g, float).reshape(-1)


def scalar_problem(
    stage, terminal, n_intervals: int = 6, x_lb: float = -0.4, x_ub: float = 0.4, name: str = "linear"
) -> Problem:
    """x' = w_up - w_down on [0, 1.2], x0 = 0, lb <= x <= ub; stage and terminal cost are functions of x."""
    return switch_problem(
        name,
        lambda x: {"stage_cost": stage(x), "terminal_cost": terminal(x)},
        horizon_s=1.2,
        n_intervals=n_intervals,
        t_final_s=1.2,
        x_lb=x_lb,
        x_ub=x_ub,
    )


def linear_problem(n_intervals: int = 6) -> Problem:
    """Minimise int x dt - 5 x(T) with |x| <= 0.4: linear in x and w."""
    return scalar_problem(lambda x: x, lambda x: -5 * x, n_intervals)


def scalar_cost(problem: Problem, w_up: np.ndarray) -> float:
    """The objective of a plan of a scalar_problem by explicit Euler (inf if a bound is broken)."""
    dt, x, cost = problem.dt_s, 0.0, 0.0
    for up in w_up:
        cost += dt * float(problem.stage_cost_function(x, np.zeros(0), np.zeros(0), 0.0))
        x += dt * (2 * up - 1)
        if not problem.x_lb[0] - 1e-12 <= x <= problem.x_ub[0] + 1e-12:
            return np.inf
    return cost + float(problem.terminal_cost_function(x, np.zeros(0), 0.0))


def single_robot(n_intervals: int = 8) -> tuple[Problem, np.ndarray, float, np.ndarray]:
    """One NSB robot at t0 = 4.5 s whose obstacle is sensed (sensing radius 2 m: it is 1.56 m away)."""
    params = NsbParams(
        starts_m=((9.0, 9.3),),
        reference_offsets_m=((1.0, 1.0),),
        obstacles=(Obstacle((10.0, 10.5)),),
        n_intervals=n_intervals,
        horizon_s=0.05 * n_intervals,
        sensing_radius_m=2.0,
    )
    problem = build_from_params(params)
    t0 = 4.5
    p = problem.environment.measure(t0, problem.x0, {})
    assert p[4] == 1.0, "the obstacle must be sensed"
    return problem, problem.x0, t0, p


def plans(n: int):
    """Every binary plan of one two-mode group over n intervals, as (bits, N x 2 w)."""
    for bits in itertools.product([0.0, 1.0], repeat=n):
        a = np.array(bits)
        yield bits, np.stack([a, 1.0 - a], axis=1)


# --- translator --------------------------------------------------------------------------------


@pytest.mark.parametrize("case", ["nsb_static", "lotka_volterra", "toy"])
def test_translated_objective_and_rows_equal_casadi_at_random_points(case):
    problem = {
        "nsb_static": lambda: formulations.build("nsb_static", n_intervals=4),
        "lotka_volterra": lambda: formulations.build("lotka_volterra", n_intervals=5, substeps=2),
        "toy": toy_problem,
    }[case]()
    nlp = RelaxedNlp(problem, solver=None)
    model = build_model(nlp)
    rng = np.random.default_rng(1)
    n_p = nlp.expressions["p"].numel()
    for _ in range(5):
        v, p = rng.uniform(-2.0, 2.0, nlp.n_var), rng.uniform(-2.0, 2.0, n_p)
        model.set_values(v, p)
        f_ref, g_ref = casadi_values(nlp, v, p)
        assert pyo.value(model.model.obj) == pytest.approx(f_ref, rel=1e-9, abs=1e-12)
        rows = np.array([pyo.value(r) for r in model.rows])
        np.testing.assert_allclose(rows, g_ref, rtol=1e-9, atol=1e-12)
        # the constraints sent to the solver are the same rows
        for i, j in enumerate(model.constraint_of_row):
            if j is not None:
                assert pyo.value(model.model.g[j].body) == pytest.approx(g_ref[i], rel=1e-9, abs=1e-12)


def test_model_structure_bounds_domains_and_mutable_params():
    problem = toy_problem()
    nlp = RelaxedNlp(problem, solver=None)
    model = build_model(nlp)
    m = model.model
    for i in range(nlp.n_var):
        assert m.v[i].is_binary() == nlp.discrete[i]
        lb, ub = m.v[i].bounds
        assert lb == (nlp.lbx[i] if np.isfinite(nlp.lbx[i]) else None)
        assert ub == (nlp.ubx[i] if np.isfinite(nlp.ubx[i]) else None)
    assert m.p.mutable and len(m.p) == nlp.expressions["p"].numel()
    n_eq = sum(1 for c in m.g.values() if c.equality)
    assert n_eq == int(np.sum(nlp.lbg == nlp.ubg))
    # solve many: a new parameter value changes the rows without rebuilding anything
    v = nlp.initial_guess(problem.x0)
    model.set_values(v, nlp.parameters(np.array([0.0]), 0.0, problem.p_default))
    row = int(nlp.idx_g["init"][0, 0])  # x_0 - x_hat0 (rows are ordered by stage)
    before = pyo.value(model.rows[row])
    model.set_values(v, nlp.parameters(np.array([1.5]), 0.0, problem.p_default))
    assert pyo.value(model.rows[row]) == pytest.approx(before - 1.5)


def test_shared_subexpressions_stay_shared():
    """120 Euler substeps per interval would be exponentially large as trees; lifted, they are not."""
    nlp = RelaxedNlp(formulations.build("lotka_volterra", n_intervals=2, substeps=120), solver=None)
    model = build_model(nlp)
    assert model.n_lifted > 0
    rng = np.random.default_rng(2)
    v, p = rng.uniform(0.2, 0.6, nlp.n_var), rng.uniform(0.2, 0.6, nlp.expressions["p"].numel())
    model.set_values(v, p)
    f_ref, g_ref = casadi_values(nlp, v, p)
    assert model.objective_value() == pytest.approx(f_ref, rel=1e-9)
    np.testing.assert_allclose(model.row_values(), g_ref, rtol=1e-9, atol=1e-12)


def test_every_supported_smooth_op_matches_casadi():
    x = ca.SX.sym("x", 3)
    a, b, c = x[0], x[1], x[2]  # a in (0.2, 0.8), b in (1.5, 2.5), c in (-0.8, 0.8)
    exprs = [
        a + b,
        a - b,
        a * b,
        a / b,
        -a,
        a**2,
        ca.sqrt(b),
        b**c,
        a**2.5,
        1 / b,
        2 * a,
        ca.exp(c),
        ca.log(b),
        ca.sin(c),
        ca.cos(c),
        ca.tan(c),
        ca.tanh(c),
        ca.sinh(c),
        ca.cosh(c),
        ca.fabs(c),
        ca.expm1(c),
        ca.log1p(a),
        ca.asinh(c),
        ca.acosh(b),
        ca.atanh(c),
        ca.asin(c),
        ca.acos(c),
        ca.atan(c),
        ca.hypot(a, c),
        ca.constpow(b, 3.0),
    ]
    fn = ca.Function("ops", [x], [ca.vertcat(*exprs)])
    m = pyo.ConcreteModel()
    m.x = pyo.Var(range(3))
    tr = translate(fn, [[m.x[i] for i in range(3)]])
    used = {name for name in tr.ops if name not in ("input", "output", "const")}
    assert used <= SUPPORTED_OPS
    assert {"sinh", "cosh", "tanh", "fabs", "atan", "hypot", "constpow", "pow", "inv"} <= used
    rng = np.random.default_rng(3)
    for _ in range(5):
        point = [rng.uniform(0.2, 0.8), rng.uniform(1.5, 2.5), rng.uniform(-0.8, 0.8)]
        for i, val in enumerate(point):
            m.x[i].set_value(val)
        ref = np.asarray(fn(point), float).reshape(-1)
        got = np.array([pyo.value(e) for e in tr.outputs[0]])
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda a, b: ca.floor(a), "floor"),
        (lambda a, b: ca.atan2(a, b), "atan2"),
        (lambda a, b: ca.fmod(a, b), "fmod"),
        (lambda a, b: ca.fmin(a, b), "fmin"),
    ],
)
def test_an_unsupported_op_is_a_solver_error_naming_it(make, name):
    x = ca.SX.sym("x", 2)
    fn = ca.Function("bad", [x], [make(x[0], x[1]) + x[0]])
    m = pyo.ConcreteModel()
    m.x = pyo.Var(range(2))
    with pytest.raises(SolverError, match=rf"'{name}'"):
        translate(fn, [[m.x[0], m.x[1]]])


def test_linearity_check():
    assert build_model(RelaxedNlp(linear_problem(), solver=None)).linear
    pm = build_model(RelaxedNlp(linear_problem(), solver=None))
    assert is_linear(pm) and is_linear(pm.model)
    pm = build_model(RelaxedNlp(toy_problem(), solver=None))
    assert not is_linear(pm) and not is_linear(pm.model)
    assert pm.describe_nonlinearity() == "nonlinear objective"


# --- scip: exactness by enumeration ------------------------------------------------------------


def toy_cost(w_up: np.ndarray, dt: float = 0.2) -> float:
    """The toy objective of a plan by hand (explicit Euler, as tests/test_solvers.py)."""
    x, cost = 0.0, 0.0
    for up in w_up:
        cost += dt * (x - 0.3) ** 2
        x += dt * (0.5 + up - (1 - up))
    return cost + 2 * x**2


@needs_scip
def test_scip_toy_is_the_best_of_all_64_plans():
    problem = toy_problem(n_intervals=6)
    sol = ScipSolver().compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "ok"
    values = {bits: toy_cost(np.array(bits)) for bits, _ in plans(6)}
    best = min(values.values())
    assert sol.objective == pytest.approx(best, rel=1e-6, abs=1e-8)
    assert values[tuple(sol.w[:, 0])] == pytest.approx(best, rel=1e-9)
    assert sol.relaxed_objective <= sol.objective + 1e-9
    assert np.all(sol.w.sum(axis=1) == 1.0)
    assert sol.extra["gap"] <= 1e-6 and sol.extra["nodes"] >= 0


@needs_scip
def test_scip_takes_the_smooth_ops_and_refuses_atan_at_compile_time():
    """abs, tanh, sinh, exp, log, sqrt and pow reach SCIP through Pyomo's writer; atan cannot."""
    problem = scalar_problem(
        lambda x: ca.fabs(x - 0.1) + 0.2 * ca.tanh(x) + 0.1 * ca.sinh(x) + ca.sqrt(x**2 + 0.01),
        lambda x: ca.exp(x) - ca.log(x + 1) + (x + 1) ** 1.5,
        x_lb=-0.6,
        x_ub=0.6,
        name="smooth",
    )
    sol = ScipSolver().compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "ok", sol.message
    best = min(scalar_cost(problem, np.array(bits)) for bits, _ in plans(6))
    assert sol.objective == pytest.approx(best, rel=1e-6)
    assert scalar_cost(problem, sol.w[:, 0]) == pytest.approx(best, rel=1e-9)
    with pytest.raises(SolverError, match="scip: the model of atan uses atan"):
        ScipSolver().compile(scalar_problem(lambda x: ca.atan(x), lambda x: x, name="atan"))


@needs_scip
def test_scip_single_nsb_robot_is_the_best_of_all_256_mode_sequences():
    problem, x0, t0, p = single_robot(8)
    sol = ScipSolver().compile(problem).solve(x0, t0, p)
    assert sol.status == "ok", sol.message
    nlp = RelaxedNlp(problem)
    values = {}
    for bits, w in plans(8):
        res = nlp.solve(x0, t0, p, w_lb=w, w_ub=w)
        assert res.status == "ok", res.return_status
        values[bits] = res.objective
    best = min(values.values())
    assert sol.objective == pytest.approx(best, rel=1e-5)
    assert values[tuple(sol.w[:, 0])] == pytest.approx(best, rel=1e-9)  # its plan is an argmin
    assert sol.relaxed_objective <= sol.objective * (1 + 1e-6)
    assert sol.x.shape == (9, 2) and np.allclose(sol.x[0], x0)


@needs_scip
def test_scip_lotka_volterra_is_the_best_of_all_1024_plans():
    problem = formulations.build("lotka_volterra", n_intervals=10, substeps=10)
    sol = ScipSolver().compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "ok", sol.message
    # fixing w leaves nothing free: the value of a plan is a simulation of the same discretisation
    phi = step_function(problem, "euler", 10)
    fishing = problem.mode_index("fishing")
    values = {}
    for bits, _ in plans(10):
        x, cost, feasible = problem.x0.copy(), 0.0, True
        for k, b in enumerate(bits):
            w = np.zeros(2)
            w[fishing], w[1 - fishing] = b, 1.0 - b
            x_next, q = phi(x, w, np.zeros(0), problem.p_default, k * problem.dt_s, problem.dt_s)
            x, cost = np.asarray(x_next, float).reshape(-1), cost + float(q)
            feasible &= bool(np.all(x >= problem.x_lb))
        values[bits] = cost if feasible else np.inf
    best = min(values.values())
    assert sol.objective == pytest.approx(best, rel=1e-5)
    assert values[tuple(sol.w[:, fishing])] == pytest.approx(best, rel=1e-9)
    # the enumeration agrees with the NLP evaluated with w fixed at the argmin
    argmin = min(values, key=values.get)
    a = np.array(argmin)
    w = np.zeros((10, 2))
    w[:, fishing], w[:, 1 - fishing] = a, 1 - a
    res = RelaxedNlp(problem, substeps=10).solve(problem.x0, 0.0, problem.p_default, w_lb=w, w_ub=w)
    assert res.objective == pytest.approx(best, rel=1e-9)


# --- highs: linear models ----------------------------------------------------------------------


def test_highs_equals_scip_equals_enumeration_on_a_linear_problem():
    problem = linear_problem()
    best = min(scalar_cost(problem, np.array(bits)) for bits, _ in plans(6))
    assert np.isfinite(best)
    solutions = {"highs": HighsSolver().compile(problem).solve(problem.x0, 0.0, problem.p_default)}
    if ScipSolver.available():
        solutions["scip"] = ScipSolver().compile(problem).solve(problem.x0, 0.0, problem.p_default)
    for name, sol in solutions.items():
        assert sol.status == "ok", (name, sol.message)
        assert sol.objective == pytest.approx(best, rel=1e-9, abs=1e-9), name
        assert scalar_cost(problem, sol.w[:, 0]) == pytest.approx(best, rel=1e-9, abs=1e-9), name
        assert sol.relaxed_objective == pytest.approx(best, rel=1e-6, abs=1e-9), name


def test_highs_solves_again_with_new_parameters_without_recompiling():
    problem = linear_problem()
    compiled = HighsSolver().compile(problem)
    first = compiled.solve(problem.x0, 0.0, problem.p_default)
    second = compiled.solve(np.array([0.2]), 0.2, problem.p_default)  # x0 is a Param
    assert first.status == second.status == "ok"
    assert second.x[0, 0] == pytest.approx(0.2)
    fresh = HighsSolver().compile(problem).solve(np.array([0.2]), 0.2, problem.p_default)
    assert second.objective == pytest.approx(fresh.objective, abs=1e-9)


@pytest.mark.parametrize(
    "problem",
    [
        lambda: formulations.build("nsb_static", n_intervals=4),
        lambda: formulations.build("lotka_volterra", n_intervals=5, substeps=2),
        toy_problem,
    ],
    ids=["nsb", "lotka_volterra", "toy"],
)
def test_highs_refuses_a_nonlinear_model_at_compile_time(problem):
    pr = problem()
    with pytest.raises(SolverError, match=rf"highs: the model of {pr.name} is not linear \(.*\); use scip"):
        HighsSolver().compile(pr)


# --- availability, options and status mapping -------------------------------------------------


def test_availability_says_why(monkeypatch):
    assert HighsSolver.available() is Availability.AVAILABLE
    monkeypatch.setitem(sys.modules, "pyscipopt", None)  # import pyscipopt now raises ImportError
    assert ScipSolver.available() is Availability.MISSING_PACKAGE
    with pytest.raises(SolverError, match="scip: not available"):
        ScipSolver().compile(toy_problem())


def test_bad_options_are_solver_errors():
    with pytest.raises(SolverError, match="gap"):
        ScipSolver(gap=-1.0)
    with pytest.raises(SolverError, match="time_limit_s"):
        ScipSolver(time_limit_s="soon")
    with pytest.raises(SolverError, match="unknown option"):
        HighsSolver(threads=4)
    assert ScipSolver(time_limit_s="5").options.time_limit_s == 5.0


@needs_scip
def test_scip_infeasible_instance_is_reported_infeasible():
    problem = toy_problem(hard_lower=2.0)
    sol = ScipSolver().compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "infeasible"
    assert np.isnan(sol.w).all()


@needs_scip
def test_scip_tiny_time_limit_is_a_status_not_a_crash():
    problem = formulations.build("lotka_volterra", n_intervals=10, substeps=10)
    sol = ScipSolver(time_limit_s=0.01).compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert sol.status in ("limit", "ok", "timeout"), sol.message
    if sol.status != "timeout":
        assert np.isin(sol.w, (0.0, 1.0)).all() and np.all(sol.w.sum(axis=1) == 1.0)
        assert sol.relaxed_objective <= sol.objective + 1e-9


@needs_scip
def test_scip_warm_started_resolve_equals_a_fresh_solve_and_runs_in_the_harness():
    problem = toy_problem()
    compiled = ScipSolver().compile(problem)
    compiled.solve(problem.x0, 0.0, problem.p_default)
    again = compiled.solve(np.array([0.2]), 0.2, problem.p_default)  # warm-started from the shifted plan
    fresh = ScipSolver(warm_start=False).compile(problem).solve(np.array([0.2]), 0.2, problem.p_default)
    assert again.status == fresh.status == "ok"
    assert again.objective == pytest.approx(fresh.objective, rel=1e-6, abs=1e-9)
    compiled.reset()
    traj = open_loop(problem, compiled)
    assert traj.step_status == ["ok"]
    assert toy_cost(traj.w[:, 0]) == pytest.approx(min(toy_cost(np.array(b)) for b, _ in plans(6)), rel=1e-9)
