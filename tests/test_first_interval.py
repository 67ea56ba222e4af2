"""Constraints hold where they are promised, the first interval included, in every backend.

A vanishing (mode-dependent) path constraint holds at the first node of every interval whose mode
it belongs to; on interval 0 that node is the measured state x0, and the modes of interval 0 are
the solver's decision. Exact backends (bnb, bonmin, scip, highs) must return plans that keep every
constraint they claim (path, vanishing, bounds, terminal, switch limits); rounding backends (sur,
cia, sto) must keep them in their relaxed solution and keep a vanishing constraint on the first
interval, the one a closed loop applies.
"""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import NoPlanError, closed_loop, open_loop, worst_status
from formulations import ModeGroup, PathConstraint, Problem

EXACT = ("bnb", "bonmin", "scip")
ROUNDING = ("sur", "cia", "sto")
DT_S = 0.125


def available(name: str) -> bool:
    return bool(solvers.availability(name))


def curfew(n: int = 6, start_s: float = 0.3) -> Problem:
    """x' = +1 (up) or -1 (down), maximise the integral of x; climbing only from t = start_s on
    (a vanishing constraint on time: linear in the modes, so the MILP of highs takes it too)."""
    x, w, t = ca.SX.sym("x"), ca.SX.sym("w", 2), ca.SX.sym("t")
    return Problem(
        name="curfew", scenario="curfew", x=x, w=w, t=t, mode_dynamics=[ca.SX(1.0), ca.SX(-1.0)],
        mode_groups=[ModeGroup("lift", ("up", "down"))], state_names=["x"], x0=[0.0], horizon_s=n * DT_S,
        n_intervals=n, stage_cost=-x, path_constraints=[PathConstraint("curfew", t - start_s, mode="up")],
        integrator="euler", plant_integrator="euler", plant_substeps=1, t_final_s=n * DT_S,
    )  # fmt: skip


def ceiling(x0: float = 0.6, n: int = 6) -> Problem:
    """The same lift with 'x <= 0.5 while climbing': from x0 = 0.6 it may not climb on interval 0."""
    x, w, t = ca.SX.sym("x"), ca.SX.sym("w", 2), ca.SX.sym("t")
    return Problem(
        name="ceiling", scenario="ceiling", x=x, w=w, t=t, mode_dynamics=[ca.SX(1.0), ca.SX(-1.0)],
        mode_groups=[ModeGroup("lift", ("up", "down"))], state_names=["x"], x0=[x0], horizon_s=n * DT_S,
        n_intervals=n, stage_cost=-x, path_constraints=[PathConstraint("ceiling", 0.5 - x, mode="up")],
        integrator="euler", plant_integrator="euler", plant_substeps=1, t_final_s=n * DT_S,
    )  # fmt: skip


def _descends_on_interval_0(name: str, problem: Problem):
    """The backend's solution of ``problem`` from x0 (skipped where it is not installed), checked to
    be ok and to descend on interval 0."""
    if not available(name):
        pytest.skip(f"{name} is not installed")
    sol = solvers.create(name).compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "ok", sol.message
    assert problem.w_to_modes(sol.w[0])[0] == 1  # down
    return sol


@pytest.mark.parametrize("name", [*EXACT, *ROUNDING, "highs"])
def test_a_time_vanishing_constraint_holds_on_interval_0(name):
    """Before t = 0.3 s climbing is forbidden; the best plan climbs as soon as it may. Every backend's
    plan descends on interval 0 (before, the NLP left node 0 out and every backend climbed there)."""
    problem = curfew()
    sol = _descends_on_interval_0(name, problem)
    if sol.w_rel is not None:
        assert sol.w_rel[0, 0] <= 1e-6
    if name in (*EXACT, "highs"):
        row = metrics(problem, open_loop(problem, solvers.create(name).compile(problem)))
        assert row["max_violation"] <= 1e-8
        assert list(np.asarray(sol.w)[:, 0]) == [0, 0, 0, 1, 1, 1]  # climbs from interval 3 (t = 0.375 s) on


@pytest.mark.parametrize("name", [*EXACT, *ROUNDING])
def test_a_state_vanishing_constraint_holds_on_interval_0(name):
    """From x0 = 0.6 above the ceiling, climbing on interval 0 breaks 'x <= 0.5 while up' at x0."""
    problem = ceiling()
    _descends_on_interval_0(name, problem)
    if name in EXACT:
        assert metrics(problem, open_loop(problem, solvers.create(name).compile(problem)))["max_violation"] <= 1e-8


def gears(v0_mps: float = 10.9, n: int = 8) -> Problem:
    """A vehicle's speed with three gears: gear1 pulls hardest but only up to 8 m/s (a vanishing
    constraint), gear2 and gear3 pull less; drag; track 14 m/s. From 10.9 m/s gear1 is what the
    tracking cost wants and what the constraint forbids."""
    v, w, t = ca.SX.sym("v"), ca.SX.sym("w", 3), ca.SX.sym("t")
    drag = 0.004 * v**2
    pull_mps2 = (3.0, 1.6, 0.9)
    return Problem(
        name="gears", scenario="gears", x=v, w=w, t=t, mode_dynamics=[ca.SX(a) - drag for a in pull_mps2],
        mode_groups=[ModeGroup("gear", ("gear1", "gear2", "gear3"))], state_names=["v"], x0=[v0_mps],
        x_lb=[0.0], x_ub=[30.0], horizon_s=n * 0.25, n_intervals=n, stage_cost=(v - 14.0) ** 2,
        path_constraints=[PathConstraint("gear1_speed", 8.0 - v, mode="gear1")], integrator="rk4",
        t_final_s=3.0,
    )  # fmt: skip


@pytest.mark.parametrize("name", ["sur", "cia", "bnb"])
@pytest.mark.parametrize("v0_mps", [5.0, 10.9])
def test_a_closed_loop_keeps_the_gear_speed_limit(name, v0_mps):
    """The paper's loop (solve, apply the first interval, integrate) on the gear problem: gear1 runs
    only up to 8 m/s, measured on the plant at every sample (before: 1.7-3.8 m/s above)."""
    problem = gears(v0_mps)
    traj = closed_loop(problem, solvers.create(name).compile(problem))
    row = metrics(problem, traj)
    assert worst_status(traj.step_status) == "ok", traj.step_message
    assert row["max_violation"] <= 1e-6
    modes = np.asarray(traj.w)[:, 0]
    speeds = np.asarray(traj.x)[: len(modes), 0]
    assert np.all(speeds[modes > 0.5] <= 8.0 + 1e-6)
    if v0_mps < 8.0:
        assert modes[0] == 1.0  # below 8 m/s gear1 is the strongest pull, and allowed


# -- a property: random small problems, every constraint the backend claims ---------------------------


@st.composite
def small_problems(draw) -> Problem:
    """One or two states, two or three modes with affine dynamics, a target to track, state bounds, a
    plain hard path constraint, a vanishing constraint of mode 0 on x_0 and optionally a terminal
    constraint; x0 inside the bounds, N = 4."""
    nx, nw, n = draw(st.integers(1, 2)), draw(st.integers(2, 3)), 4
    coef = st.floats(-1.5, 1.5, allow_nan=False).filter(lambda c: abs(c) > 0.05)
    x, w, t = ca.SX.sym("x", nx), ca.SX.sym("w", nw), ca.SX.sym("t")
    dynamics = []
    for _ in range(nw):
        a = np.array([[draw(coef) for _ in range(nx)] for _ in range(nx)]) * 0.3
        b = np.array([draw(coef) for _ in range(nx)])
        dynamics.append(ca.mtimes(ca.DM(a), x) + ca.DM(b))
    target = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(nx)])
    x0 = [draw(st.floats(-0.9, 0.9)) for _ in range(nx)]
    limit = draw(st.floats(-0.5, 0.8))
    constraints = [
        PathConstraint("vanishing", limit - x[0], mode="m0"),
        PathConstraint("floor", x[nx - 1] + 1.5),
    ]
    terminal = [PathConstraint("end", 1.2 - x[0])] if draw(st.booleans()) else []
    return Problem(
        name="small", scenario="small", x=x, w=w, t=t, mode_dynamics=dynamics,
        mode_groups=[ModeGroup("g", tuple(f"m{j}" for j in range(nw)))], state_names=[f"x{i}" for i in range(nx)],
        x0=x0, x_lb=[-2.0] * nx, x_ub=[2.0] * nx, horizon_s=n * 0.25, n_intervals=n,
        stage_cost=ca.sumsqr(x - ca.DM(target)), path_constraints=constraints, terminal_constraints=terminal,
        integrator="euler", plant_integrator="euler", plant_substeps=1,
    )  # fmt: skip


def relaxed_violation(problem: Problem, sol) -> float:
    """The largest violation of the relaxed solution (x, w_rel) at nodes 0..N-1 (x_0 the measured
    state): hard rows times their mode factor, state bounds."""
    worst = 0.0
    modes = problem.constraint_modes(soft=False)
    for k in range(problem.n_intervals):
        xk = problem.x0 if k == 0 else sol.x[k]
        g = np.asarray(problem.hard_constraint_function(xk, sol.u[k], problem.p_default, k * problem.dt_s)).ravel()
        factor = np.where(modes >= 0, sol.w_rel[k, np.maximum(modes, 0)], 1.0)
        if k == 0:
            factor = np.where(modes >= 0, factor, 0.0)  # the measured state's own rows are not the solver's
        worst = max(worst, float(np.max(-g * factor, initial=0.0)))
        if k > 0:
            worst = max(worst, float(np.max(problem.x_lb - xk)), float(np.max(xk - problem.x_ub)))
    return worst


def a_plan_is_feasible(problem: Problem, margin: float = 1e-3) -> bool:
    """Whether some mode sequence keeps every row with ``margin`` at every node 0..N (more nodes
    than the transcription checks, so such a plan is feasible for it): the generated problems
    have no controls, so each of the nw^N plans is one Euler simulation."""
    x, t = problem.x, problem.t
    rates = [ca.Function("f", [x, t], [f + problem.drift]) for f in problem.mode_dynamics]
    rows = ca.Function("g", [x], [ca.vertcat(*(c.expr for c in problem.path_constraints))])
    end = ca.Function("e", [x], [ca.vertcat(0, *(c.expr for c in problem.terminal_constraints))])
    in_mode = [c.mode for c in problem.path_constraints]
    names = [m for g in problem.mode_groups for m in g.modes]
    for plan in itertools.product(range(problem.nw), repeat=problem.n_intervals):
        xk, ok = np.asarray(problem.x0, float), True
        for k, j in enumerate(plan):
            g = np.asarray(rows(xk)).ravel()
            ok &= all(gi >= margin for gi, m in zip(g, in_mode) if m is None or m == names[j])
            ok &= k == 0 or bool(np.all((xk >= problem.x_lb + margin) & (xk <= problem.x_ub - margin)))
            xk = xk + problem.dt_s * np.asarray(rates[j](xk, k * problem.dt_s)).ravel()
        ok &= bool(np.all(np.asarray(rows(xk)).ravel() >= margin)) and bool(np.all(np.asarray(end(xk)) >= margin))
        ok &= bool(np.all((xk >= problem.x_lb + margin) & (xk <= problem.x_ub - margin)))
        if ok:
            return True
    return False


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problem=small_problems())
def test_exact_backends_keep_every_constraint_they_claim(problem):
    """A plan an exact backend returns keeps every row; one that says infeasible is right: no mode
    sequence keeps the rows with a margin (enumerated independently). A solve that ends in an error
    (e.g. Ipopt's restoration failing on a relaxation feasible only on its boundary) claims nothing."""
    for name in EXACT:
        if not available(name):
            continue
        try:
            traj = open_loop(problem, solvers.create(name).compile(problem))
        except NoPlanError as exc:  # only "infeasible" is a claim; an error or a limit says it found nothing
            assert exc.status != "infeasible" or not a_plan_is_feasible(problem), (name, str(exc))
            continue
        row = metrics(problem, traj)
        if worst_status(traj.step_status) == "ok":
            assert row["max_violation"] <= 1e-6, (name, row["worst_constraint"], row["max_violation"])


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problem=small_problems())
def test_rounding_backends_keep_every_constraint_in_their_relaxed_solution(problem):
    for name in ("sur", "cia"):
        sol = solvers.create(name).compile(problem).solve(problem.x0, 0.0, problem.p_default)
        if sol.status != "ok":
            continue
        assert relaxed_violation(problem, sol) <= 1e-6, name
        g0 = np.asarray(problem.hard_constraint_function(problem.x0, sol.u[0], problem.p_default, 0.0)).ravel()
        if g0[0] < -1e-6:  # the vanishing row fails at x0: mode 0 may not run on interval 0
            assert sol.w[0, 0] == 0.0, name


@pytest.mark.parametrize("method", ["bnb", "milp"])
def test_cia_never_rounds_a_forbidden_first_interval_in(method):
    """Climbing is allowed from t = 0.1 s, so the relaxed plan is (down, up, up, ...); with no switch
    allowed, the plan of smallest integral error climbs all along, interval 0 included, where the
    constraint forbids it: CIA rules the mode out of interval 0 and descends all along."""
    problem = curfew(start_s=0.1)
    cia = solvers.create("cia", max_switches=0, method=method)
    sol = cia.compile(problem).solve(problem.x0, 0.0, problem.p_default)
    np.testing.assert_allclose(sol.w_rel[:5, 0], [0, 1, 1, 1, 1], atol=1e-6)
    assert sol.status == "ok"
    assert list(sol.w[:, 0]) == [0.0] * 6
    assert metrics(problem, open_loop(problem, cia.compile(problem)))["max_violation"] == pytest.approx(0.0, abs=1e-12)
