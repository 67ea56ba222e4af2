"""The relaxed NLP as a backend's core: its options and the compiled base class.

``cia`` (relaxed NLP, then CIA), ``bnb`` (the NLP at every node of a branch-and-bound) and
``bonmin`` (the NLP with discrete modes) derive from :class:`RelaxedNlpCompiled`; their options
from :class:`RelaxedNlpOptions` or the option groups of :mod:`solvers.options`. ``sur`` solves the
same NLP through :class:`solvers.mpc.fast_mpc.MpcNlp` (per agent, warm-started for MPC). Both, RTI and
the Pyomo backends warm-start by one path, :meth:`~solvers.transcription.nlp.RelaxedNlp.warm_guess`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from formulations.problem import Problem

from ..base import Compiled, Solution
from ..mpc.settings import WARM_STARTS
from ..options import DiscretisationOptions, IpoptOptions, TimeLimitOptions
from ..rounding.sum_up import sur_groups
from ..transcription.nlp import NlpResult, RelaxedNlp

__all__ = [
    "RelaxedNlpCompiled",
    "RelaxedNlpOptions",
    "first_interval_forbidden",
    "ipopt_options",
    "round_plan",
    "rounded_solution",
]


@dataclass(frozen=True)
class RelaxedNlpOptions(DiscretisationOptions, IpoptOptions, TimeLimitOptions):
    """Options of one relaxed NLP solved with Ipopt (the base of ``cia``'s options).

    integrator: euler (the paper) or rk4, and substeps per interval; none means the
    problem's own discretisation. warm_start: ``shift`` the last
    solution one interval ahead, also simulate its states from the measured state (``simulate``:
    :meth:`~solvers.transcription.nlp.RelaxedNlp.simulate`), reuse it unshifted (``previous``),
    or cold-start (``none``).
    max_iter, tol and time_limit_s (Ipopt's max_wall_time, per solve) are Ipopt's; a solve that
    reaches the time limit has status ``timeout``.
    """

    warm_start: str = "shift"  # shift the last solution one interval (simulate: and re-simulate), previous, or none
    WARM_STARTS: ClassVar[tuple[str, ...]] = tuple(w for w in WARM_STARTS if w != "auto")
    """The accepted warm starts (``sur`` adds ``auto``)."""

    def __post_init__(self) -> None:
        allowed = self.WARM_STARTS
        if self.warm_start not in allowed:
            raise ValueError(f"warm_start must be one of {', '.join(allowed)}, got {self.warm_start!r}")
        super().__post_init__()


def rounded_solution(
    status: str, w: np.ndarray, eta: float, relaxed: NlpResult, fixed: NlpResult | None = None, **fields: Any
) -> Solution:
    """The Solution of a rounded plan ``w``: the relaxed solve's modes and objective beside it, and the
    controls, states, objective and end time of the re-solve with the modes fixed (``fixed``), or else
    the relaxed solve's controls, states and end time (no objective: a rounded plan's cost is the plant's)."""
    source = relaxed if fixed is None else fixed
    return Solution(
        status,
        w,
        source.u,
        w_rel=relaxed.w,
        x=source.x,
        objective=float("nan") if fixed is None else fixed.objective,
        relaxed_objective=relaxed.objective,
        eta=eta,
        end_time_s=source.end_time_s,
        **fields,
    )


def round_plan(problem: Problem, w_rel: np.ndarray) -> tuple[np.ndarray, float]:
    """SUR of each SOS1 group of a relaxed plan (N x n_w); returns the binary plan and its eta."""
    starts = np.array([sl.start for sl in problem.group_slices], dtype=np.int64)
    return sur_groups(w_rel, starts, problem.dt_s)


VANISHING_TOL = 1e-9
"""A mode's own hard constraint below -VANISHING_TOL at the measured state rules the mode out of the
first interval (:func:`first_interval_forbidden`)."""


def first_interval_forbidden(
    problem: Problem, x0: np.ndarray, u0: np.ndarray, p: np.ndarray, t0_s: float
) -> np.ndarray:
    """(nw,) True for each mode whose own (vanishing) hard path constraints fail at the measured state
    x0 (with the first interval's controls u0): the mode may not run on the first interval, whatever a
    rounding of the relaxed modes would prefer. The relaxed NLP keeps w_0j g_j(x0) >= 0 itself; a
    rounding that looks at integrals over the horizon (CIA) could still pick such a mode, and in closed
    loop the first interval is the one applied. A group whose modes would all be ruled out keeps them
    all (the NLP was infeasible there; its status says so)."""
    modes = problem.constraint_modes(soft=False)
    forbidden = np.zeros(problem.nw, dtype=bool)
    if not (modes >= 0).any():
        return forbidden
    g = np.asarray(problem.hard_constraint_function(x0, u0, p, t0_s), float).reshape(-1)
    failing = (modes >= 0) & (g < -VANISHING_TOL)
    forbidden[modes[failing]] = True
    for sl in problem.group_slices:
        if forbidden[sl].all():
            forbidden[sl] = False
    return forbidden


def ipopt_options(options: IpoptOptions, max_wall_time_s: float | None = None) -> dict:
    """Ipopt's settings from an :class:`IpoptOptions` group, with a wall-time limit per solve if given."""
    ipopt: dict = {"max_iter": options.max_iter, "tol": options.tol}
    if max_wall_time_s is not None:
        ipopt["max_wall_time"] = max_wall_time_s
    return {"ipopt": ipopt}


class RelaxedNlpCompiled(Compiled):
    """The base of the backends that solve the problem's relaxed NLP: the NLP built once with the
    options' discretisation and ``solver`` (``None``: attach one later) with ``solver_options``
    (e.g. :func:`ipopt_options`), the problem's mode rules as rows if ``with_mode_rules`` (exact
    methods), and the last primal solution as warm start. Subclasses decide
    how the modes become binary (rounding, branching, a MINLP solver)."""

    def __init__(
        self,
        problem: Problem,
        options: DiscretisationOptions,
        solver: str | None = "ipopt",
        solver_options: dict | None = None,
        with_mode_rules: bool = False,
    ):
        super().__init__(problem)
        self.options = options
        self.nlp = RelaxedNlp(
            problem,
            options.integrator,
            options.substeps,
            solver=solver,
            solver_options=solver_options,
            with_mode_rules=with_mode_rules,
        )
        self._primal: np.ndarray | None = None

    def reset(self) -> None:
        self._primal = None

    def _guess(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> np.ndarray | None:
        """The warm start of the next solve from x0, by :class:`RelaxedNlpOptions`' ``warm_start``
        (shift for options without one)."""
        warm_start = self.options.warm_start if isinstance(self.options, RelaxedNlpOptions) else "shift"
        if self._primal is None or warm_start == "none":
            return None
        return self.nlp.warm_guess(self._primal, x0, t0_s, p, warm_start)

    def solve_relaxed(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> NlpResult:
        x0, p = self.problem.check_state(x0, "x0"), self.problem.check_params(p, "p")  # before the guess uses them
        res = self.nlp.solve(x0, t0_s, p, guess=self._guess(x0, t0_s, p))
        if np.isfinite(res.primal).all():
            self._primal = res.primal
        return res
