"""Per-agent sub-problems of one Problem (Chen et al. 2020, Remark 2), derived, never rewritten.

When no global task couples the agents (``Problem.separability()`` is empty), the relaxed OCP of
all agents is the sum of independent OCPs, one per agent: same optimum, solved in parallel or one
after the other at a cost linear in the number of agents. Each sub-problem is built from the
problem's own expressions: its symbols are the agent's entries of the problem's ``x``, ``w``,
``u`` and ``p`` (no copy of the dynamics, costs or constraints), the dynamics and path
constraints are the agent's rows, and the scalar stage and terminal costs are split into their
additive terms by walking the expression graph.

Parameters that belong to no agent (shared, e.g. a global clock offset) go to every sub-problem.
Cost terms that depend on no agent's variables (constants, functions of ``t`` only) go to the
first agent, so that the sub-problems' objectives sum to the problem's objective exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .problem import Agent, PathConstraint, Problem, ProblemError


class DecompositionError(ProblemError):
    """The problem does not split into one problem per agent; the message says why."""


@dataclass(frozen=True)
class SubProblem:
    """One agent's OCP and where its variables sit in the full problem (index arrays)."""

    agent: Agent
    problem: Problem
    states: np.ndarray  # full-x index of each sub-problem state
    modes: np.ndarray  # full-w index of each sub-problem mode
    controls: np.ndarray  # full-u index of each sub-problem control
    parameters: np.ndarray  # full-p index of each sub-problem parameter (own, then shared)
    soft_rows: np.ndarray  # full soft-constraint row of each sub-problem soft row
    hard_rows: np.ndarray  # full hard-constraint row of each sub-problem hard row
    constants: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Values of the sub-problem's last parameters, the numbers lifted out of its expressions
    (:func:`formulations.shapes.share_shapes`); empty when none were."""
    shape: int = -1
    """Agents with the same shape (>= 0) have identical NLP functions (-1: not determined)."""

    def local_parameters(self, p: np.ndarray) -> np.ndarray:
        """The sub-problem's parameter vector from the full problem's ``p``: the agent's entries,
        then its lifted constants."""
        own = np.asarray(p, float)[self.parameters]
        return np.concatenate([own, self.constants]) if self.constants.size else own


MAX_TERMS = 10_000
"""Guard against pathological expression graphs when walking a sum."""


def additive_terms(expr: ca.SX | float) -> list[ca.SX]:
    """The summands of a scalar SX expression: sums, differences, negation and scaling by a
    constant are walked through (``dt * (a + b)`` gives ``dt*a, dt*b``); anything else is one term."""
    expr = ca.SX(expr)
    if expr.numel() != 1:
        raise DecompositionError(f"additive_terms: expected a scalar expression, got shape {expr.shape}")
    out: list[ca.SX] = []
    stack: list[tuple[ca.SX, float]] = [(expr, 1.0)]
    while stack:
        if len(out) + len(stack) > MAX_TERMS:
            raise DecompositionError("additive_terms: expression has too many summands to split")
        e, scale = stack.pop()
        if e.is_constant() and float(e) == 0.0:
            continue
        if e.is_op(ca.OP_ADD):
            stack += [(e.dep(1), scale), (e.dep(0), scale)]
        elif e.is_op(ca.OP_SUB):
            stack += [(e.dep(1), -scale), (e.dep(0), scale)]
        elif e.is_op(ca.OP_NEG):
            stack.append((e.dep(0), -scale))
        elif e.is_op(ca.OP_TWICE):
            stack.append((e.dep(0), 2.0 * scale))
        elif e.is_op(ca.OP_MUL) and e.dep(0).is_constant():
            stack.append((e.dep(1), scale * float(e.dep(0))))
        elif e.is_op(ca.OP_MUL) and e.dep(1).is_constant():
            stack.append((e.dep(0), scale * float(e.dep(1))))
        elif e.is_op(ca.OP_DIV) and e.dep(1).is_constant() and float(e.dep(1)) != 0.0:
            stack.append((e.dep(0), scale / float(e.dep(1))))
        else:
            out.append(e if scale == 1.0 else scale * e)
    return out


class _Owners:
    """Which agent owns which symbol (states, modes, controls, parameters), for the owners of an expression."""

    def __init__(self, problem: Problem):
        self.count = len(problem.agents)
        self._owner = problem.symbol_owners()

    def of(self, expr: ca.SX) -> set[int]:
        """Agents whose variables a (scalar or column) expression depends on."""
        return {a for s in ca.symvar(ca.SX(expr)) for a in self._owner.get(s.element_hash(), ())}


def _split_rows(label: str, expr: ca.SX, own: _Owners) -> list[list[int]]:
    """Row indices of ``expr`` per agent; rows that depend on no agent go to the first agent."""
    rows: list[list[int]] = [[] for _ in range(own.count)]
    for r in range(expr.numel()):
        owners = own.of(expr[r])
        if len(owners) > 1:
            raise DecompositionError(f"{label} row {r} couples agents {sorted(owners)}")
        rows[min(owners) if owners else 0].append(r)
    return rows


def _split_cost(label: str, expr: ca.SX | float, own: _Owners) -> list[ca.SX]:
    """A scalar cost as one sum per agent (terms of no agent go to the first)."""
    parts: list[ca.SX] = [ca.SX(0.0) for _ in range(own.count)]
    for term in additive_terms(expr):
        owners = own.of(term)
        if len(owners) > 1:
            raise DecompositionError(f"{label}: the term {str(term)[:80]} couples agents {sorted(owners)}")
        a = min(owners) if owners else 0
        parts[a] = parts[a] + term
    return parts


def _split_constraints(
    label: str, constraints: Sequence[PathConstraint], own: _Owners, problem: Problem
) -> tuple[list[list[PathConstraint]], list[list[tuple[bool, int]]]]:
    """Each constraint's rows per agent, and for every agent's rows (soft?, full row index) in order.
    A mode-dependent row belongs to the agents of its variables and of its mode (w_j g)."""
    per_agent: list[list[PathConstraint]] = [[] for _ in range(own.count)]
    origin: list[list[tuple[bool, int]]] = [[] for _ in range(own.count)]
    offsets = {True: 0, False: 0}
    for c, con in enumerate(constraints):
        owned = con.expr if con.mode is None else con.expr * problem.w[problem.global_mode_index(con.mode)]
        rows = _split_rows(f"{label}[{c}] ({con.name})", owned, own)
        weights = np.broadcast_to(np.asarray(con.slack_weight, float), (con.expr.numel(),))
        for a, mine in enumerate(rows):
            if mine:
                per_agent[a].append(
                    PathConstraint(
                        con.name,
                        ca.vertcat(*[con.expr[r] for r in mine]),
                        con.soft,
                        tuple(float(weights[r]) for r in mine),
                        con.mode,
                    )
                )
                origin[a] += [(con.soft, offsets[con.soft] + r) for r in mine]
        offsets[con.soft] += con.expr.numel()
    return per_agent, origin


@dataclass(frozen=True)
class _AgentIndex:
    """Where one agent's sub-problem variables sit in the full problem (index arrays into x, w, u, p)."""

    states: np.ndarray
    modes: np.ndarray
    controls: np.ndarray
    parameters: np.ndarray  # own, then shared

    @classmethod
    def of(cls, problem: Problem, agent: Agent, shared: Sequence[int]) -> _AgentIndex:
        """The agent's states, modes (its group's slice), controls and parameters (own, then shared)."""
        group = problem.group_slices[agent.mode_group]
        return cls(
            states=np.asarray(agent.states, dtype=int),
            modes=np.arange(group.start, group.stop),
            controls=np.asarray(agent.controls, dtype=int),
            parameters=np.asarray([*agent.parameters, *shared], dtype=int),
        )


@dataclass(frozen=True)
class _Split:
    """The problem's costs and constraints split by owner: entry a is agent a's share."""

    stage_cost: list[ca.SX]
    terminal_cost: list[ca.SX]
    path_constraints: list[list[PathConstraint]]
    path_origin: list[list[tuple[bool, int]]]  # (soft?, full row) of each of the agent's path rows
    terminal_constraints: list[list[PathConstraint]]


def _shared_parameters(problem: Problem) -> list[int]:
    """The parameters of no agent, once every control and mode group has exactly one owner agent and
    every parameter at most one (DecompositionError says which rule breaks)."""
    reason = problem.separability()
    if reason:
        raise DecompositionError(f"agents: {reason}")
    agents = list(problem.agents)
    owned_controls = {i for a in agents for i in a.controls}
    if len(owned_controls) != problem.nu or sum(len(a.controls) for a in agents) != problem.nu:
        raise DecompositionError("agents: every control must belong to exactly one agent")
    groups = [a.mode_group for a in agents]
    if sorted(groups) != list(range(problem.n_groups)):
        raise DecompositionError("agents: every mode group must belong to exactly one agent")
    owned_params = [i for a in agents for i in a.parameters]
    if len(set(owned_params)) != len(owned_params):
        raise DecompositionError("agents: a parameter belongs to more than one agent")
    return [i for i in range(problem.np_) if i not in set(owned_params)]


def _check_mode_costs(problem: Problem, own: _Owners) -> None:
    """Each mode's cost depends on the variables of the agent that owns the mode only."""
    mode_owner = np.empty(problem.nw, dtype=int)
    for a, agent in enumerate(problem.agents):
        mode_owner[problem.group_slices[agent.mode_group]] = a
    for j, cost in enumerate(problem.mode_costs):
        owners = own.of(cost)
        if owners - {int(mode_owner[j])}:
            raise DecompositionError(f"mode_costs[{j}]: depends on the variables of agents {sorted(owners)}")


def _split_problem(problem: Problem, own: _Owners) -> _Split:
    """Stage and terminal costs into per-agent sums, path and terminal constraints into per-agent rows."""
    stage = _split_cost("stage_cost", problem.stage_cost, own)
    terminal = _split_cost("terminal_cost", problem.terminal_cost, own)
    path, path_origin = _split_constraints("path_constraints", problem.path_constraints, own, problem)
    term, _ = _split_constraints("terminal_constraints", problem.terminal_constraints, own, problem)
    return _Split(stage, terminal, path, path_origin, term)


def _sub_symbols(problem: Problem, agent: Agent, index: _AgentIndex) -> dict[str, Any]:
    """The sub-problem's symbols, dynamics rows and names: the problem's own entries, not copies."""
    states = index.states.tolist()
    return {
        "x": ca.vertcat(*[problem.x[i] for i in index.states]),
        "w": problem.w[problem.group_slices[agent.mode_group]],
        "t": problem.t,
        "u": ca.vertcat(ca.SX(0, 1), *[problem.u[i] for i in index.controls]),
        "p": ca.vertcat(ca.SX(0, 1), *[problem.p[i] for i in index.parameters]),
        "mode_dynamics": [problem.mode_dynamics[j][states] for j in index.modes],
        "drift": problem.drift[states],
        "mode_groups": [problem.mode_groups[agent.mode_group]],
        "state_names": [problem.state_names[i] for i in index.states],
        "control_names": [problem.control_names[i] for i in index.controls] if problem.control_names else (),
        "parameter_names": [problem.parameter_names[i] for i in index.parameters],
    }


def _sub_numbers(problem: Problem, index: _AgentIndex) -> dict[str, Any]:
    """The sub-problem's initial state, bounds, initial controls and default parameters (the agent's entries)."""
    pr, states, controls = problem, index.states, index.controls
    return {
        "x0": pr.x0[states],
        "x_lb": pr.x_lb[states],
        "x_ub": pr.x_ub[states],
        "u_lb": pr.u_lb[controls],
        "u_ub": pr.u_ub[controls],
        "u_init": pr.u_init[controls],
        "p_default": pr.p_default[index.parameters],
    }


def _sub_problem(problem: Problem, a: int, agent: Agent, shared: Sequence[int], split: _Split) -> SubProblem:
    """Agent a's sub-problem: its variables, rows and cost terms, on the problem's grid and integrators."""
    index = _AgentIndex.of(problem, agent, shared)
    max_switches = problem.max_switches
    own_agent = Agent(
        agent.name,
        tuple(range(len(index.states))),
        0,
        tuple(range(len(agent.parameters))),
        tuple(range(len(index.controls))),
    )
    sub = Problem(
        name=problem.name,
        scenario=f"{problem.scenario}/{agent.name}",
        **_sub_symbols(problem, agent, index),
        **_sub_numbers(problem, index),
        horizon_s=problem.horizon_s,
        n_intervals=problem.n_intervals,
        stage_cost=split.stage_cost[a],
        terminal_cost=split.terminal_cost[a],
        mode_costs=[problem.mode_costs[j] for j in index.modes],
        path_constraints=split.path_constraints[a],
        terminal_constraints=split.terminal_constraints[a],
        agents=[own_agent],
        settings=problem.settings,
        max_switches=None if max_switches is None else max_switches[agent.mode_group],
        description=f"{agent.name} of {problem.scenario}",
        metadata={"parent": problem.scenario},
    )
    soft_rows = np.array([r for soft, r in split.path_origin[a] if soft], dtype=int)
    hard_rows = np.array([r for soft, r in split.path_origin[a] if not soft], dtype=int)
    return SubProblem(agent, sub, index.states, index.modes, index.controls, index.parameters, soft_rows, hard_rows)


def decompose(problem: Problem) -> list[SubProblem]:
    """One sub-problem per agent of ``problem`` (Remark 2); DecompositionError says why not.

    The sub-problems' relaxed OCPs together are the problem's relaxed OCP: the same variables,
    dynamics rows, constraint rows and cost terms, split by owner.
    """
    shared = _shared_parameters(problem)
    own = _Owners(problem)
    _check_mode_costs(problem, own)
    split = _split_problem(problem, own)
    return [_sub_problem(problem, a, agent, shared, split) for a, agent in enumerate(problem.agents)]


def decomposition_or_reason(problem: Problem) -> tuple[list[SubProblem] | None, str]:
    """The sub-problems, or None and why the problem must be solved as one (centralized)."""
    try:
        return decompose(problem), ""
    except DecompositionError as exc:
        return None, str(exc)
