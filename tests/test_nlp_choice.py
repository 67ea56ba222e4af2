"""``nlp=auto``: the compile-time choice between fatrop and Ipopt, on the rule (synthetic warm-ups)
and on problems where the answer is known (fatrop stalls on a singular relaxed Hessian; it is
clearly the better one on the paper's separable robots)."""

from __future__ import annotations

import re

import numpy as np
import pytest

import formulations
import solvers
from benchmark.simulate import closed_loop
from solvers.mpc.nlp_choice import AUTO_FATROP_BUDGET, IPOPT_MARGIN, WARMUP_SAMPLES, Trial, clearly_fatrop, decide
from tests_helpers import toy_problem


def trial(solver, iterations, times_ms, samples=100, stalled=""):
    return Trial(solver, list(iterations), list(times_ms), samples, stalled)


def test_a_stalled_fatrop_gives_ipopt_and_a_stalled_pair_keeps_fatrop():
    stalled = trial("fatrop", [3001], [400.0], stalled="needed 3001 iterations at x0 (Maximum_Iterations_Exceeded)")
    assert decide(stalled, trial("ipopt", [17, 2], [5.0, 1.0]))[0] == "ipopt"
    assert decide(stalled, trial("ipopt", [300], [90.0], stalled="needed 300"))[0] == "fatrop"


def test_ipopt_wins_a_closed_loop_estimate_only_by_the_margin():
    fatrop = trial("fatrop", [10, 4, 4], [5.0, 2.0, 2.0])  # 0.5 ms per iteration
    close = trial("ipopt", [10, 3, 3], [7.0, 1.8, 1.8])  # 0.9 of fatrop's estimate: keep fatrop
    better = trial("ipopt", [10, 1, 1], [7.0, 0.6, 0.6])  # 0.31 of it: ipopt
    assert decide(fatrop, close)[0] == "fatrop"
    solver, why = decide(fatrop, better)
    assert solver == "ipopt" and "estimated at 0.3" in why
    assert better.estimate_ms == pytest.approx(7.0 + 99 * 0.6)


def test_ipopt_wins_when_fatrops_iterations_are_not_cheaper_and_its_warm_starts_take_more():
    fatrop = trial("fatrop", [18, 4, 2, 2], [280.0, 60.0, 30.0, 30.0])  # 15.6 ms per iteration
    ipopt = trial("ipopt", [18, 2, 2, 1], [290.0, 32.0, 32.0, 17.0])  # 16.1 ms per iteration
    assert fatrop.ms_per_iteration / ipopt.ms_per_iteration > IPOPT_MARGIN
    solver, why = decide(fatrop, ipopt)
    assert solver == "ipopt" and "iterations cost" in why


def test_a_fatrop_warm_up_in_one_iteration_per_warm_solve_needs_no_ipopt_trial():
    assert clearly_fatrop(trial("fatrop", [11, 1, 1, 1], [5.0, 0.7, 0.7, 0.7]))
    assert not clearly_fatrop(trial("fatrop", [11, 2, 1, 1], [5.0, 0.9, 0.7, 0.7]))
    assert decide(trial("fatrop", [11, 1], [5.0, 0.7]), None)[0] == "fatrop"


def test_auto_takes_ipopt_where_fatrop_stalls_and_says_why_in_every_step():
    """A relaxed Hessian singular in the modes: three modes where 'coast' is the mix of the others."""
    import casadi as ca

    from formulations import ModeGroup, Problem

    x, w, t = ca.SX.sym("x", 2), ca.SX.sym("w", 3), ca.SX.sym("t")
    problem = Problem(
        name="cart",
        scenario="cart",
        x=x,
        w=w,
        t=t,
        drift=ca.vertcat(x[1], 0),
        mode_dynamics=[ca.vertcat(0, 1), ca.vertcat(0, 0), ca.vertcat(0, -1)],
        mode_groups=[ModeGroup("drive", ("accelerate", "coast", "brake"))],
        state_names=["p", "v"],
        x0=[0, 0],
        x_lb=[-np.inf, -1],
        x_ub=[np.inf, 1],
        horizon_s=4.0,
        n_intervals=40,
        stage_cost=(x[0] - 2) ** 2,
        integrator="rk4",
        t_final_s=0.5,
    )
    compiled = solvers.create("sur").compile(problem)
    assert compiled.nlp_solver == "ipopt"
    assert compiled.nlp_choice.startswith("ipopt: fatrop needed") and "iterations at x0" in compiled.nlp_choice
    traj = closed_loop(problem, compiled)
    frame = traj.to_frame(problem)
    assert set(frame["solver_nlp"].iloc[:-1]) == {"ipopt"}
    assert frame["solver_nlp_choice"].iloc[0] == compiled.nlp_choice
    fatrop = solvers.create("sur", nlp="fatrop").compile(problem)  # given explicitly: no choice, no warm-up
    assert fatrop.nlp_solver == "fatrop" and fatrop.nlp_choice == ""
    first = fatrop.solve(problem.x0, 0.0, problem.p_default)
    assert first.iterations > AUTO_FATROP_BUDGET  # the stall the choice avoids


def test_auto_keeps_fatrop_on_the_papers_robots_measured_once_for_every_agent():
    compiled = solvers.create("sur").compile(formulations.build("nsb_static"))
    assert compiled.nlp_solver == "fatrop" and compiled.mpc.decomposed
    assert compiled.nlp_choice.startswith("fatrop: ")
    choices = [part.choice for part in compiled.mpc.parts]
    assert choices[1:] == ["robot1's measured choice, for every agent"] * 2


# --------------------------------------------------------------------------- warm_start=auto
def test_auto_warm_start_keeps_the_shift_where_simulating_the_plan_misses_its_terminal_constraint():
    """Fuller's problem must end at its target: the plan simulated from the measured state misses
    it, and its warm-started solves take more iterations than the shifted plan's; the warm-up sees
    that and keeps ``shift``. The soft variant (a terminal cost instead) does not."""
    hard = solvers.create("sur").compile(formulations.build("fuller"))
    assert hard.warm_start == "shift" and hard.warm_start_choice.startswith("shift: ")
    counts = [int(i) for i in re.findall(r"\d+", hard.warm_start_choice.split("(", 1)[1])]
    simulate, shift = counts[:WARMUP_SAMPLES], counts[WARMUP_SAMPLES:]
    assert sum(shift) < sum(simulate)
    soft = solvers.create("sur").compile(formulations.build("fuller_soft"))
    assert soft.warm_start == "simulate" and soft.warm_start_choice.startswith("simulate: ")


def test_auto_warm_start_is_measured_on_the_first_robot_recorded_and_used_for_every_robot():
    problem = formulations.build("nsb_static", t_final_s=0.25)
    compiled = solvers.create("sur").compile(problem)
    assert compiled.warm_start == "simulate"
    assert {part.settings.warm_start for part in compiled.mpc.parts} == {"simulate"}
    assert [part.warm_choice for part in compiled.mpc.parts][1:] == ["robot1's measured choice, for every agent"] * 2
    frame = closed_loop(problem, compiled).to_frame(problem)
    assert set(frame["solver_warm_start"].iloc[:-1]) == {"simulate"}
    assert frame["solver_warm_start_choice"].iloc[0] == compiled.warm_start_choice
    given = solvers.create("sur", warm_start="shift").compile(problem)  # given: no warm-up, no column
    assert given.warm_start == "shift" and given.warm_start_choice == ""
    assert "solver_warm_start" not in closed_loop(problem, given).to_frame(problem)


def test_auto_warm_start_keeps_the_shift_when_the_cold_solve_fails():
    compiled = solvers.create("sur").compile(toy_problem(hard_lower=2.0))  # infeasible
    assert compiled.warm_start == "shift" and "did not converge" in compiled.warm_start_choice


def test_auto_warm_start_is_the_shift_for_rti_and_a_free_end_time_without_a_warm_up():
    """RTI linearises at the shifted plan, and a free end time's simulate is the shift: neither
    runs the warm-up, both record shift."""
    rti = solvers.create("sur", rti=True).compile(formulations.build("nsb_static", t_final_s=0.25))
    assert rti.warm_start == "shift" and rti.warm_start_choice == ""
    free = solvers.create("sur").compile(formulations.build("double_integrator_min_time"))
    assert free.warm_start == "shift" and "horizon is free" in free.warm_start_choice
