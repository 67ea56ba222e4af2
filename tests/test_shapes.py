"""Agents of one shape: sub-problems that differ only in numbers share one NLP code, and compute the same."""

from __future__ import annotations

import functools
import os
import tempfile
import warnings
from pathlib import Path
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formulations
import solvers
from benchmark.run.simulate import closed_loop
from formulations import Agent, ModeGroup, PathConstraint, Problem
from formulations.decompose import decompose
from formulations.shapes import lift_numbers, share_shapes
from solvers.transcription import jit
from solvers.transcription.nlp import RelaxedNlp
from tests_helpers import toy_problem


def fleet(targets=(0.7, -0.4, 1.3), slack_weights=None, odd_one: bool = False, rate: float = 0.1) -> Problem:
    """n 1-D agents x_i' = w_up - w_down, cost (x_i - r_i - rate t)^2 with each agent's target r_i a
    number in its expressions (not a parameter), soft floors x_i >= -1; ``odd_one`` gives the last
    agent a sin in its cost (another structure)."""
    n = len(targets)
    x, w, t = ca.SX.sym("x", n), ca.SX.sym("w", 2 * n), ca.SX.sym("t")
    terms = [(x[i] - r - rate * t) ** 2 for i, r in enumerate(targets)]
    if odd_one:
        terms[-1] = ca.sin(x[n - 1] - targets[-1]) ** 2
    fields = []
    for i in range(n):
        for sign in (1.0, -1.0):
            f = ca.SX.zeros(n)
            f[i] = sign
            fields.append(f)
    weights = slack_weights or (10.0,) * n
    return Problem(
        name="fleet",
        scenario="fleet",
        x=x,
        w=w,
        t=t,
        mode_dynamics=fields,
        mode_groups=[ModeGroup(f"a{i}", ("up", "down")) for i in range(n)],
        state_names=[f"x{i}" for i in range(n)],
        x0=[0.0] * n,
        horizon_s=1.0,
        n_intervals=8,
        stage_cost=sum(terms, ca.SX(0.0)),
        mode_costs=[0.01 * ca.SX(1.0) if j % 2 == 0 else ca.SX(0.0) for j in range(2 * n)],
        path_constraints=[
            PathConstraint("floor", ca.vertcat(*[x[i] + 1 for i in range(n)]), soft=True, slack_weight=weights)
        ],
        agents=[Agent(f"a{i}", (i,), i) for i in range(n)],
        integrator="euler",
        plant_integrator="euler",
        plant_substeps=1,
        t_final_s=1.0,
    )


def _functions(sub):
    pr = sub.problem
    return pr.xdot_function, pr.stage_cost_function, pr.mode_cost_function, pr.soft_constraint_function


@settings(max_examples=30, deadline=None)
@given(st.floats(-5, 5), st.floats(0, 1), st.floats(0, 12), st.floats(-3, 3))
def test_lifted_numbers_give_the_same_values_to_the_bit(x, w, t, shift):
    """Dynamics, stage cost, mode costs and soft rows of each agent, evaluated with its lifted
    numbers as parameters, are the ones of its sub-problem with the numbers in place."""
    for problem in (fleet(), formulations.build("nsb_static")):
        plain = decompose(problem)
        shaped = share_shapes(plain)
        p = np.asarray(problem.p_default, float) + shift
        for a, b in zip(plain, shaped):
            pa = a.problem
            xs, ws, us = np.full(pa.nx, x), np.full(pa.nw, w), pa.u_init
            for fa, fb in zip(_functions(a), _functions(b)):
                if fa is pa.xdot_function:
                    va, vb = fa(xs, ws, us, a.local_parameters(p), t), fb(xs, ws, us, b.local_parameters(p), t)
                else:
                    va, vb = fa(xs, us, a.local_parameters(p), t), fb(xs, us, b.local_parameters(p), t)
                np.testing.assert_array_equal(np.asarray(va), np.asarray(vb))


def test_agents_that_differ_only_in_numbers_share_a_shape_and_the_numbers_become_parameters():
    subs = share_shapes(decompose(fleet()))
    assert [s.shape for s in subs] == [0, 0, 0]
    assert [s.constants.tolist() for s in subs] == [[0.7], [-0.4], [1.3]]
    assert [s.problem.np_ for s in subs] == [1, 1, 1]
    assert subs[1].problem.parameter_names == ["a1_constant0"]
    np.testing.assert_array_equal(subs[2].local_parameters(np.zeros(0)), [1.3])
    # the paper's three robots differ in their reference offsets only: one shape
    assert len({s.shape for s in share_shapes(decompose(formulations.build("nsb_static")))}) == 1


def test_another_structure_or_another_slack_weight_is_another_shape():
    assert [s.shape for s in share_shapes(decompose(fleet(odd_one=True)))] == [0, 0, 1]
    subs = share_shapes(decompose(fleet(slack_weights=(10.0, 10.0, 20.0))))
    assert [s.shape for s in subs] == [0, 0, 1]
    assert subs[2].constants.size == 0  # alone in its shape: its numbers stay in place


def _code(sub) -> str:
    solver = RelaxedNlp(sub.problem, solver="fatrop").solver
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            solver.generate_dependencies("nlp.c")
            return Path("nlp.c").read_text()
        finally:
            os.chdir(cwd)


def test_robots_of_one_shape_generate_the_same_nlp_code():
    """The crossing's robots 1 and 2 (lanes at y = 2 and 4 m): different C before, the same after;
    robot 0's lane at y = 0 simplified ``0 - y`` away, so it keeps a shape of its own."""
    problem = formulations.build("nsb_crossing_3", n_intervals=10, horizon_s=0.5)
    plain = decompose(problem)
    shaped = share_shapes(plain)
    assert shaped[1].shape == shaped[2].shape != shaped[0].shape
    assert _code(plain[1]) != _code(plain[2])
    assert _code(shaped[1]) == _code(shaped[2])


def test_one_library_per_shape_and_the_interpreted_closed_loop(tmp_path, monkeypatch):
    """jit: three agents of one shape are built into one library, loaded by all three, and the
    closed loop is the interpreted one."""
    if jit.c_compiler() is None:
        pytest.skip("no C compiler here")
    monkeypatch.setenv("MIOCP_BENCH_CACHE", str(tmp_path))
    problem = fleet()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        compiled = solvers.get("sur")(jit="on").compile(problem)
    assert compiled.mpc.jit_compiled and len(list(tmp_path.glob("*.so"))) == 1
    interpreted = solvers.get("sur")(jit="off").compile(problem)
    a, b = closed_loop(problem, compiled), closed_loop(problem, interpreted)
    np.testing.assert_array_equal(a.w, b.w)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)


def test_agents_sharing_one_agents_solvers_give_the_closed_loop_of_their_own_solvers(monkeypatch):
    """The paper's three robots are one shape: robots 2 and 3 solve with robot 1's solvers, each from
    its own warm start, through obstacle encounters (cold races): the same bits as three NLPs."""
    from solvers.mpc import fast_mpc

    problem = formulations.build("nsb_static", t_final_s=6.0)
    compiled = solvers.get("sur")(workers=1).compile(problem)
    assert [type(p).__name__ for p in compiled.mpc.parts] == ["WarmStartedNlp", "SharedShapeNlp", "SharedShapeNlp"]
    shared = closed_loop(problem, compiled)
    original = fast_mpc.MpcNlp.__init__
    monkeypatch.setattr(fast_mpc.MpcNlp, "__init__", lambda self, *a, **k: original(self, *a, **{**k, "share": False}))
    alone = solvers.get("sur")(workers=1).compile(problem)
    assert not any(isinstance(p, fast_mpc.SharedShapeNlp) for p in alone.mpc.parts)
    own = closed_loop(problem, alone)
    np.testing.assert_array_equal(shared.w, own.w)
    np.testing.assert_array_equal(shared.x, own.x)
    np.testing.assert_array_equal(shared.w_rel, own.w_rel)


# --------------------------------------------------------------------------- every number lifted (jit)
LIFTED = ("switched_lq", "fuller", "egerstedt", "nsb_static")


@functools.cache
def _lifted(name: str) -> tuple[Problem, Problem, np.ndarray]:
    problem = formulations.build(name)
    return (problem, *lift_numbers(problem))


def _all_functions(pr: Problem) -> list[tuple[ca.Function, tuple[str, ...]]]:
    state_control = ("x", "u", "p", "t")
    return [
        (pr.xdot_function, ("x", "w", "u", "p", "t")),
        *((f, state_control) for f in (pr.stage_cost_function, pr.mode_cost_function)),
        *((f, state_control) for f in (pr.soft_constraint_function, pr.hard_constraint_function)),
        *((f, ("x", "p", "t")) for f in (pr.terminal_cost_function, pr.terminal_constraint_function)),
    ]


@settings(max_examples=25, deadline=None)
@given(st.floats(-5, 5), st.floats(0, 1), st.floats(0, 12), st.floats(-3, 3))
def test_a_lifted_problem_computes_the_same_values_to_the_bit(x, w, t, shift):
    """Every expression of a library problem, with all its numbers lifted into parameters set to
    their values, gives the bits of the problem with the numbers in place."""
    for name in LIFTED:
        problem, lifted, constants = _lifted(name)
        assert constants.size > 0 and lifted.np_ == problem.np_ + constants.size
        p = np.asarray(problem.p_default, float) + shift
        plain = {"x": np.full(problem.nx, x), "w": np.full(problem.nw, w), "u": problem.u_init, "p": p, "t": t}
        with_constants = {**plain, "p": np.concatenate([p, constants])}
        for (fa, names), (fb, _) in zip(_all_functions(problem), _all_functions(lifted)):
            a = fa(*(plain[n] for n in names))
            b = fb(*(with_constants[n] for n in names))
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def _powered(exponent: float, target: float) -> Problem:
    """The toy problem with the cost (x - target)^2 + 0.05 |x|^exponent + 0.1 max(x, 0)."""
    x = ca.SX.sym("x")
    cost = (x - target) ** 2 + 0.05 * ca.fabs(x) ** exponent + 0.1 * ca.fmax(x, 0)
    return toy_problem(x=x, stage_cost=cost, terminal_cost=2 * x**2)


def test_exponents_and_zeros_stay_in_place_and_other_numbers_give_the_same_code():
    """A non-integer exponent (OP_CONSTPOW) and a zero are structure: they stay numbers, and
    another exponent is other code; another target is the same code. The derivatives the NLP
    solvers evaluate keep their sparsity and values."""
    problem = _powered(3.5, 0.3)
    lifted, constants = lift_numbers(problem)
    assert 0.3 in constants and 0.05 in constants and 3.5 not in constants and 0.0 not in constants
    assert _nlp_code(lift_numbers(_powered(3.5, -0.7))[0]) == _nlp_code(lifted)
    assert _nlp_code(lift_numbers(_powered(2.5, 0.3))[0]) != _nlp_code(lifted)
    a, b = RelaxedNlp(problem, solver=None), RelaxedNlp(lifted, solver=None)
    hessians = [_lagrangian_hessian(nlp) for nlp in (a, b)]
    assert hessians[0].sparsity_out(0) == hessians[1].sparsity_out(0)
    rng = np.random.default_rng(3)
    for _ in range(5):
        z, lam = rng.uniform(-2, 2, a.n_var), rng.uniform(-1, 1, a.lbg.size)
        pa, pb = np.r_[problem.x0, 0.1], np.r_[problem.x0, constants, 0.1]
        np.testing.assert_allclose(
            np.asarray(hessians[0](z, pa, lam).nonzeros()), np.asarray(hessians[1](z, pb, lam).nonzeros()), rtol=1e-14
        )


def _lagrangian_hessian(nlp: RelaxedNlp) -> ca.Function:
    e = nlp.expressions
    lam = ca.SX.sym("lam", e["g"].numel())
    hessian = ca.hessian(e["f"] + ca.dot(lam, e["g"]), e["x"])[0]
    return ca.Function("lagrangian_hessian", [e["x"], e["p"], lam], [hessian])


def _nlp_code(problem: Problem) -> str:
    return _code(SimpleNamespace(problem=problem))


def test_two_seeds_of_a_family_lifted_generate_the_same_nlp_code_and_solve_alike():
    """switched_lq's seeds draw other matrices: other C code with the numbers in place, the same
    code with them lifted; and a solve of the lifted NLP gives the original's optimum."""
    seeds = [formulations.build("switched_lq", seed=s, n_intervals=6) for s in (0, 1)]
    lifted = [lift_numbers(pr) for pr in seeds]
    assert _nlp_code(seeds[0]) != _nlp_code(seeds[1])
    assert _nlp_code(lifted[0][0]) == _nlp_code(lifted[1][0])
    for pr, (lp, constants) in zip(seeds, lifted):
        for solver in ("ipopt", "fatrop"):
            a = RelaxedNlp(pr, solver=solver).solve(pr.x0, 0.0, pr.p_default)
            b = RelaxedNlp(lp, solver=solver).solve(pr.x0, 0.0, np.concatenate([pr.p_default, constants]))
            assert a.status == b.status == "ok" and a.iterations == b.iterations
            np.testing.assert_allclose(b.primal, a.primal, rtol=0, atol=1e-12)


def test_lift_all_lifts_every_agents_numbers_and_keeps_the_shapes():
    """With ``lift_all`` (jit), the agents of one shape keep their shape, and every number of each
    agent is a parameter: a fleet whose agents share another rate generates the same code (by
    default only the numbers in which its agents differ are lifted: other code)."""
    default = share_shapes(decompose(fleet()))
    everything = share_shapes(decompose(fleet()), lift_all=True)
    assert [s.shape for s in everything] == [s.shape for s in default]
    assert all(s.constants.size > d.constants.size for s, d in zip(everything, default))
    other = share_shapes(decompose(fleet(targets=(0.2, 0.9, -1.1), rate=0.3)), lift_all=True)
    assert _code(other[0]) == _code(everything[0])
    assert _code(share_shapes(decompose(fleet(rate=0.3)))[0]) != _code(default[0])
