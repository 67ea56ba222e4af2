"""Fleet-scale MPC: whole closed loops of ``sur`` on ``nsb_crossing_30`` and ``nsb_crossing_100``
(N = 60, T = 3 s, 20 Hz, the paper's grid), the paper-faithful baseline on 30 robots measured in
the same run.

Configurations: the default ``sur`` (NLP functions compiled to C, one library per robot shape;
the robots' NLPs of a sample on all cores), the same on one core (``workers=1``), the same
interpreted on one core (the reference plan), and ``sur[preset=paper]`` (one NLP for all robots,
Ipopt defaults). Each entry stores its quality, mean/max step (ms, all robots, first sample
included), compile_s and, on 30 robots, the baseline's mean step and the speed-up; it asserts
that the plan applied at every sample is the interpreted serial run's (the quality is the same).
Measure with::

    pytest -o addopts="" tests/benchmarks/test_bench_fleet.py --benchmark-enable --benchmark-only

In the normal run each body runs once on a 0.25 s closed loop (5 samples), interpreted.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import formulations
import solvers
from benchmark.run.simulate import closed_loop
from tests_helpers import bench_info

BASELINE = "sur[preset=paper]"
REFERENCE = "sur[jit=off,workers=1]"
CONFIGS = {"default": "sur", "serial": "sur[workers=1]", "interpreted": REFERENCE, "baseline": BASELINE}
CASES = [(30, config) for config in CONFIGS] + [(100, config) for config in CONFIGS if config != "baseline"]

_RUNS: dict = {}
"""Closed loops of the reference and the baseline per (robots, t_final_s), run once per session."""


def _problem(n_robots: int, enabled: bool):
    return formulations.build(
        f"nsb_crossing_{n_robots}", n_intervals=60, horizon_s=3.0, t_final_s=12.0 if enabled else 0.25
    )


def _compiled(spec: str, problem) -> tuple:
    name, options = solvers.parse_spec(spec)
    start = time.perf_counter()
    compiled = solvers.create(name, **options).compile(problem)
    return compiled, time.perf_counter() - start


def _once(spec: str, problem):
    key = (spec, problem.scenario, problem.t_final_s)
    if key not in _RUNS:
        _RUNS[key] = closed_loop(problem, _compiled(spec, problem)[0])
    return _RUNS[key]


@pytest.mark.parametrize(("n_robots", "config"), CASES)
def test_bench_fleet_closed_loop(benchmark, enabled, monkeypatch, n_robots, config):
    if enabled:  # the defaults users get: jit=auto compiles the NLP functions (cached on disk)
        monkeypatch.delenv("MIOCP_BENCH_JIT", raising=False)
    problem = _problem(n_robots, enabled)
    reference = _once(REFERENCE, problem)
    compiled, compile_s = _compiled(CONFIGS[config], problem)
    traj = benchmark.pedantic(closed_loop, args=(problem, compiled), rounds=1, iterations=1)
    info = bench_info(problem, traj)
    mean_ms, max_ms = float(traj.step_ms.mean()), float(traj.step_ms.max())
    extra = {}
    if n_robots == 30:
        base = _once(BASELINE, problem) if config != "baseline" else traj
        extra = {"baseline_mean_step_ms": float(base.step_ms.mean()), "speedup_mean": base.step_ms.mean() / mean_ms}
    benchmark.extra_info.update(
        info, config=config, solver=CONFIGS[config], robots=n_robots, mean_step_ms=mean_ms,
        max_step_ms=max_ms, first_step_ms=float(traj.step_ms[0]), compile_s=compile_s, **extra,
    )  # fmt: skip
    assert info["status"] == "ok" and info["n_steps"] == round(problem.t_final_s / problem.dt_s)
    if config != "baseline":  # the same plan as the interpreted serial loop, sample by sample
        np.testing.assert_array_equal(traj.w, reference.w)
