"""One open-loop solve (relaxed NLP + SUR, the ``sur`` backend; with continuous controls re-solved
with the rounded modes fixed) per mintOC problem of the ``mintoc`` suite; extra_info
holds the plan's cost, switches and violation on the plant."""

from __future__ import annotations

import numpy as np
import pytest

import formulations
import solvers
from benchmark.planning.suite import SuiteError, builtin_suite
from benchmark.run.simulate import open_loop
from tests_helpers import bench_info


def _mintoc_scenarios() -> list[str]:
    try:
        suite = builtin_suite("mintoc")
    except SuiteError:
        return []
    return list(dict.fromkeys(s for m in suite.matrices for s in m.scenario_names))


SCENARIOS = _mintoc_scenarios()


@pytest.mark.skipif(not SCENARIOS, reason="no mintoc suite (benchmark/suites/mintoc.toml)")
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_bench_open_loop_sur(benchmark, scenario):
    problem = formulations.build(scenario)
    compiled = solvers.create("sur").compile(problem)
    traj = benchmark.pedantic(open_loop, args=(problem, compiled), rounds=3, iterations=1)
    info = bench_info(problem, traj)
    benchmark.extra_info.update(info, relaxed_cost=float(traj.relaxed_objective[0]))
    assert info["status"] == "ok" and np.isfinite(info["cost"])
    # (no cost >= relaxed check: the plant may integrate more finely than the NLP, e.g. Egerstedt)
