"""``fixed``: one priority order (mode) for the whole run, the traditional NSB with a fixed supervisor."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from formulations.problem import Problem

from ..base import Capabilities, Compiled, Solution, Solver


@dataclass(frozen=True)
class FixedOptions:
    """mode: the name of the mode applied in every group (e.g. A); without it, one run per mode."""

    mode: str = ""  # the mode applied in every group, by name ("": one run per mode)


class FixedCompiled(Compiled):
    def __init__(self, problem: Problem, mode: str):
        super().__init__(problem)
        active = [problem.mode_index(mode, group=g) for g in range(problem.n_groups)]
        self.w = np.tile(problem.modes_to_w(active), (problem.n_intervals, 1))

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> Solution:
        self.problem.check_state(x0), self.problem.check_params(p)  # bad input fails here, named
        return Solution("ok", self.w.copy(), np.tile(self.problem.u_init, (self.problem.n_intervals, 1)))


class FixedSolver(Solver):
    """The same mode in every group at every sample."""

    name = "fixed"
    Options = FixedOptions
    summary = "one fixed mode (priority order) for the whole run"
    capabilities = Capabilities()  # modes only: u held at u_init, no switches at all, nothing to warm-start
    trajectory_figures = False  # one run per mode: beside other solvers, in the tables only

    @classmethod
    def expand_options(cls, problem: Problem, options: Mapping[str, Any]) -> list[dict[str, Any]]:
        if options.get("mode"):
            for g in range(problem.n_groups):
                problem.mode_index(str(options["mode"]), group=g)  # an unknown name fails here, before any run
            return [dict(options)]
        names = dict.fromkeys(m for g in problem.mode_groups for m in g.modes)
        return [{**options, "mode": m} for m in names]

    def compile(self, problem: Problem) -> Compiled:
        mode = self.options.mode or problem.mode_groups[0].modes[0]
        return FixedCompiled(problem, mode)
