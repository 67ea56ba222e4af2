"""Agents of one shape: sub-problems that differ only in numbers share one NLP code.

The per-agent sub-problems of a fleet (:mod:`formulations.decompose`) are often the same
expressions with other numbers in them: robot i's lane, its reference offset. Code generated
from an expression contains its numbers, so every agent used to get its own C library, and a
fleet of 30 robots was too much C to compile. :func:`share_shapes` finds the agents whose
expressions are the same sequence of operations (the instruction list of one CasADi function of
all their expressions) and turns the numbers in which they differ into parameters of the
sub-problem, appended to its ``p`` and set per agent (``SubProblem.constants``). The agents of a
shape then have identical NLP functions, one compiled library serves them all, and the numbers
are the same: the replayed expressions compute the same operations on the same values.

Everything else that enters an NLP (grid, integrator, slack weights, bounds, mode groups) is part
of the shape's key, so two agents of one shape differ only in what the NLP takes as inputs.

When the NLP functions are compiled to C, every number goes (:func:`lift_numbers` for one
problem, ``share_shapes(..., lift_all=True)`` per agent), not only those in which the agents of
this problem differ: then two problems that differ only in numbers (two seeds of one family,
two values of an option, two fleets) generate the same code too and share one cached library
across runs. Exponents of non-integer powers and zeros stay numbers (:func:`_liftable`): they
are structure, as CasADi differentiates and simplifies them. The lifted expressions compute the
same values to the bit; their derivatives, which CasADi no longer folds into constants, agree
to rounding (1e-12 on the optima of the library's problems; most are the same bits).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np

from .decompose import SubProblem
from .parts import PathConstraint
from .problem import Problem


class _NotReplayable(Exception):
    """An instruction this module does not replay (a call of another function, say): no sharing."""


def expressions(problem: Problem) -> list[ca.SX]:
    """Every expression of a problem that its NLP code is built from, in a fixed order: mode
    dynamics, drift, stage and terminal cost, mode costs, path and terminal constraints."""
    return [
        *[ca.SX(f) for f in problem.mode_dynamics],
        ca.SX(problem.drift),
        ca.SX(problem.stage_cost),
        ca.SX(problem.terminal_cost),
        *[ca.SX(c) for c in problem.mode_costs],
        *[c.expr for c in problem.path_constraints],
        *[c.expr for c in problem.terminal_constraints],
    ]


def _function(problem: Problem) -> ca.Function:
    return ca.Function("shape", [problem.x, problem.w, problem.u, problem.p, problem.t], expressions(problem))


def _numbers_key(problem: Problem) -> str:
    """What else enters the NLP or its solves: grid, integrators, constraint kinds and slack weights,
    bounds, initial controls (the cold start), mode groups."""

    def constraints(cs: Sequence[PathConstraint]) -> list:
        return [(c.name, c.soft, np.asarray(c.slack_weight, float).tolist(), c.mode) for c in cs]

    numbers = [
        np.asarray(getattr(problem, name), float).tolist() for name in ("x_lb", "x_ub", "u_lb", "u_ub", "u_init")
    ]
    return repr(
        (
            problem.n_intervals,
            problem.horizon_s,
            problem.settings.discretisation.integrator,
            problem.settings.discretisation.substeps,
            problem.free_end_time,
            problem.max_switches,
            problem.mode_rules is not None,
            [len(g.modes) for g in problem.mode_groups],
            constraints(problem.path_constraints),
            constraints(problem.terminal_constraints),
            numbers,
        )
    )


@dataclass(frozen=True)
class NumberUse:
    """An operand that reads a number: the ``index``-th use of a number in instruction order, of ``value``."""

    index: int
    value: float


Operand = int | NumberUse
"""What an instruction reads: a register of the function's work vector, or a number."""


def instructions(function: ca.Function) -> Iterator[tuple[int, tuple[Operand, ...], tuple[int, ...]]]:
    """The instructions of an SX function in order, without its ``OP_CONST`` ones: (operation,
    operands, results), each operand the register it reads or, where a register holds a number, a
    :class:`NumberUse` (the k-th use, in instruction order). ``OP_INPUT``'s operands are (input,
    nonzero) and ``OP_OUTPUT``'s results (output, nonzero), as CasADi gives them.

    Uses, not numbers: CasADi keeps one node per value, so a robot whose lane y = 2 equals its
    speed of 2 m/s has one number where the others have two; counted by use, they look the same.
    """
    numbers: dict[int, float] = {}  # registers that hold a number
    uses = 0
    for k in range(function.n_instructions()):
        op, args, res = function.instruction_id(k), function.instruction_input(k), function.instruction_output(k)
        if op == ca.OP_CONST:
            numbers[res[0]] = function.instruction_constant(k)
            continue
        if op == ca.OP_INPUT:
            yield op, tuple(args), tuple(res)
        else:
            operands: list[Operand] = []
            for register in args:
                if register in numbers:
                    operands.append(NumberUse(uses, numbers[register]))
                    uses += 1
                else:
                    operands.append(register)
            yield op, tuple(operands), tuple(res)
        if op != ca.OP_OUTPUT:
            for register in res:
                numbers.pop(register, None)


def _liftable(op: int, position: int, value: float) -> bool:
    """Whether a use of a number (operand ``position`` of operation ``op``) may become a parameter.

    Not an exponent of OP_CONSTPOW (``x**3.5``: CasADi differentiates it as a power with a
    constant exponent, and simplifies small integer powers), nor a zero (CasADi drops what a
    zero multiplies when it differentiates: a structural zero of the derivatives' sparsity).
    Every other number enters the derivatives with the same value whether it is a constant or a
    parameter. These stay in place and are part of the structure.
    """
    return value != 0.0 and not (op == ca.OP_CONSTPOW and position == 1)


def _replay(function: ca.Function, operand: Callable[[int, float], ca.SX]) -> list[ca.SX]:
    """The function's outputs rebuilt instruction by instruction (:func:`instructions`) on its own
    input symbols, each liftable use of a number (:func:`_liftable`; the k-th liftable use, in
    instruction order, with value v) replaced by ``operand(k, v)``; the other numbers stay in place."""
    inputs = [[function.sx_in(i)[j] for j in range(function.nnz_in(i))] for i in range(function.n_in())]
    outputs: list[list[Any]] = [[None] * function.nnz_out(i) for i in range(function.n_out())]
    work: dict[int, ca.SX] = {}
    lifted = 0

    def read(arg: Operand, op: int, position: int) -> ca.SX:
        nonlocal lifted
        if not isinstance(arg, NumberUse):
            return work[arg]
        if not _liftable(op, position, arg.value):
            return ca.SX(arg.value)
        lifted += 1
        return operand(lifted - 1, arg.value)

    for op, args, res in instructions(function):
        if op == ca.OP_OUTPUT:
            outputs[res[0]][res[1]] = read(args[0], op, 0)
            continue
        if op == ca.OP_INPUT:
            which, nonzero = args
            assert isinstance(which, int) and isinstance(nonzero, int)  # an input's operands are positions
            value = inputs[which][nonzero]
        elif len(args) == 1 and len(res) == 1:
            value = ca.SX.unary(op, read(args[0], op, 0))
        elif len(args) == 2 and len(res) == 1:
            value = ca.SX.binary(op, read(args[0], op, 0), read(args[1], op, 1))
        else:
            raise _NotReplayable(f"operation {op} with {len(args)} operands and {len(res)} results")
        work[res[0]] = value
    return [ca.SX(function.sparsity_out(i), ca.vertcat(*nz) if nz else ca.SX(0, 1)) for i, nz in enumerate(outputs)]


def _structure(function: ca.Function) -> tuple[tuple, np.ndarray]:
    """The function's operations with every liftable use of a number a symbol of its own and the
    other numbers' values (hashable), and the liftable numbers in order of use."""
    values: list[float] = []
    symbols: list[ca.SX] = []

    def operand(k: int, value: float) -> ca.SX:
        values.append(value)
        symbols.append(ca.SX.sym(f"c{k}"))
        return symbols[-1]

    outputs = _replay(function, operand)
    inputs = [function.sx_in(i) for i in range(function.n_in())]
    neutral = ca.Function("structure", [*inputs, ca.vertcat(ca.SX(0, 1), *symbols)], outputs)
    ops = tuple(
        (
            neutral.instruction_id(k),
            tuple(neutral.instruction_input(k)),
            tuple(neutral.instruction_output(k)),
            neutral.instruction_constant(k) if neutral.instruction_id(k) == ca.OP_CONST else None,
        )
        for k in range(neutral.n_instructions())
    )
    sparsities = tuple(neutral.sparsity_out(i).serialize() for i in range(neutral.n_out()))
    return (ops, sparsities), np.asarray(values, float)


def _lifted(
    problem: Problem, function: ca.Function, lift: Callable[[int], bool], prefix: str
) -> tuple[Problem, np.ndarray]:
    """``problem`` (``function`` is its :func:`_function`) with the liftable uses of numbers that
    ``lift(k)`` selects as new parameters after its own (named ``<prefix>_constant<m>``, their
    values the new entries of ``p_default``), and those values."""
    symbols: list[ca.SX] = []
    values: list[float] = []

    def operand(k: int, value: float) -> ca.SX:
        if not lift(k):
            return ca.SX(value)
        symbols.append(ca.SX.sym(f"{prefix}_constant{len(symbols)}"))
        values.append(value)
        return symbols[-1]

    exprs = _replay(function, operand)
    pr = problem
    n_modes, n_path = pr.nw, len(pr.path_constraints)
    mode_dynamics, (drift, stage, terminal) = exprs[:n_modes], exprs[n_modes : n_modes + 3]
    rest = exprs[n_modes + 3 :]
    mode_costs, path, term = rest[:n_modes], rest[n_modes : n_modes + n_path], rest[n_modes + n_path :]
    lifted = replace(
        pr,
        p=ca.vertcat(pr.p, *symbols),
        parameter_names=[*pr.parameter_names, *(f"{prefix}_constant{m}" for m in range(len(symbols)))],
        p_default=np.concatenate([np.asarray(pr.p_default, float), values]),
        mode_dynamics=mode_dynamics,
        drift=drift,
        stage_cost=stage,
        terminal_cost=terminal,
        mode_costs=mode_costs,
        path_constraints=[replace(c, expr=e) for c, e in zip(pr.path_constraints, path)],
        terminal_constraints=[replace(c, expr=e) for c, e in zip(pr.terminal_constraints, term)],
    )
    return lifted, np.asarray(values, float)


def _with_constants(sub: SubProblem, function: ca.Function, columns: np.ndarray) -> SubProblem:
    """``sub`` with the numbers at ``columns`` (positions among its function's liftable uses of
    numbers) as new parameters after its own, set per agent (``constants``)."""
    chosen = {int(c) for c in columns}
    problem, values = _lifted(sub.problem, function, chosen.__contains__, sub.agent.name)
    return replace(sub, problem=problem, constants=values)


def lift_numbers(problem: Problem) -> tuple[Problem, np.ndarray]:
    """``problem`` with every liftable use of a number in its expressions (:func:`_liftable`) a
    parameter after its own, and their values (append them to ``p`` at every solve: the lifted
    problem then computes what ``problem`` computes, to the bit).

    Two problems with the same sequence of operations that differ only in numbers (two seeds of
    one family, two values of an option) then have the same expressions of other inputs: the
    NLP code generated from them is the same, and one compiled library serves both. A problem
    whose expressions call other functions is returned as it is (nothing lifted).
    """
    try:
        lifted, values = _lifted(problem, _function(problem), lambda k: True, "lifted")
    except _NotReplayable:
        return problem, np.zeros(0)
    return (lifted, values) if values.size else (problem, values)


def share_shapes(subs: Sequence[SubProblem], lift_all: bool = False) -> list[SubProblem]:
    """The sub-problems with ``shape`` set (agents of one shape have identical NLP functions) and,
    within a shape, the numbers in which the agents differ lifted into parameters (``constants``);
    with ``lift_all``, every liftable number of every agent (as :func:`lift_numbers` does), so
    that another problem whose agents differ only in numbers generates the same NLP code too.

    Agents whose expressions are not the same sequence of operations keep their numbers and get
    a shape of their own (e.g. a robot whose lane is at y = 0, where ``0 - y`` was simplified away).
    """
    functions = [_function(s.problem) for s in subs]
    try:
        traces = [_structure(f) for f in functions]
    except _NotReplayable:
        return [replace(sub, shape=a) for a, sub in enumerate(subs)]
    shape_of: dict[tuple, int] = {}
    shapes = [shape_of.setdefault((trace[0], _numbers_key(s.problem)), len(shape_of)) for trace, s in zip(traces, subs)]
    out = []
    for sub, function, (_, constants), shape in zip(subs, functions, traces, shapes):
        members = [b for b, other in enumerate(shapes) if other == shape]
        table = np.array([traces[b][1] for b in members]).reshape(len(members), -1)
        columns = np.arange(constants.size) if lift_all else np.flatnonzero((table != table[0]).any(axis=0))
        shaped = replace(sub, shape=shape)
        if columns.size:
            shaped = _with_constants(shaped, function, columns)
        out.append(shaped)
    return out
