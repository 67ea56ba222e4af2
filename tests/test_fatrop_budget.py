"""fatrop's iteration budget when Ipopt stands behind it (``fatrop_budget_iter``, ``nlp_fallback``).

Egerstedt's relaxed NLP has a singular arc: fatrop converges at x0 in 379 iterations where Ipopt
needs about 20 (fatrop counts its starting point as an iteration: 101 at a limit of 100). With
the budget (100), fatrop stops there and Ipopt solves the sample; without it fatrop runs to its
optimum; and where Ipopt fails too (a wall-time limit it cannot meet), fatrop runs on as if
there were no budget: the same optimum, every iteration counted.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import formulations
import solvers
from solvers.mpc.fast_mpc import WarmStartedNlp
from tests_helpers import fixed_settings


@pytest.fixture(scope="module")
def egerstedt():
    return formulations.build("egerstedt")


def _first_sample(problem, **settings):
    part = WarmStartedNlp(problem, fixed_settings(nlp="fatrop", **settings))
    return part.solve(problem.x0, 0.0, problem.p_default)


@pytest.fixture(scope="module")
def uncut(egerstedt):
    res = _first_sample(egerstedt, fatrop_budget_iter=0)
    assert (res.status, res.solver) == ("ok", "fatrop")
    assert res.iterations > 100  # the premise: fatrop needs more than its budget here
    return res


def test_fatrop_over_its_budget_hands_the_sample_to_ipopt(egerstedt, uncut):
    res = _first_sample(egerstedt)
    assert (res.status, res.solver) == ("ok", "ipopt")
    stopped = WarmStartedNlp(egerstedt, fixed_settings(nlp="fatrop", max_iter=100, nlp_fallback=False))
    ipopt = WarmStartedNlp(egerstedt, fixed_settings(nlp="ipopt", nlp_fallback=False))
    at_budget = stopped.solve(egerstedt.x0, 0.0, egerstedt.p_default)
    alone = ipopt.solve(egerstedt.x0, 0.0, egerstedt.p_default)
    assert at_budget.status == "limit"
    assert res.iterations == at_budget.iterations + alone.iterations  # fatrop's 100, then Ipopt's
    assert res.objective == pytest.approx(uncut.objective, rel=1e-6)


def test_where_ipopt_fails_too_fatrop_runs_on_to_its_own_optimum(egerstedt, uncut):
    res = _first_sample(egerstedt, time_limit_s=1e-4)  # Ipopt's wall time only: fatrop has none
    assert (res.status, res.solver) == ("ok", "fatrop")
    np.testing.assert_array_equal(res.primal, uncut.primal)
    assert res.iterations > 100 + uncut.iterations  # the budget, Ipopt's failed try, the full solve


def test_no_budget_without_a_fallback_or_for_ipopt(egerstedt):
    part = WarmStartedNlp(egerstedt, fixed_settings(nlp="fatrop", nlp_fallback=False))
    assert part._budget() is None
    part = WarmStartedNlp(egerstedt, fixed_settings(nlp="ipopt"))
    assert part._budget() is None
    part = WarmStartedNlp(egerstedt, fixed_settings(nlp="fatrop", fatrop_budget_iter=50))
    assert part._budget() == replace(part.settings, max_iter=50)


def test_the_budget_is_a_sur_option_the_paper_preset_turns_off():
    sur = solvers.get("sur")
    assert sur().options.fatrop_budget_iter == 100
    assert sur(preset="paper").options.fatrop_budget_iter == 0
    assert sur(fatrop_budget_iter=30).options.fatrop_budget_iter == 30
    with pytest.raises(ValueError, match="fatrop_budget_iter must be >= 0"):
        sur(fatrop_budget_iter=-1)
