"""``scip``: the multiple-shooting MINLP (paper eq. 12 with w binary) solved globally by SCIP.

The relaxed NLP's CasADi graph is translated once into a Pyomo model (:mod:`solvers.transcription.pyomo_model`),
modes as Binary variables; each solve sets the mutable Params [x_hat0, p, t0] and calls SCIP
through PySCIPOpt with Pyomo's new solver interface
(``pyomo.contrib.solver.solvers.scip.scip_direct.ScipDirect``). SCIP's spatial branch-and-bound
gives the binary optimum of the discretised problem (to ``gap``) and a global lower bound, the
``relaxed_objective`` here. ScipDirect writes a fresh SCIP model from the Pyomo model on each
solve (the Pyomo side is not rebuilt); in closed loop the previous plan, shifted one interval,
is offered to SCIP as a partial start solution.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from formulations.problem import Problem

from ..base import Availability, Capabilities, Compiled, Solver, SolverError
from ..options import DiscretisationOptions, MipGapOptions, TimeLimitOptions, mip_solve_arguments
from ..transcription.nlp import RelaxedNlp
from ..transcription.pyomo_model import SCIP_UNSUPPORTED, PyomoCompiled, build_model


@dataclass(frozen=True)
class ScipOptions(DiscretisationOptions, MipGapOptions, TimeLimitOptions):
    """Options of ``scip``.

    time_limit_s: SCIP's wall-clock limit per solve (s); gap / abs_gap: relative / absolute
    optimality gap at which SCIP stops (limits/gap, limits/absgap); node_limit: branch-and-bound
    nodes per solve (0: none); feastol: SCIP's feasibility tolerance (numerics/feastol);
    integrator / substeps: the discretisation (none: the problem's own); warm_start: offer
    the previous plan, shifted one interval, as a start solution.
    """

    node_limit: int = 0  # branch-and-bound nodes per solve (0: none)
    feastol: float = 1e-6  # feasibility tolerance (numerics/feastol)
    warm_start: bool = True  # offer the previous plan, shifted one interval, as a start solution

    def __post_init__(self) -> None:
        if self.node_limit < 0:
            raise ValueError(f"node_limit must be >= 0 (0: none), got {self.node_limit!r}")
        if not self.feastol > 0:
            raise ValueError(f"feastol must be > 0, got {self.feastol!r}")
        super().__post_init__()


class ScipCompiled(PyomoCompiled):
    label = "scip"

    def __init__(self, problem: Problem, options: ScipOptions, model):
        super().__init__(problem, model)
        from pyomo.contrib.solver.solvers.scip.scip_direct import ScipDirect

        self.options = options
        self.solver = ScipDirect()

    def _run(self, warm: np.ndarray | None) -> Any:
        o = self.options
        solver_options: dict[str, Any] = {"numerics/feastol": o.feastol}
        if o.node_limit:
            solver_options["limits/nodes"] = o.node_limit
        kwargs = mip_solve_arguments(o, o.time_limit_s, solver_options)
        if o.warm_start and warm is not None:
            m, nlp = self.pyomo.model, self.nlp
            for i in np.asarray(nlp.idx_w).reshape(-1):
                m.v[int(i)].set_value(float(np.clip(np.round(warm[i]), 0.0, 1.0)), skip_validation=True)
            kwargs["warmstart_discrete_vars"] = True
        return self.solver.solve(self.pyomo.model, **kwargs)

    def _nodes(self, results: Any) -> int:
        try:
            return int(results.extra_info["NNodes"])
        except (KeyError, TypeError, ValueError):
            return 0


class ScipSolver(Solver):
    """Global MINLP of the multiple-shooting problem by SCIP (PySCIPOpt), via a generated Pyomo model."""

    name = "scip"
    Options = ScipOptions
    summary = "MINLP (multiple shooting, modes binary), global optimum by SCIP via a Pyomo model generated from CasADi"
    install_hint = "pip install 'miocp-bench[scip]' (PySCIPOpt)"
    # not free_end_time: on the time-scaled double integrator (N = 20) SCIP ran past its 10 s time limit
    # for over 90 s without returning (N = 6 solved in 0.04 s), so such problems are declined
    capabilities = Capabilities(continuous_controls=True, warm_start=True)

    @classmethod
    def available(cls) -> Availability:
        try:
            import pyscipopt  # noqa: F401
        except ImportError:
            return Availability.MISSING_PACKAGE
        from pyomo.contrib.solver.common.base import Availability as PyomoAvailability
        from pyomo.contrib.solver.solvers.scip.scip_direct import ScipDirect

        status = ScipDirect().available()
        if status == PyomoAvailability.BadVersion:
            return Availability.BAD_VERSION
        if not status:
            return Availability.MISSING_PACKAGE
        return Availability.AVAILABLE

    def compile(self, problem: Problem) -> Compiled:
        status = self.available()
        if not status:
            raise SolverError(f"scip: not available ({status.value}); install it with pip install pyscipopt")
        nlp = RelaxedNlp(problem, self.options.integrator, self.options.substeps, solver=None, with_mode_rules=True)
        model = build_model(nlp)
        bad = sorted(model.ops & SCIP_UNSUPPORTED)
        if bad:
            raise SolverError(f"scip: the model of {problem.name} uses {', '.join(bad)}, which SCIP cannot model")
        return ScipCompiled(problem, self.options, model)
