"""The shared conformance suite (:mod:`benchmark.conformance`) on every registered solver, proof that
it fails broken solvers, and broken plugins: warnings in ``list`` and error rows, not crashes."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import solvers
from benchmark.checks.conformance import (
    check_bad_input,
    check_closed_loop,
    check_controls_held,
    check_open_loop,
    check_reset,
    check_solve_twice,
    check_solver_class,
)
from benchmark.checks.testing import *  # noqa: F401,F403 - the suite's test_* functions, run on solver_name
from benchmark.run.executor import InProcessExecutor, run_cases
from benchmark.run.runner import Case, run_case
from solvers import registry
from solvers.base import Capabilities, Compiled, Solution, Solver
from tests_helpers import TESTS, open_loop_json, run_cli

KNOWN_FAILURES: dict[tuple[str, str], str] = {}
"""Built-ins that fail a check today, as strict xfails (an XPASS fails: remove the entry once fixed)."""


@pytest.fixture(params=solvers.names())
def solver_name(request: pytest.FixtureRequest) -> str:
    """Every registered solver: built-ins and installed plugins, through the entry points."""
    reason = KNOWN_FAILURES.get((request.param, request.node.originalname))
    if reason:
        request.applymarker(pytest.mark.xfail(reason=reason, strict=True))
    return request.param


# --------------------------------------------------------------------------- the suite can fail
class _Plan(Compiled):
    """Mode 0 everywhere; ``bend`` breaks one rule of the contract."""

    bend = ""

    def __init__(self, problem):
        super().__init__(problem)
        self.calls = 0

    def solve(self, x0, t0_s, p):
        pr = self.problem
        pr.check_state(x0), pr.check_params(p)
        self.calls += 1
        w = np.tile(pr.modes_to_w([0] * pr.n_groups), (pr.n_intervals, 1))
        u = np.tile(pr.u_init, (pr.n_intervals, 1))
        if self.bend == "relaxed":
            w = np.full_like(w, 0.5)
        if self.bend == "keeps_state" and self.calls > 1:  # a warm start that reset() does not forget
            w = np.tile(pr.modes_to_w([len(g.modes) - 1 for g in pr.mode_groups]), (pr.n_intervals, 1))
        if self.bend == "mutates":
            x0[...] = 0.0
        if self.bend == "moves_u":  # within the bounds, but a solver without continuous_controls must hold u_init
            u = u + 0.1
        if self.bend == "limit_later" and t0_s > 0:  # no plan, a verdict: the later steps fall back
            return Solution("limit", np.full_like(w, np.nan), u, message="no incumbent")
        return Solution("success" if self.bend == "status" else "ok", w, u)


def _solver(bend: str, **attributes) -> type[Solver]:
    compiled = type(f"_Plan_{bend}", (_Plan,), {"bend": bend})
    body = {
        "name": bend,
        "summary": f"breaks the contract: {bend}",
        "compile": lambda self, pr: compiled(pr),
        **attributes,
    }
    return type(f"Bends_{bend}", (Solver,), body)


@dataclasses.dataclass(frozen=True)
class _Required:
    level: int  # no default: Options() cannot be built


class _CrashesOnNaN(Compiled):
    def solve(self, x0, t0_s, p):
        if np.isnan(x0).any():
            raise RuntimeError(".../casadi/core/function.cpp: Error in Function::call for 'solver'")
        return _Plan(self.problem).solve(x0, t0_s, p)


BROKEN = [
    ("plugins_for_tests:CrashingSolver", check_solve_twice, "solve raised RuntimeError: solver exploded"),
    ("plugins_for_tests:BadShapeSolver", check_solve_twice, r"mode plan w has shape \(1, 1\)"),
    ("plugins_for_tests:FailsLaterSolver", check_solve_twice, "second solve.*RuntimeError: lost the licence server"),
    ("plugins_for_tests:FailsLaterSolver", check_closed_loop, "closed loop: .*lost the licence server"),
    ("plugins_for_tests:CrashingSolver", check_closed_loop, "NoPlanError.*solver exploded"),
    ("plugins_for_tests:CrashingSolver", check_open_loop, "NoPlanError.*solver exploded"),
    (_solver("relaxed"), check_solve_twice, "not binary"),
    (_solver("status"), check_solve_twice, "status 'success' is not one of"),
    (_solver("keeps_state"), check_reset, "after reset"),
    (_solver("limit_later"), check_closed_loop, r"steps without a plan.*'limit'.*no incumbent.*previous plan"),
    (_solver("mutates"), check_solve_twice, "modified its x0 or p"),
    (_solver("caps", capabilities={"open_loop": True}), check_solver_class, "not a solvers.base.Capabilities"),
    (_solver("required", Options=_Required), check_solver_class, r"Options\(\) must construct"),
    (_solver("nan", compile=lambda self, pr: _CrashesOnNaN(pr)), check_bad_input, "solve raised RuntimeError"),
    (_solver("moves_u"), check_controls_held, "u is not u_init, but the solver does not claim continuous_controls"),
    (
        _solver("warm", capabilities=Capabilities(warm_start=True)),
        check_reset,
        r"warm_start, but _Plan_warm has no reset\(\) of its own",
    ),
]


@pytest.mark.parametrize(
    "solver, check, message", BROKEN, ids=[f"{s if isinstance(s, str) else s.name}-{c.__name__}" for s, c, _ in BROKEN]
)
def test_the_checks_fail_broken_solvers(solver, check, message):
    args = (
        (solver, "nsb_encounter", "x0")
        if check is check_bad_input
        else (solver,)
        if check in (check_solver_class, check_controls_held)
        else (solver, "nsb_encounter")
    )
    with pytest.raises(AssertionError, match=message):
        check(*args)


def test_the_suite_run_as_a_plugin_author_would_fails_broken_plugins(tmp_path):
    """``from benchmark.checks.testing import *`` + a solver_name fixture, in a fresh pytest process."""
    (tmp_path / "test_plugin_suite.py").write_text(
        textwrap.dedent("""
        import pytest
        from benchmark.checks.testing import *  # noqa

        @pytest.fixture(params=["plugins_for_tests:CrashingSolver", "plugins_for_tests:BadShapeSolver",
                                "plugins_for_tests:FailsLaterSolver", "logic"])
        def solver_name(request):
            return request.param
    """)
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(TESTS), os.environ.get("PYTHONPATH")]))}
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rfs", str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=600,
    )
    assert proc.returncode == 1, proc.stdout[-3000:] + proc.stderr[-3000:]
    failed = [line for line in proc.stdout.splitlines() if line.startswith("FAILED")]
    for broken in ("CrashingSolver", "BadShapeSolver", "FailsLaterSolver"):
        assert any(f"test_solve_twice[plugins_for_tests:{broken}" in line for line in failed), (broken, failed)
        assert any(f"test_closed_loop[plugins_for_tests:{broken}" in line for line in failed), (broken, failed)
    assert not any("[logic" in line for line in failed), failed  # a good solver passes beside them


# --------------------------------------------------------------------------- plugins that fail to load
BROKEN_PLUGINS = {
    "broken_import": (
        "conformance_broken_import:Anything",
        "failed to load from conformance_broken_import",
        "RuntimeError: import exploded",
    ),
    "broken_init": ("conformance_broken:RaisesInInit", "failed to construct", "RuntimeError: init exploded"),
    "broken_available": (
        "conformance_broken:AvailableRaises",
        "available() raised",
        "RuntimeError: licence check exploded",
    ),
    "not_a_solver": ("conformance_broken:NotASolver", "is not a subclass of solvers.Solver", ""),
}


@pytest.fixture
def broken_plugins(tmp_path, monkeypatch) -> Path:
    """An installed distribution (a .dist-info on sys.path) registering four broken solvers."""
    (tmp_path / "conformance_broken_import.py").write_text('raise RuntimeError("import exploded")\n')
    (tmp_path / "conformance_broken.py").write_text(
        textwrap.dedent("""
        from solvers.base import Solver

        class RaisesInInit(Solver):
            name, summary = "broken_init", "raises in __init__"
            def __init__(self, **options):
                raise RuntimeError("init exploded")
            def compile(self, problem):
                raise AssertionError("never compiled")

        class AvailableRaises(Solver):
            name, summary = "broken_available", "available() raises"
            @classmethod
            def available(cls):
                raise RuntimeError("licence check exploded")
            def compile(self, problem):
                self.available()  # as scip does

        class NotASolver:
            pass
    """)
    )
    dist = tmp_path / "conformance_broken-0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: conformance-broken\nVersion: 0\n")
    (dist / "entry_points.txt").write_text(
        "[miocp_bench.solvers]\n" + "".join(f"{name} = {value}\n" for name, (value, _, _) in BROKEN_PLUGINS.items())
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    registry._discover.cache_clear()
    yield tmp_path
    registry._discover.cache_clear()
    for module in ("conformance_broken", "conformance_broken_import"):
        sys.modules.pop(module, None)


def test_broken_plugins_are_load_errors_and_warnings_and_the_rest_loads(broken_plugins):
    with pytest.warns(UserWarning) as warned:
        loaded, errors = solvers.load_all()
    assert set(errors) == set(BROKEN_PLUGINS)
    for name, (_, what, why) in BROKEN_PLUGINS.items():
        assert what in errors[name] and why in errors[name], errors[name]
        assert any(errors[name] in str(w.message) for w in warned)
    assert {"sur", "logic", "fixed", "cia", "bnb", "bonmin", "scip", "highs"} <= set(loaded)
    assert set(BROKEN_PLUGINS) <= set(solvers.names())  # still listed: asking for one gives its error


def test_broken_plugins_asked_for_in_a_run_are_error_rows_naming_the_failure(broken_plugins):
    cases = [Case("nsb_encounter", name) for name in BROKEN_PLUGINS] + [Case("nsb_encounter", "fixed", {"mode": "A"})]
    rows = run_cases(cases, executor=InProcessExecutor()).set_index("solver")  # the patched registry lives here
    for name, (_, _what, why) in BROKEN_PLUGINS.items():
        assert rows.loc[name, "status"] == "error"
        assert why in rows.loc[name, "error"], rows.loc[name, "error"]
    assert rows.loc["fixed", "status"] == "ok"
    with pytest.raises(registry.PluginError, match="failed to construct: RuntimeError: init exploded"):
        registry.create("broken_init")
    with pytest.raises(registry.PluginError, match="available"):
        registry.availability("broken_available")


def _cli(monkeypatch, plugins: Path, *args: str) -> subprocess.CompletedProcess:
    """The console script with the broken plugins' distribution on its path."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(plugins), os.environ.get("PYTHONPATH")])))
    return run_cli(*args)


def test_list_warns_about_broken_plugins_and_lists_the_rest(broken_plugins, monkeypatch):
    proc = _cli(monkeypatch, broken_plugins, "list")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    for name, (_, what, _) in BROKEN_PLUGINS.items():
        line = next(line for line in proc.stdout.splitlines() if line.strip().startswith(name))
        assert "failed to load" in line and what in line, line
    for name in ("sur", "logic", "fixed", "scip"):
        assert any(line.strip().startswith(name) for line in proc.stdout.splitlines())


@pytest.mark.parametrize("name", ["broken_import", "broken_init"])
def test_run_with_a_broken_plugin_gives_its_error_row_and_runs_the_rest(broken_plugins, name, tmp_path, monkeypatch):
    out = tmp_path / "out"
    proc = _cli(
        monkeypatch,
        broken_plugins,
        "run",
        "--scenario",
        "nsb_encounter",
        "--solver",
        name,
        "--solver",
        "fixed[mode=A]",
        *open_loop_json(out),
    )
    assert proc.returncode == 1, proc.stderr  # one run failed, the other ran
    assert "Traceback" not in proc.stderr
    rows = {r["solver"]: r for r in map(json.loads, proc.stdout.splitlines())}
    assert rows[name]["status"] == "error" and BROKEN_PLUGINS[name][2] in rows[name]["error"]
    assert rows["fixed"]["status"] == "ok"


def test_run_case_turns_a_plugin_load_failure_into_an_error_row(broken_plugins):
    row, frame = run_case(Case("nsb_encounter", "broken_import"))
    assert row["status"] == "error" and frame is None
    assert "PluginError" in row["error"] and "import exploded" in row["error"]
