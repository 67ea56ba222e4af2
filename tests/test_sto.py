"""Switching-time optimisation (``sto``): the stage durations of a plan's mode sequence optimised in
one NLP. Checked against the published time-optimal F-8 value and our own exact switching times,
the rocket car's T = 2 and switch at t = 1 (integrated by hand), and the fixed-time F-8 whose
continuous-time optimum is 0; the interval allocation by property; stages that shrink to zero
are dropped; mode rules and malformed durations are refused with a reason."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formulations
import solvers
from benchmark.run.runner import Case, run_case
from benchmark.run.simulate import _valid_plan, open_loop
from formulations.library.mintoc.f8_aircraft import F8_SWITCH_TIMES_S, F8_TIME_OPTIMAL_S
from formulations.library.mintoc.time_optimal import DOUBLE_INTEGRATOR_MIN_TIME_S
from formulations.mode_rules import ModeRules
from solvers.backends.sto import allocate_intervals
from solvers.base import Solution, SolverError
from solvers.transcription.stage_nlp import StageNlp, stages_of
from tests_helpers import run_cli

ROCKET = "double_integrator_min_time"


def exact_final_state(plan: np.ndarray, interval_s: np.ndarray) -> np.ndarray:
    """x'' = a integrated exactly over intervals of the given durations (a = -1 brake, +1 accelerate)."""
    x, v = 1.0, 0.0
    for row, h in zip(plan, interval_s):
        a = -1.0 if row[0] > 0.5 else 1.0
        x, v = x + v * h + 0.5 * a * h * h, v + a * h
    return np.array([x, v])


def test_the_cli_reaches_the_best_known_f8_time_with_the_origin_hit_to_1e_6():
    result = run_cli("solve", "--problem", "f8_aircraft_min_time", "--solver", "sto", "--json")
    assert result.returncode == 0, result.stderr
    row = json.loads(result.stdout.strip().splitlines()[-1])
    assert row["status"] == "ok"
    assert row["cost"] == pytest.approx(F8_TIME_OPTIMAL_S, rel=5e-3)  # T is the objective
    assert row["max_violation"] <= 1e-6  # x(T) = 0 in the plant's own simulation
    assert row["switches"] == 3


def test_the_f8_switching_times_are_those_we_computed_independently():
    problem = formulations.build("f8_aircraft_min_time")
    sol = solvers.create("sto").compile(problem).solve(problem.x0, 0.0, problem.p_default)
    times = [float(t) for t in sol.extra["switching_times_s"].split(",")]
    np.testing.assert_allclose(times, F8_SWITCH_TIMES_S, atol=5e-3)  # ill-conditioned at the optimum
    assert sol.end_time_s == pytest.approx(sol.interval_s.sum())
    assert sol.w[0, 1] == 1.0  # +xi first


def test_the_rocket_car_reaches_t_2_with_its_switch_at_1():
    problem = formulations.build(ROCKET)
    sol = solvers.create("sto").compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "ok"
    assert sol.end_time_s == pytest.approx(DOUBLE_INTEGRATOR_MIN_TIME_S, rel=1e-3)
    assert float(sol.extra["switching_times_s"]) == pytest.approx(1.0, abs=1e-3)
    np.testing.assert_allclose(exact_final_state(sol.w, sol.interval_s), 0.0, atol=1e-6)
    traj = open_loop(problem, solvers.create("sto").compile(problem))
    np.testing.assert_allclose(traj.t_s, np.r_[0.0, np.cumsum(traj.interval_s)])  # the plan's own grid
    assert traj.t_s[-1] == pytest.approx(sol.end_time_s)


def test_a_fixed_horizon_plan_improves_to_the_continuous_time_optimum():
    """The fixed-time F-8 (min ||x(T)||^2 at T = 3.78086): 0 is reachable with three switches, which a
    uniform grid cannot place; sto moves cia's switches there."""
    row_cia, _ = run_case(Case("f8_aircraft", "cia", {}, "open_loop"))
    row_sto, _ = run_case(Case("f8_aircraft", "sto", {}, "open_loop"))
    assert row_sto["status"] == "ok" and row_sto["switches"] <= 3
    assert row_sto["cost"] < 1e-8 < row_cia["cost"]


def test_a_stage_that_shrinks_to_zero_is_dropped():
    """brake, accelerate, brake: the last stage is of no use (the rocket is at rest at T = 2), so it
    shrinks to nothing, is dropped, and the plan ends with one switch."""
    problem = formulations.build(ROCKET)
    compiled = solvers.create("sto").compile(problem)
    brake, accelerate = np.eye(2)
    modes, counts = np.array([brake, accelerate, brake]), np.array([8, 8, 4])
    durations = np.array([0.8, 0.8, 0.4])
    u = np.zeros((problem.n_intervals, 0))
    res, w, h = compiled._optimise(problem.x0, 0.0, problem.p_default, modes, counts, durations, u)
    assert res.status == "ok"
    assert stages_of(w)[-1] == 1  # two stages left
    assert h.sum() == pytest.approx(DOUBLE_INTEGRATOR_MIN_TIME_S, rel=1e-6)
    np.testing.assert_allclose(exact_final_state(w, h), 0.0, atol=1e-6)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.0, 100.0), min_size=1, max_size=12), st.integers(0, 40))
def test_intervals_are_shared_out_in_proportion_with_at_least_one_each(durations, extra):
    durations = np.array(durations)
    n = len(durations) + extra
    counts = allocate_intervals(durations, n)
    assert counts.sum() == n and (counts >= 1).all()
    if durations.sum() > 0:
        share = durations / durations.sum() * (n - len(durations))
        assert (np.abs(counts - 1 - share) < 1.0 + 1e-9).all()  # largest remainder: within one


def test_more_stages_than_intervals_is_an_error():
    with pytest.raises(ValueError, match="do not fit"):
        allocate_intervals(np.ones(5), 4)


def test_the_stage_rows_tie_the_intervals_of_one_stage():
    problem = formulations.build(ROCKET)
    nlp = StageNlp(problem)
    assert len(nlp.idx_h) == problem.n_intervals and (nlp.lbx[nlp.idx_h] == 0).all()
    nlp.set_stages(np.repeat([0, 1], [5, 15]))
    rows = nlp.idx_g["stage"].ravel()
    assert np.isinf(nlp.lbg[rows][4]) and (nlp.lbg[rows][np.arange(19) != 4] == 0).all()
    (row,) = nlp.idx_g["horizon"].ravel()
    assert (nlp.lbg[row], nlp.ubg[row]) == problem.free_end_time


def test_mode_rules_are_declined_with_a_reason():
    problem = formulations.build(ROCKET).with_changes(free_end_time=None, mode_rules=ModeRules(min_up_s=0.5))
    with pytest.raises(SolverError, match="mode rules"):
        solvers.create("sto").compile(problem)


@pytest.mark.parametrize("option", ["plan=sto", "plan=cia[method=milp]", "starts=-1", "min_stage_s=-1"])
def test_bad_options_are_refused(option):
    key, value = option.split("=", 1)
    with pytest.raises(SolverError):
        solvers.create("sto", **{key: value})


@pytest.mark.parametrize(
    "interval_s", [np.ones(3), np.full(20, np.nan), np.r_[-1.0, np.ones(19)], np.zeros(20)], ids=str
)
def test_malformed_interval_durations_are_named(interval_s):
    problem = formulations.build(ROCKET)
    sol = Solution("ok", np.tile([1.0, 0.0], (20, 1)), np.zeros((20, 0)), interval_s=interval_s)
    assert "interval durations" in _valid_plan(problem, sol)


def test_when_the_rounds_run_out_the_plan_is_the_one_last_solved():
    """With one round per start, a start whose grid a further round would share out again must come
    back as solved (modes, durations and controls together), not as a re-gridded plan no solve saw."""
    problem = formulations.build("f8_aircraft")
    compiled = solvers.create("sto", max_rounds=1).compile(problem)
    inner, seen = compiled._optimise, []

    def checked(*args):
        found = inner(*args)
        if found is not None:
            res, w, h = found
            seen.append((np.array_equal(np.rint(res.w), w), np.allclose(h, res.primal[compiled.nlp.idx_h])))
        return found

    compiled._optimise = checked
    sol = compiled.solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "ok" and seen and all(a and b for a, b in seen), seen
    assert sol.interval_s.sum() == pytest.approx(problem.horizon_s)


def test_sto_runs_open_loop_only():
    row, _ = run_case(Case("f8_aircraft", "sto", {}, "closed_loop"))
    assert row["status"] == "error" and "does not run closed loop" in row["error"]
