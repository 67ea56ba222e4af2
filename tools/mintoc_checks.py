"""Where our mintOC values differ from the published ones, measured: the checks ``docs/mintoc.md`` quotes.

A difference to a published value comes from the *plan* (another relaxed solution, grid or tied CIA
plan: other modes) or from its *evaluation* (the same modes integrated by another plant, or an NLP
stopped at a tolerance). Each check below measures one such fact; ``python -m tools.mintoc_checks NAME``
prints it (``NAME``: a key of :data:`CHECKS`; none: all), and :mod:`tools.mintoc_docs` writes its numbers
next to the reference values they explain.

How CIA breaks ties between plans of equal error: :data:`TIE_RULE`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

import numpy as np

import formulations
import solvers
from benchmark.run.metrics import metrics
from benchmark.run.simulate import open_loop
from formulations.library.mintoc.f8_aircraft import F8_SWITCH_TIMES_S, F8_TIME_OPTIMAL_S, f8_rhs
from formulations.problem import Problem
from solvers.base import Compiled, Solution
from solvers.rounding.cia import cia

TIE_RULE = (
    "CIA's rounding search (`solvers/rounding/cia/`) is deterministic and keeps, among plans "
    "of equal integral error eta, the first it meets. Its incumbent is the best of SUR (where SUR meets the "
    "limits), dwell-time SUR and the threshold roundings, a later one replacing it only if strictly better; the "
    "depth-first search then tries on each interval the modes by decreasing SUR deficit (ties to the lower "
    "mode index) and accepts a plan only if its eta is smaller by more than 1e-12 of the horizon. So one "
    "relaxed solution always gives the same plan; a relaxed solution that differs in its last digits (another "
    "Ipopt version, tolerance or start) can give another of the tied plans, at another cost."
)
"""The rule by which CIA's search (:mod:`solvers.rounding.cia`) picks one of several plans of equal eta."""
TIE_ETA_TOL = 1e-9
"""Plans whose eta is within this of the optimum count as tied (the search's own tolerance is 1e-12 of T)."""
TIGHT_TOL = 1e-12
"""Ipopt tol at which a relaxed value is taken as the optimum of its NLP."""
EXACT_PLANT = {"plant_integrator": "rk4", "plant_substeps": 120}
"""A plant that integrates Lotka-Volterra to ~1e-10 (RK4, 120 steps per interval): 'the exact ODE'."""


class KnownPlan(Compiled):
    """A fixed mode plan handed to the harness as a solver's answer (e.g. a published control on the grid)."""

    def __init__(self, problem: Problem, w: np.ndarray):
        super().__init__(problem)
        self.w = np.asarray(w, float)

    def solve(self, x0: np.ndarray, t0_s: float, p: np.ndarray) -> Solution:
        return Solution("ok", self.w, np.tile(self.problem.u_init, (self.problem.n_intervals, 1)))


def plan_cost(problem: Problem, w: np.ndarray) -> float:
    """The cost of the binary plan ``w`` (N x nw) on ``problem``'s plant, open loop, as the tables' ``cost``."""
    return float(metrics(problem, open_loop(problem, KnownPlan(problem, w)))["cost"])


def solve_once(problem: Problem, solver: str, **options) -> tuple[Compiled, Solution]:
    """One open-loop solve of ``solver`` (with ``options``) from the problem's x0."""
    compiled = solvers.create(solver, **options).compile(problem)
    return compiled, compiled.solve(problem.x0, 0.0, problem.p_default)


def tied_cia_plans(scenario: str, **options) -> dict:
    """CIA's plan and the plans of the same eta (within TIE_ETA_TOL) found by ruling its mode out of one
    interval at a time, each re-solved exactly: how many, and the range of their costs on the plant."""
    problem = formulations.build(scenario)
    compiled, sol = solve_once(problem, "cia", **options)
    rel = np.clip(sol.w_rel, 0.0, 1.0)
    rel = rel / rel.sum(axis=1, keepdims=True)  # as the cia solver rounds it
    rules = compiled._rules(0.0)[0]
    limit = compiled._limit(0)
    modes = sol.w.argmax(axis=1)
    plans = {tuple(modes)}
    for k in range(problem.n_intervals):
        forbidden = np.zeros((problem.nw, problem.n_intervals), bool)
        forbidden[modes[k], k] = True
        res = cia(rel.T, problem.dt_s, max_total_switches=limit, **{**rules, "forbidden_modes": forbidden})
        if res.status == "ok" and res.eta <= sol.eta + TIE_ETA_TOL:
            plans.add(tuple(res.w.argmax(axis=0)))
    costs = [plan_cost(problem, np.eye(problem.nw)[list(p)]) for p in plans]
    return {
        "plans": len(plans),
        "eta": sol.eta,
        "cost": plan_cost(problem, sol.w),
        "low": min(costs),
        "high": max(costs),
    }


def fuller_multimode_ties() -> dict:
    """Fuller multimode (relaxed NLP to TIGHT_TOL, as the tables): the tied unconstrained CIA plans."""
    return tied_cia_plans("fuller_multimode", tol=TIGHT_TOL)


def lotka_volterra_dwell_ties() -> dict:
    """Lotka-Volterra with 0.6 s dwell times: the tied CIA plans."""
    return tied_cia_plans("lotka_volterra_dwell")


def three_tank_plant() -> dict:
    """Three tank multimode: unconstrained CIA's plan on the default plant (RK4, 4 steps per interval) and on
    one RK4 step per interval (the published code's)."""
    problem = formulations.build("three_tank_multimode")
    _, sol = solve_once(problem, "cia")
    one = formulations.build("three_tank_multimode", plant_substeps=1)
    return {"rk4_x4": plan_cost(problem, sol.w), "rk4_x1": plan_cost(one, sol.w)}


def lotka_volterra_plant() -> dict:
    """Lotka-Volterra: SUR's, CIA's (2 switches) and dwell CIA's plans on the Euler plant and on the exact ODE
    (EXACT_PLANT); ``*_pct`` how much higher the Euler plant's cost is."""
    out = {}
    for key, scenario, solver, options in (
        ("sur", "lotka_volterra", "sur", {"nlp": "ipopt"}),
        ("cia_2", "lotka_volterra", "cia", {}),
        ("dwell", "lotka_volterra_dwell", "cia", {}),
    ):
        problem = formulations.build(scenario)
        _, sol = solve_once(problem, solver, **options)
        euler, exact = plan_cost(problem, sol.w), plan_cost(formulations.build(scenario, **EXACT_PLANT), sol.w)
        out |= {f"{key}_euler": euler, f"{key}_exact": exact, f"{key}_pct": 100.0 * (euler / exact - 1.0)}
    return out


def relaxed_tolerance(scenarios: Sequence[str] = ("lotka_volterra_multimode", "three_tank_multimode")) -> dict:
    """The relaxed value at Ipopt's default tol minus the one at TIGHT_TOL, per scenario: how far above its
    optimum the tables' relaxed value stops."""
    out = {}
    for scenario in scenarios:
        problem = formulations.build(scenario)
        default = solve_once(problem, "cia")[1].relaxed_objective
        tight = solve_once(problem, "cia", tol=TIGHT_TOL)[1].relaxed_objective
        out |= {f"{scenario}_default": default, f"{scenario}_tight": tight, f"{scenario}_above": default - tight}
    return out


def f8_switch_residual() -> dict:
    """||x(T)|| of the bang-bang control switching at F8_SWITCH_TIMES_S (as given, 8 decimals), integrated
    by SciPy (DOP853, rtol 1e-12) at T = F8_TIME_OPTIMAL_S."""
    import casadi as ca
    from scipy.integrate import solve_ivp

    x, v = ca.SX.sym("x", 3), ca.SX.sym("v")
    rhs = ca.Function("f8", [x, v], [f8_rhs(x, v)])
    edges = (0.0, *F8_SWITCH_TIMES_S, F8_TIME_OPTIMAL_S)
    state = np.array([0.4655, 0.0, 0.0])
    for k in range(len(edges) - 1):
        deflection = 0.05236 if k % 2 == 0 else -0.05236  # +xi first, then alternating

        def f(_t: float, y: np.ndarray, d: float = deflection) -> np.ndarray:
            return np.asarray(rhs(y, d)).ravel()

        span = (edges[k], edges[k + 1])
        state = solve_ivp(f, span, state, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    return {"residual": float(np.linalg.norm(state))}


CHECKS: dict[str, Callable[[], dict]] = {
    "three_tank_plant": three_tank_plant,
    "fuller_multimode_ties": fuller_multimode_ties,
    "lotka_volterra_dwell_ties": lotka_volterra_dwell_ties,
    "lotka_volterra_plant": lotka_volterra_plant,
    "relaxed_tolerance": relaxed_tolerance,
    "f8_switch_residual": f8_switch_residual,
}
"""The measurements the document quotes, by name (``python -m tools.mintoc_checks NAME``)."""


def main(argv: Sequence[str] | None = None) -> int:
    names = list(sys.argv[1:] if argv is None else argv) or list(CHECKS)
    unknown = [n for n in names if n not in CHECKS]
    if unknown:
        print(f"unknown check(s) {', '.join(unknown)}; known: {', '.join(CHECKS)}", file=sys.stderr)
        return 2
    for name in names:
        values = CHECKS[name]()
        print(name + ": " + ", ".join(f"{k} = {v:.10g}" for k, v in values.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
