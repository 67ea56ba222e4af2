"""The agents' NLPs of a sample in worker processes: the serial loop's bits, failures as errors, no orphans."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

import solvers
from benchmark.run.simulate import closed_loop
from solvers.backends.sur import AUTO_WORKERS_MIN_AGENTS, WORKERS_ENV, worker_count
from solvers.base import SolverError
from tests.test_shapes import fleet


def test_workers_give_the_serial_closed_loop_to_the_bit():
    problem = fleet(targets=(0.7, -0.4, 1.3, 0.2, -0.9))
    serial = closed_loop(problem, solvers.get("sur")(workers=1).compile(problem))
    compiled = solvers.get("sur")(workers=3).compile(problem)
    assert compiled.mpc.pool is not None and compiled.mpc.pool.workers == 3
    parallel = closed_loop(problem, compiled)
    again = closed_loop(problem, compiled)  # reset() reaches the workers' warm starts
    for run in (parallel, again):
        np.testing.assert_array_equal(run.w, serial.w)
        np.testing.assert_array_equal(run.x, serial.x)
        np.testing.assert_array_equal(run.w_rel, serial.w_rel)
    compiled.mpc.pool.close()


def test_a_failing_worker_is_an_error_of_that_sample_and_the_next_sample_runs():
    problem = fleet()
    compiled = solvers.get("sur")(workers=2).compile(problem)
    pool = compiled.mpc.pool
    good = compiled.solve(problem.x0, 0.0, problem.p_default)
    bad_x0 = np.asarray(problem.x0, float).copy()
    bad_x0[1] = np.nan  # agent 1 is worker 1's; its NLP refuses the state
    with pytest.raises(SolverError, match="worker 1: ProblemError"):
        pool.solve(bad_x0, 0.0, problem.p_default)
    again = compiled.solve(problem.x0, 0.0, problem.p_default)
    np.testing.assert_array_equal(again.w, good.w)
    pool.close()


def test_a_dead_worker_is_an_error_not_a_hang_and_close_reaps_the_workers():
    problem = fleet()
    compiled = solvers.get("sur")(workers=2).compile(problem)
    pool = compiled.mpc.pool
    (pid,) = pool._pids
    os.kill(pid, signal.SIGKILL)
    for _ in range(3):  # the sample that finds it dead, and every later one: an error, never a hang
        with pytest.raises(SolverError, match="died"):
            compiled.solve(problem.x0, 0.0, problem.p_default)
    pool.close()
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)  # reaped: no zombie left
    with pytest.raises(SolverError, match="closed"):
        pool.solve(np.asarray(problem.x0, float), 0.0, problem.p_default)


def test_worker_count_auto_is_one_for_small_problems_and_capped_by_the_environment(monkeypatch):
    small = fleet(targets=tuple(0.1 * i + 0.05 for i in range(AUTO_WORKERS_MIN_AGENTS - 1)))
    big = fleet(targets=tuple(0.1 * i + 0.05 for i in range(AUTO_WORKERS_MIN_AGENTS)))
    assert worker_count("auto", small) == 1
    assert worker_count(3, small) == 3
    monkeypatch.setenv(WORKERS_ENV, "1")
    assert worker_count("auto", big) == 1
    monkeypatch.delenv(WORKERS_ENV)
    assert worker_count("auto", big) == len(os.sched_getaffinity(0))
    for bad in (0, -1, "two", True):
        with pytest.raises(ValueError, match="workers"):
            solvers.get("sur")(workers=bad)


def test_closing_one_pool_does_not_wait_on_workers_forked_for_another():
    """A pool forked after another must not keep the first one's pipe open: closing the first
    ends its workers at once (a later pool's workers close the pipes they inherit)."""
    problem = fleet()
    first = solvers.get("sur")(workers=2).compile(problem).mpc.pool
    second = solvers.get("sur")(workers=2).compile(problem).mpc.pool
    (pid,) = first._pids
    first.close()
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)
    compiled_again = second.solve(np.asarray(problem.x0, float), 0.0, problem.p_default)
    assert len(compiled_again) == 3
    second.close()


def test_a_pool_is_not_pickled_and_not_used_from_a_forked_process():
    import pickle

    problem = fleet()
    pool = solvers.get("sur")(workers=2).compile(problem).mpc.pool
    with pytest.raises(TypeError, match="cannot be pickled"):
        pickle.dumps(pool)
    pid = os.fork()
    if pid == 0:  # a copy of the pool in a child process refuses to solve
        try:
            pool.solve(np.asarray(problem.x0, float), 0.0, problem.p_default)
            os._exit(1)
        except SolverError:
            os._exit(0)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    assert len(pool.solve(np.asarray(problem.x0, float), 0.0, problem.p_default)) == 3
    pool.close()


def test_workers_are_primed_before_the_pool_is_ready_and_keep_no_warm_start():
    """Each process warms up its copy of the solvers when the pool is made (no page faults left
    for the first sample) and then forgets it: the first sample is a cold solve, as in the serial loop."""
    problem = fleet()
    serial = solvers.get("sur")(workers=1).compile(problem).solve(problem.x0, 0.0, problem.p_default)
    compiled = solvers.get("sur")(workers=2).compile(problem)
    assert all(part._last is None for part in compiled.mpc.parts)
    first = compiled.solve(problem.x0, 0.0, problem.p_default)
    np.testing.assert_array_equal(first.w_rel, serial.w_rel)
    compiled.mpc.pool.close()
