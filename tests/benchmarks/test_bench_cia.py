"""pytest-benchmark: CIA branch-and-bound vs the HiGHS MILP on the same instances, and the cost of
one ``cia()`` call on small instances (against pycombina's ``CombinaBnB`` when it is installed).

Instances: seeded random relaxed controls (i.i.d. Dirichlet(1, 1, 1) columns), M = 3 modes,
N = 80 intervals of 0.05 s, at most 5 switches per mode (``set_max_switches(5)``).  One round
solves all instances.  The small ones (``SMALL``): M = 2, N = 10, 2 switches per mode ("tiny") and
M = 3, N = 40, 4 switches per mode ("easy"), same grid; one round is one call, validation, heuristics
and result included, so these measure the fixed cost of a call.

In the normal test run benchmarks are disabled: each body runs once, and the MILP gets only
``MILP_TIME_LIMIT_DISABLED_S`` per instance, so it stops with status ``'limit'``.  To measure:
``pytest tests/benchmarks/test_bench_cia.py --benchmark-enable --benchmark-only``.  HiGHS needs minutes
per instance here, so the MILP runs one round with ``MILP_TIME_LIMIT_S`` per instance; an
instance that hits it is reported with status ``'limit'`` (its time is then a lower bound).
"""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

from solvers.cia import BinApprox, CiaResult, cia, solve_bnb, solve_milp
from solvers.rounding import is_sos1

SEEDS = (0, 1, 2)
M, N, DT, MAX_SWITCHES = 3, 80, 0.05, 5
BNB_ROUNDS = 5
MILP_ROUNDS = 1
MILP_TIME_LIMIT_S = 600.0
MILP_TIME_LIMIT_DISABLED_S = 1.0
SMALL = {"tiny": (2, 10, 2), "easy": (3, 40, 4)}  # name: (M, N, max switches per mode), dt = DT
SMALL_ROUNDS = 500


def _instances() -> list[BinApprox]:
    out = []
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        w_rel = rng.dirichlet(np.ones(M), size=N).T
        out.append(BinApprox(w_rel, DT).set_max_switches(MAX_SWITCHES))
    return out


@pytest.fixture(scope="module")
def instances() -> list[BinApprox]:
    return _instances()


@pytest.fixture(scope="module")
def optima(instances) -> list[float]:
    """Reference optima from the branch-and-bound (cross-checked against HiGHS in test_cia.py)."""
    return [solve_bnb(p).eta for p in instances]


def _info(results: list[CiaResult]) -> dict:
    return {
        "eta": [r.eta for r in results],
        "nodes": [r.nodes for r in results],
        "status": [r.status for r in results],
        "lower_bound": [r.lower_bound for r in results],
        "solve_s": [r.solve_s for r in results],
    }


def test_bench_cia_bnb(benchmark, instances, optima):
    results = benchmark.pedantic(
        lambda: [solve_bnb(p) for p in instances], rounds=BNB_ROUNDS, warmup_rounds=1, iterations=1
    )
    benchmark.extra_info.update(_info(results))
    for p, r, opt in zip(instances, results, optima):
        assert r.status == "ok"
        assert is_sos1(r.w) and p.is_feasible(r.w)
        assert r.eta == opt


def test_bench_cia_milp(benchmark, instances, optima):
    limit = MILP_TIME_LIMIT_DISABLED_S if benchmark.disabled else MILP_TIME_LIMIT_S
    results = benchmark.pedantic(
        lambda: [solve_milp(p, time_limit_s=limit) for p in instances], rounds=MILP_ROUNDS, iterations=1
    )
    benchmark.extra_info.update(_info(results), time_limit_s=limit)
    for p, r, opt in zip(instances, results, optima):
        assert r.status in ("ok", "limit")
        assert r.lower_bound <= opt + 1e-9
        if r.status == "ok":
            assert abs(r.eta - opt) <= 1e-9
        if np.all(np.isfinite(r.w)):
            assert is_sos1(r.w) and p.is_feasible(r.w) and r.eta >= opt - 1e-9


def _small(name: str) -> tuple[np.ndarray, int]:
    m, n, max_switches = SMALL[name]
    return np.random.default_rng(0).dirichlet(np.ones(m), size=n).T, max_switches


@pytest.mark.parametrize("name", SMALL)
def test_bench_cia_call_small(benchmark, name):
    w_rel, max_switches = _small(name)
    result = benchmark.pedantic(
        lambda: cia(w_rel, DT, max_switches=max_switches), rounds=SMALL_ROUNDS, warmup_rounds=5, iterations=1
    )
    benchmark.extra_info.update(_info([result]), max_switches=max_switches)
    p = BinApprox(w_rel, DT).set_max_switches(max_switches)
    assert result.status == "ok" and is_sos1(result.w) and p.is_feasible(result.w)
    assert result.eta == solve_bnb(p).eta


def _pycombina_solve(pycombina, w_rel: np.ndarray, max_switches: int) -> tuple[float, np.ndarray]:
    """One pycombina call on the same instance: BinApprox on the time points (on a copy, with no
    rounding of entries near 0 or 1: its default ``binary_threshold`` changes the problem, in
    place), the same per-mode switch limit, CombinaBnB (its progress output discarded)."""
    t = DT * np.arange(w_rel.shape[1] + 1)
    binapprox = pycombina.BinApprox(t=t, b_rel=w_rel.copy(), binary_threshold=0.0)
    binapprox.set_n_max_switches(n_max_switches=[max_switches] * w_rel.shape[0])
    with contextlib.redirect_stdout(io.StringIO()):
        pycombina.CombinaBnB(binapprox).solve()
    return float(binapprox.eta), np.asarray(binapprox.b_bin, dtype=float)


@pytest.mark.parametrize("name", SMALL)
def test_bench_pycombina_call_small(benchmark, name):
    pycombina = pytest.importorskip("pycombina", reason="pycombina is not installed: no baseline to compare with")
    w_rel, max_switches = _small(name)
    eta, b_bin = benchmark.pedantic(
        lambda: _pycombina_solve(pycombina, w_rel, max_switches), rounds=SMALL_ROUNDS, warmup_rounds=5, iterations=1
    )
    benchmark.extra_info.update(eta=[eta], max_switches=max_switches)
    assert abs(eta - cia(w_rel, DT, max_switches=max_switches).eta) <= 1e-9
    assert BinApprox(w_rel, DT).set_max_switches(max_switches).is_feasible(b_bin)
