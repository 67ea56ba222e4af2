"""Mode-dependent (vanishing) path constraints: declared once with ``PathConstraint(mode=...)``,
transcribed as w_j g >= 0, and counted by the metrics only where the applied plan has the mode on."""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest

import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import open_loop
from formulations import Agent, ModeGroup, PathConstraint, Problem, ProblemError
from formulations.decompose import DecompositionError, decompose
from solvers.transcription.nlp import RelaxedNlp

CEILING_M = 0.5
DT_S = 0.125


def lift(x0: float = 0.0, soft: bool = False, mode: str | None = "up", n: int = 8, **changes) -> Problem:
    """x' = +1 (up) or -1 (down), maximise the integral of x; x <= 0.5 must hold while going up."""
    x, w, t = ca.SX.sym("x"), ca.SX.sym("w", 2), ca.SX.sym("t")
    ceiling = PathConstraint("ceiling", CEILING_M - x, soft=soft, slack_weight=100.0 if soft else 0.0, mode=mode)
    options = dict(
        name="lift", scenario="lift", x=x, w=w, t=t, mode_dynamics=[ca.SX(1.0), ca.SX(-1.0)],
        mode_groups=[ModeGroup("lift", ("up", "down"))], state_names=["x"], x0=[x0], horizon_s=n * DT_S,
        n_intervals=n, stage_cost=-x, path_constraints=[ceiling], integrator="euler", plant_integrator="euler",
        plant_substeps=1, t_final_s=n * DT_S,
    )  # fmt: skip
    return Problem(**{**options, **changes})


def test_the_mode_is_resolved_by_name_or_group_and_name():
    assert list(lift().constraint_modes(soft=False)) == [0]
    assert list(lift(mode="lift.down").constraint_modes(soft=False)) == [1]
    assert list(lift(mode=None).constraint_modes(soft=False)) == [-1]
    with pytest.raises(ProblemError, match=r"path_constraints\[0\] \(ceiling\)\.mode: 'hover' names no mode"):
        lift(mode="hover")
    with pytest.raises(ProblemError, match="several groups: write group.mode"):
        two = [ModeGroup("a", ("up", "down")), ModeGroup("b", ("up", "down"))]
        lift(mode="up", w=ca.SX.sym("w", 4), mode_groups=two, mode_dynamics=[ca.SX(1.0), ca.SX(-1.0)] * 2)
    with pytest.raises(ProblemError, match="terminal_constraints.*mode"):
        x = ca.SX.sym("x")
        lift(x=x, stage_cost=-x, path_constraints=[], terminal_constraints=[PathConstraint("end", x, mode="up")])


def test_the_factor_is_w_j_for_mode_rows_and_one_for_the_others():
    problem = lift()
    np.testing.assert_array_equal(problem.mode_factor(np.array([1.0, 0.0]), soft=False), [1.0])
    np.testing.assert_array_equal(problem.mode_factor(np.array([0.0, 1.0]), soft=False), [0.0])
    np.testing.assert_array_equal(problem.mode_factor(np.array([np.nan, np.nan]), soft=False), [1.0])  # unknown
    np.testing.assert_array_equal(lift(mode=None).mode_factor(np.array([0.0, 1.0]), soft=False), [1.0])


@pytest.mark.parametrize("soft", [False, True])
def test_the_nlp_rows_are_w_times_g_at_the_first_node_of_each_interval(soft):
    problem = lift(soft=soft)
    nlp = RelaxedNlp(problem, solver=None)
    g = ca.Function("g", [nlp.expressions["x"], nlp.expressions["p"]], [nlp.expressions["g"]])
    rng = np.random.default_rng(0)
    primal = rng.uniform(-1.0, 1.0, nlp.n_var)
    params = rng.uniform(-1.0, 1.0, nlp.expressions["p"].numel())  # [x_hat0, p, t0]
    rows = np.asarray(g(primal, params)).reshape(-1)
    xs, ws = primal[nlp.idx_x[:, 0]], primal[nlp.idx_w[:, 0]]
    n = problem.n_intervals
    if soft:  # nodes 0..N with their slacks; the last node starts no interval
        slacks = primal[nlp.idx_s[:, 0]]
        expected = np.append(ws * (CEILING_M - xs[:n]), 0.0) + slacks
        np.testing.assert_allclose(rows[nlp.idx_g["soft"][:, 0]], expected, rtol=1e-12, atol=1e-12)
    else:  # nodes 0..N: node 0 is the measured state x_hat0, but whether to climb on interval 0 is decided here
        expected = np.append(ws * (CEILING_M - np.r_[params[0], xs[1:n]]), 0.0)
        np.testing.assert_allclose(rows[nlp.idx_g["hard"][:, 0]], expected, rtol=1e-12, atol=1e-12)


def test_an_unconditional_constraint_keeps_the_nlp_as_it_was():
    plain = RelaxedNlp(lift(mode=None), solver=None)
    assert not ca.depends_on(
        plain.expressions["g"][plain.idx_g["hard"].reshape(-1)], plain.expressions["x"][plain.idx_w.reshape(-1)]
    )


@pytest.mark.parametrize("mode, violation", [("up", 0.6 + 7 * DT_S - CEILING_M), ("down", 0.0)])
def test_the_metrics_count_a_mode_row_only_where_its_mode_is_applied(mode, violation):
    """From x0 = 0.6, above the ceiling: climbing breaks 'x <= 0.5 while up' at every interval start
    (worst at the last, x = 0.6 + 7 dt); descending never does, though x starts above the ceiling."""
    problem = lift(x0=0.6)
    compiled = solvers.create("fixed", mode=mode).compile(problem)
    row = metrics(problem, open_loop(problem, compiled))
    assert row["max_violation"] == pytest.approx(violation, abs=1e-12)
    assert row["worst_constraint"] == ("ceiling" if violation else "")


def enumerated_optimum(problem: Problem, ruled: bool) -> float:
    """The best plan of the lift by trying all 2^N of them (Euler by hand, the rule checked at the
    first node of every climbing interval, node 0 included)."""
    best = np.inf
    for plan in itertools.product((1.0, -1.0), repeat=problem.n_intervals):
        x, cost, kept = float(problem.x0[0]), 0.0, True
        for velocity in plan:
            kept &= not (ruled and velocity > 0 and x > CEILING_M + 1e-12)
            cost, x = cost - DT_S * x, x + DT_S * velocity
        if kept:
            best = min(best, cost)
    return best


def test_a_global_optimum_keeps_the_rule_and_pays_for_it():
    ruled = lift()
    best, free = enumerated_optimum(ruled, True), enumerated_optimum(ruled, False)
    assert best == pytest.approx(-0.375) and free == pytest.approx(-0.4375)  # the rule costs height
    for name in ("bnb", "scip"):  # bnb's bound is local here (w g is bilinear): feasible, maybe not optimal
        if not solvers.availability(name):
            continue
        compiled = solvers.create(name).compile(ruled)
        sol = compiled.solve(ruled.x0, 0.0, ruled.p_default)
        row = metrics(ruled, open_loop(ruled, solvers.create(name).compile(ruled)))
        assert sol.status == "ok" and row["max_violation"] <= 1e-9, name
        assert row["cost"] >= best - 1e-9, name  # no feasible plan beats the enumerated optimum
        if name == "scip":  # a global MINLP solver finds it
            assert row["cost"] == pytest.approx(best, abs=1e-6)


def _two_lifts(mode: str) -> Problem:
    """Two independent lifts (agents a and b), a ceiling on a's height that depends on ``mode``."""
    x, w, t = ca.SX.sym("x", 2), ca.SX.sym("w", 4), ca.SX.sym("t")
    return Problem(
        name="lifts", scenario="lifts", x=x, w=w, t=t,
        mode_dynamics=[ca.vertcat(1.0, 0), ca.vertcat(-1.0, 0), ca.vertcat(0, 1.0), ca.vertcat(0, -1.0)],
        mode_groups=[ModeGroup("a", ("up", "down")), ModeGroup("b", ("up", "down"))],
        state_names=["xa", "xb"], x0=[0.0, 0.0], horizon_s=8 * DT_S, n_intervals=8, stage_cost=-x[0] - x[1],
        path_constraints=[PathConstraint("ceiling", CEILING_M - x[0], mode=mode)],
        agents=[Agent("a", (0,), 0), Agent("b", (1,), 1)], integrator="euler",
    )  # fmt: skip


def test_a_mode_dependent_row_belongs_to_the_agents_of_its_variables_and_its_mode():
    own = decompose(_two_lifts("a.up"))  # a's height while a climbs: a's own row
    assert [list(sub.problem.constraint_modes(soft=False)) for sub in own] == [[0], []]
    with pytest.raises(DecompositionError, match="couples agents"):
        decompose(_two_lifts("b.up"))  # a's height while b climbs couples the agents
