"""Real-time iteration (RTI): one SQP step per sample on the shifted last solution.

Instead of solving the relaxed NLP to convergence at every sample, RTI (Diehl et al. 2005) takes a
single Newton-type step: linearise at the last solution shifted one interval ahead (primal and
dual), solve one QP, apply. The first sample (and the first after ``reset``) is a converged solve,
so the iteration starts on the optimal manifold; from there the iterate tracks the moving
optimum with one QP per sample. The step is CasADi's ``sqpmethod`` with ``max_iter = 1`` (with its
line search) and a Gauss-Newton-type Hessian: the Hessian of the objective alone plus
GN_REGULARIZATION * I, which is convex for the least-squares costs of the NSB problems, where
the exact Lagrangian Hessian is indefinite through the bilinear terms w * f(x) (and CasADi 3.8's
block convexification of it, ``convexify_strategy``, makes the step fail silently: no move).
The QP is solved by a CasADi conic solver (OSQP by default). Its quality loss against the
converged solve is measured in docs/fast_mpc.md.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import casadi as ca
import numpy as np

from formulations.problem import Problem

from ..transcription.jit import JitWarning
from ..transcription.nlp import NlpResult
from .fast_mpc import NlpSettings, WarmStartedNlp

QP_OPTIONS: dict[str, dict[str, Any]] = {
    "osqp": {
        "osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 10000},
        "warm_start_primal": True,
        "warm_start_dual": True,
    },
    "qpoases": {"printLevel": "none", "sparse": True},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
    "proxqp": {},
}
"""conic options of each QP solver: quiet, accurate enough for a step."""
GN_REGULARIZATION = 1e-8
"""Added to the diagonal of the Gauss-Newton Hessian so that variables the objective does not
curve (the modes) keep the QP strictly convex."""


def gauss_newton_hessian(nlp_expressions: dict) -> ca.Function:
    """sqpmethod's ``hess_lag`` replaced by lam_f * Hessian(f) + GN_REGULARIZATION * I (the whole symmetric
    matrix: sqpmethod checks that its sparsity is symmetric, which an upper triangle is only for diagonal ones)."""
    z, p, f, g = (nlp_expressions[k] for k in ("x", "p", "f", "g"))
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel())
    hess = lam_f * ca.hessian(f, z)[0] + GN_REGULARIZATION * ca.SX.eye(z.numel())
    return ca.Function("nlp_hess_l", [z, p, lam_f, lam_g], [hess], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])


class RtiNlp:
    """One agent's (or the centralized) relaxed NLP by real-time iterations (same interface as
    :class:`~solvers.mpc.fast_mpc.WarmStartedNlp`)."""

    def __init__(self, problem: Problem, settings: NlpSettings, qpsol: str = "osqp"):
        if qpsol not in QP_OPTIONS:
            raise ValueError(f"qpsol must be one of {', '.join(QP_OPTIONS)}, got {qpsol!r}")
        self.settings = settings
        self.converged = WarmStartedNlp(problem, settings)  # the first sample
        self.nlp = self.converged.nlp
        self._step_options = {
            "qpsol": qpsol,
            "qpsol_options": {"error_on_fail": False, **QP_OPTIONS[qpsol]},
            "max_iter": 1,
            "hess_lag": gauss_newton_hessian(self.nlp.expressions),
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
        }
        self.step = self.nlp.create_solver("sqpmethod", self._step_options)
        self._step_compiled = False
        self._last: NlpResult | None = None

    @property
    def jit_compiled(self) -> bool:
        return self.converged.jit_compiled and self._step_compiled

    def jit_sources(self) -> list[tuple[ca.Function, str]]:
        """The converged solve's solvers and the SQP step (see WarmStartedNlp.jit_sources)."""
        return [*self.converged.jit_sources(), (self.step, "miocp_sqpmethod")]

    def use_libraries(self, libraries: list) -> None:
        self.converged.use_libraries(libraries[:-1])
        if libraries[-1] is None:
            return
        try:
            self.step = self.nlp.create_solver("sqpmethod", self._step_options, libraries[-1])
            self._step_compiled = True
        except RuntimeError as exc:
            warnings.warn(
                f"jit: {libraries[-1]} does not load ({str(exc).strip().splitlines()[-1]}); "
                "the SQP step stays interpreted",
                JitWarning,
                stacklevel=2,
            )

    def reset(self) -> None:
        self._last = None
        self.converged.reset()

    def warm_up(self) -> None:
        """The first-call costs of both solvers at compile time (see WarmStartedNlp.warm_up)."""
        pr = self.nlp.problem
        self.solve(pr.x0, 0.0, pr.p_default)
        self.solve(pr.x0, 0.0, pr.p_default)
        self.reset()

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> NlpResult:
        """A converged solve on the first sample, one SQP step from the shifted last solution after."""
        nlp, last = self.nlp, self._last
        if last is None or self.settings.warm_start == "none":
            res = self.converged.solve(x0, t0_s, p)
        else:
            guess = nlp.warm_guess(last.primal, x0, t0_s, p)
            lam_x, lam_g = nlp.shift_duals(last.lam_x, last.lam_g)
            params = nlp.parameters(x0, t0_s, p)
            start = time.perf_counter()
            sol = self.step(
                x0=guess, p=params, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg, lam_x0=lam_x, lam_g0=lam_g
            )
            solve_s = time.perf_counter() - start
            # sqpmethod's stats() fails after a max_iter = 1 run (CasADi 3.8): the step's verdict is its finiteness
            primal = np.asarray(sol["x"]).reshape(-1)
            lam_x, lam_g = np.asarray(sol["lam_x"]).reshape(-1), np.asarray(sol["lam_g"]).reshape(-1)
            finite = bool(np.isfinite(primal).all() and np.isfinite(lam_g).all())
            res = NlpResult(
                status="ok" if finite else "error",
                return_status="RTI step" if finite else "RTI step: non-finite",
                x=primal[nlp.idx_x],
                w=primal[nlp.idx_w],
                u=primal[nlp.idx_u],
                s=primal[nlp.idx_s],
                objective=float(sol["f"]),
                iterations=1,
                solve_s=solve_s,
                primal=primal,
                lam_x=lam_x,
                lam_g=lam_g,
                solver="rti",
            )
        if np.isfinite(res.primal).all() and np.isfinite(res.lam_g).all():
            self._last = res
        return res
