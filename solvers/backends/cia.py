"""``cia``: relaxed NLP, then combinatorial integral approximation with the problem's switch limit.

The relaxed NLP is the one ``sur`` solves (compiled once, warm-started). Each SOS1 group's relaxed
controls are then approximated by the binary plan of smallest integral error eta subject to at
most ``Problem.max_switches`` mode changes over the horizon (:mod:`solvers.cia`, dedicated
branch-and-bound or the HiGHS MILP). In closed loop the mode applied before the horizon is fixed
(a change at the first interval counts). A mode whose own (vanishing) hard constraint fails at the
measured state is ruled out of the first interval, the one a closed loop applies
(:func:`~solvers.backends.relaxed.first_interval_forbidden`). Where the problem has continuous controls they are
re-solved with the modes fixed, through the bounds of the same NLP. With ``method=bnb``,
``extra["anytime"]`` is the rounding's trace as JSON, ``[[t_s, incumbent eta, lower bound], ...]``
(null where not finite), of the group whose rounding took longest.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from formulations import mode_rules
from formulations.problem import Problem

from ..base import Capabilities, Compiled, Solution, Solver, quiet_native_output
from ..rounding.cia import cia
from .relaxed import (
    RelaxedNlpCompiled,
    RelaxedNlpOptions,
    first_interval_forbidden,
    ipopt_options,
    rounded_solution,
)


@dataclass(frozen=True)
class CiaOptions(RelaxedNlpOptions):
    """The relaxed-NLP options (Ipopt) plus: method (``bnb`` or ``milp``), max_switches (-1: the problem's
    limit, else mode changes per group over the horizon), cia_time_limit_s per rounding."""

    method: str = "bnb"  # bnb (dedicated branch-and-bound) or milp (HiGHS)
    max_switches: int = -1  # mode changes per group over the horizon (-1: the problem's limit)
    cia_time_limit_s: float = 10.0  # time limit of one rounding (s)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.method not in ("bnb", "milp"):
            raise ValueError(f"method must be bnb or milp, got {self.method!r}")
        if self.max_switches < -1 or not self.cia_time_limit_s > 0:
            raise ValueError("max_switches must be >= -1 (-1: the problem's) and cia_time_limit_s > 0")


class CiaCompiled(RelaxedNlpCompiled):
    """The relaxed NLP (warm-started), then CIA per SOS1 group, then the controls re-solved with the modes fixed."""

    options: CiaOptions

    def __init__(self, problem: Problem, options: CiaOptions):
        super().__init__(problem, options, solver_options=ipopt_options(options, options.time_limit_s))
        self._previous: np.ndarray | None = None  # mode applied before the horizon, per group
        self._anytime: list[tuple[float, list[list[float | None]]]] = []  # per group: (its time, the rounding's trace)

    def reset(self) -> None:
        super().reset()
        self._previous = None

    def _limit(self, group: int) -> int | None:
        if self.options.max_switches >= 0:
            return self.options.max_switches
        return None if self.problem.max_switches is None else self.problem.max_switches[group]

    def _rules(self, t0_s: float, first_forbidden: np.ndarray | None = None) -> list[dict]:
        """Per group, the problem's mode rules (:mod:`formulations.mode_rules`) as CIA's keyword
        arguments on this horizon (None where a rule is not set; within a set rule, no limit for a
        mode is 0 for minimum times and inf for maximum times). ``first_forbidden`` (nw,) rules modes
        out of the first interval (:func:`~solvers.backends.relaxed.first_interval_forbidden`).
        In closed loop each horizon starts
        from the applied previous mode only (CIA's convention), so the run's history before it is
        not seen: the ``mode_violations`` column counts what the applied sequence breaks."""
        pr, rules = self.problem, self.problem.mode_rules
        forbidden = np.zeros((pr.n_intervals, pr.nw), dtype=bool)
        if first_forbidden is not None:
            forbidden[0] = first_forbidden
        if rules is None:
            return [{"forbidden_modes": forbidden[:, sl].T} if forbidden[:, sl].any() else {} for sl in pr.group_slices]
        forbidden |= mode_rules.forbidden_mask(rules, pr, t0_s, pr.n_intervals)
        times = {
            name: mode_rules.per_mode(rules, pr, name)
            for name in ("min_up_s", "min_down_s", "max_up_s", "total_max_up_s")
        }
        tables = mode_rules.transitions(rules, pr)
        out = []
        for g, sl in enumerate(pr.group_slices):

            def limit(name: str, none: float, sl: slice = sl):
                values = times[name][sl]
                return None if np.isnan(values).all() else np.nan_to_num(values, nan=none)

            out.append({
                "min_up_time_s": limit("min_up_s", 0.0),
                "min_down_time_s": limit("min_down_s", 0.0),
                "max_up_time_s": limit("max_up_s", np.inf),
                "total_max_up_time_s": limit("total_max_up_s", np.inf),
                "allowed_transitions": tables[g],
                "forbidden_modes": forbidden[:, sl].T if forbidden[:, sl].any() else None,
            })  # fmt: skip
        return out

    def _round(
        self, w_rel: np.ndarray, t0_s: float = 0.0, dt_s: float | None = None, first_forbidden: np.ndarray | None = None
    ) -> tuple[np.ndarray, float, str]:
        pr, opts = self.problem, self.options
        w, eta, status = np.zeros_like(w_rel), 0.0, "ok"
        rules = self._rules(t0_s, first_forbidden)
        self._anytime = []
        dt_s = pr.dt_s if dt_s is None else dt_s  # free end time: the relaxed solution's T / N
        for g, sl in enumerate(pr.group_slices):
            rel = np.clip(w_rel[:, sl], 0.0, 1.0)
            rel = rel / rel.sum(axis=1, keepdims=True)
            prev = None if self._previous is None else int(self._previous[g])
            with quiet_native_output():  # HiGHS prints a banner on stdout
                res = cia(rel.T, dt_s, max_total_switches=self._limit(g), w_prev=prev, method=opts.method, **rules[g])
            if res.anytime:
                trace = [[v if math.isfinite(v) else None for v in step] for step in res.anytime]
                self._anytime.append((res.anytime[-1][0], trace))
            if not np.isfinite(res.w).all():
                return np.full_like(w_rel, np.nan), np.inf, res.status
            w[:, sl] = res.w.T
            eta = max(eta, res.eta)
            status = status if res.status == "ok" else res.status
        return w, eta, status

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> Solution:
        res = self.solve_relaxed(x0, t0_s, p)
        if not np.isfinite(res.w).all():
            return Solution("error", np.full_like(res.w, np.nan), res.u, message=f"Ipopt: {res.return_status}")
        free_end = self.problem.free_end_time is not None
        dt_s = res.end_time_s / self.problem.n_intervals if free_end else self.problem.dt_s
        first_forbidden = first_interval_forbidden(self.problem, np.asarray(x0, float), res.u[0], p, t0_s)
        w, eta, cia_status = self._round(res.w, t0_s, dt_s, first_forbidden)
        if cia_status == "infeasible":
            return Solution(
                "infeasible",
                w,
                res.u,
                w_rel=res.w,
                message="CIA: no plan meets the switch limit"
                + (" and mode rules" if self.problem.mode_rules is not None else "")
                + (" with the modes whose constraints fail at x0 off on interval 0" if first_forbidden.any() else ""),
            )
        fixed = None
        if self.problem.nu or free_end:  # re-solve the controls (and the end time) with the modes fixed
            fixed = self.nlp.solve(x0, t0_s, p, guess=res.primal, w_lb=w, w_ub=w)
            if free_end and fixed.status != "ok":
                return Solution(
                    fixed.status, w, fixed.u, w_rel=res.w, message=f"modes fixed: Ipopt: {fixed.return_status}"
                )
        self._previous = self.problem.w_to_modes(w[0])
        status = res.status if res.status != "ok" else ("limit" if cia_status == "limit" else "ok")
        message = "" if status == "ok" else f"Ipopt: {res.return_status}; CIA: {cia_status}"
        anytime = {"anytime": json.dumps(max(self._anytime, key=lambda t: t[0])[1])} if self._anytime else {}
        return rounded_solution(status, w, eta, res, fixed, iterations=res.iterations, message=message, extra=anytime)


class CiaSolver(Solver):
    """Relaxed NLP + combinatorial integral approximation (switch-constrained rounding)."""

    name = "cia"
    Options = CiaOptions
    summary = "relaxed NLP + combinatorial integral approximation with the problem's switch limit"
    capabilities = Capabilities(free_end_time=True, continuous_controls=True, switch_limits=True, warm_start=True)

    def compile(self, problem: Problem) -> Compiled:
        compiled = CiaCompiled(problem, self.options)
        cia(np.full((2, 3), 0.5), 1.0, max_total_switches=1)  # numba JIT (or its disk cache) here, not in a step
        return compiled
