"""The conformance suite as pytest tests: import this module only under pytest.

Each ``test_*`` function runs one :mod:`benchmark.conformance` check on the ``solver_name``
fixture and skips with the check's reason where it raises :class:`~benchmark.conformance.NotApplicable`.
A plugin star-imports them into a test module of its own and defines ``solver_name``::

    import pytest
    from benchmark.checks.testing import *  # noqa: F401,F403 - the test_* functions

    @pytest.fixture(params=["greedy"])
    def solver_name(request):
        return request.param

Optional fixtures: ``solver_options`` (default ``{}``) and ``conformance_budget_s`` (default
:data:`~benchmark.conformance.DEFAULT_BUDGET_S`), see :mod:`benchmark.conformance`.
pytest is a test dependency, not a runtime one, which is why these wrappers live apart from the checks.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from .conformance import (
    DEFAULT_BUDGET_S,
    INSTANCES,
    NotApplicable,
    SolverRef,
    check_accepts_an_instance,
    check_bad_input,
    check_closed_loop,
    check_controls_held,
    check_expand_options,
    check_open_loop,
    check_reset,
    check_solve_twice,
    check_solver_class,
)

__all__ = [
    "test_accepts_an_instance",
    "test_bad_input",
    "test_closed_loop",
    "test_controls_held",
    "test_expand_options",
    "test_open_loop",
    "test_reset",
    "test_solve_twice",
    "test_solver_class",
]

_INSTANCE = pytest.mark.parametrize("instance", list(INSTANCES))
_BAD_INPUT = [("nsb_encounter", "x0"), ("nsb_encounter", "p"), ("lotka_volterra", "x0"), ("linear", "x0")]


def _fixture(request: pytest.FixtureRequest, name: str, default: Any) -> Any:
    """An optional fixture the plugin author may define; ``default`` without it."""
    try:
        return request.getfixturevalue(name)
    except pytest.FixtureLookupError:
        return default


def _run(check: Callable[..., None], *args: Any) -> None:
    """Run one check; a check that does not apply here is a skip with its reason."""
    try:
        check(*args)
    except NotApplicable as exc:
        pytest.skip(str(exc))


def _options(request: pytest.FixtureRequest) -> dict[str, Any]:
    return _fixture(request, "solver_options", {})


def test_solver_class(solver_name: SolverRef, request: pytest.FixtureRequest) -> None:
    _run(check_solver_class, solver_name, _options(request))


def test_accepts_an_instance(solver_name: SolverRef, request: pytest.FixtureRequest) -> None:
    _run(check_accepts_an_instance, solver_name, _options(request))


def test_controls_held(solver_name: SolverRef, request: pytest.FixtureRequest) -> None:
    _run(check_controls_held, solver_name, _options(request))


@_INSTANCE
def test_expand_options(solver_name: SolverRef, instance: str, request: pytest.FixtureRequest) -> None:
    _run(check_expand_options, solver_name, instance, _options(request))


@_INSTANCE
def test_solve_twice(solver_name: SolverRef, instance: str, request: pytest.FixtureRequest) -> None:
    _run(check_solve_twice, solver_name, instance, _options(request))


@_INSTANCE
def test_reset(solver_name: SolverRef, instance: str, request: pytest.FixtureRequest) -> None:
    _run(check_reset, solver_name, instance, _options(request))


@pytest.mark.parametrize("instance, field", _BAD_INPUT)
def test_bad_input(solver_name: SolverRef, instance: str, field: str, request: pytest.FixtureRequest) -> None:
    _run(check_bad_input, solver_name, instance, field, _options(request))


@_INSTANCE
def test_open_loop(solver_name: SolverRef, instance: str, request: pytest.FixtureRequest) -> None:
    _run(check_open_loop, solver_name, instance, _options(request))


@_INSTANCE
def test_closed_loop(solver_name: SolverRef, instance: str, request: pytest.FixtureRequest) -> None:
    budget_s = float(_fixture(request, "conformance_budget_s", DEFAULT_BUDGET_S))
    _run(check_closed_loop, solver_name, instance, _options(request), budget_s)
