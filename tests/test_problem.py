"""Tests for formulations.problem: validation at the boundary and the compiled helpers."""

from __future__ import annotations

import itertools
import math

import casadi as ca
import numpy as np
import pytest

import formulations
import solvers
from formulations import ModeGroup, PathConstraint, Problem, ProblemError
from tests_helpers import tiny_kwargs, tiny_symbols

# a tiny valid problem: tests_helpers.tiny_kwargs (2 states, one SOS1 group with modes a, b)


def tiny(**changes) -> Problem:
    return Problem(**tiny_kwargs(**changes))


def with_params(**changes) -> Problem:
    """The tiny problem with two parameters that scale the mode dynamics."""
    x, w, t = tiny_symbols()
    p = ca.SX.sym("p", 2)
    kwargs = dict(
        _symbols=(x, w, t),
        p=p,
        parameter_names=["k0", "k1"],
        p_default=[1.0, 2.0],
        mode_dynamics=[ca.vertcat(p[0], 0.0), ca.vertcat(-1.0, p[1] * x[0])],
    )
    kwargs.update(changes)
    return tiny(**kwargs)


@pytest.fixture
def problem() -> Problem:
    return tiny()


# ---------------------------------------------------------------------------
# numbers: x0, grid, integrators, bounds
# ---------------------------------------------------------------------------


def test_tiny_problem_is_valid(problem):
    assert problem.nx == 2 and problem.nw == 2 and problem.nu == 0 and problem.np_ == 0
    np.testing.assert_array_equal(problem.x0, [0.0, 0.0])


def test_x0_wrong_length():
    with pytest.raises(ProblemError, match=r"^x0"):
        tiny(x0=[0.0, 0.0, 0.0])


def test_x0_nan():
    with pytest.raises(ProblemError, match=r"^x0"):
        tiny(x0=[0.0, math.nan])


def test_x0_inf():
    with pytest.raises(ProblemError, match=r"^x0"):
        tiny(x0=[math.inf, 0.0])


@pytest.mark.parametrize("horizon", [0.0, -1.0, math.nan])
def test_horizon_not_positive_finite(horizon):
    with pytest.raises(ProblemError, match=r"^horizon_s"):
        tiny(horizon_s=horizon)


@pytest.mark.parametrize("n", [0, 2.5, True])
def test_n_intervals_not_a_positive_integer(n):
    with pytest.raises(ProblemError, match=r"^n_intervals"):
        tiny(n_intervals=n)


def test_unknown_integrator():
    with pytest.raises(ProblemError, match=r"^integrator"):
        tiny(integrator="rk45")


def test_unknown_plant_integrator():
    with pytest.raises(ProblemError, match=r"^plant_integrator"):
        tiny(plant_integrator="midpoint")


def test_x0_outside_bounds_names_x0_and_state():
    with pytest.raises(ProblemError, match=r"^x0") as info:
        tiny(x0=[0.0, 5.0], x_lb=[-1.0, -1.0], x_ub=[1.0, 1.0])
    assert "x1" in str(info.value)


def test_x_lb_above_x_ub():
    with pytest.raises(ProblemError, match=r"^x_lb"):
        tiny(x_lb=[-1.0, 2.0], x_ub=[1.0, 1.0], x0=[0.0, 1.0])


# ---------------------------------------------------------------------------
# expressions
# ---------------------------------------------------------------------------


def test_number_of_mode_dynamics_must_match_modes():
    x, w, t = tiny_symbols()
    with pytest.raises(ProblemError, match=r"^mode_dynamics"):
        tiny(_symbols=(x, w, t), mode_dynamics=[ca.vertcat(1.0, 0.0)])


def test_mode_dynamics_entry_of_wrong_shape():
    x, w, t = tiny_symbols()
    with pytest.raises(ProblemError, match=r"^mode_dynamics\[1\]"):
        tiny(_symbols=(x, w, t), mode_dynamics=[ca.vertcat(1.0, 0.0), ca.vertcat(-1.0, x[0], 3.0)])


def test_stage_cost_not_scalar():
    x, w, t = tiny_symbols()
    with pytest.raises(ProblemError, match=r"^stage_cost"):
        tiny(_symbols=(x, w, t), stage_cost=x * x)


def test_stage_cost_depending_on_w():
    x, w, t = tiny_symbols()
    with pytest.raises(ProblemError, match=r"^stage_cost"):
        tiny(_symbols=(x, w, t), stage_cost=ca.dot(x, x) + w[0])


def test_mode_dynamics_depending_on_w():
    x, w, t = tiny_symbols()
    with pytest.raises(ProblemError, match=r"^mode_dynamics\[0\]"):
        tiny(_symbols=(x, w, t), mode_dynamics=[ca.vertcat(w[1], 0.0), ca.vertcat(-1.0, x[0])])


def test_foreign_symbol_in_stage_cost():
    x, w, t = tiny_symbols()
    z = ca.SX.sym("z")
    with pytest.raises(ProblemError, match=r"^stage_cost") as info:
        tiny(_symbols=(x, w, t), stage_cost=ca.dot(x, x) + z)
    assert "z" in str(info.value)


def test_foreign_symbol_in_mode_dynamics():
    x, w, t = tiny_symbols()
    z = ca.SX.sym("z")
    with pytest.raises(ProblemError, match=r"^mode_dynamics\[1\]"):
        tiny(_symbols=(x, w, t), mode_dynamics=[ca.vertcat(1.0, 0.0), ca.vertcat(-1.0, z)])


def _outcome_with_foreign_namesake(field_name: str) -> str:
    """Build the tiny problem with an expression in a *foreign* symbol named like the state x."""
    x, w, t = tiny_symbols()
    other_x = ca.SX.sym("x", 2)  # e.g. the state of another problem: same names x_0, x_1
    if field_name == "stage_cost":
        changes = dict(stage_cost=ca.dot(other_x, other_x))
    else:
        changes = dict(mode_dynamics=[ca.vertcat(1.0, 0.0), ca.vertcat(-1.0, other_x[0])])
    try:
        built = tiny(_symbols=(x, w, t), **changes)
        built.stage_cost_function  # noqa: B018 - compiles the expressions
        built.xdot_function  # noqa: B018
    except ProblemError as err:
        return f"ProblemError: {err}"
    except RuntimeError as err:
        return f"casadi RuntimeError instead of ProblemError: {str(err).splitlines()[0]}"
    return "built without any error"


def test_foreign_symbol_with_the_name_of_a_state_is_rejected():
    # A foreign symbol named like a state (x_0, x_1) must be caught by identity, not by name:
    # a name-based check let it through, to fail later inside CasADi ("free variables").
    outcomes = {name: _outcome_with_foreign_namesake(name) for name in ("stage_cost", "mode_dynamics")}
    rejected = {name: o.startswith(f"ProblemError: {name}") for name, o in outcomes.items()}
    assert all(rejected.values()), (
        "expressions in a foreign symbol named like the state x are not rejected by Problem "
        f"validation with a ProblemError naming the field: {outcomes}"
    )


def test_mode_costs_wrong_count():
    with pytest.raises(ProblemError, match=r"^mode_costs"):
        tiny(mode_costs=[ca.SX(1.0)])


def test_outputs_with_foreign_symbol():
    with pytest.raises(ProblemError, match=r"^outputs"):
        tiny(outputs={"bad": ca.SX.sym("q")})


# ---------------------------------------------------------------------------
# groups, names, parameters, constraints
# ---------------------------------------------------------------------------


def test_duplicate_mode_names_in_group():
    with pytest.raises(ProblemError, match=r"^mode_groups"):
        tiny(mode_groups=[ModeGroup("g", ("a", "a"))])


def test_empty_mode_groups():
    with pytest.raises(ProblemError, match=r"^mode_groups"):
        tiny(mode_groups=[])


def test_groups_declare_other_number_of_modes_than_w():
    with pytest.raises(ProblemError, match=r"^w:"):
        tiny(mode_groups=[ModeGroup("g", ("a", "b", "c"))])


def test_state_names_wrong_length():
    with pytest.raises(ProblemError, match=r"^state_names"):
        tiny(state_names=["x0"])


def test_parameter_problem_is_valid():
    prob = with_params()
    assert prob.np_ == 2
    np.testing.assert_array_equal(prob.p_default, [1.0, 2.0])


def test_p_default_wrong_length():
    with pytest.raises(ProblemError, match=r"^p_default"):
        with_params(p_default=[1.0, 2.0, 3.0])


def test_p_default_required_with_parameters():
    with pytest.raises(ProblemError, match=r"^p_default"):
        with_params(p_default=None)


def test_parameter_names_wrong_length():
    with pytest.raises(ProblemError, match=r"^parameter_names"):
        with_params(parameter_names=["k0"])


def _soft(x, weight) -> PathConstraint:
    return PathConstraint("box", ca.vertcat(1.0 - x[0], 1.0 + x[0]), soft=True, slack_weight=weight)


def test_soft_constraint_valid_weight_is_broadcast():
    x, w, t = tiny_symbols()
    prob = tiny(_symbols=(x, w, t), path_constraints=[_soft(x, 3.0)])
    np.testing.assert_array_equal(prob.slack_weights, [3.0, 3.0])


@pytest.mark.parametrize("weight", [math.nan, [1.0, math.nan]])
def test_soft_constraint_nan_slack_weight(weight):
    x, w, t = tiny_symbols()
    with pytest.raises(ProblemError, match=r"^path_constraints\[0\] \(box\)\.slack_weight"):
        tiny(_symbols=(x, w, t), path_constraints=[_soft(x, weight)])


@pytest.mark.parametrize("weight", [-1.0, [1.0, -0.5]])
def test_soft_constraint_negative_slack_weight(weight):
    x, w, t = tiny_symbols()
    with pytest.raises(ProblemError, match=r"^path_constraints\[0\] \(box\)\.slack_weight"):
        tiny(_symbols=(x, w, t), path_constraints=[_soft(x, weight)])


def test_soft_constraint_slack_weight_wrong_length():
    x, w, t = tiny_symbols()
    with pytest.raises(ProblemError, match=r"^path_constraints\[0\] \(box\)\.slack_weight"):
        tiny(_symbols=(x, w, t), path_constraints=[_soft(x, [1.0, 2.0, 3.0])])


# ---------------------------------------------------------------------------
# modes
# ---------------------------------------------------------------------------


def test_mode_index_known(problem):
    assert problem.mode_index("a") == 0
    assert problem.mode_index("b") == 1


def test_mode_index_unknown_names_mode(problem):
    with pytest.raises(ProblemError, match=r"^mode:") as info:
        problem.mode_index("zzz")
    assert "zzz" in str(info.value)


@pytest.mark.parametrize("active", [[], [0, 1]])
def test_modes_to_w_wrong_length(problem, active):
    with pytest.raises(ProblemError, match=r"^mode:"):
        problem.modes_to_w(active)


def test_modes_to_w_index_out_of_range(problem):
    with pytest.raises(ProblemError, match=r"^mode:"):
        problem.modes_to_w([2])


def _three_groups() -> Problem:
    x = ca.SX.sym("x", 2)
    w = ca.SX.sym("w", 6)
    t = ca.SX.sym("t")
    dyn = [ca.vertcat(float(j), -float(j)) * x[0] for j in range(6)]
    return Problem(
        name="three",
        scenario="unit",
        x=x,
        w=w,
        t=t,
        mode_dynamics=dyn,
        mode_groups=[ModeGroup("g1", ("a", "b")), ModeGroup("g2", ("c",)), ModeGroup("g3", ("d", "e", "f"))],
        state_names=["x0", "x1"],
        x0=[1.0, 0.0],
        horizon_s=2.0,
        n_intervals=8,
        stage_cost=ca.dot(x, x),
    )


def test_group_slices():
    prob = _three_groups()
    assert prob.group_slices == [slice(0, 2), slice(2, 3), slice(3, 6)]
    assert prob.n_groups == 3
    assert prob.mode_index("e") == 1
    assert prob.mode_index("a", group=0) == 0
    with pytest.raises(ProblemError, match=r"^mode:"):
        prob.mode_index("a", group=2)


def test_modes_to_w_and_back_roundtrip():
    prob = _three_groups()
    for active in itertools.product(range(2), range(1), range(3)):
        w = prob.modes_to_w(active)
        assert w.shape == (6,)
        assert set(np.unique(w)) <= {0.0, 1.0}
        for sl in prob.group_slices:
            assert w[sl].sum() == 1.0
        np.testing.assert_array_equal(prob.w_to_modes(w), active)


def test_dt_s(problem):
    assert problem.dt_s == pytest.approx(0.1)
    assert tiny(horizon_s=3.0, n_intervals=60).dt_s == pytest.approx(0.05)


# ---------------------------------------------------------------------------
# compiled functions
# ---------------------------------------------------------------------------


def test_xdot_function_matches_hand_formula(problem):
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = rng.normal(size=2)
        w = rng.uniform(size=2)
        t = rng.uniform(0.0, 5.0)
        got = np.asarray(problem.xdot_function(x, w, np.zeros(0), np.zeros(0), t)).reshape(-1)
        expected = w[0] * np.array([1.0, 0.0]) + w[1] * np.array([-1.0, x[0]])
        np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-14)


def test_xdot_function_includes_drift():
    x, w, t = tiny_symbols()
    prob = tiny(_symbols=(x, w, t), drift=ca.vertcat(t, -x[1]))
    got = np.asarray(prob.xdot_function([2.0, 3.0], [1.0, 0.0], [], [], 0.5)).reshape(-1)
    np.testing.assert_allclose(got, [1.0 + 0.5, -3.0])


def test_stage_cost_function_value(problem):
    assert float(problem.stage_cost_function([3.0, 4.0], [], [], 0.0)) == pytest.approx(25.0)


def test_mode_costs_default_to_zero(problem):
    assert len(problem.mode_costs) == problem.nw
    got = np.asarray(problem.mode_cost_function([3.0, -4.0], [], [], 1.0)).reshape(-1)
    np.testing.assert_array_equal(got, np.zeros(problem.nw))


def test_dynamics_nan_at_x0_rejected():
    x, w, t = tiny_symbols()
    with pytest.raises(ProblemError, match=r"^mode_dynamics"):
        tiny(_symbols=(x, w, t), mode_dynamics=[ca.vertcat(1.0 / x[0], 0.0), ca.vertcat(-1.0, x[0])])


# ---------------------------------------------------------------------------
# with_changes, check_params, check_state
# ---------------------------------------------------------------------------


def test_with_changes_validates_again(problem):
    with pytest.raises(ProblemError, match=r"^n_intervals"):
        problem.with_changes(n_intervals=0)


def test_with_changes_new_grid(problem):
    changed = problem.with_changes(n_intervals=20)
    assert changed.n_intervals == 20
    assert changed.dt_s == pytest.approx(0.05)
    assert problem.n_intervals == 10  # the original is untouched
    np.testing.assert_array_equal(changed.x0, problem.x0)


def test_check_state(problem):
    np.testing.assert_array_equal(problem.check_state([1.0, 2.0]), [1.0, 2.0])
    with pytest.raises(ProblemError, match=r"^x0"):
        problem.check_state([1.0, math.nan])
    with pytest.raises(ProblemError, match=r"^x0"):
        problem.check_state([1.0, math.inf])
    with pytest.raises(ProblemError, match=r"^x0"):
        problem.check_state([1.0, 2.0, 3.0])
    with pytest.raises(ProblemError, match=r"^state:"):
        problem.check_state(np.zeros((2, 2)), field_name="state")


def test_check_params():
    prob = with_params()
    np.testing.assert_array_equal(prob.check_params([3.0, 4.0]), [3.0, 4.0])
    with pytest.raises(ProblemError, match=r"^p:"):
        prob.check_params([math.nan, 1.0])
    with pytest.raises(ProblemError, match=r"^p:"):
        prob.check_params([1.0, -math.inf])
    with pytest.raises(ProblemError, match=r"^p:"):
        prob.check_params([1.0])
    with pytest.raises(ProblemError, match=r"^params:"):
        prob.check_params(np.zeros((2, 2)), field_name="params")


# ---------------------------------------------------------------------------
# the problem library
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", ["nsb_static", "nsb_dynamic"])
def test_build_nsb(scenario):
    prob = formulations.build(scenario)
    assert isinstance(prob, Problem)
    assert prob.scenario == scenario
    assert prob.nx == 6 and prob.nw == 6
    assert prob.n_groups == 3
    assert [g.modes for g in prob.mode_groups] == [("A", "B")] * 3
    assert prob.dt_s == pytest.approx(0.05)
    assert scenario in formulations.scenarios()


def test_build_unknown_scenario():
    with pytest.raises(ProblemError, match=r"^scenario") as info:
        formulations.build("nope")
    message = str(info.value)
    assert "nope" in message
    assert "nsb_static" in message and "nsb_dynamic" in message


# ----------------------------------------------------------------- terminal constraints


def test_terminal_constraint_holds_in_the_relaxed_nlp_and_rounded_plans_report_its_violation():
    """Toy: Euler, dt = 0.2, x_T = 0.6 + 0.2 sum_k (2 w_up,k - 1). The terminal cost 2 x_T^2 pulls
    x_T below 0.4 unless the constraint x_T >= 0.4 holds; a binary plan reaches only x_T in
    {..., 0.2, 0.6, ...}, so a rounded plan either violates by 0.2 or satisfies it."""
    from benchmark.run.metrics import metrics
    from benchmark.run.simulate import open_loop
    from solvers.transcription.nlp import RelaxedNlp
    from tests_helpers import toy_problem

    free = RelaxedNlp(toy_problem()).solve(np.zeros(1), 0.0, np.zeros(0))
    assert float(free.x[-1][0]) < 0.39  # the constraint is active below
    x = ca.SX.sym("x")
    problem = toy_problem(
        x=x,
        stage_cost=(x - 0.3) ** 2,
        terminal_cost=2 * x**2,
        terminal_constraints=[PathConstraint("x_T_min", x - 0.4)],
    )
    nlp = RelaxedNlp(problem)
    res = nlp.solve(np.zeros(1), 0.0, np.zeros(0))
    assert float(res.x[-1][0]) == pytest.approx(0.4, abs=1e-6)
    traj = open_loop(problem, solvers.get("sur")().compile(problem))
    expected = max(0.0, 0.4 - traj.x[-1][0])
    assert metrics(problem, traj)["max_violation"] == pytest.approx(expected, abs=1e-9)


def test_terminal_constraints_must_be_hard_and_control_free():
    x, u = ca.SX.sym("x"), ca.SX.sym("u")
    from tests_helpers import toy_problem

    with pytest.raises(ProblemError, match=r"terminal_constraints\[0\] \(end\): terminal constraints are hard"):
        toy_problem(x=x, stage_cost=x**2, terminal_cost=0.0, terminal_constraints=[PathConstraint("end", x, soft=True)])
    with pytest.raises(ProblemError, match=r"terminal_constraints\[0\] \(end\): must not depend on the controls"):
        toy_problem(
            x=x,
            u=u,
            stage_cost=x**2,
            terminal_cost=0.0,
            u_lb=-1,
            u_ub=1,
            control_names=["u"],
            terminal_constraints=[PathConstraint("end", x + u)],
        )
