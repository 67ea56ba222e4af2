"""``sur``'s defaults against its other converged configurations, on every library problem and the
example problem plugin, open and closed loop.

Each (scenario, mode) is one pytest-benchmark group; within it every configuration of
:data:`CONFIGS` that applies. An open-loop entry times one solve from x0 (reset before each
round); a closed-loop entry runs the whole closed loop once and reports its mean step. At the end
of a measured run the terminal summary prints, per group, the default's time over the fastest
configuration's (the default is meant to be within 1.5 times of it). Measure with::

    pytest tests/benchmarks/test_bench_defaults.py --benchmark-enable --benchmark-only

The default is ``nlp=auto`` (fatrop, or Ipopt where a warm-up at compile time shows that fatrop
stalls or is slower; see :mod:`solvers.nlp_choice`), ``jit=auto``. RTI and the paper-faithful
preset are not in the comparison: they solve another problem per sample (one SQP step) or are the
baseline the defaults are measured against in ``test_bench_fast_mpc``. In the normal test run
(benchmarks disabled) each body runs once on a small instance of its scenario, interpreted.
"""

from __future__ import annotations

import time

import pytest

import formulations
import solvers
from benchmark.simulate import closed_loop, open_loop
from tests_helpers import DEFAULTS_TIMES, bench_info

CONFIGS = ["sur", "sur[nlp=fatrop]", "sur[nlp=ipopt]", "sur[jit=off]", "sur[nlp=fatrop,jit=off]",
           "sur[nlp=ipopt,jit=off]"]
"""The default first."""
SEPARABLE = ("nsb_static", "nsb_dynamic", "nsb_crossing_3", "nsb_crossing_10", "nsb_crossing_30")
"""Scenarios of several agents that separate: they also get ``sur[decompose=false]`` (elsewhere
the NLP is one anyway; the test checks that these do separate)."""

SCENARIOS = ["nsb_static", "nsb_dynamic", "nsb_encounter", "nsb_formation", "nsb_crossing_3", "nsb_crossing_10",
             "nsb_crossing_30", "nsb_crossing_h3_3", "nsb_crossing_h3_10", "lotka_volterra",
             "lotka_volterra_multimode", "egerstedt", "double_tank", "fuller", "fuller_soft", "f8_aircraft",
             "switched_double_integrator"]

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

_COMPILED: dict = {}


def _problem(scenario: str, enabled: bool):
    if enabled:
        return formulations.build(scenario)
    options = dict(SMALL.get(scenario, {}))
    if scenario in CLOSED_LOOP_SMALL_S:
        options["t_final_s"] = CLOSED_LOOP_SMALL_S[scenario]
    return formulations.build(scenario, **options)


def _compiled(scenario: str, config: str, problem, enabled: bool):
    """The configuration compiled once per (scenario, config) and session; open and closed loop share it."""
    key = (scenario, config, enabled)
    if key not in _COMPILED:
        name, options = solvers.parse_spec(config)
        start = time.perf_counter()
        compiled = solvers.create(name, **options).compile(problem)
        _COMPILED[key] = (compiled, time.perf_counter() - start)
    return _COMPILED[key]


CASES = [(s, c) for s in SCENARIOS for c in CONFIGS] + [(s, "sur[decompose=false]") for s in SEPARABLE]


@pytest.mark.parametrize("mode", ["open_loop", "closed_loop"])
@pytest.mark.parametrize("scenario, config", CASES)
def test_bench_sur_defaults(benchmark, enabled, monkeypatch, scenario, config, mode):
    if enabled:  # the defaults users get: jit=auto compiles the NLP functions (cached on disk)
        monkeypatch.delenv("MIOCP_BENCH_JIT", raising=False)
    problem = _problem(scenario, enabled)
    assert (problem.separability() == "" and problem.n_groups > 1) == (scenario in SEPARABLE), scenario
    benchmark.group = f"{scenario} {mode}"
    compiled, compile_s = _compiled(scenario, config, problem, enabled)
    if mode == "open_loop":
        traj = benchmark.pedantic(open_loop, args=(problem, compiled), rounds=5 if enabled else 1, iterations=1)
        time_ms = 1e3 * benchmark.stats.stats.min if enabled else float(traj.step_ms[0])
    else:
        traj = benchmark.pedantic(closed_loop, args=(problem, compiled), rounds=1, iterations=1)
        time_ms = float(traj.step_ms.mean())
    info = bench_info(problem, traj)
    steps = traj.extra["steps"]
    benchmark.extra_info.update(info, config=config, compile_s=compile_s, time_ms=time_ms,
                                mean_step_ms=float(traj.step_ms.mean()), max_step_ms=float(traj.step_ms.max()),
                                nlp=str(steps[0].get("nlp", "")), nlp_choice=str(steps[0].get("nlp_choice", "")))
    DEFAULTS_TIMES.setdefault(benchmark.group, {})[config] = time_ms
    assert info["status"] in ("ok", "limit"), (scenario, config, mode, traj.step_message[:3])
