"""``sur``'s defaults against its other converged configurations, on every library problem and the
example problem plugin, open and closed loop.

One entry per scenario. It compiles every configuration of :data:`CONFIGS` that applies, then
measures them interleaved, round after round, so that the machine's slow and fast periods fall
on all of them alike (on the shared 2-core VM one closed loop's mean step varies by up to 50 %
between two runs of the same configuration): open loop, one solve from x0 per configuration and
round (``OPEN_LOOP_ROUNDS``); closed loop, the whole run per configuration and round
(``CLOSED_LOOP_ROUNDS``; a configuration more than twice as slow as the best after a round is
not run again). Each configuration's time is its best round. extra_info holds them, the
default's ratio to the fastest per mode, and the default's NLP choice; at the end of a measured
run the terminal summary prints the ratios (the default is meant to be within 1.5 times of the
fastest). Measure with::

    pytest tests/benchmarks/test_bench_defaults.py --benchmark-enable --benchmark-only

The default is ``nlp=auto`` (fatrop, or Ipopt where a warm-up at compile time shows that fatrop
fails or is slower; see :mod:`solvers.mpc.nlp_choice`), ``jit=auto``. RTI and the paper-faithful
preset are not in the comparison: they solve another problem per sample (one SQP step) or are the
baseline the defaults are measured against in ``test_bench_fast_mpc``. In the normal test run
(benchmarks disabled) each body runs once on a small instance of its scenario, interpreted.
"""

from __future__ import annotations

import pytest

import formulations
from benchmark.run.simulate import closed_loop, open_loop
from formulations.library.mintoc import SCENARIOS as MINTOC_SCENARIOS
from formulations.library.nsb import SCENARIOS as NSB_SCENARIOS
from tests_helpers import DEFAULTS_TIMES, bench_info
from tools.defaults_study import CONFIGS, compile_config, interleaved

SEPARABLE = ("nsb_static", "nsb_dynamic", "nsb_crossing_3", "nsb_crossing_10", "nsb_crossing_30")
"""Scenarios of several agents that separate: they also get ``sur[decompose=false]`` (elsewhere
the NLP is one anyway; the test checks that these do separate)."""

SCENARIOS = [*NSB_SCENARIOS, *MINTOC_SCENARIOS[:7], "switched_double_integrator"]
"""Every NSB scenario, the original mintOC set and the example plugin's switched double integrator."""

SMALL = {
    "lotka_volterra": {"n_intervals": 12, "substeps": 10, "plant_substeps": 10, "horizon_s": 1.2},
    "lotka_volterra_multimode": {"n_intervals": 12, "horizon_s": 0.36},
    "f8_aircraft": {"n_intervals": 12, "horizon_s": 0.45},
    "double_tank": {"n_intervals": 12, "horizon_s": 1.2},
    "fuller": {"n_intervals": 12},
    "fuller_soft": {"n_intervals": 12},
    "egerstedt": {"n_intervals": 12},
    "switched_double_integrator": {"n_intervals": 12},
    "nsb_crossing_30": {"n_intervals": 10, "horizon_s": 0.5, "t_final_s": 0.5},
    "nsb_crossing_10": {"n_intervals": 10, "horizon_s": 0.5, "t_final_s": 0.5},
    "nsb_crossing_h3_10": {"n_intervals": 10, "horizon_s": 0.5, "t_final_s": 0.5},
    "nsb_crossing_h3_3": {"n_intervals": 10, "horizon_s": 0.5, "t_final_s": 0.5},
    "nsb_crossing_3": {"n_intervals": 10, "horizon_s": 0.5, "t_final_s": 0.5},
    "nsb_formation": {"n_intervals": 10, "horizon_s": 0.5, "t_final_s": 0.5},
}
"""The instance each body runs on in the normal test run (benchmarks disabled): a few intervals."""
CLOSED_LOOP_SMALL_S = {"nsb_static": 0.5, "nsb_dynamic": 0.5, "nsb_encounter": 0.25}

OPEN_LOOP_ROUNDS = 5
CLOSED_LOOP_ROUNDS = 3


def _problem(scenario: str, enabled: bool):
    if enabled:
        return formulations.build(scenario)
    options = dict(SMALL.get(scenario, {}))
    if scenario in CLOSED_LOOP_SMALL_S:
        options["t_final_s"] = CLOSED_LOOP_SMALL_S[scenario]
    return formulations.build(scenario, **options)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_bench_sur_defaults(benchmark, enabled, monkeypatch, scenario):
    if enabled:  # the defaults users get: jit=auto compiles the NLP functions (cached on disk)
        monkeypatch.delenv("MIOCP_BENCH_JIT", raising=False)
    problem = _problem(scenario, enabled)
    assert (problem.separability() == "" and problem.n_groups > 1) == (scenario in SEPARABLE), scenario
    configs = CONFIGS + (["sur[decompose=false]"] if scenario in SEPARABLE else [])
    built = {config: compile_config(config, problem) for config in configs}
    compiled = {config: solver for config, (solver, _) in built.items()}

    def one_solve(solver):
        traj = open_loop(problem, solver)
        return float(traj.step_ms[0]), bench_info(problem, traj)

    def one_run(solver):
        traj = closed_loop(problem, solver)
        return float(traj.step_ms.mean()), bench_info(problem, traj)

    def measure():
        return {
            "open_loop": interleaved(compiled, one_solve, OPEN_LOOP_ROUNDS if enabled else 1),
            "closed_loop": interleaved(compiled, one_run, CLOSED_LOOP_ROUNDS if enabled else 1),
        }

    results = benchmark.pedantic(measure, rounds=1, iterations=1)
    default = compiled["sur"]
    benchmark.extra_info.update(
        scenario=scenario,
        nlp=default.nlp_solver,
        nlp_choice=default.nlp_choice,
        compile_s={config: c for config, (_, c) in built.items()},
    )
    for mode, (times, quality) in results.items():
        fastest = min(times, key=times.get)
        DEFAULTS_TIMES[f"{scenario} {mode}"] = times
        benchmark.extra_info[mode] = {
            "ms": times,
            "fastest": fastest,
            "ratio": times["sur"] / times[fastest],
            "cost": {c: q["cost"] for c, q in quality.items()},
            "status": {c: q["status"] for c, q in quality.items()},
        }
        for config, info in quality.items():
            assert info["status"] in ("ok", "limit"), (scenario, config, mode)
