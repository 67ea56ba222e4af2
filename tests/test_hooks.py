"""The harness and the report name no built-in solver or problem family: they reach solvers and
families through the hooks of :mod:`solvers.hooks` only, and a plugin's declarations are seen
exactly as the built-ins' are (threads capped per run, a baseline, runs without figures, an
explanation of its defaults, a family's own report figures)."""

from __future__ import annotations

import ast
import re
import textwrap
import tomllib
from pathlib import Path

import pandas as pd
import pytest

import solvers
from benchmark.run import executor
from benchmark.run.executor import LocalExecutor
from benchmark.run.runner import Case
from formulations import registry as problem_registry
from miocp_bench.show import describe_scenario
from plugins_for_tests import THREADS_ENV
from reports import _figure_blocks, nsb_sections
from reports.runs import Run, baseline, split_figureless
from reports.scenario import ScenarioInfo
from solvers import hooks, registry

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("benchmark", "reports", "miocp_bench")
ENGLISH = {"fixed", "logic"}
"""Built-in names that are also ordinary words of the code (``Scenario.fixed``, ``FIXED_COLUMNS``,
"modes fixed"): flagged only where a string is the name itself (a selection by name)."""

ALLOWED: dict[str, tuple[set[str] | None, str]] = {
    "reports/nsb_sections.py": (
        None,
        "the nsb family's figure hook (its miocp_bench.figures entry point's value, as a plugin family's "
        "would be), shipped here because it draws with the report's helpers (its figures: reports.nsb_figures)",
    ),
    "benchmark/checks/problem_check.py": (
        {"sur", "logic", "fixed"},
        "the problem check kit runs a scenario with the reference solvers its documentation names: an "
        "open-loop sur solve, the problem's logic supervisor (fixed in a first mode without one)",
    ),
    "benchmark/checks/conformance.py": (
        {"nsb_encounter", "lotka_volterra"},
        "the solver conformance suite's instances are tiny members of the problem library, named as the "
        "test data they are",
    ),
    "benchmark/checks/testing.py": (
        {"nsb_encounter", "lotka_volterra"},
        "the conformance suite's bad-input tests, parametrised over those instances",
    ),
}
"""Files allowed to name built-ins (None: any), with the reason."""


def built_in_names() -> set[str]:
    """The solvers and scenarios this package registers (pyproject.toml) and the problem families
    of its scenarios."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    groups = project["entry-points"]
    names = set(groups[hooks.SOLVERS_GROUP])
    names |= {re.sub(r"_?<.*", "", name) for name in groups[hooks.PROBLEMS_GROUP]}  # templates: their stem
    scenarios = problem_registry.load_all()[0].values()
    return names | {s.problem for s in scenarios if s.source == problem_registry.BUILTIN_SOURCE}


def _documentation(tree: ast.AST) -> set[int]:
    """ids of the string constants that are documentation: docstrings and attribute docstrings
    (every string that is a statement of its own)."""
    return {
        id(node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)
    }


def _identifiers(node: ast.AST) -> list[str]:
    if isinstance(node, ast.Name):
        return [node.id]
    if isinstance(node, ast.Attribute):
        return [node.attr]
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return [node.name]
    if isinstance(node, ast.alias):
        return [node.asname or node.name, *node.name.split(".")]
    if isinstance(node, ast.ImportFrom):
        return (node.module or "").split(".")
    if isinstance(node, ast.arg):
        return [node.arg]
    if isinstance(node, ast.keyword) and node.arg:
        return [node.arg]
    return []


def _word(name: str) -> re.Pattern:
    return re.compile(rf"(?<![A-Za-z0-9_]){re.escape(name)}(?![A-Za-z0-9_])")


QUOTED = re.compile(r"`[^`]*`")
"""A Markdown code span: an example quoted for a reader (e.g. a column's meaning that the docs print)."""


def named_built_ins(source: str, names: set[str]) -> list[tuple[int, str, str]]:
    """(line, built-in name, where) for each place ``source`` names one: a string that is a name or
    a spec of one (``"sur"``, ``"cia[max_switches=2]"``), a word of a message that is a name not
    in ENGLISH (``"sur's defaults"``; not in a QUOTED example), an identifier with one as a part
    (``nsb_figures``, ``_sur_choice``). Documentation is not scanned."""
    tree = ast.parse(source)
    docs = _documentation(tree)
    distinct = {n: _word(n) for n in names - ENGLISH}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            text = node.value.strip()
            if text.split("[", 1)[0] in names:
                found.append((node.lineno, text.split("[", 1)[0], f"string {node.value!r}"))
                continue
            prose = QUOTED.sub("", text)
            found += [(node.lineno, n, f"message {node.value[:60]!r}") for n, w in distinct.items() if w.search(prose)]
        for identifier in _identifiers(node):
            joined = f"_{identifier.lower()}_"
            found += [
                (getattr(node, "lineno", 0), n, f"identifier {identifier}") for n in distinct if f"_{n}_" in joined
            ]
    return found


def test_the_scan_finds_names_in_code_and_ignores_documentation():
    names = {"sur", "fixed", "nsb", "lotka_volterra"}
    source = textwrap.dedent('''
        """Module docs may say sur, fixed and nsb."""
        from . import nsb_figures

        LIMIT = help_text("the same for every spelling (`sur[max_iter=3]` is `{}`)")
        """So may an attribute's: sur."""

        def _sur_choice(solver):
            """And a function's: nsb."""
            if solver == "fixed" or solver.startswith("lotka_volterra["):
                return f"{solver}: as sur does, the modes fixed"
            return "cia[max_switches=2]", "lotka_volterra[n_intervals=6]"
    ''')
    found = {(line, name) for line, name, _ in named_built_ins(source, names)}
    assert found == {(3, "nsb"), (8, "sur"), (10, "fixed"), (10, "lotka_volterra"), (11, "sur"), (12, "lotka_volterra")}


def test_benchmark_and_reports_name_no_built_in_solver_or_family():
    names = built_in_names()
    assert {"sur", "logic", "fixed", "nsb", "egerstedt", "nsb_static", "nsb_crossing"} <= names
    breaches, used = [], {path: set() for path in ALLOWED}
    for package in SCANNED:
        for path in sorted((ROOT / package).rglob("*.py")):
            relative = path.relative_to(ROOT).as_posix()
            allowed = ALLOWED.get(relative, (set(), ""))[0]
            for line, name, where in named_built_ins(path.read_text(encoding="utf-8"), names):
                if allowed is None or name in allowed:
                    used[relative].add(name)
                else:
                    breaches.append(f"{relative}:{line}: {name} ({where})")
    assert not breaches, "name a hook instead of the built-in:\n" + "\n".join(breaches)
    for path, (allowed, reason) in ALLOWED.items():  # an exception nothing needs any more is removed
        assert reason and used[path] and (allowed is None or used[path] == allowed), (path, used[path])


# --------------------------------------------------------------------------- the hooks, as the harness sees them
def test_the_built_ins_declare_their_hooks():
    assert hooks.is_baseline("logic") and not hooks.is_baseline("sur") and not hooks.is_baseline("no_such_solver")
    assert hooks.baselines() == ["logic"]
    assert not hooks.draws_trajectories("fixed") and hooks.draws_trajectories("sur")
    assert hooks.draws_trajectories("no_such_solver")  # a solver not installed here: the defaults
    assert hooks.family_figures("nsb") is nsb_sections.section_figures  # through the miocp_bench.figures group
    assert hooks.family_figures("egerstedt") is None


def test_each_run_gets_the_thread_cap_its_solver_declares(monkeypatch, tmp_path):
    monkeypatch.delenv(THREADS_ENV, raising=False)
    monkeypatch.delenv("MIOCP_BENCH_WORKERS", raising=False)
    assert executor._worker_env(tmp_path, 3, "sur")["MIOCP_BENCH_WORKERS"] == "3"  # sur's workers=auto
    assert "MIOCP_BENCH_WORKERS" not in executor._worker_env(tmp_path, 3, "logic")
    assert "MIOCP_BENCH_WORKERS" not in executor._worker_env(tmp_path, None, "sur")  # alone on the machine
    capped, plain = "plugins_for_tests:ThreadCappedSolver", "plugins_for_tests:EnvReportingSolver"
    cases = [Case("plugins_for_tests:small_problem", s, {}, "open_loop") for s in (capped, plain)]
    notices: list[str] = []
    results = list(LocalExecutor(2).run(cases, 120, on_notice=lambda case, line: notices.append(line)))
    assert [r.row["status"] for r in results] == ["ok", "ok"]
    cores = max(1, solvers.base.available_cores() // 2)
    assert f"thread_capped: {THREADS_ENV}={cores}" in notices  # its worker's environment, set by its hook
    assert f"env_reporting: {THREADS_ENV}=unset" in notices  # not another solver's


def _run(solver: str, name: str) -> Run:
    return Run({"solver": solver, "options": "{}"}, name, "C0", pd.DataFrame({"t_s": [0.0, 0.1]}))


def test_a_plugin_baseline_and_runs_without_figures_are_laid_out_by_their_declarations():
    base = _run("plugins_for_tests:PluginBaselineSolver", "base")
    plain = _run("plugins_for_tests:EnvReportingSolver", "plain")
    bare = _run("plugins_for_tests:NoFiguresSolver", "bare")
    runs = [plain, bare, base]
    assert baseline(runs) is base
    assert split_figureless([plain, bare]) == ([plain], [bare])
    assert split_figureless([bare]) == ([bare], [])  # nothing else to draw: drawn after all
    blocks = nsb_sections.closed_loop_blocks(runs, ScenarioInfo())
    assert [b.heading for b in blocks] == ["plain vs base", "Solve time per step, all runs"]
    assert any(note.startswith("bare: compared in the table") for note in blocks[0].notes)


@pytest.fixture
def plugin_distribution(tmp_path, monkeypatch):
    """A distribution registering solvers and family figures, on this process's path."""
    (tmp_path / "figures_for_tests.py").write_text(
        textwrap.dedent("""
        from reports.blocks import Block

        def section_figures(runs, info, mode):
            return [Block(f"custom {mode}: {', '.join(r.name for r in runs)}")]

        def raising(runs, info, mode):
            raise RuntimeError("figure hook exploded")

        def declining(runs, info, mode):
            return None
    """)
    )
    dist = tmp_path / "hooks_for_tests-0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: hooks-for-tests\nVersion: 0\n")
    (dist / "entry_points.txt").write_text(
        "[miocp_bench.solvers]\n"
        "explaining = plugins_for_tests:ExplainingSolver\n"
        "plugin_baseline = plugins_for_tests:PluginBaselineSolver\n"
        "[miocp_bench.figures]\n"
        "custom = figures_for_tests:section_figures\n"
        "raising = figures_for_tests:raising\n"
        "declining = figures_for_tests:declining\n"
        "unloadable = no_such_module_for_tests:section_figures\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    registry._discover.cache_clear()
    hooks._figure_entry_points.cache_clear()
    yield tmp_path
    registry._discover.cache_clear()
    hooks._figure_entry_points.cache_clear()


def test_show_asks_every_registered_solver_and_names_the_baselines(plugin_distribution):
    text = describe_scenario("plugins_for_tests:small_problem")
    assert "explaining's defaults on it: one guess per interval (6)" in text
    assert "sur's defaults on it: one NLP for the whole problem" in text
    assert "rule supervisor (logic, plugin_baseline): none" in text


def test_a_family_registers_its_report_figures(plugin_distribution):
    runs, info = [_run("plugins_for_tests:EnvReportingSolver", "plain")], ScenarioInfo()
    notes: list[str] = []
    blocks = _figure_blocks(runs, info, "custom", "closed_loop", notes)
    assert [b.heading for b in blocks] == ["custom closed_loop: plain"] and notes == []
    for family, note in [
        ("declining", None),
        ("no_such_family", None),
        ("raising", "figures of problem family 'raising': RuntimeError: figure hook exploded; the generic ones"),
        ("unloadable", "figures of problem family 'unloadable' failed to load from no_such_module_for_tests"),
    ]:
        notes = []
        blocks = _figure_blocks(runs, info, family, "open_loop", notes)
        assert [b.heading for b in blocks] == ["All backends"], family  # the generic figures
        assert (notes == []) if note is None else (len(notes) == 1 and notes[0].startswith(note)), (family, notes)
