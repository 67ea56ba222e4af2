"""Dwell-time SUR, CIA's incumbent under minimum up and down times: its plans keep the dwell times
(checked by BinApprox's own feasibility test), its eta is the plan's rounding error, without dwell
times it is SUR, and CIA with dwell times still finds the optimum (against enumeration).  The
incumbent of the branch-and-bound is the best of SUR, dwell-time SUR and the whole threshold grid,
each checked with is_feasible, exactly as the plain loop below computes it."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from solvers.cia import BinApprox, cia
from solvers.rounding.cia._incumbent import dwell_time_sur, heuristic_incumbent, threshold_rounding
from solvers.rounding.cia._problem import DWELL_RTOL, modes_to_w
from solvers.rounding.sum_up import rounding_error, sur


def _instance(seed: int, m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.dirichlet(np.full(m, 0.5), size=n).T, rng.uniform(0.5, 1.5, n) / n


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 4), st.integers(3, 40), st.floats(0.0, 0.4), st.floats(0.0, 0.4))
def test_plans_keep_the_dwell_times_and_eta_is_their_error(seed, m, n, up_s, down_s):
    a, d = _instance(seed, m, n)
    problem = BinApprox(a, d).set_min_up_time(up_s).set_min_down_time(down_s)
    out = np.zeros(n, dtype=np.int64)
    eta = dwell_time_sur(a, d, np.full(m, up_s), np.full(m, down_s), -1, 1e-12, out)
    w = modes_to_w(out, m)
    assert problem.is_feasible(w)
    assert eta == rounding_error(a, w, d) or abs(eta - rounding_error(a, w, d)) < 1e-12


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 4), st.integers(1, 40))
def test_without_dwell_times_it_is_sur(seed, m, n):
    a, d = _instance(seed, m, n)
    out = np.zeros(n, dtype=np.int64)
    dwell_time_sur(a, d, np.zeros(m), np.zeros(m), -1, 1e-12, out)
    np.testing.assert_array_equal(modes_to_w(out, m), sur(a, d))


def test_the_incumbent_under_dwell_times_is_feasible_and_no_worse_than_dwell_time_sur():
    for seed in range(20):
        a, d = _instance(seed, 3, 30)
        problem = BinApprox(a, d).set_min_up_time(0.15).set_min_down_time(0.1)
        out = np.zeros(30, dtype=np.int64)
        eta_dsur = dwell_time_sur(a, d, np.full(3, 0.15), np.full(3, 0.1), -1, 1e-12, out)
        modes, eta = heuristic_incumbent(problem)
        assert modes is not None and problem.is_feasible(modes_to_w(modes, 3))
        assert eta <= eta_dsur + 1e-12


def test_cia_with_dwell_times_equals_enumeration():
    for seed in range(6):
        a, d = _instance(seed, 2, 10)
        problem = BinApprox(a, d).set_min_up_time(0.25).set_min_down_time(0.2)
        best = min(
            rounding_error(a, modes_to_w(np.array(modes), 2), d)
            for modes in itertools.product(range(2), repeat=10)
            if problem.is_feasible(modes_to_w(np.array(modes), 2))
        )
        for method in ("bnb", "milp"):
            res = cia(a, d, min_up_time_s=0.25, min_down_time_s=0.2, method=method)
            assert abs(res.eta - best) < 1e-9, (seed, method)


def _plain_incumbent(problem: BinApprox) -> tuple[np.ndarray | None, float]:
    """The incumbent as a plain loop: SUR if feasible, dwell-time SUR, then threshold rounding on
    0 and 60 thresholds from 1e-2 max(dt) to N max(dt), both variants; each plan kept if it is
    feasible and strictly better."""
    a, d, m = problem.w_rel, problem.dt, problem.n_modes
    best, best_eta = None, np.inf
    w_sur = sur(a, d)
    if problem.is_feasible(w_sur):
        best, best_eta = np.argmax(w_sur, axis=0), rounding_error(a, w_sur, d)
    limited = problem.max_switches is not None or problem.max_total_switches is not None
    if not limited and problem.min_up_time is None and not problem.has_extra_constraints:
        return best, best_eta
    smax, rmax, minup, prev = problem._arrays()
    extra, tol = problem._extra_arrays(), DWELL_RTOL * float(d.max())
    out = np.zeros(d.size, dtype=np.int64)
    if problem.min_up_time is not None or problem.min_down_time is not None:
        eta = dwell_time_sur(a, d, minup, extra[0], prev, tol, out)
        if eta < best_eta and problem.is_feasible(modes_to_w(out, m)):
            best, best_eta = out.copy(), eta
    for variant in (0, 1):
        for theta in np.concatenate([[0.0], float(d.max()) * np.geomspace(1e-2, d.size, 60)]):
            eta = threshold_rounding(a, d, smax, rmax, minup, prev, tol, float(theta), variant, out, extra)
            if eta < best_eta and problem.is_feasible(modes_to_w(out, m)):
                best, best_eta = out.copy(), eta
    return best, best_eta


@settings(max_examples=120, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 4), st.integers(1, 40), st.integers(0, 63))
def test_the_incumbent_is_the_best_plan_of_the_plain_loop(seed, m, n, which):
    a, d = _instance(seed, m, n)
    rng, horizon = np.random.default_rng(seed), float(d.sum())
    p = BinApprox(a, d)
    if which & 1:
        p.set_max_switches(int(rng.integers(0, 6)))
    if which & 2:
        p.set_max_total_switches(int(rng.integers(0, 6)))
    if which & 4:
        p.set_min_up_time(float(rng.uniform(0.0, 0.3 * horizon))).set_min_down_time(float(rng.uniform(0.0, 0.2)))
    if which & 8:
        p.set_previous_mode(int(rng.integers(0, m)))
    if which & 16:
        p.set_max_up_time(float(rng.uniform(0.2, 1.0) * horizon)).set_total_max_up_time(0.8 * horizon)
    if which & 32:
        p.set_allowed_transitions(rng.random((m, m)) < 0.7).set_forbidden_modes(rng.random((m, n)) < 0.1)
    modes, eta = heuristic_incumbent(p)
    plain_modes, plain_eta = _plain_incumbent(p)
    assert eta == plain_eta
    assert (modes is None and plain_modes is None) or np.array_equal(modes, plain_modes)
    if modes is not None:
        assert p.is_feasible(modes_to_w(modes, m))
