"""The marginal cost of one more run: each round runs one tiny case (logic on nsb_static, a new seed
each round) in its own worker process and stores its row, as ``miocp-bench run`` does per run.

Two ways of starting the worker, measured in the same session: ``fresh interpreter`` (``python -m
benchmark.run.worker`` per run, the baseline: interpreter start and every import each time) and ``fork
server`` (forked from a server that imported the harness once; its start is outside the rounds,
paid once per suite). extra_info holds the last round's row quality, the way and the mode.
Target: the fork server's mean <= 0.1 s for the open-loop run on a 2-core machine.
"""

from __future__ import annotations

import itertools

import pytest

from benchmark.run.executor import execute_isolated, start_fork_server
from benchmark.run.runner import Case
from benchmark.store.storage import ResultsStore

ROUNDS = {"fresh interpreter": 6, "fork server": 25}
seeds = itertools.count()


@pytest.fixture(scope="module")
def server():
    started = start_fork_server([Case("nsb_static", "logic", {}, "open_loop")])
    assert started is not None, "no fork server here"
    yield started
    started.stop()


@pytest.mark.benchmark(group="harness: marginal cost of one run (logic on nsb_static)")
@pytest.mark.parametrize("mode", ["open_loop", "closed_loop"])
@pytest.mark.parametrize("way", list(ROUNDS))
def test_bench_marginal_cost_of_one_run(benchmark, server, tmp_path, way, mode):
    store = ResultsStore(tmp_path / "results")
    rows = []

    def one_run() -> None:
        case = Case("nsb_static", "logic", {}, mode, next(seeds))
        result = execute_isolated(case, server=server if way == "fork server" else None)
        store.append(result.row, result.trajectory)
        rows.append(result.row)

    try:
        benchmark.pedantic(one_run, rounds=ROUNDS[way], iterations=1, warmup_rounds=1)
    finally:
        store.close()
    row = rows[-1]
    benchmark.extra_info.update(
        way=way,
        mode=mode,
        status=row["status"],
        cost=row.get("cost"),
        switches=row.get("switches"),
        max_violation=row.get("max_violation"),
    )
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    assert len({r["run_id"] for r in rows}) == len(rows)  # distinct runs
