"""``sur``: relaxed NLP (paper eq. 12) by multiple shooting, then Sum-Up Rounding (eq. 13).

In closed loop the first interval's rounded mode is applied (Algorithm 1 of Chen et al. 2020): a
closed-loop ``sur`` run is the paper's MPC task supervisor. The NLP is built once at compile
time; every sample only evaluates it.

Two presets (``preset=``; options you give explicitly win over the preset's):

- ``fast`` (the default): one NLP per robot when no global task couples them (Remark 2), fatrop,
  warm start shifted one interval (the primal, its states simulated from the measured state
  unless a compile-time warm-up shows the plain shift taking fewer iterations; for Ipopt the
  multipliers too; small initial barrier), dynamically
  consistent cold start, cold race on hard samples, a sample the NLP solver still fails solved
  once more by the other one (``nlp_fallback``), NLP functions compiled to C when small
  enough (``jit=auto``, cached on disk); see :mod:`solvers.mpc.fast_mpc` and docs/fast_mpc.md for
  what each buys.
- ``paper``: what a straightforward implementation of the paper does: one centralized NLP for
  all robots, Ipopt with its default options, warm-started from the previous sample's solution
  as it is (not shifted). The baseline of the fast-MPC benchmark.

``rti=true`` replaces the converged solve by one SQP step per sample (:mod:`solvers.mpc.rti`).

Continuous controls (a throttle beside the gears): the relaxed NLP optimises them with the relaxed
modes; once the modes are rounded, the controls are re-solved with the modes fixed to the rounded
plan (the same NLP, its mode bounds set to the plan, warm-started from the relaxed solution), as
``cia`` does; the relaxed solution stays the next sample's warm start, and ``objective`` is the
fixed-mode NLP's value.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from formulations.problem import Problem

from ..base import Capabilities, Compiled, Solution, Solver, SolverError, available_cores
from ..mpc.fast_mpc import MpcNlp, part_settings
from ..mpc.settings import WARM_STARTS, NlpSettings
from ..transcription.jit import jit_mode
from ..transcription.nlp import RelaxedNlp
from .relaxed import RelaxedNlpOptions, round_plan

QP_SOLVERS = ("osqp", "qpoases", "qrqp", "proxqp")


@dataclass(frozen=True)
class SurOptions(RelaxedNlpOptions):
    """Options of ``sur``: those of :class:`RelaxedNlpOptions`, plus (see :mod:`solvers.mpc.fast_mpc`)

    - preset: ``fast`` or ``paper``; fills every option below, and warm_start, that you do not give;
    - nlp: ``auto`` (fatrop, or Ipopt where fatrop fails or is slower in a warm-up: see
      :func:`~solvers.mpc.nlp_choice.decide`), ``fatrop`` or ``ipopt``; decompose: one NLP
      per agent when the problem separates;
    - warm_start: ``auto`` (default: ``simulate`` unless ``shift``'s warm-started solves take fewer
      iterations in a warm-up at compile time, :func:`~solvers.mpc.nlp_choice.choose_warm_start`),
      ``simulate`` (the last solution shifted, its states simulated from the measured state),
      ``shift``, ``previous`` (unshifted, the paper's) or ``none``;
    - mu_init: initial barrier of warm-started solves (0: the solver's default, primal-only warm start);
    - warm_tol: tolerance of warm-started solves (0: tol; cold and open-loop solves meet tol);
    - cold_race_iter: a warm-started solve not converged within this many iterations is stopped
      and raced against a cold start, the better kept (0: never);
    - cold_start: ``rollout`` (modes uniform, dynamics simulated from x0) or ``hold`` (x at x0);
    - jit: ``auto``, ``on`` (true) or ``off`` (false): the NLP functions compiled to C by the system
      compiler, cached on disk; auto compiles when they are small enough (:mod:`solvers.transcription.jit`);
    - nlp_fallback: a sample whose solve fails (status not ok, after the cold race) is solved once
      more by the other NLP solver (fatrop <-> Ipopt), the better kept; the step's ``nlp`` says which;
    - fatrop_budget_iter: with the fallback, fatrop's solves of a sample stop after this many
      iterations and the sample goes to Ipopt; only where Ipopt fails too does fatrop go on to
      max_iter (0: no budget);
    - rti: one SQP step per sample (real-time iteration, QP by ``qpsol``) instead of a converged solve;
    - workers: processes that solve the agents' NLPs of a sample at the same time (``auto``: the
      available cores, when the problem decomposes into at least :data:`AUTO_WORKERS_MIN_AGENTS`
      agents; 1: one after the other); the results are the same bits (:mod:`solvers.mpc.parallel`).

    time_limit_s applies to Ipopt only (fatrop has no time limit).
    """

    preset: str = "fast"  # fast, or paper (the paper-faithful baseline); sets the options you do not give
    nlp: str = "auto"  # auto (fatrop, Ipopt where fatrop fails or is slower), fatrop or ipopt
    decompose: bool = True  # one NLP per agent when the problem separates
    warm_start: str = "auto"  # simulate or shift, measured at compile time; shift, simulate, previous or none
    WARM_STARTS: ClassVar[tuple[str, ...]] = WARM_STARTS
    mu_init: float = 1e-6  # initial barrier of warm-started solves (0: the solver's default)
    warm_tol: float = 1e-5  # tolerance of warm-started solves (0: tol)
    cold_race_iter: int = 15  # a warm solve not converged in this many iterations races a cold start (0: never)
    cold_start: str = "rollout"  # rollout (dynamics simulated from x0) or hold (x at x0)
    jit: bool | str = "auto"  # NLP functions compiled to C: auto (when small enough), on or off
    nlp_fallback: bool = True  # a sample the NLP solver fails is solved once more by the other one
    fatrop_budget_iter: int = 100  # with a fallback, fatrop's solves of a sample stop here for Ipopt (0: never)
    rti: bool = False  # one SQP step per sample instead of a converged solve
    qpsol: str = "osqp"  # QP solver of the RTI step: osqp, qpoases, qrqp or proxqp
    workers: int | str = "auto"  # processes for the agents' NLPs of a sample: auto (cores, for fleets) or a number

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {self.preset!r}")
        object.__setattr__(self, "jit", jit_mode(self.jit))
        if self.qpsol not in QP_SOLVERS:
            raise ValueError(f"qpsol must be one of {', '.join(QP_SOLVERS)}, got {self.qpsol!r}")
        workers = self.workers
        if workers != "auto" and (isinstance(workers, bool) or not str(workers).isdigit() or int(workers) < 1):
            raise ValueError(f"workers must be auto or an integer >= 1, got {workers!r}")
        self.settings()  # nlp, cold_start, mu_init checked there

    def settings(self) -> NlpSettings:
        """The per-sample NLP settings these options stand for."""
        return NlpSettings(
            solver=self.nlp,
            warm_start=self.warm_start,
            cold_start=self.cold_start,
            mu_init=self.mu_init,
            warm_tol=self.warm_tol,
            cold_race_iter=self.cold_race_iter,
            max_iter=self.max_iter,
            tol=self.tol,
            time_limit_s=self.time_limit_s,
            jit=self.jit,
            nlp_fallback=self.nlp_fallback,
            fatrop_budget_iter=self.fatrop_budget_iter,
            integrator=self.integrator,
            substeps=self.substeps,
        )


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
"""What each preset sets (``fast`` is the defaults of :class:`SurOptions`)."""


AUTO_WORKERS_MIN_AGENTS = 3
"""``workers=auto`` solves in parallel from this many agents on (measured at 3 robots: 0.84-0.92
of the serial mean step, and a lower max; docs/fast_mpc.md); the library has no problem of two
agents to measure it on."""
WORKERS_ENV = "MIOCP_BENCH_WORKERS"
"""Caps ``workers=auto`` (e.g. 1 when runs already share the cores: ``--jobs``, parallel tests)."""


def worker_count(option: int | str, problem: Problem) -> int:
    """The processes ``workers`` stands for on ``problem`` (auto: the cores, capped by
    $MIOCP_BENCH_WORKERS, for problems of AUTO_WORKERS_MIN_AGENTS agents or more)."""
    if option != "auto":
        return int(option)
    if len(problem.agents) < AUTO_WORKERS_MIN_AGENTS:
        return 1
    cap = os.environ.get(WORKERS_ENV, "").strip()
    cores = available_cores()
    return max(1, min(cores, int(cap))) if cap.isdigit() else cores


class SurCompiled(Compiled):
    """The relaxed NLP per sample (:class:`~solvers.mpc.fast_mpc.MpcNlp`, or RTI), then SUR per group."""

    def __init__(self, problem: Problem, options: SurOptions):
        super().__init__(problem)
        self.options = options
        settings, free_end = options.settings(), problem.free_end_time is not None
        if free_end and options.rti:
            raise SolverError("sur: rti=true takes one SQP step per sample and does not optimise a free end time")
        if free_end:  # T couples every stage and agent: one NLP, Ipopt (fatrop needs the stage structure)
            settings = dataclasses.replace(settings, solver="ipopt")
        if options.rti and settings.warm_start == "auto":  # RTI's step linearises at the shifted plan
            settings = dataclasses.replace(settings, warm_start="shift")
        self.mpc = MpcNlp(
            problem,
            settings,
            decompose=options.decompose and not free_end,
            part_factory=self._rti_part if options.rti else None,
            workers=worker_count(options.workers, problem),
        )
        self._choice = self.nlp_choice
        self._warm = (self.warm_start, self.warm_start_choice)
        round_plan(problem, np.ones((problem.n_intervals, problem.nw)))  # SUR's compiled kernel loads now

    def _rti_part(self, problem: Problem, settings: NlpSettings):
        from ..mpc.rti import RtiNlp

        return RtiNlp(problem, settings, qpsol=self.options.qpsol)

    @property
    def nlps(self) -> list[RelaxedNlp]:
        """The relaxed NLP of each part (one per agent when decomposed; agents of one shape share
        their first agent's, with its problem: :class:`~solvers.mpc.shared_shape.SharedShapeNlp`)."""
        return [part.nlp for part in self.mpc.parts]

    def reset(self) -> None:
        self.mpc.reset()

    @property
    def nlp_solver(self) -> str:
        """The NLP solver of the parts (``fatrop``, ``ipopt``, or both joined by ``+``), or ``rti``."""
        if self.options.rti:
            return "rti"
        return "+".join(dict.fromkeys(part_settings(part).solver for part in self.mpc.parts))

    @property
    def warm_start(self) -> str:
        """The warm start the parts use (``warm_start=auto`` resolved)."""
        return part_settings(self.mpc.parts[0]).warm_start

    @property
    def warm_start_choice(self) -> str:
        """Why ``warm_start=auto`` chose what it chose ("" when the warm start was given)."""
        return getattr(getattr(self.mpc.parts[0], "converged", self.mpc.parts[0]), "warm_choice", "")

    @property
    def nlp_choice(self) -> str:
        """Why ``nlp=auto`` chose what it chose ("" when the NLP solver was given)."""
        return getattr(getattr(self.mpc.parts[0], "converged", self.mpc.parts[0]), "choice", "")

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> Solution:
        """One sample; ``extra["nlp"]`` is the NLP solver that produced this step's relaxed solution
        (the fallback's where it solved: see :meth:`~solvers.mpc.fast_mpc.WarmStartedNlp.solve`)."""
        res = self.mpc.solve(x0, t0_s, p)
        solver = res.solver or self.nlp_solver
        extra = {"nlp_iterations": res.iterations, "nlp": solver, "workers": self.mpc.workers}
        if self._choice:
            extra["nlp_choice"] = self._choice
        if self._warm[1]:
            extra["warm_start"], extra["warm_start_choice"] = self._warm
        if not np.isfinite(res.w).all():
            return Solution(
                "error",
                np.full_like(res.w, np.nan),
                res.u,
                iterations=res.iterations,
                extra=extra,
                message=f"{solver}: {res.return_status}, non-finite iterate",
            )
        w, eta = round_plan(self.problem, res.w)
        if np.isfinite(res.end_time_s):  # SUR's choices do not depend on a common interval length; its eta does
            eta *= res.end_time_s / self.problem.horizon_s
        status, message = res.status, "" if res.status == "ok" else f"{solver}: {res.return_status}"
        u, x, objective, end_time_s = res.u, res.x, float("nan"), res.end_time_s
        if self.problem.nu:  # the controls re-solved with the rounded modes fixed (as cia does)
            fixed = self.mpc.solve_fixed(x0, t0_s, p, w, res)
            extra["nlp_iterations"] = res.iterations + fixed.iterations
            if np.isfinite(fixed.u).all():
                u, x, objective, end_time_s = fixed.u, fixed.x, fixed.objective, fixed.end_time_s
            if fixed.status != "ok" and status == "ok":
                status, message = fixed.status, f"modes fixed: {solver}: {fixed.return_status}"
        return Solution(
            status,
            w,
            u,
            w_rel=res.w,
            x=x,
            objective=objective,
            relaxed_objective=res.objective,
            eta=eta,
            iterations=extra["nlp_iterations"],
            message=message,
            extra=extra,
            end_time_s=end_time_s,
        )


class SurSolver(Solver):
    """Relaxed NLP + Sum-Up Rounding (the paper's MPC supervisor in closed loop)."""

    name = "sur"
    Options = SurOptions
    summary = "relaxed NLP (multiple shooting; per agent, fatrop, warm-started) + Sum-Up Rounding"
    capabilities = Capabilities(warm_start=True, free_end_time=True, continuous_controls=True)

    def __init__(self, **options: Any):
        preset = options.get("preset", SurOptions.preset)
        if preset not in PRESETS:
            known = ", ".join(PRESETS)
            raise SolverError(f"{self.name}: option preset={preset!r} is not one of {known}")
        given = {f.name for f in fields(SurOptions)} & set(options)
        super().__init__(**{**{k: v for k, v in PRESETS[preset].items() if k not in given}, **options})

    def options_json(self) -> str:
        """The options that differ from their preset's values, and the preset if it is not the default:
        ``{"preset": "paper"}`` rather than every option the preset sets."""
        preset = self.options.preset
        reference = SurOptions(**{**PRESETS[preset], "preset": preset})
        changed = {
            f.name: getattr(self.options, f.name)
            for f in fields(self.options)
            if getattr(self.options, f.name) != getattr(reference, f.name)
        }
        if preset != SurOptions.preset:
            changed["preset"] = preset
        return json.dumps(changed, sort_keys=True, default=str)

    @classmethod
    def explain_defaults(cls, problem: Problem) -> str:
        """How the default options solve ``problem`` (``miocp-bench show``): one NLP per agent or
        centralized, which NLP solver ``nlp=auto`` and which warm start ``warm_start=auto`` measure
        for it, and why. The NLP functions
        stay interpreted here (the choice is measured interpreted anyway)."""
        compiled = cls(jit="off").compile(problem)
        mpc = compiled.mpc
        layout = (
            f"one NLP per agent ({len(mpc.parts)})"
            if mpc.decomposed
            else f"one NLP for the whole problem ({mpc.centralized_reason})"
        )
        why = compiled.warm_start_choice.split(": ", 1)[-1]
        parts = [
            f"{layout}, nlp = {compiled.nlp_solver}",
            compiled.nlp_choice,
            f"warm_start = {compiled.warm_start}: {why}" if compiled.warm_start_choice else "",
        ]
        return "; ".join(part for part in parts if part)

    @classmethod
    def limit_threads(cls, env: dict[str, str], cores: int) -> None:
        """``workers=auto`` solves on at most ``cores`` processes (via :data:`WORKERS_ENV`)."""
        env.setdefault(WORKERS_ENV, str(cores))

    def compile(self, problem: Problem) -> Compiled:
        if problem.nu and self.options.rti:
            raise SolverError("sur: rti=true takes one SQP step per sample; with continuous controls use rti=false")
        return SurCompiled(problem, self.options)
