"""``nlp=auto``: the compile-time choice between fatrop and Ipopt, on the rule (synthetic warm-ups)
and on problems where the answer is known (fatrop stalls on a singular relaxed Hessian; it is
clearly the better one on the paper's separable robots); and the fallback to the other NLP solver
on a sample the chosen one fails."""

from __future__ import annotations

import re

import casadi as ca
import numpy as np
import pytest

import formulations
import solvers
from benchmark.run.simulate import closed_loop
from formulations import ModeGroup, Problem
from solvers.mpc.nlp_choice import AUTO_FATROP_BUDGET, IPOPT_MARGIN, WARMUP_SAMPLES, Trial, clearly_fatrop, decide
from tests_helpers import toy_problem


def trial(solver, iterations, times_ms, samples=100, failed=""):
    return Trial(solver, list(iterations), list(times_ms), samples, failed)


def cart() -> Problem:
    """A relaxed Hessian singular in the modes: three modes where 'coast' is the mix of the others
    (fatrop stalls at x0: 3001 iterations, not converged; Ipopt converges in 18)."""
    x, w, t = ca.SX.sym("x", 2), ca.SX.sym("w", 3), ca.SX.sym("t")
    return Problem(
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


def test_a_solver_that_failed_never_wins_over_one_that_converged_however_slowly():
    """The warm-up a user saw: fatrop at its iteration limit, Ipopt converged in 118 iterations
    (over AUTO_FATROP_BUDGET: slow, not failed) -> Ipopt; and the reverse -> fatrop."""
    limit = trial("fatrop", [3001], [400.0], failed="did not converge at x0 (Maximum_Iterations_Exceeded)")
    slow_ipopt = trial("ipopt", [118, 3, 2, 2, 2, 2], [60.0, 2.0, 1.5, 1.5, 1.5, 1.5])
    assert slow_ipopt.slow and not slow_ipopt.failed
    solver, why = decide(limit, slow_ipopt)
    assert solver == "ipopt"
    assert "Maximum_Iterations_Exceeded" in why and "118+3+2+2+2+2 iterations" in why and "cold 60.0 ms" in why
    failed_ipopt = trial("ipopt", [3000], [900.0], failed="did not converge at x0 (Maximum_Iterations_Exceeded)")
    slow_fatrop = trial("fatrop", [379, 5, 4, 5, 5, 4], [70.0, 9.0, 8.0, 9.0, 9.0, 8.0])
    solver, why = decide(slow_fatrop, failed_ipopt)
    assert solver == "fatrop" and why.startswith("fatrop: Ipopt did not converge") and "379+5+4" in why


def test_when_both_fail_ipopt_is_chosen_for_its_time_limit_and_restoration():
    fatrop = trial("fatrop", [3001], [400.0], failed="did not converge at x0 (Maximum_Iterations_Exceeded)")
    ipopt = trial("ipopt", [40], [30.0], failed="did not converge at x0 (Infeasible_Problem_Detected)")
    solver, why = decide(fatrop, ipopt)
    assert solver == "ipopt" and "both failed" in why
    assert "Maximum_Iterations_Exceeded" in why and "Infeasible_Problem_Detected" in why
    assert "wall-time limit" in why and "restoration" in why


def test_a_slow_but_converged_fatrop_is_compared_by_its_estimate_and_never_clear():
    """Over the budget at x0 is no failure: the closed-loop estimates decide (here fatrop's warm
    solves win), but Ipopt is always measured too."""
    slow = trial("fatrop", [379, 1, 1, 1, 1, 1], [40.0, 0.5, 0.5, 0.5, 0.5, 0.5])
    assert slow.slow and not clearly_fatrop(slow)
    ipopt = trial("ipopt", [18, 3, 3, 3, 3, 3], [9.0, 1.2, 1.2, 1.2, 1.2, 1.2])
    solver, why = decide(slow, ipopt)
    assert solver == "fatrop" and "estimated at" in why
    assert ipopt.estimate_ms / slow.estimate_ms == pytest.approx((9.0 + 99 * 1.2) / (40.0 + 99 * 0.5))


def test_a_cold_solve_over_the_budget_is_timed_once_and_a_limit_is_a_failure():
    """The cold solve at x0 is timed as the best of WARMUP_REPEATS, unless it took more than
    AUTO_FATROP_BUDGET iterations (egerstedt: fatrop's 379 took 6.6 s, interpreted)."""
    from types import SimpleNamespace

    from solvers.mpc.nlp_choice import WARMUP_REPEATS, run_trial
    from solvers.mpc.settings import NlpSettings

    class Part:
        def __init__(self, iterations):
            self.iterations, self.calls, self.nlp = iterations, 0, SimpleNamespace(problem=toy_problem())

        def use_settings(self, settings):
            self.settings = settings

        def solve_sample(self, x0, t0_s, p):
            self.calls += 1
            return SimpleNamespace(
                iterations=self.iterations,
                status="limit",
                return_status="Maximum_Iterations_Exceeded",
                primal=x0,
                solver="fatrop",
            )

    for iterations, calls in ((3001, 1), (40, WARMUP_REPEATS)):
        part = Part(iterations)
        trial = run_trial(part, NlpSettings(nlp="fatrop", warm_start="shift"))
        assert part.calls == calls and trial.iterations == [iterations] and not trial.slow
        assert trial.failed == f"did not converge at x0 (Maximum_Iterations_Exceeded after {iterations} iterations)"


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
    """Without the fallback fatrop's warm-up fails at x0 (3001 iterations); with it (the default)
    fatrop stops at its budget, Ipopt solves that sample, and the estimates choose Ipopt."""
    problem = cart()
    alone = solvers.create("sur", nlp_fallback=False, jit=False).compile(problem)
    assert re.match(
        r"ipopt: fatrop did not converge at x0 \(Maximum_Iterations_Exceeded after 3001 iterations\); "
        r"Ipopt converged: cold [\d.]+ ms, warm [\d.]+ ms each \(18\+",
        alone.nlp_choice,
    ), alone.nlp_choice
    compiled = solvers.create("sur").compile(problem)
    assert compiled.nlp_solver == "ipopt"
    fatrop = re.search(
        r"fatrop cold [\d.]+ ms, warm [\d.]+ ms each \((\d+)\+[\d+]+ iterations, (\d+) of them", compiled.nlp_choice
    )
    assert fatrop is not None, compiled.nlp_choice
    assert 101 < int(fatrop.group(1)) < 101 + 100 and int(fatrop.group(2)) >= 1  # its 101, then Ipopt's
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


def test_auto_chooses_ipopt_where_a_tight_iteration_limit_fails_fatrop_and_both_fail_an_infeasible_problem():
    compiled = solvers.get("sur")(max_iter=30, jit=False, nlp_fallback=False).compile(cart())
    assert compiled.nlp_solver == "ipopt"
    assert compiled.nlp_choice.startswith("ipopt: fatrop did not converge at x0 (Maximum_Iterations_Exceeded")
    # with the fallback, fatrop's cold sample is 30 iterations then Ipopt's 19: a converged trial whose
    # estimate is compared (the choice is then a matter of measured times, not asserted here)
    rescued = solvers.get("sur")(max_iter=30, jit=False).compile(cart()).nlp_choice
    assert re.search(
        r"fatrop cold [\d.]+ ms, warm [\d.]+ ms each \(49\+[\d+]+ iterations, 1 of them by the fallback", rescued
    )
    infeasible = solvers.get("sur")(jit=False).compile(toy_problem(hard_lower=2.0))
    assert infeasible.nlp_solver == "ipopt" and infeasible.nlp_choice.startswith("ipopt: both failed in the warm-up")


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


# --------------------------------------------------------------------------- the fallback to the other NLP solver
def test_a_sample_fatrop_fails_is_solved_by_the_ipopt_fallback_built_at_compile_time(monkeypatch):
    """nlp=fatrop with an iteration limit fatrop cannot meet at x0 (Ipopt can): the first step is
    Ipopt's, counted with fatrop's iterations; the later ones, warm-started, fatrop's own. No
    nlpsol is made during the loop."""
    from solvers.transcription.nlp import RelaxedNlp

    problem = cart()
    sur = solvers.get("sur")
    alone = closed_loop(problem, sur(nlp="fatrop", max_iter=30, nlp_fallback=False, jit=False).compile(problem))
    ipopt = sur(nlp="ipopt", max_iter=30, jit=False).compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert alone.step_status[0] == "limit" and ipopt.status == "ok"
    made, create = [], RelaxedNlp.create_solver
    monkeypatch.setattr(RelaxedNlp, "create_solver", lambda nlp, *a, **k: made.append(a[0]) or create(nlp, *a, **k))
    compiled = sur(nlp="fatrop", max_iter=30, jit=False).compile(problem)
    assert "ipopt" in made and compiled.mpc.parts[0].fallback is not None
    made.clear()
    frame = closed_loop(problem, compiled).to_frame(problem).iloc[:-1]
    assert made == []
    assert set(frame["step_status"]) == {"ok"}
    assert frame["solver_nlp"].tolist() == ["ipopt"] + ["fatrop"] * (len(frame) - 1)
    assert frame["solver_nlp_iterations"].iloc[0] == alone.extra["steps"][0]["nlp_iterations"] + ipopt.iterations


def test_agents_that_share_a_solver_get_the_fallback_too():
    from solvers.mpc.fast_mpc import WarmStartedNlp
    from solvers.mpc.settings import NlpSettings
    from solvers.mpc.shared_shape import SharedShapeNlp

    problem = cart()
    for fallback, expect in ((True, ("ok", "ipopt")), (False, ("limit", "fatrop"))):
        settings = NlpSettings(nlp="fatrop", warm_start="shift", max_iter=30, nlp_fallback=fallback)
        base = WarmStartedNlp(problem, settings)
        agent = SharedShapeNlp(base, problem)
        res = agent.solve(problem.x0, 0.0, problem.p_default)
        assert (res.status, res.solver) == expect
        assert agent._last is res and base._last is None  # the agent's own warm start


def test_the_warm_up_pays_the_race_a_closed_loop_pays():
    """On a random switched problem whose fatrop warm solves stop at the race limit, the warm-up's
    warm samples are made as a closed loop makes them (the cold race included): fatrop's then cost
    thousands of iterations, and Ipopt is chosen. Measured only on the warm solves, fatrop looked
    as cheap as Ipopt there and was chosen, and its closed loop was 15 times slower."""
    from formulations.library.random_switched import random_switched

    compiled = solvers.create("sur", jit="off").compile(random_switched(seed=21))
    assert compiled.nlp_solver == "ipopt", compiled.nlp_choice
    fatrop = re.search(r"fatrop cold [^(]*\(([\d+]+) iterations[,)]", compiled.nlp_choice)
    assert fatrop is not None, compiled.nlp_choice
    warm = [int(i) for i in fatrop.group(1).split("+")[1:]]
    assert max(warm) > 15 + 1  # a warm solve stopped at cold_race_iter = 15, then raced


def test_a_warm_up_fatrop_never_returns_from_is_stopped_and_ipopt_runs_the_loop(monkeypatch):
    """The geared vehicle's drift (a square root of the speed) is NaN below standstill; braking
    in the warm-up drives fatrop's iterates there, and fatrop's inertia correction then never ends.
    The warm-up runs in a child process and is stopped at its limit; Ipopt (which backtracks from
    NaN) is chosen and runs the closed loop until the plant itself turns NaN."""
    from plugins_for_tests import geared_vehicle
    from solvers.mpc import fast_mpc

    monkeypatch.setattr(fast_mpc, "WARMUP_LIMIT_S", 5.0)
    problem = geared_vehicle()
    compiled = solvers.create("sur", jit=False).compile(problem)
    assert compiled.nlp_solver == "ipopt"
    assert compiled.nlp_choice.startswith("ipopt: the warm-up gave no answer within 5 s (stopped); fatrop has no")
    first = compiled.solve(problem.x0, 0.0, problem.p_default)
    assert first.status == "ok" and first.extra["nlp"] == "ipopt"
