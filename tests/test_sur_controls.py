"""sur on problems with continuous controls: round the modes, then re-solve the controls with them fixed."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import closed_loop, worst_status
from formulations import Agent, ModeGroup, Problem

DT_S = 0.1


def two_carts(n: int = 8) -> Problem:
    """Two independent carts (agents a and b), each with a gear (slow, fast: v = 0.5 or 1.5 m/s times
    a throttle u in [0, 1]) and a position to reach: x_a -> 0.6 m, x_b -> 1.0 m."""
    x, w, u, t = ca.SX.sym("x", 2), ca.SX.sym("w", 4), ca.SX.sym("u", 2), ca.SX.sym("t")
    return Problem(
        name="carts", scenario="carts", x=x, w=w, u=u, t=t,
        mode_dynamics=[ca.vertcat(0.5 * u[0], 0), ca.vertcat(1.5 * u[0], 0),
                       ca.vertcat(0, 0.5 * u[1]), ca.vertcat(0, 1.5 * u[1])],
        mode_groups=[ModeGroup("a", ("slow", "fast")), ModeGroup("b", ("slow", "fast"))],
        state_names=["xa", "xb"], control_names=["ua", "ub"], x0=[0.0, 0.0],
        u_lb=[0.0, 0.0], u_ub=[1.0, 1.0], u_init=[0.5, 0.5],
        horizon_s=n * DT_S, n_intervals=n, stage_cost=(x[0] - 0.6) ** 2 + (x[1] - 1.0) ** 2 + 0.01 * ca.sumsqr(u),
        agents=[Agent("a", (0,), 0, controls=(0,)), Agent("b", (1,), 1, controls=(1,))], integrator="euler",
        t_final_s=6 * DT_S,
    )  # fmt: skip


@pytest.mark.parametrize("nlp", ["ipopt", "fatrop"])
def test_per_agent_and_centralized_re_solves_agree(nlp):
    """One NLP per agent or one for both: the same rounded modes and the same re-solved controls,
    which are the optimum of the NLP with those modes fixed (solved here independently)."""
    problem = two_carts()
    split = solvers.create("sur", nlp=nlp).compile(problem)
    whole = solvers.create("sur", nlp=nlp, decompose=False).compile(problem)
    assert split.mpc.decomposed and not whole.mpc.decomposed
    a = split.solve(problem.x0, 0.0, problem.p_default)
    b = whole.solve(problem.x0, 0.0, problem.p_default)
    assert a.status == b.status == "ok"
    np.testing.assert_array_equal(a.w, b.w)
    fixed = whole.nlps[0].solve(problem.x0, 0.0, problem.p_default, w_lb=a.w, w_ub=a.w)
    for sol in (a, b):  # the last control moves no state the cost sees: its optimum is the bound 0
        np.testing.assert_allclose(sol.u[:-1], fixed.u[:-1], atol=1e-5)
        assert np.all(np.abs(sol.u[-1]) <= 5e-3)
        assert sol.objective == pytest.approx(fixed.objective, rel=1e-7)
    # fast with a throttle does all that slow can: the relaxation is tight, the bound meets the plan
    assert a.relaxed_objective == pytest.approx(a.objective, rel=1e-6)
    assert list(a.w[0]) == [0.0, 1.0, 0.0, 1.0]


def test_a_closed_loop_with_controls_applies_the_re_solved_controls():
    problem = two_carts()
    traj = closed_loop(problem, solvers.create("sur").compile(problem))
    assert worst_status(traj.step_status) == "ok", traj.step_message
    row = metrics(problem, traj)
    assert row["max_violation"] <= 1e-9
    u = np.asarray(traj.u)
    assert np.all((u >= -1e-9) & (u <= 1 + 1e-9))
    assert float(traj.x[-1][1]) > 0.5  # cart b moves towards its target
