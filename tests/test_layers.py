"""The packages import only downwards, and no two modules import each other.

formulations <- solvers <- benchmark <- reports <- miocp_bench (the command line); inside
``solvers/``: the interface (``status``, ``base``, ``options``, ``registry``, ``hooks``) <- ``rounding`` (and its public
import ``solvers.cia``) and ``transcription`` <- ``mpc`` <- ``backends``; inside ``benchmark/``: the results'
vocabulary (``contract``, ``tables``) <- ``store`` (a results folder) <- ``run`` (cases into a store)
<- ``planning`` (suites and plans of cases), ``analysis`` (results read back) and ``checks`` (plugin
conformance). ``tools/`` (documentation generators) may import anything; nothing imports it.
A module kept at an old path as an alias of its new one (``sys.modules[__name__] = module``, nothing
else) is of its target's layer: ``benchmark.cli`` is the command line's.
Imports are read from the source (every ``import``, module level or inside a function, except
those under ``if TYPE_CHECKING:``), so a lazy import cannot hide a cycle; ``from package import
name`` is an edge to the package's ``__init__`` unless ``name`` is one of its modules, so a module
that takes a name from its own package's ``__init__``, which imports the module, is a cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("formulations", "solvers", "benchmark", "reports", "miocp_bench")
LAYER = {"formulations": 0, "solvers": 1, "benchmark": 2, "reports": 3, "miocp_bench": 4, "tools": 5}
SOLVER_LAYER = {
    "status": 0,
    "base": 0,
    "options": 0,
    "registry": 0,
    "hooks": 0,
    "rounding": 1,
    "cia": 1,
    "transcription": 1,
    "mpc": 2,
    "backends": 3,
}
BENCHMARK_LAYER = {
    "contract": 0,
    "tables": 0,
    "store": 1,
    "run": 2,
    "planning": 3,
    "analysis": 3,
    "checks": 3,
}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def imports_of(path: Path) -> set[str]:
    """The project modules ``path`` imports (absolute names; ``from pkg import mod`` counts as pkg.mod)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            submodules = {f"{base}.{alias.name}" for alias in node.names}
            found.update(submodules)
            if not submodules <= set(MODULES):  # a name of the package's __init__, not only its modules
                found.add(base)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8")))
    known = set(MODULES)
    return {m for m in found if m in known and m != name}


MODULES = {module_name(p): p for pkg in (*PACKAGES, "tools") for p in sorted((ROOT / pkg).rglob("*.py"))}
GRAPH = {name: imports_of(path) for name, path in MODULES.items()}


def alias_target(path: Path) -> str | None:
    """The module an old-path alias stands for: a module whose statements are its docstring, imports
    of ``sys`` and of one project module, ``sys.modules[__name__] = module`` and at most an
    ``if __name__ == "__main__":`` block; None for any other module."""
    body = ast.parse(path.read_text(encoding="utf-8")).body
    assigns = [s for s in body if isinstance(s, ast.Assign)]
    others = [
        s
        for s in body
        if not isinstance(s, (ast.Import, ast.ImportFrom, ast.Assign, ast.If))
        and not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant))
    ]
    target = assigns[0].targets[0] if len(assigns) == 1 else None
    is_alias = (
        isinstance(target, ast.Subscript)
        and isinstance(target.value, ast.Attribute)
        and target.value.attr == "modules"
        and isinstance(target.slice, ast.Name)
        and target.slice.id == "__name__"
    )
    project = sorted(GRAPH[module_name(path)])
    return project[0] if is_alias and not others and len(project) == 1 else None


ALIASES = {name: target for name, path in MODULES.items() if (target := alias_target(path))}
"""Old module paths that are the same module as a new one (``benchmark.runner`` is ``benchmark.run.runner``)."""


def layer(name: str) -> int:
    return LAYER[ALIASES.get(name, name).split(".")[0]]


def benchmark_layer(name: str) -> int | None:
    parts = ALIASES.get(name, name).split(".")
    return BENCHMARK_LAYER.get(parts[1]) if parts[0] == "benchmark" and len(parts) > 1 else None


def solver_layer(name: str) -> int | None:
    parts = name.split(".")
    return SOLVER_LAYER.get(parts[1]) if parts[0] == "solvers" and len(parts) > 1 else None


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_go_down(name):
    up = sorted(dep for dep in GRAPH[name] if layer(dep) > layer(name))
    assert not up, f"{name} imports the higher layer(s) {up}"
    own = solver_layer(name)
    if own is not None:
        higher = sorted(dep for dep in GRAPH[name] if (solver_layer(dep) or 0) > own)
        assert not higher, f"{name} imports solvers/ modules above its role: {higher}"
    own = benchmark_layer(name)
    if own is not None:
        higher = sorted(dep for dep in GRAPH[name] if (benchmark_layer(dep) or 0) > own)
        assert not higher, f"{name} imports benchmark/ modules above its role: {higher}"


def test_no_import_cycles():
    """Depth-first search for a cycle among the project's modules (a package's ``__init__`` that
    re-exports its modules is an edge like any other, and so is a module's import of a name from
    its package's ``__init__``)."""
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for dep in sorted(GRAPH[node]):
            if state.get(dep) == 1:
                return path[path.index(dep) :] + [dep]
            if dep not in state and (cycle := visit(dep)):
                return cycle
        path.pop()
        state[node] = 2
        return None

    for name in sorted(GRAPH):
        if name not in state and (cycle := visit(name)):
            pytest.fail("import cycle: " + " -> ".join(cycle))


def test_the_checker_sees_imports():
    """The graph is not vacuous: known edges are found, relative and lazy ones included."""
    assert "solvers.transcription.nlp" in GRAPH["solvers.backends.sur"]
    assert "benchmark.run.runner" in GRAPH["benchmark.run.executor"]
    assert "reports" in GRAPH["miocp_bench.cli"]
    assert "benchmark.run.worker" in GRAPH["benchmark.run.forkserver"]  # ``from . import worker``
    assert "benchmark.run" not in GRAPH["benchmark.run.forkserver"]  # ... names a module, not the __init__
    assert "reports.templating" in GRAPH["reports.pytest_benchmark"]


def test_old_paths_are_aliases_of_their_layer():
    """The modules kept at their old paths are recognised as aliases, so that they take their
    target's layer (``benchmark.cli`` imports the command line, above reports, legitimately)."""
    assert ALIASES["benchmark.cli"] == "miocp_bench.cli"
    assert ALIASES["benchmark.runner"] == "benchmark.run.runner"
    assert layer("benchmark.cli") == LAYER["miocp_bench"]
    assert "benchmark.run.executor" not in ALIASES  # a module with code of its own is not an alias
