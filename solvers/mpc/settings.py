"""How the relaxed NLP is solved at each MPC sample: :class:`NlpSettings` (the options of ``sur``
that this package reads, with their defaults, written once), the nlpsol options of each kind of
solve (:data:`STARTS`), and which of two solves of one NLP is the better (:func:`better`).

The solvers that use them are in :mod:`solvers.mpc.fast_mpc`; ``sur``'s options
(:class:`~solvers.backends.sur.SurOptions`) are these plus RTI and the worker processes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..options import DiscretisationOptions, IpoptOptions, TimeLimitOptions
from ..status import severity
from ..transcription.jit import jit_mode
from ..transcription.nlp import NlpResult

NLP_SOLVERS = ("auto", "ipopt", "fatrop")
WARM_STARTS = ("auto", "shift", "simulate", "previous", "none")
COLD_STARTS = ("rollout", "hold")
WARM_BOUND_PUSH = 1e-8
"""How far (relative and absolute) a warm start is pushed into its bounds: Ipopt's and fatrop's
defaults (1e-2) would throw away most of an active-set-like warm start."""

PRESETS: dict[str, dict[str, Any]] = {
    "fast": {},
    "paper": {
        "nlp": "ipopt",
        "decompose": False,
        "warm_start": "previous",
        "mu_init": 0.0,
        "warm_tol": 0.0,
        "cold_race_iter": 0,
        "cold_start": "hold",
        "jit": "off",
        "rti": False,
        "nlp_fallback": False,
        "fatrop_budget_iter": 0,
    },
}
"""What each ``preset`` of ``sur`` sets (``fast`` is the defaults); the solver fills the options
you do not give from it (:meth:`solvers.backends.sur.SurSolver.typed_options`)."""


@dataclass(frozen=True)
class NlpSettings(DiscretisationOptions, IpoptOptions, TimeLimitOptions):
    """How the relaxed NLP(s) are solved at each sample: ``sur``'s options that :mod:`solvers.mpc`
    reads, with ``sur``'s defaults (the ``fast`` preset). Every field is an option of ``sur``; a
    solve that needs another value (a free end time takes Ipopt) is a ``dataclasses.replace``.

    - preset: ``fast`` or ``paper`` (:data:`PRESETS`); fills every option you do not give;
    - nlp: ``auto`` (fatrop, or Ipopt where fatrop fails or is slower in a warm-up: see
      :func:`~solvers.mpc.nlp_choice.decide`), ``fatrop`` or ``ipopt``; decompose: one NLP
      per agent when the problem separates;
    - warm_start: ``auto`` (``simulate`` unless ``shift``'s warm-started solves take fewer
      iterations in a warm-up at compile time, :func:`~solvers.mpc.nlp_choice.choose_warm_start`),
      ``simulate`` (the last solution shifted, its states simulated from the measured state),
      ``shift``, ``previous`` (unshifted, the paper's) or ``none``;
    - mu_init: the initial barrier parameter of warm-started solves (0: the solver's default, and
      the warm start is the primal only, as the paper's); the cold first solve always starts from
      the solver's defaults;
    - warm_tol: the convergence tolerance of warm-started solves (0: ``tol``): in MPC the next
      sample starts from this solution and refines it, as real-time iterations do, while the first
      solve after ``reset`` (the first sample, every open-loop solve) meets ``tol``; the cold solve
      of a race stops at ``warm_tol`` too;
    - cold_race_iter: a warm-started solve not converged within this many iterations is stopped
      and the NLP solved from the cold start, the better of the two kept (0: never, and warm solves
      may take ``max_iter``; see WarmStartedNlp.solve);
    - cold_start: ``rollout`` (modes uniform, dynamics simulated from x0) or ``hold`` (x at x0);
    - jit: ``auto``, ``on`` (true) or ``off`` (false): the NLP functions compiled to C by the system
      compiler, cached on disk; auto compiles when they are small enough (:mod:`solvers.transcription.jit`);
    - nlp_fallback: a sample not solved (status not ok) after the race is solved once more by the
      other NLP solver (fatrop <-> Ipopt), the better of the two kept (see WarmStartedNlp.solve);
    - fatrop_budget_iter: with a fallback, fatrop's solves of a sample stop after this many
      iterations and the sample goes to Ipopt: fatrop has no restoration phase, and where it fails
      it takes thousands of tiny steps (the library's singular arcs, random switched problems with
      vanishing constraints); only where Ipopt fails too does fatrop run on to ``max_iter``
      (0: no budget). The warm-up of ``nlp=auto`` measures fatrop with it, as the loop runs.

    ``time_limit_s`` is Ipopt's wall-time limit per solve (fatrop has none);
    ``integrator``/``substeps``: None means the problem's own.
    """

    warm_start: str = "auto"  # simulate or shift, measured at compile time; shift, simulate, previous or none
    WARM_STARTS: ClassVar[tuple[str, ...]] = WARM_STARTS
    preset: str = "fast"  # fast, or paper (the paper-faithful baseline); sets the options you do not give
    nlp: str = "auto"  # auto (fatrop, Ipopt where fatrop fails or is slower), fatrop or ipopt
    decompose: bool = True  # one NLP per agent when the problem separates
    mu_init: float = 1e-6  # initial barrier of warm-started solves (0: the solver's default)
    warm_tol: float = 1e-5  # tolerance of warm-started solves (0: tol)
    cold_race_iter: int = 15  # a warm solve not converged in this many iterations races a cold start (0: never)
    cold_start: str = "rollout"  # rollout (dynamics simulated from x0) or hold (x at x0)
    jit: bool | str = "auto"  # NLP functions compiled to C: auto (when small enough), on or off
    nlp_fallback: bool = True  # a sample the NLP solver fails is solved once more by the other one
    fatrop_budget_iter: int = 100  # with a fallback, fatrop's solves of a sample stop here for Ipopt (0: never)

    def __post_init__(self) -> None:
        for name, allowed in (
            ("preset", tuple(PRESETS)),
            ("nlp", NLP_SOLVERS),
            ("warm_start", self.WARM_STARTS),
            ("cold_start", COLD_STARTS),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {', '.join(allowed)}, got {getattr(self, name)!r}")
        if not 0 <= self.mu_init < 1:
            raise ValueError(f"mu_init must be in [0, 1) (0: the solver's default), got {self.mu_init!r}")
        if self.cold_race_iter < 0:
            raise ValueError(f"cold_race_iter must be >= 0 (0: never), got {self.cold_race_iter!r}")
        if self.fatrop_budget_iter < 0:
            raise ValueError(f"fatrop_budget_iter must be >= 0 (0: no budget), got {self.fatrop_budget_iter!r}")
        if not 0 <= self.warm_tol < 1:
            raise ValueError(f"warm_tol must be in [0, 1) (0: tol), got {self.warm_tol!r}")
        object.__setattr__(self, "jit", jit_mode(self.jit))
        super().__post_init__()

    @property
    def warm_duals(self) -> bool:
        """Warm-start the multipliers too, with a restarted barrier (mu_init > 0)."""
        return self.warm_start != "none" and self.mu_init > 0

    @property
    def pass_duals(self) -> bool:
        """Hand the shifted multipliers to the solver: Ipopt reads them; CasADi's fatrop interface
        takes only the primal guess (fatrop estimates the multipliers itself: the same bits with
        or without them), so fatrop's warm start is the primal and the restarted barrier."""
        return self.warm_duals and self.nlp != "fatrop"

    @property
    def warm_max_iter(self) -> int:
        """The iteration limit of warm-started solves: ``cold_race_iter`` when racing, else max_iter."""
        return min(self.cold_race_iter, self.max_iter) if self.cold_race_iter > 0 else self.max_iter


STARTS = ("cold", "warm", "race", "finish")
"""The solves of one sample: ``cold`` (first sample, open loop: meets tol), ``warm`` (from the
shifted last solution, stops at cold_race_iter when racing), ``race`` (a cold start inside a
running loop) and ``finish`` (a warm solve stopped at cold_race_iter, continued)."""


def solver_options(settings: NlpSettings, start: str) -> dict:
    """The nlpsol options of ``settings.nlp`` for one kind of solve (:data:`STARTS`): limits,
    tolerance, and for warm-started ones the barrier restart."""
    warm = start in ("warm", "finish")
    tol = settings.warm_tol if start != "cold" and settings.warm_tol > 0 else settings.tol
    max_iter = settings.warm_max_iter if start == "warm" else settings.max_iter
    if settings.nlp == "ipopt":
        ipopt: dict[str, float | str] = {"max_iter": max_iter, "tol": tol, "max_wall_time": settings.time_limit_s}
        if warm and settings.warm_duals:
            ipopt.update(
                warm_start_init_point="yes",
                mu_init=settings.mu_init,
                warm_start_bound_push=WARM_BOUND_PUSH,
                warm_start_bound_frac=WARM_BOUND_PUSH,
                warm_start_slack_bound_push=WARM_BOUND_PUSH,
                warm_start_slack_bound_frac=WARM_BOUND_PUSH,
                warm_start_mult_bound_push=WARM_BOUND_PUSH,
            )
        return {"ipopt": ipopt}
    fatrop: dict[str, float] = {"max_iter": max_iter, "tolerance": tol}
    if warm and settings.warm_duals:
        fatrop.update(mu_init=settings.mu_init, bound_push=WARM_BOUND_PUSH, bound_frac=WARM_BOUND_PUSH)
    return {"fatrop": fatrop}


def better(a: NlpResult, b: NlpResult) -> bool:
    """True if ``a`` is the better of two solves of one NLP: the less severe status (ok, limit,
    infeasible, timeout, error), then the lower objective."""
    rank_a, rank_b = severity(a.status), severity(b.status)
    if rank_a != rank_b:
        return rank_a < rank_b
    return bool(np.isfinite(a.objective) and not a.objective >= b.objective)
