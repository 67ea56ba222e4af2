"""The relaxed NLP at every MPC sample, fast: per agent, warm-started, structure-exploiting.

What makes a sample cheap, each a setting of :class:`~solvers.mpc.settings.NlpSettings` (measured in docs/fast_mpc.md):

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
- **Fallback** (``nlp_fallback``): a sample whose solve still fails after the race is solved once
  more by the other NLP solver (fatrop <-> Ipopt) from the same guess, the better kept; each
  result records the solver that produced it (``NlpResult.solver``).

Everything symbolic is built in ``__init__`` (compile time); a sample only evaluates.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from formulations.decompose import SubProblem, decomposition_or_reason
from formulations.problem import Problem, ProblemError
from formulations.shapes import lift_numbers, share_shapes

from ..base import SolverError
from ..status import severity
from ..transcription import jit as jit_c
from ..transcription.nlp import NlpResult, RelaxedNlp
from .isolation import run_isolated
from .nlp_choice import WARMUP_LIMIT_S, Trial, choose_warm_start, clearly_fatrop, decide, run_trial
from .parallel import PartPool, solve_parts
from .settings import NlpSettings, better, solver_options
from .shared_shape import SharedShapeNlp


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
        self._library: Path | None = None
        self._made: dict[tuple[str, str], ca.Function] = {}
        self._by_start: dict[tuple[Path | None, NlpSettings, str], ca.Function] = {}
        self._last: NlpResult | None = None
        self.cold_sample = True
        """Whether the last :meth:`solve` was a cold one (the first after reset, or no warm start)."""
        self.fallback = None
        """The other NLP solver's nlpsol for samples the chosen one fails (None: off, or fatrop where
        the NLP is not stage-wise), set with the settings (:meth:`use_settings`); see :meth:`solve`."""
        self._budgeted: NlpSettings | None = None
        if settings.cold_start == "rollout" or settings.warm_start in ("auto", "simulate"):
            self.nlp.build_rollout()  # here, not in the first sample
        if settings.nlp == "auto":
            settings = self._choose_isolated(settings)
        auto_warm = settings.warm_start == "auto"
        try:
            self.use_settings(replace(settings, warm_start="shift") if auto_warm else settings)
        except RuntimeError:  # fatrop's structure detection refuses a row coupling two stages
            if settings.nlp != "fatrop":
                raise
            raise SolverError(
                f"nlp=fatrop: the NLP of {problem.scenario!r} is not stage-wise as fatrop needs it "
                f"({NOT_STAGE_WISE}); use nlp=ipopt or nlp=auto"
            ) from None
        if auto_warm:  # on the chosen solver
            warm_start, self.warm_choice = choose_warm_start(self, settings)
            self.use_settings(replace(settings, warm_start=warm_start))

    def _choose_isolated(self, settings: NlpSettings) -> NlpSettings:
        """``nlp=auto`` (and ``warm_start=auto`` on the chosen solver) measured in a child process
        (:func:`~solvers.mpc.isolation.run_isolated`): fatrop never returns where an iterate
        evaluates to NaN, and a warm-up that does not answer within WARMUP_LIMIT_S picks Ipopt
        (its warm start then chosen here). ``settings`` with the chosen solver and warm start."""

        def choose() -> tuple[str, str, str | None, str]:
            solver, choice = self._choose(settings)
            chosen = replace(settings, nlp=solver)
            if settings.warm_start != "auto":
                return solver, choice, None, ""
            try:
                self.use_settings(replace(chosen, warm_start="shift"))
            except RuntimeError:  # fatrop's structure detection: reported when the settings are used
                return solver, choice, None, ""
            return (solver, choice, *choose_warm_start(self, chosen))

        outcome = run_isolated(choose, WARMUP_LIMIT_S)
        if outcome.error is not None:
            raise outcome.error
        if outcome.ok:
            solver, self.choice, warm_start, self.warm_choice = outcome.value
        else:
            solver, warm_start = "ipopt", None
            self.choice = (
                f"ipopt: the warm-up gave {outcome.why}; fatrop has no time limit and does not return "
                "where an iterate evaluates to NaN"
            )
        chosen = replace(settings, nlp=solver)
        return replace(chosen, warm_start=warm_start) if warm_start else chosen

    def _choose(self, settings: NlpSettings) -> tuple[str, str]:
        """``nlp=auto``: both solvers' measured warm-ups, then :func:`solvers.mpc.nlp_choice.decide`
        (with ``warm_start=auto``, on shifted warm starts; the warm start is chosen afterwards)."""
        if settings.warm_start == "auto":
            settings = replace(settings, warm_start="shift")
        try:
            fatrop = run_trial(self, replace(settings, nlp="fatrop"))
        except RuntimeError:  # fatrop's structure detection
            fatrop = Trial("fatrop", failed=f"cannot run it: the NLP is not stage-wise ({NOT_STAGE_WISE})")
        ipopt = None if clearly_fatrop(fatrop) else run_trial(self, replace(settings, nlp="ipopt"))
        self.reset()
        return decide(fatrop, ipopt)

    def _fallback_solver(self):
        """The nlpsol of the other NLP solver (fatrop <-> Ipopt) with its cold-solve options (the
        solver's own barrier start, ``max_iter``, ``tol``: a fallback is for the samples the fast
        warm-started path failed, where the default start is the robust one). Made here, at compile
        time, and interpreted: it solves the rare failed samples, not worth a C library. ``nlp=auto``
        built it already for its warm-up (reused). None where fatrop cannot take the NLP (not stage-wise)."""
        other = replace(self.settings, nlp="ipopt" if self.settings.nlp == "fatrop" else "fatrop")
        options = solver_options(other, "cold")
        made = (str(None), repr(options))
        if made not in self._made:
            try:
                self._made[made] = self.nlp.create_solver(other.nlp, options)
            except RuntimeError:  # fatrop's structure detection: not stage-wise
                return None
        return self._made[made]

    def use_settings(self, settings: NlpSettings) -> None:
        """Solve with ``settings`` from now on (its cold solver and, with ``nlp_fallback``, the
        other solver's are made now, the others on first use)."""
        self.settings = settings
        self.cold = self._solver("cold")
        self.nlp.solver = self.cold
        self.fallback = self._fallback_solver() if settings.nlp_fallback else None
        cut = settings.nlp == "fatrop" and 0 < settings.fatrop_budget_iter < settings.max_iter
        self._budgeted = replace(settings, max_iter=settings.fatrop_budget_iter) if cut else None

    def _create_solvers(self, library: Path | None) -> None:
        """Use ``library`` (compiled C, or None: interpreted) for the solvers of :data:`STARTS`: the
        cold one now (it is the code source of jit and where fatrop checks the structure), the
        others on first use (warm_up, at compile time), so that a compile to C builds no
        interpreted solver it then throws away. One nlpsol per distinct set of options."""
        self._library = library
        self.use_settings(self.settings)

    def _solver(self, start: str, settings: NlpSettings | None = None):
        """The nlpsol of one kind of solve (:data:`STARTS`) with ``settings`` (default: the current
        ones), made on first use; kinds with the same options share one. Looked up per start, so a
        solve pays no options comparison."""
        settings = settings or self.settings
        key = (self._library, settings, start)
        solver = self._by_start.get(key)
        if solver is None:
            options = solver_options(settings, start)
            made = (str(self._library), repr(options))
            if made not in self._made:
                self._made[made] = self.nlp.create_solver(settings.nlp, options, self._library)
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
        return [(self.cold, f"miocp_{self.settings.nlp}")]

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
        warmed = {id(self.cold)}
        for settings in filter(None, (self.settings, self._budget())):
            for start in ("cold", "race", "warm", "finish"):
                solver = self._solver(start, settings)
                if id(solver) in warmed:
                    continue
                warmed.add(id(solver))
                if start in ("cold", "race"):
                    self._solve_cold(pr.x0, 0.0, pr.p_default, solver)
                else:
                    self._solve_warm(pr.x0, 0.0, pr.p_default, first, solver)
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
        start (:meth:`_race`). A sample still not ``ok`` is solved once more by the other NLP
        solver (:attr:`fallback`) from the guess its first solve started from (the cold guess on a
        cold sample), and the better of the two kept (:func:`better`); the iterations of every
        solve count, and the result's ``solver`` says which one produced it. With a fallback,
        fatrop's solves of the sample stop at ``fatrop_budget_iter`` iterations (its failures are
        thousands of tiny steps); only where the fallback fails too does fatrop run on to
        ``max_iter`` (:meth:`_fall_back`).
        """
        last = self._last
        self.cold_sample = last is None or self.settings.warm_start == "none"
        res = self.solve_sample(x0, t0_s, p, None if self.cold_sample else last)
        if np.isfinite(res.primal).all() and np.isfinite(res.lam_g).all():
            self._last = res
        return res

    def solve_sample(self, x0: np.ndarray, t0_s: float, p: np.ndarray, last: NlpResult | None = None) -> NlpResult:
        """One sample as :meth:`solve` makes it, keeping no warm start: cold from the cold guess
        (``last`` None) or warm-started from ``last`` and raced, fatrop within its budget, then the
        fallback where the sample still fails; ``nlp=auto``'s warm-up measures these samples."""
        budget = self._budget()
        res, guess = self._sample(x0, t0_s, p, last, budget or self.settings)
        if res.status != "ok" and self.fallback is not None:
            res = self._fall_back(x0, t0_s, p, guess, res, last, budget is not None)
        return res

    def _budget(self) -> NlpSettings | None:
        """The settings of a sample with fatrop's iteration budget (``fatrop_budget_iter`` as its
        ``max_iter``), or None where there is none: another solver, no fallback, no budget."""
        return self._budgeted if self.fallback is not None else None

    def _sample(
        self, x0: np.ndarray, t0_s: float, p: np.ndarray, last: NlpResult | None, settings: NlpSettings
    ) -> tuple[NlpResult, np.ndarray]:
        """One sample with the solvers of ``settings``, and the guess it started from: from the cold
        guess when ``last`` is None, else warm-started from ``last`` and raced (:meth:`_race`)."""
        if last is None:
            guess = self.cold_guess(x0, t0_s, p)
            return self._solve_cold(x0, t0_s, p, self._solver("cold", settings), guess=guess), guess
        guess = self._warm_guess(x0, t0_s, p, last, settings.warm_start in ("simulate", "shift"))
        res = self._solve_warm(x0, t0_s, p, last, self._solver("warm", settings), guess=guess)
        if settings.cold_race_iter > 0 and res.status != "ok":
            res = self._race(x0, t0_s, p, res, settings)
        return res, guess

    def _fall_back(
        self,
        x0: np.ndarray,
        t0_s: float,
        p: np.ndarray,
        guess: np.ndarray,
        failed: NlpResult,
        last: NlpResult | None,
        cut: bool = False,
    ) -> NlpResult:
        """The other NLP solver from ``guess`` against the sample's ``failed`` result, with the
        iterations of all: the other's result where it converged (or the failed one had no finite
        iterate), else the chosen solver's own verdict (an ``infeasible`` is not traded for the
        other's ``limit``). ``cut``: ``failed`` was made within fatrop's budget; where the other
        does not converge either, the sample is made again without it (as if there were none)."""
        self.nlp.solver = self.fallback
        other = self.nlp.solve(x0, t0_s, p, guess=guess)
        spent = failed.iterations + other.iterations
        if cut and other.status != "ok":
            failed = self._sample(x0, t0_s, p, last, self.settings)[0]
            spent += failed.iterations
        rescued = other.status == "ok" or not np.isfinite(failed.primal).all()
        best = other if rescued and better(other, failed) else failed
        best.iterations = spent
        return best

    def _race(
        self, x0: np.ndarray, t0_s: float, p: np.ndarray, stopped: NlpResult, settings: NlpSettings | None = None
    ) -> NlpResult:
        """The cold solve against a warm solve stopped at its limit (with the solvers of
        ``settings``, default the current ones). The cold optimum is kept when
        it converged with an objective no higher than the stopped iterate's (the usual case when
        an obstacle appears); a cold start that detects infeasibility is the sample's verdict (the
        stopped one only reached the race limit); otherwise the stopped solve is finished from where
        it stopped, and the better of the two kept (:func:`better`)."""
        cold = self._solve_cold(x0, t0_s, p, self._solver("race", settings))
        spent = stopped.iterations + cold.iterations
        if cold.status == "infeasible" and stopped.status == "limit":  # a verdict against a race limit
            cold.iterations = spent
            return cold
        if not (cold.status == "ok" and cold.objective <= stopped.objective) and stopped.status == "limit":
            finished = self._solve_warm(x0, t0_s, p, stopped, self._solver("finish", settings), shift=False)
            spent += finished.iterations
            cold = cold if better(cold, finished) else finished
        best = cold if better(cold, stopped) else stopped
        best.iterations = spent
        return best

    def solve_fixed(self, x0: np.ndarray, t0_s: float, p: np.ndarray, w: np.ndarray, relaxed: NlpResult) -> NlpResult:
        """The controls (and states) re-solved with the modes fixed to the binary plan ``w`` (N x nw),
        from the relaxed solution with its modes set to ``w``: after a cold sample (the first, every
        open-loop solve) by the cold solver (it meets tol), else by the one that continues a warm
        solve (warm tolerance, no race limit). The relaxed solution stays the next sample's warm start."""
        nlp = self.nlp
        nlp.solver = self.cold if self.cold_sample else self.finish
        guess = relaxed.primal.copy()
        guess[nlp.idx_w] = w
        return nlp.solve(x0, t0_s, p, guess=guess, w_lb=w, w_ub=w)

    def solve_cold(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> NlpResult:
        """One cold-started solve with the cold solver (no warm start kept)."""
        return self._solve_cold(x0, t0_s, p)

    def _solve_cold(
        self, x0: np.ndarray, t0_s: float, p: np.ndarray, solver=None, guess: np.ndarray | None = None
    ) -> NlpResult:
        """From ``guess`` (default: the cold guess), with the cold solver."""
        self.nlp.solver = solver or self.cold
        return self.nlp.solve(x0, t0_s, p, guess=self.cold_guess(x0, t0_s, p) if guess is None else guess)

    def _warm_guess(self, x0: np.ndarray, t0_s: float, p: np.ndarray, last: NlpResult, shift: bool) -> np.ndarray:
        """The primal warm start from ``last``: shifted one interval (``shift``), its states simulated
        from x0 (``warm_start=simulate``) or its first state set to x0."""
        warm_start = "previous" if not shift else "simulate" if self.settings.warm_start == "simulate" else "shift"
        return self.nlp.warm_guess(last.primal, x0, t0_s, p, warm_start)

    def _solve_warm(
        self,
        x0: np.ndarray,
        t0_s: float,
        p: np.ndarray,
        last: NlpResult,
        solver=None,
        shift: bool | None = None,
        guess: np.ndarray | None = None,
    ) -> NlpResult:
        """From ``last`` (shifted one interval unless ``shift`` is False; ``guess``: its primal warm
        start, made already), with the warm solver."""
        nlp, settings = self.nlp, self.settings
        nlp.solver = solver or self.warm
        shift = settings.warm_start in ("simulate", "shift") if shift is None else shift
        if guess is None:
            guess = self._warm_guess(x0, t0_s, p, last, shift)
        lam_x = lam_g = None
        if settings.pass_duals:
            lam_x, lam_g = nlp.shift_duals(last.lam_x, last.lam_g) if shift else (last.lam_x, last.lam_g)
        return nlp.solve(x0, t0_s, p, guess=guess, lam_x=lam_x, lam_g=lam_g)


NOT_STAGE_WISE = "a constraint couples two stages, e.g. a last-node constraint on the controls"


def part_settings(part) -> NlpSettings:
    """The settings a part solves with (``nlp=auto`` resolved); an RTI part's converged solver's."""
    return getattr(part, "converged", part).settings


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
        measured = {name: getattr(first, name) for name in ("nlp", "warm_start") if getattr(settings, name) == "auto"}
        if measured and len(problems) > 1:  # measured on the first agent, used for all
            settings = replace(settings, **measured)
            note = f"{(self.subproblems or [])[0].agent.name}'s measured choice, for every agent"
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
            said: str = getattr(getattr(self.parts[0], "converged", self.parts[0]), name, "")
            if len(self.parts) > 1 and said:
                for part in self.parts[1:]:
                    setattr(getattr(part, "converged", part), name, note)
        self.jit_note = self._compile_to_c(jit_c.jit_mode(settings.jit))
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
            lift = jit_c.may_compile(jit_c.jit_mode(settings.jit), libraries, settings.integrator, settings.substeps)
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

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> NlpResult:
        """All parts from the same measured state and parameters; x0, p and t0_s are validated here
        (a ProblemError naming the field), before anything is split or solved."""
        pr = self.problem
        x0 = pr.check_state(x0, "x0")
        p = pr.check_params(p, "p")
        if not np.isfinite(t0_s):
            raise ProblemError(f"t0_s: must be finite, got {t0_s!r}")
        if not self.subproblems:
            return self._assemble([self.parts[0].solve(x0, t0_s, self._with_constants(p))])
        if self.pool is not None:
            results = self.pool.solve(x0, t0_s, p)
        else:
            solved, failure = solve_parts(self.parts, self.subproblems, range(len(self.parts)), x0, t0_s, p)
            if failure is not None:
                raise failure
            results = [solved[i] for i in range(len(self.parts))]
        return self._assemble(results)

    def _with_constants(self, p: np.ndarray) -> np.ndarray:
        """The centralized NLP's parameters: ``p``, then the problem's lifted numbers (if any)."""
        return np.concatenate([p, self.constants]) if self.constants.size else p

    def _assemble(self, results: list[NlpResult]) -> NlpResult:
        """One result of the whole problem from its agents' results (in the order of the parts)."""
        pr, n = self.problem, self.problem.n_intervals
        if not self.subproblems:
            return results[0]
        x, w, u = np.empty((n + 1, pr.nx)), np.empty((n, pr.nw)), np.empty((n, pr.nu))
        objective, iterations, status, messages = 0.0, 0, "ok", []
        for sub, res in zip(self.subproblems, results):
            x[:, sub.states], w[:, sub.modes], u[:, sub.controls] = res.x, res.w, res.u
            objective += res.objective
            iterations += res.iterations
            if severity(res.status) > severity(status):
                status = res.status
            if res.status != "ok":
                messages.append(f"{sub.agent.name}: {res.return_status}")
        return_status = "; ".join(messages) or results[0].return_status
        return NlpResult.assembled(status, return_status, (x, w, u), objective, iterations, results)

    def solve_fixed(self, x0: np.ndarray, t0_s: float, p: np.ndarray, w: np.ndarray, relaxed: NlpResult) -> NlpResult:
        """The continuous controls re-solved with the modes fixed to the binary plan ``w`` (N x nw), per
        agent from its relaxed solution in ``relaxed`` (in this process: a pool's workers keep the
        relaxed warm starts). An RTI part re-solves with its converged solver."""
        x0 = np.asarray(x0, float)
        if not self.subproblems:
            part = getattr(self.parts[0], "converged", self.parts[0])
            return self._assemble([part.solve_fixed(x0, t0_s, self._with_constants(p), w, relaxed)])
        results = []
        for part, sub, res in zip(self.parts, self.subproblems, relaxed.parts):
            part = getattr(part, "converged", part)
            results.append(part.solve_fixed(x0[sub.states], t0_s, sub.local_parameters(p), w[:, sub.modes], res))
        return self._assemble(results)
