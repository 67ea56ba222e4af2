"""Suites: problems x scenarios x solvers x solver options x repetitions, declared in TOML.

A suite file (the built-in ones are ``benchmark/suites/<name>.toml``; users pass their own with
``miocp-bench run --config FILE``)::

    description = "one line"
    repetitions = 1            # optional: seeds 0 .. n-1
    timeout_s = 600            # optional: wall-clock limit per run

    [[matrix]]                 # one or more blocks; the suite is their union
    scenarios = ["nsb_static", "egerstedt[n_intervals=20]",
                 { name = "mypkg.problems:build", options = { horizon_s = 4 } }]
    problems = ["egerstedt"]   # and/or every registered scenario of these problems
    solvers = ["sur", "cia[max_switches=2]", { name = "bnb", options = { time_limit_s = 30 } }]
    mode = "closed_loop"       # or "open_loop"

Everything is checked when the file is loaded: a malformed file is a :class:`SuiteError` naming
the file, the key and what is wrong, before anything runs.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import formulations
import solvers
from formulations.errors import MiocpBenchError
from formulations.problem import ProblemError
from formulations.registry import ProblemPluginError
from formulations.spec import (
    ScenarioSpec,
    SpecError,
    check_finite,
    check_option_key,
    option_text,
    spec_label,
    split_top_level,
)
from solvers import SolverSpec

from ..run.simulate import MODES
from ..store.inputs import InputError, loads_toml, read_text

__all__ = [
    "Suite",
    "Matrix",
    "SuiteError",
    "parse_suite",
    "load_suite",
    "builtin_suites",
    "builtin_suite",
    "parse_scenario",
    "solver_spec",
    "check_solver_spec",
    "option_table",
    "table_solver_spec",
]

_SUITE_KEYS = {"description", "repetitions", "timeout_s", "matrix"}
_MATRIX_KEYS = {"scenarios", "problems", "solvers", "mode"}


class SuiteError(MiocpBenchError, ValueError):
    """A malformed suite (file or command-line selection); the message names the field."""


ScenarioEntry = ScenarioSpec
"""A scenario name (registered, a template's instance, or ``module:function``) with its options,
checked against its builder and converted to the parameter types (it unpacks as ``(name, options)``)."""


@dataclass(frozen=True)
class Matrix:
    """One block of a suite: every scenario x every solver spec, in one mode (each spec read once,
    where the suite was: its TOML, the command line, a stored plan)."""

    scenarios: tuple[ScenarioSpec, ...]
    solvers: tuple[SolverSpec, ...]
    mode: str = "closed_loop"

    @property
    def scenario_names(self) -> tuple[str, ...]:
        """The scenarios' names, in order (without their options)."""
        return tuple(name for name, _ in self.scenarios)


@dataclass(frozen=True)
class Suite:
    """A named union of matrices, each run ``repetitions`` times (seeds 0 .. repetitions - 1)."""

    name: str
    matrices: tuple[Matrix, ...]
    description: str = ""
    repetitions: int = 1
    timeout_s: float | None = None
    source: str = field(default="", compare=False)

    def select(
        self,
        scenarios: Sequence[ScenarioSpec] = (),
        solver_specs: Sequence[SolverSpec | str] = (),
        mode: str | None = None,
        repetitions: int | None = None,
        timeout_s: float | None = None,
    ) -> Suite:
        """The suite with command-line selections applied to every matrix (empty = keep the suite's);
        a solver spec given as text is read (and checked) here."""
        specs = tuple(check_solver_spec(spec, "--solver") for spec in solver_specs)
        matrices = tuple(
            Matrix(tuple(scenarios) or m.scenarios, specs or m.solvers, mode or m.mode) for m in self.matrices
        )
        for m in matrices:
            _check_mode(m.mode, "--mode")
        if repetitions is not None:
            check_repetitions(repetitions, "--repetitions")
        if timeout_s is not None:
            check_timeout(timeout_s, "--timeout")
        return replace(
            self,
            matrices=matrices,
            repetitions=self.repetitions if repetitions is None else repetitions,
            timeout_s=self.timeout_s if timeout_s is None else timeout_s,
        )


def _check_mode(mode: Any, where: str) -> str:
    if mode not in MODES:
        raise SuiteError(f"{where}: unknown mode {mode!r} (known: {', '.join(MODES)})")
    return mode


def check_repetitions(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 10_000:
        raise SuiteError(f"{where}: must be an integer between 1 and 10000, got {value!r}")
    return value


def check_timeout(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        raise SuiteError(f"{where}: must be a positive number of seconds, got {value!r}")
    return float(value)


def _strings(value: Any, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) and v.strip() for v in value):
        raise SuiteError(f"{where}: must be a list of non-empty strings, got {value!r}")
    return tuple(value)


def scenario_entry(name: str, options: Mapping[str, Any], where: str) -> ScenarioEntry:
    """A scenario name with its options, checked: an unknown name or option, or a value of the
    wrong type, is a SuiteError naming it. A registered plugin that is broken passes (its runs
    become error rows); so do its options, checked as :func:`option_table` checks any table and
    finite (as are the options of a builder that takes ``**kwargs``, which no annotation checks)."""
    options = option_table(options, f"{where}.options")
    try:
        scenario = formulations.get(name)
    except ProblemPluginError:
        _check_finite(options, where)
        return ScenarioSpec(name, options)
    except ProblemError as exc:
        raise SuiteError(f"{where}: {exc}") from None
    try:
        checked = scenario.check_options(options)
    except ProblemError as exc:
        raise SuiteError(f"{where}: {exc}") from None
    _check_finite({k: v for k, v in checked.items() if k not in scenario.parameters}, where)
    return ScenarioSpec(name, checked)


def _check_finite(options: Mapping[str, Any], where: str) -> None:
    for key, value in options.items():
        try:
            check_finite(value, f"{where}.options.{key}")
        except ValueError as exc:
            raise SuiteError(str(exc)) from None


def option_table(options: Any, where: str, scalars: bool = False) -> dict[str, Any]:
    """Options as every source gives them (a spec's, a suite's TOML table, a stored plan's),
    checked alike: a table whose keys are identifiers (``integrator=euler,substeps`` would read
    back as two options) and whose values are strings, numbers, booleans, null (JSON's none;
    ``scalars``: nothing else) or arrays of them, no number NaN. Whether inf is allowed is the
    option's field's call (:func:`formulations.spec.convert`). A SuiteError names ``where`` and the key."""
    kinds = "strings, numbers or booleans" if scalars else "strings, numbers, booleans or arrays of them"
    if not isinstance(options, Mapping):
        raise SuiteError(f"{where}: must be a table of {kinds}, got {options!r:.80}")
    for key, value in options.items():
        try:
            check_option_key(key, where)
        except SpecError as exc:
            raise SuiteError(str(exc)) from None
        if value is not None and not (isinstance(value, str | int | float | bool) if scalars else plain_value(value)):
            raise SuiteError(f"{where}: must be a table of {kinds}; {key} is {value!r:.80}")
        try:
            check_finite(value, f"{where}.{key}", allow_inf=True)
        except ValueError as exc:
            raise SuiteError(str(exc)) from None
    return dict(options)


def parse_scenario(spec: str, where: str) -> ScenarioEntry:
    """``NAME`` or ``NAME[key=value,...]`` as a checked scenario entry."""
    try:
        name, options = formulations.registry.parse(spec)
    except ProblemError as exc:
        raise SuiteError(f"{where}: {exc}") from None
    return scenario_entry(name, options, where)


def scenario_entries(specs: Iterable[str], where: str) -> tuple[ScenarioEntry, ...]:
    """Scenario specs (``--scenario``) as checked entries."""
    return tuple(parse_scenario(spec, where) for spec in specs)


def scenarios_of_problems(problems: Iterable[str], where: str = "problems") -> tuple[ScenarioEntry, ...]:
    """Every registered scenario of each named problem family, in registry order; options given
    with a family (``fuller[n_intervals=50]``) apply to each of its scenarios. A ``module:function``
    is its own family of one."""
    registry = formulations.scenarios()
    out: list[ScenarioEntry] = []
    for spec in problems:
        try:
            family, options = formulations.registry.parse(spec)
        except ProblemError as exc:
            raise SuiteError(f"{where}: {exc}") from None
        found = [name for name, s in registry.items() if s.problem == family] or ([family] if ":" in family else [])
        if not found:
            known = ", ".join(sorted({s.problem for s in registry.values()}))
            raise SuiteError(f"{where}: unknown problem {family!r} (known: {known})")
        out += [scenario_entry(name, options, where) for name in found]
    return unique_entries(out)


def unique_entries(entries: Iterable[ScenarioSpec]) -> tuple[ScenarioSpec, ...]:
    """Entries in order, each (name, options) once."""
    seen: dict[str, ScenarioSpec] = {}
    for entry in entries:
        seen.setdefault(entry.label, entry)
    return tuple(seen.values())


def _scenario(entry: Any, where: str) -> ScenarioEntry:
    """A TOML ``scenarios`` entry: ``"NAME[k=v,...]"`` or ``{ name = ..., options = {...} }``."""
    if isinstance(entry, str) and entry.strip():
        return parse_scenario(entry, where)
    if isinstance(entry, dict):
        name, options = _table_entry(entry, where)
        return scenario_entry(name, options, where)
    raise SuiteError(f"{where}: must be 'NAME[k=v,...]' or {{ name = ..., options = {{...}} }}, got {entry!r}")


def _table_entry(entry: dict, where: str) -> tuple[str, Any]:
    """``{ name = ..., options = {...} }`` of a scenario or solver (its options checked by the caller)."""
    unknown = sorted(set(entry) - {"name", "options"})
    if unknown:
        raise SuiteError(f"{where}: unknown key {unknown[0]!r} (known: name, options)")
    name, options = entry.get("name"), entry.get("options", {})
    if not isinstance(name, str) or not name.strip():
        raise SuiteError(f"{where}.name: must be a non-empty string, got {name!r}")
    return name, options


def plain_value(value: Any, depth: int = 0) -> bool:
    """A string, number, boolean, or a list (tuple) of them, at most 8 deep."""
    if isinstance(value, list | tuple):
        return depth < 8 and all(plain_value(v, depth + 1) for v in value)
    return isinstance(value, str | int | float | bool)


def solver_spec(name: str, options: Mapping[str, Any]) -> str:
    """``NAME[k=v,...]`` from a name and options: :func:`formulations.spec.spec_label`."""
    return spec_label(name, options)


def _injects(value: str) -> bool:
    """A value that, written into ``NAME[key=value]``, would not come back as one value."""
    try:
        return len(split_top_level(value)) > 1  # a comma outside brackets starts another option
    except SpecError:  # unbalanced brackets would end the spec early
        return True


def table_solver_spec(name: str, options: Any, where: str) -> SolverSpec:
    """The checked spec of a solver given as a name and a table of options (a suite's TOML, a
    stored plan), read as the ``NAME[k=v,...]`` it spells: the table checked (:func:`option_table`),
    no value that would read back as more than one option there, each value as its text, and the
    solver's own checks (:func:`check_solver_spec`)."""
    options = option_table(options, f"{where}.options", scalars=True)
    for key, value in options.items():
        if isinstance(value, str) and _injects(value):
            raise SuiteError(
                f"{where}.options.{key}: {value!r} would split into more options in the spec "
                f"{name}[{key}=...]; a value holds no ',' '[' ']' outside parentheses"
            )
    return check_solver_spec(read_solver_spec(name, {k: option_text(v) for k, v in options.items()}), where)


def _solver_entry(entry: Any, where: str) -> SolverSpec:
    if isinstance(entry, str):
        return check_solver_spec(entry, where)
    if isinstance(entry, dict):
        return table_solver_spec(*_table_entry(entry, where), where)
    raise SuiteError(f"{where}: must be 'NAME[k=v,...]' or {{ name = ..., options = {{...}} }}, got {entry!r}")


def check_solver_spec(spec: str | SolverSpec, where: str) -> SolverSpec:
    """A solver spec (read here if given as text) that names a registered solver (or module:Class)
    with options it knows; a SuiteError naming ``where`` otherwise. A registered plugin that is
    broken passes: it becomes its own error row, not a malformed suite."""
    if not isinstance(spec, SolverSpec):
        try:
            spec = read_solver_spec(*solvers.parse_spec(spec))
        except solvers.SolverError as exc:
            raise SuiteError(f"{where}: {exc}") from None
    if spec.error is not None and not spec.broken:
        raise SuiteError(f"{where}: {spec.error}")
    return spec


_READ: contextvars.ContextVar[dict | None] = contextvars.ContextVar("solver_specs_read", default=None)


@contextlib.contextmanager
def reading_once() -> Iterator[None]:
    """Within it (one command's reading of its suite and arguments), a solver written the same way
    twice, e.g. in the suite and in ``--solver``, is read (and constructed) once."""
    token = _READ.set({})
    try:
        yield
    finally:
        _READ.reset(token)


def read_solver_spec(name: str, options: Mapping[str, Any]) -> SolverSpec:
    """:meth:`solvers.SolverSpec.of`, once per spelling inside :func:`reading_once`."""
    read = _READ.get()
    if read is None:
        return SolverSpec.of(name, options)
    key = (name, tuple(sorted((str(k), repr(v)) for k, v in options.items())))  # 1, 1.0, "1" stay apart
    if key not in read:
        read[key] = SolverSpec.of(name, options)
    return read[key]


def _matrix(block: Any, where: str) -> Matrix:
    if not isinstance(block, dict):
        raise SuiteError(f"{where}: must be a table ([[matrix]]), got {block!r}")
    unknown = sorted(set(block) - _MATRIX_KEYS)
    if unknown:
        raise SuiteError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(_MATRIX_KEYS))})")
    listed = block.get("scenarios", [])
    if not isinstance(listed, list):
        raise SuiteError(f"{where}.scenarios: must be a list, got {listed!r}")
    names = tuple(_scenario(e, f"{where}.scenarios[{i}]") for i, e in enumerate(listed))
    names += scenarios_of_problems(_strings(block.get("problems", []), f"{where}.problems"), f"{where}.problems")
    if not names:
        raise SuiteError(f"{where}: needs scenarios or problems")
    entries = block.get("solvers")
    if not isinstance(entries, list) or not entries:
        raise SuiteError(f"{where}.solvers: must be a non-empty list, got {entries!r}")
    specs = tuple(_solver_entry(e, f"{where}.solvers[{i}]") for i, e in enumerate(entries))
    return Matrix(unique_entries(names), specs, _check_mode(block.get("mode", "closed_loop"), f"{where}.mode"))


def parse_suite(text: str, name: str, source: str = "<string>") -> Suite:
    """A suite from TOML text; every error is a SuiteError starting with ``source``."""
    try:
        data = loads_toml(text, source)
    except InputError as exc:
        raise SuiteError(str(exc)) from None
    unknown = sorted(set(data) - _SUITE_KEYS)
    if unknown:
        raise SuiteError(f"{source}: unknown key {unknown[0]!r} (known: {', '.join(sorted(_SUITE_KEYS))})")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SuiteError(f"{source}: description: must be a string, got {description!r}")
    blocks = data.get("matrix")
    if not isinstance(blocks, list) or not blocks:
        raise SuiteError(f"{source}: needs at least one [[matrix]] block")
    matrices = tuple(_matrix(b, f"{source}: matrix[{i}]") for i, b in enumerate(blocks))
    repetitions = check_repetitions(data.get("repetitions", 1), f"{source}: repetitions")
    timeout = data.get("timeout_s")
    timeout = None if timeout is None else check_timeout(timeout, f"{source}: timeout_s")
    return Suite(name, matrices, description, repetitions, timeout, source)


def load_suite(path: str | Path) -> Suite:
    """A suite from a TOML file (``--config``); unreadable files are SuiteErrors too."""
    path = Path(path)
    if path.exists() and not path.is_file():
        raise SuiteError(f"{path}: not a suite file (a {'folder' if path.is_dir() else 'device or pipe'})")
    try:
        text = read_text(path, "suite file")
    except InputError as exc:
        raise SuiteError(str(exc)) from None
    return parse_suite(text, path.stem, str(path))


def builtin_suites() -> list[str]:
    """Names of the suites shipped in ``benchmark/suites/``."""
    folder = resources.files("benchmark").joinpath("suites")
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def builtin_suite(name: str) -> Suite:
    """A built-in suite by name; unknown names are SuiteErrors listing the known ones."""
    if name not in builtin_suites():
        raise SuiteError(f"--suite: unknown suite {name!r} (known: {', '.join(builtin_suites())})")
    text = resources.files("benchmark").joinpath("suites", f"{name}.toml").read_text(encoding="utf-8")
    return parse_suite(text, name, f"suite {name}")
