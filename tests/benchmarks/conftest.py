"""pytest-benchmark suite (``pytest tests/benchmarks --benchmark-enable --benchmark-only``).

In the normal test run benchmarks are disabled: each body runs once, as a test, so that the
suite cannot rot. Every entry stores cost, switches, max_violation and status in extra_info;
``miocp-bench report --from-pytest-benchmark FILE.json`` renders a ``--benchmark-json`` file.
"""

from __future__ import annotations

import pytest

import formulations


@pytest.fixture(scope="session")
def static_problem():
    return formulations.build("nsb_static")


@pytest.fixture
def enabled(request) -> bool:
    """True when benchmarks really measure (--benchmark-enable): heavy variants run only then."""
    return bool(request.config.getoption("benchmark_enable")) or not request.config.getoption("benchmark_disable")


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """After test_bench_defaults: the default sur's time over the fastest configuration's, per group."""
    from tests_helpers import DEFAULTS_TIMES, defaults_summary

    lines = defaults_summary(DEFAULTS_TIMES)
    if lines:
        terminalreporter.section("sur defaults: time of the default / fastest configuration")
        for line in lines:
            terminalreporter.write_line(line)
