"""The violation metrics count every constraint of a problem: hard and soft path constraints, the
state and control bounds, and (open loop) the terminal constraints; ``worst_constraint`` names the
worst one. Checked against values computed by hand and, as a property, against a plain numpy
evaluation of the same trajectory."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from benchmark.run.metrics import metrics
from benchmark.run.runner import Case, run_case
from benchmark.run.simulate import Trajectory
from formulations import ModeGroup, PathConstraint, Problem
from tests_helpers import given_trajectory


def cart(n_intervals: int = 4, terminal: bool = False) -> Problem:
    """x = (position, velocity), u = thrust in [-1, 1]; position >= -0.5 (hard), velocity >= -2 (soft),
    |velocity| <= 1 (bounds); optionally position(T) >= 3 (terminal)."""
    x, w, u, t = ca.SX.sym("x", 2), ca.SX.sym("w", 2), ca.SX.sym("u"), ca.SX.sym("t")
    return Problem(
        name="cart",
        scenario="cart",
        x=x,
        w=w,
        u=u,
        t=t,
        drift=ca.vertcat(x[1], u),
        mode_dynamics=[ca.vertcat(0, 1.0), ca.vertcat(0, -1.0)],
        mode_groups=[ModeGroup("drive", ("push", "pull"))],
        state_names=["position_m", "velocity_mps"],
        control_names=["thrust"],
        x0=[0.0, 0.0],
        x_lb=[-np.inf, -1.0],
        x_ub=[np.inf, 1.0],
        u_lb=-1.0,
        u_ub=1.0,
        horizon_s=1.0,
        n_intervals=n_intervals,
        stage_cost=x[0] ** 2,
        integrator="euler",
        plant_integrator="euler",
        plant_substeps=1,
        path_constraints=[
            PathConstraint("position_floor", x[0] + 0.5),
            PathConstraint("velocity_floor", x[1] + 2.0, soft=True, slack_weight=10.0),
        ],
        terminal_constraints=[PathConstraint("reach", x[0] - 3.0)] if terminal else [],
    )


def trajectory(problem: Problem, x: np.ndarray, u: np.ndarray, mode: str = "closed_loop") -> Trajectory:
    n = len(u)
    w = np.tile(problem.modes_to_w([0]), (n, 1))
    t = problem.dt_s * np.arange(n + 1)
    return given_trajectory(
        problem, mode, t, x, w, u.reshape(n, problem.nu), np.zeros((n + 1, 0)), np.ones(n), np.zeros(n)
    )


def test_each_kind_of_constraint_is_counted_and_the_worst_is_named():
    problem = cart()
    x = np.array([[0.0, 0.0], [0.1, 1.5], [-0.9, 0.2], [0.0, -2.4], [0.0, 0.0]])  # v over 1, p under -0.5, v under -2
    u = np.array([0.0, 1.8, 0.0, -1.0])
    row = metrics(problem, trajectory(problem, x, u))
    # velocity bound: 0.5 at k=1, 1.4 at k=3; position floor: 0.4 at k=2; soft velocity floor: 0.4 at k=3;
    # thrust: 0.8 at k=1
    assert row["max_violation"] == pytest.approx(1.4) and row["worst_constraint"] == "x_lb[velocity_mps]"
    expected_integral = 0.25 * (0.5 + 0.8 + 0.4 + 1.4 + 0.4)
    assert row["integral_violation"] == pytest.approx(expected_integral)
    u_worst = np.array([0.0, 3.0, 0.0, 0.0])
    row = metrics(problem, trajectory(problem, np.zeros((5, 2)), u_worst))
    assert row["max_violation"] == pytest.approx(2.0) and row["worst_constraint"] == "u_ub[thrust]"


def test_terminal_constraints_count_in_open_loop_only():
    problem = cart(terminal=True)
    x = np.zeros((5, 2))
    u = np.zeros(4)
    open_row = metrics(problem, trajectory(problem, x, u, "open_loop"))
    assert open_row["max_violation"] == pytest.approx(3.0) and open_row["worst_constraint"] == "terminal:reach"
    assert open_row["integral_violation"] == 0.0
    closed_row = metrics(problem, trajectory(problem, x, u, "closed_loop"))
    assert closed_row["max_violation"] == 0.0 and closed_row["worst_constraint"] == ""


def test_a_plan_that_breaks_a_state_bound_by_3_reports_it(tmp_path):
    """fixed[mode=push] for 4 s from rest: v(T) = 4 against |v| <= 1, through the whole harness."""
    row, frame = run_case(
        Case(
            "plugins_for_tests:small_problem",
            "fixed",
            {"mode": "up"},
            "open_loop",
            scenario_options={"n_intervals": 8, "horizon_s": 4.0},
        )
    )
    assert row["status"] == "ok"
    assert row["max_violation"] == pytest.approx(3.0) and row["worst_constraint"] == "x_ub[x]"
    assert frame["x"].max() == pytest.approx(4.0)


@settings(max_examples=60, deadline=None)
@given(x=hnp.arrays(float, (5, 2), elements=st.floats(-5, 5)), u=hnp.arrays(float, (4,), elements=st.floats(-3, 3)))
def test_max_violation_is_the_largest_violation_computed_by_hand(x, u):
    problem = cart()
    row = metrics(problem, trajectory(problem, x, u))
    u_nodes = np.append(u, u[-1])
    parts = {
        "position_floor": np.maximum(0, -(x[:, 0] + 0.5)),
        "velocity_floor": np.maximum(0, -(x[:, 1] + 2.0)),
        "x_lb[velocity_mps]": np.maximum(0, -1.0 - x[:, 1]),
        "x_ub[velocity_mps]": np.maximum(0, x[:, 1] - 1.0),
        "u_lb[thrust]": np.maximum(0, -1.0 - u_nodes),
        "u_ub[thrust]": np.maximum(0, u_nodes - 1.0),
    }
    worst = max(v.max() for v in parts.values())
    assert row["max_violation"] == pytest.approx(worst, abs=1e-12)
    if worst > 0:
        assert parts[row["worst_constraint"]].max() == pytest.approx(worst, abs=1e-12)
    else:
        assert row["worst_constraint"] == ""
    assert row["integral_violation"] == pytest.approx(0.25 * sum(v[:-1].sum() for v in parts.values()), abs=1e-12)
