"""``highs``: the multiple-shooting MILP solved by HiGHS, for problems whose NLP is linear.

The same Pyomo model as ``scip`` (generated once from the CasADi graph, modes Binary), solved
by HiGHS through Pyomo's new persistent interface (``pyomo.contrib.solver.solvers.highs.Highs``):
the HiGHS model is built on the first solve and later solves only push the changed Params.
Only linear models are accepted; a nonlinear one is refused at compile time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from formulations.problem import Problem

from ..base import Availability, Capabilities, Compiled, Solver, SolverError
from ..options import DiscretisationOptions, MipGapOptions, TimeLimitOptions, mip_solve_arguments
from ..transcription.nlp import RelaxedNlp
from ..transcription.pyomo_model import PyomoCompiled, build_model, describe_nonlinearity, linearity


@dataclass(frozen=True)
class HighsOptions(DiscretisationOptions, MipGapOptions, TimeLimitOptions):
    """Options of ``highs``: HiGHS's time limit per solve, gap / abs_gap (mip_rel_gap /
    mip_abs_gap), and the discretisation (none: the problem's own)."""


class HighsCompiled(PyomoCompiled):
    label = "highs"

    def __init__(self, problem: Problem, options: HighsOptions, model):
        super().__init__(problem, model)
        from pyomo.contrib.solver.solvers.highs import Highs

        self.options = options
        self.solver = Highs()

    def _run(self, warm: np.ndarray | None) -> Any:
        o = self.options
        return self.solver.solve(self.pyomo.model, **mip_solve_arguments(o, o.time_limit_s, {"output_flag": False}))

    def _nodes(self, results: Any) -> int:
        try:
            return max(int(results.extra_info["mip_node_count"]), 0)
        except (KeyError, TypeError, ValueError):
            return 0


class HighsSolver(Solver):
    """MILP of the multiple-shooting problem by HiGHS (linear problems only), via the generated Pyomo model."""

    name = "highs"
    Options = HighsOptions
    summary = (
        "MILP (multiple shooting, modes binary) by HiGHS via a Pyomo model generated from CasADi; linear problems only"
    )
    capabilities = Capabilities(continuous_controls=True)

    @classmethod
    def available(cls) -> Availability:
        try:
            import highspy  # noqa: F401
        except ImportError:
            return Availability.MISSING_PACKAGE
        from pyomo.contrib.solver.solvers.highs import Highs

        return Availability.AVAILABLE if Highs().available() else Availability.MISSING_PACKAGE

    def compile(self, problem: Problem) -> Compiled:
        status = self.available()
        if not status:
            raise SolverError(f"highs: not available ({status.value}); install it with pip install highspy")
        nlp = RelaxedNlp(problem, self.options.integrator, self.options.substeps, solver=None, with_mode_rules=True)
        objective_linear, nonlinear_rows = linearity(nlp.expressions)
        if not objective_linear or nonlinear_rows:
            why = describe_nonlinearity(objective_linear, nonlinear_rows, nlp.lbg.size)
            raise SolverError(f"highs: the model of {problem.name} is not linear ({why}); use scip")
        return HighsCompiled(problem, self.options, build_model(nlp))
