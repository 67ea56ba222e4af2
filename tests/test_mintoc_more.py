"""The newer mintOC problems (formulations/library/mintoc/: the multimode tanks, Van der Pol, Fuller's
multimode problem, Lotka-Volterra with dwell times, the quadrotor): published values and an independent
SciPy re-simulation.

The right-hand sides below are typed again from the mintOC pages, in their original form (a chosen
pump, inflow or damping coefficient, no outer convexification), and integrated by SciPy's
``solve_ivp`` (DOP853, rtol 1e-11) on the CIA plan the harness ran; the cost has to be the row's cost.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

import formulations
import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import open_loop
from formulations.library.mintoc.fuller import FULLER_MULTIMODE_REFERENCE
from formulations.library.mintoc.lotka_volterra import LOTKA_VOLTERRA_DWELL_REFERENCE, LOTKA_VOLTERRA_DWELL_S
from formulations.library.mintoc.tanks import DOUBLE_TANK_MULTIMODE_REFERENCE, TANK_MIN_LEVEL, THREE_TANK_REFERENCE
from formulations.library.mintoc.van_der_pol import VAN_DER_POL_REFERENCE
from solvers.transcription.nlp import RelaxedNlp
from tests_helpers import integrate_plan
from tools.mintoc_docs import KnownPlan

NEW_SCENARIOS = ("three_tank_multimode", "double_tank_multimode", "van_der_pol_binary")


# ----------------------------------------------------------------------------- the published equations, in numpy
def three_tank_rhs(x, mode):
    inflow = (1.0, 2.0, 0.0)[mode]
    bypass = np.sqrt(0.8 * x[0]) if mode == 2 else 0.0
    f = [inflow - np.sqrt(x[0]) - bypass, np.sqrt(x[0]) - np.sqrt(x[1]), np.sqrt(x[1]) - np.sqrt(x[2]) + bypass]
    return f, 2.0 * (x[1] - 3.0) ** 2 + 1.0 * (x[2] - 3.0) ** 2


def double_tank_multimode_rhs(x, mode):
    inflow = (1.0, 0.5, 2.0)[mode]
    return [inflow - np.sqrt(x[0]), np.sqrt(x[0]) - np.sqrt(x[1])], 2.0 * (x[1] - 3.0) ** 2


def van_der_pol_rhs(x, mode):
    c = (-1.0, 0.75, -2.0)[mode]
    return [x[1], c * (1.0 - x[0] ** 2) * x[1] - x[0]], x[0] ** 2 + x[1] ** 2


RHS = {
    "three_tank_multimode": three_tank_rhs,
    "double_tank_multimode": double_tank_multimode_rhs,
    "van_der_pol_binary": van_der_pol_rhs,
}


def scipy_simulate(scenario: str, x0, modes, dt_s: float) -> tuple[float, np.ndarray]:
    """Cost and node states of a mode plan (one mode index per interval) by solve_ivp, cost as a state."""
    return integrate_plan(RHS[scenario], x0, [(int(mode),) for mode in modes], dt_s)


@pytest.fixture(scope="module")
def cia_runs() -> dict:
    """Per new scenario: problem, metrics row and trajectory frame of an open-loop ``cia`` run (relaxed
    NLP by Ipopt, then unconstrained CIA, as mintOC's CIA values)."""
    out = {}
    for scenario in NEW_SCENARIOS:
        problem = formulations.build(scenario)
        traj = open_loop(problem, solvers.create("cia").compile(problem))
        assert traj.step_status == ["ok"], traj.step_message
        out[scenario] = (problem, metrics(problem, traj), traj.to_frame(problem))
    return out


# ----------------------------------------------------------------------------- registry
def test_new_scenarios_are_registered_with_reference_values():
    registry = formulations.scenarios()
    for name in NEW_SCENARIOS:
        problem = formulations.build(name)
        assert registry[name].problem == problem.name == problem.scenario == name
        assert problem.metadata["reference"], name
        assert problem.max_switches is None  # unconstrained CIA, as the published CIA values


# ----------------------------------------------------------------------------- published values
def test_three_tank_published_values(cia_runs):
    # mintOC "Three Tank multimode problem": relaxed 8.775979, CIA 8.789487 with n_t = n_u = 100, one RK4
    # step per interval (the page's CasADi code), i.e. our default discretisation exactly. So only the
    # rounding of the published numbers (6 decimals) and Ipopt's tolerance separate them: 1e-5.
    _, row, _ = cia_runs["three_tank_multimode"]
    ref = THREE_TANK_REFERENCE
    assert row["relaxed_cost"] == pytest.approx(ref["relaxed"], abs=1e-5)
    # CIA: ours is 8.789482, 5e-6 below the published CIA value; both minimise the same integral error on
    # the same relaxed plan, and CIA's optimum need not be unique, so 1e-4 (a hundredth of the CIA gap).
    assert row["cost"] == pytest.approx(ref["cia"], abs=1e-4)
    assert row["relaxed_cost"] < row["cost"]


def test_three_tank_published_value_rules_out_the_older_bypass_reading():
    # The page's older revisions put the bypass on x3, sqrt(c3 x3) in x1' and x3' (our copy lost the root
    # sign; c3 sqrt(x3) would give 8.8239). With it the relaxed optimum on the same grid is 8.8009, 2.5e-2
    # from the published 8.775979: the published value belongs to the sqrt(c3 x1) reading we build.
    base = formulations.build("three_tank_multimode")
    x = base.x
    bypass = ca.sqrt(0.8 * x[2])
    older = dataclasses.replace(base, mode_dynamics=[*base.mode_dynamics[:2], ca.vertcat(-bypass, 0, bypass)])
    res = RelaxedNlp(older).solve(older.x0, 0.0, older.p_default)
    assert res.status == "ok"
    assert abs(res.objective - THREE_TANK_REFERENCE["relaxed"]) > 1e-2


def test_double_tank_multimode_relaxation_is_the_double_tanks(cia_runs):
    # mintOC "Double Tank multimode problem" publishes relaxed 2.59106823 / CIA 2.59121008, which these
    # equations do not give (see double_tank_multimode's docstring). What can be checked: inflows in
    # [0.5, 2] contain the double tank's [1, 2], so our relaxed value is at most the double tank's on
    # the same grid, and the optimum hardly uses inflows below 1: within 1e-4 relative of it.
    _, row, _ = cia_runs["double_tank_multimode"]
    single = formulations.build("double_tank", substeps=1)
    traj = open_loop(single, solvers.create("cia").compile(single))
    single_relaxed = metrics(single, traj)["relaxed_cost"]
    assert row["relaxed_cost"] <= single_relaxed + 1e-9
    assert row["relaxed_cost"] == pytest.approx(single_relaxed, rel=1e-4)
    assert row["relaxed_cost"] > 1.5 * DOUBLE_TANK_MULTIMODE_REFERENCE["published_relaxed"]


def test_van_der_pol_published_values(cia_runs):
    # mintOC "Van der Pol Oscillator (binary variant)": relaxed 1.30167235, CIA 1.30273681 (n_t = 6000,
    # n_u = 60). Our N = 60 relaxed optimum, integrated accurately (RK4, 4 substeps; 20 give the same
    # 7 digits), is 1.297096, 0.35 % below; explicit Euler with n_t = 6000 gives 1.300791. The page does
    # not say how it integrated, so 0.5 % relative. That is loose: c2 = -0.75 instead of 0.75 would give
    # 1.29992 and pass too, so the coefficients were taken from the page's LaTeX source (c = (-1, 0.75, -2));
    # flipping every sign (undamped growth) gives 57.0 and fails.
    _, row, _ = cia_runs["van_der_pol_binary"]
    ref = VAN_DER_POL_REFERENCE
    assert row["relaxed_cost"] == pytest.approx(ref["relaxed"], rel=5e-3)
    assert row["relaxed_cost"] < ref["relaxed"]  # ours is below: the published plan is not optimal on our grid
    # CIA: ours 1.297478 against 1.30273681, the same 0.4 % offset as the relaxed values; the CIA gaps
    # agree (ours 3.8e-4, published 1.06e-3 absolute, both < 0.1 %).
    assert row["cost"] == pytest.approx(ref["cia"], rel=5e-3)
    assert 0 < row["cost"] - row["relaxed_cost"] < 2e-3


# ----------------------------------------------------------------------------- SciPy re-simulation of the CIA plans
@pytest.mark.parametrize("scenario", NEW_SCENARIOS)
def test_cia_plan_cost_agrees_with_scipy(cia_runs, scenario):
    """The CIA plan's cost: SciPy on the published equations == the harness's cost (RK4 plant) to 1e-6."""
    problem, row, frame = cia_runs[scenario]
    modes = frame[f"mode_{problem.mode_groups[0].name}"].to_numpy()[:-1].astype(int)
    assert len(set(modes)) > 1  # a plan that switches, not one constant mode
    reference, nodes = scipy_simulate(scenario, problem.x0, modes, problem.dt_s)
    assert row["cost"] == pytest.approx(reference, rel=1e-6)
    states = frame[list(problem.state_names)].to_numpy()
    assert states == pytest.approx(nodes, rel=1e-6, abs=1e-8)


@pytest.mark.parametrize("scenario", ["three_tank_multimode", "double_tank_multimode"])
def test_tank_levels_stay_clear_of_the_sqrt_guard(cia_runs, scenario):
    problem, _, frame = cia_runs[scenario]
    levels = frame[list(problem.state_names)].to_numpy()
    assert levels.min() > 1.0 > 10 * TANK_MIN_LEVEL


# ------------------------------------------------------------- Fuller multimode, Lotka-Volterra with dwell times
def fuller_multimode_rhs(x, mode):
    return [x[1], 1.0 + (-2.0, -0.5, -3.0, 0.0)[mode]], x[0] ** 2


def lotka_volterra_rhs(x, mode):
    fishing = float(mode == 1)
    return [x[0] - x[0] * x[1] - 0.4 * x[0] * fishing, -x[1] + x[0] * x[1] - 0.2 * x[1] * fishing], (x[0] - 1) ** 2 + (
        x[1] - 1
    ) ** 2


RHS.update({"fuller_multimode": fuller_multimode_rhs, "lotka_volterra_dwell": lotka_volterra_rhs})


@pytest.fixture(scope="module")
def dwell_and_multimode_runs() -> dict:
    """Open-loop cia runs of fuller_multimode (NLP to tol 1e-12: its objective is ~1e-5) and
    lotka_volterra_dwell, and sur's run of lotka_volterra_dwell (which ignores the dwell times)."""
    out = {}
    for scenario, spec, options in (
        ("fuller_multimode", "cia", {"tol": 1e-12}),
        ("lotka_volterra_dwell", "cia", {}),
        ("lotka_volterra_dwell", "sur", {"nlp": "ipopt"}),
    ):
        problem = formulations.build(scenario)
        traj = open_loop(problem, solvers.create(spec, **options).compile(problem))
        assert traj.step_status == ["ok"], traj.step_message
        out[scenario, spec] = (problem, metrics(problem, traj), traj.to_frame(problem))
    return out


def test_fuller_multimode_published_values(dwell_and_multimode_runs):
    # mintOC "Fuller's initial value multimode problem": relaxed 1.08947605e-05, CIA 4.22127329e-04 with
    # n_t = 6000, n_u = 60 (Radau collocation in ampl_mintoc). Ours on N = 60 with RK4 (nearly exact here):
    # relaxed 1.0805e-05, 0.8 % below, the same side and size as Fuller's single-mode problem (0.4 %).
    # CIA: ours 3.09e-04 beats the published 4.22e-04: both minimise the integral error of their own
    # relaxed plan, which differ; the plan's cost is checked by SciPy below.
    problem, row, _ = dwell_and_multimode_runs["fuller_multimode", "cia"]
    ref = FULLER_MULTIMODE_REFERENCE
    assert ref["relaxed"] * 0.98 < row["relaxed_cost"] < ref["relaxed"]
    assert row["relaxed_cost"] < row["cost"] < ref["cia"]
    assert problem.nw == 4 and len(problem.mode_groups) == 1


def test_dwell_times_hold_in_cia_and_are_broken_by_sur(dwell_and_multimode_runs):
    problem, cia_row, cia_frame = dwell_and_multimode_runs["lotka_volterra_dwell", "cia"]
    _, sur_row, _ = dwell_and_multimode_runs["lotka_volterra_dwell", "sur"]
    ref = LOTKA_VOLTERRA_DWELL_REFERENCE
    assert cia_row["mode_violations"] == 0 and sur_row["mode_violations"] > 0
    assert cia_row["switches"] == ref["cia_dwell_0.6_switches"] < sur_row["switches"]
    assert cia_row["cost"] == pytest.approx(ref["cia_dwell_0.6"], rel=1e-5)
    assert cia_row["relaxed_cost"] == pytest.approx(ref["relaxed"], abs=3e-3)  # as lotka_volterra's
    modes = cia_frame["mode_fishing"].to_numpy()[:-1].astype(int)
    runs = np.diff(np.flatnonzero(np.r_[True, np.diff(modes) != 0, True]))
    assert (runs[:-1] * problem.dt_s >= LOTKA_VOLTERRA_DWELL_S - 1e-9).all()  # the last run is exempt


@pytest.mark.parametrize("scenario", ["fuller_multimode", "lotka_volterra_dwell"])
def test_dwell_and_multimode_plans_agree_with_scipy(dwell_and_multimode_runs, scenario):
    """The CIA plan re-simulated by SciPy on the equations typed again. fuller_multimode's RK4 plant is
    exact to 1e-6. lotka_volterra's plant is explicit Euler (mintOC's setting, 120 steps per interval),
    first order: 1.8e-3 off, and half as far with twice the steps (the plan replayed on a finer plant)."""
    problem, row, frame = dwell_and_multimode_runs[scenario, "cia"]
    modes = frame[f"mode_{problem.mode_groups[0].name}"].to_numpy()[:-1].astype(int)
    assert len(set(modes)) > 1
    reference, nodes = scipy_simulate(scenario, problem.x0, modes, problem.dt_s)
    if scenario == "fuller_multimode":
        reference += float(np.sum((nodes[-1] - np.array([0.01, 0.0])) ** 2))
        assert row["cost"] == pytest.approx(reference, rel=1e-6)
        return
    error = abs(row["cost"] - reference)
    assert error < 2.5e-3 * reference
    finer = problem.with_changes(plant_substeps=2 * problem.plant_substeps)
    w = np.asarray(frame[["w_fishing_no_fishing", "w_fishing_fishing"]].to_numpy()[:-1], float)
    finer_cost = metrics(finer, open_loop(finer, KnownPlan(finer, w)))["cost"]
    assert abs(finer_cost - reference) == pytest.approx(error / 2, rel=0.1)


# --------------------------------------------------------------- the quadrotor: modes times a continuous control
QUADROTOR = (9.8, 1.3, 0.305, 0.0605)  # g, M, L, I, typed again from the page


def quadrotor_rhs(x, mode, u):
    g, mass, arm, inertia = QUADROTOR
    w1, w2, w3 = (float(mode == 0), float(mode == 1), float(mode == 2))
    return [
        x[1],
        g * np.sin(x[4]) + w1 * u * np.sin(x[4]) / mass,
        x[3],
        g * np.cos(x[4]) - g + w1 * u * np.cos(x[4]) / mass,
        x[5],
        (-w2 + w3) * arm * u / inertia,
    ], 5 * u**2


@pytest.fixture(scope="module")
def quadrotor_runs() -> dict:
    """Open-loop runs of cia, sto, bnb and sur on the quadrotor: problem, metrics row, trajectory frame."""
    problem = formulations.build("quadrotor")
    out = {}
    for spec, options in (("cia", {}), ("sto", {}), ("bnb", {"time_limit_s": 60}), ("sur", {"nlp": "ipopt"})):
        traj = open_loop(problem, solvers.create(spec, **options).compile(problem))
        assert traj.step_status == ["ok"], traj.step_message
        out[spec] = (metrics(problem, traj), traj.to_frame(problem))
    return problem, out


def test_quadrotor_has_a_continuous_control_and_sur_re_solves_it_with_the_modes_fixed(quadrotor_runs):
    """sur rounds the modes, then re-solves the thrust with them fixed, as cia does: the plan it
    returns is that NLP's optimum (its objective is the plant's cost), and the two roundings land
    within 0.5 % of each other, above the relaxed bound."""
    problem, runs = quadrotor_runs
    assert problem.nu == 1 and problem.nw == 3 and len(problem.mode_groups) == 1
    sur_row, cia_row = runs["sur"][0], runs["cia"][0]
    compiled = solvers.create("sur", nlp="ipopt").compile(problem)
    sol = compiled.solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "ok" and np.isfinite(sol.objective)
    assert sol.objective == pytest.approx(sur_row["cost"], rel=1e-4)  # the plant integrates finer than the NLP
    fixed = compiled.nlps[0].solve(problem.x0, 0.0, problem.p_default, w_lb=sol.w, w_ub=sol.w)
    np.testing.assert_allclose(sol.u, fixed.u, atol=1e-6)  # the controls of the fixed-mode optimum
    assert sur_row["relaxed_cost"] <= sur_row["cost"] <= 1.005 * cia_row["cost"]
    with pytest.raises(solvers.SolverError, match="rti=true"):
        solvers.create("sur", rti=True).compile(problem)


def test_quadrotor_methods_order_as_their_guarantees(quadrotor_runs):
    """relaxed <= bnb <= cia (bnb searches the modes cia rounds); sto moves cia's switch and cannot be
    worse than cia's plan it starts from."""
    _, runs = quadrotor_runs
    cia_row, sto_row, bnb_row = runs["cia"][0], runs["sto"][0], runs["bnb"][0]
    assert cia_row["relaxed_cost"] <= bnb_row["cost"] + 1e-9 <= cia_row["cost"] + 2e-9
    assert sto_row["cost"] <= cia_row["cost"] + 1e-9
    for row in (cia_row, sto_row, bnb_row, runs["sur"][0]):
        assert row["max_violation"] < 1e-6  # x3 >= 0 and u in [0, 0.001]


def test_quadrotor_plan_agrees_with_scipy(quadrotor_runs):
    """cia's plan (modes and u per interval) integrated by SciPy on the equations typed again."""
    problem, runs = quadrotor_runs
    row, frame = runs["cia"]
    modes = frame["mode_rotor"].to_numpy()[:-1].astype(int)
    controls = frame["u"].to_numpy()[:-1]
    assert len(set(modes)) > 1 and controls.max() > 0
    cost, nodes = integrate_plan(quadrotor_rhs, problem.x0, zip(modes.astype(int), controls), problem.dt_s)
    x = nodes[-1]
    terminal = 5 * (x[0] - 6) ** 2 + 5 * (x[2] - 1) ** 2 + np.sin(x[4] / 2) ** 2
    assert row["cost"] == pytest.approx(cost + terminal, rel=1e-6)
    assert frame[list(problem.state_names)].to_numpy()[-1] == pytest.approx(x, rel=1e-6, abs=1e-9)
