"""``sto``: switching-time optimisation of a binary plan (by default ``cia``'s).

A plan on the problem's grid fixes a mode sequence; its stages (runs of one mode combination)
keep their modes and get free durations, optimised in one NLP with the problem's dynamics, cost
and constraints (:class:`solvers.transcription.stage_nlp.StageNlp`; the continuous controls and,
on a free-end-time problem, T = the sum of the durations are optimised with them). A stage that
shrinks below ``min_stage_s`` is dropped, its neighbours merge where they share a mode, the N
intervals are shared out again over the remaining stages in proportion to their durations, and
the NLP is solved once more; at most ``max_rounds`` solves. The plan comes back on N intervals
of the optimised, unequal durations (``Solution.interval_s``), with the switching times in
``extra``. This is how the best published values of time-optimal MIOCPs are reached from a
rounded relaxation (Sager 2005; Zeile, Robuschi, Sager 2021).

The method is local: it keeps the plan's mode order, so it finds the best switching times of that
sequence, not a better sequence. It never adds a switch, so a switch limit the plan keeps (``cia``'s,
``bnb``'s) holds for its result too. Each NLP solve has ``time_limit_s``; a run makes the plan's
solve plus at most (1 + ``starts``) x ``max_rounds`` of them. A problem with mode rules is declined:
dwell times and forbidden intervals are stated on the problem's grid, which the new durations leave.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formulations.problem import Problem

from ..base import Capabilities, Compiled, Solution, Solver, SolverError
from ..options import DiscretisationOptions, IpoptOptions, TimeLimitOptions
from ..registry import create, parse_spec
from ..transcription.nlp import NlpResult
from ..transcription.stage_nlp import StageNlp, stages_of
from .relaxed import ipopt_options

__all__ = ["StoOptions", "StoSolver", "allocate_intervals"]


@dataclass(frozen=True)
class StoOptions(DiscretisationOptions, IpoptOptions, TimeLimitOptions):
    """Ipopt's options for the stage-duration NLP, plus: the backend whose binary plan fixes the mode
    sequence, the duration below which a stage is dropped, and the number of NLP solves."""

    plan: str = "cia"
    """the solver whose binary plan fixes the mode sequence (a name, with its default options)"""
    min_stage_s: float = 1e-6
    """a stage shorter than this (s) is dropped and the NLP solved again"""
    max_rounds: int = 3
    """at most this many NLP solves from one start (each after dropping stages)"""
    starts: int = 4
    """besides the plan's durations, start from equal stage durations at this many end times (0: none)"""

    def __post_init__(self) -> None:
        name, options = parse_spec(self.plan)
        if options or name == "sto":
            raise ValueError(f"plan must name another solver, without options, got {self.plan!r}")
        if not self.min_stage_s >= 0 or self.max_rounds < 1 or self.starts < 0:
            raise ValueError("min_stage_s must be >= 0, max_rounds >= 1 and starts >= 0")
        super().__post_init__()


def allocate_intervals(durations_s: np.ndarray, n_intervals: int) -> np.ndarray:
    """``n_intervals`` intervals shared out over stages in proportion to their durations, at least one
    each (largest remainder); a ValueError if there are more stages than intervals."""
    durations_s = np.asarray(durations_s, float)
    m = len(durations_s)
    if m > n_intervals:
        raise ValueError(f"{m} stages do not fit in {n_intervals} intervals")
    weights = durations_s if durations_s.sum() > 0 else np.ones(m)  # no durations: equal shares
    share = weights / weights.sum() * (n_intervals - m)
    counts = 1 + np.floor(share).astype(int)
    order = np.argsort(-(share - np.floor(share)), kind="stable")
    counts[order[: n_intervals - counts.sum()]] += 1
    return counts


def _rank(res: NlpResult) -> tuple[bool, float]:
    """Order of the starts' results: an ``ok`` solve before any other, then the smaller objective."""
    return res.status != "ok", res.objective if np.isfinite(res.objective) else np.inf


def _merge(modes: np.ndarray, durations_s: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The stages kept (their mode rows and durations), neighbours with the same modes merged."""
    rows: list[np.ndarray] = []
    lengths: list[float] = []
    for mode, duration in zip(modes[keep], durations_s[keep]):
        if rows and np.array_equal(rows[-1], mode):
            lengths[-1] += duration
        else:
            rows.append(mode)
            lengths.append(duration)
    return np.array(rows), np.array(lengths)


def _resampled(u: np.ndarray, h_s: np.ndarray, counts: np.ndarray, durations_s: np.ndarray) -> np.ndarray:
    """Controls u (N x nu) on intervals of durations h_s, read at the midpoints of the new intervals
    (``counts`` per stage of ``durations_s``): the start of the next solve."""
    new_h = np.repeat(durations_s / counts, counts)
    midpoints = np.cumsum(new_h) - new_h / 2
    old = np.searchsorted(np.cumsum(h_s), midpoints, side="right").clip(0, len(u) - 1)
    return u[old]


class StoCompiled(Compiled):
    def __init__(self, problem: Problem, options: StoOptions, seed: int):
        super().__init__(problem)
        self.options = options
        planner = create(options.plan)
        if not planner.capabilities.open_loop:
            raise SolverError(f"sto: plan={options.plan} gives no open-loop plan")
        planner.seed = seed
        self.planner = planner.compile(problem)
        self.nlp = StageNlp(
            problem,
            options.integrator,
            options.substeps,
            solver="ipopt",
            solver_options=ipopt_options(options, options.time_limit_s),
        )

    def reset(self) -> None:
        self.planner.reset()

    def _first_durations(self, plan: Solution) -> np.ndarray:
        n = self.problem.n_intervals
        if plan.interval_s is not None:
            return np.asarray(plan.interval_s, float)
        end = plan.end_time_s if np.isfinite(plan.end_time_s) else self.problem.horizon_s
        return np.full(n, end / n)

    def _controls(self, plan: Solution) -> np.ndarray:
        u = np.asarray(plan.u, float).reshape(self.problem.n_intervals, self.problem.nu)
        return u if np.isfinite(u).all() else np.broadcast_to(self.problem.u_init, u.shape).copy()

    def _starts(self, durations_s: np.ndarray) -> list[np.ndarray]:
        """Stage durations to start from: the plan's, then equal durations summing to each of
        ``starts`` end times (spread geometrically over a free end time's bounds; the horizon of a
        fixed one, once)."""
        out = [durations_s]
        lower, upper = StageNlp.horizon_bounds_s(self.problem)
        if self.options.starts:
            ends = np.geomspace(lower, upper, self.options.starts) if upper > lower else [lower]
            out += [np.full(len(durations_s), end / len(durations_s)) for end in ends]
        return out

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> Solution:
        plan = self.planner.solve(x0, t0_s, p)
        w = np.asarray(plan.w, float)
        if not np.isfinite(w).all():
            why = plan.message or plan.status
            return Solution(plan.status if plan.status != "ok" else "error", w, plan.u, message=f"plan: {why}")
        w, u, h = np.rint(w), self._controls(plan), self._first_durations(plan)
        stage = stages_of(w)
        modes, counts = w[np.searchsorted(stage, np.arange(stage[-1] + 1))], np.bincount(stage)
        best = None
        for i, durations in enumerate(self._starts(np.bincount(stage, weights=h))):
            grid = counts if i == 0 else allocate_intervals(durations, self.problem.n_intervals)
            found = self._optimise(x0, t0_s, p, modes, grid, durations, _resampled(u, h, grid, durations))
            if found is not None and (best is None or _rank(found[0]) < _rank(best[0])):
                best = found
        if best is None:
            return Solution("error", w, u, message="sto: the dynamics diverge from every start")
        return self._solution(plan, *best, t0_s)

    def _optimise(
        self,
        x0: np.ndarray,
        t0_s: float,
        p: np.ndarray,
        modes: np.ndarray,
        counts: np.ndarray,
        durations_s: np.ndarray,
        u: np.ndarray,
    ) -> tuple[NlpResult, np.ndarray, np.ndarray] | None:
        """The stage-duration NLP from one start (stage ``modes``, ``counts`` intervals each, their
        ``durations_s``), solved again after dropping stages that shrink below ``min_stage_s`` or where
        the intervals are not shared out over the stages in proportion to their new durations (so the
        final grid is as even as the stages allow): the last result with its plan and interval
        durations; None if the start's simulation diverges."""
        w, h = np.repeat(modes, counts, axis=0), np.repeat(durations_s / counts, counts)
        solved = None  # the last solve with the plan and durations it solved for
        for _ in range(self.options.max_rounds):
            stage = stages_of(w)
            self.nlp.set_stages(stage)
            guess = self.nlp.simulated_guess(x0, t0_s, p, w, u, h)
            if not np.isfinite(guess).all():
                return None
            res = self.nlp.solve(x0, t0_s, p, guess=guess, w_lb=w, w_ub=w)
            h, u = res.primal[self.nlp.idx_h], res.u
            solved = (res, w, h)
            durations_s = np.bincount(stage, weights=h)
            keep = durations_s >= self.options.min_stage_s
            if not keep.any() or not np.isfinite(res.primal).all():
                break
            modes, durations_s = _merge(w[np.searchsorted(stage, np.arange(stage[-1] + 1))], durations_s, keep)
            counts = allocate_intervals(durations_s, self.problem.n_intervals)
            if keep.all() and np.array_equal(counts, np.bincount(stage)):
                break  # no stage dropped, and the intervals are shared out as the durations ask
            u = _resampled(u, h, counts, durations_s)
            w, h = np.repeat(modes, counts, axis=0), np.repeat(durations_s / counts, counts)
        return solved  # not a re-gridded plan that no solve has seen (when the rounds run out)

    def _solution(self, plan: Solution, res: NlpResult, w: np.ndarray, h: np.ndarray, t0_s: float) -> Solution:
        stage = stages_of(w)
        starts = np.flatnonzero(np.diff(stage)) + 1
        switching_times_s = (t0_s + np.cumsum(h)[starts - 1]).tolist()
        end_time_s = float(h.sum()) if self.problem.free_end_time is not None else float("nan")
        message = "" if res.status == "ok" else f"Ipopt: {res.return_status}"
        return Solution(
            res.status,
            w,
            res.u,
            x=res.x,
            objective=res.objective,
            iterations=res.iterations,
            message=message,
            end_time_s=end_time_s,
            interval_s=h,
            extra={
                "switching_times_s": ",".join(f"{t:.9g}" for t in switching_times_s),
                "plan_objective": float(plan.objective),
                "plan_status": plan.status,
            },
        )


class StoSolver(Solver):
    """Switching-time optimisation of a binary plan (default ``cia``'s): the stage durations of its
    mode sequence optimised in one NLP."""

    name = "sto"
    Options = StoOptions
    summary = "switching-time optimisation of cia's plan: the durations of its mode sequence in one NLP"
    capabilities = Capabilities(closed_loop=False, free_end_time=True, continuous_controls=True, switch_limits=True)
    """Open loop only: a closed loop applies the first interval for one sample, not for its planned duration."""

    def compile(self, problem: Problem) -> Compiled:
        if problem.mode_rules is not None:
            raise SolverError(
                f"sto: {problem.name} has mode rules, which are stated on the problem's grid and not kept when "
                "the switching times move; use cia or bnb"
            )
        return StoCompiled(problem, self.options, self.seed)
