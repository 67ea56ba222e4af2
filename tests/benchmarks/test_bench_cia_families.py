"""pytest-benchmark: the CIA rounding search (``solve_bnb``) and the reachability DP (``solve_dp``) on the
seeded hard families of :mod:`solvers.rounding.cia._families` (per-mode switch limits, total maximum up
times, infeasibility under all constraint types, everything combined).

The search gets ``TIME_LIMIT_S`` per instance (status ``'limit'`` when it stops); the DP gets a budget of
``DP_STATES`` states from the heuristics' incumbent (status ``'limit'`` when it runs out).  In the normal test
run benchmarks are disabled and each body runs once with the small limits.  To measure:
``pytest tests/benchmarks/test_bench_cia_families.py --benchmark-enable --benchmark-only``.
"""

from __future__ import annotations

import numpy as np
import pytest

from solvers.cia import solve_bnb
from solvers.rounding.cia._check import plan_error
from solvers.rounding.cia._dp import solve_dp
from solvers.rounding.cia._families import FAMILIES, family_instance
from solvers.rounding.cia._incumbent import heuristic_incumbent

SEEDS = (0, 1, 2)
TIME_LIMIT_S, TIME_LIMIT_DISABLED_S = 10.0, 0.2
DP_STATES, DP_STATES_DISABLED = 20_000_000, 20_000


def _enabled(benchmark) -> bool:
    return not getattr(benchmark, "disabled", True)


@pytest.mark.parametrize("name", list(FAMILIES))
def test_bench_bnb_on_family(benchmark, name):
    problems = [family_instance(name, s) for s in SEEDS]
    limit = TIME_LIMIT_S if _enabled(benchmark) else TIME_LIMIT_DISABLED_S
    results = benchmark.pedantic(lambda: [solve_bnb(p, time_limit_s=limit) for p in problems], rounds=1)
    benchmark.extra_info.update({f"seed{s}": [r.status, r.eta, r.nodes] for s, r in zip(SEEDS, results)})
    for p, r in zip(problems, results):
        assert r.status in ("ok", "limit", "infeasible")
        assert np.isinf(r.eta) or p.is_feasible(r.w)  # a limit may stop before any plan


@pytest.mark.parametrize("name", list(FAMILIES))
def test_bench_dp_on_family(benchmark, name):
    problems = [family_instance(name, s) for s in SEEDS]
    starts = [heuristic_incumbent(p)[0] for p in problems]
    budget = DP_STATES if _enabled(benchmark) else DP_STATES_DISABLED
    results = benchmark.pedantic(lambda: [solve_dp(p, s, budget) for p, s in zip(problems, starts)], rounds=1)
    info = {}
    for seed, p, (status, modes, states) in zip(SEEDS, problems, results):
        eta = plan_error(p.w_rel, p.dt, modes) if modes is not None else np.inf
        info[f"seed{seed}"] = [status, eta, states]
        assert status in ("ok", "limit", "infeasible")
        assert modes is None or p.is_feasible(np.eye(p.n_modes)[:, modes])
    benchmark.extra_info.update(info)
