"""Anytime behaviour: bnb's and cia's branch-and-bound record incumbent and bound over time
(``extra["anytime"]``), consistent with what they return, and ``benchmark.compare.anytime_times``
reads the time to a first incumbent and to a 1 % gap off such a trace."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import formulations
import solvers
from benchmark.analysis.statistics import anytime_times
from solvers.cia import cia


def _check_trace(trace: list, objective: float) -> None:
    times = [t for t, _, _ in trace]
    assert times == sorted(times) and times[0] >= 0
    incumbents = [i for _, i, _ in trace if i is not None]
    assert incumbents == sorted(incumbents, reverse=True)  # an incumbent is only ever replaced by a better one
    assert trace[-1][1] == pytest.approx(objective)
    # the bound stays below, up to the NLP tolerance (the root relaxation and the incumbent are both Ipopt solves)
    assert all(b is None or i is None or b <= i + 1e-6 * max(1.0, abs(i)) for _, i, b in trace)


@pytest.mark.parametrize("seed", [0, 3])
def test_bnb_trace_ends_at_its_answer(seed):
    problem = formulations.build("switched_lq", n_intervals=12, seed=seed)
    sol = solvers.create("bnb").compile(problem).solve(problem.x0, 0.0, problem.p_default)
    assert sol.status == "ok"
    trace = json.loads(sol.extra["anytime"])
    _check_trace(trace, sol.objective)
    bounds = [b for _, _, b in trace[:-1] if b is not None]  # best-first: popped bounds never decrease
    assert bounds == sorted(bounds)
    assert trace[-1][2] == pytest.approx(sol.relaxed_objective)  # the final lower bound


def test_cia_trace_ends_at_the_optimal_eta():
    rng = np.random.default_rng(5)
    w_rel = rng.dirichlet(np.ones(3), size=40).T
    res = cia(w_rel, 0.05, max_total_switches=4)
    assert res.status == "ok" and len(res.anytime) >= 2
    _check_trace([list(step) for step in res.anytime], res.eta)
    assert res.anytime[-1][2] == pytest.approx(res.eta)  # proven optimal: bound = incumbent
    assert cia(w_rel, 0.05, max_total_switches=4, method="milp").anytime == ()  # HiGHS records none


def test_the_cia_backend_reports_the_trace_of_its_rounding():
    problem = formulations.build("switched_lq", n_intervals=12, seed=1)
    sol = solvers.create("cia").compile(problem).solve(problem.x0, 0.0, problem.p_default)
    trace = json.loads(sol.extra["anytime"])
    _check_trace(trace, sol.eta)
    assert (
        "anytime"
        not in solvers.create("cia", method="milp").compile(problem).solve(problem.x0, 0.0, problem.p_default).extra
    )


def test_times_to_first_incumbent_and_to_one_percent_gap():
    trace = [[0.1, None, 0.5], [0.2, 2.0, 0.5], [0.4, 1.0, 0.9], [0.7, 1.0, 0.995], [0.9, 1.0, 1.0]]
    # gaps: (2 - 0.5) / 2 = 0.75, (1 - 0.9) / 1 = 0.1, (1 - 0.995) / 1 = 0.005 <= 0.01 at t = 0.7
    assert anytime_times(trace) == (0.2, 0.7)
    assert anytime_times(trace, gap=0.2) == (0.2, 0.4)
    first, closed = anytime_times([[0.3, 5.0, None], [0.5, 4.0, 1.0]])
    assert first == 0.3 and math.isnan(closed)
    assert all(math.isnan(v) for v in anytime_times([[0.1, None, None]]))
