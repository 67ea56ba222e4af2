"""Tests for solvers.cia (Combinatorial Integral Approximation: branch-and-bound and HiGHS MILP).

Constraint checks use the small helpers below, written from the definitions in the module
docstring of :mod:`solvers.cia` and independent of its code.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from solvers.cia import BinApprox, CiaResult, cia, count_switches, solve_bnb, solve_milp
from solvers.rounding import is_sos1, rounding_error, sur
from solvers.rounding.cia._memo import grown_memo, memo_check_insert, new_memo

ETA_TOL = 1e-9

# ---------------------------------------------------------------------------
# independent reference helpers
# ---------------------------------------------------------------------------


def _modes(w: np.ndarray) -> list[int]:
    assert is_sos1(w)
    return [int(np.flatnonzero(np.asarray(w)[:, k] > 0.5)[0]) for k in range(np.asarray(w).shape[1])]


def _switch_counts(modes: list[int], m: int, w_prev: int | None) -> tuple[list[int], int]:
    """Per mode: how often it is switched on or off; total: how often the mode changes."""
    seq = ([w_prev] if w_prev is not None else []) + list(modes)
    per_mode = [0] * m
    total = 0
    for before, after in zip(seq[:-1], seq[1:]):
        if before != after:
            per_mode[before] += 1
            per_mode[after] += 1
            total += 1
    return per_mode, total


def _dwell_ok(modes: list[int], dt: np.ndarray, min_up: np.ndarray | None, w_prev: int | None) -> bool:
    """Every block switched on inside the horizon lasts >= its min up time, unless cut by the end."""
    if min_up is None:
        return True
    n = len(modes)
    start = 0
    for k in range(1, n + 1):
        if k == n or modes[k] != modes[start]:
            mode = modes[start]
            continues_prev = start == 0 and w_prev is not None and w_prev == mode
            length = float(np.sum(dt[start:k]))
            if k < n and not continues_prev and length < min_up[mode] - 1e-9 * dt.max():
                return False
            start = k
    return True


def _satisfies(modes: list[int], m: int, dt: np.ndarray, cons: dict) -> bool:
    per_mode, total = _switch_counts(modes, m, cons.get("w_prev"))
    s = cons.get("max_switches")
    if s is not None:
        limits = [s] * m if np.ndim(s) == 0 else list(s)
        if any(c > lim for c, lim in zip(per_mode, limits)):
            return False
    r = cons.get("max_total_switches")
    if r is not None and total > r:
        return False
    up = cons.get("min_up_time_s")
    up_arr = None if up is None else np.broadcast_to(np.asarray(up, dtype=float), (m,))
    return _dwell_ok(modes, dt, up_arr, cons.get("w_prev"))


def _one_hot(modes, m: int) -> np.ndarray:
    w = np.zeros((m, len(modes)))
    w[list(modes), np.arange(len(modes))] = 1.0
    return w


def _brute_force(w_rel: np.ndarray, dt: np.ndarray, cons: dict) -> float:
    """min eta over all M^N sequences satisfying the constraints (inf if none)."""
    m, n = w_rel.shape
    best = np.inf
    for modes in itertools.product(range(m), repeat=n):
        if _satisfies(list(modes), m, dt, cons):
            best = min(best, rounding_error(w_rel, _one_hot(modes, m), dt))
    return best


def _problem(w_rel: np.ndarray, dt, cons: dict) -> BinApprox:
    return (
        BinApprox(w_rel, dt)
        .set_max_switches(cons.get("max_switches"))
        .set_max_total_switches(cons.get("max_total_switches"))
        .set_min_up_time(cons.get("min_up_time_s"))
        .set_previous_mode(cons.get("w_prev"))
    )


def _check_result(res: CiaResult, w_rel: np.ndarray, dt, cons: dict, method: str) -> None:
    m, n = w_rel.shape
    dt_arr = np.broadcast_to(np.asarray(dt, dtype=float), (n,))
    assert res.method == method
    assert res.status == "ok"
    assert res.w.shape == (m, n) and is_sos1(res.w)
    assert set(np.unique(res.w)) <= {0.0, 1.0}
    assert _satisfies(_modes(res.w), m, dt_arr, cons)
    assert res.eta == rounding_error(w_rel, res.w, dt)
    assert res.lower_bound == res.eta
    assert res.solve_s >= 0.0 and res.nodes >= 0


# ---------------------------------------------------------------------------
# strategies
# ---------------------------------------------------------------------------


@st.composite
def relaxed(draw: st.DrawFn, m: int, n: int) -> np.ndarray:
    """Generic simplex columns, or tie-heavy columns with weights 1/s on s modes."""
    if draw(st.booleans()):
        raw = draw(hnp.arrays(np.float64, (m, n), elements=st.floats(0.0, 1.0)))
        raw[:, raw.sum(axis=0) < 1e-6] = 1.0
        return raw / raw.sum(axis=0)
    out = np.zeros((m, n))
    for c in range(n):
        size = draw(st.integers(1, m))
        out[list(draw(st.permutations(range(m)))[:size]), c] = 1.0 / size
    return out


@st.composite
def grid(draw: st.DrawFn, n: int):
    """Uniform (scalar) or mildly non-uniform interval lengths."""
    if draw(st.booleans()):
        return draw(st.sampled_from([0.05, 0.1, 0.25, 1.0]))
    return draw(hnp.arrays(np.float64, (n,), elements=st.floats(0.05, 0.1)))


@st.composite
def constraints(draw: st.DrawFn, m: int, horizon: float) -> dict:
    cons: dict = {}
    if draw(st.booleans()):
        cons["max_switches"] = draw(st.one_of(st.integers(0, 6), st.lists(st.integers(0, 6), min_size=m, max_size=m)))
    if draw(st.integers(0, 2)) == 0:
        cons["max_total_switches"] = draw(st.integers(0, 5))
    if draw(st.integers(0, 2)) == 0:
        up = st.floats(0.0, 0.4 * horizon)
        cons["min_up_time_s"] = draw(st.one_of(up, st.lists(up, min_size=m, max_size=m)))
    if draw(st.booleans()):
        cons["w_prev"] = draw(st.integers(0, m - 1))
    return cons


@st.composite
def instances(draw: st.DrawFn, m_range=(2, 4), n_max: int = 16, with_constraints: bool = True):
    m = draw(st.integers(*m_range))
    n = draw(st.integers(1, n_max))
    w_rel = draw(relaxed(m, n))
    dt = draw(grid(n))
    horizon = float(np.sum(np.broadcast_to(dt, (n,))))
    cons = draw(constraints(m, horizon)) if with_constraints else {}
    return w_rel, dt, cons


# ---------------------------------------------------------------------------
# branch-and-bound == MILP == brute force
# ---------------------------------------------------------------------------


@settings(deadline=None, max_examples=50)
@given(instances())
def test_bnb_and_milp_agree(inst):
    w_rel, dt, cons = inst
    p = _problem(w_rel, dt, cons)
    rb, rm = solve_bnb(p), solve_milp(p)
    _check_result(rb, w_rel, dt, cons, "bnb")
    _check_result(rm, w_rel, dt, cons, "milp")
    assert abs(rb.eta - rm.eta) <= ETA_TOL


# Larger instances, chosen from classes HiGHS proves optimal in a few seconds (with switch
# limits on N >= 60 it usually needs minutes; see tests/benchmarks/test_bench_cia.py).
LARGE = [
    (2, 120, 0.05, {}),
    (3, 60, 0.05, {"max_total_switches": 2}),
    (2, 60, 0.05, {"max_switches": 4}),
    (2, 80, "nonuniform", {"max_total_switches": 3, "w_prev": 1}),
    (2, 60, 0.05, {"min_up_time_s": 0.2, "w_prev": 0}),
    (3, 60, 0.05, {"min_up_time_s": 0.3, "max_total_switches": 4}),
]


@pytest.mark.parametrize("m, n, dt, cons", LARGE)
def test_bnb_and_milp_agree_large(m, n, dt, cons):
    rng = np.random.default_rng(1000 * m + n)
    w_rel = rng.dirichlet(np.ones(m), size=n).T
    if dt == "nonuniform":
        dt = rng.uniform(0.03, 0.07, n)
    p = _problem(w_rel, dt, cons)
    rb, rm = solve_bnb(p), solve_milp(p)
    _check_result(rb, w_rel, dt, cons, "bnb")
    _check_result(rm, w_rel, dt, cons, "milp")
    assert abs(rb.eta - rm.eta) <= ETA_TOL


@settings(deadline=None, max_examples=60)
@given(instances(m_range=(2, 3), n_max=8))
def test_bnb_matches_exhaustive_enumeration(inst):
    w_rel, dt, cons = inst
    n = w_rel.shape[1]
    dt_arr = np.broadcast_to(np.asarray(dt, dtype=float), (n,))
    res = solve_bnb(_problem(w_rel, dt, cons))
    best = _brute_force(w_rel, dt_arr, cons)
    _check_result(res, w_rel, dt, cons, "bnb")
    assert abs(res.eta - best) <= ETA_TOL


# ---------------------------------------------------------------------------
# properties
# ---------------------------------------------------------------------------


@settings(deadline=None, max_examples=50)
@given(st.integers(2, 4).flatmap(lambda m: st.integers(1, 120).flatmap(lambda n: st.tuples(relaxed(m, n), grid(n)))))
def test_cia_never_worse_than_sur(args):
    w_rel, dt = args
    res = cia(w_rel, dt)
    eta_sur = rounding_error(w_rel, sur(w_rel, dt), dt)
    assert res.status == "ok"
    assert res.eta <= eta_sur + 1e-12


@settings(deadline=None, max_examples=40)
@given(instances(n_max=60, with_constraints=False), st.booleans())
def test_zero_switches_gives_best_constant_mode(inst, per_mode):
    w_rel, dt, _ = inst
    m, n = w_rel.shape
    res = cia(w_rel, dt, max_switches=0) if per_mode else cia(w_rel, dt, max_total_switches=0)
    constants = [rounding_error(w_rel, _one_hot([i] * n, m), dt) for i in range(m)]
    assert res.status == "ok"
    assert len(set(_modes(res.w))) == 1
    assert abs(res.eta - min(constants)) <= 1e-12


@settings(deadline=None, max_examples=30)
@given(instances(n_max=40, with_constraints=False), st.data())
def test_zero_switches_with_previous_mode_keeps_it(inst, data):
    w_rel, dt, _ = inst
    m, n = w_rel.shape
    prev = data.draw(st.integers(0, m - 1))
    for method in ("bnb", "milp"):
        res = cia(w_rel, dt, max_total_switches=0, w_prev=prev, method=method)
        assert res.status == "ok"
        assert _modes(res.w) == [prev] * n  # a change at k = 0 would count against w_prev
        assert abs(res.eta - rounding_error(w_rel, _one_hot([prev] * n, m), dt)) <= 1e-12


@settings(deadline=None, max_examples=30)
@given(instances(n_max=30), st.integers(0, 2))
def test_tightening_constraints_never_helps(inst, which):
    # eta is monotone in the feasible set: one switch fewer can only make it worse
    w_rel, dt, cons = inst
    loose = dict(cons)
    loose.setdefault("max_total_switches", 4)
    tight = dict(loose, max_total_switches=loose["max_total_switches"] - 1) if loose["max_total_switches"] else loose
    e_loose = solve_bnb(_problem(w_rel, dt, loose)).eta
    e_tight = solve_bnb(_problem(w_rel, dt, tight)).eta
    e_free = solve_bnb(_problem(w_rel, dt, {})).eta
    assert e_free <= e_loose + 1e-12 <= e_tight + 2e-12


@settings(deadline=None, max_examples=30)
@given(instances(n_max=40))
def test_never_infeasible(inst):
    # With switch limits, totals, dwell times and w_prev the constant sequence (w_prev, or any
    # mode without it) is always feasible, so the solvers must always report 'ok'.
    w_rel, dt, cons = inst
    cons = dict(cons, max_switches=0, max_total_switches=0, min_up_time_s=1e6)
    p = _problem(w_rel, dt, cons)
    _check_result(solve_bnb(p), w_rel, dt, cons, "bnb")
    _check_result(solve_milp(p), w_rel, dt, cons, "milp")


# ---------------------------------------------------------------------------
# hand-computed examples
# ---------------------------------------------------------------------------


def test_hand_computed_total_switch_limit():
    # M = 2, dt = 1, w_rel row 0 = 0.5 on 4 intervals (row-0 cumulative errors in brackets).
    # free, e.g. 1,0,1,0 [-0.5, 0, -0.5, 0] -> eta 0.5 (three changes; 1,0,0,1 needs two)
    # one change: 1,1,0,0 [-0.5, -1, -0.5, 0] or 1,0,0,0 [-0.5, 0, 0.5, 1] -> eta 1.0
    # no change: constant [.., 2] -> eta 2.0
    w_rel = np.full((2, 4), 0.5)
    for method in ("bnb", "milp"):
        assert cia(w_rel, 1.0, method=method).eta == pytest.approx(0.5, abs=1e-12)
        assert cia(w_rel, 1.0, max_total_switches=2, method=method).eta == pytest.approx(0.5, abs=1e-12)
        assert cia(w_rel, 1.0, max_total_switches=1, method=method).eta == pytest.approx(1.0, abs=1e-12)
        assert cia(w_rel, 1.0, max_total_switches=0, method=method).eta == pytest.approx(2.0, abs=1e-12)
        # a change switches one mode off and the other on: one switch for each of the two modes
        assert cia(w_rel, 1.0, max_switches=0, method=method).eta == pytest.approx(2.0, abs=1e-12)
        assert cia(w_rel, 1.0, max_switches=1, method=method).eta == pytest.approx(1.0, abs=1e-12)
        assert cia(w_rel, 1.0, max_switches=[1, 2], method=method).eta == pytest.approx(1.0, abs=1e-12)
        assert cia(w_rel, 1.0, max_switches=2, method=method).eta == pytest.approx(0.5, abs=1e-12)
    # M = 3: per-mode limits differ from a total limit.  Mode 2 wanted half of the time on
    # intervals 1..2 only; with mode 2 never allowed to switch it stays off.
    w3 = np.array([[1.0, 0.5, 0.5, 1.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.5, 0.5, 0.0]])
    res = cia(w3, 1.0, max_switches=[2, 2, 0])
    assert 2 not in _modes(res.w) and res.eta == pytest.approx(1.0, abs=1e-12)
    assert cia(w3, 1.0, max_total_switches=2).eta == pytest.approx(0.5, abs=1e-12)


def test_hand_computed_min_up_time():
    # same instance, dwell time 2: blocks 1,1,0,0 (or 0,0,1,1) -> eta 1.0; a final block of
    # length 1 is allowed because it is cut by the horizon: 1,1,0,0 is still optimal.
    w_rel = np.full((2, 4), 0.5)
    for method in ("bnb", "milp"):
        res = cia(w_rel, 1.0, min_up_time_s=2.0, method=method)
        assert res.eta == pytest.approx(1.0, abs=1e-12)
        assert _modes(res.w) in ([0, 0, 1, 1], [1, 1, 0, 0])
    # dwell time 2 with N = 3: 1,1,0 (last block cut) gives errors -0.5,-1,-0.5 -> eta 1.0
    res = cia(np.full((2, 3), 0.5), 1.0, min_up_time_s=2.0)
    assert res.eta == pytest.approx(1.0, abs=1e-12)


def test_hand_computed_previous_mode():
    # w_rel = mode 0 on both intervals.  Free: w = mode 0, eta 0.  With w_prev = 1 and
    # max_switches = 0, leaving mode 1 at k = 0 would be a switch: w stays 1, eta 2.
    w_rel = np.array([[1.0, 1.0], [0.0, 0.0]])
    for method in ("bnb", "milp"):
        assert cia(w_rel, 1.0, method=method).eta == 0.0
        res = cia(w_rel, 1.0, max_switches=0, w_prev=1, method=method)
        assert _modes(res.w) == [1, 1] and res.eta == pytest.approx(2.0, abs=1e-12)
        # without w_prev the first choice is free, so max_switches = 0 costs nothing
        assert cia(w_rel, 1.0, max_switches=0, method=method).eta == 0.0
        # the dwell time of a continued w_prev is considered served: 1,0 is allowed
        res = cia(np.array([[0.0, 1.0], [1.0, 0.0]]), 1.0, min_up_time_s=5.0, w_prev=1, method=method)
        assert _modes(res.w) == [1, 0] and res.eta == 0.0
        # ... but a mode switched on at k = 0 must dwell: the exact fit 0,1 (eta 0) is forbidden
        # with w_prev = 1; 0,0 / 1,1 / 1,0 all give eta 1
        res = cia(np.array([[1.0, 0.0], [0.0, 1.0]]), 1.0, min_up_time_s=5.0, w_prev=1, method=method)
        assert _modes(res.w) != [0, 1] and res.eta == pytest.approx(1.0, abs=1e-12)


def test_count_switches_conventions():
    w = _one_hot([0, 0, 1, 2, 2, 0], 3)
    per_mode, total = count_switches(w)
    assert per_mode.tolist() == [2, 2, 2] and total == 3
    per_mode, total = count_switches(w, w_prev=1)
    assert per_mode.tolist() == [3, 3, 2] and total == 4
    assert _switch_counts([0, 0, 1, 2, 2, 0], 3, 1) == ([3, 3, 2], 4)


def test_setters_chain_and_store():
    p = BinApprox(np.full((3, 4), 1 / 3), 0.1)
    assert p.set_max_switches([1, 2, 3]) is p
    assert p.set_max_total_switches(2) is p
    assert p.set_min_up_time(0.2) is p
    assert p.set_previous_mode(2) is p
    assert p.max_switches.tolist() == [1, 2, 3] and p.max_total_switches == 2
    assert p.min_up_time.tolist() == [0.2, 0.2, 0.2] and p.previous_mode == 2
    p.set_max_switches(None).set_max_total_switches(None).set_min_up_time(None).set_previous_mode(None)
    assert p.max_switches is None and p.max_total_switches is None
    assert p.min_up_time is None and p.previous_mode is None


# ---------------------------------------------------------------------------
# limits
# ---------------------------------------------------------------------------


def _hard_instance() -> BinApprox:
    rng = np.random.default_rng(0)
    return BinApprox(rng.dirichlet(np.ones(3), size=80).T, 0.05).set_max_switches(5)


def test_node_limit_returns_incumbent_and_valid_bound():
    p = _hard_instance()
    full = solve_bnb(p)
    assert full.status == "ok" and full.nodes > 5000
    res = solve_bnb(p, max_nodes=2000)
    assert res.status == "limit"
    assert res.nodes <= 2000
    assert is_sos1(res.w) and p.is_feasible(res.w)
    assert _satisfies(_modes(res.w), 3, p.dt, {"max_switches": 5})
    assert res.eta == rounding_error(p.w_rel, res.w, p.dt)
    assert res.lower_bound <= res.eta
    assert res.lower_bound <= full.eta + 1e-12 <= res.eta + 2e-12


def test_a_grown_memo_keeps_its_entries():
    # the dominance table starts small and is rehashed into a larger one when half full
    m, rng = 3, np.random.default_rng(4)
    memo = new_memo(4, 10, m, 1e-9, False)  # 16 slots, asks to grow at 8 in use
    nodes = [(int(rng.integers(0, 40)), int(rng.integers(0, m)), rng.normal(size=m)) for _ in range(8)]
    sw, use = np.zeros(m, dtype=np.int64), np.zeros(2 * m + 1)
    for k, c, e in nodes:
        assert not memo_check_insert(k, c, e, 0.5, sw, 0, 0.0, 1e-14, True, True, False, use, memo, 0)
    assert memo.filled[0] >= memo.filled[1] == 8
    big = grown_memo(memo, 10, False)
    assert big.key.size == 128 and big.filled[0] == memo.filled[0] and big.filled[1] == 64
    stored = [s for s in range(16) if memo.key[s] != 0]
    for s in stored:  # each entry is found again: it dominates a copy of itself
        k, c, e = int(memo.lev[s]), int(memo.mode[s]), memo.E[s].copy()
        assert memo_check_insert(k, c, e, 0.5, sw, 0, 0.0, 1e-14, True, True, False, use, big, 0)


def test_time_limit_stops_a_long_search():
    # unconstrained, M = 4, grid lengths spread over two decades: ~1e8 nodes to prove optimality
    rng = np.random.default_rng(1)
    w_rel = rng.dirichlet(np.ones(4), size=120).T
    dt = rng.uniform(0.01, 0.1, 120)
    res = solve_bnb(BinApprox(w_rel, dt), time_limit_s=0.3)
    assert res.status == "limit"
    assert res.solve_s < 3.0
    assert is_sos1(res.w)
    assert res.eta <= rounding_error(w_rel, sur(w_rel, dt), dt) + 1e-12  # SUR is the first incumbent
    assert 0.0 <= res.lower_bound <= res.eta


def test_milp_time_limit_reports_limit_with_valid_bound():
    p = _hard_instance()
    opt = solve_bnb(p).eta
    res = solve_milp(p, time_limit_s=0.5)
    assert res.status == "limit"
    assert res.lower_bound <= opt + ETA_TOL
    if np.all(np.isfinite(res.w)):
        assert is_sos1(res.w) and res.eta >= opt - ETA_TOL
    else:
        assert res.eta == np.inf


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------


GOOD = np.full((2, 3), 0.5)


@pytest.mark.parametrize(
    "w_rel, match",
    [
        (np.array([[np.nan, 0.5, 0.5], [0.5, 0.5, 0.5]]), "w_rel.*finite"),
        (np.ones(3), "w_rel.*2-D"),
        (np.zeros((2, 0)), "w_rel"),
        (np.array([[0.5, 0.5], [0.5, 0.4]]), "w_rel.*sum to 1"),
        (np.array([[1.1, 0.5], [-0.1, 0.5]]), "w_rel.*nonnegative"),
    ],
)
def test_bad_w_rel_raises(w_rel, match):
    with pytest.raises(ValueError, match=match):
        BinApprox(w_rel, 1.0)
    with pytest.raises(ValueError, match=match):
        cia(w_rel, 1.0)


@pytest.mark.parametrize("dt", [np.nan, -1.0, 0.0, np.ones(2), np.array([0.1, np.inf, 0.1])])
def test_bad_dt_raises(dt):
    with pytest.raises(ValueError, match="dt"):
        BinApprox(GOOD, dt)


@pytest.mark.parametrize("n", [-1, 1.5, [1], [1, -2], [1, 2, 3], "2", True, [1, 2.0]])
def test_bad_max_switches_raises(n):
    with pytest.raises(ValueError, match="max_switches"):
        BinApprox(GOOD, 1.0).set_max_switches(n)


@pytest.mark.parametrize("n", [-1, 2.5, [1, 2], True])
def test_bad_max_total_switches_raises(n):
    with pytest.raises(ValueError, match="max_total_switches"):
        BinApprox(GOOD, 1.0).set_max_total_switches(n)


@pytest.mark.parametrize("t", [-0.1, np.nan, np.inf, [0.1, 0.2, 0.3], [[0.1, 0.1]], True])
def test_bad_min_up_time_raises(t):
    with pytest.raises(ValueError, match="min_up_time"):
        BinApprox(GOOD, 1.0).set_min_up_time(t)


@pytest.mark.parametrize("idx", [-1, 2, 0.5, "0", True])
def test_bad_previous_mode_raises(idx):
    with pytest.raises(ValueError, match="w_prev"):
        BinApprox(GOOD, 1.0).set_previous_mode(idx)


def test_bad_solver_arguments_raise():
    p = BinApprox(GOOD, 1.0)
    with pytest.raises(ValueError, match="method"):
        cia(GOOD, 1.0, method="scip")
    with pytest.raises(ValueError, match="max_nodes"):
        solve_bnb(p, max_nodes=0)
    with pytest.raises(ValueError, match="time_limit_s"):
        solve_bnb(p, time_limit_s=-1.0)
    with pytest.raises(ValueError, match="time_limit_s"):
        solve_milp(p, time_limit_s=0.0)
    with pytest.raises(ValueError, match="problem"):
        solve_bnb(GOOD)
    with pytest.raises(ValueError, match="max_switches"):
        cia(GOOD, 1.0, max_switches=-3)
