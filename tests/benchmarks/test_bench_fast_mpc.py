"""Fast MPC: whole closed-loop runs of ``sur`` configurations against the paper-faithful
baseline, both measured in the same benchmark run.

The paper's benchmark: ``nsb_static`` and ``nsb_dynamic``, 3 robots, N = 60, 12 s at 20 Hz (240
samples). The baseline is ``sur[preset=paper]``: one centralized NLP for all robots, Ipopt with
its default options, warm-started from the previous sample's solution without shifting. Each
entry benchmarks one configuration's closed loop and stores in extra_info its quality (cost,
switches, max_violation, status), mean and max step (ms, all robots together, first sample
included), compile_s, and the baseline's mean/max step measured right before in the same test,
with the speed-up (baseline mean / mean). Measure with::

    pytest tests/benchmarks/test_bench_fast_mpc.py --benchmark-enable --benchmark-only

In the normal (--benchmark-disable) run each body runs once on a 0.5 s closed loop (10 samples),
interpreted (tests/conftest.py sets MIOCP_BENCH_JIT=off: no gcc in CI); measured runs use the
real default, whose NLP functions are compiled to C on first use and cached.
"""

from __future__ import annotations

import time

import pytest

import formulations
import solvers
from benchmark.run.simulate import closed_loop
from tests_helpers import bench_info

BASELINE = "sur[preset=paper]"
CONFIGS = {
    "baseline": BASELINE,
    "fast": "sur",  # the default: per robot, fatrop, shifted warm start, compiled C
    "fast_two_cores": "sur[workers=2]",  # the same, the robots' NLPs in two processes
    "fast_interpreted": "sur[jit=off]",  # the same, NLP functions interpreted by CasADi
    "centralized_fatrop": "sur[decompose=false]",
    "ipopt_per_robot": "sur[nlp=ipopt]",
    "rti": "sur[rti=true]",  # one SQP step per sample
}


_BASELINE_RUNS: dict = {}
"""The baseline's closed loop per (scenario, t_final_s), run once per session: every configuration
of this run is compared with the same baseline measurement."""


def _baseline(problem):
    key = (problem.scenario, problem.t_final_s)
    if key not in _BASELINE_RUNS:
        compiled, _ = _run(BASELINE, problem)
        _BASELINE_RUNS[key] = closed_loop(problem, compiled)
    return _BASELINE_RUNS[key]


def _run(spec: str, problem) -> tuple:
    name, options = solvers.parse_spec(spec)
    start = time.perf_counter()
    compiled = solvers.create(name, **options).compile(problem)
    return compiled, time.perf_counter() - start


@pytest.mark.parametrize("scenario", ["nsb_static", "nsb_dynamic"])
@pytest.mark.parametrize("config", list(CONFIGS))
def test_bench_fast_mpc_closed_loop(benchmark, enabled, monkeypatch, scenario, config):
    if enabled:  # measure the defaults users get: jit=auto compiles the NLP functions (cached on disk)
        monkeypatch.delenv("MIOCP_BENCH_JIT", raising=False)
    problem = formulations.build(scenario) if enabled else formulations.build(scenario, t_final_s=0.5)
    base = _baseline(problem)  # measured in this run, on this machine: the ratio is what counts
    compiled, compile_s = _run(CONFIGS[config], problem)
    traj = benchmark.pedantic(closed_loop, args=(problem, compiled), rounds=1, iterations=1)
    info = bench_info(problem, traj)
    mean_ms, max_ms = float(traj.step_ms.mean()), float(traj.step_ms.max())
    benchmark.extra_info.update(
        info,
        config=config,
        solver=CONFIGS[config],
        mean_step_ms=mean_ms,
        max_step_ms=max_ms,
        first_step_ms=float(traj.step_ms[0]),
        compile_s=compile_s,
        baseline_mean_step_ms=float(base.step_ms.mean()),
        baseline_max_step_ms=float(base.step_ms.max()),
        speedup_mean=float(base.step_ms.mean()) / mean_ms,
        nlp_iterations=int(sum(step.get("nlp_iterations", 0) for step in traj.extra["steps"])),
    )
    assert info["status"] == "ok" and info["n_steps"] == round(problem.t_final_s / problem.dt_s)


@pytest.mark.parametrize("config", ["baseline", "fast"])
def test_bench_fast_mpc_step_near_an_obstacle(benchmark, static_problem, config):
    """One warm-started sample with robot 1 1.2 m from its obstacle (as in test_bench_paper)."""
    import numpy as np

    x = np.array([9.2, 9.6, 6.0, 10.8, 14.2, 9.0])
    p = static_problem.environment.measure(4.3, x, {})
    compiled, _ = _run(CONFIGS[config], static_problem)
    compiled.solve(x, 4.3, p)  # the warm start, as in the loop
    sol = benchmark(compiled.solve, x, 4.3, p)
    benchmark.extra_info.update(
        config=config, status=sol.status, relaxed_cost=sol.relaxed_objective, iterations=sol.iterations
    )
    assert sol.status == "ok"
