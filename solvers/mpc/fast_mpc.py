"""The relaxed NLP at every MPC sample, fast: per agent, warm-started, structure-exploiting.

What makes a sample cheap, each a setting of :class:`NlpSettings` (measured in docs/fast_mpc.md):

- **Decomposition** (paper Remark 2): when ``Problem.separability()`` allows, one small NLP per
  agent (:mod:`formulations.decompose`) instead of one NLP for all: the same optimum, a cost
  linear in the agents, and an agent far from its obstacle converges in a few iterations
  instead of waiting for the one that is not. Otherwise one centralized NLP.
- **Warm start**: the last solution shifted one interval ahead, primal and dual
  (``warm_start=shift``; CasADi's fatrop interface takes the primal only and estimates the
  multipliers itself, so fatrop is given none), its states simulated from the measured state
  (``simulate``: the dynamics hold at the first iterate; ``auto`` measures which of the two
  needs fewer iterations at compile time, :func:`~solvers.mpc.nlp_choice.choose_warm_start`),
  and the interior-point method restarted close to the central path
  (a small initial barrier ``mu_init``, solution pushed only 1e-8 into the bounds), converged to
  ``warm_tol`` (the next sample refines it). The paper restarts from the unshifted primal
  (``previous``) with the solver's defaults.
- **Cold race**: a warm-started solve that has not converged within ``cold_race_iter``
  iterations (the situation changed, e.g. an obstacle appeared) is stopped there and the NLP
  solved from the cold start; the better of the two is kept. Without it the warm start can hold
  a robot in the basin of its old plan; stopping it bounds the worst sample.
- **Cold start** (first sample, or ``warm_start=none``): ``rollout`` simulates the modes held
  uniform from x0, so the dynamics hold from the first iterate; ``hold`` keeps x at x0.
- **fatrop** (Riccati-based interior point) instead of Ipopt, on the stage-wise NLP of
  :class:`~solvers.transcription.nlp.RelaxedNlp`; **jit**: the NLP functions compiled to C
  (:mod:`solvers.transcription.jit`).
- **RTI** (:mod:`solvers.mpc.rti`): one SQP step per sample instead of a converged solve.

Everything symbolic is built in ``__init__`` (compile time); a sample only evaluates.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from formulations.decompose import SubProblem, decomposition_or_reason
from formulations.problem import Problem, ProblemError
from formulations.shapes import lift_numbers, share_shapes

from ..base import SolverError
from ..options import DiscretisationOptions, IpoptOptions, TimeLimitOptions
from ..transcription import jit as jit_c
from ..transcription.jit import jit_mode
from ..transcription.nlp import NlpResult, RelaxedNlp
from .nlp_choice import Trial, choose_warm_start, clearly_fatrop, decide, run_trial
from .parallel import PartPool, solve_parts

NLP_SOLVERS = ("auto", "ipopt", "fatrop")
WARM_STARTS = ("auto", "shift", "simulate", "previous", "none")
COLD_STARTS = ("rollout", "hold")
WARM_BOUND_PUSH = 1e-8
"""How far (relative and absolute) a warm start is pushed into its bounds: Ipopt's and fatrop's
defaults (1e-2) would throw away most of an active-set-like warm start."""
SEVERITY = {"ok": 0, "limit": 1, "infeasible": 2, "timeout": 3, "error": 4}


@dataclass(frozen=True)
class NlpSettings(DiscretisationOptions, IpoptOptions, TimeLimitOptions):
    """How the relaxed NLP(s) are solved at each sample (see the module docstring).

    ``mu_init`` is the initial barrier parameter of warm-started solves (0: the solver's default,
    and the warm start is the primal only, as the paper's); the cold first solve always starts
    from the solver's defaults. ``warm_tol`` is the convergence tolerance of warm-started solves
    (0: ``tol``): in MPC the next sample starts from this solution and refines it, as real-time
    iterations do, while the first solve after ``reset`` (the first sample, every open-loop
    solve) meets ``tol``; the cold solve of a race stops at ``warm_tol`` too.
    ``cold_race_iter``: a warm-started solve not converged within this many iterations is
    stopped and the NLP solved from the cold start, the better of the two kept (0: never, and
    warm solves may take ``max_iter``; see WarmStartedNlp.solve).
    ``time_limit_s`` is Ipopt's wall-time limit per solve (fatrop has none).
    ``integrator``/``substeps``: None means the problem's own.
    """

    solver: str = "fatrop"
    warm_start: str = "shift"
    cold_start: str = "rollout"
    mu_init: float = 1e-6
    warm_tol: float = 1e-5
    cold_race_iter: int = 15
    jit: str = "off"

    def __post_init__(self) -> None:
        for name, allowed in (("solver", NLP_SOLVERS), ("warm_start", WARM_STARTS), ("cold_start", COLD_STARTS)):
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"{'nlp' if name == 'solver' else name} must be one of {', '.join(allowed)}, "
                    f"got {getattr(self, name)!r}"
                )
        if not 0 <= self.mu_init < 1:
            raise ValueError(f"mu_init must be in [0, 1) (0: the solver's default), got {self.mu_init!r}")
        if self.cold_race_iter < 0:
            raise ValueError(f"cold_race_iter must be >= 0 (0: never), got {self.cold_race_iter!r}")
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
        return self.warm_duals and self.solver != "fatrop"

    @property
    def warm_max_iter(self) -> int:
        """The iteration limit of warm-started solves: ``cold_race_iter`` when racing, else max_iter."""
        return min(self.cold_race_iter, self.max_iter) if self.cold_race_iter > 0 else self.max_iter


STARTS = ("cold", "warm", "race", "finish")
"""The solves of one sample: ``cold`` (first sample, open loop: meets tol), ``warm`` (from the
shifted last solution, stops at cold_race_iter when racing), ``race`` (a cold start inside a
running loop) and ``finish`` (a warm solve stopped at cold_race_iter, continued)."""


def solver_options(settings: NlpSettings, start: str) -> dict:
    """The nlpsol options of ``settings.solver`` for one kind of solve (:data:`STARTS`): limits,
    tolerance, and for warm-started ones the barrier restart."""
    warm = start in ("warm", "finish")
    tol = settings.warm_tol if start != "cold" and settings.warm_tol > 0 else settings.tol
    max_iter = settings.warm_max_iter if start == "warm" else settings.max_iter
    if settings.solver == "ipopt":
        ipopt = {"max_iter": max_iter, "tol": tol, "max_wall_time": settings.time_limit_s}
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
    fatrop = {"max_iter": max_iter, "tolerance": tol}
    if warm and settings.warm_duals:
        fatrop.update(mu_init=settings.mu_init, bound_push=WARM_BOUND_PUSH, bound_frac=WARM_BOUND_PUSH)
    return {"fatrop": fatrop}


class WarmStartedNlp:
    """One relaxed NLP solved at every sample from the last solution (``reset`` forgets it)."""

    def __init__(self, problem: Problem, settings: NlpSettings):
        self.nlp = RelaxedNlp(problem, settings.integrator, settings.substeps, solver=None)
        self.jit_compiled = False
        """True once :meth:`use_libraries` loaded the solvers from compiled C."""
        self.choice = ""
        """Which NLP solver ``nlp=auto`` chose, and why (empty unless auto; :mod:`solvers.mpc.nlp_choice`)."""
        self.warm_choice = ""
        """Which warm start ``warm_start=auto`` chose, and why (empty unless auto)."""
        self._library, self._made, self._by_start, self._last = None, {}, {}, None
        if settings.cold_start == "rollout" or settings.warm_start in ("auto", "simulate"):
            self.nlp.build_rollout()  # here, not in the first sample
        if settings.solver == "auto":
            solver, self.choice = self._choose(settings)
            settings = replace(settings, solver=solver)
        auto_warm = settings.warm_start == "auto"
        try:
            self.use_settings(replace(settings, warm_start="shift") if auto_warm else settings)
        except RuntimeError:  # fatrop's structure detection refuses a row coupling two stages
            if settings.solver != "fatrop":
                raise
            raise SolverError(
                f"nlp=fatrop: the NLP of {problem.scenario!r} is not stage-wise as fatrop needs it "
                f"({NOT_STAGE_WISE}); use nlp=ipopt or nlp=auto"
            ) from None
        if auto_warm:  # on the chosen solver
            warm_start, self.warm_choice = choose_warm_start(self, settings)
            self.use_settings(replace(settings, warm_start=warm_start))

    def _choose(self, settings: NlpSettings) -> tuple[str, str]:
        """``nlp=auto``: both solvers' measured warm-ups, then :func:`solvers.mpc.nlp_choice.decide`
        (with ``warm_start=auto``, on shifted warm starts; the warm start is chosen afterwards)."""
        if settings.warm_start == "auto":
            settings = replace(settings, warm_start="shift")
        try:
            fatrop = run_trial(self, replace(settings, solver="fatrop"))
        except RuntimeError:  # fatrop's structure detection
            fatrop = Trial("fatrop", stalled=f"cannot run it: the NLP is not stage-wise ({NOT_STAGE_WISE})")
        ipopt = None if clearly_fatrop(fatrop) else run_trial(self, replace(settings, solver="ipopt"))
        self.reset()
        return decide(fatrop, ipopt)

    def use_settings(self, settings: NlpSettings) -> None:
        """Solve with ``settings`` from now on (its cold solver is made now, the others on first use)."""
        self.settings = settings
        self.cold = self._solver("cold")
        self.nlp.solver = self.cold

    def _create_solvers(self, library) -> None:
        """Use ``library`` (compiled C, or None: interpreted) for the solvers of :data:`STARTS`: the
        cold one now (it is the code source of jit and where fatrop checks the structure), the
        others on first use (warm_up, at compile time), so that a compile to C builds no
        interpreted solver it then throws away. One nlpsol per distinct set of options."""
        self._library = library
        self.use_settings(self.settings)

    def _solver(self, start: str):
        """The nlpsol of one kind of solve (:data:`STARTS`), made on first use; kinds with the same
        options share one. Looked up per start, so a solve pays no options comparison."""
        key = (self._library, self.settings, start)
        solver = self._by_start.get(key)
        if solver is None:
            options = solver_options(self.settings, start)
            made = (str(self._library), repr(options))
            if made not in self._made:
                self._made[made] = self.nlp.create_solver(self.settings.solver, options, self._library)
            solver = self._by_start[key] = self._made[made]
        return solver

    @property
    def warm(self):
        return self._solver("warm")

    @property
    def race(self):
        return self._solver("race")

    @property
    def finish(self):
        return self._solver("finish")

    def jit_sources(self) -> list[tuple[Any, str]]:
        """(solver, file stem) of the solvers whose NLP functions :mod:`solvers.transcription.jit` compiles; the
        other starts' solvers evaluate the cold one's functions (see :meth:`use_libraries`)."""
        return [(self.cold, f"miocp_{self.settings.solver}")]

    def use_libraries(self, libraries: list) -> None:
        """Load the solvers from the compiled libraries of :meth:`jit_sources` (a None: stay as is;
        a library that does not load, e.g. damaged in the cache: a JitWarning, interpreted)."""
        if libraries[0] is None:
            return
        try:
            self._create_solvers(libraries[0])
            self.jit_compiled = True
        except RuntimeError as exc:
            warnings.warn(
                f"jit: {libraries[0]} does not load ({str(exc).strip().splitlines()[-1]}); "
                "the NLP functions stay interpreted",
                jit_c.JitWarning,
                stacklevel=2,
            )
            self._create_solvers(None)

    def warm_up(self) -> None:
        """One solve of each kind at the problem's x0 and default parameters, then forget them: the
        solvers' one-time costs (first-call allocations) are paid at compile time, not by a sample."""
        pr = self.nlp.problem
        first = self._solve_cold(pr.x0, 0.0, pr.p_default)
        for solver in {id(s): s for s in (self.warm, self.finish) if s is not self.cold}.values():
            self._solve_warm(pr.x0, 0.0, pr.p_default, first, solver)
        if self.race is not self.cold:
            self._solve_cold(pr.x0, 0.0, pr.p_default, self.race)
        self.reset()

    def reset(self) -> None:
        self._last = None

    def cold_guess(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> np.ndarray:
        if self.settings.cold_start == "rollout":
            return self.nlp.rollout_guess(x0, t0_s, p)
        return self.nlp.initial_guess(x0)

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> NlpResult:
        """Solve from x0 at t0_s with parameters p (already validated), warm-started if possible.

        A warm-started solve not converged within ``settings.cold_race_iter`` iterations signals
        that the situation changed (an obstacle appeared): the warm start may hold the solver in
        the basin of the old plan. It is stopped at that limit and the NLP solved from the cold
        start (:meth:`_race`).
        """
        last, settings = self._last, self.settings
        if last is None or settings.warm_start == "none":
            res = self._solve_cold(x0, t0_s, p)
        else:
            res = self._solve_warm(x0, t0_s, p, last)
            if settings.cold_race_iter > 0 and res.status != "ok":
                res = self._race(x0, t0_s, p, res)
        if np.isfinite(res.primal).all() and np.isfinite(res.lam_g).all():
            self._last = res
        return res

    def _race(self, x0: np.ndarray, t0_s: float, p: np.ndarray, stopped: NlpResult) -> NlpResult:
        """The cold solve against a warm solve stopped at its limit. The cold optimum is kept when
        it converged with an objective no higher than the stopped iterate's (the usual case when
        an obstacle appears); otherwise the stopped solve is finished from where it stopped, and
        the better of the two kept (:func:`better`)."""
        cold = self._solve_cold(x0, t0_s, p, self.race)
        spent = stopped.iterations + cold.iterations
        if not (cold.status == "ok" and cold.objective <= stopped.objective) and stopped.status == "limit":
            finished = self._solve_warm(x0, t0_s, p, stopped, self.finish, shift=False)
            spent += finished.iterations
            cold = cold if better(cold, finished) else finished
        best = cold if better(cold, stopped) else stopped
        best.iterations = spent
        return best

    def solve_cold(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> NlpResult:
        """One cold-started solve with the cold solver (no warm start kept)."""
        return self._solve_cold(x0, t0_s, p)

    def solve_warm(self, x0: np.ndarray, t0_s: float, p: np.ndarray, last: NlpResult) -> NlpResult:
        """One solve warm-started from ``last`` (shifted as the settings say), with the warm solver."""
        return self._solve_warm(x0, t0_s, p, last)

    def _solve_cold(self, x0: np.ndarray, t0_s: float, p: np.ndarray, solver=None) -> NlpResult:
        self.nlp.solver = solver or self.cold
        return self.nlp.solve(x0, t0_s, p, guess=self.cold_guess(x0, t0_s, p))

    def _solve_warm(
        self, x0: np.ndarray, t0_s: float, p: np.ndarray, last: NlpResult, solver=None, shift: bool | None = None
    ) -> NlpResult:
        """From ``last`` (shifted one interval unless ``shift`` is False), with the warm solver."""
        nlp, settings = self.nlp, self.settings
        nlp.solver = solver or self.warm
        shift = settings.warm_start in ("simulate", "shift") if shift is None else shift
        guess = nlp.shift(last.primal) if shift else last.primal.copy()
        if shift and settings.warm_start == "simulate":
            nlp.simulate(guess, x0, t0_s, p)
        else:
            guess[nlp.idx_x[0]] = x0
        lam_x = lam_g = None
        if settings.pass_duals:
            lam_x, lam_g = nlp.shift_duals(last.lam_x, last.lam_g) if shift else (last.lam_x, last.lam_g)
        return nlp.solve(x0, t0_s, p, guess=guess, lam_x=lam_x, lam_g=lam_g)


class _BaseUnlessSet:
    """An attribute of a :class:`SharedShapeNlp` that reads its base's value until one is set on
    the agent itself (the choices' texts: measured on the base, said otherwise for the others)."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name, self.own = name, f"_{name}"

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            return self
        return obj.__dict__.get(self.own, getattr(obj.base, self.name))

    def __set__(self, obj: Any, value: str) -> None:
        obj.__dict__[self.own] = value


class SharedShapeNlp:
    """An agent's NLP solved by the solvers of another agent of its shape (:mod:`formulations.shapes`):
    their NLP functions are the same, so are their solvers; only the warm start is the agent's own.
    Built in microseconds instead of a second per agent (a fleet of 100 robots compiles two NLPs)."""

    def __init__(self, base: WarmStartedNlp, problem: Problem):
        self.base, self.problem = base, problem
        self._last: NlpResult | None = None

    @property
    def nlp(self) -> RelaxedNlp:
        return self.base.nlp

    @property
    def settings(self) -> NlpSettings:
        return self.base.settings

    @property
    def jit_compiled(self) -> bool:
        return self.base.jit_compiled

    choice = _BaseUnlessSet()
    """Why the NLP solver is the one it is: the base's, unless said otherwise."""
    warm_choice = _BaseUnlessSet()
    """Why the warm start is the one it is: the base's, unless said otherwise."""

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> NlpResult:
        """The base's solve from this agent's warm start (the base's own is put back afterwards)."""
        base = self.base
        own, base._last = base._last, self._last
        try:
            res = base.solve(x0, t0_s, p)
            self._last = base._last
        finally:
            base._last = own
        return res

    def reset(self) -> None:
        self._last = None

    def warm_up(self) -> None:
        """Nothing: the base's solvers were warmed up."""

    def jit_sources(self) -> list[tuple[Any, str]]:
        return []  # the base's libraries serve this agent

    def use_libraries(self, libraries: list) -> None:
        """Nothing: the base loads the libraries."""


NOT_STAGE_WISE = "a constraint couples two stages, e.g. a last-node constraint on the controls"


def part_settings(part) -> NlpSettings:
    """The settings a part solves with (``nlp=auto`` resolved); an RTI part's converged solver's."""
    return getattr(part, "converged", part).settings


def better(a: NlpResult, b: NlpResult) -> bool:
    """True if ``a`` is the better of two solves of one NLP: the less severe status (ok, limit,
    infeasible, timeout, error), then the lower objective."""
    rank_a, rank_b = SEVERITY.get(a.status, 4), SEVERITY.get(b.status, 4)
    if rank_a != rank_b:
        return rank_a < rank_b
    return bool(np.isfinite(a.objective) and not a.objective >= b.objective)


@dataclass
class MpcResult:
    """One sample's relaxed solution of the whole problem, assembled from its parts (agents)."""

    status: str
    return_status: str
    x: np.ndarray  # (N+1, nx)
    w: np.ndarray  # (N, nw) relaxed modes
    u: np.ndarray  # (N, nu)
    objective: float
    iterations: int
    parts: list[NlpResult] = field(default_factory=list)
    end_time_s: float = float("nan")  # the horizon length T (free-end-time problems: one part), else NaN


class MpcNlp:
    """The relaxed NLP of ``problem`` at each sample: one per agent when the problem separates and
    ``decompose`` is on, else one for all (``centralized_reason`` says why)."""

    def __init__(
        self,
        problem: Problem,
        settings: NlpSettings,
        decompose: bool = True,
        part_factory: Callable[[Problem, NlpSettings], Any] | None = None,
        workers: int = 1,
        share: bool = True,
        lift: bool | None = None,
    ):
        """``part_factory(problem, settings)`` builds the solver of one part (default
        :class:`WarmStartedNlp`; :class:`~solvers.mpc.rti.RtiNlp` for real-time iterations);
        ``workers`` > 1 solves the parts of a decomposed problem in that many processes
        (:class:`~solvers.mpc.parallel.PartPool`, forked once the parts are warmed up); ``share``
        lets agents of one shape use one agent's solvers (:class:`SharedShapeNlp`; default parts only).
        ``lift``: the numbers of the expressions become NLP parameters (:func:`formulations.shapes.lift_numbers`),
        so that problems that differ only in numbers share one compiled library; None: when the
        NLP functions may be compiled to C (:func:`~solvers.transcription.jit.may_compile`)."""
        self.problem = problem
        self.settings = settings
        make = part_factory or WarmStartedNlp
        problems = self._split(problem, settings, decompose, lift)
        self.parts = [make(problems[0], settings)]
        first = part_settings(self.parts[0])
        measured = {
            name: getattr(first, name) for name in ("solver", "warm_start") if getattr(settings, name) == "auto"
        }
        if measured and len(problems) > 1:  # measured on the first agent, used for all
            settings = replace(settings, **measured)
            note = f"{self.subproblems[0].agent.name}'s measured choice, for every agent"
        shapes = [s.shape for s in self.subproblems] if self.subproblems else [-1]
        bases = {shapes[0]: self.parts[0]} if share and part_factory is None and shapes[0] >= 0 else {}
        for shape, pr in zip(shapes[1:], problems[1:]):
            if shape in bases:
                self.parts.append(SharedShapeNlp(bases[shape], pr))
                continue
            self.parts.append(make(pr, settings))
            if share and part_factory is None and shape >= 0:
                bases[shape] = self.parts[-1]
        for name in ("choice", "warm_choice"):
            if len(self.parts) > 1 and getattr(getattr(self.parts[0], "converged", self.parts[0]), name, ""):
                for part in self.parts[1:]:
                    setattr(getattr(part, "converged", part), name, note)
        self.jit_note = self._compile_to_c(settings.jit)
        """Why the NLP functions run interpreted ("" when compiled to C)."""
        for part in self.parts:
            part.warm_up()
        self.pool = PartPool(self.parts, self.subproblems, workers) if self.subproblems and workers > 1 else None
        """The worker processes of the parts (None: solved one after the other here)."""

    def _split(self, problem: Problem, settings: NlpSettings, decompose: bool, lift: bool | None) -> list[Problem]:
        """The problem of each part: one per agent (``subproblems``, of shapes) when it decomposes,
        else the problem; with the numbers of their expressions lifted into parameters when
        ``lift`` says so (None: when their NLP functions may be compiled to C)."""
        self.subproblems: list[SubProblem] | None = None
        self.centralized_reason = "decomposition off"
        subs: list[SubProblem] | None = None
        if decompose:
            subs, reason = decomposition_or_reason(problem)
            if subs is not None and len(subs) > 1:
                self.subproblems = share_shapes(subs)
            self.centralized_reason = reason or ("" if self.subproblems else "a single agent")
        if lift is None:  # one problem per library that would be built
            libraries = list({s.shape: s.problem for s in self.subproblems}.values()) if self.subproblems else [problem]
            lift = jit_c.may_compile(settings.jit, libraries, settings.integrator, settings.substeps)
        self.constants = np.zeros(0)
        """The numbers lifted out of the centralized problem's expressions, appended to p at every solve."""
        if self.subproblems and subs is not None:
            if lift:
                self.subproblems = share_shapes(subs, lift_all=True)
            return [s.problem for s in self.subproblems]
        lifted, self.constants = lift_numbers(problem) if lift else (problem, self.constants)
        return [lifted]

    def _compile_to_c(self, mode: str) -> str:
        """Load every part's solvers from compiled C (``jit`` on, or auto and small enough); the
        libraries of all parts are built together, in parallel, one per shape of agent
        (:mod:`formulations.shapes`: agents that differ only in numbers share one). Returns why not, or ""."""
        if mode == "off":
            return "jit=off"
        shapes = [s.shape for s in self.subproblems] if self.subproblems else [0]
        first: dict[tuple, int] = {}
        owner = [
            first.setdefault((shape if shape >= 0 else -1 - i, repr(part_settings(part))), i)
            for i, (shape, part) in enumerate(zip(shapes, self.parts))
        ]
        sources = {i: self.parts[i].jit_sources() for i in sorted(set(owner))}
        flat = [source for part_sources in sources.values() for source in part_sources]
        if mode == "auto":
            declined = jit_c.auto_declines([solver for solver, _ in flat])
            if declined:
                return f"jit=auto: {declined}"
        libraries = iter(jit_c.compiled_libraries([solver for solver, _ in flat], [stem for _, stem in flat]))
        built = {i: [next(libraries) for _ in part_sources] for i, part_sources in sources.items()}
        for part, i in zip(self.parts, owner):
            part.use_libraries(built[i])
        return "" if self.jit_compiled else "the C libraries could not be built or loaded (see the JitWarning)"

    @property
    def workers(self) -> int:
        """The processes that solve the parts of a sample (1: this one, one part after the other)."""
        return self.pool.workers if self.pool is not None else 1

    @property
    def decomposed(self) -> bool:
        return self.subproblems is not None

    @property
    def jit_compiled(self) -> bool:
        return all(part.jit_compiled for part in self.parts)

    def reset(self) -> None:
        if self.pool is not None:
            self.pool.reset()
            return
        for part in self.parts:
            part.reset()

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> MpcResult:
        """All parts from the same measured state and parameters; x0, p and t0_s are validated here
        (a ProblemError naming the field), before anything is split or solved."""
        pr = self.problem
        x0 = pr.check_state(x0, "x0")
        p = pr.check_params(p, "p")
        if not np.isfinite(t0_s):
            raise ProblemError(f"t0_s: must be finite, got {t0_s!r}")
        if not self.subproblems:
            res = self.parts[0].solve(x0, t0_s, np.concatenate([p, self.constants]) if self.constants.size else p)
            return MpcResult(
                res.status, res.return_status, res.x, res.w, res.u, res.objective, res.iterations, [res], res.end_time_s
            )
        n = pr.n_intervals
        x, w, u = np.empty((n + 1, pr.nx)), np.empty((n, pr.nw)), np.empty((n, pr.nu))
        if self.pool is not None:
            results = self.pool.solve(x0, t0_s, p)
        else:
            solved, failure = solve_parts(self.parts, self.subproblems, range(len(self.parts)), x0, t0_s, p)
            if failure is not None:
                raise failure
            results = [solved[i] for i in range(len(self.parts))]

        objective, iterations, status, messages = 0.0, 0, "ok", []
        for sub, res in zip(self.subproblems, results):
            x[:, sub.states], w[:, sub.modes], u[:, sub.controls] = res.x, res.w, res.u
            objective += res.objective
            iterations += res.iterations
            if SEVERITY.get(res.status, 4) > SEVERITY.get(status, 4):
                status = res.status
            if res.status != "ok":
                messages.append(f"{sub.agent.name}: {res.return_status}")
        return_status = "; ".join(messages) or results[0].return_status
        return MpcResult(status, return_status, x, w, u, objective, iterations, results)
