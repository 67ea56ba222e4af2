"""One MPC step of every backend on the paper's problem, and whole closed-loop runs.

The step: 3 robots, N = 60, at t = 4.3 s with robot 1 1.2 m from its obstacle (sensed), after one
warm-up solve from the same state (as in the loop). extra_info evaluates the plan the step
returns, applied over the horizon (``benchmark.simulate.open_loop`` from that state and time).
Exact methods get a 5 s limit per step: they show how far they are from real time.
"""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from benchmark.run.simulate import closed_loop, open_loop
from solvers.base import STATUSES
from tests_helpers import bench_info

NEAR_OBSTACLE_X = np.array([9.2, 9.6, 6.0, 10.8, 14.2, 9.0])
T_NEAR_S = 4.3
STEP_BACKENDS = [
    "sur",
    "cia",
    "logic",
    "fixed[mode=A]",
    "bnb[time_limit_s=5]",
    "bonmin[time_limit_s=5]",
    "scip[time_limit_s=5]",
]


@pytest.mark.parametrize("spec", STEP_BACKENDS)
def test_bench_mpc_step(benchmark, static_problem, spec):
    name, options = solvers.parse_spec(spec)
    if not solvers.availability(name):
        pytest.skip(f"{name}: {solvers.availability(name).value}")
    problem = static_problem
    compiled = solvers.create(name, **options).compile(problem)
    p = problem.environment.measure(T_NEAR_S, NEAR_OBSTACLE_X, {})
    assert p[4] == 1.0  # robot 1 senses its obstacle: a real decision
    compiled.solve(NEAR_OBSTACLE_X, T_NEAR_S, p)  # warm start, as in the loop
    sol = benchmark.pedantic(
        compiled.solve,
        args=(NEAR_OBSTACLE_X, T_NEAR_S, p),
        rounds=5 if name in ("sur", "cia", "logic", "fixed") else 1,
        iterations=1,
        warmup_rounds=0,
    )
    benchmark.extra_info.update(backend=spec, step_status=sol.status)
    if sol.status not in ("ok", "limit"):  # e.g. SCIP finds no plan within its limit: say so
        benchmark.extra_info.update(status=sol.status, cost=None, switches=None, max_violation=None)
        assert sol.status in STATUSES and name in ("bnb", "bonmin", "scip"), sol.message
        return
    benchmark.extra_info.update(bench_info(problem, open_loop(problem, compiled, x0=NEAR_OBSTACLE_X, t0_s=T_NEAR_S)))
    assert sol.w.shape == (problem.n_intervals, problem.nw)


def test_bench_highs_declines_the_nonlinear_paper_problem(static_problem):
    """HiGHS solves linear models only: on the paper's problem it refuses, saying why (no benchmark)."""
    with pytest.raises(solvers.SolverError, match="not linear"):
        solvers.create("highs").compile(static_problem)


@pytest.mark.parametrize("spec", ["sur", "logic"])
def test_bench_closed_loop(benchmark, static_problem, spec, enabled):
    """The whole paper run: 12 s at 20 Hz, 240 MPC steps (one round when measuring)."""
    problem = static_problem if enabled else static_problem.with_changes(t_final_s=1.0)
    compiled = solvers.create(spec).compile(problem)
    traj = benchmark.pedantic(closed_loop, args=(problem, compiled), rounds=1, iterations=1)
    info = bench_info(problem, traj)
    benchmark.extra_info.update(info, mean_step_ms=float(traj.step_ms.mean()), max_step_ms=float(traj.step_ms.max()))
    assert info["status"] == "ok" and info["n_steps"] == round(problem.t_final_s / problem.dt_s)
