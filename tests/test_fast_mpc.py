"""Fast MPC: per-agent decomposition, stage-wise NLP for fatrop, warm starts, presets,
compiled NLP functions, RTI, and the quality bar against the paper-faithful baseline.

Timings are never asserted here (they live in tests/benchmarks/test_bench_fast_mpc.py); these
tests check what the speed-ups must not change: the optimum, the plans, the closed loop.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formulations
import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import closed_loop
from formulations import Agent, ModeGroup, PathConstraint, Problem
from formulations.decompose import DecompositionError, additive_terms, decompose
from solvers.base import SolverError
from solvers.mpc.fast_mpc import MpcNlp
from solvers.transcription import jit
from solvers.transcription.nlp import RelaxedNlp
from tests_helpers import fixed_settings, toy_problem

NEAR_OBSTACLE_X = np.array([9.2, 9.6, 6.0, 10.8, 14.2, 9.0])
"""Robot 1 1.2 m from its obstacle at (10, 10.5) at t = 4.3 s: sensed, the plan must change."""


def two_lanes(coupling: float = 0.0, shared_target: bool = True) -> Problem:
    """Two 1-D agents x_i' = w_up - w_down (+ 0.2), cost (x_i - r)^2 with a target r shared by both
    (a parameter owned by no agent), soft floors x_i >= -1; ``coupling`` adds c (x_1 - x_2)^2."""
    x, w, t = ca.SX.sym("x", 2), ca.SX.sym("w", 4), ca.SX.sym("t")
    p = ca.SX.sym("p", 3)  # own offsets of agent 1 and 2, then the shared target
    target = p[2] if shared_target else 0.5
    cost = (x[0] - target - p[0]) ** 2 + 2 * (x[1] - target - p[1]) ** 2 + coupling * (x[0] - x[1]) ** 2
    up = [ca.vertcat(1.0, 0.0), ca.vertcat(-1.0, 0.0), ca.vertcat(0.0, 1.0), ca.vertcat(0.0, -1.0)]
    return Problem(
        name="lanes",
        scenario="two_lanes",
        x=x,
        w=w,
        t=t,
        p=p,
        mode_dynamics=up,
        drift=ca.vertcat(0.2, 0.2),
        mode_groups=[ModeGroup("a1", ("up", "down")), ModeGroup("a2", ("up", "down"))],
        state_names=["x1", "x2"],
        parameter_names=["off1", "off2", "target"],
        p_default=[0.1, -0.1, 0.4],
        x0=[0.0, 0.3],
        horizon_s=1.0,
        n_intervals=8,
        stage_cost=cost,
        terminal_cost=0.5 * cost,
        mode_costs=[0.01 * (1 + p[0] ** 2), ca.SX(0.0), ca.SX(0.0), 0.02 * ca.SX(1.0)],
        path_constraints=[
            PathConstraint("floor", ca.vertcat(x[0] + 1, x[1] + 1), soft=True, slack_weight=(10.0, 20.0))
        ],
        agents=[Agent("a1", (0,), 0, (0,)), Agent("a2", (1,), 1, (1,))],
        integrator="euler",
        plant_integrator="euler",
        plant_substeps=1,
        t_final_s=1.0,
    )


# --------------------------------------------------------------------------- decomposition
def test_additive_terms_split_sums_differences_and_constant_scaling():
    a, b, c = ca.SX.sym("a"), ca.SX.sym("b"), ca.SX.sym("c")
    expr = 0.5 * (a**2 + 2 * b) - (c * a) / 4 + 3
    terms = additive_terms(expr)
    assert len(terms) == 4  # a^2, b, c*a, and the constant, each with its factor
    f_sum = ca.Function("s", [a, b, c], [sum(terms)])
    f_ref = ca.Function("r", [a, b, c], [expr])
    rng = np.random.default_rng(0)
    for _ in range(20):
        v = rng.normal(size=3)
        assert float(f_sum(*v)) == pytest.approx(float(f_ref(*v)), rel=1e-14, abs=1e-14)
    assert len(additive_terms(a * b)) == 1  # a product of two variables is one term


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.floats(-20, 20), min_size=6, max_size=6),
    st.lists(st.floats(0, 1), min_size=6, max_size=6),
    st.floats(0, 12),
)
def test_paper_problem_splits_into_its_robots_exactly(x, w, t):
    """Dynamics rows, stage cost (with mode costs) and soft constraints of the three sub-problems,
    evaluated at the agents' parts of any point, are the problem's: nothing is lost or copied wrong."""
    problem = formulations.build("nsb_static")
    p = problem.environment.measure(4.3, NEAR_OBSTACLE_X, {})
    x, w = np.asarray(x), np.asarray(w)
    subs = decompose(problem)
    xdot = np.asarray(problem.xdot_function(x, w, problem.u_init, p, t)).ravel()
    cost = float(problem.stage_cost_function(x, problem.u_init, p, t)) + float(
        np.dot(np.asarray(problem.mode_cost_function(x, problem.u_init, p, t)).ravel(), w)
    )
    soft = np.asarray(problem.soft_constraint_function(x, problem.u_init, p, t)).ravel()
    total = 0.0
    for sub in subs:
        sp, xs, ws, ps = sub.problem, x[sub.states], w[sub.modes], p[sub.parameters]
        np.testing.assert_allclose(
            np.asarray(sp.xdot_function(xs, ws, sp.u_init, ps, t)).ravel(), xdot[sub.states], rtol=1e-12, atol=1e-12
        )
        total += float(sp.stage_cost_function(xs, sp.u_init, ps, t)) + float(
            np.dot(np.asarray(sp.mode_cost_function(xs, sp.u_init, ps, t)).ravel(), ws)
        )
        np.testing.assert_allclose(
            np.asarray(sp.soft_constraint_function(xs, sp.u_init, ps, t)).ravel(),
            soft[sub.soft_rows],
            rtol=1e-12,
            atol=1e-12,
        )
    assert total == pytest.approx(cost, rel=1e-12, abs=1e-12)


def test_sub_problems_use_the_problems_own_symbols_and_shared_parameters():
    problem = two_lanes()
    subs = decompose(problem)
    assert [s.agent.name for s in subs] == ["a1", "a2"]
    for sub in subs:
        # the sub-problem's states are the very SX symbols of the problem (no re-written copy)
        for j, i in enumerate(sub.states):
            assert ca.is_equal(sub.problem.x[j], problem.x[int(i)])
    assert [list(s.parameters) for s in subs] == [[0, 2], [1, 2]]  # own offset, then the shared target
    assert [list(s.soft_rows) for s in subs] == [[0], [1]]
    assert subs[1].problem.slack_weights.tolist() == [20.0]


def test_relaxed_optima_of_the_robots_sum_to_the_centralized_optimum():
    problem = formulations.build("nsb_static")
    p = problem.environment.measure(4.3, NEAR_OBSTACLE_X, {})
    options = {"ipopt": {"tol": 1e-10}}
    whole = RelaxedNlp(problem, solver_options=options).solve(NEAR_OBSTACLE_X, 4.3, p)
    parts = [
        (
            sub,
            RelaxedNlp(sub.problem, solver_options=options).solve(NEAR_OBSTACLE_X[sub.states], 4.3, p[sub.parameters]),
        )
        for sub in decompose(problem)
    ]
    assert whole.status == "ok" and all(res.status == "ok" for _, res in parts)
    assert sum(res.objective for _, res in parts) == pytest.approx(whole.objective, rel=1e-7)
    for sub, res in parts:
        np.testing.assert_allclose(res.x, whole.x[:, sub.states], atol=1e-5)


def test_a_coupling_term_keeps_the_problem_centralized_and_says_why():
    problem = two_lanes(coupling=1.0)
    with pytest.raises(DecompositionError, match="couple"):
        decompose(problem)
    mpc = MpcNlp(problem, fixed_settings(), decompose=True)
    assert not mpc.decomposed and "couple" in mpc.centralized_reason
    assert MpcNlp(two_lanes(), fixed_settings()).decomposed
    assert MpcNlp(toy_problem(), fixed_settings()).centralized_reason == "agents: no agents declared"


@pytest.mark.parametrize("nlp", ["ipopt", "fatrop"])
def test_decomposed_and_centralized_solves_agree(nlp):
    problem = two_lanes()
    p = problem.p_default
    split = MpcNlp(problem, fixed_settings(nlp=nlp), decompose=True).solve(problem.x0, 0.0, p)
    whole = MpcNlp(problem, fixed_settings(nlp=nlp), decompose=False).solve(problem.x0, 0.0, p)
    assert split.status == whole.status == "ok"
    assert split.objective == pytest.approx(whole.objective, rel=1e-6)
    np.testing.assert_allclose(split.x, whole.x, atol=1e-5)
    np.testing.assert_allclose(split.w, whole.w, atol=1e-4)


# --------------------------------------------------------------------------- the stage-wise NLP
def test_fatrop_finds_the_stages_and_the_ipopt_optimum():
    problem = formulations.build("nsb_static")
    sub = decompose(problem)[0]
    p = problem.environment.measure(4.3, NEAR_OBSTACLE_X, {})[sub.parameters]
    x0 = NEAR_OBSTACLE_X[sub.states]
    nlp = RelaxedNlp(sub.problem, solver="fatrop")
    res = nlp.solve(x0, 4.3, p)
    stats = nlp.last_stats
    n = problem.n_intervals
    assert stats["N"] == n and list(stats["nx"]) == [2] * (n + 1)
    assert list(stats["nu"]) == [3] * n + [1]  # slack and two modes per interval; the last node's slack
    reference = RelaxedNlp(sub.problem, solver_options={"ipopt": {"tol": 1e-10}}).solve(x0, 4.3, p)
    assert res.status == "ok" and res.return_status == "Solve_Succeeded"
    assert res.objective == pytest.approx(reference.objective, rel=1e-6)


def test_fatrop_refuses_an_nlp_that_is_not_stage_wise_with_a_clear_error():
    """A hard constraint on the controls at the last node couples stages N-1 and N: fatrop cannot
    take it, and says so (Ipopt can)."""
    u = ca.SX.sym("u")
    base = toy_problem()
    problem = base.with_changes(
        u=u,
        control_names=["u"],
        u_lb=-1.0,
        u_ub=1.0,
        u_init=0.0,
        drift=ca.SX(0.5) + u,
        path_constraints=[PathConstraint("c", 1 - base.x * u)],
    )
    with pytest.raises(SolverError, match="not stage-wise.*nlp=ipopt"):
        MpcNlp(problem, fixed_settings())
    ipopt = MpcNlp(problem, fixed_settings(nlp="ipopt"))
    assert ipopt.solve(problem.x0, 0.0, problem.p_default).status == "ok"
    assert ipopt.parts[0].fallback is None  # no fallback to a fatrop that cannot take the NLP


def test_constraint_rows_are_grouped_by_stage():
    nlp = RelaxedNlp(two_lanes(), solver=None)
    n = nlp.problem.n_intervals
    rows = nlp.idx_g
    assert rows["dyn"].shape == (n, 2) and rows["sos1"].shape == (n, 2) and rows["soft"].shape == (n + 1, 2)
    assert rows["dyn"][0, 0] == 0  # fatrop: the first row closes the first gap
    for k in range(n - 1):  # then node k's path rows, before the next interval's gap
        assert rows["dyn"][k].max() < rows["init" if k == 0 else "soft"][0 if k == 0 else k].min()
        assert rows["sos1"][k].max() < rows["dyn"][k + 1].min()
    every = np.concatenate([r.ravel() for r in rows.values()])
    assert sorted(every.tolist()) == list(range(nlp.lbg.size))


def test_shifted_duals_move_each_row_block_one_interval():
    nlp = RelaxedNlp(two_lanes(), solver=None)
    lam_x = np.arange(nlp.n_var, dtype=float)
    lam_g = np.arange(nlp.lbg.size, dtype=float)
    sx, sg = nlp.shift_duals(lam_x, lam_g)
    np.testing.assert_array_equal(sx, nlp.shift(lam_x))
    for key in ("dyn", "soft", "sos1"):
        idx = nlp.idx_g[key]
        np.testing.assert_array_equal(sg[idx[:-1]], lam_g[idx[1:]])
        np.testing.assert_array_equal(sg[idx[-1]], lam_g[idx[-1]])
    np.testing.assert_array_equal(sg[nlp.idx_g["init"]], lam_g[nlp.idx_g["init"]])


def test_rollout_guess_satisfies_the_dynamics():
    problem = formulations.build("nsb_static")
    nlp = RelaxedNlp(problem, solver=None)
    p = problem.environment.measure(4.3, NEAR_OBSTACLE_X, {})
    guess = nlp.rollout_guess(NEAR_OBSTACLE_X, 4.3, p)
    g = np.asarray(
        ca.Function("g", [nlp.expressions["x"], nlp.expressions["p"]], [nlp.expressions["g"]])(
            guess, nlp.parameters(NEAR_OBSTACLE_X, 4.3, p)
        )
    ).ravel()
    assert np.abs(g[nlp.idx_g["dyn"]]).max() < 1e-12
    assert (g[nlp.idx_g["soft"]] >= -1e-12).all()  # slacks at their smallest feasible value
    assert np.abs(g[nlp.idx_g["init"]]).max() == 0.0


def test_simulated_warm_start_keeps_the_plan_and_satisfies_the_dynamics_from_the_measured_state():
    """``warm_start=simulate``: the shifted solution's modes and controls kept, its states simulated
    from the measured state (the dynamics rows hold), its slacks raised where they became too small."""
    problem = formulations.build("nsb_static")
    nlp = RelaxedNlp(problem, solver="ipopt")
    p = problem.environment.measure(4.3, NEAR_OBSTACLE_X, {})
    last = nlp.solve(NEAR_OBSTACLE_X, 4.3, p, guess=nlp.rollout_guess(NEAR_OBSTACLE_X, 4.3, p))
    measured = NEAR_OBSTACLE_X + 0.05  # the plant applied rounded modes: off the prediction
    shifted = nlp.shift(last.primal)
    guess = nlp.simulate(shifted.copy(), measured, 4.35, p)
    for idx in (nlp.idx_w, nlp.idx_u):
        np.testing.assert_array_equal(guess[idx], shifted[idx])
    assert (guess[nlp.idx_s] >= shifted[nlp.idx_s]).all()
    g = np.asarray(
        ca.Function("g", [nlp.expressions["x"], nlp.expressions["p"]], [nlp.expressions["g"]])(
            guess, nlp.parameters(measured, 4.35, p)
        )
    ).ravel()
    assert np.abs(g[nlp.idx_g["dyn"]]).max() < 1e-12
    assert np.abs(g[nlp.idx_g["init"]]).max() == 0.0
    assert (g[nlp.idx_g["soft"]] >= -1e-12).all()
    shifted[nlp.idx_x[0]] = measured  # what warm_start=shift starts from: dynamics broken at interval 0
    g_shift = np.asarray(
        ca.Function("g", [nlp.expressions["x"], nlp.expressions["p"]], [nlp.expressions["g"]])(
            shifted, nlp.parameters(measured, 4.35, p)
        )
    ).ravel()
    assert np.abs(g_shift[nlp.idx_g["dyn"]]).max() > 1e-3


# --------------------------------------------------------------------------- statuses and options
def test_fatrop_statuses_read_like_ipopts():
    limited = solvers.get("sur")(nlp="fatrop", nlp_fallback=False, max_iter=1).compile(formulations.build("nsb_static"))
    sol = limited.solve(
        NEAR_OBSTACLE_X, 4.3, formulations.build("nsb_static").environment.measure(4.3, NEAR_OBSTACLE_X, {})
    )
    assert sol.status == "limit" and "Maximum_Iterations_Exceeded" in sol.message and "robot1" in sol.message
    infeasible = toy_problem(hard_lower=2.0)
    assert (
        solvers.get("sur")(nlp="fatrop", nlp_fallback=False)
        .compile(infeasible)
        .solve(infeasible.x0, 0.0, infeasible.p_default)
        .status
        == "infeasible"
    )


def test_presets_fill_only_the_options_not_given():
    paper = solvers.get("sur")(preset="paper")
    assert (paper.options.nlp, paper.options.decompose, paper.options.warm_start, paper.options.mu_init) == (
        "ipopt",
        False,
        "previous",
        0.0,
    )
    assert paper.options.nlp_fallback is False  # the baseline: no second solver
    assert json.loads(paper.options_json()) == {"preset": "paper"}  # the results row names the preset
    mixed = solvers.get("sur")(preset="paper", nlp="fatrop", warm_start="shift")
    assert (mixed.options.nlp, mixed.options.warm_start, mixed.options.decompose) == ("fatrop", "shift", False)
    assert json.loads(mixed.options_json()) == {"preset": "paper", "nlp": "fatrop", "warm_start": "shift"}
    assert json.loads(solvers.get("sur")(rti=True).options_json()) == {"rti": True}
    fast = solvers.get("sur")()
    assert (fast.options.nlp, fast.options.decompose, fast.options.warm_start) == ("auto", True, "auto")
    assert fast.options.nlp_fallback is True
    assert fast.options_json() == "{}"
    with pytest.raises(SolverError, match="preset"):
        solvers.get("sur")(preset="turbo")
    for bad in ({"nlp": "snopt"}, {"mu_init": 2.0}, {"warm_tol": -1.0}, {"cold_start": "lukewarm"}, {"qpsol": "x"}):
        with pytest.raises(SolverError, match=next(iter(bad))):
            solvers.get("sur")(**bad)


def test_solve_checks_inputs_before_splitting():
    problem = formulations.build("nsb_static")
    compiled = solvers.get("sur")().compile(problem)
    p = problem.p_default.copy()
    p[7] = np.nan
    with pytest.raises(formulations.ProblemError, match="^p: contains NaN"):
        compiled.solve(problem.x0, 0.0, p)
    with pytest.raises(formulations.ProblemError, match="^x0: expected shape"):
        compiled.solve(problem.x0[:4], 0.0, problem.p_default)
    with pytest.raises(formulations.ProblemError, match="^t0_s"):
        compiled.solve(problem.x0, float("nan"), problem.p_default)


def test_reset_forgets_the_warm_start():
    problem = formulations.build("nsb_static", t_final_s=0.5)
    compiled = solvers.get("sur")().compile(problem)
    first = closed_loop(problem, compiled)
    again = closed_loop(problem, compiled)  # closed_loop calls reset(): the same run again
    np.testing.assert_array_equal(first.w, again.w)
    np.testing.assert_allclose(first.x, again.x, atol=0)


# --------------------------------------------------------------------------- compiled NLP functions
def test_jit_builds_once_caches_and_matches_the_interpreted_solver(tmp_path, monkeypatch):
    if jit.c_compiler() is None:
        pytest.skip("no C compiler here")
    monkeypatch.setenv("MIOCP_BENCH_CACHE", str(tmp_path))
    problem = toy_problem()
    reference = solvers.get("sur")().compile(problem).solve(problem.x0, 0.0, problem.p_default)
    compiled = solvers.get("sur")(jit=True).compile(problem)
    assert compiled.mpc.jit_compiled
    libraries = sorted(tmp_path.glob("*.so"))
    assert len(libraries) == 1
    built = libraries[0].stat().st_mtime_ns
    again = solvers.get("sur")(jit=True).compile(problem)  # loaded from the cache, not rebuilt
    assert again.mpc.jit_compiled and sorted(tmp_path.glob("*.so")) == libraries
    assert libraries[0].stat().st_mtime_ns == built
    for c in (compiled, again):
        sol = c.solve(problem.x0, 0.0, problem.p_default)
        np.testing.assert_array_equal(sol.w, reference.w)
        assert sol.relaxed_objective == pytest.approx(reference.relaxed_objective, rel=1e-9)


def test_jit_without_a_compiler_warns_and_stays_interpreted(tmp_path, monkeypatch):
    monkeypatch.setenv("MIOCP_BENCH_CACHE", str(tmp_path))
    monkeypatch.setattr(jit, "c_compiler", lambda: None)
    problem = toy_problem()
    with pytest.warns(jit.JitWarning, match="no C compiler"):
        compiled = solvers.get("sur")(jit=True).compile(problem)
    assert not compiled.mpc.jit_compiled and not list(tmp_path.iterdir())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compiled.solve(problem.x0, 0.0, problem.p_default).status == "ok"


def test_a_failing_compiler_warns_and_stays_interpreted(tmp_path, monkeypatch):
    monkeypatch.setenv("MIOCP_BENCH_CACHE", str(tmp_path))
    monkeypatch.setattr(jit, "c_compiler", lambda: "/bin/false")
    problem = toy_problem()
    with pytest.warns(jit.JitWarning, match="compiling the NLP functions failed"):
        compiled = solvers.get("sur")(jit=True).compile(problem)
    assert not compiled.mpc.jit_compiled
    assert compiled.solve(problem.x0, 0.0, problem.p_default).status == "ok"


def test_a_damaged_library_in_the_cache_warns_and_stays_interpreted(tmp_path, monkeypatch):
    if jit.c_compiler() is None:
        pytest.skip("no C compiler here")
    monkeypatch.setenv("MIOCP_BENCH_CACHE", str(tmp_path))
    problem = toy_problem()
    assert solvers.get("sur")(jit="on").compile(problem).mpc.jit_compiled
    (library,) = tmp_path.glob("*.so")
    library.write_bytes(b"not a shared library")
    with pytest.warns(jit.JitWarning, match="does not load"):
        compiled = solvers.get("sur")(jit="on").compile(problem)
    assert not compiled.mpc.jit_compiled
    assert compiled.solve(problem.x0, 0.0, problem.p_default).status == "ok"


def test_jit_auto_compiles_small_nlps_and_gives_the_interpreted_numbers(tmp_path, monkeypatch):
    """The default ``jit=auto``: both agents of a decomposed problem are built in one go (their
    code differs: two libraries), loaded, and give the interpreted solver's closed loop."""
    if jit.c_compiler() is None:
        pytest.skip("no C compiler here")
    monkeypatch.setenv("MIOCP_BENCH_CACHE", str(tmp_path))
    monkeypatch.delenv(jit.ENV, raising=False)
    problem = two_lanes()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        compiled = solvers.get("sur")().compile(problem)
    assert compiled.mpc.decomposed and compiled.mpc.jit_compiled and compiled.mpc.jit_note == ""
    assert len(list(tmp_path.glob("*.so"))) == 2
    interpreted = solvers.get("sur")(jit="off").compile(problem)
    assert not interpreted.mpc.jit_compiled and interpreted.mpc.jit_note == "jit=off"
    a, b = closed_loop(problem, compiled), closed_loop(problem, interpreted)
    np.testing.assert_array_equal(a.w, b.w)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)


def test_jit_auto_stays_interpreted_for_big_nlps_without_a_compiler_or_when_told(tmp_path, monkeypatch):
    """auto never warns: it declines big NLPs (instruction count), a machine without a compiler and
    $MIOCP_BENCH_JIT=off, and says why in ``jit_note``; nothing is written to the cache."""
    monkeypatch.setenv("MIOCP_BENCH_CACHE", str(tmp_path))
    monkeypatch.delenv(jit.ENV, raising=False)
    problem = toy_problem()
    cases = [("AUTO_MAX_INSTRUCTIONS", 10, "instructions > 10"), ("c_compiler", lambda: None, "no C compiler")]
    for name, value, reason in cases:
        with monkeypatch.context() as m, warnings.catch_warnings():
            m.setattr(jit, name, value)
            warnings.simplefilter("error")
            compiled = solvers.get("sur")().compile(problem)
        assert not compiled.mpc.jit_compiled and reason in compiled.mpc.jit_note
    monkeypatch.setenv(jit.ENV, "off")
    compiled = solvers.get("sur")().compile(problem)
    assert not compiled.mpc.jit_compiled and "MIOCP_BENCH_JIT=off" in compiled.mpc.jit_note
    assert not list(tmp_path.iterdir())
    assert compiled.solve(problem.x0, 0.0, problem.p_default).status == "ok"


def test_jit_option_words():
    assert [solvers.get("sur")(jit=v).options.jit for v in (True, False, "auto", "on", "false")] == [
        "on",
        "off",
        "auto",
        "on",
        "off",
    ]
    assert json.loads(solvers.get("sur")(jit="true").options_json()) == {"jit": "on"}
    name, options = solvers.parse_spec("sur[jit=off]")
    assert solvers.get(name)(**options).options.jit == "off"
    with pytest.raises(SolverError, match="jit must be one of auto, on, off"):
        solvers.get("sur")(jit="sometimes")


# --------------------------------------------------------------------------- per-call overhead
def test_buffered_call_gives_the_bits_of_a_plain_nlpsol_call():
    """RelaxedNlp.solve goes through CasADi's FunctionBuffer; a plain ``solver(**args)`` call with
    the same inputs gives the same numbers to the last bit, and the stats of that solve."""
    problem = formulations.build("nsb_static")
    sub = decompose(problem)[1]
    p = problem.environment.measure(4.3, NEAR_OBSTACLE_X, {})[sub.parameters]
    x0 = NEAR_OBSTACLE_X[sub.states]
    nlp = RelaxedNlp(sub.problem, solver="fatrop")
    for guess in (nlp.rollout_guess(x0, 4.3, p), nlp.initial_guess(x0)):  # the second overwrites the first's inputs
        res = nlp.solve(x0, 4.3, p, guess=guess)
        plain = nlp.solver(x0=guess, p=nlp.parameters(x0, 4.3, p), lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
        np.testing.assert_array_equal(res.primal, np.asarray(plain["x"]).ravel())
        np.testing.assert_array_equal(res.lam_g, np.asarray(plain["lam_g"]).ravel())
        assert res.objective == float(plain["f"])
        assert res.iterations == nlp.solver.stats()["iter_count"] == nlp.last_stats["iter_count"] > 3


# --------------------------------------------------------------------------- the cold race
def _result(status: str, objective: float, iterations: int, solver: str = ""):
    from solvers.transcription.nlp import NlpResult

    z = np.zeros(1)
    return NlpResult(status, status, z, z, z, z, objective, iterations, 0.0, z, z, z, solver=solver)


def test_a_samples_solver_names_each_nlp_solver_of_its_agents_once_in_agent_order():
    from solvers.transcription.nlp import NlpResult

    z = np.zeros((1, 1))
    parts = [_result("ok", 1.0, 3, solver) for solver in ("fatrop", "ipopt", "fatrop")]
    assert NlpResult.assembled("ok", "", (z, z, z), 3.0, 9, parts).solver == "fatrop+ipopt"
    assert NlpResult.assembled("ok", "", (z, z, z), 1.0, 3, parts[:1]).solver == "fatrop"


@pytest.mark.parametrize(
    "cold, finished, expect, finishes",
    [
        (("ok", 0.9), None, "cold", False),  # the usual case: the obstacle appeared, cold wins
        (("ok", 1.1), ("ok", 1.0), "finished", True),  # the stopped iterate was better: finished, kept
        (("ok", 1.1), ("ok", 1.2), "cold", True),  # finished but worse than the cold optimum
        (("error", 0.5), ("ok", 1.0), "finished", True),  # a failed cold start never wins
        (("error", 0.5), ("limit", 0.9), "finished", True),  # nothing converged: the least severe, then the lowest
    ],
)
def test_the_race_keeps_the_better_of_cold_and_finished_warm_solves(monkeypatch, cold, finished, expect, finishes):
    """WarmStartedNlp._race's policy on synthetic solves (stopped warm solve: limit, objective 1.0,
    16 iterations); iterations count every solve of the sample."""
    from solvers.mpc.fast_mpc import WarmStartedNlp

    part = WarmStartedNlp(toy_problem(), fixed_settings())
    stopped = _result("limit", 1.0, 16)
    results = {
        "cold": _result(cold[0], cold[1], 11),
        "finished": _result(*finished, 4) if finished else None,
        "stopped": stopped,
    }
    calls = []
    monkeypatch.setattr(part, "_solve_cold", lambda *a, **k: results["cold"])
    monkeypatch.setattr(part, "_solve_warm", lambda *a, **k: calls.append(k) or results["finished"])
    best = part._race(np.zeros(1), 0.0, np.zeros(0), stopped)
    assert best is results[expect]
    assert bool(calls) == finishes and all(c.get("shift") is False for c in calls)
    assert best.iterations == 16 + 11 + (4 if finishes else 0)


# --------------------------------------------------------------------------- closed loop
def _short_run(spec: str, t0_s: float = 4.1, t_final_s: float = 0.8):
    """From t = 4.1 s, robots 0.15 m behind their references, for 0.8 s: robot 1 meets its obstacle."""
    refs = np.array([[1.0, 1.0], [-4.0, 1.0], [1.0, -4.0]]) + 1.9 * t0_s
    problem = formulations.build("nsb_static", t_final_s=t_final_s).with_changes(x0=(refs - 0.15).reshape(-1))
    name, options = solvers.parse_spec(spec)
    return problem, closed_loop(problem, solvers.get(name)(**options).compile(problem), t0_s=t0_s)


@pytest.mark.parametrize(
    "spec",
    [
        "sur[decompose=false,warm_tol=0]",
        "sur[nlp=ipopt,warm_tol=0]",
        "sur[warm_start=none]",
        "sur[preset=paper]",
        "sur[preset=paper,warm_start=shift]",
    ],
)
def test_converged_variants_apply_the_same_modes(spec):
    """Decomposition, solver, warm start: none changes the plan when every solve meets tol = 1e-8
    (the default's looser warm_tol is a trade-off of its own, checked by the quality test below)."""
    problem, reference = _short_run("sur[warm_tol=0]")
    _, run = _short_run(spec)
    assert (reference.p[:, 4] == 1).any()  # the obstacle is sensed: the plan changes during the run
    assert all(s == "ok" for s in run.step_status)
    np.testing.assert_array_equal(run.w, reference.w)
    np.testing.assert_allclose(run.x, reference.x, atol=1e-9)


def test_warm_starts_need_fewer_iterations_than_cold_ones():
    _, shift = _short_run("sur")
    _, cold = _short_run("sur[warm_start=none]")
    per_step = {
        name: [s["nlp_iterations"] for s in run.extra["steps"][1:]] for name, run in (("shift", shift), ("cold", cold))
    }
    assert sum(per_step["shift"]) < sum(per_step["cold"]) / 2


def test_rti_takes_one_step_per_agent_after_the_first_sample():
    _, run = _short_run("sur[rti=true]")
    iterations = [s["nlp_iterations"] for s in run.extra["steps"]]
    assert iterations[0] > 3 and set(iterations[1:]) == {3}  # a converged start, then one QP per robot
    assert [s["nlp"] for s in run.extra["steps"]] == ["fatrop"] + ["rti"] * (len(iterations) - 1)


def test_rti_runs_where_the_objective_hessian_is_not_diagonal():
    """Egerstedt's stage cost, integrated by RK4 over an interval, couples the states and modes of the
    interval: the Gauss-Newton Hessian has off-diagonal entries, which
    sqpmethod takes only as a whole symmetric matrix (an upper triangle failed at compile time)."""
    problem = formulations.build("egerstedt", n_intervals=20)
    rti = closed_loop(problem, solvers.get("sur")(rti=True).compile(problem), t_final_s=10 * problem.dt_s)
    exact = closed_loop(problem, solvers.get("sur")().compile(problem), t_final_s=10 * problem.dt_s)
    assert set(rti.step_status) == {"ok"}
    assert metrics(problem, rti)["cost"] == pytest.approx(metrics(problem, exact)["cost"], rel=1e-3)


@pytest.mark.parametrize("scenario", ["nsb_static", "nsb_dynamic"])
def test_fast_mpc_keeps_the_quality_of_the_paper_faithful_baseline(scenario):
    """The fast configurations' quality bar, on full closed-loop runs: the default ``sur`` and its RTI variant cost
    within 1% of the baseline (one centralized NLP, Ipopt defaults, unshifted warm start) and have
    no more switches and no larger max_violation."""
    problem = formulations.build(scenario)
    baseline = metrics(problem, closed_loop(problem, solvers.get("sur")(preset="paper").compile(problem)))
    for options in ({}, {"rti": True}):
        row = metrics(problem, closed_loop(problem, solvers.get("sur")(**options).compile(problem)))
        assert row["cost"] <= 1.01 * baseline["cost"], (options, row["cost"], baseline["cost"])
        assert row["switches"] <= baseline["switches"], options
        assert row["max_violation"] <= baseline["max_violation"] + 1e-9, options


# --------------------------------------------------------------------------- the scaling tool
def test_scaling_tool_writes_table_csv_and_figure(tmp_path):
    from tools import scaling

    assert scaling.growth_exponent(np.array([3.0, 10.0, 30.0]), np.array([1.5, 5.0, 15.0])) == pytest.approx(1.0)
    assert (
        scaling.main(
            [
                "--out",
                str(tmp_path),
                "--robots",
                "1,2",
                "--horizons",
                "8",
                "--t-final",
                "0.1",
                "--configs",
                "serial,interpreted,paper",
                "--paper-up-to",
                "2",
            ]
        )
        == 0
    )
    frame = __import__("pandas").read_csv(tmp_path / "fast_mpc_scaling.csv")
    assert sorted(zip(frame["config"], frame["robots"], frame["N"])) == [
        ("interpreted", 1, 60),
        ("interpreted", 2, 60),
        ("interpreted", 3, 8),
        ("paper", 1, 60),
        ("paper", 2, 60),
        ("serial", 1, 60),
        ("serial", 2, 60),
        ("serial", 3, 8),
    ]
    assert frame["same_as_interpreted"].all()  # the interpreted run against itself, and the others' plans
    assert (frame["status"] == "ok").all() and (frame["n_steps"] == 2).all()
    assert (tmp_path / "fast_mpc_scaling.svg").read_text().lstrip().startswith("<?xml")
    assert (tmp_path / "fast_mpc_scaling.png").stat().st_size > 1000
    assert "| config | robots | N |" in (tmp_path / "fast_mpc_scaling.md").read_text()
    with pytest.raises(SystemExit):
        scaling.main(["--configs", "warp"])


def test_fatrop_ignores_initial_multipliers_so_its_warm_start_passes_none():
    """CasADi's fatrop interface hands fatrop the primal guess only (fatrop estimates the
    multipliers itself): a warm solve from the shifted last solution gives the same bits with its
    multipliers, with random ones and with none. Were that to change in a CasADi release, fatrop's
    warm start should pass the duals again (NlpSettings.pass_duals)."""
    from solvers.mpc.fast_mpc import WarmStartedNlp, solver_options

    problem = formulations.build("nsb_static", t_final_s=0.5)
    sub = MpcNlp(problem, fixed_settings()).subproblems[0]
    part = WarmStartedNlp(sub.problem, fixed_settings())
    assert not part.settings.pass_duals and replace(part.settings, nlp="ipopt").pass_duals
    p = sub.local_parameters(problem.p_default)
    first = part.solve_cold(part.nlp.problem.x0, 0.0, p)
    nlp = part.nlp
    nlp.solver = nlp.create_solver("fatrop", solver_options(part.settings, "warm"))
    guess = nlp.shift(first.primal)
    lam_x, lam_g = nlp.shift_duals(first.lam_x, first.lam_g)
    rng = np.random.default_rng(0)
    runs = [
        nlp.solve(first.x[1], problem.dt_s, p, guess=guess.copy(), lam_x=lx, lam_g=lg)
        for lx, lg in [(lam_x, lam_g), (rng.normal(size=lam_x.size), rng.normal(size=lam_g.size)), (None, None)]
    ]
    for other in runs[1:]:
        np.testing.assert_array_equal(other.primal, runs[0].primal)
        np.testing.assert_array_equal(other.lam_g, runs[0].lam_g)
        assert other.iterations == runs[0].iterations
