"""run_isolated: a computation in a forked child, stopped when it does not answer in time."""

from __future__ import annotations

import os
import time

import pytest

from solvers.mpc.isolation import run_isolated


def test_the_value_comes_back_and_what_the_child_changes_stays_there():
    seen = []

    def compute():
        seen.append(os.getpid())
        return {"pid": os.getpid(), "squares": [k * k for k in range(5)]}

    outcome = run_isolated(compute, limit_s=30)
    assert outcome.ok and outcome.value["squares"] == [0, 1, 4, 9, 16]
    assert outcome.value["pid"] != os.getpid() and seen == []


def test_a_computation_that_never_returns_is_stopped_at_the_limit():
    start = time.monotonic()
    outcome = run_isolated(lambda: time.sleep(3600), limit_s=0.5)
    assert not outcome.ok and outcome.value is None
    assert outcome.why == "no answer within 0.5 s (stopped)"
    assert time.monotonic() - start < 30


def test_an_exception_comes_back_to_be_raised_again():
    def compute():
        raise ValueError("bad input x0")

    outcome = run_isolated(compute, limit_s=30)
    assert not outcome.ok and outcome.why == "ValueError: bad input x0"
    with pytest.raises(ValueError, match="bad input x0"):
        raise outcome.error


def test_a_child_that_dies_gives_a_reason():
    outcome = run_isolated(lambda: os._exit(3), limit_s=30)
    assert not outcome.ok and outcome.why == "the process computing it died"
