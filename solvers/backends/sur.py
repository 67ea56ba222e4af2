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
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from formulations.problem import Problem
from formulations.spec import options_json

from ..base import Capabilities, Compiled, Solution, Solver, SolverError, available_cores, changed_options
from ..mpc.fast_mpc import MpcNlp, part_settings
from ..mpc.settings import PRESETS, NlpSettings
from ..transcription.nlp import RelaxedNlp
from .relaxed import round_plan, rounded_solution

QP_SOLVERS = ("osqp", "qpoases", "qrqp", "proxqp")


@dataclass(frozen=True)
class SurOptions(NlpSettings):
    """Options of ``sur``: those of the per-sample NLP (:class:`~solvers.mpc.settings.NlpSettings`,
    with their defaults, the ``fast`` preset: preset, nlp, decompose, warm_start, mu_init, warm_tol,
    cold_race_iter, cold_start, jit, nlp_fallback, fatrop_budget_iter, and the discretisation,
    max_iter, tol and time_limit_s), plus (see :mod:`solvers.mpc.fast_mpc`)

    - rti: one SQP step per sample (real-time iteration, QP by ``qpsol``) instead of a converged solve;
    - workers: processes that solve the agents' NLPs of a sample at the same time (``auto``: the
      available cores, when the problem decomposes into at least :data:`AUTO_WORKERS_MIN_AGENTS`
      agents; 1: one after the other); the results are the same bits (:mod:`solvers.mpc.parallel`).

    time_limit_s applies to Ipopt only (fatrop has no time limit). The compiled solver and
    :mod:`solvers.mpc` read this object itself, not a copy: a new option is a field here (in
    NlpSettings if the per-sample NLP reads it), the code that reads it, and its row in the table of
    docs/fast_mpc.md (which tests/test_options.py checks against these fields).
    """

    rti: bool = False  # one SQP step per sample instead of a converged solve
    qpsol: str = "osqp"  # QP solver of the RTI step: osqp, qpoases, qrqp or proxqp
    workers: int | str = "auto"  # processes for the agents' NLPs of a sample: auto (cores, for fleets) or a number

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.qpsol not in QP_SOLVERS:
            raise ValueError(f"qpsol must be one of {', '.join(QP_SOLVERS)}, got {self.qpsol!r}")
        workers = self.workers
        if workers != "auto" and (isinstance(workers, bool) or not str(workers).isdigit() or int(workers) < 1):
            raise ValueError(f"workers must be auto or an integer >= 1, got {workers!r}")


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
        settings, free_end = options, problem.free_end_time is not None
        if free_end and options.rti:
            raise SolverError("sur: rti=true takes one SQP step per sample and does not optimise a free end time")
        if free_end:  # T couples every stage and agent: one NLP, Ipopt (fatrop needs the stage structure)
            settings = dataclasses.replace(settings, nlp="ipopt")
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
        return "+".join(dict.fromkeys(part_settings(part).nlp for part in self.mpc.parts))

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
        iterations, used = res.iterations, None
        if self.problem.nu:  # the controls re-solved with the rounded modes fixed (as cia does)
            fixed = self.mpc.solve_fixed(x0, t0_s, p, w, res)
            iterations = extra["nlp_iterations"] = res.iterations + fixed.iterations
            if np.isfinite(fixed.u).all():
                used = fixed
            if fixed.status != "ok" and status == "ok":
                status, message = fixed.status, f"modes fixed: {solver}: {fixed.return_status}"
        return rounded_solution(status, w, eta, res, used, iterations=iterations, message=message, extra=extra)


class SurSolver(Solver):
    """Relaxed NLP + Sum-Up Rounding (the paper's MPC supervisor in closed loop)."""

    name = "sur"
    Options = SurOptions
    summary = "relaxed NLP (multiple shooting; per agent, fatrop, warm-started) + Sum-Up Rounding"
    capabilities = Capabilities(warm_start=True, free_end_time=True, continuous_controls=True)

    @classmethod
    def typed_options(cls, options: Mapping[str, Any]) -> SurOptions:
        """The options of ``preset`` (:data:`~solvers.mpc.settings.PRESETS`) that you do not give,
        then those you give."""
        preset = options.get("preset", SurOptions.preset)
        if preset not in PRESETS:
            known = ", ".join(PRESETS)
            raise SolverError(f"{cls.name}: option preset={preset!r} is not one of {known}")
        given = {f.name for f in fields(SurOptions)} & set(options)
        return super().typed_options({**{k: v for k, v in PRESETS[preset].items() if k not in given}, **options})

    def options_json(self) -> str:
        """The options that differ from their preset's values, and the preset if it is not the default:
        ``{"preset": "paper"}`` rather than every option the preset sets."""
        preset = self.options.preset
        changed = changed_options(self.options, SurOptions(**{**PRESETS[preset], "preset": preset}))
        if preset != SurOptions.preset:
            changed["preset"] = preset
        return options_json(changed)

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

    def compile(self, problem: Problem) -> SurCompiled:
        if problem.nu and self.options.rti:
            raise SolverError("sur: rti=true takes one SQP step per sample; with continuous controls use rti=false")
        return SurCompiled(problem, self.options)
