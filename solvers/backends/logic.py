"""``logic``: the problem's own rule supervisor (the conventional logic-based task supervisor).

For the NSB paper problem the rule is "closest sensed obstacle nearer than d -> A, else B"; it
lives in the problem definition, not here, so every problem brings its own rule. A rule that
needs memory between samples (a finite-state supervisor with hysteresis, e.g.
:class:`formulations.nsb_supervisor.FiniteStateSupervisor`) declares a ``memory`` parameter: it
then gets a dict that lives for one closed-loop run (cleared by ``reset``). Stateless rules are
called as before, with four arguments.
"""

from __future__ import annotations

import inspect

import numpy as np

from formulations.parts import RuleSupervisor
from formulations.problem import Problem

from ..base import Capabilities, Compiled, Solution, Solver, SolverError


def rule_takes_memory(rule) -> bool:
    """Whether a rule supervisor declares a ``memory`` parameter (state kept between samples)."""
    try:
        return "memory" in inspect.signature(rule).parameters
    except (TypeError, ValueError):  # a builtin or C callable without a signature: stateless
        return False


class LogicCompiled(Compiled):
    def __init__(self, problem: Problem, rule: RuleSupervisor):
        super().__init__(problem)
        self._rule = rule
        self._stateful = rule_takes_memory(rule)
        self._memory: dict = {}

    def reset(self) -> None:
        self._memory = {}

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> Solution:
        pr = self.problem
        x0, p = pr.check_state(x0), pr.check_params(p)
        if self._stateful:
            modes = self._rule(pr, x0, p, t0_s, memory=self._memory)
        else:
            modes = self._rule(pr, x0, p, t0_s)
        w = pr.modes_to_w(modes)
        return Solution("ok", np.tile(w, (pr.n_intervals, 1)), np.tile(pr.u_init, (pr.n_intervals, 1)))


class LogicSolver(Solver):
    """Applies the problem's rule supervisor at every sample."""

    name = "logic"
    summary = "the problem's rule-based supervisor (baseline)"
    capabilities = Capabilities()  # modes only: u held at u_init, no switch limit, nothing to warm-start
    baseline = True  # the reference: the report draws every other solver beside it

    def compile(self, problem: Problem) -> Compiled:
        if problem.rule is None:
            raise SolverError(f"logic: problem {problem.name!r} has no rule supervisor")
        return LogicCompiled(problem, problem.rule)
