"""The reachability DP of CIA (solvers.rounding.cia._dp) against exhaustive enumeration and the
branch-and-bound, and the seeded hard families (solvers.rounding.cia._families)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_cia_constraints import FAMILIES as NEW_TYPES
from test_cia_constraints import OLD as OLD_TYPES
from test_cia_constraints import _draw, enumerate_optimum, make_problem, ref_feasible

from solvers.cia import BinApprox, solve_bnb
from solvers.rounding.cia._check import plan_error
from solvers.rounding.cia._dp import is_uniform, solve_dp
from solvers.rounding.cia._families import FAMILIES, family_instance, relaxed_control
from solvers.rounding.cia._incumbent import heuristic_incumbent

ETA_TOL = 1e-12
TYPES = NEW_TYPES + OLD_TYPES


def _instance(seed: int, names: tuple[str, ...], with_prev: bool):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 4))
    n = int(rng.integers(1, 9 if m == 2 else 7))
    w_rel = rng.dirichlet(np.ones(m), size=n).T if rng.random() < 0.6 else relaxed_control(rng, m, n)
    dt = np.full(n, 0.1)
    cons = {name: _draw(rng, name, m, n, dt, True) for name in names}
    if with_prev:
        cons["w_prev"] = int(rng.integers(0, m))
    return w_rel, dt, cons


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    names=st.lists(st.sampled_from(TYPES), unique=True, max_size=len(TYPES)),
    with_prev=st.booleans(),
    from_incumbent=st.booleans(),
)
def test_dp_matches_exhaustive_enumeration(seed, names, with_prev, from_incumbent):
    w_rel, dt, cons = _instance(seed, tuple(names), with_prev)
    best, _ = enumerate_optimum(w_rel, dt, cons)
    p = make_problem(w_rel, 0.1, cons)
    start = heuristic_incumbent(p)[0] if from_incumbent else None
    status, modes, states = solve_dp(p, start)
    if np.isinf(best):
        assert status == "infeasible" and modes is None
        return
    assert status == "ok" and states >= 0
    assert abs(plan_error(p.w_rel, p.dt, modes) - best) <= ETA_TOL
    assert ref_feasible([int(i) for i in modes], p.n_modes, dt, cons)


def test_dp_state_budget_reports_limit_with_the_start_plan():
    p = family_instance("switch_limits_m6_n50", 1)
    start = heuristic_incumbent(p)[0]
    status, modes, states = solve_dp(p, start, max_states=1000)
    assert status == "limit" and states > 1000
    assert modes is not None and p.is_feasible(np.eye(6)[:, modes])


def test_dp_needs_a_uniform_grid():
    p = BinApprox(np.full((2, 3), 0.5), np.array([0.1, 0.2, 0.1]))
    assert not is_uniform(p.dt)
    with pytest.raises(ValueError, match="uniform"):
        solve_dp(p)


@pytest.mark.parametrize("name", list(FAMILIES))
def test_families_are_seeded_valid_instances(name):
    a, b, c = family_instance(name, 3), family_instance(name, 3), family_instance(name, 4)
    m, n = FAMILIES[name]
    assert a.w_rel.shape == (m, n) and is_uniform(a.dt)
    assert np.array_equal(a.w_rel, b.w_rel) and not np.array_equal(a.w_rel, c.w_rel)
    assert np.allclose(a.w_rel.sum(axis=0), 1.0) and a.w_rel.min() >= 0.0
    assert 0.05 < float(np.mean((a.w_rel > 0.02) & (a.w_rel < 0.98))) < 1.0  # fractional, not everywhere


def test_unknown_family_raises():
    with pytest.raises(ValueError, match="unknown CIA family"):
        family_instance("nope", 0)


# instances of the hard families that the branch-and-bound alone (max_nodes: no hand-over) finishes fast
EASY_FOR_BNB = [("total_max_up_m6_n50", s) for s in range(3)] + [
    ("switch_limits_m6_n50", 2),
    ("infeasible_m4_n100", 0),
]


@pytest.mark.parametrize("name, seed", EASY_FOR_BNB)
def test_dp_agrees_with_the_branch_and_bound_on_the_families(name, seed):
    p = family_instance(name, seed)
    ref = solve_bnb(p, max_nodes=10**8)
    status, modes, _ = solve_dp(p, heuristic_incumbent(p)[0])
    assert status == ref.status
    if ref.status == "ok":
        assert abs(plan_error(p.w_rel, p.dt, modes) - ref.eta) <= ETA_TOL
        assert p.is_feasible(np.eye(p.n_modes)[:, modes])
