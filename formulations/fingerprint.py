"""Problem fingerprints: which problem a run solved, as a short text that is the same in every process.

:func:`problem_fingerprint` is ``"<structure>-<numbers>"``, two hashes of 12 hexadecimal digits:

- *structure*: the sequence of CasADi operations of every expression of the problem (mode
  dynamics, drift, stage, terminal and mode costs, path and terminal constraints, outputs), each
  use of a number a placeholder, read the way :mod:`formulations.shapes` reads them (so two
  numbers that happen to be equal do not change it); the sparsity of each expression; the
  dimensions and names (problem, states, controls, parameters, mode groups and their modes,
  constraints with their kind and mode, outputs, agents); the grid N, the integrators and their
  substeps; which optional parts there are (final time, free end time, switch limit, mode rules)
  and the kinds (types, keys, text) of the environment and the rule supervisor.
- *numbers*: every number, in order: the expressions' numbers by use, x0, the bounds, the initial
  controls, the default parameters, the horizon (with N: dt), the final time, the free end-time
  bounds, slack weights, switch limits, mode rules, and the numbers and truth values held by the
  environment and the rule supervisor (obstacles, sensing radius, noise seed, hysteresis, ...).

Two builds of one scenario with the same options have one fingerprint; another seed of a seeded
scenario changes its numbers part; another N its structure part. What it does not see: the
scenario's name, description and ``metadata`` (references and labels for the report), and the
Python code of an environment or rule beyond what their attributes hold. A kind is a class's or
function's module and name, or the stable name it declares (:func:`fingerprinted_as`), so that a
class whose code moves keeps the fingerprints of the problems that hold it.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import weakref
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import casadi as ca
import numpy as np

from .problem import Problem
from .shapes import NumberUse, expressions, instructions

__all__ = ["HEX_DIGITS", "fingerprinted_as", "problem_fingerprint", "split_fingerprint"]

HEX_DIGITS = 12
"""Hexadecimal digits of each part of a fingerprint."""
MAX_DEPTH = 8
"""How deep the attributes of an environment or rule are read."""
_CACHE: weakref.WeakKeyDictionary[Problem, str] = weakref.WeakKeyDictionary()
"""Fingerprints by problem object (a Problem is not changed once built: ``with_changes`` makes a new one)."""


def problem_fingerprint(problem: Problem) -> str:
    """``"<structure>-<numbers>"`` of a problem (see the module docstring); computed once per problem object."""
    cached = _CACHE.get(problem)
    if cached is None:
        structure: list[Any] = []
        numbers = _Numbers()
        _expressions(problem, structure, numbers)
        _definition(problem, structure, numbers)
        for name in ("environment", "rule"):
            structure.append(name)
            _walk(getattr(problem, name), structure, numbers, set(), 0)
        cached = _CACHE[problem] = f"{_hex(repr(structure).encode())}-{numbers.hexdigest()}"
    return cached


def split_fingerprint(fingerprint: str) -> tuple[str, str]:
    """The (structure, numbers) parts of a fingerprint; ("", "") for an empty or malformed one."""
    structure, dash, numbers = str(fingerprint).partition("-")
    return (structure, numbers) if dash and structure and numbers else ("", "")


def _hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:HEX_DIGITS]


class _Numbers:
    """Labelled blocks of float64 numbers, hashed with their labels and lengths (so that a number
    moved from one field to another changes the hash); -0.0 counts as 0.0 and every NaN as one."""

    def __init__(self) -> None:
        self._hash = hashlib.sha256()

    def add(self, label: str, values: Any) -> None:
        array = np.asarray(values, dtype=np.float64).reshape(-1) + 0.0  # -0.0 + 0.0 is 0.0
        array[np.isnan(array)] = np.nan
        self._hash.update(f"{label}:{array.size};".encode())
        self._hash.update(array.astype("<f8").tobytes())

    def hexdigest(self) -> str:
        return self._hash.hexdigest()[:HEX_DIGITS]


def _trace(function: ca.Function) -> tuple[list[tuple], list[float]]:
    """An SX function's operations with every value named by the instruction that made it (not by
    CasADi's register, which depends on how many distinct numbers there are), numbers as -1; and
    the numbers in order of use."""
    made: dict[int, int] = {}  # register -> index of the instruction result it holds
    ops: list[tuple] = []
    values: list[float] = []
    results = 0
    for op, args, res in instructions(function):
        if op == ca.OP_INPUT:
            ops.append((op, *args))
        else:
            refs = []
            for arg in args:
                if isinstance(arg, NumberUse):
                    values.append(arg.value)
                    refs.append(-1)
                else:
                    refs.append(made.get(arg, -2))
            if op == ca.OP_OUTPUT:
                ops.append((op, *refs, *res))
                continue
            ops.append((op, *refs) if len(res) == 1 else (op, *refs, "results", len(res)))
        for register in res:
            made[register] = results
            results += 1
    sparsities = [function.sparsity_out(i) for i in range(function.n_out())]
    ops += [("sparsity", s.size1(), s.size2(), *s.colind(), "rows", *s.row()) for s in sparsities]
    return ops, values


def _expressions(problem: Problem, structure: list, numbers: _Numbers) -> None:
    exprs = [*expressions(problem), *problem.outputs.values()]
    function = ca.Function("fingerprint", [problem.x, problem.w, problem.u, problem.p, problem.t], exprs)
    ops, values = _trace(function)
    structure.append(("expressions", len(exprs), ops))
    numbers.add("expressions", values)


def _constraints(kind: str, constraints, structure: list, numbers: _Numbers) -> None:
    for c in constraints:
        structure.append((kind, c.name, bool(c.soft), c.mode, int(ca.SX(c.expr).numel())))
        numbers.add(f"{kind}:{c.name}.slack_weight", c.slack_weight)


def _optional(label: str, value: Any, structure: list, numbers: _Numbers) -> None:
    structure.append((label, value is not None))
    if value is not None:
        numbers.add(label, value)


def _definition(problem: Problem, structure: list, numbers: _Numbers) -> None:
    """Everything of the problem but its expressions, environment and rule."""
    structure += [
        ("problem", problem.name),
        ("sizes", problem.nx, problem.nw, problem.nu, problem.np_),
        ("states", *problem.state_names),
        ("controls", *problem.control_names),
        ("parameters", *problem.parameter_names),
        *[("mode_group", g.name, *g.modes) for g in problem.mode_groups],
        ("outputs", *problem.outputs),
        *[
            ("agent", a.name, tuple(a.states), a.mode_group, tuple(a.parameters), tuple(a.controls))
            for a in problem.agents
        ],
        (
            "grid",
            problem.n_intervals,
            problem.settings.discretisation.integrator,
            problem.settings.discretisation.substeps,
        ),
        ("plant", problem.settings.plant.integrator, problem.settings.plant.substeps),
    ]
    _constraints("path", problem.path_constraints, structure, numbers)
    _constraints("terminal", problem.terminal_constraints, structure, numbers)
    for name in ("x0", "x_lb", "x_ub", "u_lb", "u_ub", "u_init", "p_default", "horizon_s"):
        numbers.add(name, getattr(problem, name))
    _optional("t_final_s", problem.settings.t_final_s, structure, numbers)
    _optional("free_end_time", problem.free_end_time, structure, numbers)
    _optional("max_switches", problem.max_switches, structure, numbers)
    structure.append("mode_rules")
    _walk(problem.mode_rules, structure, numbers, set(), 0)


_STABLE_NAME = "fingerprint_name"

_Named = TypeVar("_Named", bound=Callable[..., Any])


def fingerprinted_as(name: str) -> Callable[[_Named], _Named]:
    """Decorator: the class or function is fingerprinted under ``name`` instead of its module and
    qualified name, so that moving its code to another module leaves the fingerprints of the
    problems that hold it (an environment, a rule) as they were. Subclasses do not inherit it."""

    def mark(obj: _Named) -> _Named:
        setattr(obj, _STABLE_NAME, name)
        return obj

    return mark


def _name(obj: Any) -> str:
    """The name a class or function is fingerprinted under (see :func:`fingerprinted_as`)."""
    stable = vars(obj).get(_STABLE_NAME)
    return stable if isinstance(stable, str) else f"{obj.__module__}.{obj.__qualname__}"


def _kind(value: Any) -> str:
    return _name(type(value))


def _walk(value: Any, structure: list, numbers: _Numbers, seen: set[int], depth: int) -> None:
    """A Python value into the two parts: numbers and truth values (each with its path in
    ``structure``'s order) into ``numbers``, types, keys, text and shapes into ``structure``.
    Objects are read through their dataclass fields or attributes, functions through their name,
    defaults and closure, SX expressions and functions through their operations."""
    if value is None or isinstance(value, str):
        structure.append(value)
    elif isinstance(value, int) and abs(value) > 2**53:  # beyond float64's integers: exactly, as text
        structure.append(str(value))
    elif isinstance(value, (bool, int, float, np.bool_, np.integer, np.floating)):
        structure.append("#")
        numbers.add("value", float(value))
    elif isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
        structure.append(("array", value.shape))
        numbers.add("array", value)
    elif isinstance(value, ca.DM):
        structure.append(("DM", value.shape))
        numbers.add("DM", np.asarray(value))
    elif isinstance(value, (ca.SX, ca.Function)):
        _walk_casadi(value, structure, numbers)
    elif id(value) in seen or depth >= MAX_DEPTH:
        structure.append(("...", _kind(value)))
    else:
        seen.add(id(value))
        structure.append(_kind(value))
        for part in _parts(value):
            _walk(part, structure, numbers, seen, depth + 1)


def _walk_casadi(value: ca.SX | ca.Function, structure: list, numbers: _Numbers) -> None:
    if isinstance(value, ca.SX):
        value = ca.Function("expression", [ca.vertcat(ca.SX(0, 1), *ca.symvar(value))], [value])
    elif not value.is_a("SXFunction"):
        structure.append(("function", value.name(), value.class_name()))
        return
    ops, values = _trace(value)
    structure.append(("function", value.name(), value.n_in(), value.n_out(), ops))
    numbers.add("function", values)


def _parts(value: Any) -> list[Any]:
    """What a container, dataclass, function or object holds, in a fixed order (keys and names
    included, as text)."""
    if isinstance(value, Mapping):
        return [x for key in sorted(value, key=str) for x in (str(key), value[key])]
    if isinstance(value, (set, frozenset)):
        return sorted(value, key=repr)
    if isinstance(value, (list, tuple, np.ndarray)):
        return [f"{len(value)} items", *value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return [x for f in dataclasses.fields(value) for x in (f.name, getattr(value, f.name))]
    if isinstance(value, functools.partial):
        return [value.func, value.args, value.keywords]
    if inspect.ismethod(value):
        return [value.__func__, value.__self__]
    if inspect.isfunction(value):
        cells = [_cell(c) for c in value.__closure__ or ()]
        return [_name(value), value.__defaults__, value.__kwdefaults__, cells]
    attributes = getattr(value, "__dict__", None)
    return [] if not isinstance(attributes, dict) else _parts(attributes)


def _cell(cell: Any) -> Any:
    try:
        return cell.cell_contents
    except ValueError:  # a closure variable not assigned yet
        return None
