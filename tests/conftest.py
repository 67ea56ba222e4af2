"""Shared fixtures: small problems with known answers, and a results folder of the paper suite."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # helpers and test plugins (plugins_for_tests:Class)

# sur's default jit=auto would spend most of a fresh CI run in gcc (each NSB robot's NLP is ~10 s
# of C, and the tests build dozens of problems); tests run the NLP functions interpreted, which
# gives the same numbers. Workers of the harness inherit this. The tests of jit itself ask for
# jit=on or unset this (tests/test_fast_mpc.py), and the measured fast-MPC benchmark runs the
# real default.
os.environ.setdefault("MIOCP_BENCH_JIT", "off")

from tests_helpers import run_cli  # noqa: E402


@pytest.fixture(scope="session")
def paper_run(tmp_path_factory) -> dict:
    """``miocp-bench run --json`` with no other arguments: the paper suite, run once per session."""
    out = tmp_path_factory.mktemp("paper")
    proc = run_cli("run", "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    rows = [json.loads(line) for line in proc.stdout.splitlines() if line.strip()]
    return {"out": out, "rows": {(r["scenario"], r["solver"]): r for r in rows}, "proc": proc, "list": rows}


@pytest.fixture(autouse=True)
def _fresh_problems():
    """Each test builds its own problems: the harness keeps those it built for the rest of its
    process (benchmark.runner.PROBLEMS), which here is the whole test session."""
    yield
    from benchmark.run import runner

    runner.PROBLEMS.clear()
