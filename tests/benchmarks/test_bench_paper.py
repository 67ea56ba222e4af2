"""pytest-benchmark: speed is measured here, never asserted in unit tests.

In the normal test run benchmarks are disabled (each body runs once, as a test). To measure:
``pytest tests/benchmarks --benchmark-enable --benchmark-only``.
"""

from __future__ import annotations

import numpy as np
import pytest

import formulations
import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import closed_loop
from solvers.rounding import is_sos1, sur


@pytest.fixture(scope="module")
def static_problem():
    return formulations.build("nsb_static")


def test_bench_sur_mpc_step_near_an_obstacle(benchmark, static_problem):
    """One warm-started step of the paper's MPC (3 robots, N = 60) with robot 1 next to its obstacle."""
    problem = static_problem
    compiled = solvers.get("sur")().compile(problem)
    x = np.array([9.2, 9.6, 6.0, 10.8, 14.2, 9.0])  # robot 1 1.2 m from (10, 10.5): sensed
    p = problem.environment.measure(4.3, x, {})
    assert p[4] == 1.0
    compiled.solve(x, 4.3, p)  # warm start as in the loop
    sol = benchmark(compiled.solve, x, 4.3, p)
    benchmark.extra_info.update(status=sol.status, relaxed_cost=sol.relaxed_objective, iterations=sol.iterations)
    assert sol.status == "ok" and is_sos1(sol.w.T[problem.group_slices[0]])


def test_bench_sum_up_rounding(benchmark):
    rng = np.random.default_rng(0)
    w_rel = rng.dirichlet(np.ones(3), size=60).T
    w = benchmark(sur, w_rel, 0.05)
    assert is_sos1(w)


def test_bench_logic_closed_loop(benchmark, static_problem):
    compiled = solvers.get("logic")().compile(static_problem)
    traj = benchmark.pedantic(closed_loop, args=(static_problem, compiled), rounds=3, iterations=1)
    row = metrics(static_problem, traj)
    benchmark.extra_info.update(
        cost=row["cost"], switches=row["switches"], max_violation=row["max_violation"], status="ok"
    )
    assert row["n_steps"] == 240
