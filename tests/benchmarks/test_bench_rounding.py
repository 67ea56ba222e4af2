"""SUR and CIA rounding of the real Lotka-Volterra relaxed solution (N = 100), each plan then
applied to the plant so that extra_info holds the rounded plan's cost, switches and violation
(published: SUR 1.35480 with 14 switches, CIA with at most 2 switches 1.54744)."""

from __future__ import annotations

import numpy as np
import pytest

import formulations
from benchmark.run.simulate import open_loop
from solvers.base import Compiled, Solution
from solvers.cia import cia
from solvers.rounding import is_sos1, sur
from solvers.transcription.nlp import RelaxedNlp
from tests_helpers import bench_info


class _Plan(Compiled):
    """Applies a given mode plan (to evaluate a rounding on the plant)."""

    def __init__(self, problem, w):
        super().__init__(problem)
        self.w = w

    def solve(self, x0, t0_s, p):
        return Solution("ok", self.w, np.zeros((self.problem.n_intervals, 0)))


@pytest.fixture(scope="module")
def lotka_volterra_relaxed():
    problem = formulations.build("lotka_volterra")
    res = RelaxedNlp(problem).solve(problem.x0, 0.0, problem.p_default)
    assert res.status == "ok"
    return problem, res.w.T  # (M, N)


def test_bench_sur_rounding(benchmark, lotka_volterra_relaxed):
    problem, w_rel = lotka_volterra_relaxed
    w = benchmark(sur, w_rel, problem.dt_s)
    assert is_sos1(w)
    info = bench_info(problem, open_loop(problem, _Plan(problem, w.T)))
    benchmark.extra_info.update(info)
    assert info["switches"] == 14 and info["cost"] == pytest.approx(1.35480, abs=3e-3)


def test_bench_cia_rounding(benchmark, lotka_volterra_relaxed):
    problem, w_rel = lotka_volterra_relaxed
    result = benchmark(cia, w_rel, problem.dt_s, max_total_switches=int(problem.max_switches[0]))
    assert result.status == "ok" and is_sos1(result.w)
    info = bench_info(problem, open_loop(problem, _Plan(problem, result.w.T)))
    benchmark.extra_info.update(info, eta=float(result.eta))
    assert info["switches"] <= 2 and info["cost"] == pytest.approx(1.54744, abs=3e-3)
