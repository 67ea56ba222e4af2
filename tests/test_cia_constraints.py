"""Tests for CIA's run-time and mode constraints (min down / max up / total max up times, allowed
transitions, forbidden modes): exhaustive enumeration == branch-and-bound == MILP.

The feasibility check below is written from the definitions in the module docstring of
:mod:`solvers.cia`, independently of :meth:`BinApprox.is_feasible` (which is checked against it).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from solvers.cia import BinApprox, solve_bnb, solve_milp
from solvers.rounding import is_sos1, rounding_error
from solvers.rounding.cia._check import np_sum, plan_error, plan_feasible
from solvers.rounding.cia._problem import DWELL_RTOL

ETA_TOL = 1e-9

# ---------------------------------------------------------------------------
# independent reference
# ---------------------------------------------------------------------------


def _per_mode(value, m: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (m,))


def _runs(modes: list[int]) -> list[tuple[int, int, int]]:
    """(start, stop (exclusive), mode) of every maximal block."""
    out, start = [], 0
    for k in range(1, len(modes) + 1):
        if k == len(modes) or modes[k] != modes[start]:
            out.append((start, k, modes[start]))
            start = k
    return out


def _old_ok(modes: list[int], m: int, dt: np.ndarray, cons: dict, tol: float) -> bool:
    """Switch limits and minimum up times (as in tests/test_cia.py)."""
    prev = cons.get("w_prev")
    seq = ([prev] if prev is not None else []) + modes
    per_mode, total = [0] * m, 0
    for before, after in zip(seq[:-1], seq[1:]):
        if before != after:
            per_mode[before] += 1
            per_mode[after] += 1
            total += 1
    if "max_switches" in cons and any(c > s for c, s in zip(per_mode, np.broadcast_to(cons["max_switches"], (m,)))):
        return False
    if "max_total_switches" in cons and total > cons["max_total_switches"]:
        return False
    if "min_up_time" in cons:
        up = _per_mode(cons["min_up_time"], m)
        for s, e, i in _runs(modes):
            continues_prev = s == 0 and prev == i
            if e < len(modes) and not continues_prev and dt[s:e].sum() < up[i] - tol:
                return False
    return True


def _min_down_ok(modes: list[int], dt: np.ndarray, down: np.ndarray, prev: int | None, tol: float) -> bool:
    n = len(modes)
    for k in range(n):
        before = modes[k - 1] if k > 0 else prev
        if before is None or before == modes[k]:
            continue
        # mode `before` switched off at interval k: its next activation k2 needs sum dt[k..k2-1] >= D
        later = [k2 for k2 in range(k + 1, n) if modes[k2] == before]
        if later and dt[k : later[0]].sum() < down[before] - tol:
            return False
    return True


def ref_feasible(modes: list[int], m: int, dt: np.ndarray, cons: dict) -> bool:
    tol = 1e-9 * dt.max()
    prev = cons.get("w_prev")
    if not _old_ok(modes, m, dt, cons, tol):
        return False
    if "forbidden" in cons and any(cons["forbidden"][i, k] for k, i in enumerate(modes)):
        return False
    if "allowed" in cons:
        seq = ([prev] if prev is not None else []) + modes
        if any(a != b and not cons["allowed"][a, b] for a, b in zip(seq[:-1], seq[1:])):
            return False
    if "total_max_up_time" in cons:
        lim = _per_mode(cons["total_max_up_time"], m)
        if any(sum(dt[k] for k in range(len(modes)) if modes[k] == i) > lim[i] + tol for i in range(m)):
            return False
    if "max_up_time" in cons:
        lim = _per_mode(cons["max_up_time"], m)
        if any(dt[s:e].sum() > lim[i] + tol for s, e, i in _runs(modes)):
            return False
    if "min_down_time" in cons:
        return _min_down_ok(modes, dt, _per_mode(cons["min_down_time"], m), prev, tol)
    return True


def enumerate_optimum(w_rel: np.ndarray, dt: np.ndarray, cons: dict) -> tuple[float, int]:
    """(min eta over all feasible plans (inf: none), number of feasible plans)."""
    m, n = w_rel.shape
    plans = np.array(list(itertools.product(range(m), repeat=n)), dtype=int).reshape(-1, n)
    ok = np.array([ref_feasible(list(p), m, dt, cons) for p in plans], dtype=bool)
    if not ok.any():
        return np.inf, 0
    plans = plans[ok]
    onehot = (plans[:, None, :] == np.arange(m)[None, :, None]).astype(float)  # (P, M, N)
    err = np.cumsum((w_rel[None] - onehot) * dt, axis=2)
    return float(np.abs(err).max(axis=(1, 2)).min()), int(ok.sum())


def make_problem(w_rel: np.ndarray, dt, cons: dict) -> BinApprox:
    p = (
        BinApprox(w_rel, dt)
        .set_max_switches(cons.get("max_switches"))
        .set_max_total_switches(cons.get("max_total_switches"))
        .set_min_up_time(cons.get("min_up_time"))
        .set_previous_mode(cons.get("w_prev"))
        .set_min_down_time(cons.get("min_down_time"))
        .set_max_up_time(cons.get("max_up_time"))
        .set_total_max_up_time(cons.get("total_max_up_time"))
        .set_allowed_transitions(cons.get("allowed"))
        .set_forbidden_modes(cons.get("forbidden"))
    )
    return p


# ---------------------------------------------------------------------------
# random instances (seeded)
# ---------------------------------------------------------------------------

FAMILIES = ("min_down_time", "max_up_time", "total_max_up_time", "allowed", "forbidden")
OLD = ("max_switches", "max_total_switches", "min_up_time")


def _duration(rng: np.random.Generator, m: int, lo: float, hi: float, dt_unit: float | None):
    """A scalar or per-mode duration; on a uniform grid often a multiple of dt (boundary ties)."""
    size = None if rng.random() < 0.5 else m
    if dt_unit is not None and rng.random() < 0.5:
        return rng.integers(max(0, round(lo / dt_unit)), round(hi / dt_unit) + 1, size=size) * dt_unit
    return rng.uniform(lo, hi, size=size)


def _draw(rng: np.random.Generator, name: str, m: int, n: int, dt: np.ndarray, uniform: bool):
    horizon, unit = float(dt.sum()), float(dt[0]) if uniform else None
    if name == "min_down_time":
        return _duration(rng, m, 0.0, 0.6 * horizon, unit)
    if name == "max_up_time":
        return _duration(rng, m, 0.5 * dt.min(), 0.7 * horizon, unit)
    if name == "total_max_up_time":
        return _duration(rng, m, 0.2 * horizon, horizon, unit)
    if name == "allowed":
        return rng.random((m, m)) < 0.6
    if name == "forbidden":
        return rng.random((m, n)) < 0.25
    if name == "max_switches":
        return int(rng.integers(0, 5))
    if name == "max_total_switches":
        return int(rng.integers(0, 4))
    return _duration(rng, m, 0.0, 0.4 * horizon, unit)  # min_up_time


def random_instance(seed: int, names: tuple[str, ...]):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 4))
    n = int(rng.integers(1, 9 if m == 2 else 8))
    if rng.random() < 0.5:
        w_rel = rng.dirichlet(np.ones(m), size=n).T
    else:  # tie-heavy columns: weights 1/s on s modes
        w_rel = np.zeros((m, n))
        for c in range(n):
            size = int(rng.integers(1, m + 1))
            w_rel[rng.permutation(m)[:size], c] = 1.0 / size
    uniform = rng.random() < 0.5
    dt = np.full(n, 0.1) if uniform else rng.uniform(0.05, 0.15, n)
    cons = {name: _draw(rng, name, m, n, dt, uniform) for name in names}
    if rng.random() < 0.6:
        cons["w_prev"] = int(rng.integers(0, m))
    return w_rel, (0.1 if uniform else dt), dt, cons


def _combo(seed: int) -> tuple[str, ...]:
    rng = np.random.default_rng(10_000 + seed)
    new = [f for f in FAMILIES if rng.random() < 0.5] or [FAMILIES[seed % len(FAMILIES)]]
    return tuple(new + [f for f in OLD if rng.random() < 0.3])


CASES = [(f"{name}-{seed}", seed, (name,)) for name in FAMILIES for seed in range(20)]
CASES += [(f"combo-{seed}", 100 + seed, _combo(seed)) for seed in range(60)]


def _check_against_enumeration(w_rel, dt, dt_arr, cons) -> None:
    m, n = w_rel.shape
    best, _ = enumerate_optimum(w_rel, dt_arr, cons)
    p = make_problem(w_rel, dt, cons)
    for res in (solve_bnb(p), solve_milp(p)):
        if np.isinf(best):
            assert res.status == "infeasible", res.method
            assert np.all(np.isnan(res.w)) and res.eta == np.inf
            continue
        assert res.status == "ok", res.method
        assert abs(res.eta - best) <= ETA_TOL, (res.method, res.eta, best)
        assert is_sos1(res.w) and p.is_feasible(res.w)
        assert ref_feasible([int(i) for i in np.argmax(res.w, axis=0)], m, dt_arr, cons)


@pytest.mark.parametrize("seed, names", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_solvers_match_exhaustive_enumeration(seed, names):
    w_rel, dt, dt_arr, cons = random_instance(seed, names)
    _check_against_enumeration(w_rel, dt, dt_arr, cons)


def _plans(m: int, n: int, seed: int):
    """Every plan of m modes on n intervals when there are at most 300, else 300 random ones: (modes, w)."""
    rng = np.random.default_rng(seed)
    plans = [list(x) for x in itertools.product(range(m), repeat=n)] if m**n <= 300 else None
    for modes in plans or [list(rng.integers(0, m, n)) for _ in range(300)]:
        w = np.zeros((m, n))
        w[modes, np.arange(n)] = 1.0
        yield modes, w


@pytest.mark.parametrize("seed", range(20))
def test_is_feasible_matches_reference(seed):
    names = _combo(seed + 500)
    w_rel, dt, dt_arr, cons = random_instance(seed + 500, names)
    m, n = w_rel.shape
    p = make_problem(w_rel, dt, cons)
    for modes, w in _plans(m, n, seed):
        assert p.is_feasible(w) == ref_feasible([int(i) for i in modes], m, dt_arr, cons), (modes, cons)


@pytest.mark.parametrize("seed", range(20))
def test_compiled_plan_check_matches_is_feasible(seed):
    """The heuristics' compiled check (cia._check) accepts exactly the plans is_feasible accepts, and
    its error is rounding_error to the bit."""
    names = _combo(seed + 700)
    w_rel, dt, _, cons = random_instance(seed + 700, names)
    m, n = w_rel.shape
    p = make_problem(w_rel, dt, cons)
    smax, rmax, minup, prev = p._arrays()
    extra, tol = p._extra_arrays(), DWELL_RTOL * float(p.dt.max())
    for modes, w in _plans(m, n, seed):
        plan = np.array(modes, dtype=np.int64)
        assert plan_feasible(plan, p.dt, smax, rmax, minup, prev, extra, tol) == p.is_feasible(w), (modes, cons)
        assert plan_error(p.w_rel, p.dt, plan) == rounding_error(w_rel, w, dt)


def test_compiled_sum_is_numpys_pairwise_sum():
    rng = np.random.default_rng(3)
    for _ in range(2000):
        n = int(rng.integers(1, 700))
        x = rng.uniform(0.01, 1.0, n) * 10.0 ** rng.integers(-3, 3)
        lo = int(rng.integers(0, n))
        hi = int(rng.integers(lo, n + 1))
        assert np_sum(x, lo, hi) == float(x[lo:hi].sum())


# ---------------------------------------------------------------------------
# larger instances (dominance memo at work), hand-computed examples
# ---------------------------------------------------------------------------

MEDIUM = [
    (2, 30, {"min_down_time": 0.3, "max_up_time": 0.4}),
    (3, 24, {"total_max_up_time": [0.8, 1.0, 1.2], "w_prev": 2}),
    (3, 24, {"allowed": np.array([[1, 1, 0], [0, 1, 1], [1, 0, 1]], dtype=bool), "min_down_time": 0.2}),
    (2, 30, {"max_up_time": [0.3, np.inf], "min_up_time": 0.2, "w_prev": 0, "max_total_switches": 6}),
]


@pytest.mark.parametrize("m, n, cons", MEDIUM)
def test_bnb_and_milp_agree_medium(m, n, cons):
    rng = np.random.default_rng(7 * m + n)
    w_rel = rng.dirichlet(np.ones(m), size=n).T
    p = make_problem(w_rel, 0.1, cons)
    rb, rm = solve_bnb(p), solve_milp(p)
    assert rb.status == rm.status == "ok"
    assert abs(rb.eta - rm.eta) <= ETA_TOL
    for res in (rb, rm):
        assert ref_feasible([int(i) for i in np.argmax(res.w, axis=0)], m, np.full(n, 0.1), cons)


def test_hand_computed_semantics():
    w_rel = np.array([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0]])
    exact = [0, 1, 0, 1]
    for method in ("bnb", "milp"):
        p = BinApprox(w_rel, 1.0)
        assert np.argmax(solve(p, method).w, axis=0).tolist() == exact
        # down time 2: 0,1,0 is not allowed (mode 0 off for 1 only); the last block may be cut
        res = solve(BinApprox(w_rel, 1.0).set_min_down_time(2.0), method)
        assert res.eta == pytest.approx(1.0) and res.status == "ok"
        # w_prev = 1 and first interval in mode 0: mode 1 is off from t = 0, so 0,1 is refused
        res = solve(
            BinApprox(np.array([[1.0, 0.0], [0.0, 1.0]]), 1.0).set_previous_mode(1).set_min_down_time(2), method
        )
        assert np.argmax(res.w, axis=0).tolist() != [0, 1]
        # max up time 1 with w_prev = 0 continued: the first run counts from t = 0 -> 0,1 allowed, 0,0 not
        res = solve(BinApprox(np.array([[1.0, 1.0], [0.0, 0.0]]), 1.0).set_previous_mode(0).set_max_up_time(1), method)
        assert np.argmax(res.w, axis=0).tolist() in ([0, 1], [1, 0]) and res.eta == pytest.approx(1.0)
        # transitions 0 -> 1 forbidden (also from w_prev): from w_prev = 0 the plan must stay in 0
        allowed = np.array([[True, False], [True, True]])
        res = solve(BinApprox(w_rel, 1.0).set_previous_mode(0).set_allowed_transitions(allowed), method)
        assert np.argmax(res.w, axis=0).tolist() == [0, 0, 0, 0]
        # every mode forbidden on interval 2: infeasible, all-NaN w
        res = solve(BinApprox(w_rel, 1.0).set_forbidden_modes(np.array([[0, 0, 1, 0], [0, 0, 1, 0]])), method)
        assert res.status == "infeasible" and np.all(np.isnan(res.w)) and res.eta == np.inf
        # total up times 1 + 2 cannot cover a horizon of 4
        res = solve(BinApprox(w_rel, 1.0).set_total_max_up_time([1.0, 2.0]), method)
        assert res.status == "infeasible"


def solve(p: BinApprox, method: str):
    return solve_bnb(p) if method == "bnb" else solve_milp(p)


def test_cia_convenience_passes_the_new_constraints():
    from solvers.cia import cia

    w_rel = np.array([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0]])
    for method in ("bnb", "milp"):
        res = cia(w_rel, 1.0, method=method, forbidden_modes=np.array([[0, 1, 1, 1], [1, 0, 0, 0]], dtype=bool))
        assert np.argmax(res.w, axis=0).tolist() == [0, 1, 1, 1]
        assert cia(w_rel, 1.0, method=method, max_up_time_s=0.5).status == "infeasible"


# ---------------------------------------------------------------------------
# setter validation
# ---------------------------------------------------------------------------

GOOD = np.full((2, 3), 0.5)


@pytest.mark.parametrize("setter", ["set_min_down_time", "set_max_up_time", "set_total_max_up_time"])
@pytest.mark.parametrize("bad", [-0.1, np.nan, [0.1, 0.2, 0.3], [[0.1, 0.1]], [0.1, np.nan], True, "x"])
def test_bad_durations_raise(setter, bad):
    name = setter.removeprefix("set_")
    with pytest.raises(ValueError, match=name):
        getattr(BinApprox(GOOD, 1.0), setter)(bad)


def test_durations_store_chain_and_clear():
    p = BinApprox(GOOD, 1.0)
    assert p.set_min_down_time(0.5).set_max_up_time([1.0, np.inf]).set_total_max_up_time(2.0) is p
    assert p.min_down_time.tolist() == [0.5, 0.5] and p.max_up_time.tolist() == [1.0, np.inf]
    assert p.total_max_up_time.tolist() == [2.0, 2.0] and p.has_extra_constraints
    with pytest.raises(ValueError, match="min_down_time"):
        p.set_min_down_time(np.inf)  # a minimum must be finite; inf means "no limit" only for maxima
    p.set_min_down_time(None).set_max_up_time(None).set_total_max_up_time(None)
    assert p.min_down_time is None and p.max_up_time is None and p.total_max_up_time is None


@pytest.mark.parametrize("bad", [np.ones((3, 3), bool), np.ones(2, bool), np.full((2, 2), 0.5), [[1, 2], [0, 1]], "ab"])
def test_bad_allowed_transitions_raise(bad):
    with pytest.raises(ValueError, match="allowed_transitions"):
        BinApprox(GOOD, 1.0).set_allowed_transitions(bad)


@pytest.mark.parametrize(
    "bad", [np.ones((3, 2), bool), np.ones((2, 2), bool), np.full((2, 3), np.nan), [[1, 0, 2]] * 2]
)
def test_bad_forbidden_modes_raise(bad):
    with pytest.raises(ValueError, match="forbidden_modes"):
        BinApprox(GOOD, 1.0).set_forbidden_modes(bad)


def test_masks_store_chain_and_clear():
    p = BinApprox(GOOD, 1.0)
    assert p.set_allowed_transitions([[0, 0], [1, 0]]).set_forbidden_modes(np.eye(2, 3)) is p
    assert p.allowed_transitions.tolist() == [[True, False], [True, True]]  # diagonal ignored (True)
    assert p.forbidden_modes.dtype == bool and p.forbidden_modes.sum() == 2
    p.set_allowed_transitions(None).set_forbidden_modes(None)
    assert p.allowed_transitions is None and p.forbidden_modes is None and not p.has_extra_constraints
